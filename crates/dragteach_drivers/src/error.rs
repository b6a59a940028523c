//! What goes wrong between a device spec and a running device.

use std::num::{ParseFloatError, ParseIntError};

use dragteach_canopen::Phase;

/// Why a device spec was refused, or the device it names could not be opened or started.
/// Each variant's text is what `serve` prints after `--sensor` or `--arm`.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The spec starts with neither a kind nor anything else.
    #[error("device spec {spec:?} has no kind")]
    NoKind {
        /// The spec.
        spec: String,
    },
    /// An option's value has a malformed percent escape.
    #[error("option {key} of {spec:?}")]
    BadEscape {
        /// The option.
        key: String,
        /// The spec.
        spec: String,
        /// What is wrong with the escape.
        #[source]
        source: EscapeError,
    },
    /// An option given twice.
    #[error("option {key} given twice in {spec:?}")]
    RepeatedOption {
        /// The option.
        key: String,
        /// The spec.
        spec: String,
    },
    /// Options no driver asked for (a typo, say).
    #[error("unknown option(s) {} in {spec:?}", keys.join(", "))]
    UnknownOptions {
        /// The options.
        keys: Vec<String>,
        /// The spec.
        spec: String,
    },
    /// A number option that is not a number.
    #[error("option {key}={value:?} is not a number")]
    OptionNotANumber {
        /// The option.
        key: String,
        /// Its value.
        value: String,
        /// The parser's word.
        #[source]
        source: ParseFloatError,
    },
    /// A number option that is NaN or infinite.
    #[error("option {key}={value:?} is not finite")]
    OptionNotFinite {
        /// The option.
        key: String,
        /// Its value.
        value: String,
    },
    /// A value that does not parse (a number, an axis map, a boolean).
    #[error(transparent)]
    Value(#[from] ValueError),
    /// A value of the named option that does not parse.
    #[error("{option}")]
    OptionValue {
        /// What the value is (`sensor scale`, `enable_on_start`, …).
        option: &'static str,
        /// Why it does not parse.
        #[source]
        source: ValueError,
    },
    /// A sensor kind no driver reads.
    #[error("unknown sensor kind {kind:?} (sim, ascii:PATH, modbus:PATH)")]
    UnknownSensor {
        /// The spec's kind.
        kind: String,
    },
    /// An arm kind no driver drives.
    #[error("unknown arm kind {kind:?} (sim, slcan, canopen)")]
    UnknownArm {
        /// The spec's kind.
        kind: String,
    },
    /// A spec of a device on a port or interface that names none.
    #[error("{device} needs {needs}: {example}")]
    NoPath {
        /// The device (`ascii sensor`, `slcan arm`, …).
        device: &'static str,
        /// What it needs (`a port`, `an interface`).
        needs: &'static str,
        /// A spec that names one.
        example: &'static str,
    },
    /// A number outside what the device takes.
    #[error("{option} {value}{unit} must be {allowed}")]
    OutOfRange {
        /// What the number is.
        option: &'static str,
        /// The number.
        value: f64,
        /// Its unit, as written after it (with its space), or nothing.
        unit: &'static str,
        /// What it may be (`in (0, 10000)`, `an integer in [1, 247]`, …).
        allowed: String,
    },
    /// A number option (written `key=value`) outside what the device takes.
    #[error("{key}={value} must be {allowed}")]
    OptionOutOfRange {
        /// The option.
        key: String,
        /// The number.
        value: f64,
        /// What it may be.
        allowed: String,
    },
    /// A sensor option's number outside what the sensor takes.
    #[error("sensor {option} must be {allowed}, got {value}")]
    SensorOutOfRange {
        /// The option.
        option: &'static str,
        /// What it may be.
        allowed: &'static str,
        /// The number.
        value: f64,
    },
    /// A serial line's speed out of range.
    #[error("baud {baud} is out of range")]
    Baud {
        /// The speed, bit/s.
        baud: f64,
    },
    /// An SLCAN adapter's serial speed out of range.
    #[error("serial_baud={baud} is not a serial line's rate")]
    SerialBaud {
        /// The speed, bit/s.
        baud: f64,
    },
    /// A word option that is none of its words.
    #[error("{option} {value:?} is not {allowed}")]
    NotOneOf {
        /// The option.
        option: &'static str,
        /// Its value.
        value: String,
        /// Its words (`csp or ip`, …).
        allowed: &'static str,
    },
    /// A sensor frame that is not `base` or `tool`.
    #[error("sensor frame must be base or tool, got {frame:?}")]
    SensorFrame {
        /// The value given.
        frame: String,
    },
    /// An option given without the one it goes with.
    #[error("option {option} needs {needs}")]
    OptionNeeds {
        /// The option given.
        option: &'static str,
        /// The one it needs.
        needs: &'static str,
    },
    /// A simulated sensor's tool that cannot be.
    #[error("simulated sensor tool: {message}")]
    SimTool {
        /// Why.
        message: String,
    },
    /// A torque option on a sensor of three axes.
    #[error("sensor option {option} needs a 6-axis sensor (axes=6)")]
    NeedsSixAxes {
        /// The option.
        option: &'static str,
    },
    /// An empty set of field separators.
    #[error("sep must name at least one character")]
    NoSeparators,
    /// A list of fields that is not three long.
    #[error("fields must name three indices, like 0,1,2")]
    FieldCount,
    /// An integer that does not parse.
    #[error("{what}")]
    NotAnInteger {
        /// What it is and what was given.
        what: String,
        /// The parser's word.
        #[source]
        source: ParseIntError,
    },
    /// A number that does not parse.
    #[error("{what}")]
    NotANumber {
        /// What it is and what was given.
        what: String,
        /// The parser's word.
        #[source]
        source: ParseFloatError,
    },
    /// A number in a per-joint list that is not a finite number.
    #[error("{key}: {text:?} is not a number")]
    JointValue {
        /// The option.
        key: &'static str,
        /// The value given.
        text: String,
    },
    /// A per-joint list of the wrong length.
    #[error("{key} needs {expected} values, got {got}")]
    JointCount {
        /// The option.
        key: &'static str,
        /// One a joint.
        expected: usize,
        /// As given.
        got: usize,
    },
    /// A joint's sign that is not ±1.
    #[error("sign of joint {joint} is {sign}; it must be 1 or -1")]
    Sign {
        /// The joint, base first.
        joint: usize,
        /// As given.
        sign: f64,
    },
    /// A joint's offset beyond a turn.
    #[error("offset_deg of joint {joint} is {offset_deg}; it must be within ±360")]
    Offset {
        /// The joint, base first.
        joint: usize,
        /// As given.
        offset_deg: f64,
    },
    /// A CANopen spec without `nodes`.
    #[error("a CANopen arm needs nodes=ID,ID,… (one a joint, base first)")]
    NoNodes,
    /// Not one node a joint.
    #[error("{nodes} node ids for a robot of {joints} joints")]
    NodeCount {
        /// Node ids given.
        nodes: usize,
        /// The robot's joints.
        joints: usize,
    },
    /// A locked module not written `NODE:DEGREES`.
    #[error("locked {part:?}: expected NODE:DEGREES")]
    LockedSyntax {
        /// The entry.
        part: String,
    },
    /// A locked module's position beyond a turn.
    #[error("locked position {deg}° of node {node} must be within ±360°")]
    LockedPosition {
        /// The module.
        node: u8,
        /// As given.
        deg: f64,
    },
    /// The period in the spec and on the command line, different.
    #[error(
        "the period is given twice: period_ms={spec_ms} in --arm and --period-ms {command_line_ms}; give one"
    )]
    PeriodTwice {
        /// The spec's, ms.
        spec_ms: f64,
        /// The command line's, ms.
        command_line_ms: f64,
    },
    /// What the CANopen crate refused: the bit rate, the configuration or its bus load, a
    /// frame at start-up.
    #[error(transparent)]
    Canopen(#[from] dragteach_canopen::Error),
    /// The start-up of the CANopen modules failed.
    #[error("CANopen start-up failed: {}", describe(cause))]
    StartupFailed {
        /// The master's fault, if it reported one.
        cause: Option<dragteach_canopen::Error>,
    },
    /// The start-up of the CANopen modules did not finish in time.
    #[error("CANopen start-up did not finish within {seconds} s ({phase:?})")]
    StartupTimeout {
        /// The time it had.
        seconds: u64,
        /// Where it stood.
        phase: Phase,
    },
    /// The probe of the CANopen modules did not finish.
    #[error("CANopen probe did not finish ({phase:?}): {}", fault.map_or("no answer".to_string(), |e| e.to_string()))]
    ProbeUnfinished {
        /// Where it stood.
        phase: Phase,
        /// The master's fault, if it reported one.
        fault: Option<dragteach_canopen::Error>,
    },
    /// A serial port that would not open.
    #[error("opening {device} port {path}")]
    OpenPort {
        /// What is on it (`sensor`, `SLCAN`).
        device: &'static str,
        /// The port.
        path: String,
        /// The OS's word.
        #[source]
        source: serialport::Error,
    },
    /// A second handle on a serial port (for its reader thread) refused.
    #[error("a second handle on {path}")]
    CloneHandle {
        /// The port.
        path: String,
        /// The OS's word.
        #[source]
        source: serialport::Error,
    },
    /// The SLCAN reader and writer threads would not start.
    #[error("starting the SLCAN threads")]
    SlcanThreads(#[source] std::io::Error),
    /// A SocketCAN interface that would not open.
    #[error("opening CAN interface {interface:?}")]
    CanInterface {
        /// The interface.
        interface: String,
        /// The OS's word.
        #[source]
        source: std::io::Error,
    },
    /// SocketCAN where there is none.
    #[error("SocketCAN is only on Linux; use slcan:")]
    NoSocketCan,
}

fn describe(cause: &Option<dragteach_canopen::Error>) -> String {
    cause.map_or("unknown".to_string(), |e| e.to_string())
}

/// Why a value does not parse: one or three numbers, an axis map, a boolean.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum ValueError {
    /// Not a number.
    #[error("{text:?} is not a number")]
    NotANumber {
        /// The text.
        text: String,
        /// The parser's word.
        #[source]
        source: ParseFloatError,
    },
    /// NaN or infinite.
    #[error("{text:?} is not finite")]
    NotFinite {
        /// The text.
        text: String,
    },
    /// Neither one number nor three.
    #[error("expected one or three numbers, got {got}")]
    OneOrThree {
        /// Numbers given.
        got: usize,
    },
    /// An axis map of other than three axes.
    #[error("expected three axes like x,y,z or -y,x,z, got {text:?}")]
    AxisCount {
        /// The map.
        text: String,
    },
    /// An axis that is not x, y or z.
    #[error("axis {axis:?} is not x, y or z")]
    Axis {
        /// The axis.
        axis: String,
    },
    /// An axis map that uses an axis twice.
    #[error("axis map {text:?} must use each of x, y, z once")]
    AxisRepeated {
        /// The map.
        text: String,
    },
    /// Not a boolean.
    #[error("{text:?} is not a boolean (1/0, true/false)")]
    NotBool {
        /// The text.
        text: String,
    },
}

/// A malformed percent escape in an option's value.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum EscapeError {
    /// A `%` without two characters after it.
    #[error("a % must be followed by two hex digits")]
    Truncated,
    /// A `%` followed by other than two hex digits.
    #[error("bad escape %{hex}")]
    NotHex {
        /// The two characters.
        hex: String,
    },
    /// Bytes that are not UTF-8 once decoded.
    #[error("not UTF-8 after decoding")]
    NotUtf8(#[source] std::str::Utf8Error),
}

/// Why real-time scheduling or locked memory is not to be had.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RealtimeError {
    /// A priority the scheduler does not take.
    #[error("{reason}")]
    Priority {
        /// The priority asked for.
        priority: u8,
        /// Why not.
        reason: String,
    },
    /// The scheduler refused (no root, no CAP_SYS_NICE, …).
    #[error("{0:?}")]
    Scheduling(thread_priority::Error),
    /// Locking would need an unlimited memory lock limit.
    #[error("the memory lock limit is {limit} bytes (ulimit -l), not unlimited")]
    MemlockLimit {
        /// The soft limit, bytes.
        limit: u64,
    },
    /// The OS refused.
    #[cfg(target_os = "linux")]
    #[error(transparent)]
    Os(#[from] nix::errno::Errno),
    /// Not on this system.
    #[error("not supported on this system")]
    Unsupported,
}
