//! The program being taught on the page: a [`Program`] of `dragteach_teach` (its JSON is the
//! teach crate's, docs/teach.md), the waypoint selected in the list and the 3D view, and the
//! last check's outcome. Every edit is checked before it is made: a bad value (out of its
//! range, not finite) or a broken file is refused with the reason and the program stays as it
//! was.

use dragteach_core::{JointVector, Robot};
use dragteach_teach::program::{
    MAX_BLEND_RADIUS_M, MAX_DWELL_S, MAX_WAYPOINTS, SEGMENT_SPEED_RANGE,
};
use dragteach_teach::{CheckContext, Issue, Motion, Plan, Program, ProgramFileError, Waypoint};
use serde::{Deserialize, Serialize};

/// Why an edit of the program was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ProgramEditError {
    /// No waypoint at that index.
    #[error("there is no waypoint {index} (the program has {count})")]
    NoWaypoint {
        /// Asked for, from 0.
        index: usize,
        /// How many there are.
        count: usize,
    },
    /// A setting outside its range, or not a finite number.
    #[error("{field} = {value} is outside {min}..={max}")]
    Setting {
        /// The field.
        field: &'static str,
        /// The value given.
        value: f64,
        /// Its lowest.
        min: f64,
        /// Its highest.
        max: f64,
    },
    /// The program is full.
    #[error("a program holds at most {max} waypoints")]
    Full {
        /// The most.
        max: usize,
    },
    /// Joints that are not finite or not this robot's (or not known yet).
    #[error("the joints are not a configuration of this robot")]
    Joints,
    /// A waypoint dragged where the arm cannot reach with its elbow.
    #[error("the arm cannot reach there keeping the waypoint's elbow")]
    Unreachable,
    /// A program file that could not be read (the program in the page is unchanged).
    #[error(transparent)]
    File(#[from] ProgramFileError),
    /// A program whose joints are for another robot.
    #[error("waypoint {waypoint} has {got} joint values; this robot has {expected}")]
    JointCount {
        /// The waypoint, from 1.
        waypoint: usize,
        /// How many it has.
        got: usize,
        /// How many the robot has.
        expected: usize,
    },
}

/// The settings of the segment arriving at a waypoint, as the panel edits them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(target_family = "wasm", derive(tsify::Tsify))]
#[serde(deny_unknown_fields)]
pub struct SegmentSettings {
    /// Joint or straight-line motion.
    pub motion: Motion,
    /// A fraction of the joint speed limits and the tool speed cap.
    pub speed: f64,
    /// How far from the waypoint the corner may be rounded, metres.
    pub blend_radius_m: f64,
    /// How long the arm rests at the waypoint, seconds.
    pub dwell_s: f64,
}

impl Default for SegmentSettings {
    /// A taught waypoint's: a joint motion at half speed, stopping there.
    fn default() -> Self {
        Self {
            motion: Motion::Joint,
            speed: 0.5,
            blend_radius_m: 0.0,
            dwell_s: 0.0,
        }
    }
}

impl SegmentSettings {
    /// The settings of `w`.
    pub fn of(w: &Waypoint) -> Self {
        Self {
            motion: w.motion,
            speed: w.speed,
            blend_radius_m: w.blend_radius_m,
            dwell_s: w.dwell_s,
        }
    }

    /// Refuses a value out of its range or not finite, naming the field.
    pub fn validate(&self) -> Result<(), ProgramEditError> {
        let ranges = [
            (
                "speed",
                self.speed,
                SEGMENT_SPEED_RANGE.0,
                SEGMENT_SPEED_RANGE.1,
            ),
            (
                "blend_radius_m",
                self.blend_radius_m,
                0.0,
                MAX_BLEND_RADIUS_M,
            ),
            ("dwell_s", self.dwell_s, 0.0, MAX_DWELL_S),
        ];
        for (field, value, min, max) in ranges {
            if !(value.is_finite() && (min..=max).contains(&value)) {
                return Err(ProgramEditError::Setting {
                    field,
                    value,
                    min,
                    max,
                });
            }
        }
        Ok(())
    }
}

/// What the last check said.
#[derive(Debug, Clone)]
pub enum Checked {
    /// Not checked since the last edit.
    Stale,
    /// Refused, with every issue.
    Refused(Vec<Issue>),
    /// Accepted and timed.
    Planned(Box<Plan>),
}

/// The program, the selection and the last check.
#[derive(Debug, Clone)]
pub struct ProgramEditor {
    program: Program,
    selected: Option<usize>,
    checked: Checked,
    revision: u32,
}

impl Default for ProgramEditor {
    fn default() -> Self {
        Self {
            program: Program::new("program".into()),
            selected: None,
            checked: Checked::Stale,
            revision: 0,
        }
    }
}

impl ProgramEditor {
    /// The program.
    pub fn program(&self) -> &Program {
        &self.program
    }

    /// The waypoint selected, from 0.
    pub fn selected(&self) -> Option<usize> {
        self.selected
    }

    /// Counts every change (edits, loads, checks), so the page redraws its list only when
    /// something changed.
    pub fn revision(&self) -> u32 {
        self.revision
    }

    /// What the last check said.
    pub fn checked(&self) -> &Checked {
        &self.checked
    }

    /// The plan of the last check, when it passed and nothing changed since.
    pub fn plan(&self) -> Option<&Plan> {
        match &self.checked {
            Checked::Planned(p) => Some(p),
            _ => None,
        }
    }

    fn changed(&mut self) {
        self.checked = Checked::Stale;
        self.revision = self.revision.wrapping_add(1);
    }

    fn index(&self, index: usize) -> Result<usize, ProgramEditError> {
        if index < self.program.waypoints.len() {
            Ok(index)
        } else {
            Err(ProgramEditError::NoWaypoint {
                index,
                count: self.program.waypoints.len(),
            })
        }
    }

    /// Adds the arm's pose `q` (the joints and the tool point they give) as a waypoint after
    /// the selected one (at the end when none is), arriving by a joint motion at half speed,
    /// and selects it. Returns its index.
    pub fn add(&mut self, robot: &Robot, q: &JointVector) -> Result<usize, ProgramEditError> {
        if self.program.waypoints.len() >= MAX_WAYPOINTS {
            return Err(ProgramEditError::Full { max: MAX_WAYPOINTS });
        }
        if !(0..robot.dof()).all(|i| q[i].is_finite()) {
            return Err(ProgramEditError::Joints);
        }
        let name = self.fresh_name();
        let at = self
            .selected
            .map_or(self.program.waypoints.len(), |s| s + 1);
        self.program
            .waypoints
            .insert(at, Waypoint::taught(robot, q, name));
        self.selected = Some(at);
        self.changed();
        Ok(at)
    }

    /// `P<n>` for the lowest `n` no waypoint is named.
    fn fresh_name(&self) -> String {
        (1..)
            .map(|n| format!("P{n}"))
            .find(|name| self.program.waypoints.iter().all(|w| &w.name != name))
            .unwrap_or_default()
    }

    /// Selects a waypoint (`None`: none).
    pub fn select(&mut self, index: Option<usize>) -> Result<(), ProgramEditError> {
        if let Some(i) = index {
            self.index(i)?;
        }
        if self.selected != index {
            self.selected = index;
            self.revision = self.revision.wrapping_add(1);
        }
        Ok(())
    }

    /// Deletes a waypoint; the selection moves to the one before it.
    pub fn remove(&mut self, index: usize) -> Result<(), ProgramEditError> {
        let i = self.index(index)?;
        self.program.waypoints.remove(i);
        self.selected = match self.selected {
            Some(s) if s > i => Some(s - 1),
            Some(s) if s == i => i
                .checked_sub(1)
                .or((!self.program.waypoints.is_empty()).then_some(0)),
            s => s,
        };
        self.changed();
        Ok(())
    }

    /// Copies a waypoint to just after itself and selects the copy.
    pub fn duplicate(&mut self, index: usize) -> Result<usize, ProgramEditError> {
        let i = self.index(index)?;
        if self.program.waypoints.len() >= MAX_WAYPOINTS {
            return Err(ProgramEditError::Full { max: MAX_WAYPOINTS });
        }
        let mut copy = self.program.waypoints[i].clone();
        copy.name = self.fresh_name();
        self.program.waypoints.insert(i + 1, copy);
        self.selected = Some(i + 1);
        self.changed();
        Ok(i + 1)
    }

    /// Moves a waypoint to another place in the list (the selection follows it).
    pub fn reorder(&mut self, from: usize, to: usize) -> Result<(), ProgramEditError> {
        let from = self.index(from)?;
        let to = self.index(to)?;
        let w = self.program.waypoints.remove(from);
        self.program.waypoints.insert(to, w);
        self.selected = Some(to);
        self.changed();
        Ok(())
    }

    /// Renames a waypoint.
    pub fn rename(&mut self, index: usize, name: String) -> Result<(), ProgramEditError> {
        let i = self.index(index)?;
        self.program.waypoints[i].name = name;
        self.changed();
        Ok(())
    }

    /// Sets the segment arriving at a waypoint, after checking every value.
    pub fn set_settings(
        &mut self,
        index: usize,
        settings: SegmentSettings,
    ) -> Result<(), ProgramEditError> {
        let i = self.index(index)?;
        settings.validate()?;
        let w = &mut self.program.waypoints[i];
        w.motion = settings.motion;
        w.speed = settings.speed;
        w.blend_radius_m = settings.blend_radius_m;
        w.dwell_s = settings.dwell_s;
        self.changed();
        Ok(())
    }

    /// Moves a waypoint to the configuration `q` (its tool point follows).
    pub fn set_joints(
        &mut self,
        robot: &Robot,
        index: usize,
        q: &JointVector,
    ) -> Result<(), ProgramEditError> {
        let i = self.index(index)?;
        if !(0..robot.dof()).all(|k| q[k].is_finite()) {
            return Err(ProgramEditError::Joints);
        }
        let p = robot.fk(q);
        let w = &mut self.program.waypoints[i];
        w.q_rad = Some(robot.to_vec(q));
        w.position_m = [p.x, p.y, p.z];
        self.changed();
        Ok(())
    }

    /// The joints of a waypoint: as taught, or as the last plan solved them.
    pub fn joints(&self, robot: &Robot, index: usize) -> Option<JointVector> {
        let w = self.program.waypoints.get(index)?;
        match &w.q_rad {
            Some(q) => robot.joints_from_slice(q).ok(),
            None => self.plan().and_then(|p| p.joints.get(index).copied()),
        }
    }

    /// Replaces the program by a saved one (JSON, docs/teach.md) for a robot of `dof` joints.
    /// A file that cannot be read, or whose joints are another robot's, is refused and the
    /// program stays as it was.
    pub fn load_json(&mut self, text: &str, dof: usize) -> Result<(), ProgramEditError> {
        let program = Program::from_json(text)?;
        for (k, w) in program.waypoints.iter().enumerate() {
            if let Some(q) = &w.q_rad
                && q.len() != dof
            {
                return Err(ProgramEditError::JointCount {
                    waypoint: k + 1,
                    got: q.len(),
                    expected: dof,
                });
            }
        }
        self.program = program;
        self.selected = None;
        self.changed();
        Ok(())
    }

    /// Empties the program.
    pub fn clear(&mut self) {
        self.program.waypoints.clear();
        self.selected = None;
        self.changed();
    }

    /// Keeps `issues`, found by another check (a bridge's), as the outcome.
    pub fn refused(&mut self, issues: Vec<Issue>) {
        self.checked = Checked::Refused(issues);
        self.revision = self.revision.wrapping_add(1);
    }

    /// Checks and times the program; keeps the outcome.
    pub fn check(&mut self, cx: &CheckContext<'_>) -> &Checked {
        self.checked = match dragteach_teach::plan(&self.program, cx) {
            Ok(plan) => Checked::Planned(Box::new(plan)),
            Err(report) => Checked::Refused(report.issues),
        };
        self.revision = self.revision.wrapping_add(1);
        &self.checked
    }
}
