//! The SCHUNK modular arm's CiA 402 drives over CANopen, behind [`ArmDriver`].
//!
//! Specs:
//! - `slcan:/dev/ttyACM0?bitrate=500000&nodes=3,4,5,6&locked=7:0,8:0` — a serial-line CAN
//!   adapter speaking SLCAN (Lawicel);
//! - `canopen:can0?nodes=3,4,5,6&locked=7:0,8:0` — SocketCAN (Linux).
//!
//! `nodes`: the node ids of the model's joints, base first (as many as the robot has
//! joints). `locked=NODE:DEG,…`: modules that are held at a fixed position, in the module's
//! own degrees (the paper's joints 4 and 6 of the six). The other options are in
//! docs/canopen.md; every one is checked, with the bus load of the configured modules at the
//! period, by [`plan`] before anything is sent ([`Plan::open`] sends the first frame).
//!
//! The control period is the arm's: `period_ms` in the spec or `serve --period-ms` (one of
//! them, or both the same), else the shortest period within the bus load limit rounded up
//! to 0.5 ms. It sets the loop's period, the targets' rate limit and the drives'
//! interpolation and communication cycle periods.
//!
//! Start-up (reset, identity, configuration, NMT start, the first positions) happens in
//! [`Plan::open`], before the control loop runs; the loop's calls only poll and send, and the
//! SLCAN I/O runs on threads of its own ([`super::slcan_thread`]). The drives are enabled only
//! by an explicit command: `serve` calls `enable` once as its loop starts, before its first
//! tick, which this driver ignores unless `enable_on_start=1`; an `enable` once the loop
//! runs (the controlling client's `reset`) enables. A latched fault has already sent quick
//! stop to every module; `enable` clears it. Dropping the driver disables the drives, puts
//! them in NMT pre-operational and closes the adapter's channel.
//!
//! Joint angles map to drive counts at 0.001° a count as `drive = sign · model + offset`,
//! with `sign=1,-1,…` (each ±1) and `offset_deg=0,90,…` (one a joint; default 1 and 0).

use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use dragteach_canopen::cia402::{ModeOfOperation, counts_from_rad, rad_from_counts};
use dragteach_canopen::slcan::Bitrate;
use dragteach_canopen::{CanTransport, Error, Identity, Master, MasterConfig, Phase};
use dragteach_core::{JointVector, MAX_JOINTS, Robot};

use super::slcan_thread::ThreadedSlcan;
use super::{ArmDriver, ArmError, ArmStatus};
use crate::spec::DeviceSpec;

/// A CAN transport that may move to the control thread.
pub type BoxedTransport = Box<dyn CanTransport + Send>;

/// How long the start-up may take after the boot-up wait for the configuration and the
/// first positions.
const STARTUP_TIMEOUT: Duration = Duration::from_secs(5);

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
    fn from_spec(spec: &DeviceSpec, dof: usize) -> Result<Self> {
        let mut map = Self::identity();
        let list = |key: &str| -> Result<Option<Vec<f64>>> {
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
                        .with_context(|| format!("{key}: {x:?} is not a number"))
                })
                .collect::<Result<_>>()?;
            if v.len() != dof {
                bail!("{key} needs {dof} values, got {}", v.len());
            }
            Ok(Some(v))
        };
        if let Some(v) = list("sign")? {
            for (i, s) in v.into_iter().enumerate() {
                if s != 1.0 && s != -1.0 {
                    bail!("sign of joint {i} is {s}; it must be 1 or -1");
                }
                map.sign[i] = s;
            }
        }
        if let Some(v) = list("offset_deg")? {
            for (i, d) in v.into_iter().enumerate() {
                if d.abs() > 360.0 {
                    bail!("offset_deg of joint {i} is {d}; it must be within ±360");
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

/// The CANopen arm.
pub struct CanopenArmDriver {
    master: Master<BoxedTransport>,
    epoch: Instant,
    dof: usize,
    map: JointMap,
    enable_on_start: bool,
    polled: bool,
    cycled: bool,
    synced_this_tick: bool,
    targets: [i32; MAX_JOINTS],
    /// Errors the master reported (all of them, faults included).
    pub events_seen: u64,
    /// The first one.
    pub first_event: Option<Error>,
    /// The first fault latched while running.
    pub first_fault: Option<Error>,
    /// The last one.
    pub last_event: Option<Error>,
}

impl std::fmt::Debug for CanopenArmDriver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CanopenArmDriver")
            .field("phase", &self.master.phase())
            .field("fault", &self.master.fault())
            .field("dof", &self.dof)
            .finish_non_exhaustive()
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
pub fn plan(spec: &DeviceSpec, robot: &Robot, period: Option<Duration>) -> Result<Plan> {
    let link = match spec.kind.as_str() {
        "slcan" => {
            if spec.path.is_empty() {
                bail!("slcan arm needs a port: slcan:/dev/ttyACM0?bitrate=500000&nodes=3,4,5,6");
            }
            let bitrate = spec.get_f64("bitrate")?.unwrap_or(500_000.0);
            let baud = spec.get_f64("serial_baud")?.unwrap_or(115_200.0);
            if !(300.0..=12_000_000.0).contains(&baud) {
                bail!("serial_baud={baud} is not a serial line's rate");
            }
            Link::Slcan {
                path: spec.path.clone(),
                bitrate: Bitrate::from_bit_per_s(bitrate as u32)?,
                baud: baud as u32,
            }
        }
        "canopen" => {
            if spec.path.is_empty() {
                bail!("canopen arm needs an interface: canopen:can0?nodes=3,4,5,6");
            }
            Link::SocketCan {
                interface: spec.path.clone(),
            }
        }
        other => bail!("{other:?} is not a CANopen arm kind"),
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
        Some(v) => crate::spec::parse_bool(v).context("enable_on_start")?,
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

    fn transport(&self) -> Result<BoxedTransport> {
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
    pub fn open(self) -> Result<CanopenArmDriver> {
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
    pub fn probe(self) -> Result<Vec<(u8, Identity)>> {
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
            _ => bail!(
                "CANopen probe did not finish ({phase:?}): {}",
                fault.map_or("no answer".to_string(), |e| e.to_string())
            ),
        }
    }
}

fn open_slcan(path: &str, bitrate: Bitrate, baud: u32, priority: u8) -> Result<BoxedTransport> {
    // The reader's timeout bounds how long its thread takes to see the end.
    let port = serialport::new(path, baud)
        .timeout(Duration::from_millis(20))
        .open_native()
        .with_context(|| format!("opening SLCAN port {path}"))?;
    let reader = port
        .try_clone_native()
        .with_context(|| format!("a second handle on {path}"))?;
    let t = ThreadedSlcan::start(reader, port, bitrate, priority)
        .context("starting the SLCAN threads")?;
    Ok(Box::new(t))
}

#[cfg(target_os = "linux")]
fn open_socketcan(interface: &str) -> Result<BoxedTransport> {
    Ok(Box::new(socketcan_transport::SocketCanTransport::open(
        interface,
    )?))
}

#[cfg(not(target_os = "linux"))]
fn open_socketcan(_interface: &str) -> Result<BoxedTransport> {
    bail!("SocketCAN is only on Linux; use slcan:")
}

#[cfg(target_os = "linux")]
mod socketcan_transport {
    use anyhow::{Context, Result};
    use dragteach_canopen::{CanFrame, CanTransport, Error};
    use socketcan::{CanSocket, EmbeddedFrame, Frame, Socket, StandardId};

    /// A SocketCAN raw socket in non-blocking mode.
    pub struct SocketCanTransport {
        socket: CanSocket,
    }

    impl SocketCanTransport {
        /// Opens a raw CAN socket on `interface` (e.g. `can0`, brought up with
        /// `ip link set can0 up type can bitrate 500000`).
        pub fn open(interface: &str) -> Result<Self> {
            let socket = CanSocket::open(interface)
                .with_context(|| format!("opening CAN interface {interface:?}"))?;
            socket
                .set_nonblocking(true)
                .context("setting the CAN socket non-blocking")?;
            Ok(Self { socket })
        }
    }

    fn would_block(kind: std::io::ErrorKind) -> bool {
        matches!(
            kind,
            std::io::ErrorKind::WouldBlock | std::io::ErrorKind::Interrupted
        )
    }

    impl CanTransport for SocketCanTransport {
        fn send(&mut self, frame: &CanFrame) -> Result<(), Error> {
            let id = StandardId::new(frame.id()).ok_or(Error::BadId { id: frame.id() })?;
            let f = socketcan::CanFrame::new(id, frame.data())
                .ok_or(Error::TooLong { len: frame.len() })?;
            match self.socket.write_frame(&f) {
                Ok(()) => Ok(()),
                Err(e) if would_block(e.kind()) => Err(Error::SendBufferFull { capacity: 0 }),
                Err(e) => Err(Error::Io { kind: e.kind() }),
            }
        }

        fn try_recv(&mut self) -> Result<Option<CanFrame>, Error> {
            loop {
                match self.socket.read_frame() {
                    Ok(f) => {
                        // Extended, remote and error frames are not CANopen's: skip them.
                        if f.is_extended() || f.is_remote_frame() || f.is_error_frame() {
                            continue;
                        }
                        return CanFrame::new(f.raw_id() as u16, f.data()).map(Some);
                    }
                    Err(e) if would_block(e.kind()) => return Ok(None),
                    Err(e) => return Err(Error::Io { kind: e.kind() }),
                }
            }
        }
    }
}

/// A number in decimal or `0x` hex.
fn parse_u32(key: &str, text: &str) -> Result<u32> {
    let t = text.trim();
    let v = match t.strip_prefix("0x").or_else(|| t.strip_prefix("0X")) {
        Some(hex) => u32::from_str_radix(hex, 16),
        None => t.parse(),
    };
    v.with_context(|| format!("{key}: {t:?} is not a number (decimal or 0x hex)"))
}

fn master_config(
    spec: &DeviceSpec,
    robot: &Robot,
    bit_per_s: u32,
    cli_period: Option<Duration>,
) -> Result<(MasterConfig, PeriodSource)> {
    let nodes: Vec<u8> = spec
        .get("nodes")
        .context("a CANopen arm needs nodes=ID,ID,… (one a joint, base first)")?
        .split(',')
        .map(|s| {
            s.trim()
                .parse::<u8>()
                .with_context(|| format!("node id {s:?}"))
        })
        .collect::<Result<_>>()?;
    if nodes.len() != robot.dof() {
        bail!(
            "{} node ids for a robot of {} joints",
            nodes.len(),
            robot.dof()
        );
    }
    let mut locked = Vec::new();
    if let Some(text) = spec.get("locked").filter(|t| !t.is_empty()) {
        for part in text.split(',') {
            let (node, deg) = part
                .split_once(':')
                .with_context(|| format!("locked {part:?}: expected NODE:DEGREES"))?;
            let node: u8 = node
                .trim()
                .parse()
                .with_context(|| format!("locked node {node:?}"))?;
            let deg: f64 = deg
                .trim()
                .parse()
                .with_context(|| format!("locked position {deg:?}"))?;
            if !deg.is_finite() || deg.abs() > 360.0 {
                bail!("locked position {deg}° of node {node} must be within ±360°");
            }
            locked.push((node, counts_from_rad(deg.to_radians())));
        }
    }
    let mut c = MasterConfig::new(nodes, locked);
    c.bit_per_s = bit_per_s;
    c.mode = match spec.get("mode").unwrap_or("csp") {
        "csp" => ModeOfOperation::CyclicSynchronousPosition,
        "ip" => ModeOfOperation::InterpolatedPosition,
        m => bail!("mode {m:?} is not csp or ip"),
    };
    let positive = |key: &str, default: f64, max: f64| -> Result<f64> {
        let v = spec.get_f64(key)?.unwrap_or(default);
        if !(v > 0.0 && v <= max) {
            bail!("{key}={v} must be in (0, {max}]");
        }
        Ok(v)
    };
    let ms = |key: &str, default: f64, min: f64, max: f64| -> Result<u16> {
        let v = spec.get_f64(key)?.unwrap_or(default);
        if !(min..=max).contains(&v) || v.fract() != 0.0 {
            bail!("{key}={v} must be a whole number in [{min}, {max}]");
        }
        Ok(v as u16)
    };
    c.max_missed_tpdo = positive("missed", 3.0, 1000.0)? as u32;
    c.heartbeat_ms = ms("heartbeat_ms", 100.0, 0.0, 10_000.0)?;
    c.heartbeat_timeout =
        Duration::from_secs_f64(positive("heartbeat_timeout_ms", 350.0, 60_000.0)? / 1000.0);
    c.sdo_timeout = Duration::from_secs_f64(positive("sdo_timeout_ms", 100.0, 10_000.0)? / 1000.0);
    c.sdo_retries = ms("sdo_retries", 2.0, 0.0, 10.0)?.into();
    c.boot_timeout =
        Duration::from_secs_f64(positive("boot_timeout_ms", 3_000.0, 60_000.0)? / 1000.0);
    c.sync_window = Duration::from_secs_f64(positive("sync_window_ms", 20.0, 10_000.0)? / 1000.0);
    c.master_node = ms("master_node", 127.0, 1.0, 127.0)? as u8;
    c.master_heartbeat_ms = ms("master_heartbeat_ms", 20.0, 1.0, 1_000.0)?;
    c.watchdog_ms = ms("watchdog_ms", 100.0, 0.0, 60_000.0)?;
    if let Some(v) = spec.get("vendor") {
        c.expect_vendor = Some(parse_u32("vendor", v)?);
    }
    if let Some(v) = spec.get("product") {
        c.expect_products = v
            .split(',')
            .map(|p| parse_u32("product", p))
            .collect::<Result<_>>()?;
    }
    let spec_period = match spec.get_f64("period_ms")? {
        Some(ms) => {
            let us = ms * 1000.0;
            if !(100.0..=100_000.0).contains(&us) || (us - us.round()).abs() > 1e-6 {
                bail!("period_ms={ms} must be 0.1-100 ms in whole µs");
            }
            Some(Duration::from_micros(us.round() as u64))
        }
        None => None,
    };
    let source = match (spec_period, cli_period) {
        (Some(a), Some(b)) if a != b => bail!(
            "the period is given twice: period_ms={} in --arm and --period-ms {}; give one",
            a.as_secs_f64() * 1e3,
            b.as_secs_f64() * 1e3
        ),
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
    let following_deg = positive("following_deg", 5.0, 90.0)?;
    c.following_error_limit_counts = i64::from(counts_from_rad(following_deg.to_radians()));
    let speed = positive("max_speed_deg_s", 100.0, 720.0)?;
    c.max_step_counts = counts_from_rad((speed * period_s).to_radians()).max(1);
    Ok((c, source))
}

impl CanopenArmDriver {
    /// Runs the start-up on a transport: configuration by SDO, NMT start, then hold cycles
    /// until every module has reported its position. Blocks (up to 5 s); call before the
    /// control loop.
    pub fn start(
        transport: BoxedTransport,
        config: MasterConfig,
        dof: usize,
        map: JointMap,
        enable_on_start: bool,
    ) -> Result<Self> {
        let period = config.period;
        let mut master = Master::new(transport, config)?;
        let epoch = Instant::now();
        master.start(epoch.elapsed());
        let deadline = epoch + master.config().boot_timeout + STARTUP_TIMEOUT;
        loop {
            std::thread::sleep(period.min(Duration::from_millis(1)));
            let now = epoch.elapsed();
            master.poll(now);
            while let Some(e) = master.take_event() {
                eprintln!("dragteach: CANopen: {e}");
            }
            match master.phase() {
                Phase::Running => {
                    if master.all_positions_known() {
                        break;
                    }
                    master.cycle(now, None)?;
                }
                Phase::Failed => {
                    let e = master.fault();
                    master.shutdown();
                    bail!(
                        "CANopen start-up failed: {}",
                        e.map_or("unknown".to_string(), |e| e.to_string())
                    );
                }
                _ => {}
            }
            if Instant::now() > deadline {
                let phase = master.phase();
                master.shutdown();
                bail!(
                    "CANopen start-up did not finish within {} s ({phase:?})",
                    (deadline - epoch).as_secs()
                );
            }
        }
        for id in master.node_ids().collect::<Vec<_>>() {
            if let Some(identity) = master.identity(id) {
                println!("dragteach serve: CANopen node {id}: {identity}");
            }
        }
        println!(
            "dragteach serve: CANopen: {} modules configured in {:.0} ms, positions known after {:.0} ms",
            master.config().node_count(),
            master.startup_time().unwrap_or_default().as_secs_f64() * 1e3,
            epoch.elapsed().as_secs_f64() * 1e3
        );
        if master.config().watchdog_ms == 0 {
            eprintln!(
                "dragteach: CANopen: watchdog_ms=0: the drives do not watch the master; they would stay enabled if serve died"
            );
        }
        let mut targets = [0; MAX_JOINTS];
        for (i, t) in targets.iter_mut().enumerate().take(dof) {
            *t = master.actual_counts(i).unwrap_or(0);
        }
        Ok(Self {
            master,
            epoch,
            dof,
            map,
            enable_on_start,
            polled: false,
            cycled: true,
            synced_this_tick: false,
            targets,
            events_seen: 0,
            first_event: None,
            first_fault: None,
            last_event: None,
        })
    }

    fn now(&self) -> Duration {
        self.epoch.elapsed()
    }

    fn arm_error(&self, e: Error) -> ArmError {
        let joint_of = |node: u8| {
            let c = self.master.config();
            c.nodes
                .iter()
                .position(|n| *n == node)
                .or_else(|| {
                    c.locked
                        .iter()
                        .position(|(n, _)| *n == node)
                        .map(|i| c.nodes.len() + i)
                })
                .unwrap_or(0)
        };
        match e {
            Error::Emergency { node, code, .. } => ArmError::DriveFault {
                joint: joint_of(node),
                code,
            },
            Error::DriveFault {
                node, statusword, ..
            } => ArmError::DriveFault {
                joint: joint_of(node),
                code: statusword,
            },
            Error::FollowingError { node, .. } => ArmError::DriveFault {
                joint: joint_of(node),
                code: 0x8611,
            },
            Error::EmergencyMalformed { node, .. } => ArmError::DriveFault {
                joint: joint_of(node),
                code: 0,
            },
            Error::MissedTpdo { node, .. }
            | Error::HeartbeatLost { node, .. }
            | Error::NotOperational { node, .. }
            | Error::NodeRebooted { node } => ArmError::NoResponse {
                joint: joint_of(node),
            },
            _ => ArmError::NoResponse { joint: 0 },
        }
    }

    /// One RPDO set and SYNC, at most once a tick (between two `actual` calls): a tick that
    /// already held the drives leaves the new targets for the next.
    fn send_cycle(&mut self, now: Duration, targets: Option<usize>) -> Result<(), Error> {
        if self.synced_this_tick {
            return self.master.fault().map_or(Ok(()), Err);
        }
        self.synced_this_tick = true;
        match targets {
            Some(n) => self.master.cycle(now, Some(&self.targets[..n])),
            None => self.master.cycle(now, None),
        }
    }

    fn drain_events(&mut self) {
        while let Some(e) = self.master.take_event() {
            self.events_seen += 1;
            self.first_event.get_or_insert(e);
            self.last_event = Some(e);
        }
        if let Some(f) = self.master.fault() {
            self.first_fault.get_or_insert(f);
        }
    }
}

impl ArmDriver for CanopenArmDriver {
    fn enable(&mut self) -> Result<(), ArmError> {
        if !self.polled && !self.enable_on_start {
            // An enable before the control loop's first tick is the loop's own at start,
            // not a client's: the drives wait for the client's command.
            return Ok(());
        }
        for (i, t) in self.targets.iter_mut().enumerate().take(self.dof) {
            if let Some(a) = self.master.actual_counts(i) {
                *t = a;
            }
        }
        self.master.enable().map_err(|e| self.arm_error(e))
    }

    fn disable(&mut self) -> Result<(), ArmError> {
        self.master.disable();
        let now = self.now();
        // Send the disable now: the loop may not cycle a disabled arm again.
        let _ = self.master.cycle(now, None);
        Ok(())
    }

    fn quick_stop(&mut self) -> Result<(), ArmError> {
        self.master.quick_stop();
        Ok(())
    }

    fn actual(&mut self) -> Result<JointVector, ArmError> {
        let now = self.now();
        self.polled = true;
        self.master.poll(now);
        self.synced_this_tick = false;
        if !self.cycled && self.master.is_running() {
            // No target last tick (disabled or stopped): keep SYNC and the TPDOs going.
            let _ = self.send_cycle(now, None);
        }
        self.cycled = false;
        self.drain_events();
        let mut q = JointVector::zeros();
        for i in 0..self.dof {
            match self.master.actual_counts(i) {
                Some(c) => q[i] = self.map.model_rad(i, c),
                None => return Err(ArmError::NoResponse { joint: i }),
            }
        }
        Ok(q)
    }

    fn cycle(&mut self, target: &JointVector, _dt_s: f64) -> Result<(), ArmError> {
        let now = self.now();
        self.cycled = true;
        if !target.iter().take(self.dof).all(|v| v.is_finite()) {
            let _ = self.send_cycle(now, None);
            return Err(ArmError::BadTarget);
        }
        if !self.master.is_enabled() {
            let _ = self.send_cycle(now, None);
            return Err(ArmError::NotEnabled);
        }
        for i in 0..self.dof {
            self.targets[i] = self.map.counts(i, target[i]);
        }
        let r = self.send_cycle(now, Some(self.dof));
        r.map_err(|e| self.arm_error(e))
    }

    fn status(&self) -> ArmStatus {
        ArmStatus {
            enabled: self.master.is_enabled(),
            faulted: self.master.fault().is_some() || self.master.any_drive_fault(),
        }
    }
}

impl Drop for CanopenArmDriver {
    fn drop(&mut self) {
        self.master.shutdown();
        self.drain_events();
        // Off the control path now: say what went wrong while running.
        if let (Some(first), Some(last)) = (self.first_event, self.last_event) {
            eprintln!(
                "dragteach: CANopen: {} error(s) while running ({} lost), the first: {first}; the last: {last}",
                self.events_seen,
                self.master.dropped_events()
            );
        }
        if let Some(f) = self.first_fault {
            eprintln!("dragteach: CANopen: the first fault that stopped the arm: {f}");
        }
        if self.master.skipped_syncs() > 0 {
            eprintln!(
                "dragteach: CANopen: {} SYNC(s) skipped (a tick less than half a period after the last)",
                self.master.skipped_syncs()
            );
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::{Arc, Mutex};

    use dragteach_canopen::cia402::DriveState;
    use dragteach_canopen::emulator::{EmulatedBus, EmulatedDrive, MemoryTransport, memory_pair};

    use super::*;

    fn config_of(text: &str) -> Result<MasterConfig> {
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

    /// Emulated drives stepped by a thread, as a bus would run beside the control loop.
    struct Drives {
        bus: Arc<Mutex<EmulatedBus<MemoryTransport>>>,
        stop: Arc<AtomicBool>,
        thread: Option<std::thread::JoinHandle<()>>,
    }

    impl Drives {
        fn start(drives: Vec<EmulatedDrive>, end: MemoryTransport) -> Self {
            let bus = Arc::new(Mutex::new(EmulatedBus::new(end, drives)));
            let stop = Arc::new(AtomicBool::new(false));
            let thread = {
                let (bus, stop) = (bus.clone(), stop.clone());
                std::thread::spawn(move || {
                    let epoch = Instant::now();
                    while !stop.load(Ordering::Relaxed) {
                        bus.lock().unwrap().step(epoch.elapsed());
                        std::thread::sleep(Duration::from_micros(200));
                    }
                })
            };
            Self {
                bus,
                stop,
                thread: Some(thread),
            }
        }

        fn state(&self, node: u8) -> DriveState {
            self.bus.lock().unwrap().drive(node).unwrap().state()
        }
    }

    impl Drop for Drives {
        fn drop(&mut self) {
            self.stop.store(true, Ordering::Relaxed);
            if let Some(t) = self.thread.take() {
                let _ = t.join();
            }
        }
    }

    const PERIOD: Duration = Duration::from_millis(3);

    fn ticks(arm: &mut CanopenArmDriver, n: usize, target: Option<&JointVector>) {
        for _ in 0..n {
            std::thread::sleep(PERIOD);
            let q = arm.actual().unwrap();
            if arm.status().enabled {
                let _ = arm.cycle(target.unwrap_or(&q), PERIOD.as_secs_f64());
            }
        }
    }

    #[test]
    fn a_tick_of_the_driver_allocates_nothing() {
        let (a, b) = memory_pair();
        let drives = Drives::start((3..=6).map(|n| EmulatedDrive::new(n, 0)).collect(), b);
        let mut config = MasterConfig::new(vec![3, 4, 5, 6], vec![]);
        config.period = PERIOD;
        config.max_missed_tpdo = 200;
        config.sync_window = Duration::from_millis(500);
        config.heartbeat_timeout = Duration::from_secs(2);
        config.watchdog_ms = 2_000;
        let mut arm =
            CanopenArmDriver::start(Box::new(a), config, 4, JointMap::identity(), false).unwrap();
        let _ = arm.actual().unwrap();
        arm.enable().unwrap();
        ticks(&mut arm, 30, None);
        assert!(arm.status().enabled);
        let mut target = arm.actual().unwrap();
        target[0] += 0.01;
        let (moved, n) = crate::serve::control_loop::tests::count_allocations(|| {
            for _ in 0..300 {
                std::thread::sleep(PERIOD);
                let _ = arm.actual();
                let _ = arm.cycle(&target, PERIOD.as_secs_f64());
            }
            arm.actual().map(|q| q[0])
        });
        assert_eq!(n, 0, "allocations in actual/cycle");
        assert!((moved.unwrap() - target[0]).abs() < 1e-3);
        drop(drives);
    }

    #[test]
    fn the_driver_enables_on_the_second_call_follows_and_stops_on_a_fault() {
        let (a, b) = memory_pair();
        let start = [10_000, -20_000, 30_000, 0];
        let drives = Drives::start(
            (3..=6)
                .zip(start)
                .map(|(n, p)| EmulatedDrive::new(n, p))
                .collect(),
            b,
        );
        let mut config = MasterConfig::new(vec![3, 4, 5, 6], vec![]);
        // Four modules at 500 kbit/s: 3 ms.
        config.period = PERIOD;
        // Loose windows: the test shares the machine with other builds.
        config.max_missed_tpdo = 200;
        config.sync_window = Duration::from_millis(500);
        config.heartbeat_timeout = Duration::from_secs(2);
        let mut map = JointMap::identity();
        // Joint 1 (node 4) turns the other way, 10° off the model's zero.
        map.sign[1] = -1.0;
        map.offset_rad[1] = 10f64.to_radians();
        let mut arm = CanopenArmDriver::start(Box::new(a), config, 4, map, false).unwrap();
        // The loop's enable at start, before its first tick, is ignored; a later one enables.
        arm.enable().unwrap();
        let q0 = arm.actual().unwrap();
        // Drive −20° = −(model) + 10°: the model's joint 1 is at 30°.
        assert!((q0[1] - 30f64.to_radians()).abs() < 1e-9, "{}", q0[1]);
        assert!((q0[0] - rad_from_counts(10_000)).abs() < 1e-9);

        ticks(&mut arm, 20, None);
        assert!(!arm.status().enabled);
        assert_eq!(drives.state(3), DriveState::SwitchOnDisabled);
        let mut target = q0;
        target[0] += 2f64.to_radians();
        target[1] += 1f64.to_radians();
        assert_eq!(arm.cycle(&target, 1e-3), Err(ArmError::NotEnabled));
        arm.enable().unwrap();
        ticks(&mut arm, 20, None);
        assert!(arm.status().enabled);
        assert_eq!(drives.state(6), DriveState::OperationEnabled);

        // One SYNC a tick, whether the tick holds (in `actual`) or sends targets.
        let syncs = arm.master.syncs();
        ticks(&mut arm, 200, Some(&target));
        assert_eq!(arm.master.syncs() - syncs, 200);
        let q = arm.actual().unwrap();
        assert!((q[0] - target[0]).abs() < 0.05f64.to_radians(), "{}", q[0]);
        assert!((q[1] - target[1]).abs() < 0.05f64.to_radians(), "{}", q[1]);
        // +1° on the model's joint 1 is −1° on its drive.
        let p4 = drives
            .bus
            .lock()
            .unwrap()
            .drive(4)
            .unwrap()
            .position_counts();
        assert!((p4 + 21_000).abs() < 50, "{p4}");

        let mut nan = target;
        nan[2] = f64::NAN;
        assert_eq!(arm.cycle(&nan, 1e-3), Err(ArmError::BadTarget));

        drives
            .bus
            .lock()
            .unwrap()
            .inject_fault(4, dragteach_canopen::emulator::EMCY_FOLLOWING_ERROR);
        ticks(&mut arm, 10, Some(&target));
        let s = arm.status();
        assert!(s.faulted && !s.enabled, "{s:?}");
        assert_eq!(drives.state(3), DriveState::QuickStopActive);
        assert_eq!(drives.state(4), DriveState::Fault);
        assert!(matches!(
            arm.last_event,
            Some(Error::Emergency { .. } | Error::DriveFault { .. })
        ));
        assert_eq!(
            arm.arm_error(Error::Emergency {
                node: 4,
                code: 0x8611,
                register: 1
            }),
            ArmError::DriveFault {
                joint: 1,
                code: 0x8611
            }
        );

        arm.disable().unwrap();
        drop(arm);
        std::thread::sleep(Duration::from_millis(10));
        assert_eq!(drives.state(3), DriveState::SwitchOnDisabled);
    }
}
