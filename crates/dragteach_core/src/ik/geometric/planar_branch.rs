//! One branch's planar problem for the seeds (see the `seeds` module): the elbow triangle,
//! the planar joints with approximate angles and their term of W, which joints are past
//! their limits, and the bisections toward the edges of valid ranges of ε.

use std::f64::consts::PI;

use crate::objective::JointTerm;
use crate::robot::{JointVector, PlanarStructure, Robot};
use crate::trig::{approx_sin_cos, fast_atan2, wrap_into};

/// How far outside a limit an approximate seed angle may fall and still be kept (clamped).
const SEED_LIMIT_SLACK_RAD: f64 = 1e-4;

/// A planar joint's constants for the seeds.
#[derive(Debug, Clone, Copy)]
pub(super) struct SeedJoint {
    offset: f64,
    /// Approximate angles are wrapped into `[wrap_from, wrap_from + 2π)`...
    wrap_from: f64,
    /// ... and kept when below this (then clamped into the limits).
    accept_below: f64,
    min: f64,
    max: f64,
    w: JointTerm,
}

impl SeedJoint {
    /// The constants of joint `i` (1 to 3) of a robot with the paper's structure.
    pub(super) fn new(robot: &Robot, s: &PlanarStructure, i: usize) -> Self {
        Self {
            offset: s.offsets[i],
            wrap_from: robot.min()[i] - SEED_LIMIT_SLACK_RAD,
            accept_below: robot.max()[i] + SEED_LIMIT_SLACK_RAD,
            min: robot.min()[i],
            max: robot.max()[i],
            w: JointTerm::new(robot, i),
        }
    }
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

/// The seeds' mark of a sample whose wrist point is out of reach (every joint's bit, so that
/// it shares one with any sample past a limit).
pub(super) const OUT_OF_REACH: u8 = u8::MAX;

/// Runs of fewer valid samples than this are searched by [`PlanarBranch::short_run`].
const SHORT_RUN: usize = 3;

/// Bisection steps of [`PlanarBranch::window`] to find a point in a window...
const WINDOW_SEARCH_STEPS: usize = 8;
/// ... and then toward each of its edges.
const WINDOW_EDGE_STEPS: usize = 3;

/// The elbow triangle for one wrist point: the elbow angle, the angle between the upper arm
/// and the shoulder-wrist line, and that line's angle from the branch's centre direction.
#[derive(Debug, Clone, Copy)]
pub(super) struct Triangle {
    t3: f64,
    beta: f64,
    pub(super) phi: f64,
}

/// One branch's planar problem, set up once per target. ε is written `center + δ`, with
/// `center` the direction of the target from the shoulder in the arm's plane, so that ±δ
/// give mirrored wrist points that share their triangle.
pub(super) struct PlanarBranch<'a> {
    s: &'a PlanarStructure,
    joints: &'a [SeedJoint; 3],
    q1: f64,
    /// W's term of the base joint, fixed on the branch.
    w1: f64,
    /// Distance of the target from the shoulder in the plane.
    d: f64,
    center: f64,
    /// Half the width of the interval of δ where the wrist point is within the chain's
    /// reach (π: the whole circle).
    pub(super) half: f64,
}

impl<'a> PlanarBranch<'a> {
    /// The planar problem of a base branch with base joint `q1` (its term of W `w1`) for a
    /// target at distance `d` from the shoulder in the arm's plane, at `(x2, y2)` there;
    /// `None` when no ε puts the wrist point within the planar chain's reach.
    #[inline]
    pub(super) fn new(
        s: &'a PlanarStructure,
        joints: &'a [SeedJoint; 3],
        q1: f64,
        w1: f64,
        d: f64,
        (x2, y2): (f64, f64),
    ) -> Option<Self> {
        let r_out = s.l2 + s.l3;
        // |P'' − l4 e(ε)|² = D² + l4² − 2 D l4 cos(ε − φ) must not exceed (l2 + l3)²; D is
        // the same on both base branches.
        let (center, half) = if d * s.l4 < 1e-12 {
            (0.0, PI)
        } else {
            let c_out = (d * d + s.l4 * s.l4 - r_out * r_out) / (2.0 * d * s.l4);
            if c_out > 1.0 {
                return None;
            }
            (y2.atan2(x2), c_out.max(-1.0).acos())
        };
        Some(Self {
            s,
            joints,
            q1,
            w1,
            d,
            center,
            half,
        })
    }

    /// The triangle at offset δ (given by its cosine and sine), or `None` out of reach.
    #[inline(always)]
    pub(super) fn triangle(&self, cd: f64, sd: f64) -> Option<Triangle> {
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
    pub(super) fn elbow_joint(&self, tri: &Triangle, elbow: f64) -> Result<(f64, f64), u8> {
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
    pub(super) fn joints(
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
    pub(super) fn at(&self, delta: f64, elbow: f64) -> Option<([f64; 3], f64)> {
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
    pub(super) fn window(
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
    /// samples next to one outside the limits (the seeds' `violated` marks, offsets
    /// `delta_k`): W grows toward that limit, and the samples say little of its least between
    /// them. That end of the run is found by bisection, and the middle is tried between it
    /// and the other end (found too) when the run is shorter than [`SHORT_RUN`] and bounded
    /// by limits on both sides, else between it and `k`'s valid neighbour. `None` when `k` is
    /// inside its run or the middle is not valid.
    pub(super) fn short_run(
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

    /// The whole configuration of planar joints on this branch.
    pub(super) fn configuration(&self, planar: [f64; 3]) -> JointVector {
        let mut q = JointVector::zeros();
        q[0] = self.q1;
        q[1] = planar[0];
        q[2] = planar[1];
        q[3] = planar[2];
        q
    }
}
