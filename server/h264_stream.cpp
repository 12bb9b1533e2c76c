#include "server/h264_stream.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>

#include "renderer/error.h"
#include "server/av_api.h"

namespace surlens::server {

namespace {

constexpr const char* kWho = "h264";
// "veryfast" with zero latency: the preset measured in docs/BENCHMARKS.md ("H.264 frames").
constexpr const char* kPreset = "veryfast";
// Frames between key frames: a decoder that lost its state recovers within this many.
constexpr int kGop = 300;

}  // namespace

H264Stream::H264Stream(Metrics* metrics) : metrics_(metrics) {}
H264Stream::~H264Stream() { Reset(); }

void H264Stream::Reset() {
    if (encoder_ && metrics_) metrics_->H264EncoderClosed();
    encoder_.reset();
    codec_.clear();
}

int H264CrfForJpegQuality(int jpeg_quality) {
    // docs/BENCHMARKS.md, "H.264 frames through the daemon": at CRF 12 a 1080p view's moving
    // frame is within 2 dB of JPEG 85's PSNR against the still, at a quarter of its bytes; lower
    // rungs of the ladder coarsen about as JPEG's do.
    const int q = std::clamp(jpeg_quality, 1, 100);
    return std::clamp(static_cast<int>(std::lround(12.0 + (85 - q) * 0.4)), 10, 51);
}

std::string H264Stream::CodecString(const std::vector<std::uint8_t>& b) {
    for (std::size_t i = 0; i + 7 < b.size(); ++i) {
        if (b[i] != 0 || b[i + 1] != 0 || b[i + 2] != 1) continue;
        if ((b[i + 3] & 0x1f) != 7) continue;  // not an SPS
        char out[16];
        std::snprintf(out, sizeof out, "avc1.%02x%02x%02x", b[i + 4], b[i + 5], b[i + 6]);
        return out;
    }
    return "";
}

H264Stream::Packet H264Stream::Encode(const Image& frame, int crf) {
    const auto t0 = std::chrono::steady_clock::now();
    if (encoder_ && (encoder_->width() != frame.width || encoder_->height() != frame.height)) {
        Reset();
    }
    Packet out;
    try {
        if (!encoder_) {
            X264Encoder::Options o;
            o.width = frame.width;
            o.height = frame.height;
            o.fps = 60;
            o.crf = crf;
            o.preset = kPreset;
            o.zero_latency = true;
            o.gop = kGop;
            encoder_ = std::make_unique<X264Encoder>(kWho, o);
            if (metrics_) metrics_->H264EncoderOpened();
            if (!packet_) packet_ = X264Encoder::NewPacket();
            pts_ = 0;
        }
        encoder_->SetCrf(crf);
        encoder_->Send(frame, pts_++);
        // Zero latency: the frame's access unit is ready now, and it is the only one.
        int packets = 0;
        while (encoder_->Receive(packet_.get())) {
            out.bytes.insert(out.bytes.end(), packet_->data,
                             packet_->data + static_cast<std::size_t>(packet_->size));
            out.key = out.key || (packet_->flags & AV_PKT_FLAG_KEY) != 0;
            AvApi(kWho).av_packet_unref(packet_.get());
            ++packets;
        }
        if (packets == 0) {
            Fail(ErrorCode::kInternal, "h264: the encoder held a frame back (it must not).");
        }
    } catch (...) {
        Reset();
        throw;
    }
    if (out.key) {
        const std::string codec = CodecString(out.bytes);
        if (!codec.empty()) codec_ = codec;
    }
    out.codec = codec_;
    out.crf = encoder_->crf();
    out.encode_ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    return out;
}

}  // namespace surlens::server
