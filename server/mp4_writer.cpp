#include "server/mp4_writer.h"

#include <cstdio>
#include <cstring>

#include "renderer/error.h"
#include "server/av_api.h"
#include "server/x264.h"

namespace surlens::server {

namespace {

constexpr const char* kWho = "movie";

void Check(int code, const char* what) { AvCheck(code, kWho, what); }

// The MP4 muxer seeks back to fill in sizes, so the output is a seekable memory file.
struct MemoryFile {
    std::string bytes;
    std::size_t pos = 0;
};

#if LIBAVFORMAT_VERSION_MAJOR >= 61
int WritePacket(void* opaque, const std::uint8_t* buf, int size) {
#else
int WritePacket(void* opaque, std::uint8_t* buf, int size) {
#endif
    auto* f = static_cast<MemoryFile*>(opaque);
    const auto n = static_cast<std::size_t>(size);
    if (f->pos + n > f->bytes.size()) f->bytes.resize(f->pos + n);
    std::memcpy(f->bytes.data() + f->pos, buf, n);
    f->pos += n;
    return size;
}

std::int64_t Seek(void* opaque, std::int64_t offset, int whence) {
    auto* f = static_cast<MemoryFile*>(opaque);
    const auto size = static_cast<std::int64_t>(f->bytes.size());
    std::int64_t to = 0;
    switch (whence & ~AVSEEK_FORCE) {
        case AVSEEK_SIZE:
            return size;
        case SEEK_SET:
            to = offset;
            break;
        case SEEK_CUR:
            to = static_cast<std::int64_t>(f->pos) + offset;
            break;
        case SEEK_END:
            to = size + offset;
            break;
        default:
            return AVERROR(EINVAL);
    }
    if (to < 0) return AVERROR(EINVAL);
    f->pos = static_cast<std::size_t>(to);
    return to;
}

}  // namespace

struct Mp4Writer::Impl {
    const Av& av = AvApi(kWho);
    MemoryFile file;
    AVFormatContext* format = nullptr;
    AVIOContext* io = nullptr;
    AVStream* stream = nullptr;
    std::unique_ptr<X264Encoder> encoder;
    std::unique_ptr<AVPacket, X264Encoder::PacketFree> packet = X264Encoder::NewPacket();
    bool finished = false;

    ~Impl() {
        encoder.reset();
        if (format) av.avformat_free_context(format);
        if (io) {
            av.av_freep(&io->buffer);
            av.avio_context_free(&io);
        }
    }

    // Writes what the encoder has ready.
    void Drain() {
        AVCodecContext* codec = encoder->context();
        while (encoder->Receive(packet.get())) {
            // Every frame lasts one tick: without it the MP4's last sample has no duration and
            // players (and ffprobe) drop it.
            packet->duration = 1;
            av.av_packet_rescale_ts(packet.get(), codec->time_base, stream->time_base);
            packet->stream_index = stream->index;
            Check(av.av_interleaved_write_frame(format, packet.get()), "writing a frame");
        }
    }
};

Mp4Writer::Mp4Writer(int width, int height, int fps, int crf) : impl_(std::make_unique<Impl>()) {
    if (fps < 1 || fps > 60) {
        Fail(ErrorCode::kInvalidArgument, "movie: fps must be 1 to 60.");
    }
    Impl& m = *impl_;
    const Av& av = m.av;
    Check(av.avformat_alloc_output_context2(&m.format, nullptr, "mp4", nullptr), "the MP4 muxer");
    constexpr int kIoBuffer = 1 << 16;
    auto* buf = static_cast<unsigned char*>(av.av_malloc(kIoBuffer));
    if (!buf) throw std::bad_alloc();
    m.io = av.avio_alloc_context(buf, kIoBuffer, 1, &m.file, nullptr, WritePacket, Seek);
    if (!m.io) {
        av.av_free(buf);
        throw std::bad_alloc();
    }
    m.format->pb = m.io;
    m.format->flags |= AVFMT_FLAG_CUSTOM_IO;

    m.stream = av.avformat_new_stream(m.format, nullptr);
    if (!m.stream) throw std::bad_alloc();
    X264Encoder::Options o;
    o.width = width;
    o.height = height;
    o.fps = fps;
    o.crf = crf;
    o.preset = "medium";
    o.gop = fps;  // a key frame a second: players can seek
    o.global_header = (m.format->oformat->flags & AVFMT_GLOBALHEADER) != 0;
    m.encoder = std::make_unique<X264Encoder>(kWho, o);
    AVCodecContext* c = m.encoder->context();
    Check(av.avcodec_parameters_from_context(m.stream->codecpar, c), "the stream's parameters");
    m.stream->time_base = c->time_base;
    Check(av.avformat_write_header(m.format, nullptr), "the MP4 header");
}

Mp4Writer::~Mp4Writer() = default;

std::string Mp4Writer::encoder() const { return impl_->encoder->name(); }

void Mp4Writer::Add(const Image& img) {
    Impl& m = *impl_;
    if (m.finished) Fail(ErrorCode::kInternal, "movie: a frame after the end.");
    m.encoder->Send(img, frames_);
    m.Drain();
    ++frames_;
}

std::string Mp4Writer::Finish() {
    Impl& m = *impl_;
    if (m.finished) Fail(ErrorCode::kInternal, "movie: finished twice.");
    m.finished = true;
    m.encoder->Flush();
    m.Drain();
    Check(m.av.av_write_trailer(m.format), "the MP4 index");
    m.av.avio_flush(m.io);
    return std::move(m.file.bytes);
}

}  // namespace surlens::server
