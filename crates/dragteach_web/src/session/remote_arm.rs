//! A bridge's arm, followed: its latest `state`, the envelope's activity it reports, the
//! start of its replay on its clock. No tick runs on the page while it is shown.

use dragteach_protocol::{BridgeState, Mode, ProgramPhase, ProgramStop, TeachState};

use super::takes::Takes;
use super::{ArmFigures, ShownArm};
use crate::activity::{Activity, ActivityNow};
use crate::state::ReplayState;
use dragteach_teach::{ReplayPhase, RunPhase, RunStatus, StopReason};

/// The bridge's arm as it last reported itself.
#[derive(Debug, Clone)]
pub struct RemoteArm {
    state: BridgeState,
    replay_since_s: Option<f64>,
    activity: Activity,
}

impl RemoteArm {
    /// The bridge's arm, first seen in `state`.
    pub fn new(state: BridgeState) -> Self {
        let mut arm = Self {
            state: state.clone(),
            replay_since_s: None,
            activity: Activity::default(),
        };
        arm.follow(state);
        arm
    }

    /// A newer state of the bridge's arm.
    pub fn follow(&mut self, state: BridgeState) {
        self.activity.note(
            state.bound.iter().map(String::as_str),
            state.optimizing,
            state.sliding,
            state.t_s,
        );
        self.replay_since_s = match state.teach.state {
            TeachState::Replaying => Some(self.replay_since_s.unwrap_or(state.t_s)),
            _ => None,
        };
        self.state = state;
    }

    /// The latest state.
    pub fn state(&self) -> &BridgeState {
        &self.state
    }

    /// The bridge's program run, as the page's own run reports itself.
    pub fn run_status(&self) -> Option<RunStatus> {
        let run = self.state.program.as_ref()?.run?;
        let phase = match run.phase {
            ProgramPhase::Approaching => RunPhase::Approaching,
            ProgramPhase::Running => RunPhase::Running,
            ProgramPhase::Pausing => RunPhase::Pausing,
            ProgramPhase::Paused => RunPhase::Paused,
            ProgramPhase::Done => RunPhase::Done,
            _ => RunPhase::Stopped,
        };
        // The page's reasons are fewer: the deadman and the sensor are faults to it, and
        // a client's stop is no fault at all.
        let stopped = run.stopped.and_then(|why| match why {
            ProgramStop::Pushed => Some(StopReason::Pushed),
            ProgramStop::EStop => Some(StopReason::EStop),
            ProgramStop::Client => None,
            _ => Some(StopReason::Fault),
        });
        let moving = matches!(phase, RunPhase::Approaching | RunPhase::Running);
        Some(RunStatus {
            phase,
            stopped,
            time_s: run.time_s,
            duration_s: run.duration_s,
            waypoint: run.waypoint,
            speed_override: run.speed_override,
            rate: if moving { run.speed_override } else { 0.0 },
        })
    }

    /// True while the bridge runs a program (paused included).
    pub fn is_running_program(&self) -> bool {
        self.run_status()
            .is_some_and(|r| !matches!(r.phase, RunPhase::Done | RunPhase::Stopped))
    }

    /// Seconds since the bridge's replay started, while it runs.
    pub fn replay_s(&self) -> Option<f64> {
        self.replay_since_s.map(|since| self.state.t_s - since)
    }
}

impl ShownArm for RemoteArm {
    fn clock_s(&self) -> f64 {
        self.state.t_s
    }

    fn activity(&self) -> ActivityNow {
        self.activity.at(self.state.t_s)
    }

    fn figures(&self) -> ArmFigures {
        let r = &self.state;
        ArmFigures {
            position_m: r.position_m,
            reference_m: r.reference_m,
            force_raw_n: r.force_raw_n,
            force_n: r.force_n,
            speed_m_per_s: r.velocity_m_per_s.iter().map(|v| v * v).sum::<f64>().sqrt(),
            w: r.w,
            mode: r.mode,
            faults: r.faults,
            estopped: r.mode == Mode::EStopped,
        }
    }

    fn recorded_samples(&self, _takes: &Takes) -> Option<usize> {
        (self.state.teach.state == TeachState::Recording).then_some(self.state.teach.samples)
    }

    fn replay(&self, _takes: &Takes) -> Option<ReplayState> {
        let teach = &self.state.teach;
        (teach.state == TeachState::Replaying).then(|| ReplayState {
            phase: ReplayPhase::Playing,
            time_s: match self.replay_s() {
                Some(t) if teach.duration_s > 0.0 => t % teach.duration_s,
                _ => 0.0,
            },
            duration_s: teach.duration_s,
        })
    }
}
