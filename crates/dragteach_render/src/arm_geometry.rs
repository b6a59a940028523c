//! The solids an arm is drawn with: base plinth, links, joint housings, tool flange.

use glam::{Mat4, Vec3};

use crate::instance::{Instance, along, ball};
use crate::mesh::{SHAPE_COUNT, Shape};
use crate::palette::{self, Rgba};
use crate::scene::ArmPose;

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

/// Appends the arm's solids, by shape, to `out`.
pub(crate) fn push_arm(arm: &ArmPose, paint: ArmPaint, out: &mut [Vec<Instance>; SHAPE_COUNT]) {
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
        push_arm(&shoulder_arm(), ArmPaint::Solid, &mut out);
        // Base + 3 links + 3 housings + tool flange.
        assert_eq!(out[Shape::Cylinder.index()].len(), 8);
        assert_eq!(out[Shape::Sphere.index()].len(), 3);
        let mut ghost: [Vec<Instance>; SHAPE_COUNT] = Default::default();
        push_arm(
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
