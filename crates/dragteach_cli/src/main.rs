//! `dragteach`: the command line of the dragteach project.
//!
//! Subcommands for scripting the core (`fk`, `ik`, `sim`, `bench`, `render`) and the bridge
//! (`serve`), and `urdf`, which writes a robot as URDF or checks one; every one takes
//! `--robot FILE` (URDF or a D-H table in JSON, `--base LINK` and `--tip LINK` picking a
//! URDF's chain) to load another robot.

mod bench;
mod cli;
mod pose_ik;
mod render;
mod robot_file;
mod serve;
mod sim;

use std::process::ExitCode;

fn main() -> ExitCode {
    cli::run()
}
