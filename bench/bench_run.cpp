#include "bench/bench_run.h"

#include <cstdio>
#include <utility>

#include "bench/bench_common.h"
#include "bench/bench_metrics.h"
#include "renderer/error.h"
#include "tests/support/hw_trilinear.h"

namespace surlens::gridbench {

Bench::Bench(Renderer& r, bool is_cuda, int threads, int frames, std::filesystem::path images)
    : r_(r),
      cuda_(is_cuda),
      threads_(threads),
      frames_(frames),
      ref_(threads),
      images_(std::move(images)) {}

CaseResult Bench::Run(const bench::Case& c, int width, int height, bool quick, bool targets) {
    CaseResult res;
    res.c = c;
    res.c.base.width = width;
    res.c.base.height = height;
    const Volume& v = *c.base.volume;
    res.native_bytes = v.ByteCount();
    const auto range = Grid(c.base.volume)->ValueRange(v);
    res.tf_class = ClassifyTransferFunction(c.base.tf, range[1] - range[0]);
    res.grid_bytes = Grid(c.base.volume)->minmax.size() * sizeof(float);
    const Image ref8 = Reference(&res);
    cache_.clear();
    for (const Setting& s :
         targets ? TargetSettings(c, res.tf_class, cuda_) : SettingsFor(c, quick, cuda_))
        res.rows.push_back(Measure(res.c, s, ref8));
    MarkPareto(&res.rows);
    return res;
}

// The reference, and the reference at half its step. Where halving still changes the image by
// more than kConvergedRmse (8-bit levels), the finer one becomes the reference and is checked
// again, down to 1/32 of the reference quality's step.
Image Bench::Reference(CaseResult* res) {
    const bench::Case& c = res->c;
    Convergence& conv = res->conv;
    Scene ref = c.base;
    ref.settings.quality = Quality::kReference;
    double ref_step = ResolveQuality(ref).step_mm;
    ref.settings.step_mm = ref_step;
    auto t0 = Clock::now();
    ImageF ref_f = ref_.RenderLinear(ref);
    conv.ref_ms = Ms(t0, Clock::now());
    for (int halvings = 0;; ++halvings) {
        Scene half = ref;
        half.settings.step_mm = ref_step / 2;
        const auto t1 = Clock::now();
        ImageF half_f = ref_.RenderLinear(half);
        conv.half_ms = Ms(t1, Clock::now());
        conv.ref_step_mm = ref_step;
        conv.half_step_mm = ref_step / 2;
        conv.f = CompareImagesF(ref_f, half_f);
        conv.max_diff_f = MaxDiff(ref_f, half_f);
        conv.b8 = CompareImages(ToImage(ref_f), ToImage(half_f));
        conv.p99 = PercentileError(ToImage(ref_f), ToImage(half_f), 0.99);
        conv.halvings = halvings;
        if (conv.f.rmse <= kConvergedRmse || halvings == 5) break;
        ref = half;
        ref_step /= 2;
        ref_f = std::move(half_f);
        conv.ref_ms = conv.half_ms;
    }
    Image ref8 = ToImage(ref_f);
    if (c.sphere_radius_mm > 0) conv.closed_form_alpha_err = SphereCheck(ref, ref_f, c);
    if (!images_.empty()) {
        WriteFile(images_ / (c.scene + "_" + c.mode + "_reference.png"), EncodePng(ref8));
    }
    return ref8;
}

Row Bench::Measure(const bench::Case& c, const Setting& s, const Image& ref8) {
    const Volume& v = *c.base.volume;
    const double min_spacing = MinSpacing(v);
    Scene sc = c.base;
    sc.settings.quality = s.quality;
    sc.settings.step_mm = s.step_vox > 0 ? s.step_vox * min_spacing : 0;
    sc.settings.early_termination = s.et;
    sc.settings.resolution_scale = s.res;
    sc.settings.empty_space_skipping = s.skipping;
    sc.settings.hardware_trilinear = cuda_ ? s.hw_trilinear : false;
    sc.settings.preintegration = s.preint;
    const QualityParams q = ResolveQuality(sc);
    const bool preint = ResolvePreintegration(sc, Grid(c.base.volume)->ValueRange(v));
    const RenderKey key{q.step_mm,  q.early_termination, q.resolution_scale,
                        s.skipping, s.hw_trilinear,      static_cast<int>(s.quality),
                        preint};
    auto it = cache_.find(key);
    if (it == cache_.end()) {
        it = cache_.emplace(key, RenderTimed(sc, s.hw_trilinear && !cuda_)).first;
    }
    const Rendered& rd = it->second;
    Row row;
    row.s = s;
    row.step_mm = q.step_mm;
    row.et = q.early_termination;
    row.res = q.resolution_scale;
    row.render_w = rd.stats.render_width;
    row.render_h = rd.stats.render_height;
    row.samples = rd.stats.samples;
    row.skipped = rd.stats.skipped;
    row.preint = preint;
    // Each timed frame is encoded as the viewer would get it; the first JPEG is what is shown.
    std::vector<double> frame, enc;
    Image shown = rd.img;
    for (std::size_t f = 0; f < rd.render_ms.size(); ++f) {
        const auto e0 = Clock::now();
        const std::vector<std::uint8_t> bytes =
            s.jpeg_quality > 0 ? EncodeJpeg(rd.img, s.jpeg_quality) : EncodePng(rd.img);
        const double e = Ms(e0, Clock::now());
        enc.push_back(e);
        frame.push_back(rd.render_ms[f] + e);
        row.bytes = bytes.size();
        if (f == 0 && s.jpeg_quality > 0) shown = DecodeJpeg(bytes.data(), bytes.size());
    }
    row.median_ms = Median(frame);
    row.p90_ms = Percentile(frame, 0.9);
    row.render_ms = Median(rd.render_ms);
    row.encode_ms = Median(enc);
    row.d = CompareImages(shown, ref8);
    row.p99_error = PercentileError(shown, ref8, 0.99);
    if (!images_.empty() && s.knob == "level") {
        WriteFile(images_ / (c.scene + "_" + c.mode + "_" + s.label + ".png"), EncodePng(shown));
    }
    return row;
}

std::shared_ptr<BlockGrid> Bench::Grid(const std::shared_ptr<const Volume>& v) {
    auto it = grids_.find(v.get());
    if (it == grids_.end())
        it = grids_.emplace(v.get(), std::make_shared<BlockGrid>(BlockGrid::Build(*v))).first;
    return it->second;
}

Image Bench::RenderOnce(const Scene& s, bool emulate, RenderStats* st) {
    if (!emulate) return r_.Render(s, st);
    const auto a = Clock::now();
    const ImageF f =
        bench::RenderFiltered(s, s.settings.empty_space_skipping ? Grid(s.volume).get() : nullptr,
                              bench::Filter::kFixed8Round, threads_, st);
    Image img = ToImage(f);
    if (img.width != s.width || img.height != s.height)
        img = ResizeBilinear(img, s.width, s.height);
    st->render_ms = Ms(a, Clock::now());
    return img;
}

Bench::Rendered Bench::RenderTimed(const Scene& s, bool emulate) {
    Rendered out;
    out.img = RenderOnce(s, emulate, &out.stats);  // warm-up (caches, first touch)
    for (int f = 0; f < frames_; ++f) {
        RenderStats st;
        const auto a = Clock::now();
        const Image img = RenderOnce(s, emulate, &st);
        out.render_ms.push_back(Ms(a, Clock::now()));
        if (img.rgba != out.img.rgba) {
            Fail(ErrorCode::kInternal, "bench: the same request gave different pixels.");
        }
    }
    return out;
}

std::vector<CaseResult> RunScenes(Bench& b, const std::vector<std::string>& scenes,
                                  const std::filesystem::path& data, int size, bool quick,
                                  bool targets) {
    std::vector<CaseResult> results;
    for (const std::string& name : scenes) {
        const auto t0 = Clock::now();
        const std::vector<bench::Case> cases = bench::MakeCases(name, data, quick);
        std::fprintf(stderr, "  %s: %zu case(s), loaded in %.1f s\n", name.c_str(), cases.size(),
                     Ms(t0, Clock::now()) / 1000);
        for (const bench::Case& c : cases) {
            const auto t1 = Clock::now();
            results.push_back(b.Run(c, size, size, quick, targets));
            std::fprintf(stderr, "    %s/%s: %zu settings in %.1f s\n", c.scene.c_str(),
                         c.mode.c_str(), results.back().rows.size(), Ms(t1, Clock::now()) / 1000);
        }
    }
    return results;
}

}  // namespace surlens::gridbench
