//! Times off-screen renders of the paper's arm at its home pose.
//!
//! `cargo run --release -p dragteach_render --example render_timing -- [WIDTH HEIGHT [OUT.png]]`
//! prints the adapter, the set-up time and the median of 10 frames (default 1024×768), each
//! frame timed from scene to pixels in memory (draw, copy, map, unpad), and the CPU share of
//! a frame (draw list, uploads, encoding, submission). The scene: the arm at home with the
//! grab handle, a force arrow, a 1000-point trail and a ghost arm.

use std::time::Instant;

use dragteach_core::Robot;
use dragteach_render::{OffscreenRenderer, camera_for_robot, scene_for_robot};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let width: u32 = args.first().map_or(Ok(1024), |s| s.parse())?;
    let height: u32 = args.get(1).map_or(Ok(768), |s| s.parse())?;
    let robot = Robot::paper_arm();
    let q = robot.home();
    let mut scene = scene_for_robot(&robot, &q, Some(glam::Vec3::new(0.0, 8.0, -12.0)));
    let tool = dragteach_render::vec3_from(&robot.fk(&q));
    scene.trail_m = (0..1000)
        .map(|i| {
            let s = i as f32 / 1000.0;
            tool + glam::Vec3::new(-0.3 * (1.0 - s), 0.05 * (20.0 * s).sin(), 0.0)
        })
        .collect();
    let ghost_q = robot.joints_from_slice(&[0.0, 0.2, 0.9, -1.1])?;
    scene.ghost = Some(dragteach_render::Ghost {
        arm: dragteach_render::arm_pose(&robot, &ghost_q),
        opacity: 0.35,
    });
    let camera = camera_for_robot(&robot);

    let start = Instant::now();
    let mut renderer = OffscreenRenderer::new()?;
    let setup_ms = start.elapsed().as_secs_f64() * 1e3;
    let first = Instant::now();
    let mut image = renderer.render(&scene, &camera, width, height)?;
    let first_ms = first.elapsed().as_secs_f64() * 1e3;
    let mut frames_ms = Vec::new();
    let mut submit_ms = Vec::new();
    for _ in 0..10 {
        let t = Instant::now();
        image = renderer.render(&scene, &camera, width, height)?;
        frames_ms.push(t.elapsed().as_secs_f64() * 1e3);
        submit_ms.push(renderer.last_submit_ms());
    }
    frames_ms.sort_by(f64::total_cmp);
    submit_ms.sort_by(f64::total_cmp);
    let median = 0.5 * (frames_ms[4] + frames_ms[5]);
    let median_submit = 0.5 * (submit_ms[4] + submit_ms[5]);
    let info = renderer.adapter_info();
    println!(
        "adapter: {} ({:?}), {}x MSAA, {width}x{height}",
        info.name,
        info.backend,
        renderer.sample_count()
    );
    println!("set-up: {setup_ms:.1} ms, first frame: {first_ms:.1} ms");
    println!(
        "median of 10 frames: {median:.1} ms (min {:.1}, max {:.1})",
        frames_ms[0], frames_ms[9]
    );
    println!("CPU per frame (draw list, uploads, encode, submit): median {median_submit:.2} ms");
    if let Some(out) = args.get(2) {
        image.save(out)?;
    }
    Ok(())
}
