//! The controller's parameters as they cross the wire (`hello.params`, `params`,
//! `set_params`), converted to and from the core's [`AdmittanceParams`] at the edge.
//!
//! The field names and shapes are protocol v1: they stay as they are whatever the core calls
//! its fields; a change here raises [`crate::PROTOCOL_VERSION`].

use dragteach_core::AdmittanceParams;
use serde::{Deserialize, Serialize};

/// The IK step the controller takes each tick, by its v1 name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "ts", derive(tsify::Tsify))]
#[serde(rename_all = "snake_case")]
pub enum IkMethod {
    /// Augmented-Jacobian Newton with joint-limit avoidance (the paper's).
    Augmented,
    /// Gradient projection of ∇W onto the null space.
    Projection,
    /// Damped least squares, no secondary objective.
    Dls,
    /// The paper's geometric IK with ε sampled.
    Sampling,
}

impl IkMethod {
    /// Every method, in the order the page lists them.
    pub const ALL: [IkMethod; 4] = [
        IkMethod::Augmented,
        IkMethod::Projection,
        IkMethod::Dls,
        IkMethod::Sampling,
    ];

    /// The method's v1 name.
    pub fn name(self) -> &'static str {
        match self {
            IkMethod::Augmented => "augmented",
            IkMethod::Projection => "projection",
            IkMethod::Dls => "dls",
            IkMethod::Sampling => "sampling",
        }
    }
}

impl From<dragteach_core::IkMethod> for IkMethod {
    fn from(method: dragteach_core::IkMethod) -> Self {
        match method {
            dragteach_core::IkMethod::Augmented => IkMethod::Augmented,
            dragteach_core::IkMethod::Projection => IkMethod::Projection,
            dragteach_core::IkMethod::Dls => IkMethod::Dls,
            dragteach_core::IkMethod::Sampling => IkMethod::Sampling,
        }
    }
}

impl From<IkMethod> for dragteach_core::IkMethod {
    fn from(method: IkMethod) -> Self {
        match method {
            IkMethod::Augmented => dragteach_core::IkMethod::Augmented,
            IkMethod::Projection => dragteach_core::IkMethod::Projection,
            IkMethod::Dls => dragteach_core::IkMethod::Dls,
            IkMethod::Sampling => dragteach_core::IkMethod::Sampling,
        }
    }
}

/// What the hand guides, by its v1 name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "ts", derive(tsify::Tsify))]
#[serde(rename_all = "snake_case")]
pub enum TaskSpace {
    /// The tool point's position.
    #[default]
    Position,
    /// The tool frame's full pose (six joints or more).
    Pose,
}

/// Which motions the hand may make, by their v1 names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "ts", derive(tsify::Tsify))]
#[serde(rename_all = "snake_case")]
pub enum GuidingMode {
    /// Translation and rotation.
    #[default]
    Free,
    /// Translation only.
    Translation,
    /// Rotation only.
    Rotation,
    /// Sliding in a plane and turning about its normal.
    Plane,
}

impl GuidingMode {
    /// Every mode, in the order the page lists them.
    pub const ALL: [GuidingMode; 4] = [
        GuidingMode::Free,
        GuidingMode::Translation,
        GuidingMode::Rotation,
        GuidingMode::Plane,
    ];
}

macro_rules! same_enum {
    ($wire:ident, $core:path, [$($v:ident),*]) => {
        impl From<$core> for $wire {
            fn from(v: $core) -> Self {
                match v { $(<$core>::$v => $wire::$v,)* }
            }
        }
        impl From<$wire> for $core {
            fn from(v: $wire) -> Self {
                match v { $($wire::$v => <$core>::$v,)* }
            }
        }
    };
}
same_enum!(TaskSpace, dragteach_core::TaskSpace, [Position, Pose]);
same_enum!(
    GuidingMode,
    dragteach_core::GuidingMode,
    [Free, Translation, Rotation, Plane]
);

/// The full parameter set. Fields left out of a message take the controller's defaults;
/// unknown fields are refused. The meaning and unit of each field is that of the core's
/// field it converts to ([`AdmittanceParams`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "ts", derive(tsify::Tsify))]
#[serde(default, deny_unknown_fields)]
#[allow(missing_docs)] // Each field is the core's of the same name; see AdmittanceParams.
pub struct Params {
    pub period_s: f64,
    pub admittance_m_per_n_s: f64,
    pub kp_per_s: f64,
    pub ki_per_s2: f64,
    pub kd: f64,
    pub speed_cap_m_per_s: f64,
    pub acceleration_limit_m_per_s2: f64,
    pub deadband_n: f64,
    pub saturation_n: f64,
    pub filter_time_constant_s: f64,
    pub axis_mask: [bool; 3],
    pub ik_method: IkMethod,
    pub optimize: bool,
    pub null_space_gain_per_s: f64,
    pub stale_force_timeout_s: f64,
    pub joint_speed_fraction: f64,
    pub joint_limit_margin_rad: f64,
    pub max_reference_lead_m: f64,
    pub max_following_error_rad: f64,
    pub tracking_gain_per_s: f64,
    pub blend_time_s: f64,
    pub replay_stop_force_n: f64,
    pub task: TaskSpace,
    pub guiding: GuidingMode,
    pub plane_normal: [f64; 3],
    pub rotation_mask: [bool; 3],
    pub admittance_rad_per_n_m_s: f64,
    pub angular_speed_cap_rad_per_s: f64,
    pub angular_acceleration_limit_rad_per_s2: f64,
    pub torque_deadband_n_m: f64,
    pub torque_saturation_n_m: f64,
}

impl Default for Params {
    /// The controller's defaults.
    fn default() -> Self {
        AdmittanceParams::default().into()
    }
}

crate::convert_both_ways!(Params, AdmittanceParams, {
    period_s, admittance_m_per_n_s, kp_per_s, ki_per_s2, kd, speed_cap_m_per_s,
    acceleration_limit_m_per_s2, deadband_n, saturation_n, filter_time_constant_s, axis_mask,
    optimize, null_space_gain_per_s, stale_force_timeout_s, joint_speed_fraction,
    joint_limit_margin_rad, max_reference_lead_m, max_following_error_rad, tracking_gain_per_s,
    blend_time_s, replay_stop_force_n, plane_normal, rotation_mask, admittance_rad_per_n_m_s,
    angular_speed_cap_rad_per_s, angular_acceleration_limit_rad_per_s2, torque_deadband_n_m,
    torque_saturation_n_m,
}; { ik_method, task, guiding });

impl From<&AdmittanceParams> for Params {
    fn from(p: &AdmittanceParams) -> Self {
        p.clone().into()
    }
}

impl From<&Params> for AdmittanceParams {
    fn from(p: &Params) -> Self {
        p.clone().into()
    }
}
