#include "server/x264.h"

#include <dlfcn.h>

#include <algorithm>
#include <mutex>

#include "renderer/cores.h"
#include "renderer/error.h"
#include "server/av_api.h"

namespace surlens::server {

namespace {
enum AvLib { kUtil, kCodec, kFormat, kScale, kAvLibs };
}  // namespace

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

const Av& AvApi(const char* who) {
    std::string why;
    const Av* av = LoadAv(&why);
    if (!av) {
        Fail(ErrorCode::kUnavailable,
             std::string(who) + ": this daemon cannot encode video: " + why +
                 " (install Debian's libavcodec59, libavformat59, libswscale6 and libavutil57).");
    }
    return *av;
}

void AvCheck(int code, const char* who, const char* what) {
    if (code >= 0) return;
    char buf[AV_ERROR_MAX_STRING_SIZE] = {};
    AvApi(who).av_strerror(code, buf, sizeof buf);
    Fail(ErrorCode::kInternal, std::string(who) + ": " + what + ": " + buf);
}

bool X264Available(std::string* why) {
    std::string problem;
    const Av* av = LoadAv(&problem);
    if (av && !av->avcodec_find_encoder_by_name("libx264")) {
        problem = "this libavcodec has no libx264 encoder";
        av = nullptr;
    }
    if (!av && why) *why = problem;
    return av != nullptr;
}

struct X264Encoder::Impl {
    const char* who;
    const Av& av;
    AVCodecContext* codec = nullptr;
    AVFrame* frame = nullptr;
    SwsContext* sws = nullptr;

    explicit Impl(const char* w) : who(w), av(AvApi(w)) {}
    ~Impl() {
        av.sws_freeContext(sws);
        av.av_frame_free(&frame);
        av.avcodec_free_context(&codec);
    }
};

void X264Encoder::PacketFree::operator()(AVPacket* p) const {
    if (p) AvApi("h264").av_packet_free(&p);
}

std::unique_ptr<AVPacket, X264Encoder::PacketFree> X264Encoder::NewPacket() {
    AVPacket* p = AvApi("h264").av_packet_alloc();
    if (!p) throw std::bad_alloc();
    return std::unique_ptr<AVPacket, PacketFree>(p);
}

X264Encoder::X264Encoder(const char* who, const Options& o)
    : impl_(std::make_unique<Impl>(who)), crf_(std::clamp(o.crf, 0, 51)) {
    if (o.width < 16 || o.height < 16 || o.width % 2 || o.height % 2 || o.width > 8192 ||
        o.height > 8192) {
        Fail(ErrorCode::kInvalidArgument,
             std::string(who) +
                 ": frames must be 16 to 8192 pixels wide and high, in even numbers; got " +
                 std::to_string(o.width) + " x " + std::to_string(o.height) + ".");
    }
    Impl& m = *impl_;
    const Av& av = m.av;
    const AVCodec* h264 = av.avcodec_find_encoder_by_name("libx264");
    if (!h264) {
        Fail(ErrorCode::kUnavailable,
             std::string(who) + ": this daemon's libavcodec has no libx264 H.264 encoder.");
    }
    m.codec = av.avcodec_alloc_context3(h264);
    m.frame = av.av_frame_alloc();
    if (!m.codec || !m.frame) throw std::bad_alloc();
    AVCodecContext* c = m.codec;
    const int fps = std::clamp(o.fps, 1, 240);
    c->width = o.width;
    c->height = o.height;
    c->time_base = AVRational{1, fps};
    c->framerate = AVRational{fps, 1};
    c->pix_fmt = AV_PIX_FMT_YUV420P;
    c->gop_size = std::max(1, o.gop);
    c->color_range = AVCOL_RANGE_MPEG;
    c->colorspace = AVCOL_SPC_BT709;
    c->color_primaries = AVCOL_PRI_BT709;
    c->color_trc = AVCOL_TRC_BT709;
    c->thread_count = std::clamp(UsableCoreCount(), 1, 4);
    if (o.global_header) c->flags |= AV_CODEC_FLAG_GLOBAL_HEADER;
    AVDictionary* options = nullptr;
    av.av_dict_set(&options, "preset", o.preset, 0);
    if (o.zero_latency) av.av_dict_set(&options, "tune", "zerolatency", 0);
    av.av_dict_set(&options, "crf", std::to_string(crf_).c_str(), 0);
    const int opened = av.avcodec_open2(c, h264, &options);
    av.av_dict_free(&options);
    AvCheck(opened, who, "opening libx264");

    m.frame->format = c->pix_fmt;
    m.frame->width = o.width;
    m.frame->height = o.height;
    AvCheck(av.av_frame_get_buffer(m.frame, 0), who, "a frame buffer");
    m.sws = av.sws_getContext(o.width, o.height, AV_PIX_FMT_RGBA, o.width, o.height,
                              AV_PIX_FMT_YUV420P, SWS_BICUBIC, nullptr, nullptr, nullptr);
    if (!m.sws) Fail(ErrorCode::kInternal, std::string(who) + ": no RGBA to YUV 4:2:0 converter.");
    // Full-range RGB in, BT.709 limited range out (what the stream's colour tags say).
    av.sws_setColorspaceDetails(m.sws, av.sws_getCoefficients(SWS_CS_ITU709), 1,
                                av.sws_getCoefficients(SWS_CS_ITU709), 0, 0, 1 << 16, 1 << 16);
}

X264Encoder::~X264Encoder() = default;

AVCodecContext* X264Encoder::context() const { return impl_->codec; }
int X264Encoder::width() const { return impl_->codec->width; }
int X264Encoder::height() const { return impl_->codec->height; }
std::string X264Encoder::name() const { return impl_->codec->codec->name; }

void X264Encoder::Send(const Image& img, std::int64_t pts) {
    Impl& m = *impl_;
    if (img.width != m.codec->width || img.height != m.codec->height || !img.Valid()) {
        Fail(ErrorCode::kInternal, std::string(m.who) + ": a frame of the wrong size.");
    }
    AvCheck(m.av.av_frame_make_writable(m.frame), m.who, "a writable frame");
    const std::uint8_t* src[1] = {img.rgba.data()};
    const int stride[1] = {static_cast<int>(img.RowBytes())};
    m.av.sws_scale(m.sws, src, stride, 0, img.height, m.frame->data, m.frame->linesize);
    m.frame->pts = pts;
    AvCheck(m.av.avcodec_send_frame(m.codec, m.frame), m.who, "encoding");
}

void X264Encoder::Flush() {
    AvCheck(impl_->av.avcodec_send_frame(impl_->codec, nullptr), impl_->who,
            "flushing the encoder");
}

bool X264Encoder::Receive(AVPacket* packet) {
    const int r = impl_->av.avcodec_receive_packet(impl_->codec, packet);
    if (r == AVERROR(EAGAIN) || r == AVERROR_EOF) return false;
    AvCheck(r, impl_->who, "encoding");
    return true;
}

void X264Encoder::SetCrf(int crf) {
    crf = std::clamp(crf, 0, 51);
    if (crf == crf_) return;
    // libavcodec's libx264 wrapper compares its "crf" option with x264's before every frame and
    // reconfigures the encoder when they differ.
    AvCheck(impl_->av.av_opt_set(impl_->codec->priv_data, "crf", std::to_string(crf).c_str(), 0),
            impl_->who, "a new rate factor");
    crf_ = crf;
}

}  // namespace surlens::server
