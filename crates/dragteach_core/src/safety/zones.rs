//! Keep-in and keep-out zones (virtual walls): axis-aligned boxes in the base frame and a
//! floor plane. A zone's *violation* of a point is a signed distance: ≤ 0 where the point
//! may be, the depth past the wall where it may not.

use serde::{Deserialize, Serialize};

use super::SafetyError;
use crate::Vec3;

/// The most zones a configuration may have (the control path holds them in a fixed array).
pub const MAX_ZONES: usize = 16;

/// What a zone does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ZoneKind {
    /// The watched points stay inside the box.
    KeepIn,
    /// The watched points stay outside the box.
    KeepOut,
    /// The watched points stay at or above the height `z_m`.
    Floor,
}

/// A point sliding along a wall keeps this far from it, m: the envelope's braking look-ahead
/// needs a little room to move along a wall at speed (see
/// [`super::envelope`]), far less than this at the speed cap.
pub const SLIDE_STANDOFF_M: f64 = 5e-4;

/// Rounding allowance on zone distances, m.
const ROUNDING_M: f64 = 1e-12;

/// True when the segment `a → b` meets the box `[min, max]` grown by `grow` (slabs).
fn segment_meets_box(a: &Vec3, b: &Vec3, min: &Vec3, max: &Vec3, grow: f64) -> bool {
    let d = b - a;
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for k in 0..3 {
        let (lo, hi) = (min[k] - grow, max[k] + grow);
        if d[k].abs() < 1e-300 {
            if a[k] < lo || a[k] > hi {
                return false;
            }
            continue;
        }
        let (mut near, mut far) = ((lo - a[k]) / d[k], (hi - a[k]) / d[k]);
        if near > far {
            std::mem::swap(&mut near, &mut far);
        }
        t0 = t0.max(near);
        t1 = t1.min(far);
        if t0 > t1 {
            return false;
        }
    }
    true
}

/// A zone as written in the safety configuration:
/// `{"name": "table", "kind": "keep_out", "min_m": [x, y, z], "max_m": [x, y, z]}` or
/// `{"name": "floor", "kind": "floor", "z_m": 0.0}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ZoneSpec {
    /// A name for messages and drawings.
    #[serde(default)]
    pub name: String,
    /// What it does.
    pub kind: ZoneKind,
    /// A box's lowest corner, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_m: Option<[f64; 3]>,
    /// A box's highest corner, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_m: Option<[f64; 3]>,
    /// A floor's height, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub z_m: Option<f64>,
}

/// A validated zone.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Zone {
    /// Stay inside `[min, max]`.
    KeepIn {
        /// Lowest corner.
        min: Vec3,
        /// Highest corner.
        max: Vec3,
    },
    /// Stay outside `[min, max]`.
    KeepOut {
        /// Lowest corner.
        min: Vec3,
        /// Highest corner.
        max: Vec3,
    },
    /// Stay at or above `z`.
    Floor {
        /// Height, m.
        z: f64,
    },
}

impl Zone {
    /// How far past the wall `p` is: ≤ 0 where the point may be.
    #[inline]
    pub fn violation(&self, p: &Vec3) -> f64 {
        match self {
            Zone::KeepIn { min, max } => {
                let mut worst = f64::NEG_INFINITY;
                for k in 0..3 {
                    worst = worst.max(min[k] - p[k]).max(p[k] - max[k]);
                }
                worst
            }
            Zone::KeepOut { min, max } => {
                let mut least = f64::INFINITY;
                for k in 0..3 {
                    least = least.min(p[k] - min[k]).min(max[k] - p[k]);
                }
                least
            }
            Zone::Floor { z } => z - p.z,
        }
    }

    /// The rate of change of the violation at `p` moving along `u` (of a keep-in box or the
    /// floor, where it is the largest of linear functions: the largest slope among those that
    /// are largest at `p`).
    fn slope_at(&self, p: &Vec3, u: &Vec3) -> f64 {
        match self {
            Zone::KeepIn { min, max } => {
                let v = self.violation(p);
                let mut slope = f64::NEG_INFINITY;
                for k in 0..3 {
                    if (min[k] - p[k] - v).abs() <= ROUNDING_M {
                        slope = slope.max(-u[k]);
                    }
                    if (p[k] - max[k] - v).abs() <= ROUNDING_M {
                        slope = slope.max(u[k]);
                    }
                }
                slope
            }
            Zone::Floor { .. } => -u.z,
            Zone::KeepOut { .. } => 0.0,
        }
    }

    /// The wall nearest to `p` that it approaches, as an outward unit normal (the direction
    /// in which the violation grows) and the distance left to it (≥ 0 while allowed).
    #[inline]
    pub fn nearest_wall(&self, p: &Vec3) -> (Vec3, f64) {
        match self {
            Zone::KeepIn { min, max } => {
                let mut best = (Vec3::z(), f64::INFINITY);
                for k in 0..3 {
                    let mut n = Vec3::zeros();
                    if max[k] - p[k] < best.1 {
                        n[k] = 1.0;
                        best = (n, max[k] - p[k]);
                    }
                    let mut n = Vec3::zeros();
                    if p[k] - min[k] < best.1 {
                        n[k] = -1.0;
                        best = (n, p[k] - min[k]);
                    }
                }
                best
            }
            Zone::KeepOut { min, max } => {
                // The face whose slab the point is outside of by the most: crossing it is
                // the way in.
                let mut best = (Vec3::z(), f64::NEG_INFINITY);
                for k in 0..3 {
                    let mut n = Vec3::zeros();
                    if min[k] - p[k] > best.1 {
                        n[k] = 1.0;
                        best = (n, min[k] - p[k]);
                    }
                    let mut n = Vec3::zeros();
                    if p[k] - max[k] > best.1 {
                        n[k] = -1.0;
                        best = (n, p[k] - max[k]);
                    }
                }
                best
            }
            Zone::Floor { z } => (-Vec3::z(), p.z - z),
        }
    }
}

/// The zones in force, in a fixed array (no allocation on the control path).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ZoneSet {
    zones: [Option<Zone>; MAX_ZONES],
    count: usize,
}

impl ZoneSet {
    /// Validates zone specifications.
    pub fn from_specs(specs: &[ZoneSpec]) -> Result<Self, SafetyError> {
        if specs.len() > MAX_ZONES {
            return Err(SafetyError::Zone {
                index: MAX_ZONES,
                name: String::new(),
                reason: format!("at most {MAX_ZONES} zones are supported"),
            });
        }
        let mut set = Self::default();
        for (index, spec) in specs.iter().enumerate() {
            let fail = |reason: &str| SafetyError::Zone {
                index,
                name: spec.name.clone(),
                reason: reason.to_string(),
            };
            let zone = match spec.kind {
                ZoneKind::Floor => {
                    if spec.min_m.is_some() || spec.max_m.is_some() {
                        return Err(fail("a floor takes z_m only, not min_m or max_m"));
                    }
                    let z = spec.z_m.ok_or_else(|| fail("a floor needs z_m"))?;
                    if !z.is_finite() {
                        return Err(fail("z_m is not a finite number"));
                    }
                    Zone::Floor { z }
                }
                ZoneKind::KeepIn | ZoneKind::KeepOut => {
                    if spec.z_m.is_some() {
                        return Err(fail("a box takes min_m and max_m, not z_m"));
                    }
                    let (Some(lo), Some(hi)) = (spec.min_m, spec.max_m) else {
                        return Err(fail("a box needs min_m and max_m"));
                    };
                    if !lo.iter().chain(hi.iter()).all(|v| v.is_finite()) {
                        return Err(fail("a corner is not finite"));
                    }
                    if (0..3).any(|k| lo[k] >= hi[k]) {
                        return Err(fail("min_m must be below max_m on every axis"));
                    }
                    let (min, max) = (Vec3::from(lo), Vec3::from(hi));
                    if spec.kind == ZoneKind::KeepIn {
                        Zone::KeepIn { min, max }
                    } else {
                        Zone::KeepOut { min, max }
                    }
                }
            };
            set.zones[index] = Some(zone);
            set.count = index + 1;
        }
        Ok(set)
    }

    /// The zones.
    pub fn iter(&self) -> impl Iterator<Item = &Zone> {
        self.zones[..self.count].iter().flatten()
    }

    /// How many.
    pub fn len(&self) -> usize {
        self.count
    }

    /// True without zones.
    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    /// The worst violation of a point over every zone (≤ 0: allowed everywhere).
    #[inline]
    pub fn violation(&self, p: &Vec3) -> f64 {
        self.iter()
            .map(|z| z.violation(p))
            .fold(f64::NEG_INFINITY, f64::max)
    }

    /// True when a step from `now` to `post` takes the point deeper into any zone than it
    /// is (not at all, for a point where it may be).
    #[inline]
    pub fn step_enters(&self, now: &Vec3, post: &Vec3) -> bool {
        self.iter()
            .any(|z| z.violation(post) > z.violation(now).max(0.0) + ROUNDING_M)
    }

    /// True when braking from `post` to `end` may take the point deeper into a zone than it
    /// is at `now`. The braking path is close to the segment `post → end`: for the convex
    /// regions (inside a keep-in box, above a floor) its end decides; around a keep-out box
    /// the whole segment must pass by it. `keep` is the distance kept for the path's bulge.
    #[inline]
    pub fn braking_enters(&self, now: &Vec3, post: &Vec3, end: &Vec3, keep: f64) -> bool {
        self.iter().any(|z| {
            let allowed = z.violation(now).max(0.0) + ROUNDING_M;
            match z {
                Zone::KeepOut { min, max } if allowed <= 2.0 * ROUNDING_M => {
                    segment_meets_box(post, end, min, max, keep)
                }
                Zone::KeepOut { min, max } => {
                    // Inside (it started there): the depth, concave along a line, must not
                    // grow from `post` on; then it shrinks all the way to `end`.
                    let depth = z.violation(post);
                    let u = end - post;
                    let mut slope = f64::INFINITY;
                    for k in 0..3 {
                        if (post[k] - min[k] - depth).abs() <= ROUNDING_M {
                            slope = slope.min(u[k]);
                        }
                        if (max[k] - post[k] - depth).abs() <= ROUNDING_M {
                            slope = slope.min(-u[k]);
                        }
                    }
                    // The path's tangent leaves the chord by up to 4·keep/|u|: fall at least
                    // that fast.
                    depth > allowed || slope > -4.0 * keep || z.violation(end) + keep > allowed
                }
                Zone::KeepIn { .. } | Zone::Floor { .. } if allowed > 2.0 * ROUNDING_M => {
                    // Outside (it started there): the violation, convex along a line, must
                    // not grow anywhere on the way: it must still be falling at `end`.
                    z.violation(end) + keep > allowed
                        || z.slope_at(end, &(end - post)) > -4.0 * keep
                }
                _ => z.violation(end) + keep > allowed,
            }
        })
    }

    /// Slides a velocity along the walls a point approaches: the component into each wall
    /// is limited to what can still stop [`SLIDE_STANDOFF_M`] before it at `acceleration`
    /// (`√(2·a·distance)`, and the distance per `dt`), the rest of the motion is kept.
    pub fn slide(&self, p: &Vec3, v: &Vec3, acceleration: f64, dt: f64) -> (Vec3, bool) {
        let mut v = *v;
        let mut slid = false;
        for zone in self.iter() {
            let (n, distance) = zone.nearest_wall(p);
            let toward = v.dot(&n);
            if toward <= 0.0 {
                continue;
            }
            let room = (distance - SLIDE_STANDOFF_M).max(0.0);
            let allowed = (2.0 * acceleration * room).sqrt().min(room / dt);
            if toward > allowed {
                v -= n * (toward - allowed);
                slid = true;
            }
        }
        (v, slid)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn boxed(kind: ZoneKind) -> ZoneSet {
        ZoneSet::from_specs(&[ZoneSpec {
            name: "b".into(),
            kind,
            min_m: Some([0.0, 0.0, 0.0]),
            max_m: Some([1.0, 1.0, 1.0]),
            z_m: None,
        }])
        .expect("valid")
    }

    #[test]
    fn violations_are_signed_distances() {
        let keep_in = boxed(ZoneKind::KeepIn);
        assert!((keep_in.violation(&Vec3::new(0.5, 0.5, 0.9)) + 0.1).abs() < 1e-12);
        assert!((keep_in.violation(&Vec3::new(1.2, 0.5, 0.5)) - 0.2).abs() < 1e-12);
        let keep_out = boxed(ZoneKind::KeepOut);
        assert!((keep_out.violation(&Vec3::new(0.5, 0.5, 0.9)) - 0.1).abs() < 1e-12);
        assert!(keep_out.violation(&Vec3::new(1.2, 0.5, 0.5)) < 0.0);
        let floor = ZoneSet::from_specs(&[ZoneSpec {
            name: String::new(),
            kind: ZoneKind::Floor,
            min_m: None,
            max_m: None,
            z_m: Some(0.1),
        }])
        .expect("valid");
        assert!((floor.violation(&Vec3::new(0.0, 0.0, 0.05)) - 0.05).abs() < 1e-12);
    }

    #[test]
    fn sliding_keeps_the_tangential_motion() {
        let keep_in = boxed(ZoneKind::KeepIn);
        // At the top wall, pushing up and along x: the x part stays, the z part goes.
        let (v, slid) = keep_in.slide(
            &Vec3::new(0.5, 0.5, 1.0),
            &Vec3::new(0.1, 0.0, 0.1),
            2.5,
            1e-3,
        );
        assert!(slid);
        assert!((v - Vec3::new(0.1, 0.0, 0.0)).norm() < 1e-12, "{v:?}");
        let keep_out = boxed(ZoneKind::KeepOut);
        let (v, slid) = keep_out.slide(
            &Vec3::new(-0.001, 0.5, 0.5),
            &Vec3::new(0.2, 0.1, 0.0),
            2.5,
            1e-3,
        );
        assert!(slid && v.x < 0.08 && (v.y - 0.1).abs() < 1e-12, "{v:?}");
    }
}
