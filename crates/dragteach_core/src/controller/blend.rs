//! The parameters in force, blending toward the set ones: what tightens a limit takes
//! effect at once, only loosening is blended in.

use nalgebra::Matrix3;

use crate::Vec3;
use crate::admittance::AdmittanceParams;

/// Parameters as currently in force, blending toward the set ones.
#[derive(Debug, Clone, Copy)]
pub(super) struct Blended {
    pub(super) ka: f64,
    pub(super) kp: f64,
    pub(super) ki: f64,
    pub(super) kd: f64,
    pub(super) speed_cap: f64,
    pub(super) acceleration: f64,
    pub(super) deadband: f64,
    pub(super) saturation: f64,
    pub(super) null_gain: f64,
    pub(super) optimize_weight: f64,
    pub(super) margin: f64,
    pub(super) speed_fraction: f64,
    pub(super) mask: Vec3,
    /// The full pose task runs.
    pub(super) pose: bool,
    pub(super) ka_rot: f64,
    pub(super) angular_cap: f64,
    pub(super) angular_acceleration: f64,
    pub(super) torque_deadband: f64,
    pub(super) torque_saturation: f64,
    pub(super) rotation_mask: Vec3,
    /// The guiding mode's projections of the force and the torque (set at once).
    pub(super) guide_translation: Matrix3<f64>,
    pub(super) guide_rotation: Matrix3<f64>,
}

impl Blended {
    pub(super) fn target(p: &AdmittanceParams, dof: usize) -> Self {
        Self {
            ka: p.admittance_m_per_n_s,
            kp: p.kp_per_s,
            ki: p.ki_per_s2,
            kd: p.kd,
            speed_cap: p.speed_cap_m_per_s,
            acceleration: p.acceleration_limit_m_per_s2,
            deadband: p.deadband_n,
            saturation: p.saturation_n,
            null_gain: p.null_space_gain_per_s,
            optimize_weight: if p.optimize { 1.0 } else { 0.0 },
            margin: p.joint_limit_margin_rad,
            speed_fraction: p.joint_speed_fraction,
            mask: mask_of(&p.axis_mask),
            pose: p.pose_task(dof),
            ka_rot: p.admittance_rad_per_n_m_s,
            angular_cap: p.angular_speed_cap_rad_per_s,
            angular_acceleration: p.angular_acceleration_limit_rad_per_s2,
            torque_deadband: p.torque_deadband_n_m,
            torque_saturation: p.torque_saturation_n_m,
            rotation_mask: mask_of(&p.rotation_mask),
            guide_translation: p.translation_guide(),
            guide_rotation: p.rotation_guide(),
        }
    }

    /// Moves toward `t` by the fraction `k`. What tightens a limit takes effect at once (a
    /// lower cap, saturation or joint speed, a larger deadband or margin, a masked axis);
    /// only loosening is blended in.
    pub(super) fn blend_toward(&mut self, t: &Self, k: f64) {
        let mix = |a: &mut f64, b: f64| *a += (b - *a) * k;
        let lower_at_once = |a: &mut f64, b: f64| {
            if b < *a { *a = b } else { *a += (b - *a) * k }
        };
        let raise_at_once = |a: &mut f64, b: f64| {
            if b > *a { *a = b } else { *a += (b - *a) * k }
        };
        mix(&mut self.ka, t.ka);
        mix(&mut self.kp, t.kp);
        mix(&mut self.ki, t.ki);
        mix(&mut self.kd, t.kd);
        mix(&mut self.null_gain, t.null_gain);
        mix(&mut self.optimize_weight, t.optimize_weight);
        lower_at_once(&mut self.speed_cap, t.speed_cap);
        lower_at_once(&mut self.acceleration, t.acceleration);
        lower_at_once(&mut self.saturation, t.saturation);
        lower_at_once(&mut self.speed_fraction, t.speed_fraction);
        raise_at_once(&mut self.deadband, t.deadband);
        raise_at_once(&mut self.margin, t.margin);
        for i in 0..3 {
            lower_at_once(&mut self.mask[i], t.mask[i]);
            lower_at_once(&mut self.rotation_mask[i], t.rotation_mask[i]);
        }
        mix(&mut self.ka_rot, t.ka_rot);
        lower_at_once(&mut self.angular_cap, t.angular_cap);
        lower_at_once(&mut self.angular_acceleration, t.angular_acceleration);
        lower_at_once(&mut self.torque_saturation, t.torque_saturation);
        raise_at_once(&mut self.torque_deadband, t.torque_deadband);
        self.pose = t.pose;
        self.guide_translation = t.guide_translation;
        self.guide_rotation = t.guide_rotation;
    }
}

fn mask_of(mask: &[bool; 3]) -> Vec3 {
    Vec3::new(
        f64::from(u8::from(mask[0])),
        f64::from(u8::from(mask[1])),
        f64::from(u8::from(mask[2])),
    )
}
