//! Deterministic sweeps of the core's properties. They run natively and in a browser
//! (`cargo xtask test web` runs them in headless Chromium).

#[cfg(target_family = "wasm")]
use wasm_bindgen_test::wasm_bindgen_test as test;
#[cfg(target_family = "wasm")]
wasm_bindgen_test::wasm_bindgen_test_configure!(run_in_browser);

mod common;

use common::{Rng, singular_poses};
use dragteach_core::ik::step::{self, Linearization};
use dragteach_core::ik::{IkMethod, IkOptions, IkStatus};
use dragteach_core::{AdmittanceParams, Controller, Robot, SimArm, Vec3};

/// Eq. (3) of the paper, written out.
fn eq3(q: &[f64; 4]) -> Vec3 {
    let (l1, l2, l3, l4) = (0.3, 0.3, 0.3, 0.2);
    let r = l2 * q[1].cos() + l3 * (q[1] + q[2]).cos() + l4 * (q[1] + q[2] + q[3]).cos();
    Vec3::new(
        r * q[0].cos(),
        r * q[0].sin(),
        l1 + l2 * q[1].sin() + l3 * (q[1] + q[2]).sin() + l4 * (q[1] + q[2] + q[3]).sin(),
    )
}

#[test]
fn fk_matches_the_papers_position_equation() {
    let robot = Robot::paper_arm();
    let mut rng = Rng(7);
    for _ in 0..500 {
        let q = rng.configuration(&robot);
        let p = robot.fk(&q);
        let expected = eq3(&[q[0], q[1], q[2], q[3]]);
        assert!(
            (p - expected).norm() < 1e-12,
            "q = {q:?}: {p:?} vs {expected:?}"
        );
    }
}

#[test]
fn augmented_ik_chain_walk_agrees_with_the_closed_form() {
    // A shoulder tilted by 1e-10 rad keeps the geometric seeds but not the closed-form
    // kinematics: the generic chain walk and step solve the same problem.
    let exact = Robot::paper_arm();
    let mut d = exact.description().clone();
    d.joints[1].alpha_rad += 1e-10;
    let walked = Robot::from_description(d).expect("valid");
    assert!(walked.planar_structure().is_some());
    let mut rng = Rng(5);
    let options = IkOptions::new(IkMethod::Augmented);
    let mut differ = 0;
    for _ in 0..300 {
        let target = exact.fk(&rng.configuration(&exact));
        let a = exact.solve_ik(&target, &options).expect("finite target");
        let b = walked.solve_ik(&target, &options).expect("finite target");
        assert!(a.converged && b.converged, "{target:?}: {a:?} {b:?}");
        assert!((walked.fk(&b.q) - target).norm() < 1e-6 && walked.within_limits(&b.q));
        if (a.w - b.w).abs() > 1e-6 * a.w {
            differ += 1;
        }
    }
    // They stop and give up by different tests, which may rarely pick another minimum.
    assert!(differ <= 3, "{differ} of 300 targets differ in W");
}

#[test]
fn augmented_ik_round_trips_within_limits() {
    let robot = Robot::paper_arm();
    let mut rng = Rng(11);
    let options = IkOptions::new(IkMethod::Augmented);
    for _ in 0..300 {
        let target = robot.fk(&rng.configuration(&robot));
        let s = robot.solve_ik(&target, &options).expect("finite target");
        assert!(s.converged, "target {target:?} not reached: {s:?}");
        assert!((robot.fk(&s.q) - target).norm() < 1e-6);
        assert!(robot.within_limits(&s.q));
    }
}

/// The sampling method reported `status: Converged` with `converged: false` for a solution
/// outside the tolerance.
#[test]
fn sampling_reports_the_status_its_converged_flag_says() {
    let robot = Robot::paper_arm();
    let target = robot.fk(&robot.home());
    for (tolerance_m, converged) in [(1e-6, true), (0.0, false)] {
        let options = IkOptions {
            tolerance_m,
            ..IkOptions::new(IkMethod::Sampling)
        };
        let s = robot.solve_ik(&target, &options).expect("finite target");
        assert_eq!(s.converged, converged, "{s:?}");
        match s.status {
            IkStatus::Converged => assert!(s.converged, "{s:?}"),
            IkStatus::Unreachable { closest_m } => {
                assert!(!s.converged, "{s:?}");
                let p = robot.fk(&s.q);
                assert_eq!(closest_m, [p.x, p.y, p.z]);
            }
        }
    }
}

#[test]
fn steps_stay_finite_at_singular_poses() {
    let robot = Robot::paper_arm();
    let mut rng = Rng(3);
    for q in singular_poses(&robot) {
        let lin = Linearization::new(&robot, &q);
        for _ in 0..20 {
            let dp = Vec3::new(
                rng.range(-1e-3, 1e-3),
                rng.range(-1e-3, 1e-3),
                rng.range(-1e-3, 1e-3),
            );
            for method in IkMethod::ALL {
                for gain in [None, Some(0.003), Some(1.0)] {
                    let st = step::step(&robot, method, &q, &lin, &dp, gain);
                    assert!(
                        st.dq.iter().all(|v| v.is_finite()),
                        "{method} at {q:?}: {:?}",
                        st.dq
                    );
                }
            }
        }
    }
}

#[test]
fn controller_keeps_joints_within_limits_under_random_forces() {
    let robot = Robot::paper_arm();
    let mut rng = Rng(5);
    for trial in 0..4 {
        let params = AdmittanceParams {
            ik_method: IkMethod::ALL[trial % 4],
            ..Default::default()
        };
        let mut c = Controller::new(robot.clone(), params).expect("valid");
        let mut arm = SimArm::new(&robot, robot.home());
        let mut f = [0.0; 3];
        for k in 0..6000 {
            if k % 300 == 0 {
                f = [
                    rng.range(-60.0, 60.0),
                    rng.range(-60.0, 60.0),
                    rng.range(-60.0, 60.0),
                ];
            }
            let t = k as f64 * 1e-3;
            c.set_force(f, t).expect("finite");
            let out = *c.tick(t, arm.q());
            assert!(
                robot.within_limits(&out.q_command),
                "tick {k}: {:?}",
                out.q_command
            );
            assert!(out.q_command.iter().all(|v| v.is_finite()));
            arm.step(&out.q_command, 1e-3);
        }
    }
}

#[test]
fn the_arm_does_not_move_by_itself_after_reset() {
    // Regression: with configuration optimization on and no force, the self-motion turned
    // joints by 15-30° within 3 s of a reset. It runs only while a hand guides the arm.
    let robot = Robot::paper_arm();
    let mut c = Controller::new(robot.clone(), AdmittanceParams::default()).expect("valid");
    let mut arm = SimArm::new(&robot, robot.home());
    let mut t = 0.0;
    for _ in 0..800 {
        c.set_force([12.0, 6.0, 0.0], t).expect("finite");
        let q = c.tick(t, arm.q()).q_command;
        arm.step(&q, 1e-3);
        t += 1e-3;
    }
    c.reset();
    let mut first = None;
    for _ in 0..3000 {
        c.set_force([0.0; 3], t).expect("finite");
        let out = *c.tick(t, arm.q());
        assert!(!out.optimizing, "no self-motion without a hand");
        arm.step(&out.q_command, 1e-3);
        t += 1e-3;
        let q0 = *first.get_or_insert(out.q_command);
        assert!(
            (out.q_command - q0).amax() < 1e-9,
            "the command moved by {} rad with no hand on the arm",
            (out.q_command - q0).amax()
        );
    }
    // With a hand on it, the optimization works again and lowers W.
    let w0 = c.output().w;
    for _ in 0..1500 {
        c.set_force([0.0, 8.0, 0.0], t).expect("finite");
        let q = c.tick(t, arm.q()).q_command;
        arm.step(&q, 1e-3);
        t += 1e-3;
    }
    assert!(c.output().optimizing);
    assert!(c.output().w.is_finite() && w0.is_finite());
}

#[test]
fn tool_rotation_is_the_last_frame_and_orthonormal() {
    let robot = Robot::paper_arm();
    let mut rng = Rng(17);
    for _ in 0..100 {
        let q = rng.configuration(&robot);
        let r = robot.tool_rotation(&q);
        let frames = robot.frames(&q);
        let last = frames
            .last()
            .expect("tool frame")
            .rotation
            .to_rotation_matrix();
        assert!((r - last.matrix()).norm() < 1e-12);
        assert!((r.transpose() * r - nalgebra::Matrix3::identity()).norm() < 1e-12);
        // For the paper's arm the tool x axis points along the last link, at angle ε in the arm's plane.
        let eps = q[1] + q[2] + q[3];
        let x = r.column(0);
        assert!((x.z - eps.sin()).abs() < 1e-12);
    }
}
