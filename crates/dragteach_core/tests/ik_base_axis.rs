//! The augmented IK on and near the base axis (x = y = 0), where the base angle does not
//! move the tool and the Jacobian loses rank: it once left 29 of 425 reachable targets on
//! the axis unsolved and found W up to 11 times the paper's dense sampling on 284.
#![cfg(not(target_family = "wasm"))]

mod common;

use common::Rng;
use dragteach_core::ik::{IkMethod, IkOptions, IkSolution};
use dragteach_core::{JointVector, Robot, Vec3, objective};

/// ε samples per branch of the reference: 0.1°, every branch.
const DENSE_SAMPLES_PER_BRANCH: usize = 3600;

/// Targets on the base axis and within `1e-9 … 1e-3` m of it, over the heights the arm
/// reaches there (and a little beyond, where the reference finds nothing).
fn targets_on_and_near_the_axis(robot: &Robot, on_axis: usize, near_axis: usize) -> Vec<Vec3> {
    let s = robot.planar_structure().expect("the paper's structure");
    let reach = s.l2 + s.l3 + s.l4;
    let (low, high) = (s.l1 - reach - 0.02, s.l1 + reach + 0.02);
    let mut rng = Rng(17);
    let mut out = Vec::with_capacity(on_axis + near_axis);
    for k in 0..on_axis {
        // Evenly spread, jittered.
        let z = low + (high - low) * (k as f64 + rng.next_f64()) / on_axis as f64;
        out.push(Vec3::new(0.0, 0.0, z));
    }
    for _ in 0..near_axis {
        let rho = 10f64.powf(rng.range(-9.0, -3.0));
        let azimuth = rng.range(-std::f64::consts::PI, std::f64::consts::PI);
        let z = rng.range(low, high);
        out.push(Vec3::new(rho * azimuth.cos(), rho * azimuth.sin(), z));
    }
    out
}

/// What the augmented IK did on the targets that dense sampling reaches.
#[derive(Debug, Default)]
struct Tally {
    reachable: usize,
    failed: Vec<(Vec3, IkSolution)>,
    /// W of the augmented solution over W of the dense sampling, per converged target.
    ratios: Vec<(Vec3, f64)>,
}

fn compare(robot: &Robot, targets: &[Vec3], options: &IkOptions) -> Tally {
    let dense = IkOptions {
        samples_per_branch: DENSE_SAMPLES_PER_BRANCH,
        ..IkOptions::new(IkMethod::Sampling)
    };
    let mut tally = Tally::default();
    for target in targets {
        let reference = robot.solve_ik(target, &dense).expect("finite target");
        if !reference.converged {
            continue;
        }
        tally.reachable += 1;
        let s = robot.solve_ik(target, options).expect("finite target");
        let reached = (robot.fk(&s.q) - target).norm();
        if s.converged && reached < 1e-6 && robot.within_limits(&s.q) {
            tally.ratios.push((*target, s.w / reference.w));
        } else {
            tally.failed.push((*target, s));
        }
    }
    tally
}

fn assert_converges_with_the_least_w(robot: &Robot, tally: &Tally, expected_reachable: usize) {
    // The reference must have reached most of the targets, or the test says little.
    assert!(
        tally.reachable >= expected_reachable,
        "{}: only {} targets reachable",
        robot.name(),
        tally.reachable
    );
    assert!(
        tally.failed.is_empty(),
        "{}: {} of {} reachable targets not reached, first {:?}",
        robot.name(),
        tally.failed.len(),
        tally.reachable,
        tally.failed.first()
    );
    let above: Vec<_> = tally.ratios.iter().filter(|(_, r)| *r > 1.02).collect();
    // At least 99.9 %: with fewer than a thousand targets, none.
    let allowed = tally.ratios.len() / 1000;
    assert!(
        above.len() <= allowed,
        "{}: W more than 2 % above dense sampling on {} of {} targets, e.g. {:?}",
        robot.name(),
        above.len(),
        tally.ratios.len(),
        above.iter().max_by(|a, b| a.1.total_cmp(&b.1))
    );
}

#[test]
fn augmented_ik_converges_on_and_near_the_base_axis_with_the_least_w() {
    let robot = Robot::paper_arm();
    let targets = targets_on_and_near_the_axis(&robot, 32, 32);
    let tally = compare(&robot, &targets, &IkOptions::new(IkMethod::Augmented));
    assert_converges_with_the_least_w(&robot, &tally, 40);
}

/// The paper's structure with a base offset, a base range not centred on zero, unequal links,
/// offsets and the plane flipped: on the axis the base angle is free, and the best one is the
/// middle of its range whatever the home pose says.
#[test]
fn augmented_ik_on_the_base_axis_of_an_unequal_arm_with_an_offset_base() {
    let mut d = Robot::paper_arm().description().clone();
    d.joints[0].theta_offset_rad = 0.4;
    d.joints[0].min_rad = -1.0;
    d.joints[0].max_rad = 2.5;
    d.joints[1].alpha_rad = -std::f64::consts::FRAC_PI_2;
    d.joints[2].a_m = 0.35;
    d.joints[3].a_m = 0.25;
    d.joints[2].theta_offset_rad = 0.2;
    d.joints[3].theta_offset_rad = -0.3;
    d.tool.a_m = 0.15;
    // Home near a base limit: W's base term is large there.
    d.home_rad = Some(vec![2.3, 0.0, 0.0, 0.0]);
    let robot = Robot::from_description(d).expect("valid variant");
    assert!(robot.planar_structure().is_some());
    let targets = targets_on_and_near_the_axis(&robot, 16, 8);
    let tally = compare(&robot, &targets, &IkOptions::new(IkMethod::Augmented));
    assert_converges_with_the_least_w(&robot, &tally, 12);
}

/// Configurations of the paper's arm whose tool point lies on the base axis or `ρ` from it
/// (`1e-9 … 1e-3` m, or 0), within the limits: reachable targets by construction.
fn configurations_on_and_near_the_axis(robot: &Robot, rng: &mut Rng, n: usize) -> Vec<JointVector> {
    let s = robot.planar_structure().expect("the paper's structure");
    let mut out = Vec::with_capacity(n);
    while out.len() < n {
        let mut q = rng.configuration(robot);
        let rho = if out.len() % 2 == 0 {
            0.0
        } else {
            10f64.powf(rng.range(-9.0, -3.0))
        };
        // The last link's angle c puts the tool at ρ from the axis in the arm's plane:
        // l2 cos a + l3 cos b + l4 cos c = ρ.
        let a = q[1] + s.offsets[1];
        let b = a + q[2] + s.offsets[2];
        let cos_c = (rho - s.l2 * a.cos() - s.l3 * b.cos()) / s.l4;
        if cos_c.abs() > 1.0 {
            continue;
        }
        let c = if rng.next_f64() < 0.5 { 1.0 } else { -1.0 } * cos_c.acos();
        q[3] = c - b - s.offsets[3];
        if robot.within_limits(&q) {
            out.push(q);
        }
    }
    out
}

/// Targets on and near the axis that are reachable by construction: reached from a given
/// configuration (as `dragteach ik --from` does) and without one, within the limits.
#[test]
fn augmented_ik_from_a_configuration_reaches_the_base_axis() {
    let robot = Robot::paper_arm();
    let mut rng = Rng(23);
    for q in configurations_on_and_near_the_axis(&robot, &mut rng, 200) {
        let target = robot.fk(&q);
        assert!(target.x.hypot(target.y) < 1.1e-3);
        for from in [rng.configuration(&robot), q] {
            let options = IkOptions::new(IkMethod::Augmented).from_configuration(from);
            let s = robot.solve_ik(&target, &options).expect("finite target");
            assert!(
                s.converged && (robot.fk(&s.q) - target).norm() < 1e-6 && robot.within_limits(&s.q),
                "{target:?} from {from:?}: {s:?}"
            );
        }
        // Without one as well, and no worse in W than the configuration the target came
        // from, give or take the 2 % of the seeds.
        let s = robot
            .solve_ik(&target, &IkOptions::new(IkMethod::Augmented))
            .expect("finite target");
        assert!(
            s.converged && robot.within_limits(&s.q),
            "{target:?}: {s:?}"
        );
        assert!(
            s.w <= objective::w(&robot, &q) * 1.02,
            "{target:?}: W {} against {} at {q:?}",
            s.w,
            objective::w(&robot, &q)
        );
    }
}
