//! `dragteach serve --robot FILE.urdf`: the bridge drives a 7-joint arm read from URDF, and
//! its `hello` carries the chain as URDF, which builds the same robot on the client.

#![allow(clippy::unwrap_used)] // a test fails loudly on a surprise

mod support;

use std::path::Path;

use dragteach_core::Robot;
use dragteach_protocol::{ClientMessage, Mode};
use support::{Client, Server, TOKEN, norm, sub};

#[tokio::test(flavor = "current_thread")]
async fn a_urdf_arm_is_served_described_and_moved_by_a_push() {
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/robots/panda.urdf");
    let server = Server::start(&["--no-rt", "--robot", &file.to_string_lossy()]);
    let mut c = Client::connect(&server.ws_url(Some(TOKEN))).await;
    let shipped = Robot::from_urdf(&std::fs::read_to_string(&file).unwrap(), None, None).unwrap();
    let robot = c.hello.build_robot().unwrap();
    assert_eq!(robot.dof(), 7);
    assert_eq!(robot.name(), "Franka Emika Panda");
    assert_eq!(c.hello.limits.max_rad, shipped.to_vec(shipped.max()));
    let start = c
        .wait_state("guiding", None, |s| s.mode == Mode::Guiding)
        .await;
    assert_eq!(start.q_rad.len(), 7);
    // The reported tool point is the FK of the reported joints, on the robot the hello built.
    let q = robot.joints_from_slice(&start.q_rad).unwrap();
    let p = robot.fk(&q);
    assert!(norm(sub([p.x, p.y, p.z], start.position_m)) < 1e-9);
    let push = ClientMessage::VirtualForce {
        force_n: [0.0, 0.0, 15.0],
        torque_n_m: None,
    };
    let moved = c
        .wait_state("2 cm up", Some(&push), |s| {
            s.position_m[2] - start.position_m[2] > 0.02
        })
        .await;
    let d = sub(moved.position_m, start.position_m);
    assert!(d[2] > 2.0 * d[0].abs() && d[2] > 2.0 * d[1].abs(), "{d:?}");
    let q = robot.joints_from_slice(&moved.q_command_rad).unwrap();
    assert!(robot.within_limits(&q));
}
