//! The robot model: a serial chain of revolute joints described by modified (Craig)
//! Denavit-Hartenberg parameters, as in Table 1 of the paper, loaded from JSON.

use nalgebra::SVector;
use serde::{Deserialize, Serialize};

use crate::error::RobotError;

/// The most joints a robot may have. Every buffer on the control path is sized for this
/// many joints at compile time, so a robot loaded at run time costs no allocation per tick.
pub const MAX_JOINTS: usize = 8;

/// Joint values (radians). Entries past the robot's joint count are zero.
pub type JointVector = SVector<f64, MAX_JOINTS>;

/// The paper's arm, as shipped in `assets/robots/schunk_4dof.json`.
pub const PAPER_ARM_JSON: &str = include_str!("../../../assets/robots/schunk_4dof.json");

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

fn default_joint_velocity() -> f64 {
    1.0
}

/// A joint without an acceleration limit of its own reaches its velocity limit from rest in
/// this long, seconds: `max_acceleration = max_velocity / 0.2 s`.
pub const DEFAULT_ACCELERATION_TIME_S: f64 = 0.2;

/// A joint without a jerk limit of its own reaches its acceleration limit from zero in this
/// long, seconds: `max_jerk = max_acceleration / 0.1 s` (100 rad/s³ for the paper's arm).
pub const DEFAULT_JERK_TIME_S: f64 = 0.1;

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
    /// Must be `"modified_dh"`.
    pub convention: String,
    /// The joints, base first.
    pub joints: Vec<JointDescription>,
    /// From the last joint to the tool point.
    #[serde(default)]
    pub tool: ToolDescription,
    /// The home configuration; the middle of each range if omitted.
    #[serde(default)]
    pub home_rad: Option<Vec<f64>>,
}

/// A D-H row with its trigonometry worked out once at load time.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct DhRow {
    pub a: f64,
    pub d: f64,
    pub cos_alpha: f64,
    pub sin_alpha: f64,
    pub theta_offset: f64,
}

impl DhRow {
    fn new(a: f64, alpha: f64, d: f64, theta_offset: f64) -> Self {
        Self {
            a,
            d,
            cos_alpha: alpha.cos(),
            sin_alpha: alpha.sin(),
            theta_offset,
        }
    }
}

/// The lengths of the paper's structure (base yaw, then a planar three-link chain), when the
/// robot has it: it enables the geometric IK of eq. (4)-(18).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanarStructure {
    /// Height of the shoulder above the base (l1).
    pub l1: f64,
    /// Upper arm (l2).
    pub l2: f64,
    /// Forearm (l3).
    pub l3: f64,
    /// Wrist to tool point (l4).
    pub l4: f64,
    /// +1 when α1 = +90° (z up in the plane), -1 when α1 = -90°.
    pub plane_sign: f64,
    /// θ offsets of the four joints.
    pub offsets: [f64; 4],
}

/// A validated robot, ready for kinematics.
#[derive(Debug, Clone, PartialEq)]
pub struct Robot {
    description: RobotDescription,
    rows: Vec<DhRow>,
    tool: DhRow,
    /// `Rot_x(alpha) · Rot_z(theta)` of the fixed tool row, worked out at load.
    tool_rotation: nalgebra::Matrix3<f64>,
    min: JointVector,
    max: JointVector,
    max_velocity: JointVector,
    max_acceleration: JointVector,
    max_jerk: JointVector,
    home: JointVector,
    planar: Option<PlanarStructure>,
    /// The planar structure holds to rounding (not only to [`ANGLE_TOL`]): the closed-form
    /// kinematics of [`crate::planar_kinematics`] then equal the chain walk.
    planar_exact: bool,
}

/// Tolerance on sin α and cos α for the paper's structure (geometric IK).
const ANGLE_TOL: f64 = 1e-9;
/// Tolerance on sin α and cos α for the closed-form kinematics: what rounding leaves of
/// exact right angles (cos(π/2) is 6e-17 in f64), so they match the chain walk to 1e-12 m.
const EXACT_ANGLE_TOL: f64 = 1e-12;
const LENGTH_TOL: f64 = 1e-12;

impl Robot {
    /// The paper's arm (Table 1), the default robot.
    pub fn paper_arm() -> Self {
        match Self::from_json(PAPER_ARM_JSON) {
            Ok(robot) => robot,
            // The file is part of this crate and covered by a test.
            Err(e) => panic!("the built-in robot description is invalid: {e}"),
        }
    }

    /// Parses and validates a JSON robot description.
    ///
    /// # Examples
    /// ```
    /// let err = dragteach_core::Robot::from_json("{}").unwrap_err();
    /// assert!(err.to_string().contains("not valid"));
    /// ```
    pub fn from_json(text: &str) -> Result<Self, RobotError> {
        let description: RobotDescription =
            serde_json::from_str(text).map_err(|e| RobotError::Parse {
                message: e.to_string(),
            })?;
        Self::from_description(description)
    }

    /// Validates a description.
    pub fn from_description(description: RobotDescription) -> Result<Self, RobotError> {
        if description.convention != "modified_dh" {
            return Err(RobotError::Convention {
                convention: description.convention.clone(),
            });
        }
        let n = description.joints.len();
        if !(3..=MAX_JOINTS).contains(&n) {
            return Err(RobotError::JointCount {
                count: n,
                min: 3,
                max: MAX_JOINTS,
            });
        }
        let mut rows = Vec::with_capacity(n);
        let mut min = JointVector::zeros();
        let mut max = JointVector::zeros();
        let mut max_velocity = JointVector::zeros();
        let mut max_acceleration = JointVector::zeros();
        let mut max_jerk = JointVector::zeros();
        for (i, j) in description.joints.iter().enumerate() {
            for (field, value) in [
                ("a_m", j.a_m),
                ("alpha_rad", j.alpha_rad),
                ("d_m", j.d_m),
                ("theta_offset_rad", j.theta_offset_rad),
                ("min_rad", j.min_rad),
                ("max_rad", j.max_rad),
                ("max_velocity_rad_per_s", j.max_velocity_rad_per_s),
            ] {
                if !value.is_finite() {
                    return Err(RobotError::NonFinite { joint: i, field });
                }
            }
            if j.min_rad >= j.max_rad || j.max_rad - j.min_rad > 2.0 * std::f64::consts::PI + 1e-9 {
                return Err(RobotError::Limits {
                    joint: i,
                    min_rad: j.min_rad,
                    max_rad: j.max_rad,
                });
            }
            if j.max_velocity_rad_per_s <= 0.0 {
                return Err(RobotError::Velocity {
                    joint: i,
                    value: j.max_velocity_rad_per_s,
                });
            }
            let acceleration = j
                .max_acceleration_rad_per_s2
                .unwrap_or(j.max_velocity_rad_per_s / DEFAULT_ACCELERATION_TIME_S);
            if !acceleration.is_finite() {
                return Err(RobotError::NonFinite {
                    joint: i,
                    field: "max_acceleration_rad_per_s2",
                });
            }
            if acceleration <= 0.0 {
                return Err(RobotError::Acceleration {
                    joint: i,
                    value: acceleration,
                });
            }
            let jerk = j
                .max_jerk_rad_per_s3
                .unwrap_or(acceleration / DEFAULT_JERK_TIME_S);
            if !jerk.is_finite() {
                return Err(RobotError::NonFinite {
                    joint: i,
                    field: "max_jerk_rad_per_s3",
                });
            }
            if jerk <= 0.0 {
                return Err(RobotError::Jerk {
                    joint: i,
                    value: jerk,
                });
            }
            rows.push(DhRow::new(j.a_m, j.alpha_rad, j.d_m, j.theta_offset_rad));
            min[i] = j.min_rad;
            max[i] = j.max_rad;
            max_velocity[i] = j.max_velocity_rad_per_s;
            max_acceleration[i] = acceleration;
            max_jerk[i] = jerk;
        }
        let t = &description.tool;
        for (field, value) in [
            ("a_m", t.a_m),
            ("alpha_rad", t.alpha_rad),
            ("d_m", t.d_m),
            ("theta_rad", t.theta_rad),
        ] {
            if !value.is_finite() {
                return Err(RobotError::NonFinite { joint: n, field });
            }
        }
        let tool = DhRow::new(t.a_m, t.alpha_rad, t.d_m, 0.0);
        let mut robot = Self {
            rows,
            tool,
            tool_rotation: {
                let (st, ct) = t.theta_rad.sin_cos();
                let (sa, ca) = t.alpha_rad.sin_cos();
                nalgebra::Matrix3::new(ct, -st, 0.0, st * ca, ct * ca, -sa, st * sa, ct * sa, ca)
            },
            min,
            max,
            max_velocity,
            max_acceleration,
            max_jerk,
            home: JointVector::zeros(),
            planar: None,
            planar_exact: false,
            description,
        };
        robot.home = match &robot.description.home_rad {
            Some(home) => {
                if home.len() != n {
                    return Err(RobotError::HomeLength {
                        got: home.len(),
                        expected: n,
                    });
                }
                let q = robot.joints_from_slice(home)?;
                robot.check_limits(&q)?;
                q
            }
            None => (min + max) * 0.5,
        };
        robot.planar = robot.detect_planar(ANGLE_TOL);
        robot.planar_exact = robot.detect_planar(EXACT_ANGLE_TOL).is_some();
        Ok(robot)
    }

    /// The paper's structure with angles right to `angle_tol`: base yaw about a vertical
    /// axis, a shoulder at right angles to it, two more parallel axes and a tool point on the
    /// last link's x axis.
    fn detect_planar(&self, angle_tol: f64) -> Option<PlanarStructure> {
        if self.rows.len() != 4 {
            return None;
        }
        let r = &self.rows;
        let zero = |x: f64| x.abs() < LENGTH_TOL;
        let flat = |row: &DhRow| row.sin_alpha.abs() < angle_tol && row.cos_alpha > 0.0;
        let base_ok = zero(r[0].a) && flat(&r[0]);
        let shoulder_ok = zero(r[1].a) && zero(r[1].d) && r[1].cos_alpha.abs() < angle_tol;
        let links_ok = flat(&r[2]) && flat(&r[3]) && zero(r[2].d) && zero(r[3].d);
        let tool_ok = flat(&self.tool) && zero(self.tool.d);
        let positive = r[2].a > 0.0 && r[3].a > 0.0 && self.tool.a >= 0.0;
        if !(base_ok && shoulder_ok && links_ok && tool_ok && positive) {
            return None;
        }
        Some(PlanarStructure {
            l1: r[0].d,
            l2: r[2].a,
            l3: r[3].a,
            l4: self.tool.a,
            plane_sign: r[1].sin_alpha.signum(),
            offsets: [
                r[0].theta_offset,
                r[1].theta_offset,
                r[2].theta_offset,
                r[3].theta_offset,
            ],
        })
    }

    /// The description this robot was built from.
    pub fn description(&self) -> &RobotDescription {
        &self.description
    }

    /// The robot's display name.
    pub fn name(&self) -> &str {
        &self.description.name
    }

    /// Number of joints.
    pub fn dof(&self) -> usize {
        self.rows.len()
    }

    /// Lower joint limits (zero past [`Robot::dof`]).
    pub fn min(&self) -> &JointVector {
        &self.min
    }

    /// Upper joint limits (zero past [`Robot::dof`]).
    pub fn max(&self) -> &JointVector {
        &self.max
    }

    /// Joint speed limits, rad/s (zero past [`Robot::dof`]).
    pub fn max_velocity(&self) -> &JointVector {
        &self.max_velocity
    }

    /// Joint acceleration limits, rad/s² (zero past [`Robot::dof`]).
    pub fn max_acceleration(&self) -> &JointVector {
        &self.max_acceleration
    }

    /// Joint jerk limits, rad/s³ (zero past [`Robot::dof`]): what planned motions keep to.
    pub fn max_jerk(&self) -> &JointVector {
        &self.max_jerk
    }

    /// The home configuration.
    pub fn home(&self) -> JointVector {
        self.home
    }

    /// The paper's planar structure, when the robot has it (enables the geometric IK).
    pub fn planar_structure(&self) -> Option<&PlanarStructure> {
        self.planar.as_ref()
    }

    /// The planar structure when it holds to rounding, so that the closed-form kinematics
    /// of [`crate::planar_kinematics`] may stand in for the chain walk.
    pub(crate) fn planar_exact(&self) -> Option<&PlanarStructure> {
        self.planar.as_ref().filter(|_| self.planar_exact)
    }

    /// The longest distance from the first joint axis's origin to the tool point, an upper
    /// bound on the reach.
    pub fn reach_m(&self) -> f64 {
        self.rows
            .iter()
            .skip(1)
            .map(|r| r.a.hypot(r.d))
            .sum::<f64>()
            + self.tool.a.hypot(self.tool.d)
    }

    pub(crate) fn rows(&self) -> &[DhRow] {
        &self.rows
    }

    pub(crate) fn tool_row(&self) -> (&DhRow, &nalgebra::Matrix3<f64>) {
        (&self.tool, &self.tool_rotation)
    }

    /// Builds a joint vector from a slice, checking length and finiteness (not limits).
    pub fn joints_from_slice(&self, values: &[f64]) -> Result<JointVector, RobotError> {
        if values.len() != self.dof() {
            return Err(RobotError::JointVectorLength {
                got: values.len(),
                expected: self.dof(),
            });
        }
        let mut q = JointVector::zeros();
        for (i, &v) in values.iter().enumerate() {
            if !v.is_finite() {
                return Err(RobotError::NonFiniteJoint { joint: i });
            }
            q[i] = v;
        }
        Ok(q)
    }

    /// Checks that every joint lies within its limits.
    pub fn check_limits(&self, q: &JointVector) -> Result<(), RobotError> {
        for i in 0..self.dof() {
            if !q[i].is_finite() {
                return Err(RobotError::NonFiniteJoint { joint: i });
            }
            if q[i] < self.min[i] || q[i] > self.max[i] {
                return Err(RobotError::OutOfLimits {
                    joint: i,
                    position_rad: q[i],
                    min_rad: self.min[i],
                    max_rad: self.max[i],
                });
            }
        }
        Ok(())
    }

    /// True when every joint lies within its limits.
    pub fn within_limits(&self, q: &JointVector) -> bool {
        (0..self.dof()).all(|i| q[i] >= self.min[i] && q[i] <= self.max[i])
    }

    /// Clamps every joint into `[min + margin, max - margin]`.
    pub fn clamp_to_limits(&self, q: &mut JointVector, margin_rad: f64) {
        for i in 0..self.dof() {
            let lo = self.min[i] + margin_rad;
            let hi = self.max[i] - margin_rad;
            q[i] = q[i].clamp(lo.min(hi), hi.max(lo));
        }
    }

    /// The joint values as a `Vec` of the robot's length (for output, not for the hot path).
    pub fn to_vec(&self, q: &JointVector) -> Vec<f64> {
        q.iter().take(self.dof()).copied().collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_arm_loads_with_the_papers_numbers() {
        let robot = Robot::paper_arm();
        assert_eq!(robot.dof(), 4);
        let s = robot
            .planar_structure()
            .copied()
            .expect("paper arm is planar");
        assert_eq!((s.l1, s.l2, s.l3, s.l4), (0.3, 0.3, 0.3, 0.2));
        assert!((robot.max()[1] - std::f64::consts::FRAC_PI_2).abs() < 1e-15);
        assert!((robot.min()[0] + std::f64::consts::PI).abs() < 1e-15);
    }

    #[test]
    fn the_jerk_limit_defaults_to_the_acceleration_limit_reached_in_a_tenth_of_a_second() {
        let robot = Robot::paper_arm();
        for i in 0..robot.dof() {
            let expected = robot.max_acceleration()[i] / DEFAULT_JERK_TIME_S;
            assert!((robot.max_jerk()[i] - expected).abs() < 1e-9);
        }
        assert!(robot.description().joints[0].max_jerk_rad_per_s3.is_none());
        let mut d = robot.description().clone();
        d.joints[1].max_jerk_rad_per_s3 = Some(40.0);
        let r = Robot::from_description(d.clone()).expect("valid");
        assert_eq!(r.max_jerk()[1], 40.0);
        assert_eq!(r.max_jerk()[0], robot.max_jerk()[0]);
        d.joints[1].max_jerk_rad_per_s3 = Some(0.0);
        assert!(matches!(
            Robot::from_description(d.clone()),
            Err(RobotError::Jerk { joint: 1, .. })
        ));
        d.joints[1].max_jerk_rad_per_s3 = Some(f64::INFINITY);
        assert!(matches!(
            Robot::from_description(d),
            Err(RobotError::NonFinite {
                joint: 1,
                field: "max_jerk_rad_per_s3"
            })
        ));
    }

    #[test]
    fn bad_descriptions_are_rejected_with_the_fact() {
        let mut d = Robot::paper_arm().description().clone();
        d.joints[2].min_rad = 2.0;
        assert!(matches!(
            Robot::from_description(d.clone()),
            Err(RobotError::Limits { joint: 2, .. })
        ));
        d.joints[2].min_rad = f64::NAN;
        assert!(matches!(
            Robot::from_description(d.clone()),
            Err(RobotError::NonFinite {
                joint: 2,
                field: "min_rad"
            })
        ));
        d.joints.truncate(2);
        assert!(matches!(
            Robot::from_description(d),
            Err(RobotError::JointCount { count: 2, .. })
        ));
        let mut d = Robot::paper_arm().description().clone();
        d.home_rad = Some(vec![0.0, 3.0, 0.0, 0.0]);
        assert!(matches!(
            Robot::from_description(d),
            Err(RobotError::OutOfLimits { joint: 1, .. })
        ));
        assert!(matches!(
            Robot::from_json("[1,2"),
            Err(RobotError::Parse { .. })
        ));
    }
}
