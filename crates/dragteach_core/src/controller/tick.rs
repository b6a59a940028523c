//! One control period: the force conditioned, the mode chosen, its proposal through the
//! safety envelope, the output.

use super::{
    Blended, ControlMode, ControlOutput, Controller, MOVE_ARRIVED_RAD, MOVE_HELD_S, MOVE_SETTLE_S,
};

use crate::Vec3;
use crate::objective;
use crate::robot::JointVector;
use crate::safety::EnvelopeLimits;

impl Controller {
    /// The period this tick covers: the parameter, or less when ticks come faster (a caller
    /// that ticks every millisecond while `period_s` says more never gets more motion per
    /// tick than the limits allow for the time that passed).
    pub(super) fn period_of(&mut self, t_s: f64) -> f64 {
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
    pub(super) fn envelope_limits(&self) -> EnvelopeLimits {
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
            angular_cap_rad_per_s: self.active.angular_cap,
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

        // The full pose task needs the measured orientation too (one chain walk either way).
        let pose_was = self.active.pose;
        let (x_meas, r_meas) = if measured_ok && (pose_was || self.target.pose) {
            let c = self.robot.chain(q_measured);
            (c.tool_position, c.tool_rotation)
        } else if measured_ok {
            (self.robot.fk(q_measured), self.r_ref)
        } else {
            (self.out.position_m, self.r_ref)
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

        let (raw, raw_torque) = if fresh_force {
            (self.force_raw, self.torque_raw)
        } else {
            (Vec3::zeros(), Vec3::zeros())
        };
        // The self-motion runs only while a hand guides the arm.
        let hand_on = mode == ControlMode::Guiding
            && (soft_force_present(&raw, &self.active)
                || (self.active.pose && soft_torque_present(&raw_torque, &self.active)));
        let mut target = self.target;
        if !hand_on {
            target.optimize_weight = 0.0;
        }
        self.active.blend_toward(&target, blend);
        if !hand_on {
            // The self-motion stops with the hand (the envelope brakes it).
            self.active.optimize_weight = 0.0;
        }
        if self.active.pose != pose_was {
            // The task changed: the orientation reference starts where the command is.
            self.resync_orientation();
        }
        let a = self.active;
        let force = a.guide_translation
            * self.conditioner.apply(
                &raw,
                dt,
                a.saturation,
                self.params.filter_time_constant_s,
                a.deadband,
                &a.mask,
            );
        let torque = if a.pose {
            a.guide_rotation
                * self.torque_conditioner.apply(
                    &raw_torque,
                    dt,
                    a.torque_saturation,
                    self.params.filter_time_constant_s,
                    a.torque_deadband,
                    &a.rotation_mask,
                )
        } else {
            Vec3::zeros()
        };

        let proposal = match mode {
            ControlMode::EStopped => self.hold(),
            _ if !measured_ok => self.hold(),
            ControlMode::Moving => self.follow_move(dt),
            _ if a.pose => {
                self.admittance_pose(mode, &force, &torque, &x_meas, &r_meas, q_measured, dt)
            }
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
        // or short of it where the envelope holds it (a zone in the way) and has held it
        // still for a while (not the turn of a swing about the target).
        if let Some(m) = &mut self.joint_move
            && m.done()
        {
            let at_rest = self.envelope.velocity().amax() < MOVE_ARRIVED_RAD;
            m.note_rest(at_rest, dt);
            let arrived = (self.q_cmd - m.target()).amax() < MOVE_ARRIVED_RAD;
            let held_short =
                m.elapsed_s() > m.duration_s() + MOVE_SETTLE_S && m.rest_s() >= MOVE_HELD_S;
            if at_rest && (arrived || held_short) {
                self.joint_move = None;
                self.resync_reference();
            }
        }

        self.out = ControlOutput {
            tick: self.out.tick,
            q_command: self.q_cmd,
            position_m: x_meas,
            reference_m: self.x_ref,
            velocity_m_per_s: proposal.velocity,
            force_raw_n: self.force_raw,
            force_n: force,
            torque_raw_n_m: self.torque_raw,
            torque_n_m: torque,
            angular_velocity_rad_per_s: proposal.angular_velocity,
            w: objective::w(&self.robot, &self.q_cmd),
            mode,
            faults: self.faults,
            step_kind: proposal.step_kind,
            bound,
            optimizing: proposal.optimizing,
            sliding: proposal.sliding,
        };
        &self.out
    }
}

/// True when the raw torque is past the torque deadband in force (a hand turning the tool).
pub(super) fn soft_torque_present(raw: &Vec3, a: &Blended) -> bool {
    raw.component_mul(&a.rotation_mask).norm() > a.torque_deadband
}

/// True when the raw force is past the deadband in force (a hand on the arm).
pub(super) fn soft_force_present(raw: &Vec3, a: &Blended) -> bool {
    raw.component_mul(&a.mask).norm() > a.deadband
}
