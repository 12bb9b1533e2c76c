#include "server/random_name.h"

#include <mutex>
#include <random>
#include <sstream>

namespace surlens::server {

std::string RandomHex() {
    static std::mutex m;
    static std::mt19937_64 rng(std::random_device{}());
    std::uint64_t v = 0;
    {
        std::lock_guard<std::mutex> lock(m);
        v = rng();
    }
    std::ostringstream s;
    s << std::hex << v;
    return s.str();
}

}  // namespace surlens::server
