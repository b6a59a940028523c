//! Property tests (native): kinematics against independent formulas, IK round trips,
//! null-space behaviour, robustness at singularities and with any finite input.
#![cfg(not(target_family = "wasm"))]

use approx::assert_relative_eq;
use dragteach_core::ik::linalg::null_space_constraint;
use dragteach_core::ik::step::{self, Linearization};
use dragteach_core::ik::{IkMethod, IkOptions};
use dragteach_core::kinematics::jacobian_of;
use dragteach_core::{AdmittanceParams, Controller, JointVector, Robot, SimArm, objective};
use nalgebra::{Matrix4, Vector3, Vector4};
use proptest::prelude::*;

fn q_within(robot: &Robot) -> impl Strategy<Value = JointVector> {
    let lo: Vec<f64> = (0..robot.dof()).map(|i| robot.min()[i]).collect();
    let hi: Vec<f64> = (0..robot.dof()).map(|i| robot.max()[i]).collect();
    (0..robot.dof())
        .map(|i| lo[i]..=hi[i])
        .collect::<Vec<_>>()
        .prop_map(|v| {
            let mut q = JointVector::zeros();
            for (i, x) in v.into_iter().enumerate() {
                q[i] = x;
            }
            q
        })
}

/// Eq. (1) written as a 4×4 matrix, multiplied out as in eq. (2).
fn dh_product(robot: &Robot, q: &JointVector) -> Vector3<f64> {
    let d = robot.description();
    let link = |a: f64, alpha: f64, dd: f64, theta: f64| {
        let (st, ct) = theta.sin_cos();
        let (sa, ca) = alpha.sin_cos();
        Matrix4::new(
            ct,
            -st,
            0.0,
            a, //
            st * ca,
            ct * ca,
            -sa,
            -dd * sa, //
            st * sa,
            ct * sa,
            ca,
            dd * ca, //
            0.0,
            0.0,
            0.0,
            1.0,
        )
    };
    let mut t = Matrix4::identity();
    for (i, j) in d.joints.iter().enumerate() {
        t *= link(j.a_m, j.alpha_rad, j.d_m, q[i] + j.theta_offset_rad);
    }
    t *= link(d.tool.a_m, d.tool.alpha_rad, d.tool.d_m, d.tool.theta_rad);
    let p = t * Vector4::new(0.0, 0.0, 0.0, 1.0);
    Vector3::new(p.x, p.y, p.z)
}

/// A 6-joint arm with offsets and a tilted tool, to exercise the general chain.
fn general_arm() -> Robot {
    let json = r#"{
      "name": "test 6R", "convention": "modified_dh",
      "joints": [
        {"a_m":0.0,"alpha_rad":0.0,"d_m":0.34,"theta_offset_rad":0.1,"min_rad":-2.9,"max_rad":2.9},
        {"a_m":0.0,"alpha_rad":-1.5707963267948966,"d_m":0.0,"min_rad":-2.0,"max_rad":2.0},
        {"a_m":0.0,"alpha_rad":1.5707963267948966,"d_m":0.4,"min_rad":-2.9,"max_rad":2.9},
        {"a_m":0.05,"alpha_rad":1.5707963267948966,"d_m":0.0,"theta_offset_rad":-0.2,"min_rad":-2.0,"max_rad":2.0},
        {"a_m":0.0,"alpha_rad":-1.5707963267948966,"d_m":0.39,"min_rad":-2.9,"max_rad":2.9},
        {"a_m":0.0,"alpha_rad":1.5707963267948966,"d_m":0.0,"min_rad":-2.0,"max_rad":2.0}
      ],
      "tool": {"a_m":0.02,"alpha_rad":0.3,"d_m":0.12,"theta_rad":0.4}
    }"#;
    Robot::from_json(json).expect("valid test robot")
}

/// 256 cases per property, from a fixed seed so that CI is reproducible; set
/// `PROPTEST_RNG_SEED` (any u64) to explore other inputs.
fn config() -> ProptestConfig {
    let mut c = ProptestConfig {
        cases: 256,
        failure_persistence: None,
        ..ProptestConfig::default()
    };
    if std::env::var_os("PROPTEST_RNG_SEED").is_none() {
        c.rng_seed = proptest::test_runner::RngSeed::Fixed(20_261_214);
    }
    c
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn fk_equals_the_product_of_dh_matrices(q in q_within(&Robot::paper_arm()), qg in q_within(&general_arm())) {
        let robot = Robot::paper_arm();
        assert_relative_eq!(robot.fk(&q), dh_product(&robot, &q), epsilon = 1e-12);
        let g = general_arm();
        assert_relative_eq!(g.fk(&qg), dh_product(&g, &qg), epsilon = 1e-12);
    }

    #[test]
    fn jacobian_matches_finite_differences(q in q_within(&Robot::paper_arm()), qg in q_within(&general_arm())) {
        for (robot, q) in [(Robot::paper_arm(), q), (general_arm(), qg)] {
            let j = robot.jacobian(&q);
            let h = 1e-6;
            for k in 0..robot.dof() {
                let mut qp = q;
                let mut qm = q;
                qp[k] += h;
                qm[k] -= h;
                let fd = (robot.fk(&qp) - robot.fk(&qm)) / (2.0 * h);
                assert_relative_eq!(j.column(k).into_owned(), fd, epsilon = 1e-8);
            }
        }
    }

    #[test]
    fn null_space_row_matches_finite_differences(q in q_within(&Robot::paper_arm())) {
        let robot = Robot::paper_arm();
        let g_at = |q: &JointVector| {
            let chain = robot.chain(q);
            let j = jacobian_of(&chain);
            let (_, grad, hess) = objective::w_with_derivatives(&robot, q);
            null_space_constraint(&chain, &j, &grad, &hess)
        };
        // Stay clear of singularities and of the linear continuation near the limits.
        let Some(c) = g_at(&q) else { return Ok(()) };
        prop_assume!(c.cofactor_norm > 1e-3);
        prop_assume!((0..4).all(|i| {
            let r = robot.max()[i] - robot.min()[i];
            q[i] > robot.min()[i] + 0.05 * r && q[i] < robot.max()[i] - 0.05 * r
        }));
        let h = 1e-6;
        for k in 0..4 {
            let mut qp = q;
            let mut qm = q;
            qp[k] += h;
            qm[k] -= h;
            let (Some(cp), Some(cm)) = (g_at(&qp), g_at(&qm)) else { return Ok(()) };
            let fd = (cp.g - cm.g) / (2.0 * h);
            prop_assert!((c.jn[k] - fd).abs() < 1e-5 * (1.0 + fd.abs()), "k={k}: {} vs {fd}", c.jn[k]);
        }
        // J n = 0 and |n| = 1.
        let j = robot.jacobian(&q);
        prop_assert!((j * c.n).norm() < 1e-12);
        prop_assert!((c.n.norm() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn augmented_step_solves_the_square_augmented_system(q in q_within(&Robot::paper_arm()),
                                                        dp in prop::array::uniform3(-1e-3..1e-3f64),
                                                        lambda in 0.0..0.05f64) {
        let robot = Robot::paper_arm();
        let lin = Linearization::new(&robot, &q);
        let (_, grad, hess) = objective::w_with_derivatives(&robot, &q);
        let Some(c) = null_space_constraint(&lin.chain, &lin.j, &grad, &hess) else { return Ok(()) };
        prop_assume!(c.cofactor_norm > 1e-2 && c.jn.dot(&c.n) > 0.1);
        // Inside the trust region of the descent term.
        prop_assume!(c.g.abs() < c.jn.dot(&c.n));
        prop_assume!(dragteach_core::kinematics::manipulability(&lin.j) > 5e-3);
        let dp = Vector3::new(dp[0], dp[1], dp[2]);
        let st = step::augmented(&robot, &q, &lin, &dp, Some(lambda));
        // J_a = [J; J_N] as an explicit 4×4 matrix, solved by LU.
        let mut ja = Matrix4::zeros();
        for col in 0..4 {
            for row in 0..3 {
                ja[(row, col)] = lin.j[(row, col)];
            }
            ja[(3, col)] = c.jn[col];
        }
        let rhs = Vector4::new(dp.x, dp.y, dp.z, -lambda * c.g);
        let expected = ja.lu().solve(&rhs).expect("regular J_a");
        for i in 0..4 {
            prop_assert!((st.dq[i] - expected[i]).abs() < 1e-9 * (1.0 + expected[i].abs()), "{:?} vs {expected:?}", st.dq);
        }
    }

    #[test]
    fn fk_ik_round_trip(q in q_within(&Robot::paper_arm())) {
        let robot = Robot::paper_arm();
        let target = robot.fk(&q);
        for method in [IkMethod::Augmented, IkMethod::Dls, IkMethod::Sampling] {
            let s = robot.solve_ik(&target, &IkOptions::new(method)).expect("finite");
            prop_assert!(s.converged, "{method}: {s:?}");
            prop_assert!((robot.fk(&s.q) - target).norm() < 1e-6);
            prop_assert!(robot.within_limits(&s.q));
        }
    }

    #[test]
    fn null_space_step_leaves_the_end_effector_in_place(q in q_within(&Robot::paper_arm())) {
        let robot = Robot::paper_arm();
        let lin = Linearization::new(&robot, &q);
        let st = step::augmented(&robot, &q, &lin, &Vector3::zeros(), Some(0.003));
        let moved = st.dq.norm();
        let dp = (robot.fk(&(q + st.dq)) - lin.chain.tool_position).norm();
        // First order: zero; what is left is the curvature of the self-motion.
        prop_assert!(dp <= 1.0 * moved * moved + 1e-15, "moved {moved} rad, tool moved {dp} m");
    }

    #[test]
    fn null_space_step_never_raises_w(q in q_within(&Robot::paper_arm())) {
        let robot = Robot::paper_arm();
        let lin = Linearization::new(&robot, &q);
        for method in [IkMethod::Augmented, IkMethod::Projection] {
            let st = step::step(&robot, method, &q, &lin, &Vector3::zeros(), Some(0.003));
            let st = step::enforce_joint_limits(&robot, &q, &lin, &Vector3::zeros(), st, 0.0);
            let before = objective::w(&robot, &q);
            let after = objective::w(&robot, &(q + st.dq));
            prop_assert!(after <= before + 1e-9 * before, "{method}: {before} -> {after}");
        }
    }

    #[test]
    fn any_finite_input_gives_finite_commands_within_limits(
        q in prop::array::uniform4(-10.0..10.0f64),
        forces in prop::collection::vec(prop::array::uniform3(-1e6..1e6f64), 1..8),
        method in 0usize..4,
    ) {
        let robot = Robot::paper_arm();
        let params = AdmittanceParams { ik_method: IkMethod::ALL[method], ..Default::default() };
        let mut c = Controller::new(robot.clone(), params).expect("valid");
        let start = robot.joints_from_slice(&q).expect("4");
        let mut arm = SimArm::new(&robot, start);
        let mut t = 0.0;
        for f in &forces {
            for _ in 0..50 {
                c.set_force(*f, t).expect("finite");
                let out = *c.tick(t, arm.q());
                prop_assert!(out.q_command.iter().all(|v| v.is_finite()));
                prop_assert!(robot.within_limits(&out.q_command));
                prop_assert!(out.velocity_m_per_s.norm() <= 0.25 + 1e-9);
                arm.step(&out.q_command, 1e-3);
                t += 1e-3;
            }
        }
    }
}
