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
    /// A joint's effort limit is given but not a positive number.
    #[error("joint {joint}: max_effort = {value} must be > 0")]
    Effort {
        /// The joint's index.
        joint: usize,
        /// The value found.
        value: f64,
    },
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
    /// The starting configuration is unusable.
    #[error("starting configuration: {0}")]
    Seed(#[from] RobotError),
    /// The method needs a kinematic structure this robot does not have.
    #[error("IK method {method} is not available for this robot: {reason}")]
    Unsupported {
        /// The method asked for.
        method: &'static str,
        /// Why it does not apply.
        reason: &'static str,
    },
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
