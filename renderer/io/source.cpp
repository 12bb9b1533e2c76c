#include "renderer/io/source.h"

#include <zlib.h>

#include <algorithm>
#include <cstdio>
#include <cstring>

#include "renderer/error.h"
#include "renderer/io/formats.h"

namespace surlens::io {

namespace fs = std::filesystem;

namespace {

constexpr std::size_t kChunk = 64u << 20;

class FileSource final : public ByteSource {
  public:
    FileSource(const fs::path& path, std::string name) : ByteSource(std::move(name)) {
        file_ = std::fopen(path.c_str(), "rb");
        if (!file_) Fail(ErrorCode::kInvalidArgument, name_ + ": the file cannot be opened.");
        std::error_code ec;
        size_ = static_cast<std::int64_t>(fs::file_size(path, ec));
        if (ec) size_ = -1;
    }
    ~FileSource() override {
        if (file_) std::fclose(file_);
    }
    std::size_t Read(void* dst, std::size_t n) override {
        const std::size_t got = std::fread(dst, 1, n, file_);
        pos_ += static_cast<std::int64_t>(got);
        return got;
    }
    std::int64_t Remaining() const override { return size_ < 0 ? -1 : size_ - pos_; }

  private:
    std::FILE* file_ = nullptr;
    std::int64_t size_ = -1;
    std::int64_t pos_ = 0;
};

class GzipFileSource final : public ByteSource {
  public:
    GzipFileSource(const fs::path& path, std::string name) : ByteSource(std::move(name)) {
        compressed_ = true;
        gz_ = gzopen(path.c_str(), "rb");
        if (!gz_) Fail(ErrorCode::kInvalidArgument, name_ + ": the file cannot be opened.");
        gzbuffer(gz_, 1u << 17);
    }
    ~GzipFileSource() override {
        if (gz_) gzclose(gz_);
    }
    std::size_t Read(void* dst, std::size_t n) override {
        std::size_t total = 0;
        auto* out = static_cast<std::uint8_t*>(dst);
        while (total < n) {
            const unsigned ask = static_cast<unsigned>(std::min<std::size_t>(n - total, 1u << 30));
            const int got = gzread(gz_, out + total, ask);
            if (got < 0) {
                int err = 0;
                const char* msg = gzerror(gz_, &err);
                Fail(ErrorCode::kInvalidArgument,
                     name_ + ": the gzip stream is corrupt (" + std::string(msg ? msg : "") + ").");
            }
            if (got == 0) break;
            total += static_cast<std::size_t>(got);
        }
        return total;
    }
    std::int64_t Remaining() const override { return -1; }

  private:
    gzFile gz_ = nullptr;
};

class MemorySource final : public ByteSource {
  public:
    MemorySource(const std::uint8_t* data, std::size_t size, std::string name)
        : ByteSource(std::move(name)), data_(data), size_(size) {}
    std::size_t Read(void* dst, std::size_t n) override {
        const std::size_t got = std::min(n, size_ - pos_);
        if (got) std::memcpy(dst, data_ + pos_, got);
        pos_ += got;
        return got;
    }
    std::int64_t Remaining() const override { return static_cast<std::int64_t>(size_ - pos_); }

  private:
    const std::uint8_t* data_;
    std::size_t size_;
    std::size_t pos_ = 0;
};

// A memory source whose bytes were inflated from a gzip buffer.
class OwnedMemorySource final : public ByteSource {
  public:
    OwnedMemorySource(std::vector<std::uint8_t> bytes, std::string name)
        : ByteSource(std::move(name)), bytes_(std::move(bytes)) {
        compressed_ = true;
    }
    std::size_t Read(void* dst, std::size_t n) override {
        const std::size_t got = std::min(n, bytes_.size() - pos_);
        if (got) std::memcpy(dst, bytes_.data() + pos_, got);
        pos_ += got;
        return got;
    }
    std::int64_t Remaining() const override {
        return static_cast<std::int64_t>(bytes_.size() - pos_);
    }

  private:
    std::vector<std::uint8_t> bytes_;
    std::size_t pos_ = 0;
};

}  // namespace

std::unique_ptr<ByteSource> ByteSource::Open(const fs::path& path) {
    const std::string name = path.filename().string();
    std::error_code ec;
    if (!fs::exists(path, ec)) Fail(ErrorCode::kNotFound, path.string() + ": no such file.");
    if (fs::is_directory(path, ec)) {
        Fail(ErrorCode::kInvalidArgument, path.string() + ": is a folder, not a file.");
    }
    unsigned char magic[2] = {0, 0};
    if (std::FILE* f = std::fopen(path.c_str(), "rb")) {
        const std::size_t got = std::fread(magic, 1, 2, f);
        std::fclose(f);
        if (got == 2 && magic[0] == 0x1f && magic[1] == 0x8b) {
            return std::make_unique<GzipFileSource>(path, name);
        }
    }
    return std::make_unique<FileSource>(path, name);
}

std::unique_ptr<ByteSource> ByteSource::FromMemory(const std::uint8_t* data, std::size_t size,
                                                   std::string name) {
    if (size >= 2 && data[0] == 0x1f && data[1] == 0x8b) {
        // Bounded: a fuzzer or upload never inflates more than 4 GiB through this path.
        return std::make_unique<OwnedMemorySource>(Inflate(data, size, 4ull << 30, name), name);
    }
    return std::make_unique<MemorySource>(data, size, std::move(name));
}

void ByteSource::ReadExact(void* dst, std::size_t n, const char* what) {
    if (Read(dst, n) != n) {
        Fail(ErrorCode::kInvalidArgument, name_ + ": the file is truncated (" + what + ").");
    }
}

void ByteSource::Skip(std::uint64_t n, const char* what) {
    std::uint8_t buf[1 << 14];
    while (n > 0) {
        const std::size_t ask = static_cast<std::size_t>(std::min<std::uint64_t>(n, sizeof(buf)));
        if (Read(buf, ask) != ask) {
            Fail(ErrorCode::kInvalidArgument, name_ + ": the file is truncated (" + what + ").");
        }
        n -= ask;
    }
}

std::vector<std::uint8_t> ByteSource::ReadVoxels(std::uint64_t bytes) {
    const std::int64_t left = Remaining();
    if (left >= 0 && static_cast<std::uint64_t>(left) < bytes) {
        Fail(ErrorCode::kInvalidArgument,
             name_ + ": the file is truncated: it holds " + std::to_string(left) +
                 " bytes of voxel data where the header needs " + std::to_string(bytes) + ".");
    }
    std::vector<std::uint8_t> out;
    if (left >= 0) {
        out.resize(bytes);
        ReadExact(out.data(), bytes, "voxel data");
        return out;
    }
    // Unknown length (compressed): grow as data arrives.
    std::uint64_t done = 0;
    while (done < bytes) {
        const std::uint64_t ask = std::min<std::uint64_t>(bytes - done, kChunk);
        out.resize(done + ask);
        const std::size_t got = Read(out.data() + done, static_cast<std::size_t>(ask));
        done += got;
        if (got < ask) {
            Fail(ErrorCode::kInvalidArgument,
                 name_ + ": the file is truncated: it holds " + std::to_string(done) +
                     " bytes of voxel data where the header needs " + std::to_string(bytes) + ".");
        }
    }
    return out;
}

std::vector<std::uint8_t> ByteSource::ReadAll(std::uint64_t max_bytes) {
    std::vector<std::uint8_t> out;
    const std::int64_t left = Remaining();
    if (left >= 0 && static_cast<std::uint64_t>(left) > max_bytes) {
        Fail(ErrorCode::kResourceExhausted, name_ + ": the file is larger than the limit.");
    }
    std::uint8_t buf[1 << 16];
    for (;;) {
        const std::size_t got = Read(buf, sizeof(buf));
        if (got == 0) break;
        if (out.size() + got > max_bytes) {
            Fail(ErrorCode::kResourceExhausted, name_ + ": the data is larger than the limit.");
        }
        out.insert(out.end(), buf, buf + got);
    }
    return out;
}

bool HostIsLittleEndian() {
    const std::uint16_t one = 1;
    std::uint8_t b;
    std::memcpy(&b, &one, 1);
    return b == 1;
}

void SwapBytesInPlace(std::uint8_t* data, std::size_t count, std::size_t elem_size) {
    if (elem_size <= 1) return;
    for (std::size_t i = 0; i < count; ++i)
        std::reverse(data + i * elem_size, data + (i + 1) * elem_size);
}

std::vector<std::uint8_t> Inflate(const std::uint8_t* data, std::size_t size, std::uint64_t max_out,
                                  const std::string& what, std::uint64_t expected_out) {
    z_stream zs{};
    if (inflateInit2(&zs, 15 + 32) != Z_OK)
        Fail(ErrorCode::kInternal, what + ": zlib init failed.");
    std::vector<std::uint8_t> out;
    if (expected_out && expected_out <= max_out)
        out.reserve(
            static_cast<std::size_t>(std::min<std::uint64_t>(expected_out, size * 1032ull + 64)));
    zs.next_in = const_cast<Bytef*>(data);
    zs.avail_in = static_cast<uInt>(std::min<std::size_t>(size, 0xFFFFFFFFu));
    std::uint8_t buf[1 << 16];
    int rc = Z_OK;
    while (rc != Z_STREAM_END) {
        zs.next_out = buf;
        zs.avail_out = sizeof(buf);
        rc = inflate(&zs, Z_NO_FLUSH);
        if (rc != Z_OK && rc != Z_STREAM_END) {
            inflateEnd(&zs);
            Fail(ErrorCode::kInvalidArgument,
                 what + ": the compressed data is corrupt or truncated.");
        }
        const std::size_t got = sizeof(buf) - zs.avail_out;
        if (out.size() + got > max_out) {
            inflateEnd(&zs);
            Fail(ErrorCode::kInvalidArgument,
                 what + ": decompressed data is larger than declared.");
        }
        out.insert(out.end(), buf, buf + got);
        if (got == 0 && zs.avail_in == 0 && rc != Z_STREAM_END) {
            inflateEnd(&zs);
            Fail(ErrorCode::kInvalidArgument, what + ": the compressed data is truncated.");
        }
    }
    inflateEnd(&zs);
    return out;
}

fs::path ResolveInside(const fs::path& base_dir, const std::string& relative,
                       const std::string& what) {
    const fs::path rel(relative);
    if (rel.is_absolute()) {
        Fail(ErrorCode::kInvalidArgument,
             what + ": the data file '" + relative +
                 "' is an absolute path; it must lie in the same folder.");
    }
    std::error_code ec;
    const fs::path base = fs::weakly_canonical(base_dir, ec);
    fs::path full = fs::weakly_canonical(base / rel, ec);
    const auto [b_end, f_it] = std::mismatch(base.begin(), base.end(), full.begin(), full.end());
    if (b_end != base.end()) {
        Fail(ErrorCode::kInvalidArgument,
             what + ": the data file '" + relative + "' points outside the volume's folder.");
    }
    return full;
}

PlainFile::PlainFile(const fs::path& path, std::string name) : name_(std::move(name)) {
    std::error_code ec;
    if (!fs::exists(path, ec)) Fail(ErrorCode::kNotFound, name_ + ": no such file.");
    if (fs::is_directory(path, ec)) {
        Fail(ErrorCode::kInvalidArgument, name_ + ": is a folder, not a file.");
    }
    file_ = std::fopen(path.c_str(), "rb");
    if (!file_) Fail(ErrorCode::kInvalidArgument, name_ + ": the file cannot be opened.");
    const off_t end = fseeko(file_, 0, SEEK_END) == 0 ? ftello(file_) : -1;
    if (end < 0) {
        std::fclose(file_);
        Fail(ErrorCode::kInvalidArgument, name_ + ": the file cannot be read.");
    }
    size_ = static_cast<std::uint64_t>(end);
}

PlainFile::~PlainFile() {
    if (file_) std::fclose(file_);
}

std::size_t PlainFile::ReadSome(std::uint64_t offset, void* dst, std::size_t n) {
    if (offset >= size_ || n == 0) return 0;
    n = static_cast<std::size_t>(std::min<std::uint64_t>(n, size_ - offset));
    if (fseeko(file_, static_cast<off_t>(offset), SEEK_SET) != 0) return 0;
    return std::fread(dst, 1, n, file_);
}

void PlainFile::ReadAt(std::uint64_t offset, void* dst, std::size_t n, const char* what) {
    if (offset > size_ || n > size_ - offset) {
        Fail(ErrorCode::kInvalidArgument, name_ + ": the file is truncated (" + what + ").");
    }
    if (n == 0) return;
    if (ReadSome(offset, dst, n) != n) {
        Fail(ErrorCode::kInvalidArgument, name_ + ": the file cannot be read (" + what + ").");
    }
}

std::string LowerExtension(const fs::path& path) {
    std::string name = path.filename().string();
    std::transform(name.begin(), name.end(), name.begin(),
                   [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    const auto dot = name.find('.');
    if (dot == std::string::npos) return "";
    std::string ext = name.substr(dot + 1);
    // Keep only the known compound suffix; "a.b.nii.gz" -> "nii.gz".
    for (const VolumeExtension& e : kVolumeExtensions) {
        std::string k(e.ext);
        if (ext.size() >= k.size() && ext.compare(ext.size() - k.size(), k.size(), k) == 0 &&
            (ext.size() == k.size() || ext[ext.size() - k.size() - 1] == '.')) {
            return k;
        }
    }
    const auto last = name.rfind('.');
    return name.substr(last + 1);
}

}  // namespace surlens::io
