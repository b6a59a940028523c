//! What the page's buttons do to the arm shown, as one interface ([`ArmCommands`]) with two
//! sides: the page's own arm ([`LocalSide`]) and a bridge's ([`RemoteSide`], through the
//! link, with the page keeping its copy of what the bridge records). The page picks the side
//! once ([`side`]); no command asks again which arm it drives.

use dragteach_core::{AdmittanceParams, SafetyConfig};
use dragteach_protocol::{ClientMessage, ProgramAction, TeachAction};

use crate::bridge_link::{BridgeError, BridgeLink};
use crate::session::{Session, SessionError};

/// Why a command was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum CommandError {
    /// The page's session refused it.
    #[error(transparent)]
    Session(#[from] SessionError),
    /// The link refused to send it.
    #[error(transparent)]
    Bridge(#[from] BridgeError),
    /// Home asked of a bridge's arm.
    #[error("the bridge's arm has no home command: drag it, or replay a recording")]
    NoHome,
    /// A running replay's speed changed on a bridge.
    #[error("the bridge's replay keeps the speed it started with: stop and replay again")]
    ReplayFixed,
    /// A safety configuration loaded while a bridge's is in force.
    #[error("the bridge's safety configuration is in force: it is set where the bridge starts")]
    BridgeSafety,
}

/// A command to a program's run in progress.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RunControl {
    /// Slow to rest on the path.
    Pause,
    /// Go on at the speed override.
    Resume,
    /// Run on to the next waypoint and pause there.
    Step,
    /// Change the speed override (0.1 to 1).
    Override(f64),
    /// End the run where it is.
    Stop,
}

/// The arm commands of the page's buttons.
pub trait ArmCommands {
    /// Emergency stop (latched until reset).
    fn estop(&mut self) -> Result<(), CommandError>;
    /// Clears the e-stop and faults.
    fn reset(&mut self) -> Result<(), CommandError>;
    /// Drives the arm home.
    fn home(&mut self) -> Result<(), CommandError>;
    /// Replaces the controller parameters (already checked against the safety
    /// configuration in force).
    fn set_params(&mut self, params: AdmittanceParams) -> Result<(), CommandError>;
    /// Replaces the safety configuration; returns the parameters it changed.
    fn set_safety(&mut self, safety: SafetyConfig) -> Result<Vec<&'static str>, CommandError>;
    /// Starts recording.
    fn record_start(&mut self) -> Result<(), CommandError>;
    /// Stops recording; returns the recording as JSON.
    fn record_stop(&mut self, name: String) -> Result<String, CommandError>;
    /// Replays the current recording at `speed`, looping or not.
    fn replay_start(&mut self, speed: f64, looping: bool) -> Result<(), CommandError>;
    /// Changes the speed or looping of the replay in progress.
    fn replay_adjust(&mut self, speed: f64, looping: bool) -> Result<(), CommandError>;
    /// Stops the replay.
    fn replay_stop(&mut self) -> Result<(), CommandError>;
    /// Checks the session's program and runs it at `speed_override` (0.1 to 1). The one
    /// place a run starts: a bridge's side uploads the program to the bridge, whose own
    /// check decides, and runs it there once taken.
    fn run_program(&mut self, speed_override: f64) -> Result<(), CommandError>;
    /// Pauses, resumes, steps, changes the override of or stops the run in progress.
    fn control_run(&mut self, control: RunControl) -> Result<(), CommandError>;
}

/// The page's own arm.
pub struct LocalSide<'a> {
    /// The session it commands.
    pub session: &'a mut Session,
}

/// A bridge's arm, through the link.
pub struct RemoteSide<'a> {
    /// The session showing the bridge's arm.
    pub session: &'a mut Session,
    /// The link to the bridge.
    pub link: &'a mut BridgeLink,
}

/// The side that commands the arm shown: the bridge's while the page follows it or the link
/// is up (a command to a link that went down is refused, not applied locally), else the
/// page's own.
pub fn side<'a>(
    session: &'a mut Session,
    link: Option<&'a mut BridgeLink>,
) -> Box<dyn ArmCommands + 'a> {
    match link {
        Some(link) if session.remote().is_some() || link.is_connected() => {
            Box::new(RemoteSide { session, link })
        }
        _ => Box::new(LocalSide { session }),
    }
}

impl ArmCommands for LocalSide<'_> {
    fn estop(&mut self) -> Result<(), CommandError> {
        self.session.estop();
        Ok(())
    }

    fn reset(&mut self) -> Result<(), CommandError> {
        self.session.reset();
        Ok(())
    }

    fn home(&mut self) -> Result<(), CommandError> {
        Ok(self.session.home()?)
    }

    fn set_params(&mut self, params: AdmittanceParams) -> Result<(), CommandError> {
        Ok(self.session.set_params(params)?)
    }

    fn set_safety(&mut self, safety: SafetyConfig) -> Result<Vec<&'static str>, CommandError> {
        Ok(self.session.set_safety(safety)?)
    }

    fn record_start(&mut self) -> Result<(), CommandError> {
        self.session.record_start();
        Ok(())
    }

    fn record_stop(&mut self, name: String) -> Result<String, CommandError> {
        Ok(self.session.record_stop(name)?.to_json())
    }

    fn replay_start(&mut self, speed: f64, looping: bool) -> Result<(), CommandError> {
        Ok(self.session.replay_start(speed, looping)?)
    }

    fn replay_adjust(&mut self, speed: f64, looping: bool) -> Result<(), CommandError> {
        Ok(self.session.replay_adjust(speed, looping)?)
    }

    fn replay_stop(&mut self) -> Result<(), CommandError> {
        self.session.stop_replay();
        Ok(())
    }

    fn run_program(&mut self, speed_override: f64) -> Result<(), CommandError> {
        Ok(self.session.run_program(speed_override)?)
    }

    fn control_run(&mut self, control: RunControl) -> Result<(), CommandError> {
        if control == RunControl::Stop {
            self.session.stop_program();
            return Ok(());
        }
        let run = self.session.program_run()?;
        match control {
            RunControl::Pause => run.pause(),
            RunControl::Resume => run.resume(),
            RunControl::Step => run.step(),
            RunControl::Override(v) => run.set_override(v).map_err(SessionError::from)?,
            RunControl::Stop => {}
        }
        Ok(())
    }
}

impl ArmCommands for RemoteSide<'_> {
    /// The page latches its own copy too, so nothing it shows moves on.
    fn estop(&mut self) -> Result<(), CommandError> {
        self.session.estop();
        Ok(self.link.command(&ClientMessage::Estop {})?)
    }

    fn reset(&mut self) -> Result<(), CommandError> {
        Ok(self.link.command(&ClientMessage::Reset {})?)
    }

    fn home(&mut self) -> Result<(), CommandError> {
        Err(CommandError::NoHome)
    }

    /// Sent while the link is up; the page's copy takes the set too.
    fn set_params(&mut self, params: AdmittanceParams) -> Result<(), CommandError> {
        if self.link.is_connected() {
            self.link.set_params((&params).into())?;
        }
        Ok(self.session.set_params(params)?)
    }

    fn set_safety(&mut self, _safety: SafetyConfig) -> Result<Vec<&'static str>, CommandError> {
        Err(CommandError::BridgeSafety)
    }

    /// The bridge records; the page keeps its own copy of the path for saving.
    fn record_start(&mut self) -> Result<(), CommandError> {
        self.link.teach(TeachAction::Record, None, false)?;
        self.session.record_start();
        Ok(())
    }

    fn record_stop(&mut self, name: String) -> Result<String, CommandError> {
        self.link.teach(TeachAction::Stop, None, false)?;
        Ok(self.session.record_stop(name)?.to_json())
    }

    /// The bridge replays its last recording.
    fn replay_start(&mut self, speed: f64, looping: bool) -> Result<(), CommandError> {
        Ok(self.link.teach(TeachAction::Replay, Some(speed), looping)?)
    }

    fn replay_adjust(&mut self, _speed: f64, _looping: bool) -> Result<(), CommandError> {
        Err(CommandError::ReplayFixed)
    }

    fn replay_stop(&mut self) -> Result<(), CommandError> {
        Ok(self.link.teach(TeachAction::Stop, None, false)?)
    }

    /// Uploads the program and runs it on the bridge once the bridge has taken it; a
    /// refusal's reasons come back by waypoint ([`Session::program_refused_by_bridge`]).
    /// The page checks it too, against the bridge's robot, parameters and safety
    /// configuration, for the plan its panel and timeline show; the bridge's check decides.
    fn run_program(&mut self, speed_override: f64) -> Result<(), CommandError> {
        let program = self.session.program().program().clone();
        self.link.upload_and_run(program.into(), speed_override)?;
        self.session.check_program();
        Ok(())
    }

    fn control_run(&mut self, control: RunControl) -> Result<(), CommandError> {
        let (action, speed_override) = match control {
            RunControl::Pause => (ProgramAction::Pause, None),
            RunControl::Resume => (ProgramAction::Resume, None),
            RunControl::Step => (ProgramAction::Step, None),
            RunControl::Override(v) => (ProgramAction::SetOverride, Some(v)),
            RunControl::Stop => (ProgramAction::Stop, None),
        };
        Ok(self.link.program(action, speed_override)?)
    }
}

#[cfg(test)]
mod tests {
    #[cfg(target_family = "wasm")]
    use wasm_bindgen_test::wasm_bindgen_test as test;

    use super::*;
    use crate::session::Checked;
    use dragteach_core::Robot;
    use dragteach_protocol::{
        ControlInfo, Hello, Limits, PROTOCOL_VERSION, ProgramPart, ServerMessage,
    };
    use dragteach_teach::{Part, RunPhase, StopReason};

    fn session() -> Session {
        Session::new(Robot::paper_arm(), AdmittanceParams::default()).expect("defaults")
    }

    fn connected_link() -> BridgeLink {
        let robot = Robot::paper_arm();
        let hello = Hello {
            protocol_version: PROTOCOL_VERSION,
            server: "dragteach test".into(),
            client_id: 1,
            robot: robot.description().into(),
            // A bridge that predates `robot_urdf`: the table describes the robot.
            robot_urdf: None,
            limits: Limits {
                min_rad: robot.to_vec(robot.min()),
                max_rad: robot.to_vec(robot.max()),
                max_velocity_rad_per_s: robot.to_vec(robot.max_velocity()),
                max_acceleration_rad_per_s2: robot.to_vec(robot.max_acceleration()),
            },
            params: dragteach_protocol::Params::default(),
            period_s: 0.001,
            state_rate_hz: 200.0,
            deadman_s: 0.25,
            sensor: "sim".into(),
            arm: "sim".into(),
            control: ControlInfo {
                you_control: true,
                can_control: true,
                controller: Some(1),
            },
            safety: None,
        };
        let mut link = BridgeLink::new("ws://127.0.0.1:8080/ws");
        let text = ServerMessage::Hello(Box::new(hello)).to_json();
        link.receive(&text, 0.0).expect("hello");
        link
    }

    #[test]
    fn without_a_link_the_page_commands_its_own_arm() {
        let mut s = session();
        side(&mut s, None).estop().expect("local");
        assert!(s.controller().is_estopped());
        assert_eq!(
            side(&mut s, None).home(),
            Err(CommandError::Session(SessionError::EStopped))
        );
        side(&mut s, None).reset().expect("local");
        assert!(!s.controller().is_estopped());
        side(&mut s, None).home().expect("home runs");
        assert!(s.is_homing());
    }

    #[test]
    fn with_a_bridge_the_commands_go_out_and_what_it_has_not_is_refused_saying_why() {
        let mut s = session();
        let mut link = connected_link();
        side(&mut s, Some(&mut link)).estop().expect("sent");
        assert!(s.controller().is_estopped(), "the page's copy latches too");
        side(&mut s, Some(&mut link)).reset().expect("sent");
        assert!(
            s.controller().is_estopped(),
            "the bridge resets, not the page's copy"
        );
        let sent: Vec<_> = link
            .take_outbox()
            .iter()
            .map(|m| ClientMessage::parse(m).expect("the bridge reads it"))
            .collect();
        assert_eq!(sent, [ClientMessage::Estop {}, ClientMessage::Reset {}]);
        let e = side(&mut s, Some(&mut link)).home().expect_err("no home");
        assert!(e.to_string().contains("no home command"), "{e}");
        assert_eq!(
            side(&mut s, Some(&mut link)).replay_adjust(1.0, false),
            Err(CommandError::ReplayFixed)
        );
        assert_eq!(
            side(&mut s, Some(&mut link)).set_safety(SafetyConfig::default()),
            Err(CommandError::BridgeSafety)
        );
        side(&mut s, Some(&mut link))
            .replay_start(0.5, true)
            .expect("sent");
        let sent = link.take_outbox();
        assert_eq!(
            ClientMessage::parse(&sent[0]),
            Ok(ClientMessage::Teach {
                action: TeachAction::Replay,
                speed: Some(0.5),
                repeat: true
            })
        );
        // A link that went down refuses; nothing is applied on the page instead.
        link.closed("gone");
        let mut s = session();
        s.follow_remote(serde_json::from_str(&remote_state_json()).expect("state"));
        assert_eq!(
            side(&mut s, Some(&mut link)).record_start(),
            Err(CommandError::Bridge(BridgeError::NotConnected))
        );
        assert!(!s.is_recording());
    }

    #[test]
    fn on_a_bridge_a_program_is_uploaded_run_there_and_its_refusal_shown_by_waypoint() {
        let mut s = session();
        let mut link = connected_link();
        s.follow_remote(serde_json::from_str(&remote_state_json()).expect("state"));
        s.add_waypoint().expect("taught");
        side(&mut s, Some(&mut link))
            .run_program(0.5)
            .expect("uploaded");
        let sent: Vec<_> = link
            .take_outbox()
            .iter()
            .map(|m| ClientMessage::parse(m).expect("the bridge reads it"))
            .collect();
        match &sent[..] {
            [
                ClientMessage::UploadProgram { program },
                ClientMessage::Ping { .. },
            ] => {
                assert_eq!(program.waypoints.len(), 1);
                assert_eq!(
                    program.waypoints[0].q_rad.as_deref(),
                    Some(&[0.0, 0.8, -0.5, -1.2][..]),
                    "the taught joints go with it"
                );
            }
            other => panic!("sent {other:?}"),
        }
        side(&mut s, Some(&mut link))
            .control_run(RunControl::Override(0.3))
            .expect("sent");
        side(&mut s, Some(&mut link))
            .control_run(RunControl::Stop)
            .expect("sent");
        let sent: Vec<_> = link
            .take_outbox()
            .iter()
            .map(|m| ClientMessage::parse(m).expect("the bridge reads it"))
            .collect();
        assert_eq!(
            sent,
            [
                ClientMessage::Program {
                    action: ProgramAction::SetOverride,
                    speed_override: Some(0.3)
                },
                ClientMessage::Program {
                    action: ProgramAction::Stop,
                    speed_override: None
                }
            ]
        );
        assert!(
            !link.run_pending(),
            "a stop drops the run waiting on its upload"
        );
        // The bridge's refusal: each reason under its waypoint, as the page's own check;
        // from its issues, or from its words alone (a bridge that sends no issues).
        let words = "the program was refused: waypoint 1: out of reach: the nearest the arm \
                     gets is 0.5000 m away; segment to waypoint 1: too fast near joint 2: the \
                     arm could not stop before it; lower the speed;";
        let wire = |waypoint, part, message: &str| dragteach_protocol::ProgramIssue {
            waypoint,
            part,
            kind: "reported".into(),
            message: message.into(),
        };
        let structured = [
            wire(0, ProgramPart::Point, "out of reach"),
            wire(0, ProgramPart::Segment, "too fast"),
            // A waypoint this program does not have: shown as the program's.
            wire(7, ProgramPart::Point, "elsewhere"),
        ];
        for issues in [&structured[..], &[]] {
            s.program_refused_by_bridge(words, issues);
            let Checked::Refused(issues) = s.program().checked() else {
                panic!("not refused");
            };
            let at: Vec<_> = issues.iter().map(|i| (i.waypoint, i.part)).collect();
            assert_eq!(at[..2], [(0, Part::Point), (0, Part::Segment)]);
            assert!(issues[0].message.starts_with("out of reach"), "{issues:?}");
            assert!(issues[1].message.starts_with("too fast"), "{issues:?}");
            assert!(at.len() == 2 || at[2] == (0, Part::Program), "{issues:?}");
        }
        // Words that are no report still show, as the program's.
        s.program_refused_by_bridge("something else", &[]);
        let Checked::Refused(issues) = s.program().checked() else {
            panic!("not refused");
        };
        assert_eq!(issues[0].message, "something else");
    }

    #[test]
    fn the_bridges_run_shows_as_the_programs_run() {
        let mut s = session();
        let mut state: dragteach_protocol::BridgeState =
            serde_json::from_str(&remote_state_json()).expect("state");
        state.program = Some(dragteach_protocol::ProgramStatus {
            name: "two points".into(),
            waypoints: 2,
            duration_s: 3.25,
            run: Some(dragteach_protocol::ProgramRunStatus {
                phase: dragteach_protocol::ProgramPhase::Paused,
                stopped: None,
                time_s: 1.5,
                duration_s: 3.25,
                waypoint: 1,
                speed_override: 0.5,
            }),
        });
        s.follow_remote(state.clone());
        let run = s.run_status().expect("the bridge's run");
        assert_eq!(
            (run.phase, run.time_s, run.waypoint, run.rate),
            (RunPhase::Paused, 1.5, 1, 0.0)
        );
        assert!(s.is_running_program(), "paused is still running");
        if let Some(r) = state.program.as_mut().and_then(|p| p.run.as_mut()) {
            r.phase = dragteach_protocol::ProgramPhase::Stopped;
            r.stopped = Some(dragteach_protocol::ProgramStop::Deadman);
        }
        s.follow_remote(state);
        let run = s.run_status().expect("the bridge's run");
        assert_eq!(
            (run.phase, run.stopped),
            (RunPhase::Stopped, Some(StopReason::Fault))
        );
        assert!(!s.is_running_program());
    }

    fn remote_state_json() -> String {
        r#"{"t_s":1.0,"tick":1,"q_rad":[0.0,0.8,-0.5,-1.2],"q_command_rad":[0.0,0.8,-0.5,-1.2],
            "position_m":[0.6,0,0.4],"reference_m":[0.6,0,0.4],"velocity_m_per_s":[0,0,0],
            "force_n":[0,0,0],"force_raw_n":[0,0,0],"virtual_force_n":[0,0,0],"w":1.0,
            "mode":"guiding","faults":{"stale_force":false,"non_finite_force":false,
            "bad_joint_measurement":false,"sensor":false,"watchdog":false,"arm":false},
            "sensor":{"rate_hz":40,"samples":1,"errors":0,"fault":null,"force_n":[0,0,0]},
            "loop_stats":{"cycles":1,"jitter_p50_us":0,"jitter_p99_us":0,"jitter_max_us":0,
            "jitter_max_total_us":0,"missed_cycles":0,"overruns_2ms":0,"tick_cost_p50_us":0,
            "tick_cost_p99_us":0,"tick_cost_max_us":0},
            "teach":{"state":"idle","samples":0,"duration_s":0},"controller":1}"#
            .to_string()
    }
}
