//! Recordings: the arm sampled while it is dragged, trimmed of idle time, smoothed, saved and
//! loaded as JSON (or exported as CSV).

use serde::{Deserialize, Serialize};

use crate::TeachError;

/// The format version written into every saved recording.
pub const RECORDING_VERSION: u32 = 1;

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

    /// A copy with the hand's tremor smoothed out: every position, joint and force is the
    /// mean over the samples within `window_s / 2` of it (fewer at the ends, where the
    /// window is cut, so the first and the last sample stay where they were). The times
    /// are kept. A window that is not positive gives the recording unchanged.
    pub fn smoothed(&self, window_s: f64) -> Recording {
        let n = self.samples.len();
        if !(window_s.is_finite() && window_s > 0.0) || n < 3 {
            return self.clone();
        }
        let half = 0.5 * window_s;
        let mut samples = Vec::with_capacity(n);
        let (mut lo, mut hi) = (0, 0);
        for (i, s) in self.samples.iter().enumerate() {
            // A symmetric window: as far back as forward, so the ends stay put.
            let reach = half
                .min(s.t_s - self.samples[0].t_s)
                .min(self.samples[n - 1].t_s - s.t_s);
            while self.samples[lo].t_s < s.t_s - reach - 1e-12 {
                lo += 1;
            }
            hi = hi.max(i);
            while hi + 1 < n && self.samples[hi + 1].t_s <= s.t_s + reach + 1e-12 {
                hi += 1;
            }
            while hi > i && self.samples[hi].t_s > s.t_s + reach + 1e-12 {
                hi -= 1;
            }
            let window = &self.samples[lo..=hi];
            let k = window.len() as f64;
            let mean3 = |f: fn(&Sample) -> [f64; 3]| -> [f64; 3] {
                std::array::from_fn(|c| window.iter().map(|w| f(w)[c]).sum::<f64>() / k)
            };
            samples.push(Sample {
                t_s: s.t_s,
                q_rad: (0..s.q_rad.len())
                    .map(|j| window.iter().map(|w| w.q_rad[j]).sum::<f64>() / k)
                    .collect(),
                position_m: mean3(|w| w.position_m),
                force_n: mean3(|w| w.force_n),
            });
        }
        Recording {
            version: RECORDING_VERSION,
            name: self.name.clone(),
            samples,
        }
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

pub(crate) fn dist(a: &[f64; 3], b: &[f64; 3]) -> f64 {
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

    /// The time of the last sample since the start, seconds (0 before the first).
    pub fn duration_s(&self) -> f64 {
        self.samples.last().map_or(0.0, |s| s.t_s)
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
    fn smoothing_takes_out_a_tremor_and_keeps_the_ends_and_the_times() {
        let mut r = Recorder::start(0.0, 0.01);
        for i in 0..200 {
            let t = i as f64 * 0.01;
            // A slow line with a 25 Hz, 2 mm tremor on it.
            let tremor = 0.002 * (2.0 * std::f64::consts::PI * 25.0 * t).sin();
            r.offer(t, &[t; 4], [0.1 * t + tremor, 0.0, 0.5], [t, 0.0, 0.0]);
        }
        let rec = r.finish("tremor".into());
        let smooth = rec.smoothed(0.08);
        assert!(smooth.validate(4).is_ok());
        assert_eq!(smooth.samples.len(), rec.samples.len());
        assert_eq!(smooth.samples[0], rec.samples[0]);
        assert_eq!(smooth.samples.last(), rec.samples.last());
        let worst = |r: &Recording| {
            r.samples[20..180]
                .iter()
                .map(|s| (s.position_m[0] - 0.1 * s.t_s).abs())
                .fold(0.0, f64::max)
        };
        assert!(worst(&rec) > 0.0019);
        assert!(worst(&smooth) < 0.0003, "{}", worst(&smooth));
        // A linear motion is left as it is.
        let q = smooth.samples[100].q_rad[0];
        assert!((q - smooth.samples[100].t_s).abs() < 1e-9);
        assert_eq!(rec.smoothed(0.0), rec);
    }
}
