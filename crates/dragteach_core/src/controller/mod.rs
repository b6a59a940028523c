//! The admittance controller: force in, joint command out, once per period (1 kHz).
//!
//! Each tick:
//! 1. the latest force sample is checked for age, saturated, low-pass filtered, passed
//!    through the soft deadband and the axis mask;
//! 2. the admittance gives the reference velocity `V = Ka·F` (eq. 32, 35), capped in speed and
//!    acceleration, and the reference position integrates it;
//! 3. a PID on the Cartesian position error (reference − measured) adds to the reference
//!    velocity, the sum is capped at the speed limit, and `ΔP = V·T`;
//! 4. the IK step maps ΔP to Δq (eq. 33) with the null-space term when configuration
//!    optimization is on (only while a hand guides the arm); the joint speed and position
//!    limits shape the step;
//! 5. `q_c(k) = q_c(k−1) + Δq` (eq. 34), through the safety envelope
//!    ([`crate::safety::envelope`]), the last stage of every command whatever the mode:
//!    guiding, tracking (replay), a joint move (home), holding, the e-stop's braking.
//!
//! `tick` allocates nothing, takes no lock and does no I/O; its time is bounded (a fixed
//! number of fixed-size operations).
//!
//! The module by concern: `output` (the mode, the faults and what a tick gives out),
//! `blend` (the parameters in force blending toward the set ones), `inputs` (what the
//! caller sets between ticks: force, parameters, targets, moves, e-stop, reset, sync),
//! `tick` (one period, in the order above), `proposal` (what each mode proposes before the
//! envelope: holding, following a move or a stream, the admittance law).

mod blend;
mod inputs;
mod output;
mod pose;
mod proposal;
mod tick;

use nalgebra::Matrix3;

use crate::Vec3;
use crate::admittance::{AdmittanceParams, ForceConditioner};
use crate::error::ParamError;
use crate::ik::IkMethod;
use crate::ik::step::StepKind;
use crate::kinematics::Chain;
use crate::objective;
use crate::robot::{JointVector, Robot};
use crate::safety::{Bound, Envelope, SafetyConfig};
use crate::trajectory::MinimumJerk;

use self::blend::Blended;
pub use self::inputs::{ForceRejected, MoveError};
pub use self::output::{ControlMode, ControlOutput, Fault, Faults};

/// Integral of the position error is clamped to this (m·s).
const MAX_INTEGRAL_M_S: f64 = 0.05;

/// The configuration optimization's self-motion turns no joint faster than this, rad/s: a
/// person guiding the arm sees the elbow drift, not swing.
pub const SELF_MOTION_MAX_SPEED_RAD_PER_S: f64 = 0.5;

/// The orientation reference may lead the measured orientation by at most this much, rad
/// (the full pose task's anti-windup).
const MAX_ROTATION_LEAD_RAD: f64 = 0.1;

/// A joint move uses at most this fraction of each joint's velocity and acceleration limits.
pub const MOVE_LIMIT_FRACTION: f64 = 0.5;
/// A joint move keeps the tool point, the joint origins and the tool's turn within this
/// fraction of the speed caps in force, and each joint within it of its speed limit scaled
/// by `joint_speed_fraction`, so that the envelope need not slow it.
pub const MOVE_CAP_FRACTION: f64 = 0.9;
/// A joint move lasts at least this long, s.
pub const MOVE_MIN_DURATION_S: f64 = 0.5;
/// A joint move has arrived when the command is this close to its target, rad (and at rest,
/// rad/s).
const MOVE_ARRIVED_RAD: f64 = 1e-6;
/// A joint move held short of its target ends this long after its profile, once at rest, s.
const MOVE_SETTLE_S: f64 = 0.5;
/// ... and once the command has been at rest short of it this long, s.
const MOVE_HELD_S: f64 = 0.1;

/// The admittance controller. See the module docs for the law it applies.
///
/// # Examples
/// ```
/// use dragteach_core::{Controller, Robot, SimArm, AdmittanceParams};
/// let robot = Robot::paper_arm();
/// let mut arm = SimArm::new(&robot, robot.home());
/// let mut c = Controller::new(robot, AdmittanceParams::default())?;
/// let start = c.output().position_m;
/// for k in 0..500 {
///     let t = k as f64 * 1e-3;
///     c.set_force([10.0, 0.0, 0.0], t)?; // a 10 N push along +x
///     let q_cmd = c.tick(t, arm.q()).q_command;
///     arm.step(&q_cmd, 1e-3);
/// }
/// assert!(c.output().position_m.x > start.x + 0.02);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone)]
pub struct Controller {
    robot: Robot,
    safety: SafetyConfig,
    params: AdmittanceParams,
    target: Blended,
    active: Blended,
    conditioner: ForceConditioner,
    force_raw: Vec3,
    /// The latest torque sample, base frame (zero from a 3-axis sensor).
    torque_raw: Vec3,
    torque_conditioner: ForceConditioner,
    force_time_s: Option<f64>,
    q_cmd: JointVector,
    /// The chain walked at `q_cmd` (the envelope walks it; the next tick's IK reuses it).
    chain_cmd: Chain,
    envelope: Envelope,
    t_prev_s: Option<f64>,
    x_ref: Vec3,
    v_ref: Vec3,
    v_cmd: Vec3,
    e_prev: Vec3,
    e_int: Vec3,
    /// The orientation reference of the full pose task, and its angular velocity, the
    /// commanded one and the last orientation error.
    r_ref: Matrix3<f64>,
    w_ref: Vec3,
    w_cmd: Vec3,
    er_prev: Vec3,
    /// The augmented step's split of the joints, kept from tick to tick.
    joint_split: crate::ik::null_space::JointSplit,
    track_target: Option<Vec3>,
    joint_move: Option<MinimumJerk>,
    /// The latest setpoint of a joint stream (a teach program's player).
    joint_setpoint: Option<JointVector>,
    estopped: bool,
    synced: bool,
    faults: Faults,
    out: ControlOutput,
}

impl Controller {
    /// A controller at the robot's home pose under the default safety configuration.
    pub fn new(robot: Robot, params: AdmittanceParams) -> Result<Self, ParamError> {
        Self::with_safety(robot, params, SafetyConfig::default())
    }

    /// A controller at the robot's home pose under a safety configuration: `params` must lie
    /// within its ceilings and floors, as every later set must.
    pub fn with_safety(
        robot: Robot,
        params: AdmittanceParams,
        safety: SafetyConfig,
    ) -> Result<Self, ParamError> {
        params.validate()?;
        safety.check(&params)?;
        Self::check_method(&robot, params.ik_method)?;
        let home = robot.home();
        let chain = robot.chain(&home);
        let p = chain.tool_position;
        let target = Blended::target(&params, robot.dof());
        let out = ControlOutput {
            tick: 0,
            q_command: home,
            position_m: p,
            reference_m: p,
            velocity_m_per_s: Vec3::zeros(),
            force_raw_n: Vec3::zeros(),
            force_n: Vec3::zeros(),
            torque_raw_n_m: Vec3::zeros(),
            torque_n_m: Vec3::zeros(),
            angular_velocity_rad_per_s: Vec3::zeros(),
            w: objective::w(&robot, &home),
            mode: ControlMode::Guiding,
            faults: Faults::default(),
            step_kind: StepKind::Exact,
            bound: Bound::default(),
            optimizing: false,
            sliding: false,
        };
        Ok(Self {
            envelope: Envelope::new(robot.dof()),
            robot,
            safety,
            params,
            target,
            active: target,
            conditioner: ForceConditioner::default(),
            force_raw: Vec3::zeros(),
            torque_raw: Vec3::zeros(),
            torque_conditioner: ForceConditioner::default(),
            force_time_s: None,
            q_cmd: home,
            chain_cmd: chain,
            t_prev_s: None,
            x_ref: p,
            v_ref: Vec3::zeros(),
            v_cmd: Vec3::zeros(),
            e_prev: Vec3::zeros(),
            e_int: Vec3::zeros(),
            r_ref: chain.tool_rotation,
            w_ref: Vec3::zeros(),
            w_cmd: Vec3::zeros(),
            er_prev: Vec3::zeros(),
            joint_split: Default::default(),
            track_target: None,
            joint_move: None,
            joint_setpoint: None,
            estopped: false,
            synced: false,
            faults: Faults::default(),
            out,
        })
    }

    fn check_method(robot: &Robot, method: IkMethod) -> Result<(), ParamError> {
        if method == IkMethod::Sampling && robot.planar_structure().is_none() {
            return Err(ParamError::Method {
                method: "sampling",
                reason: "the geometric IK needs the paper's structure (base yaw, then a planar three-link chain)",
            });
        }
        Ok(())
    }

    /// The robot.
    pub fn robot(&self) -> &Robot {
        &self.robot
    }

    /// The safety configuration (fixed at construction).
    pub fn safety(&self) -> &SafetyConfig {
        &self.safety
    }

    /// The parameters set (the ones in force blend toward them).
    pub fn params(&self) -> &AdmittanceParams {
        &self.params
    }

    /// The last tick's output.
    pub fn output(&self) -> &ControlOutput {
        &self.out
    }
}
