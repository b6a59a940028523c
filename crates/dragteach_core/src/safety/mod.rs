//! The safety configuration and the envelope every command passes through.
//!
//! - [`SafetyConfig`]: what the operator fixes at start and no client can loosen: ceilings on
//!   the parameters that bound motion (speed cap, force saturation, timeouts, …), floors on
//!   those that keep distance (deadband, joint-limit margin), and keep-in / keep-out zones.
//!   Read from JSON (`dragteach serve --safety FILE`); the defaults are the default
//!   parameters, so a default controller sits exactly at its ceilings.
//! - [`envelope::Envelope`]: the last stage of [`crate::Controller::tick`]. Whatever produced
//!   the proposed command (guiding, replay, a joint move, the null-space motion, a clamp), the
//!   command that leaves is inside the joint limits minus the margin, within each joint's
//!   speed and acceleration limits, moves the tool point and every joint origin no faster than
//!   the speed cap, and keeps those points inside their zones.
//! - [`judge::StreamJudge`]: an independent judge of a command stream (FK of consecutive
//!   commands), for tests and `dragteach bench`.
//!
//! # Examples
//! ```
//! use dragteach_core::safety::SafetyConfig;
//! let config = SafetyConfig::from_json(r#"{
//!     "ceilings": {"speed_cap_m_per_s": 0.1},
//!     "zones": [{"name": "table", "kind": "floor", "z_m": 0.02}]
//! }"#)?;
//! assert_eq!(config.ceilings.speed_cap_m_per_s, 0.1);
//! assert_eq!(config.zones().len(), 1);
//! # Ok::<(), dragteach_core::safety::SafetyError>(())
//! ```

use serde::{Deserialize, Serialize};

use crate::Vec3;
use crate::admittance::AdmittanceParams;
use crate::error::ParamError;

pub mod envelope;
pub mod judge;
mod zones;

pub use envelope::{Bound, Envelope, EnvelopeLimits};
pub use judge::{JudgeLimits, JudgeReport, StreamJudge};
pub use zones::{
    Allowance, MAX_ZONES, STARTED_INSIDE_TOLERANCE_M, Zone, ZoneKind, ZoneSet, ZoneSpec,
};

/// Ceilings: a client may set these parameters at most this high. The defaults are the
/// default parameters ([`AdmittanceParams::default`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Ceilings {
    /// Cap on the speed of the tool point and of every joint origin, m/s (ISO 10218-1 hand
    /// guiding: 0.25 m/s).
    pub speed_cap_m_per_s: f64,
    /// Force saturation, N.
    pub saturation_n: f64,
    /// Age at which a force sample is stale and the arm comes to rest, s.
    pub stale_force_timeout_s: f64,
    /// Cartesian acceleration limit of the tool's commanded velocity, m/s².
    pub acceleration_limit_m_per_s2: f64,
    /// Fraction of each joint's velocity limit.
    pub joint_speed_fraction: f64,
    /// How far the command may lead the measured joints, rad.
    pub max_following_error_rad: f64,
    /// Admittance Ka, m/(N·s).
    pub admittance_m_per_n_s: f64,
    /// A replay or joint move stops when the measured force exceeds this, N.
    pub replay_stop_force_n: f64,
    /// Cap on the tool frame's angular speed, rad/s.
    pub angular_speed_cap_rad_per_s: f64,
    /// Angular acceleration limit of the tool's commanded rotation, rad/s².
    pub angular_acceleration_limit_rad_per_s2: f64,
    /// Rotational admittance, rad/(N·m·s).
    pub admittance_rad_per_n_m_s: f64,
    /// Torque saturation, N·m.
    pub torque_saturation_n_m: f64,
}

impl Default for Ceilings {
    fn default() -> Self {
        let p = AdmittanceParams::default();
        Self {
            speed_cap_m_per_s: p.speed_cap_m_per_s,
            saturation_n: p.saturation_n,
            stale_force_timeout_s: p.stale_force_timeout_s,
            acceleration_limit_m_per_s2: p.acceleration_limit_m_per_s2,
            joint_speed_fraction: p.joint_speed_fraction,
            max_following_error_rad: p.max_following_error_rad,
            admittance_m_per_n_s: 0.05,
            replay_stop_force_n: p.replay_stop_force_n,
            angular_speed_cap_rad_per_s: p.angular_speed_cap_rad_per_s,
            angular_acceleration_limit_rad_per_s2: p.angular_acceleration_limit_rad_per_s2,
            admittance_rad_per_n_m_s: 1.0,
            torque_saturation_n_m: p.torque_saturation_n_m,
        }
    }
}

/// Floors: a client may set these parameters no lower. The defaults are the default
/// parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Floors {
    /// Soft force deadband, N: below it nothing moves (sensor noise, a hand resting).
    pub deadband_n: f64,
    /// Distance the command keeps from each joint limit, rad.
    pub joint_limit_margin_rad: f64,
    /// Soft torque deadband, N·m.
    pub torque_deadband_n_m: f64,
}

impl Default for Floors {
    fn default() -> Self {
        let p = AdmittanceParams::default();
        Self {
            deadband_n: p.deadband_n,
            joint_limit_margin_rad: p.joint_limit_margin_rad,
            torque_deadband_n_m: p.torque_deadband_n_m,
        }
    }
}

/// What the operator fixes at start: ceilings, floors and zones. No client can loosen it.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SafetyConfig {
    /// Highest values a client may set.
    pub ceilings: Ceilings,
    /// Lowest values a client may set.
    pub floors: Floors,
    /// Keep-in and keep-out zones for the tool point and the joint origins.
    #[serde(rename = "zones")]
    zone_specs: Vec<ZoneSpec>,
    #[serde(skip)]
    zones: ZoneSet,
}

/// A safety configuration that cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SafetyError {
    /// Not JSON of the expected shape (a typo in a field name is refused here).
    #[error("safety configuration is not valid: {message}")]
    Parse {
        /// What the parser said.
        message: String,
    },
    /// A ceiling or floor outside what a parameter may be at all.
    #[error("safety configuration: {field} = {value} is outside [{min}, {max}]")]
    OutOfRange {
        /// `ceilings.…` or `floors.…`.
        field: String,
        /// The value given.
        value: f64,
        /// Lowest allowed.
        min: f64,
        /// Highest allowed.
        max: f64,
    },
    /// A zone that cannot be used.
    #[error("safety configuration: zone {index} ({name}): {reason}")]
    Zone {
        /// Its place in `zones`.
        index: usize,
        /// Its name.
        name: String,
        /// What is wrong.
        reason: String,
    },
}

/// One bound of the parameters: the field, whether it is a ceiling, its value.
struct ParamBound {
    name: &'static str,
    ceiling: bool,
    limit: f64,
    value: fn(&AdmittanceParams) -> f64,
}

impl SafetyConfig {
    /// Parses and validates a JSON safety configuration.
    pub fn from_json(text: &str) -> Result<Self, SafetyError> {
        let config: SafetyConfig = serde_json::from_str(text).map_err(|e| SafetyError::Parse {
            message: e.to_string(),
        })?;
        config.validated()
    }

    /// Checks every ceiling, floor and zone, and builds the zone set.
    pub fn validated(mut self) -> Result<Self, SafetyError> {
        // Each bound must itself be a value the parameter may take.
        for b in self.bounds() {
            let (min, max) = crate::admittance::range_of(b.name).unwrap_or((0.0, f64::MAX));
            if !(b.limit.is_finite() && (min..=max).contains(&b.limit)) {
                let group = if b.ceiling { "ceilings" } else { "floors" };
                return Err(SafetyError::OutOfRange {
                    field: format!("{group}.{}", b.name),
                    value: b.limit,
                    min,
                    max,
                });
            }
        }
        self.zones = ZoneSet::from_specs(&self.zone_specs)?;
        Ok(self)
    }

    /// A configuration with these zones added (validated).
    pub fn with_zones(mut self, zones: Vec<ZoneSpec>) -> Result<Self, SafetyError> {
        self.zone_specs = zones;
        self.validated()
    }

    /// A configuration that bounds nothing a parameter's own range does not (tests, and
    /// tools that want today's ranges).
    pub fn permissive() -> Self {
        Self {
            ceilings: Ceilings {
                speed_cap_m_per_s: 1.0,
                saturation_n: 1000.0,
                stale_force_timeout_s: 10.0,
                acceleration_limit_m_per_s2: 100.0,
                joint_speed_fraction: 1.0,
                max_following_error_rad: 3.2,
                admittance_m_per_n_s: 1.0,
                replay_stop_force_n: 1000.0,
                angular_speed_cap_rad_per_s: 6.3,
                angular_acceleration_limit_rad_per_s2: 1000.0,
                admittance_rad_per_n_m_s: 10.0,
                torque_saturation_n_m: 500.0,
            },
            floors: Floors {
                deadband_n: 0.0,
                joint_limit_margin_rad: 0.0,
                torque_deadband_n_m: 0.0,
            },
            zone_specs: Vec::new(),
            zones: ZoneSet::default(),
        }
    }

    /// The zones as given.
    pub fn zone_specs(&self) -> &[ZoneSpec] {
        &self.zone_specs
    }

    /// The zones, ready for the envelope.
    pub fn zones(&self) -> &ZoneSet {
        &self.zones
    }

    fn bounds(&self) -> [ParamBound; 15] {
        let c = &self.ceilings;
        let f = &self.floors;
        [
            ParamBound {
                name: "speed_cap_m_per_s",
                ceiling: true,
                limit: c.speed_cap_m_per_s,
                value: |p| p.speed_cap_m_per_s,
            },
            ParamBound {
                name: "saturation_n",
                ceiling: true,
                limit: c.saturation_n,
                value: |p| p.saturation_n,
            },
            ParamBound {
                name: "stale_force_timeout_s",
                ceiling: true,
                limit: c.stale_force_timeout_s,
                value: |p| p.stale_force_timeout_s,
            },
            ParamBound {
                name: "acceleration_limit_m_per_s2",
                ceiling: true,
                limit: c.acceleration_limit_m_per_s2,
                value: |p| p.acceleration_limit_m_per_s2,
            },
            ParamBound {
                name: "joint_speed_fraction",
                ceiling: true,
                limit: c.joint_speed_fraction,
                value: |p| p.joint_speed_fraction,
            },
            ParamBound {
                name: "max_following_error_rad",
                ceiling: true,
                limit: c.max_following_error_rad,
                value: |p| p.max_following_error_rad,
            },
            ParamBound {
                name: "admittance_m_per_n_s",
                ceiling: true,
                limit: c.admittance_m_per_n_s,
                value: |p| p.admittance_m_per_n_s,
            },
            ParamBound {
                name: "replay_stop_force_n",
                ceiling: true,
                limit: c.replay_stop_force_n,
                value: |p| p.replay_stop_force_n,
            },
            ParamBound {
                name: "angular_speed_cap_rad_per_s",
                ceiling: true,
                limit: c.angular_speed_cap_rad_per_s,
                value: |p| p.angular_speed_cap_rad_per_s,
            },
            ParamBound {
                name: "angular_acceleration_limit_rad_per_s2",
                ceiling: true,
                limit: c.angular_acceleration_limit_rad_per_s2,
                value: |p| p.angular_acceleration_limit_rad_per_s2,
            },
            ParamBound {
                name: "admittance_rad_per_n_m_s",
                ceiling: true,
                limit: c.admittance_rad_per_n_m_s,
                value: |p| p.admittance_rad_per_n_m_s,
            },
            ParamBound {
                name: "torque_saturation_n_m",
                ceiling: true,
                limit: c.torque_saturation_n_m,
                value: |p| p.torque_saturation_n_m,
            },
            ParamBound {
                name: "torque_deadband_n_m",
                ceiling: false,
                limit: f.torque_deadband_n_m,
                value: |p| p.torque_deadband_n_m,
            },
            ParamBound {
                name: "deadband_n",
                ceiling: false,
                limit: f.deadband_n,
                value: |p| p.deadband_n,
            },
            ParamBound {
                name: "joint_limit_margin_rad",
                ceiling: false,
                limit: f.joint_limit_margin_rad,
                value: |p| p.joint_limit_margin_rad,
            },
        ]
    }

    /// Checks a parameter set against the ceilings and floors: the first one it passes is
    /// named in the error, with its bound. Nothing else is checked here (see
    /// [`AdmittanceParams::validate`]).
    pub fn check(&self, params: &AdmittanceParams) -> Result<(), ParamError> {
        for b in self.bounds() {
            let value = (b.value)(params);
            if b.ceiling && value > b.limit {
                return Err(ParamError::AboveCeiling {
                    name: b.name,
                    value,
                    ceiling: b.limit,
                });
            }
            if !b.ceiling && value < b.limit {
                return Err(ParamError::BelowFloor {
                    name: b.name,
                    value,
                    floor: b.limit,
                });
            }
        }
        Ok(())
    }

    /// Brings a parameter set within the ceilings and floors (for the set a program starts
    /// with); the names of the fields it changed.
    pub fn fit(&self, params: &mut AdmittanceParams) -> Vec<&'static str> {
        let mut changed = Vec::new();
        for b in self.bounds() {
            let value = (b.value)(params);
            let fitted = if b.ceiling {
                value.min(b.limit)
            } else {
                value.max(b.limit)
            };
            if fitted != value {
                set_param(params, b.name, fitted);
                changed.push(b.name);
            }
        }
        changed
    }
}

fn set_param(p: &mut AdmittanceParams, name: &str, value: f64) {
    match name {
        "speed_cap_m_per_s" => p.speed_cap_m_per_s = value,
        "saturation_n" => p.saturation_n = value,
        "stale_force_timeout_s" => p.stale_force_timeout_s = value,
        "acceleration_limit_m_per_s2" => p.acceleration_limit_m_per_s2 = value,
        "joint_speed_fraction" => p.joint_speed_fraction = value,
        "max_following_error_rad" => p.max_following_error_rad = value,
        "admittance_m_per_n_s" => p.admittance_m_per_n_s = value,
        "replay_stop_force_n" => p.replay_stop_force_n = value,
        "angular_speed_cap_rad_per_s" => p.angular_speed_cap_rad_per_s = value,
        "angular_acceleration_limit_rad_per_s2" => p.angular_acceleration_limit_rad_per_s2 = value,
        "admittance_rad_per_n_m_s" => p.admittance_rad_per_n_m_s = value,
        "torque_saturation_n_m" => p.torque_saturation_n_m = value,
        "torque_deadband_n_m" => p.torque_deadband_n_m = value,
        "deadband_n" => p.deadband_n = value,
        "joint_limit_margin_rad" => p.joint_limit_margin_rad = value,
        _ => {}
    }
}

/// Every point the envelope watches, in the base frame: the joint origins, then the tool
/// point. Fixed-size: `count` of them are in use.
#[derive(Debug, Clone, Copy)]
pub struct WatchedPoints {
    /// The points.
    pub points: [Vec3; crate::MAX_JOINTS + 1],
    /// How many are in use (joints + 1).
    pub count: usize,
}

impl WatchedPoints {
    /// The joint origins and the tool point of a walked chain.
    pub fn of(chain: &crate::kinematics::Chain) -> Self {
        let mut points = [Vec3::zeros(); crate::MAX_JOINTS + 1];
        points[..chain.dof].copy_from_slice(&chain.origins[..chain.dof]);
        points[chain.dof] = chain.tool_position;
        Self {
            points,
            count: chain.dof + 1,
        }
    }

    /// The points in use; the last is the tool point.
    pub fn as_slice(&self) -> &[Vec3] {
        &self.points[..self.count]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_default_parameters_and_pass() {
        let c = SafetyConfig::default();
        c.check(&AdmittanceParams::default())
            .expect("defaults sit at the ceilings");
        c.check(&crate::Preset::Paper.params())
            .expect("the paper preset too");
    }

    #[test]
    fn a_set_past_a_ceiling_is_named_with_the_ceiling() {
        let c = SafetyConfig::default();
        let p = AdmittanceParams {
            speed_cap_m_per_s: 1.0,
            ..Default::default()
        };
        let e = c.check(&p).expect_err("refused");
        assert_eq!(
            e,
            ParamError::AboveCeiling {
                name: "speed_cap_m_per_s",
                value: 1.0,
                ceiling: 0.25
            }
        );
        assert!(e.to_string().contains("0.25"), "{e}");
        let p = AdmittanceParams {
            deadband_n: 0.0,
            ..Default::default()
        };
        assert!(matches!(
            c.check(&p),
            Err(ParamError::BelowFloor {
                name: "deadband_n",
                ..
            })
        ));
    }

    #[test]
    fn fit_lowers_to_the_ceilings() {
        let c =
            SafetyConfig::from_json(r#"{"ceilings":{"speed_cap_m_per_s":0.1}}"#).expect("valid");
        let mut p = AdmittanceParams::default();
        assert_eq!(c.fit(&mut p), vec!["speed_cap_m_per_s"]);
        assert_eq!(p.speed_cap_m_per_s, 0.1);
        c.check(&p).expect("valid");
    }

    #[test]
    fn typos_and_impossible_bounds_are_refused() {
        let e = SafetyConfig::from_json(r#"{"ceilings":{"speed_cap_m_per_sec":0.1}}"#)
            .expect_err("refused");
        assert!(e.to_string().contains("speed_cap_m_per_sec"), "{e}");
        let e = SafetyConfig::from_json(r#"{"ceilings":{"speed_cap_m_per_s":5}}"#)
            .expect_err("refused");
        assert!(
            matches!(&e, SafetyError::OutOfRange { field, .. } if field == "ceilings.speed_cap_m_per_s"),
            "{e}"
        );
        let e = SafetyConfig::from_json(
            r#"{"zones":[{"kind":"keep_in","min_m":[0,0,0],"max_m":[-1,1,1]}]}"#,
        )
        .expect_err("refused");
        assert!(matches!(e, SafetyError::Zone { index: 0, .. }), "{e}");
    }
}
