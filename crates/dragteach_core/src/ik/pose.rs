//! Full IK of any task ([`Task`]: a position or a full pose) on any serial arm, with the
//! augmented Jacobian generalized to any redundancy.
//!
//! The paper makes W (eq. 27) stationary on the self-motion manifold with one extra row,
//! `∂(nᵀ∇W)/∂q`, `n` the null vector of a 3×4 Jacobian. With `r = joints − task dimension`
//! free joints the null space has `r` dimensions, and W is stationary on the self-motion
//! manifold where `Nᵀ∇W = 0` for any basis `N` of it. The basis taken here is the one the
//! implicit function theorem gives: the joints split into `m` (the task's dimension)
//! "dependent" joints `A`, whose columns of the task Jacobian are the best conditioned, and
//! the `r` others `B`; then
//!
//! ```text
//! N = [ −J_A⁻¹ J_B ]   (rows of A)
//!     [    I_r     ]   (rows of B)
//! ```
//!
//! which is a rational function of q: smooth wherever `J_A` is invertible, with no sign to
//! flip (its B block is the identity). Whichever split is taken, `Nᵀ∇W = 0` is the same set,
//! so the split may change from one iteration to the next. The Newton step solves the square
//! augmented system
//!
//! ```text
//! [ J           ] Δq = [ e       ]
//! [ ∂(Nᵀ∇W)/∂q  ]      [ −Nᵀ∇W  ]
//! ```
//!
//! (the rows `∂(Nᵀ∇W)/∂q` worked out analytically from the chain: `null_gradient_rows`),
//! which converges to the target and to a W-stationary point of its self-motion at once.
//!
//! Each start first reaches the target by Levenberg-Marquardt on the task alone (damped
//! least squares whose damping falls after a step that brought the tool closer and rises
//! after one that did not; a joint at a limit that a step would push past is locked there
//! and the step solved again without it), which converges from far and through kinematic
//! singularities; each step is held to [`REACH_MAX_STEP_RAD`] a joint, and a start whose
//! error has not halved in six steps (`STALL_ITERATIONS`) is given up for the next. From there
//! the augmented Newton steps make W stationary along the self-motion, a step that would
//! leave the target by more than [`OPTIMIZE_DRIFT`] halved; they stop where the system is
//! singular (an algorithmic singularity) and keep the last iterate on the target. A 6-joint
//! arm in full pose (`r = 0`) has no self-motion: the first phase is its whole solve. Each
//! augmented step is held to [`MAX_STEP_RAD`] a joint; every iterate to the limits.
//!
//! The solve starts from `from` when given, the home pose, then random configurations
//! within the limits (a fixed stream: the same target gives the same answer), and keeps the
//! first that converges; a target none reaches gets the closest pose found, `converged:
//! false`.
//!
//! A 7-joint arm whose first three axes meet in a point and whose fifth and sixth meet in
//! another (the Franka Panda) has a closed form in full pose ([`crate::ik::swept`]): q7 is
//! swept and every branch of the self-motion compared, so the answer is the least W over all
//! of them, where one start of the Newton solve finds the least of the stretch it lands on.
//! It is taken where no `from` is given and W is to be optimized
//! ([`PoseOptions::closed_form`]); a target it does not reach goes to the Newton solve.
//!
//! # Examples
//! ```
//! use dragteach_core::Robot;
//! use dragteach_core::ik::pose::PoseOptions;
//! use dragteach_core::ik::task::Task;
//! use dragteach_core::robot::SHIPPED_ROBOTS;
//! let (_, panda) = SHIPPED_ROBOTS[4];
//! let robot = Robot::from_urdf(panda, None, None)?;
//! let q = robot.joints_from_slice(&[0.3, -0.4, 0.5, -2.0, 0.2, 1.9, -0.6])?;
//! let target = Task::Pose(robot.tool_pose(&q));
//! let s = robot.solve_task_ik(&target, &PoseOptions::default())?;
//! assert!(s.converged && s.position_error_m < 1e-6 && s.orientation_error_rad < 1e-6);
//! assert!(robot.within_limits(&s.q));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use nalgebra::{SMatrix, SVector};

use crate::error::IkError;
use crate::ik::task::{Task, TaskError, TaskJacobian};
use crate::kinematics::Chain;
use crate::objective;
use crate::random::SplitMix;
use crate::robot::{JointVector, MAX_JOINTS, Robot};

/// The largest change of one joint in one step along the self-motion, radians (metres for a
/// slide): Newton's step is trusted this far.
pub const MAX_STEP_RAD: f64 = 0.8;

/// The largest change of one joint in one step towards the target, radians (metres for a
/// slide): Levenberg-Marquardt's damping shortens the steps it does not trust.
pub const REACH_MAX_STEP_RAD: f64 = 0.8;

/// A start whose error has not halved over this many reaching steps is given up for the
/// next (it is caught in a local minimum of the error, or crawling along a limit).
const STALL_ITERATIONS: usize = 6;
const STALL_FACTOR: f64 = 0.5;

/// Below this reciprocal condition estimate the augmented system is taken as singular
/// and the damped step is used.
const SINGULAR_PIVOT: f64 = 1e-9;

/// How far (metres plus radians) a W step may leave the target (the next takes it back).
pub const OPTIMIZE_DRIFT: f64 = 0.1;

/// How often a W step that leaves the target further than that, or does not lower W, is
/// halved.
const MAX_HALVINGS: usize = 8;

/// Gauss-Newton steps that take the last iterate along the self-motion back onto the
/// target.
const RETURN_STEPS: usize = 4;

/// How often the steepest descent's step is halved: from [`MAX_STEP_RAD`] to a
/// millionth of it.
const DESCENT_HALVINGS: usize = 20;

/// W's worth of a metre (or radian) from the target, in the measure every step along the
/// self-motion must lower.
const DRIFT_WEIGHT: f64 = 10.0;

/// A closed-form answer with `|Nᵀ∇W|` above this is taken on down by the augmented steps.
const CLOSED_FORM_STATIONARITY: f64 = 1e-3;

/// Levenberg-Marquardt's damping, squared, at each start, and its bounds (units of J Jᵀ:
/// m² and rad²).
const LM_INITIAL_DAMPING_SQ: f64 = 1e-3;
const LM_MIN_DAMPING_SQ: f64 = 1e-12;
const LM_MAX_DAMPING_SQ: f64 = 1e3;
/// The damping's change after a step that brought the tool closer, and after one that did
/// not.
const LM_DECREASE: f64 = 0.5;
const LM_INCREASE: f64 = 10.0;

/// Options of [`Robot::solve_task_ik`].
#[derive(Debug, Clone, PartialEq)]
pub struct PoseOptions {
    /// A configuration to start from (tried first, within the limits).
    pub from: Option<JointVector>,
    /// Position error that counts as reached, metres.
    pub tolerance_m: f64,
    /// Orientation error that counts as reached, radians.
    pub tolerance_rad: f64,
    /// Iteration cap per start.
    pub max_iterations: usize,
    /// Starts tried at most (the `from` configuration and home included).
    pub max_starts: usize,
    /// Make W stationary on the self-motion manifold (the augmented rows); false leaves
    /// the redundancy to the damped least-squares steps.
    pub optimize: bool,
    /// The random starts' stream.
    pub seed: u64,
    /// Where the arm has a closed form for the full pose ([`crate::ik::swept`]) and no
    /// `from` is given, solve by it: the least W over every branch of the self-motion.
    /// False takes the multi-start Newton solve for every arm.
    pub closed_form: bool,
}

impl Default for PoseOptions {
    fn default() -> Self {
        Self {
            from: None,
            tolerance_m: 1e-6,
            tolerance_rad: 1e-6,
            max_iterations: 100,
            max_starts: 256,
            optimize: true,
            seed: 0x5EED,
            closed_form: true,
        }
    }
}

/// The result of [`Robot::solve_task_ik`]. When `converged` is false, `q` is the closest
/// pose found (within limits).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseSolution {
    /// Joint values, within the limits.
    pub q: JointVector,
    /// `|p(q) − p_target|`, metres.
    pub position_error_m: f64,
    /// The angle from the tool's orientation to the target's, radians (0 for a position
    /// task).
    pub orientation_error_rad: f64,
    /// W(q).
    pub w: f64,
    /// `|Nᵀ∇W|` at `q`: zero where W is stationary on the self-motion (0 with no redundancy).
    pub stationarity: f64,
    /// Iterations, all starts together.
    pub iterations: usize,
    /// Starts tried.
    pub starts: usize,
    /// Reached within both tolerances and within limits.
    pub converged: bool,
    /// Found by the arm's closed form ([`crate::ik::swept`]), else by the Newton solve.
    pub closed_form: bool,
}

type Square = SMatrix<f64, MAX_JOINTS, MAX_JOINTS>;
pub(crate) type Rows = SVector<f64, MAX_JOINTS>;

/// Where one iterate stands: its chain, the task's error and Jacobian. The W terms are
/// worked out only where a step needs them (the augmented step, and the answer's
/// stationarity).
struct Point {
    chain: Chain,
    error: TaskError,
    jacobian: TaskJacobian,
}

/// The split of the joints: the `m` columns of J chosen greedily by their norm after
/// removing the part the columns already chosen span (Gram-Schmidt with column pivoting),
/// and the rest. `dependent[i]` is true for the chosen ones.
pub(crate) fn split(j: &TaskJacobian, m: usize, n: usize) -> [bool; MAX_JOINTS] {
    let mut dependent = [false; MAX_JOINTS];
    // Each column's part that the columns already chosen do not span (modified
    // Gram-Schmidt: every pass takes the newest basis vector out of the rest).
    let mut rest = [SVector::<f64, 6>::zeros(); MAX_JOINTS];
    for (c, v) in rest.iter_mut().enumerate().take(n) {
        *v = j.column(c).into();
    }
    for _ in 0..m {
        let mut best = (f64::NEG_INFINITY, usize::MAX);
        for (c, taken) in dependent.iter().enumerate().take(n) {
            if *taken {
                continue;
            }
            let norm = rest[c].norm_squared();
            if norm > best.0 {
                best = (norm, c);
            }
        }
        let (norm_sq, chosen) = best;
        if chosen == usize::MAX {
            break;
        }
        dependent[chosen] = true;
        if norm_sq > 0.0 {
            let b = rest[chosen] / norm_sq.sqrt();
            for (c, taken) in dependent.iter().enumerate().take(n) {
                if !*taken {
                    let along = b.dot(&rest[c]);
                    rest[c] -= b * along;
                }
            }
        }
    }
    dependent
}

/// `Nᵀ∇W` for a split, and whether `J_A` could be inverted.
pub(crate) fn null_gradient(
    robot: &Robot,
    j: &TaskJacobian,
    q: &JointVector,
    m: usize,
    dependent: &[bool; MAX_JOINTS],
) -> (Rows, bool) {
    let n = robot.dof();
    let (_, grad, _) = objective::w_with_derivatives(robot, q);
    // J_A padded to 6×6 with the identity, and the gradient's A entries in the same order.
    let mut ja = SMatrix::<f64, 6, 6>::identity();
    let mut ga = SVector::<f64, 6>::zeros();
    let mut col = 0;
    for c in 0..n {
        if dependent[c] {
            for row in 0..m {
                ja[(row, col)] = j[(row, c)];
            }
            ga[col] = grad[c];
            col += 1;
        }
    }
    let mut h = Rows::zeros();
    // hᵀ = g_Bᵀ − g_Aᵀ J_A⁻¹ J_B: one solve, J_Aᵀ y = g_A, then h_b = g_b − y·J_b.
    let Some(y) = ja.transpose().lu().solve(&ga) else {
        return (h, false);
    };
    if !y.iter().all(|v| v.is_finite()) {
        return (h, false);
    }
    let mut b = 0;
    for c in 0..n {
        if !dependent[c] {
            let mut dot = 0.0;
            for row in 0..m {
                dot += y[row] * j[(row, c)];
            }
            h[b] = grad[c] - dot;
            b += 1;
        }
    }
    (h, true)
}

/// The rows `∂(Nᵀ∇W)/∂q` of the augmented system for a split (row b: the b-th free joint,
/// column k: joint k) and `Nᵀ∇W` itself (as [`null_gradient`] gives it), or `None` where
/// `J_A` cannot be inverted. With `y = J_A⁻ᵀ g_A`,
/// `h_b = g_b − y·J_b`, so
///
/// ```text
/// ∂h_b/∂q_k = H_b δ_bk − y·∂J_b/∂q_k − J_b·∂y/∂q_k
/// ∂y/∂q_k   = J_A⁻ᵀ (H_k e_k|A − (∂J_A/∂q_k)ᵀ y)
/// ```
///
/// with `H` the (diagonal) Hessian of W and `∂J/∂q_k` from the chain: the point rows
/// `w_k × J_i` for `k ≤ i` and `w_i × J_k` for `k > i`, the turning rows `w_k × w_i` for
/// `k < i` and zero otherwise (`w` the turning axes; see
/// [`crate::kinematics::jacobian_derivative`]). One LU of `J_Aᵀ` and a cross product or two
/// a joint pair, where forward differences took a chain walk and a solve per joint.
pub(crate) fn null_gradient_rows(
    robot: &Robot,
    chain: &Chain,
    j: &TaskJacobian,
    q: &JointVector,
    m: usize,
    dependent: &[bool; MAX_JOINTS],
) -> Option<(Square, Rows)> {
    let n = robot.dof();
    let (_, grad, hess) = objective::w_with_derivatives(robot, q);
    let mut ja = SMatrix::<f64, 6, 6>::identity();
    let mut ga = SVector::<f64, 6>::zeros();
    let mut a_joints = [0usize; 6];
    let mut b_joints = [0usize; MAX_JOINTS];
    let (mut na, mut nb) = (0, 0);
    for c in 0..n {
        if dependent[c] {
            for row in 0..m {
                ja[(row, na)] = j[(row, c)];
            }
            ga[na] = grad[c];
            a_joints[na] = c;
            na += 1;
        } else {
            b_joints[nb] = c;
            nb += 1;
        }
    }
    let lu = ja.transpose().lu();
    let y = lu.solve(&ga)?;
    if !y.iter().all(|v| v.is_finite()) {
        return None;
    }
    // Column i of ∂J/∂q_k (its m rows used).
    let column_derivative = |i: usize, k: usize| -> SVector<f64, 6> {
        let mut d = SVector::<f64, 6>::zeros();
        let point = |c: usize| -> crate::Vec3 { j.fixed_view::<3, 1>(0, c).into_owned() };
        let linear = if k <= i {
            chain.turning_axis(k).cross(&point(i))
        } else {
            chain.turning_axis(i).cross(&point(k))
        };
        d.fixed_rows_mut::<3>(0).copy_from(&linear);
        if m == 6 && k < i {
            let turning = chain.turning_axis(k).cross(&chain.turning_axis(i));
            d.fixed_rows_mut::<3>(3).copy_from(&turning);
        }
        d
    };
    let dot = |a: &SVector<f64, 6>, c: usize| -> f64 { (0..m).map(|r| a[r] * j[(r, c)]).sum() };
    let dot_y = |a: &SVector<f64, 6>| -> f64 { (0..m).map(|r| a[r] * y[r]).sum() };
    let dot_y_column = |y: &SVector<f64, 6>, c: usize| dot(y, c);
    let mut h = Rows::zeros();
    for (b, &free) in b_joints.iter().enumerate().take(nb) {
        h[b] = grad[free] - dot_y_column(&y, free);
    }
    let mut rows = Square::zeros();
    for k in 0..n {
        let mut rhs = SVector::<f64, 6>::zeros();
        for (slot, &a) in a_joints.iter().enumerate().take(na) {
            let own = if a == k { hess[k] } else { 0.0 };
            rhs[slot] = own - dot_y(&column_derivative(a, k));
        }
        let dy = lu.solve(&rhs)?;
        for (b, &free) in b_joints.iter().enumerate().take(nb) {
            let own = if free == k { hess[k] } else { 0.0 };
            rows[(b, k)] = own - dot_y(&column_derivative(free, k)) - dot(&dy, free);
        }
    }
    (rows.iter().all(|v| v.is_finite()) && h.iter().all(|v| v.is_finite())).then_some((rows, h))
}

impl Point {
    fn at(robot: &Robot, task: &Task, q: &JointVector) -> Self {
        let chain = robot.chain(q);
        let error = task.error(&chain);
        let jacobian = task.jacobian(&chain);
        Self {
            chain,
            error,
            jacobian,
        }
    }

    /// `|Nᵀ∇W|` at this point, `q` its joints, the split chosen afresh (0 with no redundancy,
    /// infinite where `J_A` cannot be inverted).
    fn stationarity(&self, robot: &Robot, task: &Task, q: &JointVector) -> f64 {
        let (m, n) = (task.dimension(), robot.dof());
        if n <= m {
            return 0.0;
        }
        let dependent = split(&self.jacobian, m, n);
        let (h, ok) = null_gradient(robot, &self.jacobian, q, m, &dependent);
        if !ok {
            return f64::INFINITY;
        }
        h.iter().take(n - m).map(|v| v * v).sum::<f64>().sqrt()
    }

    /// `|Nᵀ∇W|` at this point with the last joint free (one joint of redundancy): W's slope
    /// along the self-motion per radian of the last joint, which bounds its slope along a
    /// unit null vector. None with more redundancy, or where the other joints' columns
    /// cannot be inverted (the last joint turns back along the self-motion there).
    fn stationarity_last_free(&self, robot: &Robot, task: &Task, q: &JointVector) -> Option<f64> {
        let m = task.dimension();
        if robot.dof() != m + 1 {
            return None;
        }
        let mut dependent = [false; MAX_JOINTS];
        dependent[..m].fill(true);
        match null_gradient(robot, &self.jacobian, q, m, &dependent) {
            (h, true) => Some(h[0].abs()),
            (_, false) => None,
        }
    }

    fn errors(&self, task: &Task) -> (f64, f64) {
        let position = self.error.fixed_rows::<3>(0).norm();
        let orientation = match task {
            Task::Pose(_) => self.error.fixed_rows::<3>(3).norm(),
            Task::Position(_) => 0.0,
        };
        (position, orientation)
    }
}

/// The augmented Newton step from an iterate, in its two parts: `toward` the target
/// (solving `[J; ∂(Nᵀ∇W)/∂q] Δq = [e; 0]`) and `along` the self-motion to where W is
/// stationary (`[0; −Nᵀ∇W]`, which keeps `J Δq = 0`); and `slope`, the change of W along
/// `along` to first order (`∇W·along`). Newton's step is their sum.
struct AugmentedStep {
    toward: JointVector,
    along: JointVector,
    slope: f64,
}

/// The augmented Newton step from `q` (None where the system is singular).
fn augmented_step(
    robot: &Robot,
    task: &Task,
    q: &JointVector,
    point: &Point,
) -> Option<AugmentedStep> {
    let (m, n) = (task.dimension(), robot.dof());
    let r = n - m;
    let mut a = Square::identity();
    let mut toward_rhs = Rows::zeros();
    let mut along_rhs = Rows::zeros();
    for row in 0..m {
        for c in 0..n {
            a[(row, c)] = point.jacobian[(row, c)];
        }
        toward_rhs[row] = point.error[row];
    }
    let dependent = split(&point.jacobian, m, n);
    let mut h = Rows::zeros();
    if r > 0 {
        let (rows, null_gradient) =
            null_gradient_rows(robot, &point.chain, &point.jacobian, q, m, &dependent)?;
        for b in 0..r {
            for k in 0..n {
                a[(m + b, k)] = rows[(b, k)];
            }
            along_rhs[m + b] = -null_gradient[b];
        }
        h = null_gradient;
    }
    let lu = a.lu();
    // A cheap conditioning test: the smallest pivot of U against the largest.
    let u = lu.u();
    let (mut lo, mut hi) = (f64::INFINITY, 0.0_f64);
    for i in 0..n {
        let d = u[(i, i)].abs();
        lo = lo.min(d);
        hi = hi.max(d);
    }
    // (A NaN pivot fails the test too.)
    if lo.is_nan() || lo <= SINGULAR_PIVOT * hi {
        return None;
    }
    let toward = lu.solve(&toward_rhs)?;
    let along = if r > 0 {
        lu.solve(&along_rhs)?
    } else {
        JointVector::zeros()
    };
    // J·along = 0, so along = N z with z its free joints' entries (N's rows of B are the
    // identity), and ∇W·N z = (Nᵀ∇W)·z.
    let mut slope = 0.0;
    let mut b = 0;
    for c in 0..n {
        if !dependent[c] {
            slope += h[b] * along[c];
            b += 1;
        }
    }
    let finite = toward.iter().chain(along.iter()).all(|v| v.is_finite()) && slope.is_finite();
    finite.then_some(AugmentedStep {
        toward,
        along,
        slope,
    })
}

/// A damped least-squares step on the task, the locked joints' columns left out.
fn damped_step(
    robot: &Robot,
    task: &Task,
    point: &Point,
    damping_sq: f64,
    locked: &[bool; MAX_JOINTS],
) -> JointVector {
    let (m, n) = (task.dimension(), robot.dof());
    let mut j = SMatrix::<f64, 6, MAX_JOINTS>::zeros();
    for row in 0..m {
        for c in 0..n {
            if !locked[c] {
                j[(row, c)] = point.jacobian[(row, c)];
            }
        }
    }
    // dq = Jᵀ (J Jᵀ + λ²I)⁻¹ e: one Cholesky factorization of the (positive definite) damped
    // J Jᵀ and two triangular solves.
    let mut jjt = j * j.transpose();
    for i in 0..6 {
        jjt[(i, i)] += if i < m { damping_sq } else { 1.0 };
    }
    let Some(cholesky) = jjt.cholesky() else {
        return JointVector::zeros();
    };
    let y = cholesky.solve(&point.error);
    let mut dq = j.transpose() * y;
    for (c, v) in dq.iter_mut().enumerate() {
        if c >= n || locked[c] {
            *v = 0.0;
        }
    }
    dq
}

/// W's steepest descent within the task's null space, `−(I − J⁺J)∇W`: the motion that
/// lowers W fastest and, to first order, keeps the target (gradient projection).
fn null_descent(robot: &Robot, task: &Task, q: &JointVector, point: &Point) -> JointVector {
    let (m, n) = (task.dimension(), robot.dof());
    let (_, grad, _) = objective::w_with_derivatives(robot, q);
    let mut j = SMatrix::<f64, 6, MAX_JOINTS>::zeros();
    for row in 0..m {
        for c in 0..n {
            j[(row, c)] = point.jacobian[(row, c)];
        }
    }
    let mut jjt = j * j.transpose();
    for i in 0..6 {
        jjt[(i, i)] += if i < m { 1e-12 } else { 1.0 };
    }
    let Some(cholesky) = jjt.cholesky() else {
        return JointVector::zeros();
    };
    let mut d = j.transpose() * cholesky.solve(&(j * grad)) - grad;
    for v in d.iter_mut().skip(n) {
        *v = 0.0;
    }
    d
}

/// A damped step with the joints that it would push past a limit they are at locked
/// there, the rest re-solved without them.
fn damped_step_within_limits(
    robot: &Robot,
    task: &Task,
    q: &JointVector,
    point: &Point,
    damping_sq: f64,
) -> JointVector {
    let n = robot.dof();
    let mut locked = [false; MAX_JOINTS];
    let mut dq = damped_step(robot, task, point, damping_sq, &locked);
    for _ in 0..n {
        let mut more = false;
        for c in 0..n {
            let at_min = q[c] <= robot.min()[c] && dq[c] < 0.0;
            let at_max = q[c] >= robot.max()[c] && dq[c] > 0.0;
            if !locked[c] && (at_min || at_max) {
                locked[c] = true;
                more = true;
            }
        }
        if !more {
            break;
        }
        dq = damped_step(robot, task, point, damping_sq, &locked);
    }
    dq
}

/// The largest joint change of a step.
fn largest_entry(dq: &JointVector, n: usize) -> f64 {
    dq.iter().take(n).fold(0.0_f64, |a, v| a.max(v.abs()))
}

impl Robot {
    /// Solves a position or full-pose task on any arm with at least as many joints as the
    /// task has equations: multi-start augmented Newton, within the limits, W stationary on
    /// the self-motion (see [`crate::ik::pose`]).
    ///
    /// # Errors
    /// [`IkError::NonFiniteTask`] for a NaN or infinite target, [`IkError::Unsupported`]
    /// where the arm has fewer joints than the task has equations, [`IkError::Seed`] for a
    /// `from` outside the limits.
    pub fn solve_task_ik(
        &self,
        task: &Task,
        options: &PoseOptions,
    ) -> Result<PoseSolution, IkError> {
        if !task.is_finite() {
            return Err(IkError::NonFiniteTask);
        }
        if task.redundancy(self).is_none() {
            return Err(IkError::Unsupported {
                method: "augmented",
                reason: "a full pose needs at least six joints",
            });
        }
        if let Some(from) = &options.from {
            self.check_limits(from)?;
        }
        if let (Task::Pose(target), true, true, None, Some(arm)) = (
            task,
            options.optimize,
            options.closed_form,
            &options.from,
            self.swept(),
        ) && let Some(q) = arm.solve(target)
            && let Some(s) = self.polished(task, q, options)
        {
            return Ok(s);
        }
        let mut starts = SplitMix(options.seed);
        let mut best: Option<PoseSolution> = None;
        let mut iterations = 0;
        for start in 0..options.max_starts.max(1) {
            let q0 = match (start, &options.from) {
                (0, Some(from)) => *from,
                (0, None) | (1, Some(_)) => self.home(),
                _ => starts.configuration(self),
            };
            let s = self.refine_task(task, q0, options, &mut iterations);
            let better = match &best {
                None => true,
                Some(b) => {
                    (s.converged && !b.converged)
                        || (s.converged == b.converged
                            && s.position_error_m + s.orientation_error_rad
                                < b.position_error_m + b.orientation_error_rad)
                }
            };
            if better {
                best = Some(PoseSolution {
                    starts: start + 1,
                    ..s
                });
            }
            if s.converged {
                break;
            }
        }
        let mut best = best.unwrap_or(PoseSolution {
            q: self.home(),
            position_error_m: f64::INFINITY,
            orientation_error_rad: f64::INFINITY,
            w: f64::INFINITY,
            stationarity: f64::INFINITY,
            iterations: 0,
            starts: 0,
            converged: false,
            closed_form: false,
        });
        best.iterations = iterations;
        Ok(best)
    }

    /// From one start: first the target, by Levenberg-Marquardt on the task (the damping
    /// lowered after a step that brought the tool closer, raised and the step taken again
    /// after one that did not); then, where the task leaves joints free, W made stationary
    /// on the self-motion by augmented Newton steps that keep the target. The answer is the
    /// last iterate that reaches the target within the limits; without one, the closest.
    fn refine_task(
        &self,
        task: &Task,
        mut q: JointVector,
        options: &PoseOptions,
        iterations: &mut usize,
    ) -> PoseSolution {
        let n = self.dof();
        let r = n - task.dimension();
        let reached =
            |(ep, eo): (f64, f64)| ep <= options.tolerance_m && eo <= options.tolerance_rad;
        // Position and orientation weighed as one: a metre against a radian.
        let merit = |(ep, eo): (f64, f64)| ep + eo;
        let mut point = Point::at(self, task, &q);
        let mut damping_sq = LM_INITIAL_DAMPING_SQ;
        let mut left = options.max_iterations;
        // Reach.
        let (mut reaching, mut checkpoint) = (0usize, merit(point.errors(task)));
        while left > 0 && !reached(point.errors(task)) {
            left -= 1;
            *iterations += 1;
            reaching += 1;
            if reaching % STALL_ITERATIONS == 0 {
                let now = merit(point.errors(task));
                if now > STALL_FACTOR * checkpoint {
                    break; // stalled: the next start
                }
                checkpoint = now;
            }
            let errors = point.errors(task);
            let mut dq = damped_step_within_limits(self, task, &q, &point, damping_sq);
            let largest = largest_entry(&dq, n);
            if largest > REACH_MAX_STEP_RAD {
                dq *= REACH_MAX_STEP_RAD / largest;
            }
            let next = self.stepped(&q, &mut dq, 0.0);
            let next_point = Point::at(self, task, &next);
            if merit(next_point.errors(task)) < merit(errors) {
                q = next;
                point = next_point;
                damping_sq = (damping_sq * LM_DECREASE).max(LM_MIN_DAMPING_SQ);
            } else {
                damping_sq *= LM_INCREASE;
                if damping_sq > LM_MAX_DAMPING_SQ || largest < 1e-14 {
                    break; // stuck: a local minimum of the error, or a joint at its limit
                }
            }
        }
        let errors = point.errors(task);
        if !(reached(errors) && self.within_limits(&q)) {
            return PoseSolution {
                q,
                position_error_m: errors.0,
                orientation_error_rad: errors.1,
                w: objective::w(self, &q),
                stationarity: point.stationarity(self, task, &q),
                iterations: 0,
                starts: 1,
                converged: false,
                closed_form: false,
            };
        }
        // Optimize W along the self-motion, keeping the target: Newton on the target and
        // `Nᵀ∇W = 0` together. A step along the self-motion leaves the target by its
        // square, which the next step takes back; the answer is the last iterate on it.
        // Newton's step heads for any stationary point of W; where its part along the
        // self-motion would climb W (towards a maximum) that part is taken the other way,
        // and every step must lower W plus the weighed distance from the target (halved
        // until it does): W falls to a minimum along the self-motion, never cycles.
        let mut best = (q, errors);
        if options.optimize && r > 0 {
            let descent = |p: &Point, q: &JointVector| {
                objective::w(self, q) + DRIFT_WEIGHT * merit(p.errors(task))
            };
            while left > 0 {
                left -= 1;
                let Some(step) = augmented_step(self, task, &q, &point) else {
                    break; // singular: the target is held, W as it is
                };
                let along = if step.slope <= 0.0 {
                    step.along
                } else {
                    -step.along
                };
                let mut dq = step.toward + along;
                let largest = largest_entry(&dq, n);
                *iterations += 1;
                let now = descent(&point, &q);
                // A long step along the curved self-motion leaves the target by its square,
                // and one past the minimum raises W: halved until it does neither.
                let mut tried = self.stepped(&q, &mut dq, largest);
                let mut tried_point = Point::at(self, task, &tried);
                let worse = |p: &Point, t: &JointVector| {
                    merit(p.errors(task)) > OPTIMIZE_DRIFT || descent(p, t) >= now
                };
                let mut halvings = 0;
                while worse(&tried_point, &tried) && halvings < MAX_HALVINGS {
                    halvings += 1;
                    dq *= 0.5;
                    tried = self.stepped(&q, &mut dq, 0.0);
                    tried_point = Point::at(self, task, &tried);
                }
                if worse(&tried_point, &tried) {
                    // Newton's step does not descend (W curves the wrong way along some
                    // of the self-motion's directions): the steepest descent within it.
                    let mut d = null_descent(self, task, &q, &point);
                    let longest = largest_entry(&d, n);
                    if longest > 0.0 {
                        d *= MAX_STEP_RAD / longest;
                    }
                    halvings = 0;
                    loop {
                        dq = step.toward + d;
                        tried = self.stepped(&q, &mut dq, 0.0);
                        tried_point = Point::at(self, task, &tried);
                        if !worse(&tried_point, &tried) || halvings == DESCENT_HALVINGS {
                            break;
                        }
                        halvings += 1;
                        d *= 0.5;
                    }
                }
                if worse(&tried_point, &tried) {
                    break; // a minimum (to rounding): keep the last iterate on the target
                }
                q = tried;
                point = tried_point;
                let errors = point.errors(task);
                if reached(errors) && self.within_limits(&q) {
                    best = (q, errors);
                    if largest < 1e-9 {
                        break;
                    }
                }
            }
            // The last iterate may have stopped a little off the target (the steps along
            // the self-motion leave it by their square): taken back by Gauss-Newton steps,
            // it is the answer where W is lower there than at the last iterate on it.
            *iterations += self.back_onto_target(task, &mut q, &mut point, &reached);
            let errors = point.errors(task);
            if reached(errors)
                && self.within_limits(&q)
                && objective::w(self, &q) < objective::w(self, &best.0)
            {
                best = (q, errors);
            }
        }
        let (best_q, (ep, eo)) = best;
        let stationarity = if best_q == q {
            point.stationarity(self, task, &q)
        } else {
            Point::at(self, task, &best_q).stationarity(self, task, &best_q)
        };
        PoseSolution {
            q: best_q,
            position_error_m: ep,
            orientation_error_rad: eo,
            w: objective::w(self, &best_q),
            stationarity,
            iterations: 0,
            starts: 1,
            converged: true,
            closed_form: false,
        }
    }

    /// The closed form's answer as a solution: taken onto the target by Gauss-Newton steps
    /// where rounding left it off by more than the tolerances (near a branch's end the
    /// formulas lose digits); None where that does not reach it within the limits.
    fn polished(
        &self,
        task: &Task,
        mut q: JointVector,
        options: &PoseOptions,
    ) -> Option<PoseSolution> {
        let reached =
            |(ep, eo): (f64, f64)| ep <= options.tolerance_m && eo <= options.tolerance_rad;
        let mut point = Point::at(self, task, &q);
        let iterations = self.back_onto_target(task, &mut q, &mut point, &reached);
        let (ep, eo) = point.errors(task);
        if !reached((ep, eo)) || !self.within_limits(&q) {
            return None;
        }
        // The closed form sweeps the last joint: W's slope along the self-motion per radian of
        // it is what its search takes to zero. Where that is not small (near where the last
        // joint turns back), the split chosen afresh.
        let stationarity = match point.stationarity_last_free(self, task, &q) {
            Some(small) if small <= CLOSED_FORM_STATIONARITY => small,
            large => large
                .unwrap_or(f64::INFINITY)
                .min(point.stationarity(self, task, &q)),
        };
        let solution = PoseSolution {
            q,
            position_error_m: ep,
            orientation_error_rad: eo,
            w: objective::w(self, &q),
            stationarity,
            iterations,
            starts: 1,
            converged: true,
            closed_form: true,
        };
        if stationarity <= CLOSED_FORM_STATIONARITY {
            return Some(solution);
        }
        // W still falls along the self-motion: its least on the branch is where q7 turns
        // back, past which the self-motion goes on in the partner branch. The augmented
        // steps take it on down from there.
        let mut more = 0;
        let descended = self.refine_task(task, q, options, &mut more);
        Some(if descended.converged && descended.w < solution.w {
            // The closed form's answer, taken on down by the Newton steps.
            PoseSolution {
                iterations: iterations + more,
                closed_form: true,
                ..descended
            }
        } else {
            solution
        })
    }

    /// Up to [`RETURN_STEPS`] Gauss-Newton steps (the least damping) from `q` onto the
    /// target, until `reached`; the steps taken.
    fn back_onto_target(
        &self,
        task: &Task,
        q: &mut JointVector,
        point: &mut Point,
        reached: &impl Fn((f64, f64)) -> bool,
    ) -> usize {
        let mut steps = 0;
        while steps < RETURN_STEPS && !reached(point.errors(task)) {
            steps += 1;
            let mut dq = damped_step_within_limits(self, task, q, point, LM_MIN_DAMPING_SQ);
            let largest = largest_entry(&dq, self.dof());
            *q = self.stepped(q, &mut dq, largest);
            *point = Point::at(self, task, q);
        }
        steps
    }

    /// `q + dq`, the step held to [`MAX_STEP_RAD`] a joint and the result to the limits.
    fn stepped(&self, q: &JointVector, dq: &mut JointVector, largest: f64) -> JointVector {
        if largest > MAX_STEP_RAD {
            *dq *= MAX_STEP_RAD / largest;
        }
        let mut next = q + *dq;
        self.clamp_to_limits(&mut next, 0.0);
        next
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::SHIPPED_ROBOTS;

    /// The analytic rows against central differences of `Nᵀ∇W` (the split held), on every
    /// shipped arm with redundancy, in the position task and (with seven joints) the pose
    /// task, at random configurations (prismatic joints included: a test arm).
    #[test]
    fn the_analytic_rows_match_differences_of_the_null_gradient() {
        let slide = r#"<robot name="slide">
  <link name="a"/><link name="b"/><link name="c"/><link name="d"/><link name="e"/><link name="f"/>
  <joint name="j1" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" velocity="1" effort="1"/></joint>
  <joint name="j2" type="prismatic"><parent link="b"/><child link="c"/><origin xyz="0.1 0 0.3"/>
    <axis xyz="0 1 0.2"/><limit lower="-0.2" upper="0.4" velocity="1" effort="1"/></joint>
  <joint name="j3" type="revolute"><parent link="c"/><child link="d"/><origin xyz="0.3 0 0" rpy="0.3 0 0"/>
    <axis xyz="0 1 0"/><limit lower="-2" upper="2" velocity="1" effort="1"/></joint>
  <joint name="j4" type="prismatic"><parent link="d"/><child link="e"/><origin xyz="0.2 0 0"/>
    <axis xyz="1 0 0"/><limit lower="0" upper="0.3" velocity="1" effort="1"/></joint>
  <joint name="j5" type="revolute"><parent link="e"/><child link="f"/><origin xyz="0.1 0 0"/>
    <axis xyz="0 0.6 0.8"/><limit lower="-2" upper="2" velocity="1" effort="1"/></joint>
</robot>"#;
        let mut robots: Vec<Robot> = SHIPPED_ROBOTS
            .iter()
            .filter(|(file, _)| file.ends_with(".urdf"))
            .map(|(_, text)| Robot::from_urdf(text, None, None).expect("shipped"))
            .collect();
        robots.push(Robot::from_urdf(slide, None, None).expect("the slide arm"));
        let mut rng = crate::random::SplitMix(0xD1FF);
        let mut compared = 0;
        for robot in &robots {
            let n = robot.dof();
            for m in [3, 6] {
                if n <= m {
                    continue;
                }
                for _ in 0..40 {
                    let q = rng.configuration(robot);
                    let task = if m == 3 {
                        Task::Position(robot.fk(&q))
                    } else {
                        Task::Pose(robot.tool_pose(&q))
                    };
                    let chain = robot.chain(&q);
                    let j = task.jacobian(&chain);
                    let d = split(&j, m, n);
                    let Some((rows, h)) = null_gradient_rows(robot, &chain, &j, &q, m, &d) else {
                        continue;
                    };
                    let (h_alone, _) = null_gradient(robot, &j, &q, m, &d);
                    for b in 0..n - m {
                        assert!((h[b] - h_alone[b]).abs() <= 1e-12 * (1.0 + h_alone[b].abs()));
                    }
                    let step = 1e-6;
                    for k in 0..n {
                        let at = |delta: f64| {
                            let mut qk = q;
                            qk[k] += delta;
                            let jk = task.jacobian(&robot.chain(&qk));
                            null_gradient(robot, &jk, &qk, m, &d).0
                        };
                        let (hi, lo) = (at(step), at(-step));
                        for b in 0..n - m {
                            let numeric = (hi[b] - lo[b]) / (2.0 * step);
                            let analytic = rows[(b, k)];
                            let scale = 1.0 + numeric.abs().max(analytic.abs());
                            assert!(
                                (numeric - analytic).abs() <= 1e-5 * scale,
                                "{} m={m} q={q:?}: ∂h{b}/∂q{k} analytic {analytic}, numeric {numeric}",
                                robot.name()
                            );
                        }
                    }
                    compared += 1;
                }
            }
        }
        assert!(compared > 150, "{compared} configurations compared");
    }
}
