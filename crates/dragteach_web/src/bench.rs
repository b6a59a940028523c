//! The controller's cost per tick, measured the same way natively and in the browser: the
//! session is dragged by a steady spring (so the IK works every tick) and batches of ticks
//! are timed with a clock the caller supplies (`std::time::Instant` natively,
//! `performance.now()` in the browser). And the time to check and time a program of many
//! waypoints, the same program as `dragteach_teach`'s example `program_figures`.

use dragteach_core::{AdmittanceParams, Robot, SafetyConfig};
use dragteach_teach::{CheckContext, ProgramReport};
use glam::Vec3;

use crate::session::{Session, SessionError};

/// Ticks per timed batch: enough that a coarse browser clock (0.1 ms steps) still resolves
/// a batch to a few percent.
pub const BATCH_TICKS: u32 = 2000;

/// The median over batches of the mean time per tick, in microseconds, for about `n` ticks
/// (at least one batch). `now_ms` returns a monotonic time in milliseconds.
pub fn controller_tick_median_us(
    n: u32,
    mut now_ms: impl FnMut() -> f64,
) -> Result<f64, SessionError> {
    let mut s = Session::new(Robot::paper_arm(), AdmittanceParams::default())?;
    let ee = s.ee_m();
    let eye = ee + Vec3::new(0.0, -2.0, 0.0);
    let view = (ee - eye).normalize_or_zero();
    s.grab_start(eye, view, view);
    // The hand 10 cm to the side and a little up: a steady pull the arm follows.
    let hand = ee + Vec3::new(0.1, 0.0, 0.03);
    s.grab_move(eye, (hand - eye).normalize_or_zero());
    let batches = (n / BATCH_TICKS).max(1);
    let mut per_tick_us: Vec<f64> = (0..batches)
        .map(|_| {
            let t0 = now_ms();
            s.run_ticks(BATCH_TICKS);
            (now_ms() - t0) * 1000.0 / f64::from(BATCH_TICKS)
        })
        .collect();
    per_tick_us.sort_by(f64::total_cmp);
    Ok(per_tick_us[per_tick_us.len() / 2])
}

/// The median of `repeats` checks and timings of [`many_waypoints`](dragteach_teach::program::many_waypoints)`(n)` on the paper arm
/// under the default parameters and safety configuration, in milliseconds (`now_ms` as for
/// [`controller_tick_median_us`]); the check's report if it refuses the program.
pub fn plan_median_ms(
    n: usize,
    repeats: u32,
    mut now_ms: impl FnMut() -> f64,
) -> Result<f64, ProgramReport> {
    let robot = Robot::paper_arm();
    let params = AdmittanceParams::default();
    let safety = SafetyConfig::default();
    let cx = CheckContext {
        robot: &robot,
        params: &params,
        safety: &safety,
    };
    let program = dragteach_teach::program::many_waypoints(&robot, n);
    let mut ms = Vec::new();
    for _ in 0..repeats.max(1) {
        let t0 = now_ms();
        dragteach_teach::plan(&program, &cx)?;
        ms.push(now_ms() - t0);
    }
    ms.sort_by(f64::total_cmp);
    Ok(ms[ms.len() / 2])
}

#[cfg(all(test, not(target_family = "wasm")))]
mod tests {
    use super::*;

    #[test]
    fn the_benchmark_reports_a_plausible_time_per_tick() {
        let start = std::time::Instant::now();
        let us = controller_tick_median_us(20_000, || start.elapsed().as_secs_f64() * 1000.0)
            .expect("default parameters");
        // Printed for the figures: `cargo test -p dragteach_web --release bench -- --nocapture`.
        println!("native controller_tick median_us {us:.3}");
        assert!(us > 0.0 && us < 1000.0, "{us}");
    }

    #[test]
    fn the_hundred_waypoint_program_passes_its_check_and_is_timed() {
        let start = std::time::Instant::now();
        let ms = plan_median_ms(100, 3, || start.elapsed().as_secs_f64() * 1000.0)
            .expect("the program passes its check");
        // Printed for the figures: `cargo test -p dragteach_web --release bench -- --nocapture`.
        println!("native plan 100 waypoints median_ms {ms:.3}");
        assert!(ms > 0.0, "{ms}");
    }
}
