//! The page's local loop, free of browser code: the core controller and the simulated arm,
//! ticked at the controller's period; the drag spring as the force sensor; teach recording
//! and replay. Everything the page does to the arm goes through here.
//!
//! Connected to a bridge, the session *follows* it instead ([`Session::follow_remote`]):
//! the arm shown is the bridge's, no local tick runs, and the spring's force is what the page
//! sends as the virtual force.

use dragteach_core::{
    AdmittanceParams, ControlOutput, Controller, JointVector, ParamError, Robot, SimArm,
};
use dragteach_protocol::{State as RemoteState, TeachState};
use glam::{DVec3, Vec3};

use crate::drag::{Grab, SpringError, SpringParams, spring_force};
use crate::schedule::TickSchedule;
use crate::teach::{Player, Recorder, Recording, ReplayPhase, TeachError};

/// At most this many ticks per animation frame (100 ms of simulated time).
pub const MAX_TICKS_PER_FRAME: u32 = 100;
/// Teach samples are kept this often, seconds.
pub const RECORD_INTERVAL_S: f64 = 0.01;
/// The grab handle is picked within this multiple of its drawn radius (easier to hit).
pub const PICK_RADIUS_SCALE: f32 = 1.5;
/// The move to home uses at most this fraction of each joint's velocity limit.
pub const HOME_VELOCITY_FRACTION: f64 = 0.5;
/// The move to home takes at least this long, seconds.
pub const HOME_MIN_DURATION_S: f64 = 0.5;

/// A joint-space move to home (as a robot's "move to home" does) with a minimum-jerk profile:
/// every joint starts and ends at rest and they all arrive together.
#[derive(Debug, Clone, PartialEq)]
struct HomeMove {
    from: JointVector,
    to: JointVector,
    duration_s: f64,
    elapsed_s: f64,
}

impl HomeMove {
    fn new(robot: &Robot, from: JointVector, to: JointVector) -> Self {
        // The minimum-jerk profile peaks at 15/8 of the mean speed.
        let mut duration_s = HOME_MIN_DURATION_S;
        for i in 0..robot.dof() {
            let v = HOME_VELOCITY_FRACTION * robot.max_velocity()[i];
            if v > 0.0 {
                duration_s = duration_s.max(1.875 * (to[i] - from[i]).abs() / v);
            }
        }
        Self {
            from,
            to,
            duration_s,
            elapsed_s: 0.0,
        }
    }

    /// Advances by `dt_s`; returns the joint command then.
    fn step(&mut self, dt_s: f64) -> JointVector {
        self.elapsed_s += dt_s;
        let tau = (self.elapsed_s / self.duration_s).min(1.0);
        let s = tau * tau * tau * (10.0 + tau * (-15.0 + 6.0 * tau));
        self.from + (self.to - self.from) * s
    }

    fn done(&self) -> bool {
        self.elapsed_s >= self.duration_s
    }

    /// Time past the profile's end, seconds.
    fn overtime_s(&self) -> f64 {
        (self.elapsed_s - self.duration_s).max(0.0)
    }
}

/// Why the session refused a request.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SessionError {
    /// Controller parameters refused by the core.
    #[error(transparent)]
    Params(#[from] ParamError),
    /// Spring parameters out of range.
    #[error(transparent)]
    Spring(#[from] SpringError),
    /// A recording or replay request refused.
    #[error(transparent)]
    Teach(#[from] TeachError),
    /// Replay asked for with nothing recorded or loaded.
    #[error("nothing to replay: record or load a recording first")]
    NothingToReplay,
    /// Stop asked for while not recording.
    #[error("not recording")]
    NotRecording,
    /// A request that the e-stop forbids.
    #[error("the emergency stop is latched: reset first")]
    EStopped,
}

/// The simulated arm under its controller, driven by the mouse's spring.
#[derive(Debug, Clone)]
pub struct Session {
    controller: Controller,
    arm: SimArm,
    schedule: TickSchedule,
    t_s: f64,
    spring: SpringParams,
    grab: Option<Grab>,
    force_n: DVec3,
    handle_radius_m: f32,
    recorder: Option<Recorder>,
    player: Option<Player>,
    recording: Option<Recording>,
    ticks_last_frame: u32,
    remote: Option<RemoteState>,
    remote_replay_since_s: Option<f64>,
    home_move: Option<HomeMove>,
}

impl Session {
    /// A session for `robot` at its home pose with the given controller parameters.
    pub fn new(robot: Robot, params: AdmittanceParams) -> Result<Self, SessionError> {
        let home = robot.home();
        let arm = SimArm::new(&robot, home);
        let period_s = params.period_s;
        // The renderer decides how big it draws the handle; pick with the same size.
        let handle_radius_m = dragteach_render::scene_for_robot(&robot, &home, None)
            .handle
            .map_or(0.03, |h| h.radius_m);
        let mut controller = Controller::new(robot, params)?;
        controller.sync_to(&home);
        Ok(Self {
            controller,
            arm,
            schedule: TickSchedule::new(period_s, MAX_TICKS_PER_FRAME),
            t_s: 0.0,
            spring: SpringParams::default(),
            grab: None,
            force_n: DVec3::ZERO,
            handle_radius_m,
            recorder: None,
            player: None,
            recording: None,
            ticks_last_frame: 0,
            remote: None,
            remote_replay_since_s: None,
            home_move: None,
        })
    }

    /// The robot.
    pub fn robot(&self) -> &Robot {
        self.controller.robot()
    }

    /// The controller (read only).
    pub fn controller(&self) -> &Controller {
        &self.controller
    }

    /// The last tick's output.
    pub fn output(&self) -> &ControlOutput {
        self.controller.output()
    }

    /// The simulated arm's measured joints.
    pub fn q(&self) -> &dragteach_core::JointVector {
        self.arm.q()
    }

    /// Simulated time, seconds.
    pub fn time_s(&self) -> f64 {
        self.t_s
    }

    /// Ticks run by the last [`Session::advance`].
    pub fn ticks_last_frame(&self) -> u32 {
        self.ticks_last_frame
    }

    /// The tick schedule.
    pub fn schedule(&self) -> &TickSchedule {
        &self.schedule
    }

    /// The end effector where the arm is, world (base) frame.
    pub fn ee_m(&self) -> Vec3 {
        let p = self.controller.robot().fk(self.arm.q());
        Vec3::new(p.x as f32, p.y as f32, p.z as f32)
    }

    /// The drawn radius of the grab handle.
    pub fn handle_radius_m(&self) -> f32 {
        self.handle_radius_m
    }

    /// The spring force applied in the last tick, newtons.
    pub fn hand_force_n(&self) -> DVec3 {
        self.force_n
    }

    /// The drag in progress.
    pub fn grab(&self) -> Option<&Grab> {
        self.grab.as_ref()
    }

    /// Runs as many ticks as `elapsed_s` of wall time requires (capped); returns how many.
    /// Following a bridge, no tick runs: only the spring's force is updated.
    pub fn advance(&mut self, elapsed_s: f64) -> u32 {
        if self.remote.is_some() {
            if elapsed_s.is_finite() && elapsed_s > 0.0 {
                self.t_s += elapsed_s.min(f64::from(MAX_TICKS_PER_FRAME) * 1e-3);
            }
            let ee = self.ee_m().as_dvec3();
            self.force_n = match &self.grab {
                Some(grab) => spring_force(grab.stretch_m(ee), &self.spring),
                None => DVec3::ZERO,
            };
            self.ticks_last_frame = 0;
            return 0;
        }
        let n = self.schedule.advance(elapsed_s);
        for _ in 0..n {
            self.tick();
        }
        self.ticks_last_frame = n;
        n
    }

    /// Runs exactly `n` ticks, whatever the wall clock (tests and benchmarks).
    pub fn run_ticks(&mut self, n: u32) {
        for _ in 0..n {
            self.tick();
        }
    }

    fn tick(&mut self) {
        let dt = self.schedule.period_s();
        self.t_s += dt;
        if let Some(homing) = &mut self.home_move {
            // The arm follows the move; the controller stays synchronized to it, at rest,
            // so guiding resumes from wherever the move ends or is interrupted.
            let q_command = homing.step(dt);
            self.arm.step(&q_command, dt);
            // Done once the arm has settled at home (it lags its command a little), or
            // half a second after the profile ended, whatever the arm does.
            let settled = (*self.arm.q() - q_command).amax() < 1e-5;
            let done = homing.done() && (settled || homing.overtime_s() > 0.5);
            self.force_n = DVec3::ZERO;
            let _ = self.controller.set_force([0.0; 3], self.t_s);
            self.controller.sync_to(self.arm.q());
            let q_measured = *self.arm.q();
            self.controller.tick(self.t_s, &q_measured);
            if done {
                self.home_move = None;
            }
            return;
        }
        let measured = self.output().position_m;
        let ee = DVec3::new(measured.x, measured.y, measured.z);
        if let Some(player) = &mut self.player {
            let target = player.advance(dt, [ee.x, ee.y, ee.z]);
            self.controller.set_tracking_target(target);
            if target.is_none() {
                self.player = None;
            }
        }
        self.force_n = match (&self.grab, &self.player) {
            (Some(grab), None) => spring_force(grab.stretch_m(ee), &self.spring),
            _ => DVec3::ZERO,
        };
        // The spring is the sensor: a sample every tick, zero when released. A force that is
        // not finite cannot come out of spring_force, but the controller would refuse it
        // and hold the arm.
        let _ = self.controller.set_force(self.force_n.to_array(), self.t_s);
        let q_measured = *self.arm.q();
        let q_command = self.controller.tick(self.t_s, &q_measured).q_command;
        self.arm.step(&q_command, dt);
        if let Some(recorder) = &mut self.recorder {
            let out = self.controller.output();
            let dof = self.controller.robot().dof();
            let p = out.position_m;
            let f = out.force_n;
            recorder.offer(
                self.t_s,
                &q_measured.as_slice()[..dof],
                [p.x, p.y, p.z],
                [f.x, f.y, f.z],
            );
        }
    }

    /// Follows a bridge's arm: shows its joints (when they fit this robot and are finite),
    /// stops the local loop, and records the bridge's path when recording, on the bridge's
    /// clock (every state is offered, however seldom the page draws). A replay or home move
    /// in progress locally ends, and so does a local recording's clock.
    pub fn follow_remote(&mut self, state: RemoteState) {
        if self.remote.is_none() {
            self.player = None;
            self.home_move = None;
            self.controller.set_tracking_target(None);
            if self.recorder.is_some() {
                self.recorder = Some(Recorder::start(state.t_s, RECORD_INTERVAL_S));
            }
        }
        let robot = self.controller.robot();
        let finite = state.q_rad.iter().all(|v| v.is_finite());
        if let Ok(q) = robot.joints_from_slice(&state.q_rad)
            && finite
        {
            self.arm.set_q(q);
        }
        if let Some(recorder) = &mut self.recorder
            && finite
            && state.q_rad.len() == robot.dof()
        {
            recorder.offer(state.t_s, &state.q_rad, state.position_m, state.force_n);
        }
        self.remote_replay_since_s = match state.teach.state {
            TeachState::Replaying => Some(self.remote_replay_since_s.unwrap_or(state.t_s)),
            _ => None,
        };
        self.remote = Some(state);
    }

    /// Seconds since the bridge's replay started, while it runs.
    pub fn remote_replay_s(&self) -> Option<f64> {
        let since = self.remote_replay_since_s?;
        self.remote.as_ref().map(|r| r.t_s - since)
    }

    /// The bridge's latest state while following one.
    pub fn remote(&self) -> Option<&RemoteState> {
        self.remote.as_ref()
    }

    /// Stops following the bridge: the local loop takes over where the bridge's arm was,
    /// at rest.
    pub fn leave_remote(&mut self) {
        if self.remote.take().is_some() {
            self.grab = None;
            self.force_n = DVec3::ZERO;
            self.schedule = TickSchedule::new(self.schedule.period_s(), MAX_TICKS_PER_FRAME);
            self.controller.sync_to(self.arm.q());
        }
    }

    /// Tries to grab the end effector with a cursor ray (unit `dir`); `view_dir` is the
    /// camera's viewing direction. Returns whether the ray hit the handle. Grabbing stops a
    /// replay: the hand takes over.
    pub fn grab_start(&mut self, origin: Vec3, dir: Vec3, view_dir: Vec3) -> bool {
        let ee = self.ee_m();
        let radius = self.handle_radius_m * PICK_RADIUS_SCALE;
        let Some(t) = dragteach_render::ray_sphere_hit(origin, dir, ee, radius) else {
            return false;
        };
        self.stop_replay();
        self.home_move = None;
        self.grab = Some(Grab::start(origin, dir, t, ee, view_dir));
        true
    }

    /// Moves the hand along a new cursor ray.
    pub fn grab_move(&mut self, origin: Vec3, dir: Vec3) {
        if let Some(grab) = &mut self.grab {
            grab.move_to(origin, dir);
        }
    }

    /// Moves the drag plane by `steps` wheel steps away from the camera (negative: closer).
    pub fn grab_depth(&mut self, steps: f32) {
        let step = self.spring.depth_step_m as f32;
        if let Some(grab) = &mut self.grab {
            grab.push_depth(steps * step);
        }
    }

    /// Lets go: the force drops to zero on the next tick and the arm comes to rest.
    pub fn grab_end(&mut self) {
        self.grab = None;
    }

    /// Replaces the controller parameters (blended in by the controller). Refused as a whole.
    pub fn set_params(&mut self, params: AdmittanceParams) -> Result<(), SessionError> {
        self.controller.set_params(params)?;
        Ok(())
    }

    /// Replaces the spring parameters.
    pub fn set_spring(&mut self, spring: SpringParams) -> Result<(), SessionError> {
        spring.validate()?;
        self.spring = spring;
        Ok(())
    }

    /// The spring parameters.
    pub fn spring(&self) -> &SpringParams {
        &self.spring
    }

    /// Emergency stop: the controller latches it; the drag and any replay end.
    pub fn estop(&mut self) {
        self.controller.estop();
        self.home_move = None;
        self.grab = None;
        self.stop_replay();
    }

    /// Clears the e-stop and faults; the controller re-synchronizes to the arm.
    pub fn reset(&mut self) {
        self.grab = None;
        self.stop_replay();
        self.controller.reset();
        self.controller.sync_to(self.arm.q());
    }

    /// Drives the simulated arm home: a joint-space move with a minimum-jerk profile at up
    /// to half the joint velocity limits. A grab, a replay or the e-stop interrupts it;
    /// refused while the e-stop is latched.
    pub fn home(&mut self) -> Result<(), SessionError> {
        if self.controller.is_estopped() {
            return Err(SessionError::EStopped);
        }
        self.grab = None;
        self.stop_replay();
        let robot = self.controller.robot();
        self.home_move = Some(HomeMove::new(robot, *self.arm.q(), robot.home()));
        Ok(())
    }

    /// True while the arm is driven home.
    pub fn is_homing(&self) -> bool {
        self.home_move.is_some()
    }

    /// Starts recording (replaces a recording in progress): on this page's clock, or on the
    /// bridge's while following one.
    pub fn record_start(&mut self) {
        let now_s = self.remote.as_ref().map_or(self.t_s, |r| r.t_s);
        self.recorder = Some(Recorder::start(now_s, RECORD_INTERVAL_S));
    }

    /// True while recording.
    pub fn is_recording(&self) -> bool {
        self.recorder.is_some()
    }

    /// Samples in the recording in progress.
    pub fn recording_len(&self) -> usize {
        self.recorder.as_ref().map_or(0, Recorder::len)
    }

    /// Stops recording; the result becomes the current recording when it is valid.
    pub fn record_stop(&mut self, name: String) -> Result<&Recording, SessionError> {
        let recorder = self.recorder.take().ok_or(SessionError::NotRecording)?;
        let rec = recorder.finish(name);
        rec.validate(self.robot().dof())?;
        Ok(self.recording.insert(rec))
    }

    /// The current recording.
    pub fn recording(&self) -> Option<&Recording> {
        self.recording.as_ref()
    }

    /// Makes `json` the current recording, after checking it.
    pub fn load_recording(&mut self, json: &str) -> Result<&Recording, SessionError> {
        let rec = Recording::from_json(json, self.robot().dof())?;
        Ok(self.recording.insert(rec))
    }

    /// Trims the idle time off the current recording.
    pub fn trim_recording(&mut self) -> Result<&Recording, SessionError> {
        let rec = self
            .recording
            .as_ref()
            .ok_or(SessionError::NothingToReplay)?;
        let trimmed = rec.trimmed(0.005, 0.25);
        trimmed.validate(self.robot().dof())?;
        Ok(self.recording.insert(trimmed))
    }

    /// Replays the current recording through the controller's tracking target, at `speed`
    /// (0.25 to 2), looping or not. Ends a drag and a recording in progress.
    pub fn replay_start(&mut self, speed: f64, looping: bool) -> Result<(), SessionError> {
        if self.controller.is_estopped() {
            return Err(SessionError::EStopped);
        }
        let rec = self
            .recording
            .clone()
            .ok_or(SessionError::NothingToReplay)?;
        let player = Player::new(rec, speed, looping)?;
        self.home_move = None;
        self.grab = None;
        self.recorder = None;
        self.player = Some(player);
        Ok(())
    }

    /// Changes the speed or looping of the replay in progress.
    pub fn replay_adjust(&mut self, speed: f64, looping: bool) -> Result<(), SessionError> {
        if let Some(p) = &mut self.player {
            p.set_speed(speed)?;
            p.set_looping(looping);
        }
        Ok(())
    }

    /// Stops a replay; the arm stays where it is and guiding resumes.
    pub fn stop_replay(&mut self) {
        self.player = None;
        self.controller.set_tracking_target(None);
    }

    /// The replay's phase and time in the recording, when one runs.
    pub fn replay(&self) -> Option<(ReplayPhase, f64)> {
        self.player.as_ref().map(|p| (p.phase(), p.time_s()))
    }
}

#[cfg(test)]
mod tests {
    #[cfg(target_family = "wasm")]
    use wasm_bindgen_test::wasm_bindgen_test as test;

    use super::*;
    use dragteach_core::{ControlMode, objective};

    fn session(optimize: bool) -> Session {
        let params = AdmittanceParams {
            optimize,
            ..AdmittanceParams::default()
        };
        Session::new(Robot::paper_arm(), params).expect("default parameters are valid")
    }

    /// A press on the end effector seen from `eye`, then the hand moved by `offset_m`.
    fn drag(s: &mut Session, eye: Vec3, offset_m: Vec3) {
        let ee = s.ee_m();
        let view = (ee - eye).normalize();
        assert!(
            s.grab_start(eye, view, view),
            "the ray through the handle grabs it"
        );
        let hand = ee + offset_m;
        s.grab_move(eye, (hand - eye).normalize());
    }

    #[test]
    fn dragging_pulls_the_end_effector_toward_the_hand_and_release_lets_it_rest() {
        let mut s = session(true);
        let start = s.ee_m();
        let eye = start + Vec3::new(0.0, -2.0, 0.0);
        drag(&mut s, eye, Vec3::new(0.1, 0.0, 0.0));
        s.advance(0.05);
        let f = s.hand_force_n();
        assert!(f.x > 15.0 && f.y.abs() < 1.0 && f.z.abs() < 1.0, "{f}");
        for _ in 0..120 {
            s.advance(1.0 / 60.0);
        }
        let moved = s.ee_m() - start;
        assert!(moved.x > 0.07, "followed the hand: {moved}");
        assert!(moved.y.abs() < 0.02 && moved.z.abs() < 0.02, "{moved}");
        s.grab_end();
        for _ in 0..60 {
            s.advance(1.0 / 60.0);
        }
        assert_eq!(s.hand_force_n(), DVec3::ZERO);
        let rest = s.ee_m();
        s.advance(0.1);
        assert!((s.ee_m() - rest).length() < 1e-3, "at rest after release");
        assert_eq!(s.output().mode, ControlMode::Guiding);
    }

    #[test]
    fn a_ray_beside_the_handle_grabs_nothing() {
        let mut s = session(true);
        let ee = s.ee_m();
        let eye = ee + Vec3::new(0.0, -2.0, 0.0);
        let beside = (ee + Vec3::new(0.2, 0.0, 0.0) - eye).normalize();
        assert!(!s.grab_start(eye, beside, (ee - eye).normalize()));
        assert!(s.grab().is_none());
    }

    #[test]
    fn configuration_optimization_keeps_w_lower_over_the_same_drag() {
        let mut mean_w = [0.0; 2];
        for (k, optimize) in [true, false].into_iter().enumerate() {
            let mut s = session(optimize);
            let eye = s.ee_m() + Vec3::new(0.0, -2.0, 0.0);
            drag(&mut s, eye, Vec3::new(0.1, 0.0, 0.0));
            let mut sum = 0.0;
            for _ in 0..180 {
                s.advance(1.0 / 60.0);
                assert!(s.robot().within_limits(s.q()));
                sum += objective::w(s.robot(), s.q());
            }
            mean_w[k] = sum / 180.0;
        }
        assert!(
            mean_w[0] < mean_w[1],
            "W on {} vs off {}",
            mean_w[0],
            mean_w[1]
        );
    }

    #[test]
    fn the_estop_stops_the_drag_and_reset_resumes_without_a_jump() {
        let mut s = session(true);
        let eye = s.ee_m() + Vec3::new(0.0, -2.0, 0.0);
        drag(&mut s, eye, Vec3::new(0.1, 0.0, 0.0));
        s.advance(0.2);
        s.estop();
        assert!(s.grab().is_none());
        s.advance(0.1);
        let held = s.ee_m();
        s.advance(0.5);
        assert!((s.ee_m() - held).length() < 1e-3);
        assert_eq!(s.output().mode, ControlMode::EStopped);
        assert_eq!(s.replay_start(1.0, false), Err(SessionError::EStopped));
        s.reset();
        s.advance(0.1);
        assert!((s.ee_m() - held).length() < 1e-3, "no jump on reset");
    }

    #[test]
    fn a_replay_passes_near_the_recorded_points() {
        let mut s = session(true);
        let eye = s.ee_m() + Vec3::new(0.0, -2.0, 0.0);
        s.record_start();
        drag(&mut s, eye, Vec3::new(0.1, 0.0, 0.05));
        for _ in 0..90 {
            s.advance(1.0 / 60.0);
        }
        s.grab_end();
        s.advance(0.3);
        let rec = s.record_stop("t".into()).expect("valid recording").clone();
        assert!(rec.samples.len() > 100);
        s.trim_recording().expect("trimmable");
        s.home().expect("not e-stopped");
        s.replay_start(1.0, false).expect("a recording exists");
        let mut visited = Vec::new();
        for _ in 0..600 {
            s.advance(1.0 / 60.0);
            visited.push(s.ee_m());
            if s.replay().is_none() {
                break;
            }
        }
        assert!(s.replay().is_none(), "the replay ended");
        for sample in rec.samples.iter().step_by(10) {
            let p = Vec3::from_array(sample.position_m.map(|v| v as f32));
            let nearest = visited
                .iter()
                .map(|v| (*v - p).length())
                .fold(f32::INFINITY, f32::min);
            assert!(nearest < 0.01, "{p} missed by {nearest}");
        }
    }

    #[test]
    fn bad_parameters_are_refused_and_the_old_ones_stay() {
        let mut s = session(true);
        let bad = AdmittanceParams {
            kp_per_s: f64::NAN,
            ..AdmittanceParams::default()
        };
        assert!(matches!(s.set_params(bad), Err(SessionError::Params(_))));
        assert!(s.controller().params().kp_per_s.is_finite());
        let spring = SpringParams {
            max_force_n: f64::INFINITY,
            ..SpringParams::default()
        };
        assert!(s.set_spring(spring).is_err());
        assert!(s.load_recording("not json").is_err());
        assert!(s.recording().is_none());
    }

    /// A bridge's state with the arm at `q` and the end effector where FK puts it.
    fn remote_state(s: &Session, t_s: f64, q: [f64; 4]) -> RemoteState {
        let jq = s.robot().joints_from_slice(&q).expect("4 joints");
        let p = s.robot().fk(&jq);
        let json = format!(
            r#"{{"t_s":{t_s},"tick":1,"q_rad":{q:?},"q_command_rad":{q:?},
            "position_m":[{},{},{}],"reference_m":[{},{},{}],"velocity_m_per_s":[0,0,0],
            "force_n":[0,0,0],"force_raw_n":[0,0,0],"virtual_force_n":[0,0,0],"w":1.0,
            "mode":"guiding","faults":{{"stale_force":false,"non_finite_force":false,
            "bad_joint_measurement":false,"sensor":false,"watchdog":false,"arm":false}},
            "sensor":{{"rate_hz":40,"samples":1,"errors":0,"fault":null,"force_n":[0,0,0]}},
            "loop_stats":{{"cycles":1,"jitter_p50_us":0,"jitter_p99_us":0,"jitter_max_us":0,
            "jitter_max_total_us":0,"missed_cycles":0,"overruns_2ms":0,"tick_cost_p50_us":0,
            "tick_cost_p99_us":0,"tick_cost_max_us":0}},
            "teach":{{"state":"idle","samples":0,"duration_s":0}},"controller":1}}"#,
            p.x, p.y, p.z, p.x, p.y, p.z
        );
        serde_json::from_str(&json).expect("a state message")
    }

    #[test]
    fn following_a_bridge_shows_its_arm_runs_no_ticks_and_the_spring_is_the_virtual_force() {
        let mut s = session(true);
        let q = [0.3, 0.6, -0.4, -1.0];
        s.follow_remote(remote_state(&s, 1.0, q));
        assert_eq!(&s.q().as_slice()[..4], &q);
        let shown = s.ee_m();
        let eye = shown + Vec3::new(0.0, -2.0, 0.0);
        drag(&mut s, eye, Vec3::new(0.0, 0.0, 0.05));
        assert_eq!(s.advance(0.1), 0, "no local tick while following");
        assert_eq!(
            &s.q().as_slice()[..4],
            &q,
            "the arm moves only with the bridge"
        );
        let f = s.hand_force_n();
        assert!(
            f.z > 5.0 && f.x.abs() < 0.5,
            "the pull goes to the bridge: {f}"
        );
        // Joints that are not finite or of the wrong count are not shown.
        let mut bad = remote_state(&s, 1.1, q);
        bad.q_rad[1] = f64::NAN;
        s.follow_remote(bad);
        let mut short = remote_state(&s, 1.2, q);
        short.q_rad.pop();
        s.follow_remote(short);
        assert_eq!(&s.q().as_slice()[..4], &q);
    }

    #[test]
    fn recording_while_following_keeps_the_bridges_path_and_leaving_resumes_locally_at_rest() {
        let mut s = session(true);
        s.follow_remote(remote_state(&s, 1.0, [0.0, 0.8, -0.5, -1.2]));
        s.record_start();
        // States every 5 ms of the bridge's clock, the page's frames ten times slower: the
        // recording keeps one per 10 ms of the bridge's clock all the same.
        for i in 1..=50 {
            let a = f64::from(i) * 0.004;
            if i % 10 == 0 {
                s.advance(0.05);
            }
            s.follow_remote(remote_state(
                &s,
                1.0 + f64::from(i) * 0.005,
                [a, 0.8, -0.5, -1.2],
            ));
        }
        let rec = s
            .record_stop("bridge take".into())
            .expect("a valid recording");
        assert!(rec.samples.len() >= 24, "{} samples", rec.samples.len());
        let span = rec.samples.last().map_or(0.0, |l| l.t_s) - rec.samples[0].t_s;
        assert!(
            (span - 0.24).abs() < 0.011,
            "spans {span} s of the bridge's clock"
        );
        let last = rec.samples.last().expect("samples");
        assert!((last.q_rad[0] - 0.196).abs() < 0.01, "{:?}", last.q_rad);
        s.leave_remote();
        assert!(s.remote().is_none());
        let at = s.ee_m();
        s.advance(0.2);
        assert!(s.ticks_last_frame() > 0, "the local loop runs again");
        assert!(
            (s.ee_m() - at).length() < 1e-3,
            "no jump when the local loop takes over"
        );
    }

    #[test]
    fn home_drives_the_arm_there_smoothly_within_the_velocity_limits() {
        let mut s = session(true);
        let home = s.robot().home();
        let eye = s.ee_m() + Vec3::new(0.0, -2.0, 0.0);
        drag(&mut s, eye, Vec3::new(0.1, 0.0, 0.05));
        for _ in 0..90 {
            s.advance(1.0 / 60.0);
        }
        s.grab_end();
        s.advance(0.2);
        let away = (*s.q() - home).amax();
        assert!(away > 0.05, "dragged away from home first ({away} rad)");
        s.home().expect("not e-stopped");
        let dof = s.robot().dof();
        let limit = *s.robot().max_velocity();
        let mut last = *s.q();
        let mut steps = 0;
        while s.is_homing() {
            s.run_ticks(1);
            let q = *s.q();
            for i in 0..dof {
                let v = (q[i] - last[i]).abs() / 1e-3;
                assert!(v <= limit[i] + 1e-9, "joint {i} at {v} rad/s");
            }
            last = q;
            steps += 1;
            assert!(steps < 20_000, "the move ends");
        }
        assert!(steps >= 500, "a move, not a jump: {steps} ticks");
        assert!((*s.q() - home).amax() < 1e-4, "at home: {:?}", s.q());
        assert_eq!(s.output().mode, ControlMode::Guiding);
        // Guiding resumes from home without a jump (the optimization may then turn the
        // redundant joints, keeping the end effector where it is).
        let at = s.ee_m();
        s.advance(0.3);
        assert!(
            (s.ee_m() - at).length() < 1e-3,
            "moved {}",
            (s.ee_m() - at).length()
        );
        // Refused under e-stop; a grab interrupts the move.
        s.estop();
        assert_eq!(s.home(), Err(SessionError::EStopped));
        s.reset();
        drag(&mut s, eye, Vec3::new(0.1, 0.0, 0.0));
        s.advance(0.3);
        s.grab_end();
        s.home().expect("not e-stopped");
        s.advance(0.05);
        let eye = s.ee_m() + Vec3::new(0.0, -2.0, 0.0);
        drag(&mut s, eye, Vec3::new(0.0, 0.0, 0.0));
        assert!(!s.is_homing(), "grabbing ends the move");
    }
}
