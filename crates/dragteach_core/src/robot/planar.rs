//! The paper's structure (a base yaw, then a planar three-link chain), detected on the D-H
//! rows of a robot: where it holds, the geometric IK of eq. (4)-(18) and the closed-form
//! kinematics apply.

use super::description::DhRow;

/// The lengths of the paper's structure (base yaw, then a planar three-link chain), when the
/// robot has it: it enables the geometric IK of eq. (4)-(18).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanarStructure {
    /// Height of the shoulder above the base (l1).
    pub l1: f64,
    /// Upper arm (l2).
    pub l2: f64,
    /// Forearm (l3).
    pub l3: f64,
    /// Wrist to tool point (l4).
    pub l4: f64,
    /// +1 when α1 = +90° (z up in the plane), -1 when α1 = -90°.
    pub plane_sign: f64,
    /// θ offsets of the four joints.
    pub offsets: [f64; 4],
}

/// Tolerance on sin α and cos α for the paper's structure (geometric IK).
pub(crate) const ANGLE_TOL: f64 = 1e-9;
/// Tolerance on sin α and cos α for the closed-form kinematics: what rounding leaves of
/// exact right angles (cos(π/2) is 6e-17 in f64), so they match the chain walk to 1e-12 m.
pub(crate) const EXACT_ANGLE_TOL: f64 = 1e-12;
const LENGTH_TOL: f64 = 1e-12;

/// The paper's structure with angles right to `angle_tol`: base yaw about a vertical axis,
/// a shoulder at right angles to it, two more parallel axes and a tool point on the last
/// link's x axis. The geometric IK wraps angles by whole turns, so no joint's range may
/// exceed one.
pub(crate) fn detect(
    rows: &[DhRow],
    tool: &DhRow,
    ranges: &[f64],
    angle_tol: f64,
) -> Option<PlanarStructure> {
    if rows.len() != 4 || ranges.iter().any(|r| *r > std::f64::consts::TAU + 1e-9) {
        return None;
    }
    let r = rows;
    let zero = |x: f64| x.abs() < LENGTH_TOL;
    let flat = |row: &DhRow| row.sin_alpha.abs() < angle_tol && row.cos_alpha > 0.0;
    let base_ok = zero(r[0].a) && flat(&r[0]);
    let shoulder_ok = zero(r[1].a) && zero(r[1].d) && r[1].cos_alpha.abs() < angle_tol;
    let links_ok = flat(&r[2]) && flat(&r[3]) && zero(r[2].d) && zero(r[3].d);
    let tool_ok = flat(tool) && zero(tool.d);
    let positive = r[2].a > 0.0 && r[3].a > 0.0 && tool.a >= 0.0;
    if !(base_ok && shoulder_ok && links_ok && tool_ok && positive) {
        return None;
    }
    Some(PlanarStructure {
        l1: r[0].d,
        l2: r[2].a,
        l3: r[3].a,
        l4: tool.a,
        plane_sign: r[1].sin_alpha.signum(),
        offsets: [
            r[0].theta_offset,
            r[1].theta_offset,
            r[2].theta_offset,
            r[3].theta_offset,
        ],
    })
}
