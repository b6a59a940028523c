//! The page's session, free of browser code: the arm shown (the page's own, [`LocalArm`],
//! or a bridge's, [`RemoteArm`], both read through [`ShownArm`]), the [`Hand`] that drags
//! it, and the recordings ([`Takes`]).
//!
//! Connected to a bridge, the session *follows* it ([`Session::follow_remote`]): the arm
//! shown is the bridge's, no local tick runs, and the hand's pull is what the page sends as
//! the virtual force. Leaving it, the page's own arm takes over where the bridge's was.

mod elbow;
mod ghost;
mod hand;
mod local_arm;
mod program;
#[cfg(test)]
mod program_tests;
mod remote_arm;
mod run_judge;
mod run_trace;
mod takes;
#[cfg(test)]
mod tests;

use dragteach_core::{
    AdmittanceParams, ControlOutput, Controller, MoveError, ParamError, Robot, SafetyConfig,
};
use dragteach_protocol::{BridgeState, Mode, StateFaults};
use glam::{DVec3, Vec3};

pub use hand::{Hand, PICK_RADIUS_SCALE};
pub use local_arm::{LocalArm, MAX_FRAME_TIME_S, MAX_TICKS_PER_FRAME};
pub use program::{Checked, ProgramEditError, ProgramEditor, SegmentSettings};
pub use remote_arm::RemoteArm;
pub use run_judge::{RunJudge, StreamFigures};
pub use run_trace::{ProgramTrace, RunTrace, TracePoint};
pub use takes::{RECORD_INTERVAL_S, Takes};

use crate::activity::ActivityNow;
use crate::drag::{Grab, SpringError, SpringParams};
use crate::state::ReplayState;
use dragteach_teach::{
    CheckContext, ProgramReport, ProgramRun, Recording, ReplayPhase, RunError, RunStatus,
    TeachError,
};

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
    /// A joint move (Home) refused by the controller.
    #[error(transparent)]
    Move(MoveError),
    /// An edit of the program refused (the program is unchanged).
    #[error(transparent)]
    Program(#[from] ProgramEditError),
    /// The program did not pass its check.
    #[error(transparent)]
    Refused(#[from] ProgramReport),
    /// A run refused, or a command to it.
    #[error(transparent)]
    Run(#[from] RunError),
    /// A run command with no program running.
    #[error("no program is running")]
    NotRunning,
}

impl From<MoveError> for SessionError {
    fn from(e: MoveError) -> Self {
        match e {
            MoveError::EStopped => SessionError::EStopped,
            e => SessionError::Move(e),
        }
    }
}

/// The figures the page shows of an arm, at one instant.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmFigures {
    /// The end effector, base frame, metres.
    pub position_m: [f64; 3],
    /// The controller's reference point, metres.
    pub reference_m: [f64; 3],
    /// The force the controller was given, newtons.
    pub force_raw_n: [f64; 3],
    /// The force it acted on, newtons.
    pub force_n: [f64; 3],
    /// The end effector's commanded speed, m/s.
    pub speed_m_per_s: f64,
    /// W(q).
    pub w: f64,
    /// The controller's mode.
    pub mode: Mode,
    /// Active faults.
    pub faults: StateFaults,
    /// True while the e-stop is latched.
    pub estopped: bool,
}

/// What the page reads of the arm it shows, whether its own simulation runs it or a
/// bridge does.
pub trait ShownArm {
    /// The arm's clock, seconds (the page's simulated time, or the bridge's).
    fn clock_s(&self) -> f64;
    /// What the safety envelope has been doing, held a moment.
    fn activity(&self) -> ActivityNow;
    /// The figures of the arm now.
    fn figures(&self) -> ArmFigures;
    /// Samples recorded so far, while recording.
    fn recorded_samples(&self, takes: &Takes) -> Option<usize>;
    /// The replay in progress.
    fn replay(&self, takes: &Takes) -> Option<ReplayState>;
}

/// The arm shown, the hand on it and the recordings.
#[derive(Debug, Clone)]
pub struct Session {
    local: LocalArm,
    remote: Option<RemoteArm>,
    hand: Hand,
    takes: Takes,
    program: ProgramEditor,
    /// What the last program run did, against its clock.
    trace: RunTrace,
    /// The selected waypoint's elbow choices, worked out once a program revision; held
    /// while its elbow is slid.
    elbow: Option<elbow::ElbowChoices>,
    /// True while the elbow is slid.
    sliding_elbow: bool,
    /// The waypoint's ghost being dragged, if one is.
    ghost: Option<ghost::GhostDrag>,
}

impl Session {
    /// A session for `robot` at its home pose with the given controller parameters, under
    /// the default safety configuration (the same ceilings as the bridge's default).
    pub fn new(robot: Robot, params: AdmittanceParams) -> Result<Self, SessionError> {
        Self::with_safety(robot, params, SafetyConfig::default())
    }

    /// A session under a safety configuration (a bridge's, from its `hello`): `params`
    /// must lie within its ceilings and floors.
    pub fn with_safety(
        robot: Robot,
        params: AdmittanceParams,
        safety: SafetyConfig,
    ) -> Result<Self, SessionError> {
        // The renderer decides how big it draws the handle; pick with the same size.
        let handle_radius_m = dragteach_render::scene_for_robot(&robot, &robot.home(), None)
            .handle
            .map_or(0.03, |h| h.radius_m);
        Ok(Self {
            local: LocalArm::new(robot, params, safety)?,
            remote: None,
            hand: Hand::new(handle_radius_m),
            takes: Takes::default(),
            trace: RunTrace::default(),
            elbow: None,
            sliding_elbow: false,
            program: ProgramEditor::default(),
            ghost: None,
        })
    }

    /// The arm shown: the bridge's while following one, else the page's own.
    pub fn shown(&self) -> &dyn ShownArm {
        match &self.remote {
            Some(remote) => remote,
            None => &self.local,
        }
    }

    /// The robot.
    pub fn robot(&self) -> &Robot {
        self.local.controller().robot()
    }

    /// The page's controller (read only): its parameters and safety configuration are the
    /// bridge's while following one.
    pub fn controller(&self) -> &Controller {
        self.local.controller()
    }

    /// The page's controller's last output.
    pub fn output(&self) -> &ControlOutput {
        self.local.output()
    }

    /// The joints shown.
    pub fn q(&self) -> &dragteach_core::JointVector {
        self.local.q()
    }

    /// The page's simulated time, seconds.
    pub fn time_s(&self) -> f64 {
        self.local.time_s()
    }

    /// Ticks run by the last [`Session::advance`].
    pub fn ticks_last_frame(&self) -> u32 {
        self.local.ticks_last_frame()
    }

    /// The tick schedule.
    pub fn schedule(&self) -> &crate::schedule::TickSchedule {
        self.local.schedule()
    }

    /// The end effector where the arm is shown, world (base) frame.
    pub fn ee_m(&self) -> Vec3 {
        let p = self.robot().fk(self.q());
        Vec3::new(p.x as f32, p.y as f32, p.z as f32)
    }

    /// The hand.
    pub fn hand(&self) -> &Hand {
        &self.hand
    }

    /// The recordings.
    pub fn takes(&self) -> &Takes {
        &self.takes
    }

    /// The drawn radius of the grab handle.
    pub fn handle_radius_m(&self) -> f32 {
        self.hand.handle_radius_m()
    }

    /// The hand's force in the last tick (or frame, following a bridge), newtons.
    pub fn hand_force_n(&self) -> DVec3 {
        self.hand.force_n()
    }

    /// The hand's torque from the rotation ring in the last tick (or frame), N·m.
    pub fn hand_torque_n_m(&self) -> DVec3 {
        self.hand.torque_n_m()
    }

    /// The drag in progress.
    pub fn grab(&self) -> Option<&Grab> {
        self.hand.grabbed()
    }

    /// True when a cursor ray (unit `dir`) meets the grab handle.
    pub fn picks(&self, origin: Vec3, dir: Vec3) -> bool {
        self.hand.pick(origin, dir, self.ee_m()).is_some()
    }

    /// True when the rotation ring is offered: the full pose task, on six joints or more.
    pub fn ring_shown(&self) -> bool {
        self.controller().params().pose_task(self.robot().dof())
    }

    /// True when a cursor ray meets the rotation ring (facing `view_dir`), where it is shown.
    pub fn picks_ring(&self, origin: Vec3, dir: Vec3, view_dir: Vec3) -> bool {
        self.ring_shown()
            && self
                .hand
                .pick_ring(origin, dir, self.ee_m(), view_dir)
                .is_some()
    }

    /// The tool frame's orientation where the arm is shown.
    pub fn tool_rotation(&self) -> glam::DMat3 {
        glam_rotation(&self.robot().tool_rotation(self.q()))
    }

    /// Runs as many ticks as `elapsed_s` of wall time requires (capped); returns how many.
    /// Following a bridge, no tick runs: only the hand's pull is updated.
    pub fn advance(&mut self, elapsed_s: f64) -> u32 {
        self.advance_ghost(elapsed_s);
        if self.remote.is_some() {
            self.local.idle(elapsed_s);
            let ee = self.ee_m().as_dvec3();
            self.hand.pull(ee);
            let r = self.tool_rotation();
            self.hand.twist(r);
            return 0;
        }
        let ticks = self
            .local
            .advance(elapsed_s, &mut self.hand, &mut self.takes);
        self.trace_run();
        ticks
    }

    /// Adds the arm's figures now to the trace of the program's run, while one runs and
    /// where it ended; the speed from the tool's motion on the arm's clock.
    fn trace_run(&mut self) {
        let run_time_s = self.run_status().map(|r| r.time_s);
        let running = self.is_running_program();
        let clock_s = self.shown().clock_s();
        let f = self.shown().figures();
        // The hand on the page's arm is the spring's pull; on a bridge's, what its
        // controller was given (the sensor and a page's pull).
        let [x, y, z] = match &self.remote {
            Some(_) => f.force_raw_n,
            None => self.hand.force_n().to_array(),
        };
        self.trace.sample(
            clock_s,
            f.position_m,
            run_time_s,
            running,
            (x * x + y * y + z * z).sqrt(),
            f.w,
        );
    }

    /// How the command stream of the last program run on the page's arm kept the limits
    /// (the run in progress, or the last one); `None` before one ran, and for a bridge's.
    pub fn run_stream(&self) -> Option<StreamFigures> {
        if self.remote.is_some() {
            return None;
        }
        self.local.run_stream()
    }

    /// What the last program run did (the hand force, the tool speed, W) against the
    /// program's clock: the run in progress, or the last one, until the next starts.
    pub fn run_trace(&self) -> &[TracePoint] {
        self.trace.points()
    }

    /// Runs exactly `n` ticks, whatever the wall clock (tests and benchmarks).
    pub fn run_ticks(&mut self, n: u32) {
        self.local.run_ticks(n, &mut self.hand, &mut self.takes);
    }

    /// Follows a bridge's arm: shows its joints (when they fit this robot and are finite),
    /// stops the local loop, and records the bridge's path when recording, on the bridge's
    /// clock (every state is offered, however seldom the page draws). A replay or home move
    /// in progress locally ends, and so does a local recording's clock.
    pub fn follow_remote(&mut self, state: BridgeState) {
        if self.remote.is_none() {
            self.local.stop_motion();
            self.takes.restart_clock(state.t_s);
        }
        let dof = self.robot().dof();
        let finite = state.q_rad.iter().all(|v| v.is_finite());
        if let Ok(q) = self.robot().joints_from_slice(&state.q_rad)
            && finite
        {
            self.local.place(q);
        }
        if finite && state.q_rad.len() == dof {
            self.takes
                .offer(state.t_s, &state.q_rad, state.position_m, state.force_n);
        }
        match &mut self.remote {
            Some(remote) => remote.follow(state),
            None => self.remote = Some(RemoteArm::new(state)),
        }
        self.trace_run();
    }

    /// Seconds since the bridge's replay started, while it runs.
    pub fn remote_replay_s(&self) -> Option<f64> {
        self.remote.as_ref().and_then(RemoteArm::replay_s)
    }

    /// The bridge's latest state while following one.
    pub fn remote(&self) -> Option<&BridgeState> {
        self.remote.as_ref().map(RemoteArm::state)
    }

    /// Stops following the bridge: the local loop takes over where the bridge's arm was,
    /// at rest.
    pub fn leave_remote(&mut self) {
        if self.remote.take().is_some() {
            self.hand.release_now();
            self.local.resume();
        }
    }

    /// Tries to grab the end effector with a cursor ray (unit `dir`); `view_dir` is the
    /// camera's viewing direction. Returns whether the ray hit the handle. Grabbing stops a
    /// replay and a joint move: the hand takes over.
    /// In the full pose task the rotation ring around the handle is grabbed the same way
    /// (the handle first, where both are under the cursor).
    pub fn grab_start(&mut self, origin: Vec3, dir: Vec3, view_dir: Vec3) -> bool {
        let ee = self.ee_m();
        let r = self.tool_rotation();
        let shown = self.ring_shown();
        let held = self.hand.grab(origin, dir, ee, view_dir)
            || (shown && self.hand.grab_ring(origin, dir, ee, view_dir, r));
        if !held {
            return false;
        }
        self.local.stop_replay();
        self.local.stop_move();
        true
    }

    /// Moves the hand along a new cursor ray.
    pub fn grab_move(&mut self, origin: Vec3, dir: Vec3) {
        let ee = self.ee_m();
        self.hand.move_to(origin, dir, ee);
    }

    /// Moves the drag plane by `steps` wheel steps away from the camera (negative: closer).
    pub fn grab_depth(&mut self, steps: f32) {
        self.hand.push_depth(steps);
    }

    /// Lets go: the force drops to zero on the next tick and the arm comes to rest.
    pub fn grab_end(&mut self) {
        self.hand.release();
    }

    /// Replaces the controller parameters (blended in by the controller). Refused as a
    /// whole, also past a ceiling or floor of the safety configuration. The local loop ticks
    /// at the new `period_s` from the next frame on.
    pub fn set_params(&mut self, params: AdmittanceParams) -> Result<(), SessionError> {
        self.local.set_params(params)
    }

    /// Replaces the safety configuration: the controller is rebuilt under it, at rest where
    /// the arm is, with the parameters brought within its ceilings and floors (the names of
    /// those it changed are returned). A drag, a replay or a move in progress ends; a latched
    /// e-stop stays latched.
    pub fn set_safety(&mut self, safety: SafetyConfig) -> Result<Vec<&'static str>, SessionError> {
        let changed = self.local.set_safety(safety)?;
        self.hand.release();
        Ok(changed)
    }

    /// What the envelope has been doing (the bridge's, while following one): the limits that
    /// bound, the self-motion, sliding along a wall, each held a moment.
    pub fn activity(&self) -> ActivityNow {
        self.shown().activity()
    }

    /// Replaces the spring parameters.
    pub fn set_spring(&mut self, spring: SpringParams) -> Result<(), SessionError> {
        Ok(self.hand.set_spring(spring)?)
    }

    /// The spring parameters.
    pub fn spring(&self) -> &SpringParams {
        self.hand.spring()
    }

    /// Emergency stop: the controller latches it; the drag and any replay end.
    pub fn estop(&mut self) {
        self.local.estop();
        self.hand.release();
    }

    /// Clears the e-stop and faults; the controller re-synchronizes to the arm.
    pub fn reset(&mut self) {
        self.hand.release();
        self.local.reset();
    }

    /// Drives the simulated arm home: the controller's joint move (a minimum-jerk profile
    /// within half the joint velocity and acceleration limits) through the same safety
    /// envelope as every other command. A grab, a replay, a push or the e-stop interrupts
    /// it; refused while the e-stop is latched.
    pub fn home(&mut self) -> Result<(), SessionError> {
        if self.local.controller().is_estopped() {
            return Err(SessionError::EStopped);
        }
        self.hand.release();
        self.local.home()
    }

    /// True while the arm is driven home.
    pub fn is_homing(&self) -> bool {
        self.local.is_homing()
    }

    /// Starts recording (replaces a recording in progress): on this page's clock, or on the
    /// bridge's while following one.
    pub fn record_start(&mut self) {
        let now_s = self.shown().clock_s();
        self.takes.start(now_s);
    }

    /// True while recording.
    pub fn is_recording(&self) -> bool {
        self.takes.is_recording()
    }

    /// Samples in the recording in progress.
    pub fn recording_len(&self) -> usize {
        self.takes.len()
    }

    /// Stops recording; the result becomes the current recording when it is valid.
    pub fn record_stop(&mut self, name: String) -> Result<&Recording, SessionError> {
        let dof = self.robot().dof();
        match self.takes.stop(name, dof) {
            None => Err(SessionError::NotRecording),
            Some(done) => Ok(done?),
        }
    }

    /// The current recording.
    pub fn recording(&self) -> Option<&Recording> {
        self.takes.current()
    }

    /// Makes `json` the current recording, after checking it.
    pub fn load_recording(&mut self, json: &str) -> Result<&Recording, SessionError> {
        let dof = self.robot().dof();
        Ok(self.takes.load(json, dof)?)
    }

    /// Makes a saved MCAP recording the current one, after checking it.
    pub fn load_recording_mcap(&mut self, bytes: &[u8]) -> Result<&Recording, SessionError> {
        let dof = self.robot().dof();
        Ok(self.takes.load_mcap(bytes, dof)?)
    }

    /// Makes a recording the bridge sent the current one, after checking it.
    pub fn adopt_recording(&mut self, rec: Recording) -> Result<&Recording, SessionError> {
        let dof = self.robot().dof();
        Ok(self.takes.adopt(rec, dof)?)
    }

    /// Trims the idle time off the current recording.
    pub fn trim_recording(&mut self) -> Result<&Recording, SessionError> {
        let dof = self.robot().dof();
        match self.takes.trim(dof) {
            None => Err(SessionError::NothingToReplay),
            Some(done) => Ok(done?),
        }
    }

    /// Replays the current recording through the controller's tracking target, at `speed`
    /// (0.25 to 2), looping or not. Ends a drag and a recording in progress.
    pub fn replay_start(&mut self, speed: f64, looping: bool) -> Result<(), SessionError> {
        if self.local.controller().is_estopped() {
            return Err(SessionError::EStopped);
        }
        let rec = self
            .takes
            .current()
            .cloned()
            .ok_or(SessionError::NothingToReplay)?;
        self.local.start_replay(rec, speed, looping)?;
        self.hand.release();
        self.takes.cancel();
        Ok(())
    }

    /// Changes the speed or looping of the replay in progress.
    pub fn replay_adjust(&mut self, speed: f64, looping: bool) -> Result<(), SessionError> {
        self.local.adjust_replay(speed, looping)
    }

    /// Stops a replay; the arm stays where it is and guiding resumes.
    pub fn stop_replay(&mut self) {
        self.local.stop_replay();
    }

    /// The local replay's phase and time in the recording, when one runs.
    pub fn replay(&self) -> Option<(ReplayPhase, f64)> {
        self.local.replay_progress()
    }

    /// The program being taught.
    pub fn program(&self) -> &ProgramEditor {
        &self.program
    }

    /// The program, to edit (a run in progress plays what was checked when it started).
    pub fn program_mut(&mut self) -> &mut ProgramEditor {
        &mut self.program
    }

    /// Adds the arm's pose as it is shown (its joints: the elbow as taught) as a waypoint
    /// after the selected one; returns its index.
    pub fn add_waypoint(&mut self) -> Result<usize, SessionError> {
        let q = *self.q();
        let robot = self.local.controller().robot().clone();
        Ok(self.program.add(&robot, &q)?)
    }

    /// Checks and times the program against the robot, the controller's parameters in force
    /// and the safety configuration.
    pub fn check_program(&mut self) -> &Checked {
        let c = self.local.controller();
        let cx = CheckContext {
            robot: c.robot(),
            params: c.params(),
            safety: c.safety(),
        };
        self.program.check(&cx)
    }

    /// Checks the program and runs it on the page's arm at `speed_override` (0.1 to 1): a
    /// soft approach from the arm's command, then the plan, one joint setpoint a tick through
    /// the controller. A drag, a replay and a move in progress end. Refused with every issue
    /// when the check fails, and while the e-stop is latched.
    pub fn run_program(&mut self, speed_override: f64) -> Result<(), SessionError> {
        if self.local.controller().is_estopped() {
            return Err(SessionError::EStopped);
        }
        let plan = match self.check_program() {
            Checked::Planned(plan) => plan.clone(),
            Checked::Refused(issues) => {
                return Err(SessionError::Refused(ProgramReport {
                    issues: issues.clone(),
                }));
            }
            // A check always leaves an outcome; an empty report says nothing ran.
            Checked::Stale => {
                return Err(SessionError::Refused(ProgramReport { issues: Vec::new() }));
            }
        };
        let c = self.local.controller();
        let from = c.output().q_command;
        let run = ProgramRun::start(&plan, c.robot(), &from, speed_override)?;
        self.hand.release_now();
        self.local.start_program(run)?;
        self.takes.cancel();
        Ok(())
    }

    /// The selected waypoint when a cursor ray (unit `dir`) meets its tool (a sphere the grab
    /// handle's size).
    pub fn picks_waypoint(&self, origin: Vec3, dir: Vec3) -> Option<usize> {
        let k = self.program.selected()?;
        let p = self.program.program().waypoints.get(k)?.position_m;
        let centre = Vec3::from_array(p.map(|v| v as f32));
        let r = self.hand.handle_radius_m();
        dragteach_render::ray_sphere_hit(origin, dir, centre, r).map(|_| k)
    }

    /// Pulls waypoint `index`'s ghost toward `target_m` with the live arm's spring (see
    /// [`ghost`]): the first pull starts the ghost at rest at the waypoint's joints, under a
    /// controller like the arm's; each tick after moves it as that controller would move the
    /// arm (within every limit, the elbow kept by the same configuration optimization), and
    /// the waypoint takes its joints. A point out of reach pulls it as far as it goes.
    pub fn drag_waypoint(&mut self, index: usize, target_m: Vec3) -> Result<(), SessionError> {
        let target = target_m.as_dvec3();
        if let Some(g) = &mut self.ghost
            && g.index() == index
        {
            g.pull_to(target);
            return Ok(());
        }
        let c = self.local.controller();
        let from = self
            .program
            .joints(c.robot(), index)
            .ok_or(ProgramEditError::Joints)?;
        let controller =
            Controller::with_safety(c.robot().clone(), c.params().clone(), c.safety().clone())?;
        self.ghost = Some(ghost::GhostDrag::new(
            index,
            controller,
            *self.local.schedule(),
            from,
            target,
        ));
        Ok(())
    }

    /// Where the selected waypoint's elbow is (see [`elbow`]), when it has one to slide; its
    /// choices are worked out once a program revision (and kept while it is slid).
    pub fn selected_elbow_m(&mut self) -> Option<DVec3> {
        let k = self.program.selected()?;
        let revision = self.program.revision();
        let fresh = self
            .elbow
            .as_ref()
            .is_some_and(|e| e.index == k && (e.revision == revision || self.sliding_elbow));
        if !fresh {
            let robot = self.local.controller().robot();
            self.elbow = self
                .program
                .joints(robot, k)
                .and_then(|q| elbow::ElbowChoices::of(robot, &q, k, revision));
        }
        self.elbow.as_ref().map(elbow::ElbowChoices::elbow_m)
    }

    /// Whether the ray from `origin` along `dir` hits the selected waypoint's elbow.
    pub fn picks_elbow(&mut self, origin: Vec3, dir: Vec3) -> bool {
        let Some(e) = self.selected_elbow_m() else {
            return false;
        };
        let r = self.hand.handle_radius_m();
        dragteach_render::ray_sphere_hit(origin, dir, e.as_vec3(), r).is_some()
    }

    /// Starts sliding the selected waypoint's elbow, when the ray hits it.
    pub fn start_elbow_slide(&mut self, origin: Vec3, dir: Vec3) -> bool {
        self.sliding_elbow = self.picks_elbow(origin, dir);
        self.sliding_elbow
    }

    /// Slides the elbow to the choice that `to_px` draws nearest `at_px`: the waypoint takes
    /// that configuration (its tool stays).
    pub fn slide_elbow(
        &mut self,
        to_px: impl Fn(Vec3) -> Option<glam::Vec2>,
        at_px: glam::Vec2,
    ) -> Result<(), SessionError> {
        let Some(e) = self.elbow.as_ref().filter(|_| self.sliding_elbow) else {
            return Ok(());
        };
        let index = e.index;
        if let Some(q) = e.nearest(to_px, at_px) {
            let robot = self.local.controller().robot();
            self.program.set_joints(robot, index, &q)?;
        }
        Ok(())
    }

    /// Lets go of the elbow: the waypoint keeps the configuration it was slid to.
    pub fn end_elbow_slide(&mut self) {
        self.sliding_elbow = false;
    }

    /// True while a waypoint's elbow is slid.
    pub fn is_sliding_elbow(&self) -> bool {
        self.sliding_elbow
    }

    /// Lets go of the ghost being dragged: its waypoint keeps the joints it came to.
    pub fn release_waypoint(&mut self) {
        self.ghost = None;
    }

    /// True while a waypoint's ghost is being dragged.
    pub fn is_dragging_waypoint(&self) -> bool {
        self.ghost.is_some()
    }

    /// The dragged ghost's ticks for `elapsed_s`; its waypoint takes the joints it came to
    /// (a waypoint gone since lets go of it).
    fn advance_ghost(&mut self, elapsed_s: f64) {
        let Some(g) = &mut self.ghost else {
            return;
        };
        if g.advance(elapsed_s, self.hand.spring()) > 0 {
            let robot = self.local.controller().robot();
            if self.program.set_joints(robot, g.index(), g.q()).is_err() {
                self.ghost = None;
            }
        }
    }

    /// The program's run in progress, to pause, resume, step or change its override.
    pub fn program_run(&mut self) -> Result<&mut ProgramRun, SessionError> {
        self.local.program_run().ok_or(SessionError::NotRunning)
    }

    /// Ends the program's run where it is (the arm brakes within the envelope).
    pub fn stop_program(&mut self) {
        self.local.stop_program();
    }

    /// The last run's progress: in progress, or how it ended; the bridge's run while the
    /// page follows a bridge.
    pub fn run_status(&self) -> Option<RunStatus> {
        match &self.remote {
            Some(remote) => remote.run_status(),
            None => self.local.run_status().copied(),
        }
    }

    /// True while a program runs on the arm shown (the page's, or the bridge's).
    pub fn is_running_program(&self) -> bool {
        match &self.remote {
            Some(remote) => remote.is_running_program(),
            None => self.local.is_running_program(),
        }
    }

    /// Keeps a bridge's refusal of the uploaded program (`rejected_program`: its words and
    /// its `issues`) as the program's check outcome, each reason under its waypoint as the
    /// page's own check shows them. A refusal without issues (an older bridge) is read from
    /// its words; words that do not read as a report are shown as one issue of the program.
    pub fn program_refused_by_bridge(
        &mut self,
        message: &str,
        issues: &[dragteach_protocol::ProgramIssue],
    ) {
        let count = self.program.program().waypoints.len();
        // The structured issues when the bridge sends them; its words only when it does not.
        let issues = if !issues.is_empty() {
            issues
                .iter()
                .map(|i| {
                    let mut issue = dragteach_teach::Issue::from(i);
                    // An issue under a waypoint this program does not have is the program's.
                    if issue.waypoint >= count.max(1) {
                        issue.waypoint = 0;
                        issue.part = dragteach_teach::Part::Program;
                    }
                    issue
                })
                .collect()
        } else {
            match ProgramReport::from_refusal(message) {
                Some(report) if !report.issues.is_empty() => report.issues,
                _ => vec![dragteach_teach::Issue {
                    waypoint: 0,
                    part: dragteach_teach::Part::Program,
                    problem: dragteach_teach::Problem::Reported {
                        reason: message.to_string(),
                    },
                    message: message.to_string(),
                }],
            }
        };
        self.program.refused(issues);
    }
}

/// A rotation matrix as glam's (both store columns first).
pub(crate) fn glam_rotation(m: &nalgebra::Matrix3<f64>) -> glam::DMat3 {
    glam::DMat3::from_cols_slice(m.as_slice())
}
