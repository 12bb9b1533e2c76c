// Saving and sharing the view: *Save PNG* (the whole layout with its labels, or the 3-D still
// frame's bytes exactly as the daemon sent them), *Copy link* (an address whose hash holds the
// view state), and the file names downloads get.

import { $, download } from './dom.js';
import { encodeHash } from './state.js';
import { TITLES } from './slices.js';
import { toast } from './status.js';

export class Exporter {
    // patient: the PatientHeader (its text goes into the layout PNG while the header shows it).
    constructor(store, layout, render, patient) {
        Object.assign(this, { store, layout, render, patient });
        $('save').addEventListener('click', () => this.savePng());
        $('copy-link').addEventListener('click', () => { void this.copyLink(); });
    }

    // "surlens-ch2-2024-05-01-12-00-00"
    fileStem() {
        const name = (this.store.info?.name || 'view').replace(/\.(nii|gz|nrrd|mha|mhd|vti)/g, '').replace(/[^\w.-]+/g, '_');
        const stamp = new Date().toISOString().replace(/[:T]/g, '-').slice(0, 19);
        return `surlens-${name}-${stamp}`;
    }

    // The whole layout as one picture: a title strip (volume, date), then every visible pane with
    // its header line and its canvas as shown, overlays included (letters, crosshair, position, W/L).
    layoutCanvas() {
        const vr = this.layout.viewer.getBoundingClientRect();
        const c3 = this.layout.view3d.canvas;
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
        const who = this.patient.text ? ` · ${this.patient.text}` : '';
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
                : `${TITLES[this.store.state.panes[Number(el.dataset.slot)]]} ${el.querySelector('.pane-state').textContent}`;
            text(title.trim(), x + 6 * k, (hr.top - vr.top + hr.height / 2) * k + strip, 13, '#e3e7ec');
            ctx.drawImage(canvas, (cr.left - vr.left) * k, (cr.top - vr.top) * k + strip, cr.width * k, cr.height * k);
        });
        return out;
    }

    // Save PNG: the whole layout with its labels (the default), or the 3-D still frame's bytes
    // exactly as the daemon sent them.
    savePng() {
        if ($('save-what').value === 'layout') {
            const canvas = this.layoutCanvas();
            canvas.toBlob((blob) => {
                if (blob) download(blob, `${this.fileStem()}-layout.png`);
                else toast('The layout could not be encoded as PNG.');
            }, 'image/png');
            return;
        }
        const still = this.render.lastStill;
        if (!still) {
            toast('No still frame yet: wait until the view stops moving.');
            return;
        }
        download(new Blob([still.image], { type: 'image/png' }), `${this.fileStem()}.png`);
    }

    viewLink() {
        return `${location.origin}${location.pathname}${location.search}#${encodeHash(this.store.state)}`;
    }

    async copyLink() {
        const link = this.viewLink();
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
}
