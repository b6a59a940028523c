//! CANopen for the dragteach arm: classical CAN frames, the SLCAN (Lawicel) ASCII codec of
//! serial-line CAN adapters, the CiA 301 messages (NMT, SYNC, SDO, PDO, EMCY, heartbeat)
//! and the CiA 402 drive profile, a master that starts and cycles N position drives behind a
//! [`CanTransport`], and (feature `emulator`) an emulated CiA 402 drive for tests.
//!
//! Pure Rust, no threads and no I/O of its own: the transport is the caller's, and the
//! master is driven by calls that never block. The one exception is opt-in: feature
//! `socketcan` adds a non-blocking transport on a Linux SocketCAN interface.

pub mod bus_load;
mod error;
pub mod frame;

pub mod cia301;
pub mod cia402;
pub mod slcan;

pub use error::Error;
pub use frame::CanFrame;
pub mod master;
pub mod transport;

pub use master::{Identity, Master, MasterConfig, Phase, Want};
pub use transport::{CanTransport, SlcanTransport};

#[cfg(all(feature = "socketcan", target_os = "linux"))]
pub mod socketcan;

#[cfg(any(test, feature = "emulator"))]
pub mod emulator;
#[cfg(any(test, feature = "emulator"))]
pub mod standard_drive;

#[cfg(test)]
mod master_tests;
