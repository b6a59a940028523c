//! Gravity and payload compensation for a force sensor on the tool.
//!
//! A sensor between the flange and the tool reads the tool's weight as well as the hand. The
//! weight is fixed in the base frame, so in the sensor's frame it turns as the tool pitches:
//! a tare at one pose leaves it as a spurious force at another, and an admittance controller
//! creeps with nobody touching it. Here the weight is predicted from the sensor's orientation
//! (forward kinematics) and taken off every sample:
//!
//! - the model ([`Payload`]): a mass, its centre of gravity in the sensor's frame and the
//!   sensor's own offsets (bias), `f = b_f + Rᵀ·m·g`, `τ = b_τ + c × Rᵀ·m·g`;
//! - its estimate ([`fit`]) by linear least squares from a few still poses: bias and mass
//!   from a 3-axis sensor, and the centre of gravity from a 6-axis one, with the residual;
//! - the poses to take ([`calibration_poses`]): near a start configuration, the tool tilted
//!   as many ways as the arm's wrist allows, within the joint limits;
//! - the correction ([`Compensator`]), tare-aware: after the sensor is zeroed at a pose the
//!   bias is whatever the tare took, and only the change of the weight since is taken off.
//!
//! Everything works on the tool frame ([`crate::Robot::tool_rotation`]): the frame the
//! sensor's axes are mapped onto. [`Compensator::external`] allocates nothing.

use nalgebra::{DMatrix, DVector, Matrix3};
use serde::{Deserialize, Serialize};

use crate::robot::{JointVector, Robot};
use crate::{MAX_JOINTS, Vec3};

/// Standard gravity, m/s² (ISO 80000-3).
pub const STANDARD_GRAVITY: f64 = 9.80665;

/// Gravity in the base frame: the base's z axis points up.
pub fn gravity() -> Vec3 {
    Vec3::new(0.0, 0.0, -STANDARD_GRAVITY)
}

/// The heaviest payload taken as plausible, kg: a fit beyond it is a sign of a wrong sensor
/// scale or frame, not of a tool.
pub const MAX_MASS_KG: f64 = 100.0;

/// The farthest centre of gravity from the sensor taken as plausible, metres.
pub const MAX_COM_DISTANCE_M: f64 = 2.0;

/// A payload whose fitted mass is below this has no centre of gravity to speak of, kg.
const MIN_MASS_FOR_COM_KG: f64 = 0.01;

/// The smallest singular value, relative to the largest, of a well-posed fit: below it the
/// poses are too alike to tell the unknowns apart.
const MIN_CONDITION: f64 = 1e-3;

/// What hangs on the sensor, and the sensor's own offsets, in the tool frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Payload {
    /// The tool's mass, kg.
    pub mass_kg: f64,
    /// Its centre of gravity, metres, tool frame (zero when only forces were measured).
    #[serde(default)]
    pub com_m: [f64; 3],
    /// What the sensor reads with nothing on it, newtons, tool frame.
    #[serde(default)]
    pub force_bias_n: [f64; 3],
    /// Likewise for torque, newton-metres.
    #[serde(default)]
    pub torque_bias_nm: [f64; 3],
}

/// A payload refused, or a fit that cannot be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PayloadError {
    /// A number is not finite.
    #[error("payload {field} is not a finite number")]
    NotFinite {
        /// Which.
        field: &'static str,
    },
    /// A number is past what a tool on an arm can be.
    #[error("payload {field} = {value} is outside {allowed}")]
    Implausible {
        /// Which.
        field: &'static str,
        /// Its value.
        value: f64,
        /// The range taken as plausible.
        allowed: &'static str,
    },
    /// Too few still poses.
    #[error("a payload fit needs at least {need} still poses, got {got}")]
    TooFewPoses {
        /// How many were given.
        got: usize,
        /// How many it needs.
        need: usize,
    },
    /// The poses do not tilt the tool enough ways to tell the unknowns apart.
    #[error(
        "the poses tilt the tool too little to tell {what} apart (condition {condition:.1e}): \
         tilt it further, and about two different axes"
    )]
    PosesTooAlike {
        /// What could not be told apart.
        what: &'static str,
        /// The smallest singular value over the largest.
        condition: f64,
    },
    /// Some poses carry a torque and some do not.
    #[error("either every pose or none carries a torque")]
    MixedTorque,
}

impl Payload {
    /// Nothing on the sensor.
    pub const NONE: Payload = Payload {
        mass_kg: 0.0,
        com_m: [0.0; 3],
        force_bias_n: [0.0; 3],
        torque_bias_nm: [0.0; 3],
    };

    /// Finite, a mass in [0, [`MAX_MASS_KG`]] and a centre of gravity within
    /// [`MAX_COM_DISTANCE_M`].
    pub fn validate(&self) -> Result<(), PayloadError> {
        let fields: [(&'static str, &[f64]); 4] = [
            ("mass_kg", std::slice::from_ref(&self.mass_kg)),
            ("com_m", &self.com_m),
            ("force_bias_n", &self.force_bias_n),
            ("torque_bias_nm", &self.torque_bias_nm),
        ];
        for (field, values) in fields {
            if !values.iter().all(|v| v.is_finite()) {
                return Err(PayloadError::NotFinite { field });
            }
        }
        if !(0.0..=MAX_MASS_KG).contains(&self.mass_kg) {
            return Err(PayloadError::Implausible {
                field: "mass_kg",
                value: self.mass_kg,
                allowed: "[0, 100] kg",
            });
        }
        let d = Vec3::from(self.com_m).norm();
        if d > MAX_COM_DISTANCE_M {
            return Err(PayloadError::Implausible {
                field: "com_m (distance)",
                value: d,
                allowed: "[0, 2] m",
            });
        }
        Ok(())
    }

    /// The weight's force and torque on the sensor, tool frame, when the tool frame's
    /// orientation in the base frame is `base_from_tool`.
    pub fn weight(&self, base_from_tool: &Matrix3<f64>) -> (Vec3, Vec3) {
        let f = base_from_tool.transpose() * (gravity() * self.mass_kg);
        (f, Vec3::from(self.com_m).cross(&f))
    }

    /// What the sensor reads with the payload on and no hand: bias plus weight.
    pub fn reading(&self, base_from_tool: &Matrix3<f64>) -> (Vec3, Vec3) {
        let (f, t) = self.weight(base_from_tool);
        (
            f + Vec3::from(self.force_bias_n),
            t + Vec3::from(self.torque_bias_nm),
        )
    }
}

/// Takes the payload off the sensor's samples, every tick.
///
/// Untared, a sample loses the whole predicted reading (bias and weight). After
/// [`Compensator::tared_at`] the sensor's zero already holds the bias and the weight at the
/// tare's pose: a sample then loses only the change of the weight since that pose, and the
/// bias stored with the payload (which drifts) plays no part.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Compensator {
    payload: Payload,
    /// The weight's wrench at the pose of the last tare.
    at_tare: Option<(Vec3, Vec3)>,
}

impl Compensator {
    /// Compensates `payload` on an untared sensor.
    pub fn new(payload: Payload) -> Self {
        Self {
            payload,
            at_tare: None,
        }
    }

    /// The payload compensated.
    pub fn payload(&self) -> &Payload {
        &self.payload
    }

    /// The sensor was zeroed with the tool at `base_from_tool`.
    pub fn tared_at(&mut self, base_from_tool: &Matrix3<f64>) {
        self.at_tare = Some(self.payload.weight(base_from_tool));
    }

    /// True once a tare's pose is known.
    pub fn is_tared(&self) -> bool {
        self.at_tare.is_some()
    }

    /// The hand's force and torque, tool frame, from a sample (tool frame) taken with the
    /// tool at `base_from_tool`.
    pub fn external(
        &self,
        base_from_tool: &Matrix3<f64>,
        force_n: &Vec3,
        torque_nm: &Vec3,
    ) -> (Vec3, Vec3) {
        let (f, t) = match self.at_tare {
            None => self.payload.reading(base_from_tool),
            Some((f0, t0)) => {
                let (f, t) = self.payload.weight(base_from_tool);
                (f - f0, t - t0)
            }
        };
        (force_n - f, torque_nm - t)
    }
}

/// A sample averaged while the arm stood still.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StillPose {
    /// The tool frame's orientation in the base frame (FK of the measured joints).
    pub base_from_tool: Matrix3<f64>,
    /// The force, newtons, tool frame.
    pub force_n: Vec3,
    /// The torque, newton-metres, tool frame; `None` from a 3-axis sensor.
    pub torque_nm: Option<Vec3>,
}

/// A payload estimated from still poses, and how well it fits them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PayloadFit {
    /// The estimate.
    pub payload: Payload,
    /// Root-mean-square of the force residuals over every axis of every pose, newtons.
    pub force_rms_n: f64,
    /// Likewise for torque, newton-metres; `None` without torques.
    pub torque_rms_nm: Option<f64>,
    /// The poses fitted.
    pub poses: usize,
    /// The centre of gravity was estimated (a 6-axis sensor and a payload heavy enough).
    pub has_com: bool,
}

/// The still poses a fit needs at least.
pub const MIN_POSES: usize = 3;

/// Least squares `a·x = b` by SVD, refused when the columns cannot be told apart.
fn solve(
    a: DMatrix<f64>,
    b: DVector<f64>,
    what: &'static str,
) -> Result<DVector<f64>, PayloadError> {
    // Columns scaled to unit norm, so that the condition compares directions, not units.
    let scale: Vec<f64> = a
        .column_iter()
        .map(|c| {
            let n = c.norm();
            if n > 0.0 { n } else { 1.0 }
        })
        .collect();
    let mut scaled = a;
    for (j, s) in scale.iter().enumerate() {
        scaled.column_mut(j).scale_mut(1.0 / s);
    }
    let svd = scaled.svd(true, true);
    let max = svd.singular_values.max();
    let min = svd.singular_values.min();
    let condition = if max > 0.0 { min / max } else { 0.0 };
    if condition.is_nan() || condition < MIN_CONDITION {
        return Err(PayloadError::PosesTooAlike { what, condition });
    }
    let x = svd
        .solve(&b, 0.0)
        .map_err(|_| PayloadError::PosesTooAlike { what, condition })?;
    Ok(DVector::from_iterator(
        x.len(),
        x.iter().zip(&scale).map(|(v, s)| v / s),
    ))
}

fn rms(residual: &DVector<f64>) -> f64 {
    (residual.norm_squared() / residual.len().max(1) as f64).sqrt()
}

/// Estimates the payload from still poses (at least [`MIN_POSES`], the tool tilted about two
/// axes for the centre of gravity).
///
/// Forces: `f_k = b_f + m·g_k` with `g_k = R_kᵀ·g`, linear in `(b_f, m)`. Torques:
/// `τ_k = b_τ + (m·c) × g_k`, linear in `(b_τ, m·c)`.
pub fn fit(poses: &[StillPose]) -> Result<PayloadFit, PayloadError> {
    if poses.len() < MIN_POSES {
        return Err(PayloadError::TooFewPoses {
            got: poses.len(),
            need: MIN_POSES,
        });
    }
    let with_torque = poses.iter().filter(|p| p.torque_nm.is_some()).count();
    if with_torque != 0 && with_torque != poses.len() {
        return Err(PayloadError::MixedTorque);
    }
    for p in poses {
        let finite = p.base_from_tool.iter().all(|v| v.is_finite())
            && p.force_n.iter().all(|v| v.is_finite())
            && p.torque_nm.is_none_or(|t| t.iter().all(|v| v.is_finite()));
        if !finite {
            return Err(PayloadError::NotFinite { field: "pose" });
        }
    }
    let k = poses.len();
    let g: Vec<Vec3> = poses
        .iter()
        .map(|p| p.base_from_tool.transpose() * gravity())
        .collect();

    let mut a = DMatrix::zeros(3 * k, 4);
    let mut b = DVector::zeros(3 * k);
    for (i, (p, gi)) in poses.iter().zip(&g).enumerate() {
        for r in 0..3 {
            a[(3 * i + r, r)] = 1.0;
            a[(3 * i + r, 3)] = gi[r];
            b[3 * i + r] = p.force_n[r];
        }
    }
    let x = solve(a.clone(), b.clone(), "the mass from the force bias")?;
    let force_rms_n = rms(&(&a * &x - &b));
    let mut payload = Payload {
        mass_kg: x[3],
        com_m: [0.0; 3],
        force_bias_n: [x[0], x[1], x[2]],
        torque_bias_nm: [0.0; 3],
    };

    let mut torque_rms_nm = None;
    let mut has_com = false;
    if with_torque == k {
        // τ = b_τ − [g]× p with p = m·c.
        let mut a = DMatrix::zeros(3 * k, 6);
        let mut b = DVector::zeros(3 * k);
        for (i, (p, gi)) in poses.iter().zip(&g).enumerate() {
            let skew = gi.cross_matrix();
            let t = p.torque_nm.unwrap_or_default();
            for r in 0..3 {
                a[(3 * i + r, r)] = 1.0;
                for c in 0..3 {
                    a[(3 * i + r, 3 + c)] = -skew[(r, c)];
                }
                b[3 * i + r] = t[r];
            }
        }
        let x = solve(
            a.clone(),
            b.clone(),
            "the centre of gravity from the torque bias",
        )?;
        torque_rms_nm = Some(rms(&(&a * &x - &b)));
        payload.torque_bias_nm = [x[0], x[1], x[2]];
        if payload.mass_kg >= MIN_MASS_FOR_COM_KG {
            let m = payload.mass_kg;
            payload.com_m = [x[3] / m, x[4] / m, x[5] / m];
            has_com = true;
        }
    }
    payload.validate()?;
    Ok(PayloadFit {
        payload,
        force_rms_n,
        torque_rms_nm,
        poses: k,
        has_com,
    })
}

/// How far from the start a calibration pose turns a joint at most, radians.
const CALIBRATION_SWING_RAD: f64 = 0.7;

/// How far inside the limits a calibration pose stays, radians.
const CALIBRATION_MARGIN_RAD: f64 = 0.1;

/// `count` configurations near `start` (the first is `start`, clamped into the limits) that
/// tilt the tool as many ways as the arm allows: the last three joints (the wrist) turned by
/// up to 0.7 rad (`CALIBRATION_SWING_RAD`) each way, chosen one after another to leave gravity, in
/// the tool frame, as far from the directions already taken as it can, then ordered nearest
/// first so that each move is short. The other joints stay where they are, so the tool point
/// moves little.
pub fn calibration_poses(robot: &Robot, start: &JointVector, count: usize) -> Vec<JointVector> {
    let n = robot.dof();
    let mut first = *start;
    robot.clamp_to_limits(&mut first, CALIBRATION_MARGIN_RAD);
    let wrist: Vec<usize> = (n.saturating_sub(3)..n)
        .filter(|&i| !robot.is_prismatic(i))
        .collect();
    // Each wrist joint at −, 0 or + its swing, within the limits.
    let mut candidates = Vec::new();
    let combos = 3usize.pow(wrist.len() as u32);
    for code in 0..combos {
        let mut q = first;
        let mut c = code;
        for &j in &wrist {
            let step = (c % 3) as f64 - 1.0;
            c /= 3;
            let lo = robot.min()[j] + CALIBRATION_MARGIN_RAD;
            let hi = robot.max()[j] - CALIBRATION_MARGIN_RAD;
            q[j] = (first[j] + step * CALIBRATION_SWING_RAD).clamp(lo.min(hi), hi.max(lo));
        }
        candidates.push(q);
    }
    let dir = |q: &JointVector| (robot.tool_rotation(q).transpose() * gravity()).normalize();
    let mut chosen = vec![first];
    let mut taken = vec![dir(&first)];
    while chosen.len() < count.max(1) {
        // The candidate whose gravity direction is farthest from the nearest one taken.
        let best = candidates
            .iter()
            .map(|q| {
                let d = dir(q);
                let near = taken.iter().map(|t| t.dot(&d)).fold(f64::MIN, f64::max);
                (q, near)
            })
            .min_by(|a, b| a.1.total_cmp(&b.1));
        match best {
            Some((q, near)) if near < 1.0 - 1e-9 => {
                taken.push(dir(q));
                chosen.push(*q);
            }
            // Nothing left that tilts the tool another way: fewer poses.
            _ => break,
        }
    }
    for q in &mut chosen {
        for v in q.iter_mut().skip(n).take(MAX_JOINTS - n) {
            *v = 0.0;
        }
    }
    // Visited nearest first (the largest joint travel), from the start: shorter moves.
    for k in 1..chosen.len() {
        let from = chosen[k - 1];
        let nearest = (k..chosen.len())
            .min_by(|&a, &b| {
                (chosen[a] - from)
                    .amax()
                    .total_cmp(&(chosen[b] - from).amax())
            })
            .unwrap_or(k);
        chosen.swap(k, nearest);
    }
    chosen
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::robot::SHIPPED_ROBOTS;

    /// Uniform and roughly normal numbers from a seed.
    struct Numbers(Box<dyn FnMut() -> f64>);

    impl Numbers {
        fn new(seed: u64) -> Self {
            Self(Box::new(crate::test_rng::uniform(seed)))
        }
        fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
            lo + (hi - lo) * (self.0)()
        }
        /// Irwin–Hall: the sum of twelve uniforms, less six.
        fn normal(&mut self) -> f64 {
            (0..12).map(|_| (self.0)()).sum::<f64>() - 6.0
        }
    }

    fn six_joint() -> Robot {
        let (_, text) = SHIPPED_ROBOTS[2];
        Robot::from_urdf(text, None, None).unwrap()
    }

    fn tool() -> Payload {
        Payload {
            mass_kg: 0.8,
            com_m: [0.01, -0.02, 0.06],
            force_bias_n: [1.5, -0.7, 2.2],
            torque_bias_nm: [0.05, 0.02, -0.03],
        }
    }

    fn still(robot: &Robot, q: &JointVector, payload: &Payload, torque: bool) -> StillPose {
        let r = robot.tool_rotation(q);
        let (f, t) = payload.reading(&r);
        StillPose {
            base_from_tool: r,
            force_n: f,
            torque_nm: torque.then_some(t),
        }
    }

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn a_six_axis_fit_recovers_mass_centre_and_biases_on_every_shipped_kind_of_wrist() {
        for robot in [Robot::paper_arm(), six_joint()] {
            let poses = calibration_poses(&robot, &robot.home(), 6);
            assert!(poses.len() >= MIN_POSES, "{} poses", poses.len());
            let samples: Vec<StillPose> = poses
                .iter()
                .map(|q| still(&robot, q, &tool(), true))
                .collect();
            let fit = fit(&samples).unwrap();
            let p = fit.payload;
            assert!(close(p.mass_kg, 0.8, 1e-9), "{p:?}");
            for i in 0..3 {
                assert!(close(p.com_m[i], tool().com_m[i], 1e-9), "{p:?}");
                assert!(close(p.force_bias_n[i], tool().force_bias_n[i], 1e-9));
                assert!(close(p.torque_bias_nm[i], tool().torque_bias_nm[i], 1e-9));
            }
            assert!(fit.has_com && fit.force_rms_n < 1e-9);
        }
    }

    #[test]
    fn a_three_axis_fit_gives_mass_and_bias_and_no_centre() {
        let robot = Robot::paper_arm();
        let samples: Vec<StillPose> = calibration_poses(&robot, &robot.home(), 5)
            .iter()
            .map(|q| still(&robot, q, &tool(), false))
            .collect();
        let fit = fit(&samples).unwrap();
        assert!(close(fit.payload.mass_kg, 0.8, 1e-9));
        assert_eq!(fit.payload.com_m, [0.0; 3]);
        assert!(!fit.has_com && fit.torque_rms_nm.is_none());
    }

    #[test]
    fn noise_shows_in_the_residual_and_barely_in_the_estimate() {
        let robot = six_joint();
        let mut rng = Numbers::new(11);
        let samples: Vec<StillPose> = calibration_poses(&robot, &robot.home(), 8)
            .iter()
            .map(|q| {
                let mut s = still(&robot, q, &tool(), true);
                s.force_n += Vec3::new(rng.normal(), rng.normal(), rng.normal()) * 0.05;
                s.torque_nm = s
                    .torque_nm
                    .map(|t| t + Vec3::new(rng.normal(), rng.normal(), rng.normal()) * 0.002);
                s
            })
            .collect();
        let fit = fit(&samples).unwrap();
        assert!(fit.force_rms_n > 0.01 && fit.force_rms_n < 0.1, "{fit:?}");
        assert!(close(fit.payload.mass_kg, 0.8, 0.02), "{fit:?}");
        let com_err = (Vec3::from(fit.payload.com_m) - Vec3::from(tool().com_m)).norm();
        assert!(com_err < 0.01, "{com_err}");
    }

    #[test]
    fn poses_that_do_not_tilt_the_tool_are_refused_by_name() {
        let robot = Robot::paper_arm();
        let q = robot.home();
        let mut turned = q;
        // The base joint turns the tool about the vertical: gravity stays where it was.
        turned[0] += 0.5;
        let samples: Vec<StillPose> = [q, turned, q]
            .iter()
            .map(|q| still(&robot, q, &tool(), false))
            .collect();
        let e = fit(&samples).unwrap_err();
        assert!(matches!(e, PayloadError::PosesTooAlike { .. }), "{e}");
        assert!(e.to_string().contains("tilt"), "{e}");
        assert!(matches!(
            fit(&samples[..2]),
            Err(PayloadError::TooFewPoses { got: 2, need: 3 })
        ));
        let mut bad = samples.clone();
        bad[1].force_n.x = f64::NAN;
        assert!(matches!(fit(&bad), Err(PayloadError::NotFinite { .. })));
        let mut mixed: Vec<StillPose> = calibration_poses(&robot, &q, 4)
            .iter()
            .map(|q| still(&robot, q, &tool(), true))
            .collect();
        mixed[0].torque_nm = None;
        assert_eq!(fit(&mixed), Err(PayloadError::MixedTorque));
    }

    #[test]
    fn compensation_leaves_only_the_hand_tared_or_not() {
        let robot = six_joint();
        let mut rng = Numbers::new(5);
        let mut tared = Compensator::new(tool());
        let q0 = robot.home();
        // Taring zeroes the sensor at q0: it then reads the reading less its value at q0.
        let (f0, t0) = tool().reading(&robot.tool_rotation(&q0));
        tared.tared_at(&robot.tool_rotation(&q0));
        let untared = Compensator::new(tool());
        for _ in 0..200 {
            let mut q = robot.home();
            for i in 0..robot.dof() {
                q[i] = rng.uniform(robot.min()[i], robot.max()[i]);
            }
            let r = robot.tool_rotation(&q);
            let hand_f = Vec3::new(rng.normal(), rng.normal(), rng.normal()) * 5.0;
            let hand_t = Vec3::new(rng.normal(), rng.normal(), rng.normal()) * 0.5;
            let (f, t) = tool().reading(&r);
            let (ef, et) = untared.external(&r, &(f + hand_f), &(t + hand_t));
            assert!((ef - hand_f).norm() < 1e-9 && (et - hand_t).norm() < 1e-9);
            let (ef, et) = tared.external(&r, &(f + hand_f - f0), &(t + hand_t - t0));
            assert!((ef - hand_f).norm() < 1e-9 && (et - hand_t).norm() < 1e-9);
        }
    }

    #[test]
    fn implausible_payloads_are_refused() {
        let mut p = tool();
        p.mass_kg = -1.0;
        assert!(matches!(
            p.validate(),
            Err(PayloadError::Implausible { .. })
        ));
        p.mass_kg = f64::INFINITY;
        assert!(matches!(
            p.validate(),
            Err(PayloadError::NotFinite { field: "mass_kg" })
        ));
        let mut p = tool();
        p.com_m = [3.0, 0.0, 0.0];
        assert!(p.validate().is_err());
        assert!(tool().validate().is_ok() && Payload::NONE.validate().is_ok());
    }

    #[test]
    fn calibration_poses_stay_inside_the_limits() {
        for robot in [Robot::paper_arm(), six_joint()] {
            for q in calibration_poses(&robot, robot.max(), 6) {
                assert!(robot.within_limits(&q), "{q:?}");
            }
        }
    }
}
