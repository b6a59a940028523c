//! Programs run through the controller and its safety envelope on the simulated arm, judged
//! on the command stream that leaves the controller (forward kinematics of consecutive
//! commands), never on the variables the planner caps.

#[cfg(target_family = "wasm")]
use wasm_bindgen_test::wasm_bindgen_test as test;
#[cfg(target_family = "wasm")]
wasm_bindgen_test::wasm_bindgen_test_configure!(run_in_browser);

use dragteach_core::safety::{JudgeLimits, StreamJudge, ZoneKind, ZoneSpec};
use dragteach_core::{
    AdmittanceParams, ControlMode, Controller, JointVector, Robot, SafetyConfig, SimArm,
};
use dragteach_teach::{
    CheckContext, JointTrajectory, Motion, Part, Plan, Problem, Program, ProgramRun, RunPhase,
    StopReason, Waypoint, plan,
};

const DT: f64 = 1e-3;

fn q4(v: [f64; 4]) -> JointVector {
    let mut q = JointVector::zeros();
    q.as_mut_slice()[..4].copy_from_slice(&v);
    q
}

/// Four waypoints taught on one elbow: a joint motion, two straight lines, a joint motion.
fn four_waypoints(robot: &Robot) -> Program {
    let mut p = Program::new("four".into());
    let taught = [
        ([0.1, 0.75, -0.55, -1.1], Motion::Joint),
        ([0.6, 0.6, -0.8, -0.8], Motion::Joint),
        ([0.9, 0.75, -1.0, -0.5], Motion::Line),
        ([0.4, 0.9, -0.5, -1.2], Motion::Line),
    ];
    for (k, (q, motion)) in taught.into_iter().enumerate() {
        let mut w = Waypoint::taught(robot, &q4(q), format!("P{}", k + 1));
        w.motion = motion;
        w.speed = 1.0;
        p.waypoints.push(w);
    }
    p
}

struct Rig {
    c: Controller,
    arm: SimArm,
    t: f64,
    commands: Vec<JointVector>,
}

impl Rig {
    fn new(safety: SafetyConfig) -> Self {
        let robot = Robot::paper_arm();
        let arm = SimArm::new(&robot, robot.home());
        let mut c =
            Controller::with_safety(robot, AdmittanceParams::default(), safety).expect("valid");
        c.sync_to(arm.q());
        Self {
            c,
            arm,
            t: 0.0,
            commands: Vec::new(),
        }
    }

    fn plan(&self, program: &Program) -> Result<Plan, dragteach_teach::ProgramReport> {
        plan(
            program,
            &CheckContext {
                robot: self.c.robot(),
                params: self.c.params(),
                safety: self.c.safety(),
            },
        )
    }

    /// One tick with the run feeding the controller (and a hand force).
    fn tick(&mut self, run: &mut ProgramRun, force: [f64; 3]) {
        self.t += DT;
        let sp = run.advance(DT, self.c.output());
        self.c.set_joint_setpoint(sp.as_ref());
        self.c.set_force(force, self.t).expect("finite");
        let q = self.c.tick(self.t, self.arm.q()).q_command;
        self.arm.step(&q, DT);
        self.commands.push(q);
    }

    fn run_until_over(&mut self, run: &mut ProgramRun, most_s: f64) {
        let ticks = (most_s / DT) as usize;
        for _ in 0..ticks {
            self.tick(run, [0.0; 3]);
            if run.is_over() {
                break;
            }
        }
    }
}

/// The worst joint velocity, acceleration and jerk of a command stream over their limits,
/// by differences of consecutive commands.
fn derivative_ratios(robot: &Robot, commands: &[JointVector]) -> [f64; 3] {
    let mut worst = [0.0f64; 3];
    for w in commands.windows(4) {
        let v = (w[1] - w[0]) / DT;
        let a = (w[2] - w[1] * 2.0 + w[0]) / (DT * DT);
        let j = (w[3] - w[2] * 3.0 + w[1] * 3.0 - w[0]) / (DT * DT * DT);
        for i in 0..robot.dof() {
            worst[0] = worst[0].max(v[i].abs() / robot.max_velocity()[i]);
            worst[1] = worst[1].max(a[i].abs() / robot.max_acceleration()[i]);
            worst[2] = worst[2].max(j[i].abs() / robot.max_jerk()[i]);
        }
    }
    worst
}

fn judge(rig: &Rig) -> dragteach_core::safety::JudgeReport {
    let robot = rig.c.robot();
    let p = rig.c.params();
    let mut judge = StreamJudge::new(robot, rig.c.safety().zones());
    let limits = JudgeLimits::of(
        robot,
        p.joint_limit_margin_rad,
        p.joint_speed_fraction,
        p.speed_cap_m_per_s,
    );
    for q in &rig.commands {
        judge.observe(q, DT, &limits);
    }
    *judge.report()
}

#[test]
fn a_four_waypoint_program_passes_each_waypoint_as_taught_within_every_limit() {
    let mut rig = Rig::new(SafetyConfig::default());
    let robot = rig.c.robot().clone();
    let program = four_waypoints(&robot);
    let plan = rig.plan(&program).expect("a clear program");
    let from = rig.c.output().q_command;
    let mut run = ProgramRun::start(&plan, &robot, &from, 1.0).expect("runs");
    rig.run_until_over(&mut run, 60.0);
    assert_eq!(run.status().phase, RunPhase::Done);
    // Back to guiding once the run has handed back.
    rig.c.set_joint_setpoint(None);
    for w in &program.waypoints {
        let taught = robot
            .joints_from_slice(w.q_rad.as_deref().expect("taught"))
            .expect("four joints");
        let target = dragteach_core::Vec3::from(w.position_m);
        let (k, err) = rig
            .commands
            .iter()
            .map(|q| (robot.fk(q) - target).norm())
            .enumerate()
            .fold(
                (0, f64::INFINITY),
                |b, (k, e)| if e < b.1 { (k, e) } else { b },
            );
        assert!(err < 0.001, "{}: {err} m", w.name);
        let dq = (rig.commands[k] - taught).amax();
        assert!(dq < 0.01, "{}: joints {dq} rad off", w.name);
    }
    let [v, a, j] = derivative_ratios(&robot, &rig.commands);
    assert!(v <= 1.0 && a <= 1.0 && j <= 1.0, "ratios {v} {a} {j}");
    let report = judge(&rig);
    assert!(report.clean(1e-9), "{report:?}");
    assert!(report.worst_cap_ratio <= 1.0);
    // The straight lines are straight: between P2 and P3 the tool stays on the line.
    let (p2, p3) = (
        dragteach_core::Vec3::from(program.waypoints[1].position_m),
        dragteach_core::Vec3::from(program.waypoints[2].position_m),
    );
    let closest = |target: dragteach_core::Vec3| {
        rig.commands
            .iter()
            .map(|q| (robot.fk(q) - target).norm())
            .enumerate()
            .fold(
                (0, f64::INFINITY),
                |b, (k, e)| if e < b.1 { (k, e) } else { b },
            )
            .0
    };
    let (k2, k3) = (closest(p2), closest(p3));
    assert!(k2 < k3);
    let on_line = rig.commands[k2..k3]
        .iter()
        .map(|q| robot.fk(q))
        .filter(|p| (p - p2).norm() > 0.002 && (p - p3).norm() > 0.002)
        .filter(|p| {
            let u = (p - p2).dot(&(p3 - p2)) / (p3 - p2).norm_squared();
            (0.05..0.95).contains(&u)
        })
        .map(|p| {
            let u = (p - p2).dot(&(p3 - p2)) / (p3 - p2).norm_squared();
            (p - (p2 + (p3 - p2) * u)).norm()
        })
        .fold(0.0, f64::max);
    assert!(on_line < 5e-4, "{on_line} m off the line");
}

#[test]
fn a_blend_rounds_the_corner_without_stopping_and_within_its_radius() {
    let mut rig = Rig::new(SafetyConfig::default());
    let robot = rig.c.robot().clone();
    let mut program = four_waypoints(&robot);
    let radius = 0.03;
    program.waypoints[1].blend_radius_m = radius;
    let plan = rig.plan(&program).expect("clear");
    let from = rig.c.output().q_command;
    let mut run = ProgramRun::start(&plan, &robot, &from, 1.0).expect("runs");
    rig.run_until_over(&mut run, 60.0);
    let corner = dragteach_core::Vec3::from(program.waypoints[1].position_m);
    let near: Vec<(f64, f64)> = rig
        .commands
        .windows(2)
        .map(|w| {
            let p = robot.fk(&w[1]);
            ((p - corner).norm(), (p - robot.fk(&w[0])).norm() / DT)
        })
        .filter(|(d, _)| *d < radius)
        .collect();
    assert!(!near.is_empty());
    let slowest = near.iter().map(|(_, v)| *v).fold(f64::INFINITY, f64::min);
    assert!(slowest > 0.01, "the arm stops in the blend: {slowest} m/s");
    let closest = near.iter().map(|(d, _)| *d).fold(f64::INFINITY, f64::min);
    assert!(
        closest > 0.001,
        "the corner is rounded, not passed: {closest}"
    );
    let [v, a, j] = derivative_ratios(&robot, &rig.commands);
    assert!(v <= 1.0 && a <= 1.0 && j <= 1.0, "ratios {v} {a} {j}");
    assert!(judge(&rig).clean(1e-9));
    // The two segments overlap in time.
    let s = plan.path.segments();
    assert!(s[1].start_s < s[0].end_s() - 0.05);
}

#[test]
fn pause_step_resume_and_the_override_stay_on_the_path_within_the_limits() {
    let mut rig = Rig::new(SafetyConfig::default());
    let robot = rig.c.robot().clone();
    let program = four_waypoints(&robot);
    let plan = rig.plan(&program).expect("clear");
    let from = rig.c.output().q_command;
    let mut run = ProgramRun::start(&plan, &robot, &from, 1.0).expect("runs");
    for _ in 0..2500 {
        rig.tick(&mut run, [0.0; 3]);
    }
    run.pause();
    for _ in 0..2000 {
        rig.tick(&mut run, [0.0; 3]);
    }
    assert_eq!(run.status().phase, RunPhase::Paused);
    let n = rig.commands.len();
    assert!(
        (rig.commands[n - 1] - rig.commands[n - 2]).amax() < 1e-12,
        "at rest"
    );
    // A step runs to the next waypoint and stops there.
    let next = run.status().waypoint;
    run.step();
    for _ in 0..15000 {
        rig.tick(&mut run, [0.0; 3]);
        if run.status().phase == RunPhase::Paused {
            break;
        }
    }
    assert_eq!(run.status().phase, RunPhase::Paused);
    let at = robot.fk(rig.commands.last().expect("ticked"));
    let target = dragteach_core::Vec3::from(program.waypoints[next].position_m);
    assert!((at - target).norm() < 0.001, "stepped to waypoint {next}");
    run.set_override(0.3).expect("in range");
    assert!(run.set_override(0.05).is_err());
    run.resume();
    rig.run_until_over(&mut run, 120.0);
    assert_eq!(run.status().phase, RunPhase::Done);
    let [v, a, j] = derivative_ratios(&robot, &rig.commands);
    assert!(v <= 1.0 && a <= 1.0 && j <= 1.0, "ratios {v} {a} {j}");
    assert!(judge(&rig).clean(1e-9));
}

#[test]
fn a_push_or_the_estop_ends_a_run_and_the_arm_brakes_within_the_envelope() {
    for interrupt in ["push", "estop"] {
        let mut rig = Rig::new(SafetyConfig::default());
        let robot = rig.c.robot().clone();
        let plan = rig.plan(&four_waypoints(&robot)).expect("clear");
        let from = rig.c.output().q_command;
        let mut run = ProgramRun::start(&plan, &robot, &from, 1.0).expect("runs");
        for _ in 0..3000 {
            rig.tick(&mut run, [0.0; 3]);
        }
        let force = if interrupt == "push" {
            [0.0, 0.0, 40.0]
        } else {
            rig.c.estop();
            [0.0; 3]
        };
        rig.tick(&mut run, force);
        rig.tick(&mut run, [0.0; 3]);
        assert_eq!(run.status().phase, RunPhase::Stopped);
        let reason = if interrupt == "push" {
            StopReason::Pushed
        } else {
            StopReason::EStop
        };
        assert_eq!(run.status().stopped, Some(reason));
        for _ in 0..2000 {
            rig.tick(&mut run, [0.0; 3]);
        }
        let n = rig.commands.len();
        assert!(
            (rig.commands[n - 1] - rig.commands[n - 2]).amax() < 1e-12,
            "at rest"
        );
        assert!(judge(&rig).clean(1e-9), "{interrupt}");
        if interrupt == "push" {
            assert_eq!(rig.c.output().mode, ControlMode::Guiding);
        }
    }
}

#[test]
fn an_unreachable_point_and_a_segment_through_a_zone_are_refused_with_their_reasons() {
    let rig = Rig::new(SafetyConfig::default());
    let robot = rig.c.robot().clone();
    let mut program = four_waypoints(&robot);
    program.waypoints[2].q_rad = None;
    program.waypoints[2].position_m = [1.5, 0.2, 0.4];
    program.waypoints[2].motion = Motion::Joint;
    let report = rig.plan(&program).expect_err("out of reach");
    let issue = report
        .issues
        .iter()
        .find(|i| i.waypoint == 2 && i.part == Part::Point)
        .expect("the third waypoint");
    assert!(
        matches!(issue.problem, Problem::Unreachable { distance_m } if distance_m > 0.3),
        "{issue:?}"
    );
    assert!(issue.message.contains("out of reach"));

    // A keep-out box in the middle of the straight line from P2 to P3.
    let program = four_waypoints(&robot);
    let (a, b) = (
        program.waypoints[1].position_m,
        program.waypoints[2].position_m,
    );
    let mid: [f64; 3] = std::array::from_fn(|k| 0.5 * (a[k] + b[k]));
    let zone = ZoneSpec {
        name: "fixture".into(),
        kind: ZoneKind::KeepOut,
        min_m: Some(std::array::from_fn(|k| mid[k] - 0.02)),
        max_m: Some(std::array::from_fn(|k| mid[k] + 0.02)),
        z_m: None,
    };
    let safety = SafetyConfig::default()
        .with_zones(vec![zone])
        .expect("a valid zone");
    let rig = Rig::new(safety);
    let report = rig.plan(&program).expect_err("through the zone");
    assert_eq!(report.issues.len(), 1, "{report}");
    let issue = &report.issues[0];
    assert_eq!((issue.waypoint, issue.part), (2, Part::Segment));
    assert!(
        matches!(&issue.problem, Problem::InZone { zone, point, .. } if zone == "fixture" && point == "the tool"),
        "{issue:?}"
    );
    assert!(report.to_string().contains("segment to waypoint 3"));
}

#[test]
fn the_joint_trajectory_export_reads_back_and_follows_the_plan() {
    let rig = Rig::new(SafetyConfig::default());
    let robot = rig.c.robot().clone();
    let plan = rig.plan(&four_waypoints(&robot)).expect("clear");
    let names: Vec<String> = robot
        .description()
        .joints
        .iter()
        .map(|j| j.name.clone())
        .collect();
    let t = JointTrajectory::of(&plan, &names);
    let json = t.to_json();
    assert!(json.contains("\"joint_names\":[\"q1\",\"q2\",\"q3\",\"q4\"]"));
    assert!(json.contains("\"time_from_start\":{\"sec\":0,\"nanosec\":0}"));
    let back = JointTrajectory::from_json(&json).expect("reads back");
    assert_eq!(back, t);
    let last = back.points.last().expect("points");
    assert!((last.time_from_start.as_s() - plan.path.duration_s()).abs() < 1e-9);
    let end = plan.joints.last().expect("waypoints");
    for i in 0..4 {
        assert!((last.positions[i] - end[i]).abs() < 1e-9);
        assert!(last.velocities[i].abs() < 1e-9);
    }
    // Consecutive points agree with their velocities (central differences).
    for w in back.points.windows(3) {
        let dt = w[2].time_from_start.as_s() - w[0].time_from_start.as_s();
        if (dt - 0.04).abs() > 1e-9 {
            continue;
        }
        for i in 0..4 {
            let v = (w[2].positions[i] - w[0].positions[i]) / dt;
            assert!(
                (v - w[1].velocities[i]).abs() < 0.02,
                "{v} vs {}",
                w[1].velocities[i]
            );
        }
    }
}

/// A refusal's words (as a bridge sends them) read back to the same issues, each under its
/// waypoint and part, whatever the reasons hold (`:` and `;` included).
#[test]
fn a_report_read_back_from_its_words_keeps_every_issue_where_it_was() {
    use dragteach_teach::{Issue, Part, Problem, ProgramReport};
    let issue = |waypoint, part, problem: Problem| Issue {
        waypoint,
        part,
        message: problem.to_string(),
        problem,
    };
    let report = ProgramReport {
        issues: vec![
            issue(0, Part::Program, Problem::Count { count: 0, max: 100 }),
            issue(1, Part::Point, Problem::Unreachable { distance_m: 0.35 }),
            issue(
                2,
                Part::Segment,
                Problem::Braking {
                    what: "joint 2".into(),
                },
            ),
            issue(10, Part::Segment, Problem::ElbowChange),
        ],
    };
    let read = ProgramReport::from_refusal(&report.to_string()).expect("a report");
    let at = |r: &ProgramReport| -> Vec<(usize, Part, String)> {
        r.issues
            .iter()
            .map(|i| (i.waypoint, i.part, i.message.clone()))
            .collect()
    };
    assert_eq!(at(&read), at(&report));
    assert!(ProgramReport::from_refusal("the bridge is busy").is_none());
}
