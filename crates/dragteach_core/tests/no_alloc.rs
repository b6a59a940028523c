//! `Controller::tick` allocates nothing: counted with a global allocator that tallies calls.
#![cfg(not(target_family = "wasm"))]

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use dragteach_core::ik::IkMethod;
use dragteach_core::{AdmittanceParams, Controller, Robot, SimArm};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator; only counts.
#[allow(
    unsafe_code,
    reason = "a global allocator is unsafe by nature; it only forwards and counts"
)]
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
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
            let before = ALLOCATIONS.load(Ordering::Relaxed);
            for k in 0..3000 {
                let t = k as f64 * 1e-3;
                let f = if k < 1500 {
                    [15.0, 5.0, -5.0]
                } else {
                    [-5.0, -15.0, 10.0]
                };
                let _ = c.set_force(f, t);
                let q = c.tick(t, arm.q()).q_command;
                arm.step(&q, 1e-3);
                if k == 1000 {
                    // NaN samples and e-stop paths too.
                    let _ = c.set_force([f64::NAN; 3], t);
                }
            }
            let after = ALLOCATIONS.load(Ordering::Relaxed);
            assert_eq!(
                after - before,
                0,
                "{method} optimize={optimize}: {} allocations",
                after - before
            );
        }
    }
}
