// Loading volumes: the Load form (a path under a data root, every frame of a 4-D file), a series
// from the studies panel or the launch link (retrieved from the PACS when needed, with previews
// of the images received so far), the progress bar, the chooser of a DICOM folder's other series,
// and where the Load form's volumes came from (for *Load all frames*).

import { $ } from './dom.js';
import { debug } from './hook.js';
import { mimeOf } from './render.js';
import { showError, toast } from './status.js';
import { frameIndex } from './volume_info.js';

const MAX_PATHS = 64;

function storedPaths() {
    try {
        const m = JSON.parse(sessionStorage.getItem('surlens-paths') ?? '[]');
        return new Map(Array.isArray(m) ? m.filter((e) => Array.isArray(e) && e.length === 2 &&
            typeof e[0] === 'string' && typeof e[1] === 'string') : []);
    } catch {
        return new Map();
    }
}

// The launch link (as OHIF's): ?StudyInstanceUID=…[&SeriesInstanceUID=…] opens that series, or the
// study's largest image series, retrieving it from the PACS when the daemon does not have it.
// `hashVolumeId`: the volume a view link in the same address names.
function launchLink(params, hashVolumeId) {
    if (!params.get('StudyInstanceUID')) return null;
    return { study: params.get('StudyInstanceUID').trim(), series: (params.get('SeriesInstanceUID') ?? '').trim(),
        started: false, pending: true, hashVolumeId };
}

export class Loader {
    // params: the page's URLSearchParams (the launch link); cb: {busyChanged(): a load began, or
    // failed}
    constructor(store, conn, layout, render, volumes, params, cb) {
        Object.assign(this, { store, conn, layout, render, volumes, cb });
        this.loading = null;         // the load under way: its request and how it was started
        this.loadSerial = 0;         // which load a preview being decoded belongs to
        this.previewShownFor = -1;   // the load whose preview the 3-D pane shows
        this.seriesFolder = null;    // {path, chosen: seriesUid or '' (the daemon's default)}
        // Where the volumes loaded with this page's Load form came from (the daemon does not say).
        this.loadedPaths = storedPaths();
        this.launch = launchLink(params, store.state.volumeId);
        $('load-form').addEventListener('submit', (e) => {
            e.preventDefault();
            const path = $('load-path').value.trim();
            if (!path) {
                showError('Nothing to load.', 'Type a file or DICOM folder path relative to a data root, e.g. mricron/ch2.nii.gz.');
                return;
            }
            $('series-chooser').hidden = true;
            // Every frame of a 4-D file (a 3-D file loads as without the flag): the frames are one
            // entry, played with the Frames control. The path is kept for "Load all frames".
            this.start({ path, frame: 0, allFrames: true }, { formPath: path });
        });
        $('series-close').addEventListener('click', () => { $('series-chooser').hidden = true; });
        conn.on('progress', (p) => this.progressArrived(p));
        conn.on('series', (list) => this.seriesArrived(list));
    }

    // Sends a load (a path, and for a DICOM folder of several series the chosen one's UID). `how`:
    // `formPath`, the path typed in the Load form; `keepViewOf`, the shown volume's id when the
    // load brings its other frames (its view stays).
    start(request, how = {}) {
        // A series retrieved from the PACS over a slow link shows the images received so far while
        // it arrives (previews at the 3-D pane's size, at most 1024 a side, aspect kept).
        if (request.studyUid) {
            const c = this.layout.view3d.canvas;
            const k = Math.min(1, 1024 / Math.max(c.width, c.height, 1));
            request = { ...request, previewWidth: Math.max(1, Math.round(c.width * k)),
                previewHeight: Math.max(1, Math.round(c.height * k)) };
        }
        this.loadSerial += 1;
        if (!this.conn.send({ loadVolume: request })) {
            showError('Not connected.', 'The daemon is unreachable; loading will work once the connection is back.');
            return;
        }
        this.loading = { ...request, ...how };
        debug.loadRequest = request;
        this.cb.busyChanged();
        $('load-progress').hidden = false;
        $('load-bar').value = 0;
        $('load-stage').textContent = 'starting';
    }

    // A series chosen in the studies panel (or by the launch link): a folder's chooser goes.
    openSeries(request) {
        $('series-chooser').hidden = true;
        this.start(request);
    }

    // The file of frame `v` of a 4-D file loaded alone, again with every frame (where the Load form
    // loaded it from).
    loadAllFrames(v) {
        const path = this.pathOf(v.id);
        if (!path) return;
        this.start({ path, frame: frameIndex(v), allFrames: true }, { keepViewOf: v.id });
    }

    pathOf(id) {
        return this.loadedPaths.get(id);
    }

    rememberPath(id, path) {
        this.loadedPaths.delete(id);
        this.loadedPaths.set(id, path);
        while (this.loadedPaths.size > MAX_PATHS) this.loadedPaths.delete(this.loadedPaths.keys().next().value);
        try {
            sessionStorage.setItem('surlens-paths', JSON.stringify([...this.loadedPaths]));
        } catch { /* storage off: the paths stay in this page */ }
    }

    progressArrived(p) {
        debug.progress.push({ fraction: p.fraction, stage: p.stage, volume: p.volume?.id ?? '',
            preview: Boolean(p.preview?.image) });
        if (p.preview?.image) void this.showPreview(p);
        const bar = $('load-bar');
        $('load-progress').hidden = false;
        bar.value = Math.min(1, Math.max(0, Number(p.fraction ?? 0)));
        $('load-stage').textContent = `${p.stage || 'loading'} ${Math.round(bar.value * 100)} %`;
        if (p.volume) this.loaded(p.volume);
    }

    // A load is done: its volume opens (with the view it had, for a copied view link of a launched
    // series and for a frame's file loaded again with all its frames).
    loaded(volume) {
        const done = this.loading;
        if (done) this.offerOtherSeries(done, volume);
        this.loading = null;
        if (done?.formPath) this.rememberPath(volume.id, done.formPath);
        setTimeout(() => { $('load-progress').hidden = true; }, 800);
        toast(`Loaded ${volume.name || volume.id}`);
        let keepView = false;
        if (this.launch?.pending) {
            this.launch.pending = false;
            // A copied view link of the launched series keeps its view (the hash names the volume).
            keepView = Boolean(this.launch.hashVolumeId) && this.launch.hashVolumeId === volume.id;
        }
        // The shown frame with its file's other frames now: the same view, now with Frames.
        if (done?.keepViewOf && done.keepViewOf === volume.id && volume.id === this.store.state.volumeId) keepView = true;
        if (!keepView) this.store.state.volumeId = '';   // so selecting it starts fresh
        this.volumes.select(volume.id, keepView);
        this.conn.send({ listVolumes: {} });
    }

    // Draws a load's preview in the 3-D pane unless that load is over (or another began) by the
    // time the image is decoded.
    async showPreview(p) {
        const serial = this.loadSerial;
        let bitmap;
        try {
            const bytes = Uint8Array.from(atob(p.preview.image), (ch) => ch.charCodeAt(0));
            bitmap = await createImageBitmap(new Blob([bytes], { type: mimeOf(bytes) || 'image/jpeg' }));
        } catch {
            return;
        }
        if (!this.loading || serial !== this.loadSerial) {
            bitmap.close();
            return;
        }
        const got = Number(p.imagesReceived ?? 0);
        const of = Number(p.imagesExpected ?? 0);
        debug.loadPreviews = (debug.loadPreviews ?? 0) + 1;
        this.previewShownFor = serial;
        this.layout.view3d.showPreview(bitmap, ['PREVIEW, not the study yet',
            of > 0 ? `${got} of ${of} images received` : `${got} images received`]);
    }

    // A load failed: the progress bar goes, and the view comes back in place of its preview. True
    // when a load was under way.
    errorArrived(e) {
        if (!this.loading) return false;
        const code = e.code || 'ERROR';
        const byUid = Boolean(this.loading.studyUid);
        this.loading = null;
        this.cb.busyChanged();
        $('load-progress').hidden = true;
        if (this.previewShownFor === this.loadSerial) {
            // The preview of a load that failed is no picture of anything: show the view again.
            this.previewShownFor = -1;
            this.render.redraw3d();
        }
        if (this.launch?.pending && byUid) {
            this.launch.pending = false;
            showError('Cannot open the study.', `${e.message || code}`);
            this.conn.send({ listVolumes: {} });
            return true;
        }
        showError('Loading failed.', `${e.message || code}`);
        return true;
    }

    // ---- the launch link --------------------------------------------------------------------------

    // Whether the launch link's series is still to be shown.
    get launching() {
        return Boolean(this.launch?.pending);
    }

    // The launch link's {study, series} the first time it is asked for; null after, or without one.
    takeLaunch() {
        if (!this.launch || this.launch.started) return null;
        this.launch.started = true;
        return this.launch;
    }

    // The launch link's study cannot be opened: show what there is instead.
    launchFailed() {
        if (!this.launch?.pending) return;
        this.launch.pending = false;
        this.conn.send({ listVolumes: {} });
    }

    // ---- a DICOM folder of several series: say so and offer each ------------------------------

    // A load that skipped other series (the daemon warns "skipped series ...") asks for the list.
    offerOtherSeries(request, volume) {
        if (!(volume.warnings ?? []).some((w) => /^skipped series/.test(w))) return;
        this.seriesFolder = { path: request.path, chosen: request.seriesUid ?? '' };
        this.conn.send({ listSeries: { path: request.path } });
    }

    seriesArrived(list) {
        if (!this.seriesFolder) return;
        const folder = this.seriesFolder;
        const chosen = folder.chosen || list.find((s) => s.preferred)?.seriesUid || '';
        $('series-head').textContent = `${folder.path} holds ${list.length} series; ` +
            `the ${folder.chosen ? 'chosen' : 'largest image'} series is open. Choose another:`;
        $('series-list').replaceChildren(...list.map((s) => {
            const li = document.createElement('li');
            li.append(this.seriesButton(folder, s, chosen));
            return li;
        }));
        $('series-chooser').hidden = false;
    }

    seriesButton(folder, s, chosen) {
        const b = document.createElement('button');
        b.type = 'button';
        b.dataset.uid = s.seriesUid;
        b.dataset.modality = s.modality ?? '';
        const name = document.createElement('span');
        name.className = 'name';
        name.textContent = s.description || '(no description)';
        const meta = document.createElement('span');
        meta.className = 'meta';
        const size = (s.dims ?? []).length === 3 ? `${s.dims.join(' × ')}` : '';
        const images = Number(s.images ?? 0);
        meta.textContent = [s.modality || '?', size, `${images} image${images === 1 ? '' : 's'}`]
            .filter(Boolean).join(' · ') + (s.seriesUid === chosen ? ' · open' : '');
        b.append(name, meta);
        b.setAttribute('aria-current', String(s.seriesUid === chosen));
        if (!s.loadable) {
            b.disabled = true;
            b.title = s.problem || 'cannot be loaded';
            meta.textContent += ` · not loadable: ${s.problem || 'unknown reason'}`;
        }
        b.addEventListener('click', () => {
            folder.chosen = s.seriesUid;
            this.start({ path: folder.path, seriesUid: s.seriesUid });
        });
        return b;
    }
}
