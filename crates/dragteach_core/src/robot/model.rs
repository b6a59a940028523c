//! The kinematic model: a serial chain of fixed transforms and joint axes, from the base
//! frame to the tool frame. Every way of describing a robot (a modified D-H table, a URDF)
//! builds one of these; [`crate::Robot`] validates it and walks it.
//!
//! Each joint has a frame in which it moves about (revolute) or along (prismatic) its z
//! axis; `parent_from_joint` places that frame, at q = 0, in the frame of the body before
//! it (the base frame for the first joint). The body after joint i is that joint's frame
//! moved by the joint: `Rot_z(q_i)` or `Trans_z(q_i)`. So the tool frame is
//!
//! `base_from_tool = P_1 · M_1(q_1) · P_2 · M_2(q_2) ⋯ P_n · M_n(q_n) · T`
//!
//! with `P_i` the joints' `parent_from_joint`, `M_i` their motion and `T` the model's
//! `last_body_from_tool`. Fixed joints of a URDF are folded into these transforms at load,
//! and a joint axis that is not z is turned onto z by a fixed rotation folded into the
//! transforms on either side.

use nalgebra::{IsometryMatrix3, Matrix3, Rotation3, Translation3, Vector3};

/// A rigid transform, with its rotation as a matrix (products of them stay exact to
/// rounding, and the chain walk uses the matrices as they are).
pub type Transform = IsometryMatrix3<f64>;

/// How a joint moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum JointKind {
    /// A rotation about the joint's z axis, within limits (radians).
    Revolute,
    /// A rotation about the joint's z axis without limits of its own in the description;
    /// the model gives it [`CONTINUOUS_LIMIT_RAD`] either way.
    Continuous,
    /// A translation along the joint's z axis (metres).
    Prismatic,
}

impl JointKind {
    /// True for a translation.
    pub fn is_prismatic(self) -> bool {
        self == JointKind::Prismatic
    }

    /// The URDF `type` attribute.
    pub fn urdf_name(self) -> &'static str {
        match self {
            JointKind::Revolute => "revolute",
            JointKind::Continuous => "continuous",
            JointKind::Prismatic => "prismatic",
        }
    }
}

/// The limits given to a continuous joint, radians either side of zero: one turn, so that
/// W (which needs a finite range) is defined and the joint can reach every angle.
pub const CONTINUOUS_LIMIT_RAD: f64 = std::f64::consts::PI;

/// A joint's limits. Positions in radians (revolute) or metres (prismatic), speeds and
/// accelerations per second likewise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    /// Lower position limit.
    pub min: f64,
    /// Upper position limit.
    pub max: f64,
    /// Speed limit.
    pub max_velocity: f64,
    /// Acceleration limit.
    pub max_acceleration: f64,
    /// Jerk limit: what a planned motion (a teach program) keeps to; the controller's
    /// envelope does not limit jerk.
    pub max_jerk: f64,
    /// Torque (N·m) or force (N) limit, where the description gives one. Kept and written
    /// back out; nothing in the controller uses it yet.
    pub max_effort: Option<f64>,
}

/// One moving joint of the chain.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelJoint {
    /// Its name (a URDF joint's name; the D-H table's display name).
    pub name: String,
    /// How it moves.
    pub kind: JointKind,
    /// The joint's frame at q = 0 in the frame of the body before it.
    pub parent_from_joint: Transform,
    /// Its limits.
    pub limits: JointLimits,
}

/// A drawing primitive of a URDF `<visual>`, in metres.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// A box centred on its frame.
    Box {
        /// Edge lengths along x, y, z.
        size_m: [f64; 3],
    },
    /// A cylinder along its frame's z axis, centred on its frame.
    Cylinder {
        /// Radius.
        radius_m: f64,
        /// Length.
        length_m: f64,
    },
    /// A capsule along its frame's z axis (URDF 1.2): a cylinder with hemispherical ends.
    Capsule {
        /// Radius.
        radius_m: f64,
        /// Length of the cylindrical part.
        length_m: f64,
    },
    /// A sphere centred on its frame.
    Sphere {
        /// Radius.
        radius_m: f64,
    },
    /// A mesh file, as the description names it (not loaded by the core).
    Mesh {
        /// The file name or URI.
        filename: String,
        /// Scale along x, y, z.
        scale: [f64; 3],
    },
}

/// Something drawn on a body of the chain.
#[derive(Debug, Clone, PartialEq)]
pub struct Visual {
    /// The body it moves with: 0 for the base, i + 1 for the body after joint i.
    pub body: usize,
    /// The shape's frame in the body's frame.
    pub body_from_shape: Transform,
    /// What is drawn.
    pub shape: Shape,
    /// Its colour (red, green, blue, alpha in 0..=1), where the description gives one.
    pub rgba: Option<[f64; 4]>,
}

/// A serial chain: what [`crate::Robot`] is built from.
#[derive(Debug, Clone, PartialEq)]
pub struct KinematicModel {
    /// A display name.
    pub name: String,
    /// Where the numbers come from (written as a comment into URDF).
    pub source: String,
    /// The moving joints, base first.
    pub joints: Vec<ModelJoint>,
    /// The tool frame (its origin is the tool point) in the frame of the last body.
    pub last_body_from_tool: Transform,
    /// The home configuration; the middle of each range when `None`.
    pub home: Option<Vec<f64>>,
    /// Link names: the base, then the body after each joint (one more than the joints).
    /// Empty names are given defaults when written out.
    pub body_names: Vec<String>,
    /// The tool frame's name (a URDF link).
    pub tool_name: String,
    /// What is drawn, per body. May be empty.
    pub visuals: Vec<Visual>,
    /// What hangs on the force sensor at the tool, as a calibration estimated it (see
    /// [`crate::payload`]); `None` when none is stored.
    pub payload: Option<crate::payload::Payload>,
}

/// `Rot_x(alpha) · Rot_z(theta)` as a matrix, entry by entry (the rotation of a modified
/// D-H row).
pub(crate) fn rot_x_rot_z(cos_alpha: f64, sin_alpha: f64, theta: f64) -> Matrix3<f64> {
    let (s, c) = theta.sin_cos();
    let (ca, sa) = (cos_alpha, sin_alpha);
    Matrix3::new(c, -s, 0.0, s * ca, c * ca, -sa, s * sa, c * sa, ca)
}

/// The transform of a modified D-H row with the joint at zero:
/// `Rot_x(alpha) · Trans_x(a) · Rot_z(theta) · Trans_z(d)`.
pub fn dh_transform(a_m: f64, alpha_rad: f64, theta_rad: f64, d_m: f64) -> Transform {
    let (sa, ca) = alpha_rad.sin_cos();
    Transform::from_parts(
        Translation3::new(a_m, -sa * d_m, ca * d_m),
        Rotation3::from_matrix_unchecked(rot_x_rot_z(ca, sa, theta_rad)),
    )
}

/// A transform from a URDF origin: translation `xyz`, then the rotation of fixed-axis roll,
/// pitch and yaw, `Rot_z(yaw) · Rot_y(pitch) · Rot_x(roll)`.
pub fn transform_from_xyz_rpy(xyz: [f64; 3], rpy: [f64; 3]) -> Transform {
    Transform::from_parts(
        Translation3::new(xyz[0], xyz[1], xyz[2]),
        Rotation3::from_euler_angles(rpy[0], rpy[1], rpy[2]),
    )
}

/// The URDF origin of a transform: `xyz` and roll, pitch, yaw.
pub fn xyz_rpy_of(t: &Transform) -> ([f64; 3], [f64; 3]) {
    let (r, p, y) = t.rotation.euler_angles();
    let v = t.translation.vector;
    ([v.x, v.y, v.z], [r, p, y])
}

/// A rotation that takes z onto the unit vector `axis`: the shortest one, or a half turn
/// about x when `axis` is −z. The identity for z itself, so chains whose axes are already z
/// are left as they are.
pub fn z_onto(axis: &Vector3<f64>) -> Rotation3<f64> {
    // About z × axis by the angle between them (accurate however close to ±z the axis is).
    let cross = Vector3::z().cross(axis);
    let sin = cross.norm();
    if sin == 0.0 {
        return if axis.z > 0.0 {
            Rotation3::identity()
        } else {
            Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
        };
    }
    Rotation3::from_axis_angle(
        &nalgebra::Unit::new_unchecked(cross / sin),
        sin.atan2(axis.z),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn z_is_turned_onto_every_axis() {
        for axis in [
            Vector3::z(),
            -Vector3::z(),
            Vector3::x(),
            -Vector3::y(),
            Vector3::new(1.0, -2.0, 0.5).normalize(),
            Vector3::new(1e-9, 0.0, -1.0).normalize(),
        ] {
            let r = z_onto(&axis);
            assert!((r * Vector3::z() - axis).norm() < 1e-12, "{axis:?}");
        }
        assert_eq!(z_onto(&Vector3::z()), Rotation3::identity());
    }

    #[test]
    fn rpy_is_fixed_axis_roll_then_pitch_then_yaw() {
        let (r, p, y) = (0.3, -0.7, 1.9);
        let t = transform_from_xyz_rpy([0.0; 3], [r, p, y]);
        let expected = Rotation3::from_axis_angle(&Vector3::z_axis(), y)
            * Rotation3::from_axis_angle(&Vector3::y_axis(), p)
            * Rotation3::from_axis_angle(&Vector3::x_axis(), r);
        assert!((t.rotation.matrix() - expected.matrix()).amax() < 1e-15);
        let (_, rpy) = xyz_rpy_of(&t);
        assert!((rpy[0] - r).abs() < 1e-14 && (rpy[1] - p).abs() < 1e-14);
        assert!((rpy[2] - y).abs() < 1e-14);
    }

    #[test]
    fn a_dh_row_is_its_four_elementary_transforms() {
        let (a, alpha, theta, d) = (0.2, 0.9, -0.4, 0.35);
        let t = dh_transform(a, alpha, theta, d);
        let expected = Rotation3::from_axis_angle(&Vector3::x_axis(), alpha)
            * Translation3::new(a, 0.0, 0.0)
            * Rotation3::from_axis_angle(&Vector3::z_axis(), theta)
            * Translation3::new(0.0, 0.0, d);
        assert!((t.to_homogeneous() - expected.to_homogeneous()).amax() < 1e-15);
    }
}
