//! End-to-end test of `dragteach serve` with a Modbus RTU force transmitter emulated on a
//! pseudo-terminal at 9600 baud.

#![allow(clippy::unwrap_used)] // a test fails loudly on a surprise

mod support;

use dragteach_protocol::Mode;
use support::{Client, ModbusEmulator, Server, Slave, norm, sub};

#[tokio::test(flavor = "current_thread")]
async fn registers_move_the_arm_and_bad_crc_or_silence_fault_then_recover() {
    let emu = ModbusEmulator::start(Slave::Registers([0, 0, 0]));
    let spec = format!("modbus:{}?baud=9600&unit=1&register=0&scale=0.01", emu.path);
    let server = Server::start(&["--sensor", &spec, "--no-rt"]);
    let mut c = Client::connect(&server.ws_url(None)).await;
    let start = c
        .wait_state("guiding", None, |s| {
            s.mode == Mode::Guiding && s.sensor.fault.is_none()
        })
        .await;
    // 1500 counts × 0.01 N = 15 N along +y.
    emu.set(Slave::Registers([0, 1500, 0]));
    let moved = c
        .wait_state("3 cm along +y", None, |s| {
            s.position_m[1] - start.position_m[1] > 0.03
        })
        .await;
    let d = sub(moved.position_m, start.position_m);
    assert!(d[1] > 2.0 * d[0].abs() && d[1] > 2.0 * d[2].abs(), "{d:?}");
    assert!((moved.sensor.force_n[1] - 15.0).abs() < 1e-9);
    let s = c
        .wait_state("a second of samples", None, |s| s.t_s > moved.t_s + 1.2)
        .await;
    eprintln!(
        "Modbus RTU sensor at 9600 baud: {:.1} samples/s (19 bytes a transaction)",
        s.sensor.rate_hz
    );
    assert!(s.sensor.rate_hz > 10.0, "{}", s.sensor.rate_hz);

    for (mode, name) in [(Slave::BadCrc, "garbage"), (Slave::Mute, "silent")] {
        emu.set(mode);
        c.wait_state(name, None, |s| {
            s.sensor.fault.as_deref() == Some(name)
                && s.mode == Mode::Holding
                && norm(s.velocity_m_per_s) < 1e-3
        })
        .await;
        emu.set(Slave::Registers([0, 0, 0]));
        c.wait_state("recovered", None, |s| {
            s.sensor.fault.is_none() && s.mode == Mode::Guiding
        })
        .await;
    }
}
