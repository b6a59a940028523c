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

/// A point that starts past a wall (the arm was there when the controller synced, or the
/// zones were drawn through it) may come back out, but goes no more than this deeper than the
/// shallowest it has been, m: a millimetre of creep at most, while the motion of the rest of
/// the arm goes on.
pub const STARTED_INSIDE_TOLERANCE_M: f64 = 1e-3;

/// Per zone, how far past its wall a point may be (see [`ZoneSet::allowance`]).
pub type Allowance = [f64; MAX_ZONES];

/// True when `(1 − t)·a + t·b + 4·bulge·t(1 − t)` rises above zero for some t in [0, 1]: a
/// violation that is linear (or convex) along a segment, plus a bulge of the path around it.
fn tube_exceeds(a: f64, b: f64, bulge: f64) -> bool {
    if a > 0.0 || b > 0.0 {
        return true;
    }
    if bulge <= 0.0 {
        return false;
    }
    let t = (b - a + 4.0 * bulge) / (8.0 * bulge);
    if t <= 0.0 || t >= 1.0 {
        return false;
    }
    a + (b - a + 4.0 * bulge).powi(2) / (16.0 * bulge) > 0.0
}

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

    /// Each zone's violation of `p`.
    #[inline]
    pub fn violations(&self, p: &Vec3) -> Allowance {
        let mut v = [f64::NEG_INFINITY; MAX_ZONES];
        for (slot, z) in v.iter_mut().zip(self.iter()) {
            *slot = z.violation(p);
        }
        v
    }

    /// What a point may reach in each zone: nothing past a wall where it is allowed; where
    /// it started past one, no deeper than the shallowest it has been (`best`) plus
    /// [`STARTED_INSIDE_TOLERANCE_M`].
    #[inline]
    pub fn allowance(&self, best: &Allowance) -> Allowance {
        let mut a = [ROUNDING_M; MAX_ZONES];
        for (slot, b) in a.iter_mut().zip(best.iter()).take(self.count) {
            if *b > 0.0 {
                *slot = b + STARTED_INSIDE_TOLERANCE_M;
            }
        }
        a
    }

    /// True when `post` lies past what `allowed` lets the point reach in any zone.
    #[inline]
    pub fn step_enters(&self, allowed: &Allowance, post: &Vec3) -> bool {
        self.iter()
            .zip(allowed.iter())
            .any(|(z, a)| z.violation(post) > *a)
    }

    /// True when braking from `post` to `end` may take the point past what `allowed` lets it
    /// reach. The braking path stays within `bulge` of the segment `post → end` (it bows away
    /// from it in the middle, by at most `bulge`): around a keep-out box the segment, grown by
    /// the bulge, must pass by it; elsewhere the violation along the segment, plus the bulge's
    /// profile `4·bulge·t(1 − t)`, must stay within what is allowed.
    #[inline]
    pub fn braking_enters(&self, allowed: &Allowance, post: &Vec3, end: &Vec3, bulge: f64) -> bool {
        self.iter().zip(allowed.iter()).any(|(z, a)| match z {
            Zone::KeepOut { min, max } if *a <= ROUNDING_M => {
                segment_meets_box(post, end, min, max, bulge)
            }
            Zone::KeepOut { .. } => {
                // Inside (it started there), where the depth is concave: bounded by its
                // tangent at `post`.
                let at_post = z.violation(post) - a;
                let slope = z.violation(&(post + (end - post) * 1e-6)) - z.violation(post);
                let at_end = at_post + slope * 1e6;
                tube_exceeds(at_post, at_end.max(z.violation(end) - a), bulge)
            }
            _ => tube_exceeds(z.violation(post) - a, z.violation(end) - a, bulge),
        })
    }

    /// Slides a velocity along the walls a point approaches: the component into each wall
    /// is limited to what can still stop 0.5 mm (`SLIDE_STANDOFF_M`) before it at `acceleration`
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
