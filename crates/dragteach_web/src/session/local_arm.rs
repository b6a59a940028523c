//! The page's own arm: the core controller and the simulated arm, ticked at the
//! controller's period (`period_s`: the tick schedule follows a change); a replay as the
//! controller's tracking target; Home as the controller's joint move
//! ([`Controller::move_to`]). Everything done to the arm goes through the controller, and so
//! through its safety envelope.

use dragteach_core::{
    AdmittanceParams, ControlOutput, Controller, JointVector, Robot, SafetyConfig, SimArm,
    objective,
};
use dragteach_protocol::StateFaults;

use super::hand::Hand;
use super::run_judge::{RunJudge, StreamFigures};
use super::takes::Takes;
use super::{ArmFigures, SessionError, ShownArm};
use crate::activity::{Activity, ActivityNow};
use crate::schedule::TickSchedule;
use crate::state::ReplayState;
use dragteach_teach::{Player, ProgramRun, Recording, ReplayPhase, RunStatus};

/// At most this much simulated time per animation frame, seconds: 100 ticks of 1 ms.
pub const MAX_FRAME_TIME_S: f64 = 0.1;
/// At most this many ticks per animation frame, whatever the period (the shortest period,
/// 0.1 ms, runs 100 ms a frame in them).
pub const MAX_TICKS_PER_FRAME: u32 = 1000;

/// The tick cap for a period: [`MAX_FRAME_TIME_S`] of ticks, at least one, at most
/// [`MAX_TICKS_PER_FRAME`].
fn ticks_per_frame(period_s: f64) -> u32 {
    let n = (MAX_FRAME_TIME_S / period_s).round();
    if n.is_finite() {
        // Clamped into 1..=MAX_TICKS_PER_FRAME, which fits a u32.
        n.clamp(1.0, f64::from(MAX_TICKS_PER_FRAME)) as u32
    } else {
        1
    }
}

/// The simulated arm under its controller.
#[derive(Debug, Clone)]
pub struct LocalArm {
    controller: Controller,
    arm: SimArm,
    schedule: TickSchedule,
    t_s: f64,
    player: Option<Player>,
    run: Option<ProgramRun>,
    run_status: Option<RunStatus>,
    /// The last run's command stream, judged.
    run_judge: Option<RunJudge>,
    ticks_last_frame: u32,
    activity: Activity,
}

impl LocalArm {
    /// `robot` at its home pose under `params` and `safety` (the parameters must lie within
    /// its ceilings and floors).
    pub fn new(
        robot: Robot,
        params: AdmittanceParams,
        safety: SafetyConfig,
    ) -> Result<Self, SessionError> {
        let home = robot.home();
        let arm = SimArm::new(&robot, home);
        let period_s = params.period_s;
        let mut controller = Controller::with_safety(robot, params, safety)?;
        controller.sync_to(&home);
        Ok(Self {
            controller,
            arm,
            schedule: TickSchedule::new(period_s, ticks_per_frame(period_s)),
            t_s: 0.0,
            player: None,
            run: None,
            run_status: None,
            run_judge: None,
            ticks_last_frame: 0,
            activity: Activity::default(),
        })
    }

    /// The controller (read only).
    pub fn controller(&self) -> &Controller {
        &self.controller
    }

    /// The last tick's output.
    pub fn output(&self) -> &ControlOutput {
        self.controller.output()
    }

    /// The simulated arm's joints.
    pub fn q(&self) -> &JointVector {
        self.arm.q()
    }

    /// Simulated time, seconds.
    pub fn time_s(&self) -> f64 {
        self.t_s
    }

    /// The tick schedule.
    pub fn schedule(&self) -> &TickSchedule {
        &self.schedule
    }

    /// Ticks run by the last frame.
    pub fn ticks_last_frame(&self) -> u32 {
        self.ticks_last_frame
    }

    /// Runs as many ticks as `elapsed_s` of wall time requires (capped); returns how many.
    pub fn advance(&mut self, elapsed_s: f64, hand: &mut Hand, takes: &mut Takes) -> u32 {
        let n = self.schedule.advance(elapsed_s);
        self.run_ticks(n, hand, takes);
        self.ticks_last_frame = n;
        n
    }

    /// Lets `elapsed_s` of wall time pass without ticking (another arm is shown).
    pub fn idle(&mut self, elapsed_s: f64) {
        if elapsed_s.is_finite() && elapsed_s > 0.0 {
            self.t_s += elapsed_s.min(MAX_FRAME_TIME_S);
        }
        self.ticks_last_frame = 0;
    }

    /// Runs exactly `n` ticks.
    pub fn run_ticks(&mut self, n: u32, hand: &mut Hand, takes: &mut Takes) {
        for _ in 0..n {
            self.tick(hand, takes);
        }
    }

    fn tick(&mut self, hand: &mut Hand, takes: &mut Takes) {
        let dt = self.schedule.period_s();
        self.t_s += dt;
        let measured = self.output().position_m;
        if let Some(run) = &mut self.run {
            let setpoint = run.advance(dt, self.controller.output());
            self.controller.set_joint_setpoint(setpoint.as_ref());
            self.run_status = Some(run.status());
            if setpoint.is_none() {
                self.run = None;
            }
        }
        if let Some(player) = &mut self.player {
            let target = player.advance(dt, [measured.x, measured.y, measured.z]);
            self.controller.set_tracking_target(target);
            if target.is_none() {
                self.player = None;
            }
        }
        let (force_n, torque_n_m) = if self.player.is_some() {
            hand.rest();
            (hand.force_n(), hand.torque_n_m())
        } else {
            // The tool's orientation only while the ring is held: no chain walk otherwise.
            let torque = match hand.ring() {
                Some(_) => {
                    let r = self.controller.robot().tool_rotation(self.arm.q());
                    hand.twist(super::glam_rotation(&r))
                }
                None => hand.twist(glam::DMat3::IDENTITY),
            };
            (
                hand.pull(glam::DVec3::new(measured.x, measured.y, measured.z)),
                torque,
            )
        };
        // The springs are the sensor: a sample every tick, zero when released. A force that
        // is not finite cannot come out of the springs, but the controller would refuse it
        // and hold the arm.
        let _ = self
            .controller
            .set_wrench(force_n.to_array(), torque_n_m.to_array(), self.t_s);
        let q_measured = *self.arm.q();
        let out = self.controller.tick(self.t_s, &q_measured);
        let q_command = out.q_command;
        self.activity
            .note(out.bound.names(), out.optimizing, out.sliding, self.t_s);
        self.arm.step(&q_command, dt);
        if self.run.is_some()
            && let Some(judge) = &mut self.run_judge
        {
            judge.observe(&q_command, dt);
        }
        if takes.is_recording() {
            let out = self.controller.output();
            let dof = self.controller.robot().dof();
            let (p, f) = (out.position_m, out.force_n);
            takes.offer(
                self.t_s,
                &q_measured.as_slice()[..dof],
                [p.x, p.y, p.z],
                [f.x, f.y, f.z],
            );
        }
    }

    /// Shows the arm at `q` without ticking (a bridge's arm).
    pub fn place(&mut self, q: JointVector) {
        self.arm.set_q(q);
    }

    /// Ends a replay and a joint move in progress (another arm takes over the view).
    pub fn stop_motion(&mut self) {
        self.player = None;
        self.stop_program();
        self.controller.stop_move();
        self.controller.set_tracking_target(None);
        self.activity.clear();
    }

    /// Takes over at rest where the arm is shown, ticking afresh.
    pub fn resume(&mut self) {
        let period_s = self.schedule.period_s();
        self.schedule = TickSchedule::new(period_s, ticks_per_frame(period_s));
        self.controller.sync_to(self.arm.q());
        self.activity.clear();
    }

    /// Replaces the controller parameters (blended in); the loop ticks at the new
    /// `period_s` from the next frame on.
    pub fn set_params(&mut self, params: AdmittanceParams) -> Result<(), SessionError> {
        let period_s = params.period_s;
        self.controller.set_params(params)?;
        self.schedule
            .set_period(period_s, ticks_per_frame(period_s));
        Ok(())
    }

    /// Rebuilds the controller under `safety`, at rest where the arm is, with the
    /// parameters brought within it (the names of those changed are returned). A replay or a
    /// move ends; a latched e-stop stays latched.
    pub fn set_safety(&mut self, safety: SafetyConfig) -> Result<Vec<&'static str>, SessionError> {
        let mut params = self.controller.params().clone();
        let changed = safety.fit(&mut params);
        let robot = self.controller.robot().clone();
        let mut controller = Controller::with_safety(robot, params, safety)?;
        controller.sync_to(self.arm.q());
        if self.controller.is_estopped() {
            controller.estop();
        }
        self.player = None;
        self.run = None;
        self.controller = controller;
        let period_s = self.controller.params().period_s;
        self.schedule
            .set_period(period_s, ticks_per_frame(period_s));
        Ok(changed)
    }

    /// Emergency stop: the controller latches it; a replay ends, and so does a program's run
    /// (on the controller's e-stop, at the next tick).
    pub fn estop(&mut self) {
        self.controller.estop();
        self.stop_replay();
    }

    /// Clears the e-stop and faults; the controller re-synchronizes to the arm.
    pub fn reset(&mut self) {
        self.stop_replay();
        self.stop_program();
        self.controller.reset();
        self.controller.sync_to(self.arm.q());
    }

    /// The controller's joint move home (a minimum-jerk profile within half the joint
    /// velocity and acceleration limits), through the same envelope as every command.
    pub fn home(&mut self) -> Result<(), SessionError> {
        if self.controller.is_estopped() {
            return Err(SessionError::EStopped);
        }
        self.stop_replay();
        self.stop_program();
        let home = self.controller.robot().home();
        self.controller.move_to(&home)?;
        Ok(())
    }

    /// Ends a joint move in progress.
    pub fn stop_move(&mut self) {
        self.controller.stop_move();
    }

    /// True while the arm is driven home.
    pub fn is_homing(&self) -> bool {
        self.controller.is_moving()
    }

    /// Runs a program: `run` feeds the controller a joint setpoint a tick (a replay and a
    /// joint move in progress end; the controller follows the stream in its `moving` mode,
    /// through the envelope, until the run ends or a push, a fault or the e-stop ends it).
    pub fn start_program(&mut self, run: ProgramRun) -> Result<(), SessionError> {
        if self.controller.is_estopped() {
            return Err(SessionError::EStopped);
        }
        self.stop_replay();
        self.controller.stop_move();
        self.run_status = Some(run.status());
        self.run = Some(run);
        let c = &self.controller;
        self.run_judge = Some(RunJudge::new(
            c.robot(),
            c.params(),
            c.safety(),
            &c.output().q_command,
        ));
        Ok(())
    }

    /// How the last run's command stream kept the limits (the run in progress, or the last).
    pub fn run_stream(&self) -> Option<StreamFigures> {
        self.run_judge.as_ref().map(RunJudge::figures)
    }

    /// The program's run in progress.
    pub fn program_run(&mut self) -> Option<&mut ProgramRun> {
        self.run.as_mut()
    }

    /// The last run's progress (in progress, or how it ended).
    pub fn run_status(&self) -> Option<&RunStatus> {
        self.run_status.as_ref()
    }

    /// True while a program runs.
    pub fn is_running_program(&self) -> bool {
        self.run.is_some()
    }

    /// Ends a program's run where it is: the controller's stream ends and the command
    /// brakes within the envelope; guiding resumes.
    pub fn stop_program(&mut self) {
        if self.run.take().is_some() {
            self.controller.set_joint_setpoint(None);
        }
    }

    /// Replays `recording` through the controller's tracking target.
    pub fn start_replay(
        &mut self,
        recording: Recording,
        speed: f64,
        looping: bool,
    ) -> Result<(), SessionError> {
        if self.controller.is_estopped() {
            return Err(SessionError::EStopped);
        }
        let player = Player::new(recording, speed, looping)?;
        self.stop_program();
        self.controller.stop_move();
        self.player = Some(player);
        Ok(())
    }

    /// Changes the speed or looping of the replay in progress.
    pub fn adjust_replay(&mut self, speed: f64, looping: bool) -> Result<(), SessionError> {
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

    /// The replay's phase and time in its recording, while one runs.
    pub fn replay_progress(&self) -> Option<(ReplayPhase, f64)> {
        self.player.as_ref().map(|p| (p.phase(), p.time_s()))
    }
}

impl ShownArm for LocalArm {
    fn clock_s(&self) -> f64 {
        self.t_s
    }

    fn activity(&self) -> ActivityNow {
        self.activity.at(self.t_s)
    }

    fn figures(&self) -> ArmFigures {
        let robot = self.controller.robot();
        let out = self.output();
        let v3 = |v: &dragteach_core::Vec3| [v.x, v.y, v.z];
        ArmFigures {
            position_m: v3(&robot.fk(self.arm.q())),
            reference_m: v3(&out.reference_m),
            force_raw_n: v3(&out.force_raw_n),
            force_n: v3(&out.force_n),
            speed_m_per_s: out.velocity_m_per_s.norm(),
            w: objective::w(robot, self.arm.q()),
            mode: out.mode.into(),
            faults: StateFaults::from(out.faults),
            estopped: self.controller.is_estopped(),
        }
    }

    fn recorded_samples(&self, takes: &Takes) -> Option<usize> {
        takes.is_recording().then(|| takes.len())
    }

    fn replay(&self, takes: &Takes) -> Option<ReplayState> {
        self.replay_progress().map(|(phase, time_s)| ReplayState {
            phase,
            time_s,
            duration_s: takes.current().map_or(0.0, Recording::duration_s),
        })
    }
}
