//! Teach programs on the bridge: a client uploads one (`upload_program`), the bridge checks
//! it with `dragteach_teach`'s [`plan`] against its own robot, the parameters in force and its
//! safety configuration, and keeps it only when it passes (a refusal lists every issue and
//! the program held before stays). `program` commands run it: the run
//! ([`ProgramRun`], from the arm's latest command) is started here and played by the loop,
//! one joint setpoint a tick through the controller's envelope.

use std::sync::{Arc, Mutex, MutexGuard};

use dragteach_core::AdmittanceParams;
use dragteach_protocol::{ProgramAction, ProgramRunStatus, ProgramStatus, SPEED_OVERRIDE_RANGE};
use dragteach_teach::{CheckContext, PROGRAM_VERSION, Plan, ProgramReport, ProgramRun, plan};

use super::App;
use super::control_loop::{LoopCommand, ProgramCommand};
use super::recordings::send_until_taken;

/// Why a program or a command to it was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ProgramError {
    /// A form of program this bridge does not read.
    #[error("program version {found} is not supported (this bridge reads {supported})")]
    Version {
        /// The version sent.
        found: u32,
        /// The version read here.
        supported: u32,
    },
    /// The check refused it: every issue, by waypoint and segment.
    #[error(transparent)]
    Refused(#[from] ProgramReport),
    /// `run` with no program uploaded.
    #[error("no program uploaded to run")]
    NoProgram,
    /// No state from the loop yet: where the arm is is not known.
    #[error("the arm's position is not known yet")]
    NoState,
    /// The run could not start.
    #[error("the run could not start: {0}")]
    Start(#[from] dragteach_teach::RunError),
    /// The control loop's queue is full or the loop has stopped.
    #[error("the control loop did not take the command; try again")]
    Busy,
}

/// The uploaded program, its plan and the parameters it was planned within.
#[derive(Debug)]
struct Held {
    plan: Plan,
    params: AdmittanceParams,
}

/// The program held.
#[derive(Debug, Default)]
pub(crate) struct Programs {
    held: Mutex<Option<Held>>,
}

impl Programs {
    fn lock(&self) -> MutexGuard<'_, Option<Held>> {
        // A panic while holding the lock leaves plain data; go on with it.
        self.held.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Checks `program` against the bridge's robot, parameters and safety configuration and
    /// keeps it when it passes.
    pub fn upload(
        &self,
        app: &App,
        program: dragteach_protocol::Program,
    ) -> Result<(), ProgramError> {
        if program.version != PROGRAM_VERSION {
            return Err(ProgramError::Version {
                found: program.version,
                supported: PROGRAM_VERSION,
            });
        }
        let held = check(app, &program.into())?;
        *self.lock() = Some(held);
        Ok(())
    }

    /// Carries out a `program` command.
    pub fn command(
        &self,
        app: &Arc<App>,
        action: ProgramAction,
        speed_override: Option<f64>,
    ) -> Result<(), ProgramError> {
        let command = match action {
            ProgramAction::Run => return self.run(app, speed_override.unwrap_or(1.0)),
            ProgramAction::Pause => ProgramCommand::Pause,
            ProgramAction::Resume => ProgramCommand::Resume,
            ProgramAction::Step => ProgramCommand::Step,
            ProgramAction::Stop => {
                // Like the end of a replay, a stop must arrive.
                send_until_taken(app, LoopCommand::Program(ProgramCommand::Stop));
                return Ok(());
            }
            ProgramAction::SetOverride => {
                ProgramCommand::SetOverride(speed_override.unwrap_or(SPEED_OVERRIDE_RANGE.1))
            }
            _ => return Ok(()),
        };
        app.commands
            .try_send(LoopCommand::Program(command))
            .map_err(|_| ProgramError::Busy)
    }

    /// Starts a run of the program held from the arm's latest command (planned again first
    /// when the parameters changed since the upload: the run keeps to those in force).
    fn run(&self, app: &Arc<App>, speed_override: f64) -> Result<(), ProgramError> {
        let snap = (*app.state.borrow()).ok_or(ProgramError::NoState)?;
        let from = app
            .robot
            .joints_from_slice(&snap.q_command_rad[..snap.dof])
            .map_err(|_| ProgramError::NoState)?;
        let run = {
            let mut held = self.lock();
            let Some(h) = held.as_mut() else {
                return Err(ProgramError::NoProgram);
            };
            let params = app.params.borrow().clone();
            if params != h.params {
                *h = check(app, &h.plan.program)?;
            }
            ProgramRun::start(&h.plan, &app.robot, &from, speed_override)?
        };
        // A replay in progress ends first (its end goes ahead of the run in the queue).
        app.recordings.stop(app);
        app.commands
            .try_send(LoopCommand::RunProgram(Box::new(run)))
            .map_err(|_| ProgramError::Busy)
    }

    /// The program held and the loop's word on its run, for `state`.
    pub fn status(&self, run: Option<ProgramRunStatus>) -> Option<ProgramStatus> {
        let held = self.lock();
        let h = held.as_ref()?;
        Some(ProgramStatus {
            name: h.plan.program.name.clone(),
            waypoints: h.plan.program.waypoints.len(),
            duration_s: h.plan.path.duration_s(),
            run,
        })
    }
}

/// Plans `program` within the parameters in force (the loop's, as the validator holds them).
fn check(app: &App, program: &dragteach_teach::Program) -> Result<Held, ProgramError> {
    let validator = app.validator.lock().unwrap_or_else(|p| p.into_inner());
    let params = validator.params().clone();
    let cx = CheckContext {
        robot: validator.robot(),
        params: &params,
        safety: validator.safety(),
    };
    let plan = plan(program, &cx)?;
    Ok(Held { plan, params })
}
