//! What the link measures and shows of the bridge: the ping's round trip, the rate of
//! `state` messages, the sensor and the control loop's figures.

use dragteach_protocol::{BridgeState, LoopStats, PayloadStatus, SensorStatus, TeachStatus};

/// A `ping` goes out this often, milliseconds (the round trip is the link's latency).
pub const PING_INTERVAL_MS: f64 = 1000.0;

/// The link's figures.
#[derive(Debug, Clone)]
pub struct Telemetry {
    sensor: Option<SensorStatus>,
    payload: Option<PayloadStatus>,
    loop_stats: Option<LoopStats>,
    teach: Option<TeachStatus>,
    next_ping_id: u64,
    ping_in_flight: Option<(u64, f64)>,
    last_ping_ms: Option<f64>,
    rtt_ms: Option<f64>,
    last_state_ms: Option<f64>,
    state_interval_ms: Option<f64>,
}

impl Default for Telemetry {
    fn default() -> Self {
        Self {
            sensor: None,
            payload: None,
            loop_stats: None,
            teach: None,
            next_ping_id: 1,
            ping_in_flight: None,
            last_ping_ms: None,
            rtt_ms: None,
            last_state_ms: None,
            state_interval_ms: None,
        }
    }
}

impl Telemetry {
    /// A `state` arrived at `now_ms`.
    pub fn state(&mut self, state: &BridgeState, now_ms: f64) {
        if let Some(last) = self.last_state_ms {
            let dt = now_ms - last;
            self.state_interval_ms = Some(match self.state_interval_ms {
                Some(avg) => 0.95 * avg + 0.05 * dt,
                None => dt,
            });
        }
        self.last_state_ms = Some(now_ms);
        self.sensor = Some(state.sensor.clone());
        self.payload.clone_from(&state.payload);
        self.loop_stats = Some(state.loop_stats);
        self.teach = Some(state.teach);
    }

    /// The bridge's recorder, as the last state gave it.
    pub fn teach(&self) -> Option<TeachStatus> {
        self.teach
    }

    /// The id of a ping to send at `now_ms`, when one is due.
    pub fn ping_due(&mut self, now_ms: f64) -> Option<u64> {
        let due = self
            .last_ping_ms
            .is_none_or(|t| now_ms - t >= PING_INTERVAL_MS);
        if !due {
            return None;
        }
        let id = self.next_ping_id;
        self.next_ping_id += 1;
        self.ping_in_flight = Some((id, now_ms));
        self.last_ping_ms = Some(now_ms);
        Some(id)
    }

    /// A `pong` for `id` arrived at `now_ms`.
    pub fn pong(&mut self, id: u64, now_ms: f64) {
        if let Some((sent_id, sent_ms)) = self.ping_in_flight
            && sent_id == id
        {
            self.rtt_ms = Some(now_ms - sent_ms);
            self.ping_in_flight = None;
        }
    }

    /// The last ping's round trip, milliseconds.
    pub fn rtt_ms(&self) -> Option<f64> {
        self.rtt_ms
    }

    /// `state` messages per second, measured.
    pub fn state_rate_hz(&self) -> Option<f64> {
        self.state_interval_ms
            .filter(|dt| *dt > 0.0)
            .map(|dt| 1000.0 / dt)
    }

    /// Milliseconds since the last `state`, at `now_ms`.
    pub fn state_age_ms(&self, now_ms: f64) -> Option<f64> {
        self.last_state_ms.map(|t| now_ms - t)
    }

    /// The payload compensation and its calibration, as the last state gave them.
    pub fn payload(&self) -> Option<&PayloadStatus> {
        self.payload.as_ref()
    }

    /// The sensor's last status.
    pub fn sensor(&self) -> Option<&SensorStatus> {
        self.sensor.as_ref()
    }

    /// The control loop's last figures.
    pub fn loop_stats(&self) -> Option<LoopStats> {
        self.loop_stats
    }
}
