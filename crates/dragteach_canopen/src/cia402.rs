//! CiA 402 (drives and motion control): controlword commands, statusword states, modes of
//! operation, the objects a position drive is driven by, and the SCHUNK position unit.

/// Objects of the CiA 402 profile (and CiA 301) that the master uses.
pub mod object {
    /// Controlword (UNSIGNED16).
    pub const CONTROLWORD: u16 = 0x6040;
    /// Statusword (UNSIGNED16).
    pub const STATUSWORD: u16 = 0x6041;
    /// Modes of operation (INTEGER8).
    pub const MODES_OF_OPERATION: u16 = 0x6060;
    /// Modes of operation display (INTEGER8).
    pub const MODES_OF_OPERATION_DISPLAY: u16 = 0x6061;
    /// Position actual value (INTEGER32).
    pub const POSITION_ACTUAL: u16 = 0x6064;
    /// Target position (INTEGER32), cyclic synchronous position mode.
    pub const TARGET_POSITION: u16 = 0x607A;
    /// Interpolation data record, subindex 1: the position set-point (INTEGER32).
    pub const INTERPOLATION_DATA: u16 = 0x60C1;
    /// Interpolation time period: 1 = value (UNSIGNED8), 2 = index (INTEGER8, power of ten, s).
    pub const INTERPOLATION_PERIOD: u16 = 0x60C2;
    /// Error code (UNSIGNED16), the last fault.
    pub const ERROR_CODE: u16 = 0x603F;
    /// Producer heartbeat time, ms (UNSIGNED16).
    pub const HEARTBEAT_PRODUCER: u16 = 0x1017;
    /// RPDO1 communication parameter.
    pub const RPDO1_COMM: u16 = 0x1400;
    /// RPDO1 mapping.
    pub const RPDO1_MAP: u16 = 0x1600;
    /// TPDO1 communication parameter.
    pub const TPDO1_COMM: u16 = 0x1800;
    /// TPDO1 mapping.
    pub const TPDO1_MAP: u16 = 0x1A00;
}

/// Controlword commands (CiA 402 table "device control commands").
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Command {
    /// 0x0006: → ready to switch on.
    Shutdown,
    /// 0x0007: → switched on (also "disable operation").
    SwitchOn,
    /// 0x000F: → operation enabled.
    EnableOperation,
    /// 0x0000: → switch on disabled.
    DisableVoltage,
    /// 0x0002: → quick stop active (from operation enabled).
    QuickStop,
    /// 0x0080: fault → switch on disabled (on the rising edge of bit 7).
    FaultReset,
}

impl Command {
    /// The controlword.
    pub fn controlword(self) -> u16 {
        match self {
            Self::Shutdown => 0x0006,
            Self::SwitchOn => 0x0007,
            Self::EnableOperation => 0x000F,
            Self::DisableVoltage => 0x0000,
            Self::QuickStop => 0x0002,
            Self::FaultReset => 0x0080,
        }
    }

    /// Decodes a controlword as a drive does (bits 0-3 and 7). Fault reset is bit 7 set;
    /// the caller detects its rising edge.
    pub fn from_controlword(cw: u16) -> Option<Self> {
        if cw & 0x0080 != 0 {
            return Some(Self::FaultReset);
        }
        if cw & 0x0002 == 0 {
            return Some(Self::DisableVoltage);
        }
        if cw & 0x0006 == 0x0002 {
            return Some(Self::QuickStop);
        }
        match cw & 0x000F {
            0x0006 | 0x000E => Some(Self::Shutdown),
            0x0007 => Some(Self::SwitchOn),
            0x000F => Some(Self::EnableOperation),
            _ => None,
        }
    }
}

/// The states of the CiA 402 power state machine.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DriveState {
    /// Not ready to switch on (initialising).
    NotReadyToSwitchOn,
    /// Switch on disabled.
    SwitchOnDisabled,
    /// Ready to switch on.
    ReadyToSwitchOn,
    /// Switched on (power stage on, no motion).
    SwitchedOn,
    /// Operation enabled: set-points are followed.
    OperationEnabled,
    /// Quick stop active.
    QuickStopActive,
    /// Fault reaction active.
    FaultReactionActive,
    /// Fault.
    Fault,
    /// A statusword that matches no state.
    Unknown,
}

/// Statusword bit 3: fault.
pub const SW_FAULT: u16 = 0x0008;
/// Statusword bit 4: voltage enabled.
pub const SW_VOLTAGE_ENABLED: u16 = 0x0010;
/// Statusword bit 7: warning.
pub const SW_WARNING: u16 = 0x0080;
/// Statusword bit 9: remote (controlled over the bus).
pub const SW_REMOTE: u16 = 0x0200;
/// Statusword bit 10: target reached.
pub const SW_TARGET_REACHED: u16 = 0x0400;
/// Statusword bit 12 in CSP: drive follows the command value.
pub const SW_FOLLOWING: u16 = 0x1000;
/// Statusword bit 13 in CSP: following error.
pub const SW_FOLLOWING_ERROR: u16 = 0x2000;

impl DriveState {
    /// Decodes a statusword (bits 0-3, 5, 6).
    ///
    /// # Examples
    /// ```
    /// use dragteach_canopen::cia402::DriveState;
    /// assert_eq!(DriveState::from_statusword(0x0237), DriveState::OperationEnabled);
    /// assert_eq!(DriveState::from_statusword(0x0218), DriveState::Fault);
    /// ```
    pub fn from_statusword(sw: u16) -> Self {
        match sw & 0x004F {
            0x0000 => return Self::NotReadyToSwitchOn,
            0x0040 => return Self::SwitchOnDisabled,
            0x000F => return Self::FaultReactionActive,
            0x0008 => return Self::Fault,
            _ => {}
        }
        match sw & 0x006F {
            0x0021 => Self::ReadyToSwitchOn,
            0x0023 => Self::SwitchedOn,
            0x0027 => Self::OperationEnabled,
            0x0007 => Self::QuickStopActive,
            _ => Self::Unknown,
        }
    }

    /// The state bits of the statusword (bits 0-3, 5, 6; bit 5 "quick stop" is 1 where
    /// the state allows).
    pub fn statusword_bits(self) -> u16 {
        match self {
            Self::NotReadyToSwitchOn | Self::Unknown => 0x0000,
            Self::SwitchOnDisabled => 0x0040,
            Self::ReadyToSwitchOn => 0x0021,
            Self::SwitchedOn => 0x0023,
            Self::OperationEnabled => 0x0027,
            Self::QuickStopActive => 0x0007,
            Self::FaultReactionActive => 0x000F,
            Self::Fault => 0x0008,
        }
    }

    /// Fault or fault reaction active.
    pub fn is_fault(self) -> bool {
        matches!(self, Self::Fault | Self::FaultReactionActive)
    }

    /// The command that takes this state one step towards `operation enabled`; `None` when
    /// there.
    pub fn next_towards_enabled(self) -> Option<Command> {
        match self {
            Self::OperationEnabled => None,
            Self::Fault => Some(Command::FaultReset),
            Self::FaultReactionActive | Self::NotReadyToSwitchOn | Self::Unknown => {
                Some(Command::DisableVoltage)
            }
            Self::SwitchOnDisabled => Some(Command::Shutdown),
            Self::ReadyToSwitchOn => Some(Command::SwitchOn),
            Self::SwitchedOn => Some(Command::EnableOperation),
            Self::QuickStopActive => Some(Command::DisableVoltage),
        }
    }
}

/// Modes of operation (0x6060).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModeOfOperation {
    /// 7: interpolated position mode (set-point in 0x60C1:01).
    InterpolatedPosition,
    /// 8: cyclic synchronous position mode (set-point in 0x607A).
    CyclicSynchronousPosition,
}

impl ModeOfOperation {
    /// The value of 0x6060.
    pub fn value(self) -> i8 {
        match self {
            Self::InterpolatedPosition => 7,
            Self::CyclicSynchronousPosition => 8,
        }
    }

    /// From the value of 0x6060/0x6061.
    pub fn from_value(v: i8) -> Option<Self> {
        match v {
            7 => Some(Self::InterpolatedPosition),
            8 => Some(Self::CyclicSynchronousPosition),
            _ => None,
        }
    }

    /// The object the position set-point is mapped from: (index, subindex).
    pub fn setpoint_object(self) -> (u16, u8) {
        match self {
            Self::InterpolatedPosition => (object::INTERPOLATION_DATA, 1),
            Self::CyclicSynchronousPosition => (object::TARGET_POSITION, 0),
        }
    }
}

/// SCHUNK modules count position in 0.001°.
pub const SCHUNK_DEG_PER_COUNT: f64 = 0.001;

/// Radians to SCHUNK counts, rounded; saturates at the i32 range.
///
/// # Examples
/// ```
/// use dragteach_canopen::cia402::{counts_from_rad, rad_from_counts};
/// assert_eq!(counts_from_rad(std::f64::consts::FRAC_PI_2), 90_000);
/// assert!((rad_from_counts(-45_000) + std::f64::consts::FRAC_PI_4).abs() < 1e-12);
/// ```
pub fn counts_from_rad(rad: f64) -> i32 {
    let counts = (rad.to_degrees() / SCHUNK_DEG_PER_COUNT).round();
    // `as` saturates; NaN becomes 0 (callers refuse non-finite targets first).
    counts as i32
}

/// SCHUNK counts to radians.
pub fn rad_from_counts(counts: i32) -> f64 {
    (f64::from(counts) * SCHUNK_DEG_PER_COUNT).to_radians()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn controlwords_from_the_profile() {
        assert_eq!(Command::Shutdown.controlword(), 0x0006);
        assert_eq!(Command::SwitchOn.controlword(), 0x0007);
        assert_eq!(Command::EnableOperation.controlword(), 0x000F);
        assert_eq!(Command::DisableVoltage.controlword(), 0x0000);
        assert_eq!(Command::QuickStop.controlword(), 0x0002);
        assert_eq!(Command::FaultReset.controlword(), 0x0080);
        for c in [
            Command::Shutdown,
            Command::SwitchOn,
            Command::EnableOperation,
            Command::DisableVoltage,
            Command::QuickStop,
            Command::FaultReset,
        ] {
            assert_eq!(Command::from_controlword(c.controlword()), Some(c));
        }
        // Bits beyond 0-3 and 7 (halt, mode-specific) do not change the command.
        assert_eq!(
            Command::from_controlword(0x010F),
            Some(Command::EnableOperation)
        );
    }

    #[test]
    fn statuswords_decode_to_states() {
        // Values as drives report them, with voltage-enabled (0x10) and remote (0x200) bits.
        let cases = [
            (0x0000, DriveState::NotReadyToSwitchOn),
            (0x0250, DriveState::SwitchOnDisabled),
            (0x0231, DriveState::ReadyToSwitchOn),
            (0x0233, DriveState::SwitchedOn),
            (0x0237, DriveState::OperationEnabled),
            (0x1637, DriveState::OperationEnabled),
            (0x0217, DriveState::QuickStopActive),
            (0x021F, DriveState::FaultReactionActive),
            (0x0218, DriveState::Fault),
            (0x0238, DriveState::Fault),
            (0x0025, DriveState::Unknown),
        ];
        for (sw, state) in cases {
            assert_eq!(DriveState::from_statusword(sw), state, "{sw:#06x}");
        }
        for s in [
            DriveState::SwitchOnDisabled,
            DriveState::ReadyToSwitchOn,
            DriveState::SwitchedOn,
            DriveState::OperationEnabled,
            DriveState::QuickStopActive,
            DriveState::Fault,
        ] {
            assert_eq!(DriveState::from_statusword(s.statusword_bits()), s);
        }
    }

    #[test]
    fn the_walk_to_operation_enabled() {
        let mut s = DriveState::Fault;
        let mut commands = Vec::new();
        while let Some(c) = s.next_towards_enabled() {
            commands.push(c);
            s = match c {
                Command::FaultReset | Command::DisableVoltage => DriveState::SwitchOnDisabled,
                Command::Shutdown => DriveState::ReadyToSwitchOn,
                Command::SwitchOn => DriveState::SwitchedOn,
                Command::EnableOperation => DriveState::OperationEnabled,
                Command::QuickStop => DriveState::QuickStopActive,
            };
        }
        assert_eq!(
            commands,
            [
                Command::FaultReset,
                Command::Shutdown,
                Command::SwitchOn,
                Command::EnableOperation
            ]
        );
    }

    #[test]
    fn modes_and_units() {
        assert_eq!(ModeOfOperation::CyclicSynchronousPosition.value(), 8);
        assert_eq!(ModeOfOperation::InterpolatedPosition.value(), 7);
        assert_eq!(
            ModeOfOperation::InterpolatedPosition.setpoint_object(),
            (0x60C1, 1)
        );
        assert_eq!(
            ModeOfOperation::CyclicSynchronousPosition.setpoint_object(),
            (0x607A, 0)
        );
        assert_eq!(ModeOfOperation::from_value(6), None);
        // 1 count = 0.001°, so 1° = 1000 counts and 180° = 180 000 counts.
        assert_eq!(counts_from_rad(1f64.to_radians()), 1000);
        assert_eq!(counts_from_rad(std::f64::consts::PI), 180_000);
        assert_eq!(counts_from_rad(-std::f64::consts::PI), -180_000);
        assert!((rad_from_counts(180_000) - std::f64::consts::PI).abs() < 1e-12);
    }
}
