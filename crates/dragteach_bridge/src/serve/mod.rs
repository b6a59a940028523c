//! `dragteach serve`: the web page over HTTP, a WebSocket at `/ws`, the force sensor, the
//! 1 kHz control loop and the arm.
//!
//! Threads: the control loop (its own thread, see [`control_loop`]), the sensor reader (its
//! own thread, see [`dragteach_drivers::sensor::run`]), a forwarder that moves the loop's
//! state copies into a `tokio::sync::watch`, and a single-threaded tokio runtime on the
//! calling thread for HTTP, the WebSocket connections and a sensor's async I/O (the Modbus
//! driver's task). Commands reach the loop through a bounded channel the loop drains with
//! `try_recv`; the e-stop through an atomic counter the loop reads every tick, so that no
//! backlog in the queue can delay or refuse it. The loop never waits for the async side.

mod connection;
pub mod control_loop;
mod foxglove;
mod http;
mod options;
mod payload;
mod programs;
mod recordings;
pub mod stats;
pub mod stops;
#[cfg(feature = "zenoh")]
mod zenoh;

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, mpsc};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use axum::serve::ListenerExt;
use dragteach_core::{AdmittanceParams, Controller, Preset, Robot};
use dragteach_drivers::arm::ArmDriver;
use dragteach_drivers::sensor::{self, OpenedSensor, SensorCommand};
use dragteach_drivers::spec::DeviceSpec;
use dragteach_protocol::{ClientId, Limits, LoopStats};
use tokio::sync::watch;

use self::control_loop::{LoopCommand, LoopConfig, LoopIo, LoopSummary, Snapshot};
use self::options::Checked;
pub use self::options::{ServeOptions, ZenohOptions};
use crate::Error;
use crate::record::{
    self, AuditEntry, AuditKind, AuditQueue, RecordOptions, RecordStart, RecordSummary, Recorder,
};

/// What the connections share.
pub(crate) struct App {
    pub clock_start: Instant,
    pub token: String,
    pub loopback: bool,
    pub allow_origins: Vec<String>,
    pub web_dir: Option<PathBuf>,
    /// The robot's mesh files by the names its description gives (see `ServeOptions`).
    pub mesh_files: Vec<(String, Vec<u8>)>,
    pub commands: mpsc::SyncSender<LoopCommand>,
    /// E-stops pressed (see [`LoopIo::estop`]).
    pub estop: Arc<AtomicU64>,
    pub sensor_commands: mpsc::SyncSender<SensorCommand>,
    pub state: watch::Receiver<Option<Snapshot>>,
    pub controller_id: watch::Sender<Option<ClientId>>,
    /// The parameters in force, announced to every connection when they change.
    pub params: watch::Sender<AdmittanceParams>,
    pub next_client: AtomicU64,
    /// A copy of the loop's controller, used only to check parameters before they are sent.
    pub validator: Mutex<Controller>,
    pub robot: Robot,
    pub limits: Limits,
    pub period_s: f64,
    pub state_rate_hz: f64,
    pub deadman_s: f64,
    pub sensor_name: String,
    pub arm_name: String,
    pub recordings: recordings::Recordings,
    pub programs: programs::Programs,
    /// The payload taken off the sensor's samples, and its calibration.
    pub payloads: payload::Payloads,
    /// The audit trail's queue, while a session is recorded or viewed live.
    pub audit: Option<AuditQueue>,
    /// The live view's channels, until `serve` starts its server.
    pub foxglove: Option<Arc<::foxglove::Context>>,
}

impl App {
    /// Seconds on the bridge clock.
    pub fn now_s(&self) -> f64 {
        self.clock_start.elapsed().as_secs_f64()
    }

    /// Adds an entry to the audit trail, stamped now (without waiting: a full queue drops
    /// and counts it).
    pub fn audit(
        &self,
        kind: AuditKind,
        client: Option<ClientId>,
        what: &str,
        outcome: Option<Result<(), String>>,
        detail: Option<serde_json::Value>,
    ) {
        if let Some(queue) = &self.audit {
            let (accepted, why) = match outcome {
                Some(Ok(())) => (Some(true), None),
                Some(Err(why)) => (Some(false), Some(why)),
                None => (None, None),
            };
            queue.push(AuditEntry {
                t_s: self.now_s(),
                kind,
                client,
                what: what.to_owned(),
                accepted,
                why,
                detail,
            });
        }
    }
}

/// Runs `dragteach serve` until Ctrl-C (or SIGTERM); with `probe`, only says what the arm's
/// modules report.
pub fn run(robot: &Robot, args: &ServeOptions) -> Result<(), Error> {
    let checked = Checked::of(args)?;
    // The arm's spec, period and bus load are checked before anything is opened or sent.
    let arm_spec = device("--arm", DeviceSpec::parse(&args.arm))?;
    let mut arm_plan = device(
        "--arm",
        dragteach_drivers::arm::plan(&arm_spec, robot, checked.period),
    )?;
    // The arm's I/O threads carry its SYNCs: as real-time as the loop, just below it.
    arm_plan.set_io_priority(args.rt_priority.saturating_sub(1));
    if args.probe {
        for line in device("--arm", arm_plan.probe())? {
            println!("dragteach serve: {line}");
        }
        return Ok(());
    }
    // One source of truth for the period: the arm's, else --period-ms, else the preset's.
    let period = arm_plan.period().or(checked.period);
    let (controller, notes) = starting_controller(robot, args, period)?;
    let sensor_spec = device("--sensor", DeviceSpec::parse(&args.sensor))?;
    // The runtime of the HTTP and WebSocket connections; a sensor doing async I/O runs there.
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(start_error("async runtime"))?;
    let sensor = device("--sensor", sensor::open(&sensor_spec, runtime.handle()))?;
    let arm = device("--arm", arm_plan.open())?;

    let (threads, app) = start(robot, args, &checked, controller, sensor, arm)?;
    let served = runtime.block_on(serve(app, args, &checked, &notes));
    // The loop brings the arm to rest and the sensor thread ends while the runtime stops.
    threads.stop.store(true, Ordering::Relaxed);
    runtime.shutdown_timeout(Duration::from_millis(200));
    let (summary, recorded) = threads.join()?;
    report_end(&summary, args.stats);
    if let Some(r) = recorded {
        report_recording(&r);
    }
    served
}

/// What a device's spec or driver refused, said under its option.
fn device<T>(
    option: &'static str,
    result: Result<T, dragteach_drivers::Error>,
) -> Result<T, Error> {
    result.map_err(|source| Error::Device { option, source })
}

fn start_error(what: &'static str) -> impl FnOnce(std::io::Error) -> Error {
    move |source| Error::Start { what, source }
}

/// The controller at start: the preset's parameters at the loop's period, fitted to the
/// safety configuration; and what serve says about the configuration once it listens.
fn starting_controller(
    robot: &Robot,
    args: &ServeOptions,
    period: Option<Duration>,
) -> Result<(Controller, Vec<String>), Error> {
    let preset = Preset::from_name(&args.preset).unwrap_or(Preset::Default);
    let mut params = preset.params();
    if let Some(p) = period {
        params.period_s = p.as_secs_f64();
    }
    let safety = crate::safety::load(args.safety.as_deref())?;
    let mut notes = Vec::new();
    if let Some(path) = &args.safety {
        notes.push(format!(
            "{}: speed cap {} m/s, {} zone(s)",
            path.display(),
            safety.ceilings.speed_cap_m_per_s,
            safety.zone_specs().len()
        ));
    }
    notes.extend(crate::safety::fit(&safety, &mut params));
    let controller =
        Controller::with_safety(robot.clone(), params, safety).map_err(Error::Controller)?;
    Ok((controller, notes))
}

/// The threads beside the async side: the sensor reader, the control loop and the
/// forwarder of its state copies; `stop` ends them.
struct Threads {
    stop: Arc<AtomicBool>,
    sensor: JoinHandle<()>,
    control: JoinHandle<LoopSummary>,
    forwarder: JoinHandle<()>,
    recorder: Option<Recorder>,
}

impl Threads {
    /// Waits for the threads (set `stop` first); what the loop and the recording report.
    fn join(self) -> Result<(LoopSummary, Option<RecordSummary>), Error> {
        let summary = self.control.join().map_err(|_| Error::LoopPanicked)?;
        let _ = self.sensor.join();
        let _ = self.forwarder.join();
        // It ends once the loop's queue is gone, after the last file is ended.
        let recorded = self.recorder.map(Recorder::join);
        Ok((summary, recorded))
    }
}

/// What serve says of the recording at the end.
fn report_recording(r: &RecordSummary) {
    for f in &r.files {
        println!("dragteach serve: recorded {}", f.display());
    }
    if !r.files.is_empty() || r.fault.is_some() {
        println!(
            "dragteach serve: recording: {} ticks, {} audit entries, {} bytes, {} dropped",
            r.ticks, r.audit, r.bytes, r.dropped
        );
    }
    if let Some(fault) = &r.fault {
        println!("dragteach serve: FAULT: {fault}");
    }
}

/// The recording thread, the loop's and the sessions' ends of its queues, and the live
/// view's channels.
struct Recording {
    recorder: Recorder,
    ticks: record::TickQueue,
    audit: AuditQueue,
    foxglove: Option<Arc<::foxglove::Context>>,
}

/// The recording of a session recorded (`--record`) or viewed live (`--foxglove`); `None`
/// for neither.
fn start_recording(
    robot: &Robot,
    args: &ServeOptions,
    params: &AdmittanceParams,
    clock_start: Instant,
    live_period_s: f64,
) -> Result<Option<Recording>, Error> {
    if args.record.is_none() && args.foxglove.is_none() && args.zenoh.is_none() {
        return Ok(None);
    }
    // A bad Zenoh configuration is said before anything starts.
    #[cfg(feature = "zenoh")]
    let zenoh_start = args
        .zenoh
        .as_ref()
        .map(|z| zenoh::prepare(z, robot.name()))
        .transpose()?;
    #[cfg(not(feature = "zenoh"))]
    if args.zenoh.is_some() {
        return Err(Error::ZenohNotBuilt);
    }
    let start_unix_ns =
        record::unix_now_ns().saturating_sub(clock_start.elapsed().as_nanos() as u64);
    let files = match &args.record {
        Some(dir) => Some(
            record::session_files(
                &RecordOptions {
                    dir: dir.clone(),
                    max_file_bytes: args.record_rotate_mb.saturating_mul(1 << 20),
                    max_file_s: args.record_rotate_min * 60.0,
                },
                start_unix_ns,
            )
            .map_err(Error::Record)?,
        ),
        None => None,
    };
    let context = args.foxglove.map(|_| ::foxglove::Context::new());
    let mut live: Vec<Box<dyn record::LiveSink>> = Vec::new();
    if let Some(c) = &context {
        live.push(Box::new(
            foxglove::Live::new(c, live_period_s).map_err(Error::Record)?,
        ));
    }
    let encoder = record::topics::Encoder::new(robot, start_unix_ns).map_err(Error::Record)?;
    #[cfg(feature = "zenoh")]
    if let Some((config, name)) = zenoh_start {
        let sink = zenoh::ZenohSink::open(config, &name, &encoder, live_period_s)?;
        println!(
            "dragteach serve: Zenoh dragteach/{name}/ (joint_states, wrench, robot_description, \
             state, audit), session {}",
            sink.id()
        );
        live.push(Box::new(sink));
    }
    let (ticks, tick_rx) = record::tick_queue(record::TICK_QUEUE);
    let (audit, audit_rx) = record::audit_queue(record::AUDIT_QUEUE);
    let preamble = vec![AuditEntry {
        t_s: 0.0,
        kind: AuditKind::Params,
        client: None,
        what: "start".to_owned(),
        accepted: None,
        why: None,
        detail: serde_json::to_value(dragteach_protocol::Params::from(params.clone())).ok(),
    }];
    let recorder = record::spawn(RecordStart {
        encoder,
        files,
        live,
        ticks_dropped: ticks.counter(),
        ticks: tick_rx,
        audit_dropped: audit.counter(),
        audit: audit_rx,
        preamble,
    })
    .map_err(Error::Record)?;
    Ok(Some(Recording {
        recorder,
        ticks,
        audit,
        foxglove: context,
    }))
}

/// Starts the sensor thread, the control thread (after the real-time set-up of the process)
/// and the forwarder; what the connections share.
fn start(
    robot: &Robot,
    args: &ServeOptions,
    checked: &Checked,
    controller: Controller,
    sensor: OpenedSensor,
    arm: Box<dyn ArmDriver>,
) -> Result<(Threads, Arc<App>), Error> {
    let clock_start = Instant::now();
    let stop = Arc::new(AtomicBool::new(false));
    let estop = Arc::new(AtomicU64::new(0));
    let (cmd_tx, cmd_rx) = mpsc::sync_channel::<LoopCommand>(64);
    let (sensor_tx, sensor_rx) = mpsc::sync_channel(64);
    let (sensor_cmd_tx, sensor_cmd_rx) = mpsc::sync_channel(4);
    let (snap_tx, snap_rx) = mpsc::sync_channel::<Snapshot>(16);
    let (retired_tx, retired_rx) = mpsc::sync_channel(4);
    let (state_tx, state_rx) = watch::channel(None);

    let sensor_frame = sensor.frame;
    let sensor_axes = sensor.axes;
    let tool_orientation = sensor.tool_orientation.clone();
    let sensor_thread = {
        let stop = stop.clone();
        std::thread::Builder::new()
            .name("sensor".into())
            .spawn(move || sensor::run(sensor, clock_start, sensor_tx, sensor_cmd_rx, stop))
            .map_err(start_error("sensor thread"))?
    };
    let params = controller.params().clone();
    let config = LoopConfig {
        period: Duration::from_secs_f64(params.period_s),
        spin: Duration::from_micros(checked.spin_us),
        publish_every: ((1.0 / params.period_s) / args.state_rate_hz)
            .round()
            .max(1.0) as u32,
        deadman_s: args.deadman_s,
        sensor_frame,
        tool_orientation,
    };
    let validator = Mutex::new(controller.clone());
    let (recorder, record_ticks, audit, foxglove_context) =
        match start_recording(robot, args, &params, clock_start, 1.0 / args.state_rate_hz)? {
            Some(r) => (Some(r.recorder), Some(r.ticks), Some(r.audit), r.foxglove),
            None => (None, None, None, None),
        };
    if args.no_rt {
        println!("dragteach serve: --no-rt: normal priority, memory not locked, no spin");
    } else if checked.rt_priority > 0 {
        match dragteach_drivers::realtime::lock_memory() {
            Ok(()) => println!("dragteach serve: memory locked (no page faults in the loop)"),
            Err(e) => eprintln!("dragteach: memory not locked ({e})"),
        }
    }
    let io = LoopIo {
        commands: cmd_rx,
        sensor: sensor_rx,
        snapshots: snap_tx,
        retired: retired_tx,
        stop: stop.clone(),
        estop: estop.clone(),
        record: record_ticks,
    };
    let control = control_loop::spawn(
        controller,
        arm,
        config.clone(),
        clock_start,
        io,
        checked.rt_priority,
    )
    .map_err(start_error("control thread"))?;
    // The forwarder ends when the loop drops its sender.
    let forwarder = std::thread::Builder::new()
        .name("state".into())
        .spawn(move || {
            for snap in snap_rx {
                state_tx.send_replace(Some(snap));
                // The program runs the loop has done with are freed here, not in the loop.
                while retired_rx.try_recv().is_ok() {}
            }
        })
        .map_err(start_error("state thread"))?;

    let app = Arc::new(App {
        clock_start,
        token: checked.token.clone(),
        loopback: args.listen.ip().is_loopback(),
        allow_origins: args.allow_origin.clone(),
        web_dir: checked.web_dir.clone(),
        mesh_files: args.mesh_files.clone(),
        commands: cmd_tx,
        estop,
        sensor_commands: sensor_cmd_tx,
        state: state_rx,
        controller_id: watch::channel(None).0,
        params: watch::channel(params.clone()).0,
        next_client: AtomicU64::new(1),
        validator,
        robot: robot.clone(),
        limits: Limits {
            min_rad: robot.to_vec(robot.min()),
            max_rad: robot.to_vec(robot.max()),
            max_velocity_rad_per_s: robot.to_vec(robot.max_velocity()),
            max_acceleration_rad_per_s2: robot.to_vec(robot.max_acceleration()),
        },
        period_s: params.period_s,
        state_rate_hz: 1.0 / (params.period_s * f64::from(config.publish_every)),
        deadman_s: args.deadman_s,
        sensor_name: args.sensor.clone(),
        arm_name: args.arm.clone(),
        // Every state message is a sample: at most one per half a state period.
        programs: programs::Programs::default(),
        payloads: payload::Payloads::new(robot.payload().copied(), sensor_frame, sensor_axes),
        recordings: recordings::Recordings::new(
            0.5 * params.period_s * f64::from(config.publish_every),
        ),
        audit,
        foxglove: foxglove_context,
    });
    let threads = Threads {
        stop,
        sensor: sensor_thread,
        control,
        forwarder,
        recorder,
    };
    Ok((threads, app))
}

/// What serve says at the end: how the arm stopped, and with `--stats` the loop's figures.
fn report_end(summary: &LoopSummary, stats: bool) {
    println!(
        "dragteach serve: arm {} and {}",
        if summary.rested {
            "came to rest"
        } else {
            "did not settle in time"
        },
        if summary.disabled {
            "was disabled"
        } else {
            "could NOT be disabled"
        }
    );
    if stats {
        println!(
            "stats total: duration_s={:.1} {} max_lateness_us={:.0}",
            summary.duration_s,
            stats_line(&summary.stats),
            summary.max_lateness_us
        );
    }
}

fn stats_line(s: &LoopStats) -> String {
    format!(
        "cycles={} jitter_us p50={:.0} p99={:.0} max={:.0} missed={} overruns_2ms={} tick_us p50={:.1} p99={:.1} max={:.1}",
        s.cycles,
        s.jitter_p50_us,
        s.jitter_p99_us,
        s.jitter_max_us,
        s.missed_cycles,
        s.overruns_2ms,
        s.tick_cost_p50_us,
        s.tick_cost_p99_us,
        s.tick_cost_max_us
    )
}

async fn serve(
    app: Arc<App>,
    args: &ServeOptions,
    checked: &Checked,
    safety_notes: &[String],
) -> Result<(), Error> {
    let listener = tokio::net::TcpListener::bind(args.listen)
        .await
        .map_err(|source| Error::Listen {
            addr: args.listen,
            source,
        })?;
    let addr = listener.local_addr().map_err(Error::LocalAddr)?;
    let token = &checked.token;
    println!("dragteach serve: listening on http://{addr}/");
    // The page connects to the bridge named by `bridge=` and commands with `token=`.
    if checked.generated {
        println!("dragteach serve: open http://{addr}/?bridge=ws://{addr}/ws&token={token}");
        println!("dragteach serve: WebSocket ws://{addr}/ws?token={token}");
    } else {
        println!(
            "dragteach serve: open http://{addr}/?bridge=ws://{addr}/ws&token=… (the --token)"
        );
        println!("dragteach serve: WebSocket ws://{addr}/ws (token from --token)");
    }
    if !app.loopback {
        println!("dragteach serve: not on loopback: every connection needs the token");
    }
    for note in safety_notes {
        println!("dragteach serve: safety: {note}");
    }
    if let (Some(fox), Some(context)) = (args.foxglove, app.foxglove.clone()) {
        let at = foxglove::start(app.clone(), fox, context).await?;
        // Off loopback the token is part of the URL: print it only where it was made here.
        let ws = if fox.ip().is_loopback() {
            format!("ws://{at}")
        } else if checked.generated {
            format!("ws://{at}/?token={token}")
        } else {
            format!("ws://{at}/?token=… (the --token)")
        };
        println!("dragteach serve: Foxglove {ws}");
        println!(
            "dragteach serve: open in Foxglove {}",
            foxglove::app_url(&ws)
        );
    }
    match &args.record {
        Some(dir) => println!("dragteach serve: recording MCAP into {}", dir.display()),
        None => println!("dragteach serve: not recording (--no-record)"),
    }
    match &app.web_dir {
        Some(d) => println!("dragteach serve: web page from {}", d.display()),
        None => println!("dragteach serve: no web page built; serving a status page"),
    }
    if args.stats {
        let mut state = app.state.clone();
        tokio::spawn(async move {
            let mut tick = tokio::time::interval(Duration::from_secs(1));
            tick.tick().await;
            loop {
                tick.tick().await;
                let snap = *state.borrow_and_update();
                if let Some(s) = snap {
                    println!(
                        "stats t_s={:.1} {} sensor_hz={:.1}",
                        s.t_s,
                        stats_line(&s.loop_stats),
                        s.sensor_rate_hz
                    );
                }
            }
        });
    }
    tokio::spawn(recordings::record_task(app.clone()));
    let router = http::router(app);
    // Small frames at 200 Hz: send each at once instead of waiting for the peer's ACK.
    let listener = listener.tap_io(|tcp| {
        let _ = tcp.set_nodelay(true);
    });
    let server = axum::serve(
        listener,
        router.into_make_service_with_connect_info::<SocketAddr>(),
    );
    tokio::select! {
        r = server => r.map_err(Error::Http)?,
        r = shutdown_signal() => r?,
    }
    println!("dragteach serve: stopping");
    Ok(())
}

async fn shutdown_signal() -> Result<(), Error> {
    let signal_error = |signal| move |source| Error::Signal { signal, source };
    let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
        .map_err(signal_error("SIGTERM"))?;
    tokio::select! {
        r = tokio::signal::ctrl_c() => r.map_err(signal_error("Ctrl-C"))?,
        _ = term.recv() => {}
    }
    Ok(())
}
