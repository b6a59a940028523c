//! Golden-image tests: fixed scenes rendered off-screen and compared with the reference PNGs
//! in `tests/golden/` at the workspace root, under the tolerance of
//! `dragteach_render::image_compare` (ꟻLIP).
//!
//! - A failing test writes `<name>-actual.png` and `<name>-difference.png` next to the
//!   reference (both gitignored).
//! - `UPDATE_GOLDEN=1 cargo test -p dragteach_render --test golden` rewrites the references.
//! - They render on a CPU adapter (lavapipe or llvmpipe) even where a GPU is present, so
//!   the pixels do not depend on the machine. Without one they fail, naming the package to
//!   install: they never skip. CI installs the CPU Vulkan driver (`mesa-vulkan-drivers`).

use std::path::PathBuf;
use std::sync::{Mutex, OnceLock};

use dragteach_core::{JointVector, Robot};
use dragteach_render::image_compare::{compare, difference_image};
use dragteach_render::{
    AdapterChoice, ArmLook, Camera, Ghost, OffscreenRenderer, RobotMeshes, Scene, ToolPath,
    ZoneBox, add_zones, arm_pose, camera_for_robot, scene_for_robot, scene_for_robot_with,
    vec3_from,
};
use glam::Vec3;
use image::RgbaImage;

/// Image size: a width that is a multiple of 64 (no row padding to get wrong silently),
/// small enough to keep the references a few tens of kilobytes each.
const WIDTH: u32 = 320;
const HEIGHT: u32 = 256;

fn golden_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../tests/golden")
}

/// One renderer for the whole test binary: the tests share a device (and its set-up cost).
fn renderer() -> &'static Mutex<OffscreenRenderer> {
    static RENDERER: OnceLock<Result<Mutex<OffscreenRenderer>, String>> = OnceLock::new();
    let result = RENDERER.get_or_init(|| {
        OffscreenRenderer::with_options(AdapterChoice::Software, dragteach_render::IMAGE_FORMAT)
            .map(Mutex::new)
            .map_err(|e| e.to_string())
    });
    match result {
        Ok(r) => r,
        // The error names the package to install.
        Err(e) => panic!("golden tests need a CPU graphics adapter (lavapipe or llvmpipe): {e}"),
    }
}

fn render(scene: &Scene, camera: &Camera) -> RgbaImage {
    let mut r = renderer().lock().unwrap_or_else(|e| e.into_inner());
    r.render(scene, camera, WIDTH, HEIGHT)
        .unwrap_or_else(|e| panic!("rendering failed: {e}"))
}

fn paper_arm_at(q: &[f64]) -> (Robot, JointVector) {
    let robot = Robot::paper_arm();
    let q = robot.joints_from_slice(q).expect("four joint values");
    (robot, q)
}

fn robot_scene(q: &[f64], force_n: Option<Vec3>) -> (Scene, Camera) {
    let (robot, q) = paper_arm_at(q);
    (
        scene_for_robot(&robot, &q, force_n),
        camera_for_robot(&robot),
    )
}

/// Compares with `tests/golden/<name>.png`, or rewrites it under `UPDATE_GOLDEN=1`.
fn check_golden(name: &str, actual: &RgbaImage) {
    let dir = golden_dir();
    let reference_path = dir.join(format!("{name}.png"));
    let actual_path = dir.join(format!("{name}-actual.png"));
    let difference_path = dir.join(format!("{name}-difference.png"));
    if std::env::var_os("UPDATE_GOLDEN").is_some_and(|v| v != "0") {
        std::fs::create_dir_all(&dir).expect("create tests/golden");
        save_small_png(actual, &reference_path);
        let _ = std::fs::remove_file(&actual_path);
        let _ = std::fs::remove_file(&difference_path);
        return;
    }
    let reference = match image::open(&reference_path) {
        Ok(img) => img.to_rgba8(),
        Err(e) => {
            actual.save(&actual_path).expect("write the actual image");
            panic!(
                "no reference {} ({e}); wrote {}. Run with UPDATE_GOLDEN=1 to accept it.",
                reference_path.display(),
                actual_path.display()
            );
        }
    };
    let comparison = compare(actual, &reference);
    if comparison.passes() {
        let _ = std::fs::remove_file(&actual_path);
        let _ = std::fs::remove_file(&difference_path);
        return;
    }
    actual.save(&actual_path).expect("write the actual image");
    difference_image(actual, &reference)
        .save(&difference_path)
        .expect("write the difference image");
    panic!(
        "{name}: {comparison}; see {} and {}",
        actual_path.display(),
        difference_path.display()
    );
}

/// Writes a PNG at the best compression, to keep the references small in the repository.
fn save_small_png(image: &RgbaImage, path: &std::path::Path) {
    use image::ImageEncoder;
    use image::codecs::png::{CompressionType, FilterType, PngEncoder};
    let file = std::fs::File::create(path).expect("create the reference");
    PngEncoder::new_with_quality(
        std::io::BufWriter::new(file),
        CompressionType::Best,
        FilterType::Adaptive,
    )
    .write_image(
        image.as_raw(),
        image.width(),
        image.height(),
        image::ExtendedColorType::Rgba8,
    )
    .expect("write the reference");
}

#[test]
fn home_pose() {
    let (robot, q) = paper_arm_at(&[0.0, 0.8, -0.5, -1.2]);
    assert_eq!(q, robot.home(), "the reference is of the shipped home pose");
    let (scene, camera) = robot_scene(&[0.0, 0.8, -0.5, -1.2], None);
    check_golden("home", &render(&scene, &camera));
}

#[test]
fn pose_near_joint_limits_is_tinted() {
    // Joints 2 and 3 close to their limits (±π/2), joint 4 fairly close to −π.
    let (scene, camera) = robot_scene(&[0.6, 1.5, -1.5, -2.6], None);
    let arm = scene.arm.as_ref().expect("an arm");
    assert!(arm.joints[1].limit_proximity > 0.8 && arm.joints[2].limit_proximity > 0.8);
    check_golden("near_limit", &render(&scene, &camera));
}

#[test]
fn stretched_pose() {
    let (scene, camera) = robot_scene(&[0.0, 0.0, 0.0, 0.0], None);
    check_golden("stretched", &render(&scene, &camera));
}

#[test]
fn force_arrow() {
    let (scene, camera) = robot_scene(&[0.0, 0.8, -0.5, -1.2], Some(Vec3::new(6.0, 12.0, -20.0)));
    check_golden("force_arrow", &render(&scene, &camera));
}

#[test]
fn trail() {
    let (mut scene, camera) = robot_scene(&[0.3, 0.7, -0.6, -1.0], None);
    let (robot, q) = paper_arm_at(&[0.3, 0.7, -0.6, -1.0]);
    let tool = vec3_from(&robot.fk(&q));
    // The last seconds of a drag: a wave ending at the tool.
    scene.trail_m = (0..=120)
        .map(|i| {
            let s = 1.0 - i as f32 / 120.0;
            tool + Vec3::new(-0.4 * s, 0.05 * s, 0.08 * (9.0 * s).sin())
        })
        .collect();
    check_golden("trail", &render(&scene, &camera));
}

#[test]
fn teach_scene_with_ghost_waypoints_and_target() {
    let (mut scene, camera) = robot_scene(&[0.0, 0.8, -0.5, -1.2], None);
    let (robot, ghost_q) = paper_arm_at(&[0.0, 0.2, 0.9, -1.1]);
    scene.ghost = Some(Ghost {
        arm: arm_pose(&robot, &ghost_q),
        opacity: 0.35,
    });
    scene.target_m = Some(Vec3::new(0.45, -0.25, 0.2));
    scene.waypoints_m = vec![
        Vec3::new(0.55, 0.3, 0.25),
        Vec3::new(0.5, 0.0, 0.45),
        Vec3::new(0.45, -0.25, 0.2),
    ];
    scene.path_m = scene.waypoints_m.clone();
    check_golden("teach", &render(&scene, &camera));
}

/// A program in the view: ghost arms at its three waypoints (the selected one more opaque)
/// and its tool path, the stretch its check refused in red.
fn program_scene(ghosts: bool, path: bool) -> (Scene, Camera) {
    let (mut scene, camera) = robot_scene(&[0.0, 0.8, -0.5, -1.2], None);
    let (robot, _) = paper_arm_at(&[0.0, 0.8, -0.5, -1.2]);
    let waypoints = [
        [0.5, 0.6, -0.8, -0.8],
        [0.0, 0.3, 0.6, -1.3],
        [-0.5, 0.9, -0.6, -1.0],
    ];
    let tool = |q: &[f64]| {
        let q = robot.joints_from_slice(q).expect("four joints");
        vec3_from(&robot.fk(&q))
    };
    if ghosts {
        scene.ghosts = waypoints
            .iter()
            .enumerate()
            .map(|(k, q)| Ghost {
                arm: arm_pose(&robot, &robot.joints_from_slice(q).expect("four joints")),
                opacity: if k == 1 { 0.55 } else { 0.25 },
            })
            .collect();
    }
    if path {
        // Each stretch sampled in joint space, as the page samples a plan.
        scene.tool_path = waypoints
            .windows(2)
            .enumerate()
            .map(|(k, pair)| ToolPath {
                points_m: (0..=20)
                    .map(|i| {
                        let u = i as f64 / 20.0;
                        let q: Vec<f64> = (0..4)
                            .map(|j| pair[0][j] + u * (pair[1][j] - pair[0][j]))
                            .collect();
                        tool(&q)
                    })
                    .collect(),
                refused: k == 1,
            })
            .collect();
    }
    (scene, camera)
}

#[test]
fn program_with_ghosts_and_tool_path() {
    let (scene, camera) = program_scene(true, true);
    check_golden("program", &render(&scene, &camera));
}

/// The program's reference catches each of its features: the picture without the ghosts, and
/// the one without the tool path, each fail against it (committed and freshly rendered).
#[test]
fn a_program_picture_without_its_ghosts_or_its_path_fails_against_the_reference() {
    let (full, camera) = program_scene(true, true);
    let mut references = vec![("a fresh render", render(&full, &camera))];
    if std::env::var_os("UPDATE_GOLDEN").is_none() {
        let committed = image::open(golden_dir().join("program.png"))
            .expect("tests/golden/program.png (written by program_with_ghosts_and_tool_path under UPDATE_GOLDEN=1)")
            .to_rgba8();
        references.push(("program.png", committed));
    }
    for (missing, ghosts, path) in [("the ghosts", false, true), ("the tool path", true, false)] {
        let (scene, _) = program_scene(ghosts, path);
        let image = render(&scene, &camera);
        for (what, reference) in &references {
            let c = compare(&image, reference);
            eprintln!("without {missing} against {what}: {c}");
            assert!(
                !c.passes(),
                "the picture without {missing} passed against {what}: {c}"
            );
        }
    }
}

/// The comparison can fail: a different pose does not pass against the home pose, neither
/// against a fresh render of it nor against the committed reference.
#[test]
fn a_different_pose_does_not_match_the_home_reference() {
    let (home_scene, camera) = robot_scene(&[0.0, 0.8, -0.5, -1.2], None);
    let mut references = vec![("a fresh render", render(&home_scene, &camera))];
    if std::env::var_os("UPDATE_GOLDEN").is_none() {
        let committed = image::open(golden_dir().join("home.png"))
            .expect("tests/golden/home.png (written by home_pose under UPDATE_GOLDEN=1)")
            .to_rgba8();
        references.push(("home.png", committed));
    }
    for q in [[0.0, 0.0, 0.0, 0.0], [0.0, 0.9, -0.5, -1.2]] {
        let (scene, camera) = robot_scene(&q, None);
        let image = render(&scene, &camera);
        for (what, reference) in &references {
            let c = compare(&image, reference);
            assert!(!c.passes(), "q = {q:?} passed against {what}: {c}");
        }
    }
}

/// The tolerance catches the smallest feature: the picture without the force arrow fails
/// against the arrow's reference (committed and freshly rendered), and the arrow's picture
/// against the home pose's.
#[test]
fn a_picture_without_the_force_arrow_fails_against_the_arrow_reference() {
    let q = [0.0, 0.8, -0.5, -1.2];
    let (bare, camera) = robot_scene(&q, None);
    let (with_arrow, _) = robot_scene(&q, Some(Vec3::new(6.0, 12.0, -20.0)));
    let without = render(&bare, &camera);
    let arrow = render(&with_arrow, &camera);
    let mut references = vec![("a fresh render with the arrow", arrow.clone())];
    if std::env::var_os("UPDATE_GOLDEN").is_none() {
        let committed = image::open(golden_dir().join("force_arrow.png"))
            .expect("tests/golden/force_arrow.png (written by force_arrow under UPDATE_GOLDEN=1)")
            .to_rgba8();
        references.push(("force_arrow.png", committed));
    }
    for (what, reference) in &references {
        let c = compare(&without, reference);
        eprintln!("without the arrow against {what}: {c}");
        assert!(
            !c.passes(),
            "the arrow-less picture passed against {what}: {c}"
        );
    }
    let c = compare(&arrow, &without);
    assert!(
        !c.passes(),
        "the arrow's picture passed against the bare one: {c}"
    );
}

/// Picking agrees with the GPU: the pixel the camera maps the handle's centre to shows the
/// handle's colour, and the ray back through that pixel hits the handle.
#[test]
fn the_handle_is_drawn_where_picking_finds_it() {
    let (scene, camera) = robot_scene(&[0.0, 0.8, -0.5, -1.2], None);
    let handle = scene.handle.expect("a handle");
    let image = render(&scene, &camera);
    let (w, h) = (WIDTH as f32, HEIGHT as f32);
    let px = camera
        .world_to_pixel(handle.position_m, w, h)
        .expect("the handle is in front of the camera");
    let pixel = image.get_pixel(px.x as u32, px.y as u32).0;
    let [r, g, b, _] = pixel.map(i32::from);
    // Magenta: red and blue well above green (the grid, links and background are grey).
    assert!(
        r > g + 60 && b > g + 30,
        "pixel {pixel:?} at {px} is not the handle"
    );
    let (origin, dir) = camera.pixel_to_ray(px.x, px.y, w, h);
    assert!(scene.handle_hit(origin, dir).is_some());
    let (origin, dir) = camera.pixel_to_ray(px.x + 20.0, px.y, w, h);
    assert!(scene.handle_hit(origin, dir).is_none());
}

/// A browser canvas is often sRGB or BGRA: the renderer encodes sRGB itself for linear
/// targets and leaves it to sRGB ones, so every supported format gives the reference image.
/// Linear formats match it exactly (which also proves the BGRA read-back swaps channels);
/// sRGB formats resolve MSAA in linear light, which shifts silhouette edges only: the
/// largest difference lavapipe makes between legitimate renders, printed here as the noise
/// the tolerance of `image_compare` is set above.
#[test]
fn every_canvas_format_renders_the_same_image() {
    let (scene, camera) = robot_scene(&[0.0, 0.8, -0.5, -1.2], None);
    let reference = render(&scene, &camera);
    for format in dragteach_render::SUPPORTED_FORMATS {
        let mut r = OffscreenRenderer::with_options(AdapterChoice::Software, format)
            .unwrap_or_else(|e| panic!("{format:?}: {e}"));
        let image = r
            .render(&scene, &camera, WIDTH, HEIGHT)
            .unwrap_or_else(|e| panic!("{format:?}: {e}"));
        let c = compare(&image, &reference);
        eprintln!("{format:?} against the linear reference: {c}");
        assert!(c.passes(), "{format:?}: {c}");
        if !format.is_srgb() {
            assert_eq!(c.max_channel_difference, 0, "{format:?}: {c}");
        }
    }
    assert!(OffscreenRenderer::with_format(wgpu::TextureFormat::Rgba16Float).is_err());
}

/// The same scene renders the same image twice (the renderer keeps no state that leaks
/// from one frame into the next), and a moved camera changes it.
#[test]
fn rendering_is_repeatable_and_follows_the_camera() {
    let (scene, mut camera) = robot_scene(&[0.0, 0.8, -0.5, -1.2], None);
    let a = render(&scene, &camera);
    let b = render(&scene, &camera);
    assert_eq!(compare(&a, &b).max_channel_difference, 0);
    camera.orbit(0.5, 0.0);
    assert!(!compare(&render(&scene, &camera), &a).passes());
}

/// A keep-out box beside the arm and a floor just above the ground, as a safety
/// configuration gives them: translucent, blended over what is behind them.
fn zones_scene() -> (Scene, Camera, ZoneBox) {
    let (mut scene, camera) = robot_scene(&[0.0, 0.8, -0.5, -1.2], None);
    let safety = dragteach_core::SafetyConfig::from_json(
        r#"{"zones": [
            {"name": "fixture", "kind": "keep_out", "min_m": [0.4, -0.3, 0.0], "max_m": [0.6, -0.1, 0.25]},
            {"name": "table", "kind": "floor", "z_m": 0.03}]}"#,
    )
    .expect("a valid safety configuration");
    add_zones(&mut scene, safety.zone_specs());
    let keep_out = scene.zones[0];
    (scene, camera, keep_out)
}

#[test]
fn zones_are_drawn_translucent() {
    let (scene, camera, _) = zones_scene();
    check_golden("zones", &render(&scene, &camera));
}

/// Per feature: inside the keep-out box's outline the picture turns red but what is behind
/// still shows (the background stays light: blended, not painted over); the floor tints the
/// ground amber; without zones the picture is the plain one.
#[test]
fn a_keep_out_box_tints_what_is_behind_it_and_the_floor_tints_the_ground() {
    let (with_zones, camera, keep_out) = zones_scene();
    let (plain, _) = robot_scene(&[0.0, 0.8, -0.5, -1.2], None);
    let a = render(&with_zones, &camera);
    let b = render(&plain, &camera);
    let (w, h) = (WIDTH as f32, HEIGHT as f32);
    let at = |img: &RgbaImage, p: Vec3| {
        let px = camera
            .world_to_pixel(p, w, h)
            .expect("in front of the camera");
        img.get_pixel(px.x as u32, px.y as u32).0.map(i32::from)
    };
    // The box's far top corner region: background behind it in the plain picture.
    let inside = Vec3::new(
        0.5 * (keep_out.min_m.x + keep_out.max_m.x),
        0.5 * (keep_out.min_m.y + keep_out.max_m.y),
        keep_out.max_m.z - 0.02,
    );
    let (zone_px, plain_px) = (at(&a, inside), at(&b, inside));
    let redness = |p: [i32; 4]| p[0] - (p[1] + p[2]) / 2;
    assert!(
        redness(zone_px) > redness(plain_px) + 25,
        "the box is not red: {zone_px:?} against {plain_px:?}"
    );
    assert!(
        zone_px[1] > 80,
        "translucent: what is behind still shows ({zone_px:?})"
    );
    // The ground in front of the base, under the floor plane only.
    let ground = Vec3::new(0.0, 0.6, 0.0);
    let (floor_px, bare_px) = (at(&a, ground), at(&b, ground));
    assert!(
        floor_px[0] - floor_px[2] > bare_px[0] - bare_px[2] + 15,
        "the floor does not tint the ground: {floor_px:?} against {bare_px:?}"
    );
    assert!(!compare(&a, &b).passes(), "zones change the picture");
}

/// The Panda (seven joints, from its URDF) at its home, framed by `camera_for_robot`.
fn panda_home_scene() -> (Scene, Camera) {
    let (_, text) = dragteach_core::robot::SHIPPED_ROBOTS
        .iter()
        .find(|(file, _)| *file == "panda.urdf")
        .expect("the Panda is shipped");
    let robot = Robot::from_urdf(text, None, None).expect("the shipped Panda reads");
    assert_eq!(robot.dof(), 7);
    (
        scene_for_robot(&robot, &robot.home(), None),
        camera_for_robot(&robot),
    )
}

#[test]
fn panda_at_home() {
    let (scene, camera) = panda_home_scene();
    assert_eq!(scene.arm.as_ref().map(|a| a.joints.len()), Some(7));
    check_golden("panda_home", &render(&scene, &camera));
}

/// The Panda's reference shows its whole chain: the picture without the last joint's wrist
/// link (the chain cut at joint 6's frame, the flange drawn there) fails against it
/// (committed and freshly rendered), and so does the paper arm at its home.
#[test]
fn a_panda_picture_without_its_wrist_link_fails_against_the_panda_reference() {
    let (scene, camera) = panda_home_scene();
    let mut cut = scene.clone();
    let arm = cut.arm.as_mut().expect("an arm");
    let last = arm.joints.pop().expect("seven joints");
    arm.world_from_tool = last.world_from_joint;
    // Its visuals go with it.
    let ArmLook::Visuals { visuals, as_links } = &mut arm.look else {
        panic!("the shipped Panda is drawn with its visuals");
    };
    visuals.retain(|v| v.body < 7);
    as_links.truncate(7);
    if let Some(handle) = cut.handle.as_mut() {
        handle.position_m = last.world_from_joint.w_axis.truncate();
    }
    let mut references = vec![("a fresh render", render(&scene, &camera))];
    if std::env::var_os("UPDATE_GOLDEN").is_none() {
        let committed = image::open(golden_dir().join("panda_home.png"))
            .expect("tests/golden/panda_home.png (written by panda_at_home under UPDATE_GOLDEN=1)")
            .to_rgba8();
        references.push(("panda_home.png", committed));
    }
    let (paper, _) = robot_scene(&[0.0, 0.8, -0.5, -1.2], None);
    for (what, reference) in &references {
        for (picture, scene) in [("without the wrist link", &cut), ("the paper arm", &paper)] {
            let c = compare(&render(scene, &camera), reference);
            eprintln!("{picture} against {what}: {c}");
            assert!(!c.passes(), "{picture} passed against {what}: {c}");
        }
    }
}

/// A three-joint arm whose second link's visual is `geometry`, and whose base and first link
/// are boxes.
fn test_arm_urdf(geometry: &str) -> String {
    format!(
        r#"<robot name="two">
  <link name="base"><visual><origin xyz="0 0 0.05"/><geometry><box size="0.2 0.2 0.1"/></geometry>
    <material name="dark"><color rgba="0.2 0.2 0.25 1"/></material></visual></link>
  <link name="upper"><visual><origin xyz="0 0 0.2"/><geometry><cylinder radius="0.04" length="0.4"/></geometry>
    <material name="white"><color rgba="0.9 0.9 0.9 1"/></material></visual></link>
  <link name="fore"><visual><origin xyz="0.15 0 0" rpy="0 0 0"/><geometry>{geometry}</geometry>
    <material name="orange"><color rgba="1 0.5 0.1 1"/></material></visual></link>
  <link name="hand"><visual><geometry><sphere radius="0.045"/></geometry></visual></link>
  <link name="tip"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="upper"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" velocity="1" effort="10"/></joint>
  <joint name="j2" type="revolute"><parent link="upper"/><child link="fore"/>
    <origin xyz="0 0 0.4"/><axis xyz="0 1 0"/><limit lower="-2" upper="2" velocity="1" effort="10"/></joint>
  <joint name="j3" type="revolute"><parent link="fore"/><child link="hand"/>
    <origin xyz="0.3 0 0"/><axis xyz="1 0 0"/><limit lower="-3" upper="3" velocity="1" effort="10"/></joint>
  <joint name="flange" type="fixed"><parent link="hand"/><child link="tip"/><origin xyz="0.05 0 0"/></joint>
</robot>"#
    )
}

/// A unit cube centred on the origin as a binary STL (12 triangles), made here with the
/// crate that writes STL.
fn cube_stl() -> Vec<u8> {
    let c = |i: u32| {
        [
            (i & 1) as f32 - 0.5,
            ((i >> 1) & 1) as f32 - 0.5,
            ((i >> 2) & 1) as f32 - 0.5,
        ]
    };
    let quads = [
        [0, 2, 3, 1],
        [4, 5, 7, 6],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
        [0, 4, 6, 2],
        [1, 3, 7, 5],
    ];
    let triangles: Vec<stl_io::Triangle> = quads
        .iter()
        .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
        .map(|t| stl_io::Triangle {
            normal: stl_io::Normal::new([0.0; 3]),
            vertices: t.map(|i| stl_io::Vertex::new(c(i))),
        })
        .collect();
    let mut out = Vec::new();
    stl_io::write_stl(&mut out, triangles.iter()).expect("writes");
    out
}

/// The three-joint arm with its primitive visuals and the shipped Panda with its cylinders are drawn
/// as their URDFs describe them (a reference each).
#[test]
fn a_urdf_arm_is_drawn_with_its_visuals() {
    let robot = Robot::from_urdf(&test_arm_urdf(r#"<box size="0.3 0.06 0.06"/>"#), None, None)
        .expect("the test arm reads");
    let q = robot
        .joints_from_slice(&[0.5, 0.6, 0.3])
        .expect("three joints");
    let scene = scene_for_robot(&robot, &q, None);
    let ArmLook::Visuals { visuals, as_links } = &scene.arm.as_ref().expect("an arm").look else {
        panic!("an arm with visuals is drawn with them");
    };
    assert_eq!((visuals.len(), as_links.iter().any(|l| *l)), (4, false));
    check_golden("urdf_visuals", &render(&scene, &camera_for_robot(&robot)));
}

/// A mesh visual (an STL cube scaled to the box's size) draws as the box does; where its
/// file is missing, its link is drawn as links, and the picture differs.
#[test]
fn a_mesh_visual_draws_like_its_box_and_a_missing_one_as_links() {
    let boxed = Robot::from_urdf(&test_arm_urdf(r#"<box size="0.3 0.06 0.06"/>"#), None, None)
        .expect("the box arm reads");
    let meshed = Robot::from_urdf(
        &test_arm_urdf(r#"<mesh filename="package://two/meshes/cube.stl" scale="0.3 0.06 0.06"/>"#),
        None,
        None,
    )
    .expect("the mesh arm reads");
    assert_eq!(
        RobotMeshes::needed(&meshed),
        ["package://two/meshes/cube.stl"]
    );
    let mut meshes = RobotMeshes::default();
    assert_eq!(meshes.missing(&meshed).len(), 1);
    meshes
        .read("package://two/meshes/cube.stl", &cube_stl())
        .expect("the cube reads");
    assert!(meshes.missing(&meshed).is_empty());
    let q = boxed
        .joints_from_slice(&[0.5, 0.6, 0.3])
        .expect("three joints");
    let camera = camera_for_robot(&boxed);
    let reference = render(&scene_for_robot(&boxed, &q, None), &camera);
    let with_mesh = render(&scene_for_robot_with(&meshed, &q, None, &meshes), &camera);
    let c = compare(&with_mesh, &reference);
    eprintln!("the STL cube against the box: {c}");
    assert!(c.passes(), "the mesh differs from its box: {c}");

    let missing = scene_for_robot(&meshed, &q, None);
    let ArmLook::Visuals { as_links, .. } = &missing.arm.as_ref().expect("an arm").look else {
        panic!("drawn with visuals");
    };
    assert_eq!(
        as_links,
        &[false, false, true, false],
        "only the forearm is drawn as links"
    );
    let c = compare(&render(&missing, &camera), &reference);
    eprintln!("the missing mesh against the box: {c}");
    assert!(!c.passes(), "a missing mesh drew its box: {c}");
}
