//! The dragteach web page's wasm module.
//!
//! The browser part is one type, [`WebHandle`] (wasm only): it owns a [`session::Session`]
//! (the core controller and the simulated arm, ticking at its `period_s`, 1 kHz by
//! default), a [`view::View`] (camera and pointer gestures) and the renderer drawing into the
//! page's canvas. Everything else is plain Rust that builds and is tested natively and in
//! the browser:
//!
//! - [`drag`]: the mouse as a force sensor, a capped spring on a camera-facing plane;
//! - [`schedule`]: how many ticks (of the controller's period) an animation frame runs;
//! - [`limits`]: the parameter ranges under the safety configuration's ceilings and floors;
//! - [`panel`]: what the page's panel offers (sliders, IK methods, replay speeds, joints),
//!   so the page's scripts repeat nothing Rust knows;
//! - [`program_view`]: the teach program as the panel lists it and the view draws it (ghost
//!   arms at the waypoints, the tool path);
//! - [`robot_choice`]: the robots the page offers, shipped or opened (URDF or D-H JSON);
//! - [`self_motion`]: W along the self-motion through a configuration (the redundancy a
//!   person picks a waypoint's elbow on);
//! - [`activity`]: which envelope limits bound, the self-motion, sliding, held for display;
//! - [`session`]: the arm shown (the page's own under the core controller, or a bridge's),
//!   the hand that drags it, the recordings (kept and replayed by `dragteach_teach`);
//! - [`view`]: orbit, pan, zoom and grab from pointer events;
//! - [`state`]: the snapshot the page's scripts read.
//! - [`bench`]: the controller's cost per tick, natively and in the browser.
//! - [`bridge_link`]: the page as a bridge's console, the protocol side of the WebSocket link;
//! - [`commands`]: the arm commands of the page's buttons, with a local and a remote side.

pub mod activity;
pub mod bench;
pub mod bridge_link;
pub mod commands;
pub mod drag;
pub mod limits;
pub mod panel;
pub mod program_view;
pub mod robot_choice;
pub mod schedule;
pub mod self_motion;
pub mod session;
pub mod state;
pub mod view;

#[cfg(target_family = "wasm")]
mod web_handle;
#[cfg(target_family = "wasm")]
pub use web_handle::WebHandle;

// The tests also run in headless Chromium (`cargo test --target wasm32-unknown-unknown`).
#[cfg(all(test, target_family = "wasm"))]
wasm_bindgen_test::wasm_bindgen_test_configure!(run_in_browser);
