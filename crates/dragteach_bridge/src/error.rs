//! What stops `serve` from starting, or ends it.

use std::net::SocketAddr;
use std::path::PathBuf;

/// Why `serve` did not start, or stopped other than by Ctrl-C. Each variant's text is what
/// `dragteach` prints.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// An option outside what it may be.
    #[error("{option} must {rule}")]
    BadOption {
        /// The option, as on the command line.
        option: &'static str,
        /// What it must be (`be in [1, 1000]`, `not be empty`, …).
        rule: &'static str,
    },
    /// A web page's directory that is none.
    #[error("--web-dir {} is not a directory", path.display())]
    NotADirectory {
        /// As given.
        path: PathBuf,
    },
    /// No randomness for the token.
    #[error("no randomness for a token: {0}")]
    Randomness(getrandom::Error),
    /// The sensor or the arm refused: its spec, or opening it.
    #[error("{option}")]
    Device {
        /// `--sensor` or `--arm`.
        option: &'static str,
        /// Why.
        #[source]
        source: dragteach_drivers::Error,
    },
    /// The starting parameters refused by the controller.
    #[error("controller parameters")]
    Controller(#[source] dragteach_core::ParamError),
    /// The safety configuration's file could not be read.
    #[error("reading {}", path.display())]
    ReadSafety {
        /// The file.
        path: PathBuf,
        /// The OS's word.
        #[source]
        source: std::io::Error,
    },
    /// The safety configuration refused.
    #[error("--safety {}", path.display())]
    Safety {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: dragteach_core::safety::SafetyError,
    },
    /// A thread or the async runtime would not start.
    #[error("starting the {what}")]
    Start {
        /// `sensor thread`, `async runtime`, …
        what: &'static str,
        /// The OS's word.
        #[source]
        source: std::io::Error,
    },
    /// Recording or the live view would not start.
    #[error("recording")]
    Record(#[source] crate::record::RecordError),
    /// `--zenoh-config`'s file could not be read or is no Zenoh configuration.
    #[error("the Zenoh configuration {}: {why}", path.display())]
    ZenohConfig {
        /// As given.
        path: PathBuf,
        /// What was wrong (Zenoh's word, or the OS's).
        why: String,
    },
    /// The Zenoh session or a publisher would not start.
    #[error("Zenoh: {why}")]
    Zenoh {
        /// Zenoh's word.
        why: String,
    },
    /// `--zenoh` given to a `dragteach` built without the `zenoh` feature.
    #[error("--zenoh: this dragteach was built without Zenoh (cargo build --features zenoh)")]
    ZenohNotBuilt,
    /// The control thread panicked (the arm's state is unknown).
    #[error("the control thread panicked")]
    LoopPanicked,
    /// The address would not listen.
    #[error("listening on {addr}")]
    Listen {
        /// The address.
        addr: SocketAddr,
        /// The OS's word.
        #[source]
        source: std::io::Error,
    },
    /// The listening socket's own address.
    #[error(transparent)]
    LocalAddr(std::io::Error),
    /// The HTTP server failed.
    #[error("HTTP server")]
    Http(#[source] std::io::Error),
    /// A signal's handler would not install.
    #[error("{signal} handler")]
    Signal {
        /// `SIGTERM` or `Ctrl-C`.
        signal: &'static str,
        /// The OS's word.
        #[source]
        source: std::io::Error,
    },
}
