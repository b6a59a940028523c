//! Sliding a waypoint's elbow in the 3-D view: the joints change along the self-motion of
//! its configuration, the tool stays. The elbow is the joint whose origin moves the most
//! along that self-motion (the paper's arm: its elbow; a 7-joint arm: the one its null space
//! swings), and a drag picks the configuration whose elbow is drawn nearest the pointer.

use dragteach_core::{JointVector, Robot};
use glam::{DVec3, Vec2, Vec3};

use crate::self_motion::self_motion;

/// The choices of one waypoint's elbow.
#[derive(Debug, Clone)]
pub struct ElbowChoices {
    /// The waypoint.
    pub index: usize,
    /// The program's revision they were worked out at.
    pub revision: u32,
    /// The configurations along the self-motion, each with where it puts the elbow.
    choices: Vec<(JointVector, DVec3)>,
    /// The waypoint's own configuration among them.
    current: usize,
}

impl ElbowChoices {
    /// The choices of waypoint `index` at joints `q`; none where its self-motion has no
    /// extent (no redundancy, or at a limit both ways).
    pub fn of(robot: &Robot, q: &JointVector, index: usize, revision: u32) -> Option<Self> {
        let curve = self_motion(robot, q);
        if curve.points.len() < 2 {
            return None;
        }
        let configurations: Vec<JointVector> = curve
            .points
            .iter()
            .filter_map(|p| robot.joints_from_slice(&p.q_rad).ok())
            .collect();
        let chains: Vec<_> = configurations.iter().map(|q| robot.chain(q)).collect();
        // The joint (not the base's, whose origin never moves) whose origin sweeps the most.
        let spread = |i: usize| {
            let first = chains[0].origins[i];
            chains
                .iter()
                .map(|c| (c.origins[i] - first).norm())
                .fold(0.0, f64::max)
        };
        let joint = (1..robot.dof()).max_by(|a, b| spread(*a).total_cmp(&spread(*b)))?;
        if spread(joint) < 1e-3 {
            return None;
        }
        let choices = configurations
            .into_iter()
            .zip(&chains)
            .map(|(q, c)| {
                let o = c.origins[joint];
                (q, DVec3::new(o.x, o.y, o.z))
            })
            .collect();
        Some(Self {
            index,
            revision,
            choices,
            current: curve.current,
        })
    }

    /// Where the waypoint's own configuration puts the elbow, metres.
    pub fn elbow_m(&self) -> DVec3 {
        self.choices[self.current].1
    }

    /// The configuration whose elbow `to_px` draws nearest `at_px` (none drawn: none).
    pub fn nearest(
        &self,
        to_px: impl Fn(Vec3) -> Option<Vec2>,
        at_px: Vec2,
    ) -> Option<JointVector> {
        self.choices
            .iter()
            .filter_map(|(q, e)| Some((q, to_px(e.as_vec3())?.distance(at_px))))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(q, _)| *q)
    }
}
