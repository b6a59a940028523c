//! The SDO transfers of a node's start-up as data: the identification's uploads, then the
//! configuration's downloads (the PDO mapping, heartbeats, periods, the watchdog) as a
//! table, then the read-back of the mode.

use super::MasterConfig;
use crate::CanFrame;
use crate::cia301::{self, cob};
use crate::cia402::{self, ModeOfOperation, object};

/// Where an uploaded value goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Slot {
    DeviceType,
    Vendor,
    Product,
    Revision,
    Serial,
    SupportedModes,
    ModeDisplay,
}

/// What an SDO transfer of the start-up does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Op {
    /// An upload, its value kept.
    Read(Slot),
    /// A download of `size` bytes.
    Write { value: u32, size: u8 },
}

/// One SDO transfer of a node's start-up.
#[derive(Debug, Clone, Copy)]
pub(super) struct Step {
    pub(super) index: u16,
    pub(super) subindex: u8,
    pub(super) op: Op,
    /// An abort (or timeout) is reported and start-up goes on.
    pub(super) optional: bool,
}

impl Step {
    /// The request that starts this transfer on `node`.
    pub(super) fn request(&self, node: u8) -> CanFrame {
        match self.op {
            Op::Read(_) => cia301::sdo_upload(node, self.index, self.subindex),
            Op::Write { value, size } => {
                cia301::sdo_download(node, self.index, self.subindex, value, size)
            }
        }
    }
}

/// SDO uploads of the identification, before any download.
pub(super) const IDENTIFY_STEPS: usize = 6;

/// The identification, by SDO upload: object, subindex, where the value goes, and whether a
/// refusal is only reported (when probing, every one is).
const IDENTIFY: [(u16, u8, Slot, bool); IDENTIFY_STEPS] = [
    (object::DEVICE_TYPE, 0, Slot::DeviceType, false),
    (object::IDENTITY, 1, Slot::Vendor, false),
    (object::IDENTITY, 2, Slot::Product, true),
    (object::IDENTITY, 3, Slot::Revision, true),
    (object::IDENTITY, 4, Slot::Serial, true),
    (object::SUPPORTED_DRIVE_MODES, 0, Slot::SupportedModes, true),
];

/// Where the value of a start-up write comes from (see [`Value::of`]).
#[derive(Debug, Clone, Copy)]
enum Value {
    /// This number.
    Fixed(u32),
    /// The PDO mapping entry of (index, subindex, bits).
    Mapping(u16, u8, u8),
    /// The mapping entry of the mode's position set-point object, 32 bits.
    SetpointMapping,
    /// The mode of operation.
    Mode,
    /// The node's RPDO1 COB-ID, marked not valid (while the PDO is mapped) or valid.
    RpdoCobId { invalid: bool },
    /// The node's TPDO1 COB-ID with no RTR, marked not valid or valid.
    TpdoCobId { invalid: bool },
    /// The drives' heartbeat producer time, ms.
    HeartbeatMs,
    /// The control period as the interpolation period's value (0x60C2:1) ...
    InterpolationTime,
    /// ... and index (0x60C2:2); neither is written where the period has no such form.
    InterpolationTimeIndex,
    /// The control period, µs.
    PeriodUs,
    /// The consumer heartbeat entry on the master's heartbeat; not written without a
    /// watchdog.
    MasterWatchdog,
}

impl Value {
    /// The value for node `id`, or `None` when the write is left out.
    fn of(self, config: &MasterConfig, id: u8) -> Option<u32> {
        let id32 = u32::from(id);
        let rpdo_cob = u32::from(cob::RPDO[0]) + id32;
        let tpdo_cob = (u32::from(cob::TPDO[0]) + id32) | cia301::PDO_NO_RTR;
        let invalid_if = |invalid: bool| if invalid { cia301::PDO_INVALID } else { 0 };
        let period_us = config.period.as_micros() as u32;
        Some(match self {
            Self::Fixed(value) => value,
            Self::Mapping(index, subindex, bits) => cia301::mapping_entry(index, subindex, bits),
            Self::SetpointMapping => {
                let (index, subindex) = config.mode.setpoint_object();
                cia301::mapping_entry(index, subindex, 32)
            }
            Self::Mode => u32::from(config.mode.value() as u8),
            Self::RpdoCobId { invalid } => invalid_if(invalid) | rpdo_cob,
            Self::TpdoCobId { invalid } => invalid_if(invalid) | tpdo_cob,
            Self::HeartbeatMs => u32::from(config.heartbeat_ms),
            Self::InterpolationTime => u32::from(cia402::interpolation_period(period_us)?.0),
            Self::InterpolationTimeIndex => {
                u32::from(cia402::interpolation_period(period_us)?.1 as u8)
            }
            Self::PeriodUs => period_us,
            Self::MasterWatchdog => {
                if config.watchdog_ms == 0 {
                    return None;
                }
                cia301::consumer_heartbeat_entry(config.master_node, config.watchdog_ms)
            }
        })
    }
}

/// When a refused (or unanswered) write fails the start-up.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Need {
    /// Always.
    Required,
    /// Never: it is reported and the start-up goes on.
    Optional,
    /// In interpolated position mode, which interpolates over the period.
    RequiredInIp,
}

/// The SDO downloads of a node's start-up, in order: object, subindex, size in bytes,
/// value, need.
// One row a write, as the table it is (rustfmt would spread the longer rows over lines).
#[rustfmt::skip]
const CONFIGURE: [(u16, u8, u8, Value, Need); 22] = {
    use Need::{Optional, Required, RequiredInIp};
    use Value::*;
    [
        (object::MODES_OF_OPERATION, 0, 1, Mode, Required),
        // RPDO1 = controlword + set-point, mapped while not valid; transmission type 1:
        // acted on at every SYNC.
        (object::RPDO1_COMM, 1, 4, RpdoCobId { invalid: true }, Required),
        (object::RPDO1_MAP, 0, 1, Fixed(0), Required),
        (object::RPDO1_MAP, 1, 4, Mapping(object::CONTROLWORD, 0, 16), Required),
        (object::RPDO1_MAP, 2, 4, SetpointMapping, Required),
        (object::RPDO1_MAP, 0, 1, Fixed(2), Required),
        (object::RPDO1_COMM, 2, 1, Fixed(1), Required),
        (object::RPDO1_COMM, 1, 4, RpdoCobId { invalid: false }, Required),
        // TPDO1 = statusword + position actual value, likewise; transmission type 1: sent
        // at every SYNC.
        (object::TPDO1_COMM, 1, 4, TpdoCobId { invalid: true }, Required),
        (object::TPDO1_MAP, 0, 1, Fixed(0), Required),
        (object::TPDO1_MAP, 1, 4, Mapping(object::STATUSWORD, 0, 16), Required),
        (object::TPDO1_MAP, 2, 4, Mapping(object::POSITION_ACTUAL, 0, 32), Required),
        (object::TPDO1_MAP, 0, 1, Fixed(2), Required),
        (object::TPDO1_COMM, 2, 1, Fixed(1), Required),
        (object::TPDO1_COMM, 1, 4, TpdoCobId { invalid: false }, Required),
        (object::HEARTBEAT_PRODUCER, 0, 2, HeartbeatMs, Optional),
        (object::INTERPOLATION_PERIOD, 1, 1, InterpolationTime, RequiredInIp),
        (object::INTERPOLATION_PERIOD, 2, 1, InterpolationTimeIndex, RequiredInIp),
        (object::COMMUNICATION_CYCLE_PERIOD, 0, 4, PeriodUs, Optional),
        (object::SYNCHRONOUS_WINDOW, 0, 4, Fixed(0), Optional),
        (object::ABORT_CONNECTION, 0, 2, Fixed(ABORT_QUICK_STOP), Optional),
        (object::CONSUMER_HEARTBEAT, 1, 4, MasterWatchdog, Required),
    ]
};

/// The abort connection option code "quick stop" (0x6007), as written.
const ABORT_QUICK_STOP: u32 = cia402::ABORT_CONNECTION_QUICK_STOP as u16 as u32;

/// The SDO transfers of a node's start-up, in order: the identification, then (unless only
/// probing) the configuration and the mode check.
pub(super) fn steps_for(config: &MasterConfig, id: u8, probe: bool) -> Vec<Step> {
    let mut steps: Vec<Step> = IDENTIFY
        .iter()
        .map(|&(index, subindex, slot, optional)| Step {
            index,
            subindex,
            op: Op::Read(slot),
            optional: optional || probe,
        })
        .collect();
    if probe {
        return steps;
    }
    let ip_mode = config.mode == ModeOfOperation::InterpolatedPosition;
    steps.extend(
        CONFIGURE
            .iter()
            .filter_map(|&(index, subindex, size, value, need)| {
                Some(Step {
                    index,
                    subindex,
                    op: Op::Write {
                        value: value.of(config, id)?,
                        size,
                    },
                    optional: match need {
                        Need::Required => false,
                        Need::Optional => true,
                        Need::RequiredInIp => !ip_mode,
                    },
                })
            }),
    );
    steps.push(Step {
        index: object::MODES_OF_OPERATION_DISPLAY,
        subindex: 0,
        op: Op::Read(Slot::ModeDisplay),
        optional: false,
    });
    steps
}
