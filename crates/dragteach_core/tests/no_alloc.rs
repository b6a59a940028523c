//! `Controller::tick` and the augmented IK solve allocate nothing: counted, per thread (the
//! tests run side by side), by allocation-counter's global allocator.
#![cfg(not(target_family = "wasm"))]

use dragteach_core::ik::{IkMethod, IkOptions};
use dragteach_core::{AdmittanceParams, Controller, JointVector, Robot, SimArm};

/// Three seconds of a drag that turns half-way, with a NaN sample at 1 s (its fault path
/// too); `check` sees every command. Returns the allocations it made.
fn drag(c: &mut Controller, arm: &mut SimArm, mut check: impl FnMut(&JointVector)) -> u64 {
    allocation_counter::measure(|| {
        for k in 0..3000 {
            let t = k as f64 * 1e-3;
            let f = if k < 1500 {
                [15.0, 5.0, -5.0]
            } else {
                [-5.0, -15.0, 10.0]
            };
            let _ = c.set_force(f, t);
            let q = c.tick(t, arm.q()).q_command;
            check(&q);
            arm.step(&q, 1e-3);
            if k == 1000 {
                // NaN samples and e-stop paths too.
                let _ = c.set_force([f64::NAN; 3], t);
            }
        }
    })
    .count_total
}

#[test]
fn tick_allocates_nothing_for_any_method() {
    let robot = Robot::paper_arm();
    for method in IkMethod::ALL {
        for optimize in [true, false] {
            let params = AdmittanceParams {
                ik_method: method,
                optimize,
                ..Default::default()
            };
            let mut c = Controller::new(robot.clone(), params).expect("valid");
            let mut arm = SimArm::new(&robot, robot.home());
            let n = drag(&mut c, &mut arm, |_| {});
            assert_eq!(n, 0, "{method} optimize={optimize}: {n} allocations");
        }
    }
}

#[test]
fn augmented_solve_allocates_nothing() {
    let robot = Robot::paper_arm();
    let options = IkOptions::new(IkMethod::Augmented);
    let targets: Vec<_> = (0..2000)
        .map(|k| {
            let mut q = JointVector::zeros();
            for i in 0..robot.dof() {
                // A low-discrepancy walk over the joint box.
                let r = (k as f64 * [0.618_034, 0.414_214, 0.732_051, 0.236_068][i]).fract();
                q[i] = robot.min()[i] + (robot.max()[i] - robot.min()[i]) * r;
            }
            robot.fk(&q)
        })
        .collect();
    let n = allocation_counter::measure(|| {
        for target in &targets {
            let s = robot.solve_ik(target, &options).expect("finite");
            assert!(s.converged);
        }
    })
    .count_total;
    assert_eq!(n, 0, "allocations in solve_ik");
}

#[test]
fn tick_allocates_nothing_for_the_seven_joint_arm() {
    let text = dragteach_core::robot::SHIPPED_ROBOTS
        .iter()
        .find(|(file, _)| *file == "panda.urdf")
        .map(|(_, text)| *text)
        .expect("shipped");
    let robot = Robot::from_urdf(text, None, None).expect("valid");
    for method in [IkMethod::Augmented, IkMethod::Projection, IkMethod::Dls] {
        let params = AdmittanceParams {
            ik_method: method,
            ..Default::default()
        };
        let mut c = Controller::new(robot.clone(), params).expect("valid");
        let mut arm = SimArm::new(&robot, robot.home());
        let mut inside = true;
        let n = drag(&mut c, &mut arm, |q| inside &= robot.within_limits(q));
        assert!(inside, "{method}: a command outside the limits");
        assert_eq!(n, 0, "{method}: {n} allocations per tick");
    }
}

#[test]
fn tick_allocates_nothing_in_the_full_pose_task() {
    use dragteach_core::{GuidingMode, TaskSpace};
    for name in ["panda.urdf", "ur5e.urdf"] {
        let text = dragteach_core::robot::SHIPPED_ROBOTS
            .iter()
            .find(|(file, _)| *file == name)
            .map(|(_, text)| *text)
            .expect("shipped");
        let robot = Robot::from_urdf(text, None, None).expect("valid");
        for (method, guiding) in [
            (IkMethod::Augmented, GuidingMode::Free),
            (IkMethod::Projection, GuidingMode::Plane),
            (IkMethod::Dls, GuidingMode::Rotation),
        ] {
            let params = AdmittanceParams {
                ik_method: method,
                task: TaskSpace::Pose,
                guiding,
                ..Default::default()
            };
            let mut c = Controller::new(robot.clone(), params).expect("valid");
            let mut arm = SimArm::new(&robot, robot.home());
            let mut inside = true;
            let n = allocation_counter::measure(|| {
                for k in 0..3000 {
                    let t = k as f64 * 1e-3;
                    let (f, tq) = if k < 1500 {
                        ([15.0, 5.0, -5.0], [1.0, -2.0, 3.0])
                    } else {
                        ([-5.0, -15.0, 10.0], [-3.0, 1.0, 0.5])
                    };
                    let _ = c.set_wrench(f, tq, t);
                    let q = c.tick(t, arm.q()).q_command;
                    inside &= robot.within_limits(&q);
                    arm.step(&q, 1e-3);
                    if k == 1000 {
                        let _ = c.set_wrench([0.0; 3], [f64::NAN; 3], t);
                    }
                }
            })
            .count_total;
            assert!(inside, "{name} {method}: a command outside the limits");
            assert_eq!(n, 0, "{name} {method}: {n} allocations");
        }
    }
}
