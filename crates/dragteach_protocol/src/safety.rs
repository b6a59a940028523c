//! The safety configuration as it crosses the wire (`hello.safety`): ceilings, floors and
//! zones. Converted from the core's [`SafetyConfig`] at the edge, and back to one (checked)
//! with `SafetyConfig::try_from`.

use dragteach_core::SafetyConfig;
use dragteach_core::safety::{SafetyError, ZoneSpec};
use serde::{Deserialize, Serialize};

/// The highest value a client may set for each of these parameters. Left-out fields take
/// the core's default ceilings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "ts", derive(tsify::Tsify))]
#[serde(default, deny_unknown_fields)]
#[allow(missing_docs)] // Each field bounds the parameter of the same name (see `Params`).
pub struct Ceilings {
    pub speed_cap_m_per_s: f64,
    pub saturation_n: f64,
    pub stale_force_timeout_s: f64,
    pub acceleration_limit_m_per_s2: f64,
    pub joint_speed_fraction: f64,
    pub max_following_error_rad: f64,
    pub admittance_m_per_n_s: f64,
    pub replay_stop_force_n: f64,
    pub angular_speed_cap_rad_per_s: f64,
    pub angular_acceleration_limit_rad_per_s2: f64,
    pub admittance_rad_per_n_m_s: f64,
    pub torque_saturation_n_m: f64,
}

/// The lowest value a client may set for each of these parameters. Left-out fields take
/// the core's default floors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "ts", derive(tsify::Tsify))]
#[serde(default, deny_unknown_fields)]
#[allow(missing_docs)] // Each field bounds the parameter of the same name (see `Params`).
pub struct Floors {
    pub deadband_n: f64,
    pub joint_limit_margin_rad: f64,
    pub torque_deadband_n_m: f64,
}

/// What a zone keeps the tool point and the joint origins to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "ts", derive(tsify::Tsify))]
#[serde(rename_all = "snake_case")]
pub enum ZoneKind {
    /// Inside the box `min_m`..`max_m`.
    KeepIn,
    /// Outside the box `min_m`..`max_m`.
    KeepOut,
    /// At or above the height `z_m`.
    Floor,
}

/// A keep-in or keep-out box, or a floor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "ts", derive(tsify::Tsify))]
#[serde(deny_unknown_fields)]
pub struct Zone {
    /// A name for messages and drawings.
    #[serde(default)]
    pub name: String,
    /// What it does.
    pub kind: ZoneKind,
    /// A box's lowest corner, metres.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_m: Option<[f64; 3]>,
    /// A box's highest corner, metres.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_m: Option<[f64; 3]>,
    /// A floor's height, metres.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub z_m: Option<f64>,
}

/// What the operator fixed at start and no client can loosen.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "ts", derive(tsify::Tsify))]
#[serde(default, deny_unknown_fields)]
pub struct Safety {
    /// Highest values a client may set.
    pub ceilings: Ceilings,
    /// Lowest values a client may set.
    pub floors: Floors,
    /// Keep-in and keep-out zones and floors.
    pub zones: Vec<Zone>,
}

impl Default for Safety {
    /// The core's default configuration: the default parameters' bounds, no zones.
    fn default() -> Self {
        (&SafetyConfig::default()).into()
    }
}

impl Default for Ceilings {
    fn default() -> Self {
        Safety::default().ceilings
    }
}

impl Default for Floors {
    fn default() -> Self {
        Safety::default().floors
    }
}

impl From<dragteach_core::safety::ZoneKind> for ZoneKind {
    fn from(kind: dragteach_core::safety::ZoneKind) -> Self {
        match kind {
            dragteach_core::safety::ZoneKind::KeepIn => ZoneKind::KeepIn,
            dragteach_core::safety::ZoneKind::KeepOut => ZoneKind::KeepOut,
            dragteach_core::safety::ZoneKind::Floor => ZoneKind::Floor,
        }
    }
}

impl From<ZoneKind> for dragteach_core::safety::ZoneKind {
    fn from(kind: ZoneKind) -> Self {
        match kind {
            ZoneKind::KeepIn => dragteach_core::safety::ZoneKind::KeepIn,
            ZoneKind::KeepOut => dragteach_core::safety::ZoneKind::KeepOut,
            ZoneKind::Floor => dragteach_core::safety::ZoneKind::Floor,
        }
    }
}

crate::convert_both_ways!(Zone, ZoneSpec, { name, min_m, max_m, z_m }; { kind });

crate::convert_both_ways!(Ceilings, dragteach_core::safety::Ceilings, {
    speed_cap_m_per_s, saturation_n, stale_force_timeout_s, acceleration_limit_m_per_s2,
    joint_speed_fraction, max_following_error_rad, admittance_m_per_n_s, replay_stop_force_n,
    angular_speed_cap_rad_per_s, angular_acceleration_limit_rad_per_s2, admittance_rad_per_n_m_s,
    torque_saturation_n_m,
});

crate::convert_both_ways!(Floors, dragteach_core::safety::Floors, {
    deadband_n, joint_limit_margin_rad, torque_deadband_n_m,
});

impl From<&SafetyConfig> for Safety {
    fn from(s: &SafetyConfig) -> Self {
        Self {
            ceilings: s.ceilings.clone().into(),
            floors: s.floors.clone().into(),
            zones: s.zone_specs().iter().cloned().map(Zone::from).collect(),
        }
    }
}

impl TryFrom<Safety> for SafetyConfig {
    type Error = SafetyError;

    /// The core's configuration, checked as `SafetyConfig::from_json` checks a file.
    fn try_from(s: Safety) -> Result<Self, SafetyError> {
        let mut config = SafetyConfig::default();
        config.ceilings = s.ceilings.into();
        config.floors = s.floors.into();
        config.with_zones(s.zones.into_iter().map(ZoneSpec::from).collect())
    }
}
