//! The time of one `Controller::tick` in the closed loop with the simulated arm, under a drag
//! that changes direction every 2 s (the same drag as `dragteach bench`): median, p99 and
//! max over the run, microseconds. The paper's arm, or another shipped robot by its file name
//! (`ur5e.urdf`, `panda.urdf`, ...; see `dragteach_core::robot::SHIPPED_ROBOTS`).
//!
//! `cargo run --release -p dragteach_core --example tick_cost [ticks] [robot]`

use std::hint::black_box;
use std::time::Instant;

use dragteach_core::{AdmittanceParams, Controller, Robot, SimArm};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let ticks: usize = std::env::args()
        .nth(1)
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(200_000);
    let robot = match std::env::args().nth(2) {
        None => Robot::paper_arm(),
        Some(file) => {
            let (_, text) = dragteach_core::robot::SHIPPED_ROBOTS
                .iter()
                .find(|(name, _)| *name == file)
                .ok_or_else(|| format!("{file} is not a shipped robot"))?;
            if file.ends_with(".json") {
                Robot::from_json(text)?
            } else {
                Robot::from_urdf(text, None, None)?
            }
        }
    };
    let mut c = Controller::new(robot.clone(), AdmittanceParams::default())?;
    let mut arm = SimArm::new(&robot, robot.home());
    let mut times = Vec::with_capacity(ticks);
    for k in 0..ticks {
        let t = k as f64 * 1e-3;
        let f = match (k / 2000) % 4 {
            0 => [12.0, 0.0, 0.0],
            1 => [0.0, 12.0, 4.0],
            2 => [-12.0, 0.0, 0.0],
            _ => [0.0, -12.0, -4.0],
        };
        c.set_force(f, t)?;
        let start = Instant::now();
        let q = black_box(c.tick(t, black_box(arm.q()))).q_command;
        times.push(start.elapsed().as_secs_f64() * 1e6);
        arm.step(&q, 1e-3);
    }
    times.sort_by(f64::total_cmp);
    let at = |p: f64| times[((times.len() - 1) as f64 * p) as usize];
    println!(
        "{{\"ticks\":{ticks},\"median_us\":{:.3},\"p99_us\":{:.3},\"max_us\":{:.3}}}",
        at(0.5),
        at(0.99),
        at(1.0)
    );
    Ok(())
}
