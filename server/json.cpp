// Boost.JSON, header-only: its implementation is compiled here, once for the whole daemon.
#include "server/json.h"

#include <boost/json/src.hpp>
#include <cerrno>
#include <cstdlib>
#include <string>

namespace surlens::server {

namespace {

namespace json = boost::json;
using ec_t = boost::system::error_code;

// The handler of boost::json::parser (a value_stack fed by the SAX callbacks), except that doubles
// come from their text. The text of a number may arrive in pieces (on_number_part), so it is
// gathered until its last piece (on_double).
struct ExactHandler {
    static constexpr std::size_t max_object_size = json::object::max_size();
    static constexpr std::size_t max_array_size = json::array::max_size();
    static constexpr std::size_t max_key_size = json::string::max_size();
    static constexpr std::size_t max_string_size = json::string::max_size();

    json::value_stack st;
    std::string number;

    bool on_document_begin(ec_t&) { return true; }
    bool on_document_end(ec_t&) { return true; }
    bool on_object_begin(ec_t&) { return true; }
    bool on_object_end(std::size_t n, ec_t&) {
        st.push_object(n);
        return true;
    }
    bool on_array_begin(ec_t&) { return true; }
    bool on_array_end(std::size_t n, ec_t&) {
        st.push_array(n);
        return true;
    }
    bool on_key_part(json::string_view s, std::size_t, ec_t&) {
        st.push_chars(s);
        return true;
    }
    bool on_key(json::string_view s, std::size_t, ec_t&) {
        st.push_key(s);
        return true;
    }
    bool on_string_part(json::string_view s, std::size_t, ec_t&) {
        st.push_chars(s);
        return true;
    }
    bool on_string(json::string_view s, std::size_t, ec_t&) {
        st.push_string(s);
        return true;
    }
    bool on_number_part(json::string_view s, ec_t&) {
        number.append(s.data(), s.size());
        return true;
    }
    bool on_int64(std::int64_t i, json::string_view, ec_t&) {
        number.clear();
        st.push_int64(i);
        return true;
    }
    bool on_uint64(std::uint64_t u, json::string_view, ec_t&) {
        number.clear();
        st.push_uint64(u);
        return true;
    }
    bool on_double(double d, json::string_view s, ec_t&) {
        number.append(s.data(), s.size());
        errno = 0;
        char* end = nullptr;
        const double exact = std::strtod(number.c_str(), &end);
        // The parser has already checked the grammar; strtod only fixes the rounding. Out of
        // range (ERANGE) keeps the parser's value (infinity or zero), as boost::json::parse does.
        st.push_double(end == number.c_str() + number.size() && errno == 0 ? exact : d);
        number.clear();
        return true;
    }
    bool on_bool(bool b, ec_t&) {
        st.push_bool(b);
        return true;
    }
    bool on_null(ec_t&) {
        st.push_null();
        return true;
    }
    bool on_comment_part(json::string_view, ec_t&) { return true; }
    bool on_comment(json::string_view, ec_t&) { return true; }
};

}  // namespace

json::value ParseJsonExact(std::string_view text, ec_t& ec) {
    json::basic_parser<ExactHandler> p{json::parse_options{}};
    p.handler().st.reset();
    const std::size_t used = p.write_some(false, text.data(), text.size(), ec);
    if (!ec && used < text.size()) ec = json::error::extra_data;
    if (ec) return nullptr;
    return p.handler().st.release();
}

}  // namespace surlens::server
