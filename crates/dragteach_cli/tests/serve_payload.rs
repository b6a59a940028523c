//! The guided payload calibration on `dragteach serve` with the simulated arm and a
//! tool-frame sensor: `calibrate_payload` takes the arm through the poses (judged on the
//! measured joints the bridge streams back: the tool's orientation changes), reports each
//! pose and the fit's residual, and leaves the arm guiding with the payload in force. A push
//! ends it as failed; bad payloads and a base-frame sensor are refused with their reasons.

#![allow(clippy::unwrap_used)] // a test fails loudly on a surprise

mod support;

use dragteach_core::{JointVector, Robot};
use dragteach_protocol::{
    BridgeState, CalibrationPhase, ClientMessage, ErrorCode, Mode, Payload, ServerMessage,
};
use support::{Client, Server, TOKEN, interrupt, messages, only_file, scratch};

const QUIET: &[&str] = &["--no-rt", "--deadman-s", "1.0"];

fn calibration(s: &BridgeState) -> Option<CalibrationPhase> {
    s.payload
        .as_ref()
        .and_then(|p| p.calibration.as_ref())
        .map(|c| c.phase)
}

fn gravity_in_tool(robot: &Robot, s: &BridgeState) -> dragteach_core::Vec3 {
    let mut q = JointVector::zeros();
    q.as_mut_slice()[..s.q_rad.len()].copy_from_slice(&s.q_rad);
    robot.tool_rotation(&q).transpose() * dragteach_core::payload::gravity().normalize()
}

#[tokio::test(flavor = "current_thread")]
async fn a_guided_calibration_tilts_the_tool_fits_and_leaves_the_arm_guiding() {
    let robot = Robot::paper_arm();
    let mut args = QUIET.to_vec();
    args.extend(["--sensor", "sim?frame=tool&torque=0,0,0"]);
    let server = Server::start(&args);
    let mut c = Client::connect(&server.ws_url(Some(TOKEN))).await;
    let zero = ClientMessage::VirtualForce {
        force_n: [0.0; 3],
        torque_n_m: None,
    };
    let first = c
        .wait_state("guiding", None, |s| {
            s.mode == Mode::Guiding && s.sensor.fault.is_none()
        })
        .await;
    assert_eq!(first.sensor.axes, 6);
    assert!(first.payload.is_none(), "{:?}", first.payload);
    c.send(&ClientMessage::CalibratePayload {}).await;
    let g0 = gravity_in_tool(&robot, &first);
    let mut most_tilt: f64 = 0.0;
    let mut poses_seen = std::collections::BTreeSet::new();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(90);
    let mut last_keep = None;
    let done = loop {
        c.keep_alive(Some(&zero), &mut last_keep).await;
        let s = c.state().await;
        if let Some(cal) = s.payload.as_ref().and_then(|p| p.calibration.clone()) {
            assert_ne!(cal.phase, CalibrationPhase::Failed, "{cal:?}");
            if cal.phase == CalibrationPhase::Measuring {
                poses_seen.insert(cal.pose);
                assert_eq!(s.mode, Mode::Moving, "held at the pose while measuring");
            }
            most_tilt = most_tilt.max(g0.angle(&gravity_in_tool(&robot, &s)));
            if cal.phase == CalibrationPhase::Done {
                break s;
            }
        }
        assert!(std::time::Instant::now() < deadline, "no end: {s:?}");
    };
    let p = done.payload.clone().unwrap();
    let cal = p.calibration.unwrap();
    assert_eq!(poses_seen.len(), cal.poses, "{poses_seen:?}");
    assert!(most_tilt > 0.3, "the tool tilted only {most_tilt} rad");
    // Back where it started (within 0.1 rad of the limits).
    let back = (0..first.q_rad.len())
        .map(|j| (done.q_rad[j] - first.q_rad[j]).abs())
        .fold(0.0, f64::max);
    assert!(
        back < 0.11,
        "the arm ended {back} rad from where it started"
    );
    // The simulated sensor reads a constant zero in the tool frame: nothing hangs on it.
    let active = p.active.unwrap();
    assert!(active.mass_kg.abs() < 1e-3, "{active:?}");
    assert!(cal.force_rms_n.unwrap() < 1e-3 && cal.torque_rms_nm.unwrap() < 1e-3);
    c.wait_state("guiding again", Some(&zero), |s| s.mode == Mode::Guiding)
        .await;

    // A payload no tool can be, and none at all.
    let bad = Payload {
        mass_kg: -2.0,
        com_m: [0.0; 3],
        force_bias_n: [0.0; 3],
        torque_bias_nm: [0.0; 3],
    };
    c.send_text(&serde_json::to_string(&ClientMessage::SetPayload { payload: Some(bad) }).unwrap())
        .await;
    match c.next_reply().await {
        ServerMessage::Error { code, message, .. } => {
            assert_eq!(code, ErrorCode::Invalid, "{message}");
            assert!(message.contains("mass_kg"), "{message}");
        }
        other => panic!("expected a refusal, got {other:?}"),
    }
    c.send(&ClientMessage::SetPayload { payload: None }).await;
    c.wait_state("no payload", Some(&zero), |s| {
        s.payload.as_ref().is_some_and(|p| p.active.is_none())
    })
    .await;
}

#[tokio::test(flavor = "current_thread")]
async fn a_push_ends_the_calibration_in_the_audit_trail_and_a_base_frame_sensor_has_none() {
    let dir = scratch("payload");
    let dir_arg = dir.to_str().unwrap().to_string();
    let mut args = QUIET.to_vec();
    args.extend([
        "--sensor",
        "sim?frame=tool&torque=0.01,0.02,0.03&tare=0",
        "--record",
        &dir_arg,
    ]);
    let mut server = Server::start(&args);
    let mut c = Client::connect(&server.ws_url(Some(TOKEN))).await;
    c.wait_state("guiding", None, |s| {
        s.mode == Mode::Guiding && s.sensor.fault.is_none()
    })
    .await;
    c.send(&ClientMessage::CalibratePayload {}).await;
    c.wait_state("moving", None, |s| {
        s.mode == Mode::Moving && calibration(s).is_some()
    })
    .await;
    let push = ClientMessage::VirtualForce {
        force_n: [40.0, 0.0, 0.0],
        torque_n_m: None,
    };
    let failed = c
        .wait_state("the calibration failed", Some(&push), |s| {
            calibration(s) == Some(CalibrationPhase::Failed)
        })
        .await;
    let why = failed.payload.unwrap().calibration.unwrap().error.unwrap();
    assert!(why.contains("push"), "{why}");
    // The recording: the calibration's end in the audit trail, the sensor's torque in the
    // state.
    interrupt(&server.child);
    assert!(server.child.wait().unwrap().success());
    drop(c);
    let (all, _) = messages(&std::fs::read(only_file(&dir)).unwrap());
    let audit = all
        .iter()
        .find(|(t, a)| t == "/dragteach/audit" && a["what"] == "payload_calibration")
        .map(|(_, a)| a)
        .expect("the calibration's end audited");
    assert_eq!(audit["accepted"], false);
    assert!(audit["why"].as_str().unwrap().contains("push"), "{audit}");
    let torque = all
        .iter()
        .rev()
        .find(|(t, _)| t == "/dragteach/state")
        .map(|(_, s)| s["sensor_torque_nm"].clone())
        .unwrap();
    assert_eq!(torque, serde_json::json!([0.01, 0.02, 0.03]));
    drop(server);
    let _ = std::fs::remove_dir_all(dir);

    let server = Server::start(QUIET);
    let mut c = Client::connect(&server.ws_url(Some(TOKEN))).await;
    c.send(&ClientMessage::CalibratePayload {}).await;
    match c.next_reply().await {
        ServerMessage::Error { code, message, .. } => {
            assert_eq!(code, ErrorCode::Invalid, "{message}");
            assert!(message.contains("frame=tool"), "{message}");
        }
        other => panic!("expected a refusal, got {other:?}"),
    }
}

/// States until the calibration is done (a loaded machine takes the arm's moves slowly);
/// the first done.
async fn calibrated(c: &mut Client) -> BridgeState {
    let zero = ClientMessage::VirtualForce {
        force_n: [0.0; 3],
        torque_n_m: None,
    };
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(120);
    let mut last_keep = None;
    loop {
        c.keep_alive(Some(&zero), &mut last_keep).await;
        let s = c.state().await;
        let phase = calibration(&s);
        assert_ne!(phase, Some(CalibrationPhase::Failed), "{:?}", s.payload);
        if phase == Some(CalibrationPhase::Done) {
            return s;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "no end: {:?}",
            s.payload
        );
    }
}

/// The joints the bridge commanded in a state.
fn command(robot: &Robot, s: &BridgeState) -> JointVector {
    robot.joints_from_slice(&s.q_command_rad).unwrap()
}

/// Runs a program from the arm's pose through `home` to `home` with the wrist turned, and
/// waits until it is done.
async fn turn_the_wrist(c: &mut Client, robot: &Robot) {
    use dragteach_protocol::{ProgramAction, ProgramPhase};
    use dragteach_teach::{Program, Waypoint};
    let zero = ClientMessage::VirtualForce {
        force_n: [0.0; 3],
        torque_n_m: None,
    };
    let home = robot.home();
    let mut turned = home;
    turned[2] -= 0.3;
    turned[3] += 0.7;
    let mut program = Program::new("wrist".into());
    for (q, name) in [(home, "home"), (turned, "turned")] {
        program
            .waypoints
            .push(Waypoint::taught(robot, &q, name.into()));
    }
    c.send(&ClientMessage::UploadProgram {
        program: program.into(),
    })
    .await;
    c.wait_state("the program held", Some(&zero), |s| s.program.is_some())
        .await;
    c.send(&ClientMessage::Program {
        action: ProgramAction::Run,
        speed_override: None,
    })
    .await;
    c.wait_state("the run done", Some(&zero), |s| {
        let phase = s.program.as_ref().and_then(|p| p.run).map(|r| r.phase);
        assert_ne!(phase, Some(ProgramPhase::Stopped), "{:?}", s.program);
        phase == Some(ProgramPhase::Done) && s.mode == Mode::Guiding
    })
    .await;
}

/// With no hand on the arm for `seconds` of bridge time: how far the commanded tool point
/// got from where it was (FK of the commands).
async fn drift_over(c: &mut Client, robot: &Robot, seconds: f64) -> f64 {
    let zero = ClientMessage::VirtualForce {
        force_n: [0.0; 3],
        torque_n_m: None,
    };
    let first = c.state().await;
    let p0 = robot.fk(&command(robot, &first));
    let mut last_keep = None;
    let mut most: f64 = 0.0;
    loop {
        c.keep_alive(Some(&zero), &mut last_keep).await;
        let s = c.state().await;
        most = most.max((robot.fk(&command(robot, &s)) - p0).norm());
        if s.t_s - first.t_s >= seconds {
            return most;
        }
    }
}

#[tokio::test(flavor = "current_thread")]
async fn a_tool_on_the_simulated_sensor_drags_the_arm_until_calibrated() {
    let robot = Robot::paper_arm();
    let mut args = QUIET.to_vec();
    // A 0.8 kg tool, its centre off the axis, on a sensor with offsets: the weight turns
    // with the tool; the start's tare takes off the offsets and the weight at home.
    args.extend([
        "--sensor",
        "sim?frame=tool&mass=0.8&com=0.02,-0.01,0.08&force=1.2,-0.8,0.5&torque=0.04,-0.02,0.01",
    ]);
    let server = Server::start(&args);
    let mut c = Client::connect(&server.ws_url(Some(TOKEN))).await;
    c.wait_state("guiding", None, |s| {
        s.mode == Mode::Guiding && s.sensor.fault.is_none()
    })
    .await;

    turn_the_wrist(&mut c, &robot).await;
    let before = drift_over(&mut c, &robot, 3.0).await;

    c.send(&ClientMessage::CalibratePayload {}).await;
    let done = calibrated(&mut c).await;
    let fit = done.payload.unwrap();
    let active = fit.active.unwrap();
    let com = active.com_m;

    turn_the_wrist(&mut c, &robot).await;
    let after = drift_over(&mut c, &robot, 3.0).await;
    eprintln!(
        "with a 0.8 kg tool, after turning the wrist: uncompensated {:.1} mm in 3 s, \
         calibrated {:.3} mm (fit {:.3} kg at {com:?}, residual {:?} N)",
        before * 1e3,
        after * 1e3,
        active.mass_kg,
        fit.calibration.unwrap().force_rms_n
    );
    assert!(before > 2e-3, "uncompensated it drifted only {before} m");
    assert!(after <= 1e-3, "calibrated it drifted {after} m");
    assert!((active.mass_kg - 0.8).abs() < 0.05, "{active:?}");
    let com_err =
        ((com[0] - 0.02).powi(2) + (com[1] + 0.01).powi(2) + (com[2] - 0.08).powi(2)).sqrt();
    assert!(com_err < 0.01, "centre {com:?}");
}

/// The calibration moves the arm by itself: it lives on its client's keep-alives, as a
/// program's run does. When they stop, the arm is let go within the deadman (1 s here), the
/// calibration ends as failed with the reason, and the command comes to rest.
#[tokio::test(flavor = "current_thread")]
async fn a_calibration_whose_client_falls_silent_lets_go_of_the_arm() {
    let mut args = QUIET.to_vec();
    args.extend(["--sensor", "sim?frame=tool&torque=0,0,0"]);
    let server = Server::start(&args);
    let mut c = Client::connect(&server.ws_url(Some(TOKEN))).await;
    let zero = ClientMessage::VirtualForce {
        force_n: [0.0; 3],
        torque_n_m: None,
    };
    c.wait_state("guiding", Some(&zero), |s| {
        s.mode == Mode::Guiding && s.sensor.fault.is_none()
    })
    .await;
    c.send(&ClientMessage::CalibratePayload {}).await;
    let moving = c
        .wait_state("moving", Some(&zero), |s| {
            s.mode == Mode::Moving && calibration(s).is_some()
        })
        .await;
    // Silence: no more keep-alives.
    let failed = c
        .wait_state("the calibration failed", None, |s| {
            calibration(s) == Some(CalibrationPhase::Failed)
        })
        .await;
    let why = failed
        .payload
        .clone()
        .unwrap()
        .calibration
        .unwrap()
        .error
        .unwrap();
    assert!(why.contains("deadman"), "{why}");
    let silent_s = failed.t_s - moving.t_s;
    assert!(
        silent_s < 1.0 + 0.5,
        "let go {silent_s} s after the last keep-alive"
    );
    assert!(failed.faults.watchdog);
    // At rest: the command stops changing once it has braked.
    let rest = c
        .wait_still("the arm at rest", None, |s| s.mode != Mode::Moving)
        .await;
    let later = {
        let start = rest.t_s;
        loop {
            let s = c.state().await;
            if s.t_s - start > 0.5 {
                break s;
            }
        }
    };
    let moved = (0..rest.q_command_rad.len())
        .map(|j| (later.q_command_rad[j] - rest.q_command_rad[j]).abs())
        .fold(0.0, f64::max);
    assert!(moved < 1e-9, "the arm kept moving: {moved} rad");
}
