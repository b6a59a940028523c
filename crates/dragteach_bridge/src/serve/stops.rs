//! What the control loop stops besides the controller's own faults: a replay whose client no
//! longer keeps it alive, and a quick stop the arm does not carry out. Plain data, fixed
//! size: the loop calls these every tick without allocating.

use dragteach_core::{JointVector, Robot};

/// Why the loop ended a replay.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReplayStop {
    /// The controlling client sent no `virtual_force` (its keep-alive) within the deadman.
    Deadman,
    /// The force sensor faulted, or its samples went stale.
    Sensor,
    /// A push past `replay_stop_force_n`: the controller stopped tracking and holds.
    Pushed,
    /// The e-stop.
    EStop,
}

/// The loop's watch over a replay (the tracking targets the teach player sends), and over a
/// program's run (which the loop plays itself: it begins with [`ReplayGuard::begin`]).
///
/// A replay starts with its first target after a `Track(None)`; from then on the controlling
/// client must keep it alive within the deadman, and the sensor must stay good. When the
/// loop stops a replay, later targets are refused until the player acknowledges with
/// `Track(None)` (as the controller does after a push), so a player that has not yet seen
/// the stop cannot start the arm again.
#[derive(Debug, Clone, Copy, Default)]
pub struct ReplayGuard {
    active: bool,
    started_s: f64,
    stopped: Option<ReplayStop>,
}

impl ReplayGuard {
    /// Whether a `Track` command goes on to the controller. `None` (the player stops) always
    /// does and clears a stop.
    pub fn admit(&mut self, target: Option<[f64; 3]>, t_s: f64) -> bool {
        match target {
            None => {
                self.active = false;
                self.stopped = None;
                true
            }
            Some(_) if self.stopped.is_some() => false,
            Some(_) => {
                if !self.active {
                    self.begin(t_s);
                }
                true
            }
        }
    }

    /// Starts watching a motion at `t_s` (a program's run: it has no targets to admit); a
    /// stop latched before is cleared.
    pub fn begin(&mut self, t_s: f64) {
        self.active = true;
        self.started_s = t_s;
        self.stopped = None;
    }

    /// Checks a running replay at `t_s`: the client's last keep-alive arrived at
    /// `alive_s`. The reason to stop it now, if any (it is then latched).
    pub fn check(
        &mut self,
        t_s: f64,
        alive_s: f64,
        deadman_s: f64,
        sensor_ok: bool,
    ) -> Option<ReplayStop> {
        if !self.active {
            return None;
        }
        let why = if !sensor_ok {
            ReplayStop::Sensor
        } else if t_s - alive_s.max(self.started_s) > deadman_s {
            ReplayStop::Deadman
        } else {
            return None;
        };
        self.stop(why);
        Some(why)
    }

    /// Stops a running replay for `why` (latched until `Track(None)`); false when none runs.
    pub fn stop(&mut self, why: ReplayStop) -> bool {
        let was = self.active;
        if was {
            self.active = false;
            self.stopped = Some(why);
        }
        was
    }

    /// True while a replay runs.
    pub fn active(&self) -> bool {
        self.active
    }

    /// Why the last replay was stopped, until the player acknowledges.
    pub fn stopped(&self) -> Option<ReplayStop> {
        self.stopped
    }
}

/// A joint that moved less than this fraction of its velocity limit over
/// [`REST_WINDOW_S`] is at rest.
const REST_FRACTION: f64 = 0.02;
/// Window over which rest is judged, s.
const REST_WINDOW_S: f64 = 0.02;
/// Time a quick stop gets beyond twice the arm's own stopping time, s.
const STOP_SLACK_S: f64 = 0.2;

/// Watches a quick stop: the arm must come to rest (and leave "operation enabled") within
/// twice the time the robot needs to stop from full speed at its acceleration limits, plus
/// `STOP_SLACK_S` (0.2 s). Otherwise the quick stop failed and the loop escalates.
#[derive(Debug, Clone, Copy)]
pub struct QuickStopWatch {
    dof: usize,
    max_velocity: JointVector,
    allowed_s: f64,
    since_s: Option<f64>,
    window_q: Option<JointVector>,
    window_s: f64,
}

impl QuickStopWatch {
    /// For a robot: its stopping time is max(v / a) over the joints.
    pub fn new(robot: &Robot) -> Self {
        let stop_s = (0..robot.dof())
            .map(|i| robot.max_velocity()[i] / robot.max_acceleration()[i])
            .fold(0.0, f64::max);
        Self {
            dof: robot.dof(),
            max_velocity: *robot.max_velocity(),
            allowed_s: 2.0 * stop_s + STOP_SLACK_S,
            since_s: None,
            window_q: None,
            window_s: 0.0,
        }
    }

    /// A quick stop was sent at `t_s`.
    pub fn start(&mut self, t_s: f64) {
        if self.since_s.is_none() {
            self.since_s = Some(t_s);
            self.window_q = None;
        }
    }

    /// Forgets the quick stop (reset, or it was escalated).
    pub fn clear(&mut self) {
        self.since_s = None;
        self.window_q = None;
    }

    /// Takes this tick's measured joints (`None` when the arm gave none) and whether the arm
    /// still reports "operation enabled". True when the quick stop has failed: the time is
    /// up and the arm is still moving, unmeasured or enabled. Once the arm is seen at rest
    /// and no longer enabled, the watch ends.
    pub fn failed(&mut self, t_s: f64, measured: Option<&JointVector>, enabled: bool) -> bool {
        let Some(since) = self.since_s else {
            return false;
        };
        if let Some(q) = measured {
            match self.window_q {
                None => {
                    self.window_q = Some(*q);
                    self.window_s = t_s;
                }
                Some(start) if t_s - self.window_s >= REST_WINDOW_S => {
                    let span = t_s - self.window_s;
                    let resting = (0..self.dof).all(|i| {
                        (q[i] - start[i]).abs() <= REST_FRACTION * self.max_velocity[i] * span
                    });
                    if resting && !enabled {
                        self.clear();
                        return false;
                    }
                    self.window_q = Some(*q);
                    self.window_s = t_s;
                }
                Some(_) => {}
            }
        }
        if t_s - since > self.allowed_s {
            self.clear();
            return true;
        }
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_replay_lives_on_keep_alives_and_stays_stopped_until_acknowledged() {
        let mut g = ReplayGuard::default();
        assert!(g.admit(Some([0.0; 3]), 10.0));
        assert!(g.active());
        // Started at 10.0 with no keep-alive before: the start counts as one.
        assert_eq!(g.check(10.2, f64::NEG_INFINITY, 0.25, true), None);
        assert_eq!(g.check(10.4, 10.3, 0.25, true), None);
        assert_eq!(
            g.check(10.6, 10.3, 0.25, true),
            Some(ReplayStop::Deadman),
            "no keep-alive for 0.3 s"
        );
        assert!(!g.active());
        // Later targets are refused until the player acknowledges.
        assert!(!g.admit(Some([0.1, 0.0, 0.0]), 10.7));
        assert_eq!(g.check(20.0, 10.3, 0.25, true), None);
        assert_eq!(g.stopped(), Some(ReplayStop::Deadman));
        assert!(g.admit(None, 10.8));
        assert_eq!(g.stopped(), None);
        // A new replay; the sensor faults.
        assert!(g.admit(Some([0.0; 3]), 11.0));
        assert_eq!(g.check(11.01, 11.0, 0.25, false), Some(ReplayStop::Sensor));
        assert!(!g.stop(ReplayStop::EStop), "nothing runs any more");
        assert_eq!(g.stopped(), Some(ReplayStop::Sensor));
    }

    #[test]
    fn a_quick_stop_the_arm_does_not_carry_out_fails_in_time() {
        let robot = Robot::paper_arm();
        let mut w = QuickStopWatch::new(&robot);
        // 2 rad/s at 10 rad/s²: 0.2 s to stop; allowed 0.6 s.
        let mut q = robot.home();
        w.start(1.0);
        let mut failed_at = None;
        for k in 0..1000 {
            let t = 1.0 + f64::from(k) * 1e-3;
            q[0] += 1.0e-3; // 1 rad/s, on and on
            if w.failed(t, Some(&q), false) {
                failed_at = Some(t);
                break;
            }
        }
        let at = failed_at.expect("the runaway is caught");
        assert!((1.59..1.62).contains(&at), "{at}");
        // An arm that stops at once passes, and the watch ends.
        let mut w = QuickStopWatch::new(&robot);
        w.start(0.0);
        for k in 0..1000 {
            let t = f64::from(k) * 1e-3;
            assert!(!w.failed(t, Some(&q), false));
        }
        // An arm that reports nothing, or stays enabled, fails.
        let mut w = QuickStopWatch::new(&robot);
        w.start(0.0);
        assert!(!(0..600).any(|k| w.failed(f64::from(k) * 1e-3, None, false)));
        assert!(w.failed(0.601, None, false));
        let mut w = QuickStopWatch::new(&robot);
        w.start(0.0);
        assert!((0..700).any(|k| w.failed(f64::from(k) * 1e-3, Some(&q), true)));
    }
}
