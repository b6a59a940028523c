//! `dragteach serve`: its options, handed to the bridge's [`dragteach_bridge::serve::run`].

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Result;
use clap::Args;
use dragteach_bridge::serve::{ServeOptions, ZenohOptions};
use dragteach_core::Robot;

/// Arguments of `dragteach serve`.
#[derive(Debug, Args)]
pub struct ServeArgs {
    /// Address to listen on. A non-loopback address requires the token for everything.
    #[arg(long, default_value = "127.0.0.1:8080", value_name = "ADDR:PORT")]
    listen: SocketAddr,
    /// Force sensor, `KIND[:PATH][?KEY=VALUE&…]` (values percent-encoded where needed):
    ///
    /// - `sim?rate=100&force=0,0,0`: a constant force (zero: only the virtual force acts)
    /// - `ascii:/dev/ttyUSB0?baud=9600`: one text line per sample, three numbers in newtons;
    ///   `sep=%2C%20` separators, `prefix=F:`, `fields=0,1,2` (which fields are x, y, z),
    ///   `count=3`, `newline=lf|cr|any`, `gap_ms` (bytes then silence = partial frame)
    /// - `modbus:/dev/ttyUSB0?baud=9600&unit=1&register=0&scale=0.01`: Modbus RTU, function
    ///   0x03, three signed 16-bit holding registers from `register`, times `scale` newtons;
    ///   `gap_ms`
    ///
    /// Options for every sensor: `scale=S` or `scale=Sx,Sy,Sz`, `bias=Bx,By,Bz`, `map=-y,x,z`,
    /// `range=500`, `tare=1`, `silence_ms=250`, `recover=3`, `frame=base|tool`. An unknown
    /// option is an error. See docs/protocol.md.
    #[arg(long, default_value = "sim", value_name = "SPEC", verbatim_doc_comment)]
    sensor: String,
    /// Arm, `KIND[:PATH][?KEY=VALUE&…]`:
    ///
    /// - `sim?time_constant_ms=15`: the simulated arm
    /// - `slcan:/dev/ttyACM0?bitrate=1000000&nodes=3,4,5,6&locked=7:0,8:0`: CiA 402 drives
    ///   over a serial-line CAN adapter (SLCAN); `serial_baud=115200`
    /// - `canopen:can0?bitrate=1000000&nodes=3,4,5,6&locked=7:0,8:0`: the same over SocketCAN
    ///   (Linux; the interface's bit rate is set with `ip link`)
    ///
    /// Options of the CANopen arms: `nodes` (one a joint, base first), `locked=NODE:DEG,…`,
    /// `sign=1,-1,…`, `offset_deg=0,90,…`, `mode=csp|ip`, `period_ms`, `max_speed_deg_s=100`,
    /// `following_deg=5`, `missed=3`, `sync_window_ms=20`, `heartbeat_ms=100`,
    /// `heartbeat_timeout_ms=350`, `master_node=127`, `master_heartbeat_ms=20`,
    /// `watchdog_ms=100`, `vendor`, `product`, `sdo_timeout_ms=100`, `sdo_retries=2`,
    /// `boot_timeout_ms=3000`, `enable_on_start=0`. An unknown option is an error, and
    /// nothing is sent. See docs/canopen.md.
    #[arg(long, default_value = "sim", value_name = "SPEC", verbatim_doc_comment)]
    arm: String,
    /// The control period, ms: the loop's and the arm's. A CANopen arm may give it instead
    /// (`period_ms` in its spec; both must agree) or take the shortest its bus carries.
    #[arg(long, value_name = "MS")]
    period_ms: Option<f64>,
    /// Print what the arm's modules report (identity, supported modes) and exit, enabling
    /// nothing.
    #[arg(long)]
    probe: bool,
    /// The token clients must give to command; a random one is printed when omitted.
    #[arg(long, value_name = "T")]
    token: Option<String>,
    /// Directory of the built web page; `web/dist` when it exists, else a built-in status page.
    #[arg(long, value_name = "DIR")]
    web_dir: Option<PathBuf>,
    /// Print loop timing every second, and a summary at exit.
    #[arg(long)]
    stats: bool,
    /// Another origin allowed to open the WebSocket (e.g. where the page is hosted).
    #[arg(long, value_name = "ORIGIN")]
    allow_origin: Vec<String>,
    /// Parameter preset at start.
    #[arg(long, value_parser = ["default", "paper"], default_value = "default")]
    preset: String,
    /// Safety configuration (JSON: the ceilings and floors no client may pass, keep-in and
    /// keep-out zones; see docs/safety.md). The defaults when omitted. The starting
    /// parameters are lowered (or raised) to fit it.
    #[arg(long, value_name = "FILE")]
    safety: Option<PathBuf>,
    /// The loop sleeps until this long before each deadline, then yields until it, µs.
    #[arg(long, default_value_t = 200, value_name = "US")]
    spin_us: u64,
    /// Run the control thread under SCHED_FIFO at this priority (1-99; needs root or
    /// CAP_SYS_NICE, else a warning and normal priority), with the memory locked (mlockall,
    /// as root or with an unlimited `ulimit -l`). 0: normal scheduling, nothing locked.
    #[arg(long, default_value_t = 80, value_name = "P")]
    rt_priority: u8,
    /// No real-time measures: the control thread at normal priority, memory not locked, and
    /// no yielding before each deadline (it sleeps to it). For a machine shared with other
    /// work (a desktop, tests beside a browser), where ticks may then be late by
    /// milliseconds. The same as `--rt-priority 0 --spin-us 0`.
    #[arg(long, conflicts_with_all = ["rt_priority", "spin_us"])]
    no_rt: bool,
    /// Rate of `state` messages, Hz.
    #[arg(long, default_value_t = 200.0, value_name = "HZ")]
    state_rate_hz: f64,
    /// A virtual force not refreshed for this long is dropped (deadman), seconds.
    #[arg(long, default_value_t = 0.25, value_name = "S")]
    deadman_s: f64,
    /// Record each session as MCAP into this folder (created if missing): the state at the
    /// loop's full rate, the transforms and the URDF for Foxglove, and the audit trail (every
    /// command, who sent it and whether it was carried out, faults, parameter changes,
    /// handovers). See docs/interop.md.
    #[arg(long, default_value = "recordings", value_name = "DIR")]
    record: PathBuf,
    /// Do not record the session.
    #[arg(long, conflicts_with = "record")]
    no_record: bool,
    /// A recording's file that reaches this many MiB is ended and the next begun.
    #[arg(long, default_value_t = 512, value_name = "MB")]
    record_rotate_mb: u64,
    /// A recording's file that covers this many minutes is ended and the next begun.
    #[arg(long, default_value_t = 60.0, value_name = "MIN")]
    record_rotate_min: f64,
    /// Also run a Foxglove WebSocket server here (the live view: the arm in the 3D panel,
    /// its figures in plots). Observation only; the token rule of `/ws` (on loopback anyone
    /// may watch, elsewhere the token is required).
    #[arg(long, value_name = "ADDR:PORT")]
    foxglove: Option<SocketAddr>,
    /// Also publish on a Zenoh network, under `dragteach/<robot name>/`: the state, and for
    /// ROS 2 tools (through zenoh-bridge-ros2dds) `sensor_msgs/JointState` on
    /// `joint_states`, `geometry_msgs/WrenchStamped` on `wrench` and the URDF on
    /// `robot_description`, CDR-encoded. Needs a dragteach built with `--features zenoh`.
    /// See docs/interop.md.
    #[arg(long)]
    zenoh: bool,
    /// The Zenoh configuration (JSON5, Zenoh's format: mode, listen, connect, scouting);
    /// without it, Zenoh's defaults (a peer that finds others by multicast).
    #[arg(long, value_name = "FILE", requires = "zenoh")]
    zenoh_config: Option<PathBuf>,
    /// The robot's name in the Zenoh keys (lower-case letters, digits, single underscores);
    /// without it, from the robot's name (`universal_robots_ur5e`).
    #[arg(long, value_name = "NAME", requires = "zenoh")]
    zenoh_name: Option<String>,
}

impl From<ServeArgs> for ServeOptions {
    fn from(a: ServeArgs) -> Self {
        Self {
            listen: a.listen,
            sensor: a.sensor,
            arm: a.arm,
            period_ms: a.period_ms,
            probe: a.probe,
            token: a.token,
            web_dir: a.web_dir,
            mesh_files: Vec::new(),
            stats: a.stats,
            allow_origin: a.allow_origin,
            preset: a.preset,
            safety: a.safety,
            spin_us: a.spin_us,
            rt_priority: a.rt_priority,
            no_rt: a.no_rt,
            state_rate_hz: a.state_rate_hz,
            deadman_s: a.deadman_s,
            record: (!a.no_record).then_some(a.record),
            record_rotate_mb: a.record_rotate_mb,
            record_rotate_min: a.record_rotate_min,
            foxglove: a.foxglove,
            zenoh: a.zenoh.then_some(ZenohOptions {
                config: a.zenoh_config,
                name: a.zenoh_name,
            }),
        }
    }
}

/// Serves until Ctrl-C (or SIGTERM), or probes the arm with `--probe`. The mesh files the
/// robot's description names are read from beside it (`robot_path`) and served to the page.
pub fn run(robot: &Robot, robot_path: Option<&Path>, args: ServeArgs) -> Result<ExitCode> {
    let (found, _) = crate::render::find_mesh_files(robot, robot_path);
    let mut options: ServeOptions = args.into();
    options.mesh_files = found.into_iter().map(|f| (f.name, f.bytes)).collect();
    dragteach_bridge::serve::run(robot, &options)?;
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use clap::CommandFactory;

    /// The help of `--sensor` and `--arm`: every kind the drivers open, with an example spec.
    #[test]
    fn serve_help_lists_every_sensor_and_arm_spec() {
        let mut cli = crate::cli::Cli::command();
        let serve = cli.find_subcommand_mut("serve").expect("a serve command");
        let help = serve.render_long_help().to_string();
        let section = |from: &str, to: &str| {
            let start = help.find(from).expect(from);
            let end = start + help[start..].find(to).expect(to);
            help[start..end].to_string()
        };
        let sensor = section("--sensor <SPEC>", "--arm <SPEC>");
        let arm = section("--arm <SPEC>", "--period-ms");
        for kind in dragteach_drivers::sensor::KINDS {
            assert!(
                sensor.contains(&format!("- `{kind}")),
                "sensor {kind}:\n{sensor}"
            );
        }
        for kind in dragteach_drivers::arm::KINDS {
            assert!(arm.contains(&format!("- `{kind}")), "arm {kind}:\n{arm}");
        }
        assert!(sensor.contains("frame=base|tool") && arm.contains("watchdog_ms"));
    }
}
