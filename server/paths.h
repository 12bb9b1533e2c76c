// Path policy: client paths resolve only inside configured folders, and the answer never reveals
// what lies outside them.
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace surlens::server {

// The data roots LoadVolume paths are relative to. Roots are canonicalised at start-up; a
// top-level symbolic link inside a root (scripts/setup.sh links data/pydicom) adds its target as a
// root. A request resolves when the canonical path of root/path exists and lies inside one of the
// canonical roots; anything else, a missing file, a ".." escape, an absolute path elsewhere or a
// deeper symbolic link that leads out, gets the same NOT_FOUND, so probing learns nothing about
// the rest of the file system.
class DataRoots {
  public:
    // Missing roots are skipped and reported in `problems`.
    DataRoots(const std::vector<std::filesystem::path>& roots, std::vector<std::string>* problems);

    // Throws surlens::Error kNotFound (or kInvalidArgument for an empty path) naming the request.
    std::filesystem::path Resolve(const std::string& request) const;

    const std::vector<std::filesystem::path>& roots() const { return roots_; }

  private:
    std::vector<std::filesystem::path> roots_;
};

// True when `p` is `root` or lies below it (both canonical, compared by component).
bool IsInside(const std::filesystem::path& p, const std::filesystem::path& root);

// Maps a URL path ("/", "/js/app.js", percent-encoded) to a regular file under `web_root`;
// nullopt for traversal attempts, hidden files, folders and missing files. "/" and folder paths
// map to index.html.
std::optional<std::filesystem::path> ResolveWebPath(const std::filesystem::path& web_root,
                                                    const std::string& url_path);

// MIME type by extension ("text/html; charset=utf-8", "application/javascript", ...).
std::string MimeType(const std::filesystem::path& path);

// A file name safe to use as the last component of a temporary file: the base name of `name`,
// only [A-Za-z0-9._-], at most 100 characters, keeping the extension (".nii.gz").
std::string SafeFileName(const std::string& name);

}  // namespace surlens::server
