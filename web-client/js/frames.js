// The frames of a 4-D file loaded together (loadVolume with allFrames): volumes of their own that
// share `frameGroup`, listed as one entry and shown one at a time. They are one study, so they
// share one view (volumes.js keeps it under the group). This module knows the frames of the shown
// group, and the details of those met on this connection (so switching frames needs no round trip
// once a frame has been shown); it steps and plays them and keeps the *Frames* control in line.
// For a frame of a 4-D file loaded alone it says what it is and offers to load the others.

import { $ } from './dom.js';
import { showError, toast } from './status.js';
import { frameCount, frameIndex } from './volume_info.js';

export class Frames {
    // cb: {show(v): shows frame `v` (a VolumeInfo) of the shown group with the same view,
    //      loadAll(v): loads the file of frame `v` (a VolumeInfo) again with every frame,
    //      loading() -> whether a load is under way, pathOf(id) -> the path the Load form loaded
    //      volume `id` from, or undefined}
    constructor(store, conn, render, cb) {
        Object.assign(this, { store, conn, render, cb });
        this.frameInfos = new Map();   // volume id -> VolumeInfo of a frame of a group
        this.framesAsked = new Set();  // frame ids asked for with getVolume, not answered yet
        this.pendingFrameId = '';      // the frame to show as soon as its details arrive
        this.openAfterBase = null;     // {id, baseId}: a frame to open once its group's frame 0 arrives
        // Play: the frames in a loop at the set rate.
        this.play = { timer: null, fps: 5, steps: 0, at: 0 };
        $('frames-slider').addEventListener('input', (e) => this.showAt(Number(e.target.value) - 1));
        $('frames-prev').addEventListener('click', () => this.step(-1));
        $('frames-next').addEventListener('click', () => this.step(1));
        $('frames-play').addEventListener('click', () => this.toggle());
        $('frames-fps').addEventListener('change', () => {
            $('frames-fps').value = String(this.rate());
            if (this.play.timer) this.start();
        });
        $('frames-load-all').addEventListener('click', () => {
            if (this.store.info) cb.loadAll(this.store.info);
        });
    }

    // ---- the groups ---------------------------------------------------------------------------

    // The listed volumes of a group in frame order (the shown one too, before the list knows it).
    members(group) {
        const { volumes, info } = this.store;
        const list = volumes.filter((v) => v.frameGroup === group);
        if (info?.frameGroup === group && !list.some((v) => v.id === info.id)) list.push(info);
        return list.sort((a, b) => frameIndex(a) - frameIndex(b));
    }

    // The group of the shown volume: its frames and the shown one's place among them; null for a
    // volume loaded alone.
    shownGroup() {
        const { info } = this.store;
        if (!info?.frameGroup) return null;
        const members = this.members(info.frameGroup);
        return { group: info.frameGroup, members, index: members.findIndex((v) => v.id === info.id) };
    }

    // ---- the frames' details ------------------------------------------------------------------

    ask(id) {
        if (this.framesAsked.has(id)) return;
        if (this.conn.send({ getVolume: { id } })) this.framesAsked.add(id);
    }

    asked(id) {
        return this.framesAsked.has(id);
    }

    // A getVolume answer, before volumes.js opens it: a frame asked for to be shown goes on with the
    // same view, and the group's frame 0 opens the frame that waited for it. Returns the volume to
    // open (the answer, or the frame that waited), or null when there is none.
    arrived(v, pendingVolumeId) {
        const { info } = this.store;
        this.framesAsked.delete(v.id);
        if (v.frameGroup) this.frameInfos.set(v.id, v);
        if (v.id === this.pendingFrameId) {
            this.pendingFrameId = '';
            if (info && v.frameGroup && info.frameGroup === v.frameGroup && !pendingVolumeId) this.cb.show(v);
            return null;
        }
        if (this.openAfterBase && v.id === this.openAfterBase.baseId) {
            const next = this.frameInfos.get(this.openAfterBase.id);
            this.openAfterBase = null;
            if (!next || (next.id !== pendingVolumeId && next.id !== this.store.state.volumeId)) return null;
            return next;
        }
        return v;
    }

    // Sets the store's groupBase for volume `v` about to be opened: every frame of a group is seen
    // through its frame 0's histogram and fitted presets. False while frame 0 is asked for (`v`
    // opens when it comes).
    useBase(v) {
        if (!v.frameGroup) {
            this.store.groupBase = null;
            return true;
        }
        const baseId = this.baseIdOf(v);
        const base = this.frameInfos.get(baseId);
        if (!base) {
            this.openAfterBase = { id: v.id, baseId };
            this.ask(baseId);
            return false;
        }
        this.store.groupBase = { group: v.frameGroup, info: base };
        return true;
    }

    // The id of the group's frame 0 (its id is the group's), or the first frame listed when the
    // list shows the group without it.
    baseIdOf(v) {
        const g = v.frameGroup;
        const listed = this.store.volumes.filter((x) => x.frameGroup === g);
        if (v.id === g || listed.length === 0 || listed.some((x) => x.id === g)) return g;
        return this.members(g)[0].id;
    }

    // The next frame's details before they are needed (play and the step buttons go that way).
    prefetch() {
        const g = this.shownGroup();
        const next = g && g.members.length > 1 ? g.members[(g.index + 1) % g.members.length] : null;
        if (next && !this.frameInfos.has(next.id)) this.ask(next.id);
    }

    // Another volume is being opened: no frame waits to be shown.
    cancelPending() {
        this.pendingFrameId = '';
    }

    // A new connection: volume details are asked for again (the daemon may have restarted).
    reset() {
        this.frameInfos.clear();
        this.framesAsked.clear();
        this.pendingFrameId = '';
        this.openAfterBase = null;
    }

    // A frame of the shown group is gone from the daemon: stop waiting for it. True when the
    // error was about one.
    errorArrived(e, pendingVolumeId) {
        if (e.code !== 'NOT_FOUND' || pendingVolumeId || !(this.pendingFrameId || this.openAfterBase)) return false;
        this.pendingFrameId = '';
        this.openAfterBase = null;
        this.framesAsked.clear();
        this.stop();
        showError('Frame not found.', `${e.message} The list is refreshed.`);
        this.conn.send({ listVolumes: {} });
        this.sync();
        return true;
    }

    // ---- stepping and playing -----------------------------------------------------------------

    // Shows frame `pos` (its place in the group, taken round the loop) of the shown group. The view
    // stays as it is: no pane is blanked, each keeps its frame until the new frame's own arrives.
    showAt(pos) {
        const g = this.shownGroup();
        if (!g || g.members.length === 0) return;
        const n = g.members.length;
        const target = g.members[((pos % n) + n) % n];
        if (target.id === this.store.state.volumeId) {
            this.pendingFrameId = '';
            this.sync();
            return;
        }
        const known = this.frameInfos.get(target.id);
        if (known) {
            this.pendingFrameId = '';
            this.cb.show(known);
            return;
        }
        this.pendingFrameId = target.id;
        this.ask(target.id);
        this.sync();
    }

    step(delta) {
        const { info } = this.store;
        const g = this.shownGroup();
        if (!g) {
            toast(info && frameCount(info) > 1 ? 'This frame was loaded alone: load its file again to get all its frames.'
                : 'This volume has one frame: frames need a 4-D file.');
            return;
        }
        const from = this.pendingFrameId ? g.members.findIndex((v) => v.id === this.pendingFrameId) : g.index;
        this.showAt(from + delta);
    }

    rate() {
        const v = Math.round(Number($('frames-fps').value));
        return Number.isFinite(v) && v > 0 ? Math.min(30, Math.max(1, v)) : 5;
    }

    // A step waits until the 3-D frame and the slice panes of the frame shown have arrived (or are
    // overdue), so a slow daemon slows the loop rather than piling up requests.
    start() {
        const g = this.shownGroup();
        if (!g) {
            this.step(0);   // says why there is nothing to play
            return;
        }
        if (g.members.length < 2) {
            toast('Only one frame of this file is loaded: there is nothing to play.');
            return;
        }
        this.stop();
        const { play } = this;
        play.fps = this.rate();
        play.steps = 0;
        play.at = performance.now();
        play.timer = setInterval(() => this.playStep(), 1000 / play.fps);
        this.sync();
    }

    stop() {
        if (!this.play.timer) return;
        clearInterval(this.play.timer);
        this.play.timer = null;
        this.sync();
    }

    toggle() {
        if (this.play.timer) this.stop();
        else this.start();
    }

    playStep() {
        const g = this.shownGroup();
        if (!g || g.members.length < 2) {
            this.stop();
            return;
        }
        // A refused frame holds the loop for a while after the step that asked for it.
        if (!this.conn.connected || this.pendingFrameId || !this.render.onScreen(this.play.at)) return;
        this.play.steps += 1;
        this.play.at = performance.now();
        this.showAt(g.index + 1);
    }

    // The test hook's view: the group ('' for a volume loaded alone), the shown frame's place in it
    // (0-based), how many, whether they play, and the frames' volume ids in order; the file's frame
    // index and count of the shown volume, the frame asked for and not shown yet, the rate and the
    // steps played.
    hook() {
        const { info } = this.store;
        const g = this.shownGroup();
        return {
            group: g?.group ?? '', index: g ? g.index : info ? 0 : -1, count: g ? g.members.length : info ? 1 : 0,
            playing: Boolean(this.play.timer), ids: g ? g.members.map((v) => v.id) : info ? [info.id] : [],
            frame: info ? frameIndex(info) : -1, frames: info ? frameCount(info) : 0,
            pending: this.pendingFrameId, fps: this.play.fps, steps: this.play.steps,
        };
    }

    // ---- the Frames control -------------------------------------------------------------------

    // A slider, the step buttons, Play/Pause and the rate for a grouped 4-D volume; for a frame of a
    // 4-D file loaded alone, what it is and how to get the others.
    sync() {
        const { info } = this.store;
        const g = this.shownGroup();
        $('frames').hidden = !g;
        if (g) this.syncGroup(g);
        const alone = !g && info && frameCount(info) > 1 ? info : null;
        $('frames-alone').hidden = !alone;
        if (alone) {
            const path = this.cb.pathOf(alone.id);
            $('frames-alone-text').textContent = `This volume holds frame ${frameIndex(alone) + 1} of the ` +
                `${frameCount(alone)} in its file, loaded alone. ` + (path
                ? `Load all frames loads ${path} again with every frame, to play them.`
                : 'The page does not know where the file is: load it again with Load above (which loads every frame) to play its frames.');
            $('frames-load-all').hidden = !path;
            $('frames-load-all').disabled = this.cb.loading();
        }
    }

    syncGroup(g) {
        const n = g.members.length;
        const shown = g.members[g.index] ?? this.store.info;
        const aim = this.pendingFrameId ? g.members.findIndex((v) => v.id === this.pendingFrameId) : g.index;
        const slider = $('frames-slider');
        slider.max = String(Math.max(1, n));
        if (document.activeElement !== slider || !this.pendingFrameId) slider.value = String(aim + 1);
        slider.setAttribute('aria-valuetext', `frame ${frameIndex(shown) + 1} of ${frameCount(shown)}`);
        $('frames-out').textContent = `frame ${frameIndex(shown) + 1} / ${frameCount(shown)}`;
        $('frames-note').textContent = n < frameCount(shown)
            ? `${n} of the file's ${frameCount(shown)} frames are loaded.` : '';
        $('frames-note').hidden = n >= frameCount(shown);
        for (const id of ['frames-prev', 'frames-next', 'frames-play', 'frames-slider']) $(id).disabled = n < 2;
        const playing = Boolean(this.play.timer);
        $('frames-play').setAttribute('aria-pressed', String(playing));
        $('frames-play').firstChild.textContent = playing ? 'Pause ' : 'Play ';
    }
}
