//! Shared helpers of the core's tests (native and browser).
#![allow(dead_code, reason = "each test file uses a different subset")]

use dragteach_core::{JointVector, Robot};

/// SplitMix64, deterministic across platforms.
pub struct Rng(pub u64);

impl Rng {
    pub fn next_f64(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }

    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next_f64()
    }

    /// A configuration drawn uniformly within the limits.
    pub fn configuration(&mut self, robot: &Robot) -> JointVector {
        let mut q = JointVector::zeros();
        for i in 0..robot.dof() {
            q[i] = self.range(robot.min()[i], robot.max()[i]);
        }
        q
    }
}

/// Configurations where the paper's arm is singular: stretched, folded, wrist on the axis.
pub fn singular_poses(robot: &Robot) -> Vec<JointVector> {
    let mk = |v: [f64; 4]| robot.joints_from_slice(&v).expect("4 joints");
    vec![
        mk([0.0, 0.0, 0.0, 0.0]),
        mk([1.0, 0.5, 0.0, 0.0]),
        mk([0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0]),
        mk([0.3, std::f64::consts::FRAC_PI_2, 0.0, std::f64::consts::PI]),
        mk([-2.0, -std::f64::consts::FRAC_PI_2, 0.0, 0.0]),
    ]
}
