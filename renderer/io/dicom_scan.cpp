// DICOM reader (renderer/io/dicom_internal.h): the header pass over a file or a folder.
#include <sys/stat.h>

#include <algorithm>
#include <cstddef>
#include <filesystem>
#include <new>
#include <set>
#include <string>
#include <system_error>
#include <utility>
#include <vector>

#include "renderer/error.h"
#include "renderer/io/dicom_internal.h"

namespace surlens::io::dicom {

namespace {

// Bounds of a folder scan.
constexpr std::size_t kMaxFiles = 100000;        // regular files under the folder
constexpr std::size_t kMaxDirEntries = 1000000;  // directory entries visited in all
constexpr int kMaxDepth = 32;                    // folder nesting

// ---------------------------------------------------------------------------------------------
// Folder scan: bounded, follows symbolic links but visits every folder and file once.

struct FileScan {
    std::vector<fs::path> files;
    std::size_t loops = 0;     // folders reached twice (symbolic link loops)
    std::size_t too_deep = 0;  // folders below kMaxDepth, not entered
};

FileScan CollectFiles(const fs::path& root) {
    FileScan scan;
    std::set<std::pair<dev_t, ino_t>> seen_dirs, seen_files;
    struct stat st {};
    if (::stat(root.c_str(), &st) == 0) seen_dirs.insert({st.st_dev, st.st_ino});
    std::vector<std::pair<fs::path, int>> pending{{root, 0}};
    std::size_t entries = 0;
    while (!pending.empty()) {
        const auto [dir, depth] = pending.back();
        pending.pop_back();
        std::error_code ec;
        fs::directory_iterator it(dir, fs::directory_options::skip_permission_denied, ec);
        for (; !ec && it != fs::directory_iterator(); it.increment(ec)) {
            if (++entries > kMaxDirEntries) {
                Fail(ErrorCode::kResourceExhausted,
                     root.string() + ": more than " + std::to_string(kMaxDirEntries) +
                         " folder entries; point SurLens at the folder of one series.");
            }
            const fs::path& p = it->path();
            if (::stat(p.c_str(), &st) != 0) continue;  // dangling link, vanished file
            if (S_ISDIR(st.st_mode)) {
                if (!seen_dirs.insert({st.st_dev, st.st_ino}).second) {
                    ++scan.loops;
                } else if (depth + 1 > kMaxDepth) {
                    ++scan.too_deep;
                } else {
                    pending.push_back({p, depth + 1});
                }
            } else if (S_ISREG(st.st_mode)) {
                if (!seen_files.insert({st.st_dev, st.st_ino}).second) continue;
                scan.files.push_back(p);
                if (scan.files.size() > kMaxFiles) {
                    Fail(ErrorCode::kResourceExhausted,
                         root.string() + ": more than " + std::to_string(kMaxFiles) +
                             " files; point SurLens at the folder of one series.");
                }
            }
        }
    }
    std::sort(scan.files.begin(), scan.files.end());
    return scan;
}

std::string Display(const Scan& scan, const fs::path& p) {
    if (!scan.folder) return p.string();
    const fs::path rel = p.lexically_relative(scan.root);
    return rel.empty() ? p.string() : rel.string();
}

}  // namespace

Scan ScanDicom(const fs::path& path, const ReadOptions& options,
               std::vector<std::string>* warnings_out) {
    InitDcmtk();
    std::error_code ec;
    if (!fs::exists(path, ec)) {
        Fail(ErrorCode::kNotFound, path.string() + ": no such file or folder.");
    }
    Scan scan;
    scan.root = path;
    scan.folder = fs::is_directory(path, ec);
    std::vector<std::string>& warnings = *warnings_out;
    if (!scan.folder && !fs::is_regular_file(path, ec)) {
        Fail(ErrorCode::kInvalidArgument,
             path.string() + ": neither a folder nor a regular file; nothing to read as DICOM.");
    }

    try {
        if (scan.folder) {
            const FileScan files = CollectFiles(path);
            if (files.loops > 0) {
                warnings.push_back(path.string() + ": " + std::to_string(files.loops) +
                                   " folder(s) reached again through symbolic links were "
                                   "visited once.");
            }
            if (files.too_deep > 0) {
                warnings.push_back(path.string() + ": " + std::to_string(files.too_deep) +
                                   " folder(s) nested deeper than " + std::to_string(kMaxDepth) +
                                   " levels were not scanned.");
            }
            for (const fs::path& p : files.files) {
                const ParseResult r =
                    ParseObject(p, Display(scan, p), options.limits, &scan.objects, &scan.frames);
                switch (r.kind) {
                    case Kind::kNotDicom:
                        ++scan.non_dicom;
                        break;
                    case Kind::kNonImage:
                        ++scan.non_image;
                        break;
                    case Kind::kUnreadable:
                        if (scan.unreadable.size() < kMaxListed) {
                            scan.unreadable.push_back(Display(scan, p) + ": " + r.reason);
                        }
                        ++scan.unreadable_count;
                        break;
                    case Kind::kImage:
                        break;
                }
            }
        } else {
            const std::string name = path.string();
            const ParseResult r =
                ParseObject(path, name, options.limits, &scan.objects, &scan.frames);
            switch (r.kind) {
                case Kind::kNotDicom:
                    Fail(ErrorCode::kInvalidArgument,
                         name +
                             ": not a DICOM file (no DICM marker after the 128-byte preamble "
                             "and no DICOM data set at its start).");
                case Kind::kUnreadable:
                    Fail(ErrorCode::kInvalidArgument, name + ": " + r.reason + ".");
                case Kind::kNonImage:
                    Fail(ErrorCode::kInvalidArgument,
                         name + ": a DICOM file without image pixel data" +
                             (r.modality.empty() ? std::string()
                                                 : " (Modality " + r.modality + ")") +
                             "; nothing to load as a volume.");
                case Kind::kImage:
                    break;
            }
        }
    } catch (const std::bad_alloc&) {
        Fail(ErrorCode::kResourceExhausted,
             path.string() + ": out of memory while reading DICOM headers.");
    }

    if (scan.objects.empty()) {
        std::vector<std::string> parts;
        if (scan.non_image > 0) {
            parts.push_back(std::to_string(scan.non_image) +
                            " DICOM file(s) without image pixel data");
        }
        if (scan.unreadable_count > 0) {
            parts.push_back(std::to_string(scan.unreadable_count) +
                            " unreadable DICOM file(s), first " + scan.unreadable.front());
        }
        if (scan.non_dicom > 0) {
            parts.push_back(std::to_string(scan.non_dicom) + " non-DICOM file(s)");
        }
        std::string msg = path.string() + ": no DICOM images found";
        for (std::size_t n = 0; n < parts.size(); ++n) msg += (n ? ", " : " (") + parts[n];
        Fail(ErrorCode::kNotFound, msg + (parts.empty() ? "" : ")") + ".");
    }
    if (scan.unreadable_count > 0) {
        std::string msg =
            "skipped " + std::to_string(scan.unreadable_count) + " unreadable DICOM file(s): ";
        for (std::size_t n = 0; n < scan.unreadable.size(); ++n) {
            msg += (n ? "; " : "") + scan.unreadable[n];
        }
        warnings.push_back(msg + (scan.unreadable_count > scan.unreadable.size() ? "; ..." : "") +
                           ".");
    }
    if (scan.non_image > 0) {
        warnings.push_back("skipped " + std::to_string(scan.non_image) +
                           " DICOM file(s) without image pixel data (reports, RT plans, ...).");
    }
    if (scan.non_dicom > 0) {
        warnings.push_back("ignored " + std::to_string(scan.non_dicom) + " non-DICOM file(s).");
    }
    return scan;
}

}  // namespace surlens::io::dicom
