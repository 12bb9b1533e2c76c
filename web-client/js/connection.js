// The WebSocket session with the daemon (/ws, docs/PROTOCOL.md): JSON control messages, binary
// messages (frames: "SLF1" + uint32 LE header length + JSON header + image bytes; a rotation
// movie: "SLM1", the same layout with the MP4 file after the header), reconnection with
// exponential backoff, and update-to-frame latency bookkeeping.

const MAGIC = [0x53, 0x4c, 0x46, 0x31];        // "SLF1": a frame
const MOVIE_MAGIC = [0x53, 0x4c, 0x4d, 0x31];  // "SLM1": a movie file
const BACKOFF_FIRST_MS = 250;
const BACKOFF_MAX_MS = 5000;
const LATENCY_SAMPLES = 1000;
const STALL_MS = 20000;
const HEARTBEAT_MS = 2000;

// The magic of a binary message: 'SLF1' (a frame), 'SLM1' (a movie) or '' (anything else).
export function binaryKind(buffer) {
    const bytes = new Uint8Array(buffer, 0, Math.min(4, buffer.byteLength));
    const is = (magic) => bytes.length === 4 && magic.every((b, i) => bytes[i] === b);
    return is(MAGIC) ? 'SLF1' : is(MOVIE_MAGIC) ? 'SLM1' : '';
}

// Splits one binary message (magic, uint32 LE header length, JSON header, payload) into its header
// and payload bytes. Throws an Error naming the problem when the message is malformed.
function parseBinary(buffer, magic, what) {
    const bytes = new Uint8Array(buffer);
    const name = String.fromCharCode(...magic);
    if (bytes.length < 8) throw new Error(`${what} message too short (${bytes.length} bytes)`);
    for (let i = 0; i < 4; ++i) {
        if (bytes[i] !== magic[i]) throw new Error(`${what} message does not start with "${name}"`);
    }
    const headerLength = new DataView(buffer, bytes.byteOffset, 8).getUint32(4, true);
    if (headerLength > bytes.length - 8) {
        throw new Error(`${what} header length ${headerLength} exceeds the message (${bytes.length})`);
    }
    const text = new TextDecoder().decode(bytes.subarray(8, 8 + headerLength));
    const header = JSON.parse(text);
    if (typeof header !== 'object' || header === null) throw new Error(`${what} header is not JSON`);
    return { header, payload: bytes.subarray(8 + headerLength) };
}

// One frame message: its header (a Frame without `image`) and image bytes.
export function parseFrameMessage(buffer) {
    const { header, payload } = parseBinary(buffer, MAGIC, 'frame');
    return { header, image: payload };
}

// One movie message: its header (requestId, fileName, format, bytes, frames, width, height, fps,
// ms) and the file's bytes, which must be as many as the header says.
export function parseMovieMessage(buffer) {
    const { header, payload } = parseBinary(buffer, MOVIE_MAGIC, 'movie');
    const want = Number(header.bytes ?? payload.length);
    if (want !== payload.length) throw new Error(`movie of ${payload.length} bytes, the header says ${want}`);
    return { header, data: payload };
}

// Percentile (0..1) of a list of numbers; NaN when empty.
export function percentile(values, p) {
    if (values.length === 0) return NaN;
    const sorted = [...values].sort((a, b) => a - b);
    const idx = Math.min(sorted.length - 1, Math.max(0, Math.ceil(p * sorted.length) - 1));
    return sorted[idx];
}

export class Connection {
    constructor(url, { token = '' } = {}) {
        this.url = url;
        this.token = token;
        this.ws = null;
        this.handlers = new Map();
        this.attempt = 0;
        this.retryTimer = null;
        this.nextUpdateId = 1;
        this.pending = new Map();      // updateId (string) -> send time (ms)
        this.latencies = [];           // recent update-to-frame latencies (ms)
        this.connected = false;        // socket open and hello received
        this.closedByUser = false;
        this.everConnected = false;
        this.helloOnSocket = false;
        this.reconnected = false;
        this.reconnects = 0;          // connections after the first one
        this.lastReceived = 0;
        // Heartbeat: {"ping": {}} every HEARTBEAT_MS, answered at once by {"pong": {}} on the
        // daemon's I/O thread (docs/PROTOCOL.md). Browsers do not expose WebSocket ping frames, so
        // this is how the page tells a daemon that is alive but slow to render from one that is
        // gone. 'unknown' until the first answer; 'no' for a daemon without it.
        this.heartbeat = 'unknown';
        this.lastPong = 0;
        this.pingsOut = 0;
        setInterval(() => this.watch(), 2000);
        setInterval(() => this.ping(), HEARTBEAT_MS);
    }

    on(type, fn) {
        if (!this.handlers.has(type)) this.handlers.set(type, []);
        this.handlers.get(type).push(fn);
    }

    emit(type, detail) {
        for (const fn of this.handlers.get(type) ?? []) fn(detail);
    }

    open() {
        this.closedByUser = false;
        clearTimeout(this.retryTimer);
        this.retryTimer = null;
        let ws;
        try {
            ws = new WebSocket(this.url);
        } catch (err) {
            this.scheduleReconnect(String(err.message || err));
            return;
        }
        ws.binaryType = 'arraybuffer';
        this.ws = ws;
        this.helloOnSocket = false;
        this.emit('connecting', { url: this.url, attempt: this.attempt });
        ws.onopen = () => {
            if (this.token) this.sendRaw({ hello: { token: this.token } });
        };
        ws.onmessage = (ev) => {
            this.lastReceived = performance.now();
            this.receive(ev.data);
        };
        ws.onclose = (ev) => this.lost(ws, ev.reason || `code ${ev.code}`);
        ws.onerror = () => {
            // onclose follows and schedules the retry.
        };
    }

    // The socket is gone (closed, or silent while an update waits): report and retry.
    lost(ws, reason) {
        if (this.ws !== ws) return;
        this.ws = null;
        ws.onclose = ws.onmessage = ws.onopen = null;
        if (ws.readyState === WebSocket.OPEN || ws.readyState === WebSocket.CONNECTING) ws.close();
        const was = this.connected;
        this.connected = false;
        this.pending.clear();
        if (was) this.emit('disconnected', { reason });
        if (!this.closedByUser) this.scheduleReconnect(reason);
    }

    // A link that died without a close (a cable pulled, a laptop asleep) never fires onclose in
    // time: when an update has waited STALL_MS with nothing at all received, start over.
    watch() {
        if (!this.ws || !this.connected) return;
        const now = performance.now();
        // With a heartbeat, a silent socket is a dead one even when nothing else waits.
        if (this.heartbeat === 'yes' && this.pingsOut > 0 && now - this.lastReceived > STALL_MS) {
            this.lost(this.ws, 'no answer from the daemon');
            return;
        }
        if (this.pending.size === 0) return;
        const oldest = Math.min(...this.pending.values());
        if (now - oldest > STALL_MS && now - this.lastReceived > STALL_MS) {
            this.lost(this.ws, 'no answer from the daemon');
        }
    }

    ping() {
        if (!this.connected || this.heartbeat === 'no') return;
        if (this.sendRaw({ ping: {} })) this.pingsOut += 1;
    }

    close() {
        this.closedByUser = true;
        clearTimeout(this.retryTimer);
        if (this.ws) this.ws.close();
    }

    // Tries again now instead of waiting out the backoff.
    retryNow() {
        if (this.ws) return;
        this.attempt = 0;
        this.open();
    }

    scheduleReconnect(reason) {
        const delay = Math.min(BACKOFF_MAX_MS, BACKOFF_FIRST_MS * 2 ** this.attempt);
        this.attempt += 1;
        this.emit('retrying', { delayMs: delay, attempt: this.attempt, reason });
        clearTimeout(this.retryTimer);
        this.retryTimer = setTimeout(() => this.open(), delay);
    }

    receive(data) {
        if (typeof data === 'string') {
            let msg;
            try {
                msg = JSON.parse(data);
            } catch {
                this.emit('protocolError', { message: 'The server sent a text message that is not JSON.' });
                return;
            }
            if (msg.hello) {
                const h = msg.hello;
                if (h.tokenRequired && !h.authenticated) {
                    // With a token, our hello is on its way and an authenticated hello follows.
                    this.connected = false;
                    if (!this.token) this.emit('authRequired', h);
                    return;
                }
                const first = !this.helloOnSocket;
                this.helloOnSocket = true;
                this.connected = true;
                if (first) {
                    this.reconnected = this.everConnected;
                    if (this.everConnected) this.reconnects += 1;
                    this.everConnected = true;
                }
                this.attempt = 0;
                if (first) {
                    this.heartbeat = 'unknown';
                    this.pingsOut = 0;
                }
                this.emit('hello', { hello: h, reconnected: this.reconnected });
                if (first) this.ping();
            } else if (msg.pong) {
                this.heartbeat = 'yes';
                this.pingsOut = Math.max(0, this.pingsOut - 1);
                this.lastPong = performance.now();
            } else if (msg.error) {
                this.emit('error', msg.error);
            } else if (msg.volumes) {
                this.emit('volumes', msg.volumes);
            } else if (msg.volume) {
                this.emit('volume', msg.volume);
            } else if (msg.progress) {
                this.emit('progress', msg.progress);
            } else if (msg.probe) {
                this.emit('probe', msg.probe);
            } else if (msg.pick) {
                this.emit('pick', msg.pick);
            } else if (msg.roiStats) {
                this.emit('roiStats', msg.roiStats);
            } else if (msg.movieProgress) {
                this.emit('movieProgress', msg.movieProgress);
            } else if (msg.series) {
                this.emit('series', msg.series.series ?? []);
            } else if (msg.studyResults) {
                this.emit('studyResults', msg.studyResults);
            } else if (msg.seriesResults) {
                this.emit('seriesResults', msg.seriesResults);
            } else if (msg.thumbnail) {
                this.emit('thumbnail', msg.thumbnail);
            } else if (msg.seriesArrived) {
                this.emit('seriesArrived', msg.seriesArrived);
            }
            return;
        }
        if (binaryKind(data) === 'SLM1') {
            try {
                this.emit('movie', parseMovieMessage(data));
            } catch (err) {
                this.emit('protocolError', { message: `Bad movie from the server: ${err.message}.` });
            }
            return;
        }
        let frame;
        try {
            frame = parseFrameMessage(data);
        } catch (err) {
            this.emit('protocolError', { message: `Bad frame from the server: ${err.message}.` });
            return;
        }
        const h = frame.header;
        const updateId = h.updateId !== undefined ? String(h.updateId) : '';
        let latencyMs = null;
        const is3d = !h.pane || h.pane === '3d';
        if (is3d && updateId && this.pending.has(updateId)) {
            latencyMs = performance.now() - this.pending.get(updateId);
            // This update and every older one are answered or superseded (latest wins).
            const answered = BigInt(updateId);
            for (const id of this.pending.keys()) {
                if (BigInt(id) <= answered) this.pending.delete(id);
            }
            this.latencies.push(latencyMs);
            if (this.latencies.length > LATENCY_SAMPLES) this.latencies.shift();
        }
        this.emit('frame', { header: h, image: frame.image, latencyMs, bytes: data.byteLength });
    }

    sendRaw(msg) {
        if (!this.ws || this.ws.readyState !== WebSocket.OPEN) return false;
        this.ws.send(JSON.stringify(msg));
        return true;
    }

    // Sends a SceneUpdate; returns its id, or '' when the socket is not ready.
    sendUpdate(scene) {
        if (!this.connected) return '';
        const updateId = String(this.nextUpdateId++);
        if (this.sendRaw({ update: { updateId, scene } })) {
            this.pending.set(updateId, performance.now());
            return updateId;
        }
        return '';
    }

    // Sends a SliceRequest with a fresh update id (from the same counter); returns the id or ''.
    sendSlice(req) {
        if (!this.connected) return '';
        const updateId = String(this.nextUpdateId++);
        return this.sendRaw({ slice: { ...req, updateId } }) ? updateId : '';
    }

    send(msg) {
        return this.connected && this.sendRaw(msg);
    }

    // A request id from the counter of update and slice ids, so an error that echoes it as its
    // `updateId` is never taken for the answer to an update or a slice.
    nextRequestId() {
        return String(this.nextUpdateId++);
    }

    // Sets the token and sends it now (the daemon answers with an authenticated hello).
    authenticate(token) {
        this.token = token;
        if (this.ws && this.ws.readyState === WebSocket.OPEN) this.sendRaw({ hello: { token } });
        else this.retryNow();
    }

    // Bytes queued in the socket: callers skip interactive updates while the link is backed up.
    get buffered() {
        return this.ws ? this.ws.bufferedAmount : 0;
    }

    latencyStats() {
        return {
            count: this.latencies.length,
            p50: percentile(this.latencies, 0.5),
            p99: percentile(this.latencies, 0.99),
            last: this.latencies.length ? this.latencies[this.latencies.length - 1] : NaN,
        };
    }

    resetLatencies() {
        this.latencies = [];
    }
}
