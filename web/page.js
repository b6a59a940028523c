// What every script of the page shares: its elements by id, what went wrong, for people, and
// a file to save.

/**
 * The page's element with this id (index.html has every one the scripts ask for).
 * @param {string} id
 * @returns {HTMLElement}
 */
export function $(id) {
  const element = document.getElementById(id);
  if (!element) throw new Error(`the page has no #${id}`);
  return element;
}

/**
 * A thrown value's message (an error's, the wasm module's included), else the value itself.
 * @param {unknown} e
 * @returns {string}
 */
export function messageOf(e) {
  const message = typeof e === 'object' && e !== null && 'message' in e ? e.message : null;
  return String(message ?? e);
}

/**
 * Saves `data` as a file named `name` (the browser's download).
 * @param {string} name
 * @param {string | Uint8Array} data text, or the bytes of a binary file
 * @param {string} type its MIME type
 */
export function download(name, data, type) {
  // A copy of the bytes: a Blob takes no view of memory that may be shared.
  const part = typeof data === 'string' ? data : new Uint8Array(data);
  const url = URL.createObjectURL(new Blob([part], { type }));
  const a = document.createElement('a');
  a.href = url;
  a.download = name;
  a.click();
  setTimeout(() => URL.revokeObjectURL(url), 1000);
}
