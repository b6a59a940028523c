//! Shared helpers of the core's tests (native and browser).
#![allow(dead_code, reason = "each test file uses a different subset")]

use dragteach_core::{JointVector, Robot};

/// SplitMix64, deterministic across platforms (the core's, which `dragteach bench` draws
/// from too).
pub use dragteach_core::random::SplitMix as Rng;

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
