//! The paper's geometric IK (eq. 4-18): the base angle from the target's azimuth, then the
//! planar three-link chain solved for a chosen angle ε of the last link; ε is the
//! redundancy parameter and is sampled.

use std::f64::consts::{FRAC_PI_2, PI, TAU};

use crate::Vec3;
use crate::objective::{self, JointTerm};
use crate::robot::{JointVector, PlanarStructure, Robot};
use crate::trig::{approx_sin_cos, sin_cos};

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

/// The best coarse seed of one branch: its configuration and W.
#[derive(Debug, Clone, Copy)]
pub struct BranchSeed {
    /// Joint angles (within limits).
    pub q: JointVector,
    /// W(q).
    pub w: f64,
    /// True when the seed sits at the vertex of a parabola through valid neighbours, so W is
    /// close to the branch's minimum; false at the edge of a valid interval.
    pub near_minimum: bool,
}

/// Most coarse samples per branch [`branch_seeds`] takes.
pub const MAX_COARSE_SAMPLES: usize = 128;

#[inline]
fn wrap_into(angle: f64, min: f64) -> f64 {
    // One or two turns at most here: cheaper than rem_euclid.
    let mut a = angle;
    while a < min {
        a += TAU;
    }
    while a >= min + TAU {
        a -= TAU;
    }
    a
}

/// atan2 to within 2e-5 rad: a polynomial for atan on [0, 1] (Abramowitz & Stegun 4.4.49,
/// error below 1e-5) and octant reduction.
/// Seeds need a good guess rather than the last digit, and this is several times cheaper than
/// the library's; the refinement that follows is exact.
#[inline]
pub fn fast_atan2(y: f64, x: f64) -> f64 {
    let (ax, ay) = (x.abs(), y.abs());
    let (lo, hi) = if ax < ay { (ax, ay) } else { (ay, ax) };
    if hi == 0.0 {
        return 0.0;
    }
    let a = lo / hi;
    let s = a * a;
    let mut r = a
        * (0.999_866_0
            + s * (-0.330_299_5 + s * (0.180_141_0 + s * (-0.085_133_0 + s * 0.020_835_1))));
    if ay > ax {
        r = FRAC_PI_2 - r;
    }
    if x < 0.0 {
        r = PI - r;
    }
    if y < 0.0 { -r } else { r }
}

/// Vertex of the parabola through three points (x ascending or descending), when the values
/// are finite and the parabola convex; kept within the outer two points.
fn parabola_vertex(x: [f64; 3], w: [f64; 3]) -> Option<f64> {
    if !(w[0].is_finite() && w[2].is_finite()) {
        return None;
    }
    let (d0, d2) = (x[0] - x[1], x[2] - x[1]);
    let (f0, f2) = (w[0] - w[1], w[2] - w[1]);
    // w − w1 = a t² + b t with t = x − x1.
    let den = d0 * d2 * (d0 - d2);
    if den == 0.0 {
        return None;
    }
    let a = (f0 * d2 - f2 * d0) / den;
    let b = (f2 * d0 * d0 - f0 * d2 * d2) / den;
    if a.is_nan() || a <= 0.0 {
        return None;
    }
    let (lo, hi) = if x[0] < x[2] {
        (x[0], x[2])
    } else {
        (x[2], x[0])
    };
    Some((x[1] - 0.5 * b / a).clamp(lo, hi))
}

/// How far outside a limit an approximate seed angle may fall and still be kept (clamped).
const SEED_LIMIT_SLACK_RAD: f64 = 1e-4;

/// A planar joint's constants for the seeds.
#[derive(Debug, Clone, Copy)]
struct SeedJoint {
    offset: f64,
    /// Approximate angles are wrapped into `[wrap_from, wrap_from + 2π)`...
    wrap_from: f64,
    /// ... and kept when below this (then clamped into the limits).
    accept_below: f64,
    min: f64,
    max: f64,
    w: JointTerm,
}

/// The bit of planar joint `k` (0 to 2) in a set of joints past their limits. Which limit
/// is left out: between the two limits of one joint lies its forbidden arc as often as its
/// whole range, so a change of side says little.
#[inline]
fn violation_bit(k: usize) -> u8 {
    1 << k
}

/// The three planar joints of a configuration and its W.
type PlanarJoints = ([f64; 3], f64);

/// [`branch_seeds`]'s mark of a sample whose wrist point is out of reach (every joint's
/// bit, so that it shares one with any sample past a limit).
const OUT_OF_REACH: u8 = u8::MAX;

/// Runs of fewer valid samples than this are searched by [`PlanarBranch::short_run`].
const SHORT_RUN: usize = 3;

/// Bisection steps of [`PlanarBranch::window`] to find a point in a window...
const WINDOW_SEARCH_STEPS: usize = 8;
/// ... and then toward each of its edges.
const WINDOW_EDGE_STEPS: usize = 3;

/// The elbow triangle for one wrist point: the elbow angle, the angle between the upper arm
/// and the shoulder-wrist line, and that line's angle from the branch's centre direction.
#[derive(Debug, Clone, Copy)]
struct Triangle {
    t3: f64,
    beta: f64,
    phi: f64,
}

/// One branch's planar problem, set up once per target. ε is written `center + δ`, with
/// `center` the direction of the target from the shoulder in the arm's plane, so that ±δ
/// give mirrored wrist points that share their triangle.
struct PlanarBranch<'a> {
    s: &'a PlanarStructure,
    joints: &'a [SeedJoint; 3],
    q1: f64,
    /// W's term of the base joint, fixed on the branch.
    w1: f64,
    /// Distance of the target from the shoulder in the plane.
    d: f64,
    center: f64,
}

impl PlanarBranch<'_> {
    /// The triangle at offset δ (given by its cosine and sine), or `None` out of reach.
    #[inline(always)]
    fn triangle(&self, cd: f64, sd: f64) -> Option<Triangle> {
        let s = self.s;
        // The wrist point P'' − l4 e(ε), turned by −center.
        let wx = self.d - s.l4 * cd;
        let wy = -s.l4 * sd;
        let c3 = (wx * wx + wy * wy - s.l2 * s.l2 - s.l3 * s.l3) / (2.0 * s.l2 * s.l3);
        if !(-1.0..=1.0).contains(&c3) {
            return None;
        }
        let s3 = (1.0 - c3 * c3).max(0.0).sqrt();
        let t3 = fast_atan2(s3, c3);
        // With equal links (the paper's arm) the triangle is isosceles: its base angles are
        // equal and add up to the elbow's outer angle.
        let beta = if s.l2 == s.l3 {
            0.5 * t3
        } else {
            fast_atan2(s.l3 * s3, s.l2 + s.l3 * c3)
        };
        Some(Triangle {
            t3,
            beta,
            phi: fast_atan2(wy, wx),
        })
    }

    /// The elbow joint for one elbow (±1) of a triangle, clamped into its limits, with its
    /// term of W; outside the limits, its bit (see [`violation_bit`]). Mirrored
    /// samples share it.
    #[inline]
    fn elbow_joint(&self, tri: &Triangle, elbow: f64) -> Result<(f64, f64), u8> {
        let joint = &self.joints[1];
        // The angles are approximate: a target that needs a joint right at its limit must
        // still get a seed, clamped onto the limit.
        let v = wrap_into(elbow * tri.t3 - joint.offset, joint.wrap_from);
        if v > joint.accept_below {
            return Err(violation_bit(1));
        }
        let q = v.clamp(joint.min, joint.max);
        Ok((q, joint.w.value(q)))
    }

    /// The planar joints at offset δ for one elbow (±1), given its elbow joint
    /// ([`PlanarBranch::elbow_joint`]), with approximate angles, and W of the whole
    /// configuration; outside the limits, the bit of the first joint past one.
    // Always inline: it runs four times per sample pair, and out of line its arguments and
    // result go through memory.
    #[inline(always)]
    fn joints(
        &self,
        delta: f64,
        phi: f64,
        tri: &Triangle,
        elbow: f64,
        (q3, w3): (f64, f64),
    ) -> Result<([f64; 3], f64), u8> {
        let mut q = [0.0, q3, 0.0];
        let mut w = self.w1 + w3;
        let thetas = [
            self.center + phi - elbow * tri.beta,
            delta - phi + elbow * (tri.beta - tri.t3),
        ];
        for (theta, k) in thetas.into_iter().zip([0, 2]) {
            let joint = &self.joints[k];
            let v = wrap_into(theta - joint.offset, joint.wrap_from);
            if v > joint.accept_below {
                return Err(violation_bit(k));
            }
            q[k] = v.clamp(joint.min, joint.max);
            w += joint.w.value(q[k]);
        }
        Ok((q, w))
    }

    /// One elbow at offset δ: joints and W, `None` out of reach or outside the limits.
    #[inline]
    fn at(&self, delta: f64, elbow: f64) -> Option<([f64; 3], f64)> {
        let (sd, cd) = approx_sin_cos(delta);
        let tri = self.triangle(cd, sd)?;
        let elbow_joint = self.elbow_joint(&tri, elbow).ok()?;
        self.joints(delta, tri.phi, &tri, elbow, elbow_joint).ok()
    }

    /// The joints of one elbow past their limits at offset δ, as a set of [`violation_bit`]s (0 within
    /// the limits), or `None` out of reach.
    fn violations(&self, delta: f64, elbow: f64) -> Option<u8> {
        let (sd, cd) = approx_sin_cos(delta);
        let tri = self.triangle(cd, sd)?;
        let thetas = [
            self.center + tri.phi - elbow * tri.beta,
            elbow * tri.t3,
            delta - tri.phi + elbow * (tri.beta - tri.t3),
        ];
        let mut mask = 0;
        for (k, theta) in thetas.into_iter().enumerate() {
            let joint = &self.joints[k];
            let v = wrap_into(theta - joint.offset, joint.wrap_from);
            if v > joint.accept_below {
                mask |= violation_bit(k);
            }
        }
        Some(mask)
    }

    /// Moves `inside` (within the limits) toward `outside` (not) by bisection: an edge of
    /// the valid range of δ, from within.
    fn edge(&self, mut inside: f64, mut outside: f64, elbow: f64) -> f64 {
        for _ in 0..WINDOW_EDGE_STEPS {
            let mid = 0.5 * (outside + inside);
            if self.violations(mid, elbow) == Some(0) {
                inside = mid;
            } else {
                outside = mid;
            }
        }
        inside
    }

    /// A configuration within the limits between two offsets where one elbow violates
    /// limits of different joints (`mask_lo`, `mask_hi`): the joints move smoothly with δ,
    /// so such a gap may hold a narrow window where neither is violated, which coarse
    /// samples step over. Bisection finds a point in it, then its two edges; the joints and
    /// W in the middle between them (W grows toward the limits at the edges).
    fn window(
        &self,
        (mut lo, mut mask_lo): (f64, u8),
        (mut hi, mut mask_hi): (f64, u8),
        elbow: f64,
    ) -> Option<PlanarJoints> {
        let mut found = None;
        for _ in 0..WINDOW_SEARCH_STEPS {
            let mid = 0.5 * (lo + hi);
            let mask = self.violations(mid, elbow)?;
            if mask == 0 {
                found = Some(mid);
                break;
            }
            // The end whose joints past their limits the middle shares moves in; a middle
            // that shares them with both ends (or with neither) says that there is no window.
            match (mask & mask_lo != 0, mask & mask_hi != 0) {
                (true, false) => (lo, mask_lo) = (mid, mask),
                (false, true) => (hi, mask_hi) = (mid, mask),
                _ => return None,
            }
        }
        let found = found?;
        let middle = 0.5 * (self.edge(found, lo, elbow) + self.edge(found, hi, elbow));
        self.at(middle, elbow).or_else(|| self.at(found, elbow))
    }

    /// A better guess than sample `k` (the best of its elbow) when it ends a run of valid
    /// samples next to one outside the limits ([`branch_seeds`]' `violated` marks, offsets
    /// `delta_k`): W grows toward that limit, and the samples say little of its least between
    /// them. That end of the run is found by bisection, and the middle is tried between it
    /// and the other end (found too) when the run is shorter than [`SHORT_RUN`] and bounded
    /// by limits on both sides, else between it and `k`'s valid neighbour. `None` when `k` is
    /// inside its run or the middle is not valid.
    fn short_run(
        &self,
        violated: &[u8],
        delta_k: &[f64],
        k: usize,
        elbow: f64,
    ) -> Option<([f64; 3], f64)> {
        let n = violated.len();
        let limit = |i: usize| violated[i] != 0 && violated[i] != OUT_OF_REACH;
        let (mut first, mut last) = (k, k);
        while first > 0 && violated[first - 1] == 0 {
            first -= 1;
        }
        while last + 1 < n && violated[last + 1] == 0 {
            last += 1;
        }
        let low_limited = first > 0 && limit(first - 1);
        let high_limited = last + 1 < n && limit(last + 1);
        let at_low = k == first && low_limited;
        let at_high = k == last && high_limited;
        if !(at_low || at_high) {
            return None;
        }
        let edge =
            |inside: usize, outside: usize| self.edge(delta_k[inside], delta_k[outside], elbow);
        let short = last - first < SHORT_RUN && low_limited && high_limited;
        let low = if at_low || short {
            edge(first, first - 1)
        } else {
            delta_k[k.saturating_sub(1).max(first)]
        };
        let high = if at_high || short {
            edge(last, last + 1)
        } else {
            delta_k[(k + 1).min(last)]
        };
        self.at(0.5 * (low + high), elbow)
    }

    fn configuration(&self, planar: [f64; 3]) -> JointVector {
        let mut q = JointVector::zeros();
        q[0] = self.q1;
        q[1] = planar[0];
        q[2] = planar[1];
        q[3] = planar[2];
        q
    }
}

/// Seeds for the iterative solvers: on each of the four branches, `samples` values of ε
/// spread over the range where the wrist point is within the planar chain's reach (found in
/// closed form), the best within limits by W, then moved to the vertex of the parabola
/// through it and its neighbours, and once more to the vertex of a parabola on a finer grid
/// around that. The samples are symmetric about the middle of the range, so each mirrored
/// pair shares its elbow triangle, and the two elbows share everything but their signs; the
/// angles are approximate (see [`fast_atan2`]; the sines and cosines are polynomials too).
pub fn branch_seeds(
    robot: &Robot,
    s: &PlanarStructure,
    target: &Vec3,
    samples: usize,
    base_angle_on_axis: f64,
) -> [Option<BranchSeed>; 4] {
    seed_set(robot, s, target, samples, base_angle_on_axis, true).best
}

/// The seeds of one target, per branch in the order of [`BRANCHES`].
#[derive(Debug, Clone, Copy)]
pub(crate) struct SeedSet {
    /// The best sample, as [`branch_seeds`] gives it.
    pub best: [Option<BranchSeed>; 4],
    /// A configuration in a narrow window within the limits that the samples step over
    /// (between two samples that violate different limits), where one was found.
    pub windows: [Option<BranchSeed>; 4],
}

/// [`branch_seeds`] with the windows between samples, and the finer parabola only if
/// `finer_vertex`: the augmented Newton iteration converges from the first vertex in about
/// the same iterations, so that the finer parabola's three evaluations would cost more than
/// they save. (Gradient projection converges slowly in the null space and wants the better
/// seed.)
pub(crate) fn seed_set(
    robot: &Robot,
    s: &PlanarStructure,
    target: &Vec3,
    samples: usize,
    base_angle_on_axis: f64,
    finer_vertex: bool,
) -> SeedSet {
    let samples = samples.clamp(3, MAX_COARSE_SAMPLES);
    let args = (robot, s, target, samples, base_angle_on_axis, finer_vertex);
    // Buffers sized for the common case, so that it does not clear the dense case's.
    if samples <= FEW_SAMPLES {
        branch_seeds_in::<FEW_SAMPLES>(args)
    } else {
        branch_seeds_in::<MAX_COARSE_SAMPLES>(args)
    }
}

/// Buffer size of [`branch_seeds`] for the usual sample counts.
const FEW_SAMPLES: usize = 16;

/// [`branch_seeds`] with buffers for up to N samples.
fn branch_seeds_in<const N: usize>(
    (robot, s, target, samples, base_angle_on_axis, finer_vertex): (
        &Robot,
        &PlanarStructure,
        &Vec3,
        usize,
        f64,
        bool,
    ),
) -> SeedSet {
    let rho = target.x.hypot(target.y);
    let azimuth = if rho < 1e-12 {
        base_angle_on_axis
    } else {
        target.y.atan2(target.x)
    };
    let y2 = s.plane_sign * (target.z - s.l1);
    let r_out = s.l2 + s.l3;
    // cos(π (k + ½) / samples), stepped by rotation: shared by both base branches.
    let mut chebyshev = [0.0; N];
    let (sd, cd) = sin_cos(PI / samples as f64);
    let (mut sk, mut ck) = sin_cos(0.5 * PI / samples as f64);
    for node in chebyshev.iter_mut().take(samples) {
        *node = ck;
        (sk, ck) = (sk * cd + ck * sd, ck * cd - sk * sd);
    }
    let mut out = [None; 4];
    let mut windows = [None; 4];
    // The base angle is fixed on each base branch, so its term of W plus one per other
    // joint (each term is at least 1) bounds the branch's W from below: the branch with the
    // lower bound goes first, and the other is skipped when it cannot do better.
    let mut branches = [(0usize, rho, azimuth), (1, -rho, azimuth + PI)].map(|(b, x2, theta1)| {
        let q1 = wrap_into(theta1 - s.offsets[0], robot.min()[0]);
        let w1 = if q1 > robot.max()[0] {
            f64::INFINITY
        } else {
            objective::w_joint(robot, 0, q1)
        };
        (b, x2, q1, w1)
    });
    let extra = (robot.dof() - 1) as f64;
    let joints = [1, 2, 3].map(|i| SeedJoint {
        offset: s.offsets[i],
        wrap_from: robot.min()[i] - SEED_LIMIT_SLACK_RAD,
        accept_below: robot.max()[i] + SEED_LIMIT_SLACK_RAD,
        min: robot.min()[i],
        max: robot.max()[i],
        w: JointTerm::new(robot, i),
    });
    if branches[1].3 < branches[0].3 {
        branches.swap(0, 1);
    }
    let mut best_so_far = f64::INFINITY;
    let d = rho.hypot(y2);
    for (b, x2, q1, w1) in branches {
        if !w1.is_finite() || w1 + extra >= best_so_far {
            continue;
        }
        // |P'' − l4 e(ε)|² = D² + l4² − 2 D l4 cos(ε − φ) must not exceed (l2 + l3)²; D is
        // the same on both base branches.
        let (center, half) = if d * s.l4 < 1e-12 {
            (0.0, PI)
        } else {
            let c_out = (d * d + s.l4 * s.l4 - r_out * r_out) / (2.0 * d * s.l4);
            if c_out > 1.0 {
                continue;
            }
            (y2.atan2(x2), c_out.max(-1.0).acos())
        };
        let branch = PlanarBranch {
            s,
            joints: &joints,
            q1,
            w1,
            d,
            center,
        };
        let full = half >= PI - 1e-9;
        // Around the whole circle: even spacing. On an interval: Chebyshev spacing, dense
        // toward the ends, where the arm is nearly stretched and W is often lowest. Either
        // way δ of sample `samples − 1 − k` is minus δ of sample k.
        let delta_at = |k: usize| {
            if full {
                -PI + TAU * (k as f64 + 0.5) / samples as f64
            } else {
                -half * chebyshev[k]
            }
        };
        let mut delta_k = [0.0; N];
        let mut w_elbow = [[f64::INFINITY; N]; 2];
        // Per sample and elbow: 0 within the limits, else the bit of the first joint past one;
        // OUT_OF_REACH where the wrist point is.
        let mut violated = [[OUT_OF_REACH; N]; 2];
        let mut best: [Option<(usize, [f64; 3], f64)>; 2] = [None, None];
        for k in 0..samples.div_ceil(2) {
            let mirror = samples - 1 - k;
            let delta = delta_at(k);
            delta_k[k] = delta;
            delta_k[mirror] = -delta;
            let (sd, cd) = approx_sin_cos(delta);
            let Some(tri) = branch.triangle(cd, sd) else {
                continue;
            };
            for (e, elbow) in [(0usize, 1.0), (1, -1.0)] {
                let elbow_joint = match branch.elbow_joint(&tri, elbow) {
                    Ok(joint) => joint,
                    Err(bit) => {
                        violated[e][k] = bit;
                        violated[e][mirror] = bit;
                        continue;
                    }
                };
                for (index, sign) in [(k, 1.0), (mirror, -1.0)] {
                    if sign < 0.0 && mirror == k {
                        continue;
                    }
                    let (q, w) =
                        match branch.joints(sign * delta, sign * tri.phi, &tri, elbow, elbow_joint)
                        {
                            Ok(found) => found,
                            Err(bit) => {
                                violated[e][index] = bit;
                                continue;
                            }
                        };
                    violated[e][index] = 0;
                    w_elbow[e][index] = w;
                    if best[e].is_none_or(|(_, _, bw)| w < bw) {
                        best[e] = Some((index, q, w));
                    }
                }
            }
        }
        for (e, elbow) in [(0usize, 1.0), (1, -1.0)] {
            let Some((k, q, w)) = best[e] else { continue };
            let mut seed = BranchSeed {
                q: branch.configuration(q),
                w,
                near_minimum: false,
            };
            // The best sample next to one past a limit: W grows toward that limit, and the
            // samples say little of its least between them (see PlanarBranch::short_run).
            let past_limit = |i: usize| violated[e][i] != 0 && violated[e][i] != OUT_OF_REACH;
            if ((k > 0 && past_limit(k - 1)) || (k + 1 < samples && past_limit(k + 1)))
                && let Some((qm, wm)) =
                    branch.short_run(&violated[e][..samples], &delta_k, k, elbow)
                && wm < w
            {
                seed.q = branch.configuration(qm);
                seed.w = wm;
            }
            // Parabola through the neighbours, when both are valid and it is convex; then, if
            // asked, once more on a finer grid around its vertex.
            if k > 0 && k + 1 < samples {
                let xs = [delta_k[k - 1], delta_k[k], delta_k[k + 1]];
                let ws = [w_elbow[e][k - 1], w, w_elbow[e][k + 1]];
                if let Some(mut delta) = parabola_vertex(xs, ws) {
                    let at = |delta: f64| branch.at(delta, elbow);
                    let fine = 0.25 * (xs[2] - xs[0]).abs() / 2.0;
                    if finer_vertex
                        && let (Some(c), Some(m), Some(p)) =
                            (at(delta), at(delta - fine), at(delta + fine))
                        && let Some(v) =
                            parabola_vertex([delta - fine, delta, delta + fine], [m.1, c.1, p.1])
                    {
                        delta = v;
                    }
                    if let Some((qv, wv)) = at(delta)
                        && wv < w
                    {
                        seed = BranchSeed {
                            q: branch.configuration(qv),
                            w: wv,
                            near_minimum: true,
                        };
                    }
                }
            }
            best_so_far = best_so_far.min(seed.w);
            out[2 * b + e] = Some(seed);
        }
        // Gaps between neighbouring samples whose (first) joints past their limits differ:
        // the samples may step over a narrow window within the limits there (two joints near
        // their limits, where W can still be the branch's lowest).
        for (e, elbow) in [(0usize, 1.0), (1, -1.0)] {
            for k in 0..samples - 1 {
                let (here, next) = (violated[e][k], violated[e][k + 1]);
                // Both past a limit, of different joints (OUT_OF_REACH has every bit).
                if here & next != 0 || here == 0 || next == 0 {
                    continue;
                }
                let (lo, hi) = (delta_k[k], delta_k[k + 1]);
                if let Some((q, w)) = branch.window((lo, here), (hi, next), elbow)
                    && windows[2 * b + e].is_none_or(|seed: BranchSeed| w < seed.w)
                {
                    windows[2 * b + e] = Some(BranchSeed {
                        q: branch.configuration(q),
                        w,
                        near_minimum: false,
                    });
                    best_so_far = best_so_far.min(w);
                }
            }
        }
    }
    SeedSet { best: out, windows }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ik::{IkMethod, IkOptions};

    /// The paper's structure with unequal links, offsets and the plane flipped: the general
    /// paths of the seeds and of the closed-form step.
    fn unequal_arm() -> Robot {
        let mut d = Robot::paper_arm().description().clone();
        d.joints[1].alpha_rad = -std::f64::consts::FRAC_PI_2;
        d.joints[2].a_m = 0.35;
        d.joints[3].a_m = 0.25;
        d.joints[2].theta_offset_rad = 0.2;
        d.joints[3].theta_offset_rad = -0.3;
        d.tool.a_m = 0.15;
        d.home_rad = None;
        Robot::from_description(d).expect("valid variant")
    }

    #[test]
    fn augmented_ik_solves_every_reachable_target_of_an_unequal_arm() {
        let robot = unequal_arm();
        assert!(robot.planar_exact().is_some());
        let options = IkOptions::new(IkMethod::Augmented);
        let mut next = crate::test_rng::uniform(11u64);
        for _ in 0..500 {
            let mut q = JointVector::zeros();
            for i in 0..4 {
                q[i] = robot.min()[i] + (robot.max()[i] - robot.min()[i]) * next();
            }
            let target = robot.fk(&q);
            let s = robot.solve_ik(&target, &options).expect("finite");
            assert!(s.converged, "{target:?}: {s:?}");
            assert!((robot.fk(&s.q) - target).norm() < 1e-6);
            assert!(robot.within_limits(&s.q));
            // No worse than where the target came from, give or take the 2 % of the seeds.
            assert!(s.w <= objective::w(&robot, &q) * 1.02, "{target:?}: {s:?}");
        }
    }

    /// Targets whose best solution sits in a narrow window of ε between two joints' limits,
    /// which the coarse samples stepped over or only touched at one edge: the augmented IK
    /// found a solution up to 2.75 times worse in W than dense sampling.
    #[test]
    fn augmented_ik_finds_the_narrow_windows_between_limits() {
        let robot = Robot::paper_arm();
        let dense = IkOptions {
            samples_per_branch: 3600,
            ..IkOptions::new(IkMethod::Sampling)
        };
        let augmented = IkOptions::new(IkMethod::Augmented);
        for t in [
            [
                -0.246_384_649_260_253_66,
                0.018_741_253_036_427_895,
                0.145_793_412_840_987_1,
            ],
            [
                -0.175_315_242_220_552_8,
                0.057_613_062_472_845_984,
                0.511_232_925_644_954_2,
            ],
            [
                -0.178_849_014_198_393_22,
                0.094_245_809_353_233_37,
                0.603_336_784_288_178_8,
            ],
            [
                -0.346_214_040_429_456_36,
                -0.011_038_285_552_030_024,
                0.104_688_158_705_294_87,
            ],
        ] {
            let target = Vec3::new(t[0], t[1], t[2]);
            let best = robot.solve_ik(&target, &dense).expect("finite");
            let s = robot.solve_ik(&target, &augmented).expect("finite");
            assert!(s.converged && robot.within_limits(&s.q), "{t:?}: {s:?}");
            assert!(s.w <= best.w * 1.02, "{t:?}: W {} against {}", s.w, best.w);
        }
    }

    #[test]
    fn fast_atan2_is_within_2e_5_rad() {
        let mut worst: f64 = 0.0;
        for i in 0..2000 {
            let a = -PI + TAU * i as f64 / 2000.0;
            for r in [1e-3, 1.0, 250.0] {
                let (y, x) = (r * a.sin(), r * a.cos());
                let d = (fast_atan2(y, x) - y.atan2(x) + PI).rem_euclid(TAU) - PI;
                worst = worst.max(d.abs());
            }
        }
        assert!(worst < 2e-5, "worst error {worst}");
        assert_eq!(fast_atan2(0.0, 0.0), 0.0);
    }
}
