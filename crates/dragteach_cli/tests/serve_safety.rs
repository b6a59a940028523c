//! End-to-end tests of the safety side of `dragteach serve`: the safety configuration
//! (`--safety`, its ceilings in `set_params`, `hello.safety`), the e-stop (any connection,
//! never refused, not delayed by a backlog), replays under the deadman and stopped by a push
//! or a faulted sensor, and the envelope's flags in `state`. The arm's motion is judged from
//! the joints and commands the states carry, not from the flags the bridge sets.

#![allow(clippy::unwrap_used)] // a test fails loudly on a surprise

mod support;

use std::path::PathBuf;
use std::time::{Duration, Instant};

use dragteach_core::safety::WatchedPoints;
use dragteach_core::{JointVector, Robot, SafetyConfig};
use dragteach_protocol::{
    BridgeState, ClientMessage, ErrorCode, Mode, ServerMessage, TeachAction, TeachState,
};
use futures_util::{SinkExt, StreamExt};
use support::{Client, Emit, SensorEmulator, Server, TOKEN, norm, sub};
use tokio_tungstenite::tungstenite::Message;

/// Test servers leave the CPU to each other: no spinning before deadlines, normal priority.
const QUIET: &[&str] = &["--spin-us", "0", "--rt-priority", "0"];

fn push(f: [f64; 3]) -> ClientMessage {
    ClientMessage::VirtualForce {
        force_n: f,
        torque_n_m: None,
    }
}

fn teach(action: TeachAction, repeat: bool) -> ClientMessage {
    ClientMessage::Teach {
        action,
        speed: None,
        repeat,
    }
}

fn q_of(s: &BridgeState) -> JointVector {
    let mut q = JointVector::zeros();
    for (i, v) in s.q_rad.iter().enumerate() {
        q[i] = *v;
    }
    q
}

fn q_command_of(s: &BridgeState) -> JointVector {
    let mut q = JointVector::zeros();
    for (i, v) in s.q_command_rad.iter().enumerate() {
        q[i] = *v;
    }
    q
}

/// The tool point the command asks for.
fn commanded_tool(robot: &Robot, s: &BridgeState) -> [f64; 3] {
    let p = robot.fk(&q_command_of(s));
    [p.x, p.y, p.z]
}

/// A file in the temporary directory, removed on drop.
struct TempFile(PathBuf);

impl TempFile {
    fn new(name: &str, text: &str) -> Self {
        let path = std::env::temp_dir().join(format!("dragteach-{}-{name}", std::process::id()));
        std::fs::write(&path, text).unwrap();
        Self(path)
    }

    fn path(&self) -> &str {
        self.0.to_str().unwrap()
    }
}

impl Drop for TempFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

/// The server's clock at the moment the next message on this connection is handled: a
/// ping's pong. Messages sent after it arrive later.
async fn server_now(c: &mut Client, id: u64) -> f64 {
    c.send(&ClientMessage::Ping { id }).await;
    loop {
        if let ServerMessage::Pong { id: got, t_s } = c.next_reply().await
            && got == id
        {
            return t_s;
        }
    }
}

/// States from now until `seconds` of bridge time have passed, resending `keep` every
/// 50 ms when given.
async fn states_for(
    c: &mut Client,
    seconds: f64,
    keep: Option<&ClientMessage>,
) -> Vec<BridgeState> {
    let first = c.state().await;
    let end = first.t_s + seconds;
    let mut out = vec![first];
    let mut last_keep = None;
    loop {
        c.keep_alive(keep, &mut last_keep).await;
        let s = c.state().await;
        let done = s.t_s >= end;
        out.push(s);
        if done {
            return out;
        }
    }
}

/// Every message that arrives for `seconds` of wall time.
async fn messages_for(c: &mut Client, seconds: f64) -> Vec<ServerMessage> {
    let end = Instant::now() + Duration::from_secs_f64(seconds);
    let mut out = Vec::new();
    while Instant::now() < end {
        out.push(c.next().await);
    }
    out
}

/// The first state from which the measured joints never change again.
fn first_frozen(states: &[BridgeState]) -> usize {
    let last = q_of(states.last().unwrap());
    let mut k = states.len() - 1;
    while k > 0 && q_of(&states[k - 1]) == last {
        k -= 1;
    }
    k
}

/// The farthest the measured tool point went from the first state's, m.
fn travel(states: &[BridgeState]) -> f64 {
    let p0 = states[0].position_m;
    states
        .iter()
        .map(|s| norm(sub(s.position_m, p0)))
        .fold(0.0, f64::max)
}

#[tokio::test(flavor = "current_thread")]
async fn set_params_past_a_ceiling_is_refused_naming_it_and_nothing_changes() {
    let config = TempFile::new(
        "ceilings.json",
        r#"{"ceilings": {"speed_cap_m_per_s": 0.1}, "floors": {"deadband_n": 3.0},
            "zones": [{"name": "table", "kind": "floor", "z_m": 0.0}]}"#,
    );
    let mut args = QUIET.to_vec();
    args.extend(["--safety", config.path()]);
    let server = Server::start(&args);
    // The starting parameters were fitted, and it said so.
    let mut said = Vec::new();
    while let Ok(line) = server.stdout.recv_timeout(Duration::from_millis(300)) {
        said.push(line);
    }
    assert!(
        said.iter().any(|l| l
            == "dragteach serve: safety: speed_cap_m_per_s lowered from 0.25 to its ceiling 0.1"),
        "{said:?}"
    );
    assert!(
        said.iter()
            .any(|l| l.contains("deadband_n raised from 2.0 to its floor 3.0")),
        "{said:?}"
    );
    let mut c = Client::connect(&server.ws_url(Some(TOKEN))).await;
    // hello carries the configuration as given.
    let expected = SafetyConfig::from_json(&std::fs::read_to_string(&config.0).unwrap()).unwrap();
    let got = SafetyConfig::try_from(c.hello.safety.clone().expect("hello.safety")).unwrap();
    assert_eq!(got, expected);
    let start = c.hello.params.clone();
    assert_eq!(start.speed_cap_m_per_s, 0.1);
    assert_eq!(start.deadband_n, 3.0);

    let cases = [
        ("speed_cap_m_per_s", 0.2, "0.1"),
        ("saturation_n", 200.0, "60"),
        ("deadband_n", 1.0, "3"),
        ("replay_stop_force_n", 50.0, "20"),
    ];
    for (field, value, bound) in cases {
        let mut p = start.clone();
        match field {
            "speed_cap_m_per_s" => p.speed_cap_m_per_s = value,
            "saturation_n" => p.saturation_n = value,
            "deadband_n" => p.deadband_n = value,
            _ => p.replay_stop_force_n = value,
        }
        c.send(&ClientMessage::SetParams { params: p }).await;
        match c.next_reply().await {
            ServerMessage::Error { code, message, .. } => {
                assert_eq!(code, ErrorCode::RejectedParams, "{message}");
                assert!(
                    message.contains(field) && message.contains(bound),
                    "{field}: {message}"
                );
            }
            other => panic!("{field}: expected an error, got {other:?}"),
        }
    }
    // Nothing was announced, nothing changed: no `params` came, a newcomer sees the starting
    // set, and a hard drag moves the commanded tool point no faster than the fitted cap.
    let after = messages_for(&mut c, 0.3).await;
    assert!(
        !after
            .iter()
            .any(|m| matches!(m, ServerMessage::Params { .. })),
        "a refused set was announced"
    );
    let late = Client::connect(&server.ws_url(None)).await;
    assert_eq!(late.hello.params, start);
    let robot = Robot::paper_arm();
    let f = push([0.0, 60.0, 0.0]);
    let states = states_for(&mut c, 1.5, Some(&f)).await;
    let mut fastest: f64 = 0.0;
    for w in states.windows(2) {
        let dt = w[1].t_s - w[0].t_s;
        if dt > 0.0 {
            let v = norm(sub(
                commanded_tool(&robot, &w[1]),
                commanded_tool(&robot, &w[0]),
            )) / dt;
            fastest = fastest.max(v);
        }
    }
    assert!(
        fastest > 0.07 && fastest <= 0.1 * 1.001,
        "fastest commanded tool speed {fastest} m/s under a cap of 0.1"
    );
}

#[tokio::test(flavor = "current_thread")]
async fn the_envelope_flags_reach_the_clients_and_the_commands_keep_the_zones() {
    let example = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../assets/safety/example.json"
    );
    let mut args = QUIET.to_vec();
    args.extend(["--safety", example]);
    let server = Server::start(&args);
    let mut c = Client::connect(&server.ws_url(Some(TOKEN))).await;
    let mut o = Client::connect(&server.ws_url(None)).await;
    let safety = SafetyConfig::try_from(o.hello.safety.clone().unwrap()).unwrap();
    assert_eq!(safety.zone_specs().len(), 2);
    // Down onto the table (z = 0.05 m) and along it.
    let f = push([0.0, 20.0, -60.0]);
    let robot = Robot::paper_arm();
    let (mut bound, mut sliding, mut optimizing) = (Vec::<String>::new(), false, false);
    let mut lowest = f64::INFINITY;
    let start = c.state().await;
    let deadline = Instant::now() + support::WAIT;
    loop {
        c.send(&f).await;
        for _ in 0..5 {
            let s = o.state().await;
            for b in &s.bound {
                if !bound.contains(b) {
                    bound.push(b.clone());
                }
            }
            sliding |= s.sliding;
            optimizing |= s.optimizing;
            // Every watched point of the command stays above the table.
            let points = WatchedPoints::of(&robot.chain(&q_command_of(&s)));
            for p in points.as_slice() {
                assert!(
                    safety.zones().violation(p) <= 1e-9,
                    "a commanded point at {p:?} is in a zone"
                );
                lowest = lowest.min(p.z);
            }
            let _ = c.next().await;
        }
        let now = o.last_state.clone().unwrap();
        if sliding
            && now.position_m[1] > start.position_m[1] + 0.05
            && bound.iter().any(|b| b == "zone")
        {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "bound {bound:?}, sliding {sliding}, at {:?}",
            now.position_m
        );
    }
    assert!(optimizing, "the self-motion ran while the hand guided");
    assert!(bound.iter().any(|b| b == "tool_speed"), "{bound:?}");
    // The tool went down to the table, not through it.
    assert!(
        (0.05..0.06).contains(&lowest),
        "lowest commanded point {lowest}"
    );
}

#[tokio::test(flavor = "current_thread")]
async fn an_observer_estop_stops_the_arm_and_only_the_controller_may_reset() {
    let server = Server::start(QUIET);
    let mut c = Client::connect(&server.ws_url(Some(TOKEN))).await;
    let mut b = Client::connect(&server.ws_url(Some(TOKEN))).await;
    let mut o = Client::connect(&server.ws_url(None)).await;
    assert!(!o.hello.control.can_control);
    let f = push([0.0, 20.0, 0.0]);
    let start = c.state().await;
    let moving = c
        .wait_state("moving", Some(&f), |s| {
            s.position_m[1] > start.position_m[1] + 0.02
        })
        .await;
    let pressed = server_now(&mut o, 1).await;
    o.send(&ClientMessage::Estop {}).await;
    // Not refused: the next reply is the next pong, no error.
    o.send(&ClientMessage::Ping { id: 2 }).await;
    match o.next_reply().await {
        ServerMessage::Pong { id: 2, .. } => {}
        other => panic!("an observer's estop got {other:?}"),
    }
    // The controller keeps pushing for a second; the arm has stopped.
    let mut states = vec![moving];
    states.extend(states_for(&mut c, 1.0, Some(&f)).await);
    let last = q_of(states.last().unwrap());
    let k = first_frozen(&states);
    assert!(k > 0, "the arm never moved");
    assert!(
        states[k - 1].t_s > pressed - 0.02,
        "the arm had stopped at {} before the press at {pressed}",
        states[k - 1].t_s
    );
    let stopped_at = states[k].t_s;
    assert!(
        stopped_at - pressed < 0.05,
        "the arm stopped {} s after the press",
        stopped_at - pressed
    );
    // The commands brake and hold too.
    let held = q_command_of(states.last().unwrap());
    assert!(
        states
            .iter()
            .filter(|s| s.t_s > pressed + 0.3)
            .all(|s| q_command_of(s) == held),
        "the command still moved 0.3 s after the press"
    );
    // Only the controller may reset.
    o.send(&ClientMessage::Reset {}).await;
    assert!(matches!(
        o.next_reply().await,
        ServerMessage::Error {
            code: ErrorCode::Unauthorized,
            ..
        }
    ));
    b.send(&ClientMessage::Reset {}).await;
    assert!(matches!(
        b.next_reply().await,
        ServerMessage::Error {
            code: ErrorCode::NotController,
            ..
        }
    ));
    let still = states_for(&mut c, 0.3, Some(&f)).await;
    assert!(
        still.iter().all(|s| q_of(s) == last),
        "moved after a refused reset"
    );
    c.send(&ClientMessage::Reset {}).await;
    c.wait_state("moving again", Some(&f), |s| {
        norm(sub(s.position_m, still[0].position_m)) > 0.01
    })
    .await;
}

#[tokio::test(flavor = "current_thread")]
async fn an_estop_behind_ten_thousand_queued_messages_stops_the_arm_within_5_ms() {
    // The loop under SCHED_FIFO where it may be (as `serve` runs by default; elsewhere it
    // warns and runs at normal priority), without spinning before its deadlines; a state
    // every tick.
    let server = Server::start(&["--spin-us", "0", "--state-rate-hz", "1000"]);
    let mut c = Client::connect(&server.ws_url(Some(TOKEN))).await;
    let f = push([0.0, 20.0, 0.0]);
    let start = c.state().await;
    c.wait_state("moving", Some(&f), |s| {
        s.position_m[1] > start.position_m[1] + 0.01
    })
    .await;
    let (mut tx, mut rx) = c.ws.split();
    let text = f.to_json();
    let writer = async {
        for _ in 0..10_000 {
            tx.feed(Message::text(text.clone())).await.unwrap();
        }
        // The ping's pong tells when the bridge reached the end of the backlog: the estop
        // right behind it arrives no earlier.
        tx.feed(Message::text(ClientMessage::Ping { id: 99 }.to_json()))
            .await
            .unwrap();
        tx.feed(Message::text(ClientMessage::Estop {}.to_json()))
            .await
            .unwrap();
        tx.flush().await.unwrap();
        tx
    };
    let reader = async {
        let (mut states, mut arrival, mut refused, mut queue_full) = (Vec::new(), None, 0, 0);
        loop {
            let m = tokio::time::timeout(support::WAIT, rx.next())
                .await
                .expect("no message")
                .unwrap()
                .unwrap();
            let Message::Text(t) = m else { continue };
            match ServerMessage::parse(t.as_str()).unwrap() {
                ServerMessage::State(s) => {
                    let done = arrival.is_some_and(|a: f64| s.t_s > a + 0.5);
                    states.push(*s);
                    if done {
                        break;
                    }
                }
                ServerMessage::Pong { id: 99, t_s } => arrival = Some(t_s),
                ServerMessage::Error { request, .. } if request.as_deref() == Some("estop") => {
                    refused += 1;
                }
                ServerMessage::Error { .. } => queue_full += 1,
                _ => {}
            }
        }
        (states, arrival.unwrap(), refused, queue_full)
    };
    let (_tx, (states, arrival, refused, queue_full)) = tokio::join!(writer, reader);
    assert_eq!(refused, 0, "the estop was refused");
    eprintln!("{queue_full} of the 10 000 messages were refused: the command queue was full");
    // The arm (joints measured) stops: the first state from which they never change again.
    let k = first_frozen(&states);
    assert!(k > 0, "the arm never moved");
    let moving_until = states[k - 1].t_s;
    let stopped = states[k].t_s;
    // It was still moving when the estop arrived (the backlog itself did not stop it).
    assert!(
        moving_until >= arrival - 0.005,
        "the arm had stopped at {moving_until}, before the estop arrived at {arrival}"
    );
    let latency_ms = (stopped - arrival) * 1e3;
    eprintln!(
        "estop behind 10 000 queued messages: the arm stopped {latency_ms:.2} ms after the \
         bridge reached it (states every {:.1} ms)",
        states.windows(2).map(|w| w[1].t_s - w[0].t_s).sum::<f64>() * 1e3
            / (states.len() - 1) as f64
    );
    assert!(latency_ms <= 5.0, "{latency_ms} ms");
    // The commands come to rest on the joint acceleration limits (0.2 s from full speed).
    let held = q_command_of(states.last().unwrap());
    assert!(
        states
            .iter()
            .filter(|s| s.t_s > arrival + 0.3)
            .all(|s| q_command_of(s) == held)
    );
}

/// Records a drag along +y and back.
async fn record_there_and_back(c: &mut Client) {
    let start = c
        .wait_state("guiding", None, |s| s.mode == Mode::Guiding)
        .await;
    c.send(&teach(TeachAction::Record, false)).await;
    let there = push([0.0, 20.0, 0.0]);
    c.wait_state("8 cm along +y", Some(&there), |s| {
        s.position_m[1] > start.position_m[1] + 0.08
    })
    .await;
    let back = push([0.0, -20.0, 0.0]);
    c.wait_state("back near the start", Some(&back), |s| {
        s.position_m[1] < start.position_m[1] + 0.01
    })
    .await;
    let zero = push([0.0; 3]);
    c.wait_state("at rest", Some(&zero), |s| norm(s.velocity_m_per_s) < 1e-3)
        .await;
    c.send(&teach(TeachAction::Stop, false)).await;
    let s = c
        .wait_state("recorded", Some(&zero), |s| {
            s.teach.state == TeachState::Idle
        })
        .await;
    assert!(s.teach.samples > 50, "{:?}", s.teach);
}

/// Starts a repeating replay and keeps it alive until the arm has moved 2 cm along it.
async fn replay_moving(c: &mut Client) {
    let zero = push([0.0; 3]);
    c.send(&zero).await;
    c.send(&teach(TeachAction::Replay, true)).await;
    let start = c.state().await;
    c.wait_state("replaying and moving", Some(&zero), |s| {
        s.teach.state == TeachState::Replaying
            && s.mode == Mode::Tracking
            && norm(sub(s.position_m, start.position_m)) > 0.02
    })
    .await;
}

/// After a stop: the replay ends, and then over a second the arm stays at rest (while the
/// client keeps sending `keep`, if any).
async fn comes_to_rest(c: &mut Client, what: &str, keep: Option<&ClientMessage>) -> BridgeState {
    let ended = c
        .wait_state(what, keep, |s| {
            s.teach.state == TeachState::Idle && s.mode != Mode::Tracking
        })
        .await;
    // Braking takes at most 0.2 s; then a second of standing still.
    let _ = states_for(c, 0.4, keep).await;
    let rest = states_for(c, 1.0, keep).await;
    let moved = travel(&rest);
    assert!(
        moved < 2e-3,
        "{what}: the arm moved {moved} m in the second after the replay stopped"
    );
    assert!(rest.iter().all(|s| s.teach.state == TeachState::Idle));
    ended
}

#[tokio::test(flavor = "current_thread")]
async fn a_replay_stops_when_the_controller_stops_refreshing_and_on_a_30_n_virtual_push() {
    // A 0.5 s deadman: a loaded machine may hold this client back for longer than the default
    // 0.25 s while it means to keep the replay alive.
    let mut args = QUIET.to_vec();
    args.extend(["--deadman-s", "0.5"]);
    let server = Server::start(&args);
    let mut c = Client::connect(&server.ws_url(Some(TOKEN))).await;
    let deadman = c.hello.deadman_s;
    assert_eq!(deadman, 0.5);
    record_there_and_back(&mut c).await;
    let zero = push([0.0; 3]);

    // 1. Kept alive, the replay goes on: over a second it still moves along the recording.
    replay_moving(&mut c).await;
    let alive = states_for(&mut c, 1.0, Some(&zero)).await;
    assert!(
        travel(&alive) > 0.03,
        "the replay went on: {}",
        travel(&alive)
    );
    assert!(alive.iter().all(|s| s.teach.state == TeachState::Replaying));
    // The page hangs: no more keep-alives (the connection stays open). The last one is
    // handled just before this ping.
    c.send(&zero).await;
    let last_keep_alive = server_now(&mut c, 2).await;
    let ended = comes_to_rest(&mut c, "the replay to stop", None).await;
    assert!(ended.faults.watchdog, "{:?}", ended.faults);
    // It lasted the deadman, and no longer.
    let lasted = ended.t_s - last_keep_alive;
    assert!(
        lasted > deadman - 0.01 && lasted < deadman + 0.2,
        "ended {lasted} s after the last keep-alive (deadman {deadman} s)"
    );

    // 2. A 30 N push, while the client keeps the replay alive: it stops, and stays stopped.
    replay_moving(&mut c).await;
    c.send(&push([30.0, 0.0, 0.0])).await;
    tokio::time::sleep(Duration::from_millis(60)).await;
    c.send(&zero).await;
    comes_to_rest(&mut c, "the replay to stop on the push", Some(&zero)).await;
    // And a new replay runs again.
    replay_moving(&mut c).await;
}

#[tokio::test(flavor = "current_thread")]
async fn a_replay_stops_on_a_30_n_push_on_the_sensor_and_when_the_sensor_faults() {
    let emu = SensorEmulator::start(9600, Emit::Force([0.0; 3]));
    let spec = format!("ascii:{}?baud=9600&gap_ms=150", emu.path);
    // A loaded machine may starve the emulator, or this client, for longer than the default
    // 0.15 s after which a sample is stale or the 0.25 s deadman (either stops a replay):
    // neither is what this test is about, so both are longer here.
    let config = TempFile::new(
        "stale.json",
        r#"{"ceilings": {"stale_force_timeout_s": 0.6}}"#,
    );
    let mut args = QUIET.to_vec();
    args.extend([
        "--sensor",
        &spec,
        "--safety",
        config.path(),
        "--deadman-s",
        "1.0",
    ]);
    let server = Server::start(&args);
    let mut c = Client::connect(&server.ws_url(Some(TOKEN))).await;
    let mut params = c.hello.params.clone();
    params.stale_force_timeout_s = 0.6;
    c.send(&ClientMessage::SetParams { params }).await;
    c.wait_state("the sensor", None, |s| {
        s.sensor.fault.is_none() && s.sensor.samples > 5
    })
    .await;
    record_there_and_back(&mut c).await;
    let zero = push([0.0; 3]);

    // 1. A hand pushes the sensor with 30 N: the replay stops.
    replay_moving(&mut c).await;
    emu.set(Emit::Force([30.0, 0.0, 0.0]));
    c.wait_state("the push to stop the replay", Some(&zero), |s| {
        s.teach.state == TeachState::Idle
    })
    .await;
    emu.set(Emit::Force([0.0; 3]));
    c.wait_state("the hand gone", Some(&zero), |s| {
        s.sensor.force_n == [0.0; 3]
    })
    .await;
    comes_to_rest(&mut c, "rest after the push", Some(&zero)).await;

    // 2. The sensor sends garbage: the replay stops, and does not resume when it recovers.
    replay_moving(&mut c).await;
    emu.set(Emit::Garbage);
    let s = c
        .wait_state("the fault to stop the replay", Some(&zero), |s| {
            s.teach.state == TeachState::Idle
        })
        .await;
    // Garbage is a sensor fault once enough of it came; the last good sample goes stale.
    assert!(
        s.faults.sensor || s.sensor.fault.is_some() || s.faults.stale_force,
        "{:?}",
        s.faults
    );
    emu.set(Emit::Force([0.0; 3]));
    c.wait_state("the sensor back", Some(&zero), |s| s.sensor.fault.is_none())
        .await;
    comes_to_rest(&mut c, "rest after the fault", Some(&zero)).await;
}
