// Boost.JSON helpers for the daemon.
#pragma once

#include <boost/json/value.hpp>
#include <string_view>

namespace surlens::server {

// Parses JSON text like boost::json::parse, but converts every number with a fraction or an
// exponent from its text with std::strtod, so a double written by boost::json::serialize reads
// back bit for bit. Boost 1.81's own parser rounds about one double in seven to a neighbour, which
// changes a stored volume's geometry and with it the volume's content id. On bad text `ec` is set
// and a null value returned.
boost::json::value ParseJsonExact(std::string_view text, boost::system::error_code& ec);

}  // namespace surlens::server
