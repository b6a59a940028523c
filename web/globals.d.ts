// What the page puts on `window`, for TypeScript's checker of the page's JS (not served).
export {};

declare global {
  interface Window {
    /** The page's scripting API (main.js). */
    dragteach: object;
    /** A Rust panic's message, left before the module aborts (web_handle.rs). */
    dragteachPanic?: string;
  }
}
