//! Timing statistics of the control loop: fixed-size histograms, allocated once, recorded
//! without allocation.

use dragteach_protocol::LoopStats;

/// A histogram of durations with fixed-width buckets and an overflow count.
#[derive(Debug, Clone)]
pub struct Histogram {
    bucket_ns: u64,
    counts: Box<[u32]>,
    overflow: u32,
    n: u64,
    max_ns: u64,
}

impl Histogram {
    /// `buckets` buckets of `bucket_ns` each; longer durations count as overflow (their
    /// maximum is still exact).
    pub fn new(bucket_ns: u64, buckets: usize) -> Self {
        Self {
            bucket_ns: bucket_ns.max(1),
            counts: vec![0; buckets.max(1)].into_boxed_slice(),
            overflow: 0,
            n: 0,
            max_ns: 0,
        }
    }

    /// Records one duration.
    pub fn record(&mut self, ns: u64) {
        let i = (ns / self.bucket_ns) as usize;
        match self.counts.get_mut(i) {
            Some(c) => *c = c.saturating_add(1),
            None => self.overflow = self.overflow.saturating_add(1),
        }
        self.n += 1;
        self.max_ns = self.max_ns.max(ns);
    }

    /// The `q` quantile (0..=1) in microseconds, as the upper edge of its bucket (the exact
    /// maximum when it falls in the overflow).
    pub fn quantile_us(&self, q: f64) -> f64 {
        if self.n == 0 {
            return 0.0;
        }
        let rank = ((q.clamp(0.0, 1.0) * self.n as f64).ceil() as u64).max(1);
        let mut seen = 0u64;
        for (i, &c) in self.counts.iter().enumerate() {
            seen += u64::from(c);
            if seen >= rank {
                let edge_ns = (i as u64 + 1) * self.bucket_ns;
                return edge_ns.min(self.max_ns) as f64 / 1000.0;
            }
        }
        self.max_ns as f64 / 1000.0
    }

    /// The largest duration recorded, microseconds.
    pub fn max_us(&self) -> f64 {
        self.max_ns as f64 / 1000.0
    }

    /// Forgets everything (no allocation).
    pub fn clear(&mut self) {
        self.counts.fill(0);
        self.overflow = 0;
        self.n = 0;
        self.max_ns = 0;
    }
}

/// Period jitter and tick cost, over a rolling window and since start.
#[derive(Debug, Clone)]
pub struct LoopTimer {
    jitter_window: Histogram,
    jitter_total: Histogram,
    cost_window: Histogram,
    cost_total: Histogram,
    /// Deadlines skipped.
    pub missed_cycles: u64,
    /// Ticks that started more than 2 ms late.
    pub overruns_2ms: u64,
    /// Largest lateness of a tick's start after its deadline, ns.
    pub max_lateness_ns: u64,
    /// Ticks.
    pub cycles: u64,
    published: LoopStats,
}

impl Default for LoopTimer {
    fn default() -> Self {
        Self::new()
    }
}

impl LoopTimer {
    /// Jitter in 1 µs buckets up to 5 ms, cost in 0.1 µs buckets up to 1 ms.
    pub fn new() -> Self {
        Self {
            jitter_window: Histogram::new(1_000, 5_000),
            jitter_total: Histogram::new(1_000, 5_000),
            cost_window: Histogram::new(100, 10_000),
            cost_total: Histogram::new(100, 10_000),
            missed_cycles: 0,
            overruns_2ms: 0,
            max_lateness_ns: 0,
            cycles: 0,
            published: LoopStats::default(),
        }
    }

    /// Records one tick: how far its period was from nominal, how late it started, and what
    /// its work cost.
    pub fn record(&mut self, jitter_ns: Option<u64>, lateness_ns: u64, cost_ns: u64) {
        self.cycles += 1;
        if let Some(j) = jitter_ns {
            self.jitter_window.record(j);
            self.jitter_total.record(j);
        }
        self.cost_window.record(cost_ns);
        self.cost_total.record(cost_ns);
        self.max_lateness_ns = self.max_lateness_ns.max(lateness_ns);
        if lateness_ns > 2_000_000 {
            self.overruns_2ms += 1;
        }
    }

    /// Closes the window: computes the published figures and starts a new window.
    pub fn roll(&mut self) {
        self.published = LoopStats {
            cycles: self.cycles,
            jitter_p50_us: self.jitter_window.quantile_us(0.5),
            jitter_p99_us: self.jitter_window.quantile_us(0.99),
            jitter_max_us: self.jitter_window.max_us(),
            jitter_max_total_us: self.jitter_total.max_us(),
            missed_cycles: self.missed_cycles,
            overruns_2ms: self.overruns_2ms,
            tick_cost_p50_us: self.cost_window.quantile_us(0.5),
            tick_cost_p99_us: self.cost_window.quantile_us(0.99),
            tick_cost_max_us: self.cost_window.max_us(),
        };
        self.jitter_window.clear();
        self.cost_window.clear();
    }

    /// The figures of the last closed window (cycle and miss counts up to date).
    pub fn published(&self) -> LoopStats {
        LoopStats {
            cycles: self.cycles,
            missed_cycles: self.missed_cycles,
            overruns_2ms: self.overruns_2ms,
            ..self.published
        }
    }

    /// The figures since start.
    pub fn total(&self) -> LoopStats {
        LoopStats {
            cycles: self.cycles,
            jitter_p50_us: self.jitter_total.quantile_us(0.5),
            jitter_p99_us: self.jitter_total.quantile_us(0.99),
            jitter_max_us: self.jitter_total.max_us(),
            jitter_max_total_us: self.jitter_total.max_us(),
            missed_cycles: self.missed_cycles,
            overruns_2ms: self.overruns_2ms,
            tick_cost_p50_us: self.cost_total.quantile_us(0.5),
            tick_cost_p99_us: self.cost_total.quantile_us(0.99),
            tick_cost_max_us: self.cost_total.max_us(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_of_a_known_spread() {
        let mut h = Histogram::new(1_000, 100);
        for us in 1..=100u64 {
            h.record(us * 1_000 - 500);
        }
        assert!(
            (h.quantile_us(0.5) - 50.0).abs() <= 1.0,
            "{}",
            h.quantile_us(0.5)
        );
        assert!((h.quantile_us(0.99) - 99.0).abs() <= 1.0);
        h.record(7_000_000);
        assert_eq!(h.max_us(), 7_000.0);
        assert_eq!(h.quantile_us(1.0), 7_000.0);
        h.clear();
        assert_eq!(h.quantile_us(0.5), 0.0);
    }

    #[test]
    fn overruns_are_counted() {
        let mut t = LoopTimer::new();
        t.record(Some(10_000), 5_000, 3_000);
        t.record(Some(2_500_000), 2_500_000, 3_000);
        t.roll();
        let s = t.published();
        assert_eq!(s.cycles, 2);
        assert_eq!(s.overruns_2ms, 1);
        assert!(s.jitter_max_us >= 2_500.0);
        assert!((s.tick_cost_p50_us - 3.0).abs() < 0.2);
    }
}
