//! Protocol v1, pinned: every message type, client and server, has a checked-in example in
//! `tests/v1/` that parses and writes back as the same JSON. A change to a field's name or
//! shape, in this crate or in the core behind it, fails here.

// A test fails loudly on a surprise: unwrap is the point here.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};

use dragteach_core::{AdmittanceParams, Robot, SafetyConfig};
use dragteach_protocol::{ClientMessage, Params, RobotDescription, Safety, ServerMessage};
use serde_json::Value;

fn examples() -> Vec<(String, String)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/v1");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .collect();
    files.sort();
    files
        .into_iter()
        .map(|p| {
            let name = p.file_stem().unwrap().to_string_lossy().into_owned();
            (name, std::fs::read_to_string(&p).unwrap())
        })
        .collect()
}

fn value(text: &str) -> Value {
    serde_json::from_str(text).unwrap()
}

#[test]
fn every_example_parses_and_writes_back_as_the_same_json() {
    let examples = examples();
    assert!(examples.len() >= 15, "{} examples", examples.len());
    for (name, text) in examples {
        let again = if name.starts_with("client_") {
            let m = ClientMessage::parse(&text).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert!(
                name.starts_with(&format!("client_{}", m.type_name())),
                "{name}"
            );
            m.to_json()
        } else {
            assert!(name.starts_with("server_"), "{name}: client_ or server_");
            let m = ServerMessage::parse(&text).unwrap_or_else(|e| panic!("{name}: {e}"));
            m.to_json()
        };
        assert_eq!(
            value(&again),
            value(&text),
            "{name} changed on the way through"
        );
    }
}

#[test]
fn every_message_type_has_an_example() {
    let names: Vec<String> = examples().into_iter().map(|(n, _)| n).collect();
    for &t in dragteach_protocol::CLIENT_TYPES {
        let example = format!(r#"{{"type":"{t}"}}"#);
        // Each name is one the parser knows (a missing field is invalid, not unknown).
        assert!(
            !matches!(
                ClientMessage::parse(&example),
                Err(dragteach_protocol::ProtocolError::UnknownType { .. })
            ),
            "{t}"
        );
        assert!(
            names.iter().any(|n| n.starts_with(&format!("client_{t}"))),
            "no example of {t}"
        );
    }
    // v1's server types are all still there (a client of v1 reads every one).
    for t in [
        "hello",
        "state",
        "control",
        "error",
        "params",
        "recording",
        "pong",
    ] {
        assert!(dragteach_protocol::SERVER_TYPES.contains(&t), "{t}");
    }
    for &t in dragteach_protocol::SERVER_TYPES {
        assert!(
            names.iter().any(|n| n.starts_with(&format!("server_{t}"))),
            "no example of {t}"
        );
        let text = examples()
            .into_iter()
            .find(|(n, _)| n.starts_with(&format!("server_{t}")))
            .unwrap()
            .1;
        assert_eq!(value(&text)["type"], t);
    }
}

#[test]
fn the_core_types_convert_to_the_wire_and_back_unchanged() {
    let robot = Robot::paper_arm();
    let wire = RobotDescription::from(robot.description());
    let back = dragteach_core::RobotDescription::from(wire.clone());
    assert_eq!(&back, robot.description());
    // The wire form of the shipped robot file is that file.
    let file = value(dragteach_core::robot::PAPER_ARM_JSON);
    assert_eq!(serde_json::to_value(&wire).unwrap(), file);

    let paper = dragteach_core::Preset::Paper.params();
    let p = Params::from(&paper);
    assert_eq!(AdmittanceParams::from(p.clone()), paper);
    assert_eq!(Params::default(), Params::from(AdmittanceParams::default()));
    // Left-out fields take the controller's defaults.
    let partial: Params = serde_json::from_str(r#"{"kd":1.5}"#).unwrap();
    assert_eq!(partial.kd, 1.5);
    assert_eq!(partial.kp_per_s, AdmittanceParams::default().kp_per_s);

    let example = include_str!("../../../assets/safety/example.json");
    let config = SafetyConfig::from_json(example).unwrap();
    let wire = Safety::from(&config);
    assert_eq!(wire.zones.len(), 2);
    assert_eq!(serde_json::to_value(&wire).unwrap(), value(example));
    // The same JSON as the core's own form (the page's `safety()` gives the wire form).
    assert_eq!(
        serde_json::to_value(&wire).unwrap(),
        serde_json::to_value(&config).unwrap()
    );
    let back = SafetyConfig::try_from(wire.clone()).unwrap();
    assert_eq!(back, config);
    assert_eq!(
        back.zones().len(),
        2,
        "the zones are built, not only listed"
    );
    // Converting back checks, as reading a file does.
    let mut bad = wire;
    bad.ceilings.speed_cap_m_per_s = f64::NAN;
    assert!(SafetyConfig::try_from(bad).is_err());
    assert_eq!(Safety::default(), Safety::from(&SafetyConfig::default()));
}

#[test]
fn a_hello_carries_any_chain_as_urdf() {
    let (_, text) = examples()
        .into_iter()
        .find(|(n, _)| n == "server_hello_urdf")
        .unwrap();
    let ServerMessage::Hello(hello) = ServerMessage::parse(&text).unwrap() else {
        panic!("a hello");
    };
    // The UR5e's chain has no D-H form: the table has its name only, the URDF the rest.
    assert_eq!(hello.robot.convention, "none");
    assert!(hello.robot.joints.is_empty());
    let robot = hello.build_robot().unwrap();
    let (_, shipped) = dragteach_core::robot::SHIPPED_ROBOTS
        .into_iter()
        .find(|(n, _)| *n == "ur5e.urdf")
        .unwrap();
    let shipped = Robot::from_urdf(shipped, None, None).unwrap();
    assert_eq!(robot.dof(), 6);
    assert_eq!(hello.limits.min_rad, shipped.to_vec(shipped.min()));
    assert_eq!(RobotDescription::from(robot.description()), hello.robot);
    assert_eq!(
        hello.robot_urdf.as_deref(),
        Some(shipped.to_urdf().as_str())
    );
    let q = shipped
        .joints_from_slice(&[0.4, -1.1, 1.7, -0.3, 2.2, -0.8])
        .unwrap();
    assert!(
        (robot.tool_pose(&q).translation.vector - shipped.tool_pose(&q).translation.vector).norm()
            < 1e-12
    );
    // Without `robot_urdf` (a server that predates it) the table is the robot.
    let mut old = (*hello).clone();
    old.robot_urdf = None;
    assert!(old.build_robot().is_err(), "a table of no joints");
    let (_, text) = examples()
        .into_iter()
        .find(|(n, _)| n == "server_hello_minimal")
        .unwrap();
    let ServerMessage::Hello(paper) = ServerMessage::parse(&text).unwrap() else {
        panic!("a hello");
    };
    assert!(paper.robot_urdf.is_none());
    let robot = paper.build_robot().unwrap();
    assert!(robot.planar_structure().is_some());
    let q = robot.home();
    assert!((robot.fk(&q) - Robot::paper_arm().fk(&q)).norm() < 1e-15);
}
