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

use std::collections::VecDeque;
use std::time::Duration;

use crate::bus_load::Traffic;
use crate::cia301::{self, CobKind, EmcyClass, Emergency, NmtCommand, NmtState, Sdo, cob};
use crate::cia402::{self, Command, DriveState, ModeOfOperation, object};
use crate::{CanFrame, CanTransport, Error};

/// Events kept for [`Master::take_event`]; more are counted in
/// [`Master::dropped_events`].
pub const EVENT_QUEUE: usize = 64;

/// Frames taken from the transport in one [`Master::poll`], at most.
pub const MAX_FRAMES_PER_POLL: usize = 512;

/// SDO uploads of the identification, before any download.
const IDENTIFY_STEPS: usize = 6;

/// How the master runs the drives.
#[derive(Debug, Clone, PartialEq)]
pub struct MasterConfig {
    /// The driven nodes, in the order of the model's joints.
    pub nodes: Vec<u8>,
    /// Locked nodes and the position each is held at, counts.
    pub locked: Vec<(u8, i32)>,
    /// Cyclic synchronous (8) or interpolated (7) position mode.
    pub mode: ModeOfOperation,
    /// The control period: one RPDO set and SYNC each, the drives' interpolation period
    /// (0x60C2) and communication cycle period (0x1006).
    pub period: Duration,
    /// The bus bit rate, for the load check.
    pub bit_per_s: u32,
    /// How long an SDO answer may take.
    pub sdo_timeout: Duration,
    /// How many times an unanswered SDO request is sent again.
    pub sdo_retries: u32,
    /// How long a node may take to send its boot-up message after NMT reset communication.
    pub boot_timeout: Duration,
    /// The drives' heartbeat producer time, ms (0: no heartbeat, not monitored).
    pub heartbeat_ms: u16,
    /// A heartbeat older than this is lost.
    pub heartbeat_timeout: Duration,
    /// The master's node id, in its own heartbeat (0x700 + id).
    pub master_node: u8,
    /// The master's heartbeat period, ms.
    pub master_heartbeat_ms: u16,
    /// The drives' consumer heartbeat time on the master's heartbeat (0x1016), ms: a drive
    /// that hears no heartbeat from the master for this long reacts as its abort connection
    /// option says (0x6007: quick stop). 0: not configured (the drives would stay enabled if
    /// the master died).
    pub watchdog_ms: u16,
    /// The vendor id (0x1018:1) every node must report, if set.
    pub expect_vendor: Option<u32>,
    /// The product codes (0x1018:2) allowed; empty: any.
    pub expect_products: Vec<u32>,
    /// Target minus actual beyond this (counts) is a following error.
    pub following_error_limit_counts: i64,
    /// SYNC cycles in a row without a node's TPDO before it is a fault.
    pub max_missed_tpdo: u32,
    /// The longest gap between SYNCs while enabled.
    pub sync_window: Duration,
    /// The largest change of a node's target in one cycle, counts (a velocity limit).
    pub max_step_counts: i32,
}

impl MasterConfig {
    /// Defaults for a 1 ms period at 500 kbit/s: CSP, 100 ms SDO timeout with 2 retries, 3 s
    /// for the boot-up, 100 ms heartbeats lost after 350 ms, the master's heartbeat every
    /// 20 ms as node 127 and the drives' watchdog on it at 100 ms, 5° following error
    /// limit, 3 missed TPDOs, a 20 ms SYNC window and 0.1° a cycle (100°/s at 1 kHz).
    pub fn new(nodes: Vec<u8>, locked: Vec<(u8, i32)>) -> Self {
        Self {
            nodes,
            locked,
            mode: ModeOfOperation::CyclicSynchronousPosition,
            period: Duration::from_millis(1),
            bit_per_s: 500_000,
            sdo_timeout: Duration::from_millis(100),
            sdo_retries: 2,
            boot_timeout: Duration::from_secs(3),
            heartbeat_ms: 100,
            heartbeat_timeout: Duration::from_millis(350),
            master_node: 127,
            master_heartbeat_ms: 20,
            watchdog_ms: 100,
            expect_vendor: None,
            expect_products: Vec::new(),
            following_error_limit_counts: 5_000,
            max_missed_tpdo: 3,
            sync_window: Duration::from_millis(20),
            max_step_counts: 100,
        }
    }

    /// Every module on the bus, driven and locked.
    pub fn node_count(&self) -> usize {
        self.nodes.len() + self.locked.len()
    }

    /// The cyclic traffic of this configuration.
    pub fn traffic(&self) -> Traffic {
        Traffic {
            nodes: self.node_count(),
            period: self.period,
            drive_heartbeat_ms: self.heartbeat_ms,
            master_heartbeat_ms: self.master_heartbeat_ms,
        }
    }

    /// Checks the configuration without touching the bus: node ids (1-127, each once, at
    /// least one driven node, the master's id not among them), limits, the period (one the
    /// drives' 0x60C2 can express) and the bus load ([`Traffic::check`]). The worst-case load.
    pub fn validate(&self) -> Result<f64, Error> {
        if self.nodes.is_empty() {
            return Err(Error::Config {
                reason: "no driven nodes",
            });
        }
        let ids = self
            .nodes
            .iter()
            .copied()
            .chain(self.locked.iter().map(|(n, _)| *n));
        let mut seen = [false; 128];
        for id in ids {
            if !cia301::NODE_IDS.contains(&id) {
                return Err(Error::Config {
                    reason: "node ids must be 1-127",
                });
            }
            if seen[usize::from(id)] {
                return Err(Error::Config {
                    reason: "a node id is given twice",
                });
            }
            seen[usize::from(id)] = true;
        }
        if !cia301::NODE_IDS.contains(&self.master_node) || seen[usize::from(self.master_node)] {
            return Err(Error::Config {
                reason: "the master's node id must be 1-127 and not a module's",
            });
        }
        if self.max_step_counts <= 0 || self.following_error_limit_counts <= 0 {
            return Err(Error::Config {
                reason: "the step and following error limits must be positive",
            });
        }
        if self.period < Duration::from_micros(100) || self.period > Duration::from_millis(100) {
            return Err(Error::Config {
                reason: "the period must be 0.1-100 ms",
            });
        }
        if cia402::interpolation_period(self.period.as_micros() as u32).is_none() {
            return Err(Error::Config {
                reason: "the period must be a whole number of 0.1 ms (the drives' 0x60C2)",
            });
        }
        if self.watchdog_ms > 0
            && (self.master_heartbeat_ms == 0 || self.watchdog_ms < 2 * self.master_heartbeat_ms)
        {
            return Err(Error::Config {
                reason: "the drives' watchdog must be at least twice the master's heartbeat period",
            });
        }
        if self.heartbeat_ms > 0
            && self.heartbeat_timeout <= Duration::from_millis(self.heartbeat_ms.into())
        {
            return Err(Error::Config {
                reason: "the heartbeat timeout must be longer than the heartbeat period",
            });
        }
        self.traffic().check(self.bit_per_s)
    }
}

/// What a node reports about itself at start-up (`None`: not read, or refused).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Identity {
    /// Device type (0x1000).
    pub device_type: Option<u32>,
    /// Vendor id (0x1018:1).
    pub vendor: Option<u32>,
    /// Product code (0x1018:2).
    pub product: Option<u32>,
    /// Revision number (0x1018:3).
    pub revision: Option<u32>,
    /// Serial number (0x1018:4).
    pub serial: Option<u32>,
    /// Supported drive modes (0x6502).
    pub supported_modes: Option<u32>,
}

impl std::fmt::Display for Identity {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let field = |f: &mut std::fmt::Formatter<'_>, name: &str, v: Option<u32>| match v {
            Some(v) => write!(f, "{name} {v:#010x}"),
            None => write!(f, "{name} -"),
        };
        field(f, "device type", self.device_type)?;
        f.write_str(", ")?;
        field(f, "vendor", self.vendor)?;
        f.write_str(", ")?;
        field(f, "product", self.product)?;
        f.write_str(", ")?;
        field(f, "revision", self.revision)?;
        f.write_str(", serial ")?;
        match self.serial {
            Some(v) => write!(f, "{v}")?,
            None => f.write_str("-")?,
        }
        f.write_str(", modes ")?;
        match self.supported_modes {
            Some(m) => {
                cia402::write_drive_modes(m, f)?;
                write!(f, " ({m:#010x})")
            }
            None => f.write_str("-"),
        }
    }
}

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

/// Where an uploaded value goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Slot {
    DeviceType,
    Vendor,
    Product,
    Revision,
    Serial,
    SupportedModes,
    ModeDisplay,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Op {
    Read(Slot),
    Write { value: u32, size: u8 },
}

/// One SDO transfer of a node's start-up.
#[derive(Debug, Clone, Copy)]
struct Step {
    index: u16,
    subindex: u8,
    op: Op,
    /// An abort (or timeout) is reported and start-up goes on.
    optional: bool,
}

impl Step {
    fn request(&self, node: u8) -> CanFrame {
        match self.op {
            Op::Read(_) => cia301::sdo_upload(node, self.index, self.subindex),
            Op::Write { value, size } => {
                cia301::sdo_download(node, self.index, self.subindex, value, size)
            }
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct PendingSdo {
    index: u16,
    subindex: u8,
    deadline: Duration,
    attempt: u32,
}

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

/// The SDO transfers of a node's start-up, in order: the identification, then (unless only
/// probing) the configuration and the mode check.
fn steps_for(config: &MasterConfig, id: u8, probe: bool) -> Vec<Step> {
    let read = |index, subindex, slot, optional| Step {
        index,
        subindex,
        op: Op::Read(slot),
        optional: optional || probe,
    };
    let mut steps = vec![
        read(object::DEVICE_TYPE, 0, Slot::DeviceType, false),
        read(object::IDENTITY, 1, Slot::Vendor, false),
        read(object::IDENTITY, 2, Slot::Product, true),
        read(object::IDENTITY, 3, Slot::Revision, true),
        read(object::IDENTITY, 4, Slot::Serial, true),
        read(object::SUPPORTED_DRIVE_MODES, 0, Slot::SupportedModes, true),
    ];
    debug_assert_eq!(steps.len(), IDENTIFY_STEPS);
    if probe {
        return steps;
    }
    let write = |index, subindex, value, size, optional| Step {
        index,
        subindex,
        op: Op::Write { value, size },
        optional,
    };
    let id32 = u32::from(id);
    let (sp_index, sp_sub) = config.mode.setpoint_object();
    let rpdo_cob = u32::from(cob::RPDO[0]) + id32;
    let tpdo_cob = (u32::from(cob::TPDO[0]) + id32) | cia301::PDO_NO_RTR;
    let period_us = config.period.as_micros() as u32;
    steps.extend([
        write(
            object::MODES_OF_OPERATION,
            0,
            u32::from(config.mode.value() as u8),
            1,
            false,
        ),
        write(
            object::RPDO1_COMM,
            1,
            cia301::PDO_INVALID | rpdo_cob,
            4,
            false,
        ),
        write(object::RPDO1_MAP, 0, 0, 1, false),
        write(
            object::RPDO1_MAP,
            1,
            cia301::mapping_entry(object::CONTROLWORD, 0, 16),
            4,
            false,
        ),
        write(
            object::RPDO1_MAP,
            2,
            cia301::mapping_entry(sp_index, sp_sub, 32),
            4,
            false,
        ),
        write(object::RPDO1_MAP, 0, 2, 1, false),
        // Transmission type 1: acted on at every SYNC.
        write(object::RPDO1_COMM, 2, 1, 1, false),
        write(object::RPDO1_COMM, 1, rpdo_cob, 4, false),
        write(
            object::TPDO1_COMM,
            1,
            cia301::PDO_INVALID | tpdo_cob,
            4,
            false,
        ),
        write(object::TPDO1_MAP, 0, 0, 1, false),
        write(
            object::TPDO1_MAP,
            1,
            cia301::mapping_entry(object::STATUSWORD, 0, 16),
            4,
            false,
        ),
        write(
            object::TPDO1_MAP,
            2,
            cia301::mapping_entry(object::POSITION_ACTUAL, 0, 32),
            4,
            false,
        ),
        write(object::TPDO1_MAP, 0, 2, 1, false),
        // Transmission type 1: sent at every SYNC.
        write(object::TPDO1_COMM, 2, 1, 1, false),
        write(object::TPDO1_COMM, 1, tpdo_cob, 4, false),
        write(
            object::HEARTBEAT_PRODUCER,
            0,
            u32::from(config.heartbeat_ms),
            2,
            true,
        ),
    ]);
    if let Some((value, index)) = cia402::interpolation_period(period_us) {
        // Interpolated position mode interpolates over this period: required there.
        let optional = config.mode != ModeOfOperation::InterpolatedPosition;
        steps.push(write(
            object::INTERPOLATION_PERIOD,
            1,
            u32::from(value),
            1,
            optional,
        ));
        steps.push(write(
            object::INTERPOLATION_PERIOD,
            2,
            u32::from(index as u8),
            1,
            optional,
        ));
    }
    steps.extend([
        write(object::COMMUNICATION_CYCLE_PERIOD, 0, period_us, 4, true),
        write(object::SYNCHRONOUS_WINDOW, 0, 0, 4, true),
        write(
            object::ABORT_CONNECTION,
            0,
            u32::from(cia402::ABORT_CONNECTION_QUICK_STOP as u16),
            2,
            true,
        ),
    ]);
    if config.watchdog_ms > 0 {
        steps.push(write(
            object::CONSUMER_HEARTBEAT,
            1,
            cia301::consumer_heartbeat_entry(config.master_node, config.watchdog_ms),
            4,
            false,
        ));
    }
    steps.push(read(
        object::MODES_OF_OPERATION_DISPLAY,
        0,
        Slot::ModeDisplay,
        false,
    ));
    steps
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

    /// Starts the start-up sequence: NMT reset communication to every node; the rest follows
    /// in [`Master::poll`].
    pub fn start(&mut self, now: Duration) {
        self.begin(now, false);
    }

    /// Like [`Master::start`], but only reads each node's identity and supported modes
    /// (0x1000, 0x1018, 0x6502) and ends in [`Phase::Probed`]: nothing is written, nothing
    /// enabled. [`Master::identity`] then has what each node reported.
    pub fn probe(&mut self, now: Duration) {
        self.begin(now, true);
    }

    fn begin(&mut self, now: Duration, probe: bool) {
        self.phase = Phase::Configuring;
        self.probing = probe;
        self.fault = None;
        self.want = Want::Disabled;
        self.started_at = now;
        self.next_heartbeat = now;
        for i in 0..self.nodes.len() {
            let steps = steps_for(&self.config, self.nodes[i].id, probe);
            let n = &mut self.nodes[i];
            n.steps = steps;
            n.step = 0;
            n.pending = None;
            n.booted = false;
            n.configured = false;
            n.identity = Identity::default();
            n.mode_display = None;
            n.heartbeat_monitored = false;
            n.actual = None;
            n.nmt = None;
            let id = n.id;
            self.send(&cia301::nmt(NmtCommand::ResetCommunication, id));
        }
        self.produce_heartbeat(now);
    }

    fn produce_heartbeat(&mut self, now: Duration) {
        if self.config.master_heartbeat_ms == 0
            || !matches!(self.phase, Phase::Configuring | Phase::Running)
            || now < self.next_heartbeat
        {
            return;
        }
        let period = Duration::from_millis(self.config.master_heartbeat_ms.into());
        // The next one a period on; a late call does not send a burst.
        self.next_heartbeat = (self.next_heartbeat + period).max(now + period / 2);
        self.send(&cia301::heartbeat(
            self.config.master_node,
            NmtState::Operational,
        ));
    }

    fn fail(&mut self, e: Error) {
        self.report(e);
        self.phase = Phase::Failed;
        self.fault = Some(e);
    }

    fn send_step(&mut self, i: usize, now: Duration, attempt: u32) {
        let id = self.nodes[i].id;
        let Some(step) = self.nodes[i].steps.get(self.nodes[i].step).copied() else {
            return;
        };
        self.send(&step.request(id));
        self.nodes[i].pending = Some(PendingSdo {
            index: step.index,
            subindex: step.subindex,
            deadline: now + self.config.sdo_timeout,
            attempt,
        });
    }

    fn advance_setup(&mut self, now: Duration) {
        if self.phase != Phase::Configuring {
            return;
        }
        for i in 0..self.nodes.len() {
            let n = &self.nodes[i];
            if !n.booted || n.pending.is_some() || n.configured {
                continue;
            }
            if n.step < n.steps.len() {
                self.send_step(i, now, 1);
            } else {
                self.nodes[i].configured = true;
            }
        }
        if !self.nodes.iter().all(|n| n.configured) {
            return;
        }
        if self.probing {
            self.phase = Phase::Probed;
            return;
        }
        for i in 0..self.nodes.len() {
            let id = self.nodes[i].id;
            self.send(&cia301::nmt(NmtCommand::Start, id));
            // A heartbeat sent before the start may still be on its way: the state counts
            // from the first that reports operational.
            self.nodes[i].nmt = None;
        }
        self.phase = Phase::Running;
        self.running_since = now;
        self.last_sync = None;
    }

    /// Checks what the identification of node `i` found (after its last upload).
    fn check_identity(&self, i: usize) -> Result<(), Error> {
        let n = &self.nodes[i];
        let node = n.id;
        let id = n.identity;
        if let Some(t) = id.device_type
            && (t & 0xFFFF) as u16 != cia402::DEVICE_PROFILE_402
        {
            return Err(Error::NotADrive {
                node,
                device_type: t,
            });
        }
        if let Some(expected) = self.config.expect_vendor
            && id.vendor != Some(expected)
        {
            return Err(Error::WrongIdentity {
                node,
                field: "vendor id",
                got: id.vendor.unwrap_or(0),
                expected,
            });
        }
        if let Some(first) = self.config.expect_products.first()
            && !id
                .product
                .is_some_and(|p| self.config.expect_products.contains(&p))
        {
            return Err(Error::WrongIdentity {
                node,
                field: "product code",
                got: id.product.unwrap_or(0),
                expected: *first,
            });
        }
        if let Some(m) = id.supported_modes
            && m & self.config.mode.supported_bit() == 0
        {
            return Err(Error::ModeUnsupported {
                node,
                mode: self.config.mode.value(),
                supported: m,
            });
        }
        Ok(())
    }

    /// An SDO step of node `i` ended: with `error` (an abort or timeout), or with the value
    /// uploaded (0 for a download).
    fn setup_step_done(&mut self, i: usize, result: Result<u32, Error>, now: Duration) {
        let k = self.nodes[i].step;
        let Some(step) = self.nodes[i].steps.get(k).copied() else {
            return;
        };
        self.nodes[i].pending = None;
        match result {
            Err(e) => {
                self.report(e);
                if !step.optional {
                    self.fail(e);
                    return;
                }
            }
            Ok(value) => {
                let n = &mut self.nodes[i];
                match step.op {
                    Op::Read(Slot::DeviceType) => n.identity.device_type = Some(value),
                    Op::Read(Slot::Vendor) => n.identity.vendor = Some(value),
                    Op::Read(Slot::Product) => n.identity.product = Some(value),
                    Op::Read(Slot::Revision) => n.identity.revision = Some(value),
                    Op::Read(Slot::Serial) => n.identity.serial = Some(value),
                    Op::Read(Slot::SupportedModes) => n.identity.supported_modes = Some(value),
                    Op::Read(Slot::ModeDisplay) => {
                        let display = value as u8 as i8;
                        n.mode_display = Some(display);
                        if display != self.config.mode.value() {
                            let node = n.id;
                            self.fail(Error::ModeRefused {
                                node,
                                mode: self.config.mode.value(),
                                display,
                            });
                            return;
                        }
                    }
                    Op::Write { .. } => {
                        if step.index == object::HEARTBEAT_PRODUCER {
                            n.heartbeat_monitored = self.config.heartbeat_ms > 0;
                        }
                    }
                }
            }
        }
        if k + 1 == IDENTIFY_STEPS
            && !self.probing
            && let Err(e) = self.check_identity(i)
        {
            self.fail(e);
            return;
        }
        self.nodes[i].step += 1;
        self.advance_setup(now);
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

    fn check_setup_timeouts(&mut self, now: Duration) {
        if now > self.started_at + self.config.boot_timeout
            && let Some(n) = self.nodes.iter().find(|n| !n.booted)
        {
            let e = Error::NoBootUp {
                node: n.id,
                timeout_ms: self.config.boot_timeout.as_millis() as u32,
            };
            self.fail(e);
            return;
        }
        for i in 0..self.nodes.len() {
            let Some(p) = self.nodes[i].pending else {
                continue;
            };
            if now <= p.deadline {
                continue;
            }
            let node = self.nodes[i].id;
            if p.attempt <= self.config.sdo_retries {
                self.report(Error::SdoRetry {
                    node,
                    index: p.index,
                    subindex: p.subindex,
                    attempt: p.attempt + 1,
                });
                self.send_step(i, now, p.attempt + 1);
                continue;
            }
            let e = Error::SdoTimeout {
                node,
                index: p.index,
                subindex: p.subindex,
                timeout_ms: self.config.sdo_timeout.as_millis() as u32,
            };
            self.setup_step_done(i, Err(e), now);
            if self.phase != Phase::Configuring {
                return;
            }
        }
    }

    fn check_running_timeouts(&mut self, now: Duration) {
        let timeout = self.config.heartbeat_timeout;
        for i in 0..self.nodes.len() {
            let n = &self.nodes[i];
            if !n.heartbeat_monitored {
                continue;
            }
            let since = n.last_heartbeat.unwrap_or(self.running_since);
            let silent = now.saturating_sub(since);
            if silent > timeout {
                let e = Error::HeartbeatLost {
                    node: n.id,
                    silent_ms: silent.as_millis() as u32,
                };
                // Once a heartbeat is lost, it is reported once until it returns.
                self.nodes[i].last_heartbeat = Some(now);
                self.latch(e);
            }
        }
        if let Some(last) = self.last_sync {
            let gap = now.saturating_sub(last);
            if gap > self.config.sync_window && self.want == Want::Enabled {
                self.latch(Error::MissedSync {
                    gap_ms: gap.as_millis() as u32,
                    window_ms: self.config.sync_window.as_millis() as u32,
                });
            }
        }
    }

    fn index_of(&self, node: u8) -> Option<usize> {
        self.nodes.iter().position(|n| n.id == node)
    }

    fn handle_sdo(&mut self, node: u8, f: &CanFrame, now: Duration) {
        let Some(i) = self.index_of(node) else {
            return;
        };
        let Some(p) = self.nodes[i].pending else {
            return;
        };
        let Some(step) = self.nodes[i].steps.get(self.nodes[i].step).copied() else {
            return;
        };
        let ours = |index, subindex| (index, subindex) == (p.index, p.subindex);
        match (cia301::decode_sdo(node, f.data()), step.op) {
            (Ok(Sdo::DownloadResponse { index, subindex }), Op::Write { .. })
                if ours(index, subindex) =>
            {
                self.setup_step_done(i, Ok(0), now);
            }
            (
                Ok(Sdo::UploadResponse {
                    index,
                    subindex,
                    value,
                    ..
                }),
                Op::Read(_),
            ) if ours(index, subindex) => self.setup_step_done(i, Ok(value), now),
            (
                Ok(Sdo::Abort {
                    index,
                    subindex,
                    code,
                }),
                _,
            ) if ours(index, subindex) => {
                let e = Error::SdoAbort {
                    node,
                    index,
                    subindex,
                    code,
                };
                self.setup_step_done(i, Err(e), now);
            }
            (
                Ok(
                    Sdo::DownloadResponse { index, subindex }
                    | Sdo::Abort {
                        index, subindex, ..
                    }
                    | Sdo::UploadResponse {
                        index, subindex, ..
                    }
                    | Sdo::UploadRequest { index, subindex }
                    | Sdo::DownloadRequest {
                        index, subindex, ..
                    },
                ),
                _,
            ) => self.report(Error::SdoMismatch {
                node,
                index: p.index,
                subindex: p.subindex,
                got_index: index,
                got_subindex: subindex,
            }),
            (Err(e), _) => self.report(e),
        }
    }

    fn handle_tpdo(&mut self, node: u8, f: &CanFrame) {
        let Some(i) = self.index_of(node) else {
            return;
        };
        if f.len() != 6 {
            self.report(Error::BadPdo {
                node,
                len: f.len(),
                expected: 6,
            });
            return;
        }
        let d = f.data();
        let sw = u16::from_le_bytes([d[0], d[1]]);
        let pos = i32::from_le_bytes([d[2], d[3], d[4], d[5]]);
        let before = self.nodes[i].state;
        let warned = self.nodes[i].statusword & cia402::SW_WARNING != 0;
        let state = DriveState::from_statusword(sw);
        {
            let n = &mut self.nodes[i];
            n.statusword = sw;
            n.state = state;
            n.actual = Some(pos);
            n.tpdo_seen = true;
        }
        if sw & cia402::SW_WARNING != 0 && !warned {
            self.report(Error::DriveWarning {
                node,
                statusword: sw,
            });
        }
        if state.is_fault() && !before.is_fault() {
            self.latch(Error::DriveFault {
                node,
                statusword: sw,
                state,
            });
        }
        let n = &self.nodes[i];
        let error = i64::from(n.target) - i64::from(pos);
        if self.want == Want::Enabled
            && self.fault.is_none()
            && state == DriveState::OperationEnabled
            && error.abs() > self.config.following_error_limit_counts
        {
            self.latch(Error::FollowingError {
                node,
                error_counts: error,
                limit_counts: self.config.following_error_limit_counts,
            });
        }
    }

    fn handle_emcy(&mut self, node: u8, f: &CanFrame) {
        if self.index_of(node).is_none() {
            return;
        }
        let decoded = (f.len() == 8)
            .then(|| Emergency::decode(f.data()))
            .flatten();
        let Some(e) = decoded else {
            self.latch(Error::EmergencyMalformed { node, len: f.len() });
            return;
        };
        match cia301::classify_emcy(e.code, e.register) {
            EmcyClass::Reset => {}
            EmcyClass::Warning => self.report(Error::EmergencyWarning {
                node,
                code: e.code,
                register: e.register,
            }),
            EmcyClass::Fault => self.latch(Error::Emergency {
                node,
                code: e.code,
                register: e.register,
            }),
        }
    }

    fn handle_heartbeat(&mut self, node: u8, f: &CanFrame, now: Duration) {
        let Some(i) = self.index_of(node) else {
            return;
        };
        let state = f.data().first().and_then(|b| NmtState::from_byte(*b));
        let before = self.nodes[i].nmt;
        self.nodes[i].last_heartbeat = Some(now);
        self.nodes[i].nmt = state;
        match (self.phase, state) {
            // A second boot-up while the first request is out (a stale one from before
            // the reset, then the reset's): the request stands, its retry covers a loss.
            (Phase::Configuring, Some(NmtState::BootUp))
                if self.nodes[i].booted && self.nodes[i].step == 0 => {}
            (Phase::Configuring, Some(NmtState::BootUp)) => {
                let n = &mut self.nodes[i];
                // A boot-up after the reset (or a reboot during the start-up, which resets
                // its communication objects): configure it from the beginning.
                n.booted = true;
                n.configured = false;
                n.step = 0;
                n.pending = None;
                self.advance_setup(now);
            }
            (Phase::Running, Some(NmtState::BootUp)) => self.latch(Error::NodeRebooted { node }),
            // Left operational; or not operational well after the start (a heartbeat sent
            // before the start may arrive just after it: within the SYNC window it counts
            // only once the node has said operational).
            (Phase::Running, Some(s @ (NmtState::PreOperational | NmtState::Stopped)))
                if before == Some(NmtState::Operational)
                    || now > self.running_since + self.config.sync_window =>
            {
                self.latch(Error::NotOperational { node, state: s });
            }
            _ => {}
        }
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

    /// Latches a fault (the first one stays) and sends quick stop to every node now.
    fn latch(&mut self, e: Error) {
        self.report(e);
        if self.fault.is_some() {
            return;
        }
        self.fault = Some(e);
        if self.phase == Phase::Running {
            self.send_all(Some(Command::QuickStop), None);
        }
    }

    /// Quick stop: every node decelerates and holds; [`Master::enable`] resumes.
    pub fn quick_stop(&mut self) {
        self.want = Want::QuickStop;
        if self.phase == Phase::Running {
            self.send_all(Some(Command::QuickStop), None);
        }
    }

    /// Asks for "operation enabled"; clears a latched fault (a drive in fault gets a fault
    /// reset). The drives get there over the next cycles, holding their actual positions.
    pub fn enable(&mut self) -> Result<(), Error> {
        if self.phase != Phase::Running {
            return Err(Error::NotRunning {
                phase: self.phase.name(),
            });
        }
        self.fault = None;
        for n in &mut self.nodes {
            n.missed = 0;
            if let Some(a) = n.actual {
                n.target = a;
            }
        }
        self.want = Want::Enabled;
        Ok(())
    }

    /// Asks for the power stages off (disable voltage) at the next cycle.
    pub fn disable(&mut self) {
        self.want = Want::Disabled;
    }

    fn controlword_for(&self, n: &Node) -> u16 {
        if self.fault.is_some() || self.want == Want::QuickStop {
            return Command::QuickStop.controlword();
        }
        if self.want == Want::Disabled || n.actual.is_none() {
            return Command::DisableVoltage.controlword();
        }
        match n.state.next_towards_enabled() {
            // Enabled: keep it so; in ip mode with bit 4, which starts the interpolation.
            None => self.config.mode.enabled_controlword(),
            // Fault reset acts on a rising edge of bit 7: drop it for a cycle first.
            Some(Command::FaultReset) if n.last_controlword & 0x0080 != 0 => {
                Command::DisableVoltage.controlword()
            }
            Some(c) => c.controlword(),
        }
    }

    /// One RPDO to every node whose position is known with `command` (or what the state
    /// machine needs) and the actual position as target (or, when the drive follows, the
    /// rate-limited target), then SYNC. A quick stop or disable goes to every node.
    fn send_all(&mut self, command: Option<Command>, targets: Option<&[i32]>) {
        let enabled_ok = self.fault.is_none() && self.want == Want::Enabled;
        let step = self.config.max_step_counts;
        let mode = self.config.mode;
        let mut driven = 0;
        for i in 0..self.nodes.len() {
            let cw = match command {
                Some(c) => c.controlword(),
                None => self.controlword_for(&self.nodes[i]),
            };
            let n = &mut self.nodes[i];
            let wanted = match n.locked_at {
                Some(at) => Some(at),
                None => {
                    driven += 1;
                    targets.and_then(|t| t.get(driven - 1).copied())
                }
            };
            let Some(actual) = n.actual else {
                // Its position is not known: no target of ours may reach it. Only a stop
                // goes out (the drive uses no set-point for it).
                if matches!(command, Some(Command::QuickStop | Command::DisableVoltage)) {
                    let c = cw.to_le_bytes();
                    let t = n.target.to_le_bytes();
                    let frame = cia301::frame(
                        cob::RPDO[0] + u16::from(n.id),
                        &[c[0], c[1], t[0], t[1], t[2], t[3]],
                    );
                    n.last_controlword = cw;
                    self.send(&frame);
                }
                continue;
            };
            n.target = if enabled_ok && mode.following(n.statusword) {
                match wanted {
                    Some(w) => {
                        let d = i64::from(w) - i64::from(n.target);
                        let d = d.clamp(-i64::from(step), i64::from(step));
                        (i64::from(n.target) + d) as i32
                    }
                    None => n.target,
                }
            } else {
                actual
            };
            n.last_controlword = cw;
            let c = cw.to_le_bytes();
            let t = n.target.to_le_bytes();
            let frame = cia301::frame(
                cob::RPDO[0] + u16::from(n.id),
                &[c[0], c[1], t[0], t[1], t[2], t[3]],
            );
            self.send(&frame);
        }
        self.send(&cia301::sync());
        self.syncs += 1;
    }

    /// One control cycle: checks that every node answered the last SYNC, then sends each
    /// node its RPDO (controlword and target) and a SYNC. `targets` are the driven nodes'
    /// positions in counts, in [`MasterConfig::nodes`] order; `None` holds. Targets move
    /// the drives only while they follow, and by at most `max_step_counts` a cycle. A cycle
    /// less than half a period after the last SYNC sends nothing.
    pub fn cycle(&mut self, now: Duration, targets: Option<&[i32]>) -> Result<(), Error> {
        if self.phase != Phase::Running {
            return Err(Error::NotRunning {
                phase: self.phase.name(),
            });
        }
        if let Some(t) = targets
            && t.len() != self.config.nodes.len()
        {
            return Err(Error::TargetCount {
                got: t.len(),
                expected: self.config.nodes.len(),
            });
        }
        if let Some(last) = self.last_sync
            && now < last + self.config.period / 2
        {
            // A late tick followed by an early one: skip this SYNC rather than send two
            // close together, which a drive would take as jitter.
            self.skipped_syncs += 1;
            return self.fault.map_or(Ok(()), Err);
        }
        if self.last_sync.is_some() {
            for i in 0..self.nodes.len() {
                let n = &mut self.nodes[i];
                if n.tpdo_seen {
                    n.missed = 0;
                } else {
                    n.missed += 1;
                    if n.missed == self.config.max_missed_tpdo {
                        let e = Error::MissedTpdo {
                            node: n.id,
                            cycles: n.missed,
                        };
                        self.latch(e);
                    }
                }
                self.nodes[i].tpdo_seen = false;
            }
        }
        self.send_all(None, targets);
        self.last_sync = Some(now);
        match self.fault {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }

    /// Disables every drive (disable voltage, applied at the SYNC sent with it), then NMT
    /// pre-operational: PDOs stop. Call on exit; the master can be started again.
    pub fn shutdown(&mut self) {
        if self.phase == Phase::Running {
            self.want = Want::Disabled;
            self.send_all(Some(Command::DisableVoltage), None);
        }
        if self.phase != Phase::Idle {
            for i in 0..self.nodes.len() {
                let id = self.nodes[i].id;
                self.send(&cia301::nmt(NmtCommand::EnterPreOperational, id));
            }
        }
        self.phase = Phase::Stopped;
    }
}
