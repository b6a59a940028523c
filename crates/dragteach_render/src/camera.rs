//! An orbit camera held as data, and the conversions between pixels and world rays that
//! picking needs.
//!
//! Pixels are measured from the top-left corner of the image, x to the right and y down, in
//! the same units as the width and height given (CSS pixels or physical pixels, as long as
//! they agree). The centre of the top-left pixel is (0.5, 0.5).

use glam::{Mat4, Vec2, Vec3, Vec4Swizzles};

/// The steepest the camera may look up or down, short of the poles where yaw is undefined.
const MAX_PITCH_RAD: f32 = 89.0 * std::f32::consts::PI / 180.0;
/// Images at least this wide for their height (5:4) see the camera's whole vertical field;
/// narrower ones see its horizontal field at this aspect (see [`Camera::fov_y_for`]).
pub const NARROWEST_FULL_ASPECT: f32 = 1.25;

/// A camera orbiting a target point; z is up.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// The point looked at and orbited, world frame, metres.
    pub target_m: Vec3,
    /// Angle about world z of the camera's position around the target (0 looks from +x).
    pub yaw_rad: f32,
    /// Elevation of the camera above the target's horizontal plane.
    pub pitch_rad: f32,
    /// Distance from the target.
    pub distance_m: f32,
    /// Vertical field of view.
    pub fov_y_rad: f32,
    /// Near clipping distance.
    pub near_m: f32,
    /// Far clipping distance.
    pub far_m: f32,
}

impl Default for Camera {
    /// A three-quarter view of the paper's arm.
    fn default() -> Self {
        Self::framing(Vec3::new(0.2, 0.0, 0.3), 2.0)
    }
}

impl Camera {
    /// A three-quarter view of `target_m` from `distance_m`.
    pub fn framing(target_m: Vec3, distance_m: f32) -> Self {
        Self {
            target_m,
            yaw_rad: -1.0,
            pitch_rad: 0.38,
            distance_m,
            fov_y_rad: 40f32.to_radians(),
            near_m: 0.02,
            far_m: 50.0,
        }
    }

    /// The camera position.
    pub fn eye_m(&self) -> Vec3 {
        let (sy, cy) = self.yaw_rad.sin_cos();
        let (sp, cp) = self.pitch_rad.sin_cos();
        self.target_m + self.distance_m * Vec3::new(cp * cy, cp * sy, sp)
    }

    /// The view matrix (camera from world), right-handed, looking down −z.
    pub fn camera_from_world(&self) -> Mat4 {
        Mat4::look_at_rh(self.eye_m(), self.target_m, Vec3::Z)
    }

    /// The vertical field of view for an image `width`×`height`: `fov_y_rad` down to an
    /// aspect of 5:4 (`NARROWEST_FULL_ASPECT`); wider for narrower images, so that their
    /// horizontal field stays that of a 5:4 image and what fits a landscape view still fits
    /// a phone held upright.
    pub fn fov_y_for(&self, width: f32, height: f32) -> f32 {
        let aspect = if height > 0.0 { width / height } else { 1.0 };
        if aspect >= NARROWEST_FULL_ASPECT || aspect <= 0.0 {
            self.fov_y_rad
        } else {
            2.0 * ((0.5 * self.fov_y_rad).tan() * NARROWEST_FULL_ASPECT / aspect).atan()
        }
    }

    /// The projection (clip from camera), depth in [0, 1] as wgpu expects.
    pub fn clip_from_camera(&self, width: f32, height: f32) -> Mat4 {
        let aspect = if height > 0.0 { width / height } else { 1.0 };
        Mat4::perspective_rh(
            self.fov_y_for(width, height),
            aspect,
            self.near_m,
            self.far_m,
        )
    }

    /// Projection times view.
    pub fn clip_from_world(&self, width: f32, height: f32) -> Mat4 {
        self.clip_from_camera(width, height) * self.camera_from_world()
    }

    /// The world ray under a pixel: its origin on the near plane and its unit direction.
    pub fn pixel_to_ray(&self, px: f32, py: f32, width: f32, height: f32) -> (Vec3, Vec3) {
        let ndc_x = 2.0 * px / width - 1.0;
        let ndc_y = 1.0 - 2.0 * py / height;
        let world_from_clip = self.clip_from_world(width, height).inverse();
        let unproject = |z: f32| {
            let p = world_from_clip * glam::Vec4::new(ndc_x, ndc_y, z, 1.0);
            p.xyz() / p.w
        };
        let near = unproject(0.0);
        let far = unproject(1.0);
        (near, (far - near).normalize_or_zero())
    }

    /// The pixel a world point projects to, or `None` when it is behind the camera.
    /// Points outside the image give coordinates outside `[0, width] × [0, height]`.
    pub fn world_to_pixel(&self, point_m: Vec3, width: f32, height: f32) -> Option<Vec2> {
        let clip = self.clip_from_world(width, height) * point_m.extend(1.0);
        if clip.w <= 1e-6 {
            return None;
        }
        let ndc = clip.xy() / clip.w;
        Some(Vec2::new(
            (ndc.x + 1.0) * 0.5 * width,
            (1.0 - ndc.y) * 0.5 * height,
        ))
    }

    /// Turns the camera about the target; pitch stays short of straight up or down.
    pub fn orbit(&mut self, delta_yaw_rad: f32, delta_pitch_rad: f32) {
        self.yaw_rad = (self.yaw_rad + delta_yaw_rad).rem_euclid(std::f32::consts::TAU);
        self.pitch_rad = (self.pitch_rad + delta_pitch_rad).clamp(-MAX_PITCH_RAD, MAX_PITCH_RAD);
    }

    /// Moves the target in the view plane so that the scene follows a pointer moved by
    /// `(dx_px, dy_px)` in an image `width_px`×`height_px`.
    pub fn pan(&mut self, dx_px: f32, dy_px: f32, width_px: f32, height_px: f32) {
        if height_px <= 0.0 {
            return;
        }
        let fov_y = self.fov_y_for(width_px, height_px);
        let metres_per_pixel = 2.0 * self.distance_m * (0.5 * fov_y).tan() / height_px;
        let forward = (self.target_m - self.eye_m()).normalize_or_zero();
        let right = forward.cross(Vec3::Z).normalize_or_zero();
        let up = right.cross(forward);
        self.target_m += (-dx_px * right + dy_px * up) * metres_per_pixel;
    }

    /// Multiplies the distance by `factor` (below 1 moves closer), kept between 10 near
    /// distances and half the far distance.
    pub fn zoom(&mut self, factor: f32) {
        if factor.is_finite() && factor > 0.0 {
            self.distance_m =
                (self.distance_m * factor).clamp(10.0 * self.near_m, 0.5 * self.far_m);
        }
    }
}

/// Distance along a ray to its first hit with a sphere, or `None` when it misses (or the
/// sphere lies behind the origin). `dir` must be a unit vector.
///
/// # Examples
/// ```
/// use glam::Vec3;
/// let t = dragteach_render::ray_sphere_hit(Vec3::ZERO, Vec3::X, Vec3::new(2.0, 0.0, 0.0), 0.5);
/// assert_eq!(t, Some(1.5));
/// ```
pub fn ray_sphere_hit(origin: Vec3, dir: Vec3, centre: Vec3, radius: f32) -> Option<f32> {
    let oc = origin - centre;
    let b = oc.dot(dir);
    let c = oc.length_squared() - radius * radius;
    let disc = b * b - c;
    if disc < 0.0 {
        return None;
    }
    let root = disc.sqrt();
    let t = if -b - root >= 0.0 {
        -b - root
    } else {
        -b + root
    };
    (t >= 0.0).then_some(t)
}

#[cfg(test)]
mod tests {
    use super::*;

    const W: f32 = 640.0;
    const H: f32 = 480.0;

    #[test]
    fn the_image_centre_looks_at_the_target() {
        let cam = Camera::default();
        let (origin, dir) = cam.pixel_to_ray(W / 2.0, H / 2.0, W, H);
        let to_target = (cam.target_m - origin).normalize();
        assert!(dir.dot(to_target) > 0.999_99, "{dir} vs {to_target}");
        let px = cam
            .world_to_pixel(cam.target_m, W, H)
            .expect("in front of the camera");
        assert!((px - Vec2::new(W / 2.0, H / 2.0)).length() < 1e-3, "{px}");
    }

    #[test]
    fn world_to_pixel_and_pixel_to_ray_are_inverse() {
        let mut cam = Camera::default();
        cam.orbit(0.7, 0.2);
        for p in [
            Vec3::new(0.5, 0.2, 0.1),
            Vec3::new(-0.3, 0.4, 0.8),
            Vec3::new(0.0, 0.0, 0.0),
        ] {
            let px = cam.world_to_pixel(p, W, H).expect("in front of the camera");
            let (origin, dir) = cam.pixel_to_ray(px.x, px.y, W, H);
            // The point lies on the ray.
            let along = (p - origin).dot(dir);
            let off = (origin + along * dir - p).length();
            assert!(along > 0.0 && off < 1e-4, "{p}: off the ray by {off}");
        }
    }

    #[test]
    fn up_in_the_world_is_up_in_the_image_and_x_is_right_from_the_front() {
        let mut cam = Camera::framing(Vec3::ZERO, 2.0);
        cam.yaw_rad = -std::f32::consts::FRAC_PI_2; // looking along +y
        cam.pitch_rad = 0.0;
        let low = cam
            .world_to_pixel(Vec3::ZERO, W, H)
            .expect("in front of the camera");
        let high = cam
            .world_to_pixel(Vec3::new(0.0, 0.0, 0.3), W, H)
            .expect("in front of the camera");
        let right = cam
            .world_to_pixel(Vec3::new(0.3, 0.0, 0.0), W, H)
            .expect("in front of the camera");
        assert!(high.y < low.y);
        assert!(right.x > low.x);
    }

    #[test]
    fn points_behind_the_camera_have_no_pixel() {
        let cam = Camera::default();
        let behind = cam.eye_m() + (cam.eye_m() - cam.target_m);
        assert_eq!(cam.world_to_pixel(behind, W, H), None);
    }

    #[test]
    fn orbit_clamps_pitch_and_zoom_clamps_distance() {
        let mut cam = Camera::default();
        cam.orbit(0.0, 10.0);
        assert!(cam.pitch_rad <= MAX_PITCH_RAD);
        cam.orbit(0.0, -20.0);
        assert!(cam.pitch_rad >= -MAX_PITCH_RAD);
        cam.zoom(1e-9);
        assert!(cam.distance_m >= 10.0 * cam.near_m);
        cam.zoom(f32::NAN);
        assert!(cam.distance_m.is_finite());
    }

    #[test]
    fn a_portrait_image_keeps_the_landscape_views_width() {
        let cam = Camera::default();
        // A point at the right edge of a 5:4 view, at the target's depth.
        let (w, h) = (800.0_f32, 640.0_f32);
        let edge = cam.pixel_to_ray(w, 0.5 * h, w, h);
        let forward = (cam.target_m - cam.eye_m()).normalize();
        let depth = (cam.target_m - edge.0).dot(forward) / edge.1.dot(forward);
        let p = edge.0 + edge.1 * depth;
        let landscape = cam.world_to_pixel(p, w, h).expect("in view");
        assert!((landscape.x - w).abs() < 1.0, "{landscape}");
        // Seen in a portrait image, it is at its right edge.
        let (pw, ph) = (480.0, 800.0);
        let portrait = cam.world_to_pixel(p, pw, ph).expect("in view");
        assert!((portrait.x - pw).abs() < 1.0, "{portrait}");
        assert!(cam.fov_y_for(pw, ph) > cam.fov_y_rad);
        assert_eq!(cam.fov_y_for(w, h), cam.fov_y_rad);
        // Panning follows the pointer there too.
        let mut panned = cam;
        let before = panned
            .world_to_pixel(panned.target_m, pw, ph)
            .expect("in view");
        let t = panned.target_m;
        panned.pan(30.0, 20.0, pw, ph);
        let after = panned.world_to_pixel(t, pw, ph).expect("in view");
        assert!(
            (after - before - Vec2::new(30.0, 20.0)).length() < 0.5,
            "{}",
            after - before
        );
    }

    #[test]
    fn pan_moves_the_target_with_the_pointer() {
        let mut cam = Camera::default();
        let p = cam.target_m;
        let before = cam.world_to_pixel(p, W, H).expect("in front of the camera");
        cam.pan(40.0, -25.0, W, H);
        let after = cam.world_to_pixel(p, W, H).expect("in front of the camera");
        let moved = after - before;
        assert!((moved - Vec2::new(40.0, -25.0)).length() < 0.5, "{moved}");
    }

    #[test]
    fn a_ray_through_the_handle_pixel_hits_the_handle() {
        let cam = Camera::default();
        let centre = Vec3::new(0.6, 0.1, 0.4);
        let px = cam
            .world_to_pixel(centre, W, H)
            .expect("in front of the camera");
        let (o, d) = cam.pixel_to_ray(px.x, px.y, W, H);
        assert!(ray_sphere_hit(o, d, centre, 0.03).is_some());
        let (o, d) = cam.pixel_to_ray(px.x + 60.0, px.y, W, H);
        assert!(ray_sphere_hit(o, d, centre, 0.03).is_none());
    }
}
