// The page's keyboard shortcuts and the help overlay that lists them (index.html #help). Keys of a
// focused pane or the editor are their own (view3d.js, slices.js, tf_editor.js); these act from
// anywhere but a text field or a menu.

import { STANDARD_VIEWS } from './camera.js';
import { $ } from './dom.js';
import { TOOLS } from './measure.js';
import { MODES } from './state.js';

export class Keys {
    // parts: {measure: Measurements, reading: ReadingTools, controls: Controls, frames: Frames,
    //         layout: Layout, exporter: Exporter}
    constructor(parts) {
        this.parts = parts;
        $('help-button').addEventListener('click', () => this.openHelp(true));
        $('help-close').addEventListener('click', () => this.openHelp(false));
        $('help').addEventListener('click', (e) => { if (e.target === $('help')) this.openHelp(false); });
        document.addEventListener('keydown', (e) => this.keydown(e));
    }

    openHelp(open) {
        $('help').hidden = !open;
        if (open) $('help-close').focus();
    }

    keydown(e) {
        const { measure } = this.parts;
        if (e.key === 'Escape') {
            // Closes the help; else drops the measurement being made, then the tool.
            if (!$('help').hidden) this.openHelp(false);
            else if (measure.cancel()) e.preventDefault();
            return;
        }
        const t = e.target;
        if (e.ctrlKey || e.metaKey || e.altKey) return;
        if (t instanceof HTMLInputElement && t.type !== 'checkbox' && t.type !== 'range') return;
        if (t instanceof HTMLSelectElement || t instanceof HTMLTextAreaElement) return;
        // Shift+1..8 (by key position): a CT window preset; Shift+A/P/L/R/S/I: a standard view.
        if (e.shiftKey && /^Digit[1-8]$/.test(e.code)) {
            this.parts.reading.applyWindowPreset(e.code.slice(5));
            e.preventDefault();
            return;
        }
        if (this.act(e.key, e.shiftKey)) e.preventDefault();
    }

    // Does what key `key` does; false when it does nothing.
    act(key, shift) {
        const { measure, reading, controls, frames, layout, exporter } = this.parts;
        const view = shift && key.length === 1 ? STANDARD_VIEWS.find((v) => v.key === key.toUpperCase()) : null;
        const mode = MODES.find((m) => m.key === key);
        const toggles = { s: 'shade', g: 'gradient', a: 'stereo' };
        const tool = TOOLS.find((x) => x.key === key);
        if (view) controls.setStandardView(view.name);
        else if (tool) measure.setTool(measure.tool === tool.name ? '' : tool.name);
        else if (key === 'b') reading.cycleSlab();
        else if (mode) controls.setMode(mode.value);
        else if (key === 'i') $('invert').click();
        else if (key === 'c') reading.toggleCine();
        else if (key === 'f') frames.toggle();
        else if (key === ',') frames.step(-1);
        else if (key === '.') frames.step(1);
        else if (key === 'r') controls.resetCamera();
        else if (toggles[key]) $(toggles[key]).click();
        else if (key === 'l') layout.toggle(null);
        else if (key === 'p') exporter.savePng();
        else if (key === '?') this.openHelp($('help').hidden);
        else return false;
        return true;
    }
}
