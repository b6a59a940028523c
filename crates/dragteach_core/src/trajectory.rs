//! Joint-space moves: a minimum-jerk profile from one configuration to another, every joint
//! starting and ending at rest and all arriving together (as a robot's "move to home" does).

use crate::Vec3;
use crate::robot::{JointVector, Robot};
use crate::safety::WatchedPoints;

/// Peak speed of the minimum-jerk profile over its mean speed.
const PEAK_SPEED_FACTOR: f64 = 1.875;
/// Peak acceleration of the minimum-jerk profile, in units of distance / duration².
const PEAK_ACCELERATION_FACTOR: f64 = 5.773_502_691_896_258;

/// Points along a move's path at which [`MinimumJerk::within_caps`] takes its speeds, less one.
pub const CAP_SAMPLES: usize = 32;

/// A minimum-jerk joint move: `q(τ) = from + (to − from)·(10τ³ − 15τ⁴ + 6τ⁵)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MinimumJerk {
    from: JointVector,
    to: JointVector,
    duration_s: f64,
    elapsed_s: f64,
    /// How long the command following the move has been at rest, s (see
    /// [`MinimumJerk::note_rest`]).
    rest_s: f64,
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
            rest_s: 0.0,
        }
    }

    /// Lengthens the move so that, at the profile's peak speed anywhere along its path, the
    /// tool point and every joint origin move within `fraction` of `cap_m_per_s`, the tool
    /// frame turns within `fraction` of `angular_cap_rad_per_s`, and each joint stays within
    /// `fraction` of its velocity limit scaled by `joint_speed_fraction`: the caps the safety
    /// envelope holds every command to. A move timed within them is followed as planned and
    /// ends where it was sent; one the envelope has to slow lags its profile and overshoots
    /// when the profile stops. The path's speeds are taken from the chain's Jacobian at
    /// [`CAP_SAMPLES`] + 1 points; allocation-free.
    pub fn within_caps(
        mut self,
        robot: &Robot,
        joint_speed_fraction: f64,
        cap_m_per_s: f64,
        angular_cap_rad_per_s: f64,
        fraction: f64,
    ) -> Self {
        let n = robot.dof();
        let d = self.to - self.from;
        if (0..n).all(|i| d[i] == 0.0) {
            return self;
        }
        let fraction = fraction.clamp(1e-3, 1.0);
        // The largest speed of any watched point and of the tool frame's turn per unit of
        // the path parameter s ∈ [0, 1].
        let (mut linear, mut angular) = (0.0_f64, 0.0_f64);
        for k in 0..=CAP_SAMPLES {
            let s = k as f64 / CAP_SAMPLES as f64;
            let chain = robot.chain(&(self.from + d * s));
            let points = WatchedPoints::of(&chain);
            // Origin k moves with the joints before it; the tool point (last) with all.
            for (k, p) in points.as_slice().iter().enumerate() {
                let mut v = Vec3::zeros();
                for i in 0..k.min(n) {
                    v += chain.point_velocity(i, p) * d[i];
                }
                linear = linear.max(v.norm());
            }
            let mut w = Vec3::zeros();
            for i in (0..n).filter(|&i| !chain.prismatic[i]) {
                w += chain.axes[i] * d[i];
            }
            angular = angular.max(w.norm());
        }
        let mut peak = |rate: f64, cap: f64| {
            if rate > 0.0 && cap > 0.0 && cap.is_finite() {
                self.duration_s = self
                    .duration_s
                    .max(PEAK_SPEED_FACTOR * rate / (fraction * cap));
            }
        };
        peak(linear, cap_m_per_s);
        peak(angular, angular_cap_rad_per_s);
        let joint_speed_fraction = joint_speed_fraction.clamp(0.0, 1.0);
        for i in 0..n {
            peak(d[i].abs(), joint_speed_fraction * robot.max_velocity()[i]);
        }
        self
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

    /// Notes whether the command following the move was at rest over the last `dt_s`.
    pub fn note_rest(&mut self, at_rest: bool, dt_s: f64) {
        self.rest_s = if at_rest {
            self.rest_s + dt_s.max(0.0)
        } else {
            0.0
        };
    }

    /// How long the command following the move has been at rest without a break, s.
    pub fn rest_s(&self) -> f64 {
        self.rest_s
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
