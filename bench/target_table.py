#!/usr/bin/env python3
"""The error-target calibration rows of renderer/calibration_targets.cpp, from a surlens-bench run.

Usage: bench/target_table.py RESULTS_CSV [SOURCE_TEXT]

Reads the results.csv that surlens-bench wrote (one row per scene, blend mode and setting, each
measured as displayed against the converged reference) and prints, per blend mode, transfer-function
class and encoder, the settings a target may choose: for each distinct setting (step, early
termination, resolution, pre-integration, trilinear filtering) measured on every calibration case
of that mode and class, its worst PSNR, p99, max and mean error and lowest SSIM over those cases,
and its cost as the mean over the cases of its frame time over the still level's. Settings that
another beats on cost, PSNR and p99 at once are dropped. Paste the output into the backend's table.

The worst over a few scenes is not a bound for a scene unlike them, so it also prints per blend
mode the margin that leave-one-out finds: each calibration case in turn is predicted by the worst
over the others, for every setting measured on two or more cases; the margin is the largest PSNR
shortfall (dB) and the largest ratio of (p99 + 1) to its prediction's (p99 + 1). Modes measured
on one case only get the largest margin of any mode. Targets are chosen with the margins applied.
"""
import csv
import sys
from collections import defaultdict

MODES = {'dvr': 'kComposite', 'mip': 'kMip', 'minip': 'kMinip', 'average': 'kAverage',
         'iso': 'kIsosurface'}


def main():
    path = sys.argv[1]
    rows = [r for r in csv.DictReader(open(path)) if r['skipping'] == 'on']
    backend = rows[0]['backend']
    # The CPU backend always interpolates in software; its 8-bit rows only emulate the GPU's.
    rows = [r for r in rows if not (backend == 'cpu' and r['trilinear'] != 'software')]
    still_ms = {}
    for r in rows:
        if r['knob'] == 'level' and r['setting'] == 'still':
            still_ms[(r['scene'], r['blend_mode'], r['preset'])] = float(r['median_ms'])
    cases = defaultdict(set)  # (mode, tf class) -> cases
    groups = defaultdict(dict)  # (mode, tf, jpeg, knobs) -> case -> row
    for r in rows:
        case = (r['scene'], r['blend_mode'], r['preset'])
        if case not in still_ms:
            continue
        cases[(r['blend_mode'], r['tf_class'])].add(case)
        knobs = (float(r['step_voxels']), float(r['early_termination']),
                 float(r['resolution_scale']), r['classification'] == 'pre-integrated',
                 r['trilinear'] == 'hardware')
        groups[(r['blend_mode'], r['tf_class'], int(r['jpeg_quality']), knobs)][case] = r
    out = defaultdict(list)
    for (mode, tf, jpeg, knobs), by_case in groups.items():
        if set(by_case) != cases[(mode, tf)]:
            continue  # not measured on every case of its mode and class
        rs = list(by_case.values())
        cost = sum(float(r['median_ms']) / still_ms[c] for c, r in by_case.items()) / len(rs)
        out[(mode, tf, jpeg)].append({
            'knobs': knobs, 'cost': cost,
            'psnr': min(float(r['psnr_db']) for r in rs),
            'p99': max(float(r['p99_abs_error']) for r in rs),
            'max': max(float(r['max_abs_error']) for r in rs),
            'mean': max(float(r['mean_abs_error']) for r in rs),
            'ssim': min(float(r['ssim']) for r in rs),
            'cases': sorted({c[0] for c in by_case})})

    # Leave-one-out margins per mode.
    short, ratio = defaultdict(float), defaultdict(lambda: 1.0)
    for (mode, tf, jpeg, knobs), by_case in groups.items():
        if len(by_case) < 2:
            continue
        for c, r in by_case.items():
            others = [x for cc, x in by_case.items() if cc != c]
            w = min(float(x['psnr_db']) for x in others)
            p = max(float(x['p99_abs_error']) for x in others)
            short[mode] = max(short[mode], w - float(r['psnr_db']))
            ratio[mode] = max(ratio[mode], (float(r['p99_abs_error']) + 1) / (p + 1))
    top_short, top_ratio = max(short.values(), default=0), max(ratio.values(), default=1)

    def dominated(a, b):  # b at least as good as a everywhere and better somewhere
        le = b['cost'] <= a['cost'] and b['psnr'] >= a['psnr'] and b['p99'] <= a['p99']
        lt = b['cost'] < a['cost'] or b['psnr'] > a['psnr'] or b['p99'] < a['p99']
        return le and lt

    be = 'kCuda' if backend == 'cuda' else 'kCpu'
    source = sys.argv[2] if len(sys.argv) > 2 else path
    print(f'    // {source}')
    print('    // margins (leave-one-out): {backend, mode, PSNR dB, p99 factor}')
    for mode in sorted({k[0] for k in out}):
        loo = mode in short
        print(f'    {{{be}, {MODES[mode]}, '
              f'{(short[mode] if loo else top_short):.2f}, '
              f'{(ratio[mode] if loo else top_ratio):.2f}}},'
              f'{"" if loo else "  // one case: the largest of any mode"}')
    print(f'    // settings: {source}')
    for key in sorted(out):
        mode, tf, jpeg = key
        front = [a for a in out[key] if not any(dominated(a, b) for b in out[key])]
        front.sort(key=lambda a: a['cost'])
        print(f'    // {mode}, {tf}, {"PNG" if jpeg == 0 else f"JPEG {jpeg}"}: '
              f'{", ".join(front[0]["cases"])}')
        for a in front:
            step, et, res, pre, hw = a['knobs']
            print(f'    {{{be}, {MODES[mode]}, k{tf.capitalize()}, '
                  f'{jpeg}, {step:g}, {et:g}, {res:g}, {str(pre).lower()}, {str(hw).lower()}, '
                  f'{a["cost"]:.3f}, {a["psnr"]:.2f}, {a["p99"]:g}, {a["max"]:g}, '
                  f'{a["mean"]:.3f}, {a["ssim"]:.4f}}},')


if __name__ == '__main__':
    main()
