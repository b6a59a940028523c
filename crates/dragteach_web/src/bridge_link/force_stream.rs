//! The virtual force this page streams while it controls: sent when it changes and
//! refreshed at least every [`FORCE_REFRESH_MS`] (the bridge's deadman, and a replay's,
//! holds only while the controller keeps it alive), and its latency, from a new force to the
//! first `state` that carries it.

use dragteach_protocol::{MAX_VIRTUAL_FORCE_N, MAX_VIRTUAL_TORQUE_N_M};

/// The virtual force is resent at least this often even when it has not changed,
/// milliseconds: well inside the bridge's deadman (0.25 s by default). Shorter than the
/// page's pump (50 ms, looked at every 20 ms): a frame that comes between two pumps sends
/// it too, so that frames late by a slow draw leave gaps of one pump, not two.
pub const FORCE_REFRESH_MS: f64 = 30.0;

/// The force last sent, when, and the probe of the latency.
#[derive(Debug, Clone, Default)]
pub struct ForceStream {
    last_force: [f64; 3],
    last_torque: [f64; 3],
    last_force_ms: Option<f64>,
    probe: Option<([f64; 3], f64)>,
    latency_ms: Option<f64>,
}

impl ForceStream {
    /// The force and torque to send at `now_ms` for a pull of `force_n` and a twist of
    /// `torque_n_m`, if due: finite and within the bridge's ranges (a bad value pulls
    /// nothing), when either changed or the last is due for refreshing. The torque is `None`
    /// when zero (the message's form without one).
    pub fn due(
        &mut self,
        now_ms: f64,
        force_n: [f64; 3],
        torque_n_m: [f64; 3],
    ) -> Option<([f64; 3], Option<[f64; 3]>)> {
        let within = |v: [f64; 3], max: f64| {
            if v.iter().all(|x| x.is_finite()) {
                v.map(|x| x.clamp(-max, max))
            } else {
                [0.0; 3]
            }
        };
        let force_n = within(force_n, MAX_VIRTUAL_FORCE_N);
        let torque_n_m = within(torque_n_m, MAX_VIRTUAL_TORQUE_N_M);
        let changed = force_n != self.last_force || torque_n_m != self.last_torque;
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
        self.last_torque = torque_n_m;
        self.last_force_ms = Some(now_ms);
        Some((force_n, (torque_n_m != [0.0; 3]).then_some(torque_n_m)))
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
