//! Arm drivers behind [`ArmDriver`], shaped after a CANopen CiA 402 drive in cyclic
//! synchronous (or interpolated) position mode: enable and disable (the state machine's
//! "operation enabled" and "switched on"), a target position written every cycle (RPDO
//! 0x607A/0x60C1), the actual position read every cycle (TPDO 0x6064), faults (0x6041 bit 3)
//! and a quick stop (0x6040 command).
//!
//! Every method is called from the 1 kHz control thread: it must not block, allocate or
//! take a lock that another thread may hold long. A bus driver does its frame I/O with
//! non-blocking sockets and reports a missing response as a fault, not by waiting.

pub mod canopen;
pub mod simulated;
pub mod slcan_thread;

use std::time::Duration;

use dragteach_core::{JointVector, Robot};

use crate::Error;
use crate::spec::DeviceSpec;

/// What an arm driver reports as wrong.
#[derive(Debug, thiserror::Error, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum ArmError {
    /// The drive is not enabled; motion commands are refused.
    #[error("arm is not enabled")]
    NotEnabled,
    /// A drive reports a fault (CiA 402 "fault" state); the arm is stopped.
    #[error("joint {joint} reports fault code {code:#06x}")]
    DriveFault {
        /// The joint, base first.
        joint: usize,
        /// The drive's error code (0x603F for CiA 402).
        code: u16,
    },
    /// A drive did not answer in time.
    #[error("joint {joint} did not answer within the cycle")]
    NoResponse {
        /// The joint.
        joint: usize,
    },
    /// A target was not finite.
    #[error("non-finite target refused")]
    BadTarget,
}

/// The drive's state as the control loop sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ArmStatus {
    /// Operation enabled: targets are followed.
    pub enabled: bool,
    /// A fault is latched (cleared by `enable`).
    pub faulted: bool,
}

/// A robot arm commanded in joint positions once per control cycle.
pub trait ArmDriver: Send {
    /// Brings the drives to "operation enabled", holding the actual position; clears a
    /// latched fault when the cause is gone.
    fn enable(&mut self) -> Result<(), ArmError>;
    /// Disables the drives (brakes on, power stage off).
    fn disable(&mut self) -> Result<(), ArmError>;
    /// Quick stop: decelerate to rest now and hold; `enable` resumes.
    fn quick_stop(&mut self) -> Result<(), ArmError>;
    /// The actual joint positions, radians (the last cycle's).
    fn actual(&mut self) -> Result<JointVector, ArmError>;
    /// Writes this cycle's target positions and advances one cycle of `dt_s`.
    fn cycle(&mut self, target: &JointVector, dt_s: f64) -> Result<(), ArmError>;
    /// State.
    fn status(&self) -> ArmStatus;
}

/// An arm checked from its spec, nothing opened or sent yet.
#[derive(Debug)]
pub enum ArmPlan {
    /// The simulated arm (built: it touches nothing).
    Sim(simulated::SimArmDriver),
    /// A CANopen arm.
    Canopen(canopen::Plan),
}

/// The arm kinds [`plan`] knows, as a spec names them.
pub const KINDS: [&str; 3] = ["sim", "slcan", "canopen"];

/// Checks the spec of an arm for `robot` before anything is opened: every option (an
/// unknown one is an error, so a typo sends nothing on the bus), and for a CANopen arm the
/// control period (`period` is `serve --period-ms`) and the bus load.
pub fn plan(spec: &DeviceSpec, robot: &Robot, period: Option<Duration>) -> Result<ArmPlan, Error> {
    let plan = match spec.kind.as_str() {
        "sim" => ArmPlan::Sim(simulated::SimArmDriver::from_spec(spec, robot)?),
        "slcan" | "canopen" => ArmPlan::Canopen(canopen::plan(spec, robot, period)?),
        other => {
            return Err(Error::UnknownArm {
                kind: other.to_string(),
            });
        }
    };
    spec.check_all_used()?;
    Ok(plan)
}

impl ArmPlan {
    /// The control period the arm needs, if it has one (the simulation has none).
    pub fn period(&self) -> Option<Duration> {
        match self {
            Self::Sim(_) => None,
            Self::Canopen(p) => Some(p.period()),
        }
    }

    /// Runs the arm's I/O threads, where it has any, under SCHED_FIFO at this priority.
    pub fn set_io_priority(&mut self, priority: u8) {
        if let Self::Canopen(p) = self {
            p.set_io_priority(priority);
        }
    }

    /// Opens the arm (a CANopen arm runs its start-up here).
    pub fn open(self) -> Result<Box<dyn ArmDriver>, Error> {
        Ok(match self {
            Self::Sim(arm) => Box::new(arm),
            Self::Canopen(p) => Box::new(p.open()?),
        })
    }

    /// What the arm's modules say about themselves, one line each; enables nothing.
    pub fn probe(self) -> Result<Vec<String>, Error> {
        match self {
            Self::Sim(_) => Ok(vec!["sim: a simulated arm, nothing to probe".to_string()]),
            Self::Canopen(p) => {
                let summary = p.summary();
                let mut lines = vec![format!("CANopen: {summary}")];
                for (node, identity) in p.probe()? {
                    lines.push(format!("node {node}: {identity}"));
                }
                Ok(lines)
            }
        }
    }
}

/// Checks and opens the arm a spec names, with no control period of the command line's.
pub fn open(spec: &DeviceSpec, robot: &Robot) -> Result<Box<dyn ArmDriver>, Error> {
    plan(spec, robot, None)?.open()
}
