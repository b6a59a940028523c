//! The options of `serve`, and their check before anything is opened.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use crate::Error;

/// How `dragteach serve` runs: the command line's options, checked by [`super::run`].
#[derive(Debug, Clone)]
pub struct ServeOptions {
    /// Address to listen on. A non-loopback address requires the token for everything.
    pub listen: SocketAddr,
    /// The force sensor's device spec.
    pub sensor: String,
    /// The arm's device spec.
    pub arm: String,
    /// The control period, ms, if the command line gives one.
    pub period_ms: Option<f64>,
    /// Print what the arm's modules report and return, enabling nothing.
    pub probe: bool,
    /// The token clients must give to command; a random one (printed) when `None`.
    pub token: Option<String>,
    /// Directory of the built web page; `web/dist` when it exists, else a status page.
    pub web_dir: Option<PathBuf>,
    /// The mesh files the robot's description names, as the description names them, with
    /// their bytes: served at `GET /robot/mesh?file=NAME` for the page to draw the arm.
    pub mesh_files: Vec<(String, Vec<u8>)>,
    /// Print loop timing every second, and a summary at the end.
    pub stats: bool,
    /// Other origins allowed to open the WebSocket.
    pub allow_origin: Vec<String>,
    /// Parameter preset at start (`default`, `paper`).
    pub preset: String,
    /// The safety configuration's file, if any.
    pub safety: Option<PathBuf>,
    /// The loop sleeps until this long before each deadline, then yields until it, µs.
    pub spin_us: u64,
    /// SCHED_FIFO priority of the control thread (0: normal scheduling, nothing locked).
    pub rt_priority: u8,
    /// No real-time measures (the same as `rt_priority` 0 and `spin_us` 0).
    pub no_rt: bool,
    /// Rate of `state` messages, Hz.
    pub state_rate_hz: f64,
    /// A virtual force not refreshed for this long is dropped (deadman), seconds.
    pub deadman_s: f64,
    /// The folder each session is recorded into as MCAP; `None`: not recorded.
    pub record: Option<PathBuf>,
    /// A recording's file that reaches this many MiB is ended and the next begun.
    pub record_rotate_mb: u64,
    /// A recording's file that covers this many minutes is ended and the next begun.
    pub record_rotate_min: f64,
    /// Where the Foxglove WebSocket server listens, if it runs.
    pub foxglove: Option<SocketAddr>,
    /// Publish on a Zenoh network (`--zenoh`; needs the `zenoh` feature).
    pub zenoh: Option<ZenohOptions>,
}

/// What `--zenoh` was given.
#[derive(Debug, Clone, Default)]
pub struct ZenohOptions {
    /// A Zenoh configuration file (JSON5, Zenoh's own format); none: Zenoh's defaults (a
    /// peer that finds others by multicast scouting).
    pub config: Option<PathBuf>,
    /// The robot's name in the keys `dragteach/<name>/…`; none: from the robot's name.
    pub name: Option<String>,
}

/// The options as `serve` uses them, checked.
#[derive(Debug, Clone)]
pub(super) struct Checked {
    /// The control thread's priority (0 with `no_rt`).
    pub rt_priority: u8,
    /// The yield before each deadline, µs (0 with `no_rt`).
    pub spin_us: u64,
    /// The token clients must give to command.
    pub token: String,
    /// The token was made here (and may be printed).
    pub generated: bool,
    /// The web page's directory, if there is one.
    pub web_dir: Option<PathBuf>,
    /// The command line's control period.
    pub period: Option<Duration>,
}

impl Checked {
    /// Checks every option that needs no device, in the order the errors are told.
    pub fn of(args: &ServeOptions) -> Result<Self, Error> {
        let bad = |option, rule| Err(Error::BadOption { option, rule });
        if !(args.state_rate_hz >= 1.0 && args.state_rate_hz <= 1000.0) {
            return bad("--state-rate-hz", "be in [1, 1000]");
        }
        if !(args.deadman_s > 0.0 && args.deadman_s <= 5.0) {
            return bad("--deadman-s", "be in (0, 5]");
        }
        if args.rt_priority > 99 {
            return bad("--rt-priority", "be in [0, 99]");
        }
        if args.spin_us > 900 {
            return bad("--spin-us", "be at most 900");
        }
        let (rt_priority, spin_us) = if args.no_rt {
            (0, 0)
        } else {
            (args.rt_priority, args.spin_us)
        };
        let (token, generated) = match &args.token {
            Some(t) if t.trim().is_empty() => return bad("--token", "not be empty"),
            Some(t) => (t.clone(), false),
            None => (random_token()?, true),
        };
        let web_dir = match &args.web_dir {
            Some(d) if !d.is_dir() => return Err(Error::NotADirectory { path: d.clone() }),
            Some(d) => Some(d.clone()),
            None => Some(PathBuf::from("web/dist")).filter(|d| d.is_dir()),
        };
        if args.record_rotate_mb == 0 {
            return bad("--record-rotate-mb", "be at least 1");
        }
        if !(args.record_rotate_min > 0.0 && args.record_rotate_min <= 24.0 * 60.0) {
            return bad("--record-rotate-min", "be in (0, 1440]");
        }
        if let Some(f) = args.foxglove
            && f.ip() == args.listen.ip()
            && f.port() != 0
            && f.port() == args.listen.port()
        {
            return bad("--foxglove", "listen on another port than --listen");
        }
        let period = match args.period_ms {
            Some(ms) if !(0.1..=100.0).contains(&ms) => {
                return bad("--period-ms", "be in [0.1, 100]");
            }
            Some(ms) => Some(Duration::from_micros((ms * 1000.0).round() as u64)),
            None => None,
        };
        Ok(Self {
            rt_priority,
            spin_us,
            token,
            generated,
            web_dir,
            period,
        })
    }
}

fn random_token() -> Result<String, Error> {
    let mut bytes = [0u8; 16];
    getrandom::fill(&mut bytes).map_err(Error::Randomness)?;
    Ok(bytes.iter().map(|b| format!("{b:02x}")).collect())
}
