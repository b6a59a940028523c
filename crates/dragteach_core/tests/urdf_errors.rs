//! URDF the core refuses, each with an error that names the element, and what it accepts
//! around the chain: base and tip, elements it does not know, limits and their defaults.

#[cfg(target_family = "wasm")]
use wasm_bindgen_test::wasm_bindgen_test as test;
#[cfg(target_family = "wasm")]
wasm_bindgen_test::wasm_bindgen_test_configure!(run_in_browser);

use dragteach_core::robot::{DEFAULT_ACCELERATION_TIME_S, DEFAULT_JERK_TIME_S};
use dragteach_core::{Robot, RobotError, UrdfError, Vec3};

/// A three-joint arm, l0 → j1 → l1 → j2 → l2 → j3 → l3, with `extra` inside `<robot>`.
fn arm(extra: &str) -> String {
    let joint = |i: usize, xyz: &str| {
        format!(
            r#"<joint name="j{i}" type="revolute"><origin xyz="{xyz}" rpy="0 0 0"/>
            <parent link="l{}"/><child link="l{i}"/><axis xyz="0 1 0"/>
            <limit lower="-2" upper="2" velocity="1.5" effort="10"/></joint>"#,
            i - 1
        )
    };
    format!(
        r#"<?xml version="1.0"?>
<robot name="arm" xmlns:dragteach="urn:dragteach:urdf:1">
  <link name="l0"/><link name="l1"/><link name="l2"/><link name="l3"/>
  {}{}{}
  {extra}
</robot>"#,
        joint(1, "0 0 0.2"),
        joint(2, "0.3 0 0"),
        joint(3, "0.3 0 0"),
    )
}

fn urdf_error(text: &str) -> UrdfError {
    match Robot::from_urdf(text, None, None) {
        Err(RobotError::Urdf(e)) => e,
        other => panic!("expected a URDF error, got {other:?}"),
    }
}

#[test]
fn the_test_arm_itself_loads() {
    let robot = Robot::from_urdf(&arm(""), None, None).expect("valid");
    assert_eq!(robot.dof(), 3);
    // Stretched along x at q = 0; the y axes turn it in the x-z plane.
    assert!((robot.fk(&robot.home()) - Vec3::new(0.6, 0.0, 0.2)).norm() < 1e-12);
    assert_eq!(robot.max_velocity()[1], 1.5);
    assert_eq!(robot.model().joints[0].limits.max_effort, Some(10.0));
}

#[test]
fn no_tip_is_refused() {
    let e = urdf_error(r#"<robot name="r"><link name="only"/></robot>"#);
    assert_eq!(
        e,
        UrdfError::NoTip {
            base: "only".into()
        }
    );
    assert!(e.to_string().contains("\"only\" has no joints below it"));
    // A tip above the base, and one that does not exist.
    match Robot::from_urdf(&arm(""), Some("l2"), Some("l1")) {
        Err(RobotError::Urdf(UrdfError::NotBelow { tip, base })) => {
            assert_eq!((tip.as_str(), base.as_str()), ("l1", "l2"));
        }
        other => panic!("{other:?}"),
    }
    match Robot::from_urdf(&arm(""), None, Some("l9")) {
        Err(RobotError::Urdf(e)) => {
            assert!(e.to_string().contains("tip link \"l9\" is not defined"))
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn several_leaves_are_named() {
    let text = arm(
        r#"<link name="camera"/><joint name="cam" type="fixed"><parent link="l1"/><child link="camera"/></joint>"#,
    );
    let e = urdf_error(&text);
    assert_eq!(
        e,
        UrdfError::Leaves {
            base: "l0".into(),
            leaves: vec!["camera".into(), "l3".into()],
        }
    );
    assert!(e.to_string().contains("[\"camera\", \"l3\"]"), "{e}");
    // Naming the tip chooses.
    assert_eq!(
        Robot::from_urdf(&text, None, Some("l3"))
            .expect("valid")
            .dof(),
        3
    );
}

#[test]
fn several_roots_are_named() {
    let e = urdf_error(&arm(r#"<link name="stray"/>"#));
    assert_eq!(
        e,
        UrdfError::Roots {
            roots: vec!["l0".into(), "stray".into()],
        }
    );
    assert!(Robot::from_urdf(&arm(r#"<link name="stray"/>"#), Some("l0"), None).is_ok());
}

#[test]
fn a_closed_loop_is_refused() {
    let e = urdf_error(&arm(
        r#"<joint name="closing" type="fixed"><parent link="l1"/><child link="l3"/></joint>"#,
    ));
    assert_eq!(
        e,
        UrdfError::Loop {
            link: "l3".into(),
            joints: vec!["j3".into(), "closing".into()],
        }
    );
    assert!(e.to_string().contains("closed loop"));
}

#[test]
fn a_cycle_of_joints_is_refused() {
    let text = r#"<robot name="r"><link name="a"/><link name="b"/>
      <joint name="ab" type="fixed"><parent link="a"/><child link="b"/></joint>
      <joint name="ba" type="fixed"><parent link="b"/><child link="a"/></joint></robot>"#;
    assert!(matches!(urdf_error(text), UrdfError::Cycle { .. }));
    // With a base named inside the cycle, too.
    assert!(matches!(
        Robot::from_urdf(text, Some("a"), None),
        Err(RobotError::Urdf(UrdfError::Cycle { .. }))
    ));
}

#[test]
fn floating_and_planar_joints_on_the_chain_are_refused() {
    for kind in ["floating", "planar"] {
        let text = arm("").replacen(
            r#"name="j2" type="revolute""#,
            &format!(r#"name="j2" type="{kind}""#),
            1,
        );
        let e = urdf_error(&text);
        assert_eq!(
            e,
            UrdfError::UnsupportedJoint {
                joint: "j2".into(),
                kind: kind.into(),
            }
        );
        assert!(
            e.to_string()
                .contains(&format!("joint \"j2\": type {kind}"))
        );
    }
    // Off the chain, a floating joint is no matter.
    let text = arm(
        r#"<link name="ball"/><joint name="free" type="floating"><parent link="l0"/><child link="ball"/></joint>"#,
    );
    assert_eq!(
        Robot::from_urdf(&text, None, Some("l3"))
            .expect("valid")
            .dof(),
        3
    );
}

#[test]
fn nan_is_refused_where_it_stands() {
    let e = urdf_error(&arm("").replacen(r#"xyz="0.3 0 0""#, r#"xyz="0.3 NaN 0""#, 1));
    assert_eq!(
        e,
        UrdfError::NonFinite {
            element: "joint \"j2\" <origin>".into(),
            attribute: "xyz",
        }
    );
    assert_eq!(e.to_string(), "joint \"j2\" <origin>: xyz is not finite");
    let e = urdf_error(&arm("").replacen(r#"<axis xyz="0 1 0"/>"#, r#"<axis xyz="0 nan 0"/>"#, 1));
    assert!(e.to_string().contains("joint \"j1\" <axis>: xyz"), "{e}");
    let e = urdf_error(&arm("").replacen(r#"lower="-2""#, r#"lower="NaN""#, 1));
    assert!(
        e.to_string()
            .contains("joint \"j1\": <limit lower=\"NaN\">"),
        "{e}"
    );
    let e = urdf_error(&arm("").replacen(
        r#"<link name="l2"/>"#,
        r#"<link name="l2"><visual><origin xyz="0 0 inf"/><geometry><sphere radius="0.1"/></geometry></visual></link>"#,
        1,
    ));
    assert!(
        e.to_string().contains("link \"l2\" <visual> <origin>: xyz"),
        "{e}"
    );
    let e = urdf_error(&arm(r#"<dragteach:home q="0 NaN 0"/>"#));
    assert!(e.to_string().contains("<dragteach:home>"), "{e}");
}

#[test]
fn a_revolute_joint_without_limits_is_refused() {
    let text = arm("").replacen(
        r#"<limit lower="-2" upper="2" velocity="1.5" effort="10"/></joint>"#,
        "</joint>",
        2,
    );
    let e = urdf_error(&text);
    assert_eq!(
        e,
        UrdfError::MissingLimit {
            joint: "j1".into(),
            kind: "revolute",
        }
    );
    assert!(
        e.to_string()
            .contains("joint \"j1\": a revolute joint needs <limit")
    );
    // Limits that say nothing are refused by attribute.
    let e = urdf_error(&arm("").replacen(r#"velocity="1.5""#, r#"velocity="0""#, 1));
    assert!(
        e.to_string()
            .contains("joint \"j1\": <limit velocity=\"0\"> must be a positive"),
        "{e}"
    );
    let e = urdf_error(&arm("").replacen(r#"upper="2""#, r#"upper="-3""#, 1));
    assert!(
        e.to_string()
            .contains("<limit upper=\"-3\"> must be above lower"),
        "{e}"
    );
}

#[test]
fn an_unknown_link_is_named() {
    let e = urdf_error(&arm("").replacen(r#"<child link="l2"/>"#, r#"<child link="l7"/>"#, 1));
    assert_eq!(
        e,
        UrdfError::UnknownLink {
            joint: "j2".into(),
            role: "child",
            link: "l7".into(),
        }
    );
    assert_eq!(
        e.to_string(),
        "joint \"j2\": child link \"l7\" is not defined"
    );
}

#[test]
fn other_faults_are_named() {
    let e = urdf_error(&arm("").replacen(r#"<axis xyz="0 1 0"/>"#, r#"<axis xyz="0 0 0"/>"#, 1));
    assert_eq!(e, UrdfError::ZeroAxis { joint: "j1".into() });
    let e = urdf_error(&arm("").replacen(
        r#"<axis xyz="0 1 0"/>"#,
        r#"<axis xyz="0 1 0"/><mimic joint="j3" multiplier="2"/>"#,
        1,
    ));
    assert_eq!(e, UrdfError::Mimic { joint: "j1".into() });
    let e = urdf_error(&arm(r#"<link name="l1"/>"#));
    assert!(e.to_string().contains("two links are named \"l1\""), "{e}");
    // A tool on a link that a joint still moves against the tip.
    match Robot::from_urdf(&arm(r#"<dragteach:tool link="l2"/>"#), None, Some("l3")) {
        Err(RobotError::Urdf(e)) => assert_eq!(e, UrdfError::ToolLink { link: "l2".into() }),
        other => panic!("{other:?}"),
    }
    let e = urdf_error(&arm(
        r#"<dragteach:limits joint="j9" max_acceleration="3"/>"#,
    ));
    assert!(e.to_string().contains("joint \"j9\" is not defined"), "{e}");
    let e = urdf_error("<robot name=\"r\"><link name=\"a\">");
    assert!(matches!(e, UrdfError::Parse { .. }), "{e}");
    // An extension element in an undeclared namespace is not XML: the parser says so.
    let e = urdf_error(
        &arm("")
            .replace(r#" xmlns:dragteach="urn:dragteach:urdf:1""#, "")
            .replace("</robot>", "<dragteach:home q=\"0 0 0\"/></robot>"),
    );
    assert!(matches!(e, UrdfError::Parse { .. }), "{e}");
    // A home of the wrong length, and limits wider than two turns.
    assert!(matches!(
        Robot::from_urdf(&arm(r#"<dragteach:home q="0 0"/>"#), None, None),
        Err(RobotError::HomeLength {
            got: 2,
            expected: 3
        })
    ));
    assert!(matches!(
        Robot::from_urdf(
            &arm("").replacen(r#"lower="-2" upper="2""#, r#"lower="-7" upper="7""#, 1),
            None,
            None
        ),
        Err(RobotError::Limits { joint: 0, .. })
    ));
}

#[test]
fn elements_it_does_not_know_are_skipped() {
    let text = arm(
        r#"<gazebo reference="l1"><material>Gazebo/Grey</material></gazebo>
        <transmission name="t1"><type>transmission_interface/SimpleTransmission</type>
          <joint name="j1"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
        </transmission>
        <ros2_control name="hw" type="system"><hardware><plugin>mock</plugin></hardware></ros2_control>"#,
    );
    let robot = Robot::from_urdf(&text, None, None).expect("unknown elements are skipped");
    assert_eq!(robot.dof(), 3);
}

#[test]
fn acceleration_limits_come_from_the_extension_urdf_1_2_or_the_default() {
    let with_ext = arm(r#"<dragteach:limits joint="j2" max_acceleration="4.5"/>"#);
    let robot = Robot::from_urdf(&with_ext, None, None).expect("valid");
    assert_eq!(robot.max_acceleration()[1], 4.5);
    assert_eq!(
        robot.max_acceleration()[0],
        1.5 / DEFAULT_ACCELERATION_TIME_S
    );
    // URDF 1.2's own attribute, which the extension overrides.
    let v12 = arm("")
        .replace("<robot name=\"arm\"", "<robot version=\"1.2\" name=\"arm\"")
        .replacen(r#"effort="10"/>"#, r#"effort="10" acceleration="6"/>"#, 2);
    let robot = Robot::from_urdf(&v12, None, None).expect("valid");
    assert_eq!(
        (robot.max_acceleration()[0], robot.max_acceleration()[1]),
        (6.0, 6.0)
    );
    let both = v12.replace(
        "</robot>",
        r#"<dragteach:limits joint="j1" max_acceleration="2"/></robot>"#,
    );
    let robot = Robot::from_urdf(&both, None, None).expect("valid");
    assert_eq!(
        (robot.max_acceleration()[0], robot.max_acceleration()[1]),
        (2.0, 6.0)
    );
}

#[test]
fn jerk_limits_come_from_the_extension_or_the_acceleration_limit() {
    let robot = Robot::from_urdf(
        &arm(
            r#"<dragteach:limits joint="j2" max_acceleration="4.5"/><dragteach:limits joint="j3" max_jerk="33"/>"#,
        ),
        None,
        None,
    )
    .expect("valid");
    // Left out: the joint's acceleration limit (its own or the default) reached in 0.1 s.
    assert_eq!(
        robot.max_jerk()[0],
        1.5 / DEFAULT_ACCELERATION_TIME_S / DEFAULT_JERK_TIME_S
    );
    assert_eq!(robot.max_jerk()[1], 4.5 / DEFAULT_JERK_TIME_S);
    assert_eq!(robot.max_jerk()[2], 33.0);
    // Written out and read back, the limits stay.
    let back = Robot::from_urdf(&robot.to_urdf(), None, None).expect("valid");
    assert_eq!(back.max_jerk(), robot.max_jerk());
    assert_eq!(back.max_acceleration(), robot.max_acceleration());
    // A chain with a D-H form gives its jerk limits in its table too (and so on the wire).
    let paper = Robot::paper_arm();
    let table = Robot::from_urdf(&paper.to_urdf(), None, None).expect("valid");
    assert!(table.has_dh_form());
    for (i, j) in table.description().joints.iter().enumerate() {
        assert_eq!(j.max_jerk_rad_per_s3, Some(paper.max_jerk()[i]));
    }
    // A jerk limit that is not a positive number is refused with the element.
    for bad in [r#"max_jerk="0""#, r#"max_jerk="-4""#, r#"max_jerk="inf""#] {
        let e = urdf_error(&arm(&format!(r#"<dragteach:limits joint="j1" {bad}/>"#)));
        assert!(
            matches!(&e, UrdfError::Extension { element, .. } if element == "limits"),
            "{bad}: {e}"
        );
    }
    let e = urdf_error(&arm(r#"<dragteach:limits joint="j9" max_jerk="3"/>"#));
    assert!(e.to_string().contains("joint \"j9\" is not defined"), "{e}");
}

#[test]
fn the_tool_and_home_come_from_the_extension() {
    let robot = Robot::from_urdf(
        &arm(r#"<dragteach:tool link="l3" xyz="0.1 0 0" rpy="0 0 1.5707963267948966"/><dragteach:home q="0 0.5 -0.5"/>"#),
        None,
        None,
    )
    .expect("valid");
    assert_eq!(robot.to_vec(&robot.home()), [0.0, 0.5, -0.5]);
    let mut q = robot.home();
    q.fill(0.0);
    assert!((robot.fk(&q) - Vec3::new(0.7, 0.0, 0.2)).norm() < 1e-12);
    // The tool's x axis is the last link's y.
    assert!((robot.tool_rotation(&q).column(0) - Vec3::y()).norm() < 1e-12);
    // Without them: the tip's origin, and the middle of each range.
    let plain = Robot::from_urdf(&arm(""), None, None).expect("valid");
    assert!((plain.fk(&q) - Vec3::new(0.6, 0.0, 0.2)).norm() < 1e-12);
    assert_eq!(plain.to_vec(&plain.home()), [0.0, 0.0, 0.0]);
}

#[test]
fn a_base_link_up_the_tree_starts_the_chain_there() {
    let robot = Robot::from_urdf(&arm(""), Some("l1"), None);
    // Two joints are too few for a position task.
    assert!(matches!(
        robot,
        Err(RobotError::JointCount { count: 2, .. })
    ));
    let longer = arm(
        r#"<link name="l4"/><joint name="j4" type="revolute"><origin xyz="0.2 0 0"/><parent link="l3"/><child link="l4"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="1"/></joint>"#,
    );
    let robot = Robot::from_urdf(&longer, Some("l1"), None).expect("valid");
    assert_eq!(robot.dof(), 3);
    let mut q = robot.home();
    q.fill(0.0);
    // From l1's frame: two links and the last offset along x.
    assert!((robot.fk(&q) - Vec3::new(0.8, 0.0, 0.0)).norm() < 1e-12);
}
