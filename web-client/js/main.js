// Wires the viewer together: the connection, the view state, the panes, the controls, the status
// line, the reading tools (CT window presets, typed W/L, invert, standard views, slice zoom and pan,
// cine, slabs; the frames of a 4-D volume; measurements in js/measure.js, the rotation movie in
// js/movie.js). The daemon renders every pixel of the volume; this page only shows frames and draws
// overlays (crosshair, editor, labels, orientation marker, image number, scale bar, measurements).

import {
    STANDARD_VIEWS, cloneCamera, defaultCamera, scale, add, standardView, volumeAxes, volumeBounds,
} from './camera.js';
import { Connection } from './connection.js';
import { Measurements, TOOLS } from './measure.js';
import { MeshDownload } from './mesh.js';
import { MovieExport } from './movie.js';
import {
    histogramPercentile, knownPreset, presetFunctions, presetShade, seedPoints, usePresets,
} from './presets.js';
import {
    MODES, ORIENTATIONS, SLAB_MM, SLAB_MODES, ZOOM_RANGE, decodeHash, defaultState, encodeHash, hexToRgb,
    rgbToHex, sceneMessage, sliceViewOf, toVec3,
} from './state.js';
import {
    SlicePane, TITLES, clampToBounds, footprintPolygon, scrollDirection, slicePlane, slicePosition,
    sliceRequest, sliceStep,
} from './slices.js';
import { StudiesPanel, patientHeader } from './studies.js';
import { TfEditor, fmt } from './tf_editor.js';
import { View3D } from './view3d.js';
import { CT_WINDOWS, windowByKey, windowPresetOf } from './windows.js';

const $ = (id) => document.getElementById(id);
const UPDATE_INTERVAL_MS = 16;     // at most one scene update per display frame
const MAX_BUFFERED = 256 * 1024;   // hold interactive updates while the socket is backed up
const OVERDUE_MS = 2000;           // an unanswered request older than this marks its pane stale
const PROJECTION = new Set(['BLEND_MODE_MIP', 'BLEND_MODE_MINIP', 'BLEND_MODE_AVERAGE']);

// ---- state ------------------------------------------------------------------------------------

const state = decodeHash(location.hash);
let hello = null;
let volumes = [];
let info = null;            // VolumeInfo of the shown volume, with its histogram
let pendingVolumeId = '';   // asked for with getVolume, not yet answered
let fetched = false;        // the shown volume's details arrived on this connection
let interacting = false;
let lastStill = null;       // {image, width, height, sequence} of the last still 3-D frame
const lastSeq = new Map();  // pane -> newest sequence drawn or being decoded
const frameTimes = [];      // arrival times of 3-D frames (fps)
const bitmaps = {};         // pane -> last decoded frame
const bitmapSeq = {};       // pane -> sequence of that frame
// What each request shows, by its updateId: the volume, and for slices the plane and the labels.
// A frame is drawn with the labels of the request it answers, and dropped when that request was
// for another volume, so no pane shows pixels its labels do not describe.
const answers = new Map();  // updateId -> {pane, volumeId, plane?, left: [lines], right: [lines]}
const waiting = {};         // pane -> {id: newest request sent, since: ms it has waited, 0 if none}
const debug = {
    frames: {}, counts: {}, stills: 0, errors: [], hellos: 0, lastSliceId: {}, lastSlice: {}, progress: [],
};

const params = new URLSearchParams(location.search);
const wsUrl = `${location.protocol === 'https:' ? 'wss' : 'ws'}://${location.host}/ws`;
const conn = new Connection(wsUrl, {
    token: params.get('token') ?? sessionStorage.getItem('surlens-token') ?? '',
});
// The launch link (as OHIF's): ?StudyInstanceUID=…[&SeriesInstanceUID=…] opens that series, or the
// study's largest image series, retrieving it from the PACS when the daemon does not have it.
const launch = params.get('StudyInstanceUID')
    ? { study: params.get('StudyInstanceUID').trim(), series: (params.get('SeriesInstanceUID') ?? '').trim(),
        started: false, pending: true, hashVolumeId: state.volumeId }
    : null;

// ---- panes ------------------------------------------------------------------------------------

const viewer = $('viewer');
const view3d = new View3D($('view3d'), {
    getCamera: () => state.camera,
    setCamera: (cam) => {
        if (!info) return;
        state.camera = cam;
        sceneChanged();
        if (state.panes.includes('oblique')) slicesChanged();
    },
    reset: () => resetCamera(),
    interaction: (active) => {
        interacting = active;
    },
    pick: (x, y) => sendPick(x, y),
    // The crosshair is marked in 3-D while slice panes show it (the 2 x 2 layout).
    crosshair: () => (state.layout === '2x2' && state.centre && info ? state.centre : null),
    overlay: (ctx, camera, dpr, font) => measureUi.drawIn3d(ctx, camera, dpr, font),
});

const slotEls = [...document.querySelectorAll('.pane-slice')];
const slicePanes = slotEls.map((el, slot) => {
    const select = el.querySelector('select.orientation');
    for (const o of ORIENTATIONS) select.add(new Option(TITLES[o], o));
    select.addEventListener('change', () => setOrientation(slot, select.value));
    return new SlicePane(el, state.panes[slot], {
        setCentre: (p) => {
            if (!info || !p) return;
            state.centre = clampToBounds(p, volumeBounds(info));
            slicesChanged();
        },
        windowLevel: (name, delta, start) => windowLevelDrag(delta, start),
        scroll: (name, steps) => scrollSlice(name, steps),
        hover: (name, p) => {
            hoverProbe(name, p);
            measureUi.hover(name, p);
        },
        activate: (name) => { activeSlice = name; },
        pan: (name, deltaMm, start) => panSlice(name, deltaMm, start),
        zoom: (name, factor, about) => zoomSlice(name, factor, about),
        fit: (name) => fitSlice(name),
        key: (name, key) => applyWindowPreset(key),
        measure: (name, phase, p, at) => measureUi.pointer(name, phase, p, at),
        overlay: (name, ctx, plane, dpr, font) => measureUi.drawInSlice(name, ctx, plane, dpr, font),
    });
});

// ---- picking: a click on the 3-D view moves the slice panes' crosshair there ----------------------

// The daemon marches the clicked pixel's ray of the frame on screen (renderer/pick.h): the first
// point where DVR reaches half opacity, the isosurface, the MIP maximum. One pick at a time; a
// newer click replaces one that waits.
let pickInFlight = null;   // {id, at}
let pickNext = null;       // {x, y}

function sendPick(x, y) {
    if (!info || !state.camera) return;
    pickNext = { x, y };
    if (pickInFlight && performance.now() - pickInFlight.at < 3000) return;
    if (!conn.connected) return;
    const c = $('view3d');
    const scene = sceneOf(c.width, c.height, 'QUALITY_STILL');
    // From the counter of update and slice ids: an error echoing it as its `updateId` is never
    // taken for the answer to a frame request (and the reverse).
    const id = conn.nextRequestId();
    const req = { scene, x: pickNext.x, y: pickNext.y, requestId: id };
    pickNext = null;
    if (conn.send({ pick: req })) {
        pickInFlight = { id, at: performance.now() };
        debug.pickRequest = req;
    }
}

function pickArrived(r) {
    if (!pickInFlight || String(r.requestId ?? '') !== pickInFlight.id) return;
    pickInFlight = null;
    debug.pick = r;
    if (r.volumeId === state.volumeId && info) {
        if (r.hit && r.point) {
            const p = [Number(r.point.x ?? 0), Number(r.point.y ?? 0), Number(r.point.z ?? 0)];
            state.centre = clampToBounds(p, volumeBounds(info));
            slicesChanged();
            view3d.paint();
            // Patient directions as a reader says them: R 21.4 · A 69.0 · S 50.7 mm.
            const dir = (v, neg, pos) => `${v < 0 ? neg : pos} ${fmt(Math.abs(v))}`;
            const lps = `${dir(p[0], 'R', 'L')} · ${dir(p[1], 'A', 'P')} · ${dir(p[2], 'I', 'S')} mm`;
            toast(r.inside ? `Picked ${lps} · value ${fmt(Number(r.value ?? 0))}` : `Picked ${lps}`);
            // With Length or Angle chosen, the picked point is the measurement's next point (its
            // own toast says which).
            measureUi.picked(p);
        } else {
            toast(measureUi.tool ? 'Nothing visible under the click: no point added' : 'Nothing visible under the click');
        }
    }
    if (pickNext) sendPick(pickNext.x, pickNext.y);
}

// ---- the label under the cursor ------------------------------------------------------------------

// Over a slice pane the daemon is asked which voxel lies under the cursor (a probe): its label in a
// label map, its value (HU for a CT) otherwise. One probe at a time, the newest position waits for
// the answer (latest wins).
let probeSeq = 0;
let probeInFlight = null;     // {id, pane}
let probeNext = null;         // {pane, point}
let probePane = '';           // the pane the cursor is over ('' when none)

function hoverProbe(name, point) {
    if (!point || !info) {
        if (probePane === name || !point) setProbeText(name, null);
        if (probePane === name) probePane = '';
        probeNext = null;
        return;
    }
    probePane = name;
    probeNext = { pane: name, point };
    sendProbe();
}

function sendProbe() {
    // An answer lost with a dropped connection does not block the next probe for long.
    if (probeInFlight && performance.now() - probeInFlight.at < 2000) return;
    if (!probeNext || !conn.connected) return;
    const { pane, point } = probeNext;
    probeNext = null;
    const id = String(++probeSeq);
    if (conn.send({ probe: { volumeId: state.volumeId, point: toVec3(point), requestId: id } })) {
        probeInFlight = { id, pane, at: performance.now() };
    }
}

function probeArrived(r) {
    if (!probeInFlight || String(r.requestId ?? '') !== probeInFlight.id) return;
    const { pane } = probeInFlight;
    probeInFlight = null;
    debug.probe = r;
    if (probePane === pane && r.volumeId === state.volumeId) setProbeText(pane, r);
    sendProbe();
}

// The slice under a still cursor moved (wheel, keys, crosshair): ask again for the same spot.
function reprobe() {
    const pane = slicePanes.find((p) => p.name === probePane);
    if (pane?.hoverAt && pane.plane) hoverProbe(pane.name, pane.toPatient(pane.hoverAt.x, pane.hoverAt.y));
}

// "■ Precentral_L · 1" (the table's colour, name and value), "background · 0", or nothing; a
// frame of a 4-D volume says which ("147.0 · frame 3/5": the pane may still show the previous one).
function setProbeText(name, r) {
    const pane = slicePanes.find((p) => p.name === name);
    const out = pane?.root.querySelector('.pane-probe');
    if (!out) return;
    out.replaceChildren();
    if (!r || !r.inside) return;
    const value = Number(r.value ?? 0);
    const frame = frameLabel(info) ? ` · ${frameLabel(info)}` : '';
    if (!info?.labelMap) {
        // The voxel's own value (nearest, not interpolated), in Hounsfield units for a CT.
        out.append(`${fmt(value)}${isCt(info) ? ' HU' : ''}${frame}`);
        out.title = `value ${fmt(value)} at voxel ${(r.voxel ?? []).join(', ')}`;
        return;
    }
    const entry = (info?.labels ?? []).find((l) => Number(l.value) === value);
    if (entry && value !== 0) {
        const sw = document.createElement('span');
        sw.className = 'swatch';
        sw.style.background = `rgb(${entry.r ?? 0}, ${entry.g ?? 0}, ${entry.b ?? 0})`;
        out.append(sw);
    }
    const text = r.labelled && r.label ? r.label : value === 0 ? 'background' : 'no name';
    out.append(`${text} · ${fmt(value)}${frame}`);
    out.title = `label ${fmt(value)}${r.label ? `: ${r.label}` : ''} at voxel ${(r.voxel ?? []).join(', ')}`;
}

function paneByName(name) {
    if (name === '3d') return view3d;
    return slicePanes.find((p) => p.name === name) ?? null;
}

function setOrientation(slot, orientation) {
    const other = state.panes.indexOf(orientation);
    if (other === slot) return;
    // Swap with the pane that shows it, so each orientation has one pane (frames name their pane).
    if (other >= 0) state.panes[other] = state.panes[slot];
    if (cine.timer && (cine.pane === state.panes[slot] || cine.pane === orientation)) stopCine();
    state.panes[slot] = orientation;
    applyPaneNames();
    slicesChanged(true);
    hashChanged();
}

function applyPaneNames() {
    slicePanes.forEach((pane, slot) => {
        if (pane.name !== state.panes[slot] || !pane.bitmap) pane.clear(info ? 'Loading…' : '');
        pane.name = state.panes[slot];
        slotEls[slot].querySelector('select.orientation').value = pane.name;
        slotEls[slot].setAttribute('aria-label', `${TITLES[pane.name]} slice`);
        lastSeq.delete(pane.name);
    });
}

function visible(name) {
    return state.layout === '2x2' || state.maximized === name;
}

function applyLayout() {
    viewer.classList.toggle('layout-2x2', state.layout === '2x2');
    viewer.classList.toggle('layout-1x1', state.layout === '1x1');
    const names = ['3d', ...state.panes];
    if (!names.includes(state.maximized)) state.maximized = '3d';
    document.querySelectorAll('.pane').forEach((el) => {
        const name = el.dataset.pane === '3d' ? '3d' : state.panes[Number(el.dataset.slot)];
        el.classList.toggle('shown', state.maximized === name);
        const btn = el.querySelector('.maximize');
        btn.textContent = state.layout === '1x1' ? '⤡' : '⤢';
        btn.setAttribute('aria-label', state.layout === '1x1' ? 'Back to the 2×2 layout' : 'Show this pane alone');
    });
    $('layout').firstChild.textContent = state.layout === '2x2' ? 'Layout 1×1 ' : 'Layout 2×2 ';
    resizeCanvases();
}

function toggleLayout(name) {
    if (state.layout === '2x2') {
        state.layout = '1x1';
        if (name) state.maximized = name;
    } else {
        state.layout = '2x2';
    }
    applyLayout();
    hashChanged();
}

document.querySelectorAll('.maximize').forEach((btn) => {
    btn.addEventListener('click', () => {
        toggleLayout(btn.dataset.pane === '3d' ? '3d' : state.panes[Number(btn.dataset.slot)]);
    });
});

// Canvas backing sizes follow their boxes (device pixels, within the daemon's limits).
function requestSize(canvas) {
    const r = canvas.getBoundingClientRect();
    const dpr = Math.min(window.devicePixelRatio || 1, 2);
    const maxW = hello?.maxWidth || 4096;
    const maxH = hello?.maxHeight || 4096;
    let w = Math.max(16, Math.round(r.width * dpr));
    let h = Math.max(16, Math.round(r.height * dpr));
    const k = Math.min(1, maxW / w, maxH / h);
    w = Math.max(16, Math.floor(w * k));
    h = Math.max(16, Math.floor(h * k));
    return { w, h };
}

function resizeCanvases() {
    let changed3d = false;
    let changedSlices = false;
    for (const canvas of document.querySelectorAll('.pane canvas')) {
        if (canvas.getBoundingClientRect().width === 0) continue;
        const { w, h } = requestSize(canvas);
        if (canvas.width !== w || canvas.height !== h) {
            canvas.width = w;
            canvas.height = h;
            if (canvas.id === 'view3d') changed3d = true;
            else changedSlices = true;
        }
    }
    view3d.paint();
    updatePlanes();
    slicePanes.forEach((p) => p.paint());
    movieUi.sizeOptions();
    if (changed3d) sceneChanged();
    // Resized panes, and panes that just became visible, need a slice.
    slicesChanged(changedSlices);
}

let resizeTimer = null;
new ResizeObserver(() => {
    clearTimeout(resizeTimer);
    resizeTimer = setTimeout(resizeCanvases, 120);
}).observe(viewer);

// ---- sending --------------------------------------------------------------------------------

let sceneTimer = null;
let sceneDirty = false;
let lastSceneSent = 0;

function sceneChanged() {
    sceneDirty = true;
    hashChanged();
    if (!sceneTimer) {
        const wait = Math.max(0, UPDATE_INTERVAL_MS - (performance.now() - lastSceneSent));
        sceneTimer = setTimeout(flushScene, wait);
    }
}

// The 3-D view's scene for the shown volume. The frames of a 4-D study share one transfer
// function: the histogram and fitted presets of the group's first frame (viewBase), its preset's
// points sent as explicit points, so every frame is classified alike.
function sceneOf(width, height, quality) {
    const grouped = Boolean(info?.frameGroup) && !state.points;
    return sceneMessage(state, info, viewHist(), width, height, quality,
        grouped ? presetFunctions(state.preset) : null);
}

function flushScene() {
    sceneTimer = null;
    if (!sceneDirty || !info || !state.camera || !conn.connected || !visible('3d')) return;
    if (conn.buffered > MAX_BUFFERED) {
        sceneTimer = setTimeout(flushScene, UPDATE_INTERVAL_MS);
        return;
    }
    sceneDirty = false;
    lastSceneSent = performance.now();
    const c = $('view3d');
    const scene = sceneOf(c.width, c.height, 'QUALITY_INTERACTIVE');
    const id = conn.sendUpdate(scene);
    if (id) {
        // The camera goes with the request: the orientation marker turns with the frame shown.
        noteRequest('3d', id, { volumeId: scene.volumeId, left: [sceneLabel()], right: [], camera: cloneCamera(state.camera) });
        debug.lastUpdateId = id;
        debug.lastScene = scene;
        debug.updatesSent = (debug.updatesSent ?? 0) + 1;
    }
}

let slicesTimer = null;
const sentSlices = new Map();   // pane -> JSON of the last request sent

function slicesChanged(force = false) {
    if (force) sentSlices.clear();
    hashChanged();
    if (state.layout === '2x2') view3d.paint();   // the crosshair's mark in 3-D
    if (!slicesTimer) slicesTimer = setTimeout(flushSlices, UPDATE_INTERVAL_MS);
}

// The slab every slice pane projects, or null for thin slices (a label map has none: the daemon
// draws it by label).
function slab() {
    if (!state.slab?.mode || info?.labelMap) return null;
    return { mode: state.slab.mode, thickness: state.slab.thickness };
}

// "MIP slab 10 mm"
function slabLabel(sl) {
    const name = SLAB_MODES.find((m) => m.value === sl.mode)?.label ?? 'Slab';
    return `${name} slab ${Number(sl.thickness.toFixed(1))} mm`;
}

function windowLevel() {
    // A label map's slices are drawn by label: window/level means nothing there.
    if (info?.labelMap) return null;
    return state.window !== null ? { window: state.window, level: state.level } : null;
}

function updatePlanes() {
    if (!info || !state.centre) return;
    for (const pane of slicePanes) {
        const c = pane.canvas;
        pane.plane = slicePlane(pane.name, info, state.centre, state.camera, c.width, c.height,
            sliceViewOf(state, pane.name));
        pane.crosshair = state.centre;
    }
}

function sliceLabel(name, p) {
    const v = name === 'axial' ? p[2] : name === 'coronal' ? p[1] : p[0];
    const l = name === 'axial' ? (v >= 0 ? 'S' : 'I') : name === 'coronal' ? (v >= 0 ? 'P' : 'A') : (v >= 0 ? 'L' : 'R');
    return `${l} ${Math.abs(v).toFixed(1)} mm`;
}

// The 3-D pane's label: what the frame shows (mode, and the preset or the iso-value; the frame of
// a 4-D volume).
function sceneLabel() {
    const mode = MODES.find((m) => m.value === state.mode)?.label ?? '';
    const frame = frameLabel(info) ? ` · ${frameLabel(info)}` : '';
    if (state.mode === 'BLEND_MODE_ISO') return `${mode} ${fmt(state.iso)}${frame}`;
    if (info?.labelMap) return `${mode} · labels${frame}`;
    return `${mode} · ${state.preset}${state.points ? ' (edited)' : ''}${frame}`;
}

// A request went out: remember what its frame will show; the pane waits for it from now on.
function noteRequest(pane, id, what) {
    const now = performance.now();
    answers.set(id, { ...what, pane, at: now });
    const w = waiting[pane] ?? (waiting[pane] = { id: '', since: 0 });
    w.id = id;
    if (!w.since) w.since = now;
}

// A frame answers request `id` of `pane`: older requests of the pane are answered or superseded.
function noteAnswer(pane, id) {
    const w = waiting[pane];
    if (w) w.since = BigInt(id) >= BigInt(w.id || '0') ? 0 : performance.now();
    for (const [k, a] of answers) {
        if (a.pane === pane && BigInt(k) < BigInt(id)) answers.delete(k);
    }
}

function flushSlices() {
    slicesTimer = null;
    if (!info || !state.centre || !conn.connected) return;
    updatePlanes();
    for (const pane of slicePanes) {
        pane.paint();
        if (!visible(pane.name) || !pane.plane) continue;
        const c = pane.canvas;
        const req = sliceRequest(pane.name, pane.plane, state.volumeId, windowLevel(), c.width, c.height, slab());
        const text = JSON.stringify(req);
        if (sentSlices.get(pane.name) === text) continue;
        const id = conn.sendSlice(req);
        if (id) {
            sentSlices.set(pane.name, text);
            const wl = windowLevel();
            const preset = wl && isCt(info) ? windowPresetOf(wl.window, wl.level) : null;
            const slabLine = slab() ? [slabLabel(slab())] : [];
            const frameLine = frameLabel(info) ? [frameLabel(info)] : [];
            noteRequest(pane.name, id, {
                volumeId: req.volumeId, plane: pane.plane, index: slicePosition(info, pane.plane),
                left: [...frameLine, ...slabLine, ...(pane.name === 'oblique' ? [] : [sliceLabel(pane.name, state.centre)])],
                right: wl ? [`W ${wlText(wl.window)}  L ${wlText(wl.level)}${preset ? ` · ${preset.label}` : ''}`]
                    : info?.labelMap ? ['labels'] : [],
            });
            debug.slicesSent = (debug.slicesSent ?? 0) + 1;
            debug.lastSliceId[pane.name] = id;
            debug.lastSlice[pane.name] = req;
            if (pane.name === probePane) reprobe();
        }
    }
}

// ---- volumes ----------------------------------------------------------------------------------

function describe(v) {
    const d = (v.dims ?? []).map(Number);
    const s = v.spacing ?? {};
    const sp = [s.x, s.y, s.z].map((x) => Number(x ?? 0).toFixed(2)).join(' × ');
    return `${d.join(' × ')} · ${sp} mm${v.modality ? ` · ${v.modality}` : ''}`;
}

// ---- 4-D volumes: the frames of a file ----------------------------------------------------------

// The frames of a 4-D file loaded together (loadVolume with allFrames) are volumes of their own
// that share `frameGroup` (the id of their frame 0; docs/PROTOCOL.md). The page lists them as one
// entry and shows one frame at a time; the frames are one study, so they share one view (camera,
// transfer function, W/L, crosshair, measurements...: the view memory is keyed by the group).
const int = (x) => (x === undefined || x === null || x === '' ? 0 : Number(x));
const frameIndex = (v) => int(v?.frame);                 // which frame of its file (0-based)
const frameCount = (v) => Math.max(1, int(v?.frames));   // how many frames its file holds

// "frame 3/5" for a volume of a 4-D file, '' for a 3-D one.
function frameLabel(v) {
    return v && frameCount(v) > 1 ? `frame ${frameIndex(v) + 1}/${frameCount(v)}` : '';
}

// The file's name without the daemon's " frame N" (the name of the frames after the first).
function baseName(v) {
    return (v?.name || v?.id || '').replace(/ frame \d+$/, '');
}

// The listed volumes of a group in frame order (the shown one too, before the list knows it).
function groupMembers(group) {
    const list = volumes.filter((v) => v.frameGroup === group);
    if (info?.frameGroup === group && !list.some((v) => v.id === info.id)) list.push(info);
    return list.sort((a, b) => frameIndex(a) - frameIndex(b));
}

// The group of the shown volume: its frames and the shown one's place among them; null for a
// volume loaded alone.
function shownGroup() {
    if (!info?.frameGroup) return null;
    const members = groupMembers(info.frameGroup);
    return { group: info.frameGroup, members, index: members.findIndex((v) => v.id === info.id) };
}

// What a volume's view is remembered under: its group for a frame of one, else its id (frame 0's
// id is the group's, so a load answered with frame 0 finds the group's view before the list does).
function viewKey(id) {
    const v = info?.id === id ? info : volumes.find((x) => x.id === id);
    return v?.frameGroup || id;
}

// The volume that shows frame `frame` of the group `id` belongs to (`id` itself when it has no
// group, no frame is asked for, or the group has no such frame).
function frameMember(id, frame) {
    const v = info?.id === id ? info : volumes.find((x) => x.id === id);
    if (!v?.frameGroup || !Number.isInteger(frame)) return id;
    return groupMembers(v.frameGroup).find((m) => frameIndex(m) === frame)?.id ?? id;
}

// The getVolume answers of the frames of groups (histogram, presets) met on this connection, so
// switching frames needs no round trip once a frame has been shown.
const frameInfos = new Map();   // volume id -> VolumeInfo
const framesAsked = new Set();  // frame ids asked for with getVolume, not answered yet
let pendingFrameId = '';        // the frame to show as soon as its details arrive
let groupBase = null;           // {group, info}: the group's frame 0, whose histogram and fitted
                                // presets the view of every frame of the group uses
let openAfterBase = null;       // {id, baseId}: a frame to open once its group's frame 0 arrives

function askVolume(id) {
    if (framesAsked.has(id)) return;
    if (conn.send({ getVolume: { id } })) framesAsked.add(id);
}

// The volume whose histogram and fitted presets the view uses: the group's frame 0 for a frame of
// a 4-D study (every frame then has the same transfer function and defaults), else the volume.
function viewBase() {
    return groupBase && info?.frameGroup === groupBase.group ? groupBase.info : info;
}
function viewHist() {
    return viewBase()?.histogram;
}

// The id of the group's frame 0 (its id is the group's), or the first frame listed when the list
// shows the group without it.
function baseIdOf(v) {
    const g = v.frameGroup;
    const listed = volumes.filter((x) => x.frameGroup === g);
    if (v.id === g || listed.length === 0 || listed.some((x) => x.id === g)) return g;
    return groupMembers(g)[0].id;
}

// Shows frame `pos` (its place in the group, taken round the loop) of the shown group. The view
// stays as it is: no pane is blanked, each keeps its frame until the new frame's own arrives.
function showFrameAt(pos) {
    const g = shownGroup();
    if (!g || g.members.length === 0) return;
    const n = g.members.length;
    const target = g.members[((pos % n) + n) % n];
    if (target.id === state.volumeId) {
        pendingFrameId = '';
        syncFrames();
        return;
    }
    const known = frameInfos.get(target.id);
    if (known) {
        pendingFrameId = '';
        switchFrame(known);
        return;
    }
    pendingFrameId = target.id;
    askVolume(target.id);
    syncFrames();
}

function stepFrame(delta) {
    const g = shownGroup();
    if (!g) {
        toast(info && frameCount(info) > 1 ? 'This frame was loaded alone: load its file again to get all its frames.'
            : 'This volume has one frame: frames need a 4-D file.');
        return;
    }
    const from = pendingFrameId ? g.members.findIndex((v) => v.id === pendingFrameId) : g.index;
    showFrameAt(from + delta);
}

// Another frame of the shown group, its details at hand: the same view, on that frame's voxels.
function switchFrame(v) {
    info = v;
    state.volumeId = v.id;
    state.frame = frameIndex(v);
    fetched = true;
    lastStill = null;   // "3-D frame only" saves a still of the frame shown, not of the previous one
    $('volume-title').textContent = volumeTitle(info);
    meshUi.setVolume(info, state.iso);
    renderVolumeList();
    syncFrames();
    measureUi.frameChanged();
    sceneChanged();
    slicesChanged(true);
    // The next frame's details before they are needed (play and the step buttons go that way).
    const g = shownGroup();
    const next = g && g.members.length > 1 ? g.members[(g.index + 1) % g.members.length] : null;
    if (next && !frameInfos.has(next.id)) askVolume(next.id);
}

// Play: the frames in a loop at the set rate. A step waits until the 3-D frame and the slice panes
// of the frame shown have arrived (or are overdue), so a slow daemon slows the loop rather than
// piling up requests.
const play = { timer: null, fps: 5, steps: 0, at: 0 };
function playRate() {
    const v = Math.round(Number($('frames-fps').value));
    return Number.isFinite(v) && v > 0 ? Math.min(30, Math.max(1, v)) : 5;
}
function startPlay() {
    const g = shownGroup();
    if (!g) {
        stepFrame(0);   // says why there is nothing to play
        return;
    }
    if (g.members.length < 2) {
        toast('Only one frame of this file is loaded: there is nothing to play.');
        return;
    }
    stopPlay();
    play.fps = playRate();
    play.steps = 0;
    play.at = performance.now();
    play.timer = setInterval(playStep, 1000 / play.fps);
    syncFrames();
}
function stopPlay() {
    if (!play.timer) return;
    clearInterval(play.timer);
    play.timer = null;
    syncFrames();
}
function togglePlay() {
    if (play.timer) stopPlay();
    else startPlay();
}
function frameOnScreen() {
    if (pendingFrameId || sceneTimer !== null || slicesTimer !== null || (sceneDirty && visible('3d'))) return false;
    const now = performance.now();
    for (const name of ['3d', ...state.panes]) {
        if (!visible(name)) continue;
        const w = waiting[name];
        // Its frame is on its way (an overdue one holds the loop no longer than it holds cine).
        if (w?.since) {
            if (now - w.since < OVERDUE_MS) return false;
            continue;
        }
        // Answered but not drawn yet (decoding), or refused: a refusal holds it for OVERDUE_MS.
        if (paneByName(name)?.shown?.volumeId !== state.volumeId && now - play.at < OVERDUE_MS) return false;
    }
    return true;
}
function playStep() {
    const g = shownGroup();
    if (!g || g.members.length < 2) {
        stopPlay();
        return;
    }
    if (!conn.connected || !frameOnScreen()) return;
    play.steps += 1;
    play.at = performance.now();
    showFrameAt(g.index + 1);
}

// The Frames control: a slider, the step buttons, Play/Pause and the rate for a grouped 4-D volume;
// for a frame of a 4-D file loaded alone, what it is and how to get the others.
function syncFrames() {
    const g = shownGroup();
    $('frames').hidden = !g;
    if (g) {
        const n = g.members.length;
        const shown = g.members[g.index] ?? info;
        const aim = pendingFrameId ? g.members.findIndex((v) => v.id === pendingFrameId) : g.index;
        const slider = $('frames-slider');
        slider.max = String(Math.max(1, n));
        if (document.activeElement !== slider || !pendingFrameId) slider.value = String(aim + 1);
        slider.setAttribute('aria-valuetext', `frame ${frameIndex(shown) + 1} of ${frameCount(shown)}`);
        $('frames-out').textContent = `frame ${frameIndex(shown) + 1} / ${frameCount(shown)}`;
        $('frames-note').textContent = n < frameCount(shown)
            ? `${n} of the file's ${frameCount(shown)} frames are loaded.` : '';
        $('frames-note').hidden = n >= frameCount(shown);
        for (const id of ['frames-prev', 'frames-next', 'frames-play', 'frames-slider']) $(id).disabled = n < 2;
        const playing = Boolean(play.timer);
        $('frames-play').setAttribute('aria-pressed', String(playing));
        $('frames-play').firstChild.textContent = playing ? 'Pause ' : 'Play ';
    }
    const alone = !g && info && frameCount(info) > 1 ? info : null;
    $('frames-alone').hidden = !alone;
    if (alone) {
        const path = loadedPaths.get(alone.id);
        $('frames-alone-text').textContent = `This volume holds frame ${frameIndex(alone) + 1} of the ` +
            `${frameCount(alone)} in its file, loaded alone. ` + (path
            ? `Load all frames loads ${path} again with every frame, to play them.`
            : 'The page does not know where the file is: load it again with Load above (which loads every frame) to play its frames.');
        $('frames-load-all').hidden = !path;
        $('frames-load-all').disabled = Boolean(loading);
    }
}

$('frames-slider').addEventListener('input', (e) => showFrameAt(Number(e.target.value) - 1));
$('frames-prev').addEventListener('click', () => stepFrame(-1));
$('frames-next').addEventListener('click', () => stepFrame(1));
$('frames-play').addEventListener('click', () => togglePlay());
$('frames-fps').addEventListener('change', () => {
    $('frames-fps').value = String(playRate());
    if (play.timer) startPlay();
});
$('frames-load-all').addEventListener('click', () => {
    const path = info ? loadedPaths.get(info.id) : '';
    if (!path) return;
    startLoad({ path, frame: frameIndex(info), allFrames: true }, { keepViewOf: info.id });
});

// Where the volumes loaded with this page's Load form came from (the daemon does not say), for
// "Load all frames" on a frame of a 4-D file that was loaded alone.
const MAX_PATHS = 64;
const loadedPaths = (() => {
    try {
        const m = JSON.parse(sessionStorage.getItem('surlens-paths') ?? '[]');
        return new Map(Array.isArray(m) ? m.filter((e) => Array.isArray(e) && e.length === 2 &&
            typeof e[0] === 'string' && typeof e[1] === 'string') : []);
    } catch {
        return new Map();
    }
})();
function rememberPath(id, path) {
    loadedPaths.delete(id);
    loadedPaths.set(id, path);
    while (loadedPaths.size > MAX_PATHS) loadedPaths.delete(loadedPaths.keys().next().value);
    try {
        sessionStorage.setItem('surlens-paths', JSON.stringify([...loadedPaths]));
    } catch { /* storage off: the paths stay in this page */ }
}

// "beating.nii · frame 3/5 — 24 × 24 × 24 · ..." for a frame of a group, else name and size.
function volumeTitle(v) {
    if (v.frameGroup) return `${baseName(v)} · ${frameLabel(v)} — ${describe(v)}`;
    return `${v.name || v.id} — ${describe(v)}`;
}

function renderVolumeList() {
    const ul = $('volume-list');
    ul.replaceChildren();
    if (volumes.length === 0) {
        const li = document.createElement('li');
        li.className = 'empty';
        li.textContent = 'No volume loaded. Load one by its path under a data root.';
        ul.append(li);
        return;
    }
    // One entry per volume, and one per group of frames (listed where its first frame is).
    const groupsDone = new Set();
    for (const v of volumes) {
        if (v.frameGroup && groupsDone.has(v.frameGroup)) continue;
        const members = v.frameGroup ? groupMembers(v.frameGroup) : [v];
        if (v.frameGroup) groupsDone.add(v.frameGroup);
        const first = members[0];
        const li = document.createElement('li');
        const b = document.createElement('button');
        b.type = 'button';
        b.setAttribute('role', 'option');
        const selected = v.frameGroup ? info?.frameGroup === v.frameGroup || members.some((m) => m.id === state.volumeId)
            : v.id === state.volumeId;
        b.setAttribute('aria-selected', String(selected));
        b.dataset.id = first.id;
        const name = document.createElement('span');
        name.className = 'name';
        const meta = document.createElement('span');
        meta.className = 'meta';
        if (v.frameGroup) {
            b.dataset.group = v.frameGroup;
            const of = frameCount(first);
            name.textContent = `${baseName(first)} · ${members.length < of ? `${members.length} of ${of}` : members.length} frames`;
            meta.textContent = describe(first);
            b.title = `${baseName(first)}: ${members.length} frames of a 4-D file, played with Frames below`;
        } else {
            name.textContent = v.name || v.id;
            meta.textContent = describe(v);
            b.title = v.description || v.name || v.id;
        }
        b.append(name, meta);
        b.addEventListener('click', () => {
            // The study shown already: its frames are the Frames control's.
            if (v.frameGroup && info?.frameGroup === v.frameGroup) return;
            selectVolume(first.id, false);
        });
        li.append(b);
        ul.append(li);
    }
}

// The parts of the view that belong to one volume (or one group of frames): kept for each seen in
// this browser session (sessionStorage), so switching back brings back its view.
const VIEW_KEYS = ['camera', 'mode', 'preset', 'points', 'shift', 'shade', 'iso', 'highlight', 'crop',
    'clip', 'centre', 'window', 'level', 'tfByFamily', 'invert', 'sliceViews', 'slab', 'measurements', 'frame'];
const MAX_REMEMBERED = 32;
const viewMemory = (() => {
    try {
        const m = JSON.parse(sessionStorage.getItem('surlens-views') ?? '[]');
        return new Map(Array.isArray(m) ? m.filter((e) => Array.isArray(e) && typeof e[0] === 'string') : []);
    } catch {
        return new Map();
    }
})();

function rememberView() {
    if (!state.volumeId || info?.id !== state.volumeId || !state.camera) return;
    const v = {};
    for (const k of VIEW_KEYS) v[k] = structuredClone(state[k]);
    const key = viewKey(state.volumeId);
    viewMemory.delete(key);
    viewMemory.set(key, v);
    while (viewMemory.size > MAX_REMEMBERED) viewMemory.delete(viewMemory.keys().next().value);
    try {
        sessionStorage.setItem('surlens-views', JSON.stringify([...viewMemory]));
    } catch { /* storage full or off: the memory stays in this page */ }
}

function selectVolume(id, keepView) {
    // The frames of one group are one view: going from one to another is no switch.
    const switching = viewKey(id) !== viewKey(state.volumeId);
    if (switching) rememberView();
    if (switching) {
        stopCine();
        stopPlay();
    }
    if (!keepView && switching) {
        // A volume seen before gets its view back; a new one starts from its own defaults. The
        // layout, the panes and the blend mode stay.
        const fresh = defaultState();
        Object.assign(state, {
            camera: null, points: null, centre: null, window: null, level: null, iso: null,
            shift: 0, shade: null, crop: fresh.crop, clip: fresh.clip,
            highlight: { ...fresh.highlight, colour: state.highlight.colour },
            preset: '', tfByFamily: {}, invert: false, sliceViews: {},
            slab: { mode: '', thickness: state.slab.thickness }, measurements: [], frame: null,
        });
        const saved = viewMemory.get(viewKey(id));
        if (saved) for (const k of VIEW_KEYS) if (saved[k] !== undefined) state[k] = structuredClone(saved[k]);
        lastStill = null;
    }
    // A group opens at the view's frame (remembered, or the link's), else at the frame asked for.
    id = frameMember(id, state.frame);
    pendingFrameId = '';
    if (info?.id !== id) {
        // Until the new volume's frames come, no pane may show the old one's pixels.
        info = null;
        lastStill = null;
        meshUi.setVolume(null);
        const name = baseName(volumes.find((v) => v.id === id)) || 'the volume';
        $('volume-title').textContent = `Loading ${name}…`;
        showPatient(null);
        clearPanes(`Loading ${name}…`);
        syncFrames();
    }
    state.volumeId = id;
    pendingVolumeId = id;
    renderVolumeList();
    conn.send({ getVolume: { id } });
}

// Blanks every pane with a notice, dropping its frame and what it waited for.
function clearPanes(notice) {
    for (const name of Object.keys(bitmaps)) {
        delete bitmaps[name];
        delete bitmapSeq[name];
    }
    for (const k of Object.keys(waiting)) delete waiting[k];
    answers.clear();
    view3d.clear(notice);
    slicePanes.forEach((p) => p.clear(notice));
    setBadge('loading');
}

function volumeArrived(v) {
    v.histogram = v.histogram ?? { lo: v.valueRange?.[0] ?? 0, hi: v.valueRange?.[1] ?? 1, counts: [] };
    framesAsked.delete(v.id);
    if (v.frameGroup) frameInfos.set(v.id, v);
    // A frame of the shown group, asked for to be shown: the same view goes on with it.
    if (v.id === pendingFrameId) {
        pendingFrameId = '';
        if (info && v.frameGroup && info.frameGroup === v.frameGroup && !pendingVolumeId) switchFrame(v);
        return;
    }
    // The group's frame 0, which a frame to be opened waited for.
    if (openAfterBase && v.id === openAfterBase.baseId) {
        const next = frameInfos.get(openAfterBase.id);
        openAfterBase = null;
        if (!next || (next.id !== pendingVolumeId && next.id !== state.volumeId)) return;
        v = next;
    }
    if (v.id !== pendingVolumeId && v.id !== state.volumeId) return;   // a frame fetched ahead
    if (v.frameGroup) {
        // Every frame of a group is seen through its frame 0's histogram and fitted presets.
        const baseId = baseIdOf(v);
        const base = frameInfos.get(baseId);
        if (!base) {
            openAfterBase = { id: v.id, baseId };
            askVolume(baseId);
            return;
        }
        groupBase = { group: v.frameGroup, info: base };
    } else {
        groupBase = null;
    }
    pendingVolumeId = '';
    fetched = true;
    info = v;
    const baseInfo = viewBase();
    usePresets(baseInfo);
    const b = volumeBounds(info);
    const hist = baseInfo.histogram;
    const lo = Number(hist.lo ?? 0);
    const hi = Number(hist.hi ?? 1);
    if (!state.camera) state.camera = defaultCamera(info);
    if (!state.centre) state.centre = b.centre;
    state.centre = clampToBounds(state.centre, b);
    state.frame = frameCount(info) > 1 ? frameIndex(info) : null;
    if (state.window === null) {
        const p1 = histogramPercentile(hist, 0.01);
        const p99 = histogramPercentile(hist, 0.99);
        state.window = Math.max(p99 - p1, 1e-6);
        state.level = (p1 + p99) / 2;
    }
    if (state.iso === null) state.iso = histogramPercentile(hist, 0.5);
    if (!state.highlight.on && state.highlight.lo === state.highlight.hi) {
        state.highlight.lo = histogramPercentile(hist, 0.7);
        state.highlight.hi = histogramPercentile(hist, 0.9);
    }
    if (!state.preset || !(hello?.presets ?? []).includes(state.preset)) state.preset = defaultPreset(info, state.mode);
    presetPicker();
    $('volume-title').textContent = volumeTitle(info);
    showPatient(info);
    for (const w of info.warnings ?? []) toast(`${info.name}: ${w}`);
    setRange('iso', lo, hi, state.iso);
    setRange('hl-lo', lo, hi, state.highlight.lo);
    setRange('hl-hi', lo, hi, state.highlight.hi);
    meshUi.setVolume(info, state.iso);
    editor.setHistogram(hist);
    cropLegend();
    syncControls();
    renderVolumeList();
    syncFrames();
    measureUi.volumeReady();
    sceneChanged();
    slicesChanged(true);
}

// A CT as the daemon judges it (renderer DefaultPreset: by modality, or without one by values
// down to Hounsfield air): its default preset is a CT preset.
function isCt(v) {
    return /^CT-/.test(v?.defaultPreset ?? '');
}

// The daemon's own choice for this volume (VolumeInfo.defaultPreset; defaultProjectionPreset for
// MIP, MinIP and average), where the daemon lists that preset.
function defaultPreset(v, mode = 'BLEND_MODE_DVR') {
    const list = hello?.presets ?? [];
    const want = PROJECTION.has(mode) ? v?.defaultProjectionPreset : v?.defaultPreset;
    return want && list.includes(want) ? want : (list[0] ?? want ?? '');
}

// The preset picker, grouped by the modality each preset is made for; the group that fits the
// shown volume comes first, the others say what they are for. (A CT preset's fixed Hounsfield
// thresholds on MR data give a solid box; MR presets are fitted to the volume's histogram.)
function presetPicker() {
    const select = $('preset');
    const list = hello?.presets ?? [];
    const ct = isCt(info);
    const kind = (p) => (/^CT-/.test(p) ? 'CT' : /^MR-/.test(p) ? 'MR' : 'other');
    const fits = (p) => kind(p) === 'other' || (kind(p) === 'CT') === ct;
    const groups = [
        { label: `Fit this ${ct ? 'CT' : 'volume'}`, items: list.filter(fits), fit: true },
        { label: ct ? 'For MR volumes' : 'For CT volumes (Hounsfield units)', items: list.filter((p) => !fits(p)), fit: false },
    ];
    const dflt = info ? defaultPreset(info, state.mode) : '';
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

$('load-form').addEventListener('submit', (e) => {
    e.preventDefault();
    const path = $('load-path').value.trim();
    if (!path) {
        showError('Nothing to load.', 'Type a file or DICOM folder path relative to a data root, e.g. mricron/ch2.nii.gz.');
        return;
    }
    $('series-chooser').hidden = true;
    // Every frame of a 4-D file (a 3-D file loads as without the flag): the frames are one entry,
    // played with the Frames control. The path is kept for "Load all frames" (docs/WEB_CLIENT.md).
    startLoad({ path, frame: 0, allFrames: true }, { formPath: path });
});

// Sends a load (a path, and for a DICOM folder of several series the chosen one's UID). `how`:
// `formPath`, the path typed in the Load form; `keepViewOf`, the shown volume's id when the load
// brings its other frames (its view stays).
function startLoad(request, how = {}) {
    // A series retrieved from the PACS over a slow link shows the images received so far while it
    // arrives (previews at the 3-D pane's size, at most 1024 a side, aspect kept).
    if (request.studyUid) {
        const c = $('view3d');
        const k = Math.min(1, 1024 / Math.max(c.width, c.height, 1));
        request = { ...request, previewWidth: Math.max(1, Math.round(c.width * k)),
            previewHeight: Math.max(1, Math.round(c.height * k)) };
    }
    loadSerial += 1;
    if (!conn.send({ loadVolume: request })) {
        showError('Not connected.', 'The daemon is unreachable; loading will work once the connection is back.');
        return;
    }
    loading = { ...request, ...how };
    debug.loadRequest = request;
    syncFrames();
    $('load-progress').hidden = false;
    $('load-bar').value = 0;
    $('load-stage').textContent = 'starting';
}

let loading = null;
let loadSerial = 0;  // which load a preview being decoded belongs to
let previewShownFor = -1;  // the load whose preview the 3-D pane shows

// Draws a load's preview in the 3-D pane unless that load is over (or another began) by the time
// the image is decoded.
async function showLoadPreview(p) {
    const serial = loadSerial;
    let bitmap;
    try {
        const bytes = Uint8Array.from(atob(p.preview.image), (ch) => ch.charCodeAt(0));
        bitmap = await createImageBitmap(new Blob([bytes], { type: mimeOf(bytes) || 'image/jpeg' }));
    } catch {
        return;
    }
    if (!loading || serial !== loadSerial) {
        bitmap.close();
        return;
    }
    const got = Number(p.imagesReceived ?? 0);
    const of = Number(p.imagesExpected ?? 0);
    debug.loadPreviews = (debug.loadPreviews ?? 0) + 1;
    previewShownFor = serial;
    view3d.showPreview(bitmap, ['PREVIEW, not the study yet',
        of > 0 ? `${got} of ${of} images received` : `${got} images received`]);
}

// ---- the patient header -------------------------------------------------------------------------

// Name, ID, sex and age, study date of a DICOM volume, as clinical viewers show them; hidden on
// request (screenshots, teaching), remembered in this browser. Hidden, they are left out of the
// layout PNG too.
let patientHidden = localStorage.getItem('surlens-hide-patient') === '1';
let patientShown = null;   // patientHeader() of the shown volume, or null

function showPatient(v) {
    patientShown = patientHeader(v?.dicom);
    const span = $('patient');
    const toggle = $('patient-toggle');
    toggle.hidden = !patientShown;
    toggle.setAttribute('aria-pressed', String(patientHidden));
    toggle.textContent = patientHidden ? 'Show patient' : 'Hide patient';
    span.hidden = !patientShown || patientHidden;
    span.textContent = patientShown && !patientHidden ? patientShown.text : '';
    span.title = span.textContent;
}
$('patient-toggle').addEventListener('click', () => {
    patientHidden = !patientHidden;
    try {
        localStorage.setItem('surlens-hide-patient', patientHidden ? '1' : '0');
    } catch { /* storage off: the choice holds for this page */ }
    showPatient(info);
});

// ---- the studies panel --------------------------------------------------------------------------

const studies = new StudiesPanel($('studies'), {
    conn,
    load: (request) => {
        studies.show(false);
        $('studies-button').setAttribute('aria-pressed', 'false');
        $('series-chooser').hidden = true;
        startLoad(request);
    },
    onError: (title, message) => {
        showError(title, message);
        if (launch?.pending) {
            launch.pending = false;
            conn.send({ listVolumes: {} });   // show what there is instead
        }
    },
});
function toggleStudies(open) {
    studies.show(open);
    $('studies-button').setAttribute('aria-pressed', String(open));
}
$('studies-button').addEventListener('click', () => toggleStudies(!studies.open));
$('studies-close').addEventListener('click', () => toggleStudies(false));
conn.on('studyResults', (r) => studies.studiesArrived(r));
conn.on('seriesResults', (r) => studies.seriesArrived(r));
conn.on('thumbnail', (t) => studies.thumbnailArrived(t));
conn.on('seriesArrived', ({ volume }) => {
    const what = [volume?.modality, volume?.dicom?.seriesDescription].filter(Boolean).join(' ');
    toast(`New series received${what ? `: ${what}` : ''}`);
    studies.arrived(volume);
    conn.send({ listVolumes: {} });
});

// ---- a DICOM folder of several series: say so and offer each --------------------------------

let seriesFolder = null;   // { path, chosen: seriesUid or '' (the daemon's default) }

// A load that skipped other series (the daemon warns "skipped series ...") asks for the list.
function offerOtherSeries(request, volume) {
    if (!(volume.warnings ?? []).some((w) => /^skipped series/.test(w))) return;
    seriesFolder = { path: request.path, chosen: request.seriesUid ?? '' };
    conn.send({ listSeries: { path: request.path } });
}

function seriesArrived(list) {
    if (!seriesFolder) return;
    const folder = seriesFolder;
    const chosen = folder.chosen || list.find((s) => s.preferred)?.seriesUid || '';
    $('series-head').textContent = `${folder.path} holds ${list.length} series; ` +
        `the ${folder.chosen ? 'chosen' : 'largest image'} series is open. Choose another:`;
    $('series-list').replaceChildren(...list.map((s) => {
        const li = document.createElement('li');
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
            startLoad({ path: folder.path, seriesUid: s.seriesUid });
        });
        li.append(b);
        return li;
    }));
    $('series-chooser').hidden = false;
}
conn.on('series', (list) => seriesArrived(list));
$('series-close').addEventListener('click', () => { $('series-chooser').hidden = true; });

function progressArrived(p) {
    debug.progress.push({ fraction: p.fraction, stage: p.stage, volume: p.volume?.id ?? '',
        preview: Boolean(p.preview?.image) });
    if (p.preview?.image) showLoadPreview(p);
    const bar = $('load-bar');
    $('load-progress').hidden = false;
    bar.value = Math.min(1, Math.max(0, Number(p.fraction ?? 0)));
    $('load-stage').textContent = `${p.stage || 'loading'} ${Math.round(bar.value * 100)} %`;
    if (p.volume) {
        const done = loading;
        if (loading) offerOtherSeries(loading, p.volume);
        loading = null;
        if (done?.formPath) rememberPath(p.volume.id, done.formPath);
        setTimeout(() => { $('load-progress').hidden = true; }, 800);
        toast(`Loaded ${p.volume.name || p.volume.id}`);
        if (launch?.pending) {
            launch.pending = false;
            // A copied view link of the launched series keeps its view (the hash names the volume).
            if (launch.hashVolumeId && launch.hashVolumeId === p.volume.id) {
                selectVolume(p.volume.id, true);
                conn.send({ listVolumes: {} });
                return;
            }
        }
        if (done?.keepViewOf && done.keepViewOf === p.volume.id && p.volume.id === state.volumeId) {
            // The shown frame with its file's other frames now: the same view, now with Frames.
            selectVolume(p.volume.id, true);
            conn.send({ listVolumes: {} });
            return;
        }
        state.volumeId = '';   // so selecting it starts fresh
        selectVolume(p.volume.id, false);
        conn.send({ listVolumes: {} });
    }
}

// ---- controls ---------------------------------------------------------------------------------

// "Download surface": the daemon extracts the mesh (POST /api/v1/volumes/{id}/mesh).
const meshUi = new MeshDownload({
    form: $('mesh-form'), iso: $('mesh-iso'), useView: $('mesh-use-view'), hint: $('mesh-hint'),
    format: $('mesh-format'), smooth: $('mesh-smooth'), decimate: $('mesh-decimate'),
    largest: $('mesh-largest'), go: $('mesh-go'), cancel: $('mesh-cancel'), status: $('mesh-status'),
}, {
    token: () => conn.token,
    viewIso: () => state.iso,
    status: (text) => { $('st-mesh').textContent = text; },
});

// Length, angle and ellipse ROI (js/measure.js): points in patient space, drawn over the panes.
const measureUi = new Measurements({
    tools: Object.fromEntries(TOOLS.map((t) => [t.name, $(`tool-${t.name}`)])),
    hint: $('measure-hint'), list: $('measure-list'), clear: $('measure-clear'), exportButton: $('measure-export'),
}, {
    state,
    info: () => (info?.id === state.volumeId ? info : null),
    unit: () => (isCt(info) ? 'HU' : ''),
    conn,
    plane: (name) => paneByName(name)?.plane ?? null,
    changed: (persist) => {
        if (persist) hashChanged();
        slicePanes.forEach((p) => p.paint());
        view3d.paint();
    },
    toast: (text) => toast(text),
    download: (blob, name) => download(blob, name),
    fileStem: () => fileStem(),
    goTo: (p) => {
        if (!info) return;
        state.centre = clampToBounds(p, volumeBounds(info));
        slicesChanged();
    },
});

// The rotation movie (js/movie.js): the daemon renders and encodes it, the page saves the file.
const movieUi = new MovieExport({
    form: $('movie-form'), frames: $('movie-frames'), fps: $('movie-fps'), axis: $('movie-axis'),
    size: $('movie-size'), go: $('movie-go'), cancel: $('movie-cancel'), bar: $('movie-bar'), status: $('movie-status'),
}, {
    conn,
    scene: (w, h) => (info && state.camera && info.id === state.volumeId
        ? sceneOf(w, h, 'QUALITY_STILL') : null),
    viewSize: () => ({ w: $('view3d').width, h: $('view3d').height }),
    viewUp: () => [...state.camera.viewUp],
    maxSize: () => ({ w: hello?.maxWidth || 4096, h: hello?.maxHeight || 4096 }),
    download: (blob, name) => download(blob, name),
    fileStem: () => fileStem(),
});

const editor = new TfEditor($('tf'), {
    change: (points) => {
        if (!info) return;
        state.points = points.map((p) => ({ ...p, x: p.x - state.shift }));
        $('tf-source').textContent = 'edited';
        sceneChanged();
    },
    select: (p) => showSelectedPoint(p),
});
new ResizeObserver(() => editor.paint()).observe($('tf'));

function showSelectedPoint(p) {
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

$('tf-colour').addEventListener('input', (e) => editor.setSelectedColour(hexToRgb(e.target.value)));
$('tf-reset').addEventListener('click', () => {
    state.points = null;
    state.shift = 0;
    syncControls();
    syncEditor();
    sceneChanged();
});

function syncEditor() {
    if (!info) return;
    const hist = viewHist();
    const pts = state.points
        ? state.points.map((p) => ({ ...p, x: p.x + state.shift }))
        : seedPoints(state.preset, hist, state.shift);
    editor.setPoints(pts, true);
    showSelectedPoint(editor.selectedPoint());
    $('tf-source').textContent = info.labelMap
        ? `colours by label${info.labelSource ? ` (${info.labelSource})` : ''}; the preset is not used`
        : state.points ? 'edited'
            : knownPreset(state.preset) ? `preset ${state.preset}` : 'default ramp (preset points unknown)';
}

MODES.forEach((m) => {
    const b = document.createElement('button');
    b.type = 'button';
    b.setAttribute('role', 'radio');
    b.dataset.mode = m.value;
    b.innerHTML = `${m.label} <kbd>${m.key}</kbd>`;
    b.addEventListener('click', () => setMode(m.value));
    $('modes').append(b);
});

// DVR and the isosurface share one transfer function, the projections (MIP, MinIP, average)
// another: each starts from its own default preset (MR-MIP or CT-MIP for the projections), and
// switching back brings back what the other had, edits included.
const family = (mode) => (PROJECTION.has(mode) ? 'projection' : 'dvr');
const TF_KEYS = ['preset', 'points', 'shift', 'shade'];

function setMode(mode) {
    const from = family(state.mode);
    const to = family(mode);
    if (from !== to && info) {
        const mine = {};
        for (const k of TF_KEYS) mine[k] = structuredClone(state[k]);
        state.tfByFamily = { ...state.tfByFamily, [from]: mine };
        const next = state.tfByFamily[to] ?? { preset: defaultPreset(info, mode), points: null, shift: 0, shade: null };
        for (const k of TF_KEYS) state[k] = structuredClone(next[k]);
    }
    state.mode = mode;
    presetPicker();
    syncControls();
    sceneChanged();
}

// What a mode can and cannot show, beside the mode buttons.
function modeHint() {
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

function setRange(id, lo, hi, value) {
    const el = $(id);
    el.min = String(lo);
    el.max = String(hi > lo ? hi : lo + 1);
    el.step = String((hi - lo) / 1000 || 0.001);
    el.value = String(value);
}

function bindSlider(id, apply) {
    $(id).addEventListener('input', (e) => {
        apply(Number(e.target.value));
        syncControls();
        sceneChanged();
    });
}
bindSlider('iso', (v) => {
    state.iso = v;
    meshUi.followIso(v);
});
bindSlider('shift', (v) => { state.shift = sliderToShift(v); syncEditor(); });
$('shift-value').addEventListener('change', (e) => {
    const v = Number(e.target.value);
    if (!Number.isFinite(v)) return;
    const r = shiftRange();
    state.shift = Math.min(r, Math.max(-r, v));
    syncEditor();
    syncControls();
    sceneChanged();
});

// The Shift slider is finer near zero: its position u in -1..1 gives u·|u| of the data range, so
// the middle half of its travel covers ±25 % of the range and a pixel near the centre moves the
// preset by a fraction of a unit. The number field beside it takes exact values.
function shiftRange() {
    const h = viewHist();
    return h ? Math.max(Number(h.hi) - Number(h.lo), 1e-6) : 1;
}
function sliderToShift(u) {
    const r = shiftRange();
    const v = u * Math.abs(u) * r;
    // Rounded to the slider's resolution near that point, so the field shows a tidy number.
    const step = 10 ** Math.floor(Math.log10(Math.max(r, 1e-9) / 2000));
    return Math.round(v / step) * step;
}
function shiftToSlider(v) {
    const x = Math.min(1, Math.max(-1, v / shiftRange()));
    return Math.sign(x) * Math.sqrt(Math.abs(x));
}
bindSlider('hl-lo', (v) => { state.highlight.lo = v; });
bindSlider('hl-hi', (v) => { state.highlight.hi = v; });
bindSlider('clip-offset', (v) => { state.clip.offset = v; });

function bindCheck(id, apply) {
    $(id).addEventListener('change', (e) => {
        apply(e.target.checked);
        syncControls();
        sceneChanged();
    });
}
bindCheck('shade', (on) => { state.shade = on; });
bindCheck('gradient', (on) => { state.gradientOpacity = on; });
bindCheck('stereo', (on) => { state.stereo = on; });
bindCheck('hl-on', (on) => { state.highlight.on = on; });
bindCheck('clip-on', (on) => { state.clip.on = on; });
bindCheck('clip-flip', (on) => { state.clip.flip = on; });

$('hl-colour').addEventListener('input', (e) => {
    state.highlight.colour = e.target.value;
    sceneChanged();
});
$('clip-axis').addEventListener('change', (e) => {
    state.clip.axis = e.target.value;
    sceneChanged();
});
$('preset').addEventListener('change', (e) => {
    state.preset = e.target.value;
    state.points = null;
    state.shade = null;
    syncControls();
    sceneChanged();
});

// Crop: six sliders, from/to per index axis, kept at least 1 % apart.
const cropInputs = [];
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
            modeHint();
            sceneChanged();
        });
        cropInputs[idx] = input;
        $('crop').append(input);
    }
});

function cropLegend() {
    const names = [['R', 'L'], ['A', 'P'], ['I', 'S']];
    volumeAxes(info).forEach((ax, a) => {
        const m = ax.map(Math.abs);
        const i = m.indexOf(Math.max(...m));
        const from = names[i][ax[i] > 0 ? 0 : 1];
        const to = names[i][ax[i] > 0 ? 1 : 0];
        $(`crop-${'ijk'[a]}`).textContent = `${'ijk'[a]} ${from}→${to}`;
    });
}

// Puts every control in line with the state.
function syncControls() {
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
    $('shift').value = String(shiftToSlider(state.shift));
    $('shift-value').value = String(Number(state.shift.toPrecision(6)));
    modeHint();
    $('shade').checked = state.shade ?? presetShade(state.preset);
    $('gradient').checked = state.gradientOpacity;
    $('stereo').checked = state.stereo;
    $('hl-on').checked = state.highlight.on;
    $('hl-lo-out').textContent = fmt(state.highlight.lo);
    $('hl-hi-out').textContent = fmt(state.highlight.hi);
    $('hl-colour').value = state.highlight.colour;
    state.crop.forEach((v, i) => { if (cropInputs[i]) cropInputs[i].value = String(v); });
    $('clip-on').checked = state.clip.on;
    $('clip-axis').value = state.clip.axis;
    $('clip-offset').value = String(state.clip.offset);
    $('clip-offset-out').textContent = state.clip.offset.toFixed(2);
    $('clip-flip').checked = state.clip.flip;
    syncSliceControls();
    syncEditor();
}

function resetCamera() {
    if (!info) return;
    state.camera = defaultCamera(info);
    sceneChanged();
    if (state.panes.includes('oblique')) slicesChanged();
}

// Window/level by right-drag: horizontal widens the window, vertical raises the level.
let wlStart = null;
function windowLevelDrag(delta, start) {
    if (!info) return;
    if (start) wlStart = { window: state.window, level: state.level };
    if (!delta || !wlStart) {
        wlStart = null;
        return;
    }
    const hist = viewHist();
    const range = Math.max(Number(hist.hi) - Number(hist.lo), 1e-6);
    const k = range / 400;
    state.window = Math.max(range / 1000, wlStart.window + delta.dx * k);
    state.level = wlStart.level + delta.dy * k;
    syncSliceControls();
    slicesChanged();
}

function scrollSlice(name, steps) {
    const pane = paneByName(name);
    if (!info || !pane?.plane) return;
    // Positive steps go up through the stack (superior, anterior, left; oblique: towards the viewer).
    const dir = scrollDirection(pane.plane);
    const step = sliceStep(info, dir);
    state.centre = clampToBounds(add(state.centre, scale(dir, step * steps)), volumeBounds(info));
    slicesChanged();
}

// ---- reading tools: window presets, typed W/L, invert, standard views, zoom and pan, cine --------

// W/L numbers as typed: whole numbers without decimals (W 80, L -600), others as fmt does.
function wlText(x) {
    return Number.isInteger(x) ? String(x) : fmt(x);
}

// A CT window preset (windows.js) by its key '1'..'8': the slices' window and level, in HU.
function applyWindowPreset(key) {
    const w = windowByKey(key);
    if (!w || !info) return;
    if (info.labelMap) {
        toast('A label map is drawn by label: it has no window and level.');
        return;
    }
    if (!isCt(info)) {
        toast(`The window presets are in Hounsfield units, for CT volumes; this volume is ${info.modality || 'not a CT'}.`);
        return;
    }
    state.window = w.window;
    state.level = w.level;
    syncSliceControls();
    slicesChanged();
}

// The W and L fields: a typed value applies on Enter or when the field is left.
function typedWindowLevel() {
    if (!info || info.labelMap) return;
    const w = Number($('wl-window').value);
    const l = Number($('wl-level').value);
    if (!(w > 0) || !Number.isFinite(w) || !Number.isFinite(l) || $('wl-level').value.trim() === '') {
        toast('The window must be a positive number and the level a number.');
        syncSliceControls(true);
        return;
    }
    state.window = w;
    state.level = l;
    syncSliceControls(true);
    slicesChanged();
}
$('wl-window').addEventListener('change', typedWindowLevel);
$('wl-level').addEventListener('change', typedWindowLevel);
$('wl-preset').append(...CT_WINDOWS.map((w) => {
    const o = new Option(`${w.key} · ${w.label} ${w.window}/${w.level}`, w.key);
    o.title = `${w.label}: window ${w.window} HU, level ${w.level} HU (key ${w.key})`;
    return o;
}));
$('wl-preset').addEventListener('change', (e) => {
    if (e.target.value) applyWindowPreset(e.target.value);
    syncSliceControls();
});

// The slab of the slice panes: off, or MIP / MinIP / average over a thickness (mm) around each
// slice, in every slice pane (the daemon projects it, SliceRequest.slabThicknessMm).
function setSlab(mode, thickness) {
    const t = Number(thickness);
    state.slab = {
        mode: SLAB_MODES.some((m) => m.value === mode) ? mode : '',
        thickness: t >= SLAB_MM.min && t <= SLAB_MM.max ? t : SLAB_MM.start,
    };
    syncSliceControls(true);
    slicesChanged();
}
$('slab-mode').append(...SLAB_MODES.map((m) => new Option(m.label, m.value)));
$('slab-mode').addEventListener('change', (e) => setSlab(e.target.value, state.slab.thickness));
$('slab-thickness').addEventListener('input', (e) => setSlab(state.slab.mode, Number(e.target.value)));
$('slab-mm').addEventListener('change', (e) => {
    const t = Number(e.target.value);
    if (!(t >= SLAB_MM.min && t <= SLAB_MM.max)) {
        toast(`The slab thickness must be ${SLAB_MM.min} to ${SLAB_MM.max} mm.`);
        syncSliceControls(true);
        return;
    }
    setSlab(state.slab.mode, t);
});
// b: off → MIP → MinIP → average → off.
function cycleSlab() {
    if (!info || info.labelMap) {
        toast('A label map is drawn by label: it has no slab.');
        return;
    }
    const i = SLAB_MODES.findIndex((m) => m.value === state.slab.mode);
    const next = SLAB_MODES[(i + 1) % SLAB_MODES.length];
    setSlab(next.value, state.slab.thickness);
    toast(next.value ? `Slab: ${slabLabel(state.slab)}` : 'Slab off: thin slices');
}

function setInvert(on) {
    state.invert = on;
    syncSliceControls();
    hashChanged();
}
$('invert').addEventListener('change', (e) => setInvert(e.target.checked));

// The slice tools' controls in line with the state (W/L fields, preset menu, invert). A W/L field
// being typed in keeps its text unless `force`.
function syncSliceControls(force = false) {
    const grey = Boolean(info) && !info.labelMap;
    const ct = grey && isCt(info);
    for (const id of ['wl-window', 'wl-level', 'invert']) $(id).disabled = !grey;
    $('wl-preset-row').hidden = !ct;
    if (state.window !== null) {
        for (const [id, v] of [['wl-window', state.window], ['wl-level', state.level]]) {
            if (force || document.activeElement !== $(id)) $(id).value = String(Number(v.toPrecision(6)));
        }
    }
    $('wl-preset').value = windowPresetOf(state.window, state.level)?.key ?? '';
    $('invert').checked = state.invert;
    // The slab: a label map has none; the thickness is set while a mode is chosen.
    $('slab-mode').disabled = !grey;
    $('slab-mode').value = state.slab.mode;
    const thick = grey && Boolean(state.slab.mode);
    $('slab-thickness').disabled = !thick;
    $('slab-mm').disabled = !thick;
    $('slab-thickness').value = String(Math.min(100, Math.max(1, Math.round(state.slab.thickness))));
    if (force || document.activeElement !== $('slab-mm')) $('slab-mm').value = String(state.slab.thickness);
    const inverted = state.invert && grey;
    for (const pane of slicePanes) {
        if (pane.invert !== inverted) {
            pane.invert = inverted;
            pane.paint();
        }
    }
}

// The 3-D camera turned to a standard patient view (camera.js STANDARD_VIEWS).
function setStandardView(name) {
    if (!info || !state.camera) return;
    state.camera = standardView(state.camera, name);
    sceneChanged();
    if (state.panes.includes('oblique')) slicesChanged();
}
for (const v of STANDARD_VIEWS) {
    const b = document.createElement('button');
    b.type = 'button';
    b.dataset.view = v.name;
    b.textContent = v.key;
    b.title = `${v.name[0].toUpperCase()}${v.name.slice(1)} view (Shift+${v.key})`;
    b.setAttribute('aria-label', `${v.name} view`);
    b.addEventListener('click', () => setStandardView(v.name));
    $('views').append(b);
}

// The slice pane that keys without a pane (cine) act on: the one last clicked or focused, else the
// first one shown.
let activeSlice = '';
function activeSliceName() {
    if (activeSlice && state.panes.includes(activeSlice) && visible(activeSlice)) return activeSlice;
    return state.panes.find((p) => visible(p)) ?? '';
}

function setSliceView(name, v) {
    state.sliceViews = { ...state.sliceViews, [name]: v };
    if (v.zoom === 1 && v.pan[0] === 0 && v.pan[1] === 0) delete state.sliceViews[name];
    slicesChanged();
}

// Zoom a slice pane by `factor` (> 1 magnifies: the field of view shrinks by it), about the point
// under `about` (CSS px) or the pane's centre.
function zoomSlice(name, factor, about) {
    const pane = paneByName(name);
    if (!info || !pane?.plane || !(factor > 0)) return;
    const v = sliceViewOf(state, name);
    const zoom = Math.min(ZOOM_RANGE[1], Math.max(ZOOM_RANGE[0], v.zoom * factor));
    const f = zoom / v.zoom;
    if (about && f !== 1) {
        // The point under the cursor stays under it.
        const { w, h } = pane.cssSize();
        const mm = pane.plane.fov / h;
        const k = 1 - 1 / f;
        v.pan = [v.pan[0] + (about.x - w / 2) * mm * k, v.pan[1] + (h / 2 - about.y) * mm * k];
    }
    v.zoom = zoom;
    setSliceView(name, v);
}

// Pan a slice pane: the view centre moves `deltaMm` (right, up) from where the drag started.
let panStart = null;
function panSlice(name, deltaMm, start) {
    if (!info) return;
    if (start) panStart = sliceViewOf(state, name).pan;
    if (!deltaMm || !panStart) {
        if (!deltaMm) panStart = null;
        return;
    }
    const v = sliceViewOf(state, name);
    v.pan = [panStart[0] + deltaMm[0], panStart[1] + deltaMm[1]];
    setSliceView(name, v);
}

// Back to the fitted view (no zoom, no pan): one pane, or every pane.
function fitSlice(name) {
    if (name) setSliceView(name, { zoom: 1, pan: [0, 0] });
    else {
        state.sliceViews = {};
        slicesChanged();
    }
}
$('slice-fit').addEventListener('click', () => fitSlice(''));

// Cine: the pane steps one image at a time at the set rate, from the last image back to the first;
// a step waits for the previous image to arrive, so a slow daemon slows it rather than piling up.
const cine = { pane: '', fps: 10, timer: null, steps: 0 };
function startCine(name) {
    if (!info || !name) {
        toast('Cine needs a slice pane on screen.');
        return;
    }
    stopCine();
    cine.pane = name;
    cine.steps = 0;
    cine.fps = cineRate();
    cine.timer = setInterval(cineStep, 1000 / cine.fps);
    const pane = paneByName(name);
    pane.cine = true;
    pane.paint();
    $('cine').setAttribute('aria-pressed', 'true');
}
function stopCine() {
    if (!cine.timer) return;
    clearInterval(cine.timer);
    cine.timer = null;
    for (const p of slicePanes) {
        if (p.cine) {
            p.cine = false;
            p.paint();
        }
    }
    $('cine').setAttribute('aria-pressed', 'false');
}
function toggleCine() {
    if (cine.timer) stopCine();
    else startCine(activeSliceName());
}
function cineRate() {
    const v = Math.round(Number($('cine-fps').value));
    return Number.isFinite(v) ? Math.min(30, Math.max(1, v)) : 10;
}
function cineStep() {
    const pane = paneByName(cine.pane);
    if (!info || !pane?.plane || !visible(cine.pane) || !conn.connected) {
        if (!info || !pane || !visible(cine.pane)) stopCine();
        return;
    }
    const w = waiting[cine.pane];
    if (slicesTimer !== null || (w?.since && performance.now() - w.since < OVERDUE_MS)) return;
    const pos = slicePosition(info, pane.plane);
    if (pos.n >= pos.N) {
        // From the top of the stack back to its first image.
        state.centre = clampToBounds(add(state.centre, scale(pos.dir, pos.lo - pos.t)), volumeBounds(info));
        slicesChanged();
    } else {
        scrollSlice(cine.pane, 1);
    }
    cine.steps += 1;
}
$('cine').addEventListener('click', () => toggleCine());
$('cine-fps').addEventListener('change', () => {
    $('cine-fps').value = String(cineRate());
    if (cine.timer) startCine(cine.pane);
});

// ---- frames -----------------------------------------------------------------------------------

function mimeOf(image) {
    if (image[0] === 0x89 && image[1] === 0x50) return 'image/png';
    if (image[0] === 0xff && image[1] === 0xd8) return 'image/jpeg';
    return '';
}

async function frameArrived({ header, image, latencyMs, bytes }) {
    const name = header.pane || '3d';
    const pane = paneByName(name);
    if (!pane) return;
    const seq = Number(header.sequence ?? 0);
    if (seq < (lastSeq.get(name) ?? -1)) return;   // an older frame overtaken by a newer one
    // The request this frame answers says what it shows. A frame of another volume than the one
    // the page shows now, or of a request this page did not make, is never drawn.
    const updateId = String(header.updateId ?? '');
    const shown = answers.get(updateId);
    if (!shown || shown.pane !== name || shown.volumeId !== state.volumeId) {
        debug.dropped = (debug.dropped ?? 0) + 1;
        return;
    }
    lastSeq.set(name, seq);
    noteAnswer(name, updateId);
    const quality = header.stats?.quality ?? 'QUALITY_STILL';
    const still = quality !== 'QUALITY_INTERACTIVE';
    // A progressive still's first pass (full resolution, interactive step): the refined still
    // with the same updateId follows unless the view moves.
    const preview = Boolean(header.stats?.preview);
    const type = mimeOf(image);
    debug.counts[name] = (debug.counts[name] ?? 0) + 1;
    debug.frames[name] = {
        sequence: seq, updateId: header.updateId ?? '', quality, width: header.width,
        height: header.height, format: header.format ?? '', bytes, imageBytes: image.length,
        latencyMs, at: performance.now(), stats: header.stats ?? {},
    };
    if (name === '3d') {
        if (preview) debug.previews = (debug.previews ?? 0) + 1;
        else if (!still) debug.interactives = (debug.interactives ?? 0) + 1;
        if (still) {
            debug.stills += 1;
            if (type === 'image/png') {
                lastStill = { image: image.slice(), width: header.width, height: header.height, sequence: seq };
            }
        }
        frameTimes.push(performance.now());
        const kind = preview ? 'refining' : still ? 'still' : 'interactive';
        statusFrame(header, latencyMs, bytes, kind);
        shown3dQuality = kind;
    }
    if (!type) {
        showError('Unreadable frame.', 'The daemon sent an image that is neither PNG nor JPEG.');
        return;
    }
    let bitmap;
    try {
        bitmap = await createImageBitmap(new Blob([image], { type }));
    } catch {
        return;
    }
    if (seq !== lastSeq.get(name)) {
        bitmap.close();
        return;   // a newer frame arrived while this one decoded
    }
    bitmaps[name] = bitmap;
    bitmapSeq[name] = seq;
    pane.show(bitmap, shown);
    checkOverdue();
}

// ---- status line --------------------------------------------------------------------------------

let shown3dQuality = '';

// The 3-D pane's badge: the shown frame's quality, or why there is no current frame.
function setBadge(kind, label) {
    const badge = $('badge');
    const text = label ?? { stale: 'waiting for the server…', loading: 'loading', refining: 'refining…' }[kind] ?? kind;
    badge.textContent = text;
    badge.className = `badge ${kind}`;
}

// What the status line says about a frame's quality. Interactive frames on a link too slow for
// them come with a lower JPEG quality (and further down a smaller render) and the link the daemon
// measured (FrameStats.linkMbit, docs/PROTOCOL.md); the still that follows is never reduced.
function qualityText(kind, stats) {
    if (kind === 'refining') return 'refining (full-resolution first pass)';
    const mbit = Number(stats.linkMbit ?? 0);
    if (kind !== 'interactive' || !(mbit > 0)) return kind;
    const q = stats.jpegQuality ? `, JPEG quality ${stats.jpegQuality}` : '';
    return `interactive, fitted to a ${mbit.toFixed(1)} Mbit/s link${q}`;
}

function statusFrame(header, latencyMs, bytes, kind) {
    const slowLink = kind === 'interactive' && Number(header.stats?.linkMbit ?? 0) > 0;
    if (!view3d.stale) setBadge(kind, slowLink ? 'interactive (slow link)' : undefined);
    $('st-quality').textContent = qualityText(kind, header.stats ?? {});
    $('st-size').textContent = `${header.width}×${header.height}, ${(bytes / 1024).toFixed(1)} KiB`;
    const s = header.stats ?? {};
    if (s.renderMs !== undefined) $('st-render').textContent = `${Number(s.renderMs).toFixed(0)} ms`;
    if (s.backend) $('st-backend').textContent = s.backend;
    if (latencyMs !== null) {
        const st = conn.latencyStats();
        $('st-latency').textContent = `${latencyMs.toFixed(0)} ms (p50 ${st.p50.toFixed(0)})`;
    }
}

// A pane whose newest request has waited longer than OVERDUE_MS is marked stale (dimmed, its
// badge and a notice saying so) and the top bar says the page is waiting for the server, with the
// heartbeat telling a silent daemon from a slow frame. Both clear when the answer comes.
let overdueShown = false;
function checkOverdue() {
    const now = performance.now();
    let oldest = 0;
    const panes = [['3d', view3d, document.querySelector('.pane-3d')],
        ...slicePanes.map((p, slot) => [p.name, p, slotEls[slot]])];
    for (const [name, pane, el] of panes) {
        const w = waiting[name];
        const late = conn.connected && visible(name) && Boolean(w?.since) && now - w.since > OVERDUE_MS;
        if (late) oldest = Math.max(oldest, now - w.since);
        if (late && !pane.stale) conn.ping();   // is the daemon there at all? the pong says
        if (late !== pane.stale) {
            pane.stale = late;
            el.classList.toggle('stale', late);
            pane.paint();
        }
        if (name === '3d') {
            if (late) setBadge('stale');
            else if (pane.loading) setBadge('loading');
            else if (shown3dQuality) setBadge(shown3dQuality);
        } else {
            const badge = el.querySelector('.pane-state');
            const text = late ? 'waiting for the server…' : pane.loading ? 'loading' : '';
            if (badge.textContent !== text) {
                badge.textContent = text;
                badge.className = `badge pane-state ${late ? 'stale' : pane.loading ? 'loading' : ''}`;
            }
        }
    }
    if (oldest) {
        const secs = Math.floor(oldest / 1000);
        // A pong that came after the oldest wait began: the daemon is there, the frame is slow.
        const alive = conn.heartbeat === 'yes' && conn.lastPong > now - oldest;
        setConn(`Waiting for the server… (${alive ? `it answers, but no frame for ${secs} s`
            : `no answer for ${secs} s`})`, 'warn', true);
        overdueShown = true;
    } else if (overdueShown) {
        overdueShown = false;
        renderConn();
    }
    debug.overdueMs = oldest;
}
setInterval(checkOverdue, 250);

setInterval(() => {
    const now = performance.now();
    while (frameTimes.length && now - frameTimes[0] > 1000) frameTimes.shift();
    $('st-fps').textContent = String(frameTimes.length);
}, 500);

// ---- connection events ------------------------------------------------------------------------

// The top bar's connection line. `transient` texts (waiting for an overdue answer) are shown over
// the connection's own state, which comes back when they clear.
let connBase = { text: 'Connecting…', cls: '' };
let connAgainTimer = null;
function setConn(text, cls, transient = false) {
    if (!transient) {
        connBase = { text, cls };
        overdueShown = false;   // checkOverdue puts the waiting line back while it holds
    }
    const el = $('conn');
    el.textContent = text;
    el.className = `conn ${cls}`;
}
function renderConn() {
    setConn(connBase.text, connBase.cls);
}

conn.on('connecting', () => {
    if (!conn.everConnected) setConn('Connecting…', '');
});
conn.on('hello', ({ hello: h, reconnected }) => {
    hello = h;
    debug.hellos += 1;
    setConn(`Connected${reconnected ? ' again' : ''}`, 'ok');
    clearTimeout(connAgainTimer);
    if (reconnected) {
        connAgainTimer = setTimeout(() => {
            if (conn.connected && connBase.text === 'Connected again') setConn('Connected', 'ok');
        }, 4000);
    }
    $('conn-retry').hidden = true;
    viewer.classList.remove('offline');
    $('st-backend').textContent = h.backend || '–';
    presetPicker();
    lastSeq.clear();
    for (const k of Object.keys(waiting)) delete waiting[k];
    for (const k of Object.keys(bitmapSeq)) delete bitmapSeq[k];
    sentSlices.clear();
    fetched = false;
    // Volume details are asked for again on this connection (the daemon may have restarted).
    frameInfos.clear();
    framesAsked.clear();
    pendingFrameId = '';
    openAfterBase = null;
    measureUi.reset();
    hideError('connection');
    resizeCanvases();
    conn.send({ listVolumes: {} });
    if (reconnected) studies.reset();
    if (launch && !launch.started) {
        launch.started = true;
        studies.launch(launch.study, launch.series);
    }
});
conn.on('authRequired', () => {
    setConn('Token needed', 'bad');
    const input = document.createElement('input');
    input.type = 'password';
    input.autocomplete = 'off';
    input.setAttribute('aria-label', 'Access token');
    const go = document.createElement('button');
    go.type = 'button';
    go.textContent = 'Connect';
    go.addEventListener('click', () => {
        const token = input.value.trim();
        if (!token) return;
        sessionStorage.setItem('surlens-token', token);
        hideError();
        conn.authenticate(token);
    });
    input.addEventListener('keydown', (e) => { if (e.key === 'Enter') go.click(); });
    showError('This daemon needs an access token.', 'Enter the token you were given:', []);
    $('error-actions').replaceChildren(input, go);
    input.focus();
});
conn.on('disconnected', () => {
    viewer.classList.add('offline');
    movieUi.lost();
});
conn.on('retrying', ({ delayMs, attempt }) => {
    setConn(`Disconnected — reconnecting in ${(delayMs / 1000).toFixed(1)} s (attempt ${attempt})`, 'bad');
    $('conn-retry').hidden = false;
    viewer.classList.add('offline');
});
$('conn-retry').addEventListener('click', () => conn.retryNow());

// Stored volumes the daemon found damaged and kept aside: said once each, never silently.
const storeWarningsShown = new Set();
conn.on('volumes', (answer) => {
    const list = answer.volumes ?? [];
    const fresh = (answer.warnings ?? []).filter((w) => !storeWarningsShown.has(w));
    if (fresh.length) {
        for (const w of fresh) storeWarningsShown.add(w);
        // Each notice names the volume, where its files were kept and what to do.
        showError('A stored volume failed its integrity check.', fresh.join(' '));
    }
    volumes = list;
    renderVolumeList();
    syncFrames();
    if (pendingVolumeId && volumes.some((v) => v.id === pendingVolumeId)) return;
    // A launch link shows its own series once loaded, not whichever volume is listed first.
    if (launch?.pending) return;
    if (state.volumeId && volumes.some((v) => v.id === state.volumeId)) {
        // Reconnected, or opened from a link: keep the view, fetch the volume's details again.
        if (!fetched || info?.id !== state.volumeId) selectVolume(state.volumeId, true);
    } else if (volumes.length) {
        if (state.volumeId && !fresh.length) {   // a fresh integrity notice already says why
            showError('Volume not found.', 'The volume this view showed is not on the daemon any more; showing the first loaded volume instead.');
        }
        selectVolume(volumes[0].id, false);
    } else {
        info = null;
        state.volumeId = '';
        meshUi.setVolume(null);
        showPatient(null);
        $('volume-title').textContent = 'no volume loaded';
        syncFrames();
    }
});
conn.on('volume', (v) => {
    // The details of a frame asked for (to show it, or ahead of time), not a load's answer.
    if (framesAsked.has(v.id)) {
        volumeArrived(v);
        return;
    }
    // A load may end with the volume itself rather than a last progress message carrying it.
    if (loading && v.id !== pendingVolumeId && v.id !== state.volumeId) {
        progressArrived({ fraction: 1, stage: 'done', volume: v });
        return;
    }
    volumeArrived(v);
});
conn.on('progress', (p) => progressArrived(p));
conn.on('probe', (r) => probeArrived(r));
conn.on('pick', (r) => pickArrived(r));
conn.on('roiStats', (r) => measureUi.statsArrived(r));
conn.on('movieProgress', (p) => movieUi.progress(p));
conn.on('movie', (m) => movieUi.arrived(m));
conn.on('frame', (f) => { void frameArrived(f); });
conn.on('protocolError', ({ message }) => showError('Protocol error.', message));
conn.on('error', (e) => {
    debug.errors.push(e);
    // An ellipse's statistics or the movie, by their request ids.
    if (measureUi.errorArrived(e) || movieUi.errorArrived(e)) return;
    // The studies panel's thumbnails (by request id), searches and series lists.
    if (!loading || Number(e.updateId ?? 0) !== 0) {
        if (studies.errorArrived(e)) return;
    }
    // An error answers its request too: the pane no longer waits for a frame of it.
    const asked = answers.get(String(e.updateId ?? ''));
    if (asked && waiting[asked.pane]?.id === String(e.updateId)) waiting[asked.pane].since = 0;
    const code = e.code || 'ERROR';
    let advice = '';
    if (code === 'UNAUTHENTICATED' || code === 'PERMISSION_DENIED') {
        // A wrong token: forget it, so the next connection asks for the right one.
        sessionStorage.removeItem('surlens-token');
        conn.token = '';
        advice = ' Enter the right token when asked, or open this page with ?token=YOUR_TOKEN.';
    } else if (code === 'RESOURCE_EXHAUSTED') {
        advice = ' Try a smaller window or the 2×2 layout.';
    }
    if (loading) {
        const byUid = Boolean(loading.studyUid);
        loading = null;
        syncFrames();
        $('load-progress').hidden = true;
        if (previewShownFor === loadSerial) {
            // The preview of a load that failed is no picture of anything: show the view again.
            previewShownFor = -1;
            view3d.clear('');
            sceneDirty = true;
            flushScene();
        }
        if (launch?.pending && byUid) {
            launch.pending = false;
            showError('Cannot open the study.', `${e.message || code}`);
            conn.send({ listVolumes: {} });
            return;
        }
        showError('Loading failed.', `${e.message || code}`);
        return;
    }
    if (code === 'NOT_FOUND' && !pendingVolumeId && (pendingFrameId || openAfterBase)) {
        // A frame of the shown group is gone from the daemon: stop waiting for it.
        pendingFrameId = '';
        openAfterBase = null;
        framesAsked.clear();
        stopPlay();
        showError('Frame not found.', `${e.message} The list is refreshed.`);
        conn.send({ listVolumes: {} });
        syncFrames();
        return;
    }
    if (code === 'NOT_FOUND' && pendingVolumeId) {
        pendingVolumeId = '';
        showError('Volume not found.', `${e.message} The list is refreshed.`, [
            { label: 'Refresh list', fn: () => conn.send({ listVolumes: {} }) },
        ]);
        conn.send({ listVolumes: {} });
        return;
    }
    showError(`${code.replace(/_/g, ' ').toLowerCase()}:`, `${e.message || ''}${advice}`);
});

// ---- messages to the user -----------------------------------------------------------------------

let errorTag = '';
function showError(title, message, actions = [], tag = '') {
    errorTag = tag;
    $('error-title').textContent = title;
    $('error-message').textContent = message;
    $('error-actions').replaceChildren(...actions.map((a) => {
        const b = document.createElement('button');
        b.type = 'button';
        b.textContent = a.label;
        b.addEventListener('click', () => { hideError(); a.fn(); });
        return b;
    }));
    $('error').hidden = false;
}
function hideError(tag) {
    if (tag && errorTag !== tag) return;
    $('error').hidden = true;
}
$('error-close').addEventListener('click', () => hideError());

let toastTimer = null;
function toast(text) {
    const t = $('toast');
    t.textContent = text;
    t.hidden = false;
    clearTimeout(toastTimer);
    toastTimer = setTimeout(() => { t.hidden = true; }, 3000);
}

// ---- view actions -------------------------------------------------------------------------------

function download(blob, filename) {
    const a = document.createElement('a');
    a.href = URL.createObjectURL(blob);
    a.download = filename;
    document.body.append(a);
    a.click();
    a.remove();
    setTimeout(() => URL.revokeObjectURL(a.href), 10000);
}

function fileStem() {
    const name = (info?.name || 'view').replace(/\.(nii|gz|nrrd|mha|mhd|vti)/g, '').replace(/[^\w.-]+/g, '_');
    const stamp = new Date().toISOString().replace(/[:T]/g, '-').slice(0, 19);
    return `surlens-${name}-${stamp}`;
}

// The whole layout as one picture: a title strip (volume, date), then every visible pane with its
// header line and its canvas as shown, overlays included (letters, crosshair, position, W/L).
function layoutCanvas() {
    const vr = viewer.getBoundingClientRect();
    const c3 = $('view3d');
    const k = Math.max(1, c3.width / Math.max(1, c3.getBoundingClientRect().width));
    const strip = Math.round(26 * k);
    const out = document.createElement('canvas');
    out.width = Math.round(vr.width * k);
    out.height = Math.round(vr.height * k) + strip;
    const ctx = out.getContext('2d');
    ctx.fillStyle = '#000';
    ctx.fillRect(0, 0, out.width, out.height);
    const text = (t, x, y, size, colour) => {
        ctx.font = `${Math.round(size * k)}px system-ui, sans-serif`;
        ctx.fillStyle = colour;
        ctx.textBaseline = 'middle';
        ctx.textAlign = 'left';
        ctx.fillText(t, x, y);
    };
    ctx.fillStyle = '#161a1f';
    ctx.fillRect(0, 0, out.width, strip);
    // The patient line goes into the picture only while the header shows it.
    const who = patientShown && !patientHidden ? ` · ${patientShown.text}` : '';
    text(`SurLens · ${$('volume-title').textContent}${who} · ${new Date().toLocaleString()}`, 8 * k, strip / 2, 14, '#e3e7ec');
    document.querySelectorAll('.pane').forEach((el) => {
        const pr = el.getBoundingClientRect();
        if (pr.width === 0 || pr.height === 0) return;
        const canvas = el.querySelector('canvas');
        const cr = canvas.getBoundingClientRect();
        const hr = el.querySelector('header').getBoundingClientRect();
        const x = (pr.left - vr.left) * k;
        ctx.fillStyle = '#161a1f';
        ctx.fillRect(x, (hr.top - vr.top) * k + strip, hr.width * k, hr.height * k);
        const title = el.dataset.pane === '3d' ? `3-D · ${$('badge').textContent}`
            : `${TITLES[state.panes[Number(el.dataset.slot)]]} ${el.querySelector('.pane-state').textContent}`;
        text(title.trim(), x + 6 * k, (hr.top - vr.top + hr.height / 2) * k + strip, 13, '#e3e7ec');
        ctx.drawImage(canvas, (cr.left - vr.left) * k, (cr.top - vr.top) * k + strip, cr.width * k, cr.height * k);
    });
    return out;
}

// Save PNG: the whole layout with its labels (the default), or the 3-D still frame's bytes exactly
// as the daemon sent them.
function savePng() {
    if ($('save-what').value === 'layout') {
        const canvas = layoutCanvas();
        canvas.toBlob((blob) => {
            if (blob) download(blob, `${fileStem()}-layout.png`);
            else toast('The layout could not be encoded as PNG.');
        }, 'image/png');
        return;
    }
    if (!lastStill) {
        toast('No still frame yet: wait until the view stops moving.');
        return;
    }
    download(new Blob([lastStill.image], { type: 'image/png' }), `${fileStem()}.png`);
}

function viewLink() {
    return `${location.origin}${location.pathname}${location.search}#${encodeHash(state)}`;
}

async function copyLink() {
    const link = viewLink();
    const out = $('link-out');
    out.value = link;
    try {
        await navigator.clipboard.writeText(link);
        out.hidden = true;
        toast('Link to this view copied.');
    } catch {
        out.hidden = false;
        out.focus();
        out.select();
        toast('Copy the selected link (Ctrl+C).');
    }
}

let hashTimer = null;
function hashChanged() {
    clearTimeout(hashTimer);
    hashTimer = setTimeout(() => {
        if (state.volumeId) history.replaceState(null, '', `#${encodeHash(state)}`);
    }, 400);
}

$('layout').addEventListener('click', () => toggleLayout(null));
$('reset').addEventListener('click', () => resetCamera());
$('save').addEventListener('click', () => savePng());
$('copy-link').addEventListener('click', () => { void copyLink(); });

function openHelp(open) {
    $('help').hidden = !open;
    if (open) $('help-close').focus();
}
$('help-button').addEventListener('click', () => openHelp(true));
$('help-close').addEventListener('click', () => openHelp(false));
$('help').addEventListener('click', (e) => { if (e.target === $('help')) openHelp(false); });

document.addEventListener('keydown', (e) => {
    if (e.key === 'Escape') {
        // Closes the help; else drops the measurement being made, then the tool.
        if (!$('help').hidden) openHelp(false);
        else if (measureUi.cancel()) e.preventDefault();
        return;
    }
    const t = e.target;
    if (e.ctrlKey || e.metaKey || e.altKey) return;
    if (t instanceof HTMLInputElement && t.type !== 'checkbox' && t.type !== 'range') return;
    if (t instanceof HTMLSelectElement || t instanceof HTMLTextAreaElement) return;
    // Shift+1..8 (by key position): a CT window preset; Shift+A/P/L/R/S/I: a standard view.
    if (e.shiftKey && /^Digit[1-8]$/.test(e.code)) {
        applyWindowPreset(e.code.slice(5));
        e.preventDefault();
        return;
    }
    const view = e.shiftKey && e.key.length === 1 ? STANDARD_VIEWS.find((v) => v.key === e.key.toUpperCase()) : null;
    const mode = MODES.find((m) => m.key === e.key);
    const toggles = { s: 'shade', g: 'gradient', a: 'stereo' };
    const tool = TOOLS.find((x) => x.key === e.key);
    if (view) setStandardView(view.name);
    else if (tool) measureUi.setTool(measureUi.tool === tool.name ? '' : tool.name);
    else if (e.key === 'b') cycleSlab();
    else if (mode) setMode(mode.value);
    else if (e.key === 'i') $('invert').click();
    else if (e.key === 'c') toggleCine();
    else if (e.key === 'f') togglePlay();
    else if (e.key === ',') stepFrame(-1);
    else if (e.key === '.') stepFrame(1);
    else if (e.key === 'r') resetCamera();
    else if (toggles[e.key]) $(toggles[e.key]).click();
    else if (e.key === 'l') toggleLayout(null);
    else if (e.key === 'p') savePng();
    else if (e.key === '?') openHelp($('help').hidden);
    else return;
    e.preventDefault();
});

// ---- debug hook for the browser tests ---------------------------------------------------------

// A 32x32 RGB digest of the last decoded frame of a pane (the frame only, no overlays).
async function digest(name) {
    return digestOfBitmap(bitmaps[name]);
}

function digestOfBitmap(bmp) {
    if (!bmp) return null;
    const c = new OffscreenCanvas(32, 32);
    const ctx = c.getContext('2d');
    ctx.drawImage(bmp, 0, 0, 32, 32);
    const d = ctx.getImageData(0, 0, 32, 32).data;
    const out = [];
    for (let i = 0; i < d.length; i += 4) out.push(d[i], d[i + 1], d[i + 2]);
    return out;
}

window.__surlens = {
    state,
    debug,
    get info() { return info; },
    get hello() { return hello; },
    get connected() { return conn.connected; },
    get reconnects() { return conn.reconnects; },
    get heartbeat() { return conn.heartbeat; },
    get lastStill() { return lastStill; },
    get interacting() { return interacting; },
    get mesh() { return meshUi.last; },
    // Where the 3-D pane marks the slice panes' crosshair (canvas pixels), or null.
    get crossIn3d() { return view3d.cross; },
    // True while a change waits to be sent (the next frame will not answer it yet).
    pending: () => sceneDirty || sceneTimer !== null,
    slicesPending: () => slicesTimer !== null,
    latency: () => conn.latencyStats(),
    resetLatency: () => conn.resetLatencies(),
    latencies: () => [...conn.latencies],
    digest,
    // A 32x32 RGB digest of a slice pane's frame as the pane draws it (inverted or not), no overlays.
    shownDigest: (name) => {
        const pane = slicePanes.find((p) => p.name === name);
        if (!pane?.bitmap) return null;
        const c = new OffscreenCanvas(32, 32);
        const ctx = c.getContext('2d');
        pane.drawFrame(ctx, 32, 32);
        const d = ctx.getImageData(0, 0, 32, 32).data;
        const out = [];
        for (let i = 0; i < d.length; i += 4) out.push(d[i], d[i + 1], d[i + 2]);
        return out;
    },
    // RGB at canvas pixels `points` ([[x, y], ...]) of a slice pane: on screen (frame and overlays,
    // as drawn), the frame as the pane draws it (inverted or not, no overlays), and the daemon's
    // frame itself; `inside`: whether the point lies where the frame shows the volume.
    slicePixels: (name, points) => {
        const pane = slicePanes.find((p) => p.name === name);
        if (!pane?.bitmap) return null;
        const c = pane.canvas;
        const screen = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
        const read = (draw) => {
            const o = new OffscreenCanvas(c.width, c.height);
            const octx = o.getContext('2d');
            draw(octx);
            return octx.getImageData(0, 0, c.width, c.height).data;
        };
        const frame = read((ctx) => ctx.drawImage(pane.bitmap, 0, 0, c.width, c.height));
        const shown = read((ctx) => pane.drawFrame(ctx, c.width, c.height));
        const poly = new Path2D();
        footprintPolygon(pane.shown.plane, c.width, c.height).forEach(([x, y], i) => (i ? poly.lineTo(x, y) : poly.moveTo(x, y)));
        const probe = new OffscreenCanvas(1, 1).getContext('2d');
        const at = (d, [x, y]) => {
            const i = 4 * (Math.round(y) * c.width + Math.round(x));
            return [d[i], d[i + 1], d[i + 2]];
        };
        return points.map((p) => ({
            at: p, screen: at(screen, p), shown: at(shown, p), frame: at(frame, p),
            inside: probe.isPointInPath(poly, Math.round(p[0]) + 0.5, Math.round(p[1]) + 0.5),
        }));
    },
    // The shown slice's image number, scroll bar and scale bar (canvas px), and the pane's plane.
    sliceIndex: (name) => {
        const pane = slicePanes.find((p) => p.name === name);
        const i = pane?.bitmap ? pane.shown?.index : null;
        return i ? { n: i.n, N: i.N } : null;
    },
    scrollbar: (name) => slicePanes.find((p) => p.name === name)?.scrollbar ?? null,
    scaleBar: (name) => {
        const s = slicePanes.find((p) => p.name === name)?.scale;
        return s ? { mm: s.mm, px: s.px, mmPerPixel: s.mmPerPixel } : null;
    },
    slicePlane: (name) => {
        const p = slicePanes.find((q) => q.name === name)?.plane;
        return p ? { centre: p.centre, right: p.right, up: p.up, fov: p.fov, fitFov: p.fitFov, zoom: p.zoom, pan: p.pan } : null;
    },
    lastSlice: (name) => debug.lastSlice[name] ?? null,
    // Every measurement of the shown volume: type, pane, points (LPS mm), value and unit, the
    // label's lines, the daemon's statistics, and where it was drawn last (canvas px per pane).
    measurements: () => measureUi.hook(),
    get measureTool() { return measureUi.tool; },
    get roiRequest() { return measureUi.lastRequest ?? null; },
    measurementReport: () => measureUi.report(),
    // The last movie (header and byte count), the request, the job and the progress bar.
    get movie() { return movieUi.hook(); },
    get activeSlice() { return activeSliceName(); },
    get cine() { return { pane: cine.pane, fps: cine.fps, running: Boolean(cine.timer), steps: cine.steps }; },
    // The frames of the shown 4-D volume: its group ('' for a volume loaded alone), the shown
    // frame's place in it (0-based), how many, whether they play, and the frames' volume ids in
    // order; the file's frame index and count of the shown volume, the frame asked for and not
    // shown yet, the rate and the steps played.
    frames: () => {
        const g = shownGroup();
        return {
            group: g?.group ?? '', index: g ? g.index : info ? 0 : -1, count: g ? g.members.length : info ? 1 : 0,
            playing: Boolean(play.timer), ids: g ? g.members.map((v) => v.id) : info ? [info.id] : [],
            frame: info ? frameIndex(info) : -1, frames: info ? frameCount(info) : 0,
            pending: pendingFrameId, fps: play.fps, steps: play.steps,
        };
    },
    // The 3-D pane's orientation marker as drawn: each letter's direction on screen (right, up).
    orientationMarker: () => view3d.marker,
    // What the 3-D pane draws now (a frame, or a load's preview), without overlays.
    shown3dDigest: () => digestOfBitmap(view3d.bitmap),
    shown3dLabels: () => view3d.shown?.left ?? [],
    decodedSeq: (name) => bitmapSeq[name] ?? -1,
    // What a pane shows now: the request its frame answers (volume, labels), its notice, whether
    // it is stale, and the overlay boxes drawn (canvas px).
    paneView: (name) => {
        const pane = paneByName(name);
        if (!pane) return null;
        const c = pane.canvas;
        return {
            volumeId: pane.bitmap ? pane.shown?.volumeId ?? null : null,
            left: pane.shown?.left ?? [], right: pane.shown?.right ?? [],
            loading: pane.loading, stale: pane.stale,
            boxes: pane.boxes.map((b) => ({ x: b.x, y: b.y, w: b.w, h: b.h, text: b.text })),
            width: c.width, height: c.height, invert: Boolean(pane.invert),
        };
    },
    layoutCanvas,
    viewLink,
    get patient() { return patientShown && !patientHidden ? patientShown.text : ''; },
    get launch() { return launch; },
    // CSS-pixel centres of the editor's handles, relative to the page.
    tfHandles: () => {
        const r = $('tf').getBoundingClientRect();
        return editor.points.map((p) => {
            const s = editor.toScreen(p);
            return { x: r.left + s.x, y: r.top + s.y, value: p.x, opacity: p.a };
        });
    },
    camera: () => (state.camera ? cloneCamera(state.camera) : null),
};

// ---- start ------------------------------------------------------------------------------------

applyPaneNames();
applyLayout();
syncControls();
conn.open();
