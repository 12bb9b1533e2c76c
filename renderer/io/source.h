// Bounded, gzip-aware reading for every volume reader.
//
// A ByteSource reads a file (plain or gzip, detected by magic bytes) or a memory buffer. Readers
// parse a header first, check it with CheckedVoxelBytes(), then call ReadVoxels(), which grows its
// buffer only as data actually arrives: a header that claims 10^13 voxels never allocates them, and
// a truncated file ends in an error naming the file.
#pragma once

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

namespace surlens::io {

class ByteSource {
  public:
    // Opens `path`; throws kNotFound if it does not exist, kInvalidArgument if unreadable.
    static std::unique_ptr<ByteSource> Open(const std::filesystem::path& path);
    // A source over bytes held elsewhere (for fuzzing and uploads); `name` appears in errors.
    static std::unique_ptr<ByteSource> FromMemory(const std::uint8_t* data, std::size_t size,
                                                  std::string name);
    virtual ~ByteSource() = default;

    // Reads up to n bytes; returns how many were read (0 at the end).
    virtual std::size_t Read(void* dst, std::size_t n) = 0;
    // Bytes left when known (uncompressed sources), else -1.
    virtual std::int64_t Remaining() const = 0;
    bool compressed() const { return compressed_; }
    const std::string& name() const { return name_; }

    // Reads exactly n bytes or throws kInvalidArgument "NAME: truncated (WHAT)".
    void ReadExact(void* dst, std::size_t n, const char* what);
    // Skips n bytes or throws as ReadExact.
    void Skip(std::uint64_t n, const char* what);
    // Reads `bytes` of voxel data: checks Remaining() first when known, grows in chunks otherwise.
    std::vector<std::uint8_t> ReadVoxels(std::uint64_t bytes);
    // Reads everything left, at most max_bytes (throws kResourceExhausted beyond).
    std::vector<std::uint8_t> ReadAll(std::uint64_t max_bytes);

  protected:
    explicit ByteSource(std::string name) : name_(std::move(name)) {}
    std::string name_;
    bool compressed_ = false;
};

// A plain (never gunzipped) file with random access, for formats whose voxels may start with any
// bytes or sit at an offset (MetaImage, raw, VTK XML appended data). Errors name `name`: kNotFound
// "NAME: no such file.", kInvalidArgument for a folder or a file that cannot be opened or read.
class PlainFile {
  public:
    PlainFile(const std::filesystem::path& path, std::string name);
    PlainFile(const PlainFile&) = delete;
    PlainFile& operator=(const PlainFile&) = delete;
    ~PlainFile();
    std::uint64_t size() const { return size_; }
    // Reads up to n bytes at offset; returns the count read (0 at or past the end).
    std::size_t ReadSome(std::uint64_t offset, void* dst, std::size_t n);
    // Reads exactly n bytes at offset or throws kInvalidArgument "NAME: the file is truncated
    // (WHAT)." / "NAME: the file cannot be read (WHAT).".
    void ReadAt(std::uint64_t offset, void* dst, std::size_t n, const char* what);

  private:
    std::string name_;
    std::FILE* file_ = nullptr;
    std::uint64_t size_ = 0;
};

// Byte-order helpers.
bool HostIsLittleEndian();
void SwapBytesInPlace(std::uint8_t* data, std::size_t count, std::size_t elem_size);

// zlib inflate of a complete buffer with a bound on the output; throws naming `what`.
std::vector<std::uint8_t> Inflate(const std::uint8_t* data, std::size_t size, std::uint64_t max_out,
                                  const std::string& what, std::uint64_t expected_out = 0);

// Resolves `relative` against `base_dir`; throws kInvalidArgument if the result leaves base_dir
// (a data file that points outside the volume's folder).
std::filesystem::path ResolveInside(const std::filesystem::path& base_dir,
                                    const std::string& relative, const std::string& what);

// Lower-case file name suffixes: ".nii.gz" -> "nii.gz".
std::string LowerExtension(const std::filesystem::path& path);

}  // namespace surlens::io
