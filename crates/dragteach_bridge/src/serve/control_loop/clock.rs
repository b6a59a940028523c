//! The loop's clock: sleep until shortly before the deadline, yield until it, and move the
//! deadline on by a period, skipping the ones already missed instead of bursting to catch up.

use std::time::{Duration, Instant};

use super::LoopTimer;

/// The deadlines of the ticks.
#[derive(Debug)]
pub(super) struct Clock {
    period: Duration,
    spin: Duration,
    deadline: Instant,
    last_wake: Option<Instant>,
}

/// One tick's start.
#[derive(Debug, Clone, Copy)]
pub(super) struct Wake {
    /// When the tick started.
    pub at: Instant,
    /// Seconds on the bridge's clock.
    pub t_s: f64,
    /// The time since the last tick (one period for the first), at most ten periods.
    pub dt_s: f64,
    /// How late after its deadline the tick started.
    pub lateness_ns: u64,
    /// How far the time since the last tick was from a period (none for the first).
    pub jitter_ns: Option<u64>,
}

impl Wake {
    /// The time the tick's work has taken so far.
    pub fn cost_ns(&self) -> u64 {
        self.at.elapsed().as_nanos() as u64
    }
}

impl Clock {
    /// The first deadline a period from now.
    pub fn new(period: Duration, spin: Duration) -> Self {
        Self {
            period,
            spin,
            deadline: Instant::now() + period,
            last_wake: None,
        }
    }

    /// Sleeps until `spin` before the deadline, then yields until it.
    pub fn wait(&mut self, clock_start: Instant) -> Wake {
        let now = Instant::now();
        if self.deadline > now + self.spin {
            std::thread::sleep(self.deadline - now - self.spin);
        }
        while Instant::now() < self.deadline {
            std::thread::yield_now();
        }
        let at = Instant::now();
        let period_s = self.period.as_secs_f64();
        let wake = Wake {
            at,
            t_s: at.duration_since(clock_start).as_secs_f64(),
            dt_s: self.last_wake.map_or(period_s, |l| {
                at.duration_since(l)
                    .as_secs_f64()
                    .clamp(0.0, 10.0 * period_s)
            }),
            lateness_ns: at.duration_since(self.deadline).as_nanos() as u64,
            jitter_ns: self.last_wake.map(|l| {
                let p = at.duration_since(l).as_nanos() as i128;
                (p - self.period.as_nanos() as i128).unsigned_abs() as u64
            }),
        };
        self.last_wake = Some(at);
        wake
    }

    /// The next deadline, a period on; the deadlines already missed are skipped (and
    /// counted in `timer`).
    pub fn advance(&mut self, wake: &Wake, timer: &mut LoopTimer) {
        let period = self.period;
        self.deadline += period;
        let now = Instant::now();
        if now > self.deadline + period {
            let behind = now.duration_since(self.deadline).as_nanos() / period.as_nanos();
            timer.missed_cycles += behind as u64;
            self.deadline += period * behind as u32;
        }
        // A tick that started more than half a period late moves the schedule: the next one
        // is a period after it, so no two ticks (and the arm's SYNCs) come closer together
        // than half a period.
        if self.deadline < wake.at + period / 2 {
            self.deadline = wake.at + period;
            timer.missed_cycles += 1;
        }
    }
}
