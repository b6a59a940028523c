//! The position IK on every shipped arm: for each method, the share of random reachable
//! targets solved (FK of joints drawn uniformly within the limits; within 1e-6 m and within
//! the limits) and the time per solve, median and p99, microseconds.
//!
//! `cargo run --release -p dragteach_core --example arms_ik [targets]`

use std::hint::black_box;
use std::time::Instant;

use dragteach_core::ik::{IkMethod, IkOptions};
use dragteach_core::robot::SHIPPED_ROBOTS;
use dragteach_core::{JointVector, Robot};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let n: usize = std::env::args()
        .nth(1)
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(2000);
    for (file, text) in SHIPPED_ROBOTS {
        let robot = if file.ends_with(".json") {
            Robot::from_json(text)?
        } else {
            Robot::from_urdf(text, None, None)?
        };
        for method in IkMethod::ALL {
            if method == IkMethod::Sampling && robot.planar_structure().is_none() {
                continue;
            }
            // SplitMix64: the same targets for every method.
            let mut state = 1u64;
            let mut next = || {
                state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
                let mut z = state;
                z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
                z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
                ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
            };
            let options = IkOptions::new(method);
            let mut times = Vec::with_capacity(n);
            let mut solved = 0usize;
            for _ in 0..n {
                let mut q = JointVector::zeros();
                for i in 0..robot.dof() {
                    q[i] = robot.min()[i] + (robot.max()[i] - robot.min()[i]) * next();
                }
                let target = robot.fk(&q);
                let start = Instant::now();
                let s = robot.solve_ik(black_box(&target), &options)?;
                times.push(start.elapsed().as_secs_f64() * 1e6);
                let good = s.converged
                    && (robot.fk(&s.q) - target).norm() < 1e-6
                    && robot.within_limits(&s.q);
                solved += usize::from(good);
            }
            times.sort_by(f64::total_cmp);
            let at = |p: f64| times[((times.len() - 1) as f64 * p) as usize];
            println!(
                "{{\"robot\":\"{file}\",\"method\":\"{method}\",\"targets\":{n},\"success_rate\":{:.4},\"median_us\":{:.2},\"p99_us\":{:.1}}}",
                solved as f64 / n as f64,
                at(0.5),
                at(0.99)
            );
        }
    }
    Ok(())
}
