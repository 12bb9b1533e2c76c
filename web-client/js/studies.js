// The studies panel (docs/PACS.md): search the PACS and the daemon's archive, expand a study into
// its series with a thumbnail the daemon renders (a MIP), load a series with a click; studies
// pushed to the daemon appear while the page is open. Also the launch link
// (?StudyInstanceUID=…&SeriesInstanceUID=…) and the patient header.
//
// Patient fields come only to authenticated sessions (the daemon strips them otherwise); this page
// shows what it gets and keeps none of it beyond the page (nothing in storage or the URL).

// ---- DICOM values shown readably ----------------------------------------------------------------

// "Doe^Jane^M^Dr^" (family^given^middle^prefix^suffix; '=' separates alphabetic, ideographic and
// phonetic groups) -> "Doe, Jane M". Only the first (alphabetic) group is shown.
export function formatPersonName(pn) {
    const group = String(pn ?? '').split('=')[0];
    const [family = '', given = '', middle = '', prefix = '', suffix = ''] = group.split('^').map((x) => x.trim());
    const first = [prefix, given, middle].filter(Boolean).join(' ');
    let out = family && first ? `${family}, ${first}` : family || first;
    if (suffix) out += `, ${suffix}`;
    return out;
}

// "20240131" -> "2024-01-31"; anything else as given.
export function formatDicomDate(d) {
    const m = /^(\d{4})(\d{2})(\d{2})$/.exec(String(d ?? '').trim());
    return m ? `${m[1]}-${m[2]}-${m[3]}` : String(d ?? '');
}

function parseDate(d) {
    const m = /^(\d{4})(\d{2})(\d{2})$/.exec(String(d ?? '').trim());
    if (!m) return null;
    return { y: Number(m[1]), m: Number(m[2]), d: Number(m[3]) };
}

// The age at the study (DICOM's AS style, spoken): "54 y", "7 mo", "12 d"; '' when a date is
// missing or the birth date follows the study.
export function ageAt(birth, study) {
    const b = parseDate(birth);
    const s = parseDate(study);
    if (!b || !s) return '';
    let months = (s.y - b.y) * 12 + (s.m - b.m);
    if (s.d < b.d) months -= 1;
    if (months < 0) return '';
    if (months >= 24) return `${Math.floor(months / 12)} y`;
    if (months >= 1) return `${months} mo`;
    const days = Math.round((Date.UTC(s.y, s.m - 1, s.d) - Date.UTC(b.y, b.m - 1, b.d)) / 86400000);
    return days >= 0 ? `${days} d` : '';
}

// The patient header's parts for a volume's DicomIdentity (null when there is nothing to show).
export function patientHeader(dicom) {
    if (!dicom) return null;
    const name = formatPersonName(dicom.patientName);
    const id = dicom.patientId ?? '';
    const sex = dicom.patientSex ?? '';
    const age = ageAt(dicom.patientBirthDate, dicom.studyDate);
    const date = formatDicomDate(dicom.studyDate);
    if (!name && !id && !sex && !age && !date) return null;
    const parts = [];
    if (name) parts.push(name);
    if (id) parts.push(`ID ${id}`);
    if (sex || age) parts.push([sex, age].filter(Boolean).join(' '));
    if (date) parts.push(`Study ${date}`);
    return { name, id, sex, age, date, text: parts.join(' · ') };
}

// The patient header in the top bar: name, ID, sex and age, study date of a DICOM volume, as
// clinical viewers show them; hidden on request (screenshots, teaching), the choice remembered in
// this browser (localStorage). Hidden, they are left out of the layout PNG too.
export class PatientHeader {
    // span: where the text goes; toggle: the Hide/Show patient button; volume() -> the shown
    // VolumeInfo.
    constructor(span, toggle, volume) {
        Object.assign(this, { span, toggle });
        this.hidden = localStorage.getItem('surlens-hide-patient') === '1';
        this.shown = null;   // patientHeader() of the shown volume, or null
        toggle.addEventListener('click', () => {
            this.hidden = !this.hidden;
            try {
                localStorage.setItem('surlens-hide-patient', this.hidden ? '1' : '0');
            } catch { /* storage off: the choice holds for this page */ }
            this.show(volume());
        });
    }

    show(v) {
        const { span, toggle } = this;
        this.shown = patientHeader(v?.dicom);
        toggle.hidden = !this.shown;
        toggle.setAttribute('aria-pressed', String(this.hidden));
        toggle.textContent = this.hidden ? 'Show patient' : 'Hide patient';
        span.hidden = !this.shown || this.hidden;
        span.textContent = this.text;
        span.title = span.textContent;
    }

    // The header's text while it is shown, else ''.
    get text() {
        return this.shown && !this.hidden ? this.shown.text : '';
    }
}

// The series a study opens with when the launch link names none: the largest image series (most
// images), as the folder chooser prefers; non-image series (SR, KO, PR, SEG, RT objects, ...) only
// when nothing else.
const NON_IMAGE = new Set(['SR', 'KO', 'PR', 'DOC', 'REG', 'SEG', 'RTSTRUCT', 'RTPLAN', 'RTDOSE', 'RTRECORD', 'PLAN']);
export function bestSeries(series) {
    const list = [...(series ?? [])];
    const images = list.filter((s) => !NON_IMAGE.has(String(s.modality ?? '').toUpperCase()));
    const pool = images.length ? images : list;
    pool.sort((a, b) => Number(b.instances ?? 0) - Number(a.instances ?? 0));
    return pool[0] ?? null;
}

// ---- the panel ------------------------------------------------------------------------------------

const THUMB_SIZE = 96;
const THUMB_ID_BASE = 1e12;   // thumbnail request ids, apart from the views' update ids

function el(tag, props = {}, ...children) {
    const e = document.createElement(tag);
    for (const [k, v] of Object.entries(props)) {
        if (k === 'class') e.className = v;
        else if (k === 'dataset') Object.assign(e.dataset, v);
        else if (k in e) e[k] = v;
        else e.setAttribute(k, v);
    }
    e.append(...children);
    return e;
}

export class StudiesPanel {
    // conn: the Connection; load(request): starts a load (loadVolume with studyUid, seriesUid);
    // onError(title, message); button: the top bar's button that opens and closes the panel.
    constructor(root, { conn, load, onError, button }) {
        this.root = root;
        this.button = button;
        this.conn = conn;
        this.load = load;
        this.onError = onError;
        this.form = root.querySelector('form');
        this.tbody = root.querySelector('tbody');
        this.status = root.querySelector('.studies-status');
        this.searching = false;
        this.searchAgain = false;
        this.searched = false;
        this.lastQuery = null;
        this.studies = [];
        this.expanded = new Map();     // study UID -> {series: [...] | null, row}
        this.seriesQueue = [];          // study UIDs waiting for their series list
        this.seriesAsked = '';          // study UID whose list is on its way
        this.thumbs = new Map();        // series UID -> {state, img, note}
        this.thumbQueue = [];           // {study, series}
        this.thumbInFlight = null;      // {id, study, series}
        this.thumbSeq = 0;
        this.fresh = new Set();
        this.launching = '';            // study UID of a launch link waiting for its series         // study UIDs that arrived while the page was open
        this.arrivalTimer = null;
        this.form.addEventListener('submit', (e) => {
            e.preventDefault();
            this.search();
        });
        button.addEventListener('click', () => this.show(!this.open));
        root.querySelector('#studies-close').addEventListener('click', () => this.show(false));
    }

    get open() { return !this.root.hidden; }

    show(open) {
        this.root.hidden = !open;
        this.button.setAttribute('aria-pressed', String(open));
        if (open && !this.searched) this.search();
        if (open) this.form.querySelector('input')?.focus();
    }

    query() {
        const f = this.form.elements;
        const date = (v) => String(v ?? '').replace(/-/g, '');
        const q = {
            patientName: f['q-name'].value.trim(),
            patientId: f['q-id'].value.trim(),
            accessionNumber: f['q-accession'].value.trim(),
            studyDateFrom: date(f['q-from'].value),
            studyDateTo: date(f['q-to'].value),
            modality: f['q-modality'].value,
        };
        for (const k of Object.keys(q)) if (!q[k]) delete q[k];
        return q;
    }

    search() {
        this.lastQuery = this.query();
        this.searched = true;
        if (this.searching) {
            this.searchAgain = true;
            return;
        }
        if (!this.conn.send({ searchStudies: this.lastQuery })) {
            this.setStatus('Not connected: the search runs once the connection is back.', 'bad');
            return;
        }
        this.searching = true;
        this.setStatus('Searching…');
    }

    setStatus(text, cls = '') {
        this.status.textContent = text;
        this.status.className = `studies-status ${cls}`;
    }

    // ServerMessage.study_results
    studiesArrived(r) {
        this.searching = false;
        if (this.searchAgain) {
            this.searchAgain = false;
            this.search();
            return;
        }
        this.studies = r.studies ?? [];
        const warnings = r.warnings ?? [];
        const n = this.studies.length;
        this.setStatus(`${n} stud${n === 1 ? 'y' : 'ies'}${warnings.length ? ` — ${warnings.join(' ')}` : ''}`,
            warnings.length ? 'warn' : '');
        this.render();
        this.nextSeries();
    }

    // The launch link: opens `series` of `study`, or with no series the study's best 3-D series.
    launch(study, series) {
        if (series) {
            this.load({ studyUid: study, seriesUid: series });
            return;
        }
        this.launching = study;
        this.seriesQueue.unshift(study);
        this.nextSeries();
    }

    // An error that answers this panel's request: true when handled here.
    errorArrived(e) {
        const id = Number(e.updateId ?? 0);
        if (this.thumbInFlight && id === this.thumbInFlight.id) {
            const t = this.thumbInFlight;
            this.thumbInFlight = null;
            if (e.code === 'RESOURCE_EXHAUSTED' && (t.tries ?? 0) < 5) {
                // The daemon renders a few thumbnails at once for everyone: ask again shortly.
                setTimeout(() => {
                    this.thumbQueue.unshift({ study: t.study, series: t.series, tries: (t.tries ?? 0) + 1 });
                    this.nextThumb();
                }, 400);
                return true;
            }
            this.setThumb(t.series, { state: 'error', note: e.message || e.code });
            this.nextThumb();
            return true;
        }
        if (id !== 0) return false;
        if (this.seriesAsked) {
            const study = this.seriesAsked;
            this.seriesAsked = '';
            if (this.launching === study) {
                this.launching = '';
                this.onError('Cannot open the study.', e.message || e.code);
            }
            const x = this.expanded.get(study);
            if (x) {
                x.series = [];
                x.error = e.message || e.code;
                this.renderSeries(study);
            }
            this.nextSeries();
            return true;
        }
        if (this.searching) {
            this.searching = false;
            this.searchAgain = false;
            this.studies = [];
            this.render();
            this.setStatus(`Search failed: ${e.message || e.code}`, 'bad');
            return true;
        }
        return false;
    }

    render() {
        const rows = [];
        for (const s of this.studies) {
            const uid = s.studyInstanceUid;
            const open = this.expanded.has(uid);
            const toggle = el('button', {
                type: 'button', class: 'study-toggle', textContent: open ? '▾' : '▸',
                'aria-expanded': String(open), 'aria-label': 'Show the series of this study',
            });
            toggle.addEventListener('click', () => this.toggle(uid));
            const name = formatPersonName(s.patientName) || '(no name)';
            const where = [s.local ? 'here' : '', s.onPacs ? 'PACS' : ''].filter(Boolean).join(' + ');
            const row = el('tr', { class: `study-row${this.fresh.has(uid) ? ' fresh' : ''}`, dataset: { study: uid } },
                el('td', {}, toggle),
                el('td', { class: 'patient' }, name, el('span', { class: 'meta', textContent: s.patientId ? ` ${s.patientId}` : '' })),
                el('td', { textContent: formatDicomDate(s.patientBirthDate) }),
                el('td', { textContent: formatDicomDate(s.studyDate) }),
                el('td', { textContent: (s.modalities ?? []).join(', ') }),
                el('td', { class: 'desc', textContent: s.studyDescription ?? '' }),
                el('td', { class: 'num', textContent: Number(s.series ?? 0) ? String(s.series) : '–' }),
                el('td', { class: 'num', textContent: Number(s.instances ?? 0) ? String(s.instances) : '–' }),
                el('td', { class: 'where', textContent: where + (this.fresh.has(uid) ? ' · new' : '') }));
            row.addEventListener('dblclick', () => this.toggle(uid));
            rows.push(row);
            if (open) {
                const cell = el('td', { colSpan: 9 });
                const srow = el('tr', { class: 'series-row', dataset: { study: uid } }, cell);
                this.expanded.get(uid).cell = cell;
                rows.push(srow);
            }
        }
        if (!rows.length) {
            rows.push(el('tr', {}, el('td', { colSpan: 9, class: 'empty', textContent: 'No study matches.' })));
        }
        this.tbody.replaceChildren(...rows);
        for (const uid of this.expanded.keys()) this.renderSeries(uid);
    }

    toggle(uid) {
        if (this.expanded.has(uid)) {
            this.expanded.delete(uid);
            this.render();
            return;
        }
        this.expanded.set(uid, { series: null, cell: null, error: '' });
        this.render();
        this.seriesQueue.push(uid);
        this.nextSeries();
    }

    // Asks for the series of studies one at a time (the daemon runs two jobs per session).
    nextSeries() {
        if (this.seriesAsked || this.searching) return;
        const uid = this.seriesQueue.shift();
        if (!uid) return;
        if (!this.expanded.has(uid) && uid !== this.launching) {
            this.nextSeries();
            return;
        }
        this.seriesAsked = uid;
        if (!this.conn.send({ searchSeries: { studyInstanceUid: uid } })) this.seriesAsked = '';
    }

    // ServerMessage.series_results
    seriesArrived(r) {
        const list = r.series ?? [];
        const uid = this.seriesAsked || list[0]?.studyInstanceUid || '';
        this.seriesAsked = '';
        if (uid && uid === this.launching) {
            this.launching = '';
            const best = bestSeries(list);
            if (best) {
                this.load({ studyUid: uid, seriesUid: best.seriesInstanceUid });
            } else {
                this.onError('Cannot open the study.',
                    `Neither the daemon's archive nor the PACS has a series of study ${uid}.${(r.warnings ?? []).length ? ` ${r.warnings.join(' ')}` : ''}`);
            }
        }
        const x = this.expanded.get(uid);
        if (x) {
            x.series = list;
            x.error = (r.warnings ?? []).join(' ');
            this.renderSeries(uid);
            for (const s of list) {
                if (!this.thumbs.has(s.seriesInstanceUid) || this.thumbs.get(s.seriesInstanceUid).state === 'error' ||
                    (this.thumbs.get(s.seriesInstanceUid).state === 'none' && (s.local || s.volumeId))) {
                    this.thumbs.set(s.seriesInstanceUid, { state: 'waiting' });
                    this.thumbQueue.push({ study: uid, series: s.seriesInstanceUid });
                }
            }
            this.nextThumb();
        }
        this.nextSeries();
    }

    renderSeries(uid) {
        const x = this.expanded.get(uid);
        if (!x?.cell) return;
        if (x.series === null) {
            x.cell.replaceChildren(el('span', { class: 'hint', textContent: 'Asking for the series…' }));
            return;
        }
        const items = x.series.map((s) => {
            const t = this.thumbs.get(s.seriesInstanceUid) ?? { state: 'waiting' };
            const pic = t.state === 'ready'
                ? el('img', { src: t.url, alt: `MIP of series ${s.seriesNumber ?? ''}`, width: THUMB_SIZE, height: THUMB_SIZE })
                : el('span', { class: `thumb-note ${t.state}`, textContent: t.state === 'waiting' ? '…' : t.note ?? '' });
            const images = Number(s.instances ?? 0);
            const local = Number(s.localInstances ?? 0);
            const meta = [s.modality || '?', `${images} image${images === 1 ? '' : 's'}`,
                s.local || s.volumeId ? 'here' : local ? `${local} here` : 'on the PACS'].join(' · ');
            const b = el('button', {
                type: 'button', class: 'series-card', title: 'Load this series',
                dataset: { series: s.seriesInstanceUid, thumb: t.state },
            }, el('span', { class: 'thumb' }, pic),
            el('span', { class: 'name', textContent: `${s.seriesNumber ? `#${s.seriesNumber} ` : ''}${s.seriesDescription || '(no description)'}` }),
            el('span', { class: 'meta', textContent: meta }));
            b.addEventListener('click', () => this.load({ studyUid: uid, seriesUid: s.seriesInstanceUid }));
            return b;
        });
        const parts = [];
        if (x.error) parts.push(el('p', { class: 'hint warn', textContent: x.error }));
        if (!items.length && !x.error) parts.push(el('span', { class: 'hint', textContent: 'No series.' }));
        parts.push(el('div', { class: 'series-cards' }, ...items));
        x.cell.replaceChildren(...parts);
    }

    setThumb(series, t) {
        const old = this.thumbs.get(series);
        if (old?.url && old.url !== t.url) URL.revokeObjectURL(old.url);
        this.thumbs.set(series, t);
        for (const [uid, x] of this.expanded) {
            if (x.series?.some((s) => s.seriesInstanceUid === series)) this.renderSeries(uid);
        }
    }

    // One thumbnail at a time: each is a render on the daemon.
    nextThumb() {
        if (this.thumbInFlight) return;
        const next = this.thumbQueue.shift();
        if (!next) return;
        const id = THUMB_ID_BASE + (++this.thumbSeq);
        this.thumbInFlight = { id, ...next };
        const sent = this.conn.send({
            thumbnail: { studyInstanceUid: next.study, seriesInstanceUid: next.series, size: THUMB_SIZE, requestId: id },
        });
        if (!sent) {
            this.thumbInFlight = null;
            this.setThumb(next.series, { state: 'error', note: 'not connected' });
        }
    }

    // ServerMessage.thumbnail
    thumbnailArrived(t) {
        if (!this.thumbInFlight || Number(t.requestId ?? 0) !== this.thumbInFlight.id) return;
        const series = this.thumbInFlight.series;
        this.thumbInFlight = null;
        if (t.available && t.png) {
            const bin = atob(t.png);
            const bytes = Uint8Array.from(bin, (c) => c.charCodeAt(0));
            const url = URL.createObjectURL(new Blob([bytes], { type: 'image/png' }));
            this.setThumb(series, { state: 'ready', url, volumeId: t.volumeId });
        } else {
            this.setThumb(series, { state: 'none', note: t.reason || 'no thumbnail' });
        }
        this.nextThumb();
    }

    // ServerMessage.series_arrived: a series pushed to the daemon became a volume. The study is
    // marked new and the list searched again (a burst of series searches once).
    arrived(volume) {
        const study = volume?.dicom?.studyInstanceUid;
        if (study) this.fresh.add(study);
        const x = study ? this.expanded.get(study) : null;
        if (x) {
            this.seriesQueue.push(study);
            // A series seen before without an image gets its thumbnail now.
            const s = volume.dicom.seriesInstanceUid;
            if (this.thumbs.get(s)?.state !== 'ready') this.thumbs.delete(s);
        }
        if (!this.searched) return;
        clearTimeout(this.arrivalTimer);
        this.arrivalTimer = setTimeout(() => {
            this.search();
            this.nextSeries();
        }, 300);
    }

    // After a reconnection: requests in flight were lost with the old socket.
    reset() {
        this.searching = false;
        this.seriesAsked = '';
        if (this.thumbInFlight) {
            const t = this.thumbInFlight;
            this.thumbInFlight = null;
            this.thumbQueue.unshift({ study: t.study, series: t.series });
        }
        if (this.searched) this.search();
        this.nextSeries();
        this.nextThumb();
    }
}
