//! The 3D view's pointer handling: a press on the end effector drags it (through the
//! [`Session`]'s spring), a press on the selected waypoint's tool moves that waypoint (its
//! elbow kept), a press elsewhere orbits (left button) or pans (right or middle
//! button, or Shift); the wheel zooms, or moves a drag in depth. Pixels are CSS pixels from
//! the canvas's top-left corner.

use dragteach_core::Robot;
use dragteach_render::Camera;
use glam::{Vec2, Vec3};

use crate::session::Session;

/// Orbit per pixel of pointer motion, radians.
const ORBIT_RAD_PER_PX: f32 = 0.008;
/// Zoom per wheel pixel (a notch is about 100 px): 1.1 per notch.
const ZOOM_PER_WHEEL_PX: f32 = 0.000_95;

/// What a pointer press is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Gesture {
    /// Nothing pressed.
    Idle,
    /// Dragging the end effector.
    Grab,
    /// Turning the camera.
    Orbit,
    /// Moving the camera's target.
    Pan,
    /// Dragging the selected waypoint's ghost by its tool.
    Waypoint,
    /// Sliding the selected waypoint's elbow along its self-motion.
    Elbow,
}

/// The camera, the canvas size and the gesture in progress.
#[derive(Debug, Clone, PartialEq)]
pub struct View {
    /// The camera.
    pub camera: Camera,
    width_px: f32,
    height_px: f32,
    gesture: Gesture,
    last_px: Vec2,
    hover: bool,
    /// The waypoint dragged and a point of the camera-facing plane its tool moves on.
    waypoint_drag: Option<(usize, Vec3)>,
}

impl View {
    /// A view with `camera` on a canvas of the given CSS size.
    pub fn new(camera: Camera, width_px: f32, height_px: f32) -> Self {
        let mut view = Self {
            camera,
            width_px: 1.0,
            height_px: 1.0,
            gesture: Gesture::Idle,
            last_px: Vec2::ZERO,
            hover: false,
            waypoint_drag: None,
        };
        view.set_size(width_px, height_px);
        view
    }

    /// The canvas's CSS size changed. Sizes that are not positive are ignored.
    pub fn set_size(&mut self, width_px: f32, height_px: f32) {
        if width_px.is_finite() && height_px.is_finite() && width_px >= 1.0 && height_px >= 1.0 {
            self.width_px = width_px;
            self.height_px = height_px;
        }
    }

    /// The canvas's CSS size.
    pub fn size_px(&self) -> (f32, f32) {
        (self.width_px, self.height_px)
    }

    /// The gesture in progress.
    pub fn gesture(&self) -> Gesture {
        self.gesture
    }

    /// True while the pointer hovers over the end effector.
    pub fn hover(&self) -> bool {
        self.hover
    }

    /// The world ray under a CSS pixel.
    pub fn ray(&self, x_px: f32, y_px: f32) -> (Vec3, Vec3) {
        self.camera
            .pixel_to_ray(x_px, y_px, self.width_px, self.height_px)
    }

    /// The camera's viewing direction.
    pub fn view_dir(&self) -> Vec3 {
        (self.camera.target_m - self.camera.eye_m()).normalize_or_zero()
    }

    /// The camera's right, in the world.
    pub fn right(&self) -> Vec3 {
        self.view_dir().cross(Vec3::Z).normalize_or_zero()
    }

    /// Where a world point is on the canvas, CSS pixels.
    pub fn to_px(&self, point_m: Vec3) -> Option<Vec2> {
        self.camera
            .world_to_pixel(point_m, self.width_px, self.height_px)
    }

    /// CSS pixels per metre for a motion along the camera's right at `point_m`.
    pub fn px_per_m_at(&self, point_m: Vec3) -> Option<f32> {
        let a = self.to_px(point_m)?;
        let b = self.to_px(point_m + 0.1 * self.right())?;
        Some((b - a).length() / 0.1)
    }

    /// A press. Button 0 on the end effector grabs it; button 0 elsewhere orbits (with
    /// `shift`, pans); other buttons pan. Returns true when it grabbed.
    pub fn pointer_down(
        &mut self,
        session: &mut Session,
        x_px: f32,
        y_px: f32,
        button: i16,
        shift: bool,
    ) -> bool {
        if !(x_px.is_finite() && y_px.is_finite()) {
            return false;
        }
        self.last_px = Vec2::new(x_px, y_px);
        if button == 0 {
            let (origin, dir) = self.ray(x_px, y_px);
            if session.grab_start(origin, dir, self.view_dir()) {
                self.gesture = Gesture::Grab;
                return true;
            }
            if let Some(k) = session.picks_waypoint(origin, dir) {
                let p = session.program().program().waypoints[k].position_m;
                self.waypoint_drag = Some((k, Vec3::from_array(p.map(|v| v as f32))));
                self.gesture = Gesture::Waypoint;
                return true;
            }
            if session.start_elbow_slide(origin, dir) {
                self.gesture = Gesture::Elbow;
                return true;
            }
        }
        self.gesture = if button == 0 && !shift {
            Gesture::Orbit
        } else {
            Gesture::Pan
        };
        false
    }

    /// The pointer moved (pressed or not). With `shift` during a drag, vertical motion moves
    /// the drag plane in depth instead (up: away from the camera).
    pub fn pointer_move(&mut self, session: &mut Session, x_px: f32, y_px: f32, shift: bool) {
        if !(x_px.is_finite() && y_px.is_finite()) {
            return;
        }
        let p = Vec2::new(x_px, y_px);
        let d = p - self.last_px;
        self.last_px = p;
        match self.gesture {
            Gesture::Grab if shift => {
                let ee = session.ee_m();
                if let Some(px_per_m) = self.px_per_m_at(ee).filter(|v| *v > 0.0) {
                    let step_m = session.spring().depth_step_m as f32;
                    if step_m > 0.0 {
                        session.grab_depth(-d.y / px_per_m / step_m);
                    }
                }
            }
            Gesture::Grab => {
                let (origin, dir) = self.ray(x_px, y_px);
                session.grab_move(origin, dir);
            }
            Gesture::Waypoint => {
                let (origin, dir) = self.ray(x_px, y_px);
                let normal = self.view_dir();
                if let Some((k, on_plane)) = self.waypoint_drag {
                    let along = dir.dot(normal);
                    if along.abs() > 1e-6 {
                        let t = (on_plane - origin).dot(normal) / along;
                        // A waypoint without joints (none taught, none planned) stays.
                        let _ = session.drag_waypoint(k, origin + dir * t);
                    }
                }
            }
            Gesture::Elbow => {
                // Out of the session's reach, a stale waypoint only leaves the slide.
                let camera = &self.camera;
                let (w, h) = (self.width_px, self.height_px);
                let _ = session.slide_elbow(|m| camera.world_to_pixel(m, w, h), p);
            }
            Gesture::Orbit => self
                .camera
                .orbit(-d.x * ORBIT_RAD_PER_PX, d.y * ORBIT_RAD_PER_PX),
            Gesture::Pan => self.camera.pan(d.x, d.y, self.width_px, self.height_px),
            Gesture::Idle => {
                let (origin, dir) = self.ray(x_px, y_px);
                self.hover = session.picks(origin, dir)
                    || session.picks_waypoint(origin, dir).is_some()
                    || session.picks_elbow(origin, dir)
                    || session.picks_ring(origin, dir, self.view_dir());
            }
        }
    }

    /// The press ended (or was cancelled).
    pub fn pointer_up(&mut self, session: &mut Session) {
        if self.gesture == Gesture::Grab {
            session.grab_end();
        }
        if self.gesture == Gesture::Waypoint {
            session.release_waypoint();
        }
        if self.gesture == Gesture::Elbow {
            session.end_elbow_slide();
        }
        self.waypoint_drag = None;
        self.gesture = Gesture::Idle;
    }

    /// A wheel turn of `delta_px` (positive: toward the user). Zooms, or during a drag moves
    /// the drag plane one step per notch (positive: closer to the camera).
    pub fn wheel(&mut self, session: &mut Session, delta_px: f32) {
        if !delta_px.is_finite() {
            return;
        }
        if self.gesture == Gesture::Grab {
            session.grab_depth(-delta_px.signum());
        } else {
            self.camera.zoom((delta_px * ZOOM_PER_WHEEL_PX).exp());
        }
    }

    /// A pinch: `factor` above 1 spreads the fingers (zoom in).
    pub fn pinch(&mut self, factor: f32) {
        if factor.is_finite() && factor > 0.0 {
            self.camera.zoom(1.0 / factor);
        }
    }
}

/// Whether a bridge's robot is the arm the view already frames, so the view is kept: the
/// same name, joints, limits and home, and the tool at home within a micrometre. The paper's
/// arm from its JSON and from a bridge's URDF are the same arm.
pub fn same_arm(a: &Robot, b: &Robot) -> bool {
    let tool_at_home = |r: &Robot| r.tool_pose(&r.home()).translation.vector;
    a.name() == b.name()
        && a.dof() == b.dof()
        && a.min() == b.min()
        && a.max() == b.max()
        && a.home() == b.home()
        && (tool_at_home(a) - tool_at_home(b)).norm() < 1e-6
}

#[cfg(test)]
mod tests {
    #[cfg(target_family = "wasm")]
    use wasm_bindgen_test::wasm_bindgen_test as test;

    use super::*;
    use dragteach_core::{AdmittanceParams, Robot};

    fn setup() -> (View, Session) {
        let robot = Robot::paper_arm();
        let camera = dragteach_render::camera_for_robot(&robot);
        let session = Session::new(robot, AdmittanceParams::default()).expect("default parameters");
        (View::new(camera, 800.0, 600.0), session)
    }

    #[test]
    fn pressing_on_the_end_effector_grabs_it_and_moving_right_pulls_right() {
        let (mut view, mut s) = setup();
        let ee = s.ee_m();
        let px = view.to_px(ee).expect("in view");
        assert!(view.pointer_down(&mut s, px.x, px.y, 0, false));
        assert_eq!(view.gesture(), Gesture::Grab);
        let ppm = view.px_per_m_at(ee).expect("in view");
        view.pointer_move(&mut s, px.x + 0.1 * ppm, px.y, false);
        s.advance(0.02);
        let f = s.hand_force_n();
        let along = f.as_vec3().dot(view.right());
        assert!(
            along > 15.0,
            "force along the camera's right: {along} ({f})"
        );
        view.pointer_up(&mut s);
        assert!(s.grab().is_none());
        assert_eq!(view.gesture(), Gesture::Idle);
    }

    #[test]
    fn dragging_a_waypoints_elbow_slides_it_along_the_self_motion_and_the_tool_stays() {
        for (name, robot) in [
            ("paper", Robot::paper_arm()),
            ("panda", {
                let (_, text) = dragteach_core::robot::SHIPPED_ROBOTS
                    .iter()
                    .find(|(n, _)| *n == "panda.urdf")
                    .expect("shipped");
                Robot::from_urdf(text, None, None).expect("valid")
            }),
        ] {
            let camera = dragteach_render::camera_for_robot(&robot);
            let mut s = Session::new(robot.clone(), AdmittanceParams::default()).expect("defaults");
            let mut view = View::new(camera, 800.0, 600.0);
            let k = s.add_waypoint().expect("added");
            s.program_mut().select(Some(k)).expect("selected");
            let before = s.program().joints(&robot, k).expect("taught");
            let tool = robot.fk(&before);
            let elbow = s.selected_elbow_m().expect("an elbow to slide");
            let px = view.to_px(elbow.as_vec3()).expect("in view");
            assert!(view.pointer_down(&mut s, px.x, px.y, 0, false), "{name}");
            assert_eq!(view.gesture(), Gesture::Elbow, "{name}");
            let mut w_seen = Vec::new();
            for step in 1..=6 {
                view.pointer_move(
                    &mut s,
                    px.x + 15.0 * step as f32,
                    px.y - 10.0 * step as f32,
                    false,
                );
                let q = s.program().joints(&robot, k).expect("joints");
                w_seen.push(dragteach_core::objective::w(&robot, &q));
            }
            view.pointer_up(&mut s);
            assert_eq!(view.gesture(), Gesture::Idle);
            assert!(!s.is_sliding_elbow());
            let after = s.program().joints(&robot, k).expect("joints");
            let moved = (0..robot.dof())
                .map(|i| (after[i] - before[i]).abs())
                .fold(0.0, f64::max);
            assert!(moved > 0.05, "{name}: the joints moved {moved} rad");
            let drift = (robot.fk(&after) - tool).norm();
            assert!(drift < 2e-4, "{name}: the tool moved {drift} m");
            assert!(robot.within_limits(&after), "{name}");
            // The elbow followed the pointer: it is drawn closer to where the pointer let go.
            let new_elbow = s.selected_elbow_m().expect("an elbow");
            let end = glam::Vec2::new(px.x + 90.0, px.y - 60.0);
            let drawn = view.to_px(new_elbow.as_vec3()).expect("in view");
            assert!(
                drawn.distance(end) < px.distance(end),
                "{name}: the elbow is drawn at {drawn}, the pointer let go at {end}, it was at {px}"
            );
            assert!(w_seen.iter().all(|w| w.is_finite()));
        }
    }

    #[test]
    fn pressing_elsewhere_orbits_and_does_not_move_the_arm() {
        let (mut view, mut s) = setup();
        let before = view.camera;
        assert!(!view.pointer_down(&mut s, 20.0, 20.0, 0, false));
        assert_eq!(view.gesture(), Gesture::Orbit);
        view.pointer_move(&mut s, 80.0, 20.0, false);
        assert!(view.camera.yaw_rad != before.yaw_rad);
        view.pointer_up(&mut s);
        assert!(!view.pointer_down(&mut s, 20.0, 20.0, 2, false));
        assert_eq!(view.gesture(), Gesture::Pan);
        view.pointer_move(&mut s, 40.0, 40.0, false);
        assert!(view.camera.target_m != before.target_m);
        view.pointer_up(&mut s);
        s.advance(0.1);
        assert_eq!(s.hand_force_n(), glam::DVec3::ZERO);
    }

    #[test]
    fn the_wheel_zooms_or_moves_a_drag_in_depth() {
        let (mut view, mut s) = setup();
        let d = view.camera.distance_m;
        view.wheel(&mut s, 100.0);
        assert!(view.camera.distance_m > d);
        view.wheel(&mut s, f32::NAN);
        assert!(view.camera.distance_m.is_finite());
        let px = view.to_px(s.ee_m()).expect("in view");
        assert!(view.pointer_down(&mut s, px.x, px.y, 0, false));
        for _ in 0..5 {
            view.wheel(&mut s, -100.0);
        }
        s.advance(0.01);
        let f = s.hand_force_n().as_vec3();
        // Five steps of 1 cm away from the camera at 200 N/m: 10 N along the view.
        assert!((f.dot(view.view_dir()) - 10.0).abs() < 0.5, "{f}");
    }

    #[test]
    fn non_finite_pointer_positions_do_nothing() {
        let (mut view, mut s) = setup();
        assert!(!view.pointer_down(&mut s, f32::NAN, 0.0, 0, false));
        assert_eq!(view.gesture(), Gesture::Idle);
        view.set_size(0.0, f32::NAN);
        assert_eq!(view.size_px(), (800.0, 600.0));
    }

    #[test]
    fn the_papers_arm_from_a_bridges_urdf_is_the_arm_shown() {
        let paper = Robot::paper_arm();
        let from_urdf = Robot::from_urdf(&paper.to_urdf(), None, None).expect("its URDF");
        assert!(same_arm(&paper, &from_urdf));
        let (_, ur5e) = dragteach_core::robot::SHIPPED_ROBOTS[3];
        let ur5e = Robot::from_urdf(ur5e, None, None).expect("shipped");
        assert!(!same_arm(&paper, &ur5e));
        let mut d = paper.description().clone();
        d.joints[2].a_m += 0.01;
        let longer = Robot::from_description(d).expect("valid");
        assert!(!same_arm(&paper, &longer), "a longer link is another arm");
    }
}
