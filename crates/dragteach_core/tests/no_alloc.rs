//! `Controller::tick` and the augmented IK solve allocate nothing: counted, per thread (the
//! tests run side by side), with a global allocator that tallies calls.
#![cfg(not(target_family = "wasm"))]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use dragteach_core::ik::{IkMethod, IkOptions};
use dragteach_core::{AdmittanceParams, Controller, JointVector, Robot, SimArm};

struct Counting;

thread_local! {
    // Const-initialised: reading it never allocates.
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

// SAFETY: forwards to the system allocator; only counts.
#[allow(
    unsafe_code,
    reason = "a global allocator is unsafe by nature; it only forwards and counts"
)]
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.with(|n| n.set(n.get() + 1));
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Three seconds of a drag that turns half-way, with a NaN sample at 1 s (its fault path
/// too); `check` sees every command.
fn drag(c: &mut Controller, arm: &mut SimArm, mut check: impl FnMut(&JointVector)) {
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
            let before = allocations();
            drag(&mut c, &mut arm, |_| {});
            let after = allocations();
            assert_eq!(
                after - before,
                0,
                "{method} optimize={optimize}: {} allocations",
                after - before
            );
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
    let before = allocations();
    for target in &targets {
        let s = robot.solve_ik(target, &options).expect("finite");
        assert!(s.converged);
    }
    assert_eq!(allocations() - before, 0, "allocations in solve_ik");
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
        let before = allocations();
        let mut inside = true;
        drag(&mut c, &mut arm, |q| inside &= robot.within_limits(q));
        assert!(inside, "{method}: a command outside the limits");
        assert_eq!(allocations() - before, 0, "{method}: allocations per tick");
    }
}
