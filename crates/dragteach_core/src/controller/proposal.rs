//! What each mode proposes before the envelope: holding, following a joint move or a
//! stream, and the admittance law (admittance → reference → PID → IK step → joint limits →
//! following-error clamp).

use super::{ControlMode, Controller, MAX_INTEGRAL_M_S, SELF_MOTION_MAX_SPEED_RAD_PER_S};

use crate::Vec3;
use crate::ik::step::{self, Linearization, StepKind};
use crate::kinematics::{Chain, fastest_point_speed, jacobian_of};
use crate::robot::JointVector;

/// What the mode computed before the envelope.
pub(super) struct Proposal {
    pub(super) q: JointVector,
    pub(super) velocity: Vec3,
    pub(super) angular_velocity: Vec3,
    pub(super) step_kind: StepKind,
    pub(super) joint_speed_limited: bool,
    pub(super) speed_capped: bool,
    pub(super) optimizing: bool,
    pub(super) sliding: bool,
}

impl Proposal {
    /// The command `q`, exact, at no Cartesian velocity, nothing limited.
    pub(super) fn at(q: JointVector) -> Self {
        Self {
            q,
            velocity: Vec3::zeros(),
            angular_velocity: Vec3::zeros(),
            step_kind: StepKind::Exact,
            joint_speed_limited: false,
            speed_capped: false,
            optimizing: false,
            sliding: false,
        }
    }
}

impl Controller {
    /// Stay where the command is: the envelope brakes to it.
    pub(super) fn hold(&mut self) -> Proposal {
        self.v_ref = Vec3::zeros();
        self.v_cmd = Vec3::zeros();
        Proposal::at(self.q_cmd)
    }

    /// The next point of the joint move, or the joint stream's setpoint; the admittance
    /// reference follows the command so guiding resumes without a jump.
    pub(super) fn follow_move(&mut self, dt: f64) -> Proposal {
        let q = match (&mut self.joint_move, &self.joint_setpoint) {
            (Some(m), _) => m.advance(dt),
            (None, Some(q)) => *q,
            (None, None) => self.q_cmd,
        };
        self.resync_reference();
        Proposal::at(q)
    }

    /// The admittance's Cartesian velocity command: admittance → reference → PID → the
    /// speed cap and the acceleration limit, walls slid along. At rest (no hand, or a fault,
    /// once the reference has stopped, and `may_rest`) the reference follows the command
    /// instead and nothing moves.
    pub(super) fn linear_command(
        &mut self,
        mode: ControlMode,
        force: &Vec3,
        x_meas: &Vec3,
        dt: f64,
        may_rest: bool,
    ) -> Linear {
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
        if may_rest
            && matches!(mode, ControlMode::Guiding | ControlMode::Holding)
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
            return Linear {
                v: Vec3::zeros(),
                speed_capped,
                sliding: slid_ref,
                rest: true,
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
        self.v_cmd = v;
        Linear {
            v,
            speed_capped,
            sliding: slid_ref || slid_cmd,
            rest: false,
        }
    }

    /// Guiding, tracking and holding: admittance → reference → PID → IK step → joint
    /// limits → following-error clamp.
    pub(super) fn admittance(
        &mut self,
        mode: ControlMode,
        force: &Vec3,
        x_meas: &Vec3,
        q_measured: &JointVector,
        dt: f64,
    ) -> Proposal {
        let linear = self.linear_command(mode, force, x_meas, dt, true);
        if linear.rest {
            return Proposal {
                speed_capped: linear.speed_capped,
                sliding: linear.sliding,
                ..Proposal::at(self.q_cmd)
            };
        }
        let robot = &self.robot;
        let a = self.active;
        let cap = a.speed_cap;
        let mut speed_capped = linear.speed_capped;
        let sliding = linear.sliding;
        let v = linear.v;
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
        let st = step::split_with(
            robot,
            method,
            &self.q_cmd,
            &lin,
            &dp,
            (weight > 1e-3).then_some(gain),
            &mut self.joint_split,
        );
        let mut st = with_self_motion(&st, weight, dt);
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
        let q = self.within_following_error(self.q_cmd + st.dq, q_measured);
        Proposal {
            q,
            velocity: v,
            angular_velocity: Vec3::zeros(),
            step_kind: st.kind,
            joint_speed_limited: factor < 1.0,
            speed_capped,
            optimizing: weight > 1e-3,
            sliding,
        }
    }
}

/// A split step made whole: the task's part plus the self-motion's share (`weight`), the
/// self-motion held to [`SELF_MOTION_MAX_SPEED_RAD_PER_S`] a joint.
pub(super) fn with_self_motion(st: &step::SplitStep, weight: f64, dt: f64) -> step::Step {
    let mut motion = st.self_motion * weight;
    let most = motion.amax();
    let allowed = SELF_MOTION_MAX_SPEED_RAD_PER_S * dt;
    if most > allowed {
        motion *= allowed / most;
    }
    step::Step {
        dq: st.task + motion,
        kind: st.kind,
    }
}

impl Controller {
    /// `q` held within `max_following_error_rad` of the measured joints: the command may
    /// not run away from an arm that does not follow.
    pub(super) fn within_following_error(
        &self,
        mut q: JointVector,
        q_measured: &JointVector,
    ) -> JointVector {
        let fe = self.params.max_following_error_rad;
        for i in 0..self.robot.dof() {
            q[i] = q[i].clamp(q_measured[i] - fe, q_measured[i] + fe);
        }
        q
    }
}

/// The admittance's Cartesian velocity command, or rest.
pub(super) struct Linear {
    pub(super) v: Vec3,
    pub(super) speed_capped: bool,
    pub(super) sliding: bool,
    pub(super) rest: bool,
}

/// The proposal keeps every watched point's first-order speed this far under the cap: the
/// envelope's exact check then acts only on second-order effects and sudden changes.
pub(super) const PROPOSAL_CAP_FRACTION: f64 = 0.99;

/// Scales a joint step as a whole so that no joint origin and not the tool point moves more
/// than `max_m` to first order (`Σ_{i<k} z_i × (p_k − o_i) Δq_i` for point k, `z_i Δq_i` for
/// a prismatic joint); the factor.
pub(super) fn scale_to_point_speed(chain: &Chain, dq: &mut JointVector, max_m: f64) -> f64 {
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
pub(super) fn limit_norm(v: Vec3, max: f64) -> Vec3 {
    let n = v.norm();
    if n > max { v * (max / n) } else { v }
}
