//! A program run's tick (`ProgramRun::advance`, what the 1 kHz loop calls) and its commands
//! (pause, resume, step, the override) allocate nothing, through pauses, steps and blends:
//! counted per thread with a global allocator that tallies calls.
#![cfg(not(target_family = "wasm"))]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use dragteach_core::{AdmittanceParams, Controller, JointVector, Robot, SafetyConfig, SimArm};
use dragteach_teach::{CheckContext, Motion, Program, ProgramRun, RunPhase, Waypoint, plan};

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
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

#[test]
fn a_runs_tick_allocates_nothing() {
    let robot = Robot::paper_arm();
    let mut program = Program::new("blended".into());
    for (k, v) in [
        [0.1, 0.75, -0.55, -1.1],
        [0.6, 0.6, -0.8, -0.8],
        [0.9, 0.75, -1.0, -0.5],
    ]
    .into_iter()
    .enumerate()
    {
        let mut q = JointVector::zeros();
        q.as_mut_slice()[..4].copy_from_slice(&v);
        let mut w = Waypoint::taught(&robot, &q, String::new());
        w.motion = if k == 2 { Motion::Line } else { Motion::Joint };
        w.blend_radius_m = 0.02;
        program.waypoints.push(w);
    }
    let params = AdmittanceParams::default();
    let safety = SafetyConfig::default();
    let cx = CheckContext {
        robot: &robot,
        params: &params,
        safety: &safety,
    };
    let plan = plan(&program, &cx).expect("clear");
    let mut c = Controller::new(robot.clone(), params.clone()).expect("valid");
    let mut arm = SimArm::new(&robot, robot.home());
    c.sync_to(arm.q());
    let mut run = ProgramRun::start(&plan, &robot, &c.output().q_command, 1.0).expect("runs");
    let mut counted = 0;
    for k in 0..30_000 {
        let t = k as f64 * 1e-3;
        let before = ALLOCATIONS.with(Cell::get);
        // The commands too: the bridge's loop carries them out between its ticks (a pause
        // while the clock still ramps up, at 20 ms, once worked out a new profile's storage).
        match k {
            20 => run.pause(),
            200 => run.resume(),
            3000 => run.pause(),
            5000 => run.step(),
            9000 => run.resume(),
            9500 => run.set_override(0.5).expect("in range"),
            10500 => run.set_override(1.0).expect("in range"),
            _ => {}
        }
        let sp = run.advance(1e-3, c.output());
        counted += ALLOCATIONS.with(Cell::get) - before;
        c.set_joint_setpoint(sp.as_ref());
        let _ = c.set_force([0.0; 3], t);
        let q = c.tick(t, arm.q()).q_command;
        arm.step(&q, 1e-3);
        if run.is_over() {
            break;
        }
    }
    assert_eq!(run.status().phase, RunPhase::Done);
    assert_eq!(counted, 0, "allocations in the run's ticks and commands");
}
