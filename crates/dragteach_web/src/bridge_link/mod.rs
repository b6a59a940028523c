//! The page as the operator console of a bridge (`dragteach serve`): the protocol side of
//! the WebSocket link, free of browser code. The page's script owns the socket and hands
//! every text frame to [`BridgeLink::receive`]; what the link has to say goes out through
//! [`BridgeLink::take_outbox`]. The messages are the bridge's own types
//! (`dragteach_protocol`), so both ends agree on every field.
//!
//! The link's state (phase, hello, who controls, the parameters in force) is here;
//! [`permission`] says what this page may send, [`force_stream`] keeps the virtual force
//! alive, [`telemetry`] measures the link and holds the bridge's figures.

pub mod force_stream;
pub mod permission;
pub mod telemetry;
#[cfg(test)]
mod tests;

use dragteach_protocol::{
    BridgeState, ClientMessage, ControlInfo, ErrorCode, Hello, LoopStats,
    MAX_RECORDING_MESSAGE_BYTES, Params, PayloadStatus, Program, ProgramAction, ServerMessage,
    TeachAction, TeachStatus,
};
use dragteach_teach::Recording;
use serde::Serialize;

pub use force_stream::{FORCE_REFRESH_MS, ForceStream};
pub use permission::BridgeError;
pub use telemetry::{PING_INTERVAL_MS, Telemetry};

/// Messages queued while the socket cannot take them are dropped beyond this many (the
/// newest virtual force supersedes the older ones anyway).
pub const MAX_OUTBOX: usize = 64;

/// Where the link is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[cfg_attr(target_family = "wasm", derive(tsify::Tsify))]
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
    State(Box<BridgeState>),
    /// Who controls changed.
    Control,
    /// The bridge refused one of this page's messages.
    Error(String),
    /// The bridge's check refused the program uploaded (`rejected_program`): every issue,
    /// by waypoint (empty from a bridge that sends them only in words, which list them
    /// too); the run asked with it is not sent.
    ProgramRefused {
        /// The refusal in words.
        message: String,
        /// The issues.
        issues: Vec<dragteach_protocol::ProgramIssue>,
    },
    /// The bridge's parameters changed (see [`BridgeLink::params`]).
    Params,
    /// The bridge's recording, asked for with `get_recording`.
    Recording(Box<Recording>),
    /// A ping came back.
    Pong,
    /// A message type this page does not know (a newer bridge's): ignored.
    Ignored,
}

/// What a received frame was, as the page's script is told (by its snake-case name:
/// `"hello"`, `"state"`, `"control"`, `"error"`, `"params"`, `"recording"`, `"pong"` or
/// `"ignored"`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[cfg_attr(target_family = "wasm", derive(tsify::Tsify))]
#[serde(rename_all = "snake_case")]
pub enum ReceivedKind {
    /// See [`Received::Hello`].
    Hello,
    /// See [`Received::State`].
    State,
    /// See [`Received::Control`].
    Control,
    /// See [`Received::Error`].
    Error,
    /// See [`Received::Params`].
    Params,
    /// See [`Received::Recording`].
    Recording,
    /// See [`Received::Pong`].
    Pong,
    /// See [`Received::Ignored`].
    Ignored,
}

impl Received {
    /// What the frame was, as the page's script is told.
    pub fn kind(&self) -> ReceivedKind {
        match self {
            Received::Hello => ReceivedKind::Hello,
            Received::State(_) => ReceivedKind::State,
            Received::Control => ReceivedKind::Control,
            Received::Error(_) | Received::ProgramRefused { .. } => ReceivedKind::Error,
            Received::Params => ReceivedKind::Params,
            Received::Recording(_) => ReceivedKind::Recording,
            Received::Pong => ReceivedKind::Pong,
            Received::Ignored => ReceivedKind::Ignored,
        }
    }
}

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
#[cfg_attr(target_family = "wasm", derive(tsify::Tsify))]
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
    /// The sensor's axes: 3 (force) or 6 (force and torque).
    pub sensor_axes: Option<usize>,
    /// The payload taken off the sensor's samples and the latest calibration.
    pub payload: Option<PayloadStatus>,
    /// The bridge's control-loop figures.
    pub loop_stats: Option<LoopStats>,
    /// The bridge's recorder: what it does, and its recording's samples and length.
    pub teach: Option<TeachStatus>,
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
    control: Option<ControlInfo>,
    params: Option<Params>,
    outbox: Vec<String>,
    last_error: Option<String>,
    close_reason: Option<String>,
    force: ForceStream,
    telemetry: Telemetry,
    now_ms: f64,
    pending_run: Option<PendingRun>,
    upload_pings: u64,
}

/// A run asked with an upload, sent once the bridge has taken the program: the ping sent
/// just after the upload comes back after the bridge handled it (one connection's messages
/// are handled in order), and a refusal would have come before it.
#[derive(Debug, Clone, Copy, PartialEq)]
struct PendingRun {
    ping_id: u64,
    speed_override: f64,
}

/// The ids of the pings that follow uploads start here, apart from the telemetry's.
const UPLOAD_PING_IDS: u64 = 1 << 48;

impl BridgeLink {
    /// A link to `url` whose socket is being opened.
    pub fn new(url: &str) -> Self {
        Self {
            url: url.to_string(),
            phase: LinkPhase::Connecting,
            hello: None,
            control: None,
            params: None,
            outbox: Vec::new(),
            last_error: None,
            close_reason: None,
            force: ForceStream::default(),
            telemetry: Telemetry::default(),
            now_ms: 0.0,
            pending_run: None,
            upload_pings: 0,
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
                    // A type this version does not know is a newer bridge's: ignored.
                    Some(t) if !dragteach_protocol::SERVER_TYPES.contains(&t.as_str()) => {
                        Ok(Received::Ignored)
                    }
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
                self.telemetry.state(&state, now_ms);
                self.force.seen(state.virtual_force_n, now_ms);
                if let Some(control) = &mut self.control {
                    control.controller = state.controller;
                }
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
            ServerMessage::Error {
                message,
                code,
                request,
                issues,
            } => {
                self.last_error = Some(message.clone());
                if request.as_deref() == Some("upload_program") {
                    // Whatever the bridge refused, the run asked with it is not sent.
                    self.pending_run = None;
                    if code == ErrorCode::RejectedProgram {
                        return Ok(Received::ProgramRefused {
                            message,
                            issues: issues.unwrap_or_default(),
                        });
                    }
                }
                Received::Error(message)
            }
            ServerMessage::Recording { recording } => Received::Recording(Box::new(recording)),
            ServerMessage::Pong { id, .. } => {
                self.telemetry.pong(id, now_ms);
                if let Some(run) = self.pending_run
                    && run.ping_id == id
                {
                    self.pending_run = None;
                    // A refusal here (control lost meanwhile) is kept as the last error.
                    let _ = self.command(&ClientMessage::Program {
                        action: ProgramAction::Run,
                        speed_override: Some(run.speed_override),
                    });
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
        self.pending_run = None;
    }

    /// Once per animation frame: keeps the virtual force alive while this page controls
    /// (`force_n`, zero when released), pulling or not, and pings now and then.
    pub fn frame(&mut self, now_ms: f64, force_n: [f64; 3]) {
        self.frame_with_torque(now_ms, force_n, [0.0; 3]);
    }

    /// [`BridgeLink::frame`] with the rotation ring's torque (`torque_n_m`, zero when not
    /// held) sent with the force.
    pub fn frame_with_torque(&mut self, now_ms: f64, force_n: [f64; 3], torque_n_m: [f64; 3]) {
        self.now_ms = now_ms;
        if !self.is_connected() {
            return;
        }
        if self.may_command().is_ok()
            && let Some((force_n, torque_n_m)) = self.force.due(now_ms, force_n, torque_n_m)
        {
            self.push(&ClientMessage::VirtualForce {
                force_n,
                torque_n_m,
            });
        }
        if let Some(id) = self.telemetry.ping_due(now_ms) {
            self.push(&ClientMessage::Ping { id });
        }
    }

    /// Whether this page may command the arm now, and why not.
    pub fn may_command(&self) -> Result<(), BridgeError> {
        permission::may_command(
            self.is_connected(),
            self.hello.as_ref(),
            self.control.as_ref(),
        )
    }

    /// Queues a command for the bridge, after checking this page may give it. The e-stop
    /// goes out from any connected page, observers included.
    pub fn command(&mut self, message: &ClientMessage) -> Result<(), BridgeError> {
        if let Err(e) = message.validate() {
            return Err(BridgeError::Invalid(e.to_string()));
        }
        if let Err(e) = permission::may_send(message, self.may_command()) {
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

    /// Asks the bridge for its recording (it comes back as [`Received::Recording`]).
    pub fn get_recording(&mut self) -> Result<(), BridgeError> {
        self.command(&ClientMessage::GetRecording {})
    }

    /// Uploads `recording` for the bridge's replay to play. One larger than the bridge takes
    /// is refused here, with the sizes.
    pub fn upload_recording(&mut self, recording: &Recording) -> Result<(), BridgeError> {
        let message = ClientMessage::UploadRecording {
            recording: recording.clone(),
        };
        let len = message.to_json().len();
        if len > MAX_RECORDING_MESSAGE_BYTES {
            return Err(BridgeError::Invalid(format!(
                "the recording is {:.1} MB as JSON, more than the {} MB the bridge takes: trim it first",
                len as f64 / 1e6,
                MAX_RECORDING_MESSAGE_BYTES / 1_000_000
            )));
        }
        self.command(&message)
    }

    /// Uploads `program` and, once the bridge has taken it, runs it at `speed_override`
    /// (0.1 to 1). A program the bridge refuses is never run: its refusal comes back as
    /// [`Received::ProgramRefused`], and the program the bridge held before stays.
    pub fn upload_and_run(
        &mut self,
        program: Program,
        speed_override: f64,
    ) -> Result<(), BridgeError> {
        // The run's message is checked now, so a bad override refuses the whole.
        let run = ClientMessage::Program {
            action: ProgramAction::Run,
            speed_override: Some(speed_override),
        };
        if let Err(e) = run.validate() {
            return Err(BridgeError::Invalid(e.to_string()));
        }
        self.command(&ClientMessage::UploadProgram { program })?;
        self.upload_pings += 1;
        let ping_id = UPLOAD_PING_IDS + self.upload_pings;
        self.push(&ClientMessage::Ping { id: ping_id });
        self.pending_run = Some(PendingRun {
            ping_id,
            speed_override,
        });
        Ok(())
    }

    /// A command to the bridge's program run: pause, resume, step, stop or a new speed
    /// override (`set_override`). A stop also drops a run still waiting on its upload.
    pub fn program(
        &mut self,
        action: ProgramAction,
        speed_override: Option<f64>,
    ) -> Result<(), BridgeError> {
        if action == ProgramAction::Stop {
            self.pending_run = None;
        }
        self.command(&ClientMessage::Program {
            action,
            speed_override,
        })
    }

    /// True while a run waits on the bridge taking its upload.
    pub fn run_pending(&self) -> bool {
        self.pending_run.is_some()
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
        let sensor = self.telemetry.sensor();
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
            rtt_ms: self.telemetry.rtt_ms(),
            force_latency_ms: self.force.latency_ms(),
            state_rate_hz: self.telemetry.state_rate_hz(),
            state_age_ms: self.telemetry.state_age_ms(self.now_ms),
            sensor_rate_hz: sensor.map(|s| s.rate_hz),
            sensor_fault: sensor.and_then(|s| s.fault.clone()),
            sensor_axes: sensor.map(|s| s.axes),
            payload: self.telemetry.payload().cloned(),
            loop_stats: self.telemetry.loop_stats(),
            teach: self.telemetry.teach(),
            last_error: self.last_error.clone(),
            close_reason: self.close_reason.clone(),
        }
    }
}
