//! The snapshot the page's scripts read every frame (readouts, plots, tests).

use dragteach_protocol::{Mode, StateFaults};
use serde::Serialize;

use crate::bridge_link::{BridgeLink, LinkStatus};
use crate::program_view::PageProgramStatus;
use crate::session::Session;
use crate::view::View;
use dragteach_teach::ReplayPhase;

/// The replay in progress.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[cfg_attr(target_family = "wasm", derive(tsify::Tsify))]
pub struct ReplayState {
    /// Approaching the start, playing, or done.
    pub phase: ReplayPhase,
    /// Time in the recording, seconds.
    pub time_s: f64,
    /// The recording's duration, seconds.
    pub duration_s: f64,
}

/// Everything the page shows, at one instant.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[cfg_attr(target_family = "wasm", derive(tsify::Tsify))]
pub struct State {
    /// Simulated time, seconds.
    pub t_s: f64,
    /// Measured joints, radians.
    pub q_rad: Vec<f64>,
    /// Lower joint limits, radians.
    pub q_min_rad: Vec<f64>,
    /// Upper joint limits, radians.
    pub q_max_rad: Vec<f64>,
    /// The robot's home pose, radians.
    pub home_rad: Vec<f64>,
    /// The end effector, base frame, metres.
    pub position_m: [f64; 3],
    /// The controller's reference point, metres.
    pub reference_m: [f64; 3],
    /// The hand force as measured (the spring), newtons.
    pub force_raw_n: [f64; 3],
    /// The force after conditioning (saturation, filter, deadband, axes), newtons.
    pub force_n: [f64; 3],
    /// The end effector's speed, m/s.
    pub speed_m_per_s: f64,
    /// W(q) at the measured joints.
    pub w: f64,
    /// The controller's mode (the bridge's when connected to one).
    pub mode: Mode,
    /// Active faults.
    pub faults: StateFaults,
    /// True while the e-stop is latched.
    pub estopped: bool,
    /// True while the end effector is dragged.
    pub dragging: bool,
    /// The rotation ring's radius, metres, while it is shown (the full pose task); none
    /// otherwise.
    pub ring_radius_m: Option<f32>,
    /// True while the rotation ring is twisted.
    pub twisting: bool,
    /// The ring's torque on the tool, N·m, base frame.
    pub torque_n_m: [f64; 3],
    /// True while the pointer hovers over the end effector.
    pub hover: bool,
    /// True while the arm is driven home.
    pub homing: bool,
    /// The safety envelope's limits that bound the command within the last moment
    /// (`joint_position`, `joint_speed`, `joint_acceleration`, `tool_speed`, `origin_speed`,
    /// `zone`, `braking`); the bridge's when connected to one.
    pub bound: Vec<String>,
    /// True while the configuration optimization moves the arm in its self-motion.
    pub optimizing: bool,
    /// True while a zone wall turns the motion along it.
    pub sliding: bool,
    /// How many keep-in, keep-out and floor zones the safety configuration has.
    pub zones: usize,
    /// The end effector on the canvas, CSS pixels from its top-left corner.
    pub ee_screen_px: Option<[f32; 2]>,
    /// CSS pixels per metre along the camera's right, at the end effector.
    pub px_per_m: Option<f32>,
    /// The camera's right in the world (a screen motion to the right moves along it).
    pub camera_right: [f32; 3],
    /// True while recording.
    pub recording: bool,
    /// Samples recorded so far.
    pub recorded_samples: usize,
    /// Samples in the current (finished or loaded) recording.
    pub recording_samples: usize,
    /// The replay in progress.
    pub replay: Option<ReplayState>,
    /// The teach program and its run.
    pub program: PageProgramStatus,
    /// Ticks run in the last frame.
    pub ticks_last_frame: u32,
    /// Wall time dropped because frames came too late, seconds.
    pub dropped_s: f64,
    /// The link to a bridge, when the page is (or was) connected to one.
    pub link: Option<LinkStatus>,
    /// True while the arm shown is a bridge's.
    pub remote: bool,
}

impl State {
    /// The snapshot of a session seen through a view, with the bridge link if there is one.
    /// The arm's figures are those of the arm shown (the page's own, or the bridge's).
    pub fn of(session: &Session, view: &View, link: Option<&BridgeLink>) -> Self {
        let robot = session.robot();
        let dof = robot.dof();
        let q = session.q();
        let ee = session.ee_m();
        let shown = session.shown();
        let f = shown.figures();
        let activity = shown.activity();
        let recorded = shown.recorded_samples(session.takes());
        Self {
            t_s: session.time_s(),
            q_rad: q.as_slice()[..dof].to_vec(),
            q_min_rad: robot.min().as_slice()[..dof].to_vec(),
            q_max_rad: robot.max().as_slice()[..dof].to_vec(),
            home_rad: robot.home().as_slice()[..dof].to_vec(),
            position_m: f.position_m,
            reference_m: f.reference_m,
            force_raw_n: f.force_raw_n,
            force_n: f.force_n,
            speed_m_per_s: f.speed_m_per_s,
            w: f.w,
            mode: f.mode,
            faults: f.faults,
            estopped: f.estopped,
            dragging: session.grab().is_some(),
            ring_radius_m: session.ring_shown().then(|| session.hand().ring_radius_m()),
            twisting: session.hand().ring().is_some(),
            torque_n_m: session.hand_torque_n_m().to_array(),
            hover: view.hover(),
            homing: session.is_homing(),
            bound: activity.bound,
            optimizing: activity.optimizing,
            sliding: activity.sliding,
            zones: session.controller().safety().zone_specs().len(),
            ee_screen_px: view.to_px(ee).map(|v| v.to_array()),
            px_per_m: view.px_per_m_at(ee),
            camera_right: view.right().to_array(),
            recording: recorded.is_some(),
            recorded_samples: recorded.unwrap_or(0),
            recording_samples: session.recording().map_or(0, |r| r.samples.len()),
            replay: shown.replay(session.takes()),
            program: PageProgramStatus::of(session),
            ticks_last_frame: session.ticks_last_frame(),
            dropped_s: session.schedule().dropped_s(),
            link: link.map(BridgeLink::status),
            remote: session.remote().is_some(),
        }
    }
}

#[cfg(test)]
mod tests {
    #[cfg(target_family = "wasm")]
    use wasm_bindgen_test::wasm_bindgen_test as test;

    use super::*;
    use dragteach_core::{AdmittanceParams, Robot};

    #[test]
    fn the_snapshot_has_every_joint_and_the_end_effector_on_screen() {
        let robot = Robot::paper_arm();
        let camera = dragteach_render::camera_for_robot(&robot);
        let s = Session::new(robot, AdmittanceParams::default()).expect("defaults");
        let view = View::new(camera, 800.0, 600.0);
        let st = State::of(&s, &view, None);
        assert_eq!(st.q_rad.len(), 4);
        assert!(st.q_rad.iter().zip(&st.q_min_rad).all(|(q, lo)| q >= lo));
        let px = st.ee_screen_px.expect("the end effector is in view");
        assert!((0.0..800.0).contains(&px[0]) && (0.0..600.0).contains(&px[1]));
        assert!(st.px_per_m.is_some_and(|v| v > 10.0));
        assert!(st.w.is_finite());
        let json = serde_json::to_string(&st).expect("serializable");
        assert!(json.contains("\"mode\":\"guiding\""));
    }
}
