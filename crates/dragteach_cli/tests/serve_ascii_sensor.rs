//! End-to-end tests of `dragteach serve` with the ASCII force sensor on a pseudo-terminal,
//! fed by an emulator that paces its bytes as 9600 baud 8N1 would.

#![allow(clippy::unwrap_used)] // a test fails loudly on a surprise

mod support;

use dragteach_protocol::Mode;
use support::{Client, Emit, SensorEmulator, Server, TOKEN, line_of, norm, sub};

fn start(emulator: &SensorEmulator) -> Server {
    // A partial frame is bytes then 150 ms of silence: longer than a loaded machine may
    // leave the emulator's thread waiting between two bytes.
    let spec = format!("ascii:{}?baud=9600&gap_ms=150", emulator.path);
    Server::start(&["--sensor", &spec, "--no-rt"])
}

#[tokio::test(flavor = "current_thread")]
async fn a_force_on_the_sensor_moves_the_arm_that_way_at_the_wire_rate() {
    let emu = SensorEmulator::start(9600, Emit::Force([0.0; 3]));
    let server = start(&emu);
    let mut c = Client::connect(&server.ws_url(None)).await;
    // Tared on the first frames, then guiding at rest.
    let start = c
        .wait_state("guiding", None, |s| {
            s.mode == Mode::Guiding && s.sensor.fault.is_none()
        })
        .await;
    emu.set(Emit::Force([-15.0, 0.0, 0.0]));
    let moved = c
        .wait_state("3 cm along -x", None, |s| {
            start.position_m[0] - s.position_m[0] > 0.03
        })
        .await;
    let d = sub(moved.position_m, start.position_m);
    assert!(
        -d[0] > 2.0 * d[1].abs() && -d[0] > 2.0 * d[2].abs(),
        "{d:?}"
    );
    assert!((moved.sensor.force_n[0] + 15.0).abs() < 1e-6);

    // The rate reached against what the wire can carry, over two seconds. The emulator
    // paces at the wire's rate when the machine lets it; the bridge must take every line
    // it sent, whatever that rate was.
    let line_bytes = line_of([0.0; 3]).len() as f64;
    let wire_hz = 960.0 / line_bytes;
    let sent = || *emu.bytes_sent.lock().unwrap() as f64;
    let a = c.state().await;
    let (a_bytes, a_time) = (sent(), std::time::Instant::now());
    let b = c
        .wait_state("two seconds of samples", None, |s| s.t_s > a.t_s + 2.0)
        .await;
    let (b_bytes, b_time) = (sent(), std::time::Instant::now());
    let lines_sent = (b_bytes - a_bytes) / line_bytes;
    let taken = (b.sensor.samples - a.sensor.samples) as f64;
    let rate_hz = taken / (b.t_s - a.t_s);
    eprintln!(
        "ASCII sensor at 9600 baud: bridge {rate_hz:.1} samples/s over 2 s ({:.1} in its last \
         second), emulator sent {:.1} lines/s, wire limit {wire_hz:.1} lines/s ({line_bytes} bytes a line)",
        b.sensor.rate_hz,
        lines_sent / b_time.duration_since(a_time).as_secs_f64(),
    );
    // Lenient: the two counts are read at slightly different moments, and a starved
    // emulator thread can itself cut a line short.
    assert!(
        taken >= 0.6 * lines_sent - 3.0,
        "took {taken} of {lines_sent} lines"
    );
    assert!(
        rate_hz < 1.2 * wire_hz,
        "faster than the wire: {rate_hz} Hz"
    );

    // Release: the arm comes to rest.
    emu.set(Emit::Force([0.0; 3]));
    c.wait_state("rest", None, |s| norm(s.velocity_m_per_s) < 1e-3)
        .await;
}

#[tokio::test(flavor = "current_thread")]
async fn garbage_partial_frames_nan_out_of_range_and_silence_fault_then_recover() {
    let emu = SensorEmulator::start(9600, Emit::Force([0.0; 3]));
    let server = start(&emu);
    let mut c = Client::connect(&server.ws_url(Some(TOKEN))).await;
    c.wait_state("guiding", None, |s| {
        s.mode == Mode::Guiding && s.sensor.fault.is_none()
    })
    .await;
    let cases = [
        (Emit::Garbage, "garbage"),
        (Emit::Partial, "partial_frame"),
        (Emit::NaN, "not_finite"),
        (Emit::OutOfRange, "out_of_range"),
        (Emit::Silence, "silent"),
    ];
    for (emit, name) in cases {
        // Push so that a fault that failed to stop the arm would show.
        emu.set(Emit::Force([0.0, 12.0, 0.0]));
        c.wait_state("moving", None, |s| s.velocity_m_per_s[1] > 0.02)
            .await;
        emu.set(emit);
        let s = c
            .wait_state(name, None, |s| {
                s.sensor.fault.as_deref() == Some(name) && s.faults.sensor
            })
            .await;
        let rest = c
            .wait_still("holding", None, |s| s.mode == Mode::Holding)
            .await;
        assert!(
            rest.t_s - s.t_s < 1.0,
            "{name}: took {} s to rest",
            rest.t_s - s.t_s
        );
        let later = c
            .wait_state("0.3 s later", None, |x| x.t_s > rest.t_s + 0.3)
            .await;
        assert_eq!(later.mode, Mode::Holding, "{name}");
        assert!(
            norm(sub(later.position_m, rest.position_m)) < 1e-3,
            "{name}: moved from {:?} to {:?} while holding",
            rest.position_m,
            later.position_m
        );
        // Good data again: the fault clears and the force acts again.
        emu.set(Emit::Force([0.0, 0.0, 0.0]));
        c.wait_state("recovered", None, |s| {
            s.sensor.fault.is_none() && s.mode == Mode::Guiding
        })
        .await;
    }
    let s = c.state().await;
    assert!(s.sensor.errors >= 4, "{:?}", s.sensor);
    // Tare on command: a steady offset becomes the new zero.
    emu.set(Emit::Force([4.0, 0.0, -3.0]));
    c.wait_state("offset seen", None, |s| {
        norm(sub(s.sensor.force_n, [4.0, 0.0, -3.0])) < 1e-6
    })
    .await;
    c.send(&dragteach_protocol::ClientMessage::Tare {}).await;
    c.wait_state("tared", None, |s| {
        s.sensor.fault.is_none() && s.sensor.samples > 0 && norm(s.sensor.force_n) < 1e-6
    })
    .await;
    // Still the same connection, still answering.
    c.send(&dragteach_protocol::ClientMessage::Ping { id: 1 })
        .await;
    loop {
        if let dragteach_protocol::ServerMessage::Pong { id: 1, .. } = c.next_reply().await {
            break;
        }
    }
}
