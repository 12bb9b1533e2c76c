// Boost.JSON, header-only: its implementation is compiled here, once for the whole daemon.
#include <boost/json/src.hpp>
