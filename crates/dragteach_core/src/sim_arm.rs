//! A simulated arm: each joint follows its command with a first-order lag, within its
//! velocity and position limits. Closes the loop in tests, in `dragteach sim` and in the
//! browser.

use crate::robot::{JointVector, Robot};

/// A first-order joint-space arm.
#[derive(Debug, Clone)]
pub struct SimArm {
    q: JointVector,
    min: JointVector,
    max: JointVector,
    max_velocity: JointVector,
    dof: usize,
    /// Time constant of each joint's response, seconds.
    pub time_constant_s: f64,
}

/// Default servo time constant, seconds.
pub const DEFAULT_TIME_CONSTANT_S: f64 = 0.015;

impl SimArm {
    /// An arm at `q`.
    pub fn new(robot: &Robot, q: JointVector) -> Self {
        let mut arm = Self {
            q,
            min: *robot.min(),
            max: *robot.max(),
            max_velocity: *robot.max_velocity(),
            dof: robot.dof(),
            time_constant_s: DEFAULT_TIME_CONSTANT_S,
        };
        arm.clamp();
        arm
    }

    fn clamp(&mut self) {
        for i in 0..self.dof {
            self.q[i] = self.q[i].clamp(self.min[i], self.max[i]);
        }
    }

    /// The measured joint positions.
    pub fn q(&self) -> &JointVector {
        &self.q
    }

    /// Moves the arm instantly (reset).
    pub fn set_q(&mut self, q: JointVector) {
        self.q = q;
        self.clamp();
    }

    /// Advances by `dt_s` toward the command. A non-finite command is ignored.
    pub fn step(&mut self, q_command: &JointVector, dt_s: f64) -> &JointVector {
        if !q_command.iter().all(|v| v.is_finite()) || dt_s.is_nan() || dt_s <= 0.0 {
            return &self.q;
        }
        let k = if self.time_constant_s > 0.0 {
            1.0 - (-dt_s / self.time_constant_s).exp()
        } else {
            1.0
        };
        for i in 0..self.dof {
            let max_step = self.max_velocity[i] * dt_s;
            let delta = ((q_command[i] - self.q[i]) * k).clamp(-max_step, max_step);
            self.q[i] += delta;
        }
        self.clamp();
        &self.q
    }
}
