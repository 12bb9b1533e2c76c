// A streamed 3-D view's moving frames as one H.264 stream (RenderSettings.format
// IMAGE_FORMAT_H264, docs/PROTOCOL.md): Annex B access units for WebCodecs, SPS and PPS before
// every key frame, no B-frames and no look-ahead, so each frame sent comes out at once as one
// access unit. The decoder at the other end keeps state, so every frame encoded here must reach it
// in order: ViewScheduler keeps one frame in flight, and neither transport drops or replaces an
// H.264 frame once it is handed over. A new stream (an IDR frame) starts on the first frame, on a
// change of size, and after Reset (the view's frames went out in another format in between, or an
// encode failed). Stills stay lossless PNG; they are not part of the stream.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "renderer/image.h"
#include "server/metrics.h"
#include "server/x264.h"

namespace surlens::server {

class H264Stream {
  public:
    struct Packet {
        std::vector<std::uint8_t> bytes;  // one Annex B access unit
        bool key = false;   // an IDR frame: SPS and PPS first, nothing before it needed
        std::string codec;  // the stream's RFC 6381 codec string ("avc1.64001f")
        double encode_ms = 0;
        int crf = 0;
    };

    // `metrics` (optional) counts the encoders open (surlens_h264_encoders).
    explicit H264Stream(Metrics* metrics = nullptr);
    ~H264Stream();
    H264Stream(const H264Stream&) = delete;
    H264Stream& operator=(const H264Stream&) = delete;

    // Encodes one frame (even width and height, 16..8192) at this rate factor. Throws
    // surlens::Error (kUnavailable without libx264); after a throw the next frame starts a new
    // stream.
    Packet Encode(const Image& frame, int crf);
    // The next frame starts a new stream.
    void Reset();
    bool started() const { return encoder_ != nullptr; }

    // "avc1.PPCCLL" from the first SPS of an Annex B access unit (profile, constraint flags,
    // level); "" when it has none.
    static std::string CodecString(const std::vector<std::uint8_t>& annex_b);

  private:
    Metrics* metrics_;
    std::unique_ptr<X264Encoder> encoder_;
    std::unique_ptr<AVPacket, X264Encoder::PacketFree> packet_;
    std::int64_t pts_ = 0;
    std::string codec_;
};

// The rate factor of a moving frame whose JPEG would have had this quality (the link ladder's
// rungs, server/view_scheduler.cpp): 12 for the interactive default, JPEG 85 (within 2 dB of its
// PSNR, docs/BENCHMARKS.md); rising as the link narrows (32 for JPEG 35).
int H264CrfForJpegQuality(int jpeg_quality);

}  // namespace surlens::server
