//! The loop on the simulated arm and on arms that misbehave: the force frames, no allocation
//! per tick, and the escalation of a quick stop that fails.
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
    retired_rx: mpsc::Receiver<Box<ProgramRun>>,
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
    let (retired_tx, retired_rx) = mpsc::sync_channel(4);
    let stop = Arc::new(AtomicBool::new(false));
    let estop = Arc::new(AtomicU64::new(0));
    let io = LoopIo {
        commands: cmd_rx,
        sensor: sensor_rx,
        snapshots: snap_tx,
        retired: retired_tx,
        stop: stop.clone(),
        estop: estop.clone(),
        record: None,
    };
    let config = LoopConfig {
        period: Duration::from_millis(1),
        spin: Duration::from_micros(100),
        publish_every: 5,
        deadman_s: 0.25,
        sensor_frame,
        tool_orientation: None,
    };
    Fixture {
        controller,
        arm,
        io,
        config,
        cmd_tx,
        sensor_tx,
        snap_rx,
        retired_rx,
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
        let _ = sensor_tx.try_send(SensorEvent::Sample {
            force_n,
            torque_nm: [0.0; 3],
            t_s,
        });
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

/// A run of a two-waypoint program near home, from home (planned on the test's thread: a
/// run is allocated by the loop's sender).
fn program_run(controller: &Controller) -> ProgramRun {
    use dragteach_teach::{CheckContext, Program, Waypoint, plan};
    let robot = controller.robot();
    let mut program = Program::new("near home".into());
    for dq in [[0.2, 0.0, 0.0, 0.0], [0.2, -0.1, 0.1, 0.0]] {
        let mut q = robot.home();
        for (i, d) in dq.iter().enumerate() {
            q[i] += d;
        }
        program
            .waypoints
            .push(Waypoint::taught(robot, &q, String::new()));
    }
    let cx = CheckContext {
        robot,
        params: controller.params(),
        safety: controller.safety(),
    };
    let plan = plan(&program, &cx).unwrap();
    ProgramRun::start(&plan, robot, &robot.home(), 1.0).unwrap()
}

/// Runs the loop for `ticks` ticks with commands and samples coming in; the allocations
/// the loop thread made.
fn allocations_over(ticks: u64) -> (u64, LoopSummary) {
    allocations_recorded(ticks, None)
}

/// [`allocations_over`], the loop handing its state to `record` every tick.
fn allocations_recorded(
    ticks: u64,
    record: Option<crate::record::TickQueue>,
) -> (u64, LoopSummary) {
    let Fixture {
        controller,
        arm,
        mut io,
        config,
        cmd_tx,
        sensor_tx,
        snap_rx,
        retired_rx,
        stop,
        estop,
    } = fixture(ForceFrame::Tool);
    let run_template = program_run(&controller);
    // A calibration pose near home, and a payload taken off the tool-frame samples.
    let mut pose = controller.robot().home();
    pose[3] += 0.2;
    let tool = dragteach_core::payload::Payload {
        mass_kg: 0.8,
        com_m: [0.0, 0.0, 0.05],
        force_bias_n: [0.3, 0.0, 0.0],
        torque_bias_nm: [0.0; 3],
    };
    io.record = record;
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
            let (mut seen, mut running) = (0, 0);
            for snap in snap_rx {
                seen += 1;
                if snap
                    .program
                    .is_some_and(|p| p.phase != dragteach_protocol::ProgramPhase::Stopped)
                {
                    running += 1;
                }
                if snap.tick >= ticks {
                    stop.store(true, Ordering::Relaxed);
                }
            }
            (seen, running)
        })
    };
    let mut i = 0u32;
    // Ticks, not time: a loaded machine gives the loop fewer of them.
    let give_up = Instant::now() + Duration::from_secs(60);
    while !stop.load(Ordering::Relaxed) && Instant::now() < give_up {
        let t_s = clock.elapsed().as_secs_f64();
        let _ = sensor_tx.try_send(SensorEvent::Sample {
            force_n: [0.0, 8.0 * (f64::from(i) * 0.05).sin(), 0.0],
            torque_nm: [0.0; 3],
            t_s,
        });
        let _ = cmd_tx.try_send(LoopCommand::VirtualForce {
            force_n: [1.0, 0.0, 0.0],
            torque_n_m: [0.0, 0.2, 0.0],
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
            // A program's run and every command to it.
            21 => {
                let run = Box::new(run_template.clone());
                let _ = cmd_tx.try_send(LoopCommand::RunProgram(run));
            }
            23 => {
                let _ = cmd_tx.try_send(LoopCommand::Program(ProgramCommand::Pause));
            }
            24 => {
                let _ = cmd_tx.try_send(LoopCommand::Program(ProgramCommand::Step));
            }
            26 => {
                let _ = cmd_tx.try_send(LoopCommand::Program(ProgramCommand::Resume));
            }
            27 => {
                let _ = cmd_tx.try_send(LoopCommand::Program(ProgramCommand::SetOverride(0.5)));
            }
            // The payload calibration's paths: a tare, a payload, a pose held and let go.
            0 => {
                let _ = sensor_tx.try_send(SensorEvent::Fault(SensorFault::Taring));
            }
            1 => {
                let _ = cmd_tx.try_send(LoopCommand::SetPayload {
                    payload: Some(tool),
                    fitted: i % 60 == 1,
                });
            }
            16 => {
                let _ = cmd_tx.try_send(LoopCommand::HoldAt(Some(pose)));
            }
            18 => {
                let _ = cmd_tx.try_send(LoopCommand::HoldAt(None));
            }
            29 => {
                let _ = cmd_tx.try_send(LoopCommand::Program(ProgramCommand::Stop));
            }
            _ => {}
        }
        // The runs the loop is done with are freed here, as the bridge's forwarder does.
        while retired_rx.try_recv().is_ok() {}
        i += 1;
        std::thread::sleep(Duration::from_millis(10));
    }
    stop.store(true, Ordering::Relaxed);
    let result = looped.join().unwrap();
    assert!(result.1.stats.cycles >= ticks, "{:?}", result.1);
    let (seen, running) = drain.join().unwrap();
    assert!(seen > 0);
    // The long count covers runs of the program (the short one may end before the first).
    if ticks > 1000 {
        assert!(running > 0, "no state showed the program running");
    }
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

#[test]
fn a_full_recording_queue_drops_and_counts_and_the_loop_keeps_time_without_allocating() {
    // A queue nobody drains: it fills after 64 ticks, and every tick after drops its copy.
    let (queue, rx) = crate::record::tick_queue(64);
    let (short, _) = allocations_recorded(300, Some(queue.clone()));
    let dropped_short = queue.dropped();
    let (queue2, rx2) = crate::record::tick_queue(64);
    let (long, s2) = allocations_recorded(1500, Some(queue2.clone()));
    assert_eq!(short, long, "allocations grew with the ticks recorded");
    assert!(dropped_short + 64 >= 300, "dropped {dropped_short}");
    // Every tick past the queue's 64 was dropped and counted, none waited for.
    assert_eq!(queue2.dropped() + 64, s2.stats.cycles, "{:?}", s2.stats);
    assert!(s2.rested && s2.disabled);
    assert_eq!(rx.try_iter().count(), 64);
    assert_eq!(rx2.try_iter().count(), 64);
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
            torque_nm: [0.0; 3],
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
    // States over more than a second after the press (on a loaded machine fewer come than
    // the loop's rate would give: the queue drops what this thread is too late to take).
    assert!(
        after.len() > 10 && after[after.len() - 1].t_s - after[0].t_s > 1.0,
        "{} states after the press",
        after.len()
    );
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
