//! How the master runs the drives, checked before anything is sent.

use std::time::Duration;

use crate::Error;
use crate::bus_load::Traffic;
use crate::cia301;
use crate::cia402::{self, ModeOfOperation};

/// How the master runs the drives.
#[derive(Debug, Clone, PartialEq)]
pub struct MasterConfig {
    /// The driven nodes, in the order of the model's joints.
    pub nodes: Vec<u8>,
    /// Locked nodes and the position each is held at, counts.
    pub locked: Vec<(u8, i32)>,
    /// Cyclic synchronous (8) or interpolated (7) position mode.
    pub mode: ModeOfOperation,
    /// The control period: one RPDO set and SYNC each, the drives' interpolation period
    /// (0x60C2) and communication cycle period (0x1006).
    pub period: Duration,
    /// The bus bit rate, for the load check.
    pub bit_per_s: u32,
    /// How long an SDO answer may take.
    pub sdo_timeout: Duration,
    /// How many times an unanswered SDO request is sent again.
    pub sdo_retries: u32,
    /// How long a node may take to send its boot-up message after NMT reset communication.
    pub boot_timeout: Duration,
    /// The drives' heartbeat producer time, ms (0: no heartbeat, not monitored).
    pub heartbeat_ms: u16,
    /// A heartbeat older than this is lost.
    pub heartbeat_timeout: Duration,
    /// The master's node id, in its own heartbeat (0x700 + id).
    pub master_node: u8,
    /// The master's heartbeat period, ms.
    pub master_heartbeat_ms: u16,
    /// The drives' consumer heartbeat time on the master's heartbeat (0x1016), ms: a drive
    /// that hears no heartbeat from the master for this long reacts as its abort connection
    /// option says (0x6007: quick stop). 0: not configured (the drives would stay enabled if
    /// the master died).
    pub watchdog_ms: u16,
    /// The vendor id (0x1018:1) every node must report, if set.
    pub expect_vendor: Option<u32>,
    /// The product codes (0x1018:2) allowed; empty: any.
    pub expect_products: Vec<u32>,
    /// Target minus actual beyond this (counts) is a following error.
    pub following_error_limit_counts: i64,
    /// SYNC cycles in a row without a node's TPDO before it is a fault.
    pub max_missed_tpdo: u32,
    /// The longest gap between SYNCs while enabled.
    pub sync_window: Duration,
    /// The largest change of a node's target in one cycle, counts (a velocity limit).
    pub max_step_counts: i32,
}

impl MasterConfig {
    /// Defaults for a 1 ms period at 500 kbit/s: CSP, 100 ms SDO timeout with 2 retries, 3 s
    /// for the boot-up, 100 ms heartbeats lost after 350 ms, the master's heartbeat every
    /// 20 ms as node 127 and the drives' watchdog on it at 100 ms, 5° following error
    /// limit, 3 missed TPDOs, a 20 ms SYNC window and 0.1° a cycle (100°/s at 1 kHz).
    pub fn new(nodes: Vec<u8>, locked: Vec<(u8, i32)>) -> Self {
        Self {
            nodes,
            locked,
            mode: ModeOfOperation::CyclicSynchronousPosition,
            period: Duration::from_millis(1),
            bit_per_s: 500_000,
            sdo_timeout: Duration::from_millis(100),
            sdo_retries: 2,
            boot_timeout: Duration::from_secs(3),
            heartbeat_ms: 100,
            heartbeat_timeout: Duration::from_millis(350),
            master_node: 127,
            master_heartbeat_ms: 20,
            watchdog_ms: 100,
            expect_vendor: None,
            expect_products: Vec::new(),
            following_error_limit_counts: 5_000,
            max_missed_tpdo: 3,
            sync_window: Duration::from_millis(20),
            max_step_counts: 100,
        }
    }

    /// Every module on the bus, driven and locked.
    pub fn node_count(&self) -> usize {
        self.nodes.len() + self.locked.len()
    }

    /// The cyclic traffic of this configuration.
    pub fn traffic(&self) -> Traffic {
        Traffic {
            nodes: self.node_count(),
            period: self.period,
            drive_heartbeat_ms: self.heartbeat_ms,
            master_heartbeat_ms: self.master_heartbeat_ms,
        }
    }

    /// Checks the configuration without touching the bus: node ids (1-127, each once, at
    /// least one driven node, the master's id not among them), limits, the period (one the
    /// drives' 0x60C2 can express) and the bus load ([`Traffic::check`]). The worst-case load.
    pub fn validate(&self) -> Result<f64, Error> {
        if self.nodes.is_empty() {
            return Err(Error::Config {
                reason: "no driven nodes",
            });
        }
        let ids = self
            .nodes
            .iter()
            .copied()
            .chain(self.locked.iter().map(|(n, _)| *n));
        let mut seen = [false; 128];
        for id in ids {
            if !cia301::NODE_IDS.contains(&id) {
                return Err(Error::Config {
                    reason: "node ids must be 1-127",
                });
            }
            if seen[usize::from(id)] {
                return Err(Error::Config {
                    reason: "a node id is given twice",
                });
            }
            seen[usize::from(id)] = true;
        }
        if !cia301::NODE_IDS.contains(&self.master_node) || seen[usize::from(self.master_node)] {
            return Err(Error::Config {
                reason: "the master's node id must be 1-127 and not a module's",
            });
        }
        if self.max_step_counts <= 0 || self.following_error_limit_counts <= 0 {
            return Err(Error::Config {
                reason: "the step and following error limits must be positive",
            });
        }
        if self.period < Duration::from_micros(100) || self.period > Duration::from_millis(100) {
            return Err(Error::Config {
                reason: "the period must be 0.1-100 ms",
            });
        }
        if cia402::interpolation_period(self.period.as_micros() as u32).is_none() {
            return Err(Error::Config {
                reason: "the period must be a whole number of 0.1 ms (the drives' 0x60C2)",
            });
        }
        if self.watchdog_ms > 0
            && (self.master_heartbeat_ms == 0 || self.watchdog_ms < 2 * self.master_heartbeat_ms)
        {
            return Err(Error::Config {
                reason: "the drives' watchdog must be at least twice the master's heartbeat period",
            });
        }
        if self.heartbeat_ms > 0
            && self.heartbeat_timeout <= Duration::from_millis(self.heartbeat_ms.into())
        {
            return Err(Error::Config {
                reason: "the heartbeat timeout must be longer than the heartbeat period",
            });
        }
        self.traffic().check(self.bit_per_s)
    }
}
