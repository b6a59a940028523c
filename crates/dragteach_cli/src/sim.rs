//! `dragteach sim`: the closed loop on the simulated arm under a force profile.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::Args;
use dragteach_bridge::record::{FileRecording, simulated_snapshot, unix_now_ns};
use dragteach_core::{Controller, Preset, Robot, SafetyConfig, SimArm, objective};

use crate::cli::MethodArg;

/// Arguments of `dragteach sim`.
#[derive(Debug, Args)]
pub struct SimArgs {
    /// Force profile: rows `t_s,fx_n,fy_n,fz_n` (a header line is allowed); each row holds
    /// until the next.
    #[arg(long, value_name = "FILE")]
    force_csv: PathBuf,
    /// Simulated time; by default the last row's time plus one second.
    #[arg(long, value_name = "D")]
    duration_s: Option<f64>,
    /// Switch configuration optimization (the null-space W term) off.
    #[arg(long)]
    no_optimize: bool,
    /// Parameter preset.
    #[arg(long, value_parser = ["default", "paper"], default_value = "default")]
    preset: String,
    /// IK step used each tick.
    #[arg(long, value_enum)]
    method: Option<MethodArg>,
    /// Safety configuration (JSON: ceilings, floors, zones; see docs/safety.md); the
    /// defaults when omitted. The parameters are fitted to it (said on stderr).
    #[arg(long, value_name = "FILE")]
    safety: Option<PathBuf>,
    /// Append the joint commands the arm was sent, `qc1_rad,…,qcN_rad`, to each row.
    #[arg(long)]
    command_columns: bool,
    /// Also write the run as MCAP, the channels of a recorded `serve` session (the state
    /// every tick, the transforms and the URDF for Foxglove); see docs/interop.md.
    #[arg(long, value_name = "OUT.mcap")]
    mcap: Option<PathBuf>,
}

/// One row of the force profile.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceRow {
    /// When the row starts to apply.
    pub t_s: f64,
    /// The force.
    pub force_n: [f64; 3],
}

/// Parses a force profile. Rows must be finite and in time order.
pub fn parse_force_csv(text: &str) -> Result<Vec<ForceRow>> {
    let mut rows: Vec<ForceRow> = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if i == 0 && fields.first().is_some_and(|f| f.parse::<f64>().is_err()) {
            continue; // header
        }
        if fields.len() != 4 {
            bail!(
                "line {}: expected t_s,fx_n,fy_n,fz_n, got {} fields",
                i + 1,
                fields.len()
            );
        }
        let mut v = [0.0; 4];
        for (x, f) in v.iter_mut().zip(&fields) {
            *x = f
                .parse::<f64>()
                .with_context(|| format!("line {}: {f:?} is not a number", i + 1))?;
            if !x.is_finite() {
                bail!("line {}: {f:?} is not finite", i + 1);
            }
        }
        if rows.last().is_some_and(|r| v[0] < r.t_s) {
            bail!("line {}: time {} goes backwards", i + 1, v[0]);
        }
        rows.push(ForceRow {
            t_s: v[0],
            force_n: [v[1], v[2], v[3]],
        });
    }
    Ok(rows)
}

/// Runs the simulation and writes the CSV to stdout.
pub fn run(robot: &Robot, args: &SimArgs) -> Result<ExitCode> {
    let text = std::fs::read_to_string(&args.force_csv)
        .with_context(|| format!("reading {}", args.force_csv.display()))?;
    let rows = parse_force_csv(&text)?;
    let safety = dragteach_bridge::safety::load(args.safety.as_deref())?;
    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    simulate(robot, args, &rows, safety, &mut out)?;
    out.flush()?;
    Ok(ExitCode::SUCCESS)
}

/// The closed loop under `rows`, as CSV into `out`.
fn simulate(
    robot: &Robot,
    args: &SimArgs,
    rows: &[ForceRow],
    safety: SafetyConfig,
    out: &mut impl Write,
) -> Result<()> {
    let duration = match args.duration_s {
        Some(d) if d.is_finite() && d >= 0.0 => d,
        Some(d) => bail!("--duration-s {d} must be a finite number >= 0"),
        None => rows.last().map_or(1.0, |r| r.t_s + 1.0),
    };
    let preset = Preset::from_name(&args.preset).unwrap_or(Preset::Default);
    let mut params = preset.params();
    params.optimize = !args.no_optimize;
    if let Some(m) = args.method {
        params.ik_method = m.into();
    }
    for line in dragteach_bridge::safety::fit(&safety, &mut params) {
        eprintln!("dragteach sim: safety: {line}");
    }
    let dt = params.period_s;
    let mut mcap = match &args.mcap {
        Some(path) => Some(
            FileRecording::create(path, robot, &params, unix_now_ns())
                .with_context(|| format!("--mcap {}", path.display()))?,
        ),
        None => None,
    };
    let mut controller = Controller::with_safety(robot.clone(), params, safety)?;
    let mut arm = SimArm::new(robot, robot.home());
    // For the paper's arm: t_s,q1_rad,q2_rad,q3_rad,q4_rad,x_m,y_m,z_m,fx_n,fy_n,fz_n,w
    // (then qc1_rad,…,qc4_rad with --command-columns).
    write!(out, "t_s")?;
    for i in 1..=robot.dof() {
        write!(out, ",q{i}_rad")?;
    }
    write!(out, ",x_m,y_m,z_m,fx_n,fy_n,fz_n,w")?;
    if args.command_columns {
        for i in 1..=robot.dof() {
            write!(out, ",qc{i}_rad")?;
        }
    }
    writeln!(out)?;
    let steps = (duration / dt).round() as u64;
    let mut next_row = 0;
    let mut force = [0.0; 3];
    for k in 0..=steps {
        let t = k as f64 * dt;
        while next_row < rows.len() && rows[next_row].t_s <= t + 1e-12 {
            force = rows[next_row].force_n;
            next_row += 1;
        }
        controller.set_force(force, t)?;
        let output = *controller.tick(t, arm.q());
        let q_cmd = output.q_command;
        let q = *arm.q();
        if let Some(m) = &mut mcap {
            m.tick(&simulated_snapshot(t, &output, &q, robot.dof()))
                .context("writing --mcap")?;
        }
        let p = robot.fk(&q);
        write!(out, "{t:.3}")?;
        for i in 0..robot.dof() {
            write!(out, ",{:.9}", q[i])?;
        }
        write!(
            out,
            ",{:.9},{:.9},{:.9},{},{},{},{:.9}",
            p.x,
            p.y,
            p.z,
            force[0],
            force[1],
            force[2],
            objective::w(robot, &q)
        )?;
        if args.command_columns {
            for i in 0..robot.dof() {
                write!(out, ",{:.9}", q_cmd[i])?;
            }
        }
        writeln!(out)?;
        arm.step(&q_cmd, dt);
    }
    if let Some(m) = mcap {
        m.finish().context("ending --mcap")?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn force_csv_accepts_a_header_and_rejects_bad_rows() {
        let rows = parse_force_csv("t_s,fx_n,fy_n,fz_n\n0,10,0,0\n0.5,0,0,0\n").expect("valid");
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[0].force_n, [10.0, 0.0, 0.0]);
        assert!(parse_force_csv("0,1,2\n").is_err());
        assert!(parse_force_csv("0,1,2,nan\n").is_err());
        assert!(parse_force_csv("1,0,0,0\n0.5,0,0,0\n").is_err());
    }

    fn args(command_columns: bool) -> SimArgs {
        SimArgs {
            force_csv: PathBuf::new(),
            duration_s: Some(0.8),
            no_optimize: false,
            preset: "default".into(),
            method: None,
            safety: None,
            command_columns,
            mcap: None,
        }
    }

    fn table(csv: &str) -> Vec<Vec<f64>> {
        csv.lines()
            .skip(1)
            .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
            .collect()
    }

    #[test]
    fn command_columns_append_the_commands_the_arm_followed() {
        let robot = Robot::paper_arm();
        let rows = parse_force_csv("0,15,5,-3\n0.3,-25,10,0\n0.6,0,0,0\n").unwrap();
        let run = |command_columns| {
            let mut out = Vec::new();
            simulate(
                &robot,
                &args(command_columns),
                &rows,
                SafetyConfig::default(),
                &mut out,
            )
            .unwrap();
            String::from_utf8(out).unwrap()
        };
        let plain = run(false);
        let with = run(true);
        assert_eq!(
            plain.lines().next(),
            Some("t_s,q1_rad,q2_rad,q3_rad,q4_rad,x_m,y_m,z_m,fx_n,fy_n,fz_n,w")
        );
        assert_eq!(
            with.lines().next(),
            Some(
                "t_s,q1_rad,q2_rad,q3_rad,q4_rad,x_m,y_m,z_m,fx_n,fy_n,fz_n,w,\
                 qc1_rad,qc2_rad,qc3_rad,qc4_rad"
            )
        );
        // Otherwise unchanged: each row is the plain row with four numbers appended.
        assert_eq!(plain.lines().count(), 802);
        for (p, w) in plain.lines().zip(with.lines()).skip(1) {
            let rest = w.strip_prefix(p).unwrap();
            assert_eq!(rest.matches(',').count(), 4, "{rest}");
        }
        // The appended columns are what the arm was sent: the simulated arm of the next row
        // moved toward them by its first-order lag (1 − e^(−dt/τ)), within its speed limit.
        let t = table(&with);
        let k = 1.0 - (-1e-3 / dragteach_core::sim_arm::DEFAULT_TIME_CONSTANT_S).exp();
        let mut lead: f64 = 0.0;
        for w in t.windows(2) {
            for i in 0..4 {
                let (q, qc, next) = (w[0][1 + i], w[0][12 + i], w[1][1 + i]);
                let max_step = robot.max_velocity()[i] * 1e-3;
                let expected = (q + ((qc - q) * k).clamp(-max_step, max_step))
                    .clamp(robot.min()[i], robot.max()[i]);
                assert!(
                    (next - expected).abs() < 1e-8,
                    "t = {}: joint {i} went to {next}, its command {qc} says {expected}",
                    w[0][0]
                );
                lead = lead.max((qc - q).abs());
            }
        }
        assert!(lead > 1e-3, "the commands led the arm: {lead}");
    }

    /// The fastest the commanded tool point moved from row to row, m/s.
    fn fastest_command(robot: &Robot, csv: &str) -> f64 {
        let t = table(csv);
        let tool = |r: &Vec<f64>| {
            let q = robot.joints_from_slice(&r[12..16]).unwrap();
            robot.fk(&q)
        };
        t.windows(2)
            .map(|w| (tool(&w[1]) - tool(&w[0])).norm() / (w[1][0] - w[0][0]))
            .fold(0.0, f64::max)
    }

    #[test]
    fn mcap_holds_every_tick_of_the_simulation_and_its_rows_agree() {
        let robot = Robot::paper_arm();
        let rows = parse_force_csv("0,15,5,-3\n0.3,-25,10,0\n").unwrap();
        let path = std::env::temp_dir().join(format!("dragteach-sim-{}.mcap", std::process::id()));
        let mut a = args(false);
        a.mcap = Some(path.clone());
        let mut out = Vec::new();
        simulate(&robot, &a, &rows, SafetyConfig::default(), &mut out).unwrap();
        let csv = table(&String::from_utf8(out).unwrap());
        let bytes = std::fs::read(&path).unwrap();
        let _ = std::fs::remove_file(&path);
        let mut states = Vec::new();
        let mut topics = std::collections::BTreeSet::new();
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            topics.insert(m.channel.topic.clone());
            if m.channel.topic == "/dragteach/state" {
                let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
                states.push(v);
            }
        }
        for t in [
            "/robot_description",
            "/tf",
            "/dragteach/tool_pose",
            "/dragteach/force",
        ] {
            assert!(topics.contains(t), "{t}: {topics:?}");
        }
        // One state a row (a tick), and the joints of each are the row's.
        assert_eq!(states.len(), csv.len());
        for (s, row) in states.iter().zip(&csv) {
            assert!((s["t_s"].as_f64().unwrap() - row[0]).abs() < 1e-9);
            for i in 0..4 {
                let q = s["q_rad"][i].as_f64().unwrap();
                assert!((q - row[1 + i]).abs() < 1e-8, "{q} vs {}", row[1 + i]);
            }
        }
    }

    #[test]
    fn a_safety_configuration_bounds_the_commands_of_the_simulation() {
        let robot = Robot::paper_arm();
        let rows = parse_force_csv("0,0,40,0\n").unwrap();
        let run = |safety: SafetyConfig| {
            let mut out = Vec::new();
            simulate(&robot, &args(true), &rows, safety, &mut out).unwrap();
            String::from_utf8(out).unwrap()
        };
        let open = fastest_command(&robot, &run(SafetyConfig::default()));
        let capped = SafetyConfig::from_json(r#"{"ceilings":{"speed_cap_m_per_s":0.05}}"#).unwrap();
        let slow = fastest_command(&robot, &run(capped));
        assert!(open > 0.2, "the default cap lets it reach {open} m/s");
        assert!(
            slow > 0.04 && slow <= 0.05 * (1.0 + 1e-6),
            "under a ceiling of 0.05 m/s: {slow} m/s"
        );
    }
}
