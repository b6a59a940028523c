//! The joint-limit-avoidance objective W(q) of eq. (27) and its derivatives (eq. 28-29).
//!
//! `W(q) = Σ ¼ (q_max − q_min)² / ((q_max − q_i)(q_i − q_min))`: 1 per joint at the middle of
//! its range, growing without bound at a limit. Near a limit the raw gradient is unbounded, so
//! within [`LIMIT_MARGIN_FRACTION`] of the range from a limit the objective is continued by
//! its tangent at the margin (value and slope match): W stays finite, its gradient bounded
//! over the joint range (held at its value at the margin) and still pointing away from the
//! limit. The continuation has no curvature: the Hessian's diagonal is 0 there.

use crate::robot::{JointVector, Robot};

/// Share of a joint's range, from each limit, over which W is continued linearly.
pub const LIMIT_MARGIN_FRACTION: f64 = 0.01;

/// W and its first two derivatives for one joint, with the linear continuation.
#[inline]
fn term(q: f64, min: f64, max: f64) -> (f64, f64, f64) {
    let range = max - min;
    let margin = LIMIT_MARGIN_FRACTION * range;
    let qc = q.clamp(min + margin, max - margin);
    let a = max - qc;
    let b = qc - min;
    let ab = a * b;
    let r2 = range * range;
    let w = 0.25 * r2 / ab;
    let dw = 0.25 * r2 * (b - a) / (ab * ab);
    if qc != q {
        // Linear continuation past the margin: bounded gradient, no curvature.
        return (w + dw * (q - qc), dw, 0.0);
    }
    let ddw = 0.5 * r2 / (ab * ab) * (1.0 + (b - a) * (b - a) / ab);
    (w, dw, ddw)
}

/// One joint's term of W with its constants worked out once, for loops that evaluate it
/// many times; the same value as [`w_joint`], bit for bit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct JointTerm {
    min: f64,
    max: f64,
    /// Where the linear continuation starts.
    lo: f64,
    hi: f64,
    /// ¼ (max − min)².
    k: f64,
}

impl JointTerm {
    /// The term of one joint of a robot.
    pub fn new(robot: &Robot, joint: usize) -> Self {
        let (min, max) = (robot.min()[joint], robot.max()[joint]);
        let range = max - min;
        let margin = LIMIT_MARGIN_FRACTION * range;
        Self {
            min,
            max,
            lo: min + margin,
            hi: max - margin,
            k: 0.25 * (range * range),
        }
    }

    /// The value at q.
    #[inline]
    pub fn value(&self, q: f64) -> f64 {
        if q >= self.lo && q <= self.hi {
            return self.k / ((self.max - q) * (q - self.min));
        }
        let qc = if q < self.lo { self.lo } else { self.hi };
        let a = self.max - qc;
        let b = qc - self.min;
        let ab = a * b;
        self.k / ab + self.k * (b - a) / (ab * ab) * (q - qc)
    }

    /// The value and its first two derivatives at q.
    #[inline]
    pub fn with_derivatives(&self, q: f64) -> (f64, f64, f64) {
        let qc = q.clamp(self.lo, self.hi);
        let a = self.max - qc;
        let b = qc - self.min;
        let ab = a * b;
        let w = self.k / ab;
        let dw = self.k * (b - a) / (ab * ab);
        if qc != q {
            return (w + dw * (q - qc), dw, 0.0);
        }
        // 2k = ½ (max − min)², exactly.
        let ddw = 2.0 * self.k / (ab * ab) * (1.0 + (b - a) * (b - a) / ab);
        (w, dw, ddw)
    }
}

/// One joint's term of W: 1 at the middle of its range, growing toward the limits.
#[inline]
pub fn w_joint(robot: &Robot, joint: usize, q: f64) -> f64 {
    term(q, robot.min()[joint], robot.max()[joint]).0
}

/// W(q) (eq. 27).
pub fn w(robot: &Robot, q: &JointVector) -> f64 {
    (0..robot.dof())
        .map(|i| term(q[i], robot.min()[i], robot.max()[i]).0)
        .sum()
}

/// W(q), its gradient ∇W (eq. 28-29) and the diagonal of its Hessian (W is separable).
pub fn w_with_derivatives(robot: &Robot, q: &JointVector) -> (f64, JointVector, JointVector) {
    let mut grad = JointVector::zeros();
    let mut hess = JointVector::zeros();
    let mut total = 0.0;
    for i in 0..robot.dof() {
        let (w, dw, ddw) = term(q[i], robot.min()[i], robot.max()[i]);
        total += w;
        grad[i] = dw;
        hess[i] = ddw;
    }
    (total, grad, hess)
}

/// Each joint's share of W mapped to [0, 1]: 0 at the middle of the range, 1 at a limit
/// (used to tint the joints as they near their limits).
pub fn limit_proximity(robot: &Robot, q: &JointVector, joint: usize) -> f64 {
    let (min, max) = (robot.min()[joint], robot.max()[joint]);
    let (w, _, _) = term(q[joint], min, max);
    // w = 1 at the centre; 1/w falls to 0 at the limit.
    (1.0 - 1.0 / w.max(1.0)).clamp(0.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn joint_term_equals_the_term_of_w_bit_for_bit() {
        let robot = Robot::paper_arm();
        for joint in 0..4 {
            let joint_term = JointTerm::new(&robot, joint);
            let (min, max) = (robot.min()[joint], robot.max()[joint]);
            for i in 0..=1000 {
                let q = min - 0.1 + (max - min + 0.2) * i as f64 / 1000.0;
                assert_eq!(
                    joint_term.value(q),
                    w_joint(&robot, joint, q),
                    "joint {joint} q {q}"
                );
                assert_eq!(
                    joint_term.with_derivatives(q),
                    term(q, min, max),
                    "joint {joint} q {q}"
                );
            }
        }
    }

    #[test]
    fn w_is_one_per_joint_at_the_centre_and_grows_towards_limits() {
        let robot = Robot::paper_arm();
        let q = JointVector::zeros();
        assert!((w(&robot, &q) - 4.0).abs() < 1e-12);
        let mut q2 = q;
        q2[1] = 1.4;
        assert!(w(&robot, &q2) > 4.5);
        assert!(limit_proximity(&robot, &q2, 1) > 0.5);
    }

    #[test]
    fn gradient_matches_eq_29_and_stays_bounded_at_the_limit() {
        let robot = Robot::paper_arm();
        let mut q = JointVector::zeros();
        q[2] = 0.7;
        let (_, g, _) = w_with_derivatives(&robot, &q);
        let (qmax, qmin) = (robot.max()[2], robot.min()[2]);
        let eq29 = (qmax - qmin).powi(2) * (2.0 * q[2] - qmax - qmin)
            / (4.0 * (qmax - q[2]).powi(2) * (q[2] - qmin).powi(2));
        assert!((g[2] - eq29).abs() < 1e-12 * eq29.abs());
        q[2] = qmax;
        let (w_at_limit, g, _) = w_with_derivatives(&robot, &q);
        assert!(w_at_limit.is_finite() && g[2].is_finite() && g[2] > 0.0);
        q[2] = qmax + 10.0;
        let (_, g_far, _) = w_with_derivatives(&robot, &q);
        assert_eq!(
            g_far[2], g[2],
            "the slope is held, not grown, past the margin"
        );
    }
}
