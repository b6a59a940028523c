//! The master against emulated drives on an in-memory bus, in simulated time.

#![allow(clippy::unwrap_used)]

use std::time::Duration;

use crate::cia301::NmtState;
use crate::cia402::DriveState;
use crate::emulator::{
    EMCY_FOLLOWING_ERROR, EmulatedBus, EmulatedDrive, MemoryTransport, memory_pair,
};
use crate::{CanFrame, Error, Master, MasterConfig, Phase};

const DRIVEN: [u8; 4] = [3, 4, 5, 6];
const START: [i32; 4] = [1_000, -2_000, 30_000, 0];
/// Locked nodes: node 7 starts away from where it is held, node 8 at it.
const LOCKED: [(u8, i32); 2] = [(7, 0), (8, 12_000)];
const LOCKED_START: [i32; 2] = [400, 12_000];
const PERIOD: Duration = Duration::from_millis(1);

struct Rig {
    master: Master<MemoryTransport>,
    bus: EmulatedBus<MemoryTransport>,
    now: Duration,
}

impl Rig {
    fn new(configure: impl FnOnce(&mut MasterConfig, &mut Vec<EmulatedDrive>)) -> Self {
        let (a, b) = memory_pair();
        let mut config = MasterConfig::new(DRIVEN.to_vec(), LOCKED.to_vec());
        let mut drives: Vec<EmulatedDrive> = DRIVEN
            .iter()
            .zip(START)
            .chain(LOCKED.iter().map(|(n, _)| n).zip(LOCKED_START))
            .map(|(n, p)| EmulatedDrive::new(*n, p))
            .collect();
        configure(&mut config, &mut drives);
        Self {
            master: Master::new(a, config).unwrap(),
            bus: EmulatedBus::new(b, drives),
            now: Duration::ZERO,
        }
    }

    /// Starts and waits for the master to run (or fail).
    fn start(&mut self) {
        self.master.start(self.now);
        for _ in 0..500 {
            self.now += PERIOD;
            self.bus.step(self.now);
            self.master.poll(self.now);
            if self.master.phase() != Phase::Configuring {
                // Deliver the NMT start.
                self.bus.step(self.now);
                return;
            }
        }
        panic!("start-up did not end");
    }

    /// One control period: take in, send RPDOs + SYNC, the drives answer.
    fn cycle(&mut self, targets: Option<&[i32]>) -> Result<(), Error> {
        self.now += PERIOD;
        self.master.poll(self.now);
        let r = self.master.cycle(self.now, targets);
        self.bus.step(self.now);
        r
    }

    fn cycles(&mut self, n: usize, targets: Option<&[i32]>) {
        for _ in 0..n {
            let _ = self.cycle(targets);
        }
    }

    fn drive(&mut self, node: u8) -> &mut EmulatedDrive {
        self.bus.drive(node).unwrap()
    }

    fn events(&mut self) -> Vec<Error> {
        std::iter::from_fn(|| self.master.take_event()).collect()
    }

    fn enabled_rig() -> Self {
        let mut r = Self::new(|_, _| {});
        r.start();
        r.cycles(5, None);
        r.master.enable().unwrap();
        r.cycles(10, None);
        assert!(r.master.is_enabled(), "{:?}", r.events());
        r
    }
}

#[test]
fn startup_configures_every_drive_and_enables_only_when_asked() {
    let mut r = Rig::new(|_, _| {});
    r.start();
    assert_eq!(r.master.phase(), Phase::Running, "{:?}", r.events());
    for node in [3, 4, 5, 6, 7, 8] {
        let d = r.drive(node);
        assert_eq!(d.mode(), 8, "node {node}: cyclic synchronous position");
        assert_eq!(d.heartbeat_ms(), 100);
        assert_eq!(d.nmt(), NmtState::Operational);
        // 18 writes: mode, 7 for RPDO1, 7 for TPDO1, heartbeat, interpolation period.
        assert_eq!(d.sdo_writes, 18, "node {node}");
    }
    // Cycling without an enable leaves the drives where they are, power off.
    r.cycles(50, Some(&[9_000; 4]));
    assert!(!r.master.is_enabled());
    for (node, p) in DRIVEN.iter().zip(START) {
        let d = r.drive(*node);
        assert_eq!(d.state(), DriveState::SwitchOnDisabled);
        assert_eq!(d.position_counts(), p);
        assert!(d.syncs >= 49);
    }
    assert!(r.master.all_positions_known());
    assert_eq!(r.master.actual_counts(2), Some(START[2]));
    assert!(r.events().is_empty());

    r.master.enable().unwrap();
    let mut cycles = 0;
    while !r.master.is_enabled() {
        r.cycle(None).unwrap();
        cycles += 1;
        assert!(cycles < 10, "not enabled after 10 cycles");
    }
    // Shutdown, switch on, enable operation: three SYNCs, and a fourth for the TPDO.
    assert!(cycles <= 5, "{cycles}");
    for (node, p) in DRIVEN.iter().zip(START) {
        let d = r.drive(*node);
        assert_eq!(d.state(), DriveState::OperationEnabled);
        assert_eq!(d.position_counts(), p, "enabling must not move node {node}");
    }
}

#[test]
fn cyclic_targets_are_followed_and_locked_joints_held() {
    let mut r = Rig::enabled_rig();
    let targets = [3_000, -4_000, 25_000, 1_500];
    r.cycles(300, Some(&targets));
    assert!(r.master.fault().is_none(), "{:?}", r.events());
    for (i, (node, t)) in DRIVEN.iter().zip(targets).enumerate() {
        let p = r.drive(*node).position_counts();
        assert!((p - t).abs() <= 20, "node {node} at {p}, target {t}");
        let a = r.master.actual_counts(i).unwrap();
        assert!((a - p).abs() <= 20);
    }
    // The locked node that started off its hold position went there; the other stayed.
    assert!(
        r.drive(7).position_counts().abs() <= 5,
        "{}",
        r.drive(7).position_counts()
    );
    assert_eq!(r.drive(8).position_counts(), 12_000);
}

#[test]
fn targets_are_rate_limited_so_a_jump_does_not_jerk_the_arm() {
    let mut r = Rig::enabled_rig();
    r.cycle(Some(&[1_000_000, -2_000, 30_000, 0])).unwrap();
    r.cycle(Some(&[1_000_000, -2_000, 30_000, 0])).unwrap();
    // 100 counts (0.1°) a cycle at most.
    assert_eq!(r.master.target_counts(0), Some(START[0] + 200));
    assert_eq!(r.drive(3).target_counts(), START[0] + 200);
}

#[test]
fn a_fault_in_one_drive_quick_stops_all_and_is_reported_with_its_code() {
    let mut r = Rig::enabled_rig();
    r.cycles(20, Some(&[2_000, -1_000, 31_000, 500]));
    r.bus.inject_fault(4, EMCY_FOLLOWING_ERROR);
    let result = r.cycle(Some(&[2_000, -1_000, 31_000, 500]));
    let expected = Error::Emergency {
        node: 4,
        code: 0x8611,
        register: 0x01,
    };
    assert_eq!(result, Err(expected));
    assert_eq!(r.master.fault(), Some(expected));
    assert!(expected.to_string().contains("following error"));
    assert!(!r.master.is_enabled());
    r.cycles(3, Some(&[9_000; 4]));
    for node in [3, 5, 6, 7, 8] {
        let d = r.drive(node);
        assert_eq!(d.state(), DriveState::QuickStopActive, "node {node}");
        assert!(d.quick_stops >= 1);
    }
    assert_eq!(r.drive(4).state(), DriveState::Fault);
    assert_eq!(r.drive(4).error_code(), 0x8611);
    let held: Vec<i32> = DRIVEN
        .iter()
        .map(|n| r.bus.drive(*n).unwrap().position_counts())
        .collect();
    r.cycles(50, Some(&[9_000; 4]));
    let after: Vec<i32> = DRIVEN
        .iter()
        .map(|n| r.bus.drive(*n).unwrap().position_counts())
        .collect();
    assert_eq!(held, after, "stopped drives must not move");
    let events = r.events();
    assert!(events.contains(&expected), "{events:?}");
    // The drive's statusword fault is reported too.
    assert!(
        events
            .iter()
            .any(|e| matches!(e, Error::DriveFault { node: 4, .. }))
    );

    // An explicit enable resets the fault and brings everything back.
    r.master.enable().unwrap();
    r.cycles(12, None);
    assert!(r.master.is_enabled(), "{:?}", r.events());
    assert_eq!(r.drive(4).state(), DriveState::OperationEnabled);
    assert_eq!(r.drive(4).error_code(), 0);
}

#[test]
fn an_optional_sdo_abort_is_reported_and_start_up_goes_on() {
    let mut r = Rig::new(|_, drives| {
        drives[2].refuse.push((0x1017, 0, 0x0609_0030));
    });
    r.start();
    assert_eq!(r.master.phase(), Phase::Running);
    let events = r.events();
    assert_eq!(
        events,
        vec![Error::SdoAbort {
            node: 5,
            index: 0x1017,
            subindex: 0,
            code: 0x0609_0030
        }]
    );
    // Its heartbeat is not monitored: no false "lost" after the timeout.
    r.master.enable().unwrap();
    r.cycles(600, None);
    assert!(r.master.is_enabled(), "{:?}", r.events());
}

#[test]
fn a_required_sdo_abort_fails_start_up_without_starting_the_drives() {
    let mut r = Rig::new(|_, drives| {
        drives[1].refuse.push((0x6060, 0, 0x0609_0030));
    });
    r.start();
    assert_eq!(r.master.phase(), Phase::Failed);
    let e = Error::SdoAbort {
        node: 4,
        index: 0x6060,
        subindex: 0,
        code: 0x0609_0030,
    };
    assert_eq!(r.master.fault(), Some(e));
    assert!(e.to_string().contains("invalid value for parameter"), "{e}");
    assert!(r.master.enable().is_err());
    assert!(r.cycle(None).is_err());
    for node in [3, 4, 5, 6] {
        assert_eq!(r.drive(node).nmt(), NmtState::PreOperational);
    }
}

#[test]
fn an_sdo_timeout_is_reported() {
    let mut r = Rig::new(|_, drives| drives[0].mute = true);
    r.start();
    assert_eq!(r.master.phase(), Phase::Failed);
    assert_eq!(
        r.master.fault(),
        Some(Error::SdoTimeout {
            node: 3,
            index: 0x6060,
            subindex: 0,
            timeout_ms: 100
        })
    );
}

#[test]
fn malformed_frames_are_reported_and_not_fatal() {
    let mut r = Rig::enabled_rig();
    let bad = [
        CanFrame::new(0x183, &[0x37, 0x02, 0x00]).unwrap(), // TPDO too short
        CanFrame::new(0x584, &[0x60, 0x00]).unwrap(),       // SDO too short
        CanFrame::new(0x085, &[0x11]).unwrap(),             // EMCY too short
        CanFrame::new(0x7A0, &[1, 2, 3]).unwrap(),          // nobody's
    ];
    for f in bad {
        r.master.transport_mut().inject_received(f);
    }
    let targets = [1_500, -2_000, 30_000, 0];
    r.cycles(100, Some(&targets));
    assert!(r.master.fault().is_none());
    assert!(r.master.is_enabled());
    let events = r.events();
    assert!(
        events.contains(&Error::BadPdo {
            node: 3,
            len: 3,
            expected: 6
        }),
        "{events:?}"
    );
    assert!(
        events.contains(&Error::BadPdo {
            node: 5,
            len: 1,
            expected: 8
        }),
        "{events:?}"
    );
    assert!((r.drive(3).position_counts() - 1_500).abs() <= 20);
}

#[test]
fn a_silent_drive_stops_all() {
    let mut r = Rig::enabled_rig();
    r.drive(6).mute = true;
    r.cycles(5, None);
    assert_eq!(
        r.master.fault(),
        Some(Error::MissedTpdo { node: 6, cycles: 3 })
    );
    for node in [3, 4, 5, 7, 8] {
        assert_eq!(
            r.drive(node).state(),
            DriveState::QuickStopActive,
            "node {node}"
        );
    }
}

#[test]
fn a_lost_heartbeat_stops_all() {
    let mut r = Rig::enabled_rig();
    r.drive(5).stop_heartbeat();
    r.cycles(500, None);
    assert!(
        matches!(r.master.fault(), Some(Error::HeartbeatLost { node: 5, silent_ms }) if silent_ms > 350),
        "{:?}",
        r.master.fault()
    );
    for node in [3, 4, 6, 7, 8] {
        assert_eq!(
            r.drive(node).state(),
            DriveState::QuickStopActive,
            "node {node}"
        );
    }
}

#[test]
fn a_following_error_beyond_the_limit_stops_all() {
    let mut r = Rig::enabled_rig();
    // Node 3 can hardly move: its target runs away from it.
    r.drive(3).max_velocity_counts_per_s = 1_000.0;
    r.cycles(200, Some(&[100_000, -2_000, 30_000, 0]));
    assert!(
        matches!(
            r.master.fault(),
            Some(Error::FollowingError {
                node: 3,
                limit_counts: 5_000,
                ..
            })
        ),
        "{:?}",
        r.master.fault()
    );
    assert_eq!(r.drive(4).state(), DriveState::QuickStopActive);
}

#[test]
fn a_missed_sync_window_stops_all() {
    let mut r = Rig::enabled_rig();
    r.now += Duration::from_millis(30);
    r.master.poll(r.now);
    assert_eq!(
        r.master.fault(),
        Some(Error::MissedSync {
            gap_ms: 30,
            window_ms: 20
        })
    );
    r.bus.step(r.now);
    assert_eq!(r.drive(3).state(), DriveState::QuickStopActive);
}

#[test]
fn shutdown_disables_every_drive() {
    let mut r = Rig::enabled_rig();
    r.master.shutdown();
    r.bus.step(r.now + PERIOD);
    for node in [3, 4, 5, 6, 7, 8] {
        let d = r.drive(node);
        assert_eq!(d.state(), DriveState::SwitchOnDisabled);
        assert_eq!(d.nmt(), NmtState::PreOperational);
    }
}

#[test]
fn interpolated_position_mode_maps_0x60c1() {
    let mut r = Rig::new(|c, _| c.mode = crate::cia402::ModeOfOperation::InterpolatedPosition);
    r.start();
    assert_eq!(r.master.phase(), Phase::Running);
    assert_eq!(r.drive(3).mode(), 7);
    r.master.enable().unwrap();
    r.cycles(10, None);
    r.cycles(100, Some(&[1_500, -2_000, 30_000, 0]));
    assert!((r.drive(3).position_counts() - 1_500).abs() <= 20);
}

#[test]
fn bad_configurations_are_refused() {
    let (a, _) = memory_pair();
    for (nodes, locked) in [
        (vec![], vec![]),
        (vec![0], vec![]),
        (vec![3, 3], vec![]),
        (vec![3], vec![(3, 0)]),
        (vec![128], vec![]),
    ] {
        assert!(matches!(
            Master::new(a.clone(), MasterConfig::new(nodes, locked)),
            Err(Error::Config { .. })
        ));
    }
}

#[test]
fn the_cycle_allocates_nothing_even_through_faults_and_bad_frames() {
    let mut r = Rig::enabled_rig();
    let targets = [3_000, -4_000, 25_000, 1_500];
    // Warm up: the in-memory queues reach their size.
    r.cycles(200, Some(&targets));
    let mut total = 0;
    for k in 0..2_000 {
        r.now += PERIOD;
        if k == 500 {
            r.master
                .transport_mut()
                .inject_received(CanFrame::new(0x183, &[1, 2, 3]).unwrap());
        }
        if k == 1_000 {
            r.bus.inject_fault(5, EMCY_FOLLOWING_ERROR);
        }
        if k == 1_500 {
            let ((), n) = crate::alloc_count::counting(|| {
                r.master.quick_stop();
                r.master.enable().unwrap();
            });
            total += n;
        }
        let now = r.now;
        let master = &mut r.master;
        let ((), n) = crate::alloc_count::counting(|| {
            master.poll(now);
            let _ = master.cycle(now, Some(&targets));
        });
        total += n;
        r.bus.step(r.now);
    }
    assert!(r.master.syncs() > 2_000);
    assert!(r.master.fault().is_none(), "enabled again after the fault");
    assert_eq!(total, 0, "allocations in poll/cycle");
}
