//! The simulated sensor: a constant force (zero by default) at a fixed rate, so that the
//! only force on the arm is the page's virtual force; or a sensor on the tool that carries a
//! tool: its weight, turning with the tool as the arm moves, on top of the constant (which is
//! then the sensor's bias).
//!
//! Spec: `sim?rate=100&force=0,0,0`; with `torque=X,Y,Z` (or `axes=6`) a 6-axis sensor; with
//! `mass=KG&com=X,Y,Z` (metres, tool frame) a tool of that mass hangs on it (`frame=tool`
//! only: it reads the weight at the tool's orientation, which the control loop publishes
//! every tick from the measured joints, [`super::ToolOrientation`]).

use std::time::{Duration, Instant};

use dragteach_core::Vec3;
use dragteach_core::payload::Payload;

use super::{ForceSensor, FrameError, ToolOrientation, Wrench};
use crate::Error;
use crate::spec::{self, DeviceSpec};

/// A sensor that reads a constant force, and a tool's weight when one hangs on it.
#[derive(Debug)]
pub struct SimSensor {
    period: Duration,
    wrench: Wrench,
    axes: usize,
    next: Instant,
    /// The tool (its bias zero: the constant is the bias) and where the loop says it is.
    tool: Option<(Payload, ToolOrientation)>,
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
        let tool = match spec.get_f64("mass")? {
            None => {
                if spec.get("com").is_some() {
                    return Err(Error::OptionNeeds {
                        option: "com",
                        needs: "mass",
                    });
                }
                None
            }
            Some(mass_kg) => {
                let com_m = match spec.get("com") {
                    Some(v) => spec::parse_one_or_three(v)?,
                    None => [0.0; 3],
                };
                let payload = Payload {
                    mass_kg,
                    com_m,
                    ..Payload::NONE
                };
                payload.validate().map_err(|e| Error::SimTool {
                    message: e.to_string(),
                })?;
                Some((payload, ToolOrientation::default()))
            }
        };
        Ok(Self {
            period: Duration::from_secs_f64(1.0 / rate_hz),
            wrench,
            axes,
            next: Instant::now(),
            tool,
        })
    }

    /// Where the loop is to publish the tool's orientation, when a tool hangs on the sensor.
    pub fn tool_orientation(&self) -> Option<ToolOrientation> {
        self.tool.as_ref().map(|(_, o)| o.clone())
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
        let Some((payload, orientation)) = &self.tool else {
            return Ok(self.wrench);
        };
        // No orientation yet (the loop has not measured the arm): no frame.
        let Some(r) = orientation.latest() else {
            return Err(FrameError::Timeout);
        };
        let (f, t) = payload.weight(&r);
        let w = &self.wrench;
        let t = if self.axes == 6 { t } else { Vec3::zeros() };
        Ok([
            w[0] + f.x,
            w[1] + f.y,
            w[2] + f.z,
            w[3] + t.x,
            w[4] + t.y,
            w[5] + t.z,
        ])
    }
}
