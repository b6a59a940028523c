//! Programs: waypoints taught by guiding the arm, each with the joints it was taught in (the
//! elbow chosen), and the settings of the segment that arrives at it. Saved and loaded as
//! JSON (`docs/teach.md` has the schema), exported as CSV (one row a waypoint).

use dragteach_core::{JointVector, Robot};
use serde::{Deserialize, Serialize};

/// The format version written into every saved program.
pub const PROGRAM_VERSION: u32 = 1;
/// The slowest and fastest segment speeds, as fractions of the joint speed limits and the
/// tool speed cap.
pub const SEGMENT_SPEED_RANGE: (f64, f64) = (0.01, 1.0);
/// The largest blend radius, metres.
pub const MAX_BLEND_RADIUS_M: f64 = 0.2;
/// The longest dwell, seconds.
pub const MAX_DWELL_S: f64 = 60.0;
/// The most waypoints a program may have.
pub const MAX_WAYPOINTS: usize = 1000;

/// How a segment moves to its waypoint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "ts", derive(tsify::Tsify))]
#[serde(rename_all = "snake_case")]
pub enum Motion {
    /// Every joint moves in proportion (a straight line in joint space).
    #[default]
    Joint,
    /// The tool moves on a straight line; the configuration moves along the self-motion
    /// from the taught one at the start to the taught one at the end.
    Line,
}

/// One taught point and the segment that arrives at it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "ts", derive(tsify::Tsify))]
#[serde(deny_unknown_fields)]
pub struct Waypoint {
    /// A name for the list.
    #[serde(default)]
    pub name: String,
    /// The joints as taught, radians (the elbow chosen). Left out (`null`), the joints are
    /// solved from `position_m` at the check, starting from the previous waypoint's.
    #[serde(default)]
    pub q_rad: Option<Vec<f64>>,
    /// The tool point, base frame, metres.
    pub position_m: [f64; 3],
    /// How the segment arriving here moves (the first waypoint is reached by the approach).
    #[serde(default)]
    pub motion: Motion,
    /// The segment's speed: a fraction of the joint speed limits and of the tool speed cap,
    /// within [`SEGMENT_SPEED_RANGE`].
    #[serde(default = "default_speed")]
    pub speed: f64,
    /// How far from this waypoint the path may round the corner to the next segment
    /// without stopping, metres (0: stop here). Ignored at the last waypoint and where the
    /// arm dwells.
    #[serde(default)]
    pub blend_radius_m: f64,
    /// How long the arm rests here, seconds.
    #[serde(default)]
    pub dwell_s: f64,
}

fn default_speed() -> f64 {
    0.5
}

impl Waypoint {
    /// A waypoint where the arm is: its joints and the tool point they give, arriving by a
    /// joint motion at half speed, stopping there.
    pub fn taught(robot: &Robot, q: &JointVector, name: String) -> Self {
        let p = robot.fk(q);
        Self {
            name,
            q_rad: Some(robot.to_vec(q)),
            position_m: [p.x, p.y, p.z],
            motion: Motion::Joint,
            speed: default_speed(),
            blend_radius_m: 0.0,
            dwell_s: 0.0,
        }
    }
}

/// A taught program: waypoints in order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "ts", derive(tsify::Tsify))]
#[serde(deny_unknown_fields)]
pub struct Program {
    /// Format version, [`PROGRAM_VERSION`].
    pub version: u32,
    /// A name for the list.
    #[serde(default)]
    pub name: String,
    /// The waypoints.
    pub waypoints: Vec<Waypoint>,
}

/// Why a program file was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ProgramFileError {
    /// The text is not a program.
    #[error("not a program: {reason}")]
    Parse {
        /// What the parser said.
        reason: String,
    },
    /// A version this build does not read.
    #[error("program version {found} is not supported (this build reads {supported})")]
    Version {
        /// The version in the file.
        found: u32,
        /// The version read here.
        supported: u32,
    },
    /// A CSV row that does not fit the header.
    #[error("CSV line {line}: {reason}")]
    Csv {
        /// The line, from 1.
        line: usize,
        /// What is wrong.
        reason: String,
    },
}

impl Program {
    /// An empty program.
    pub fn new(name: String) -> Self {
        Self {
            version: PROGRAM_VERSION,
            name,
            waypoints: Vec::new(),
        }
    }

    /// Parses a saved program (its contents are checked against a robot by
    /// [`crate::check`]).
    pub fn from_json(text: &str) -> Result<Self, ProgramFileError> {
        let program: Program = serde_json::from_str(text).map_err(|e| ProgramFileError::Parse {
            reason: e.to_string(),
        })?;
        if program.version != PROGRAM_VERSION {
            return Err(ProgramFileError::Version {
                found: program.version,
                supported: PROGRAM_VERSION,
            });
        }
        Ok(program)
    }

    /// The program as JSON.
    pub fn to_json(&self) -> String {
        // Plain data of numbers and strings: serializing cannot fail.
        serde_json::to_string_pretty(self).unwrap_or_default()
    }

    /// The program as CSV: a header, then one row a waypoint (`name` quoted where it holds a
    /// comma or a quote; empty joint columns where the joints are left out).
    pub fn to_csv(&self, dof: usize) -> String {
        let mut out = String::from(CSV_HEADER);
        for i in 1..=dof {
            out.push_str(&format!(",q{i}_rad"));
        }
        out.push('\n');
        for w in &self.waypoints {
            let motion = match w.motion {
                Motion::Joint => "joint",
                Motion::Line => "line",
            };
            out.push_str(&format!(
                "{},{motion},{},{},{},{},{},{}",
                csv_field(&w.name),
                w.speed,
                w.blend_radius_m,
                w.dwell_s,
                w.position_m[0],
                w.position_m[1],
                w.position_m[2]
            ));
            for i in 0..dof {
                out.push(',');
                if let Some(v) = w.q_rad.as_ref().and_then(|q| q.get(i)) {
                    out.push_str(&v.to_string());
                }
            }
            out.push('\n');
        }
        out
    }

    /// Reads the CSV of [`Program::to_csv`] back (numbers are written in full, so the round
    /// trip is exact).
    pub fn from_csv(text: &str, name: String) -> Result<Self, ProgramFileError> {
        let mut lines = text.lines().enumerate();
        let header = lines.next().map(|(_, l)| l).unwrap_or_default();
        let Some(joints) = header.strip_prefix(CSV_HEADER) else {
            return Err(ProgramFileError::Csv {
                line: 1,
                reason: format!("the header must start with {CSV_HEADER}"),
            });
        };
        let dof = joints.split(',').filter(|c| !c.is_empty()).count();
        let mut program = Program::new(name);
        for (index, line) in lines {
            if line.trim().is_empty() {
                continue;
            }
            let bad = |reason: String| ProgramFileError::Csv {
                line: index + 1,
                reason,
            };
            let cells = split_csv(line).map_err(|r| bad(r.to_string()))?;
            if cells.len() != 8 + dof {
                return Err(bad(format!(
                    "{} columns, the header has {}",
                    cells.len(),
                    8 + dof
                )));
            }
            let num = |k: usize| -> Result<f64, ProgramFileError> {
                cells[k]
                    .parse::<f64>()
                    .map_err(|_| bad(format!("column {} is not a number", k + 1)))
            };
            let motion = match cells[1].as_str() {
                "joint" => Motion::Joint,
                "line" => Motion::Line,
                other => return Err(bad(format!("motion {other:?} is neither joint nor line"))),
            };
            let q_rad = if cells[8..].iter().all(String::is_empty) {
                None
            } else {
                Some((8..8 + dof).map(num).collect::<Result<Vec<_>, _>>()?)
            };
            program.waypoints.push(Waypoint {
                name: cells[0].clone(),
                q_rad,
                position_m: [num(5)?, num(6)?, num(7)?],
                motion,
                speed: num(2)?,
                blend_radius_m: num(3)?,
                dwell_s: num(4)?,
            });
        }
        Ok(program)
    }
}

const CSV_HEADER: &str = "name,motion,speed,blend_radius_m,dwell_s,x_m,y_m,z_m";

fn csv_field(text: &str) -> String {
    if text.contains([',', '"', '\n']) {
        format!("\"{}\"", text.replace('"', "\"\""))
    } else {
        text.to_string()
    }
}

/// Splits one CSV line, with fields in double quotes where they hold commas or quotes.
fn split_csv(line: &str) -> Result<Vec<String>, &'static str> {
    let mut cells = Vec::new();
    let mut cell = String::new();
    let mut chars = line.chars().peekable();
    let mut quoted = false;
    while let Some(c) = chars.next() {
        match (quoted, c) {
            (false, ',') => cells.push(std::mem::take(&mut cell)),
            (false, '"') if cell.is_empty() => quoted = true,
            (true, '"') if chars.peek() == Some(&'"') => {
                chars.next();
                cell.push('"');
            }
            (true, '"') => quoted = false,
            (_, c) => cell.push(c),
        }
    }
    if quoted {
        return Err("a quoted field is not closed");
    }
    cells.push(cell);
    Ok(cells)
}

/// `n` waypoints of the paper's arm on one elbow, every third segment a straight line and
/// every other waypoint blended, at full speed: the program the figures of planning time
/// (the `program_figures` example, the page's `benchPlan`) are measured on.
pub fn many_waypoints(robot: &Robot, n: usize) -> Program {
    let mut p = Program::new(format!("{n} waypoints"));
    for k in 0..n {
        let x = k as f64;
        let mut q = JointVector::zeros();
        for (i, v) in [
            0.8 * (0.7 * x).sin(),
            0.7 + 0.15 * (1.3 * x).sin(),
            -0.7 + 0.2 * (0.9 * x).cos(),
            -0.9 + 0.3 * (0.5 * x).sin(),
        ]
        .into_iter()
        .enumerate()
        {
            q[i] = v;
        }
        let mut w = Waypoint::taught(robot, &q, format!("P{}", k + 1));
        w.motion = if k % 3 == 0 {
            Motion::Line
        } else {
            Motion::Joint
        };
        w.speed = 1.0;
        w.blend_radius_m = if k % 2 == 0 { 0.02 } else { 0.0 };
        p.waypoints.push(w);
    }
    p
}

#[cfg(test)]
mod tests {
    #[cfg(target_family = "wasm")]
    use wasm_bindgen_test::wasm_bindgen_test as test;

    use super::*;

    fn sample() -> Program {
        let robot = Robot::paper_arm();
        let mut p = Program::new("demo".into());
        let mut q = robot.home();
        for k in 0..3 {
            q[0] = 0.3 * k as f64;
            let mut w = Waypoint::taught(&robot, &q, format!("P{k}"));
            w.motion = if k % 2 == 0 {
                Motion::Line
            } else {
                Motion::Joint
            };
            w.speed = 0.25 + 0.1 * k as f64;
            w.blend_radius_m = 0.01 * k as f64;
            w.dwell_s = 0.5 * k as f64;
            p.waypoints.push(w);
        }
        p.waypoints[1].name = "a, \"quoted\" name".into();
        p.waypoints[2].q_rad = None;
        p
    }

    #[test]
    fn json_round_trips_and_refuses_other_versions_and_unknown_fields() {
        let p = sample();
        let back = Program::from_json(&p.to_json()).expect("round trip");
        assert_eq!(back, p);
        let text = p.to_json().replace("\"version\": 1", "\"version\": 7");
        assert!(matches!(
            Program::from_json(&text),
            Err(ProgramFileError::Version { found: 7, .. })
        ));
        let text = p
            .to_json()
            .replacen("\"speed\"", "\"sped\": 1, \"speed\"", 1);
        assert!(matches!(
            Program::from_json(&text),
            Err(ProgramFileError::Parse { .. })
        ));
        // Left-out settings take their defaults.
        let minimal = r#"{"version":1,"waypoints":[{"position_m":[0.5,0,0.4]}]}"#;
        let p = Program::from_json(minimal).expect("minimal");
        assert_eq!(p.waypoints[0].motion, Motion::Joint);
        assert_eq!(p.waypoints[0].speed, 0.5);
        assert!(p.waypoints[0].q_rad.is_none());
    }

    #[test]
    fn csv_round_trips_exactly_with_quoted_names_and_left_out_joints() {
        let p = sample();
        let csv = p.to_csv(4);
        assert!(csv.starts_with("name,motion,speed,blend_radius_m,dwell_s,x_m,y_m,z_m,q1_rad"));
        assert_eq!(csv.lines().count(), 4);
        let back = Program::from_csv(&csv, "demo".into()).expect("round trip");
        assert_eq!(back, p);
        assert!(matches!(
            Program::from_csv("x,y\n", "bad".into()),
            Err(ProgramFileError::Csv { line: 1, .. })
        ));
        let broken = csv.replacen(",line,", ",arc,", 1);
        assert!(matches!(
            Program::from_csv(&broken, "bad".into()),
            Err(ProgramFileError::Csv { line: 2, .. })
        ));
    }
}
