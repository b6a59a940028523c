//! `dragteach sim`: the closed loop on the simulated arm under a force profile.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::Args;
use dragteach_core::{Controller, Preset, Robot, SimArm, objective};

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
    let dt = params.period_s;
    let mut controller = Controller::new(robot.clone(), params)?;
    let mut arm = SimArm::new(robot, robot.home());
    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    // For the paper's arm: t_s,q1_rad,q2_rad,q3_rad,q4_rad,x_m,y_m,z_m,fx_n,fy_n,fz_n,w
    write!(out, "t_s")?;
    for i in 1..=robot.dof() {
        write!(out, ",q{i}_rad")?;
    }
    writeln!(out, ",x_m,y_m,z_m,fx_n,fy_n,fz_n,w")?;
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
        let q_cmd = controller.tick(t, arm.q()).q_command;
        let q = *arm.q();
        let p = robot.fk(&q);
        write!(out, "{t:.3}")?;
        for i in 0..robot.dof() {
            write!(out, ",{:.9}", q[i])?;
        }
        writeln!(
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
        arm.step(&q_cmd, dt);
    }
    out.flush()?;
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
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
}
