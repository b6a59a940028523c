//! Client → server messages.

use std::borrow::Cow;

use dragteach_core::AdmittanceParams;
use serde::{Deserialize, Serialize};

use crate::error::ProtocolError;
use crate::params::Params;
use crate::program::{Program, ProgramAction};
use crate::robot::Payload;
use crate::{
    MAX_CLIENT_MESSAGE_BYTES, MAX_PROGRAM_MESSAGE_BYTES, MAX_RECORDING_MESSAGE_BYTES,
    MAX_VIRTUAL_FORCE_N, MAX_VIRTUAL_TORQUE_N_M, PROTOCOL_VERSION, REPLAY_SPEED_RANGE,
    SPEED_OVERRIDE_RANGE,
};

/// A message from the web page (or any client) to the bridge.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
// Variants without fields are written `Name {}` so that `deny_unknown_fields` applies to
// them too (serde ignores extra fields on unit variants of an internally tagged enum).
#[non_exhaustive]
pub enum ClientMessage {
    /// The mouse's (or any virtual) force on the end effector, newtons, base frame, and
    /// optionally a torque about the tool point (the page's rotation ring; it turns the tool
    /// in the full pose task). It is a deadman: it must be refreshed (within the `deadman_s`
    /// given in `hello`) or both drop to zero and the arm comes to rest. Send `[0, 0, 0]` on
    /// release.
    VirtualForce {
        /// Force x, y, z in newtons.
        force_n: [f64; 3],
        /// Torque x, y, z in newton-metres, base frame; none: zero.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        torque_n_m: Option<[f64; 3]>,
    },
    /// Replaces the controller's parameters as a whole; fields left out take their defaults.
    /// Rejected as a whole when any is invalid; otherwise blended in without a jump.
    SetParams {
        /// The full parameter set.
        params: Params,
    },
    /// Emergency stop: latched until `reset`.
    Estop {},
    /// Clears the e-stop and faults; the controller re-synchronizes to the arm.
    Reset {},
    /// Zeroes the force sensor on its next samples.
    Tare {},
    /// Teach: record, stop, replay.
    Teach {
        /// What to do.
        action: TeachAction,
        /// Replay speed factor (0.25 to 2), replay only; 1 when left out.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        speed: Option<f64>,
        /// Replay in a loop until `stop`; replay only.
        #[serde(default, skip_serializing_if = "std::ops::Not::not")]
        repeat: bool,
    },
    /// Uploads a teach program, replacing the one held once the bridge has checked it
    /// against its robot, its parameters in force and its safety configuration; a program
    /// that fails the check is refused with every issue and the one held stays.
    UploadProgram {
        /// The program, in the form of a saved one (`docs/teach.md`).
        program: Program,
    },
    /// Makes `recording` (a teach recording in the form of a saved one, `docs/teach.md`) the
    /// bridge's, for `teach` `replay` to play. The bridge checks it against its robot (the
    /// joint count, the joint limits) and refuses it with the reason while it records or
    /// replays; the recording it held then stays.
    UploadRecording {
        /// The recording.
        recording: dragteach_teach::Recording,
    },
    /// Asks for the bridge's current recording: the answer is a `recording` message to this
    /// connection (observers may ask too).
    GetRecording {},
    /// Runs, pauses, resumes, steps or stops the uploaded program, or sets its speed
    /// override.
    Program {
        /// What to do.
        action: ProgramAction,
        /// The speed override, 0.1 to 1 (`run`: 1 when left out; `set_override`: needed).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        speed_override: Option<f64>,
    },
    /// Asks to become the controlling client (refused while another controls).
    RequestControl {},
    /// Gives control up; the client goes on observing.
    ReleaseControl {},
    /// Asks for a `pong` with the same `id` (round-trip time).
    Ping {
        /// Echoed back.
        id: u64,
    },
    /// Starts the guided payload calibration: the bridge moves the arm through a few poses
    /// near where it is (the wrist tilted several ways, within the joint limits), averages
    /// the sensor at each, fits the tool's mass, centre of gravity (6-axis sensors) and the
    /// sensor's bias, and takes the tool's weight off every sample from then on. Progress
    /// and the fit's residual are in `state.payload`. A push, a fault or the e-stop ends it.
    CalibratePayload {},
    /// Sets the payload taken off the sensor's samples (one saved from a calibration), or
    /// none with `null`.
    SetPayload {
        /// The payload, or `null`.
        payload: Option<Payload>,
    },
}

/// Teach commands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "ts", derive(tsify::Tsify))]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum TeachAction {
    /// Start recording the arm's motion (replaces the previous recording).
    Record,
    /// Stop recording or replaying.
    Stop,
    /// Replay the recording through the controller (tracking mode).
    Replay,
}

/// The client message types of this version (an unknown type is told apart from a
/// malformed message by this list).
pub const CLIENT_TYPES: &[&str] = &[
    "virtual_force",
    "set_params",
    "estop",
    "reset",
    "tare",
    "teach",
    "upload_program",
    "upload_recording",
    "get_recording",
    "program",
    "request_control",
    "release_control",
    "ping",
    "calibrate_payload",
    "set_payload",
];

#[derive(Deserialize)]
struct TypeTag<'a> {
    #[serde(rename = "type", borrow)]
    type_name: Cow<'a, str>,
}

impl ClientMessage {
    /// The `"type"` of this message.
    pub fn type_name(&self) -> &'static str {
        match self {
            ClientMessage::VirtualForce { .. } => "virtual_force",
            ClientMessage::SetParams { .. } => "set_params",
            ClientMessage::Estop {} => "estop",
            ClientMessage::Reset {} => "reset",
            ClientMessage::Tare {} => "tare",
            ClientMessage::Teach { .. } => "teach",
            ClientMessage::UploadProgram { .. } => "upload_program",
            ClientMessage::UploadRecording { .. } => "upload_recording",
            ClientMessage::GetRecording {} => "get_recording",
            ClientMessage::Program { .. } => "program",
            ClientMessage::RequestControl {} => "request_control",
            ClientMessage::ReleaseControl {} => "release_control",
            ClientMessage::Ping { .. } => "ping",
            ClientMessage::CalibratePayload {} => "calibrate_payload",
            ClientMessage::SetPayload { .. } => "set_payload",
        }
    }

    /// Parses and checks one text frame. Oversized text is refused before parsing (an
    /// `upload_program` or an `upload_recording` may be larger than the rest: its type is
    /// read first); an unknown `"type"` is told apart from malformed JSON; numbers are
    /// checked for range.
    pub fn parse(text: &str) -> Result<Self, ProtocolError> {
        let oversized = |max_bytes| ProtocolError::Oversized {
            len_bytes: text.len(),
            max_bytes,
        };
        if text.len() > MAX_RECORDING_MESSAGE_BYTES {
            return Err(oversized(MAX_RECORDING_MESSAGE_BYTES));
        }
        let tag: Result<TypeTag<'_>, _> = serde_json::from_str(text);
        if text.len() > MAX_CLIENT_MESSAGE_BYTES {
            let max = match &tag {
                Ok(t) if t.type_name == "upload_recording" => MAX_RECORDING_MESSAGE_BYTES,
                Ok(t) if t.type_name == "upload_program" => MAX_PROGRAM_MESSAGE_BYTES,
                _ => MAX_CLIENT_MESSAGE_BYTES,
            };
            if text.len() > max {
                return Err(oversized(max));
            }
        }
        let tag = tag.map_err(|e| ProtocolError::Malformed {
            reason: e.to_string(),
        })?;
        if !CLIENT_TYPES.contains(&tag.type_name.as_ref()) {
            return Err(ProtocolError::UnknownType {
                type_name: tag.type_name.into_owned(),
                version: PROTOCOL_VERSION,
            });
        }
        let message: ClientMessage =
            serde_json::from_str(text).map_err(|e| ProtocolError::Invalid {
                type_name: tag.type_name.to_string(),
                reason: e.to_string(),
            })?;
        message.validate()?;
        Ok(message)
    }

    /// Checks the values (finite, in range). [`ClientMessage::parse`] calls it.
    pub fn validate(&self) -> Result<(), ProtocolError> {
        match self {
            ClientMessage::VirtualForce {
                force_n,
                torque_n_m,
            } => {
                for &v in force_n {
                    if !(v.is_finite() && v.abs() <= MAX_VIRTUAL_FORCE_N) {
                        return Err(ProtocolError::OutOfRange {
                            type_name: "virtual_force",
                            field: "force_n",
                            value: v,
                            min: -MAX_VIRTUAL_FORCE_N,
                            max: MAX_VIRTUAL_FORCE_N,
                        });
                    }
                }
                for &v in torque_n_m.iter().flatten() {
                    if !(v.is_finite() && v.abs() <= MAX_VIRTUAL_TORQUE_N_M) {
                        return Err(ProtocolError::OutOfRange {
                            type_name: "virtual_force",
                            field: "torque_n_m",
                            value: v,
                            min: -MAX_VIRTUAL_TORQUE_N_M,
                            max: MAX_VIRTUAL_TORQUE_N_M,
                        });
                    }
                }
                Ok(())
            }
            ClientMessage::SetParams { params } => AdmittanceParams::from(params)
                .validate()
                .map_err(|e| ProtocolError::Invalid {
                    type_name: "set_params".to_string(),
                    reason: e.to_string(),
                }),
            ClientMessage::Teach {
                speed: Some(speed), ..
            } => {
                let (min, max) = REPLAY_SPEED_RANGE;
                if !(speed.is_finite() && (min..=max).contains(speed)) {
                    return Err(ProtocolError::OutOfRange {
                        type_name: "teach",
                        field: "speed",
                        value: *speed,
                        min,
                        max,
                    });
                }
                Ok(())
            }
            ClientMessage::Program {
                action,
                speed_override,
            } => {
                let (min, max) = SPEED_OVERRIDE_RANGE;
                match speed_override {
                    Some(v) if !(v.is_finite() && (min..=max).contains(v)) => {
                        Err(ProtocolError::OutOfRange {
                            type_name: "program",
                            field: "speed_override",
                            value: *v,
                            min,
                            max,
                        })
                    }
                    None if *action == ProgramAction::SetOverride => Err(ProtocolError::Invalid {
                        type_name: "program".to_string(),
                        reason: "set_override needs a speed_override".to_string(),
                    }),
                    _ => Ok(()),
                }
            }
            // The bridge checks the joint count against its robot; here, the samples agree.
            ClientMessage::UploadRecording { recording } => recording
                .validate(recording.samples.first().map_or(0, |s| s.q_rad.len()))
                .map_err(|e| ProtocolError::Invalid {
                    type_name: "upload_recording".to_string(),
                    reason: e.to_string(),
                }),
            ClientMessage::SetPayload {
                payload: Some(payload),
            } => dragteach_core::payload::Payload::from(*payload)
                .validate()
                .map_err(|e| ProtocolError::Invalid {
                    type_name: "set_payload".to_string(),
                    reason: e.to_string(),
                }),
            _ => Ok(()),
        }
    }

    /// The JSON text of this message.
    pub fn to_json(&self) -> String {
        // Serializing these plain types cannot fail (string keys, no maps with other keys).
        serde_json::to_string(self).unwrap_or_default()
    }
}
