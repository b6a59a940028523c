//! Supervision: the master's own heartbeat (the drives' watchdog on it), the drives'
//! heartbeats, EMCY, what each TPDO says of its drive, the SYNC window, and the fault latch
//! that sends quick stop to every node.

use std::time::Duration;

use super::{Master, Phase, Want};
use crate::cia301::{self, EmcyClass, Emergency, NmtState};
use crate::cia402::{self, Command, DriveState};
use crate::{CanFrame, CanTransport, Error};

impl<T: CanTransport> Master<T> {
    /// Sends the master's heartbeat when due (from the reset on, while configuring or running).
    pub(super) fn produce_heartbeat(&mut self, now: Duration) {
        if self.config.master_heartbeat_ms == 0
            || !matches!(self.phase, Phase::Configuring | Phase::Running)
            || now < self.next_heartbeat
        {
            return;
        }
        let period = Duration::from_millis(self.config.master_heartbeat_ms.into());
        // The next one a period on; a late call does not send a burst.
        self.next_heartbeat = (self.next_heartbeat + period).max(now + period / 2);
        self.send(&cia301::heartbeat(
            self.config.master_node,
            NmtState::Operational,
        ));
    }

    /// While running: a monitored heartbeat silent beyond the timeout, or a SYNC gap beyond
    /// the window while enabled, latches a fault.
    pub(super) fn check_running_timeouts(&mut self, now: Duration) {
        let timeout = self.config.heartbeat_timeout;
        for i in 0..self.nodes.len() {
            let n = &self.nodes[i];
            if !n.heartbeat_monitored {
                continue;
            }
            let since = n.last_heartbeat.unwrap_or(self.running_since);
            let silent = now.saturating_sub(since);
            if silent > timeout {
                let e = Error::HeartbeatLost {
                    node: n.id,
                    silent_ms: silent.as_millis() as u32,
                };
                // Once a heartbeat is lost, it is reported once until it returns.
                self.nodes[i].last_heartbeat = Some(now);
                self.latch(e);
            }
        }
        if let Some(last) = self.last_sync {
            let gap = now.saturating_sub(last);
            if gap > self.config.sync_window && self.want == Want::Enabled {
                self.latch(Error::MissedSync {
                    gap_ms: gap.as_millis() as u32,
                    window_ms: self.config.sync_window.as_millis() as u32,
                });
            }
        }
    }

    /// An EMCY: a fault latches, a warning is reported, an error reset is taken in silence; one
    /// that is not 8 bytes long latches.
    pub(super) fn handle_emcy(&mut self, node: u8, f: &CanFrame) {
        if self.index_of(node).is_none() {
            return;
        }
        let decoded = (f.len() == 8)
            .then(|| Emergency::decode(f.data()))
            .flatten();
        let Some(e) = decoded else {
            self.latch(Error::EmergencyMalformed { node, len: f.len() });
            return;
        };
        match cia301::classify_emcy(e.code, e.register) {
            EmcyClass::Reset => {}
            EmcyClass::Warning => self.report(Error::EmergencyWarning {
                node,
                code: e.code,
                register: e.register,
            }),
            EmcyClass::Fault => self.latch(Error::Emergency {
                node,
                code: e.code,
                register: e.register,
            }),
        }
    }

    /// A heartbeat: the boot-up that starts (or restarts) a node's configuration; while
    /// running, a reboot or a state other than operational latches.
    pub(super) fn handle_heartbeat(&mut self, node: u8, f: &CanFrame, now: Duration) {
        let Some(i) = self.index_of(node) else {
            return;
        };
        let state = f.data().first().and_then(|b| NmtState::from_byte(*b));
        let before = self.nodes[i].nmt;
        self.nodes[i].last_heartbeat = Some(now);
        self.nodes[i].nmt = state;
        match (self.phase, state) {
            // A second boot-up while the first request is out (a stale one from before
            // the reset, then the reset's): the request stands, its retry covers a loss.
            (Phase::Configuring, Some(NmtState::BootUp))
                if self.nodes[i].booted && self.nodes[i].step == 0 => {}
            (Phase::Configuring, Some(NmtState::BootUp)) => {
                let n = &mut self.nodes[i];
                // A boot-up after the reset (or a reboot during the start-up, which resets
                // its communication objects): configure it from the beginning.
                n.booted = true;
                n.configured = false;
                n.step = 0;
                n.pending = None;
                self.advance_setup(now);
            }
            (Phase::Running, Some(NmtState::BootUp)) => self.latch(Error::NodeRebooted { node }),
            // Left operational; or not operational well after the start (a heartbeat sent
            // before the start may arrive just after it: within the SYNC window it counts
            // only once the node has said operational).
            (Phase::Running, Some(s @ (NmtState::PreOperational | NmtState::Stopped)))
                if before == Some(NmtState::Operational)
                    || now > self.running_since + self.config.sync_window =>
            {
                self.latch(Error::NotOperational { node, state: s });
            }
            _ => {}
        }
    }

    /// Latches a fault (the first one stays) and sends quick stop to every node now.
    pub(super) fn latch(&mut self, e: Error) {
        self.report(e);
        if self.fault.is_some() {
            return;
        }
        self.fault = Some(e);
        if self.phase == Phase::Running {
            self.send_all(Some(Command::QuickStop), None);
        }
    }

    /// What a node's TPDO said, against what it said before (`state_before`, and whether its
    /// statusword warned): a new warning is reported, a new drive fault latches, and so does a
    /// following error beyond the limit while enabled.
    pub(super) fn check_drive(&mut self, i: usize, state_before: DriveState, warned: bool) {
        let n = &self.nodes[i];
        let (node, sw, state) = (n.id, n.statusword, n.state);
        // The TPDO just taken in set the position.
        let error = i64::from(n.target) - i64::from(n.actual.unwrap_or(n.target));
        if sw & cia402::SW_WARNING != 0 && !warned {
            self.report(Error::DriveWarning {
                node,
                statusword: sw,
            });
        }
        if state.is_fault() && !state_before.is_fault() {
            self.latch(Error::DriveFault {
                node,
                statusword: sw,
                state,
            });
        }
        if self.want == Want::Enabled
            && self.fault.is_none()
            && state == DriveState::OperationEnabled
            && error.abs() > self.config.following_error_limit_counts
        {
            self.latch(Error::FollowingError {
                node,
                error_counts: error,
                limit_counts: self.config.following_error_limit_counts,
            });
        }
    }
}
