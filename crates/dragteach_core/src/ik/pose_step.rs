//! One differential IK step of the full pose task: the joint change Δq for a small change of
//! the tool frame, `[Δp; Δθ]` (the translation, then the rotation vector, base frame), with
//! or without the null-space term. The per-tick step of the controller in the full pose
//! task ([`crate::TaskSpace::Pose`]); the full solver is [`crate::ik::pose`].
//!
//! The angular rows are weighed by [`ANGULAR_LENGTH_M`], so that the damped least squares
//! balances metres against radians turned at that distance, and the manipulability that sets
//! the damping (Nakamura's, as in [`crate::ik::linalg::damped_pseudo_inverse`]) is in m⁶.
//! Everything is fixed-size: a step allocates nothing.

use nalgebra::{Matrix6, SMatrix, Vector6};

use crate::ik::IkMethod;
use crate::ik::null_space::JointSplit;
use crate::ik::step::{SplitStep, Step, StepKind};
use crate::kinematics::Chain;
use crate::objective;
use crate::robot::{JointVector, MAX_JOINTS, Robot};

/// The tool's change over one step: the translation (m), then the rotation vector (rad).
pub type Twist = Vector6<f64>;

/// The weighted task Jacobian, 6 × joints (columns past the robot's joints are zero).
type PoseJacobian = SMatrix<f64, 6, MAX_JOINTS>;

/// Length the angular rows are weighed by, m: a turn of one radian counts as a translation
/// of this much.
pub const ANGULAR_LENGTH_M: f64 = 0.2;

/// Below this manipulability of the weighted Jacobian, m⁶, the step is damped.
pub const POSE_MANIPULABILITY_DAMPING_START: f64 = 1e-5;

/// Largest damping factor μ, m, reached at a singularity.
pub const POSE_MAX_DAMPING: f64 = 0.03;

/// The damping of the re-solve after joints were locked at their limits, m.
const LOCKED_DAMPING: f64 = 0.01;

/// The weighted Jacobian of a walked chain: `[J_p; ℓ·J_ω]`.
fn weighted_jacobian(chain: &Chain) -> PoseJacobian {
    let mut j = PoseJacobian::zeros();
    for i in 0..chain.dof {
        let v = chain.point_velocity(i, &chain.tool_position);
        let w = chain.turning_axis(i) * ANGULAR_LENGTH_M;
        for r in 0..3 {
            j[(r, i)] = v[r];
            j[(r + 3, i)] = w[r];
        }
    }
    j
}

fn weighted(dx: &Twist) -> Twist {
    let mut e = *dx;
    for r in 3..6 {
        e[r] *= ANGULAR_LENGTH_M;
    }
    e
}

/// `(J Jᵀ + μ²I)` factored, and whether it was damped by more than the floor.
struct Solver {
    j: PoseJacobian,
    chol: Option<nalgebra::Cholesky<f64, nalgebra::U6>>,
    damped: bool,
}

impl Solver {
    fn new(j: PoseJacobian, adaptive: bool, fixed_mu: f64) -> Self {
        let jjt: Matrix6<f64> = j * j.transpose();
        let floor = Matrix6::identity() * 1e-14;
        if adaptive {
            // The factor that gives the manipulability is the solver's too, unless damped.
            let chol = (jjt + floor).cholesky();
            let det = chol.as_ref().map_or(0.0, |c| {
                let l = c.l_dirty();
                (0..6).map(|i| l[(i, i)] * l[(i, i)]).product::<f64>()
            });
            let m = det.max(0.0).sqrt();
            if m >= POSE_MANIPULABILITY_DAMPING_START {
                return Self {
                    j,
                    chol,
                    damped: false,
                };
            }
            let r = m / POSE_MANIPULABILITY_DAMPING_START;
            let mu2 = POSE_MAX_DAMPING * POSE_MAX_DAMPING * (1.0 - r * r);
            return Self {
                j,
                chol: (jjt + floor + Matrix6::identity() * mu2).cholesky(),
                damped: true,
            };
        }
        let reg = jjt + floor + Matrix6::identity() * (fixed_mu * fixed_mu);
        Self {
            j,
            chol: reg.cholesky(),
            damped: false,
        }
    }

    /// `Jᵀ (J Jᵀ + μ²I)⁻¹ e`.
    fn solve(&self, e: &Twist) -> JointVector {
        match &self.chol {
            Some(c) => self.j.transpose() * c.solve(e),
            None => JointVector::zeros(),
        }
    }

    /// `(I − J⁺J) v`.
    fn project_null(&self, v: &JointVector, dof: usize) -> JointVector {
        let mut out = v - self.solve(&(self.j * v));
        for i in dof..MAX_JOINTS {
            out[i] = 0.0;
        }
        out
    }
}

/// A step of the full pose task in its two parts, by the controller's IK method: the
/// damped minimum-norm step `J⁺[Δp; Δθ]`, and with `null_gain` (λ) the self-motion that
/// lowers W on an arm of more than six joints: the augmented Jacobian's
/// ([`crate::ik::null_space`]: Newton on `Nᵀ∇W = 0`, its descent at most λ along each basis
/// vector), or gradient projection (`−(I − J⁺J)∇W`, at most λ radians), the augmented step's
/// fallback at a singularity of its split. DLS takes no null-space term; the paper's sampling
/// has no full pose form and takes the augmented step.
pub fn split(
    robot: &Robot,
    method: IkMethod,
    q: &JointVector,
    chain: &Chain,
    dx: &Twist,
    null_gain: Option<f64>,
) -> SplitStep {
    split_with(
        robot,
        method,
        q,
        chain,
        dx,
        null_gain,
        &mut JointSplit::default(),
    )
}

/// [`split`] keeping the augmented step's split of the joints from one step to the next
/// (the controller's ticks: see [`JointSplit`]).
pub fn split_with(
    robot: &Robot,
    method: IkMethod,
    q: &JointVector,
    chain: &Chain,
    dx: &Twist,
    null_gain: Option<f64>,
    kept: &mut JointSplit,
) -> SplitStep {
    let n = robot.dof();
    let dls = method == IkMethod::Dls;
    let solver = Solver::new(weighted_jacobian(chain), !dls, crate::ik::step::DLS_DAMPING);
    let task = solver.solve(&weighted(dx));
    let mut self_motion = JointVector::zeros();
    let mut damped = solver.damped;
    if let (Some(lambda), false) = (null_gain, dls)
        && n > 6
    {
        let augmented = match method {
            IkMethod::Projection => None,
            _ => crate::ik::null_space::augmented_self_motion(
                robot, 6, q, chain, &task, lambda, kept,
            ),
        };
        match augmented {
            Some((motion, weak)) => {
                self_motion = motion;
                damped |= weak;
            }
            None => {
                let (_, grad, hess) = objective::w_with_derivatives(robot, q);
                let null = solver.project_null(&grad, n);
                self_motion = -(null * crate::ik::step::descent_step_length(&null, &hess, lambda));
                damped |= method != IkMethod::Projection;
            }
        }
    }
    SplitStep {
        task,
        self_motion,
        kind: if damped {
            StepKind::Damped
        } else {
            StepKind::Exact
        },
    }
}

/// Keeps a step of the full pose task inside the joint limits less `margin_rad`: a joint
/// that would pass its limit is locked there and the rest re-solve the task (damped least
/// squares), as [`crate::ik::step::enforce_joint_limits`] does for the position task.
pub fn enforce_joint_limits(
    robot: &Robot,
    q: &JointVector,
    chain: &Chain,
    dx: &Twist,
    step: Step,
    margin_rad: f64,
) -> Step {
    let n = robot.dof();
    let mut dq = step.dq;
    let mut locked = [false; MAX_JOINTS];
    let mut kind = step.kind;
    let bounds = |i: usize| {
        let lo = robot.min()[i] + margin_rad;
        let hi = robot.max()[i] - margin_rad;
        (lo.min(hi), hi.max(lo))
    };
    let inside = (0..n).all(|i| {
        let (lo, hi) = bounds(i);
        (lo..=hi).contains(&(q[i] + dq[i]))
    });
    if inside {
        // The usual case: nothing to lock, nothing to re-solve.
        return step;
    }
    let j = weighted_jacobian(chain);
    let e = weighted(dx);
    for _ in 0..n {
        let mut violated = false;
        for i in 0..n {
            let (lo, hi) = bounds(i);
            let next = q[i] + dq[i];
            if !locked[i] && (next > hi || next < lo) {
                locked[i] = true;
                violated = true;
            }
        }
        if !violated {
            break;
        }
        kind = StepKind::LimitClamped;
        let mut j_free = j;
        let mut dq_locked = JointVector::zeros();
        for i in 0..n {
            if locked[i] {
                let (lo, hi) = bounds(i);
                dq_locked[i] = (q[i] + dq[i]).clamp(lo, hi) - q[i];
                j_free.column_mut(i).fill(0.0);
            }
        }
        let residual = e - j * dq_locked;
        let free = Solver::new(j_free, false, LOCKED_DAMPING).solve(&residual);
        dq = dq_locked;
        for i in 0..n {
            if !locked[i] {
                dq[i] += free[i];
            }
        }
    }
    for i in 0..n {
        let (lo, hi) = bounds(i);
        dq[i] = (q[i] + dq[i]).clamp(lo, hi) - q[i];
        if !dq[i].is_finite() {
            dq[i] = 0.0;
        }
    }
    Step { dq, kind }
}

/// The tool frame's rotation vector for a joint step, to first order: `Σ ω_i Δq_i`.
pub fn rotation_of_step(chain: &Chain, dq: &JointVector) -> nalgebra::Vector3<f64> {
    let mut w = nalgebra::Vector3::zeros();
    for i in 0..chain.dof {
        w += chain.turning_axis(i) * dq[i];
    }
    w
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::SHIPPED_ROBOTS;

    fn panda() -> Robot {
        let (_, text) = SHIPPED_ROBOTS[4];
        Robot::from_urdf(text, None, None).expect("panda")
    }

    #[test]
    fn the_step_moves_the_tool_as_asked_and_the_self_motion_keeps_it() {
        let robot = panda();
        let q = robot
            .joints_from_slice(&[0.3, -0.4, 0.5, -2.0, 0.2, 1.9, -0.6])
            .expect("q");
        let chain = robot.chain(&q);
        let dx = Twist::new(1e-5, -2e-5, 5e-6, 3e-5, -1e-5, 2e-5);
        let s = split(&robot, IkMethod::Augmented, &q, &chain, &dx, Some(1e-3));
        assert_eq!(s.kind, StepKind::Exact);
        let after = robot.chain(&(q + s.task));
        let dp = after.tool_position - chain.tool_position;
        let dr = crate::ik::task::rotation_error(&after.tool_rotation, &chain.tool_rotation);
        // Exact to first order: what is left is second order in the step.
        let second_order = 2.0 * s.task.norm_squared();
        assert!((dp - dx.fixed_rows::<3>(0)).norm() < second_order, "{dp}");
        assert!((dr - dx.fixed_rows::<3>(3)).norm() < second_order, "{dr}");
        // The self-motion moves joints but not the tool (to first order), and lowers W.
        assert!(s.self_motion.norm() > 1e-6);
        let tool = rotation_of_step(&chain, &s.self_motion).norm()
            + (crate::kinematics::jacobian_of(&chain) * s.self_motion).norm();
        assert!(tool < 1e-9 * s.self_motion.norm().max(1.0), "{tool}");
        let w0 = objective::w(&robot, &q);
        assert!(objective::w(&robot, &(q + s.self_motion)) < w0);
        // DLS takes none.
        let d = split(&robot, IkMethod::Dls, &q, &chain, &dx, Some(1e-3));
        assert_eq!(d.self_motion, JointVector::zeros());
    }

    #[test]
    fn a_joint_at_its_limit_is_locked_and_the_rest_take_the_task() {
        let robot = panda();
        let mut q = robot
            .joints_from_slice(&[0.3, -0.4, 0.5, -2.0, 0.2, 1.9, -0.6])
            .expect("q");
        q[0] = robot.max()[0] - 0.0105;
        let chain = robot.chain(&q);
        // Around the base axis, toward the base joint's limit.
        let p = chain.tool_position;
        let t = nalgebra::Vector3::new(-p.y, p.x, 0.0).normalize() * 3e-3;
        let dx = Twist::new(t.x, t.y, t.z, 0.0, 0.0, 0.0);
        let s = split(&robot, IkMethod::Augmented, &q, &chain, &dx, None).step();
        assert!(
            q[0] + s.dq[0] > robot.max()[0] - 0.01,
            "the free step passes the limit"
        );
        let st = enforce_joint_limits(&robot, &q, &chain, &dx, s, 0.01);
        assert_eq!(st.kind, StepKind::LimitClamped);
        for i in 0..7 {
            let next = q[i] + st.dq[i];
            assert!(next <= robot.max()[i] - 0.01 + 1e-12 && next >= robot.min()[i] + 0.01);
        }
        let after = robot.chain(&(q + st.dq));
        let moved = after.tool_position - chain.tool_position;
        // The other joints take up most of the motion.
        assert!(moved.dot(&t) > 0.5 * t.norm_squared(), "{moved}");
    }
}
