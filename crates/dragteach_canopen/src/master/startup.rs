//! Start-up: NMT reset, the wait for each node's boot-up, then each node's SDO transfers
//! (`sdo_table`) one after the other, with time-outs and retries, and the checks of what
//! they read; NMT start once every node is configured.

use std::time::Duration;

use super::sdo_table::{IDENTIFY_STEPS, Op, Slot, steps_for};
use super::{Identity, Master, Phase, Want};
use crate::cia301::{self, NmtCommand, Sdo};
use crate::cia402::object;
use crate::{CanFrame, CanTransport, Error};

/// An SDO request out, waiting for its answer.
#[derive(Debug, Clone, Copy)]
pub(super) struct PendingSdo {
    index: u16,
    subindex: u8,
    deadline: Duration,
    attempt: u32,
}

impl<T: CanTransport> Master<T> {
    /// Starts the start-up sequence: NMT reset communication to every node; the rest follows
    /// in [`Master::poll`].
    pub fn start(&mut self, now: Duration) {
        self.begin(now, false);
    }

    /// Like [`Master::start`], but only reads each node's identity and supported modes
    /// (0x1000, 0x1018, 0x6502) and ends in [`Phase::Probed`]: nothing is written, nothing
    /// enabled. [`Master::identity`] then has what each node reported.
    pub fn probe(&mut self, now: Duration) {
        self.begin(now, true);
    }

    /// Resets every node's start-up and sends NMT reset communication to each.
    fn begin(&mut self, now: Duration, probe: bool) {
        self.phase = Phase::Configuring;
        self.probing = probe;
        self.fault = None;
        self.want = Want::Disabled;
        self.started_at = now;
        self.next_heartbeat = now;
        for i in 0..self.nodes.len() {
            let steps = steps_for(&self.config, self.nodes[i].id, probe);
            let n = &mut self.nodes[i];
            n.steps = steps;
            n.step = 0;
            n.pending = None;
            n.booted = false;
            n.configured = false;
            n.identity = Identity::default();
            n.mode_display = None;
            n.heartbeat_monitored = false;
            n.actual = None;
            n.nmt = None;
            let id = n.id;
            self.send(&cia301::nmt(NmtCommand::ResetCommunication, id));
        }
        self.produce_heartbeat(now);
    }

    /// Ends the start-up with an error.
    fn fail(&mut self, e: Error) {
        self.report(e);
        self.phase = Phase::Failed;
        self.fault = Some(e);
    }

    /// Sends node `i`'s current SDO request (try `attempt`), with its deadline.
    fn send_step(&mut self, i: usize, now: Duration, attempt: u32) {
        let id = self.nodes[i].id;
        let Some(step) = self.nodes[i].steps.get(self.nodes[i].step).copied() else {
            return;
        };
        self.send(&step.request(id));
        self.nodes[i].pending = Some(PendingSdo {
            index: step.index,
            subindex: step.subindex,
            deadline: now + self.config.sdo_timeout,
            attempt,
        });
    }

    /// Sends the next request of each booted node that is not waiting for an answer; once
    /// every node is configured, NMT start (or, probing, the end).
    pub(super) fn advance_setup(&mut self, now: Duration) {
        if self.phase != Phase::Configuring {
            return;
        }
        for i in 0..self.nodes.len() {
            let n = &self.nodes[i];
            if !n.booted || n.pending.is_some() || n.configured {
                continue;
            }
            if n.step < n.steps.len() {
                self.send_step(i, now, 1);
            } else {
                self.nodes[i].configured = true;
            }
        }
        if !self.nodes.iter().all(|n| n.configured) {
            return;
        }
        if self.probing {
            self.phase = Phase::Probed;
            return;
        }
        for i in 0..self.nodes.len() {
            let id = self.nodes[i].id;
            self.send(&cia301::nmt(NmtCommand::Start, id));
            // A heartbeat sent before the start may still be on its way: the state counts
            // from the first that reports operational.
            self.nodes[i].nmt = None;
        }
        self.phase = Phase::Running;
        self.running_since = now;
        self.last_sync = None;
    }

    /// An SDO step of node `i` ended: with `error` (an abort or timeout), or with the value
    /// uploaded (0 for a download).
    fn setup_step_done(&mut self, i: usize, result: Result<u32, Error>, now: Duration) {
        let k = self.nodes[i].step;
        let Some(step) = self.nodes[i].steps.get(k).copied() else {
            return;
        };
        self.nodes[i].pending = None;
        match result {
            Err(e) => {
                self.report(e);
                if !step.optional {
                    self.fail(e);
                    return;
                }
            }
            Ok(value) => {
                let n = &mut self.nodes[i];
                match step.op {
                    Op::Read(Slot::DeviceType) => n.identity.device_type = Some(value),
                    Op::Read(Slot::Vendor) => n.identity.vendor = Some(value),
                    Op::Read(Slot::Product) => n.identity.product = Some(value),
                    Op::Read(Slot::Revision) => n.identity.revision = Some(value),
                    Op::Read(Slot::Serial) => n.identity.serial = Some(value),
                    Op::Read(Slot::SupportedModes) => n.identity.supported_modes = Some(value),
                    Op::Read(Slot::ModeDisplay) => {
                        let display = value as u8 as i8;
                        n.mode_display = Some(display);
                        if display != self.config.mode.value() {
                            let node = n.id;
                            self.fail(Error::ModeRefused {
                                node,
                                mode: self.config.mode.value(),
                                display,
                            });
                            return;
                        }
                    }
                    Op::Write { .. } => {
                        if step.index == object::HEARTBEAT_PRODUCER {
                            n.heartbeat_monitored = self.config.heartbeat_ms > 0;
                        }
                    }
                }
            }
        }
        if k + 1 == IDENTIFY_STEPS
            && !self.probing
            && let Err(e) = self.nodes[i].identity.check(self.nodes[i].id, &self.config)
        {
            self.fail(e);
            return;
        }
        self.nodes[i].step += 1;
        self.advance_setup(now);
    }

    /// A node not booted in time fails the start-up; an SDO request not answered in time is
    /// sent again, up to the retries, then ends its step with a timeout.
    pub(super) fn check_setup_timeouts(&mut self, now: Duration) {
        if now > self.started_at + self.config.boot_timeout
            && let Some(n) = self.nodes.iter().find(|n| !n.booted)
        {
            let e = Error::NoBootUp {
                node: n.id,
                timeout_ms: self.config.boot_timeout.as_millis() as u32,
            };
            self.fail(e);
            return;
        }
        for i in 0..self.nodes.len() {
            let Some(p) = self.nodes[i].pending else {
                continue;
            };
            if now <= p.deadline {
                continue;
            }
            let node = self.nodes[i].id;
            if p.attempt <= self.config.sdo_retries {
                self.report(Error::SdoRetry {
                    node,
                    index: p.index,
                    subindex: p.subindex,
                    attempt: p.attempt + 1,
                });
                self.send_step(i, now, p.attempt + 1);
                continue;
            }
            let e = Error::SdoTimeout {
                node,
                index: p.index,
                subindex: p.subindex,
                timeout_ms: self.config.sdo_timeout.as_millis() as u32,
            };
            self.setup_step_done(i, Err(e), now);
            if self.phase != Phase::Configuring {
                return;
            }
        }
    }

    /// An SDO answer: it ends the pending step of its node when it answers that request;
    /// another is reported as a mismatch.
    pub(super) fn handle_sdo(&mut self, node: u8, f: &CanFrame, now: Duration) {
        let Some(i) = self.index_of(node) else {
            return;
        };
        let Some(p) = self.nodes[i].pending else {
            return;
        };
        let Some(step) = self.nodes[i].steps.get(self.nodes[i].step).copied() else {
            return;
        };
        let ours = |index, subindex| (index, subindex) == (p.index, p.subindex);
        match (cia301::decode_sdo(node, f.data()), step.op) {
            (Ok(Sdo::DownloadResponse { index, subindex }), Op::Write { .. })
                if ours(index, subindex) =>
            {
                self.setup_step_done(i, Ok(0), now);
            }
            (
                Ok(Sdo::UploadResponse {
                    index,
                    subindex,
                    value,
                    ..
                }),
                Op::Read(_),
            ) if ours(index, subindex) => self.setup_step_done(i, Ok(value), now),
            (
                Ok(Sdo::Abort {
                    index,
                    subindex,
                    code,
                }),
                _,
            ) if ours(index, subindex) => {
                let e = Error::SdoAbort {
                    node,
                    index,
                    subindex,
                    code,
                };
                self.setup_step_done(i, Err(e), now);
            }
            (
                Ok(
                    Sdo::DownloadResponse { index, subindex }
                    | Sdo::Abort {
                        index, subindex, ..
                    }
                    | Sdo::UploadResponse {
                        index, subindex, ..
                    }
                    | Sdo::UploadRequest { index, subindex }
                    | Sdo::DownloadRequest {
                        index, subindex, ..
                    },
                ),
                _,
            ) => self.report(Error::SdoMismatch {
                node,
                index: p.index,
                subindex: p.subindex,
                got_index: index,
                got_subindex: subindex,
            }),
            (Err(e), _) => self.report(e),
        }
    }
}
