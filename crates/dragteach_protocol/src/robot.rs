//! The robot description as it crosses the wire (`hello.robot`): modified D-H rows, the
//! tool, the home pose. Converted to and from the core's [`dragteach_core::RobotDescription`]
//! at the edge; the core validates it when it builds a `Robot`.

use dragteach_core::robot::{JointDescription, ToolDescription};
use serde::{Deserialize, Serialize};

/// The speed limit of a joint whose description leaves it out, rad/s (protocol v1).
pub const DEFAULT_JOINT_VELOCITY_RAD_PER_S: f64 = 1.0;

fn default_joint_velocity() -> f64 {
    DEFAULT_JOINT_VELOCITY_RAD_PER_S
}

/// One revolute joint: a row of the modified D-H table and its limits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "ts", derive(tsify::Tsify))]
pub struct Joint {
    /// A display name.
    #[serde(default)]
    pub name: String,
    /// a_{i-1}, metres.
    pub a_m: f64,
    /// α_{i-1}, radians.
    pub alpha_rad: f64,
    /// d_i, metres.
    pub d_m: f64,
    /// Added to the joint value to give the D-H θ, radians.
    #[serde(default)]
    pub theta_offset_rad: f64,
    /// Lower limit, radians.
    pub min_rad: f64,
    /// Upper limit, radians.
    pub max_rad: f64,
    /// Speed limit, rad/s.
    #[serde(default = "default_joint_velocity")]
    pub max_velocity_rad_per_s: f64,
    /// Acceleration limit, rad/s²; left out, the core derives one from the speed limit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_acceleration_rad_per_s2: Option<f64>,
    /// Jerk limit, rad/s³, what planned motions keep to; left out, the core derives one
    /// from the acceleration limit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_jerk_rad_per_s3: Option<f64>,
}

/// From the last joint's frame to the tool point.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "ts", derive(tsify::Tsify))]
pub struct Tool {
    /// Along the last joint's x axis, metres.
    pub a_m: f64,
    /// About the last joint's x axis, radians.
    #[serde(default)]
    pub alpha_rad: f64,
    /// Along the tool's z axis, metres.
    #[serde(default)]
    pub d_m: f64,
    /// Fixed rotation about z, radians.
    #[serde(default)]
    pub theta_rad: f64,
}

/// A robot, as `assets/robots/*.json` writes it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "ts", derive(tsify::Tsify))]
pub struct RobotDescription {
    /// A display name.
    pub name: String,
    /// Where the numbers come from.
    #[serde(default)]
    pub source: String,
    /// `"modified_dh"`.
    pub convention: String,
    /// The joints, base first.
    pub joints: Vec<Joint>,
    /// From the last joint to the tool point.
    #[serde(default)]
    pub tool: Tool,
    /// The home configuration, radians (the middle of each range when absent).
    #[serde(default)]
    pub home_rad: Option<Vec<f64>>,
    /// What hangs on the force sensor at the tool, when a calibration is stored.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub payload: Option<Payload>,
}

/// What hangs on the force sensor at the tool and the sensor's offsets, tool frame: the
/// gravity and payload compensation takes its weight off every sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "ts", derive(tsify::Tsify))]
#[serde(deny_unknown_fields)]
pub struct Payload {
    /// Mass, kg.
    pub mass_kg: f64,
    /// Centre of gravity, metres (zero when a 3-axis sensor measured it).
    #[serde(default)]
    pub com_m: [f64; 3],
    /// The sensor's force offset, newtons.
    #[serde(default)]
    pub force_bias_n: [f64; 3],
    /// The sensor's torque offset, newton-metres.
    #[serde(default)]
    pub torque_bias_nm: [f64; 3],
}

crate::convert_both_ways!(Payload, dragteach_core::payload::Payload, {
    mass_kg, com_m, force_bias_n, torque_bias_nm,
});

crate::convert_both_ways!(Joint, JointDescription, {
    name, a_m, alpha_rad, d_m, theta_offset_rad, min_rad, max_rad, max_velocity_rad_per_s,
    max_acceleration_rad_per_s2, max_jerk_rad_per_s3,
});

crate::convert_both_ways!(Tool, ToolDescription, { a_m, alpha_rad, d_m, theta_rad });

impl From<&dragteach_core::RobotDescription> for RobotDescription {
    fn from(r: &dragteach_core::RobotDescription) -> Self {
        Self {
            name: r.name.clone(),
            source: r.source.clone(),
            convention: r.convention.clone(),
            joints: r.joints.iter().cloned().map(Joint::from).collect(),
            tool: r.tool.clone().into(),
            home_rad: r.home_rad.clone(),
            payload: r.payload.map(Payload::from),
        }
    }
}

impl From<RobotDescription> for dragteach_core::RobotDescription {
    fn from(r: RobotDescription) -> Self {
        Self {
            name: r.name,
            source: r.source,
            convention: r.convention,
            joints: r.joints.into_iter().map(JointDescription::from).collect(),
            tool: r.tool.into(),
            home_rad: r.home_rad,
            payload: r.payload.map(Into::into),
        }
    }
}
