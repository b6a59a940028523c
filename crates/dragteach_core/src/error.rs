//! The errors of the core: one enum per concern, each variant carrying the facts.

use thiserror::Error;

/// A robot description that cannot be used.
#[derive(Debug, Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum RobotError {
    /// The file is not valid JSON of the expected shape.
    #[error("robot description is not valid: {message}")]
    Parse {
        /// What the parser said.
        message: String,
    },
    /// The description uses a convention other than modified D-H.
    #[error("unsupported D-H convention {convention:?} (expected \"modified_dh\")")]
    Convention {
        /// The convention found.
        convention: String,
    },
    /// Position-only tasks need at least 3 joints; the fixed buffers hold at most
    /// [`crate::MAX_JOINTS`].
    #[error("robot has {count} joints; between {min} and {max} are supported")]
    JointCount {
        /// How many joints the description has.
        count: usize,
        /// The fewest supported.
        min: usize,
        /// The most supported.
        max: usize,
    },
    /// A number in the description is NaN or infinite.
    #[error("joint {joint}: {field} is not a finite number")]
    NonFinite {
        /// The joint's index (or the joint count for the tool).
        joint: usize,
        /// The field's name.
        field: &'static str,
    },
    /// A joint's limits are empty, reversed or (a rotation's) wider than two turns.
    #[error(
        "joint {joint}: limits [{min_rad}, {max_rad}] must satisfy min < max and, for a revolute joint, max - min <= 4π"
    )]
    Limits {
        /// The joint's index.
        joint: usize,
        /// The lower limit.
        min_rad: f64,
        /// The upper limit.
        max_rad: f64,
    },
    /// A joint's velocity limit is not positive.
    #[error("joint {joint}: max_velocity_rad_per_s = {value} must be > 0")]
    Velocity {
        /// The joint's index.
        joint: usize,
        /// The value found.
        value: f64,
    },
    /// A joint's acceleration limit is not positive.
    #[error("joint {joint}: max_acceleration_rad_per_s2 = {value} must be > 0")]
    Acceleration {
        /// The joint's index.
        joint: usize,
        /// The value found.
        value: f64,
    },
    /// A joint's jerk limit is not positive.
    #[error("joint {joint}: max_jerk_rad_per_s3 = {value} must be > 0")]
    Jerk {
        /// The joint's index.
        joint: usize,
        /// The value found.
        value: f64,
    },
    /// A joint's effort limit is given but not a positive number.
    #[error("joint {joint}: max_effort = {value} must be > 0")]
    Effort {
        /// The joint's index.
        joint: usize,
        /// The value found.
        value: f64,
    },
    /// The URDF cannot be read as a serial chain. Its message is this one's, not its source
    /// (so that a chain of causes, as `anyhow` prints it, says it once).
    #[error("URDF: {0}")]
    Urdf(UrdfError),
    /// The stored payload is not one a tool can be.
    #[error("{0}")]
    Payload(crate::payload::PayloadError),
    /// The home pose has the wrong number of joints.
    #[error("home pose has {got} values for {expected} joints")]
    HomeLength {
        /// Values in `home_rad`.
        got: usize,
        /// Joints in the description.
        expected: usize,
    },
    /// A joint value lies outside that joint's limits.
    #[error("joint {joint}: {position_rad} rad is outside [{min_rad}, {max_rad}]")]
    OutOfLimits {
        /// The joint's index.
        joint: usize,
        /// The offending value.
        position_rad: f64,
        /// The lower limit.
        min_rad: f64,
        /// The upper limit.
        max_rad: f64,
    },
    /// A joint vector of the wrong length was given.
    #[error("expected {expected} joint values, got {got}")]
    JointVectorLength {
        /// Values given.
        got: usize,
        /// Joints of the robot.
        expected: usize,
    },
    /// A joint value is NaN or infinite.
    #[error("joint {joint}: value is not a finite number")]
    NonFiniteJoint {
        /// The joint's index.
        joint: usize,
    },
}

impl From<UrdfError> for RobotError {
    fn from(e: UrdfError) -> Self {
        RobotError::Urdf(e)
    }
}

/// A URDF that cannot be read as a serial chain; each variant names the element.
#[derive(Debug, Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum UrdfError {
    /// Not well-formed XML, or not URDF (the parser's message).
    #[error("not a valid URDF document: {message}")]
    Parse {
        /// What the parser said.
        message: String,
    },
    /// Two links, or two joints, have the same name.
    #[error("two {element}s are named {name:?}")]
    Duplicate {
        /// `link` or `joint`.
        element: &'static str,
        /// The name.
        name: String,
    },
    /// A joint names a link the file does not have.
    #[error("joint {joint:?}: {role} link {link:?} is not defined")]
    UnknownLink {
        /// The joint.
        joint: String,
        /// `parent` or `child`.
        role: &'static str,
        /// The link it names.
        link: String,
    },
    /// A link is the child of more than one joint: a closed loop, which a serial chain
    /// (and URDF's tree) cannot hold.
    #[error(
        "link {link:?} is the child of joints {joints:?}: a closed loop (URDF describes a tree)"
    )]
    Loop {
        /// The link.
        link: String,
        /// The joints that name it as their child.
        joints: Vec<String>,
    },
    /// Following parents from a link comes back to it.
    #[error("the joints form a cycle through link {link:?}")]
    Cycle {
        /// A link on the cycle.
        link: String,
    },
    /// No link, or more than one, is no joint's child, and no base link was named.
    #[error("{} (name the base link)", roots_message(.roots))]
    Roots {
        /// The links that are no joint's child.
        roots: Vec<String>,
    },
    /// The base or tip link named is not in the file.
    #[error("{role} link {link:?} is not defined")]
    UnknownEnd {
        /// `base`, `tip` or `tool`.
        role: &'static str,
        /// The link named.
        link: String,
    },
    /// Nothing hangs below the base: there is no tip.
    #[error("no tip: link {base:?} has no joints below it")]
    NoTip {
        /// The base link.
        base: String,
    },
    /// Several leaves below the base, and no tip was named.
    #[error("several leaf links below {base:?}: {leaves:?} (name the tip link)")]
    Leaves {
        /// The base link.
        base: String,
        /// The leaves.
        leaves: Vec<String>,
    },
    /// The tip is not below the base.
    #[error("tip link {tip:?} is not below base link {base:?}")]
    NotBelow {
        /// The tip link.
        tip: String,
        /// The base link.
        base: String,
    },
    /// A joint on the chain of a type a serial arm cannot have (floating, planar,
    /// spherical).
    #[error(
        "joint {joint:?}: type {kind} is not supported on the chain (revolute, continuous, prismatic and fixed are)"
    )]
    UnsupportedJoint {
        /// The joint.
        joint: String,
        /// Its type.
        kind: String,
    },
    /// A joint on the chain that follows another (`<mimic>`): its value is not free, which
    /// the chain's joint vector cannot say.
    #[error("joint {joint:?}: <mimic> joints are not supported on the chain")]
    Mimic {
        /// The joint.
        joint: String,
    },
    /// A number is NaN or infinite.
    #[error("{element}: {attribute} is not finite")]
    NonFinite {
        /// Where: `joint "j2" <origin>`, `link "l1" <visual> <box>`, ...
        element: String,
        /// The attribute.
        attribute: &'static str,
    },
    /// A joint's axis is the zero vector.
    #[error("joint {joint:?}: <axis xyz> is zero")]
    ZeroAxis {
        /// The joint.
        joint: String,
    },
    /// A revolute or prismatic joint without `<limit>`.
    #[error("joint {joint:?}: a {kind} joint needs <limit lower=.. upper=.. velocity=..>")]
    MissingLimit {
        /// The joint.
        joint: String,
        /// Its type.
        kind: &'static str,
    },
    /// A `<limit>` attribute out of range.
    #[error("joint {joint:?}: <limit {attribute}=\"{value}\"> {requirement}")]
    BadLimit {
        /// The joint.
        joint: String,
        /// The attribute.
        attribute: &'static str,
        /// Its value.
        value: f64,
        /// What it must be.
        requirement: &'static str,
    },
    /// A dragteach extension element that cannot be used.
    #[error("<dragteach:{element}>: {message}")]
    Extension {
        /// The element's local name.
        element: String,
        /// What is wrong.
        message: String,
    },
    /// A document with another number of moving joints than the robot it should describe.
    #[error("{found} moving joints for a robot of {expected}")]
    JointCount {
        /// Moving joints in the document.
        found: usize,
        /// The robot's joints.
        expected: usize,
    },
    /// The tool's link is not fixed to the last moving body of the chain.
    #[error(
        "<dragteach:tool link={link:?}>: the link must be on the chain at or after the last moving joint"
    )]
    ToolLink {
        /// The link named.
        link: String,
    },
}

fn roots_message(roots: &[String]) -> String {
    if roots.is_empty() {
        "every link is some joint's child: no root".to_owned()
    } else {
        format!("several root links: {roots:?}")
    }
}

/// An inverse-kinematics request that cannot be attempted. (A target that cannot be reached
/// is not an error: it is a solution with `converged == false` and the closest point.)
#[derive(Debug, Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum IkError {
    /// The target has a NaN or infinite coordinate.
    #[error("target position is not finite: [{x}, {y}, {z}]")]
    NonFiniteTarget {
        /// x in metres.
        x: f64,
        /// y in metres.
        y: f64,
        /// z in metres.
        z: f64,
    },
    /// A task's target (a position or a pose) has a NaN or infinite number.
    #[error("the task's target is not finite")]
    NonFiniteTask,
    /// The starting configuration is unusable. Its message is this one's, not its source
    /// (so that a chain of causes, as `anyhow` prints it, says it once).
    #[error("starting configuration: {0}")]
    Seed(RobotError),
    /// The method needs a kinematic structure this robot does not have.
    #[error("IK method {method} is not available for this robot: {reason}")]
    Unsupported {
        /// The method asked for.
        method: &'static str,
        /// Why it does not apply.
        reason: &'static str,
    },
}

impl From<RobotError> for IkError {
    fn from(e: RobotError) -> Self {
        IkError::Seed(e)
    }
}

/// A controller parameter set that is rejected as a whole (nothing of it is applied).
#[derive(Debug, Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum ParamError {
    /// A parameter is NaN or infinite.
    #[error("parameter {name} is not a finite number")]
    NonFinite {
        /// The parameter's name.
        name: &'static str,
    },
    /// A parameter lies outside its allowed range.
    #[error("parameter {name} = {value} is outside [{min}, {max}]")]
    OutOfRange {
        /// The parameter's name.
        name: &'static str,
        /// The value given.
        value: f64,
        /// Lowest allowed.
        min: f64,
        /// Highest allowed.
        max: f64,
    },
    /// A parameter above the ceiling of the safety configuration.
    #[error(
        "parameter {name} = {value} is above its ceiling {ceiling} (set by the safety configuration)"
    )]
    AboveCeiling {
        /// The parameter's name.
        name: &'static str,
        /// The value given.
        value: f64,
        /// The ceiling.
        ceiling: f64,
    },
    /// A parameter below the floor of the safety configuration.
    #[error(
        "parameter {name} = {value} is below its floor {floor} (set by the safety configuration)"
    )]
    BelowFloor {
        /// The parameter's name.
        name: &'static str,
        /// The value given.
        value: f64,
        /// The floor.
        floor: f64,
    },
    /// The IK method cannot be used with this robot.
    #[error("IK method {method} is not available for this robot: {reason}")]
    Method {
        /// The method asked for.
        method: &'static str,
        /// Why not.
        reason: &'static str,
    },
}
