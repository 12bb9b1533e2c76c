// A small XML tokenizer: renderer/io/xml.h.
#include "renderer/io/xml.h"

#include <cctype>
#include <charconv>
#include <string>
#include <string_view>
#include <system_error>
#include <utility>
#include <vector>

#include "renderer/error.h"

namespace surlens::io {

namespace {

constexpr int kMaxDepth = 64;
constexpr std::size_t kMaxElements = 1u << 16;
constexpr std::size_t kMaxAttributes = 256;

bool IsNameChar(char c) {
    return std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == ':' || c == '-' ||
           c == '.';
}

class XmlParser {
  public:
    XmlParser(std::string_view text, const std::string& name, const XmlOptions& options)
        : s_(text), name_(name), options_(options) {}

    XmlDocument Parse() {
        XmlDocument doc;
        std::vector<std::size_t> stack;
        bool root_closed = false;
        if (s_.substr(0, 3) == "\xEF\xBB\xBF") pos_ = 3;  // UTF-8 byte order mark
        while (pos_ < s_.size()) {
            const std::size_t lt = s_.find('<', pos_);
            if (lt == std::string_view::npos) {
                CheckSpace(pos_, s_.size(), stack);
                pos_ = s_.size();
                break;
            }
            CheckSpace(pos_, lt, stack);
            pos_ = lt;
            if (Starts("<?")) {
                SkipPast("?>", "processing instruction");
            } else if (Starts("<!--")) {
                SkipPast("-->", "comment");
            } else if (Starts("<![CDATA[")) {
                if (stack.empty()) Bad("the XML has character data outside the root.");
                SkipPast("]]>", "CDATA section");
            } else if (Starts("<!")) {
                SkipPast(">", "declaration");
            } else if (Starts("</")) {
                pos_ += 2;
                const std::string tag = ReadName();
                SkipSpace();
                Expect('>');
                if (stack.empty() || doc.elements[stack.back()].name != tag) {
                    Bad("the XML end tag </" + tag.substr(0, 64) +
                        "> does not match the open element.");
                }
                doc.elements[stack.back()].content_end = lt;
                stack.pop_back();
                if (stack.empty()) root_closed = true;
            } else {
                if (root_closed) Bad("the XML has more than one root element.");
                if (doc.elements.size() >= kMaxElements) {
                    Bad("the XML has more than " + std::to_string(kMaxElements) + " elements.");
                }
                ++pos_;
                XmlElement el;
                el.name = ReadName();
                bool self_closing = false;
                for (;;) {
                    const bool spaced = SkipSpace();
                    if (pos_ >= s_.size()) Bad("the XML ends inside a tag.");
                    if (s_[pos_] == '>') {
                        ++pos_;
                        break;
                    }
                    if (Starts("/>")) {
                        pos_ += 2;
                        self_closing = true;
                        break;
                    }
                    if (!spaced) Bad("the XML tag <" + el.name + "> is malformed.");
                    if (el.attrs.size() >= kMaxAttributes) {
                        Bad("the XML tag <" + el.name + "> has too many attributes.");
                    }
                    std::string key = ReadName();
                    SkipSpace();
                    Expect('=');
                    SkipSpace();
                    el.attrs.emplace_back(std::move(key), ReadValue());
                }
                const std::size_t index = doc.elements.size();
                if (!stack.empty()) doc.elements[stack.back()].children.push_back(index);
                el.content_begin = el.content_end = pos_;
                const bool raw = !options_.raw_element.empty() && el.name == options_.raw_element &&
                                 !self_closing;
                doc.elements.push_back(std::move(el));
                if (raw) {
                    // Raw bytes follow: stop tokenizing at the marker.
                    SkipSpace();
                    if (pos_ >= s_.size() || s_[pos_] != options_.raw_marker) {
                        Bad("<" + std::string(options_.raw_element) +
                            "> does not start with the '" + options_.raw_marker + "' marker.");
                    }
                    doc.has_raw = true;
                    doc.raw_element = index;
                    doc.raw_data = pos_ + 1;
                    return doc;
                }
                if (!self_closing) {
                    if (static_cast<int>(stack.size()) >= kMaxDepth) {
                        Bad("the XML nests deeper than " + std::to_string(kMaxDepth) +
                            " elements.");
                    }
                    stack.push_back(index);
                } else if (stack.empty()) {
                    root_closed = true;
                }
            }
        }
        if (doc.elements.empty()) Bad("the file holds no XML element" + Hint());
        if (!stack.empty()) {
            Bad("the XML ends before <" + doc.elements[stack.back()].name +
                "> is closed (the file is truncated).");
        }
        return doc;
    }

  private:
    [[noreturn]] void Bad(const std::string& what) const {
        Fail(ErrorCode::kInvalidArgument, name_ + ": " + what);
    }

    // The end of a message about a text that is not XML: "." or "; HINT".
    std::string Hint() const {
        return options_.hint.empty() ? std::string(".") : "; " + std::string(options_.hint);
    }

    bool Starts(std::string_view p) const { return s_.substr(pos_, p.size()) == p; }

    void SkipPast(std::string_view end, const char* what) {
        const std::size_t at = s_.find(end, pos_);
        if (at == std::string_view::npos) Bad(std::string("the XML ends inside a ") + what + ".");
        pos_ = at + end.size();
    }

    bool SkipSpace() {
        const std::size_t start = pos_;
        while (pos_ < s_.size() && IsXmlSpace(s_[pos_])) ++pos_;
        return pos_ > start;
    }

    // Text outside the root must be blank (catches binary files and stray text).
    void CheckSpace(std::size_t from, std::size_t to, const std::vector<std::size_t>& stack) const {
        if (!stack.empty()) return;
        for (std::size_t i = from; i < to; ++i) {
            if (!IsXmlSpace(s_[i])) {
                Bad("the file is not XML (text outside the root element)" + Hint());
            }
        }
    }

    void Expect(char c) {
        if (pos_ >= s_.size() || s_[pos_] != c) {
            Bad(std::string("the XML is malformed near byte ") + std::to_string(pos_) +
                " (expected '" + c + "').");
        }
        ++pos_;
    }

    std::string ReadName() {
        const std::size_t start = pos_;
        while (pos_ < s_.size() && IsNameChar(s_[pos_]) && pos_ - start < 256) ++pos_;
        if (pos_ == start) {
            Bad("the XML is malformed near byte " + std::to_string(pos_) + " (expected a name).");
        }
        return std::string(s_.substr(start, pos_ - start));
    }

    std::string ReadValue() {
        if (pos_ >= s_.size() || (s_[pos_] != '"' && s_[pos_] != '\'')) {
            Bad("the XML attribute near byte " + std::to_string(pos_) + " is not quoted.");
        }
        const char quote = s_[pos_++];
        const std::size_t end = s_.find(quote, pos_);
        if (end == std::string_view::npos) Bad("the XML ends inside an attribute value.");
        const std::string_view raw = s_.substr(pos_, end - pos_);
        pos_ = end + 1;
        std::string out;
        out.reserve(raw.size());
        for (std::size_t i = 0; i < raw.size(); ++i) {
            if (raw[i] != '&') {
                out.push_back(raw[i]);
                continue;
            }
            const std::size_t semi = raw.find(';', i);
            if (semi == std::string_view::npos || semi - i > 10) {
                out.push_back('&');
                continue;
            }
            const std::string_view ent = raw.substr(i + 1, semi - i - 1);
            char c = 0;
            if (ent == "amp")
                c = '&';
            else if (ent == "lt")
                c = '<';
            else if (ent == "gt")
                c = '>';
            else if (ent == "quot")
                c = '"';
            else if (ent == "apos")
                c = '\'';
            else if (ent.size() > 1 && ent[0] == '#') {
                unsigned code = 0;
                const bool hex = ent[1] == 'x' || ent[1] == 'X';
                const std::string_view digits = ent.substr(hex ? 2 : 1);
                const auto [p, ec] = std::from_chars(digits.data(), digits.data() + digits.size(),
                                                     code, hex ? 16 : 10);
                if (ec == std::errc() && p == digits.data() + digits.size() && code > 0 &&
                    code < 128) {
                    c = static_cast<char>(code);
                }
            }
            if (c == 0) {
                out.push_back('&');
                continue;
            }
            out.push_back(c);
            i = semi;
        }
        return out;
    }

    std::string_view s_;
    const std::string& name_;
    const XmlOptions& options_;
    std::size_t pos_ = 0;
};

}  // namespace

const std::string* XmlElement::Attr(std::string_view key) const {
    for (const auto& [k, v] : attrs) {
        if (k == key) return &v;
    }
    return nullptr;
}

const XmlElement* XmlDocument::Child(const XmlElement& el, std::string_view tag) const {
    for (std::size_t c : el.children) {
        if (elements[c].name == tag) return &elements[c];
    }
    return nullptr;
}

XmlDocument ParseXml(std::string_view text, const std::string& name, const XmlOptions& options) {
    return XmlParser(text, name, options).Parse();
}

}  // namespace surlens::io
