//! An emulated CiA 402 position drive and an in-memory CAN bus, for tests of code that
//! uses the [`Master`](crate::Master).
//!
//! The drive has an SDO server (expedited transfers) over a small object dictionary
//! (0x6040, 0x6041, 0x6060, 0x6061, 0x607A, 0x60C1:01, 0x60C2, 0x6064, 0x603F, 0x1017 and
//! RPDO1/TPDO1 parameters 0x1400/0x1600/0x1800/0x1A00, with the CiA 301 rule that a
//! mapping may only change while its PDO is invalid), NMT, the CiA 402 state machine, the
//! synchronous PDOs (the RPDO is acted on at SYNC; the TPDO answers each SYNC), a first-order
//! lag with a velocity limit from target to position, heartbeats, a heartbeat consumer that
//! quick-stops the drive when the master's heartbeat stops, and injected faults (EMCY plus
//! the statusword's fault state). Written alongside the master; [`crate::standard_drive`] is
//! a second model written from the standard's tables.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;

use crate::cia301::{self, CobKind, Emergency, NmtCommand, NmtState, Sdo, cob};
use crate::cia402::{self, Command, DriveState, object};
use crate::{CanFrame, CanTransport, Error};

/// EMCY code of a following error (CiA 402).
pub const EMCY_FOLLOWING_ERROR: u16 = 0x8611;

/// A device on an [`EmulatedBus`].
pub trait Device {
    /// Its node id.
    fn node(&self) -> u8;
    /// A frame from the bus; answers go to `out`.
    fn handle(&mut self, f: &CanFrame, now: Duration, out: &mut dyn FnMut(CanFrame));
    /// Time passes (heartbeats, watchdogs, motion).
    fn tick(&mut self, now: Duration, out: &mut dyn FnMut(CanFrame));
    /// Faults the device now with this EMCY code.
    fn inject_fault(&mut self, code: u16, now: Duration, out: &mut dyn FnMut(CanFrame));
    /// Its position, counts.
    fn position(&self) -> i32;
    /// Its power state.
    fn power_state(&self) -> DriveState;
}

/// One emulated drive.
#[derive(Debug, Clone)]
pub struct EmulatedDrive {
    /// Node id.
    pub node: u8,
    /// Lag of position behind target, s.
    pub time_constant_s: f64,
    /// Velocity limit, counts/s.
    pub max_velocity_counts_per_s: f64,
    /// When set, the drive sends and answers nothing (a cut cable).
    pub mute: bool,
    /// SDO writes to these (index, subindex) are aborted with the code.
    pub refuse: Vec<(u16, u8, u32)>,
    /// When set, SDO requests get no answer (the rest works).
    pub ignore_sdo: bool,
    /// Identity (0x1018:1-4): vendor, product, revision, serial.
    pub identity: [u32; 4],
    /// Supported drive modes (0x6502).
    pub supported_modes: u32,
    nmt: NmtState,
    state: DriveState,
    mode: i8,
    controlword: u16,
    pending: Option<(u16, i32)>,
    target: i32,
    position: f64,
    error_code: u16,
    heartbeat_ms: u16,
    last_heartbeat: Option<Duration>,
    last_sync: Option<Duration>,
    rpdo_cob: u32,
    rpdo_type: u8,
    rpdo_map: [u32; 8],
    rpdo_count: u8,
    tpdo_cob: u32,
    tpdo_type: u8,
    tpdo_map: [u32; 8],
    tpdo_count: u8,
    interpolation: (u8, u8),
    cycle_period_us: u32,
    sync_window_us: u32,
    abort_connection: u16,
    consumer: Option<(u8, u16)>,
    consumer_seen: Option<Duration>,
    /// Heartbeat consumer timeouts (the master's heartbeat stopped).
    pub watchdog_trips: u32,
    /// Quick stop commands acted on.
    pub quick_stops: u32,
    /// SYNCs seen while operational.
    pub syncs: u64,
    /// SDO writes done.
    pub sdo_writes: u32,
}

impl EmulatedDrive {
    /// A drive at `position_counts`, pre-operational, switch on disabled, with the default
    /// PDO set of the predefined connection set (valid, unmapped).
    pub fn new(node: u8, position_counts: i32) -> Self {
        Self {
            node,
            time_constant_s: 0.01,
            max_velocity_counts_per_s: 200_000.0,
            mute: false,
            refuse: Vec::new(),
            ignore_sdo: false,
            identity: [0x0000_0999, 0x0000_0402, 0x0001_0000, u32::from(node)],
            supported_modes: 0x0000_00E5,
            nmt: NmtState::PreOperational,
            state: DriveState::SwitchOnDisabled,
            mode: 0,
            controlword: 0,
            pending: None,
            target: position_counts,
            position: f64::from(position_counts),
            error_code: 0,
            heartbeat_ms: 0,
            last_heartbeat: None,
            last_sync: None,
            rpdo_cob: u32::from(cob::RPDO[0]) + u32::from(node),
            rpdo_type: 0xFF,
            rpdo_map: [0; 8],
            rpdo_count: 0,
            tpdo_cob: u32::from(cob::TPDO[0]) + u32::from(node),
            tpdo_type: 0xFF,
            tpdo_map: [0; 8],
            tpdo_count: 0,
            interpolation: (1, 0xFD),
            cycle_period_us: 0,
            sync_window_us: 0,
            abort_connection: 0,
            consumer: None,
            consumer_seen: None,
            watchdog_trips: 0,
            quick_stops: 0,
            syncs: 0,
            sdo_writes: 0,
        }
    }

    /// The NMT state.
    pub fn nmt(&self) -> NmtState {
        self.nmt
    }

    /// The CiA 402 state.
    pub fn state(&self) -> DriveState {
        self.state
    }

    /// The statusword.
    pub fn statusword(&self) -> u16 {
        let mut sw = self.state.statusword_bits() | cia402::SW_REMOTE;
        if matches!(
            self.state,
            DriveState::ReadyToSwitchOn
                | DriveState::SwitchedOn
                | DriveState::OperationEnabled
                | DriveState::QuickStopActive
        ) {
            sw |= cia402::SW_VOLTAGE_ENABLED;
        }
        if self.follows() {
            // Bit 12: ip mode active (mode 7) or "follows the command value" (mode 8).
            sw |= cia402::SW_IP_MODE_ACTIVE;
        }
        sw
    }

    /// In operation enabled and following set-points: in ip mode only with controlword
    /// bit 4 (enable ip mode).
    fn follows(&self) -> bool {
        self.state == DriveState::OperationEnabled
            && (self.mode != 7 || self.controlword & cia402::CW_ENABLE_IP_MODE != 0)
    }

    /// The communication cycle period (0x1006), µs.
    pub fn cycle_period_us(&self) -> u32 {
        self.cycle_period_us
    }

    /// The abort connection option code (0x6007).
    pub fn abort_connection(&self) -> u16 {
        self.abort_connection
    }

    /// The consumer heartbeat entry (0x1016:1): the node watched and the time, ms.
    pub fn consumer_heartbeat(&self) -> Option<(u8, u16)> {
        self.consumer
    }

    /// The interpolation period (0x60C2:1, :2).
    pub fn interpolation_period(&self) -> (u8, i8) {
        (self.interpolation.0, self.interpolation.1 as i8)
    }

    /// The TPDO1 COB-ID as written (0x1800:1).
    pub fn tpdo_cob_id(&self) -> u32 {
        self.tpdo_cob
    }

    fn reset_communication(&mut self) {
        let node = self.node;
        self.rpdo_cob = u32::from(cob::RPDO[0]) + u32::from(node);
        self.tpdo_cob = u32::from(cob::TPDO[0]) + u32::from(node);
        self.rpdo_type = 0xFF;
        self.tpdo_type = 0xFF;
        self.rpdo_count = 0;
        self.tpdo_count = 0;
        self.heartbeat_ms = 0;
        self.consumer = None;
        self.consumer_seen = None;
        self.cycle_period_us = 0;
        self.sync_window_us = 0;
        self.pending = None;
        self.nmt = NmtState::PreOperational;
    }

    /// The position, counts.
    pub fn position_counts(&self) -> i32 {
        self.position.round() as i32
    }

    /// The target in force, counts.
    pub fn target_counts(&self) -> i32 {
        self.target
    }

    /// The mode of operation (0x6060).
    pub fn mode(&self) -> i8 {
        self.mode
    }

    /// The last error code (0x603F).
    pub fn error_code(&self) -> u16 {
        self.error_code
    }

    /// Stops the heartbeat (as a drive whose producer died would); PDOs go on.
    pub fn stop_heartbeat(&mut self) {
        self.heartbeat_ms = 0;
    }

    /// The producer heartbeat time (0x1017), ms.
    pub fn heartbeat_ms(&self) -> u16 {
        self.heartbeat_ms
    }

    /// Faults the drive: fault state, 0x603F = `code`, and an EMCY with it.
    pub fn fault(&mut self, code: u16, out: &mut dyn FnMut(CanFrame)) {
        self.state = DriveState::Fault;
        self.error_code = code;
        if !self.mute {
            out(Emergency {
                code,
                register: 0x01,
                manufacturer: [0; 5],
            }
            .encode(self.node));
        }
    }

    /// Time passes: heartbeats, and the watch on the master's.
    pub fn step_time(&mut self, now: Duration, out: &mut dyn FnMut(CanFrame)) {
        if self.mute {
            return;
        }
        if let (Some((_, ms)), Some(seen)) = (self.consumer, self.consumer_seen)
            && ms > 0
            && now.saturating_sub(seen) > Duration::from_millis(ms.into())
        {
            // The master's heartbeat is lost: EMCY, pre-operational, and the abort
            // connection option (3: quick stop).
            self.consumer_seen = None;
            self.watchdog_trips += 1;
            out(Emergency {
                code: 0x8130,
                register: 0x11,
                manufacturer: [0; 5],
            }
            .encode(self.node));
            if self.nmt == NmtState::Operational {
                self.nmt = NmtState::PreOperational;
            }
            if self.abort_connection == 3 && self.state == DriveState::OperationEnabled {
                self.quick_stops += 1;
                self.state = DriveState::QuickStopActive;
            }
        }
        if self.heartbeat_ms == 0 {
            return;
        }
        let due = self.last_heartbeat.is_none_or(|t| {
            now.saturating_sub(t) >= Duration::from_millis(self.heartbeat_ms.into())
        });
        if due {
            self.last_heartbeat = Some(now);
            out(cia301::heartbeat(self.node, self.nmt));
        }
    }

    /// A frame from the bus.
    pub fn receive(&mut self, f: &CanFrame, now: Duration, out: &mut dyn FnMut(CanFrame)) {
        if self.mute {
            return;
        }
        match cia301::classify(f.id()) {
            CobKind::Heartbeat(node) if self.consumer.is_some_and(|(n, _)| n == node) => {
                self.consumer_seen = Some(now);
            }
            CobKind::Nmt => {
                let d = f.data();
                if d.len() != 2 || (d[1] != 0 && d[1] != self.node) {
                    return;
                }
                match NmtCommand::from_byte(d[0]) {
                    Some(NmtCommand::Start) => self.nmt = NmtState::Operational,
                    Some(NmtCommand::Stop) => self.nmt = NmtState::Stopped,
                    Some(NmtCommand::EnterPreOperational) => self.nmt = NmtState::PreOperational,
                    Some(NmtCommand::ResetNode | NmtCommand::ResetCommunication) => {
                        self.reset_communication();
                        out(cia301::heartbeat(self.node, NmtState::BootUp));
                    }
                    None => {}
                }
            }
            CobKind::SdoRequest(node)
                if node == self.node && self.nmt != NmtState::Stopped && !self.ignore_sdo =>
            {
                self.sdo(f, out);
            }
            CobKind::Sync => self.sync(now, out),
            _ if u32::from(f.id()) == self.rpdo_cob && self.nmt == NmtState::Operational => {
                self.rpdo(f);
            }
            _ => {}
        }
    }

    fn rpdo(&mut self, f: &CanFrame) {
        let d = f.data();
        let mut at = 0;
        let (mut cw, mut target) = (self.controlword, self.target);
        for m in &self.rpdo_map[..usize::from(self.rpdo_count)] {
            let bytes = (m & 0xFF) as usize / 8;
            if at + bytes > d.len() {
                // A PDO shorter than its mapping is not processed.
                return;
            }
            let v = &d[at..at + bytes];
            match m >> 8 {
                0x60_4000 => cw = u16::from_le_bytes([v[0], v[1]]),
                0x60_7A00 | 0x60_C101 => target = i32::from_le_bytes([v[0], v[1], v[2], v[3]]),
                _ => {}
            }
            at += bytes;
        }
        self.pending = Some((cw, target));
    }

    fn apply_controlword(&mut self, cw: u16) {
        let rising_reset = cw & 0x80 != 0 && self.controlword & 0x80 == 0;
        self.controlword = cw;
        use DriveState as S;
        let next = match (self.state, Command::from_controlword(cw)) {
            (S::Fault, Some(Command::FaultReset)) if rising_reset => {
                self.error_code = 0;
                S::SwitchOnDisabled
            }
            (S::Fault | S::FaultReactionActive, _) => self.state,
            (_, Some(Command::FaultReset)) => self.state,
            (S::OperationEnabled, Some(Command::QuickStop)) => {
                self.quick_stops += 1;
                S::QuickStopActive
            }
            (S::QuickStopActive, Some(Command::QuickStop)) => S::QuickStopActive,
            (S::QuickStopActive, Some(Command::EnableOperation)) => S::OperationEnabled,
            (_, Some(Command::QuickStop)) => {
                self.quick_stops += 1;
                S::SwitchOnDisabled
            }
            (_, Some(Command::DisableVoltage)) => S::SwitchOnDisabled,
            (S::QuickStopActive, _) => S::QuickStopActive,
            (S::SwitchOnDisabled, Some(Command::Shutdown)) => S::ReadyToSwitchOn,
            (S::ReadyToSwitchOn | S::SwitchedOn | S::OperationEnabled, Some(Command::Shutdown)) => {
                S::ReadyToSwitchOn
            }
            (S::ReadyToSwitchOn, Some(Command::SwitchOn)) => S::SwitchedOn,
            (S::OperationEnabled, Some(Command::SwitchOn)) => S::SwitchedOn,
            (S::ReadyToSwitchOn | S::SwitchedOn, Some(Command::EnableOperation)) => {
                S::OperationEnabled
            }
            (s, _) => s,
        };
        if next == S::OperationEnabled && self.state != S::OperationEnabled {
            // Enabling holds where the drive is.
            self.target = self.position_counts();
        }
        self.state = next;
    }

    fn sync(&mut self, now: Duration, out: &mut dyn FnMut(CanFrame)) {
        if self.nmt != NmtState::Operational {
            return;
        }
        self.syncs += 1;
        let dt_s = self
            .last_sync
            .map_or(0.0, |t| now.saturating_sub(t).as_secs_f64().min(0.05));
        self.last_sync = Some(now);
        if let Some((cw, target)) = self.pending.take() {
            self.apply_controlword(cw);
            if self.follows() {
                self.target = target;
            } else if self.state == DriveState::OperationEnabled {
                // Ip mode not active: the drive holds where it is.
                self.target = self.position_counts();
            }
        }
        if self.state == DriveState::OperationEnabled {
            let error = f64::from(self.target) - self.position;
            let alpha = if self.time_constant_s > 0.0 {
                (dt_s / self.time_constant_s).min(1.0)
            } else {
                1.0
            };
            let vmax = self.max_velocity_counts_per_s * dt_s;
            self.position += (error * alpha).clamp(-vmax, vmax);
        }
        if self.tpdo_cob & cia301::PDO_INVALID == 0 && self.tpdo_count > 0 {
            let mut data = [0u8; 8];
            let mut at = 0;
            for m in &self.tpdo_map[..usize::from(self.tpdo_count)] {
                let bytes = (m & 0xFF) as usize / 8;
                let v: [u8; 4] = match m >> 8 {
                    0x60_4100 => u32::from(self.statusword()).to_le_bytes(),
                    0x60_6400 => self.position_counts().to_le_bytes(),
                    0x60_6100 => u32::from(self.mode as u8).to_le_bytes(),
                    _ => [0; 4],
                };
                data[at..at + bytes].copy_from_slice(&v[..bytes]);
                at += bytes;
            }
            out(cia301::frame(self.tpdo_cob as u16, &data[..at]));
        }
    }

    fn sdo(&mut self, f: &CanFrame, out: &mut dyn FnMut(CanFrame)) {
        let node = self.node;
        let abort = move |index, subindex, code| {
            cia301::sdo_abort(cob::SDO_TX + u16::from(node), index, subindex, code)
        };
        match cia301::decode_sdo(self.node, f.data()) {
            Ok(Sdo::DownloadRequest {
                index,
                subindex,
                value,
                size,
            }) => {
                let refused = self
                    .refuse
                    .iter()
                    .find(|(i, s, _)| (*i, *s) == (index, subindex))
                    .map(|(_, _, c)| *c);
                let result = match refused {
                    Some(code) => Err(code),
                    None => self.write(index, subindex, value, size),
                };
                out(match result {
                    Ok(()) => {
                        self.sdo_writes += 1;
                        cia301::sdo_download_response(self.node, index, subindex)
                    }
                    Err(code) => abort(index, subindex, code),
                });
            }
            Ok(Sdo::UploadRequest { index, subindex }) => out(match self.read(index, subindex) {
                Ok((value, size)) => {
                    cia301::sdo_upload_response(self.node, index, subindex, value, size)
                }
                Err(code) => abort(index, subindex, code),
            }),
            Ok(_) | Err(_) => {
                let d = f.data();
                let (index, subindex) = if d.len() >= 4 {
                    (u16::from_le_bytes([d[1], d[2]]), d[3])
                } else {
                    (0, 0)
                };
                out(abort(index, subindex, 0x0504_0001));
            }
        }
    }

    /// The size in bytes of an object, or the abort code when there is none.
    fn size_of(index: u16, subindex: u8) -> Result<u8, u32> {
        Ok(match (index, subindex) {
            (object::DEVICE_TYPE, 0) | (object::IDENTITY, 1..=4) => 4,
            (object::SUPPORTED_DRIVE_MODES, 0) => 4,
            (object::CONSUMER_HEARTBEAT, 1) => 4,
            (object::COMMUNICATION_CYCLE_PERIOD | object::SYNCHRONOUS_WINDOW, 0) => 4,
            (object::ABORT_CONNECTION, 0) => 2,
            (object::CONTROLWORD | object::STATUSWORD | object::ERROR_CODE, 0) => 2,
            (object::HEARTBEAT_PRODUCER, 0) => 2,
            (object::MODES_OF_OPERATION | object::MODES_OF_OPERATION_DISPLAY, 0) => 1,
            (object::TARGET_POSITION | object::POSITION_ACTUAL, 0) => 4,
            (object::INTERPOLATION_DATA, 1) => 4,
            (object::INTERPOLATION_PERIOD, 1 | 2) => 1,
            (object::RPDO1_COMM | object::TPDO1_COMM, 1) => 4,
            (object::RPDO1_COMM | object::TPDO1_COMM, 2) => 1,
            (object::RPDO1_MAP | object::TPDO1_MAP, 0) => 1,
            (object::RPDO1_MAP | object::TPDO1_MAP, 1..=8) => 4,
            (
                object::CONTROLWORD
                | object::STATUSWORD
                | object::ERROR_CODE
                | object::HEARTBEAT_PRODUCER
                | object::MODES_OF_OPERATION
                | object::MODES_OF_OPERATION_DISPLAY
                | object::TARGET_POSITION
                | object::POSITION_ACTUAL
                | object::INTERPOLATION_DATA
                | object::INTERPOLATION_PERIOD
                | object::RPDO1_COMM
                | object::TPDO1_COMM
                | object::RPDO1_MAP
                | object::TPDO1_MAP
                | object::DEVICE_TYPE
                | object::IDENTITY
                | object::SUPPORTED_DRIVE_MODES
                | object::CONSUMER_HEARTBEAT
                | object::COMMUNICATION_CYCLE_PERIOD
                | object::SYNCHRONOUS_WINDOW
                | object::ABORT_CONNECTION,
                _,
            ) => return Err(cia301::ABORT_NO_SUBINDEX),
            _ => return Err(cia301::ABORT_NO_OBJECT),
        })
    }

    fn write(&mut self, index: u16, subindex: u8, value: u32, size: u8) -> Result<(), u32> {
        if Self::size_of(index, subindex)? != size {
            return Err(cia301::ABORT_LENGTH);
        }
        let mappable_rx = [0x6040_0010, 0x607A_0020, 0x60C1_0120];
        let mappable_tx = [0x6041_0010, 0x6064_0020, 0x6061_0008];
        match (index, subindex) {
            (object::STATUSWORD | object::POSITION_ACTUAL | object::ERROR_CODE, _)
            | (object::MODES_OF_OPERATION_DISPLAY, _)
            | (object::DEVICE_TYPE | object::IDENTITY | object::SUPPORTED_DRIVE_MODES, _) => {
                return Err(cia301::ABORT_READ_ONLY);
            }
            (object::CONSUMER_HEARTBEAT, 1) => {
                self.consumer = Some(((value >> 16) as u8, value as u16));
                self.consumer_seen = None;
            }
            (object::COMMUNICATION_CYCLE_PERIOD, 0) => self.cycle_period_us = value,
            (object::SYNCHRONOUS_WINDOW, 0) => self.sync_window_us = value,
            (object::ABORT_CONNECTION, 0) => self.abort_connection = value as u16,
            (object::CONTROLWORD, 0) => self.apply_controlword(value as u16),
            (object::MODES_OF_OPERATION, 0) => match value as u8 as i8 {
                m @ (7 | 8) if self.supported_modes & (1 << (m - 1)) != 0 => self.mode = m,
                _ => return Err(cia301::ABORT_INVALID_VALUE),
            },
            (object::TARGET_POSITION, 0) | (object::INTERPOLATION_DATA, 1) => {
                self.target = value as i32;
            }
            (object::INTERPOLATION_PERIOD, 1) => self.interpolation.0 = value as u8,
            (object::INTERPOLATION_PERIOD, 2) => self.interpolation.1 = value as u8,
            (object::HEARTBEAT_PRODUCER, 0) => self.heartbeat_ms = value as u16,
            (object::RPDO1_COMM, 1) => self.rpdo_cob = value,
            (object::TPDO1_COMM, 1) => self.tpdo_cob = value,
            (object::RPDO1_COMM, 2) => self.rpdo_type = value as u8,
            (object::TPDO1_COMM, 2) => self.tpdo_type = value as u8,
            (object::RPDO1_MAP | object::TPDO1_MAP, sub) => {
                let rx = index == object::RPDO1_MAP;
                let (cob_id, count, map) = if rx {
                    (self.rpdo_cob, &mut self.rpdo_count, &mut self.rpdo_map)
                } else {
                    (self.tpdo_cob, &mut self.tpdo_count, &mut self.tpdo_map)
                };
                // CiA 301: a mapping changes only while the PDO is invalid, and its entries
                // only while subindex 0 is 0.
                if cob_id & cia301::PDO_INVALID == 0 {
                    return Err(cia301::ABORT_DEVICE_STATE);
                }
                if sub == 0 {
                    let bits: u32 = map[..usize::from((value as u8).min(8))]
                        .iter()
                        .map(|m| m & 0xFF)
                        .sum();
                    if value > 8 || bits > 64 {
                        return Err(0x0604_0042);
                    }
                    *count = value as u8;
                } else {
                    if *count != 0 {
                        return Err(cia301::ABORT_DEVICE_STATE);
                    }
                    let ok = if rx {
                        mappable_rx.contains(&value)
                    } else {
                        mappable_tx.contains(&value)
                    };
                    if !ok {
                        return Err(0x0604_0041);
                    }
                    map[usize::from(sub - 1)] = value;
                }
            }
            _ => return Err(cia301::ABORT_NO_SUBINDEX),
        }
        Ok(())
    }

    fn read(&self, index: u16, subindex: u8) -> Result<(u32, u8), u32> {
        let size = Self::size_of(index, subindex)?;
        let value = match (index, subindex) {
            (object::DEVICE_TYPE, 0) => 0x0002_0192,
            (object::IDENTITY, s @ 1..=4) => self.identity[usize::from(s - 1)],
            (object::SUPPORTED_DRIVE_MODES, 0) => self.supported_modes,
            (object::CONSUMER_HEARTBEAT, 1) => self
                .consumer
                .map_or(0, |(n, ms)| cia301::consumer_heartbeat_entry(n, ms)),
            (object::COMMUNICATION_CYCLE_PERIOD, 0) => self.cycle_period_us,
            (object::SYNCHRONOUS_WINDOW, 0) => self.sync_window_us,
            (object::ABORT_CONNECTION, 0) => u32::from(self.abort_connection),
            (object::CONTROLWORD, 0) => u32::from(self.controlword),
            (object::STATUSWORD, 0) => u32::from(self.statusword()),
            (object::ERROR_CODE, 0) => u32::from(self.error_code),
            (object::HEARTBEAT_PRODUCER, 0) => u32::from(self.heartbeat_ms),
            (object::MODES_OF_OPERATION | object::MODES_OF_OPERATION_DISPLAY, 0) => {
                u32::from(self.mode as u8)
            }
            (object::TARGET_POSITION, 0) | (object::INTERPOLATION_DATA, 1) => self.target as u32,
            (object::POSITION_ACTUAL, 0) => self.position_counts() as u32,
            (object::INTERPOLATION_PERIOD, 1) => u32::from(self.interpolation.0),
            (object::INTERPOLATION_PERIOD, 2) => u32::from(self.interpolation.1),
            (object::RPDO1_COMM, 1) => self.rpdo_cob,
            (object::TPDO1_COMM, 1) => self.tpdo_cob,
            (object::RPDO1_COMM, 2) => u32::from(self.rpdo_type),
            (object::TPDO1_COMM, 2) => u32::from(self.tpdo_type),
            (object::RPDO1_MAP, 0) => u32::from(self.rpdo_count),
            (object::TPDO1_MAP, 0) => u32::from(self.tpdo_count),
            (object::RPDO1_MAP, s) => self.rpdo_map[usize::from(s - 1)],
            (object::TPDO1_MAP, s) => self.tpdo_map[usize::from(s - 1)],
            _ => return Err(cia301::ABORT_NO_SUBINDEX),
        };
        Ok((value, size))
    }
}

impl Device for EmulatedDrive {
    fn node(&self) -> u8 {
        self.node
    }
    fn handle(&mut self, f: &CanFrame, now: Duration, out: &mut dyn FnMut(CanFrame)) {
        self.receive(f, now, out);
    }
    fn tick(&mut self, now: Duration, out: &mut dyn FnMut(CanFrame)) {
        self.step_time(now, out);
    }
    fn inject_fault(&mut self, code: u16, _now: Duration, out: &mut dyn FnMut(CanFrame)) {
        self.fault(code, out);
    }
    fn position(&self) -> i32 {
        self.position_counts()
    }
    fn power_state(&self) -> DriveState {
        self.state
    }
}

type Queue = Arc<Mutex<VecDeque<CanFrame>>>;

/// One end of an in-memory CAN bus: what one end sends, the other receives.
#[derive(Debug, Clone)]
pub struct MemoryTransport {
    tx: Queue,
    rx: Queue,
    failed: Arc<std::sync::atomic::AtomicBool>,
}

/// A connected pair of in-memory transports (master end, drives end). Each queue holds
/// 4096 frames before it grows.
pub fn memory_pair() -> (MemoryTransport, MemoryTransport) {
    let queue = || -> Queue { Arc::new(Mutex::new(VecDeque::with_capacity(4096))) };
    let a = queue();
    let b = queue();
    (
        MemoryTransport {
            tx: a.clone(),
            rx: b.clone(),
            failed: Arc::default(),
        },
        MemoryTransport {
            tx: b,
            rx: a,
            failed: Arc::default(),
        },
    )
}

impl MemoryTransport {
    /// Puts a frame into this end's receive queue as if the bus had carried it (for
    /// frames no emulated device would send).
    pub fn inject_received(&self, f: CanFrame) {
        self.rx
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .push_back(f);
    }
}

impl MemoryTransport {
    /// From now on this end fails every call with an I/O error (an adapter unplugged).
    pub fn unplug(&self) {
        self.failed
            .store(true, std::sync::atomic::Ordering::Relaxed);
    }

    fn check(&self) -> Result<(), Error> {
        if self.failed.load(std::sync::atomic::Ordering::Relaxed) {
            return Err(Error::Io {
                kind: std::io::ErrorKind::BrokenPipe,
            });
        }
        Ok(())
    }
}

impl CanTransport for MemoryTransport {
    fn send(&mut self, frame: &CanFrame) -> Result<(), Error> {
        self.check()?;
        self.tx
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .push_back(*frame);
        Ok(())
    }

    fn try_recv(&mut self) -> Result<Option<CanFrame>, Error> {
        self.check()?;
        Ok(self
            .rx
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .pop_front())
    }
}

/// Drives on one bus: every frame from the transport goes to every drive; what they send
/// goes back.
#[derive(Debug)]
pub struct EmulatedBus<T, D = EmulatedDrive> {
    /// The drives.
    pub drives: Vec<D>,
    /// The drives' end of the bus.
    pub transport: T,
    /// Every frame seen from the master, oldest first (kept only when `record` is set).
    pub seen: Vec<CanFrame>,
    /// Keep the frames in `seen`.
    pub record: bool,
    /// Errors from the transport (malformed frames, …).
    pub errors: Vec<Error>,
    /// The time of the last step.
    pub now: Duration,
}

impl<T: CanTransport, D: Device> EmulatedBus<T, D> {
    /// A bus with these drives.
    pub fn new(transport: T, drives: Vec<D>) -> Self {
        Self {
            drives,
            transport,
            seen: Vec::new(),
            record: false,
            errors: Vec::new(),
            now: Duration::ZERO,
        }
    }

    /// The drive with this node id.
    pub fn drive(&mut self, node: u8) -> Option<&mut D> {
        self.drives.iter_mut().find(|d| d.node() == node)
    }

    /// Delivers what has come and sends the answers; heartbeats.
    pub fn step(&mut self, now: Duration) {
        self.now = now;
        let mut out = Vec::new();
        loop {
            match self.transport.try_recv() {
                Ok(Some(f)) => {
                    if self.record {
                        self.seen.push(f);
                    }
                    for d in &mut self.drives {
                        d.handle(&f, now, &mut |r| out.push(r));
                    }
                }
                Ok(None) => break,
                Err(e) => {
                    let io = matches!(e, Error::Io { .. });
                    self.errors.push(e);
                    if io {
                        break;
                    }
                }
            }
        }
        for d in &mut self.drives {
            d.tick(now, &mut |r| out.push(r));
        }
        for f in out {
            if let Err(e) = self.transport.send(&f) {
                self.errors.push(e);
            }
        }
    }

    /// Faults a drive now (EMCY with `code`).
    pub fn inject_fault(&mut self, node: u8, code: u16) {
        let mut out = Vec::new();
        let now = self.now;
        if let Some(d) = self.drive(node) {
            d.inject_fault(code, now, &mut |f| out.push(f));
        }
        for f in out {
            if let Err(e) = self.transport.send(&f) {
                self.errors.push(e);
            }
        }
    }
}
