//! The session's tests: the page's own loop, the hand, teach, and following a bridge.

#[cfg(target_family = "wasm")]
use wasm_bindgen_test::wasm_bindgen_test as test;

use super::*;
use dragteach_core::{AdmittanceParams, ParamError, Robot, SafetyConfig};
use dragteach_protocol::BridgeState as RemoteState;
use glam::{DVec3, Vec3};

use crate::drag::SpringParams;
use dragteach_core::safety::{JudgeLimits, StreamJudge};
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
fn following_a_bridge_shows_its_envelope_activity_held_a_moment() {
    let mut s = session(true);
    let q = [0.3, 0.6, -0.4, -1.0];
    let mut st = remote_state(&s, 1.0, q);
    st.bound = vec!["zone".into(), "tool_speed".into()];
    st.optimizing = true;
    st.sliding = true;
    s.follow_remote(st);
    let view = crate::view::View::new(dragteach_render::camera_for_robot(s.robot()), 800.0, 600.0);
    let shown = crate::state::State::of(&s, &view, None);
    assert_eq!(shown.bound, ["zone", "tool_speed"]);
    assert!(shown.optimizing && shown.sliding && shown.remote);
    // Later states without them: held for a moment, then gone.
    s.follow_remote(remote_state(&s, 1.1, q));
    assert_eq!(s.activity().bound, ["zone", "tool_speed"]);
    s.follow_remote(remote_state(&s, 1.5, q));
    let later = crate::state::State::of(&s, &view, None);
    assert!(
        later.bound.is_empty() && !later.optimizing && !later.sliding,
        "{later:?}"
    );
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

/// Shows the judge the command now, under the controller's limits in force.
fn observe(s: &Session, judge: &mut StreamJudge) {
    let p = s.controller().params();
    let limits = JudgeLimits::of(
        s.robot(),
        p.joint_limit_margin_rad,
        p.joint_speed_fraction,
        p.speed_cap_m_per_s,
    );
    judge.observe(&s.output().q_command, s.schedule().period_s(), &limits);
}

/// Judges the command stream of `n` ticks (or until `stop` says so); returns how many
/// ticks ran.
fn judge_ticks(
    s: &mut Session,
    judge: &mut StreamJudge,
    n: u32,
    stop: impl Fn(&Session) -> bool,
) -> u32 {
    for k in 0..n {
        if stop(s) {
            return k;
        }
        s.run_ticks(1);
        observe(s, judge);
    }
    n
}

/// A judge of the command stream from the command now (the arm at rest: a stream starts
/// at rest).
fn judge_from_here(s: &Session) -> StreamJudge {
    let mut judge = StreamJudge::new(s.robot(), s.controller().safety().zones());
    observe(s, &mut judge);
    judge
}

/// Drags the end effector away from home and lets it come to rest there.
fn drag_away(s: &mut Session) {
    let eye = s.ee_m() + Vec3::new(0.0, -2.0, 0.0);
    drag(s, eye, Vec3::new(0.1, 0.0, 0.05));
    for _ in 0..90 {
        s.advance(1.0 / 60.0);
    }
    s.grab_end();
    s.advance(0.3);
}

#[test]
fn home_goes_through_the_controller_and_its_command_stream_keeps_the_limits() {
    let mut s = session(true);
    let home = s.robot().home();
    drag_away(&mut s);
    let away = (*s.q() - home).amax();
    assert!(away > 0.05, "dragged away from home first ({away} rad)");
    let mut judge = judge_from_here(&s);
    s.home().expect("not e-stopped");
    assert!(s.is_homing());
    let ticks = judge_ticks(&mut s, &mut judge, 20_000, |s| !s.is_homing());
    assert!(ticks < 20_000, "the move ends");
    assert!(ticks >= 500, "a move, not a jump: {ticks} ticks");
    let r = *judge.report();
    assert!(r.clean(1e-6), "the command stream broke a limit: {r:?}");
    // The move used the room it has (half the joint speed limits), not a crawl.
    assert!(
        r.worst_joint_speed_ratio > 0.2,
        "peak joint speed {} of the limit",
        r.worst_joint_speed_ratio
    );
    assert!(r.worst_tool_speed_m_per_s <= 0.25 * (1.0 + 1e-6), "{r:?}");
    assert!((*s.q() - home).amax() < 1e-3, "at home: {:?}", s.q());
    assert!(
        (s.output().q_command - home).amax() < 1e-5,
        "the command is home: {:?}",
        s.output().q_command
    );
    s.run_ticks(1);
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
}

#[test]
fn the_controller_reports_the_home_move_as_moving_and_a_grab_replay_or_estop_ends_it() {
    for interrupt in ["grab", "replay", "estop"] {
        let mut s = session(true);
        s.record_start();
        drag_away(&mut s);
        s.record_stop("t".into()).expect("a recording");
        let mut judge = judge_from_here(&s);
        s.home().expect("not e-stopped");
        judge_ticks(&mut s, &mut judge, 300, |_| false);
        assert!(s.is_homing(), "{interrupt}: still moving after 0.3 s");
        assert_eq!(s.output().mode, ControlMode::Moving, "{interrupt}");
        let mid = *s.q();
        match interrupt {
            "grab" => {
                let eye = s.ee_m() + Vec3::new(0.0, -2.0, 0.0);
                drag(&mut s, eye, Vec3::ZERO);
            }
            "replay" => s.replay_start(1.0, false).expect("a recording"),
            _ => s.estop(),
        }
        assert!(!s.is_homing(), "{interrupt} ends the move");
        // The command brakes within the limits: no jump, no step past them.
        judge_ticks(&mut s, &mut judge, 500, |_| false);
        let r = *judge.report();
        assert!(r.clean(1e-6), "{interrupt}: {r:?}");
        if interrupt == "estop" {
            assert_eq!(s.output().mode, ControlMode::EStopped);
            assert_eq!(s.home(), Err(SessionError::EStopped));
            let held = *s.q();
            s.run_ticks(300);
            assert!((*s.q() - held).amax() < 1e-6, "at rest under e-stop");
            assert!((held - mid).amax() < 0.1, "stopped near where it was");
        }
    }
}

#[test]
fn home_keeps_out_of_a_zone_across_its_path() {
    // The straight joint-space path home passes through this box; home goes through the
    // controller's envelope, so the commanded tool point and joint origins stay out.
    let mut s = session(false);
    drag_away(&mut s);
    let start = s.output().q_command;
    let home = s.robot().home();
    let mid = s.robot().fk(&((start + home) * 0.5));
    let half = 0.02;
    let spec = dragteach_core::safety::ZoneSpec {
        name: "in the way".into(),
        kind: dragteach_core::safety::ZoneKind::KeepOut,
        min_m: Some([mid.x - half, mid.y - 0.3, mid.z - half]),
        max_m: Some([mid.x + half, mid.y + 0.3, mid.z + half]),
        z_m: None,
    };
    let safety = SafetyConfig::default()
        .with_zones(vec![spec])
        .expect("a valid zone");
    let zones = *safety.zones();
    // The straight path does enter it (the test would prove nothing otherwise).
    let straight_enters = (0..=100).any(|k| {
        let q = start + (home - start) * (f64::from(k) / 100.0);
        zones.violation(&s.robot().fk(&q)) > 0.0
    });
    assert!(straight_enters, "the box is on the straight path");
    assert!(zones.violation(&s.robot().fk(&start)) < 0.0);
    s.set_safety(safety).expect("tighter than the default");
    let mut judge = judge_from_here(&s);
    s.home().expect("not e-stopped");
    judge_ticks(&mut s, &mut judge, 4000, |_| false);
    let r = *judge.report();
    assert!(r.clean(1e-6), "{r:?}");
    assert_eq!(r.zone_violations, 0);
    assert!(
        (s.output().q_command - home).amax() > 0.01,
        "the box holds the move short of home"
    );
}

#[test]
fn the_page_ticks_at_the_period_it_has() {
    for period_s in [1e-3, 5e-3, 0.02] {
        let mut s = session(true);
        let params = AdmittanceParams {
            period_s,
            ..AdmittanceParams::default()
        };
        s.set_params(params).expect("a valid period");
        assert_eq!(s.schedule().period_s(), period_s);
        let t0 = s.time_s();
        let mut ticks = 0;
        for _ in 0..60 {
            ticks += s.advance(1.0 / 60.0);
        }
        let expected = (1.0 / period_s).round() as u32;
        assert!(
            ticks + 1 >= expected && ticks <= expected,
            "{period_s} s: {ticks} ticks in a second (want {expected})"
        );
        assert!(
            (s.time_s() - t0 - 1.0).abs() < period_s + 1e-9,
            "simulated time keeps the wall clock: {}",
            s.time_s() - t0
        );
        // A drag at this period: the command stream, judged at the period, keeps the
        // limits, and the arm follows the hand as it does at 1 ms.
        let eye = s.ee_m() + Vec3::new(0.0, -2.0, 0.0);
        let start = s.ee_m();
        let mut judge = judge_from_here(&s);
        drag(&mut s, eye, Vec3::new(0.1, 0.0, 0.0));
        judge_ticks(&mut s, &mut judge, (1.5 / period_s) as u32, |_| false);
        let r = *judge.report();
        assert!(r.clean(1e-6), "{period_s} s: {r:?}");
        let moved = (s.ee_m() - start).x;
        assert!(moved > 0.06, "{period_s} s: followed the hand {moved} m");
    }
    // A frame never runs more than 100 ms of simulated time, whatever the period.
    let mut s = session(true);
    let slow = AdmittanceParams {
        period_s: 0.05,
        ..AdmittanceParams::default()
    };
    s.set_params(slow).expect("valid");
    assert_eq!(s.advance(5.0), 2);
    let fast = AdmittanceParams {
        period_s: 1e-4,
        ..AdmittanceParams::default()
    };
    s.set_params(fast).expect("valid");
    assert_eq!(s.advance(5.0), 1000);
}

#[test]
fn a_set_past_a_ceiling_is_refused_naming_the_field_and_the_ceiling() {
    let mut s = session(true);
    let before = s.controller().params().clone();
    let fast = AdmittanceParams {
        speed_cap_m_per_s: 0.5,
        ..AdmittanceParams::default()
    };
    let e = s.set_params(fast).expect_err("past the ceiling");
    assert_eq!(
        e,
        SessionError::Params(ParamError::AboveCeiling {
            name: "speed_cap_m_per_s",
            value: 0.5,
            ceiling: 0.25
        })
    );
    let text = e.to_string();
    assert!(
        text.contains("speed_cap_m_per_s") && text.contains("0.25"),
        "{text}"
    );
    assert_eq!(s.controller().params(), &before, "nothing changed");
    let no_deadband = AdmittanceParams {
        deadband_n: 0.0,
        ..AdmittanceParams::default()
    };
    assert!(matches!(
        s.set_params(no_deadband),
        Err(SessionError::Params(ParamError::BelowFloor {
            name: "deadband_n",
            ..
        }))
    ));
    // Under a bridge's tighter ceilings, a set the defaults allow is refused, and a hard
    // drag's command stream keeps the tighter cap.
    let tight =
        SafetyConfig::from_json(r#"{"ceilings": {"speed_cap_m_per_s": 0.1}}"#).expect("valid");
    let params = AdmittanceParams {
        speed_cap_m_per_s: 0.1,
        ..AdmittanceParams::default()
    };
    let mut s = Session::with_safety(Robot::paper_arm(), params, tight).expect("within");
    let e = s
        .set_params(AdmittanceParams::default())
        .expect_err("0.25 is past 0.1");
    assert!(e.to_string().contains("0.1"), "{e}");
    let eye = s.ee_m() + Vec3::new(0.0, -2.0, 0.0);
    let mut judge = judge_from_here(&s);
    drag(&mut s, eye, Vec3::new(0.3, 0.0, 0.0));
    judge_ticks(&mut s, &mut judge, 1500, |_| false);
    let r = *judge.report();
    assert!(r.clean(1e-6), "{r:?}");
    assert!(
        r.worst_tool_speed_m_per_s > 0.08 && r.worst_tool_speed_m_per_s <= 0.1 + 1e-9,
        "tool speed {} against the 0.1 m/s ceiling",
        r.worst_tool_speed_m_per_s
    );
}

#[test]
fn a_safety_configuration_rebuilds_the_controller_at_rest_and_fits_the_parameters() {
    let mut s = session(true);
    drag_away(&mut s);
    s.estop();
    let at = *s.q();
    let tight = SafetyConfig::from_json(
        r#"{"ceilings": {"speed_cap_m_per_s": 0.1},
            "zones": [{"name": "table", "kind": "floor", "z_m": 0.05}]}"#,
    )
    .expect("valid");
    let changed = s.set_safety(tight).expect("applies");
    assert_eq!(changed, ["speed_cap_m_per_s"]);
    assert_eq!(s.controller().params().speed_cap_m_per_s, 0.1);
    assert_eq!(s.controller().safety().zones().len(), 1);
    assert!(s.controller().is_estopped(), "the e-stop stays latched");
    s.run_ticks(100);
    assert!((*s.q() - at).amax() < 1e-6, "nothing moved");
}

#[test]
fn dragging_shows_the_self_motion_and_the_limits_that_bind() {
    let mut s = session(true);
    let eye = s.ee_m() + Vec3::new(0.0, -2.0, 0.0);
    // A hard pull far out: the arm stretches toward its reach and its joint limits.
    drag(&mut s, eye, Vec3::new(0.6, 0.0, 0.3));
    let mut seen_optimizing = false;
    let mut seen_bound: Vec<String> = Vec::new();
    for _ in 0..240 {
        s.advance(1.0 / 60.0);
        let a = s.activity();
        seen_optimizing |= a.optimizing;
        for name in a.bound {
            if !seen_bound.contains(&name) {
                seen_bound.push(name);
            }
        }
    }
    assert!(
        seen_optimizing,
        "the self-motion runs while the hand guides"
    );
    assert!(
        !seen_bound.is_empty(),
        "no envelope limit bound in a hard pull"
    );
    s.grab_end();
    // The self-motion's weight blends out (`blend_time_s`), then the badge's hold ends.
    for _ in 0..90 {
        s.advance(1.0 / 60.0);
    }
    let a = s.activity();
    assert!(!a.optimizing, "no self-motion without a hand");
    assert!(a.bound.is_empty(), "at rest nothing binds: {:?}", a.bound);
    eprintln!("bound in a hard pull: {seen_bound:?}");
}

/// The page's own arm on each shipped robot (the chooser's): it starts at the robot's home,
/// and a drag right, then up, moves the tool the hand's way with the joints within that
/// robot's limits at every frame.
#[test]
fn every_shipped_arm_starts_home_and_follows_a_drag_within_its_limits() {
    for choice in crate::robot_choice::choices() {
        let robot = crate::robot_choice::shipped(&choice.file).expect("shipped");
        let dof = robot.dof();
        let mut s = Session::new(robot.clone(), AdmittanceParams::default()).expect("valid");
        assert_eq!(s.q(), &robot.home(), "{}", choice.file);
        let start = s.ee_m();
        let eye = start + Vec3::new(0.0, -2.0, 0.0);
        for offset in [Vec3::new(0.08, 0.0, 0.0), Vec3::new(0.0, 0.0, 0.06)] {
            let before = s.ee_m();
            drag(&mut s, eye, offset);
            for _ in 0..90 {
                s.advance(1.0 / 60.0);
                let q = s.q();
                for i in 0..dof {
                    assert!(
                        q[i] >= robot.min()[i] - 1e-9 && q[i] <= robot.max()[i] + 1e-9,
                        "{}: joint {} at {} left [{}, {}]",
                        choice.file,
                        i + 1,
                        q[i],
                        robot.min()[i],
                        robot.max()[i]
                    );
                }
            }
            s.grab_end();
            let moved = s.ee_m() - before;
            let along = moved.dot(offset.normalize());
            assert!(
                along > 0.6 * offset.length()
                    && (moved - along * offset.normalize()).length() < 0.5 * along,
                "{}: moved {moved} for a pull of {offset}",
                choice.file
            );
            for _ in 0..30 {
                s.advance(1.0 / 60.0);
            }
        }
    }
}

/// The Panda in the full pose task, guided in rotation only.
fn panda_pose_session() -> Session {
    let (_, text) = dragteach_core::robot::SHIPPED_ROBOTS[4];
    let robot = Robot::from_urdf(text, None, None).expect("shipped");
    let params = AdmittanceParams {
        task: dragteach_core::TaskSpace::Pose,
        guiding: dragteach_core::GuidingMode::Rotation,
        ..AdmittanceParams::default()
    };
    Session::new(robot, params).expect("valid")
}

#[test]
fn twisting_the_ring_turns_the_tool_about_the_view_and_holds_its_point() {
    let mut s = panda_pose_session();
    assert!(s.ring_shown());
    let ee = s.ee_m();
    let eye = ee + Vec3::new(0.0, -2.0, 0.0);
    let view = (ee - eye).normalize();
    let r = s.hand().ring_radius_m();
    let on = |p: Vec3| (p - eye).normalize();
    // Not the handle: the ring, at its right.
    assert!(s.picks_ring(eye, on(ee + Vec3::X * r), view));
    assert!(!s.picks(eye, on(ee + Vec3::X * r)));
    let r0 = s.tool_rotation();
    assert!(s.grab_start(eye, on(ee + Vec3::X * r), view));
    assert!(s.hand().ring().is_some() && s.grab().is_none());
    // A quarter turn counter-clockwise seen from the camera: −90° about +y.
    s.grab_move(eye, on(ee + Vec3::Z * r));
    s.advance(0.05);
    let tau = s.hand_torque_n_m();
    assert!(
        tau.y < -1.0 && tau.x.abs() < 1e-6 && tau.z.abs() < 1e-6,
        "{tau}"
    );
    for _ in 0..150 {
        s.advance(1.0 / 60.0);
        // The ring follows the tool point: keep the cursor at the ring's top.
        let ee = s.ee_m();
        s.grab_move(eye, on(ee + Vec3::Z * r));
    }
    let turn = glam::DQuat::from_mat3(&(s.tool_rotation() * r0.transpose())).to_scaled_axis();
    assert!(turn.y < -0.5, "turned {turn} (want about −y)");
    assert!(
        turn.x.abs() < 0.05 * turn.length() && turn.z.abs() < 0.05 * turn.length(),
        "{turn}"
    );
    assert!((s.ee_m() - ee).length() < 1e-3, "the tool point stayed");
    s.grab_end();
    for _ in 0..30 {
        s.advance(1.0 / 60.0);
    }
    assert_eq!(s.hand_torque_n_m(), DVec3::ZERO);
}

#[test]
fn the_ring_is_not_offered_in_the_position_task() {
    let mut s = session(true);
    let ee = s.ee_m();
    let eye = ee + Vec3::new(0.0, -2.0, 0.0);
    let view = (ee - eye).normalize();
    let r = s.hand().ring_radius_m();
    let at = (ee + Vec3::X * r - eye).normalize();
    assert!(!s.ring_shown());
    assert!(!s.picks_ring(eye, at, view));
    assert!(!s.grab_start(eye, at, view));
}
