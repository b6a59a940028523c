//! The command stream of a program's run on the page's arm, judged as it leaves the
//! controller: every tick's joint command, by an independent judge (`StreamJudge`: joint
//! speed and acceleration, the cap on every watched point's speed by forward kinematics, the
//! tool's turn, the limits and the zones), and each joint's jerk from four consecutive
//! commands against its jerk limit.

use dragteach_core::safety::{JudgeLimits, StreamJudge};
use dragteach_core::{AdmittanceParams, JointVector, Robot, SafetyConfig};
use serde::Serialize;

/// What the command stream of a run did, worst cases over its ratio to the limits (≤ 1
/// keeps a limit).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
#[cfg_attr(target_family = "wasm", derive(tsify::Tsify))]
pub struct StreamFigures {
    /// Commands judged.
    pub commands: u64,
    /// Worst joint speed over its limit (the speed fraction in force applied).
    pub worst_joint_speed_ratio: f64,
    /// Worst joint acceleration over its limit.
    pub worst_joint_acceleration_ratio: f64,
    /// Worst joint jerk over its limit.
    pub worst_joint_jerk_ratio: f64,
    /// Fastest watched point (every joint origin and the tool) over the speed cap.
    pub worst_cap_ratio: f64,
    /// Fastest turn of the tool over the angular speed cap.
    pub worst_angular_cap_ratio: f64,
    /// Commands with a joint outside its limits (margin included).
    pub joint_limit_violations: u64,
    /// Commands inside a zone.
    pub zone_violations: u64,
}

/// Judges one run's commands, tick by tick.
#[derive(Debug, Clone)]
pub struct RunJudge {
    judge: StreamJudge,
    limits: JudgeLimits,
    max_jerk: JointVector,
    dof: usize,
    /// The last three commands, newest last.
    last: [JointVector; 3],
    worst_jerk_ratio: f64,
}

impl RunJudge {
    /// A judge of `robot`'s commands under `params` and `safety`, starting at the command
    /// `q` (the run starts from rest there).
    pub fn new(
        robot: &Robot,
        params: &AdmittanceParams,
        safety: &SafetyConfig,
        q: &JointVector,
    ) -> Self {
        let limits = JudgeLimits::in_force(robot, params);
        let mut judge = StreamJudge::new(robot, safety.zones());
        judge.observe(q, params.period_s, &limits);
        // At rest before the run: its history is the first command, held.
        Self {
            judge,
            limits,
            max_jerk: *robot.max_jerk(),
            dof: robot.dof(),
            last: [*q; 3],
            worst_jerk_ratio: 0.0,
        }
    }

    /// Judges the next command, `dt_s` after the last.
    pub fn observe(&mut self, q: &JointVector, dt_s: f64) {
        self.judge.observe(q, dt_s, &self.limits);
        let [a, b, c] = &self.last;
        // From the steps, not the positions: the third difference of values near a radian
        // over dt³ would be mostly rounding.
        let (s1, s2, s3) = (b - a, c - b, q - c);
        let jerk = (s3 - s2 * 2.0 + s1) / (dt_s * dt_s * dt_s);
        for i in 0..self.dof {
            let ratio = jerk[i].abs() / self.max_jerk[i];
            self.worst_jerk_ratio = self.worst_jerk_ratio.max(ratio);
        }
        self.last = [self.last[1], self.last[2], *q];
    }

    /// The figures so far.
    pub fn figures(&self) -> StreamFigures {
        let r = self.judge.report();
        StreamFigures {
            commands: r.commands,
            worst_joint_speed_ratio: r.worst_joint_speed_ratio,
            worst_joint_acceleration_ratio: r.worst_joint_acceleration_ratio,
            worst_joint_jerk_ratio: self.worst_jerk_ratio,
            worst_cap_ratio: r.worst_cap_ratio,
            worst_angular_cap_ratio: r.worst_angular_cap_ratio,
            joint_limit_violations: r.joint_limit_violations,
            zone_violations: r.zone_violations,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A run that starts a joint at a speed in one tick shows the jerk of that start (the
    /// run starts from rest); one that holds still shows none.
    #[test]
    fn the_jerk_is_the_third_difference_of_the_commands() {
        let robot = Robot::paper_arm();
        let params = AdmittanceParams::default();
        let safety = SafetyConfig::default();
        let dt = params.period_s;
        let q0 = robot.home();
        let mut steady = RunJudge::new(&robot, &params, &safety, &q0);
        for _ in 0..10 {
            steady.observe(&q0, dt);
        }
        assert_eq!(steady.figures().worst_joint_jerk_ratio, 0.0);
        // From rest, one joint starts at 0.1 rad/s in one tick: a jerk of 0.1 / dt².
        let mut start = RunJudge::new(&robot, &params, &safety, &q0);
        let mut q = q0;
        for _ in 0..10 {
            q[1] += 0.1 * dt;
            start.observe(&q, dt);
        }
        let expected = 0.1 / (dt * dt) / robot.max_jerk()[1];
        let f = start.figures();
        assert!(
            (f.worst_joint_jerk_ratio - expected).abs() < 1e-6 * expected,
            "{f:?}"
        );
        assert!(
            f.worst_joint_acceleration_ratio > 1.0,
            "a step in speed breaks the acceleration limit: {f:?}"
        );
        assert_eq!(f.commands, 11);
    }
}
