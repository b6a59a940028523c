//! The safety envelope, judged on the command stream alone: forward kinematics of
//! consecutive `q_command`s by an independent judge ([`StreamJudge`]), never the variables
//! the controller caps. Random drags with forces up to ±200 N an axis, every IK method,
//! starts at, near and past the joint limits and at full stretch, random parameter changes
//! within the ceilings mid-drag, replays, joint moves, pushes, e-stops and zones.
#![cfg(not(target_family = "wasm"))]

use dragteach_core::ik::IkMethod;
use dragteach_core::random::random_zones;
use dragteach_core::safety::{JudgeLimits, JudgeReport, StreamJudge, ZoneKind, ZoneSpec};
use dragteach_core::{
    AdmittanceParams, ControlMode, Controller, JointVector, Robot, SafetyConfig, Vec3,
};
use proptest::prelude::*;

const DT: f64 = 1e-3;

/// A deterministic uniform source (the cases come from proptest's seeds).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
    fn chance(&mut self, p: f64) -> bool {
        self.next() < p
    }
}

/// The arm: each joint follows its command with a first-order lag and NO clamping, so a
/// start past the limits stays past them until the command brings it back.
struct Plant {
    q: JointVector,
}

impl Plant {
    fn step(&mut self, q_cmd: &JointVector) {
        let k = 1.0 - (-DT / 0.015f64).exp();
        self.q += (q_cmd - self.q) * k;
    }
}

#[derive(Debug, Clone, Copy)]
enum Start {
    Home,
    Random,
    AtLimits,
    PastLimits,
    Stretched,
}

fn start_pose(robot: &Robot, start: Start, rng: &mut Rng) -> JointVector {
    let n = robot.dof();
    let mut q = robot.home();
    match start {
        Start::Home => {}
        Start::Random => {
            for i in 0..n {
                q[i] = rng.range(robot.min()[i], robot.max()[i]);
            }
        }
        Start::AtLimits => {
            for i in 0..n {
                q[i] = if rng.chance(0.5) {
                    robot.min()[i]
                } else {
                    robot.max()[i]
                };
                if rng.chance(0.3) {
                    q[i] = rng.range(robot.min()[i], robot.max()[i]);
                }
            }
        }
        Start::PastLimits => {
            for i in 0..n {
                q[i] = rng.range(robot.min()[i], robot.max()[i]);
            }
            // q2 = 1.9 rad, as measured on the real arm, or another joint past a limit.
            let j = (rng.next() * n as f64) as usize % n;
            q[j] = if rng.chance(0.5) {
                robot.max()[j] + rng.range(0.0, 0.35)
            } else {
                robot.min()[j] - rng.range(0.0, 0.35)
            };
        }
        Start::Stretched => {
            q.fill(0.0);
            q[0] = rng.range(-3.0, 3.0);
        }
    }
    q
}

fn random_params(rng: &mut Rng, robot: &Robot) -> AdmittanceParams {
    let methods = if robot.planar_structure().is_some() {
        &IkMethod::ALL[..]
    } else {
        &IkMethod::ALL[..3]
    };
    AdmittanceParams {
        admittance_m_per_n_s: rng.range(0.0, 0.05),
        kp_per_s: rng.range(0.0, 50.0),
        ki_per_s2: if rng.chance(0.3) {
            rng.range(0.0, 20.0)
        } else {
            0.0
        },
        kd: rng.range(0.0, 3.0),
        speed_cap_m_per_s: rng.range(0.02, 0.25),
        acceleration_limit_m_per_s2: rng.range(0.1, 2.5),
        deadband_n: rng.range(2.0, 10.0),
        saturation_n: rng.range(5.0, 60.0),
        filter_time_constant_s: rng.range(0.0, 0.2),
        axis_mask: [rng.chance(0.85), rng.chance(0.85), rng.chance(0.85)],
        ik_method: methods[(rng.next() * methods.len() as f64) as usize % methods.len()],
        optimize: rng.chance(0.7),
        null_space_gain_per_s: rng.range(0.0, 20.0),
        joint_speed_fraction: rng.range(0.1, 1.0),
        joint_limit_margin_rad: rng.range(0.01, 0.2),
        max_following_error_rad: rng.range(0.01, 0.2),
        blend_time_s: rng.range(0.0, 0.5),
        ..AdmittanceParams::default()
    }
}

/// One random session of `seconds`, judged; the report.
fn session(seed: u64, start: Start, with_zones: bool, seconds: f64) -> JudgeReport {
    let mut rng = Rng(seed ^ 0x9e37_79b9_7f4a_7c15);
    let robot = Robot::paper_arm();
    let safety = if with_zones {
        SafetyConfig::default()
            .with_zones(random_zones(&mut || rng.next()))
            .expect("valid zones")
    } else {
        SafetyConfig::default()
    };
    let mut params = random_params(&mut rng, &robot);
    let mut c = Controller::with_safety(robot.clone(), params.clone(), safety.clone())
        .expect("within the ceilings");
    let mut plant = Plant {
        q: start_pose(&robot, start, &mut rng),
    };
    let mut judge = StreamJudge::new(&robot, safety.zones());
    let mut force = [0.0; 3];
    let ticks = (seconds / DT) as usize;
    let noise = if rng.chance(0.5) { 2e-4 } else { 0.0 };
    for k in 0..ticks {
        let t = k as f64 * DT;
        if k % 250 == 0 {
            // A new drag: up to ±200 N an axis, or the hand off.
            force = if rng.chance(0.2) {
                [0.0; 3]
            } else {
                [
                    rng.range(-200.0, 200.0),
                    rng.range(-200.0, 200.0),
                    rng.range(-200.0, 200.0),
                ]
            };
            if rng.chance(0.3) {
                params = random_params(&mut rng, &robot);
                c.set_params(params.clone()).expect("within the ceilings");
            }
            let roll = rng.next();
            if roll < 0.1 {
                // A replay toward a random point, gently pushed or not.
                let target = [
                    rng.range(-0.7, 0.7),
                    rng.range(-0.7, 0.7),
                    rng.range(-0.2, 0.9),
                ];
                c.set_tracking_target(Some(target));
                if rng.chance(0.5) {
                    force = [rng.range(-5.0, 5.0), 0.0, 0.0];
                }
            } else if roll < 0.18 {
                let _ = c.move_to(&robot.home());
            } else if roll < 0.2 {
                c.estop();
            } else if roll < 0.25 {
                c.set_tracking_target(None);
                c.stop_move();
                if c.is_estopped() {
                    c.reset();
                    // The reset re-syncs the command to where the arm is: a new stream.
                    judge.restart();
                }
            }
        }
        c.set_force(force, t).expect("finite");
        let mut q_meas = plant.q;
        if noise > 0.0 {
            for i in 0..robot.dof() {
                q_meas[i] += rng.range(-noise, noise);
            }
        }
        let out = *c.tick(t, &q_meas);
        judge.observe(&out.q_command, DT, &JudgeLimits::in_force(&robot, &params));
        if out.mode == ControlMode::Holding && out.faults.pushed {
            c.set_tracking_target(None);
        }
        plant.step(&out.q_command);
    }
    *judge.report()
}

fn check(report: &JudgeReport, what: &str) {
    assert!(
        report.clean(1e-6),
        "{what}: the command stream left its envelope: {report:#?}"
    );
    // A stop at the acceleration limits from the fastest joint speed takes
    // max(v / a) = 0.2 s on the paper's arm.
    let robot = Robot::paper_arm();
    let stop_s = (0..robot.dof())
        .map(|i| robot.max_velocity()[i] / robot.max_acceleration()[i])
        .fold(0.0, f64::max);
    assert!(
        report.longest_ramp_s <= 1.25 * stop_s + 0.01,
        "{what}: a tightened limit took {} s to come into force (a stop takes {stop_s} s)",
        report.longest_ramp_s
    );
}

proptest! {
    // A fixed seed: CI sees the same 256 sessions every run (set PROPTEST_RNG_SEED to explore
    // others).
    #![proptest_config(ProptestConfig {
        cases: 256,
        failure_persistence: None,
        rng_seed: proptest::test_runner::RngSeed::Fixed(
            std::env::var("PROPTEST_RNG_SEED").ok().and_then(|s| s.parse().ok()).unwrap_or(10),
        ),
        ..ProptestConfig::default()
    })]

    #[test]
    fn random_drags_keep_the_envelope(seed in any::<u64>(), start in 0..5usize, zones in any::<bool>()) {
        let start = [Start::Home, Start::Random, Start::AtLimits, Start::PastLimits, Start::Stretched][start];
        let report = session(seed, start, zones, 3.0);
        check(&report, &format!("seed {seed}, start {start:?}, zones {zones}"));
    }
}

#[test]
fn the_issue_cases_measured_on_main_keep_the_envelope() {
    // The cases that broke the caps: every method, defaults, 40 starts within the limits,
    // forces up to ±100 N an axis changed every 250 ms, 3 s each.
    let robot = Robot::paper_arm();
    let mut total = JudgeReport::default();
    for method in IkMethod::ALL {
        let params = AdmittanceParams {
            ik_method: method,
            ..Default::default()
        };
        for seed in 0..40u64 {
            let mut rng = Rng(seed + 1000 * method as u64);
            let mut c = Controller::new(robot.clone(), params.clone()).expect("valid");
            let mut plant = Plant {
                q: start_pose(&robot, Start::Random, &mut rng),
            };
            let mut judge = StreamJudge::new(&robot, &Default::default());
            let limits = JudgeLimits::of(&robot, 0.01, 1.0, 0.25);
            let mut f = [0.0; 3];
            for k in 0..3000 {
                if k % 250 == 0 {
                    f = [
                        rng.range(-100.0, 100.0),
                        rng.range(-100.0, 100.0),
                        rng.range(-100.0, 100.0),
                    ];
                }
                let t = k as f64 * DT;
                c.set_force(f, t).expect("finite");
                let q = c.tick(t, &plant.q).q_command;
                judge.observe(&q, DT, &limits);
                plant.step(&q);
            }
            total.merge(judge.report());
        }
    }
    check(&total, "defaults, every method");
}

#[test]
fn a_measured_joint_past_its_limit_is_brought_back_in_never_further_out() {
    let robot = Robot::paper_arm();
    let mut c = Controller::new(robot.clone(), AdmittanceParams::default()).expect("valid");
    let mut q = robot.home();
    q[1] = 1.9; // past the 1.5708 rad limit, as seen on the real arm
    let mut plant = Plant { q };
    let mut judge = StreamJudge::new(&robot, &Default::default());
    let limits = JudgeLimits::of(&robot, 0.01, 1.0, 0.25);
    let mut highest: f64 = f64::NEG_INFINITY;
    let mut came_in = None;
    for k in 0..4000 {
        let t = k as f64 * DT;
        c.set_force([0.0, 0.0, 30.0], t).expect("finite");
        let q_cmd = c.tick(t, &plant.q).q_command;
        judge.observe(&q_cmd, DT, &limits);
        if k > 0 && highest > robot.max()[1] - 0.01 {
            assert!(
                q_cmd[1] <= highest + 1e-12,
                "q2 moved further out at tick {k}"
            );
        }
        highest = q_cmd[1];
        if came_in.is_none() && q_cmd[1] <= robot.max()[1] - 0.01 + 1e-9 {
            came_in = Some(k);
        }
        plant.step(&q_cmd);
    }
    let came_in = came_in.expect("q2 came back inside the limit");
    // From 1.9 rad to 1.56 rad at up to 2 rad/s: not before a sixth of a second.
    assert!(
        came_in > 150,
        "came in at tick {came_in}: too fast for the limits"
    );
    check(judge.report(), "q2 = 1.9 rad");
}

#[test]
fn period_s_bounds_motion_per_second_whatever_the_tick_rate() {
    // period_s = 0.1 while the caller ticks every millisecond: the limits hold per second.
    let robot = Robot::paper_arm();
    let params = AdmittanceParams {
        period_s: 0.1,
        ..Default::default()
    };
    let mut c = Controller::new(robot.clone(), params).expect("valid");
    let mut plant = Plant { q: robot.home() };
    let mut judge = StreamJudge::new(&robot, &Default::default());
    let limits = JudgeLimits::of(&robot, 0.01, 1.0, 0.25);
    for k in 0..2000 {
        let t = k as f64 * DT;
        c.set_force([100.0, -50.0, 20.0], t).expect("finite");
        let q = c.tick(t, &plant.q).q_command;
        judge.observe(&q, DT, &limits);
        plant.step(&q);
    }
    let r = judge.report();
    assert!(r.worst_tool_speed_m_per_s > 0.1, "it moved: {r:?}");
    check(r, "period_s = 0.1 at 1 kHz");
}

#[test]
fn a_wall_is_slid_along_and_never_crossed() {
    let robot = Robot::paper_arm();
    let floor_z = robot.fk(&robot.home()).z - 0.05;
    let safety = SafetyConfig::default()
        .with_zones(vec![ZoneSpec {
            name: "table".into(),
            kind: ZoneKind::Floor,
            min_m: None,
            max_m: None,
            z_m: Some(floor_z),
        }])
        .expect("valid");
    let mut c = Controller::with_safety(robot.clone(), AdmittanceParams::default(), safety.clone())
        .expect("valid");
    let mut plant = Plant { q: robot.home() };
    let mut judge = StreamJudge::new(&robot, safety.zones());
    let limits = JudgeLimits::of(&robot, 0.01, 1.0, 0.25);
    let start = robot.fk(&robot.home());
    let mut slid = false;
    for k in 0..3000 {
        let t = k as f64 * DT;
        // Down into the table and along y.
        c.set_force([0.0, 12.0, -40.0], t).expect("finite");
        let out = *c.tick(t, &plant.q);
        slid |= out.sliding;
        judge.observe(&out.q_command, DT, &limits);
        plant.step(&out.q_command);
    }
    let end = robot.fk(&plant.q);
    assert!(slid, "the wall turned the motion");
    assert!(end.z >= floor_z - 1e-6, "above the table: {}", end.z);
    assert!(end.z < floor_z + 0.005, "pressed onto it: {}", end.z);
    assert!(
        end.y > start.y + 0.05,
        "slid along the wall, not stopped dead: {end:?}"
    );
    check(judge.report(), "floor");
}

#[test]
fn past_a_ceiling_nothing_changes() {
    let robot = Robot::paper_arm();
    let mut c = Controller::new(robot, AdmittanceParams::default()).expect("valid");
    for (name, p) in [
        (
            "speed_cap_m_per_s",
            AdmittanceParams {
                speed_cap_m_per_s: 1.0,
                ..Default::default()
            },
        ),
        (
            "saturation_n",
            AdmittanceParams {
                saturation_n: 1000.0,
                ..Default::default()
            },
        ),
        (
            "stale_force_timeout_s",
            AdmittanceParams {
                stale_force_timeout_s: 10.0,
                ..Default::default()
            },
        ),
        (
            "joint_limit_margin_rad",
            AdmittanceParams {
                joint_limit_margin_rad: 0.0,
                ..Default::default()
            },
        ),
        (
            "deadband_n",
            AdmittanceParams {
                deadband_n: 0.0,
                ..Default::default()
            },
        ),
    ] {
        let e = c.set_params(p).expect_err(name);
        assert!(e.to_string().contains(name), "{e}");
        assert_eq!(c.params(), &AdmittanceParams::default());
    }
}

#[test]
fn a_push_stops_a_replay_and_the_arm_holds() {
    let robot = Robot::paper_arm();
    let mut c = Controller::new(robot.clone(), AdmittanceParams::default()).expect("valid");
    let mut plant = Plant { q: robot.home() };
    let p0 = robot.fk(&robot.home());
    c.set_tracking_target(Some([p0.x - 0.2, p0.y + 0.1, p0.z]));
    let mut t = 0.0;
    for _ in 0..300 {
        c.set_force([0.0; 3], t).expect("finite");
        let q = c.tick(t, &plant.q).q_command;
        plant.step(&q);
        t += DT;
    }
    assert_eq!(c.output().mode, ControlMode::Tracking);
    // A 30 N push: the replay stops and the arm comes to rest.
    let mut last = Vec3::zeros();
    for _ in 0..400 {
        c.set_force([30.0, 0.0, 0.0], t).expect("finite");
        let q = c.tick(t, &plant.q).q_command;
        plant.step(&q);
        last = robot.fk(&q);
        t += DT;
    }
    assert_eq!(c.output().mode, ControlMode::Holding);
    assert!(c.output().faults.pushed);
    let q = c.tick(t, &plant.q).q_command;
    assert!(
        (robot.fk(&q) - last).norm() < 1e-6,
        "holding: {}",
        (robot.fk(&q) - last).norm()
    );
    // The player acknowledges: guiding again.
    c.set_tracking_target(None);
    c.set_force([0.0; 3], t).expect("finite");
    c.tick(t + DT, &plant.q);
    assert_eq!(c.output().mode, ControlMode::Guiding);
}
