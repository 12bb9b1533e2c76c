// The text of a DICOM attribute as SurLens shows it (descriptions, identity fields): printable
// ASCII only (DICOM strings may be in any character set; the API's strings stay valid UTF-8),
// padding trimmed at both ends, at most max_len characters; "" when the attribute is absent.
// Used by the DICOM reader and by the server's archive search.
#pragma once

#include <cstddef>
#include <string>

class DcmItem;
class DcmTagKey;

namespace surlens::io {

std::string DicomText(DcmItem* item, const DcmTagKey& tag, std::size_t max_len = 64);

}  // namespace surlens::io
