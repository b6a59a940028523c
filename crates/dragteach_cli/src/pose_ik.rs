//! `dragteach ik X Y Z --rpy R P Y | --quat W X Y Z`: the full pose, solved by the core's
//! task IK (`ik::pose`), and the pose lines of `--batch`.

use anyhow::{Context, Result, bail};
use dragteach_core::ik::pose::{PoseOptions, PoseSolution};
use dragteach_core::ik::task::Task;
use dragteach_core::robot::Transform;
use dragteach_core::robot::model::{transform_from_xyz_rpy, xyz_rpy_of};
use dragteach_core::{JointVector, Robot};
use nalgebra::{Quaternion, Translation3, UnitQuaternion};
use serde_json::json;

use crate::cli::MethodArg;

/// The target pose from its position and either roll, pitch, yaw (fixed axes, as URDF's
/// `rpy`) or a quaternion `w x y z` (normalized; it must not be zero).
pub fn pose_of(xyz: [f64; 3], rpy: Option<&[f64]>, quat: Option<&[f64]>) -> Result<Transform> {
    let finite = |v: &[f64], what: &str| -> Result<()> {
        if v.iter().all(|x| x.is_finite()) {
            Ok(())
        } else {
            bail!("{what} {v:?} is not finite")
        }
    };
    finite(&xyz, "the position")?;
    match (rpy, quat) {
        (Some(r), None) if r.len() == 3 => {
            finite(r, "--rpy")?;
            Ok(transform_from_xyz_rpy(xyz, [r[0], r[1], r[2]]))
        }
        (None, Some(q)) if q.len() == 4 => {
            finite(q, "--quat")?;
            let raw = Quaternion::new(q[0], q[1], q[2], q[3]);
            if raw.norm() < 1e-9 {
                bail!("--quat {q:?} is zero: no rotation");
            }
            let unit = UnitQuaternion::from_quaternion(raw);
            Ok(Transform::from_parts(
                Translation3::new(xyz[0], xyz[1], xyz[2]),
                unit.to_rotation_matrix(),
            ))
        }
        _ => bail!("a pose takes --rpy R P Y or --quat W X Y Z"),
    }
}

/// The options of a pose solve for a method: `augmented` makes W stationary on the
/// self-motion, `dls` leaves it where the target is first reached.
pub fn options(method: MethodArg, from: Option<JointVector>) -> Result<PoseOptions> {
    let optimize = match method {
        MethodArg::Augmented => true,
        MethodArg::Dls => false,
        MethodArg::Projection | MethodArg::Sampling => {
            bail!("a full pose is solved by --method augmented or dls")
        }
    };
    Ok(PoseOptions {
        from,
        optimize,
        ..PoseOptions::default()
    })
}

/// Solves a pose: the JSON line and whether it converged.
pub fn solve(
    robot: &Robot,
    target: &Transform,
    options: &PoseOptions,
) -> Result<(serde_json::Value, bool)> {
    let s = robot.solve_task_ik(&Task::Pose(*target), options)?;
    Ok((solution_json(robot, &s), s.converged))
}

fn solution_json(robot: &Robot, s: &PoseSolution) -> serde_json::Value {
    let mut v = json!({
        "q_rad": robot.to_vec(&s.q),
        "position_error_m": s.position_error_m,
        "orientation_error_rad": s.orientation_error_rad,
        "w": s.w,
        "iterations": s.iterations,
        "converged": s.converged,
        "solver": if s.closed_form { "closed_form" } else { "newton" },
    });
    if !s.converged {
        let (xyz, rpy) = xyz_rpy_of(&robot.tool_pose(&s.q));
        v["closest"] = json!({"xyz_m": xyz, "rpy_rad": rpy});
    }
    v
}

/// A batch line of a pose: `x,y,z,roll,pitch,yaw` (6 numbers) or `x,y,z,w,qx,qy,qz` (7);
/// `None` for a line of another length (a point, or malformed: the caller says).
pub fn parse_pose_line(line: &str) -> Result<Option<Transform>> {
    let fields: Vec<&str> = line.split(',').map(str::trim).collect();
    if fields.len() != 6 && fields.len() != 7 {
        return Ok(None);
    }
    let values: Vec<f64> = fields
        .iter()
        .map(|s| {
            s.parse::<f64>()
                .with_context(|| format!("{s:?} is not a number"))
        })
        .collect::<Result<_>>()?;
    let xyz = [values[0], values[1], values[2]];
    let pose = if values.len() == 6 {
        pose_of(xyz, Some(&values[3..]), None)?
    } else {
        pose_of(xyz, None, Some(&values[3..]))?
    };
    Ok(Some(pose))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_quaternion_and_its_roll_pitch_yaw_are_one_pose() {
        let a = pose_of([0.1, 0.2, 0.3], Some(&[0.3, -0.2, 1.1]), None).expect("rpy");
        let q = UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1);
        // Scaled: a quaternion is normalized.
        let b = pose_of(
            [0.1, 0.2, 0.3],
            None,
            Some(&[2.0 * q.w, 2.0 * q.i, 2.0 * q.j, 2.0 * q.k]),
        )
        .expect("quat");
        assert!((a.rotation.matrix() - b.rotation.matrix()).norm() < 1e-12);
        assert!(pose_of([0.0; 3], None, Some(&[0.0; 4])).is_err());
        assert!(pose_of([0.0, f64::NAN, 0.0], Some(&[0.0; 3]), None).is_err());
        assert!(parse_pose_line("1,2,3").expect("a point").is_none());
        assert!(parse_pose_line("1,2,3,0,0,x").is_err());
        let line = parse_pose_line("0.1,0.2,0.3,0.3,-0.2,1.1").expect("6 numbers");
        assert_eq!(line, Some(a));
    }
}
