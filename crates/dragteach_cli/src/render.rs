//! The `render` subcommand: an off-screen PNG of the arm at a configuration, with the hand
//! force as an arrow and, with `--safety FILE`, the safety configuration's zones drawn
//! translucent. A URDF's mesh files are read from beside it (`RobotMeshes::places`); a
//! missing or unreadable one is named once on stderr, and its link drawn as links.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Args;
use dragteach_core::{Robot, SafetyConfig};
use dragteach_render::glam::Vec3;
use dragteach_render::{
    OffscreenRenderer, RobotMeshes, add_zones, camera_for_robot, scene_for_robot_with,
};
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

/// A mesh file a description names, found beside it.
pub struct MeshFile {
    /// The name the description gives it.
    pub name: String,
    /// Where it was found.
    pub path: PathBuf,
    /// Its bytes.
    pub bytes: Vec<u8>,
}

/// The mesh files `robot` names, found where `RobotMeshes::places` says, relative to the
/// directory of the description at `path` (the working directory for a shipped arm). Each
/// one not found is said once on stderr; the names of those, as the second value.
pub fn find_mesh_files(robot: &Robot, path: Option<&Path>) -> (Vec<MeshFile>, Vec<String>) {
    let dir = path
        .and_then(Path::parent)
        .map_or_else(PathBuf::new, Path::to_path_buf);
    let mut found = Vec::new();
    let mut missing = Vec::new();
    for name in RobotMeshes::needed(robot) {
        let places = RobotMeshes::places(&name);
        match places
            .iter()
            .map(|p| dir.join(p))
            .find_map(|file| std::fs::read(&file).ok().map(|bytes| (file, bytes)))
        {
            Some((path, bytes)) => found.push(MeshFile { name, path, bytes }),
            None => {
                let looked = places
                    .iter()
                    .map(|p| dir.join(p).display().to_string())
                    .collect::<Vec<_>>()
                    .join(", ");
                eprintln!(
                    "dragteach: mesh {name:?}: not found (looked for {looked}); its link is drawn as links"
                );
                missing.push(name);
            }
        }
    }
    (found, missing)
}

/// [`find_mesh_files`], read: each one that does not read is said once on stderr too.
pub fn read_meshes(robot: &Robot, path: Option<&Path>) -> (RobotMeshes, Vec<String>) {
    let (found, mut missing) = find_mesh_files(robot, path);
    let mut meshes = RobotMeshes::default();
    for file in found {
        if let Err(e) = meshes.read(&file.name, &file.bytes) {
            eprintln!(
                "dragteach: mesh {:?}: {} ({e}); its link is drawn as links",
                file.name,
                file.path.display()
            );
            missing.push(file.name);
        }
    }
    // In the description's order.
    let order = RobotMeshes::needed(robot);
    missing.sort_by_key(|name| order.iter().position(|n| n == name));
    (meshes, missing)
}

/// Renders the scene and writes the PNG; prints
/// `{"out":..,"width":..,"height":..,"adapter":..,"render_ms":..,"meshes_missing":[..]}` on
/// stdout. `robot_path` is where the robot's description was read from, if from a file: its
/// meshes are looked for beside it.
pub fn run(robot: &Robot, robot_path: Option<&Path>, args: &RenderArgs) -> Result<ExitCode> {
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
    let (meshes, meshes_missing) = read_meshes(robot, robot_path);
    let mut scene = scene_for_robot_with(robot, &q, force, &meshes);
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
        "meshes_missing": meshes_missing,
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

    /// A URDF in a package's `urdf/` finds its `package://` mesh in the package's
    /// `meshes/`; a missing one and an unreadable one are named, the arm still drawn.
    #[test]
    fn meshes_are_read_from_beside_the_urdf_and_missing_ones_are_named() {
        let dir = std::env::temp_dir().join(format!("dragteach-meshes-{}", std::process::id()));
        std::fs::create_dir_all(dir.join("arm/urdf")).expect("temp dir");
        std::fs::create_dir_all(dir.join("arm/meshes")).expect("temp dir");
        let stl = "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 0.1 0 0\n\
                   vertex 0 0.1 0\nendloop\nendfacet\nendsolid t\n";
        std::fs::write(dir.join("arm/meshes/link.stl"), stl).expect("mesh");
        std::fs::write(dir.join("arm/meshes/bad.stl"), "solid t\nfacet nonsense").expect("mesh");
        let link = |name: &str, mesh: &str| {
            format!(
                r#"<link name="{name}"><visual><geometry><mesh filename="{mesh}"/></geometry></visual></link>"#
            )
        };
        let joint = |name: &str, parent: &str, child: &str| {
            format!(
                r#"<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>
                   <origin xyz="0 0 0.2"/><axis xyz="0 1 0"/><limit lower="-2" upper="2" velocity="1" effort="1"/></joint>"#
            )
        };
        let urdf = format!(
            r#"<robot name="arm">{}{}{}{}<link name="l3"/>{}{}{}</robot>"#,
            link("base", "package://arm/meshes/link.stl"),
            link("l1", "package://arm/meshes/link.stl"),
            link("l2", "package://arm/meshes/gone.stl"),
            link("l2b", "package://arm/meshes/bad.stl"),
            joint("j1", "base", "l1"),
            joint("j2", "l1", "l2"),
            joint("j3", "l2", "l3"),
        )
        .replace(
            r#"<link name="l3"/>"#,
            r#"<link name="l3"/><joint name="f" type="fixed"><parent link="l1"/><child link="l2b"/></joint>"#,
        );
        let path = dir.join("arm/urdf/arm.urdf");
        std::fs::write(&path, &urdf).expect("urdf");
        let robot = Robot::from_urdf(&urdf, None, Some("l3")).expect("the arm reads");
        let (meshes, missing) = read_meshes(&robot, Some(&path));
        assert!(meshes.get("package://arm/meshes/link.stl").is_some());
        assert_eq!(
            missing,
            [
                "package://arm/meshes/gone.stl",
                "package://arm/meshes/bad.stl"
            ]
        );
        let out = dir.join("arm.png");
        let args = RenderArgs {
            q: None,
            force: None,
            width: 64,
            height: 64,
            out: out.clone(),
            safety: None,
        };
        assert_eq!(
            run(&robot, Some(&path), &args).expect("render"),
            ExitCode::SUCCESS
        );
        assert!(out.exists());
        let _ = std::fs::remove_dir_all(&dir);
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
        let code = run(&Robot::paper_arm(), None, &args).expect("render");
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
        run(&robot, None, &args("plain.png", None)).expect("render");
        run(&robot, None, &args("zones.png", Some(safety.clone()))).expect("render");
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
        let e = run(&robot, None, &args("bad.png", Some(safety))).expect_err("a box needs corners");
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
        assert!(run(&Robot::paper_arm(), None, &args).is_err());
    }
}
