// The two DOM helpers every part of the page uses: an element by its id, and saving a Blob as a
// download.

export const $ = (id) => document.getElementById(id);

// Saves `blob` as the file `filename` (the browser's download, no dialog).
export function download(blob, filename) {
    const a = document.createElement('a');
    a.href = URL.createObjectURL(blob);
    a.download = filename;
    document.body.append(a);
    a.click();
    a.remove();
    // Long enough for a large mesh or movie to be handed to the download.
    setTimeout(() => URL.revokeObjectURL(a.href), 30000);
}
