//! URDF in and out.
//!
//! In: the chain from a base link to a tip link (by default the root and the only leaf),
//! with revolute, continuous, prismatic and fixed joints; `origin xyz/rpy`, `axis` and
//! `limit` (lower, upper, velocity, effort, and URDF 1.2's acceleration). Fixed joints are
//! folded into the transforms and every moving joint's axis is turned onto the z axis of
//! its frame ([`crate::robot::model`]). What URDF has no place for comes from dragteach's
//! own elements, children of `<robot>` in the namespace [`NAMESPACE`]
//! (`<dragteach:limits joint=".." max_acceleration=".." max_jerk=".."/>`,
//! `<dragteach:tool link=".." xyz=".." rpy=".."/>`, `<dragteach:home q=".."/>`), or from
//! defaults: an acceleration limit of the velocity limit per
//! [`crate::robot::DEFAULT_ACCELERATION_TIME_S`], a jerk limit of the acceleration limit per
//! [`crate::robot::DEFAULT_JERK_TIME_S`], the tool frame on the tip link's origin,
//! the middle of each range as home, ±[`crate::robot::model::CONTINUOUS_LIMIT_RAD`] for a
//! continuous joint, [`crate::robot::DEFAULT_JOINT_VELOCITY`] for a continuous joint
//! without `<limit>`. Visuals (boxes, cylinders, capsules, spheres, mesh file names) of the
//! links on the chain and of links fixed to them are kept.
//!
//! Out: any model, as one link per body and one joint per moving joint (axis `0 0 1`), the
//! tool as a link on a fixed joint and the extension elements, so that reading it back
//! gives the same kinematics. A model without visuals is drawn with rods and drums.
//!
//! # Examples
//! ```
//! use dragteach_core::Robot;
//! let paper = Robot::paper_arm();
//! let text = paper.to_urdf();
//! let back = Robot::from_urdf(&text, None, None)?;
//! let q = paper.home();
//! assert!((back.fk(&q) - paper.fk(&q)).norm() < 1e-12);
//! // The chain still has the paper's structure: its fast paths stay on.
//! assert!(back.planar_structure().is_some());
//! # Ok::<(), dragteach_core::RobotError>(())
//! ```

mod extensions;
mod links;
mod read;
mod write;

pub use links::LinkTree;

use crate::error::{RobotError, UrdfError};
use crate::robot::{KinematicModel, Robot};

/// The XML namespace of dragteach's URDF elements: declare it on `<robot>`, as
/// `xmlns:dragteach="urn:dragteach:urdf:1"`.
pub const NAMESPACE: &str = "urn:dragteach:urdf:1";

impl KinematicModel {
    /// Reads the chain from link `base` to link `tip` of a URDF document. Without `base`,
    /// the root link; without `tip`, the link of `<dragteach:tool>` or else the only leaf
    /// below the base (an error names the leaves when there are several).
    pub fn from_urdf(text: &str, base: Option<&str>, tip: Option<&str>) -> Result<Self, UrdfError> {
        read::model_from_urdf(text, base, tip)
    }

    /// The model as a URDF document, with dragteach's elements.
    pub fn to_urdf(&self) -> String {
        write::urdf_of(self)
    }
}

impl Robot {
    /// Reads and validates the chain from link `base` to link `tip` of a URDF document (see
    /// [`KinematicModel::from_urdf`]).
    ///
    /// # Examples
    /// ```
    /// let text = r#"<robot name="two leaves">
    ///   <link name="base"/><link name="a"/><link name="b"/>
    ///   <joint name="ja" type="fixed"><parent link="base"/><child link="a"/></joint>
    ///   <joint name="jb" type="fixed"><parent link="base"/><child link="b"/></joint>
    /// </robot>"#;
    /// let err = dragteach_core::Robot::from_urdf(text, None, None).unwrap_err();
    /// assert!(err.to_string().contains(r#"["a", "b"]"#));
    /// ```
    pub fn from_urdf(
        text: &str,
        base: Option<&str>,
        tip: Option<&str>,
    ) -> Result<Self, RobotError> {
        Self::from_model(KinematicModel::from_urdf(text, base, tip)?)
    }

    /// The robot as a URDF document; [`Robot::from_urdf`] reads it back to the same chain.
    pub fn to_urdf(&self) -> String {
        self.model().to_urdf()
    }
}

#[cfg(test)]
mod tests {
    use crate::Robot;
    use crate::ik::{IkMethod, IkOptions};
    use crate::robot::SHIPPED_ROBOTS;

    #[test]
    fn the_papers_urdf_turns_the_closed_form_kinematics_on() {
        let (_, text) = SHIPPED_ROBOTS[1];
        let urdf = Robot::from_urdf(text, None, None).expect("shipped");
        let json = Robot::paper_arm();
        assert!(urdf.planar_exact().is_some());
        assert_eq!(urdf.planar_exact(), json.planar_exact());
        // The same fast paths give the same solutions, to the bit.
        let mut next = crate::test_rng::uniform(3);
        for method in [IkMethod::Augmented, IkMethod::Sampling] {
            for _ in 0..200 {
                let mut q = json.home();
                for i in 0..4 {
                    q[i] = json.min()[i] + (json.max()[i] - json.min()[i]) * next();
                }
                let target = json.fk(&q);
                let a = json
                    .solve_ik(&target, &IkOptions::new(method))
                    .expect("finite");
                let b = urdf
                    .solve_ik(&target, &IkOptions::new(method))
                    .expect("finite");
                assert_eq!(a.q, b.q, "{method}");
            }
        }
    }
}
