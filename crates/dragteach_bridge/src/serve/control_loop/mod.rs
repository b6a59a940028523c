//! The 1 kHz control thread.
//!
//! Each tick: read the e-stop counter (an atomic, outside the command queue, so no backlog
//! can delay or refuse an e-stop), drain the commands and sensor events (bounded channels,
//! `try_recv`), read the arm's actual joints, give the controller the held force sample
//! (plus the virtual force while its deadman holds), tick it, write the target to the arm,
//! and every few ticks hand a copy of the state out (`try_send`: a full queue drops the
//! copy, the loop never waits), and, while a session is recorded, hand a copy every tick to
//! the recording's queue the same way. Nothing here allocates, locks or does blocking I/O once the
//! loop runs.
//!
//! A teach program's run ([`dragteach_teach::ProgramRun`], planned and started on the async
//! side) is played here: each tick its `advance` gives the controller a joint setpoint
//! (`Controller::set_joint_setpoint`), so that it goes through the safety envelope like
//! everything else; it allocates nothing. A run that ends, or is replaced, goes back to the
//! async side to be freed (`LoopIo::retired`).
//!
//! A replay is under the deadman too ([`ReplayGuard`]): the controlling client keeps it
//! alive with `virtual_force` messages; without one for the deadman, or when the sensor
//! faults, the loop stops the replay (or the program's run) and the arm comes to rest. A quick stop the arm does
//! not carry out ([`QuickStopWatch`]) is escalated to disabling the drives and reported as
//! an arm fault.
//!
//! The loop sleeps until shortly before its deadline (`spin`), then yields until it; a tick
//! more than a period late skips the deadlines it missed instead of bursting to catch up.

mod clock;
#[cfg(test)]
mod tests;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use dragteach_core::{
    AdmittanceParams, ControlMode, ControlOutput, Controller, JointVector, MAX_JOINTS, Vec3,
};
use dragteach_protocol::{LoopStats, Mode, ProgramRunStatus, ProgramStop, StateFaults};
use dragteach_teach::{ProgramRun, RunStatus};

use self::clock::Clock;
use super::stats::LoopTimer;
use super::stops::{QuickStopWatch, ReplayGuard, ReplayStop};
use dragteach_core::payload::{Compensator, Payload};
use dragteach_drivers::arm::ArmDriver;
use dragteach_drivers::sensor::{ForceFrame, SensorEvent, SensorFault, ToolOrientation};

/// Commands from the async side to the loop. Plain data; the one on the heap (a program's
/// run) is allocated by the sender, and the loop hands it back to be freed.
#[derive(Debug, Clone)]
pub enum LoopCommand {
    /// The controlling client's virtual force, stamped on arrival.
    VirtualForce {
        /// Force, N.
        force_n: [f64; 3],
        /// Torque, N·m.
        torque_n_m: [f64; 3],
        /// Arrival, seconds on the bridge clock.
        t_s: f64,
    },
    /// The controlling client left: drop its virtual force now.
    ClearVirtual,
    /// New parameters (already validated).
    SetParams(AdmittanceParams),
    /// Clear e-stop and faults: the e-stops pressed until `presses` (the counter's value
    /// when the reset was sent); one pressed after it stays latched.
    Reset {
        /// [`LoopIo::estop`] as the sender read it.
        presses: u64,
    },
    /// Replay target, or `None` to go back to guiding.
    Track(Option<[f64; 3]>),
    /// Run this program (started from the arm's latest command, planned within the
    /// parameters in force), replacing a run in progress.
    RunProgram(Box<ProgramRun>),
    /// A command to the program's run.
    Program(ProgramCommand),
    /// Moves to a configuration (a payload calibration's pose) and holds it there, in
    /// `moving`, pushes and faults stopping it as any move; `None` lets go (guiding).
    HoldAt(Option<JointVector>),
    /// The payload to take off a tool-frame sensor's samples, or none. `fitted`: estimated
    /// from samples taken since the sensor's last tare (its bias is the one to subtract);
    /// else a stored one, whose weight is taken relative to the pose of the last tare.
    SetPayload {
        /// The payload.
        payload: Option<Payload>,
        /// Fitted on the sensor's current zero.
        fitted: bool,
    },
}

/// What the async side tells a program's run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ProgramCommand {
    /// Slow to rest on the path.
    Pause,
    /// Go on at the speed override.
    Resume,
    /// Run on to the next waypoint and pause there.
    Step,
    /// End the run: the arm brakes within the envelope and goes back to guiding.
    Stop,
    /// A new speed override (checked by the protocol).
    SetOverride(f64),
}

/// How the loop runs.
#[derive(Debug, Clone)]
pub struct LoopConfig {
    /// Tick period.
    pub period: Duration,
    /// Sleep until this long before the deadline, then yield until it.
    pub spin: Duration,
    /// A state copy goes out every this many ticks.
    pub publish_every: u32,
    /// A virtual force older than this is dropped, seconds.
    pub deadman_s: f64,
    /// The frame the sensor's samples are in; tool-frame samples are rotated into the base
    /// frame with the measured orientation each tick.
    pub sensor_frame: ForceFrame,
    /// Where to publish the tool's measured orientation every tick, for a simulated sensor
    /// that carries a tool.
    pub tool_orientation: Option<ToolOrientation>,
}

/// A copy of the loop's state. `Copy`: handing it out allocates nothing.
#[derive(Debug, Clone, Copy)]
pub struct Snapshot {
    /// Bridge time, s.
    pub t_s: f64,
    /// Controller tick.
    pub tick: u64,
    /// Joints in use.
    pub dof: usize,
    /// Measured joints.
    pub q_rad: [f64; MAX_JOINTS],
    /// Commanded joints.
    pub q_command_rad: [f64; MAX_JOINTS],
    /// End-effector position.
    pub position_m: [f64; 3],
    /// Reference position.
    pub reference_m: [f64; 3],
    /// Commanded Cartesian velocity.
    pub velocity_m_per_s: [f64; 3],
    /// Force acted on.
    pub force_n: [f64; 3],
    /// Force given to the controller.
    pub force_raw_n: [f64; 3],
    /// Virtual force in effect.
    pub virtual_force_n: [f64; 3],
    /// The full pose task runs.
    pub pose_task: bool,
    /// Torque given to the controller, base frame.
    pub torque_raw_n_m: [f64; 3],
    /// Commanded angular velocity of the tool frame.
    pub angular_velocity_rad_per_s: [f64; 3],
    /// W(q).
    pub w: f64,
    /// Mode.
    pub mode: Mode,
    /// Faults.
    pub faults: StateFaults,
    /// Sensor fault.
    pub sensor_fault: Option<SensorFault>,
    /// Sensor rate.
    pub sensor_rate_hz: f64,
    /// Sensor good samples.
    pub sensor_samples: u64,
    /// Sensor refused frames.
    pub sensor_errors: u64,
    /// Last good sensor sample.
    pub sensor_force_n: [f64; 3],
    /// Its torque (zero from a 3-axis sensor).
    pub sensor_torque_nm: [f64; 3],
    /// Loop timing.
    pub loop_stats: LoopStats,
    /// Which limits of the safety envelope bound the command.
    pub bound: dragteach_core::safety::Bound,
    /// The self-motion runs.
    pub optimizing: bool,
    /// A wall turns the tool's motion.
    pub sliding: bool,
    /// The loop stopped the replay, and why (until the player acknowledges).
    pub replay_stop: Option<ReplayStop>,
    /// The program's run in progress, or the last one's end.
    pub program: Option<ProgramRunStatus>,
    /// The deadman let go of a calibration's hold (latched until the next pose is asked
    /// for): the client's keep-alives stopped.
    pub hold_deadman: bool,
}

impl Snapshot {
    /// The state copy of the controller's output `out` on the measured joints `q` (the
    /// first `dof`) at `t_s`: the mode and faults the controller reports, and nothing of the
    /// devices (no sensor, no replay or program, no loop figures), as a loop without devices
    /// has it. The loop fills in its own on top.
    pub fn of_output(t_s: f64, out: &ControlOutput, q: &JointVector, dof: usize) -> Self {
        let mut q_rad = [0.0; MAX_JOINTS];
        let mut q_command_rad = [0.0; MAX_JOINTS];
        for i in 0..dof {
            q_rad[i] = q[i];
            q_command_rad[i] = out.q_command[i];
        }
        Snapshot {
            t_s,
            tick: out.tick,
            dof,
            q_rad,
            q_command_rad,
            position_m: v3(&out.position_m),
            reference_m: v3(&out.reference_m),
            velocity_m_per_s: v3(&out.velocity_m_per_s),
            force_n: v3(&out.force_n),
            force_raw_n: v3(&out.force_raw_n),
            virtual_force_n: [0.0; 3],
            pose_task: false,
            torque_raw_n_m: v3(&out.torque_raw_n_m),
            angular_velocity_rad_per_s: v3(&out.angular_velocity_rad_per_s),
            w: out.w,
            mode: Mode::from(out.mode),
            faults: StateFaults::from(out.faults),
            sensor_fault: None,
            sensor_rate_hz: 0.0,
            sensor_samples: 0,
            sensor_errors: 0,
            sensor_force_n: v3(&out.force_raw_n),
            sensor_torque_nm: [0.0; 3],
            loop_stats: LoopStats::default(),
            bound: out.bound,
            optimizing: out.optimizing,
            sliding: out.sliding,
            replay_stop: None,
            program: None,
            hold_deadman: false,
        }
    }
}

/// What the loop reports when it ends.
#[derive(Debug, Clone, Copy)]
pub struct LoopSummary {
    /// Timing since start.
    pub stats: LoopStats,
    /// Largest lateness of a tick start, µs.
    pub max_lateness_us: f64,
    /// Seconds run.
    pub duration_s: f64,
    /// The arm came to rest before it was disabled.
    pub rested: bool,
    /// The arm was disabled.
    pub disabled: bool,
}

/// A run's status on the wire (plain data: nothing allocates).
fn run_status(s: &RunStatus) -> ProgramRunStatus {
    ProgramRunStatus {
        phase: s.phase.into(),
        stopped: s.stopped.map(Into::into),
        time_s: s.time_s,
        duration_s: s.duration_s,
        waypoint: s.waypoint,
        speed_override: s.speed_override,
    }
}

fn v3(v: &dragteach_core::Vec3) -> [f64; 3] {
    [v.x, v.y, v.z]
}

/// The loop's inputs and outputs.
pub struct LoopIo {
    /// Commands in.
    pub commands: Receiver<LoopCommand>,
    /// Sensor events in.
    pub sensor: Receiver<SensorEvent>,
    /// State copies out.
    pub snapshots: SyncSender<Snapshot>,
    /// Set to end the loop (it brings the arm to rest and disables it first).
    pub stop: Arc<AtomicBool>,
    /// E-stops pressed: every increment e-stops the controller and quick-stops the arm at
    /// the next tick, whatever waits in the command queue.
    pub estop: Arc<AtomicU64>,
    /// Program runs that ended or were replaced, for the async side to free (`try_send`;
    /// when full the loop frees one itself).
    pub retired: SyncSender<Box<ProgramRun>>,
    /// The recording, if one runs: a state copy every tick (`try_send`; a full queue drops
    /// and counts it).
    pub record: Option<crate::record::TickQueue>,
}

/// The control thread: named `control`, under SCHED_FIFO at `rt_priority` where it may (0:
/// normal scheduling; it says which it got), running [`run`].
pub fn spawn(
    controller: Controller,
    arm: Box<dyn ArmDriver>,
    config: LoopConfig,
    clock_start: Instant,
    io: LoopIo,
    rt_priority: u8,
) -> std::io::Result<JoinHandle<LoopSummary>> {
    std::thread::Builder::new()
        .name("control".into())
        .spawn(move || {
            if rt_priority > 0 {
                match dragteach_drivers::realtime::raise_priority(rt_priority) {
                    Ok(()) => println!(
                        "dragteach serve: control thread runs under SCHED_FIFO {rt_priority}"
                    ),
                    Err(e) => eprintln!("dragteach: control thread stays at normal priority ({e})"),
                }
            }
            run(controller, arm, &config, clock_start, &io)
        })
}

/// Runs the loop until `io.stop`; then brings the arm to rest and disables it.
pub fn run(
    controller: Controller,
    arm: Box<dyn ArmDriver>,
    config: &LoopConfig,
    clock_start: Instant,
    io: &LoopIo,
) -> LoopSummary {
    let mut control = Control::start(controller, arm, config, io);
    let mut clock = Clock::new(config.period, config.spin);
    let mut timer = LoopTimer::new();
    let start = Instant::now();
    let mut ticks_in_window = 0u32;
    let mut publish_count = 0u32;
    while !io.stop.load(Ordering::Relaxed) {
        let wake = clock.wait(clock_start);
        let t_s = wake.t_s;
        control.take_estop(t_s);
        control.take_commands(t_s);
        control.take_sensor_events();
        let virtual_force = control.deadman(t_s);
        control.read_arm(t_s);
        control.set_force(virtual_force);
        // The program's clock runs on the controller's time: a tick covers at most a period
        // (see `Controller::tick`), so a late tick must not run the program ahead of the arm.
        control.advance_program(wake.dt_s.min(config.period.as_secs_f64()));
        control.hold();
        let out = control.tick(t_s, wake.dt_s);

        timer.record(wake.jitter_ns, wake.lateness_ns, wake.cost_ns());
        ticks_in_window += 1;
        if ticks_in_window >= 1000 {
            ticks_in_window = 0;
            timer.roll();
        }
        publish_count += 1;
        let publish = publish_count >= config.publish_every;
        if publish || io.record.is_some() {
            let snap = control.snapshot(t_s, &out, virtual_force, timer.published());
            if let Some(record) = &io.record {
                record.push(snap);
            }
            if publish {
                publish_count = 0;
                // A full queue: the reader is behind; this copy is dropped, the next one goes.
                let _ = io.snapshots.try_send(snap);
            }
        }
        clock.advance(&wake, &mut timer);
    }
    let (rested, disabled) = control.shut_down(clock_start);
    LoopSummary {
        stats: timer.total(),
        max_lateness_us: timer.max_lateness_ns as f64 / 1000.0,
        duration_s: start.elapsed().as_secs_f64(),
        rested,
        disabled,
    }
}

/// What the loop holds between ticks: the controller and the arm, the inputs it has taken
/// (the held sensor sample, the virtual force under its deadman) and what it latches beside
/// the controller's own faults (the watchdog, the arm's fault, the e-stops it has seen, the
/// replay's and the quick stop's watches).
struct Control<'a> {
    controller: Controller,
    arm: Box<dyn ArmDriver>,
    config: &'a LoopConfig,
    io: &'a LoopIo,
    /// The last good measurement of the joints.
    q: JointVector,
    /// This tick's measurement is `q` (else the arm gave none: NaN to the controller).
    measured_now: bool,
    /// The arm was enabled when this tick's command went to it.
    enabled: bool,
    /// The latest good sample: force, torque, time.
    sample: Option<([f64; 3], [f64; 3], f64)>,
    /// The payload taken off a tool-frame sensor's samples.
    payload: Option<Compensator>,
    /// The sensor is taring: the next sample is its new zero's first.
    taring: bool,
    /// The tool's orientation at the sensor's last tare.
    tared_at: Option<nalgebra::Matrix3<f64>>,
    /// A calibration pose being moved to or held.
    hold_at: Option<JointVector>,
    sensor_fault: Option<SensorFault>,
    sensor_rate_hz: f64,
    sensor_samples: u64,
    sensor_errors: u64,
    virtual_force: [f64; 3],
    /// The virtual torque with it (zeroed with it when the deadman expires).
    virtual_torque: [f64; 3],
    virtual_t_s: f64,
    watchdog: bool,
    arm_fault: bool,
    /// E-stops pressed, as the loop last read the counter.
    estops: u64,
    replay: ReplayGuard,
    /// The program's run in progress, its deadman watch, and its status (kept after it
    /// ended, with the loop's reason when the loop ended it).
    program: Option<Box<ProgramRun>>,
    program_guard: ReplayGuard,
    /// The deadman of a calibration's hold: the client that asked keeps it alive, as a
    /// program's run.
    hold_guard: ReplayGuard,
    /// The deadman let go of the hold (latched until the next pose).
    hold_deadman: bool,
    program_status: Option<ProgramRunStatus>,
    quick_stop: QuickStopWatch,
    /// The quick stop failed and the drives were disabled: an arm fault until reset.
    stop_escalated: bool,
}

impl<'a> Control<'a> {
    /// Enables the arm (a driver may wait for a client's command) and syncs the controller
    /// to where the arm is.
    fn start(
        mut controller: Controller,
        mut arm: Box<dyn ArmDriver>,
        config: &'a LoopConfig,
        io: &'a LoopIo,
    ) -> Self {
        if let Err(e) = arm.enable() {
            eprintln!("dragteach: arm did not enable: {e}");
        }
        let q = arm.actual().unwrap_or(controller.robot().home());
        controller.sync_to(&q);
        let quick_stop = QuickStopWatch::new(controller.robot());
        let payload = controller.robot().payload().copied().map(Compensator::new);
        Self {
            controller,
            arm,
            config,
            io,
            q,
            measured_now: true,
            enabled: false,
            sample: None,
            payload,
            taring: false,
            tared_at: None,
            hold_at: None,
            sensor_fault: None,
            sensor_rate_hz: 0.0,
            sensor_samples: 0,
            sensor_errors: 0,
            virtual_force: [0.0; 3],
            virtual_torque: [0.0; 3],
            virtual_t_s: f64::NEG_INFINITY,
            watchdog: false,
            arm_fault: false,
            estops: io.estop.load(Ordering::Acquire),
            replay: ReplayGuard::default(),
            program: None,
            program_guard: ReplayGuard::default(),
            hold_guard: ReplayGuard::default(),
            hold_deadman: false,
            program_status: None,
            quick_stop,
            stop_escalated: false,
        }
    }

    /// Stops the replay (when one runs) for `why`, and the controller's tracking with it.
    fn stop_replay(&mut self, why: ReplayStop) {
        if self.replay.stop(why) {
            self.controller.set_tracking_target(None);
        }
    }

    /// Ends the program's run (when one runs) for `why`: the controller's joint stream ends
    /// (the command brakes within the envelope and guiding takes over), and the run goes back
    /// to be freed.
    fn end_program(&mut self, why: ProgramStop) {
        let Some(run) = self.program.take() else {
            return;
        };
        self.program_guard.stop(ReplayStop::Deadman);
        self.controller.set_joint_setpoint(None);
        let mut status = run_status(&run.status());
        if !run.is_over() {
            status.phase = dragteach_protocol::ProgramPhase::Stopped;
            status.stopped = Some(why);
        }
        self.program_status = Some(status);
        // Full: freed here, once; the async side drains the queue at the state rate.
        let _ = self.io.retired.try_send(run);
    }

    /// The program's setpoint for this tick, to the controller; a run that has ended is
    /// handed back.
    fn advance_program(&mut self, dt_s: f64) {
        let Some(run) = self.program.as_mut() else {
            return;
        };
        let setpoint = run.advance(dt_s, self.controller.output());
        self.program_status = Some(run_status(&run.status()));
        match setpoint {
            Some(q) => self.controller.set_joint_setpoint(Some(&q)),
            // Ended by itself (done, a push, a fault, the e-stop): its status says why.
            None => self.end_program(ProgramStop::Fault),
        }
    }

    /// The e-stop, first: it shares nothing with the command queue. A new press e-stops the
    /// controller and quick-stops the drives (`reset` enables them again); a refused quick
    /// stop is escalated at once: disable voltage.
    fn take_estop(&mut self, t_s: f64) {
        let presses = self.io.estop.load(Ordering::Acquire);
        if presses == self.estops {
            return;
        }
        self.estops = presses;
        self.controller.estop();
        self.stop_replay(ReplayStop::EStop);
        if self.arm.quick_stop().is_ok() {
            self.quick_stop.start(t_s);
        } else {
            let _ = self.arm.disable();
            self.stop_escalated = true;
        }
    }

    /// Up to 64 commands from the async side.
    fn take_commands(&mut self, t_s: f64) {
        for _ in 0..64 {
            let Ok(cmd) = self.io.commands.try_recv() else {
                break;
            };
            self.command(cmd, t_s);
        }
    }

    fn command(&mut self, cmd: LoopCommand, t_s: f64) {
        match cmd {
            LoopCommand::VirtualForce {
                force_n,
                torque_n_m,
                t_s,
            } => {
                self.virtual_force = force_n;
                self.virtual_torque = torque_n_m;
                self.virtual_t_s = t_s;
                self.watchdog = false;
            }
            LoopCommand::ClearVirtual => {
                if (self.virtual_force != [0.0; 3]
                    && t_s - self.virtual_t_s <= self.config.deadman_s)
                    || self.replay.active()
                {
                    self.watchdog = true;
                }
                self.virtual_force = [0.0; 3];
                self.virtual_torque = [0.0; 3];
                self.virtual_t_s = f64::NEG_INFINITY;
                // Nobody keeps a replay or a run alive any more.
                self.stop_replay(ReplayStop::Deadman);
                self.end_program(ProgramStop::Deadman);
            }
            LoopCommand::SetParams(p) => {
                // Cannot fail: checked by the async side against a copy of this
                // controller; a refusal would leave the old set in force.
                let _ = self.controller.set_params(p);
            }
            // An e-stop pressed after this reset was sent stays latched.
            LoopCommand::Reset { presses } if presses < self.estops => {}
            LoopCommand::Reset { .. } => {
                self.end_program(ProgramStop::Client);
                self.hold_at = None;
                self.controller.reset();
                self.watchdog = false;
                self.replay = ReplayGuard::default();
                self.quick_stop.clear();
                self.stop_escalated = false;
                let status = self.arm.status();
                if (status.faulted || !status.enabled) && self.arm.enable().is_err() {
                    self.arm_fault = true;
                }
            }
            LoopCommand::Track(target) => {
                if self.replay.admit(target, t_s) {
                    self.controller.set_tracking_target(target);
                }
            }
            LoopCommand::RunProgram(run) => {
                self.end_program(ProgramStop::Client);
                self.hold_at = None;
                self.program_status = Some(run_status(&run.status()));
                self.program = Some(run);
                self.program_guard.begin(t_s);
            }
            LoopCommand::Program(command) => self.program_command(command),
            LoopCommand::HoldAt(None) => {
                self.hold_guard.stop(ReplayStop::Deadman);
                self.let_go();
            }
            LoopCommand::HoldAt(Some(q)) => {
                self.end_program(ProgramStop::Client);
                self.hold_at = self.controller.move_to(&q).is_ok().then_some(q);
                if self.hold_at.is_some() && !self.hold_guard.active() {
                    self.hold_guard.begin(t_s);
                    self.hold_deadman = false;
                }
            }
            LoopCommand::SetPayload { payload, fitted } => {
                self.payload = payload.map(Compensator::new);
                if let (Some(c), Some(r), false) = (&mut self.payload, &self.tared_at, fitted) {
                    c.tared_at(r);
                }
            }
        }
    }

    /// Lets go of a calibration's hold (the command brakes within the envelope).
    fn let_go(&mut self) {
        if self.hold_at.take().is_some() {
            self.controller.stop_move();
            self.controller.set_joint_setpoint(None);
        }
    }

    /// A calibration pose reached: held there by a joint stream of one setpoint until let
    /// go. A move that a push, a fault or the e-stop ended lets go.
    fn hold(&mut self) {
        let Some(q) = self.hold_at else {
            return;
        };
        if self.controller.is_moving() || self.controller.joint_setpoint().is_some() {
            return;
        }
        let reached = (0..self.controller.robot().dof())
            .all(|i| (self.controller.output().q_command[i] - q[i]).abs() < 1e-6);
        if reached {
            self.controller.set_joint_setpoint(Some(&q));
        } else {
            self.hold_at = None;
        }
    }

    fn program_command(&mut self, command: ProgramCommand) {
        if command == ProgramCommand::Stop {
            self.end_program(ProgramStop::Client);
            return;
        }
        let Some(run) = self.program.as_mut() else {
            return;
        };
        match command {
            ProgramCommand::Pause => run.pause(),
            ProgramCommand::Resume => run.resume(),
            ProgramCommand::Step => run.step(),
            // In range: the protocol checked it.
            ProgramCommand::SetOverride(v) => {
                let _ = run.set_override(v);
            }
            ProgramCommand::Stop => {}
        }
    }

    /// Up to 64 events from the sensor thread: the latest sample is held.
    fn take_sensor_events(&mut self) {
        for _ in 0..64 {
            let Ok(ev) = self.io.sensor.try_recv() else {
                break;
            };
            match ev {
                SensorEvent::Sample {
                    force_n,
                    torque_nm,
                    t_s,
                } => {
                    self.sample = Some((force_n, torque_nm, t_s));
                    self.sensor_fault = None;
                    if std::mem::take(&mut self.taring) {
                        // The arm was held at rest while the sensor tared: its zero holds
                        // the weight at this orientation.
                        let r = self.controller.robot().tool_rotation(&self.q);
                        self.tared_at = Some(r);
                        if let Some(c) = &mut self.payload {
                            c.tared_at(&r);
                        }
                    }
                }
                SensorEvent::Fault(f) => {
                    self.taring |= f == SensorFault::Taring;
                    self.sensor_fault = Some(f);
                }
                SensorEvent::Stats {
                    rate_hz,
                    samples,
                    errors,
                } => {
                    self.sensor_rate_hz = rate_hz;
                    self.sensor_samples = samples;
                    self.sensor_errors = errors;
                }
            }
        }
    }

    /// The deadman: the virtual force holds while it is refreshed (an expired one trips the
    /// watchdog); a replay lives on the client's keep-alives and a good sensor. The virtual
    /// force in effect.
    fn deadman(&mut self, t_s: f64) -> [f64; 3] {
        let deadman_s = self.config.deadman_s;
        let fresh = t_s - self.virtual_t_s <= deadman_s;
        if !fresh && (self.virtual_force != [0.0; 3] || self.virtual_torque != [0.0; 3]) {
            self.watchdog = true;
            self.virtual_force = [0.0; 3];
            self.virtual_torque = [0.0; 3];
        }
        let last = self.controller.output().faults;
        let sensor_ok = self.sensor_fault.is_none() && !last.stale_force && !last.non_finite_force;
        if let Some(why) = self
            .replay
            .check(t_s, self.virtual_t_s, deadman_s, sensor_ok)
        {
            self.controller.set_tracking_target(None);
            self.watchdog |= why == ReplayStop::Deadman;
        }
        // A calibration moves the arm by itself: it lives on its client's keep-alives, and
        // without them the arm is let go. The sensor is the calibration's own to judge: a
        // sample that comes late (a loaded machine) is not a reason to drop the pose, and one
        // that goes bad ends the calibration through the controller's fault.
        if self.hold_at.is_none() {
            self.hold_guard.stop(ReplayStop::Deadman);
        }
        if let Some(why) = self
            .hold_guard
            .check(t_s, self.virtual_t_s, deadman_s, true)
        {
            self.watchdog |= why == ReplayStop::Deadman;
            self.hold_deadman |= why == ReplayStop::Deadman;
            self.let_go();
        }
        if let Some(why) = self
            .program_guard
            .check(t_s, self.virtual_t_s, deadman_s, sensor_ok)
        {
            self.watchdog |= why == ReplayStop::Deadman;
            self.end_program(match why {
                ReplayStop::Sensor => ProgramStop::Sensor,
                _ => ProgramStop::Deadman,
            });
        }
        if fresh { self.virtual_force } else { [0.0; 3] }
    }

    /// Reads the arm's joints. Its fault flag is worked out afresh each tick from what the
    /// driver says; a quick stop the arm does not carry out is escalated: disable voltage.
    fn read_arm(&mut self, t_s: f64) {
        let enable_failed = self.arm_fault;
        self.arm_fault = enable_failed && !self.arm.status().enabled;
        match self.arm.actual() {
            Ok(a) => {
                self.q = a;
                self.measured_now = true;
            }
            Err(_) => {
                self.arm_fault = true;
                self.measured_now = false;
            }
        }
        if let Some(o) = &self.config.tool_orientation {
            o.publish(&self.controller.robot().tool_rotation(&self.q));
        }
        let measured = self.measured_now.then_some(&self.q);
        if self
            .quick_stop
            .failed(t_s, measured, self.arm.status().enabled)
        {
            let _ = self.arm.disable();
            self.stop_escalated = true;
        }
        self.arm_fault |= self.stop_escalated;
    }

    /// The held sample (less the payload's weight and rotated into the base frame for a
    /// tool-frame sensor) plus the virtual force, to the controller: the force, and the
    /// torque (about the sensor's origin, which is taken as the tool point) that turns the
    /// tool in the full pose task. A faulted sensor holds the arm at rest until good samples
    /// return.
    fn set_force(&mut self, virtual_force: [f64; 3]) {
        self.controller
            .set_external_fault(self.sensor_fault.is_some());
        if self.sensor_fault.is_some() {
            return;
        }
        let Some((f, t, t_s)) = self.sample else {
            return;
        };
        let (f, t) = match self.config.sensor_frame {
            ForceFrame::Base => (Vec3::from(f), Vec3::from(t)),
            ForceFrame::Tool => {
                let r = self.controller.robot().tool_rotation(&self.q);
                let (mut f, mut t) = (Vec3::from(f), Vec3::from(t));
                if let Some(c) = &self.payload {
                    (f, t) = c.external(&r, &f, &t);
                }
                (r * f, r * t)
            }
        };
        let f = f + Vec3::from(virtual_force);
        let t = t + Vec3::from(self.virtual_torque);
        let _ = self.controller.set_wrench(f.into(), t.into(), t_s);
    }

    /// Ticks the controller on this tick's measurement and sends its command to the arm.
    fn tick(&mut self, t_s: f64, dt_s: f64) -> ControlOutput {
        // A measurement the arm did not give is NaN to the controller.
        let nan = JointVector::from_element(f64::NAN);
        let measured = if self.measured_now { &self.q } else { &nan };
        let out = *self.controller.tick(t_s, measured);
        // A push stopped the replay; the controller holds until the player acknowledges.
        if out.faults.pushed {
            self.replay.stop(ReplayStop::Pushed);
        }
        let status = self.arm.status();
        self.enabled = status.enabled;
        // A driver that latched a fault is no longer cycled; the client must still see why.
        self.arm_fault |= status.faulted;
        if status.enabled && self.arm.cycle(&out.q_command, dt_s).is_err() {
            self.arm_fault = true;
        }
        out
    }

    /// A copy of the state for the clients.
    fn snapshot(
        &self,
        t_s: f64,
        out: &ControlOutput,
        virtual_force: [f64; 3],
        loop_stats: LoopStats,
    ) -> Snapshot {
        // The last good measurement: a NaN would not survive JSON.
        let base = Snapshot::of_output(t_s, out, &self.q, self.controller.robot().dof());
        Snapshot {
            virtual_force_n: virtual_force,
            pose_task: self
                .controller
                .params()
                .pose_task(self.controller.robot().dof()),
            mode: if self.enabled || out.mode == ControlMode::EStopped {
                Mode::from(out.mode)
            } else {
                Mode::Disabled
            },
            faults: StateFaults {
                sensor: self.sensor_fault.is_some(),
                watchdog: self.watchdog,
                arm: self.arm_fault,
                ..base.faults
            },
            sensor_fault: self.sensor_fault,
            sensor_rate_hz: self.sensor_rate_hz,
            sensor_samples: self.sensor_samples,
            sensor_errors: self.sensor_errors,
            sensor_force_n: self.sample.map_or([0.0; 3], |s| s.0),
            sensor_torque_nm: self.sample.map_or([0.0; 3], |s| s.1),
            loop_stats,
            replay_stop: self.replay.stopped(),
            program: self.program_status,
            hold_deadman: self.hold_deadman,
            ..base
        }
    }

    /// Shutdown: stops the motion, lets the arm settle on the held command (up to 500
    /// periods, until 20 ticks in a row move no joint by 1e-7 rad), then quick-stops and
    /// disables it. Whether it came to rest, and whether it is disabled.
    fn shut_down(mut self, clock_start: Instant) -> (bool, bool) {
        let period = self.config.period;
        let dof = self.controller.robot().dof();
        self.controller.estop();
        let mut rested = false;
        let mut still = 0;
        let mut last = self.q;
        for _ in 0..500 {
            std::thread::sleep(period);
            let t_s = clock_start.elapsed().as_secs_f64();
            let Ok(a) = self.arm.actual() else { break };
            let out = *self.controller.tick(t_s, &a);
            if self.arm.status().enabled
                && self
                    .arm
                    .cycle(&out.q_command, period.as_secs_f64())
                    .is_err()
            {
                break;
            }
            let moved = (0..dof).map(|i| (a[i] - last[i]).abs()).fold(0.0, f64::max);
            last = a;
            still = if moved < 1e-7 { still + 1 } else { 0 };
            if still >= 20 {
                rested = true;
                break;
            }
        }
        let _ = self.arm.quick_stop();
        let disabled = self.arm.disable().is_ok() && !self.arm.status().enabled;
        (rested, disabled)
    }
}
