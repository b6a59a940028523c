//! Joint-space moves: a minimum-jerk profile from one configuration to another, every joint
//! starting and ending at rest and all arriving together (as a robot's "move to home" does).

use crate::robot::{JointVector, Robot};

/// Peak speed of the minimum-jerk profile over its mean speed.
const PEAK_SPEED_FACTOR: f64 = 1.875;
/// Peak acceleration of the minimum-jerk profile, in units of distance / duration².
const PEAK_ACCELERATION_FACTOR: f64 = 5.773_502_691_896_258;

/// A minimum-jerk joint move: `q(τ) = from + (to − from)·(10τ³ − 15τ⁴ + 6τ⁵)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MinimumJerk {
    from: JointVector,
    to: JointVector,
    duration_s: f64,
    elapsed_s: f64,
}

impl MinimumJerk {
    /// A move from `from` to `to` that keeps each joint within `fraction` of its velocity
    /// and acceleration limits, and lasts at least `min_duration_s`.
    pub fn new(
        robot: &Robot,
        from: &JointVector,
        to: &JointVector,
        fraction: f64,
        min_duration_s: f64,
    ) -> Self {
        let mut duration_s = min_duration_s.max(0.0);
        let fraction = fraction.clamp(1e-3, 1.0);
        for i in 0..robot.dof() {
            let distance = (to[i] - from[i]).abs();
            let v = fraction * robot.max_velocity()[i];
            let a = fraction * robot.max_acceleration()[i];
            duration_s = duration_s
                .max(PEAK_SPEED_FACTOR * distance / v)
                .max((PEAK_ACCELERATION_FACTOR * distance / a).sqrt());
        }
        Self {
            from: *from,
            to: *to,
            duration_s,
            elapsed_s: 0.0,
        }
    }

    /// Advances by `dt_s`; the configuration then.
    pub fn advance(&mut self, dt_s: f64) -> JointVector {
        self.elapsed_s += dt_s.max(0.0);
        self.at(self.elapsed_s)
    }

    /// The configuration `t_s` into the move.
    pub fn at(&self, t_s: f64) -> JointVector {
        let tau = if self.duration_s > 0.0 {
            (t_s / self.duration_s).clamp(0.0, 1.0)
        } else {
            1.0
        };
        let s = tau * tau * tau * (10.0 + tau * (-15.0 + 6.0 * tau));
        self.from + (self.to - self.from) * s
    }

    /// Where the move ends.
    pub fn target(&self) -> &JointVector {
        &self.to
    }

    /// The move's length, s.
    pub fn duration_s(&self) -> f64 {
        self.duration_s
    }

    /// Time into the move, s.
    pub fn elapsed_s(&self) -> f64 {
        self.elapsed_s
    }

    /// True once the profile has ended.
    pub fn done(&self) -> bool {
        self.elapsed_s >= self.duration_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_profile_keeps_its_limits_and_arrives() {
        let robot = Robot::paper_arm();
        let from = robot.home();
        let mut to = from;
        to[0] += 1.0;
        to[1] -= 0.3;
        let m = MinimumJerk::new(&robot, &from, &to, 0.5, 0.5);
        let dt = 1e-3;
        let steps = (m.duration_s() / dt).ceil() as usize + 2;
        let mut prev = m.at(0.0);
        let mut prev_v = JointVector::zeros();
        for k in 1..=steps {
            let q = m.at(k as f64 * dt);
            let v = (q - prev) / dt;
            for i in 0..4 {
                assert!(v[i].abs() <= 0.5 * robot.max_velocity()[i] + 1e-9);
                assert!(
                    ((v[i] - prev_v[i]) / dt).abs() <= 0.5 * robot.max_acceleration()[i] + 1e-6
                );
            }
            prev = q;
            prev_v = v;
        }
        assert!((prev - to).amax() < 1e-12);
    }
}
