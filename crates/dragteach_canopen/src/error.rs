//! The crate's error type.

use crate::cia301::NmtState;
use crate::cia402::DriveState;

/// What can go wrong in the codecs and the master. Every variant carries the facts; none
/// allocates, so errors can be raised on the control path.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A CAN identifier beyond 11 bits.
    #[error("CAN id {id:#x} does not fit in 11 bits")]
    BadId {
        /// The identifier given.
        id: u16,
    },
    /// More than 8 data bytes.
    #[error("{len} data bytes given; a CAN frame holds at most 8")]
    TooLong {
        /// The length given.
        len: usize,
    },
    /// An SLCAN line that could not be decoded; the decoder resynchronises on the next CR.
    #[error("malformed SLCAN line ({reason}), starting {first:#04x}, {len} bytes")]
    SlcanMalformed {
        /// What is wrong.
        reason: &'static str,
        /// The line's first byte.
        first: u8,
        /// The line's length without the CR.
        len: usize,
    },
    /// An SLCAN line of a kind this codec does not handle (extended or remote frames, …).
    #[error("unsupported SLCAN command {command:?}")]
    SlcanUnsupported {
        /// The command letter.
        command: char,
    },
    /// The adapter answered BEL (0x07): it refused a command.
    #[error("the SLCAN adapter refused a command (BEL)")]
    SlcanRefused,
    /// A bitrate with no SLCAN `S` code.
    #[error(
        "bitrate {bit_per_s} bit/s has no SLCAN S code (10k, 20k, 50k, 100k, 125k, 250k, 500k, 800k, 1M)"
    )]
    BadBitrate {
        /// The bitrate asked for.
        bit_per_s: u32,
    },
    /// A frame that should be an SDO response is not one.
    #[error("node {node}: malformed SDO response (command byte {command:#04x}, {len} bytes)")]
    SdoMalformed {
        /// The node.
        node: u8,
        /// The command byte.
        command: u8,
        /// The frame's length.
        len: usize,
    },
    /// The server aborted an SDO transfer.
    #[error("node {node}: SDO {index:#06x}:{subindex:02x} aborted with {code:#010x} ({})", crate::cia301::abort_meaning(*code))]
    SdoAbort {
        /// The node.
        node: u8,
        /// The object's index.
        index: u16,
        /// The object's subindex.
        subindex: u8,
        /// The abort code (CiA 301 table 22).
        code: u32,
    },
    /// No SDO response within the timeout.
    #[error("node {node}: no answer to SDO {index:#06x}:{subindex:02x} within {timeout_ms} ms")]
    SdoTimeout {
        /// The node.
        node: u8,
        /// The object's index.
        index: u16,
        /// The object's subindex.
        subindex: u8,
        /// The timeout.
        timeout_ms: u32,
    },
    /// An SDO response for another object than the one asked for.
    #[error(
        "node {node}: SDO response for {got_index:#06x}:{got_subindex:02x}, expected {index:#06x}:{subindex:02x}"
    )]
    SdoMismatch {
        /// The node.
        node: u8,
        /// The object asked for.
        index: u16,
        /// Its subindex.
        subindex: u8,
        /// The object answered.
        got_index: u16,
        /// Its subindex.
        got_subindex: u8,
    },
    /// A drive sent an emergency message.
    #[error("node {node}: emergency {code:#06x} ({}), error register {register:#04x}", crate::cia301::emcy_meaning(*code))]
    Emergency {
        /// The node.
        node: u8,
        /// The emergency error code.
        code: u16,
        /// The error register (0x1001).
        register: u8,
    },
    /// An emergency message that is not 8 bytes long: it cannot be classified, so it stops
    /// the arm.
    #[error("node {node}: emergency message of {len} bytes (8 expected)")]
    EmergencyMalformed {
        /// The node.
        node: u8,
        /// Its length.
        len: usize,
    },
    /// An emergency message that reports a warning (see [`crate::cia301::classify_emcy`]):
    /// reported, the arm goes on.
    #[error("node {node}: warning {code:#06x} ({}), error register {register:#04x}", crate::cia301::emcy_meaning(*code))]
    EmergencyWarning {
        /// The node.
        node: u8,
        /// The emergency error code.
        code: u16,
        /// The error register.
        register: u8,
    },
    /// A drive's statusword raised its warning bit (bit 7).
    #[error("node {node}: drive warning (statusword {statusword:#06x})")]
    DriveWarning {
        /// The node.
        node: u8,
        /// The statusword.
        statusword: u16,
    },
    /// A drive's heartbeat reports that it left NMT operational while in use.
    #[error("node {node}: heartbeat reports {state:?}, not operational")]
    NotOperational {
        /// The node.
        node: u8,
        /// The state it reports.
        state: NmtState,
    },
    /// A node did not send its boot-up message after NMT reset communication.
    #[error(
        "node {node}: no boot-up message within {timeout_ms} ms of NMT reset communication (wrong node id or bit rate, or no power?)"
    )]
    NoBootUp {
        /// The node.
        node: u8,
        /// The wait.
        timeout_ms: u32,
    },
    /// No SDO answer within the timeout; the request is sent again.
    #[error("node {node}: no answer to SDO {index:#06x}:{subindex:02x}, try {attempt}")]
    SdoRetry {
        /// The node.
        node: u8,
        /// The object's index.
        index: u16,
        /// The object's subindex.
        subindex: u8,
        /// The try that follows (2 is the first retry).
        attempt: u32,
    },
    /// The device is not a CiA 402 drive.
    #[error("node {node}: device type {device_type:#010x} is not a CiA 402 drive (profile {}, expected 402)", device_type & 0xFFFF)]
    NotADrive {
        /// The node.
        node: u8,
        /// Its device type (0x1000).
        device_type: u32,
    },
    /// The device's identity (0x1018) is not the one configured.
    #[error("node {node}: {field} {got:#010x}, expected {expected:#010x}")]
    WrongIdentity {
        /// The node.
        node: u8,
        /// `vendor id` or `product code`.
        field: &'static str,
        /// What it reports.
        got: u32,
        /// What was configured (the first of the allowed values).
        expected: u32,
    },
    /// The drive does not list the mode in its supported drive modes (0x6502).
    #[error("node {node}: mode {mode} is not among its supported drive modes {supported:#010x}")]
    ModeUnsupported {
        /// The node.
        node: u8,
        /// The mode of operation asked for.
        mode: i8,
        /// Its 0x6502.
        supported: u32,
    },
    /// The drive's mode display (0x6061) is not the mode written to 0x6060.
    #[error("node {node}: mode of operation display is {display}, not the mode {mode} written")]
    ModeRefused {
        /// The node.
        node: u8,
        /// The mode written.
        mode: i8,
        /// What 0x6061 reads.
        display: i8,
    },
    /// The configured traffic does not fit the bus.
    #[error(
        "{nodes} modules every {period_us} µs need {load_percent} % of {bit_per_s} bit/s (worst case); at most {max_percent} % leaves room for SDO, EMCY and retransmissions: use a period of at least {shortest_us} µs"
    )]
    BusOverload {
        /// Modules on the bus.
        nodes: u32,
        /// The period asked for, µs.
        period_us: u32,
        /// The bit rate.
        bit_per_s: u32,
        /// The worst-case load, %.
        load_percent: u32,
        /// The largest load allowed, %.
        max_percent: u32,
        /// The shortest period within that load, µs, rounded up to 0.1 ms.
        shortest_us: u32,
    },
    /// A drive's heartbeat stopped.
    #[error("node {node}: no heartbeat for {silent_ms} ms")]
    HeartbeatLost {
        /// The node.
        node: u8,
        /// How long it has been silent.
        silent_ms: u32,
    },
    /// A drive rebooted (a boot-up heartbeat) while in use.
    #[error("node {node} rebooted")]
    NodeRebooted {
        /// The node.
        node: u8,
    },
    /// The drive's actual position is too far from its target.
    #[error("node {node}: following error {error_counts} counts exceeds {limit_counts}")]
    FollowingError {
        /// The node.
        node: u8,
        /// Target minus actual, counts.
        error_counts: i64,
        /// The limit.
        limit_counts: i64,
    },
    /// A drive's TPDO did not come within the SYNC window, too many cycles in a row.
    #[error("node {node}: no TPDO for {cycles} SYNC cycles")]
    MissedTpdo {
        /// The node.
        node: u8,
        /// Cycles without one.
        cycles: u32,
    },
    /// No SYNC went out for too long while the drives were enabled.
    #[error("no SYNC for {gap_ms} ms (window {window_ms} ms)")]
    MissedSync {
        /// The gap.
        gap_ms: u32,
        /// The allowed gap.
        window_ms: u32,
    },
    /// A drive's statusword reports a fault.
    #[error("node {node}: drive in {state:?} (statusword {statusword:#06x})")]
    DriveFault {
        /// The node.
        node: u8,
        /// The statusword.
        statusword: u16,
        /// The decoded state.
        state: DriveState,
    },
    /// A TPDO of the wrong length.
    #[error("node {node}: TPDO of {len} bytes, expected {expected}")]
    BadPdo {
        /// The node.
        node: u8,
        /// Its length.
        len: usize,
        /// The mapped length.
        expected: usize,
    },
    /// A command needs the master to have finished its start-up.
    #[error("the CANopen master is {phase}, not running")]
    NotRunning {
        /// The master's phase.
        phase: &'static str,
    },
    /// The number of targets does not match the number of driven nodes.
    #[error("{got} targets given for {expected} nodes")]
    TargetCount {
        /// Given.
        got: usize,
        /// Expected.
        expected: usize,
    },
    /// A configuration that cannot work.
    #[error("bad configuration: {reason}")]
    Config {
        /// Why.
        reason: &'static str,
    },
    /// The transport failed.
    #[error("CAN transport I/O error: {kind}")]
    Io {
        /// The kind of I/O error.
        kind: std::io::ErrorKind,
    },
    /// The transport's send buffer is full; the frame was not sent.
    #[error("CAN transport send buffer full ({capacity} bytes)")]
    SendBufferFull {
        /// The buffer's size.
        capacity: usize,
    },
}
