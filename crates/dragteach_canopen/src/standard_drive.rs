//! A second emulated drive, written from the tables of CiA 301 and CiA 402 rather than from
//! the master: the object dictionary is a table of entries (index, subindex, size, access,
//! default), the power state machine a table of numbered transitions with the controlword
//! masks of the "command coding" table, the statusword the "state coding" table. It checks
//! what a strict drive checks (sizes, access, value ranges, the PDO mapping rules, the TPDO
//! COB-ID's "no RTR" bit, the mode against 0x6502), runs the NMT state machine with boot-up
//! messages and the reset of the communication objects, the heartbeat producer and consumer
//! (0x1017, 0x1016) with the error behaviour (0x1029) and the abort connection option
//! (0x6007), SYNC monitoring on the communication cycle period (0x1006), synchronous PDOs,
//! cyclic synchronous position and interpolated position (controlword bit 4, statusword
//! bit 12, linear interpolation over 0x60C2), a quick stop ramp, a following error window
//! (0x6065) and injected faults and warnings. It moves in continuous time (its motion is
//! integrated in [`Device::tick`], not only at SYNC), so a lost master can be watched.
//!
//! Every state change is logged with its time in [`StandardDrive::log`].

use std::time::Duration;

use crate::CanFrame;
use crate::cia301::{self, CobKind, Emergency, NmtCommand, NmtState, Sdo, cob};
use crate::cia402::DriveState;
use crate::emulator::Device;

/// Object access.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Access {
    /// Read only.
    Ro,
    /// Read and write.
    Rw,
}

/// A default that depends on the node or the drive's settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Init {
    Value(u32),
    /// Base + node id (the predefined connection set).
    PlusNode(u32),
    /// The identity (0x1018:n), from the drive's settings.
    Identity(usize),
    /// The supported drive modes.
    SupportedModes,
}

/// One object dictionary entry.
#[derive(Debug, Clone, Copy)]
struct Entry {
    index: u16,
    sub: u8,
    size: u8,
    access: Access,
    default: Init,
}

const fn e(index: u16, sub: u8, size: u8, access: Access, default: Init) -> Entry {
    Entry {
        index,
        sub,
        size,
        access,
        default,
    }
}

use Access::{Ro, Rw};
use Init::{Identity, PlusNode, SupportedModes, Value};

/// The object dictionary (CiA 301 communication area, CiA 402 drive area).
const OD: &[Entry] = &[
    // Device type: profile 402, additional information 0x0002 (servo drive).
    e(0x1000, 0, 4, Ro, Value(0x0002_0192)),
    e(0x1001, 0, 1, Ro, Value(0)),
    e(0x1006, 0, 4, Rw, Value(0)),
    e(0x1007, 0, 4, Rw, Value(0)),
    e(0x1016, 0, 1, Ro, Value(1)),
    e(0x1016, 1, 4, Rw, Value(0)),
    e(0x1017, 0, 2, Rw, Value(0)),
    e(0x1018, 0, 1, Ro, Value(4)),
    e(0x1018, 1, 4, Ro, Identity(0)),
    e(0x1018, 2, 4, Ro, Identity(1)),
    e(0x1018, 3, 4, Ro, Identity(2)),
    e(0x1018, 4, 4, Ro, Identity(3)),
    // Error behaviour, communication error: 0 = pre-operational (if operational).
    e(0x1029, 0, 1, Ro, Value(1)),
    e(0x1029, 1, 1, Rw, Value(0)),
    e(0x1400, 0, 1, Ro, Value(2)),
    e(0x1400, 1, 4, Rw, PlusNode(0x200)),
    e(0x1400, 2, 1, Rw, Value(0xFF)),
    e(0x1600, 0, 1, Rw, Value(0)),
    e(0x1600, 1, 4, Rw, Value(0)),
    e(0x1600, 2, 4, Rw, Value(0)),
    e(0x1600, 3, 4, Rw, Value(0)),
    e(0x1600, 4, 4, Rw, Value(0)),
    e(0x1800, 0, 1, Ro, Value(2)),
    e(0x1800, 1, 4, Rw, PlusNode(0x4000_0180)),
    e(0x1800, 2, 1, Rw, Value(0xFF)),
    e(0x1A00, 0, 1, Rw, Value(0)),
    e(0x1A00, 1, 4, Rw, Value(0)),
    e(0x1A00, 2, 4, Rw, Value(0)),
    e(0x1A00, 3, 4, Rw, Value(0)),
    e(0x1A00, 4, 4, Rw, Value(0)),
    e(0x603F, 0, 2, Ro, Value(0)),
    e(0x6040, 0, 2, Rw, Value(0)),
    e(0x6041, 0, 2, Ro, Value(0)),
    // Abort connection option code: 0 = no action (the standard's default on many drives).
    e(0x6007, 0, 2, Rw, Value(0)),
    // Quick stop option code: 2 = quick stop ramp, then switch on disabled.
    e(0x605A, 0, 2, Rw, Value(2)),
    e(0x6060, 0, 1, Rw, Value(0)),
    e(0x6061, 0, 1, Ro, Value(0)),
    e(0x6064, 0, 4, Ro, Value(0)),
    // Following error window, counts (5°).
    e(0x6065, 0, 4, Rw, Value(5_000)),
    e(0x607A, 0, 4, Rw, Value(0)),
    e(0x60C1, 0, 1, Ro, Value(1)),
    e(0x60C1, 1, 4, Rw, Value(0)),
    e(0x60C2, 0, 1, Ro, Value(2)),
    e(0x60C2, 1, 1, Rw, Value(1)),
    e(0x60C2, 2, 1, Rw, Value(0xFD)),
    e(0x6502, 0, 4, Ro, SupportedModes),
];

/// Objects a PDO may map (index << 16 | sub << 8 | bits): receive, transmit.
const RX_MAPPABLE: [u32; 3] = [0x6040_0010, 0x607A_0020, 0x60C1_0120];
const TX_MAPPABLE: [u32; 3] = [0x6041_0010, 0x6064_0020, 0x6061_0008];

/// SDO abort codes (CiA 301 table 22).
mod abort {
    pub const COMMAND: u32 = 0x0504_0001;
    pub const READ_ONLY: u32 = 0x0601_0002;
    pub const NO_OBJECT: u32 = 0x0602_0000;
    pub const NOT_MAPPABLE: u32 = 0x0604_0041;
    pub const MAPPING_LENGTH: u32 = 0x0604_0042;
    pub const LENGTH: u32 = 0x0607_0010;
    pub const NO_SUBINDEX: u32 = 0x0609_0011;
    pub const VALUE: u32 = 0x0609_0030;
    pub const DEVICE_STATE: u32 = 0x0800_0022;
}

/// The commands of the CiA 402 "command coding" table: (mask, value) on bits 7, 3, 2, 1, 0.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Cmd {
    Shutdown,
    SwitchOn,
    SwitchOnEnable,
    DisableVoltage,
    QuickStop,
    DisableOperation,
    EnableOperation,
}

const COMMAND_CODING: [(Cmd, u16, u16); 7] = [
    (Cmd::Shutdown, 0x0087, 0x0006),
    (Cmd::SwitchOnEnable, 0x008F, 0x000F),
    (Cmd::SwitchOn, 0x008F, 0x0007),
    (Cmd::DisableVoltage, 0x0082, 0x0000),
    (Cmd::QuickStop, 0x0086, 0x0002),
    (Cmd::DisableOperation, 0x008F, 0x0007),
    (Cmd::EnableOperation, 0x008F, 0x000F),
];

use DriveState as S;

/// The transitions of the power state machine driven by the controlword: (number, from,
/// command, to). Transitions 0, 1, 13 and 14 are the drive's own; 15 is fault reset (a
/// rising edge of bit 7); 12 also follows a completed quick stop.
const TRANSITIONS: [(u8, DriveState, Cmd, DriveState); 16] = [
    (2, S::SwitchOnDisabled, Cmd::Shutdown, S::ReadyToSwitchOn),
    (3, S::ReadyToSwitchOn, Cmd::SwitchOn, S::SwitchedOn),
    // 3 then 4 at once ("switch on + enable operation").
    (
        3,
        S::ReadyToSwitchOn,
        Cmd::SwitchOnEnable,
        S::OperationEnabled,
    ),
    (4, S::SwitchedOn, Cmd::EnableOperation, S::OperationEnabled),
    (5, S::OperationEnabled, Cmd::DisableOperation, S::SwitchedOn),
    (6, S::SwitchedOn, Cmd::Shutdown, S::ReadyToSwitchOn),
    (
        7,
        S::ReadyToSwitchOn,
        Cmd::DisableVoltage,
        S::SwitchOnDisabled,
    ),
    (7, S::ReadyToSwitchOn, Cmd::QuickStop, S::SwitchOnDisabled),
    (8, S::OperationEnabled, Cmd::Shutdown, S::ReadyToSwitchOn),
    (
        9,
        S::OperationEnabled,
        Cmd::DisableVoltage,
        S::SwitchOnDisabled,
    ),
    (10, S::SwitchedOn, Cmd::DisableVoltage, S::SwitchOnDisabled),
    (10, S::SwitchedOn, Cmd::QuickStop, S::SwitchOnDisabled),
    (11, S::OperationEnabled, Cmd::QuickStop, S::QuickStopActive),
    (
        12,
        S::QuickStopActive,
        Cmd::DisableVoltage,
        S::SwitchOnDisabled,
    ),
    // 16 only with a quick stop option code of 5-8 (checked where applied).
    (
        16,
        S::QuickStopActive,
        Cmd::EnableOperation,
        S::OperationEnabled,
    ),
    (
        16,
        S::QuickStopActive,
        Cmd::SwitchOnEnable,
        S::OperationEnabled,
    ),
];

/// The "state coding" table: the statusword bits 0-3, 5, 6 of each state.
const STATE_CODING: [(DriveState, u16); 8] = [
    (S::NotReadyToSwitchOn, 0x0000),
    (S::SwitchOnDisabled, 0x0040),
    (S::ReadyToSwitchOn, 0x0021),
    (S::SwitchedOn, 0x0023),
    (S::OperationEnabled, 0x0027),
    (S::QuickStopActive, 0x0007),
    (S::FaultReactionActive, 0x000F),
    (S::Fault, 0x0008),
];

/// What the drive logged, with the time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LogEvent {
    /// A transition of the power state machine (its number in CiA 402) to a state.
    Transition(u8, DriveState),
    /// The NMT state changed.
    Nmt(NmtState),
    /// The heartbeat consumer timed out on this node.
    HeartbeatLost(u8),
    /// No SYNC within 1.5 communication cycle periods.
    SyncLost,
    /// An EMCY was sent.
    Emcy(u16),
    /// An RPDO was received before the first TPDO was sent (the master could not know the
    /// position it carried).
    RpdoBeforeTpdo,
}

/// The drive.
#[derive(Debug, Clone)]
pub struct StandardDrive {
    /// Node id.
    pub node: u8,
    /// Identity (0x1018:1-4).
    pub identity: [u32; 4],
    /// Supported drive modes (0x6502): bit 6 ip, bit 7 csp.
    pub supported_modes: u32,
    /// Speed limit, counts/s.
    pub max_velocity_counts_per_s: f64,
    /// Position loop time constant, s.
    pub time_constant_s: f64,
    /// The quick stop ramp, counts/s².
    pub quick_stop_deceleration: f64,
    /// Refuse a TPDO COB-ID without bit 30 (no RTR), as some drives do.
    pub strict_rtr: bool,
    /// SYNC monitoring on 0x1006 (1.5 periods without SYNC is a communication error).
    pub monitor_sync: bool,
    /// What the drive logged.
    pub log: Vec<(Duration, LogEvent)>,
    /// Every SYNC's arrival time while operational.
    pub sync_times: Vec<Duration>,
    values: Vec<u32>,
    nmt: NmtState,
    booted: bool,
    state: DriveState,
    controlword: u16,
    warning: bool,
    pending: Option<[u8; 8]>,
    position: f64,
    velocity: f64,
    demand: f64,
    ip_from: f64,
    ip_to: f64,
    ip_start: Duration,
    last_time: Option<Duration>,
    last_sync: Option<Duration>,
    sync_count: u64,
    tpdo_sent: bool,
    next_heartbeat: Duration,
    consumer_seen: Option<Duration>,
}

impl StandardDrive {
    /// A drive at `position_counts`, powered up (its boot-up message comes with the first
    /// tick), supporting pp, pv, hm, ip and csp.
    pub fn new(node: u8, position_counts: i32) -> Self {
        let mut d = Self {
            node,
            identity: [0x0000_0999, 0x0000_0402, 0x0001_0000, u32::from(node)],
            supported_modes: 0x0000_00E5,
            max_velocity_counts_per_s: 360_000.0,
            time_constant_s: 0.005,
            quick_stop_deceleration: 2_000_000.0,
            strict_rtr: true,
            monitor_sync: true,
            log: Vec::new(),
            sync_times: Vec::new(),
            values: Vec::new(),
            nmt: NmtState::BootUp,
            booted: false,
            state: DriveState::SwitchOnDisabled,
            controlword: 0,
            warning: false,
            pending: None,
            position: f64::from(position_counts),
            velocity: 0.0,
            demand: f64::from(position_counts),
            ip_from: f64::from(position_counts),
            ip_to: f64::from(position_counts),
            ip_start: Duration::ZERO,
            last_time: None,
            last_sync: None,
            sync_count: 0,
            tpdo_sent: false,
            next_heartbeat: Duration::ZERO,
            consumer_seen: None,
        };
        d.reset_area(0x0000, 0xFFFF);
        d
    }

    /// The NMT state.
    pub fn nmt(&self) -> NmtState {
        self.nmt
    }

    /// The power state.
    pub fn state(&self) -> DriveState {
        self.state
    }

    /// The position, counts.
    pub fn position_counts(&self) -> i32 {
        self.position.round() as i32
    }

    /// The speed, counts/s.
    pub fn velocity(&self) -> f64 {
        self.velocity
    }

    /// The value of an object, as stored (dynamic objects as last computed).
    pub fn value(&self, index: u16, sub: u8) -> Option<u32> {
        Self::entry(index, sub).map(|(i, _)| self.values[i])
    }

    /// The first time a state was entered at or after `since`.
    pub fn entered(&self, state: DriveState, since: Duration) -> Option<Duration> {
        self.log.iter().find_map(|(t, e)| match e {
            LogEvent::Transition(_, s) if *s == state && *t >= since => Some(*t),
            _ => None,
        })
    }

    fn entry(index: u16, sub: u8) -> Option<(usize, Entry)> {
        OD.iter()
            .enumerate()
            .find(|(_, e)| e.index == index && e.sub == sub)
            .map(|(i, e)| (i, *e))
    }

    fn get(&self, index: u16, sub: u8) -> u32 {
        self.value(index, sub).unwrap_or(0)
    }

    fn set(&mut self, index: u16, sub: u8, value: u32) {
        if let Some((i, _)) = Self::entry(index, sub) {
            self.values[i] = value;
        }
    }

    /// Sets the entries with index in `from..=to` to their defaults.
    fn reset_area(&mut self, from: u16, to: u16) {
        self.values.resize(OD.len(), 0);
        for (i, entry) in OD.iter().enumerate() {
            if !(from..=to).contains(&entry.index) {
                continue;
            }
            self.values[i] = match entry.default {
                Value(v) => v,
                PlusNode(base) => base + u32::from(self.node),
                Identity(k) => self.identity[k],
                SupportedModes => self.supported_modes,
            };
        }
    }

    fn logged(&mut self, now: Duration, e: LogEvent) {
        self.log.push((now, e));
    }

    fn set_state(&mut self, now: Duration, number: u8, to: DriveState) {
        if to != self.state {
            self.state = to;
            self.logged(now, LogEvent::Transition(number, to));
        }
    }

    fn set_nmt(&mut self, now: Duration, to: NmtState, out: &mut dyn FnMut(CanFrame)) {
        if to == self.nmt {
            return;
        }
        let was_operational = self.nmt == NmtState::Operational;
        self.nmt = to;
        self.logged(now, LogEvent::Nmt(to));
        if to != NmtState::Operational {
            self.pending = None;
        }
        if was_operational && to != NmtState::Operational {
            // CiA 402: leaving operational is a loss of the connection to the master.
            self.abort_connection(now, out);
        }
    }

    fn mode(&self) -> i8 {
        self.get(0x6061, 0) as u8 as i8
    }

    fn ip_active(&self) -> bool {
        self.state == DriveState::OperationEnabled
            && self.mode() == 7
            && self.controlword & 0x0010 != 0
    }

    fn statusword(&self) -> u16 {
        let mut sw = STATE_CODING
            .iter()
            .find(|(s, _)| *s == self.state)
            .map_or(0, |(_, b)| *b);
        // Bit 4 voltage enabled, bit 9 remote, bit 7 warning.
        if matches!(
            self.state,
            S::ReadyToSwitchOn | S::SwitchedOn | S::OperationEnabled | S::QuickStopActive
        ) {
            sw |= 0x0010;
        }
        sw |= 0x0200;
        if self.warning {
            sw |= 0x0080;
        }
        // Bit 12: ip mode active (7) or target position used (8).
        let follows = match self.mode() {
            7 => self.ip_active(),
            8 => self.state == S::OperationEnabled,
            _ => false,
        };
        if follows {
            sw |= 0x1000;
        }
        // Bit 10: target reached (at rest near the demand).
        if self.velocity.abs() < 1.0 && (self.demand - self.position).abs() < 10.0 {
            sw |= 0x0400;
        }
        sw
    }

    fn emcy(&mut self, now: Duration, code: u16, register: u8, out: &mut dyn FnMut(CanFrame)) {
        self.set(0x1001, 0, u32::from(register));
        out(Emergency {
            code,
            register,
            manufacturer: [0; 5],
        }
        .encode(self.node));
        self.logged(now, LogEvent::Emcy(code));
    }

    /// Faults the drive (transition 13): fault reaction (the quick stop ramp), then fault.
    pub fn fault(&mut self, now: Duration, code: u16, out: &mut dyn FnMut(CanFrame)) {
        self.set(0x603F, 0, u32::from(code));
        self.emcy(now, code, 0x01 | 0x20, out);
        self.set_state(now, 13, S::FaultReactionActive);
    }

    /// A warning: statusword bit 7 and an EMCY with the error register clear.
    pub fn warn(&mut self, now: Duration, code: u16, out: &mut dyn FnMut(CanFrame)) {
        self.warning = true;
        self.emcy(now, code, 0x00, out);
    }

    /// The abort connection option (0x6007): 1 fault, 2 disable voltage, 3 quick stop.
    fn abort_connection(&mut self, now: Duration, out: &mut dyn FnMut(CanFrame)) {
        let option = self.get(0x6007, 0) as u16 as i16;
        let active = matches!(
            self.state,
            S::OperationEnabled | S::SwitchedOn | S::ReadyToSwitchOn
        );
        if !active {
            return;
        }
        match option {
            1 => self.fault(now, 0x8130, out),
            2 => self.set_state(now, 9, S::SwitchOnDisabled),
            3 if self.state == S::OperationEnabled => self.set_state(now, 11, S::QuickStopActive),
            3 => self.set_state(now, 7, S::SwitchOnDisabled),
            _ => {}
        }
    }

    /// A communication error (heartbeat lost, SYNC lost): the error behaviour 0x1029:1.
    fn communication_error(&mut self, now: Duration, code: u16, out: &mut dyn FnMut(CanFrame)) {
        // Error register bit 4: communication error (with bit 0, generic).
        self.emcy(now, code, 0x11, out);
        let operational = self.nmt == NmtState::Operational;
        match self.get(0x1029, 1) {
            0 if operational => self.set_nmt(now, NmtState::PreOperational, out),
            2 => self.set_nmt(now, NmtState::Stopped, out),
            // 1: no change of the NMT state; the connection is still lost.
            _ if operational => self.abort_connection(now, out),
            _ => {}
        }
    }

    /// The controlword applied (at SYNC, or by SDO).
    fn apply_controlword(&mut self, now: Duration, cw: u16) {
        let rising_reset = cw & 0x0080 != 0 && self.controlword & 0x0080 == 0;
        let was_ip = self.ip_active();
        self.controlword = cw;
        if rising_reset {
            if self.state == S::Fault {
                self.set(0x603F, 0, 0);
                self.set(0x1001, 0, 0);
                self.warning = false;
                self.set_state(now, 15, S::SwitchOnDisabled);
            }
            return;
        }
        if cw & 0x0080 != 0 || matches!(self.state, S::Fault | S::FaultReactionActive) {
            return;
        }
        let quick_stop_option = self.get(0x605A, 0) as u16 as i16;
        for (number, from, cmd, to) in TRANSITIONS {
            let (_, mask, value) = COMMAND_CODING
                .iter()
                .copied()
                .find(|(c, _, _)| *c == cmd)
                .unwrap_or((cmd, 0xFFFF, 0xFFFF));
            if from != self.state || cw & mask != value {
                continue;
            }
            if number == 16 && !(5..=8).contains(&quick_stop_option) {
                continue;
            }
            if to == S::OperationEnabled {
                // Enabling holds where the drive is.
                self.demand = self.position;
                self.ip_from = self.position;
                self.ip_to = self.position;
            }
            self.set_state(now, number, to);
            break;
        }
        if self.ip_active() && !was_ip {
            // Ip mode starts from where the drive is.
            self.ip_from = self.position;
            self.ip_to = self.position;
            self.ip_start = now;
        }
    }

    fn interpolation_period_s(&self) -> f64 {
        let value = f64::from(self.get(0x60C2, 1) as u8);
        let index = self.get(0x60C2, 2) as u8 as i8;
        value * 10f64.powi(i32::from(index))
    }

    fn tpdo_cob(&self) -> u32 {
        self.get(0x1800, 1)
    }

    fn sync(&mut self, now: Duration, out: &mut dyn FnMut(CanFrame)) {
        if self.nmt != NmtState::Operational {
            return;
        }
        self.sync_times.push(now);
        self.last_sync = Some(now);
        self.sync_count += 1;
        if let Some(data) = self.pending.take() {
            self.apply_rpdo(now, &data);
        }
        let tpdo_type = self.get(0x1800, 2);
        let cob_id = self.tpdo_cob();
        let every = (1..=240)
            .contains(&tpdo_type)
            .then_some(u64::from(tpdo_type));
        if cob_id & cia301::PDO_INVALID == 0
            && let Some(n) = every
            && self.sync_count.is_multiple_of(n)
        {
            let count = self.get(0x1A00, 0) as usize;
            let mut data = [0u8; 8];
            let mut at = 0;
            for k in 0..count.min(4) {
                let m = self.get(0x1A00, k as u8 + 1);
                let bytes = (m & 0xFF) as usize / 8;
                let v: [u8; 4] = match m >> 8 {
                    0x60_4100 => u32::from(self.statusword()).to_le_bytes(),
                    0x60_6400 => self.position_counts().to_le_bytes(),
                    0x60_6100 => u32::from(self.mode() as u8).to_le_bytes(),
                    _ => [0; 4],
                };
                if at + bytes <= 8 {
                    data[at..at + bytes].copy_from_slice(&v[..bytes]);
                }
                at += bytes;
            }
            out(cia301::frame((cob_id & 0x7FF) as u16, &data[..at.min(8)]));
            self.tpdo_sent = true;
        }
    }

    fn apply_rpdo(&mut self, now: Duration, data: &[u8; 8]) {
        let count = self.get(0x1600, 0) as usize;
        let mut at = 0;
        let mut cw = None;
        let mut setpoint = None;
        for k in 0..count.min(4) {
            let m = self.get(0x1600, k as u8 + 1);
            let bytes = (m & 0xFF) as usize / 8;
            let v = &data[at..(at + bytes).min(8)];
            match m >> 8 {
                0x60_4000 if v.len() == 2 => cw = Some(u16::from_le_bytes([v[0], v[1]])),
                0x60_7A00 | 0x60_C101 if v.len() == 4 => {
                    setpoint = Some((m >> 8, i32::from_le_bytes([v[0], v[1], v[2], v[3]])));
                }
                _ => {}
            }
            at += bytes;
        }
        if let Some(cw) = cw {
            self.set(0x6040, 0, u32::from(cw));
            self.apply_controlword(now, cw);
        }
        match (setpoint, self.mode()) {
            (Some((0x60_7A00, t)), 8) => {
                self.set(0x607A, 0, t as u32);
                if self.state == S::OperationEnabled {
                    self.demand = f64::from(t);
                }
            }
            (Some((0x60_C101, t)), 7) => {
                self.set(0x60C1, 1, t as u32);
                if self.ip_active() {
                    // Linear interpolation from where the demand is to the new set-point
                    // over one interpolation period.
                    self.ip_from = self.demand;
                    self.ip_to = f64::from(t);
                    self.ip_start = now;
                }
            }
            _ => {}
        }
    }

    /// Motion from the last time to `now`, in steps of at most 1 ms.
    fn advance(&mut self, now: Duration, out: &mut dyn FnMut(CanFrame)) {
        let Some(mut t) = self.last_time else {
            self.last_time = Some(now);
            return;
        };
        while t < now {
            let dt = (now - t).min(Duration::from_millis(1));
            t += dt;
            self.integrate(t, dt.as_secs_f64(), out);
        }
        self.last_time = Some(now);
    }

    fn integrate(&mut self, now: Duration, dt: f64, out: &mut dyn FnMut(CanFrame)) {
        match self.state {
            S::OperationEnabled => {
                if self.ip_active() {
                    let period = self.interpolation_period_s().max(1e-4);
                    let s = ((now.saturating_sub(self.ip_start)).as_secs_f64() / period).min(1.0);
                    self.demand = self.ip_from + (self.ip_to - self.ip_from) * s;
                } else if self.mode() == 7 {
                    // Ip mode not active: hold.
                    self.demand = self.position;
                }
                let vmax = self.max_velocity_counts_per_s;
                let wanted = ((self.demand - self.position) / self.time_constant_s.max(1e-4))
                    .clamp(-vmax, vmax);
                self.velocity = wanted;
                self.position += self.velocity * dt;
                let window = f64::from(self.get(0x6065, 0));
                if (self.demand - self.position).abs() > window {
                    self.fault(now, 0x8611, out);
                }
            }
            S::QuickStopActive | S::FaultReactionActive => {
                let dv = self.quick_stop_deceleration * dt;
                self.velocity = if self.velocity.abs() <= dv {
                    0.0
                } else {
                    self.velocity - dv * self.velocity.signum()
                };
                self.position += self.velocity * dt;
                self.demand = self.position;
                if self.velocity == 0.0 {
                    if self.state == S::FaultReactionActive {
                        self.set_state(now, 14, S::Fault);
                    } else if (1..=4).contains(&(self.get(0x605A, 0) as u16 as i16)) {
                        // Quick stop completed: transition 12.
                        self.set_state(now, 12, S::SwitchOnDisabled);
                    }
                }
            }
            _ => {
                // Power stage off: the brake holds.
                self.velocity = 0.0;
                self.demand = self.position;
            }
        }
        self.set(0x6041, 0, u32::from(self.statusword()));
        self.set(0x6064, 0, self.position_counts() as u32);
    }

    fn watchdogs(&mut self, now: Duration, out: &mut dyn FnMut(CanFrame)) {
        let entry = self.get(0x1016, 1);
        let ms = entry & 0xFFFF;
        if ms > 0
            && let Some(seen) = self.consumer_seen
            && now.saturating_sub(seen) > Duration::from_millis(ms.into())
        {
            // Monitoring starts again with the next heartbeat.
            self.consumer_seen = None;
            self.logged(now, LogEvent::HeartbeatLost((entry >> 16) as u8));
            self.communication_error(now, 0x8130, out);
        }
        let period_us = self.get(0x1006, 0);
        if self.monitor_sync
            && period_us > 0
            && self.nmt == NmtState::Operational
            && let Some(last) = self.last_sync
            && now.saturating_sub(last) > Duration::from_micros(u64::from(period_us) * 3 / 2)
        {
            self.last_sync = None;
            self.logged(now, LogEvent::SyncLost);
            self.communication_error(now, 0x8100, out);
        }
    }

    fn nmt_command(&mut self, now: Duration, data: &[u8], out: &mut dyn FnMut(CanFrame)) {
        if data.len() != 2 || (data[1] != 0 && data[1] != self.node) {
            return;
        }
        match NmtCommand::from_byte(data[0]) {
            Some(NmtCommand::Start) => self.set_nmt(now, NmtState::Operational, out),
            Some(NmtCommand::Stop) => self.set_nmt(now, NmtState::Stopped, out),
            Some(NmtCommand::EnterPreOperational) => {
                self.set_nmt(now, NmtState::PreOperational, out);
            }
            Some(c @ (NmtCommand::ResetNode | NmtCommand::ResetCommunication)) => {
                self.set_nmt(now, NmtState::BootUp, out);
                if c == NmtCommand::ResetNode {
                    self.reset_area(0x2000, 0xFFFF);
                }
                self.reset_area(0x1000, 0x1FFF);
                self.consumer_seen = None;
                self.last_sync = None;
                self.booted = false;
                self.boot(now, out);
            }
            None => {}
        }
    }

    fn boot(&mut self, now: Duration, out: &mut dyn FnMut(CanFrame)) {
        if self.booted {
            return;
        }
        self.booted = true;
        out(cia301::heartbeat(self.node, NmtState::BootUp));
        self.set_nmt(now, NmtState::PreOperational, out);
        self.next_heartbeat = now;
    }

    fn sdo(&mut self, now: Duration, f: &CanFrame, out: &mut dyn FnMut(CanFrame)) {
        let tx = cob::SDO_TX + u16::from(self.node);
        let d = f.data();
        let (index, sub) = if d.len() >= 4 {
            (u16::from_le_bytes([d[1], d[2]]), d[3])
        } else {
            (0, 0)
        };
        let answer = match cia301::decode_sdo(self.node, d) {
            Ok(Sdo::DownloadRequest {
                index,
                subindex,
                value,
                size,
            }) => match self.download(now, index, subindex, value, size) {
                Ok(()) => cia301::sdo_download_response(self.node, index, subindex),
                Err(code) => cia301::sdo_abort(tx, index, subindex, code),
            },
            Ok(Sdo::UploadRequest { index, subindex }) => match Self::entry(index, subindex) {
                Some((i, entry)) => {
                    // The identity and modes as set on the drive now (read-only objects).
                    let value = match entry.default {
                        Identity(k) => self.identity[k],
                        SupportedModes => self.supported_modes,
                        Value(_) | PlusNode(_) => self.values[i],
                    };
                    cia301::sdo_upload_response(self.node, index, subindex, value, entry.size)
                }
                None => cia301::sdo_abort(tx, index, subindex, Self::missing(index)),
            },
            _ => cia301::sdo_abort(tx, index, sub, abort::COMMAND),
        };
        out(answer);
    }

    fn missing(index: u16) -> u32 {
        if OD.iter().any(|e| e.index == index) {
            abort::NO_SUBINDEX
        } else {
            abort::NO_OBJECT
        }
    }

    fn download(
        &mut self,
        now: Duration,
        index: u16,
        sub: u8,
        value: u32,
        size: u8,
    ) -> Result<(), u32> {
        let Some((_, entry)) = Self::entry(index, sub) else {
            return Err(Self::missing(index));
        };
        if entry.access == Ro {
            return Err(abort::READ_ONLY);
        }
        if size != entry.size {
            return Err(abort::LENGTH);
        }
        match (index, sub) {
            (0x1400 | 0x1800, 1) => {
                let old = self.get(index, 1);
                let valid_now = old & cia301::PDO_INVALID == 0;
                let stays_valid = value & cia301::PDO_INVALID == 0;
                // CiA 301: the COB-ID of a valid PDO cannot change.
                if valid_now && stays_valid && (old & 0x7FF) != (value & 0x7FF) {
                    return Err(abort::VALUE);
                }
                if index == 0x1800 && self.strict_rtr && value & cia301::PDO_NO_RTR == 0 {
                    return Err(abort::VALUE);
                }
            }
            (0x1400 | 0x1800, 2) if !(value <= 240 || (252..=255).contains(&value)) => {
                return Err(abort::VALUE);
            }
            (0x1600 | 0x1A00, s) => {
                let comm = if index == 0x1600 { 0x1400 } else { 0x1800 };
                if self.get(comm, 1) & cia301::PDO_INVALID == 0 {
                    return Err(abort::DEVICE_STATE);
                }
                let allowed: &[u32] = if index == 0x1600 {
                    &RX_MAPPABLE
                } else {
                    &TX_MAPPABLE
                };
                if s == 0 {
                    if value > 4 {
                        return Err(abort::MAPPING_LENGTH);
                    }
                    let bits: u32 = (1..=value as u8).map(|k| self.get(index, k) & 0xFF).sum();
                    if bits > 64 {
                        return Err(abort::MAPPING_LENGTH);
                    }
                } else {
                    if self.get(index, 0) != 0 {
                        return Err(abort::DEVICE_STATE);
                    }
                    if !allowed.contains(&value) {
                        return Err(abort::NOT_MAPPABLE);
                    }
                }
            }
            (0x6060, 0) => {
                let mode = value as u8 as i8;
                if !(1..=10).contains(&mode) || self.supported_modes & (1u32 << (mode - 1)) == 0 {
                    return Err(abort::VALUE);
                }
                // The display follows at once.
                self.set(0x6061, 0, value);
            }
            (0x6040, 0) => self.apply_controlword(now, value as u16),
            (0x6007, 0) if !(-1..=3).contains(&(value as u16 as i16)) => {
                return Err(abort::VALUE);
            }
            _ => {}
        }
        self.set(index, sub, value);
        Ok(())
    }
}

impl Device for StandardDrive {
    fn node(&self) -> u8 {
        self.node
    }

    fn handle(&mut self, f: &CanFrame, now: Duration, out: &mut dyn FnMut(CanFrame)) {
        self.advance(now, out);
        if !self.booted {
            return;
        }
        let rpdo_cob = self.get(0x1400, 1);
        match cia301::classify(f.id()) {
            CobKind::Nmt => self.nmt_command(now, f.data(), out),
            CobKind::Sync => self.sync(now, out),
            CobKind::Heartbeat(node) if (self.get(0x1016, 1) >> 16) as u8 == node => {
                self.consumer_seen = Some(now);
            }
            CobKind::SdoRequest(node)
                if node == self.node
                    && matches!(self.nmt, NmtState::PreOperational | NmtState::Operational) =>
            {
                self.sdo(now, f, out);
            }
            _ if u32::from(f.id()) == (rpdo_cob & 0x7FF)
                && rpdo_cob & cia301::PDO_INVALID == 0
                && self.nmt == NmtState::Operational =>
            {
                if !self.tpdo_sent {
                    self.logged(now, LogEvent::RpdoBeforeTpdo);
                }
                let mut data = [0u8; 8];
                data[..f.len()].copy_from_slice(f.data());
                let mapped: u32 = (1..=self.get(0x1600, 0) as u8)
                    .map(|k| (self.get(0x1600, k) & 0xFF) / 8)
                    .sum();
                // CiA 301: a PDO shorter than its mapping is not processed (EMCY 0x8210).
                if (f.len() as u32) < mapped {
                    self.emcy(now, 0x8210, 0x11, out);
                } else {
                    self.pending = Some(data);
                }
            }
            _ => {}
        }
    }

    fn tick(&mut self, now: Duration, out: &mut dyn FnMut(CanFrame)) {
        self.advance(now, out);
        if !self.booted {
            self.boot(now, out);
            return;
        }
        self.watchdogs(now, out);
        let ms = self.get(0x1017, 0);
        if ms > 0 && now >= self.next_heartbeat {
            self.next_heartbeat = now + Duration::from_millis(ms.into());
            out(cia301::heartbeat(self.node, self.nmt));
        }
    }

    fn inject_fault(&mut self, code: u16, now: Duration, out: &mut dyn FnMut(CanFrame)) {
        self.advance(now, out);
        self.fault(now, code, out);
    }

    fn position(&self) -> i32 {
        self.position_counts()
    }

    fn power_state(&self) -> DriveState {
        self.state
    }
}
