//! Deterministic random draws for `dragteach bench` and the tests: SplitMix64 (the same
//! numbers on every machine and in wasm), a configuration within a robot's limits, and a set
//! of zones placed at random around the arm. Plain code, no test framework: the benchmark
//! and the tests draw from the same place.

use crate::robot::{JointVector, Robot};
use crate::safety::{ZoneKind, ZoneSpec};

/// SplitMix64: uniform numbers in `[0, 1)`, 53 bits each, from a seed.
///
/// # Examples
/// ```
/// use dragteach_core::random::SplitMix;
/// let (mut a, mut b) = (SplitMix(7), SplitMix(7));
/// let x = a.next_f64();
/// assert!((0.0..1.0).contains(&x));
/// assert_eq!(x, b.next_f64());
/// ```
#[derive(Debug, Clone)]
pub struct SplitMix(pub u64);

impl SplitMix {
    /// The next number in `[0, 1)`.
    pub fn next_f64(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }

    /// A number in `[lo, hi)`.
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next_f64()
    }

    /// True with probability `p`.
    pub fn chance(&mut self, p: f64) -> bool {
        self.next_f64() < p
    }

    /// A configuration drawn uniformly within the robot's limits.
    pub fn configuration(&mut self, robot: &Robot) -> JointVector {
        let mut q = JointVector::zeros();
        for i in 0..robot.dof() {
            q[i] = self.range(robot.min()[i], robot.max()[i]);
        }
        q
    }
}

/// A floor, and often (7 in 10) a keep-out box and (1 in 2) a keep-in cell, placed at random
/// around the arm, from the uniform numbers `uniform` gives (any source in `[0, 1)`).
pub fn random_zones(uniform: &mut impl FnMut() -> f64) -> Vec<ZoneSpec> {
    let mut range = |lo: f64, hi: f64| lo + (hi - lo) * uniform();
    let mut zones = vec![ZoneSpec {
        name: "floor".into(),
        kind: ZoneKind::Floor,
        min_m: None,
        max_m: None,
        z_m: Some(range(-0.3, 0.15)),
    }];
    if range(0.0, 1.0) < 0.7 {
        let c = [range(-0.5, 0.5), range(-0.5, 0.5), range(0.0, 0.7)];
        let h = [range(0.05, 0.2), range(0.05, 0.2), range(0.05, 0.2)];
        zones.push(ZoneSpec {
            name: "fixture".into(),
            kind: ZoneKind::KeepOut,
            min_m: Some([c[0] - h[0], c[1] - h[1], c[2] - h[2]]),
            max_m: Some([c[0] + h[0], c[1] + h[1], c[2] + h[2]]),
            z_m: None,
        });
    }
    if range(0.0, 1.0) < 0.5 {
        let r = range(0.5, 0.9);
        zones.push(ZoneSpec {
            name: "cell".into(),
            kind: ZoneKind::KeepIn,
            min_m: Some([-r, -r, -0.4]),
            max_m: Some([r, r, range(0.6, 1.2)]),
            z_m: None,
        });
    }
    zones
}
