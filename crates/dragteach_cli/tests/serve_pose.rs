//! The full pose task on `dragteach serve`: a 6-joint arm from URDF with a 6-axis sensor.
//! `set_params` with `task: pose` lets the sensor's torque turn the tool, judged by FK of the
//! commands the bridge streams (the angular speed within its cap, the tool point held in
//! rotation-only guiding, the sensor not tared so that its constant torque is a hand's);
//! translation-only guiding holds the orientation; no client can
//! raise the angular caps past the safety configuration's ceilings.

#![allow(clippy::unwrap_used)] // a test fails loudly on a surprise

mod support;

use dragteach_core::ik::task::rotation_error;
use dragteach_core::{JointVector, Robot};
use dragteach_protocol::{
    BridgeState, ClientMessage, ErrorCode, GuidingMode, Mode, ServerMessage, TaskSpace,
};
use support::{Client, Server, TOKEN};

const UR5E: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../assets/robots/ur5e.urdf");

fn robot() -> Robot {
    Robot::from_urdf(&std::fs::read_to_string(UR5E).unwrap(), None, None).unwrap()
}

fn commanded(robot: &Robot, s: &BridgeState) -> (dragteach_core::Vec3, nalgebra::Matrix3<f64>) {
    let mut q = JointVector::zeros();
    q.as_mut_slice()[..s.q_command_rad.len()].copy_from_slice(&s.q_command_rad);
    let c = robot.chain(&q);
    (c.tool_position, c.tool_rotation)
}

/// Reads states for `seconds` of bridge time; the first and the last, and the fastest turn
/// of the commanded tool between consecutive states, rad/s.
async fn watch(c: &mut Client, robot: &Robot, seconds: f64) -> (BridgeState, BridgeState, f64) {
    let first = c.state().await;
    let mut prev = first.clone();
    let mut fastest: f64 = 0.0;
    loop {
        let s = c.state().await;
        let dt = s.t_s - prev.t_s;
        if dt > 0.0 {
            let (_, r0) = commanded(robot, &prev);
            let (_, r1) = commanded(robot, &s);
            fastest = fastest.max(rotation_error(&r1, &r0).norm() / dt);
        }
        prev = s.clone();
        if s.t_s - first.t_s >= seconds {
            return (first, s, fastest);
        }
    }
}

#[tokio::test(flavor = "current_thread")]
async fn the_sensors_torque_turns_the_tool_within_the_angular_cap() {
    let robot = robot();
    let server = Server::start(&[
        "--no-rt",
        "--robot",
        UR5E,
        "--sensor",
        "sim?force=0,0,0&torque=0,0,3&tare=false",
    ]);
    let mut c = Client::connect(&server.ws_url(Some(TOKEN))).await;
    let s = c
        .wait_state("guiding", None, |s| {
            s.mode == Mode::Guiding && s.sensor.fault.is_none()
        })
        .await;
    // In the position task the torque turns nothing, and the state says nothing of it.
    assert!(s.torque_n_m.is_none(), "{:?}", s.torque_n_m);
    let (a, b, _) = watch(&mut c, &robot, 0.5).await;
    let turn = rotation_error(&commanded(&robot, &b).1, &commanded(&robot, &a).1).norm();
    assert!(turn < 1e-9, "the position task turned the tool {turn} rad");

    let mut params = c.hello.params.clone();
    params.task = TaskSpace::Pose;
    params.guiding = GuidingMode::Rotation;
    params.angular_speed_cap_rad_per_s = 0.4;
    c.send(&ClientMessage::SetParams { params }).await;
    let (a, b, fastest) = watch(&mut c, &robot, 2.0).await;
    let (p0, r0) = commanded(&robot, &a);
    let (p1, r1) = commanded(&robot, &b);
    let turn = rotation_error(&r1, &r0);
    println!(
        "rotation only: turned {:.3} rad about {:.3?}, tool point moved {:.3} mm, fastest turn \
         {fastest:.3} rad/s (cap 0.4)",
        turn.norm(),
        turn.normalize(),
        (p1 - p0).norm() * 1e3
    );
    assert_eq!(b.torque_n_m, Some([0.0, 0.0, 3.0]));
    assert!(b.angular_velocity_rad_per_s.is_some());
    assert!(turn.norm() > 0.3, "turned only {} rad", turn.norm());
    assert!(turn.normalize().z > 0.99, "turned about {turn}");
    assert!(
        (p1 - p0).norm() < 1e-3,
        "the tool point moved {} m",
        (p1 - p0).norm()
    );
    // States come at the state rate: the cap holds on their average speed too.
    assert!(fastest <= 0.4 * (1.0 + 1e-6), "turned at {fastest} rad/s");

    // Translation only: the same torque turns nothing.
    let mut params = c.hello.params.clone();
    params.task = TaskSpace::Pose;
    params.guiding = GuidingMode::Translation;
    c.send(&ClientMessage::SetParams { params }).await;
    let _ = watch(&mut c, &robot, 0.5).await; // braking to rest
    let (a, b, _) = watch(&mut c, &robot, 1.0).await;
    let turn = rotation_error(&commanded(&robot, &b).1, &commanded(&robot, &a).1).norm();
    assert!(turn < 1e-6, "translation only turned the tool {turn} rad");
}

#[tokio::test(flavor = "current_thread")]
async fn no_client_raises_the_angular_caps_past_their_ceilings() {
    let server = Server::start(&["--no-rt", "--robot", UR5E]);
    let mut c = Client::connect(&server.ws_url(Some(TOKEN))).await;
    let start = c.hello.params.clone();
    let ceilings = c.hello.safety.clone().expect("hello.safety").ceilings;
    assert_eq!(ceilings.angular_speed_cap_rad_per_s, 1.0);
    for field in [
        "angular_speed_cap_rad_per_s",
        "angular_acceleration_limit_rad_per_s2",
        "admittance_rad_per_n_m_s",
        "torque_saturation_n_m",
        "torque_deadband_n_m",
    ] {
        let mut p = start.clone();
        match field {
            "angular_speed_cap_rad_per_s" => p.angular_speed_cap_rad_per_s = 3.0,
            "angular_acceleration_limit_rad_per_s2" => {
                p.angular_acceleration_limit_rad_per_s2 = 50.0
            }
            "admittance_rad_per_n_m_s" => p.admittance_rad_per_n_m_s = 5.0,
            "torque_saturation_n_m" => p.torque_saturation_n_m = 100.0,
            _ => p.torque_deadband_n_m = 0.0,
        }
        c.send(&ClientMessage::SetParams { params: p }).await;
        match c.next_reply().await {
            ServerMessage::Error { code, message, .. } => {
                assert_eq!(code, ErrorCode::RejectedParams, "{message}");
                assert!(message.contains(field), "{field}: {message}");
            }
            other => panic!("{field}: expected an error, got {other:?}"),
        }
    }
    // A plane with no normal is refused by name too.
    let mut p = start.clone();
    p.guiding = GuidingMode::Plane;
    p.plane_normal = [0.0; 3];
    c.send(&ClientMessage::SetParams { params: p }).await;
    match c.next_reply().await {
        ServerMessage::Error { message, .. } => {
            assert!(message.contains("plane_normal"), "{message}")
        }
        other => panic!("expected an error, got {other:?}"),
    }
}
