//! The robots shipped as URDF: their kinematics against an independent product of the
//! file's own transforms, the paper's arm as URDF against its JSON, writing and reading back,
//! Jacobians against finite differences, and the IK on the 6- and 7-joint arms. They run
//! natively and in a browser.

#[cfg(target_family = "wasm")]
use wasm_bindgen_test::wasm_bindgen_test as test;
#[cfg(target_family = "wasm")]
wasm_bindgen_test::wasm_bindgen_test_configure!(run_in_browser);

mod common;

use common::Rng;
use dragteach_core::ik::{IkMethod, IkOptions};
use dragteach_core::kinematics::{
    fastest_point_speed, jacobian_derivative, jacobian_directional_derivative, jacobian_of,
};
use dragteach_core::robot::SHIPPED_ROBOTS;
use dragteach_core::{JointVector, Robot, Vec3};
use nalgebra::{Matrix3, Matrix4, Vector3};

fn shipped(file: &str) -> &'static str {
    SHIPPED_ROBOTS
        .iter()
        .find(|(name, _)| *name == file)
        .map(|(_, text)| *text)
        .unwrap_or_else(|| panic!("{file} is not shipped"))
}

fn load(file: &str) -> Robot {
    let text = shipped(file);
    let robot = if file.ends_with(".json") {
        Robot::from_json(text)
    } else {
        Robot::from_urdf(text, None, None)
    };
    robot.unwrap_or_else(|e| panic!("{file}: {e}"))
}

/// The shipped URDFs with the link that carries their tool point.
const URDFS: [(&str, &str); 4] = [
    ("schunk_4dof.urdf", "tool"),
    ("schunk_6dof.urdf", "tool"),
    ("ur5e.urdf", "tool0"),
    ("panda.urdf", "panda_link8"),
];

/// The angle between two rotations, accurate near zero (from the sine of the skew part and
/// the cosine of the trace, not an arc cosine alone).
fn rotation_angle(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
    let m = a.transpose() * b;
    let v = Vector3::new(
        m[(2, 1)] - m[(1, 2)],
        m[(0, 2)] - m[(2, 0)],
        m[(1, 0)] - m[(0, 1)],
    );
    (0.5 * v.norm()).atan2(0.5 * (m.trace() - 1.0))
}

/// `Trans(xyz) · Rot_z(yaw) · Rot_y(pitch) · Rot_x(roll)`, written out.
fn from_xyz_rpy(xyz: &[f64; 3], rpy: &[f64; 3]) -> Matrix4<f64> {
    let (sr, cr) = rpy[0].sin_cos();
    let (sp, cp) = rpy[1].sin_cos();
    let (sy, cy) = rpy[2].sin_cos();
    Matrix4::new(
        cy * cp,
        cy * sp * sr - sy * cr,
        cy * sp * cr + sy * sr,
        xyz[0],
        sy * cp,
        sy * sp * sr + cy * cr,
        sy * sp * cr - cy * sr,
        xyz[1],
        -sp,
        cp * sr,
        cp * cr,
        xyz[2],
        0.0,
        0.0,
        0.0,
        1.0,
    )
}

/// A rotation by `angle` about the unit `axis` (Rodrigues), or a translation along it.
fn joint_motion(axis: &[f64; 3], value: f64, prismatic: bool) -> Matrix4<f64> {
    let k = Vector3::new(axis[0], axis[1], axis[2]).normalize();
    let mut m = Matrix4::identity();
    if prismatic {
        m[(0, 3)] = k.x * value;
        m[(1, 3)] = k.y * value;
        m[(2, 3)] = k.z * value;
        return m;
    }
    let kx = Matrix3::new(0.0, -k.z, k.y, k.z, 0.0, -k.x, -k.y, k.x, 0.0);
    let r = Matrix3::identity() + kx * value.sin() + kx * kx * (1.0 - value.cos());
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    m
}

/// The tool frame of a URDF at q, by its own joints: from the tip up to the root through
/// each joint's parent, then down multiplying `origin · motion`, the moving joints taking
/// q's values in order.
fn independent_fk(text: &str, tip: &str, q: &JointVector) -> Matrix4<f64> {
    let urdf = urdf_rs::read_from_string(text).expect("valid URDF");
    let mut path = Vec::new();
    let mut at = tip.to_owned();
    while let Some(joint) = urdf.joints.iter().find(|j| j.child.link == at) {
        path.push(joint);
        at = joint.parent.link.clone();
    }
    path.reverse();
    let mut t = Matrix4::identity();
    let mut k = 0;
    for joint in path {
        t *= from_xyz_rpy(&joint.origin.xyz, &joint.origin.rpy);
        match joint.joint_type {
            urdf_rs::JointType::Fixed => {}
            ref kind => {
                let prismatic = *kind == urdf_rs::JointType::Prismatic;
                t *= joint_motion(&joint.axis.xyz, q[k], prismatic);
                k += 1;
            }
        }
    }
    t
}

#[test]
fn every_urdf_gives_the_kinematics_of_its_own_transforms() {
    for (file, tip) in URDFS {
        let robot = load(file);
        let mut rng = Rng(3);
        for _ in 0..300 {
            let q = rng.configuration(&robot);
            let t = independent_fk(shipped(file), tip, &q);
            let p = Vec3::new(t[(0, 3)], t[(1, 3)], t[(2, 3)]);
            assert!((robot.fk(&q) - p).norm() < 1e-12, "{file} at {q:?}");
            let r: Matrix3<f64> = t.fixed_view::<3, 3>(0, 0).into_owned();
            assert!(
                rotation_angle(&robot.tool_rotation(&q), &r) < 1e-12,
                "{file}"
            );
        }
    }
}

#[test]
fn the_papers_urdf_is_what_to_urdf_writes_of_its_json() {
    let written = Robot::paper_arm().to_urdf();
    #[cfg(not(target_family = "wasm"))]
    if std::env::var_os("UPDATE_ROBOTS").is_some() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../assets/robots/schunk_4dof.urdf"
        );
        std::fs::write(path, &written).expect("assets/robots is writable");
        return;
    }
    assert!(
        shipped("schunk_4dof.urdf") == written,
        "assets/robots/schunk_4dof.urdf is not what Robot::to_urdf writes; \
         rewrite it with UPDATE_ROBOTS=1 cargo test -p dragteach_core --test urdf_robots"
    );
}

#[test]
fn the_papers_urdf_gives_the_fk_of_its_json() {
    let json = Robot::paper_arm();
    let urdf = load("schunk_4dof.urdf");
    let mut rng = Rng(21);
    for _ in 0..20_000 {
        let q = rng.configuration(&json);
        assert!((json.fk(&q) - urdf.fk(&q)).norm() < 1e-12, "{q:?}");
        let angle = rotation_angle(&json.tool_rotation(&q), &urdf.tool_rotation(&q));
        assert!(angle < 1e-12, "{q:?}: {angle}");
    }
    for i in 0..4 {
        assert_eq!(json.min()[i], urdf.min()[i]);
        assert_eq!(json.max()[i], urdf.max()[i]);
        assert_eq!(json.max_velocity()[i], urdf.max_velocity()[i]);
        assert_eq!(json.max_acceleration()[i], urdf.max_acceleration()[i]);
        assert_eq!(json.max_jerk()[i], urdf.max_jerk()[i]);
    }
    assert_eq!(json.home(), urdf.home());
    assert_eq!(json.name(), urdf.name());
}

#[test]
fn the_papers_urdf_has_the_papers_structure() {
    let json = Robot::paper_arm();
    let urdf = load("schunk_4dof.urdf");
    let (a, b) = (
        json.planar_structure().expect("JSON is planar"),
        urdf.planar_structure().expect("URDF is planar"),
    );
    assert_eq!((a.l1, a.l2, a.l3, a.l4), (b.l1, b.l2, b.l3, b.l4));
    assert_eq!(a.plane_sign, b.plane_sign);
    assert!(
        a.offsets
            .iter()
            .zip(&b.offsets)
            .all(|(x, y)| (x - y).abs() < 1e-15)
    );
    // Its D-H table comes back too, and builds the same robot.
    assert!(urdf.has_dh_form());
    let again = Robot::from_description(urdf.description().clone()).expect("valid table");
    let q = json.home();
    assert!((again.fk(&q) - json.fk(&q)).norm() < 1e-12);
    // The geometric IK runs on it as on the JSON.
    let options = IkOptions::new(IkMethod::Sampling);
    let target = json.fk(&q);
    let s = urdf.solve_ik(&target, &options).expect("available");
    assert!(s.converged);
}

#[test]
fn every_robot_reads_back_from_the_urdf_it_writes() {
    for (file, _) in SHIPPED_ROBOTS {
        let robot = load(file);
        let back = Robot::from_urdf(&robot.to_urdf(), None, None)
            .unwrap_or_else(|e| panic!("{file} written and read back: {e}"));
        assert_eq!(back.dof(), robot.dof());
        assert_eq!(back.home(), robot.home(), "{file}");
        assert_eq!(back.min(), robot.min());
        assert_eq!(back.max(), robot.max());
        assert_eq!(back.max_velocity(), robot.max_velocity());
        assert_eq!(back.max_acceleration(), robot.max_acceleration());
        assert_eq!(back.max_jerk(), robot.max_jerk());
        // Visuals are kept; a model without any is given rods and drums.
        let (drawn, had) = (back.model().visuals.len(), robot.model().visuals.len());
        assert!(
            if had == 0 { drawn > 0 } else { drawn == had },
            "{file}: {had} → {drawn}"
        );
        let mut rng = Rng(8);
        for _ in 0..500 {
            let q = rng.configuration(&robot);
            assert!((back.fk(&q) - robot.fk(&q)).norm() < 1e-12, "{file}");
            let angle = rotation_angle(&back.tool_rotation(&q), &robot.tool_rotation(&q));
            assert!(angle < 1e-12, "{file}");
        }
        // Written twice, the same text.
        assert_eq!(
            back.to_urdf(),
            Robot::from_urdf(&back.to_urdf(), None, None)
                .expect("valid")
                .to_urdf()
        );
    }
}

#[test]
fn the_six_joint_schunk_locked_at_joints_4_and_6_is_the_papers_arm() {
    let paper = Robot::paper_arm();
    let six = load("schunk_6dof.urdf");
    assert_eq!(six.dof(), 6);
    assert!(six.planar_structure().is_none());
    let mut rng = Rng(4);
    for _ in 0..1000 {
        let q4 = rng.configuration(&paper);
        let q6 = six
            .joints_from_slice(&[q4[0], q4[1], q4[2], 0.0, q4[3], 0.0])
            .expect("six joints");
        assert!((six.fk(&q6) - paper.fk(&q4)).norm() < 1e-12);
        let (j4, j6) = (paper.jacobian(&q4), six.jacobian(&q6));
        for (a, b) in [(0, 0), (1, 1), (2, 2), (3, 4)] {
            assert!((j4.column(a) - j6.column(b)).norm() < 1e-12);
        }
    }
    let home: Vec<f64> = six.to_vec(&six.home());
    let paper_home = paper.to_vec(&paper.home());
    assert_eq!(
        home,
        [
            paper_home[0],
            paper_home[1],
            paper_home[2],
            0.0,
            paper_home[3],
            0.0
        ]
    );
}

/// A chain with every joint kind and axes off z: a continuous base, a prismatic lift, fixed
/// joints between, and a tool offset by the extension element.
const MIXED: &str = r#"<?xml version="1.0"?>
<robot name="mixed" xmlns:dragteach="urn:dragteach:urdf:1">
  <link name="base"/><link name="turntable"/><link name="mast"/><link name="carriage"/>
  <link name="bracket"/><link name="arm"/><link name="forearm"/><link name="hand"/>
  <joint name="turn" type="continuous">
    <origin xyz="0.05 0 0.1" rpy="0 0 0.3"/>
    <parent link="base"/><child link="turntable"/><axis xyz="0 0 1"/>
  </joint>
  <joint name="mast_fixed" type="fixed">
    <origin xyz="0.1 0 0.2" rpy="0.1 -0.2 0"/>
    <parent link="turntable"/><child link="mast"/>
  </joint>
  <joint name="lift" type="prismatic">
    <origin xyz="0 0.02 0" rpy="0 0 0"/>
    <parent link="mast"/><child link="carriage"/><axis xyz="0.1 0 1"/>
    <limit lower="-0.1" upper="0.4" velocity="0.3" effort="200"/>
  </joint>
  <joint name="bracket_fixed" type="fixed">
    <origin xyz="0 0 0.05" rpy="0 1.5707963267948966 0"/>
    <parent link="carriage"/><child link="bracket"/>
  </joint>
  <joint name="shoulder" type="revolute">
    <origin xyz="0.03 0 0" rpy="0.4 0 0"/>
    <parent link="bracket"/><child link="arm"/><axis xyz="0 -1 0"/>
    <limit lower="-2" upper="2" velocity="1.5" effort="50"/>
  </joint>
  <joint name="elbow" type="revolute">
    <origin xyz="0.3 0 0" rpy="0 0 0"/>
    <parent link="arm"/><child link="forearm"/><axis xyz="1 1 0"/>
    <limit lower="-2.5" upper="2.5" velocity="2"/>
  </joint>
  <joint name="wrist" type="revolute">
    <origin xyz="0.25 0.01 0" rpy="0 0 -0.7"/>
    <parent link="forearm"/><child link="hand"/><axis xyz="0 0 -1"/>
    <limit lower="-3" upper="3" velocity="3"/>
  </joint>
  <dragteach:tool xyz="0.08 0 0.02" rpy="0 0.5 0"/>
</robot>"#;

#[test]
fn a_chain_with_every_joint_kind_gives_the_kinematics_of_its_transforms() {
    let robot = Robot::from_urdf(MIXED, None, None).expect("valid");
    assert_eq!(robot.dof(), 5);
    assert!(robot.is_prismatic(1) && !robot.is_prismatic(0));
    assert!(!robot.has_dh_form());
    assert_eq!(
        (robot.min()[0], robot.max()[0]),
        (-std::f64::consts::PI, std::f64::consts::PI)
    );
    assert_eq!((robot.min()[1], robot.max()[1]), (-0.1, 0.4));
    let mut rng = Rng(12);
    for _ in 0..300 {
        let q = rng.configuration(&robot);
        let t =
            independent_fk(MIXED, "hand", &q) * from_xyz_rpy(&[0.08, 0.0, 0.02], &[0.0, 0.5, 0.0]);
        let p = Vec3::new(t[(0, 3)], t[(1, 3)], t[(2, 3)]);
        assert!((robot.fk(&q) - p).norm() < 1e-12, "{q:?}");
        let r: Matrix3<f64> = t.fixed_view::<3, 3>(0, 0).into_owned();
        assert!(rotation_angle(&robot.tool_rotation(&q), &r) < 1e-12);
    }
}

/// Every shipped arm and the mixed chain.
fn all_arms() -> Vec<(String, Robot)> {
    let mut arms: Vec<(String, Robot)> = SHIPPED_ROBOTS
        .iter()
        .map(|(file, _)| (file.to_string(), load(file)))
        .collect();
    arms.push((
        "mixed".into(),
        Robot::from_urdf(MIXED, None, None).expect("valid"),
    ));
    arms
}

#[test]
fn jacobians_match_finite_differences_on_every_arm() {
    let h = 1e-6;
    for (name, robot) in all_arms() {
        let mut rng = Rng(6);
        for _ in 0..100 {
            let q = rng.configuration(&robot);
            let chain = robot.chain(&q);
            let j = jacobian_of(&chain);
            assert_eq!(j, robot.jacobian(&q));
            let mut v = JointVector::zeros();
            for i in 0..robot.dof() {
                v[i] = rng.range(-1.0, 1.0);
            }
            let mut directional = nalgebra::SMatrix::<f64, 3, 8>::zeros();
            for k in 0..robot.dof() {
                let (mut qp, mut qm) = (q, q);
                qp[k] += h;
                qm[k] -= h;
                let fd = (robot.fk(&qp) - robot.fk(&qm)) / (2.0 * h);
                assert!(
                    (fd - j.column(k)).norm() < 1e-8,
                    "{name}: column {k} at {q:?}"
                );
                let dj_fd = (robot.jacobian(&qp) - robot.jacobian(&qm)) / (2.0 * h);
                let dj = jacobian_derivative(&chain, &j, k);
                assert!((dj_fd - dj).amax() < 1e-7, "{name}: ∂J/∂q{k}");
                // The bound the envelope's look-ahead uses holds.
                let bound = robot.second_derivative_bound_m();
                for i in 0..robot.dof() {
                    assert!(
                        dj.column(i).norm() <= bound * (1.0 + 1e-12),
                        "{name}: ∂²p/∂q{i}∂q{k}"
                    );
                }
                directional += dj * v[k];
            }
            let along = jacobian_directional_derivative(&chain, &j, &v);
            assert!((along - directional).amax() < 1e-12, "{name}");
        }
    }
}

#[test]
fn the_fastest_watched_point_is_the_fastest_of_the_finite_differences_on_every_arm() {
    // Every joint origin past the first and the tool point, moved along a random joint
    // velocity: the fastest of their central differences, at random configurations.
    let h = 1e-6;
    for (name, robot) in all_arms() {
        let mut rng = Rng(11);
        for _ in 0..100 {
            let q = rng.configuration(&robot);
            let mut dq = JointVector::zeros();
            for i in 0..robot.dof() {
                dq[i] = rng.range(-1.0, 1.0);
            }
            let points = |q: &JointVector| {
                let c = robot.chain(q);
                let mut p: Vec<Vec3> = c.origins[1..c.dof].to_vec();
                p.push(c.tool_position);
                p
            };
            let (ahead, behind) = (points(&(q + dq * h)), points(&(q - dq * h)));
            let fd = ahead
                .iter()
                .zip(&behind)
                .map(|(a, b)| (a - b).norm() / (2.0 * h))
                .fold(0.0, f64::max);
            let speed = fastest_point_speed(&robot.chain(&q), &dq);
            assert!(
                (speed - fd).abs() < 1e-7 * (1.0 + fd),
                "{name}: {speed} against {fd} at {q:?}"
            );
        }
    }
}

#[test]
fn position_ik_round_trips_on_the_six_and_seven_joint_arms() {
    for file in ["schunk_6dof.urdf", "ur5e.urdf", "panda.urdf"] {
        let robot = load(file);
        for method in [IkMethod::Dls, IkMethod::Projection, IkMethod::Augmented] {
            let options = IkOptions::new(method);
            let mut rng = Rng(31);
            let targets = 200;
            let mut reached = 0;
            for _ in 0..targets {
                let target = robot.fk(&rng.configuration(&robot));
                let s = robot.solve_ik(&target, &options).expect("finite target");
                assert!(
                    robot.within_limits(&s.q),
                    "{file} {method}: outside the limits"
                );
                if s.converged {
                    assert!((robot.fk(&s.q) - target).norm() < 1e-6);
                    reached += 1;
                }
            }
            // Past four joints the augmented step is gradient projection with the augmented
            // iteration's early stall test: a seed that has not closed in after 8 steps is
            // left, and the generic seeds sometimes all are.
            let needed = if method == IkMethod::Augmented {
                targets * 98 / 100
            } else {
                targets
            };
            assert!(reached >= needed, "{file} {method}: {reached} of {targets}");
        }
    }
}

#[test]
fn a_push_moves_the_tool_of_every_urdf_arm_its_way() {
    use dragteach_core::{AdmittanceParams, Controller, SimArm};
    for (file, _) in URDFS {
        let robot = load(file);
        let mut c = Controller::new(robot.clone(), AdmittanceParams::default()).expect("valid");
        let mut arm = SimArm::new(&robot, robot.home());
        let start = robot.fk(&robot.home());
        for k in 0..1000 {
            let t = k as f64 * 1e-3;
            c.set_force([0.0, 15.0, 0.0], t).expect("finite");
            let q = c.tick(t, arm.q()).q_command;
            assert!(robot.within_limits(&q), "{file}");
            arm.step(&q, 1e-3);
        }
        let moved = robot.fk(arm.q()) - start;
        assert!(moved.y > 0.02, "{file}: {moved:?}");
        assert!(
            moved.x.abs().max(moved.z.abs()) < 0.2 * moved.y,
            "{file}: {moved:?}"
        );
    }
}

#[test]
fn a_stored_payload_survives_urdf_and_json_and_a_bad_one_is_named() {
    use dragteach_core::payload::Payload;
    let payload = Payload {
        mass_kg: 0.8,
        com_m: [0.01, -0.02, 0.06],
        force_bias_n: [1.5, -0.7, 2.2],
        torque_bias_nm: [0.05, 0.02, -0.03],
    };
    for (name, text) in dragteach_core::robot::SHIPPED_ROBOTS {
        let robot = if name.ends_with(".json") {
            Robot::from_json(text).expect("valid")
        } else {
            Robot::from_urdf(text, None, None).expect("valid")
        };
        assert_eq!(robot.payload(), None, "{name}");
        let robot = robot.with_payload(Some(payload)).expect("valid");
        let back = Robot::from_urdf(&robot.to_urdf(), None, None).expect("valid");
        assert_eq!(back.payload(), Some(&payload), "{name} through URDF");
        if robot.has_dh_form() {
            let json = serde_json::to_string(robot.description()).expect("valid");
            let back = Robot::from_json(&json).expect("valid");
            assert_eq!(back.payload(), Some(&payload), "{name} through JSON");
        }
    }
    let urdf = Robot::paper_arm()
        .with_payload(Some(payload))
        .expect("valid")
        .to_urdf();
    let bad = urdf.replace("mass=\"0.8\"", "mass=\"-3\"");
    let e = Robot::from_urdf(&bad, None, None)
        .expect_err("refused")
        .to_string();
    assert!(e.contains("payload") && e.contains("mass"), "{e}");
    let bad = urdf.replace("mass=\"0.8\"", "mass=\"0.8\" cog=\"0 0 0\"");
    let e = Robot::from_urdf(&bad, None, None)
        .expect_err("refused")
        .to_string();
    assert!(e.contains("cog"), "{e}");
    let mut p = payload;
    p.mass_kg = f64::NAN;
    assert!(Robot::paper_arm().with_payload(Some(p)).is_err());
}

#[test]
fn the_link_transforms_compose_to_the_tool_frame_of_every_arm() {
    for (name, robot) in all_arms() {
        let links = dragteach_core::urdf::LinkTree::of(&robot, &robot.to_urdf())
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(links.joint_names.len(), robot.dof(), "{name}");
        let mut q = robot.home();
        for i in 0..robot.dof() {
            q[i] += 0.1 * (i as f64 + 1.0);
        }
        let tool = links.base_from_tool(&q.as_slice()[..robot.dof()]);
        let fk = robot.fk(&q);
        assert!(
            (tool.translation.vector - fk).norm() < 1e-9,
            "{name}: {tool:?} vs {fk:?}"
        );
        let rotation = tool.rotation.to_rotation_matrix().into_inner();
        let angle = rotation_angle(&rotation, &robot.tool_rotation(&q));
        assert!(angle < 1e-9, "{name}: the tool frame is off by {angle} rad");
    }
}

#[test]
fn a_link_tree_of_another_robot_is_refused_with_the_joint_counts() {
    let paper = Robot::paper_arm();
    let panda = load("panda.urdf");
    let err = dragteach_core::urdf::LinkTree::of(&paper, &panda.to_urdf())
        .expect_err("a 7-joint URDF does not describe a 4-joint robot");
    assert!(
        err.to_string().contains("7 moving joints for a robot of 4"),
        "{err}"
    );
}
