// Pointer capture keeps a drag alive outside the canvas; a pointer the browser does not track
// (synthetic events, a finger already lifted) cannot be captured, which is harmless.
export function capture(el, pointerId) {
    try {
        el.setPointerCapture(pointerId);
    } catch {
        // Not an active pointer: the drag still works while it stays over the element.
    }
}
