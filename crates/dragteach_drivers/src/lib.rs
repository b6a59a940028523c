//! The devices of the dragteach bridge, each named by a device spec
//! (`KIND[:PATH][?KEY=VALUE&…]`, [`spec`]): the force sensors behind [`sensor::ForceSensor`]
//! with the thread that calibrates and supervises them, the arms behind [`arm::ArmDriver`],
//! and the real-time scheduling their I/O threads and the control loop run under
//! ([`realtime`]). No server and no control loop: the bridge crate runs those.

pub mod arm;
mod error;
pub mod realtime;
pub mod sensor;
pub mod spec;

pub use error::{Error, EscapeError, RealtimeError, ValueError};
