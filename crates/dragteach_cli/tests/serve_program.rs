//! Teach programs on `dragteach serve` over its WebSocket, with the simulated sensor and arm:
//! a program uploaded, checked by the bridge and run through its control loop, judged on the
//! command stream the bridge streams back (forward kinematics of the commands, never the
//! variables the envelope caps); programs the bridge must refuse, refused with their reasons
//! and without losing the program held.

#![allow(clippy::unwrap_used)] // a test fails loudly on a surprise

mod support;

use dragteach_core::{AdmittanceParams, JointVector, Robot, SafetyConfig, Vec3};
use dragteach_protocol::{
    BridgeState, ClientMessage, ErrorCode, Mode, ProgramAction, ProgramPart, ProgramPhase,
    ProgramStop, ServerMessage,
};
use dragteach_teach::{CheckContext, Motion, Program, Waypoint, plan};
use support::{Client, Server, TOKEN};

/// Test servers leave the CPU to each other: no spinning before deadlines, normal priority.
/// The deadman is a second: a loaded machine stalls the test's client for more than the
/// default quarter second now and then, and the deadman is not what these tests are about
/// (`serve_ws.rs` tests it on a drag and a replay; the last test here, on a run).
const QUIET: &[&str] = &["--no-rt", "--deadman-s", "1.0"];

fn q4(v: [f64; 4]) -> JointVector {
    let mut q = JointVector::zeros();
    q.as_mut_slice()[..4].copy_from_slice(&v);
    q
}

/// Three waypoints taught on one elbow around the paper arm's home: a joint motion, a
/// straight line, a joint motion back.
fn three_waypoints(robot: &Robot) -> Program {
    let mut p = Program::new("three".into());
    for (k, (q, motion)) in [
        ([0.3, 0.75, -0.55, -1.1], Motion::Joint),
        ([0.6, 0.6, -0.8, -0.8], Motion::Line),
        ([0.0, 0.85, -0.6, -1.0], Motion::Joint),
    ]
    .into_iter()
    .enumerate()
    {
        let mut w = Waypoint::taught(robot, &q4(q), format!("P{}", k + 1));
        w.motion = motion;
        w.speed = 1.0;
        p.waypoints.push(w);
    }
    p
}

fn upload(program: Program) -> ClientMessage {
    ClientMessage::UploadProgram {
        program: program.into(),
    }
}

fn program(action: ProgramAction) -> ClientMessage {
    ClientMessage::Program {
        action,
        speed_override: None,
    }
}

fn refusal(m: &ServerMessage) -> (ErrorCode, String) {
    match m {
        ServerMessage::Error { code, message, .. } => (*code, message.clone()),
        other => panic!("expected an error, got {other:?}"),
    }
}

/// Uploads `program` and expects the check's refusal, its message naming each of `reasons`,
/// and among its issues one at waypoint `at` (from 0) of the part and kind given.
async fn refused(
    c: &mut Client,
    program: Program,
    reasons: &[&str],
    at: (usize, ProgramPart, &str),
) {
    c.send(&upload(program)).await;
    let reply = c.next_reply().await;
    let (code, message) = refusal(&reply);
    assert_eq!(code, ErrorCode::RejectedProgram, "{message}");
    for r in reasons {
        assert!(message.contains(r), "{r:?} not in: {message}");
    }
    let ServerMessage::Error {
        issues: Some(issues),
        ..
    } = &reply
    else {
        panic!("no issues with the refusal: {reply:?}");
    };
    assert!(
        issues
            .iter()
            .any(|i| (i.waypoint, i.part, i.kind.as_str()) == at && message.contains(&i.message)),
        "no {at:?} among {issues:?}"
    );
}

fn command(robot: &Robot, s: &BridgeState) -> JointVector {
    robot.joints_from_slice(&s.q_command_rad).unwrap()
}

#[tokio::test(flavor = "current_thread")]
async fn an_uploaded_program_runs_through_the_envelope_and_reaches_each_waypoint() {
    let robot = Robot::paper_arm();
    let taught = three_waypoints(&robot);
    // The program is one the check passes here, with the defaults the bridge starts from.
    let (params, safety) = (AdmittanceParams::default(), SafetyConfig::default());
    let cx = CheckContext {
        robot: &robot,
        params: &params,
        safety: &safety,
    };
    plan(&taught, &cx).expect("a clear program");

    let server = Server::start(QUIET);
    let mut c = Client::connect(&server.ws_url(Some(TOKEN))).await;
    let caps = c.hello.params.clone();
    let zero = ClientMessage::VirtualForce {
        force_n: [0.0; 3],
        torque_n_m: None,
    };
    c.wait_state("guiding", None, |s| s.mode == Mode::Guiding)
        .await;
    c.send(&upload(taught.clone())).await;
    let held = c
        .wait_state("the program held", Some(&zero), |s| s.program.is_some())
        .await;
    let status = held.program.unwrap();
    assert_eq!((status.name.as_str(), status.waypoints), ("three", 3));
    assert!(
        status.duration_s > 0.5 && status.run.is_none(),
        "{status:?}"
    );

    c.send(&program(ProgramAction::Run)).await;
    let mut states = Vec::new();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    let mut last_keep = None;
    loop {
        c.keep_alive(Some(&zero), &mut last_keep).await;
        let s = c.state().await;
        let run = s.program.as_ref().and_then(|p| p.run);
        let phase = run.map(|r| r.phase);
        if matches!(phase, Some(ProgramPhase::Stopped)) {
            panic!("the run stopped: {run:?}; faults {:?}", s.faults);
        }
        let done = phase == Some(ProgramPhase::Done) || (phase.is_none() && !states.is_empty());
        if run.is_some() {
            states.push(s);
        }
        if done && states.len() > 1 {
            break;
        }
        assert!(std::time::Instant::now() < deadline, "the run did not end");
    }
    assert!(
        states.iter().any(|s| s.mode == Mode::Moving),
        "the program moved the arm as a joint stream"
    );

    // Each waypoint passed, by the FK of the commands, with the joints it was taught in.
    for w in &taught.waypoints {
        let target = Vec3::from(w.position_m);
        let (err, q) = states
            .iter()
            .map(|s| command(&robot, s))
            .map(|q| ((robot.fk(&q) - target).norm(), q))
            .fold((f64::INFINITY, JointVector::zeros()), |b, x| {
                if x.0 < b.0 { x } else { b }
            });
        assert!(err < 0.001, "{}: missed by {err} m", w.name);
        let want = robot
            .joints_from_slice(w.q_rad.as_deref().unwrap())
            .unwrap();
        let dq = (q - want).amax();
        assert!(
            dq < 0.01,
            "{}: joints {dq} rad from the taught ones",
            w.name
        );
    }

    // The envelope's caps on the stream: every tick covers at most one period, so over the
    // ticks between two states the tool and each joint moved at most cap · period · ticks.
    let period_s = c.hello.period_s;
    let (mut worst_tool, mut worst_joint) = (0.0f64, 0.0f64);
    for w in states.windows(2) {
        let ticks = (w[1].tick - w[0].tick) as f64;
        if ticks == 0.0 {
            continue;
        }
        let span_s = ticks * period_s;
        let (a, b) = (command(&robot, &w[0]), command(&robot, &w[1]));
        let tool = (robot.fk(&b) - robot.fk(&a)).norm() / span_s;
        worst_tool = worst_tool.max(tool / caps.speed_cap_m_per_s);
        for i in 0..robot.dof() {
            let v = (b[i] - a[i]).abs() / span_s;
            let cap = robot.max_velocity()[i] * caps.joint_speed_fraction;
            worst_joint = worst_joint.max(v / cap);
        }
    }
    assert!(worst_tool <= 1.0 + 1e-6, "tool at {worst_tool} of its cap");
    assert!(
        worst_joint <= 1.0 + 1e-6,
        "a joint at {worst_joint} of its cap"
    );
    // And the run used them: not a stream that stood still.
    assert!(
        worst_tool > 0.2 || worst_joint > 0.2,
        "{worst_tool} {worst_joint}"
    );
}

#[tokio::test(flavor = "current_thread")]
async fn a_bad_program_is_refused_with_its_reasons_and_the_one_held_stays() {
    let robot = Robot::paper_arm();
    let server = Server::start(QUIET);
    let mut c = Client::connect(&server.ws_url(Some(TOKEN))).await;
    c.wait_state("guiding", None, |s| s.mode == Mode::Guiding)
        .await;
    c.send(&upload(three_waypoints(&robot))).await;
    c.wait_state("the program held", None, |s| s.program.is_some())
        .await;

    // Out of reach: a point 2 m away, its joints to be solved.
    let mut far = three_waypoints(&robot);
    far.name = "far".into();
    far.waypoints[1].q_rad = None;
    far.waypoints[1].position_m = [2.0, 0.0, 0.3];
    refused(
        &mut c,
        far,
        &["waypoint 2", "out of reach"],
        (1, ProgramPart::Point, "unreachable"),
    )
    .await;

    // Past a joint limit: joint 2 beyond its +π/2, the point where those joints put the tool.
    let mut past = three_waypoints(&robot);
    past.name = "past".into();
    let q = q4([0.3, 1.9, -0.55, -1.1]);
    let p = robot.fk(&q);
    past.waypoints[2].q_rad = Some(robot.to_vec(&q));
    past.waypoints[2].position_m = [p.x, p.y, p.z];
    refused(
        &mut c,
        past,
        &["waypoint 3", "joint 1 at 1.900 rad is outside"],
        (2, ProgramPart::Point, "out_of_limits"),
    )
    .await;

    // Not a number: JSON has none, so the message itself is refused, saying where.
    let nan = upload(three_waypoints(&robot)).to_json().replacen(
        "\"position_m\":[",
        "\"position_m\":[NaN,",
        1,
    );
    c.send_text(&nan).await;
    let (code, message) = refusal(&c.next_reply().await);
    assert!(
        matches!(code, ErrorCode::Malformed | ErrorCode::Invalid),
        "{code:?}: {message}"
    );
    assert!(message.contains("line 1 column"), "{message}");

    // Nothing of them was taken: the program held is the first, and it still runs.
    let s = c.state().await;
    let held = s.program.unwrap();
    assert_eq!((held.name.as_str(), held.waypoints), ("three", 3));
    c.send(&program(ProgramAction::Run)).await;
    let zero = ClientMessage::VirtualForce {
        force_n: [0.0; 3],
        torque_n_m: None,
    };
    c.wait_state("the first program running", Some(&zero), |s| {
        s.program
            .as_ref()
            .and_then(|p| p.run)
            .is_some_and(|r| r.phase != ProgramPhase::Stopped)
            && s.mode == Mode::Moving
    })
    .await;
    // The run lives on the keep-alives: without them it stops, and the state says why.
    let stopped = c
        .wait_state("the run stopped by the deadman", None, |s| {
            s.program
                .as_ref()
                .and_then(|p| p.run)
                .is_some_and(|r| r.stopped == Some(ProgramStop::Deadman))
        })
        .await;
    assert!(stopped.faults.watchdog, "{:?}", stopped.faults);
    assert_ne!(stopped.mode, Mode::Moving);
}
