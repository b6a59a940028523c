//! The program as the page shows it: the list the panel draws ([`ProgramView`]), the short
//! status every frame carries ([`PageProgramStatus`]), and what the 3D view draws of it (ghost
//! arms at the waypoints and the tool path, [`program_drawing`]).

use dragteach_core::Robot;
use dragteach_render::{Ghost, RobotMeshes, ToolPath, arm_pose_with, vec3_from};
use dragteach_teach::{Issue, Motion, Part, Program, RunStatus};
use glam::Vec3;
use serde::Serialize;

use crate::session::{Checked, ProgramEditor, Session};

/// Points a stretch of the tool path is sampled at.
const SAMPLES_PER_STRETCH: usize = 24;
/// The selected waypoint's ghost and the others', opacity.
const GHOST_OPACITY_SELECTED: f32 = 0.55;
const GHOST_OPACITY: f32 = 0.18;

/// Points of the timeline's profile of a planned program.
const TIMELINE_POINTS: usize = 200;

/// The planned motion at one time, for the timeline's plot.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[cfg_attr(target_family = "wasm", derive(tsify::Tsify))]
pub struct TimelinePoint {
    /// Time on the program's clock, s.
    pub t_s: f64,
    /// The tool's planned speed, m/s.
    pub speed_m_per_s: f64,
    /// W at the planned joints.
    pub w: f64,
}

/// Where the last check left the program.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[cfg_attr(target_family = "wasm", derive(tsify::Tsify))]
#[serde(rename_all = "snake_case")]
pub enum CheckOutcome {
    /// Not checked since the last edit.
    Unchecked,
    /// Refused: see the issues.
    Refused,
    /// Checked and timed: it can run.
    Planned,
}

/// The program in the panel's list, with the last check's outcome.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[cfg_attr(target_family = "wasm", derive(tsify::Tsify))]
pub struct ProgramView {
    /// The program (its JSON form, docs/teach.md).
    pub program: Program,
    /// The waypoint selected, from 0.
    pub selected: Option<usize>,
    /// The last check's outcome.
    pub outcome: CheckOutcome,
    /// Every issue of the last check (none unless refused).
    pub issues: Vec<Issue>,
    /// When the arm is at each waypoint on the program's clock, s (once planned).
    pub arrivals_s: Vec<f64>,
    /// The program's length at full speed, s (once planned).
    pub duration_s: Option<f64>,
    /// How long the last check and timing took on this page, ms.
    pub plan_ms: Option<f64>,
    /// The planned tool speed and W along the program's clock (once planned).
    pub timeline: Vec<TimelinePoint>,
    /// Counts changes (see [`ProgramEditor::revision`]).
    pub revision: u32,
}

impl ProgramView {
    /// The view of the session's program; `plan_ms` as the page timed the last check.
    pub fn of(robot: &Robot, editor: &ProgramEditor, plan_ms: Option<f64>) -> Self {
        let (outcome, issues) = match editor.checked() {
            Checked::Stale => (CheckOutcome::Unchecked, Vec::new()),
            Checked::Refused(issues) => (CheckOutcome::Refused, issues.clone()),
            Checked::Planned(_) => (CheckOutcome::Planned, Vec::new()),
        };
        let plan = editor.plan();
        Self {
            program: editor.program().clone(),
            selected: editor.selected(),
            outcome,
            issues,
            arrivals_s: plan.map_or_else(Vec::new, |p| p.arrivals_s().to_vec()),
            duration_s: plan.map(|p| p.path.duration_s()),
            plan_ms,
            timeline: plan.map_or_else(Vec::new, |p| timeline(robot, p)),
            revision: editor.revision(),
        }
    }
}

/// The plan's tool speed (`|J(q) q̇|`) and W at [`TIMELINE_POINTS`] times over its length.
fn timeline(robot: &Robot, plan: &dragteach_teach::Plan) -> Vec<TimelinePoint> {
    let duration_s = plan.path.duration_s();
    let mut cursor = 0;
    (0..=TIMELINE_POINTS)
        .map(|i| {
            let t_s = duration_s * i as f64 / TIMELINE_POINTS as f64;
            let state = plan.path.state_at(t_s, &mut cursor);
            let v = robot.jacobian(&state.q) * state.dq;
            TimelinePoint {
                t_s,
                speed_m_per_s: v.norm(),
                w: dragteach_core::objective::w(robot, &state.q),
            }
        })
        .collect()
}

/// The program's figures every frame carries.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[cfg_attr(target_family = "wasm", derive(tsify::Tsify))]
pub struct PageProgramStatus {
    /// How many waypoints.
    pub waypoints: usize,
    /// The waypoint selected.
    pub selected: Option<usize>,
    /// Counts changes: the page redraws its list when it moves.
    pub revision: u32,
    /// The last check's outcome.
    pub outcome: CheckOutcome,
    /// True while a program runs on the page's arm.
    pub running: bool,
    /// The last run's progress (in progress, or how it ended).
    pub run: Option<RunStatus>,
}

impl PageProgramStatus {
    /// The status of the session's program and run.
    pub fn of(session: &Session) -> Self {
        let e = session.program();
        Self {
            waypoints: e.program().waypoints.len(),
            selected: e.selected(),
            revision: e.revision(),
            outcome: match e.checked() {
                Checked::Stale => CheckOutcome::Unchecked,
                Checked::Refused(_) => CheckOutcome::Refused,
                Checked::Planned(_) => CheckOutcome::Planned,
            },
            running: session.is_running_program(),
            run: session.run_status(),
        }
    }
}

/// What the view draws of a program: a ghost arm at every waypoint whose joints are known
/// (the selected one more opaque), and the tool path stretch by stretch (the one arriving at
/// each waypoint after the first). Once planned, the path is the plan's, blends and lines
/// included; before, a joint motion is drawn through the interpolated joints and a line
/// straight; a stretch the check refused (its segment or its end point) is red.
pub fn program_drawing(
    robot: &Robot,
    editor: &ProgramEditor,
    meshes: &RobotMeshes,
) -> (Vec<Ghost>, Vec<ToolPath>) {
    let program = editor.program();
    let n = program.waypoints.len();
    let joints: Vec<_> = (0..n).map(|k| editor.joints(robot, k)).collect();
    let ghosts = joints
        .iter()
        .enumerate()
        .filter_map(|(k, q)| {
            q.as_ref().map(|q| Ghost {
                arm: arm_pose_with(robot, q, meshes),
                opacity: if editor.selected() == Some(k) {
                    GHOST_OPACITY_SELECTED
                } else {
                    GHOST_OPACITY
                },
            })
        })
        .collect();
    let refused = |k: usize| -> bool {
        matches!(editor.checked(), Checked::Refused(issues)
            if issues.iter().any(|i| i.waypoint == k && i.part != Part::Program))
    };
    let tool = |q: &dragteach_core::JointVector| vec3_from(&robot.fk(q));
    let mut stretches = Vec::with_capacity(n.saturating_sub(1));
    if let Some(plan) = editor.plan() {
        let arrivals = plan.arrivals_s();
        let mut cursor = 0;
        for pair in arrivals.windows(2) {
            let points_m = (0..=SAMPLES_PER_STRETCH)
                .map(|i| {
                    let t = pair[0] + (pair[1] - pair[0]) * i as f64 / SAMPLES_PER_STRETCH as f64;
                    tool(&plan.path.state_at(t, &mut cursor).q)
                })
                .collect();
            stretches.push(ToolPath {
                points_m,
                refused: false,
            });
        }
        return (ghosts, stretches);
    }
    for k in 1..n {
        let w = &program.waypoints[k];
        let points_m = match (w.motion, &joints[k - 1], &joints[k]) {
            (Motion::Joint, Some(a), Some(b)) => (0..=SAMPLES_PER_STRETCH)
                .map(|i| tool(&a.lerp(b, i as f64 / SAMPLES_PER_STRETCH as f64)))
                .collect(),
            _ => {
                let p =
                    |k: usize| Vec3::from_array(program.waypoints[k].position_m.map(|v| v as f32));
                vec![p(k - 1), p(k)]
            }
        };
        stretches.push(ToolPath {
            points_m,
            refused: refused(k),
        });
    }
    (ghosts, stretches)
}

#[cfg(test)]
mod tests {
    #[cfg(target_family = "wasm")]
    use wasm_bindgen_test::wasm_bindgen_test as test;

    use super::*;
    use dragteach_core::AdmittanceParams;

    #[test]
    fn the_drawing_has_a_ghost_a_waypoint_and_a_path_through_their_tools() {
        let robot = Robot::paper_arm();
        let mut s = Session::new(robot.clone(), AdmittanceParams::default()).expect("defaults");
        let mut q = robot.home();
        for k in 0..3 {
            q[0] = 0.4 * k as f64;
            q[1] = 0.8 - 0.1 * k as f64;
            s.program_mut().add(&robot, &q).expect("added");
        }
        let ends = |path: &[ToolPath], k: usize| {
            let p = &path[k].points_m;
            (p[0], p[p.len() - 1])
        };
        let points: Vec<Vec3> = s
            .program()
            .program()
            .waypoints
            .iter()
            .map(|w| Vec3::from_array(w.position_m.map(|v| v as f32)))
            .collect();
        let at = |k: usize| points[k];
        for planned in [false, true] {
            if planned {
                assert!(matches!(s.check_program(), Checked::Planned(_)));
            }
            let (ghosts, path) = program_drawing(&robot, s.program(), &RobotMeshes::default());
            assert_eq!(ghosts.len(), 3);
            assert_eq!(path.len(), 2);
            for k in 0..2 {
                let (a, b) = ends(&path, k);
                assert!((a - at(k)).length() < 1e-4, "{planned}: {a} {}", at(k));
                assert!(
                    (b - at(k + 1)).length() < 1e-4,
                    "{planned}: {b} {}",
                    at(k + 1)
                );
            }
            let selected = s.program().selected().expect("the last added");
            assert_eq!(selected, 2);
            assert!(ghosts[2].opacity > ghosts[0].opacity);
        }
        // The timeline of the plan: from rest to rest, moving between, under the cap.
        let view = ProgramView::of(&robot, s.program(), None);
        let tl = &view.timeline;
        assert_eq!(tl.len(), TIMELINE_POINTS + 1);
        assert!(tl[0].speed_m_per_s < 1e-6 && tl[tl.len() - 1].speed_m_per_s < 1e-6);
        let fastest = tl.iter().map(|p| p.speed_m_per_s).fold(0.0, f64::max);
        let cap = s.controller().params().speed_cap_m_per_s;
        assert!(
            fastest > 0.01 && fastest <= cap * 1.001,
            "{fastest} against {cap}"
        );
        assert!(tl.iter().all(|p| p.w.is_finite()));
        // An unreachable waypoint: the stretch to it is red, the other not.
        let mut p = s.program().program().clone();
        p.waypoints[2].q_rad = None;
        p.waypoints[2].position_m = [3.0, 0.0, 0.3];
        s.program_mut().load_json(&p.to_json(), 4).expect("loads");
        assert!(matches!(s.check_program(), Checked::Refused(_)));
        let (ghosts, path) = program_drawing(&robot, s.program(), &RobotMeshes::default());
        assert_eq!(ghosts.len(), 2, "no joints for the unreachable one");
        assert!(!path[0].refused && path[1].refused);
    }
}
