//! What the page's controls may offer: the core's parameter ranges
//! ([`dragteach_core::admittance::PARAM_RANGES`]) narrowed by the ceilings and floors of the
//! safety configuration in force, so the sliders stop where the controller would refuse; and
//! the rule for a safety configuration loaded into the page alone: it may tighten the
//! default one (lower ceilings, higher floors, zones), never loosen it.
//!
//! The ceilings and floors are read by their field names, which are the parameters' names:
//! nothing here lists them again.

use dragteach_core::SafetyConfig;
use dragteach_core::admittance::PARAM_RANGES;
use serde::Serialize;
use serde_json::{Map, Value};

/// The values one continuous parameter may take here.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[cfg_attr(target_family = "wasm", derive(tsify::Tsify))]
pub struct ParamRange {
    /// The parameter's name (a field of `AdmittanceParams`).
    pub name: &'static str,
    /// Lowest value: the core's minimum, or the floor where there is one.
    pub min: f64,
    /// Highest value: the core's maximum, or the ceiling where there is one.
    pub max: f64,
    /// The safety configuration's ceiling on this parameter, if it has one.
    pub ceiling: Option<f64>,
    /// The safety configuration's floor under this parameter, if it has one.
    pub floor: Option<f64>,
}

/// A safety configuration looser than the one it must not loosen.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "{field} = {value} would loosen the default safety configuration ({limit}); \
     the page alone only takes tighter limits"
)]
pub struct LooserThanDefault {
    /// `ceilings.…` or `floors.…`.
    pub field: String,
    /// The value given.
    pub value: f64,
    /// The default's value.
    pub limit: f64,
}

/// A struct's numeric fields by name (ceilings, floors).
fn numbers<T: Serialize>(value: &T) -> Map<String, Value> {
    match serde_json::to_value(value) {
        Ok(Value::Object(map)) => map,
        _ => Map::new(),
    }
}

/// Every continuous parameter's range under `safety`, in the order of `PARAM_RANGES`.
pub fn param_ranges(safety: &SafetyConfig) -> Vec<ParamRange> {
    let ceilings = numbers(&safety.ceilings);
    let floors = numbers(&safety.floors);
    PARAM_RANGES
        .iter()
        .map(|&(name, min, max)| {
            let ceiling = ceilings.get(name).and_then(Value::as_f64);
            let floor = floors.get(name).and_then(Value::as_f64);
            ParamRange {
                name,
                min: floor.map_or(min, |f| f.max(min)),
                max: ceiling.map_or(max, |c| c.min(max)),
                ceiling,
                floor,
            }
        })
        .collect()
}

/// Checks that `config` is at least as tight as `than`: every ceiling at or below, every
/// floor at or above. Zones only ever tighten. The first field that loosens is named.
pub fn no_looser_than(config: &SafetyConfig, than: &SafetyConfig) -> Result<(), LooserThanDefault> {
    let groups = [
        (
            "ceilings",
            numbers(&config.ceilings),
            numbers(&than.ceilings),
            true,
        ),
        (
            "floors",
            numbers(&config.floors),
            numbers(&than.floors),
            false,
        ),
    ];
    for (group, given, limits, ceiling) in groups {
        for (name, value) in &given {
            let (Some(value), Some(limit)) =
                (value.as_f64(), limits.get(name).and_then(Value::as_f64))
            else {
                continue;
            };
            let looser = if ceiling {
                value > limit
            } else {
                value < limit
            };
            if looser {
                return Err(LooserThanDefault {
                    field: format!("{group}.{name}"),
                    value,
                    limit,
                });
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #[cfg(target_family = "wasm")]
    use wasm_bindgen_test::wasm_bindgen_test as test;

    use super::*;
    use dragteach_core::AdmittanceParams;

    fn range<'a>(ranges: &'a [ParamRange], name: &str) -> &'a ParamRange {
        ranges
            .iter()
            .find(|r| r.name == name)
            .unwrap_or_else(|| panic!("no range for {name}"))
    }

    #[test]
    fn the_default_ranges_stop_at_the_default_ceilings_and_floors() {
        let ranges = param_ranges(&SafetyConfig::default());
        assert_eq!(ranges.len(), PARAM_RANGES.len());
        let defaults = AdmittanceParams::default();
        let speed = range(&ranges, "speed_cap_m_per_s");
        assert_eq!((speed.max, speed.ceiling), (0.25, Some(0.25)));
        assert_eq!(speed.min, 0.0);
        let deadband = range(&ranges, "deadband_n");
        assert_eq!(deadband.min, defaults.deadband_n);
        assert_eq!(deadband.floor, Some(defaults.deadband_n));
        // A parameter no ceiling bounds keeps the core's range.
        let kp = range(&ranges, "kp_per_s");
        assert_eq!(
            (kp.min, kp.max, kp.ceiling, kp.floor),
            (0.0, 500.0, None, None)
        );
        // Every default parameter is inside its range, and a set at a range's end passes
        // the controller's own check while one past it does not.
        let safety = SafetyConfig::default();
        for (name, value) in defaults.values() {
            let r = range(&ranges, name);
            assert!(
                r.min <= value && value <= r.max,
                "{name} = {value} outside {r:?}"
            );
        }
        let mut p = defaults.clone();
        p.speed_cap_m_per_s = speed.max;
        safety.check(&p).expect("the end of the range is allowed");
        p.speed_cap_m_per_s = speed.max + 0.01;
        assert!(safety.check(&p).is_err(), "past the end is refused");
    }

    #[test]
    fn a_tighter_configuration_narrows_the_ranges_and_passes_a_looser_one_does_not() {
        let tight = SafetyConfig::from_json(
            r#"{"ceilings": {"speed_cap_m_per_s": 0.1}, "floors": {"deadband_n": 3},
                "zones": [{"kind": "floor", "z_m": 0.05}]}"#,
        )
        .expect("valid");
        let ranges = param_ranges(&tight);
        assert_eq!(range(&ranges, "speed_cap_m_per_s").max, 0.1);
        assert_eq!(range(&ranges, "deadband_n").min, 3.0);
        no_looser_than(&tight, &SafetyConfig::default()).expect("tighter");
        let loose =
            SafetyConfig::from_json(r#"{"ceilings": {"speed_cap_m_per_s": 0.5}}"#).expect("valid");
        let e = no_looser_than(&loose, &SafetyConfig::default()).expect_err("looser");
        assert_eq!(e.field, "ceilings.speed_cap_m_per_s");
        assert!(e.to_string().contains("0.25"), "{e}");
        let low_floor =
            SafetyConfig::from_json(r#"{"floors": {"joint_limit_margin_rad": 0}}"#).expect("valid");
        let e = no_looser_than(&low_floor, &SafetyConfig::default()).expect_err("looser");
        assert_eq!(e.field, "floors.joint_limit_margin_rad");
    }
}
