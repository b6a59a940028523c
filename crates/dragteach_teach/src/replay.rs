//! Replay: a recording played back as a moving target for the controller, after an
//! approach to its first point.

use serde::Serialize;

use crate::TeachError;
use crate::recording::{Recording, dist};

/// The slowest and fastest replay speeds (the protocol's replay speeds are the same: a
/// bridge's replay and the page's take the same).
pub const SPEED_RANGE: (f64, f64) = (0.25, 2.0);
/// A replay starts once the end effector is this close to the first recorded point, metres.
pub const START_TOLERANCE_M: f64 = 0.005;

/// Where a replay is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[cfg_attr(feature = "ts", derive(tsify::Tsify))]
#[serde(rename_all = "snake_case")]
pub enum ReplayPhase {
    /// Moving to the first recorded point.
    Approaching,
    /// Following the recording.
    Playing,
    /// At the end (and not looping).
    Done,
}

/// Plays a recording back as a moving target.
#[derive(Debug, Clone, PartialEq)]
pub struct Player {
    recording: Recording,
    speed: f64,
    looping: bool,
    t_s: f64,
    phase: ReplayPhase,
}

impl Player {
    /// A replay of a checked recording at `speed` (within [`SPEED_RANGE`]).
    pub fn new(recording: Recording, speed: f64, looping: bool) -> Result<Self, TeachError> {
        check_speed(speed)?;
        if recording.samples.len() < 2 {
            return Err(TeachError::TooShort {
                count: recording.samples.len(),
            });
        }
        Ok(Self {
            recording,
            speed,
            looping,
            t_s: 0.0,
            phase: ReplayPhase::Approaching,
        })
    }

    /// Changes the speed during the replay.
    pub fn set_speed(&mut self, speed: f64) -> Result<(), TeachError> {
        check_speed(speed)?;
        self.speed = speed;
        Ok(())
    }

    /// Turns looping on or off.
    pub fn set_looping(&mut self, looping: bool) {
        self.looping = looping;
    }

    /// The phase.
    pub fn phase(&self) -> ReplayPhase {
        self.phase
    }

    /// Time in the recording, seconds.
    pub fn time_s(&self) -> f64 {
        self.t_s
    }

    /// The recording played.
    pub fn recording(&self) -> &Recording {
        &self.recording
    }

    /// Advances by `dt_s` of wall time with the end effector at `position_m` and returns
    /// the target to track, or `None` once done. While approaching, the target is the first
    /// point and the clock waits until the end effector is within [`START_TOLERANCE_M`].
    pub fn advance(&mut self, dt_s: f64, position_m: [f64; 3]) -> Option<[f64; 3]> {
        let first = self.recording.samples.first()?.position_m;
        match self.phase {
            ReplayPhase::Done => return None,
            ReplayPhase::Approaching => {
                if dist(&first, &position_m) <= START_TOLERANCE_M {
                    self.phase = ReplayPhase::Playing;
                    self.t_s = 0.0;
                }
                return Some(first);
            }
            ReplayPhase::Playing => {}
        }
        if dt_s.is_finite() && dt_s > 0.0 {
            self.t_s += dt_s * self.speed;
        }
        let duration = self.recording.duration_s();
        if self.t_s >= duration {
            if self.looping {
                // Back to the start through the approach: the end may be far from it.
                self.phase = ReplayPhase::Approaching;
                self.t_s = 0.0;
                return Some(first);
            }
            self.phase = ReplayPhase::Done;
            return self.recording.samples.last().map(|s| s.position_m);
        }
        self.recording.position_at(self.t_s)
    }
}

fn check_speed(speed: f64) -> Result<(), TeachError> {
    let (min, max) = SPEED_RANGE;
    if speed.is_finite() && (min..=max).contains(&speed) {
        Ok(())
    } else {
        Err(TeachError::Speed { speed, min, max })
    }
}

#[cfg(test)]
mod tests {
    #[cfg(target_family = "wasm")]
    use wasm_bindgen_test::wasm_bindgen_test as test;

    use super::*;
    use crate::recording::Recorder;

    fn line(n: usize, dt: f64) -> Recording {
        let mut r = Recorder::start(10.0, dt);
        for i in 0..n {
            let t = 10.0 + i as f64 * dt;
            r.offer(t, &[0.0; 4], [i as f64 * 0.001, 0.0, 0.5], [1.0, 0.0, 0.0]);
        }
        r.finish("line".into())
    }

    #[test]
    fn a_replay_approaches_then_plays_at_its_speed_and_loops() {
        let rec = line(101, 0.01); // 1 s, x from 0 to 0.1 m
        let mut p = Player::new(rec.clone(), 2.0, false).expect("valid");
        // Far from the start: the target is the start and the clock waits.
        assert_eq!(p.advance(0.1, [0.5, 0.5, 0.5]), Some([0.0, 0.0, 0.5]));
        assert_eq!(p.phase(), ReplayPhase::Approaching);
        p.advance(0.001, [0.0, 0.0, 0.5]);
        assert_eq!(p.phase(), ReplayPhase::Playing);
        let t = p.advance(0.25, [0.0, 0.0, 0.5]).expect("playing");
        assert!((t[0] - 0.05).abs() < 1e-9, "twice as fast: {t:?}");
        p.advance(0.3, [0.0; 3]);
        assert_eq!(p.phase(), ReplayPhase::Done);
        assert_eq!(p.advance(0.1, [0.0; 3]), None);

        let mut p = Player::new(rec, 1.0, true).expect("valid");
        p.advance(0.0, [0.0, 0.0, 0.5]);
        p.advance(1.5, [0.0, 0.0, 0.5]);
        assert_eq!(p.phase(), ReplayPhase::Approaching, "looped back");
        assert!(p.set_speed(3.0).is_err());
        assert!(p.set_speed(f64::NAN).is_err());
        assert!(Player::new(line(1, 0.01), 1.0, false).is_err());
    }
}
