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

use crate::frame::{frame_bits_unstuffed, frame_bits_worst_case};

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

#[cfg(test)]
mod tests {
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
}
