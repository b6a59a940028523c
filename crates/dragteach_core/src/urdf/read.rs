//! URDF to [`KinematicModel`]: the tree of links and joints, the path from the base link to
//! the tip link, fixed joints folded into the transforms, every moving joint's axis turned
//! onto its frame's z axis.

use std::collections::HashMap;

use nalgebra::Vector3;
use urdf_rs::{Geometry, JointLimit, JointType};

use super::extensions::{self, Extensions, LimitsElement};
use crate::error::UrdfError;
use crate::robot::model::{
    CONTINUOUS_LIMIT_RAD, JointKind, JointLimits, KinematicModel, ModelJoint, Shape, Transform,
    Visual, transform_from_xyz_rpy, z_onto,
};
use crate::robot::{DEFAULT_ACCELERATION_TIME_S, DEFAULT_JERK_TIME_S, DEFAULT_JOINT_VELOCITY};

/// The links and joints of a document, indexed.
struct Tree<'a> {
    urdf: &'a urdf_rs::Robot,
    link_index: HashMap<&'a str, usize>,
    /// The joint whose child each link is.
    parent_joint: Vec<Option<usize>>,
    /// The joints whose parent each link is.
    child_joints: Vec<Vec<usize>>,
    /// Each joint's parent and child link.
    ends: Vec<(usize, usize)>,
}

impl<'a> Tree<'a> {
    fn new(urdf: &'a urdf_rs::Robot) -> Result<Self, UrdfError> {
        let mut link_index = HashMap::new();
        for (i, link) in urdf.links.iter().enumerate() {
            if link_index.insert(link.name.as_str(), i).is_some() {
                return Err(UrdfError::Duplicate {
                    element: "link",
                    name: link.name.clone(),
                });
            }
        }
        let mut joint_names = HashMap::new();
        let mut parent_joint: Vec<Option<usize>> = vec![None; urdf.links.len()];
        let mut child_joints = vec![Vec::new(); urdf.links.len()];
        let mut ends = Vec::with_capacity(urdf.joints.len());
        for (j, joint) in urdf.joints.iter().enumerate() {
            if joint_names.insert(joint.name.as_str(), j).is_some() {
                return Err(UrdfError::Duplicate {
                    element: "joint",
                    name: joint.name.clone(),
                });
            }
            let find = |role, name: &str| {
                link_index
                    .get(name)
                    .copied()
                    .ok_or_else(|| UrdfError::UnknownLink {
                        joint: joint.name.clone(),
                        role,
                        link: name.to_owned(),
                    })
            };
            let parent = find("parent", &joint.parent.link)?;
            let child = find("child", &joint.child.link)?;
            if let Some(other) = parent_joint[child] {
                return Err(UrdfError::Loop {
                    link: joint.child.link.clone(),
                    joints: vec![urdf.joints[other].name.clone(), joint.name.clone()],
                });
            }
            parent_joint[child] = Some(j);
            child_joints[parent].push(j);
            ends.push((parent, child));
        }
        Ok(Self {
            urdf,
            link_index,
            parent_joint,
            child_joints,
            ends,
        })
    }

    fn link_name(&self, link: usize) -> &'a str {
        &self.urdf.links[link].name
    }

    fn find_end(&self, role: &'static str, name: &str) -> Result<usize, UrdfError> {
        self.link_index
            .get(name)
            .copied()
            .ok_or_else(|| UrdfError::UnknownEnd {
                role,
                link: name.to_owned(),
            })
    }

    /// A link on a cycle of parents, if following parents from `link` meets one.
    fn cycle_from(&self, link: usize) -> Option<usize> {
        let mut at = link;
        for _ in 0..=self.ends.len() {
            match self.parent_joint[at] {
                Some(j) => at = self.ends[j].0,
                None => return None,
            }
        }
        Some(at)
    }

    /// The one link that is no joint's child.
    fn root(&self) -> Result<usize, UrdfError> {
        let roots: Vec<usize> = (0..self.parent_joint.len())
            .filter(|&l| self.parent_joint[l].is_none())
            .collect();
        match roots.as_slice() {
            [root] => Ok(*root),
            [] => match (0..self.parent_joint.len()).find_map(|l| self.cycle_from(l)) {
                Some(link) => Err(UrdfError::Cycle {
                    link: self.link_name(link).to_owned(),
                }),
                None => Err(UrdfError::Roots { roots: Vec::new() }),
            },
            _ => Err(UrdfError::Roots {
                roots: roots
                    .iter()
                    .map(|&l| self.link_name(l).to_owned())
                    .collect(),
            }),
        }
    }

    /// The one leaf below `base`.
    fn only_leaf(&self, base: usize) -> Result<usize, UrdfError> {
        let mut leaves = Vec::new();
        let mut seen = vec![false; self.parent_joint.len()];
        let mut stack = vec![base];
        while let Some(link) = stack.pop() {
            if std::mem::replace(&mut seen[link], true) {
                return Err(UrdfError::Cycle {
                    link: self.link_name(link).to_owned(),
                });
            }
            let children = &self.child_joints[link];
            if children.is_empty() {
                leaves.push(link);
            }
            stack.extend(children.iter().rev().map(|&j| self.ends[j].1));
        }
        match leaves.as_slice() {
            [leaf] if *leaf == base => Err(UrdfError::NoTip {
                base: self.link_name(base).to_owned(),
            }),
            [leaf] => Ok(*leaf),
            _ => {
                let mut names: Vec<String> = leaves
                    .iter()
                    .map(|&l| self.link_name(l).to_owned())
                    .collect();
                names.sort();
                Err(UrdfError::Leaves {
                    base: self.link_name(base).to_owned(),
                    leaves: names,
                })
            }
        }
    }

    /// The joints from `base` down to `tip`, base first.
    fn path(&self, base: usize, tip: usize) -> Result<Vec<usize>, UrdfError> {
        let mut joints = Vec::new();
        let mut at = tip;
        while at != base {
            let Some(j) = self.parent_joint[at] else {
                return Err(UrdfError::NotBelow {
                    tip: self.link_name(tip).to_owned(),
                    base: self.link_name(base).to_owned(),
                });
            };
            joints.push(j);
            if joints.len() > self.ends.len() {
                return Err(UrdfError::Cycle {
                    link: self.link_name(at).to_owned(),
                });
            }
            at = self.ends[j].0;
        }
        if joints.is_empty() {
            return Err(UrdfError::NoTip {
                base: self.link_name(base).to_owned(),
            });
        }
        joints.reverse();
        Ok(joints)
    }
}

fn finite3(v: &[f64; 3], element: &str, attribute: &'static str) -> Result<(), UrdfError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(UrdfError::NonFinite {
            element: element.to_owned(),
            attribute,
        })
    }
}

/// An `<origin>` as a transform, its numbers checked.
fn origin(pose: &urdf_rs::Pose, element: &str) -> Result<Transform, UrdfError> {
    let element = format!("{element} <origin>");
    finite3(&pose.xyz, &element, "xyz")?;
    finite3(&pose.rpy, &element, "rpy")?;
    Ok(transform_from_xyz_rpy(*pose.xyz, *pose.rpy))
}

/// The limits of a moving joint, with the extension's acceleration and jerk limits.
fn limits(
    joint: &urdf_rs::Joint,
    kind: JointKind,
    extension: LimitsElement,
) -> Result<JointLimits, UrdfError> {
    let l = &joint.limit;
    let given = *l != JointLimit::default();
    let bad = |attribute, value, requirement| UrdfError::BadLimit {
        joint: joint.name.clone(),
        attribute,
        value,
        requirement,
    };
    let (min, max) = match kind {
        JointKind::Continuous => (-CONTINUOUS_LIMIT_RAD, CONTINUOUS_LIMIT_RAD),
        _ => {
            if !given {
                return Err(UrdfError::MissingLimit {
                    joint: joint.name.clone(),
                    kind: kind.urdf_name(),
                });
            }
            if !l.lower.is_finite() {
                return Err(bad("lower", l.lower, "must be a finite number"));
            }
            if !l.upper.is_finite() {
                return Err(bad("upper", l.upper, "must be a finite number"));
            }
            if l.upper <= l.lower {
                return Err(bad("upper", l.upper, "must be above lower"));
            }
            (l.lower, l.upper)
        }
    };
    let max_velocity = if given {
        if !(l.velocity.is_finite() && l.velocity > 0.0) {
            return Err(bad(
                "velocity",
                l.velocity,
                "must be a positive finite number",
            ));
        }
        l.velocity
    } else {
        DEFAULT_JOINT_VELOCITY
    };
    // URDF 1.2 writes no effort as infinity, earlier versions as 0.
    let max_effort = match l.effort {
        e if e.is_nan() || e < 0.0 => {
            return Err(bad("effort", e, "must be zero (unknown) or positive"));
        }
        e if e > 0.0 && e.is_finite() => Some(e),
        _ => None,
    };
    let urdf_acceleration =
        (l.acceleration.is_finite() && l.acceleration > 0.0).then_some(l.acceleration);
    let max_acceleration = extension
        .max_acceleration
        .or(urdf_acceleration)
        .unwrap_or(max_velocity / DEFAULT_ACCELERATION_TIME_S);
    Ok(JointLimits {
        min,
        max,
        max_velocity,
        max_acceleration,
        max_jerk: extension
            .max_jerk
            .unwrap_or(max_acceleration / DEFAULT_JERK_TIME_S),
        max_effort,
    })
}

/// A `<visual>`'s shape, its numbers checked.
fn shape(geometry: &Geometry, element: &str) -> Result<Shape, UrdfError> {
    let check = |values: &[f64], name: &str, attribute| {
        if values.iter().all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err(UrdfError::NonFinite {
                element: format!("{element} <{name}>"),
                attribute,
            })
        }
    };
    Ok(match geometry {
        Geometry::Box { size } => {
            check(&size[..], "box", "size")?;
            Shape::Box { size_m: **size }
        }
        Geometry::Cylinder { radius, length } => {
            check(&[*radius, *length], "cylinder", "radius and length")?;
            Shape::Cylinder {
                radius_m: *radius,
                length_m: *length,
            }
        }
        Geometry::Capsule { radius, length } => {
            check(&[*radius, *length], "capsule", "radius and length")?;
            Shape::Capsule {
                radius_m: *radius,
                length_m: *length,
            }
        }
        Geometry::Sphere { radius } => {
            check(&[*radius], "sphere", "radius")?;
            Shape::Sphere { radius_m: *radius }
        }
        Geometry::Mesh { filename, scale } => {
            let scale = scale.map_or([1.0; 3], |s| *s);
            check(&scale, "mesh", "scale")?;
            Shape::Mesh {
                filename: filename.clone(),
                scale,
            }
        }
    })
}

/// The colour of a visual's material, looked up among the document's named materials when
/// the visual names one without a colour.
fn colour(urdf: &urdf_rs::Robot, material: Option<&urdf_rs::Material>) -> Option<[f64; 4]> {
    let material = material?;
    let rgba = material
        .color
        .as_ref()
        .or_else(|| {
            urdf.materials
                .iter()
                .find(|m| m.name == material.name)
                .and_then(|m| m.color.as_ref())
        })?
        .rgba;
    rgba.iter().all(|v| v.is_finite()).then_some(*rgba)
}

/// Reads a URDF document as the chain from `base` to `tip` (see [`super`]).
pub(crate) fn model_from_urdf(
    text: &str,
    base: Option<&str>,
    tip: Option<&str>,
) -> Result<KinematicModel, UrdfError> {
    let urdf = urdf_rs::read_from_string(text).map_err(|e| UrdfError::Parse {
        message: e.to_string(),
    })?;
    let ext: Extensions = extensions::read(text)?;
    let tree = Tree::new(&urdf)?;
    for joint in ext.limits.keys() {
        if !urdf.joints.iter().any(|j| &j.name == joint) {
            return Err(UrdfError::Extension {
                element: "limits".to_owned(),
                message: format!("joint {joint:?} is not defined"),
            });
        }
    }
    let base = match base {
        Some(name) => tree.find_end("base", name)?,
        None => tree.root()?,
    };
    let tool_link = match ext.tool.as_ref().and_then(|t| t.link.as_deref()) {
        Some(name) => Some(tree.find_end("tool", name)?),
        None => None,
    };
    let tip = match (tip, tool_link) {
        (Some(name), _) => tree.find_end("tip", name)?,
        (None, Some(link)) => link,
        (None, None) => tree.only_leaf(base)?,
    };
    let path = tree.path(base, tip)?;

    // Where each link on the path sits: its body and its frame in that body's frame.
    let mut placed: HashMap<usize, (usize, Transform)> = HashMap::new();
    placed.insert(base, (0, Transform::identity()));
    let mut joints = Vec::new();
    let mut body_names = vec![tree.link_name(base).to_owned()];
    let mut body_from_link = Transform::identity();
    for &j in &path {
        let joint = &urdf.joints[j];
        let element = format!("joint {:?}", joint.name);
        let body_from_frame = body_from_link * origin(&joint.origin, &element)?;
        let kind = match joint.joint_type {
            JointType::Fixed => {
                body_from_link = body_from_frame;
                placed.insert(tree.ends[j].1, (joints.len(), body_from_link));
                continue;
            }
            JointType::Revolute => JointKind::Revolute,
            JointType::Continuous => JointKind::Continuous,
            JointType::Prismatic => JointKind::Prismatic,
            ref other => {
                return Err(UrdfError::UnsupportedJoint {
                    joint: joint.name.clone(),
                    kind: format!("{other:?}").to_lowercase(),
                });
            }
        };
        if joint.mimic.is_some() {
            return Err(UrdfError::Mimic {
                joint: joint.name.clone(),
            });
        }
        finite3(&joint.axis.xyz, &format!("{element} <axis>"), "xyz")?;
        let axis = Vector3::from(*joint.axis.xyz);
        let length = axis.norm();
        if length == 0.0 {
            return Err(UrdfError::ZeroAxis {
                joint: joint.name.clone(),
            });
        }
        let turn = z_onto(&(axis / length));
        joints.push(ModelJoint {
            name: joint.name.clone(),
            kind,
            parent_from_joint: body_from_frame * turn,
            limits: limits(
                joint,
                kind,
                ext.limits.get(&joint.name).copied().unwrap_or_default(),
            )?,
        });
        // The child link's frame is the joint's frame turned back.
        body_from_link = Transform::from_parts(nalgebra::Translation3::identity(), turn.inverse());
        placed.insert(tree.ends[j].1, (joints.len(), body_from_link));
        body_names.push(tree.link_name(tree.ends[j].1).to_owned());
    }

    // The tool sits on the last moving body: on the tip, or on a link between the last
    // moving joint and the tip.
    let tool_link = tool_link.unwrap_or(tip);
    let body_from_tool_link = match placed.get(&tool_link) {
        Some(&(body, t)) if body == joints.len() => t,
        _ => {
            return Err(UrdfError::ToolLink {
                link: tree.link_name(tool_link).to_owned(),
            });
        }
    };
    let tool_offset = match &ext.tool {
        Some(t) => transform_from_xyz_rpy(t.xyz, t.rpy),
        None => Transform::identity(),
    };

    let visuals = visuals(&tree, &placed)?;
    Ok(KinematicModel {
        name: urdf.name.clone(),
        source: String::new(),
        joints,
        last_body_from_tool: body_from_tool_link * tool_offset,
        home: ext.home,
        body_names,
        tool_name: tree.link_name(tool_link).to_owned(),
        visuals,
        payload: ext.payload,
    })
}

/// The visuals of every link on the chain, and of every link fixed to one (through fixed
/// joints only), in their bodies' frames.
fn visuals(
    tree: &Tree<'_>,
    placed: &HashMap<usize, (usize, Transform)>,
) -> Result<Vec<Visual>, UrdfError> {
    let mut out = Vec::new();
    for (l, link) in tree.urdf.links.iter().enumerate() {
        if link.visual.is_empty() {
            continue;
        }
        // Up through fixed joints to a placed link (a cycle ends the climb: it has as many
        // steps as joints at most).
        let mut at = l;
        let mut link_from_here = Transform::identity();
        let mut placement = None;
        for _ in 0..=tree.ends.len() {
            if let Some(&(body, body_from_link)) = placed.get(&at) {
                placement = Some((body, body_from_link * link_from_here));
                break;
            }
            match tree.parent_joint[at] {
                Some(j) if tree.urdf.joints[j].joint_type == JointType::Fixed => {
                    let joint = &tree.urdf.joints[j];
                    let element = format!("joint {:?}", joint.name);
                    link_from_here = origin(&joint.origin, &element)? * link_from_here;
                    at = tree.ends[j].0;
                }
                _ => break,
            }
        }
        let Some((body, body_from_link)) = placement else {
            continue;
        };
        for visual in &link.visual {
            let element = format!("link {:?} <visual>", link.name);
            out.push(Visual {
                body,
                body_from_shape: body_from_link * origin(&visual.origin, &element)?,
                shape: shape(&visual.geometry, &element)?,
                rgba: colour(tree.urdf, visual.material.as_ref()),
            });
        }
    }
    Ok(out)
}
