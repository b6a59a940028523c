//! The link's tests: the force stream, permissions, telemetry, what it refuses.

#[cfg(target_family = "wasm")]
use wasm_bindgen_test::wasm_bindgen_test as test;

use super::*;
use dragteach_core::Robot;
use dragteach_protocol::{
    Limits, MAX_VIRTUAL_FORCE_N, Mode, PROTOCOL_VERSION, ProgramIssue, ProgramPart, SensorStatus,
    StateFaults, TeachState, TeachStatus,
};

fn hello(control: ControlInfo) -> String {
    let robot = Robot::paper_arm();
    let hello = Hello {
        protocol_version: PROTOCOL_VERSION,
        server: "dragteach test".into(),
        client_id: 2,
        robot: robot.description().into(),
        robot_urdf: Some(robot.to_urdf()),
        limits: Limits {
            min_rad: robot.min().as_slice()[..4].to_vec(),
            max_rad: robot.max().as_slice()[..4].to_vec(),
            max_velocity_rad_per_s: vec![1.0; 4],
            max_acceleration_rad_per_s2: vec![5.0; 4],
        },
        params: Params::default(),
        period_s: 0.001,
        state_rate_hz: 200.0,
        deadman_s: 0.25,
        sensor: "sim".into(),
        arm: "sim".into(),
        control,
        safety: Some(dragteach_protocol::Safety::default()),
    };
    ServerMessage::Hello(Box::new(hello)).to_json()
}

fn state(t_s: f64, virtual_force_n: [f64; 3]) -> String {
    let s = BridgeState {
        t_s,
        tick: (t_s * 1000.0) as u64,
        q_rad: vec![0.0, 0.8, -0.5, -1.2],
        q_command_rad: vec![0.0, 0.8, -0.5, -1.2],
        position_m: [0.4, 0.0, 0.5],
        reference_m: [0.4, 0.0, 0.5],
        velocity_m_per_s: [0.0; 3],
        force_n: [0.0; 3],
        force_raw_n: virtual_force_n,
        virtual_force_n,
        torque_n_m: None,
        angular_velocity_rad_per_s: None,
        w: 1.5,
        mode: Mode::Guiding,
        faults: StateFaults::default(),
        sensor: SensorStatus {
            rate_hz: 40.0,
            samples: 10,
            errors: 0,
            fault: None,
            force_n: [0.0; 3],
            torque_nm: None,
            axes: 3,
        },
        loop_stats: LoopStats::default(),
        teach: TeachStatus {
            state: TeachState::Idle,
            samples: 0,
            duration_s: 0.0,
        },
        controller: Some(2),
        bound: Vec::new(),
        optimizing: false,
        sliding: false,
        program: None,
        payload: None,
    };
    ServerMessage::State(Box::new(s)).to_json()
}

const CONTROLLING: ControlInfo = ControlInfo {
    you_control: true,
    can_control: true,
    controller: Some(2),
};

fn connected(control: ControlInfo) -> BridgeLink {
    let mut link = BridgeLink::new("ws://127.0.0.1:8080/ws");
    assert_eq!(link.receive(&hello(control), 0.0), Ok(Received::Hello));
    assert!(link.is_connected());
    link
}

fn types(outbox: &[String]) -> Vec<String> {
    outbox
        .iter()
        .map(|m| {
            let v: serde_json::Value = serde_json::from_str(m).expect("json");
            v["type"].as_str().expect("typed").to_string()
        })
        .collect()
}

#[test]
fn a_drag_sends_the_force_every_frame_it_changes_and_keeps_the_deadman_alive() {
    let mut link = connected(CONTROLLING);
    link.frame(0.0, [0.0; 3]);
    assert_eq!(
        types(&link.take_outbox()),
        ["virtual_force", "ping"],
        "a zero at rest keeps the deadman (and a replay) alive"
    );
    link.frame(10.0, [0.0; 3]);
    assert!(link.take_outbox().is_empty(), "not every frame");
    link.frame(16.0, [5.0, 0.0, 0.0]);
    link.frame(32.0, [6.0, 0.0, 0.0]);
    let out = link.take_outbox();
    assert_eq!(types(&out), ["virtual_force", "virtual_force"]);
    let parsed = ClientMessage::parse(&out[1]).expect("the bridge reads it");
    assert_eq!(
        parsed,
        ClientMessage::VirtualForce {
            force_n: [6.0, 0.0, 0.0],
            torque_n_m: None,
        }
    );
    // Unchanged but held: refreshed for the deadman, not every frame.
    link.frame(48.0, [6.0, 0.0, 0.0]);
    assert!(link.take_outbox().is_empty());
    link.frame(32.0 + FORCE_REFRESH_MS, [6.0, 0.0, 0.0]);
    assert_eq!(types(&link.take_outbox()), ["virtual_force"]);
    // A force the bridge would refuse is never sent as it is.
    link.frame(60.0, [f64::NAN, 0.0, 0.0]);
    link.frame(61.0, [5000.0, 0.0, 0.0]);
    let out: Vec<_> = link
        .take_outbox()
        .iter()
        .map(|m| ClientMessage::parse(m))
        .collect();
    assert_eq!(
        out,
        [
            Ok(ClientMessage::VirtualForce {
                force_n: [0.0; 3],
                torque_n_m: None
            }),
            Ok(ClientMessage::VirtualForce {
                force_n: [MAX_VIRTUAL_FORCE_N, 0.0, 0.0],
                torque_n_m: None,
            })
        ]
    );
    // Release: a zero at once, then one each refresh period.
    link.frame(100.0, [0.0; 3]);
    link.frame(120.0, [0.0; 3]);
    let out = link.take_outbox();
    assert_eq!(types(&out), ["virtual_force"]);
    assert!(out[0].contains("[0.0,0.0,0.0]"), "{}", out[0]);
    link.frame(100.0 + FORCE_REFRESH_MS, [0.0; 3]);
    assert_eq!(types(&link.take_outbox()), ["virtual_force"]);
}

#[test]
fn latency_is_measured_from_a_new_force_to_the_state_that_carries_it() {
    let mut link = connected(CONTROLLING);
    link.frame(1000.0, [4.0, 0.0, 0.0]);
    link.receive(&state(1.0, [0.0; 3]), 1003.0).expect("state");
    assert_eq!(link.status().force_latency_ms, None);
    link.receive(&state(1.005, [4.0, 0.0, 0.0]), 1008.0)
        .expect("state");
    assert_eq!(link.status().force_latency_ms, Some(8.0));
    // A ping's round trip.
    let ping = link.take_outbox().into_iter().find(|m| m.contains("ping"));
    let Some(ClientMessage::Ping { id }) = ping.and_then(|m| ClientMessage::parse(&m).ok()) else {
        panic!("a ping went out");
    };
    let pong = ServerMessage::Pong { id, t_s: 1.0 }.to_json();
    assert_eq!(link.receive(&pong, 1012.5), Ok(Received::Pong));
    assert_eq!(link.status().rtt_ms, Some(12.5));
}

#[test]
fn an_observer_sends_no_commands_and_says_why() {
    let mut link = connected(ControlInfo {
        you_control: false,
        can_control: false,
        controller: Some(1),
    });
    link.frame(0.0, [5.0, 0.0, 0.0]);
    assert_eq!(
        types(&link.take_outbox()),
        ["ping"],
        "no force from an observer"
    );
    assert_eq!(
        link.set_params(Params::default()),
        Err(BridgeError::NoToken)
    );
    assert_eq!(link.command(&ClientMessage::Estop {}), Ok(()));
    assert_eq!(types(&link.take_outbox()), ["estop"], "but it may e-stop");
    assert!(
        link.status()
            .last_error
            .is_some_and(|e| e.contains("token"))
    );
}

#[test]
fn with_the_token_but_another_controller_only_the_estop_and_a_request_go_out() {
    let mut link = connected(ControlInfo {
        you_control: false,
        can_control: true,
        controller: Some(1),
    });
    assert_eq!(
        link.teach(TeachAction::Record, None, false),
        Err(BridgeError::OtherController(1))
    );
    link.command(&ClientMessage::Estop {})
        .expect("e-stop from anyone with the token");
    link.command(&ClientMessage::RequestControl {})
        .expect("may ask");
    assert_eq!(types(&link.take_outbox()), ["estop", "request_control"]);
    // The controller left and this page was handed control.
    let control = ServerMessage::Control(CONTROLLING).to_json();
    assert_eq!(link.receive(&control, 5.0), Ok(Received::Control));
    link.teach(TeachAction::Record, None, false)
        .expect("now it may");
}

#[test]
fn bad_requests_and_unreadable_frames_change_nothing() {
    let mut link = connected(CONTROLLING);
    let bad = Params {
        speed_cap_m_per_s: f64::NAN,
        ..Params::default()
    };
    assert!(matches!(link.set_params(bad), Err(BridgeError::Invalid(_))));
    assert!(matches!(
        link.teach(TeachAction::Replay, Some(9.0), false),
        Err(BridgeError::Invalid(_))
    ));
    assert!(link.take_outbox().is_empty());
    link.receive(&state(1.0, [0.0; 3]), 10.0).expect("state");
    let before = link.status();
    for junk in ["", "{", "[1,2]", r#"{"type":"state","t_s":"soon"}"#] {
        assert!(
            matches!(link.receive(junk, 11.0), Err(BridgeError::Unreadable(_))),
            "{junk:?}"
        );
    }
    let after = link.status();
    assert_eq!(
        (after.sensor_rate_hz, after.loop_stats, after.phase),
        (before.sensor_rate_hz, before.loop_stats, before.phase)
    );
    let newer = r#"{"type":"diagnostics","cpu":0.3}"#;
    assert_eq!(link.receive(newer, 11.5), Ok(Received::Ignored));
    assert!(link.is_connected());
    let changed = Params {
        speed_cap_m_per_s: 0.1,
        ..Params::default()
    };
    let announced = ServerMessage::Params {
        params: changed.clone(),
    }
    .to_json();
    assert_eq!(link.receive(&announced, 11.7), Ok(Received::Params));
    assert_eq!(link.params(), Some(&changed));
    let refused = r#"{"type":"error","code":"rejected_params","message":"no"}"#;
    assert_eq!(
        link.receive(refused, 12.0),
        Ok(Received::Error("no".into()))
    );
    assert_eq!(link.status().last_error.as_deref(), Some("no"));
}

#[test]
fn the_page_is_told_each_frame_by_the_name_its_script_compares() {
    let mut link = connected(ControlInfo {
        you_control: false,
        can_control: false,
        controller: None,
    });
    let a_state = link.receive(&state(1.0, [0.0; 3]), 1.0).expect("a state");
    let told = [
        (Received::Hello, "hello"),
        (a_state, "state"),
        (Received::Control, "control"),
        (Received::Error("no".into()), "error"),
        (Received::Params, "params"),
        (Received::Recording(Box::new(take())), "recording"),
        (Received::Pong, "pong"),
        (Received::Ignored, "ignored"),
    ];
    for (received, name) in told {
        let json = serde_json::to_value(received.kind()).expect("json");
        assert_eq!(json, name, "{received:?}");
    }
}

#[test]
fn another_protocol_version_only_observes_and_a_closed_link_sends_nothing() {
    let mut text = hello(CONTROLLING);
    text = text.replace(
        &format!("\"protocol_version\":{PROTOCOL_VERSION}"),
        "\"protocol_version\":99",
    );
    let mut link = BridgeLink::new("ws://x/ws");
    link.receive(&text, 0.0).expect("hello");
    assert!(matches!(
        link.command(&ClientMessage::Reset {}),
        Err(BridgeError::Version { theirs: 99, .. })
    ));
    let mut link = connected(CONTROLLING);
    link.closed("the bridge went away");
    link.frame(0.0, [5.0, 0.0, 0.0]);
    assert!(link.take_outbox().is_empty());
    assert_eq!(
        link.command(&ClientMessage::Reset {}),
        Err(BridgeError::NotConnected)
    );
    let st = link.status();
    assert_eq!(st.phase, LinkPhase::Closed);
    assert_eq!(st.close_reason.as_deref(), Some("the bridge went away"));
}

fn two_point_program() -> Program {
    Program::from(dragteach_teach::Program {
        version: dragteach_teach::PROGRAM_VERSION,
        name: "two points".into(),
        waypoints: Vec::new(),
    })
}

fn pong(id: u64) -> String {
    ServerMessage::Pong { id, t_s: 1.0 }.to_json()
}

fn ping_id(outbox: &[String]) -> u64 {
    outbox
        .iter()
        .find_map(|m| match ClientMessage::parse(m) {
            Ok(ClientMessage::Ping { id }) => Some(id),
            _ => None,
        })
        .expect("a ping follows the upload")
}

#[test]
fn a_program_runs_on_the_bridge_only_once_the_bridge_took_its_upload() {
    let mut link = connected(ControlInfo {
        you_control: true,
        can_control: true,
        controller: Some(2),
    });
    link.upload_and_run(two_point_program(), 0.5).expect("sent");
    let out = link.take_outbox();
    assert_eq!(types(&out), ["upload_program", "ping"]);
    let id = ping_id(&out);
    assert!(link.run_pending());
    // Another pong (the telemetry's) does not start it.
    link.receive(&pong(id + 1), 10.0).expect("pong");
    assert!(link.take_outbox().is_empty());
    // The pong after the upload: the bridge took it, the run goes out.
    assert_eq!(link.receive(&pong(id), 20.0), Ok(Received::Pong));
    let out = link.take_outbox();
    assert_eq!(
        out.iter()
            .map(|m| ClientMessage::parse(m).expect("readable"))
            .collect::<Vec<_>>(),
        [ClientMessage::Program {
            action: ProgramAction::Run,
            speed_override: Some(0.5)
        }]
    );
    assert!(!link.run_pending());
}

#[test]
fn a_program_the_bridge_refuses_is_never_run_and_its_reasons_come_back() {
    let mut link = connected(ControlInfo {
        you_control: true,
        can_control: true,
        controller: Some(2),
    });
    link.upload_and_run(two_point_program(), 1.0).expect("sent");
    let id = ping_id(&link.take_outbox());
    let words = "the program was refused: waypoint 2: out of reach: the nearest the arm gets is 0.3521 m away;";
    let issues = vec![ProgramIssue {
        waypoint: 1,
        part: ProgramPart::Point,
        kind: "unreachable".into(),
        message: "out of reach: the nearest the arm gets is 0.3521 m away".into(),
    }];
    let refusal = ServerMessage::Error {
        message: words.into(),
        code: ErrorCode::RejectedProgram,
        request: Some("upload_program".into()),
        issues: Some(issues.clone()),
    };
    let received = link.receive(&refusal.to_json(), 5.0);
    assert_eq!(
        received,
        Ok(Received::ProgramRefused {
            message: words.into(),
            issues
        })
    );
    assert_eq!(received.expect("a refusal").kind(), ReceivedKind::Error);
    link.receive(&pong(id), 10.0).expect("pong");
    assert!(link.take_outbox().is_empty(), "no run after a refusal");
    assert_eq!(link.status().last_error.as_deref(), Some(words));
    // A bad override refuses the whole: nothing is uploaded.
    assert!(matches!(
        link.upload_and_run(two_point_program(), 3.0),
        Err(BridgeError::Invalid(_))
    ));
    assert!(link.take_outbox().is_empty());
    // An observer uploads nothing.
    let mut observer = connected(ControlInfo {
        you_control: false,
        can_control: false,
        controller: Some(1),
    });
    assert_eq!(
        observer.upload_and_run(two_point_program(), 1.0),
        Err(BridgeError::NoToken)
    );
    assert!(!observer.run_pending());
    assert!(
        observer
            .take_outbox()
            .iter()
            .all(|m| !m.contains("upload_program"))
    );
}

/// A recording of the paper's arm, as the bridge sends one.
fn take() -> Recording {
    let robot = Robot::paper_arm();
    let mut q = robot.home();
    let samples = (0..50)
        .map(|k| {
            q[0] = 0.01 * k as f64;
            let p = robot.fk(&q);
            dragteach_teach::Sample {
                t_s: 0.005 * k as f64,
                q_rad: q.as_slice()[..4].to_vec(),
                position_m: [p.x, p.y, p.z],
                force_n: [0.0, 3.0, 0.0],
            }
        })
        .collect();
    Recording {
        version: dragteach_teach::RECORDING_VERSION,
        name: "bridge".into(),
        samples,
    }
}

#[test]
fn an_observer_may_download_the_bridges_recording_but_not_upload_one() {
    let mut link = connected(ControlInfo {
        you_control: false,
        can_control: false,
        controller: Some(1),
    });
    let _ = link.take_outbox();
    link.get_recording().expect("reading commands nothing");
    assert_eq!(types(&link.take_outbox()), ["get_recording"]);
    assert_eq!(link.upload_recording(&take()), Err(BridgeError::NoToken));
    assert!(link.take_outbox().is_empty());
    // The answer, whole.
    let answer = ServerMessage::Recording { recording: take() }.to_json();
    assert_eq!(
        link.receive(&answer, 1.0),
        Ok(Received::Recording(Box::new(take())))
    );
}

#[test]
fn the_controller_uploads_a_recording_and_a_broken_one_is_refused_here() {
    let mut link = connected(CONTROLLING);
    let _ = link.take_outbox();
    link.upload_recording(&take()).expect("the controller may");
    let sent = link.take_outbox();
    assert_eq!(types(&sent), ["upload_recording"]);
    let Ok(ClientMessage::UploadRecording { recording }) = ClientMessage::parse(&sent[0]) else {
        panic!("not an upload: {}", sent[0]);
    };
    assert_eq!(recording, take(), "sent exactly");
    let mut broken = take();
    broken.samples[10].t_s = 0.0;
    assert!(matches!(
        link.upload_recording(&broken),
        Err(BridgeError::Invalid(why)) if why.contains("sample 10")
    ));
    assert!(link.take_outbox().is_empty());
}
