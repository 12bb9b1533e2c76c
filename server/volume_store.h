// The daemon's volumes: content-addressed, persisted under the state folder, reloaded on start-up.
//
// Id: the SHA-256 (64 lower-case hex digits) of the volume's geometry, scalar type, rescale and
// voxel bytes (see ContentId), so the same data loaded twice, from a path or an upload, is one
// volume stored once. Layout on disk:
//     <state>/volumes/<id>/meta.json    what the catalogue needs (written last, atomically)
//     <state>/volumes/<id>/voxels.raw   the voxel bytes, little endian, i fastest
// Catalogue entries are read at start-up; voxels are read on first use, validated (sizes and the
// content id) like any file, and kept in memory within a byte budget (least recently used first
// out). An entry that fails a check is never deleted: its folder moves to
//     <state>/quarantine/<id>-<unix time>/
// with a warning in the log and in Notices() (ListVolumes), since losing a study is worse than
// showing a warning; loading the file again stores a fresh copy. Every method is thread-safe;
// renders hold shared_ptr<const Volume>, so deleting or evicting a volume never pulls it from under
// a frame.
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <list>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "renderer/histogram.h"
#include "renderer/volume.h"
#include "server/volume_entry.h"

namespace surlens::server {

// SHA-256 over a versioned tag, dims, spacing, origin, axes, type, slope, intercept, label-map
// flag, the label table (label maps with one), the DICOM identity (DICOM series: UIDs, patient and
// study fields, so that equal voxels of two patients are two volumes) and the voxel bytes.
std::string ContentId(const Volume& v);
// True for 64 lower-case hex digits.
bool LooksLikeId(const std::string& id);

class VolumeStore {
  public:
    VolumeStore(std::filesystem::path state_dir, std::uint64_t cache_bytes, ReadLimits limits);
    VolumeStore(const VolumeStore&) = delete;
    VolumeStore& operator=(const VolumeStore&) = delete;

    // Creates the folders and reads the catalogue. Half-written entries of an interrupted Put are
    // removed; entries that fail a check are quarantined. Both are reported in `problems` (one
    // sentence each, ids only). Throws kUnavailable when the state folder cannot be created or
    // written.
    std::size_t Open(std::vector<std::string>* problems);

    struct PutResult {
        std::shared_ptr<const VolumeEntry> entry;
        bool created = false;  // false: the same content was already stored
    };
    // Stores a volume read from a file (validated by its reader) under its content id. A
    // non-empty `frame_group` is recorded, also on an entry that was already stored.
    PutResult Put(Volume&& volume, const std::string& name, const std::string& frame_group = "");

    std::vector<std::shared_ptr<const VolumeEntry>> List() const;          // oldest first
    std::shared_ptr<const VolumeEntry> Find(const std::string& id) const;  // null when absent
    std::shared_ptr<const VolumeEntry> Info(const std::string& id) const;  // throws kNotFound
    // The voxels, loading them from disk when not in memory. Throws kNotFound naming the id.
    std::shared_ptr<const Volume> Get(const std::string& id);
    // The voxels when they are in memory (never reads the disk); null otherwise.
    std::shared_ptr<const Volume> InMemory(const std::string& id) const;
    // False when there was no such volume.
    bool Remove(const std::string& id);
    std::size_t Count() const;
    std::uint64_t CachedBytes() const;
    // Entries quarantined since Open (one sentence each, naming the id and the folder under the
    // state folder, never an absolute path), oldest first.
    std::vector<std::string> Notices() const;

    // A folder for temporary files (uploads, meshes) on the same file system as the store.
    const std::filesystem::path& TempDir() const { return tmp_dir_; }

  private:
    std::shared_ptr<const VolumeEntry> ReadEntry(const std::filesystem::path& dir) const;
    std::shared_ptr<const Volume> ReadVoxels(const VolumeEntry& entry) const;
    // Writes the voxels into a fresh ".tmp-" folder of the store (Open clears those a crash left).
    std::filesystem::path StageVoxels(const Volume& v) const;
    // Adds the entry's meta.json to a staged folder and renames the folder into place.
    void PublishStaged(const VolumeEntry& entry, const std::filesystem::path& staged) const;
    void CacheLocked(const std::string& id, std::shared_ptr<const Volume> v);
    // Moves `dir` (an entry's folder) into the quarantine folder and records why; returns the
    // notice. The caller has already taken the entry out of the catalogue.
    std::string Quarantine(const std::filesystem::path& dir, const std::string& id,
                           const std::string& why);

    std::filesystem::path volumes_dir_, tmp_dir_, quarantine_dir_;
    std::uint64_t cache_budget_;
    ReadLimits limits_;

    mutable std::mutex mutex_;  // catalogue and cache
    std::map<std::string, std::shared_ptr<const VolumeEntry>> entries_;
    struct Cached {
        std::shared_ptr<const Volume> volume;
        std::list<std::string>::iterator lru;
    };
    std::map<std::string, Cached> cache_;
    std::list<std::string> lru_;  // front: most recently used
    std::uint64_t cached_bytes_ = 0;
    std::vector<std::string> notices_;

    std::mutex write_mutex_;  // one writer (Put/Remove on disk) at a time
    std::mutex load_mutex_;   // one voxel load from disk at a time
};

}  // namespace surlens::server
