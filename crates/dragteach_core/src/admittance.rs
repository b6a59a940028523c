//! Admittance parameters and the force conditioning in front of the admittance law
//! (eq. 30-35).
//!
//! With M = 0 and K = 0 (the paper's hand-guiding case) the admittance is a pure damper:
//! the reference velocity is `V = Ka·F` and the reference position integrates it,
//! `ΔP = Ka·F·T` each period (eq. 32, 35). A PD loop then tracks that reference with the
//! arm's measured position.
//!
//! # Units
//! `Ka` is in m/(N·s): the steady end-effector speed per newton past the deadband. The
//! default 0.0125 with the default 2 N soft deadband gives (10 − 2) × 0.0125 = 0.1 m/s under
//! a 10 N push. The paper states `Ka = 0.8`, `Kp = 1`, `Ki = 0`, `Kd = 1.5`
//! without units; its [`Preset::Paper`] reads them as `Ka = 0.8 cm/(N·s)` (0.008 m/(N·s),
//! the only reading under which a hand's push gives a hand-guiding speed, 0.08 m/s at 10 N),
//! `Kp = 1 s⁻¹` on the position error, `Ki = 0 s⁻²` and `Kd = 1.5` (dimensionless, on the rate
//! of the position error). Under those units the loop with a first-order servo has the
//! characteristic polynomial `τs² + (1 + Kd)s + Kp`, stable for all positive gains; the
//! per-tick reading (Kp = 1 and Kd = 1.5 per millisecond) would be unstable.

use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};

use crate::Vec3;
use crate::error::ParamError;
use crate::ik::IkMethod;

/// The controller's parameters. Every change is checked as a whole, then the continuous
/// ones are blended in over [`AdmittanceParams::blend_time_s`] so nothing jumps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AdmittanceParams {
    /// Control period T, seconds (the paper: 1 ms).
    pub period_s: f64,
    /// Ka: reference speed per newton, m/(N·s).
    pub admittance_m_per_n_s: f64,
    /// Kp on the Cartesian position error, 1/s.
    pub kp_per_s: f64,
    /// Ki on the integrated position error, 1/s².
    pub ki_per_s2: f64,
    /// Kd on the rate of the position error, dimensionless.
    pub kd: f64,
    /// Cap on the Cartesian speed of the end effector (ISO 10218-1 hand guiding: 0.25 m/s).
    pub speed_cap_m_per_s: f64,
    /// Cap on the reference acceleration, m/s² (smooth starts and stops).
    pub acceleration_limit_m_per_s2: f64,
    /// Soft deadband on the force magnitude: forces below it are ignored, above it the
    /// deadband is subtracted (no step at the edge).
    pub deadband_n: f64,
    /// Forces are saturated to this magnitude.
    pub saturation_n: f64,
    /// Time constant of the exponential low-pass filter on the force, seconds (0: off).
    pub filter_time_constant_s: f64,
    /// Which Cartesian axes (x, y, z) the force may move.
    pub axis_mask: [bool; 3],
    /// The IK step used each tick.
    pub ik_method: IkMethod,
    /// Configuration optimization: the null-space term that lowers W(q).
    pub optimize: bool,
    /// Rate at which the null-space term drives the W-stationarity constraint to zero, 1/s.
    pub null_space_gain_per_s: f64,
    /// Force samples older than this fault the controller and bring the arm to rest.
    pub stale_force_timeout_s: f64,
    /// Fraction of each joint's velocity limit the controller may use.
    pub joint_speed_fraction: f64,
    /// The commanded joints stay this far inside the limits, radians.
    pub joint_limit_margin_rad: f64,
    /// The reference may lead the measured position by at most this much (anti-windup), m.
    pub max_reference_lead_m: f64,
    /// The commanded joints may lead the measured ones by at most this much, rad.
    pub max_following_error_rad: f64,
    /// Gain that pulls the reference toward a tracking target (replay), 1/s.
    pub tracking_gain_per_s: f64,
    /// Time over which parameter changes are blended in, seconds. Changes that tighten
    /// (a lower speed cap or saturation, a larger deadband or margin, an axis masked) take
    /// effect at once.
    pub blend_time_s: f64,
    /// A replay or joint move stops, and the arm holds, when the measured force exceeds this
    /// (a hand or an obstacle in the way), N.
    pub replay_stop_force_n: f64,
    /// What the hand guides: the tool point's position, or the tool frame's full pose (a
    /// robot of six joints or more; the torque turns the tool).
    pub task: TaskSpace,
    /// Which motions the hand may make (translation, rotation, both, or a plane).
    pub guiding: GuidingMode,
    /// The plane of [`GuidingMode::Plane`], by its normal in the base frame (any length but
    /// zero): the tool slides in the plane and turns about the normal only.
    pub plane_normal: [f64; 3],
    /// Which rotation axes (about the base frame's x, y, z) the torque may turn, in the full
    /// pose task; the counterpart of `axis_mask`.
    pub rotation_mask: [bool; 3],
    /// Rotational admittance: the tool's reference angular speed per newton-metre past the
    /// torque deadband, rad/(N·m·s).
    pub admittance_rad_per_n_m_s: f64,
    /// Cap on the tool frame's angular speed, rad/s. The envelope holds every command to
    /// it, whatever the task.
    pub angular_speed_cap_rad_per_s: f64,
    /// Cap on the reference angular acceleration, rad/s².
    pub angular_acceleration_limit_rad_per_s2: f64,
    /// Soft deadband on the torque's magnitude, N·m.
    pub torque_deadband_n_m: f64,
    /// Torques are saturated to this magnitude, N·m.
    pub torque_saturation_n_m: f64,
}

/// What the hand guides.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TaskSpace {
    /// The tool point's position (3 equations); the orientation is left to the null space
    /// (the paper's arm, and any arm with a 3-axis sensor).
    #[default]
    Position,
    /// The tool frame's position and orientation (6 equations): the force moves it, the
    /// torque turns it, and with no torque the orientation is held. Needs six joints or
    /// more; on fewer the position task runs.
    Pose,
}

/// Which motions the hand may make, as Franka Desk's and UR's freedrive modes offer them.
/// The per-axis masks (`axis_mask`, `rotation_mask`) apply on top.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GuidingMode {
    /// Translation and rotation.
    #[default]
    Free,
    /// Translation only: in the full pose task the orientation is held.
    Translation,
    /// Rotation only: the tool point is held and the tool turns about it.
    Rotation,
    /// The tool slides in the plane through it normal to `plane_normal` and turns about the
    /// normal only.
    Plane,
}

impl AdmittanceParams {
    /// True when the full pose task runs on a robot with `dof` joints.
    pub fn pose_task(&self, dof: usize) -> bool {
        self.task == TaskSpace::Pose && dof >= 6
    }

    /// The translation the guiding mode lets the force make, as a projection (base frame;
    /// the axis mask applies on top).
    pub fn translation_guide(&self) -> Matrix3<f64> {
        match self.guiding {
            GuidingMode::Free | GuidingMode::Translation => Matrix3::identity(),
            GuidingMode::Rotation => Matrix3::zeros(),
            GuidingMode::Plane => {
                let n = self.unit_plane_normal();
                Matrix3::identity() - n * n.transpose()
            }
        }
    }

    /// The rotation the guiding mode lets the torque make, as a projection (base frame; the
    /// rotation mask applies on top).
    pub fn rotation_guide(&self) -> Matrix3<f64> {
        match self.guiding {
            GuidingMode::Free | GuidingMode::Rotation => Matrix3::identity(),
            GuidingMode::Translation => Matrix3::zeros(),
            GuidingMode::Plane => {
                let n = self.unit_plane_normal();
                n * n.transpose()
            }
        }
    }

    /// The plane's unit normal (z where the normal given is unusable: validation refuses
    /// it).
    fn unit_plane_normal(&self) -> Vec3 {
        let n = Vec3::from(self.plane_normal);
        let len = n.norm();
        if len.is_finite() && len > MIN_PLANE_NORMAL {
            n / len
        } else {
            Vec3::z()
        }
    }
}

/// The shortest plane normal accepted.
const MIN_PLANE_NORMAL: f64 = 1e-6;

impl Default for AdmittanceParams {
    fn default() -> Self {
        Self {
            period_s: 0.001,
            admittance_m_per_n_s: 0.0125,
            kp_per_s: 20.0,
            ki_per_s2: 0.0,
            kd: 0.2,
            speed_cap_m_per_s: 0.25,
            acceleration_limit_m_per_s2: 2.5,
            deadband_n: 2.0,
            saturation_n: 60.0,
            filter_time_constant_s: 0.02,
            axis_mask: [true; 3],
            ik_method: IkMethod::Augmented,
            optimize: true,
            null_space_gain_per_s: 3.0,
            stale_force_timeout_s: 0.15,
            joint_speed_fraction: 1.0,
            joint_limit_margin_rad: 0.01,
            max_reference_lead_m: 0.02,
            max_following_error_rad: 0.2,
            tracking_gain_per_s: 8.0,
            blend_time_s: 0.1,
            replay_stop_force_n: 20.0,
            task: TaskSpace::Position,
            guiding: GuidingMode::Free,
            plane_normal: [0.0, 0.0, 1.0],
            rotation_mask: [true; 3],
            admittance_rad_per_n_m_s: 0.25,
            angular_speed_cap_rad_per_s: 1.0,
            angular_acceleration_limit_rad_per_s2: 5.0,
            torque_deadband_n_m: 0.3,
            torque_saturation_n_m: 10.0,
        }
    }
}

/// Named parameter sets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Preset {
    /// Tuned for hand guiding: 0.1 m/s under 10 N.
    Default,
    /// The paper's values (Ka = 0.8, Kp = 1, Ki = 0, Kd = 1.5), units as documented above.
    Paper,
}

impl Preset {
    /// The parameters of the preset.
    pub fn params(self) -> AdmittanceParams {
        match self {
            Preset::Default => AdmittanceParams::default(),
            Preset::Paper => AdmittanceParams {
                admittance_m_per_n_s: 0.8 * 0.01,
                kp_per_s: 1.0,
                ki_per_s2: 0.0,
                kd: 1.5,
                ..AdmittanceParams::default()
            },
        }
    }

    /// Parses `default` or `paper`.
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "default" => Some(Preset::Default),
            "paper" => Some(Preset::Paper),
            _ => None,
        }
    }
}

/// The range of every continuous parameter, `(name, min, max)`: what
/// [`AdmittanceParams::validate`] accepts, and what the page's controls offer (before the
/// safety ceilings narrow it).
pub const PARAM_RANGES: [(&str, f64, f64); 24] = [
    ("period_s", 1e-4, 0.1),
    ("admittance_m_per_n_s", 0.0, 1.0),
    ("kp_per_s", 0.0, 500.0),
    ("ki_per_s2", 0.0, 1000.0),
    ("kd", 0.0, 10.0),
    ("speed_cap_m_per_s", 0.0, 1.0),
    ("acceleration_limit_m_per_s2", 0.01, 100.0),
    ("deadband_n", 0.0, 100.0),
    ("saturation_n", 0.1, 1000.0),
    ("filter_time_constant_s", 0.0, 2.0),
    ("null_space_gain_per_s", 0.0, 100.0),
    ("stale_force_timeout_s", 0.001, 10.0),
    ("joint_speed_fraction", 0.0, 1.0),
    ("joint_limit_margin_rad", 0.0, 0.5),
    ("max_reference_lead_m", 0.0, 1.0),
    ("max_following_error_rad", 0.001, 3.2),
    ("tracking_gain_per_s", 0.0, 100.0),
    ("blend_time_s", 0.0, 10.0),
    ("replay_stop_force_n", 1.0, 1000.0),
    ("admittance_rad_per_n_m_s", 0.0, 10.0),
    ("angular_speed_cap_rad_per_s", 0.0, 6.3),
    ("angular_acceleration_limit_rad_per_s2", 0.01, 1000.0),
    ("torque_deadband_n_m", 0.0, 50.0),
    ("torque_saturation_n_m", 0.01, 500.0),
];

/// The range `[min, max]` of a continuous parameter, by name.
pub fn range_of(name: &str) -> Option<(f64, f64)> {
    PARAM_RANGES
        .iter()
        .find(|(n, _, _)| *n == name)
        .map(|&(_, min, max)| (min, max))
}

impl AdmittanceParams {
    /// The continuous parameters by name, in the order of [`PARAM_RANGES`].
    pub fn values(&self) -> [(&'static str, f64); 24] {
        [
            ("period_s", self.period_s),
            ("admittance_m_per_n_s", self.admittance_m_per_n_s),
            ("kp_per_s", self.kp_per_s),
            ("ki_per_s2", self.ki_per_s2),
            ("kd", self.kd),
            ("speed_cap_m_per_s", self.speed_cap_m_per_s),
            (
                "acceleration_limit_m_per_s2",
                self.acceleration_limit_m_per_s2,
            ),
            ("deadband_n", self.deadband_n),
            ("saturation_n", self.saturation_n),
            ("filter_time_constant_s", self.filter_time_constant_s),
            ("null_space_gain_per_s", self.null_space_gain_per_s),
            ("stale_force_timeout_s", self.stale_force_timeout_s),
            ("joint_speed_fraction", self.joint_speed_fraction),
            ("joint_limit_margin_rad", self.joint_limit_margin_rad),
            ("max_reference_lead_m", self.max_reference_lead_m),
            ("max_following_error_rad", self.max_following_error_rad),
            ("tracking_gain_per_s", self.tracking_gain_per_s),
            ("blend_time_s", self.blend_time_s),
            ("replay_stop_force_n", self.replay_stop_force_n),
            ("admittance_rad_per_n_m_s", self.admittance_rad_per_n_m_s),
            (
                "angular_speed_cap_rad_per_s",
                self.angular_speed_cap_rad_per_s,
            ),
            (
                "angular_acceleration_limit_rad_per_s2",
                self.angular_acceleration_limit_rad_per_s2,
            ),
            ("torque_deadband_n_m", self.torque_deadband_n_m),
            ("torque_saturation_n_m", self.torque_saturation_n_m),
        ]
    }

    /// Checks every field; nothing is applied unless all pass.
    pub fn validate(&self) -> Result<(), ParamError> {
        for ((name, value), (_, min, max)) in self.values().into_iter().zip(PARAM_RANGES) {
            if !value.is_finite() {
                return Err(ParamError::NonFinite { name });
            }
            if value < min || value > max {
                return Err(ParamError::OutOfRange {
                    name,
                    value,
                    min,
                    max,
                });
            }
        }
        let n = self.plane_normal;
        if !n.iter().all(|v| v.is_finite()) {
            return Err(ParamError::NonFinite {
                name: "plane_normal",
            });
        }
        let len = Vec3::from(n).norm();
        if len <= MIN_PLANE_NORMAL {
            return Err(ParamError::OutOfRange {
                name: "plane_normal",
                value: len,
                min: MIN_PLANE_NORMAL,
                max: f64::INFINITY,
            });
        }
        Ok(())
    }
}

/// The force path in front of the admittance: saturation, low-pass filter, soft deadband,
/// axis mask. Holds the filter state.
#[derive(Debug, Clone, Copy, Default)]
pub struct ForceConditioner {
    filtered: Vec3,
}

impl ForceConditioner {
    /// Filters one sample taken `dt_s` after the previous one and returns the force the
    /// admittance acts on. `mask` weights each axis in [0, 1].
    pub fn apply(
        &mut self,
        raw: &Vec3,
        dt_s: f64,
        saturation_n: f64,
        filter_time_constant_s: f64,
        deadband_n: f64,
        mask: &Vec3,
    ) -> Vec3 {
        let mut f = *raw;
        let magnitude = f.norm();
        if magnitude > saturation_n {
            f *= saturation_n / magnitude;
        }
        let alpha = if filter_time_constant_s > 0.0 {
            dt_s / (filter_time_constant_s + dt_s)
        } else {
            1.0
        };
        self.filtered += (f - self.filtered) * alpha;
        let masked = self.filtered.component_mul(mask);
        soft_deadband(&masked, deadband_n)
    }

    /// The filter's state (before deadband and mask).
    pub fn filtered(&self) -> Vec3 {
        self.filtered
    }

    /// Forgets the filter state.
    pub fn reset(&mut self) {
        self.filtered = Vec3::zeros();
    }
}

/// `F · max(0, |F| − d) / |F|`: zero inside the deadband, continuous at its edge.
pub fn soft_deadband(f: &Vec3, deadband_n: f64) -> Vec3 {
    let m = f.norm();
    if m <= deadband_n || m == 0.0 {
        Vec3::zeros()
    } else {
        f * ((m - deadband_n) / m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deadband_is_soft() {
        let f = Vec3::new(3.0, 0.0, 4.0);
        assert_eq!(soft_deadband(&f, 6.0), Vec3::zeros());
        let out = soft_deadband(&f, 2.0);
        assert!((out.norm() - 3.0).abs() < 1e-12);
        assert!((out.normalize() - f.normalize()).norm() < 1e-12);
    }

    #[test]
    fn presets_validate_and_paper_has_its_numbers() {
        Preset::Default.params().validate().expect("default valid");
        let p = Preset::Paper.params();
        p.validate().expect("paper valid");
        assert_eq!((p.kp_per_s, p.ki_per_s2, p.kd), (1.0, 0.0, 1.5));
        assert!((p.admittance_m_per_n_s - 0.008).abs() < 1e-15);
    }

    #[test]
    fn validation_rejects_nan_and_out_of_range() {
        let p = AdmittanceParams {
            kd: f64::NAN,
            ..Default::default()
        };
        assert_eq!(p.validate(), Err(ParamError::NonFinite { name: "kd" }));
        let p = AdmittanceParams {
            speed_cap_m_per_s: 5.0,
            ..Default::default()
        };
        assert!(matches!(
            p.validate(),
            Err(ParamError::OutOfRange {
                name: "speed_cap_m_per_s",
                ..
            })
        ));
    }
}
