//! The master against the drive model written from the standard's tables
//! ([`crate::standard_drive`]), judged on the frames on the wire and on what the drives did.

use super::*;
use crate::cia301::{NmtCommand, nmt};
use crate::cia402::ModeOfOperation;
use crate::standard_drive::{LogEvent, StandardDrive};

fn rig(configure: impl FnOnce(&mut MasterConfig, &mut Vec<StandardDrive>)) -> Rig<StandardDrive> {
    Rig::with(StandardDrive::new, configure)
}

/// Lets simulated time pass with the master silent (a killed process): only the drives run.
fn silence(r: &mut Rig<StandardDrive>, span: Duration) {
    let end = r.now + span;
    while r.now < end {
        r.now += Duration::from_micros(500);
        r.bus.step(r.now);
    }
}

/// Cycles 1 s towards targets: every driven module gets there, with no fault.
fn follows_targets(r: &mut Rig<StandardDrive>) {
    let targets = [3_000, -4_000, 25_000, 1_500];
    r.cycles(400, Some(&targets));
    assert!(r.master.fault().is_none(), "{:?}", r.events());
    for (node, t) in DRIVEN.iter().zip(targets) {
        let p = r.drive(*node).position_counts();
        assert!((p - t).abs() <= 20, "node {node} at {p}, target {t}");
    }
}

fn downloads(seen: &[CanFrame]) -> usize {
    seen.iter()
        .filter(|f| (0x601..=0x67F).contains(&f.id()) && f.data()[0] & 0xE0 == 0x20)
        .count()
}

#[test]
fn start_up_reads_the_identity_and_configures_a_strict_drive() {
    let mut r = rig(|_, _| {});
    r.start();
    assert_eq!(r.master.phase(), Phase::Running, "{:?}", r.events());
    assert!(r.events().is_empty());
    for node in [3, 4, 5, 6, 7, 8] {
        let id = r.master.identity(node).unwrap();
        assert_eq!(id.device_type, Some(0x0002_0192));
        assert_eq!(
            (id.vendor, id.product, id.revision, id.serial),
            (
                Some(0x999),
                Some(0x402),
                Some(0x1_0000),
                Some(u32::from(node))
            )
        );
        let d = r.drive(node);
        assert_eq!(d.nmt(), NmtState::Operational);
        // The drive refuses a TPDO COB-ID without bit 30: it was set.
        assert_eq!(d.value(0x1800, 1), Some(0x4000_0180 + u32::from(node)));
        assert_eq!(d.value(0x1400, 1), Some(0x200 + u32::from(node)));
        assert_eq!(
            d.value(0x1016, 1),
            Some(0x007F_0064),
            "watch node 127, 100 ms"
        );
        assert_eq!(
            d.value(0x6007, 0),
            Some(3),
            "quick stop on a lost connection"
        );
        assert_eq!(d.value(0x1006, 0), Some(2_500));
        assert_eq!(d.value(0x1007, 0), Some(0));
        assert_eq!(
            (d.value(0x60C2, 1), d.value(0x60C2, 2)),
            (Some(25), Some(0xFC))
        );
        assert_eq!(d.value(0x6061, 0), Some(8));
    }
    let took = r.master.startup_time().unwrap();
    eprintln!(
        "start-up of 6 modules (simulated bus, {} ms steps): {:.1} ms",
        PERIOD.as_secs_f64() * 1e3,
        took.as_secs_f64() * 1e3
    );

    // Disabled until asked; then enabled without a jump, following targets.
    r.cycles(20, Some(&[9_000; 4]));
    for (node, p) in DRIVEN.iter().zip(START) {
        assert_eq!(r.drive(*node).state(), DriveState::SwitchOnDisabled);
        assert_eq!(r.drive(*node).position_counts(), p);
    }
    r.master.enable().unwrap();
    r.cycles(10, None);
    assert!(r.master.is_enabled(), "{:?}", r.events());
    for (node, p) in DRIVEN.iter().zip(START) {
        assert_eq!(r.drive(*node).state(), DriveState::OperationEnabled);
        assert!((r.drive(*node).position_counts() - p).abs() <= 1);
    }
    follows_targets(&mut r);
    assert!(
        r.drive(7).position_counts().abs() <= 20,
        "locked node 7 went to 0"
    );
    assert_eq!(r.drive(8).position_counts(), 12_000);
    // No RPDO reached a drive before it had sent its first TPDO.
    for d in &r.bus.drives {
        assert!(
            !d.log.iter().any(|(_, e)| *e == LogEvent::RpdoBeforeTpdo),
            "node {}",
            d.node
        );
    }
}

#[test]
fn interpolated_position_mode_moves_the_arm_with_controlword_bit_4() {
    let mut r = rig(|c, _| c.mode = ModeOfOperation::InterpolatedPosition);
    r.start();
    assert_eq!(r.master.phase(), Phase::Running, "{:?}", r.events());
    assert_eq!(r.drive(3).value(0x6061, 0), Some(7));
    r.master.enable().unwrap();
    let mut cycles = 0;
    while !r.master.is_enabled() {
        r.cycle(None).unwrap();
        cycles += 1;
        assert!(cycles < 12, "not enabled: {:?}", r.events());
    }
    // Enabled means ip mode active (statusword bit 12) on every module.
    for d in &r.bus.drives {
        assert_ne!(d.value(0x6041, 0).unwrap() & 0x1000, 0, "node {}", d.node);
    }
    follows_targets(&mut r);
    // On the wire: the enabled controlword is 0x001F.
    let last = r.bus.seen.iter().rev().find(|f| f.id() == 0x205).unwrap();
    assert_eq!(last.data()[..2], [0x1F, 0x00]);
}

#[test]
fn a_wrong_vendor_refuses_to_start_and_nothing_is_written() {
    let mut r = rig(|c, _| c.expect_vendor = Some(0x0000_1234));
    r.start();
    assert_eq!(r.master.phase(), Phase::Failed);
    assert!(
        matches!(
            r.master.fault(),
            Some(Error::WrongIdentity {
                field: "vendor id",
                got: 0x999,
                expected: 0x1234,
                ..
            })
        ),
        "{:?}",
        r.master.fault()
    );
    assert!(r.master.enable().is_err());
    assert_eq!(downloads(&r.bus.seen), 0, "no SDO download");
    assert!(
        !r.bus
            .seen
            .iter()
            .any(|f| f.id() == 0x000 && f.data()[0] == 0x01),
        "no NMT start"
    );
    assert!(!r.bus.seen.iter().any(|f| (0x201..=0x27F).contains(&f.id())));
    for d in &r.bus.drives {
        assert_eq!(d.state(), DriveState::SwitchOnDisabled);
        assert_eq!(d.nmt(), NmtState::PreOperational);
    }
}

#[test]
fn a_product_not_listed_refuses_to_start() {
    let mut r = rig(|c, drives| {
        c.expect_vendor = Some(0x999);
        c.expect_products = vec![0x402, 0x403];
        drives[4].identity[1] = 0x777;
    });
    r.start();
    assert_eq!(
        r.master.fault(),
        Some(Error::WrongIdentity {
            node: 7,
            field: "product code",
            got: 0x777,
            expected: 0x402
        })
    );
}

#[test]
fn a_drive_without_the_mode_is_refused_before_it_is_written() {
    let mut r = rig(|_, drives| drives[1].supported_modes = 0x25);
    r.start();
    assert_eq!(
        r.master.fault(),
        Some(Error::ModeUnsupported {
            node: 4,
            mode: 8,
            supported: 0x25
        })
    );
    assert!(
        !r.bus
            .seen
            .iter()
            .any(|f| f.id() == 0x604 && f.data()[..4] == [0x2F, 0x60, 0x60, 0x00])
    );
}

#[test]
fn probing_reads_and_writes_nothing() {
    let mut r = rig(|_, _| {});
    r.master.probe(r.now);
    for _ in 0..200 {
        r.now += PERIOD;
        r.bus.step(r.now);
        r.master.poll(r.now);
        if r.master.phase() != Phase::Configuring {
            break;
        }
    }
    assert_eq!(r.master.phase(), Phase::Probed, "{:?}", r.events());
    assert_eq!(r.master.identity(5).unwrap().supported_modes, Some(0xE5));
    assert_eq!(downloads(&r.bus.seen), 0);
    assert!(r.master.enable().is_err());
}

#[test]
fn when_the_master_falls_silent_the_drives_stop_by_themselves() {
    let mut r = rig(|_, drives| {
        // Only the heartbeat watchdog: SYNC monitoring is the drive's choice.
        for d in drives.iter_mut() {
            d.monitor_sync = false;
        }
    })
    .enabled();
    let moving = [60_000, -4_000, 25_000, 1_500];
    r.cycles(100, Some(&moving));
    assert!(r.drive(3).velocity().abs() > 10_000.0, "moving at the kill");
    let killed = r.now;
    silence(&mut r, Duration::from_millis(400));
    let watchdog = Duration::from_millis(100);
    let heartbeat = Duration::from_millis(20);
    let mut worst = Duration::ZERO;
    for d in &r.bus.drives {
        let stopped = d
            .entered(DriveState::QuickStopActive, killed)
            .or_else(|| d.entered(DriveState::SwitchOnDisabled, killed))
            .unwrap_or_else(|| panic!("node {} did not stop: {:?}", d.node, d.log));
        let after = stopped - killed;
        assert!(
            d.log
                .iter()
                .any(|(t, e)| *e == LogEvent::HeartbeatLost(127) && *t >= killed)
        );
        // The documented time: the watchdog after the last heartbeat.
        assert!(after <= watchdog + heartbeat, "node {}: {after:?}", d.node);
        assert!(after >= watchdog - heartbeat, "node {}: {after:?}", d.node);
        assert_eq!(d.velocity(), 0.0, "node {} at rest", d.node);
        worst = worst.max(after);
    }
    eprintln!(
        "master silent -> every drive stopping: {:.1} ms (watchdog 100 ms, master heartbeat 20 ms)",
        worst.as_secs_f64() * 1e3
    );
    let held: Vec<i32> = r
        .bus
        .drives
        .iter()
        .map(StandardDrive::position_counts)
        .collect();
    silence(&mut r, Duration::from_millis(200));
    let after: Vec<i32> = r
        .bus
        .drives
        .iter()
        .map(StandardDrive::position_counts)
        .collect();
    assert_eq!(held, after);
}

#[test]
fn with_sync_monitoring_a_silent_master_stops_the_drives_within_two_periods() {
    let mut r = rig(|_, _| {}).enabled();
    r.cycles(50, Some(&[30_000, -4_000, 25_000, 1_500]));
    let killed = r.now;
    silence(&mut r, Duration::from_millis(50));
    for d in &r.bus.drives {
        let stopped = d.entered(DriveState::QuickStopActive, killed).unwrap();
        assert!(
            stopped - killed <= 2 * PERIOD,
            "node {}: {:?}",
            d.node,
            stopped - killed
        );
        assert!(d.log.iter().any(|(_, e)| *e == LogEvent::SyncLost));
    }
}

#[test]
fn a_warning_is_reported_and_the_arm_goes_on_a_fault_stops_it() {
    let mut r = rig(|_, _| {}).enabled();
    let targets = [3_000, -4_000, 25_000, 1_500];
    r.cycles(20, Some(&targets));
    let now = r.now;
    let mut out = Vec::new();
    r.drive(5).warn(now, 0x4210, &mut |f| out.push(f));
    for f in out {
        r.master.transport_mut().inject_received(f);
    }
    r.cycles(20, Some(&targets));
    assert!(r.master.fault().is_none());
    assert!(r.master.is_enabled());
    let events = r.events();
    assert!(
        events.contains(&Error::EmergencyWarning {
            node: 5,
            code: 0x4210,
            register: 0
        }),
        "{events:?}"
    );
    assert!(
        events
            .iter()
            .any(|e| matches!(e, Error::DriveWarning { node: 5, .. })),
        "{events:?}"
    );

    let t = time_to_quick_stop(&mut r, &targets, |r| r.bus.inject_fault(6, 0x2310));
    assert!(t <= PERIOD, "{t:?}");
    assert_eq!(
        r.master.fault(),
        Some(Error::Emergency {
            node: 6,
            code: 0x2310,
            register: 0x21
        })
    );
    r.cycles(200, Some(&[9_000; 4]));
    for node in [3, 4, 5, 7, 8] {
        let s = r.drive(node).state();
        assert!(
            matches!(
                s,
                DriveState::QuickStopActive | DriveState::SwitchOnDisabled
            ),
            "node {node}: {s:?}"
        );
        assert_eq!(r.drive(node).velocity(), 0.0);
    }
    assert_eq!(r.drive(6).state(), DriveState::Fault);
    // Reset: the fault reset, then enabled again.
    r.master.enable().unwrap();
    r.cycles(15, None);
    assert!(r.master.is_enabled(), "{:?}", r.events());
}

#[test]
fn a_heartbeat_that_reports_pre_operational_stops_all() {
    let mut r = rig(|_, _| {}).enabled();
    r.cycles(10, None);
    r.deliver_to(5, &nmt(NmtCommand::EnterPreOperational, 5));
    // Its TPDOs stop at once (pre-operational has no PDOs), and its next heartbeat (within
    // 100 ms) says pre-operational: both are reported, the first stops the arm.
    r.cycles(60, None);
    assert_eq!(
        r.master.fault(),
        Some(Error::MissedTpdo { node: 5, cycles: 3 })
    );
    assert!(r.events().contains(&Error::NotOperational {
        node: 5,
        state: NmtState::PreOperational
    }));
    // Quick stop option 2 (the default): the ramp, then switch on disabled.
    let s = r.drive(3).state();
    assert!(
        matches!(
            s,
            DriveState::QuickStopActive | DriveState::SwitchOnDisabled
        ),
        "{s:?}"
    );
}

#[test]
fn a_late_tick_skips_its_sync_rather_than_bursting() {
    let mut r = rig(|_, _| {}).enabled();
    let syncs = |r: &Rig<StandardDrive>| r.bus.seen.iter().filter(|f| f.id() == 0x080).count();
    let before = syncs(&r);
    // A tick 0.3 periods after the last: nothing goes out.
    r.now += PERIOD * 3 / 10;
    r.master.poll(r.now);
    r.master.cycle(r.now, None).unwrap();
    r.bus.step(r.now);
    assert_eq!(syncs(&r), before);
    assert_eq!(r.master.skipped_syncs(), 1);
    r.cycle(None).unwrap();
    assert_eq!(syncs(&r), before + 1);
    // The drives saw SYNCs at least half a period apart throughout.
    let times = &r.bus.drives[0].sync_times;
    assert!(times.windows(2).all(|w| w[1] - w[0] >= PERIOD / 2));
}

#[test]
fn the_master_heartbeat_goes_out_every_20_ms() {
    let mut r = rig(|_, _| {}).enabled();
    let from = r.bus.seen.len();
    r.cycles(400, None);
    let beats = r.bus.seen[from..]
        .iter()
        .filter(|f| f.id() == 0x77F && f.data() == [0x05])
        .count();
    // 400 × 2.5 ms = 1 s.
    assert!((49..=51).contains(&beats), "{beats}");
}

#[test]
fn a_drive_that_reboots_while_running_stops_all() {
    let mut r = rig(|_, _| {}).enabled();
    r.deliver_to(4, &nmt(NmtCommand::ResetNode, 4));
    r.cycle(None).ok();
    assert_eq!(r.master.fault(), Some(Error::NodeRebooted { node: 4 }));
}
