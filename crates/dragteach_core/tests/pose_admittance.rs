//! The admittance in the full pose task on the 6- and 7-joint arms: the torque turns the
//! tool, the guiding modes and the per-axis locks keep what they lock, and every cap of the
//! envelope holds in 6-D. Judged on the command stream (FK of consecutive commands), never
//! on the controller's own variables.

mod common;

use common::Rng;
use dragteach_core::ik::IkMethod;
use dragteach_core::ik::task::rotation_error;
use dragteach_core::robot::SHIPPED_ROBOTS;
use dragteach_core::safety::{JudgeLimits, StreamJudge};
use dragteach_core::{
    AdmittanceParams, ControlMode, Controller, GuidingMode, JointVector, Robot, SafetyConfig,
    SimArm, TaskSpace, Vec3,
};
use nalgebra::Matrix3;

const DT: f64 = 1e-3;

fn shipped(name: &str) -> Robot {
    let (_, text) = SHIPPED_ROBOTS
        .iter()
        .find(|(file, _)| *file == name)
        .expect("shipped");
    Robot::from_urdf(text, None, None).expect("valid")
}

fn pose_params(guiding: GuidingMode) -> AdmittanceParams {
    AdmittanceParams {
        task: TaskSpace::Pose,
        guiding,
        ..Default::default()
    }
}

/// A drag with a constant wrench for `seconds`, then `rest_s` with no hand; the tool's
/// pose by FK of the first and the last command, and the stream's report.
struct Drag {
    p0: Vec3,
    p1: Vec3,
    r0: Matrix3<f64>,
    r1: Matrix3<f64>,
    judge: dragteach_core::safety::JudgeReport,
    /// Farthest the commanded tool point got from its plane, or from where it started.
    max_off_plane_m: f64,
}

fn drag(
    robot: &Robot,
    params: AdmittanceParams,
    start: &JointVector,
    force: [f64; 3],
    torque: [f64; 3],
    seconds: f64,
) -> Drag {
    let mut c = Controller::new(robot.clone(), params.clone()).expect("valid");
    let mut arm = SimArm::new(robot, *start);
    let mut judge = StreamJudge::new(robot, &Default::default());
    let limits = JudgeLimits::in_force(robot, &params);
    let first = robot.chain(start);
    let normal = Vec3::from(params.plane_normal).normalize();
    let mut max_off = 0.0f64;
    let ticks = (seconds / DT) as usize;
    let mut last = *start;
    for k in 0..ticks + 500 {
        let t = k as f64 * DT;
        let (f, tq) = if k < ticks {
            (force, torque)
        } else {
            ([0.0; 3], [0.0; 3])
        };
        c.set_wrench(f, tq, t).expect("finite");
        let out = *c.tick(t, arm.q());
        assert_ne!(out.mode, ControlMode::Holding, "{:?}", out.faults);
        judge.observe(&out.q_command, DT, &limits);
        let p = robot.chain(&out.q_command).tool_position;
        max_off = max_off.max((p - first.tool_position).dot(&normal).abs());
        arm.step(&out.q_command, DT);
        last = out.q_command;
    }
    let end = robot.chain(&last);
    Drag {
        p0: first.tool_position,
        p1: end.tool_position,
        r0: first.tool_rotation,
        r1: end.tool_rotation,
        judge: *judge.report(),
        max_off_plane_m: max_off,
    }
}

fn panda_start(robot: &Robot) -> JointVector {
    robot
        .joints_from_slice(&[0.2, -0.3, 0.1, -2.2, 0.1, 1.9, 0.6])
        .expect("7 joints")
}

#[test]
fn the_torque_turns_the_tool_about_its_axis_and_rotation_only_holds_the_point() {
    let robot = shipped("panda.urdf");
    let start = panda_start(&robot);
    for (torque, seconds) in [([0.0, 0.0, 3.0], 1.5), ([2.0, -1.5, 0.5], 1.0)] {
        let d = drag(
            &robot,
            pose_params(GuidingMode::Rotation),
            &start,
            [15.0, 0.0, 0.0], // a push as well: rotation only ignores it
            torque,
            seconds,
        );
        assert!(d.judge.clean(1e-6), "{:#?}", d.judge);
        let turn = rotation_error(&d.r1, &d.r0);
        let axis = Vec3::from(torque).normalize();
        println!(
            "torque {torque:?}: turned {:.3} rad, axis error {:.4} rad, point moved {:.3} mm, \
             fastest turn {:.3} rad/s",
            turn.norm(),
            (turn.normalize() - axis).norm(),
            (d.p1 - d.p0).norm() * 1e3,
            d.judge.worst_angular_speed_rad_per_s
        );
        assert!(turn.norm() > 0.3, "turned only {} rad", turn.norm());
        assert!(
            turn.normalize().dot(&axis) > 0.99,
            "turned about {turn}, pushed about {axis}"
        );
        assert!(
            (d.p1 - d.p0).norm() < 1e-3,
            "the tool point moved {} m",
            (d.p1 - d.p0).norm()
        );
    }
}

#[test]
fn translation_only_and_a_three_axis_sensor_hold_the_orientation() {
    for name in ["panda.urdf", "ur5e.urdf", "schunk_6dof.urdf"] {
        let robot = shipped(name);
        let start = match name {
            "panda.urdf" => panda_start(&robot),
            // Away from the ±90° limits of its shoulder and elbow.
            "schunk_6dof.urdf" => robot
                .joints_from_slice(&[0.3, 0.4, -0.3, 0.5, -1.0, 0.4])
                .expect("6 joints"),
            _ => robot.home(),
        };
        // Toward the base axis and up: away from the stretched arm's singularity.
        let p = robot.chain(&start).tool_position;
        let f = Vec3::new(-p.x, -p.y, 0.3 * p.xy().norm()).normalize() * 10.0;
        for (guiding, torque) in [
            (GuidingMode::Translation, [1.5, -2.0, 1.0]),
            (GuidingMode::Free, [0.0; 3]),
        ] {
            let d = drag(&robot, pose_params(guiding), &start, f.into(), torque, 1.0);
            assert!(d.judge.clean(1e-6), "{name} {guiding:?}: {:#?}", d.judge);
            let turn = rotation_error(&d.r1, &d.r0).norm();
            let moved = (d.p1 - d.p0).norm();
            println!("{name} {guiding:?}: moved {moved:.4} m, turned {turn:.2e} rad");
            assert!(moved > 0.03, "{name}: moved only {moved} m");
            assert!(
                turn < 2e-3,
                "{name} {guiding:?}: the tool turned {turn} rad"
            );
        }
    }
}

#[test]
fn plane_guiding_slides_in_the_plane_and_turns_about_its_normal() {
    let robot = shipped("panda.urdf");
    let start = panda_start(&robot);
    let normal = [0.3, -0.2, 1.0];
    let params = AdmittanceParams {
        plane_normal: normal,
        ..pose_params(GuidingMode::Plane)
    };
    let d = drag(
        &robot,
        params,
        &start,
        [8.0, 6.0, -9.0],
        [1.0, 1.0, 2.5],
        1.2,
    );
    assert!(d.judge.clean(1e-6), "{:#?}", d.judge);
    let n = Vec3::from(normal).normalize();
    let moved = d.p1 - d.p0;
    let turn = rotation_error(&d.r1, &d.r0);
    println!(
        "plane: slid {:.4} m, off the plane at most {:.3} mm, turned {:.3} rad, {:.4} rad off \
         the normal",
        moved.norm(),
        d.max_off_plane_m * 1e3,
        turn.norm(),
        (turn - n * turn.dot(&n)).norm()
    );
    assert!(moved.norm() > 0.03, "slid only {} m", moved.norm());
    assert!(
        d.max_off_plane_m < 1e-3,
        "left the plane by {} m",
        d.max_off_plane_m
    );
    assert!(turn.norm() > 0.1, "turned only {} rad", turn.norm());
    assert!(
        (turn - n * turn.dot(&n)).norm() < 2e-3,
        "turned about {turn}, off the normal {n}"
    );
}

#[test]
fn per_axis_locks_keep_their_axes() {
    let robot = shipped("panda.urdf");
    let start = panda_start(&robot);
    let params = AdmittanceParams {
        axis_mask: [true, false, true],
        rotation_mask: [false, false, true],
        ..pose_params(GuidingMode::Free)
    };
    let d = drag(
        &robot,
        params,
        &start,
        [7.0, 9.0, -6.0],
        [2.0, -2.0, 2.0],
        1.0,
    );
    assert!(d.judge.clean(1e-6), "{:#?}", d.judge);
    let moved = d.p1 - d.p0;
    let turn = rotation_error(&d.r1, &d.r0);
    println!("locks: moved {moved:?}, turned {turn:?}");
    assert!(moved.y.abs() < 1e-3, "the locked y moved {} m", moved.y);
    assert!(moved.x.abs() > 0.02 && moved.z.abs() > 0.02);
    assert!(
        turn.x.abs() < 2e-3 && turn.y.abs() < 2e-3,
        "locked axes turned: {turn}"
    );
    assert!(
        turn.z.abs() > 0.1,
        "the free axis turned only {} rad",
        turn.z
    );
}

fn random_params(rng: &mut Rng) -> AdmittanceParams {
    let modes = [
        GuidingMode::Free,
        GuidingMode::Translation,
        GuidingMode::Rotation,
        GuidingMode::Plane,
    ];
    let methods = [IkMethod::Augmented, IkMethod::Projection, IkMethod::Dls];
    AdmittanceParams {
        task: if rng.chance(0.85) {
            TaskSpace::Pose
        } else {
            TaskSpace::Position
        },
        guiding: modes[(rng.next_f64() * 4.0) as usize % 4],
        plane_normal: [
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
            rng.range(0.2, 1.0),
        ],
        rotation_mask: [rng.chance(0.85), rng.chance(0.85), rng.chance(0.85)],
        axis_mask: [rng.chance(0.85), rng.chance(0.85), rng.chance(0.85)],
        admittance_m_per_n_s: rng.range(0.0, 0.05),
        admittance_rad_per_n_m_s: rng.range(0.0, 1.0),
        angular_speed_cap_rad_per_s: rng.range(0.05, 1.0),
        angular_acceleration_limit_rad_per_s2: rng.range(0.5, 5.0),
        speed_cap_m_per_s: rng.range(0.02, 0.25),
        acceleration_limit_m_per_s2: rng.range(0.1, 2.5),
        kp_per_s: rng.range(0.0, 50.0),
        kd: rng.range(0.0, 3.0),
        torque_deadband_n_m: rng.range(0.3, 2.0),
        torque_saturation_n_m: rng.range(1.0, 10.0),
        ik_method: methods[(rng.next_f64() * 3.0) as usize % 3],
        optimize: rng.chance(0.7),
        null_space_gain_per_s: rng.range(0.0, 20.0),
        joint_speed_fraction: rng.range(0.1, 1.0),
        joint_limit_margin_rad: rng.range(0.01, 0.2),
        blend_time_s: rng.range(0.0, 0.5),
        ..AdmittanceParams::default()
    }
}

/// Random wrenches up to ±150 N and ±20 N·m an axis, random parameters (task, guiding mode,
/// plane, locks, caps) changed mid-drag, e-stops and resets, from random starts including
/// ones at the joint limits: the command stream keeps every joint, Cartesian and angular cap.
#[test]
fn random_wrenches_and_parameter_changes_keep_every_cap_in_six_dimensions() {
    for name in ["panda.urdf", "ur5e.urdf", "schunk_6dof.urdf"] {
        let robot = shipped(name);
        let mut worst = dragteach_core::safety::JudgeReport::default();
        for seed in 0..6u64 {
            let mut rng = Rng(seed.wrapping_mul(0x2545_f491_4f6c_dd1d) ^ 0x51);
            let mut params = random_params(&mut rng);
            let mut c =
                Controller::with_safety(robot.clone(), params.clone(), SafetyConfig::default())
                    .expect("within the ceilings");
            let mut q = JointVector::zeros();
            for i in 0..robot.dof() {
                let (lo, hi) = (robot.min()[i], robot.max()[i]);
                q[i] = match seed % 3 {
                    0 => rng.range(lo, hi),
                    // At a limit, and just past it.
                    1 => hi - rng.range(-0.01, 0.02),
                    _ => robot.home()[i],
                };
            }
            let mut arm = SimArm::new(&robot, q);
            let mut judge = StreamJudge::new(&robot, &Default::default());
            let (mut force, mut torque) = ([0.0; 3], [0.0; 3]);
            for k in 0..4000 {
                let t = k as f64 * DT;
                if k % 250 == 0 {
                    let hand = rng.chance(0.8);
                    for a in 0..3 {
                        force[a] = if hand { rng.range(-150.0, 150.0) } else { 0.0 };
                        torque[a] = if hand { rng.range(-20.0, 20.0) } else { 0.0 };
                    }
                    if rng.chance(0.4) {
                        params = random_params(&mut rng);
                        c.set_params(params.clone()).expect("within the ceilings");
                    }
                    if rng.chance(0.05) {
                        c.estop();
                    } else if c.is_estopped() && rng.chance(0.5) {
                        c.reset();
                        judge.restart();
                    }
                }
                c.set_wrench(force, torque, t).expect("finite");
                let out = *c.tick(t, arm.q());
                judge.observe(&out.q_command, DT, &JudgeLimits::in_force(&robot, &params));
                arm.step(&out.q_command, DT);
            }
            let r = judge.report();
            assert!(r.clean(1e-6), "{name} seed {seed}: {r:#?}");
            worst.merge(r);
        }
        println!(
            "{name}: worst joint speed {:.3}, acceleration {:.3}, cap {:.3}, angular cap {:.3} \
             of their limits; fastest turn {:.3} rad/s",
            worst.worst_joint_speed_ratio,
            worst.worst_joint_acceleration_ratio,
            worst.worst_cap_ratio,
            worst.worst_angular_cap_ratio,
            worst.worst_angular_speed_rad_per_s
        );
        assert!(
            worst.worst_angular_speed_rad_per_s > 0.05,
            "{name}: nothing turned"
        );
    }
}

#[test]
fn a_torque_that_is_not_finite_is_refused_and_holds_the_arm() {
    let robot = shipped("ur5e.urdf");
    let mut c = Controller::new(robot.clone(), pose_params(GuidingMode::Free)).expect("valid");
    let q = robot.home();
    c.set_wrench([0.0; 3], [0.0; 3], 0.0).expect("finite");
    c.tick(0.0, &q);
    assert!(
        c.set_wrench([5.0, 0.0, 0.0], [f64::NAN, 0.0, 0.0], 0.001)
            .is_err()
    );
    let out = *c.tick(0.001, &q);
    assert_eq!(out.mode, ControlMode::Holding);
    assert!(out.faults.non_finite_force);
    assert_eq!(out.q_command, q);
}

/// A slow drag in full pose (2.5 N, just past the deadband, for 6 s): the configuration
/// optimization, the augmented step's self-motion, keeps W at the least the full solver finds
/// for the tool pose reached, along the way; gradient projection, the comparison, lowers W
/// too. The tool's pose is the task's: the self-motion does not disturb it.
#[test]
fn the_self_motion_keeps_w_at_its_least_on_the_seven_joint_arm() {
    use dragteach_core::ik::pose::PoseOptions;
    use dragteach_core::ik::task::Task;
    let robot = shipped("panda.urdf");
    let start = robot
        .joints_from_slice(&[0.3, -0.4, 0.5, -2.0, 0.2, 1.9, -0.6])
        .expect("7 joints");
    let w0 = dragteach_core::objective::w(&robot, &start);
    for method in [IkMethod::Augmented, IkMethod::Projection] {
        let params = AdmittanceParams {
            ik_method: method,
            ..pose_params(GuidingMode::Translation)
        };
        let mut c = Controller::new(robot.clone(), params.clone()).expect("valid");
        let mut arm = SimArm::new(&robot, start);
        let mut worst_gap: f64 = 0.0;
        let mut last = start;
        for k in 0..6000 {
            let t = k as f64 * DT;
            c.set_wrench([2.5, 0.0, 0.0], [0.0; 3], t).expect("finite");
            last = c.tick(t, arm.q()).q_command;
            arm.step(&last, DT);
            if k >= 2000 && k % 1000 == 0 {
                let best = robot
                    .solve_task_ik(
                        &Task::Pose(robot.tool_pose(&last)),
                        &PoseOptions {
                            from: Some(last),
                            ..Default::default()
                        },
                    )
                    .expect("solves");
                let w = dragteach_core::objective::w(&robot, &last);
                worst_gap = worst_gap.max(w / best.w - 1.0);
            }
        }
        let w_end = dragteach_core::objective::w(&robot, &last);
        let turned =
            rotation_error(&robot.tool_rotation(&last), &robot.tool_rotation(&start)).norm();
        println!(
            "{method}: W {w0:.4} -> {w_end:.4}, at most {:.3} % above the least for the pose \
             reached; tool turned {turned:.2e} rad",
            worst_gap * 100.0
        );
        assert!(w_end < w0, "{method}: W did not fall: {w0} -> {w_end}");
        assert!(turned < 2e-3, "{method}: the tool turned {turned} rad");
        if method == IkMethod::Augmented {
            assert!(
                worst_gap < 0.01,
                "W {:.2} % above its least",
                worst_gap * 100.0
            );
        }
    }
}
