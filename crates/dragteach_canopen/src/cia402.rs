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
    /// Abort connection option code (INTEGER16): what the drive does when the connection to
    /// the master is lost (heartbeat consumer timeout, NMT state left, bus off).
    pub const ABORT_CONNECTION: u16 = 0x6007;
    /// Quick stop option code (INTEGER16).
    pub const QUICK_STOP_OPTION: u16 = 0x605A;
    /// Supported drive modes (UNSIGNED32), one bit a mode.
    pub const SUPPORTED_DRIVE_MODES: u16 = 0x6502;
    /// Device type (UNSIGNED32): profile number in the low 16 bits.
    pub const DEVICE_TYPE: u16 = 0x1000;
    /// Error register (UNSIGNED8).
    pub const ERROR_REGISTER: u16 = 0x1001;
    /// Communication cycle period, µs (UNSIGNED32): the expected SYNC interval.
    pub const COMMUNICATION_CYCLE_PERIOD: u16 = 0x1006;
    /// Synchronous window length, µs (UNSIGNED32); 0: no window.
    pub const SYNCHRONOUS_WINDOW: u16 = 0x1007;
    /// Consumer heartbeat time (UNSIGNED32 entries: node id << 16 | time in ms).
    pub const CONSUMER_HEARTBEAT: u16 = 0x1016;
    /// Identity: 1 vendor id, 2 product code, 3 revision number, 4 serial number (UNSIGNED32).
    pub const IDENTITY: u16 = 0x1018;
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
/// Statusword bit 12 in interpolated position mode: ip mode active (the drive interpolates
/// the set-points).
pub const SW_IP_MODE_ACTIVE: u16 = 0x1000;
/// Controlword bit 4 in interpolated position mode: enable ip mode. Without it a drive in
/// operation enabled holds its position and ignores the set-points.
pub const CW_ENABLE_IP_MODE: u16 = 0x0010;
/// The profile number of CiA 402 drives in the low 16 bits of the device type (0x1000).
pub const DEVICE_PROFILE_402: u16 = 402;
/// The abort connection option code (0x6007) for "quick stop".
pub const ABORT_CONNECTION_QUICK_STOP: i16 = 3;

/// The modes of operation of the supported drive modes bits (0x6502), bit 0 first.
pub const DRIVE_MODE_BITS: [(u32, &str); 10] = [
    (0, "pp"),
    (1, "vl"),
    (2, "pv"),
    (3, "tq"),
    (5, "hm"),
    (6, "ip"),
    (7, "csp"),
    (8, "csv"),
    (9, "cst"),
    (10, "cstca"),
];

/// Writes the short names of the modes in a 0x6502 value (`pp,pv,hm,ip,csp`).
pub fn write_drive_modes(bits: u32, out: &mut impl std::fmt::Write) -> std::fmt::Result {
    let mut first = true;
    for (bit, name) in DRIVE_MODE_BITS {
        if bits & (1 << bit) != 0 {
            if !first {
                out.write_char(',')?;
            }
            out.write_str(name)?;
            first = false;
        }
    }
    if first {
        out.write_str("none")?;
    }
    Ok(())
}

/// The interpolation time period (0x60C2) for a period in µs: `(value, index)` with
/// period = value · 10^index s, the value 1-255; the coarsest exact one (ms, then 0.1 ms, …).
///
/// # Examples
/// ```
/// use dragteach_canopen::cia402::interpolation_period;
/// assert_eq!(interpolation_period(2_000), Some((2, -3)));
/// assert_eq!(interpolation_period(2_500), Some((25, -4)));
/// assert_eq!(interpolation_period(1_234_567), None);
/// ```
pub fn interpolation_period(period_us: u32) -> Option<(u8, i8)> {
    // 10^-3 s = 1000 µs, 10^-4 = 100, 10^-5 = 10, 10^-6 = 1.
    for (index, unit_us) in [(-3i8, 1_000u32), (-4, 100), (-5, 10), (-6, 1)] {
        if period_us.is_multiple_of(unit_us) {
            let value = period_us / unit_us;
            if (1..=255).contains(&value) {
                return Some((value as u8, index));
            }
            if value > 255 {
                return None;
            }
        }
    }
    None
}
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

    /// Its bit in the supported drive modes (0x6502).
    pub fn supported_bit(self) -> u32 {
        match self {
            Self::InterpolatedPosition => 1 << 6,
            Self::CyclicSynchronousPosition => 1 << 7,
        }
    }

    /// The controlword that keeps a drive in operation enabled following set-points:
    /// 0x000F, and in interpolated position mode 0x001F (bit 4, enable ip mode).
    pub fn enabled_controlword(self) -> u16 {
        match self {
            Self::InterpolatedPosition => {
                Command::EnableOperation.controlword() | CW_ENABLE_IP_MODE
            }
            Self::CyclicSynchronousPosition => Command::EnableOperation.controlword(),
        }
    }

    /// The drive reports that it follows the set-points: in interpolated position mode,
    /// statusword bit 12 (ip mode active); in cyclic synchronous position mode the state
    /// alone (bit 12 there is optional on many drives).
    pub fn following(self, statusword: u16) -> bool {
        DriveState::from_statusword(statusword) == DriveState::OperationEnabled
            && match self {
                Self::InterpolatedPosition => statusword & SW_IP_MODE_ACTIVE != 0,
                Self::CyclicSynchronousPosition => true,
            }
    }

    /// The short name (`ip`, `csp`).
    pub fn name(self) -> &'static str {
        match self {
            Self::InterpolatedPosition => "ip",
            Self::CyclicSynchronousPosition => "csp",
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

/// Bytes of the master's PDO1 in each direction (RPDO1: controlword and set-point; TPDO1:
/// statusword and position actual value).
pub const PDO1_LEN: usize = 6;

/// TPDO1 as the master maps it at start-up: statusword (0x6041) and position actual value
/// (0x6064), little endian.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StatusPdo {
    /// The statusword.
    pub statusword: u16,
    /// The position actual value, counts.
    pub position_counts: i32,
}

impl StatusPdo {
    /// Decodes a TPDO1's data; `None` unless it is [`PDO1_LEN`] bytes long.
    ///
    /// # Examples
    /// ```
    /// use dragteach_canopen::cia402::StatusPdo;
    /// let pdo = StatusPdo::decode(&[0x37, 0x12, 0x18, 0xFC, 0xFF, 0xFF]);
    /// let expected = StatusPdo { statusword: 0x1237, position_counts: -1000 };
    /// assert_eq!(pdo, Some(expected));
    /// assert_eq!(StatusPdo::decode(&[0x37, 0x12]), None);
    /// ```
    pub fn decode(data: &[u8]) -> Option<Self> {
        let &[s0, s1, p0, p1, p2, p3] = data else {
            return None;
        };
        Some(Self {
            statusword: u16::from_le_bytes([s0, s1]),
            position_counts: i32::from_le_bytes([p0, p1, p2, p3]),
        })
    }
}

/// RPDO1's data as the master maps it at start-up: controlword (0x6040) and position
/// set-point (0x607A or 0x60C1:01), little endian.
///
/// # Examples
/// ```
/// use dragteach_canopen::cia402::setpoint_pdo;
/// assert_eq!(setpoint_pdo(0x000F, -1000), [0x0F, 0x00, 0x18, 0xFC, 0xFF, 0xFF]);
/// ```
pub fn setpoint_pdo(controlword: u16, target_counts: i32) -> [u8; PDO1_LEN] {
    let c = controlword.to_le_bytes();
    let t = target_counts.to_le_bytes();
    [c[0], c[1], t[0], t[1], t[2], t[3]]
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
    #![allow(clippy::unwrap_used)]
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
        // CiA 402: ip mode needs controlword bit 4 and reports statusword bit 12.
        assert_eq!(
            ModeOfOperation::InterpolatedPosition.enabled_controlword(),
            0x001F
        );
        assert_eq!(
            ModeOfOperation::CyclicSynchronousPosition.enabled_controlword(),
            0x000F
        );
        assert!(!ModeOfOperation::InterpolatedPosition.following(0x0637));
        assert!(ModeOfOperation::InterpolatedPosition.following(0x1637));
        assert!(ModeOfOperation::CyclicSynchronousPosition.following(0x0637));
        assert!(!ModeOfOperation::CyclicSynchronousPosition.following(0x0633));
        // 0x6502: bit 6 ip, bit 7 csp.
        assert_eq!(ModeOfOperation::InterpolatedPosition.supported_bit(), 0x40);
        assert_eq!(
            ModeOfOperation::CyclicSynchronousPosition.supported_bit(),
            0x80
        );
        let mut names = String::new();
        write_drive_modes(0x0000_00E5, &mut names).unwrap();
        assert_eq!(names, "pp,pv,hm,ip,csp");
        // 0x60C2: 1 ms = 1 × 10^-3 s, 2.5 ms = 25 × 10^-4 s, 0.25 ms = 25 × 10^-5 s.
        assert_eq!(interpolation_period(1_000), Some((1, -3)));
        assert_eq!(interpolation_period(2_500), Some((25, -4)));
        assert_eq!(interpolation_period(250), Some((25, -5)));
        assert_eq!(interpolation_period(255_000), Some((255, -3)));
        assert_eq!(interpolation_period(256_000), None);
        assert_eq!(interpolation_period(0), None);
        // 1 count = 0.001°, so 1° = 1000 counts and 180° = 180 000 counts.
        assert_eq!(counts_from_rad(1f64.to_radians()), 1000);
        assert_eq!(counts_from_rad(std::f64::consts::PI), 180_000);
        assert_eq!(counts_from_rad(-std::f64::consts::PI), -180_000);
        assert!((rad_from_counts(180_000) - std::f64::consts::PI).abs() < 1e-12);
    }
}
