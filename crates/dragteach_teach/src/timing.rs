//! Time parameterization: each segment's path parameter `u` runs from 0 to 1 on a
//! jerk-limited, time-optimal rest-to-rest profile (Ruckig's, from the `rsruckig` crate),
//! with limits on `u̇, ü, u⃛` that keep every joint within its velocity, acceleration and
//! jerk limits and every watched point under the tool speed cap, given the path's derivative
//! bounds:
//!
//! ```text
//! |q̇| ≤ D1·u̇   |q̈| ≤ D2·u̇² + D1·ü   |q⃛| ≤ D3·u̇³ + 3·D2·u̇·ü + D1·u⃛
//! ```
//!
//! Blends round a corner by superposition: the next segment starts while the previous one
//! ends, so that the tool leaves the path within the blend radius of the waypoint. The
//! overlap is checked on the combined motion (joint velocity, acceleration and jerk, point
//! speeds) and shortened until it keeps every limit; with none left the arm stops there.
//!
//! The program is planned at a share of the acceleration and jerk limits
//! ([`PLAN_ACCELERATION_FRACTION`], [`PLAN_JERK_FRACTION`]): the rest is the headroom of the
//! program clock, whose rate (the speed override, a pause, a step) changes within
//! [`ClockLimits`] so that the sum stays within the limits (see [`crate::clock`]).

use dragteach_core::{AdmittanceParams, JointVector, Robot};
use rsruckig::prelude::*;

use dragteach_core::kinematics::fastest_point_speed as point_speed;

use crate::path::SegmentPath;

/// The program keeps the joint speeds and the tool speed this far under their limits, so
/// that the controller's envelope, which acts on any excess, has nothing to do.
pub const PLAN_SPEED_FRACTION: f64 = 0.99;
/// The program uses this share of each joint's acceleration limit; the rest is the clock's.
pub const PLAN_ACCELERATION_FRACTION: f64 = 0.75;
/// The program uses this share of each joint's jerk limit; the rest is the clock's.
pub const PLAN_JERK_FRACTION: f64 = 0.5;
/// Blends are checked on their combined motion at this interval, seconds.
const BLEND_CHECK_INTERVAL_S: f64 = 0.004;
/// Between its samples a blend's motion may come this much nearer its limits: the samples
/// are held this far under them.
const BLEND_CHECK_MARGIN: f64 = 0.98;
/// The overlaps a blend tries, as fractions of the longest it may have (after the one that
/// lines the previous segment's slowing down up with the next one's speeding up).
const BLEND_FRACTIONS: [f64; 6] = [1.0, 0.7, 0.5, 0.35, 0.25, 0.15];

/// The limits a program is planned within: the controller's in force.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanLimits {
    /// Joint speed limits, rad/s (the robot's times the joint speed fraction).
    pub velocity: JointVector,
    /// Joint acceleration limits, rad/s².
    pub acceleration: JointVector,
    /// Joint jerk limits, rad/s³.
    pub jerk: JointVector,
    /// The cap on the speed of the tool point and every joint origin, m/s.
    pub cap_m_per_s: f64,
    /// The cap on the tool frame's angular speed, rad/s.
    pub angular_cap_rad_per_s: f64,
    /// Lowest joint positions (limit plus margin), rad.
    pub lo: JointVector,
    /// Highest joint positions (limit minus margin), rad.
    pub hi: JointVector,
}

impl PlanLimits {
    /// The limits of `robot` under the controller parameters `params`.
    pub fn of(robot: &Robot, params: &AdmittanceParams) -> Self {
        let m = params.joint_limit_margin_rad;
        let mut lo = JointVector::zeros();
        let mut hi = JointVector::zeros();
        for i in 0..robot.dof() {
            lo[i] = robot.min()[i] + m;
            hi[i] = robot.max()[i] - m;
        }
        Self {
            velocity: robot.max_velocity() * params.joint_speed_fraction,
            acceleration: *robot.max_acceleration(),
            jerk: *robot.max_jerk(),
            cap_m_per_s: params.speed_cap_m_per_s,
            angular_cap_rad_per_s: params.angular_speed_cap_rad_per_s,
            lo,
            hi,
        }
    }

    /// How fast the program clock's rate may change (see [`crate::clock`]).
    pub fn clock(&self, dof: usize) -> ClockLimits {
        let (alpha, beta) = (PLAN_ACCELERATION_FRACTION, PLAN_JERK_FRACTION);
        let mut rate = f64::INFINITY;
        for i in 0..dof {
            let (v, a, j) = (self.velocity[i], self.acceleration[i], self.jerk[i]);
            // q̈ = q_τ̈ k² + q_τ̇ k̇: the second term within (1 − α) a.
            rate = rate.min((1.0 - alpha) * a / v);
            // q⃛ = q_τ⃛ k³ + 3 q_τ̈ k k̇ + q_τ̇ k̈: the middle term within half of (1 − β) j.
            rate = rate.min((1.0 - beta) * j / (6.0 * alpha * a));
        }
        let mut rate_change = f64::INFINITY;
        for i in 0..dof {
            let (v, a, j) = (self.velocity[i], self.acceleration[i], self.jerk[i]);
            rate_change = rate_change.min(((1.0 - beta) * j - 3.0 * alpha * a * rate) / v);
        }
        ClockLimits {
            rate_per_s: rate,
            rate_change_per_s2: rate_change,
        }
    }
}

/// How fast the program clock's rate `k = dτ/dt` may change.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClockLimits {
    /// `|dk/dt|`, 1/s.
    pub rate_per_s: f64,
    /// `|d²k/dt²|`, 1/s².
    pub rate_change_per_s2: f64,
}

/// A 1-D jerk-limited profile of a segment's path parameter, rest to rest from 0 to 1: the
/// seven phases of constant jerk of Ruckig's profile.
#[derive(Debug, Clone, Copy, PartialEq)]
struct UProfile {
    /// When each phase ends, s.
    t_sum: [f64; 7],
    /// Each phase's jerk.
    j: [f64; 7],
    /// The state where each phase starts.
    p: [f64; 7],
    v: [f64; 7],
    a: [f64; 7],
}

impl UProfile {
    /// No motion.
    const NONE: Self = Self {
        t_sum: [0.0; 7],
        j: [0.0; 7],
        p: [1.0; 7],
        v: [0.0; 7],
        a: [0.0; 7],
    };

    fn of(trajectory: &Trajectory<1>) -> Self {
        let Some(profile) = trajectory.get_profiles().first() else {
            return Self::NONE;
        };
        let p = &profile[0];
        Self {
            t_sum: p.t_sum,
            j: p.j,
            p: std::array::from_fn(|k| p.p[k]),
            v: std::array::from_fn(|k| p.v[k]),
            a: std::array::from_fn(|k| p.a[k]),
        }
    }

    fn duration_s(&self) -> f64 {
        self.t_sum[6]
    }

    /// How long it speeds up, and how long it slows down, s.
    fn ramps_s(&self) -> (f64, f64) {
        (self.t_sum[2], self.t_sum[6] - self.t_sum[3])
    }

    /// `u, u̇, ü, u⃛` at `t` (clamped to the profile).
    fn at(&self, t: f64) -> [f64; 4] {
        if t <= 0.0 {
            return [0.0; 4];
        }
        if t >= self.duration_s() {
            return [1.0, 0.0, 0.0, 0.0];
        }
        let k = self.t_sum.iter().position(|end| t < *end).unwrap_or(6);
        let dt = if k == 0 { t } else { t - self.t_sum[k - 1] };
        let (p, v, a, j) = (self.p[k], self.v[k], self.a[k], self.j[k]);
        [
            p + dt * (v + dt * (a / 2.0 + dt * j / 6.0)),
            v + dt * (a + dt * j / 2.0),
            a + dt * j,
            j,
        ]
    }
}

/// Why a segment could not be timed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum TimingError {
    /// The trajectory generator refused the segment's limits.
    #[error("the trajectory generator refused the segment: {reason}")]
    Generator {
        /// What it said.
        reason: String,
    },
}

/// One segment on the program's clock.
#[derive(Debug, Clone, PartialEq)]
pub struct TimedSegment {
    /// Its path.
    pub path: SegmentPath,
    /// Where its path starts.
    start: JointVector,
    profile: UProfile,
    /// When it starts on the program's clock, s.
    pub start_s: f64,
    /// The speed it was planned at (a fraction of the speed limits).
    pub speed: f64,
}

impl TimedSegment {
    /// How long it lasts, s.
    pub fn duration_s(&self) -> f64 {
        self.profile.duration_s()
    }

    /// When it ends on the program's clock, s.
    pub fn end_s(&self) -> f64 {
        self.start_s + self.duration_s()
    }

    /// Its contribution at program time `t_s`: `q(u) − q(0)` and its first three time
    /// derivatives.
    fn displacement(&self, t_s: f64) -> [JointVector; 4] {
        let [u, du, ddu, dddu] = self.profile.at(t_s - self.start_s);
        let [q, q1, q2, q3] = self.path.at(u);
        [
            q - self.start,
            q1 * du,
            q2 * (du * du) + q1 * ddu,
            q3 * (du * du * du) + q2 * (3.0 * du * ddu) + q1 * dddu,
        ]
    }
}

impl TimedSegment {
    /// [`TimedSegment::displacement`]'s first two.
    fn displacement_velocity(&self, t_s: f64) -> [JointVector; 2] {
        let [u, du, ..] = self.profile.at(t_s - self.start_s);
        let [q, q1] = self.path.position_velocity_at(u);
        [q - self.start, q1 * du]
    }
}

/// A joint state: position and its first three time derivatives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointState {
    /// rad.
    pub q: JointVector,
    /// rad/s.
    pub dq: JointVector,
    /// rad/s².
    pub ddq: JointVector,
    /// rad/s³.
    pub dddq: JointVector,
}

/// What a segment is to be: its path, its speed, the blend radius at its end (metres, 0
/// stops there) and the rest after it, seconds.
#[derive(Debug, Clone, PartialEq)]
pub struct SegmentPlan {
    /// Its path.
    pub path: SegmentPath,
    /// A fraction of the speed limits.
    pub speed: f64,
    /// The blend radius at its end, metres.
    pub blend_radius_m: f64,
    /// The rest at its end, seconds.
    pub dwell_s: f64,
}

/// A timed program: its segments on one clock, from rest at its first configuration to rest
/// at its last.
#[derive(Debug, Clone, PartialEq)]
pub struct TimedPath {
    dof: usize,
    start: JointVector,
    segments: Vec<TimedSegment>,
    /// When the arm is at (or passes by, in a blend) each configuration the segments join,
    /// the start's first: `segments.len() + 1` times, s.
    arrivals_s: Vec<f64>,
    duration_s: f64,
}

impl TimedPath {
    /// Times `segments` within `limits`, the first starting at program time 0.
    pub fn new(
        robot: &Robot,
        start: JointVector,
        segments: Vec<SegmentPlan>,
        limits: &PlanLimits,
    ) -> Result<Self, (usize, TimingError)> {
        let dof = robot.dof();
        let mut otg = Ruckig::<1, ThrowErrorHandler>::new(None, 0.001);
        let mut timed: Vec<TimedSegment> = Vec::with_capacity(segments.len());
        let mut arrivals_s = Vec::with_capacity(segments.len() + 1);
        arrivals_s.push(0.0);
        let mut t = 0.0;
        let blends: Vec<bool> = segments
            .iter()
            .map(|s| s.blend_radius_m > 0.0 && s.dwell_s <= 0.0)
            .collect();
        let radii_m: Vec<f64> = segments.iter().map(|s| s.blend_radius_m).collect();
        // The paths move into the timed segments (a copy of each was a needless allocation).
        for (index, s) in segments.into_iter().enumerate() {
            // A segment that blends into its neighbour has its jerk phases at the same time
            // as the neighbour's: each takes half the jerk.
            let blended = blends[index] || index > 0 && blends[index - 1];
            let jerk_share = if blended { 0.5 } else { 1.0 };
            let profile = profile_for(&mut otg, &s.path, s.speed, jerk_share, limits, dof)
                .map_err(|e| (index, e))?;
            timed.push(TimedSegment {
                start: s.path.start(),
                path: s.path,
                profile,
                start_s: t,
                speed: s.speed,
            });
            let end = t + timed[index].duration_s();
            arrivals_s.push(end);
            t = end + s.dwell_s.max(0.0);
        }
        let mut path = Self {
            dof,
            start,
            segments: timed,
            arrivals_s,
            duration_s: t,
        };
        // Blends, in order: each shifts every later segment earlier by its overlap.
        for k in 0..path.segments.len().saturating_sub(1) {
            if !blends[k] {
                continue;
            }
            let overlap = path.blend_overlap(robot, k, radii_m[k], limits);
            if overlap > 0.0 {
                for s in &mut path.segments[k + 1..] {
                    s.start_s -= overlap;
                }
                for a in &mut path.arrivals_s[k + 2..] {
                    *a -= overlap;
                }
                path.duration_s -= overlap;
            }
        }
        Ok(path)
    }

    /// The same motion after `approach` (a segment ending where this starts, at rest there):
    /// every time moves later by the approach's length.
    pub fn with_approach(
        &self,
        robot: &Robot,
        approach: SegmentPlan,
        limits: &PlanLimits,
    ) -> Result<Self, TimingError> {
        let mut otg = Ruckig::<1, ThrowErrorHandler>::new(None, 0.001);
        let profile = profile_for(
            &mut otg,
            &approach.path,
            approach.speed,
            1.0,
            limits,
            robot.dof(),
        )?;
        let first = TimedSegment {
            start: approach.path.start(),
            path: approach.path,
            profile,
            start_s: 0.0,
            speed: approach.speed,
        };
        let d = first.duration_s();
        let mut segments = Vec::with_capacity(self.segments.len() + 1);
        let start = first.start;
        segments.push(first);
        segments.extend(self.segments.iter().cloned().map(|mut s| {
            s.start_s += d;
            s
        }));
        let mut arrivals_s = Vec::with_capacity(self.arrivals_s.len() + 1);
        arrivals_s.push(0.0);
        arrivals_s.extend(self.arrivals_s.iter().map(|a| a + d));
        Ok(Self {
            dof: self.dof,
            start,
            segments,
            arrivals_s,
            duration_s: self.duration_s + d,
        })
    }

    /// The joint count.
    pub fn dof(&self) -> usize {
        self.dof
    }

    /// The whole program's length, s.
    pub fn duration_s(&self) -> f64 {
        self.duration_s
    }

    /// The segments.
    pub fn segments(&self) -> &[TimedSegment] {
        &self.segments
    }

    /// When the arm is at each configuration the segments join (the start first), s.
    pub fn arrivals_s(&self) -> &[f64] {
        &self.arrivals_s
    }

    /// Where it starts.
    pub fn start(&self) -> JointVector {
        self.start
    }

    /// Where it ends.
    pub fn end(&self) -> JointVector {
        self.segments.last().map_or(self.start, |s| s.path.end())
    }

    /// The state at program time `t_s`. `cursor` is the first segment that may still be
    /// running (start it at 0; it only moves forward, so a clock that only moves forward
    /// finds its segment at once). Allocation-free.
    pub fn state_at(&self, t_s: f64, cursor: &mut usize) -> JointState {
        let n = self.segments.len();
        *cursor = (*cursor).min(n);
        while *cursor > 0 && t_s < self.segments[*cursor - 1].end_s() {
            *cursor -= 1;
        }
        while *cursor < n && t_s >= self.segments[*cursor].end_s() {
            *cursor += 1;
        }
        let mut state = JointState {
            q: match self.segments.get(*cursor) {
                Some(s) => s.start,
                None => self.end(),
            },
            dq: JointVector::zeros(),
            ddq: JointVector::zeros(),
            dddq: JointVector::zeros(),
        };
        for s in &self.segments[(*cursor).min(n)..] {
            if t_s < s.start_s {
                break;
            }
            let [q, dq, ddq, dddq] = s.displacement(t_s);
            state.q += q;
            state.dq += dq;
            state.ddq += ddq;
            state.dddq += dddq;
        }
        state
    }

    /// The joints and their velocity at program time `t_s`, as [`TimedPath::state_at`]
    /// gives them without the acceleration and jerk (for checks that sample a long program
    /// often: the braking check).
    pub fn position_velocity_at(&self, t_s: f64, cursor: &mut usize) -> (JointVector, JointVector) {
        let n = self.segments.len();
        *cursor = (*cursor).min(n);
        while *cursor > 0 && t_s < self.segments[*cursor - 1].end_s() {
            *cursor -= 1;
        }
        while *cursor < n && t_s >= self.segments[*cursor].end_s() {
            *cursor += 1;
        }
        let mut q = match self.segments.get(*cursor) {
            Some(s) => s.start,
            None => self.end(),
        };
        let mut dq = JointVector::zeros();
        for s in &self.segments[(*cursor).min(n)..] {
            if t_s < s.start_s {
                break;
            }
            let [dq_pos, dq_vel] = s.displacement_velocity(t_s);
            q += dq_pos;
            dq += dq_vel;
        }
        (q, dq)
    }

    /// How long segments `k` and `k + 1` may overlap for a blend of `radius_m` at their
    /// joint, s: the time the tool spends within the radius on either side, at most half
    /// of either segment, shortened until the combined motion keeps every limit.
    fn blend_overlap(&self, robot: &Robot, k: usize, radius_m: f64, limits: &PlanLimits) -> f64 {
        let (a, b) = (&self.segments[k], &self.segments[k + 1]);
        let corner = robot.fk(&a.path.end());
        let within = |s: &TimedSegment, t: f64| {
            let [u, ..] = s.profile.at(t);
            (robot.fk(&s.path.at(u)[0]) - corner).norm() <= radius_m
        };
        // The last moment of `a` outside the radius, and the first of `b`.
        let inside_a = first_true(a.duration_s(), |t| within(a, t));
        let outside_b = first_true(b.duration_s(), |t| !within(b, t));
        let longest = (a.duration_s() - inside_a)
            .min(outside_b)
            .min(0.5 * a.duration_s())
            .min(0.5 * b.duration_s());
        if longest <= 0.0 {
            return 0.0;
        }
        // Where the previous segment's slowing down and the next one's speeding up take
        // as long, overlapping them exactly keeps a joint that goes on in the same direction
        // at its speed (their accelerations and jerks cancel): try that first.
        let aligned = a
            .profile
            .ramps_s()
            .1
            .min(b.profile.ramps_s().0)
            .min(longest);
        let speed = a.speed.max(b.speed);
        std::iter::once(aligned)
            .chain(BLEND_FRACTIONS.iter().map(|f| f * longest))
            .filter(|o| *o > 0.0)
            .find(|o| self.blend_keeps_limits(robot, k, *o, speed, limits))
            .unwrap_or(0.0)
    }

    /// True when segments `k` and `k + 1` overlapping by `overlap_s` keep the plan's limits.
    fn blend_keeps_limits(
        &self,
        robot: &Robot,
        k: usize,
        overlap_s: f64,
        speed: f64,
        limits: &PlanLimits,
    ) -> bool {
        let (a, b) = (&self.segments[k], &self.segments[k + 1]);
        let shift = b.start_s - (a.end_s() - overlap_s);
        let from = a.end_s() - overlap_s;
        let steps = (overlap_s / BLEND_CHECK_INTERVAL_S).ceil().max(1.0) as usize;
        let dof = self.dof;
        let at = |n: usize| {
            let t = from + overlap_s * n as f64 / steps as f64;
            let [qa, va, aa, ja] = a.displacement(t);
            let [qb, vb, ab, jb] = b.displacement(t + shift);
            (a.start + qa + qb, va + vb, aa + ab, ja + jb)
        };
        // The joints' limits first, at every step: an overlap too long most often breaks
        // them, and they need no trigonometry; then the watched points' speeds, at the
        // same steps (kept from the first pass, so each is worked out once).
        let m = BLEND_CHECK_MARGIN;
        let mut kept = Vec::with_capacity(steps + 1);
        let joints_keep = (0..=steps).all(|n| {
            let (q, v, acc, jerk) = at(n);
            kept.push((q, v));
            (0..dof).all(|i| {
                v[i].abs() <= limits.velocity[i] * speed * PLAN_SPEED_FRACTION * m
                    && acc[i].abs() <= limits.acceleration[i] * PLAN_ACCELERATION_FRACTION * m
                    && jerk[i].abs() <= limits.jerk[i] * PLAN_JERK_FRACTION * m
            })
        });
        let cap = limits.cap_m_per_s * speed * PLAN_SPEED_FRACTION * m;
        let turn_cap = limits.angular_cap_rad_per_s * speed * PLAN_SPEED_FRACTION * m;
        joints_keep
            && kept.iter().all(|(q, v)| {
                let chain = robot.chain(q);
                point_speed(&chain, v) <= cap && crate::path::turn_speed(&chain, v) <= turn_cap
            })
    }
}

/// The first `t` in `[0, duration]` where `f` holds, for an `f` that holds from some `t`
/// on (to a tenth of a millisecond, by bisection: a fortieth of the blends' check
/// interval); `duration` when it never does.
fn first_true(duration: f64, f: impl Fn(f64) -> bool) -> f64 {
    if !f(duration) {
        return duration;
    }
    let (mut lo, mut hi) = (0.0, duration);
    if f(lo) {
        return 0.0;
    }
    while hi - lo > 1e-4 {
        let mid = 0.5 * (lo + hi);
        if f(mid) { hi = mid } else { lo = mid }
    }
    hi
}

/// The fastest rest-to-rest profile of `u` from 0 to 1 that keeps the path within the
/// limits at `speed`, with `jerk_share` of the plan's jerk.
fn profile_for(
    otg: &mut Ruckig<1, ThrowErrorHandler>,
    path: &SegmentPath,
    speed: f64,
    jerk_share: f64,
    limits: &PlanLimits,
    dof: usize,
) -> Result<UProfile, TimingError> {
    let (d1, d2, d3) = (&path.d1, &path.d2, &path.d3);
    let mut vu = f64::INFINITY;
    if path.point_speed_m > 0.0 {
        vu = vu.min(limits.cap_m_per_s * speed * PLAN_SPEED_FRACTION / path.point_speed_m);
    }
    if path.turn_speed_rad > 0.0 {
        vu = vu
            .min(limits.angular_cap_rad_per_s * speed * PLAN_SPEED_FRACTION / path.turn_speed_rad);
    }
    let v = |i: usize| limits.velocity[i] * speed * PLAN_SPEED_FRACTION;
    let a = |i: usize| limits.acceleration[i] * PLAN_ACCELERATION_FRACTION;
    let j = |i: usize| limits.jerk[i] * PLAN_JERK_FRACTION * jerk_share;
    for i in 0..dof {
        if d1[i] > 0.0 {
            vu = vu.min(v(i) / d1[i]);
        }
        // Half the acceleration for the path's curvature, a third of the jerk for its
        // third derivative.
        if d2[i] > 0.0 {
            vu = vu.min((0.5 * a(i) / d2[i]).sqrt());
        }
        if d3[i] > 0.0 {
            vu = vu.min((j(i) / (3.0 * d3[i])).cbrt());
        }
    }
    let mut au = f64::INFINITY;
    for i in 0..dof {
        if d1[i] > 0.0 {
            au = au.min((a(i) - d2[i] * vu * vu) / d1[i]);
        }
        if d2[i] > 0.0 {
            au = au.min(j(i) / (9.0 * d2[i] * vu));
        }
    }
    let mut ju = f64::INFINITY;
    for i in 0..dof {
        if d1[i] > 0.0 {
            ju = ju.min((j(i) - d3[i] * vu * vu * vu - 3.0 * d2[i] * vu * au) / d1[i]);
        }
    }
    if !(vu.is_finite() && au.is_finite() && ju.is_finite()) {
        // Nothing moves: a segment of no length takes no time.
        return Ok(UProfile::NONE);
    }
    let mut input = InputParameter::<1>::new(None);
    input.current_position[0] = 0.0;
    input.target_position[0] = 1.0;
    input.max_velocity[0] = vu;
    input.max_acceleration[0] = au;
    input.max_jerk[0] = ju;
    let mut trajectory = Trajectory::new(None);
    otg.calculate(&input, &mut trajectory)
        .map_err(|e| TimingError::Generator {
            reason: e.to_string(),
        })?;
    if trajectory
        .get_profiles()
        .first()
        .is_none_or(|p| p[0].brake.duration > 0.0)
    {
        // From rest inside the limits Ruckig needs no braking phase before its profile.
        return Err(TimingError::Generator {
            reason: "an unexpected braking phase".into(),
        });
    }
    Ok(UProfile::of(&trajectory))
}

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
    fn the_clock_limits_leave_the_plan_within_the_joint_limits() {
        let robot = Robot::paper_arm();
        let limits = PlanLimits::of(&robot, &AdmittanceParams::default());
        let c = limits.clock(4);
        assert!(c.rate_per_s > 0.0 && c.rate_change_per_s2 > 0.0);
        for i in 0..4 {
            let (v, a, j) = (limits.velocity[i], limits.acceleration[i], limits.jerk[i]);
            let acc = PLAN_ACCELERATION_FRACTION * a + v * c.rate_per_s;
            assert!(acc <= a * (1.0 + 1e-12));
            let jerk = PLAN_JERK_FRACTION * j
                + 3.0 * PLAN_ACCELERATION_FRACTION * a * c.rate_per_s
                + v * c.rate_change_per_s2;
            assert!(jerk <= j * (1.0 + 1e-12));
        }
    }

    #[test]
    fn the_position_and_velocity_alone_are_the_full_states_first_two() {
        use crate::{CheckContext, Motion, Program, Waypoint};
        let robot = Robot::paper_arm();
        let params = AdmittanceParams::default();
        let safety = dragteach_core::SafetyConfig::default();
        let mut program = Program::new("mixed".into());
        for (k, q) in [
            [0.0, 0.8, -0.5, -1.2],
            [0.4, 0.7, -0.6, -1.0],
            [0.6, 0.6, -0.4, -0.8],
            [0.2, 0.75, -0.7, -1.1],
        ]
        .into_iter()
        .enumerate()
        {
            let mut w = Waypoint::taught(&robot, &q4(q), format!("P{k}"));
            w.motion = if k == 2 { Motion::Line } else { Motion::Joint };
            w.blend_radius_m = if k == 1 { 0.02 } else { 0.0 };
            program.waypoints.push(w);
        }
        let cx = CheckContext {
            robot: &robot,
            params: &params,
            safety: &safety,
        };
        let plan = crate::plan(&program, &cx).expect("passes");
        let path = &plan.path;
        let (mut full, mut light) = (0, 0);
        let steps = (path.duration_s() / 1e-3).ceil() as usize + 10;
        for n in 0..=steps {
            let t = n as f64 * 1e-3;
            let s = path.state_at(t, &mut full);
            let (q, dq) = path.position_velocity_at(t, &mut light);
            assert!(
                (s.q - q).amax() < 1e-12 && (s.dq - dq).amax() < 1e-12,
                "at {t} s"
            );
        }
    }

    #[test]
    fn a_joint_segment_is_timed_within_the_limits_and_ends_at_rest() {
        let robot = Robot::paper_arm();
        let (a, b) = (q4([0.0, 0.8, -0.5, -1.2]), q4([0.8, 0.5, -0.2, -0.7]));
        let plan = SegmentPlan {
            path: SegmentPath::joint(&robot, &a, &b),
            speed: 1.0,
            blend_radius_m: 0.0,
            dwell_s: 0.0,
        };
        let free = PlanLimits::of(&robot, &AdmittanceParams::default());
        let free_s = TimedPath::new(&robot, a, vec![plan.clone()], &free)
            .expect("timed")
            .duration_s();
        // A low angular cap binds: the tool turns by about 0.5 rad on this segment.
        let limits = PlanLimits::of(
            &robot,
            &AdmittanceParams {
                angular_speed_cap_rad_per_s: 0.2,
                ..AdmittanceParams::default()
            },
        );
        let timed = TimedPath::new(&robot, a, vec![plan], &limits).expect("timed");
        assert!(timed.duration_s() > 0.1);
        assert!(
            timed.duration_s() > 1.2 * free_s,
            "the angular cap did not bind: {} s against {free_s} s",
            timed.duration_s()
        );
        let mut cursor = 0;
        let dt = 1e-3;
        let steps = (timed.duration_s() / dt).ceil() as usize;
        for n in 0..=steps {
            let s = timed.state_at(n as f64 * dt, &mut cursor);
            for i in 0..4 {
                assert!(s.dq[i].abs() <= limits.velocity[i] * (1.0 + 1e-9));
                assert!(
                    s.ddq[i].abs()
                        <= limits.acceleration[i] * PLAN_ACCELERATION_FRACTION * (1.0 + 1e-6)
                );
                assert!(s.dddq[i].abs() <= limits.jerk[i] * PLAN_JERK_FRACTION * (1.0 + 1e-6));
            }
            let chain = robot.chain(&s.q);
            let v = point_speed(&chain, &s.dq);
            assert!(v <= limits.cap_m_per_s * (1.0 + 1e-9), "{v}");
            let w = crate::path::turn_speed(&chain, &s.dq);
            assert!(
                w <= limits.angular_cap_rad_per_s * (1.0 + 1e-9),
                "{w} rad/s"
            );
        }
        let end = timed.state_at(timed.duration_s() + 1.0, &mut cursor);
        assert_eq!(end.q, b);
        assert_eq!(end.dq, JointVector::zeros());
    }
}
