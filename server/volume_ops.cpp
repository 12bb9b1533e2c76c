#include "server/volume_ops.h"

#include <cctype>
#include <iostream>
#include <sstream>

#include "renderer/error.h"
#include "renderer/io/formats.h"
#include "renderer/io/reader.h"
#include "renderer/io/source.h"
#include "server/errors.h"

namespace surlens::server {

namespace fs = std::filesystem;

namespace {

void ReplaceAll(std::string* s, const std::string& from, const std::string& to) {
    if (from.empty()) return;
    for (std::size_t pos = s->find(from); pos != std::string::npos;
         pos = s->find(from, pos + to.size())) {
        s->replace(pos, from.size(), to);
    }
}

// Re-throws a reader's error with `shown` in place of the real path (and its folder), and
// without `hidden_prefix` (a temporary file's unique prefix, e.g. "9fac95d40a7d8d04-").
[[noreturn]] void Rethrow(const Error& e, const fs::path& real, const std::string& shown,
                          const std::string& hidden_prefix = "") {
    std::string m = e.what();
    ReplaceAll(&m, real.string(), shown);
    ReplaceAll(&m, real.parent_path().string() + "/", "");
    if (!hidden_prefix.empty()) {
        ReplaceAll(&m, real.filename().string(), shown);
        ReplaceAll(&m, hidden_prefix, "");
    }
    Fail(e.code(), m);
}

std::shared_ptr<const VolumeEntry> Store(DaemonContext& core, Volume&& v, const std::string& name,
                                         const ProgressFn& progress,
                                         const std::string& frame_group = "") {
    if (progress) progress(0.7, "storing");
    auto r = core.store.Put(std::move(v), name, frame_group);
    const auto& h = r.entry->header;
    // Ids and sizes only: names may carry patient identifiers.
    std::ostringstream log;
    log << "surlens-server: volume " << r.entry->id << " " << h.dims[0] << "x" << h.dims[1] << "x"
        << h.dims[2] << " " << ScalarTypeName(h.type) << " " << r.entry->native_bytes << " bytes"
        << (r.created ? " stored" : " already stored") << "\n";
    std::cerr << log.str();
    if (progress) progress(1.0, "done");
    return r.entry;
}

io::ReadOptions OptionsFor(const DaemonContext& core) {
    io::ReadOptions o;
    o.limits.max_bytes = core.config.max_volume_bytes;
    return o;
}

std::uint32_t U32(std::string_view b, std::size_t at, bool big_endian) {
    std::uint32_t v = 0;
    for (std::size_t i = 0; i < 4; ++i) {
        const auto byte = static_cast<std::uint32_t>(static_cast<unsigned char>(b[at + i]));
        v |= byte << (8 * (big_endian ? 3 - i : i));
    }
    return v;
}

bool TextHeader(std::string_view head) {
    for (char ch : head) {
        const auto c = static_cast<unsigned char>(ch);
        if (c < 0x20 && c != '\n' && c != '\r' && c != '\t') return false;
    }
    return true;
}

}  // namespace

void CheckUploadHead(const std::string& name, std::string_view head) {
    const std::string ext = io::LowerExtension(fs::path(name));
    const std::string shown = Excerpt(name, 80);
    auto refuse = [&](const char* format) {
        Fail(ErrorCode::kInvalidArgument, "upload '" + shown + "': the first bytes are not " +
                                              format + "; check the file and its extension.");
    };
    const io::VolumeExtension* format = io::FindVolumeExtension(ext);
    if (!format || format->format == io::VolumeFormat::kRaw) {
        Fail(ErrorCode::kInvalidArgument, "upload '" + shown + "': no reader for '." +
                                              Excerpt(ext, 20) + "' files; upload " +
                                              io::kReadableExtensions + " or .dcm.");
    }
    if (format->gzip) {
        if (head.size() >= 2 && (static_cast<unsigned char>(head[0]) != 0x1f ||
                                 static_cast<unsigned char>(head[1]) != 0x8b)) {
            refuse("gzip data (a .gz file starts with 1f 8b)");
        }
        return;
    }
    switch (format->format) {
        case io::VolumeFormat::kNifti: {
            if (ext == "img") return;  // an Analyze pair's voxels: any bytes
            if (head.size() < 4) return;
            const auto le = U32(head, 0, false), be = U32(head, 0, true);
            if (le != 348 && le != 540 && be != 348 && be != 540) {
                refuse("a NIfTI or Analyze header");
            }
            return;
        }
        case io::VolumeFormat::kDicom: {
            if (head.size() < kUploadHeadBytes) return;
            const bool preamble = head.substr(128, 4) == "DICM";
            const auto g = static_cast<unsigned char>(head[0]);
            const bool bare = (g == 0x02 || g == 0x08) && head[1] == 0;  // no preamble
            if (!preamble && !bare) refuse("DICOM (no \"DICM\" at byte 128)");
            return;
        }
        case io::VolumeFormat::kMetaImage:
            if (!TextHeader(head.substr(0, std::min<std::size_t>(head.size(), 64)))) {
                refuse("a MetaImage text header");
            }
            return;
        case io::VolumeFormat::kVti: {
            std::size_t i = 0;
            if (head.substr(0, 3) == "\xEF\xBB\xBF") i = 3;
            while (i < head.size() && std::isspace(static_cast<unsigned char>(head[i]))) ++i;
            if (i < head.size() && head[i] != '<') refuse("VTK XML");
            return;
        }
        case io::VolumeFormat::kRaw:
            return;  // refused above
    }
}

std::shared_ptr<const VolumeEntry> LoadFromDataRoot(DaemonContext& core,
                                                    const pb::LoadVolumeRequest& req,
                                                    const ProgressFn& progress) {
    const fs::path path = core.roots.Resolve(req.path());
    if (req.frame() < 0) {
        Fail(ErrorCode::kInvalidArgument,
             "frame: must be 0 or more (got " + std::to_string(req.frame()) + ").");
    }
    io::ReadOptions o = OptionsFor(core);
    o.series_uid = req.series_uid();
    const auto read = [&](std::int64_t frame) {
        o.frame = frame;
        try {
            return io::ReadVolume(path, o);
        } catch (const Error& e) {
            Rethrow(e, path, req.path());
        }
    };
    const auto name = [&](std::int64_t frame) {
        std::string n = path.filename().string();
        if (frame > 0) n += " frame " + std::to_string(frame);
        return n;
    };
    if (progress) progress(0.0, "reading");
    Volume v = read(req.frame());
    if (!req.all_frames() || v.frames <= 1)
        return Store(core, std::move(v), name(req.frame()), progress);

    // Every frame, each a volume, grouped under the content id of frame 0.
    const std::int64_t frames = v.frames;
    if (frames > kMaxFramesPerLoad) {
        Fail(ErrorCode::kInvalidArgument, req.path() + " holds " + std::to_string(frames) +
                                              " frames; all_frames loads at most " +
                                              std::to_string(kMaxFramesPerLoad) +
                                              " (load frames one by one with `frame`).");
    }
    if (static_cast<double>(v.data.size()) * static_cast<double>(frames) >
        static_cast<double>(core.config.max_volume_bytes)) {
        Fail(ErrorCode::kResourceExhausted, "all_frames: " + std::to_string(frames) +
                                                " frames of " + std::to_string(v.data.size()) +
                                                " bytes are over --max-volume-bytes together; "
                                                "load frames one by one with `frame`.");
    }
    if (req.frame() >= frames) {
        Fail(ErrorCode::kInvalidArgument, "frame: the file holds " + std::to_string(frames) +
                                              " frames (0 to " + std::to_string(frames - 1) + ").");
    }
    const std::int64_t asked = req.frame();
    Volume first = asked == 0 ? std::move(v) : read(0);
    const std::string group = ContentId(first);
    std::shared_ptr<const VolumeEntry> answer;
    for (std::int64_t f = 0; f < frames; ++f) {
        if (progress)
            progress(0.9 * static_cast<double>(f) / static_cast<double>(frames), "frames");
        Volume frame = f == 0 ? std::move(first) : f == asked ? std::move(v) : read(f);
        auto entry = Store(core, std::move(frame), name(f), {}, group);
        if (f == asked) answer = entry;
    }
    if (progress) progress(1.0, "done");
    return answer;
}

void ListSeriesInDataRoot(DaemonContext& core, const pb::ListSeriesRequest& req,
                          pb::ListSeriesResponse* out) {
    const fs::path path = core.roots.Resolve(req.path());
    std::vector<io::DicomSeriesInfo> list;
    try {
        list = io::ListDicomSeries(path, OptionsFor(core));
    } catch (const Error& e) {
        Rethrow(e, path, req.path());
    }
    for (const auto& s : list) ToProto(s, out->add_series());
}

std::shared_ptr<const VolumeEntry> LoadUploadedFile(DaemonContext& core, const fs::path& file,
                                                    const std::string& name) {
    io::ReadOptions o = OptionsFor(core);
    o.label_sidecars = false;  // the spool folder holds other clients' files, not this one's tables
    Volume v;
    try {
        v = io::ReadVolume(file, o);
    } catch (const Error& e) {
        // Upload spool names are "<unique hex>-<safe name>" (volume_service.cpp).
        const std::string base = file.filename().string();
        const auto dash = base.find('-');
        Rethrow(e, file, name, dash == std::string::npos ? "" : base.substr(0, dash + 1));
    }
    return Store(core, std::move(v), name, {});
}

std::shared_ptr<const VolumeEntry> LoadLocalFile(DaemonContext& core, const fs::path& file) {
    Volume v = io::ReadVolume(file, OptionsFor(core));
    return Store(core, std::move(v), file.filename().string(), {});
}

}  // namespace surlens::server
