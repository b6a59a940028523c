//! Small fixed-size linear algebra for the IK steps: damped pseudo-inverse, the null vector
//! of a 3×4 Jacobian and the null-space constraint of the augmented Jacobian.

use nalgebra::{Matrix3, SMatrix};

use crate::Vec3;
use crate::kinematics::{Chain, Jacobian, jacobian_derivative, jacobian_directional_derivative};
use crate::robot::{JointVector, MAX_JOINTS};

/// Pseudo-inverse of a padded Jacobian.
pub type PseudoInverse = SMatrix<f64, MAX_JOINTS, 3>;

/// Below this manipulability (m³ scale for metre-sized arms) the pseudo-inverse is damped.
pub const MANIPULABILITY_DAMPING_START: f64 = 2e-3;
/// Largest damping factor μ (metres), reached at a singularity.
pub const MAX_DAMPING: f64 = 0.03;

/// `Jᵀ (J Jᵀ + μ² I)⁻¹` with μ growing smoothly as the manipulability falls (Nakamura's
/// damped least squares). Returns the inverse and whether damping was active.
pub fn damped_pseudo_inverse(j: &Jacobian) -> (PseudoInverse, bool) {
    let jjt: Matrix3<f64> = j * j.transpose();
    let m = jjt.determinant().max(0.0).sqrt();
    let mut mu2 = 0.0;
    if m < MANIPULABILITY_DAMPING_START {
        let r = m / MANIPULABILITY_DAMPING_START;
        mu2 = MAX_DAMPING * MAX_DAMPING * (1.0 - r * r);
    }
    fixed_damping_pseudo_inverse(j, &jjt, mu2)
}

/// `Jᵀ (J Jᵀ + μ² I)⁻¹` with a given μ² (a tiny floor keeps it finite at rank loss).
pub fn fixed_damping_pseudo_inverse(
    j: &Jacobian,
    jjt: &Matrix3<f64>,
    mu2: f64,
) -> (PseudoInverse, bool) {
    let reg = jjt + Matrix3::identity() * mu2.max(1e-14);
    let inv = reg.try_inverse().unwrap_or_else(Matrix3::zeros);
    (j.transpose() * inv, mu2 > 0.0)
}

#[inline]
fn det3(a: &Vec3, b: &Vec3, c: &Vec3) -> f64 {
    a.dot(&b.cross(c))
}

/// The cofactor null vector of a 3×4 Jacobian: `ñ_i = (−1)^i det(J without column i)`.
/// `J ñ = 0`, `|ñ|` vanishes exactly at a singularity, and ñ is a smooth (polynomial)
/// function of J, so its direction does not flip between nearby configurations.
pub fn cofactor_null_vector(c: &[Vec3; 4]) -> [f64; 4] {
    [
        det3(&c[1], &c[2], &c[3]),
        -det3(&c[0], &c[2], &c[3]),
        det3(&c[0], &c[1], &c[3]),
        -det3(&c[0], &c[1], &c[2]),
    ]
}

fn columns4(j: &Jacobian) -> [Vec3; 4] {
    [
        j.column(0).into_owned(),
        j.column(1).into_owned(),
        j.column(2).into_owned(),
        j.column(3).into_owned(),
    ]
}

/// The extra row of the augmented Jacobian for a 4-joint arm: the constraint
/// `g(q) = nᵀ∇W` (zero when W is stationary along the self-motion) and its gradient
/// `J_N = ∂g/∂q`, with n the unit null vector of J.
#[derive(Debug, Clone, Copy)]
pub struct NullSpaceConstraint {
    /// Unit null vector of J.
    pub n: JointVector,
    /// `|ñ|`, the size of the cofactor vector (zero at a singularity).
    pub cofactor_norm: f64,
    /// `g = nᵀ ∇W`.
    pub g: f64,
    /// `J_N = ∂g/∂q`, the last row of J_a.
    pub jn: JointVector,
}

/// Below this |ñ| the null direction is not trusted (a kinematic singularity).
pub const MIN_COFACTOR_NORM: f64 = 1e-9;

/// Computes the constraint row for a 4-joint arm; `None` at a kinematic singularity or for
/// another joint count.
pub fn null_space_constraint(
    chain: &Chain,
    j: &Jacobian,
    grad: &JointVector,
    hess_diag: &JointVector,
) -> Option<NullSpaceConstraint> {
    if chain.dof != 4 {
        return None;
    }
    let cols = columns4(j);
    let nt = cofactor_null_vector(&cols);
    let norm2: f64 = nt.iter().map(|x| x * x).sum();
    let norm = norm2.sqrt();
    if norm < MIN_COFACTOR_NORM {
        return None;
    }
    let raw_g: f64 = (0..4).map(|i| nt[i] * grad[i]).sum();
    let g = raw_g / norm;
    let mut jn = JointVector::zeros();
    for k in 0..4 {
        let dj = jacobian_derivative(chain, j, k);
        let dc = columns4(&dj);
        // ∂ñ/∂q_k by the product rule on each 3×3 determinant.
        let d = |a: usize, b: usize, c: usize| {
            det3(&dc[a], &cols[b], &cols[c])
                + det3(&cols[a], &dc[b], &cols[c])
                + det3(&cols[a], &cols[b], &dc[c])
        };
        let dnt = [d(1, 2, 3), -d(0, 2, 3), d(0, 1, 3), -d(0, 1, 2)];
        let dnt_grad: f64 = (0..4).map(|i| dnt[i] * grad[i]).sum();
        let nt_dnt: f64 = (0..4).map(|i| nt[i] * dnt[i]).sum();
        // g = ñᵀ∇W / |ñ|; ∇W depends on q_k only through its own entry (W is separable).
        jn[k] = (dnt_grad + nt[k] * hess_diag[k]) / norm - raw_g * nt_dnt / (norm2 * norm);
    }
    let mut n = JointVector::zeros();
    for i in 0..4 {
        n[i] = nt[i] / norm;
    }
    Some(NullSpaceConstraint {
        n,
        cofactor_norm: norm,
        g,
        jn,
    })
}

/// `(I − J⁺J) v` for a padded Jacobian, using a given pseudo-inverse.
pub fn project_null(
    j: &Jacobian,
    pinv: &PseudoInverse,
    v: &JointVector,
    dof: usize,
) -> JointVector {
    let mut out = v - pinv * (j * v);
    for i in dof..MAX_JOINTS {
        out[i] = 0.0;
    }
    out
}

/// The null-space constraint of a 4-joint arm without its full gradient row: enough to take
/// augmented steps, which need `J_N` only along two directions ([`NullSpaceProbe::jn_dot`]).
#[derive(Debug, Clone, Copy)]
pub struct NullSpaceProbe {
    /// Unit null vector of J.
    pub n: JointVector,
    /// `g = nᵀ ∇W`.
    pub g: f64,
    cols: [Vec3; 4],
    nt: [f64; 4],
    norm: f64,
    raw_g: f64,
}

impl NullSpaceProbe {
    /// Sets up the probe; `None` at a kinematic singularity or for another joint count.
    pub fn new(chain: &Chain, j: &Jacobian, grad: &JointVector) -> Option<Self> {
        if chain.dof != 4 {
            return None;
        }
        let cols = columns4(j);
        let nt = cofactor_null_vector(&cols);
        let norm = nt.iter().map(|x| x * x).sum::<f64>().sqrt();
        if norm < MIN_COFACTOR_NORM {
            return None;
        }
        let raw_g: f64 = (0..4).map(|i| nt[i] * grad[i]).sum();
        let mut n = JointVector::zeros();
        for i in 0..4 {
            n[i] = nt[i] / norm;
        }
        Some(Self {
            n,
            g: raw_g / norm,
            cols,
            nt,
            norm,
            raw_g,
        })
    }

    /// `J_N · v`, the derivative of g along v.
    pub fn jn_dot(
        &self,
        chain: &Chain,
        j: &Jacobian,
        grad: &JointVector,
        hess_diag: &JointVector,
        v: &JointVector,
    ) -> f64 {
        let dj = jacobian_directional_derivative(chain, j, v);
        let dc = columns4(&dj);
        let c = &self.cols;
        let d = |a: usize, b: usize, e: usize| {
            det3(&dc[a], &c[b], &c[e]) + det3(&c[a], &dc[b], &c[e]) + det3(&c[a], &c[b], &dc[e])
        };
        let dnt = [d(1, 2, 3), -d(0, 2, 3), d(0, 1, 3), -d(0, 1, 2)];
        let mut dnt_grad = 0.0;
        let mut nt_dnt = 0.0;
        let mut hess_term = 0.0;
        for i in 0..4 {
            dnt_grad += dnt[i] * grad[i];
            nt_dnt += self.nt[i] * dnt[i];
            hess_term += self.nt[i] * hess_diag[i] * v[i];
        }
        (dnt_grad + hess_term) / self.norm
            - self.raw_g * nt_dnt / (self.norm * self.norm * self.norm)
    }
}
