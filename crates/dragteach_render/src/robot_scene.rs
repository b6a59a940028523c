//! Scenes from the core robot model: the arm at a configuration, with its limit tints.

use dragteach_core::safety::{ZoneKind, ZoneSpec};
use dragteach_core::{JointVector, Robot, objective};
use glam::{Mat4, Vec3};
use nalgebra::Isometry3;

use crate::camera::Camera;
use crate::scene::{
    ArmPose, ArmStyle, FloorPlane, ForceArrow, GrabHandle, Grid, HandleState, JointPose, Scene,
    ZoneBox, ZoneStyle,
};

/// Arrow length per newton of a hand force drawn by [`scene_for_robot`].
pub const FORCE_METRES_PER_NEWTON: f32 = 0.01;
/// The hand force drawn fully red by [`scene_for_robot`].
pub const FORCE_FULL_SCALE_N: f32 = 30.0;

/// A rigid transform from the core's `f64` type to a `glam` matrix.
pub fn mat4_from_isometry(iso: &Isometry3<f64>) -> Mat4 {
    let m = iso.to_homogeneous();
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

/// The arm at `q`: every joint frame with its limit proximity, the tool frame, and sizes in
/// proportion to the robot's [`chain_length_m`]. The base sits at the world origin.
pub fn arm_pose(robot: &Robot, q: &JointVector) -> ArmPose {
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
    }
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
    let arm = arm_pose(robot, q);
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
