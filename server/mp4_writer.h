// An H.264 video in an MP4 file, in memory, from RGBA frames: libavcodec's libx264 encoder and
// libavformat's MP4 muxer (Debian's FFmpeg), colour converted to BT.709 limited-range 4:2:0 by
// libswscale, the way players, browsers and slide software expect an .mp4 to be.
// The encoder is server/x264.h's, FFmpeg loaded at run time: a daemon without it starts and
// serves, and a movie request gets kUnavailable naming the packages to install.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "renderer/image.h"

namespace surlens::server {

class Mp4Writer {
  public:
    // width and height must be even (4:2:0) and at least 16; fps 1..60. `crf`: x264's constant
    // rate factor (0 lossless luma ... 51; 18 looks lossless to most eyes). Throws surlens::Error
    // (kInvalidArgument for a bad size, kUnavailable when libavcodec has no H.264 encoder).
    Mp4Writer(int width, int height, int fps, int crf = 16);
    ~Mp4Writer();
    Mp4Writer(const Mp4Writer&) = delete;
    Mp4Writer& operator=(const Mp4Writer&) = delete;

    // One frame, composited over black (the renderer's colour is premultiplied, so alpha is
    // dropped); it must have the writer's size.
    void Add(const Image& frame);
    // Flushes the encoder, writes the MP4 index and returns the file's bytes; the writer is spent.
    std::string Finish();

    int frames() const { return frames_; }
    // The encoder's name ("libx264").
    std::string encoder() const;

  private:
    struct Impl;
    std::unique_ptr<Impl> impl_;
    int frames_ = 0;
};

}  // namespace surlens::server
