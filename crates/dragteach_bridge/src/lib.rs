//! The dragteach bridge: the page as the operator console of a real force sensor and arm.
//!
//! [`serve`] runs the HTTP server (the web page, the WebSocket protocol of
//! `dragteach_protocol`), the 1 kHz control thread that ticks the core's `Controller`
//! between the sensor and the arm (the drivers of `dragteach_drivers`), and the teach
//! recorder and player. [`safety`] reads the operator's safety configuration and fits the
//! starting parameters to it. The `dragteach` binary (`dragteach_cli`) parses the command line
//! and calls in here.

mod error;
pub mod record;
#[cfg(feature = "zenoh")]
pub mod ros;
pub mod safety;
pub mod serve;

pub use error::Error;
/// The Zenoh crate `serve --zenoh` publishes with, for a subscriber of the same version.
#[cfg(feature = "zenoh")]
pub use zenoh;
