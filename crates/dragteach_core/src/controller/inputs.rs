//! What the caller sets between ticks: the force, the parameters, a tracking target, a joint
//! move or a stream of joint setpoints, the e-stop and its reset, a sync to the arm.

use super::{
    Blended, Controller, Faults, MOVE_CAP_FRACTION, MOVE_LIMIT_FRACTION, MOVE_MIN_DURATION_S,
};

use crate::Vec3;
use crate::admittance::AdmittanceParams;
use crate::error::ParamError;
use crate::robot::JointVector;
use crate::trajectory::MinimumJerk;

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

impl Controller {
    /// Replaces the parameters. Rejected as a whole when any is invalid or past a ceiling or
    /// floor of the safety configuration; otherwise the continuous ones are blended in over
    /// `blend_time_s` (what tightens a limit at once).
    pub fn set_params(&mut self, params: AdmittanceParams) -> Result<(), ParamError> {
        params.validate()?;
        self.safety.check(&params)?;
        Self::check_method(&self.robot, params.ik_method)?;
        self.target = Blended::target(&params, self.robot.dof());
        self.params = params;
        Ok(())
    }

    /// Records the latest force sample (N, in the base frame) taken at `t_s`. A non-finite
    /// sample is dropped, faults the controller until a good one arrives, and is reported.
    pub fn set_force(&mut self, force_n: [f64; 3], t_s: f64) -> Result<(), ForceRejected> {
        self.set_wrench(force_n, [0.0; 3], t_s)
    }

    /// Records the latest force (N) and torque (N·m) sample, both in the base frame, taken at
    /// `t_s` (a 6-axis sensor). The torque turns the tool in the full pose task
    /// ([`crate::TaskSpace::Pose`]); the position task ignores it. A sample with any number
    /// not finite is dropped as a whole, as for [`Controller::set_force`].
    pub fn set_wrench(
        &mut self,
        force_n: [f64; 3],
        torque_n_m: [f64; 3],
        t_s: f64,
    ) -> Result<(), ForceRejected> {
        if !force_n
            .iter()
            .chain(torque_n_m.iter())
            .all(|v| v.is_finite())
            || !t_s.is_finite()
        {
            self.faults.non_finite_force = true;
            return Err(ForceRejected { force_n });
        }
        self.faults.non_finite_force = false;
        self.force_raw = Vec3::from(force_n);
        self.torque_raw = Vec3::from(torque_n_m);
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
    /// [`MOVE_LIMIT_FRACTION`] of the joint limits and [`MOVE_CAP_FRACTION`] of the speed
    /// caps in force, through the same envelope as everything else. A push past `replay_stop_force_n`, a fault or the e-stop stops it.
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
        self.joint_move = Some(
            MinimumJerk::new(
                &self.robot,
                &self.q_cmd,
                &target,
                MOVE_LIMIT_FRACTION,
                MOVE_MIN_DURATION_S,
            )
            .within_caps(
                &self.robot,
                self.active.speed_fraction,
                self.active.speed_cap,
                self.active.angular_cap,
                MOVE_CAP_FRACTION,
            ),
        );
        Ok(())
    }

    /// Follows a stream of joint setpoints (a teach program's player gives one each tick),
    /// in [`ControlMode::Moving`](crate::ControlMode::Moving) and through the same
    /// envelope as everything else; `None` ends the stream, returns to guiding and clears
    /// a push stop. A push past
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
        self.w_ref = Vec3::zeros();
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
        self.torque_raw = Vec3::zeros();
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
        self.torque_conditioner.reset();
        self.active = self.target;
        self.active.optimize_weight = 0.0;
        self.synced = true;
        self.out.q_command = self.q_cmd;
    }

    /// Ends a joint move or a joint stream; the reference restarts at the command when one
    /// ran.
    pub(super) fn end_joint_motion(&mut self) {
        let moved = self.joint_move.take().is_some();
        let streamed = self.joint_setpoint.take().is_some();
        if moved || streamed {
            self.resync_reference();
        }
    }

    /// The admittance reference restarts at the command, at rest.
    pub(super) fn resync_reference(&mut self) {
        self.x_ref = self.chain_cmd.tool_position;
        self.v_ref = Vec3::zeros();
        self.v_cmd = Vec3::zeros();
        self.e_prev = Vec3::zeros();
        self.e_int = Vec3::zeros();
        self.resync_orientation();
    }

    /// The orientation reference restarts at the command, at rest.
    pub(super) fn resync_orientation(&mut self) {
        self.r_ref = self.chain_cmd.tool_rotation;
        self.w_ref = Vec3::zeros();
        self.w_cmd = Vec3::zeros();
        self.er_prev = Vec3::zeros();
    }
}

/// A force sample that was refused.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("force sample [{}, {}, {}] N (or its torque) is not finite; dropped", force_n[0], force_n[1], force_n[2])]
pub struct ForceRejected {
    /// The sample as given.
    pub force_n: [f64; 3],
}
