#include "server/volume_ops.h"

#include <iostream>
#include <sstream>

#include "renderer/error.h"
#include "renderer/io/reader.h"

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

// Re-throws a reader's error with `shown` in place of the real path (and its folder).
[[noreturn]] void Rethrow(const Error& e, const fs::path& real, const std::string& shown) {
    std::string m = e.what();
    ReplaceAll(&m, real.string(), shown);
    ReplaceAll(&m, real.parent_path().string() + "/", "");
    Fail(e.code(), m);
}

std::shared_ptr<const VolumeEntry> Store(Core& core, Volume&& v, const std::string& name,
                                         const ProgressFn& progress) {
    if (progress) progress(0.7, "storing");
    auto r = core.store.Put(std::move(v), name);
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

io::ReadOptions OptionsFor(const Core& core) {
    io::ReadOptions o;
    o.limits.max_bytes = core.config.max_volume_bytes;
    return o;
}

}  // namespace

std::shared_ptr<const VolumeEntry> LoadFromDataRoot(Core& core, const pb::LoadVolumeRequest& req,
                                                    const ProgressFn& progress) {
    const fs::path path = core.roots.Resolve(req.path());
    if (req.frame() < 0) {
        Fail(ErrorCode::kInvalidArgument,
             "frame: must be 0 or more (got " + std::to_string(req.frame()) + ").");
    }
    io::ReadOptions o = OptionsFor(core);
    o.frame = req.frame();
    o.series_uid = req.series_uid();
    if (progress) progress(0.0, "reading");
    Volume v;
    try {
        v = io::ReadVolume(path, o);
    } catch (const Error& e) {
        Rethrow(e, path, req.path());
    }
    std::string name = path.filename().string();
    if (req.frame() > 0) name += " frame " + std::to_string(req.frame());
    return Store(core, std::move(v), name, progress);
}

void ListSeriesInDataRoot(Core& core, const pb::ListSeriesRequest& req,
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

std::shared_ptr<const VolumeEntry> LoadUploadedFile(Core& core, const fs::path& file,
                                                    const std::string& name) {
    Volume v;
    try {
        v = io::ReadVolume(file, OptionsFor(core));
    } catch (const Error& e) {
        Rethrow(e, file, name);
    }
    return Store(core, std::move(v), name, {});
}

std::shared_ptr<const VolumeEntry> LoadLocalFile(Core& core, const fs::path& file) {
    Volume v = io::ReadVolume(file, OptionsFor(core));
    return Store(core, std::move(v), file.filename().string(), {});
}

}  // namespace surlens::server
