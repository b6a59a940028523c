//! Teach: record the arm while it is dragged, trim the idle time, save and load the
//! recording as JSON (or export CSV), and replay it as a moving target for the controller.

use serde::{Deserialize, Serialize};

/// The format version written into every saved recording.
pub const RECORDING_VERSION: u32 = 1;
/// The slowest and fastest replay speeds: the protocol's, so a bridge's replay and the
/// page's take the same.
pub const SPEED_RANGE: (f64, f64) = dragteach_protocol::REPLAY_SPEED_RANGE;
/// A replay starts once the end effector is this close to the first recorded point, metres.
pub const START_TOLERANCE_M: f64 = 0.005;

/// One recorded instant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sample {
    /// Time since the recording started, seconds.
    pub t_s: f64,
    /// The measured joints, radians.
    pub q_rad: Vec<f64>,
    /// The end effector, base frame, metres.
    pub position_m: [f64; 3],
    /// The hand force at that instant, newtons (conditioned, as the controller saw it).
    pub force_n: [f64; 3],
}

/// A recorded teach path.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Recording {
    /// Format version, [`RECORDING_VERSION`].
    pub version: u32,
    /// A name for the list.
    pub name: String,
    /// The samples, in time order.
    pub samples: Vec<Sample>,
}

/// Why a recording was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum TeachError {
    /// The text is not a recording.
    #[error("not a recording: {reason}")]
    Parse {
        /// What the parser said.
        reason: String,
    },
    /// A version this page does not read.
    #[error("recording version {found} is not supported (this page reads {supported})")]
    Version {
        /// The version in the file.
        found: u32,
        /// The version read here.
        supported: u32,
    },
    /// Fewer than two samples.
    #[error("a recording needs at least two samples, this one has {count}")]
    TooShort {
        /// How many there are.
        count: usize,
    },
    /// A sample with a number that is not finite, times out of order, or the wrong joint count.
    #[error("sample {index} is invalid: {reason}")]
    BadSample {
        /// Which sample.
        index: usize,
        /// What is wrong.
        reason: &'static str,
    },
    /// A replay speed outside [`SPEED_RANGE`].
    #[error("replay speed {speed} is outside {min}..={max}")]
    Speed {
        /// The speed asked for.
        speed: f64,
        /// Slowest.
        min: f64,
        /// Fastest.
        max: f64,
    },
}

impl Recording {
    /// Checks the recording for `dof` joints: at least two samples, finite numbers, times
    /// starting at or after zero and strictly increasing.
    pub fn validate(&self, dof: usize) -> Result<(), TeachError> {
        if self.version != RECORDING_VERSION {
            return Err(TeachError::Version {
                found: self.version,
                supported: RECORDING_VERSION,
            });
        }
        if self.samples.len() < 2 {
            return Err(TeachError::TooShort {
                count: self.samples.len(),
            });
        }
        let mut last_t = -f64::INFINITY;
        for (index, s) in self.samples.iter().enumerate() {
            let bad = |reason| Err(TeachError::BadSample { index, reason });
            if s.q_rad.len() != dof {
                return bad("wrong number of joints");
            }
            let finite = s.t_s.is_finite()
                && s.q_rad.iter().all(|v| v.is_finite())
                && s.position_m.iter().all(|v| v.is_finite())
                && s.force_n.iter().all(|v| v.is_finite());
            if !finite {
                return bad("a number is not finite");
            }
            if s.t_s < 0.0 || s.t_s <= last_t {
                return bad("times must start at zero or later and increase");
            }
            last_t = s.t_s;
        }
        Ok(())
    }

    /// Parses and checks a saved recording.
    pub fn from_json(text: &str, dof: usize) -> Result<Self, TeachError> {
        let rec: Recording = serde_json::from_str(text).map_err(|e| TeachError::Parse {
            reason: e.to_string(),
        })?;
        rec.validate(dof)?;
        Ok(rec)
    }

    /// The recording as JSON.
    pub fn to_json(&self) -> String {
        // Plain data of numbers and strings: serializing cannot fail.
        serde_json::to_string(self).unwrap_or_default()
    }

    /// The recording as CSV: a header, then one row per sample.
    pub fn to_csv(&self) -> String {
        let dof = self.samples.first().map_or(0, |s| s.q_rad.len());
        let mut out = String::from("t_s,x_m,y_m,z_m,fx_n,fy_n,fz_n");
        for i in 1..=dof {
            out.push_str(&format!(",q{i}_rad"));
        }
        out.push('\n');
        for s in &self.samples {
            out.push_str(&format!(
                "{:.4},{:.6},{:.6},{:.6},{:.3},{:.3},{:.3}",
                s.t_s,
                s.position_m[0],
                s.position_m[1],
                s.position_m[2],
                s.force_n[0],
                s.force_n[1],
                s.force_n[2]
            ));
            for q in &s.q_rad {
                out.push_str(&format!(",{q:.6}"));
            }
            out.push('\n');
        }
        out
    }

    /// The duration, seconds.
    pub fn duration_s(&self) -> f64 {
        self.samples.last().map_or(0.0, |s| s.t_s)
    }

    /// The recorded position at `t_s` (clamped to the recording), linearly interpolated.
    pub fn position_at(&self, t_s: f64) -> Option<[f64; 3]> {
        let first = self.samples.first()?;
        if t_s <= first.t_s || !t_s.is_finite() {
            return Some(first.position_m);
        }
        let i = self.samples.partition_point(|s| s.t_s <= t_s);
        let (Some(a), Some(b)) = (self.samples.get(i.wrapping_sub(1)), self.samples.get(i)) else {
            return self.samples.last().map(|s| s.position_m);
        };
        let u = (t_s - a.t_s) / (b.t_s - a.t_s);
        Some(std::array::from_fn(|k| {
            a.position_m[k] + u * (b.position_m[k] - a.position_m[k])
        }))
    }

    /// A copy without the idle time: the still start and end are cut, and every pause in
    /// between is shortened to `max_pause_s`. The end effector counts as still while it
    /// moves slower than `still_speed_m_per_s`. Times start again at zero.
    pub fn trimmed(&self, still_speed_m_per_s: f64, max_pause_s: f64) -> Recording {
        let moving: Vec<bool> = self
            .samples
            .windows(2)
            .map(|w| {
                let d = dist(&w[0].position_m, &w[1].position_m);
                let dt = w[1].t_s - w[0].t_s;
                dt > 0.0 && d / dt >= still_speed_m_per_s
            })
            .collect();
        let (Some(first), Some(last)) = (
            moving.iter().position(|m| *m),
            moving.iter().rposition(|m| *m),
        ) else {
            // Nothing moved: keep the ends so the recording stays valid.
            return self.clone();
        };
        let mut samples = Vec::new();
        let mut t_out = 0.0;
        let mut pause_s = 0.0;
        for i in first..=last + 1 {
            let s = &self.samples[i];
            if i > first {
                let dt = s.t_s - self.samples[i - 1].t_s;
                if moving[i - 1] {
                    pause_s = 0.0;
                    t_out += dt;
                } else {
                    let keep = (max_pause_s - pause_s).clamp(0.0, dt);
                    pause_s += dt;
                    if keep < 1e-6 {
                        continue;
                    }
                    t_out += keep;
                }
            }
            samples.push(Sample {
                t_s: t_out,
                ..s.clone()
            });
        }
        Recording {
            version: RECORDING_VERSION,
            name: self.name.clone(),
            samples,
        }
    }
}

fn dist(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Records samples at a fixed interval while running.
#[derive(Debug, Clone, PartialEq)]
pub struct Recorder {
    interval_s: f64,
    start_s: f64,
    next_s: f64,
    samples: Vec<Sample>,
}

impl Recorder {
    /// Starts recording at `t_s`, one sample every `interval_s` (10 ms when not positive).
    pub fn start(t_s: f64, interval_s: f64) -> Self {
        let interval_s = if interval_s.is_finite() && interval_s > 0.0 {
            interval_s
        } else {
            0.01
        };
        Self {
            interval_s,
            start_s: t_s,
            next_s: t_s,
            samples: Vec::new(),
        }
    }

    /// Offers the state at `t_s`; kept when a sample is due. Non-finite states are skipped.
    pub fn offer(&mut self, t_s: f64, q_rad: &[f64], position_m: [f64; 3], force_n: [f64; 3]) {
        if t_s + 1e-9 < self.next_s {
            return;
        }
        let finite = q_rad
            .iter()
            .chain(&position_m)
            .chain(&force_n)
            .all(|v| v.is_finite());
        if !finite {
            return;
        }
        self.next_s = t_s + self.interval_s;
        self.samples.push(Sample {
            t_s: t_s - self.start_s,
            q_rad: q_rad.to_vec(),
            position_m,
            force_n,
        });
    }

    /// How many samples so far.
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// True before the first sample.
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// Ends the recording.
    pub fn finish(self, name: String) -> Recording {
        Recording {
            version: RECORDING_VERSION,
            name,
            samples: self.samples,
        }
    }
}

/// Where a replay is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[cfg_attr(target_family = "wasm", derive(tsify::Tsify))]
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

    fn line(n: usize, dt: f64) -> Recording {
        let mut r = Recorder::start(10.0, dt);
        for i in 0..n {
            let t = 10.0 + i as f64 * dt;
            r.offer(t, &[0.0; 4], [i as f64 * 0.001, 0.0, 0.5], [1.0, 0.0, 0.0]);
        }
        r.finish("line".into())
    }

    #[test]
    fn the_recorder_keeps_one_sample_per_interval_from_zero() {
        let mut r = Recorder::start(2.0, 0.01);
        for i in 0..100 {
            let t = 2.0 + i as f64 * 0.001;
            r.offer(t, &[0.1, 0.2, 0.3, 0.4], [t, 0.0, 0.0], [0.0; 3]);
        }
        r.offer(2.5, &[f64::NAN; 4], [0.0; 3], [0.0; 3]);
        let rec = r.finish("x".into());
        assert_eq!(rec.samples.len(), 10);
        assert_eq!(rec.samples[0].t_s, 0.0);
        assert!((rec.samples[9].t_s - 0.09).abs() < 1e-9);
        assert!(rec.validate(4).is_ok());
    }

    #[test]
    fn json_round_trips_and_broken_files_are_refused_with_a_reason() {
        let rec = line(20, 0.01);
        let back = Recording::from_json(&rec.to_json(), 4).expect("round trip");
        assert_eq!(back.samples.len(), rec.samples.len());
        for (a, b) in back.samples.iter().zip(&rec.samples) {
            assert!((a.t_s - b.t_s).abs() < 1e-12);
            assert!((a.position_m[0] - b.position_m[0]).abs() < 1e-12);
        }
        assert!(matches!(
            Recording::from_json("{", 4),
            Err(TeachError::Parse { .. })
        ));
        assert!(matches!(
            Recording::from_json(&rec.to_json(), 3),
            Err(TeachError::BadSample { index: 0, .. })
        ));
        let mut bad = rec.clone();
        bad.samples[5].t_s = bad.samples[4].t_s;
        assert!(matches!(
            bad.validate(4),
            Err(TeachError::BadSample { index: 5, .. })
        ));
        let text = rec.to_json().replace("\"version\":1", "\"version\":9");
        assert!(matches!(
            Recording::from_json(&text, 4),
            Err(TeachError::Version { found: 9, .. })
        ));
        let text = rec
            .to_json()
            .replacen("\"name\"", "\"extra\":1,\"name\"", 1);
        assert!(Recording::from_json(&text, 4).is_err(), "unknown fields");
    }

    #[test]
    fn csv_has_a_header_and_a_row_per_sample() {
        let rec = line(5, 0.01);
        let csv = rec.to_csv();
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines.len(), 6);
        assert!(lines[0].starts_with("t_s,x_m,y_m,z_m"));
        assert!(lines[0].ends_with("q4_rad"));
        assert_eq!(lines[1].split(',').count(), 11);
    }

    #[test]
    fn interpolation_is_linear_and_clamped() {
        let rec = line(11, 0.1);
        let p = rec.position_at(0.25).expect("samples");
        assert!((p[0] - 0.0025).abs() < 1e-9, "{p:?}");
        assert_eq!(rec.position_at(-1.0), Some(rec.samples[0].position_m));
        assert_eq!(rec.position_at(9.0), Some(rec.samples[10].position_m));
    }

    #[test]
    fn trimming_cuts_still_ends_and_shortens_pauses() {
        let mut r = Recorder::start(0.0, 0.01);
        let mut x = 0.0;
        for i in 0..400 {
            let t = i as f64 * 0.01;
            // still 0-1 s, moving 1-1.5 s, still 1.5-2.5 s, moving 2.5-3 s, still to 4 s.
            let moving = (1.0..1.5).contains(&t) || (2.5..3.0).contains(&t);
            if moving {
                x += 0.001;
            }
            r.offer(t, &[0.0; 4], [x, 0.0, 0.0], [0.0; 3]);
        }
        let rec = r.finish("pauses".into());
        let trimmed = rec.trimmed(0.01, 0.2);
        assert!(trimmed.validate(4).is_ok());
        // 0.5 s + 0.2 s pause + 0.5 s.
        assert!(
            (trimmed.duration_s() - 1.2).abs() < 0.03,
            "{}",
            trimmed.duration_s()
        );
        assert!(trimmed.samples.first().map(|s| s.position_m[0]) < Some(0.002));
        let end = trimmed.samples.last().map_or(0.0, |s| s.position_m[0]);
        assert!((end - x).abs() < 1e-9);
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
