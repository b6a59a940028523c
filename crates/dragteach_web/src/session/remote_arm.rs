//! A bridge's arm, followed: its latest `state`, the envelope's activity it reports, the
//! start of its replay on its clock. No tick runs on the page while it is shown.

use dragteach_protocol::{BridgeState, Mode, TeachState};

use super::takes::Takes;
use super::{ArmFigures, ShownArm};
use crate::activity::{Activity, ActivityNow};
use crate::state::ReplayState;
use dragteach_teach::ReplayPhase;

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
