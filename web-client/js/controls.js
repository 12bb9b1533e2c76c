// The sidebar's controls of the 3-D view: blend mode (each mode family with its own transfer
// function), preset and shift, shading, gradient opacity, stereo, the isosurface threshold, the
// transfer-function editor, the highlight range, crop and clip, and the camera (reset, the
// standard patient views). Each input changes the view state and announces it; sync() puts every
// control in line with the state.

import { STANDARD_VIEWS, defaultCamera, standardView, volumeAxes } from './camera.js';
import { $ } from './dom.js';
import { defaultPreset, family, isCt, knownPreset, presetShade, seedPoints } from './presets.js';
import { patientLetter } from './slices.js';
import { MODES, hexToRgb, rgbToHex } from './state.js';
import { TfEditor, fmt } from './tf_editor.js';

const TF_KEYS = ['preset', 'points', 'shift', 'shade'];   // what each mode family keeps of its own

function setRange(id, lo, hi, value) {
    const el = $(id);
    el.min = String(lo);
    el.max = String(hi > lo ? hi : lo + 1);
    el.step = String((hi - lo) / 1000 || 0.001);
    el.value = String(value);
}

export class Controls {
    // cb: {isoChanged(value): the threshold slider moved (the mesh form follows it)}
    constructor(store, cb) {
        this.store = store;
        this.cb = cb;
        this.editor = new TfEditor($('tf'), {
            change: (points) => {
                if (!store.info) return;
                store.state.points = points.map((p) => ({ ...p, x: p.x - store.state.shift }));
                $('tf-source').textContent = 'edited';
                store.sceneChanged();
            },
            select: (p) => this.showSelectedPoint(p),
        });
        new ResizeObserver(() => this.editor.paint()).observe($('tf'));
        this.cropInputs = [];
        this.build();
        this.listen();
    }

    // The mode buttons, the crop sliders and the standard view buttons.
    build() {
        const { state } = this.store;
        MODES.forEach((m) => {
            const b = document.createElement('button');
            b.type = 'button';
            b.setAttribute('role', 'radio');
            b.dataset.mode = m.value;
            b.innerHTML = `${m.label} <kbd>${m.key}</kbd>`;
            b.addEventListener('click', () => this.setMode(m.value));
            $('modes').append(b);
        });
        // Crop: six sliders, from/to per index axis, kept at least 1 % apart.
        ['i', 'j', 'k'].forEach((axis, a) => {
            const label = document.createElement('span');
            label.className = 'axis';
            label.id = `crop-${axis}`;
            label.textContent = axis;
            $('crop').append(label);
            for (const end of [0, 1]) {
                const input = document.createElement('input');
                input.type = 'range';
                input.min = '0';
                input.max = '1';
                input.step = '0.01';
                const idx = a + 3 * end;
                input.value = String(state.crop[idx]);
                input.setAttribute('aria-label', `Crop ${axis} ${end ? 'to' : 'from'} (fraction)`);
                input.addEventListener('input', () => {
                    const v = Number(input.value);
                    if (end === 0) state.crop[idx] = Math.min(v, state.crop[idx + 3] - 0.01);
                    else state.crop[idx] = Math.max(v, state.crop[idx - 3] + 0.01);
                    input.value = String(state.crop[idx]);
                    this.modeHint();
                    this.store.sceneChanged();
                });
                this.cropInputs[idx] = input;
                $('crop').append(input);
            }
        });
        for (const v of STANDARD_VIEWS) {
            const b = document.createElement('button');
            b.type = 'button';
            b.dataset.view = v.name;
            b.textContent = v.key;
            b.title = `${v.name[0].toUpperCase()}${v.name.slice(1)} view (Shift+${v.key})`;
            b.setAttribute('aria-label', `${v.name} view`);
            b.addEventListener('click', () => this.setStandardView(v.name));
            $('views').append(b);
        }
    }

    listen() {
        const { state } = this.store;
        const changed = () => {
            this.sync();
            this.store.sceneChanged();
        };
        const slider = (id, apply) => {
            $(id).addEventListener('input', (e) => {
                apply(Number(e.target.value));
                changed();
            });
        };
        const check = (id, apply) => {
            $(id).addEventListener('change', (e) => {
                apply(e.target.checked);
                changed();
            });
        };
        slider('iso', (v) => {
            state.iso = v;
            this.cb.isoChanged(v);
        });
        slider('shift', (v) => { state.shift = this.sliderToShift(v); this.syncEditor(); });
        $('shift-value').addEventListener('change', (e) => {
            const v = Number(e.target.value);
            if (!Number.isFinite(v)) return;
            const r = this.shiftRange();
            state.shift = Math.min(r, Math.max(-r, v));
            this.syncEditor();
            changed();
        });
        slider('hl-lo', (v) => { state.highlight.lo = v; });
        slider('hl-hi', (v) => { state.highlight.hi = v; });
        slider('clip-offset', (v) => { state.clip.offset = v; });
        check('shade', (on) => { state.shade = on; });
        check('gradient', (on) => { state.gradientOpacity = on; });
        check('stereo', (on) => { state.stereo = on; });
        $('still-target').addEventListener('change', (e) => {
            state.stillTarget = Number(e.target.value) || 0;
            changed();
        });
        check('hl-on', (on) => { state.highlight.on = on; });
        check('clip-on', (on) => { state.clip.on = on; });
        check('clip-flip', (on) => { state.clip.flip = on; });
        $('hl-colour').addEventListener('input', (e) => {
            state.highlight.colour = e.target.value;
            this.store.sceneChanged();
        });
        $('clip-axis').addEventListener('change', (e) => {
            state.clip.axis = e.target.value;
            this.store.sceneChanged();
        });
        $('preset').addEventListener('change', (e) => {
            state.preset = e.target.value;
            state.points = null;
            state.shade = null;
            changed();
        });
        $('tf-colour').addEventListener('input', (e) => this.editor.setSelectedColour(hexToRgb(e.target.value)));
        $('tf-reset').addEventListener('click', () => {
            state.points = null;
            state.shift = 0;
            this.sync();
            this.syncEditor();
            this.store.sceneChanged();
        });
        $('reset').addEventListener('click', () => this.resetCamera());
    }

    // ---- the camera -----------------------------------------------------------------------------

    setCamera(camera) {
        if (!this.store.info) return;
        this.store.state.camera = camera;
        this.store.sceneChanged();
        if (this.store.state.panes.includes('oblique')) this.store.slicesChanged();
    }

    resetCamera() {
        if (!this.store.info) return;
        this.setCamera(defaultCamera(this.store.info));
    }

    // The 3-D camera turned to a standard patient view (camera.js STANDARD_VIEWS).
    setStandardView(name) {
        if (!this.store.info || !this.store.state.camera) return;
        this.setCamera(standardView(this.store.state.camera, name));
    }

    // ---- mode and preset --------------------------------------------------------------------------

    // DVR and the isosurface share one transfer function, the projections (MIP, MinIP, average)
    // another: each starts from its own default preset (MR-MIP or CT-MIP for the projections), and
    // switching back brings back what the other had, edits included.
    setMode(mode) {
        const { state, info } = this.store;
        const from = family(state.mode);
        const to = family(mode);
        if (from !== to && info) {
            const mine = {};
            for (const k of TF_KEYS) mine[k] = structuredClone(state[k]);
            state.tfByFamily = { ...state.tfByFamily, [from]: mine };
            const next = state.tfByFamily[to]
                ?? { preset: defaultPreset(info, mode, this.store.presets), points: null, shift: 0, shade: null };
            for (const k of TF_KEYS) state[k] = structuredClone(next[k]);
        }
        state.mode = mode;
        this.presetPicker();
        this.sync();
        this.store.sceneChanged();
    }

    // What a mode can and cannot show, beside the mode buttons.
    modeHint() {
        const { state } = this.store;
        const el = $('mode-hint');
        let text = '';
        if (state.mode === 'BLEND_MODE_MINIP') {
            const cropped = state.crop.some((x, i) => x !== (i < 3 ? 0 : 1)) || state.clip.on;
            text = 'MinIP shows the darkest value along each ray. '
                + (cropped ? 'Keep the crop box or clip plane inside the tissue: any air in the box turns the ray black.'
                    : 'Through a whole head that is the air around it, so the view is black: crop the volume '
                      + '(Crop and clip) to a slab inside the tissue, or use a MinIP slab in the slice panes (Slab).');
        }
        el.textContent = text;
        el.hidden = !text;
    }

    // The preset picker, grouped by the modality each preset is made for; the group that fits the
    // shown volume comes first, the others say what they are for. (A CT preset's fixed Hounsfield
    // thresholds on MR data give a solid box; MR presets are fitted to the volume's histogram.)
    presetPicker() {
        const { state, info } = this.store;
        const select = $('preset');
        const list = this.store.presets;
        const ct = isCt(info);
        const kind = (p) => (/^CT-/.test(p) ? 'CT' : /^MR-/.test(p) ? 'MR' : 'other');
        const fits = (p) => kind(p) === 'other' || (kind(p) === 'CT') === ct;
        const groups = [
            { label: `Fit this ${ct ? 'CT' : 'volume'}`, items: list.filter(fits), fit: true },
            { label: ct ? 'For MR volumes' : 'For CT volumes (Hounsfield units)', items: list.filter((p) => !fits(p)), fit: false },
        ];
        const dflt = info ? defaultPreset(info, state.mode, list) : '';
        select.replaceChildren(...groups.filter((g) => g.items.length).map((g) => {
            const og = document.createElement('optgroup');
            og.label = g.label;
            og.dataset.fits = String(g.fit);
            for (const p of g.items) {
                let text = p;
                if (p === dflt) text += ' (default)';
                else if (!g.fit) text += ` — for ${kind(p)}`;
                const o = new Option(text, p);
                o.dataset.fits = String(g.fit);
                og.append(o);
            }
            return og;
        }));
        select.value = state.preset;
    }

    // The Shift slider is finer near zero: its position u in -1..1 gives u·|u| of the data range,
    // so the middle half of its travel covers ±25 % of the range and a pixel near the centre moves
    // the preset by a fraction of a unit. The number field beside it takes exact values.
    shiftRange() {
        const h = this.store.viewHist();
        return h ? Math.max(Number(h.hi) - Number(h.lo), 1e-6) : 1;
    }

    sliderToShift(u) {
        const r = this.shiftRange();
        const v = u * Math.abs(u) * r;
        // Rounded to the slider's resolution near that point, so the field shows a tidy number.
        const step = 10 ** Math.floor(Math.log10(Math.max(r, 1e-9) / 2000));
        return Math.round(v / step) * step;
    }

    shiftToSlider(v) {
        const x = Math.min(1, Math.max(-1, v / this.shiftRange()));
        return Math.sign(x) * Math.sqrt(Math.abs(x));
    }

    // ---- the transfer-function editor ---------------------------------------------------------

    showSelectedPoint(p) {
        const input = $('tf-colour');
        input.disabled = !p;
        if (p) {
            input.value = rgbToHex(p);
            $('tf-readout').textContent = `value ${fmt(p.x)} · opacity ${p.a.toFixed(2)}`;
        } else {
            input.value = '#ffffff';
            $('tf-readout').textContent = 'no point selected';
        }
    }

    syncEditor() {
        const { state, info } = this.store;
        if (!info) return;
        const pts = state.points
            ? state.points.map((p) => ({ ...p, x: p.x + state.shift }))
            : seedPoints(state.preset, this.store.viewHist(), state.shift);
        this.editor.setPoints(pts, true);
        this.showSelectedPoint(this.editor.selectedPoint());
        $('tf-source').textContent = info.labelMap
            ? `colours by label${info.labelSource ? ` (${info.labelSource})` : ''}; the preset is not used`
            : state.points ? 'edited'
                : knownPreset(state.preset) ? `preset ${state.preset}` : 'default ramp (preset points unknown)';
    }

    // ---- in line with the state -------------------------------------------------------------------

    // The shown volume's details arrived: the presets, the sliders' ranges, the editor's histogram,
    // the crop axes' directions, and every control.
    volumeReady() {
        const { state } = this.store;
        const hist = this.store.viewHist();
        const lo = Number(hist.lo ?? 0);
        const hi = Number(hist.hi ?? 1);
        this.presetPicker();
        setRange('iso', lo, hi, state.iso);
        setRange('hl-lo', lo, hi, state.highlight.lo);
        setRange('hl-hi', lo, hi, state.highlight.hi);
        this.editor.setHistogram(hist);
        this.cropLegend();
        this.sync();
    }

    // "i R→L": the patient direction each index axis runs in.
    cropLegend() {
        volumeAxes(this.store.info).forEach((ax, a) => {
            const from = patientLetter(ax.map((x) => -x));
            $(`crop-${'ijk'[a]}`).textContent = `${'ijk'[a]} ${from}→${patientLetter(ax)}`;
        });
    }

    sync() {
        const { state, info } = this.store;
        document.querySelectorAll('#modes button').forEach((b) => {
            b.setAttribute('aria-checked', String(b.dataset.mode === state.mode));
            b.setAttribute('aria-pressed', String(b.dataset.mode === state.mode));
        });
        $('iso-row').hidden = state.mode !== 'BLEND_MODE_ISO';
        if (state.iso !== null) $('iso-out').textContent = fmt(state.iso);
        $('preset').value = state.preset;
        // A label map is coloured by its table, not by a preset.
        $('preset').disabled = Boolean(info?.labelMap);
        $('shift').disabled = Boolean(info?.labelMap);
        $('shift').value = String(this.shiftToSlider(state.shift));
        $('shift-value').value = String(Number(state.shift.toPrecision(6)));
        this.modeHint();
        $('shade').checked = state.shade ?? presetShade(state.preset);
        $('gradient').checked = state.gradientOpacity;
        $('stereo').checked = state.stereo;
        $('still-target').value = String(state.stillTarget);
        $('hl-on').checked = state.highlight.on;
        $('hl-lo-out').textContent = fmt(state.highlight.lo);
        $('hl-hi-out').textContent = fmt(state.highlight.hi);
        $('hl-colour').value = state.highlight.colour;
        state.crop.forEach((v, i) => { if (this.cropInputs[i]) this.cropInputs[i].value = String(v); });
        $('clip-on').checked = state.clip.on;
        $('clip-axis').value = state.clip.axis;
        $('clip-offset').value = String(state.clip.offset);
        $('clip-offset-out').textContent = state.clip.offset.toFixed(2);
        $('clip-flip').checked = state.clip.flip;
        this.syncEditor();
    }
}
