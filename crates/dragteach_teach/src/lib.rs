//! Teaching a dragteach arm, free of I/O: what the page and the bridge both use.
//!
//! - [`recording`]: the arm sampled while a hand drags it ([`Recorder`]), the idle time
//!   trimmed, saved and loaded as JSON, exported as CSV;
//! - [`replay`]: a recording played back as a moving target for the controller, after an
//!   approach to its first point ([`Player`]).
//!
//! Everything here builds natively and for `wasm32-unknown-unknown`; the types the page's
//! scripts read derive TypeScript declarations with the feature `ts`.

pub mod error;
pub mod recording;
pub mod replay;

pub use error::TeachError;
pub use recording::{RECORDING_VERSION, Recorder, Recording, Sample};
pub use replay::{Player, ReplayPhase, SPEED_RANGE, START_TOLERANCE_M};

// The tests also run in headless Chromium (`cargo test --target wasm32-unknown-unknown`).
#[cfg(all(test, target_family = "wasm"))]
wasm_bindgen_test::wasm_bindgen_test_configure!(run_in_browser);
