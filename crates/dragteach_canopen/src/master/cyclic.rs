//! The cyclic exchange: what the drives are asked to be, the CiA 402 state machine walked one
//! step a cycle, one RPDO a node and a SYNC each control period, each node's TPDO taken in;
//! the shut-down.

use std::time::Duration;

use super::{Master, Node, Phase, Want};
use crate::cia301::{self, NmtCommand, cob};
use crate::cia402::{self, Command, DriveState, PDO1_LEN, StatusPdo};
use crate::{CanFrame, CanTransport, Error};

impl<T: CanTransport> Master<T> {
    /// Quick stop: every node decelerates and holds; [`Master::enable`] resumes.
    pub fn quick_stop(&mut self) {
        self.want = Want::QuickStop;
        if self.phase == Phase::Running {
            self.send_all(Some(Command::QuickStop), None);
        }
    }

    /// Asks for "operation enabled"; clears a latched fault (a drive in fault gets a fault
    /// reset). The drives get there over the next cycles, holding their actual positions.
    pub fn enable(&mut self) -> Result<(), Error> {
        if self.phase != Phase::Running {
            return Err(Error::NotRunning {
                phase: self.phase.name(),
            });
        }
        self.fault = None;
        for n in &mut self.nodes {
            n.missed = 0;
            if let Some(a) = n.actual {
                n.target = a;
            }
        }
        self.want = Want::Enabled;
        Ok(())
    }

    /// Asks for the power stages off (disable voltage) at the next cycle.
    pub fn disable(&mut self) {
        self.want = Want::Disabled;
    }

    fn controlword_for(&self, n: &Node) -> u16 {
        if self.fault.is_some() || self.want == Want::QuickStop {
            return Command::QuickStop.controlword();
        }
        if self.want == Want::Disabled || n.actual.is_none() {
            return Command::DisableVoltage.controlword();
        }
        match n.state.next_towards_enabled() {
            // Enabled: keep it so; in ip mode with bit 4, which starts the interpolation.
            None => self.config.mode.enabled_controlword(),
            // Fault reset acts on a rising edge of bit 7: drop it for a cycle first.
            Some(Command::FaultReset) if n.last_controlword & 0x0080 != 0 => {
                Command::DisableVoltage.controlword()
            }
            Some(c) => c.controlword(),
        }
    }

    /// One RPDO to every node whose position is known with `command` (or what the state
    /// machine needs) and the actual position as target (or, when the drive follows, the
    /// rate-limited target), then SYNC. A quick stop or disable goes to every node.
    pub(super) fn send_all(&mut self, command: Option<Command>, targets: Option<&[i32]>) {
        let enabled_ok = self.fault.is_none() && self.want == Want::Enabled;
        let step = self.config.max_step_counts;
        let mode = self.config.mode;
        let mut driven = 0;
        for i in 0..self.nodes.len() {
            let cw = match command {
                Some(c) => c.controlword(),
                None => self.controlword_for(&self.nodes[i]),
            };
            let n = &mut self.nodes[i];
            let wanted = match n.locked_at {
                Some(at) => Some(at),
                None => {
                    driven += 1;
                    targets.and_then(|t| t.get(driven - 1).copied())
                }
            };
            let Some(actual) = n.actual else {
                // Its position is not known: no target of ours may reach it. Only a stop
                // goes out (the drive uses no set-point for it).
                if matches!(command, Some(Command::QuickStop | Command::DisableVoltage)) {
                    let frame = cia301::frame(
                        cob::RPDO[0] + u16::from(n.id),
                        &cia402::setpoint_pdo(cw, n.target),
                    );
                    n.last_controlword = cw;
                    self.send(&frame);
                }
                continue;
            };
            n.target = if enabled_ok && mode.following(n.statusword) {
                match wanted {
                    Some(w) => {
                        let d = i64::from(w) - i64::from(n.target);
                        let d = d.clamp(-i64::from(step), i64::from(step));
                        (i64::from(n.target) + d) as i32
                    }
                    None => n.target,
                }
            } else {
                actual
            };
            n.last_controlword = cw;
            let frame = cia301::frame(
                cob::RPDO[0] + u16::from(n.id),
                &cia402::setpoint_pdo(cw, n.target),
            );
            self.send(&frame);
        }
        self.send(&cia301::sync());
        self.syncs += 1;
    }

    /// One control cycle: checks that every node answered the last SYNC, then sends each
    /// node its RPDO (controlword and target) and a SYNC. `targets` are the driven nodes'
    /// positions in counts, in [`MasterConfig::nodes`](crate::MasterConfig::nodes) order; `None` holds. Targets move
    /// the drives only while they follow, and by at most `max_step_counts` a cycle. A cycle
    /// less than half a period after the last SYNC sends nothing.
    pub fn cycle(&mut self, now: Duration, targets: Option<&[i32]>) -> Result<(), Error> {
        if self.phase != Phase::Running {
            return Err(Error::NotRunning {
                phase: self.phase.name(),
            });
        }
        if let Some(t) = targets
            && t.len() != self.config.nodes.len()
        {
            return Err(Error::TargetCount {
                got: t.len(),
                expected: self.config.nodes.len(),
            });
        }
        if let Some(last) = self.last_sync
            && now < last + self.config.period / 2
        {
            // A late tick followed by an early one: skip this SYNC rather than send two
            // close together, which a drive would take as jitter.
            self.skipped_syncs += 1;
            return self.fault.map_or(Ok(()), Err);
        }
        if self.last_sync.is_some() {
            for i in 0..self.nodes.len() {
                let n = &mut self.nodes[i];
                if n.tpdo_seen {
                    n.missed = 0;
                } else {
                    n.missed += 1;
                    if n.missed == self.config.max_missed_tpdo {
                        let e = Error::MissedTpdo {
                            node: n.id,
                            cycles: n.missed,
                        };
                        self.latch(e);
                    }
                }
                self.nodes[i].tpdo_seen = false;
            }
        }
        self.send_all(None, targets);
        self.last_sync = Some(now);
        match self.fault {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }

    /// Disables every drive (disable voltage, applied at the SYNC sent with it), then NMT
    /// pre-operational: PDOs stop. Call on exit; the master can be started again.
    pub fn shutdown(&mut self) {
        if self.phase == Phase::Running {
            self.want = Want::Disabled;
            self.send_all(Some(Command::DisableVoltage), None);
        }
        if self.phase != Phase::Idle {
            for i in 0..self.nodes.len() {
                let id = self.nodes[i].id;
                self.send(&cia301::nmt(NmtCommand::EnterPreOperational, id));
            }
        }
        self.phase = Phase::Stopped;
    }

    /// Takes in a node's TPDO1 (statusword and actual position), then checks what it says
    /// of the drive ([`Master::check_drive`]).
    pub(super) fn handle_tpdo(&mut self, node: u8, f: &CanFrame) {
        let Some(i) = self.index_of(node) else {
            return;
        };
        let Some(pdo) = StatusPdo::decode(f.data()) else {
            self.report(Error::BadPdo {
                node,
                len: f.len(),
                expected: PDO1_LEN,
            });
            return;
        };
        let n = &mut self.nodes[i];
        let state_before = n.state;
        let warned = n.statusword & cia402::SW_WARNING != 0;
        n.statusword = pdo.statusword;
        n.state = DriveState::from_statusword(pdo.statusword);
        n.actual = Some(pdo.position_counts);
        n.tpdo_seen = true;
        self.check_drive(i, state_before, warned);
    }
}
