//! Force sensors: the drivers behind [`ForceSensor`], the calibration in front of the
//! controller (tare, bias and scale per axis, axis remapping) and the thread that reads a
//! sensor and hands good samples to the control loop.
//!
//! A sensor has three axes (force, as in the paper) or six (force and torque, `axes=6` in
//! its spec): a frame is always a [`Wrench`], a 3-axis sensor's torque staying zero.
//!
//! A sensor at 9600 baud gives tens of samples a second while the loop ticks at 1 kHz: the
//! loop holds the latest sample (the controller filters it and faults it when it is stale).
//! A sensor that goes silent, sends garbage, partial frames, non-finite or out-of-range values
//! is reported as faulted; it recovers after a few good frames in a row.

pub mod ascii;
pub mod modbus;
pub mod simulated;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TryRecvError};
use std::time::{Duration, Instant};

use crate::Error;
use crate::spec::{self, DeviceSpec};

/// Why a frame was refused, or why none came.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum FrameError {
    /// No complete frame within the read timeout (not a fault by itself).
    #[error("no frame within the read timeout")]
    Timeout,
    /// Bytes that are not a frame of the configured format.
    #[error("garbage frame: {reason}")]
    Garbage {
        /// What was wrong.
        reason: String,
    },
    /// A frame cut short (too few fields, or bytes followed by silence).
    #[error("partial frame: {reason}")]
    Partial {
        /// What was missing.
        reason: String,
    },
    /// A field was NaN or infinite.
    #[error("non-finite value {text:?} in field {field}")]
    NotFinite {
        /// The field's index.
        field: usize,
        /// Its text.
        text: String,
    },
    /// The port failed.
    #[error("I/O error: {message}")]
    Io {
        /// The OS's words.
        message: String,
    },
}

/// The kinds of sensor fault, as shown to the page.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SensorFault {
    /// No good frame for longer than the silence timeout.
    Silent,
    /// Frames that are not of the configured format.
    Garbage,
    /// Frames cut short.
    PartialFrame,
    /// A value beyond the sensor's range.
    OutOfRange,
    /// A NaN or infinite value.
    NotFinite,
    /// The port failed.
    Io,
    /// Taring: averaging the zero.
    Taring,
}

impl SensorFault {
    /// The name used in the protocol.
    pub fn name(self) -> &'static str {
        match self {
            SensorFault::Silent => "silent",
            SensorFault::Garbage => "garbage",
            SensorFault::PartialFrame => "partial_frame",
            SensorFault::OutOfRange => "out_of_range",
            SensorFault::NotFinite => "not_finite",
            SensorFault::Io => "io",
            SensorFault::Taring => "taring",
        }
    }

    fn of(error: &FrameError) -> Option<Self> {
        match error {
            FrameError::Timeout => None,
            FrameError::Garbage { .. } => Some(SensorFault::Garbage),
            FrameError::Partial { .. } => Some(SensorFault::PartialFrame),
            FrameError::NotFinite { .. } => Some(SensorFault::NotFinite),
            FrameError::Io { .. } => Some(SensorFault::Io),
        }
    }
}

/// Force x, y, z then torque x, y, z: a frame, in the sensor's frame and units.
pub type Wrench = [f64; 6];

/// A force sensor driver: yields raw frames in the sensor's frame and units.
pub trait ForceSensor: Send {
    /// Waits up to `timeout` for the next frame (a 3-axis sensor's torque is zero).
    fn read_frame(&mut self, timeout: Duration) -> Result<Wrench, FrameError>;

    /// 3 (force) or 6 (force and torque).
    fn axes(&self) -> usize {
        3
    }
}

/// The tool's orientation in the base frame as the control loop last measured it (forward
/// kinematics of the measured joints): what a simulated sensor that carries a tool reads its
/// weight at. The loop publishes without waiting (a contended lock skips one tick's copy).
#[derive(Debug, Clone, Default)]
pub struct ToolOrientation(Arc<std::sync::Mutex<Option<nalgebra::Matrix3<f64>>>>);

impl ToolOrientation {
    /// Publishes the orientation (never blocks).
    pub fn publish(&self, base_from_tool: &nalgebra::Matrix3<f64>) {
        if let Ok(mut held) = self.0.try_lock() {
            *held = Some(*base_from_tool);
        }
    }

    /// The latest orientation published, if any.
    pub fn latest(&self) -> Option<nalgebra::Matrix3<f64>> {
        self.0.lock().map_or(None, |held| *held)
    }
}

/// The axis counts a sensor can have, as `axes=` in a spec gives them.
pub(crate) fn axes_of(spec: &DeviceSpec) -> Result<usize, Error> {
    match spec.get("axes") {
        None | Some("3") => Ok(3),
        Some("6") => Ok(6),
        Some(other) => Err(Error::NotOneOf {
            option: "axes",
            value: other.to_string(),
            allowed: "3 or 6",
        }),
    }
}

/// What the sensor thread tells the control loop. Plain data: the loop allocates nothing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SensorEvent {
    /// A good, calibrated sample in the sensor's frame (`frame=`) taken at `t_s`.
    Sample {
        /// Force x, y, z, newtons.
        force_n: [f64; 3],
        /// Torque x, y, z, newton-metres (zero from a 3-axis sensor).
        torque_nm: [f64; 3],
        /// When, seconds on the bridge's clock.
        t_s: f64,
    },
    /// The sensor is faulted; the arm must hold until samples return.
    Fault(SensorFault),
    /// Counters, every quarter of a second.
    Stats {
        /// Good samples per second over the last second.
        rate_hz: f64,
        /// Good samples since start.
        samples: u64,
        /// Refused frames since start.
        errors: u64,
    },
}

/// Commands to the sensor thread.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SensorCommand {
    /// Zero the sensor on its next samples.
    Tare,
}

/// From raw sensor values to newtons (and newton-metres) in the sensor's frame:
/// `out[i] = sign[i]·(scale[src]·raw[src] − bias[src]) − tare[i]` with `src = map[i]` for
/// the force (i < 3), and likewise with `src = 3 + map[i − 3]` for the torque: one axis
/// remapping turns both.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    /// Newtons (newton-metres) per raw unit, per sensor axis: force x, y, z, torque x, y, z.
    pub scale: Wrench,
    /// Subtracted after scaling, per sensor axis.
    pub bias: Wrench,
    /// Axis `i` is sensor axis `map[i]`…
    pub map: [usize; 3],
    /// …times `sign[i]`.
    pub sign: [f64; 3],
    /// A sample with any force component beyond this is out of range, newtons.
    pub range_n: f64,
    /// Likewise for torque, newton-metres.
    pub range_nm: f64,
    /// The zero found by taring.
    pub tare: Wrench,
}

impl Default for Calibration {
    fn default() -> Self {
        Self {
            scale: [1.0; 6],
            bias: [0.0; 6],
            map: [0, 1, 2],
            sign: [1.0; 3],
            range_n: 500.0,
            range_nm: 50.0,
            tare: [0.0; 6],
        }
    }
}

impl Calibration {
    /// Calibrated wrench before taring.
    pub fn untared(&self, raw: &Wrench) -> Wrench {
        let mut out = [0.0; 6];
        for (i, o) in out.iter_mut().enumerate() {
            let s = self.map[i % 3] + 3 * (i / 3);
            *o = self.sign[i % 3] * (self.scale[s] * raw[s] - self.bias[s]);
        }
        out
    }

    /// Calibrated, tared wrench; `None` when out of range.
    pub fn apply(&self, raw: &Wrench) -> Option<Wrench> {
        let f = self.untared(raw);
        let in_range = f[..3].iter().all(|v| v.abs() <= self.range_n)
            && f[3..].iter().all(|v| v.abs() <= self.range_nm);
        if !in_range {
            return None;
        }
        let mut out = f;
        for (o, t) in out.iter_mut().zip(&self.tare) {
            *o -= t;
        }
        Some(out)
    }
}

/// How the sensor thread judges the stream.
#[derive(Debug, Clone, PartialEq)]
pub struct Supervision {
    /// No good frame for this long is the `silent` fault.
    pub silence: Duration,
    /// Good frames in a row needed to clear a fault.
    pub recover_frames: u32,
    /// Frames averaged for a tare.
    pub tare_frames: u32,
    /// Tare at start.
    pub tare_at_start: bool,
}

impl Default for Supervision {
    fn default() -> Self {
        Self {
            silence: Duration::from_millis(250),
            recover_frames: 3,
            tare_frames: 10,
            tare_at_start: true,
        }
    }
}

/// A sensor opened from a spec, with its calibration, ready to run.
pub struct OpenedSensor {
    /// The driver.
    pub driver: Box<dyn ForceSensor>,
    /// Calibration.
    pub calibration: Calibration,
    /// Supervision.
    pub supervision: Supervision,
    /// Which frame the calibrated force is in.
    pub frame: ForceFrame,
    /// 3 (force) or 6 (force and torque).
    pub axes: usize,
    /// Where the loop publishes the tool's orientation, for a simulated sensor that carries a
    /// tool.
    pub tool_orientation: Option<ToolOrientation>,
}

/// The frame a calibrated force is expressed in (`frame=` in the sensor spec).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ForceFrame {
    /// The base frame: a handle or a sensor whose axes stay aligned with the base.
    #[default]
    Base,
    /// The tool frame (the D-H frame of the tool point): a sensor mounted on the end
    /// effector, as in the paper; the control loop rotates each sample into the base frame
    /// with the arm's measured orientation.
    Tool,
}

/// The sensor kinds [`open`] knows, as a spec names them.
pub const KINDS: [&str; 3] = ["sim", "ascii", "modbus"];

/// Opens the sensor a spec names; a driver that does async I/O (Modbus) runs it on
/// `runtime`.
pub fn open(spec: &DeviceSpec, runtime: &tokio::runtime::Handle) -> Result<OpenedSensor, Error> {
    let mut tool_orientation = None;
    let driver: Box<dyn ForceSensor> = match spec.kind.as_str() {
        "sim" => {
            let sim = simulated::SimSensor::from_spec(spec)?;
            tool_orientation = sim.tool_orientation();
            Box::new(sim)
        }
        "ascii" => Box::new(ascii::AsciiSensor::open(spec)?),
        "modbus" => Box::new(modbus::ModbusSensor::open(spec, runtime)?),
        other => {
            return Err(Error::UnknownSensor {
                kind: other.to_string(),
            });
        }
    };
    let axes = driver.axes();
    let mut calibration = Calibration::default();
    if let Some(v) = spec.get("scale") {
        let s = spec::parse_one_or_three(v).map_err(option("sensor scale"))?;
        calibration.scale[..3].copy_from_slice(&s);
    }
    if let Some(v) = spec.get("bias") {
        let b = spec::parse_one_or_three(v).map_err(option("sensor bias"))?;
        calibration.bias[..3].copy_from_slice(&b);
    }
    for name in ["torque_scale", "torque_bias", "torque_range"] {
        if axes != 6 && spec.get(name).is_some() {
            return Err(Error::NeedsSixAxes { option: name });
        }
    }
    if let Some(v) = spec.get("torque_scale") {
        let s = spec::parse_one_or_three(v).map_err(option("sensor torque_scale"))?;
        calibration.scale[3..].copy_from_slice(&s);
    }
    if let Some(v) = spec.get("torque_bias") {
        let b = spec::parse_one_or_three(v).map_err(option("sensor torque_bias"))?;
        calibration.bias[3..].copy_from_slice(&b);
    }
    if let Some(v) = positive(spec, "torque_range")? {
        calibration.range_nm = v;
    }
    if let Some(v) = spec.get("map") {
        (calibration.map, calibration.sign) =
            spec::parse_axis_map(v).map_err(option("sensor map"))?;
    }
    if let Some(v) = positive(spec, "range")? {
        calibration.range_n = v;
    }
    let mut supervision = Supervision::default();
    if let Some(v) = spec.get_f64("silence_ms")? {
        if !(v > 0.0 && v < 60_000.0) {
            return Err(Error::SensorOutOfRange {
                option: "silence_ms",
                allowed: "in (0, 60000)",
                value: v,
            });
        }
        supervision.silence = Duration::from_secs_f64(v / 1000.0);
    }
    if let Some(v) = spec.get_f64("recover")? {
        supervision.recover_frames = (v.clamp(1.0, 1000.0)) as u32;
    }
    if let Some(v) = spec.get("tare") {
        supervision.tare_at_start = spec::parse_bool(v).map_err(option("sensor tare"))?;
    }
    let frame = match spec.get("frame") {
        None | Some("base") => ForceFrame::Base,
        Some("tool") => ForceFrame::Tool,
        Some(other) => {
            return Err(Error::SensorFrame {
                frame: other.to_string(),
            });
        }
    };
    if tool_orientation.is_some() && frame != ForceFrame::Tool {
        return Err(Error::SimTool {
            message: "a tool's weight needs the sensor on the tool (frame=tool)".into(),
        });
    }
    spec.check_all_used()?;
    Ok(OpenedSensor {
        driver,
        calibration,
        supervision,
        frame,
        axes,
        tool_orientation,
    })
}

/// A positive number option, when given.
fn positive(spec: &DeviceSpec, option: &'static str) -> Result<Option<f64>, Error> {
    match spec.get_f64(option)? {
        Some(value) if value <= 0.0 => Err(Error::SensorOutOfRange {
            option,
            allowed: "positive",
            value,
        }),
        v => Ok(v),
    }
}

/// Names the option a value that does not parse belongs to.
fn option(option: &'static str) -> impl Fn(crate::ValueError) -> Error {
    move |source| Error::OptionValue { option, source }
}

/// Runs the sensor until `stop`: reads frames, calibrates and supervises them, and sends
/// events to the control loop (never blocking on it: when its queue is full an event is
/// dropped, and the next sample supersedes it).
pub fn run(
    mut sensor: OpenedSensor,
    clock_start: Instant,
    events: SyncSender<SensorEvent>,
    commands: Receiver<SensorCommand>,
    stop: Arc<AtomicBool>,
) {
    let sup = sensor.supervision.clone();
    let mut state = Supervisor::new(&sup);
    let mut last_stats = Instant::now();
    let mut last_activity = Instant::now();
    let mut window: std::collections::VecDeque<Instant> = std::collections::VecDeque::new();
    let send = |e: SensorEvent| {
        // A full queue means the loop has not drained it yet: the newest sample wins later.
        let _ = events.try_send(e);
    };
    if sup.tare_at_start {
        state.start_tare();
        send(SensorEvent::Fault(SensorFault::Taring));
    }
    while !stop.load(Ordering::Relaxed) {
        match commands.try_recv() {
            Ok(SensorCommand::Tare) => {
                state.start_tare();
                send(SensorEvent::Fault(SensorFault::Taring));
            }
            Err(TryRecvError::Empty) | Err(TryRecvError::Disconnected) => {}
        }
        let result = sensor.driver.read_frame(Duration::from_millis(20));
        let now = Instant::now();
        let t_s = now.duration_since(clock_start).as_secs_f64();
        if result != Err(FrameError::Timeout) {
            last_activity = now;
        }
        match result {
            Ok(raw) => {
                if let Some(event) = state.good_frame(&raw, &mut sensor.calibration, t_s) {
                    if matches!(event, SensorEvent::Sample { .. }) {
                        window.push_back(now);
                    }
                    send(event);
                }
            }
            Err(e) => {
                if let Some(fault) = SensorFault::of(&e) {
                    state.errors += 1;
                    if state.fault(fault) {
                        eprintln!("dragteach: sensor fault: {e}");
                        send(SensorEvent::Fault(fault));
                    }
                    if fault == SensorFault::Io {
                        // A failed port: do not spin on it.
                        std::thread::sleep(Duration::from_millis(100));
                    }
                }
            }
        }
        // Silent: no frame at all, good or bad (a stream of garbage is garbage, not silence).
        if now.duration_since(last_activity) > sup.silence && state.fault(SensorFault::Silent) {
            eprintln!("dragteach: sensor fault: silent");
            send(SensorEvent::Fault(SensorFault::Silent));
        }
        while window
            .front()
            .is_some_and(|t| now.duration_since(*t) > Duration::from_secs(1))
        {
            window.pop_front();
        }
        if now.duration_since(last_stats) >= Duration::from_millis(250) {
            last_stats = now;
            send(SensorEvent::Stats {
                rate_hz: window.len() as f64,
                samples: state.samples,
                errors: state.errors,
            });
        }
    }
}

/// The fault and tare bookkeeping of the sensor thread.
struct Supervisor {
    fault: Option<SensorFault>,
    good_in_row: u32,
    recover_frames: u32,
    tare_frames: u32,
    tare_sum: Wrench,
    tare_count: u32,
    taring: bool,
    samples: u64,
    errors: u64,
}

impl Supervisor {
    fn new(sup: &Supervision) -> Self {
        Self {
            fault: None,
            good_in_row: 0,
            recover_frames: sup.recover_frames,
            tare_frames: sup.tare_frames.max(1),
            tare_sum: [0.0; 6],
            tare_count: 0,
            taring: false,
            samples: 0,
            errors: 0,
        }
    }

    fn start_tare(&mut self) {
        self.taring = true;
        self.tare_sum = [0.0; 6];
        self.tare_count = 0;
        self.fault = Some(SensorFault::Taring);
    }

    /// Records a fault; true when it is news (a different fault than the current one).
    fn fault(&mut self, fault: SensorFault) -> bool {
        self.good_in_row = 0;
        if self.taring {
            // While taring the page is told "taring", unless the sensor falls silent; a bad
            // frame spoils the average, so the tare starts over.
            if fault != SensorFault::Silent {
                self.tare_sum = [0.0; 6];
                self.tare_count = 0;
                return false;
            }
        }
        if self.fault == Some(fault) {
            return false;
        }
        self.fault = Some(fault);
        true
    }

    fn good_frame(
        &mut self,
        raw: &Wrench,
        calibration: &mut Calibration,
        t_s: f64,
    ) -> Option<SensorEvent> {
        let Some(w) = calibration.apply(raw) else {
            self.errors += 1;
            return self
                .fault(SensorFault::OutOfRange)
                .then_some(SensorEvent::Fault(SensorFault::OutOfRange));
        };
        if self.taring {
            let f = calibration.untared(raw);
            for (s, v) in self.tare_sum.iter_mut().zip(f) {
                *s += v;
            }
            self.tare_count += 1;
            if self.tare_count >= self.tare_frames {
                let n = f64::from(self.tare_count);
                calibration.tare = self.tare_sum.map(|s| s / n);
                self.taring = false;
                self.fault = None;
                self.good_in_row = self.recover_frames;
                let z = &calibration.tare;
                eprintln!(
                    "dragteach: sensor tared, zero = [{:.3}, {:.3}, {:.3}] N, [{:.4}, {:.4}, \
                     {:.4}] N·m",
                    z[0], z[1], z[2], z[3], z[4], z[5]
                );
            }
            return None;
        }
        self.good_in_row = self.good_in_row.saturating_add(1);
        if self.fault.is_some() {
            if self.good_in_row < self.recover_frames {
                return None;
            }
            eprintln!("dragteach: sensor recovered");
            self.fault = None;
        }
        self.samples += 1;
        Some(SensorEvent::Sample {
            force_n: [w[0], w[1], w[2]],
            torque_nm: [w[3], w[4], w[5]],
            t_s,
        })
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn one_axis_map_turns_force_and_torque_and_each_has_its_range() {
        let mut c = Calibration {
            map: [1, 0, 2],
            sign: [-1.0, 1.0, 1.0],
            scale: [2.0, 2.0, 2.0, 0.5, 0.5, 0.5],
            bias: [0.0, 1.0, 0.0, 0.0, 0.1, 0.0],
            ..Calibration::default()
        };
        let raw = [1.0, 3.0, 5.0, 0.2, 0.6, 1.0];
        // Tool x is −(sensor y), tool y is sensor x; torque likewise.
        let expected = [-5.0, 2.0, 10.0, -0.2, 0.1, 0.5];
        for (got, want) in c.untared(&raw).iter().zip(expected) {
            assert!((got - want).abs() < 1e-12, "{:?}", c.untared(&raw));
        }
        c.tare = [1.0, 0.0, 0.0, 0.1, 0.0, 0.0];
        let w = c.apply(&raw).unwrap();
        assert!((w[0] + 6.0).abs() < 1e-12 && (w[3] + 0.3).abs() < 1e-12);
        c.range_nm = 0.4;
        assert_eq!(c.apply(&raw), None, "torque past its range");
    }

    #[test]
    fn torque_options_need_six_axes_and_a_six_axis_sim_says_so() {
        let runtime = tokio::runtime::Builder::new_current_thread()
            .build()
            .unwrap();
        let open = |text: &str| open(&DeviceSpec::parse(text).unwrap(), runtime.handle());
        let e = open("sim?torque_bias=0.1").err().unwrap();
        assert!(e.to_string().contains("axes=6"), "{e}");
        let s = open("sim?torque=0.1,0,0&torque_scale=2&torque_range=10").unwrap();
        assert_eq!(s.axes, 6);
        assert_eq!(s.calibration.scale[3..], [2.0; 3]);
        assert_eq!(open("sim").unwrap().axes, 3);
        assert!(open("sim?axes=5").is_err());
    }

    #[test]
    fn a_simulated_tool_weighs_at_the_orientation_the_loop_publishes() {
        let runtime = tokio::runtime::Builder::new_current_thread()
            .build()
            .unwrap();
        let open = |text: &str| open(&DeviceSpec::parse(text).unwrap(), runtime.handle());
        let mut s =
            open("sim?frame=tool&rate=1000&mass=0.5&com=0,0,0.1&force=1,0,0&torque=0,0,0").unwrap();
        let o = s.tool_orientation.clone().unwrap();
        let wait = Duration::from_millis(5);
        assert_eq!(
            s.driver.read_frame(wait),
            Err(FrameError::Timeout),
            "nothing published"
        );
        // Tool z down: the weight along +z of the tool, no torque about its own axis.
        let down = nalgebra::Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
        o.publish(&down);
        let w = s.driver.read_frame(wait).unwrap();
        let g = dragteach_core::payload::STANDARD_GRAVITY * 0.5;
        assert!(
            (w[0] - 1.0).abs() < 1e-12 && (w[2] - g).abs() < 1e-12,
            "{w:?}"
        );
        assert!(w[3].abs() < 1e-12 && w[4].abs() < 1e-12);
        // Tool x down: the weight along +x; its lever arm (0.1 m along z) gives a torque.
        let x_down = nalgebra::Matrix3::new(0.0, 0.0, 1.0, 0.0, 1.0, 0.0, -1.0, 0.0, 0.0);
        o.publish(&x_down);
        let w = s.driver.read_frame(wait).unwrap();
        assert!(
            (w[0] - 1.0 - g).abs() < 1e-12 && (w[4] - 0.1 * g).abs() < 1e-12,
            "{w:?}"
        );
        for bad in [
            "sim?mass=0.5",
            "sim?frame=tool&com=0,0,1",
            "sim?frame=tool&mass=-1",
        ] {
            assert!(open(bad).is_err(), "{bad}");
        }
    }
}
