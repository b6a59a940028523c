//! `dragteach`: the command line of the dragteach project.
//!
//! Subcommands for scripting the core (`fk`, `ik`, `sim`, `bench`); every one takes
//! `--robot FILE` to load another robot description.

mod arm;
mod bench;
mod cli;
mod render;
mod safety;
mod sensor;
mod serve;
mod sim;
mod spec;

use std::process::ExitCode;

fn main() -> ExitCode {
    cli::run()
}
