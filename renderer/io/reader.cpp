#include "renderer/io/reader.h"

#include "renderer/error.h"
#include "renderer/io/formats.h"
#include "renderer/io/labels.h"
#include "renderer/io/source.h"

namespace surlens::io {

namespace fs = std::filesystem;

Volume ReadVolume(const fs::path& path, const ReadOptions& options) {
    std::error_code ec;
    if (!fs::exists(path, ec))
        Fail(ErrorCode::kNotFound, path.string() + ": no such file or folder.");
    if (fs::is_directory(path, ec)) {
        if (options.stack) return ReadImageStack(path, *options.stack, options);
        if (LooksLikeImageStack(path)) return ReadImageStack(path, StackOptions{}, options);
        return ReadDicomSeries(path, options);
    }
    // Label tables beside a file (the NIfTI reader attaches its own).
    const auto with_labels = [&](Volume v) {
        if (options.label_sidecars) AttachLabelSidecars(path, &v);
        return v;
    };
    if (options.raw) return with_labels(ReadRaw(path, *options.raw, options));
    const std::string ext = LowerExtension(path);
    if (const VolumeExtension* e = FindVolumeExtension(ext)) {
        switch (e->format) {
            case VolumeFormat::kNifti:
                return ReadNifti(path, options);
            case VolumeFormat::kMetaImage:
                return with_labels(ReadMetaImage(path, options));
            case VolumeFormat::kVti:
                return with_labels(ReadVti(path, options));
            case VolumeFormat::kDicom:
                return ReadDicomSeries(path, options);
            case VolumeFormat::kRaw:
                break;  // only with a header (options.raw, above)
        }
    }
    Fail(ErrorCode::kInvalidArgument, path.string() + ": unknown volume format '." + ext +
                                          "'; use " + kReadableExtensions +
                                          ", a DICOM folder, or raw with a header.");
}

}  // namespace surlens::io
