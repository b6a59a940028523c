//! The 1 kHz control thread.
//!
//! Each tick: read the e-stop counter (an atomic, outside the command queue, so no backlog
//! can delay or refuse an e-stop), drain the commands and sensor events (bounded channels,
//! `try_recv`), read the arm's actual joints, give the controller the held force sample
//! (plus the virtual force while its deadman holds), tick it, write the target to the arm,
//! and every few ticks hand a copy of the state out (`try_send`: a full queue drops the
//! copy, the loop never waits). Nothing here allocates, locks or does blocking I/O once the
//! loop runs.
//!
//! A replay is under the deadman too ([`ReplayGuard`]): the controlling client keeps it
//! alive with `virtual_force` messages; without one for the deadman, or when the sensor
//! faults, the loop stops the replay and the arm comes to rest. A quick stop the arm does
//! not carry out ([`QuickStopWatch`]) is escalated to disabling the drives and reported as
//! an arm fault.
//!
//! The loop sleeps until shortly before its deadline (`spin`), then yields until it; a tick
//! more than a period late skips the deadlines it missed instead of bursting to catch up.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender};
use std::time::{Duration, Instant};

use dragteach_core::{AdmittanceParams, ControlMode, Controller, JointVector, MAX_JOINTS, Vec3};
use dragteach_protocol::{LoopStats, Mode, StateFaults};

use super::stats::LoopTimer;
use super::stops::{QuickStopWatch, ReplayGuard, ReplayStop};
use dragteach_drivers::arm::ArmDriver;
use dragteach_drivers::sensor::{ForceFrame, SensorEvent, SensorFault};

/// Commands from the async side to the loop. Plain data, no heap.
#[derive(Debug, Clone)]
pub enum LoopCommand {
    /// The controlling client's virtual force, stamped on arrival.
    VirtualForce {
        /// Force, N.
        force_n: [f64; 3],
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
}

/// Runs the loop until `io.stop`; then brings the arm to rest and disables it.
pub fn run(
    mut controller: Controller,
    mut arm: Box<dyn ArmDriver>,
    config: &LoopConfig,
    clock_start: Instant,
    io: &LoopIo,
) -> LoopSummary {
    let dof = controller.robot().dof();
    let period_s = config.period.as_secs_f64();
    let mut timer = LoopTimer::new();
    if let Err(e) = arm.enable() {
        eprintln!("dragteach: arm did not enable: {e}");
    }
    let mut q = arm.actual().unwrap_or(controller.robot().home());
    controller.sync_to(&q);

    let mut sample: Option<([f64; 3], f64)> = None;
    let mut sensor_fault: Option<SensorFault> = None;
    let (mut sensor_rate_hz, mut sensor_samples, mut sensor_errors) = (0.0, 0u64, 0u64);
    let mut virtual_force = [0.0; 3];
    let mut virtual_t_s = f64::NEG_INFINITY;
    let mut watchdog = false;
    let mut arm_fault = false;
    let mut estops = io.estop.load(Ordering::Acquire);
    let mut replay = ReplayGuard::default();
    let mut quick_stop = QuickStopWatch::new(controller.robot());
    // The quick stop failed and the drives were disabled: an arm fault until reset.
    let mut stop_escalated = false;

    let start = Instant::now();
    let mut deadline = start + config.period;
    let mut last_wake: Option<Instant> = None;
    let mut ticks_in_window = 0u32;
    let mut publish_count = 0u32;
    let nan = JointVector::from_element(f64::NAN);

    while !io.stop.load(Ordering::Relaxed) {
        // Sleep, then yield to the deadline.
        let now = Instant::now();
        if deadline > now + config.spin {
            std::thread::sleep(deadline - now - config.spin);
        }
        while Instant::now() < deadline {
            std::thread::yield_now();
        }
        let wake = Instant::now();
        let lateness_ns = wake.duration_since(deadline).as_nanos() as u64;
        let jitter_ns = last_wake.map(|l| {
            let p = wake.duration_since(l).as_nanos() as i128;
            (p - config.period.as_nanos() as i128).unsigned_abs() as u64
        });
        let dt_s = last_wake.map_or(period_s, |l| {
            wake.duration_since(l)
                .as_secs_f64()
                .clamp(0.0, 10.0 * period_s)
        });
        last_wake = Some(wake);
        let t_s = wake.duration_since(clock_start).as_secs_f64();

        // The e-stop first: it shares nothing with the command queue.
        let presses = io.estop.load(Ordering::Acquire);
        if presses != estops {
            estops = presses;
            controller.estop();
            if replay.stop(ReplayStop::EStop) {
                controller.set_tracking_target(None);
            }
            // The drives stop too; `reset` enables them again. A refused quick stop is
            // escalated at once: disable voltage.
            if arm.quick_stop().is_ok() {
                quick_stop.start(t_s);
            } else {
                let _ = arm.disable();
                stop_escalated = true;
            }
        }

        // Inputs.
        for _ in 0..64 {
            let Ok(cmd) = io.commands.try_recv() else {
                break;
            };
            match cmd {
                LoopCommand::VirtualForce { force_n, t_s } => {
                    virtual_force = force_n;
                    virtual_t_s = t_s;
                    watchdog = false;
                }
                LoopCommand::ClearVirtual => {
                    if (virtual_force != [0.0; 3] && t_s - virtual_t_s <= config.deadman_s)
                        || replay.active()
                    {
                        watchdog = true;
                    }
                    virtual_force = [0.0; 3];
                    virtual_t_s = f64::NEG_INFINITY;
                    // Nobody keeps a replay alive any more.
                    if replay.stop(ReplayStop::Deadman) {
                        controller.set_tracking_target(None);
                    }
                }
                LoopCommand::SetParams(p) => {
                    // Validated by the async side against a copy of this controller.
                    // Cannot fail: checked by the async side against a copy of this
                    // controller; a refusal would leave the old set in force.
                    let _ = controller.set_params(p);
                }
                // An e-stop pressed after this reset was sent stays latched.
                LoopCommand::Reset { presses } if presses < estops => {}
                LoopCommand::Reset { .. } => {
                    controller.reset();
                    watchdog = false;
                    replay = ReplayGuard::default();
                    quick_stop.clear();
                    stop_escalated = false;
                    if (arm.status().faulted || !arm.status().enabled) && arm.enable().is_err() {
                        arm_fault = true;
                    }
                }
                LoopCommand::Track(target) => {
                    if replay.admit(target, t_s) {
                        controller.set_tracking_target(target);
                    }
                }
            }
        }
        for _ in 0..64 {
            let Ok(ev) = io.sensor.try_recv() else {
                break;
            };
            match ev {
                SensorEvent::Sample { force_n, t_s } => {
                    sample = Some((force_n, t_s));
                    sensor_fault = None;
                }
                SensorEvent::Fault(f) => sensor_fault = Some(f),
                SensorEvent::Stats {
                    rate_hz,
                    samples,
                    errors,
                } => {
                    sensor_rate_hz = rate_hz;
                    sensor_samples = samples;
                    sensor_errors = errors;
                }
            }
        }

        // The virtual force holds while its deadman does.
        let virtual_fresh = t_s - virtual_t_s <= config.deadman_s;
        if !virtual_fresh && virtual_force != [0.0; 3] {
            watchdog = true;
            virtual_force = [0.0; 3];
        }
        let vf = if virtual_fresh {
            virtual_force
        } else {
            [0.0; 3]
        };
        // A replay lives on the client's keep-alives and a good sensor.
        let last = controller.output().faults;
        let sensor_ok = sensor_fault.is_none() && !last.stale_force && !last.non_finite_force;
        if let Some(why) = replay.check(t_s, virtual_t_s, config.deadman_s, sensor_ok) {
            controller.set_tracking_target(None);
            watchdog |= why == ReplayStop::Deadman;
        }

        // The arm. Its fault flag is worked out afresh each tick from what the driver says.
        let enable_failed = arm_fault;
        arm_fault = enable_failed && !arm.status().enabled;
        let (measured, measured_now) = match arm.actual() {
            Ok(a) => {
                q = a;
                (&q, true)
            }
            Err(_) => {
                arm_fault = true;
                (&nan, false)
            }
        };
        // A quick stop the arm does not carry out: disable voltage.
        if quick_stop.failed(t_s, measured_now.then_some(&q), arm.status().enabled) {
            let _ = arm.disable();
            stop_escalated = true;
        }
        arm_fault |= stop_escalated;

        // The force. A faulted sensor holds the arm at rest until good samples return.
        controller.set_external_fault(sensor_fault.is_some());
        if sensor_fault.is_none()
            && let Some((f, ft)) = sample
        {
            let f = match config.sensor_frame {
                ForceFrame::Base => f,
                ForceFrame::Tool => {
                    let base = controller.robot().tool_rotation(&q) * Vec3::new(f[0], f[1], f[2]);
                    [base.x, base.y, base.z]
                }
            };
            let _ = controller.set_force([f[0] + vf[0], f[1] + vf[1], f[2] + vf[2]], ft);
        }

        let out = *controller.tick(t_s, measured);
        // A push stopped the replay; the controller holds until the player acknowledges.
        if out.faults.pushed {
            replay.stop(ReplayStop::Pushed);
        }
        let status = arm.status();
        // A driver that latched a fault is no longer cycled; the client must still see why.
        arm_fault |= status.faulted;
        if status.enabled && arm.cycle(&out.q_command, dt_s).is_err() {
            arm_fault = true;
        }

        let cost_ns = wake.elapsed().as_nanos() as u64;
        timer.record(jitter_ns, lateness_ns, cost_ns);
        ticks_in_window += 1;
        if ticks_in_window >= 1000 {
            ticks_in_window = 0;
            timer.roll();
        }

        publish_count += 1;
        if publish_count >= config.publish_every {
            publish_count = 0;
            let mut q_rad = [0.0; MAX_JOINTS];
            let mut q_command_rad = [0.0; MAX_JOINTS];
            for i in 0..dof {
                // The last good measurement: a NaN would not survive JSON.
                q_rad[i] = q[i];
                q_command_rad[i] = out.q_command[i];
            }
            let snap = Snapshot {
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
                virtual_force_n: vf,
                w: out.w,
                mode: if status.enabled || out.mode == ControlMode::EStopped {
                    Mode::from(out.mode)
                } else {
                    Mode::Disabled
                },
                faults: StateFaults {
                    sensor: sensor_fault.is_some(),
                    watchdog,
                    arm: arm_fault,
                    ..StateFaults::from(out.faults)
                },
                sensor_fault,
                sensor_rate_hz,
                sensor_samples,
                sensor_errors,
                sensor_force_n: sample.map_or([0.0; 3], |s| s.0),
                loop_stats: timer.published(),
                bound: out.bound,
                optimizing: out.optimizing,
                sliding: out.sliding,
                replay_stop: replay.stopped(),
            };
            // A full queue: the reader is behind; this copy is dropped, the next one goes.
            let _ = io.snapshots.try_send(snap);
        }

        // Next deadline; skip the ones already missed.
        deadline += config.period;
        let now = Instant::now();
        if now > deadline + config.period {
            let behind = now.duration_since(deadline).as_nanos() / config.period.as_nanos();
            timer.missed_cycles += behind as u64;
            deadline += config.period * behind as u32;
        }
        // A tick that started more than half a period late moves the schedule: the next one
        // is a period after it, so no two ticks (and the arm's SYNCs) come closer together
        // than half a period.
        if deadline < wake + config.period / 2 {
            deadline = wake + config.period;
            timer.missed_cycles += 1;
        }
    }

    // Shutdown: stop the motion, let the arm settle on the held command, then disable it.
    controller.estop();
    let mut rested = false;
    let mut still = 0;
    let mut last = q;
    for _ in 0..500 {
        std::thread::sleep(config.period);
        let t_s = clock_start.elapsed().as_secs_f64();
        let Ok(a) = arm.actual() else { break };
        let out = *controller.tick(t_s, &a);
        if arm.status().enabled && arm.cycle(&out.q_command, period_s).is_err() {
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
    let _ = arm.quick_stop();
    let disabled = arm.disable().is_ok() && !arm.status().enabled;
    LoopSummary {
        stats: timer.total(),
        max_lateness_us: timer.max_lateness_ns as f64 / 1000.0,
        duration_s: start.elapsed().as_secs_f64(),
        rested,
        disabled,
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use std::sync::mpsc;

    use dragteach_core::{Preset, Robot};

    use super::*;
    use dragteach_drivers::spec::DeviceSpec;

    /// A loop on the paper's arm and the simulated arm, its channels and its stop flag.
    struct Fixture {
        controller: Controller,
        arm: Box<dyn ArmDriver>,
        io: LoopIo,
        config: LoopConfig,
        cmd_tx: mpsc::SyncSender<LoopCommand>,
        sensor_tx: mpsc::SyncSender<SensorEvent>,
        snap_rx: mpsc::Receiver<Snapshot>,
        stop: Arc<AtomicBool>,
        estop: Arc<AtomicU64>,
    }

    fn fixture(sensor_frame: ForceFrame) -> Fixture {
        let robot = Robot::paper_arm();
        let controller = Controller::new(robot.clone(), Preset::Default.params()).unwrap();
        let arm = dragteach_drivers::arm::open(&DeviceSpec::parse("sim").unwrap(), &robot).unwrap();
        let (cmd_tx, cmd_rx) = mpsc::sync_channel(64);
        let (sensor_tx, sensor_rx) = mpsc::sync_channel(64);
        let (snap_tx, snap_rx) = mpsc::sync_channel(16);
        let stop = Arc::new(AtomicBool::new(false));
        let estop = Arc::new(AtomicU64::new(0));
        let io = LoopIo {
            commands: cmd_rx,
            sensor: sensor_rx,
            snapshots: snap_tx,
            stop: stop.clone(),
            estop: estop.clone(),
        };
        let config = LoopConfig {
            period: Duration::from_millis(1),
            spin: Duration::from_micros(100),
            publish_every: 5,
            deadman_s: 0.25,
            sensor_frame,
        };
        Fixture {
            controller,
            arm,
            io,
            config,
            cmd_tx,
            sensor_tx,
            snap_rx,
            stop,
            estop,
        }
    }

    /// Runs the loop with a steady sensor force in `frame` for `ticks` ticks; the end
    /// effector's displacement.
    fn displacement_under(frame: ForceFrame, force_n: [f64; 3], ticks: u64) -> Vec3 {
        let Fixture {
            controller,
            arm,
            io,
            config,
            // Kept open for the whole run, as a bridge's async side would.
            cmd_tx: _cmd_tx,
            sensor_tx,
            snap_rx,
            stop,
            ..
        } = fixture(frame);
        let clock = Instant::now();
        let looped = std::thread::spawn(move || run(controller, arm, &config, clock, &io));
        let watch = {
            let stop = stop.clone();
            std::thread::spawn(move || {
                let (mut first, mut last) = (None, None);
                for snap in snap_rx {
                    let p = Vec3::new(snap.position_m[0], snap.position_m[1], snap.position_m[2]);
                    first.get_or_insert(p);
                    last = Some(p);
                    if snap.tick >= ticks {
                        stop.store(true, Ordering::Relaxed);
                    }
                }
                last.unwrap() - first.unwrap()
            })
        };
        let give_up = Instant::now() + Duration::from_secs(60);
        while !stop.load(Ordering::Relaxed) && Instant::now() < give_up {
            let t_s = clock.elapsed().as_secs_f64();
            let _ = sensor_tx.try_send(SensorEvent::Sample { force_n, t_s });
            std::thread::sleep(Duration::from_millis(10));
        }
        stop.store(true, Ordering::Relaxed);
        looped.join().unwrap();
        watch.join().unwrap()
    }

    #[test]
    fn a_tool_frame_sensor_pushes_along_the_tool_axes() {
        // Along the tool's x axis, the last link: at home it points down and out, at
        // ε = q2 + q3 + q4 = −0.9 rad in the arm's plane.
        let d_tool = displacement_under(ForceFrame::Tool, [12.0, 0.0, 0.0], 1500);
        let d_base = displacement_under(ForceFrame::Base, [12.0, 0.0, 0.0], 1500);
        let eps: f64 = 0.8 - 0.5 - 1.2;
        let along = Vec3::new(eps.cos(), 0.0, eps.sin());
        assert!(
            d_tool.norm() > 0.02 && d_base.norm() > 0.02,
            "{d_tool:?} {d_base:?}"
        );
        assert!(
            d_tool.normalize().dot(&along) > 0.95,
            "tool frame moved {d_tool:?}, expected along {along:?}"
        );
        assert!(
            d_base.normalize().dot(&Vec3::x()) > 0.95,
            "base frame moved {d_base:?}"
        );
    }

    /// Runs the loop for `ticks` ticks with commands and samples coming in; the allocations
    /// the loop thread made.
    fn allocations_over(ticks: u64) -> (u64, LoopSummary) {
        let Fixture {
            controller,
            arm,
            io,
            config,
            cmd_tx,
            sensor_tx,
            snap_rx,
            stop,
            estop,
        } = fixture(ForceFrame::Base);
        let clock = Instant::now();
        let looped = std::thread::spawn(move || {
            let mut summary = None;
            let counted = allocation_counter::measure(|| {
                summary = Some(run(controller, arm, &config, clock, &io));
            });
            (counted.count_total, summary.unwrap())
        });
        let drain = {
            let stop = stop.clone();
            std::thread::spawn(move || {
                let mut seen = 0;
                for snap in snap_rx {
                    seen += 1;
                    if snap.tick >= ticks {
                        stop.store(true, Ordering::Relaxed);
                    }
                }
                seen
            })
        };
        let mut i = 0u32;
        // Ticks, not time: a loaded machine gives the loop fewer of them.
        let give_up = Instant::now() + Duration::from_secs(60);
        while !stop.load(Ordering::Relaxed) && Instant::now() < give_up {
            let t_s = clock.elapsed().as_secs_f64();
            let _ = sensor_tx.try_send(SensorEvent::Sample {
                force_n: [0.0, 8.0 * (f64::from(i) * 0.05).sin(), 0.0],
                t_s,
            });
            let _ = cmd_tx.try_send(LoopCommand::VirtualForce {
                force_n: [1.0, 0.0, 0.0],
                t_s,
            });
            if i.is_multiple_of(20) {
                let _ = cmd_tx.try_send(LoopCommand::SetParams(Preset::Paper.params()));
            }
            // Replays, the e-stop and resets: every path of the loop, again and again.
            match i % 30 {
                3..=12 => {
                    let _ = cmd_tx.try_send(LoopCommand::Track(Some([0.5, 0.1, 0.4])));
                }
                13 => {
                    let _ = cmd_tx.try_send(LoopCommand::Track(None));
                }
                15 => {
                    estop.fetch_add(1, Ordering::AcqRel);
                }
                20 => {
                    let presses = estop.load(Ordering::Acquire);
                    let _ = cmd_tx.try_send(LoopCommand::Reset { presses });
                }
                _ => {}
            }
            i += 1;
            std::thread::sleep(Duration::from_millis(10));
        }
        stop.store(true, Ordering::Relaxed);
        let result = looped.join().unwrap();
        assert!(result.1.stats.cycles >= ticks, "{:?}", result.1);
        assert!(drain.join().unwrap() > 0);
        result
    }

    #[test]
    fn the_loop_allocates_nothing_per_tick() {
        let (short, s1) = allocations_over(300);
        let (long, s2) = allocations_over(1500);
        // The counter works: setting up (histograms) allocates.
        assert!(short > 0);
        assert_eq!(
            short, long,
            "allocations grew with the number of ticks ({} vs {} ticks)",
            s1.stats.cycles, s2.stats.cycles
        );
        assert!(s2.rested && s2.disabled);
    }

    /// How a test arm answers a quick stop.
    #[derive(Debug, Clone, Copy, PartialEq)]
    enum StopBehaviour {
        /// It refuses it (an error, say a drive that did not answer).
        Refuses,
        /// It says yes, stays enabled and runs on (joint 1 at 0.5 rad/s, whatever the target).
        RunsOn,
    }

    /// An arm that follows its targets like the simulated one until a quick stop, and then
    /// misbehaves; disabled, it stands still. What it was told is recorded.
    struct BadStopArm {
        arm: dragteach_core::SimArm,
        enabled: bool,
        stopped: bool,
        behaviour: StopBehaviour,
        disabled_at: Arc<std::sync::Mutex<Option<Instant>>>,
    }

    impl ArmDriver for BadStopArm {
        fn enable(&mut self) -> Result<(), dragteach_drivers::arm::ArmError> {
            self.enabled = true;
            Ok(())
        }
        fn disable(&mut self) -> Result<(), dragteach_drivers::arm::ArmError> {
            self.enabled = false;
            let mut at = self.disabled_at.lock().unwrap();
            at.get_or_insert_with(Instant::now);
            Ok(())
        }
        fn quick_stop(&mut self) -> Result<(), dragteach_drivers::arm::ArmError> {
            self.stopped = true;
            match self.behaviour {
                StopBehaviour::Refuses => {
                    Err(dragteach_drivers::arm::ArmError::NoResponse { joint: 2 })
                }
                StopBehaviour::RunsOn => Ok(()),
            }
        }
        fn actual(&mut self) -> Result<JointVector, dragteach_drivers::arm::ArmError> {
            Ok(*self.arm.q())
        }
        fn cycle(
            &mut self,
            target: &JointVector,
            dt_s: f64,
        ) -> Result<(), dragteach_drivers::arm::ArmError> {
            if !self.enabled {
                return Err(dragteach_drivers::arm::ArmError::NotEnabled);
            }
            if self.stopped {
                let mut q = *self.arm.q();
                q[0] += 0.5 * dt_s;
                self.arm.set_q(q);
            } else {
                self.arm.step(target, dt_s);
            }
            Ok(())
        }
        fn status(&self) -> dragteach_drivers::arm::ArmStatus {
            dragteach_drivers::arm::ArmStatus {
                enabled: self.enabled,
                faulted: false,
            }
        }
    }

    /// A drag on a [`BadStopArm`], then an e-stop: when the drives were disabled (after the
    /// press, s), and the snapshots from the press on.
    fn estop_on_a_bad_arm(behaviour: StopBehaviour) -> (Option<f64>, Vec<Snapshot>) {
        let f = fixture(ForceFrame::Base);
        let robot = Robot::paper_arm();
        let disabled_at = Arc::new(std::sync::Mutex::new(None));
        let arm = Box::new(BadStopArm {
            arm: dragteach_core::SimArm::new(&robot, robot.home()),
            enabled: false,
            stopped: false,
            behaviour,
            disabled_at: disabled_at.clone(),
        });
        let (controller, config, io) = (f.controller, f.config, f.io);
        let clock = Instant::now();
        let looped = std::thread::spawn(move || run(controller, arm, &config, clock, &io));
        let mut pressed: Option<Instant> = None;
        let mut after = Vec::new();
        let give_up = Instant::now() + Duration::from_secs(60);
        while Instant::now() < give_up {
            let t_s = clock.elapsed().as_secs_f64();
            let _ = f.sensor_tx.try_send(SensorEvent::Sample {
                force_n: [0.0, 15.0, 0.0],
                t_s,
            });
            while let Ok(snap) = f.snap_rx.try_recv() {
                if pressed.is_some() {
                    after.push(snap);
                } else if snap.tick > 400 {
                    f.estop.fetch_add(1, Ordering::AcqRel);
                    pressed = Some(Instant::now());
                }
            }
            if pressed.is_some_and(|p| p.elapsed() > Duration::from_millis(1500)) {
                break;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        f.stop.store(true, Ordering::Relaxed);
        looped.join().unwrap();
        let pressed = pressed.expect("the drag ran");
        let disabled = *disabled_at.lock().unwrap();
        // The disable at shutdown does not count.
        let disabled = disabled
            .map(|d| d.duration_since(pressed).as_secs_f64())
            .filter(|&s| s < 1.4);
        (disabled, after)
    }

    #[test]
    fn a_refused_quick_stop_disables_the_drives_at_once_and_is_an_arm_fault() {
        let (disabled, after) = estop_on_a_bad_arm(StopBehaviour::Refuses);
        let d = disabled.expect("the drives were disabled");
        assert!(d < 0.05, "disabled {d} s after the press");
        assert!(after.len() > 50);
        // The arm stands still from then on and every state says why.
        let last = after.last().unwrap().q_rad;
        for s in after.iter().skip(5) {
            assert_eq!(s.q_rad, last, "moved at t = {}", s.t_s);
            assert!(s.faults.arm && s.mode == Mode::EStopped, "{:?}", s.faults);
        }
    }

    #[test]
    fn a_quick_stop_the_arm_runs_through_is_escalated_to_disable_voltage() {
        let (disabled, after) = estop_on_a_bad_arm(StopBehaviour::RunsOn);
        // Allowed: twice the 0.2 s the arm needs to stop, plus 0.2 s.
        let d = disabled.expect("the drives were disabled");
        assert!((0.55..1.0).contains(&d), "disabled {d} s after the press");
        let t0 = after[0].t_s;
        let moving_until = after
            .windows(2)
            .filter(|w| w[1].q_rad != w[0].q_rad)
            .map(|w| w[1].t_s - t0)
            .fold(0.0, f64::max);
        assert!(
            (0.5..1.0).contains(&moving_until),
            "the runaway ran until {moving_until} s"
        );
        let last = after.last().unwrap();
        assert!(last.faults.arm, "reported: {:?}", last.faults);
        let early = after.iter().find(|s| s.t_s - t0 > 0.1).unwrap();
        assert!(!early.faults.arm, "not before its time is up");
    }
}
