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
//!    optimization is on; the joint speed and position limits are enforced;
//! 5. `q_c(k) = q_c(k−1) + Δq` (eq. 34).
//!
//! `tick` allocates nothing, takes no lock and does no I/O; its time is bounded (a fixed
//! number of fixed-size operations).

use serde::Serialize;

use crate::Vec3;
use crate::admittance::{AdmittanceParams, ForceConditioner};
use crate::error::ParamError;
use crate::ik::IkMethod;
use crate::ik::step::{self, Linearization, StepKind};
use crate::objective;
use crate::robot::{JointVector, Robot};

/// What the controller is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ControlMode {
    /// Following the hand's force.
    Guiding,
    /// Following a target point (teach replay), force ignored.
    Tracking,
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
}

impl Faults {
    /// True when any fault is active.
    pub fn any(&self) -> bool {
        self.stale_force || self.non_finite_force || self.bad_joint_measurement || self.external
    }

    /// Whether a given fault is active.
    pub fn has(&self, fault: Fault) -> bool {
        match fault {
            Fault::StaleForce => self.stale_force,
            Fault::NonFiniteForce => self.non_finite_force,
            Fault::BadJointMeasurement => self.bad_joint_measurement,
            Fault::External => self.external,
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
    /// Commanded Cartesian velocity.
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
    /// True when the joint speed limit scaled this tick's step down.
    pub joint_speed_limited: bool,
    /// True when the Cartesian speed cap limited this tick.
    pub speed_capped: bool,
}

/// Parameters as currently in force, blending toward the set ones.
#[derive(Debug, Clone, Copy)]
struct Blended {
    ka: f64,
    kp: f64,
    ki: f64,
    kd: f64,
    speed_cap: f64,
    deadband: f64,
    saturation: f64,
    null_gain: f64,
    optimize_weight: f64,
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
            deadband: p.deadband_n,
            saturation: p.saturation_n,
            null_gain: p.null_space_gain_per_s,
            optimize_weight: if p.optimize { 1.0 } else { 0.0 },
            mask: Vec3::new(
                f64::from(u8::from(p.axis_mask[0])),
                f64::from(u8::from(p.axis_mask[1])),
                f64::from(u8::from(p.axis_mask[2])),
            ),
        }
    }

    fn blend_toward(&mut self, t: &Self, k: f64) {
        let mix = |a: &mut f64, b: f64| *a += (b - *a) * k;
        mix(&mut self.ka, t.ka);
        mix(&mut self.kp, t.kp);
        mix(&mut self.ki, t.ki);
        mix(&mut self.kd, t.kd);
        mix(&mut self.deadband, t.deadband);
        mix(&mut self.saturation, t.saturation);
        mix(&mut self.null_gain, t.null_gain);
        mix(&mut self.optimize_weight, t.optimize_weight);
        self.mask += (t.mask - self.mask) * k;
        // A lower speed cap takes effect at once (safety); a higher one is blended in.
        if t.speed_cap < self.speed_cap {
            self.speed_cap = t.speed_cap
        } else {
            mix(&mut self.speed_cap, t.speed_cap)
        }
    }
}

/// Integral of the position error is clamped to this (m·s).
const MAX_INTEGRAL_M_S: f64 = 0.05;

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
    params: AdmittanceParams,
    target: Blended,
    active: Blended,
    conditioner: ForceConditioner,
    force_raw: Vec3,
    force_time_s: Option<f64>,
    q_cmd: JointVector,
    x_ref: Vec3,
    v_ref: Vec3,
    e_prev: Vec3,
    e_int: Vec3,
    track_target: Option<Vec3>,
    estopped: bool,
    synced: bool,
    faults: Faults,
    out: ControlOutput,
}

impl Controller {
    /// A controller at the robot's home pose.
    pub fn new(robot: Robot, params: AdmittanceParams) -> Result<Self, ParamError> {
        params.validate()?;
        Self::check_method(&robot, params.ik_method)?;
        let home = robot.home();
        let p = robot.fk(&home);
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
        };
        Ok(Self {
            robot,
            params,
            target,
            active: target,
            conditioner: ForceConditioner::default(),
            force_raw: Vec3::zeros(),
            force_time_s: None,
            q_cmd: home,
            x_ref: p,
            v_ref: Vec3::zeros(),
            e_prev: Vec3::zeros(),
            e_int: Vec3::zeros(),
            track_target: None,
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

    /// The parameters set (the ones in force blend toward them).
    pub fn params(&self) -> &AdmittanceParams {
        &self.params
    }

    /// The last tick's output.
    pub fn output(&self) -> &ControlOutput {
        &self.out
    }

    /// Replaces the parameters. Rejected as a whole when any is invalid; otherwise the
    /// continuous ones are blended in over `blend_time_s` (a lower speed cap at once).
    pub fn set_params(&mut self, params: AdmittanceParams) -> Result<(), ParamError> {
        params.validate()?;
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

    /// Follows a point instead of the force (teach replay); `None` returns to guiding.
    pub fn set_tracking_target(&mut self, target_m: Option<[f64; 3]>) {
        self.track_target = target_m
            .filter(|t| t.iter().all(|v| v.is_finite()))
            .map(|t| Vec3::new(t[0], t[1], t[2]));
    }

    /// Emergency stop: latched until [`Controller::reset`].
    pub fn estop(&mut self) {
        self.estopped = true;
        self.v_ref = Vec3::zeros();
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
        self.force_time_s = None;
        self.force_raw = Vec3::zeros();
        self.synced = false;
    }

    /// Re-synchronizes the command and the reference to a measured configuration (e.g.
    /// after the simulated arm was moved to home). Parameters still blending toward the ones
    /// set take their final values at once: nothing is moving, so nothing can jump.
    pub fn sync_to(&mut self, q_measured: &JointVector) {
        self.q_cmd = *q_measured;
        self.robot.clamp_to_limits(&mut self.q_cmd, 0.0);
        self.x_ref = self.robot.fk(&self.q_cmd);
        self.v_ref = Vec3::zeros();
        self.e_prev = Vec3::zeros();
        self.e_int = Vec3::zeros();
        self.conditioner.reset();
        self.active = self.target;
        self.synced = true;
        self.out.q_command = self.q_cmd;
    }

    /// One control period at time `t_s` with the arm's measured joints. Returns the joint
    /// command. Allocation-free.
    pub fn tick(&mut self, t_s: f64, q_measured: &JointVector) -> &ControlOutput {
        let n = self.robot.dof();
        let dt = self.params.period_s;
        self.out.tick += 1;
        if !(0..n).all(|i| q_measured[i].is_finite()) {
            // Keep the last command: the arm holds where it was told to be.
            self.faults.bad_joint_measurement = true;
            self.out.faults = self.faults;
            self.out.mode = if self.estopped {
                ControlMode::EStopped
            } else {
                ControlMode::Holding
            };
            self.out.velocity_m_per_s = Vec3::zeros();
            return &self.out;
        }
        self.faults.bad_joint_measurement = false;
        if !self.synced {
            self.sync_to(q_measured);
        }
        let robot = &self.robot;
        let blend = if self.params.blend_time_s > 0.0 {
            (dt / self.params.blend_time_s).min(1.0)
        } else {
            1.0
        };
        self.active.blend_toward(&self.target, blend);
        let a = self.active;

        let x_meas = robot.fk(q_measured);
        self.faults.stale_force = match self.force_time_s {
            Some(t) => t_s - t > self.params.stale_force_timeout_s,
            None => true,
        };
        let tracking = self.track_target.is_some();
        // Tracking ignores the force, so a stale sensor does not stop a replay.
        let faulted = self.faults.non_finite_force
            || self.faults.external
            || (self.faults.stale_force && !tracking);
        let mode = if self.estopped {
            ControlMode::EStopped
        } else if faulted {
            ControlMode::Holding
        } else if tracking {
            ControlMode::Tracking
        } else {
            ControlMode::Guiding
        };

        let raw = if self.faults.stale_force || self.faults.non_finite_force {
            Vec3::zeros()
        } else {
            self.force_raw
        };
        let force = self.conditioner.apply(
            &raw,
            dt,
            a.saturation,
            self.params.filter_time_constant_s,
            a.deadband,
            &a.mask,
        );

        // Admittance: the reference velocity.
        let mut v_desired = match (mode, self.track_target) {
            (ControlMode::Guiding, _) => force * a.ka,
            (ControlMode::Tracking, Some(target)) => {
                (target - self.x_ref) * self.params.tracking_gain_per_s
            }
            _ => Vec3::zeros(),
        };
        let mut speed_capped = false;
        let cap = a.speed_cap;
        if v_desired.norm() > cap {
            v_desired *= cap / v_desired.norm();
            speed_capped = true;
        }
        let dv = v_desired - self.v_ref;
        let max_dv = self.params.acceleration_limit_m_per_s2 * dt;
        self.v_ref += if dv.norm() > max_dv {
            dv * (max_dv / dv.norm())
        } else {
            dv
        };

        if mode == ControlMode::EStopped {
            self.v_ref = Vec3::zeros();
            self.out = ControlOutput {
                position_m: x_meas,
                reference_m: self.x_ref,
                velocity_m_per_s: Vec3::zeros(),
                force_raw_n: self.force_raw,
                force_n: force,
                mode,
                faults: self.faults,
                speed_capped: false,
                joint_speed_limited: false,
                ..self.out
            };
            return &self.out;
        }

        self.x_ref += self.v_ref * dt;
        let lead = self.x_ref - x_meas;
        if lead.norm() > self.params.max_reference_lead_m {
            self.x_ref = x_meas + lead * (self.params.max_reference_lead_m / lead.norm());
        }

        // PID on the position error.
        let e = self.x_ref - x_meas;
        let de = (e - self.e_prev) / dt;
        self.e_prev = e;
        self.e_int += e * dt;
        let ni = self.e_int.norm();
        if ni > MAX_INTEGRAL_M_S {
            self.e_int *= MAX_INTEGRAL_M_S / ni;
        }
        let mut v = self.v_ref + e * a.kp + self.e_int * a.ki + de * a.kd;
        if v.norm() > cap {
            v *= cap / v.norm();
            speed_capped = true;
        }
        let dp = v * dt;

        // IK step at the commanded configuration.
        let lin = Linearization::new(robot, &self.q_cmd);
        let method = self.params.ik_method;
        // At rest (a fault) the configuration is left alone too: nothing moves.
        let weight = if mode == ControlMode::Holding {
            0.0
        } else {
            a.optimize_weight
        };
        let gain = a.null_gain * dt;
        let mut st = if weight > 1e-3 {
            let opt = step::step(robot, method, &self.q_cmd, &lin, &dp, Some(gain));
            if weight < 1.0 - 1e-3 {
                let plain = step::step(robot, method, &self.q_cmd, &lin, &dp, None);
                step::Step {
                    dq: plain.dq + (opt.dq - plain.dq) * weight,
                    kind: opt.kind,
                }
            } else {
                opt
            }
        } else {
            step::step(robot, method, &self.q_cmd, &lin, &dp, None)
        };
        let max_delta = robot.max_velocity() * (self.params.joint_speed_fraction * dt);
        let factor = step::scale_to_joint_speed(robot, &mut st.dq, &max_delta);
        let st = step::enforce_joint_limits(
            robot,
            &self.q_cmd,
            &lin,
            &dp,
            st,
            self.params.joint_limit_margin_rad,
        );
        self.q_cmd += st.dq;
        // The command may not run away from an arm that does not follow.
        let fe = self.params.max_following_error_rad;
        for i in 0..n {
            self.q_cmd[i] = self.q_cmd[i].clamp(q_measured[i] - fe, q_measured[i] + fe);
        }

        self.out = ControlOutput {
            tick: self.out.tick,
            q_command: self.q_cmd,
            position_m: x_meas,
            reference_m: self.x_ref,
            velocity_m_per_s: v,
            force_raw_n: self.force_raw,
            force_n: force,
            w: objective::w(robot, &self.q_cmd),
            mode,
            faults: self.faults,
            step_kind: st.kind,
            joint_speed_limited: factor < 1.0,
            speed_capped,
        };
        &self.out
    }
}

/// A force sample that was refused.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("force sample [{}, {}, {}] N is not finite; dropped", force_n[0], force_n[1], force_n[2])]
pub struct ForceRejected {
    /// The sample as given.
    pub force_n: [f64; 3],
}
