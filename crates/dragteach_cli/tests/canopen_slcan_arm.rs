//! End-to-end tests of `dragteach serve --arm slcan:…` with six emulated CiA 402 drives (four
//! driven, two locked) behind an emulated SLCAN adapter on a pseudo-terminal: the drives
//! written with the master ([`EmulatedDrive`]) and the model written from the standard's
//! tables ([`StandardDrive`]).

#![allow(clippy::unwrap_used)] // a test fails loudly on a surprise

mod support;

use std::io::{Read, Write};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use dragteach_canopen::CanFrame;
use dragteach_canopen::CanTransport;
use dragteach_canopen::cia402::{DriveState, counts_from_rad, rad_from_counts};
use dragteach_canopen::emulator::{
    Device, EMCY_FOLLOWING_ERROR, EmulatedBus, EmulatedDrive, MemoryTransport, memory_pair,
};
use dragteach_canopen::slcan::{self, Decoder, Event};
use dragteach_canopen::standard_drive::{LogEvent, StandardDrive};
use dragteach_core::Robot;
use dragteach_protocol::{ClientMessage, Mode};
use serialport::{SerialPort, TTYPort};
use support::{Client, Server, TOKEN, interrupt};

const DRIVEN: [u8; 4] = [3, 4, 5, 6];
const LOCKED: [u8; 2] = [7, 8];

type Bus<D> = Arc<Mutex<EmulatedBus<MemoryTransport, D>>>;

/// An SLCAN adapter with drives behind it, on the far end of a pseudo-terminal.
struct Adapter<D = EmulatedDrive> {
    path: String,
    bus: Bus<D>,
    malformed_sent: Arc<Mutex<u32>>,
    /// Bytes the host wrote to the adapter.
    received: Arc<AtomicU64>,
    /// Every SLCAN command letter the host sent (`C`, `S`, `O`), in order.
    commands: Arc<Mutex<Vec<u8>>>,
    epoch: Instant,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
    _slave: TTYPort,
}

impl<D: Device + Send + 'static> Adapter<D> {
    fn start(drives: Vec<D>) -> Self {
        Self::start_with(drives, true)
    }

    /// `garbage`: a malformed line every 100 ms.
    fn start_with(drives: Vec<D>, garbage: bool) -> Self {
        let (mut pty, slave) = TTYPort::pair().unwrap();
        pty.set_timeout(Duration::from_millis(1)).unwrap();
        let path = slave.name().unwrap();
        let (mut host_end, drives_end) = memory_pair();
        let mut emulated = EmulatedBus::new(drives_end, drives);
        emulated.record = true;
        let bus: Bus<D> = Arc::new(Mutex::new(emulated));
        let stop = Arc::new(AtomicBool::new(false));
        let malformed_sent = Arc::new(Mutex::new(0));
        let received = Arc::new(AtomicU64::new(0));
        let commands = Arc::new(Mutex::new(Vec::new()));
        let epoch = Instant::now();
        let thread = {
            let (bus, stop, malformed_sent) = (bus.clone(), stop.clone(), malformed_sent.clone());
            let (received, commands) = (received.clone(), commands.clone());
            std::thread::spawn(move || {
                let mut decoder = Decoder::new();
                let mut buf = [0u8; 1024];
                let mut out = Vec::new();
                let mut last_garbage = Instant::now();
                while !stop.load(Ordering::Relaxed) {
                    let n = match pty.read(&mut buf) {
                        Ok(n) => n,
                        Err(e) if e.kind() == std::io::ErrorKind::TimedOut => 0,
                        Err(_) => return,
                    };
                    received.fetch_add(n as u64, Ordering::Relaxed);
                    out.clear();
                    decoder.feed(&buf[..n], |ev| match ev {
                        Ok(Event::Frame(f)) => host_end.send(&f).unwrap(),
                        Ok(e @ (Event::Open | Event::Close | Event::SetBitrate(_))) => {
                            commands.lock().unwrap().push(match e {
                                Event::Open => b'O',
                                Event::Close => b'C',
                                _ => b'S',
                            });
                            out.push(slcan::OK);
                        }
                        Ok(Event::Ok) => {}
                        Err(_) => out.push(slcan::BEL),
                    });
                    bus.lock().unwrap().step(epoch.elapsed());
                    while let Some(f) = host_end.try_recv().unwrap() {
                        let mut text = [0; slcan::MAX_ENCODED];
                        let k = slcan::encode(&f, &mut text);
                        out.extend_from_slice(&text[..k]);
                    }
                    // A malformed line now and then: the driver must report it and go on.
                    if garbage && last_garbage.elapsed() > Duration::from_millis(100) {
                        last_garbage = Instant::now();
                        out.extend_from_slice(b"t18X6ZZ\r");
                        *malformed_sent.lock().unwrap() += 1;
                    }
                    if !out.is_empty() && pty.write_all(&out).is_err() {
                        return;
                    }
                }
            })
        };
        Self {
            path,
            bus,
            malformed_sent,
            received,
            commands,
            epoch,
            stop,
            thread: Some(thread),
            _slave: slave,
        }
    }

    fn with<R>(&self, f: impl FnOnce(&mut EmulatedBus<MemoryTransport, D>) -> R) -> R {
        f(&mut self.bus.lock().unwrap())
    }

    /// The bus's clock.
    fn now(&self) -> Duration {
        self.epoch.elapsed()
    }

    /// The frames the host sent.
    fn seen(&self) -> Vec<CanFrame> {
        self.with(|b| b.seen.clone())
    }

    fn positions(&self) -> Vec<i32> {
        self.with(|b| {
            DRIVEN
                .iter()
                .map(|n| b.drive(*n).unwrap().position())
                .collect()
        })
    }

    fn states(&self) -> Vec<(u8, DriveState)> {
        self.with(|b| {
            b.drives
                .iter()
                .map(|d| (d.node(), d.power_state()))
                .collect()
        })
    }
}

impl<D> Drop for Adapter<D> {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Polls `cond` until it holds; fails after the tests' generous wait.
fn wait_until(what: &str, cond: impl Fn() -> bool) {
    let deadline = Instant::now() + support::WAIT;
    while !cond() {
        assert!(Instant::now() < deadline, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[tokio::test(flavor = "current_thread")]
async fn enable_drag_and_a_drive_fault_stops_every_module() {
    let robot = Robot::paper_arm();
    let home = robot.home();
    let mut drives: Vec<EmulatedDrive> = DRIVEN
        .iter()
        .enumerate()
        .map(|(i, n)| EmulatedDrive::new(*n, counts_from_rad(home[i])))
        .collect();
    drives.push(EmulatedDrive::new(7, 0));
    drives.push(EmulatedDrive::new(8, 0));
    // A drive without a heartbeat producer: the SDO abort is reported, start-up goes on.
    drives[3].refuse.push((0x1017, 0, 0x0609_0030));
    let adapter = Adapter::start(drives);
    // Generous TPDO and SYNC windows: the pseudo-terminal and the emulator thread share two
    // loaded cores with the build; on a real bus the defaults (3 cycles, 20 ms) apply.
    let spec = format!(
        "slcan:{}?bitrate=1000000&nodes=3,4,5,6&locked=7:0,8:0&missed=200&sync_window_ms=500&heartbeat_timeout_ms=2000&watchdog_ms=2000",
        adapter.path
    );
    let mut server = Server::start(&[
        "--arm",
        &spec,
        "--spin-us",
        "0",
        "--rt-priority",
        "0",
        "--stats",
    ]);
    let mut c = Client::connect(&server.ws_url(Some(TOKEN))).await;
    assert_eq!(c.hello.arm, spec);

    // Configured and cycling, but not enabled until the client says so.
    c.wait_state("disabled at start", None, |s| s.mode == Mode::Disabled)
        .await;
    for (node, state) in adapter.states() {
        assert_eq!(state, DriveState::SwitchOnDisabled, "node {node}");
    }
    adapter.with(|b| {
        for d in &b.drives {
            assert_eq!(d.mode(), 8, "node {}: cyclic synchronous position", d.node);
            assert!(d.syncs > 0);
        }
    });
    let start_counts = adapter.positions();

    // The explicit enable: `reset` from the controlling client.
    c.send(&ClientMessage::Reset {}).await;
    let enabled = c
        .wait_state("enabled", None, |s| s.mode == Mode::Guiding)
        .await;
    for (node, state) in adapter.states() {
        assert_eq!(state, DriveState::OperationEnabled, "node {node}");
    }
    // Enabling holds the actual position: no jump (the controller's null-space motion may
    // have begun, slowly, by the time this state was sampled).
    for (i, q) in enabled.q_rad.iter().enumerate() {
        assert!(
            (q - rad_from_counts(start_counts[i])).abs() < 0.01,
            "joint {i}: {q} vs the drive's {}",
            start_counts[i]
        );
    }

    // Drag: the emulated joints move, and the state reports what the drives report.
    let push = ClientMessage::VirtualForce {
        force_n: [0.0, 15.0, 0.0],
        torque_n_m: None,
    };
    let moved = c
        .wait_state("3 cm along +y", Some(&push), |s| {
            s.position_m[1] - enabled.position_m[1] > 0.03
        })
        .await;
    let now_counts = adapter.positions();
    let max_move = now_counts
        .iter()
        .zip(&start_counts)
        .map(|(a, b)| (a - b).abs())
        .max()
        .unwrap();
    assert!(max_move > 500, "the drives moved {max_move} counts at most");
    for (i, q) in moved.q_rad.iter().enumerate() {
        assert!(
            (q - rad_from_counts(now_counts[i])).abs() < 0.05,
            "joint {i}"
        );
    }
    // The locked modules stayed where they are held.
    adapter.with(|b| {
        for n in LOCKED {
            assert!(b.drive(n).unwrap().position_counts().abs() <= 1, "node {n}");
        }
    });

    // A fault in one drive: every module stops.
    adapter.with(|b| b.inject_fault(5, EMCY_FOLLOWING_ERROR));
    c.wait_state("stopped by the fault", Some(&push), |s| {
        s.mode == Mode::Disabled
    })
    .await;
    let all_stopped = |states: &[(u8, DriveState)]| {
        states.iter().all(|(node, state)| {
            *state
                == if *node == 5 {
                    DriveState::Fault
                } else {
                    DriveState::QuickStopActive
                }
        })
    };
    wait_until("every drive stopped", || all_stopped(&adapter.states()));
    let stopped = adapter.positions();
    c.wait_state("a while with the force on", Some(&push), |s| {
        s.t_s > moved.t_s + 0.5
    })
    .await;
    assert_eq!(adapter.positions(), stopped, "a stopped arm must not move");

    // Reset clears the fault (a fault reset to the drive) and enables again.
    c.send(&ClientMessage::Reset {}).await;
    c.wait_state("enabled again", None, |s| s.mode == Mode::Guiding)
        .await;
    assert_eq!(adapter.with(|b| b.drive(5).unwrap().error_code()), 0);
    assert!(*adapter.malformed_sent.lock().unwrap() > 0);

    // Ctrl-C: the drives are disabled on the way out.
    interrupt(&server.child);
    let deadline = Instant::now() + Duration::from_secs(10);
    while server.child.try_wait().unwrap().is_none() {
        assert!(Instant::now() < deadline, "serve did not exit");
        std::thread::sleep(Duration::from_millis(20));
    }
    wait_until("every drive disabled after exit", || {
        adapter
            .states()
            .iter()
            .all(|(_, s)| *s == DriveState::SwitchOnDisabled)
    });
    // The adapter's channel was closed last: `C`, after the set-up's `C`, `S`, `O`.
    assert_eq!(*adapter.commands.lock().unwrap(), b"CSOC");
    // The figures: the loop's timing with the CANopen arm, the start-up.
    for line in server.stdout.try_iter() {
        if line.starts_with("stats total") || line.contains("CANopen:") {
            eprintln!("{line}");
        }
    }
}

#[test]
fn a_start_up_that_fails_is_reported_and_serve_exits() {
    let mut drives: Vec<EmulatedDrive> = DRIVEN.iter().map(|n| EmulatedDrive::new(*n, 0)).collect();
    // A drive that refuses cyclic synchronous position mode.
    drives[1].refuse.push((0x6060, 0, 0x0609_0030));
    let adapter = Adapter::start(drives);
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_dragteach"))
        .args([
            "serve",
            "--listen",
            "127.0.0.1:0",
            "--token",
            TOKEN,
            "--rt-priority",
            "0",
        ])
        .args(["--arm", &format!("slcan:{}?nodes=3,4,5,6", adapter.path)])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("node 4") && err.contains("0x06090030") && err.contains("invalid value"),
        "{err}"
    );
}

fn standard_drives() -> Vec<StandardDrive> {
    let home = Robot::paper_arm().home();
    let mut drives: Vec<StandardDrive> = DRIVEN
        .iter()
        .enumerate()
        .map(|(i, n)| StandardDrive::new(*n, counts_from_rad(home[i])))
        .collect();
    drives.push(StandardDrive::new(7, 0));
    drives.push(StandardDrive::new(8, 0));
    drives
}

/// `dragteach serve` with `--arm` and these arguments, run to its end.
fn serve_once(arm: &str, extra: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_dragteach"))
        .args(["serve", "--listen", "127.0.0.1:0", "--token", TOKEN])
        .args(["--rt-priority", "0", "--arm", arm])
        .args(extra)
        .output()
        .unwrap()
}

#[test]
fn a_spec_typo_or_an_overloaded_bus_sends_nothing() {
    let adapter = Adapter::start_with(standard_drives(), false);
    let base = format!(
        "slcan:{}?bitrate=1000000&nodes=3,4,5,6&locked=7:0,8:0",
        adapter.path
    );
    let out = serve_once(&format!("{base}&perod_ms=2"), &[]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("perod_ms"), "{err}");
    // Six modules at 1 kHz on 1 Mbit/s: refused, with the shortest period that fits.
    let out = serve_once(&format!("{base}&period_ms=1"), &[]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("144 %") && err.contains("at least 2100 µs"),
        "{err}"
    );
    let out = serve_once(&base, &["--period-ms", "2"]);
    assert!(!out.status.success());
    // Two periods that disagree.
    let out = serve_once(&format!("{base}&period_ms=3"), &["--period-ms", "4"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("given twice"),
        "{err}"
    );
    std::thread::sleep(Duration::from_millis(50));
    assert_eq!(
        adapter.received.load(Ordering::Relaxed),
        0,
        "bytes on the line"
    );
}

#[test]
fn a_wrong_identity_refuses_to_enable_and_probe_reads_without_enabling() {
    let adapter = Adapter::start_with(standard_drives(), false);
    let base = format!(
        "slcan:{}?bitrate=1000000&nodes=3,4,5,6&locked=7:0,8:0",
        adapter.path
    );
    let out = serve_once(&base, &["--probe"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for node in [3, 4, 5, 6, 7, 8] {
        let line = text
            .lines()
            .find(|l| l.contains(&format!("node {node}: ")))
            .unwrap_or_else(|| panic!("node {node} missing: {text}"));
        assert!(
            line.contains("device type 0x00020192")
                && line.contains("vendor 0x00000999")
                && line.contains("product 0x00000402")
                && line.contains(&format!("serial {node}"))
                && line.contains("modes pp,pv,hm,ip,csp"),
            "{line}"
        );
    }
    let no_writes = |seen: &[CanFrame]| {
        !seen.iter().any(|f| {
            (0x201..=0x27F).contains(&f.id())
                || (f.id() == 0x000 && f.data()[0] == 0x01)
                || ((0x601..=0x67F).contains(&f.id()) && f.data()[0] & 0xE0 == 0x20)
        })
    };
    assert!(no_writes(&adapter.seen()), "the probe wrote or enabled");

    let out = serve_once(&format!("{base}&vendor=0x1234"), &[]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("vendor id 0x00000999, expected 0x00001234"),
        "{err}"
    );
    assert!(no_writes(&adapter.seen()), "a wrong identity got writes");
    for (node, state) in adapter.states() {
        assert_eq!(state, DriveState::SwitchOnDisabled, "node {node}");
    }
}

/// The gaps between SYNCs a drive saw: p99 and max of |gap − period|, µs.
fn sync_jitter_us(times: &[Duration], period: Duration) -> (f64, f64) {
    let mut dev: Vec<f64> = times
        .windows(2)
        .map(|w| ((w[1] - w[0]).as_secs_f64() - period.as_secs_f64()).abs() * 1e6)
        .collect();
    dev.sort_by(f64::total_cmp);
    let p99 = dev[(dev.len() * 99 / 100).min(dev.len() - 1)];
    (p99, *dev.last().unwrap())
}

#[tokio::test(flavor = "current_thread")]
async fn kill_9_mid_drag_in_ip_mode_and_the_drives_stop_by_themselves() {
    let mut drives = standard_drives();
    for d in &mut drives {
        // The heartbeat watchdog alone (SYNC monitoring is the drive's choice, and the
        // pseudo-terminal on a loaded machine has jitter a real bus does not).
        d.monitor_sync = false;
    }
    let adapter = Adapter::start_with(drives, false);
    // Longer than the default 100 ms: the loop runs at normal priority here, on a machine
    // shared with builds, and must not trip the watchdog before the kill.
    let watchdog_ms = 1_000;
    let spec = format!(
        "slcan:{}?bitrate=1000000&nodes=3,4,5,6&locked=7:0,8:0&mode=ip&missed=200&sync_window_ms=500&heartbeat_timeout_ms=2000&watchdog_ms={watchdog_ms}",
        adapter.path
    );
    let mut server = Server::start(&["--arm", &spec, "--spin-us", "0", "--rt-priority", "0"]);
    let mut c = Client::connect(&server.ws_url(Some(TOKEN))).await;
    c.wait_state("disabled at start", None, |s| s.mode == Mode::Disabled)
        .await;
    c.send(&ClientMessage::Reset {}).await;
    let enabled = c
        .wait_state("enabled", None, |s| s.mode == Mode::Guiding)
        .await;
    let enabled_at = adapter.now();
    // Interpolated position mode: ip mode active on every module.
    adapter.with(|b| {
        for d in &b.drives {
            assert_eq!(d.value(0x6061, 0), Some(7), "node {}", d.node);
            assert_ne!(d.value(0x6041, 0).unwrap() & 0x1000, 0, "node {}", d.node);
        }
    });
    let start_counts = adapter.positions();
    let push = ClientMessage::VirtualForce {
        force_n: [0.0, 15.0, 0.0],
        torque_n_m: None,
    };
    c.wait_state("2 cm along +y", Some(&push), |s| {
        s.position_m[1] - enabled.position_m[1] > 0.02
    })
    .await;
    let moved = adapter
        .positions()
        .iter()
        .zip(&start_counts)
        .map(|(a, b)| (a - b).abs())
        .max()
        .unwrap();
    assert!(
        moved > 500,
        "ip mode moved the drives {moved} counts at most"
    );
    let period = Duration::from_micros(2_500);
    let (p99, max) = adapter.with(|b| {
        let steady: Vec<Duration> = b.drives[0]
            .sync_times
            .iter()
            .copied()
            .filter(|t| *t >= enabled_at)
            .collect();
        sync_jitter_us(&steady, period)
    });

    // kill -9 mid-drag: nothing more comes from the master.
    server.child.kill().unwrap();
    let killed = adapter.now();
    let _ = server.child.wait();
    let bound = Duration::from_millis(watchdog_ms + 20);
    wait_until("every drive stopped by its watchdog", || {
        adapter.with(|b| {
            b.drives
                .iter()
                .all(|d| !matches!(d.state(), DriveState::OperationEnabled) && d.velocity() == 0.0)
        })
    });
    let mut worst = Duration::ZERO;
    adapter.with(|b| {
        for d in &b.drives {
            let stopped = d
                .entered(DriveState::QuickStopActive, killed)
                .or_else(|| d.entered(DriveState::SwitchOnDisabled, killed))
                .unwrap_or_else(|| {
                    panic!(
                        "node {}: {:?}",
                        d.node,
                        &d.log[d.log.len().saturating_sub(5)..]
                    )
                });
            // Stopped by its watchdog on the master's heartbeat, not by anything earlier.
            assert!(
                d.log
                    .iter()
                    .any(|(t, e)| *e == LogEvent::HeartbeatLost(127) && *t >= killed),
                "node {}",
                d.node
            );
            // Its consumer counts from the master's last heartbeat, which came up to one
            // heartbeat period (20 ms) before the kill, and a few ms more when the master's
            // thread ran late on a loaded machine (979 ms seen against a 1000 ms watchdog);
            // anything else that stops a drive (a lost SYNC, a fault) acts within a few
            // SYNC periods, far below this.
            assert!(
                stopped - killed >= Duration::from_millis(watchdog_ms - 50),
                "node {}: {:?}",
                d.node,
                stopped - killed
            );
            worst = worst.max(stopped - killed);
        }
    });
    eprintln!(
        "SYNC period {} ms at the drives: jitter p99 {p99:.0} µs, max {max:.0} µs",
        period.as_secs_f64() * 1e3
    );
    eprintln!(
        "kill -9 -> every drive stopping: {:.0} ms (watchdog {watchdog_ms} ms + master heartbeat 20 ms)",
        worst.as_secs_f64() * 1e3
    );
    // The documented bound, with 100 ms for this loaded test machine's scheduling.
    assert!(
        worst <= bound + Duration::from_millis(100),
        "{worst:?} > {bound:?}"
    );
    let held = adapter.positions();
    std::thread::sleep(Duration::from_millis(200));
    assert_eq!(adapter.positions(), held, "stopped drives must not move");
}

/// Starts `serve` as [`Server::start`] does, keeping what it printed before it listened.
fn start_keeping(extra: &[&str]) -> (Server, Vec<String>) {
    use std::io::BufRead;
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_dragteach"))
        .args(["serve", "--listen", "127.0.0.1:0", "--token", TOKEN])
        .args(extra)
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let out = child.stdout.take().unwrap();
    let (tx, stdout) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in std::io::BufReader::new(out).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    let mut before = Vec::new();
    let addr = loop {
        let line = stdout.recv_timeout(support::WAIT).unwrap();
        match line.strip_prefix("dragteach serve: listening on http://") {
            Some(rest) => break rest.trim_end_matches('/').to_string(),
            None => before.push(line),
        }
    };
    (
        Server {
            child,
            addr,
            stdout,
        },
        before,
    )
}

/// Drags the arm back and forth (±10 N along y, 2 s each way) with a virtual force at 60 Hz
/// for `seconds`, then stops `serve` with Ctrl-C; its stdout.
async fn drag_and_stop(server: Server, seconds: u64) -> Vec<String> {
    let mut c = Client::connect(&server.ws_url(Some(TOKEN))).await;
    c.send(&ClientMessage::Reset {}).await;
    c.wait_state("enabled", None, |s| s.mode == Mode::Guiding)
        .await;
    let start = Instant::now();
    let mut frame = tokio::time::interval(Duration::from_micros(16_667));
    while start.elapsed() < Duration::from_secs(seconds) {
        frame.tick().await;
        let fy = if (start.elapsed().as_secs() / 2).is_multiple_of(2) {
            10.0
        } else {
            -10.0
        };
        c.send(&ClientMessage::VirtualForce {
            force_n: [0.0, fy, 0.0],
            torque_n_m: None,
        })
        .await;
        while let Ok(Some(_)) =
            tokio::time::timeout(Duration::ZERO, futures_util::StreamExt::next(&mut c.ws)).await
        {
        }
    }
    interrupt(&server.child);
    let mut lines = Vec::new();
    let deadline = Instant::now() + support::WAIT;
    while let Ok(line) = server
        .stdout
        .recv_timeout(deadline.saturating_duration_since(Instant::now()))
    {
        lines.push(line);
    }
    lines
}

#[tokio::test(flavor = "current_thread")]
#[ignore = "a measurement; run it on an optimized build with --ignored --nocapture"]
async fn loop_and_bus_figures_with_the_canopen_arm() {
    let seconds: u64 = std::env::var("DRAGTEACH_TIMING_S")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    let priority = std::env::var("DRAGTEACH_RT_PRIORITY").unwrap_or_else(|_| "0".into());
    let mut drives = standard_drives();
    for d in &mut drives {
        // Measured, not enforced: a real drive watching SYNC at 1.5 periods would trip on
        // the jitter this reports beyond 1.25 ms.
        d.monitor_sync = false;
    }
    let adapter = Adapter::start_with(drives, false);
    // TPDO and SYNC checks loosened: a fault would end the drag; the figures say what the
    // pseudo-terminal's timing is.
    let spec = format!(
        "slcan:{}?bitrate=1000000&nodes=3,4,5,6&locked=7:0,8:0&missed=50&sync_window_ms=200",
        adapter.path
    );
    let (server, startup) = start_keeping(&["--arm", &spec, "--stats", "--rt-priority", &priority]);
    for line in startup.iter().filter(|l| l.contains("CANopen")) {
        eprintln!("canopen arm: {line}");
    }
    let from = adapter.now() + Duration::from_secs(1);
    let lines = drag_and_stop(server, seconds).await;
    for line in &lines {
        if line.starts_with("stats total") || line.contains("CANopen") {
            eprintln!("canopen arm: {line}");
        }
    }
    let period = Duration::from_micros(2_500);
    adapter.with(|b| {
        for d in &b.drives {
            let steady: Vec<Duration> = d
                .sync_times
                .iter()
                .copied()
                .filter(|t| *t >= from)
                .collect();
            let (p99, max) = sync_jitter_us(&steady, period);
            eprintln!(
                "node {}: {} SYNCs, period jitter p99 {p99:.0} µs, max {max:.0} µs",
                d.node,
                steady.len()
            );
        }
    });
    // The simulated arm at the same period, on the same machine.
    let server = Server::start(&[
        "--arm",
        "sim",
        "--period-ms",
        "2.5",
        "--stats",
        "--rt-priority",
        &priority,
    ]);
    for line in drag_and_stop(server, seconds).await {
        if line.starts_with("stats total") {
            eprintln!("sim arm: {line}");
        }
    }
}
