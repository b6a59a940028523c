//! The simulated arm: the core's first-order joint model behind the driver interface.
//!
//! Spec: `sim?time_constant_ms=15`.

use dragteach_core::{JointVector, Robot, SimArm};

use super::{ArmDriver, ArmError, ArmStatus};
use crate::Error;
use crate::spec::DeviceSpec;

/// A simulated arm.
#[derive(Debug)]
pub struct SimArmDriver {
    arm: SimArm,
    hold: JointVector,
    status: ArmStatus,
}

impl SimArmDriver {
    /// At the robot's home pose, disabled.
    pub fn from_spec(spec: &DeviceSpec, robot: &Robot) -> Result<Self, Error> {
        let mut arm = SimArm::new(robot, robot.home());
        if let Some(ms) = spec.get_f64("time_constant_ms")? {
            if !(0.0..=1000.0).contains(&ms) {
                return Err(Error::OutOfRange {
                    option: "time_constant_ms",
                    value: ms,
                    unit: "",
                    allowed: "in [0, 1000]".into(),
                });
            }
            arm.time_constant_s = ms / 1000.0;
        }
        let hold = *arm.q();
        Ok(Self {
            arm,
            hold,
            status: ArmStatus::default(),
        })
    }
}

impl ArmDriver for SimArmDriver {
    fn enable(&mut self) -> Result<(), ArmError> {
        self.hold = *self.arm.q();
        self.status = ArmStatus {
            enabled: true,
            faulted: false,
        };
        Ok(())
    }

    fn disable(&mut self) -> Result<(), ArmError> {
        self.status.enabled = false;
        Ok(())
    }

    fn quick_stop(&mut self) -> Result<(), ArmError> {
        self.hold = *self.arm.q();
        self.status.enabled = false;
        Ok(())
    }

    fn actual(&mut self) -> Result<JointVector, ArmError> {
        Ok(*self.arm.q())
    }

    fn cycle(&mut self, target: &JointVector, dt_s: f64) -> Result<(), ArmError> {
        if !self.status.enabled {
            // Brakes on: the joints stay where they are.
            return Err(ArmError::NotEnabled);
        }
        if !target.iter().all(|v| v.is_finite()) {
            self.arm.step(&self.hold, dt_s);
            return Err(ArmError::BadTarget);
        }
        self.hold = *target;
        self.arm.step(target, dt_s);
        Ok(())
    }

    fn status(&self) -> ArmStatus {
        self.status
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn follows_only_when_enabled() {
        let robot = Robot::paper_arm();
        let spec = DeviceSpec::parse("sim").unwrap();
        let mut arm = SimArmDriver::from_spec(&spec, &robot).unwrap();
        let start = arm.actual().unwrap();
        let mut target = start;
        target[0] += 0.1;
        assert_eq!(arm.cycle(&target, 1e-3), Err(ArmError::NotEnabled));
        assert_eq!(arm.actual().unwrap(), start);
        arm.enable().unwrap();
        for _ in 0..200 {
            arm.cycle(&target, 1e-3).unwrap();
        }
        assert!((arm.actual().unwrap()[0] - target[0]).abs() < 1e-3);
        let mut nan = target;
        nan[1] = f64::NAN;
        assert_eq!(arm.cycle(&nan, 1e-3), Err(ArmError::BadTarget));
        assert!(arm.actual().unwrap()[1].is_finite());
        arm.quick_stop().unwrap();
        assert!(!arm.status().enabled);
    }
}
