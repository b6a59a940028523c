//! The colours the renderer uses, as linear RGB(A) values.

/// A linear RGBA colour, each channel in [0, 1].
pub type Rgba = [f32; 4];

/// Link (arm segment) colour.
pub const LINK: Rgba = [0.66, 0.67, 0.69, 1.0];
/// Joint housing colour far from any limit.
pub const HOUSING_NEUTRAL: Rgba = [0.22, 0.24, 0.27, 1.0];
/// Joint housing colour at a limit.
pub const HOUSING_AT_LIMIT: Rgba = [0.85, 0.06, 0.03, 1.0];
/// Base plinth colour.
pub const BASE: Rgba = [0.12, 0.12, 0.13, 1.0];
/// Tool flange colour.
pub const TOOL: Rgba = [0.35, 0.36, 0.38, 1.0];
/// Grab handle, idle (magenta: apart from the green-to-red force arrow that starts on it).
pub const HANDLE_IDLE: Rgba = [0.75, 0.04, 0.4, 1.0];
/// Grab handle under the pointer.
pub const HANDLE_HOVER: Rgba = [1.0, 0.25, 0.62, 1.0];
/// Grab handle while dragged.
pub const HANDLE_GRABBED: Rgba = [1.0, 0.55, 0.8, 1.0];
/// Force arrow at zero force.
pub const FORCE_LOW: Rgba = [0.1, 0.75, 0.2, 1.0];
/// Force arrow at half the full scale.
pub const FORCE_MID: Rgba = [0.95, 0.8, 0.05, 1.0];
/// Force arrow at or beyond the full scale.
pub const FORCE_HIGH: Rgba = [0.9, 0.08, 0.05, 1.0];
/// Target (commanded) point.
pub const TARGET: Rgba = [0.0, 0.75, 0.85, 1.0];
/// Newest trail segment; older ones fade towards [`TRAIL_OLD`].
pub const TRAIL_NEW: Rgba = [0.55, 0.1, 0.75, 1.0];
/// Oldest trail segment.
pub const TRAIL_OLD: Rgba = [0.82, 0.74, 0.88, 1.0];
/// Recorded waypoint.
pub const WAYPOINT: Rgba = [0.1, 0.45, 0.95, 1.0];
/// Recorded path between waypoints.
pub const PATH: Rgba = [0.35, 0.6, 0.98, 1.0];
/// Minor grid lines.
pub const GRID_MINOR: Rgba = [0.62, 0.64, 0.67, 1.0];
/// Major grid lines (every fifth).
pub const GRID_MAJOR: Rgba = [0.42, 0.44, 0.47, 1.0];
/// World x axis.
pub const AXIS_X: Rgba = [0.85, 0.1, 0.1, 1.0];
/// World y axis.
pub const AXIS_Y: Rgba = [0.1, 0.7, 0.15, 1.0];
/// World z axis.
pub const AXIS_Z: Rgba = [0.1, 0.25, 0.9, 1.0];
/// Ghost arm colour (its alpha comes from the scene).
pub const GHOST: Rgba = [0.45, 0.7, 1.0, 1.0];
/// A program's tool path.
pub const TOOL_PATH: Rgba = [0.05, 0.6, 0.55, 1.0];
/// A stretch of a program's tool path that its check refused.
pub const TOOL_PATH_REFUSED: Rgba = [0.9, 0.1, 0.08, 1.0];
/// A keep-out zone's faces (translucent red).
pub const ZONE_KEEP_OUT: Rgba = [0.9, 0.08, 0.05, 0.22];
/// A keep-out zone's edges.
pub const ZONE_KEEP_OUT_EDGE: Rgba = [0.75, 0.05, 0.03, 1.0];
/// A keep-in zone's faces (faint green: the arm works inside it).
pub const ZONE_KEEP_IN: Rgba = [0.1, 0.65, 0.25, 0.08];
/// A keep-in zone's edges.
pub const ZONE_KEEP_IN_EDGE: Rgba = [0.08, 0.5, 0.18, 1.0];
/// A floor's plane (translucent amber).
pub const ZONE_FLOOR: Rgba = [0.85, 0.55, 0.1, 0.12];
/// A floor's outline.
pub const ZONE_FLOOR_EDGE: Rgba = [0.7, 0.42, 0.05, 1.0];
/// Default background, as displayed (sRGB-encoded).
pub const BACKGROUND_DISPLAY: Rgba = [0.93, 0.94, 0.96, 1.0];

/// Linear interpolation between two colours, `t` clamped to [0, 1].
pub fn mix(a: Rgba, b: Rgba, t: f32) -> Rgba {
    let t = t.clamp(0.0, 1.0);
    // Written so that t = 0 gives exactly `a` and t = 1 exactly `b`.
    std::array::from_fn(|i| a[i] * (1.0 - t) + b[i] * t)
}

/// The housing colour for a limit proximity in [0, 1] (0 mid-range, 1 at a limit).
pub fn housing_tint(limit_proximity: f32) -> Rgba {
    mix(HOUSING_NEUTRAL, HOUSING_AT_LIMIT, limit_proximity)
}

/// The force arrow colour: green at zero, yellow at half of `full_scale_n`, red at and
/// beyond it.
pub fn force_colour(magnitude_n: f32, full_scale_n: f32) -> Rgba {
    let t = if full_scale_n > 0.0 {
        (magnitude_n / full_scale_n).clamp(0.0, 1.0)
    } else {
        1.0
    };
    if t < 0.5 {
        mix(FORCE_LOW, FORCE_MID, t * 2.0)
    } else {
        mix(FORCE_MID, FORCE_HIGH, (t - 0.5) * 2.0)
    }
}

/// sRGB-encoded channel to linear.
pub fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn housing_tint_goes_from_neutral_to_red() {
        assert_eq!(housing_tint(0.0), HOUSING_NEUTRAL);
        assert_eq!(housing_tint(1.0), HOUSING_AT_LIMIT);
        assert_eq!(housing_tint(7.0), HOUSING_AT_LIMIT);
        let half = housing_tint(0.5);
        assert!(half[0] > HOUSING_NEUTRAL[0] && half[0] < HOUSING_AT_LIMIT[0]);
    }

    #[test]
    fn force_colour_runs_green_yellow_red() {
        assert_eq!(force_colour(0.0, 20.0), FORCE_LOW);
        assert_eq!(force_colour(10.0, 20.0), FORCE_MID);
        assert_eq!(force_colour(50.0, 20.0), FORCE_HIGH);
        assert_eq!(force_colour(1.0, 0.0), FORCE_HIGH);
    }

    #[test]
    fn srgb_round_values() {
        assert!(srgb_to_linear(0.0).abs() < 1e-7);
        assert!((srgb_to_linear(1.0) - 1.0).abs() < 1e-6);
        assert!((srgb_to_linear(0.5) - 0.214).abs() < 1e-3);
    }
}
