// Label tables of label maps, read from the files that atlases ship beside the volume. The one
// place that knows these formats:
//   - mricron / ImageJ colour table (.lut): 768 bytes, 256 reds, then 256 greens, then 256 blues;
//     the entry's index is the label value, index 0 is the background (hidden).
//   - a label name list (.txt): lines "VALUE NAME [more columns]" (mricron's aal.nii.txt,
//     "1 Precentral_L 2001"; JHU's "0<TAB>Unclassified"); when the columns after the name are
//     exactly four integers 0..255 they are FreeSurfer's "R G B A" (A: transparency, 0 opaque).
//   - an ITK-SNAP label description file (.txt or .label): lines
//     `IDX R G B A VIS MSH "LABEL"`, A the opacity 0..1, VIS 0 hides the label.
// '#' starts a comment line; blank lines and CR line ends are fine. Every reader bounds the file
// (kMaxSidecarBytes), the entries (kMaxLabels) and the names (kMaxLabelName) and throws
// surlens::Error (kInvalidArgument) with one sentence naming the file (its name only) and line,
// never quoting the file's content.
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "renderer/volume.h"

namespace surlens::io {

constexpr std::uintmax_t kMaxSidecarBytes = 4u << 20;
constexpr std::size_t kMaxLabels = 4096;        // entries in one table
constexpr std::int64_t kMaxLabelValue = 65535;  // label values lie in 0..65535
constexpr std::size_t kMaxLabelName = 128;      // bytes of UTF-8

// 256 RGB colours of a mricron .lut, index = label value.
std::vector<std::array<std::uint8_t, 3>> ReadMricronLut(const std::filesystem::path& path);

// A text label file of either kind (ITK-SNAP when its first entry line holds a quoted label, else
// a name list). Sorted by value; entries without a colour in the file have rgba {0, 0, 0, 0} and
// has_colour[i] false.
struct LabelText {
    std::vector<LabelInfo> labels;
    std::vector<bool> has_colour;
    bool itk_snap = false;
};
LabelText ReadLabelText(const std::filesystem::path& path);

// The sidecar files beside a volume file that exist: <stem>.lut and <stem>.txt or <stem>.label,
// for stem = the file name without ".gz" ("aal.nii") or without its volume extension ("aal");
// the first stem with a file wins. Empty paths when absent.
struct LabelSidecars {
    std::filesystem::path lut, text;
    bool empty() const { return lut.empty() && text.empty(); }
};
LabelSidecars FindLabelSidecars(const std::filesystem::path& volume_file);

// One table from the sidecars: with a name list, its entries (colours from the .lut where the
// value has one, else from the file, else LabelColours::Default's palette); with a .lut alone,
// values 1..max_value (at most 255) with the .lut's colours. Value 0 from a .lut is hidden.
// `source` gets the names of the files used ("aal.nii.lut + aal.nii.txt"). A malformed sidecar,
// or one that is a link out of the volume's folder, throws as the readers do; with `warnings` it
// becomes a warning there instead and the other file is still used.
std::vector<LabelInfo> ReadLabelSidecars(const LabelSidecars& files, double max_value,
                                         std::string* source,
                                         std::vector<std::string>* warnings = nullptr);

// For the readers: when `volume` holds integers and sidecars lie beside `volume_file`, reads them
// into volume->label_table (and label_source) and marks the volume a label map. A malformed
// sidecar does not stop the volume: it becomes a warning naming the file, and the volume keeps
// what its header says.
void AttachLabelSidecars(const std::filesystem::path& volume_file, Volume* volume);

}  // namespace surlens::io
