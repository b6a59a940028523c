//! End-to-end test of `dragteach serve --arm slcan:…` with six emulated CiA 402 drives (four
//! driven, two locked) behind an emulated SLCAN adapter on a pseudo-terminal.

#![allow(clippy::unwrap_used)] // a test fails loudly on a surprise

mod support;

use std::io::{Read, Write};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use dragteach_canopen::CanTransport;
use dragteach_canopen::cia402::{DriveState, counts_from_rad, rad_from_counts};
use dragteach_canopen::emulator::{
    EMCY_FOLLOWING_ERROR, EmulatedBus, EmulatedDrive, MemoryTransport, memory_pair,
};
use dragteach_canopen::slcan::{self, Decoder, Event};
use dragteach_core::Robot;
use dragteach_protocol::{ClientMessage, Mode};
use serialport::{SerialPort, TTYPort};
use support::{Client, Server, TOKEN, interrupt};

const DRIVEN: [u8; 4] = [3, 4, 5, 6];
const LOCKED: [u8; 2] = [7, 8];

type Bus = Arc<Mutex<EmulatedBus<MemoryTransport>>>;

/// An SLCAN adapter with drives behind it, on the far end of a pseudo-terminal.
struct Adapter {
    path: String,
    bus: Bus,
    malformed_sent: Arc<Mutex<u32>>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
    _slave: TTYPort,
}

impl Adapter {
    fn start(drives: Vec<EmulatedDrive>) -> Self {
        let (mut pty, slave) = TTYPort::pair().unwrap();
        pty.set_timeout(Duration::from_millis(1)).unwrap();
        let path = slave.name().unwrap();
        let (mut host_end, drives_end) = memory_pair();
        let bus: Bus = Arc::new(Mutex::new(EmulatedBus::new(drives_end, drives)));
        let stop = Arc::new(AtomicBool::new(false));
        let malformed_sent = Arc::new(Mutex::new(0));
        let thread = {
            let (bus, stop, malformed_sent) = (bus.clone(), stop.clone(), malformed_sent.clone());
            std::thread::spawn(move || {
                let epoch = Instant::now();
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
                    out.clear();
                    decoder.feed(&buf[..n], |ev| match ev {
                        Ok(Event::Frame(f)) => host_end.send(&f).unwrap(),
                        Ok(Event::Open | Event::Close | Event::SetBitrate(_)) => {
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
                    if last_garbage.elapsed() > Duration::from_millis(100) {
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
            stop,
            thread: Some(thread),
            _slave: slave,
        }
    }

    fn with<R>(&self, f: impl FnOnce(&mut EmulatedBus<MemoryTransport>) -> R) -> R {
        f(&mut self.bus.lock().unwrap())
    }

    fn positions(&self) -> Vec<i32> {
        self.with(|b| {
            DRIVEN
                .iter()
                .map(|n| b.drive(*n).unwrap().position_counts())
                .collect()
        })
    }

    fn states(&self) -> Vec<(u8, DriveState)> {
        self.with(|b| b.drives.iter().map(|d| (d.node, d.state())).collect())
    }
}

impl Drop for Adapter {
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
        "slcan:{}?bitrate=1000000&nodes=3,4,5,6&locked=7:0,8:0&missed=200&sync_window_ms=500&heartbeat_timeout_ms=2000",
        adapter.path
    );
    let mut server = Server::start(&["--arm", &spec, "--spin-us", "0", "--rt-priority", "0"]);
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
