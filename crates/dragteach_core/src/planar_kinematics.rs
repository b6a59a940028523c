//! Closed-form kinematics of the paper's structure (a base yaw q1, then a planar chain of
//! three parallel joints, eq. 3), for robots whose D-H table has it exactly
//! ([`crate::Robot::planar_exact`]): the same tool point and Jacobian as the chain walk of
//! [`crate::kinematics`], with four sines and cosines instead of matrix products.
//!
//! The arm lies in the plane spanned by `u = (cos θ1, sin θ1, 0)` and `v = (0, 0, ±1)`
//! through the shoulder; `w = (−sin θ1, cos θ1, 0)` is its normal. In the plane, the link
//! vectors are `L2 = l2 (cos a, sin a)`, `L3 = l3 (cos b, sin b)`, `L4 = l4 (cos c, sin c)`
//! with `a = θ2`, `b = θ2 + θ3`, `c = θ2 + θ3 + θ4`, and the tool point is
//! `P1 = L2 + L3 + L4`. Joint k of the plane moves the tool by `perp(P_k)` per radian, with
//! `P2 = L3 + L4` and `P3 = L4` the points beyond it; the base moves it by `X w`, `X` the
//! tool's distance from the base axis along u (negative when reaching over the shoulder).

use crate::Vec3;
use crate::kinematics::Jacobian;
use crate::robot::{JointVector, PlanarStructure};
use crate::trig::{SMALL_TURN_RAD, sin_cos, small_sin_cos};

/// 2-D cross product `a × b`.
#[inline]
pub(crate) fn cross2(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

/// 2-D dot product.
#[inline]
pub(crate) fn dot2(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

/// The arm at one configuration, in its own plane.
#[derive(Debug, Clone, Copy)]
pub(crate) struct PlanarPose {
    /// cos θ1 and sin θ1.
    pub base: [f64; 2],
    /// Cosine and sine of a, b and c.
    trig: [[f64; 2]; 3],
    /// Link vectors L2, L3, L4 in the plane.
    pub links: [[f64; 2]; 3],
    /// Tool point relative to each planar joint: P1 (the tool point from the shoulder), P2,
    /// P3.
    pub beyond: [[f64; 2]; 3],
}

impl PlanarPose {
    /// The pose at q.
    #[inline]
    pub fn new(s: &PlanarStructure, q: &JointVector) -> Self {
        Self::with_base(s, q, Self::base_of(s, q[0]))
    }

    /// `(cos θ1, sin θ1)` for a base joint value.
    #[inline]
    pub fn base_of(s: &PlanarStructure, q1: f64) -> [f64; 2] {
        let (s1, c1) = sin_cos(q1 + s.offsets[0]);
        [c1, s1]
    }

    /// The pose at q, with the base's cosine and sine already known ([`PlanarPose::base_of`]
    /// of `q[0]`).
    #[inline]
    pub fn with_base(s: &PlanarStructure, q: &JointVector, base: [f64; 2]) -> Self {
        let a = q[1] + s.offsets[1];
        let b = a + q[2] + s.offsets[2];
        let c = b + q[3] + s.offsets[3];
        let (sa, ca) = sin_cos(a);
        let (sb, cb) = sin_cos(b);
        let (sc, cc) = sin_cos(c);
        Self::from_trig(s, base, [[ca, sa], [cb, sb], [cc, sc]])
    }

    /// The pose from the cosines and sines of θ1 and of the links' angles a, b, c.
    #[inline]
    fn from_trig(s: &PlanarStructure, base: [f64; 2], trig: [[f64; 2]; 3]) -> Self {
        let [[ca, sa], [cb, sb], [cc, sc]] = trig;
        let l4 = [s.l4 * cc, s.l4 * sc];
        let l3 = [s.l3 * cb, s.l3 * sb];
        let l2 = [s.l2 * ca, s.l2 * sa];
        let p2 = [l3[0] + l4[0], l3[1] + l4[1]];
        let p1 = [l2[0] + p2[0], l2[1] + p2[1]];
        Self {
            base,
            trig,
            links: [l2, l3, l4],
            beyond: [p1, p2, l4],
        }
    }

    /// The pose at `q = q_before + dq`: where every angle turns by less than
    /// [`SMALL_TURN_RAD`] (as in a Newton iteration's last steps), by turning the sines and
    /// cosines (rounding drifts them by about 1e-16 a step); else afresh.
    #[inline]
    pub fn moved(&self, s: &PlanarStructure, q: &JointVector, dq: &JointVector) -> Self {
        let turns = [dq[0], dq[1], dq[1] + dq[2], dq[1] + dq[2] + dq[3]];
        if !turns.iter().all(|d| d.abs() < SMALL_TURN_RAD) {
            return Self::new(s, q);
        }
        let turn = |[c, s]: [f64; 2], d: f64| {
            let (sd, cd) = small_sin_cos(d);
            [c * cd - s * sd, s * cd + c * sd]
        };
        let [ta, tb, tc] = self.trig;
        Self::from_trig(
            s,
            turn(self.base, turns[0]),
            [turn(ta, turns[1]), turn(tb, turns[2]), turn(tc, turns[3])],
        )
    }

    /// The tool point in the base frame (the IK works with [`PlanarPose::error_in_arm_frame`]).
    #[cfg(test)]
    pub fn tool_position(&self, s: &PlanarStructure) -> Vec3 {
        let [c1, s1] = self.base;
        let [x, y] = self.beyond[0];
        Vec3::new(c1 * x, s1 * x, s.l1 + s.plane_sign * y)
    }

    /// `target − tool point` in the arm's frame `(w, u, v)`.
    #[inline]
    pub fn error_in_arm_frame(&self, s: &PlanarStructure, target: &Vec3) -> [f64; 3] {
        let [c1, s1] = self.base;
        let [x, y] = self.beyond[0];
        [
            c1 * target.y - s1 * target.x,
            c1 * target.x + s1 * target.y - x,
            s.plane_sign * (target.z - s.l1) - y,
        ]
    }

    /// Moves a vector given in the arm's frame `(w, u, v)` to the base frame.
    #[inline]
    pub fn base_from_arm(&self, s: &PlanarStructure, v: [f64; 3]) -> Vec3 {
        let [c1, s1] = self.base;
        Vec3::new(
            c1 * v[1] - s1 * v[0],
            s1 * v[1] + c1 * v[0],
            s.plane_sign * v[2],
        )
    }

    /// The position Jacobian in the base frame, padded like [`crate::kinematics::jacobian_of`].
    pub fn jacobian(&self, s: &PlanarStructure) -> Jacobian {
        let mut j = Jacobian::zeros();
        let x = self.beyond[0][0];
        j.set_column(0, &self.base_from_arm(s, [x, 0.0, 0.0]));
        for k in 0..3 {
            let [px, py] = self.beyond[k];
            j.set_column(k + 1, &self.base_from_arm(s, [0.0, -py, px]));
        }
        j
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::Robot;

    /// Variants of the paper's arm that keep the structure: offsets, the plane flipped,
    /// another tool length.
    fn planar_arms() -> Vec<Robot> {
        let mut out = vec![Robot::paper_arm()];
        let mut d = Robot::paper_arm().description().clone();
        d.joints[1].alpha_rad = -std::f64::consts::FRAC_PI_2;
        for (i, off) in [0.3, -0.2, 0.7, 1.1].into_iter().enumerate() {
            d.joints[i].theta_offset_rad = off;
        }
        d.tool.a_m = 0.13;
        d.tool.theta_rad = 0.4;
        d.joints[0].d_m = 0.25;
        out.push(Robot::from_description(d).expect("valid variant"));
        out
    }

    /// Deterministic configurations spread over the joint box.
    fn configurations(robot: &Robot, n: usize) -> Vec<JointVector> {
        let mut next = crate::test_rng::uniform(7u64);
        (0..n)
            .map(|_| {
                let mut q = JointVector::zeros();
                for i in 0..robot.dof() {
                    q[i] = robot.min()[i] + (robot.max()[i] - robot.min()[i]) * next();
                }
                q
            })
            .collect()
    }

    #[test]
    fn closed_form_equals_the_chain_walk() {
        for robot in planar_arms() {
            let s = *robot.planar_exact().expect("exactly planar");
            for q in configurations(&robot, 500) {
                let pose = PlanarPose::new(&s, &q);
                let chain = robot.chain(&q);
                assert!((pose.tool_position(&s) - chain.tool_position).norm() < 1e-12);
                let j = crate::kinematics::jacobian_of(&chain);
                assert!((pose.jacobian(&s) - j).amax() < 1e-12, "{q:?}");
                let target = Vec3::new(0.1, -0.2, 0.4);
                let e = pose.base_from_arm(&s, pose.error_in_arm_frame(&s, &target));
                assert!((e - (target - chain.tool_position)).norm() < 1e-12);
                // A few small turns, as in a Newton iteration, stay on the chain.
                let (mut q_moved, mut moved) = (q, pose);
                for k in 0..5 {
                    let mut dq = JointVector::zeros();
                    for i in 0..4 {
                        dq[i] = 2e-3 * (k as f64 - 2.0) * (i as f64 - 1.5);
                    }
                    q_moved += dq;
                    moved = moved.moved(&s, &q_moved, &dq);
                }
                let walked = robot.chain(&q_moved).tool_position;
                assert!((moved.tool_position(&s) - walked).norm() < 1e-14);
            }
        }
    }

    #[test]
    fn nearly_planar_robots_use_the_chain_walk() {
        let mut d = Robot::paper_arm().description().clone();
        d.joints[2].alpha_rad = 1e-10;
        let robot = Robot::from_description(d).expect("valid");
        assert!(robot.planar_structure().is_some());
        assert!(robot.planar_exact().is_none());
    }
}
