//! Forward kinematics (eq. 1-3) and the analytic position Jacobian, for any serial revolute
//! chain in modified D-H form.

use nalgebra::{Isometry3, Matrix3, SMatrix, Translation3, UnitQuaternion, Vector3};

use crate::Vec3;
use crate::robot::{DhRow, JointVector, MAX_JOINTS, Robot};

/// The position Jacobian ∂p/∂q, padded with zero columns past the robot's joint count.
pub type Jacobian = SMatrix<f64, 3, MAX_JOINTS>;

/// The chain at one configuration: every joint's axis and a point on it, and the tool point.
/// All in the base frame. Computed once per configuration, then shared by the Jacobian and
/// its derivatives.
#[derive(Debug, Clone, Copy)]
pub struct Chain {
    /// Number of joints.
    pub dof: usize,
    /// Unit z axis of each joint frame.
    pub axes: [Vec3; MAX_JOINTS],
    /// Origin of each joint frame.
    pub origins: [Vec3; MAX_JOINTS],
    /// Tool point.
    pub tool_position: Vec3,
}

/// `Rot_x(alpha) · Rot_z(theta)`, the rotation part of eq. (1).
#[inline]
fn row_rotation(row: &DhRow, theta: f64) -> Matrix3<f64> {
    let (s, c) = theta.sin_cos();
    let (ca, sa) = (row.cos_alpha, row.sin_alpha);
    Matrix3::new(c, -s, 0.0, s * ca, c * ca, -sa, s * sa, c * sa, ca)
}

impl Robot {
    /// Walks the chain, calling `visit(i, rotation, origin)` for each joint frame and once
    /// more (with `i == dof`) for the tool frame.
    #[inline]
    fn walk(&self, q: &JointVector, mut visit: impl FnMut(usize, &Matrix3<f64>, &Vec3)) {
        let mut r = Matrix3::identity();
        let mut p = Vec3::zeros();
        for (i, row) in self.rows().iter().enumerate() {
            // p_i = p_{i-1} + R_{i-1} (a, 0, 0) + R_i (0, 0, d)
            p += r.column(0) * row.a;
            r *= row_rotation(row, q[i] + row.theta_offset);
            p += r.column(2) * row.d;
            visit(i, &r, &p);
        }
        let (tool, tool_rotation) = self.tool_row();
        p += r.column(0) * tool.a;
        r *= tool_rotation;
        p += r.column(2) * tool.d;
        visit(self.dof(), &r, &p);
    }

    /// Walks the chain at `q`. Allocation-free.
    pub fn chain(&self, q: &JointVector) -> Chain {
        let mut chain = Chain {
            dof: self.dof(),
            axes: [Vec3::zeros(); MAX_JOINTS],
            origins: [Vec3::zeros(); MAX_JOINTS],
            tool_position: Vec3::zeros(),
        };
        let dof = self.dof();
        self.walk(q, |i, r, p| {
            if i < dof {
                chain.axes[i] = r.column(2).into_owned();
                chain.origins[i] = *p;
            } else {
                chain.tool_position = *p;
            }
        });
        chain
    }

    /// Forward kinematics: the tool point in the base frame (eq. 3 for the paper's arm).
    ///
    /// # Examples
    /// ```
    /// let robot = dragteach_core::Robot::paper_arm();
    /// let mut q = robot.home();
    /// q.fill(0.0);
    /// // Stretched horizontally: l2 + l3 + l4 along x, at the shoulder height l1.
    /// let p = robot.fk(&q);
    /// assert!((p - nalgebra::Vector3::new(0.8, 0.0, 0.3)).norm() < 1e-12);
    /// ```
    pub fn fk(&self, q: &JointVector) -> Vec3 {
        let mut tool = Vec3::zeros();
        let dof = self.dof();
        self.walk(q, |i, _, p| {
            if i == dof {
                tool = *p;
            }
        });
        tool
    }

    /// The orientation of the tool frame in the base frame, `base_from_tool`: a force
    /// measured by a sensor on the tool is `base_from_tool * force_in_tool` in the base frame.
    /// Allocation-free.
    pub fn tool_rotation(&self, q: &JointVector) -> Matrix3<f64> {
        let mut tool = Matrix3::identity();
        let dof = self.dof();
        self.walk(q, |i, r, _| {
            if i == dof {
                tool = *r;
            }
        });
        tool
    }

    /// The analytic position Jacobian: column i is `z_i × (p_tool − o_i)`.
    pub fn jacobian(&self, q: &JointVector) -> Jacobian {
        jacobian_of(&self.chain(q))
    }

    /// The pose of every joint frame and of the tool, base first (for drawing the arm).
    pub fn frames(&self, q: &JointVector) -> Vec<Isometry3<f64>> {
        let mut frames = Vec::with_capacity(self.dof() + 1);
        self.walk(q, |_, r, p| {
            let rot = nalgebra::Rotation3::from_matrix_unchecked(*r);
            frames.push(Isometry3::from_parts(
                Translation3::from(*p),
                UnitQuaternion::from_rotation_matrix(&rot),
            ));
        });
        frames
    }
}

/// How fast the fastest watched point moves (every joint origin past the first, and the tool
/// point) for the joint motion `dq`, to first order: `|Σ_{i<k} z_i × (p_k − o_i) dq_i|` for
/// point k. Per second for a joint velocity, per step for a joint step.
pub fn fastest_point_speed(chain: &Chain, dq: &JointVector) -> f64 {
    let n = chain.dof;
    let mut fastest: f64 = 0.0;
    for k in 1..=n {
        let p = if k == n {
            chain.tool_position
        } else {
            chain.origins[k]
        };
        let mut v = Vec3::zeros();
        for i in 0..k {
            v += chain.axes[i].cross(&(p - chain.origins[i])) * dq[i];
        }
        fastest = fastest.max(v.norm());
    }
    fastest
}

/// The position Jacobian of a walked chain.
pub fn jacobian_of(chain: &Chain) -> Jacobian {
    let mut j = Jacobian::zeros();
    for i in 0..chain.dof {
        let col = chain.axes[i].cross(&(chain.tool_position - chain.origins[i]));
        j.set_column(i, &col);
    }
    j
}

/// The derivative of the Jacobian along joint k: `∂J_i/∂q_k = z_k × J_i` for k ≤ i and
/// `z_i × J_k` for k > i.
pub fn jacobian_derivative(chain: &Chain, j: &Jacobian, k: usize) -> Jacobian {
    let mut dj = Jacobian::zeros();
    let jk: Vector3<f64> = j.column(k).into_owned();
    for i in 0..chain.dof {
        let ji: Vector3<f64> = j.column(i).into_owned();
        let col = if k <= i {
            chain.axes[k].cross(&ji)
        } else {
            chain.axes[i].cross(&jk)
        };
        dj.set_column(i, &col);
    }
    dj
}

/// The derivative of the Jacobian along a joint-space direction v, `Σ_k v_k ∂J/∂q_k`:
/// column i is `(Σ_{k≤i} v_k z_k) × J_i + z_i × (Σ_{k>i} v_k J_k)`. O(n) cross products.
pub fn jacobian_directional_derivative(chain: &Chain, j: &Jacobian, v: &JointVector) -> Jacobian {
    let mut dj = Jacobian::zeros();
    let mut prefix = Vec3::zeros();
    let mut suffix: Vec3 = j * v;
    for i in 0..chain.dof {
        let ji: Vec3 = j.column(i).into_owned();
        prefix += chain.axes[i] * v[i];
        suffix -= ji * v[i];
        dj.set_column(i, &(prefix.cross(&ji) + chain.axes[i].cross(&suffix)));
    }
    dj
}

/// Manipulability `sqrt(det(J Jᵀ))`: zero at a kinematic singularity.
pub fn manipulability(j: &Jacobian) -> f64 {
    (j * j.transpose()).determinant().max(0.0).sqrt()
}
