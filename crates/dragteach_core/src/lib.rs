//! The core of dragteach: the robot model, kinematics, inverse kinematics, the
//! joint-limit-avoidance objective and the admittance controller that turns a hand's force
//! into joint motion.
//!
//! The method follows "Research on Human-Redundant Robot Interaction and Configuration
//! Optimization": a 4-DOF redundant arm (a SCHUNK arm with joints 4 and 6 locked), a
//! geometric inverse kinematics with a sampled redundancy parameter, an inverse kinematics on
//! an augmented Jacobian that keeps the joints away from their limits, and a position-based
//! admittance controller ticking every millisecond.
//!
//! The robot is any serial chain of 3 to 8 revolute, continuous or prismatic joints
//! ([`robot::KinematicModel`]), built from the paper's modified D-H table in JSON or from
//! URDF ([`urdf`]); the paper's arm keeps its closed-form paths whichever file it comes from.
//!
//! Everything here is pure computation: no I/O, no clocks, no platform code. The same
//! [`Controller`] runs in the browser and in the native bridge.
//!
//! # Examples
//! ```
//! use dragteach_core::{Robot, ik::{IkMethod, IkOptions}};
//!
//! let robot = Robot::paper_arm();
//! let q = robot.home();
//! let p = robot.fk(&q);
//! let solution = robot.solve_ik(&p, &IkOptions::new(IkMethod::Augmented))?;
//! assert!(solution.converged);
//! assert!((robot.fk(&solution.q) - p).norm() < 1e-6);
//! # Ok::<(), dragteach_core::IkError>(())
//! ```

pub mod admittance;
pub mod controller;
mod error;
pub mod ik;
pub mod kinematics;
pub mod objective;
pub mod payload;
mod planar_kinematics;
pub mod random;
pub mod robot;
pub mod safety;
pub mod sim_arm;
#[cfg(test)]
mod test_rng;
pub mod trajectory;
mod trig;
pub mod urdf;

pub use admittance::{AdmittanceParams, GuidingMode, Preset, TaskSpace};
pub use controller::{ControlMode, ControlOutput, Controller, Fault, Faults, MoveError};
pub use error::{IkError, ParamError, RobotError, UrdfError};
pub use ik::{IkMethod, IkOptions, IkSolution, IkStatus};
pub use robot::{JointVector, MAX_JOINTS, Robot, RobotDescription};
pub use safety::SafetyConfig;
pub use sim_arm::SimArm;

/// A point or vector in the base frame, in metres (or newtons for a force).
pub type Vec3 = nalgebra::Vector3<f64>;
