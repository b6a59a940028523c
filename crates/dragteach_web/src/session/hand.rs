//! The hand: the mouse's grab of the end effector and the spring it pulls with. Picking is
//! here once, for the grab and for the hover highlight alike.

use glam::{DVec3, Vec3};

use crate::drag::{Grab, SpringError, SpringParams, spring_force};

/// The grab handle is picked within this multiple of its drawn radius (easier to hit).
pub const PICK_RADIUS_SCALE: f32 = 1.5;

/// The grab in progress, the spring and the force it pulled with last.
#[derive(Debug, Clone)]
pub struct Hand {
    spring: SpringParams,
    grab: Option<Grab>,
    force_n: DVec3,
    handle_radius_m: f32,
}

impl Hand {
    /// A hand that picks a handle drawn `handle_radius_m` wide.
    pub fn new(handle_radius_m: f32) -> Self {
        Self {
            spring: SpringParams::default(),
            grab: None,
            force_n: DVec3::ZERO,
            handle_radius_m,
        }
    }

    /// Where along the cursor ray (unit `dir` from `origin`) it meets the handle at `ee_m`.
    pub fn pick(&self, origin: Vec3, dir: Vec3, ee_m: Vec3) -> Option<f32> {
        let radius = self.handle_radius_m * PICK_RADIUS_SCALE;
        dragteach_render::ray_sphere_hit(origin, dir, ee_m, radius)
    }

    /// Grabs the handle at `ee_m` where the ray meets it (`view_dir`: the camera's viewing
    /// direction); returns whether it hit.
    pub fn grab(&mut self, origin: Vec3, dir: Vec3, ee_m: Vec3, view_dir: Vec3) -> bool {
        let Some(t) = self.pick(origin, dir, ee_m) else {
            return false;
        };
        self.grab = Some(Grab::start(origin, dir, t, ee_m, view_dir));
        true
    }

    /// Moves the hand along a new cursor ray.
    pub fn move_to(&mut self, origin: Vec3, dir: Vec3) {
        if let Some(grab) = &mut self.grab {
            grab.move_to(origin, dir);
        }
    }

    /// Moves the drag plane by `steps` wheel steps away from the camera (negative: closer).
    pub fn push_depth(&mut self, steps: f32) {
        let step = self.spring.depth_step_m as f32;
        if let Some(grab) = &mut self.grab {
            grab.push_depth(steps * step);
        }
    }

    /// Lets go: the next pull is zero.
    pub fn release(&mut self) {
        self.grab = None;
    }

    /// Lets go and forgets the last force at once.
    pub fn release_now(&mut self) {
        self.grab = None;
        self.force_n = DVec3::ZERO;
    }

    /// The spring's pull on an end effector at `ee_m` (zero when nothing is held), kept as
    /// the last force.
    pub fn pull(&mut self, ee_m: DVec3) -> DVec3 {
        self.force_n = match &self.grab {
            Some(grab) => spring_force(grab.stretch_m(ee_m), &self.spring),
            None => DVec3::ZERO,
        };
        self.force_n
    }

    /// No pull (a replay drives the arm): the last force is zero.
    pub fn rest(&mut self) {
        self.force_n = DVec3::ZERO;
    }

    /// The last force, newtons.
    pub fn force_n(&self) -> DVec3 {
        self.force_n
    }

    /// The grab in progress.
    pub fn grabbed(&self) -> Option<&Grab> {
        self.grab.as_ref()
    }

    /// The drawn radius of the grab handle.
    pub fn handle_radius_m(&self) -> f32 {
        self.handle_radius_m
    }

    /// The spring's parameters.
    pub fn spring(&self) -> &SpringParams {
        &self.spring
    }

    /// Replaces the spring's parameters, after checking them.
    pub fn set_spring(&mut self, spring: SpringParams) -> Result<(), SpringError> {
        spring.validate()?;
        self.spring = spring;
        Ok(())
    }
}
