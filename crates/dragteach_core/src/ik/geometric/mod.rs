//! The paper's geometric IK (eq. 4-18): the base angle from the target's azimuth, then the
//! planar three-link chain solved for a chosen angle ε of the last link; ε is the
//! redundancy parameter and is sampled.
//!
//! Here: the paper's equations and its sampling method. The search for the iterative
//! solvers' seeds ([`branch_seeds`]: approximate angles, Chebyshev samples, parabolas and
//! bisections) is in `seeds`, on one branch's planar problem in `planar_branch`; the fast
//! approximate functions they use ([`fast_atan2`]) are in the crate's `trig`.

use std::f64::consts::{PI, TAU};

use crate::Vec3;
use crate::objective;
use crate::robot::{JointVector, PlanarStructure, Robot};

mod planar_branch;
mod seeds;

pub use crate::trig::fast_atan2;
pub(crate) use seeds::seed_set;
pub use seeds::{BranchSeed, MAX_COARSE_SAMPLES, branch_seeds};

/// Which of the two base angles: the target's azimuth (`Front`, eq. 14) or its opposite
/// (`Back`, reaching over the shoulder).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BaseBranch {
    /// q1 = atan2(y, x).
    Front,
    /// q1 = atan2(y, x) + π.
    Back,
}

/// The four discrete solution families, each a one-parameter family in ε.
pub const BRANCHES: [(BaseBranch, f64); 4] = [
    (BaseBranch::Front, 1.0),
    (BaseBranch::Front, -1.0),
    (BaseBranch::Back, 1.0),
    (BaseBranch::Back, -1.0),
];

/// Wraps an angle into `[min, min + 2π)`.
#[inline]
pub fn wrap_from(angle: f64, min: f64) -> f64 {
    min + (angle - min).rem_euclid(TAU)
}

/// The joint angles for one (branch, elbow, ε), or `None` when the wrist point is out of
/// the planar chain's reach. `elbow` is +1 or −1 (the two signs of eq. 9). Joint values are
/// wrapped into each joint's range where a turn allows; limits are not checked here. On the
/// base axis, where every base angle reaches the target, θ1 (the base joint plus its offset)
/// is `base_angle_on_axis` on the front branch.
pub fn solve_planar(
    robot: &Robot,
    s: &PlanarStructure,
    target: &Vec3,
    branch: BaseBranch,
    elbow: f64,
    epsilon: f64,
    base_angle_on_axis: f64,
) -> Option<JointVector> {
    let rho = target.x.hypot(target.y);
    // eq. (14); on the base axis any base angle works: keep the given one.
    let azimuth = if rho < 1e-12 {
        base_angle_on_axis
    } else {
        target.y.atan2(target.x)
    };
    let (theta1, x2) = match branch {
        BaseBranch::Front => (azimuth, rho),
        BaseBranch::Back => (azimuth + PI, -rho),
    };
    // eq. (15)-(18)
    let y2 = s.plane_sign * (target.z - s.l1);
    let (se, ce) = epsilon.sin_cos();
    let x1 = x2 - s.l4 * ce;
    let y1 = y2 - s.l4 * se;
    // eq. (9)-(10) in their atan2 form
    let s2 = x1 * x1 + y1 * y1;
    let c3 = (s2 - s.l2 * s.l2 - s.l3 * s.l3) / (2.0 * s.l2 * s.l3);
    if !(-1.0..=1.0).contains(&c3) {
        return None;
    }
    let theta3 = elbow * c3.acos();
    let theta2 = y1.atan2(x1) - (s.l3 * theta3.sin()).atan2(s.l2 + s.l3 * theta3.cos());
    // eq. (12)-(13)
    let theta4 = epsilon - theta2 - theta3;
    let mut q = JointVector::zeros();
    let thetas = [theta1, theta2, theta3, theta4];
    for i in 0..4 {
        q[i] = wrap_from(thetas[i] - s.offsets[i], robot.min()[i]);
    }
    Some(q)
}

/// The redundancy parameter ε of a configuration: the angle of the last link in the arm's
/// plane (eq. 12), with the elbow sign and base branch that reproduce it.
pub fn planar_parameters(
    s: &PlanarStructure,
    q: &JointVector,
    target: &Vec3,
) -> (BaseBranch, f64, f64) {
    let theta = |i: usize| q[i] + s.offsets[i];
    let epsilon = theta(1) + theta(2) + theta(3);
    let elbow = if theta(2) >= 0.0 { 1.0 } else { -1.0 };
    let rho = target.x.hypot(target.y);
    let branch = if rho < 1e-12 {
        BaseBranch::Front
    } else {
        let azimuth = target.y.atan2(target.x);
        let diff = (theta(0) - azimuth).rem_euclid(TAU);
        if diff > PI / 2.0 && diff < 3.0 * PI / 2.0 {
            BaseBranch::Back
        } else {
            BaseBranch::Front
        }
    };
    (branch, elbow, epsilon)
}

/// The paper's method: sample ε at `samples_per_branch` evenly spaced values on each of the
/// four branches, keep the configuration within limits with the smallest W. Returns the best
/// configuration, its W and how many samples were evaluated. `base_angle_on_axis` as in
/// [`solve_planar`].
pub fn sample_best(
    robot: &Robot,
    s: &PlanarStructure,
    target: &Vec3,
    samples_per_branch: usize,
    base_angle_on_axis: f64,
) -> (Option<(JointVector, f64)>, usize) {
    let mut best: Option<(JointVector, f64)> = None;
    let mut evaluated = 0;
    let step = TAU / samples_per_branch as f64;
    for &(branch, elbow) in &BRANCHES {
        for k in 0..samples_per_branch {
            let epsilon = -PI + (k as f64 + 0.5) * step;
            evaluated += 1;
            if let Some(q) =
                solve_planar(robot, s, target, branch, elbow, epsilon, base_angle_on_axis)
            {
                if !robot.within_limits(&q) {
                    continue;
                }
                let w = objective::w(robot, &q);
                if best.as_ref().is_none_or(|(_, bw)| w < *bw) {
                    best = Some((q, w));
                }
            }
        }
    }
    (best, evaluated)
}
