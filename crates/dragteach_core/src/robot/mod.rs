//! The robot: a validated serial chain ([`KinematicModel`]: fixed transforms and joint
//! axes), built from a modified D-H table in JSON (Table 1 of the paper) or from URDF, with
//! its limits, its home pose and, where it has it, the paper's planar structure.

mod description;
pub mod model;
mod planar;

use nalgebra::{Matrix3, SVector, Vector3};

use crate::error::RobotError;
pub(crate) use description::DhRow;
pub use description::{
    DEFAULT_JOINT_VELOCITY, JointDescription, NO_DH_FORM, RobotDescription, ToolDescription,
};
pub use model::{JointKind, JointLimits, KinematicModel, ModelJoint, Shape, Transform, Visual};
pub use planar::PlanarStructure;

/// The most joints a robot may have. Every buffer on the control path is sized for this
/// many joints at compile time, so a robot loaded at run time costs no allocation per tick.
pub const MAX_JOINTS: usize = 8;

/// Joint values (radians; metres for a prismatic joint). Entries past the robot's joint
/// count are zero.
pub type JointVector = SVector<f64, MAX_JOINTS>;

/// The paper's arm, as shipped in `assets/robots/schunk_4dof.json`.
pub const PAPER_ARM_JSON: &str = include_str!("../../../../assets/robots/schunk_4dof.json");

/// Every robot shipped in `assets/robots/`: its file name and text (JSON or URDF).
pub const SHIPPED_ROBOTS: [(&str, &str); 5] = [
    ("schunk_4dof.json", PAPER_ARM_JSON),
    (
        "schunk_4dof.urdf",
        include_str!("../../../../assets/robots/schunk_4dof.urdf"),
    ),
    (
        "schunk_6dof.urdf",
        include_str!("../../../../assets/robots/schunk_6dof.urdf"),
    ),
    (
        "ur5e.urdf",
        include_str!("../../../../assets/robots/ur5e.urdf"),
    ),
    (
        "panda.urdf",
        include_str!("../../../../assets/robots/panda.urdf"),
    ),
];

/// A joint without an acceleration limit of its own reaches its velocity limit from rest in
/// this long, seconds: `max_acceleration = max_velocity / 0.2 s`.
pub const DEFAULT_ACCELERATION_TIME_S: f64 = 0.2;

/// A joint without a jerk limit of its own reaches its acceleration limit from zero in this
/// long, seconds: `max_jerk = max_acceleration / 0.1 s` (100 rad/s³ for the paper's arm).
pub const DEFAULT_JERK_TIME_S: f64 = 0.1;

/// The widest range of a revolute joint, radians: two turns (±2π, as many arms allow).
pub const MAX_REVOLUTE_RANGE_RAD: f64 = 2.0 * std::f64::consts::TAU;

/// One fixed transform of the chain as the walk uses it. Many have no rotation (D-H rows
/// with α = 0 and no offset) or no translation: the walk skips those products, which would
/// leave its numbers as they are anyway.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct FixedLink {
    pub rotation: Matrix3<f64>,
    pub translation: Vector3<f64>,
    /// The rotation is not exactly the identity.
    pub turns: bool,
    /// The translation is not exactly zero.
    pub shifts: bool,
}

impl FixedLink {
    fn of(t: &Transform) -> Self {
        let rotation = *t.rotation.matrix();
        let translation = t.translation.vector;
        Self {
            rotation,
            translation,
            turns: rotation != Matrix3::identity(),
            shifts: translation != Vector3::zeros(),
        }
    }
}

/// A validated robot, ready for kinematics.
#[derive(Debug, Clone, PartialEq)]
pub struct Robot {
    model: KinematicModel,
    /// The D-H description it was built from or that its chain has; else its name only.
    description: RobotDescription,
    /// Each joint's `parent_from_joint`, as the walk uses it.
    links: Vec<FixedLink>,
    /// The model's `last_body_from_tool`.
    tool: FixedLink,
    prismatic: [bool; MAX_JOINTS],
    min: JointVector,
    max: JointVector,
    max_velocity: JointVector,
    max_acceleration: JointVector,
    max_jerk: JointVector,
    home: JointVector,
    planar: Option<PlanarStructure>,
    /// The planar structure holds to rounding (not only to [`planar::ANGLE_TOL`]): the
    /// closed-form kinematics of [`crate::planar_kinematics`] then equal the chain walk.
    planar_exact: bool,
    /// The spherical shoulder and the meeting fifth and sixth axes of a 7-joint arm, where
    /// it has them (enables the closed-form full-pose IK of [`crate::ik::swept`]).
    swept: Option<crate::ik::swept::SweptArm>,
}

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

    /// Validates a D-H description and builds its chain.
    pub fn from_description(description: RobotDescription) -> Result<Self, RobotError> {
        if description.convention != "modified_dh" {
            return Err(RobotError::Convention {
                convention: description.convention.clone(),
            });
        }
        check_joint_count(description.joints.len())?;
        let model = description.to_model()?;
        let (rows, tool) = description.rows();
        Self::build(model, description, Some((rows, tool)))
    }

    /// Validates a chain. Where its joints are revolute and its transforms have the D-H
    /// form (a URDF written from a D-H table), [`Robot::description`] gives that table and
    /// the paper's structure is detected on it as for a JSON description.
    pub fn from_model(model: KinematicModel) -> Result<Self, RobotError> {
        check_joint_count(model.joints.len())?;
        match RobotDescription::of_model(&model) {
            Some((description, rows, tool)) => Self::build(model, description, Some((rows, tool))),
            None => {
                let description = RobotDescription::name_only(&model);
                Self::build(model, description, None)
            }
        }
    }

    fn build(
        model: KinematicModel,
        description: RobotDescription,
        dh: Option<(Vec<DhRow>, DhRow)>,
    ) -> Result<Self, RobotError> {
        let n = model.joints.len();
        let mut min = JointVector::zeros();
        let mut max = JointVector::zeros();
        let mut max_velocity = JointVector::zeros();
        let mut max_acceleration = JointVector::zeros();
        let mut max_jerk = JointVector::zeros();
        let mut prismatic = [false; MAX_JOINTS];
        let mut links = Vec::with_capacity(n);
        for (i, j) in model.joints.iter().enumerate() {
            check_joint(i, j)?;
            let l = &j.limits;
            min[i] = l.min;
            max[i] = l.max;
            max_velocity[i] = l.max_velocity;
            max_acceleration[i] = l.max_acceleration;
            max_jerk[i] = l.max_jerk;
            prismatic[i] = j.kind.is_prismatic();
            links.push(FixedLink::of(&j.parent_from_joint));
        }
        check_transform(n, &model.last_body_from_tool)?;
        let mut robot = Self {
            links,
            tool: FixedLink::of(&model.last_body_from_tool),
            prismatic,
            min,
            max,
            max_velocity,
            max_acceleration,
            max_jerk,
            home: JointVector::zeros(),
            planar: None,
            planar_exact: false,
            swept: None,
            description,
            model,
        };
        robot.home = match &robot.model.home {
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
        robot.swept = crate::ik::swept::SweptArm::detect(&robot);
        if let Some((rows, tool)) = dh {
            let ranges: Vec<f64> = (0..n).map(|i| max[i] - min[i]).collect();
            robot.planar = planar::detect(&rows, &tool, &ranges, planar::ANGLE_TOL);
            robot.planar_exact =
                planar::detect(&rows, &tool, &ranges, planar::EXACT_ANGLE_TOL).is_some();
        }
        Ok(robot)
    }

    /// What hangs on the force sensor at the tool, when a calibration is stored with the
    /// robot.
    pub fn payload(&self) -> Option<&crate::payload::Payload> {
        self.model.payload.as_ref()
    }

    /// The same robot with `payload` stored (or none): what [`Robot::to_urdf`] and
    /// [`Robot::description`] then carry.
    pub fn with_payload(
        mut self,
        payload: Option<crate::payload::Payload>,
    ) -> Result<Self, crate::payload::PayloadError> {
        if let Some(p) = &payload {
            p.validate()?;
        }
        self.model.payload = payload;
        self.description.payload = payload;
        Ok(self)
    }

    /// The chain this robot walks.
    pub fn model(&self) -> &KinematicModel {
        &self.model
    }

    /// The modified D-H description this robot was built from or, for a robot built from a
    /// chain (URDF), the one its chain has when every joint is revolute and every transform
    /// has the D-H form. A chain without one gives its name and source only, with
    /// [`NO_DH_FORM`] as the convention and no joints: [`Robot::model`] and
    /// [`Robot::to_urdf`] describe any robot.
    pub fn description(&self) -> &RobotDescription {
        &self.description
    }

    /// True when [`Robot::description`] is a D-H table this robot can be built from again.
    pub fn has_dh_form(&self) -> bool {
        self.description.convention != NO_DH_FORM
    }

    /// The robot's display name.
    pub fn name(&self) -> &str {
        &self.model.name
    }

    /// Number of joints.
    pub fn dof(&self) -> usize {
        self.links.len()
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

    /// The closed-form structure of a 7-joint arm for the full pose, where it has it.
    pub(crate) fn swept(&self) -> Option<&crate::ik::swept::SweptArm> {
        self.swept.as_ref()
    }

    /// Whether the full-pose IK has a closed form for this arm ([`crate::ik::swept`]: seven
    /// joints, the first three axes meeting in a point and the fifth and sixth in another).
    pub fn has_closed_form_pose(&self) -> bool {
        self.swept.is_some()
    }

    /// The planar structure when it holds to rounding, so that the closed-form kinematics
    /// of [`crate::planar_kinematics`] may stand in for the chain walk.
    pub(crate) fn planar_exact(&self) -> Option<&PlanarStructure> {
        self.planar.as_ref().filter(|_| self.planar_exact)
    }

    /// True when joint i is prismatic (moves along its axis).
    pub fn is_prismatic(&self, joint: usize) -> bool {
        self.prismatic.get(joint).copied().unwrap_or(false)
    }

    /// The longest distance from the first joint axis's origin to the tool point, an upper
    /// bound on the reach: every fixed translation past the first joint, and the travel of
    /// every prismatic joint.
    pub fn reach_m(&self) -> f64 {
        let travel: f64 = (0..self.dof())
            .filter(|&i| self.prismatic[i])
            .map(|i| self.min[i].abs().max(self.max[i].abs()))
            .sum();
        self.links
            .iter()
            .skip(1)
            .map(|l| l.translation.norm())
            .sum::<f64>()
            + self.tool.translation.norm()
            + travel
    }

    /// A bound on every watched point's second derivative along any two joints,
    /// `|∂²p/∂q_i∂q_j|`: the reach, for revolute joints (a point's distance from an axis);
    /// at least 1 m/m where a prismatic joint follows a revolute one (a rotated axis).
    pub fn second_derivative_bound_m(&self) -> f64 {
        let n = self.dof();
        let turned_slide = (1..n).any(|i| self.prismatic[i] && (0..i).any(|k| !self.prismatic[k]));
        if turned_slide {
            self.reach_m().max(1.0)
        } else {
            self.reach_m()
        }
    }

    pub(crate) fn links(&self) -> &[FixedLink] {
        &self.links
    }

    pub(crate) fn tool_link(&self) -> &FixedLink {
        &self.tool
    }

    pub(crate) fn prismatic_mask(&self) -> &[bool; MAX_JOINTS] {
        &self.prismatic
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

/// Position-only tasks need at least 3 joints; the fixed buffers hold at most
/// [`MAX_JOINTS`].
fn check_joint_count(count: usize) -> Result<(), RobotError> {
    if (3..=MAX_JOINTS).contains(&count) {
        Ok(())
    } else {
        Err(RobotError::JointCount {
            count,
            min: 3,
            max: MAX_JOINTS,
        })
    }
}

/// A joint's numbers are finite, its limits ordered and no wider than
/// [`MAX_REVOLUTE_RANGE_RAD`] for a rotation, its speed, acceleration and jerk limits
/// positive.
fn check_joint(i: usize, j: &ModelJoint) -> Result<(), RobotError> {
    let l = &j.limits;
    for (field, value) in [
        ("min_rad", l.min),
        ("max_rad", l.max),
        ("max_velocity_rad_per_s", l.max_velocity),
    ] {
        if !value.is_finite() {
            return Err(RobotError::NonFinite { joint: i, field });
        }
    }
    let too_wide = !j.kind.is_prismatic() && l.max - l.min > MAX_REVOLUTE_RANGE_RAD + 1e-9;
    if l.min >= l.max || too_wide {
        return Err(RobotError::Limits {
            joint: i,
            min_rad: l.min,
            max_rad: l.max,
        });
    }
    if l.max_velocity <= 0.0 {
        return Err(RobotError::Velocity {
            joint: i,
            value: l.max_velocity,
        });
    }
    if !l.max_acceleration.is_finite() {
        return Err(RobotError::NonFinite {
            joint: i,
            field: "max_acceleration_rad_per_s2",
        });
    }
    if l.max_acceleration <= 0.0 {
        return Err(RobotError::Acceleration {
            joint: i,
            value: l.max_acceleration,
        });
    }
    if !l.max_jerk.is_finite() {
        return Err(RobotError::NonFinite {
            joint: i,
            field: "max_jerk_rad_per_s3",
        });
    }
    if l.max_jerk <= 0.0 {
        return Err(RobotError::Jerk {
            joint: i,
            value: l.max_jerk,
        });
    }
    if let Some(effort) = l.max_effort
        && !(effort.is_finite() && effort > 0.0)
    {
        return Err(RobotError::Effort {
            joint: i,
            value: effort,
        });
    }
    check_transform(i, &j.parent_from_joint)
}

/// A transform of the chain is finite (the joint's index, or the joint count for the tool).
fn check_transform(joint: usize, t: &Transform) -> Result<(), RobotError> {
    let finite = t.rotation.matrix().iter().all(|v| v.is_finite())
        && t.translation.vector.iter().all(|v| v.is_finite());
    if finite {
        Ok(())
    } else {
        Err(RobotError::NonFinite {
            joint,
            field: "transform",
        })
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
        // A chain built directly is held to the same rule.
        let mut m = slide_arm().model().clone();
        m.joints[2].limits.max_jerk = -1.0;
        assert!(matches!(
            Robot::from_model(m),
            Err(RobotError::Jerk { joint: 2, .. })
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

    /// A chain no D-H table describes: a turntable, a slide along a tilted axis, an elbow
    /// about another, and a tool off every axis.
    fn slide_arm() -> Robot {
        use model::{transform_from_xyz_rpy as at, z_onto};
        let joint = |name: &str, kind, parent_from_joint, min, max| ModelJoint {
            name: name.to_owned(),
            kind,
            parent_from_joint,
            limits: JointLimits {
                min,
                max,
                max_velocity: 1.0,
                max_acceleration: 5.0,
                max_jerk: 50.0,
                max_effort: None,
            },
        };
        let tilted = z_onto(&Vector3::new(0.2, 0.1, 1.0).normalize());
        let elbow_axis = z_onto(&Vector3::new(0.0, 1.0, 0.3).normalize());
        let model = KinematicModel {
            name: "slide".into(),
            source: String::new(),
            joints: vec![
                joint(
                    "turn",
                    JointKind::Revolute,
                    at([0.0, 0.0, 0.1], [0.0; 3]),
                    -3.0,
                    3.0,
                ),
                joint(
                    "slide",
                    JointKind::Prismatic,
                    at([0.1, 0.0, 0.2], [0.0; 3]) * tilted,
                    -0.1,
                    0.3,
                ),
                joint(
                    "elbow",
                    JointKind::Revolute,
                    at([0.0, 0.05, 0.25], [0.3, 0.0, 0.0]) * elbow_axis,
                    -2.0,
                    2.0,
                ),
            ],
            last_body_from_tool: at([0.3, 0.02, -0.04], [0.1, 0.2, 0.3]),
            home: None,
            body_names: Vec::new(),
            tool_name: String::new(),
            visuals: Vec::new(),
            payload: None,
        };
        Robot::from_model(model).expect("valid chain")
    }

    #[test]
    fn a_chain_with_a_slide_walks_as_its_transforms_compose() {
        use nalgebra::{Rotation3, Translation3};
        let robot = slide_arm();
        assert!(robot.is_prismatic(1) && !robot.is_prismatic(2));
        assert!(!robot.has_dh_form() && robot.planar_structure().is_none());
        assert_eq!(robot.description().convention, NO_DH_FORM);
        let mut next = crate::test_rng::uniform(5);
        for _ in 0..200 {
            let mut q = JointVector::zeros();
            for i in 0..3 {
                q[i] = robot.min()[i] + (robot.max()[i] - robot.min()[i]) * next();
            }
            // The same chain by nalgebra's composition of transforms.
            let m = robot.model();
            let turn = |a: f64| Rotation3::from_axis_angle(&Vector3::z_axis(), a);
            let t = m.joints[0].parent_from_joint
                * turn(q[0])
                * m.joints[1].parent_from_joint
                * Translation3::new(0.0, 0.0, q[1])
                * m.joints[2].parent_from_joint
                * turn(q[2])
                * m.last_body_from_tool;
            assert!((robot.fk(&q) - t.translation.vector).norm() < 1e-14);
            assert!((robot.tool_rotation(&q) - t.rotation.matrix()).amax() < 1e-14);
            // The Jacobian, a slide's column its axis, against central differences.
            let j = robot.jacobian(&q);
            for k in 0..3 {
                let (mut qp, mut qm) = (q, q);
                qp[k] += 1e-6;
                qm[k] -= 1e-6;
                let fd = (robot.fk(&qp) - robot.fk(&qm)) / 2e-6;
                assert!((fd - j.column(k)).norm() < 1e-8, "column {k}");
            }
        }
        // A slide after a rotation bends paths by up to 1 per metre and radian.
        assert!(robot.second_derivative_bound_m() >= 1.0);
        assert_eq!(
            Robot::paper_arm().second_derivative_bound_m(),
            Robot::paper_arm().reach_m()
        );
    }

    #[test]
    fn wide_and_bad_limits_are_refused_by_kind() {
        let mut m = slide_arm().model().clone();
        // A slide may travel any length; a rotation at most two turns.
        m.joints[1].limits.max = 10.0;
        assert!(Robot::from_model(m.clone()).is_ok());
        m.joints[0].limits = JointLimits {
            min: -7.0,
            max: 7.0,
            ..m.joints[0].limits
        };
        assert!(matches!(
            Robot::from_model(m.clone()),
            Err(RobotError::Limits { joint: 0, .. })
        ));
        m.joints[0].limits.min = -6.0;
        m.joints[0].limits.max = 6.0;
        m.joints[2].limits.max_effort = Some(-1.0);
        assert!(matches!(
            Robot::from_model(m.clone()),
            Err(RobotError::Effort { joint: 2, .. })
        ));
        m.joints[2].limits.max_effort = None;
        m.joints[2].parent_from_joint.translation.vector.x = f64::NAN;
        assert!(matches!(
            Robot::from_model(m),
            Err(RobotError::NonFinite {
                joint: 2,
                field: "transform"
            })
        ));
    }
}
