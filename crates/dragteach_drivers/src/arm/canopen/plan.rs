//! A CANopen arm's spec checked before anything is sent: the link (SLCAN or SocketCAN), the
//! master's configuration from the options (docs/canopen.md), the control period (the spec's,
//! the command line's or the shortest the bus carries) with the bus load at it, and the
//! joints' map to drive counts.

use std::time::{Duration, Instant};

use dragteach_canopen::cia402::{ModeOfOperation, counts_from_rad, rad_from_counts};
use dragteach_canopen::slcan::Bitrate;
use dragteach_canopen::{Identity, Master, MasterConfig, Phase};
use dragteach_core::{MAX_JOINTS, Robot};

use super::{BoxedTransport, CanopenArmDriver, STARTUP_TIMEOUT};
use crate::Error;
use crate::arm::slcan_thread::ThreadedSlcan;
use crate::spec::DeviceSpec;

/// How a model joint angle maps to its module's: `drive = sign · model + offset`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointMap {
    /// +1 or −1 a joint.
    pub sign: [f64; MAX_JOINTS],
    /// Radians a joint.
    pub offset_rad: [f64; MAX_JOINTS],
}

impl JointMap {
    /// Drive angle = model angle.
    pub fn identity() -> Self {
        Self {
            sign: [1.0; MAX_JOINTS],
            offset_rad: [0.0; MAX_JOINTS],
        }
    }

    /// `sign` and `offset_deg` of a spec, `dof` values each.
    fn from_spec(spec: &DeviceSpec, dof: usize) -> Result<Self, Error> {
        let mut map = Self::identity();
        let list = |key: &'static str| -> Result<Option<Vec<f64>>, Error> {
            let Some(text) = spec.get(key) else {
                return Ok(None);
            };
            let v: Vec<f64> = text
                .split(',')
                .map(|x| {
                    x.trim()
                        .parse::<f64>()
                        .ok()
                        .filter(|x| x.is_finite())
                        .ok_or_else(|| Error::JointValue {
                            key,
                            text: x.to_string(),
                        })
                })
                .collect::<Result<_, _>>()?;
            if v.len() != dof {
                return Err(Error::JointCount {
                    key,
                    expected: dof,
                    got: v.len(),
                });
            }
            Ok(Some(v))
        };
        if let Some(v) = list("sign")? {
            for (i, s) in v.into_iter().enumerate() {
                if s != 1.0 && s != -1.0 {
                    return Err(Error::Sign { joint: i, sign: s });
                }
                map.sign[i] = s;
            }
        }
        if let Some(v) = list("offset_deg")? {
            for (i, d) in v.into_iter().enumerate() {
                if d.abs() > 360.0 {
                    return Err(Error::Offset {
                        joint: i,
                        offset_deg: d,
                    });
                }
                map.offset_rad[i] = d.to_radians();
            }
        }
        Ok(map)
    }

    /// Drive counts for model joint `i` at `q_rad`.
    pub fn counts(&self, i: usize, q_rad: f64) -> i32 {
        counts_from_rad(self.sign[i] * q_rad + self.offset_rad[i])
    }

    /// The model angle of joint `i` whose drive reports `counts`.
    pub fn model_rad(&self, i: usize, counts: i32) -> f64 {
        (rad_from_counts(counts) - self.offset_rad[i]) * self.sign[i]
    }
}

/// Where the frames go.
#[derive(Debug, Clone)]
enum Link {
    /// A serial-line adapter speaking SLCAN.
    Slcan {
        path: String,
        bitrate: Bitrate,
        baud: u32,
    },
    /// A SocketCAN interface.
    SocketCan { interface: String },
}

/// Where the control period came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PeriodSource {
    /// `period_ms` in the arm spec.
    Spec,
    /// `--period-ms` on the command line.
    CommandLine,
    /// Neither: the shortest within the bus load limit, rounded up to 0.5 ms.
    Automatic,
}

/// A CANopen arm checked from its spec, with nothing sent yet: every option parsed, the
/// period settled and the bus load within [`dragteach_canopen::bus_load::MAX_LOAD`].
#[derive(Debug, Clone)]
pub struct Plan {
    config: MasterConfig,
    link: Link,
    map: JointMap,
    enable_on_start: bool,
    dof: usize,
    load: f64,
    source: PeriodSource,
    io_priority: u8,
}

/// Checks a `slcan:` or `canopen:` spec for `robot`; `period` is the command line's.
pub fn plan(spec: &DeviceSpec, robot: &Robot, period: Option<Duration>) -> Result<Plan, Error> {
    let link = match spec.kind.as_str() {
        "slcan" => {
            if spec.path.is_empty() {
                return Err(Error::NoPath {
                    device: "slcan arm",
                    needs: "a port",
                    example: "slcan:/dev/ttyACM0?bitrate=500000&nodes=3,4,5,6",
                });
            }
            let bitrate = spec.get_f64("bitrate")?.unwrap_or(500_000.0);
            let baud = spec.get_f64("serial_baud")?.unwrap_or(115_200.0);
            if !(300.0..=12_000_000.0).contains(&baud) {
                return Err(Error::SerialBaud { baud });
            }
            Link::Slcan {
                path: spec.path.clone(),
                bitrate: Bitrate::from_bit_per_s(bitrate as u32)?,
                baud: baud as u32,
            }
        }
        "canopen" => {
            if spec.path.is_empty() {
                return Err(Error::NoPath {
                    device: "canopen arm",
                    needs: "an interface",
                    example: "canopen:can0?nodes=3,4,5,6",
                });
            }
            Link::SocketCan {
                interface: spec.path.clone(),
            }
        }
        other => {
            return Err(Error::UnknownArm {
                kind: other.to_string(),
            });
        }
    };
    let bit_per_s = match &link {
        Link::Slcan { bitrate, .. } => bitrate.bit_per_s(),
        // The interface's bit rate is set with `ip link`; this is for the load check.
        Link::SocketCan { .. } => {
            let b = spec.get_f64("bitrate")?.unwrap_or(500_000.0);
            Bitrate::from_bit_per_s(b as u32)?.bit_per_s()
        }
    };
    let (config, source) = master_config(spec, robot, bit_per_s, period)?;
    let enable_on_start = match spec.get("enable_on_start") {
        Some(v) => crate::spec::parse_bool(v).map_err(|source| Error::OptionValue {
            option: "enable_on_start",
            source,
        })?,
        None => false,
    };
    let map = JointMap::from_spec(spec, robot.dof())?;
    let load = config.validate()?;
    Ok(Plan {
        config,
        link,
        map,
        enable_on_start,
        dof: robot.dof(),
        load,
        source,
        io_priority: 0,
    })
}

impl Plan {
    /// The control period.
    pub fn period(&self) -> Duration {
        self.config.period
    }

    /// Runs the SLCAN writer and reader under SCHED_FIFO at this priority (0: normal): they
    /// carry the SYNCs, so their latency is the drives' SYNC jitter.
    pub fn set_io_priority(&mut self, priority: u8) {
        self.io_priority = priority;
    }

    /// One line on the period and the bus load.
    pub fn summary(&self) -> String {
        let source = match self.source {
            PeriodSource::Spec => "period_ms in --arm",
            PeriodSource::CommandLine => "--period-ms",
            PeriodSource::Automatic => {
                "the shortest within the bus load limit, rounded up to 0.5 ms; set period_ms to choose"
            }
        };
        format!(
            "{} modules every {} ms ({source}): {:.0} % of {} kbit/s at worst",
            self.config.node_count(),
            self.config.period.as_secs_f64() * 1e3,
            self.load * 100.0,
            self.config.bit_per_s / 1000,
        )
    }

    fn transport(&self) -> Result<BoxedTransport, Error> {
        match &self.link {
            Link::Slcan {
                path,
                bitrate,
                baud,
            } => open_slcan(path, *bitrate, *baud, self.io_priority),
            Link::SocketCan { interface } => open_socketcan(interface),
        }
    }

    /// Opens the transport and runs the start-up (the first frames go out here).
    pub fn open(self) -> Result<CanopenArmDriver, Error> {
        println!("dragteach serve: CANopen: {}", self.summary());
        let transport = self.transport()?;
        CanopenArmDriver::start(
            transport,
            self.config,
            self.dof,
            self.map,
            self.enable_on_start,
        )
    }

    /// Resets each module's communication, waits for its boot-up and reads its identity
    /// and supported modes; writes and enables nothing. The modules are left
    /// pre-operational.
    pub fn probe(self) -> Result<Vec<(u8, Identity)>, Error> {
        let transport = self.transport()?;
        let mut master = Master::new(transport, self.config)?;
        let epoch = Instant::now();
        master.probe(epoch.elapsed());
        let deadline = epoch + master.config().boot_timeout + STARTUP_TIMEOUT;
        while master.phase() == Phase::Configuring && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(1));
            master.poll(epoch.elapsed());
            while let Some(e) = master.take_event() {
                eprintln!("dragteach: CANopen: {e}");
            }
        }
        let phase = master.phase();
        let fault = master.fault();
        let found: Vec<(u8, Identity)> = master
            .node_ids()
            .collect::<Vec<_>>()
            .into_iter()
            .filter_map(|id| master.identity(id).map(|i| (id, i)))
            .collect();
        master.shutdown();
        match phase {
            Phase::Probed => Ok(found),
            _ => Err(Error::ProbeUnfinished { phase, fault }),
        }
    }
}

fn open_slcan(
    path: &str,
    bitrate: Bitrate,
    baud: u32,
    priority: u8,
) -> Result<BoxedTransport, Error> {
    // The reader's timeout bounds how long its thread takes to see the end.
    let port = serialport::new(path, baud)
        .timeout(Duration::from_millis(20))
        .open_native()
        .map_err(|source| Error::OpenPort {
            device: "SLCAN",
            path: path.to_string(),
            source,
        })?;
    let reader = port
        .try_clone_native()
        .map_err(|source| Error::CloneHandle {
            path: path.to_string(),
            source,
        })?;
    let t = ThreadedSlcan::start(reader, port, bitrate, priority).map_err(Error::SlcanThreads)?;
    Ok(Box::new(t))
}

#[cfg(target_os = "linux")]
fn open_socketcan(interface: &str) -> Result<BoxedTransport, Error> {
    let t =
        dragteach_canopen::socketcan::SocketCanTransport::open(interface).map_err(|source| {
            Error::CanInterface {
                interface: interface.to_string(),
                source,
            }
        })?;
    Ok(Box::new(t))
}

#[cfg(not(target_os = "linux"))]
fn open_socketcan(_interface: &str) -> Result<BoxedTransport, Error> {
    Err(Error::NoSocketCan)
}

/// A number in decimal or `0x` hex.
fn parse_u32(key: &str, text: &str) -> Result<u32, Error> {
    let t = text.trim();
    let v = match t.strip_prefix("0x").or_else(|| t.strip_prefix("0X")) {
        Some(hex) => u32::from_str_radix(hex, 16),
        None => t.parse(),
    };
    v.map_err(|source| Error::NotAnInteger {
        what: format!("{key}: {t:?} is not a number (decimal or 0x hex)"),
        source,
    })
}

/// The master's configuration from a spec's options, in the order they are checked, and
/// where its period came from.
fn master_config(
    spec: &DeviceSpec,
    robot: &Robot,
    bit_per_s: u32,
    cli_period: Option<Duration>,
) -> Result<(MasterConfig, PeriodSource), Error> {
    let mut c = MasterConfig::new(nodes(spec, robot)?, locked(spec)?);
    c.bit_per_s = bit_per_s;
    c.mode = match spec.get("mode").unwrap_or("csp") {
        "csp" => ModeOfOperation::CyclicSynchronousPosition,
        "ip" => ModeOfOperation::InterpolatedPosition,
        m => {
            return Err(Error::NotOneOf {
                option: "mode",
                value: m.to_string(),
                allowed: "csp or ip",
            });
        }
    };
    let seconds = |ms: f64| Duration::from_secs_f64(ms / 1000.0);
    c.max_missed_tpdo = positive(spec, "missed", 3.0, 1000.0)? as u32;
    c.heartbeat_ms = whole(spec, "heartbeat_ms", 100.0, 0.0, 10_000.0)?;
    c.heartbeat_timeout = seconds(positive(spec, "heartbeat_timeout_ms", 350.0, 60_000.0)?);
    c.sdo_timeout = seconds(positive(spec, "sdo_timeout_ms", 100.0, 10_000.0)?);
    c.sdo_retries = whole(spec, "sdo_retries", 2.0, 0.0, 10.0)?.into();
    c.boot_timeout = seconds(positive(spec, "boot_timeout_ms", 3_000.0, 60_000.0)?);
    c.sync_window = seconds(positive(spec, "sync_window_ms", 20.0, 10_000.0)?);
    c.master_node = whole(spec, "master_node", 127.0, 1.0, 127.0)? as u8;
    c.master_heartbeat_ms = whole(spec, "master_heartbeat_ms", 20.0, 1.0, 1_000.0)?;
    c.watchdog_ms = whole(spec, "watchdog_ms", 100.0, 0.0, 60_000.0)?;
    if let Some(v) = spec.get("vendor") {
        c.expect_vendor = Some(parse_u32("vendor", v)?);
    }
    if let Some(v) = spec.get("product") {
        c.expect_products = v
            .split(',')
            .map(|p| parse_u32("product", p))
            .collect::<Result<_, _>>()?;
    }
    let source = match (spec_period(spec)?, cli_period) {
        (Some(a), Some(b)) if a != b => {
            return Err(Error::PeriodTwice {
                spec_ms: a.as_secs_f64() * 1e3,
                command_line_ms: b.as_secs_f64() * 1e3,
            });
        }
        (Some(p), _) => {
            c.period = p;
            PeriodSource::Spec
        }
        (None, Some(p)) => {
            c.period = p;
            PeriodSource::CommandLine
        }
        (None, None) => {
            let shortest = c.traffic().shortest_period(bit_per_s).as_micros() as u64;
            c.period = Duration::from_micros(shortest.div_ceil(500).max(2) * 500);
            PeriodSource::Automatic
        }
    };
    let period_s = c.period.as_secs_f64();
    let following_deg = positive(spec, "following_deg", 5.0, 90.0)?;
    c.following_error_limit_counts = i64::from(counts_from_rad(following_deg.to_radians()));
    let speed = positive(spec, "max_speed_deg_s", 100.0, 720.0)?;
    c.max_step_counts = counts_from_rad((speed * period_s).to_radians()).max(1);
    Ok((c, source))
}

/// `nodes`: one node id a joint, base first.
fn nodes(spec: &DeviceSpec, robot: &Robot) -> Result<Vec<u8>, Error> {
    let nodes: Vec<u8> = spec
        .get("nodes")
        .ok_or(Error::NoNodes)?
        .split(',')
        .map(|s| {
            s.trim()
                .parse::<u8>()
                .map_err(|source| Error::NotAnInteger {
                    what: format!("node id {s:?}"),
                    source,
                })
        })
        .collect::<Result<_, _>>()?;
    if nodes.len() != robot.dof() {
        return Err(Error::NodeCount {
            nodes: nodes.len(),
            joints: robot.dof(),
        });
    }
    Ok(nodes)
}

/// `locked=NODE:DEG,…`: the modules held still, each at its position in counts.
fn locked(spec: &DeviceSpec) -> Result<Vec<(u8, i32)>, Error> {
    let mut locked = Vec::new();
    if let Some(text) = spec.get("locked").filter(|t| !t.is_empty()) {
        for part in text.split(',') {
            let (node, deg) = part.split_once(':').ok_or_else(|| Error::LockedSyntax {
                part: part.to_string(),
            })?;
            let node: u8 = node.trim().parse().map_err(|source| Error::NotAnInteger {
                what: format!("locked node {node:?}"),
                source,
            })?;
            let deg: f64 = deg.trim().parse().map_err(|source| Error::NotANumber {
                what: format!("locked position {deg:?}"),
                source,
            })?;
            if !deg.is_finite() || deg.abs() > 360.0 {
                return Err(Error::LockedPosition { node, deg });
            }
            locked.push((node, counts_from_rad(deg.to_radians())));
        }
    }
    Ok(locked)
}

/// A number option in (0, `max`], `default` when absent.
fn positive(spec: &DeviceSpec, key: &str, default: f64, max: f64) -> Result<f64, Error> {
    let v = spec.get_f64(key)?.unwrap_or(default);
    if !(v > 0.0 && v <= max) {
        return Err(Error::OptionOutOfRange {
            key: key.to_string(),
            value: v,
            allowed: format!("in (0, {max}]"),
        });
    }
    Ok(v)
}

/// A whole-number option in `[min, max]`, `default` when absent.
fn whole(spec: &DeviceSpec, key: &str, default: f64, min: f64, max: f64) -> Result<u16, Error> {
    let v = spec.get_f64(key)?.unwrap_or(default);
    if !(min..=max).contains(&v) || v.fract() != 0.0 {
        return Err(Error::OptionOutOfRange {
            key: key.to_string(),
            value: v,
            allowed: format!("a whole number in [{min}, {max}]"),
        });
    }
    Ok(v as u16)
}

/// `period_ms`, if given: 0.1-100 ms in whole µs.
fn spec_period(spec: &DeviceSpec) -> Result<Option<Duration>, Error> {
    let Some(ms) = spec.get_f64("period_ms")? else {
        return Ok(None);
    };
    let us = ms * 1000.0;
    if !(100.0..=100_000.0).contains(&us) || (us - us.round()).abs() > 1e-6 {
        return Err(Error::OptionOutOfRange {
            key: "period_ms".into(),
            value: ms,
            allowed: "0.1-100 ms in whole µs".into(),
        });
    }
    Ok(Some(Duration::from_micros(us.round() as u64)))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn config_of(text: &str) -> Result<MasterConfig, Error> {
        master_config(
            &DeviceSpec::parse(text).unwrap(),
            &Robot::paper_arm(),
            1_000_000,
            None,
        )
        .map(|(c, _)| c)
    }

    #[test]
    fn specs() {
        let c =
            config_of("slcan:/dev/x?nodes=3,4,5,6&locked=7:0,8:-12.5&mode=ip&period_ms=2").unwrap();
        assert_eq!(c.nodes, [3, 4, 5, 6]);
        assert_eq!(c.locked, [(7, 0), (8, -12_500)]);
        assert_eq!(c.mode, ModeOfOperation::InterpolatedPosition);
        // 100°/s for 2 ms: 0.2° = 200 counts a cycle.
        assert_eq!(c.max_step_counts, 200);
        assert_eq!(c.following_error_limit_counts, 5_000);
        for bad in [
            "slcan:/dev/x",
            "slcan:/dev/x?nodes=3,4,5",
            "slcan:/dev/x?nodes=3,4,5,x",
            "slcan:/dev/x?nodes=3,4,5,6&locked=7",
            "slcan:/dev/x?nodes=3,4,5,6&locked=7:nan",
            "slcan:/dev/x?nodes=3,4,5,6&mode=pp",
            "slcan:/dev/x?nodes=3,4,5,6&following_deg=0",
        ] {
            assert!(config_of(bad).is_err(), "{bad}");
        }
        let e = crate::arm::open(
            &DeviceSpec::parse("slcan:?nodes=3,4,5,6").unwrap(),
            &Robot::paper_arm(),
        )
        .err()
        .unwrap();
        assert!(e.to_string().contains("needs a port"), "{e}");
        let e = crate::arm::open(
            &DeviceSpec::parse("slcan:/dev/x?nodes=3,4,5,6&bitrate=400000").unwrap(),
            &Robot::paper_arm(),
        )
        .err()
        .unwrap();
        assert!(e.to_string().contains("400000"), "{e}");
        // No period given: the shortest within 70 % of the bus, rounded up to 0.5 ms (the
        // docs' table), and the step limit follows it.
        let automatic = |text: &str, bit_per_s| {
            let spec = DeviceSpec::parse(text).unwrap();
            let (c, source) = master_config(&spec, &Robot::paper_arm(), bit_per_s, None).unwrap();
            assert_eq!(source, PeriodSource::Automatic);
            (c.period.as_micros(), c.max_step_counts)
        };
        let four = "slcan:/x?nodes=3,4,5,6";
        let six = "slcan:/x?nodes=3,4,5,6&locked=7:0,8:0";
        assert_eq!(automatic(four, 500_000), (3_000, 300));
        assert_eq!(automatic(four, 1_000_000), (1_500, 150));
        assert_eq!(automatic(six, 500_000), (4_500, 450));
        assert_eq!(automatic(six, 1_000_000), (2_500, 250));
        // The command line's period, the spec's, or both when they agree.
        let spec = DeviceSpec::parse("slcan:/x?nodes=3,4,5,6&period_ms=3").unwrap();
        let robot = Robot::paper_arm();
        let ms3 = Some(Duration::from_millis(3));
        assert!(master_config(&spec, &robot, 500_000, ms3).is_ok());
        let e = master_config(&spec, &robot, 500_000, Some(Duration::from_millis(4)))
            .err()
            .unwrap();
        assert!(e.to_string().contains("given twice"), "{e}");
        let spec = DeviceSpec::parse("slcan:/x?nodes=3,4,5,6").unwrap();
        let (c, source) = master_config(&spec, &robot, 500_000, ms3).unwrap();
        assert_eq!(
            (c.period, source),
            (Duration::from_millis(3), PeriodSource::CommandLine)
        );
        let spec = DeviceSpec::parse("slcan:/x?sign=1,-1,1,1&offset_deg=0,90,0,-45").unwrap();
        let map = JointMap::from_spec(&spec, 4).unwrap();
        assert_eq!(map.counts(1, 0.0), 90_000);
        assert_eq!(map.counts(1, 10f64.to_radians()), 80_000);
        assert_eq!(map.counts(3, 0.0), -45_000);
        assert!((map.model_rad(1, 80_000) - 10f64.to_radians()).abs() < 1e-12);
        for bad in [
            "sign=1,2,1,1",
            "sign=1,1",
            "offset_deg=0,0,0,x",
            "offset_deg=0,0,0,400",
        ] {
            let spec = DeviceSpec::parse(&format!("slcan:/x?{bad}")).unwrap();
            assert!(JointMap::from_spec(&spec, 4).is_err(), "{bad}");
        }
        // SocketCAN: no such interface here (nor any CAN hardware); a clear error.
        let e = crate::arm::open(
            &DeviceSpec::parse("canopen:nosuchcan9?nodes=3,4,5,6").unwrap(),
            &Robot::paper_arm(),
        )
        .err()
        .unwrap();
        assert!(format!("{e:#}").contains("nosuchcan9"), "{e:#}");
    }
}
