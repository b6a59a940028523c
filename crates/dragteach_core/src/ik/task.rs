//! The IK's task: the tool point's position (3 equations) or the tool frame's full pose (6:
//! the position, then the orientation). The redundancy is the joints the task leaves free,
//! `r = joints − task dimensions`.
//!
//! A pose's orientation error is the logarithm of the rotation from the tool's orientation
//! to the target's, as a rotation vector in the base frame: `log(R_target · R_toolᵀ)`. To
//! first order it is what the angular rows of the task Jacobian (`z_i` for a rotation,
//! zero for a slide) map a joint step to, so a Newton step on `[e_position; e_orientation]`
//! converges quadratically, and its size is the angle left to turn however large it is (up
//! to a half turn).
//!
//! Nothing here is on the paper arm's path yet: its controller and IK keep their own
//! position task.
//!
//! # Examples
//! ```
//! use dragteach_core::Robot;
//! use dragteach_core::ik::task::Task;
//! let robot = Robot::paper_arm();
//! let q = robot.home();
//! let task = Task::Pose(robot.tool_pose(&q));
//! assert_eq!(task.redundancy(&robot), None); // four joints cannot hold six equations
//! let task = Task::Position(robot.fk(&q));
//! assert_eq!(task.redundancy(&robot), Some(1));
//! assert!(task.error(&robot.chain(&q)).norm() < 1e-15);
//! ```

use nalgebra::{Matrix3, Rotation3, SMatrix, UnitQuaternion, Vector6};

use crate::Vec3;
use crate::kinematics::{Chain, jacobian_of};
use crate::robot::{MAX_JOINTS, Robot, Transform};

/// A task's error, `target − current`: the position (metres), then for a pose the
/// orientation's rotation vector (radians); rows past the task's dimension are zero.
pub type TaskError = Vector6<f64>;

/// A task's Jacobian: the position rows, then for a pose the angular rows; rows past the
/// task's dimension and columns past the robot's joints are zero.
pub type TaskJacobian = SMatrix<f64, 6, MAX_JOINTS>;

/// What the IK asks of the tool.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Task {
    /// The tool point at this position (base frame).
    Position(Vec3),
    /// The tool frame at this pose, `base_from_tool`.
    Pose(Transform),
}

impl Task {
    /// The number of equations: 3 or 6.
    pub fn dimension(&self) -> usize {
        match self {
            Task::Position(_) => 3,
            Task::Pose(_) => 6,
        }
    }

    /// The joints the task leaves free, `joints − dimension`; `None` where the robot has
    /// fewer joints than the task has equations.
    pub fn redundancy(&self, robot: &Robot) -> Option<usize> {
        robot.dof().checked_sub(self.dimension())
    }

    /// True when every number of the target is finite.
    pub fn is_finite(&self) -> bool {
        match self {
            Task::Position(p) => p.iter().all(|v| v.is_finite()),
            Task::Pose(t) => {
                t.translation.vector.iter().all(|v| v.is_finite())
                    && t.rotation.matrix().iter().all(|v| v.is_finite())
            }
        }
    }

    /// The target's position.
    pub fn position(&self) -> Vec3 {
        match self {
            Task::Position(p) => *p,
            Task::Pose(t) => t.translation.vector,
        }
    }

    /// `target − current` for a walked chain.
    pub fn error(&self, chain: &Chain) -> TaskError {
        let mut e = TaskError::zeros();
        let dp = self.position() - chain.tool_position;
        e.fixed_rows_mut::<3>(0).copy_from(&dp);
        if let Task::Pose(t) = self {
            let turn = rotation_error(t.rotation.matrix(), &chain.tool_rotation);
            e.fixed_rows_mut::<3>(3).copy_from(&turn);
        }
        e
    }

    /// The task's Jacobian at a walked chain: the position Jacobian, and for a pose the
    /// angular velocity of the tool per joint (its turning axis, [`Chain::turning_axis`]).
    pub fn jacobian(&self, chain: &Chain) -> TaskJacobian {
        let mut j = TaskJacobian::zeros();
        j.fixed_rows_mut::<3>(0).copy_from(&jacobian_of(chain));
        if let Task::Pose(_) = self {
            for i in 0..chain.dof {
                j.fixed_view_mut::<3, 1>(3, i)
                    .copy_from(&chain.turning_axis(i));
            }
        }
        j
    }
}

/// The rotation vector (axis × angle, the angle in [0, π]) of a rotation matrix: its
/// logarithm. Accurate at every angle: by way of the unit quaternion (Shepperd's method,
/// stable at a half turn) and the arc tangent of its vector and scalar parts (no arc cosine,
/// which loses half the digits near zero).
pub fn rotation_log(r: &Matrix3<f64>) -> Vec3 {
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*r));
    // The same rotation with a non-negative scalar part: the angle is at most π.
    let (w, v) = if q.w < 0.0 {
        (-q.w, -q.imag())
    } else {
        (q.w, q.imag())
    };
    let s = v.norm();
    if s < 1e-300 {
        return Vec3::zeros();
    }
    let angle = 2.0 * s.atan2(w);
    v * (angle / s)
}

/// The rotation vector that turns `current` onto `target`, in the base frame:
/// `log(target · currentᵀ)`.
pub fn rotation_error(target: &Matrix3<f64>, current: &Matrix3<f64>) -> Vec3 {
    rotation_log(&(target * current.transpose()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::JointVector;
    use crate::robot::SHIPPED_ROBOTS;

    fn panda() -> Robot {
        let (_, text) = SHIPPED_ROBOTS[4];
        Robot::from_urdf(text, None, None).expect("shipped")
    }

    fn exp(w: &Vec3) -> Matrix3<f64> {
        *Rotation3::from_scaled_axis(*w).matrix()
    }

    #[test]
    fn the_logarithm_undoes_the_exponential_at_every_angle() {
        let axis = Vec3::new(0.3, -0.5, 0.8).normalize();
        for angle in [
            0.0,
            1e-12,
            1e-9,
            1e-4,
            0.5,
            2.0,
            3.1,
            std::f64::consts::PI - 1e-7,
        ] {
            let w = axis * angle;
            let back = rotation_log(&exp(&w));
            assert!(
                (back - w).norm() <= 1e-15 + 1e-13 * angle,
                "{angle}: {back:?}"
            );
        }
        // A half turn comes back as a half turn about the same axis (either sign).
        let back = rotation_log(&exp(&(axis * std::f64::consts::PI)));
        assert!((back.norm() - std::f64::consts::PI).abs() < 1e-12);
        assert!(back.normalize().dot(&axis).abs() > 1.0 - 1e-12);
    }

    #[test]
    fn the_angular_rows_match_finite_differences_of_the_orientation() {
        let robot = panda();
        let mut next = crate::test_rng::uniform(9);
        let h = 1e-6;
        for _ in 0..50 {
            let mut q = JointVector::zeros();
            for i in 0..robot.dof() {
                q[i] = robot.min()[i] + (robot.max()[i] - robot.min()[i]) * next();
            }
            let chain = robot.chain(&q);
            let task = Task::Pose(robot.tool_pose(&q));
            let j = task.jacobian(&chain);
            assert!(task.error(&chain).norm() < 1e-15);
            for k in 0..robot.dof() {
                let (mut qp, mut qm) = (q, q);
                qp[k] += h;
                qm[k] -= h;
                let w = rotation_error(&robot.tool_rotation(&qp), &robot.tool_rotation(&qm))
                    / (2.0 * h);
                let col: Vec3 = j.fixed_view::<3, 1>(3, k).into_owned();
                assert!((w - col).norm() < 1e-8, "joint {k}");
            }
            // A position task has no angular rows.
            assert_eq!(
                Task::Position(chain.tool_position)
                    .jacobian(&chain)
                    .fixed_rows::<3>(3)
                    .amax(),
                0.0
            );
        }
    }

    #[test]
    fn newton_on_the_pose_error_converges_quadratically() {
        let robot = panda();
        assert_eq!(
            Task::Pose(Transform::identity()).redundancy(&robot),
            Some(1)
        );
        let mut goal = robot.home();
        goal[1] += 0.3;
        goal[3] -= 0.4;
        goal[5] += 0.2;
        let task = Task::Pose(robot.tool_pose(&goal));
        let mut q = robot.home();
        let mut errors = Vec::new();
        for _ in 0..8 {
            let chain = robot.chain(&q);
            let e = task.error(&chain);
            errors.push(e.norm());
            let j = task.jacobian(&chain);
            let pinv = j.pseudo_inverse(1e-12).expect("SVD converges");
            q += pinv * e;
        }
        let last = task.error(&robot.chain(&q)).norm();
        assert!(last < 1e-12, "{errors:?} then {last}");
        // Quadratic: once small, each error is about the square of the one before.
        let k = errors.iter().position(|e| *e < 1e-2).expect("closes in");
        assert!(errors[k + 1] < 10.0 * errors[k] * errors[k], "{errors:?}");
    }
}
