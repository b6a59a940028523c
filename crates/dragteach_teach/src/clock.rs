//! The program clock: program time `τ` runs at a rate `k = dτ/dt` between 0 (paused) and
//! the speed override (0.1 to 1). A change of rate, a pause, a resume or a stop at a
//! waypoint is a jerk-limited profile of `τ` (Ruckig's: velocity control to a new rate, or
//! position control to a stop at a given `τ`) within [`ClockLimits`], worked out when it is
//! asked for; each tick only reads it, without allocating.
//!
//! With `q(t) = q_p(τ(t))`, `q̈ = q_p̈ k² + q_ṗ k̇` and `q⃛ = q_p⃛ k³ + 3 q_p̈ k k̇ + q_ṗ k̈`: the
//! plan keeps the first terms within a share of the limits, the clock the rest
//! ([`crate::timing::PlanLimits::clock`]).

use rsruckig::prelude::*;

use crate::timing::ClockLimits;

/// The program clock.
#[derive(Debug, Clone)]
pub struct Clock {
    limits: ClockLimits,
    /// The profile in force (when `active`) and the wall time into it.
    profile: Trajectory<1>,
    active: bool,
    /// Where the next profile is worked out; swapped with `profile` once it is good. Both
    /// are made with the clock: a new one allocates, and a pause, a step or an override is
    /// a command of the 1 kHz loop.
    spare: Trajectory<1>,
    elapsed_s: f64,
    /// The state at the profile's start, or the state held when there is none.
    base: ClockState,
    /// Ruckig for one degree of freedom (the clock's `τ`), its errors returned; made once
    /// with the clock for the same reason.
    generator: Ruckig<1, ThrowErrorHandler>,
}

/// Where the clock is: `τ`, its rate and the rate's change.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ClockState {
    /// Program time, s.
    pub tau_s: f64,
    /// `dτ/dt`.
    pub rate: f64,
    /// `d²τ/dt²`, 1/s.
    pub rate_change_per_s: f64,
}

impl Clock {
    /// A clock at `τ = 0`, stopped.
    pub fn new(limits: ClockLimits) -> Self {
        Self {
            limits,
            profile: Trajectory::new(None),
            active: false,
            spare: Trajectory::new(None),
            elapsed_s: 0.0,
            base: ClockState::default(),
            generator: Ruckig::new(None, 0.001),
        }
    }

    /// The state now.
    pub fn state(&self) -> ClockState {
        self.state_at(self.elapsed_s)
    }

    fn state_at(&self, elapsed_s: f64) -> ClockState {
        if !self.active {
            return ClockState {
                tau_s: self.base.tau_s + self.base.rate * elapsed_s,
                rate: self.base.rate,
                rate_change_per_s: 0.0,
            };
        };
        let profile = &self.profile;
        let d = profile.get_duration();
        let t = elapsed_s.min(d);
        let mut p = DataArrayOrVec::<f64, 1>::new(None, 0.0);
        let mut v = DataArrayOrVec::<f64, 1>::new(None, 0.0);
        let mut a = DataArrayOrVec::<f64, 1>::new(None, 0.0);
        let mut section = None;
        profile.at_time(
            t,
            &mut Some(&mut p),
            &mut Some(&mut v),
            &mut Some(&mut a),
            &mut None,
            &mut section,
        );
        if elapsed_s > d {
            // Past the profile: on at its final rate.
            return ClockState {
                tau_s: p[0] + v[0] * (elapsed_s - d),
                rate: v[0],
                rate_change_per_s: 0.0,
            };
        }
        ClockState {
            tau_s: p[0],
            rate: v[0],
            rate_change_per_s: a[0],
        }
    }

    /// Advances by `dt_s` of wall time; the state then.
    pub fn advance(&mut self, dt_s: f64) -> ClockState {
        if dt_s.is_finite() && dt_s > 0.0 {
            self.elapsed_s += dt_s;
        }
        self.state()
    }

    /// True while the rate is changing or a stop is under way.
    pub fn is_changing(&self) -> bool {
        self.active && self.elapsed_s < self.profile.get_duration()
    }

    /// Changes the rate to `rate` (0 pauses), from the state now, as fast as the limits
    /// allow.
    pub fn set_rate(&mut self, rate: f64) {
        let now = self.state();
        let mut input = self.input(&now, rate.max(now.rate).max(1e-3));
        input.control_interface = ControlInterface::Velocity;
        input.target_velocity[0] = rate.max(0.0);
        self.start(now, &input);
    }

    /// Comes to rest at `tau_s` at the latest rate `most_rate`, from the state now. False
    /// (and nothing changed) when it cannot be done without running the program backward:
    /// too near to stop in time.
    pub fn stop_at(&mut self, tau_s: f64, most_rate: f64) -> bool {
        let now = self.state();
        if tau_s < now.tau_s {
            return false;
        }
        let mut input = self.input(&now, most_rate.max(now.rate).max(1e-3));
        input.target_position[0] = tau_s;
        input.target_velocity[0] = 0.0;
        let trajectory = &mut self.spare;
        if self.generator.calculate(&input, trajectory).is_err() || trajectory.get_duration() <= 0.0
        {
            return false;
        }
        // The profile must not run the clock backward.
        let d = trajectory.get_duration();
        let backward = (0..=64).any(|n| {
            let mut v = DataArrayOrVec::<f64, 1>::new(None, 0.0);
            let mut section = None;
            trajectory.at_time(
                d * n as f64 / 64.0,
                &mut None,
                &mut Some(&mut v),
                &mut None,
                &mut None,
                &mut section,
            );
            v[0] < -1e-9
        });
        if backward {
            return false;
        }
        self.base = now;
        self.elapsed_s = 0.0;
        std::mem::swap(&mut self.profile, &mut self.spare);
        self.active = true;
        true
    }

    /// Holds the clock at once where it is (a stop from outside: the controller brakes the
    /// arm).
    pub fn halt(&mut self) {
        let now = self.state();
        self.base = ClockState {
            tau_s: now.tau_s,
            rate: 0.0,
            rate_change_per_s: 0.0,
        };
        self.active = false;
        self.elapsed_s = 0.0;
    }

    fn input(&self, now: &ClockState, max_rate: f64) -> InputParameter<1> {
        let mut input = InputParameter::<1>::new(None);
        input.current_position[0] = now.tau_s;
        input.current_velocity[0] = now.rate;
        input.current_acceleration[0] = now.rate_change_per_s;
        input.max_velocity[0] = max_rate;
        input.max_acceleration[0] = self.limits.rate_per_s;
        input.max_jerk[0] = self.limits.rate_change_per_s2;
        input
    }

    fn start(&mut self, now: ClockState, input: &InputParameter<1>) {
        match self.generator.calculate(input, &mut self.spare) {
            Ok(_) => {
                self.base = now;
                self.elapsed_s = 0.0;
                std::mem::swap(&mut self.profile, &mut self.spare);
                self.active = true;
            }
            Err(_) => {
                // The generator refused (it should not for a change of rate): hold.
                self.halt();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    #[cfg(target_family = "wasm")]
    use wasm_bindgen_test::wasm_bindgen_test as test;

    use super::*;

    const LIMITS: ClockLimits = ClockLimits {
        rate_per_s: 1.25,
        rate_change_per_s2: 10.0,
    };

    #[test]
    fn the_rate_ramps_within_its_limits_and_holds() {
        let mut c = Clock::new(LIMITS);
        c.set_rate(1.0);
        let dt = 1e-3;
        let mut last = c.state();
        for _ in 0..3000 {
            let s = c.advance(dt);
            assert!(s.rate >= -1e-12 && s.rate <= 1.0 + 1e-9);
            assert!((s.rate - last.rate).abs() <= LIMITS.rate_per_s * dt * (1.0 + 1e-6));
            assert!(
                (s.rate_change_per_s - last.rate_change_per_s).abs()
                    <= LIMITS.rate_change_per_s2 * dt * (1.0 + 1e-6) + 1e-9
            );
            assert!(s.tau_s >= last.tau_s);
            last = s;
        }
        assert!((last.rate - 1.0).abs() < 1e-9);
        c.set_rate(0.0);
        for _ in 0..2000 {
            last = c.advance(dt);
        }
        assert!(last.rate.abs() < 1e-9, "paused");
        let held = last.tau_s;
        assert!((c.advance(0.5).tau_s - held).abs() < 1e-9);
    }

    #[test]
    fn a_stop_at_a_time_ends_there_at_rest_and_never_runs_backward() {
        let mut c = Clock::new(LIMITS);
        c.set_rate(0.5);
        for _ in 0..1000 {
            c.advance(1e-3);
        }
        let now = c.state().tau_s;
        assert!(c.stop_at(now + 1.0, 0.5));
        let mut last = c.state();
        for _ in 0..6000 {
            let s = c.advance(1e-3);
            assert!(s.tau_s >= last.tau_s - 1e-12);
            last = s;
        }
        assert!(
            (last.tau_s - (now + 1.0)).abs() < 1e-6,
            "{}",
            last.tau_s - now
        );
        assert!(last.rate.abs() < 1e-9);
        // Too near to stop from full speed.
        c.set_rate(0.5);
        for _ in 0..2000 {
            c.advance(1e-3);
        }
        let now = c.state().tau_s;
        assert!(!c.stop_at(now + 0.001, 0.5));
    }
}
