//! Sine, cosine and atan2 for the IK's inner loops, cheaper than the library's: the
//! arguments there are joint angles of a few turns at most, which needs neither the
//! library's reduction of huge arguments nor its last half ulp; the seeds' approximations
//! are cheaper still.

use std::f64::consts::{FRAC_2_PI, FRAC_PI_2, FRAC_PI_4, PI, TAU};

/// π/2 to 32 bits, so that `n · PIO2_HI` is exact for `|n| < 2^21`.
const PIO2_HI: f64 = 1.570_796_326_734_125_6;
/// π/2 − [`PIO2_HI`].
const PIO2_LO: f64 = 6.077_100_506_506_192e-11;
/// Adding and subtracting 1.5 · 2^52 rounds a double below 2^51 to the nearest integer.
const ROUND_MAGIC: f64 = 6_755_399_441_055_744.0;
/// Above this the reduction by [`PIO2_HI`] is no longer exact: the library takes over.
const REDUCTION_LIMIT: f64 = 1e5;

/// Taylor polynomials of sin and cos on `|r| ≤ π/4`, truncated where the next term falls
/// below 5e-17.
#[inline]
fn kernel(r: f64) -> (f64, f64) {
    let t = r * r;
    let s = r
        * (1.0
            + t * (-1.0 / 6.0
                + t * (1.0 / 120.0
                    + t * (-1.0 / 5040.0
                        + t * (1.0 / 362_880.0
                            + t * (-1.0 / 39_916_800.0
                                + t * (1.0 / 6_227_020_800.0
                                    + t * (-1.0 / 1_307_674_368_000.0))))))));
    let c = 1.0
        + t * (-0.5
            + t * (1.0 / 24.0
                + t * (-1.0 / 720.0
                    + t * (1.0 / 40_320.0
                        + t * (-1.0 / 3_628_800.0
                            + t * (1.0 / 479_001_600.0
                                + t * (-1.0 / 87_178_291_200.0
                                    + t * (1.0 / 20_922_789_888_000.0))))))));
    (s, c)
}

/// `(sin x, cos x)` to within 3e-16 of the library's for `|x| < 1e5` (the library's own
/// beyond, and for non-finite x): reduction by π/2 in two parts, then [`kernel`].
#[inline]
pub(crate) fn sin_cos(x: f64) -> (f64, f64) {
    if x.is_nan() || x.abs() >= REDUCTION_LIMIT {
        return x.sin_cos();
    }
    let n = (x * FRAC_2_PI + ROUND_MAGIC) - ROUND_MAGIC;
    let r = (x - n * PIO2_HI) - n * PIO2_LO;
    let (s, c) = kernel(r);
    match (n as i64) & 3 {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

/// Below this the Newton iteration turns its sines and cosines by [`small_sin_cos`]
/// instead of evaluating them afresh (radians).
pub(crate) const SMALL_TURN_RAD: f64 = 5e-2;

/// `(sin d, cos d)` for `|d| ≤` [`SMALL_TURN_RAD`], to within 6e-18 (Taylor to d⁸).
#[inline]
pub(crate) fn small_sin_cos(d: f64) -> (f64, f64) {
    let t = d * d;
    (
        d * (1.0 + t * (-1.0 / 6.0 + t * (1.0 / 120.0 + t * (-1.0 / 5040.0)))),
        1.0 + t * (-0.5 + t * (1.0 / 24.0 + t * (-1.0 / 720.0 + t * (1.0 / 40_320.0)))),
    )
}

/// sin x and cos x to within 2e-9 for |x| ≤ π: Taylor polynomials at x/2 (|x/2| ≤ π/2)
/// and the double-angle formulas. Seeds need a good guess rather than the last digit, and
/// this is cheaper still than [`sin_cos`].
#[inline]
pub(crate) fn approx_sin_cos(x: f64) -> (f64, f64) {
    let h = 0.5 * x;
    let t = h * h;
    let s = h
        * (1.0
            + t * (-1.0 / 6.0
                + t * (1.0 / 120.0
                    + t * (-1.0 / 5040.0
                        + t * (1.0 / 362_880.0
                            + t * (-1.0 / 39_916_800.0 + t * (1.0 / 6_227_020_800.0)))))));
    let c = 1.0
        + t * (-0.5
            + t * (1.0 / 24.0
                + t * (-1.0 / 720.0
                    + t * (1.0 / 40_320.0
                        + t * (-1.0 / 3_628_800.0
                            + t * (1.0 / 479_001_600.0 + t * (-1.0 / 87_178_291_200.0)))))));
    (2.0 * s * c, c * c - s * s)
}

/// Wraps an angle into `[min, min + 2π)` by whole turns; for angles one or two turns away
/// at most.
#[inline]
pub(crate) fn wrap_into(angle: f64, min: f64) -> f64 {
    // One or two turns at most here: cheaper than rem_euclid.
    let mut a = angle;
    while a < min {
        a += TAU;
    }
    while a >= min + TAU {
        a -= TAU;
    }
    a
}

/// tan(π/8): past it, [`atan2`] takes `atan a = π/4 + atan((a − 1)/(a + 1))`.
const TAN_PI_8: f64 = 0.414_213_562_373_095_03;

/// `(atan t − t)/t³` as a polynomial in `u = t²` on `|t| ≤ tan(π/8)`: interpolated at 10
/// Chebyshev nodes of `u` (worked out to 50 digits), within 1.2e-16 of atan.
const ATAN_COEFFICIENTS: [f64; 10] = [
    -0.333_333_333_333_332_5,
    0.199_999_999_998_984_07,
    -0.142_857_142_660_966_2,
    0.111_111_096_365_343_61,
    -0.090_908_525_571_760_49,
    0.076_910_551_583_931_5,
    -0.066_496_136_952_916_69,
    0.057_363_321_659_076_42,
    -0.044_833_346_222_728_85,
    0.022_750_526_993_361_664,
];

/// `atan2(y, x)` to within 5e-16 rad of the library's (the library's own for zeros,
/// infinities and NaN): the octant reduced to `a = min/max ∈ [0, 1]`, and past tan(π/8)
/// once more, then the polynomial by Estrin's scheme. It runs where the closed-form IK
/// works out its angles exactly, several to a configuration.
#[inline]
pub(crate) fn atan2(y: f64, x: f64) -> f64 {
    let (ax, ay) = (x.abs(), y.abs());
    let (lo, hi) = (ax.min(ay), ax.max(ay));
    if hi == 0.0 || !(x.is_finite() && y.is_finite()) {
        return y.atan2(x);
    }
    let a = lo / hi;
    let reduced = a > TAN_PI_8;
    let t = if reduced { (a - 1.0) / (a + 1.0) } else { a };
    let c = &ATAN_COEFFICIENTS;
    let u = t * t;
    let (u2, u4) = (u * u, u * u * u * u);
    let low = (c[0] + u * c[1]) + u2 * (c[2] + u * c[3]);
    let high = (c[4] + u * c[5]) + u2 * (c[6] + u * c[7]);
    let p = low + u4 * high + u4 * u4 * (c[8] + u * c[9]);
    let mut r = t + t * u * p;
    if reduced {
        r += FRAC_PI_4;
    }
    if ay > ax {
        r = FRAC_PI_2 - r;
    }
    if x < 0.0 {
        r = PI - r;
    }
    r.copysign(y)
}

/// atan2 to within 2e-5 rad: a polynomial for atan on [0, 1] (Abramowitz & Stegun 4.4.49,
/// error below 1e-5) and octant reduction.
/// Seeds need a good guess rather than the last digit, and this is several times cheaper than
/// the library's; the refinement that follows is exact.
#[inline]
pub fn fast_atan2(y: f64, x: f64) -> f64 {
    let (ax, ay) = (x.abs(), y.abs());
    let (lo, hi) = if ax < ay { (ax, ay) } else { (ay, ax) };
    if hi == 0.0 {
        return 0.0;
    }
    let a = lo / hi;
    let s = a * a;
    let mut r = a
        * (0.999_866_0
            + s * (-0.330_299_5 + s * (0.180_141_0 + s * (-0.085_133_0 + s * 0.020_835_1))));
    if ay > ax {
        r = FRAC_PI_2 - r;
    }
    if x < 0.0 {
        r = PI - r;
    }
    if y < 0.0 { -r } else { r }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sin_cos_matches_the_library_over_joint_angles() {
        let mut worst: f64 = 0.0;
        for i in 0..=200_000 {
            let x = -40.0 + 80.0 * i as f64 / 200_000.0;
            let (s, c) = sin_cos(x);
            let (sl, cl) = x.sin_cos();
            worst = worst.max((s - sl).abs()).max((c - cl).abs());
        }
        assert!(worst < 3e-16, "worst difference {worst}");
        for x in [0.0, -0.0, 1e-300, PI, -PI, 0.5 * PI, 99_999.0, 1e6, 1e300] {
            let (s, c) = sin_cos(x);
            let (sl, cl) = x.sin_cos();
            assert!((s - sl).abs() < 1e-15 && (c - cl).abs() < 1e-15, "{x}");
        }
        for x in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let (s, c) = sin_cos(x);
            assert!(s.is_nan() && c.is_nan());
        }
    }

    #[test]
    fn small_sin_cos_matches_the_library_for_small_turns() {
        for i in -1000..=1000 {
            let d = SMALL_TURN_RAD * i as f64 / 1000.0;
            let (s, c) = small_sin_cos(d);
            let (sl, cl) = d.sin_cos();
            assert!((s - sl).abs() < 8e-18 + 1e-16 * sl.abs(), "{d}");
            assert!((c - cl).abs() < 2e-16, "{d}");
        }
    }

    #[test]
    fn approx_sin_cos_is_within_2e_9_up_to_pi() {
        let mut worst: f64 = 0.0;
        for i in 0..=4000 {
            let x = -PI + TAU * i as f64 / 4000.0;
            let (s, c) = approx_sin_cos(x);
            worst = worst.max((s - x.sin()).abs()).max((c - x.cos()).abs());
        }
        assert!(worst < 2e-9, "worst error {worst}");
    }

    #[test]
    fn atan2_matches_the_library() {
        let mut worst: f64 = 0.0;
        let mut state = 0x9e37_79b9_7f4a_7c15_u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1_u64 << 53) as f64 * 2.0 - 1.0
        };
        for _ in 0..200_000 {
            let (y, x) = (next(), next());
            for scale in [1e-8, 1.0, 3e5] {
                worst =
                    worst.max((atan2(scale * y, scale * x) - (scale * y).atan2(scale * x)).abs());
            }
        }
        // Along the octants' edges and the reduction's.
        for i in 0..=20_000 {
            let a = -PI + TAU * i as f64 / 20_000.0;
            let (y, x) = (a.sin(), a.cos());
            worst = worst.max((atan2(y, x) - y.atan2(x)).abs());
        }
        assert!(worst < 5e-16, "worst difference {worst}");
        let specials = [
            0.0,
            -0.0,
            1.0,
            -1.0,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
        ];
        for y in specials {
            for x in specials {
                let (ours, library) = (atan2(y, x), y.atan2(x));
                assert!(
                    ours.to_bits() == library.to_bits() || (ours - library).abs() < 5e-16,
                    "atan2({y}, {x}) = {ours}, the library's {library}"
                );
            }
        }
    }

    #[test]
    fn fast_atan2_is_within_2e_5_rad() {
        let mut worst: f64 = 0.0;
        for i in 0..2000 {
            let a = -PI + TAU * i as f64 / 2000.0;
            for r in [1e-3, 1.0, 250.0] {
                let (y, x) = (r * a.sin(), r * a.cos());
                let d = (fast_atan2(y, x) - y.atan2(x) + PI).rem_euclid(TAU) - PI;
                worst = worst.max(d.abs());
            }
        }
        assert!(worst < 2e-5, "worst error {worst}");
        assert_eq!(fast_atan2(0.0, 0.0), 0.0);
    }
}
