#include "renderer/io/reader.h"

#include "renderer/error.h"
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
    if (ext == "nii" || ext == "nii.gz" || ext == "hdr" || ext == "img" || ext == "hdr.gz" ||
        ext == "img.gz") {
        return ReadNifti(path, options);
    }
    if (ext == "mha" || ext == "mhd") return with_labels(ReadMetaImage(path, options));
    if (ext == "vti") return with_labels(ReadVti(path, options));
    if (ext == "dcm" || ext == "ima" || ext.empty()) return ReadDicomSeries(path, options);
    Fail(ErrorCode::kInvalidArgument,
         path.string() + ": unknown volume format '." + ext +
             "'; use .nii/.nii.gz/.hdr, .mha/.mhd, .vti, a DICOM folder, or raw with a header.");
}

}  // namespace surlens::io
