//! One WebSocket connection: `hello`, then `state` at the state rate, `control` on every
//! change of controller, and an answer to each refused message.

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::sync::mpsc::TrySendError;

use axum::extract::ws::{Message, WebSocket};
use dragteach_protocol::{
    BridgeState, ClientId, ClientMessage, ControlInfo, ErrorCode, Hello, PROTOCOL_VERSION,
    ProtocolError, SensorStatus, ServerMessage,
};

use super::App;
use super::control_loop::{LoopCommand, Snapshot};
use crate::record::AuditKind;
use dragteach_drivers::sensor::SensorCommand;

fn error(code: ErrorCode, message: impl Into<String>, request: &str) -> ServerMessage {
    ServerMessage::Error {
        message: message.into(),
        code,
        request: Some(request.to_string()),
        issues: None,
    }
}

fn control_info(app: &App, id: ClientId, authorized: bool) -> ControlInfo {
    let controller = *app.controller_id.borrow();
    ControlInfo {
        you_control: controller == Some(id),
        can_control: authorized,
        controller,
    }
}

/// Takes control when nobody has it; true when `id` controls afterwards.
fn take_control(app: &App, id: ClientId) -> bool {
    let taken = app.controller_id.send_if_modified(|c| {
        if c.is_none() {
            *c = Some(id);
            true
        } else {
            false
        }
    });
    if taken {
        app.audit(AuditKind::Control, Some(id), "take", None, None);
    }
    *app.controller_id.borrow() == Some(id)
}

/// Gives control up if `id` has it; true when it had.
fn release_control(app: &App, id: ClientId) -> bool {
    let released = app.controller_id.send_if_modified(|c| {
        if *c == Some(id) {
            *c = None;
            true
        } else {
            false
        }
    });
    if released {
        app.audit(AuditKind::Control, Some(id), "release", None, None);
    }
    released
}

/// Carries out one parsed message and enters it in the audit trail: who sent it, what, and
/// whether it was carried out or why not. Pings are no commands and are left out.
fn handle_audited(
    app: &Arc<App>,
    id: ClientId,
    authorized: bool,
    message: ClientMessage,
) -> Option<ServerMessage> {
    if matches!(message, ClientMessage::Ping { .. }) || app.audit.is_none() {
        return handle(app, id, authorized, message);
    }
    let what = message.type_name();
    let detail = match &message {
        // The samples would fill the trail; what was uploaded is named by its summary.
        ClientMessage::UploadRecording { recording } => Some(serde_json::json!({
            "name": recording.name,
            "samples": recording.samples.len(),
            "duration_s": recording.duration_s(),
        })),
        // An answer, no command: the trail notes the request only.
        ClientMessage::GetRecording {} => None,
        _ => serde_json::to_value(&message).ok(),
    };
    let reply = handle(app, id, authorized, message);
    let outcome = match &reply {
        Some(ServerMessage::Error { message, .. }) => Err(message.clone()),
        _ => Ok(()),
    };
    app.audit(AuditKind::Command, Some(id), what, Some(outcome), detail);
    reply
}

/// Enters a message that did not parse in the audit trail, with the start of its text.
fn audit_unparsed(app: &App, id: ClientId, text: &str, why: &ProtocolError) {
    if app.audit.is_some() {
        let start: String = text.chars().take(200).collect();
        app.audit(
            AuditKind::Command,
            Some(id),
            "unparsed",
            Some(Err(why.to_string())),
            Some(serde_json::Value::String(start)),
        );
    }
}

pub(crate) fn state_message(app: &App, s: &Snapshot) -> ServerMessage {
    ServerMessage::State(Box::new(BridgeState {
        t_s: s.t_s,
        tick: s.tick,
        q_rad: s.q_rad[..s.dof].to_vec(),
        q_command_rad: s.q_command_rad[..s.dof].to_vec(),
        position_m: s.position_m,
        reference_m: s.reference_m,
        velocity_m_per_s: s.velocity_m_per_s,
        force_n: s.force_n,
        force_raw_n: s.force_raw_n,
        virtual_force_n: s.virtual_force_n,
        torque_n_m: s.pose_task.then_some(s.torque_raw_n_m),
        angular_velocity_rad_per_s: s.pose_task.then_some(s.angular_velocity_rad_per_s),
        w: s.w,
        mode: s.mode,
        faults: s.faults,
        sensor: SensorStatus {
            rate_hz: s.sensor_rate_hz,
            samples: s.sensor_samples,
            errors: s.sensor_errors,
            fault: s.sensor_fault.map(|f| f.name().to_string()),
            force_n: s.sensor_force_n,
            torque_nm: (app.payloads.axes() == 6).then_some(s.sensor_torque_nm),
            axes: app.payloads.axes(),
        },
        loop_stats: s.loop_stats,
        teach: app.recordings.status(),
        controller: *app.controller_id.borrow(),
        bound: dragteach_protocol::bound_names(&s.bound),
        optimizing: s.optimizing,
        sliding: s.sliding,
        program: app.programs.status(s.program),
        payload: app.payloads.status(),
    }))
}

fn send_to_loop(app: &App, command: LoopCommand, request: &str) -> Option<ServerMessage> {
    match app.commands.try_send(command) {
        Ok(()) => None,
        Err(TrySendError::Full(_)) => Some(error(
            ErrorCode::Unavailable,
            "the control loop's command queue is full; try again",
            request,
        )),
        Err(TrySendError::Disconnected(_)) => Some(error(
            ErrorCode::Unavailable,
            "the control loop has stopped",
            request,
        )),
    }
}

/// A client's parameter set: checked on a copy of the loop's controller (the period is the
/// loop's), then sent to the loop and announced to every connection.
fn set_params(
    app: &App,
    params: dragteach_core::AdmittanceParams,
    request: &str,
) -> Option<ServerMessage> {
    if params.period_s != app.period_s {
        return Some(error(
            ErrorCode::RejectedParams,
            format!(
                "period_s is fixed by the bridge's loop at {} s",
                app.period_s
            ),
            request,
        ));
    }
    let Ok(mut validator) = app.validator.lock() else {
        return Some(error(ErrorCode::Unavailable, "validator poisoned", request));
    };
    // Check on a copy; the validator takes the set only once the loop has it.
    if let Err(e) = validator.clone().set_params(params.clone()) {
        return Some(error(ErrorCode::RejectedParams, e.to_string(), request));
    }
    if let Some(refused) = send_to_loop(app, LoopCommand::SetParams(params.clone()), request) {
        return Some(refused);
    }
    let _ = validator.set_params(params.clone());
    if app.audit.is_some() {
        let detail = serde_json::to_value(dragteach_protocol::Params::from(params.clone())).ok();
        app.audit(AuditKind::Params, None, "set_params", None, detail);
    }
    app.params.send_replace(params);
    None
}

/// Carries out one parsed message; the answer to send, if any.
fn handle(
    app: &Arc<App>,
    id: ClientId,
    authorized: bool,
    message: ClientMessage,
) -> Option<ServerMessage> {
    let request = message.type_name();
    if let ClientMessage::Ping { id: ping } = message {
        return Some(ServerMessage::Pong {
            id: ping,
            t_s: app.now_s(),
        });
    }
    // Like the stop button on any pendant: every connection may press it, and it is never
    // refused (it does not go through the command queue; the loop reads the counter every
    // tick).
    if let ClientMessage::Estop {} = message {
        app.estop.fetch_add(1, Ordering::AcqRel);
        return None;
    }
    // Reading the recording commands nothing: observers may download it too.
    if let ClientMessage::GetRecording {} = message {
        return Some(match app.recordings.current() {
            Ok(recording) => ServerMessage::Recording { recording },
            Err(why) => error(ErrorCode::Unavailable, why.to_string(), request),
        });
    }
    if !authorized {
        return Some(error(
            ErrorCode::Unauthorized,
            "this connection has no valid token and may only observe",
            request,
        ));
    }
    let controller = *app.controller_id.borrow();
    match &message {
        ClientMessage::RequestControl {} => {
            return if take_control(app, id) {
                None
            } else {
                Some(error(
                    ErrorCode::NotController,
                    format!(
                        "client {} controls the arm",
                        controller.map_or("?".to_string(), |c| c.to_string())
                    ),
                    request,
                ))
            };
        }
        ClientMessage::ReleaseControl {} => {
            if release_control(app, id) {
                let _ = send_to_loop(app, LoopCommand::ClearVirtual, request);
            }
            return None;
        }
        _ => {}
    }
    if controller != Some(id) {
        return Some(error(
            ErrorCode::NotController,
            match controller {
                Some(c) => format!("client {c} controls the arm; this one observes"),
                None => "nobody controls the arm; send request_control first".to_string(),
            },
            request,
        ));
    }
    match message {
        ClientMessage::VirtualForce {
            force_n,
            torque_n_m,
        } => send_to_loop(
            app,
            LoopCommand::VirtualForce {
                force_n,
                torque_n_m: torque_n_m.unwrap_or([0.0; 3]),
                t_s: app.now_s(),
            },
            request,
        ),
        ClientMessage::SetParams { params } => set_params(app, params.into(), request),
        ClientMessage::Reset {} => {
            app.recordings.stop(app);
            // Clears the e-stops pressed until now, not one pressed while this is queued.
            let presses = app.estop.load(Ordering::Acquire);
            send_to_loop(app, LoopCommand::Reset { presses }, request)
        }
        ClientMessage::Tare {} => match app.sensor_commands.try_send(SensorCommand::Tare) {
            Ok(()) => None,
            Err(_) => Some(error(
                ErrorCode::Unavailable,
                "the sensor is busy or stopped",
                request,
            )),
        },
        ClientMessage::Teach {
            action,
            speed,
            repeat,
        } => app
            .recordings
            .command(app, action, speed.unwrap_or(1.0), repeat)
            .err()
            .map(|why| error(ErrorCode::Invalid, why.to_string(), request)),
        ClientMessage::UploadRecording { recording } => app
            .recordings
            .upload(app, recording)
            .err()
            .map(|why| error(ErrorCode::Invalid, why.to_string(), request)),
        ClientMessage::UploadProgram { program } => app
            .programs
            .upload(app, program)
            .err()
            .map(|why| program_error(&why, request)),
        ClientMessage::Program {
            action,
            speed_override,
        } => app
            .programs
            .command(app, action, speed_override)
            .err()
            .map(|why| program_error(&why, request)),
        ClientMessage::CalibratePayload {} => app
            .payloads
            .calibrate(app)
            .err()
            .map(|why| payload_error(&why, request)),
        ClientMessage::SetPayload { payload } => app
            .payloads
            .set(app, payload.map(Into::into))
            .err()
            .map(|why| payload_error(&why, request)),
        _ => None,
    }
}

fn payload_error(why: &super::payload::PayloadError, request: &str) -> ServerMessage {
    use super::payload::PayloadError as E;
    let code = match why {
        E::Running | E::Busy => ErrorCode::Unavailable,
        _ => ErrorCode::Invalid,
    };
    error(code, why.to_string(), request)
}

fn program_error(why: &super::programs::ProgramError, request: &str) -> ServerMessage {
    use super::programs::ProgramError as E;
    let code = match why {
        E::Version { .. } | E::Refused(_) => ErrorCode::RejectedProgram,
        E::NoState | E::Busy => ErrorCode::Unavailable,
        _ => ErrorCode::Invalid,
    };
    let mut message = error(code, why.to_string(), request);
    if let (E::Refused(report), ServerMessage::Error { issues, .. }) = (why, &mut message) {
        *issues = Some(report.issues.iter().map(Into::into).collect());
    }
    message
}

async fn send(socket: &mut WebSocket, message: &ServerMessage) -> bool {
    socket
        .send(Message::Text(message.to_json().into()))
        .await
        .is_ok()
}

/// Serves one connection until it closes.
pub(crate) async fn run(app: Arc<App>, mut socket: WebSocket, id: ClientId, authorized: bool) {
    let mut control_rx = app.controller_id.subscribe();
    let mut params_rx = app.params.subscribe();
    let mut state_rx = app.state.clone();
    app.audit(
        AuditKind::Control,
        Some(id),
        "connect",
        None,
        Some(serde_json::json!({ "token": authorized })),
    );
    if authorized {
        take_control(&app, id);
    }
    control_rx.borrow_and_update();
    let (params, safety) = match app.validator.lock() {
        Ok(v) => (v.params().clone(), v.safety().clone()),
        Err(_) => return,
    };
    let hello = ServerMessage::Hello(Box::new(Hello {
        protocol_version: PROTOCOL_VERSION,
        server: format!("dragteach {}", env!("CARGO_PKG_VERSION")),
        client_id: id,
        robot: app.robot.description().into(),
        robot_urdf: Some(app.robot.to_urdf()),
        limits: app.limits.clone(),
        params: params.into(),
        period_s: app.period_s,
        state_rate_hz: app.state_rate_hz,
        deadman_s: app.deadman_s,
        sensor: app.sensor_name.clone(),
        arm: app.arm_name.clone(),
        control: control_info(&app, id, authorized),
        safety: Some((&safety).into()),
    }));
    if send(&mut socket, &hello).await {
        loop {
            tokio::select! {
                incoming = socket.recv() => {
                    let reply = match incoming {
                        None | Some(Err(_)) | Some(Ok(Message::Close(_))) => break,
                        Some(Ok(Message::Text(text))) => match ClientMessage::parse(text.as_str()) {
                            Ok(m) => handle_audited(&app, id, authorized, m),
                            Err(e) => {
                                audit_unparsed(&app, id, text.as_str(), &e);
                                Some(ServerMessage::from_error(&e))
                            }
                        },
                        Some(Ok(Message::Binary(_))) => {
                            audit_unparsed(&app, id, "", &ProtocolError::Binary);
                            Some(ServerMessage::from_error(&ProtocolError::Binary))
                        }
                        Some(Ok(_)) => None, // ping and pong frames
                    };
                    if let Some(reply) = reply
                        && !send(&mut socket, &reply).await
                    {
                        break;
                    }
                }
                changed = state_rx.changed() => {
                    if changed.is_err() {
                        break;
                    }
                    let snap = *state_rx.borrow_and_update();
                    if let Some(s) = snap
                        && !send(&mut socket, &state_message(&app, &s)).await
                    {
                        break;
                    }
                }
                changed = params_rx.changed() => {
                    if changed.is_err() {
                        break;
                    }
                    let params = params_rx.borrow_and_update().clone().into();
                    if !send(&mut socket, &ServerMessage::Params { params }).await {
                        break;
                    }
                }
                changed = control_rx.changed() => {
                    if changed.is_err() {
                        break;
                    }
                    control_rx.borrow_and_update();
                    let info = ServerMessage::Control(control_info(&app, id, authorized));
                    if !send(&mut socket, &info).await {
                        break;
                    }
                }
            }
        }
    }
    if release_control(&app, id) {
        // The controller is gone mid-drag or not: its virtual force goes with it.
        let _ = app.commands.try_send(LoopCommand::ClearVirtual);
        app.recordings.stop(&app);
    }
    app.audit(AuditKind::Control, Some(id), "disconnect", None, None);
    eprintln!("dragteach: client {id} disconnected");
}
