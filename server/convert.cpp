#include "server/convert.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <sstream>

#include "renderer/calibration.h"
#include "renderer/camera.h"
#include "renderer/error.h"
#include "renderer/transfer_function.h"
#include "server/errors.h"

namespace surlens::server {

namespace {

constexpr int kDefaultFrameSize = 512;
constexpr int kDefaultSliceSize = 256;
constexpr int kMaxTfPoints = 1024;

Vec3d FromProto(const pb::Vec3& v) { return {v.x(), v.y(), v.z()}; }

bool Finite(const Vec3d& v) {
    return std::isfinite(v[0]) && std::isfinite(v[1]) && std::isfinite(v[2]);
}

void CheckSize(const char* what, std::int32_t width, std::int32_t height, const FrameLimits& l) {
    const std::string w = what;
    if (width < 0) {
        Fail(ErrorCode::kInvalidArgument,
             w + ".width: " + std::to_string(width) + " is negative; give 1.." +
                 std::to_string(l.max_width) + " pixels (0 for the default).");
    }
    if (height < 0) {
        Fail(ErrorCode::kInvalidArgument,
             w + ".height: " + std::to_string(height) + " is negative; give 1.." +
                 std::to_string(l.max_height) + " pixels (0 for the default).");
    }
    if (width > l.max_width) {
        Fail(ErrorCode::kInvalidArgument,
             w + ".width: " + std::to_string(width) + " pixels is over this daemon's limit of " +
                 std::to_string(l.max_width) + " (--max-frame); ask for a smaller frame.");
    }
    if (height > l.max_height) {
        Fail(ErrorCode::kInvalidArgument,
             w + ".height: " + std::to_string(height) + " pixels is over this daemon's limit of " +
                 std::to_string(l.max_height) + " (--max-frame); ask for a smaller frame.");
    }
}

// `projection`: the scene is a MIP, MinIP or average, whose default preset differs.
TransferFunction TfFromProto(const pb::TransferFunction& p, const VolumeEntry& e, bool projection) {
    if (p.colour_size() > kMaxTfPoints || p.opacity_size() > kMaxTfPoints ||
        p.gradient_opacity_size() > kMaxTfPoints) {
        Fail(
            ErrorCode::kInvalidArgument,
            "transfer_function: at most " + std::to_string(kMaxTfPoints) + " points per function.");
    }
    const std::string preset = p.preset().empty()
                                   ? DefaultPreset(e.header.modality, e.value_range[0], projection)
                                   : p.preset();
    TransferFunction tf;
    try {
        tf = MakePreset(preset, e.histogram);
    } catch (const Error& x) {
        if (x.code() != ErrorCode::kNotFound) throw;
        std::string list;
        for (const auto& n : PresetNames()) list += (list.empty() ? "" : ", ") + n;
        Fail(ErrorCode::kNotFound, "transfer_function.preset: '" + Excerpt(preset) +
                                       "' is not a preset; give one of " + list + ".");
    }
    if (p.colour_size() > 0) {
        tf.name = "custom";
        tf.colour.clear();
        for (const auto& c : p.colour()) tf.colour.push_back({c.x(), c.r(), c.g(), c.b()});
    }
    if (p.opacity_size() > 0) {
        tf.name = "custom";
        tf.opacity.clear();
        for (const auto& o : p.opacity()) tf.opacity.push_back({o.x(), o.a()});
    }
    if (p.gradient_opacity_size() > 0) {
        tf.gradient_opacity.clear();
        for (const auto& o : p.gradient_opacity()) tf.gradient_opacity.push_back({o.x(), o.a()});
    }
    if (p.has_shade()) tf.shade = p.shade();
    // proto3 zero: keep the preset's weight.
    if (p.ambient() != 0) tf.ambient = p.ambient();
    if (p.diffuse() != 0) tf.diffuse = p.diffuse();
    if (p.specular() != 0) tf.specular = p.specular();
    if (p.specular_power() != 0) tf.specular_power = p.specular_power();
    if (p.shift() != 0) {
        if (!std::isfinite(p.shift())) {
            Fail(ErrorCode::kInvalidArgument, "transfer_function.shift: must be finite.");
        }
        tf.Shift(p.shift());
    }
    return tf;
}

BlendMode FromProto(pb::BlendMode m) {
    switch (m) {
        case pb::BLEND_MODE_MIP:
            return BlendMode::kMip;
        case pb::BLEND_MODE_MINIP:
            return BlendMode::kMinip;
        case pb::BLEND_MODE_AVERAGE:
            return BlendMode::kAverage;
        case pb::BLEND_MODE_ISO:
            return BlendMode::kIsosurface;
        default:
            return BlendMode::kComposite;
    }
}

}  // namespace

pb::ScalarType ToProto(ScalarType t) {
    switch (t) {
        case ScalarType::kU8:
            return pb::SCALAR_TYPE_U8;
        case ScalarType::kI8:
            return pb::SCALAR_TYPE_I8;
        case ScalarType::kU16:
            return pb::SCALAR_TYPE_U16;
        case ScalarType::kI16:
            return pb::SCALAR_TYPE_I16;
        case ScalarType::kU32:
            return pb::SCALAR_TYPE_U32;
        case ScalarType::kI32:
            return pb::SCALAR_TYPE_I32;
        case ScalarType::kF32:
            return pb::SCALAR_TYPE_F32;
        case ScalarType::kF64:
            return pb::SCALAR_TYPE_F64;
    }
    return pb::SCALAR_TYPE_UNSPECIFIED;
}

void ToProto(const Vec3d& v, pb::Vec3* out) {
    out->set_x(v[0]);
    out->set_y(v[1]);
    out->set_z(v[2]);
}

void ToProto(const Histogram& h, pb::Histogram* out) {
    out->set_lo(h.lo);
    out->set_hi(h.hi);
    out->set_background(h.background);
    out->mutable_counts()->Reserve(static_cast<int>(h.counts.size()));
    for (auto c : h.counts) out->add_counts(c);
}

void ToProto(const io::DicomSeriesInfo& s, pb::DicomSeriesInfo* out) {
    out->set_series_uid(s.uid);
    out->set_description(s.description);
    out->set_modality(s.modality);
    out->set_images(s.images);
    for (int a = 0; a < 3; ++a) out->add_dims(s.dims[a]);
    out->set_loadable(s.loadable);
    out->set_problem(s.problem);
    out->set_preferred(s.preferred);
}

void ToProto(const TransferFunction& tf, pb::TransferFunction* out) {
    for (const ColourPoint& c : tf.colour) {
        pb::ColourPoint* o = out->add_colour();
        o->set_x(c.x);
        o->set_r(c.r);
        o->set_g(c.g);
        o->set_b(c.b);
    }
    for (const OpacityPoint& a : tf.opacity) {
        pb::OpacityPoint* o = out->add_opacity();
        o->set_x(a.x);
        o->set_a(a.a);
    }
    out->set_shade(tf.shade);
    out->set_ambient(tf.ambient);
    out->set_diffuse(tf.diffuse);
    out->set_specular(tf.specular);
    out->set_specular_power(tf.specular_power);
}

namespace {
std::atomic<bool> patient_fields_shown{false};
}  // namespace

void SetPatientFieldsShown(bool shown) { patient_fields_shown = shown; }

void ToProto(const VolumeEntry& e, bool with_histogram, pb::VolumeInfo* out) {
    const Volume& h = e.header;
    out->set_id(e.id);
    out->set_name(e.name);
    for (int a = 0; a < 3; ++a) out->add_dims(h.dims[a]);
    ToProto(h.spacing, out->mutable_spacing());
    ToProto(h.origin, out->mutable_origin());
    for (int a = 0; a < 3; ++a) ToProto(h.axes[a], out->add_axes());
    out->set_scalar_type(ToProto(h.type));
    out->set_frames(h.frames);
    out->set_frame(h.frame);
    out->set_frame_group(e.frame_group);
    out->add_value_range(e.value_range[0]);
    out->add_value_range(e.value_range[1]);
    out->set_modality(h.modality);
    out->set_description(h.description);
    for (const auto& w : h.warnings) out->add_warnings(w);
    out->set_label_map(h.is_label_map);
    out->set_label_source(h.label_source);
    if (with_histogram) {
        out->mutable_labels()->Reserve(static_cast<int>(h.label_table.size()));
        for (const LabelInfo& l : h.label_table) {
            pb::Label* pl = out->add_labels();
            pl->set_value(l.value);
            pl->set_name(l.name);
            pl->set_r(l.rgba[0]);
            pl->set_g(l.rgba[1]);
            pl->set_b(l.rgba[2]);
            pl->set_a(l.rgba[3]);
        }
    }
    out->set_native_bytes(e.native_bytes);
    out->set_default_preset(DefaultPreset(h.modality, e.value_range[0], false));
    out->set_default_projection_preset(DefaultPreset(h.modality, e.value_range[0], true));
    if (with_histogram) {
        ToProto(e.histogram, out->mutable_histogram());
        // Every built-in preset as fitted to this volume (what a scene naming it renders with), so
        // that a client's editor starts from the daemon's points instead of a copy of the table.
        for (const std::string& name : PresetNames()) {
            pb::TransferFunction* p = out->add_presets();
            ToProto(MakePreset(name, e.histogram), p);
            p->set_preset(name);
        }
    }
    if (const DicomIdentity& d = h.identity; !d.Empty()) {
        pb::DicomIdentity* o = out->mutable_dicom();
        o->set_study_instance_uid(d.study_uid);
        o->set_series_instance_uid(d.series_uid);
        if (patient_fields_shown) {
            o->set_patient_name(d.patient_name);
            o->set_patient_id(d.patient_id);
            o->set_patient_birth_date(d.birth_date);
            o->set_patient_sex(d.sex);
            o->set_accession_number(d.accession);
        }
        o->set_study_date(d.study_date);
        o->set_study_description(d.study_description);
        o->set_modality(h.modality);
        o->set_series_description(d.series_description);
        o->set_series_number(d.series_number);
        o->set_instances(d.instances);
    }
}

Quality FromProto(pb::Quality q) {
    switch (q) {
        case pb::QUALITY_INTERACTIVE:
            return Quality::kInteractive;
        case pb::QUALITY_REFERENCE:
            return Quality::kReference;
        default:
            return Quality::kStill;
    }
}

pb::Quality ToProto(Quality q) {
    switch (q) {
        case Quality::kInteractive:
            return pb::QUALITY_INTERACTIVE;
        case Quality::kReference:
            return pb::QUALITY_REFERENCE;
        case Quality::kStill:
            return pb::QUALITY_STILL;
    }
    return pb::QUALITY_STILL;
}

Encoding EncodingFor(const pb::RenderSettings& s, Quality quality) {
    Encoding e;
    switch (s.format()) {
        case pb::IMAGE_FORMAT_PNG:
            e.png = true;
            break;
        case pb::IMAGE_FORMAT_JPEG:
            e.png = false;
            break;
        case pb::IMAGE_FORMAT_H264:
            e.h264 = quality == Quality::kInteractive;
            e.png = !e.h264;
            break;
        default:
            e.png = quality != Quality::kInteractive;
            break;
    }
    if (s.jpeg_quality() != 0) {
        if (s.jpeg_quality() < 1 || s.jpeg_quality() > 100) {
            Fail(ErrorCode::kInvalidArgument,
                 "settings.jpeg_quality: " + std::to_string(s.jpeg_quality()) +
                     " is outside 1..100 (0 for the default, 85).");
        }
        e.jpeg_quality = s.jpeg_quality();
    }
    return e;
}

pb::ImageFormat ToProto(const Encoding& e) {
    return e.h264 ? pb::IMAGE_FORMAT_H264 : e.png ? pb::IMAGE_FORMAT_PNG : pb::IMAGE_FORMAT_JPEG;
}

std::string EnumNames(const google::protobuf::EnumDescriptor& e) {
    std::string names;
    for (int i = 0; i < e.value_count(); ++i) {
        names += (i ? ", " : "") + e.value(i)->name();
    }
    return names;
}

void CheckEnums(const google::protobuf::Message& m, const std::string& prefix) {
    using google::protobuf::FieldDescriptor;
    const auto* d = m.GetDescriptor();
    const auto* r = m.GetReflection();
    for (int i = 0; i < d->field_count(); ++i) {
        const FieldDescriptor* f = d->field(i);
        const std::string path = (prefix.empty() ? "" : prefix + ".") + f->name();
        if (f->type() == FieldDescriptor::TYPE_ENUM) {
            const auto* e = f->enum_type();
            auto check = [&](int value) {
                if (e->FindValueByNumber(value)) return;
                Fail(ErrorCode::kInvalidArgument, path + ": " + std::to_string(value) +
                                                      " is not a " + e->name() + "; give one of " +
                                                      EnumNames(*e) + ".");
            };
            if (f->is_repeated()) {
                for (int k = 0; k < r->FieldSize(m, f); ++k)
                    check(r->GetRepeatedEnumValue(m, f, k));
            } else {
                check(r->GetEnumValue(m, f));
            }
        } else if (f->type() == FieldDescriptor::TYPE_MESSAGE) {
            if (f->is_repeated()) {
                for (int k = 0; k < r->FieldSize(m, f); ++k) {
                    CheckEnums(r->GetRepeatedMessage(m, f, k), path);
                }
            } else if (r->HasField(m, f)) {
                CheckEnums(r->GetMessage(m, f), path);
            }
        }
    }
}

void CheckScene(const pb::Scene& scene, const FrameLimits& limits) {
    CheckEnums(scene, "scene");
    CheckSize("scene", scene.width(), scene.height(), limits);
    EncodingFor(scene.settings(), Quality::kStill);
}

Scene SceneFromProto(const pb::Scene& p, std::shared_ptr<const Volume> volume,
                     const VolumeEntry& entry_ref, const FrameLimits& limits, Quality quality) {
    CheckEnums(p, "scene");
    CheckSize("scene", p.width(), p.height(), limits);
    const VolumeEntry* entry = &entry_ref;
    Scene s;
    s.volume = std::move(volume);
    s.width = p.width() == 0 ? kDefaultFrameSize : p.width();
    s.height = p.height() == 0 ? kDefaultFrameSize : p.height();

    // Camera: unset parts come from the default view of this volume.
    const pb::Camera& pc = p.camera();
    s.camera = DefaultCamera(*s.volume, pc.orthographic());
    if (p.has_camera()) {
        if (pc.has_position()) s.camera.position = FromProto(pc.position());
        if (pc.has_focal_point()) s.camera.focal_point = FromProto(pc.focal_point());
        if (pc.has_view_up()) s.camera.view_up = FromProto(pc.view_up());
        if (pc.view_angle_deg() != 0) s.camera.view_angle_deg = pc.view_angle_deg();
        if (pc.parallel_scale() != 0) s.camera.parallel_scale = pc.parallel_scale();
    }

    const pb::TransferFunction& ptf = p.transfer_function();
    const bool tf_given =
        p.has_transfer_function() &&
        (!ptf.preset().empty() || ptf.colour_size() > 0 || ptf.opacity_size() > 0);
    if (entry->header.is_label_map && !tf_given && p.labels_id().empty()) {
        s.labels_only = true;
        s.label_colours = LabelColours::For(*s.volume, entry->value_range[1]);
    }
    const BlendMode mode = FromProto(p.settings().mode());
    s.tf = TfFromProto(ptf, *entry, IsProjection(mode));

    const pb::RenderSettings& ps = p.settings();
    RenderSettings& rs = s.settings;
    rs.mode = FromProto(ps.mode());
    rs.quality = quality;
    rs.step_mm = ps.step_mm();
    if (ps.has_iso_value()) rs.iso_value = ps.iso_value();
    rs.gradient_opacity = ps.gradient_opacity();
    if (ps.crop_size() != 0) {
        if (ps.crop_size() != 6) {
            Fail(ErrorCode::kInvalidArgument,
                 "settings.crop: give 6 fractions {i0, j0, k0, i1, j1, k1} (or none), not " +
                     std::to_string(ps.crop_size()) + ".");
        }
        for (int i = 0; i < 6; ++i) rs.crop[static_cast<std::size_t>(i)] = ps.crop(i);
    }
    if (ps.clip_planes_size() > 6) {
        Fail(ErrorCode::kInvalidArgument, "settings.clip_planes: at most 6 planes.");
    }
    for (const auto& cp : ps.clip_planes()) {
        rs.clip_planes.push_back({FromProto(cp.point()), FromProto(cp.normal())});
    }
    rs.stereo_anaglyph = ps.stereo_anaglyph();
    switch (ps.preintegration()) {
        case pb::PREINTEGRATION_ON:
            rs.preintegration = Preintegration::kOn;
            break;
        case pb::PREINTEGRATION_OFF:
            rs.preintegration = Preintegration::kOff;
            break;
        default:
            rs.preintegration = Preintegration::kAuto;
            break;
    }
    rs.hardware_trilinear = ps.trilinear() != pb::TRILINEAR_SOFTWARE;
    if (ps.has_target_error()) {
        switch (ps.target_error().target_case()) {
            case pb::TargetError::kPsnrDb:
                rs.target_error = TargetError{ErrorMetric::kPsnrDb, ps.target_error().psnr_db()};
                break;
            case pb::TargetError::kP99Error:
                rs.target_error = TargetError{ErrorMetric::kP99, ps.target_error().p99_error()};
                break;
            case pb::TargetError::TARGET_NOT_SET:
                Fail(ErrorCode::kInvalidArgument,
                     "settings.target_error: give psnr_db or p99_error (or leave it unset).");
        }
    }
    if (ps.has_highlight()) {
        const auto& h = ps.highlight();
        rs.highlight = Highlight{h.lo(), h.hi(), h.r(), h.g(), h.b(), h.opacity()};
    }
    ValidateScene(s, RenderLimits{limits.max_width, limits.max_height});
    return s;
}

void ToProto(const RenderStats& s, double encode_ms, double total_ms, pb::FrameStats* out) {
    out->set_render_ms(s.render_ms);
    out->set_encode_ms(encode_ms);
    out->set_total_ms(total_ms);
    out->set_quality(ToProto(s.quality));
    out->set_backend(s.backend);
    out->set_step_mm(s.step_mm);
    out->set_samples(s.samples);
    out->set_render_width(s.render_width);
    out->set_render_height(s.render_height);
}

void ToProto(const EncodedFrame& ef, const Encoding& enc, RenderStats stats, const Scene& scene,
             const std::array<double, 2>* value_range, const TargetChoice* target, double total_ms,
             const std::string& backend, pb::Frame* out) {
    out->set_width(ef.width);
    out->set_height(ef.height);
    out->set_format(ToProto(enc));
    out->set_image(ef.bytes.data(), ef.bytes.size());
    out->set_pane("3d");
    if (stats.backend.empty()) stats.backend = backend;
    ToProto(stats, ef.encode_ms, total_ms, out->mutable_stats());
    out->mutable_stats()->set_encoder(ef.encoder);
    if (!enc.png && !enc.h264) out->mutable_stats()->set_jpeg_quality(enc.jpeg_quality);
    pb::FrameStats* st = out->mutable_stats();
    if (target && target->calibrated) {
        // The chosen setting's worst measured error over the calibration scenes.
        st->set_estimated_error(target->setting.error.p99_error);
        st->set_estimated_psnr_db(target->setting.error.psnr_db);
    } else if (value_range) {
        // 99 % of pixels within this many 8-bit levels of the converged image, from the catalogue's
        // value range.
        const ErrorEstimate e =
            EstimateError(stats.quality, scene.settings.mode, scene.tf, *value_range);
        st->set_estimated_error(e.p99_error);
        st->set_estimated_psnr_db(e.psnr_db);
    }
    if (target) st->set_target_met(target->calibrated && target->met);
}

void CheckSlice(const pb::SliceRequest& req, const FrameLimits& limits) {
    CheckEnums(req, "slice");
    CheckSize("slice", req.width(), req.height(), limits);
    if (req.pane().size() > 64) {
        Fail(ErrorCode::kInvalidArgument, "slice.pane: a pane name has at most 64 characters.");
    }
    if (req.pane() == "3d") {
        Fail(ErrorCode::kInvalidArgument,
             "slice.pane: \"3d\" names the 3-D view; give the slice pane another name.");
    }
    if (!(req.slab_thickness_mm() >= 0) || req.slab_thickness_mm() > kMaxSlabMm) {
        Fail(ErrorCode::kInvalidArgument, "slice.slab_thickness_mm: give 0 (a thin slice) to " +
                                              std::to_string(static_cast<int>(kMaxSlabMm)) +
                                              " mm.");
    }
    if (req.slab_mode() != pb::BLEND_MODE_UNSPECIFIED &&
        !IsProjection(FromProto(req.slab_mode()))) {
        Fail(ErrorCode::kInvalidArgument,
             "slice.slab_mode: a slab projects by BLEND_MODE_MIP, BLEND_MODE_MINIP or "
             "BLEND_MODE_AVERAGE.");
    }
}

SliceJob SliceFromProto(const pb::SliceRequest& req, std::shared_ptr<const Volume> volume,
                        const VolumeEntry& entry, const FrameLimits& limits) {
    CheckSlice(req, limits);
    SliceJob j;
    j.volume = std::move(volume);
    j.width = req.width() == 0 ? kDefaultSliceSize : req.width();
    j.height = req.height() == 0 ? kDefaultSliceSize : req.height();
    const Vec3d centre = FromProto(req.centre());
    if (req.has_centre() && !Finite(centre)) {
        Fail(ErrorCode::kInvalidArgument, "slice.centre: must be finite.");
    }
    const Vec3d* c = req.has_centre() ? &centre : nullptr;
    switch (req.orientation()) {
        case pb::SLICE_ORIENTATION_CORONAL:
            j.plane = StandardSlicePlane(*j.volume, SliceOrientation::kCoronal, c);
            break;
        case pb::SLICE_ORIENTATION_SAGITTAL:
            j.plane = StandardSlicePlane(*j.volume, SliceOrientation::kSagittal, c);
            break;
        case pb::SLICE_ORIENTATION_OBLIQUE: {
            const Vec3d normal = FromProto(req.normal());
            const Vec3d up = req.has_up() ? FromProto(req.up()) : Vec3d{0, 0, 1};
            if (!Finite(normal) || !Finite(up)) {
                Fail(ErrorCode::kInvalidArgument, "slice.normal and slice.up: must be finite.");
            }
            const Vec3d at = c ? centre : VolumeBounds(*j.volume).Centre();
            j.plane = ObliqueSlicePlane(*j.volume, at, normal, up);
            break;
        }
        default:
            j.plane = StandardSlicePlane(*j.volume, SliceOrientation::kAxial, c);
            break;
    }
    if (req.field_of_view_mm() != 0) {
        if (!(req.field_of_view_mm() > 0) || !std::isfinite(req.field_of_view_mm())) {
            Fail(ErrorCode::kInvalidArgument,
                 "slice.field_of_view_mm: must be positive (0 to fit the volume).");
        }
        j.plane.fov_mm = req.field_of_view_mm();
    }
    if (!std::isfinite(req.window()) || !std::isfinite(req.level()) || req.window() < 0) {
        Fail(ErrorCode::kInvalidArgument,
             "slice.window and slice.level: must be finite, the window >= 0 (0: automatic).");
    }
    j.wl = WindowLevel{req.window(), req.level()};
    j.plane.slab_mm = req.slab_thickness_mm();
    j.plane.slab_mode = req.slab_mode() == pb::BLEND_MODE_UNSPECIFIED ? BlendMode::kMip
                                                                      : FromProto(req.slab_mode());
    if (entry.header.is_label_map && !IsFloatType(entry.header.type)) {
        j.by_label = true;
        j.own_colours = LabelColours::For(*j.volume, entry.value_range[1]);
    }
    return j;
}

void CheckProbe(const pb::ProbeRequest& req) {
    if (!Finite(FromProto(req.point()))) {
        Fail(ErrorCode::kInvalidArgument, "probe.point: must be finite (LPS millimetres).");
    }
}

pb::ProbeReply ProbeReplyFor(const pb::ProbeRequest& req, const Volume& volume) {
    pb::ProbeReply r;
    r.set_request_id(req.request_id());
    r.set_volume_id(req.volume_id());
    std::array<std::int64_t, 3> ijk{};
    if (!VoxelAt(volume, FromProto(req.point()), &ijk)) return r;
    r.set_inside(true);
    for (auto n : ijk) r.add_voxel(n);
    const double value = volume.ValueAt(ijk[0], ijk[1], ijk[2]);
    r.set_value(value);
    if (volume.is_label_map) {
        if (const LabelInfo* l = FindLabel(volume.label_table, value)) {
            r.set_labelled(true);
            r.set_label(l->name);
        }
    }
    return r;
}

void CheckRoiStats(const pb::RoiStatsRequest& req) {
    if (!req.has_centre() || !req.has_right() || !req.has_up()) {
        Fail(ErrorCode::kInvalidArgument,
             "roiStats: give centre, right and up (the pane's plane, LPS millimetres).");
    }
}

pb::RoiStatsReply RoiStatsReplyFor(const pb::RoiStatsRequest& req, const Volume& volume) {
    const RoiStats s = EllipseStats(volume, FromProto(req.centre()), FromProto(req.right()),
                                    FromProto(req.up()), req.radius_right_mm(), req.radius_up_mm());
    pb::RoiStatsReply r;
    r.set_request_id(req.request_id());
    r.set_volume_id(req.volume_id());
    r.set_samples(s.samples);
    r.set_mean(s.mean);
    r.set_sd(s.sd);
    r.set_min(s.min);
    r.set_max(s.max);
    r.set_area_mm2(s.area_mm2);
    r.set_partial(s.partial);
    r.set_grid_right_mm(s.grid_right_mm);
    r.set_grid_up_mm(s.grid_up_mm);
    return r;
}

namespace {

std::string Num(double v) {
    std::ostringstream o;
    o.precision(10);
    o << v;
    return o.str();
}

}  // namespace

void CheckMeshRequest(const pb::ExtractMeshRequest& req, const VolumeEntry& entry) {
    if (!std::isfinite(req.iso_value())) {
        Fail(ErrorCode::kInvalidArgument, "iso_value: must be finite.");
    }
    // The catalogue's range is the voxels' ValueRange(), so ExtractIsosurface would refuse the
    // same values; checked here so that the refusal needs no voxels and no worker.
    const auto& range = entry.value_range;
    if (req.iso_value() < range[0] || req.iso_value() > range[1]) {
        Fail(ErrorCode::kInvalidArgument,
             "iso_value: " + Num(req.iso_value()) + " is outside the volume's data range [" +
                 Num(range[0]) + ", " + Num(range[1]) + "] (real units, after rescale).");
    }
    if (req.crop_size() != 0) {
        if (req.crop_size() != 6) {
            Fail(ErrorCode::kInvalidArgument,
                 "crop: give 6 voxel indices {i0, j0, k0, i1, j1, k1} (inclusive), or none.");
        }
        const char axis[3] = {'i', 'j', 'k'};
        for (int a = 0; a < 3; ++a) {
            const std::int64_t lo = req.crop(a), hi = req.crop(a + 3);
            const std::int64_t last = entry.header.dims[static_cast<std::size_t>(a)] - 1;
            if (lo < 0 || hi < lo || hi > last) {
                Fail(ErrorCode::kInvalidArgument,
                     std::string("crop: ") + axis[a] + " " + std::to_string(lo) + ".." +
                         std::to_string(hi) + " is not a non-empty range inside 0.." +
                         std::to_string(last) + ".");
            }
        }
    }
    if (req.smooth_passes() < 0 || req.smooth_passes() > 1000) {
        Fail(ErrorCode::kInvalidArgument, "smooth_passes: must lie in 0..1000.");
    }
    if (req.decimate_to() < 0 || (req.decimate_to() > 0 && req.decimate_to() < 4)) {
        Fail(ErrorCode::kInvalidArgument,
             "decimate_to: give a target of at least 4 triangles (0: no decimation).");
    }
    if (!pb::MeshFormat_IsValid(req.format())) {
        Fail(
            ErrorCode::kInvalidArgument,
            "format: " + std::to_string(static_cast<int>(req.format())) +
                " is not a mesh format; give MESH_FORMAT_STL, MESH_FORMAT_PLY or MESH_FORMAT_OBJ.");
    }
    CheckEnums(req, "");
}

MeshJob MeshFromProto(const pb::ExtractMeshRequest& req, std::shared_ptr<const Volume> volume,
                      const VolumeEntry& entry, std::uint64_t max_triangles) {
    CheckMeshRequest(req, entry);
    MeshJob j;
    j.volume = std::move(volume);
    j.extract.iso_value = req.iso_value();
    j.extract.threads = 2;
    j.extract.max_triangles = max_triangles;
    if (req.crop_size() != 0) {
        mesh::CropBox box;
        for (int a = 0; a < 3; ++a) {
            box.lo[static_cast<std::size_t>(a)] = req.crop(a);
            box.hi[static_cast<std::size_t>(a)] = req.crop(a + 3);
        }
        j.extract.crop = box;
    }
    j.smooth_passes = req.smooth_passes();
    j.decimate_to = static_cast<std::uint64_t>(req.decimate_to());
    j.largest_component = req.largest_component();
    j.format = req.format() == pb::MESH_FORMAT_PLY   ? mesh::MeshFormat::kPly
               : req.format() == pb::MESH_FORMAT_OBJ ? mesh::MeshFormat::kObj
                                                     : mesh::MeshFormat::kStl;
    j.extension = MeshExtension(req.format());
    return j;
}

const char* MeshExtension(pb::MeshFormat format) {
    switch (format) {
        case pb::MESH_FORMAT_PLY:
            return ".ply";
        case pb::MESH_FORMAT_OBJ:
            return ".obj";
        default:  // UNSPECIFIED and STL
            return ".stl";
    }
}

}  // namespace surlens::server
