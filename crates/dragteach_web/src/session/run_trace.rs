//! What a program's run did, against the program's clock: the hand force on the arm, the
//! tool's speed and W, for the timeline under the program beside what was planned.

use serde::Serialize;

/// At most this many points are kept of a run (older ones are thinned to every other).
pub const MAX_TRACE_POINTS: usize = 2048;

/// One instant of a run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[cfg_attr(target_family = "wasm", derive(tsify::Tsify))]
pub struct TracePoint {
    /// Time on the program's clock, s.
    pub t_s: f64,
    /// The hand force on the arm (the force the controller was given), N.
    pub force_n: f64,
    /// The tool's commanded speed, m/s.
    pub speed_m_per_s: f64,
    /// W(q).
    pub w: f64,
}

/// A run's trace as the page's script reads it.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[cfg_attr(target_family = "wasm", derive(tsify::Tsify))]
pub struct ProgramTrace {
    /// The points, in time order.
    pub points: Vec<TracePoint>,
}

/// The trace of the last run (kept after it ends, until the next starts).
#[derive(Debug, Clone, Default)]
pub struct RunTrace {
    points: Vec<TracePoint>,
    /// Points closer in time than this to the last are not kept, s (doubled at each
    /// thinning).
    spacing_s: f64,
    /// The arm's clock and tool point at the last sample, for the speed.
    last_seen: Option<(f64, [f64; 3])>,
    /// Whether the run was in progress at the last sample.
    running: bool,
}

impl RunTrace {
    /// Samples the arm shown at `clock_s` on its clock, the tool at `position_m`: the tool's
    /// speed is the distance from the last sample over the time between. `run_time_s` is
    /// the last run's clock (in progress when `running`). A point is kept while the run is
    /// in progress, and at the sample where it ended (what stopped it, a push, shows there:
    /// that point replaces the one before when the clock did not move on between).
    pub fn sample(
        &mut self,
        clock_s: f64,
        position_m: [f64; 3],
        run_time_s: Option<f64>,
        running: bool,
        force_n: f64,
        w: f64,
    ) {
        let speed_m_per_s = match self.last_seen {
            Some((t, p)) if clock_s > t => {
                let d: f64 = (0..3).map(|k| (position_m[k] - p[k]).powi(2)).sum();
                d.sqrt() / (clock_s - t)
            }
            _ => 0.0,
        };
        self.last_seen = Some((clock_s, position_m));
        let was_running = std::mem::replace(&mut self.running, running);
        let Some(t_s) = run_time_s else { return };
        if !(running || was_running) {
            return;
        }
        let point = TracePoint {
            t_s,
            force_n,
            speed_m_per_s,
            w,
        };
        if !running
            && let Some(last) = self.points.last_mut()
            && last.t_s == t_s
        {
            *last = point;
            return;
        }
        self.offer(point);
    }

    /// Keeps one instant of a run in progress. A time before the last starts a new trace
    /// (a new run starts its clock at zero); one that did not move on is not kept.
    pub fn offer(&mut self, point: TracePoint) {
        if !(point.t_s.is_finite() && point.force_n.is_finite()) {
            return;
        }
        match self.points.last() {
            Some(last) if point.t_s < last.t_s => {
                self.points.clear();
                self.spacing_s = 0.0;
            }
            // Not on: paused, or closer than the spacing kept.
            Some(last) if point.t_s - last.t_s <= self.spacing_s => return,
            _ => {}
        }
        if self.points.len() >= MAX_TRACE_POINTS {
            let mut keep = false;
            self.points.retain(|_| {
                keep = !keep;
                keep
            });
            let span = self.points.last().map_or(0.0, |p| p.t_s);
            self.spacing_s = span / self.points.len().max(1) as f64;
        }
        self.points.push(point);
    }

    /// The points, in time order.
    pub fn points(&self) -> &[TracePoint] {
        &self.points
    }
}

#[cfg(test)]
mod tests {
    #[cfg(target_family = "wasm")]
    use wasm_bindgen_test::wasm_bindgen_test as test;

    use super::*;

    fn at(t_s: f64) -> TracePoint {
        TracePoint {
            t_s,
            force_n: t_s.sin().abs(),
            speed_m_per_s: 0.1,
            w: 2.0,
        }
    }

    #[test]
    fn a_run_is_kept_in_time_order_bounded_and_a_new_run_starts_a_new_trace() {
        let mut trace = RunTrace::default();
        // The approach holds the clock at zero: one point for it.
        for _ in 0..10 {
            trace.offer(at(0.0));
        }
        assert_eq!(trace.points().len(), 1);
        for k in 1..=20_000 {
            trace.offer(at(k as f64 * 1e-3));
        }
        let points = trace.points();
        assert!(points.len() <= MAX_TRACE_POINTS && points.len() > MAX_TRACE_POINTS / 4);
        assert!(points.windows(2).all(|w| w[0].t_s < w[1].t_s));
        assert_eq!(points[0].t_s, 0.0);
        assert!(
            points.last().is_some_and(|p| p.t_s > 19.9),
            "the end is kept"
        );
        // Evenly enough: no gap is more than four times the mean.
        let mean = 20.0 / points.len() as f64;
        assert!(points.windows(2).all(|w| w[1].t_s - w[0].t_s < 4.0 * mean));
        // A pause keeps the clock: nothing new.
        let len = points.len();
        trace.offer(at(20.0));
        assert_eq!(trace.points().len(), len);
        // The next run.
        trace.offer(at(0.0));
        assert_eq!(trace.points(), &[at(0.0)]);
        trace.offer(TracePoint {
            force_n: f64::NAN,
            ..at(0.5)
        });
        assert_eq!(trace.points().len(), 1, "a NaN is not kept");
    }
}
