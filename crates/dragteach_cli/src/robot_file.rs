//! Loading the robot named by `--robot` (JSON or URDF, with `--base` and `--tip` for a URDF),
//! and `dragteach urdf`, which writes a robot as URDF or checks one.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::Args;
use dragteach_core::ik::task::rotation_error;
use dragteach_core::{JointVector, Robot};
use serde_json::json;

/// The form of a robot file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Format {
    /// A modified D-H table (`assets/robots/*.json`).
    Json,
    /// URDF.
    Urdf,
}

/// `.urdf` and `.xml` are URDF, `.json` is JSON; any other name is told by its text (XML
/// opens with `<`).
fn format_of(path: &Path, text: &str) -> Format {
    match path.extension().and_then(|e| e.to_str()) {
        Some(e) if e.eq_ignore_ascii_case("urdf") || e.eq_ignore_ascii_case("xml") => Format::Urdf,
        Some(e) if e.eq_ignore_ascii_case("json") => Format::Json,
        _ if text
            .trim_start_matches('\u{feff}')
            .trim_start()
            .starts_with('<') =>
        {
            Format::Urdf
        }
        _ => Format::Json,
    }
}

/// Loads the robot of `--robot` (JSON or URDF), or the paper's arm without one. `base` and
/// `tip` pick the chain of a URDF; they are an error with a JSON robot or none.
pub fn load_robot(path: Option<&PathBuf>, base: Option<&str>, tip: Option<&str>) -> Result<Robot> {
    let Some(path) = path else {
        if base.is_some() || tip.is_some() {
            bail!("--base and --tip pick the chain of a URDF given with --robot");
        }
        return Ok(Robot::paper_arm());
    };
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    match format_of(path, &text) {
        Format::Urdf => Robot::from_urdf(&text, base, tip)
            .with_context(|| format!("loading URDF robot {}", path.display())),
        Format::Json => {
            if base.is_some() || tip.is_some() {
                bail!(
                    "--base and --tip pick the chain of a URDF; {} is a D-H table (JSON)",
                    path.display()
                );
            }
            Robot::from_json(&text).with_context(|| format!("loading robot {}", path.display()))
        }
    }
}

/// Arguments of `dragteach urdf`.
#[derive(Debug, Args)]
pub struct UrdfArgs {
    /// Write the URDF to this file instead of standard output.
    #[arg(long, short, value_name = "FILE", conflicts_with = "check")]
    output: Option<PathBuf>,
    /// Write no URDF: check the robot instead, and print what it is as JSON (joints, limits,
    /// the tool at home, whether its chain has the D-H form and the paper's structure, and
    /// how far its written URDF reads back from it). Exit 2 on a robot that does not load.
    #[arg(long)]
    check: bool,
}

/// Configurations at which the written URDF is read back and compared.
const ROUND_TRIP_CONFIGURATIONS: usize = 100;

/// `dragteach urdf`: the robot as URDF, or its check.
pub fn run(robot: &Robot, args: &UrdfArgs) -> Result<ExitCode> {
    let text = robot.to_urdf();
    if args.check {
        let report = check(robot, &text)?;
        writeln!(std::io::stdout().lock(), "{report}")?;
        return Ok(ExitCode::SUCCESS);
    }
    match &args.output {
        Some(path) => {
            std::fs::write(path, &text).with_context(|| format!("writing {}", path.display()))?
        }
        None => std::io::stdout().lock().write_all(text.as_bytes())?,
    }
    Ok(ExitCode::SUCCESS)
}

/// What `--check` prints: the robot, and the largest FK difference of its URDF read back,
/// at home and at configurations spread through the joint box.
fn check(robot: &Robot, text: &str) -> Result<serde_json::Value> {
    let back = Robot::from_urdf(text, None, None).context("reading the written URDF back")?;
    let n = robot.dof();
    let mut position_m: f64 = 0.0;
    let mut rotation: f64 = 0.0;
    for k in 0..=ROUND_TRIP_CONFIGURATIONS {
        let q = if k == 0 {
            robot.home()
        } else {
            // A low-discrepancy sweep of the joint box (the golden ratio's multiples).
            let mut q = JointVector::zeros();
            for i in 0..n {
                let u = ((k * (i + 1)) as f64 * 0.618_033_988_749_895).fract();
                q[i] = robot.min()[i] + (robot.max()[i] - robot.min()[i]) * u;
            }
            q
        };
        let (a, b) = (robot.tool_pose(&q), back.tool_pose(&q));
        position_m = position_m.max((a.translation.vector - b.translation.vector).norm());
        let turn = rotation_error(a.rotation.matrix(), b.rotation.matrix());
        rotation = rotation.max(turn.norm());
    }
    let model = robot.model();
    let joints: Vec<_> = model
        .joints
        .iter()
        .map(|j| {
            json!({
                "name": j.name,
                "kind": j.kind.urdf_name(),
                "min": j.limits.min,
                "max": j.limits.max,
                "max_velocity": j.limits.max_velocity,
                "max_acceleration": j.limits.max_acceleration,
                "max_jerk": j.limits.max_jerk,
            })
        })
        .collect();
    let home = robot.home();
    let tool = robot.tool_pose(&home);
    let (xyz, rpy) = dragteach_core::robot::model::xyz_rpy_of(&tool);
    Ok(json!({
        "name": robot.name(),
        "joints": joints,
        "home": robot.to_vec(&home),
        "tool_at_home": {"xyz_m": xyz, "rpy_rad": rpy},
        "tool_name": model.tool_name,
        "visuals": model.visuals.len(),
        "dh_form": robot.has_dh_form(),
        "paper_structure": robot.planar_structure().is_some(),
        "urdf_round_trip": {
            "configurations": ROUND_TRIP_CONFIGURATIONS + 1,
            "max_position_error_m": position_m,
            "max_rotation_error_rad": rotation,
        },
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_format_follows_the_extension_then_the_text() {
        let p = |s: &str| PathBuf::from(s);
        assert_eq!(format_of(&p("a.URDF"), "{"), Format::Urdf);
        assert_eq!(format_of(&p("a.xml"), "{"), Format::Urdf);
        assert_eq!(format_of(&p("a.json"), "<robot/>"), Format::Json);
        assert_eq!(format_of(&p("robot"), "\u{feff}  <?xml?>"), Format::Urdf);
        assert_eq!(format_of(&p("robot"), " {\"name\":1}"), Format::Json);
    }

    #[test]
    fn base_and_tip_need_a_urdf() {
        let e = load_robot(None, Some("base"), None).expect_err("no URDF");
        assert!(e.to_string().contains("--base and --tip"), "{e:#}");
    }

    #[test]
    fn every_shipped_robot_checks_and_reads_back_to_its_fk() {
        for (name, text) in dragteach_core::robot::SHIPPED_ROBOTS {
            let robot = if name.ends_with(".json") {
                Robot::from_json(text)
            } else {
                Robot::from_urdf(text, None, None)
            }
            .unwrap_or_else(|e| panic!("{name}: {e}"));
            let report = check(&robot, &robot.to_urdf()).unwrap_or_else(|e| panic!("{name}: {e}"));
            let trip = &report["urdf_round_trip"];
            let dp = trip["max_position_error_m"].as_f64().unwrap_or(f64::NAN);
            let dr = trip["max_rotation_error_rad"].as_f64().unwrap_or(f64::NAN);
            assert!(dp < 1e-12 && dr < 1e-12, "{name}: {trip}");
            assert_eq!(
                report["joints"].as_array().map(Vec::len),
                Some(robot.dof()),
                "{name}"
            );
            assert_eq!(
                report["paper_structure"].as_bool(),
                Some(name.starts_with("schunk_4dof")),
                "{name}"
            );
        }
    }
}
