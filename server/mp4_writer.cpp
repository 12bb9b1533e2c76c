#include "server/mp4_writer.h"

#include <dlfcn.h>

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <mutex>
#include <thread>

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
#include <libavutil/error.h>
#include <libavutil/opt.h>
#include <libswscale/swscale.h>
}

#include "renderer/error.h"

namespace surlens::server {

namespace {

// FFmpeg is loaded when the first movie is made, as nvJPEG is (cuda/nvjpeg.h): the daemon starts
// and serves without it, and its ~200 libraries (every codec libavcodec links) are mapped only
// into a daemon that makes movies. The sonames are those of the headers compiled against, so the
// ABI is the one these declarations describe.
#define SURLENS_AV_FUNCTIONS(X)                \
    X(kUtil, av_strerror)                      \
    X(kUtil, av_log_set_level)                 \
    X(kUtil, av_malloc)                        \
    X(kUtil, av_free)                          \
    X(kUtil, av_freep)                         \
    X(kUtil, av_dict_set)                      \
    X(kUtil, av_dict_free)                     \
    X(kUtil, av_frame_alloc)                   \
    X(kUtil, av_frame_free)                    \
    X(kUtil, av_frame_get_buffer)              \
    X(kUtil, av_frame_make_writable)           \
    X(kCodec, avcodec_find_encoder_by_name)    \
    X(kCodec, avcodec_alloc_context3)          \
    X(kCodec, avcodec_free_context)            \
    X(kCodec, avcodec_open2)                   \
    X(kCodec, avcodec_parameters_from_context) \
    X(kCodec, avcodec_send_frame)              \
    X(kCodec, avcodec_receive_packet)          \
    X(kCodec, av_packet_alloc)                 \
    X(kCodec, av_packet_free)                  \
    X(kCodec, av_packet_rescale_ts)            \
    X(kFormat, avformat_alloc_output_context2) \
    X(kFormat, avformat_free_context)          \
    X(kFormat, avformat_new_stream)            \
    X(kFormat, avformat_write_header)          \
    X(kFormat, av_interleaved_write_frame)     \
    X(kFormat, av_write_trailer)               \
    X(kFormat, avio_alloc_context)             \
    X(kFormat, avio_context_free)              \
    X(kFormat, avio_flush)                     \
    X(kScale, sws_getContext)                  \
    X(kScale, sws_freeContext)                 \
    X(kScale, sws_scale)                       \
    X(kScale, sws_setColorspaceDetails)        \
    X(kScale, sws_getCoefficients)

enum AvLib { kUtil, kCodec, kFormat, kScale, kAvLibs };

struct Av {
#define SURLENS_AV_POINTER(lib, name) decltype(&::name) name = nullptr;
    SURLENS_AV_FUNCTIONS(SURLENS_AV_POINTER)
#undef SURLENS_AV_POINTER
};

// The loaded API, or nullptr with `why` (the first library or symbol that is missing). Loaded
// once per process; the libraries stay loaded.
const Av* LoadAv(std::string* why) {
    static std::once_flag once;
    static Av av;
    static const Av* loaded = nullptr;
    static std::string problem;
    std::call_once(once, [] {
        const std::string names[kAvLibs] = {
            "libavutil.so." + std::to_string(LIBAVUTIL_VERSION_MAJOR),
            "libavcodec.so." + std::to_string(LIBAVCODEC_VERSION_MAJOR),
            "libavformat.so." + std::to_string(LIBAVFORMAT_VERSION_MAJOR),
            "libswscale.so." + std::to_string(LIBSWSCALE_VERSION_MAJOR)};
        void* libs[kAvLibs] = {};
        for (int i = 0; i < kAvLibs; ++i) {
            libs[i] = dlopen(names[i].c_str(), RTLD_NOW | RTLD_LOCAL);
            if (!libs[i]) {
                problem = names[i] + " could not be loaded";
                return;
            }
        }
#define SURLENS_AV_LOAD(lib, name)                                          \
    av.name = reinterpret_cast<decltype(&::name)>(dlsym(libs[lib], #name)); \
    if (!av.name) {                                                         \
        problem = std::string(#name) + " is missing from " + names[lib];    \
        return;                                                             \
    }
        SURLENS_AV_FUNCTIONS(SURLENS_AV_LOAD)
#undef SURLENS_AV_LOAD
        av.av_log_set_level(AV_LOG_ERROR);
        loaded = &av;
    });
    if (!loaded && why) *why = problem;
    return loaded;
}

const Av& Api() {
    std::string why;
    const Av* av = LoadAv(&why);
    if (!av) {
        Fail(ErrorCode::kUnavailable,
             "movie: this daemon cannot encode movies: " + why +
                 " (install Debian's libavcodec59, libavformat59, libswscale6 and libavutil57).");
    }
    return *av;
}

std::string AvError(int code) {
    char buf[AV_ERROR_MAX_STRING_SIZE] = {};
    Api().av_strerror(code, buf, sizeof buf);
    return buf;
}

void Check(int code, const char* what) {
    if (code < 0) Fail(ErrorCode::kInternal, std::string("movie: ") + what + ": " + AvError(code));
}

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
    const Av& av = Api();
    MemoryFile file;
    AVFormatContext* format = nullptr;
    AVIOContext* io = nullptr;
    AVCodecContext* codec = nullptr;
    AVStream* stream = nullptr;
    AVFrame* frame = nullptr;
    AVPacket* packet = nullptr;
    SwsContext* sws = nullptr;
    bool finished = false;

    ~Impl() {
        av.sws_freeContext(sws);
        av.av_packet_free(&packet);
        av.av_frame_free(&frame);
        av.avcodec_free_context(&codec);
        if (format) av.avformat_free_context(format);
        if (io) {
            av.av_freep(&io->buffer);
            av.avio_context_free(&io);
        }
    }

    // Writes what the encoder has ready.
    void Drain() {
        for (;;) {
            const int r = av.avcodec_receive_packet(codec, packet);
            if (r == AVERROR(EAGAIN) || r == AVERROR_EOF) return;
            Check(r, "encoding");
            // Every frame lasts one tick: without it the MP4's last sample has no duration and
            // players (and ffprobe) drop it.
            packet->duration = 1;
            av.av_packet_rescale_ts(packet, codec->time_base, stream->time_base);
            packet->stream_index = stream->index;
            Check(av.av_interleaved_write_frame(format, packet), "writing a frame");
        }
    }
};

Mp4Writer::Mp4Writer(int width, int height, int fps, int crf) : impl_(std::make_unique<Impl>()) {
    if (width < 16 || height < 16 || width % 2 || height % 2 || width > 8192 || height > 8192) {
        Fail(ErrorCode::kInvalidArgument,
             "movie: frames must be 16 to 8192 pixels wide and high, in even numbers; got " +
                 std::to_string(width) + " x " + std::to_string(height) + ".");
    }
    if (fps < 1 || fps > 60) {
        Fail(ErrorCode::kInvalidArgument, "movie: fps must be 1 to 60.");
    }
    Impl& m = *impl_;
    const Av& av = m.av;
    const AVCodec* h264 = av.avcodec_find_encoder_by_name("libx264");
    if (!h264) {
        Fail(ErrorCode::kUnavailable,
             "movie: this daemon's libavcodec has no libx264 H.264 encoder.");
    }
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
    m.codec = av.avcodec_alloc_context3(h264);
    m.frame = av.av_frame_alloc();
    m.packet = av.av_packet_alloc();
    if (!m.stream || !m.codec || !m.frame || !m.packet) throw std::bad_alloc();
    AVCodecContext* c = m.codec;
    c->width = width;
    c->height = height;
    c->time_base = AVRational{1, fps};
    c->framerate = AVRational{fps, 1};
    c->pix_fmt = AV_PIX_FMT_YUV420P;
    c->gop_size = fps;  // a key frame a second: players can seek
    c->color_range = AVCOL_RANGE_MPEG;
    c->colorspace = AVCOL_SPC_BT709;
    c->color_primaries = AVCOL_PRI_BT709;
    c->color_trc = AVCOL_TRC_BT709;
    c->thread_count = static_cast<int>(std::clamp(std::thread::hardware_concurrency(), 1u, 4u));
    if (m.format->oformat->flags & AVFMT_GLOBALHEADER) c->flags |= AV_CODEC_FLAG_GLOBAL_HEADER;
    AVDictionary* options = nullptr;
    av.av_dict_set(&options, "preset", "medium", 0);
    av.av_dict_set(&options, "crf", std::to_string(std::clamp(crf, 0, 51)).c_str(), 0);
    const int opened = av.avcodec_open2(c, h264, &options);
    av.av_dict_free(&options);
    Check(opened, "opening libx264");
    Check(av.avcodec_parameters_from_context(m.stream->codecpar, c), "the stream's parameters");
    m.stream->time_base = c->time_base;

    m.frame->format = c->pix_fmt;
    m.frame->width = width;
    m.frame->height = height;
    Check(av.av_frame_get_buffer(m.frame, 0), "a frame buffer");
    m.sws = av.sws_getContext(width, height, AV_PIX_FMT_RGBA, width, height, AV_PIX_FMT_YUV420P,
                              SWS_BICUBIC, nullptr, nullptr, nullptr);
    if (!m.sws) Fail(ErrorCode::kInternal, "movie: no RGBA to YUV 4:2:0 converter.");
    // Full-range RGB in, BT.709 limited range out (what the stream's colour tags say).
    av.sws_setColorspaceDetails(m.sws, av.sws_getCoefficients(SWS_CS_ITU709), 1,
                                av.sws_getCoefficients(SWS_CS_ITU709), 0, 0, 1 << 16, 1 << 16);
    Check(av.avformat_write_header(m.format, nullptr), "the MP4 header");
}

Mp4Writer::~Mp4Writer() = default;

std::string Mp4Writer::encoder() const { return impl_->codec->codec->name; }

void Mp4Writer::Add(const Image& img) {
    Impl& m = *impl_;
    if (m.finished) Fail(ErrorCode::kInternal, "movie: a frame after the end.");
    if (img.width != m.codec->width || img.height != m.codec->height || !img.Valid()) {
        Fail(ErrorCode::kInternal, "movie: a frame of the wrong size.");
    }
    Check(m.av.av_frame_make_writable(m.frame), "a writable frame");
    const std::uint8_t* src[1] = {img.rgba.data()};
    const int stride[1] = {static_cast<int>(img.RowBytes())};
    m.av.sws_scale(m.sws, src, stride, 0, img.height, m.frame->data, m.frame->linesize);
    m.frame->pts = frames_;
    Check(m.av.avcodec_send_frame(m.codec, m.frame), "encoding");
    m.Drain();
    ++frames_;
}

std::string Mp4Writer::Finish() {
    Impl& m = *impl_;
    if (m.finished) Fail(ErrorCode::kInternal, "movie: finished twice.");
    m.finished = true;
    Check(m.av.avcodec_send_frame(m.codec, nullptr), "flushing the encoder");
    m.Drain();
    Check(m.av.av_write_trailer(m.format), "the MP4 index");
    m.av.avio_flush(m.io);
    return std::move(m.file.bytes);
}

}  // namespace surlens::server
