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

use serde::Serialize;

use crate::Vec3;
use crate::admittance::{AdmittanceParams, ForceConditioner};
use crate::error::ParamError;
use crate::ik::IkMethod;
use crate::ik::step::{self, Linearization, StepKind};
use crate::kinematics::{Chain, fastest_point_speed, jacobian_of};
use crate::objective;
use crate::robot::{JointVector, Robot};
use crate::safety::{Bound, Envelope, EnvelopeLimits, SafetyConfig};
use crate::trajectory::MinimumJerk;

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
    /// Emergency stop: no motion until [`Controller::reset`].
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
    /// cleared (the player stops) or [`Controller::reset`].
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
    /// W at the commanded configuration.
    pub w: f64,
    /// Mode.
    pub mode: ControlMode,
    /// Active faults.
    pub faults: Faults,
    /// How the IK step was computed.
    pub step_kind: StepKind,
    /// True when a joint speed limit scaled this tick's step down.
    pub joint_speed_limited: bool,
    /// True when the Cartesian speed cap limited this tick.
    pub speed_capped: bool,
    /// Which limits of the safety envelope bound this tick's command.
    pub bound: Bound,
    /// True while the configuration optimization moves the arm in its self-motion (only
    /// while a hand guides it).
    pub optimizing: bool,
    /// True when a zone wall turned the tool's motion along it.
    pub sliding: bool,
}

/// Parameters as currently in force, blending toward the set ones.
#[derive(Debug, Clone, Copy)]
struct Blended {
    ka: f64,
    kp: f64,
    ki: f64,
    kd: f64,
    speed_cap: f64,
    acceleration: f64,
    deadband: f64,
    saturation: f64,
    null_gain: f64,
    optimize_weight: f64,
    margin: f64,
    speed_fraction: f64,
    mask: Vec3,
}

impl Blended {
    fn target(p: &AdmittanceParams) -> Self {
        Self {
            ka: p.admittance_m_per_n_s,
            kp: p.kp_per_s,
            ki: p.ki_per_s2,
            kd: p.kd,
            speed_cap: p.speed_cap_m_per_s,
            acceleration: p.acceleration_limit_m_per_s2,
            deadband: p.deadband_n,
            saturation: p.saturation_n,
            null_gain: p.null_space_gain_per_s,
            optimize_weight: if p.optimize { 1.0 } else { 0.0 },
            margin: p.joint_limit_margin_rad,
            speed_fraction: p.joint_speed_fraction,
            mask: Vec3::new(
                f64::from(u8::from(p.axis_mask[0])),
                f64::from(u8::from(p.axis_mask[1])),
                f64::from(u8::from(p.axis_mask[2])),
            ),
        }
    }

    /// Moves toward `t` by the fraction `k`. What tightens a limit takes effect at once (a
    /// lower cap, saturation or joint speed, a larger deadband or margin, a masked axis);
    /// only loosening is blended in.
    fn blend_toward(&mut self, t: &Self, k: f64) {
        let mix = |a: &mut f64, b: f64| *a += (b - *a) * k;
        let lower_at_once = |a: &mut f64, b: f64| {
            if b < *a { *a = b } else { *a += (b - *a) * k }
        };
        let raise_at_once = |a: &mut f64, b: f64| {
            if b > *a { *a = b } else { *a += (b - *a) * k }
        };
        mix(&mut self.ka, t.ka);
        mix(&mut self.kp, t.kp);
        mix(&mut self.ki, t.ki);
        mix(&mut self.kd, t.kd);
        mix(&mut self.null_gain, t.null_gain);
        mix(&mut self.optimize_weight, t.optimize_weight);
        lower_at_once(&mut self.speed_cap, t.speed_cap);
        lower_at_once(&mut self.acceleration, t.acceleration);
        lower_at_once(&mut self.saturation, t.saturation);
        lower_at_once(&mut self.speed_fraction, t.speed_fraction);
        raise_at_once(&mut self.deadband, t.deadband);
        raise_at_once(&mut self.margin, t.margin);
        for i in 0..3 {
            lower_at_once(&mut self.mask[i], t.mask[i]);
        }
    }
}

/// Integral of the position error is clamped to this (m·s).
const MAX_INTEGRAL_M_S: f64 = 0.05;

/// The configuration optimization's self-motion turns no joint faster than this, rad/s: a
/// person guiding the arm sees the elbow drift, not swing.
pub const SELF_MOTION_MAX_SPEED_RAD_PER_S: f64 = 0.5;

/// A joint move uses at most this fraction of each joint's velocity and acceleration limits.
pub const MOVE_LIMIT_FRACTION: f64 = 0.5;
/// A joint move lasts at least this long, s.
pub const MOVE_MIN_DURATION_S: f64 = 0.5;
/// A joint move has arrived when the command is this close to its target, rad (and at rest,
/// rad/s).
const MOVE_ARRIVED_RAD: f64 = 1e-6;
/// A joint move held short of its target ends this long after its profile, once at rest, s.
const MOVE_SETTLE_S: f64 = 0.5;

/// A joint move refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum MoveError {
    /// The e-stop is latched.
    #[error("the emergency stop is latched: reset first")]
    EStopped,
    /// The target is not a configuration of this robot within its limits.
    #[error("move target: {0}")]
    Target(#[from] crate::error::RobotError),
}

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
    track_target: Option<Vec3>,
    joint_move: Option<MinimumJerk>,
    /// The latest setpoint of a joint stream (a teach program's player).
    joint_setpoint: Option<JointVector>,
    estopped: bool,
    synced: bool,
    faults: Faults,
    out: ControlOutput,
}

/// What the mode computed before the envelope.
struct Proposal {
    q: JointVector,
    velocity: Vec3,
    step_kind: StepKind,
    joint_speed_limited: bool,
    speed_capped: bool,
    optimizing: bool,
    sliding: bool,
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
        let target = Blended::target(&params);
        let out = ControlOutput {
            tick: 0,
            q_command: home,
            position_m: p,
            reference_m: p,
            velocity_m_per_s: Vec3::zeros(),
            force_raw_n: Vec3::zeros(),
            force_n: Vec3::zeros(),
            w: objective::w(&robot, &home),
            mode: ControlMode::Guiding,
            faults: Faults::default(),
            step_kind: StepKind::Exact,
            joint_speed_limited: false,
            speed_capped: false,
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
            force_time_s: None,
            q_cmd: home,
            chain_cmd: chain,
            t_prev_s: None,
            x_ref: p,
            v_ref: Vec3::zeros(),
            v_cmd: Vec3::zeros(),
            e_prev: Vec3::zeros(),
            e_int: Vec3::zeros(),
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

    /// Replaces the parameters. Rejected as a whole when any is invalid or past a ceiling or
    /// floor of the safety configuration; otherwise the continuous ones are blended in over
    /// `blend_time_s` (what tightens a limit at once).
    pub fn set_params(&mut self, params: AdmittanceParams) -> Result<(), ParamError> {
        params.validate()?;
        self.safety.check(&params)?;
        Self::check_method(&self.robot, params.ik_method)?;
        self.target = Blended::target(&params);
        self.params = params;
        Ok(())
    }

    /// Records the latest force sample (N, in the base frame) taken at `t_s`. A non-finite
    /// sample is dropped, faults the controller until a good one arrives, and is reported.
    pub fn set_force(&mut self, force_n: [f64; 3], t_s: f64) -> Result<(), ForceRejected> {
        if !force_n.iter().all(|v| v.is_finite()) || !t_s.is_finite() {
            self.faults.non_finite_force = true;
            return Err(ForceRejected { force_n });
        }
        self.faults.non_finite_force = false;
        self.force_raw = Vec3::new(force_n[0], force_n[1], force_n[2]);
        self.force_time_s = Some(t_s);
        Ok(())
    }

    /// Raises or clears a fault reported from outside (a sensor driver that sees garbage or
    /// silence, say): while raised the arm is held at rest, as for the controller's own
    /// faults; clearing it resumes.
    pub fn set_external_fault(&mut self, faulted: bool) {
        self.faults.external = faulted;
    }

    /// Follows a point instead of the force (teach replay); `None` returns to guiding and
    /// clears a push stop. While a push stop is latched new targets are ignored. A target
    /// ends a joint stream ([`Controller::set_joint_setpoint`]), as a setpoint ends tracking:
    /// the latest of the two is followed.
    pub fn set_tracking_target(&mut self, target_m: Option<[f64; 3]>) {
        match target_m {
            None => {
                self.track_target = None;
                self.faults.pushed = false;
            }
            Some(_) if self.faults.pushed => {}
            Some(t) => {
                self.track_target = t
                    .iter()
                    .all(|v| v.is_finite())
                    .then(|| Vec3::new(t[0], t[1], t[2]));
                if self.track_target.is_some() && self.joint_setpoint.take().is_some() {
                    self.resync_reference();
                }
            }
        }
    }

    /// Starts a joint-space move to `target` (home, say): a minimum-jerk profile within
    /// [`MOVE_LIMIT_FRACTION`] of the joint limits, through the same envelope as everything
    /// else. A push past `replay_stop_force_n`, a fault or the e-stop stops it.
    pub fn move_to(&mut self, target: &JointVector) -> Result<(), MoveError> {
        if self.estopped {
            return Err(MoveError::EStopped);
        }
        self.robot.check_limits(target)?;
        // A target in the margin band is taken to its edge: the envelope would hold the
        // command there anyway.
        let mut target = *target;
        self.robot
            .clamp_to_limits(&mut target, self.params.joint_limit_margin_rad);
        self.track_target = None;
        self.joint_setpoint = None;
        self.faults.pushed = false;
        self.joint_move = Some(MinimumJerk::new(
            &self.robot,
            &self.q_cmd,
            &target,
            MOVE_LIMIT_FRACTION,
            MOVE_MIN_DURATION_S,
        ));
        Ok(())
    }

    /// Follows a stream of joint setpoints (a teach program's player gives one each tick),
    /// in [`ControlMode::Moving`] and through the same envelope as everything else; `None`
    /// ends the stream, returns to guiding and clears a push stop. A push past
    /// `replay_stop_force_n`, a fault or the e-stop ends the stream (the command brakes
    /// within the envelope); while a push stop is latched, or the e-stop, new setpoints are
    /// ignored, as are setpoints that are not finite. A joint move or tracking in progress
    /// ends; a later tracking target or joint move ends the stream in turn.
    pub fn set_joint_setpoint(&mut self, q: Option<&JointVector>) {
        match q {
            None => {
                self.joint_setpoint = None;
                self.faults.pushed = false;
            }
            Some(_) if self.faults.pushed || self.estopped => {}
            Some(q) => {
                let n = self.robot.dof();
                if (0..n).all(|i| q[i].is_finite()) {
                    let mut q = *q;
                    for i in n..crate::MAX_JOINTS {
                        q[i] = 0.0;
                    }
                    if self.joint_move.take().is_some() {
                        self.resync_reference();
                    }
                    self.track_target = None;
                    self.joint_setpoint = Some(q);
                }
            }
        }
    }

    /// The setpoint of the joint stream being followed.
    pub fn joint_setpoint(&self) -> Option<&JointVector> {
        self.joint_setpoint.as_ref()
    }

    /// Ends a joint move where it is (the command brakes within the envelope).
    pub fn stop_move(&mut self) {
        if self.joint_move.take().is_some() {
            self.resync_reference();
        }
    }

    /// True while a joint move runs.
    pub fn is_moving(&self) -> bool {
        self.joint_move.is_some()
    }

    /// Emergency stop: latched until [`Controller::reset`]. The command brakes at the joint
    /// acceleration limits (a controlled stop on the path) and then holds.
    pub fn estop(&mut self) {
        self.estopped = true;
        self.v_ref = Vec3::zeros();
        self.joint_move = None;
        self.joint_setpoint = None;
    }

    /// True while the e-stop is latched.
    pub fn is_estopped(&self) -> bool {
        self.estopped
    }

    /// Clears the e-stop and faults and re-synchronizes to the arm on the next tick.
    pub fn reset(&mut self) {
        self.estopped = false;
        self.faults = Faults::default();
        self.track_target = None;
        self.joint_move = None;
        self.joint_setpoint = None;
        self.force_time_s = None;
        self.force_raw = Vec3::zeros();
        self.synced = false;
    }

    /// Re-synchronizes the command and the reference to a measured configuration (start-up,
    /// after a reset, after the simulated arm was moved by hand). The command starts at rest
    /// where the arm is, even outside the limits: the envelope then brings it back in at the
    /// allowed speed. Parameters still blending toward the ones set take their final values
    /// at once: nothing is moving, so nothing can jump.
    pub fn sync_to(&mut self, q_measured: &JointVector) {
        self.q_cmd = *q_measured;
        for i in self.robot.dof()..crate::MAX_JOINTS {
            self.q_cmd[i] = 0.0;
        }
        self.chain_cmd = self.robot.chain(&self.q_cmd);
        self.envelope.reset();
        self.t_prev_s = None;
        self.resync_reference();
        self.conditioner.reset();
        self.active = self.target;
        self.active.optimize_weight = 0.0;
        self.synced = true;
        self.out.q_command = self.q_cmd;
    }

    /// Ends a joint move or a joint stream; the reference restarts at the command when one
    /// ran.
    fn end_joint_motion(&mut self) {
        let moved = self.joint_move.take().is_some();
        let streamed = self.joint_setpoint.take().is_some();
        if moved || streamed {
            self.resync_reference();
        }
    }

    /// The admittance reference restarts at the command, at rest.
    fn resync_reference(&mut self) {
        self.x_ref = self.chain_cmd.tool_position;
        self.v_ref = Vec3::zeros();
        self.v_cmd = Vec3::zeros();
        self.e_prev = Vec3::zeros();
        self.e_int = Vec3::zeros();
    }

    /// The period this tick covers: the parameter, or less when ticks come faster (a caller
    /// that ticks every millisecond while `period_s` says more never gets more motion per
    /// tick than the limits allow for the time that passed).
    fn period_of(&mut self, t_s: f64) -> f64 {
        let p = self.params.period_s;
        // The first tick after a sync only sets the clock: nothing moves.
        let dt = match self.t_prev_s {
            Some(prev) if t_s.is_finite() => (t_s - prev).clamp(0.0, p),
            _ => 0.0,
        };
        if t_s.is_finite() {
            self.t_prev_s = Some(t_s);
        }
        dt
    }

    /// The limits of the envelope in force now.
    fn envelope_limits(&self) -> EnvelopeLimits {
        let r = &self.robot;
        let m = self.active.margin;
        let mut lo = JointVector::zeros();
        let mut hi = JointVector::zeros();
        for i in 0..r.dof() {
            lo[i] = r.min()[i] + m;
            hi[i] = r.max()[i] - m;
            if lo[i] > hi[i] {
                let mid = 0.5 * (r.min()[i] + r.max()[i]);
                (lo[i], hi[i]) = (mid, mid);
            }
        }
        EnvelopeLimits {
            lo,
            hi,
            max_speed: r.max_velocity() * self.active.speed_fraction,
            max_acceleration: *r.max_acceleration(),
            cap_m_per_s: self.active.speed_cap,
        }
    }

    /// One control period at time `t_s` with the arm's measured joints. Returns the joint
    /// command. Allocation-free.
    pub fn tick(&mut self, t_s: f64, q_measured: &JointVector) -> &ControlOutput {
        let n = self.robot.dof();
        self.out.tick += 1;
        let measured_ok = (0..n).all(|i| q_measured[i].is_finite());
        self.faults.bad_joint_measurement = !measured_ok;
        if measured_ok && !self.synced {
            self.sync_to(q_measured);
        }
        let dt = self.period_of(t_s);
        let blend = if self.params.blend_time_s > 0.0 {
            (dt / self.params.blend_time_s).min(1.0)
        } else {
            1.0
        };

        let x_meas = if measured_ok {
            self.robot.fk(q_measured)
        } else {
            self.out.position_m
        };
        self.faults.stale_force = match self.force_time_s {
            Some(t) => t_s - t > self.params.stale_force_timeout_s,
            None => true,
        };
        let fresh_force = !(self.faults.stale_force || self.faults.non_finite_force);
        // A push (a hand, an obstacle) stops a replay, a joint move or a joint stream, and
        // the arm holds.
        if (self.track_target.is_some()
            || self.joint_move.is_some()
            || self.joint_setpoint.is_some())
            && fresh_force
            && self.force_raw.norm() > self.params.replay_stop_force_n
        {
            self.faults.pushed = true;
            self.track_target = None;
            self.end_joint_motion();
        }
        let faulted = self.faults.non_finite_force
            || self.faults.external
            || self.faults.stale_force
            || self.faults.bad_joint_measurement
            || self.faults.pushed;
        let mode = if self.estopped {
            ControlMode::EStopped
        } else if faulted {
            ControlMode::Holding
        } else if self.joint_move.is_some() || self.joint_setpoint.is_some() {
            ControlMode::Moving
        } else if self.track_target.is_some() {
            ControlMode::Tracking
        } else {
            ControlMode::Guiding
        };
        if mode == ControlMode::Holding {
            self.end_joint_motion();
        }

        let raw = if fresh_force {
            self.force_raw
        } else {
            Vec3::zeros()
        };
        // The self-motion runs only while a hand guides the arm.
        let hand_on = mode == ControlMode::Guiding && soft_force_present(&raw, &self.active);
        let mut target = self.target;
        if !hand_on {
            target.optimize_weight = 0.0;
        }
        self.active.blend_toward(&target, blend);
        if !hand_on {
            // The self-motion stops with the hand (the envelope brakes it).
            self.active.optimize_weight = 0.0;
        }
        let a = self.active;
        let force = self.conditioner.apply(
            &raw,
            dt,
            a.saturation,
            self.params.filter_time_constant_s,
            a.deadband,
            &a.mask,
        );

        let proposal = match mode {
            ControlMode::EStopped => self.hold(),
            _ if !measured_ok => self.hold(),
            ControlMode::Moving => self.follow_move(dt),
            _ => self.admittance(mode, &force, &x_meas, q_measured, dt),
        };

        let limits = self.envelope_limits();
        let (q_next, chain, bound) = self.envelope.limit(
            &self.robot,
            self.safety.zones(),
            &self.chain_cmd,
            &self.q_cmd,
            &proposal.q,
            dt,
            &limits,
        );
        self.q_cmd = q_next;
        self.chain_cmd = chain;
        // The proposal is shaped by the same caps a little inside them (so that the envelope
        // rarely has to act): a cap that held it there holds the command as well.
        let mut bound = bound;
        bound.tool_speed |= proposal.speed_capped;
        bound.joint_speed |= proposal.joint_speed_limited;
        // A move ends once its profile has and the command has come to rest: at the target,
        // or short of it where the envelope holds it (a zone in the way).
        if let Some(m) = &self.joint_move
            && m.done()
            && ((self.q_cmd - m.target()).amax() < MOVE_ARRIVED_RAD
                || m.elapsed_s() > m.duration_s() + MOVE_SETTLE_S)
            && self.envelope.velocity().amax() < MOVE_ARRIVED_RAD
        {
            self.joint_move = None;
            self.resync_reference();
        }

        self.out = ControlOutput {
            tick: self.out.tick,
            q_command: self.q_cmd,
            position_m: x_meas,
            reference_m: self.x_ref,
            velocity_m_per_s: proposal.velocity,
            force_raw_n: self.force_raw,
            force_n: force,
            w: objective::w(&self.robot, &self.q_cmd),
            mode,
            faults: self.faults,
            step_kind: proposal.step_kind,
            joint_speed_limited: bound.joint_speed,
            speed_capped: bound.tool_speed || bound.origin_speed,
            bound,
            optimizing: proposal.optimizing,
            sliding: proposal.sliding,
        };
        &self.out
    }

    /// Stay where the command is: the envelope brakes to it.
    fn hold(&mut self) -> Proposal {
        self.v_ref = Vec3::zeros();
        self.v_cmd = Vec3::zeros();
        Proposal {
            q: self.q_cmd,
            velocity: Vec3::zeros(),
            step_kind: StepKind::Exact,
            joint_speed_limited: false,
            speed_capped: false,
            optimizing: false,
            sliding: false,
        }
    }

    /// The next point of the joint move, or the joint stream's setpoint; the admittance
    /// reference follows the command so guiding resumes without a jump.
    fn follow_move(&mut self, dt: f64) -> Proposal {
        let q = match (&mut self.joint_move, &self.joint_setpoint) {
            (Some(m), _) => m.advance(dt),
            (None, Some(q)) => *q,
            (None, None) => self.q_cmd,
        };
        self.resync_reference();
        Proposal {
            q,
            velocity: Vec3::zeros(),
            step_kind: StepKind::Exact,
            joint_speed_limited: false,
            speed_capped: false,
            optimizing: false,
            sliding: false,
        }
    }

    /// Guiding, tracking and holding: admittance → reference → PID → IK step → joint
    /// limits → following-error clamp.
    fn admittance(
        &mut self,
        mode: ControlMode,
        force: &Vec3,
        x_meas: &Vec3,
        q_measured: &JointVector,
        dt: f64,
    ) -> Proposal {
        let robot = &self.robot;
        let a = self.active;
        // Admittance: the reference velocity.
        let mut v_desired = match (mode, self.track_target) {
            (ControlMode::Guiding, _) => force * a.ka,
            (ControlMode::Tracking, Some(target)) => {
                (target - self.x_ref) * self.params.tracking_gain_per_s
            }
            _ => Vec3::zeros(),
        };
        // Walls: the reference slides along them instead of sinking into them.
        let zones = self.safety.zones();
        let (slid_desired, slid_ref) =
            zones.slide(&self.x_ref, &v_desired, a.acceleration, dt.max(1e-9));
        v_desired = slid_desired;
        let mut speed_capped = false;
        let cap = a.speed_cap;
        if v_desired.norm() > cap {
            v_desired *= cap / v_desired.norm();
            speed_capped = true;
        }
        let max_dv = a.acceleration * dt;
        self.v_ref += limit_norm(v_desired - self.v_ref, max_dv);
        if matches!(mode, ControlMode::Guiding | ControlMode::Holding)
            && v_desired == Vec3::zeros()
            && self.v_ref == Vec3::zeros()
        {
            // At rest (no hand, or a fault), once the reference has stopped: the arm stays
            // where its command brakes to. The reference follows the command, so nothing
            // pulls the arm back, and guiding resumes from where it is.
            self.x_ref = self.chain_cmd.tool_position;
            self.e_prev = self.x_ref - x_meas;
            self.e_int = Vec3::zeros();
            self.v_cmd = Vec3::zeros();
            return Proposal {
                q: self.q_cmd,
                velocity: Vec3::zeros(),
                step_kind: StepKind::Exact,
                joint_speed_limited: false,
                speed_capped,
                optimizing: false,
                sliding: slid_ref,
            };
        }
        self.x_ref += self.v_ref * dt;
        let lead = self.x_ref - x_meas;
        if lead.norm() > self.params.max_reference_lead_m {
            self.x_ref = x_meas + lead * (self.params.max_reference_lead_m / lead.norm());
        }

        // PID on the position error.
        let e = self.x_ref - x_meas;
        let de = if dt > 0.0 {
            (e - self.e_prev) / dt
        } else {
            Vec3::zeros()
        };
        self.e_prev = e;
        self.e_int += e * dt;
        let ni = self.e_int.norm();
        if ni > MAX_INTEGRAL_M_S {
            self.e_int *= MAX_INTEGRAL_M_S / ni;
        }
        let v = self.v_ref + e * a.kp + self.e_int * a.ki + de * a.kd;
        // Walls: the commanded tool point slides along them too.
        let (mut v, slid_cmd) = zones.slide(
            &self.chain_cmd.tool_position,
            &v,
            a.acceleration,
            dt.max(1e-9),
        );
        if v.norm() > cap {
            v *= cap / v.norm();
            speed_capped = true;
        }
        // The acceleration limit holds on what is commanded, not only on the reference.
        let v = self.v_cmd + limit_norm(v - self.v_cmd, max_dv);
        let sliding = slid_ref || slid_cmd;
        self.v_cmd = v;
        let dp = v * dt;

        // IK step at the commanded configuration (its chain walked by the envelope).
        let lin = Linearization {
            j: jacobian_of(&self.chain_cmd),
            chain: self.chain_cmd,
        };
        let method = self.params.ik_method;
        // At rest (a fault) the configuration is left alone too: nothing moves.
        let weight = if mode == ControlMode::Guiding {
            a.optimize_weight
        } else {
            0.0
        };
        let gain = a.null_gain * dt;
        let st = step::split(
            robot,
            method,
            &self.q_cmd,
            &lin,
            &dp,
            (weight > 1e-3).then_some(gain),
        );
        // The self-motion's share, at most SELF_MOTION_MAX_SPEED_RAD_PER_S a joint.
        let mut motion = st.self_motion * weight;
        let most = motion.amax();
        let allowed = SELF_MOTION_MAX_SPEED_RAD_PER_S * dt;
        if most > allowed {
            motion *= allowed / most;
        }
        let mut st = step::Step {
            dq: st.task + motion,
            kind: st.kind,
        };
        let max_delta = robot.max_velocity() * (a.speed_fraction * dt);
        let factor = step::scale_to_joint_speed(robot, &mut st.dq, &max_delta);
        let mut st = step::enforce_joint_limits(robot, &self.q_cmd, &lin, &dp, st, a.margin);
        // Locking joints re-solves the others: scale again, and keep every watched point
        // (the elbow too) under the cap to first order, a little below it so the envelope's
        // exact check rarely has to act.
        let factor = factor.min(step::scale_to_joint_speed(robot, &mut st.dq, &max_delta));
        let point_factor = scale_to_point_speed(
            &self.chain_cmd,
            &mut st.dq,
            cap * dt * PROPOSAL_CAP_FRACTION,
        );
        speed_capped |= point_factor < 1.0;
        let mut q = self.q_cmd + st.dq;
        // The command may not run away from an arm that does not follow.
        let fe = self.params.max_following_error_rad;
        for i in 0..robot.dof() {
            q[i] = q[i].clamp(q_measured[i] - fe, q_measured[i] + fe);
        }
        Proposal {
            q,
            velocity: v,
            step_kind: st.kind,
            joint_speed_limited: factor < 1.0,
            speed_capped,
            optimizing: weight > 1e-3,
            sliding,
        }
    }
}

/// The proposal keeps every watched point's first-order speed this far under the cap: the
/// envelope's exact check then acts only on second-order effects and sudden changes.
const PROPOSAL_CAP_FRACTION: f64 = 0.99;

/// Scales a joint step as a whole so that no joint origin and not the tool point moves more
/// than `max_m` to first order (`Σ_{i<k} z_i × (p_k − o_i) Δq_i` for point k, `z_i Δq_i` for
/// a prismatic joint); the factor.
fn scale_to_point_speed(chain: &Chain, dq: &mut JointVector, max_m: f64) -> f64 {
    let fastest = fastest_point_speed(chain, dq);
    if fastest > max_m && fastest > 0.0 {
        let f = max_m / fastest;
        *dq *= f;
        f
    } else {
        1.0
    }
}

/// `v` shortened to at most `max` (its direction kept).
fn limit_norm(v: Vec3, max: f64) -> Vec3 {
    let n = v.norm();
    if n > max { v * (max / n) } else { v }
}

/// True when the raw force is past the deadband in force (a hand on the arm).
fn soft_force_present(raw: &Vec3, a: &Blended) -> bool {
    raw.component_mul(&a.mask).norm() > a.deadband
}

/// A force sample that was refused.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("force sample [{}, {}, {}] N is not finite; dropped", force_n[0], force_n[1], force_n[2])]
pub struct ForceRejected {
    /// The sample as given.
    pub force_n: [f64; 3],
}
