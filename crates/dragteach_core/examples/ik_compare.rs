//! Compares the augmented-Jacobian IK with the paper's dense sampling on random reachable
//! targets: time per solve, and the targets where W differs by more than 2 %.
//!
//! `cargo run --release -p dragteach_core --example ik_compare -- 5000`

use std::time::Instant;

use dragteach_core::ik::{IkMethod, IkOptions};
use dragteach_core::{JointVector, Robot};

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(2000);
    let robot = Robot::paper_arm();
    let mut state = 1u64;
    let mut next = || {
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    };
    let targets: Vec<_> = (0..n)
        .map(|_| {
            let mut q = JointVector::zeros();
            for i in 0..4 {
                q[i] = robot.min()[i] + (robot.max()[i] - robot.min()[i]) * next();
            }
            robot.fk(&q)
        })
        .collect();
    let aug = IkOptions::new(IkMethod::Augmented);
    let dense = IkOptions {
        samples_per_branch: 3600,
        ..IkOptions::new(IkMethod::Sampling)
    };
    let mut times = Vec::new();
    let mut worse = 0;
    let mut iters = 0;
    for t in &targets {
        let start = Instant::now();
        let a = robot.solve_ik(t, &aug).expect("finite");
        times.push(start.elapsed().as_secs_f64() * 1e6);
        iters += a.iterations;
        if std::env::var_os("IK_COMPARE_SKIP_DENSE").is_some() {
            continue;
        }
        let s = robot.solve_ik(t, &dense).expect("finite");
        if std::env::var_os("IK_COMPARE_BACK").is_some() {
            let rho = t.x.hypot(t.y);
            let az = t.y.atan2(t.x);
            let d = (s.q[0] - az + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI)
                - std::f64::consts::PI;
            if d.abs() > 1.0 {
                println!("back wins: rho={rho:.3} z={:.3} w={:.3}", t.z, s.w);
            }
        }
        if a.w > 1.02 * s.w {
            worse += 1;
            if worse <= 8 {
                println!(
                    "target {:?}\n  aug  w={:.4} q={:?}\n  samp w={:.4} q={:?}",
                    t.as_slice(),
                    a.w,
                    &a.q.as_slice()[..4],
                    s.w,
                    &s.q.as_slice()[..4]
                );
            }
        }
    }
    times.sort_by(f64::total_cmp);
    println!(
        "n={n} median {:.2} us p99 {:.2} us, mean iterations {:.2}, worse than 2 %: {worse}",
        times[n / 2],
        times[n * 99 / 100],
        iters as f64 / n as f64
    );
}
