//! The messages between `dragteach serve` (the bridge) and the web page.
//!
//! Every message is one JSON text frame, an object tagged by `"type"`. The server sends
//! [`ServerMessage`]s (`hello`, `state`, `control`, `params`, `error`, `pong`), the client sends
//! [`ClientMessage`]s (`virtual_force`, `set_params`, `estop`, `reset`, `tare`, `teach`,
//! `upload_program`, `program`, `request_control`, `release_control`, `ping`). The full description, with examples, is in
//! `docs/protocol.md`.
//!
//! The protocol is versioned by [`PROTOCOL_VERSION`], sent in `hello`; a client that does not
//! know the version should not send commands.
//!
//! The types that cross the wire are this crate's own ([`Params`], [`RobotDescription`],
//! [`Safety`], …), converted to and from the core's at the edge (`From`, and `TryFrom` where
//! the core checks what it takes), so that renaming a field in the core cannot change
//! protocol v1. Every message type of v1 has a checked-in example (`tests/v1/*.json`) that a
//! test parses and writes back unchanged.
//!
//! This crate is plain data and serde: no I/O, no async runtime. It builds for the browser
//! (`wasm32-unknown-unknown`) as well as natively. With the feature `ts` its types also
//! derive TypeScript declarations (`tsify`), for the web page's typed contract.
//!
//! # Examples
//! ```
//! use dragteach_protocol::{ClientMessage, ProtocolError};
//!
//! let m = ClientMessage::parse(r#"{"type":"virtual_force","force_n":[5.0,0.0,0.0]}"#)?;
//! assert_eq!(m, ClientMessage::VirtualForce { force_n: [5.0, 0.0, 0.0], torque_n_m: None });
//!
//! let e = ClientMessage::parse(r#"{"type":"fly"}"#).unwrap_err();
//! assert!(matches!(e, ProtocolError::UnknownType { .. }));
//! # Ok::<(), ProtocolError>(())
//! ```

/// `From` both ways between a wire struct and the core's struct of the same fields: the
/// fields listed first move as they are, those after `;` through their own `From`.
macro_rules! convert_both_ways {
    ($wire:ty, $core:ty, { $($same:ident),* $(,)? } $(; { $($into:ident),* $(,)? })?) => {
        impl From<$core> for $wire {
            fn from(c: $core) -> Self {
                Self { $($same: c.$same,)* $($($into: c.$into.into(),)*)? }
            }
        }
        impl From<$wire> for $core {
            fn from(w: $wire) -> Self {
                Self { $($same: w.$same,)* $($($into: w.$into.into(),)*)? }
            }
        }
    };
}
pub(crate) use convert_both_ways;

mod client;
mod error;
mod params;
mod program;
mod robot;
mod safety;
mod server;

pub use client::{CLIENT_TYPES, ClientMessage, TeachAction};
pub use error::{ErrorCode, ProtocolError};
pub use params::{GuidingMode, IkMethod, Params, TaskSpace};
pub use program::{
    Program, ProgramAction, ProgramIssue, ProgramMotion, ProgramPart, ProgramPhase,
    ProgramRunStatus, ProgramStatus, ProgramStop, Waypoint,
};
pub use robot::{DEFAULT_JOINT_VELOCITY_RAD_PER_S, Joint, Payload, RobotDescription, Tool};
pub use safety::{Ceilings, Floors, Safety, Zone, ZoneKind};
pub use server::{
    BridgeState, CalibrationPhase, ClientId, ControlInfo, Hello, Limits, LoopStats, Mode,
    PayloadCalibration, PayloadStatus, SERVER_TYPES, SensorStatus, ServerMessage, StateFaults,
    TeachState, TeachStatus, bound_names,
};

/// The version of this protocol. Raised on any change a peer of the old version would
/// misread.
pub const PROTOCOL_VERSION: u32 = 1;

/// The largest client message the server accepts, in bytes of JSON text. Larger ones get an
/// `error` with [`ErrorCode::Oversized`] and are not parsed.
pub const MAX_CLIENT_MESSAGE_BYTES: usize = 16 * 1024;

/// The largest `upload_program` the server accepts, in bytes of JSON text (a program of a
/// thousand waypoints with their joints fits).
pub const MAX_PROGRAM_MESSAGE_BYTES: usize = 512 * 1024;

/// The largest `upload_recording` the server accepts, in bytes of JSON text (about 100 000
/// samples of a 7-joint arm: eight minutes at 200 Hz).
pub const MAX_RECORDING_MESSAGE_BYTES: usize = 32 * 1024 * 1024;

/// The lowest and highest speed override of a program's run (the teach crate's, which the
/// bridge's run takes).
pub const SPEED_OVERRIDE_RANGE: (f64, f64) = dragteach_teach::OVERRIDE_RANGE;

/// The largest force magnitude a `virtual_force` may carry, newtons. The controller saturates
/// forces further (`saturation_n`); this only rejects values that cannot be meant.
pub const MAX_VIRTUAL_FORCE_N: f64 = 1000.0;
/// The largest virtual torque a client may send on any axis, N·m.
pub const MAX_VIRTUAL_TORQUE_N_M: f64 = 100.0;

/// The slowest and fastest replay a `teach` message may ask for (its `speed`).
pub const REPLAY_SPEED_RANGE: (f64, f64) = (0.25, 2.0);
