//! Argument parsing and the `fk` and `ik` subcommands.

use std::io::{BufRead, Write};
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand, ValueEnum};
use dragteach_core::ik::{IkMethod, IkOptions, IkSolution, IkStatus};
use dragteach_core::{JointVector, Robot, Vec3, objective};
use serde_json::json;

/// Teach a redundant robot arm by dragging it.
#[derive(Debug, Parser)]
#[command(name = "dragteach", version, about)]
pub struct Cli {
    /// Robot description: URDF (`.urdf`, `.xml`, or text that opens with `<`) or a modified
    /// D-H table (JSON); the paper's arm when omitted.
    #[arg(long, global = true, value_name = "FILE")]
    robot: Option<PathBuf>,
    /// The URDF link the chain starts from: the root when omitted.
    #[arg(long, global = true, value_name = "LINK")]
    base: Option<String>,
    /// The URDF link the chain ends at: the link of `<dragteach:tool>` or the only leaf below
    /// the base when omitted (several leaves are an error that names them).
    #[arg(long, global = true, value_name = "LINK")]
    tip: Option<String>,
    #[command(subcommand)]
    command: Command,
}

/// IK methods as named on the command line.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum MethodArg {
    /// Augmented-Jacobian Newton with joint-limit avoidance.
    Augmented,
    /// Gradient projection.
    Projection,
    /// Damped least squares.
    Dls,
    /// The paper's geometric IK with ε sampled.
    Sampling,
}

impl From<MethodArg> for IkMethod {
    fn from(m: MethodArg) -> Self {
        match m {
            MethodArg::Augmented => IkMethod::Augmented,
            MethodArg::Projection => IkMethod::Projection,
            MethodArg::Dls => IkMethod::Dls,
            MethodArg::Sampling => IkMethod::Sampling,
        }
    }
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Forward kinematics: prints {"position_m":[x,y,z],"w":W}.
    #[command(allow_negative_numbers = true)]
    Fk {
        /// Joint angles in radians, base first.
        #[arg(required = true, value_name = "Q")]
        q: Vec<f64>,
    },
    /// Inverse kinematics of a point, or with `--rpy` or `--quat` of the tool frame's full
    /// pose (arms of six joints or more); exit 0 when converged, 1 when not, 2 on bad input.
    #[command(allow_negative_numbers = true)]
    Ik {
        /// Target x, y, z in metres (omit with --batch).
        #[arg(value_name = "XYZ", num_args = 3, required_unless_present = "batch")]
        target: Vec<f64>,
        /// The tool frame's orientation as roll, pitch, yaw about the base's fixed x, y, z
        /// axes (URDF's `rpy`), radians: the full pose is solved.
        #[arg(long, num_args = 3, value_names = ["R", "P", "Y"], conflicts_with_all = ["quat", "batch"])]
        rpy: Option<Vec<f64>>,
        /// The tool frame's orientation as a quaternion w, x, y, z (normalized): the full pose
        /// is solved.
        #[arg(long, num_args = 4, value_names = ["W", "X", "Y", "Z"], conflicts_with = "batch")]
        quat: Option<Vec<f64>>,
        /// Method.
        #[arg(long, value_enum, default_value = "augmented")]
        method: MethodArg,
        /// Start from this configuration (comma-separated radians).
        #[arg(long, value_name = "Q1,Q2,..", allow_hyphen_values = true)]
        from: Option<String>,
        /// Read lines on stdin and write one JSON line per input line: `x,y,z` a point,
        /// `x,y,z,roll,pitch,yaw` or `x,y,z,w,qx,qy,qz` a full pose.
        #[arg(long, conflicts_with = "target")]
        batch: bool,
    },
    /// Closed-loop simulation at 1 kHz from the home pose under a force profile; CSV out.
    Sim(crate::sim::SimArgs),
    /// Measures every IK method and the controller tick; prints JSON.
    Bench(crate::bench::BenchArgs),
    /// Serves the web page and a WebSocket, reads the force sensor and drives the arm at 1 kHz.
    // Boxed: its many options make it far larger than the other commands.
    Serve(Box<crate::serve::ServeArgs>),
    /// Renders the arm at a configuration into a PNG, off-screen; prints JSON.
    Render(crate::render::RenderArgs),
    /// Writes the robot (`--robot`, or the paper's arm) as URDF with dragteach's elements, or
    /// with `--check` prints what it is as JSON.
    Urdf(crate::robot_file::UrdfArgs),
}

/// Parses `a,b,c` into a joint vector of the robot's length.
pub fn parse_joints(robot: &Robot, text: &str) -> Result<JointVector> {
    let values: Vec<f64> = text
        .split(',')
        .map(|s| {
            s.trim()
                .parse::<f64>()
                .with_context(|| format!("{s:?} is not a number"))
        })
        .collect::<Result<_>>()?;
    Ok(robot.joints_from_slice(&values)?)
}

fn parse_point(line: &str) -> Result<Vec3> {
    let parts: Vec<&str> = line.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        bail!("expected x,y,z, got {} fields", parts.len());
    }
    let mut p = [0.0; 3];
    for (v, s) in p.iter_mut().zip(&parts) {
        *v = s
            .parse::<f64>()
            .with_context(|| format!("{s:?} is not a number"))?;
        if !v.is_finite() {
            bail!("{s:?} is not a finite number");
        }
    }
    Ok(Vec3::new(p[0], p[1], p[2]))
}

fn solution_json(robot: &Robot, s: &IkSolution) -> serde_json::Value {
    let mut v = json!({
        "q_rad": robot.to_vec(&s.q),
        "position_error_m": s.position_error_m,
        "w": s.w,
        "iterations": s.iterations,
        "converged": s.converged,
    });
    if let IkStatus::Unreachable { closest_m } = s.status {
        v["closest_m"] = json!(closest_m);
    }
    v
}

/// Parses the arguments and runs; the exit code follows the subcommand's contract.
pub fn run() -> ExitCode {
    let cli = Cli::parse();
    match dispatch(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("dragteach: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn dispatch(cli: Cli) -> Result<ExitCode> {
    let robot =
        crate::robot_file::load_robot(cli.robot.as_ref(), cli.base.as_deref(), cli.tip.as_deref())?;
    let stdout = std::io::stdout();
    match cli.command {
        Command::Fk { q } => {
            let q = robot.joints_from_slice(&q)?;
            let p = robot.fk(&q);
            let line = json!({"position_m": [p.x, p.y, p.z], "w": objective::w(&robot, &q)});
            writeln!(stdout.lock(), "{line}")?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Ik {
            target,
            rpy,
            quat,
            method,
            from,
            batch,
        } => {
            let mut options = IkOptions::new(method.into());
            if let Some(from) = from {
                let q = parse_joints(&robot, &from).context("--from")?;
                robot.check_limits(&q).context("--from")?;
                options = options.from_configuration(q);
            }
            if batch {
                return run_batch(&robot, &options, method);
            }
            if rpy.is_some() || quat.is_some() {
                let pose = crate::pose_ik::pose_of(
                    [target[0], target[1], target[2]],
                    rpy.as_deref(),
                    quat.as_deref(),
                )?;
                let pose_options = crate::pose_ik::options(method, options.from)?;
                let (line, converged) = crate::pose_ik::solve(&robot, &pose, &pose_options)?;
                writeln!(stdout.lock(), "{line}")?;
                return Ok(if converged {
                    ExitCode::SUCCESS
                } else {
                    ExitCode::from(1)
                });
            }
            let p = Vec3::new(target[0], target[1], target[2]);
            let solution = robot.solve_ik(&p, &options)?;
            writeln!(stdout.lock(), "{}", solution_json(&robot, &solution))?;
            Ok(if solution.converged {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(1)
            })
        }
        Command::Sim(args) => crate::sim::run(&robot, &args),
        Command::Bench(args) => crate::bench::run(&robot, &args),
        Command::Serve(args) => crate::serve::run(&robot, cli.robot.as_deref(), *args),
        Command::Render(args) => crate::render::run(&robot, cli.robot.as_deref(), &args),
        Command::Urdf(args) => crate::robot_file::run(&robot, &args),
    }
}

fn run_batch(robot: &Robot, options: &IkOptions, method: MethodArg) -> Result<ExitCode> {
    let stdin = std::io::stdin();
    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    let mut all_converged = true;
    for line in stdin.lock().lines() {
        let line = line.context("reading stdin")?;
        let result = crate::pose_ik::parse_pose_line(&line).and_then(|pose| match pose {
            Some(pose) => {
                let pose_options = crate::pose_ik::options(method, options.from)?;
                crate::pose_ik::solve(robot, &pose, &pose_options)
            }
            None => {
                let s = parse_point(&line).and_then(|p| Ok(robot.solve_ik(&p, options)?))?;
                Ok((solution_json(robot, &s), s.converged))
            }
        });
        match result {
            Ok((json, converged)) => {
                all_converged &= converged;
                writeln!(out, "{json}")?;
            }
            Err(e) => {
                all_converged = false;
                writeln!(out, "{}", json!({"error": format!("{e:#}")}))?;
            }
        }
    }
    out.flush()?;
    Ok(if all_converged {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
