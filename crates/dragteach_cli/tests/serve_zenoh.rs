//! `dragteach serve --zenoh`: two bridges and a subscriber on one loopback Zenoh network (peer
//! mode, no multicast scouting). The subscriber sees both arms side by side under
//! `dragteach/<robot name>/`, decodes their JointState (CDR) to the joints of `state`, their
//! WrenchStamped and their URDF; a bad configuration file stops `serve` with a clear error.

#![cfg(feature = "zenoh")]
#![allow(clippy::unwrap_used)] // a test fails loudly on a surprise

mod support;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use dragteach_bridge::ros::{self, JointState, StringMessage, WrenchStamped};
use dragteach_bridge::zenoh::{self, Wait};
use dragteach_protocol::{ClientMessage, Mode};
use support::{Client, Server, TOKEN, WAIT};

/// Every sample seen, by key, in the order it came.
type Seen = Arc<Mutex<BTreeMap<String, Vec<(Instant, Vec<u8>)>>>>;

fn robot_file(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../assets/robots")
        .join(name)
        .to_string_lossy()
        .into_owned()
}

/// A file of this test's own, removed when dropped.
struct TempFile(PathBuf);

impl TempFile {
    fn new(name: &str, text: &str) -> Self {
        let path = std::env::temp_dir().join(format!("dragteach-{}-{name}", std::process::id()));
        std::fs::write(&path, text).unwrap();
        Self(path)
    }
    fn path(&self) -> String {
        self.0.to_string_lossy().into_owned()
    }
}

impl Drop for TempFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

/// The latest sample on `key` that came after `after`, waiting for one.
fn latest(seen: &Seen, key: &str, after: Instant) -> Vec<u8> {
    let deadline = Instant::now() + WAIT;
    loop {
        if let Some((_, data)) = seen
            .lock()
            .unwrap()
            .get(key)
            .and_then(|v| v.last())
            .filter(|(at, _)| *at > after)
        {
            return data.clone();
        }
        let keys: Vec<String> = seen.lock().unwrap().keys().cloned().collect();
        assert!(
            Instant::now() < deadline,
            "nothing on {key}; seen: {keys:?}"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Moves the arm off its home with a virtual force and waits for it to stand still there.
async fn push_and_rest(c: &mut Client, force_n: [f64; 3]) -> Vec<f64> {
    let start = c
        .wait_state("guiding", None, |s| s.mode == Mode::Guiding)
        .await;
    let push = ClientMessage::VirtualForce {
        force_n,
        torque_n_m: None,
    };
    c.wait_state("2 cm off home", Some(&push), |s| {
        support::norm(support::sub(s.position_m, start.position_m)) > 0.02
    })
    .await;
    let zero = ClientMessage::VirtualForce {
        force_n: [0.0; 3],
        torque_n_m: None,
    };
    c.wait_still("rest", Some(&zero), |_| true).await;
    // A state a little later: the joints have settled too.
    tokio::time::sleep(Duration::from_millis(200)).await;
    c.state().await;
    c.state().await.q_rad
}

// Zenoh's blocking calls refuse Tokio's current-thread scheduler.
#[tokio::test(flavor = "multi_thread", worker_threads = 1)]
async fn two_bridges_publish_side_by_side_and_their_joint_states_agree_with_state() {
    // The subscriber: a peer listening on loopback, found by no one through multicast.
    // (Its own listening address is an unstable API of Zenoh's; a port free a moment ago.)
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let locator = format!("tcp/127.0.0.1:{port}");
    let config = zenoh::Config::from_json5(&format!(
        r#"{{ mode: "peer", listen: {{ endpoints: ["{locator}"] }},
             scouting: {{ multicast: {{ enabled: false }} }} }}"#
    ))
    .unwrap();
    let session = zenoh::open(config).wait().unwrap();
    let seen: Seen = Arc::default();
    let into = seen.clone();
    let _subscriber = session
        .declare_subscriber("dragteach/**")
        .callback(move |sample| {
            into.lock()
                .unwrap()
                .entry(sample.key_expr().as_str().to_owned())
                .or_default()
                .push((Instant::now(), sample.payload().to_bytes().into_owned()));
        })
        .wait()
        .unwrap();

    // Both bridges connect to it; neither is told of the other.
    let bridge_config = TempFile::new(
        "zenoh.json5",
        &format!(
            r#"{{ mode: "peer", connect: {{ endpoints: ["{locator}"] }},
                 listen: {{ endpoints: ["tcp/127.0.0.1:0"] }},
                 scouting: {{ multicast: {{ enabled: false }} }} }}"#
        ),
    );
    let zenoh_args = |robot: &str| {
        vec![
            "--no-rt".to_owned(),
            "--robot".to_owned(),
            robot_file(robot),
            "--zenoh".to_owned(),
            "--zenoh-config".to_owned(),
            bridge_config.path(),
        ]
    };
    let panda_args = zenoh_args("panda.urdf");
    let ur5e_args = zenoh_args("ur5e.urdf");
    let panda = Server::start(&panda_args.iter().map(String::as_str).collect::<Vec<_>>());
    let ur5e = Server::start(&ur5e_args.iter().map(String::as_str).collect::<Vec<_>>());

    for (server, name, force_n, dof) in [
        (&panda, "franka_emika_panda", [0.0, 15.0, 5.0], 7),
        (&ur5e, "universal_robots_ur5e", [10.0, 0.0, -5.0], 6),
    ] {
        let mut c = Client::connect(&server.ws_url(Some(TOKEN))).await;
        let home = c.state().await.q_rad;
        let q = push_and_rest(&mut c, force_n).await;
        assert_eq!(q.len(), dof);
        let moved = q
            .iter()
            .zip(&home)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(moved > 0.01, "{name}: the arm did not move off home");
        let now = Instant::now();

        // The JointState: the URDF's joint names and the joints of `state`.
        let key = |leaf: &str| format!("dragteach/{name}/{leaf}");
        let joints: JointState = ros::decode(&latest(&seen, &key("joint_states"), now)).unwrap();
        assert_eq!(joints.position.len(), dof, "{name}: {joints:?}");
        for (i, (z, s)) in joints.position.iter().zip(&q).enumerate() {
            assert!(
                (z - s).abs() < 1e-4,
                "{name} joint {i}: Zenoh {z}, state {s}"
            );
        }
        let unix_s = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .unwrap()
            .as_secs_f64();
        let stamp_s =
            f64::from(joints.header.stamp.sec) + f64::from(joints.header.stamp.nanosec) * 1e-9;
        assert!(
            (unix_s - stamp_s).abs() < 5.0,
            "{name}: stamp {stamp_s}, now {unix_s}"
        );

        // The URDF names every joint and the wrench's frame.
        let urdf: StringMessage = ros::decode(&latest(
            &seen,
            &key("robot_description"),
            Instant::now() - WAIT,
        ))
        .unwrap();
        assert!(urdf.data.contains("<robot"), "{name}");
        for n in &joints.name {
            assert!(
                urdf.data.contains(&format!("<joint name=\"{n}\"")),
                "{name}: {n}"
            );
        }
        let wrench: WrenchStamped = ros::decode(&latest(&seen, &key("wrench"), now)).unwrap();
        assert!(
            urdf.data
                .contains(&format!("<link name=\"{}\"", wrench.header.frame_id)),
            "{name}: wrench in {:?}",
            wrench.header.frame_id
        );

        // The recording's state message, as JSON.
        let state: serde_json::Value =
            serde_json::from_slice(&latest(&seen, &key("state"), now)).unwrap();
        let q_json: Vec<f64> = serde_json::from_value(state["q_rad"].clone()).unwrap();
        for (z, s) in q_json.iter().zip(&q) {
            assert!((z - s).abs() < 1e-4, "{name}: state {q_json:?}, /ws {q:?}");
        }
    }

    // The rate of joint_states, over two seconds.
    let count = |key: &str| seen.lock().unwrap().get(key).map_or(0, Vec::len);
    let key = "dragteach/franka_emika_panda/joint_states";
    let before = count(key);
    std::thread::sleep(Duration::from_secs(2));
    let rate_hz = (count(key) - before) as f64 / 2.0;
    eprintln!("joint_states at {rate_hz} Hz");
    assert!(rate_hz >= 100.0, "joint_states at {rate_hz} Hz");
}

#[test]
fn a_bad_zenoh_configuration_stops_serve_with_a_clear_error() {
    let bad = TempFile::new(
        "bad-zenoh.json5",
        "{ mode: \"peer\", listen: { endpoints: 7 } }",
    );
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_dragteach"))
        .args(["serve", "--listen", "127.0.0.1:0", "--no-record", "--no-rt"])
        .args(["--zenoh", "--zenoh-config", &bad.path()])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains(&format!("the Zenoh configuration {}:", bad.path())),
        "{stderr}"
    );
}
