//! The hand: the mouse's grab of the end effector and the spring it pulls with, or of the
//! rotation ring and the rotational spring it turns the tool with. Picking is here once, for
//! the grab and for the hover highlight alike.

use glam::{DMat3, DVec3, Vec3};

use crate::drag::{Grab, RingGrab, SpringError, SpringParams, spring_force, spring_torque};

/// The grab handle is picked within this multiple of its drawn radius (easier to hit).
pub const PICK_RADIUS_SCALE: f32 = 1.5;

/// The rotation ring's radius, in handle radii.
pub const RING_RADIUS_SCALE: f32 = 3.5;

/// The grab in progress, the spring and the force it pulled with last.
#[derive(Debug, Clone)]
pub struct Hand {
    spring: SpringParams,
    grab: Option<Grab>,
    ring: Option<RingGrab>,
    force_n: DVec3,
    torque_n_m: DVec3,
    handle_radius_m: f32,
}

impl Hand {
    /// A hand that picks a handle drawn `handle_radius_m` wide.
    pub fn new(handle_radius_m: f32) -> Self {
        Self {
            spring: SpringParams::default(),
            grab: None,
            ring: None,
            force_n: DVec3::ZERO,
            torque_n_m: DVec3::ZERO,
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

    /// The rotation ring's radius.
    pub fn ring_radius_m(&self) -> f32 {
        self.handle_radius_m * RING_RADIUS_SCALE
    }

    /// Where along the cursor ray it crosses the rotation ring around `ee_m` (facing
    /// `view_dir`), within a handle's radius of it.
    pub fn pick_ring(&self, origin: Vec3, dir: Vec3, ee_m: Vec3, view_dir: Vec3) -> Option<f32> {
        let ring = dragteach_render::RotationRing {
            centre_m: ee_m,
            axis: view_dir.normalize_or_zero(),
            radius_m: self.ring_radius_m(),
            state: dragteach_render::HandleState::Idle,
        };
        ring.hit(origin, dir, self.handle_radius_m * PICK_RADIUS_SCALE)
    }

    /// Grabs the rotation ring where the ray crosses it, the tool at `tool_rotation`;
    /// returns whether it hit.
    pub fn grab_ring(
        &mut self,
        origin: Vec3,
        dir: Vec3,
        ee_m: Vec3,
        view_dir: Vec3,
        tool_rotation: DMat3,
    ) -> bool {
        if self.pick_ring(origin, dir, ee_m, view_dir).is_none() {
            return false;
        }
        self.ring = RingGrab::start(origin, dir, ee_m, view_dir, tool_rotation);
        self.ring.is_some()
    }

    /// Moves the hand along a new cursor ray (the tool point at `ee_m`, for the ring).
    pub fn move_to(&mut self, origin: Vec3, dir: Vec3, ee_m: Vec3) {
        if let Some(grab) = &mut self.grab {
            grab.move_to(origin, dir);
        }
        if let Some(ring) = &mut self.ring {
            ring.move_to(origin, dir, ee_m);
        }
    }

    /// The ring's twist in progress.
    pub fn ring(&self) -> Option<&RingGrab> {
        self.ring.as_ref()
    }

    /// The rotational spring's torque on a tool at `tool_rotation` (zero when the ring is
    /// not held), kept as the last torque.
    pub fn twist(&mut self, tool_rotation: DMat3) -> DVec3 {
        self.torque_n_m = match &self.ring {
            Some(ring) => spring_torque(ring.twist_rad(tool_rotation), ring.axis(), &self.spring),
            None => DVec3::ZERO,
        };
        self.torque_n_m
    }

    /// The last torque, newton-metres.
    pub fn torque_n_m(&self) -> DVec3 {
        self.torque_n_m
    }

    /// Moves the drag plane by `steps` wheel steps away from the camera (negative: closer).
    pub fn push_depth(&mut self, steps: f32) {
        let step = self.spring.depth_step_m as f32;
        if let Some(grab) = &mut self.grab {
            grab.push_depth(steps * step);
        }
    }

    /// Lets go: the next pull and twist are zero.
    pub fn release(&mut self) {
        self.grab = None;
        self.ring = None;
    }

    /// Lets go and forgets the last force and torque at once.
    pub fn release_now(&mut self) {
        self.release();
        self.force_n = DVec3::ZERO;
        self.torque_n_m = DVec3::ZERO;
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

    /// No pull (a replay drives the arm): the last force and torque are zero.
    pub fn rest(&mut self) {
        self.force_n = DVec3::ZERO;
        self.torque_n_m = DVec3::ZERO;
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
