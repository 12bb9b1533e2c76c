// A small XML tokenizer (no XML library) for the readers of XML formats (VTK XML ImageData,
// renderer/io/vti.cpp): the elements of a text with their attributes and where their content
// lies in the text. Attribute values have the predefined entities (&amp; &lt; &gt; &quot; &apos;)
// and ASCII character references decoded; anything else is kept as written. Comments, processing
// instructions, declarations and CDATA sections are skipped; text outside the root element must
// be white space. The document is bounded in elements, attributes per element and nesting depth.
// Every problem throws surlens::Error kInvalidArgument "NAME: the XML ...".
#pragma once

#include <cstddef>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace surlens::io {

// XML white space: space, tab, CR, LF.
inline bool IsXmlSpace(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\n'; }

struct XmlElement {
    std::string name;
    std::vector<std::pair<std::string, std::string>> attrs;
    std::vector<std::size_t> children;
    std::size_t content_begin = 0;  // text between the start tag and the end tag
    std::size_t content_end = 0;

    // The value of attribute `key`, or null.
    const std::string* Attr(std::string_view key) const;
};

struct XmlDocument {
    std::vector<XmlElement> elements;  // elements[0] is the root
    // XmlOptions::raw_element: whether it was found, its index and the offset in the text of the
    // byte after its marker (where its raw content starts).
    bool has_raw = false;
    std::size_t raw_element = 0;
    std::size_t raw_data = 0;

    // The first child of `el` named `tag`, or null.
    const XmlElement* Child(const XmlElement& el, std::string_view tag) const;
};

struct XmlOptions {
    // An element whose content is not XML (VTK's <AppendedData>, raw bytes after a '_'): the
    // tokenizer stops after its start tag, at `raw_marker`, which must come next (white space
    // aside). Empty: none.
    std::string_view raw_element;
    char raw_marker = '_';
    // Added to the messages for a text that is not XML at all, e.g. "is it a .vti file?".
    std::string_view hint;
};

// Tokenizes `text`; `name` (the file) starts every error message.
XmlDocument ParseXml(std::string_view text, const std::string& name,
                     const XmlOptions& options = {});

}  // namespace surlens::io
