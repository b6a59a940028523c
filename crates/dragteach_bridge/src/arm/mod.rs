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
pub mod sim;

use anyhow::{Result, bail};
use dragteach_core::{JointVector, Robot};

use crate::spec::DeviceSpec;

/// What an arm driver reports as wrong.
#[derive(Debug, thiserror::Error, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
// Drive faults and timeouts come from bus drivers; the simulation has neither.
#[allow(dead_code)]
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

/// Opens the arm a spec names.
pub fn open(spec: &DeviceSpec, robot: &Robot) -> Result<Box<dyn ArmDriver>> {
    let arm: Box<dyn ArmDriver> = match spec.kind.as_str() {
        "sim" => Box::new(sim::SimArmDriver::from_spec(spec, robot)?),
        "slcan" | "canopen" => Box::new(canopen::open(spec, robot)?),
        other => bail!("unknown arm kind {other:?} (sim, slcan, canopen)"),
    };
    spec.check_all_used()?;
    Ok(arm)
}
