//! The SCHUNK modular arm's CiA 402 drives over CANopen, behind [`ArmDriver`].
//!
//! Specs:
//! - `slcan:/dev/ttyACM0?bitrate=500000&nodes=3,4,5,6&locked=7:0,8:0` — a serial-line CAN
//!   adapter speaking SLCAN (Lawicel);
//! - `canopen:can0?nodes=3,4,5,6&locked=7:0,8:0` — SocketCAN (Linux).
//!
//! `nodes`: the node ids of the model's joints, base first (as many as the robot has
//! joints). `locked=NODE:DEG,…`: modules that are held at a fixed position, in the module's
//! own degrees (the paper's joints 4 and 6 of the six). The other options are in
//! docs/canopen.md; every one is checked, with the bus load of the configured modules at the
//! period, by [`plan`] before anything is sent ([`Plan::open`] sends the first frame).
//!
//! The control period is the arm's: `period_ms` in the spec or `serve --period-ms` (one of
//! them, or both the same), else the shortest period within the bus load limit rounded up
//! to 0.5 ms. It sets the loop's period, the targets' rate limit and the drives'
//! interpolation and communication cycle periods.
//!
//! Start-up (reset, identity, configuration, NMT start, the first positions) happens in
//! [`Plan::open`], before the control loop runs; the loop's calls only poll and send, and the
//! SLCAN I/O runs on threads of its own ([`super::slcan_thread`]). The drives are enabled only
//! by an explicit command: `serve` calls `enable` once as its loop starts, before its first
//! tick, which this driver ignores unless `enable_on_start=1`; an `enable` once the loop
//! runs (the controlling client's `reset`) enables. A latched fault has already sent quick
//! stop to every module; `enable` clears it. Dropping the driver disables the drives, puts
//! them in NMT pre-operational and closes the adapter's channel.
//!
//! Joint angles map to drive counts at 0.001° a count as `drive = sign · model + offset`,
//! with `sign=1,-1,…` (each ±1) and `offset_deg=0,90,…` (one a joint; default 1 and 0).

mod plan;
#[cfg(test)]
mod tests;

use std::time::{Duration, Instant};

use dragteach_canopen::{CanTransport, Error, Master, MasterConfig, Phase};
use dragteach_core::{JointVector, MAX_JOINTS};

pub use self::plan::{JointMap, PeriodSource, Plan, plan};
use super::{ArmDriver, ArmError, ArmStatus};
use crate::Error as SpecError;

/// A CAN transport that may move to the control thread.
pub type BoxedTransport = Box<dyn CanTransport + Send>;

/// How long the start-up may take after the boot-up wait for the configuration and the
/// first positions.
const STARTUP_TIMEOUT: Duration = Duration::from_secs(5);

/// The CANopen arm.
pub struct CanopenArmDriver {
    master: Master<BoxedTransport>,
    epoch: Instant,
    dof: usize,
    map: JointMap,
    enable_on_start: bool,
    polled: bool,
    cycled: bool,
    synced_this_tick: bool,
    targets: [i32; MAX_JOINTS],
    /// Errors the master reported (all of them, faults included).
    pub events_seen: u64,
    /// The first one.
    pub first_event: Option<Error>,
    /// The first fault latched while running.
    pub first_fault: Option<Error>,
    /// The last one.
    pub last_event: Option<Error>,
}

impl std::fmt::Debug for CanopenArmDriver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CanopenArmDriver")
            .field("phase", &self.master.phase())
            .field("fault", &self.master.fault())
            .field("dof", &self.dof)
            .finish_non_exhaustive()
    }
}

impl CanopenArmDriver {
    /// Runs the start-up on a transport: configuration by SDO, NMT start, then hold cycles
    /// until every module has reported its position. Blocks (up to 5 s); call before the
    /// control loop.
    pub fn start(
        transport: BoxedTransport,
        config: MasterConfig,
        dof: usize,
        map: JointMap,
        enable_on_start: bool,
    ) -> Result<Self, SpecError> {
        let period = config.period;
        let mut master = Master::new(transport, config)?;
        let epoch = Instant::now();
        master.start(epoch.elapsed());
        let deadline = epoch + master.config().boot_timeout + STARTUP_TIMEOUT;
        loop {
            std::thread::sleep(period.min(Duration::from_millis(1)));
            let now = epoch.elapsed();
            master.poll(now);
            while let Some(e) = master.take_event() {
                eprintln!("dragteach: CANopen: {e}");
            }
            match master.phase() {
                Phase::Running => {
                    if master.all_positions_known() {
                        break;
                    }
                    master.cycle(now, None)?;
                }
                Phase::Failed => {
                    let cause = master.fault();
                    master.shutdown();
                    return Err(SpecError::StartupFailed { cause });
                }
                _ => {}
            }
            if Instant::now() > deadline {
                let phase = master.phase();
                master.shutdown();
                return Err(SpecError::StartupTimeout {
                    seconds: (deadline - epoch).as_secs(),
                    phase,
                });
            }
        }
        for id in master.node_ids().collect::<Vec<_>>() {
            if let Some(identity) = master.identity(id) {
                println!("dragteach serve: CANopen node {id}: {identity}");
            }
        }
        println!(
            "dragteach serve: CANopen: {} modules configured in {:.0} ms, positions known after {:.0} ms",
            master.config().node_count(),
            master.startup_time().unwrap_or_default().as_secs_f64() * 1e3,
            epoch.elapsed().as_secs_f64() * 1e3
        );
        if master.config().watchdog_ms == 0 {
            eprintln!(
                "dragteach: CANopen: watchdog_ms=0: the drives do not watch the master; they would stay enabled if serve died"
            );
        }
        let mut targets = [0; MAX_JOINTS];
        for (i, t) in targets.iter_mut().enumerate().take(dof) {
            *t = master.actual_counts(i).unwrap_or(0);
        }
        Ok(Self {
            master,
            epoch,
            dof,
            map,
            enable_on_start,
            polled: false,
            cycled: true,
            synced_this_tick: false,
            targets,
            events_seen: 0,
            first_event: None,
            first_fault: None,
            last_event: None,
        })
    }

    fn now(&self) -> Duration {
        self.epoch.elapsed()
    }

    fn arm_error(&self, e: Error) -> ArmError {
        let joint_of = |node: u8| {
            let c = self.master.config();
            c.nodes
                .iter()
                .position(|n| *n == node)
                .or_else(|| {
                    c.locked
                        .iter()
                        .position(|(n, _)| *n == node)
                        .map(|i| c.nodes.len() + i)
                })
                .unwrap_or(0)
        };
        match e {
            Error::Emergency { node, code, .. } => ArmError::DriveFault {
                joint: joint_of(node),
                code,
            },
            Error::DriveFault {
                node, statusword, ..
            } => ArmError::DriveFault {
                joint: joint_of(node),
                code: statusword,
            },
            Error::FollowingError { node, .. } => ArmError::DriveFault {
                joint: joint_of(node),
                code: 0x8611,
            },
            Error::EmergencyMalformed { node, .. } => ArmError::DriveFault {
                joint: joint_of(node),
                code: 0,
            },
            Error::MissedTpdo { node, .. }
            | Error::HeartbeatLost { node, .. }
            | Error::NotOperational { node, .. }
            | Error::NodeRebooted { node } => ArmError::NoResponse {
                joint: joint_of(node),
            },
            _ => ArmError::NoResponse { joint: 0 },
        }
    }

    /// One RPDO set and SYNC, at most once a tick (between two `actual` calls): a tick that
    /// already held the drives leaves the new targets for the next.
    fn send_cycle(&mut self, now: Duration, targets: Option<usize>) -> Result<(), Error> {
        if self.synced_this_tick {
            return self.master.fault().map_or(Ok(()), Err);
        }
        self.synced_this_tick = true;
        match targets {
            Some(n) => self.master.cycle(now, Some(&self.targets[..n])),
            None => self.master.cycle(now, None),
        }
    }

    fn drain_events(&mut self) {
        while let Some(e) = self.master.take_event() {
            self.events_seen += 1;
            self.first_event.get_or_insert(e);
            self.last_event = Some(e);
        }
        if let Some(f) = self.master.fault() {
            self.first_fault.get_or_insert(f);
        }
    }
}

impl ArmDriver for CanopenArmDriver {
    fn enable(&mut self) -> Result<(), ArmError> {
        if !self.polled && !self.enable_on_start {
            // An enable before the control loop's first tick is the loop's own at start,
            // not a client's: the drives wait for the client's command.
            return Ok(());
        }
        for (i, t) in self.targets.iter_mut().enumerate().take(self.dof) {
            if let Some(a) = self.master.actual_counts(i) {
                *t = a;
            }
        }
        self.master.enable().map_err(|e| self.arm_error(e))
    }

    fn disable(&mut self) -> Result<(), ArmError> {
        self.master.disable();
        let now = self.now();
        // Send the disable now: the loop may not cycle a disabled arm again.
        let _ = self.master.cycle(now, None);
        Ok(())
    }

    fn quick_stop(&mut self) -> Result<(), ArmError> {
        self.master.quick_stop();
        Ok(())
    }

    fn actual(&mut self) -> Result<JointVector, ArmError> {
        let now = self.now();
        self.polled = true;
        self.master.poll(now);
        self.synced_this_tick = false;
        if !self.cycled && self.master.is_running() {
            // No target last tick (disabled or stopped): keep SYNC and the TPDOs going.
            let _ = self.send_cycle(now, None);
        }
        self.cycled = false;
        self.drain_events();
        let mut q = JointVector::zeros();
        for i in 0..self.dof {
            match self.master.actual_counts(i) {
                Some(c) => q[i] = self.map.model_rad(i, c),
                None => return Err(ArmError::NoResponse { joint: i }),
            }
        }
        Ok(q)
    }

    fn cycle(&mut self, target: &JointVector, _dt_s: f64) -> Result<(), ArmError> {
        let now = self.now();
        self.cycled = true;
        if !target.iter().take(self.dof).all(|v| v.is_finite()) {
            let _ = self.send_cycle(now, None);
            return Err(ArmError::BadTarget);
        }
        if !self.master.is_enabled() {
            let _ = self.send_cycle(now, None);
            return Err(ArmError::NotEnabled);
        }
        for i in 0..self.dof {
            self.targets[i] = self.map.counts(i, target[i]);
        }
        let r = self.send_cycle(now, Some(self.dof));
        r.map_err(|e| self.arm_error(e))
    }

    fn status(&self) -> ArmStatus {
        ArmStatus {
            enabled: self.master.is_enabled(),
            faulted: self.master.fault().is_some() || self.master.any_drive_fault(),
        }
    }
}

impl Drop for CanopenArmDriver {
    fn drop(&mut self) {
        self.master.shutdown();
        self.drain_events();
        // Off the control path now: say what went wrong while running.
        if let (Some(first), Some(last)) = (self.first_event, self.last_event) {
            eprintln!(
                "dragteach: CANopen: {} error(s) while running ({} lost), the first: {first}; the last: {last}",
                self.events_seen,
                self.master.dropped_events()
            );
        }
        if let Some(f) = self.first_fault {
            eprintln!("dragteach: CANopen: the first fault that stopped the arm: {f}");
        }
        if self.master.skipped_syncs() > 0 {
            eprintln!(
                "dragteach: CANopen: {} SYNC(s) skipped (a tick less than half a period after the last)",
                self.master.skipped_syncs()
            );
        }
    }
}
