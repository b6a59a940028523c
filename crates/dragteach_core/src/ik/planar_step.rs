//! The augmented-Jacobian step of [`super::step::augmented`] worked out in the arm's frame
//! for robots with the exact planar structure (see [`crate::planar_kinematics`]).
//!
//! There the Jacobian is block diagonal: the base moves the tool along the plane's normal w
//! only (by X per radian), the three planar joints move it within the plane (`J_p`, 2×3).
//! So `J Jᵀ = diag(X², J_p J_pᵀ)`, the damped pseudo-inverse splits into a scalar and a 2×2
//! inverse, the cofactor null vector is `X (0, m)` with `m` the cross product of the rows of
//! `J_p`, and `m` depends on θ3 and θ4 only, through the links' cross and dot products.
//! Same formulas as the generic step, a tenth of the arithmetic.
//!
//! One difference: the generic step judges the whole Jacobian by its manipulability
//! `|ñ| = |X| |m|`, which vanishes on the base axis (X = 0) however well the planar chain is
//! conditioned, and there damps every joint and loses the null direction. Here each block is
//! judged on its own: the base by |X| (with |m| floored at [`PLANAR_REFERENCE_M2`]), the
//! planar joints by |m| (with |X| floored at [`BASE_REFERENCE_M`]). Where neither floor
//! applies both are `|X| |m|`, as in the generic step; on and near the axis the planar joints
//! still take the exact Newton step toward the target and the least of W along the planar
//! self-motion, while the base's step, which barely moves the tool there, is damped.

use crate::objective::JointTerm;
use crate::planar_kinematics::{PlanarPose, cross2, dot2};
use crate::robot::JointVector;

use super::linalg::{MANIPULABILITY_DAMPING_START, MAX_DAMPING, MIN_COFACTOR_NORM};
use super::step::MIN_SELF_MOTION_CURVATURE;

/// The planar joints' conditioning is judged as if the tool were at least this far from the
/// base axis (metres): `|m| max(|X|, BASE_REFERENCE_M)`.
pub(crate) const BASE_REFERENCE_M: f64 = 0.1;
/// The base joint's conditioning is judged as if the planar null vector were at least this
/// large (m²): `|X| max(|m|, PLANAR_REFERENCE_M2)`.
pub(crate) const PLANAR_REFERENCE_M2: f64 = 0.02;
/// A damped base step still counts as exact when the error across the arm's plane, the only
/// one it corrects, is below this (metres): on the base axis, with the base angle already
/// right, it is rounding.
const BASE_EXACT_ERROR_M: f64 = 1e-12;

/// μ² of the damped pseudo-inverse at a manipulability, as in
/// `linalg::damped_pseudo_inverse`.
#[inline(always)]
fn damping(manipulability: f64) -> f64 {
    if manipulability < MANIPULABILITY_DAMPING_START {
        let r = manipulability / MANIPULABILITY_DAMPING_START;
        MAX_DAMPING * MAX_DAMPING * (1.0 - r * r)
    } else {
        0.0
    }
}

/// A step of [`augmented`] and what it found on the way.
#[derive(Debug, Clone, Copy)]
pub(crate) struct PlanarStep {
    /// The joint change.
    pub dq: JointVector,
    /// The exact Newton step: neither damped nor bounded.
    pub exact: bool,
    /// The planar joints' share of W at q.
    pub w_planar: f64,
    /// `g = nᵀ∇W`, the slope of W along the self-motion.
    pub g: f64,
    /// `h = J_N n`, its curvature.
    pub h: f64,
}

/// The augmented step `Δq = J⁺e + α n` (see [`super::step::augmented`]) for the error
/// `e_arm` given in the arm's frame `(w, u, v)`, with null-space gain λ. `None` where the
/// generic step would fall back to gradient projection (no usable null direction).
// Always inline: its one caller is the Newton loop, where the call costs more than it saves.
#[inline(always)]
pub(crate) fn augmented(
    terms: &[JointTerm; 3],
    q: &JointVector,
    pose: &PlanarPose,
    e_arm: [f64; 3],
    lambda: f64,
) -> Option<PlanarStep> {
    let [p1, p2, p3] = pose.beyond;
    let [l2, l3, l4] = pose.links;
    let x = p1[0];
    // Cofactor null vector of J_p and its derivatives along q3 and q4 (along q2 the whole
    // plane turns and m does not change).
    let (k23, k24, k34) = (cross2(l2, l3), cross2(l2, l4), cross2(l3, l4));
    let (d23, d24, d34) = (dot2(l2, l3), dot2(l2, l4), dot2(l3, l4));
    let m = [k34, -(k24 + k34), k23 + k24];
    let dm = [[0.0, -d24, d23 + d24], [d34, -(d24 + d34), d24]];
    let m2 = m[0] * m[0] + m[1] * m[1] + m[2] * m[2];
    let m_norm = m2.sqrt();
    // |ñ| = |X| |m| is also the manipulability sqrt(det J Jᵀ) (Cauchy-Binet); each block is
    // judged by it with the other block's factor floored (see the module's documentation).
    let planar_manipulability = m_norm * x.abs().max(BASE_REFERENCE_M);
    if planar_manipulability < MIN_COFACTOR_NORM {
        return None;
    }
    let base_manipulability = x.abs() * m_norm.max(PLANAR_REFERENCE_M2);

    // Damped pseudo-inverse, as in `linalg::damped_pseudo_inverse`, block by block.
    let (mu2, mu2_base) = (damping(planar_manipulability), damping(base_manipulability));
    let [e_w, e_u, e_v] = e_arm;
    let damped = mu2 > 0.0 || (mu2_base > 0.0 && e_w.abs() >= BASE_EXACT_ERROR_M);
    let (mu2, mu2_base) = (f64::max(mu2, 1e-14), f64::max(mu2_base, 1e-14));
    let mut dq = JointVector::zeros();
    dq[0] = x * e_w / (x * x + mu2_base);
    // J_p's columns are perp(P_k) = (−P_k.y, P_k.x).
    let a_uu = p1[1] * p1[1] + p2[1] * p2[1] + p3[1] * p3[1] + mu2;
    let a_vv = p1[0] * p1[0] + p2[0] * p2[0] + p3[0] * p3[0] + mu2;
    let a_uv = -(p1[0] * p1[1] + p2[0] * p2[1] + p3[0] * p3[1]);
    let det = a_uu * a_vv - a_uv * a_uv;
    if det != 0.0 {
        let y_u = (a_vv * e_u - a_uv * e_v) / det;
        let y_v = (a_uu * e_v - a_uv * e_u) / det;
        for (k, p) in pose.beyond.iter().enumerate() {
            dq[k + 1] = p[0] * y_v - p[1] * y_u;
        }
    }

    // g = nᵀ∇W with n = (0, m / |m|) (the sign of n cancels in α n), and its gradient J_N.
    let mut grad = [0.0; 3];
    let mut hess = [0.0; 3];
    let mut w_planar = 0.0;
    for k in 0..3 {
        let (w, d1, d2) = terms[k].with_derivatives(q[k + 1]);
        w_planar += w;
        grad[k] = d1;
        hess[k] = d2;
    }
    let raw_g = m[0] * grad[0] + m[1] * grad[1] + m[2] * grad[2];
    let g = raw_g / m_norm;
    let m3 = m2 * m_norm;
    let mut jn = [m[0] * hess[0] / m_norm, 0.0, 0.0];
    for k in 1..3 {
        let d = &dm[k - 1];
        let d_grad = d[0] * grad[0] + d[1] * grad[1] + d[2] * grad[2];
        let m_d = m[0] * d[0] + m[1] * d[1] + m[2] * d[2];
        jn[k] = (d_grad + m[k] * hess[k]) / m_norm - raw_g * m_d / m3;
    }
    let h = (jn[0] * m[0] + jn[1] * m[1] + jn[2] * m[2]) / m_norm;
    let h_eff = h.max(MIN_SELF_MOTION_CURVATURE);
    let alpha_descent = (-lambda * g / h_eff).clamp(-lambda, lambda);
    let coupling = jn[0] * dq[1] + jn[1] * dq[2] + jn[2] * dq[3];
    let alpha = (alpha_descent - coupling / h_eff) / m_norm;
    for k in 0..3 {
        dq[k + 1] += m[k] * alpha;
    }
    Some(PlanarStep {
        dq,
        exact: !damped && h >= MIN_SELF_MOTION_CURVATURE && alpha_descent.abs() < lambda,
        w_planar,
        g,
        h,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Vec3;
    use crate::ik::linalg::{cofactor_null_vector, damped_pseudo_inverse};
    use crate::ik::step::{self, Linearization};
    use crate::robot::Robot;

    #[test]
    fn equals_the_generic_step() {
        let robot = Robot::paper_arm();
        let s = *robot.planar_exact().expect("exact");
        let mut next = crate::test_rng::uniform(3u64);
        let mut compared = 0;
        for _ in 0..2000 {
            let mut q = JointVector::zeros();
            for i in 0..4 {
                q[i] = robot.min()[i] + (robot.max()[i] - robot.min()[i]) * next();
            }
            let dp = Vec3::new(next() - 0.5, next() - 0.5, next() - 0.5) * 0.02;
            let pose = PlanarPose::new(&s, &q);
            let target = pose.tool_position(&s) + dp;
            let e_arm = pose.error_in_arm_frame(&s, &target);
            let lin = Linearization::new(&robot, &q);
            let generic = step::augmented(&robot, &q, &lin, &dp, Some(1.0));
            // Where the generic step damps, the blocks' own damping differs from it when the
            // tool is near the base axis or the planar chain near a singularity.
            let (_, damped) = damped_pseudo_inverse(&lin.j);
            let x = pose.beyond[0][0].abs();
            let cofactor = cofactor_null_vector(&columns(&lin));
            let m = cofactor.iter().map(|v| v * v).sum::<f64>().sqrt() / x;
            if damped && (x < BASE_REFERENCE_M || m < PLANAR_REFERENCE_M2) {
                continue;
            }
            let terms = [1, 2, 3].map(|i| JointTerm::new(&robot, i));
            let Some(PlanarStep { dq: fast, .. }) = augmented(&terms, &q, &pose, e_arm, 1.0) else {
                continue;
            };
            compared += 1;
            let scale = 1.0 + generic.dq.amax();
            assert!(
                (fast - generic.dq).amax() < 1e-8 * scale,
                "q={q:?}\nfast    {fast:?}\ngeneric {:?}",
                generic.dq
            );
        }
        assert!(compared > 1800, "{compared}");
    }

    fn columns(lin: &Linearization) -> [Vec3; 4] {
        [0, 1, 2, 3].map(|i| lin.j.column(i).into_owned())
    }

    /// With the tool on the base axis (X = 0) the generic step has no null direction (its
    /// cofactor vector is X (0, m)) and damps every joint; the planar joints' Newton step
    /// does not depend on X: it stays exact, leaves the base alone, and converges
    /// quadratically to the target and to the least of W along the planar self-motion.
    #[test]
    fn on_the_base_axis_the_planar_joints_take_the_newton_step() {
        let robot = Robot::paper_arm();
        let s = *robot.planar_exact().expect("exact");
        let terms = [1, 2, 3].map(|i| JointTerm::new(&robot, i));
        // The least W on the axis at one height, then a target 1 cm above it.
        let below = Vec3::new(0.0, 0.0, 0.55);
        let found = robot
            .solve_ik(
                &below,
                &crate::ik::IkOptions::new(crate::ik::IkMethod::Augmented),
            )
            .expect("finite");
        assert!(found.converged, "{found:?}");
        let q0 = found.q;
        let pose = PlanarPose::new(&s, &q0);
        assert!(pose.beyond[0][0].abs() < 1e-9, "{:?}", pose.beyond[0]);
        let on_axis = pose.tool_position(&s);
        let target = below + Vec3::new(0.0, 0.0, 0.01);
        let lin = Linearization::new(&robot, &q0);
        let generic = step::augmented(&robot, &q0, &lin, &(target - on_axis), Some(1.0));
        assert_eq!(generic.kind, step::StepKind::Damped);
        let (mut q, mut pose) = (q0, pose);
        let mut errors = Vec::new();
        for _ in 0..6 {
            let e_arm = pose.error_in_arm_frame(&s, &target);
            let st = augmented(&terms, &q, &pose, e_arm, 1.0).expect("planar chain regular");
            assert_eq!(st.dq[0], 0.0, "the base moved: {:?}", st.dq);
            errors.push((
                dot2([e_arm[1], e_arm[2]], [e_arm[1], e_arm[2]]).sqrt(),
                st.g,
            ));
            assert!(st.exact, "{st:?}");
            q += st.dq;
            pose = PlanarPose::new(&s, &q);
        }
        let (e_last, g_last) = errors[errors.len() - 1];
        assert!(e_last < 1e-12 && g_last.abs() < 1e-9, "{errors:?}");
        // Quadratic: once the residual [e / 1 m; g] is below 1e-3, each is at most about the
        // square of the one before (down to rounding).
        let residual = |(e, g): (f64, f64)| e.max(g.abs());
        for pair in errors.windows(2) {
            let (before, after) = (residual(pair[0]), residual(pair[1]));
            if before < 1e-3 && after > 1e-12 {
                assert!(after < 10.0 * before * before, "{errors:?}");
            }
        }
    }
}
