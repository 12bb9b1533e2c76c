// DICOM reader (renderer/io/dicom_internal.h): series assembly and the public entry points.
#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <exception>
#include <map>
#include <mutex>
#include <new>
#include <numbers>
#include <set>
#include <string>
#include <system_error>
#include <thread>
#include <tuple>
#include <utility>
#include <vector>

#include "renderer/cores.h"
#include "renderer/error.h"
#include "renderer/io/dicom_internal.h"
#include "renderer/io/reader.h"
#include "renderer/vec3.h"

namespace surlens::io {

namespace dicom {
namespace {

constexpr int kMaxStacks = 64;  // distinct (size, orientation) groups tracked

// Geometry tolerances.
constexpr double kOrientationTolerance = 5e-3;  // per direction-cosine component
constexpr double kSamePositionMm = 1e-3;        // slices closer than this share a position
constexpr double kUnevenFraction = 0.01;        // >1% spacing variation is "uneven"
constexpr double kTiltDegrees = 0.05;           // drift off the normal beyond this is a tilt

// Coordinates beyond this (10 km) are corrupt headers; they would overflow the geometry maths.
constexpr double kMaxMm = 1e7;

// Pixel decoding runs on up to this many threads, one per this many objects at least.
constexpr std::size_t kMaxDecodeThreads = 4;
constexpr std::size_t kObjectsPerDecodeThread = 16;

using vec3::Cross;
using vec3::Dot;
using vec3::Norm;
using vec3::Scale;
using vec3::Sub;

std::string SeriesLabel(const std::string& uid) {
    return uid.empty() ? std::string("(without SeriesInstanceUID)") : uid;
}

bool SameStack(const ObjectInfo& a, const FrameInfo& fa, const ObjectInfo& b, const FrameInfo& fb) {
    if (a.rows != b.rows || a.cols != b.cols || a.bits_allocated != b.bits_allocated ||
        a.is_signed != b.is_signed || fa.has_orientation != fb.has_orientation) {
        return false;
    }
    if (!fa.has_orientation) return true;
    for (int c = 0; c < 3; ++c) {
        if (std::abs(fa.row[c] - fb.row[c]) > kOrientationTolerance ||
            std::abs(fa.col[c] - fb.col[c]) > kOrientationTolerance) {
            return false;
        }
    }
    return true;
}

std::string StackLabel(const ObjectInfo& o, const FrameInfo& f) {
    std::string s = std::to_string(o.cols) + "x" + std::to_string(o.rows);
    if (f.has_orientation) {
        s += ", orientation " + Fmt(f.row[0], 3) + "\\" + Fmt(f.row[1], 3) + "\\" +
             Fmt(f.row[2], 3) + "\\" + Fmt(f.col[0], 3) + "\\" + Fmt(f.col[1], 3) + "\\" +
             Fmt(f.col[2], 3);
    } else {
        s += ", no orientation";
    }
    return s;
}

// One series: its image objects, the usable ones deduplicated, and their frames in stacks.
struct SeriesEntry {
    std::vector<std::size_t> objects;  // all image objects, path order
    std::size_t copies = 0;            // objects repeating a SOP instance already seen
    std::size_t unloadable = 0;
    std::string first_unloadable;  // "FILE: problem"
    ErrorCode unloadable_code = ErrorCode::kInvalidArgument;
    std::int64_t frames = 0;  // frames of the usable objects
    std::vector<std::vector<std::int64_t>> stacks;
    std::vector<std::int64_t> overflow;  // frames beyond kMaxStacks distinct stacks
    std::size_t best_stack = 0;
    std::size_t BestSize() const { return stacks.empty() ? 0 : stacks[best_stack].size(); }
};

void BuildSeries(const Scan& scan, SeriesEntry* entry) {
    std::set<std::pair<std::string, std::int64_t>> seen;
    for (const std::size_t n : entry->objects) {
        const ObjectInfo& o = scan.objects[n];
        if (!o.problem.empty()) {
            if (entry->unloadable++ == 0) {
                entry->first_unloadable = o.display + ": " + o.problem;
                entry->unloadable_code = o.problem_code;
            }
            continue;
        }
        if (!o.sop_uid.empty() && !seen.insert({o.sop_uid, o.frames}).second) {
            ++entry->copies;
            continue;
        }
        entry->frames += o.frames;
        for (std::size_t f = o.first_frame; f < o.first_frame + static_cast<std::size_t>(o.frames);
             ++f) {
            const FrameInfo& fi = scan.frames[f];
            bool placed = false;
            for (auto& st : entry->stacks) {
                const FrameInfo& rep = scan.frames[static_cast<std::size_t>(st.front())];
                if (SameStack(scan.objects[rep.object], rep, o, fi)) {
                    st.push_back(static_cast<std::int64_t>(f));
                    placed = true;
                    break;
                }
            }
            if (placed) continue;
            if (entry->stacks.size() < static_cast<std::size_t>(kMaxStacks)) {
                entry->stacks.push_back({static_cast<std::int64_t>(f)});
            } else {
                entry->overflow.push_back(static_cast<std::int64_t>(f));
            }
        }
    }
    for (std::size_t s = 1; s < entry->stacks.size(); ++s) {
        if (entry->stacks[s].size() > entry->stacks[entry->best_stack].size())
            entry->best_stack = s;
    }
}

bool Plausible(const Vec3d& p) {
    return std::abs(p[0]) < kMaxMm && std::abs(p[1]) < kMaxMm && std::abs(p[2]) < kMaxMm;
}

double Median(std::vector<double> v) {
    if (v.empty()) return 0;
    const std::size_t mid = v.size() / 2;
    std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid), v.end());
    double m = v[mid];
    if (v.size() % 2 == 0) {
        const double lower =
            *std::max_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid));
        m = 0.5 * (m + lower);
    }
    return m;
}

// The ordered slices of the volume: frame record per slot (-1: a filled gap).
struct Layout {
    std::vector<std::int64_t> slot_frame;
    Vec3d origin{0, 0, 0};
    std::array<Vec3d, 3> axes{Vec3d{1, 0, 0}, Vec3d{0, 1, 0}, Vec3d{0, 0, 1}};
    double slice_spacing = 1;
    std::int64_t time_frames = 1;
};

// Temporal (or duplicate) order of frames sharing a position.
bool TemporalLess(const Scan& scan, std::int64_t a, std::int64_t b) {
    const FrameInfo& fa = scan.frames[static_cast<std::size_t>(a)];
    const FrameInfo& fb = scan.frames[static_cast<std::size_t>(b)];
    const ObjectInfo& oa = scan.objects[fa.object];
    const ObjectInfo& ob = scan.objects[fb.object];
    if (oa.instance != ob.instance) return oa.instance < ob.instance;
    if (fa.object != fb.object) return fa.object < fb.object;  // objects are in path order
    return fa.frame < fb.frame;
}

// The slice pitch the headers give when positions cannot: *source names where it came from.
double FallbackPitch(const FrameInfo& first, const char** source) {
    if (first.between > 0) {
        *source = "SpacingBetweenSlices";
        return first.between;
    }
    if (first.thickness > 0) {
        *source = "SliceThickness";
        return first.thickness;
    }
    *source = "a default of 1 mm";
    return 1.0;
}

// No usable geometry along the stack: order by InstanceNumber, spacing from the headers.
void ArrangeByInstance(const Scan& scan, const std::vector<std::int64_t>& stack,
                       std::int64_t want_frame, const std::string& what,
                       std::vector<std::string>* warnings, Layout* out) {
    const FrameInfo& first = scan.frames[static_cast<std::size_t>(stack.front())];
    std::vector<std::int64_t> order = stack;
    std::stable_sort(order.begin(), order.end(),
                     [&](std::int64_t a, std::int64_t b) { return TemporalLess(scan, a, b); });
    const char* source = "";
    out->slice_spacing = FallbackPitch(first, &source);
    out->slot_frame = order;
    if (first.has_position) out->origin = first.position;
    if (order.size() > 1 || !first.has_position || !first.has_orientation) {
        warnings->push_back(
            what + ": " +
            (first.has_orientation ? std::string("ImagePositionPatient is missing")
                                   : std::string("ImagePositionPatient/ImageOrientationPatient "
                                                 "are missing")) +
            "; slices are ordered by InstanceNumber, spaced by " + source +
            (first.has_orientation ? std::string() : std::string(", axes assumed LPS")) +
            (first.has_position ? std::string() : std::string(", origin set to 0")) + ".");
    }
    if (want_frame != 0) {
        Fail(ErrorCode::kInvalidArgument, what + ": frame " + std::to_string(want_frame) +
                                              " was requested, but the series has 1 frame.");
    }
}

// The stack's frames grouped by position along the normal: runs of slices closer than
// kSamePositionMm, each in temporal order, with the position of its first slice.
struct Positions {
    std::vector<std::vector<std::int64_t>> groups;
    std::vector<double> proj;
};

Positions GroupPositions(const Scan& scan, const std::vector<std::int64_t>& stack,
                         const Vec3d& normal) {
    struct Item {
        std::int64_t frame;
        double proj;
    };
    std::vector<Item> items;
    items.reserve(stack.size());
    for (const std::int64_t f : stack) {
        items.push_back({f, Dot(scan.frames[static_cast<std::size_t>(f)].position, normal)});
    }
    std::stable_sort(items.begin(), items.end(), [&](const Item& a, const Item& b) {
        if (a.proj != b.proj) return a.proj < b.proj;
        return TemporalLess(scan, a.frame, b.frame);
    });
    Positions out;
    for (std::size_t n = 0; n < items.size(); ++n) {
        if (n == 0 || items[n].proj - out.proj.back() > kSamePositionMm) {
            out.groups.emplace_back();
            out.proj.push_back(items[n].proj);
        }
        out.groups.back().push_back(items[n].frame);
    }
    for (auto& group : out.groups) {
        std::stable_sort(group.begin(), group.end(),
                         [&](std::int64_t a, std::int64_t b) { return TemporalLess(scan, a, b); });
    }
    return out;
}

// One frame per position: a 4-D series (the same number of slices at every position) gives
// frame `want_frame` (out->time_frames set); otherwise duplicates keep their first.
std::vector<std::int64_t> PickFrames(const Positions& positions, std::int64_t want_frame,
                                     const std::string& what, std::vector<std::string>* warnings,
                                     Layout* out) {
    const std::size_t count0 = positions.groups.front().size();
    const bool uniform = std::all_of(positions.groups.begin(), positions.groups.end(),
                                     [&](const auto& g) { return g.size() == count0; });
    std::size_t pick = 0;
    if (count0 > 1 && uniform) {
        out->time_frames = static_cast<std::int64_t>(count0);
        if (want_frame < 0 || want_frame >= out->time_frames) {
            Fail(ErrorCode::kInvalidArgument, what + ": frame " + std::to_string(want_frame) +
                                                  " was requested, but the series has " +
                                                  std::to_string(out->time_frames) +
                                                  " frames (slices per position).");
        }
        pick = static_cast<std::size_t>(want_frame);
        warnings->push_back(what + ": every position holds " + std::to_string(count0) +
                            " slices: a 4-D series of " + std::to_string(count0) +
                            " frames ordered by InstanceNumber; loaded frame " +
                            std::to_string(want_frame) + ".");
    } else {
        if (want_frame != 0) {
            Fail(ErrorCode::kInvalidArgument, what + ": frame " + std::to_string(want_frame) +
                                                  " was requested, but the series has 1 frame.");
        }
        std::size_t extra = 0;
        for (const auto& g : positions.groups) extra += g.size() - 1;
        if (extra > 0) {
            warnings->push_back(what + ": duplicate positions: " + std::to_string(extra) +
                                " slice(s) share their position with another; kept the first of "
                                "each by InstanceNumber.");
        }
    }
    std::vector<std::int64_t> chosen;
    chosen.reserve(positions.groups.size());
    for (const auto& g : positions.groups) chosen.push_back(g[pick]);
    return chosen;
}

// Gantry tilt: the line through the slice positions is not along the normal. Then the third
// axis follows the positions; returns the factor from the distance along the normal to the
// slice pitch (1 without tilt).
double TiltPitchFactor(const Scan& scan, const std::vector<std::int64_t>& chosen,
                       const Vec3d& normal, const std::string& what,
                       std::vector<std::string>* warnings, Layout* out) {
    const Vec3d p_first = scan.frames[static_cast<std::size_t>(chosen.front())].position;
    const Vec3d p_last = scan.frames[static_cast<std::size_t>(chosen.back())].position;
    const Vec3d drift = Sub(p_last, p_first);
    const double along = Dot(drift, normal);
    const double lateral = Norm(Sub(drift, Scale(normal, along)));
    const double tilt_deg = std::atan2(lateral, along) * 180.0 / std::numbers::pi;
    if (!(tilt_deg > kTiltDegrees)) return 1.0;
    out->axes[2] = Scale(drift, 1.0 / Norm(drift));
    warnings->push_back(what + ": gantry tilt: the slices are offset at " + Fmt(tilt_deg, 3) +
                        " degrees from their normal; the volume's third axis follows the "
                        "slice positions (a sheared grid).");
    return Norm(drift) / along;
}

// The slots of the chosen frames at `median` spacing: gaps of whole slices are filled (slots of
// -1); other deviations are stacked at the median (with a warning).
void PlaceSlices(const std::vector<std::int64_t>& chosen, const std::vector<double>& position_proj,
                 const std::vector<double>& diffs, double median, const std::string& what,
                 bool nearest, std::vector<std::string>* warnings, Layout* out) {
    out->slot_frame.push_back(chosen.front());
    std::size_t filled = 0, gaps = 0;
    double lo = median, hi = median;
    std::string first_gap;
    for (std::size_t n = 0; n < diffs.size(); ++n) {
        const double ratio = diffs[n] / median;
        const double whole = std::round(ratio);
        const bool gap = whole >= 2 && whole <= 64 &&
                         std::abs(diffs[n] - whole * median) <= 0.1 * median &&
                         filled + static_cast<std::size_t>(whole) - 1 <= chosen.size();
        if (gap) {
            const auto fill = static_cast<std::size_t>(whole) - 1;
            if (gaps == 0) {
                first_gap =
                    Fmt(diffs[n]) + " mm after position " + Fmt(position_proj[n], 6) + " mm";
            }
            ++gaps;
            filled += fill;
            for (std::size_t k = 0; k < fill; ++k) out->slot_frame.push_back(-1);
        } else {
            lo = std::min(lo, diffs[n]);
            hi = std::max(hi, diffs[n]);
        }
        out->slot_frame.push_back(chosen[n + 1]);
    }
    if (gaps > 0) {
        warnings->push_back(what + ": missing slices: " + std::to_string(gaps) +
                            " gap(s) of whole slices (first: " + first_gap + ", median spacing " +
                            Fmt(median) + " mm); filled " + std::to_string(filled) +
                            (nearest ? " slice(s) with the nearest slice received"
                                     : " slice(s) with the series minimum") +
                            " so that positions stay exact.");
    }
    if ((hi - lo) > kUnevenFraction * median) {
        // Largest distance of a slice from the position its index gets.
        double worst = 0;
        std::size_t slot = 0;
        for (std::size_t n = 0; n < out->slot_frame.size(); ++n) {
            if (out->slot_frame[n] < 0) continue;
            const double expected = position_proj.front() + static_cast<double>(n) * median;
            worst = std::max(worst, std::abs(position_proj[slot] - expected));
            ++slot;
        }
        warnings->push_back(what + ": uneven slice spacing: slice-to-slice distances from " +
                            Fmt(lo) + " to " + Fmt(hi) + " mm (median " + Fmt(median) +
                            " mm); slices are stacked at the median, so positions are off by up "
                            "to " +
                            Fmt(worst, 3) + " mm.");
    }
}

// nearest: missing slices will be filled from their nearest neighbour (the warning says so).
Layout Arrange(const Scan& scan, const std::vector<std::int64_t>& stack, std::int64_t want_frame,
               const std::string& what, std::vector<std::string>* warnings, bool nearest = false) {
    Layout out;
    const FrameInfo& first = scan.frames[static_cast<std::size_t>(stack.front())];
    const bool all_positioned = std::all_of(stack.begin(), stack.end(), [&](std::int64_t f) {
        const FrameInfo& fi = scan.frames[static_cast<std::size_t>(f)];
        return fi.has_position && fi.has_orientation && Plausible(fi.position);
    });
    if (first.has_orientation) {
        out.axes[0] = first.row;
        out.axes[1] = first.col;
        out.axes[2] = Cross(first.row, first.col);
    }
    if (!all_positioned) {
        ArrangeByInstance(scan, stack, want_frame, what, warnings, &out);
        return out;
    }

    const Vec3d normal = out.axes[2];
    const Positions positions = GroupPositions(scan, stack, normal);
    const std::vector<std::int64_t> chosen =
        PickFrames(positions, want_frame, what, warnings, &out);
    out.origin = scan.frames[static_cast<std::size_t>(chosen.front())].position;

    if (chosen.size() == 1) {
        const char* source = "";
        out.slice_spacing = FallbackPitch(first, &source);
        out.slot_frame = chosen;
        return out;
    }
    const std::vector<double>& position_proj = positions.proj;
    std::vector<double> diffs(chosen.size() - 1);
    for (std::size_t n = 0; n + 1 < position_proj.size(); ++n) {
        diffs[n] = position_proj[n + 1] - position_proj[n];
    }
    const double median = Median(diffs);
    out.slice_spacing = median * TiltPitchFactor(scan, chosen, normal, what, warnings, &out);
    PlaceSlices(chosen, position_proj, diffs, median, what, nearest, warnings, &out);
    return out;
}

std::string SeriesSummary(const Scan& scan, const std::vector<std::size_t>& objs) {
    const ObjectInfo& o = scan.objects[objs.front()];
    return std::to_string(objs.size()) + (objs.size() == 1 ? " file, " : " files, ") +
           (o.series_description.empty() ? std::string("no description") : o.series_description);
}

// Series: objects grouped by SeriesInstanceUID (objects are in path order), copies of one SOP
// instance dropped, frames grouped into stacks.
std::map<std::string, SeriesEntry> GroupSeries(const Scan& scan) {
    std::map<std::string, SeriesEntry> series;
    for (std::size_t n = 0; n < scan.objects.size(); ++n) {
        series[scan.objects[n].series_uid].objects.push_back(n);
    }
    for (auto& [uid, entry] : series) BuildSeries(scan, &entry);
    return series;
}

// Voxels of a series' largest stack.
std::uint64_t StackVoxels(const Scan& scan, const SeriesEntry& e) {
    if (e.stacks.empty()) return 0;
    const FrameInfo& rep = scan.frames[static_cast<std::size_t>(e.stacks[e.best_stack].front())];
    const ObjectInfo& o = scan.objects[rep.object];
    return std::uint64_t{o.rows} * o.cols * e.BestSize();
}

// Dose grids, segmentations and other derived grids are not what a reader opens first.
bool DerivedGrid(const Scan& scan, const SeriesEntry& e) {
    const std::string& m = scan.objects[e.objects.front()].modality;
    return m == "RTDOSE" || m == "SEG" || m == "REG" || m == "RTSTRUCT";
}

// The series loaded when none is named: among the loadable ones, image series before derived
// grids, then the most slices, then the most voxels, then the most frames. Empty when none loads.
std::string PreferredSeries(const Scan& scan, const std::map<std::string, SeriesEntry>& series) {
    const SeriesEntry* best = nullptr;
    std::string best_uid;
    auto key = [&](const SeriesEntry& e) {
        return std::make_tuple(!DerivedGrid(scan, e), e.BestSize(), StackVoxels(scan, e), e.frames);
    };
    for (const auto& [uid, entry] : series) {
        if (entry.stacks.empty()) continue;
        if (best == nullptr || key(entry) > key(*best)) {
            best = &entry;
            best_uid = uid;
        }
    }
    return best_uid;
}

// The series loaded: the one named in ReadOptions::series_uid, else the preferred one. Throws
// when it does not exist or cannot be loaded.
std::string ChooseSeries(const fs::path& path, const ReadOptions& options, const Scan& scan,
                         std::map<std::string, SeriesEntry>* series) {
    if (!options.series_uid.empty()) {
        const auto it = series->find(options.series_uid);
        if (it == series->end()) {
            std::string msg = path.string() + ": no series " + Printable(options.series_uid) +
                              "; the images belong to ";
            std::size_t listed = 0;
            for (const auto& [uid, entry] : *series) {
                if (listed++ == kMaxListed) {
                    msg += ", ...";
                    break;
                }
                msg += (listed > 1 ? ", " : "") + SeriesLabel(uid) + " (" +
                       SeriesSummary(scan, entry.objects) + ")";
            }
            Fail(ErrorCode::kNotFound, msg + ".");
        }
        if (it->second.stacks.empty()) {
            Fail(it->second.unloadable_code, it->second.first_unloadable + ".");
        }
        return it->first;
    }
    std::string chosen_uid = PreferredSeries(scan, *series);
    if (chosen_uid.empty()) {
        // Nothing loadable: report the problem of the largest series.
        std::size_t most = 0;
        for (const auto& [uid, entry] : *series) {
            if (entry.objects.size() > most) {
                most = entry.objects.size();
                chosen_uid = uid;
            }
        }
        Fail((*series)[chosen_uid].unloadable_code, (*series)[chosen_uid].first_unloadable + ".");
    }
    return chosen_uid;
}

// A warning for each series not loaded (up to kMaxListed, then a count).
void WarnSkippedSeries(const Scan& scan, const std::map<std::string, SeriesEntry>& series,
                       const std::string& chosen_uid, std::vector<std::string>* warnings) {
    std::size_t listed = 0, more = 0;
    for (const auto& [uid, entry] : series) {
        if (uid == chosen_uid) continue;
        if (listed == kMaxListed) {
            ++more;
            continue;
        }
        ++listed;
        std::string reason;
        if (entry.stacks.empty()) reason = ": cannot be loaded: " + entry.first_unloadable;
        warnings->push_back("skipped series " + SeriesLabel(uid) + " (" +
                            SeriesSummary(scan, entry.objects) + ")" + reason + ".");
    }
    if (more > 0) {
        warnings->push_back("skipped " + std::to_string(more) + " more series.");
    }
}

// Warnings about the chosen series: copies and unloadable images left out, the notes of the
// objects of the stack loaded, and the images of its other stacks.
void WarnChosenSeries(const Scan& scan, const SeriesEntry& chosen, const std::string& what,
                      std::vector<std::string>* warnings) {
    if (chosen.copies > 0) {
        warnings->push_back(what + ": ignored " + std::to_string(chosen.copies) +
                            " extra copy(ies) of SOP instances already read.");
    }
    if (chosen.unloadable > 0) {
        warnings->push_back(what + ": skipped " + std::to_string(chosen.unloadable) +
                            " image(s) that cannot be loaded (first: " + chosen.first_unloadable +
                            ").");
    }
    const std::vector<std::int64_t>& stack = chosen.stacks[chosen.best_stack];
    std::set<std::uint32_t> noted;
    for (const std::int64_t f : stack) {
        const std::uint32_t object = scan.frames[static_cast<std::size_t>(f)].object;
        if (!noted.insert(object).second) continue;
        for (const std::string& note : scan.objects[object].notes) warnings->push_back(note + ".");
    }
    std::size_t excluded = chosen.overflow.size();
    std::string labels;
    std::size_t listed = 0;
    for (std::size_t s = 0; s < chosen.stacks.size(); ++s) {
        if (s == chosen.best_stack) continue;
        excluded += chosen.stacks[s].size();
        if (listed++ < 3) {
            const FrameInfo& rep = scan.frames[static_cast<std::size_t>(chosen.stacks[s].front())];
            labels += (labels.empty() ? "" : "; ") + StackLabel(scan.objects[rep.object], rep);
        }
    }
    if (excluded > 0) {
        const FrameInfo& rep = scan.frames[static_cast<std::size_t>(stack.front())];
        warnings->push_back(what + ": excluded " + std::to_string(excluded) +
                            " image(s) whose size or orientation differs from the " +
                            std::to_string(stack.size()) + " slices loaded (" +
                            StackLabel(scan.objects[rep.object], rep) + "): " + labels +
                            (listed > 3 ? "; ..." : "") + " (a localizer or another stack).");
    }
}

// Pixel format, rescale and compressed size of the arranged slices.
struct SliceSurvey {
    PixelFormat fmt;
    std::vector<double> slot_slope, slot_intercept;
    bool rescale_differs = false, spacing_differs = false;
    std::uint64_t decoded_bytes = 0, compressed_bytes = 0;
    double ref_slope = 0, ref_intercept = 0;
};

// Throws when BitsStored/HighBit differ between the slices.
SliceSurvey SurveySlices(const Scan& scan, const Layout& layout, const FrameInfo& first,
                         const std::string& what) {
    const ObjectInfo& first_object = scan.objects[first.object];
    SliceSurvey out;
    out.fmt.bits_allocated = first_object.bits_allocated;
    out.fmt.is_signed = first_object.is_signed;
    out.fmt.bits_stored = first_object.bits_stored;
    out.fmt.high_bit = first_object.high_bit;
    const std::size_t slots = layout.slot_frame.size();
    out.slot_slope.assign(slots, 1.0);
    out.slot_intercept.assign(slots, 0.0);
    bool format_differs = false;
    std::set<std::uint32_t> objects_used;
    bool have_ref = false;
    for (std::size_t k = 0; k < slots; ++k) {
        if (layout.slot_frame[k] < 0) continue;
        const FrameInfo& fi = scan.frames[static_cast<std::size_t>(layout.slot_frame[k])];
        const ObjectInfo& o = scan.objects[fi.object];
        double slope = fi.slope;
        if (slope == 0.0) slope = 1.0;  // a zero slope is a writer's bug; keep the values
        out.slot_slope[k] = slope;
        out.slot_intercept[k] = fi.intercept;
        if (!have_ref) {
            out.ref_slope = slope;
            out.ref_intercept = fi.intercept;
            have_ref = true;
        } else if (std::abs(slope - out.ref_slope) >
                       1e-9 * std::max(1.0, std::abs(out.ref_slope)) ||
                   std::abs(fi.intercept - out.ref_intercept) >
                       1e-9 * std::max(1.0, std::abs(out.ref_intercept))) {
            out.rescale_differs = true;
        }
        for (int a = 0; a < 2; ++a) {
            if (std::abs(fi.pixel_spacing[a] - first.pixel_spacing[a]) >
                1e-4 * std::max(1.0, first.pixel_spacing[a])) {
                out.spacing_differs = true;
            }
        }
        if (o.bits_stored != out.fmt.bits_stored || o.high_bit != out.fmt.high_bit) {
            format_differs = true;
        }
        if (o.encapsulated && objects_used.insert(fi.object).second) {
            out.decoded_bytes += o.frame_bytes * static_cast<std::uint64_t>(o.frames);
            out.compressed_bytes += o.compressed_bytes;
        }
    }
    if (format_differs) {
        Fail(ErrorCode::kInvalidArgument,
             what + ": BitsStored/HighBit differ between the slices of the series.");
    }
    return out;
}

// The volume without its voxels: type and rescale, spacing (invalid values replaced by 1 mm,
// layout->slice_spacing included), geometry, identity and description.
Volume DescribeVolume(const Scan& scan, const SeriesEntry& chosen, const FrameInfo& first,
                      const SliceSurvey& survey, const ReadOptions& options,
                      const std::string& what, Layout* layout, std::vector<std::string>* warnings) {
    const ObjectInfo& first_object = scan.objects[first.object];
    if (first.slope == 0.0) warnings->push_back(what + ": RescaleSlope 0 is invalid; used 1.");
    const bool to_float = survey.rescale_differs;
    Volume volume;
    volume.type =
        to_float ? ScalarType::kF32 : NativeType(survey.fmt.bits_allocated, survey.fmt.is_signed);
    if (to_float) {
        warnings->push_back(what +
                            ": RescaleSlope/RescaleIntercept differ between slices; converted to "
                            "f32 with each slice's rescale applied.");
    } else {
        volume.slope = survey.ref_slope;
        volume.intercept = survey.ref_intercept;
    }
    if (survey.spacing_differs) {
        warnings->push_back(what +
                            ": PixelSpacing differs between slices; used the first slice's.");
    }
    if (first_object.photometric == "MONOCHROME1") {
        warnings->push_back(what +
                            ": MONOCHROME1: low values are meant to display bright; values are "
                            "kept as stored.");
    }
    // spacing[0] runs along a row (across columns): DICOM's column spacing, PixelSpacing[1].
    double ps_cols = first.pixel_spacing[1], ps_rows = first.pixel_spacing[0];
    if (!first.has_pixel_spacing || !(ps_cols > 0) || !(ps_rows > 0) || ps_cols > kMaxMm ||
        ps_rows > kMaxMm) {
        warnings->push_back(what + ": PixelSpacing is missing or invalid; used 1 mm.");
        ps_cols = ps_rows = 1;
    } else if (first.imager_spacing) {
        warnings->push_back(what +
                            ": no PixelSpacing; used ImagerPixelSpacing (at the detector, not the "
                            "patient).");
    }
    if (!(layout->slice_spacing > 0) || !(layout->slice_spacing < kMaxMm)) {
        warnings->push_back(what + ": the slice spacing is invalid; used 1 mm.");
        layout->slice_spacing = 1;
    }
    const std::size_t slots = layout->slot_frame.size();
    volume.dims = {first_object.cols, first_object.rows, static_cast<std::int64_t>(slots)};
    volume.spacing = {ps_cols, ps_rows, layout->slice_spacing};
    volume.origin = layout->origin;
    volume.axes = layout->axes;
    volume.frames = layout->time_frames;
    volume.frame = layout->time_frames > 1 ? options.frame : 0;
    volume.modality = first_object.modality;
    volume.identity = first_object.identity;
    volume.identity.instances = static_cast<std::int64_t>(chosen.objects.size() - chosen.copies);
    const std::string desc = first_object.series_description;
    volume.description = "DICOM series " + (desc.empty() ? std::string() : desc + " ") + "(" +
                         std::to_string(slots) + (slots == 1 ? " slice" : " slices") +
                         (layout->time_frames > 1 ? ", frame " + std::to_string(options.frame) +
                                                        " of " + std::to_string(layout->time_frames)
                                                  : std::string()) +
                         ")";
    return volume;
}

// Validates before allocating: the volume, and compressed data against its claimed size.
void AllocateVoxels(const SliceSurvey& survey, const ReadLimits& limits, const std::string& what,
                    Volume* volume) {
    const std::uint64_t bytes = CheckedVoxelBytes(volume->dims, volume->type, limits, what);
    if (static_cast<double>(survey.decoded_bytes) >
        kMaxCompressionRatio * static_cast<double>(survey.compressed_bytes) +
            static_cast<double>(kCompressionAllowance)) {
        Fail(ErrorCode::kInvalidArgument,
             what + ": " + std::to_string(survey.compressed_bytes) +
                 " bytes of compressed pixel data claim to decode to " +
                 std::to_string(survey.decoded_bytes) + " bytes; the header is not believed.");
    }
    try {
        volume->data.reserve(static_cast<std::size_t>(bytes));
        AdviseHugePages(volume->data.data(), static_cast<std::size_t>(bytes));
        volume->data.resize(static_cast<std::size_t>(bytes));
    } catch (const std::bad_alloc&) {
        Fail(ErrorCode::kResourceExhausted,
             what + ": out of memory for " + std::to_string(bytes) + " bytes of voxels.");
    }
}

// Pixels: one object at a time, its frames in order; then the gaps are filled.
void DecodeSlices(const Scan& scan, const Layout& layout, const SliceSurvey& survey,
                  const ReadOptions& options, const std::string& what, Volume* volume) {
    const std::size_t slots = layout.slot_frame.size();
    std::map<std::uint32_t, std::vector<std::pair<std::uint32_t, std::size_t>>> by_object;
    std::vector<bool> filled_slot(slots, false);
    for (std::size_t k = 0; k < slots; ++k) {
        if (layout.slot_frame[k] < 0) {
            filled_slot[k] = true;
            continue;
        }
        const FrameInfo& fi = scan.frames[static_cast<std::size_t>(layout.slot_frame[k])];
        by_object[fi.object].push_back({fi.frame, k});
    }
    // Objects decode independently (each into its own slots) on a few threads: a series is
    // hundreds of files, and reading and decoding them is most of a load.
    std::vector<std::pair<std::uint32_t, std::vector<std::pair<std::uint32_t, std::size_t>>*>> jobs;
    for (auto& [object, frame_slots] : by_object) {
        std::sort(frame_slots.begin(), frame_slots.end());
        jobs.push_back({object, &frame_slots});
    }
    std::atomic<std::size_t> next_job{0};
    std::atomic<bool> failed{false};
    std::mutex error_mutex;
    std::exception_ptr error;
    auto decode = [&] {
        std::vector<std::uint8_t> scratch;
        try {
            for (std::size_t j = next_job++; j < jobs.size() && !failed; j = next_job++) {
                PixelFormat object_fmt = survey.fmt;
                const ObjectInfo& o = scan.objects[jobs[j].first];
                object_fmt.swap_words =
                    o.big_endian && !o.encapsulated && survey.fmt.bits_allocated == 32;
                DecodeObject(o, *jobs[j].second, object_fmt, survey.rescale_differs,
                             survey.slot_slope, survey.slot_intercept, options.limits, &scratch,
                             volume);
            }
        } catch (...) {
            std::lock_guard<std::mutex> lock(error_mutex);
            if (!error) error = std::current_exception();
            failed = true;
        }
    };
    const std::size_t threads = std::min<std::size_t>(
        {kMaxDecodeThreads, static_cast<std::size_t>(UsableCoreCount()),
         (jobs.size() + kObjectsPerDecodeThread - 1) / kObjectsPerDecodeThread});
    std::vector<std::thread> pool;
    try {
        for (std::size_t t = 1; t < threads; ++t) pool.emplace_back(decode);
    } catch (const std::system_error&) {
        // No more threads to be had: the ones started and this one do the work.
    }
    decode();
    for (auto& t : pool) t.join();
    if (error) {
        try {
            std::rethrow_exception(error);
        } catch (const std::bad_alloc&) {
            Fail(ErrorCode::kResourceExhausted,
                 what + ": out of memory while decoding pixel data.");
        }
    }
    if (std::find(filled_slot.begin(), filled_slot.end(), true) != filled_slot.end()) {
        FillMissingSlices(volume, filled_slot, options.missing_slices_nearest);
    }
}

}  // namespace
}  // namespace dicom

using namespace dicom;

std::vector<DicomSeriesInfo> ListDicomSeries(const fs::path& path, const ReadOptions& options) {
    std::vector<std::string> warnings;
    const Scan scan = ScanDicom(path, options, &warnings);
    const auto series = GroupSeries(scan);
    const std::string preferred = PreferredSeries(scan, series);
    std::vector<DicomSeriesInfo> out;
    for (const auto& [uid, entry] : series) {
        const ObjectInfo& o = scan.objects[entry.objects.front()];
        DicomSeriesInfo info;
        info.uid = uid;
        info.description = o.series_description;
        info.modality = o.modality;
        info.images = static_cast<std::int64_t>(entry.objects.size() - entry.copies);
        info.loadable = !entry.stacks.empty();
        if (info.loadable) {
            const auto& stack = entry.stacks[entry.best_stack];
            const FrameInfo& rep = scan.frames[static_cast<std::size_t>(stack.front())];
            const ObjectInfo& ro = scan.objects[rep.object];
            // The slices the load would give (duplicate positions merged, missing ones filled).
            std::vector<std::string> ignored;
            const Layout layout = Arrange(scan, stack, 0, uid, &ignored);
            info.dims = {ro.cols, ro.rows, static_cast<std::int64_t>(layout.slot_frame.size())};
        } else {
            info.problem = entry.first_unloadable;
        }
        info.preferred = uid == preferred;
        out.push_back(std::move(info));
    }
    // The preferred first, then by size, as a chooser lists them.
    std::stable_sort(out.begin(), out.end(),
                     [](const DicomSeriesInfo& a, const DicomSeriesInfo& b) {
                         const auto va = a.dims[0] * a.dims[1] * a.dims[2],
                                    vb = b.dims[0] * b.dims[1] * b.dims[2];
                         return std::make_tuple(a.preferred, a.loadable, a.dims[2], va) >
                                std::make_tuple(b.preferred, b.loadable, b.dims[2], vb);
                     });
    return out;
}

Volume ReadDicomSeries(const fs::path& path, const ReadOptions& options) {
    std::vector<std::string> warnings;
    const Scan scan = ScanDicom(path, options, &warnings);
    std::map<std::string, SeriesEntry> series = GroupSeries(scan);
    const std::string chosen_uid = ChooseSeries(path, options, scan, &series);
    WarnSkippedSeries(scan, series, chosen_uid, &warnings);

    const SeriesEntry& chosen = series[chosen_uid];
    const std::string what =
        scan.folder ? path.string() + ": series " + SeriesLabel(chosen_uid) : path.string();
    WarnChosenSeries(scan, chosen, what, &warnings);
    const std::vector<std::int64_t>& stack = chosen.stacks[chosen.best_stack];
    Layout layout =
        Arrange(scan, stack, options.frame, what, &warnings, options.missing_slices_nearest);

    // Pixel format, spacing and rescale of the chosen slices.
    const FrameInfo& first = scan.frames[static_cast<std::size_t>(stack.front())];
    const SliceSurvey survey = SurveySlices(scan, layout, first, what);
    Volume volume = DescribeVolume(scan, chosen, first, survey, options, what, &layout, &warnings);
    AllocateVoxels(survey, options.limits, what, &volume);
    DecodeSlices(scan, layout, survey, options, what, &volume);
    volume.warnings = std::move(warnings);
    volume.Validate(what);
    return volume;
}
}  // namespace surlens::io
