//! The mouse as a force sensor: a spring from the end effector to a point under the cursor.
//!
//! Pressing on the end effector anchors a plane facing the camera through the point grabbed.
//! While dragging, the cursor's ray meets that plane at the hand point; the hand pulls the
//! end effector with `F = k·d`, `d` from the end effector (plus the offset at which it was
//! grabbed) to the hand point, capped at a maximum. The wheel (or a modifier key) moves the
//! plane toward or away from the camera, for depth.
//!
//! In the full pose task a ring around the tool, in the plane facing the camera, turns it:
//! pressing on the ring grabs it, and while dragging, the angle the cursor has swept about
//! the tool (seen along the view) less the angle the tool has turned about that axis since
//! the grab is the stretch of a rotational spring, `τ = k_rot·θ` about the view axis, capped.

use glam::Vec3;
use serde::{Deserialize, Serialize};

/// The spring between the cursor and the end effector.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(target_family = "wasm", derive(tsify::Tsify))]
#[serde(default, deny_unknown_fields)]
pub struct SpringParams {
    /// Stiffness, newtons per metre of stretch.
    pub stiffness_n_per_m: f64,
    /// The force is capped at this magnitude, newtons.
    pub max_force_n: f64,
    /// How far one wheel step moves the drag plane along the view direction, metres.
    pub depth_step_m: f64,
    /// The rotation ring's stiffness, newton-metres per radian of twist.
    pub rotational_stiffness_n_m_per_rad: f64,
    /// The ring's torque is capped at this magnitude, newton-metres.
    pub max_torque_n_m: f64,
}

impl Default for SpringParams {
    /// 200 N/m: a 10 cm stretch pulls with 20 N; capped at 40 N; 1 cm per wheel step. The
    /// ring: 6 N·m/rad, a 20° twist turns with 2 N·m; capped at 4 N·m.
    fn default() -> Self {
        Self {
            stiffness_n_per_m: 200.0,
            max_force_n: 40.0,
            depth_step_m: 0.01,
            rotational_stiffness_n_m_per_rad: 6.0,
            max_torque_n_m: 4.0,
        }
    }
}

/// Why spring parameters were refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SpringError {
    /// A value was not finite or out of its range.
    #[error("spring parameter {name} = {value} is outside {min}..={max}")]
    OutOfRange {
        /// The field.
        name: &'static str,
        /// The value given.
        value: f64,
        /// Smallest accepted.
        min: f64,
        /// Largest accepted.
        max: f64,
    },
}

/// The range of every spring parameter, `(name, min, max)`.
const SPRING_RANGES: [(&str, f64, f64); 5] = [
    ("stiffness_n_per_m", 0.0, 10_000.0),
    ("max_force_n", 0.0, 500.0),
    ("depth_step_m", 0.0, 1.0),
    ("rotational_stiffness_n_m_per_rad", 0.0, 1000.0),
    ("max_torque_n_m", 0.0, 100.0),
];

impl SpringParams {
    /// The range `[min, max]` of a spring parameter, by name.
    pub fn range_of(name: &str) -> Option<(f64, f64)> {
        SPRING_RANGES
            .iter()
            .find(|(n, _, _)| *n == name)
            .map(|&(_, min, max)| (min, max))
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<(), SpringError> {
        let values = [
            self.stiffness_n_per_m,
            self.max_force_n,
            self.depth_step_m,
            self.rotational_stiffness_n_m_per_rad,
            self.max_torque_n_m,
        ];
        for ((name, min, max), value) in SPRING_RANGES.into_iter().zip(values) {
            if !(value.is_finite() && (min..=max).contains(&value)) {
                return Err(SpringError::OutOfRange {
                    name,
                    value,
                    min,
                    max,
                });
            }
        }
        Ok(())
    }
}

/// The spring force `k·d` capped at `max_force_n`; zero for a non-finite stretch.
///
/// # Examples
/// ```
/// use dragteach_web::drag::{spring_force, SpringParams};
/// let p = SpringParams::default();
/// let f = spring_force(glam::DVec3::new(0.1, 0.0, 0.0), &p);
/// assert!((f.x - 20.0).abs() < 1e-9);
/// ```
pub fn spring_force(stretch_m: glam::DVec3, params: &SpringParams) -> glam::DVec3 {
    if !stretch_m.is_finite() {
        return glam::DVec3::ZERO;
    }
    let f = stretch_m * params.stiffness_n_per_m;
    let magnitude = f.length();
    if magnitude > params.max_force_n && magnitude > 0.0 {
        f * (params.max_force_n / magnitude)
    } else {
        f
    }
}

/// The ring's torque `k_rot·θ` about `axis` (unit), capped at `max_torque_n_m`; zero for a
/// twist that is not finite.
pub fn spring_torque(twist_rad: f64, axis: glam::DVec3, params: &SpringParams) -> glam::DVec3 {
    if !(twist_rad.is_finite() && axis.is_finite()) {
        return glam::DVec3::ZERO;
    }
    let t = (twist_rad * params.rotational_stiffness_n_m_per_rad)
        .clamp(-params.max_torque_n_m, params.max_torque_n_m);
    axis * t
}

/// One twist of the rotation ring in progress.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RingGrab {
    /// The ring's axis (unit), world frame: the camera's viewing direction at the grab.
    axis: glam::DVec3,
    /// Where on the ring it was grabbed, as a unit direction from the tool point.
    start: glam::DVec3,
    /// The cursor's direction from the tool point, now.
    hand: glam::DVec3,
    /// The tool frame's orientation at the grab.
    tool_at_grab: glam::DMat3,
}

impl RingGrab {
    /// Starts a twist where the cursor's ray (`origin`, unit `dir`) meets the ring's plane
    /// through the tool point `ee_m`, normal to `view_dir`; the tool at `tool_rotation`.
    /// `None` when the ray runs along the plane or meets it at the centre.
    pub fn start(
        origin: Vec3,
        dir: Vec3,
        ee_m: Vec3,
        view_dir: Vec3,
        tool_rotation: glam::DMat3,
    ) -> Option<Self> {
        let axis = view_dir.normalize_or_zero();
        let p = ray_plane(origin, dir, ee_m, axis)?;
        let start = (p - ee_m).as_dvec3().normalize_or_zero();
        (start != glam::DVec3::ZERO).then(|| Self {
            axis: axis.as_dvec3(),
            start,
            hand: start,
            tool_at_grab: tool_rotation,
        })
    }

    /// Moves the cursor to a new ray; the tool point is now at `ee_m` (the ring moves with
    /// it). A ray that misses the plane, or meets it at the centre, leaves the hand as it was.
    pub fn move_to(&mut self, origin: Vec3, dir: Vec3, ee_m: Vec3) {
        if let Some(p) = ray_plane(origin, dir, ee_m, self.axis.as_vec3()) {
            let d = (p - ee_m).as_dvec3();
            let d = d - self.axis * d.dot(self.axis);
            if d.length() > 1e-6 {
                self.hand = d.normalize();
            }
        }
    }

    /// The ring's axis.
    pub fn axis(&self) -> glam::DVec3 {
        self.axis
    }

    /// The twist: the angle the cursor swept about the axis since the grab, less the angle
    /// the tool (now at `tool_rotation`) turned about it, radians.
    pub fn twist_rad(&self, tool_rotation: glam::DMat3) -> f64 {
        let swept = self
            .axis
            .dot(self.start.cross(self.hand))
            .atan2(self.start.dot(self.hand));
        let turn = glam::DQuat::from_mat3(&(tool_rotation * self.tool_at_grab.transpose()));
        let turned = turn.to_scaled_axis().dot(self.axis);
        let mut twist = swept - turned;
        // The shorter way round.
        while twist > std::f64::consts::PI {
            twist -= std::f64::consts::TAU;
        }
        while twist < -std::f64::consts::PI {
            twist += std::f64::consts::TAU;
        }
        twist
    }
}

/// Where a ray meets a plane, or `None` when it runs parallel to it or the plane is behind.
pub fn ray_plane(origin: Vec3, dir: Vec3, plane_point: Vec3, plane_normal: Vec3) -> Option<Vec3> {
    let denom = dir.dot(plane_normal);
    if denom.abs() < 1e-6 {
        return None;
    }
    let t = (plane_point - origin).dot(plane_normal) / denom;
    (t.is_finite() && t >= 0.0).then(|| origin + t * dir)
}

/// One drag in progress: the plane it moves in and where on the end effector it was grabbed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grab {
    /// A point of the drag plane, world frame.
    plane_point_m: Vec3,
    /// The plane's unit normal: the camera's viewing direction at the grab.
    plane_normal: Vec3,
    /// Grabbed point minus the end effector at the grab: kept so the press itself pulls
    /// with no force.
    offset_m: Vec3,
    /// The hand point: where the cursor's ray last met the plane.
    hand_m: Vec3,
}

impl Grab {
    /// Starts a drag where the cursor ray (`origin`, unit `dir`) hits the end effector at
    /// distance `hit_t`, with the camera looking along `view_dir`.
    pub fn start(origin: Vec3, dir: Vec3, hit_t: f32, ee_m: Vec3, view_dir: Vec3) -> Self {
        let grabbed = origin + hit_t * dir;
        let normal = view_dir.normalize_or_zero();
        let normal = if normal == Vec3::ZERO { -dir } else { normal };
        Self {
            plane_point_m: grabbed,
            plane_normal: normal,
            offset_m: grabbed - ee_m,
            hand_m: grabbed,
        }
    }

    /// Moves the hand to where the cursor's ray meets the drag plane; a ray that misses
    /// the plane leaves the hand where it was.
    pub fn move_to(&mut self, origin: Vec3, dir: Vec3) {
        if let Some(p) = ray_plane(origin, dir, self.plane_point_m, self.plane_normal) {
            self.hand_m = p;
        }
    }

    /// Moves the plane (and the hand with it) by `depth_m` along the view direction:
    /// positive is away from the camera.
    pub fn push_depth(&mut self, depth_m: f32) {
        if depth_m.is_finite() {
            self.plane_point_m += depth_m * self.plane_normal;
            self.hand_m += depth_m * self.plane_normal;
        }
    }

    /// The hand point, world frame.
    pub fn hand_m(&self) -> Vec3 {
        self.hand_m
    }

    /// The point on the end effector the hand holds, for an end effector at `ee_m`.
    pub fn held_point_m(&self, ee_m: Vec3) -> Vec3 {
        ee_m + self.offset_m
    }

    /// The spring's stretch for an end effector at `ee_m`: from the held point to the hand.
    pub fn stretch_m(&self, ee_m: glam::DVec3) -> glam::DVec3 {
        (self.hand_m - self.offset_m).as_dvec3() - ee_m
    }
}

#[cfg(test)]
mod tests {
    #[cfg(target_family = "wasm")]
    use wasm_bindgen_test::wasm_bindgen_test as test;

    use super::*;
    use glam::DVec3;

    #[test]
    fn the_spring_is_linear_below_the_cap_and_capped_above_it() {
        let p = SpringParams::default();
        let f = spring_force(DVec3::new(0.0, 0.05, 0.0), &p);
        assert!((f - DVec3::new(0.0, 10.0, 0.0)).length() < 1e-9, "{f}");
        let f = spring_force(DVec3::new(0.0, 0.0, -1.0), &p);
        assert!((f.length() - p.max_force_n).abs() < 1e-9, "{f}");
        assert!(f.z < 0.0);
        assert_eq!(
            spring_force(DVec3::new(f64::NAN, 0.0, 0.0), &p),
            DVec3::ZERO
        );
    }

    #[test]
    fn a_press_pulls_with_no_force_and_a_move_pulls_toward_the_cursor() {
        let ee = Vec3::new(0.5, 0.0, 0.4);
        let eye = Vec3::new(0.5, -2.0, 0.4);
        let view = (ee - eye).normalize();
        // The press hits the front of a 3 cm handle.
        let grab = Grab::start(eye, view, 2.0 - 0.03, ee, view);
        assert!(grab.stretch_m(ee.as_dvec3()).length() < 1e-6);
        // The cursor moves right (+x seen from -y) by 10 cm on the plane.
        let mut grab = grab;
        let target = Vec3::new(0.6, -0.03, 0.4);
        grab.move_to(eye, (target - eye).normalize());
        let stretch = grab.stretch_m(ee.as_dvec3());
        assert!(
            (stretch - DVec3::new(0.1, 0.0, 0.0)).length() < 1e-5,
            "{stretch}"
        );
        // The stretch stays in the camera-facing plane.
        assert!(stretch.dot(view.as_dvec3()).abs() < 1e-5);
    }

    #[test]
    fn depth_moves_the_hand_along_the_view() {
        let ee = Vec3::ZERO;
        let eye = Vec3::new(0.0, -1.0, 0.0);
        let mut grab = Grab::start(eye, Vec3::Y, 1.0, ee, Vec3::Y);
        grab.push_depth(0.05);
        let s = grab.stretch_m(DVec3::ZERO);
        assert!((s - DVec3::new(0.0, 0.05, 0.0)).length() < 1e-6, "{s}");
        grab.push_depth(f32::NAN);
        assert!(grab.hand_m().is_finite());
    }

    #[test]
    fn a_ray_parallel_to_the_plane_leaves_the_hand_in_place() {
        let mut grab = Grab::start(Vec3::new(0.0, -1.0, 0.0), Vec3::Y, 1.0, Vec3::ZERO, Vec3::Y);
        let before = grab.hand_m();
        grab.move_to(Vec3::new(0.0, -1.0, 0.0), Vec3::X);
        assert_eq!(grab.hand_m(), before);
        assert_eq!(
            ray_plane(Vec3::ZERO, Vec3::X, Vec3::new(-1.0, 0.0, 0.0), Vec3::X),
            None,
            "a plane behind the origin"
        );
    }

    #[test]
    fn twisting_the_ring_turns_with_the_swept_angle_less_the_tools_turn() {
        let ee = Vec3::new(0.5, 0.0, 0.4);
        let eye = Vec3::new(0.5, -2.0, 0.4);
        let view = (ee - eye).normalize(); // +y
        let r = 0.1;
        // Grabbed at the ring's right (+x), then the cursor goes to its top (+z): a quarter
        // turn, counter-clockwise seen from the camera, which is −90° about +y.
        let on = |p: Vec3| (p - eye).normalize();
        let mut ring = RingGrab::start(eye, on(ee + Vec3::X * r), ee, view, glam::DMat3::IDENTITY)
            .expect("on the plane");
        assert!(ring.twist_rad(glam::DMat3::IDENTITY).abs() < 1e-9);
        ring.move_to(eye, on(ee + Vec3::Z * r), ee);
        let twist = ring.twist_rad(glam::DMat3::IDENTITY);
        assert!(
            (twist + std::f64::consts::FRAC_PI_2).abs() < 1e-5,
            "{twist}"
        );
        let p = SpringParams::default();
        let tau = spring_torque(twist, ring.axis(), &p);
        assert!(
            (tau.length() - p.max_torque_n_m).abs() < 1e-9,
            "capped: {tau}"
        );
        assert!(tau.y < 0.0, "{tau}");
        // Once the tool has turned the same way, the twist is gone.
        let turned = glam::DMat3::from_axis_angle(glam::DVec3::Y, -std::f64::consts::FRAC_PI_2);
        assert!(ring.twist_rad(turned).abs() < 1e-5);
        // The tool moved: the ring moves with it, and the angle is taken about its new centre.
        let moved = ee + Vec3::new(0.0, 0.0, 0.05);
        ring.move_to(eye, on(moved + Vec3::Z * r), moved);
        assert!((ring.twist_rad(glam::DMat3::IDENTITY) + std::f64::consts::FRAC_PI_2).abs() < 1e-5);
        assert_eq!(spring_torque(f64::NAN, ring.axis(), &p), glam::DVec3::ZERO);
        // A ray along the plane grabs nothing.
        assert!(RingGrab::start(eye, Vec3::X, ee, view, glam::DMat3::IDENTITY).is_none());
    }

    #[test]
    fn bad_spring_parameters_are_refused() {
        let mut p = SpringParams::default();
        assert!(p.validate().is_ok());
        p.stiffness_n_per_m = f64::NAN;
        assert!(matches!(
            p.validate(),
            Err(SpringError::OutOfRange {
                name: "stiffness_n_per_m",
                ..
            })
        ));
        p = SpringParams {
            max_force_n: -1.0,
            ..SpringParams::default()
        };
        assert!(p.validate().is_err());
    }
}
