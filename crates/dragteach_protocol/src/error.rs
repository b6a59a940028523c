//! Why a message was refused.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// A client message that could not be accepted. Its `Display` is the `message` of the
/// `error` the server sends back.
#[derive(Debug, Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum ProtocolError {
    /// The text is larger than [`crate::MAX_CLIENT_MESSAGE_BYTES`].
    #[error("message of {len_bytes} bytes is larger than the limit of {max_bytes} bytes")]
    Oversized {
        /// Its length.
        len_bytes: usize,
        /// The limit.
        max_bytes: usize,
    },
    /// Not a JSON object with a string `"type"`.
    #[error("malformed message: {reason}")]
    Malformed {
        /// What the JSON parser said.
        reason: String,
    },
    /// A `"type"` this version does not know.
    #[error("unknown message type {type_name:?} (protocol version {version})")]
    UnknownType {
        /// The type given.
        type_name: String,
        /// This side's protocol version.
        version: u32,
    },
    /// A known type whose fields are wrong (missing, unknown, wrong type).
    #[error("invalid {type_name} message: {reason}")]
    Invalid {
        /// The message type.
        type_name: String,
        /// What is wrong.
        reason: String,
    },
    /// A number that is not finite or out of its range.
    #[error("invalid {type_name} message: {field} = {value} is outside [{min}, {max}]")]
    OutOfRange {
        /// The message type.
        type_name: &'static str,
        /// The field.
        field: &'static str,
        /// The value given.
        value: f64,
        /// Smallest allowed.
        min: f64,
        /// Largest allowed.
        max: f64,
    },
    /// A binary frame: the protocol is text only.
    #[error("binary frames are not part of the protocol; send JSON text")]
    Binary,
}

impl ProtocolError {
    /// The machine-readable code sent with the error.
    pub fn code(&self) -> ErrorCode {
        match self {
            ProtocolError::Oversized { .. } => ErrorCode::Oversized,
            ProtocolError::Malformed { .. } | ProtocolError::Binary => ErrorCode::Malformed,
            ProtocolError::UnknownType { .. } => ErrorCode::UnknownType,
            ProtocolError::Invalid { .. } | ProtocolError::OutOfRange { .. } => ErrorCode::Invalid,
        }
    }
}

/// The class of an `error` message, for programs; people read its `message`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum ErrorCode {
    /// Not JSON, not an object, no `"type"`, or a binary frame.
    Malformed,
    /// A type this version does not know.
    UnknownType,
    /// Larger than the limit.
    Oversized,
    /// A known type with wrong fields or values.
    Invalid,
    /// The connection has no valid token: it may only observe.
    Unauthorized,
    /// Another client controls the arm.
    NotController,
    /// The controller refused the parameters (nothing of them was applied).
    RejectedParams,
    /// The bridge's check refused the uploaded program (the message lists every issue, by
    /// waypoint and segment); the program held before stays.
    RejectedProgram,
    /// The command could not be carried out now (e.g. the control loop is busy).
    Unavailable,
}
