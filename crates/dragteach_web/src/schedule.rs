//! How many control ticks (of the controller's period, 1 ms by default) an animation frame
//! runs: as many as the wall time elapsed since the last frame requires, capped so a tab that
//! slept (background, debugger) does not run thousands at once. Time beyond the cap is
//! dropped, not owed: the simulation then runs slower than the wall clock instead of catching
//! up in a burst.

/// Turns elapsed wall time into a whole number of fixed ticks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickSchedule {
    period_s: f64,
    max_ticks_per_frame: u32,
    owed_s: f64,
    dropped_s: f64,
}

impl TickSchedule {
    /// A schedule of `period_s` ticks, at most `max_ticks_per_frame` per frame. A period that
    /// is not a positive finite number is taken as 1 ms; a cap of zero as one.
    pub fn new(period_s: f64, max_ticks_per_frame: u32) -> Self {
        let period_s = if period_s.is_finite() && period_s > 0.0 {
            period_s
        } else {
            1e-3
        };
        Self {
            period_s,
            max_ticks_per_frame: max_ticks_per_frame.max(1),
            owed_s: 0.0,
            dropped_s: 0.0,
        }
    }

    /// The tick period, seconds.
    pub fn period_s(&self) -> f64 {
        self.period_s
    }

    /// The cap on ticks per frame.
    pub fn max_ticks_per_frame(&self) -> u32 {
        self.max_ticks_per_frame
    }

    /// Ticks at `period_s` from now on, at most `max_ticks_per_frame` a frame (as
    /// [`TickSchedule::new`] takes them). The wall time owed so far is kept: the next frame
    /// runs it at the new period.
    pub fn set_period(&mut self, period_s: f64, max_ticks_per_frame: u32) {
        let fresh = Self::new(period_s, max_ticks_per_frame);
        self.period_s = fresh.period_s;
        self.max_ticks_per_frame = fresh.max_ticks_per_frame;
    }

    /// Wall time dropped so far because frames came too late, seconds.
    pub fn dropped_s(&self) -> f64 {
        self.dropped_s
    }

    /// Adds `elapsed_s` of wall time and returns how many ticks to run now. Negative or
    /// non-finite elapsed times count as zero; the fraction of a tick left over is kept for
    /// the next frame.
    pub fn advance(&mut self, elapsed_s: f64) -> u32 {
        if elapsed_s.is_finite() && elapsed_s > 0.0 {
            self.owed_s += elapsed_s;
        }
        // A little slack so 16.667 ms frames give 16 or 17 ticks, never a lost tick to
        // rounding.
        let due = ((self.owed_s + 1e-9) / self.period_s).floor();
        let cap = f64::from(self.max_ticks_per_frame);
        let run = due.min(cap);
        self.owed_s -= run * self.period_s;
        if due > cap {
            self.dropped_s += self.owed_s;
            self.owed_s = 0.0;
        }
        self.owed_s = self.owed_s.max(0.0);
        // `run` is a whole number in 0..=cap, which fits a u32.
        run as u32
    }
}

#[cfg(test)]
mod tests {
    #[cfg(target_family = "wasm")]
    use wasm_bindgen_test::wasm_bindgen_test as test;

    use super::*;

    #[test]
    fn sixty_frames_a_second_run_a_thousand_ticks_a_second() {
        let mut s = TickSchedule::new(1e-3, 100);
        let total: u32 = (0..60).map(|_| s.advance(1.0 / 60.0)).sum();
        assert!((999..=1000).contains(&total), "{total}");
        // Each frame ran 16 or 17.
        let mut s = TickSchedule::new(1e-3, 100);
        for _ in 0..120 {
            let n = s.advance(1.0 / 60.0);
            assert!((16..=17).contains(&n), "{n}");
        }
        assert_eq!(s.dropped_s(), 0.0);
    }

    #[test]
    fn a_long_pause_runs_at_most_the_cap_and_owes_nothing_after() {
        let mut s = TickSchedule::new(1e-3, 100);
        assert_eq!(s.advance(5.0), 100);
        assert!((s.dropped_s() - 4.9).abs() < 1e-9, "{}", s.dropped_s());
        // The next normal frame is a normal frame.
        assert!((16..=17).contains(&s.advance(1.0 / 60.0)));
    }

    #[test]
    fn bad_elapsed_times_run_nothing() {
        let mut s = TickSchedule::new(1e-3, 100);
        assert_eq!(s.advance(f64::NAN), 0);
        assert_eq!(s.advance(-1.0), 0);
        assert_eq!(s.advance(f64::INFINITY), 0);
        assert_eq!(s.advance(0.0005), 0);
        assert_eq!(s.advance(0.0005), 1, "fractions add up");
    }

    #[test]
    fn a_new_period_changes_the_ticks_per_wall_second_and_keeps_what_was_owed() {
        let mut s = TickSchedule::new(1e-3, 100);
        assert_eq!(s.advance(0.0105), 10, "half a tick owed");
        s.set_period(5e-3, 20);
        assert_eq!(s.period_s(), 5e-3);
        assert_eq!(s.max_ticks_per_frame(), 20);
        // 0.5 ms owed + 9.5 ms: two 5 ms ticks.
        assert_eq!(s.advance(0.0095), 2);
        let total: u32 = (0..60).map(|_| s.advance(1.0 / 60.0)).sum();
        assert!(
            (199..=200).contains(&total),
            "{total} ticks in a second at 5 ms"
        );
        s.set_period(f64::NAN, 0);
        assert_eq!((s.period_s(), s.max_ticks_per_frame()), (1e-3, 1));
    }

    #[test]
    fn a_bad_period_falls_back_to_a_millisecond() {
        let s = TickSchedule::new(0.0, 0);
        assert_eq!(s.period_s(), 1e-3);
        assert_eq!(s.max_ticks_per_frame(), 1);
    }
}
