//! What the safety envelope has been doing, for the page to show: which of its limits bound
//! the command (`Bound::names()`, or a bridge's `state.bound`), whether the configuration
//! optimization's self-motion ran, whether a zone wall turned the motion along it. Each is
//! held for [`HOLD_S`] after it was last seen, so a limit that binds on one tick in ten reads
//! as a steady badge instead of a flicker.

use serde::Serialize;

/// How long an indication stays on after it was last seen, seconds.
pub const HOLD_S: f64 = 0.3;

/// The last time each indication was seen.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Activity {
    bound: Vec<(String, f64)>,
    optimizing_s: Option<f64>,
    sliding_s: Option<f64>,
}

/// What is on now.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ActivityNow {
    /// The envelope limits that bound within the hold time, in the order first seen.
    pub bound: Vec<String>,
    /// The self-motion ran within the hold time.
    pub optimizing: bool,
    /// A wall turned the motion within the hold time.
    pub sliding: bool,
}

impl Activity {
    /// Notes one command's indications at `t_s`. Allocates only for a name not seen before.
    pub fn note<'a>(
        &mut self,
        bound: impl Iterator<Item = &'a str>,
        optimizing: bool,
        sliding: bool,
        t_s: f64,
    ) {
        for name in bound {
            match self.bound.iter_mut().find(|(n, _)| n == name) {
                Some((_, seen)) => *seen = t_s,
                None => self.bound.push((name.to_string(), t_s)),
            }
        }
        if optimizing {
            self.optimizing_s = Some(t_s);
        }
        if sliding {
            self.sliding_s = Some(t_s);
        }
    }

    /// Forgets everything (the arm shown changed: the page left or joined a bridge).
    pub fn clear(&mut self) {
        *self = Self::default();
    }

    /// What is on at `now_s`.
    pub fn at(&self, now_s: f64) -> ActivityNow {
        // A clock that went back (a bridge restarted) does not keep an old indication on.
        let on = |seen: f64| (now_s - seen).abs() <= HOLD_S;
        ActivityNow {
            bound: self
                .bound
                .iter()
                .filter(|(_, seen)| on(*seen))
                .map(|(name, _)| name.clone())
                .collect(),
            optimizing: self.optimizing_s.is_some_and(on),
            sliding: self.sliding_s.is_some_and(on),
        }
    }
}

#[cfg(test)]
mod tests {
    #[cfg(target_family = "wasm")]
    use wasm_bindgen_test::wasm_bindgen_test as test;

    use super::*;

    #[test]
    fn an_indication_holds_for_the_hold_time_then_goes() {
        let mut a = Activity::default();
        a.note(["tool_speed", "joint_speed"].into_iter(), true, false, 1.0);
        a.note(["tool_speed"].into_iter(), false, false, 1.2);
        let now = a.at(1.25);
        assert_eq!(now.bound, ["tool_speed", "joint_speed"]);
        assert!(now.optimizing && !now.sliding);
        let later = a.at(1.0 + HOLD_S + 0.01);
        assert_eq!(
            later.bound,
            ["tool_speed"],
            "joint_speed was last seen at 1.0"
        );
        assert!(!later.optimizing);
        assert_eq!(a.at(2.0), ActivityNow::default());
        a.note(std::iter::empty(), false, true, 2.0);
        assert!(a.at(2.1).sliding);
        a.clear();
        assert_eq!(a.at(2.1), ActivityNow::default());
    }
}
