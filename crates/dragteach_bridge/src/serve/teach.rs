//! Teach: record the end-effector path from the state stream, replay it through the
//! controller as a tracking target. Runs on the async side; the loop only sees targets.
//!
//! The loop may end a replay on its own (the controlling client stopped keeping it alive,
//! the sensor faulted, a push, the e-stop: see [`super::stops::ReplayGuard`]); the player
//! watches the state for that, stops, and acknowledges with `Track(None)`.

use std::sync::mpsc::TrySendError;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use dragteach_protocol::{TeachAction, TeachState, TeachStatus};

use super::App;
use super::control_loop::{LoopCommand, Snapshot};

/// At most this many samples are kept (10 minutes at 200 Hz).
const MAX_SAMPLES: usize = 120_000;

#[derive(Debug)]
struct Inner {
    state: TeachState,
    samples: Vec<(f64, [f64; 3])>,
    replay: Option<tokio::task::JoinHandle<()>>,
}

/// Why a teach command was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum TeachError {
    /// A replay with fewer than two samples recorded.
    #[error("nothing recorded to replay")]
    NothingRecorded,
    /// An action of the protocol this bridge does not carry out.
    #[error("teach action {action:?} is not supported")]
    Unsupported {
        /// The action.
        action: TeachAction,
    },
}

/// The recorder and player.
#[derive(Debug)]
pub(crate) struct Teach {
    inner: Mutex<Inner>,
}

impl Default for Teach {
    fn default() -> Self {
        Self {
            inner: Mutex::new(Inner {
                state: TeachState::Idle,
                samples: Vec::new(),
                replay: None,
            }),
        }
    }
}

impl Teach {
    fn lock(&self) -> MutexGuard<'_, Inner> {
        // A panic while holding the lock leaves plain data; go on with it.
        self.inner.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// The status for `state` messages.
    pub fn status(&self) -> TeachStatus {
        let inner = self.lock();
        TeachStatus {
            state: inner.state,
            samples: inner.samples.len(),
            duration_s: match (inner.samples.first(), inner.samples.last()) {
                (Some(a), Some(b)) => b.0 - a.0,
                _ => 0.0,
            },
        }
    }

    /// Stops recording or replaying.
    pub fn stop(&self, app: &App) {
        let mut inner = self.lock();
        if let Some(h) = inner.replay.take() {
            h.abort();
            end_tracking(app);
        }
        inner.state = TeachState::Idle;
    }

    /// Carries out a teach command.
    pub fn command(
        &self,
        app: &Arc<App>,
        action: TeachAction,
        speed: f64,
        repeat: bool,
    ) -> Result<(), TeachError> {
        match action {
            TeachAction::Stop => {
                self.stop(app);
                Ok(())
            }
            TeachAction::Record => {
                self.stop(app);
                let mut inner = self.lock();
                inner.samples.clear();
                inner.state = TeachState::Recording;
                Ok(())
            }
            TeachAction::Replay => {
                self.stop(app);
                let mut inner = self.lock();
                if inner.samples.len() < 2 {
                    return Err(TeachError::NothingRecorded);
                }
                let path = inner.samples.clone();
                inner.state = TeachState::Replaying;
                inner.replay = Some(tokio::spawn(replay(app.clone(), path, speed, repeat)));
                Ok(())
            }
            _ => Err(TeachError::Unsupported { action }),
        }
    }
}

/// The loop's word on a replay, read from the state stream.
struct LoopStops {
    state: tokio::sync::watch::Receiver<Option<Snapshot>>,
    /// A state without a stop was seen: the loop has taken this replay's start (a stop still
    /// shown before that is the previous replay's).
    armed: bool,
}

impl LoopStops {
    fn new(app: &App) -> Self {
        Self {
            state: app.state.clone(),
            armed: false,
        }
    }

    /// Waits until `at`; true when the loop stopped the replay first (or has stopped).
    async fn stopped_before(&mut self, at: tokio::time::Instant) -> bool {
        loop {
            tokio::select! {
                () = tokio::time::sleep_until(at) => return false,
                changed = self.state.changed() => {
                    if changed.is_err() {
                        return true;
                    }
                    let snap = *self.state.borrow_and_update();
                    if let Some(s) = snap {
                        if s.replay_stop.is_none() && !s.faults.pushed {
                            self.armed = true;
                        } else if self.armed {
                            return true;
                        }
                    }
                }
            }
        }
    }
}

async fn replay(app: Arc<App>, path: Vec<(f64, [f64; 3])>, speed: f64, repeat: bool) {
    let t0 = path.first().map_or(0.0, |p| p.0);
    let mut stops = LoopStops::new(&app);
    'play: loop {
        let start = tokio::time::Instant::now();
        for (t, p) in &path {
            let at = start + Duration::from_secs_f64(((t - t0) / speed).max(0.0));
            if stops.stopped_before(at).await {
                break 'play;
            }
            // A full queue drops this target; the next one supersedes it.
            let _ = app.commands.try_send(LoopCommand::Track(Some(*p)));
        }
        if !repeat {
            // Let the arm settle on the last point, then hand back to guiding.
            let settled = tokio::time::Instant::now() + Duration::from_millis(500);
            let _ = stops.stopped_before(settled).await;
            break;
        }
    }
    // Also the acknowledgement of a stop by the loop: it takes targets again after this.
    end_tracking(&app);
    let mut inner = app.teach.lock();
    inner.state = TeachState::Idle;
    inner.replay = None;
}

/// Hands the loop back to guiding. Unlike a replay's targets (a dropped one is superseded by
/// the next), this command must arrive, or the arm would go on holding the last target
/// against the hand: when the loop's queue is full it is sent again each millisecond, the
/// time the loop takes to drain the queue, until the loop takes it or has stopped.
fn end_tracking(app: &App) {
    if let Err(TrySendError::Full(command)) = app.commands.try_send(LoopCommand::Track(None)) {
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

/// Appends the measured end-effector position of every state while recording.
pub(crate) async fn record_task(app: Arc<App>) {
    let mut state = app.state.clone();
    while state.changed().await.is_ok() {
        let snap = *state.borrow_and_update();
        let Some(s) = snap else { continue };
        let mut inner = app.teach.lock();
        if inner.state == TeachState::Recording {
            if inner.samples.len() >= MAX_SAMPLES {
                inner.state = TeachState::Idle;
            } else {
                inner.samples.push((s.t_s, s.position_m));
            }
        }
    }
}
