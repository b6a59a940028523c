//! The `render` subcommand: an off-screen PNG of the arm at a configuration, with the hand
//! force as an arrow and, with `--safety FILE`, the safety configuration's zones drawn
//! translucent.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Args;
use dragteach_core::{Robot, SafetyConfig};
use dragteach_render::glam::Vec3;
use dragteach_render::{OffscreenRenderer, add_zones, camera_for_robot, scene_for_robot};
use serde_json::json;

/// Arguments of `dragteach render`.
#[derive(Debug, Args)]
pub struct RenderArgs {
    /// Joint angles in radians, base first (the robot's home pose when omitted).
    #[arg(long, value_name = "Q1,Q2,..", allow_hyphen_values = true)]
    q: Option<String>,
    /// Hand force at the tool in newtons, base frame, drawn as an arrow.
    #[arg(long, value_name = "FX,FY,FZ", allow_hyphen_values = true)]
    force: Option<String>,
    /// Image width in pixels.
    #[arg(long, default_value_t = 1024)]
    width: u32,
    /// Image height in pixels.
    #[arg(long, default_value_t = 768)]
    height: u32,
    /// The PNG to write.
    #[arg(long, value_name = "FILE.png")]
    out: PathBuf,
    /// A safety configuration (JSON, as `serve --safety` reads): its keep-in and keep-out
    /// boxes and floors are drawn translucent.
    #[arg(long, value_name = "FILE.json")]
    safety: Option<PathBuf>,
}

/// Parses `fx,fy,fz` (newtons).
fn parse_force(text: &str) -> Result<Vec3> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        bail!("expected FX,FY,FZ, got {} fields", parts.len());
    }
    let mut f = [0f32; 3];
    for (v, s) in f.iter_mut().zip(&parts) {
        *v = s
            .parse::<f32>()
            .with_context(|| format!("{s:?} is not a number"))?;
        if !v.is_finite() {
            bail!("{s:?} is not a finite number");
        }
    }
    Ok(Vec3::from_array(f))
}

/// Renders the scene and writes the PNG; prints
/// `{"out":..,"width":..,"height":..,"adapter":..,"render_ms":..}` on stdout.
pub fn run(robot: &Robot, args: &RenderArgs) -> Result<ExitCode> {
    let q = match &args.q {
        Some(text) => crate::cli::parse_joints(robot, text).context("--q")?,
        None => robot.home(),
    };
    let force = args
        .force
        .as_deref()
        .map(parse_force)
        .transpose()
        .context("--force")?;
    let mut scene = scene_for_robot(robot, &q, force);
    if let Some(path) = &args.safety {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let safety =
            SafetyConfig::from_json(&text).with_context(|| format!("{}", path.display()))?;
        add_zones(&mut scene, safety.zone_specs());
    }
    let camera = camera_for_robot(robot);
    let mut renderer = OffscreenRenderer::new()?;
    let start = Instant::now();
    let image = renderer.render(&scene, &camera, args.width, args.height)?;
    let render_ms = start.elapsed().as_secs_f64() * 1e3;
    image
        .save(&args.out)
        .with_context(|| format!("writing {}", args.out.display()))?;
    let line = json!({
        "out": args.out.display().to_string(),
        "width": args.width,
        "height": args.height,
        "adapter": renderer.adapter_info().name,
        "render_ms": render_ms,
    });
    println!("{line}");
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;
    use dragteach_render::image;

    #[test]
    fn force_parses_three_finite_numbers() {
        let f = parse_force("1.5, -2,3e1").expect("valid");
        assert_eq!(f, Vec3::new(1.5, -2.0, 30.0));
        assert!(parse_force("1,2").is_err());
        assert!(parse_force("1,2,x").is_err());
        assert!(parse_force("1,2,inf").is_err());
    }

    /// Needs a graphics adapter (CI: the CPU Vulkan driver); fails without one.
    #[test]
    fn render_writes_a_png_of_the_requested_size() {
        let dir = std::env::temp_dir().join(format!("dragteach-render-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let out = dir.join("arm.png");
        let args = RenderArgs {
            q: Some("0,0.5,-0.5,0".to_owned()),
            force: Some("0,0,-10".to_owned()),
            width: 128,
            height: 64,
            out: out.clone(),
            safety: None,
        };
        let code = run(&Robot::paper_arm(), &args).expect("render");
        assert_eq!(code, ExitCode::SUCCESS);
        let image = image::open(&out).expect("a PNG").to_rgba8();
        assert_eq!(image.dimensions(), (128, 64));
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// `--safety` draws the zones: a keep-out box over the empty space beside the arm turns
    /// those pixels red; a bad file is an error naming it.
    #[test]
    fn render_with_safety_draws_the_zones() {
        let dir =
            std::env::temp_dir().join(format!("dragteach-render-safety-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let safety = dir.join("safety.json");
        std::fs::write(
            &safety,
            r#"{"zones": [{"name": "fixture", "kind": "keep_out",
                "min_m": [0.3, -0.5, 0.0], "max_m": [0.55, -0.25, 0.3]}]}"#,
        )
        .expect("write");
        let args = |out: &str, safety: Option<PathBuf>| RenderArgs {
            q: None,
            force: None,
            width: 320,
            height: 256,
            out: dir.join(out),
            safety,
        };
        let robot = Robot::paper_arm();
        run(&robot, &args("plain.png", None)).expect("render");
        run(&robot, &args("zones.png", Some(safety.clone()))).expect("render");
        let plain = image::open(dir.join("plain.png"))
            .expect("a PNG")
            .to_rgba8();
        let zones = image::open(dir.join("zones.png"))
            .expect("a PNG")
            .to_rgba8();
        let camera = camera_for_robot(&robot);
        let px = camera
            .world_to_pixel(Vec3::new(0.425, -0.375, 0.28), 320.0, 256.0)
            .expect("in view");
        let redness = |p: [u8; 4]| i32::from(p[0]) - (i32::from(p[1]) + i32::from(p[2])) / 2;
        let (a, b) = (
            zones.get_pixel(px.x as u32, px.y as u32).0,
            plain.get_pixel(px.x as u32, px.y as u32).0,
        );
        assert!(redness(a) > redness(b) + 25, "{a:?} against {b:?}");
        std::fs::write(&safety, r#"{"zones": [{"kind": "keep_out"}]}"#).expect("write");
        let e = run(&robot, &args("bad.png", Some(safety))).expect_err("a box needs corners");
        assert!(format!("{e:#}").contains("safety.json"), "{e:#}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_wrong_joint_count_is_an_error() {
        let args = RenderArgs {
            q: Some("0,0".to_owned()),
            force: None,
            width: 64,
            height: 64,
            out: PathBuf::from("unused.png"),
            safety: None,
        };
        assert!(run(&Robot::paper_arm(), &args).is_err());
    }
}
