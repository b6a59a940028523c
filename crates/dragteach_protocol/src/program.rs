//! Teach programs on the wire: the program a client uploads (`upload_program`), the commands
//! that run it (`program`), and the run's status in `state`. The program's form is the one
//! `docs/teach.md` describes for saved programs; these are the protocol's own types,
//! converted to and from `dragteach_teach`'s at the edge.

use serde::{Deserialize, Serialize};

/// How a segment moves to its waypoint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "ts", derive(tsify::Tsify))]
#[serde(rename_all = "snake_case")]
pub enum ProgramMotion {
    /// Every joint moves in proportion (a straight line in joint space).
    #[default]
    Joint,
    /// The tool moves on a straight line, the configuration along the taught self-motion.
    Line,
}

impl From<dragteach_teach::Motion> for ProgramMotion {
    fn from(m: dragteach_teach::Motion) -> Self {
        match m {
            dragteach_teach::Motion::Joint => ProgramMotion::Joint,
            dragteach_teach::Motion::Line => ProgramMotion::Line,
        }
    }
}

impl From<ProgramMotion> for dragteach_teach::Motion {
    fn from(m: ProgramMotion) -> Self {
        match m {
            ProgramMotion::Joint => dragteach_teach::Motion::Joint,
            ProgramMotion::Line => dragteach_teach::Motion::Line,
        }
    }
}

/// Which part of a refused program an issue is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "ts", derive(tsify::Tsify))]
#[serde(rename_all = "snake_case")]
pub enum ProgramPart {
    /// The program as a whole.
    Program,
    /// The waypoint itself.
    Point,
    /// The segment that arrives at the waypoint (for the first: the run's approach).
    Segment,
}

impl From<dragteach_teach::Part> for ProgramPart {
    fn from(p: dragteach_teach::Part) -> Self {
        match p {
            dragteach_teach::Part::Program => ProgramPart::Program,
            dragteach_teach::Part::Point => ProgramPart::Point,
            dragteach_teach::Part::Segment => ProgramPart::Segment,
        }
    }
}

impl From<ProgramPart> for dragteach_teach::Part {
    fn from(p: ProgramPart) -> Self {
        match p {
            ProgramPart::Program => dragteach_teach::Part::Program,
            ProgramPart::Point => dragteach_teach::Part::Point,
            ProgramPart::Segment => dragteach_teach::Part::Segment,
        }
    }
}

/// One issue of a program the bridge refused (`error.issues`, with `rejected_program`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "ts", derive(tsify::Tsify))]
pub struct ProgramIssue {
    /// The waypoint, from 0.
    pub waypoint: usize,
    /// The waypoint itself, the segment arriving at it, or the whole program.
    pub part: ProgramPart,
    /// What is wrong, for programs: the check's name of the problem (`unreachable`,
    /// `out_of_limits`, `in_zone`, `singular`, `braking`, …; a name a client does not know
    /// is still an issue).
    pub kind: String,
    /// The same, in words.
    pub message: String,
}

impl From<&dragteach_teach::Issue> for ProgramIssue {
    fn from(i: &dragteach_teach::Issue) -> Self {
        // The problem's tag, as its JSON names it.
        let kind = serde_json::to_value(&i.problem)
            .ok()
            .and_then(|v| v.get("kind")?.as_str().map(str::to_string))
            .unwrap_or_default();
        Self {
            waypoint: i.waypoint,
            part: i.part.into(),
            kind,
            message: i.message.clone(),
        }
    }
}

impl From<&ProgramIssue> for dragteach_teach::Issue {
    fn from(i: &ProgramIssue) -> Self {
        Self {
            waypoint: i.waypoint,
            part: i.part.into(),
            problem: dragteach_teach::Problem::Reported {
                reason: i.message.clone(),
            },
            message: i.message.clone(),
        }
    }
}

fn default_speed() -> f64 {
    0.5
}

/// One taught point and the segment that arrives at it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "ts", derive(tsify::Tsify))]
#[serde(deny_unknown_fields)]
pub struct Waypoint {
    /// A name for the list.
    #[serde(default)]
    pub name: String,
    /// The joints as taught, radians; `null`: solved from `position_m` by the bridge.
    #[serde(default)]
    pub q_rad: Option<Vec<f64>>,
    /// The tool point, base frame, metres.
    pub position_m: [f64; 3],
    /// How the segment arriving here moves.
    #[serde(default)]
    pub motion: ProgramMotion,
    /// The segment's speed, a fraction of the joint speed limits and the tool speed cap.
    #[serde(default = "default_speed")]
    pub speed: f64,
    /// How far from this waypoint the path may round the corner, metres (0: stop here).
    #[serde(default)]
    pub blend_radius_m: f64,
    /// How long the arm rests here, seconds.
    #[serde(default)]
    pub dwell_s: f64,
}

crate::convert_both_ways!(Waypoint, dragteach_teach::Waypoint, {
    name, q_rad, position_m, speed, blend_radius_m, dwell_s
}; { motion });

/// A teach program: waypoints in order, with the version of its form.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "ts", derive(tsify::Tsify))]
#[serde(deny_unknown_fields)]
pub struct Program {
    /// The program form's version (`dragteach_teach::PROGRAM_VERSION`, 1).
    pub version: u32,
    /// A name for the list.
    #[serde(default)]
    pub name: String,
    /// The waypoints.
    pub waypoints: Vec<Waypoint>,
}

impl From<dragteach_teach::Program> for Program {
    fn from(p: dragteach_teach::Program) -> Self {
        Self {
            version: p.version,
            name: p.name,
            waypoints: p.waypoints.into_iter().map(Waypoint::from).collect(),
        }
    }
}

impl From<Program> for dragteach_teach::Program {
    fn from(p: Program) -> Self {
        Self {
            version: p.version,
            name: p.name,
            waypoints: p.waypoints.into_iter().map(Into::into).collect(),
        }
    }
}

/// What to do with the uploaded program.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "ts", derive(tsify::Tsify))]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum ProgramAction {
    /// Run it from wherever the arm is (a soft approach to the first waypoint first).
    Run,
    /// Slow down to rest on the path.
    Pause,
    /// Go on after a pause or a step.
    Resume,
    /// Run on to the next waypoint and pause there.
    Step,
    /// End the run; the arm comes to rest and goes back to guiding.
    Stop,
    /// Change the speed override (`speed_override`) of the run.
    SetOverride,
}

/// Where a program's run is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "ts", derive(tsify::Tsify))]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum ProgramPhase {
    /// Moving from where the arm was to the first waypoint.
    Approaching,
    /// Playing the program.
    Running,
    /// Slowing down to a pause, or to the stop of a step.
    Pausing,
    /// At rest on the path.
    Paused,
    /// At the last waypoint.
    Done,
    /// Ended before its end (see `stopped`).
    Stopped,
}

impl From<dragteach_teach::RunPhase> for ProgramPhase {
    fn from(p: dragteach_teach::RunPhase) -> Self {
        use dragteach_teach::RunPhase as R;
        match p {
            R::Approaching => Self::Approaching,
            R::Running => Self::Running,
            R::Pausing => Self::Pausing,
            R::Paused => Self::Paused,
            R::Done => Self::Done,
            R::Stopped => Self::Stopped,
        }
    }
}

/// Why a run ended before its end.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "ts", derive(tsify::Tsify))]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum ProgramStop {
    /// A push past `replay_stop_force_n`.
    Pushed,
    /// The e-stop.
    EStop,
    /// A fault held the arm.
    Fault,
    /// The controlling client stopped keeping it alive, or left.
    Deadman,
    /// The force sensor faulted or went stale.
    Sensor,
    /// A client's `stop` (or `reset`).
    Client,
}

impl From<dragteach_teach::StopReason> for ProgramStop {
    fn from(r: dragteach_teach::StopReason) -> Self {
        use dragteach_teach::StopReason as S;
        match r {
            S::Pushed => Self::Pushed,
            S::EStop => Self::EStop,
            _ => Self::Fault,
        }
    }
}

/// A run's progress.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "ts", derive(tsify::Tsify))]
pub struct ProgramRunStatus {
    /// Where it is.
    pub phase: ProgramPhase,
    /// Why it stopped, once stopped.
    pub stopped: Option<ProgramStop>,
    /// Time into the program (after the approach), s.
    pub time_s: f64,
    /// The program's length at full speed, s.
    pub duration_s: f64,
    /// The waypoint it is moving to (or at), from 0.
    pub waypoint: usize,
    /// The speed override in force.
    pub speed_override: f64,
}

/// The uploaded program and its run, in `state`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "ts", derive(tsify::Tsify))]
pub struct ProgramStatus {
    /// The program's name.
    pub name: String,
    /// Its waypoints.
    pub waypoints: usize,
    /// Its length at full speed, after the approach, s.
    pub duration_s: f64,
    /// The run, once one started (the last one's end shows until the next).
    pub run: Option<ProgramRunStatus>,
}
