//! The gravity and payload compensation on the bridge: the payload the loop takes off a
//! tool-frame sensor's samples (the robot's stored one at start, `set_payload`, or a fit),
//! and the guided calibration (`calibrate_payload`).
//!
//! The calibration runs as a task beside the connections: it sends the loop each pose of
//! [`payload::calibration_poses`] (the loop moves there within the envelope and holds it),
//! waits for the arm to settle, averages the sensor over the state messages, takes the arm
//! back to the first pose (where it was, within the limits), and at the end fits the payload ([`payload::fit`], which allocates: never in the loop) and sends it to the
//! loop. The loop's move stops on a push, a fault or the e-stop as any move does; the task
//! then ends the calibration as failed and lets go of the arm.

use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use dragteach_core::payload::{self, Payload, StillPose};
use dragteach_core::{JointVector, Vec3};
use dragteach_drivers::sensor::ForceFrame;
use dragteach_protocol::{CalibrationPhase, Mode, PayloadCalibration, PayloadStatus};

use super::App;
use super::control_loop::{LoopCommand, Snapshot};
use crate::record::AuditKind;

/// Poses a guided calibration takes.
pub const CALIBRATION_POSES: usize = 6;

/// How long the arm must have been still at a pose before the sensor is averaged.
const SETTLE: Duration = Duration::from_millis(500);

/// How long the sensor is averaged at each pose.
const MEASURE: Duration = Duration::from_millis(1000);

/// The most a move to a pose may take.
const MOVE_TIMEOUT: Duration = Duration::from_secs(30);

/// Why a payload command was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PayloadError {
    /// A calibration is running.
    #[error("a payload calibration is already running")]
    Running,
    /// The sensor's samples are not in the tool frame: its weight does not turn with the
    /// tool, and the tare takes it off.
    #[error(
        "payload compensation needs a sensor on the tool (frame=tool); this one reads in the \
         base frame, where a tare takes the tool's weight off"
    )]
    BaseFrame,
    /// The payload is not one a tool can be.
    #[error(transparent)]
    Invalid(#[from] payload::PayloadError),
    /// The loop did not take the command.
    #[error("the control loop did not take the command; try again")]
    Busy,
}

/// The payload in force and the latest calibration.
#[derive(Debug)]
pub(crate) struct Payloads {
    status: Mutex<PayloadStatus>,
    frame: ForceFrame,
    /// 3 or 6: whether the calibration fits a centre of gravity.
    axes: usize,
}

impl Payloads {
    /// The robot's stored payload in force (on a tool-frame sensor).
    pub fn new(stored: Option<Payload>, frame: ForceFrame, axes: usize) -> Self {
        let active = match frame {
            ForceFrame::Tool => stored.map(Into::into),
            ForceFrame::Base => None,
        };
        Self {
            status: Mutex::new(PayloadStatus {
                active,
                calibration: None,
            }),
            frame,
            axes,
        }
    }

    /// 3 or 6.
    pub fn axes(&self) -> usize {
        self.axes
    }

    fn lock(&self) -> MutexGuard<'_, PayloadStatus> {
        self.status.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// For `state.payload`: `None` while there is no payload and no calibration.
    pub fn status(&self) -> Option<PayloadStatus> {
        let s = self.lock();
        (s.active.is_some() || s.calibration.is_some()).then(|| s.clone())
    }

    /// `set_payload`.
    pub fn set(&self, app: &App, payload: Option<Payload>) -> Result<(), PayloadError> {
        if running(&self.lock()) {
            return Err(PayloadError::Running);
        }
        if self.frame == ForceFrame::Base && payload.is_some() {
            return Err(PayloadError::BaseFrame);
        }
        if let Some(p) = &payload {
            p.validate()?;
        }
        app.commands
            .try_send(LoopCommand::SetPayload {
                payload,
                fitted: false,
            })
            .map_err(|_| PayloadError::Busy)?;
        self.lock().active = payload.map(Into::into);
        Ok(())
    }

    /// `calibrate_payload`: starts the guided calibration from where the arm is.
    pub fn calibrate(&self, app: &Arc<App>) -> Result<(), PayloadError> {
        if self.frame == ForceFrame::Base {
            return Err(PayloadError::BaseFrame);
        }
        let start = {
            let mut s = self.lock();
            if running(&s) {
                return Err(PayloadError::Running);
            }
            let Some(snap) = *app.state.borrow() else {
                return Err(PayloadError::Busy);
            };
            let mut q = JointVector::zeros();
            q.as_mut_slice()[..snap.dof].copy_from_slice(&snap.q_command_rad[..snap.dof]);
            s.calibration = Some(PayloadCalibration {
                phase: CalibrationPhase::Moving,
                pose: 1,
                poses: CALIBRATION_POSES,
                force_rms_n: None,
                torque_rms_nm: None,
                error: None,
            });
            q
        };
        let poses = payload::calibration_poses(&app.robot, &start, CALIBRATION_POSES);
        let app = app.clone();
        tokio::spawn(async move {
            let outcome = run(&app, &poses).await;
            // Let go of the arm whatever happened.
            let _ = app.commands.try_send(LoopCommand::HoldAt(None));
            let (outcome_text, detail) = match &outcome {
                Ok(fit) => (Ok(()), serde_json::to_value(fit).ok()),
                Err(why) => (Err(why.clone()), None),
            };
            app.audit(
                AuditKind::Params,
                None,
                "payload_calibration",
                Some(outcome_text),
                detail,
            );
            let me = &app.payloads;
            let mut s = me.lock();
            let Some(c) = s.calibration.as_mut() else {
                return;
            };
            match outcome {
                Ok(fit) => {
                    c.phase = CalibrationPhase::Done;
                    c.force_rms_n = Some(fit.force_rms_n);
                    c.torque_rms_nm = fit.torque_rms_nm;
                    s.active = Some(fit.payload.into());
                    println!(
                        "dragteach serve: payload calibrated: {:.3} kg, centre of gravity \
                         {:?} m, residual {:.3} N",
                        fit.payload.mass_kg, fit.payload.com_m, fit.force_rms_n
                    );
                }
                Err(why) => {
                    c.phase = CalibrationPhase::Failed;
                    eprintln!("dragteach: payload calibration failed: {why}");
                    c.error = Some(why);
                }
            }
        });
        Ok(())
    }

    fn progress(&self, phase: CalibrationPhase, pose: usize, poses: usize) {
        if let Some(c) = self.lock().calibration.as_mut() {
            c.phase = phase;
            c.pose = pose;
            c.poses = poses;
        }
    }
}

/// A calibration moves or measures.
fn running(status: &PayloadStatus) -> bool {
    status.calibration.as_ref().is_some_and(|c| {
        matches!(
            c.phase,
            CalibrationPhase::Moving | CalibrationPhase::Measuring
        )
    })
}

/// The next state from the loop.
async fn next_state(
    rx: &mut tokio::sync::watch::Receiver<Option<Snapshot>>,
) -> Result<Snapshot, String> {
    rx.changed()
        .await
        .map_err(|_| "the control loop has stopped".to_string())?;
    let snap = *rx.borrow_and_update();
    snap.ok_or_else(|| "no state from the control loop".to_string())
}

/// States in a row out of `moving`, once the move began, that end a calibration: the move
/// was stopped (a push, a fault, the e-stop), not handed over to the hold.
const OUT_OF_MOVING: u32 = 5;

/// Where a calibration task stands with the arm: the states it reads, and who asked.
struct Watch<'a> {
    app: &'a App,
    rx: tokio::sync::watch::Receiver<Option<Snapshot>>,
    /// The arm moves by itself only while the client that asked for it controls it.
    owner: Option<dragteach_protocol::ClientId>,
}

impl Watch<'_> {
    /// The next state, while the client that asked still controls.
    async fn next(&mut self) -> Result<Snapshot, String> {
        let snap = next_state(&mut self.rx).await?;
        if *self.app.controller_id.borrow() != self.owner {
            return Err("the controlling client left or gave up control".to_string());
        }
        if snap.hold_deadman {
            return Err(
                "the client's keep-alive stopped (deadman): the arm was let go".to_string(),
            );
        }
        Ok(snap)
    }

    /// Sends the loop to `q` (`what` names it) and waits until the command is there, the arm
    /// within 1 mrad of it, still for [`SETTLE`].
    async fn reach(&mut self, q: &JointVector, what: &str) -> Result<(), String> {
        let dof = self.app.robot.dof();
        self.app
            .commands
            .try_send(LoopCommand::HoldAt(Some(*q)))
            .map_err(|_| "the control loop did not take the move".to_string())?;
        let deadline = tokio::time::Instant::now() + MOVE_TIMEOUT;
        let mut still_since: Option<f64> = None;
        let (mut began, mut out_of_moving) = (false, 0u32);
        loop {
            let snap = tokio::time::timeout_at(deadline, self.next())
                .await
                .map_err(|_| format!("{what} was not reached in time"))??;
            if snap.mode == Mode::Moving {
                began = true;
                out_of_moving = 0;
            } else if began {
                out_of_moving += 1;
            }
            if matches!(snap.mode, Mode::EStopped | Mode::Holding | Mode::Disabled)
                || out_of_moving >= OUT_OF_MOVING
            {
                let why = if snap.faults.pushed {
                    "a push stopped it".to_string()
                } else if snap.mode == Mode::Guiding {
                    // The loop lets go of a move that ended short of its pose.
                    "the envelope held the arm short of it (a zone or a limit in the way)"
                        .to_string()
                } else {
                    format!("the arm went to {:?}", snap.mode)
                };
                return Err(format!("the move to {what} ended: {why}"));
            }
            let at = snap.mode == Mode::Moving
                && (0..dof).all(|j| {
                    (snap.q_command_rad[j] - q[j]).abs() < 1e-6
                        && (snap.q_rad[j] - q[j]).abs() < 1e-3
                });
            if !at {
                still_since = None;
                continue;
            }
            let since = *still_since.get_or_insert(snap.t_s);
            if snap.t_s - since >= SETTLE.as_secs_f64() {
                return Ok(());
            }
        }
    }
}

/// Moves through the poses, measures at each, goes back to the first (where the arm was,
/// within the limits) and fits.
async fn run(app: &App, poses: &[JointVector]) -> Result<payload::PayloadFit, String> {
    let dof = app.robot.dof();
    let mut watch = Watch {
        app,
        rx: app.state.clone(),
        owner: *app.controller_id.borrow(),
    };
    let mut stills = Vec::with_capacity(poses.len());
    for (i, q) in poses.iter().enumerate() {
        app.payloads
            .progress(CalibrationPhase::Moving, i + 1, poses.len());
        watch.reach(q, &format!("pose {}", i + 1)).await?;
        app.payloads
            .progress(CalibrationPhase::Measuring, i + 1, poses.len());
        let (mut f, mut t, mut n) = (Vec3::zeros(), Vec3::zeros(), 0u32);
        let mut q_sum = JointVector::zeros();
        let mut from = None;
        loop {
            let snap = watch.next().await?;
            if snap.mode != Mode::Moving || snap.sensor_fault.is_some() {
                return Err(format!(
                    "the arm or the sensor stopped while measuring pose {} ({:?}{})",
                    i + 1,
                    snap.mode,
                    snap.sensor_fault
                        .map_or(String::new(), |f| format!(", sensor {}", f.name()))
                ));
            }
            let from = *from.get_or_insert(snap.t_s);
            f += Vec3::from(snap.sensor_force_n);
            t += Vec3::from(snap.sensor_torque_nm);
            for j in 0..dof {
                q_sum[j] += snap.q_rad[j];
            }
            n += 1;
            if snap.t_s - from >= MEASURE.as_secs_f64() {
                break;
            }
        }
        let k = f64::from(n);
        let q_mean = q_sum / k;
        stills.push(StillPose {
            base_from_tool: app.robot.tool_rotation(&q_mean),
            force_n: f / k,
            torque_nm: (app.payloads.axes == 6).then_some(t / k),
        });
    }
    if let Some(first) = poses.first() {
        app.payloads
            .progress(CalibrationPhase::Moving, 1, poses.len());
        watch.reach(first, "the first pose, back").await?;
    }
    let fit = payload::fit(&stills).map_err(|e| e.to_string())?;
    app.commands
        .try_send(LoopCommand::SetPayload {
            payload: Some(fit.payload),
            fitted: true,
        })
        .map_err(|_| "the control loop did not take the payload".to_string())?;
    Ok(fit)
}
