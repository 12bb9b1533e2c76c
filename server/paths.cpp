#include "server/paths.h"

#include <algorithm>
#include <cctype>

#include "renderer/error.h"
#include "server/errors.h"

namespace surlens::server {

namespace fs = std::filesystem;

bool IsInside(const fs::path& p, const fs::path& root) {
    auto pi = p.begin();
    for (auto ri = root.begin(); ri != root.end(); ++ri, ++pi) {
        if (ri->empty()) continue;  // a trailing separator
        if (pi == p.end() || *pi != *ri) return false;
    }
    return true;
}

DataRoots::DataRoots(const std::vector<fs::path>& roots, std::vector<std::string>* problems) {
    auto add = [this](const fs::path& p) {
        if (std::find(roots_.begin(), roots_.end(), p) == roots_.end()) roots_.push_back(p);
    };
    for (const auto& r : roots) {
        std::error_code ec;
        const fs::path c = fs::canonical(r, ec);
        if (ec || !fs::is_directory(c, ec)) {
            if (problems)
                problems->push_back("data root " + r.string() + " is not a folder; skipped.");
            continue;
        }
        add(c);
        for (fs::directory_iterator it(c, ec), end; !ec && it != end; it.increment(ec)) {
            std::error_code lec;
            if (!it->is_symlink(lec)) continue;
            const fs::path target = fs::canonical(it->path(), lec);
            if (!lec && fs::is_directory(target, lec)) add(target);
        }
    }
}

fs::path DataRoots::Resolve(const std::string& request) const {
    if (request.empty()) {
        Fail(ErrorCode::kInvalidArgument,
             "path: empty; give a file or folder relative to a data root.");
    }
    if (request.find('\0') != std::string::npos) {
        Fail(ErrorCode::kInvalidArgument,
             "path: holds a NUL byte, which no file name may contain; send the path without it.");
    }
    const std::string shown = Excerpt(request, 200);
    if (request.size() <= 4096) {
        const fs::path req(request);
        for (const auto& root : roots_) {
            const fs::path candidate = req.is_absolute() ? req : root / req;
            std::error_code ec;
            const fs::path c = fs::canonical(candidate, ec);
            if (ec) continue;
            for (const auto& r : roots_) {
                if (IsInside(c, r)) return c;
            }
        }
    }
    Fail(ErrorCode::kNotFound, "path '" + shown +
                                   "': no such file or folder under the daemon's data roots; "
                                   "paths are relative to a data root.");
}

std::optional<fs::path> ResolveWebPath(const fs::path& web_root, const std::string& url_path) {
    if (web_root.empty() || url_path.empty() || url_path[0] != '/') return std::nullopt;
    std::string path = url_path.substr(0, url_path.find_first_of("?#"));
    // Percent-decoding; encoded separators and NULs are refused rather than interpreted.
    std::string decoded;
    for (std::size_t i = 0; i < path.size(); ++i) {
        if (path[i] == '%') {
            if (i + 2 >= path.size() || !std::isxdigit(static_cast<unsigned char>(path[i + 1])) ||
                !std::isxdigit(static_cast<unsigned char>(path[i + 2]))) {
                return std::nullopt;
            }
            const char c = static_cast<char>(std::stoi(path.substr(i + 1, 2), nullptr, 16));
            if (c == '\0' || c == '/' || c == '\\') return std::nullopt;
            decoded += c;
            i += 2;
        } else {
            decoded += path[i];
        }
    }
    if (decoded.find('\\') != std::string::npos) return std::nullopt;
    fs::path rel;
    std::size_t start = 1;
    while (start <= decoded.size()) {
        const std::size_t end = std::min(decoded.find('/', start), decoded.size());
        const std::string seg = decoded.substr(start, end - start);
        start = end + 1;
        if (seg.empty()) continue;
        if (seg[0] == '.') return std::nullopt;  // "..", "." and hidden files
        rel /= seg;
    }
    std::error_code ec;
    const fs::path root = fs::canonical(web_root, ec);
    if (ec) return std::nullopt;
    fs::path p = root / rel;
    if (fs::is_directory(p, ec)) p /= "index.html";
    const fs::path c = fs::canonical(p, ec);
    if (ec || !IsInside(c, root) || !fs::is_regular_file(c, ec)) return std::nullopt;
    return c;
}

std::string MimeType(const fs::path& path) {
    std::string ext = path.extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(),
                   [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    static const std::pair<const char*, const char*> kTypes[] = {
        {".html", "text/html; charset=utf-8"},
        {".htm", "text/html; charset=utf-8"},
        {".css", "text/css; charset=utf-8"},
        {".js", "text/javascript; charset=utf-8"},
        {".mjs", "text/javascript; charset=utf-8"},
        {".json", "application/json"},
        {".map", "application/json"},
        {".txt", "text/plain; charset=utf-8"},
        {".md", "text/markdown; charset=utf-8"},
        {".svg", "image/svg+xml"},
        {".png", "image/png"},
        {".jpg", "image/jpeg"},
        {".jpeg", "image/jpeg"},
        {".gif", "image/gif"},
        {".webp", "image/webp"},
        {".ico", "image/x-icon"},
        {".wasm", "application/wasm"},
        {".woff", "font/woff"},
        {".woff2", "font/woff2"},
        {".ttf", "font/ttf"},
        {".webmanifest", "application/manifest+json"},
    };
    for (const auto& [e, type] : kTypes) {
        if (ext == e) return type;
    }
    return "application/octet-stream";
}

std::string SafeFileName(const std::string& name) {
    std::string base = name.substr(
        name.find_last_of("/\\") == std::string::npos ? 0 : name.find_last_of("/\\") + 1);
    std::string out;
    for (char c : base) {
        const bool ok =
            std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '_' || c == '-';
        out += ok ? c : '_';
    }
    while (!out.empty() && out[0] == '.') out.erase(0, 1);
    if (out.size() > 100) out = out.substr(out.size() - 100);  // keeps the extension
    if (out.empty()) out = "upload";
    return out;
}

}  // namespace surlens::server
