// Random names for temporary, staged and quarantined files in the state folder: 16 hex digits from
// one process-wide generator (seeded by std::random_device, guarded by a mutex). Unique enough for
// file names that must not collide between threads or restarts; not for secrets.
#pragma once

#include <string>

namespace surlens::server {

std::string RandomHex();

}  // namespace surlens::server
