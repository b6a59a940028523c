//! A waypoint moved by dragging its ghost's tool, with the same spring as the live arm: the
//! ghost is an arm of its own under a controller like the live one (its parameters, its
//! safety envelope, its configuration optimization), started at rest at the waypoint's
//! joints. Every tick the spring pulls the ghost's tool toward the cursor and the controller
//! moves it as it would move the arm, within every limit; the waypoint takes the joints the
//! ghost has come to. A point out of reach pulls the ghost as far as the arm goes, as it
//! would pull the arm.

use dragteach_core::{Controller, JointVector};
use glam::DVec3;

use crate::drag::{SpringParams, spring_force};
use crate::schedule::TickSchedule;

/// A ghost being dragged.
#[derive(Debug, Clone)]
pub(super) struct GhostDrag {
    index: usize,
    controller: Controller,
    schedule: TickSchedule,
    t_s: f64,
    q: JointVector,
    target_m: DVec3,
}

impl GhostDrag {
    /// The ghost of waypoint `index` at its joints `q`, under `controller` (a fresh one, like
    /// the live arm's), ticked on `schedule`; its tool pulled toward `target_m`.
    pub(super) fn new(
        index: usize,
        mut controller: Controller,
        schedule: TickSchedule,
        q: JointVector,
        target_m: DVec3,
    ) -> Self {
        controller.sync_to(&q);
        Self {
            index,
            controller,
            schedule,
            t_s: 0.0,
            q,
            target_m,
        }
    }

    /// The waypoint dragged.
    pub(super) fn index(&self) -> usize {
        self.index
    }

    /// The ghost's joints.
    pub(super) fn q(&self) -> &JointVector {
        &self.q
    }

    /// Where the spring pulls the ghost's tool to (ignored when not finite).
    pub(super) fn pull_to(&mut self, target_m: DVec3) {
        if target_m.is_finite() {
            self.target_m = target_m;
        }
    }

    /// Runs the ticks `elapsed_s` of wall time owes, the spring's pull the ghost's sensor
    /// every tick; returns how many ran.
    pub(super) fn advance(&mut self, elapsed_s: f64, spring: &SpringParams) -> u32 {
        let n = self.schedule.advance(elapsed_s);
        let dt = self.schedule.period_s();
        for _ in 0..n {
            self.t_s += dt;
            let p = self.controller.robot().fk(&self.q);
            let force = spring_force(self.target_m - DVec3::new(p.x, p.y, p.z), spring);
            // The spring's force is finite and within its cap: never refused.
            let _ = self
                .controller
                .set_wrench(force.to_array(), [0.0; 3], self.t_s);
            // The ghost is where it is commanded: no arm lags behind it.
            let q = self.q;
            self.q = self.controller.tick(self.t_s, &q).q_command;
        }
        n
    }
}
