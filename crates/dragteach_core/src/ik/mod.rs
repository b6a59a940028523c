//! Inverse kinematics: from a target point to joint angles.
//!
//! Four methods, so they can be compared:
//! - [`IkMethod::Augmented`]: Newton iterations on the augmented (extended) Jacobian
//!   `J_a = [J; ∂(nᵀ∇W)/∂q]` (eq. 19-29), seeded by the geometric IK: converges to the target
//!   *and* to a minimum of W along the self-motion.
//! - [`IkMethod::Projection`]: classic gradient projection, `Δq = J⁺e − k(I − J⁺J)∇W`.
//! - [`IkMethod::Dls`]: damped least squares, position only.
//! - [`IkMethod::Sampling`]: the paper's geometric IK (eq. 4-18) with ε densely sampled.
//!
//! All start from the same seeds: the `from` configuration if given, then the geometric IK
//! at a few ε on each branch (the q2, q3 limits split the joint space, so a single start
//! fails on about a third of the targets), then generic seeds for robots without the
//! paper's structure.

pub mod geometric;
pub mod linalg;
pub mod null_space;
mod planar_step;
pub mod pose;
pub mod pose_step;
pub mod step;
pub mod swept;
pub mod task;

use serde::Serialize;

use crate::Vec3;
use crate::error::IkError;
use crate::objective::{self, JointTerm};
use crate::planar_kinematics::PlanarPose;
use crate::robot::{JointVector, MAX_JOINTS, PlanarStructure, Robot};
use step::Linearization;

/// Which IK method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IkMethod {
    /// Augmented-Jacobian Newton with joint-limit avoidance (the paper's eq. 19-29).
    Augmented,
    /// Gradient projection of ∇W onto the null space.
    Projection,
    /// Damped least squares, no secondary objective.
    Dls,
    /// The paper's geometric IK with ε sampled.
    Sampling,
}

impl IkMethod {
    /// Every method, in the order they are reported.
    pub const ALL: [IkMethod; 4] = [
        IkMethod::Augmented,
        IkMethod::Projection,
        IkMethod::Dls,
        IkMethod::Sampling,
    ];

    /// The method's name on the command line and in the protocol.
    pub fn name(self) -> &'static str {
        match self {
            IkMethod::Augmented => "augmented",
            IkMethod::Projection => "projection",
            IkMethod::Dls => "dls",
            IkMethod::Sampling => "sampling",
        }
    }

    /// Parses a name as given by [`IkMethod::name`].
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.name() == name)
    }
}

impl std::fmt::Display for IkMethod {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Options of a full IK solve.
#[derive(Debug, Clone, PartialEq)]
pub struct IkOptions {
    /// The method.
    pub method: IkMethod,
    /// A configuration to start from (tried first).
    pub from: Option<JointVector>,
    /// Position error below which a solve counts as converged, metres.
    pub tolerance_m: f64,
    /// Iteration cap per seed for the iterative methods.
    pub max_iterations: usize,
    /// Samples of ε per branch for the sampling method (dense: 0.5° by default).
    pub samples_per_branch: usize,
}

impl IkOptions {
    /// Defaults for a method.
    pub fn new(method: IkMethod) -> Self {
        Self {
            method,
            from: None,
            tolerance_m: 1e-6,
            max_iterations: 30,
            samples_per_branch: 720,
        }
    }

    /// Starts from a configuration.
    pub fn from_configuration(mut self, q: JointVector) -> Self {
        self.from = Some(q);
        self
    }
}

/// Why a solve ended.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum IkStatus {
    /// Reached the target within tolerance and within limits.
    Converged,
    /// No configuration found within limits reaches the target within tolerance;
    /// `closest_m` is the nearest point found that the arm can reach.
    Unreachable {
        /// The closest reachable point.
        closest_m: [f64; 3],
    },
}

impl IkStatus {
    /// `Converged` when `converged`, else `Unreachable` with `reached` as the closest point.
    fn of(converged: bool, reached: &Vec3) -> Self {
        if converged {
            Self::Converged
        } else {
            Self::Unreachable {
                closest_m: [reached.x, reached.y, reached.z],
            }
        }
    }
}

/// The result of a full solve. When `converged` is false, `q` is the configuration of the
/// closest point found (within limits) and `status` is [`IkStatus::Unreachable`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkSolution {
    /// Joint angles (within limits).
    pub q: JointVector,
    /// `|f(q) − target|`.
    pub position_error_m: f64,
    /// W(q).
    pub w: f64,
    /// Iterations (or geometric evaluations for sampling), all seeds together.
    pub iterations: usize,
    /// Reached within tolerance.
    pub converged: bool,
    /// Why it ended.
    pub status: IkStatus,
}

/// Coarse ε samples per branch used to seed the iterative methods.
pub const SEED_SAMPLES_PER_BRANCH: usize = 12;
/// Another branch is also refined when its seed's W is below this factor times the W of the
/// best solution so far (its seed sits near its minimum)...
pub const SECOND_BRANCH_FACTOR: f64 = 1.001;
/// ... or below this factor when its seed is at the edge of a valid interval, where its W
/// says less about the branch's minimum...
pub const EDGE_SEED_FACTOR: f64 = 1.05;
/// ... or this one where the iteration gives up early on seeds that cannot win (the
/// augmented method with the closed-form kinematics, see [`GIVE_UP_CLOSE_M`]): refining them
/// is cheap there.
const EDGE_SEED_FACTOR_GIVING_UP: f64 = 1.1;

/// The planar Newton iteration stops after a full step shorter than
/// [`NEWTON_CLOSE_STEP_RAD`] taken from an error below this (metres): quadratic convergence
/// leaves an error of the order of the step's square, about 1e-10 m (the solution's error is
/// then measured, not assumed).
const NEWTON_CLOSE_M: f64 = 1e-5;
/// See [`NEWTON_CLOSE_M`].
const NEWTON_CLOSE_STEP_RAD: f64 = 1e-5;

/// The largest |Δq_i| of a 4-joint step (NaN when any is NaN).
#[inline]
fn amax4(dq: &JointVector) -> f64 {
    let mut m: f64 = 0.0;
    for &v in dq.iter().take(4) {
        let a = v.abs();
        if a > m || a.is_nan() {
            m = a;
        }
    }
    m
}

/// A further seed's iteration gives up (see [`Robot::refine`]) only within this distance of
/// the target (metres), where its quadratic model of W along the self-motion is good.
const GIVE_UP_CLOSE_M: f64 = 1e-4;

/// Up to this many seeds per solve.
const MAX_SEEDS: usize = 16;

/// A small fixed list of seeds, ordered by preference.
struct Seeds {
    q: [JointVector; MAX_SEEDS],
    w: [f64; MAX_SEEDS],
    branch: [u8; MAX_SEEDS],
    near_minimum: [bool; MAX_SEEDS],
    len: usize,
}

impl Seeds {
    fn new() -> Self {
        Self {
            q: [JointVector::zeros(); MAX_SEEDS],
            w: [0.0; MAX_SEEDS],
            branch: [0; MAX_SEEDS],
            near_minimum: [false; MAX_SEEDS],
            len: 0,
        }
    }
    fn push(&mut self, q: JointVector, w: f64, branch: u8, near_minimum: bool) {
        if self.len < MAX_SEEDS {
            self.q[self.len] = q;
            self.w[self.len] = w;
            self.branch[self.len] = branch;
            self.near_minimum[self.len] = near_minimum;
            self.len += 1;
        }
    }
}

/// Generic seeds for robots without the planar structure: the home pose, the middle of the
/// ranges, then a Halton sequence over the joint box.
fn generic_seed(robot: &Robot, k: usize) -> JointVector {
    match k {
        0 => robot.home(),
        1 => (robot.min() + robot.max()) * 0.5,
        _ => {
            const PRIMES: [usize; MAX_JOINTS] = [2, 3, 5, 7, 11, 13, 17, 19];
            let mut q = JointVector::zeros();
            for i in 0..robot.dof() {
                let (mut f, mut r, mut idx) = (1.0, 0.0, k - 1);
                while idx > 0 {
                    f /= PRIMES[i] as f64;
                    r += f * (idx % PRIMES[i]) as f64;
                    idx /= PRIMES[i];
                }
                // Stay a little inside the limits.
                let (lo, hi) = (robot.min()[i], robot.max()[i]);
                q[i] = lo + (hi - lo) * (0.05 + 0.9 * r);
            }
            q
        }
    }
}

const GENERIC_SEEDS: usize = 12;

impl Robot {
    /// Solves the IK for a target point.
    ///
    /// Never returns a configuration outside the joint limits; an unreachable target gives
    /// `converged == false` with the closest point found.
    ///
    /// # Examples
    /// ```
    /// use dragteach_core::{Robot, ik::{IkMethod, IkOptions, IkStatus}};
    /// let robot = Robot::paper_arm();
    /// let far = nalgebra::Vector3::new(2.0, 0.0, 0.3);
    /// let s = robot.solve_ik(&far, &IkOptions::new(IkMethod::Augmented))?;
    /// assert!(!s.converged);
    /// assert!(matches!(s.status, IkStatus::Unreachable { .. }));
    /// # Ok::<(), dragteach_core::IkError>(())
    /// ```
    pub fn solve_ik(&self, target: &Vec3, options: &IkOptions) -> Result<IkSolution, IkError> {
        if !target.iter().all(|v| v.is_finite()) {
            return Err(IkError::NonFiniteTarget {
                x: target.x,
                y: target.y,
                z: target.z,
            });
        }
        if let Some(from) = &options.from {
            self.check_limits(from)?;
        }
        match options.method {
            IkMethod::Sampling => self.solve_sampling(target, options),
            method => Ok(self.solve_iterative(target, options, method)),
        }
    }

    fn solve_sampling(&self, target: &Vec3, options: &IkOptions) -> Result<IkSolution, IkError> {
        let Some(s) = self.planar_structure() else {
            return Err(IkError::Unsupported {
                method: "sampling",
                reason: "the geometric IK needs the paper's structure (base yaw, then a planar three-link chain)",
            });
        };
        let base = self.base_angle_on_axis(s, options);
        let (best, evaluated) =
            geometric::sample_best(self, s, target, options.samples_per_branch.max(1), base);
        match best {
            Some((q, w)) => {
                let p = self.fk(&q);
                let err = (p - target).norm();
                let converged = err < options.tolerance_m;
                Ok(IkSolution {
                    q,
                    position_error_m: err,
                    w,
                    iterations: evaluated,
                    converged,
                    status: IkStatus::of(converged, &p),
                })
            }
            None => Ok(self.closest(target, options, evaluated)),
        }
    }

    /// The base angle θ1 for a target on the base axis, where any reaches it: the given
    /// configuration's, else the middle of the base joint's range, where its term of W is
    /// least.
    fn base_angle_on_axis(&self, s: &PlanarStructure, options: &IkOptions) -> f64 {
        let q1 = options
            .from
            .map_or(0.5 * (self.min()[0] + self.max()[0]), |q| q[0]);
        q1 + s.offsets[0]
    }

    /// Seeds for the iterative methods, into an empty list (filled in place: it is large).
    fn seeds(&self, target: &Vec3, options: &IkOptions, method: IkMethod, seeds: &mut Seeds) {
        if let Some(from) = options.from {
            seeds.push(from, objective::w(self, &from), u8::MAX, false);
        }
        if let Some(s) = self.planar_structure() {
            let base = self.base_angle_on_axis(s, options);
            // The augmented iteration with the closed form needs no finer vertex.
            let finer = !(method == IkMethod::Augmented && self.planar_exact().is_some());
            let search = |samples| geometric::seed_set(self, s, target, samples, base, finer);
            let mut set = search(SEED_SAMPLES_PER_BRANCH);
            if set.best.iter().chain(&set.windows).all(Option::is_none) {
                // The valid range of ε can be a sliver (a joint right at its limit): look
                // again, densely, before calling the target unreachable.
                set = search(geometric::MAX_COARSE_SAMPLES);
            }
            // Best branch first.
            let mut branch_seeds = set.best;
            branch_seeds.sort_by(|a, b| {
                let wa = a.map_or(f64::INFINITY, |x| x.w);
                let wb = b.map_or(f64::INFINITY, |x| x.w);
                wa.total_cmp(&wb)
            });
            let first = seeds.len;
            for (b, seed) in branch_seeds.iter().enumerate() {
                if let Some(seed) = seed {
                    seeds.push(seed.q, seed.w, b as u8, seed.near_minimum);
                }
            }
            for (b, seed) in set.windows.iter().enumerate() {
                if let Some(seed) = seed {
                    seeds.push(seed.q, seed.w, (4 + b) as u8, seed.near_minimum);
                }
            }
            if seeds.len > first {
                return;
            }
        }
        for k in 0..GENERIC_SEEDS {
            let q = generic_seed(self, k);
            seeds.push(q, objective::w(self, &q), u8::MAX - 1, false);
        }
    }

    fn solve_iterative(&self, target: &Vec3, options: &IkOptions, method: IkMethod) -> IkSolution {
        let mut seeds = Seeds::new();
        self.seeds(target, options, method, &mut seeds);
        let mut iterations = 0;
        let mut best: Option<(JointVector, f64, f64)> = None; // q, w, err
        let gives_up = method == IkMethod::Augmented && self.planar_exact().is_some();
        for s in 0..seeds.len {
            let from_given = seeds.branch[s] == u8::MAX;
            if let Some((_, bw, _)) = best {
                // The seeds of the planar branches sit near the minimum of W on their branch
                // (parabolic vertex), so a branch whose seed is already clearly worse than the
                // solution found cannot win: only near-ties are refined, and only by the
                // methods that optimise W.
                let factor = if seeds.near_minimum[s] {
                    SECOND_BRANCH_FACTOR
                } else if gives_up {
                    EDGE_SEED_FACTOR_GIVING_UP
                } else {
                    EDGE_SEED_FACTOR
                };
                if from_given || method == IkMethod::Dls || seeds.w[s] >= bw * factor {
                    continue;
                }
            }
            let give_up_above = best.map_or(f64::INFINITY, |(_, bw, _)| bw);
            let (q, its, err) = self.refine(target, seeds.q[s], options, method, give_up_above);
            iterations += its;
            if err < options.tolerance_m && self.within_limits(&q) {
                let w = objective::w(self, &q);
                if best.is_none_or(|(_, bw, _)| w < bw) {
                    best = Some((q, w, err));
                }
                if from_given {
                    // Staying near the given configuration is the point of `from`.
                    break;
                }
            }
        }
        match best {
            Some((q, w, err)) => IkSolution {
                q,
                position_error_m: err,
                w,
                iterations,
                converged: true,
                status: IkStatus::Converged,
            },
            None => self.closest(target, options, iterations),
        }
    }

    /// Iterates one method from a seed. Returns the last configuration, the iteration count
    /// and the configuration's position error.
    /// The iteration may give up early once it is clear that W will not fall below
    /// `give_up_above` (the best solution found so far).
    fn refine(
        &self,
        target: &Vec3,
        seed: JointVector,
        options: &IkOptions,
        method: IkMethod,
        give_up_above: f64,
    ) -> (JointVector, usize, f64) {
        if method == IkMethod::Augmented
            && let Some(s) = self.planar_exact()
        {
            return self.refine_planar(s, target, seed, options, give_up_above);
        }
        let mut q = seed;
        let (null_gain, max_iterations) = match method {
            // Full Newton on [f(q) − P; g(q)] = 0.
            IkMethod::Augmented => (Some(1.0), options.max_iterations),
            // Gradient descent on W in the null space needs many small steps.
            IkMethod::Projection => (Some(0.1), options.max_iterations * 10),
            _ => (None, options.max_iterations * 4),
        };
        let mut iterations = 0;
        for _ in 0..max_iterations {
            iterations += 1;
            let lin = Linearization::new(self, &q);
            let e = target - lin.chain.tool_position;
            let st = step::step(self, method, &q, &lin, &e, null_gain);
            let mut dq = st.dq;
            // Newton steps far from the solution are limited to keep the linearization valid.
            let largest = dq.amax();
            if largest > 0.5 {
                dq *= 0.5 / largest;
            }
            let st = step::enforce_joint_limits(
                self,
                &q,
                &lin,
                &e,
                step::Step { dq, kind: st.kind },
                0.0,
            );
            q += st.dq;
            let moved = st.dq.amax();
            let done = match method {
                IkMethod::Augmented => e.norm() < 1e-10 && moved < 1e-7,
                IkMethod::Projection => e.norm() < 1e-10 && moved < 1e-6,
                _ => e.norm() < 1e-10,
            };
            // A seed that has not closed in on the target after a few Newton steps is in a
            // bad region (a limit, a singularity, W concave): leave it to the other seeds.
            let stalled = method == IkMethod::Augmented && iterations >= 8 && e.norm() > 1e-6;
            if done || stalled || !moved.is_finite() {
                break;
            }
        }
        (q, iterations, (self.fk(&q) - target).norm())
    }

    /// [`Robot::refine`] for the augmented method on a robot with the exact planar
    /// structure: the same iteration with the closed-form kinematics and step.
    fn refine_planar(
        &self,
        s: &PlanarStructure,
        target: &Vec3,
        seed: JointVector,
        options: &IkOptions,
        give_up_above: f64,
    ) -> (JointVector, usize, f64) {
        let mut q = seed;
        let mut iterations = 0;
        let w_base = JointTerm::new(self, 0).value(q[0]);
        let terms = [1, 2, 3].map(|i| JointTerm::new(self, i));
        let mut pose = PlanarPose::new(s, &q);
        for _ in 0..options.max_iterations {
            iterations += 1;
            let e_arm = pose.error_in_arm_frame(s, target);
            let e_norm = (e_arm[0] * e_arm[0] + e_arm[1] * e_arm[1] + e_arm[2] * e_arm[2]).sqrt();
            let (mut dq, newton) = match planar_step::augmented(&terms, &q, &pose, e_arm, 1.0) {
                Some(step) => {
                    // Close to the target and with W convex along the self-motion, W's
                    // least on this branch is about W − g²/2h: a seed that cannot beat the
                    // best solution so far is left.
                    if step.exact
                        && e_norm < GIVE_UP_CLOSE_M
                        && w_base + step.w_planar - step.g * step.g / (2.0 * step.h) > give_up_above
                    {
                        break;
                    }
                    (step.dq, step.exact)
                }
                None => {
                    let lin = Linearization::new(self, &q);
                    let e = target - lin.chain.tool_position;
                    let st = step::step(self, IkMethod::Augmented, &q, &lin, &e, Some(1.0));
                    (st.dq, false)
                }
            };
            let largest = amax4(&dq);
            if largest > 0.5 {
                dq *= 0.5 / largest;
            }
            let newton = newton && largest <= 0.5;
            let (min, max) = (self.min(), self.max());
            let inside = (0..4).all(|i| {
                let next = q[i] + dq[i];
                next >= min[i] && next <= max[i]
            });
            if !inside {
                let e = pose.base_from_arm(s, e_arm);
                let st = step::Step {
                    dq,
                    kind: step::StepKind::Exact,
                };
                dq = step::enforce_joint_limits_with_jacobian(
                    self,
                    &q,
                    &pose.jacobian(s),
                    &e,
                    st,
                    0.0,
                )
                .dq;
            }
            q += dq;
            pose = pose.moved(s, &q, &dq);
            let moved = amax4(&dq);
            // Newton converges quadratically: once in its range, a full step this small
            // leaves an error (and a residual of the W-stationarity) of the order of its
            // square. A damped or bounded step, or one cut short by a limit, says less: it
            // must have nothing left to do.
            let done = if newton && inside {
                e_norm < NEWTON_CLOSE_M && moved < NEWTON_CLOSE_STEP_RAD
            } else {
                e_norm < 1e-10 && moved < 1e-7
            };
            let stalled = iterations >= 8 && e_norm > 1e-6;
            if done || stalled || !moved.is_finite() {
                break;
            }
        }
        let e = pose.error_in_arm_frame(s, target);
        let err = (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt();
        (q, iterations, err)
    }

    /// The closest point the arm reaches within limits, for an unreachable target.
    fn closest(&self, target: &Vec3, options: &IkOptions, mut iterations: usize) -> IkSolution {
        let mut best: Option<(JointVector, f64)> = None;
        for k in 0..GENERIC_SEEDS.min(6) {
            let seed = if k == 0 {
                options.from.unwrap_or_else(|| self.home())
            } else {
                generic_seed(self, k)
            };
            let mut q = seed;
            for _ in 0..200 {
                iterations += 1;
                let lin = Linearization::new(self, &q);
                let e = target - lin.chain.tool_position;
                let st = step::dls(&lin, &e);
                let st = step::enforce_joint_limits(self, &q, &lin, &e, st, 0.0);
                q += st.dq;
                if st.dq.amax() < 1e-10 {
                    break;
                }
            }
            let err = (self.fk(&q) - target).norm();
            if best.is_none_or(|(_, be)| err < be) {
                best = Some((q, err));
            }
        }
        let (q, err) = best.unwrap_or((self.home(), (self.fk(&self.home()) - target).norm()));
        let p = self.fk(&q);
        let converged = err < options.tolerance_m;
        IkSolution {
            q,
            position_error_m: err,
            w: objective::w(self, &q),
            iterations,
            converged,
            status: IkStatus::of(converged, &p),
        }
    }
}
