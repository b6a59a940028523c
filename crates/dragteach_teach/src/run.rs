//! A program's run: a soft approach from wherever the arm is to the first waypoint, then the
//! planned motion, fed to the controller one joint setpoint a tick
//! ([`dragteach_core::Controller::set_joint_setpoint`]), so that it goes through the
//! controller's safety envelope like every other command, and ends as a replay does on a
//! push past the stop threshold, a fault or the e-stop. Pause, resume, step (to the next
//! waypoint) and the speed override (10 to 100 %) act on the program clock
//! ([`crate::clock`]): the arm slows and stops on its path, jerk-limited.

use dragteach_core::{ControlMode, ControlOutput, JointVector, Robot};
use serde::Serialize;

use crate::check::Plan;
use crate::clock::Clock;
use crate::path::SegmentPath;
use crate::timing::{SegmentPlan, TimedPath, TimingError};

/// The lowest and highest speed override.
pub const OVERRIDE_RANGE: (f64, f64) = (0.1, 1.0);
/// The approach to the first waypoint moves at this fraction of the speed limits.
pub const APPROACH_SPEED: f64 = 0.25;

/// Where a run is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[cfg_attr(feature = "ts", derive(tsify::Tsify))]
#[serde(rename_all = "snake_case")]
pub enum RunPhase {
    /// Moving from where the arm was to the first waypoint.
    Approaching,
    /// Playing the program.
    Running,
    /// Slowing down to a pause, or to the stop of a step.
    Pausing,
    /// At rest on the path; resume or step goes on.
    Paused,
    /// At the last waypoint.
    Done,
    /// Ended before its end (see [`StopReason`]).
    Stopped,
}

/// Why a run ended before its end.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[cfg_attr(feature = "ts", derive(tsify::Tsify))]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// A push past the controller's stop threshold (a hand, an obstacle).
    Pushed,
    /// The emergency stop.
    EStop,
    /// A fault held the arm (a stale sensor, a bad measurement, an external fault).
    Fault,
}

/// A run's progress, for the page.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[cfg_attr(feature = "ts", derive(tsify::Tsify))]
pub struct RunStatus {
    /// Where it is.
    pub phase: RunPhase,
    /// Why it stopped, once stopped.
    pub stopped: Option<StopReason>,
    /// Time into the program (after the approach), s.
    pub time_s: f64,
    /// The program's length at full speed, s.
    pub duration_s: f64,
    /// The waypoint it is moving to (or at), from 0.
    pub waypoint: usize,
    /// The speed override in force.
    pub speed_override: f64,
    /// The clock's rate now (0 paused, up to the override).
    pub rate: f64,
}

/// A run refused or a command to it refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum RunError {
    /// A speed override outside [`OVERRIDE_RANGE`].
    #[error("speed override {value} is outside {min}..={max}")]
    Override {
        /// Asked for.
        value: f64,
        /// Lowest.
        min: f64,
        /// Highest.
        max: f64,
    },
    /// The start is not a configuration of the plan's robot.
    #[error("the arm's joints are not finite")]
    Start,
    /// The approach could not be timed.
    #[error(transparent)]
    Timing(#[from] TimingError),
}

/// A program being run. See the module docs.
#[derive(Debug, Clone)]
pub struct ProgramRun {
    path: TimedPath,
    approach_s: f64,
    clock: Clock,
    cursor: usize,
    speed_override: f64,
    paused: bool,
    ended: Option<RunPhase>,
    stopped: Option<StopReason>,
    sent: bool,
}

impl ProgramRun {
    /// A run of `plan` from the joint command `from` (where the arm is), at `speed_override`.
    pub fn start(
        plan: &Plan,
        robot: &Robot,
        from: &JointVector,
        speed_override: f64,
    ) -> Result<Self, RunError> {
        check_override(speed_override)?;
        if !(0..robot.dof()).all(|i| from[i].is_finite()) {
            return Err(RunError::Start);
        }
        let approach = SegmentPlan {
            path: SegmentPath::joint(robot, from, &plan.path.start()),
            speed: APPROACH_SPEED,
            blend_radius_m: 0.0,
            dwell_s: 0.0,
        };
        let path = plan
            .path
            .with_approach(robot, approach, &plan.limits)
            .map_err(RunError::Timing)?;
        let approach_s = path.arrivals_s().get(1).copied().unwrap_or(0.0);
        let mut clock = Clock::new(plan.limits.clock(robot.dof()));
        clock.set_rate(speed_override);
        Ok(Self {
            path,
            approach_s,
            clock,
            cursor: 0,
            speed_override,
            paused: false,
            ended: None,
            stopped: None,
            sent: false,
        })
    }

    /// Advances by `dt_s` with the controller's last output; the setpoint to give it this
    /// tick, or `None` once the run has ended (clear the controller's stream then).
    /// Allocation-free.
    pub fn advance(&mut self, dt_s: f64, out: &ControlOutput) -> Option<JointVector> {
        if self.ended.is_some() {
            return None;
        }
        if self.sent {
            let reason = if out.mode == ControlMode::EStopped {
                Some(StopReason::EStop)
            } else if out.faults.pushed {
                Some(StopReason::Pushed)
            } else if out.mode != ControlMode::Moving {
                Some(StopReason::Fault)
            } else {
                None
            };
            if let Some(reason) = reason {
                self.clock.halt();
                self.stopped = Some(reason);
                self.ended = Some(RunPhase::Stopped);
                return None;
            }
        }
        let c = self.clock.advance(dt_s);
        let end = self.path.duration_s();
        let state = self.path.state_at(c.tau_s.min(end), &mut self.cursor);
        if c.tau_s >= end {
            self.ended = Some(RunPhase::Done);
        }
        self.sent = true;
        Some(state.q)
    }

    /// Slows the arm to rest on its path.
    pub fn pause(&mut self) {
        if self.ended.is_none() {
            self.paused = true;
            self.clock.set_rate(0.0);
        }
    }

    /// Goes on at the speed override.
    pub fn resume(&mut self) {
        if self.ended.is_none() {
            self.paused = false;
            self.clock.set_rate(self.speed_override);
        }
    }

    /// Runs on to the next waypoint and pauses there (where it is too near to stop at in
    /// time, at the one after).
    pub fn step(&mut self) {
        if self.ended.is_some() {
            return;
        }
        let now = self.clock.state().tau_s;
        self.paused = true;
        // No list of the arrivals ahead: a step is a command of the 1 kHz loop.
        for &a in self.path.arrivals_s() {
            if a > now + 1e-6 && self.clock.stop_at(a, self.speed_override) {
                return;
            }
        }
        self.clock.set_rate(0.0);
    }

    /// Changes the speed override (within [`OVERRIDE_RANGE`]); a paused run stays paused.
    pub fn set_override(&mut self, speed_override: f64) -> Result<(), RunError> {
        check_override(speed_override)?;
        self.speed_override = speed_override;
        if !self.paused && self.ended.is_none() {
            self.clock.set_rate(speed_override);
        }
        Ok(())
    }

    /// The run's progress.
    pub fn status(&self) -> RunStatus {
        let c = self.clock.state();
        let phase = match self.ended {
            Some(p) => p,
            None if self.paused && self.clock.is_changing() => RunPhase::Pausing,
            None if self.paused && c.rate.abs() < 1e-9 => RunPhase::Paused,
            None if c.tau_s < self.approach_s => RunPhase::Approaching,
            None => RunPhase::Running,
        };
        let arrivals = self.path.arrivals_s();
        // arrivals[1] is the first waypoint's (the approach's end).
        let waypoint = arrivals
            .iter()
            .skip(1)
            .position(|a| *a >= c.tau_s - 1e-9)
            .unwrap_or(arrivals.len().saturating_sub(2));
        RunStatus {
            phase,
            stopped: self.stopped,
            time_s: (c.tau_s - self.approach_s).max(0.0),
            duration_s: self.path.duration_s() - self.approach_s,
            waypoint,
            speed_override: self.speed_override,
            rate: c.rate,
        }
    }

    /// True once the run has ended (done or stopped).
    pub fn is_over(&self) -> bool {
        self.ended.is_some()
    }

    /// The timed motion played, the approach first.
    pub fn path(&self) -> &TimedPath {
        &self.path
    }
}

fn check_override(value: f64) -> Result<(), RunError> {
    let (min, max) = OVERRIDE_RANGE;
    if value.is_finite() && (min..=max).contains(&value) {
        Ok(())
    } else {
        Err(RunError::Override { value, min, max })
    }
}
