// libx264 through Debian's FFmpeg, loaded at run time (dlopen), as nvJPEG is (cuda/nvjpeg.h): a
// daemon without FFmpeg starts and serves, without movies and H.264 frames. The daemon looks for
// it once at start (DaemonContext::h264_problem, about 50 ms to map its ~200 libraries, every
// codec libavcodec links), so that its hello can offer H.264. Two users: movies
// (mp4_writer.h, an MP4 file) and streamed views (h264_stream.h, Annex B frames for WebCodecs).
// Both take RGBA frames, composited over black (the renderer's colour is premultiplied, so alpha
// is dropped) and converted to BT.709 limited-range 4:2:0 by libswscale, the colour players and
// browsers assume, and tagged so in the stream.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "renderer/image.h"

extern "C" {
struct AVCodecContext;
struct AVPacket;
}

namespace surlens::server {

// True when libavcodec can be loaded and has libx264; else false with `why` (what is missing and
// the Debian packages to install).
bool X264Available(std::string* why = nullptr);

class X264Encoder {
  public:
    struct Options {
        int width = 0, height = 0;  // even, 16..8192
        int fps = 30;               // the time base (1/fps)
        int crf = 23;               // x264's constant rate factor, 0 (lossless luma) .. 51
        const char* preset = "medium";
        // No look-ahead, no B-frames, sliced threads: every frame sent comes out as one packet at
        // once (a live view); else frames may wait for later ones (a movie).
        bool zero_latency = false;
        int gop = 30;                // frames between key frames
        bool global_header = false;  // SPS/PPS in extradata (MP4), not before each key frame
    };
    // `who` prefixes every error ("movie", "h264"). Throws surlens::Error: kInvalidArgument for a
    // bad size, kUnavailable when FFmpeg or libx264 cannot be loaded.
    X264Encoder(const char* who, const Options& options);
    ~X264Encoder();
    X264Encoder(const X264Encoder&) = delete;
    X264Encoder& operator=(const X264Encoder&) = delete;

    // Converts and sends one frame of the encoder's size with this presentation time.
    void Send(const Image& frame, std::int64_t pts);
    // Tells the encoder no frame follows (its delayed packets then come out).
    void Flush();
    // The next encoded packet into `packet`; false when none is ready (or, after Flush, left).
    bool Receive(AVPacket* packet);
    // A new rate factor from the next frame on (x264 reconfigures without a key frame).
    void SetCrf(int crf);

    AVCodecContext* context() const;
    int width() const;
    int height() const;
    int crf() const { return crf_; }
    std::string name() const;  // "libx264"

    // Packets to fill with Receive, freed by the deleter.
    struct PacketFree {
        void operator()(AVPacket* p) const;
    };
    static std::unique_ptr<AVPacket, PacketFree> NewPacket();

  private:
    struct Impl;
    std::unique_ptr<Impl> impl_;
    int crf_ = 23;
};

}  // namespace surlens::server
