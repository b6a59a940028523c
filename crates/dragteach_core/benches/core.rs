//! Criterion benchmarks of the core: FK, Jacobian, each full IK method over random reachable
//! targets, and `Controller::tick` in the closed loop.
//!
//! `cargo bench -p dragteach_core` (the same figures, with success rates, come from
//! `dragteach bench`).

use std::hint::black_box;

use criterion::{Criterion, criterion_main};
use dragteach_core::ik::{IkMethod, IkOptions};
use dragteach_core::{AdmittanceParams, Controller, JointVector, Robot, SimArm, Vec3};

fn targets(robot: &Robot, n: usize) -> Vec<Vec3> {
    let mut state = 42u64;
    let mut next = move || {
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..n)
        .map(|_| {
            let mut q = JointVector::zeros();
            for i in 0..robot.dof() {
                q[i] = robot.min()[i] + (robot.max()[i] - robot.min()[i]) * next();
            }
            robot.fk(&q)
        })
        .collect()
}

fn kinematics(c: &mut Criterion) {
    let robot = Robot::paper_arm();
    let q = robot.home();
    c.bench_function("fk", |b| b.iter(|| robot.fk(black_box(&q))));
    c.bench_function("jacobian", |b| b.iter(|| robot.jacobian(black_box(&q))));
}

fn inverse_kinematics(c: &mut Criterion) {
    let robot = Robot::paper_arm();
    let targets = targets(&robot, 256);
    let mut group = c.benchmark_group("ik");
    for method in IkMethod::ALL {
        let options = IkOptions::new(method);
        let mut k = 0;
        group.bench_function(method.name(), |b| {
            b.iter(|| {
                k = (k + 1) % targets.len();
                robot.solve_ik(black_box(&targets[k]), &options)
            })
        });
    }
    group.finish();
}

fn controller_tick(c: &mut Criterion) {
    let robot = Robot::paper_arm();
    let mut controller =
        Controller::new(robot.clone(), AdmittanceParams::default()).expect("valid");
    let mut arm = SimArm::new(&robot, robot.home());
    let mut k = 0u64;
    c.bench_function("controller_tick", |b| {
        b.iter(|| {
            k += 1;
            let t = k as f64 * 1e-3;
            let f = if (k / 2000).is_multiple_of(2) {
                [12.0, 4.0, 0.0]
            } else {
                [-12.0, -4.0, 0.0]
            };
            let _ = controller.set_force(f, t);
            let q = controller.tick(t, black_box(arm.q())).q_command;
            arm.step(&q, 1e-3);
        })
    });
}

// The macro defines an undocumented function.
#[allow(missing_docs)]
mod group {
    criterion::criterion_group!(
        benches,
        super::kinematics,
        super::inverse_kinematics,
        super::controller_tick
    );
}
use group::benches;
criterion_main!(benches);
