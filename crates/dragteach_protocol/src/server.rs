//! Server → client messages.

use dragteach_core::safety::Bound;
use dragteach_core::{ControlMode, Faults, Robot, RobotError};
use serde::{Deserialize, Serialize};

use crate::error::{ErrorCode, ProtocolError};
use crate::params::Params;
use crate::program::{ProgramIssue, ProgramStatus};
use crate::robot::RobotDescription;
use crate::safety::Safety;

/// The number the server gives each connection, counting from 1.
#[cfg_attr(feature = "ts", tsify::declare)]
pub type ClientId = u64;

/// The server message types of this version (a client ignores the others: a newer
/// server's).
pub const SERVER_TYPES: &[&str] = &[
    "hello",
    "state",
    "control",
    "error",
    "params",
    "recording",
    "pong",
];

/// A message from the bridge to a client.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
#[non_exhaustive]
pub enum ServerMessage {
    /// The first message on every connection.
    Hello(Box<Hello>),
    /// The arm, the force, the controller and the loop, sent at `state_rate_hz`.
    State(Box<BridgeState>),
    /// Who controls changed (also sent in `hello`).
    Control(ControlInfo),
    /// A message was refused or a command failed; nothing of it was applied.
    Error {
        /// For people.
        message: String,
        /// For programs.
        code: ErrorCode,
        /// The `"type"` of the message that was refused, when it had a known one.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        request: Option<String>,
        /// With `rejected_program`: every issue of the refused program, by waypoint and part
        /// (the message says the same in words).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        issues: Option<Vec<ProgramIssue>>,
    },
    /// The controller's parameters changed (an accepted `set_params`, from any client):
    /// every connection gets the full set.
    Params {
        /// The parameters now in force (blended in by the controller).
        params: Params,
    },
    /// Answer to `get_recording`: the bridge's current recording (recorded there or
    /// uploaded), in the form of a saved one.
    Recording {
        /// The recording.
        recording: dragteach_teach::Recording,
    },
    /// Answer to `ping`.
    Pong {
        /// The ping's id.
        id: u64,
        /// Server time, seconds since the server started.
        t_s: f64,
    },
}

impl ServerMessage {
    /// An `error` for a refused message.
    pub fn from_error(error: &ProtocolError) -> Self {
        let request = match error {
            ProtocolError::Invalid { type_name, .. } => Some(type_name.clone()),
            ProtocolError::OutOfRange { type_name, .. } => Some((*type_name).to_string()),
            _ => None,
        };
        ServerMessage::Error {
            message: error.to_string(),
            code: error.code(),
            request,
            issues: None,
        }
    }

    /// The JSON text of this message.
    pub fn to_json(&self) -> String {
        // Plain data with string keys: serializing cannot fail; non-finite floats become null.
        serde_json::to_string(self).unwrap_or_default()
    }

    /// Parses a server message (for clients).
    pub fn parse(text: &str) -> Result<Self, ProtocolError> {
        serde_json::from_str(text).map_err(|e| ProtocolError::Malformed {
            reason: e.to_string(),
        })
    }
}

/// The first message: what this server is and what this connection may do.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Hello {
    /// [`crate::PROTOCOL_VERSION`] of the server.
    pub protocol_version: u32,
    /// Server name and version, e.g. `dragteach 0.1.0`.
    pub server: String,
    /// This connection's id.
    pub client_id: ClientId,
    /// The robot as a modified D-H table. A chain without the D-H form has its name and
    /// source only here (convention `"none"`, no joints): `robot_urdf` describes it.
    pub robot: RobotDescription,
    /// The robot as URDF with dragteach's elements (`Robot::to_urdf`): any serial chain, D-H
    /// or not, with its link names, tool frame, home and visuals. Absent from servers that
    /// predate it. [`Hello::build_robot`] builds the robot from it where it is given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robot_urdf: Option<String>,
    /// Joint limits, as the controller uses them.
    pub limits: Limits,
    /// The controller's parameters now.
    pub params: Params,
    /// Control period, seconds (1 ms).
    pub period_s: f64,
    /// Rate at which `state` is sent.
    pub state_rate_hz: f64,
    /// A `virtual_force` older than this is dropped (deadman), seconds.
    pub deadman_s: f64,
    /// Which sensor and arm drivers run (`sim`, `ascii:…`).
    pub sensor: String,
    /// The arm driver.
    pub arm: String,
    /// Who controls.
    pub control: ControlInfo,
    /// The safety configuration the bridge started with: the ceilings and floors no
    /// `set_params` may pass, and the zones. Absent from servers that predate it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub safety: Option<Safety>,
}

impl Hello {
    /// The bridge's robot: read from `robot_urdf` where the server gave it, else built from
    /// the D-H table `robot` (servers that predate `robot_urdf`).
    ///
    /// # Errors
    /// The core's, where the URDF or the table does not describe a valid robot.
    pub fn build_robot(&self) -> Result<Robot, RobotError> {
        match &self.robot_urdf {
            Some(text) => Robot::from_urdf(text, None, None),
            None => Robot::from_description(self.robot.clone().into()),
        }
    }
}

/// Joint limits, one entry per joint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Limits {
    /// Lower limits, radians.
    pub min_rad: Vec<f64>,
    /// Upper limits, radians.
    pub max_rad: Vec<f64>,
    /// Velocity limits, rad/s.
    pub max_velocity_rad_per_s: Vec<f64>,
    /// Acceleration limits, rad/s² (absent from servers that predate them).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub max_acceleration_rad_per_s2: Vec<f64>,
}

/// Who controls the arm, as seen by one connection.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "ts", derive(tsify::Tsify))]
pub struct ControlInfo {
    /// True when this connection controls.
    pub you_control: bool,
    /// True when this connection gave a valid token (it may ask for control).
    pub can_control: bool,
    /// The controlling connection, if any.
    pub controller: Option<ClientId>,
}

/// The controller's mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "ts", derive(tsify::Tsify))]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum Mode {
    /// Following the force.
    Guiding,
    /// Following a replayed path.
    Tracking,
    /// A joint move (to home).
    Moving,
    /// At rest because of a fault.
    Holding,
    /// Emergency stop, latched until `reset`.
    EStopped,
    /// The arm is disabled (starting, or shutting down).
    Disabled,
}

impl From<ControlMode> for Mode {
    fn from(mode: ControlMode) -> Self {
        match mode {
            ControlMode::Guiding => Mode::Guiding,
            ControlMode::Tracking => Mode::Tracking,
            ControlMode::Moving => Mode::Moving,
            ControlMode::Holding => Mode::Holding,
            ControlMode::EStopped => Mode::EStopped,
        }
    }
}

/// Active faults. Any of them brings the arm to rest.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "ts", derive(tsify::Tsify))]
pub struct StateFaults {
    /// No force sample within the controller's timeout.
    pub stale_force: bool,
    /// A non-finite force sample was dropped.
    pub non_finite_force: bool,
    /// The arm's measured joints were not finite or too far from the command.
    pub bad_joint_measurement: bool,
    /// The sensor driver reports a fault (see [`SensorStatus::fault`]).
    pub sensor: bool,
    /// The controlling client's virtual force expired (deadman).
    pub watchdog: bool,
    /// The arm driver reports a fault.
    pub arm: bool,
    /// A push past `replay_stop_force_n` stopped a replay; the arm holds until the replay
    /// is stopped or reset.
    #[serde(default)]
    pub pushed: bool,
}

impl From<Faults> for StateFaults {
    /// The controller's own faults; the driver faults (`sensor`, `watchdog`, `arm`), which
    /// reach the controller as one external fault, are the caller's to fill in.
    fn from(f: Faults) -> Self {
        Self {
            stale_force: f.stale_force,
            non_finite_force: f.non_finite_force,
            bad_joint_measurement: f.bad_joint_measurement,
            pushed: f.pushed,
            ..Self::default()
        }
    }
}

/// The force sensor's status.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "ts", derive(tsify::Tsify))]
pub struct SensorStatus {
    /// Good samples per second, measured over the last second.
    pub rate_hz: f64,
    /// Good samples since start.
    pub samples: u64,
    /// Frames refused since start (garbage, partial, out of range).
    pub errors: u64,
    /// Why the sensor is faulted, if it is (`silent`, `garbage`, `partial_frame`,
    /// `out_of_range`, `not_finite`, `io`, `taring`).
    pub fault: Option<String>,
    /// The last good sample after calibration, newtons (tool frame = base frame).
    pub force_n: [f64; 3],
    /// Its torque, newton-metres; left out for a 3-axis sensor.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub torque_nm: Option<[f64; 3]>,
    /// 3 (force) or 6 (force and torque); left out for 3.
    #[serde(default = "three_axes", skip_serializing_if = "is_three")]
    pub axes: usize,
}

fn three_axes() -> usize {
    3
}

fn is_three(axes: &usize) -> bool {
    *axes == 3
}

/// Timing of the control loop, over the last second (and since start for the maxima).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "ts", derive(tsify::Tsify))]
pub struct LoopStats {
    /// Ticks since start.
    pub cycles: u64,
    /// Median |actual period − nominal period|, microseconds, last second.
    pub jitter_p50_us: f64,
    /// 99th percentile of the same.
    pub jitter_p99_us: f64,
    /// Largest of the same, last second.
    pub jitter_max_us: f64,
    /// Largest since start.
    pub jitter_max_total_us: f64,
    /// Deadlines skipped because a tick came more than a period late, since start.
    pub missed_cycles: u64,
    /// Ticks that started more than 2 ms after their deadline, since start.
    pub overruns_2ms: u64,
    /// Median time the tick itself took (sensor, controller, arm), microseconds.
    pub tick_cost_p50_us: f64,
    /// 99th percentile of the same.
    pub tick_cost_p99_us: f64,
    /// Largest of the same, last second.
    pub tick_cost_max_us: f64,
}

/// The teach recorder.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "ts", derive(tsify::Tsify))]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum TeachState {
    /// Nothing running.
    Idle,
    /// Recording.
    Recording,
    /// Replaying.
    Replaying,
}

/// The teach recorder's status.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "ts", derive(tsify::Tsify))]
pub struct TeachStatus {
    /// What it does.
    pub state: TeachState,
    /// Samples in the recording.
    pub samples: usize,
    /// Length of the recording, seconds.
    pub duration_s: f64,
}

/// The arm and everything around it, at one tick.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BridgeState {
    /// Server time, seconds since start.
    pub t_s: f64,
    /// The controller tick.
    pub tick: u64,
    /// Measured joints, radians.
    pub q_rad: Vec<f64>,
    /// Commanded joints, radians.
    pub q_command_rad: Vec<f64>,
    /// Measured end-effector position, metres, base frame.
    pub position_m: [f64; 3],
    /// Admittance reference position, metres.
    pub reference_m: [f64; 3],
    /// Commanded end-effector velocity, m/s.
    pub velocity_m_per_s: [f64; 3],
    /// The force the admittance acts on (filtered, deadband, axis mask), newtons.
    pub force_n: [f64; 3],
    /// The force given to the controller (sensor + virtual), newtons, before filtering.
    pub force_raw_n: [f64; 3],
    /// The virtual force in effect (zero when none or expired), newtons.
    pub virtual_force_n: [f64; 3],
    /// In the full pose task (`params.task` `pose` on six joints or more): the torque given
    /// to the controller (the sensor's, less the payload's, in the base frame), N·m, and the
    /// tool frame's commanded angular velocity, rad/s. Absent in the position task.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub torque_n_m: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[allow(missing_docs)] // Documented with `torque_n_m`.
    pub angular_velocity_rad_per_s: Option<[f64; 3]>,
    /// W(q) at the commanded configuration.
    pub w: f64,
    /// Mode.
    pub mode: Mode,
    /// Faults.
    pub faults: StateFaults,
    /// The sensor.
    pub sensor: SensorStatus,
    /// Loop timing.
    pub loop_stats: LoopStats,
    /// The teach recorder.
    pub teach: TeachStatus,
    /// The controlling connection, if any.
    pub controller: Option<ClientId>,
    /// The limits of the safety envelope that bound the command (`joint_position`,
    /// `joint_speed`, `joint_acceleration`, `tool_speed`, `origin_speed`, `zone`, `braking`);
    /// empty when none did.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub bound: Vec<String>,
    /// True while the configuration optimization moves the arm in its self-motion (only
    /// while a hand guides it).
    #[serde(default)]
    pub optimizing: bool,
    /// True while a zone wall turns the tool's motion along it.
    #[serde(default)]
    pub sliding: bool,
    /// The uploaded teach program and its run; left out while none was uploaded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub program: Option<ProgramStatus>,
    /// The payload taken off the sensor's samples and the latest calibration; left out
    /// while there is neither.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub payload: Option<PayloadStatus>,
}

/// The gravity and payload compensation (`state.payload`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "ts", derive(tsify::Tsify))]
pub struct PayloadStatus {
    /// The payload whose weight is taken off every sample, if any.
    pub active: Option<crate::robot::Payload>,
    /// The latest guided calibration, if one ran.
    pub calibration: Option<PayloadCalibration>,
}

/// Where a guided payload calibration is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "ts", derive(tsify::Tsify))]
#[serde(rename_all = "snake_case")]
pub enum CalibrationPhase {
    /// Moving to a pose.
    Moving,
    /// Still at a pose, averaging the sensor.
    Measuring,
    /// Fitted; the payload is active.
    Done,
    /// Ended without a fit: `error` says why.
    Failed,
}

/// A guided payload calibration's progress and outcome.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "ts", derive(tsify::Tsify))]
pub struct PayloadCalibration {
    /// Where it is.
    pub phase: CalibrationPhase,
    /// The pose being moved to or measured, from 1.
    pub pose: usize,
    /// Poses in all.
    pub poses: usize,
    /// Root-mean-square force residual of the fit, newtons (done only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub force_rms_n: Option<f64>,
    /// Likewise for torque, newton-metres (done, 6-axis sensors only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub torque_rms_nm: Option<f64>,
    /// Why it failed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

/// The names of the limits that bound, for [`BridgeState::bound`].
pub fn bound_names(bound: &Bound) -> Vec<String> {
    bound.names().map(str::to_string).collect()
}
