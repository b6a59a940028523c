//! The safety envelope: the last stage of every command.
//!
//! Given the command now, `q`, the joint step of the tick before, and a proposed command
//! `q_prop` (from guiding, replay, a joint move, the null-space motion, a clamp, whatever),
//! it returns the command to send. That command
//!
//! - keeps every joint inside `[min + margin, max − margin]`; a joint that is outside (the
//!   measured arm was, at start-up, or a margin was raised) only moves back in;
//! - moves each joint no faster than its speed limit and changes its speed by no more than
//!   its acceleration limit allows in one period;
//! - moves the tool point and every joint origin no faster than the speed cap, and turns the
//!   tool frame no faster than the angular speed cap;
//! - keeps the tool point and every joint origin inside keep-in zones, out of keep-out zones
//!   and above the floor;
//! - and can always stop within those limits: after the step, braking every joint in
//!   proportion (the path kept) at the acceleration limits must still end inside the joint
//!   limits and the zones. This look-ahead is what lets the acceleration limit and the
//!   position limits hold together.
//!
//! # How a step is chosen
//! The requested step `d` is taken when it satisfies everything (the usual case; one chain
//! walk). Otherwise the step is the largest fraction `t` of the way from the braking step
//! (the last step slowed as fast as the acceleration limits allow, the path kept) to the
//! requested one that satisfies everything: from rest that is the requested step scaled as a
//! whole, its direction kept. Linear limits give `t` in closed form; the Cartesian speed and
//! the zones by a linear estimate checked with a chain walk, then bisection (at most
//! [`MAX_BISECTIONS`] walks). When a limit was tightened below the motion already under way
//! (a lower cap, a larger margin), even the braking step exceeds it: the command brakes at the
//! acceleration limits until it is back inside, the fastest a commanded stop may be.
//!
//! Allocation-free; its time is bounded.

use nalgebra::Matrix3;
use serde::Serialize;

use super::{Allowance, STARTED_INSIDE_TOLERANCE_M, WatchedPoints, ZoneSet};
use crate::kinematics::Chain;
use crate::robot::{JointVector, Robot};

/// Bisection steps when the Cartesian limits bind and the linear estimate missed.
pub const MAX_BISECTIONS: usize = 12;

/// Relative slack on the limits, for rounding: what the envelope emits is checked with the
/// same arithmetic that produced it.
const SLACK: f64 = 1e-9;

/// The look-ahead for zones checks the braking path: a straight line in joint space, which
/// bows away from the chord between its ends in Cartesian space. Every second derivative of a
/// point with respect to two revolute joints, `(z_j × z_i) × (p − o_i) + z_i × (z_j × (p −
/// o_i))`, is at most `2·|p − o_i| ≤ 2·reach`, so along a joint-space segment `u` the point's
/// second derivative is at most `2·reach·|u|₁²` and the path stays within `reach·|u|₁²/4` of
/// the chord. (With a prismatic joint after a revolute one, that pair's is `z_j × z_i`, at
/// most 1: the reach gives way to [`crate::Robot::second_derivative_bound_m`].)
const BULGE_FACTOR: f64 = 0.25;

/// The most pieces a braking path is walked in for a point that started past a wall (see
/// `Tick::braking_keeps_records`): a bound on the tick's time.
const MAX_RECORD_PIECES: usize = 16;

/// The limits in force for one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnvelopeLimits {
    /// Lowest joint command (the limit plus the margin), rad.
    pub lo: JointVector,
    /// Highest joint command (the limit minus the margin), rad.
    pub hi: JointVector,
    /// Joint speed limits, rad/s.
    pub max_speed: JointVector,
    /// Joint acceleration limits, rad/s².
    pub max_acceleration: JointVector,
    /// Cap on the speed of the tool point and every joint origin, m/s.
    pub cap_m_per_s: f64,
    /// Cap on the angular speed of the tool frame, rad/s.
    pub angular_cap_rad_per_s: f64,
}

/// Which limits bound a tick's requested step (all false: it went out unchanged).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Bound {
    /// A joint limit (with the margin and the braking look-ahead).
    pub joint_position: bool,
    /// A joint speed limit.
    pub joint_speed: bool,
    /// A joint acceleration limit.
    pub joint_acceleration: bool,
    /// The speed cap, at the tool point.
    pub tool_speed: bool,
    /// The speed cap, at a joint origin (the elbow swinging in the self-motion, say).
    pub origin_speed: bool,
    /// The angular speed cap, at the tool frame.
    pub tool_rotation: bool,
    /// A keep-in or keep-out zone or the floor.
    pub zone: bool,
    /// Nothing of the requested step could be taken: the command brakes (a limit was
    /// tightened below the motion under way, or a stop).
    pub braking: bool,
}

impl Bound {
    /// True when any limit bound.
    pub fn any(&self) -> bool {
        self.joint_position
            || self.joint_speed
            || self.joint_acceleration
            || self.tool_speed
            || self.origin_speed
            || self.tool_rotation
            || self.zone
            || self.braking
    }

    /// The names of the limits that bound, for messages and displays.
    pub fn names(&self) -> impl Iterator<Item = &'static str> {
        [
            (self.joint_position, "joint_position"),
            (self.joint_speed, "joint_speed"),
            (self.joint_acceleration, "joint_acceleration"),
            (self.tool_speed, "tool_speed"),
            (self.origin_speed, "origin_speed"),
            (self.tool_rotation, "tool_rotation"),
            (self.zone, "zone"),
            (self.braking, "braking"),
        ]
        .into_iter()
        .filter_map(|(on, name)| on.then_some(name))
    }
}

/// The state the envelope keeps between ticks: the joint velocity of the last command, and
/// for each watched point the shallowest it has been in each zone.
#[derive(Debug, Clone, Copy)]
pub struct Envelope {
    dof: usize,
    velocity: JointVector,
    best: Option<[Allowance; crate::MAX_JOINTS + 1]>,
    allowed: [Allowance; crate::MAX_JOINTS + 1],
}

/// What one evaluated step breaks.
#[derive(Debug, Clone, Copy, Default)]
struct Verdict {
    acceleration: bool,
    speed: bool,
    position: bool,
    tool: bool,
    origin: bool,
    rotation: bool,
    zone: bool,
}

impl Verdict {
    fn ok(&self) -> bool {
        !(self.acceleration
            || self.speed
            || self.position
            || self.tool
            || self.origin
            || self.rotation
            || self.zone)
    }
    fn hard(&self) -> bool {
        self.position || self.zone
    }
    fn cartesian(&self) -> bool {
        self.tool || self.origin || self.rotation
    }
}

/// A step with the chain at its end and what it breaks.
#[derive(Debug, Clone, Copy)]
struct Candidate {
    d: JointVector,
    chain: Chain,
    verdict: Verdict,
}

/// One tick's fixed inputs.
struct Tick<'a> {
    robot: &'a Robot,
    zones: &'a ZoneSet,
    q: &'a JointVector,
    now: WatchedPoints,
    /// The tool frame's orientation at `q`.
    now_rotation: Matrix3<f64>,
    /// The least `trace(R_nowᵀ R_next)` the angular cap allows in one tick:
    /// `1 + 2·cos(angle)`.
    min_rotation_trace: f64,
    /// What each point may reach in each zone (only read with zones).
    allowed: &'a [Allowance; crate::MAX_JOINTS + 1],
    /// The last step at this tick's period.
    d_prev: JointVector,
    /// Per-tick acceleration budget `a·dt²`.
    delta: JointVector,
    /// Per-tick speed budget `v·dt`.
    step_max: JointVector,
    lo: JointVector,
    hi: JointVector,
    chord_max: f64,
}

impl Tick<'_> {
    /// Ticks a proportional stop from step `d` takes at the acceleration limits.
    fn braking_ticks(&self, d: &JointVector) -> f64 {
        let mut t: f64 = 0.0;
        for i in 0..self.robot.dof() {
            t = t.max(d[i].abs() / self.delta[i]);
        }
        t
    }

    fn evaluate(&self, d: JointVector) -> Candidate {
        let n = self.robot.dof();
        let mut v = Verdict::default();
        let brake = self.braking_ticks(&d);
        for i in 0..n {
            if (d[i] - self.d_prev[i]).abs() > self.delta[i] * (1.0 + SLACK) {
                v.acceleration = true;
            }
            if d[i].abs() > self.step_max[i] * (1.0 + SLACK) {
                v.speed = true;
            }
            let post = self.q[i] + d[i];
            // Braking from d in proportion covers at most |d|·T/2 more.
            let end = post + d[i] * (0.5 * brake);
            let lo = self.lo[i].min(self.q[i]);
            let hi = self.hi[i].max(self.q[i]);
            if post > hi || post < lo || end > hi || end < lo {
                v.position = true;
            }
        }
        let q_next = self.q + d;
        let chain = self.robot.chain(&q_next);
        let next = WatchedPoints::of(&chain);
        let count = next.count;
        for k in 0..count {
            if (next.points[k] - self.now.points[k]).norm() > self.chord_max {
                if k + 1 == count {
                    v.tool = true;
                } else {
                    v.origin = true;
                }
            }
        }
        if rotation_trace(&self.now_rotation, &chain.tool_rotation) < self.min_rotation_trace {
            v.rotation = true;
        }
        if !self.zones.is_empty() {
            for k in 0..count {
                if self.zones.step_enters(&self.allowed[k], &next.points[k]) {
                    v.zone = true;
                }
            }
            if !v.zone && brake > 0.0 {
                let u = d * (0.5 * brake);
                let end = WatchedPoints::of(&self.robot.chain(&(q_next + u)));
                let span: f64 = (0..n).map(|i| u[i].abs()).sum();
                let bulge = BULGE_FACTOR * self.robot.second_derivative_bound_m() * span * span;
                for k in 0..count {
                    if self.zones.braking_enters(
                        &self.allowed[k],
                        &next.points[k],
                        &end.points[k],
                        bulge,
                    ) {
                        v.zone = true;
                    }
                }
                // Walked last, and only for a step that breaks nothing else (the costly part).
                if v.ok() && self.started_past_a_wall(count) {
                    v.zone = !self.braking_keeps_records(&q_next, &u, &next, &end, bulge);
                }
            }
        }
        Candidate {
            d,
            chain,
            verdict: v,
        }
    }

    /// True when one of the first `count` watched points started past a wall: its allowance
    /// there is its shallowest record plus the tolerance, which tightens as it comes back.
    fn started_past_a_wall(&self, count: usize) -> bool {
        let n = self.zones.len();
        self.allowed[..count]
            .iter()
            .any(|a| a[..n].iter().any(|a| *a > 0.5 * STARTED_INSIDE_TOLERANCE_M))
    }

    /// For a point that started past a wall, the allowance follows its shallowest record: a
    /// braking path that comes back and then turns deeper again (the path curves in Cartesian
    /// space) may be allowed from where the point is and not from where it will have been.
    /// Walks the braking path `q_next + s·u`, s ∈ [0, 1], in `m` pieces. A piece whose chord
    /// is `c` and whose bow is at most `h` is at most `c + 4h` long (its tangent strays from
    /// the chord by at most half the second derivative's bound, `4h`), and a violation is
    /// 1-Lipschitz: between samples `a` and `b` it lies within `(a + b)/2 ± (c + 4h)/2`. The
    /// path keeps the records when the highest bound of every piece is within the tolerance
    /// of the lowest bound of every piece before it (and of the record so far); pieces are at
    /// most half the tolerance long (what can happen inside one). At most
    /// [`MAX_RECORD_PIECES`] pieces: a longer braking path is refused, so the motion slows
    /// until it can be checked.
    fn braking_keeps_records(
        &self,
        q_next: &JointVector,
        u: &JointVector,
        next: &WatchedPoints,
        end: &WatchedPoints,
        bulge: f64,
    ) -> bool {
        let n = self.zones.len();
        let mut length: f64 = 0.0;
        for k in 0..next.count {
            length = length.max((end.points[k] - next.points[k]).norm() + 4.0 * bulge);
        }
        let pieces = (length / (0.5 * STARTED_INSIDE_TOLERANCE_M))
            .ceil()
            .max(1.0);
        if pieces > MAX_RECORD_PIECES as f64 {
            return false;
        }
        let m = pieces as usize;
        let bow = bulge / (pieces * pieces);
        let mut floor = [[f64::INFINITY; super::MAX_ZONES]; crate::MAX_JOINTS + 1];
        let mut prev = [[0.0; super::MAX_ZONES]; crate::MAX_JOINTS + 1];
        for k in 0..next.count {
            let v = self.zones.violations(&next.points[k]);
            for z in 0..n {
                floor[k][z] = (self.allowed[k][z] - STARTED_INSIDE_TOLERANCE_M).min(v[z]);
                prev[k][z] = v[z];
            }
        }
        let mut before = *next;
        for j in 1..=m {
            let points = if j == m {
                *end
            } else {
                WatchedPoints::of(&self.robot.chain(&(q_next + u * (j as f64 / pieces))))
            };
            for k in 0..points.count {
                let v = self.zones.violations(&points.points[k]);
                let half = 0.5 * ((points.points[k] - before.points[k]).norm() + 4.0 * bow);
                for z in 0..n {
                    if self.allowed[k][z] <= 0.5 * STARTED_INSIDE_TOLERANCE_M {
                        continue;
                    }
                    let mid = 0.5 * (prev[k][z] + v[z]);
                    if mid + half > floor[k][z] + STARTED_INSIDE_TOLERANCE_M {
                        return false;
                    }
                    floor[k][z] = floor[k][z].min(mid - half);
                    prev[k][z] = v[z];
                }
            }
            before = points;
        }
        true
    }

    /// A step that goes no further into trouble than the command already is: within the
    /// robot's own limits (no margin) or moving back toward them, and no deeper into a zone
    /// right after the step. What a stop may do when the look-ahead could not be kept.
    fn keeps_hard_limits(&self, c: &Candidate) -> bool {
        let r = self.robot;
        for i in 0..r.dof() {
            let post = self.q[i] + c.d[i];
            if post > r.max()[i].max(self.q[i]) || post < r.min()[i].min(self.q[i]) {
                return false;
            }
        }
        let next = WatchedPoints::of(&c.chain);
        !(0..next.count).any(|k| self.zones.step_enters(&self.allowed[k], &next.points[k]))
    }

    /// The largest t in [0, 1] for which `a + t·b` stays within the linear limits
    /// (acceleration, speed, the joint limits without the look-ahead), `a` within them.
    fn linear_fraction(&self, a: &JointVector, b: &JointVector) -> f64 {
        let mut t: f64 = 1.0;
        let mut fit = |x: f64, dx: f64, lo: f64, hi: f64| {
            if dx > 0.0 {
                t = t.min(((hi - x) / dx).max(0.0));
            } else if dx < 0.0 {
                t = t.min(((lo - x) / dx).max(0.0));
            }
        };
        for i in 0..self.robot.dof() {
            fit(
                a[i],
                b[i],
                self.d_prev[i] - self.delta[i],
                self.d_prev[i] + self.delta[i],
            );
            fit(a[i], b[i], -self.step_max[i], self.step_max[i]);
            let lo = self.lo[i].min(self.q[i]) - self.q[i];
            let hi = self.hi[i].max(self.q[i]) - self.q[i];
            fit(a[i], b[i], lo, hi);
        }
        t
    }

    /// A linear estimate of the largest t for which every point's chord stays under the cap,
    /// from the chords at both ends.
    fn cartesian_fraction(&self, at0: &Chain, at1: &Chain) -> f64 {
        let p0 = WatchedPoints::of(at0);
        let p1 = WatchedPoints::of(at1);
        let c2 = self.chord_max * self.chord_max;
        let mut t: f64 = 1.0;
        for k in 0..p0.count {
            let a = p0.points[k] - self.now.points[k];
            let b = p1.points[k] - p0.points[k];
            // |a + t b|² = c²: the larger root.
            let (bb, ab, aa) = (b.norm_squared(), a.dot(&b), a.norm_squared() - c2);
            if bb <= 0.0 || (aa + 2.0 * ab + bb) <= 0.0 {
                continue;
            }
            let disc = (ab * ab - bb * aa).max(0.0);
            t = t.min(((-ab + disc.sqrt()) / bb).clamp(0.0, 1.0));
        }
        t
    }
}

impl Envelope {
    /// At rest, for a robot with `dof` joints.
    pub fn new(dof: usize) -> Self {
        Self {
            dof,
            velocity: JointVector::zeros(),
            best: None,
            allowed: [[0.0; super::MAX_ZONES]; crate::MAX_JOINTS + 1],
        }
    }

    /// Forgets the motion: the command is at rest (start-up, a re-sync), and where it is
    /// now is where each point's zone record starts.
    pub fn reset(&mut self) {
        self.velocity = JointVector::zeros();
        self.best = None;
    }

    /// The joint velocity of the last command, rad/s.
    pub fn velocity(&self) -> &JointVector {
        &self.velocity
    }

    /// The command after `q` given the proposed `q_prop`, over `dt_s`; `now` is the chain
    /// walked at `q`. Returns the command, the chain walked there and which limits bound.
    #[allow(clippy::too_many_arguments)]
    pub fn limit(
        &mut self,
        robot: &Robot,
        zones: &ZoneSet,
        now: &Chain,
        q: &JointVector,
        q_prop: &JointVector,
        dt_s: f64,
        limits: &EnvelopeLimits,
    ) -> (JointVector, Chain, Bound) {
        let n = robot.dof().min(self.dof);
        if dt_s.is_nan() || dt_s <= 0.0 {
            // No time passed: the command stands, and the stream's last step is none.
            self.velocity = JointVector::zeros();
            return (*q, *now, Bound::default());
        }
        let mut d_des = JointVector::zeros();
        for i in 0..n {
            d_des[i] = q_prop[i] - q[i];
        }
        if !d_des.iter().all(|v| v.is_finite()) {
            d_des = JointVector::zeros();
        }
        let now_points = WatchedPoints::of(now);
        if !zones.is_empty() {
            let best = self.best.get_or_insert_with(|| {
                let mut b = [[f64::NEG_INFINITY; super::MAX_ZONES]; crate::MAX_JOINTS + 1];
                for (k, slot) in b.iter_mut().enumerate().take(now_points.count) {
                    *slot = zones.violations(&now_points.points[k]);
                }
                b
            });
            for (allowed, best) in self.allowed.iter_mut().zip(best.iter()) {
                *allowed = zones.allowance(best);
            }
        }
        let dt2 = dt_s * dt_s;
        let angle = (limits.angular_cap_rad_per_s * dt_s * (1.0 + SLACK)).min(std::f64::consts::PI);
        let tick = Tick {
            robot,
            zones,
            q,
            now: now_points,
            now_rotation: now.tool_rotation,
            min_rotation_trace: 1.0 + 2.0 * angle.cos(),
            allowed: &self.allowed,
            d_prev: self.velocity * dt_s,
            delta: limits.max_acceleration * dt2,
            step_max: limits.max_speed * dt_s,
            lo: limits.lo,
            hi: limits.hi,
            chord_max: limits.cap_m_per_s * dt_s * (1.0 + SLACK),
        };

        let wanted = tick.evaluate(d_des);
        let chosen = if wanted.verdict.ok() {
            wanted
        } else {
            self.fallback(&tick, &wanted)
        };
        let v = wanted.verdict;
        let bound = Bound {
            joint_position: v.position,
            joint_speed: v.speed,
            joint_acceleration: v.acceleration,
            tool_speed: v.tool,
            origin_speed: v.origin,
            tool_rotation: v.rotation,
            zone: v.zone,
            braking: !wanted.verdict.ok() && chosen.d == tick.braking_step(),
        };
        self.velocity = chosen.d / dt_s;
        if !zones.is_empty()
            && let Some(best) = &mut self.best
        {
            let next = WatchedPoints::of(&chosen.chain);
            for (point, best) in next.as_slice().iter().zip(best.iter_mut()) {
                let v = zones.violations(point);
                for (b, v) in best.iter_mut().zip(v.iter()).take(zones.len()) {
                    *b = b.min(*v);
                }
            }
        }
        (q + chosen.d, chosen.chain, bound)
    }

    fn fallback(&self, tick: &Tick<'_>, wanted: &Candidate) -> Candidate {
        let d_safe = tick.braking_step();
        let b = wanted.d - d_safe;
        if !(wanted.verdict.cartesian() || wanted.verdict.hard()) {
            // Only a joint speed or acceleration limit: the largest fraction in closed form is
            // usually the answer (one chain walk to confirm it).
            let t = tick.linear_fraction(&d_safe, &b) * (1.0 - 1e-9);
            let probe = tick.evaluate(d_safe + b * t);
            if probe.verdict.ok() {
                return probe;
            }
        }
        let safe = tick.evaluate(d_safe);
        if safe.verdict.hard() {
            // A limit tightened under the motion, or a look-ahead fell short: brake if that
            // keeps the hard limits, else stop where the command is.
            if tick.keeps_hard_limits(&safe) {
                return safe;
            }
            // The least abrupt stop that keeps them: the largest share of the braking step.
            let (mut good, mut lo, mut hi) = (tick.evaluate(JointVector::zeros()), 0.0, 1.0);
            for _ in 0..MAX_BISECTIONS / 2 {
                let mid = 0.5 * (lo + hi);
                let c = tick.evaluate(d_safe * mid);
                if tick.keeps_hard_limits(&c) {
                    good = c;
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            return good;
        }
        if !safe.verdict.ok() {
            // Even braking exceeds a (lowered) cap: brake until back under it.
            return safe;
        }
        let mut t = tick.linear_fraction(&d_safe, &b);
        if wanted.verdict.cartesian() {
            t = t.min(tick.cartesian_fraction(&safe.chain, &wanted.chain));
        }
        let t = t * (1.0 - 1e-9);
        let probe = tick.evaluate(d_safe + b * t);
        if probe.verdict.ok() {
            return probe;
        }
        // Bisection between the braking step (good) and the probe (not).
        let (mut good, mut lo, mut hi) = (safe, 0.0, t);
        for _ in 0..MAX_BISECTIONS {
            let mid = 0.5 * (lo + hi);
            let c = tick.evaluate(d_safe + b * mid);
            if c.verdict.ok() {
                good = c;
                lo = mid;
            } else {
                hi = mid;
            }
        }
        good
    }
}

impl Tick<'_> {
    /// The last step slowed as fast as the acceleration limits allow, in proportion (the
    /// path kept).
    fn braking_step(&self) -> JointVector {
        let t = self.braking_ticks(&self.d_prev) * (1.0 + 1e-12);
        if t <= 1.0 {
            JointVector::zeros()
        } else {
            self.d_prev * (1.0 - 1.0 / t)
        }
    }
}

/// `trace(aᵀ b) = 1 + 2·cos θ`, θ the angle of the rotation from `a` to `b`.
fn rotation_trace(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
    a.component_mul(b).sum()
}
