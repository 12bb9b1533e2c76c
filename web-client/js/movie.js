// The rotation movie (issue 16): the daemon turns the 3-D view's camera 360° about an axis through
// its focal point, renders every frame at still quality and encodes an MP4 (H.264); the page sends
// `exportMovie` with the scene on screen, follows `movieProgress` on a progress bar, and saves the
// file when the binary "SLM1" message brings it (docs/PROTOCOL.md). One movie at a time; Cancel
// sends `cancelMovie`.

export const MOVIE_LIMITS = { frames: [2, 720], fps: [1, 60] };
// Frame sizes offered besides the 3-D view's own (the daemon rounds both down to even numbers).
export const MOVIE_SIZES = [
    { value: 'view', label: 'As the 3-D view' },
    { value: '320x240', label: '320 × 240' },
    { value: '640x480', label: '640 × 480' },
    { value: '1280x720', label: '1280 × 720 (HD)' },
    { value: '1920x1080', label: '1920 × 1080 (full HD)' },
];
const SILENCE_MS = 60000;   // no progress for this long: the daemon is not making it

const mib = (n) => (n >= 1024 * 1024 ? `${(n / 1024 / 1024).toFixed(1)} MiB` : `${(n / 1024).toFixed(0)} KiB`);

export class MovieExport {
    // els: {form, frames, fps, axis, size, go, cancel, bar, status}
    // cb: {conn, scene(width, height) -> Scene JSON of the 3-D view at that size (null: nothing
    //      to film), viewSize() -> {w, h}, viewUp() -> [x, y, z], maxSize() -> {w, h},
    //      download(blob, name), fileStem()}
    constructor(els, cb) {
        this.els = els;
        this.cb = cb;
        this.job = null;     // {id, frames, fps, state: 'rendering' | 'done' | 'failed' | 'cancelled', ...}
        this.last = null;    // the last finished movie: {header, bytes, fileName} (the test hook)
        this.timer = null;
        this.dropped = new Set();   // ids of movies cancelled or given up: their last words are ignored
        for (const s of MOVIE_SIZES) els.size.add(new Option(s.label, s.value));
        els.form.addEventListener('submit', (e) => {
            e.preventDefault();
            this.start();
        });
        els.cancel.addEventListener('click', () => this.cancel());
        this.sizeOptions();
    }

    // The view's own size in the menu, and sizes above the daemon's limits disabled.
    sizeOptions() {
        const v = this.cb.viewSize();
        const max = this.cb.maxSize();
        for (const o of this.els.size.options) {
            if (o.value === 'view') {
                o.textContent = `As the 3-D view (${v.w - (v.w % 2)} × ${v.h - (v.h % 2)})`;
                continue;
            }
            const [w, h] = o.value.split('x').map(Number);
            o.disabled = w > max.w || h > max.h;
        }
    }

    size() {
        const v = this.els.size.value;
        if (v === 'view' || !v) return this.cb.viewSize();
        const [w, h] = v.split('x').map(Number);
        return { w, h };
    }

    busy() {
        return this.job?.state === 'rendering';
    }

    setStatus(text, cls = '') {
        this.els.status.textContent = text;
        this.els.status.className = `readout movie-status ${cls}`;
    }

    sync() {
        const busy = this.busy();
        this.els.go.disabled = busy;
        this.els.cancel.hidden = !busy;
        for (const k of ['frames', 'fps', 'axis', 'size']) this.els[k].disabled = busy;
    }

    readInt(el, [lo, hi], what) {
        const v = Number(el.value);
        if (!Number.isInteger(v) || v < lo || v > hi) {
            this.setStatus(`${what} must be a whole number from ${lo} to ${hi}.`, 'bad');
            el.focus();
            return null;
        }
        return v;
    }

    start() {
        if (this.busy()) return;
        const frames = this.readInt(this.els.frames, MOVIE_LIMITS.frames, 'Frames');
        if (frames === null) return;
        const fps = this.readInt(this.els.fps, MOVIE_LIMITS.fps, 'Frames per second');
        if (fps === null) return;
        const { w, h } = this.size();
        const scene = this.cb.scene(w, h);
        if (!scene) {
            this.setStatus('Nothing to film yet: wait for the 3-D view.', 'bad');
            return;
        }
        const conn = this.cb.conn;
        const id = conn.nextRequestId();
        const req = { scene, frames, fps, requestId: id };
        // Patient S–I: the daemon's default axis (0, 0, 1). The camera's view-up turns the
        // picture about the screen's vertical.
        if (this.els.axis.value === 'view-up') {
            const [x, y, z] = this.cb.viewUp();
            req.axis = { x, y, z };
        }
        if (!conn.send({ exportMovie: req })) {
            this.setStatus('Not connected: the movie can be made once the connection is back.', 'bad');
            return;
        }
        this.request = req;
        this.job = { id, frames, fps, state: 'rendering', framesDone: 0, maxDone: 0, at: performance.now(),
            width: scene.width, height: scene.height };
        this.els.bar.hidden = false;
        this.els.bar.value = 0;
        this.setStatus(`Rendering ${frames} frames at ${w - (w % 2)} × ${h - (h % 2)}…`, 'busy');
        this.watch();
        this.sync();
    }

    // A daemon that never answers (one without movies, or gone quiet) does not leave the button
    // disabled for ever.
    watch() {
        clearTimeout(this.timer);
        this.timer = setTimeout(() => {
            if (!this.busy()) return;
            this.cb.conn.send({ cancelMovie: { requestId: this.job.id } });
            this.fail(`No answer from the daemon for ${SILENCE_MS / 1000} s; it may not make movies. Try again.`);
        }, SILENCE_MS);
    }

    cancel() {
        if (!this.busy()) return;
        this.cb.conn.send({ cancelMovie: { requestId: this.job.id } });
        this.dropped.add(this.job.id);
        this.job.state = 'cancelled';
        clearTimeout(this.timer);
        this.els.bar.hidden = true;
        this.setStatus('Cancelled.');
        this.sync();
    }

    fail(text) {
        if (this.job) {
            this.job.state = 'failed';
            this.dropped.add(this.job.id);
        }
        clearTimeout(this.timer);
        this.els.bar.hidden = true;
        this.setStatus(text, 'bad');
        this.sync();
    }

    mine(requestId) {
        return this.busy() && String(requestId ?? '') === this.job.id;
    }

    progress(p) {
        if (!this.mine(p.requestId)) return;
        const done = Number(p.framesDone ?? 0);
        const frames = Number(p.frames ?? this.job.frames) || this.job.frames;
        this.job.framesDone = done;
        this.job.maxDone = Math.max(this.job.maxDone, done);
        this.job.frames = frames;
        this.els.bar.value = Math.min(1, done / frames);
        const secs = ((performance.now() - this.job.at) / 1000).toFixed(1);
        this.setStatus(done >= frames ? `All ${frames} frames rendered; encoding the MP4… (${secs} s)`
            : `Rendering frame ${done + 1} of ${frames}… (${secs} s)`, 'busy');
        this.watch();
    }

    // The SLM1 message: the file. Saved under the daemon's name for it.
    arrived({ header, data }) {
        if (!this.mine(header.requestId)) return;
        clearTimeout(this.timer);
        const bytes = data.length;
        const name = String(header.fileName || '').replace(/[^A-Za-z0-9._-]+/g, '_') || `${this.cb.fileStem()}-rotation.mp4`;
        this.job.state = 'done';
        this.els.bar.value = 1;
        this.last = { requestId: this.job.id, header, bytes, fileName: name, maxFramesDone: this.job.maxDone,
            barValue: this.els.bar.value };
        this.cb.download(new Blob([data], { type: 'video/mp4' }), name);
        const ms = Number(header.ms ?? 0);
        this.setStatus(`Saved ${name}: ${mib(bytes)}, ${header.frames} frames, ${header.width} × ${header.height}, ` +
            `${header.fps} fps (${(ms / 1000).toFixed(1)} s to make).`, 'ok');
        this.sync();
    }

    // An error that echoes our request id (a second movie, a bad scene, the daemon's limits).
    errorArrived(e) {
        const id = String(e.updateId ?? '');
        if (this.dropped.has(id)) return true;   // a cancelled movie's last word ("cancelled")
        if (!this.job || id !== this.job.id) return false;
        const advice = e.code === 'RESOURCE_EXHAUSTED' ? ' Wait for the movie being made to finish.' : '';
        this.fail(`The movie could not be made: ${e.message || e.code}${advice}`);
        return true;
    }

    // The connection dropped: the daemon's job went with the session.
    lost() {
        if (this.busy()) this.fail('The connection dropped while the movie was being made; export it again.');
    }

    hook() {
        return {
            last: this.last, request: this.request ?? null,
            job: this.job ? { ...this.job } : null, bar: { hidden: this.els.bar.hidden, value: this.els.bar.value },
            status: this.els.status.textContent,
        };
    }
}
