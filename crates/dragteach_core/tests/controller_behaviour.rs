//! The controller's feel and its safety limits, in the closed loop with the simulated arm.

#[cfg(target_family = "wasm")]
use wasm_bindgen_test::wasm_bindgen_test as test;
#[cfg(target_family = "wasm")]
wasm_bindgen_test::wasm_bindgen_test_configure!(run_in_browser);

use dragteach_core::ik::IkMethod;
use dragteach_core::{AdmittanceParams, ControlMode, Controller, Preset, Robot, SimArm, Vec3};

const DT: f64 = 1e-3;

struct Rig {
    c: Controller,
    arm: SimArm,
    t: f64,
}

impl Rig {
    fn new(params: AdmittanceParams) -> Self {
        let robot = Robot::paper_arm();
        let arm = SimArm::new(&robot, robot.home());
        Self {
            c: Controller::new(robot, params).expect("valid params"),
            arm,
            t: 0.0,
        }
    }

    /// Runs `ms` ticks under a constant force; returns the end-effector path.
    fn push(&mut self, force: [f64; 3], ms: usize) -> Vec<Vec3> {
        let mut path = Vec::with_capacity(ms);
        for _ in 0..ms {
            self.c.set_force(force, self.t).expect("finite");
            let q = self.c.tick(self.t, self.arm.q()).q_command;
            self.arm.step(&q, DT);
            self.t += DT;
            path.push(self.c.output().position_m);
        }
        path
    }

    fn speed_over_last(path: &[Vec3], ms: usize) -> Vec3 {
        (path[path.len() - 1] - path[path.len() - 1 - ms]) / (ms as f64 * DT)
    }
}

#[test]
fn ten_newtons_give_about_a_tenth_of_a_metre_per_second() {
    // With the defaults: Ka = 0.0125 m/(N·s) past the soft 2 N deadband.
    let mut rig = Rig::new(AdmittanceParams::default());
    let path = rig.push([10.0, 0.0, 0.0], 600);
    let v = Rig::speed_over_last(&path, 200);
    assert!((v.x - 0.1).abs() < 0.01, "steady speed {v:?}");
    assert!(
        v.y.abs() < 0.005 && v.z.abs() < 0.005,
        "moves along the force only: {v:?}"
    );
}

#[test]
fn the_deadband_is_soft_and_small_forces_do_nothing() {
    let mut rig = Rig::new(AdmittanceParams::default());
    let path = rig.push([0.0, 1.5, 0.0], 500);
    assert!(
        (path[path.len() - 1] - path[0]).norm() < 1e-4,
        "1.5 N is inside the 2 N deadband"
    );
    let path = rig.push([0.0, 6.0, 0.0], 600);
    let v = Rig::speed_over_last(&path, 200);
    // (6 − 2) N × 0.0125 m/(N·s)
    assert!((v.y - 0.05).abs() < 0.006, "{v:?}");
}

#[test]
fn the_speed_cap_holds_under_a_hard_shove() {
    let mut rig = Rig::new(AdmittanceParams::default());
    let path = rig.push([0.0, 0.0, -200.0], 400);
    for w in path.windows(2) {
        let v = (w[1] - w[0]).norm() / DT;
        assert!(v < 0.25 * 1.05, "speed {v} m/s");
    }
    let v = Rig::speed_over_last(&path, 100);
    assert!(v.z < -0.2, "reaches the cap: {v:?}");
}

#[test]
fn a_stale_force_brings_the_arm_to_rest() {
    let mut rig = Rig::new(AdmittanceParams::default());
    rig.push([10.0, 0.0, 0.0], 300);
    // The sensor goes silent: ticks continue, no new samples.
    let mut last = rig.c.output().position_m;
    let mut speeds = Vec::new();
    for _ in 0..800 {
        let q = rig.c.tick(rig.t, rig.arm.q()).q_command;
        rig.arm.step(&q, DT);
        rig.t += DT;
        let p = rig.c.output().position_m;
        speeds.push((p - last).norm() / DT);
        last = p;
    }
    assert_eq!(rig.c.output().mode, ControlMode::Holding);
    assert!(rig.c.output().faults.stale_force);
    assert!(
        speeds[speeds.len() - 1] < 1e-4,
        "at rest: {}",
        speeds[speeds.len() - 1]
    );
    // Fresh data: guiding again.
    rig.push([10.0, 0.0, 0.0], 10);
    assert_eq!(rig.c.output().mode, ControlMode::Guiding);
}

#[test]
fn a_nan_force_is_dropped_and_faults_until_good_data() {
    let mut rig = Rig::new(AdmittanceParams::default());
    rig.push([0.0; 3], 50);
    let before = rig.c.output().q_command;
    assert!(rig.c.set_force([f64::NAN, 0.0, 0.0], rig.t).is_err());
    for _ in 0..100 {
        let q = rig.c.tick(rig.t, rig.arm.q()).q_command;
        rig.arm.step(&q, DT);
        rig.t += DT;
    }
    assert!(rig.c.output().faults.non_finite_force);
    assert!(
        (rig.c.output().q_command - before).amax() < 1e-3,
        "no motion from a NaN"
    );
    rig.push([0.0; 3], 5);
    assert!(!rig.c.output().faults.any());
}

#[test]
fn estop_latches_until_reset() {
    let mut rig = Rig::new(AdmittanceParams::default());
    rig.push([10.0, 0.0, 0.0], 199);
    let before = rig.c.output().q_command;
    rig.push([10.0, 0.0, 0.0], 1);
    rig.c.estop();
    let at_stop = rig.c.output().q_command;
    // The command brakes on its path at the joint acceleration limits, then holds: no
    // joint travels further than v²/2a (plus a tick) from the speed it had.
    let v = (at_stop - before) / DT;
    rig.push([30.0, 0.0, 0.0], 200);
    assert_eq!(rig.c.output().mode, ControlMode::EStopped);
    let settled = rig.c.output().q_command;
    let robot = rig.c.robot().clone();
    let stop_s = (0..4)
        .map(|i| v[i].abs() / robot.max_acceleration()[i])
        .fold(0.0, f64::max);
    for i in 0..4 {
        let allowed = 0.5 * v[i].abs() * stop_s + v[i].abs() * DT + 1e-9;
        assert!(
            (settled[i] - at_stop[i]).abs() <= allowed,
            "joint {i} braked over {} rad, allowed {allowed}",
            (settled[i] - at_stop[i]).abs()
        );
    }
    rig.push([30.0, 0.0, 0.0], 300);
    assert_eq!(
        rig.c.output().q_command,
        settled,
        "no command change once stopped"
    );
    rig.c.reset();
    let path = rig.push([10.0, 0.0, 0.0], 400);
    assert_eq!(rig.c.output().mode, ControlMode::Guiding);
    assert!(path[path.len() - 1].x > path[0].x + 0.01);
}

#[test]
fn masked_axes_do_not_move() {
    let mut rig = Rig::new(AdmittanceParams {
        axis_mask: [true, true, false],
        ..Default::default()
    });
    let path = rig.push([0.0, 0.0, 20.0], 500);
    assert!((path[path.len() - 1].z - path[0].z).abs() < 1e-3);
    let path = rig.push([10.0, 0.0, 20.0], 500);
    assert!(path[path.len() - 1].x > path[0].x + 0.02);
    assert!((path[path.len() - 1].z - path[0].z).abs() < 2e-3);
}

#[test]
fn parameter_changes_do_not_jump() {
    let mut rig = Rig::new(AdmittanceParams::default());
    rig.push([10.0, 5.0, 0.0], 300);
    let mut p = Preset::Paper.params();
    p.ik_method = IkMethod::Projection;
    p.optimize = false;
    rig.c.set_params(p).expect("valid");
    let path = rig.push([10.0, 5.0, 0.0], 300);
    for w in path.windows(2) {
        assert!((w[1] - w[0]).norm() < 0.25 * DT * 1.05, "no position jump");
    }
    // The commanded velocity changes by bounded amounts per tick.
    rig.c
        .set_params(AdmittanceParams {
            admittance_m_per_n_s: 0.02,
            ..Default::default()
        })
        .expect("valid");
    let mut prev_v = rig.c.output().velocity_m_per_s;
    for _ in 0..200 {
        rig.push([10.0, 5.0, 0.0], 1);
        let v = rig.c.output().velocity_m_per_s;
        assert!(
            (v - prev_v).norm() < 0.01,
            "velocity step {}",
            (v - prev_v).norm()
        );
        prev_v = v;
    }
    assert!(
        rig.c
            .set_params(AdmittanceParams {
                kd: -1.0,
                ..Default::default()
            })
            .is_err()
    );
    assert_eq!(
        rig.c.params().admittance_m_per_n_s,
        0.02,
        "a rejected set changes nothing"
    );
}

#[test]
fn configuration_optimization_keeps_w_lower() {
    let drag = |optimize: bool| {
        let mut rig = Rig::new(AdmittanceParams {
            optimize,
            ..Default::default()
        });
        let mut w_sum = 0.0;
        for (f, ms) in [
            ([0.0, 15.0, 0.0], 1500),
            ([-12.0, 0.0, -8.0], 1500),
            ([0.0, -15.0, 5.0], 1500),
        ] {
            rig.push(f, ms);
            w_sum += rig.c.output().w;
        }
        w_sum
    };
    let (on, off) = (drag(true), drag(false));
    assert!(on < off - 0.1, "W with optimization {on} vs without {off}");
}

#[test]
fn an_external_fault_holds_the_arm_until_cleared() {
    let mut rig = Rig::new(AdmittanceParams::default());
    rig.push([10.0, 0.0, 0.0], 200);
    rig.c.set_external_fault(true);
    let path = rig.push([10.0, 0.0, 0.0], 600);
    assert_eq!(rig.c.output().mode, ControlMode::Holding);
    assert!(rig.c.output().faults.external);
    let tail = &path[path.len() - 200..];
    assert!(
        (tail[tail.len() - 1] - tail[0]).norm() < 1e-4,
        "at rest while faulted"
    );
    rig.c.set_external_fault(false);
    let path = rig.push([10.0, 0.0, 0.0], 400);
    assert_eq!(rig.c.output().mode, ControlMode::Guiding);
    assert!(path[path.len() - 1].x > path[0].x + 0.01);
}

#[test]
fn a_resync_finishes_parameter_blending() {
    // After switching optimization off and resynchronizing, a drag is the same as from a
    // controller that never had it on.
    let drag = |c: &mut Controller, arm: &mut SimArm| {
        let mut t = 0.0;
        for _ in 0..1500 {
            c.set_force([0.0, 15.0, 0.0], t).expect("finite");
            let q = c.tick(t, arm.q()).q_command;
            arm.step(&q, DT);
            t += DT;
        }
        c.output().w
    };
    let robot = Robot::paper_arm();
    let off = AdmittanceParams {
        optimize: false,
        ..Default::default()
    };
    let mut fresh = Controller::new(robot.clone(), off.clone()).expect("valid");
    let mut arm = SimArm::new(&robot, robot.home());
    let w_fresh = drag(&mut fresh, &mut arm);

    let mut switched = Controller::new(robot.clone(), AdmittanceParams::default()).expect("valid");
    let mut arm = SimArm::new(&robot, robot.home());
    drag(&mut switched, &mut arm);
    switched.set_params(off).expect("valid");
    arm.set_q(robot.home());
    switched.sync_to(&robot.home());
    let w_switched = drag(&mut switched, &mut arm);
    assert!(
        (w_fresh - w_switched).abs() < 1e-6,
        "{w_fresh} vs {w_switched}"
    );
}

#[test]
fn letting_go_stops_the_arm_without_pulling_it_back() {
    // Regression: after a fast drag the reference led the arm, and on release the PD pulled
    // the arm 5 mm back the way it came.
    let mut rig = Rig::new(AdmittanceParams::default());
    let path = rig.push([-20.0, 0.0, 0.0], 500);
    let along = (path[path.len() - 1] - path[path.len() - 100]).normalize();
    let released_at = path[path.len() - 1];
    let path = rig.push([0.0; 3], 1500);
    let mut before = released_at;
    for (k, p) in path.iter().enumerate() {
        assert!(
            (p - before).dot(&along) > -1e-6,
            "tick {k} after release: moved back by {} m",
            -(p - before).dot(&along)
        );
        before = *p;
    }
    let rest = &path[400..];
    assert!(
        (rest[rest.len() - 1] - rest[0]).norm() < 1e-6,
        "at rest 0.4 s after release"
    );
    assert!(
        (path[path.len() - 1] - released_at).norm() < 0.03,
        "stopped within 3 cm of the release point"
    );
    assert!(!rig.c.output().optimizing, "no self-motion once let go");
}

#[test]
fn a_joint_move_ends_at_a_target_in_the_margin_band_and_short_of_a_wall() {
    use dragteach_core::SafetyConfig;
    use dragteach_core::safety::{ZoneKind, ZoneSpec};
    let robot = Robot::paper_arm();
    // 5 mrad from q2's limit, inside the 10 mrad margin: the move ends at the band's edge.
    let mut rig = Rig::new(AdmittanceParams::default());
    let mut target = robot.home();
    target[1] = robot.max()[1] - 0.005;
    rig.c.move_to(&target).expect("within the limits");
    rig.push([0.0; 3], 8000);
    assert!(!rig.c.is_moving(), "the move ended");
    assert!((rig.c.output().q_command[1] - (robot.max()[1] - 0.01)).abs() < 1e-6);
    // A keep-out box around where the tool would be at home: the move ends held short.
    let mut q = robot.home();
    q[1] = 0.0;
    q[2] = 0.0;
    q[3] = 0.0;
    let p = robot.fk(&robot.home());
    let safety = SafetyConfig::default()
        .with_zones(vec![ZoneSpec {
            name: "fixture".into(),
            kind: ZoneKind::KeepOut,
            min_m: Some([p.x - 0.03, p.y - 0.03, p.z - 0.03]),
            max_m: Some([p.x + 0.03, p.y + 0.03, p.z + 0.03]),
            z_m: None,
        }])
        .expect("valid");
    let mut c =
        Controller::with_safety(robot.clone(), AdmittanceParams::default(), safety).expect("valid");
    let mut arm = SimArm::new(&robot, q);
    let mut t = 0.0;
    c.set_force([0.0; 3], t).expect("finite");
    c.tick(t, arm.q());
    c.move_to(&robot.home()).expect("home is within the limits");
    for _ in 0..10_000 {
        t += DT;
        c.set_force([0.0; 3], t).expect("finite");
        let q = c.tick(t, arm.q()).q_command;
        arm.step(&q, DT);
        if !c.is_moving() {
            break;
        }
    }
    assert!(!c.is_moving(), "held short of the fixture, the move ended");
    let q_end = c.output().q_command;
    assert!((q_end - robot.home()).amax() > 0.01, "it did not get home");
    c.set_force([0.0; 3], t + DT).expect("finite");
    assert_eq!(c.tick(t + DT, arm.q()).mode, ControlMode::Guiding);
}

#[test]
fn a_joint_stream_is_followed_through_the_envelope_and_a_push_or_the_estop_ends_it() {
    let mut rig = Rig::new(AdmittanceParams::default());
    rig.push([0.0; 3], 5);
    let start = rig.c.output().q_command;
    let mut target = start;
    target[0] += 0.3;
    // A setpoint far away at once: the envelope takes the command there within its limits.
    rig.c.set_joint_setpoint(Some(&target));
    assert!(rig.c.joint_setpoint().is_some());
    let mut prev = rig.c.output().q_command;
    let mut fastest: f64 = 0.0;
    for _ in 0..2000 {
        rig.push([0.0; 3], 1);
        assert_eq!(rig.c.output().mode, ControlMode::Moving);
        let q = rig.c.output().q_command;
        fastest = fastest.max((q[0] - prev[0]).abs() / DT);
        prev = q;
    }
    let limit = rig.c.robot().max_velocity()[0];
    assert!(fastest <= limit * (1.0 + 1e-9), "{fastest} rad/s");
    assert!((rig.c.output().q_command[0] - target[0]).abs() < 1e-6);
    // A push ends the stream and latches until the stream is cleared.
    target[0] -= 0.2;
    rig.c.set_joint_setpoint(Some(&target));
    rig.push([50.0, 0.0, 0.0], 1);
    assert!(rig.c.output().faults.pushed);
    assert!(rig.c.joint_setpoint().is_none());
    rig.c.set_joint_setpoint(Some(&target));
    assert!(rig.c.joint_setpoint().is_none(), "ignored while pushed");
    rig.c.set_joint_setpoint(None);
    rig.push([0.0; 3], 1);
    assert!(!rig.c.output().faults.pushed);
    assert_eq!(rig.c.output().mode, ControlMode::Guiding);
    // The e-stop ends it too.
    rig.c.set_joint_setpoint(Some(&target));
    rig.push([0.0; 3], 10);
    rig.c.estop();
    assert!(rig.c.joint_setpoint().is_none());
    rig.c.set_joint_setpoint(Some(&target));
    assert!(rig.c.joint_setpoint().is_none(), "ignored while e-stopped");
}

#[test]
fn a_tracking_target_takes_over_from_a_joint_stream() {
    // The latest command is followed: a replay started while a program's setpoint stream is
    // still set tracks its target instead of holding the stream's last setpoint.
    let mut rig = Rig::new(AdmittanceParams::default());
    rig.push([0.0; 3], 5);
    let held = rig.c.output().q_command;
    rig.c.set_joint_setpoint(Some(&held));
    rig.push([0.0; 3], 10);
    assert_eq!(rig.c.output().mode, ControlMode::Moving);
    let start = rig.c.output().position_m;
    let target = start + Vec3::new(-0.03, 0.02, 0.0);
    rig.c
        .set_tracking_target(Some([target.x, target.y, target.z]));
    assert!(rig.c.joint_setpoint().is_none(), "the stream ended");
    rig.push([0.0; 3], 1500);
    assert_eq!(rig.c.output().mode, ControlMode::Tracking);
    let at = rig.c.output().position_m;
    assert!(
        (at - target).norm() < 1e-3,
        "{:?} from {:?}",
        at - target,
        start
    );
    // A target that is not finite leaves a stream alone.
    rig.c.set_tracking_target(None);
    rig.c.set_joint_setpoint(Some(&held));
    rig.c.set_tracking_target(Some([f64::NAN, 0.0, 0.0]));
    assert!(rig.c.joint_setpoint().is_some());
}

#[test]
fn joint_moves_are_timed_within_the_caps_and_end_where_they_were_sent() {
    use dragteach_core::controller::MOVE_CAP_FRACTION;
    use dragteach_core::payload;
    use dragteach_core::random::SplitMix;
    use dragteach_core::robot::SHIPPED_ROBOTS;
    use dragteach_core::safety::{JudgeLimits, StreamJudge};
    use dragteach_core::{JointVector, trajectory::MinimumJerk};
    // A swing of the shoulder and wrist (the payload calibration's poses) moves the tool far
    // and turns it fast for joint moves timed by the joints' limits alone: the envelope then
    // slowed the command, which lagged its profile, swung past the target when the profile
    // stopped, and a move could end on a turn of that swing, short of its target. Judged on
    // the command stream: every point within the cap (by FK of consecutive commands), no
    // joint past its target on the way, and the move's end at the target.
    let mut rng = SplitMix(0x6d6f_7665);
    for (file, text) in SHIPPED_ROBOTS {
        let robot = if file.ends_with(".json") {
            Robot::from_json(text).expect("shipped")
        } else {
            Robot::from_urdf(text, None, None).expect("shipped")
        };
        let n = robot.dof();
        let mut report = dragteach_core::safety::JudgeReport::default();
        let (mut moves, mut longest_s) = (0, 0.0_f64);
        for trial in 0..6 {
            // Other caps on some trials: lower, and a slower joint speed fraction.
            let params = AdmittanceParams {
                speed_cap_m_per_s: [0.25, 0.1, 0.2][trial % 3],
                angular_speed_cap_rad_per_s: [1.0, 0.5, 0.8][trial % 3],
                joint_speed_fraction: [1.0, 0.4, 0.7][trial % 3],
                ..Default::default()
            };
            let mut start = JointVector::zeros();
            for j in 0..n {
                let span = robot.max()[j] - robot.min()[j];
                start[j] = robot.min()[j] + 0.05 + rng.next_f64() * (span - 0.1);
            }
            let mut c = Controller::new(robot.clone(), params.clone()).expect("valid");
            let mut arm = SimArm::new(&robot, start);
            let mut t = 0.0;
            let mut judge = StreamJudge::new(&robot, &Default::default());
            let limits = JudgeLimits::in_force(&robot, &params);
            let mut tick = |c: &mut Controller, arm: &mut SimArm, judge: &mut StreamJudge| {
                c.set_force([0.0; 3], t).expect("finite");
                let q = c.tick(t, arm.q()).q_command;
                arm.step(&q, DT);
                judge.observe(&q, DT, &limits);
                t += DT;
                q
            };
            for _ in 0..5 {
                tick(&mut c, &mut arm, &mut judge);
            }
            let from = c.output().q_command;
            let mut targets = payload::calibration_poses(&robot, &from, 6);
            // And a move of every joint at once, the base axis too.
            let mut far = from;
            for j in 0..n {
                far[j] += 1.2 * (rng.next_f64() - 0.5);
            }
            robot.clamp_to_limits(&mut far, 0.05);
            targets.push(far);
            for target in &targets {
                let before = c.output().q_command;
                let planned = MinimumJerk::new(&robot, &before, target, 0.5, 0.5);
                c.move_to(target).expect("within the limits");
                let (mut ticks, mut past) = (0usize, 0.0_f64);
                while c.is_moving() {
                    let q = tick(&mut c, &mut arm, &mut judge);
                    for j in 0..n {
                        // How far the command went past the target, the way it was going.
                        let way = (target[j] - before[j]).signum();
                        past = past.max((q[j] - target[j]) * way);
                    }
                    ticks += 1;
                    assert!(ticks < 60_000, "{file}: a move of {ticks} ms");
                }
                let q = c.output().q_command;
                let miss = (0..n).map(|j| (q[j] - target[j]).abs()).fold(0.0, f64::max);
                assert!(
                    miss < 1e-6,
                    "{file}, trial {trial}: the move ended {miss} rad from its target"
                );
                assert!(
                    past < 1e-9,
                    "{file}, trial {trial}: a joint went {past} rad past its target"
                );
                // Never quicker than the joints' limits allow.
                assert!(ticks as f64 * DT >= planned.duration_s() - 2.0 * DT);
                longest_s = longest_s.max(ticks as f64 * DT);
                moves += 1;
            }
            report.merge(judge.report());
        }
        assert!(
            report.clean(1e-9),
            "{file}: the moves' command stream broke the envelope's limits: {report:?}"
        );
        // The moves keep a little inside the caps (the path's speeds are taken at samples
        // along it: between them a point may go a little faster), and the caps bound them.
        let worst = report.worst_cap_ratio.max(report.worst_angular_cap_ratio);
        assert!(
            worst <= MOVE_CAP_FRACTION * 1.01 && worst > 0.8 * MOVE_CAP_FRACTION,
            "{file}: {report:?}"
        );
        println!(
            "{file}: {moves} moves, the longest {longest_s:.1} s; worst cap ratio {:.3}, \
             angular {:.3}, joint speed {:.3}, acceleration {:.3}",
            report.worst_cap_ratio,
            report.worst_angular_cap_ratio,
            report.worst_joint_speed_ratio,
            report.worst_joint_acceleration_ratio
        );
    }
}
