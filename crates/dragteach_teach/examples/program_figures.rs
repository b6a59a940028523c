//! Figures of teach programs, natively: how long checking and timing a 100-waypoint program
//! takes, and how a 4-waypoint program runs through the controller on the simulated arm
//! (the worst joint velocity, acceleration and jerk of the command stream over their
//! limits, the fastest watched point over the cap, and the distance and joint error at each
//! waypoint).
//!
//! `cargo run --release -p dragteach_teach --example program_figures`

use std::time::Instant;

use dragteach_core::safety::{JudgeLimits, StreamJudge};
use dragteach_core::{
    AdmittanceParams, Controller, JointVector, Robot, SafetyConfig, SimArm, Vec3,
};
use dragteach_teach::program::many_waypoints;
use dragteach_teach::{CheckContext, Motion, Program, ProgramRun, Waypoint, plan};

const DT: f64 = 1e-3;

fn q4(v: [f64; 4]) -> JointVector {
    let mut q = JointVector::zeros();
    q.as_mut_slice()[..4].copy_from_slice(&v);
    q
}

fn main() {
    let robot = Robot::paper_arm();
    let params = AdmittanceParams::default();
    let safety = SafetyConfig::default();
    let cx = CheckContext {
        robot: &robot,
        params: &params,
        safety: &safety,
    };

    let big = many_waypoints(&robot, 100);
    let mut times = Vec::new();
    let mut duration = 0.0;
    for _ in 0..20 {
        let start = Instant::now();
        let p = match plan(&big, &cx) {
            Ok(p) => p,
            Err(report) => {
                eprintln!("{report}");
                std::process::exit(1);
            }
        };
        times.push(start.elapsed().as_secs_f64());
        duration = p.path.duration_s();
    }
    times.sort_by(f64::total_cmp);
    println!(
        "100 waypoints: checked and timed in {:.2} ms (median of 20; fastest {:.2} ms); {:.1} s of motion",
        1e3 * times[times.len() / 2],
        1e3 * times[0],
        duration
    );

    // The four waypoints of the tests, run through the controller.
    let mut four = Program::new("four".into());
    for (q, motion) in [
        ([0.1, 0.75, -0.55, -1.1], Motion::Joint),
        ([0.6, 0.6, -0.8, -0.8], Motion::Joint),
        ([0.9, 0.75, -1.0, -0.5], Motion::Line),
        ([0.4, 0.9, -0.5, -1.2], Motion::Line),
    ] {
        let mut w = Waypoint::taught(&robot, &q4(q), String::new());
        w.motion = motion;
        w.speed = 1.0;
        four.waypoints.push(w);
    }
    let Ok(four_plan) = plan(&four, &cx) else {
        eprintln!("the four-waypoint program was refused");
        std::process::exit(1);
    };
    let mut arm = SimArm::new(&robot, robot.home());
    let Ok(mut c) = Controller::with_safety(robot.clone(), params.clone(), safety.clone()) else {
        std::process::exit(1);
    };
    c.sync_to(arm.q());
    let Ok(mut run) = ProgramRun::start(&four_plan, &robot, &c.output().q_command, 1.0) else {
        std::process::exit(1);
    };
    let mut commands = Vec::new();
    let mut t = 0.0;
    while !run.is_over() && t < 60.0 {
        t += DT;
        let sp = run.advance(DT, c.output());
        c.set_joint_setpoint(sp.as_ref());
        let _ = c.set_force([0.0; 3], t);
        let q = c.tick(t, arm.q()).q_command;
        arm.step(&q, DT);
        commands.push(q);
    }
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

    let mut judge = StreamJudge::new(&robot, safety.zones());
    let limits = JudgeLimits::of(
        &robot,
        params.joint_limit_margin_rad,
        params.joint_speed_fraction,
        params.speed_cap_m_per_s,
    );
    for q in &commands {
        judge.observe(q, DT, &limits);
    }
    println!(
        "4 waypoints, {:.2} s with the approach: worst ratios over the limits: joint velocity {:.3}, acceleration {:.3}, jerk {:.3}; fastest point over the cap {:.3}",
        t,
        worst[0],
        worst[1],
        worst[2],
        judge.report().worst_cap_ratio
    );
    for (k, w) in four.waypoints.iter().enumerate() {
        let target = Vec3::from(w.position_m);
        let Some((best, err)) = commands
            .iter()
            .map(|q| (q, (robot.fk(q) - target).norm()))
            .min_by(|a, b| a.1.total_cmp(&b.1))
        else {
            continue;
        };
        let taught = four_plan.joints[k];
        println!(
            "  waypoint {}: {:.2e} m from it, joints {:.2e} rad from the taught ones",
            k + 1,
            err,
            (best - taught).amax()
        );
    }
}
