//! Gravity compensation in the closed loop: a simulated sensor on the tool carries a 0.8 kg
//! tool and offsets; the arm is taken through the calibration poses, the payload fitted and
//! the sensor tared. Then, for more than 10 s, the wrist is turned a little at a time by
//! joint moves (as a program or the page's jog would) and after each the arm is left in
//! guiding with no hand on it. Compensated, the tool point stays within 1 mm of where each
//! move left it; uncompensated, the weight's change since the tare drags it away.

#[cfg(target_family = "wasm")]
use wasm_bindgen_test::wasm_bindgen_test as test;
#[cfg(target_family = "wasm")]
wasm_bindgen_test::wasm_bindgen_test_configure!(run_in_browser);

use dragteach_core::payload::{self, Compensator, Payload, StillPose};
use dragteach_core::random::SplitMix;
use dragteach_core::robot::SHIPPED_ROBOTS;
use dragteach_core::{AdmittanceParams, Controller, JointVector, Robot, SimArm, Vec3};
use nalgebra::Matrix3;

const DT: f64 = 1e-3;

/// The tool on the sensor, and the sensor's offsets.
fn true_tool() -> Payload {
    Payload {
        mass_kg: 0.8,
        com_m: [0.02, -0.01, 0.08],
        force_bias_n: [1.2, -0.8, 0.5],
        torque_bias_nm: [0.04, -0.02, 0.01],
    }
}

/// A sensor on the tool: the tool's weight, the offsets, a zero set by taring, and noise.
struct Sensor {
    tool: Payload,
    zero: (Vec3, Vec3),
    rng: SplitMix,
    six_axis: bool,
}

impl Sensor {
    fn normal(&mut self) -> f64 {
        (0..12).map(|_| self.rng.next_f64()).sum::<f64>() - 6.0
    }

    /// One sample, tool frame, with the tool at `r`.
    fn read(&mut self, r: &Matrix3<f64>) -> (Vec3, Vec3) {
        let (f, t) = self.tool.reading(r);
        let nf = Vec3::new(self.normal(), self.normal(), self.normal()) * 0.05;
        let nt = Vec3::new(self.normal(), self.normal(), self.normal()) * 0.002;
        let t = if self.six_axis {
            t - self.zero.1 + nt
        } else {
            Vec3::zeros()
        };
        (f - self.zero.0 + nf, t)
    }

    fn tare(&mut self, r: &Matrix3<f64>) {
        self.zero = (Vec3::zeros(), Vec3::zeros());
        let mut sum = (Vec3::zeros(), Vec3::zeros());
        for _ in 0..50 {
            let (f, t) = self.read(r);
            sum = (sum.0 + f, sum.1 + t);
        }
        self.zero = (sum.0 / 50.0, sum.1 / 50.0);
    }
}

struct Rig {
    c: Controller,
    arm: SimArm,
    sensor: Sensor,
    comp: Compensator,
    t: f64,
}

impl Rig {
    fn tick(&mut self) {
        let r = self.c.robot().tool_rotation(self.arm.q());
        let (f, t) = self.sensor.read(&r);
        let (f, _) = self.comp.external(&r, &f, &t);
        let f = r * f;
        self.c.set_force([f.x, f.y, f.z], self.t).expect("finite");
        let q = self.c.tick(self.t, self.arm.q()).q_command;
        self.arm.step(&q, DT);
        self.t += DT;
    }

    /// Moves to `q` and waits for the arm to settle.
    fn go(&mut self, q: &JointVector) {
        self.c.move_to(q).expect("within limits");
        while self.c.is_moving() {
            self.tick();
        }
        for _ in 0..300 {
            self.tick();
        }
    }

    /// The sensor averaged over 0.2 s at rest.
    fn still(&mut self) -> StillPose {
        let r = self.c.robot().tool_rotation(self.arm.q());
        let (mut f, mut t) = (Vec3::zeros(), Vec3::zeros());
        for _ in 0..200 {
            let s = self.sensor.read(&r);
            f += s.0;
            t += s.1;
            self.tick();
        }
        StillPose {
            base_from_tool: r,
            force_n: f / 200.0,
            torque_nm: self.sensor.six_axis.then_some(t / 200.0),
        }
    }
}

struct Outcome {
    /// Farthest the tool point got from where it was left, metres.
    drift_m: f64,
    /// How far gravity turned in the tool frame from the tare's pose at most, radians.
    reorientation_rad: f64,
    fit: Option<payload::PayloadFit>,
}

/// Calibrates (or not), tares at `start`, then turns the wrist step by step for 10 s,
/// leaving the arm in guiding with no hand after each step.
fn run(robot: Robot, start: &JointVector, compensate: bool, six_axis: bool, seed: u64) -> Outcome {
    let params = AdmittanceParams::default();
    let home = robot.home();
    let mut rig = Rig {
        arm: SimArm::new(&robot, home),
        c: Controller::new(robot, params).expect("valid"),
        sensor: Sensor {
            tool: true_tool(),
            zero: (Vec3::zeros(), Vec3::zeros()),
            rng: SplitMix(seed),
            six_axis,
        },
        comp: Compensator::new(Payload::NONE),
        t: 0.0,
    };
    let mut fit = None;
    if compensate {
        let poses = payload::calibration_poses(rig.c.robot(), &home, 6);
        let mut stills = Vec::new();
        for q in &poses {
            rig.go(q);
            stills.push(rig.still());
        }
        let f = payload::fit(&stills).expect("the calibration poses tilt the tool");
        rig.comp = Compensator::new(f.payload);
        fit = Some(f);
    }
    rig.go(start);
    let r0 = rig.c.robot().tool_rotation(rig.arm.q());
    rig.sensor.tare(&r0);
    rig.comp.tared_at(&r0);
    let g0 = r0.transpose() * payload::gravity();
    let mut drift_m: f64 = 0.0;
    let mut reorientation_rad: f64 = 0.0;
    let n = rig.c.robot().dof();
    let start_t = rig.t;
    let mut step = 0;
    while rig.t - start_t < 10.0 {
        // The wrist turns a little, one way for a dozen steps and then back.
        let mut q = rig.c.output().q_command;
        let sign = if (step / 12) % 2 == 0 { 1.0 } else { -1.0 };
        q[n - 1] += 0.08 * sign;
        q[n - 2] -= 0.02 * sign;
        step += 1;
        rig.c.robot().clamp_to_limits(&mut q, 0.1);
        rig.c.move_to(&q).expect("within limits");
        while rig.c.is_moving() {
            rig.tick();
        }
        let p0 = rig.c.robot().fk(&rig.c.output().q_command);
        for _ in 0..400 {
            rig.tick();
            drift_m = drift_m.max((rig.c.robot().fk(&rig.c.output().q_command) - p0).norm());
        }
        let g = rig.c.robot().tool_rotation(rig.arm.q()).transpose() * payload::gravity();
        reorientation_rad = reorientation_rad.max(g0.angle(&g));
    }
    Outcome {
        drift_m,
        reorientation_rad,
        fit,
    }
}

fn check(robot: Robot, six_axis: bool, seed: u64) {
    let start = robot.home();
    let name = robot.name().to_owned();
    let on = run(robot.clone(), &start, true, six_axis, seed);
    let off = run(robot, &start, false, six_axis, seed);
    let fit = on.fit.expect("fitted");
    eprintln!(
        "{name} ({} axes): compensated drift {:.3} mm, uncompensated {:.1} mm, tool turned \
         {:.2} rad; fit {:?}",
        if six_axis { 6 } else { 3 },
        on.drift_m * 1e3,
        off.drift_m * 1e3,
        on.reorientation_rad,
        fit
    );
    assert!(
        (fit.payload.mass_kg - 0.8).abs() < 0.02,
        "{name}: fitted {fit:?}"
    );
    assert!(
        on.reorientation_rad > 0.25,
        "{name}: the tool turned only {:.3} rad: nothing was tested",
        on.reorientation_rad
    );
    assert!(
        on.drift_m <= 1e-3,
        "{name}: compensated, the tool point drifted {:.2} mm (tool turned {:.2} rad)",
        on.drift_m * 1e3,
        on.reorientation_rad
    );
    // The control: without compensation the same run breaks the 1 mm bound, by half again.
    assert!(
        off.drift_m > 1.5e-3,
        "{name}: uncompensated, the tool point drifted only {:.2} mm: the test shows nothing",
        off.drift_m * 1e3
    );
}

#[test]
fn the_papers_arm_holds_still_as_its_tool_pitches_3_axis() {
    check(Robot::paper_arm(), false, 1);
}

#[test]
fn the_papers_arm_holds_still_as_its_tool_pitches_6_axis() {
    check(Robot::paper_arm(), true, 2);
}

#[test]
fn the_six_joint_arm_holds_still_as_its_tool_turns() {
    let (_, text) = SHIPPED_ROBOTS[2];
    check(
        Robot::from_urdf(text, None, None).expect("shipped"),
        true,
        3,
    );
}
