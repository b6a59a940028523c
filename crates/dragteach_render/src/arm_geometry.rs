//! The solids an arm is drawn with: base plinth, links, joint housings, tool flange.

use std::sync::Arc;

use glam::{Mat4, Vec3};

use crate::instance::{Instance, along, ball};
use crate::mesh::{SHAPE_COUNT, Shape};
use crate::mesh_file::TriangleMesh;
use crate::palette::{self, Rgba};
use crate::scene::{ArmLook, ArmPose, PlacedVisual, VisualShape};

/// Points closer than this are one point of the arm's skeleton.
const SAME_POINT_M: f32 = 1e-4;

/// How to colour an arm: its own palette, or one translucent colour for a ghost.
#[derive(Debug, Clone, Copy)]
pub(crate) enum ArmPaint {
    /// Links, housings tinted by limit proximity, base and tool in their own colours.
    Solid,
    /// Everything in one colour.
    Ghost(Rgba),
}

/// The skeleton of an arm: the base origin, then each distinct frame origin, tool last.
pub(crate) fn skeleton(arm: &ArmPose) -> Vec<Vec3> {
    let mut points = vec![arm.world_from_base.w_axis.truncate()];
    let origins = arm
        .joints
        .iter()
        .map(|j| j.world_from_joint.w_axis.truncate())
        .chain(std::iter::once(arm.world_from_tool.w_axis.truncate()));
    for p in origins {
        if points
            .last()
            .is_none_or(|last| last.distance(p) > SAME_POINT_M)
        {
            points.push(p);
        }
    }
    points
}

/// Where joint `i`'s housing is centred. A housing sits on its frame origin, except where
/// that origin coincides with the next joint's (a modified D-H shoulder) and the link
/// arriving there runs along the joint axis: then it slides down that link, so the two
/// housings do not overlap (for the paper's arm: the base yaw collar below the shoulder).
fn housing_centre(arm: &ArmPose, i: usize) -> Vec3 {
    let frame = arm.joints[i].world_from_joint;
    let origin = frame.w_axis.truncate();
    let axis = frame.z_axis.truncate().normalize_or_zero();
    let next = arm
        .joints
        .get(i + 1)
        .map_or(arm.world_from_tool, |j| j.world_from_joint)
        .w_axis
        .truncate();
    let previous = if i == 0 {
        arm.world_from_base.w_axis.truncate()
    } else {
        arm.joints[i - 1].world_from_joint.w_axis.truncate()
    };
    let incoming = (origin - previous).normalize_or_zero();
    let shared = origin.distance(next) < SAME_POINT_M;
    if shared && incoming.dot(axis).abs() > 0.9 {
        let shift = arm.style.housing_length_m * 0.5 + arm.style.housing_radius_m * 1.2;
        origin - incoming * shift.min(origin.distance(previous) * 0.5)
    } else {
        origin
    }
}

/// A mesh's instances in one frame.
#[derive(Debug)]
pub(crate) struct MeshInstances {
    /// The mesh.
    pub mesh: Arc<TriangleMesh>,
    /// Where it is drawn, and in what colour.
    pub instances: Vec<Instance>,
}

/// Where an arm's solids go: the unit shapes' instances by [`Shape::index`], and the
/// meshes' by mesh.
pub(crate) struct Solids<'a> {
    pub shapes: &'a mut [Vec<Instance>; SHAPE_COUNT],
    pub meshes: &'a mut Vec<MeshInstances>,
}

impl Solids<'_> {
    fn shape(&mut self, shape: Shape, m: Option<Mat4>, c: Rgba) {
        if let Some(inst) = m.and_then(|m| Instance::new(m, c)) {
            self.shapes[shape.index()].push(inst);
        }
    }

    fn mesh(&mut self, mesh: &Arc<TriangleMesh>, m: Mat4, c: Rgba) {
        let Some(inst) = Instance::new(m, c) else {
            return;
        };
        match self.meshes.iter_mut().find(|e| Arc::ptr_eq(&e.mesh, mesh)) {
            Some(entry) => entry.instances.push(inst),
            None => self.meshes.push(MeshInstances {
                mesh: Arc::clone(mesh),
                instances: vec![inst],
            }),
        }
    }
}

/// Appends the arm's solids to `out`: its visuals where it has them, else links, housings,
/// base and tool.
pub(crate) fn push_arm(arm: &ArmPose, paint: ArmPaint, out: &mut Solids<'_>) {
    match &arm.look {
        ArmLook::Links => push_links(arm, paint, out.shapes),
        ArmLook::Visuals { visuals, as_links } => {
            for visual in visuals {
                push_visual(arm, visual, paint, out);
            }
            for (body, _) in as_links.iter().enumerate().filter(|(_, l)| **l) {
                push_body_as_links(arm, body, paint, out);
            }
        }
    }
}

/// The limit proximity from which a visual turns toward red.
const VISUAL_TINT_FROM: f32 = 0.6;

/// One visual, in its colour tinted toward red as the joint that moves its body nears a
/// limit.
fn push_visual(arm: &ArmPose, visual: &PlacedVisual, paint: ArmPaint, out: &mut Solids<'_>) {
    let c = match paint {
        ArmPaint::Ghost(c) => c,
        ArmPaint::Solid => {
            let own = visual.colour.unwrap_or(palette::LINK);
            let proximity = visual
                .body
                .checked_sub(1)
                .and_then(|j| arm.joints.get(j))
                .map_or(0.0, |j| j.limit_proximity);
            // A whole link tinted at every step off mid-range would read as a colour of its
            // own: it turns red over the last stretch before the limit only.
            let t = ((proximity - VISUAL_TINT_FROM) / (1.0 - VISUAL_TINT_FROM)).clamp(0.0, 1.0);
            palette::mix(own, palette::HOUSING_AT_LIMIT, t * t * (3.0 - 2.0 * t))
        }
    };
    let m = visual.world_from_shape;
    match &visual.shape {
        VisualShape::Box { size_m } => {
            out.shape(Shape::Cube, Some(m * Mat4::from_scale(*size_m)), c)
        }
        VisualShape::Sphere { radius_m } => {
            out.shape(
                Shape::Sphere,
                Some(m * Mat4::from_scale(Vec3::splat(*radius_m))),
                c,
            );
        }
        VisualShape::Cylinder { radius_m, length_m } => {
            out.shape(
                Shape::Cylinder,
                Some(m * centred_cylinder(*radius_m, *length_m)),
                c,
            );
        }
        VisualShape::Capsule { radius_m, length_m } => {
            out.shape(
                Shape::Cylinder,
                Some(m * centred_cylinder(*radius_m, *length_m)),
                c,
            );
            for end in [-0.5, 0.5] {
                let centre = Vec3::new(0.0, 0.0, end * length_m);
                out.shape(Shape::Sphere, Some(m * ball(centre, *radius_m)), c);
            }
        }
        VisualShape::Mesh { mesh, scale } => out.mesh(mesh, m * Mat4::from_scale(*scale), c),
    }
}

/// The unit cylinder (z from 0 to 1) as one of `length` centred on the origin.
fn centred_cylinder(radius: f32, length: f32) -> Mat4 {
    Mat4::from_translation(Vec3::new(0.0, 0.0, -0.5 * length))
        * Mat4::from_scale(Vec3::new(radius, radius, length))
}

/// One body drawn as [`ArmLook::Links`] draws it: the link from its frame's origin to the
/// next, the housing of the joint that moves it, and the plinth (the base) or the tool
/// flange (the last body).
fn push_body_as_links(arm: &ArmPose, body: usize, paint: ArmPaint, out: &mut Solids<'_>) {
    let style = &arm.style;
    let colour = |own: Rgba| match paint {
        ArmPaint::Solid => own,
        ArmPaint::Ghost(c) => c,
    };
    let n = arm.joints.len();
    if body > n {
        return;
    }
    let origin_of = |b: usize| {
        if b == 0 {
            arm.world_from_base.w_axis.truncate()
        } else {
            arm.joints[b - 1].world_from_joint.w_axis.truncate()
        }
    };
    let start = origin_of(body);
    let end = if body < n {
        origin_of(body + 1)
    } else {
        arm.world_from_tool.w_axis.truncate()
    };
    if body == 0 {
        let up = arm.world_from_base.z_axis.truncate().normalize_or_zero();
        out.shape(
            Shape::Cylinder,
            along(start, start + up * style.base_height_m, style.base_radius_m),
            colour(palette::BASE),
        );
    }
    out.shape(
        Shape::Cylinder,
        along(start, end, style.link_radius_m),
        colour(palette::LINK),
    );
    out.shape(
        Shape::Sphere,
        Some(ball(end, style.link_radius_m)),
        colour(palette::LINK),
    );
    if let Some(joint) = body.checked_sub(1).map(|j| (j, &arm.joints[j])) {
        let (j, pose) = joint;
        let centre = housing_centre(arm, j);
        let axis = pose.world_from_joint.z_axis.truncate().normalize_or_zero();
        let half = axis * (0.5 * style.housing_length_m);
        out.shape(
            Shape::Cylinder,
            along(centre - half, centre + half, style.housing_radius_m),
            colour(palette::housing_tint(pose.limit_proximity)),
        );
    }
    if body == n {
        let dir = (end - start).normalize_or_zero();
        let thickness = style.tool_radius_m * 0.8;
        out.shape(
            Shape::Cylinder,
            along(end - dir * thickness, end, style.tool_radius_m),
            colour(palette::TOOL),
        );
    }
}

/// Appends the arm's links, housings, base and tool, by shape, to `out`.
fn push_links(arm: &ArmPose, paint: ArmPaint, out: &mut [Vec<Instance>; SHAPE_COUNT]) {
    let style = &arm.style;
    let colour = |own: Rgba| match paint {
        ArmPaint::Solid => own,
        ArmPaint::Ghost(c) => c,
    };
    let mut push = |shape: Shape, m: Option<Mat4>, c: Rgba| {
        if let Some(inst) = m.and_then(|m| Instance::new(m, c)) {
            out[shape.index()].push(inst);
        }
    };

    // Base plinth, standing on the base frame's xy plane.
    let base = arm.world_from_base;
    let base_origin = base.w_axis.truncate();
    let base_up = base.z_axis.truncate().normalize_or_zero();
    push(
        Shape::Cylinder,
        along(
            base_origin,
            base_origin + base_up * style.base_height_m,
            style.base_radius_m,
        ),
        colour(palette::BASE),
    );

    // Links between skeleton points, with a ball at each bend.
    let points = skeleton(arm);
    for pair in points.windows(2) {
        push(
            Shape::Cylinder,
            along(pair[0], pair[1], style.link_radius_m),
            colour(palette::LINK),
        );
    }
    for p in points.iter().skip(1) {
        push(
            Shape::Sphere,
            Some(ball(*p, style.link_radius_m)),
            colour(palette::LINK),
        );
    }

    // Joint housings along each joint axis, tinted by limit proximity.
    for (i, joint) in arm.joints.iter().enumerate() {
        let centre = housing_centre(arm, i);
        let axis = joint.world_from_joint.z_axis.truncate().normalize_or_zero();
        let half = axis * (0.5 * style.housing_length_m);
        let tint = palette::housing_tint(joint.limit_proximity);
        push(
            Shape::Cylinder,
            along(centre - half, centre + half, style.housing_radius_m),
            colour(tint),
        );
    }

    // Tool flange: a short disc across the last link, ending at the tool point.
    if let [.., before, tool] = points.as_slice() {
        let dir = (*tool - *before).normalize_or_zero();
        let thickness = style.tool_radius_m * 0.8;
        push(
            Shape::Cylinder,
            along(*tool - dir * thickness, *tool, style.tool_radius_m),
            colour(palette::TOOL),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{ArmStyle, JointPose};

    fn joint(origin: Vec3, z: Vec3) -> JointPose {
        let x = z.any_orthonormal_vector();
        let y = z.cross(x);
        JointPose {
            world_from_joint: Mat4::from_cols(
                x.extend(0.0),
                y.extend(0.0),
                z.extend(0.0),
                origin.extend(1.0),
            ),
            limit_proximity: 0.0,
        }
    }

    fn shoulder_arm() -> ArmPose {
        ArmPose {
            world_from_base: Mat4::IDENTITY,
            joints: vec![
                joint(Vec3::new(0.0, 0.0, 0.3), Vec3::Z),
                joint(Vec3::new(0.0, 0.0, 0.3), Vec3::Y),
                joint(Vec3::new(0.3, 0.0, 0.3), Vec3::Y),
            ],
            world_from_tool: Mat4::from_translation(Vec3::new(0.5, 0.0, 0.3)),
            style: ArmStyle::default(),
            look: ArmLook::Links,
        }
    }

    #[test]
    fn coincident_frames_share_one_skeleton_point() {
        let points = skeleton(&shoulder_arm());
        assert_eq!(points.len(), 4);
        assert_eq!(points[1], Vec3::new(0.0, 0.0, 0.3));
    }

    #[test]
    fn the_base_collar_slides_below_the_shoulder() {
        let arm = shoulder_arm();
        let collar = housing_centre(&arm, 0);
        assert!(collar.z < 0.3 - arm.style.housing_length_m * 0.5 - arm.style.housing_radius_m);
        assert!(collar.z > 0.0);
        assert_eq!(housing_centre(&arm, 1), Vec3::new(0.0, 0.0, 0.3));
    }

    #[test]
    fn an_arm_gives_base_links_housings_and_tool() {
        let mut out: [Vec<Instance>; SHAPE_COUNT] = Default::default();
        push_links(&shoulder_arm(), ArmPaint::Solid, &mut out);
        // Base + 3 links + 3 housings + tool flange.
        assert_eq!(out[Shape::Cylinder.index()].len(), 8);
        assert_eq!(out[Shape::Sphere.index()].len(), 3);
        let mut ghost: [Vec<Instance>; SHAPE_COUNT] = Default::default();
        push_links(
            &shoulder_arm(),
            ArmPaint::Ghost([0.0, 0.0, 1.0, 0.3]),
            &mut ghost,
        );
        assert!(
            ghost
                .iter()
                .flatten()
                .all(|i| i.colour == [0.0, 0.0, 1.0, 0.3])
        );
    }
}
