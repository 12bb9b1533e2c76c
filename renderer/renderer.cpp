// The Renderer interface's defaults: host encoding and CPU mesh extraction.
#include "renderer/renderer.h"

#include <chrono>

#include "renderer/mesh/mesh.h"

namespace surlens {

EncodedFrame EncodeOnHost(const Image& img, const EncodeOptions& options) {
    const auto t0 = std::chrono::steady_clock::now();
    EncodedFrame f;
    f.width = img.width;
    f.height = img.height;
    f.png = options.png;
    f.bytes = options.png ? EncodePng(img) : EncodeJpeg(img, options.jpeg_quality);
    f.encoder = options.png ? "png (libspng)" : "jpeg (libjpeg-turbo)";
    f.encode_ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    return f;
}

EncodedFrame Renderer::RenderEncoded(const Scene& scene, const EncodeOptions& options,
                                     RenderStats* stats) {
    return EncodeOnHost(Render(scene, stats), options);
}

mesh::Mesh Renderer::ExtractIsosurface(const std::shared_ptr<const Volume>& volume,
                                       const mesh::ExtractOptions& options) {
    return mesh::ExtractIsosurface(*volume, options);
}

}  // namespace surlens
