//! The driver over emulated drives on an in-memory bus: following, faults, a tick that
//! allocates nothing.
#![allow(clippy::unwrap_used)]

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use dragteach_canopen::cia402::{DriveState, rad_from_counts};
use dragteach_canopen::emulator::{EmulatedBus, EmulatedDrive, MemoryTransport, memory_pair};

use super::*;

/// Emulated drives stepped by a thread, as a bus would run beside the control loop.
struct Drives {
    bus: Arc<Mutex<EmulatedBus<MemoryTransport>>>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Drives {
    fn start(drives: Vec<EmulatedDrive>, end: MemoryTransport) -> Self {
        let bus = Arc::new(Mutex::new(EmulatedBus::new(end, drives)));
        let stop = Arc::new(AtomicBool::new(false));
        let thread = {
            let (bus, stop) = (bus.clone(), stop.clone());
            std::thread::spawn(move || {
                let epoch = Instant::now();
                while !stop.load(Ordering::Relaxed) {
                    bus.lock().unwrap().step(epoch.elapsed());
                    std::thread::sleep(Duration::from_micros(200));
                }
            })
        };
        Self {
            bus,
            stop,
            thread: Some(thread),
        }
    }

    fn state(&self, node: u8) -> DriveState {
        self.bus.lock().unwrap().drive(node).unwrap().state()
    }
}

impl Drop for Drives {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

const PERIOD: Duration = Duration::from_millis(3);

fn ticks(arm: &mut CanopenArmDriver, n: usize, target: Option<&JointVector>) {
    for _ in 0..n {
        std::thread::sleep(PERIOD);
        let q = arm.actual().unwrap();
        if arm.status().enabled {
            let _ = arm.cycle(target.unwrap_or(&q), PERIOD.as_secs_f64());
        }
    }
}

#[test]
fn a_tick_of_the_driver_allocates_nothing() {
    let (a, b) = memory_pair();
    let drives = Drives::start((3..=6).map(|n| EmulatedDrive::new(n, 0)).collect(), b);
    let mut config = MasterConfig::new(vec![3, 4, 5, 6], vec![]);
    config.period = PERIOD;
    config.max_missed_tpdo = 200;
    config.sync_window = Duration::from_millis(500);
    config.heartbeat_timeout = Duration::from_secs(2);
    config.watchdog_ms = 2_000;
    let mut arm =
        CanopenArmDriver::start(Box::new(a), config, 4, JointMap::identity(), false).unwrap();
    let _ = arm.actual().unwrap();
    arm.enable().unwrap();
    ticks(&mut arm, 30, None);
    assert!(arm.status().enabled);
    let mut target = arm.actual().unwrap();
    target[0] += 0.01;
    let mut moved = Err(ArmError::BadTarget);
    let n = allocation_counter::measure(|| {
        for _ in 0..300 {
            std::thread::sleep(PERIOD);
            let _ = arm.actual();
            let _ = arm.cycle(&target, PERIOD.as_secs_f64());
        }
        moved = arm.actual().map(|q| q[0]);
    })
    .count_total;
    assert_eq!(n, 0, "allocations in actual/cycle");
    assert!((moved.unwrap() - target[0]).abs() < 1e-3);
    drop(drives);
}

#[test]
fn the_driver_enables_on_the_second_call_follows_and_stops_on_a_fault() {
    let (a, b) = memory_pair();
    let start = [10_000, -20_000, 30_000, 0];
    let drives = Drives::start(
        (3..=6)
            .zip(start)
            .map(|(n, p)| EmulatedDrive::new(n, p))
            .collect(),
        b,
    );
    let mut config = MasterConfig::new(vec![3, 4, 5, 6], vec![]);
    // Four modules at 500 kbit/s: 3 ms.
    config.period = PERIOD;
    // Loose windows: the test shares the machine with other builds.
    config.max_missed_tpdo = 200;
    config.sync_window = Duration::from_millis(500);
    config.heartbeat_timeout = Duration::from_secs(2);
    let mut map = JointMap::identity();
    // Joint 1 (node 4) turns the other way, 10° off the model's zero.
    map.sign[1] = -1.0;
    map.offset_rad[1] = 10f64.to_radians();
    let mut arm = CanopenArmDriver::start(Box::new(a), config, 4, map, false).unwrap();
    // The loop's enable at start, before its first tick, is ignored; a later one enables.
    arm.enable().unwrap();
    let q0 = arm.actual().unwrap();
    // Drive −20° = −(model) + 10°: the model's joint 1 is at 30°.
    assert!((q0[1] - 30f64.to_radians()).abs() < 1e-9, "{}", q0[1]);
    assert!((q0[0] - rad_from_counts(10_000)).abs() < 1e-9);

    ticks(&mut arm, 20, None);
    assert!(!arm.status().enabled);
    assert_eq!(drives.state(3), DriveState::SwitchOnDisabled);
    let mut target = q0;
    target[0] += 2f64.to_radians();
    target[1] += 1f64.to_radians();
    assert_eq!(arm.cycle(&target, 1e-3), Err(ArmError::NotEnabled));
    arm.enable().unwrap();
    ticks(&mut arm, 20, None);
    assert!(arm.status().enabled);
    assert_eq!(drives.state(6), DriveState::OperationEnabled);

    // One SYNC a tick, whether the tick holds (in `actual`) or sends targets.
    let syncs = arm.master.syncs();
    ticks(&mut arm, 200, Some(&target));
    assert_eq!(arm.master.syncs() - syncs, 200);
    let q = arm.actual().unwrap();
    assert!((q[0] - target[0]).abs() < 0.05f64.to_radians(), "{}", q[0]);
    assert!((q[1] - target[1]).abs() < 0.05f64.to_radians(), "{}", q[1]);
    // +1° on the model's joint 1 is −1° on its drive.
    let p4 = drives
        .bus
        .lock()
        .unwrap()
        .drive(4)
        .unwrap()
        .position_counts();
    assert!((p4 + 21_000).abs() < 50, "{p4}");

    let mut nan = target;
    nan[2] = f64::NAN;
    assert_eq!(arm.cycle(&nan, 1e-3), Err(ArmError::BadTarget));

    drives
        .bus
        .lock()
        .unwrap()
        .inject_fault(4, dragteach_canopen::emulator::EMCY_FOLLOWING_ERROR);
    ticks(&mut arm, 10, Some(&target));
    let s = arm.status();
    assert!(s.faulted && !s.enabled, "{s:?}");
    assert_eq!(drives.state(3), DriveState::QuickStopActive);
    assert_eq!(drives.state(4), DriveState::Fault);
    assert!(matches!(
        arm.last_event,
        Some(Error::Emergency { .. } | Error::DriveFault { .. })
    ));
    assert_eq!(
        arm.arm_error(Error::Emergency {
            node: 4,
            code: 0x8611,
            register: 1
        }),
        ArmError::DriveFault {
            joint: 1,
            code: 0x8611
        }
    );

    arm.disable().unwrap();
    drop(arm);
    std::thread::sleep(Duration::from_millis(10));
    assert_eq!(drives.state(3), DriveState::SwitchOnDisabled);
}
