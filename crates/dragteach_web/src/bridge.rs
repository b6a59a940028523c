//! The page as the operator console of a bridge (`dragteach serve`): the protocol side of
//! the WebSocket link, free of browser code. The page's script owns the socket and hands
//! every text frame to [`BridgeLink::receive`]; what the link has to say goes out through
//! [`BridgeLink::take_outbox`]. The messages are the bridge's own types
//! (`dragteach_protocol`), so both ends agree on every field.

use dragteach_protocol::{
    ClientMessage, ControlInfo, Hello, LoopStats, MAX_VIRTUAL_FORCE_N, PROTOCOL_VERSION, Params,
    SensorStatus, ServerMessage, State as RemoteState, TeachAction,
};
use serde::Serialize;

/// A `ping` goes out this often, milliseconds (the round trip is the link's latency).
pub const PING_INTERVAL_MS: f64 = 1000.0;
/// While dragging, the virtual force is resent at least this often even when it has not
/// changed, milliseconds: well inside the bridge's deadman (0.25 s by default).
pub const FORCE_REFRESH_MS: f64 = 50.0;
/// Messages queued while the socket cannot take them are dropped beyond this many (the
/// newest virtual force supersedes the older ones anyway).
pub const MAX_OUTBOX: usize = 64;

/// Why a request to the bridge was refused on this side (nothing was sent).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum BridgeError {
    /// The socket is not open or the bridge has not said hello yet.
    #[error("not connected to a bridge")]
    NotConnected,
    /// This page has no valid token: it observes only.
    #[error("observing only: open the page with the bridge's token (&token=…) to command the arm")]
    NoToken,
    /// Another connection controls the arm.
    #[error("another client (#{0}) controls the arm")]
    OtherController(u64),
    /// The bridge speaks another protocol version: observe only.
    #[error("the bridge speaks protocol version {theirs}, this page {ours}: observing only")]
    Version {
        /// The bridge's version.
        theirs: u32,
        /// This page's version.
        ours: u32,
    },
    /// A message from the bridge that this page cannot read.
    #[error("unreadable message from the bridge: {0}")]
    Unreadable(String),
    /// A request this page refuses before sending it.
    #[error("{0}")]
    Invalid(String),
}

/// Where the link is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LinkPhase {
    /// The socket is opening, or open and waiting for `hello`.
    Connecting,
    /// `hello` received; `state` flows.
    Connected,
    /// The socket closed (see [`LinkStatus::close_reason`]).
    Closed,
}

/// What a received frame was, for the page to act on.
#[derive(Debug, Clone, PartialEq)]
pub enum Received {
    /// The bridge introduced itself: the page rebuilds its arm from this robot.
    Hello,
    /// A new state of the bridge's arm, for the page to show (the link keeps only the
    /// figures of its own status).
    State(Box<RemoteState>),
    /// Who controls changed.
    Control,
    /// The bridge refused one of this page's messages.
    Error(String),
    /// The bridge's parameters changed (see [`BridgeLink::params`]).
    Params,
    /// A ping came back.
    Pong,
    /// A message type this page does not know (a newer bridge's): ignored.
    Ignored,
}

/// The server message types this page reads; others are a newer bridge's and are ignored.
const KNOWN_TYPES: &[&str] = &["hello", "state", "control", "error", "params", "pong"];

/// The `type` of a JSON object, if it has one.
fn type_tag(text: &str) -> Option<String> {
    #[derive(serde::Deserialize)]
    struct Tag {
        #[serde(rename = "type")]
        type_name: String,
    }
    serde_json::from_str::<Tag>(text).ok().map(|t| t.type_name)
}

/// The link as the page shows it (status line, tests).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LinkStatus {
    /// The WebSocket URL (without the token).
    pub url: String,
    /// Where the link is.
    pub phase: LinkPhase,
    /// The bridge's name and version (`hello.server`).
    pub server: Option<String>,
    /// The sensor and arm drivers (`hello.sensor`, `hello.arm`).
    pub sensor_spec: Option<String>,
    /// See `sensor_spec`.
    pub arm_spec: Option<String>,
    /// This connection's id at the bridge.
    pub client_id: Option<u64>,
    /// True when this page commands the arm.
    pub you_control: bool,
    /// True when this page has a valid token (it may take control).
    pub can_control: bool,
    /// The controlling connection, if any.
    pub controller: Option<u64>,
    /// The last ping's round trip, milliseconds.
    pub rtt_ms: Option<f64>,
    /// From sending a new virtual force to the first `state` that carries it, milliseconds.
    pub force_latency_ms: Option<f64>,
    /// `state` messages per second, measured.
    pub state_rate_hz: Option<f64>,
    /// Milliseconds since the last `state`.
    pub state_age_ms: Option<f64>,
    /// The sensor's sample rate, Hz.
    pub sensor_rate_hz: Option<f64>,
    /// The sensor's fault, if any (`silent`, `garbage`, …).
    pub sensor_fault: Option<String>,
    /// The bridge's control-loop figures.
    pub loop_stats: Option<LoopStats>,
    /// The last error the bridge sent, or a refusal on this side.
    pub last_error: Option<String>,
    /// Why the socket closed.
    pub close_reason: Option<String>,
}

/// The protocol side of one connection to a bridge.
#[derive(Debug, Clone)]
pub struct BridgeLink {
    url: String,
    phase: LinkPhase,
    hello: Option<Hello>,
    sensor: Option<SensorStatus>,
    loop_stats: Option<LoopStats>,
    control: Option<ControlInfo>,
    params: Option<Params>,
    outbox: Vec<String>,
    last_error: Option<String>,
    close_reason: Option<String>,
    next_ping_id: u64,
    ping_in_flight: Option<(u64, f64)>,
    last_ping_ms: Option<f64>,
    rtt_ms: Option<f64>,
    last_force: [f64; 3],
    last_force_ms: Option<f64>,
    force_probe: Option<([f64; 3], f64)>,
    force_latency_ms: Option<f64>,
    last_state_ms: Option<f64>,
    state_interval_ms: Option<f64>,
    now_ms: f64,
}

impl BridgeLink {
    /// A link to `url` whose socket is being opened.
    pub fn new(url: &str) -> Self {
        Self {
            url: url.to_string(),
            phase: LinkPhase::Connecting,
            hello: None,
            sensor: None,
            loop_stats: None,
            control: None,
            params: None,
            outbox: Vec::new(),
            last_error: None,
            close_reason: None,
            next_ping_id: 1,
            ping_in_flight: None,
            last_ping_ms: None,
            rtt_ms: None,
            last_force: [0.0; 3],
            last_force_ms: None,
            force_probe: None,
            force_latency_ms: None,
            last_state_ms: None,
            state_interval_ms: None,
            now_ms: 0.0,
        }
    }

    /// True once the bridge said hello and until the socket closes.
    pub fn is_connected(&self) -> bool {
        self.phase == LinkPhase::Connected
    }

    /// The bridge's `hello`.
    pub fn hello(&self) -> Option<&Hello> {
        self.hello.as_ref()
    }

    /// The parameters in force at the bridge: from `hello`, then from each `params`.
    pub fn params(&self) -> Option<&Params> {
        self.params.as_ref()
    }

    /// Handles one text frame from the bridge at `now_ms`. A frame this page cannot read is
    /// an error for the page to show; the link stays as it was.
    pub fn receive(&mut self, text: &str, now_ms: f64) -> Result<Received, BridgeError> {
        self.now_ms = now_ms;
        let message = match ServerMessage::parse(text) {
            Ok(message) => message,
            Err(e) => {
                return match type_tag(text) {
                    Some(t) if !KNOWN_TYPES.contains(&t.as_str()) => Ok(Received::Ignored),
                    _ => {
                        let e = BridgeError::Unreadable(e.to_string());
                        self.last_error = Some(e.to_string());
                        Err(e)
                    }
                };
            }
        };
        Ok(match message {
            ServerMessage::Hello(hello) => {
                self.phase = LinkPhase::Connected;
                self.control = Some(hello.control);
                self.params = Some(hello.params.clone());
                self.hello = Some(*hello);
                self.last_error = None;
                Received::Hello
            }
            ServerMessage::State(state) => {
                if let Some(last) = self.last_state_ms {
                    let dt = now_ms - last;
                    self.state_interval_ms = Some(match self.state_interval_ms {
                        Some(avg) => 0.95 * avg + 0.05 * dt,
                        None => dt,
                    });
                }
                self.last_state_ms = Some(now_ms);
                if let Some((force, sent_ms)) = self.force_probe
                    && state.virtual_force_n == force
                {
                    self.force_latency_ms = Some(now_ms - sent_ms);
                    self.force_probe = None;
                }
                if let Some(control) = &mut self.control {
                    control.controller = state.controller;
                }
                self.sensor = Some(state.sensor.clone());
                self.loop_stats = Some(state.loop_stats);
                Received::State(state)
            }
            ServerMessage::Control(info) => {
                self.control = Some(info);
                Received::Control
            }
            ServerMessage::Params { params } => {
                self.params = Some(params);
                Received::Params
            }
            ServerMessage::Error { message, .. } => {
                self.last_error = Some(message.clone());
                Received::Error(message)
            }
            ServerMessage::Pong { id, .. } => {
                if let Some((sent_id, sent_ms)) = self.ping_in_flight
                    && sent_id == id
                {
                    self.rtt_ms = Some(now_ms - sent_ms);
                    self.ping_in_flight = None;
                }
                Received::Pong
            }
            // A variant added after this page was built.
            _ => Received::Ignored,
        })
    }

    /// The socket closed (or failed to open) for `reason`. What was queued is dropped.
    pub fn closed(&mut self, reason: &str) {
        self.phase = LinkPhase::Closed;
        self.close_reason = Some(reason.to_string());
        self.outbox.clear();
    }

    /// Once per animation frame: keeps the virtual force alive while the hand pulls
    /// (`force_n`, zero when released) and pings now and then.
    pub fn frame(&mut self, now_ms: f64, force_n: [f64; 3]) {
        self.now_ms = now_ms;
        if !self.is_connected() {
            return;
        }
        if self.may_command().is_ok() {
            // What the bridge accepts: finite, within its range (a bad value pulls nothing).
            let force_n = if force_n.iter().all(|v| v.is_finite()) {
                force_n.map(|v| v.clamp(-MAX_VIRTUAL_FORCE_N, MAX_VIRTUAL_FORCE_N))
            } else {
                [0.0; 3]
            };
            // Refreshed while this page controls, pulling or not: the bridge's deadman
            // (and a replay's) holds only while the controller keeps it alive.
            let changed = force_n != self.last_force;
            let stale = self
                .last_force_ms
                .is_none_or(|t| now_ms - t >= FORCE_REFRESH_MS);
            if changed || stale {
                self.push(&ClientMessage::VirtualForce { force_n });
                if changed && self.force_probe.is_none() {
                    self.force_probe = Some((force_n, now_ms));
                }
                self.last_force = force_n;
                self.last_force_ms = Some(now_ms);
            }
        }
        let ping_due = self
            .last_ping_ms
            .is_none_or(|t| now_ms - t >= PING_INTERVAL_MS);
        if ping_due {
            let id = self.next_ping_id;
            self.next_ping_id += 1;
            self.push(&ClientMessage::Ping { id });
            self.ping_in_flight = Some((id, now_ms));
            self.last_ping_ms = Some(now_ms);
        }
    }

    /// Whether this page may command the arm now, and why not.
    pub fn may_command(&self) -> Result<(), BridgeError> {
        let (Some(hello), Some(control)) = (&self.hello, &self.control) else {
            return Err(BridgeError::NotConnected);
        };
        if !self.is_connected() {
            return Err(BridgeError::NotConnected);
        }
        if hello.protocol_version != PROTOCOL_VERSION {
            return Err(BridgeError::Version {
                theirs: hello.protocol_version,
                ours: PROTOCOL_VERSION,
            });
        }
        if !control.can_control {
            return Err(BridgeError::NoToken);
        }
        match control.controller {
            Some(id) if !control.you_control => Err(BridgeError::OtherController(id)),
            _ => Ok(()),
        }
    }

    /// Queues a command for the bridge, after checking this page may give it. The e-stop
    /// goes out from any connected page, observers included.
    pub fn command(&mut self, message: &ClientMessage) -> Result<(), BridgeError> {
        if let Err(e) = message.validate() {
            return Err(BridgeError::Invalid(e.to_string()));
        }
        let allowed = match (message, self.may_command()) {
            (_, Ok(())) => Ok(()),
            // Like the stop button on any pendant: every connected page may press it.
            (
                ClientMessage::Estop {},
                Err(BridgeError::OtherController(_) | BridgeError::NoToken),
            ) => Ok(()),
            (ClientMessage::RequestControl {}, Err(BridgeError::OtherController(_))) => Ok(()),
            (_, Err(e)) => Err(e),
        };
        if let Err(e) = allowed {
            self.last_error = Some(e.to_string());
            return Err(e);
        }
        self.push(message);
        Ok(())
    }

    /// Sends the full parameter set (the bridge blends it in or refuses it as a whole).
    pub fn set_params(&mut self, params: Params) -> Result<(), BridgeError> {
        self.command(&ClientMessage::SetParams { params })
    }

    /// A teach command: record, stop, or replay at `speed`, looping or not.
    pub fn teach(
        &mut self,
        action: TeachAction,
        speed: Option<f64>,
        repeat: bool,
    ) -> Result<(), BridgeError> {
        self.command(&ClientMessage::Teach {
            action,
            speed,
            repeat,
        })
    }

    /// Everything queued for the bridge since the last call, oldest first.
    pub fn take_outbox(&mut self) -> Vec<String> {
        std::mem::take(&mut self.outbox)
    }

    fn push(&mut self, message: &ClientMessage) {
        if self.outbox.len() >= MAX_OUTBOX {
            self.outbox.remove(0);
        }
        self.outbox.push(message.to_json());
    }

    /// The link as the page shows it.
    pub fn status(&self) -> LinkStatus {
        let hello = self.hello.as_ref();
        let control = self.control.unwrap_or(ControlInfo {
            you_control: false,
            can_control: false,
            controller: None,
        });
        LinkStatus {
            url: self.url.clone(),
            phase: self.phase,
            server: hello.map(|h| h.server.clone()),
            sensor_spec: hello.map(|h| h.sensor.clone()),
            arm_spec: hello.map(|h| h.arm.clone()),
            client_id: hello.map(|h| h.client_id),
            you_control: control.you_control,
            can_control: control.can_control,
            controller: control.controller,
            rtt_ms: self.rtt_ms,
            force_latency_ms: self.force_latency_ms,
            state_rate_hz: self
                .state_interval_ms
                .filter(|dt| *dt > 0.0)
                .map(|dt| 1000.0 / dt),
            state_age_ms: self.last_state_ms.map(|t| self.now_ms - t),
            sensor_rate_hz: self.sensor.as_ref().map(|s| s.rate_hz),
            sensor_fault: self.sensor.as_ref().and_then(|s| s.fault.clone()),
            loop_stats: self.loop_stats,
            last_error: self.last_error.clone(),
            close_reason: self.close_reason.clone(),
        }
    }
}

#[cfg(test)]
mod tests {
    #[cfg(target_family = "wasm")]
    use wasm_bindgen_test::wasm_bindgen_test as test;

    use super::*;
    use dragteach_core::Robot;
    use dragteach_protocol::{Limits, Mode, SensorStatus, StateFaults, TeachState, TeachStatus};

    fn hello(control: ControlInfo) -> String {
        let robot = Robot::paper_arm();
        let hello = Hello {
            protocol_version: PROTOCOL_VERSION,
            server: "dragteach test".into(),
            client_id: 2,
            robot: robot.description().into(),
            limits: Limits {
                min_rad: robot.min().as_slice()[..4].to_vec(),
                max_rad: robot.max().as_slice()[..4].to_vec(),
                max_velocity_rad_per_s: vec![1.0; 4],
                max_acceleration_rad_per_s2: vec![5.0; 4],
            },
            params: Params::default(),
            period_s: 0.001,
            state_rate_hz: 200.0,
            deadman_s: 0.25,
            sensor: "sim".into(),
            arm: "sim".into(),
            control,
            safety: Some(dragteach_protocol::Safety::default()),
        };
        ServerMessage::Hello(Box::new(hello)).to_json()
    }

    fn state(t_s: f64, virtual_force_n: [f64; 3]) -> String {
        let s = RemoteState {
            t_s,
            tick: (t_s * 1000.0) as u64,
            q_rad: vec![0.0, 0.8, -0.5, -1.2],
            q_command_rad: vec![0.0, 0.8, -0.5, -1.2],
            position_m: [0.4, 0.0, 0.5],
            reference_m: [0.4, 0.0, 0.5],
            velocity_m_per_s: [0.0; 3],
            force_n: [0.0; 3],
            force_raw_n: virtual_force_n,
            virtual_force_n,
            w: 1.5,
            mode: Mode::Guiding,
            faults: StateFaults::default(),
            sensor: SensorStatus {
                rate_hz: 40.0,
                samples: 10,
                errors: 0,
                fault: None,
                force_n: [0.0; 3],
            },
            loop_stats: LoopStats::default(),
            teach: TeachStatus {
                state: TeachState::Idle,
                samples: 0,
                duration_s: 0.0,
            },
            controller: Some(2),
            bound: Vec::new(),
            optimizing: false,
            sliding: false,
        };
        ServerMessage::State(Box::new(s)).to_json()
    }

    const CONTROLLING: ControlInfo = ControlInfo {
        you_control: true,
        can_control: true,
        controller: Some(2),
    };

    fn connected(control: ControlInfo) -> BridgeLink {
        let mut link = BridgeLink::new("ws://127.0.0.1:8080/ws");
        assert_eq!(link.receive(&hello(control), 0.0), Ok(Received::Hello));
        assert!(link.is_connected());
        link
    }

    fn types(outbox: &[String]) -> Vec<String> {
        outbox
            .iter()
            .map(|m| {
                let v: serde_json::Value = serde_json::from_str(m).expect("json");
                v["type"].as_str().expect("typed").to_string()
            })
            .collect()
    }

    #[test]
    fn a_drag_sends_the_force_every_frame_it_changes_and_keeps_the_deadman_alive() {
        let mut link = connected(CONTROLLING);
        link.frame(0.0, [0.0; 3]);
        assert_eq!(
            types(&link.take_outbox()),
            ["virtual_force", "ping"],
            "a zero at rest keeps the deadman (and a replay) alive"
        );
        link.frame(10.0, [0.0; 3]);
        assert!(link.take_outbox().is_empty(), "not every frame");
        link.frame(16.0, [5.0, 0.0, 0.0]);
        link.frame(32.0, [6.0, 0.0, 0.0]);
        let out = link.take_outbox();
        assert_eq!(types(&out), ["virtual_force", "virtual_force"]);
        let parsed = ClientMessage::parse(&out[1]).expect("the bridge reads it");
        assert_eq!(
            parsed,
            ClientMessage::VirtualForce {
                force_n: [6.0, 0.0, 0.0]
            }
        );
        // Unchanged but held: refreshed for the deadman, not every frame.
        link.frame(48.0, [6.0, 0.0, 0.0]);
        assert!(link.take_outbox().is_empty());
        link.frame(32.0 + FORCE_REFRESH_MS, [6.0, 0.0, 0.0]);
        assert_eq!(types(&link.take_outbox()), ["virtual_force"]);
        // A force the bridge would refuse is never sent as it is.
        link.frame(60.0, [f64::NAN, 0.0, 0.0]);
        link.frame(61.0, [5000.0, 0.0, 0.0]);
        let out: Vec<_> = link
            .take_outbox()
            .iter()
            .map(|m| ClientMessage::parse(m))
            .collect();
        assert_eq!(
            out,
            [
                Ok(ClientMessage::VirtualForce { force_n: [0.0; 3] }),
                Ok(ClientMessage::VirtualForce {
                    force_n: [MAX_VIRTUAL_FORCE_N, 0.0, 0.0]
                })
            ]
        );
        // Release: a zero at once, then one each refresh period.
        link.frame(100.0, [0.0; 3]);
        link.frame(120.0, [0.0; 3]);
        let out = link.take_outbox();
        assert_eq!(types(&out), ["virtual_force"]);
        assert!(out[0].contains("[0.0,0.0,0.0]"), "{}", out[0]);
        link.frame(100.0 + FORCE_REFRESH_MS, [0.0; 3]);
        assert_eq!(types(&link.take_outbox()), ["virtual_force"]);
    }

    #[test]
    fn latency_is_measured_from_a_new_force_to_the_state_that_carries_it() {
        let mut link = connected(CONTROLLING);
        link.frame(1000.0, [4.0, 0.0, 0.0]);
        link.receive(&state(1.0, [0.0; 3]), 1003.0).expect("state");
        assert_eq!(link.status().force_latency_ms, None);
        link.receive(&state(1.005, [4.0, 0.0, 0.0]), 1008.0)
            .expect("state");
        assert_eq!(link.status().force_latency_ms, Some(8.0));
        // A ping's round trip.
        let ping = link.take_outbox().into_iter().find(|m| m.contains("ping"));
        let Some(ClientMessage::Ping { id }) = ping.and_then(|m| ClientMessage::parse(&m).ok())
        else {
            panic!("a ping went out");
        };
        let pong = ServerMessage::Pong { id, t_s: 1.0 }.to_json();
        assert_eq!(link.receive(&pong, 1012.5), Ok(Received::Pong));
        assert_eq!(link.status().rtt_ms, Some(12.5));
    }

    #[test]
    fn an_observer_sends_no_commands_and_says_why() {
        let mut link = connected(ControlInfo {
            you_control: false,
            can_control: false,
            controller: Some(1),
        });
        link.frame(0.0, [5.0, 0.0, 0.0]);
        assert_eq!(
            types(&link.take_outbox()),
            ["ping"],
            "no force from an observer"
        );
        assert_eq!(
            link.set_params(Params::default()),
            Err(BridgeError::NoToken)
        );
        assert_eq!(link.command(&ClientMessage::Estop {}), Ok(()));
        assert_eq!(types(&link.take_outbox()), ["estop"], "but it may e-stop");
        assert!(
            link.status()
                .last_error
                .is_some_and(|e| e.contains("token"))
        );
    }

    #[test]
    fn with_the_token_but_another_controller_only_the_estop_and_a_request_go_out() {
        let mut link = connected(ControlInfo {
            you_control: false,
            can_control: true,
            controller: Some(1),
        });
        assert_eq!(
            link.teach(TeachAction::Record, None, false),
            Err(BridgeError::OtherController(1))
        );
        link.command(&ClientMessage::Estop {})
            .expect("e-stop from anyone with the token");
        link.command(&ClientMessage::RequestControl {})
            .expect("may ask");
        assert_eq!(types(&link.take_outbox()), ["estop", "request_control"]);
        // The controller left and this page was handed control.
        let control = ServerMessage::Control(CONTROLLING).to_json();
        assert_eq!(link.receive(&control, 5.0), Ok(Received::Control));
        link.teach(TeachAction::Record, None, false)
            .expect("now it may");
    }

    #[test]
    fn bad_requests_and_unreadable_frames_change_nothing() {
        let mut link = connected(CONTROLLING);
        let bad = Params {
            speed_cap_m_per_s: f64::NAN,
            ..Params::default()
        };
        assert!(matches!(link.set_params(bad), Err(BridgeError::Invalid(_))));
        assert!(matches!(
            link.teach(TeachAction::Replay, Some(9.0), false),
            Err(BridgeError::Invalid(_))
        ));
        assert!(link.take_outbox().is_empty());
        link.receive(&state(1.0, [0.0; 3]), 10.0).expect("state");
        let before = link.status();
        for junk in ["", "{", "[1,2]", r#"{"type":"state","t_s":"soon"}"#] {
            assert!(
                matches!(link.receive(junk, 11.0), Err(BridgeError::Unreadable(_))),
                "{junk:?}"
            );
        }
        let after = link.status();
        assert_eq!(
            (after.sensor_rate_hz, after.loop_stats, after.phase),
            (before.sensor_rate_hz, before.loop_stats, before.phase)
        );
        let newer = r#"{"type":"diagnostics","cpu":0.3}"#;
        assert_eq!(link.receive(newer, 11.5), Ok(Received::Ignored));
        assert!(link.is_connected());
        let changed = Params {
            speed_cap_m_per_s: 0.1,
            ..Params::default()
        };
        let announced = ServerMessage::Params {
            params: changed.clone(),
        }
        .to_json();
        assert_eq!(link.receive(&announced, 11.7), Ok(Received::Params));
        assert_eq!(link.params(), Some(&changed));
        let refused = r#"{"type":"error","code":"rejected_params","message":"no"}"#;
        assert_eq!(
            link.receive(refused, 12.0),
            Ok(Received::Error("no".into()))
        );
        assert_eq!(link.status().last_error.as_deref(), Some("no"));
    }

    #[test]
    fn another_protocol_version_only_observes_and_a_closed_link_sends_nothing() {
        let mut text = hello(CONTROLLING);
        text = text.replace(
            &format!("\"protocol_version\":{PROTOCOL_VERSION}"),
            "\"protocol_version\":99",
        );
        let mut link = BridgeLink::new("ws://x/ws");
        link.receive(&text, 0.0).expect("hello");
        assert!(matches!(
            link.command(&ClientMessage::Reset {}),
            Err(BridgeError::Version { theirs: 99, .. })
        ));
        let mut link = connected(CONTROLLING);
        link.closed("the bridge went away");
        link.frame(0.0, [5.0, 0.0, 0.0]);
        assert!(link.take_outbox().is_empty());
        assert_eq!(
            link.command(&ClientMessage::Reset {}),
            Err(BridgeError::NotConnected)
        );
        let st = link.status();
        assert_eq!(st.phase, LinkPhase::Closed);
        assert_eq!(st.close_reason.as_deref(), Some("the bridge went away"));
    }
}
