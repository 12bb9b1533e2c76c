// FFmpeg's API as loaded at run time (server/x264.h says why): the functions SurLens calls, as
// pointers filled by dlsym from the libraries whose sonames match the headers compiled against,
// so the ABI is the one these declarations describe. Only for the files that encode video.
#pragma once

#include <string>

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
#include <libavutil/error.h>
#include <libavutil/opt.h>
#include <libswscale/swscale.h>
}

namespace surlens::server {

#define SURLENS_AV_FUNCTIONS(X)                \
    X(kUtil, av_strerror)                      \
    X(kUtil, av_log_set_level)                 \
    X(kUtil, av_malloc)                        \
    X(kUtil, av_free)                          \
    X(kUtil, av_freep)                         \
    X(kUtil, av_dict_set)                      \
    X(kUtil, av_dict_free)                     \
    X(kUtil, av_opt_set)                       \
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
    X(kCodec, av_packet_unref)                 \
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

struct Av {
#define SURLENS_AV_POINTER(lib, name) decltype(&::name) name = nullptr;
    SURLENS_AV_FUNCTIONS(SURLENS_AV_POINTER)
#undef SURLENS_AV_POINTER
};

// The loaded API, or nullptr with `why` (the first library or symbol that is missing). Loaded
// once per process; the libraries stay loaded.
const Av* LoadAv(std::string* why);
// The loaded API; throws kUnavailable "`who`: this daemon cannot encode video: ..." naming the
// Debian packages to install.
const Av& AvApi(const char* who);
// Throws kInternal "`who`: `what`: <FFmpeg's message>" for a negative FFmpeg return code.
void AvCheck(int code, const char* who, const char* what);

}  // namespace surlens::server
