//! The controller's cost per tick, measured the same way natively and in the browser: the
//! session is dragged by a steady spring (so the IK works every tick) and batches of ticks
//! are timed with a clock the caller supplies (`std::time::Instant` natively,
//! `performance.now()` in the browser).

use dragteach_core::{AdmittanceParams, Robot};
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
}
