//! A scene turned into instances by shape (opaque and translucent) and a line list.
//! Rebuilt every frame into the same vectors, so a steady scene allocates nothing.

use glam::{Mat4, Vec3};

use crate::arm_geometry::{ArmPaint, MeshInstances, Solids, push_arm};
use crate::instance::{Instance, LineVertex, along, ball};
use crate::mesh::{SHAPE_COUNT, Shape};
use crate::palette::{self, Rgba};
use crate::scene::{
    FloorPlane, ForceArrow, Grid, HandleState, RotationRing, Scene, ZoneBox, ZoneStyle,
};

/// Segments the rotation ring is drawn in, and its tube's radius.
const RING_SEGMENTS: usize = 40;
const RING_TUBE_RADIUS_M: f32 = 0.004;

/// Radius of the trail tube.
const TRAIL_RADIUS_M: f32 = 0.006;
/// Radius of the recorded path tube.
const PATH_RADIUS_M: f32 = 0.005;
/// Radius of a waypoint ball.
const WAYPOINT_RADIUS_M: f32 = 0.016;
/// Radius of the target ball, and half the size of its cross.
const TARGET_RADIUS_M: f32 = 0.014;
/// Half the size of the target cross.
const TARGET_CROSS_M: f32 = 0.05;
/// Radius of a world axis.
const AXIS_RADIUS_M: f32 = 0.006;
/// Radius of the force arrow's shaft; its head is three times as wide.
const FORCE_SHAFT_RADIUS_M: f32 = 0.007;
/// Thickness of a drawn floor, below its height.
const FLOOR_THICKNESS_M: f32 = 0.004;
/// A floor is drawn this far above its height, so it does not fight the ground grid for
/// depth where it is at z = 0.
const FLOOR_LIFT_M: f32 = 0.0005;

/// Instances by shape index, then lines.
#[derive(Debug, Default)]
pub(crate) struct DrawList {
    /// Opaque solids, by [`Shape::index`].
    pub opaque: [Vec<Instance>; SHAPE_COUNT],
    /// Translucent solids (the ghost), drawn after the opaque ones without depth writes.
    pub translucent: [Vec<Instance>; SHAPE_COUNT],
    /// Opaque meshes of robot descriptions, by mesh.
    pub opaque_meshes: Vec<MeshInstances>,
    /// Translucent meshes (ghosts), by mesh.
    pub translucent_meshes: Vec<MeshInstances>,
    /// Zones and floors: translucent cubes seen from both sides, drawn last.
    pub zones: Vec<Instance>,
    /// Line list: pairs of vertices.
    pub lines: Vec<LineVertex>,
}

impl DrawList {
    /// Empties every list, keeping the allocations.
    fn clear(&mut self) {
        self.opaque.iter_mut().for_each(Vec::clear);
        self.translucent.iter_mut().for_each(Vec::clear);
        for meshes in [&mut self.opaque_meshes, &mut self.translucent_meshes] {
            // A mesh no scene holds any more is let go; the others keep their lists.
            meshes.retain(|m| std::sync::Arc::strong_count(&m.mesh) > 1);
            meshes.iter_mut().for_each(|m| m.instances.clear());
        }
        self.zones.clear();
        self.lines.clear();
    }

    fn solid(&mut self, shape: Shape, m: Option<glam::Mat4>, colour: Rgba) {
        if let Some(inst) = m.and_then(|m| Instance::new(m, colour)) {
            self.opaque[shape.index()].push(inst);
        }
    }

    fn line(&mut self, a: Vec3, b: Vec3, colour: Rgba) {
        self.lines.push(LineVertex {
            position: a.to_array(),
            colour,
        });
        self.lines.push(LineVertex {
            position: b.to_array(),
            colour,
        });
    }

    /// The rotation ring: a circle of short tubes in the plane normal to its axis.
    fn ring(&mut self, ring: &RotationRing) {
        let c = match ring.state {
            HandleState::Idle => palette::HANDLE_IDLE,
            HandleState::Hover => palette::HANDLE_HOVER,
            HandleState::Grabbed => palette::HANDLE_GRABBED,
        };
        let axis = ring.axis.normalize_or_zero();
        if axis == Vec3::ZERO {
            return;
        }
        let u = axis.any_orthonormal_vector();
        let v = axis.cross(u);
        let at = |k: usize| {
            let a = k as f32 / RING_SEGMENTS as f32 * std::f32::consts::TAU;
            ring.centre_m + (u * a.cos() + v * a.sin()) * ring.radius_m
        };
        for k in 0..RING_SEGMENTS {
            self.solid(Shape::Tube, along(at(k), at(k + 1), RING_TUBE_RADIUS_M), c);
        }
    }

    /// Fills the lists from `scene`.
    pub fn build(&mut self, scene: &Scene) {
        self.clear();
        if let Some(arm) = &scene.arm {
            let mut out = Solids {
                shapes: &mut self.opaque,
                meshes: &mut self.opaque_meshes,
            };
            push_arm(arm, ArmPaint::Solid, &mut out);
        }
        for ghost in scene.ghost.iter().chain(&scene.ghosts) {
            let mut c = palette::GHOST;
            c[3] = ghost.opacity.clamp(0.0, 1.0);
            let mut out = Solids {
                shapes: &mut self.translucent,
                meshes: &mut self.translucent_meshes,
            };
            push_arm(&ghost.arm, ArmPaint::Ghost(c), &mut out);
        }
        if let Some(handle) = &scene.handle {
            let c = match handle.state {
                HandleState::Idle => palette::HANDLE_IDLE,
                HandleState::Hover => palette::HANDLE_HOVER,
                HandleState::Grabbed => palette::HANDLE_GRABBED,
            };
            self.solid(
                Shape::Sphere,
                Some(ball(handle.position_m, handle.radius_m)),
                c,
            );
        }
        if let Some(ring) = &scene.ring {
            self.ring(ring);
        }
        if let Some(force) = &scene.force {
            self.force_arrow(force);
        }
        if let Some(target) = scene.target_m {
            self.solid(
                Shape::Sphere,
                Some(ball(target, TARGET_RADIUS_M)),
                palette::TARGET,
            );
            for axis in [Vec3::X, Vec3::Y, Vec3::Z] {
                let d = axis * TARGET_CROSS_M;
                self.line(target - d, target + d, palette::TARGET);
            }
        }
        self.polyline_trail(&scene.trail_m);
        for pair in scene.path_m.windows(2) {
            self.solid(
                Shape::Tube,
                along(pair[0], pair[1], PATH_RADIUS_M),
                palette::PATH,
            );
            self.line(pair[0], pair[1], palette::PATH);
        }
        for stretch in &scene.tool_path {
            let c = if stretch.refused {
                palette::TOOL_PATH_REFUSED
            } else {
                palette::TOOL_PATH
            };
            for pair in stretch.points_m.windows(2) {
                self.solid(Shape::Tube, along(pair[0], pair[1], PATH_RADIUS_M), c);
            }
        }
        for &w in &scene.waypoints_m {
            self.solid(
                Shape::Sphere,
                Some(ball(w, WAYPOINT_RADIUS_M)),
                palette::WAYPOINT,
            );
        }
        if let Some(grid) = &scene.grid {
            self.grid(grid);
        }
        for zone in &scene.zones {
            self.zone_box(zone);
        }
        for floor in &scene.floors {
            self.floor(floor);
        }
        if let Some(length) = scene.axes_length_m {
            for (axis, c) in [
                (Vec3::X, palette::AXIS_X),
                (Vec3::Y, palette::AXIS_Y),
                (Vec3::Z, palette::AXIS_Z),
            ] {
                self.solid(
                    Shape::Cylinder,
                    along(Vec3::ZERO, axis * length, AXIS_RADIUS_M),
                    c,
                );
            }
        }
    }

    fn force_arrow(&mut self, force: &ForceArrow) {
        let magnitude = force.force_n.length();
        let length = magnitude * force.metres_per_newton;
        if !(length.is_finite() && length > 1e-4) {
            return;
        }
        let dir = force.force_n / magnitude;
        let head_length = (0.35 * length).min(6.0 * FORCE_SHAFT_RADIUS_M);
        let neck = force.origin_m + dir * (length - head_length);
        let tip = force.origin_m + dir * length;
        let c = palette::force_colour(magnitude, force.full_scale_n);
        self.solid(
            Shape::Cylinder,
            along(force.origin_m, neck, FORCE_SHAFT_RADIUS_M),
            c,
        );
        self.solid(Shape::Cone, along(neck, tip, 3.0 * FORCE_SHAFT_RADIUS_M), c);
    }

    /// The trail as a tube whose colour fades from old to new. A line runs along the tube's
    /// axis: hidden inside it up close, it keeps the trail unbroken where the tube is
    /// thinner than a pixel.
    fn polyline_trail(&mut self, points: &[Vec3]) {
        let segments = points.len().saturating_sub(1);
        for (i, pair) in points.windows(2).enumerate() {
            let age = (i + 1) as f32 / segments as f32;
            let c = palette::mix(palette::TRAIL_OLD, palette::TRAIL_NEW, age);
            self.solid(Shape::Tube, along(pair[0], pair[1], TRAIL_RADIUS_M), c);
            self.line(pair[0], pair[1], c);
        }
    }

    /// A box's faces (translucent) and its twelve edges.
    fn zone_box(&mut self, zone: &ZoneBox) {
        let (min, max) = (zone.min_m.min(zone.max_m), zone.min_m.max(zone.max_m));
        let (face, edge) = match zone.style {
            ZoneStyle::KeepIn => (palette::ZONE_KEEP_IN, palette::ZONE_KEEP_IN_EDGE),
            ZoneStyle::KeepOut => (palette::ZONE_KEEP_OUT, palette::ZONE_KEEP_OUT_EDGE),
        };
        let m = Mat4::from_scale_rotation_translation(
            max - min,
            glam::Quat::IDENTITY,
            0.5 * (min + max),
        );
        if let Some(inst) = Instance::new(m, face) {
            self.zones.push(inst);
        }
        let corner = |i: u32| {
            Vec3::new(
                if i & 1 == 0 { min.x } else { max.x },
                if i & 2 == 0 { min.y } else { max.y },
                if i & 4 == 0 { min.z } else { max.z },
            )
        };
        // Corners that differ in one coordinate bit share an edge.
        for i in 0..8u32 {
            for bit in [1, 2, 4] {
                if i & bit == 0 {
                    self.line(corner(i), corner(i | bit), edge);
                }
            }
        }
    }

    /// A floor: a thin translucent slab whose top is at its height, and its outline.
    fn floor(&mut self, floor: &FloorPlane) {
        let (z, e) = (floor.z_m + FLOOR_LIFT_M, floor.half_extent_m);
        if !(z.is_finite() && e.is_finite() && e > 0.0) {
            return;
        }
        let m = Mat4::from_scale_rotation_translation(
            Vec3::new(2.0 * e, 2.0 * e, FLOOR_THICKNESS_M),
            glam::Quat::IDENTITY,
            Vec3::new(0.0, 0.0, z - 0.5 * FLOOR_THICKNESS_M),
        );
        if let Some(inst) = Instance::new(m, palette::ZONE_FLOOR) {
            self.zones.push(inst);
        }
        let c = [
            Vec3::new(-e, -e, z),
            Vec3::new(e, -e, z),
            Vec3::new(e, e, z),
            Vec3::new(-e, e, z),
        ];
        for k in 0..4 {
            self.line(c[k], c[(k + 1) % 4], palette::ZONE_FLOOR_EDGE);
        }
    }

    fn grid(&mut self, grid: &Grid) {
        if !(grid.spacing_m > 0.0 && grid.half_extent_m > 0.0) {
            return;
        }
        // At most a few hundred lines a side, whatever the numbers.
        let n = ((grid.half_extent_m / grid.spacing_m).round() as i32).clamp(1, 500);
        let extent = n as f32 * grid.spacing_m;
        for i in -n..=n {
            let c = if i % 5 == 0 {
                palette::GRID_MAJOR
            } else {
                palette::GRID_MINOR
            };
            let t = i as f32 * grid.spacing_m;
            self.line(Vec3::new(t, -extent, 0.0), Vec3::new(t, extent, 0.0), c);
            self.line(Vec3::new(-extent, t, 0.0), Vec3::new(extent, t, 0.0), c);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{ArmPose, ArmStyle, Ghost, JointPose};
    use glam::Mat4;

    fn count(list: &[Vec<Instance>; SHAPE_COUNT]) -> usize {
        list.iter().map(Vec::len).sum()
    }

    #[test]
    fn the_handle_colour_follows_its_state() {
        let mut dl = DrawList::default();
        for (state, colour) in [
            (HandleState::Idle, palette::HANDLE_IDLE),
            (HandleState::Hover, palette::HANDLE_HOVER),
            (HandleState::Grabbed, palette::HANDLE_GRABBED),
        ] {
            dl.build(&Scene {
                handle: Some(crate::scene::GrabHandle {
                    position_m: Vec3::ONE,
                    radius_m: 0.03,
                    state,
                }),
                grid: None,
                axes_length_m: None,
                ..Scene::default()
            });
            let balls = &dl.opaque[Shape::Sphere.index()];
            assert_eq!(balls.len(), 1);
            assert_eq!(balls[0].colour, colour, "{state:?}");
        }
        assert_ne!(palette::HANDLE_IDLE, palette::HANDLE_GRABBED);
    }

    #[test]
    fn empty_scene_draws_grid_and_axes_only() {
        let mut dl = DrawList::default();
        dl.build(&Scene::default());
        assert_eq!(count(&dl.opaque), 3);
        assert_eq!(count(&dl.translucent), 0);
        // 21 lines each way for a 1 m half extent at 0.1 m, two vertices each.
        assert_eq!(dl.lines.len(), 2 * 2 * 21);
    }

    #[test]
    fn every_scene_element_adds_its_instances() {
        let arm = ArmPose {
            world_from_base: Mat4::IDENTITY,
            joints: vec![JointPose {
                world_from_joint: Mat4::from_translation(Vec3::new(0.0, 0.0, 0.3)),
                limit_proximity: 0.5,
            }],
            world_from_tool: Mat4::from_translation(Vec3::new(0.3, 0.0, 0.3)),
            style: ArmStyle::default(),
            look: crate::scene::ArmLook::Links,
        };
        let scene = Scene {
            arm: Some(arm.clone()),
            ghost: Some(Ghost { arm, opacity: 0.4 }),
            force: Some(ForceArrow {
                origin_m: Vec3::ZERO,
                force_n: Vec3::new(10.0, 0.0, 0.0),
                metres_per_newton: 0.01,
                full_scale_n: 20.0,
            }),
            target_m: Some(Vec3::ONE),
            trail_m: vec![Vec3::ZERO, Vec3::X, Vec3::Y],
            waypoints_m: vec![Vec3::ZERO, Vec3::X],
            path_m: vec![Vec3::ZERO, Vec3::X],
            grid: None,
            axes_length_m: None,
            ..Scene::default()
        };
        let mut dl = DrawList::default();
        dl.build(&scene);
        assert!(count(&dl.translucent) > 0);
        assert_eq!(
            count(&dl.translucent),
            count(&dl.opaque) - 2 - 1 - 2 - 1 - 2
        );
        assert_eq!(dl.opaque[Shape::Cone.index()].len(), 1);
        // The target cross, then the trail and path axes.
        assert_eq!(dl.lines.len(), 6 + 2 * 2 + 2);
        // Rebuilding an empty scene clears everything.
        dl.build(&Scene {
            grid: None,
            axes_length_m: None,
            ..Scene::default()
        });
        assert_eq!(count(&dl.opaque) + dl.lines.len(), 0);
    }

    #[test]
    fn zones_are_translucent_cubes_with_their_edges_and_absent_by_default() {
        let mut dl = DrawList::default();
        dl.build(&Scene {
            grid: None,
            axes_length_m: None,
            ..Scene::default()
        });
        assert!(dl.zones.is_empty() && dl.lines.is_empty());
        dl.build(&Scene {
            grid: None,
            axes_length_m: None,
            zones: vec![ZoneBox {
                min_m: Vec3::new(0.3, -0.1, 0.0),
                max_m: Vec3::new(0.5, 0.1, 0.2),
                style: ZoneStyle::KeepOut,
            }],
            floors: vec![FloorPlane {
                z_m: 0.05,
                half_extent_m: 1.0,
            }],
            ..Scene::default()
        });
        assert_eq!(dl.zones.len(), 2);
        assert_eq!(count(&dl.opaque) + count(&dl.translucent), 0);
        // The box spans its corners; the floor's top is at its height.
        let boxed = Mat4::from_cols_array_2d(&dl.zones[0].world_from_shape);
        let lo = boxed.transform_point3(Vec3::splat(-0.5));
        let hi = boxed.transform_point3(Vec3::splat(0.5));
        assert!((lo - Vec3::new(0.3, -0.1, 0.0)).length() < 1e-6, "{lo}");
        assert!((hi - Vec3::new(0.5, 0.1, 0.2)).length() < 1e-6, "{hi}");
        assert!(dl.zones[0].colour[3] < 0.5, "translucent");
        let floor = Mat4::from_cols_array_2d(&dl.zones[1].world_from_shape);
        let top = floor.transform_point3(Vec3::new(0.0, 0.0, 0.5)).z;
        assert!((top - 0.05).abs() < 1e-3, "{top}");
        // Twelve box edges and four floor edges.
        assert_eq!(dl.lines.len(), 2 * (12 + 4));
        for pair in dl.lines[..24].chunks(2) {
            let d = Vec3::from(pair[1].position) - Vec3::from(pair[0].position);
            let axes = d.to_array().iter().filter(|v| v.abs() > 1e-6).count();
            assert_eq!(axes, 1, "an edge runs along one axis: {d}");
        }
    }

    #[test]
    fn a_zero_or_non_finite_force_draws_no_arrow() {
        let mut dl = DrawList::default();
        for f in [Vec3::ZERO, Vec3::splat(f32::NAN)] {
            dl.clear();
            dl.force_arrow(&ForceArrow {
                origin_m: Vec3::ZERO,
                force_n: f,
                metres_per_newton: 0.01,
                full_scale_n: 20.0,
            });
            assert_eq!(count(&dl.opaque), 0);
        }
    }
}
