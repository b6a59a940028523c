//! An independent judge of a command stream: it sees only consecutive joint commands and
//! works out, by forward kinematics, how fast each joint and each watched point (every joint
//! origin and the tool point) moved, how each joint's speed changed, and whether the command
//! left its limits or entered a zone. It shares no state with the envelope; tests and
//! `dragteach bench` use it to judge the envelope on what leaves the controller.
//!
//! When a limit is tightened below the motion under way (a lower cap, a larger margin), a
//! commanded stop needs time: the judge then holds the stream to the old limit until it is
//! back under the new one (a braking-ramp monitor, as safety controllers do), and reports the
//! longest such ramp.

use nalgebra::Matrix3;

use super::{WatchedPoints, ZoneSet};
use crate::ik::task::rotation_error;
use crate::robot::{JointVector, Robot};

/// The limits a stream must keep at one command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JudgeLimits {
    /// Lowest joint command (limit plus margin), rad.
    pub lo: JointVector,
    /// Highest joint command (limit minus margin), rad.
    pub hi: JointVector,
    /// Joint speed limits, rad/s.
    pub max_speed: JointVector,
    /// Joint acceleration limits, rad/s².
    pub max_acceleration: JointVector,
    /// Cap on the speed of every watched point, m/s.
    pub cap_m_per_s: f64,
    /// Cap on the tool frame's angular speed, rad/s (infinite: not judged).
    pub angular_cap_rad_per_s: f64,
}

impl JudgeLimits {
    /// The limits of a robot with a margin, a joint speed fraction and a cap.
    pub fn of(robot: &Robot, margin_rad: f64, speed_fraction: f64, cap_m_per_s: f64) -> Self {
        let mut lo = JointVector::zeros();
        let mut hi = JointVector::zeros();
        for i in 0..robot.dof() {
            lo[i] = robot.min()[i] + margin_rad;
            hi[i] = robot.max()[i] - margin_rad;
        }
        Self {
            lo,
            hi,
            max_speed: robot.max_velocity() * speed_fraction,
            max_acceleration: *robot.max_acceleration(),
            cap_m_per_s,
            angular_cap_rad_per_s: f64::INFINITY,
        }
    }

    /// The limits the controller holds under `params`: the joint limit margin, the joint
    /// speed fraction, the speed cap and the angular speed cap.
    pub fn in_force(robot: &Robot, params: &crate::AdmittanceParams) -> Self {
        Self::of(
            robot,
            params.joint_limit_margin_rad,
            params.joint_speed_fraction,
            params.speed_cap_m_per_s,
        )
        .with_angular_cap(params.angular_speed_cap_rad_per_s)
    }

    /// These limits with the tool frame's angular speed judged against `cap_rad_per_s`.
    pub fn with_angular_cap(mut self, cap_rad_per_s: f64) -> Self {
        self.angular_cap_rad_per_s = cap_rad_per_s;
        self
    }
}

/// What the judge found. Ratios are measured over allowed (≤ 1 keeps the limit).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct JudgeReport {
    /// Commands judged.
    pub commands: u64,
    /// Worst joint speed over its limit.
    pub worst_joint_speed_ratio: f64,
    /// Worst change of a joint's speed over its acceleration limit.
    pub worst_joint_acceleration_ratio: f64,
    /// Fastest tool point, m/s.
    pub worst_tool_speed_m_per_s: f64,
    /// Fastest joint origin, m/s.
    pub worst_origin_speed_m_per_s: f64,
    /// Fastest watched point over the cap in force.
    pub worst_cap_ratio: f64,
    /// Fastest turn of the tool frame, rad/s.
    pub worst_angular_speed_rad_per_s: f64,
    /// Fastest turn of the tool frame over the angular cap in force.
    pub worst_angular_cap_ratio: f64,
    /// Commands with a joint outside its limits that was not moving back in.
    pub joint_limit_violations: u64,
    /// Farthest a joint went past its limit, rad.
    pub worst_limit_excess_rad: f64,
    /// Commands with a watched point in a zone it may not be in (deeper than before).
    pub zone_violations: u64,
    /// Deepest a point went into a zone, m.
    pub worst_zone_depth_m: f64,
    /// Longest time the stream took to come under a tightened limit, s.
    pub longest_ramp_s: f64,
}

impl JudgeReport {
    /// True when every ratio is ≤ 1 (with `tolerance` for rounding) and nothing was
    /// violated.
    pub fn clean(&self, tolerance: f64) -> bool {
        self.worst_joint_speed_ratio <= 1.0 + tolerance
            && self.worst_joint_acceleration_ratio <= 1.0 + tolerance
            && self.worst_cap_ratio <= 1.0 + tolerance
            && self.worst_angular_cap_ratio <= 1.0 + tolerance
            && self.joint_limit_violations == 0
            && self.zone_violations == 0
    }

    /// The worse of two reports, figure by figure.
    pub fn merge(&mut self, other: &JudgeReport) {
        self.commands += other.commands;
        self.worst_joint_speed_ratio = self
            .worst_joint_speed_ratio
            .max(other.worst_joint_speed_ratio);
        self.worst_joint_acceleration_ratio = self
            .worst_joint_acceleration_ratio
            .max(other.worst_joint_acceleration_ratio);
        self.worst_tool_speed_m_per_s = self
            .worst_tool_speed_m_per_s
            .max(other.worst_tool_speed_m_per_s);
        self.worst_origin_speed_m_per_s = self
            .worst_origin_speed_m_per_s
            .max(other.worst_origin_speed_m_per_s);
        self.worst_cap_ratio = self.worst_cap_ratio.max(other.worst_cap_ratio);
        self.worst_angular_speed_rad_per_s = self
            .worst_angular_speed_rad_per_s
            .max(other.worst_angular_speed_rad_per_s);
        self.worst_angular_cap_ratio = self
            .worst_angular_cap_ratio
            .max(other.worst_angular_cap_ratio);
        self.joint_limit_violations += other.joint_limit_violations;
        self.worst_limit_excess_rad = self
            .worst_limit_excess_rad
            .max(other.worst_limit_excess_rad);
        self.zone_violations += other.zone_violations;
        self.worst_zone_depth_m = self.worst_zone_depth_m.max(other.worst_zone_depth_m);
        self.longest_ramp_s = self.longest_ramp_s.max(other.longest_ramp_s);
    }
}

/// Judges a stream of joint commands. See the module docs.
#[derive(Debug, Clone)]
pub struct StreamJudge {
    robot: Robot,
    zones: ZoneSet,
    prev: Option<(JointVector, WatchedPoints)>,
    prev_step: Option<JointVector>,
    prev_limits: Option<JudgeLimits>,
    /// Joints braking after their speed limit was lowered under them.
    speed_ramp: [bool; crate::MAX_JOINTS],
    /// Joints braking outward after their limit (margin) was tightened past them.
    position_ramp: [bool; crate::MAX_JOINTS],
    /// The stream braking after the cap was lowered under it.
    cap_ramp: bool,
    /// The stream braking after the angular cap was lowered under it.
    angular_ramp: bool,
    /// The tool frame's orientation at the previous command.
    prev_rotation: Matrix3<f64>,
    ramp_s: f64,
    /// Per point and zone, the shallowest the point has been.
    zone_best: Option<[super::Allowance; crate::MAX_JOINTS + 1]>,
    report: JudgeReport,
}

/// Rounding allowance on distances, m or rad.
const EPS: f64 = 1e-9;
/// Relative rounding allowance on speeds: a stream at its limit is not over it.
const REL: f64 = 1e-9;

impl StreamJudge {
    /// A judge for a robot and its zones.
    pub fn new(robot: &Robot, zones: &ZoneSet) -> Self {
        Self {
            robot: robot.clone(),
            zones: *zones,
            prev: None,
            prev_step: None,
            prev_limits: None,
            speed_ramp: [false; crate::MAX_JOINTS],
            position_ramp: [false; crate::MAX_JOINTS],
            cap_ramp: false,
            angular_ramp: false,
            prev_rotation: Matrix3::identity(),
            ramp_s: 0.0,
            zone_best: None,
            report: JudgeReport::default(),
        }
    }

    /// What it found so far.
    pub fn report(&self) -> &JudgeReport {
        &self.report
    }

    /// Forgets the motion: a deliberate re-sync of the command to where the arm is (start-up,
    /// a reset) starts a new stream; the arm itself does not move.
    pub fn restart(&mut self) {
        self.prev = None;
        self.prev_step = None;
        self.speed_ramp = [false; crate::MAX_JOINTS];
        self.position_ramp = [false; crate::MAX_JOINTS];
        self.cap_ramp = false;
        self.angular_ramp = false;
        self.ramp_s = 0.0;
        self.zone_best = None;
    }

    /// Judges the next command, `dt_s` after the previous one, under `limits`.
    pub fn observe(&mut self, q: &JointVector, dt_s: f64, limits: &JudgeLimits) {
        let n = self.robot.dof();
        let chain = self.robot.chain(q);
        let points = WatchedPoints::of(&chain);
        if self.prev.is_none() {
            // A stream starts at rest.
            self.prev_step = Some(JointVector::zeros());
        }
        let step = self.prev.map_or(JointVector::zeros(), |(p, _)| q - p);
        let prev_step = self.prev_step.unwrap_or_else(JointVector::zeros);
        let speeds: [f64; crate::MAX_JOINTS + 1] = {
            let mut s = [0.0; crate::MAX_JOINTS + 1];
            if let Some((_, p)) = &self.prev {
                for (k, v) in s.iter_mut().enumerate().take(points.count) {
                    *v = (points.points[k] - p.points[k]).norm() / dt_s;
                }
            }
            s
        };
        let fastest = speeds.iter().copied().fold(0.0, f64::max);

        // A limit tightened under the motion starts a braking ramp.
        if let Some(old) = self.prev_limits {
            for i in 0..n {
                let prev_speed = prev_step[i].abs() / dt_s;
                if limits.max_speed[i] < old.max_speed[i]
                    && prev_speed > limits.max_speed[i] * (1.0 + REL)
                {
                    self.speed_ramp[i] = true;
                }
                // Moving toward a limit that closed in: braking may carry it past.
                if (limits.hi[i] < old.hi[i] && prev_step[i] > 0.0)
                    || (limits.lo[i] > old.lo[i] && prev_step[i] < 0.0)
                {
                    self.position_ramp[i] = true;
                }
            }
            if limits.cap_m_per_s < old.cap_m_per_s && self.report.commands > 0 {
                self.cap_ramp = true;
            }
            if limits.angular_cap_rad_per_s < old.angular_cap_rad_per_s && self.report.commands > 0
            {
                self.angular_ramp = true;
            }
        }
        self.prev_limits = Some(*limits);
        let r = &mut self.report;
        r.commands += 1;

        // Joint limits: inside, or moving back in (or braking, in a ramp).
        let mut outside = false;
        let mut exempted = false;
        for i in 0..n {
            let excess = (limits.lo[i] - q[i]).max(q[i] - limits.hi[i]);
            if excess > EPS {
                let before = self.prev.map_or(f64::INFINITY, |(p, _)| {
                    (limits.lo[i] - p[i]).max(p[i] - limits.hi[i])
                });
                let braking = self.position_ramp[i] && step[i].abs() <= prev_step[i].abs() + EPS;
                if excess > before + EPS {
                    if braking {
                        exempted = true;
                    } else {
                        outside = true;
                        r.worst_limit_excess_rad = r.worst_limit_excess_rad.max(excess);
                    }
                } else {
                    self.position_ramp[i] = false;
                }
            } else if step[i] * prev_step[i] <= 0.0 || step[i].abs() > prev_step[i].abs() + EPS {
                // Inside, and stopped, turned or speeding up again: the braking is over.
                self.position_ramp[i] = false;
            }
        }
        if outside {
            r.joint_limit_violations += 1;
        }

        // Zones: never past a wall; a point that started past one never deeper than the
        // shallowest it has been (plus the envelope's stated tolerance).
        let mut in_zone = false;
        let best = self.zone_best.get_or_insert_with(|| {
            let mut b = [[f64::NEG_INFINITY; super::MAX_ZONES]; crate::MAX_JOINTS + 1];
            for (k, slot) in b.iter_mut().enumerate().take(points.count) {
                *slot = self.zones.violations(&points.points[k]);
            }
            b
        });
        for (point, best) in points.as_slice().iter().zip(best.iter_mut()) {
            let depth = self.zones.violations(point);
            for (b, d) in best.iter_mut().zip(depth.iter()).take(self.zones.len()) {
                let allowed = if *b > 0.0 {
                    *b + super::STARTED_INSIDE_TOLERANCE_M
                } else {
                    0.0
                };
                if *d > allowed + EPS {
                    in_zone = true;
                    r.worst_zone_depth_m = r.worst_zone_depth_m.max(*d);
                }
                *b = b.min(*d);
            }
        }
        if in_zone {
            r.zone_violations += 1;
        }

        if self.prev.is_some() {
            for i in 0..n {
                let speed = step[i].abs() / dt_s;
                let ratio = if self.speed_ramp[i] && speed > limits.max_speed[i] * (1.0 + REL) {
                    // Braking toward the lowered limit: allowed while it slows down.
                    exempted = true;
                    if step[i].abs() <= prev_step[i].abs() + EPS {
                        0.0
                    } else {
                        f64::INFINITY
                    }
                } else {
                    self.speed_ramp[i] = false;
                    if limits.max_speed[i] > 0.0 {
                        speed / limits.max_speed[i]
                    } else if step[i].abs() > EPS {
                        f64::INFINITY
                    } else {
                        0.0
                    }
                };
                r.worst_joint_speed_ratio = r.worst_joint_speed_ratio.max(ratio);
                let accel = (step[i] - prev_step[i]).abs() / (dt_s * dt_s);
                r.worst_joint_acceleration_ratio = r
                    .worst_joint_acceleration_ratio
                    .max(accel / limits.max_acceleration[i]);
            }
            r.worst_tool_speed_m_per_s = r.worst_tool_speed_m_per_s.max(speeds[points.count - 1]);
            for &s in &speeds[..points.count - 1] {
                r.worst_origin_speed_m_per_s = r.worst_origin_speed_m_per_s.max(s);
            }
            let joints_slowing = (0..n).all(|i| step[i].abs() <= prev_step[i].abs() + EPS);
            let ratio = if self.cap_ramp && fastest > limits.cap_m_per_s * (1.0 + REL) {
                exempted = true;
                if joints_slowing { 0.0 } else { f64::INFINITY }
            } else {
                self.cap_ramp = false;
                if limits.cap_m_per_s > 0.0 {
                    fastest / limits.cap_m_per_s
                } else if fastest > EPS {
                    f64::INFINITY
                } else {
                    0.0
                }
            };
            r.worst_cap_ratio = r.worst_cap_ratio.max(ratio);
            let angular = rotation_error(&chain.tool_rotation, &self.prev_rotation).norm() / dt_s;
            r.worst_angular_speed_rad_per_s = r.worst_angular_speed_rad_per_s.max(angular);
            let cap = limits.angular_cap_rad_per_s;
            let ratio = if self.angular_ramp && angular > cap * (1.0 + REL) {
                exempted = true;
                if joints_slowing { 0.0 } else { f64::INFINITY }
            } else {
                self.angular_ramp = false;
                if cap > 0.0 {
                    angular / cap
                } else if angular > EPS {
                    f64::INFINITY
                } else {
                    0.0
                }
            };
            r.worst_angular_cap_ratio = r.worst_angular_cap_ratio.max(ratio);
            self.prev_step = Some(step);
        }
        // The time a tightened limit was not yet met (the stream braking toward it).
        self.ramp_s = if exempted { self.ramp_s + dt_s } else { 0.0 };
        r.longest_ramp_s = r.longest_ramp_s.max(self.ramp_s);
        self.prev = Some((*q, points));
        self.prev_rotation = chain.tool_rotation;
    }
}
