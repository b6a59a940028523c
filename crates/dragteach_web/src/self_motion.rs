//! The self-motion view: what configuration optimization chooses among. For a configuration
//! `q`, the joints move along the null space of the position Jacobian (the tool stays where
//! `q` puts it) both ways until a joint limit, a singularity or a bound on the walk; W(q) is
//! taken at every step. The page plots W against the arc length walked (radians of joint
//! motion, signed, 0 at `q`), marks `q` and the least W, and lets a person pick any point as
//! a waypoint's configuration. For the paper's arm the null space is one direction (its
//! redundancy ε); for an arm with more freedom the walk follows the null-space direction
//! nearest the last one, starting along W's gradient.

use dragteach_core::ik::linalg::{damped_pseudo_inverse, project_null};
use dragteach_core::{JointVector, Robot, objective};
use serde::Serialize;

/// Joint-space arc length of one step, rad.
const STEP_RAD: f64 = 0.04;
/// Steps each way at most (±3.2 rad of joint motion).
const MAX_STEPS: usize = 80;
/// Newton corrections of the tool point after each step.
const CORRECTIONS: usize = 3;
/// A point further than this from where the tool was ends the walk, metres.
const DRIFT_M: f64 = 1e-4;

/// One configuration on the self-motion.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[cfg_attr(target_family = "wasm", derive(tsify::Tsify))]
pub struct SelfMotionPoint {
    /// Signed joint-space arc length from the start, rad.
    pub s_rad: f64,
    /// W at this configuration.
    pub w: f64,
    /// The joints, rad.
    pub q_rad: Vec<f64>,
}

/// W along the self-motion through a configuration.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[cfg_attr(target_family = "wasm", derive(tsify::Tsify))]
pub struct SelfMotion {
    /// The points, by arc length.
    pub points: Vec<SelfMotionPoint>,
    /// The configuration walked from.
    pub current: usize,
    /// The one of least W.
    pub optimum: usize,
    /// The tool point every configuration keeps, metres.
    pub position_m: [f64; 3],
}

/// The self-motion through `q`.
pub fn self_motion(robot: &Robot, q: &JointVector) -> SelfMotion {
    let dof = robot.dof();
    let p0 = robot.fk(q);
    let (_, grad, _) = objective::w_with_derivatives(robot, q);
    let start = {
        let j = robot.jacobian(q);
        let (pinv, _) = damped_pseudo_inverse(&j);
        let along_grad = project_null(&j, &pinv, &grad, dof);
        if along_grad.norm() > 1e-9 {
            along_grad
        } else {
            // At W's stationary point: any null direction (the last joint's, projected).
            let mut e = JointVector::zeros();
            e[dof - 1] = 1.0;
            project_null(&j, &pinv, &e, dof)
        }
    };
    let point = |s_rad: f64, q: &JointVector| SelfMotionPoint {
        s_rad,
        w: objective::w(robot, q),
        q_rad: robot.to_vec(q),
    };
    let mut back = Vec::new();
    let mut ahead = Vec::new();
    for (sign, out) in [(-1.0, &mut back), (1.0, &mut ahead)] {
        let mut qk = *q;
        let mut v = start * sign;
        for k in 1..=MAX_STEPS {
            let j = robot.jacobian(&qk);
            let (pinv, _) = damped_pseudo_inverse(&j);
            let n = project_null(&j, &pinv, &v, dof);
            let norm = n.norm();
            if norm.is_nan() || norm <= 1e-9 {
                break;
            }
            let n = n / norm;
            let mut next = qk + n * STEP_RAD;
            for _ in 0..CORRECTIONS {
                let j = robot.jacobian(&next);
                let (pinv, _) = damped_pseudo_inverse(&j);
                next += pinv * (p0 - robot.fk(&next));
            }
            if !robot.within_limits(&next) || (robot.fk(&next) - p0).norm() > DRIFT_M {
                break;
            }
            out.push(point(sign * STEP_RAD * k as f64, &next));
            v = n;
            qk = next;
        }
    }
    back.reverse();
    let current = back.len();
    let mut points = back;
    points.push(point(0.0, q));
    points.extend(ahead);
    let optimum = points
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.w.total_cmp(&b.1.w))
        .map_or(current, |(k, _)| k);
    SelfMotion {
        points,
        current,
        optimum,
        position_m: [p0.x, p0.y, p0.z],
    }
}

#[cfg(test)]
mod tests {
    #[cfg(target_family = "wasm")]
    use wasm_bindgen_test::wasm_bindgen_test as test;

    use super::*;

    #[test]
    fn the_self_motion_keeps_the_tool_moves_the_joints_and_finds_the_least_w() {
        for robot in [Robot::paper_arm()] {
            let mut q = robot.home();
            q[1] += 0.3;
            q[3] -= 0.4;
            let m = self_motion(&robot, &q);
            let p0 = robot.fk(&q);
            assert!(m.points.len() > 20, "{} points", m.points.len());
            assert_eq!(m.points[m.current].s_rad, 0.0);
            let span = m.points[m.points.len() - 1].s_rad - m.points[0].s_rad;
            assert!(span > 1.0, "the walk spans {span} rad");
            let mut widest = 0.0_f64;
            for p in &m.points {
                let qp = robot.joints_from_slice(&p.q_rad).expect("joints");
                assert!((robot.fk(&qp) - p0).norm() < DRIFT_M, "the tool moved");
                assert!(robot.within_limits(&qp));
                assert!((objective::w(&robot, &qp) - p.w).abs() < 1e-12);
                widest = widest.max((qp - q).norm());
            }
            assert!(widest > 0.5, "the joints hardly moved: {widest}");
            let least = m.points.iter().map(|p| p.w).fold(f64::INFINITY, f64::min);
            assert_eq!(m.points[m.optimum].w, least);
            assert!(
                least < m.points[m.current].w,
                "the start is not the optimum"
            );
            assert!(m.points.windows(2).all(|p| p[0].s_rad < p[1].s_rad));
        }
    }
}
