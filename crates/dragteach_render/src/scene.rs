//! What to draw, as plain data: the renderer turns a [`Scene`] into pixels and knows nothing
//! else of the application. All positions are in the world frame, which is the robot's base
//! frame: z up, metres.

use glam::{Mat4, Vec3};

use crate::palette::{self, Rgba};

/// One joint of a drawn arm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointPose {
    /// The joint frame in the world; the joint turns about this frame's z axis.
    pub world_from_joint: Mat4,
    /// How close the joint is to a limit, in [0, 1]: 0 mid-range, 1 at a limit. Tints the
    /// joint housing from neutral to red.
    pub limit_proximity: f32,
}

/// Sizes of the drawn arm, in metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmStyle {
    /// Radius of the links between joints.
    pub link_radius_m: f32,
    /// Radius of a joint housing.
    pub housing_radius_m: f32,
    /// Length of a joint housing along its axis.
    pub housing_length_m: f32,
    /// Radius of the base plinth.
    pub base_radius_m: f32,
    /// Height of the base plinth.
    pub base_height_m: f32,
    /// Radius of the tool flange.
    pub tool_radius_m: f32,
}

impl ArmStyle {
    /// Sizes in proportion to an arm whose chain, base to tool, is `chain_length_m` long
    /// (the paper's arm: l1 + l2 + l3 + l4 = 1.1 m).
    pub fn for_chain_length(chain_length_m: f32) -> Self {
        let k = if chain_length_m.is_finite() && chain_length_m > 0.0 {
            chain_length_m / 1.1
        } else {
            1.0
        };
        Self {
            link_radius_m: 0.02 * k,
            housing_radius_m: 0.033 * k,
            housing_length_m: 0.073 * k,
            base_radius_m: 0.065 * k,
            base_height_m: 0.03 * k,
            tool_radius_m: 0.022 * k,
        }
    }
}

impl Default for ArmStyle {
    fn default() -> Self {
        Self::for_chain_length(1.1)
    }
}

/// An arm at one configuration: its base, every joint frame and the tool frame.
///
/// Links are drawn between successive distinct frame origins, starting at the base origin;
/// frames that coincide (as the first two of a modified D-H chain may) share one point.
/// An arm whose description has visuals (a URDF's boxes, cylinders, spheres and meshes) is
/// drawn with them instead ([`ArmLook::Visuals`]).
#[derive(Debug, Clone, PartialEq)]
pub struct ArmPose {
    /// The base frame in the world.
    pub world_from_base: Mat4,
    /// The joints, base first.
    pub joints: Vec<JointPose>,
    /// The tool frame in the world (the end effector).
    pub world_from_tool: Mat4,
    /// Sizes.
    pub style: ArmStyle,
    /// What the arm is drawn with.
    pub look: ArmLook,
}

/// What an arm is drawn with.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum ArmLook {
    /// Links between the frame origins, joint housings, base plinth and tool flange.
    #[default]
    Links,
    /// The description's own visuals, placed in the world.
    Visuals {
        /// Every visual, placed.
        visuals: Vec<PlacedVisual>,
        /// By body (0: the base, i + 1: the body after joint i): true where the body is drawn
        /// as links, as [`ArmLook::Links`] draws it (a body whose mesh is missing).
        as_links: Vec<bool>,
    },
}

/// One visual of an arm's description, placed in the world.
#[derive(Debug, Clone, PartialEq)]
pub struct PlacedVisual {
    /// The body it moves with (0: the base, i + 1: the body after joint i).
    pub body: usize,
    /// The shape's own frame in the world.
    pub world_from_shape: Mat4,
    /// What is drawn.
    pub shape: VisualShape,
    /// Its linear colour; `None` takes the links' colour.
    pub colour: Option<Rgba>,
}

/// A visual's shape, in its own frame (URDF's conventions).
#[derive(Debug, Clone, PartialEq)]
pub enum VisualShape {
    /// A box centred on its frame, with these edge lengths.
    Box {
        /// Edge lengths along x, y, z.
        size_m: Vec3,
    },
    /// A cylinder along z, centred on its frame.
    Cylinder {
        /// Radius.
        radius_m: f32,
        /// Length.
        length_m: f32,
    },
    /// A capsule along z, centred on its frame: a cylinder of `length_m` with hemispheres.
    Capsule {
        /// Radius.
        radius_m: f32,
        /// Length of the cylindrical part.
        length_m: f32,
    },
    /// A sphere centred on its frame.
    Sphere {
        /// Radius.
        radius_m: f32,
    },
    /// A triangle mesh, scaled along its frame's axes.
    Mesh {
        /// The triangles (shared: the renderer uploads each mesh once).
        mesh: std::sync::Arc<crate::mesh_file::TriangleMesh>,
        /// Scale along x, y, z.
        scale: Vec3,
    },
}

/// How the grab handle is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum HandleState {
    /// Nothing happening.
    #[default]
    Idle,
    /// The pointer is over it.
    Hover,
    /// It is being dragged.
    Grabbed,
}

/// The sphere the user grabs to drag the end effector.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GrabHandle {
    /// Centre, world frame.
    pub position_m: Vec3,
    /// Radius.
    pub radius_m: f32,
    /// Idle, hovered or grabbed.
    pub state: HandleState,
}

/// The ring the user drags to turn the tool (a virtual torque), around the tool point in
/// the plane facing the camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RotationRing {
    /// Centre, world frame: the tool point.
    pub centre_m: Vec3,
    /// The ring's axis (unit): the camera's viewing direction.
    pub axis: Vec3,
    /// Radius.
    pub radius_m: f32,
    /// Idle, hovered or grabbed.
    pub state: HandleState,
}

impl RotationRing {
    /// Distance along a world ray (origin, unit direction) to where it crosses the ring's
    /// band (within `band_m` of the circle, in its plane), or `None` when it misses.
    pub fn hit(&self, origin: Vec3, dir: Vec3, band_m: f32) -> Option<f32> {
        let denom = dir.dot(self.axis);
        if denom.abs() < 1e-6 {
            return None;
        }
        let t = (self.centre_m - origin).dot(self.axis) / denom;
        if !(t.is_finite() && t >= 0.0) {
            return None;
        }
        let off = (origin + t * dir - self.centre_m).length();
        ((off - self.radius_m).abs() <= band_m).then_some(t)
    }
}

/// A force drawn as an arrow from a point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceArrow {
    /// Where the force acts (the arrow's tail), world frame.
    pub origin_m: Vec3,
    /// The force, newtons, world frame.
    pub force_n: Vec3,
    /// Arrow length per newton.
    pub metres_per_newton: f32,
    /// The magnitude drawn fully red (yellow at half of it, green at zero).
    pub full_scale_n: f32,
}

/// The ground grid in the z = 0 plane, centred on the origin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid {
    /// Half the side of the square grid.
    pub half_extent_m: f32,
    /// Distance between lines; every fifth line is drawn darker.
    pub spacing_m: f32,
}

impl Default for Grid {
    fn default() -> Self {
        Self {
            half_extent_m: 1.0,
            spacing_m: 0.1,
        }
    }
}

/// A translucent second arm, for comparing two configurations.
#[derive(Debug, Clone, PartialEq)]
pub struct Ghost {
    /// The arm.
    pub arm: ArmPose,
    /// Opacity in [0, 1].
    pub opacity: f32,
}

/// A stretch of a program's tool path, drawn as a line of tubes.
#[derive(Debug, Clone, PartialEq)]
pub struct ToolPath {
    /// The tool's points along it, in order, world frame.
    pub points_m: Vec<Vec3>,
    /// True where the program's check refused this stretch (drawn red).
    pub refused: bool,
}

/// What a zone box does, which sets its colour.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ZoneStyle {
    /// The arm stays inside (green).
    KeepIn,
    /// The arm stays outside (red).
    KeepOut,
}

/// A keep-in or keep-out zone: an axis-aligned box in the world frame, drawn translucent
/// with its edges.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ZoneBox {
    /// The lowest corner.
    pub min_m: Vec3,
    /// The highest corner.
    pub max_m: Vec3,
    /// Keep-in or keep-out.
    pub style: ZoneStyle,
}

/// A floor the arm stays above: a translucent square at height `z_m`, centred under the
/// base.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FloorPlane {
    /// The height, metres.
    pub z_m: f32,
    /// Half the side of the drawn square.
    pub half_extent_m: f32,
}

/// Everything the renderer draws in one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// The arm.
    pub arm: Option<ArmPose>,
    /// A translucent second configuration.
    pub ghost: Option<Ghost>,
    /// More translucent arms: a program's waypoints, drawn like `ghost`.
    pub ghosts: Vec<Ghost>,
    /// A program's tool path, stretch by stretch.
    pub tool_path: Vec<ToolPath>,
    /// The grab handle at the end effector.
    pub handle: Option<GrabHandle>,
    /// The rotation ring around it (in the full pose task).
    pub ring: Option<RotationRing>,
    /// The force applied by the hand.
    pub force: Option<ForceArrow>,
    /// The target (commanded) point.
    pub target_m: Option<Vec3>,
    /// Recent end-effector positions, oldest first; drawn fading with age.
    pub trail_m: Vec<Vec3>,
    /// Recorded teach waypoints.
    pub waypoints_m: Vec<Vec3>,
    /// The recorded path, as a polyline.
    pub path_m: Vec<Vec3>,
    /// The ground grid.
    pub grid: Option<Grid>,
    /// Length of the drawn world axes (x red, y green, z blue); none when `None`.
    pub axes_length_m: Option<f32>,
    /// Keep-in and keep-out boxes, drawn translucent after everything opaque.
    pub zones: Vec<ZoneBox>,
    /// Floors, drawn as translucent squares.
    pub floors: Vec<FloorPlane>,
    /// The background colour as displayed (sRGB-encoded, like a colour picker's).
    pub background: Rgba,
}

impl Scene {
    /// Distance along a world ray (origin, unit direction) to the grab handle, or `None`
    /// when the ray misses it or there is no handle. With [`crate::Camera::pixel_to_ray`]
    /// this tells whether the pointer is on the end effector.
    pub fn handle_hit(&self, origin: Vec3, dir: Vec3) -> Option<f32> {
        let handle = self.handle.as_ref()?;
        crate::camera::ray_sphere_hit(origin, dir, handle.position_m, handle.radius_m)
    }
}

impl Default for Scene {
    /// An empty scene with the ground grid and world axes.
    fn default() -> Self {
        Self {
            arm: None,
            ghost: None,
            ghosts: Vec::new(),
            tool_path: Vec::new(),
            handle: None,
            ring: None,
            force: None,
            target_m: None,
            trail_m: Vec::new(),
            waypoints_m: Vec::new(),
            path_m: Vec::new(),
            grid: Some(Grid::default()),
            axes_length_m: Some(0.15),
            zones: Vec::new(),
            floors: Vec::new(),
            background: palette::BACKGROUND_DISPLAY,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ray_through_the_handle_hits_it_and_one_beside_it_misses() {
        let mut scene = Scene::default();
        assert_eq!(scene.handle_hit(Vec3::ZERO, Vec3::X), None);
        scene.handle = Some(GrabHandle {
            position_m: Vec3::new(1.0, 0.0, 0.5),
            radius_m: 0.05,
            state: HandleState::Idle,
        });
        let hit = scene.handle_hit(Vec3::new(0.0, 0.0, 0.5), Vec3::X);
        assert!(hit.is_some_and(|t| (t - 0.95).abs() < 1e-6), "{hit:?}");
        assert_eq!(scene.handle_hit(Vec3::new(0.0, 0.0, 0.6), Vec3::X), None);
    }

    #[test]
    fn a_ray_hits_the_ring_on_its_band_and_not_at_its_centre() {
        let ring = RotationRing {
            centre_m: Vec3::new(1.0, 0.0, 0.5),
            axis: Vec3::X,
            radius_m: 0.1,
            state: HandleState::Idle,
        };
        let on = ring.hit(Vec3::new(0.0, 0.1, 0.5), Vec3::X, 0.01);
        assert!(on.is_some_and(|t| (t - 1.0).abs() < 1e-6), "{on:?}");
        assert_eq!(ring.hit(Vec3::new(0.0, 0.0, 0.5), Vec3::X, 0.01), None);
        assert_eq!(ring.hit(Vec3::new(0.0, 0.2, 0.5), Vec3::X, 0.01), None);
        assert_eq!(ring.hit(Vec3::new(0.0, 0.1, 0.5), Vec3::Y, 0.01), None);
    }
}
