//! The robots the page offers: the arms shipped in `assets/robots/`, and a description the
//! person opens or drops onto the page (URDF, or dragteach's D-H JSON).

use dragteach_core::Robot;
use dragteach_core::robot::SHIPPED_ROBOTS;
use serde::Serialize;

/// The shipped file left out of the chooser: the paper's arm as URDF is the same arm as its
/// JSON, listed first.
const SAME_AS_PAPER_ARM: &str = "schunk_4dof.urdf";

/// One arm of the chooser.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[cfg_attr(target_family = "wasm", derive(tsify::Tsify))]
pub struct RobotChoice {
    /// The shipped file's name (what [`shipped`] takes).
    pub file: String,
    /// The robot's name, as its description gives it.
    pub name: String,
    /// How many joints it has.
    pub joints: usize,
}

/// What the chooser offers, and the robot shown.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[cfg_attr(target_family = "wasm", derive(tsify::Tsify))]
pub struct RobotChoices {
    /// The shipped arms, the paper's first.
    pub shipped: Vec<RobotChoice>,
    /// The name of the robot shown.
    pub shown: String,
}

/// A robot description the page cannot use; the arm shown stays as it was.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum RobotChoiceError {
    /// No shipped robot has this file name.
    #[error("no shipped robot is called {file:?} (shipped: {shipped})")]
    NotShipped {
        /// The name asked for.
        file: String,
        /// The shipped files' names, comma-separated.
        shipped: String,
    },
    /// The text is empty.
    #[error("the robot file is empty")]
    Empty,
    /// The description does not make a robot (the message names the element or field).
    #[error("this robot file cannot be used: {message}")]
    Invalid {
        /// What the reader said.
        message: String,
    },
}

/// The arms the chooser lists, the paper's arm first.
pub fn choices() -> Vec<RobotChoice> {
    SHIPPED_ROBOTS
        .iter()
        .filter(|(file, _)| *file != SAME_AS_PAPER_ARM)
        .filter_map(|(file, text)| {
            let robot = from_text(text).ok()?;
            Some(RobotChoice {
                file: (*file).to_owned(),
                name: robot.name().to_owned(),
                joints: robot.dof(),
            })
        })
        .collect()
}

/// The shipped robot of this file name.
pub fn shipped(file: &str) -> Result<Robot, RobotChoiceError> {
    let (_, text) = SHIPPED_ROBOTS
        .iter()
        .find(|(f, _)| *f == file)
        .ok_or_else(|| RobotChoiceError::NotShipped {
            file: file.to_owned(),
            shipped: SHIPPED_ROBOTS.map(|(f, _)| f).join(", "),
        })?;
    from_text(text)
}

/// The robot a description describes: URDF when its text opens with `<`, else D-H JSON.
/// A URDF's chain runs from its root to its tool link or only leaf.
pub fn from_text(text: &str) -> Result<Robot, RobotChoiceError> {
    let trimmed = text.trim_start_matches('\u{feff}').trim_start();
    if trimmed.is_empty() {
        return Err(RobotChoiceError::Empty);
    }
    let robot = if trimmed.starts_with('<') {
        Robot::from_urdf(trimmed, None, None)
    } else {
        Robot::from_json(trimmed)
    };
    robot.map_err(|e| RobotChoiceError::Invalid {
        message: e.to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    #[cfg(target_family = "wasm")]
    use wasm_bindgen_test::wasm_bindgen_test as test;

    #[test]
    fn the_chooser_lists_each_shipped_arm_once_with_its_joint_count() {
        let c = choices();
        let joints: Vec<(&str, usize)> = c.iter().map(|c| (c.file.as_str(), c.joints)).collect();
        assert_eq!(
            joints,
            [
                ("schunk_4dof.json", 4),
                ("schunk_6dof.urdf", 6),
                ("ur5e.urdf", 6),
                ("panda.urdf", 7)
            ]
        );
        for choice in &c {
            assert_eq!(shipped(&choice.file).expect("shipped").name(), choice.name);
        }
    }

    #[test]
    fn a_broken_urdf_is_refused_naming_what_is_wrong() {
        let (_, panda) = SHIPPED_ROBOTS[4];
        // A joint whose child link does not exist.
        let broken = panda.replacen(
            "<child link=\"panda_link1\"/>",
            "<child link=\"nowhere\"/>",
            1,
        );
        assert_ne!(broken, panda, "the edit took");
        let err = from_text(&broken).expect_err("refused").to_string();
        assert!(err.contains("nowhere"), "{err}");
        let err = from_text("<robot name=\"x\"><link").expect_err("refused");
        assert!(matches!(err, RobotChoiceError::Invalid { .. }), "{err}");
        assert_eq!(from_text(" \n"), Err(RobotChoiceError::Empty));
        assert!(matches!(
            shipped("kuka.urdf"),
            Err(RobotChoiceError::NotShipped { .. })
        ));
    }

    #[test]
    fn a_text_opening_with_a_tag_is_urdf_and_other_text_is_json() {
        let (_, urdf) = SHIPPED_ROBOTS[1];
        let from_urdf = from_text(&format!("\u{feff}\n  {urdf}")).expect("URDF");
        let from_json = from_text(dragteach_core::robot::PAPER_ARM_JSON).expect("JSON");
        assert_eq!(from_urdf.dof(), from_json.dof());
        let q = from_json.home();
        assert!((from_urdf.fk(&q) - from_json.fk(&q)).norm() < 1e-9);
    }
}
