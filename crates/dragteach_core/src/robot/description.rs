//! The modified (Craig) Denavit-Hartenberg description of a robot, as the JSON files of
//! `assets/robots/` write it (Table 1 of the paper): one way to build a
//! [`KinematicModel`], and the form a model is given back in when its transforms have it.

use serde::{Deserialize, Serialize};

use super::model::{JointKind, JointLimits, KinematicModel, ModelJoint, Transform, dh_transform};
use super::{DEFAULT_ACCELERATION_TIME_S, DEFAULT_JERK_TIME_S};
use crate::error::RobotError;

/// One row of a modified D-H table: `Rot_x(alpha) · Trans_x(a) · Rot_z(theta) · Trans_z(d)`,
/// with `theta = q + theta_offset`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointDescription {
    /// A display name.
    #[serde(default)]
    pub name: String,
    /// a_{i-1}: translation along the previous x axis, metres.
    pub a_m: f64,
    /// α_{i-1}: rotation about the previous x axis, radians.
    pub alpha_rad: f64,
    /// d_i: translation along this joint's z axis, metres.
    pub d_m: f64,
    /// Added to the joint value to give the D-H θ.
    #[serde(default)]
    pub theta_offset_rad: f64,
    /// Lower joint limit.
    pub min_rad: f64,
    /// Upper joint limit.
    pub max_rad: f64,
    /// Joint speed limit, rad/s.
    #[serde(default = "default_joint_velocity")]
    pub max_velocity_rad_per_s: f64,
    /// Joint acceleration limit, rad/s². When left out: the velocity limit reached in
    /// [`DEFAULT_ACCELERATION_TIME_S`] (5 × the velocity limit per second).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_acceleration_rad_per_s2: Option<f64>,
    /// Joint jerk limit, rad/s³: what a planned motion (a teach program) keeps to; the
    /// controller's envelope does not limit jerk. When left out: the acceleration limit
    /// reached in [`DEFAULT_JERK_TIME_S`] (10 × the acceleration limit per second).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_jerk_rad_per_s3: Option<f64>,
}

/// The speed limit of a joint whose description leaves it out, rad/s (per second for a
/// prismatic joint of a URDF without one of its own: metres per second).
pub const DEFAULT_JOINT_VELOCITY: f64 = 1.0;

fn default_joint_velocity() -> f64 {
    DEFAULT_JOINT_VELOCITY
}

/// The fixed last row of the table, from the last joint's frame to the tool point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct ToolDescription {
    /// Translation along the last joint's x axis.
    pub a_m: f64,
    /// Rotation about the last joint's x axis.
    #[serde(default)]
    pub alpha_rad: f64,
    /// Translation along the tool's z axis.
    #[serde(default)]
    pub d_m: f64,
    /// Fixed rotation about z.
    #[serde(default)]
    pub theta_rad: f64,
}

/// A robot as written in a JSON file (`assets/robots/*.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobotDescription {
    /// A display name.
    pub name: String,
    /// Where the numbers come from.
    #[serde(default)]
    pub source: String,
    /// `"modified_dh"` for a robot to build; [`NO_DH_FORM`] in the description of a robot
    /// whose chain has no D-H form (see [`crate::Robot::description`]).
    pub convention: String,
    /// The joints, base first.
    pub joints: Vec<JointDescription>,
    /// From the last joint to the tool point.
    #[serde(default)]
    pub tool: ToolDescription,
    /// The home configuration; the middle of each range if omitted.
    #[serde(default)]
    pub home_rad: Option<Vec<f64>>,
    /// What hangs on the force sensor at the tool ([`crate::payload`]), when calibrated.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub payload: Option<crate::payload::Payload>,
}

/// The convention of a description that holds only a robot's name and source: its chain
/// (from URDF, say) has no modified D-H form. No robot can be built from it.
pub const NO_DH_FORM: &str = "none";

/// A D-H row with its trigonometry worked out once at load time.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct DhRow {
    pub a: f64,
    pub d: f64,
    pub cos_alpha: f64,
    pub sin_alpha: f64,
    pub theta_offset: f64,
}

/// How far a transform may be from the D-H form, in its matrix entries and metres, to be
/// given one: what rounding leaves of a D-H row written out and read back.
const DH_FORM_TOL: f64 = 1e-12;

impl DhRow {
    pub(crate) fn new(a: f64, alpha: f64, d: f64, theta_offset: f64) -> Self {
        Self {
            a,
            d,
            cos_alpha: alpha.cos(),
            sin_alpha: alpha.sin(),
            theta_offset,
        }
    }

    /// The row of a transform of the form `Rot_x(α) · Trans_x(a) · Rot_z(θ) · Trans_z(d)`,
    /// when it has that form: its rotation leaves x's component of z at zero (then it is
    /// `Rot_x(α) · Rot_z(θ)`, with z onto `(0, −sin α, cos α)` and x's row
    /// `(cos θ, −sin θ, 0)`), and its translation is `(a, −d sin α, d cos α)`.
    pub(crate) fn of_transform(t: &Transform) -> Option<(Self, f64)> {
        let r = t.rotation.matrix();
        let v = t.translation.vector;
        if r[(0, 2)].abs() > DH_FORM_TOL {
            return None;
        }
        let alpha = (-r[(1, 2)]).atan2(r[(2, 2)]);
        let theta = (-r[(0, 1)]).atan2(r[(0, 0)]);
        let (sa, ca) = alpha.sin_cos();
        // The translation's part across the common normal must vanish.
        if (ca * v.y + sa * v.z).abs() > DH_FORM_TOL {
            return None;
        }
        let d = ca * v.z - sa * v.y;
        Some((Self::new(v.x, alpha, d, theta), alpha))
    }
}

impl RobotDescription {
    /// The chain this table describes. Checks the convention and that the table's numbers
    /// are finite; the limits and the rest are checked when a [`crate::Robot`] is built.
    pub fn to_model(&self) -> Result<KinematicModel, RobotError> {
        if self.convention != "modified_dh" {
            return Err(RobotError::Convention {
                convention: self.convention.clone(),
            });
        }
        if let Some(p) = &self.payload {
            p.validate().map_err(RobotError::Payload)?;
        }
        let mut joints = Vec::with_capacity(self.joints.len());
        for (i, j) in self.joints.iter().enumerate() {
            for (field, value) in [
                ("a_m", j.a_m),
                ("alpha_rad", j.alpha_rad),
                ("d_m", j.d_m),
                ("theta_offset_rad", j.theta_offset_rad),
            ] {
                if !value.is_finite() {
                    return Err(RobotError::NonFinite { joint: i, field });
                }
            }
            let max_acceleration = j
                .max_acceleration_rad_per_s2
                .unwrap_or(j.max_velocity_rad_per_s / DEFAULT_ACCELERATION_TIME_S);
            joints.push(ModelJoint {
                name: if j.name.is_empty() {
                    format!("joint{}", i + 1)
                } else {
                    j.name.clone()
                },
                kind: JointKind::Revolute,
                parent_from_joint: dh_transform(j.a_m, j.alpha_rad, j.theta_offset_rad, j.d_m),
                limits: JointLimits {
                    min: j.min_rad,
                    max: j.max_rad,
                    max_velocity: j.max_velocity_rad_per_s,
                    max_acceleration,
                    max_jerk: j
                        .max_jerk_rad_per_s3
                        .unwrap_or(max_acceleration / DEFAULT_JERK_TIME_S),
                    max_effort: None,
                },
            });
        }
        let t = &self.tool;
        for (field, value) in [
            ("a_m", t.a_m),
            ("alpha_rad", t.alpha_rad),
            ("d_m", t.d_m),
            ("theta_rad", t.theta_rad),
        ] {
            if !value.is_finite() {
                return Err(RobotError::NonFinite {
                    joint: self.joints.len(),
                    field,
                });
            }
        }
        let mut body_names = vec!["base_link".to_owned()];
        body_names.extend((1..=joints.len()).map(|i| format!("link{i}")));
        Ok(KinematicModel {
            name: self.name.clone(),
            source: self.source.clone(),
            joints,
            last_body_from_tool: dh_transform(t.a_m, t.alpha_rad, t.theta_rad, t.d_m),
            home: self.home_rad.clone(),
            body_names,
            tool_name: "tool".to_owned(),
            visuals: Vec::new(),
            payload: self.payload,
        })
    }

    /// The D-H rows of the table and of its tool (with the tool's θ as the offset).
    pub(crate) fn rows(&self) -> (Vec<DhRow>, DhRow) {
        let rows = self
            .joints
            .iter()
            .map(|j| DhRow::new(j.a_m, j.alpha_rad, j.d_m, j.theta_offset_rad))
            .collect();
        let t = &self.tool;
        (rows, DhRow::new(t.a_m, t.alpha_rad, t.d_m, t.theta_rad))
    }

    /// The D-H description of a chain whose joints are revolute and whose every transform
    /// has the D-H form (a URDF written from a D-H table, say), with its rows; `None`
    /// otherwise.
    pub(crate) fn of_model(model: &KinematicModel) -> Option<(Self, Vec<DhRow>, DhRow)> {
        let mut joints = Vec::with_capacity(model.joints.len());
        let mut rows = Vec::with_capacity(model.joints.len());
        for j in &model.joints {
            if j.kind != JointKind::Revolute {
                return None;
            }
            let (row, alpha) = DhRow::of_transform(&j.parent_from_joint)?;
            let l = &j.limits;
            joints.push(JointDescription {
                name: j.name.clone(),
                a_m: row.a,
                alpha_rad: alpha,
                d_m: row.d,
                theta_offset_rad: row.theta_offset,
                min_rad: l.min,
                max_rad: l.max,
                max_velocity_rad_per_s: l.max_velocity,
                max_acceleration_rad_per_s2: Some(l.max_acceleration),
                max_jerk_rad_per_s3: Some(l.max_jerk),
            });
            rows.push(row);
        }
        let (tool_row, tool_alpha) = DhRow::of_transform(&model.last_body_from_tool)?;
        let description = Self {
            name: model.name.clone(),
            source: model.source.clone(),
            convention: "modified_dh".to_owned(),
            joints,
            tool: ToolDescription {
                a_m: tool_row.a,
                alpha_rad: tool_alpha,
                d_m: tool_row.d,
                theta_rad: tool_row.theta_offset,
            },
            home_rad: model.home.clone(),
            payload: model.payload,
        };
        Some((description, rows, tool_row))
    }

    /// The description of a robot without a D-H form: its name and source only.
    pub(crate) fn name_only(model: &KinematicModel) -> Self {
        Self {
            name: model.name.clone(),
            source: model.source.clone(),
            convention: NO_DH_FORM.to_owned(),
            joints: Vec::new(),
            tool: ToolDescription::default(),
            home_rad: model.home.clone(),
            payload: model.payload,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::model::transform_from_xyz_rpy;

    #[test]
    fn a_dh_transform_gives_its_row_back() {
        for (a, alpha, theta, d) in [
            (0.3, 0.0, 0.0, 0.0),
            (0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0),
            (-0.0825, -std::f64::consts::FRAC_PI_2, 0.4, 0.384),
            (0.1, 2.5, -1.2, -0.2),
        ] {
            let (row, alpha_back) =
                DhRow::of_transform(&dh_transform(a, alpha, theta, d)).expect("D-H form");
            assert!((row.a - a).abs() < 1e-15 && (row.d - d).abs() < 1e-15);
            assert!((alpha_back - alpha).abs() < 1e-15);
            assert!((row.theta_offset - theta).abs() < 1e-15);
        }
    }

    #[test]
    fn a_transform_off_the_dh_form_has_no_row() {
        // A rotation about y moves z off the y-z plane; a translation across the normal.
        assert!(DhRow::of_transform(&transform_from_xyz_rpy([0.0; 3], [0.0, 0.3, 0.0])).is_none());
        assert!(DhRow::of_transform(&transform_from_xyz_rpy([0.0, 0.1, 0.0], [0.0; 3])).is_none());
    }
}
