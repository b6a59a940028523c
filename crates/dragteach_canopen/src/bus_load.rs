//! CAN traffic of one control period and the bus load it makes.
//!
//! A period carries one RPDO a node (controlword + 32-bit target: 6 bytes), one SYNC
//! (0 bytes) and one TPDO a node (statusword + 32-bit position: 6 bytes). A standard data
//! frame of n bytes is 47 + 8n bits, plus up to ⌊(33 + 8n)/4⌋ stuff bits
//! ([`crate::frame::frame_bits_worst_case`]).
//!
//! | modules | bits a period (no stuffing / worst case) | 1 kHz on 500 kbit/s | 1 kHz on 1 Mbit/s |
//! |---|---|---|---|
//! | 4 driven | 807 / 975 | 161 % / 195 % | 81 % / 98 % |
//! | 4 driven + 2 locked | 1187 / 1435 | 237 % / 287 % | 119 % / 144 % |
//!
//! The shortest periods at most 70 % worst-case load (room for SDO, EMCY, heartbeats and
//! error frames): 4 modules 2.8 ms at 500 kbit/s and 1.4 ms at 1 Mbit/s; 6 modules 4.1 ms
//! and 2.05 ms. See `docs/canopen.md`.

use std::time::Duration;

use crate::Error;
use crate::frame::{frame_bits_unstuffed, frame_bits_worst_case};

/// The largest worst-case load the master accepts: the rest is room for SDO, EMCY,
/// heartbeats, error frames and retransmissions.
pub const MAX_LOAD: f64 = 0.7;

/// Bytes of the RPDO the master maps (0x6040 + 0x607A or 0x60C1:01).
pub const RPDO_BYTES: usize = 6;
/// Bytes of the TPDO the master maps (0x6041 + 0x6064).
pub const TPDO_BYTES: usize = 6;

/// The frames and bits of one control period.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PeriodTraffic {
    /// Frames: RPDO and TPDO per node, and the SYNC.
    pub frames: u32,
    /// Bits without stuff bits.
    pub bits_unstuffed: u32,
    /// Bits with the most stuff bits possible.
    pub bits_worst_case: u32,
}

/// The traffic of one period for `nodes` modules with the given PDO lengths.
///
/// # Examples
/// ```
/// use dragteach_canopen::bus_load::{period_traffic, RPDO_BYTES, TPDO_BYTES};
/// let t = period_traffic(4, RPDO_BYTES, TPDO_BYTES);
/// assert_eq!((t.frames, t.bits_unstuffed, t.bits_worst_case), (9, 807, 975));
/// ```
pub fn period_traffic(nodes: usize, rpdo_bytes: usize, tpdo_bytes: usize) -> PeriodTraffic {
    let n = nodes as u32;
    PeriodTraffic {
        frames: 2 * n + 1,
        bits_unstuffed: n * (frame_bits_unstuffed(rpdo_bytes) + frame_bits_unstuffed(tpdo_bytes))
            + frame_bits_unstuffed(0),
        bits_worst_case: n
            * (frame_bits_worst_case(rpdo_bytes) + frame_bits_worst_case(tpdo_bytes))
            + frame_bits_worst_case(0),
    }
}

/// The fraction of the bus `bits` a period take at `bit_per_s`.
pub fn load(bits: u32, period_s: f64, bit_per_s: u32) -> f64 {
    f64::from(bits) / (period_s * f64::from(bit_per_s))
}

/// The shortest period at which `bits` a period stay within `max_load` of the bus.
pub fn shortest_period_s(bits: u32, bit_per_s: u32, max_load: f64) -> f64 {
    f64::from(bits) / (max_load * f64::from(bit_per_s))
}

/// The cyclic traffic of a configuration: the PDOs and SYNC of each period, and the
/// heartbeats (one byte) of the drives and of the master.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Traffic {
    /// Modules on the bus (driven and locked).
    pub nodes: usize,
    /// The control period.
    pub period: Duration,
    /// The drives' heartbeat period, ms (0: none).
    pub drive_heartbeat_ms: u16,
    /// The master's heartbeat period, ms (0: none).
    pub master_heartbeat_ms: u16,
}

impl Traffic {
    /// Worst-case bits a second of the heartbeats.
    fn heartbeat_bits_per_s(&self) -> f64 {
        let hb = f64::from(frame_bits_worst_case(1));
        let per_s = |ms: u16| if ms == 0 { 0.0 } else { 1000.0 / f64::from(ms) };
        hb * (self.nodes as f64 * per_s(self.drive_heartbeat_ms) + per_s(self.master_heartbeat_ms))
    }

    /// The worst-case load at `bit_per_s`.
    pub fn load(&self, bit_per_s: u32) -> f64 {
        let t = period_traffic(self.nodes, RPDO_BYTES, TPDO_BYTES);
        load(t.bits_worst_case, self.period.as_secs_f64(), bit_per_s)
            + self.heartbeat_bits_per_s() / f64::from(bit_per_s)
    }

    /// The shortest period within [`MAX_LOAD`] at `bit_per_s`, rounded up to 0.1 ms.
    pub fn shortest_period(&self, bit_per_s: u32) -> Duration {
        let t = period_traffic(self.nodes, RPDO_BYTES, TPDO_BYTES);
        let room = MAX_LOAD * f64::from(bit_per_s) - self.heartbeat_bits_per_s();
        let s = f64::from(t.bits_worst_case) / room.max(1.0);
        Duration::from_micros(((s * 1e4).ceil() * 100.0) as u64)
    }

    /// Fails with [`Error::BusOverload`] (giving the shortest period that fits) where the
    /// worst-case load at `bit_per_s` exceeds [`MAX_LOAD`]; else the load.
    ///
    /// # Examples
    /// ```
    /// use std::time::Duration;
    /// use dragteach_canopen::bus_load::Traffic;
    /// let six = Traffic { nodes: 6, period: Duration::from_millis(1), drive_heartbeat_ms: 100, master_heartbeat_ms: 20 };
    /// let e = six.check(1_000_000).unwrap_err().to_string();
    /// assert!(e.contains("at least 2100 µs"), "{e}");
    /// let ok = Traffic { period: Duration::from_micros(2_500), ..six };
    /// assert!(ok.check(1_000_000).unwrap() < 0.6);
    /// ```
    pub fn check(&self, bit_per_s: u32) -> Result<f64, Error> {
        let load = self.load(bit_per_s);
        if load <= MAX_LOAD {
            return Ok(load);
        }
        Err(Error::BusOverload {
            nodes: self.nodes as u32,
            period_us: self.period.as_micros() as u32,
            bit_per_s,
            load_percent: (load * 100.0).round() as u32,
            max_percent: (MAX_LOAD * 100.0).round() as u32,
            shortest_us: self.shortest_period(bit_per_s).as_micros() as u32,
        })
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn pct(x: f64) -> i64 {
        (x * 100.0).round() as i64
    }

    #[test]
    fn the_figures_in_the_docs() {
        let four = period_traffic(4, RPDO_BYTES, TPDO_BYTES);
        // 6-byte PDO: 95 bits, 115 worst; SYNC: 47, 55. 8 × 95 + 47 = 807; 8 × 115 + 55 = 975.
        assert_eq!((four.bits_unstuffed, four.bits_worst_case), (807, 975));
        let six = period_traffic(6, RPDO_BYTES, TPDO_BYTES);
        assert_eq!(
            (six.frames, six.bits_unstuffed, six.bits_worst_case),
            (13, 1187, 1435)
        );
        // With 8-byte PDOs: 8 × 111 + 47 and 8 × 135 + 55.
        let eight = period_traffic(4, 8, 8);
        assert_eq!((eight.bits_unstuffed, eight.bits_worst_case), (935, 1135));

        assert_eq!(pct(load(four.bits_unstuffed, 1e-3, 500_000)), 161);
        assert_eq!(pct(load(four.bits_worst_case, 1e-3, 500_000)), 195);
        assert_eq!(pct(load(four.bits_unstuffed, 1e-3, 1_000_000)), 81);
        assert_eq!(pct(load(four.bits_worst_case, 1e-3, 1_000_000)), 98);
        assert_eq!(pct(load(six.bits_unstuffed, 1e-3, 500_000)), 237);
        assert_eq!(pct(load(six.bits_worst_case, 1e-3, 500_000)), 287);
        assert_eq!(pct(load(six.bits_unstuffed, 1e-3, 1_000_000)), 119);
        assert_eq!(pct(load(six.bits_worst_case, 1e-3, 1_000_000)), 144);

        let ms = |bits, rate| (shortest_period_s(bits, rate, 0.7) * 1e5).round() / 100.0;
        assert_eq!(ms(four.bits_worst_case, 500_000), 2.79);
        assert_eq!(ms(four.bits_worst_case, 1_000_000), 1.39);
        assert_eq!(ms(six.bits_worst_case, 500_000), 4.1);
        assert_eq!(ms(six.bits_worst_case, 1_000_000), 2.05);
        // The periods recommended: 3 ms / 2 ms (4 modules), 5 ms / 2.5 ms (6 modules).
        assert_eq!(pct(load(four.bits_worst_case, 3e-3, 500_000)), 65);
        assert_eq!(pct(load(four.bits_worst_case, 2e-3, 1_000_000)), 49);
        assert_eq!(pct(load(six.bits_worst_case, 5e-3, 500_000)), 57);
        assert_eq!(pct(load(six.bits_worst_case, 2.5e-3, 1_000_000)), 57);
    }

    #[test]
    fn the_check_refuses_what_does_not_fit_and_names_the_shortest_period() {
        let at = |nodes, us| Traffic {
            nodes,
            period: Duration::from_micros(us),
            drive_heartbeat_ms: 100,
            master_heartbeat_ms: 20,
        };
        // Heartbeats: 65 bits each, 6 drives at 10 Hz + the master at 50 Hz = 7 150 bit/s.
        let six = at(6, 1_000);
        assert!((six.heartbeat_bits_per_s() - 7_150.0).abs() < 1e-9);
        // 1435 / (0.7 · 1e6 − 7150) = 2.071 ms → 2.1 ms.
        assert_eq!(six.shortest_period(1_000_000), Duration::from_micros(2_100));
        match six.check(1_000_000) {
            Err(Error::BusOverload {
                nodes: 6,
                period_us: 1_000,
                bit_per_s: 1_000_000,
                load_percent: 144,
                max_percent: 70,
                shortest_us: 2_100,
            }) => {}
            other => panic!("{other:?}"),
        }
        // The periods of the docs fit: 4 modules at 2 ms / 3 ms, 6 at 2.5 ms / 5 ms.
        assert_eq!(pct(at(4, 2_000).check(1_000_000).unwrap()), 49);
        assert_eq!(pct(at(4, 3_000).check(500_000).unwrap()), 66);
        assert_eq!(pct(at(6, 2_500).check(1_000_000).unwrap()), 58);
        assert_eq!(pct(at(6, 5_000).check(500_000).unwrap()), 59);
        assert_eq!(
            at(4, 1_000).shortest_period(500_000),
            Duration::from_micros(2_900)
        );
        assert_eq!(
            at(6, 1_000).shortest_period(500_000),
            Duration::from_micros(4_200)
        );
        assert!(at(4, 1_000).check(1_000_000).is_err());
        assert!(at(6, 2_000).check(1_000_000).is_err());
    }
}
