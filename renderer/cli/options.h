// Command-line parsing for surlens-render: --name value / --flag / -o value, and the value
// syntaxes.
#pragma once

#include <array>
#include <map>
#include <set>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "renderer/io/reader.h"
#include "renderer/transfer_function.h"

namespace surlens::cli {

struct UsageError : std::runtime_error {
    using std::runtime_error::runtime_error;
};

struct Args {
    std::vector<std::string> positional;
    std::map<std::string, std::string> values;
    std::set<std::string> flags;

    bool Has(const std::string& k) const { return values.count(k) > 0; }
    bool Flag(const std::string& k) const { return flags.count(k) > 0; }
    const std::string& Str(const std::string& k) const;
    double Double(const std::string& k) const;
    int Int(const std::string& k, int lo, int hi) const;
    bool Bool(const std::string& k) const;  // on/off, true/false, 1/0
};

// Flags that take no value; everything else starting with -- or -o takes one.
Args ParseArgs(int argc, char** argv);

std::pair<int, int> ParseSize(const std::string& s);             // "WxH"
Vec3d ParseVec3(const std::string& s, const char* what);         // "a,b,c"
Highlight ParseHighlight(const std::string& s);                  // "LO:HI:#RRGGBB[:OPACITY]"
std::array<double, 6> ParseCropFractions(const std::string& s);  // "i0:i1,j0:j1,k0:k1"
// "DXxDYxDZ:TYPE[:SX,SY,SZ[:OFFSET[:be]]]", e.g. "256x256x128:u16:0.5,0.5,1"
io::RawHeader ParseRawHeader(const std::string& s);

}  // namespace surlens::cli
