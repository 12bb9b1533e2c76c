#include "renderer/io/labels.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <map>

#include "renderer/error.h"
#include "renderer/io/formats.h"

namespace surlens::io {

namespace fs = std::filesystem;

namespace {

std::string Lower(std::string s) {
    std::transform(s.begin(), s.end(), s.begin(),
                   [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    return s;
}

bool EndsWith(const std::string& s, const std::string& suffix) {
    return s.size() >= suffix.size() &&
           s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

// The whole file, at most kMaxSidecarBytes; `what` is the file's name for errors.
std::string ReadSmallFile(const fs::path& path, const std::string& what) {
    std::error_code ec;
    const auto size = fs::file_size(path, ec);
    if (ec) Fail(ErrorCode::kInvalidArgument, what + ": cannot be read.");
    if (size > kMaxSidecarBytes) {
        Fail(ErrorCode::kInvalidArgument, what + ": " + std::to_string(size) +
                                              " bytes is more than a label file may hold (" +
                                              std::to_string(kMaxSidecarBytes) + ").");
    }
    std::ifstream in(path, std::ios::binary);
    std::string text(static_cast<std::size_t>(size), '\0');
    in.read(text.data(), static_cast<std::streamsize>(size));
    if (!in) Fail(ErrorCode::kInvalidArgument, what + ": cannot be read.");
    return text;
}

std::vector<std::string> Tokens(const std::string& line) {
    std::vector<std::string> out;
    std::size_t i = 0;
    while (i < line.size()) {
        while (i < line.size() && (line[i] == ' ' || line[i] == '\t')) ++i;
        const std::size_t start = i;
        while (i < line.size() && line[i] != ' ' && line[i] != '\t') ++i;
        if (i > start) out.push_back(line.substr(start, i - start));
    }
    return out;
}

bool ParseInt(const std::string& s, std::int64_t* out) {
    if (s.empty() || s.size() > 18) return false;
    std::size_t i = s[0] == '-' || s[0] == '+' ? 1 : 0;
    if (i == s.size()) return false;
    for (std::size_t k = i; k < s.size(); ++k) {
        if (s[k] < '0' || s[k] > '9') return false;
    }
    *out = std::strtoll(s.c_str(), nullptr, 10);
    return true;
}

bool ParseDouble(const std::string& s, double* out) {
    if (s.empty() || s.size() > 32) return false;
    errno = 0;
    char* end = nullptr;
    const double d = std::strtod(s.c_str(), &end);
    if (errno != 0 || end != s.c_str() + s.size() || !std::isfinite(d)) return false;
    *out = d;
    return true;
}

// True when `s` is valid UTF-8 without control characters.
bool CleanUtf8(const std::string& s) {
    for (std::size_t i = 0; i < s.size();) {
        const auto c = static_cast<unsigned char>(s[i]);
        if (c < 0x20 || c == 0x7f) return false;
        int extra = 0;
        if (c < 0x80) {
            extra = 0;
        } else if ((c & 0xe0) == 0xc0 && c >= 0xc2) {
            extra = 1;
        } else if ((c & 0xf0) == 0xe0) {
            extra = 2;
        } else if ((c & 0xf8) == 0xf0 && c <= 0xf4) {
            extra = 3;
        } else {
            return false;
        }
        if (i + static_cast<std::size_t>(extra) >= s.size()) return false;
        for (int k = 1; k <= extra; ++k) {
            const auto d = static_cast<unsigned char>(s[i + static_cast<std::size_t>(k)]);
            if ((d & 0xc0) != 0x80) return false;
        }
        i += static_cast<std::size_t>(extra) + 1;
    }
    return true;
}

// Splits into lines (LF or CRLF); refuses binary content.
std::vector<std::string> Lines(const std::string& text, const std::string& what) {
    if (text.find('\0') != std::string::npos) {
        Fail(ErrorCode::kInvalidArgument, what + ": holds NUL bytes; a label file is text.");
    }
    std::vector<std::string> lines;
    std::size_t start = 0;
    while (start <= text.size()) {
        std::size_t end = text.find('\n', start);
        if (end == std::string::npos) end = text.size();
        std::string line = text.substr(start, end - start);
        if (!line.empty() && line.back() == '\r') line.pop_back();
        lines.push_back(std::move(line));
        start = end + 1;
    }
    return lines;
}

struct Context {
    const std::string& what;
    std::size_t line;
    [[noreturn]] void Error(const std::string& problem) const {
        Fail(ErrorCode::kInvalidArgument, what + " line " + std::to_string(line) + ": " + problem);
    }
    std::int64_t Value(const std::string& token) const {
        std::int64_t v = 0;
        if (!ParseInt(token, &v) || v < 0 || v > kMaxLabelValue) {
            Error("the first column must be a label value, an integer 0.." +
                  std::to_string(kMaxLabelValue) + ".");
        }
        return v;
    }
    std::uint8_t Byte(const std::string& token, const char* field) const {
        std::int64_t v = 0;
        if (!ParseInt(token, &v) || v < 0 || v > 255) {
            Error(std::string(field) + " must be an integer 0..255.");
        }
        return static_cast<std::uint8_t>(v);
    }
    std::string Name(const std::string& name) const {
        if (name.size() > kMaxLabelName) {
            Error("the label name is longer than " + std::to_string(kMaxLabelName) + " bytes.");
        }
        if (!CleanUtf8(name)) Error("the label name is not UTF-8 text.");
        return name;
    }
};

// `IDX R G B A VIS MSH "LABEL"`.
void ParseItkSnapLine(const std::string& line, const Context& c, LabelText* out) {
    const auto open = line.find('"');
    const auto close = line.rfind('"');
    if (open == std::string::npos || close == open) {
        c.Error("expected IDX R G B A VIS MSH \"LABEL\" (ITK-SNAP label description).");
    }
    const std::vector<std::string> t = Tokens(line.substr(0, open));
    if (t.size() != 7 || !Tokens(line.substr(close + 1)).empty()) {
        c.Error("expected IDX R G B A VIS MSH \"LABEL\" (ITK-SNAP label description).");
    }
    LabelInfo l;
    l.value = c.Value(t[0]);
    const std::uint8_t r = c.Byte(t[1], "R"), g = c.Byte(t[2], "G"), b = c.Byte(t[3], "B");
    double alpha = 0;
    if (!ParseDouble(t[4], &alpha) || alpha < 0 || alpha > 1) c.Error("A must be a number 0..1.");
    std::int64_t vis = 0, msh = 0;
    if (!ParseInt(t[5], &vis) || (vis != 0 && vis != 1)) c.Error("VIS must be 0 or 1.");
    if (!ParseInt(t[6], &msh) || (msh != 0 && msh != 1)) c.Error("MSH must be 0 or 1.");
    const auto a = static_cast<std::uint8_t>(vis ? std::lround(alpha * 255) : 0);
    l.rgba = {r, g, b, a};
    l.name = c.Name(line.substr(open + 1, close - open - 1));
    out->labels.push_back(std::move(l));
    out->has_colour.push_back(true);
}

// "VALUE NAME [columns]"; four trailing integers 0..255 are FreeSurfer's R G B A.
void ParseNameLine(const std::string& line, const Context& c, LabelText* out) {
    const std::vector<std::string> t = Tokens(line);
    if (t.size() < 2) c.Error("expected \"VALUE NAME\" (a label value, then its name).");
    LabelInfo l;
    l.value = c.Value(t[0]);
    l.name = c.Name(t[1]);
    bool colour = false;
    if (t.size() == 6) {
        std::int64_t v[4];
        colour = true;
        for (int k = 0; k < 4; ++k) {
            colour = colour && ParseInt(t[2 + static_cast<std::size_t>(k)], &v[k]) && v[k] >= 0 &&
                     v[k] <= 255;
        }
        if (colour) {
            l.rgba = {static_cast<std::uint8_t>(v[0]), static_cast<std::uint8_t>(v[1]),
                      static_cast<std::uint8_t>(v[2]), static_cast<std::uint8_t>(255 - v[3])};
        }
    }
    if (!colour) l.rgba = {0, 0, 0, 0};
    out->labels.push_back(std::move(l));
    out->has_colour.push_back(colour);
}

fs::path Canonical(const fs::path& p) {
    std::error_code ec;
    fs::path c = fs::canonical(p, ec);
    return ec ? fs::path() : c;
}

}  // namespace

std::vector<std::array<std::uint8_t, 3>> ReadMricronLut(const fs::path& path) {
    const std::string what = path.filename().string();
    const std::string bytes = ReadSmallFile(path, what);
    if (bytes.size() != 768) {
        Fail(ErrorCode::kInvalidArgument,
             what + ": " + std::to_string(bytes.size()) +
                 " bytes; a mricron colour table (.lut) holds 768 (256 reds, 256 greens, 256 "
                 "blues).");
    }
    std::vector<std::array<std::uint8_t, 3>> out(256);
    for (std::size_t i = 0; i < 256; ++i) {
        out[i] = {static_cast<std::uint8_t>(bytes[i]), static_cast<std::uint8_t>(bytes[256 + i]),
                  static_cast<std::uint8_t>(bytes[512 + i])};
    }
    return out;
}

LabelText ReadLabelText(const fs::path& path) {
    const std::string what = path.filename().string();
    const std::vector<std::string> lines = Lines(ReadSmallFile(path, what), what);
    LabelText out;
    bool decided = false;
    for (std::size_t n = 0; n < lines.size(); ++n) {
        std::string line = lines[n];
        if (n == 0 && line.rfind("\xef\xbb\xbf", 0) == 0) line.erase(0, 3);  // UTF-8 BOM
        const auto first = line.find_first_not_of(" \t");
        if (first == std::string::npos || line[first] == '#') continue;
        const Context c{what, n + 1};
        if (!decided) {
            out.itk_snap = line.find('"') != std::string::npos;
            decided = true;
        }
        if (out.labels.size() >= kMaxLabels) {
            c.Error("more than " + std::to_string(kMaxLabels) + " labels.");
        }
        if (out.itk_snap) {
            ParseItkSnapLine(line, c, &out);
        } else {
            ParseNameLine(line, c, &out);
        }
    }
    if (out.labels.empty()) Fail(ErrorCode::kInvalidArgument, what + ": holds no labels.");
    // Sort by value (keeping the colour flags with their entries) and refuse duplicates.
    std::vector<std::size_t> order(out.labels.size());
    for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
    std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
        return out.labels[a].value < out.labels[b].value;
    });
    LabelText sorted;
    sorted.itk_snap = out.itk_snap;
    for (std::size_t i : order) {
        if (!sorted.labels.empty() && sorted.labels.back().value == out.labels[i].value) {
            Fail(ErrorCode::kInvalidArgument, what + ": label value " +
                                                  std::to_string(out.labels[i].value) +
                                                  " is listed twice.");
        }
        sorted.labels.push_back(out.labels[i]);
        sorted.has_colour.push_back(out.has_colour[i]);
    }
    return sorted;
}

LabelSidecars FindLabelSidecars(const fs::path& volume_file) {
    const std::string file = volume_file.filename().string();
    const std::string lower = Lower(file);
    std::vector<std::string> stems;
    if (EndsWith(lower, ".gz")) {
        stems.push_back(file.substr(0, file.size() - 3));
    } else {
        stems.push_back(file);
    }
    for (const VolumeExtension& e : kVolumeExtensions) {
        const std::string ext = std::string(".") + e.ext;
        if (EndsWith(lower, ext) && lower.size() > ext.size()) {
            stems.push_back(file.substr(0, file.size() - ext.size()));
            break;
        }
    }
    const fs::path dir = volume_file.parent_path();
    LabelSidecars s;
    std::error_code ec;
    for (const std::string& stem : stems) {
        if (s.lut.empty() && fs::is_regular_file(dir / (stem + ".lut"), ec))
            s.lut = dir / (stem + ".lut");
        for (const char* ext : {".txt", ".label"}) {
            if (s.text.empty() && fs::is_regular_file(dir / (stem + ext), ec))
                s.text = dir / (stem + ext);
        }
    }
    return s;
}

std::vector<LabelInfo> ReadLabelSidecars(const LabelSidecars& given, double max_value,
                                         std::string* source, std::vector<std::string>* warnings) {
    LabelSidecars files = given;
    // Each file on its own: with `warnings`, a bad one is reported there and the other still used.
    const auto attempt = [&](fs::path* p, const auto& read) {
        if (p->empty()) return;
        try {
            // A sidecar must lie in its volume's folder: a link elsewhere is not followed.
            const fs::path real = Canonical(*p);
            const fs::path dir = Canonical(p->parent_path());
            if (real.empty() || dir.empty() || real.parent_path() != dir) {
                Fail(ErrorCode::kInvalidArgument,
                     p->filename().string() + ": a link out of the volume's folder; not read.");
            }
            read(*p);
        } catch (const Error& e) {
            if (!warnings) throw;
            warnings->push_back(std::string("label table: ") + e.what() + " The file was ignored.");
            p->clear();
        }
    };
    std::vector<std::array<std::uint8_t, 3>> lut;
    LabelText text;
    attempt(&files.lut, [&](const fs::path& p) { lut = ReadMricronLut(p); });
    attempt(&files.text, [&](const fs::path& p) { text = ReadLabelText(p); });
    std::vector<LabelInfo> table;
    if (!files.text.empty()) {
        for (std::size_t i = 0; i < text.labels.size(); ++i) {
            LabelInfo l = text.labels[i];
            const auto v = static_cast<std::size_t>(l.value);
            // The file's own colour (ITK-SNAP, FreeSurfer) wins; then the .lut; then the palette.
            if (!text.has_colour[i] && !lut.empty() && v < lut.size()) {
                l.rgba = {lut[v][0], lut[v][1], lut[v][2], static_cast<std::uint8_t>(v ? 255 : 0)};
            } else if (!text.has_colour[i]) {
                const auto c = DefaultLabelColour(static_cast<int>(v));
                l.rgba = {static_cast<std::uint8_t>(std::lround(c[0] * 255)),
                          static_cast<std::uint8_t>(std::lround(c[1] * 255)),
                          static_cast<std::uint8_t>(std::lround(c[2] * 255)),
                          static_cast<std::uint8_t>(std::lround(c[3] * 255))};
            }
            table.push_back(std::move(l));
        }
    } else if (!lut.empty()) {
        const double top = std::clamp(std::floor(max_value), 0.0, 255.0);
        for (std::int64_t v = 1; v <= static_cast<std::int64_t>(top); ++v) {
            const auto& c = lut[static_cast<std::size_t>(v)];
            table.push_back(LabelInfo{v, "", {c[0], c[1], c[2], 255}});
        }
    }
    if (source) {
        source->clear();
        if (!files.lut.empty()) *source = files.lut.filename().string();
        if (!files.text.empty()) {
            if (!source->empty()) *source += " + ";
            *source += files.text.filename().string();
        }
    }
    return table;
}

void AttachLabelSidecars(const fs::path& volume_file, Volume* volume) {
    if (IsFloatType(volume->type)) return;
    const LabelSidecars files = FindLabelSidecars(volume_file);
    if (files.empty()) return;
    std::string source;
    std::vector<LabelInfo> table =
        ReadLabelSidecars(files, volume->ValueRange()[1], &source, &volume->warnings);
    if (source.empty()) return;  // every sidecar was malformed: warned, the header decides
    volume->label_table = std::move(table);
    volume->label_source = std::move(source);
    volume->is_label_map = true;
}

}  // namespace surlens::io
