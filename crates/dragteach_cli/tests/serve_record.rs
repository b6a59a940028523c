//! `dragteach serve --record DIR`: a scripted session read back with the `mcap` crate, every
//! tick at the loop's rate and the audit trail (a refused command is there with its reason);
//! a file cut short by a kill still reads up to the cut.

#![allow(clippy::unwrap_used)] // a test fails loudly on a surprise

mod support;

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use dragteach_protocol::{ClientMessage, ErrorCode, Mode, ServerMessage};
use support::{Client, Server, TOKEN, interrupt, messages, only_file, scratch};

#[tokio::test(flavor = "current_thread")]
async fn a_recorded_session_holds_every_tick_and_the_audit_trail() {
    let dir = scratch("record");
    let dir_arg = dir.to_str().unwrap().to_string();
    let mut server = Server::start(&["--no-rt", "--record", &dir_arg]);
    let mut c = Client::connect(&server.ws_url(Some(TOKEN))).await;
    c.wait_state("guiding", None, |s| s.mode == Mode::Guiding)
        .await;
    // A refused command: the period is the loop's.
    c.send_text(r#"{"type":"set_params","params":{"period_s":0.002}}"#)
        .await;
    let reply = c.next_reply().await;
    let ServerMessage::Error { code, message, .. } = reply else {
        panic!("{reply:?}");
    };
    assert_eq!(code, ErrorCode::RejectedParams);
    // One carried out, and a drag.
    let mut params = c.hello.params.clone();
    params.kd *= 1.5;
    c.send(&ClientMessage::SetParams { params }).await;
    let push = ClientMessage::VirtualForce {
        force_n: [0.0, 10.0, 0.0],
        torque_n_m: None,
    };
    let start = Instant::now();
    let mut last = None;
    while start.elapsed() < Duration::from_millis(1500) {
        c.keep_alive(Some(&push), &mut last).await;
        c.state().await;
    }
    interrupt(&server.child);
    let status = server.child.wait().unwrap();
    assert!(status.success(), "{status:?}");
    // Everything it said, to the end of its output.
    let said: Vec<String> = server.stdout.iter().collect();
    let file = only_file(&dir);
    assert!(
        said.iter()
            .any(|l| l == &format!("dragteach serve: recorded {}", file.display())),
        "{said:?}"
    );
    let bytes = std::fs::read(&file).unwrap();
    let (all, cut) = messages(&bytes);
    assert!(!cut, "the file ended cleanly");
    let mut counts: BTreeMap<&str, usize> = BTreeMap::new();
    for (t, _) in &all {
        *counts.entry(t.as_str()).or_insert(0) += 1;
    }
    for topic in [
        "/robot_description",
        "/tf",
        "/dragteach/tool_pose",
        "/dragteach/force",
        "/dragteach/state",
        "/dragteach/loop",
        "/dragteach/audit",
    ] {
        assert!(counts.contains_key(topic), "{topic}: {counts:?}");
    }
    // Every tick the loop ran, at its rate: the ticks between the first and the last state
    // are all there but those the loop counted as dropped.
    let states: Vec<&serde_json::Value> = all
        .iter()
        .filter(|(t, _)| t == "/dragteach/state")
        .map(|(_, v)| v)
        .collect();
    let ticks: Vec<u64> = states.iter().map(|s| s["tick"].as_u64().unwrap()).collect();
    assert!(ticks.windows(2).all(|w| w[1] > w[0]), "ticks in order");
    let dropped = all
        .iter()
        .filter(|(t, _)| t == "/dragteach/loop")
        .map(|(_, v)| v["records_dropped"].as_u64().unwrap())
        .max()
        .unwrap();
    let span = ticks.last().unwrap() - ticks[0] + 1;
    assert!(
        states.len() as u64 + dropped >= span,
        "{} states, {dropped} dropped, over {span} ticks",
        states.len()
    );
    let seconds =
        states.last().unwrap()["t_s"].as_f64().unwrap() - states[0]["t_s"].as_f64().unwrap();
    let rate_hz = states.len() as f64 / seconds;
    eprintln!(
        "recorded {} states over {seconds:.2} s ({rate_hz:.0} Hz), {dropped} dropped, {} bytes",
        states.len(),
        bytes.len()
    );
    assert!(seconds > 1.4, "{seconds} s recorded");
    // The loop runs at 1 kHz; a loaded machine skips deadlines, never the record of a tick.
    assert!(rate_hz > 300.0, "{rate_hz} Hz");
    // The audit trail.
    let audit: Vec<&serde_json::Value> = all
        .iter()
        .filter(|(t, _)| t == "/dragteach/audit")
        .map(|(_, v)| v)
        .collect();
    let refused = audit
        .iter()
        .find(|a| a["kind"] == "command" && a["what"] == "set_params" && a["accepted"] == false)
        .expect("the refused set_params");
    assert_eq!(refused["why"].as_str().unwrap(), message);
    assert_eq!(refused["client"], c.hello.client_id);
    assert!(
        audit
            .iter()
            .any(|a| a["kind"] == "command" && a["what"] == "set_params" && a["accepted"] == true)
    );
    assert!(
        audit
            .iter()
            .any(|a| a["kind"] == "params" && a["what"] == "set_params")
    );
    assert!(
        audit
            .iter()
            .any(|a| a["kind"] == "control" && a["what"] == "take")
    );
    assert!(
        audit.iter().any(|a| a["kind"] == "command"
            && a["what"] == "virtual_force"
            && a["accepted"] == true)
    );
    // The parameters in force at the start.
    assert!(
        audit
            .iter()
            .any(|a| a["kind"] == "params" && a["what"] == "start")
    );
    let _ = std::fs::remove_dir_all(dir);
}

#[tokio::test(flavor = "current_thread")]
async fn a_file_cut_short_by_a_kill_reads_up_to_the_cut() {
    let dir = scratch("kill");
    let dir_arg = dir.to_str().unwrap().to_string();
    let mut server = Server::start(&["--no-rt", "--record", &dir_arg]);
    let mut c = Client::connect(&server.ws_url(Some(TOKEN))).await;
    // Long enough for chunks to reach the disk (they are flushed every second).
    c.wait_state("2.5 s", None, |s| s.t_s > 2.5).await;
    server.child.kill().unwrap();
    server.child.wait().unwrap();
    let bytes = std::fs::read(only_file(&dir)).unwrap();
    let (all, cut) = messages(&bytes);
    assert!(cut, "a killed recording has no footer");
    let states = all.iter().filter(|(t, _)| t == "/dragteach/state").count();
    assert!(all[0].0 == "/robot_description", "{:?}", all[0].0);
    assert!(states > 500, "{states} states read before the cut");
    let _ = std::fs::remove_dir_all(dir);
}
