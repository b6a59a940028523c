//! The augmented step's self-motion for any redundancy: the per-tick form of the
//! generalized augmented Jacobian of [`crate::ik::pose`].
//!
//! With `m` task equations and `n > m` joints, the self-motion is spanned by the columns of
//! `N = [−J_A⁻¹ J_B; I_r]` (the split of [`crate::ik::pose`]: smooth, no sign to flip), and
//! W is stationary on the self-motion manifold where `h = Nᵀ∇W = 0` (`r = n − m` equations,
//! the paper's one extra row for `r = 1`). The augmented system
//!
//! ```text
//! [ J        ] Δq = [ ΔP     ]
//! [ ∂h/∂q    ]      [ −λ h   ]
//! ```
//!
//! is solved as `Δq = J⁺ΔP + N α` with `(∂h/∂q · N) α = −λ h − ∂h/∂q · J⁺ΔP`: the rows
//! `∂h/∂q` are needed only along the `r` columns of N and along `J⁺ΔP`. Each is exact and
//! needs no chain walk: with `y = J_A⁻ᵀ ∇W_A` (so `h = ∇W_B − J_Bᵀ y`) and the derivative of
//! the task Jacobian along v (`dJ`, O(n) cross products), `dh = H_B v_B − dJ_Bᵀ y − J_Bᵀ dy`,
//! `dy = J_A⁻ᵀ (H_A v_A − dJ_Aᵀ y)`, H the (diagonal) Hessian of W. Where `M = ∂h/∂q · N` is singular or not positive
//! definite (an algorithmic singularity, or W concave along the self-motion) it is replaced
//! by [`crate::ik::step::MIN_SELF_MOTION_CURVATURE`]·I, a bounded descent, as the paper's arm
//! does; each entry of the descent part is held to λ (its trust region).

use nalgebra::SMatrix;

use crate::Vec3;
#[cfg(test)]
use crate::ik::pose::null_gradient;
use crate::ik::pose::{Rows, split};
use crate::ik::step::MIN_SELF_MOTION_CURVATURE;
use crate::ik::task::TaskJacobian;
use crate::kinematics::{Chain, jacobian_directional_derivative, jacobian_of};
use crate::objective;
use crate::robot::{JointVector, MAX_JOINTS, Robot};

/// The most free joints handled (the redundancy of an 8-joint arm in the position task).
const MAX_FREE: usize = MAX_JOINTS;

type Small = SMatrix<f64, MAX_FREE, MAX_FREE>;

/// The task Jacobian of a walked chain with `m` rows: the position's, then for `m = 6` the
/// angular velocity's.
pub fn task_jacobian(chain: &Chain, m: usize) -> TaskJacobian {
    let mut j = TaskJacobian::zeros();
    j.fixed_rows_mut::<3>(0).copy_from(&jacobian_of(chain));
    if m == 6 {
        for i in 0..chain.dof {
            j.fixed_view_mut::<3, 1>(3, i)
                .copy_from(&chain.turning_axis(i));
        }
    }
    j
}

/// The derivative of the task Jacobian along v: the position rows'
/// ([`jacobian_directional_derivative`]), and for `m = 6` the angular rows', column i
/// `(Σ_{k≤i} v_k w_k) × w_i`, `w` the turning axes.
fn task_jacobian_derivative(
    chain: &Chain,
    j: &TaskJacobian,
    m: usize,
    v: &JointVector,
) -> TaskJacobian {
    let position = j.fixed_rows::<3>(0).into_owned();
    let mut dj = TaskJacobian::zeros();
    dj.fixed_rows_mut::<3>(0)
        .copy_from(&jacobian_directional_derivative(chain, &position, v));
    if m == 6 {
        let mut prefix = Vec3::zeros();
        for i in 0..chain.dof {
            let w = chain.turning_axis(i);
            prefix += w * v[i];
            dj.fixed_view_mut::<3, 1>(3, i).copy_from(&prefix.cross(&w));
        }
    }
    dj
}

/// The split of the joints the last step used, kept from one tick to the next: whichever
/// split is taken, `Nᵀ∇W = 0` is the same set and the Newton step the same, so a split is
/// kept while its `J_A` stays well conditioned (its LU's smallest pivot at least
/// [`SPLIT_KEPT_PIVOT`] of its largest), and chosen afresh (Gram-Schmidt with column
/// pivoting) when not, or when the task's dimension changed.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct JointSplit(Option<(usize, [bool; MAX_JOINTS])>);

/// A kept split's `J_A` is chosen afresh below this ratio of its LU's pivots.
pub const SPLIT_KEPT_PIVOT: f64 = 0.05;

/// The split and the factors at one configuration: what h and its derivatives need.
struct Split {
    m: usize,
    r: usize,
    j: TaskJacobian,
    hess: JointVector,
    /// The dependent joints, in the order of J_A's columns.
    rows_of: [usize; 6],
    /// The free joints, in order.
    free: [usize; MAX_FREE],
    lu: nalgebra::LU<f64, nalgebra::U6, nalgebra::U6>,
    /// Its factors, for the transposed solves: `P·J_A = L·U`.
    l: SMatrix<f64, 6, 6>,
    u: SMatrix<f64, 6, 6>,
    /// `J_A⁻ᵀ ∇W_A`.
    y: nalgebra::Vector6<f64>,
    /// `h = Nᵀ∇W`.
    h: Rows,
}

impl Split {
    /// `None` where J_A cannot be inverted.
    fn at(
        robot: &Robot,
        m: usize,
        q: &JointVector,
        chain: &Chain,
        kept: &mut JointSplit,
    ) -> Option<Self> {
        let n = robot.dof();
        let j = task_jacobian(chain, m);
        if let Some((task_m, dependent)) = kept.0
            && task_m == m
            && let Some(s) = Self::with(robot, m, q, j, dependent)
                .filter(|s| s.pivot_ratio() >= SPLIT_KEPT_PIVOT)
        {
            return Some(s);
        }
        let dependent = split(&j, m, n);
        kept.0 = Some((m, dependent));
        Self::with(robot, m, q, j, dependent)
    }

    /// The smallest pivot of J_A's LU over its largest.
    fn pivot_ratio(&self) -> f64 {
        let u = self.lu.u();
        let (mut lo, mut hi) = (f64::INFINITY, 0.0_f64);
        for i in 0..self.m {
            let d = u[(i, i)].abs();
            lo = lo.min(d);
            hi = hi.max(d);
        }
        if hi > 0.0 { lo / hi } else { 0.0 }
    }

    fn with(
        robot: &Robot,
        m: usize,
        q: &JointVector,
        j: TaskJacobian,
        dependent: [bool; MAX_JOINTS],
    ) -> Option<Self> {
        let n = robot.dof();
        let r = n - m;
        let (_, grad, hess) = objective::w_with_derivatives(robot, q);
        let mut ja = SMatrix::<f64, 6, 6>::identity();
        let mut rows_of = [0usize; 6];
        let mut free = [0usize; MAX_FREE];
        let (mut a, mut b) = (0, 0);
        for c in 0..n {
            if dependent[c] {
                for row in 0..m {
                    ja[(row, a)] = j[(row, c)];
                }
                rows_of[a] = c;
                a += 1;
            } else {
                free[b] = c;
                b += 1;
            }
        }
        let lu = ja.lu();
        let mut split = Self {
            m,
            r,
            j,
            hess,
            rows_of,
            free,
            l: lu.l(),
            u: lu.u(),
            lu,
            y: nalgebra::Vector6::zeros(),
            h: Rows::zeros(),
        };
        let mut ga = nalgebra::Vector6::zeros();
        for (i, &c) in rows_of.iter().enumerate().take(m) {
            ga[i] = grad[c];
        }
        split.y = split.solve_transposed(&ga)?;
        for k in 0..r {
            split.h[k] = grad[free[k]] - split.dot(&split.j, free[k], &split.y);
        }
        Some(split)
    }

    /// `J_A⁻ᵀ b` from the LU of J_A: `J_Aᵀ = Uᵀ Lᵀ P`, so `Uᵀ z = b`, `Lᵀ w = z`, `y = P⁻¹ w`.
    fn solve_transposed(&self, b: &nalgebra::Vector6<f64>) -> Option<nalgebra::Vector6<f64>> {
        let z = self.u.tr_solve_upper_triangular(b)?;
        let mut w = self.l.tr_solve_lower_triangular(&z)?;
        self.lu.p().inv_permute_rows(&mut w);
        w.iter().all(|v| v.is_finite()).then_some(w)
    }

    /// `Σ_rows mat[row, c]·v[row]` over the task's rows.
    fn dot(&self, mat: &TaskJacobian, c: usize, v: &nalgebra::Vector6<f64>) -> f64 {
        (0..self.m).map(|row| mat[(row, c)] * v[row]).sum()
    }

    /// N's columns: for free joint c, `e_c − (J_A⁻¹ J_c)` on the dependent rows.
    fn basis(&self) -> Option<[JointVector; MAX_FREE]> {
        let mut basis = [JointVector::zeros(); MAX_FREE];
        for (k, column) in basis.iter_mut().enumerate().take(self.r) {
            let c = self.free[k];
            let mut jc = nalgebra::Vector6::zeros();
            for row in 0..self.m {
                jc[row] = self.j[(row, c)];
            }
            let x = self.lu.solve(&jc)?;
            column[c] = 1.0;
            for (i, &joint) in self.rows_of.iter().enumerate().take(self.m) {
                column[joint] = -x[i];
            }
            if !column.iter().all(|v| v.is_finite()) {
                return None;
            }
        }
        Some(basis)
    }

    /// `∂h/∂q · v`, exactly (see the module docs).
    fn derivative(&self, chain: &Chain, v: &JointVector) -> Option<Rows> {
        let dj = task_jacobian_derivative(chain, &self.j, self.m, v);
        let mut rhs = nalgebra::Vector6::zeros();
        for (i, &c) in self.rows_of.iter().enumerate().take(self.m) {
            rhs[i] = self.hess[c] * v[c] - self.dot(&dj, c, &self.y);
        }
        let dy = self.solve_transposed(&rhs)?;
        let mut d = Rows::zeros();
        for k in 0..self.r {
            let c = self.free[k];
            d[k] = self.hess[c] * v[c] - self.dot(&dj, c, &self.y) - self.dot(&self.j, c, &dy);
        }
        Some(d)
    }
}

/// The self-motion of the augmented step at `q` (its chain walked) for a task of `m`
/// equations, given the task's part of the step `dq_task` and the gain `lambda` (radians
/// per step); and whether the curvature was too weak for Newton's step (a bounded descent
/// was taken). `None` where the split's `J_A` cannot be inverted (a kinematic singularity):
/// the caller falls back. `kept` is the split of the step before (see [`JointSplit`]).
/// Allocation-free: no chain walk beyond the one given.
pub fn augmented_self_motion(
    robot: &Robot,
    m: usize,
    q: &JointVector,
    chain: &Chain,
    dq_task: &JointVector,
    lambda: f64,
    kept: &mut JointSplit,
) -> Option<(JointVector, bool)> {
    let n = robot.dof();
    if n <= m || !(lambda.is_finite() && lambda >= 0.0) {
        return None;
    }
    let split = Split::at(robot, m, q, chain, kept)?;
    let r = split.r;
    let h = split.h;
    let basis = split.basis()?;
    let mut curvature = Small::zeros();
    for (k, column) in basis.iter().enumerate().take(r) {
        let d = split.derivative(chain, column)?;
        for i in 0..r {
            curvature[(i, k)] = d[i];
        }
    }
    let coupling = split.derivative(chain, dq_task)?;
    if r == 1 {
        // The paper's case, one extra row: a scalar curvature.
        let (c, weak) = if curvature[(0, 0)] >= MIN_SELF_MOTION_CURVATURE {
            (curvature[(0, 0)], false)
        } else {
            (MIN_SELF_MOTION_CURVATURE, true)
        };
        let alpha = (-lambda * h[0] / c).clamp(-lambda, lambda) - coupling[0] / c;
        let motion = basis[0] * alpha;
        return motion
            .iter()
            .all(|v| v.is_finite())
            .then_some((motion, weak));
    }
    // Newton on the r×r block, where it is positive definite and well conditioned.
    let mut sym = Small::identity();
    for i in 0..r {
        for k in 0..r {
            sym[(i, k)] = 0.5 * (curvature[(i, k)] + curvature[(k, i)]);
        }
    }
    let newton = sym.cholesky().filter(|c| {
        let l = c.l_dirty();
        (0..r).all(|i| l[(i, i)] * l[(i, i)] >= MIN_SELF_MOTION_CURVATURE)
    });
    let mut descent = Rows::zeros();
    let mut couple = Rows::zeros();
    let mut hr = Rows::zeros();
    let mut cr = Rows::zeros();
    for i in 0..r {
        hr[i] = h[i];
        cr[i] = coupling[i];
    }
    let weak = match &newton {
        Some(c) => {
            descent = -c.solve(&hr) * lambda;
            couple = -c.solve(&cr);
            false
        }
        None => {
            for i in 0..r {
                descent[i] = -lambda * h[i] / MIN_SELF_MOTION_CURVATURE;
                couple[i] = -coupling[i] / MIN_SELF_MOTION_CURVATURE;
            }
            true
        }
    };
    let mut motion = JointVector::zeros();
    for (k, column) in basis.iter().enumerate().take(r) {
        let alpha = descent[k].clamp(-lambda, lambda) + couple[k];
        motion += column * alpha;
    }
    motion
        .iter()
        .all(|v| v.is_finite())
        .then_some((motion, weak))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::objective;
    use crate::robot::SHIPPED_ROBOTS;

    #[test]
    fn the_derivative_of_the_constraint_matches_forward_differences() {
        let mut rng = crate::random::SplitMix(7);
        let mut checked = 0;
        for (file, text) in [SHIPPED_ROBOTS[2], SHIPPED_ROBOTS[3], SHIPPED_ROBOTS[4]] {
            let robot = Robot::from_urdf(text, None, None).expect("shipped");
            for m in [3, 6] {
                if robot.dof() <= m {
                    continue;
                }
                for _ in 0..20 {
                    let q = rng.configuration(&robot);
                    let chain = robot.chain(&q);
                    let Some(s) = Split::at(&robot, m, &q, &chain, &mut JointSplit::default())
                    else {
                        continue;
                    };
                    let mut v = JointVector::zeros();
                    for i in 0..robot.dof() {
                        v[i] = rng.range(-1.0, 1.0);
                    }
                    let exact = s.derivative(&chain, &v).expect("regular");
                    // The same split, a central difference.
                    let j = task_jacobian(&chain, m);
                    let d = split(&j, m, robot.dof());
                    let e = 1e-6;
                    let at = |t: f64| {
                        let qt = q + v * t;
                        let jt = task_jacobian(&robot.chain(&qt), m);
                        null_gradient(&robot, &jt, &qt, m, &d).0
                    };
                    let fd = (at(e) - at(-e)) / (2.0 * e);
                    checked += 1;
                    let scale = 1.0 + fd.amax();
                    for k in 0..robot.dof() - m {
                        assert!(
                            (exact[k] - fd[k]).abs() < 1e-5 * scale,
                            "{file} m = {m}: {} against {}",
                            exact[k],
                            fd[k]
                        );
                    }
                }
            }
        }
        assert!(checked >= 60, "only {checked} configurations were regular");
    }

    #[test]
    fn a_split_kept_for_one_task_is_not_used_for_another() {
        let (_, text) = SHIPPED_ROBOTS[4];
        let robot = Robot::from_urdf(text, None, None).expect("panda");
        let q = robot
            .joints_from_slice(&[0.06, -0.56, 0.03, -2.08, 0.01, 1.28, 0.05])
            .expect("q");
        let chain = robot.chain(&q);
        let mut kept = JointSplit::default();
        // The position task's split (three dependent joints), then the full pose task's.
        augmented_self_motion(
            &robot,
            3,
            &q,
            &chain,
            &JointVector::zeros(),
            0.01,
            &mut kept,
        )
        .expect("regular");
        let (motion, _) = augmented_self_motion(
            &robot,
            6,
            &q,
            &chain,
            &JointVector::zeros(),
            0.01,
            &mut kept,
        )
        .expect("regular");
        let j = task_jacobian(&chain, 6);
        let moved = (j * motion).norm();
        assert!(
            moved < 1e-12 * (1.0 + motion.norm()),
            "the tool moves by {moved}"
        );
    }

    #[test]
    fn the_self_motion_keeps_the_tool_and_lowers_w_on_a_seven_joint_arm() {
        let (_, text) = SHIPPED_ROBOTS[4];
        let robot = Robot::from_urdf(text, None, None).expect("panda");
        let q0 = robot
            .joints_from_slice(&[0.3, -0.4, 0.5, -2.0, 0.2, 1.9, -0.6])
            .expect("q");
        for m in [6, 3] {
            let mut q = q0;
            let start = robot.chain(&q);
            let w0 = objective::w(&robot, &q);
            let mut h_norm = f64::INFINITY;
            let mut kept = JointSplit::default();
            for _ in 0..400 {
                let chain = robot.chain(&q);
                // The task's part holds the tool where it started (and is coupled in).
                let dq_task = if m == 6 {
                    let e = start.tool_position - chain.tool_position;
                    let t =
                        crate::ik::task::rotation_error(&start.tool_rotation, &chain.tool_rotation);
                    let dx = crate::ik::pose_step::Twist::new(e.x, e.y, e.z, t.x, t.y, t.z);
                    crate::ik::pose_step::split(
                        &robot,
                        crate::ik::IkMethod::Dls,
                        &q,
                        &chain,
                        &dx,
                        None,
                    )
                    .task
                } else {
                    let lin = crate::ik::step::Linearization::new(&robot, &q);
                    crate::ik::step::dls(&lin, &(start.tool_position - chain.tool_position)).dq
                };
                let (dq, _) =
                    augmented_self_motion(&robot, m, &q, &chain, &dq_task, 0.05, &mut kept)
                        .expect("regular");
                q += dq_task + dq;
                let j = task_jacobian(&robot.chain(&q), m);
                let d = split(&j, m, robot.dof());
                let (h, _) = null_gradient(&robot, &j, &q, m, &d);
                h_norm = h
                    .iter()
                    .take(robot.dof() - m)
                    .map(|v| v * v)
                    .sum::<f64>()
                    .sqrt();
            }
            let end = robot.chain(&q);
            let moved = (end.tool_position - start.tool_position).norm();
            let turned =
                crate::ik::task::rotation_error(&end.tool_rotation, &start.tool_rotation).norm();
            let w1 = objective::w(&robot, &q);
            assert!(w1 < w0, "m = {m}: W went from {w0} to {w1}");
            assert!(h_norm < 1e-6, "m = {m}: not stationary, |Nᵀ∇W| = {h_norm}");
            assert!(moved < 1e-6, "m = {m}: the tool moved {moved} m");
            if m == 6 {
                assert!(turned < 1e-6, "the tool turned {turned} rad");
            }
            // W at the least along the self-motion: no better than the full solver's
            // W-optimal answer for the same tool pose, started from here.
            let task = if m == 6 {
                crate::ik::task::Task::Pose(robot.tool_pose(&q))
            } else {
                crate::ik::task::Task::Position(end.tool_position)
            };
            let best = robot
                .solve_task_ik(
                    &task,
                    &crate::ik::pose::PoseOptions {
                        from: Some(q),
                        ..Default::default()
                    },
                )
                .expect("solves");
            assert!(best.converged);
            println!(
                "m = {m}: W {w0:.4} -> {w1:.4} (the solver from here: {:.4})",
                best.w
            );
            assert!(
                w1 <= best.w * 1.001 + 1e-9,
                "m = {m}: W {w1}, the solver's {}",
                best.w
            );
        }
    }
}
