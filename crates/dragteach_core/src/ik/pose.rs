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
//! (the rows `∂(Nᵀ∇W)/∂q` by forward differences of `Nᵀ∇W`, one chain walk per joint),
//! which converges to the target and to a W-stationary point of its self-motion at once.
//!
//! Each start first reaches the target by Levenberg-Marquardt on the task alone (damped
//! least squares whose damping falls after a step that brought the tool closer and rises
//! after one that did not; a joint at a limit that a step would push past is locked there
//! and the step solved again without it), which converges from far and through kinematic
//! singularities. From there the augmented Newton steps make W stationary along the
//! self-motion, a step that would leave the target by more than [`OPTIMIZE_DRIFT`] halved;
//! they stop where the system is singular (an algorithmic singularity) and keep the last
//! iterate on the target. A 6-joint arm in full pose (`r = 0`) has no self-motion: the first
//! phase is its whole solve. Each step is held to [`MAX_STEP_RAD`] a joint and to the limits.
//!
//! The solve starts from `from` when given, the home pose, then random configurations
//! within the limits (a fixed stream: the same target gives the same answer), and keeps the
//! first that converges; a target none reaches gets the closest pose found, `converged:
//! false`.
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
use crate::objective;
use crate::random::SplitMix;
use crate::robot::{JointVector, MAX_JOINTS, Robot};

/// The largest change of one joint in one step, radians (metres for a slide): Newton's
/// step is trusted this far.
pub const MAX_STEP_RAD: f64 = 0.4;

/// The step of the forward differences of `Nᵀ∇W`, radians.
const DIFFERENCE_STEP_RAD: f64 = 1e-7;

/// Below this reciprocal condition estimate the augmented system is taken as singular
/// and the damped step is used.
const SINGULAR_PIVOT: f64 = 1e-9;

/// How far (metres plus radians) a W step may leave the target (the next takes it back).
pub const OPTIMIZE_DRIFT: f64 = 0.01;

/// How often a W step that leaves the target further than that is halved.
const MAX_HALVINGS: usize = 8;

/// Levenberg-Marquardt's damping, squared, at each start, and its bounds (units of J Jᵀ:
/// m² and rad²).
const LM_INITIAL_DAMPING_SQ: f64 = 1e-3;
const LM_MIN_DAMPING_SQ: f64 = 1e-12;
const LM_MAX_DAMPING_SQ: f64 = 1e3;
/// The damping's change after a step that brought the tool closer, and after one that did
/// not.
const LM_DECREASE: f64 = 0.1;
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
}

type Square = SMatrix<f64, MAX_JOINTS, MAX_JOINTS>;
pub(crate) type Rows = SVector<f64, MAX_JOINTS>;

/// Where one iterate stands: the task's error and Jacobian, the W terms.
struct Point {
    error: TaskError,
    jacobian: TaskJacobian,
    /// `Nᵀ∇W`, one entry per free joint.
    h: Rows,
    /// The joints of B (the free ones), in order; the rest are A.
    free: [usize; MAX_JOINTS],
    /// Whether the split's `J_A` is invertible.
    split_ok: bool,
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

impl Point {
    fn at(
        robot: &Robot,
        task: &Task,
        q: &JointVector,
        dependent: Option<&[bool; MAX_JOINTS]>,
    ) -> Self {
        let chain = robot.chain(q);
        let error = task.error(&chain);
        let jacobian = task.jacobian(&chain);
        let (m, n) = (task.dimension(), robot.dof());
        let mut point = Self {
            error,
            jacobian,
            h: Rows::zeros(),
            free: [0; MAX_JOINTS],
            split_ok: true,
        };
        if n > m {
            let chosen = match dependent {
                Some(d) => *d,
                None => split(&jacobian, m, n),
            };
            let (h, ok) = null_gradient(robot, &jacobian, q, m, &chosen);
            point.h = h;
            point.split_ok = ok;
            let mut b = 0;
            for (c, dep) in chosen.iter().enumerate().take(n) {
                if !dep {
                    point.free[b] = c;
                    b += 1;
                }
            }
        }
        point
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

/// The dependent joints of a point's split.
fn dependent_of(point: &Point, n: usize, r: usize) -> [bool; MAX_JOINTS] {
    let mut d = [false; MAX_JOINTS];
    for v in d.iter_mut().take(n) {
        *v = true;
    }
    for &c in point.free.iter().take(r) {
        d[c] = false;
    }
    d
}

/// One augmented Newton step from `q` (None where the system is singular).
fn augmented_step(
    robot: &Robot,
    task: &Task,
    q: &JointVector,
    point: &Point,
    optimize: bool,
) -> Option<JointVector> {
    let (m, n) = (task.dimension(), robot.dof());
    let r = n - m;
    let mut a = Square::identity();
    let mut rhs = Rows::zeros();
    for row in 0..m {
        for c in 0..n {
            a[(row, c)] = point.jacobian[(row, c)];
        }
        rhs[row] = point.error[row];
    }
    if r > 0 {
        if !point.split_ok {
            return None;
        }
        let dependent = dependent_of(point, n, r);
        for k in 0..n {
            let mut qk = *q;
            qk[k] += DIFFERENCE_STEP_RAD;
            // Only Nᵀ∇W is needed there: the chain and the Jacobian, not the task's error.
            let jacobian = task.jacobian(&robot.chain(&qk));
            let (moved, ok) = null_gradient(robot, &jacobian, &qk, m, &dependent);
            if !ok {
                return None;
            }
            for b in 0..r {
                a[(m + b, k)] = (moved[b] - point.h[b]) / DIFFERENCE_STEP_RAD;
            }
        }
        for b in 0..r {
            rhs[m + b] = if optimize { -point.h[b] } else { 0.0 };
        }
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
    let dq = lu.solve(&rhs)?;
    dq.iter().all(|v| v.is_finite()).then_some(dq)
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
    let mut jjt = j * j.transpose();
    for i in 0..6 {
        jjt[(i, i)] += if i < m { damping_sq } else { 1.0 };
    }
    let Some(inv) = jjt.try_inverse() else {
        return JointVector::zeros();
    };
    let pinv = j.transpose() * inv;
    let mut dq = pinv * point.error;
    for (c, v) in dq.iter_mut().enumerate() {
        if c >= n || locked[c] {
            *v = 0.0;
        }
    }
    dq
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
        let norm_h = |p: &Point| p.h.iter().take(r).map(|v| v * v).sum::<f64>().sqrt();
        let mut point = Point::at(self, task, &q, None);
        let mut damping_sq = LM_INITIAL_DAMPING_SQ;
        let mut left = options.max_iterations;
        // Reach.
        while left > 0 && !reached(point.errors(task)) {
            left -= 1;
            *iterations += 1;
            let errors = point.errors(task);
            let mut dq = damped_step_within_limits(self, task, &q, &point, damping_sq);
            let largest = largest_entry(&dq, n);
            let next = self.stepped(&q, &mut dq, largest);
            let next_point = Point::at(self, task, &next, None);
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
                stationarity: norm_h(&point),
                iterations: 0,
                starts: 1,
                converged: false,
            };
        }
        // Optimize W along the self-motion, keeping the target: Newton on the target and
        // `Nᵀ∇W = 0` together. A step along the self-motion leaves the target by its
        // square, which the next step takes back; the answer is the last iterate on it.
        let mut best = (q, errors, norm_h(&point));
        if options.optimize && r > 0 {
            while left > 0 {
                left -= 1;
                let Some(mut dq) = augmented_step(self, task, &q, &point, true) else {
                    break; // singular: the target is held, W as it is
                };
                let largest = largest_entry(&dq, n);
                *iterations += 1;
                // A long step along the curved self-motion leaves the target by its square:
                // halved until it stays near it.
                let mut tried = self.stepped(&q, &mut dq, largest);
                let mut tried_point = Point::at(self, task, &tried, None);
                let mut halvings = 0;
                while merit(tried_point.errors(task)) > OPTIMIZE_DRIFT && halvings < MAX_HALVINGS {
                    halvings += 1;
                    dq *= 0.5;
                    tried = self.stepped(&q, &mut dq, 0.0);
                    tried_point = Point::at(self, task, &tried, None);
                }
                if merit(tried_point.errors(task)) > OPTIMIZE_DRIFT {
                    break; // keep the last iterate on the target
                }
                q = tried;
                point = tried_point;
                let errors = point.errors(task);
                if reached(errors) && self.within_limits(&q) {
                    best = (q, errors, norm_h(&point));
                    if largest < 1e-9 {
                        break;
                    }
                }
            }
        }
        let (q, (ep, eo), h) = best;
        PoseSolution {
            q,
            position_error_m: ep,
            orientation_error_rad: eo,
            w: objective::w(self, &q),
            stationarity: h,
            iterations: 0,
            starts: 1,
            converged: true,
        }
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
