//! A CANopen master for N CiA 402 position drives on one bus.
//!
//! Start-up ([`Master::start`], then [`Master::poll`] until [`Master::is_running`]):
//! 1. NMT reset communication to each node, and a wait for its boot-up message (a node that
//!    does not boot within [`MasterConfig::boot_timeout`] fails the start-up);
//! 2. by SDO upload, its device type (0x1000: the CiA 402 profile), identity (0x1018:1-4,
//!    checked against [`MasterConfig::expect_vendor`] and [`MasterConfig::expect_products`])
//!    and supported drive modes (0x6502, which must list the mode);
//! 3. by SDO download: the mode of operation; RPDO1 = controlword 0x6040 + set-point (0x607A
//!    in cyclic synchronous position mode, 0x60C1:01 in interpolated position mode); TPDO1 =
//!    statusword 0x6041 + position actual value 0x6064 (its COB-ID with bit 30 set: no RTR),
//!    both synchronous; the heartbeat producer time; the interpolation period 0x60C2; the
//!    communication cycle period 0x1006 (the drive may watch SYNC); no synchronous window
//!    (0x1007 = 0, since the RPDOs go out just before their SYNC); the abort connection
//!    option 0x6007 = quick stop; the consumer heartbeat 0x1016 on the master's own
//!    heartbeat, so that a drive that stops hearing the master stops by itself;
//! 4. the mode of operation display 0x6061 is read back and must be the mode;
//! 5. NMT start.
//!
//! Every SDO transfer has a timeout and is tried again [`MasterConfig::sdo_retries`] times.
//! From the reset on, the master produces its own heartbeat every
//! [`MasterConfig::master_heartbeat_ms`] from [`Master::poll`]: when the control loop stops
//! calling it (the process died, the loop stalled, the adapter is unplugged), the drives'
//! heartbeat consumers time out within [`MasterConfig::watchdog_ms`].
//!
//! Each control period: [`Master::poll`] takes in what came (TPDOs, EMCY, heartbeats, SDO
//! answers) and [`Master::cycle`] sends one RPDO a node and a SYNC. No RPDO goes to a node
//! before its first TPDO, so no target is sent that is not its own position. The CiA 402
//! state machine is walked towards "operation enabled" one step a cycle, and only after
//! [`Master::enable`]; in interpolated position mode the drive then gets controlword bit 4
//! (enable ip mode) and follows the set-points once its statusword reports bit 12 (ip mode
//! active). An EMCY classified as a fault ([`crate::cia301::classify_emcy`]) or not 8 bytes
//! long, a lost heartbeat, a reboot, a heartbeat reporting another NMT state than
//! operational, a drive fault, a following error beyond the limit, TPDOs missing for too many
//! SYNCs, a SYNC gap beyond the window or a failed transport latch a fault and send quick
//! stop to every node at once; [`Master::enable`] clears it. A warning EMCY or statusword
//! warning bit is reported and the arm goes on. A cycle less than half a period after the
//! last SYNC sends nothing (a late tick is followed by a skip, never a burst of SYNCs).
//!
//! Nothing here blocks or, after [`Master::new`], allocates.

mod config;
mod cyclic;
mod identity;
mod sdo_table;
mod startup;
mod supervision;

use std::collections::VecDeque;
use std::time::Duration;

use crate::cia301::{self, CobKind, NmtState};
use crate::cia402::DriveState;
use crate::{CanFrame, CanTransport, Error};

pub use config::MasterConfig;
pub use identity::Identity;
use sdo_table::{Step, steps_for};
use startup::PendingSdo;

/// Events kept for [`Master::take_event`]; more are counted in
/// [`Master::dropped_events`].
pub const EVENT_QUEUE: usize = 64;

/// Frames taken from the transport in one [`Master::poll`], at most.
pub const MAX_FRAMES_PER_POLL: usize = 512;

/// Where the master is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// Not started.
    Idle,
    /// Resetting, identifying and configuring the nodes.
    Configuring,
    /// NMT operational; PDOs and SYNC every cycle.
    Running,
    /// [`Master::probe`] has read every node's identity; nothing was written.
    Probed,
    /// Start-up failed; the error is in [`Master::fault`].
    Failed,
    /// Shut down.
    Stopped,
}

impl Phase {
    fn name(self) -> &'static str {
        match self {
            Self::Idle => "not started",
            Self::Configuring => "configuring",
            Self::Running => "running",
            Self::Probed => "probed",
            Self::Failed => "failed",
            Self::Stopped => "stopped",
        }
    }
}

/// What the drives are asked to be.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Want {
    /// Power stage off.
    Disabled,
    /// Operation enabled, following targets.
    Enabled,
    /// Quick stop (decelerate and hold).
    QuickStop,
}

/// One node as the master sees it: its start-up, its last state, its target.
#[derive(Debug, Clone)]
struct Node {
    id: u8,
    locked_at: Option<i32>,
    steps: Vec<Step>,
    step: usize,
    pending: Option<PendingSdo>,
    booted: bool,
    configured: bool,
    identity: Identity,
    mode_display: Option<i8>,
    heartbeat_monitored: bool,
    last_heartbeat: Option<Duration>,
    nmt: Option<NmtState>,
    statusword: u16,
    state: DriveState,
    actual: Option<i32>,
    target: i32,
    last_controlword: u16,
    tpdo_seen: bool,
    missed: u32,
}

/// The master. `T` is the transport.
#[derive(Debug)]
pub struct Master<T> {
    transport: T,
    config: MasterConfig,
    nodes: Vec<Node>,
    phase: Phase,
    probing: bool,
    want: Want,
    fault: Option<Error>,
    events: VecDeque<Error>,
    dropped_events: u64,
    started_at: Duration,
    running_since: Duration,
    next_heartbeat: Duration,
    last_sync: Option<Duration>,
    syncs: u64,
    skipped_syncs: u64,
}

impl<T: CanTransport> Master<T> {
    /// A master for the configured nodes; fails where [`MasterConfig::validate`] does.
    pub fn new(transport: T, config: MasterConfig) -> Result<Self, Error> {
        config.validate()?;
        let node = |id: u8, locked_at: Option<i32>| Node {
            id,
            locked_at,
            steps: steps_for(&config, id, false),
            step: 0,
            pending: None,
            booted: false,
            configured: false,
            identity: Identity::default(),
            mode_display: None,
            heartbeat_monitored: false,
            last_heartbeat: None,
            nmt: None,
            statusword: 0,
            state: DriveState::Unknown,
            actual: None,
            target: 0,
            last_controlword: 0,
            tpdo_seen: false,
            missed: 0,
        };
        let nodes = config
            .nodes
            .iter()
            .map(|id| node(*id, None))
            .chain(config.locked.iter().map(|(id, at)| node(*id, Some(*at))))
            .collect();
        Ok(Self {
            transport,
            config,
            nodes,
            phase: Phase::Idle,
            probing: false,
            want: Want::Disabled,
            fault: None,
            events: VecDeque::with_capacity(EVENT_QUEUE),
            dropped_events: 0,
            started_at: Duration::ZERO,
            running_since: Duration::ZERO,
            next_heartbeat: Duration::ZERO,
            last_sync: None,
            syncs: 0,
            skipped_syncs: 0,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &MasterConfig {
        &self.config
    }

    /// The transport.
    pub fn transport_mut(&mut self) -> &mut T {
        &mut self.transport
    }

    /// Where the master is.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// Running: NMT operational, cycling.
    pub fn is_running(&self) -> bool {
        self.phase == Phase::Running
    }

    /// What the drives are asked to be.
    pub fn want(&self) -> Want {
        self.want
    }

    /// The latched fault (the first), if any.
    pub fn fault(&self) -> Option<Error> {
        self.fault
    }

    /// The oldest unread event (every error seen, faults and warnings included).
    pub fn take_event(&mut self) -> Option<Error> {
        self.events.pop_front()
    }

    /// Events lost because the queue was full.
    pub fn dropped_events(&self) -> u64 {
        self.dropped_events
    }

    /// SYNCs sent.
    pub fn syncs(&self) -> u64 {
        self.syncs
    }

    /// Cycles that sent nothing because they came less than half a period after the last
    /// SYNC.
    pub fn skipped_syncs(&self) -> u64 {
        self.skipped_syncs
    }

    /// How long the start-up took, from [`Master::start`] to NMT start.
    pub fn startup_time(&self) -> Option<Duration> {
        (self.phase == Phase::Running || self.phase == Phase::Stopped)
            .then(|| self.running_since.saturating_sub(self.started_at))
    }

    /// Every node (driven and locked) is in "operation enabled" and follows the set-points
    /// (in interpolated position mode: ip mode active), as asked, with no fault.
    pub fn is_enabled(&self) -> bool {
        self.is_running()
            && self.want == Want::Enabled
            && self.fault.is_none()
            && self
                .nodes
                .iter()
                .all(|n| self.config.mode.following(n.statusword))
    }

    /// Some node reports a fault state.
    pub fn any_drive_fault(&self) -> bool {
        self.nodes.iter().any(|n| n.state.is_fault())
    }

    /// The drive state of a node, by id.
    pub fn drive_state(&self, node: u8) -> Option<DriveState> {
        self.nodes.iter().find(|n| n.id == node).map(|n| n.state)
    }

    /// What a node reported at start-up, by id.
    pub fn identity(&self, node: u8) -> Option<Identity> {
        self.nodes.iter().find(|n| n.id == node).map(|n| n.identity)
    }

    /// The node ids, driven then locked.
    pub fn node_ids(&self) -> impl Iterator<Item = u8> + '_ {
        self.nodes.iter().map(|n| n.id)
    }

    /// The actual position of the `i`-th driven node, counts; `None` before its first TPDO.
    pub fn actual_counts(&self, i: usize) -> Option<i32> {
        self.nodes
            .get(i)
            .filter(|n| n.locked_at.is_none())
            .and_then(|n| n.actual)
    }

    /// Every node (locked ones too) has reported a position.
    pub fn all_positions_known(&self) -> bool {
        self.nodes.iter().all(|n| n.actual.is_some())
    }

    /// The last target sent to the `i`-th driven node, counts.
    pub fn target_counts(&self, i: usize) -> Option<i32> {
        self.nodes
            .get(i)
            .filter(|n| n.locked_at.is_none())
            .map(|n| n.target)
    }

    fn report(&mut self, e: Error) {
        if self.events.len() < EVENT_QUEUE {
            self.events.push_back(e);
        } else {
            self.dropped_events += 1;
        }
    }

    fn send(&mut self, f: &CanFrame) {
        if let Err(e) = self.transport.send(f) {
            self.report(e);
        }
    }

    /// Takes in what came from the bus, checks the time-outs (boot-up, SDO, heartbeat,
    /// SYNC) and produces the master's heartbeat when due.
    pub fn poll(&mut self, now: Duration) {
        for _ in 0..MAX_FRAMES_PER_POLL {
            match self.transport.try_recv() {
                Ok(Some(f)) => self.handle(&f, now),
                Ok(None) => break,
                Err(e) => {
                    if let Error::Io { .. } = e {
                        // The adapter is gone: nothing reaches the drives any more (their
                        // watchdogs stop them); the arm is faulted.
                        if self.phase == Phase::Running {
                            self.latch(e);
                        } else {
                            self.report(e);
                        }
                        break;
                    }
                    self.report(e);
                }
            }
        }
        self.produce_heartbeat(now);
        match self.phase {
            Phase::Configuring => self.check_setup_timeouts(now),
            Phase::Running => self.check_running_timeouts(now),
            Phase::Idle | Phase::Probed | Phase::Failed | Phase::Stopped => {}
        }
    }

    fn index_of(&self, node: u8) -> Option<usize> {
        self.nodes.iter().position(|n| n.id == node)
    }

    fn handle(&mut self, f: &CanFrame, now: Duration) {
        match cia301::classify(f.id()) {
            CobKind::SdoResponse(node) => self.handle_sdo(node, f, now),
            CobKind::Tpdo(1, node) => self.handle_tpdo(node, f),
            CobKind::Emcy(node) => self.handle_emcy(node, f),
            CobKind::Heartbeat(node) => self.handle_heartbeat(node, f, now),
            _ => {}
        }
    }
}
