//! `dragteach`: the command line of the dragteach project.
//!
//! Subcommands for scripting the core (`fk`, `ik`, `sim`, `bench`, `render`) and the bridge
//! (`serve`); every one takes `--robot FILE` to load another robot description.

mod bench;
mod cli;
mod render;
mod serve;
mod sim;

use std::process::ExitCode;

fn main() -> ExitCode {
    cli::run()
}
