//! What the page's panel offers, from what Rust knows, so the page's scripts repeat none of
//! it: the sliders of the controller and of the mouse's spring (the parameter each sets, its
//! label, unit and step, and the span it offers inside the parameter's range under the
//! safety configuration in force), the IK methods by name, the replay's speeds, the joints'
//! names (how many joints the plots and readouts show).

use dragteach_core::{Robot, SafetyConfig};
use dragteach_protocol::{GuidingMode, IkMethod, REPLAY_SPEED_RANGE};
use serde::Serialize;

use crate::limits::param_ranges;

/// How a slider shows one parameter.
struct SliderSpec {
    name: &'static str,
    label: &'static str,
    unit: &'static str,
    step: f64,
    digits: u32,
    /// The slider's own span, inside the parameter's range (`None`: the range's end).
    span: (Option<f64>, Option<f64>),
}

/// The controller parameters the panel has sliders for, in the order shown. Where the
/// safety configuration has a ceiling or a floor, the slider stops there instead of at its
/// own span's end.
const CONTROLLER_SLIDERS: [SliderSpec; 10] = [
    SliderSpec {
        name: "admittance_m_per_n_s",
        label: "admittance Ka",
        unit: "m/(N·s)",
        step: 0.0005,
        digits: 4,
        span: (Some(0.0), None),
    },
    SliderSpec {
        name: "kp_per_s",
        label: "Kp",
        unit: "1/s",
        step: 0.5,
        digits: 1,
        span: (Some(0.0), Some(50.0)),
    },
    SliderSpec {
        name: "ki_per_s2",
        label: "Ki",
        unit: "1/s²",
        step: 0.5,
        digits: 1,
        span: (Some(0.0), Some(20.0)),
    },
    SliderSpec {
        name: "kd",
        label: "Kd",
        unit: "",
        step: 0.05,
        digits: 2,
        span: (Some(0.0), Some(3.0)),
    },
    SliderSpec {
        name: "speed_cap_m_per_s",
        label: "speed cap",
        unit: "m/s",
        step: 0.01,
        digits: 2,
        span: (Some(0.01), None),
    },
    SliderSpec {
        name: "deadband_n",
        label: "deadband",
        unit: "N",
        step: 0.5,
        digits: 1,
        span: (None, Some(10.0)),
    },
    SliderSpec {
        name: "filter_time_constant_s",
        label: "force filter τ",
        unit: "s",
        step: 0.005,
        digits: 3,
        span: (Some(0.0), Some(0.2)),
    },
    SliderSpec {
        name: "null_space_gain_per_s",
        label: "null-space gain",
        unit: "1/s",
        step: 0.5,
        digits: 1,
        span: (Some(0.0), Some(20.0)),
    },
    SliderSpec {
        name: "admittance_rad_per_n_m_s",
        label: "rotational admittance",
        unit: "rad/(N·m·s)",
        step: 0.01,
        digits: 2,
        span: (Some(0.0), None),
    },
    SliderSpec {
        name: "angular_speed_cap_rad_per_s",
        label: "angular speed cap",
        unit: "rad/s",
        step: 0.05,
        digits: 2,
        span: (Some(0.05), None),
    },
];

/// The mouse spring's sliders (fields of `SpringParams`).
const SPRING_SLIDERS: [SliderSpec; 2] = [
    SliderSpec {
        name: "stiffness_n_per_m",
        label: "mouse spring k",
        unit: "N/m",
        step: 10.0,
        digits: 0,
        span: (Some(20.0), Some(1000.0)),
    },
    SliderSpec {
        name: "max_force_n",
        label: "mouse force cap",
        unit: "N",
        step: 1.0,
        digits: 0,
        span: (Some(1.0), Some(100.0)),
    },
];

/// The step of the replay-speed slider.
const REPLAY_SPEED_STEP: f64 = 0.25;

/// One slider.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[cfg_attr(target_family = "wasm", derive(tsify::Tsify))]
pub struct Slider {
    /// The field it sets (of the controller's parameters, or of the spring's).
    pub name: &'static str,
    /// Its label.
    pub label: &'static str,
    /// The unit shown after the value.
    pub unit: &'static str,
    /// Its step.
    pub step: f64,
    /// Decimals shown.
    pub digits: u32,
    /// Its lowest value: the floor where the safety configuration has one.
    pub min: f64,
    /// Its highest value: the ceiling where the safety configuration has one.
    pub max: f64,
    /// The safety configuration's ceiling on the parameter, if any.
    pub ceiling: Option<f64>,
    /// The safety configuration's floor under the parameter, if any.
    pub floor: Option<f64>,
}

/// One entry of a choice.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[cfg_attr(target_family = "wasm", derive(tsify::Tsify))]
pub struct Choice {
    /// The value (as the parameters name it).
    pub name: &'static str,
    /// What the page shows.
    pub label: &'static str,
}

/// A range with a step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[cfg_attr(target_family = "wasm", derive(tsify::Tsify))]
pub struct Span {
    /// Lowest.
    pub min: f64,
    /// Highest.
    pub max: f64,
    /// Step.
    pub step: f64,
}

/// Everything the panel offers.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[cfg_attr(target_family = "wasm", derive(tsify::Tsify))]
pub struct Panel {
    /// The controller's sliders, in the order shown.
    pub sliders: Vec<Slider>,
    /// The mouse spring's sliders.
    pub spring: Vec<Slider>,
    /// The IK methods, in the order listed.
    pub ik_methods: Vec<Choice>,
    /// The guiding modes, in the order listed.
    pub guiding_modes: Vec<Choice>,
    /// True when the robot shown can be guided in full pose (six joints or more).
    pub full_pose: bool,
    /// The replay speeds (a factor of the recorded speed).
    pub replay_speed: Span,
    /// The joints' names, base first (one per joint of the robot shown).
    pub joints: Vec<String>,
}

/// How the page names an IK method.
fn method_label(method: IkMethod) -> &'static str {
    match method {
        IkMethod::Augmented => "augmented Jacobian (paper)",
        IkMethod::Projection => "gradient projection",
        IkMethod::Dls => "damped least squares",
        IkMethod::Sampling => "geometric, ε sampled (paper)",
    }
}

/// How the page names a guiding mode.
fn guiding_label(mode: GuidingMode) -> (&'static str, &'static str) {
    match mode {
        GuidingMode::Free => ("free", "free"),
        GuidingMode::Translation => ("translation", "translation only"),
        GuidingMode::Rotation => ("rotation", "rotation only"),
        GuidingMode::Plane => ("plane", "in a plane"),
    }
}

/// A slider within `[min, max]` (the parameter's range) and the safety bounds.
fn slider(
    spec: &SliderSpec,
    range: (f64, f64),
    ceiling: Option<f64>,
    floor: Option<f64>,
) -> Slider {
    let (lo, hi) = range;
    Slider {
        name: spec.name,
        label: spec.label,
        unit: spec.unit,
        step: spec.step,
        digits: spec.digits,
        min: floor.unwrap_or_else(|| spec.span.0.map_or(lo, |m| m.max(lo))),
        max: ceiling.unwrap_or_else(|| spec.span.1.map_or(hi, |m| m.min(hi))),
        ceiling,
        floor,
    }
}

/// Whether `robot` can use `method`: the paper's geometric IK needs its structure (a base
/// yaw, then a planar three-link chain), which the controller checks too.
/// `method` is the IK method's name (`sampling`, ...).
pub fn method_fits(robot: &Robot, method: &str) -> bool {
    method != IkMethod::Sampling.name() || robot.planar_structure().is_some()
}

/// The panel for `robot` under `safety`.
pub fn panel(robot: &Robot, safety: &SafetyConfig) -> Panel {
    let ranges = param_ranges(safety);
    let sliders = CONTROLLER_SLIDERS
        .iter()
        .filter_map(|spec| {
            let r = ranges.iter().find(|r| r.name == spec.name)?;
            Some(slider(spec, (r.min, r.max), r.ceiling, r.floor))
        })
        .collect();
    let spring = SPRING_SLIDERS
        .iter()
        .filter_map(|spec| {
            let range = crate::drag::SpringParams::range_of(spec.name)?;
            Some(slider(spec, range, None, None))
        })
        .collect();
    let (min, max) = REPLAY_SPEED_RANGE;
    Panel {
        sliders,
        spring,
        ik_methods: IkMethod::ALL
            .iter()
            .filter(|m| method_fits(robot, m.name()))
            .map(|&m| Choice {
                name: m.name(),
                label: method_label(m),
            })
            .collect(),
        guiding_modes: GuidingMode::ALL
            .iter()
            .map(|&m| {
                let (name, label) = guiding_label(m);
                Choice { name, label }
            })
            .collect(),
        full_pose: robot.dof() >= 6,
        replay_speed: Span {
            min,
            max,
            step: REPLAY_SPEED_STEP,
        },
        joints: robot
            .description()
            .joints
            .iter()
            .enumerate()
            .map(|(i, j)| {
                if j.name.is_empty() {
                    format!("q{}", i + 1)
                } else {
                    j.name.clone()
                }
            })
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    #[cfg(target_family = "wasm")]
    use wasm_bindgen_test::wasm_bindgen_test as test;

    use super::*;
    use dragteach_core::AdmittanceParams;

    #[test]
    fn every_slider_sets_a_parameter_and_stops_at_the_safety_bounds() {
        let robot = Robot::paper_arm();
        let p = panel(&robot, &SafetyConfig::default());
        assert_eq!(
            p.sliders.len(),
            CONTROLLER_SLIDERS.len(),
            "each names a parameter"
        );
        let params = serde_json::to_value(dragteach_protocol::Params::default()).expect("json");
        for s in &p.sliders {
            assert!(params.get(s.name).is_some(), "{} is a parameter", s.name);
            assert!(s.min <= s.max, "{s:?}");
        }
        let speed = p
            .sliders
            .iter()
            .find(|s| s.name == "speed_cap_m_per_s")
            .expect("speed");
        assert_eq!(
            (speed.min, speed.max, speed.ceiling),
            (0.01, 0.25, Some(0.25))
        );
        let deadband = p
            .sliders
            .iter()
            .find(|s| s.name == "deadband_n")
            .expect("deadband");
        assert_eq!(deadband.min, AdmittanceParams::default().deadband_n);
        let kp = p.sliders.iter().find(|s| s.name == "kp_per_s").expect("kp");
        assert_eq!((kp.min, kp.max, kp.ceiling), (0.0, 50.0, None));
        let tight =
            SafetyConfig::from_json(r#"{"ceilings": {"speed_cap_m_per_s": 0.1}}"#).expect("valid");
        let p = panel(&robot, &tight);
        let speed = p
            .sliders
            .iter()
            .find(|s| s.name == "speed_cap_m_per_s")
            .expect("speed");
        assert_eq!(speed.max, 0.1);
        let spring = serde_json::to_value(crate::drag::SpringParams::default()).expect("json");
        assert_eq!(p.spring.len(), SPRING_SLIDERS.len());
        for s in &p.spring {
            assert!(spring.get(s.name).is_some(), "{} is a spring field", s.name);
        }
    }

    #[test]
    fn the_methods_speeds_and_joints_come_from_the_types_that_define_them() {
        let robot = Robot::paper_arm();
        let p = panel(&robot, &SafetyConfig::default());
        let names: Vec<_> = p.ik_methods.iter().map(|m| m.name).collect();
        assert_eq!(names, ["augmented", "projection", "dls", "sampling"]);
        for m in &p.ik_methods {
            let json = format!(r#"{{"ik_method":"{}"}}"#, m.name);
            let parsed: dragteach_protocol::Params = serde_json::from_str(&json).expect("a method");
            assert_eq!(parsed.ik_method.name(), m.name);
        }
        assert_eq!(
            (p.replay_speed.min, p.replay_speed.max),
            dragteach_teach::SPEED_RANGE
        );
        assert_eq!(p.joints, ["q1", "q2", "q3", "q4"]);
        for m in &p.guiding_modes {
            let json = format!(r#"{{"guiding":"{}"}}"#, m.name);
            let parsed: dragteach_protocol::Params = serde_json::from_str(&json).expect("a mode");
            assert_eq!(guiding_label(parsed.guiding).0, m.name);
        }
        assert_eq!(p.guiding_modes.len(), GuidingMode::ALL.len());
        assert!(!p.full_pose, "four joints hold no full pose");
        assert_eq!(p.joints.len(), robot.dof());
    }

    #[test]
    fn a_robot_without_the_papers_structure_is_not_offered_its_geometric_ik() {
        let (_, panda) = dragteach_core::robot::SHIPPED_ROBOTS[4];
        let robot = Robot::from_urdf(panda, None, None).expect("shipped");
        let p = panel(&robot, &SafetyConfig::default());
        let names: Vec<_> = p.ik_methods.iter().map(|m| m.name).collect();
        assert_eq!(names, ["augmented", "projection", "dls"]);
        assert_eq!(p.joints.len(), 7);
        assert_eq!(p.joints[6], "panda_joint7");
        assert!(p.full_pose);
    }

    #[test]
    fn the_page_replays_at_the_protocols_speeds() {
        assert_eq!(dragteach_teach::SPEED_RANGE, REPLAY_SPEED_RANGE);
    }
}
