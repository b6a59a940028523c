//! A planned program as a ROS `trajectory_msgs/JointTrajectory` in JSON, the form ROS
//! tools read (rosbridge, a JSON-to-message converter): joint names, and points with
//! positions, velocities, accelerations and `time_from_start` as `{sec, nanosec}`. The
//! points sample the planned motion at a fixed interval, so that a controller interpolating
//! between them (a quintic through position, velocity and acceleration) follows the same
//! jerk-limited path, straight lines and blends included.

use serde::{Deserialize, Serialize};

use crate::check::Plan;

/// The interval between the points of an exported trajectory, seconds.
pub const EXPORT_INTERVAL_S: f64 = 0.02;

/// `builtin_interfaces/Time` and `Duration`: whole seconds and nanoseconds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct RosTime {
    /// Whole seconds.
    pub sec: i32,
    /// Nanoseconds, 0 to 999 999 999.
    pub nanosec: u32,
}

impl RosTime {
    /// `t_s` (≥ 0) rounded to the nanosecond.
    pub fn from_s(t_s: f64) -> Self {
        let ns = (t_s.max(0.0) * 1e9).round() as u64;
        Self {
            sec: i32::try_from(ns / 1_000_000_000).unwrap_or(i32::MAX),
            nanosec: (ns % 1_000_000_000) as u32,
        }
    }

    /// In seconds.
    pub fn as_s(&self) -> f64 {
        f64::from(self.sec) + f64::from(self.nanosec) * 1e-9
    }
}

/// `std_msgs/Header`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct RosHeader {
    /// Left at zero: start when received.
    pub stamp: RosTime,
    /// The base frame's name, empty: the robot's own base.
    pub frame_id: String,
}

/// `trajectory_msgs/JointTrajectoryPoint`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointTrajectoryPoint {
    /// rad.
    pub positions: Vec<f64>,
    /// rad/s.
    pub velocities: Vec<f64>,
    /// rad/s².
    pub accelerations: Vec<f64>,
    /// Empty: no efforts.
    pub effort: Vec<f64>,
    /// From the trajectory's start.
    pub time_from_start: RosTime,
}

/// `trajectory_msgs/JointTrajectory`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointTrajectory {
    /// The header.
    pub header: RosHeader,
    /// The joints' names, base first.
    pub joint_names: Vec<String>,
    /// The points, every [`EXPORT_INTERVAL_S`] and at the end.
    pub points: Vec<JointTrajectoryPoint>,
}

impl JointTrajectory {
    /// The planned motion of `plan` (from its first waypoint, at full speed), with the
    /// robot's joint names.
    pub fn of(plan: &Plan, joint_names: &[String]) -> Self {
        let dof = plan.path.dof();
        let duration = plan.path.duration_s();
        let steps = (duration / EXPORT_INTERVAL_S).ceil().max(0.0) as usize;
        let mut cursor = 0;
        let points = (0..=steps)
            .map(|n| {
                let t = (n as f64 * EXPORT_INTERVAL_S).min(duration);
                let s = plan.path.state_at(t, &mut cursor);
                JointTrajectoryPoint {
                    positions: s.q.as_slice()[..dof].to_vec(),
                    velocities: s.dq.as_slice()[..dof].to_vec(),
                    accelerations: s.ddq.as_slice()[..dof].to_vec(),
                    effort: Vec::new(),
                    time_from_start: RosTime::from_s(t),
                }
            })
            .collect();
        Self {
            header: RosHeader::default(),
            joint_names: joint_names.to_vec(),
            points,
        }
    }

    /// As JSON.
    pub fn to_json(&self) -> String {
        // Plain data of numbers and strings: serializing cannot fail.
        serde_json::to_string(self).unwrap_or_default()
    }

    /// From JSON.
    pub fn from_json(text: &str) -> Result<Self, serde_json::Error> {
        serde_json::from_str(text)
    }
}
