//! One differential IK step: the joint change Δq for a small Cartesian change ΔP, with or
//! without the null-space (configuration optimization) term. These are the per-tick steps of
//! the controller and the iterations of the full solvers.

use std::f64::consts::PI;

use crate::Vec3;
use crate::ik::IkMethod;
use crate::ik::geometric::{planar_parameters, solve_planar};
use crate::ik::linalg::{NullSpaceProbe, damped_pseudo_inverse, project_null};
use crate::ik::null_space::JointSplit;
use crate::kinematics::{Chain, Jacobian, jacobian_of};
use crate::objective;
use crate::robot::{JointVector, Robot};

/// Along the self-motion, the augmented step divides by the curvature `h = J_N·n`. Where h
/// is smaller than this (an algorithmic singularity of J_a, or W concave along the
/// self-motion) it uses this value instead, which turns the Newton step into a bounded
/// descent step.
pub const MIN_SELF_MOTION_CURVATURE: f64 = 0.05;

/// How a step was computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StepKind {
    /// The method's own formula, well conditioned.
    Exact,
    /// Near a kinematic or algorithmic singularity: damped least squares (and a bounded
    /// null-space descent) took over.
    Damped,
    /// Joints at their limits were locked and the task re-solved with the others.
    LimitClamped,
}

/// The result of one step.
#[derive(Debug, Clone, Copy)]
pub struct Step {
    /// The joint change.
    pub dq: JointVector,
    /// How it was computed.
    pub kind: StepKind,
}

/// Pieces of the current configuration every step needs.
#[derive(Debug, Clone, Copy)]
pub struct Linearization {
    /// The walked chain.
    pub chain: Chain,
    /// Its Jacobian.
    pub j: Jacobian,
}

impl Linearization {
    /// Walks the chain at q.
    pub fn new(robot: &Robot, q: &JointVector) -> Self {
        let chain = robot.chain(q);
        Self {
            j: jacobian_of(&chain),
            chain,
        }
    }
}

/// A step in its two parts: the task's (`J⁺ΔP`, the minimum-norm step) and the self-motion
/// the null-space term adds (zero without it). `task + self_motion` is the method's step.
#[derive(Debug, Clone, Copy)]
pub struct SplitStep {
    /// The minimum-norm part that moves the task.
    pub task: JointVector,
    /// The null-space part (configuration optimization).
    pub self_motion: JointVector,
    /// How it was computed.
    pub kind: StepKind,
}

impl SplitStep {
    /// The whole step.
    pub fn step(&self) -> Step {
        Step {
            dq: self.task + self.self_motion,
            kind: self.kind,
        }
    }
}

fn exact_or_damped(damped: bool) -> StepKind {
    if damped {
        StepKind::Damped
    } else {
        StepKind::Exact
    }
}

/// Augmented-Jacobian step: solves `J_a Δq = [ΔP; −λ g]` with `J_a = [J; J_N]`, written as
/// `Δq = J⁺ΔP + α n`, `α = (−λ g − J_N J⁺ ΔP) / (J_N n)` (the same solution, and it makes the
/// singular cases explicit). `null_gain = None` gives the minimum-norm step `J⁺ΔP`.
pub fn augmented(
    robot: &Robot,
    q: &JointVector,
    lin: &Linearization,
    dp: &Vec3,
    null_gain: Option<f64>,
) -> Step {
    augmented_split(robot, q, lin, dp, null_gain).step()
}

/// [`augmented`] in its two parts.
pub fn augmented_split(
    robot: &Robot,
    q: &JointVector,
    lin: &Linearization,
    dp: &Vec3,
    null_gain: Option<f64>,
) -> SplitStep {
    augmented_split_with(robot, q, lin, dp, null_gain, &mut JointSplit::default())
}

/// [`augmented_split`] keeping the split of the joints of an arm of more than four joints
/// from one step to the next ([`JointSplit`]).
pub fn augmented_split_with(
    robot: &Robot,
    q: &JointVector,
    lin: &Linearization,
    dp: &Vec3,
    null_gain: Option<f64>,
    kept: &mut JointSplit,
) -> SplitStep {
    let (pinv, damped) = damped_pseudo_inverse(&lin.j);
    let dq_task = pinv * dp;
    let Some(lambda) = null_gain else {
        return SplitStep {
            task: dq_task,
            self_motion: JointVector::zeros(),
            kind: exact_or_damped(damped),
        };
    };
    let (_, grad, hess) = objective::w_with_derivatives(robot, q);
    if let Some(probe) = NullSpaceProbe::new(&lin.chain, &lin.j, &grad) {
        let h = probe.jn_dot(&lin.chain, &lin.j, &grad, &hess, &probe.n);
        let weak = h < MIN_SELF_MOTION_CURVATURE;
        let h_eff = if weak { MIN_SELF_MOTION_CURVATURE } else { h };
        // The descent part has a trust region: at most λ radians along n per step.
        let alpha_descent = (-lambda * probe.g / h_eff).clamp(-lambda, lambda);
        let coupling = if dq_task.amax() > 0.0 {
            probe.jn_dot(&lin.chain, &lin.j, &grad, &hess, &dq_task)
        } else {
            0.0
        };
        let alpha = alpha_descent - coupling / h_eff;
        return SplitStep {
            task: dq_task,
            self_motion: probe.n * alpha,
            kind: exact_or_damped(damped || weak),
        };
    }
    // More than four joints: the augmented step generalized to any redundancy.
    if robot.dof() > 4
        && let Some((motion, weak)) = crate::ik::null_space::augmented_self_motion(
            robot, 3, q, &lin.chain, &dq_task, lambda, kept,
        )
    {
        return SplitStep {
            task: dq_task,
            self_motion: motion,
            kind: exact_or_damped(damped || weak),
        };
    }
    // No usable constraint row (3 joints, or singular): gradient projection.
    let null = project_null(&lin.j, &pinv, &grad, robot.dof());
    SplitStep {
        task: dq_task,
        self_motion: -(null * descent_step_length(&null, &hess, lambda)),
        kind: exact_or_damped(damped || robot.dof() >= 4),
    }
}

/// Length t of a descent step `−t v` along the projected gradient v: at most λ radians
/// (the same trust region as the augmented step), and never past the minimum of W along the
/// line, `t* = |v|² / (vᵀ H v)` (exact to second order: W is separable, H its diagonal
/// Hessian), so a null-space step does not raise W.
pub(crate) fn descent_step_length(v: &JointVector, hess_diag: &JointVector, lambda: f64) -> f64 {
    let vv = v.norm_squared();
    let trust = lambda / vv.sqrt().max(1.0);
    let vhv: f64 = v.iter().zip(hess_diag.iter()).map(|(a, h)| a * a * h).sum();
    if vhv > 0.0 {
        trust.min(vv / vhv)
    } else {
        trust
    }
}

/// Gradient-projection step (Liégeois): `Δq = J⁺ΔP − λ (I − J⁺J) ∇W`, the null-space part
/// limited to λ radians per step.
pub fn projection(
    robot: &Robot,
    q: &JointVector,
    lin: &Linearization,
    dp: &Vec3,
    null_gain: Option<f64>,
) -> Step {
    projection_split(robot, q, lin, dp, null_gain).step()
}

/// [`projection`] in its two parts.
pub fn projection_split(
    robot: &Robot,
    q: &JointVector,
    lin: &Linearization,
    dp: &Vec3,
    null_gain: Option<f64>,
) -> SplitStep {
    let (pinv, damped) = damped_pseudo_inverse(&lin.j);
    let task = pinv * dp;
    let mut self_motion = JointVector::zeros();
    if let Some(lambda) = null_gain {
        let (_, grad, hess) = objective::w_with_derivatives(robot, q);
        let null = project_null(&lin.j, &pinv, &grad, robot.dof());
        self_motion = -(null * descent_step_length(&null, &hess, lambda));
    }
    SplitStep {
        task,
        self_motion,
        kind: exact_or_damped(damped),
    }
}

/// Damping of the plain DLS step (metres).
pub const DLS_DAMPING: f64 = 0.01;

/// Damped least squares: `Δq = Jᵀ (J Jᵀ + μ² I)⁻¹ ΔP`, no null-space term.
pub fn dls(lin: &Linearization, dp: &Vec3) -> Step {
    dls_with_jacobian(&lin.j, dp)
}

/// [`dls`] for a Jacobian alone.
fn dls_with_jacobian(j: &Jacobian, dp: &Vec3) -> Step {
    let jjt = j * j.transpose();
    let (pinv, _) =
        crate::ik::linalg::fixed_damping_pseudo_inverse(j, &jjt, DLS_DAMPING * DLS_DAMPING);
    Step {
        dq: pinv * dp,
        kind: StepKind::Exact,
    }
}

/// Window (radians of ε) the per-tick sampling step searches around the current ε.
pub const SAMPLING_WINDOW_RAD: f64 = 0.02;
/// Samples in that window.
pub const SAMPLING_WINDOW_COUNT: usize = 9;

/// The paper's geometric method as a step: solve the geometric IK at `P + ΔP`, on the
/// current branch and elbow, for ε sampled in a small window around the current ε, keeping
/// the lowest W (or the current ε when `null_gain` is `None`). Falls back to DLS where the
/// robot lacks the planar structure or no sample is valid.
pub fn sampling(
    robot: &Robot,
    q: &JointVector,
    lin: &Linearization,
    dp: &Vec3,
    null_gain: Option<f64>,
) -> Step {
    let Some(s) = robot.planar_structure() else {
        return Step {
            kind: StepKind::Damped,
            ..dls(lin, dp)
        };
    };
    let target = lin.chain.tool_position + dp;
    let (branch, elbow, eps0) = planar_parameters(s, q, &lin.chain.tool_position);
    let mut best: Option<(JointVector, f64)> = None;
    let count = if null_gain.is_some() {
        SAMPLING_WINDOW_COUNT
    } else {
        1
    };
    for k in 0..count {
        let offset = if count == 1 {
            0.0
        } else {
            SAMPLING_WINDOW_RAD * (2.0 * k as f64 / (count - 1) as f64 - 1.0)
        };
        // On the base axis, the base keeps its angle.
        let theta1 = q[0] + s.offsets[0];
        let Some(mut cand) = solve_planar(robot, s, &target, branch, elbow, eps0 + offset, theta1)
        else {
            continue;
        };
        // Keep each joint on the turn nearest the current value.
        for i in 0..4 {
            let d = (cand[i] - q[i] + PI).rem_euclid(2.0 * PI) - PI;
            cand[i] = q[i] + d;
        }
        if !robot.within_limits(&cand) {
            continue;
        }
        let w = objective::w(robot, &cand);
        if best.as_ref().is_none_or(|(_, bw)| w < *bw) {
            best = Some((cand, w));
        }
    }
    match best {
        Some((cand, _)) => Step {
            dq: cand - q,
            kind: StepKind::Exact,
        },
        None => Step {
            kind: StepKind::Damped,
            ..dls(lin, dp)
        },
    }
}

/// A method's step in its two parts. For the paper's sampling, the task part is the step at
/// the current ε and the self-motion what the sampled ε adds.
pub fn split(
    robot: &Robot,
    method: IkMethod,
    q: &JointVector,
    lin: &Linearization,
    dp: &Vec3,
    null_gain: Option<f64>,
) -> SplitStep {
    split_with(
        robot,
        method,
        q,
        lin,
        dp,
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
    lin: &Linearization,
    dp: &Vec3,
    null_gain: Option<f64>,
    kept: &mut JointSplit,
) -> SplitStep {
    match method {
        IkMethod::Augmented => augmented_split_with(robot, q, lin, dp, null_gain, kept),
        IkMethod::Projection => projection_split(robot, q, lin, dp, null_gain),
        IkMethod::Dls => {
            let st = dls(lin, dp);
            SplitStep {
                task: st.dq,
                self_motion: JointVector::zeros(),
                kind: st.kind,
            }
        }
        IkMethod::Sampling => {
            let plain = sampling(robot, q, lin, dp, None);
            if null_gain.is_none() {
                return SplitStep {
                    task: plain.dq,
                    self_motion: JointVector::zeros(),
                    kind: plain.kind,
                };
            }
            let opt = sampling(robot, q, lin, dp, null_gain);
            SplitStep {
                task: plain.dq,
                self_motion: opt.dq - plain.dq,
                kind: opt.kind,
            }
        }
    }
}

/// Dispatches to the step of a method.
pub fn step(
    robot: &Robot,
    method: IkMethod,
    q: &JointVector,
    lin: &Linearization,
    dp: &Vec3,
    null_gain: Option<f64>,
) -> Step {
    match method {
        IkMethod::Augmented => augmented(robot, q, lin, dp, null_gain),
        IkMethod::Projection => projection(robot, q, lin, dp, null_gain),
        IkMethod::Dls => dls(lin, dp),
        IkMethod::Sampling => sampling(robot, q, lin, dp, null_gain),
    }
}

/// Makes a step safe to take: no joint passes `[min + margin, max − margin]`. Joints a step
/// would push past a limit are stopped at it and locked, and the Cartesian step is re-solved
/// with the remaining joints (damped least squares), up to once per joint.
pub fn enforce_joint_limits(
    robot: &Robot,
    q: &JointVector,
    lin: &Linearization,
    dp: &Vec3,
    step: Step,
    margin_rad: f64,
) -> Step {
    enforce_joint_limits_with_jacobian(robot, q, &lin.j, dp, step, margin_rad)
}

/// [`enforce_joint_limits`] for a Jacobian alone (all it needs of the linearization).
pub fn enforce_joint_limits_with_jacobian(
    robot: &Robot,
    q: &JointVector,
    j: &Jacobian,
    dp: &Vec3,
    step: Step,
    margin_rad: f64,
) -> Step {
    let n = robot.dof();
    let mut dq = step.dq;
    let mut locked = [false; crate::MAX_JOINTS];
    let mut kind = step.kind;
    for _ in 0..n {
        let mut violated = false;
        for i in 0..n {
            let lo = robot.min()[i] + margin_rad;
            let hi = robot.max()[i] - margin_rad;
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
        // Locked joints move only as far as their limit; the rest take up the task.
        let mut j_free = *j;
        let mut dq_locked = JointVector::zeros();
        for i in 0..n {
            if locked[i] {
                let lo = robot.min()[i] + margin_rad;
                let hi = robot.max()[i] - margin_rad;
                dq_locked[i] = (q[i] + dq[i]).clamp(lo.min(hi), hi.max(lo)) - q[i];
                j_free.column_mut(i).fill(0.0);
            }
        }
        let residual = dp - j * dq_locked;
        let free = dls_with_jacobian(&j_free, &residual);
        dq = dq_locked;
        for i in 0..n {
            if !locked[i] {
                dq[i] += free.dq[i];
            }
        }
    }
    // Final guarantee, whatever the re-solve did.
    for i in 0..n {
        let lo = robot.min()[i] + margin_rad;
        let hi = robot.max()[i] - margin_rad;
        dq[i] = (q[i] + dq[i]).clamp(lo.min(hi), hi.max(lo)) - q[i];
        if !dq[i].is_finite() {
            dq[i] = 0.0;
        }
    }
    Step { dq, kind }
}

/// Scales a step uniformly so that no joint exceeds `max_delta[i]`; returns the factor.
pub fn scale_to_joint_speed(robot: &Robot, dq: &mut JointVector, max_delta: &JointVector) -> f64 {
    let mut factor: f64 = 1.0;
    for i in 0..robot.dof() {
        let d = dq[i].abs();
        if d > max_delta[i] {
            factor = factor.min(max_delta[i] / d);
        }
    }
    if factor < 1.0 {
        *dq *= factor;
    }
    factor
}
