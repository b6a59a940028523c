//! `dragteach bench`: success rate and time per solve of every IK method on random reachable
//! targets, W against the paper's dense sampling (also on and near the base axis), and the
//! cost of `Controller::tick`.

use std::hint::black_box;
use std::io::Write;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Result;
use clap::Args;
use dragteach_core::ik::{IkMethod, IkOptions};
use dragteach_core::{AdmittanceParams, Controller, JointVector, Robot, SimArm, Vec3};
use serde_json::json;

/// Arguments of `dragteach bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Random targets per method.
    #[arg(long, default_value_t = 10_000)]
    n: usize,
    /// Seed of the random targets.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Controller ticks to time.
    #[arg(long, default_value_t = 200_000)]
    ticks: usize,
}

/// SplitMix64: a few lines, good enough to draw benchmark targets.
struct SplitMix(u64);

impl SplitMix {
    fn next_f64(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Targets reachable within limits: FK of configurations drawn uniformly in the joint box.
pub fn random_targets(robot: &Robot, n: usize, seed: u64) -> Vec<Vec3> {
    let mut rng = SplitMix(seed);
    (0..n)
        .map(|_| {
            let mut q = JointVector::zeros();
            for i in 0..robot.dof() {
                q[i] = robot.min()[i] + (robot.max()[i] - robot.min()[i]) * rng.next_f64();
            }
            robot.fk(&q)
        })
        .collect()
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let idx = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[idx]
}

fn summary(mut us: Vec<f64>) -> serde_json::Value {
    us.sort_by(f64::total_cmp);
    json!({
        "median_us": percentile(&us, 0.5),
        "p99_us": percentile(&us, 0.99),
        "max_us": us.last().copied().unwrap_or(f64::NAN),
    })
}

/// Runs the benchmark and prints one JSON document.
pub fn run(robot: &Robot, args: &BenchArgs) -> Result<ExitCode> {
    let targets = random_targets(robot, args.n, args.seed);
    let mut methods = serde_json::Map::new();
    let mut w_by_method: Vec<(IkMethod, Vec<Option<f64>>, f64)> = Vec::new();
    for method in IkMethod::ALL {
        let options = IkOptions::new(method);
        if method == IkMethod::Sampling && robot.planar_structure().is_none() {
            methods.insert(method.name().into(), json!({"available": false}));
            continue;
        }
        let mut times = Vec::with_capacity(targets.len());
        let mut ws = Vec::with_capacity(targets.len());
        let mut ok = 0usize;
        for target in &targets {
            let start = Instant::now();
            let solution = robot.solve_ik(black_box(target), &options);
            let elapsed = start.elapsed().as_secs_f64() * 1e6;
            times.push(elapsed);
            let good = solution.as_ref().is_ok_and(|s| {
                s.converged && s.position_error_m < 1e-6 && robot.within_limits(&s.q)
            });
            ok += usize::from(good);
            ws.push(solution.ok().filter(|_| good).map(|s| s.w));
        }
        let mut sorted = times.clone();
        sorted.sort_by(f64::total_cmp);
        let median = percentile(&sorted, 0.5);
        let mut entry = summary(times);
        entry["success_rate"] = json!(ok as f64 / targets.len().max(1) as f64);
        methods.insert(method.name().into(), entry);
        w_by_method.push((method, ws, median));
    }

    // W of each method against the paper's dense sampling, where both succeeded.
    let mut comparison = serde_json::Map::new();
    if let Some((_, w_ref, t_ref)) = w_by_method
        .iter()
        .find(|(m, _, _)| *m == IkMethod::Sampling)
    {
        for (method, ws, t) in &w_by_method {
            if *method == IkMethod::Sampling {
                continue;
            }
            let mut ratios: Vec<f64> = ws
                .iter()
                .zip(w_ref)
                .filter_map(|(a, b)| Some(a.as_ref()? / b.as_ref()?))
                .collect();
            ratios.sort_by(f64::total_cmp);
            let within =
                ratios.iter().filter(|r| **r <= 1.02).count() as f64 / ratios.len().max(1) as f64;
            comparison.insert(
                method.name().into(),
                json!({
                    "w_ratio_median": percentile(&ratios, 0.5),
                    "w_ratio_p99": percentile(&ratios, 0.99),
                    "w_ratio_max": ratios.last().copied().unwrap_or(f64::NAN),
                    "share_within_2_percent": within,
                    "speedup_median": t_ref / t,
                }),
            );
        }
    }

    let dense = versus_dense_sampling(robot, &targets[..targets.len().min(DENSE_TARGETS)]);
    let axis = base_axis(robot, args.seed);
    let tick = bench_tick(robot, args.ticks)?;
    let report = json!({
        "robot": robot.name(),
        "targets": targets.len(),
        "methods": methods,
        "versus_sampling": comparison,
        "versus_dense_sampling": dense,
        "base_axis": axis,
        "controller_tick": tick,
    });
    writeln!(
        std::io::stdout().lock(),
        "{}",
        serde_json::to_string_pretty(&report)?
    )?;
    Ok(ExitCode::SUCCESS)
}

/// Targets compared with the densest sampling (it takes about a millisecond per target).
const DENSE_TARGETS: usize = 2000;
/// ε samples per branch of the dense reference: 0.1°.
const DENSE_SAMPLES_PER_BRANCH: usize = 3600;

/// The augmented-Jacobian IK against the paper's sampling at 0.1° of ε: W ratio and speed.
fn versus_dense_sampling(robot: &Robot, targets: &[Vec3]) -> serde_json::Value {
    if robot.planar_structure().is_none() || targets.is_empty() {
        return json!({"available": false});
    }
    let augmented = IkOptions::new(IkMethod::Augmented);
    let dense = IkOptions {
        samples_per_branch: DENSE_SAMPLES_PER_BRANCH,
        ..IkOptions::new(IkMethod::Sampling)
    };
    let (mut t_aug, mut t_dense, mut ratios) = (Vec::new(), Vec::new(), Vec::new());
    for target in targets {
        let start = Instant::now();
        let a = robot.solve_ik(black_box(target), &augmented);
        t_aug.push(start.elapsed().as_secs_f64() * 1e6);
        let start = Instant::now();
        let d = robot.solve_ik(black_box(target), &dense);
        t_dense.push(start.elapsed().as_secs_f64() * 1e6);
        if let (Ok(a), Ok(d)) = (a, d)
            && a.converged
            && d.converged
        {
            ratios.push(a.w / d.w);
        }
    }
    t_aug.sort_by(f64::total_cmp);
    t_dense.sort_by(f64::total_cmp);
    ratios.sort_by(f64::total_cmp);
    let within = ratios.iter().filter(|r| **r <= 1.02).count() as f64 / ratios.len().max(1) as f64;
    json!({
        "targets": targets.len(),
        "samples_per_branch": DENSE_SAMPLES_PER_BRANCH,
        "dense_median_us": percentile(&t_dense, 0.5),
        "augmented_median_us": percentile(&t_aug, 0.5),
        "speedup_median": percentile(&t_dense, 0.5) / percentile(&t_aug, 0.5),
        "w_ratio_median": percentile(&ratios, 0.5),
        "w_ratio_p99": percentile(&ratios, 0.99),
        "w_ratio_max": ratios.last().copied().unwrap_or(f64::NAN),
        "share_within_2_percent": within,
    })
}

/// Targets on the base axis, and as many within 1e-9 … 1e-3 m of it, for [`base_axis`].
const AXIS_TARGETS: usize = 1000;

/// Targets on the base axis (x = y = 0, heights evenly spread over the arm's reach there) and
/// near it (distance log-uniform in 1e-9 … 1e-3 m, any azimuth), where the base angle barely
/// moves the tool.
fn base_axis_targets(robot: &Robot, n: usize, seed: u64) -> Vec<Vec3> {
    let Some(s) = robot.planar_structure() else {
        return Vec::new();
    };
    let reach = s.l2 + s.l3 + s.l4;
    let (low, high) = (s.l1 - reach, s.l1 + reach);
    let mut rng = SplitMix(seed);
    let mut out: Vec<Vec3> = (0..n)
        .map(|k| Vec3::new(0.0, 0.0, low + (high - low) * (k as f64 + 0.5) / n as f64))
        .collect();
    out.extend((0..n).map(|_| {
        let rho = 10f64.powf(-9.0 + 6.0 * rng.next_f64());
        let azimuth = std::f64::consts::TAU * rng.next_f64();
        let z = low + (high - low) * rng.next_f64();
        Vec3::new(rho * azimuth.cos(), rho * azimuth.sin(), z)
    }));
    out
}

/// The augmented-Jacobian IK on and near the base axis, against the paper's sampling at 0.1°
/// of ε: of the targets the sampling reaches, the share the augmented IK reaches and its W
/// ratio.
fn base_axis(robot: &Robot, seed: u64) -> serde_json::Value {
    let targets = base_axis_targets(robot, AXIS_TARGETS, seed);
    if targets.is_empty() {
        return json!({"available": false});
    }
    let augmented = IkOptions::new(IkMethod::Augmented);
    let dense = IkOptions {
        samples_per_branch: DENSE_SAMPLES_PER_BRANCH,
        ..IkOptions::new(IkMethod::Sampling)
    };
    let (mut reachable, mut converged) = (0usize, 0usize);
    let (mut times, mut ratios) = (Vec::new(), Vec::new());
    for target in &targets {
        let Ok(d) = robot.solve_ik(target, &dense) else {
            continue;
        };
        if !d.converged {
            continue;
        }
        reachable += 1;
        let start = Instant::now();
        let a = robot.solve_ik(black_box(target), &augmented);
        times.push(start.elapsed().as_secs_f64() * 1e6);
        if let Ok(a) = a
            && a.converged
            && a.position_error_m < 1e-6
            && robot.within_limits(&a.q)
        {
            converged += 1;
            ratios.push(a.w / d.w);
        }
    }
    times.sort_by(f64::total_cmp);
    ratios.sort_by(f64::total_cmp);
    let within = ratios.iter().filter(|r| **r <= 1.02).count() as f64 / reachable.max(1) as f64;
    json!({
        "targets": targets.len(),
        "reachable_by_dense_sampling": reachable,
        "success_rate": converged as f64 / reachable.max(1) as f64,
        "share_within_2_percent": within,
        "w_ratio_max": ratios.last().copied().unwrap_or(f64::NAN),
        "augmented_median_us": percentile(&times, 0.5),
        "augmented_p99_us": percentile(&times, 0.99),
    })
}

/// Times `Controller::tick` in the closed loop with a drag that changes direction.
fn bench_tick(robot: &Robot, ticks: usize) -> Result<serde_json::Value> {
    let mut c = Controller::new(robot.clone(), AdmittanceParams::default())?;
    let mut arm = SimArm::new(robot, robot.home());
    let mut times = Vec::with_capacity(ticks);
    for k in 0..ticks {
        let t = k as f64 * 1e-3;
        let phase = (k / 2000) % 4;
        let f = match phase {
            0 => [12.0, 0.0, 0.0],
            1 => [0.0, 12.0, 4.0],
            2 => [-12.0, 0.0, 0.0],
            _ => [0.0, -12.0, -4.0],
        };
        c.set_force(f, t)?;
        let start = Instant::now();
        let out = c.tick(t, black_box(arm.q()));
        let q_cmd = out.q_command;
        times.push(start.elapsed().as_secs_f64() * 1e6);
        arm.step(&q_cmd, 1e-3);
    }
    let mut v = summary(times);
    v["ticks"] = json!(ticks);
    Ok(v)
}
