//! The mouse as a force sensor: a spring from the end effector to a point under the cursor.
//!
//! Pressing on the end effector anchors a plane facing the camera through the point grabbed.
//! While dragging, the cursor's ray meets that plane at the hand point; the hand pulls the
//! end effector with `F = k·d`, `d` from the end effector (plus the offset at which it was
//! grabbed) to the hand point, capped at a maximum. The wheel (or a modifier key) moves the
//! plane toward or away from the camera, for depth.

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
}

impl Default for SpringParams {
    /// 200 N/m: a 10 cm stretch pulls with 20 N; capped at 40 N; 1 cm per wheel step.
    fn default() -> Self {
        Self {
            stiffness_n_per_m: 200.0,
            max_force_n: 40.0,
            depth_step_m: 0.01,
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
const SPRING_RANGES: [(&str, f64, f64); 3] = [
    ("stiffness_n_per_m", 0.0, 10_000.0),
    ("max_force_n", 0.0, 500.0),
    ("depth_step_m", 0.0, 1.0),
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
        let values = [self.stiffness_n_per_m, self.max_force_n, self.depth_step_m];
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
