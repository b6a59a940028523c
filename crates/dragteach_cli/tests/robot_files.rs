//! `--robot` with URDF and JSON files, `--base` and `--tip`, and `dragteach urdf`, run as
//! the binary.

#![allow(clippy::unwrap_used)] // a test fails loudly on a surprise

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn dragteach(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_dragteach"))
        .args(args)
        .output()
        .unwrap()
}

fn asset(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../assets/robots")
        .join(name)
        .to_string_lossy()
        .into_owned()
}

fn stdout_json(out: &Output) -> serde_json::Value {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// A file in the target directory's temporary folder, unique to this test.
fn temp_file(name: &str, text: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("robot_files");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

/// Two arms of three joints from one base: `left_tool` and `right_tool` are the leaves.
fn two_armed() -> String {
    let mut text = String::from(r#"<robot name="two arms"><link name="base"/>"#);
    for side in ["left", "right"] {
        let mut parent = "base".to_string();
        for i in 1..=3 {
            let child = format!("{side}_{i}");
            let axis = if i == 1 { "0 0 1" } else { "0 1 0" };
            text += &format!(
                r#"<link name="{child}"/><joint name="{side}_j{i}" type="revolute">
                <parent link="{parent}"/><child link="{child}"/>
                <origin xyz="0 {y} 0.3" rpy="0 0 0"/><axis xyz="{axis}"/>
                <limit lower="-2" upper="2" velocity="1" effort="10"/></joint>"#,
                y = if side == "left" { 0.1 } else { -0.1 },
            );
            parent = child;
        }
        text += &format!(
            r#"<link name="{side}_tool"/><joint name="{side}_fixed" type="fixed">
            <parent link="{parent}"/><child link="{side}_tool"/>
            <origin xyz="0.2 0 0"/></joint>"#
        );
    }
    text + "</robot>"
}

#[test]
fn urdf_writes_the_papers_arm_as_shipped() {
    let out = dragteach(&["urdf"]);
    assert!(out.status.success());
    let shipped = std::fs::read_to_string(asset("schunk_4dof.urdf")).unwrap();
    assert_eq!(String::from_utf8(out.stdout).unwrap(), shipped);
}

#[test]
fn urdf_of_a_urdf_robot_reads_back_to_its_fk() {
    let panda = asset("panda.urdf");
    let written = Path::new(env!("CARGO_TARGET_TMPDIR")).join("panda_written.urdf");
    let out = dragteach(&[
        "urdf",
        "--robot",
        &panda,
        "--output",
        &written.to_string_lossy(),
    ]);
    assert!(out.status.success() && out.stdout.is_empty());
    let q = ["0.3", "-0.5", "0.9", "-2.0", "1.1", "2.5", "-1.3"];
    let fk_of = |file: &str| {
        let mut args = vec!["fk", "--robot", file];
        args.extend(q);
        stdout_json(&dragteach(&args))["position_m"].clone()
    };
    let (a, b) = (fk_of(&panda), fk_of(&written.to_string_lossy()));
    for i in 0..3 {
        let (a, b) = (a[i].as_f64().unwrap(), b[i].as_f64().unwrap());
        assert!((a - b).abs() < 1e-12, "{a} against {b}");
    }
}

#[test]
fn urdf_check_says_what_each_shipped_arm_is() {
    for (file, joints, dh, paper) in [
        ("schunk_4dof.json", 4, true, true),
        ("schunk_4dof.urdf", 4, true, true),
        ("schunk_6dof.urdf", 6, false, false),
        ("ur5e.urdf", 6, false, false),
        ("panda.urdf", 7, true, false),
    ] {
        let v = stdout_json(&dragteach(&["urdf", "--check", "--robot", &asset(file)]));
        assert_eq!(v["joints"].as_array().unwrap().len(), joints, "{file}");
        assert_eq!(v["dh_form"], dh, "{file}");
        assert_eq!(v["paper_structure"], paper, "{file}");
        let trip = &v["urdf_round_trip"];
        assert!(
            trip["max_position_error_m"].as_f64().unwrap() < 1e-12,
            "{file}: {trip}"
        );
    }
}

#[test]
fn base_and_tip_pick_the_chain_and_several_leaves_are_named() {
    let path = temp_file("two_arms.urdf", &two_armed());
    let file = path.to_string_lossy();
    let out = dragteach(&["urdf", "--check", "--robot", &file]);
    assert_eq!(out.status.code(), Some(2));
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(
        e.contains("left_tool") && e.contains("right_tool"),
        "the leaves are named: {e}"
    );
    let v = stdout_json(&dragteach(&[
        "urdf",
        "--check",
        "--robot",
        &file,
        "--tip",
        "right_tool",
    ]));
    let names: Vec<&str> = v["joints"]
        .as_array()
        .unwrap()
        .iter()
        .map(|j| j["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["right_j1", "right_j2", "right_j3"]);
    // At zero the right arm stands straight up from y = -0.1 to its tool 0.2 m out along x.
    let p = stdout_json(&dragteach(&[
        "fk",
        "--robot",
        &file,
        "--tip",
        "right_tool",
        "0",
        "0",
        "0",
    ]))["position_m"]
        .clone();
    let want = [0.2, -0.3, 0.9];
    for i in 0..3 {
        assert!((p[i].as_f64().unwrap() - want[i]).abs() < 1e-12, "{p}");
    }
    // From the first link on, two joints are left: too few.
    let out = dragteach(&[
        "urdf",
        "--check",
        "--robot",
        &file,
        "--base",
        "left_1",
        "--tip",
        "left_tool",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains('2'));
    let out = dragteach(&["urdf", "--robot", &file, "--tip", "left_toll"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("\"left_toll\""));
}

#[test]
fn a_malformed_robot_file_is_refused_with_the_element_named() {
    let typo = temp_file(
        "typo.urdf",
        &two_armed().replace(r#"<parent link="right_2"/>"#, r#"<parent link="rihgt_2"/>"#),
    );
    let out = dragteach(&["fk", "--robot", &typo.to_string_lossy(), "0", "0", "0"]);
    assert_eq!(out.status.code(), Some(2));
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("right_j3") && e.contains("rihgt_2"), "{e}");
    let nan = temp_file(
        "nan.urdf",
        &two_armed().replacen(r#"xyz="0 0.1 0.3""#, r#"xyz="0 NaN 0.3""#, 1),
    );
    let out = dragteach(&[
        "fk",
        "--robot",
        &nan.to_string_lossy(),
        "--tip",
        "left_tool",
        "0",
        "0",
        "0",
    ]);
    assert_eq!(out.status.code(), Some(2));
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("left_j1") && e.contains("not finite"), "{e}");
    let out = dragteach(&["urdf", "--robot", &asset("schunk_4dof.json"), "--tip", "x"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("D-H table"));
}

#[test]
fn sim_and_bench_take_a_urdf_robot() {
    let csv = temp_file("push.csv", "t_s,fx_n,fy_n,fz_n\n0,0,12,0\n0.4,0,0,0\n");
    let out = dragteach(&[
        "sim",
        "--robot",
        &asset("ur5e.urdf"),
        "--force-csv",
        &csv.to_string_lossy(),
        "--duration-s",
        "0.5",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let y = header.iter().position(|h| *h == "y_m").unwrap();
    assert_eq!(header.iter().filter(|h| h.starts_with('q')).count(), 6);
    let rows: Vec<Vec<f64>> = text
        .lines()
        .filter_map(|l| l.split(',').map(|f| f.parse().ok()).collect())
        .collect();
    assert!(rows.len() > 400, "{} rows", rows.len());
    // The tool moved along +y under the push.
    let dy = rows[rows.len() - 1][y] - rows[0][y];
    assert!(dy > 0.005, "the tool moved {dy} m along y");
    let v = stdout_json(&dragteach(&[
        "bench",
        "--robot",
        &asset("panda.urdf"),
        "--n",
        "50",
        "--ticks",
        "1000",
        "--safety-drags",
        "2",
        "--safety-drag-s",
        "0.2",
    ]));
    assert_eq!(v["robot"], "Franka Emika Panda");
    let pose = &v["full_pose"];
    assert!(pose["success_rate"].as_f64().unwrap() >= 0.96, "{pose}");
    assert!(pose["median_us"].as_f64().unwrap() > 0.0, "{pose}");
    // The Panda has the closed form; the Newton solve is measured beside it, and the
    // closed form's W is no worse against the same restarts.
    assert_eq!(pose["solver"], "closed form (q7 swept)", "{pose}");
    let share = |p: &serde_json::Value| {
        p["w_versus_restarts"]["share_within_5_percent"]
            .as_f64()
            .unwrap()
    };
    assert!(
        pose["newton"]["success_rate"].as_f64().unwrap() >= 0.96,
        "{pose}"
    );
    assert!(share(pose) >= share(&pose["newton"]), "{pose}");
}

#[test]
fn ik_solves_a_full_pose_given_as_rpy_or_quaternion_and_in_batch() {
    let panda = asset("panda.urdf");
    // The tool pointing straight down (a half turn about x) in front of the Panda.
    let down = [
        "ik",
        "--robot",
        &panda,
        "0.45",
        "0.1",
        "0.4",
        "--rpy",
        "3.141592653589793",
        "0",
        "0",
    ];
    let out = dragteach(&down);
    let v = stdout_json(&out);
    assert_eq!(v["converged"], true, "{v}");
    // The Panda has the closed form; `--method dls` asks for the Newton solve.
    assert_eq!(v["solver"], "closed_form", "{v}");
    let dls = stdout_json(&dragteach(&[&down[..], &["--method", "dls"]].concat()));
    assert_eq!(dls["converged"], true, "{dls}");
    assert_eq!(dls["solver"], "newton", "{dls}");
    let q: Vec<String> = v["q_rad"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap().to_string())
        .collect();
    assert_eq!(q.len(), 7);
    // Judged by the FK of the answer.
    let robot =
        dragteach_core::Robot::from_urdf(&std::fs::read_to_string(&panda).unwrap(), None, None)
            .unwrap();
    let qv: Vec<f64> = q.iter().map(|s| s.parse().unwrap()).collect();
    let pose = robot.tool_pose(&robot.joints_from_slice(&qv).unwrap());
    assert!((pose.translation.vector - nalgebra::Vector3::new(0.45, 0.1, 0.4)).norm() < 1e-6);
    let down = pose.rotation.matrix() * nalgebra::Vector3::z();
    assert!((down + nalgebra::Vector3::z()).norm() < 1e-6, "{down}");
    // The same as a quaternion (w x y z), and in a batch with a point and an unreachable pose.
    let out = dragteach(&[
        "ik", "--robot", &panda, "0.45", "0.1", "0.4", "--quat", "0", "1", "0", "0",
    ]);
    assert_eq!(stdout_json(&out)["converged"], true);
    let mut child = Command::new(env!("CARGO_BIN_EXE_dragteach"))
        .args(["ik", "--robot", &panda, "--batch"])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    use std::io::Write;
    child
        .stdin
        .take()
        .unwrap()
        .write_all(b"0.45,0.1,0.4,0,1,0,0\n0.5,0,0.4\n3,0,0,0,0,0\n0.4,0,0.4,0,0,nan\n")
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    let lines: Vec<serde_json::Value> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 4);
    assert_eq!(lines[0]["converged"], true);
    assert_eq!(lines[1]["converged"], true);
    assert!(lines[1].get("orientation_error_rad").is_none(), "a point");
    assert_eq!(lines[2]["converged"], false);
    assert!(lines[2]["position_error_m"].as_f64().unwrap() > 1.0);
    assert!(lines[3]["error"].as_str().unwrap().contains("not finite"));
    // The paper's arm has four joints: no full pose.
    let out = dragteach(&["ik", "0.4", "0", "0.4", "--rpy", "0", "0", "0"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("six joints"));
}
