//! The dragteach renderer: draws the arm scene with wgpu into any `&wgpu::TextureView`, so
//! the web page, a native window and the off-screen golden tests share one code path.
//!
//! - [`Scene`] is plain data: the arm's joint frames with their limit tints, the grab
//!   handle, the hand force, the target, the trail, recorded waypoints and path, the ground
//!   grid and world axes, translucent ghost arms (a second configuration, a program's
//!   waypoints), a program's tool path (the stretches its check refused in red), and the
//!   safety configuration's zones (translucent boxes and floor planes, none by default).
//!   [`scene_for_robot`] makes one from the core robot model, [`add_zones`] adds a safety
//!   configuration's zones.
//! - [`Camera`] orbits, pans and zooms as data; [`Camera::pixel_to_ray`] and
//!   [`Camera::world_to_pixel`] serve picking ([`ray_sphere_hit`] tests the handle).
//! - [`Renderer`] owns the pipelines and draws a scene, lit, with a depth buffer and 4×
//!   MSAA where the adapter allows. It asks nothing beyond WebGL2 downlevel limits.
//! - [`SurfaceRenderer`] draws into a canvas's or a window's surface; [`render_to_image`]
//!   and [`OffscreenRenderer`] render into an [`image::RgbaImage`]
//!   (native only: they block on the GPU). Both open their device in [`device`].
//!   [`image_compare`] (native only) holds the golden-image comparison and its tolerance.
//!
//! # Examples
//! ```no_run
//! use dragteach_core::Robot;
//! use dragteach_render::{camera_for_robot, render_to_image, scene_for_robot};
//!
//! let robot = Robot::paper_arm();
//! let scene = scene_for_robot(&robot, &robot.home(), None);
//! let image = render_to_image(&scene, &camera_for_robot(&robot), 640, 480)?;
//! image.save("arm.png").ok();
//! # Ok::<(), dragteach_render::RenderError>(())
//! ```

mod arm_geometry;
mod camera;
pub mod device;
mod draw_list;
mod error;
#[cfg(not(target_family = "wasm"))]
pub mod image_compare;
mod instance;
mod mesh;
mod mesh_file;
#[cfg(not(target_family = "wasm"))]
mod offscreen;
pub mod palette;
mod pipeline;
mod renderer;
mod robot_scene;
mod scene;
pub mod shaders;
mod surface;

pub use camera::{Camera, ray_sphere_hit};
pub use error::RenderError;
pub use mesh::MeshVertex;
pub use mesh_file::{MeshError, TriangleMesh, read_mesh};
#[cfg(not(target_family = "wasm"))]
pub use offscreen::{
    AdapterChoice, IMAGE_FORMAT, OffscreenRenderer, SUPPORTED_FORMATS, render_to_image,
};
pub use renderer::{DEPTH_FORMAT, Renderer, best_sample_count};
pub use robot_scene::{
    FORCE_FULL_SCALE_N, FORCE_METRES_PER_NEWTON, RobotMeshes, add_zones, arm_pose, arm_pose_with,
    camera_for_robot, chain_length_m, mat4_from_isometry, scene_for_robot, scene_for_robot_with,
    vec3_from,
};
pub use scene::{
    ArmLook, ArmPose, ArmStyle, FloorPlane, ForceArrow, Ghost, GrabHandle, Grid, HandleState,
    JointPose, PlacedVisual, RotationRing, Scene, ToolPath, VisualShape, ZoneBox, ZoneStyle,
};
pub use surface::SurfaceRenderer;

pub use glam;
pub use image;
pub use wgpu;
