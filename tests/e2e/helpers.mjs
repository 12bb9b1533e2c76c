// Shared pieces of the browser tests: the real daemon (started and restarted on fixed ports with a
// temporary state dir), headless Chromium through playwright-core, PNG header checks, image digests.

import { spawn } from 'node:child_process';
import fs from 'node:fs';
import net from 'node:net';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

// playwright-core comes from npm (`npm ci` at the repository root; scripts/test.sh runs it).
async function loadPlaywright() {
    try {
        return await import('playwright-core');
    } catch (err) {
        throw new Error(`playwright-core is missing (${err.code || err.message}): run 'npm ci' at ` +
            'the repository root (scripts/test.sh does)');
    }
}

export const REPO = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '..', '..');
export const SERVER_BIN = path.resolve(REPO, process.env.SURLENS_SERVER_BIN || 'build/server/surlens-server');
export const CHROMIUM = process.env.SURLENS_CHROMIUM || '/usr/bin/chromium';
const CHROMIUM_ARGS = ['--no-sandbox', '--disable-gpu', '--disable-background-networking',
    '--disable-component-update', '--disable-sync', '--no-first-run', '--disable-quic'];

export const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

// A port nobody listens on right now (the daemon binds it a moment later).
export function freePort() {
    return new Promise((resolve, reject) => {
        const srv = net.createServer();
        srv.unref();
        srv.on('error', reject);
        srv.listen(0, '127.0.0.1', () => {
            const { port } = srv.address();
            srv.close(() => resolve(port));
        });
    });
}

async function waitForHttp(port, ms, proc) {
    const deadline = Date.now() + ms;
    let last = '';
    while (Date.now() < deadline) {
        if (proc.exitCode !== null) throw new Error(`surlens-server exited with ${proc.exitCode}`);
        try {
            const res = await fetch(`http://127.0.0.1:${port}/`);
            if (res.ok) return;
            last = `HTTP ${res.status}`;
        } catch (err) {
            last = String(err.cause?.code || err.message);
        }
        await sleep(100);
    }
    throw new Error(`surlens-server did not serve http://127.0.0.1:${port}/ within ${ms} ms (${last})`);
}

// The daemon on fixed ports; start() again after stop() comes back on the same ports and state.
export class Daemon {
    constructor({ httpPort, grpcPort, stateDir, demo = 'data/mricron/ch2.nii.gz', extra = [] }) {
        Object.assign(this, { httpPort, grpcPort, stateDir, demo, extra });
        this.proc = null;
        this.log = '';
    }

    async start() {
        if (!fs.existsSync(SERVER_BIN)) {
            throw new Error(`no daemon at ${SERVER_BIN}: build surlens-server or set SURLENS_SERVER_BIN`);
        }
        const args = [
            '--host', '127.0.0.1',
            '--grpc-port', String(this.grpcPort),
            '--http-port', String(this.httpPort),
            '--state-dir', this.stateDir,
            '--data-root', path.join(REPO, 'data'),
            '--web-root', path.join(REPO, 'web-client'),
            '--demo', path.resolve(REPO, this.demo),
            '--backend', 'cpu',
            ...this.extra,
        ];
        const proc = spawn(SERVER_BIN, args, { cwd: REPO, stdio: ['ignore', 'pipe', 'pipe'] });
        this.proc = proc;
        const keep = (d) => {
            this.log = (this.log + d.toString()).slice(-20000);
        };
        proc.stdout.on('data', keep);
        proc.stderr.on('data', keep);
        try {
            await waitForHttp(this.httpPort, 30000, proc);
        } catch (err) {
            err.message += `\n--- daemon log ---\n${this.log}`;
            throw err;
        }
    }

    // SIGKILL by default: the page must cope with a daemon that vanishes without a goodbye.
    async stop(signal = 'SIGKILL') {
        const proc = this.proc;
        if (!proc || proc.exitCode !== null || proc.signalCode !== null) return;
        const gone = new Promise((r) => proc.once('exit', r));
        proc.kill(signal);
        await Promise.race([gone, sleep(15000)]);
        if (proc.exitCode === null && proc.signalCode === null) {
            proc.kill('SIGKILL');
            await gone;
        }
        this.proc = null;
    }

    get url() {
        return `http://127.0.0.1:${this.httpPort}/`;
    }
}

export async function launchBrowser({ width = 1200, height = 760 } = {}) {
    if (!fs.existsSync(CHROMIUM)) {
        throw new Error(`Chromium is missing at ${CHROMIUM}: install the Debian package 'chromium' ` +
            '(scripts/setup.sh installs it), or set SURLENS_CHROMIUM');
    }
    const { chromium } = await loadPlaywright();
    const userDataDir = fs.mkdtempSync(path.join(os.tmpdir(), 'surlens-chromium-'));
    const context = await chromium.launchPersistentContext(userDataDir, {
        executablePath: CHROMIUM,
        headless: true,
        args: CHROMIUM_ARGS,
        viewport: { width, height },
        deviceScaleFactor: 1,
        acceptDownloads: true,
    });
    return {
        context,
        async close() {
            await context.close();
            fs.rmSync(userDataDir, { recursive: true, force: true });
        },
    };
}

// The ready condition most tests open the viewer with: the demo volume is shown (its histogram came).
export const demoVolumeReady = () => window.__surlens.info?.histogram?.counts?.length > 0;

// One daemon with a fresh state folder and one viewer page on it, for a describe() block: the page
// opens the viewer (`query` appended to its address, e.g. '?token=...') and waits for `ready` (a
// page function; null: no wait). With `data` (a function given a fresh folder), the test writes its
// fixtures there before the daemon starts, which then serves that folder as --data-root. close()
// closes the browser, stops the daemon, removes the folders and fails when the page threw an
// uncaught error (a failed start closes what it started and rethrows).
export async function openViewer({ name, demo, extra = [], data, httpPort, grpcPort, query = '', width, height,
    ready = demoVolumeReady, readyWhat = 'the demo volume', readyTimeout = 60000 }) {
    const tempDir = (what) => fs.mkdtempSync(path.join(os.tmpdir(), `surlens-e2e-${name}-${what}`));
    const stateDir = tempDir('');
    const dataDir = data ? tempDir('data-') : null;
    const daemon = new Daemon({
        httpPort: httpPort ?? await freePort(), grpcPort: grpcPort ?? await freePort(), stateDir, demo,
        extra: dataDir ? ['--data-root', dataDir, ...extra] : extra,
    });
    const pageErrors = [];
    const session = {
        daemon, stateDir, dataDir, pageErrors, browser: null, page: null,
        async close() {
            await session.browser?.close();
            await daemon.stop('SIGTERM');
            fs.rmSync(stateDir, { recursive: true, force: true });
            if (dataDir) fs.rmSync(dataDir, { recursive: true, force: true });
            if (pageErrors.length) throw new Error(`uncaught errors in the page: ${pageErrors.join('; ')}`);
        },
    };
    try {
        if (data) await data(dataDir);
        await daemon.start();
        session.browser = await launchBrowser({ width, height });
        session.page = await session.browser.context.newPage();
        session.page.on('pageerror', (e) => pageErrors.push(e.message));
        await session.page.goto(`${daemon.url}${query}`);
        if (ready) await waitFor(session.page, ready, undefined, readyTimeout, readyWhat);
    } catch (err) {
        await session.close().catch(() => {});
        throw err;
    }
    return session;
}

// ---- page plumbing shared by the tests -----------------------------------------------------------

// The slice panes of the default layout and the slot each one is in.
export const SLICES = ['axial', 'coronal', 'sagittal'];
export const SLICE_SLOTS = { axial: 0, coronal: 1, sagittal: 2 };

// The canvas (a selector) of slice pane `name`, in the slot `slots` gives it.
export const sliceCanvas = (name, slots = SLICE_SLOTS) => `.pane-slice[data-slot="${slots[name]}"] canvas`;

// A copy of the page's view state (window.__surlens.state).
export const viewState = (page) => page.evaluate(() => JSON.parse(JSON.stringify(window.__surlens.state)));

// A shortcut key with the focus on the page itself (not in a form control or a pane).
export async function pressKey(page, k) {
    await page.evaluate(() => document.activeElement?.blur());
    await page.keyboard.press(k);
}

// Every pane shows a decoded frame answering the newest request: the 3-D still frame (within
// `timeout`), then each slice pane of `panes` (within `sliceTimeout` each).
export async function settle(page, { panes = SLICES, timeout = 90000, sliceTimeout = timeout } = {}) {
    await stillDigest(page, timeout);
    for (const p of panes) await sliceDigest(page, p, sliceTimeout);
}

// Width and height from a PNG's IHDR; throws when the signature or the first chunk is wrong.
export function pngSize(buf) {
    const sig = [0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a];
    if (buf.length < 33) throw new Error(`PNG too short (${buf.length} bytes)`);
    sig.forEach((b, i) => {
        if (buf[i] !== b) throw new Error('not a PNG signature');
    });
    if (buf.readUInt32BE(8) !== 13 || buf.toString('latin1', 12, 16) !== 'IHDR') {
        throw new Error('the first PNG chunk is not a 13-byte IHDR');
    }
    return { width: buf.readUInt32BE(16), height: buf.readUInt32BE(20) };
}

// Mean absolute difference of two RGB digests (0..255 per channel).
export function meanAbsDiff(a, b) {
    if (!a || !b || a.length !== b.length) throw new Error('digests differ in size');
    let s = 0;
    for (let i = 0; i < a.length; ++i) s += Math.abs(a[i] - b[i]);
    return s / a.length;
}

export function spread(d) {
    return Math.max(...d) - Math.min(...d);
}

// Polls fn() inside the page until it returns a truthy value.
export async function waitFor(page, fn, arg, timeout = 20000, what = 'condition') {
    try {
        const handle = await page.waitForFunction(fn, arg, { timeout, polling: 50 });
        return await handle.jsonValue();
    } catch (err) {
        const snap = await page.evaluate(() => ({
            connected: window.__surlens?.connected,
            counts: window.__surlens?.debug.counts,
            frame3d: window.__surlens?.debug.frames['3d'],
            lastUpdateId: window.__surlens?.debug.lastUpdateId,
            errors: window.__surlens?.debug.errors,
        })).catch(() => ({}));
        throw new Error(`timed out waiting for ${what}: ${err.message}\npage: ${JSON.stringify(snap)}`);
    }
}

// Resolves when `pane` shows (decoded) the slice answering the newest request sent for it.
export async function sliceDigest(page, pane, timeout = 20000) {
    await waitFor(page, (p) => {
        const s = window.__surlens;
        const f = s.debug.frames[p];
        const id = s.debug.lastSliceId[p];
        return !s.slicesPending() && f && id && f.updateId === id && s.decodedSeq(p) === f.sequence;
    }, pane, timeout, `the ${pane} slice answering the last request`);
    return digestOf(page, pane);
}

// An RGB digest of the last decoded frame of `pane`, once that frame is on screen.
export async function digestOf(page, pane) {
    for (let i = 0; i < 50; ++i) {
        const d = await page.evaluate((p) => window.__surlens.digest(p), pane);
        if (d) return d;
        await sleep(50);
    }
    throw new Error(`no decoded frame in pane ${pane}`);
}

// Waits until the 3-D pane shows (decoded: decoding is asynchronous) the still frame answering
// the newest update sent. One condition, checked as a whole on every poll: a frame remembered
// from an earlier poll may never be drawn (a reconnect in between restarts the daemon's
// sequence numbers and drops what was being decoded), while the frame that replaced it is.
export async function stillDigest(page, timeout = 30000) {
    const f = await waitFor(page, () => {
        const s = window.__surlens;
        const d = s.debug;
        const shown = d.frames['3d'];
        return !s.pending() && shown && d.lastUpdateId && shown.updateId === d.lastUpdateId
            && shown.quality !== 'QUALITY_INTERACTIVE' && s.decodedSeq('3d') === shown.sequence
            ? shown : null;
    }, undefined, timeout, 'the still frame answering the last update, decoded');
    return { frame: f, digest: await digestOf(page, '3d') };
}

export function screenshotDir() {
    const dir = process.env.SURLENS_E2E_SCREENSHOTS;
    if (!dir) return null;
    const abs = path.resolve(REPO, dir);
    fs.mkdirSync(abs, { recursive: true });
    return abs;
}

// ---- synthetic volumes and patient-space geometry (measure, slab and movie tests) --------------

const META_TYPES = {
    u8: ['MET_UCHAR', 1, 'setUint8'], i16: ['MET_SHORT', 2, 'setInt16'], f32: ['MET_FLOAT', 4, 'setFloat32'],
};

// Writes a MetaImage (.mha, the voxels after the header) that the daemon reads: `values(i, j, k)`
// gives each voxel; `axes` are the directions (LPS) of index axes i, j, k (ITK's TransformMatrix
// rows), `origin` the centre of voxel 0 (Offset), `modality` 'CT', 'MR' or ''. Returns the path.
export function writeMetaImage(file, { dims, spacing, origin = [0, 0, 0], axes = [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
    type = 'i16', modality = '', values }) {
    const [name, size, set] = META_TYPES[type];
    const [ni, nj, nk] = dims;
    const buf = Buffer.alloc(ni * nj * nk * size);
    const view = new DataView(buf.buffer, buf.byteOffset, buf.byteLength);
    let o = 0;
    for (let k = 0; k < nk; ++k) {
        for (let j = 0; j < nj; ++j) {
            for (let i = 0; i < ni; ++i, o += size) {
                if (size === 1) view[set](o, values(i, j, k));
                else view[set](o, values(i, j, k), true);
            }
        }
    }
    const num = (v) => v.map((x) => Number(x.toPrecision(15))).join(' ');
    const header = [
        'ObjectType = Image', 'NDims = 3', 'BinaryData = True', 'BinaryDataByteOrderMSB = False',
        'CompressedData = False', `TransformMatrix = ${num(axes.flat())}`, `Offset = ${num(origin)}`,
        `ElementSpacing = ${num(spacing)}`, `DimSize = ${dims.join(' ')}`,
        ...(modality ? [`Modality = MET_MOD_${modality}`] : []),
        `ElementType = ${name}`, 'ElementDataFile = LOCAL', '',
    ].join('\n');
    fs.mkdirSync(path.dirname(file), { recursive: true });
    fs.writeFileSync(file, Buffer.concat([Buffer.from(header, 'latin1'), buf]));
    return file;
}

// A small deterministic random generator (mulberry32): the same fixture on every run.
export function seeded(seed) {
    let a = seed >>> 0;
    return () => {
        a = (a + 0x6d2b79f5) >>> 0;
        let t = a;
        t = Math.imul(t ^ (t >>> 15), t | 1);
        t ^= t + Math.imul(t ^ (t >>> 7), t | 61);
        return ((t ^ (t >>> 14)) >>> 0) / 4294967296;
    };
}

export const vdot = (u, v) => u[0] * v[0] + u[1] * v[1] + u[2] * v[2];

// Patient position (LPS mm) of voxel (i, j, k) of a VolumeInfo (proto JSON).
export function voxelLps(info, i, j, k) {
    const o = ['x', 'y', 'z'].map((a) => Number(info.origin?.[a] ?? 0));
    const sp = ['x', 'y', 'z'].map((a) => Number(info.spacing[a]));
    const ax = (info.axes ?? [{ x: 1 }, { y: 1 }, { z: 1 }]).map((v) => [Number(v.x ?? 0), Number(v.y ?? 0), Number(v.z ?? 0)]);
    return [0, 1, 2].map((a) => o[a] + ax[0][a] * sp[0] * i + ax[1][a] * sp[1] * j + ax[2][a] * sp[2] * k);
}

// The bounds' centre of the voxel centres (as js/camera.js volumeBounds).
export function boundsCentre(info) {
    const d = info.dims.map(Number);
    const lo = [Infinity, Infinity, Infinity];
    const hi = [-Infinity, -Infinity, -Infinity];
    for (let c = 0; c < 8; ++c) {
        const p = voxelLps(info, c & 1 ? d[0] - 1 : 0, c & 2 ? d[1] - 1 : 0, c & 4 ? d[2] - 1 : 0);
        for (let a = 0; a < 3; ++a) {
            lo[a] = Math.min(lo[a], p[a]);
            hi[a] = Math.max(hi[a], p[a]);
        }
    }
    return lo.map((l, a) => (l + hi[a]) / 2);
}

// Where patient point P lies in a slice pane `w` × `h` px whose plane is `plane`
// (window.__surlens.slicePlane): px from the pane's top-left corner, as the crosshair maps it.
export function planePixel(plane, P, w, h) {
    const mm = plane.fov / h;
    const d = P.map((v, a) => v - plane.centre[a]);
    return [w / 2 + vdot(d, plane.right) / mm, h / 2 - vdot(d, plane.up) / mm];
}

// A view link of the viewer at `url` whose state is `compact` (the fields js/state.js encodeHash
// writes: v, c, ce, pn, l, wl, ...).
export function viewLinkFor(url, compact) {
    return `${url}#s=${Buffer.from(JSON.stringify(compact), 'utf8').toString('base64url')}`;
}

// Opens `pathUnderRoot` with the page's Load form; resolves with the new volume's id once shown.
export async function loadVolume(page, pathUnderRoot, { timeout = 120000, what = `${pathUnderRoot} to open` } = {}) {
    const before = await page.evaluate(() => window.__surlens.state.volumeId);
    await page.fill('#load-path', pathUnderRoot);
    await page.click('#load-form button[type=submit]');
    return waitFor(page, (v) => {
        const s = window.__surlens;
        return s.state.volumeId !== v && s.info?.id === s.state.volumeId ? s.state.volumeId : null;
    }, before, timeout, what);
}

// Writes an uncompressed 4-D NIfTI-1 file (.nii: the 348-byte header, 4 bytes of no extension,
// then the voxels at vox_offset 352) of uint8 voxels: `dims` [ni, nj, nk, nt], `spacing` [x, y, z]
// mm, `values(i, j, k, t)` each voxel. No qform or sform (codes 0): the daemon then places it by
// the spacing alone, as NIfTI's "method 1" does. Returns the path.
export function writeNifti4d(file, { dims, spacing = [1, 1, 1], values }) {
    const [ni, nj, nk, nt] = dims;
    const header = Buffer.alloc(352);
    header.writeInt32LE(348, 0);                  // sizeof_hdr
    header.write('r', 38, 'latin1');              // regular
    [4, ni, nj, nk, nt, 1, 1, 1].forEach((d, n) => header.writeInt16LE(d, 40 + 2 * n));   // dim
    header.writeInt16LE(2, 70);                   // datatype: DT_UINT8
    header.writeInt16LE(8, 72);                   // bitpix
    [1, ...spacing, 1, 1, 1, 1].forEach((p, n) => header.writeFloatLE(p, 76 + 4 * n));   // pixdim (qfac 1, dt 1 s)
    header.writeFloatLE(352, 108);                // vox_offset
    header.writeFloatLE(1, 112);                  // scl_slope
    header.writeFloatLE(0, 116);                  // scl_inter
    header.writeUInt8(10, 123);                   // xyzt_units: mm and s
    header.writeInt16LE(0, 252);                  // qform_code
    header.writeInt16LE(0, 254);                  // sform_code
    header.write('n+1\0', 344, 'latin1');         // magic
    const data = Buffer.alloc(ni * nj * nk * nt);
    let o = 0;
    for (let t = 0; t < nt; ++t) {
        for (let k = 0; k < nk; ++k) {
            for (let j = 0; j < nj; ++j) {
                for (let i = 0; i < ni; ++i) data[o++] = values(i, j, k, t);
            }
        }
    }
    fs.mkdirSync(path.dirname(file), { recursive: true });
    fs.writeFileSync(file, Buffer.concat([header, data]));
    return file;
}
