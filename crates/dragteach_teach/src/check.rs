//! The check of a program before it runs, and its plan: every waypoint reachable (its
//! joints, or solved from its point) and inside the joint limits and the zones of the
//! safety configuration; every segment clear of the limits and the zones, and a straight
//! line clear of singularities on the taught self-motion; the timed motion never so fast
//! near a limit or a wall that the controller's envelope would have to brake. What fails is
//! reported waypoint by waypoint and segment by segment, each with its reason
//! ([`ProgramReport`]); what passes is a [`Plan`], timed and ready to run.

use std::fmt;

use dragteach_core::ik::{IkMethod, IkOptions};
use dragteach_core::kinematics::Chain;
use dragteach_core::safety::{WatchedPoints, Zone};
use dragteach_core::{AdmittanceParams, JointVector, Robot, SafetyConfig, Vec3};
use serde::Serialize;

use crate::path::{LineProblem, SegmentPath};
use crate::program::{
    MAX_BLEND_RADIUS_M, MAX_DWELL_S, MAX_WAYPOINTS, Motion, Program, SEGMENT_SPEED_RANGE,
};
use crate::timing::{PlanLimits, SegmentPlan, TimedPath};

/// A waypoint's joints and its point may disagree by this much, metres.
pub const POSE_TOLERANCE_M: f64 = 0.001;
/// A joint segment is checked against the zones at this many points.
const JOINT_SEGMENT_SAMPLES: usize = 32;
/// The timed motion is checked for braking at this interval, seconds.
const BRAKING_CHECK_INTERVAL_S: f64 = 0.01;
/// A braking path must stay this far from a wall, metres: the envelope also bounds the
/// bow of the path between its ends.
const BRAKING_CLEARANCE_M: f64 = 0.002;
/// No joint moves faster on a plan than this times its limit: the plan keeps under it,
/// and this leaves room for what the sampled checks of blends could miss.
const PLAN_SPEED_BOUND: f64 = 1.25;

/// Which part of a program an issue is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[cfg_attr(feature = "ts", derive(tsify::Tsify))]
#[serde(rename_all = "snake_case")]
pub enum Part {
    /// The program as a whole.
    Program,
    /// The waypoint itself.
    Point,
    /// The segment that arrives at the waypoint (for the first: the run's approach).
    Segment,
}

/// What is wrong.
#[derive(Debug, Clone, PartialEq, Serialize, thiserror::Error)]
#[cfg_attr(feature = "ts", derive(tsify::Tsify))]
#[serde(tag = "kind", rename_all = "snake_case")]
#[non_exhaustive]
pub enum Problem {
    /// No waypoints, or too many.
    #[error("a program needs 1 to {max} waypoints, this one has {count}")]
    Count {
        /// How many.
        count: usize,
        /// The most.
        max: usize,
    },
    /// A setting outside its range, or a number that is not finite.
    #[error("{field} = {value} is outside {min}..={max}")]
    Setting {
        /// The field.
        field: &'static str,
        /// Its value.
        value: f64,
        /// Its lowest.
        min: f64,
        /// Its highest.
        max: f64,
    },
    /// Joints for another robot.
    #[error("{got} joint values for a robot of {expected}")]
    JointCount {
        /// How many were given.
        got: usize,
        /// How many the robot has.
        expected: usize,
    },
    /// The joints put the tool elsewhere than the waypoint's point.
    #[error("the joints put the tool {distance_m:.4} m from the waypoint's point")]
    PoseMismatch {
        /// How far, metres.
        distance_m: f64,
    },
    /// The arm cannot reach the point (or, on a straight line, reach it on the taught
    /// self-motion).
    #[error("out of reach: the nearest the arm gets is {distance_m:.4} m away")]
    Unreachable {
        /// How far the nearest reachable point is, metres.
        distance_m: f64,
    },
    /// A joint outside its limits (less the safety margin).
    #[error("joint {joint} at {position_rad:.3} rad is outside {min_rad:.3}..={max_rad:.3}")]
    OutOfLimits {
        /// The joint, from 0.
        joint: usize,
        /// Where it would be, rad.
        position_rad: f64,
        /// Its lowest, rad.
        min_rad: f64,
        /// Its highest, rad.
        max_rad: f64,
    },
    /// A watched point (the tool or a joint origin) inside a zone it may not enter.
    #[error("{point} enters zone \"{zone}\" by {depth_m:.4} m")]
    InZone {
        /// The zone's name (or its number).
        zone: String,
        /// `tool` or `joint N origin`.
        point: String,
        /// How deep, metres.
        depth_m: f64,
    },
    /// A straight line between waypoints taught with different elbows or base branches.
    #[error(
        "the waypoints were taught with different elbows: a straight line cannot keep both; use a joint motion"
    )]
    ElbowChange,
    /// A straight line passing by a singularity.
    #[error(
        "the line passes a singularity (manipulability {manipulability:.5}) {percent:.0} % along"
    )]
    Singular {
        /// The manipulability there.
        manipulability: f64,
        /// How far along, percent.
        percent: f64,
    },
    /// A straight line on which a joint would wind a full turn.
    #[error(
        "joint {joint} would have to turn {difference_rad:.3} rad more than taught along the line"
    )]
    Winding {
        /// The joint.
        joint: usize,
        /// By how much, rad.
        difference_rad: f64,
    },
    /// So fast near a joint limit or a wall that the envelope would brake.
    #[error("too fast near {what}: the arm could not stop before it; lower the speed")]
    Braking {
        /// The limit or the zone.
        what: String,
    },
    /// The trajectory generator refused the segment.
    #[error("the segment could not be timed: {reason}")]
    Timing {
        /// Why.
        reason: String,
    },
    /// An issue another check reported in words (a bridge's refusal, read back by
    /// [`ProgramReport::from_refusal`]).
    #[error("{reason}")]
    Reported {
        /// The reason as reported.
        reason: String,
    },
}

/// One thing wrong with a program.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[cfg_attr(feature = "ts", derive(tsify::Tsify))]
pub struct Issue {
    /// The waypoint, from 0.
    pub waypoint: usize,
    /// The waypoint itself or the segment arriving at it.
    pub part: Part,
    /// What is wrong.
    pub problem: Problem,
    /// The same, in words.
    pub message: String,
}

impl Issue {
    fn new(waypoint: usize, part: Part, problem: Problem) -> Self {
        Self {
            waypoint,
            part,
            message: problem.to_string(),
            problem,
        }
    }
}

/// Why a program was refused: every issue found.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[cfg_attr(feature = "ts", derive(tsify::Tsify))]
pub struct ProgramReport {
    /// The issues, in program order.
    pub issues: Vec<Issue>,
}

impl fmt::Display for ProgramReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "the program was refused:")?;
        for i in &self.issues {
            let part = match i.part {
                Part::Program => "program".to_string(),
                Part::Point => format!("waypoint {}", i.waypoint + 1),
                Part::Segment => format!("segment to waypoint {}", i.waypoint + 1),
            };
            write!(f, " {part}: {};", i.message)?;
        }
        Ok(())
    }
}

impl std::error::Error for ProgramReport {}

impl ProgramReport {
    /// Reads back a report from its words (its [`fmt::Display`], as a bridge's
    /// `rejected_program` carries it), each issue under its waypoint and part, its problem
    /// [`Problem::Reported`]. `None` when the text is not such a report.
    ///
    /// # Examples
    /// ```
    /// use dragteach_teach::{Part, ProgramReport};
    /// let text = "the program was refused: waypoint 2: out of reach: the nearest the arm gets \
    ///             is 0.3521 m away; segment to waypoint 3: too fast near joint 1: the arm could \
    ///             not stop before it; lower the speed;";
    /// let report = ProgramReport::from_refusal(text).expect("a report");
    /// assert_eq!(report.issues.len(), 2);
    /// assert_eq!((report.issues[0].waypoint, report.issues[0].part), (1, Part::Point));
    /// assert!(report.issues[0].message.starts_with("out of reach"));
    /// assert_eq!((report.issues[1].waypoint, report.issues[1].part), (2, Part::Segment));
    /// assert!(report.issues[1].message.ends_with("before it; lower the speed"));
    /// ```
    pub fn from_refusal(text: &str) -> Option<Self> {
        let rest = text.trim().strip_prefix("the program was refused:")?;
        // Each issue ends in `;`, which a reason may hold too (`…; lower the speed`): a
        // piece that names no part goes on the one before.
        let starts_issue = |piece: &str| {
            ["program: ", "waypoint ", "segment to waypoint "]
                .iter()
                .any(|p| piece.starts_with(p))
        };
        let mut items: Vec<String> = Vec::new();
        for piece in rest.split(';').map(str::trim).filter(|i| !i.is_empty()) {
            match items.last_mut() {
                Some(last) if !starts_issue(piece) => {
                    last.push_str("; ");
                    last.push_str(piece);
                }
                _ => items.push(piece.to_string()),
            }
        }
        let mut issues = Vec::new();
        for item in &items {
            let (part, waypoint, reason) = if let Some(r) = item.strip_prefix("program: ") {
                (Part::Program, 1, r)
            } else {
                let (part, r) = match item.strip_prefix("segment to waypoint ") {
                    Some(r) => (Part::Segment, r),
                    None => (Part::Point, item.strip_prefix("waypoint ")?),
                };
                let (number, reason) = r.split_once(": ")?;
                (part, number.parse::<usize>().ok()?, reason)
            };
            let problem = Problem::Reported {
                reason: reason.to_string(),
            };
            issues.push(Issue::new(waypoint.checked_sub(1)?, part, problem));
        }
        Some(Self { issues })
    }
}

/// A checked program, timed: what a run plays.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// The program as checked.
    pub program: Program,
    /// Each waypoint's joints (as taught, or solved).
    pub joints: Vec<JointVector>,
    /// The timed motion from the first waypoint to the last.
    pub path: TimedPath,
    /// The limits it was planned within.
    pub limits: PlanLimits,
}

impl Plan {
    /// When the arm is at (or, in a blend, passes by) each waypoint, on the program's
    /// clock, s.
    pub fn arrivals_s(&self) -> &[f64] {
        self.path.arrivals_s()
    }
}

/// What the check needs: the robot, the controller's parameters in force and the safety
/// configuration.
#[derive(Debug, Clone, Copy)]
pub struct CheckContext<'a> {
    /// The robot.
    pub robot: &'a Robot,
    /// The controller's parameters (speed cap, joint speed fraction, margin).
    pub params: &'a AdmittanceParams,
    /// The zones.
    pub safety: &'a SafetyConfig,
}

/// Checks `program` and times it; every issue found when it fails.
pub fn plan(program: &Program, cx: &CheckContext<'_>) -> Result<Plan, ProgramReport> {
    let (plan, zones) = timed(program, cx)?;
    if let Some(issue) = braking_issue(cx.robot, &plan.path, &plan.limits, &zones, Scan::Skip) {
        return Err(ProgramReport {
            issues: vec![issue],
        });
    }
    Ok(plan)
}

/// Checks `program`'s points and segments and times it: all of [`plan`] but the braking.
fn timed(program: &Program, cx: &CheckContext<'_>) -> Result<(Plan, Zones), ProgramReport> {
    let robot = cx.robot;
    let dof = robot.dof();
    let limits = PlanLimits::of(robot, cx.params);
    let mut issues = Vec::new();
    let count = program.waypoints.len();
    if count == 0 || count > MAX_WAYPOINTS {
        issues.push(Issue::new(
            0,
            Part::Program,
            Problem::Count {
                count,
                max: MAX_WAYPOINTS,
            },
        ));
        return Err(ProgramReport { issues });
    }
    let zones = Zones::new(robot, cx.safety);
    // The points.
    let mut joints: Vec<Option<JointVector>> = Vec::with_capacity(count);
    for (k, w) in program.waypoints.iter().enumerate() {
        let mut point_issue = |p: Problem| issues.push(Issue::new(k, Part::Point, p));
        for (field, value, (min, max)) in [
            ("speed", w.speed, SEGMENT_SPEED_RANGE),
            (
                "blend_radius_m",
                w.blend_radius_m,
                (0.0, MAX_BLEND_RADIUS_M),
            ),
            ("dwell_s", w.dwell_s, (0.0, MAX_DWELL_S)),
        ] {
            if !(value.is_finite() && (min..=max).contains(&value)) {
                point_issue(Problem::Setting {
                    field,
                    value,
                    min,
                    max,
                });
            }
        }
        let p = Vec3::from(w.position_m);
        if !p.iter().all(|v| v.is_finite()) {
            point_issue(Problem::Setting {
                field: "position_m",
                value: f64::NAN,
                min: f64::NEG_INFINITY,
                max: f64::INFINITY,
            });
            joints.push(None);
            continue;
        }
        let q = match &w.q_rad {
            Some(values) => match robot.joints_from_slice(values) {
                Ok(q) => {
                    let distance_m = (robot.fk(&q) - p).norm();
                    if distance_m > POSE_TOLERANCE_M {
                        point_issue(Problem::PoseMismatch { distance_m });
                    }
                    Some(q)
                }
                Err(_) => {
                    point_issue(Problem::JointCount {
                        got: values.len(),
                        expected: dof,
                    });
                    None
                }
            },
            None => {
                let from = joints
                    .iter()
                    .rev()
                    .flatten()
                    .next()
                    .copied()
                    .unwrap_or_else(|| robot.home());
                let options = IkOptions::new(IkMethod::Augmented).from_configuration(from);
                match robot.solve_ik(&p, &options) {
                    Ok(s) if s.converged => Some(s.q),
                    Ok(s) => {
                        point_issue(Problem::Unreachable {
                            distance_m: s.position_error_m,
                        });
                        None
                    }
                    Err(_) => {
                        point_issue(Problem::Unreachable {
                            distance_m: f64::INFINITY,
                        });
                        None
                    }
                }
            }
        };
        if let Some(q) = &q {
            if let Some(p) = out_of_limits(q, &limits, dof) {
                point_issue(p);
            }
            if let Some(p) = zones.entered_at(robot, q) {
                point_issue(p);
            }
        }
        joints.push(q);
    }
    // The segments.
    let mut segments = Vec::with_capacity(count.saturating_sub(1));
    for k in 1..count {
        let (Some(a), Some(b)) = (joints[k - 1], joints[k]) else {
            continue;
        };
        let w = &program.waypoints[k];
        let mut segment_issue = |p: Problem| issues.push(Issue::new(k, Part::Segment, p));
        let path = match w.motion {
            Motion::Joint => SegmentPath::joint(robot, &a, &b),
            Motion::Line => match SegmentPath::line(robot, &a, &b, &limits.lo, &limits.hi) {
                Ok(path) => path,
                Err(e) => {
                    segment_issue(line_problem(e, robot, &a, &b, &limits));
                    continue;
                }
            },
        };
        let entered = if zones.zones.is_empty() {
            None
        } else {
            match w.motion {
                Motion::Joint => (0..=JOINT_SEGMENT_SAMPLES).find_map(|n| {
                    let q = path.at(n as f64 / JOINT_SEGMENT_SAMPLES as f64)[0];
                    zones.entered_at(robot, &q)
                }),
                Motion::Line => path
                    .samples()
                    .iter()
                    .find_map(|q| zones.entered_at(robot, q)),
            }
        };
        if let Some(p) = entered {
            segment_issue(p);
            continue;
        }
        let last = k + 1 == count;
        segments.push(SegmentPlan {
            path,
            speed: w.speed.clamp(SEGMENT_SPEED_RANGE.0, SEGMENT_SPEED_RANGE.1),
            blend_radius_m: if last {
                0.0
            } else {
                w.blend_radius_m.clamp(0.0, MAX_BLEND_RADIUS_M)
            },
            dwell_s: w.dwell_s.clamp(0.0, MAX_DWELL_S),
        });
    }
    if !issues.is_empty() {
        return Err(ProgramReport { issues });
    }
    let joints: Vec<JointVector> = joints.into_iter().flatten().collect();
    // A blend is set at the waypoint where it rounds the corner: the segment arriving there.
    let path =
        TimedPath::new(robot, joints[0], segments, &limits).map_err(|(k, e)| ProgramReport {
            issues: vec![Issue::new(
                k + 1,
                Part::Segment,
                Problem::Timing {
                    reason: e.to_string(),
                },
            )],
        })?;
    let plan = Plan {
        program: program.clone(),
        joints,
        path,
        limits,
    };
    Ok((plan, zones))
}

/// How the braking check walks the timed motion.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Scan {
    /// Past the moments that cannot brake into a limit.
    Skip,
    /// Every moment (what `Skip` must agree with).
    #[cfg_attr(not(test), allow(dead_code))]
    Every,
}

fn out_of_limits(q: &JointVector, limits: &PlanLimits, dof: usize) -> Option<Problem> {
    (0..dof)
        .find(|&i| !(limits.lo[i]..=limits.hi[i]).contains(&q[i]))
        .map(|joint| Problem::OutOfLimits {
            joint,
            position_rad: q[joint],
            min_rad: limits.lo[joint],
            max_rad: limits.hi[joint],
        })
}

fn line_problem(
    e: LineProblem,
    robot: &Robot,
    a: &JointVector,
    b: &JointVector,
    limits: &PlanLimits,
) -> Problem {
    let _ = (robot, a, b);
    match e {
        LineProblem::ElbowChange => Problem::ElbowChange,
        LineProblem::Unreachable { distance_m, .. } => Problem::Unreachable { distance_m },
        LineProblem::Singular { u, manipulability } => Problem::Singular {
            manipulability,
            percent: 100.0 * u,
        },
        LineProblem::OutOfLimits {
            joint,
            position_rad,
            ..
        } => Problem::OutOfLimits {
            joint,
            position_rad,
            min_rad: limits.lo[joint],
            max_rad: limits.hi[joint],
        },
        LineProblem::EndMismatch {
            joint,
            difference_rad,
        } => Problem::Winding {
            joint,
            difference_rad,
        },
    }
}

/// The zones of a safety configuration and the watched points that can move into them (a
/// point that no joint moves, the base's origin, is left to the envelope as it is).
struct Zones {
    zones: Vec<(String, Zone)>,
    moving: Vec<bool>,
}

impl Zones {
    fn new(robot: &Robot, safety: &SafetyConfig) -> Self {
        let zones = safety
            .zones()
            .iter()
            .zip(safety.zone_specs())
            .enumerate()
            .map(|(i, (z, spec))| {
                let name = if spec.name.is_empty() {
                    format!("{}", i + 1)
                } else {
                    spec.name.clone()
                };
                (name, *z)
            })
            .collect();
        let home = robot.home();
        let mut turned = home;
        for i in 0..robot.dof() {
            turned[i] += 0.5;
        }
        let a = WatchedPoints::of(&robot.chain(&home));
        let b = WatchedPoints::of(&robot.chain(&turned));
        let moving = a
            .as_slice()
            .iter()
            .zip(b.as_slice())
            .map(|(p, q)| (p - q).norm() > 1e-9)
            .collect();
        Self { zones, moving }
    }

    fn entered(&self, chain: &Chain) -> Option<Problem> {
        self.entered_by(chain, 0.0)
    }

    /// The first zone a moving watched point of the arm at `q` is in; the arm's chain is
    /// worked out only when there are zones (its trigonometry is most of a check's cost
    /// in the browser).
    fn entered_at(&self, robot: &Robot, q: &JointVector) -> Option<Problem> {
        if self.zones.is_empty() {
            return None;
        }
        self.entered(&robot.chain(q))
    }

    /// The first zone a moving watched point is in, or nearer than `clearance_m` to.
    fn entered_by(&self, chain: &Chain, clearance_m: f64) -> Option<Problem> {
        let points = WatchedPoints::of(chain);
        let all = points.as_slice();
        for (k, p) in all.iter().enumerate() {
            if !self.moving[k] {
                continue;
            }
            for (name, zone) in &self.zones {
                let depth_m = zone.violation(p) + clearance_m;
                if depth_m > 0.0 {
                    let point = if k + 1 == all.len() {
                        "the tool".to_string()
                    } else {
                        format!("joint {} origin", k + 1)
                    };
                    return Some(Problem::InZone {
                        zone: name.clone(),
                        point,
                        depth_m: depth_m - clearance_m,
                    });
                }
            }
        }
        None
    }
}

/// The first moment of the timed motion where braking at the joint acceleration limits, in
/// proportion (as the envelope brakes), would end past a joint limit or in a zone.
fn braking_issue(
    robot: &Robot,
    path: &TimedPath,
    limits: &PlanLimits,
    zones: &Zones,
    scan: Scan,
) -> Option<Issue> {
    first_braking(robot, path, limits, zones, scan).map(|(_, issue)| issue)
}

/// [`braking_issue`] with the moment, s.
fn first_braking(
    robot: &Robot,
    path: &TimedPath,
    limits: &PlanLimits,
    zones: &Zones,
    scan: Scan,
) -> Option<(f64, Issue)> {
    let dof = robot.dof();
    let steps = (path.duration_s() / BRAKING_CHECK_INTERVAL_S).ceil() as usize;
    // Without zones, only the joint limits can be braked into: while every joint is
    // farther from its limits than it could travel and then brake at the fastest the plan
    // moves it, the moments in between need no look (most of a long program's, far from
    // its limits).
    let fastest = limits.velocity * PLAN_SPEED_BOUND;
    let longest_stop_s = (0..dof)
        .map(|i| fastest[i] / limits.acceleration[i])
        .fold(0.0, f64::max);
    let mut cursor = 0;
    let mut n = 0;
    while n <= steps {
        let t = n as f64 * BRAKING_CHECK_INTERVAL_S;
        let (q, dq) = path.position_velocity_at(t, &mut cursor);
        n += 1;
        if scan == Scan::Skip && zones.zones.is_empty() {
            let slack_s = (0..dof)
                .map(|i| {
                    let room = (q[i] - limits.lo[i]).min(limits.hi[i] - q[i]);
                    (room - 0.5 * fastest[i] * longest_stop_s) / fastest[i]
                })
                .fold(f64::INFINITY, f64::min);
            if slack_s > BRAKING_CHECK_INTERVAL_S {
                n += (slack_s / BRAKING_CHECK_INTERVAL_S) as usize - 1;
                continue;
            }
        }
        let stop_s = (0..dof)
            .map(|i| dq[i].abs() / limits.acceleration[i])
            .fold(0.0, f64::max);
        if stop_s <= 0.0 {
            continue;
        }
        let end = q + dq * (0.5 * stop_s);
        let what =
            if let Some(Problem::OutOfLimits { joint, .. }) = out_of_limits(&end, limits, dof) {
                Some(format!("joint {joint}'s limit"))
            } else if let Some(Problem::InZone { zone, .. }) = (!zones.zones.is_empty())
                .then(|| zones.entered_by(&robot.chain(&end), BRAKING_CLEARANCE_M))
                .flatten()
            {
                Some(format!("zone \"{zone}\""))
            } else {
                None
            };
        if let Some(what) = what {
            // The waypoint is found only for an issue: a scan of the arrivals at every
            // step was a third of the check's time.
            let waypoint = path
                .arrivals_s()
                .iter()
                .position(|a| *a >= t)
                .unwrap_or(path.arrivals_s().len() - 1)
                .max(1);
            return Some((
                t,
                Issue::new(waypoint, Part::Segment, Problem::Braking { what }),
            ));
        }
    }
    None
}

#[cfg(test)]
mod tests {
    #[cfg(target_family = "wasm")]
    use wasm_bindgen_test::wasm_bindgen_test as test;

    use super::*;
    use crate::program::Waypoint;

    /// The braking check that skips the moments far from the limits finds what the one that
    /// looks at every moment finds, on random blended programs checked against limits drawn
    /// in close around what they reach (some of which they must brake into, or the
    /// comparison proves nothing).
    #[test]
    fn skipping_far_from_the_limits_finds_every_braking_issue() {
        let robot = Robot::paper_arm();
        let params = AdmittanceParams::default();
        let safety = SafetyConfig::default();
        let cx = CheckContext {
            robot: &robot,
            params: &params,
            safety: &safety,
        };
        let limits = PlanLimits::of(&robot, &params);
        let mut rng = dragteach_core::random::SplitMix(0x5eed_b7a4);
        let mut next = move || rng.next_f64();
        let (mut compared, mut refused) = (0, 0);
        for _ in 0..200 {
            let mut program = Program::new("random".into());
            for _ in 0..5 {
                let mut q = robot.home();
                for i in 0..robot.dof() {
                    q[i] = limits.lo[i] + (limits.hi[i] - limits.lo[i]) * (0.2 + 0.6 * next());
                }
                let mut w = Waypoint::taught(&robot, &q, String::new());
                w.speed = 0.3 + 0.7 * next();
                w.blend_radius_m = if next() < 0.7 { 0.1 * next() } else { 0.0 };
                program.waypoints.push(w);
            }
            let Ok((plan, zones)) = timed(&program, &cx) else {
                continue;
            };
            // One joint's limit drawn in across the range its waypoints span: where the
            // path crosses it at speed, the braking reaches it first, sooner the faster.
            let mut tight = plan.limits;
            let i = (next() * robot.dof() as f64) as usize % robot.dof();
            let lowest = plan
                .joints
                .iter()
                .map(|q| q[i])
                .fold(f64::INFINITY, f64::min);
            let highest = plan
                .joints
                .iter()
                .map(|q| q[i])
                .fold(f64::NEG_INFINITY, f64::max);
            let at = lowest + (highest - lowest) * (0.3 + 0.8 * next());
            if next() < 0.5 {
                tight.hi[i] = at;
            } else {
                tight.lo[i] = lowest + highest - at;
            }
            let skipped = first_braking(&robot, &plan.path, &tight, &zones, Scan::Skip);
            let every = first_braking(&robot, &plan.path, &tight, &zones, Scan::Every);
            assert_eq!(skipped, every);
            compared += 1;
            refused += usize::from(every.is_some());
        }
        assert!(compared >= 100, "only {compared} programs could be timed");
        assert!(
            refused >= 10 && refused < compared,
            "{refused} of {compared} programs braked into a limit: the comparison shows little"
        );
    }
}
