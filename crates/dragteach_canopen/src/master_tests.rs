//! The master against emulated drives on an in-memory bus, in simulated time.

#![allow(clippy::unwrap_used)]

use std::time::Duration;

use crate::cia301::NmtState;
use crate::cia402::DriveState;
use crate::emulator::{
    Device, EMCY_FOLLOWING_ERROR, EmulatedBus, EmulatedDrive, MemoryTransport, memory_pair,
};
use crate::{CanFrame, Error, Master, MasterConfig, Phase};

const DRIVEN: [u8; 4] = [3, 4, 5, 6];
const START: [i32; 4] = [1_000, -2_000, 30_000, 0];
/// Locked nodes: node 7 starts away from where it is held, node 8 at it.
const LOCKED: [(u8, i32); 2] = [(7, 0), (8, 12_000)];
const LOCKED_START: [i32; 2] = [400, 12_000];
/// The tests' control period: the in-memory bus carries anything, but the master checks the
/// load of a real one: six modules at 1 Mbit/s need 2.1 ms or more.
const PERIOD_BUS_OK: Duration = Duration::from_micros(2_500);
const PERIOD: Duration = PERIOD_BUS_OK;

pub(crate) struct Rig<D = EmulatedDrive> {
    pub master: Master<MemoryTransport>,
    pub bus: EmulatedBus<MemoryTransport, D>,
    pub now: Duration,
}

impl Rig<EmulatedDrive> {
    fn new(configure: impl FnOnce(&mut MasterConfig, &mut Vec<EmulatedDrive>)) -> Self {
        Self::with(EmulatedDrive::new, configure)
    }
}

impl<D: Device> Rig<D> {
    /// The six modules (four driven, two locked) of the model `make`.
    pub fn with(
        make: impl Fn(u8, i32) -> D,
        configure: impl FnOnce(&mut MasterConfig, &mut Vec<D>),
    ) -> Self {
        let (a, b) = memory_pair();
        let mut config = MasterConfig::new(DRIVEN.to_vec(), LOCKED.to_vec());
        // Six modules at 1 ms need 1 Mbit/s and more: the rig's bus is in memory.
        config.bit_per_s = 1_000_000;
        config.period = PERIOD_BUS_OK;
        let mut drives: Vec<D> = DRIVEN
            .iter()
            .zip(START)
            .chain(LOCKED.iter().map(|(n, _)| n).zip(LOCKED_START))
            .map(|(n, p)| make(*n, p))
            .collect();
        configure(&mut config, &mut drives);
        let mut bus = EmulatedBus::new(b, drives);
        bus.record = true;
        Self {
            master: Master::new(a, config).unwrap(),
            bus,
            now: Duration::ZERO,
        }
    }

    /// Starts and waits for the master to run (or fail).
    fn start(&mut self) {
        self.master.start(self.now);
        for _ in 0..2_000 {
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

    fn drive(&mut self, node: u8) -> &mut D {
        self.bus.drive(node).unwrap()
    }

    fn events(&mut self) -> Vec<Error> {
        std::iter::from_fn(|| self.master.take_event()).collect()
    }

    /// Delivers a frame to one drive as if it came over the bus (what it answers goes to
    /// the master).
    fn deliver_to(&mut self, node: u8, f: &CanFrame) {
        let now = self.now;
        let mut out = Vec::new();
        self.drive(node).handle(f, now, &mut |r| out.push(r));
        for r in out {
            self.master.transport_mut().inject_received(r);
        }
    }

    /// Started, cycled, enabled.
    fn enabled(mut self) -> Self {
        self.start();
        assert_eq!(self.master.phase(), Phase::Running, "{:?}", self.events());
        self.cycles(5, None);
        self.master.enable().unwrap();
        self.cycles(10, None);
        assert!(self.master.is_enabled(), "{:?}", self.events());
        self
    }
}

impl Rig<EmulatedDrive> {
    fn enabled_rig() -> Self {
        Self::new(|_, _| {}).enabled()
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
        // 22 writes: mode, 7 for RPDO1, 7 for TPDO1, heartbeat, interpolation period (2),
        // communication cycle period, synchronous window, abort connection, consumer
        // heartbeat.
        assert_eq!(d.sdo_writes, 22, "node {node}");
        assert_eq!(d.cycle_period_us(), 2_500);
        assert_eq!(d.interpolation_period(), (25, -4));
        assert_eq!(
            d.abort_connection(),
            3,
            "quick stop when the master is lost"
        );
        assert_eq!(d.consumer_heartbeat(), Some((127, 100)));
        assert_eq!(d.tpdo_cob_id(), 0x4000_0180 + u32::from(node));
    }
    for node in [3, 8] {
        let id = r.master.identity(node).unwrap();
        assert_eq!(id.device_type, Some(0x0002_0192));
        assert_eq!(id.vendor, Some(0x999));
        assert_eq!(id.serial, Some(u32::from(node)));
        assert_eq!(id.supported_modes, Some(0xE5));
        let text = id.to_string();
        assert!(text.contains("modes pp,pv,hm,ip,csp"), "{text}");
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
fn an_unanswered_sdo_is_tried_three_times_then_fails_the_start_up() {
    let mut r = Rig::new(|_, drives| drives[0].ignore_sdo = true);
    r.start();
    assert_eq!(r.master.phase(), Phase::Failed);
    assert_eq!(
        r.master.fault(),
        Some(Error::SdoTimeout {
            node: 3,
            index: 0x1000,
            subindex: 0,
            timeout_ms: 100
        })
    );
    // On the wire: the upload of 0x1000:00 to node 3, three times.
    let requests = r
        .bus
        .seen
        .iter()
        .filter(|f| f.id() == 0x603 && f.data() == [0x40, 0x00, 0x10, 0x00, 0, 0, 0, 0])
        .count();
    assert_eq!(requests, 3);
    assert!(r.events().contains(&Error::SdoRetry {
        node: 3,
        index: 0x1000,
        subindex: 0,
        attempt: 2
    }));
}

#[test]
fn a_retry_that_is_answered_goes_on() {
    let mut r = Rig::new(|_, drives| drives[1].ignore_sdo = true);
    r.master.start(r.now);
    for _ in 0..50 {
        r.now += PERIOD;
        r.bus.step(r.now);
        r.master.poll(r.now);
    }
    r.drive(4).ignore_sdo = false;
    r.start();
    assert_eq!(r.master.phase(), Phase::Running, "{:?}", r.events());
    assert!(
        r.events()
            .iter()
            .any(|e| matches!(e, Error::SdoRetry { node: 4, .. }))
    );
}

#[test]
fn a_node_that_does_not_boot_fails_the_start_up_before_any_sdo() {
    let mut r = Rig::new(|_, drives| drives[2].mute = true);
    r.start();
    assert_eq!(
        r.master.fault(),
        Some(Error::NoBootUp {
            node: 5,
            timeout_ms: 3_000
        })
    );
    // The reset went to each node; node 5 got no SDO request.
    assert!(
        r.bus
            .seen
            .iter()
            .any(|f| f.id() == 0x000 && f.data() == [0x82, 0x05])
    );
    assert!(!r.bus.seen.iter().any(|f| f.id() == 0x605));
}

#[test]
fn malformed_frames_are_reported_and_not_fatal() {
    let mut r = Rig::enabled_rig();
    let bad = [
        CanFrame::new(0x183, &[0x37, 0x02, 0x00]).unwrap(), // TPDO too short
        CanFrame::new(0x584, &[0x60, 0x00]).unwrap(),       // SDO too short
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
    assert!((r.drive(3).position_counts() - 1_500).abs() <= 20);
}

#[test]
fn a_short_emergency_is_not_dropped_it_stops_all() {
    let mut r = Rig::enabled_rig();
    r.master
        .transport_mut()
        .inject_received(CanFrame::new(0x085, &[0x11, 0x86]).unwrap());
    let before = r.bus.seen.len();
    r.master.poll(r.now + PERIOD);
    assert_eq!(
        r.master.fault(),
        Some(Error::EmergencyMalformed { node: 5, len: 2 })
    );
    // In the same poll: quick stop (0x0002) to all six modules.
    r.bus.step(r.now + PERIOD);
    let stops = r.bus.seen[before..]
        .iter()
        .filter(|f| (0x203..=0x208).contains(&f.id()) && f.data()[..2] == [0x02, 0x00])
        .count();
    assert_eq!(stops, 6);
}

#[test]
fn an_unplugged_adapter_faults_the_arm() {
    let mut r = Rig::enabled_rig();
    r.master.transport_mut().unplug();
    assert!(r.cycle(None).is_err());
    assert_eq!(
        r.master.fault(),
        Some(Error::Io {
            kind: std::io::ErrorKind::BrokenPipe
        })
    );
    assert!(!r.master.is_enabled());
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
fn interpolated_position_mode_maps_0x60c1_and_sets_bit_4() {
    let mut r = Rig::new(|c, _| c.mode = crate::cia402::ModeOfOperation::InterpolatedPosition);
    r.start();
    assert_eq!(r.master.phase(), Phase::Running);
    assert_eq!(r.drive(3).mode(), 7);
    r.master.enable().unwrap();
    r.cycles(10, None);
    r.cycles(100, Some(&[1_500, -2_000, 30_000, 0]));
    assert!((r.drive(3).position_counts() - 1_500).abs() <= 20);
    // The enabled controlword on the wire is 0x001F: bit 4, enable ip mode.
    assert!(
        r.bus
            .seen
            .iter()
            .rev()
            .find(|f| f.id() == 0x203)
            .is_some_and(|f| f.data()[..2] == [0x1F, 0x00])
    );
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
        (vec![127], vec![]),
    ] {
        let mut c = MasterConfig::new(nodes, locked);
        c.period = Duration::from_millis(3);
        assert!(matches!(
            Master::new(a.clone(), c),
            Err(Error::Config { .. })
        ));
    }
    let bad = |f: &dyn Fn(&mut MasterConfig)| {
        let mut c = MasterConfig::new(vec![3], vec![]);
        c.period = Duration::from_millis(3);
        f(&mut c);
        Master::new(a.clone(), c).err()
    };
    assert!(bad(&|_| {}).is_none());
    assert!(matches!(
        bad(&|c| c.period = Duration::from_micros(1_234)),
        Some(Error::Config { .. })
    ));
    assert!(matches!(
        bad(&|c| c.watchdog_ms = 30),
        Some(Error::Config { .. })
    ));
    // Four modules at 1 kHz and 500 kbit/s: 195 % worst case; the error names 2.9 ms.
    let mut c = MasterConfig::new(DRIVEN.to_vec(), vec![]);
    c.period = Duration::from_millis(1);
    let e = Master::new(a.clone(), c).err().unwrap();
    assert!(
        matches!(
            e,
            Error::BusOverload {
                nodes: 4,
                load_percent: 196,
                shortest_us: 2_900,
                ..
            }
        ),
        "{e:?}"
    );
    assert!(e.to_string().contains("at least 2900 µs"), "{e}");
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
            total += allocation_counter::measure(|| {
                r.master.quick_stop();
                r.master.enable().unwrap();
            })
            .count_total;
        }
        let now = r.now;
        let master = &mut r.master;
        total += allocation_counter::measure(|| {
            master.poll(now);
            let _ = master.cycle(now, Some(&targets));
        })
        .count_total;
        r.bus.step(r.now);
    }
    assert!(r.master.syncs() > 2_000);
    assert!(r.master.fault().is_none(), "enabled again after the fault");
    assert_eq!(total, 0, "allocations in poll/cycle");
}

/// The time from `inject` to the first quick stop (controlword 0x0002) on the wire, in
/// simulated time, cycling with `targets`.
fn time_to_quick_stop<D: Device>(
    r: &mut Rig<D>,
    targets: &[i32; 4],
    inject: impl FnOnce(&mut Rig<D>),
) -> Duration {
    let from = r.bus.seen.len();
    let t0 = r.now;
    inject(r);
    for _ in 0..2_000 {
        // What the master sent in reaction to the injection (its own poll included).
        let stopped = r.bus.seen[from..]
            .iter()
            .any(|f| (0x201..=0x27F).contains(&f.id()) && f.data()[..2] == [0x02, 0x00]);
        if stopped {
            return r.now - t0;
        }
        let _ = r.cycle(Some(targets));
    }
    panic!("no quick stop within 2000 cycles: {:?}", r.events());
}

#[test]
fn the_time_from_each_fault_to_quick_stop() {
    let targets = [3_000, -4_000, 25_000, 1_500];
    let mut figures = Vec::new();
    let rig = || {
        let mut r = Rig::enabled_rig();
        r.cycles(20, Some(&targets));
        r
    };
    let period_ms = PERIOD.as_secs_f64() * 1e3;

    let mut r = rig();
    let t = time_to_quick_stop(&mut r, &targets, |r| r.bus.inject_fault(4, 0x2310));
    figures.push(("EMCY (fault class)", t));
    assert!(t <= PERIOD, "{t:?}");

    let mut r = rig();
    let t = time_to_quick_stop(&mut r, &targets, |r| r.drive(6).mute = true);
    figures.push(("TPDO missing (missed=3)", t));
    assert!(t <= 4 * PERIOD, "{t:?}");

    let mut r = rig();
    let t = time_to_quick_stop(&mut r, &targets, |r| r.drive(5).stop_heartbeat());
    figures.push(("heartbeat lost (350 ms)", t));
    assert!(
        t > Duration::from_millis(250) && t <= Duration::from_millis(460),
        "{t:?}"
    );

    let mut r = rig();
    let t = time_to_quick_stop(&mut r, &[100_000, -4_000, 25_000, 1_500], |r| {
        r.drive(3).max_velocity_counts_per_s = 1_000.0;
    });
    figures.push(("following error (5°)", t));
    assert!(t < Duration::from_millis(200), "{t:?}");

    let mut r = rig();
    let t = time_to_quick_stop(&mut r, &targets, |r| {
        r.master
            .transport_mut()
            .inject_received(CanFrame::new(0x706, &[0x7F]).unwrap());
    });
    figures.push(("heartbeat says pre-operational", t));
    assert!(t <= PERIOD, "{t:?}");

    let mut r = rig();
    let t = time_to_quick_stop(&mut r, &targets, |r| {
        r.master
            .transport_mut()
            .inject_received(CanFrame::new(0x703, &[0x00]).unwrap());
    });
    figures.push(("boot-up (a reboot)", t));
    assert!(t <= PERIOD, "{t:?}");

    let mut r = rig();
    let t = time_to_quick_stop(&mut r, &targets, |r| {
        r.now += Duration::from_millis(25);
    });
    figures.push(("SYNC gap beyond 20 ms (after the gap)", t));
    assert!(t <= Duration::from_millis(25) + PERIOD, "{t:?}");

    for (what, t) in &figures {
        eprintln!(
            "fault to quick stop: {what}: {:.1} ms (period {period_ms} ms)",
            t.as_secs_f64() * 1e3
        );
    }
}

mod against_the_standard_drive;
