//! Round trips and refusals of the protocol messages.

// A test fails loudly on a surprise: unwrap is the point here.
#![allow(clippy::unwrap_used)]

use dragteach_protocol::{
    ClientMessage, ControlInfo, ErrorCode, MAX_CLIENT_MESSAGE_BYTES, PROTOCOL_VERSION, Params,
    ProtocolError, ServerMessage, TeachAction,
};

#[test]
fn every_client_message_round_trips() {
    let messages = vec![
        ClientMessage::VirtualForce {
            force_n: [1.5, -2.0, 0.0],
            torque_n_m: None,
        },
        ClientMessage::SetParams {
            params: Params::default(),
        },
        ClientMessage::Estop {},
        ClientMessage::Reset {},
        ClientMessage::Tare {},
        ClientMessage::Teach {
            action: TeachAction::Replay,
            speed: Some(0.5),
            repeat: true,
        },
        ClientMessage::Teach {
            action: TeachAction::Record,
            speed: None,
            repeat: false,
        },
        ClientMessage::RequestControl {},
        ClientMessage::ReleaseControl {},
        ClientMessage::Ping { id: 7 },
    ];
    for m in messages {
        let text = m.to_json();
        assert!(
            text.contains(&format!("\"type\":\"{}\"", m.type_name())),
            "{text}"
        );
        assert_eq!(ClientMessage::parse(&text).unwrap(), m, "{text}");
    }
}

#[test]
fn unit_messages_parse_from_the_bare_tag() {
    assert_eq!(
        ClientMessage::parse(r#"{"type":"estop"}"#).unwrap(),
        ClientMessage::Estop {}
    );
    assert_eq!(
        ClientMessage::parse(r#"{"type":"teach","action":"stop"}"#).unwrap(),
        ClientMessage::Teach {
            action: TeachAction::Stop,
            speed: None,
            repeat: false
        }
    );
}

#[test]
fn partial_params_take_the_defaults_and_unknown_params_are_refused() {
    let m = ClientMessage::parse(r#"{"type":"set_params","params":{"kd":0.5}}"#).unwrap();
    let ClientMessage::SetParams { params } = m else {
        panic!("not set_params: {m:?}");
    };
    assert_eq!(params.kd, 0.5);
    assert_eq!(
        params.admittance_m_per_n_s,
        Params::default().admittance_m_per_n_s
    );

    let e = ClientMessage::parse(r#"{"type":"set_params","params":{"kdd":0.5}}"#).unwrap_err();
    assert_eq!(e.code(), ErrorCode::Invalid);
    assert!(e.to_string().contains("kdd"), "{e}");

    let e = ClientMessage::parse(r#"{"type":"set_params","params":{"kd":-1}}"#).unwrap_err();
    assert_eq!(e.code(), ErrorCode::Invalid);
    assert!(e.to_string().contains("kd"), "{e}");
}

#[test]
fn malformed_text_is_malformed() {
    for text in [
        "",
        "{",
        "null",
        "[1,2]",
        r#"{"force_n":[1,2,3]}"#,
        r#"{"type":5}"#,
    ] {
        let e = ClientMessage::parse(text).unwrap_err();
        assert_eq!(e.code(), ErrorCode::Malformed, "{text:?}: {e}");
    }
}

#[test]
fn unknown_type_is_named_in_the_error() {
    let e = ClientMessage::parse(r#"{"type":"launch_missiles"}"#).unwrap_err();
    assert_eq!(
        e,
        ProtocolError::UnknownType {
            type_name: "launch_missiles".into(),
            version: PROTOCOL_VERSION
        }
    );
    assert!(e.to_string().contains("launch_missiles"));
}

#[test]
fn wrong_fields_are_invalid() {
    for text in [
        r#"{"type":"virtual_force"}"#,
        r#"{"type":"virtual_force","force_n":[1,2]}"#,
        r#"{"type":"virtual_force","force_n":"big"}"#,
        r#"{"type":"virtual_force","force_n":[1,2,3],"extra":1}"#,
        r#"{"type":"estop","now":true}"#,
        r#"{"type":"teach","action":"dance"}"#,
        r#"{"type":"ping"}"#,
    ] {
        let e = ClientMessage::parse(text).unwrap_err();
        assert_eq!(e.code(), ErrorCode::Invalid, "{text:?}: {e}");
    }
}

#[test]
fn out_of_range_numbers_are_refused() {
    for text in [
        r#"{"type":"virtual_force","force_n":[1e9,0,0]}"#,
        r#"{"type":"virtual_force","force_n":[1e999,0,0]}"#,
        r#"{"type":"teach","action":"replay","speed":5}"#,
    ] {
        assert!(ClientMessage::parse(text).is_err(), "{text}");
    }
    // NaN is not JSON.
    assert!(ClientMessage::parse(r#"{"type":"virtual_force","force_n":[NaN,0,0]}"#).is_err());
    // Constructed directly, validate catches it.
    let m = ClientMessage::VirtualForce {
        force_n: [f64::NAN, 0.0, 0.0],
        torque_n_m: None,
    };
    assert_eq!(m.validate().unwrap_err().code(), ErrorCode::Invalid);
}

#[test]
fn oversized_is_refused_before_parsing() {
    let pad = "x".repeat(MAX_CLIENT_MESSAGE_BYTES);
    let text = format!(r#"{{"type":"ping","id":1,"pad":"{pad}"}}"#);
    let e = ClientMessage::parse(&text).unwrap_err();
    assert_eq!(e.code(), ErrorCode::Oversized);
    assert!(
        e.to_string()
            .contains(&MAX_CLIENT_MESSAGE_BYTES.to_string())
    );
}

#[test]
fn server_error_carries_code_and_request() {
    let e = ClientMessage::parse(r#"{"type":"virtual_force"}"#).unwrap_err();
    let m = ServerMessage::from_error(&e);
    let text = m.to_json();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(v["type"], "error");
    assert_eq!(v["code"], "invalid");
    assert_eq!(v["request"], "virtual_force");
    assert!(v["message"].as_str().unwrap().contains("force_n"));
    assert_eq!(ServerMessage::parse(&text).unwrap(), m);
}

#[test]
fn control_message_round_trips() {
    let m = ServerMessage::Control(ControlInfo {
        you_control: false,
        can_control: true,
        controller: Some(3),
    });
    let text = m.to_json();
    assert!(text.starts_with(r#"{"type":"control""#), "{text}");
    assert_eq!(ServerMessage::parse(&text).unwrap(), m);
}

/// A program of `n` waypoints as an `upload_program` text.
fn upload_of(n: usize) -> String {
    let robot = dragteach_core::Robot::paper_arm();
    let mut program = dragteach_teach::Program::new("many".into());
    let mut q = robot.home();
    for k in 0..n {
        q[0] = -1.0 + 2.0 * k as f64 / n as f64;
        program.waypoints.push(dragteach_teach::Waypoint::taught(
            &robot,
            &q,
            format!("P{k}"),
        ));
    }
    ClientMessage::UploadProgram {
        program: program.into(),
    }
    .to_json()
}

#[test]
fn a_program_upload_may_be_larger_than_other_messages_but_not_without_bound() {
    let text = upload_of(300);
    assert!(
        text.len() > MAX_CLIENT_MESSAGE_BYTES,
        "{} bytes",
        text.len()
    );
    let ClientMessage::UploadProgram { program } = ClientMessage::parse(&text).unwrap() else {
        panic!("not an upload");
    };
    // The wire form converts to the teach crate's program and back unchanged.
    let teach: dragteach_teach::Program = program.clone().into();
    assert_eq!(teach.waypoints.len(), 300);
    assert_eq!(dragteach_protocol::Program::from(teach), program);
    let huge = upload_of(4000);
    let e = ClientMessage::parse(&huge).unwrap_err();
    assert_eq!(e.code(), ErrorCode::Oversized, "{e}");
    // A large message of another type is still refused by the smaller limit.
    let pad = "x".repeat(2 * MAX_CLIENT_MESSAGE_BYTES);
    let e = ClientMessage::parse(&format!(r#"{{"type":"ping","id":1,"pad":"{pad}"}}"#));
    assert!(
        e.unwrap_err()
            .to_string()
            .contains(&MAX_CLIENT_MESSAGE_BYTES.to_string())
    );
}

#[test]
fn program_commands_check_the_speed_override() {
    for (text, ok) in [
        (r#"{"type":"program","action":"run"}"#, true),
        (
            r#"{"type":"program","action":"run","speed_override":0.1}"#,
            true,
        ),
        (
            r#"{"type":"program","action":"run","speed_override":0.05}"#,
            false,
        ),
        (
            r#"{"type":"program","action":"step","speed_override":1.5}"#,
            false,
        ),
        (r#"{"type":"program","action":"set_override"}"#, false),
        (r#"{"type":"program","action":"rewind"}"#, false),
    ] {
        let parsed = ClientMessage::parse(text);
        assert_eq!(parsed.is_ok(), ok, "{text}: {parsed:?}");
        if let Err(e) = parsed {
            assert_eq!(e.code(), ErrorCode::Invalid, "{text}");
        }
    }
    assert_eq!(
        dragteach_protocol::SPEED_OVERRIDE_RANGE,
        dragteach_teach::OVERRIDE_RANGE
    );
}

#[test]
fn a_refused_programs_issues_go_by_waypoint_part_and_kind_and_round_trip() {
    use dragteach_core::{AdmittanceParams, Robot, SafetyConfig};
    use dragteach_protocol::{ProgramIssue, ProgramPart};
    use dragteach_teach::program::many_waypoints;
    use dragteach_teach::{CheckContext, plan};
    let robot = Robot::paper_arm();
    let mut program = many_waypoints(&robot, 3);
    program.waypoints[1].q_rad = None;
    program.waypoints[1].position_m = [2.0, 0.0, 0.3];
    let (params, safety) = (AdmittanceParams::default(), SafetyConfig::default());
    let cx = CheckContext {
        robot: &robot,
        params: &params,
        safety: &safety,
    };
    let report = plan(&program, &cx).expect_err("a point 2 m away");
    let issues: Vec<ProgramIssue> = report.issues.iter().map(Into::into).collect();
    assert!(
        issues.iter().any(|i| i.waypoint == 1
            && i.part == ProgramPart::Point
            && i.kind == "unreachable"
            && i.message.starts_with("out of reach")),
        "{issues:?}"
    );
    assert!(issues.iter().all(|i| !i.kind.is_empty()), "{issues:?}");
    let m = ServerMessage::Error {
        message: report.to_string(),
        code: ErrorCode::RejectedProgram,
        request: Some("upload_program".into()),
        issues: Some(issues.clone()),
    };
    let text = m.to_json();
    assert!(text.contains(r#""kind":"unreachable""#), "{text}");
    assert_eq!(ServerMessage::parse(&text).unwrap(), m);
    // Back on the page, each is an issue of the same waypoint and part, in the same words.
    let back: Vec<dragteach_teach::Issue> = issues.iter().map(Into::into).collect();
    for (b, r) in back.iter().zip(&report.issues) {
        assert_eq!(
            (b.waypoint, b.part, &b.message),
            (r.waypoint, r.part, &r.message)
        );
    }
    // Another error carries none, and says nothing of them.
    let other = ServerMessage::Error {
        message: "no".into(),
        code: ErrorCode::Invalid,
        request: None,
        issues: None,
    };
    assert!(!other.to_json().contains("issues"));
}

/// A recording of the paper's arm of `n` samples at 200 Hz, as the bridge records one.
fn recording_of(n: usize) -> dragteach_teach::Recording {
    let robot = dragteach_core::Robot::paper_arm();
    let mut q = robot.home();
    let samples = (0..n)
        .map(|k| {
            q[0] = -1.0 + 2.0 * k as f64 / n as f64;
            let p = robot.fk(&q);
            dragteach_teach::Sample {
                t_s: 0.005 * k as f64,
                q_rad: q.as_slice()[..4].to_vec(),
                position_m: [p.x, p.y, p.z],
                force_n: [1.0 / 3.0, 0.0, -2.0],
            }
        })
        .collect();
    dragteach_teach::Recording {
        version: dragteach_teach::RECORDING_VERSION,
        name: "long".into(),
        samples,
    }
}

#[test]
fn a_recording_upload_may_be_larger_than_a_program_but_not_without_bound() {
    let recording = recording_of(20_000);
    let text = ClientMessage::UploadRecording {
        recording: recording.clone(),
    }
    .to_json();
    assert!(
        text.len() > dragteach_protocol::MAX_PROGRAM_MESSAGE_BYTES,
        "{} bytes",
        text.len()
    );
    // Every number comes back exactly.
    assert_eq!(
        ClientMessage::parse(&text).unwrap(),
        ClientMessage::UploadRecording { recording }
    );
    let pad = "x".repeat(dragteach_protocol::MAX_RECORDING_MESSAGE_BYTES);
    let e = ClientMessage::parse(&format!(
        r#"{{"type":"upload_recording","recording":"{pad}"}}"#
    ))
    .unwrap_err();
    assert_eq!(e.code(), ErrorCode::Oversized, "{e}");
    // An upload_program is held to its own limit, even when it is no larger than a
    // recording may be.
    let pad = "x".repeat(2 * dragteach_protocol::MAX_PROGRAM_MESSAGE_BYTES);
    let e = ClientMessage::parse(&format!(r#"{{"type":"upload_program","program":"{pad}"}}"#))
        .unwrap_err();
    assert!(
        e.to_string()
            .contains(&dragteach_protocol::MAX_PROGRAM_MESSAGE_BYTES.to_string()),
        "{e}"
    );
}

#[test]
fn a_recording_that_is_not_one_is_refused_with_the_sample_and_the_reason() {
    let mut recording = recording_of(10);
    recording.samples[4].t_s = recording.samples[3].t_s;
    let text = ClientMessage::UploadRecording { recording }.to_json();
    let e = ClientMessage::parse(&text).unwrap_err();
    assert_eq!(e.code(), ErrorCode::Invalid, "{e}");
    assert!(e.to_string().contains("sample 4"), "{e}");
    let mut recording = recording_of(10);
    recording.samples[7].q_rad.pop();
    let e =
        ClientMessage::parse(&ClientMessage::UploadRecording { recording }.to_json()).unwrap_err();
    assert!(e.to_string().contains("wrong number of joints"), "{e}");
    // A NaN is written as null, which is no number.
    let mut recording = recording_of(10);
    recording.samples[2].force_n[1] = f64::NAN;
    let text = ClientMessage::UploadRecording { recording }.to_json();
    assert!(ClientMessage::parse(&text).is_err());
}
