//! What the controller is doing and what one tick gives out.

use serde::Serialize;

use crate::Vec3;
use crate::ik::step::StepKind;
use crate::robot::JointVector;
use crate::safety::Bound;

/// What the controller is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ControlMode {
    /// Following the hand's force.
    Guiding,
    /// Following a target point (teach replay), force watched for a push.
    Tracking,
    /// A joint-space move (to home, say) or a stream of joint setpoints (a teach program),
    /// force watched for a push.
    Moving,
    /// At rest because of a fault; resumes when the fault clears.
    Holding,
    /// Emergency stop: no motion until [`Controller::reset`](crate::Controller::reset).
    EStopped,
}

/// One fault condition.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Fault {
    /// No force sample within the timeout.
    StaleForce,
    /// A force sample had a NaN or infinite component (it was dropped).
    NonFiniteForce,
    /// The measured joints were not finite or out of reach of the command.
    BadJointMeasurement,
    /// Something outside the controller (a sensor driver, an arm driver) reports a fault.
    External,
    /// A push past `replay_stop_force_n` stopped a replay, a joint move or a joint stream.
    Pushed,
}

/// The set of active faults.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct Faults {
    /// See [`Fault::StaleForce`].
    pub stale_force: bool,
    /// See [`Fault::NonFiniteForce`].
    pub non_finite_force: bool,
    /// See [`Fault::BadJointMeasurement`].
    pub bad_joint_measurement: bool,
    /// See [`Fault::External`].
    pub external: bool,
    /// See [`Fault::Pushed`]: latched until the tracking target or the joint setpoint is
    /// cleared (the player stops) or [`Controller::reset`](crate::Controller::reset).
    pub pushed: bool,
}

impl Faults {
    /// True when any fault is active.
    pub fn any(&self) -> bool {
        self.stale_force
            || self.non_finite_force
            || self.bad_joint_measurement
            || self.external
            || self.pushed
    }

    /// Whether a given fault is active.
    pub fn has(&self, fault: Fault) -> bool {
        match fault {
            Fault::StaleForce => self.stale_force,
            Fault::NonFiniteForce => self.non_finite_force,
            Fault::BadJointMeasurement => self.bad_joint_measurement,
            Fault::External => self.external,
            Fault::Pushed => self.pushed,
        }
    }
}

/// What one tick produced. Plain data, copied out without allocation.
#[derive(Debug, Clone, Copy)]
pub struct ControlOutput {
    /// Ticks so far.
    pub tick: u64,
    /// The joint command to send to the arm.
    pub q_command: JointVector,
    /// Measured end-effector position.
    pub position_m: Vec3,
    /// Admittance reference position.
    pub reference_m: Vec3,
    /// Commanded Cartesian velocity (before the envelope).
    pub velocity_m_per_s: Vec3,
    /// The latest raw force sample (zero when none).
    pub force_raw_n: Vec3,
    /// The force the admittance acted on (filtered, deadband, mask).
    pub force_n: Vec3,
    /// The latest raw torque sample, N·m, base frame (zero when none).
    pub torque_raw_n_m: Vec3,
    /// The torque the rotational admittance acted on (the full pose task only).
    pub torque_n_m: Vec3,
    /// Commanded angular velocity of the tool frame (before the envelope), rad/s.
    pub angular_velocity_rad_per_s: Vec3,
    /// W at the commanded configuration.
    pub w: f64,
    /// Mode.
    pub mode: ControlMode,
    /// Active faults.
    pub faults: Faults,
    /// How the IK step was computed.
    pub step_kind: StepKind,
    /// Which limits of the safety envelope bound this tick's command.
    pub bound: Bound,
    /// True while the configuration optimization moves the arm in its self-motion (only
    /// while a hand guides it).
    pub optimizing: bool,
    /// True when a zone wall turned the tool's motion along it.
    pub sliding: bool,
}

impl ControlOutput {
    /// True when a joint speed limit bound this tick's command (the envelope's, or the
    /// step's scaling a little inside it): [`Bound::joint_speed`], the one source.
    pub fn joint_speed_limited(&self) -> bool {
        self.bound.joint_speed
    }

    /// True when the speed cap bound this tick's command, at the tool or at a joint origin:
    /// [`Bound::tool_speed`] or [`Bound::origin_speed`].
    pub fn speed_capped(&self) -> bool {
        self.bound.tool_speed || self.bound.origin_speed
    }
}
