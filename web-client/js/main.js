// The viewer's entry point: the store (from the address's hash), the connection, and every part of
// the page, wired together: the callbacks each part takes, and the messages that concern several
// parts (hello, volume, error). docs/WEB_CLIENT.md says what each module owns. The daemon renders
// every pixel of the volume; the page shows its frames and draws overlays.

import { Connection } from './connection.js';
import { Controls } from './controls.js';
import { $, download } from './dom.js';
import { Exporter } from './export.js';
import { Frames } from './frames.js';
import { debug, installHook } from './hook.js';
import { Keys } from './keys.js';
import { Layout } from './layout.js';
import { Loader } from './loader.js';
import { Measurements, TOOLS } from './measure.js';
import { MeshDownload } from './mesh.js';
import { MovieExport } from './movie.js';
import { isCt } from './presets.js';
import { Probe } from './probe.js';
import { ReadingTools } from './reading.js';
import { Renderer } from './render.js';
import { ViewStore, decodeHash } from './state.js';
import { StatusBar, hideError, showError, toast } from './status.js';
import { PatientHeader, StudiesPanel } from './studies.js';
import { Volumes } from './volumes.js';

const store = new ViewStore(decodeHash(location.hash));
const { state } = store;
const params = new URLSearchParams(location.search);
const conn = new Connection(`${location.protocol === 'https:' ? 'wss' : 'ws'}://${location.host}/ws`, {
    token: params.get('token') ?? sessionStorage.getItem('surlens-token') ?? '',
});
const status = new StatusBar(conn, $('viewer'));

// ---- the panes and what they send ---------------------------------------------------------------

const layout = new Layout(store, {
    view3d: {
        getCamera: () => state.camera,
        setCamera: (cam) => controls.setCamera(cam),
        reset: () => controls.resetCamera(),
        pick: (x, y) => probe.pick(x, y),
        // The crosshair is marked in 3-D while slice panes show it (the 2 x 2 layout).
        crosshair: () => (state.layout === '2x2' && state.centre && store.info ? state.centre : null),
        overlay: (ctx, camera, dpr, font) => measureUi.drawIn3d(ctx, camera, dpr, font),
    },
    slice: {
        setCentre: (p) => reading.setCentre(p),
        windowLevel: (name, delta, start) => reading.windowLevelDrag(delta, start),
        scroll: (name, steps) => reading.scrollSlice(name, steps),
        hover: (name, p) => {
            probe.hover(name, p);
            measureUi.hover(name, p);
        },
        activate: (name) => reading.activate(name),
        pan: (name, deltaMm, start) => reading.panSlice(name, deltaMm, start),
        zoom: (name, factor, about) => reading.zoomSlice(name, factor, about),
        fit: (name) => reading.fitSlice(name),
        key: (name, key) => reading.applyWindowPreset(key),
        measure: (name, phase, p, at) => measureUi.pointer(name, phase, p, at),
        overlay: (name, ctx, plane, dpr, font) => measureUi.drawInSlice(name, ctx, plane, dpr, font),
    },
    renamed: (from, to) => {
        reading.paneRenamed(from, to);
        render.panesRenamed();
    },
    resized: () => movieUi.sizeOptions(),
});
const render = new Renderer(store, conn, layout, status, { sliceSent: (name) => probe.sliceSent(name) });
const reading = new ReadingTools(store, conn, layout, render);
const probe = new Probe(store, conn, layout, {
    scene: (w, h) => render.sceneOf(w, h, 'QUALITY_STILL'),
    setCentre: (p) => reading.setCentre(p),
    picked: (p) => measureUi.picked(p),
    measuring: () => Boolean(measureUi.tool),
});

// ---- the sidebar's tools ------------------------------------------------------------------------

const patient = new PatientHeader($('patient'), $('patient-toggle'), () => store.info);
const exporter = new Exporter(store, layout, render, patient);
// "Download surface": the daemon extracts the mesh (POST /api/v1/volumes/{id}/mesh).
const meshUi = new MeshDownload({
    form: $('mesh-form'), iso: $('mesh-iso'), useView: $('mesh-use-view'), hint: $('mesh-hint'),
    format: $('mesh-format'), smooth: $('mesh-smooth'), decimate: $('mesh-decimate'),
    largest: $('mesh-largest'), go: $('mesh-go'), cancel: $('mesh-cancel'), status: $('mesh-status'),
}, {
    token: () => conn.token,
    viewIso: () => state.iso,
    status: (text) => status.mesh(text),
    download,
});
// Length, angle and ellipse ROI (js/measure.js): points in patient space, drawn over the panes.
const measureUi = new Measurements({
    tools: Object.fromEntries(TOOLS.map((t) => [t.name, $(`tool-${t.name}`)])),
    hint: $('measure-hint'), list: $('measure-list'), clear: $('measure-clear'), exportButton: $('measure-export'),
}, {
    state,
    info: () => (store.info?.id === state.volumeId ? store.info : null),
    unit: () => (isCt(store.info) ? 'HU' : ''),
    conn,
    plane: (name) => layout.pane(name)?.plane ?? null,
    changed: (persist) => {
        if (persist) store.hashChanged();
        layout.paintSlices();
        layout.view3d.paint();
    },
    toast,
    download,
    fileStem: () => exporter.fileStem(),
    goTo: (p) => reading.setCentre(p),
});
// The rotation movie (js/movie.js): the daemon renders and encodes it, the page saves the file.
const movieUi = new MovieExport({
    form: $('movie-form'), frames: $('movie-frames'), fps: $('movie-fps'), axis: $('movie-axis'),
    size: $('movie-size'), go: $('movie-go'), cancel: $('movie-cancel'), bar: $('movie-bar'), status: $('movie-status'),
}, {
    conn,
    scene: (w, h) => (store.info && state.camera && store.info.id === state.volumeId
        ? render.sceneOf(w, h, 'QUALITY_STILL') : null),
    viewSize: () => ({ w: layout.view3d.canvas.width, h: layout.view3d.canvas.height }),
    viewUp: () => [...state.camera.viewUp],
    maxSize: () => ({ w: store.hello?.maxWidth || 4096, h: store.hello?.maxHeight || 4096 }),
    download,
    fileStem: () => exporter.fileStem(),
});
const controls = new Controls(store, { isoChanged: (v) => meshUi.followIso(v) });

// ---- volumes, their frames and loading ----------------------------------------------------------

const frames = new Frames(store, conn, render, {
    show: (v) => volumes.showFrame(v),
    loadAll: (v) => loader.loadAllFrames(v),
    loading: () => Boolean(loader.loading),
    pathOf: (id) => loader.pathOf(id),
});
const volumes = new Volumes(store, conn, render, frames, {
    leaving: () => reading.stopCine(),
    blank: () => {
        meshUi.setVolume(null);
        patient.show(null);
    },
    ready: () => {
        controls.volumeReady();
        reading.sync();
        meshUi.setVolume(store.info, state.iso);
        patient.show(store.info);
        measureUi.volumeReady();
    },
    frameShown: () => {
        meshUi.setVolume(store.info, state.iso);
        measureUi.frameChanged();
    },
    launching: () => loader.launching,
});
const loader = new Loader(store, conn, layout, render, volumes, params, { busyChanged: () => frames.sync() });
const studies = new StudiesPanel($('studies'), {
    conn,
    button: $('studies-button'),
    load: (request) => {
        studies.show(false);
        loader.openSeries(request);
    },
    onError: (title, message) => {
        showError(title, message);
        loader.launchFailed();
    },
});

// ---- messages -------------------------------------------------------------------------------------

conn.on('hello', ({ hello, reconnected }) => {
    store.hello = hello;
    debug.hellos += 1;
    status.connected(hello, reconnected);
    controls.presetPicker();
    // Nothing asked on the old connection will be answered; the daemon may have restarted.
    render.reset();
    void render.video.hello(hello);
    volumes.reset();
    measureUi.reset();
    hideError('connection');
    layout.resize();
    conn.send({ listVolumes: {} });
    if (reconnected) studies.reset();
    const launch = loader.takeLaunch();
    if (launch) studies.launch(launch.study, launch.series);
});
conn.on('volume', (v) => {
    // A load may end with the volume itself rather than a last progress message carrying it; the
    // details of a frame asked for (to show it, or ahead of time) are no load's answer.
    if (!frames.asked(v.id) && loader.loading && !volumes.awaited(v.id)) {
        loader.progressArrived({ fraction: 1, stage: 'done', volume: v });
    } else {
        volumes.volumeArrived(v);
    }
});
conn.on('error', (e) => {
    debug.errors.push(e);
    // An ellipse's statistics or the movie, by their request ids.
    if (measureUi.errorArrived(e) || movieUi.errorArrived(e)) return;
    // The studies panel's thumbnails (by request id), searches and series lists.
    if ((!loader.loading || Number(e.updateId ?? 0) !== 0) && studies.errorArrived(e)) return;
    render.errorArrived(e);
    const advice = status.adviceFor(e);
    if (loader.errorArrived(e) || volumes.errorArrived(e)) return;
    const code = e.code || 'ERROR';
    showError(`${code.replace(/_/g, ' ').toLowerCase()}:`, `${e.message || ''}${advice}`);
});
conn.on('protocolError', ({ message }) => showError('Protocol error.', message));
conn.on('disconnected', () => movieUi.lost());
conn.on('roiStats', (r) => measureUi.statsArrived(r));
conn.on('movieProgress', (p) => movieUi.progress(p));
conn.on('movie', (m) => movieUi.arrived(m));
conn.on('studyResults', (r) => studies.studiesArrived(r));
conn.on('seriesResults', (r) => studies.seriesArrived(r));
conn.on('thumbnail', (t) => studies.thumbnailArrived(t));
conn.on('seriesArrived', ({ volume }) => {
    const what = [volume?.modality, volume?.dicom?.seriesDescription].filter(Boolean).join(' ');
    toast(`New series received${what ? `: ${what}` : ''}`);
    studies.arrived(volume);
    conn.send({ listVolumes: {} });
});

// ---- start ------------------------------------------------------------------------------------

new Keys({ measure: measureUi, reading, controls, frames, layout, exporter });
installHook({
    store, conn, layout, render, reading, frames, controls, measure: measureUi, movie: movieUi, mesh: meshUi,
    exporter, patient, loader,
});
layout.applyPaneNames();
layout.apply();
controls.sync();
reading.sync();
conn.open();
