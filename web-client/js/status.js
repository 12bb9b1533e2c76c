// What the page tells the user about itself: the error banner and the toast (any module may call
// showError, hideError and toast), the top bar's connection line with the token prompt and *Retry
// now*, the status line under the views (FPS, latency, quality, frame size, render time, backend,
// mesh), and the 3-D pane's badge.

import { $ } from './dom.js';

// ---- the error banner and the toast -----------------------------------------------------------

let errorTag = '';

// `actions`: [{label, fn}] buttons after the message; `tag`: hideError(tag) hides only this one.
export function showError(title, message, actions = [], tag = '') {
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

export function hideError(tag) {
    if (tag && errorTag !== tag) return;
    $('error').hidden = true;
}

let toastTimer = null;
export function toast(text) {
    const t = $('toast');
    t.textContent = text;
    t.hidden = false;
    clearTimeout(toastTimer);
    toastTimer = setTimeout(() => { t.hidden = true; }, 3000);
}

// What the status line says about a frame's quality. Interactive frames on a link too slow for
// them come with a lower JPEG quality (and further down a smaller render) and the link the daemon
// measured (FrameStats.linkMbit, docs/PROTOCOL.md); the still that follows is never reduced.
// A still of a view that asked for an accuracy (`target`, PSNR dB) says what the daemon's
// calibration promises for it (FrameStats.estimatedPsnrDb, targetMet).
function qualityText(kind, stats, target) {
    if (kind === 'refining') return 'refining (full-resolution first pass)';
    if (kind === 'still' && target > 0) {
        const est = Number(stats.estimatedPsnrDb ?? 0);
        const promise = est > 0 ? ` (calibrated ≥ ${est.toFixed(1)} dB)` : '';
        return stats.targetMet ? `still, ≥ ${target} dB${promise}`
            : `still, ${target} dB not reachable: most accurate used${promise}`;
    }
    const mbit = Number(stats.linkMbit ?? 0);
    const video = kind === 'interactive' && stats.h264Crf ? ', H.264' : '';
    if (kind !== 'interactive' || !(mbit > 0)) return `${kind}${video}`;
    const q = stats.jpegQuality ? `, JPEG quality ${stats.jpegQuality}` : stats.h264Crf ? `, H.264 CRF ${stats.h264Crf}` : '';
    return `interactive, fitted to a ${mbit.toFixed(1)} Mbit/s link${q}`;
}

// ---- the connection line and the status line ------------------------------------------------------

export class StatusBar {
    // conn: the Connection; viewer: the panes' container (dimmed while offline).
    constructor(conn, viewer) {
        this.conn = conn;
        this.viewer = viewer;
        // The connection's own line; `transient` texts (waiting for an overdue answer) are shown
        // over it, and it comes back when they clear.
        this.connBase = { text: 'Connecting…', cls: '' };
        this.connAgainTimer = null;
        this.overdueShown = false;
        this.quality3d = '';      // the shown 3-D frame's quality, for the badge
        this.frameTimes = [];     // arrival times of 3-D frames (fps)
        setInterval(() => {
            const now = performance.now();
            while (this.frameTimes.length && now - this.frameTimes[0] > 1000) this.frameTimes.shift();
            $('st-fps').textContent = String(this.frameTimes.length);
        }, 500);
        conn.on('connecting', () => {
            if (!conn.everConnected) this.setConn('Connecting…', '');
        });
        conn.on('authRequired', () => this.askToken());
        conn.on('disconnected', () => viewer.classList.add('offline'));
        conn.on('retrying', ({ delayMs, attempt }) => {
            this.setConn(`Disconnected — reconnecting in ${(delayMs / 1000).toFixed(1)} s (attempt ${attempt})`, 'bad');
            $('conn-retry').hidden = false;
            viewer.classList.add('offline');
        });
        $('conn-retry').addEventListener('click', () => conn.retryNow());
        $('error-close').addEventListener('click', () => hideError());
    }

    setConn(text, cls, transient = false) {
        if (!transient) {
            this.connBase = { text, cls };
            this.overdueShown = false;   // overdue() puts the waiting line back while it holds
        }
        const el = $('conn');
        el.textContent = text;
        el.className = `conn ${cls}`;
    }

    // The daemon's hello: connected (again), "Connected again" for 4 s.
    connected(hello, reconnected) {
        this.setConn(`Connected${reconnected ? ' again' : ''}`, 'ok');
        clearTimeout(this.connAgainTimer);
        if (reconnected) {
            this.connAgainTimer = setTimeout(() => {
                if (this.conn.connected && this.connBase.text === 'Connected again') this.setConn('Connected', 'ok');
            }, 4000);
        }
        $('conn-retry').hidden = true;
        this.viewer.classList.remove('offline');
        $('st-backend').textContent = hello.backend || '–';
    }

    // The daemon needs a token and the page has none: ask for it in the banner.
    askToken() {
        this.setConn('Token needed', 'bad');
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
            this.conn.authenticate(token);
        });
        input.addEventListener('keydown', (e) => { if (e.key === 'Enter') go.click(); });
        showError('This daemon needs an access token.', 'Enter the token you were given:', []);
        $('error-actions').replaceChildren(input, go);
        input.focus();
    }

    // What to add to the daemon's error sentence. A refused token is forgotten, so the next
    // connection asks for the right one.
    adviceFor(e) {
        const code = e.code || 'ERROR';
        if (code === 'UNAUTHENTICATED' || code === 'PERMISSION_DENIED') {
            sessionStorage.removeItem('surlens-token');
            this.conn.token = '';
            return ' Enter the right token when asked, or open this page with ?token=YOUR_TOKEN.';
        }
        if (code === 'RESOURCE_EXHAUSTED') return ' Try a smaller window or the 2×2 layout.';
        return '';
    }

    // The oldest overdue answer has waited `oldestMs` (0: none is overdue). The top bar says so,
    // with the heartbeat telling a silent daemon from a slow frame, until the answer comes.
    overdue(oldestMs) {
        if (oldestMs) {
            const secs = Math.floor(oldestMs / 1000);
            // A pong that came after the oldest wait began: the daemon is there, the frame is slow.
            const alive = this.conn.heartbeat === 'yes' && this.conn.lastPong > performance.now() - oldestMs;
            this.setConn(`Waiting for the server… (${alive ? `it answers, but no frame for ${secs} s`
                : `no answer for ${secs} s`})`, 'warn', true);
            this.overdueShown = true;
        } else if (this.overdueShown) {
            this.overdueShown = false;
            this.setConn(this.connBase.text, this.connBase.cls);
        }
    }

    // The 3-D pane's badge: the shown frame's quality, or why there is no current frame.
    setBadge(kind, label) {
        const badge = $('badge');
        const text = label ?? { stale: 'waiting for the server…', loading: 'loading', refining: 'refining…' }[kind] ?? kind;
        badge.textContent = text;
        badge.className = `badge ${kind}`;
    }

    // The badge of a 3-D pane that is `late` (overdue) or still `loading`, else the frame's quality.
    badge3d(late, loading) {
        if (late) this.setBadge('stale');
        else if (loading) this.setBadge('loading');
        else if (this.quality3d) this.setBadge(this.quality3d);
    }

    // A 3-D frame arrived: `kind` 'interactive', 'refining' or 'still'; `stale`: the pane is marked
    // overdue (its badge stays so).
    // `target`: the still accuracy the view asked for (PSNR dB; 0: none).
    frame3d(header, latencyMs, bytes, kind, stale, target = 0) {
        this.frameTimes.push(performance.now());
        const s = header.stats ?? {};
        const slowLink = kind === 'interactive' && Number(s.linkMbit ?? 0) > 0;
        if (!stale) this.setBadge(kind, slowLink ? 'interactive (slow link)' : undefined);
        $('st-quality').textContent = qualityText(kind, s, target);
        $('st-size').textContent = `${header.width}×${header.height}, ${(bytes / 1024).toFixed(1)} KiB`;
        if (s.renderMs !== undefined) $('st-render').textContent = `${Number(s.renderMs).toFixed(0)} ms`;
        if (s.backend) $('st-backend').textContent = s.backend;
        if (latencyMs !== null) {
            const st = this.conn.latencyStats();
            $('st-latency').textContent = `${latencyMs.toFixed(0)} ms (p50 ${st.p50.toFixed(0)})`;
        }
        this.quality3d = kind;
    }

    // The status line's Mesh field (js/mesh.js).
    mesh(text) {
        $('st-mesh').textContent = text;
    }
}
