//! Times off-screen renders of the paper's arm.
//!
//! `cargo run --release -p dragteach_render --example render_timing -- [WIDTH HEIGHT [OUT.png]]`
//! prints the adapter, the set-up time and, for two scenes, the median of 10 frames (default
//! 1024×768), each frame timed from scene to pixels in memory (draw, copy, map, unpad), and
//! the CPU share of a frame (draw list, uploads, encoding, submission).
//!
//! - "arm": what `dragteach render` draws: the arm at home, grab handle, grid, axes.
//! - "busy": the same with a force arrow, a 1000-point trail and a ghost arm (saved to
//!   OUT.png when given).

use std::time::Instant;

use dragteach_core::Robot;
use dragteach_render::{Camera, OffscreenRenderer, Scene, camera_for_robot, scene_for_robot};

/// Median, minimum and maximum of 10 frames, the median CPU share, and the last image.
struct Timing {
    median_ms: f64,
    min_ms: f64,
    max_ms: f64,
    cpu_median_ms: f64,
    image: image::RgbaImage,
}

fn median(sorted: &[f64]) -> f64 {
    0.5 * (sorted[sorted.len() / 2 - 1] + sorted[sorted.len() / 2])
}

fn time_frames(
    renderer: &mut OffscreenRenderer,
    scene: &Scene,
    camera: &Camera,
    (width, height): (u32, u32),
) -> Result<Timing, Box<dyn std::error::Error>> {
    // One frame first, so pipeline compilation and buffer growth are not counted.
    let mut image = renderer.render(scene, camera, width, height)?;
    let mut frames_ms = Vec::new();
    let mut cpu_ms = Vec::new();
    for _ in 0..10 {
        let t = Instant::now();
        image = renderer.render(scene, camera, width, height)?;
        frames_ms.push(t.elapsed().as_secs_f64() * 1e3);
        cpu_ms.push(renderer.last_submit_ms());
    }
    frames_ms.sort_by(f64::total_cmp);
    cpu_ms.sort_by(f64::total_cmp);
    Ok(Timing {
        median_ms: median(&frames_ms),
        min_ms: frames_ms[0],
        max_ms: frames_ms[frames_ms.len() - 1],
        cpu_median_ms: median(&cpu_ms),
        image,
    })
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let width: u32 = args.first().map_or(Ok(1024), |s| s.parse())?;
    let height: u32 = args.get(1).map_or(Ok(768), |s| s.parse())?;
    let robot = Robot::paper_arm();
    let q = robot.home();
    let camera = camera_for_robot(&robot);

    let arm = scene_for_robot(&robot, &q, None);
    let mut busy = scene_for_robot(&robot, &q, Some(glam::Vec3::new(0.0, 8.0, -12.0)));
    let tool = dragteach_render::vec3_from(&robot.fk(&q));
    busy.trail_m = (0..1000)
        .map(|i| {
            let s = i as f32 / 1000.0;
            tool + glam::Vec3::new(-0.3 * (1.0 - s), 0.05 * (20.0 * s).sin(), 0.0)
        })
        .collect();
    let ghost_q = robot.joints_from_slice(&[0.0, 0.2, 0.9, -1.1])?;
    busy.ghost = Some(dragteach_render::Ghost {
        arm: dragteach_render::arm_pose(&robot, &ghost_q),
        opacity: 0.35,
    });

    let start = Instant::now();
    let mut renderer = OffscreenRenderer::new()?;
    let setup_ms = start.elapsed().as_secs_f64() * 1e3;
    let info = renderer.adapter_info();
    println!(
        "adapter: {} ({:?}), {}x MSAA, {width}x{height}, set-up {setup_ms:.1} ms",
        info.name,
        info.backend,
        renderer.sample_count()
    );
    let mut last = None;
    for (name, scene) in [("arm", &arm), ("busy", &busy)] {
        let t = time_frames(&mut renderer, scene, &camera, (width, height))?;
        println!(
            "{name}: median of 10 frames {:.1} ms (min {:.1}, max {:.1}); CPU per frame {:.2} ms",
            t.median_ms, t.min_ms, t.max_ms, t.cpu_median_ms
        );
        last = Some(t.image);
    }
    if let (Some(out), Some(image)) = (args.get(2), last) {
        image.save(out)?;
    }
    Ok(())
}
