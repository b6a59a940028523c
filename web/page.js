// What every script of the page shares: its elements by id, and what went wrong, for people.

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
