//! The seeds of the iterative solvers from the geometric IK: on each branch, coarse samples
//! of ε with approximate angles, the best within limits by W, refined by parabolas and
//! bisections; narrow windows within the limits that the samples step over.

use std::f64::consts::{PI, TAU};

use super::planar_branch::{OUT_OF_REACH, PlanarBranch, SeedJoint};
use crate::Vec3;
use crate::objective;
use crate::robot::{JointVector, PlanarStructure, Robot};
use crate::trig::{approx_sin_cos, sin_cos, wrap_into};

/// The best coarse seed of one branch: its configuration and W.
#[derive(Debug, Clone, Copy)]
pub struct BranchSeed {
    /// Joint angles (within limits).
    pub q: JointVector,
    /// W(q).
    pub w: f64,
    /// True when the seed sits at the vertex of a parabola through valid neighbours, so W is
    /// close to the branch's minimum; false at the edge of a valid interval.
    pub near_minimum: bool,
}

/// Most coarse samples per branch [`branch_seeds`] takes.
pub const MAX_COARSE_SAMPLES: usize = 128;

/// Buffer size of [`branch_seeds`] for the usual sample counts.
const FEW_SAMPLES: usize = 16;

/// The two elbows: their index in a branch's pair and their sign (eq. 9).
const ELBOWS: [(usize, f64); 2] = [(0, 1.0), (1, -1.0)];

/// Seeds for the iterative solvers: on each of the four branches, `samples` values of ε
/// spread over the range where the wrist point is within the planar chain's reach (found in
/// closed form), the best within limits by W, then moved to the vertex of the parabola
/// through it and its neighbours, and once more to the vertex of a parabola on a finer grid
/// around that. The samples are symmetric about the middle of the range, so each mirrored
/// pair shares its elbow triangle, and the two elbows share everything but their signs; the
/// angles are approximate (see [`fast_atan2`](crate::ik::geometric::fast_atan2); the sines
/// and cosines are polynomials too).
pub fn branch_seeds(
    robot: &Robot,
    s: &PlanarStructure,
    target: &Vec3,
    samples: usize,
    base_angle_on_axis: f64,
) -> [Option<BranchSeed>; 4] {
    seed_set(robot, s, target, samples, base_angle_on_axis, true).best
}

/// The seeds of one target, per branch in the order of
/// [`BRANCHES`](crate::ik::geometric::BRANCHES).
#[derive(Debug, Clone, Copy)]
pub(crate) struct SeedSet {
    /// The best sample, as [`branch_seeds`] gives it.
    pub best: [Option<BranchSeed>; 4],
    /// A configuration in a narrow window within the limits that the samples step over
    /// (between two samples that violate different limits), where one was found.
    pub windows: [Option<BranchSeed>; 4],
}

/// [`branch_seeds`] with the windows between samples, and the finer parabola only if
/// `finer_vertex`: the augmented Newton iteration converges from the first vertex in about
/// the same iterations, so that the finer parabola's three evaluations would cost more than
/// they save. (Gradient projection converges slowly in the null space and wants the better
/// seed.)
pub(crate) fn seed_set(
    robot: &Robot,
    s: &PlanarStructure,
    target: &Vec3,
    samples: usize,
    base_angle_on_axis: f64,
    finer_vertex: bool,
) -> SeedSet {
    let samples = samples.clamp(3, MAX_COARSE_SAMPLES);
    let args = (robot, s, target, samples, base_angle_on_axis, finer_vertex);
    // Buffers sized for the common case, so that it does not clear the dense case's.
    if samples <= FEW_SAMPLES {
        branch_seeds_in::<FEW_SAMPLES>(args)
    } else {
        branch_seeds_in::<MAX_COARSE_SAMPLES>(args)
    }
}

/// [`branch_seeds`] with buffers for up to N samples.
fn branch_seeds_in<const N: usize>(
    (robot, s, target, samples, base_angle_on_axis, finer_vertex): (
        &Robot,
        &PlanarStructure,
        &Vec3,
        usize,
        f64,
        bool,
    ),
) -> SeedSet {
    let rho = target.x.hypot(target.y);
    let azimuth = if rho < 1e-12 {
        base_angle_on_axis
    } else {
        target.y.atan2(target.x)
    };
    let y2 = s.plane_sign * (target.z - s.l1);
    let chebyshev = chebyshev_nodes::<N>(samples);
    let mut set = SeedSet {
        best: [None; 4],
        windows: [None; 4],
    };
    let extra = (robot.dof() - 1) as f64;
    let joints = [1, 2, 3].map(|i| SeedJoint::new(robot, s, i));
    let mut best_so_far = f64::INFINITY;
    let d = rho.hypot(y2);
    for (b, x2, q1, w1) in base_branches(robot, s, rho, azimuth) {
        if !w1.is_finite() || w1 + extra >= best_so_far {
            continue;
        }
        let Some(branch) = PlanarBranch::new(s, &joints, q1, w1, d, (x2, y2)) else {
            continue;
        };
        let taken = Samples::take(&branch, samples, &chebyshev);
        for (e, elbow) in ELBOWS {
            if let Some(seed) = taken.refined_best(&branch, e, elbow, finer_vertex) {
                best_so_far = best_so_far.min(seed.w);
                set.best[2 * b + e] = Some(seed);
            }
        }
        for (e, elbow) in ELBOWS {
            if let Some(seed) = taken.best_window(&branch, e, elbow) {
                best_so_far = best_so_far.min(seed.w);
                set.windows[2 * b + e] = Some(seed);
            }
        }
    }
    set
}

/// cos(π (k + ½) / samples) for k below `samples`, stepped by rotation: the Chebyshev nodes,
/// shared by both base branches.
#[inline]
fn chebyshev_nodes<const N: usize>(samples: usize) -> [f64; N] {
    let mut nodes = [0.0; N];
    let (sd, cd) = sin_cos(PI / samples as f64);
    let (mut sk, mut ck) = sin_cos(0.5 * PI / samples as f64);
    for node in nodes.iter_mut().take(samples) {
        *node = ck;
        (sk, ck) = (sk * cd + ck * sd, ck * cd - sk * sd);
    }
    nodes
}

/// The two base branches as `(index, x2, q1, w1)`: the target's signed distance from the
/// base axis in the arm's plane, the base joint and its term of W (infinite past its
/// limits). The base angle is fixed on each base branch, so its term of W plus one per other
/// joint (each term is at least 1) bounds the branch's W from below: the branch with the
/// lower bound comes first, and the other is skipped when it cannot do better.
#[inline]
fn base_branches(
    robot: &Robot,
    s: &PlanarStructure,
    rho: f64,
    azimuth: f64,
) -> [(usize, f64, f64, f64); 2] {
    let mut branches = [(0usize, rho, azimuth), (1, -rho, azimuth + PI)].map(|(b, x2, theta1)| {
        let q1 = wrap_into(theta1 - s.offsets[0], robot.min()[0]);
        let w1 = if q1 > robot.max()[0] {
            f64::INFINITY
        } else {
            objective::w_joint(robot, 0, q1)
        };
        (b, x2, q1, w1)
    });
    if branches[1].3 < branches[0].3 {
        branches.swap(0, 1);
    }
    branches
}

/// One branch's coarse samples of δ, for both elbows.
struct Samples<const N: usize> {
    /// How many of the N slots are taken.
    count: usize,
    /// The offsets δ.
    delta: [f64; N],
    /// Per elbow and sample, W (infinite where not within the limits or reach).
    w: [[f64; N]; 2],
    /// Per elbow and sample: 0 within the limits, else the bit of the first joint past one;
    /// [`OUT_OF_REACH`] where the wrist point is.
    violated: [[u8; N]; 2],
    /// Per elbow, the best sample within the limits: its index, planar joints and W.
    best: [Option<(usize, [f64; 3], f64)>; 2],
}

impl<const N: usize> Samples<N> {
    /// `count` samples on a branch. Around the whole circle: even spacing. On an interval:
    /// Chebyshev spacing (`chebyshev`, from [`chebyshev_nodes`]), dense toward the ends,
    /// where the arm is nearly stretched and W is often lowest. Either way δ of sample
    /// `count − 1 − k` is minus δ of sample k.
    #[inline]
    fn take(branch: &PlanarBranch<'_>, count: usize, chebyshev: &[f64; N]) -> Self {
        let half = branch.half;
        let full = half >= PI - 1e-9;
        let delta_at = |k: usize| {
            if full {
                -PI + TAU * (k as f64 + 0.5) / count as f64
            } else {
                -half * chebyshev[k]
            }
        };
        let mut taken = Self {
            count,
            delta: [0.0; N],
            w: [[f64::INFINITY; N]; 2],
            violated: [[OUT_OF_REACH; N]; 2],
            best: [None, None],
        };
        for k in 0..count.div_ceil(2) {
            let mirror = count - 1 - k;
            let delta = delta_at(k);
            taken.delta[k] = delta;
            taken.delta[mirror] = -delta;
            let (sd, cd) = approx_sin_cos(delta);
            let Some(tri) = branch.triangle(cd, sd) else {
                continue;
            };
            for (e, elbow) in ELBOWS {
                let elbow_joint = match branch.elbow_joint(&tri, elbow) {
                    Ok(joint) => joint,
                    Err(bit) => {
                        taken.violated[e][k] = bit;
                        taken.violated[e][mirror] = bit;
                        continue;
                    }
                };
                for (index, sign) in [(k, 1.0), (mirror, -1.0)] {
                    if sign < 0.0 && mirror == k {
                        continue;
                    }
                    let (q, w) =
                        match branch.joints(sign * delta, sign * tri.phi, &tri, elbow, elbow_joint)
                        {
                            Ok(found) => found,
                            Err(bit) => {
                                taken.violated[e][index] = bit;
                                continue;
                            }
                        };
                    taken.violated[e][index] = 0;
                    taken.w[e][index] = w;
                    if taken.best[e].is_none_or(|(_, _, bw)| w < bw) {
                        taken.best[e] = Some((index, q, w));
                    }
                }
            }
        }
        taken
    }

    /// The best sample of elbow `e` (sign `elbow`), improved where it ends a run of valid
    /// samples next to one past a limit ([`PlanarBranch::short_run`]), then moved to the
    /// vertex of the parabola through it and its neighbours, and with `finer_vertex` once
    /// more on a finer grid around that; `None` when no sample is within the limits.
    #[inline]
    fn refined_best(
        &self,
        branch: &PlanarBranch<'_>,
        e: usize,
        elbow: f64,
        finer_vertex: bool,
    ) -> Option<BranchSeed> {
        let (k, q, w) = self.best[e]?;
        let (samples, violated, w_elbow) = (self.count, &self.violated[e], &self.w[e]);
        let mut seed = BranchSeed {
            q: branch.configuration(q),
            w,
            near_minimum: false,
        };
        // The best sample next to one past a limit: W grows toward that limit, and the
        // samples say little of its least between them (see PlanarBranch::short_run).
        let past_limit = |i: usize| violated[i] != 0 && violated[i] != OUT_OF_REACH;
        if ((k > 0 && past_limit(k - 1)) || (k + 1 < samples && past_limit(k + 1)))
            && let Some((qm, wm)) = branch.short_run(&violated[..samples], &self.delta, k, elbow)
            && wm < w
        {
            seed.q = branch.configuration(qm);
            seed.w = wm;
        }
        // Parabola through the neighbours, when both are valid and it is convex; then, if
        // asked, once more on a finer grid around its vertex.
        if k > 0 && k + 1 < samples {
            let xs = [self.delta[k - 1], self.delta[k], self.delta[k + 1]];
            let ws = [w_elbow[k - 1], w, w_elbow[k + 1]];
            if let Some(mut delta) = parabola_vertex(xs, ws) {
                let at = |delta: f64| branch.at(delta, elbow);
                let fine = 0.25 * (xs[2] - xs[0]).abs() / 2.0;
                if finer_vertex
                    && let (Some(c), Some(m), Some(p)) =
                        (at(delta), at(delta - fine), at(delta + fine))
                    && let Some(v) =
                        parabola_vertex([delta - fine, delta, delta + fine], [m.1, c.1, p.1])
                {
                    delta = v;
                }
                if let Some((qv, wv)) = at(delta)
                    && wv < w
                {
                    seed = BranchSeed {
                        q: branch.configuration(qv),
                        w: wv,
                        near_minimum: true,
                    };
                }
            }
        }
        Some(seed)
    }

    /// The best configuration in the gaps between neighbouring samples of elbow `e` whose
    /// (first) joints past their limits differ: the samples may step over a narrow window
    /// within the limits there (two joints near their limits, where W can still be the
    /// branch's lowest). See [`PlanarBranch::window`].
    #[inline]
    fn best_window(&self, branch: &PlanarBranch<'_>, e: usize, elbow: f64) -> Option<BranchSeed> {
        let mut found: Option<BranchSeed> = None;
        for k in 0..self.count - 1 {
            let (here, next) = (self.violated[e][k], self.violated[e][k + 1]);
            // Both past a limit, of different joints (OUT_OF_REACH has every bit).
            if here & next != 0 || here == 0 || next == 0 {
                continue;
            }
            let (lo, hi) = (self.delta[k], self.delta[k + 1]);
            if let Some((q, w)) = branch.window((lo, here), (hi, next), elbow)
                && found.is_none_or(|seed| w < seed.w)
            {
                found = Some(BranchSeed {
                    q: branch.configuration(q),
                    w,
                    near_minimum: false,
                });
            }
        }
        found
    }
}

/// Vertex of the parabola through three points (x ascending or descending), when the values
/// are finite and the parabola convex; kept within the outer two points.
fn parabola_vertex(x: [f64; 3], w: [f64; 3]) -> Option<f64> {
    if !(w[0].is_finite() && w[2].is_finite()) {
        return None;
    }
    let (d0, d2) = (x[0] - x[1], x[2] - x[1]);
    let (f0, f2) = (w[0] - w[1], w[2] - w[1]);
    // w − w1 = a t² + b t with t = x − x1.
    let den = d0 * d2 * (d0 - d2);
    if den == 0.0 {
        return None;
    }
    let a = (f0 * d2 - f2 * d0) / den;
    let b = (f2 * d0 * d0 - f0 * d2 * d2) / den;
    if a.is_nan() || a <= 0.0 {
        return None;
    }
    let (lo, hi) = if x[0] < x[2] {
        (x[0], x[2])
    } else {
        (x[2], x[0])
    };
    Some((x[1] - 0.5 * b / a).clamp(lo, hi))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ik::{IkMethod, IkOptions};

    /// The paper's structure with unequal links, offsets and the plane flipped: the general
    /// paths of the seeds and of the closed-form step.
    fn unequal_arm() -> Robot {
        let mut d = Robot::paper_arm().description().clone();
        d.joints[1].alpha_rad = -std::f64::consts::FRAC_PI_2;
        d.joints[2].a_m = 0.35;
        d.joints[3].a_m = 0.25;
        d.joints[2].theta_offset_rad = 0.2;
        d.joints[3].theta_offset_rad = -0.3;
        d.tool.a_m = 0.15;
        d.home_rad = None;
        Robot::from_description(d).expect("valid variant")
    }

    #[test]
    fn augmented_ik_solves_every_reachable_target_of_an_unequal_arm() {
        let robot = unequal_arm();
        assert!(robot.planar_exact().is_some());
        let options = IkOptions::new(IkMethod::Augmented);
        let mut next = crate::test_rng::uniform(11u64);
        for _ in 0..500 {
            let mut q = JointVector::zeros();
            for i in 0..4 {
                q[i] = robot.min()[i] + (robot.max()[i] - robot.min()[i]) * next();
            }
            let target = robot.fk(&q);
            let s = robot.solve_ik(&target, &options).expect("finite");
            assert!(s.converged, "{target:?}: {s:?}");
            assert!((robot.fk(&s.q) - target).norm() < 1e-6);
            assert!(robot.within_limits(&s.q));
            // No worse than where the target came from, give or take the 2 % of the seeds.
            assert!(s.w <= objective::w(&robot, &q) * 1.02, "{target:?}: {s:?}");
        }
    }

    /// Targets whose best solution sits in a narrow window of ε between two joints' limits,
    /// which the coarse samples stepped over or only touched at one edge: the augmented IK
    /// found a solution up to 2.75 times worse in W than dense sampling.
    #[test]
    fn augmented_ik_finds_the_narrow_windows_between_limits() {
        let robot = Robot::paper_arm();
        let dense = IkOptions {
            samples_per_branch: 3600,
            ..IkOptions::new(IkMethod::Sampling)
        };
        let augmented = IkOptions::new(IkMethod::Augmented);
        for t in [
            [
                -0.246_384_649_260_253_66,
                0.018_741_253_036_427_895,
                0.145_793_412_840_987_1,
            ],
            [
                -0.175_315_242_220_552_8,
                0.057_613_062_472_845_984,
                0.511_232_925_644_954_2,
            ],
            [
                -0.178_849_014_198_393_22,
                0.094_245_809_353_233_37,
                0.603_336_784_288_178_8,
            ],
            [
                -0.346_214_040_429_456_36,
                -0.011_038_285_552_030_024,
                0.104_688_158_705_294_87,
            ],
        ] {
            let target = Vec3::new(t[0], t[1], t[2]);
            let best = robot.solve_ik(&target, &dense).expect("finite");
            let s = robot.solve_ik(&target, &augmented).expect("finite");
            assert!(s.converged && robot.within_limits(&s.q), "{t:?}: {s:?}");
            assert!(s.w <= best.w * 1.02, "{t:?}: W {} against {}", s.w, best.w);
        }
    }
}
