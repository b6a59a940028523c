//! Scenes from the core robot model: the arm at a configuration, with its limit tints.

use std::sync::Arc;

use dragteach_core::robot::Shape as ModelShape;
use dragteach_core::safety::{ZoneKind, ZoneSpec};
use dragteach_core::{JointVector, Robot, objective};
use glam::{Mat4, Vec3};
use nalgebra::Isometry3;

use crate::camera::Camera;
use crate::mesh_file::{MeshError, TriangleMesh, read_mesh};
use crate::palette;
use crate::scene::{
    ArmLook, ArmPose, ArmStyle, FloorPlane, ForceArrow, GrabHandle, Grid, HandleState, JointPose,
    PlacedVisual, Scene, VisualShape, ZoneBox, ZoneStyle,
};

/// Arrow length per newton of a hand force drawn by [`scene_for_robot`].
pub const FORCE_METRES_PER_NEWTON: f32 = 0.01;
/// The hand force drawn fully red by [`scene_for_robot`].
pub const FORCE_FULL_SCALE_N: f32 = 30.0;

/// A rigid transform from the core's `f64` type to a `glam` matrix.
pub fn mat4_from_isometry(iso: &Isometry3<f64>) -> Mat4 {
    mat4_from_homogeneous(&iso.to_homogeneous())
}

fn mat4_from_homogeneous(m: &nalgebra::Matrix4<f64>) -> Mat4 {
    // nalgebra stores matrices column-major, as glam does.
    let mut cols = [0f32; 16];
    for (dst, src) in cols.iter_mut().zip(m.as_slice()) {
        *dst = *src as f32;
    }
    Mat4::from_cols_array(&cols)
}

/// A point from the core's `f64` type.
pub fn vec3_from(v: &nalgebra::Vector3<f64>) -> Vec3 {
    Vec3::new(v.x as f32, v.y as f32, v.z as f32)
}

/// The mesh files a robot's visuals name, as far as they have been read: the renderer draws
/// a mesh visual whose file is here, and the body of one whose file is not as links.
///
/// # Examples
/// ```
/// use dragteach_render::{RobotMeshes, read_mesh};
/// let mut meshes = RobotMeshes::default();
/// let ascii = b"solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\n\
///               vertex 0 1 0\nendloop\nendfacet\nendsolid t\n";
/// meshes.read("package://arm/meshes/link1.stl", ascii)?;
/// assert!(meshes.get("package://arm/meshes/link1.stl").is_some());
/// # Ok::<(), dragteach_render::MeshError>(())
/// ```
#[derive(Debug, Clone, Default)]
pub struct RobotMeshes {
    read: Vec<(String, Arc<TriangleMesh>)>,
}

impl RobotMeshes {
    /// The mesh file names a robot's visuals give, each once, in the description's order.
    pub fn needed(robot: &Robot) -> Vec<String> {
        let mut names: Vec<String> = Vec::new();
        for visual in &robot.model().visuals {
            if let ModelShape::Mesh { filename, .. } = &visual.shape
                && !names.contains(filename)
            {
                names.push(filename.clone());
            }
        }
        names
    }

    /// Reads the file `filename` names (as the description spells it) from its bytes.
    pub fn read(&mut self, filename: &str, bytes: &[u8]) -> Result<(), MeshError> {
        let mesh = read_mesh(file_part(filename), bytes)?;
        self.insert(filename, mesh);
        Ok(())
    }

    /// Keeps `mesh` as the file `filename` names.
    pub fn insert(&mut self, filename: &str, mesh: TriangleMesh) {
        let mesh = Arc::new(mesh);
        match self.read.iter_mut().find(|(name, _)| name == filename) {
            Some(entry) => entry.1 = mesh,
            None => self.read.push((filename.to_owned(), mesh)),
        }
    }

    /// The mesh read for `filename`.
    pub fn get(&self, filename: &str) -> Option<&Arc<TriangleMesh>> {
        self.read
            .iter()
            .find_map(|(name, mesh)| (name == filename).then_some(mesh))
    }

    /// Where to look for the file `filename` names, relative to the description's own
    /// location (its directory, or its URL's), nearest first. ROS's
    /// `package://PACKAGE/PATH` is looked for as `PATH` and `../PATH` (a package's `urdf/`
    /// beside its `meshes/`), then `PACKAGE/PATH` and `../PACKAGE/PATH`; `file://PATH` is
    /// `PATH`; anything else is taken as it is.
    ///
    /// # Examples
    /// ```
    /// use dragteach_render::RobotMeshes;
    /// assert_eq!(
    ///     RobotMeshes::places("package://arm/meshes/a.stl"),
    ///     ["meshes/a.stl", "../meshes/a.stl", "arm/meshes/a.stl", "../arm/meshes/a.stl"]
    /// );
    /// assert_eq!(RobotMeshes::places("file:///srv/a.stl"), ["/srv/a.stl"]);
    /// assert_eq!(RobotMeshes::places("meshes/a.glb"), ["meshes/a.glb"]);
    /// ```
    pub fn places(filename: &str) -> Vec<String> {
        if let Some(rest) = filename.strip_prefix("package://") {
            let path = rest.split_once('/').map_or("", |(_, path)| path);
            if path.is_empty() {
                return vec![rest.to_owned()];
            }
            return vec![
                path.to_owned(),
                format!("../{path}"),
                rest.to_owned(),
                format!("../{rest}"),
            ];
        }
        if let Some(path) = filename.strip_prefix("file://") {
            return vec![path.to_owned()];
        }
        vec![filename.to_owned()]
    }

    /// The mesh files `robot` names that have not been read.
    pub fn missing(&self, robot: &Robot) -> Vec<String> {
        Self::needed(robot)
            .into_iter()
            .filter(|name| self.get(name).is_none())
            .collect()
    }
}

/// The last part of a file name or URI (`package://arm/meshes/link1.stl` → `link1.stl`).
fn file_part(filename: &str) -> &str {
    filename.rsplit(['/', '\\']).next().unwrap_or(filename)
}

/// The arm at `q`: every joint frame with its limit proximity, the tool frame, and sizes in
/// proportion to the robot's [`chain_length_m`]. The base sits at the world origin. An arm
/// whose description has visuals is drawn with them, its meshes left as links
/// ([`arm_pose_with`] draws them).
pub fn arm_pose(robot: &Robot, q: &JointVector) -> ArmPose {
    arm_pose_with(robot, q, &RobotMeshes::default())
}

/// [`arm_pose`], with the mesh files read into `meshes` drawn.
pub fn arm_pose_with(robot: &Robot, q: &JointVector, meshes: &RobotMeshes) -> ArmPose {
    let frames = robot.frames(q);
    let dof = robot.dof();
    let joints = frames
        .iter()
        .take(dof)
        .enumerate()
        .map(|(i, frame)| JointPose {
            world_from_joint: mat4_from_isometry(frame),
            limit_proximity: objective::limit_proximity(robot, q, i) as f32,
        })
        .collect();
    let world_from_tool = frames.get(dof).map_or(Mat4::IDENTITY, mat4_from_isometry);
    ArmPose {
        world_from_base: Mat4::IDENTITY,
        joints,
        world_from_tool,
        style: ArmStyle::for_chain_length(chain_length_m(robot) as f32),
        look: look(robot, &frames, meshes),
    }
}

/// The description's visuals placed by the bodies' frames (`frames[b − 1]` for body b, the
/// base at the origin), or links where it has none.
fn look(robot: &Robot, frames: &[Isometry3<f64>], meshes: &RobotMeshes) -> ArmLook {
    let model = robot.model();
    if model.visuals.is_empty() {
        return ArmLook::Links;
    }
    let dof = robot.dof();
    let mut as_links = vec![false; dof + 1];
    let mut visuals = Vec::with_capacity(model.visuals.len());
    for visual in &model.visuals {
        let world_from_body = match visual.body {
            0 => Mat4::IDENTITY,
            b if b <= dof => mat4_from_isometry(&frames[b - 1]),
            _ => continue,
        };
        let f = |v: f64| v as f32;
        let shape = match &visual.shape {
            ModelShape::Box { size_m } => VisualShape::Box {
                size_m: Vec3::new(f(size_m[0]), f(size_m[1]), f(size_m[2])),
            },
            ModelShape::Cylinder { radius_m, length_m } => VisualShape::Cylinder {
                radius_m: f(*radius_m),
                length_m: f(*length_m),
            },
            ModelShape::Capsule { radius_m, length_m } => VisualShape::Capsule {
                radius_m: f(*radius_m),
                length_m: f(*length_m),
            },
            ModelShape::Sphere { radius_m } => VisualShape::Sphere {
                radius_m: f(*radius_m),
            },
            ModelShape::Mesh { filename, scale } => match meshes.get(filename) {
                Some(mesh) => VisualShape::Mesh {
                    mesh: Arc::clone(mesh),
                    scale: Vec3::new(f(scale[0]), f(scale[1]), f(scale[2])),
                },
                None => {
                    as_links[visual.body] = true;
                    continue;
                }
            },
        };
        // A description's colours are as displayed (sRGB); the renderer's are linear.
        let colour = visual.rgba.map(|[r, g, b, a]| {
            [
                palette::srgb_to_linear(f(r)),
                palette::srgb_to_linear(f(g)),
                palette::srgb_to_linear(f(b)),
                f(a),
            ]
        });
        visuals.push(PlacedVisual {
            body: visual.body,
            world_from_shape: world_from_body
                * mat4_from_homogeneous(&visual.body_from_shape.to_homogeneous()),
            shape,
            colour,
        });
    }
    ArmLook::Visuals { visuals, as_links }
}

/// The default scene for a robot at `q`: ground grid, world axes, the arm, the grab handle
/// at the tool point and, when given, the hand force (newtons, base frame) as an arrow from
/// the tool point.
///
/// # Examples
/// ```
/// use dragteach_core::Robot;
/// let robot = Robot::paper_arm();
/// let scene = dragteach_render::scene_for_robot(&robot, &robot.home(), None);
/// assert_eq!(scene.arm.as_ref().map(|a| a.joints.len()), Some(4));
/// ```
pub fn scene_for_robot(robot: &Robot, q: &JointVector, force_n: Option<Vec3>) -> Scene {
    scene_for_robot_with(robot, q, force_n, &RobotMeshes::default())
}

/// [`scene_for_robot`], with the mesh files read into `meshes` drawn.
pub fn scene_for_robot_with(
    robot: &Robot,
    q: &JointVector,
    force_n: Option<Vec3>,
    meshes: &RobotMeshes,
) -> Scene {
    let arm = arm_pose_with(robot, q, meshes);
    let tool = vec3_from(&robot.fk(q));
    let handle = GrabHandle {
        position_m: tool,
        radius_m: arm.style.housing_radius_m * 0.75,
        state: HandleState::Idle,
    };
    let force = force_n.map(|f| ForceArrow {
        origin_m: tool,
        force_n: f,
        metres_per_newton: FORCE_METRES_PER_NEWTON,
        full_scale_n: FORCE_FULL_SCALE_N,
    });
    Scene {
        arm: Some(arm),
        handle: Some(handle),
        force,
        ..Scene::default()
    }
}

/// Adds the zones of a safety configuration (`SafetyConfig::zone_specs`) to a scene: keep-in
/// and keep-out boxes, and floors as squares as wide as the ground grid (1 m a side from the
/// base without one). A spec that is not a box or a floor as the configuration's validation
/// requires is skipped.
///
/// # Examples
/// ```
/// use dragteach_core::{Robot, SafetyConfig};
/// let safety = SafetyConfig::from_json(
///     r#"{"zones": [{"kind": "keep_out", "min_m": [0.3, -0.1, 0], "max_m": [0.5, 0.1, 0.2]},
///                   {"kind": "floor", "z_m": 0.02}]}"#,
/// )?;
/// let robot = Robot::paper_arm();
/// let mut scene = dragteach_render::scene_for_robot(&robot, &robot.home(), None);
/// dragteach_render::add_zones(&mut scene, safety.zone_specs());
/// assert_eq!((scene.zones.len(), scene.floors.len()), (1, 1));
/// # Ok::<(), dragteach_core::safety::SafetyError>(())
/// ```
pub fn add_zones(scene: &mut Scene, specs: &[ZoneSpec]) {
    let half_extent_m = scene
        .grid
        .map_or(Grid::default().half_extent_m, |g| g.half_extent_m);
    let v = |p: [f64; 3]| Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32);
    for spec in specs {
        match (spec.kind, spec.min_m, spec.max_m, spec.z_m) {
            (ZoneKind::Floor, _, _, Some(z)) => scene.floors.push(FloorPlane {
                z_m: z as f32,
                half_extent_m,
            }),
            (kind @ (ZoneKind::KeepIn | ZoneKind::KeepOut), Some(min), Some(max), _) => {
                scene.zones.push(ZoneBox {
                    min_m: v(min),
                    max_m: v(max),
                    style: if kind == ZoneKind::KeepIn {
                        ZoneStyle::KeepIn
                    } else {
                        ZoneStyle::KeepOut
                    },
                });
            }
            _ => {}
        }
    }
}

/// The length of the arm's chain from the base origin through every joint frame origin to
/// the tool point (the paper's arm: 1.1 m). For revolute joints it is the same at every
/// configuration; it sets the drawn sizes and the camera distance.
pub fn chain_length_m(robot: &Robot) -> f64 {
    let frames = robot.frames(&robot.home());
    let mut previous = nalgebra::Vector3::zeros();
    let mut length = 0.0;
    for frame in &frames {
        let origin = frame.translation.vector;
        length += (origin - previous).norm();
        previous = origin;
    }
    length
}

/// A camera framing the whole arm from a three-quarter view.
pub fn camera_for_robot(robot: &Robot) -> Camera {
    let length = chain_length_m(robot) as f32;
    let length = if length.is_finite() && length > 0.0 {
        length
    } else {
        1.0
    };
    Camera::framing(Vec3::new(0.13 * length, 0.0, 0.29 * length), 1.53 * length)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_paper_arm_stretched_reaches_0_8_m_along_x_at_shoulder_height() {
        let robot = Robot::paper_arm();
        let q = JointVector::zeros();
        let arm = arm_pose(&robot, &q);
        assert_eq!(arm.joints.len(), 4);
        let tool = arm.world_from_tool.w_axis.truncate();
        assert!((tool - Vec3::new(0.8, 0.0, 0.3)).length() < 1e-6, "{tool}");
        // Joint 2's frame origin is joint 1's top, at the shoulder height l1.
        let j1 = arm.joints[0].world_from_joint.w_axis.truncate();
        let j2 = arm.joints[1].world_from_joint.w_axis.truncate();
        assert!((j1 - Vec3::new(0.0, 0.0, 0.3)).length() < 1e-6);
        assert!((j2 - j1).length() < 1e-6);
        assert!((chain_length_m(&robot) - 1.1).abs() < 1e-12);
        // Every joint is mid-range: no tint.
        assert!(arm.joints.iter().all(|j| j.limit_proximity.abs() < 1e-6));
    }

    #[test]
    fn a_joint_near_its_limit_is_tinted() {
        let robot = Robot::paper_arm();
        let q = robot
            .joints_from_slice(&[0.0, 1.5, -0.5, 0.0])
            .expect("four joints");
        let arm = arm_pose(&robot, &q);
        assert!(arm.joints[1].limit_proximity > 0.8);
        assert!(arm.joints[0].limit_proximity < 0.01);
    }

    #[test]
    fn isometry_conversion_keeps_rotation_and_translation() {
        let iso = Isometry3::new(
            nalgebra::Vector3::new(0.1, 0.2, 0.3),
            nalgebra::Vector3::new(0.0, 0.0, std::f64::consts::FRAC_PI_2),
        );
        let m = mat4_from_isometry(&iso);
        let p = m.transform_point3(Vec3::X);
        assert!((p - Vec3::new(0.1, 1.2, 0.3)).length() < 1e-6, "{p}");
    }

    #[test]
    fn a_robot_loaded_at_run_time_is_drawn_to_its_own_scale() {
        // A six-joint arm twice the paper arm's size, with a wrist offset along z.
        let joint = |a: f64, alpha: f64, d: f64| {
            format!(
                r#"{{"a_m": {a}, "alpha_rad": {alpha}, "d_m": {d}, "min_rad": -3.0, "max_rad": 3.0}}"#
            )
        };
        let h = std::f64::consts::FRAC_PI_2;
        let joints = [
            joint(0.0, 0.0, 0.6),
            joint(0.0, h, 0.0),
            joint(0.6, 0.0, 0.0),
            joint(0.6, 0.0, 0.1),
            joint(0.0, h, 0.2),
            joint(0.0, -h, 0.0),
        ]
        .join(",");
        let json = format!(
            r#"{{"name": "big", "convention": "modified_dh", "joints": [{joints}],
                "tool": {{"a_m": 0.0, "d_m": 0.1}}}}"#
        );
        let robot = Robot::from_json(&json).expect("a valid robot");
        let q = robot.home();
        let arm = arm_pose(&robot, &q);
        assert_eq!(arm.joints.len(), 6);
        let tool = arm.world_from_tool.w_axis.truncate();
        assert!((tool - vec3_from(&robot.fk(&q))).length() < 1e-5);
        assert!(arm.style.link_radius_m > 1.5 * ArmStyle::default().link_radius_m);
        let camera = camera_for_robot(&robot);
        assert!(camera.distance_m > 2.0 * camera_for_robot(&Robot::paper_arm()).distance_m * 0.9);
    }

    #[test]
    fn zones_become_boxes_and_floors_and_none_are_drawn_by_default() {
        let robot = Robot::paper_arm();
        let mut scene = scene_for_robot(&robot, &robot.home(), None);
        assert!(scene.zones.is_empty() && scene.floors.is_empty());
        let safety = dragteach_core::SafetyConfig::from_json(
            r#"{"zones": [
                {"name": "cell", "kind": "keep_in", "min_m": [-1, -1, 0], "max_m": [1, 1, 1.2]},
                {"name": "box", "kind": "keep_out", "min_m": [0.3, -0.1, 0], "max_m": [0.5, 0.1, 0.2]},
                {"name": "table", "kind": "floor", "z_m": 0.02}]}"#,
        )
        .expect("valid");
        add_zones(&mut scene, safety.zone_specs());
        assert_eq!(scene.zones.len(), 2);
        assert_eq!(scene.zones[0].style, ZoneStyle::KeepIn);
        assert_eq!(scene.zones[1].style, ZoneStyle::KeepOut);
        assert_eq!(scene.zones[1].min_m, Vec3::new(0.3, -0.1, 0.0));
        assert_eq!(scene.zones[1].max_m, Vec3::new(0.5, 0.1, 0.2));
        assert_eq!(scene.floors.len(), 1);
        assert!((scene.floors[0].z_m - 0.02).abs() < 1e-7);
        assert_eq!(scene.floors[0].half_extent_m, 1.0);
    }

    #[test]
    fn the_force_arrow_starts_at_the_tool() {
        let robot = Robot::paper_arm();
        let q = robot.home();
        let scene = scene_for_robot(&robot, &q, Some(Vec3::new(0.0, 0.0, -10.0)));
        let force = scene.force.expect("a force was given");
        assert!((force.origin_m - vec3_from(&robot.fk(&q))).length() < 1e-6);
        assert!(camera_for_robot(&robot).distance_m > 1.0);
    }
}
