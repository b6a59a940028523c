//! The program on the page: waypoints taught by dragging the page's arm, edited, checked and
//! run on the simulated arm through the controller; judged on the arm's own state (its
//! joints and the tool point by forward kinematics), never on what the planner caps.

#[cfg(target_family = "wasm")]
use wasm_bindgen_test::wasm_bindgen_test as test;

use super::*;
use dragteach_core::{AdmittanceParams, ControlMode, Robot};
use dragteach_teach::{Motion, RunPhase};
use glam::Vec3;

fn session() -> Session {
    Session::new(Robot::paper_arm(), AdmittanceParams::default()).expect("defaults")
}

/// Drags the end effector by `offset_m` (seen from in front of the arm) for a second, lets
/// go and lets it settle.
fn drag_by(s: &mut Session, offset_m: Vec3) {
    let ee = s.ee_m();
    let eye = ee + Vec3::new(0.0, -2.0, 0.0);
    let view = (ee - eye).normalize();
    assert!(s.grab_start(eye, view, view), "the handle is grabbed");
    let hand = ee + offset_m;
    s.grab_move(eye, (hand - eye).normalize());
    for _ in 0..60 {
        s.advance(1.0 / 60.0);
    }
    s.grab_end();
    for _ in 0..30 {
        s.advance(1.0 / 60.0);
    }
}

/// Four waypoints taught by dragging: home, then three drags; the third arrives on a line.
fn taught() -> Session {
    let mut s = session();
    s.add_waypoint().expect("home");
    for offset in [
        Vec3::new(0.12, 0.0, 0.05),
        Vec3::new(0.0, 0.0, -0.12),
        Vec3::new(-0.1, 0.0, 0.04),
    ] {
        drag_by(&mut s, offset);
        s.add_waypoint().expect("added");
    }
    s
}

fn distance(a: [f64; 3], b: &dragteach_core::Vec3) -> f64 {
    ((a[0] - b.x).powi(2) + (a[1] - b.y).powi(2) + (a[2] - b.z).powi(2)).sqrt()
}

#[test]
fn a_program_taught_by_dragging_runs_through_every_waypoint_on_the_simulated_arm() {
    let mut s = taught();
    assert_eq!(s.program().program().waypoints.len(), 4);
    s.program_mut()
        .set_settings(
            2,
            SegmentSettings {
                motion: Motion::Line,
                speed: 0.8,
                blend_radius_m: 0.0,
                dwell_s: 0.2,
            },
        )
        .expect("valid settings");
    // Away from the last waypoint, so the run's approach has somewhere to go.
    drag_by(&mut s, Vec3::new(0.0, 0.1, 0.0));
    s.run_program(1.0).expect("the program passes its check");
    let program = s.program().program().clone();
    let robot = s.robot().clone();
    let mut closest = vec![(f64::INFINITY, f64::INFINITY); program.waypoints.len()];
    let mut saw_moving = false;
    for _ in 0..60 * 60 {
        s.advance(1.0 / 60.0);
        saw_moving |= s.output().mode == ControlMode::Moving;
        let q = *s.q();
        let p = robot.fk(&q);
        for (k, w) in program.waypoints.iter().enumerate() {
            let d = distance(w.position_m, &p);
            if d < closest[k].0 {
                let taught = w.q_rad.as_ref().expect("taught joints");
                let dq = (0..4).map(|i| (q[i] - taught[i]).abs()).fold(0.0, f64::max);
                closest[k] = (d, dq);
            }
        }
        if !s.is_running_program() {
            break;
        }
    }
    let status = s.run_status().expect("a run");
    eprintln!("{status:?}");
    assert!(
        saw_moving,
        "the controller followed the run in its moving mode"
    );
    assert_eq!(status.phase, RunPhase::Done, "{status:?}");
    for (k, (d, dq)) in closest.iter().enumerate() {
        eprintln!("waypoint {}: {:.3} mm, {dq:.5} rad", k + 1, d * 1e3);
        assert!(*d < 1e-3, "waypoint {}: the tool passed {d} m away", k + 1);
        assert!(*dq < 0.01, "waypoint {}: joints {dq} rad off", k + 1);
    }
    // The timeline's trace of the run: from the start of the program's clock to its end,
    // the tool's speed within the cap, no hand on the arm.
    let trace = s.run_trace().to_vec();
    assert!(trace.len() > 100, "{} points traced", trace.len());
    assert_eq!(trace[0].t_s, 0.0);
    let end = trace.last().expect("points").t_s;
    assert!(
        end >= status.duration_s - 0.05,
        "traced to {end} s of {} s",
        status.duration_s
    );
    let cap = s.controller().params().speed_cap_m_per_s;
    assert!(
        trace
            .iter()
            .all(|p| p.speed_m_per_s <= cap * 1.001 && p.w.is_finite())
    );
    assert!(
        trace.iter().any(|p| p.speed_m_per_s > 0.2 * cap),
        "the run moved"
    );
    assert!(
        trace.iter().all(|p| p.force_n < 1e-9),
        "no hand was on the arm"
    );
    // The command stream itself, judged tick by tick as it left the controller: every
    // tick of the run, within the joint speed, acceleration and jerk limits, the cap, the
    // limits and the zones.
    let stream = s.run_stream().expect("the run's stream was judged");
    eprintln!("{stream:?}");
    let ticks = status.duration_s / s.schedule().period_s();
    assert!(
        stream.commands as f64 > 0.9 * ticks,
        "{stream:?} over {ticks} ticks"
    );
    assert!(stream.worst_joint_speed_ratio <= 1.0 + 1e-9, "{stream:?}");
    assert!(
        stream.worst_joint_acceleration_ratio <= 1.0 + 1e-9,
        "{stream:?}"
    );
    assert!(stream.worst_joint_jerk_ratio <= 1.0 + 1e-9, "{stream:?}");
    assert!(stream.worst_cap_ratio <= 1.0 + 1e-9, "{stream:?}");
    assert_eq!(
        (stream.joint_limit_violations, stream.zone_violations),
        (0, 0)
    );
    assert!(
        stream.worst_joint_jerk_ratio > 0.01,
        "the run moved: {stream:?}"
    );
    // Handed back: guiding again; the trace stays until the next run.
    s.advance(1.0 / 60.0);
    assert_eq!(s.output().mode, ControlMode::Guiding);
    assert_eq!(s.run_trace(), &trace[..]);
    assert_eq!(
        s.run_stream(),
        Some(stream),
        "the figures stay until the next run"
    );
}

#[test]
fn edits_reorder_duplicate_rename_and_delete_and_bad_values_change_nothing() {
    let mut s = taught();
    let names = |s: &Session| -> Vec<String> {
        s.program()
            .program()
            .waypoints
            .iter()
            .map(|w| w.name.clone())
            .collect()
    };
    assert_eq!(names(&s), ["P1", "P2", "P3", "P4"]);
    let e = s.program_mut();
    e.reorder(3, 0).expect("reorder");
    assert_eq!(e.selected(), Some(0));
    e.duplicate(0).expect("duplicate");
    e.rename(2, "corner".into()).expect("rename");
    assert_eq!(names(&s), ["P4", "P5", "corner", "P2", "P3"]);
    let e = s.program_mut();
    e.select(Some(1)).expect("select");
    e.remove(1).expect("remove");
    assert_eq!(e.selected(), Some(0));
    assert_eq!(names(&s), ["P4", "corner", "P2", "P3"]);

    let before = s.program().program().clone();
    let e = s.program_mut();
    let nan = SegmentSettings {
        motion: Motion::Joint,
        speed: f64::NAN,
        blend_radius_m: 0.0,
        dwell_s: 0.0,
    };
    let err = e.set_settings(1, nan).expect_err("NaN refused");
    assert!(err.to_string().contains("speed"), "{err}");
    let far = SegmentSettings {
        speed: 0.5,
        blend_radius_m: 3.0,
        ..nan
    };
    assert!(matches!(
        e.set_settings(1, far),
        Err(ProgramEditError::Setting {
            field: "blend_radius_m",
            ..
        })
    ));
    assert!(matches!(
        e.remove(9),
        Err(ProgramEditError::NoWaypoint { index: 9, count: 4 })
    ));
    let broken = before.to_json().replacen('}', "", 1);
    assert!(matches!(
        e.load_json(&broken, 4),
        Err(ProgramEditError::File(_))
    ));
    let three_joints = r#"{"version":1,"waypoints":[{"q_rad":[0,0,0],"position_m":[0.5,0,0.4]}]}"#;
    assert!(matches!(
        e.load_json(three_joints, 4),
        Err(ProgramEditError::JointCount {
            waypoint: 1,
            got: 3,
            expected: 4
        })
    ));
    assert_eq!(s.program().program(), &before, "nothing was lost");

    // What is saved loads back the same.
    let json = before.to_json();
    s.program_mut().clear();
    s.program_mut()
        .load_json(&json, 4)
        .expect("a saved program");
    assert_eq!(s.program().program(), &before);
}

#[test]
fn a_program_with_an_unreachable_waypoint_is_refused_with_the_reason_and_nothing_runs() {
    let mut s = taught();
    let mut p = s.program().program().clone();
    p.waypoints[2].q_rad = None;
    p.waypoints[2].position_m = [2.0, 0.0, 0.4];
    s.program_mut().load_json(&p.to_json(), 4).expect("loads");
    let e = s.run_program(1.0).expect_err("refused");
    let SessionError::Refused(report) = &e else {
        panic!("{e}");
    };
    assert!(
        report.issues.iter().any(|i| i.waypoint == 2
            && matches!(i.problem, dragteach_teach::Problem::Unreachable { .. })),
        "{e}"
    );
    assert!(e.to_string().contains("out of reach"), "{e}");
    assert!(!s.is_running_program());
    assert!(matches!(s.program().checked(), Checked::Refused(_)));
}

#[test]
fn a_push_stops_a_run_and_guiding_resumes() {
    let mut s = taught();
    s.run_program(1.0).expect("runs");
    for _ in 0..30 {
        s.advance(1.0 / 60.0);
    }
    assert_eq!(s.output().mode, ControlMode::Moving);
    // A hand grabbing the moving arm and holding still: the pull grows past the stop force.
    let ee = s.ee_m();
    let eye = ee + Vec3::new(0.0, -2.0, 0.0);
    let view = (ee - eye).normalize();
    assert!(s.grab_start(eye, view, view));
    s.grab_move(eye, ((ee + Vec3::new(0.0, 0.0, 0.15)) - eye).normalize());
    for _ in 0..120 {
        s.advance(1.0 / 60.0);
        if !s.is_running_program() {
            break;
        }
    }
    let status = s.run_status().expect("a run");
    assert_eq!(status.phase, RunPhase::Stopped, "{status:?}");
    assert_eq!(status.stopped, Some(dragteach_teach::StopReason::Pushed));
    // The push is on the timeline: the force traced grew past the stop force.
    let stop_n = s.controller().params().replay_stop_force_n;
    let pushed = s.run_trace().iter().fold(0.0_f64, |m, p| m.max(p.force_n));
    assert!(
        pushed >= stop_n,
        "the trace's force reached {pushed} N, the stop {stop_n} N"
    );
    s.advance(1.0 / 60.0);
    assert_eq!(s.output().mode, ControlMode::Guiding);
}

#[test]
fn dragging_a_waypoints_ghost_pulls_its_tool_by_the_spring_keeps_its_elbow_and_its_limits() {
    let mut s = taught();
    s.program_mut().select(Some(1)).expect("select");
    let robot = s.robot().clone();
    let before = s.program().program().waypoints[1].clone();
    let q0 = robot
        .joints_from_slice(before.q_rad.as_ref().expect("taught"))
        .expect("joints");
    let p = before.position_m;
    // The ray from in front of the arm through the waypoint's tool picks it.
    let tool = Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32);
    let eye = tool + Vec3::new(0.0, -2.0, 0.0);
    assert_eq!(s.picks_waypoint(eye, (tool - eye).normalize()), Some(1));
    assert_eq!(
        s.picks_waypoint(eye, (tool + Vec3::Z * 0.2 - eye).normalize()),
        None
    );
    let target = tool + Vec3::new(0.03, 0.0, -0.02);
    let to_target = |w: &dragteach_teach::Waypoint| {
        let t = target.as_dvec3();
        distance(w.position_m, &dragteach_core::Vec3::new(t.x, t.y, t.z))
    };
    // The first frames: the ghost sets off, as the arm would, not there at once.
    s.drag_waypoint(1, target).expect("a waypoint with joints");
    assert!(s.is_dragging_waypoint());
    s.advance(1.0 / 60.0);
    let early = s.program().program().waypoints[1].clone();
    assert!(
        to_target(&early) < to_target(&before) && to_target(&early) > 0.02,
        "after one frame {:.4} m from the cursor (from {:.4})",
        to_target(&early),
        to_target(&before)
    );
    // Held for two seconds, it comes to rest short of the cursor by what the force's
    // deadband leaves of the spring's stretch.
    for _ in 0..120 {
        s.drag_waypoint(1, target).expect("a waypoint with joints");
        s.advance(1.0 / 60.0);
    }
    s.release_waypoint();
    assert!(!s.is_dragging_waypoint());
    let after = s.program().program().waypoints[1].clone();
    let q1 = robot
        .joints_from_slice(after.q_rad.as_ref().expect("joints"))
        .expect("joints");
    let rest = s.controller().params().deadband_n / s.spring().stiffness_n_per_m;
    assert!(
        to_target(&after) < rest + 1e-3,
        "rests {:.4} m from the cursor (deadband stretch {rest:.4} m)",
        to_target(&after)
    );
    assert!(
        distance(after.position_m, &robot.fk(&q1)) < 1e-9,
        "the point follows the joints"
    );
    // The same elbow (the planar chain's middle joint keeps its sign), a small change.
    assert_eq!(q1[2].signum(), q0[2].signum(), "the elbow flipped");
    assert!(
        (q1 - q0).norm() < 0.5,
        "the joints jumped: {}",
        (q1 - q0).norm()
    );
    // Let go, it stays.
    s.advance(0.5);
    assert_eq!(s.program().program().waypoints[1], after);
    // Pulled far out of reach, it goes as far as the arm goes (near full stretch, 4 cm
    // further out), within the joint limits.
    for _ in 0..240 {
        s.drag_waypoint(1, Vec3::new(3.0, 0.0, 0.4))
            .expect("a waypoint with joints");
        s.advance(1.0 / 60.0);
    }
    s.release_waypoint();
    let far = s.program().program().waypoints[1].clone();
    let q2 = robot
        .joints_from_slice(far.q_rad.as_ref().expect("joints"))
        .expect("joints");
    assert!(robot.within_limits(&q2), "out of the joint limits: {q2:?}");
    assert!(
        far.position_m[0] > after.position_m[0] + 0.03,
        "pulled toward x = 3 m, the tool went from {:?} to {:?}",
        after.position_m,
        far.position_m
    );
}
