//! End-to-end tests of `dragteach serve` over its WebSocket, with the simulated sensor and
//! arm: who may command, refused messages, the deadman watchdog, latency, Ctrl-C.

#![allow(clippy::unwrap_used)] // a test fails loudly on a surprise

mod support;

use std::time::{Duration, Instant};

use dragteach_protocol::{ClientMessage, ErrorCode, Mode, ServerMessage};
use support::{Client, Server, TOKEN, norm, sub};

/// Test servers leave the CPU to each other: no spinning before deadlines, normal priority.
const QUIET: &[&str] = &["--no-rt"];

fn push(f: [f64; 3]) -> ClientMessage {
    ClientMessage::VirtualForce {
        force_n: f,
        torque_n_m: None,
    }
}

fn error_code(m: &ServerMessage) -> ErrorCode {
    match m {
        ServerMessage::Error { code, .. } => *code,
        other => panic!("expected an error, got {other:?}"),
    }
}

#[tokio::test(flavor = "current_thread")]
async fn virtual_force_moves_the_arm_that_way_and_release_brings_it_to_rest() {
    let server = Server::start(QUIET);
    let mut c = Client::connect(&server.ws_url(Some(TOKEN))).await;
    assert!(c.hello.control.you_control);
    assert_eq!(
        c.hello.protocol_version,
        dragteach_protocol::PROTOCOL_VERSION
    );
    let start = c
        .wait_state("guiding", None, |s| s.mode == Mode::Guiding)
        .await;
    let f = push([0.0, 15.0, 0.0]);
    let moved = c
        .wait_state("3 cm along +y", Some(&f), |s| {
            s.position_m[1] - start.position_m[1] > 0.03
        })
        .await;
    let d = sub(moved.position_m, start.position_m);
    assert!(d[1] > 2.0 * d[0].abs() && d[1] > 2.0 * d[2].abs(), "{d:?}");
    // Release: zero force, the arm comes to rest.
    let zero = push([0.0; 3]);
    let rest = c
        .wait_state("rest", Some(&zero), |s| norm(s.velocity_m_per_s) < 1e-3)
        .await;
    assert_eq!(rest.mode, Mode::Guiding);
    assert!(!rest.faults.watchdog);
}

#[tokio::test(flavor = "current_thread")]
async fn malformed_messages_get_an_error_and_change_nothing() {
    let server = Server::start(QUIET);
    let mut c = Client::connect(&server.ws_url(Some(TOKEN))).await;
    let before = c
        .wait_state("guiding", None, |s| s.mode == Mode::Guiding)
        .await;
    let oversized = format!(
        r#"{{"type":"virtual_force","force_n":[50,0,0],"pad":"{}"}}"#,
        "x".repeat(20_000)
    );
    let cases: Vec<(String, ErrorCode)> = vec![
        ("not json".into(), ErrorCode::Malformed),
        ("{".into(), ErrorCode::Malformed),
        (r#"{"force_n":[50,0,0]}"#.into(), ErrorCode::Malformed),
        (
            r#"{"type":"fly","force_n":[50,0,0]}"#.into(),
            ErrorCode::UnknownType,
        ),
        (
            r#"{"type":"virtual_force","force_n":[50,0]}"#.into(),
            ErrorCode::Invalid,
        ),
        (
            r#"{"type":"virtual_force","force_n":[1e400,0,0]}"#.into(),
            ErrorCode::Invalid,
        ),
        (
            r#"{"type":"virtual_force","force_n":[5e3,0,0]}"#.into(),
            ErrorCode::Invalid,
        ),
        (
            r#"{"type":"set_params","params":{"kd":-4}}"#.into(),
            ErrorCode::Invalid,
        ),
        (
            r#"{"type":"set_params","params":{"period_s":0.002}}"#.into(),
            ErrorCode::RejectedParams,
        ),
        (
            r#"{"type":"set_params","params":{"ik_method":"sampling","optimize":7}}"#.into(),
            ErrorCode::Invalid,
        ),
        (oversized, ErrorCode::Oversized),
    ];
    for (text, code) in &cases {
        c.send_text(text).await;
        let reply = c.next_reply().await;
        assert_eq!(error_code(&reply), *code, "{text:.80}: {reply:?}");
    }
    c.ws.send(tokio_tungstenite::tungstenite::Message::binary(vec![
        1u8, 2, 3,
    ]))
    .await
    .unwrap();
    assert_eq!(error_code(&c.next_reply().await), ErrorCode::Malformed);
    // Still connected and answering.
    c.send(&ClientMessage::Ping { id: 42 }).await;
    assert!(matches!(
        c.next_reply().await,
        ServerMessage::Pong { id: 42, .. }
    ));
    // Nothing moved, nothing changed.
    let after = c.state().await;
    // The null-space term may still turn the joints; the end effector stays put.
    assert!(norm(sub(after.position_m, before.position_m)) < 5e-4);
    assert_eq!(after.mode, Mode::Guiding);
    assert_eq!(after.virtual_force_n, [0.0; 3]);
    assert!(!after.faults.watchdog && !after.faults.non_finite_force);
}

use futures_util::SinkExt;

#[tokio::test(flavor = "current_thread")]
async fn a_client_without_the_token_only_observes() {
    let server = Server::start(QUIET);
    let mut o = Client::connect(&server.ws_url(None)).await;
    assert!(!o.hello.control.can_control && !o.hello.control.you_control);
    let before = o
        .wait_state("guiding", None, |s| s.mode == Mode::Guiding)
        .await;
    // (The e-stop is the one command an observer may give: see serve_safety.rs.)
    for m in [
        push([0.0, 40.0, 0.0]),
        ClientMessage::RequestControl {},
        ClientMessage::Reset {},
        ClientMessage::Teach {
            action: dragteach_protocol::TeachAction::Record,
            speed: None,
            repeat: false,
        },
    ] {
        o.send(&m).await;
        assert_eq!(error_code(&o.next_reply().await), ErrorCode::Unauthorized);
    }
    let wrong = Client::connect(&server.ws_url(Some("wrong-token"))).await;
    assert!(!wrong.hello.control.can_control);
    // Pushing for half a second moves nothing.
    let t = Instant::now();
    while t.elapsed() < Duration::from_millis(500) {
        o.send(&push([0.0, 40.0, 0.0])).await;
        let _ = o.next().await;
    }
    let after = o.state().await;
    // The null-space term may still turn the joints; the end effector stays put.
    assert!(norm(sub(after.position_m, before.position_m)) < 5e-4);
    assert_eq!(after.virtual_force_n, [0.0; 3]);
    assert_eq!(after.controller, None);
    // A page from another origin is refused; the bridge's own origin is let in.
    let evil = Client::connect_with(
        &server.ws_url(Some(TOKEN)),
        &[("origin", "http://evil.example")],
    )
    .await;
    assert!(evil.is_err(), "a foreign origin was let in");
    let own = format!("http://{}", server.addr);
    let same = Client::connect_with(&server.ws_url(Some(TOKEN)), &[("origin", own.as_str())])
        .await
        .unwrap();
    assert!(same.hello.control.you_control);
}

/// The next `params` announcement (skipping `control` changes).
async fn next_params(c: &mut Client) -> dragteach_protocol::Params {
    loop {
        match c.next_reply().await {
            ServerMessage::Params { params } => return params,
            ServerMessage::Control(_) => {}
            other => panic!("expected params, got {other:?}"),
        }
    }
}

#[tokio::test(flavor = "current_thread")]
async fn accepted_parameters_are_announced_to_every_connection() {
    let server = Server::start(QUIET);
    let mut c = Client::connect(&server.ws_url(Some(TOKEN))).await;
    let mut o = Client::connect(&server.ws_url(None)).await;
    let mut params = c.hello.params.clone();
    params.speed_cap_m_per_s = 0.1;
    params.kd = 0.5;
    c.send(&ClientMessage::SetParams {
        params: params.clone(),
    })
    .await;
    assert_eq!(next_params(&mut c).await, params);
    assert_eq!(next_params(&mut o).await, params);
    // A refused set is not announced, and the one in force stays.
    let mut bad = params.clone();
    bad.speed_cap_m_per_s = -1.0;
    c.send(&ClientMessage::SetParams { params: bad }).await;
    assert!(matches!(c.next_reply().await, ServerMessage::Error { .. }));
    let late = Client::connect(&server.ws_url(None)).await;
    assert_eq!(late.hello.params, params);
}

#[tokio::test(flavor = "current_thread")]
async fn a_second_controller_is_refused_until_the_first_leaves() {
    let server = Server::start(QUIET);
    let mut a = Client::connect(&server.ws_url(Some(TOKEN))).await;
    let mut b = Client::connect(&server.ws_url(Some(TOKEN))).await;
    assert!(a.hello.control.you_control);
    assert!(b.hello.control.can_control && !b.hello.control.you_control);
    assert_eq!(b.hello.control.controller, Some(a.hello.client_id));
    b.send(&push([0.0, 30.0, 0.0])).await;
    assert_eq!(error_code(&b.next_reply().await), ErrorCode::NotController);
    b.send(&ClientMessage::RequestControl {}).await;
    match b.next_reply().await {
        ServerMessage::Error { code, message, .. } => {
            assert_eq!(code, ErrorCode::NotController);
            assert!(
                message.contains(&a.hello.client_id.to_string()),
                "{message}"
            );
        }
        other => panic!("{other:?}"),
    }
    let s = b.state().await;
    assert_eq!(s.controller, Some(a.hello.client_id));
    assert_eq!(s.virtual_force_n, [0.0; 3]);
    // A leaves: B is told, asks, and controls.
    a.ws.close(None).await.unwrap();
    drop(a);
    loop {
        if let ServerMessage::Control(info) = b.next_reply().await {
            assert_eq!(info.controller, None);
            break;
        }
    }
    b.send(&ClientMessage::RequestControl {}).await;
    match b.next_reply().await {
        ServerMessage::Control(info) => assert!(info.you_control),
        other => panic!("{other:?}"),
    }
}

#[tokio::test(flavor = "current_thread")]
async fn the_watchdog_stops_motion_when_the_controller_stops_refreshing_or_vanishes() {
    let server = Server::start(QUIET);
    let mut a = Client::connect(&server.ws_url(Some(TOKEN))).await;
    let mut o = Client::connect(&server.ws_url(None)).await;
    let f = push([0.0, 20.0, 0.0]);
    let moving = a
        .wait_state("moving", Some(&f), |s| s.velocity_m_per_s[1] > 0.05)
        .await;
    // The observer's states from here on (not what queued up for it while A dragged).
    o.wait_state("the drag", None, |s| s.t_s >= moving.t_s)
        .await;
    // 1. A stops refreshing but stays connected: the deadman drops the force.
    let stopped_at = Instant::now();
    let s = o
        .wait_still("the watchdog", None, |s| s.faults.watchdog)
        .await;
    assert_eq!(s.virtual_force_n, [0.0; 3]);
    assert!(stopped_at.elapsed() < Duration::from_secs(3));
    let p = s.position_m;
    let later = o
        .wait_state("0.3 s later", None, |x| x.t_s > s.t_s + 0.3)
        .await;
    assert!(
        norm(sub(later.position_m, p)) < 2e-3,
        "{:?}",
        later.position_m
    );

    // 2. A drags again, then vanishes without a close frame.
    a.wait_state("moving again", Some(&f), |s| {
        !s.faults.watchdog && s.velocity_m_per_s[1] > 0.05
    })
    .await;
    let vanished_at = Instant::now();
    drop(a);
    let s = o
        .wait_state("rest after drop", None, |s| {
            s.controller.is_none()
                && s.virtual_force_n == [0.0; 3]
                && norm(s.velocity_m_per_s) < 1e-3
        })
        .await;
    assert!(s.faults.watchdog);
    assert!(vanished_at.elapsed() < Duration::from_secs(3));
}

#[tokio::test(flavor = "current_thread")]
async fn estop_latches_until_reset() {
    let server = Server::start(QUIET);
    let mut a = Client::connect(&server.ws_url(Some(TOKEN))).await;
    let mut b = Client::connect(&server.ws_url(Some(TOKEN))).await;
    let f = push([0.0, 20.0, 0.0]);
    a.wait_state("moving", Some(&f), |s| s.velocity_m_per_s[1] > 0.05)
        .await;
    // Any token holder may stop the arm, controller or not.
    b.send(&ClientMessage::Estop {}).await;
    let s = a
        .wait_state("e-stopped", Some(&f), |s| s.mode == Mode::EStopped)
        .await;
    let later = a
        .wait_state("0.3 s later", Some(&f), |x| x.t_s > s.t_s + 0.3)
        .await;
    assert_eq!(later.mode, Mode::EStopped);
    assert!(norm(sub(later.position_m, s.position_m)) < 2e-3);
    a.send(&ClientMessage::Reset {}).await;
    a.wait_state("guiding again", Some(&f), |s| {
        s.mode == Mode::Guiding && s.velocity_m_per_s[1] > 0.05
    })
    .await;
}

#[tokio::test(flavor = "current_thread")]
async fn virtual_force_to_state_latency() {
    let server = Server::start(QUIET);
    let mut c = Client::connect(&server.ws_url(Some(TOKEN))).await;
    c.wait_state("guiding", None, |s| s.mode == Mode::Guiding)
        .await;
    let mut latencies_ms = Vec::new();
    for i in 0..60u32 {
        // Small forces under the deadband: nothing moves, the value is still reported.
        let fx = 0.01 * f64::from(i % 7 + 1) + 0.001 * f64::from(i);
        let m = push([fx, 0.0, 0.0]);
        // Send at varying phases of the state period, not right after a state.
        tokio::time::sleep(Duration::from_micros(u64::from(i) * 1_370 % 6_000)).await;
        let sent = Instant::now();
        c.send(&m).await;
        loop {
            let m = c.next().await;
            let ServerMessage::State(s) = m else {
                panic!("unexpected reply {m:?}");
            };
            if s.virtual_force_n[0] == fx {
                latencies_ms.push(sent.elapsed().as_secs_f64() * 1e3);
                break;
            }
            assert!(
                sent.elapsed() < support::WAIT,
                "the force {fx} never showed up: {:?} {:?}",
                s.virtual_force_n,
                s.mode
            );
        }
    }
    latencies_ms.sort_by(f64::total_cmp);
    let q = |p: f64| latencies_ms[((latencies_ms.len() - 1) as f64 * p).round() as usize];
    eprintln!(
        "virtual_force -> state latency over {} samples: p50 {:.2} ms, p90 {:.2} ms, max {:.2} ms (state every {:.1} ms)",
        latencies_ms.len(),
        q(0.5),
        q(0.9),
        q(1.0),
        1e3 / c.hello.state_rate_hz
    );
    assert!(q(0.5) < 50.0, "median latency {:.1} ms", q(0.5));
}

#[tokio::test(flavor = "current_thread")]
async fn teach_records_a_drag_and_replays_it_through_the_controller() {
    use dragteach_protocol::{TeachAction, TeachState};
    let teach = |action| ClientMessage::Teach {
        action,
        speed: Some(2.0),
        repeat: false,
    };
    // A second's deadman: a loaded machine stalls this client for more than the default
    // quarter second now and then, which stops the replay short of the recording's end (as
    // it should); the deadman under a replay is serve_safety's test, not this one's.
    let server = Server::start(&["--no-rt", "--deadman-s", "1.0"]);
    let mut c = Client::connect(&server.ws_url(Some(TOKEN))).await;
    let start = c
        .wait_state("guiding", None, |s| s.mode == Mode::Guiding)
        .await;
    c.send(&teach(TeachAction::Replay)).await;
    assert_eq!(error_code(&c.next_reply().await), ErrorCode::Invalid);
    c.send(&teach(TeachAction::Record)).await;
    let f = push([0.0, 20.0, 0.0]);
    let end = c
        .wait_state("dragged 4 cm", Some(&f), |s| {
            s.teach.state == TeachState::Recording && s.position_m[1] - start.position_m[1] > 0.04
        })
        .await;
    c.send(&push([0.0; 3])).await;
    c.send(&teach(TeachAction::Stop)).await;
    let rest = c
        .wait_state("stopped at rest", None, |s| {
            s.teach.state == TeachState::Idle && norm(s.velocity_m_per_s) < 1e-3
        })
        .await;
    assert!(rest.teach.samples > 20, "{:?}", rest.teach);
    // Pull the arm back toward the start, then replay: it goes along the recording again.
    let back = push([0.0, -20.0, 0.0]);
    c.wait_state("back near the start", Some(&back), |s| {
        s.position_m[1] < start.position_m[1] + 0.01
    })
    .await;
    // The controlling client keeps the replay alive (a zero virtual force, as a page does
    // when nothing drags).
    let zero = push([0.0; 3]);
    c.send(&zero).await;
    c.send(&teach(TeachAction::Replay)).await;
    c.wait_state("tracking", Some(&zero), |s| s.mode == Mode::Tracking)
        .await;
    c.wait_state("passing the recorded point", Some(&zero), |s| {
        s.mode == Mode::Tracking && norm(sub(s.position_m, end.position_m)) < 0.005
    })
    .await;
    let done = c
        .wait_state("replayed to the end", Some(&zero), |s| {
            s.teach.state == TeachState::Idle && s.mode == Mode::Guiding
        })
        .await;
    assert!(
        done.position_m[1] > end.position_m[1] - 0.005,
        "replay ended at {:?}, short of {:?}",
        done.position_m,
        end.position_m
    );
}

#[tokio::test(flavor = "current_thread")]
async fn a_recording_downloads_uploads_back_and_replays_as_uploaded() {
    use dragteach_protocol::{TeachAction, TeachState};
    use dragteach_teach::{Recording, Sample};
    let teach = |action| ClientMessage::Teach {
        action,
        speed: Some(2.0),
        repeat: false,
    };
    let reason = |m: &ServerMessage| match m {
        ServerMessage::Error { message, .. } => message.clone(),
        other => panic!("expected an error, got {other:?}"),
    };
    let server = Server::start(&["--no-rt", "--deadman-s", "1.0"]);
    let mut c = Client::connect(&server.ws_url(Some(TOKEN))).await;
    let mut observer = Client::connect(&server.ws_url(None)).await;
    let start = c
        .wait_state("guiding", None, |s| s.mode == Mode::Guiding)
        .await;
    c.send(&ClientMessage::GetRecording {}).await;
    assert_eq!(error_code(&c.next_reply().await), ErrorCode::Unavailable);

    // Record a drag of 4 cm along y.
    c.send(&teach(TeachAction::Record)).await;
    let f = push([0.0, 20.0, 0.0]);
    let end = c
        .wait_state("dragged 4 cm", Some(&f), |s| {
            s.teach.state == TeachState::Recording && s.position_m[1] - start.position_m[1] > 0.04
        })
        .await;
    c.send(&push([0.0; 3])).await;
    c.send(&teach(TeachAction::Stop)).await;
    let rest = c
        .wait_state("stopped at rest", None, |s| {
            s.teach.state == TeachState::Idle && norm(s.velocity_m_per_s) < 1e-3
        })
        .await;

    // Anyone may download it, observers too.
    observer.send(&ClientMessage::GetRecording {}).await;
    let ServerMessage::Recording { recording } = observer.next_reply().await else {
        panic!("no recording");
    };
    assert_eq!(recording.samples.len(), rest.teach.samples);
    assert!(recording.validate(4).is_ok());
    let last = recording.samples.last().unwrap();
    assert!(
        last.position_m[1] - start.position_m[1] > 0.04,
        "the recording ends at {:?}, short of the drag's 4 cm",
        last.position_m
    );

    // The same path backwards, uploaded: from where the arm is back to where the drag began.
    let duration = recording.duration_s();
    let mut samples: Vec<Sample> = recording
        .samples
        .iter()
        .rev()
        .map(|s| Sample {
            t_s: duration - s.t_s,
            ..s.clone()
        })
        .collect();
    samples.dedup_by(|b, a| b.t_s <= a.t_s);
    let backwards = Recording {
        name: "backwards".into(),
        samples,
        ..recording.clone()
    };
    let upload = |r: &Recording| ClientMessage::UploadRecording {
        recording: r.clone(),
    };
    // Observers may not upload.
    observer.send(&upload(&backwards)).await;
    assert_eq!(
        error_code(&observer.next_reply().await),
        ErrorCode::Unauthorized
    );
    // Not this robot's: the joints put its tool elsewhere; a joint past its limit; four
    // joints of another count. Each is refused with the sample and the reason.
    let mut moved = backwards.clone();
    moved.samples[3].q_rad[1] += 0.2;
    c.send(&upload(&moved)).await;
    let why = reason(&c.next_reply().await);
    assert!(
        why.contains("sample 3") && why.contains("another robot"),
        "{why}"
    );
    let mut past = backwards.clone();
    past.samples[5].q_rad[0] = 10.0;
    c.send(&upload(&past)).await;
    let why = reason(&c.next_reply().await);
    assert!(why.contains("sample 5") && why.contains("limits"), "{why}");
    let mut short = backwards.clone();
    for s in &mut short.samples {
        s.q_rad.pop();
    }
    c.send(&upload(&short)).await;
    let why = reason(&c.next_reply().await);
    assert!(why.contains("wrong number of joints"), "{why}");
    // The refusals left the bridge's own recording.
    c.send(&ClientMessage::GetRecording {}).await;
    let ServerMessage::Recording { recording: held } = c.next_reply().await else {
        panic!("no recording");
    };
    assert_eq!(held, recording);

    c.send(&upload(&backwards)).await;
    c.send(&ClientMessage::GetRecording {}).await;
    let ServerMessage::Recording { recording: held } = c.next_reply().await else {
        panic!("the upload was refused");
    };
    assert_eq!(held, backwards);
    let state = c.state().await;
    assert_eq!(state.teach.samples, backwards.samples.len());

    // Replayed, the arm goes back along the uploaded path to where the drag began.
    let zero = push([0.0; 3]);
    c.send(&zero).await;
    c.send(&teach(TeachAction::Replay)).await;
    c.wait_state("replaying", Some(&zero), |s| {
        s.teach.state == TeachState::Replaying
    })
    .await;
    // Busy while it replays: the upload is refused and the replay goes on.
    c.send(&upload(&recording)).await;
    let why = loop {
        match c.next().await {
            ServerMessage::State(_) => c.send(&zero).await,
            other => break reason(&other),
        }
    };
    assert!(why.contains("replaying"), "{why}");
    let first = backwards.samples.last().unwrap().position_m;
    c.wait_state("passing the start of the drag", Some(&zero), |s| {
        s.mode == Mode::Tracking && norm(sub(s.position_m, first)) < 0.005
    })
    .await;
    let done = c
        .wait_state("replayed to the end", Some(&zero), |s| {
            s.teach.state == TeachState::Idle && s.mode == Mode::Guiding
        })
        .await;
    assert!(
        done.position_m[1] < end.position_m[1] - 0.03,
        "the replay ended at {:?}, not back near {:?}",
        done.position_m,
        first
    );
}

#[tokio::test(flavor = "current_thread")]
async fn without_a_token_given_a_random_one_is_printed_and_works() {
    let server = Server::start_with(QUIET);
    let url = loop {
        let line = server.stdout.recv_timeout(support::WAIT).unwrap();
        if let Some(rest) = line.strip_prefix("dragteach serve: WebSocket ") {
            break rest.to_string();
        }
    };
    let token = url.split("token=").nth(1).unwrap().to_string();
    assert!(token.len() >= 32, "{token}");
    let with = Client::connect(&url).await;
    assert!(with.hello.control.can_control && with.hello.control.you_control);
    let guess = Client::connect(&server.ws_url(Some(TOKEN))).await;
    assert!(!guess.hello.control.can_control);
    // Two servers do not share a token.
    let other = Server::start_with(QUIET);
    let other_url = loop {
        let line = other.stdout.recv_timeout(support::WAIT).unwrap();
        if let Some(rest) = line.strip_prefix("dragteach serve: WebSocket ") {
            break rest.to_string();
        }
    };
    assert!(!other_url.ends_with(&token));
}

#[test]
fn ctrl_c_brings_the_arm_to_rest_and_disables_it() {
    let mut server = Server::start(QUIET);
    std::thread::sleep(Duration::from_millis(300));
    support::interrupt(&server.child);
    let deadline = Instant::now() + support::WAIT;
    let mut said = Vec::new();
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        match server.stdout.recv_timeout(left) {
            Ok(line) => said.push(line),
            Err(_) => break,
        }
    }
    let status = server.child.wait().unwrap();
    assert!(status.success(), "{status:?}");
    assert!(
        said.iter()
            .any(|l| l.contains("came to rest and was disabled")),
        "{said:?}"
    );
}
