//! `dragteach bench`: success rate and time per solve of every IK method on random reachable
//! targets, of the full-pose IK on arms of six joints or more, W against the paper's dense sampling (also on and near the base axis), the
//! cost of `Controller::tick`, and the safety envelope judged on the command streams of
//! random drags.

use std::hint::black_box;
use std::io::Write;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Result;
use clap::Args;
use dragteach_core::ik::pose::PoseOptions;
use dragteach_core::ik::task::{Task, rotation_error};
use dragteach_core::ik::{IkMethod, IkOptions};
use dragteach_core::random::{SplitMix, random_zones};
use dragteach_core::safety::{JudgeLimits, JudgeReport, StreamJudge};
use dragteach_core::{
    AdmittanceParams, Controller, JointVector, Robot, SafetyConfig, SimArm, TaskSpace, Vec3,
};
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
    /// Random drags judged on their command streams for the safety section.
    #[arg(long, default_value_t = 1000)]
    safety_drags: usize,
    /// Length of each of those drags, s.
    #[arg(long, default_value_t = 2.0)]
    safety_drag_s: f64,
}

/// Targets reachable within limits: FK of configurations drawn uniformly in the joint box.
pub fn random_targets(robot: &Robot, n: usize, seed: u64) -> Vec<Vec3> {
    let mut rng = SplitMix(seed);
    (0..n)
        .map(|_| {
            let q = rng.configuration(robot);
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

    let full_pose = full_pose(robot, args.n, args.seed);
    let dense = versus_dense_sampling(robot, &targets[..targets.len().min(DENSE_TARGETS)]);
    let axis = base_axis(robot, args.seed);
    let tick = bench_tick(robot, args.ticks, TaskSpace::Position)?;
    // The full pose task: the force moves the tool and a torque turns it.
    let pose_tick = if robot.dof() >= 6 {
        bench_tick(robot, args.ticks, TaskSpace::Pose)?
    } else {
        json!(null)
    };
    if !(args.safety_drag_s.is_finite() && args.safety_drag_s > 0.0) {
        anyhow::bail!("--safety-drag-s must be a positive number");
    }
    let safety = safety_section(robot, args.safety_drags, args.safety_drag_s, args.seed)?;
    let report = json!({
        "robot": robot.name(),
        "targets": targets.len(),
        "methods": methods,
        "full_pose": full_pose,
        "versus_sampling": comparison,
        "versus_dense_sampling": dense,
        "base_axis": axis,
        "controller_tick": tick,
        "controller_tick_full_pose": pose_tick,
        "safety": safety,
    });
    writeln!(
        std::io::stdout().lock(),
        "{}",
        serde_json::to_string_pretty(&report)?
    )?;
    Ok(ExitCode::SUCCESS)
}

/// Targets of the W comparison against random restarts, and restarts per target.
const RESTART_TARGETS: usize = 200;
const RESTARTS: usize = 200;

/// The smallest singular value of the full-pose Jacobian at `q`, against its largest.
fn conditioning(robot: &Robot, q: &JointVector) -> f64 {
    let j = Task::Pose(robot.tool_pose(q)).jacobian(&robot.chain(q));
    let sv = j.columns(0, robot.dof()).into_owned().singular_values();
    let (lo, hi) = sv.iter().fold((f64::INFINITY, 0.0_f64), |(lo, hi), v| {
        (lo.min(*v), hi.max(*v))
    });
    lo / hi.max(f64::MIN_POSITIVE)
}

/// Joints for the full-pose targets of one kind: `uniform` within the limits; `near_limits`
/// with each joint, by a coin's toss, within 1 % of its range from a limit; `near_singular`
/// with one joint moved to where the Jacobian is worst conditioned along it (of 64 values
/// over its range).
fn pose_joints(robot: &Robot, rng: &mut SplitMix, kind: &str) -> JointVector {
    let mut q = rng.configuration(robot);
    let (min, max) = (robot.min(), robot.max());
    match kind {
        "near_limits" => {
            for i in 0..robot.dof() {
                if rng.range(0.0, 1.0) < 0.5 {
                    let inside = rng.range(0.0, 0.01) * (max[i] - min[i]);
                    q[i] = if rng.range(0.0, 1.0) < 0.5 {
                        min[i] + inside
                    } else {
                        max[i] - inside
                    };
                }
            }
        }
        "near_singular" => {
            let k = (rng.range(0.0, robot.dof() as f64) as usize).min(robot.dof() - 1);
            let mut best = (f64::INFINITY, q[k]);
            for s in 0..64 {
                let mut p = q;
                p[k] = min[k] + (max[k] - min[k]) * (s as f64 + 0.5) / 64.0;
                let c = conditioning(robot, &p);
                if c < best.0 {
                    best = (c, p[k]);
                }
            }
            q[k] = best.1;
        }
        _ => {}
    }
    q
}

/// Whether a solution reaches `target` (by the FK of its joints: within 1e-6 m and 1e-6 rad)
/// within the limits.
fn reaches(robot: &Robot, q: &JointVector, target: &dragteach_core::robot::Transform) -> bool {
    let reached = robot.tool_pose(q);
    let dp = (reached.translation.vector - target.translation.vector).norm();
    let dr = rotation_error(target.rotation.matrix(), reached.rotation.matrix()).norm();
    dp <= 1e-6 && dr <= 1e-6 && robot.within_limits(q)
}

/// The full-pose IK (`Robot::solve_task_ik`) on the tool poses of joints drawn uniformly
/// within the limits (70 %), near the limits (15 %) and near singularities (15 %): the share
/// solved (by the FK of the answer: within 1e-6 m and 1e-6 rad, within the limits), the
/// time per solve and the starts it took, for all and by kind; and the W of the answer
/// against the least W of [`RESTARTS`] random restarts of the Newton solve (one start each,
/// from random joints), on [`RESTART_TARGETS`] of the uniform targets. Arms of six joints or
/// more. Where the arm has the closed form, the Newton solve alone (`closed_form: false`) is
/// measured beside it, as `newton`, on the same targets and against the same restarts.
fn full_pose(robot: &Robot, n: usize, seed: u64) -> serde_json::Value {
    if robot.dof() < 6 {
        return json!({"available": false, "reason": "a full pose needs six joints or more"});
    }
    let mut entry = full_pose_with(robot, n, seed, &PoseOptions::default());
    entry["solver"] = json!(if robot.has_closed_form_pose() {
        "closed form (q7 swept)"
    } else {
        "multi-start Newton"
    });
    if robot.has_closed_form_pose() {
        let newton = PoseOptions {
            closed_form: false,
            ..PoseOptions::default()
        };
        entry["newton"] = full_pose_with(robot, n, seed, &newton);
    }
    entry
}

/// [`full_pose`] for one set of options.
fn full_pose_with(robot: &Robot, n: usize, seed: u64, options: &PoseOptions) -> serde_json::Value {
    let mut rng = SplitMix(seed ^ 0xF011_905E);
    let kinds = ["uniform", "near_limits", "near_singular"];
    let mut by_kind: Vec<(Vec<f64>, usize)> = vec![(Vec::new(), 0); kinds.len()];
    let (mut ok, mut starts) = (0usize, 0usize);
    let mut times = Vec::with_capacity(n);
    let mut restart_targets = Vec::new();
    for i in 0..n {
        let kind = match i % 20 {
            0..=13 => 0,
            14..=16 => 1,
            _ => 2,
        };
        let q = pose_joints(robot, &mut rng, kinds[kind]);
        let target = robot.tool_pose(&q);
        let task = Task::Pose(target);
        let start = Instant::now();
        let solution = robot.solve_task_ik(black_box(&task), options);
        let us = start.elapsed().as_secs_f64() * 1e6;
        times.push(us);
        by_kind[kind].0.push(us);
        if let Ok(s) = solution {
            let solved = s.converged && reaches(robot, &s.q, &target);
            ok += usize::from(solved);
            by_kind[kind].1 += usize::from(solved);
            starts += s.starts;
            if kind == 0 && solved && restart_targets.len() < RESTART_TARGETS {
                restart_targets.push((task, s.w));
            }
        }
    }
    let mut entry = summary(times);
    entry["targets"] = json!(n);
    entry["success_rate"] = json!(ok as f64 / n.max(1) as f64);
    entry["starts_mean"] = json!(starts as f64 / n.max(1) as f64);
    for (name, (us, solved)) in kinds.iter().zip(by_kind) {
        let count = us.len();
        let mut k = summary(us);
        k["targets"] = json!(count);
        k["success_rate"] = json!(solved as f64 / count.max(1) as f64);
        entry[*name] = k;
    }
    // W against the best of random restarts: each restart one start of the same solver from
    // random joints, kept when it reaches the target.
    let mut ratios = Vec::with_capacity(restart_targets.len());
    for (task, w) in &restart_targets {
        let Task::Pose(target) = task else { continue };
        let mut best = f64::INFINITY;
        for _ in 0..RESTARTS {
            let restart = PoseOptions {
                from: Some(rng.configuration(robot)),
                max_starts: 1,
                closed_form: false,
                ..PoseOptions::default()
            };
            if let Ok(s) = robot.solve_task_ik(task, &restart)
                && s.converged
                && reaches(robot, &s.q, target)
            {
                best = best.min(s.w);
            }
        }
        ratios.push(w / best.min(*w));
    }
    ratios.sort_by(f64::total_cmp);
    entry["w_versus_restarts"] = json!({
        "targets": ratios.len(),
        "restarts": RESTARTS,
        "w_ratio_median": percentile(&ratios, 0.5),
        "w_ratio_p99": percentile(&ratios, 0.99),
        "share_within_5_percent":
            ratios.iter().filter(|r| **r <= 1.05).count() as f64 / ratios.len().max(1) as f64,
    });
    entry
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

/// Times `Controller::tick` in the closed loop with a drag that changes direction (and in
/// the full pose task, a torque that turns the tool).
fn bench_tick(robot: &Robot, ticks: usize, task: TaskSpace) -> Result<serde_json::Value> {
    let params = AdmittanceParams {
        task,
        ..AdmittanceParams::default()
    };
    let mut c = Controller::new(robot.clone(), params)?;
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
        let torque = match phase {
            0 => [0.0, 0.0, 2.0],
            1 => [1.5, 0.0, 0.0],
            2 => [0.0, 0.0, -2.0],
            _ => [0.0, -1.5, 0.0],
        };
        c.set_wrench(f, torque, t)?;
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

/// A force segment of a drag lasts this long, s.
const SEGMENT_S: f64 = 0.25;
/// Control period of the drags, s.
const DT: f64 = 1e-3;

/// A parameter set drawn within the ceilings and floors of `safety`.
fn random_params(rng: &mut SplitMix, safety: &SafetyConfig, method: IkMethod) -> AdmittanceParams {
    let c = &safety.ceilings;
    let f = &safety.floors;
    AdmittanceParams {
        admittance_m_per_n_s: rng.range(0.0, c.admittance_m_per_n_s),
        kp_per_s: rng.range(0.0, 50.0),
        ki_per_s2: if rng.chance(0.3) {
            rng.range(0.0, 20.0)
        } else {
            0.0
        },
        kd: rng.range(0.0, 3.0),
        speed_cap_m_per_s: rng.range(0.02, c.speed_cap_m_per_s),
        acceleration_limit_m_per_s2: rng.range(0.1, c.acceleration_limit_m_per_s2),
        deadband_n: rng.range(f.deadband_n, f.deadband_n + 8.0),
        saturation_n: rng.range(5.0, c.saturation_n),
        stale_force_timeout_s: rng.range(0.01, c.stale_force_timeout_s),
        filter_time_constant_s: rng.range(0.0, 0.2),
        axis_mask: [rng.chance(0.85), rng.chance(0.85), rng.chance(0.85)],
        ik_method: method,
        optimize: rng.chance(0.7),
        null_space_gain_per_s: rng.range(0.0, 20.0),
        joint_speed_fraction: rng.range(0.1, c.joint_speed_fraction),
        joint_limit_margin_rad: rng.range(f.joint_limit_margin_rad, 0.2),
        max_following_error_rad: rng.range(0.01, c.max_following_error_rad),
        blend_time_s: rng.range(0.0, 0.5),
        replay_stop_force_n: rng.range(5.0, c.replay_stop_force_n),
        ..AdmittanceParams::default()
    }
}

/// One random drag on the simulated arm, its command stream judged; the tick times (µs) are
/// appended to `times`.
fn judged_drag(
    robot: &Robot,
    method: IkMethod,
    seconds: f64,
    seed: u64,
    times: &mut Vec<f64>,
) -> Result<JudgeReport> {
    let mut rng = SplitMix(seed);
    let safety = SafetyConfig::default().with_zones(random_zones(&mut || rng.next_f64()))?;
    let mut params = random_params(&mut rng, &safety, method);
    let mut c = Controller::with_safety(robot.clone(), params.clone(), safety.clone())?;
    // A random start within the limits, or at them.
    let mut q0 = JointVector::zeros();
    let at_limits = rng.chance(0.25);
    for i in 0..robot.dof() {
        let (lo, hi) = (robot.min()[i], robot.max()[i]);
        q0[i] = if at_limits && rng.chance(0.6) {
            if rng.chance(0.5) { lo } else { hi }
        } else {
            rng.range(lo, hi)
        };
    }
    let mut arm = SimArm::new(robot, q0);
    let mut judge = StreamJudge::new(robot, safety.zones());
    let mut force = [0.0; 3];
    let ticks = (seconds / DT).round() as usize;
    let per_segment = (SEGMENT_S / DT).round() as usize;
    for k in 0..ticks {
        let t = k as f64 * DT;
        if k % per_segment == 0 {
            // A new pull, up to ±200 N an axis, or the hand off.
            force = if rng.chance(0.2) {
                [0.0; 3]
            } else {
                [
                    rng.range(-200.0, 200.0),
                    rng.range(-200.0, 200.0),
                    rng.range(-200.0, 200.0),
                ]
            };
            if k > 0 && rng.chance(0.3) {
                params = random_params(&mut rng, &safety, method);
                c.set_params(params.clone())?;
            }
            // Now and then a replay toward a random point (through the same envelope).
            if rng.chance(0.1) {
                c.set_tracking_target(Some([
                    rng.range(-0.7, 0.7),
                    rng.range(-0.7, 0.7),
                    rng.range(-0.2, 0.9),
                ]));
                force = [rng.range(-5.0, 5.0), 0.0, 0.0];
            } else {
                c.set_tracking_target(None);
            }
        }
        c.set_force(force, t)?;
        let start = Instant::now();
        let q_cmd = c.tick(t, black_box(arm.q())).q_command;
        times.push(start.elapsed().as_secs_f64() * 1e6);
        judge.observe(
            &q_cmd,
            DT,
            &JudgeLimits::of(
                robot,
                params.joint_limit_margin_rad,
                params.joint_speed_fraction,
                params.speed_cap_m_per_s,
            ),
        );
        arm.step(&q_cmd, DT);
    }
    Ok(*judge.report())
}

fn report_json(r: &JudgeReport) -> serde_json::Value {
    json!({
        "commands": r.commands,
        "worst_joint_speed_ratio": r.worst_joint_speed_ratio,
        "worst_joint_acceleration_ratio": r.worst_joint_acceleration_ratio,
        "worst_tool_speed_m_per_s": r.worst_tool_speed_m_per_s,
        "worst_origin_speed_m_per_s": r.worst_origin_speed_m_per_s,
        "worst_cap_ratio": r.worst_cap_ratio,
        "zone_violations": r.zone_violations,
        "worst_zone_depth_m": r.worst_zone_depth_m,
        "joint_limit_violations": r.joint_limit_violations,
        "worst_limit_excess_rad": r.worst_limit_excess_rad,
        "longest_ramp_s": r.longest_ramp_s,
    })
}

/// The safety envelope over `drags` random drags of `seconds`, judged on the command stream
/// by [`StreamJudge`] (FK of consecutive commands): every IK method in turn, random starts,
/// forces up to ±200 N an axis changed every 250 ms, random parameter changes within the
/// ceilings, random zones, now and then a replay. Ratios are over the limit in force (≤ 1
/// keeps it), the speeds over the default cap of 0.25 m/s at most.
fn safety_section(
    robot: &Robot,
    drags: usize,
    seconds: f64,
    seed: u64,
) -> Result<serde_json::Value> {
    let methods: Vec<IkMethod> = IkMethod::ALL
        .into_iter()
        .filter(|m| *m != IkMethod::Sampling || robot.planar_structure().is_some())
        .collect();
    let mut total = JudgeReport::default();
    let mut by_method: Vec<JudgeReport> = vec![JudgeReport::default(); methods.len()];
    let mut times = Vec::with_capacity(drags * (seconds / DT).round() as usize);
    let mut rng = SplitMix(seed ^ 0x5AFE_7E57);
    for d in 0..drags {
        let m = d % methods.len();
        let drag_seed = (rng.next_f64() * (1u64 << 53) as f64) as u64;
        let r = judged_drag(robot, methods[m], seconds, drag_seed, &mut times)?;
        total.merge(&r);
        by_method[m].merge(&r);
    }
    let mut per_method = serde_json::Map::new();
    for (m, r) in methods.iter().zip(&by_method) {
        per_method.insert(m.name().into(), report_json(r));
    }
    let mut v = report_json(&total);
    v["drags"] = json!(drags);
    v["drag_s"] = json!(seconds);
    v["clean"] = json!(total.clean(1e-6));
    v["tick"] = summary(times);
    v["by_method"] = serde_json::Value::Object(per_method);
    Ok(v)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn the_safety_section_judges_every_method_and_finds_the_envelope_kept() {
        let robot = Robot::paper_arm();
        let v = safety_section(&robot, 8, 1.0, 3).unwrap();
        assert_eq!(v["drags"], 8);
        assert_eq!(v["commands"], 8000);
        for m in ["augmented", "projection", "dls", "sampling"] {
            assert_eq!(v["by_method"][m]["commands"], 2000, "{m}");
        }
        assert_eq!(v["zone_violations"], 0, "{v:#}");
        assert_eq!(v["joint_limit_violations"], 0, "{v:#}");
        for key in [
            "worst_joint_speed_ratio",
            "worst_joint_acceleration_ratio",
            "worst_cap_ratio",
        ] {
            let r = v[key].as_f64().unwrap();
            assert!(r > 0.05 && r <= 1.0 + 1e-6, "{key} = {r}");
        }
        // The drags moved the arm: the judge saw speed.
        assert!(
            v["worst_tool_speed_m_per_s"].as_f64().unwrap() > 0.01,
            "{v:#}"
        );
        assert!(v["tick"]["median_us"].as_f64().unwrap() > 0.0);
    }

    /// Found on a seed the envelope was not tuned on: a tool point that started outside a
    /// keep-in cell came back toward it while the hand pulled, then its braking path curved
    /// out again past its record; braking could no longer keep the record, and the stop broke
    /// the acceleration limit 30 times over. The look-ahead now walks such braking paths.
    #[test]
    fn a_point_that_started_past_a_wall_brakes_within_the_acceleration_limits() {
        let robot = Robot::paper_arm();
        let v = safety_section(&robot, 10, 2.0, 7).unwrap();
        assert_eq!(v["clean"], true, "{v:#}");
        let r = v["by_method"]["projection"]["worst_joint_acceleration_ratio"]
            .as_f64()
            .unwrap();
        assert!(r > 0.05 && r <= 1.0 + 1e-6, "{r}");
    }
}
