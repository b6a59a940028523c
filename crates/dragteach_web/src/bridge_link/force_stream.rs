//! The virtual force this page streams while it controls: sent when it changes and
//! refreshed at least every [`FORCE_REFRESH_MS`] (the bridge's deadman, and a replay's,
//! holds only while the controller keeps it alive), and its latency, from a new force to the
//! first `state` that carries it.

use dragteach_protocol::MAX_VIRTUAL_FORCE_N;

/// The virtual force is resent at least this often even when it has not changed,
/// milliseconds: well inside the bridge's deadman (0.25 s by default).
pub const FORCE_REFRESH_MS: f64 = 50.0;

/// The force last sent, when, and the probe of the latency.
#[derive(Debug, Clone, Default)]
pub struct ForceStream {
    last_force: [f64; 3],
    last_force_ms: Option<f64>,
    probe: Option<([f64; 3], f64)>,
    latency_ms: Option<f64>,
}

impl ForceStream {
    /// The force to send at `now_ms` for a pull of `force_n`, if one is due: finite and
    /// within the bridge's range (a bad value pulls nothing), when it changed or the last
    /// one is due for refreshing.
    pub fn due(&mut self, now_ms: f64, force_n: [f64; 3]) -> Option<[f64; 3]> {
        let force_n = if force_n.iter().all(|v| v.is_finite()) {
            force_n.map(|v| v.clamp(-MAX_VIRTUAL_FORCE_N, MAX_VIRTUAL_FORCE_N))
        } else {
            [0.0; 3]
        };
        let changed = force_n != self.last_force;
        let stale = self
            .last_force_ms
            .is_none_or(|t| now_ms - t >= FORCE_REFRESH_MS);
        if !(changed || stale) {
            return None;
        }
        if changed && self.probe.is_none() {
            self.probe = Some((force_n, now_ms));
        }
        self.last_force = force_n;
        self.last_force_ms = Some(now_ms);
        Some(force_n)
    }

    /// A `state` at `now_ms` carried `virtual_force_n`: the probe's latency when it is the
    /// force probed.
    pub fn seen(&mut self, virtual_force_n: [f64; 3], now_ms: f64) {
        if let Some((force, sent_ms)) = self.probe
            && virtual_force_n == force
        {
            self.latency_ms = Some(now_ms - sent_ms);
            self.probe = None;
        }
    }

    /// From sending a new force to the first `state` that carried it, milliseconds.
    pub fn latency_ms(&self) -> Option<f64> {
        self.latency_ms
    }
}
