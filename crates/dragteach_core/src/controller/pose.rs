//! The admittance in the full pose task ([`crate::TaskSpace::Pose`]): the force moves the
//! tool point as in the position task, and the torque turns the tool frame through the same
//! law in rotation,
//!
//! - `ω_desired = Ka_rot · τ` (the torque conditioned as the force is: saturated, filtered,
//!   soft deadband, the rotation mask and the guiding mode), capped at the angular speed cap
//!   and changed at most by the angular acceleration limit;
//! - the orientation reference integrates it, `R_ref ← exp(ω_ref·T)·R_ref`, at most
//!   `MAX_ROTATION_LEAD_RAD` ahead of the measured orientation;
//! - a PD on the orientation error `e_R = log(R_ref·R_measᵀ)` adds to it, the sum capped and
//!   acceleration-limited again;
//! - the 6-D IK step ([`crate::ik::pose_step`]) maps `[v·T; ω·T]` to Δq, the self-motion of an
//!   arm with more than six joints lowering W; the joint limits, the joint speeds, every
//!   watched point's speed and the tool's angular speed shape the step, and the envelope
//!   checks all of them on the command.
//!
//! With no torque (a 3-axis sensor, translation-only guiding, a masked axis) the orientation
//! reference stands still and the PD holds the tool's orientation as the hand moves it.

use nalgebra::{Matrix3, Rotation3};

use super::proposal::{
    PROPOSAL_CAP_FRACTION, Proposal, limit_norm, scale_to_point_speed, with_self_motion,
};
use super::{ControlMode, Controller, MAX_ROTATION_LEAD_RAD};

use crate::Vec3;
use crate::ik::pose_step::{self, Twist, rotation_of_step};
use crate::ik::step;
use crate::ik::task::rotation_error;
use crate::robot::JointVector;

impl Controller {
    /// Guiding, tracking and holding in the full pose task.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn admittance_pose(
        &mut self,
        mode: ControlMode,
        force: &Vec3,
        torque: &Vec3,
        x_meas: &Vec3,
        r_meas: &Matrix3<f64>,
        q_measured: &JointVector,
        dt: f64,
    ) -> Proposal {
        let a = self.active;
        // The angular reference velocity.
        let mut w_desired = if mode == ControlMode::Guiding {
            torque * a.ka_rot
        } else {
            Vec3::zeros()
        };
        let mut angular_capped = false;
        if w_desired.norm() > a.angular_cap {
            w_desired *= a.angular_cap / w_desired.norm();
            angular_capped = true;
        }
        let max_dw = a.angular_acceleration * dt;
        self.w_ref += limit_norm(w_desired - self.w_ref, max_dw);
        let quiet = w_desired == Vec3::zeros() && self.w_ref == Vec3::zeros();

        let linear = self.linear_command(mode, force, x_meas, dt, quiet);
        if linear.rest {
            self.r_ref = self.chain_cmd.tool_rotation;
            self.er_prev = rotation_error(&self.r_ref, r_meas);
            self.w_cmd = Vec3::zeros();
            return Proposal {
                speed_capped: linear.speed_capped,
                sliding: linear.sliding,
                ..Proposal::at(self.q_cmd)
            };
        }

        // The orientation reference and the PD on the orientation error.
        self.r_ref = Rotation3::new(self.w_ref * dt).matrix() * self.r_ref;
        let lead = rotation_error(&self.r_ref, r_meas);
        if lead.norm() > MAX_ROTATION_LEAD_RAD {
            self.r_ref =
                Rotation3::new(lead * (MAX_ROTATION_LEAD_RAD / lead.norm())).matrix() * r_meas;
        }
        let e = rotation_error(&self.r_ref, r_meas);
        let de = if dt > 0.0 {
            (e - self.er_prev) / dt
        } else {
            Vec3::zeros()
        };
        self.er_prev = e;
        let mut w = self.w_ref + e * a.kp + de * a.kd;
        if w.norm() > a.angular_cap {
            w *= a.angular_cap / w.norm();
            angular_capped = true;
        }
        let w = self.w_cmd + limit_norm(w - self.w_cmd, max_dw);
        self.w_cmd = w;

        let v = linear.v;
        let dx = Twist::new(v.x * dt, v.y * dt, v.z * dt, w.x * dt, w.y * dt, w.z * dt);
        let robot = &self.robot;
        let weight = if mode == ControlMode::Guiding {
            a.optimize_weight
        } else {
            0.0
        };
        let st = pose_step::split_with(
            robot,
            self.params.ik_method,
            &self.q_cmd,
            &self.chain_cmd,
            &dx,
            (weight > 1e-3).then_some(a.null_gain * dt),
            &mut self.joint_split,
        );
        let mut st = with_self_motion(&st, weight, dt);
        let max_delta = robot.max_velocity() * (a.speed_fraction * dt);
        let factor = step::scale_to_joint_speed(robot, &mut st.dq, &max_delta);
        let mut st =
            pose_step::enforce_joint_limits(robot, &self.q_cmd, &self.chain_cmd, &dx, st, a.margin);
        let factor = factor.min(step::scale_to_joint_speed(robot, &mut st.dq, &max_delta));
        let point_factor = scale_to_point_speed(
            &self.chain_cmd,
            &mut st.dq,
            a.speed_cap * dt * PROPOSAL_CAP_FRACTION,
        );
        // The tool's turn, to first order, a little under the angular cap.
        let turn = rotation_of_step(&self.chain_cmd, &st.dq).norm();
        let max_turn = a.angular_cap * dt * PROPOSAL_CAP_FRACTION;
        if turn > max_turn {
            st.dq *= max_turn / turn;
            angular_capped = true;
        }
        let q = self.within_following_error(self.q_cmd + st.dq, q_measured);
        Proposal {
            q,
            velocity: v,
            angular_velocity: w,
            step_kind: st.kind,
            joint_speed_limited: factor < 1.0,
            speed_capped: linear.speed_capped || point_factor < 1.0 || angular_capped,
            optimizing: weight > 1e-3,
            sliding: linear.sliding,
        }
    }
}
