// The XML tokenizer (renderer/io/xml.h) on its own: elements, attributes and content offsets, the
// raw element that stops it (VTK's <AppendedData>), and malformed texts refused with their
// messages. The .vti reader's tests (vti_test.cpp) cover it inside whole files.
#include "renderer/io/xml.h"

#include <gtest/gtest.h>

#include <string>
#include <string_view>
#include <vector>

#include "renderer/error.h"

namespace surlens {
namespace {

using io::ParseXml;
using io::XmlDocument;
using io::XmlElement;
using io::XmlOptions;

std::string Content(std::string_view text, const XmlElement& el) {
    return std::string(text.substr(el.content_begin, el.content_end - el.content_begin));
}

void ExpectRefused(std::string_view text, const std::string& message,
                   const XmlOptions& options = {}) {
    try {
        ParseXml(text, "f.xml", options);
        ADD_FAILURE() << "parsed '" << text << "' without an error";
    } catch (const Error& e) {
        EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument) << text;
        EXPECT_EQ(std::string(e.what()), message) << text;
    }
}

TEST(Xml, ElementsAttributesAndContent) {
    const std::string text =
        "\xEF\xBB\xBF<?xml version=\"1.0\"?>\n<!-- c --><!DOCTYPE x>\n"
        "<a k='1' q=\"x &amp; &lt;y&gt; &quot;&apos; &#65;&#x42; &bogus; & end\">\n"
        "  <b>text<![CDATA[ <not/> ]]></b><c/><b id=\"2\">more</b>\n"
        "</a>\n";
    const XmlDocument doc = ParseXml(text, "f.xml");
    ASSERT_EQ(doc.elements.size(), 4u);
    const XmlElement& a = doc.elements[0];
    EXPECT_EQ(a.name, "a");
    ASSERT_NE(a.Attr("k"), nullptr);
    EXPECT_EQ(*a.Attr("k"), "1");
    EXPECT_EQ(*a.Attr("q"), "x & <y> \"' AB &bogus; & end");
    EXPECT_EQ(a.Attr("missing"), nullptr);
    EXPECT_EQ(a.children, (std::vector<std::size_t>{1, 2, 3}));
    const XmlElement* b = doc.Child(a, "b");
    ASSERT_NE(b, nullptr);
    EXPECT_EQ(b, &doc.elements[1]);  // the first of that name
    EXPECT_EQ(Content(text, *b), "text<![CDATA[ <not/> ]]>");
    EXPECT_EQ(Content(text, doc.elements[2]), "");
    EXPECT_EQ(Content(text, doc.elements[3]), "more");
    EXPECT_EQ(doc.Child(a, "d"), nullptr);
    EXPECT_FALSE(doc.has_raw);
}

TEST(Xml, StopsAtTheRawElementsMarker) {
    const XmlOptions options{"Raw", '_', ""};
    const std::string text = "<r><x/><Raw enc=\"raw\">\n  _\x01\x02<</garbage";
    const XmlDocument doc = ParseXml(text, "f.xml", options);
    ASSERT_TRUE(doc.has_raw);
    EXPECT_EQ(doc.elements[doc.raw_element].name, "Raw");
    EXPECT_EQ(*doc.elements[doc.raw_element].Attr("enc"), "raw");
    EXPECT_EQ(doc.raw_data, text.find('_') + 1);
    // A self-closing raw element has no content: tokenizing goes on.
    EXPECT_FALSE(ParseXml("<r><Raw/></r>", "f.xml", options).has_raw);
    // Without the option the element is plain XML.
    EXPECT_FALSE(ParseXml("<r><Raw>_</Raw></r>", "f.xml").has_raw);
    ExpectRefused("<r><Raw>x_", "f.xml: <Raw> does not start with the '_' marker.", options);
}

TEST(Xml, RefusesMalformedTexts) {
    ExpectRefused("", "f.xml: the file holds no XML element.");
    ExpectRefused("  \n", "f.xml: the file holds no XML element; is it a .vti file?",
                  {"", '_', "is it a .vti file?"});
    ExpectRefused("junk<a/>", "f.xml: the file is not XML (text outside the root element).");
    ExpectRefused("<a/>junk",
                  "f.xml: the file is not XML (text outside the root element); is it a .vti file?",
                  {"", '_', "is it a .vti file?"});
    ExpectRefused("<a></b>", "f.xml: the XML end tag </b> does not match the open element.");
    ExpectRefused("<a/><b/>", "f.xml: the XML has more than one root element.");
    ExpectRefused("<a><b>", "f.xml: the XML ends before <b> is closed (the file is truncated).");
    ExpectRefused("<a k", "f.xml: the XML is malformed near byte 4 (expected '=').");
    ExpectRefused("<a k=1/>", "f.xml: the XML attribute near byte 5 is not quoted.");
    ExpectRefused("<a k=\"1/>", "f.xml: the XML ends inside an attribute value.");
    ExpectRefused("<a k=\"1\"j=\"2\"/>", "f.xml: the XML tag <a> is malformed.");
    ExpectRefused("<a", "f.xml: the XML ends inside a tag.");
    ExpectRefused("< a/>", "f.xml: the XML is malformed near byte 1 (expected a name).");
    ExpectRefused("<a><!-- x", "f.xml: the XML ends inside a comment.");
    ExpectRefused("<![CDATA[x]]><a/>", "f.xml: the XML has character data outside the root.");
}

TEST(Xml, BoundsDepthElementsAndAttributes) {
    std::string deep;
    for (int n = 0; n < 65; ++n) deep += "<e>";
    ExpectRefused(deep, "f.xml: the XML nests deeper than 64 elements.");
    std::string many = "<a>";
    for (int n = 0; n < 70000; ++n) many += "<b/>";
    ExpectRefused(many + "</a>", "f.xml: the XML has more than 65536 elements.");
    std::string attrs = "<a";
    for (int n = 0; n < 257; ++n) attrs += " k" + std::to_string(n) + "=\"\"";
    ExpectRefused(attrs + "/>", "f.xml: the XML tag <a> has too many attributes.");
}

}  // namespace
}  // namespace surlens
