// Mesh export: binary STL, binary little-endian PLY with vertex normals, Wavefront OBJ with vn.
// Coordinates are LPS millimetres, written as float32 (STL, PLY) or as the shortest decimal that
// reads back to the same float (OBJ), so a file written here reads back bit for bit.
#include <algorithm>
#include <bit>
#include <charconv>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>

#include "renderer/error.h"
#include "renderer/io/source.h"
#include "renderer/mesh/mesh.h"

namespace surlens::mesh {

static_assert(std::endian::native == std::endian::little,
              "the STL and PLY writers assume a little-endian host");

namespace {

// Buffered binary/text output that reports failure with the file name.
class Output {
  public:
    explicit Output(const std::filesystem::path& path) : path_(path) {
        file_.open(path, std::ios::binary | std::ios::trunc);
        if (!file_) {
            Fail(ErrorCode::kInvalidArgument,
                 path.string() + ": cannot open the output file for writing.");
        }
        buffer_.reserve(kChunk + 256);
    }
    void Bytes(const void* data, std::size_t n) {
        const auto* p = static_cast<const char*>(data);
        buffer_.insert(buffer_.end(), p, p + n);
        if (buffer_.size() >= kChunk) Flush();
    }
    void Text(const char* s) { Bytes(s, std::strlen(s)); }
    void Text(const std::string& s) { Bytes(s.data(), s.size()); }
    void F32(float v) { Bytes(&v, 4); }
    void U32(std::uint32_t v) { Bytes(&v, 4); }
    void Close() {
        Flush();
        file_.close();
        if (!file_) {
            Fail(ErrorCode::kInvalidArgument,
                 path_.string() + ": writing the mesh failed (disk full or not writable).");
        }
    }

  private:
    static constexpr std::size_t kChunk = 1 << 20;
    void Flush() {
        file_.write(buffer_.data(), static_cast<std::streamsize>(buffer_.size()));
        buffer_.clear();
        if (!file_) {
            Fail(ErrorCode::kInvalidArgument,
                 path_.string() + ": writing the mesh failed (disk full or not writable).");
        }
    }
    std::filesystem::path path_;
    std::ofstream file_;
    std::vector<char> buffer_;
};

void CheckMesh(const Mesh& mesh, const std::filesystem::path& path, std::uint64_t max_vertices) {
    const std::size_t nv = mesh.positions.size();
    if (nv > max_vertices || mesh.triangles.size() > std::numeric_limits<std::uint32_t>::max()) {
        Fail(ErrorCode::kInvalidArgument,
             path.string() + ": the mesh is too large for this file format.");
    }
    for (const Triangle& t : mesh.triangles) {
        if (t[0] >= nv || t[1] >= nv || t[2] >= nv) {
            Fail(ErrorCode::kInvalidArgument,
                 path.string() + ": a triangle refers to a missing vertex.");
        }
    }
}

Vec3f FaceNormal(const Vec3f& a, const Vec3f& b, const Vec3f& c) {
    const double u[3] = {static_cast<double>(b[0]) - a[0], static_cast<double>(b[1]) - a[1],
                         static_cast<double>(b[2]) - a[2]};
    const double v[3] = {static_cast<double>(c[0]) - a[0], static_cast<double>(c[1]) - a[1],
                         static_cast<double>(c[2]) - a[2]};
    const double n[3] = {u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2],
                         u[0] * v[1] - u[1] * v[0]};
    const double len = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    if (!(len > 0)) return {0, 0, 0};
    return {static_cast<float>(n[0] / len), static_cast<float>(n[1] / len),
            static_cast<float>(n[2] / len)};
}

// Normals to write: the mesh's own when present, else computed.
const std::vector<Vec3f>& NormalsOf(const Mesh& mesh, Mesh* scratch) {
    if (mesh.normals.size() == mesh.positions.size()) return mesh.normals;
    scratch->positions = mesh.positions;
    scratch->triangles = mesh.triangles;
    ComputeNormals(scratch);
    return scratch->normals;
}

void AppendUint(std::string* s, std::uint64_t v) {
    char buf[24];
    const auto r = std::to_chars(buf, buf + sizeof(buf), v);
    s->append(buf, r.ptr);
}

// A text line built without allocation; values are formatted with std::to_chars (shortest
// round-trip form for floats).
class LineBuffer {
  public:
    void Clear() { size_ = 0; }
    LineBuffer& Add(char c) {
        if (size_ < sizeof(buf_)) buf_[size_++] = c;
        return *this;
    }
    LineBuffer& Add(const char* s) {
        while (*s) Add(*s++);
        return *this;
    }
    template <typename T>
    LineBuffer& Add(T v) {
        char tmp[32];
        const auto r = std::to_chars(tmp, tmp + sizeof(tmp), v);
        for (const char* p = tmp; p < r.ptr; ++p) Add(*p);
        return *this;
    }
    const char* data() const { return buf_; }
    std::size_t size() const { return size_; }

  private:
    char buf_[256];
    std::size_t size_ = 0;
};

}  // namespace

MeshFormat FormatForPath(const std::filesystem::path& path) {
    const std::string ext = io::LowerExtension(path);
    if (ext == "stl") return MeshFormat::kStl;
    if (ext == "ply") return MeshFormat::kPly;
    if (ext == "obj") return MeshFormat::kObj;
    Fail(ErrorCode::kInvalidArgument, path.string() + ": unknown mesh format '" +
                                          (ext.empty() ? "" : "." + ext) +
                                          "'; use .stl, .ply or .obj.");
}

void WriteMesh(const Mesh& mesh, const std::filesystem::path& path) {
    switch (FormatForPath(path)) {
        case MeshFormat::kStl:
            WriteStl(mesh, path);
            return;
        case MeshFormat::kPly:
            WritePly(mesh, path);
            return;
        case MeshFormat::kObj:
            WriteObj(mesh, path);
            return;
    }
}

void WriteStl(const Mesh& mesh, const std::filesystem::path& path) {
    CheckMesh(mesh, path, std::numeric_limits<std::uint64_t>::max());
    Output out(path);
    char header[80] = {};
    // Must not begin with "solid" (that marks ASCII STL).
    const char* text = "SurLens isosurface, binary STL, LPS millimetres";
    std::memcpy(header, text, std::strlen(text));
    out.Bytes(header, sizeof(header));
    out.U32(static_cast<std::uint32_t>(mesh.triangles.size()));
    for (const Triangle& t : mesh.triangles) {
        const Vec3f& a = mesh.positions[t[0]];
        const Vec3f& b = mesh.positions[t[1]];
        const Vec3f& c = mesh.positions[t[2]];
        const Vec3f n = FaceNormal(a, b, c);
        char rec[50];
        std::memcpy(rec, n.data(), 12);
        std::memcpy(rec + 12, a.data(), 12);
        std::memcpy(rec + 24, b.data(), 12);
        std::memcpy(rec + 36, c.data(), 12);
        rec[48] = rec[49] = 0;
        out.Bytes(rec, sizeof(rec));
    }
    out.Close();
}

void WritePly(const Mesh& mesh, const std::filesystem::path& path) {
    // Vertex indices are written as int32.
    CheckMesh(mesh, path, static_cast<std::uint64_t>(std::numeric_limits<std::int32_t>::max()));
    Mesh scratch;
    const std::vector<Vec3f>& normals = NormalsOf(mesh, &scratch);
    Output out(path);
    std::string header =
        "ply\nformat binary_little_endian 1.0\ncomment SurLens isosurface, LPS millimetres\n"
        "element vertex ";
    AppendUint(&header, mesh.positions.size());
    header +=
        "\nproperty float x\nproperty float y\nproperty float z\nproperty float nx\n"
        "property float ny\nproperty float nz\nelement face ";
    AppendUint(&header, mesh.triangles.size());
    header += "\nproperty list uchar int vertex_indices\nend_header\n";
    out.Text(header);
    for (std::size_t v = 0; v < mesh.positions.size(); ++v) {
        float rec[6];
        std::memcpy(rec, mesh.positions[v].data(), 12);
        std::memcpy(rec + 3, normals[v].data(), 12);
        out.Bytes(rec, sizeof(rec));
    }
    for (const Triangle& t : mesh.triangles) {
        char rec[13];
        rec[0] = 3;
        std::memcpy(rec + 1, t.data(), 12);
        out.Bytes(rec, sizeof(rec));
    }
    out.Close();
}

void WriteObj(const Mesh& mesh, const std::filesystem::path& path) {
    CheckMesh(mesh, path, std::numeric_limits<std::uint32_t>::max() - 1);
    Mesh scratch;
    const std::vector<Vec3f>& normals = NormalsOf(mesh, &scratch);
    Output out(path);
    std::string line = "# SurLens isosurface, LPS millimetres\n# vertices ";
    AppendUint(&line, mesh.positions.size());
    line += ", triangles ";
    AppendUint(&line, mesh.triangles.size());
    line += "\n";
    out.Text(line);
    LineBuffer line_buf;
    for (const Vec3f& p : mesh.positions) {
        line_buf.Clear();
        line_buf.Add("v");
        for (float c : p) line_buf.Add(' ').Add(c);
        line_buf.Add('\n');
        out.Bytes(line_buf.data(), line_buf.size());
    }
    for (const Vec3f& n : normals) {
        line_buf.Clear();
        line_buf.Add("vn");
        for (float c : n) line_buf.Add(' ').Add(c);
        line_buf.Add('\n');
        out.Bytes(line_buf.data(), line_buf.size());
    }
    for (const Triangle& t : mesh.triangles) {
        line_buf.Clear();
        line_buf.Add("f");
        for (std::uint32_t v : t) {
            line_buf.Add(' ').Add(std::uint64_t{v} + 1).Add("//").Add(std::uint64_t{v} + 1);
        }
        line_buf.Add('\n');
        out.Bytes(line_buf.data(), line_buf.size());
    }
    out.Close();
}

}  // namespace surlens::mesh
