//! Full-pose IK (and, for comparison, position IK) on the shipped arms of six joints or
//! more, with the augmented Jacobian generalized to any redundancy (`ik::pose`): for each
//! set of targets, the share solved (within 1e-6 m and 1e-6 rad and within the limits) and
//! the time per solve, median and p99, microseconds.
//!
//! Targets: the tool pose at joints drawn uniformly within the limits (`uniform`); at
//! joints drawn within 3 % of the range from a limit for half the joints (`near limits`); at
//! the tenth of ten times as many uniform draws whose task Jacobian has the smallest
//! singular value (`near singular`).
//!
//! Then W against the best of 200 single starts from random joints (the Newton solve, one
//! start each) on the first 200 uniform targets: the share within 5 % of it. An arm with
//! the closed form (`Robot::has_closed_form_pose`, the Panda) is solved by it.
//!
//! `cargo run --release -p dragteach_core --example pose_ik [targets] [seed]`

use std::hint::black_box;
use std::time::Instant;

use dragteach_core::ik::pose::PoseOptions;
use dragteach_core::ik::task::Task;
use dragteach_core::random::SplitMix;
use dragteach_core::robot::SHIPPED_ROBOTS;
use dragteach_core::{JointVector, Robot};

/// A configuration within the limits with about half its joints within 3 % of a limit.
fn near_limits(rng: &mut SplitMix, robot: &Robot) -> JointVector {
    let mut q = rng.configuration(robot);
    for i in 0..robot.dof() {
        if rng.next_f64() < 0.5 {
            let (lo, hi) = (robot.min()[i], robot.max()[i]);
            let d = 0.03 * (hi - lo) * rng.next_f64();
            q[i] = if rng.next_f64() < 0.5 { lo + d } else { hi - d };
        }
    }
    q
}

fn smallest_singular_value(robot: &Robot, task: &Task, q: &JointVector) -> f64 {
    let chain = robot.chain(q);
    let j = task.jacobian(&chain);
    let m = task.dimension();
    let jm = j.rows(0, m).columns(0, robot.dof()).into_owned();
    jm.singular_values().min()
}

/// W of the solve against the best W of 200 single starts from random joints.
fn w_against_restarts(
    robot: &Robot,
    task_of: &dyn Fn(&JointVector) -> Task,
    qs: &[JointVector],
    seed: u64,
) {
    let mut rng = SplitMix(seed ^ 0xBE57);
    let (mut within, mut compared) = (0usize, 0usize);
    for q in qs {
        let task = task_of(q);
        let Ok(s) = robot.solve_task_ik(&task, &PoseOptions::default()) else {
            continue;
        };
        let mut best = f64::INFINITY;
        for _ in 0..200 {
            let single = PoseOptions {
                from: Some(rng.configuration(robot)),
                max_starts: 1,
                closed_form: false,
                ..PoseOptions::default()
            };
            if let Ok(r) = robot.solve_task_ik(&task, &single)
                && r.converged
            {
                best = best.min(r.w);
            }
        }
        if s.converged && best.is_finite() {
            compared += 1;
            within += usize::from(s.w <= 1.05 * best);
        }
    }
    println!(
        "{:18} W within 5 % of the best of 200 restarts on {:.1} % of {compared} targets",
        robot.name(),
        100.0 * within as f64 / compared.max(1) as f64
    );
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let n: usize = args
        .next()
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(10_000);
    let seed: u64 = args.next().map(|s| s.parse()).transpose()?.unwrap_or(7);
    println!("{n} targets a set, seed {seed}");
    for (file, text) in SHIPPED_ROBOTS {
        let robot = if file.ends_with(".json") {
            Robot::from_json(text)?
        } else {
            Robot::from_urdf(text, None, None)?
        };
        for pose in [true, false] {
            if pose && robot.dof() < 6 {
                continue;
            }
            if !pose && robot.planar_structure().is_some() {
                continue; // the paper's arm: `arms_ik` and `dragteach bench` measure it
            }
            let task_of = |q: &JointVector| {
                if pose {
                    Task::Pose(robot.tool_pose(q))
                } else {
                    Task::Position(robot.fk(q))
                }
            };
            let mut rng = SplitMix(seed);
            let uniform: Vec<JointVector> = (0..n).map(|_| rng.configuration(&robot)).collect();
            let limits: Vec<JointVector> = (0..n).map(|_| near_limits(&mut rng, &robot)).collect();
            let mut many: Vec<(f64, JointVector)> = (0..10 * n)
                .map(|_| {
                    let q = rng.configuration(&robot);
                    (smallest_singular_value(&robot, &task_of(&q), &q), q)
                })
                .collect();
            many.sort_by(|a, b| a.0.total_cmp(&b.0));
            let singular: Vec<JointVector> = many.into_iter().take(n).map(|(_, q)| q).collect();
            for (set, qs) in [
                ("uniform", &uniform),
                ("near limits", &limits),
                ("near singular", &singular),
            ] {
                let options = PoseOptions::default();
                let mut times = Vec::with_capacity(n);
                let (mut solved, mut iterations, mut starts) = (0usize, 0usize, 0usize);
                for q in qs {
                    let task = task_of(q);
                    let t0 = Instant::now();
                    let s = robot.solve_task_ik(black_box(&task), &options)?;
                    times.push(t0.elapsed().as_secs_f64() * 1e6);
                    let ok = s.converged
                        && s.position_error_m <= 1e-6
                        && s.orientation_error_rad <= 1e-6
                        && robot.within_limits(&s.q);
                    // Judged on the FK of the answer, not on the solver's own figures.
                    let back = robot.tool_pose(&s.q);
                    let want = task_of(q);
                    let dp = (back.translation.vector - want.position()).norm();
                    let ok = ok && dp <= 1e-6;
                    solved += usize::from(ok);
                    iterations += s.iterations;
                    starts += s.starts;
                }
                times.sort_by(f64::total_cmp);
                if set == "uniform" {
                    w_against_restarts(&robot, &task_of, &qs[..qs.len().min(200)], seed);
                }
                println!(
                    "{file:18} {:8} {set:13} solved {:7.3} %  median {:7.1} µs  p99 {:8.1} µs  \
                     iterations {:5.1}  starts {:4.2}",
                    if pose { "pose" } else { "position" },
                    100.0 * solved as f64 / n as f64,
                    percentile(&times, 0.5),
                    percentile(&times, 0.99),
                    iterations as f64 / n as f64,
                    starts as f64 / n as f64,
                );
            }
        }
    }
    Ok(())
}
