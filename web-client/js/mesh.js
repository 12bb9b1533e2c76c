// "Download surface": asks the daemon for an isosurface mesh of the shown volume
// (POST /api/v1/volumes/{id}/mesh with an ExtractMeshRequest in proto3 JSON, docs/PROTOCOL.md),
// follows the extraction and the download in the panel and the status line, and saves the file.
// The daemon extracts, smooths, decimates and writes the file; the page only moves bytes.

export const MESH_FORMATS = [
    { value: 'MESH_FORMAT_STL', label: 'STL (binary)', ext: 'stl' },
    { value: 'MESH_FORMAT_PLY', label: 'PLY (binary, normals)', ext: 'ply' },
    { value: 'MESH_FORMAT_OBJ', label: 'OBJ (text, normals)', ext: 'obj' },
];

// The request body, or {error} naming the field to fix. `range` is the volume's [lo, hi].
export function meshRequest({ iso, format, smooth, decimate, largest }, range) {
    const isoValue = Number(iso);
    if (String(iso).trim() === '' || !Number.isFinite(isoValue)) {
        return { error: 'Give an iso-value (a number in the data range).' };
    }
    const [lo, hi] = range;
    if (isoValue < lo || isoValue > hi) {
        return { error: `The iso-value ${isoValue} is outside the data range ${tidy(lo)} to ${tidy(hi)}.` };
    }
    const passes = String(smooth).trim() === '' ? 0 : Number(smooth);
    if (!Number.isInteger(passes) || passes < 0 || passes > 1000) {
        return { error: 'Smoothing: give a whole number of passes from 0 to 1000.' };
    }
    const body = { isoValue, format, smoothPasses: passes, largestComponent: Boolean(largest) };
    if (String(decimate).trim() !== '') {
        const target = Number(decimate);
        if (!Number.isInteger(target) || target < 4) {
            return { error: 'Decimate to: give a whole number of at least 4 triangles, or leave it empty.' };
        }
        body.decimateTo = String(target);   // int64: a string in proto3 JSON
    }
    if (!MESH_FORMATS.some((f) => f.value === format)) return { error: 'Pick STL, PLY or OBJ.' };
    return { body };
}

// A data value as people write it: at most 6 significant digits, no binary-float tails
// (0.7949999999999999 -> 0.795).
export function tidy(x) {
    return Number(Number(x).toPrecision(6));
}

// The view's threshold as a mesh iso-value: rounded to about a thousandth of the data range
// (79.4655 over 0..254 -> 79.5), which is finer than any surface differs by, and names the file
// with a short number.
export function roundIso(x, lo, hi) {
    const span = Math.abs(Number(hi) - Number(lo));
    if (!Number.isFinite(Number(x))) return x;
    if (!(span > 0)) return tidy(x);
    const step = 10 ** Math.floor(Math.log10(span / 1000));
    const v = Math.round(Number(x) / step) * step;
    const digits = Math.max(0, -Math.floor(Math.log10(step)));
    return Math.min(Number(hi), Math.max(Number(lo), Number(v.toFixed(digits))));
}

// The file name of a Content-Disposition header (attachment; filename="..."), or ''.
export function dispositionName(header) {
    const m = /filename="([^"]*)"/i.exec(header ?? '') ?? /filename=([^;\s]+)/i.exec(header ?? '');
    return m ? m[1].replace(/[^\w.-]+/g, '_') : '';
}

const group = (x, digits = 0) => Number(x).toLocaleString('en-US', {
    minimumFractionDigits: digits, maximumFractionDigits: digits,
}).replace(/,/g, '\u202f');

export function formatBytes(n) {
    if (n >= 1 << 20) return `${(n / (1 << 20)).toFixed(1)} MiB`;
    if (n >= 1 << 10) return `${(n / (1 << 10)).toFixed(1)} KiB`;
    return `${n} B`;
}

// "12 388 triangles · area 1 469.8 mm² · volume 728.7 mm³ (0.73 ml) · watertight"
export function formatStats(s) {
    const parts = [`${group(s.triangles)} triangles`, `area ${group(s.areaMm2, 1)} mm²`,
        `volume ${group(s.volumeMm3, 1)} mm³ (${(s.volumeMm3 / 1000).toFixed(2)} ml)`];
    parts.push(s.watertight ? 'watertight' : 'not watertight');
    return parts.join(' · ');
}

function statsFrom(res) {
    const h = (name) => res.headers.get(name);
    return {
        triangles: Number(h('X-SurLens-Triangles') ?? 0),
        vertices: Number(h('X-SurLens-Vertices') ?? 0),
        areaMm2: Number(h('X-SurLens-Area-Mm2') ?? 0),
        volumeMm3: Number(h('X-SurLens-Volume-Mm3') ?? 0),
        watertight: h('X-SurLens-Watertight') === 'true',
        meshMs: Number(h('X-SurLens-Mesh-Ms') ?? 0),
    };
}

// The panel's form: fields, button, status; `deps` gives the token, the view's threshold, how to
// show a line in the status bar and how to save the file (download(blob, name)).
export class MeshDownload {
    constructor(els, deps) {
        Object.assign(this, { els, deps });
        this.busy = null;          // {controller, started}
        this.isoEdited = false;    // the user typed an iso-value: stop following the view's
        this.last = null;          // for the browser tests: {ok, status, filename, bytes, stats, error}
        for (const f of MESH_FORMATS) els.format.add(new Option(f.label, f.value));
        els.form.addEventListener('submit', (e) => {
            e.preventDefault();
            void this.download();
        });
        els.iso.addEventListener('input', () => { this.isoEdited = true; });
        els.useView.addEventListener('click', () => {
            this.isoEdited = false;
            this.followIso(this.deps.viewIso());
            els.iso.focus();
        });
        els.cancel.addEventListener('click', () => this.busy?.controller.abort());
        this.setVolume(null);
    }

    // A new volume: its range bounds the iso-value, which starts at the view's threshold.
    setVolume(info, iso) {
        const { els } = this;
        const same = info && this.info && info.id === this.info.id;   // e.g. after a reconnect
        if (!same && !this.busy) {
            // Another volume: the last result was of the previous one.
            this.show('');
            this.last = null;
            this.deps.status('–');
        }
        this.info = info;
        els.go.disabled = !info || Boolean(this.busy);
        if (!info) {
            els.hint.textContent = 'No volume shown.';
            return;
        }
        const [lo, hi] = this.range();
        els.iso.min = String(lo);
        els.iso.max = String(hi);
        els.iso.step = 'any';
        els.hint.textContent = `Data range ${tidy(lo)} to ${tidy(hi)}; the solid is every voxel ≥ the iso-value.`;
        if (!same) this.isoEdited = false;
        this.followIso(iso);
    }

    // The view's isosurface threshold moved: the field follows until the user edits it.
    followIso(iso) {
        if (this.isoEdited || iso === null || iso === undefined || !Number.isFinite(Number(iso))) return;
        const [lo, hi] = this.range();
        this.els.iso.value = String(roundIso(iso, lo, hi));
    }

    range() {
        const r = this.info?.valueRange ?? [this.info?.histogram?.lo ?? 0, this.info?.histogram?.hi ?? 0];
        return [Number(r[0]), Number(r[1])];
    }

    show(text, cls = '') {
        this.els.status.textContent = text;
        this.els.status.className = `readout mesh-status ${cls}`;
    }

    async download() {
        const { els } = this;
        if (this.busy) return;
        const info = this.info;
        if (!info) {
            this.show('No volume is shown yet.', 'bad');
            return;
        }
        const { body, error } = meshRequest({
            iso: els.iso.value, format: els.format.value, smooth: els.smooth.value,
            decimate: els.decimate.value, largest: els.largest.checked,
        }, this.range());
        if (error) {
            this.fail({ status: 0, code: 'INVALID_ARGUMENT', message: error });
            els.iso.focus();
            return;
        }
        const controller = new AbortController();
        const started = performance.now();
        this.busy = { controller, started };
        els.go.disabled = true;
        els.cancel.hidden = false;
        const tick = () => {
            const s = ((performance.now() - started) / 1000).toFixed(1);
            this.show(`Extracting the surface… ${s} s`, 'busy');
            this.deps.status('extracting…');
        };
        tick();
        const timer = setInterval(tick, 250);
        const headers = { 'Content-Type': 'application/json' };
        const token = this.deps.token();
        if (token) headers.Authorization = `Bearer ${token}`;
        try {
            const res = await fetch(`/api/v1/volumes/${encodeURIComponent(info.id)}/mesh`, {
                method: 'POST', headers, body: JSON.stringify(body), signal: controller.signal,
                cache: 'no-store',
            });
            clearInterval(timer);
            if (!res.ok) {
                let e = { code: `HTTP ${res.status}`, message: res.statusText };
                try {
                    e = { ...e, ...(await res.json()) };
                } catch { /* not JSON */ }
                this.fail({ status: res.status, ...e });
                return;
            }
            const stats = statsFrom(res);
            const total = Number(res.headers.get('Content-Length') ?? 0);
            const chunks = [];
            let got = 0;
            const reader = res.body.getReader();
            for (;;) {
                const { done, value } = await reader.read();
                if (done) break;
                chunks.push(value);
                got += value.length;
                const pct = total ? ` ${Math.round((100 * got) / total)} %` : '';
                this.show(`Downloading${pct} (${formatBytes(got)})…`, 'busy');
            }
            if (total && got !== total) throw new Error(`the download stopped after ${got} of ${total} bytes`);
            const fmt = MESH_FORMATS.find((f) => f.value === body.format);
            const filename = dispositionName(res.headers.get('Content-Disposition'))
                || `surlens-iso${body.isoValue}.${fmt.ext}`;
            const type = res.headers.get('Content-Type') || 'application/octet-stream';
            this.deps.download(new Blob(chunks, { type }), filename);
            const secs = ((performance.now() - started) / 1000).toFixed(1);
            this.show(`Saved ${filename} (${formatBytes(got)}, ${secs} s): ${formatStats(stats)}.`, 'ok');
            this.deps.status(`${group(stats.triangles)} triangles`);
            this.last = { ok: true, status: res.status, filename, bytes: got, stats };
        } catch (err) {
            clearInterval(timer);
            if (err.name === 'AbortError') {
                this.fail({ status: 0, code: 'CANCELLED', message: 'Cancelled. The daemon finishes the job it started and discards the file.' });
            } else {
                this.fail({ status: 0, code: 'UNAVAILABLE', message: `The download failed: ${err.message}.` });
            }
        } finally {
            clearInterval(timer);
            this.busy = null;
            els.go.disabled = !this.info;
            els.cancel.hidden = true;
        }
    }

    fail(e) {
        let advice = '';
        if (e.status === 401) advice = ' Open the page with ?token=YOUR_TOKEN, or enter the token when asked.';
        else if (e.status === 503) advice = ' Try again in a few seconds.';
        else if (e.status === 507) advice = ' Raise the iso-value, or crop the volume.';
        this.show(`Download failed: ${e.message || e.code}${advice}`, 'bad');
        this.deps.status('failed');
        this.last = { ok: false, status: e.status, code: e.code, error: e.message };
    }
}
