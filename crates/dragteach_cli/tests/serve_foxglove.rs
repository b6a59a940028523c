//! `dragteach serve --foxglove ADDR`: a Foxglove WebSocket client (the SDK's subprotocol)
//! sees the advertised channels, the URDF, and transforms that agree with `state`; the gate
//! keeps `/ws`'s rules.

#![allow(clippy::unwrap_used)] // a test fails loudly on a surprise

mod support;

use std::collections::{BTreeMap, HashMap};
use std::time::{Duration, Instant};

use dragteach_protocol::{ClientMessage, Mode};
use foxglove::schemas::FrameTransforms;
use futures_util::{SinkExt, StreamExt};
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use prost::Message as _;
use support::{Client, Server, TOKEN, WAIT};
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;

/// The address of the Foxglove server the bridge says it runs.
fn foxglove_addr(server: &Server) -> String {
    let deadline = Instant::now() + WAIT;
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        let line = server
            .stdout
            .recv_timeout(left)
            .expect("the bridge did not say where Foxglove connects");
        if let Some(rest) = line.strip_prefix("dragteach serve: Foxglove ws://") {
            return rest.to_string();
        }
    }
}

type Ws =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

async fn connect(
    addr: &str,
    host: Option<&str>,
) -> Result<Ws, tokio_tungstenite::tungstenite::Error> {
    let mut request = format!("ws://{addr}/").into_client_request().unwrap();
    request
        .headers_mut()
        .insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
    if let Some(h) = host {
        request.headers_mut().insert("Host", h.parse().unwrap());
    }
    let (ws, response) = tokio::time::timeout(WAIT, tokio_tungstenite::connect_async(request))
        .await
        .expect("connect timed out")?;
    assert_eq!(
        response.headers().get("sec-websocket-protocol").unwrap(),
        "foxglove.sdk.v1"
    );
    Ok(ws)
}

fn isometry(t: &foxglove::schemas::FrameTransform) -> Isometry3<f64> {
    let p = t.translation.as_ref().unwrap();
    let r = t.rotation.as_ref().unwrap();
    Isometry3::from_parts(
        Translation3::new(p.x, p.y, p.z),
        UnitQuaternion::from_quaternion(Quaternion::new(r.w, r.x, r.y, r.z)),
    )
}

/// The tool point of a set of transforms: the frame that is no one's parent, composed up to
/// the root.
fn tool_point(tf: &FrameTransforms) -> [f64; 3] {
    let parent_of: HashMap<&str, (&str, Isometry3<f64>)> = tf
        .transforms
        .iter()
        .map(|t| {
            (
                t.child_frame_id.as_str(),
                (t.parent_frame_id.as_str(), isometry(t)),
            )
        })
        .collect();
    let parents: Vec<&str> = tf
        .transforms
        .iter()
        .map(|t| t.parent_frame_id.as_str())
        .collect();
    let mut frame = tf
        .transforms
        .iter()
        .map(|t| t.child_frame_id.as_str())
        .find(|c| !parents.contains(c))
        .unwrap();
    let mut pose = Isometry3::identity();
    while let Some((parent, t)) = parent_of.get(frame) {
        pose = t * pose;
        frame = parent;
    }
    let v = pose.translation.vector;
    [v.x, v.y, v.z]
}

fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

#[tokio::test(flavor = "current_thread")]
async fn foxglove_sees_the_channels_the_urdf_and_transforms_that_agree_with_state() {
    let server = Server::start(&["--no-rt", "--foxglove", "127.0.0.1:0"]);
    let fox = foxglove_addr(&server);
    // Move the arm off its home, let it come to rest.
    let mut c = Client::connect(&server.ws_url(Some(TOKEN))).await;
    let start = c
        .wait_state("guiding", None, |s| s.mode == Mode::Guiding)
        .await;
    let push = ClientMessage::VirtualForce {
        force_n: [0.0, 15.0, 5.0],
        torque_n_m: None,
    };
    c.wait_state("3 cm along +y", Some(&push), |s| {
        s.position_m[1] - start.position_m[1] > 0.03
    })
    .await;
    let zero = ClientMessage::VirtualForce {
        force_n: [0.0; 3],
        torque_n_m: None,
    };
    let rest = c.wait_still("rest", Some(&zero), |_| true).await;

    let mut ws = connect(&fox, None).await.unwrap();
    // The advertised channels.
    let mut channels: BTreeMap<String, serde_json::Value> = BTreeMap::new();
    let deadline = Instant::now() + WAIT;
    while channels.len() < 7 {
        assert!(Instant::now() < deadline, "advertised: {channels:?}");
        let m = tokio::time::timeout(WAIT, ws.next())
            .await
            .unwrap()
            .unwrap()
            .unwrap();
        if let Message::Text(t) = m {
            let v: serde_json::Value = serde_json::from_str(t.as_str()).unwrap();
            if v["op"] == "advertise" {
                for ch in v["channels"].as_array().unwrap() {
                    channels.insert(ch["topic"].as_str().unwrap().to_string(), ch.clone());
                }
            }
        }
    }
    for (topic, schema) in [
        ("/tf", "foxglove.FrameTransforms"),
        ("/dragteach/tool_pose", "foxglove.PoseInFrame"),
        ("/dragteach/force", "foxglove.SceneUpdate"),
        ("/robot_description", "std_msgs/msg/String"),
        ("/dragteach/state", "dragteach.State"),
        ("/dragteach/loop", "dragteach.Loop"),
        ("/dragteach/audit", "dragteach.Audit"),
    ] {
        assert_eq!(channels[topic]["schemaName"], schema, "{topic}");
    }
    assert_eq!(channels["/tf"]["encoding"], "protobuf");
    let subscribe: Vec<serde_json::Value> = ["/tf", "/robot_description", "/dragteach/state"]
        .iter()
        .enumerate()
        .map(|(k, t)| serde_json::json!({ "id": k, "channelId": channels[*t]["id"] }))
        .collect();
    ws.send(Message::text(
        serde_json::json!({ "op": "subscribe", "subscriptions": subscribe }).to_string(),
    ))
    .await
    .unwrap();

    let mut urdf = None;
    let mut tfs: BTreeMap<u64, FrameTransforms> = BTreeMap::new();
    let mut states: BTreeMap<u64, serde_json::Value> = BTreeMap::new();
    let deadline = Instant::now() + WAIT;
    while urdf.is_none() || tfs.len() < 300 {
        assert!(Instant::now() < deadline, "{} transforms", tfs.len());
        let m = tokio::time::timeout(WAIT, ws.next())
            .await
            .unwrap()
            .unwrap()
            .unwrap();
        let Message::Binary(b) = m else { continue };
        assert_eq!(b[0], 1, "message data");
        let sub = u32::from_le_bytes(b[1..5].try_into().unwrap());
        let log_time = u64::from_le_bytes(b[5..13].try_into().unwrap());
        let payload = &b[13..];
        match sub {
            0 => {
                tfs.insert(log_time, FrameTransforms::decode(payload).unwrap());
            }
            1 => {
                let v: serde_json::Value = serde_json::from_slice(payload).unwrap();
                urdf = Some(v["data"].as_str().unwrap().to_string());
            }
            _ => {
                states.insert(log_time, serde_json::from_slice(payload).unwrap());
            }
        }
    }
    // The URDF names every frame of the transforms.
    let urdf = urdf.unwrap();
    assert!(urdf.contains("<robot"), "{urdf:.200}");
    let (_, any) = tfs.iter().next().unwrap();
    for t in &any.transforms {
        for frame in [&t.parent_frame_id, &t.child_frame_id] {
            assert!(urdf.contains(&format!("<link name=\"{frame}\"")), "{frame}");
        }
    }
    // Transforms at ≥ 100 Hz.
    let first = *tfs.keys().next().unwrap();
    let last = *tfs.keys().last().unwrap();
    let rate_hz = (tfs.len() - 1) as f64 / ((last - first) as f64 * 1e-9);
    eprintln!("Foxglove /tf at {rate_hz:.0} Hz");
    assert!(rate_hz >= 100.0, "{rate_hz} Hz");
    // Each state and the transforms of its tick: the tool point composed is the state's.
    let mut matched = 0;
    for (t, s) in &states {
        if let Some(tf) = tfs.get(t) {
            let p: Vec<f64> = s["position_m"]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect();
            let d = distance(tool_point(tf), [p[0], p[1], p[2]]);
            assert!(d < 1e-9, "{d} m apart at {t}");
            matched += 1;
        }
    }
    assert!(matched > 100, "{matched} matched");
    // And the arm at rest where `/ws`'s state has it.
    let (_, latest) = tfs.iter().last().unwrap();
    let d = distance(tool_point(latest), rest.position_m);
    assert!(d < 2e-4, "{d} m from /ws's state at rest");
    assert!(distance(rest.position_m, start.position_m) > 0.03);
}

#[tokio::test(flavor = "current_thread")]
async fn the_foxglove_gate_refuses_a_host_that_is_no_loopback_name() {
    let server = Server::start(&["--no-rt", "--foxglove", "127.0.0.1:0"]);
    let fox = foxglove_addr(&server);
    let refused = connect(&fox, Some("evil.example")).await;
    match refused {
        Err(tokio_tungstenite::tungstenite::Error::Http(r)) => {
            assert_eq!(r.status().as_u16(), 403);
        }
        other => panic!("{:?}", other.map(|_| "connected")),
    }
    // The bridge goes on serving.
    let ok = connect(&fox, None).await;
    assert!(ok.is_ok());
    tokio::time::sleep(Duration::from_millis(10)).await;
}
