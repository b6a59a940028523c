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
//! within the limits. Each branch whose best is within [`CANDIDATE_MARGIN`] of the best of
//! all is looked at again with the exact angles: the parabola through its sample and the
//! two half a spacing away predicts the least of its valley, which the samples alone miss
//! where the valley is narrow (near the shoulder's singularity, q1 and q3 turn fast while q7
//! hardly moves). The most promising is taken down to the minimum of W along its branch (a
//! one-dimensional search on q7 with the branch's choices held: successive parabolas,
//! Brent's method where they do not bound a minimum). The answer is the minimum of W over
//! the whole self-motion, every branch compared, to the sampling's resolution. It is
//! detected on the chain (the axes meet to rounding), not on the arm's name.
//!
//! What keeps it fast: the samples are taken coarse to fine, and a configuration whose W
//! would be above the margin over the best so far, whatever its joints not yet worked out
//! (each of W's terms is at least 1), is dropped there; the sweep ranks with the seeds'
//! `atan2` ([`crate::trig::fast_atan2`], good to 2e-5 rad) and only the refinement uses
//! the exact one; an angle's cosine and sine are carried from the sides that give it, not
//! from the angle.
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
use crate::trig::{fast_atan2, sin_cos, wrap_into};

type V3 = Vector3<f64>;

type M3 = Matrix3<f64>;

/// q7 is taken at this many points, evenly over its range, before the best is refined.
pub const SAMPLES: usize = 48;

/// A branch whose best sample is within this factor of the best of all is looked at again
/// (its valley may be narrower than the samples' spacing).
pub const CANDIDATE_MARGIN: f64 = 1.1;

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
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct SweptArm {
    rotations: [M3; 7],
    translations: [V3; 7],
    tool_rotation: M3,
    tool_translation: V3,
    /// S in the base frame.
    shoulder: V3,
    /// S in the frame after joint 3: on its axis, `(0, 0, s3)`.
    shoulder_in_3: V3,
    /// W in the frame after joint 4 (W is on axis 5, so joint 5 does not move it).
    wrist_in_4: V3,
    /// W in the frame after joint 6: on its axis, `(0, 0, w6)`.
    wrist_in_6: V3,
    /// The joints' ranges.
    ranges: [Range; 7],
    /// q4 from `|W − S|²` (see [`Elbow`]).
    elbow: Elbow,
}

/// `|W − S|² = |t4 + R4 Rz(q4) w4 − s3|²`, so `c·Rz(q4) w4 = k` with `c = R4ᵀ(s3 − t4)`:
/// `ρ cos(q4 − middle) = k0 − ½|W − S|²`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Elbow {
    k0: f64,
    rho: f64,
    middle: f64,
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
            middle: b.atan2(a),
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

impl TwoAxes {
    fn new(a: &V3, b: &V3, r: &M3) -> Option<Self> {
        let n: V3 = r.column(2).into_owned();
        let c = n.z;
        let sin_sq = 1.0 - c * c;
        if sin_sq < PARALLEL_SIN * PARALLEL_SIN {
            return None;
        }
        // x·e_z = a_z, x·n = b_z (n = R e_z), |x| = |a| = |b|.
        let alpha = (a.z - c * b.z) / sin_sq;
        let beta = (b.z - c * a.z) / sin_sq;
        let length_sq = 0.5 * (a.norm_squared() + b.norm_squared());
        let mut gamma_sq =
            (length_sq - alpha * alpha - beta * beta - 2.0 * alpha * beta * c) / sin_sq;
        if gamma_sq < 0.0 {
            // Rounding at the edge of the cones' meeting; past it, no answer.
            if gamma_sq < -1e-12 * length_sq.max(1e-30) {
                return None;
            }
            gamma_sq = 0.0;
        }
        Some(Self {
            a: *a,
            rb: r * b,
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

/// An angle by its cosine and sine, taken from the sides that give it: the angle itself
/// (an `atan2`) is worked out only for a configuration within the limits.
#[derive(Debug, Clone, Copy)]
struct Angle {
    cos: f64,
    sin: f64,
}

impl Angle {
    /// The angle `atan2(y, x)`.
    #[inline]
    fn of(y: f64, x: f64) -> Self {
        let h = (x * x + y * y).sqrt();
        if h > 0.0 {
            Self {
                cos: x / h,
                sin: y / h,
            }
        } else {
            Self { cos: 1.0, sin: 0.0 }
        }
    }

    /// The angle: exact, or to 2e-5 rad ([`fast_atan2`]) where the sweep only ranks
    /// configurations.
    #[inline]
    fn value(&self, exact: bool) -> f64 {
        if exact {
            self.sin.atan2(self.cos)
        } else {
            fast_atan2(self.sin, self.cos)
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
    half_cos: f64,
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
            // A range of a whole turn or more holds every angle.
            half_cos: if half >= std::f64::consts::PI {
                -2.0
            } else {
                half.cos()
            },
            term: JointTerm::new(robot, joint),
        }
    }

    /// Whether the angle is within the range, up to whole turns (to rounding at the ends;
    /// [`into_range`] decides there).
    #[inline]
    fn holds(&self, a: &Angle) -> bool {
        a.cos * self.middle_cos + a.sin * self.middle_sin >= self.half_cos - 1e-12
    }
}

/// `x` moved by whole turns into `[lo, hi]`, where that puts it there.
#[inline]
fn into_range(x: f64, lo: f64, hi: f64) -> Option<f64> {
    let v = wrap_into(x, lo);
    (v <= hi).then_some(v)
}

/// The frame after joint 7 for a target tool pose.
#[derive(Debug, Clone, Copy)]
struct Flange {
    rotation: M3,
    position: V3,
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
        let arm = Self {
            rotations,
            translations,
            tool_rotation: robot.tool_link().rotation,
            tool_translation: robot.tool_link().translation,
            shoulder,
            shoulder_in_3,
            wrist_in_4,
            wrist_in_6: V3::new(0.0, 0.0, w_in_6.z),
            ranges: std::array::from_fn(|i| Range::of(robot, i)),
            elbow: Elbow::of(
                &(rotations[3].transpose() * (shoulder_in_3 - translations[3])),
                &wrist_in_4,
            ),
        };
        // Joint 4 must change |W − S|.
        (arm.elbow.rho > 1e-6).then_some(arm)
    }

    fn flange(&self, target: &Transform) -> Flange {
        let rotation = target.rotation.matrix() * self.tool_rotation.transpose();
        Flange {
            rotation,
            position: target.translation.vector - rotation * self.tool_translation,
        }
    }

    /// Every configuration at one q7 within the limits (each angle moved by whole turns
    /// into its range where that puts it there) whose W is below `bound`, or only one
    /// branch's: `visit(branch, q, W)`, which gives the bound from then on. A branch whose q4
    /// or wrist is already past a limit, or whose W would be above the bound whatever its
    /// shoulder, is not worked out further.
    fn each(
        &self,
        flange: &Flange,
        q7: f64,
        only: Option<Branch>,
        exact: bool,
        mut bound: f64,
        mut visit: impl FnMut(Branch, &JointVector, f64) -> f64,
    ) {
        let (r, t, ranges) = (&self.rotations, &self.translations, &self.ranges);
        let picks = |chosen: Option<bool>| -> &'static [bool] {
            match chosen {
                None => &[false, true],
                Some(false) => &[false],
                Some(true) => &[true],
            }
        };
        // Each joint's term is at least 1 (its value at the middle of the range).
        let w7 = ranges[6].term.value(q7);
        if w7 + 6.0 >= bound {
            return;
        }
        // The frame after joint 6, and W in the base frame.
        let r6 = {
            let (s7, c7) = sin_cos(-q7);
            times_rot_z(&flange.rotation, c7, s7)
        } * r[6].transpose();
        let p6 = flange.position - r6 * t[6];
        let u = p6 + r6 * self.wrist_in_6 - self.shoulder;
        // q4 = middle ± spread.
        let e = &self.elbow;
        let cosine = (e.k0 - 0.5 * u.norm_squared()) / e.rho;
        // (A NaN fails too.)
        if cosine.is_nan() || cosine.abs() > 1.0 {
            return;
        }
        let spread = cosine.acos();
        let (cm, sm) = (e.middle_cos, e.middle_sin);
        let ss = (1.0 - cosine * cosine).max(0.0).sqrt();
        let w = &self.wrist_in_4;
        let b6 = r6.transpose() * u;
        let b2: V3 = r[2].column(2).into_owned();
        let mut q = JointVector::zeros();
        q[6] = q7;
        for &elbow in picks(only.map(|b| b.elbow)) {
            let sign = if elbow { 1.0 } else { -1.0 };
            let Some(q4) = into_range(e.middle + sign * spread, ranges[3].lo, ranges[3].hi) else {
                continue;
            };
            q[3] = q4;
            let w4 = w7 + ranges[3].term.value(q4);
            if w4 + 5.0 >= bound {
                continue;
            }
            // cos and sin of middle ± spread.
            let r4 = times_rot_z(
                &r[3],
                cm * cosine - sign * sm * ss,
                sm * cosine + sign * cm * ss,
            );
            // The direction S → W in the frame of joint 5 and in the frame after joint 6.
            let v = t[3] + r4 * w - self.shoulder_in_3;
            let a5 = r[4].transpose() * (r4.transpose() * v);
            let Some(wrist) = TwoAxes::new(&a5, &b6, &r[5]) else {
                continue;
            };
            let r45 = r4 * r[4];
            for &wrist_sign in picks(only.map(|b| b.wrist)) {
                let (t5, t6) = wrist.angles(wrist_sign);
                if !(ranges[4].holds(&t5) && ranges[5].holds(&t6)) {
                    continue;
                }
                let (Some(q5), Some(q6)) = (
                    into_range(t5.value(exact), ranges[4].lo, ranges[4].hi),
                    into_range(t6.value(exact), ranges[5].lo, ranges[5].hi),
                ) else {
                    continue;
                };
                let w6 = w4 + ranges[4].term.value(q5) + ranges[5].term.value(q6);
                if w6 + 3.0 >= bound {
                    continue;
                }
                q[4] = q5;
                q[5] = q6;
                // The shoulder's rotation; q1, q2 from its third axis, q3 from the rest.
                let below =
                    times_rot_z(&(times_rot_z(&r45, t5.cos, t5.sin) * r[5]), t6.cos, t6.sin);
                let r3 = r6 * below.transpose();
                let a1 = r[0].transpose() * r3.column(2);
                let Some(shoulder) = TwoAxes::new(&a1, &b2, &r[1]) else {
                    continue;
                };
                for &shoulder_sign in picks(only.map(|b| b.shoulder)) {
                    let (t1, t2) = shoulder.angles(shoulder_sign);
                    if !(ranges[0].holds(&t1) && ranges[1].holds(&t2)) {
                        continue;
                    }
                    let r2 =
                        times_rot_z(&(times_rot_z(&r[0], t1.cos, t1.sin) * r[1]), t2.cos, t2.sin)
                            * r[2];
                    // Rz(q3) = r2ᵀ r3: its first column.
                    let x = r2.transpose() * r3.column(0);
                    let (Some(q1), Some(q2), Some(q3)) = (
                        into_range(t1.value(exact), ranges[0].lo, ranges[0].hi),
                        into_range(t2.value(exact), ranges[1].lo, ranges[1].hi),
                        into_range(
                            if exact {
                                x.y.atan2(x.x)
                            } else {
                                fast_atan2(x.y, x.x)
                            },
                            ranges[2].lo,
                            ranges[2].hi,
                        ),
                    ) else {
                        continue;
                    };
                    q[0] = q1;
                    q[1] = q2;
                    q[2] = q3;
                    let total = w6
                        + ranges[0].term.value(q1)
                        + ranges[1].term.value(q2)
                        + ranges[2].term.value(q3);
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
        self.each(flange, q7, Some(branch), true, f64::INFINITY, |_, q, w| {
            found = Some((*q, w));
            f64::INFINITY
        });
        found
    }

    /// The configuration of least W over the self-motion of `target` within the limits;
    /// None where no sample of q7 reaches it.
    pub(crate) fn solve(&self, robot: &Robot, target: &Transform) -> Option<JointVector> {
        let flange = self.flange(target);
        let (lo, hi) = (robot.min()[6], robot.max()[6]);
        let step = (hi - lo) / SAMPLES as f64;
        // Each branch's best sample, kept where it is within [`CANDIDATE_MARGIN`] of the
        // best of all. The samples are taken coarse to fine (every eighth, then the fourths
        // between, ...), so that a low W is found early and bounds the rest.
        let mut candidates = [(f64::INFINITY, 0.0); 8];
        let mut least = f64::INFINITY;
        for k in SAMPLE_ORDER {
            let q7 = lo + (k as f64 + 0.5) * step;
            let bound = CANDIDATE_MARGIN * least;
            self.each(&flange, q7, None, false, bound, |branch, _, w| {
                let slot = &mut candidates[branch.index()];
                if w < slot.0 {
                    *slot = (w, q7);
                }
                least = least.min(w);
                CANDIDATE_MARGIN * least
            });
        }
        // With the exact angles now: each candidate's sample and its neighbours half a
        // spacing away, the parabola through them predicting the least of its valley (a
        // narrow valley, as near the shoulder's singularity, is not seen by the samples
        // alone); the most promising then taken down to its minimum. The lowest
        // configuration seen on the way is the answer.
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
        let mut chosen: Option<(f64, Branch, Triple)> = None;
        for (index, (w, q7)) in candidates.iter().enumerate() {
            if *w > CANDIDATE_MARGIN * least {
                continue;
            }
            let branch = Branch::of_index(index);
            let f = on(branch);
            let (a, c) = ((q7 - h).max(lo), (q7 + h).min(hi));
            let p = [(a, f(a)), (*q7, f(*q7)), (c, f(c))];
            let predicted = vertex_value(&p);
            if chosen.is_none_or(|(best, _, _)| predicted < best) {
                chosen = Some((predicted, branch, p));
            }
        }
        let (_, branch, p) = chosen?;
        let f = on(branch);
        if parabolic(&f, p, h, lo, hi).is_none() {
            minimize(&f, (p[1].0 - step).max(lo), p[1].0, (p[1].0 + step).min(hi));
        }
        lowest.get().1
    }
}

/// Three points `(x, f(x))`, `x` rising.
type Triple = [(f64, f64); 3];

/// The least value the parabola through three points `(x, f)`, `x` rising, predicts
/// between the outer two: its vertex's where the middle is the lowest and the parabola
/// opens upwards, else the least of the three (infinite ones left out).
fn vertex_value(p: &Triple) -> f64 {
    let [(x0, f0), (x1, f1), (x2, f2)] = *p;
    let least = [f0, f1, f2].into_iter().fold(f64::INFINITY, f64::min);
    if !(f0.is_finite() && f1.is_finite() && f2.is_finite()) || f1 > f0 || f1 > f2 {
        return least;
    }
    // Divided differences: f = f1 + s (x − x1) + c (x − x1)², c > 0.
    let (d0, d2) = ((f1 - f0) / (x1 - x0), (f2 - f1) / (x2 - x1));
    let c = (d2 - d0) / (x2 - x0);
    if c <= 0.0 {
        return least;
    }
    let s = d0 + c * (x1 - x0);
    (f1 - s * s / (4.0 * c)).min(least)
}

/// The minimum of `f` near `x` by successive parabolas, from `p = [x − h, x, x + h]` with
/// their values: each
/// step the vertex of the parabola through three points, which replaces the highest of
/// them, to 1e-6 of q7. W is smooth along a branch, so from a sample within half a sample's
/// spacing of the minimum this takes about four evaluations past the first two. None where
/// the three points do not bound a minimum (a neighbour off the branch, or W not convex
/// there): then [`minimize`] takes over.
fn parabolic(f: &impl Fn(f64) -> f64, mut p: Triple, h: f64, lo: f64, hi: f64) -> Option<f64> {
    const TOL: f64 = 1e-6;
    // The minimum is within a sample's spacing of the best sample: where a neighbour is
    // lower, a step further that way.
    for _ in 0..2 {
        let [left, middle, right] = p;
        if left.1 < middle.1 && left.1 <= right.1 && left.0 - h >= lo {
            let l = left.0 - h;
            p = [(l, f(l)), left, middle];
        } else if right.1 < middle.1 && right.0 + h <= hi {
            let r = right.0 + h;
            p = [middle, right, (r, f(r))];
        } else {
            break;
        }
    }
    if !(p[0].1.is_finite() && p[2].1.is_finite()) || p[1].1 > p[0].1 || p[1].1 > p[2].1 {
        return None;
    }
    for _ in 0..12 {
        let [(x0, f0), (x1, f1), (x2, f2)] = p;
        // The vertex of the parabola through the three.
        let (d10, d12) = (x1 - x0, x1 - x2);
        let (g10, g12) = (f1 - f0, f1 - f2);
        let den = d10 * g12 - d12 * g10;
        if den == 0.0 || den.is_nan() {
            break;
        }
        let u = x1 - 0.5 * (d10 * d10 * g12 - d12 * d12 * g10) / den;
        if !(u > x0 && u < x2) {
            return None;
        }
        if (u - x1).abs() < TOL {
            return Some(u);
        }
        let fu = f(u);
        if !fu.is_finite() {
            return None;
        }
        // Keep the lowest in the middle, bracketed by its neighbours.
        p = if fu < f1 {
            if u < x1 {
                [(x0, f0), (u, fu), (x1, f1)]
            } else {
                [(x1, f1), (u, fu), (x2, f2)]
            }
        } else if u < x1 {
            [(u, fu), (x1, f1), (x2, f2)]
        } else {
            [(x0, f0), (x1, f1), (u, fu)]
        };
    }
    Some(p[1].0)
}

/// Brent's minimization of `f` on `[a, c]` from `b` inside it (`f(b)` finite): golden
/// sections and parabolic steps, to 1e-6 of q7 (W is then within its square times W'' of
/// the minimum).
fn minimize(f: &impl Fn(f64) -> f64, a: f64, b: f64, c: f64) -> f64 {
    const GOLDEN: f64 = 0.381_966_011_250_105;
    const TOL: f64 = 1e-6;
    let (mut a, mut c) = (a, c);
    let (mut x, mut w, mut v) = (b, b, b);
    let mut fx = f(x);
    let (mut fw, mut fv) = (fx, fx);
    let (mut d, mut e) = (0.0_f64, 0.0_f64);
    for _ in 0..60 {
        let m = 0.5 * (a + c);
        let tol = TOL + 1e-12 * x.abs();
        if (x - m).abs() <= 2.0 * tol - 0.5 * (c - a) {
            break;
        }
        let mut golden = true;
        if e.abs() > tol {
            // A parabola through x, w, v.
            let r = (x - w) * (fx - fv);
            let mut q = (x - v) * (fx - fw);
            let mut p = (x - v) * q - (x - w) * r;
            q = 2.0 * (q - r);
            if q > 0.0 {
                p = -p;
            }
            q = q.abs();
            if p.is_finite() && p.abs() < (0.5 * q * e).abs() && p > q * (a - x) && p < q * (c - x)
            {
                e = d;
                d = p / q;
                let u = x + d;
                if u - a < 2.0 * tol || c - u < 2.0 * tol {
                    d = if x < m { tol } else { -tol };
                }
                golden = false;
            }
        }
        if golden {
            e = if x < m { c - x } else { a - x };
            d = GOLDEN * e;
        }
        let u = if d.abs() >= tol {
            x + d
        } else {
            x + tol.copysign(d)
        };
        let fu = f(u);
        if fu <= fx {
            if u < x {
                c = x;
            } else {
                a = x;
            }
            (v, fv) = (w, fw);
            (w, fw) = (x, fx);
            (x, fx) = (u, fu);
        } else {
            if u < x {
                a = u;
            } else {
                c = u;
            }
            if fu <= fw || w == x {
                (v, fv) = (w, fw);
                (w, fw) = (u, fu);
            } else if fu <= fv || v == x || v == w {
                (v, fv) = (u, fu);
            }
        }
    }
    x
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
