// DICOM reader (renderer/io/dicom_internal.h): the pixel pass and sample conversion.
#include <sys/mman.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <limits>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "dcmtk/config/osconfig.h"  // must come first among the DCMTK headers
#include "dcmtk/dcmdata/dcdeftag.h"
#include "dcmtk/dcmdata/dcfcache.h"
#include "dcmtk/dcmdata/dcpixel.h"
#include "renderer/error.h"
#include "renderer/io/dicom_internal.h"

namespace surlens::io::dicom {

namespace {

template <typename U>
U Unpack(U raw, const PixelFormat& fmt) {
    if constexpr (sizeof(U) == 4) {
        if (fmt.swap_words) raw = static_cast<U>((raw << 16) | (raw >> 16));
    }
    if (fmt.bits_stored < fmt.bits_allocated) {
        const unsigned shift = fmt.high_bit + 1 - fmt.bits_stored;
        const U mask = static_cast<U>((U{1} << fmt.bits_stored) - 1);
        raw = static_cast<U>((raw >> shift) & mask);
        if (fmt.is_signed && (raw & (U{1} << (fmt.bits_stored - 1)))) {
            raw = static_cast<U>(raw | static_cast<U>(~mask));
        }
    }
    return raw;
}

// Converts one decoded frame (`count` samples in host order) into `dst`: native samples, or
// float32 with the frame's rescale applied.
template <typename U>
void ConvertFrame(const std::uint8_t* src, std::size_t count, const PixelFormat& fmt,
                  std::uint8_t* dst, bool to_float, double slope, double intercept) {
    using S = std::make_signed_t<U>;
    const bool trivial = !fmt.swap_words && fmt.bits_stored == fmt.bits_allocated;
    if (!to_float && trivial) {
        if (src != dst) std::memcpy(dst, src, count * sizeof(U));
        return;
    }
    for (std::size_t n = 0; n < count; ++n) {
        U raw;
        std::memcpy(&raw, src + n * sizeof(U), sizeof(U));
        raw = Unpack(raw, fmt);
        if (to_float) {
            const double stored =
                fmt.is_signed ? static_cast<double>(static_cast<S>(raw)) : static_cast<double>(raw);
            const double real =
                std::clamp(stored * slope + intercept, -double{std::numeric_limits<float>::max()},
                           double{std::numeric_limits<float>::max()});
            const auto value = static_cast<float>(real);
            std::memcpy(dst + n * sizeof(float), &value, sizeof(float));
        } else {
            std::memcpy(dst + n * sizeof(U), &raw, sizeof(U));
        }
    }
}

template <typename T>
void FillSlices(std::vector<std::uint8_t>* data, std::size_t slice_samples,
                const std::vector<bool>& filled_slot) {
    T* p = reinterpret_cast<T*>(data->data());
    T lo = std::numeric_limits<T>::max();
    bool any = false;
    for (std::size_t k = 0; k < filled_slot.size(); ++k) {
        if (filled_slot[k]) continue;
        for (std::size_t n = 0; n < slice_samples; ++n) {
            const T x = p[k * slice_samples + n];
            if constexpr (std::is_floating_point_v<T>) {
                if (!std::isfinite(x)) continue;
            }
            lo = x < lo ? x : lo;
            any = true;
        }
    }
    if (!any) lo = T{0};
    for (std::size_t k = 0; k < filled_slot.size(); ++k) {
        if (filled_slot[k]) std::fill(p + k * slice_samples, p + (k + 1) * slice_samples, lo);
    }
}

// Missing slices as a copy of the nearest slice that is there (the nearer below on a tie):
// ReadOptions::missing_slices_nearest, for previews of a series still arriving.
void FillSlicesNearest(std::vector<std::uint8_t>* data, std::size_t slice_bytes,
                       const std::vector<bool>& filled_slot) {
    const std::size_t n = filled_slot.size();
    std::vector<std::ptrdiff_t> below(n, -1), above(n, -1);
    for (std::size_t k = 0, last = SIZE_MAX; k < n; ++k) {
        if (!filled_slot[k]) last = k;
        below[k] = last == SIZE_MAX ? -1 : static_cast<std::ptrdiff_t>(last);
    }
    for (std::size_t k = n, last = SIZE_MAX; k-- > 0;) {
        if (!filled_slot[k]) last = k;
        above[k] = last == SIZE_MAX ? -1 : static_cast<std::ptrdiff_t>(last);
    }
    std::uint8_t* p = data->data();
    for (std::size_t k = 0; k < n; ++k) {
        if (!filled_slot[k]) continue;
        const std::ptrdiff_t b = below[k], a = above[k];
        const auto kk = static_cast<std::ptrdiff_t>(k);
        const std::ptrdiff_t src = b < 0 ? a : a < 0 ? b : (kk - b <= a - kk ? b : a);
        if (src < 0) continue;  // no slice at all: not a series the reader returns
        std::memcpy(p + k * slice_bytes, p + static_cast<std::size_t>(src) * slice_bytes,
                    slice_bytes);
    }
}

}  // namespace

void AdviseHugePages(void* data, std::size_t bytes) {
#if defined(__linux__) && defined(MADV_HUGEPAGE)
    constexpr std::uintptr_t kHuge = 2u << 20;
    if (bytes < 4 * kHuge) return;
    const auto begin = reinterpret_cast<std::uintptr_t>(data);
    const std::uintptr_t first = (begin + kHuge - 1) & ~(kHuge - 1);
    const std::uintptr_t end = (begin + bytes) & ~(kHuge - 1);
    if (end > first) {
        ::madvise(reinterpret_cast<void*>(first), end - first, MADV_HUGEPAGE);
    }
#else
    (void)data;
    (void)bytes;
#endif
}

ScalarType NativeType(unsigned bits, bool is_signed) {
    if (bits == 8) return is_signed ? ScalarType::kI8 : ScalarType::kU8;
    if (bits == 16) return is_signed ? ScalarType::kI16 : ScalarType::kU16;
    return is_signed ? ScalarType::kI32 : ScalarType::kU32;
}

void DecodeObject(
    const ObjectInfo& o,
    const std::vector<std::pair<std::uint32_t, std::size_t>>& frame_slots,  // sorted by frame
    const PixelFormat& fmt, bool to_float, const std::vector<double>& slot_slope,
    const std::vector<double>& slot_intercept, const ReadLimits& limits,
    std::vector<std::uint8_t>* scratch, Volume* volume) {
    LoadedObject file;
    const std::string failure = file.Load(o.path, SniffFile(o.path), limits);
    if (!failure.empty()) Fail(ErrorCode::kInvalidArgument, o.display + ": " + failure + ".");
    DcmDataset* ds = file.dataset();
    OFCondition cond;
    Uint16 rows = 0, cols = 0;
    ds->findAndGetUint16(DCM_Rows, rows);
    ds->findAndGetUint16(DCM_Columns, cols);
    DcmElement* element = nullptr;
    ds->findAndGetElement(DCM_PixelData, element);
    auto* pixel_data = dynamic_cast<DcmPixelData*>(element);
    if (rows != o.rows || cols != o.cols || pixel_data == nullptr) {
        Fail(ErrorCode::kInvalidArgument, o.display + ": the file changed while it was read.");
    }
    const std::size_t samples = std::size_t{o.rows} * o.cols;
    const std::size_t out_size = ScalarSize(volume->type);
    const auto frame_bytes = static_cast<std::size_t>(o.frame_bytes);
    // DCMTK wants an even buffer size; the scratch buffer is kept across objects.
    if (scratch->size() < frame_bytes + 1) scratch->resize(frame_bytes + 1);
    DcmFileCache cache;
    Uint32 start_fragment = 0;
    std::size_t next = 0;
    // Compressed frames are decoded in increasing order (fragment tracking needs it); native ones
    // are read directly.
    const std::uint32_t last = frame_slots.back().first;
    for (std::uint32_t f = o.encapsulated ? 0 : frame_slots.front().first; f <= last; ++f) {
        const bool wanted = next < frame_slots.size() && frame_slots[next].first == f;
        if (!wanted && !o.encapsulated) continue;
        // A frame kept at native precision is decoded straight into its slice.
        const bool direct = wanted && !to_float && frame_bytes % 2 == 0 &&
                            (next + 1 == frame_slots.size() || frame_slots[next + 1].first != f);
        std::uint8_t* target =
            direct ? volume->data.data() + frame_slots[next].second * samples * out_size
                   : scratch->data();
        const std::size_t target_size = direct ? frame_bytes : (frame_bytes + 1) & ~std::size_t{1};
        OFString colour_model;
        cond = pixel_data->getUncompressedFrame(
            ds, f, start_fragment, target, static_cast<Uint32>(target_size), colour_model, &cache);
        if (cond.bad()) {
            Fail(ErrorCode::kInvalidArgument, o.display + ": frame " + std::to_string(f) +
                                                  " cannot be decoded (DCMTK: " + cond.text() +
                                                  ").");
        }
        if (!colour_model.empty() && colour_model != "MONOCHROME1" &&
            colour_model != "MONOCHROME2") {
            Fail(ErrorCode::kInvalidArgument,
                 o.display + ": frame " + std::to_string(f) + " decodes to colour (" +
                     Printable(colour_model, 16) + "), not a scalar image.");
        }
        while (wanted && next < frame_slots.size() && frame_slots[next].first == f) {
            const std::size_t slot = frame_slots[next].second;
            std::uint8_t* dst = volume->data.data() + slot * samples * out_size;
            const double slope = slot_slope[slot], intercept = slot_intercept[slot];
            switch (fmt.bits_allocated) {
                case 8:
                    ConvertFrame<std::uint8_t>(target, samples, fmt, dst, to_float, slope,
                                               intercept);
                    break;
                case 16:
                    ConvertFrame<std::uint16_t>(target, samples, fmt, dst, to_float, slope,
                                                intercept);
                    break;
                default:
                    ConvertFrame<std::uint32_t>(target, samples, fmt, dst, to_float, slope,
                                                intercept);
                    break;
            }
            ++next;
        }
    }
}

void FillMissingSlices(Volume* volume, const std::vector<bool>& filled_slot, bool nearest) {
    const std::size_t per_slice = static_cast<std::size_t>(volume->dims[0] * volume->dims[1]);
    if (nearest) {
        FillSlicesNearest(&volume->data, per_slice * ScalarSize(volume->type), filled_slot);
        return;
    }
    VisitScalarType(volume->type, [&](auto zero) {
        FillSlices<decltype(zero)>(&volume->data, per_slice, filled_slot);
    });
}

}  // namespace surlens::io::dicom
