//! The simulated sensor: a constant force (zero by default) at a fixed rate, so that the
//! only force on the arm is the page's virtual force.
//!
//! Spec: `sim?rate=100&force=0,0,0`; with `torque=X,Y,Z` (or `axes=6`) a 6-axis sensor.

use std::time::{Duration, Instant};

use super::{ForceSensor, FrameError, Wrench};
use crate::Error;
use crate::spec::{self, DeviceSpec};

/// A sensor that reads a constant force.
#[derive(Debug)]
pub struct SimSensor {
    period: Duration,
    wrench: Wrench,
    axes: usize,
    next: Instant,
}

impl SimSensor {
    /// From `sim?rate=HZ&force=X,Y,Z&torque=X,Y,Z`.
    pub fn from_spec(spec: &DeviceSpec) -> Result<Self, Error> {
        let rate_hz = spec.get_f64("rate")?.unwrap_or(100.0);
        if !(1.0..=1000.0).contains(&rate_hz) {
            return Err(Error::OutOfRange {
                option: "sim sensor rate",
                value: rate_hz,
                unit: " Hz",
                allowed: "in [1, 1000]".into(),
            });
        }
        let force_n = match spec.get("force") {
            Some(v) => spec::parse_one_or_three(v)?,
            None => [0.0; 3],
        };
        let mut axes = super::axes_of(spec)?;
        let torque_nm = match spec.get("torque") {
            Some(v) => {
                axes = 6;
                spec::parse_one_or_three(v)?
            }
            None => [0.0; 3],
        };
        let mut wrench = [0.0; 6];
        wrench[..3].copy_from_slice(&force_n);
        wrench[3..].copy_from_slice(&torque_nm);
        Ok(Self {
            period: Duration::from_secs_f64(1.0 / rate_hz),
            wrench,
            axes,
            next: Instant::now(),
        })
    }
}

impl ForceSensor for SimSensor {
    fn axes(&self) -> usize {
        self.axes
    }

    fn read_frame(&mut self, timeout: Duration) -> Result<Wrench, FrameError> {
        let now = Instant::now();
        if self.next > now + timeout {
            std::thread::sleep(timeout);
            return Err(FrameError::Timeout);
        }
        if self.next > now {
            std::thread::sleep(self.next - now);
        }
        self.next = (self.next + self.period).max(Instant::now());
        Ok(self.wrench)
    }
}
