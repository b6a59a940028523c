//! Forward kinematics (eq. 1-3 for the paper's arm) and the analytic position Jacobian, for
//! any serial chain of revolute and prismatic joints ([`crate::robot::model`]).

use nalgebra::{Isometry3, Matrix3, Rotation3, SMatrix, Translation3, UnitQuaternion, Vector3};

use crate::Vec3;
use crate::robot::{JointVector, MAX_JOINTS, Robot, Transform};

/// The position Jacobian ∂p/∂q, padded with zero columns past the robot's joint count.
pub type Jacobian = SMatrix<f64, 3, MAX_JOINTS>;

/// The chain at one configuration: every joint's axis and a point on it, and the tool point.
/// All in the base frame. Computed once per configuration, then shared by the Jacobian and
/// its derivatives.
#[derive(Debug, Clone, Copy)]
pub struct Chain {
    /// Number of joints.
    pub dof: usize,
    /// Unit z axis of each joint frame: the axis it turns about or slides along.
    pub axes: [Vec3; MAX_JOINTS],
    /// Origin of each joint frame (moved by the joint).
    pub origins: [Vec3; MAX_JOINTS],
    /// True for a prismatic joint.
    pub prismatic: [bool; MAX_JOINTS],
    /// Tool point.
    pub tool_position: Vec3,
    /// The tool frame's orientation, `base_from_tool`.
    pub tool_rotation: Matrix3<f64>,
}

impl Chain {
    /// How point `p` moves per unit of joint i: `z_i × (p − o_i)` for a rotation, `z_i`
    /// for a slide.
    #[inline]
    pub fn point_velocity(&self, i: usize, p: &Vec3) -> Vec3 {
        if self.prismatic[i] {
            self.axes[i]
        } else {
            self.axes[i].cross(&(p - self.origins[i]))
        }
    }

    /// The axis joint i turns the chain beyond it about: `z_i`, or zero for a slide (which
    /// turns nothing).
    #[inline]
    pub fn turning_axis(&self, i: usize) -> Vec3 {
        if self.prismatic[i] {
            Vec3::zeros()
        } else {
            self.axes[i]
        }
    }
}

/// `m · Rot_z(q)` from q's cosine and sine: m's x and y columns turn, z stays.
#[inline]
pub(crate) fn times_rot_z(m: &Matrix3<f64>, c: f64, s: f64) -> Matrix3<f64> {
    let (x, y): (Vec3, Vec3) = (m.column(0).into_owned(), m.column(1).into_owned());
    let mut out = *m;
    out.set_column(0, &(x * c + y * s));
    out.set_column(1, &(y * c - x * s));
    out
}

impl Robot {
    /// Walks the chain, calling `visit(i, rotation, origin)` for each joint frame (moved by
    /// its joint) and once more (with `i == dof`) for the tool frame.
    #[inline]
    fn walk(&self, q: &JointVector, mut visit: impl FnMut(usize, &Matrix3<f64>, &Vec3)) {
        let mut r = Matrix3::identity();
        let mut p = Vec3::zeros();
        let prismatic = self.prismatic_mask();
        for (i, link) in self.links().iter().enumerate() {
            if link.shifts {
                p += r * link.translation;
            }
            if link.turns {
                r *= link.rotation;
            }
            if prismatic[i] {
                p += r.column(2) * q[i];
            } else {
                let (s, c) = q[i].sin_cos();
                r = times_rot_z(&r, c, s);
            }
            visit(i, &r, &p);
        }
        let tool = self.tool_link();
        if tool.shifts {
            p += r * tool.translation;
        }
        if tool.turns {
            r *= tool.rotation;
        }
        visit(self.dof(), &r, &p);
    }

    /// Walks the chain at `q`. Allocation-free.
    pub fn chain(&self, q: &JointVector) -> Chain {
        let mut chain = Chain {
            dof: self.dof(),
            axes: [Vec3::zeros(); MAX_JOINTS],
            origins: [Vec3::zeros(); MAX_JOINTS],
            prismatic: *self.prismatic_mask(),
            tool_position: Vec3::zeros(),
            tool_rotation: Matrix3::identity(),
        };
        let dof = self.dof();
        self.walk(q, |i, r, p| {
            if i < dof {
                chain.axes[i] = r.column(2).into_owned();
                chain.origins[i] = *p;
            } else {
                chain.tool_position = *p;
                chain.tool_rotation = *r;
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

    /// The tool frame in the base frame, `base_from_tool`. Allocation-free.
    pub fn tool_pose(&self, q: &JointVector) -> Transform {
        let chain = self.chain(q);
        Transform::from_parts(
            Translation3::from(chain.tool_position),
            Rotation3::from_matrix_unchecked(chain.tool_rotation),
        )
    }

    /// The analytic position Jacobian: column i is `z_i × (p_tool − o_i)` (`z_i` for a
    /// prismatic joint).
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
/// point) for the joint motion `dq`, to first order: `|Σ_i z_i × (p_k − o_i) dq_i|` over the
/// joints before point k for a turn, and `z_i dq_i` for a slide, of the joints up to and
/// including k (an origin moves with its own slide). Per second for a joint velocity, per
/// step for a joint step. Allocation-free, one cross product a joint.
pub fn fastest_point_speed(chain: &Chain, dq: &JointVector) -> f64 {
    // Outward from the base: `v` is origin k's velocity from the joints before it, `omega`
    // their turn; origin k + 1 moves as origin k plus `omega × (o_{k+1} − o_k)`.
    let n = chain.dof;
    let mut fastest: f64 = 0.0;
    let mut v = Vec3::zeros();
    let mut omega = Vec3::zeros();
    for k in 0..n {
        if chain.prismatic[k] {
            v += chain.axes[k] * dq[k];
        } else {
            omega += chain.axes[k] * dq[k];
        }
        if k > 0 {
            fastest = fastest.max(v.norm());
        }
        let next = if k + 1 == n {
            chain.tool_position
        } else {
            chain.origins[k + 1]
        };
        v += omega.cross(&(next - chain.origins[k]));
    }
    fastest.max(v.norm())
}

/// The position Jacobian of a walked chain.
pub fn jacobian_of(chain: &Chain) -> Jacobian {
    let mut j = Jacobian::zeros();
    for i in 0..chain.dof {
        j.set_column(i, &chain.point_velocity(i, &chain.tool_position));
    }
    j
}

/// The derivative of the Jacobian along joint k: `∂J_i/∂q_k = w_k × J_i` for k ≤ i and
/// `w_i × J_k` for k > i, with `w` the turning axes ([`Chain::turning_axis`]: a prismatic
/// joint turns nothing, and a slide's column, its axis, moves only with the joints before
/// it).
pub fn jacobian_derivative(chain: &Chain, j: &Jacobian, k: usize) -> Jacobian {
    let mut dj = Jacobian::zeros();
    let jk: Vector3<f64> = j.column(k).into_owned();
    for i in 0..chain.dof {
        let ji: Vector3<f64> = j.column(i).into_owned();
        let col = if k <= i {
            chain.turning_axis(k).cross(&ji)
        } else {
            chain.turning_axis(i).cross(&jk)
        };
        dj.set_column(i, &col);
    }
    dj
}

/// The derivative of the Jacobian along a joint-space direction v, `Σ_k v_k ∂J/∂q_k`:
/// column i is `(Σ_{k≤i} v_k w_k) × J_i + w_i × (Σ_{k>i} v_k J_k)`, `w` the turning axes.
/// O(n) cross products.
pub fn jacobian_directional_derivative(chain: &Chain, j: &Jacobian, v: &JointVector) -> Jacobian {
    let mut dj = Jacobian::zeros();
    let mut prefix = Vec3::zeros();
    let mut suffix: Vec3 = j * v;
    for i in 0..chain.dof {
        let ji: Vec3 = j.column(i).into_owned();
        let w = chain.turning_axis(i);
        prefix += w * v[i];
        suffix -= ji * v[i];
        dj.set_column(i, &(prefix.cross(&ji) + w.cross(&suffix)));
    }
    dj
}

/// Manipulability `sqrt(det(J Jᵀ))`: zero at a kinematic singularity.
pub fn manipulability(j: &Jacobian) -> f64 {
    (j * j.transpose()).determinant().max(0.0).sqrt()
}
