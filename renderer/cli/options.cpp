#include "renderer/cli/options.h"

#include <cmath>
#include <cstdlib>
#include <sstream>

namespace surlens::cli {

namespace {

const std::set<std::string> kFlags = {"gradient-opacity", "ortho", "no-skip", "no-jitter"};

double ToDouble(const std::string& s, const std::string& what) {
    char* end = nullptr;
    const double v = std::strtod(s.c_str(), &end);
    if (s.empty() || end != s.c_str() + s.size() || !std::isfinite(v)) {
        throw UsageError(what + " needs a number, got '" + s + "'");
    }
    return v;
}

std::vector<std::string> Split(const std::string& s, char sep) {
    std::vector<std::string> out;
    std::string cur;
    std::istringstream in(s);
    while (std::getline(in, cur, sep)) out.push_back(cur);
    if (!s.empty() && s.back() == sep) out.emplace_back();
    return out;
}

}  // namespace

const std::string& Args::Str(const std::string& k) const { return values.at(k); }

double Args::Double(const std::string& k) const { return ToDouble(Str(k), "--" + k); }

int Args::Int(const std::string& k, int lo, int hi) const {
    const double v = Double(k);
    if (v != std::floor(v) || v < lo || v > hi) {
        throw UsageError("--" + k + " needs an integer in [" + std::to_string(lo) + ", " +
                         std::to_string(hi) + "]");
    }
    return static_cast<int>(v);
}

bool Args::Bool(const std::string& k) const {
    const std::string& v = Str(k);
    if (v == "on" || v == "true" || v == "1") return true;
    if (v == "off" || v == "false" || v == "0") return false;
    throw UsageError("--" + k + " needs on or off");
}

Args ParseArgs(int argc, char** argv) {
    Args a;
    for (int i = 0; i < argc; ++i) {
        const std::string s = argv[i];
        if (s == "-o" || (s.size() > 2 && s.compare(0, 2, "--") == 0)) {
            const std::string key = s == "-o" ? "o" : s.substr(2);
            if (kFlags.count(key)) {
                a.flags.insert(key);
                continue;
            }
            if (i + 1 >= argc) throw UsageError(s + " needs a value");
            a.values[key] = argv[++i];
        } else if (!s.empty() && s[0] == '-' && s.size() > 1 &&
                   !(std::isdigit(static_cast<unsigned char>(s[1])))) {
            throw UsageError("unknown option " + s);
        } else {
            a.positional.push_back(s);
        }
    }
    return a;
}

std::pair<int, int> ParseSize(const std::string& s) {
    const auto x = s.find('x');
    if (x == std::string::npos) throw UsageError("--size needs WxH, got '" + s + "'");
    const double w = ToDouble(s.substr(0, x), "--size"), h = ToDouble(s.substr(x + 1), "--size");
    if (w < 1 || h < 1 || w != std::floor(w) || h != std::floor(h) || w > 1e6 || h > 1e6) {
        throw UsageError("--size needs positive integers WxH, got '" + s + "'");
    }
    return {static_cast<int>(w), static_cast<int>(h)};
}

Vec3d ParseVec3(const std::string& s, const char* what) {
    const auto parts = Split(s, ',');
    if (parts.size() != 3)
        throw UsageError(std::string(what) + " needs three comma-separated numbers");
    return {ToDouble(parts[0], what), ToDouble(parts[1], what), ToDouble(parts[2], what)};
}

Highlight ParseHighlight(const std::string& s) {
    const auto parts = Split(s, ':');
    if (parts.size() < 3 || parts.size() > 4)
        throw UsageError("--highlight needs LO:HI:#RRGGBB[:OPACITY]");
    Highlight h;
    h.lo = ToDouble(parts[0], "--highlight");
    h.hi = ToDouble(parts[1], "--highlight");
    std::string hex = parts[2];
    if (!hex.empty() && hex[0] == '#') hex = hex.substr(1);
    if (hex.size() != 6 || hex.find_first_not_of("0123456789abcdefABCDEF") != std::string::npos) {
        throw UsageError("--highlight colour must be #RRGGBB");
    }
    const long rgb = std::strtol(hex.c_str(), nullptr, 16);
    h.r = static_cast<double>((rgb >> 16) & 255) / 255.0;
    h.g = static_cast<double>((rgb >> 8) & 255) / 255.0;
    h.b = static_cast<double>(rgb & 255) / 255.0;
    if (parts.size() == 4) h.opacity = ToDouble(parts[3], "--highlight");
    if (h.lo > h.hi) throw UsageError("--highlight needs LO <= HI");
    return h;
}

std::array<double, 6> ParseCropFractions(const std::string& s) {
    const auto axes = Split(s, ',');
    if (axes.size() != 3) throw UsageError("--crop needs I0:I1,J0:J1,K0:K1");
    std::array<double, 6> c{};
    for (int a = 0; a < 3; ++a) {
        const auto lr = Split(axes[static_cast<std::size_t>(a)], ':');
        if (lr.size() != 2) throw UsageError("--crop needs I0:I1,J0:J1,K0:K1");
        c[static_cast<std::size_t>(a)] = ToDouble(lr[0], "--crop");
        c[static_cast<std::size_t>(a) + 3] = ToDouble(lr[1], "--crop");
    }
    return c;
}

io::RawHeader ParseRawHeader(const std::string& s) {
    const auto parts = Split(s, ':');
    if (parts.size() < 2) throw UsageError("--raw needs DXxDYxDZ:TYPE[:SX,SY,SZ[:OFFSET[:be]]]");
    io::RawHeader h;
    const auto d = Split(parts[0], 'x');
    if (d.size() != 3) throw UsageError("--raw dimensions must be DXxDYxDZ");
    for (int a = 0; a < 3; ++a) {
        const double v = ToDouble(d[static_cast<std::size_t>(a)], "--raw");
        if (v < 1 || v != std::floor(v) || v > 1e9)
            throw UsageError("--raw dimensions must be positive integers");
        h.dims[static_cast<std::size_t>(a)] = static_cast<std::int64_t>(v);
    }
    if (!ParseScalarType(parts[1], &h.type))
        throw UsageError("--raw type must be u8, i8, u16, i16, u32, i32, f32 or f64");
    if (parts.size() > 2) h.spacing = ParseVec3(parts[2], "--raw spacing");
    if (parts.size() > 3) {
        const double off = ToDouble(parts[3], "--raw offset");
        if (off < 0 || off != std::floor(off))
            throw UsageError("--raw offset must be a non-negative integer");
        h.offset = static_cast<std::uint64_t>(off);
    }
    if (parts.size() > 4) h.big_endian = parts[4] == "be";
    return h;
}

}  // namespace surlens::cli
