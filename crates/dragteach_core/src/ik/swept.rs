//! The closed-form full-pose IK of a 7-joint arm whose first three axes meet in a point (a
//! spherical shoulder, S) and whose fifth and sixth axes meet in another (W), with the
//! seventh joint's angle as the redundancy parameter: the Franka Panda's structure. It is
//! the paper's method carried over: there the geometric IK samples the redundancy
//! parameter ε and keeps the configuration of least W; here q7 is swept.
//!
//! For one q7 the rest is closed form, every step a rotation about one joint's axis:
//! - the target and q7 give the frame after joint 6, so W (fixed in it) in the base frame;
//! - `|W − S|` depends on q4 alone (S is fixed in the frame after joint 3, W in the frame
//!   after joint 4): up to two q4;
//! - the direction from S to W, seen from the frame after joint 6, fixes q5 and q6: a
//!   vector turned about two axes onto another, up to two answers;
//! - the shoulder's rotation is then known, and its third axis, turned about the first two,
//!   gives q1 and q2 the same way; q3 is what is left.
//!
//! So each q7 gives up to eight configurations (two q4, two wrists, two shoulders). The
//! solver takes q7 at [`SAMPLES`] points over its range and keeps each branch's best sample
//! within the limits. For each branch whose best is within [`CANDIDATE_MARGIN`] of the best
//! of all, the parabola through its best sample and the samples either side predicts the
//! least of its valley. Where a neighbour is off the branch or above the bound, the valley
//! may be narrower than the samples' spacing (near the shoulder's singularity, q1 and q3
//! turn fast while q7 hardly moves): the exact values half a spacing away predict it
//! instead. The most promising is taken down to the minimum of W along its branch (a
//! one-dimensional search on q7 with the branch's choices held: the least of the cubic
//! through the four lowest points so far, until W's slope along q7 is below 2.5e-4). Where W
//! still falls at the branch's end (q7 turns back there), the search goes on in the partner
//! branch, which meets it there. The answer is the minimum of W over the whole self-motion,
//! every branch compared, to the sampling's resolution. It is detected on the chain (the
//! axes meet to rounding), not on the arm's name.
//!
//! What keeps it fast:
//! - what depends on q7 alone is worked out once per sample when the robot is built, and
//!   what depends on the target alone once per target;
//! - the samples are taken coarse to fine, and a configuration whose W would be above the
//!   margin over the best so far, whatever its joints not yet worked out (each of W's terms
//!   is at least 1), is dropped there;
//! - the sweep ranks with the seeds' `atan2` ([`crate::trig::fast_atan2`], good to 2e-5
//!   rad) and only the refinement uses the exact one;
//! - an angle is carried as a point on its ray, as the sides that give it come: its range
//!   is tested without a square root, and its cosine and sine are worked out only where
//!   the configuration is still below the bound.
//!
//! What it can miss: a stretch of the self-motion within the limits over which q7 changes
//! by less than the samples' spacing (where q7 turns back along the self-motion, or where
//! the limits cut it short) is not seen unless a sample falls in it. The caller takes an
//! answer whose W still falls along the self-motion (a branch's least where q7 turns back)
//! on down with the augmented Newton steps.

use std::cell::Cell;

use nalgebra::{Matrix3, Vector3};

use crate::kinematics::times_rot_z;
use crate::objective::JointTerm;
use crate::robot::{JointVector, Robot, Transform};
use crate::trig::{atan2, fast_atan2, sin_cos};

type V3 = Vector3<f64>;

type M3 = Matrix3<f64>;

/// q7 is taken at this many points, evenly over its range, before the best is refined.
pub const SAMPLES: usize = 48;

/// A branch whose best sample is within this factor of the best of all is looked at again
/// (its valley may be narrower than the samples' spacing).
pub const CANDIDATE_MARGIN: f64 = 1.05;

/// The samples' order: every eighth first, then those halfway between, and so on.
const SAMPLE_ORDER: [usize; SAMPLES] = {
    let mut order = [0; SAMPLES];
    let mut filled = 0;
    let mut stride = SAMPLES / 2;
    let mut seen = [false; SAMPLES];
    while stride > 0 {
        let mut k = stride / 2;
        while k < SAMPLES {
            if !seen[k] {
                seen[k] = true;
                order[filled] = k;
                filled += 1;
            }
            k += stride;
        }
        stride /= 2;
    }
    let mut k = 0;
    while k < SAMPLES {
        if !seen[k] {
            order[filled] = k;
            filled += 1;
        }
        k += 1;
    }
    order
};

/// How close (metres) the axes must meet for the structure to hold: to rounding.
const MEET_TOL_M: f64 = 1e-9;

/// Axes closer to parallel than this (the sine of their angle) do not fix a point.
const PARALLEL_SIN: f64 = 1e-6;

/// The branch choices of one configuration: the sign of q4's root, of the wrist's and of
/// the shoulder's.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Branch {
    elbow: bool,
    wrist: bool,
    shoulder: bool,
}

impl Branch {
    /// Its place among the eight, 0..8.
    fn index(self) -> usize {
        usize::from(self.elbow) | usize::from(self.wrist) << 1 | usize::from(self.shoulder) << 2
    }

    fn of_index(k: usize) -> Self {
        Branch {
            elbow: k & 1 != 0,
            wrist: k & 2 != 0,
            shoulder: k & 4 != 0,
        }
    }

    #[cfg(test)]
    fn all() -> [Branch; 8] {
        std::array::from_fn(Branch::of_index)
    }
}

/// The arm's fixed geometry, as the closed form needs it. Each link `(R, t)` maps the
/// frame after the joint before it to the frame of its joint (before the joint turns): a
/// point x of the joint's frame is `R x + t` in the one before.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct SweptArm {
    rotations: [M3; 7],
    translations: [V3; 7],
    tool_rotation: M3,
    tool_translation: V3,
    /// S in the base frame.
    shoulder: V3,
    /// W in the frame after joint 4 (W is on axis 5, so joint 5 does not move it).
    wrist_in_4: V3,
    /// W in the frame after joint 6: on its axis, `(0, 0, w6)`.
    wrist_in_6: V3,
    /// The joints' ranges.
    ranges: [Range; 7],
    /// q4 from `|W − S|²` (see [`Elbow`]).
    elbow: Elbow,
    /// The wrist's turn (axes 5 and 6) and the shoulder's (axes 1 and 2).
    wrist_axes: AxisPair,
    shoulder_axes: AxisPair,
    /// Rows 0 and 2 of joint 4's link rotation.
    rows_of_4: [V3; 2],
    /// S from joint 4's frame before it turns: `R4ᵀ(s3 − t4)` (Elbow's `c`).
    shoulder_in_4: V3,
    /// The samples of q7, each with what depends on q7 alone.
    samples: Box<[Seventh]>,
}

/// What depends on q7 alone: W's term, and the frame after joint 6 in the flange's,
/// `m = Rz(q7)ᵀ R7ᵀ`, with W in the flange's frame taken from the flange: `d = m (w6 − t7)`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Seventh {
    q7: f64,
    term: f64,
    m: M3,
    d: V3,
}

/// `|W − S|² = |t4 + R4 Rz(q4) w4 − s3|²`, so `c·Rz(q4) w4 = k` with `c = R4ᵀ(s3 − t4)`:
/// `ρ cos(q4 − middle) = k0 − ½|W − S|²`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Elbow {
    k0: f64,
    rho: f64,
    middle_cos: f64,
    middle_sin: f64,
}

impl Elbow {
    fn of(c: &V3, w: &V3) -> Self {
        let (a, b) = (c.x * w.x + c.y * w.y, c.y * w.x - c.x * w.y);
        let rho = (a * a + b * b).sqrt();
        Self {
            k0: 0.5 * (w.norm_squared() + c.norm_squared()) - c.z * w.z,
            rho,
            middle_cos: a / rho,
            middle_sin: b / rho,
        }
    }
}

/// Where the z axis (through the origin) meets the line `t + u d` (d a unit vector): the
/// height on z, or None where they are parallel or miss each other by more than
/// [`MEET_TOL_M`].
fn meet_z(t: &V3, d: &V3) -> Option<f64> {
    let e = V3::z();
    let c = e.dot(d);
    if (1.0 - c * c).max(0.0).sqrt() < PARALLEL_SIN {
        return None;
    }
    let (et, dt) = (e.dot(t), d.dot(t));
    let s = (et - c * dt) / (1.0 - c * c);
    let u = s * c - dt;
    let gap = (e * s - t - d * u).norm();
    (gap <= MEET_TOL_M).then_some(s)
}

/// A point given in the frame before a link, in the frame of the link's joint: `Rᵀ(x − t)`.
fn into_link(r: &M3, t: &V3, x: &V3) -> V3 {
    r.transpose() * (x - t)
}

/// Whether `x` is on the z axis (to [`MEET_TOL_M`]).
fn on_z(x: &V3) -> bool {
    x.x.hypot(x.y) <= MEET_TOL_M
}

/// The two-axis turn of one vector onto another: the angles `(θ1, θ2)` with
/// `Rz(θ1)ᵀ a = R Rz(θ2) b`, `a` turned about z onto the same vector as `b` turned about its
/// own z and then by `R` (the second axis is `n = R e_z`). The vector they meet on is
/// `x = α e_z + β n ± γ (e_z × n)`: up to two answers, the sign of γ picks one.
struct TwoAxes {
    a: V3,
    rb: V3,
    n: V3,
    alpha: f64,
    beta: f64,
    gamma: f64,
}

/// The fixed part of a [`TwoAxes`] turn: `R`, its second axis `n = R e_z`, and
/// `1 / sin²` of the angle between the axes.
#[derive(Debug, Clone, Copy, PartialEq)]
struct AxisPair {
    r: M3,
    n: V3,
    inverse_sin_sq: f64,
}

impl AxisPair {
    /// None where the axes are parallel.
    fn of(r: &M3) -> Option<Self> {
        let n: V3 = r.column(2).into_owned();
        let sin_sq = 1.0 - n.z * n.z;
        (sin_sq >= PARALLEL_SIN * PARALLEL_SIN).then(|| Self {
            r: *r,
            n,
            inverse_sin_sq: sin_sq.recip(),
        })
    }
}

impl TwoAxes {
    fn new(a: &V3, b: &V3, axes: &AxisPair) -> Option<Self> {
        let (n, k) = (axes.n, axes.inverse_sin_sq);
        let c = n.z;
        // x·e_z = a_z, x·n = b_z (n = R e_z), |x| = |a| = |b|.
        let alpha = (a.z - c * b.z) * k;
        let beta = (b.z - c * a.z) * k;
        let length_sq = 0.5 * (a.norm_squared() + b.norm_squared());
        let mut gamma_sq = (length_sq - alpha * alpha - beta * beta - 2.0 * alpha * beta * c) * k;
        if gamma_sq < 0.0 {
            // Rounding at the edge of the cones' meeting; past it, no answer.
            if gamma_sq < -1e-12 * length_sq.max(1e-30) {
                return None;
            }
            gamma_sq = 0.0;
        }
        Some(Self {
            a: *a,
            rb: axes.r * b,
            n,
            alpha,
            beta,
            gamma: gamma_sq.sqrt(),
        })
    }

    /// The answer on one side, each angle with its cosine and sine.
    fn angles(&self, positive: bool) -> (Angle, Angle) {
        let (a, n) = (&self.a, &self.n);
        let gamma = if positive { self.gamma } else { -self.gamma };
        // e_z × n = (−n_y, n_x, 0).
        let x = V3::new(
            self.beta * n.x - gamma * n.y,
            self.beta * n.y + gamma * n.x,
            self.alpha + self.beta * n.z,
        );
        // Rz(−θ1) a = x: θ1 is the angle from x to a about z.
        let theta1 = Angle::of(x.x * a.y - x.y * a.x, x.x * a.x + x.y * a.y);
        // Rot(n, θ2) (R b) = x.
        let rb = &self.rb;
        let along = rb.dot(n);
        let theta2 = Angle::of(n.dot(&rb.cross(&x)), rb.dot(&x) - along * x.dot(n));
        (theta1, theta2)
    }
}

/// An angle by a point on its ray, `(x, y) = h (cos, sin)` for some `h > 0`, as the sides
/// that give it come: the angle itself (an `atan2`) and the cosine and sine (a square root)
/// are worked out only for a configuration within the limits and the bound.
#[derive(Debug, Clone, Copy)]
struct Angle {
    x: f64,
    y: f64,
}

impl Angle {
    /// The angle `atan2(y, x)`.
    #[inline]
    fn of(y: f64, x: f64) -> Self {
        Self { x, y }
    }

    /// The cosine and the sine.
    #[inline]
    fn unit(&self) -> (f64, f64) {
        let h_sq = self.x * self.x + self.y * self.y;
        if h_sq > 0.0 {
            let inverse = h_sq.sqrt().recip();
            (self.x * inverse, self.y * inverse)
        } else {
            (1.0, 0.0)
        }
    }
}

/// A joint's range as a test on an angle's cosine and sine: θ is within `[lo, hi]` (up to
/// whole turns) where `cos(θ − middle) ≥ cos(half the range)`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Range {
    lo: f64,
    hi: f64,
    middle_cos: f64,
    middle_sin: f64,
    middle: f64,
    half: f64,
    /// The cosine of half the range, less a rounding margin (below −1 for a whole turn).
    half_cos_tol: f64,
    /// W's term of the joint.
    term: JointTerm,
}

impl Range {
    fn of(robot: &Robot, joint: usize) -> Self {
        let (lo, hi) = (robot.min()[joint], robot.max()[joint]);
        let (middle_sin, middle_cos) = (0.5 * (lo + hi)).sin_cos();
        let half = 0.5 * (hi - lo);
        Self {
            lo,
            hi,
            middle_cos,
            middle_sin,
            middle: 0.5 * (lo + hi),
            half,
            // A range of a whole turn or more holds every angle.
            half_cos_tol: if half >= std::f64::consts::PI {
                -2.0
            } else {
                half.cos() - 1e-12
            },
            term: JointTerm::new(robot, joint),
        }
    }

    /// Whether the angle is within the range, up to whole turns (a quick test, to rounding
    /// at the ends: [`Range::angle`] decides there).
    #[inline]
    fn holds(&self, a: &Angle) -> bool {
        // h cos(θ − middle) ≥ h cos(half), squared where the signs allow.
        let along = a.x * self.middle_cos + a.y * self.middle_sin;
        let bound_sq = self.half_cos_tol * self.half_cos_tol * (a.x * a.x + a.y * a.y);
        if self.half_cos_tol >= 0.0 {
            along >= 0.0 && along * along >= bound_sq
        } else {
            along >= 0.0 || along * along <= bound_sq
        }
    }

    /// The angle `atan2(y, x)` moved by whole turns into the range, where that puts it
    /// there: the middle plus the angle from the middle, exact or to 2e-5 rad
    /// ([`fast_atan2`]) where the sweep only ranks configurations.
    #[inline(always)]
    fn angle<const EXACT: bool>(&self, y: f64, x: f64) -> Option<f64> {
        let (c, s) = (
            x * self.middle_cos + y * self.middle_sin,
            y * self.middle_cos - x * self.middle_sin,
        );
        let from_middle = if EXACT { atan2(s, c) } else { fast_atan2(s, c) };
        (from_middle.abs() <= self.half + 1e-12)
            .then(|| (self.middle + from_middle).clamp(self.lo, self.hi))
    }

    /// [`Range::angle`] of an angle by its cosine and sine.
    #[inline(always)]
    fn of_angle<const EXACT: bool>(&self, a: &Angle) -> Option<f64> {
        self.angle::<EXACT>(a.y, a.x)
    }
}

/// The frame after joint 7 for a target tool pose, and what the closed form takes from it:
/// `S` seen from the flange in its frame, `e = Rᵀ(p − S)`, and `f = R1ᵀ R`.
#[derive(Debug, Clone, Copy)]
struct Flange {
    e: V3,
    f: M3,
}

/// `Rz(θ)ᵀ v`, θ by its cosine and sine; as rows, `vᵀ Rz(θ)`.
#[inline]
fn rot_z_transpose_times(v: &V3, c: f64, s: f64) -> V3 {
    V3::new(v.x * c + v.y * s, v.y * c - v.x * s, v.z)
}

impl SweptArm {
    /// The structure, where the robot has it: seven revolute joints, the first three axes
    /// meeting in one point and the fifth and sixth in another, and the distance between
    /// them changed by joint 4.
    pub(crate) fn detect(robot: &Robot) -> Option<Self> {
        if robot.dof() != 7 || (0..7).any(|i| robot.is_prismatic(i)) {
            return None;
        }
        let links = robot.links();
        let rotations: [M3; 7] = std::array::from_fn(|i| links[i].rotation);
        let translations: [V3; 7] = std::array::from_fn(|i| links[i].translation);
        let axis = |i: usize| -> V3 { rotations[i].column(2).into_owned() };
        // S: on axis 1 (the z axis of the frame after joint 1) and axis 2, then axis 3.
        let s1 = meet_z(&translations[1], &axis(1))?;
        let s_in_2 = into_link(&rotations[1], &translations[1], &V3::new(0.0, 0.0, s1));
        if !on_z(&s_in_2) {
            return None;
        }
        meet_z(&translations[2], &axis(2))?;
        let s_in_3 = into_link(&rotations[2], &translations[2], &s_in_2);
        if !on_z(&s_in_3) {
            return None;
        }
        let shoulder = translations[0] + rotations[0] * V3::new(0.0, 0.0, s1);
        let shoulder_in_3 = V3::new(0.0, 0.0, s_in_3.z);
        // W: on axis 5 and axis 6.
        let w5 = meet_z(&translations[5], &axis(5))?;
        let w_in_6 = into_link(&rotations[5], &translations[5], &V3::new(0.0, 0.0, w5));
        if !on_z(&w_in_6) {
            return None;
        }
        let wrist_in_4 = translations[4] + rotations[4] * V3::new(0.0, 0.0, w5);
        let wrist_in_6 = V3::new(0.0, 0.0, w_in_6.z);
        let shoulder_in_4 = rotations[3].transpose() * (shoulder_in_3 - translations[3]);
        let ranges: [Range; 7] = std::array::from_fn(|i| Range::of(robot, i));
        let step = (ranges[6].hi - ranges[6].lo) / SAMPLES as f64;
        let samples = (0..SAMPLES)
            .map(|k| {
                let q7 = ranges[6].lo + (k as f64 + 0.5) * step;
                Self::seventh_of(&rotations[6], &translations[6], &wrist_in_6, &ranges[6], q7)
            })
            .collect();
        let arm = Self {
            rotations,
            translations,
            tool_rotation: robot.tool_link().rotation,
            tool_translation: robot.tool_link().translation,
            shoulder,
            wrist_in_4,
            wrist_in_6,
            ranges,
            elbow: Elbow::of(&shoulder_in_4, &wrist_in_4),
            wrist_axes: AxisPair::of(&rotations[5])?,
            shoulder_axes: AxisPair::of(&rotations[1])?,
            shoulder_in_4,
            rows_of_4: [0, 2].map(|j| rotations[3].row(j).transpose()),
            samples,
        };
        // Joint 4 must change |W − S|.
        (arm.elbow.rho > 1e-6).then_some(arm)
    }

    fn flange(&self, target: &Transform) -> Flange {
        let rotation = target.rotation.matrix() * self.tool_rotation.transpose();
        let position = target.translation.vector - rotation * self.tool_translation;
        Flange {
            e: rotation.transpose() * (position - self.shoulder),
            f: self.rotations[0].transpose() * rotation,
        }
    }

    fn seventh_of(r7: &M3, t7: &V3, wrist_in_6: &V3, range: &Range, q7: f64) -> Seventh {
        let (s, c) = sin_cos(q7);
        // Rz(q7)ᵀ R7ᵀ = (R7 Rz(q7))ᵀ.
        let m = times_rot_z(r7, c, s).transpose();
        Seventh {
            q7,
            term: range.term.value(q7),
            m,
            d: m * (wrist_in_6 - t7),
        }
    }

    fn seventh(&self, q7: f64) -> Seventh {
        Self::seventh_of(
            &self.rotations[6],
            &self.translations[6],
            &self.wrist_in_6,
            &self.ranges[6],
            q7,
        )
    }

    /// Every configuration at one q7 within the limits (each angle moved by whole turns
    /// into its range where that puts it there) whose W is below `bound`, or only one
    /// branch's: `visit(branch, q, W)`, which gives the bound from then on. A branch whose q4
    /// or wrist is already past a limit, or whose W would be above the bound whatever its
    /// shoulder, is not worked out further.
    fn each<const EXACT: bool>(
        &self,
        flange: &Flange,
        seventh: &Seventh,
        only: Option<Branch>,
        mut bound: f64,
        mut visit: impl FnMut(Branch, &JointVector, f64) -> f64,
    ) {
        let (r, ranges) = (&self.rotations, &self.ranges);
        let picks = |chosen: Option<bool>| -> &'static [bool] {
            match chosen {
                None => &[false, true],
                Some(false) => &[false],
                Some(true) => &[true],
            }
        };
        // Each joint's term is at least 1 (its value at the middle of the range).
        let w7 = seventh.term;
        if w7 + 6.0 >= bound {
            return;
        }
        // W − S in the flange's frame; q4 = middle ± spread.
        let g = flange.e + seventh.d;
        let e = &self.elbow;
        let cosine = (e.k0 - 0.5 * g.norm_squared()) / e.rho;
        // (A NaN fails too.)
        if cosine.is_nan() || cosine.abs() > 1.0 {
            return;
        }
        let (cm, sm) = (e.middle_cos, e.middle_sin);
        let ss = (1.0 - cosine * cosine).max(0.0).sqrt();
        // S → W in the frame after joint 6.
        let b6 = seventh.m.tr_mul(&g);
        let b2: V3 = r[2].column(2).into_owned();
        // R1ᵀ times the frame after joint 6, once a shoulder is reached.
        let mut after_6: Option<M3> = None;
        let mut q = JointVector::zeros();
        q[6] = seventh.q7;
        for &elbow in picks(only.map(|b| b.elbow)) {
            let sign = if elbow { 1.0 } else { -1.0 };
            // cos and sin of middle ± spread.
            // (A unit vector: x and y are the cosine and sine.)
            let t4 = Angle {
                x: cm * cosine - sign * sm * ss,
                y: sm * cosine + sign * cm * ss,
            };
            let Some(q4) = ranges[3].of_angle::<EXACT>(&t4) else {
                continue;
            };
            q[3] = q4;
            let w4 = w7 + ranges[3].term.value(q4);
            if w4 + 5.0 >= bound {
                continue;
            }
            // The direction S → W in the frame of joint 5: Rz(q4)ᵀ R4ᵀ (W − S) in joint 4's
            // frame is w4 − Rz(q4)ᵀ c.
            let a5 = r[4].tr_mul(
                &(self.wrist_in_4 - rot_z_transpose_times(&self.shoulder_in_4, t4.x, t4.y)),
            );
            let Some(wrist) = TwoAxes::new(&a5, &b6, &self.wrist_axes) else {
                continue;
            };
            // Rows 0 and 2 of R4 Rz(q4) R5, the frame of joint 5 in the frame after joint 3.
            let mut rows_45: Option<[V3; 2]> = None;
            for &wrist_sign in picks(only.map(|b| b.wrist)) {
                let (t5, t6) = wrist.angles(wrist_sign);
                if !(ranges[4].holds(&t5) && ranges[5].holds(&t6)) {
                    continue;
                }
                let (Some(q5), Some(q6)) = (
                    ranges[4].of_angle::<EXACT>(&t5),
                    ranges[5].of_angle::<EXACT>(&t6),
                ) else {
                    continue;
                };
                let w6 = w4 + ranges[4].term.value(q5) + ranges[5].term.value(q6);
                if w6 + 3.0 >= bound {
                    continue;
                }
                q[4] = q5;
                q[5] = q6;
                // The shoulder's rotation R3 (the frame after joint 3) = R6 Bᵀ, with B the
                // frame after joint 6 in the frame after joint 3: R1ᵀ R3's columns 0 and 2
                // are R1ᵀ R6 times B's rows 0 and 2.
                let [row_x, row_z] = *rows_45.get_or_insert_with(|| {
                    let row = |v: &V3| r[4].tr_mul(&rot_z_transpose_times(v, t4.x, t4.y));
                    [row(&self.rows_of_4[0]), row(&self.rows_of_4[1])]
                });
                let g6 = *after_6.get_or_insert_with(|| flange.f * seventh.m);
                let ((c5, s5), (c6, s6)) = (t5.unit(), t6.unit());
                let column = |row: &V3| {
                    g6 * rot_z_transpose_times(
                        &r[5].tr_mul(&rot_z_transpose_times(row, c5, s5)),
                        c6,
                        s6,
                    )
                };
                let (x_axis, z_axis) = (column(&row_x), column(&row_z));
                // q1, q2 from the third axis, q3 from the first.
                let Some(shoulder) = TwoAxes::new(&z_axis, &b2, &self.shoulder_axes) else {
                    continue;
                };
                for &shoulder_sign in picks(only.map(|b| b.shoulder)) {
                    let (t1, t2) = shoulder.angles(shoulder_sign);
                    if !(ranges[0].holds(&t1) && ranges[1].holds(&t2)) {
                        continue;
                    }
                    let (Some(q1), Some(q2)) = (
                        ranges[0].of_angle::<EXACT>(&t1),
                        ranges[1].of_angle::<EXACT>(&t2),
                    ) else {
                        continue;
                    };
                    let w2 = w6 + ranges[0].term.value(q1) + ranges[1].term.value(q2);
                    if w2 + 1.0 >= bound {
                        continue;
                    }
                    // Rz(q3)'s first column: R3ᵀ Rz(q2)ᵀ R2ᵀ Rz(q1)ᵀ (R1ᵀ R3 e_x).
                    let ((c1, s1), (c2, s2)) = (t1.unit(), t2.unit());
                    let x = r[2].tr_mul(&rot_z_transpose_times(
                        &r[1].tr_mul(&rot_z_transpose_times(&x_axis, c1, s1)),
                        c2,
                        s2,
                    ));
                    let Some(q3) = ranges[2].angle::<EXACT>(x.y, x.x) else {
                        continue;
                    };
                    q[0] = q1;
                    q[1] = q2;
                    q[2] = q3;
                    let total = w2 + ranges[2].term.value(q3);
                    if total < bound && q.iter().all(|v| v.is_finite()) {
                        let branch = Branch {
                            elbow,
                            wrist: wrist_sign,
                            shoulder: shoulder_sign,
                        };
                        bound = visit(branch, &q, total);
                    }
                }
            }
        }
    }

    /// One branch's configuration at q7 within the limits, and its W.
    fn within(&self, flange: &Flange, q7: f64, branch: Branch) -> Option<(JointVector, f64)> {
        let mut found = None;
        self.each::<true>(
            flange,
            &self.seventh(q7),
            Some(branch),
            f64::INFINITY,
            |_, q, w| {
                found = Some((*q, w));
                f64::INFINITY
            },
        );
        found
    }

    /// The configuration of least W over the self-motion of `target` within the limits;
    /// None where no sample of q7 reaches it.
    pub(crate) fn solve(&self, target: &Transform) -> Option<JointVector> {
        let flange = self.flange(target);
        let (lo, hi) = (self.ranges[6].lo, self.ranges[6].hi);
        let step = (hi - lo) / SAMPLES as f64;
        // Each branch's best sample, kept where it is within [`CANDIDATE_MARGIN`] of the
        // best of all. The samples are taken coarse to fine (every eighth, then the fourths
        // between, ...), so that a low W is found early and bounds the rest.
        let mut candidates = [(f64::INFINITY, 0_usize); 8];
        // W of each branch at each sample as the sweep found it (infinite: off the branch,
        // or dropped above the bound).
        let mut table = [[f64::INFINITY; 8]; SAMPLES];
        let mut least = f64::INFINITY;
        for k in SAMPLE_ORDER {
            let seventh = &self.samples[k];
            let bound = CANDIDATE_MARGIN * least;
            self.each::<false>(&flange, seventh, None, bound, |branch, _, w| {
                let slot = &mut candidates[branch.index()];
                if w < slot.0 {
                    *slot = (w, k);
                }
                table[k][branch.index()] = w;
                least = least.min(w);
                CANDIDATE_MARGIN * least
            });
        }
        // Each candidate's valley predicted (by its samples, or where they do not show it,
        // by the exact values half a spacing away); the most promising then taken down to
        // its minimum with the exact angles. The lowest configuration seen on the way is
        // the answer.
        let lowest = Cell::new((f64::INFINITY, None));
        let on = |branch: Branch| {
            let lowest = &lowest;
            move |x: f64| match self.within(&flange, x, branch) {
                Some((q, w)) => {
                    if w < lowest.get().0 {
                        lowest.set((w, Some(q)));
                    }
                    w
                }
                None => f64::INFINITY,
            }
        };
        let h = 0.5 * step;
        let mut chosen: Option<(f64, Branch, Start)> = None;
        for (index, &(w, k)) in candidates.iter().enumerate() {
            if w > CANDIDATE_MARGIN * least {
                continue;
            }
            let branch = Branch::of_index(index);
            let q7 = self.samples[k].q7;
            let near = |j: Option<usize>| {
                j.filter(|j| *j < SAMPLES)
                    .map(|j| (self.samples[j].q7, table[j][index]))
            };
            let (start, predicted) = match (near(k.checked_sub(1)), near(Some(k + 1))) {
                (Some(left), Some(right)) if left.1.is_finite() && right.1.is_finite() => {
                    // The sweep's own neighbours predict the valley.
                    let p = [left, (q7, w), right];
                    let at = vertex(&p).map_or(q7, |(u, _)| u.clamp(left.0, right.0));
                    (Start::At(at), vertex_value(&p))
                }
                _ => {
                    // A neighbour off the branch or above the bound: the exact values half
                    // a spacing away.
                    let p = about(&on(branch), q7, h, lo, hi);
                    (Start::Triple(p), vertex_value(&p))
                }
            };
            if chosen.is_none_or(|(best, _, _)| predicted < best) {
                chosen = Some((predicted, branch, start));
            }
        }
        let (_, branch, start) = chosen?;
        let f = on(branch);
        let p = match start {
            Start::Triple(p) => p,
            Start::At(x) => about(&f, x, START_HALF_WIDTH * step, lo, hi),
        };
        let descent = descend(&f, p, h, lo, hi);
        // W still falling at the branch's end, where q7 turns back: the self-motion goes on
        // in the partner branch (one choice flipped), whose configuration meets this one
        // there. Down that one from the same q7.
        if descent.at_end
            && let Some((here, _)) = self.within(&flange, descent.x, branch)
        {
            let x = descent.x;
            let mut partner: Option<(f64, Branch)> = None;
            for flip in [1, 2, 4] {
                let other = Branch::of_index(branch.index() ^ flip);
                if let Some((q, _)) = self.within(&flange, x, other) {
                    let gap = (q - here).amax();
                    if gap < PARTNER_GAP && partner.is_none_or(|(g, _)| gap < g) {
                        partner = Some((gap, other));
                    }
                }
            }
            if let Some((_, other)) = partner {
                let f = on(other);
                descend(&f, about(&f, x, h, lo, hi), h, lo, hi);
            }
        }
        lowest.get().1
    }
}

/// How near (rad, each joint) the partner branch's configuration must be to this one's at
/// a branch's end to be the one the self-motion goes on in.
const PARTNER_GAP: f64 = 0.05;

/// Where a candidate's search starts: three exact points, or the vertex the sweep's
/// samples predict.
#[derive(Debug, Clone, Copy)]
enum Start {
    Triple(Triple),
    At(f64),
}

/// The half width, in samples' spacings, of the first bracket about a predicted vertex.
const START_HALF_WIDTH: f64 = 0.25;

/// Three points `(x, f(x))`, `x` rising.
type Triple = [(f64, f64); 3];

/// `x` and the points `d` either side of it (within `[lo, hi]`), with their values.
fn about(f: &impl Fn(f64) -> f64, x: f64, d: f64, lo: f64, hi: f64) -> Triple {
    let (a, c) = ((x - d).max(lo), (x + d).min(hi));
    [(a, f(a)), (x, f(x)), (c, f(c))]
}

/// The least value the parabola through three points `(x, f)`, `x` rising, predicts
/// between the outer two: its vertex's where the middle is the lowest and the parabola
/// opens upwards, else the least of the three (infinite ones left out).
fn vertex_value(p: &Triple) -> f64 {
    let [(_, f0), (x1, f1), (_, f2)] = *p;
    let least = [f0, f1, f2].into_iter().fold(f64::INFINITY, f64::min);
    if !(f0.is_finite() && f1.is_finite() && f2.is_finite()) || f1 > f0 || f1 > f2 {
        return least;
    }
    // f = least + c (x − u)² through the three: its least is f1 − c (x1 − u)².
    vertex(p).map_or(least, |(u, c)| (f1 - c * (x1 - u) * (x1 - u)).min(least))
}

/// The minimum of `f` near `x`, from three points about it with their values (`f(x)`
/// finite), until the model's slope of W at the lowest point is below 2.5e-4 per radian of
/// q7; the lowest point evaluated. A point off the branch (past a limit, or past where q7
/// turns back) has an infinite value, which bounds the search on its side. Each step takes
/// the least of the cubic through the four lowest points so far (with three, the vertex of
/// their parabola: [`least_of_model`]) where it falls between the nearest points on either
/// side of the lowest; past one of them, halfway to it; without a model, the wider of
/// those two gaps halved; where the lowest has no point beyond it, the next is a gap's
/// width further. W is smooth along a branch, so from a sample within half a sample's
/// spacing of the minimum this takes four or five evaluations past the first three.
fn descend(f: &impl Fn(f64) -> f64, p: Triple, h: f64, lo: f64, hi: f64) -> Descent {
    const TOL: f64 = 1e-8;
    const SLOPE: f64 = 2.5e-4;
    const EVALUATIONS: usize = 20;
    let mut points = [(0.0, f64::INFINITY); EVALUATIONS + 3];
    points[..3].copy_from_slice(&p);
    let mut count = 3;
    // The four lowest finite points, lowest first.
    let mut model = [(0.0, f64::INFINITY); 4];
    let insert = |model: &mut [(f64, f64); 4], point: (f64, f64)| {
        if point.1 < model[3].1 {
            model[3] = point;
            for k in (0..3).rev() {
                if model[k + 1].1 < model[k].1 {
                    model.swap(k, k + 1);
                }
            }
        }
    };
    for point in p {
        insert(&mut model, point);
    }
    while count < points.len() {
        let b = model[0].0;
        // The nearest points on either side of the lowest.
        let (mut a, mut c) = (None::<f64>, None::<f64>);
        for &(x, _) in &points[..count] {
            if x < b && a.is_none_or(|a| x > a) {
                a = Some(x);
            }
            if x > b && c.is_none_or(|c| x < c) {
                c = Some(x);
            }
        }
        let u = match (a, c) {
            // Nothing beyond the lowest on one side: a step further that way.
            (None, _) if b > lo => (b - c.map_or(h, |c| c - b)).max(lo),
            (_, None) if b < hi => (b + a.map_or(h, |a| b - a)).min(hi),
            (Some(a), Some(c)) => match least_of_model(&model) {
                // The least past the nearest point on one side: halfway to that point.
                Some((u, _)) if u <= a => 0.5 * (a + b),
                Some((u, _)) if u >= c => 0.5 * (b + c),
                Some((u, slope)) => {
                    // W's slope at the lowest, as the model has it, small enough.
                    if slope.abs() < SLOPE {
                        return Descent {
                            x: b,
                            at_end: false,
                        };
                    }
                    u
                }
                _ if b - a > c - b => 0.5 * (a + b),
                _ => 0.5 * (b + c),
            },
            // The lowest at an end of q7's range.
            _ => {
                return Descent {
                    x: b,
                    at_end: false,
                };
            }
        };
        if (u - b).abs() < TOL {
            break;
        }
        let fu = f(u);
        points[count] = (u, fu);
        count += 1;
        if fu.is_finite() {
            insert(&mut model, (u, fu));
        }
    }
    // Where W still falls toward a point off the branch next to the lowest: the branch's
    // end, on that side.
    let b = model[0].0;
    let at_end = points[..count]
        .iter()
        .any(|&(x, fx)| !fx.is_finite() && (x - b).abs() <= END_GAP);
    Descent { x: b, at_end }
}

/// How close (in q7) a point off the branch must be to the lowest for [`descend`] to call
/// it the branch's end.
const END_GAP: f64 = 1e-4;

/// Where [`descend`] ended: the lowest point, and whether it is at the branch's end (W
/// still falling toward it).
#[derive(Debug, Clone, Copy)]
struct Descent {
    x: f64,
    at_end: bool,
}

/// The least of the cubic through the four lowest points (lowest first), where it has one,
/// else the vertex of the parabola through the three lowest, where it opens upwards; with
/// the model's slope at the lowest point.
fn least_of_model(model: &[(f64, f64); 4]) -> Option<(f64, f64)> {
    if !model[2].1.is_finite() {
        return None;
    }
    let b = model[0].0;
    if model[3].1.is_finite() {
        // Divided differences about the lowest (x measured from it).
        let x: [f64; 4] = std::array::from_fn(|k| model[k].0 - b);
        let f: [f64; 4] = std::array::from_fn(|k| model[k].1);
        let d01 = (f[1] - f[0]) / (x[1] - x[0]);
        let d12 = (f[2] - f[1]) / (x[2] - x[1]);
        let d23 = (f[3] - f[2]) / (x[3] - x[2]);
        let d012 = (d12 - d01) / (x[2] - x[0]);
        let d123 = (d23 - d12) / (x[3] - x[1]);
        let d0123 = (d123 - d012) / (x[3] - x[0]);
        // p'(t) = A t² + B t + C, with x0 = 0.
        let a = 3.0 * d0123;
        let bb = 2.0 * d012 - 2.0 * d0123 * (x[1] + x[2]);
        let c = d01 - d012 * x[1] + d0123 * x[1] * x[2];
        let root = if a.abs() * (x[3].abs() + x[1].abs()) < 1e-12 * bb.abs() {
            (bb > 0.0).then(|| -c / bb)
        } else {
            let disc = bb * bb - 4.0 * a * c;
            (disc >= 0.0).then(|| {
                // The root where p'' = 2 A t + B > 0, in the stable form.
                let q = -0.5 * (bb + disc.sqrt().copysign(bb));
                let (r1, r2) = (q / a, c / q);
                if 2.0 * a * r1 + bb > 0.0 { r1 } else { r2 }
            })
        };
        if let Some(t) = root.filter(|t| t.is_finite()) {
            return Some((b + t, c));
        }
    }
    let three = [model[0], model[1], model[2]];
    vertex(&three).map(|(u, curvature)| (u, 2.0 * curvature * (b - u)))
}

/// The vertex of the parabola through three points `(x, f)` (in any order), where it opens
/// upwards.
fn vertex(p: &[(f64, f64); 3]) -> Option<(f64, f64)> {
    let [(x0, f0), (x1, f1), (x2, f2)] = *p;
    let (d10, d12) = (x1 - x0, x1 - x2);
    let (g10, g12) = (f1 - f0, f1 - f2);
    // The second divided difference (any order of the points).
    let den = d10 * g12 - d12 * g10;
    let curvature = (g12 / d12 - g10 / d10) / (x2 - x0);
    // (A NaN curvature fails too.)
    if curvature.is_nan() || curvature <= 0.0 || den == 0.0 {
        return None;
    }
    let u = x1 - 0.5 * (d10 * d10 * g12 - d12 * d12 * g10) / den;
    u.is_finite().then_some((u, curvature))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::random::SplitMix;
    use crate::robot::SHIPPED_ROBOTS;

    fn robot(name: &str) -> Robot {
        let (_, text) = SHIPPED_ROBOTS
            .iter()
            .find(|(n, _)| *n == name)
            .copied()
            .expect("a shipped arm");
        Robot::from_urdf(text, None, None).expect("it loads")
    }

    #[test]
    fn the_search_finds_a_minimum_from_a_bracket_or_off_it() {
        // W-like: steeper on one side, minimum at 0.3137.
        let w = |x: f64| 8.0 + 3.0 * (x - 0.3137).powi(2) + 9.0 * (x - 0.3137).powi(3).max(0.0);
        for start in [0.25, 0.3137, 0.36, 0.45] {
            let h = 0.06;
            let p = [
                (start - h, w(start - h)),
                (start, w(start)),
                (start + h, w(start + h)),
            ];
            let found = descend(&w, p, h, -2.9, 2.9);
            assert!((found.x - 0.3137).abs() < 1e-4, "from {start}: {}", found.x);
            assert!(!found.at_end);
        }
        // The branch ends at 0.2 (off it: infinite), the minimum just inside it.
        let cut = |x: f64| {
            if x < 0.2 {
                f64::INFINITY
            } else {
                w(x) + 2.0 * (x - 0.2).recip().min(1e3) * 1e-4
            }
        };
        let p = [(0.16, cut(0.16)), (0.22, cut(0.22)), (0.28, cut(0.28))];
        let found = descend(&cut, p, 0.06, -2.9, 2.9);
        let slope = (cut(found.x + 1e-6) - cut(found.x - 1e-6)) / 2e-6;
        assert!(found.x > 0.2 && slope.abs() < 1e-3, "{} {slope}", found.x);
        // W still falling where the branch ends at 0.5: the end is reported.
        let falling = |x: f64| if x > 0.5 { f64::INFINITY } else { 9.0 - x };
        let p = [
            (0.38, falling(0.38)),
            (0.44, falling(0.44)),
            (0.5 - 1e-9, falling(0.5 - 1e-9)),
        ];
        let found = descend(&falling, p, 0.06, -2.9, 2.9);
        assert!((found.x - 0.5).abs() < END_GAP && found.at_end, "{found:?}");
    }

    #[test]
    fn the_model_s_least_is_a_cubic_s() {
        // p(x) = (x − 0.1)² (x + 2) + 5: least at 0.1, slope 0 there.
        let p = |x: f64| (x - 0.1) * (x - 0.1) * (x + 2.0) + 5.0;
        let xs = [0.12, 0.05, 0.2, -0.1];
        let model: [(f64, f64); 4] = std::array::from_fn(|k| (xs[k], p(xs[k])));
        let (u, slope) = least_of_model(&model).expect("a least");
        assert!((u - 0.1).abs() < 1e-12, "{u}");
        // The slope the model gives at its lowest point, x = 0.12: p'(0.12).
        let exact = 2.0 * 0.02 * 2.12 + 0.02 * 0.02;
        assert!((slope - exact).abs() < 1e-12, "{slope} {exact}");
        // Without a fourth point, the parabola's vertex.
        let three = [(0.0, 1.0), (1.0, 0.0), (2.0, 1.0), (0.0, f64::INFINITY)];
        let (u, _) = least_of_model(&three).expect("a vertex");
        assert!((u - 1.0).abs() < 1e-12);
    }

    #[test]
    fn the_samples_are_each_taken_once() {
        let mut seen = SAMPLE_ORDER;
        seen.sort_unstable();
        assert_eq!(seen, std::array::from_fn(|k| k));
    }

    #[test]
    fn the_panda_has_the_structure_and_the_other_arms_do_not() {
        assert!(SweptArm::detect(&robot("panda.urdf")).is_some());
        for name in ["ur5e.urdf", "schunk_6dof.urdf"] {
            assert!(SweptArm::detect(&robot(name)).is_none(), "{name}");
        }
    }

    /// The shipped Panda's URDF with some of its text replaced.
    fn edited_panda(edits: &[(&str, &str)]) -> Robot {
        let (_, text) = SHIPPED_ROBOTS
            .iter()
            .find(|(n, _)| *n == "panda.urdf")
            .copied()
            .expect("the Panda");
        let mut text = text.to_string();
        for (from, to) in edits {
            assert_eq!(text.matches(from).count(), 1, "{from}");
            text = text.replace(from, to);
        }
        Robot::from_urdf(&text, None, None).expect("it loads")
    }

    #[test]
    fn the_structure_is_found_on_the_chain_not_on_the_arm_s_numbers() {
        // Other link lengths and elbow offsets, and another tool: the axes still meet.
        let longer = edited_panda(&[
            (r#"<origin xyz="0 -0.316 0""#, r#"<origin xyz="0 -0.41 0""#),
            (r#"<origin xyz="0.0825 0 0""#, r#"<origin xyz="0.06 0 0""#),
            (
                r#"<origin xyz="-0.0825 0.384 0""#,
                r#"<origin xyz="-0.05 0.45 0""#,
            ),
            (
                r#"<origin xyz="0 0 0.107" rpy="0 0 0"/>"#,
                r#"<origin xyz="0.02 -0.01 0.2" rpy="0.3 -0.2 0.5"/>"#,
            ),
        ]);
        assert!(longer.has_closed_form_pose());
        let mut rng = SplitMix(8);
        for _ in 0..200 {
            let q = rng.configuration(&longer);
            let target = longer.tool_pose(&q);
            let s = longer
                .solve_task_ik(
                    &crate::ik::task::Task::Pose(target),
                    &crate::ik::pose::PoseOptions::default(),
                )
                .expect("valid");
            assert!(s.converged && longer.within_limits(&s.q), "{q:?}");
            let pose = longer.tool_pose(&s.q);
            let dp = (pose.translation.vector - target.translation.vector).norm();
            assert!(dp <= 1e-6, "{dp} m");
        }
        // The sixth axis moved a millimetre off the fifth: no closed form, and the Newton
        // solve still reaches the poses.
        let off = edited_panda(&[(
            r#"<joint name="panda_joint6" type="revolute">
    <origin xyz="0 0 0""#,
            r#"<joint name="panda_joint6" type="revolute">
    <origin xyz="0.001 0 0""#,
        )]);
        assert!(!off.has_closed_form_pose());
        for _ in 0..20 {
            let q = rng.configuration(&off);
            let s = off
                .solve_task_ik(
                    &crate::ik::task::Task::Pose(off.tool_pose(&q)),
                    &crate::ik::pose::PoseOptions::default(),
                )
                .expect("valid");
            assert!(s.converged, "{q:?}");
        }
    }

    #[test]
    fn one_branch_gives_back_the_configuration_whose_pose_it_solves() {
        let robot = robot("panda.urdf");
        let arm = SweptArm::detect(&robot).expect("the structure");
        let mut rng = SplitMix(3);
        for _ in 0..500 {
            let q = rng.configuration(&robot);
            let target = robot.tool_pose(&q);
            let found = Branch::all().into_iter().any(|b| {
                arm.within(&arm.flange(&target), q[6], b)
                    .is_some_and(|(p, _)| (p - q).amax() < 1e-7)
            });
            assert!(found, "no branch gives back {q:?}");
            for b in Branch::all() {
                if let Some((p, _)) = arm.within(&arm.flange(&target), q[6], b) {
                    let pose = robot.tool_pose(&p);
                    let dp = (pose.translation.vector - target.translation.vector).norm();
                    let dr = crate::ik::task::rotation_error(
                        target.rotation.matrix(),
                        pose.rotation.matrix(),
                    )
                    .norm();
                    assert!(dp < 1e-9 && dr < 1e-6, "{b:?}: {dp} m, {dr} rad");
                }
            }
        }
    }
}
