//! The geometric path of one segment in joint space, `q(u)` for `u` from 0 to 1, with
//! bounds on its derivatives that the timing turns into limits on `u`.
//!
//! A joint segment is the straight line between the two configurations. A straight-line
//! (Cartesian) segment is sampled: at each sample the tool point lies on the line and the
//! configuration moves along the self-motion from the taught one at the start to the taught
//! one at the end. For the paper's arm that is its redundancy parameter ε (the angle of the
//! last link in the arm's plane, eq. 12) interpolated with the point, on the taught base
//! branch and elbow, solved by the geometric IK (eq. 4-18); for any other arm the
//! configuration nearest the interpolated joints among those that put the tool on the line
//! (a posture term in the null space of the Jacobian). The samples are joined by a natural
//! cubic spline, so the path has a continuous second derivative and a bounded third: the
//! elbow never jumps mid-line.

use std::f64::consts::{PI, TAU};

use dragteach_core::ik::geometric::{self, BaseBranch};
use dragteach_core::ik::linalg::damped_pseudo_inverse;
use dragteach_core::kinematics::{
    Chain, fastest_point_speed as point_speed, jacobian_of, manipulability,
};
use dragteach_core::{JointVector, Robot, Vec3};

/// A straight-line segment is sampled at least this often along the tool's path, metres.
pub const LINE_SAMPLE_SPACING_M: f64 = 0.008;
/// A straight-line segment has at least this many sample intervals.
const MIN_LINE_INTERVALS: usize = 8;
/// A joint segment's point speeds are measured at this many intervals.
const JOINT_SPEED_INTERVALS: usize = 8;
/// A point's speed between two samples may exceed what the samples show by this factor at
/// most (the samples are dense: the chord of a smooth curve).
const POINT_SPEED_MARGIN: f64 = 1.05;
/// A line whose configuration must turn faster than this per metre of the tool's path
/// passes by a singularity of the chosen self-motion (the elbow stretched, the wrist over
/// the base axis), rad/m.
pub const MAX_JOINT_RATE_RAD_PER_M: f64 = 25.0;

/// Why a straight line cannot be followed as taught.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum LineProblem {
    /// The two ends were taught on different base branches or elbows.
    ElbowChange,
    /// No configuration on the taught self-motion reaches this point of the line.
    Unreachable { u: f64, distance_m: f64 },
    /// The line passes by a singularity at `u`.
    Singular { u: f64, manipulability: f64 },
    /// A joint would leave its range at `u`.
    OutOfLimits {
        u: f64,
        joint: usize,
        position_rad: f64,
    },
    /// The configuration along the line does not end at the taught one (a joint would wind
    /// a full turn).
    EndMismatch { joint: usize, difference_rad: f64 },
}

/// A natural cubic spline through joint samples at evenly spaced `u`.
#[derive(Debug, Clone, PartialEq)]
struct JointSpline {
    /// The samples, at `u = k / (n − 1)`.
    knots: Vec<JointVector>,
    /// The second derivatives at the samples.
    second: Vec<JointVector>,
}

impl JointSpline {
    fn new(knots: Vec<JointVector>) -> Self {
        let n = knots.len();
        let h = 1.0 / (n - 1) as f64;
        // m[k−1] + 4 m[k] + m[k+1] = 6/h² (y[k+1] − 2 y[k] + y[k−1]), m[0] = m[n−1] = 0:
        // the Thomas algorithm, every joint at once.
        let mut second = vec![JointVector::zeros(); n];
        let mut c = vec![0.0; n];
        let mut d = vec![JointVector::zeros(); n];
        for k in 1..n - 1 {
            let rhs = (knots[k + 1] - knots[k] * 2.0 + knots[k - 1]) * (6.0 / (h * h));
            let denom = 4.0 - c[k - 1];
            c[k] = 1.0 / denom;
            d[k] = (rhs - d[k - 1]) / denom;
        }
        for k in (1..n - 1).rev() {
            second[k] = d[k] - second[k + 1] * c[k];
        }
        Self { knots, second }
    }

    fn intervals(&self) -> usize {
        self.knots.len() - 1
    }

    /// `q, q', q'', q'''` at `u`.
    fn at(&self, u: f64) -> [JointVector; 4] {
        let n = self.intervals();
        let x = u.clamp(0.0, 1.0) * n as f64;
        let k = (x.floor() as usize).min(n - 1);
        let t = x - k as f64;
        let h = 1.0 / n as f64;
        let (y0, y1) = (&self.knots[k], &self.knots[k + 1]);
        let (m0, m1) = (&self.second[k], &self.second[k + 1]);
        let s = 1.0 - t;
        let q = y0 * s + y1 * t + (m0 * (s * s * s - s) + m1 * (t * t * t - t)) * (h * h / 6.0);
        let dq = (y1 - y0) / h + (m1 * (3.0 * t * t - 1.0) - m0 * (3.0 * s * s - 1.0)) * (h / 6.0);
        let ddq = m0 * s + m1 * t;
        let dddq = (m1 - m0) / h;
        [q, dq, ddq, dddq]
    }

    /// `q(u)` and `q'(u)` alone: [`JointSpline::at`]'s first two.
    fn position_velocity_at(&self, u: f64) -> [JointVector; 2] {
        let n = self.intervals();
        let x = u.clamp(0.0, 1.0) * n as f64;
        let k = (x.floor() as usize).min(n - 1);
        let t = x - k as f64;
        let h = 1.0 / n as f64;
        let (y0, y1) = (&self.knots[k], &self.knots[k + 1]);
        let (m0, m1) = (&self.second[k], &self.second[k + 1]);
        let s = 1.0 - t;
        let q = y0 * s + y1 * t + (m0 * (s * s * s - s) + m1 * (t * t * t - t)) * (h * h / 6.0);
        let dq = (y1 - y0) / h + (m1 * (3.0 * t * t - 1.0) - m0 * (3.0 * s * s - 1.0)) * (h / 6.0);
        [q, dq]
    }
}

#[derive(Debug, Clone, PartialEq)]
enum Shape {
    Joint { from: JointVector, to: JointVector },
    Sampled(JointSpline),
}

/// One segment's path, `q(u)` for `u ∈ [0, 1]`, and bounds on its derivatives.
#[derive(Debug, Clone, PartialEq)]
pub struct SegmentPath {
    shape: Shape,
    dof: usize,
    /// `max |dq_i/du|`, each joint.
    pub d1: JointVector,
    /// `max |d²q_i/du²|`, each joint.
    pub d2: JointVector,
    /// `max |d³q_i/du³|`, each joint.
    pub d3: JointVector,
    /// The fastest any watched point (the joint origins and the tool point) moves, metres
    /// per unit of `u`.
    pub point_speed_m: f64,
    /// The fastest the tool frame turns, radians per unit of `u`.
    pub turn_speed_rad: f64,
}

/// How fast the tool frame turns for a joint velocity `dq`, to first order: `|Σ ω_i dq_i|`.
pub fn turn_speed(chain: &dragteach_core::kinematics::Chain, dq: &JointVector) -> f64 {
    dragteach_core::ik::pose_step::rotation_of_step(chain, dq).norm()
}

impl SegmentPath {
    /// The straight line in joint space from `from` to `to`.
    pub fn joint(robot: &Robot, from: &JointVector, to: &JointVector) -> Self {
        let dof = robot.dof();
        let delta = to - from;
        let mut point_speed_m: f64 = 0.0;
        let mut turn_speed_rad: f64 = 0.0;
        for k in 0..=JOINT_SPEED_INTERVALS {
            let q = from + delta * (k as f64 / JOINT_SPEED_INTERVALS as f64);
            let chain = robot.chain(&q);
            point_speed_m = point_speed_m.max(point_speed(&chain, &delta));
            turn_speed_rad = turn_speed_rad.max(turn_speed(&chain, &delta));
        }
        Self {
            shape: Shape::Joint {
                from: *from,
                to: *to,
            },
            dof,
            d1: delta.abs(),
            d2: JointVector::zeros(),
            d3: JointVector::zeros(),
            point_speed_m: point_speed_m * POINT_SPEED_MARGIN,
            turn_speed_rad: turn_speed_rad * POINT_SPEED_MARGIN,
        }
    }

    /// The straight line of the tool from the configuration `from` to `to`, keeping the
    /// redundancy as taught (see the module docs). `lo` and `hi` are the joint ranges the
    /// line must stay in.
    pub(crate) fn line(
        robot: &Robot,
        from: &JointVector,
        to: &JointVector,
        lo: &JointVector,
        hi: &JointVector,
    ) -> Result<Self, LineProblem> {
        let dof = robot.dof();
        let pa = robot.fk(from);
        let pb = robot.fk(to);
        let length = (pb - pa).norm();
        let intervals = ((length / LINE_SAMPLE_SPACING_M).ceil() as usize).max(MIN_LINE_INTERVALS);
        let mut knots = Vec::with_capacity(intervals + 1);
        knots.push(*from);
        // Each knot's chain, worked out once for its Jacobian here and its speeds in
        // `sampled` (the trigonometry is most of a line's cost in the browser).
        let mut chains = Vec::with_capacity(intervals + 1);
        chains.push(robot.chain(from));
        let planar = robot.planar_structure().copied();
        let ends = planar.map(|s| {
            let a = geometric::planar_parameters(&s, from, &pa);
            let b = geometric::planar_parameters(&s, to, &pb);
            (s, a, b)
        });
        if let Some((_, a, b)) = ends
            && (a.0 != b.0 || a.1 != b.1)
        {
            return Err(LineProblem::ElbowChange);
        }
        for k in 1..=intervals {
            let u = k as f64 / intervals as f64;
            let p = pa + (pb - pa) * u;
            let prev = knots[k - 1];
            let q = match &ends {
                Some((s, (branch, elbow, eps_a), (_, _, eps_b))) => {
                    let eps = eps_a + wrap_pi(eps_b - eps_a) * u;
                    planar_point(robot, s, &p, *branch, *elbow, eps, &prev)
                }
                None => posture_point(robot, &p, &(from + (to - from) * u), &prev),
            };
            let Some(q) = q else {
                let reached = robot.fk(&prev);
                return Err(LineProblem::Unreachable {
                    u,
                    distance_m: (p - reached).norm(),
                });
            };
            let step_m = length / intervals as f64;
            let turned = (q - prev).amax();
            let chain = robot.chain(&q);
            let m = manipulability(&jacobian_of(&chain));
            if m < dragteach_core::ik::linalg::MANIPULABILITY_DAMPING_START
                || turned > MAX_JOINT_RATE_RAD_PER_M * step_m.max(1e-4)
            {
                return Err(LineProblem::Singular {
                    u,
                    manipulability: m,
                });
            }
            if let Some(joint) = (0..dof).find(|&i| q[i] < lo[i] || q[i] > hi[i]) {
                return Err(LineProblem::OutOfLimits {
                    u,
                    joint,
                    position_rad: q[joint],
                });
            }
            knots.push(q);
            chains.push(chain);
        }
        if let Some(last) = knots.last_mut() {
            let diff = *last - to;
            if let Some(joint) = (0..dof).find(|&i| diff[i].abs() > END_TOLERANCE_RAD) {
                return Err(LineProblem::EndMismatch {
                    joint,
                    difference_rad: diff[joint],
                });
            }
            *last = *to;
        }
        if let Some(last) = chains.last_mut() {
            *last = robot.chain(to);
        }
        Ok(Self::sampled(robot, knots, &chains))
    }

    /// The path through `knots`, whose chains are `chains`.
    fn sampled(robot: &Robot, knots: Vec<JointVector>, chains: &[Chain]) -> Self {
        let dof = robot.dof();
        let spline = JointSpline::new(knots);
        let n = spline.intervals();
        let h = 1.0 / n as f64;
        let mut d1 = JointVector::zeros();
        let mut d2 = JointVector::zeros();
        let mut d3 = JointVector::zeros();
        let mut point_speed_m: f64 = 0.0;
        let mut turn_speed_rad: f64 = 0.0;
        for (k, chain) in chains.iter().enumerate().take(n) {
            let (m0, m1) = (&spline.second[k], &spline.second[k + 1]);
            let [_, dq0, _, dddq] = spline.at(k as f64 * h);
            let [_, dq1, _, _] = spline.at_end_of(k);
            for i in 0..dof {
                // q' is quadratic in the interval: its ends, and its vertex where q'' = 0.
                let mut most = dq0[i].abs().max(dq1[i].abs());
                if m0[i] * m1[i] < 0.0 {
                    let t = m0[i] / (m0[i] - m1[i]);
                    let [_, dq, _, _] = spline.at((k as f64 + t) * h);
                    most = most.max(dq[i].abs());
                }
                d1[i] = d1[i].max(most);
                d2[i] = d2[i].max(m0[i].abs()).max(m1[i].abs());
                d3[i] = d3[i].max(dddq[i].abs());
            }
            point_speed_m = point_speed_m.max(point_speed(chain, &dq0));
            turn_speed_rad = turn_speed_rad.max(turn_speed(chain, &dq0));
        }
        let last = &chains[n];
        let [_, dq, _, _] = spline.at(1.0);
        point_speed_m = point_speed_m.max(point_speed(last, &dq));
        turn_speed_rad = turn_speed_rad.max(turn_speed(last, &dq));
        Self {
            shape: Shape::Sampled(spline),
            dof,
            d1,
            d2,
            d3,
            point_speed_m: point_speed_m * POINT_SPEED_MARGIN,
            turn_speed_rad: turn_speed_rad * POINT_SPEED_MARGIN,
        }
    }

    /// `q, dq/du, d²q/du², d³q/du³` at `u` (clamped to `[0, 1]`).
    pub fn at(&self, u: f64) -> [JointVector; 4] {
        match &self.shape {
            Shape::Joint { from, to } => {
                let u = u.clamp(0.0, 1.0);
                let d = to - from;
                [from + d * u, d, JointVector::zeros(), JointVector::zeros()]
            }
            Shape::Sampled(s) => s.at(u),
        }
    }

    /// `q(u)` and `dq/du` alone (what a braking check needs), as [`SegmentPath::at`] gives
    /// them.
    pub fn position_velocity_at(&self, u: f64) -> [JointVector; 2] {
        match &self.shape {
            Shape::Joint { from, to } => {
                let u = u.clamp(0.0, 1.0);
                let d = to - from;
                [from + d * u, d]
            }
            Shape::Sampled(s) => s.position_velocity_at(u),
        }
    }

    /// Where the path starts.
    pub fn start(&self) -> JointVector {
        self.at(0.0)[0]
    }

    /// Where the path ends.
    pub fn end(&self) -> JointVector {
        self.at(1.0)[0]
    }

    /// The joint count.
    pub fn dof(&self) -> usize {
        self.dof
    }

    /// The configurations the path is made of: its two ends for a joint segment, every
    /// sample for a straight line.
    pub fn samples(&self) -> Vec<JointVector> {
        match &self.shape {
            Shape::Joint { from, to } => vec![*from, *to],
            Shape::Sampled(s) => s.knots.clone(),
        }
    }
}

impl JointSpline {
    /// The derivatives at the end of interval `k` (from inside it).
    fn at_end_of(&self, k: usize) -> [JointVector; 4] {
        let n = self.intervals();
        let h = 1.0 / n as f64;
        let (y0, y1) = (&self.knots[k], &self.knots[k + 1]);
        let (m0, m1) = (&self.second[k], &self.second[k + 1]);
        let dq = (y1 - y0) / h + (m1 * 2.0 + m0) * (h / 6.0);
        [*y1, dq, *m1, (m1 - m0) / h]
    }
}

/// The configuration along a line may end this far from the taught one and still be taken
/// for it, rad.
const END_TOLERANCE_RAD: f64 = 1e-6;

/// `angle` wrapped into `(−π, π]`.
pub(crate) fn wrap_pi(angle: f64) -> f64 {
    let a = (angle + PI).rem_euclid(TAU) - PI;
    if a <= -PI { a + TAU } else { a }
}

/// The paper's arm at `p` with the last link at `eps`, on the taught branch and elbow; each
/// joint taken by the turn nearest `prev`.
fn planar_point(
    robot: &Robot,
    s: &dragteach_core::robot::PlanarStructure,
    p: &Vec3,
    branch: BaseBranch,
    elbow: f64,
    eps: f64,
    prev: &JointVector,
) -> Option<JointVector> {
    let base = prev[0] + s.offsets[0];
    let mut q = geometric::solve_planar(robot, s, p, branch, elbow, eps, base)?;
    for i in 0..robot.dof() {
        q[i] = prev[i] + wrap_pi(q[i] - prev[i]);
    }
    Some(q)
}

/// The configuration that puts the tool at `p` nearest `posture`, found from `prev` by
/// Newton steps on the task with the posture pulled in the Jacobian's null space.
fn posture_point(
    robot: &Robot,
    p: &Vec3,
    posture: &JointVector,
    prev: &JointVector,
) -> Option<JointVector> {
    let n = robot.dof();
    let mut q = *prev;
    for _ in 0..POSTURE_ITERATIONS {
        let e = p - robot.fk(&q);
        let j = robot.jacobian(&q);
        let (pinv, _) = damped_pseudo_inverse(&j);
        let mut pull = posture - q;
        for i in n..dragteach_core::MAX_JOINTS {
            pull[i] = 0.0;
        }
        let null = pull - pinv * (j * pull);
        let dq = pinv * e + null;
        q += dq;
        if e.norm() < 1e-10 && dq.amax() < 1e-10 {
            break;
        }
    }
    ((p - robot.fk(&q)).norm() < 1e-7).then_some(q)
}

/// Newton steps of [`posture_point`] at most.
const POSTURE_ITERATIONS: usize = 50;

#[cfg(test)]
mod tests {
    #[cfg(target_family = "wasm")]
    use wasm_bindgen_test::wasm_bindgen_test as test;

    use super::*;

    fn q4(v: [f64; 4]) -> JointVector {
        let mut q = JointVector::zeros();
        q.as_mut_slice()[..4].copy_from_slice(&v);
        q
    }

    #[test]
    fn the_spline_passes_its_knots_and_its_derivatives_match_finite_differences() {
        let knots: Vec<JointVector> = (0..=10)
            .map(|k| {
                let u = k as f64 / 10.0;
                q4([u.sin(), u * u, (2.0 * u).cos(), u])
            })
            .collect();
        let s = JointSpline::new(knots.clone());
        for (k, y) in knots.iter().enumerate() {
            assert!((s.at(k as f64 / 10.0)[0] - y).amax() < 1e-12);
        }
        let h = 1e-6;
        for u in [0.13, 0.5, 0.77] {
            let [_, d1, d2, d3] = s.at(u);
            let fd1 = (s.at(u + h)[0] - s.at(u - h)[0]) / (2.0 * h);
            let fd2 = (s.at(u + h)[1] - s.at(u - h)[1]) / (2.0 * h);
            assert!((d1 - fd1).amax() < 1e-6, "{d1:?} {fd1:?}");
            assert!((d2 - fd2).amax() < 1e-5);
            assert!(d3.amax().is_finite());
        }
    }

    #[test]
    fn a_line_keeps_the_tool_on_the_line_and_the_redundancy_moves_evenly() {
        let robot = Robot::paper_arm();
        let a = q4([0.2, 0.7, -0.6, -1.0]);
        let b = q4([0.6, 0.9, -0.9, -0.6]);
        let (lo, hi) = (*robot.min(), *robot.max());
        let path = SegmentPath::line(&robot, &a, &b, &lo, &hi).expect("a clear line");
        let (pa, pb) = (robot.fk(&a), robot.fk(&b));
        let s = robot.planar_structure().copied().expect("planar");
        let eps = |q: &JointVector| q[1] + q[2] + q[3];
        for k in 0..=200 {
            let u = k as f64 / 200.0;
            let q = path.at(u)[0];
            let p = robot.fk(&q);
            // Distance from the line.
            let d = (p - pa) - (pb - pa) * ((p - pa).dot(&(pb - pa)) / (pb - pa).norm_squared());
            assert!(d.norm() < 1e-4, "{u}: {} m off the line", d.norm());
            let expected = eps(&a) + (eps(&b) - eps(&a)) * ((p - pa).norm() / (pb - pa).norm());
            assert!((eps(&q) - expected).abs() < 2e-3, "ε at {u}");
            let _ = s;
        }
        assert!((path.end() - b).amax() < 1e-12);
        assert!(path.d1.amax() > 0.0 && path.d3.amax().is_finite());
    }

    #[test]
    fn a_line_for_another_arm_follows_the_posture_in_the_null_space() {
        let mut d = Robot::paper_arm().description().clone();
        // A tool offset off the plane: not the paper's structure.
        d.tool.d_m = 0.05;
        let robot = Robot::from_description(d).expect("valid");
        assert!(robot.planar_structure().is_none());
        let a = q4([0.2, 0.7, -0.6, -1.0]);
        let b = q4([0.5, 0.8, -0.8, -0.7]);
        let (lo, hi) = (*robot.min(), *robot.max());
        let path = SegmentPath::line(&robot, &a, &b, &lo, &hi).expect("a clear line");
        let (pa, pb) = (robot.fk(&a), robot.fk(&b));
        for k in 0..=50 {
            let u = k as f64 / 50.0;
            let q = path.at(u)[0];
            let p = robot.fk(&q);
            let d = (p - pa) - (pb - pa) * ((p - pa).dot(&(pb - pa)) / (pb - pa).norm_squared());
            assert!(d.norm() < 1e-4);
        }
        assert_eq!(path.end(), b);
    }

    #[test]
    fn a_line_between_two_elbows_is_refused() {
        let robot = Robot::paper_arm();
        let a = q4([0.2, 0.7, -0.6, -1.0]);
        let b = q4([0.2, 0.2, 0.6, -1.0]);
        let (lo, hi) = (*robot.min(), *robot.max());
        assert_eq!(
            SegmentPath::line(&robot, &a, &b, &lo, &hi),
            Err(LineProblem::ElbowChange)
        );
    }
}
