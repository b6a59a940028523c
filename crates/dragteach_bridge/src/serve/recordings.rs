//! Teach on the bridge: record the arm from the state stream (`dragteach_teach`'s
//! [`Recorder`]), replay the recording through the controller as a tracking target (its
//! [`Player`]: an approach to the first point, then the recording at its speed). Runs on the
//! async side; the loop only sees targets.
//!
//! The loop may end a replay on its own (the controlling client stopped keeping it alive,
//! the sensor faulted, a push, the e-stop: see [`super::stops::ReplayGuard`]); the player
//! watches the state for that, stops, and acknowledges with `Track(None)`.

use std::sync::mpsc::TrySendError;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use dragteach_protocol::{TeachAction, TeachState, TeachStatus};
use dragteach_teach::{Player, Recorder, Recording, ReplayPhase};

use super::App;
use super::control_loop::LoopCommand;

/// At most this many samples are kept (10 minutes at 200 Hz).
const MAX_SAMPLES: usize = 120_000;
/// After the last point of a replay the arm settles this long before guiding again, s.
const SETTLE_S: f64 = 0.5;
/// An uploaded recording's joints may lie this far past a limit (a measured arm's noise at
/// its stop), rad or m.
const LIMIT_TOLERANCE: f64 = 0.01;
/// An uploaded recording's tool point may lie this far from the forward kinematics of its
/// joints, m (farther, it is another robot's).
const FK_TOLERANCE_M: f64 = 0.001;
/// An uploaded recording's tool point may lie this far inside a zone, m (a measured arm's
/// lag behind its command at the wall).
const ZONE_TOLERANCE_M: f64 = 0.001;

#[derive(Debug)]
struct Inner {
    state: TeachState,
    /// While recording.
    recorder: Option<Recorder>,
    /// The last recording made.
    recording: Option<Recording>,
    replay: Option<tokio::task::JoinHandle<()>>,
}

impl Default for Inner {
    fn default() -> Self {
        Self {
            state: TeachState::Idle,
            recorder: None,
            recording: None,
            replay: None,
        }
    }
}

/// Why a teach command was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum TeachCommandError {
    /// A replay with fewer than two samples recorded.
    #[error("nothing recorded to replay")]
    NothingRecorded,
    /// The teach crate refused the replay (its speed, say).
    #[error(transparent)]
    Replay(#[from] dragteach_teach::TeachError),
    /// An upload while recording or replaying.
    #[error("the bridge is {state}: stop it before uploading a recording")]
    Busy {
        /// `recording` or `replaying`.
        state: &'static str,
    },
    /// An uploaded recording whose joints lie past a limit of this robot.
    #[error(
        "sample {index}: joint {joint} at {value:.4} is outside this robot's limits [{min:.4}, {max:.4}]"
    )]
    Limits {
        /// The sample.
        index: usize,
        /// The joint, from 1.
        joint: usize,
        /// Its value.
        value: f64,
        /// The lower limit.
        min: f64,
        /// The upper limit.
        max: f64,
    },
    /// An uploaded recording whose tool point is not where its joints put this robot's.
    #[error(
        "sample {index}: the tool point is {off_m:.4} m from where its joints put this robot's (a recording of another robot?)"
    )]
    NotThisRobot {
        /// The sample.
        index: usize,
        /// How far off.
        off_m: f64,
    },
    /// An uploaded recording whose tool point enters a zone of the safety configuration.
    #[error(
        "sample {index}: the tool point [{x:.3}, {y:.3}, {z:.3}] m is {depth_m:.4} m inside a zone of the safety configuration"
    )]
    Zone {
        /// The sample.
        index: usize,
        /// x, m.
        x: f64,
        /// y, m.
        y: f64,
        /// z, m.
        z: f64,
        /// How far past the zone's wall.
        depth_m: f64,
    },
    /// An action of the protocol this bridge does not carry out.
    #[error("teach action {action:?} is not supported")]
    Unsupported {
        /// The action.
        action: TeachAction,
    },
}

/// The recorder and player.
#[derive(Debug)]
pub(crate) struct Recordings {
    inner: Mutex<Inner>,
    /// One sample per state message at most.
    interval_s: f64,
}

impl Recordings {
    /// Records at most one sample every `interval_s`.
    pub fn new(interval_s: f64) -> Self {
        Self {
            inner: Mutex::new(Inner::default()),
            interval_s,
        }
    }

    fn lock(&self) -> MutexGuard<'_, Inner> {
        // A panic while holding the lock leaves plain data; go on with it.
        self.inner.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// The status for `state` messages.
    pub fn status(&self) -> TeachStatus {
        let inner = self.lock();
        let (samples, duration_s) = match (&inner.recorder, &inner.recording) {
            (Some(r), _) => (r.len(), r.duration_s()),
            (None, Some(r)) => (r.samples.len(), r.duration_s()),
            (None, None) => (0, 0.0),
        };
        TeachStatus {
            state: inner.state,
            samples,
            duration_s,
        }
    }

    /// Stops recording (keeping what was recorded) or replaying.
    pub fn stop(&self, app: &App) {
        let mut inner = self.lock();
        Self::stop_locked(&mut inner, app);
    }

    fn stop_locked(inner: &mut Inner, app: &App) {
        if let Some(h) = inner.replay.take() {
            h.abort();
            end_tracking(app);
        }
        if let Some(r) = inner.recorder.take() {
            inner.recording = Some(r.finish("bridge".into()));
        }
        inner.state = TeachState::Idle;
    }

    /// The recording held (finished or uploaded), for `get_recording`.
    pub fn current(&self) -> Result<Recording, TeachCommandError> {
        self.lock()
            .recording
            .clone()
            .ok_or(TeachCommandError::NothingRecorded)
    }

    /// Makes an uploaded recording the one `replay` plays, after checking it against the
    /// robot (joint count, limits, the tool point its joints give) and the safety
    /// configuration's zones. Refused while recording or replaying; a refused upload leaves
    /// the recording held before.
    pub fn upload(&self, app: &App, recording: Recording) -> Result<(), TeachCommandError> {
        let robot = &app.robot;
        recording.validate(robot.dof())?;
        let zones = {
            let validator = app.validator.lock().unwrap_or_else(|p| p.into_inner());
            *validator.safety().zones()
        };
        let (min, max) = (robot.min(), robot.max());
        for (index, s) in recording.samples.iter().enumerate() {
            let q = robot.joints_from_slice(&s.q_rad).map_err(|_| {
                dragteach_teach::TeachError::BadSample {
                    index,
                    reason: "wrong number of joints",
                }
            })?;
            for j in 0..robot.dof() {
                if q[j] < min[j] - LIMIT_TOLERANCE || q[j] > max[j] + LIMIT_TOLERANCE {
                    return Err(TeachCommandError::Limits {
                        index,
                        joint: j + 1,
                        value: q[j],
                        min: min[j],
                        max: max[j],
                    });
                }
            }
            let p = dragteach_core::Vec3::from(s.position_m);
            let off_m = (robot.fk(&q) - p).norm();
            if off_m > FK_TOLERANCE_M {
                return Err(TeachCommandError::NotThisRobot { index, off_m });
            }
            let depth_m = zones.violation(&p);
            if depth_m > ZONE_TOLERANCE_M {
                return Err(TeachCommandError::Zone {
                    index,
                    x: p.x,
                    y: p.y,
                    z: p.z,
                    depth_m,
                });
            }
        }
        let mut inner = self.lock();
        match inner.state {
            TeachState::Idle => {
                inner.recording = Some(recording);
                Ok(())
            }
            TeachState::Recording => Err(TeachCommandError::Busy { state: "recording" }),
            _ => Err(TeachCommandError::Busy { state: "replaying" }),
        }
    }

    /// Carries out a teach command.
    pub fn command(
        &self,
        app: &Arc<App>,
        action: TeachAction,
        speed: f64,
        repeat: bool,
    ) -> Result<(), TeachCommandError> {
        let mut inner = self.lock();
        match action {
            TeachAction::Stop => {
                Self::stop_locked(&mut inner, app);
                Ok(())
            }
            TeachAction::Record => {
                Self::stop_locked(&mut inner, app);
                inner.recording = None;
                inner.recorder = Some(Recorder::start(app.now_s(), self.interval_s));
                inner.state = TeachState::Recording;
                Ok(())
            }
            TeachAction::Replay => {
                Self::stop_locked(&mut inner, app);
                let recording = match &inner.recording {
                    Some(r) if r.samples.len() >= 2 => r.clone(),
                    _ => return Err(TeachCommandError::NothingRecorded),
                };
                let player = Player::new(recording, speed, repeat)?;
                inner.state = TeachState::Replaying;
                inner.replay = Some(tokio::spawn(replay(app.clone(), player)));
                Ok(())
            }
            _ => Err(TeachCommandError::Unsupported { action }),
        }
    }
}

/// Plays the recording: on each state, the player's target for where the arm is. Ends at
/// the recording's end (after the arm settled on its last point), or when the loop stopped
/// the replay.
async fn replay(app: Arc<App>, mut player: Player) {
    let mut state = app.state.clone();
    // A state without a stop was seen: the loop has taken this replay's start (a stop still
    // shown before that is the previous replay's).
    let mut armed = false;
    let mut last_t_s = None;
    let mut settle_until_s = None;
    while state.changed().await.is_ok() {
        let snap = *state.borrow_and_update();
        let Some(s) = snap else { continue };
        if s.replay_stop.is_none() && !s.faults.pushed {
            armed = true;
        } else if armed {
            break;
        }
        let dt_s = last_t_s.map_or(0.0, |t| s.t_s - t);
        last_t_s = Some(s.t_s);
        if let Some(until) = settle_until_s {
            if s.t_s >= until {
                break;
            }
            continue;
        }
        if let Some(target) = player.advance(dt_s, s.position_m) {
            // A full queue drops this target; the next one supersedes it.
            let _ = app.commands.try_send(LoopCommand::Track(Some(target)));
        }
        if player.phase() == ReplayPhase::Done {
            settle_until_s = Some(s.t_s + SETTLE_S);
        }
    }
    // Also the acknowledgement of a stop by the loop: it takes targets again after this.
    end_tracking(&app);
    let mut inner = app.recordings.lock();
    inner.state = TeachState::Idle;
    inner.replay = None;
}

/// Hands the loop back to guiding. Unlike a replay's targets (a dropped one is superseded by
/// the next), this command must arrive, or the arm would go on holding the last target
/// against the hand: when the loop's queue is full it is sent again each millisecond, the
/// time the loop takes to drain the queue, until the loop takes it or has stopped.
fn end_tracking(app: &App) {
    send_until_taken(app, LoopCommand::Track(None));
}

/// Sends `command` to the loop; when its queue is full, again each millisecond until the
/// loop takes it or has stopped.
pub(crate) fn send_until_taken(app: &App, command: LoopCommand) {
    if let Err(TrySendError::Full(command)) = app.commands.try_send(command) {
        let commands = app.commands.clone();
        tokio::spawn(async move {
            let mut command = command;
            loop {
                tokio::time::sleep(Duration::from_millis(1)).await;
                match commands.try_send(command) {
                    Err(TrySendError::Full(again)) => command = again,
                    Ok(()) | Err(TrySendError::Disconnected(_)) => break,
                }
            }
        });
    }
}

/// Offers every state to the recorder while recording.
pub(crate) async fn record_task(app: Arc<App>) {
    let mut state = app.state.clone();
    while state.changed().await.is_ok() {
        let snap = *state.borrow_and_update();
        let Some(s) = snap else { continue };
        let mut inner = app.recordings.lock();
        let Some(recorder) = inner.recorder.as_mut() else {
            continue;
        };
        if recorder.len() < MAX_SAMPLES {
            recorder.offer(s.t_s, &s.q_rad[..s.dof], s.position_m, s.force_n);
        } else if let Some(full) = inner.recorder.take() {
            inner.recording = Some(full.finish("bridge".into()));
            inner.state = TeachState::Idle;
        }
    }
}
