//! The safety configuration on the command line (`--safety FILE` of `serve` and `sim`): read
//! it, and fit the starting parameters to its ceilings and floors. The format is
//! [`SafetyConfig::from_json`]'s; see docs/safety.md and `assets/safety/example.json`.

use std::path::Path;

use dragteach_core::{AdmittanceParams, SafetyConfig};

use crate::Error;

/// Reads and validates the safety configuration at `path`; the defaults (the default
/// parameters as ceilings and floors, no zones) when there is none.
pub fn load(path: Option<&Path>) -> Result<SafetyConfig, Error> {
    let Some(path) = path else {
        return Ok(SafetyConfig::default());
    };
    let text = std::fs::read_to_string(path).map_err(|source| Error::ReadSafety {
        path: path.to_path_buf(),
        source,
    })?;
    SafetyConfig::from_json(&text).map_err(|source| Error::Safety {
        path: path.to_path_buf(),
        source,
    })
}

/// Brings the starting parameters within the ceilings and floors of `safety`; one line for
/// each parameter it changed, saying from what to what.
pub fn fit(safety: &SafetyConfig, params: &mut AdmittanceParams) -> Vec<String> {
    let before = serde_json::to_value(&*params).unwrap_or_default();
    let changed = safety.fit(params);
    let after = serde_json::to_value(&*params).unwrap_or_default();
    changed
        .into_iter()
        .map(|name| {
            let (from, to) = (&before[name], &after[name]);
            let lowered = match (from.as_f64(), to.as_f64()) {
                (Some(a), Some(b)) => b < a,
                _ => true,
            };
            if lowered {
                format!("{name} lowered from {from} to its ceiling {to}")
            } else {
                format!("{name} raised from {from} to its floor {to}")
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn the_example_file_loads_and_the_default_is_the_defaults() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/safety/example.json");
        let config = load(Some(&path)).unwrap();
        assert!(!config.zone_specs().is_empty());
        assert!(
            config
                .zone_specs()
                .iter()
                .any(|z| z.kind == dragteach_core::safety::ZoneKind::Floor)
        );
        assert!(
            config
                .zone_specs()
                .iter()
                .any(|z| z.kind == dragteach_core::safety::ZoneKind::KeepOut)
        );
        // The default parameters are within it: `serve --safety` with it changes nothing.
        config.check(&AdmittanceParams::default()).unwrap();
        assert_eq!(load(None).unwrap(), SafetyConfig::default());
        let missing = load(Some(Path::new("no/such/safety.json"))).unwrap_err();
        assert!(format!("{missing:#}").contains("no/such/safety.json"));
    }

    #[test]
    fn fit_says_what_it_lowered_and_raised() {
        let config = SafetyConfig::from_json(
            r#"{"ceilings":{"speed_cap_m_per_s":0.1},"floors":{"deadband_n":3}}"#,
        )
        .unwrap();
        let mut p = AdmittanceParams::default();
        let lines = fit(&config, &mut p);
        assert_eq!(
            lines,
            vec![
                "speed_cap_m_per_s lowered from 0.25 to its ceiling 0.1".to_string(),
                "deadband_n raised from 2.0 to its floor 3.0".to_string(),
            ]
        );
        config.check(&p).unwrap();
        assert!(fit(&config, &mut p).is_empty());
    }
}
