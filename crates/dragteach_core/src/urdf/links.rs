//! The links of a URDF as it names them, and each one's frame in its parent's at given
//! joints: what a viewer that reads the URDF (Foxglove's 3-D panel, RViz) needs to move the
//! arm it draws, as `tf` transforms.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3 as V3};

use crate::Robot;
use crate::error::UrdfError;

/// How one URDF joint moves its child link.
#[derive(Debug, Clone)]
enum Motion {
    Fixed,
    /// Turns about its axis by joint `index`.
    Turn {
        index: usize,
        axis: V3<f64>,
    },
    /// Slides along its axis by joint `index`.
    Slide {
        index: usize,
        axis: V3<f64>,
    },
}

/// A joint of the URDF: its child link in its parent link, at the joint's zero and moved.
#[derive(Debug, Clone)]
struct UrdfJoint {
    parent: String,
    child: String,
    parent_from_joint: Isometry3<f64>,
    motion: Motion,
}

/// The robot's links as the URDF names them, and what moves each.
#[derive(Debug, Clone)]
pub struct LinkTree {
    joints: Vec<UrdfJoint>,
    /// The root link (the base frame of `position_m`).
    pub base_frame: String,
    /// The link that carries the tool (the tip of the chain).
    pub tool_frame: String,
    /// The tool frame in the tip link's (`<dragteach:tool>`, which URDF has no joint for).
    pub tip_from_tool: Isometry3<f64>,
    /// The moving joints' names, base first (in the order of `q_rad`).
    pub joint_names: Vec<String>,
}

impl LinkTree {
    /// The tree of the URDF the robot writes (what Foxglove is given). Its joints are taken
    /// in document order, as the robot writes them (base first).
    pub fn of(robot: &Robot, urdf: &str) -> Result<Self, UrdfError> {
        let parsed = urdf_rs::read_from_string(urdf).map_err(|e| UrdfError::Parse {
            message: e.to_string(),
        })?;
        let mut joints = Vec::new();
        let mut joint_names = Vec::new();
        let mut moving = 0;
        for j in &parsed.joints {
            let o = &j.origin;
            let parent_from_joint = Isometry3::from_parts(
                Translation3::new(o.xyz[0], o.xyz[1], o.xyz[2]),
                UnitQuaternion::from_euler_angles(o.rpy[0], o.rpy[1], o.rpy[2]),
            );
            let axis = V3::new(j.axis.xyz[0], j.axis.xyz[1], j.axis.xyz[2])
                .try_normalize(0.0)
                .unwrap_or_else(V3::z);
            let motion = match &j.joint_type {
                urdf_rs::JointType::Fixed => Motion::Fixed,
                urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => {
                    moving += 1;
                    joint_names.push(j.name.clone());
                    Motion::Turn {
                        index: moving - 1,
                        axis,
                    }
                }
                urdf_rs::JointType::Prismatic => {
                    moving += 1;
                    joint_names.push(j.name.clone());
                    Motion::Slide {
                        index: moving - 1,
                        axis,
                    }
                }
                other => {
                    return Err(UrdfError::UnsupportedJoint {
                        joint: j.name.clone(),
                        kind: format!("{other:?}").to_lowercase(),
                    });
                }
            };
            joints.push(UrdfJoint {
                parent: j.parent.link.clone(),
                child: j.child.link.clone(),
                parent_from_joint,
                motion,
            });
        }
        if moving != robot.dof() {
            return Err(UrdfError::JointCount {
                found: moving,
                expected: robot.dof(),
            });
        }
        let children: Vec<&str> = joints.iter().map(|j| j.child.as_str()).collect();
        let base_frame = joints
            .iter()
            .map(|j| j.parent.clone())
            .find(|p| !children.contains(&p.as_str()))
            .unwrap_or_else(|| "base_link".to_owned());
        let tool_frame = joints
            .last()
            .map_or_else(|| base_frame.clone(), |j| j.child.clone());
        let mut tree = Self {
            joints,
            base_frame,
            tool_frame,
            tip_from_tool: Isometry3::identity(),
            joint_names,
        };
        // The tool's offset from the tip link, from the robot's own tool pose at home.
        let home = robot.home();
        let base_from_tip = tree.base_from_tip(&home.as_slice()[..robot.dof()]);
        let base_from_tool = Isometry3::from_parts(
            Translation3::from(robot.fk(&home)),
            UnitQuaternion::from_matrix(&robot.tool_rotation(&home)),
        );
        tree.tip_from_tool = base_from_tip.inverse() * base_from_tool;
        Ok(tree)
    }

    /// Each joint's child link in its parent link at the joints `q`, as (parent, child,
    /// transform), base first.
    pub fn transforms<'a>(
        &'a self,
        q: &'a [f64],
    ) -> impl Iterator<Item = (&'a str, &'a str, Isometry3<f64>)> + 'a {
        self.joints.iter().map(move |j| {
            let moved = match j.motion {
                Motion::Fixed => Isometry3::identity(),
                Motion::Turn { index, axis } => Isometry3::from_parts(
                    Translation3::identity(),
                    UnitQuaternion::from_scaled_axis(axis * q.get(index).copied().unwrap_or(0.0)),
                ),
                Motion::Slide { index, axis } => Isometry3::from_parts(
                    Translation3::from(axis * q.get(index).copied().unwrap_or(0.0)),
                    UnitQuaternion::identity(),
                ),
            };
            (
                j.parent.as_str(),
                j.child.as_str(),
                j.parent_from_joint * moved,
            )
        })
    }

    /// The tip link's frame in the base frame at the joints `q`.
    pub fn base_from_tip(&self, q: &[f64]) -> Isometry3<f64> {
        self.transforms(q)
            .fold(Isometry3::identity(), |acc, (_, _, t)| acc * t)
    }

    /// The tool frame in the base frame at the joints `q`.
    pub fn base_from_tool(&self, q: &[f64]) -> Isometry3<f64> {
        self.base_from_tip(q) * self.tip_from_tool
    }
}
