//! Teaching a dragteach arm, free of I/O: what the page and the bridge both use.
//!
//! - [`recording`]: the arm sampled while a hand drags it ([`Recorder`]), the idle time
//!   trimmed, the hand's tremor smoothed out, saved and loaded as JSON, exported as CSV;
//! - [`recording_mcap`]: a recording saved and loaded as MCAP, with the URDF and the link
//!   transforms that let Foxglove show the arm moving;
//! - [`replay`]: a recording played back as a moving target for the controller, after an
//!   approach to its first point ([`Player`]);
//! - [`program`]: waypoints taught by guiding, each with the pose and the joints it was
//!   taught in (the elbow chosen) and the settings of the segment arriving at it (joint or
//!   straight-line motion, speed, blend radius, dwell); JSON and CSV;
//! - [`path`]: a segment's path in joint space; a straight line keeps the redundancy as
//!   taught (the paper's ε interpolated for its arm, a null-space posture term for others);
//! - [`timing`]: jerk-limited time parameterization within each joint's velocity,
//!   acceleration and jerk limits and the tool speed cap, blends rounding the corners;
//! - [`check`]: the check of a program against the robot and the safety configuration,
//!   with every offending waypoint and segment and its reason, and its [`Plan`];
//! - [`clock`] and [`run`]: the program clock (pause, step, speed override) and the run
//!   that feeds the controller a joint setpoint a tick ([`ProgramRun`]);
//! - [`export`]: a plan as a ROS `trajectory_msgs/JointTrajectory` in JSON.
//!
//! # The trajectory generator
//!
//! The 1-D profiles (each segment's path parameter, the program clock) are Ruckig's
//! time-optimal jerk-limited profiles from `rsruckig`, a pure-Rust port (MIT) that builds for
//! `wasm32-unknown-unknown`; the `ruckig` crate proper wraps the C++ library and needs a C++
//! toolchain for the target. Ruckig works joint by joint, so the path (straight lines in the
//! workspace, the self-motion, blends) and the limits that follow from its derivatives are
//! this crate's; Ruckig times it.
//!
//! Everything here builds natively and for `wasm32-unknown-unknown`; the types the page's
//! scripts read derive TypeScript declarations with the feature `ts`.
//!
//! # Examples
//! ```
//! use dragteach_core::{AdmittanceParams, Robot, SafetyConfig};
//! use dragteach_teach::{CheckContext, Program, Waypoint, plan};
//!
//! let robot = Robot::paper_arm();
//! let mut program = Program::new("two points".into());
//! let mut q = robot.home();
//! program.waypoints.push(Waypoint::taught(&robot, &q, "A".into()));
//! q[0] += 0.5;
//! program.waypoints.push(Waypoint::taught(&robot, &q, "B".into()));
//! let params = AdmittanceParams::default();
//! let safety = SafetyConfig::default();
//! let cx = CheckContext { robot: &robot, params: &params, safety: &safety };
//! let plan = plan(&program, &cx)?;
//! assert!(plan.path.duration_s() > 0.0);
//! # Ok::<(), dragteach_teach::ProgramReport>(())
//! ```

pub mod check;
pub mod clock;
pub mod error;
pub mod export;
pub mod path;
pub mod program;
pub mod recording;
pub mod recording_mcap;
pub mod replay;
pub mod run;
pub mod timing;

pub use check::{CheckContext, Issue, Part, Plan, Problem, ProgramReport, plan};
pub use error::TeachError;
pub use export::JointTrajectory;
pub use program::{Motion, PROGRAM_VERSION, Program, ProgramFileError, Waypoint};
pub use recording::{RECORDING_VERSION, Recorder, Recording, Sample};
pub use replay::{Player, ReplayPhase, SPEED_RANGE, START_TOLERANCE_M};
pub use run::{OVERRIDE_RANGE, ProgramRun, RunError, RunPhase, RunStatus, StopReason};
pub use timing::PlanLimits;

// The tests also run in headless Chromium (`cargo test --target wasm32-unknown-unknown`).
#[cfg(all(test, target_family = "wasm"))]
wasm_bindgen_test::wasm_bindgen_test_configure!(run_in_browser);
