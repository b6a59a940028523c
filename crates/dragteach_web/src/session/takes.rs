//! The recordings of a session: the one being recorded (on the clock of the arm shown) and
//! the current one, finished or loaded, that a replay plays.

use dragteach_teach::{Recorder, Recording, TeachError};

/// Teach samples are kept this often, seconds.
pub const RECORD_INTERVAL_S: f64 = 0.01;

/// The recording in progress and the current recording.
#[derive(Debug, Clone, Default)]
pub struct Takes {
    recorder: Option<Recorder>,
    current: Option<Recording>,
}

impl Takes {
    /// Starts recording at `now_s` (replaces a recording in progress).
    pub fn start(&mut self, now_s: f64) {
        self.recorder = Some(Recorder::start(now_s, RECORD_INTERVAL_S));
    }

    /// Starts the recording in progress again on another clock (the arm shown changed).
    pub fn restart_clock(&mut self, now_s: f64) {
        if self.recorder.is_some() {
            self.start(now_s);
        }
    }

    /// Drops the recording in progress.
    pub fn cancel(&mut self) {
        self.recorder = None;
    }

    /// True while recording.
    pub fn is_recording(&self) -> bool {
        self.recorder.is_some()
    }

    /// Samples recorded so far.
    pub fn len(&self) -> usize {
        self.recorder.as_ref().map_or(0, Recorder::len)
    }

    /// True when nothing has been recorded so far.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Offers one instant to the recording in progress (kept at the record interval).
    pub fn offer(&mut self, t_s: f64, q_rad: &[f64], position_m: [f64; 3], force_n: [f64; 3]) {
        if let Some(recorder) = &mut self.recorder {
            recorder.offer(t_s, q_rad, position_m, force_n);
        }
    }

    /// Stops recording: `None` when not recording, else the recording for `dof` joints,
    /// which becomes the current one when it is valid.
    pub fn stop(&mut self, name: String, dof: usize) -> Option<Result<&Recording, TeachError>> {
        let rec = self.recorder.take()?.finish(name);
        Some(match rec.validate(dof) {
            Ok(()) => Ok(self.current.insert(rec)),
            Err(e) => Err(e),
        })
    }

    /// The current recording.
    pub fn current(&self) -> Option<&Recording> {
        self.current.as_ref()
    }

    /// Makes `json` the current recording for `dof` joints, after checking it.
    pub fn load(&mut self, json: &str, dof: usize) -> Result<&Recording, TeachError> {
        let rec = Recording::from_json(json, dof)?;
        Ok(self.current.insert(rec))
    }

    /// Makes a saved MCAP recording the current one for `dof` joints, after checking it.
    pub fn load_mcap(&mut self, bytes: &[u8], dof: usize) -> Result<&Recording, TeachError> {
        let rec = Recording::from_mcap(bytes, dof)?;
        Ok(self.current.insert(rec))
    }

    /// Makes `rec` (a bridge's) the current recording for `dof` joints, after checking it.
    pub fn adopt(&mut self, rec: Recording, dof: usize) -> Result<&Recording, TeachError> {
        rec.validate(dof)?;
        Ok(self.current.insert(rec))
    }

    /// Trims the idle time off the current recording; `None` when there is none.
    pub fn trim(&mut self, dof: usize) -> Option<Result<&Recording, TeachError>> {
        let trimmed = self.current.as_ref()?.trimmed(0.005, 0.25);
        Some(match trimmed.validate(dof) {
            Ok(()) => Ok(self.current.insert(trimmed)),
            Err(e) => Err(e),
        })
    }
}
