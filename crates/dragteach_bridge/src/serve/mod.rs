//! `dragteach serve`: the web page over HTTP, a WebSocket at `/ws`, the force sensor, the
//! 1 kHz control loop and the arm.
//!
//! Threads: the control loop (its own thread, see [`control_loop`]), the sensor reader (its
//! own thread, see [`dragteach_drivers::sensor::run`]), a forwarder that moves the loop's state copies
//! into a `tokio::sync::watch`, and a single-threaded tokio runtime for HTTP and WebSocket
//! sessions (and a sensor's async I/O: the Modbus driver's task). Commands reach the loop through a bounded channel the loop drains with
//! `try_recv`; the e-stop through an atomic counter the loop reads every tick, so that no
//! backlog in the queue can delay or refuse it. The loop never waits for the async side.

pub mod control_loop;
mod http;
mod session;
pub mod stats;
pub mod stops;
mod teach;

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, mpsc};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use axum::serve::ListenerExt;
use dragteach_core::{AdmittanceParams, Controller, Preset, Robot};
use dragteach_protocol::{ClientId, Limits, LoopStats};
use tokio::sync::watch;

use self::control_loop::{LoopCommand, LoopConfig, LoopIo, Snapshot};
use dragteach_drivers::sensor::{self, SensorCommand};
use dragteach_drivers::spec::DeviceSpec;

/// How `dragteach serve` runs: the command line's options, checked by [`run`].
#[derive(Debug, Clone)]
pub struct ServeOptions {
    /// Address to listen on. A non-loopback address requires the token for everything.
    pub listen: SocketAddr,
    /// The force sensor's device spec.
    pub sensor: String,
    /// The arm's device spec.
    pub arm: String,
    /// The control period, ms, if the command line gives one.
    pub period_ms: Option<f64>,
    /// Print what the arm's modules report and return, enabling nothing.
    pub probe: bool,
    /// The token clients must give to command; a random one (printed) when `None`.
    pub token: Option<String>,
    /// Directory of the built web page; `web/dist` when it exists, else a status page.
    pub web_dir: Option<PathBuf>,
    /// Print loop timing every second, and a summary at the end.
    pub stats: bool,
    /// Other origins allowed to open the WebSocket.
    pub allow_origin: Vec<String>,
    /// Parameter preset at start (`default`, `paper`).
    pub preset: String,
    /// The safety configuration's file, if any.
    pub safety: Option<PathBuf>,
    /// The loop sleeps until this long before each deadline, then yields until it, µs.
    pub spin_us: u64,
    /// SCHED_FIFO priority of the control thread (0: normal scheduling, nothing locked).
    pub rt_priority: u8,
    /// No real-time measures (the same as `rt_priority` 0 and `spin_us` 0).
    pub no_rt: bool,
    /// Rate of `state` messages, Hz.
    pub state_rate_hz: f64,
    /// A virtual force not refreshed for this long is dropped (deadman), seconds.
    pub deadman_s: f64,
}

/// What the sessions share.
pub(crate) struct App {
    pub clock_start: Instant,
    pub token: String,
    pub loopback: bool,
    pub allow_origins: Vec<String>,
    pub web_dir: Option<PathBuf>,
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
    pub teach: teach::Teach,
}

impl App {
    /// Seconds on the bridge clock.
    pub fn now_s(&self) -> f64 {
        self.clock_start.elapsed().as_secs_f64()
    }
}

fn random_token() -> Result<String> {
    let mut bytes = [0u8; 16];
    getrandom::fill(&mut bytes).map_err(|e| anyhow::anyhow!("no randomness for a token: {e}"))?;
    Ok(bytes.iter().map(|b| format!("{b:02x}")).collect())
}

/// Runs `dragteach serve` until Ctrl-C (or SIGTERM).
pub fn run(robot: &Robot, args: &ServeOptions) -> Result<()> {
    if !(args.state_rate_hz >= 1.0 && args.state_rate_hz <= 1000.0) {
        bail!("--state-rate-hz must be in [1, 1000]");
    }
    if !(args.deadman_s > 0.0 && args.deadman_s <= 5.0) {
        bail!("--deadman-s must be in (0, 5]");
    }
    if args.rt_priority > 99 {
        bail!("--rt-priority must be in [0, 99]");
    }
    if args.spin_us > 900 {
        bail!("--spin-us must be at most 900");
    }
    let (rt_priority, spin_us) = if args.no_rt {
        (0, 0)
    } else {
        (args.rt_priority, args.spin_us)
    };
    let (token, generated) = match &args.token {
        Some(t) if t.trim().is_empty() => bail!("--token must not be empty"),
        Some(t) => (t.clone(), false),
        None => (random_token()?, true),
    };
    let web_dir = match &args.web_dir {
        Some(d) if !d.is_dir() => bail!("--web-dir {} is not a directory", d.display()),
        Some(d) => Some(d.clone()),
        None => Some(PathBuf::from("web/dist")).filter(|d| d.is_dir()),
    };
    let cli_period = match args.period_ms {
        Some(ms) if !(0.1..=100.0).contains(&ms) => bail!("--period-ms must be in [0.1, 100]"),
        Some(ms) => Some(Duration::from_micros((ms * 1000.0).round() as u64)),
        None => None,
    };
    // The arm's spec, period and bus load are checked before anything is opened or sent.
    let arm_spec = DeviceSpec::parse(&args.arm).context("--arm")?;
    let mut arm_plan =
        dragteach_drivers::arm::plan(&arm_spec, robot, cli_period).context("--arm")?;
    // The arm's I/O threads carry its SYNCs: as real-time as the loop, just below it.
    arm_plan.set_io_priority(args.rt_priority.saturating_sub(1));
    if args.probe {
        for line in arm_plan.probe().context("--arm")? {
            println!("dragteach serve: {line}");
        }
        return Ok(());
    }
    let preset = Preset::from_name(&args.preset).unwrap_or(Preset::Default);
    let mut params = preset.params();
    // One source of truth for the period: the arm's, else --period-ms, else the preset's.
    if let Some(p) = arm_plan.period().or(cli_period) {
        params.period_s = p.as_secs_f64();
    }
    let safety = crate::safety::load(args.safety.as_deref())?;
    // Said once the server listens, with the rest of what it tells at start.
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
    let controller = Controller::with_safety(robot.clone(), params.clone(), safety)
        .context("controller parameters")?;

    let sensor_spec = DeviceSpec::parse(&args.sensor).context("--sensor")?;
    // The runtime of the HTTP and WebSocket sessions; a sensor doing async I/O runs there.
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the async runtime")?;
    let opened = sensor::open(&sensor_spec, runtime.handle()).context("--sensor")?;
    let sensor_frame = opened.frame;
    let arm = arm_plan.open().context("--arm")?;

    let clock_start = Instant::now();
    let stop = Arc::new(AtomicBool::new(false));
    let estop = Arc::new(AtomicU64::new(0));
    let (cmd_tx, cmd_rx) = mpsc::sync_channel::<LoopCommand>(64);
    let (sensor_tx, sensor_rx) = mpsc::sync_channel(64);
    let (sensor_cmd_tx, sensor_cmd_rx) = mpsc::sync_channel(4);
    let (snap_tx, snap_rx) = mpsc::sync_channel::<Snapshot>(16);
    let (state_tx, state_rx) = watch::channel(None);

    let sensor_thread = {
        let stop = stop.clone();
        std::thread::Builder::new()
            .name("sensor".into())
            .spawn(move || sensor::run(opened, clock_start, sensor_tx, sensor_cmd_rx, stop))
            .context("starting the sensor thread")?
    };
    let period = Duration::from_secs_f64(params.period_s);
    let config = LoopConfig {
        period,
        spin: Duration::from_micros(spin_us),
        publish_every: ((1.0 / params.period_s) / args.state_rate_hz)
            .round()
            .max(1.0) as u32,
        deadman_s: args.deadman_s,
        sensor_frame,
    };
    let validator = Mutex::new(controller.clone());
    if args.no_rt {
        println!("dragteach serve: --no-rt: normal priority, memory not locked, no spin");
    } else if rt_priority > 0 {
        match dragteach_drivers::realtime::lock_memory() {
            Ok(()) => println!("dragteach serve: memory locked (no page faults in the loop)"),
            Err(e) => eprintln!("dragteach: memory not locked ({e})"),
        }
    }
    let io = LoopIo {
        commands: cmd_rx,
        sensor: sensor_rx,
        snapshots: snap_tx,
        stop: stop.clone(),
        estop: estop.clone(),
    };
    let loop_thread = control_loop::spawn(
        controller,
        arm,
        config.clone(),
        clock_start,
        io,
        rt_priority,
    )
    .context("starting the control thread")?;
    // The forwarder ends when the loop drops its sender.
    let forwarder = std::thread::Builder::new()
        .name("state".into())
        .spawn(move || {
            for snap in snap_rx {
                state_tx.send_replace(Some(snap));
            }
        })
        .context("starting the state thread")?;

    let app = Arc::new(App {
        clock_start,
        token: token.clone(),
        loopback: args.listen.ip().is_loopback(),
        allow_origins: args.allow_origin.clone(),
        web_dir,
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
        teach: teach::Teach::default(),
    });

    let served = runtime.block_on(serve(app.clone(), args, &token, generated, &notes));
    // The loop brings the arm to rest and the sensor thread ends while the runtime stops.
    stop.store(true, Ordering::Relaxed);
    runtime.shutdown_timeout(Duration::from_millis(200));

    let summary = loop_thread
        .join()
        .map_err(|_| anyhow::anyhow!("the control thread panicked"))?;
    let _ = sensor_thread.join();
    let _ = forwarder.join();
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
    if args.stats {
        println!(
            "stats total: duration_s={:.1} {} max_lateness_us={:.0}",
            summary.duration_s,
            stats_line(&summary.stats),
            summary.max_lateness_us
        );
    }
    served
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
    token: &str,
    generated: bool,
    safety_notes: &[String],
) -> Result<()> {
    let listener = tokio::net::TcpListener::bind(args.listen)
        .await
        .with_context(|| format!("listening on {}", args.listen))?;
    let addr = listener.local_addr()?;
    println!("dragteach serve: listening on http://{addr}/");
    // The page connects to the bridge named by `bridge=` and commands with `token=`.
    if generated {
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
    tokio::spawn(teach::record_task(app.clone()));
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
        r = server => r.context("HTTP server")?,
        r = shutdown_signal() => r?,
    }
    println!("dragteach serve: stopping");
    Ok(())
}

async fn shutdown_signal() -> Result<()> {
    let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
        .context("SIGTERM handler")?;
    tokio::select! {
        r = tokio::signal::ctrl_c() => r.context("Ctrl-C handler")?,
        _ = term.recv() => {}
    }
    Ok(())
}
