//! A CANopen master for N CiA 402 position drives on one bus.
//!
//! Start-up ([`Master::start`], then [`Master::poll`] until [`Master::is_running`]): NMT
//! pre-operational; by SDO (one outstanding transfer a node, each with a timeout) the mode of
//! operation, RPDO1 = controlword 0x6040 + set-point (0x607A in cyclic synchronous position
//! mode, 0x60C1:01 in interpolated position mode), TPDO1 = statusword 0x6041 + position
//! actual value 0x6064, both synchronous, and the heartbeat producer time; then NMT start.
//!
//! Each control period: [`Master::poll`] takes in what came (TPDOs, EMCY, heartbeats, SDO
//! answers) and [`Master::cycle`] sends one RPDO a node and a SYNC. The CiA 402 state
//! machine is walked towards "operation enabled" one step a cycle, and only after
//! [`Master::enable`]. An EMCY, a lost heartbeat, a reboot, a drive fault, a following
//! error beyond the limit, TPDOs missing for too many SYNCs or a SYNC gap beyond the window
//! latch a fault and send quick stop to every node at once; [`Master::enable`] clears it.
//!
//! Nothing here blocks or, after [`Master::new`], allocates.

use std::collections::VecDeque;
use std::time::Duration;

use crate::cia301::{self, CobKind, Emergency, NmtCommand, NmtState, Sdo, cob};
use crate::cia402::{Command, DriveState, ModeOfOperation, object};
use crate::{CanFrame, CanTransport, Error};

/// Events kept for [`Master::take_event`]; more are counted in
/// [`Master::dropped_events`].
pub const EVENT_QUEUE: usize = 64;

/// Frames taken from the transport in one [`Master::poll`], at most.
pub const MAX_FRAMES_PER_POLL: usize = 512;

/// How the master runs the drives.
#[derive(Debug, Clone, PartialEq)]
pub struct MasterConfig {
    /// The driven nodes, in the order of the model's joints.
    pub nodes: Vec<u8>,
    /// Locked nodes and the position each is held at, counts.
    pub locked: Vec<(u8, i32)>,
    /// Cyclic synchronous (8) or interpolated (7) position mode.
    pub mode: ModeOfOperation,
    /// The control period, for the drives' interpolation period (0x60C2).
    pub period: Duration,
    /// How long an SDO answer may take.
    pub sdo_timeout: Duration,
    /// The drives' heartbeat producer time, ms (0: no heartbeat, not monitored).
    pub heartbeat_ms: u16,
    /// A heartbeat older than this is lost.
    pub heartbeat_timeout: Duration,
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
    /// Defaults for a 1 ms period: CSP, 100 ms SDO timeout, 100 ms heartbeats lost after
    /// 350 ms, 5° following error limit, 3 missed TPDOs, a 20 ms SYNC window and 0.1° a
    /// cycle (100°/s at 1 kHz).
    pub fn new(nodes: Vec<u8>, locked: Vec<(u8, i32)>) -> Self {
        Self {
            nodes,
            locked,
            mode: ModeOfOperation::CyclicSynchronousPosition,
            period: Duration::from_millis(1),
            sdo_timeout: Duration::from_millis(100),
            heartbeat_ms: 100,
            heartbeat_timeout: Duration::from_millis(350),
            following_error_limit_counts: 5_000,
            max_missed_tpdo: 3,
            sync_window: Duration::from_millis(20),
            max_step_counts: 100,
        }
    }
}

/// Where the master is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// Not started.
    Idle,
    /// Writing the drives' configuration by SDO.
    Configuring,
    /// NMT operational; PDOs and SYNC every cycle.
    Running,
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

#[derive(Debug, Clone, Copy)]
struct SetupWrite {
    index: u16,
    subindex: u8,
    value: u32,
    size: u8,
    /// An abort is reported and start-up goes on.
    optional: bool,
}

#[derive(Debug, Clone, Copy)]
struct PendingSdo {
    index: u16,
    subindex: u8,
    deadline: Duration,
}

#[derive(Debug, Clone)]
struct Node {
    id: u8,
    locked_at: Option<i32>,
    step: usize,
    pending: Option<PendingSdo>,
    configured: bool,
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
    want: Want,
    fault: Option<Error>,
    events: VecDeque<Error>,
    dropped_events: u64,
    running_since: Duration,
    last_sync: Option<Duration>,
    syncs: u64,
}

impl<T: CanTransport> Master<T> {
    /// A master for the configured nodes; checks the ids (1-127, each once, at least one
    /// driven node).
    pub fn new(transport: T, config: MasterConfig) -> Result<Self, Error> {
        if config.nodes.is_empty() {
            return Err(Error::Config {
                reason: "no driven nodes",
            });
        }
        let ids = config
            .nodes
            .iter()
            .copied()
            .chain(config.locked.iter().map(|(n, _)| *n));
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
        if config.max_step_counts <= 0 || config.following_error_limit_counts <= 0 {
            return Err(Error::Config {
                reason: "the step and following error limits must be positive",
            });
        }
        let node = |id: u8, locked_at: Option<i32>| Node {
            id,
            locked_at,
            step: 0,
            pending: None,
            configured: false,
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
            want: Want::Disabled,
            fault: None,
            events: VecDeque::with_capacity(EVENT_QUEUE),
            dropped_events: 0,
            running_since: Duration::ZERO,
            last_sync: None,
            syncs: 0,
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

    /// The oldest unread event (every error seen, faults included).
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

    /// Every node (driven and locked) is in "operation enabled", as asked, with no fault.
    pub fn is_enabled(&self) -> bool {
        self.is_running()
            && self.want == Want::Enabled
            && self.fault.is_none()
            && self
                .nodes
                .iter()
                .all(|n| n.state == DriveState::OperationEnabled)
    }

    /// Some node reports a fault state.
    pub fn any_drive_fault(&self) -> bool {
        self.nodes.iter().any(|n| n.state.is_fault())
    }

    /// The drive state of a node, by id.
    pub fn drive_state(&self, node: u8) -> Option<DriveState> {
        self.nodes.iter().find(|n| n.id == node).map(|n| n.state)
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

    /// Starts the start-up sequence: NMT pre-operational to every node and the first SDO
    /// write to each.
    pub fn start(&mut self, now: Duration) {
        self.phase = Phase::Configuring;
        self.fault = None;
        for i in 0..self.nodes.len() {
            let id = self.nodes[i].id;
            self.send(&cia301::nmt(NmtCommand::EnterPreOperational, id));
            let n = &mut self.nodes[i];
            n.step = 0;
            n.pending = None;
            n.configured = false;
        }
        self.advance_setup(now);
    }

    fn setup_write(&self, node: &Node, step: usize) -> Option<SetupWrite> {
        let id = u32::from(node.id);
        let (sp_index, sp_sub) = self.config.mode.setpoint_object();
        let w = |index, subindex, value, size| SetupWrite {
            index,
            subindex,
            value,
            size,
            optional: false,
        };
        let rpdo_cob = u32::from(cob::RPDO[0]) + id;
        let tpdo_cob = u32::from(cob::TPDO[0]) + id;
        let period_ms = self.config.period.as_millis().clamp(1, 255) as u32;
        Some(match step {
            0 => w(
                object::MODES_OF_OPERATION,
                0,
                u32::from(self.config.mode.value() as u8),
                1,
            ),
            1 => w(object::RPDO1_COMM, 1, cia301::PDO_INVALID | rpdo_cob, 4),
            2 => w(object::RPDO1_MAP, 0, 0, 1),
            3 => w(
                object::RPDO1_MAP,
                1,
                cia301::mapping_entry(object::CONTROLWORD, 0, 16),
                4,
            ),
            4 => w(
                object::RPDO1_MAP,
                2,
                cia301::mapping_entry(sp_index, sp_sub, 32),
                4,
            ),
            5 => w(object::RPDO1_MAP, 0, 2, 1),
            // Transmission type 1: acted on at every SYNC.
            6 => w(object::RPDO1_COMM, 2, 1, 1),
            7 => w(object::RPDO1_COMM, 1, rpdo_cob, 4),
            8 => w(object::TPDO1_COMM, 1, cia301::PDO_INVALID | tpdo_cob, 4),
            9 => w(object::TPDO1_MAP, 0, 0, 1),
            10 => w(
                object::TPDO1_MAP,
                1,
                cia301::mapping_entry(object::STATUSWORD, 0, 16),
                4,
            ),
            11 => w(
                object::TPDO1_MAP,
                2,
                cia301::mapping_entry(object::POSITION_ACTUAL, 0, 32),
                4,
            ),
            12 => w(object::TPDO1_MAP, 0, 2, 1),
            // Transmission type 1: sent at every SYNC.
            13 => w(object::TPDO1_COMM, 2, 1, 1),
            14 => w(object::TPDO1_COMM, 1, tpdo_cob, 4),
            15 => SetupWrite {
                optional: true,
                ..w(
                    object::HEARTBEAT_PRODUCER,
                    0,
                    u32::from(self.config.heartbeat_ms),
                    2,
                )
            },
            // The interpolation period, value × 10^-3 s.
            16 => SetupWrite {
                optional: true,
                ..w(object::INTERPOLATION_PERIOD, 1, period_ms, 1)
            },
            17 => SetupWrite {
                optional: true,
                ..w(object::INTERPOLATION_PERIOD, 2, u32::from((-3i8) as u8), 1)
            },
            _ => return None,
        })
    }

    fn advance_setup(&mut self, now: Duration) {
        if self.phase != Phase::Configuring {
            return;
        }
        for i in 0..self.nodes.len() {
            if self.nodes[i].pending.is_some() || self.nodes[i].configured {
                continue;
            }
            let step = self.nodes[i].step;
            match self.setup_write(&self.nodes[i], step) {
                Some(w) => {
                    let id = self.nodes[i].id;
                    self.send(&cia301::sdo_download(
                        id, w.index, w.subindex, w.value, w.size,
                    ));
                    self.nodes[i].pending = Some(PendingSdo {
                        index: w.index,
                        subindex: w.subindex,
                        deadline: now + self.config.sdo_timeout,
                    });
                }
                None => self.nodes[i].configured = true,
            }
        }
        if self.nodes.iter().all(|n| n.configured) {
            for i in 0..self.nodes.len() {
                let id = self.nodes[i].id;
                self.send(&cia301::nmt(NmtCommand::Start, id));
            }
            self.phase = Phase::Running;
            self.running_since = now;
            self.last_sync = None;
        }
    }

    /// An SDO step of node `i` ended: with `error` (an abort or timeout) or not.
    fn setup_step_done(&mut self, i: usize, error: Option<Error>, now: Duration) {
        let step = self.nodes[i].step;
        let write = self.setup_write(&self.nodes[i], step);
        self.nodes[i].pending = None;
        if let Some(e) = error {
            self.report(e);
            if !write.is_some_and(|w| w.optional) {
                self.phase = Phase::Failed;
                self.fault = Some(e);
                return;
            }
        } else if write.is_some_and(|w| w.index == object::HEARTBEAT_PRODUCER) {
            self.nodes[i].heartbeat_monitored = self.config.heartbeat_ms > 0;
        }
        self.nodes[i].step += 1;
        self.advance_setup(now);
    }

    /// Takes in what came from the bus and checks the time-outs (SDO, heartbeat, SYNC).
    pub fn poll(&mut self, now: Duration) {
        for _ in 0..MAX_FRAMES_PER_POLL {
            match self.transport.try_recv() {
                Ok(Some(f)) => self.handle(&f, now),
                Ok(None) => break,
                Err(e) => {
                    let io = matches!(e, Error::Io { .. });
                    self.report(e);
                    if io {
                        break;
                    }
                }
            }
        }
        match self.phase {
            Phase::Configuring => {
                for i in 0..self.nodes.len() {
                    if let Some(p) = self.nodes[i].pending
                        && now > p.deadline
                    {
                        let e = Error::SdoTimeout {
                            node: self.nodes[i].id,
                            index: p.index,
                            subindex: p.subindex,
                            timeout_ms: self.config.sdo_timeout.as_millis() as u32,
                        };
                        self.setup_step_done(i, Some(e), now);
                        if self.phase != Phase::Configuring {
                            break;
                        }
                    }
                }
            }
            Phase::Running => {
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
            Phase::Idle | Phase::Failed | Phase::Stopped => {}
        }
    }

    fn index_of(&self, node: u8) -> Option<usize> {
        self.nodes.iter().position(|n| n.id == node)
    }

    fn handle(&mut self, f: &CanFrame, now: Duration) {
        match cia301::classify(f.id()) {
            CobKind::SdoResponse(node) => {
                let Some(i) = self.index_of(node) else {
                    return;
                };
                let Some(p) = self.nodes[i].pending else {
                    return;
                };
                match cia301::decode_sdo(node, f.data()) {
                    Ok(Sdo::DownloadResponse { index, subindex })
                        if (index, subindex) == (p.index, p.subindex) =>
                    {
                        self.setup_step_done(i, None, now);
                    }
                    Ok(Sdo::Abort {
                        index,
                        subindex,
                        code,
                    }) if (index, subindex) == (p.index, p.subindex) => {
                        let e = Error::SdoAbort {
                            node,
                            index,
                            subindex,
                            code,
                        };
                        self.setup_step_done(i, Some(e), now);
                    }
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
                    ) => self.report(Error::SdoMismatch {
                        node,
                        index: p.index,
                        subindex: p.subindex,
                        got_index: index,
                        got_subindex: subindex,
                    }),
                    Err(e) => self.report(e),
                }
            }
            CobKind::Tpdo(1, node) => {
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
                let state = DriveState::from_statusword(sw);
                {
                    let n = &mut self.nodes[i];
                    n.statusword = sw;
                    n.state = state;
                    n.actual = Some(pos);
                    n.tpdo_seen = true;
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
            CobKind::Emcy(node) => {
                if self.index_of(node).is_none() {
                    return;
                }
                match Emergency::decode(f.data()) {
                    Some(e) if e.code != 0 => self.latch(Error::Emergency {
                        node,
                        code: e.code,
                        register: e.register,
                    }),
                    Some(_) => {}
                    None => self.report(Error::BadPdo {
                        node,
                        len: f.len(),
                        expected: 8,
                    }),
                }
            }
            CobKind::Heartbeat(node) => {
                let Some(i) = self.index_of(node) else {
                    return;
                };
                let state = f.data().first().and_then(|b| NmtState::from_byte(*b));
                self.nodes[i].last_heartbeat = Some(now);
                self.nodes[i].nmt = state;
                if state == Some(NmtState::BootUp) && self.phase == Phase::Running {
                    self.latch(Error::NodeRebooted { node });
                }
            }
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
            None => Command::EnableOperation.controlword(),
            // Fault reset acts on a rising edge of bit 7: drop it for a cycle first.
            Some(Command::FaultReset) if n.last_controlword & 0x0080 != 0 => {
                Command::DisableVoltage.controlword()
            }
            Some(c) => c.controlword(),
        }
    }

    /// One RPDO to every node with `command` (or what the state machine needs) and the
    /// actual position as target (or, when enabled, the rate-limited target), then SYNC.
    fn send_all(&mut self, command: Option<Command>, targets: Option<&[i32]>) {
        let enabled_ok = self.fault.is_none() && self.want == Want::Enabled;
        let step = self.config.max_step_counts;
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
            n.target = if enabled_ok && n.state == DriveState::OperationEnabled {
                match wanted {
                    Some(w) => {
                        let d = i64::from(w) - i64::from(n.target);
                        let d = d.clamp(-i64::from(step), i64::from(step));
                        (i64::from(n.target) + d) as i32
                    }
                    None => n.target,
                }
            } else {
                n.actual.unwrap_or(n.target)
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
    /// the drives only while enabled, and by at most `max_step_counts` a cycle.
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
