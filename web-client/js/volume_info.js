// What a VolumeInfo (the daemon's description of a volume) says, as the page shows it: its size
// line, its title, and for a frame of a 4-D file which frame it is. The frames of a 4-D file loaded
// together (loadVolume with allFrames) are volumes of their own that share `frameGroup` (the id of
// their frame 0; docs/PROTOCOL.md); `frames`, `frame` and `frameGroup` may be absent when zero or
// empty, and 64-bit numbers come as strings.

const int = (x) => (x === undefined || x === null || x === '' ? 0 : Number(x));
export const frameIndex = (v) => int(v?.frame);                 // which frame of its file (0-based)
export const frameCount = (v) => Math.max(1, int(v?.frames));   // how many frames its file holds

// "frame 3/5" for a volume of a 4-D file, '' for a 3-D one.
export function frameLabel(v) {
    return v && frameCount(v) > 1 ? `frame ${frameIndex(v) + 1}/${frameCount(v)}` : '';
}

// The file's name without the daemon's " frame N" (the name of the frames after the first).
export function baseName(v) {
    return (v?.name || v?.id || '').replace(/ frame \d+$/, '');
}

// "181 × 217 × 181 · 1.00 × 1.00 × 1.00 mm · MR"
export function describe(v) {
    const d = (v.dims ?? []).map(Number);
    const s = v.spacing ?? {};
    const sp = [s.x, s.y, s.z].map((x) => Number(x ?? 0).toFixed(2)).join(' × ');
    return `${d.join(' × ')} · ${sp} mm${v.modality ? ` · ${v.modality}` : ''}`;
}

// "beating.nii · frame 3/5 — 24 × 24 × 24 · ..." for a frame of a group, else name and size.
export function volumeTitle(v) {
    if (v.frameGroup) return `${baseName(v)} · ${frameLabel(v)} — ${describe(v)}`;
    return `${v.name || v.id} — ${describe(v)}`;
}
