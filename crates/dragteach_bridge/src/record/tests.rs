//! The recording thread on scripted sessions: what the files hold read back with the `mcap`
//! crate, rotation, a full queue, a full disk.
#![allow(clippy::unwrap_used)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use dragteach_core::{Controller, Preset, Robot, SimArm};

use super::*;

/// A fresh, empty folder for one test.
fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("dragteach-record-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// `ticks` state copies of the paper's arm pushed along +y from home, one a millisecond.
fn session(ticks: u64) -> Vec<Snapshot> {
    let robot = Robot::paper_arm();
    let mut controller = Controller::new(robot.clone(), Preset::Default.params()).unwrap();
    let mut arm = SimArm::new(&robot, robot.home());
    let mut out = Vec::new();
    for k in 0..ticks {
        let t = k as f64 * 1e-3;
        controller.set_force([0.0, 12.0, 0.0], t).unwrap();
        let q = *arm.q();
        let o = *controller.tick(t, &q);
        out.push(simulated_snapshot(t, &o, &q, robot.dof()));
        arm.step(&o.q_command, 1e-3);
    }
    out
}

fn start(files: Option<McapFiles>, capacity: usize) -> (Recorder, TickQueue, AuditQueue) {
    let robot = Robot::paper_arm();
    let (tick_queue, ticks) = tick_queue(capacity);
    let (audit_queue, audit) = audit_queue(16);
    let recorder = spawn(RecordStart {
        encoder: Encoder::new(&robot, 1_700_000_000_000_000_000).unwrap(),
        files,
        live: Vec::new(),
        ticks,
        ticks_dropped: tick_queue.counter(),
        audit,
        audit_dropped: audit_queue.counter(),
        preamble: vec![],
    })
    .unwrap();
    (recorder, tick_queue, audit_queue)
}

fn refused(t_s: f64) -> AuditEntry {
    AuditEntry {
        t_s,
        kind: AuditKind::Command,
        client: Some(3),
        what: "set_params".into(),
        accepted: Some(false),
        why: Some("kd must be >= 0".into()),
        detail: None,
    }
}

/// Messages per topic, and the audit messages as JSON, of an MCAP file.
fn read_back(path: &Path) -> (BTreeMap<String, usize>, Vec<serde_json::Value>, Vec<u64>) {
    let bytes = std::fs::read(path).unwrap();
    let mut counts = BTreeMap::new();
    let mut audit = Vec::new();
    let mut state_ticks = Vec::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        *counts.entry(m.channel.topic.clone()).or_insert(0) += 1;
        match m.channel.topic.as_str() {
            "/dragteach/audit" => audit.push(serde_json::from_slice(&m.data).unwrap()),
            "/dragteach/state" => {
                let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
                state_ticks.push(v["tick"].as_u64().unwrap());
            }
            _ => {}
        }
    }
    (counts, audit, state_ticks)
}

#[test]
fn a_session_reads_back_with_every_tick_and_its_audit_trail() {
    let dir = scratch("session");
    let options = RecordOptions {
        dir: dir.clone(),
        max_file_bytes: 1 << 30,
        max_file_s: 3600.0,
    };
    let files = session_files(&options, 1_700_000_000_000_000_000).unwrap();
    let (recorder, ticks, audit) = start(Some(files), TICK_QUEUE);
    let snaps = session(1500);
    for (k, s) in snaps.iter().enumerate() {
        // The writer keeps up: no copy is dropped at this pace.
        while !ticks.push(*s) {
            std::thread::sleep(Duration::from_millis(1));
        }
        if k == 700 {
            audit.push(refused(s.t_s));
        }
    }
    let dropped_while_pacing = ticks.dropped();
    drop((ticks, audit));
    let summary = recorder.join();
    assert_eq!(summary.files.len(), 1, "{summary:?}");
    assert!(summary.fault.is_none(), "{summary:?}");
    let name = summary.files[0].file_name().unwrap().to_str().unwrap();
    assert_eq!(name, "dragteach-20231114-221320-000.mcap");
    let (counts, audit, state_ticks) = read_back(&summary.files[0]);
    for topic in topics::TOPICS {
        assert!(counts.contains_key(topic), "{topic} missing: {counts:?}");
    }
    assert_eq!(counts["/robot_description"], 1);
    // Every state copy queued is there, in order, at the full rate.
    let written = 1500 - dropped_while_pacing as usize;
    assert_eq!(counts["/dragteach/state"], written);
    assert_eq!(counts["/tf"], written);
    assert!(state_ticks.windows(2).all(|w| w[1] > w[0]));
    // 1.5 s at 10 Hz.
    assert!((14..=16).contains(&counts["/dragteach/loop"]), "{counts:?}");
    let refusal = audit
        .iter()
        .find(|a| a["kind"] == "command")
        .expect("the refused command");
    assert_eq!(refusal["accepted"], false);
    assert_eq!(refusal["why"], "kd must be >= 0");
    assert_eq!(refusal["client"], 3);
    // The mode entered at start is in the trail too.
    assert!(
        audit
            .iter()
            .any(|a| a["kind"] == "mode" && a["what"] == "guiding")
    );
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn files_rotate_by_size_and_each_reads_back_on_its_own() {
    let dir = scratch("rotate");
    let options = RecordOptions {
        dir: dir.clone(),
        max_file_bytes: 200_000,
        max_file_s: 3600.0,
    };
    let files = session_files(&options, 1_700_000_000_000_000_000).unwrap();
    let (recorder, ticks, audit) = start(Some(files), TICK_QUEUE);
    for s in session(4000) {
        while !ticks.push(s) {
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    drop((ticks, audit));
    let summary = recorder.join();
    assert!(summary.files.len() >= 2, "{summary:?}");
    let mut total = 0;
    for f in &summary.files {
        let (counts, _, _) = read_back(f);
        // Each file carries the robot, to be opened alone.
        assert_eq!(counts["/robot_description"], 1, "{}", f.display());
        total += counts["/dragteach/state"];
    }
    assert_eq!(total as u64, summary.ticks);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_full_queue_drops_and_counts_without_waiting() {
    // Nobody drains this queue.
    let (queue, _rx) = tick_queue(8);
    let snaps = session(50);
    let started = Instant::now();
    let queued = snaps.iter().filter(|s| queue.push(**s)).count();
    assert!(started.elapsed() < Duration::from_millis(50));
    assert_eq!(queued, 8);
    assert_eq!(queue.dropped(), 42);
}

#[test]
fn a_full_disk_is_a_fault_and_the_queue_never_blocks() {
    let full = Path::new("/dev/full");
    if !full.exists() {
        eprintln!("no /dev/full here; skipped");
        return;
    }
    let files = McapFiles::new(Target::File(full.into()), topics::channel_specs().unwrap());
    let (recorder, ticks, audit) = start(Some(files), 64);
    let started = Instant::now();
    for s in session(3000) {
        ticks.push(s);
    }
    // 3000 pushes, whatever the writer does: no wait.
    assert!(started.elapsed() < Duration::from_secs(2));
    let deadline = Instant::now() + Duration::from_secs(20);
    while !recorder.faulted.load(Ordering::Relaxed) && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(10));
    }
    drop((ticks, audit));
    let summary = recorder.join();
    let fault = summary.fault.expect("a fault");
    assert!(fault.contains("/dev/full"), "{fault}");
    assert!(fault.to_lowercase().contains("no space"), "{fault}");
}

#[test]
fn session_names_are_the_utc_start() {
    assert_eq!(session_name(0), "dragteach-19700101-000000");
    assert_eq!(
        session_name(951_827_696_000_000_000),
        "dragteach-20000229-123456"
    );
}
