//! The ROS 2 messages `serve --zenoh` publishes, CDR-encoded as ROS 2 puts them on the wire
//! (little-endian, with the four-byte encapsulation header), so that zenoh-bridge-ros2dds
//! hands them to ROS 2 tools unchanged: `sensor_msgs/msg/JointState`,
//! `geometry_msgs/msg/WrenchStamped` and `std_msgs/msg/String` (the URDF). The field order
//! and types are the messages' own; CDR has no field names, so nothing else may change.

use serde::{Deserialize, Serialize};

/// `builtin_interfaces/msg/Time`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Time {
    /// Seconds since the Unix epoch.
    pub sec: i32,
    /// Nanoseconds past `sec`.
    pub nanosec: u32,
}

impl Time {
    /// The time `unix_ns` nanoseconds after the Unix epoch.
    pub fn from_unix_ns(unix_ns: u64) -> Self {
        Self {
            sec: i32::try_from(unix_ns / 1_000_000_000).unwrap_or(i32::MAX),
            nanosec: (unix_ns % 1_000_000_000) as u32,
        }
    }
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Header {
    /// When.
    pub stamp: Time,
    /// The frame the data are in.
    pub frame_id: String,
}

/// `sensor_msgs/msg/JointState`: positions in radians (metres for a sliding joint).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct JointState {
    /// Stamp; no frame.
    pub header: Header,
    /// The URDF's joint names.
    pub name: Vec<String>,
    /// Positions, rad or m.
    pub position: Vec<f64>,
    /// Velocities (empty: not measured).
    pub velocity: Vec<f64>,
    /// Efforts (empty: not measured).
    pub effort: Vec<f64>,
}

/// `geometry_msgs/msg/Vector3`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `geometry_msgs/msg/Wrench`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Wrench {
    /// Force, N.
    pub force: Vector3,
    /// Torque, N·m.
    pub torque: Vector3,
}

/// `geometry_msgs/msg/WrenchStamped`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct WrenchStamped {
    /// Stamp and the frame the wrench is in.
    pub header: Header,
    /// The wrench.
    pub wrench: Wrench,
}

/// `std_msgs/msg/String`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct StringMessage {
    /// The text.
    pub data: String,
}

/// A message that would not encode or decode.
#[derive(Debug, thiserror::Error)]
#[error("CDR: {0}")]
pub struct CdrError(String);

/// `message` as ROS 2 sends it: CDR, little-endian, after the encapsulation header.
pub fn encode<T: Serialize>(message: &T) -> Result<Vec<u8>, CdrError> {
    cdr::serialize::<_, _, cdr::CdrLe>(message, cdr::Infinite).map_err(|e| CdrError(e.to_string()))
}

/// A message from its CDR bytes (either byte order, as the header says).
pub fn decode<T: for<'de> Deserialize<'de>>(bytes: &[u8]) -> Result<T, CdrError> {
    cdr::deserialize(bytes).map_err(|e| CdrError(e.to_string()))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // a test fails loudly on a surprise

    use super::*;

    /// The bytes of a `std_msgs/String` "ab" as ROS 2 writes them: the CDR_LE header, the
    /// length counting the terminating NUL, the text, the NUL.
    #[test]
    fn a_string_has_ros_2_s_bytes() {
        let bytes = encode(&StringMessage { data: "ab".into() }).unwrap();
        assert_eq!(bytes, [0, 1, 0, 0, 3, 0, 0, 0, b'a', b'b', 0]);
    }

    /// A header's stamp, then its frame; a sequence of doubles aligned to 8 counted from the
    /// end of the encapsulation header, as ROS 2's CDR aligns it.
    #[test]
    fn a_joint_state_aligns_its_doubles_and_round_trips() {
        let m = JointState {
            header: Header {
                stamp: Time::from_unix_ns(1_700_000_000_123_456_789),
                frame_id: "abcde".into(),
            },
            name: vec!["j1".into()],
            position: vec![0.5],
            velocity: Vec::new(),
            effort: Vec::new(),
        };
        let bytes = encode(&m).unwrap();
        // After the header: sec 0..4, nanosec 4..8, frame_id 8..12 + "abcde\0" 12..18, pad to
        // 20, 1 name 20..24, "j1" 24..28 + 28..31, pad to 32, 1 position 32..36, pad to 40,
        // 0.5 40..48, no velocity 48..52, no effort 52..56.
        assert_eq!(bytes.len(), 4 + 56);
        assert_eq!(bytes[4 + 36..4 + 40], [0; 4]);
        assert_eq!(bytes[4 + 40..4 + 48], 0.5f64.to_le_bytes());
        assert_eq!(m.header.stamp.sec, 1_700_000_000);
        assert_eq!(m.header.stamp.nanosec, 123_456_789);
        assert_eq!(decode::<JointState>(&bytes).unwrap(), m);
    }
}
