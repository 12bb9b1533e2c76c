#include "bench/bench_settings.h"

#include "bench/bench_common.h"

namespace surlens::gridbench {
namespace {

std::string StepLabel(double v) {
    if (v == 0.5) return "1/2";
    if (v == 0.25) return "1/4";
    if (v == 0.125) return "1/8";
    return Fmt("%g", v);
}

// One setting per value of `knob`, each the base setting with `set` applied (it returns the
// point's label).
template <typename V, typename Set>
void Sweep(const char* knob, const std::vector<V>& values, Set set, std::vector<Setting>* out) {
    for (V v : values) {
        Setting s;
        s.knob = knob;
        s.label = set(&s, v);
        out->push_back(s);
    }
}

// One knob at a time away from the base setting.
void AddSweeps(const bench::Case& c, bool quick, std::vector<Setting>* out) {
    Sweep(
        "step",
        quick ? std::vector<double>{2, 1, 0.5, 0.25, 0.125}
              : std::vector<double>{4, 2, 1, 0.5, 0.25, 0.125},
        [](Setting* s, double v) {
            s->step_vox = v;
            return StepLabel(v);
        },
        out);
    if (c.composite) {
        Sweep(
            "early-termination",
            quick ? std::vector<double>{0.9, 0.95, 0.99, 0.999, 1.0}
                  : std::vector<double>{0.8, 0.9, 0.95, 0.99, 0.999, 1.0},
            [](Setting* s, double v) {
                s->et = v;
                return Fmt("%g", v);
            },
            out);
    }
    Sweep(
        "resolution",
        quick ? std::vector<double>{0.5, 0.75, 1.0} : std::vector<double>{0.25, 0.5, 0.75, 1.0},
        [](Setting* s, double v) {
            s->res = v;
            return Fmt("x%g", v);
        },
        out);
    Sweep(
        "skipping", std::vector<bool>{false},
        [](Setting* s, bool on) {
            s->skipping = on;
            return std::string("off");
        },
        out);
    Sweep(
        "trilinear", std::vector<bool>{true},
        [](Setting* s, bool hw) {
            s->hw_trilinear = hw;
            return std::string("8-bit");
        },
        out);
    Sweep(
        "encoder",
        quick ? std::vector<int>{50, 75, 85, 95} : std::vector<int>{50, 75, 85, 90, 95, 100},
        [](Setting* s, int q) {
            s->jpeg_quality = q;
            return Fmt("q%g", q);
        },
        out);
}

// The still level as the daemon uses it (PNG; `cuda`: hardware trilinear filtering).
Setting StillLevel(bool cuda) {
    Setting t;
    t.knob = "level";
    t.quality = Quality::kStill;
    t.step_vox = t.et = t.res = 0;
    t.hw_trilinear = cuda;
    t.label = "still";
    return t;
}

// The quality levels as the daemon uses them: interactive frames go out as JPEG 85.
void AddLevels(const bench::Case& c, bool cuda, std::vector<Setting>* out) {
    Setting s;
    s.knob = "level";
    s.quality = Quality::kInteractive;
    s.step_vox = s.et = s.res = 0;
    s.jpeg_quality = 85;
    s.hw_trilinear = cuda;
    s.label = "interactive";
    out->push_back(s);
    const Setting t = StillLevel(cuda);
    out->push_back(t);
    // DVR: both levels with pre-integration forced off and on (auto picks it for sharp
    // TFs): the remedy against plain post-classification.
    if (c.composite) {
        for (const Setting& level : {s, t}) {
            for (Preintegration p : {Preintegration::kOff, Preintegration::kOn}) {
                Setting u = level;
                u.knob = "pre-integration";
                u.preint = p;
                u.label = std::string(level.quality == Quality::kStill ? "S " : "I ") +
                          (p == Preintegration::kOn ? "pre" : "post");
                out->push_back(u);
            }
        }
    }
}

// Candidates for the quality levels: the still level with a finer step and/or a later early
// termination, the interactive level with a coarser step, a finer resolution or ET 0.99.
void AddCandidates(const bench::Case& c, std::vector<Setting>* out) {
    struct C {
        const char* label;
        double step, et, res;
        int jpeg;
    };
    const C cands[] = {{"S 1/4 .99", 0.25, 0.99, 1, 0},      {"S 1/4 .999", 0.25, 0.999, 1, 0},
                       {"S 1/2 .999", 0.5, 0.999, 1, 0},     {"I 1 x.5 .99", 1, 0.99, 0.5, 85},
                       {"I 2 x.5 .95", 2, 0.95, 0.5, 85},    {"I 1 x.75 .95", 1, 0.95, 0.75, 85},
                       {"I 1/2 x.5 .95", 0.5, 0.95, 0.5, 85}};
    for (const C& k : cands) {
        if (!c.composite && k.et != 0.99 && k.et != 0.95) continue;  // ET only matters for DVR
        Setting s;
        s.knob = "candidate";
        s.step_vox = k.step;
        s.et = k.et;
        s.res = k.res;
        s.jpeg_quality = k.jpeg;
        s.label = k.label;
        out->push_back(s);
    }
}

// Combinations of the three main knobs (the quality levels move them together).
void AddGrid(const bench::Case& c, bool quick, std::vector<Setting>* out) {
    const std::vector<double> gsteps =
        quick ? std::vector<double>{2, 1} : std::vector<double>{2, 1, 0.5, 0.25};
    const std::vector<double> gres =
        quick ? std::vector<double>{0.5, 0.75} : std::vector<double>{0.25, 0.5, 0.75};
    const std::vector<double> gets =
        c.composite && !quick ? std::vector<double>{0.95, 0.99} : std::vector<double>{0.95};
    for (double st : gsteps)
        for (double r : gres)
            for (double e : gets) {
                Setting s;
                s.knob = "grid";
                s.step_vox = st;
                s.res = r;
                s.et = e;
                s.label = StepLabel(st) + "/x" + Fmt("%g", r);
                out->push_back(s);
                if (!quick) {
                    s.jpeg_quality = 85;
                    s.label += "/q85";
                    out->push_back(s);
                }
            }
}

}  // namespace

std::vector<Setting> TargetSettings(const bench::Case& c, TfClass tf, bool cuda) {
    std::vector<Setting> out{StillLevel(cuda)};
    struct T {
        ErrorMetric metric;
        double value;
        int jpeg;
    };
    const T targets[] = {{ErrorMetric::kPsnrDb, 30, 0},  {ErrorMetric::kPsnrDb, 35, 0},
                         {ErrorMetric::kPsnrDb, 40, 0},  {ErrorMetric::kPsnrDb, 45, 0},
                         {ErrorMetric::kP99, 16, 0},     {ErrorMetric::kP99, 8, 0},
                         {ErrorMetric::kPsnrDb, 30, 85}, {ErrorMetric::kPsnrDb, 33, 85}};
    const BlendMode mode = c.base.settings.mode;
    for (const T& t : targets) {
        Setting s;
        s.knob = "target";
        s.target = TargetError{t.metric, t.value};
        s.choice =
            ChooseForTarget(*s.target, cuda ? Backend::kCuda : Backend::kCpu, mode, tf, t.jpeg);
        s.label =
            (t.metric == ErrorMetric::kPsnrDb ? Fmt(">=%g dB", t.value) : Fmt("p99<=%g", t.value)) +
            (t.jpeg ? " q85" : "");
        s.jpeg_quality = t.jpeg;
        if (!s.choice.calibrated) continue;  // nothing measured for this mode and encoder
        const TargetSetting& k = s.choice.setting;
        s.step_vox = k.step_vox;
        s.et = k.early_termination;
        s.res = k.resolution_scale;
        s.hw_trilinear = k.hardware_trilinear;
        s.preint = k.preintegration ? Preintegration::kOn : Preintegration::kOff;
        out.push_back(s);
    }
    return out;
}

std::vector<Setting> SettingsFor(const bench::Case& c, bool quick, bool cuda) {
    std::vector<Setting> out;
    AddSweeps(c, quick, &out);
    AddLevels(c, cuda, &out);
    AddCandidates(c, &out);
    AddGrid(c, quick, &out);
    return out;
}

}  // namespace surlens::gridbench
