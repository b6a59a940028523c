//! Full IK of a task (`ik::pose`): FK → IK → FK round trips in full pose on the 6- and
//! 7-joint arms and in position on arms of more joints, judged by the FK of the answer; W
//! stationary on the self-motion where joints are left free (judged by W itself along the
//! Jacobian's null space); the unreachable and the malformed.

mod common;

use common::Rng;
use dragteach_core::ik::pose::PoseOptions;
use dragteach_core::ik::task::{Task, rotation_error};
use dragteach_core::robot::SHIPPED_ROBOTS;
use dragteach_core::{IkError, JointVector, Robot, objective};
use nalgebra::{DMatrix, Translation3};

fn load(file: &str) -> Robot {
    let (_, text) = SHIPPED_ROBOTS
        .into_iter()
        .find(|(n, _)| *n == file)
        .expect("shipped");
    if file.ends_with(".json") {
        Robot::from_json(text).expect("valid")
    } else {
        Robot::from_urdf(text, None, None).expect("valid")
    }
}

/// How far the answer's tool is from the task, by FK: metres and radians.
fn miss(robot: &Robot, task: &Task, q: &JointVector) -> (f64, f64) {
    let pose = robot.tool_pose(q);
    let dp = (pose.translation.vector - task.position()).norm();
    let dr = match task {
        Task::Pose(t) => rotation_error(t.rotation.matrix(), pose.rotation.matrix()).norm(),
        Task::Position(_) => 0.0,
    };
    (dp, dr)
}

/// The task of reaching the tool pose (or only the tool point) at `q`.
fn fk_task(robot: &Robot, q: &JointVector, pose: bool) -> Task {
    if pose {
        Task::Pose(robot.tool_pose(q))
    } else {
        Task::Position(robot.fk(q))
    }
}

/// The Jacobian's null space (task rows), from its SVD: one column a free joint.
fn null_space(robot: &Robot, task: &Task, q: &JointVector) -> DMatrix<f64> {
    let (m, n) = (task.dimension(), robot.dof());
    let j = task.jacobian(&robot.chain(q));
    let mut full = DMatrix::zeros(n, n);
    for r in 0..m {
        for c in 0..n {
            full[(r, c)] = j[(r, c)];
        }
    }
    let svd = full.svd(false, true);
    let vt = svd.v_t.expect("V asked for");
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|a, b| svd.singular_values[*b].total_cmp(&svd.singular_values[*a]));
    let mut basis = DMatrix::zeros(n, n - m);
    for (k, &i) in order[m..].iter().enumerate() {
        for c in 0..n {
            basis[(c, k)] = vt[(i, c)];
        }
    }
    basis
}

/// The largest slope of W along the null space at q, by central differences of W.
fn null_slope(robot: &Robot, task: &Task, q: &JointVector) -> f64 {
    let basis = null_space(robot, task, q);
    let h = 1e-6;
    let mut worst: f64 = 0.0;
    for k in 0..basis.ncols() {
        let mut plus = *q;
        let mut minus = *q;
        for c in 0..robot.dof() {
            plus[c] += h * basis[(c, k)];
            minus[c] -= h * basis[(c, k)];
        }
        let slope = (objective::w(robot, &plus) - objective::w(robot, &minus)) / (2.0 * h);
        worst = worst.max(slope.abs());
    }
    worst
}

/// Solves FK targets of random joints; the share of the answers, away from the limits,
/// where W is stationary on the self-motion.
fn round_trips(file: &str, pose: bool, targets: usize, seed: u64) -> f64 {
    let robot = load(file);
    let mut rng = Rng(seed);
    let (mut solved, mut at_a_limit, mut stationary, mut interior) = (0, 0, 0, 0);
    for _ in 0..targets {
        let task = fk_task(&robot, &rng.configuration(&robot), pose);
        let s = robot
            .solve_task_ik(&task, &PoseOptions::default())
            .expect("a valid task");
        assert!(robot.within_limits(&s.q), "{file}: {:?}", s.q);
        let (dp, dr) = miss(&robot, &task, &s.q);
        if s.converged {
            assert!(
                dp <= 1e-6 && dr <= 1e-6,
                "{file}: converged but {dp} m, {dr} rad"
            );
            solved += 1;
            // Where the self-motion runs into a joint's limit, W's least on it may be there,
            // not stationary: those are counted, and must be few.
            let bound = (0..robot.dof()).any(|i| {
                let margin = 0.02 * (robot.max()[i] - robot.min()[i]);
                s.q[i] < robot.min()[i] + margin || s.q[i] > robot.max()[i] - margin
            });
            at_a_limit += usize::from(bound);
            if robot.dof() > task.dimension() && !bound {
                // W is stationary on the self-motion: flat along the null space, where its
                // gradient is not.
                let (_, grad, _) = objective::w_with_derivatives(&robot, &s.q);
                let slope = null_slope(&robot, &task, &s.q);
                interior += 1;
                stationary += usize::from(slope <= 1e-3 * (1.0 + grad.norm()));
            }
        }
    }
    assert!(
        solved * 100 >= targets * 99,
        "{file}: {solved} of {targets} solved"
    );
    assert!(
        at_a_limit * 5 <= targets,
        "{file}: {at_a_limit} of {targets} end by a limit"
    );
    if interior == 0 {
        1.0
    } else {
        stationary as f64 / interior as f64
    }
}

#[test]
fn full_pose_round_trips_on_the_six_and_seven_joint_arms() {
    round_trips("ur5e.urdf", true, 150, 41);
    round_trips("schunk_6dof.urdf", true, 100, 42);
    let stationary = round_trips("panda.urdf", true, 150, 43);
    eprintln!("panda pose: W stationary on {:.0} %", 100.0 * stationary);
    assert!(stationary >= 0.8, "W stationary on {stationary}");
}

#[test]
fn position_round_trips_leave_several_joints_to_w() {
    for (file, seed) in [
        ("panda.urdf", 44),       // four free joints
        ("ur5e.urdf", 45),        // three
        ("schunk_4dof.json", 46), // the paper's one
    ] {
        let stationary = round_trips(file, false, 100, seed);
        eprintln!(
            "{file} position: W stationary on {:.0} %",
            100.0 * stationary
        );
        assert!(stationary >= 0.8, "{file}: W stationary on {stationary}");
    }
}

#[test]
fn making_w_stationary_lowers_it_against_the_first_pose_reached() {
    // The multi-start Newton solve (the closed form left out: it does not start where the
    // plain solve does).
    let robot = load("panda.urdf");
    let mut rng = Rng(47);
    let (mut lower, mut compared) = (0, 0);
    for _ in 0..60 {
        let task = Task::Pose(robot.tool_pose(&rng.configuration(&robot)));
        let optimized = robot
            .solve_task_ik(
                &task,
                &PoseOptions {
                    closed_form: false,
                    ..PoseOptions::default()
                },
            )
            .expect("valid");
        let plain = robot
            .solve_task_ik(
                &task,
                &PoseOptions {
                    optimize: false,
                    ..PoseOptions::default()
                },
            )
            .expect("valid");
        if optimized.converged && plain.converged && optimized.starts == plain.starts {
            compared += 1;
            // From the same start the optimization only moves along the self-motion
            // downhill from the first pose reached.
            assert!(
                optimized.w <= plain.w + 1e-9,
                "{} > {}",
                optimized.w,
                plain.w
            );
            lower += usize::from(optimized.w < plain.w - 1e-6);
        }
    }
    assert!(
        compared >= 50 && lower * 2 >= compared,
        "{lower} of {compared}"
    );
}

#[test]
fn an_unreachable_pose_gets_the_closest_pose_within_limits() {
    let robot = load("panda.urdf");
    let q = robot.home();
    let far = Translation3::new(2.0, 0.0, 0.0) * robot.tool_pose(&q);
    let s = robot
        .solve_task_ik(&Task::Pose(far), &PoseOptions::default())
        .expect("valid");
    assert!(!s.converged);
    assert!(robot.within_limits(&s.q));
    let (dp, _) = miss(&robot, &Task::Pose(far), &s.q);
    assert!((dp - s.position_error_m).abs() < 1e-12);
    // The Panda reaches about 0.86 m from its shoulder: the target is well beyond it.
    assert!(s.position_error_m > 1.0, "{}", s.position_error_m);
    // A joint held at its limit still counts as within it, a pose past the reach never as
    // reached: the reported error is the FK's.
}

#[test]
fn a_malformed_task_is_refused() {
    let robot = load("panda.urdf");
    let mut t = robot.tool_pose(&robot.home());
    t.translation.vector.y = f64::NAN;
    assert_eq!(
        robot.solve_task_ik(&Task::Pose(t), &PoseOptions::default()),
        Err(IkError::NonFiniteTask)
    );
    let paper = Robot::paper_arm();
    let pose = Task::Pose(paper.tool_pose(&paper.home()));
    assert!(matches!(
        paper.solve_task_ik(&pose, &PoseOptions::default()),
        Err(IkError::Unsupported { .. })
    ));
    let mut from = robot.home();
    from[3] = robot.max()[3] + 0.1;
    let options = PoseOptions {
        from: Some(from),
        ..PoseOptions::default()
    };
    let task = Task::Pose(robot.tool_pose(&robot.home()));
    assert!(matches!(
        robot.solve_task_ik(&task, &options),
        Err(IkError::Seed(_))
    ));
}

#[test]
fn a_target_at_full_stretch_and_at_the_limits_is_reached() {
    // The UR5e stretched straight up (a singular pose: shoulder, elbow and wrist in line),
    // and the Panda with every joint at a limit, and at its singularities.
    let ur5e = load("ur5e.urdf");
    let up = ur5e
        .joints_from_slice(&[0.0, -std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0, 0.0])
        .expect("six");
    let panda = load("panda.urdf");
    let mut corner = JointVector::zeros();
    for i in 0..7 {
        corner[i] = if i % 2 == 0 {
            panda.min()[i]
        } else {
            panda.max()[i]
        };
    }
    // The Panda's own singular poses: the shoulder's first and third axes in line (q2 = 0),
    // the wrist's fifth and seventh in line (q6 = 0), the elbow nearly straight (q4 at its
    // upper limit), and all three at once.
    let panda_at = |q: [f64; 7]| panda.joints_from_slice(&q).expect("seven");
    let shoulder = panda_at([0.4, 0.0, -0.7, -1.6, 0.3, 1.8, 0.2]);
    let wrist = panda_at([0.4, -0.5, -0.7, -1.6, 0.3, 0.0, 0.2]);
    let stretched = panda_at([0.4, -0.5, -0.7, panda.max()[3], 0.3, 1.8, 0.2]);
    let all = panda_at([0.0, 0.0, 0.0, panda.max()[3], 0.0, 0.0, 0.0]);
    for (robot, q) in [
        (&ur5e, up),
        (&panda, corner),
        (&panda, shoulder),
        (&panda, wrist),
        (&panda, stretched),
        (&panda, all),
    ] {
        let task = Task::Pose(robot.tool_pose(&q));
        let s = robot
            .solve_task_ik(&task, &PoseOptions::default())
            .expect("valid");
        assert!(s.converged, "{}: {s:?}", robot.name());
        let (dp, dr) = miss(robot, &task, &s.q);
        assert!(
            dp <= 1e-6 && dr <= 1e-6,
            "{}: {dp} m {dr} rad",
            robot.name()
        );
        assert!(robot.within_limits(&s.q));
    }
}

/// `q` taken back onto the task's target by Gauss-Newton steps (the SVD's pseudo-inverse).
fn onto_target(robot: &Robot, task: &Task, mut q: JointVector) -> JointVector {
    let (m, n) = (task.dimension(), robot.dof());
    for _ in 0..30 {
        let chain = robot.chain(&q);
        let e = task.error(&chain);
        if e.rows(0, m).norm() < 1e-13 {
            break;
        }
        let j = task.jacobian(&chain);
        let jm = DMatrix::from_fn(m, n, |r, c| j[(r, c)]);
        let pinv = jm.pseudo_inverse(1e-12).expect("an SVD");
        let dq = pinv * DMatrix::from_fn(m, 1, |r, _| e[r]);
        for c in 0..n {
            q[c] += dq[(c, 0)];
        }
    }
    q
}

#[test]
fn the_answer_is_a_minimum_of_w_along_the_self_motion_not_a_maximum() {
    // Newton on `Nᵀ∇W = 0` heads for any stationary point of W: a maximum along the
    // self-motion too. Judged on the answer's neighbours on the self-motion (a step along
    // the null space, taken back onto the target by an independent Gauss-Newton): W is no
    // lower there.
    let robot = load("panda.urdf");
    let mut rng = Rng(48);
    let (mut interior, mut minima) = (0, 0);
    let mut worst: f64 = 0.0;
    for pose in [true, false] {
        for _ in 0..80 {
            let task = fk_task(&robot, &rng.configuration(&robot), pose);
            let s = robot
                .solve_task_ik(&task, &PoseOptions::default())
                .expect("valid");
            let away = (0..robot.dof()).all(|i| {
                let margin = 0.05 * (robot.max()[i] - robot.min()[i]);
                s.q[i] > robot.min()[i] + margin && s.q[i] < robot.max()[i] - margin
            });
            if !s.converged || !away {
                continue;
            }
            interior += 1;
            let basis = null_space(&robot, &task, &s.q);
            let mut lowest = f64::INFINITY;
            for k in 0..basis.ncols() {
                for sign in [-1.0, 1.0] {
                    let mut next = s.q;
                    for c in 0..robot.dof() {
                        next[c] += sign * 0.03 * basis[(c, k)];
                    }
                    let next = onto_target(&robot, &task, next);
                    let (dp, dr) = miss(&robot, &task, &next);
                    assert!(dp < 1e-9 && dr < 1e-9, "the neighbour is off the target");
                    lowest = lowest.min(objective::w(&robot, &next));
                }
            }
            let drop = (s.w - lowest) / s.w;
            worst = worst.max(drop);
            minima += usize::from(drop <= 1e-9);
        }
    }
    eprintln!(
        "a minimum along the self-motion at {minima} of {interior} answers; worst drop {worst:.2e}"
    );
    assert!(interior >= 60, "{interior} answers away from the limits");
    assert!(
        minima * 100 >= interior * 97,
        "W falls beside {} of {interior} answers (by up to {:.1} %)",
        interior - minima,
        100.0 * worst
    );
}

/// Joints drawn within the limits, each by a coin's toss within 2 % of its range from one
/// of its limits.
fn near_limits(robot: &Robot, rng: &mut Rng) -> JointVector {
    let mut q = rng.configuration(robot);
    for i in 0..robot.dof() {
        if rng.range(0.0, 1.0) < 0.5 {
            let inside = rng.range(0.0, 0.02) * (robot.max()[i] - robot.min()[i]);
            q[i] = if rng.range(0.0, 1.0) < 0.5 {
                robot.min()[i] + inside
            } else {
                robot.max()[i] - inside
            };
        }
    }
    q
}

#[test]
fn the_seven_joint_arm_gets_the_least_w_over_every_branch_of_its_self_motion() {
    // The Panda's closed form sweeps q7 over every branch; judged against an independent
    // reference: the least W that the Newton solve reaches from each of 60 random starts,
    // on targets of uniform joints and of joints near their limits.
    let robot = load("panda.urdf");
    let mut rng = Rng(49);
    let (mut within, mut compared, mut lower) = (0, 0, 0);
    let mut worst: f64 = 1.0;
    for k in 0..60 {
        let q = if k % 3 == 2 {
            near_limits(&robot, &mut rng)
        } else {
            rng.configuration(&robot)
        };
        let task = Task::Pose(robot.tool_pose(&q));
        let s = robot
            .solve_task_ik(&task, &PoseOptions::default())
            .expect("valid");
        assert!(s.converged, "{q:?} not solved");
        assert!(robot.within_limits(&s.q), "{:?}", s.q);
        let (dp, dr) = miss(&robot, &task, &s.q);
        assert!(dp <= 1e-6 && dr <= 1e-6, "{dp} m, {dr} rad");
        assert!((s.w - objective::w(&robot, &s.q)).abs() < 1e-9);
        let mut best = f64::INFINITY;
        for _ in 0..60 {
            let restart = PoseOptions {
                from: Some(rng.configuration(&robot)),
                max_starts: 1,
                closed_form: false,
                ..PoseOptions::default()
            };
            let r = robot.solve_task_ik(&task, &restart).expect("valid");
            let (dp, dr) = miss(&robot, &task, &r.q);
            if r.converged && dp <= 1e-6 && dr <= 1e-6 {
                best = best.min(r.w);
            }
        }
        if best.is_finite() {
            compared += 1;
            within += usize::from(s.w <= 1.05 * best);
            lower += usize::from(s.w < best - 1e-9);
            worst = worst.max(s.w / best);
        }
    }
    eprintln!(
        "within 5 % of the best of 60 restarts on {within} of {compared}, lower on {lower}; worst ratio {worst:.3}"
    );
    assert!(compared >= 55, "{compared} compared");
    assert!(
        within * 100 >= compared * 97,
        "{within} of {compared} within 5 % (worst ratio {worst:.3})"
    );
}

#[test]
fn the_closed_form_is_left_for_a_seed_or_the_plain_solve() {
    // A seed asks for the answer reached from it, and `optimize: false` for the first
    // pose reached: neither is the closed form's sweep.
    let robot = load("panda.urdf");
    let mut rng = Rng(50);
    let mut differs = 0;
    for _ in 0..20 {
        let q = rng.configuration(&robot);
        let task = Task::Pose(robot.tool_pose(&q));
        let swept = robot
            .solve_task_ik(&task, &PoseOptions::default())
            .expect("valid");
        let seeded = robot
            .solve_task_ik(
                &task,
                &PoseOptions {
                    from: Some(q),
                    optimize: false,
                    ..PoseOptions::default()
                },
            )
            .expect("valid");
        // From the answer itself, with nothing to optimize, the seed is the answer.
        assert!((seeded.q - q).amax() < 1e-9, "{:?} from {q:?}", seeded.q);
        differs += usize::from((swept.q - q).amax() > 1e-3);
    }
    assert!(
        differs >= 15,
        "the sweep moved off the drawn joints on {differs} of 20"
    );
}
