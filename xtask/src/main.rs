//! Project tasks. `cargo xtask test` installs what is missing and runs every test;
//! `cargo xtask run` runs the app; `cargo xtask setup` only installs.

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, bail};

mod web;

const USAGE: &str = "usage: cargo xtask <setup | test | run>

  setup   install what the tests need and is missing (wasm32 target, wasm-bindgen-cli at
          the version in Cargo.lock, wasm-pack, Chromium and ChromeDriver, the software
          Vulkan driver)
  test    setup, then every test: native (unit, property, golden images, end-to-end) and
          in headless Chromium (wasm-pack test); `test web` only the web page's tests,
          `test e2e` only the browser end-to-end tests (the page alone, and with the bridge)
  run     build the web page and serve it on http://127.0.0.1:8080 (simulated arm);
          `run sim [args]` runs the command-line closed-loop simulation instead";

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let root = workspace_root()?;
    std::env::set_current_dir(&root)?;
    match args.first().map(String::as_str) {
        Some("setup") => setup(),
        Some("test") => {
            setup()?;
            match args.get(1).map(String::as_str) {
                Some("web") => web::test(),
                Some("e2e") => web::e2e(),
                _ => test(),
            }
        }
        Some("run") => run(&args[1..]),
        _ => {
            eprintln!("{USAGE}");
            bail!("unknown or missing task")
        }
    }
}

fn workspace_root() -> Result<PathBuf> {
    let manifest = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    manifest
        .parent()
        .map(Path::to_path_buf)
        .context("xtask lives one level below the root")
}

fn sh(program: &str, args: &[&str]) -> Result<()> {
    sh_in(".", program, args)
}

/// Runs a program in `dir`, echoing the command; fails on a non-zero exit.
fn sh_in(dir: &str, program: &str, args: &[&str]) -> Result<()> {
    eprintln!("+ (cd {dir}) {program} {}", args.join(" "));
    let status = Command::new(program)
        .args(args)
        .current_dir(dir)
        .status()
        .with_context(|| format!("starting {program}"))?;
    if !status.success() {
        bail!("{program} {} failed: {status}", args.join(" "));
    }
    Ok(())
}

fn output(program: &str, args: &[&str]) -> Option<String> {
    let out = Command::new(program).args(args).output().ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).into_owned())
}

/// The version of a package as resolved in Cargo.lock.
fn locked_version(package: &str) -> Result<String> {
    let lock = std::fs::read_to_string("Cargo.lock").context("reading Cargo.lock")?;
    let needle = format!("name = \"{package}\"\nversion = \"");
    let start = lock
        .find(&needle)
        .with_context(|| format!("{package} is not in Cargo.lock"))?
        + needle.len();
    let end = lock[start..].find('"').context("malformed Cargo.lock")?;
    Ok(lock[start..start + end].to_string())
}

const APT_PACKAGES: &[(&str, &str)] = &[
    ("/usr/bin/chromium", "chromium"),
    ("/usr/bin/chromedriver", "chromium-driver"),
    (
        "/usr/share/vulkan/icd.d/lvp_icd.x86_64.json",
        "mesa-vulkan-drivers",
    ),
    ("/usr/lib/x86_64-linux-gnu/libvulkan.so.1", "libvulkan1"),
];

fn setup() -> Result<()> {
    let targets = output("rustup", &["target", "list", "--installed"]).unwrap_or_default();
    if !targets
        .lines()
        .any(|l| l.trim() == "wasm32-unknown-unknown")
    {
        sh("rustup", &["target", "add", "wasm32-unknown-unknown"])?;
    }
    let wanted = locked_version("wasm-bindgen")?;
    let have = output("wasm-bindgen", &["--version"]).unwrap_or_default();
    if have.split_whitespace().nth(1) != Some(wanted.as_str()) {
        // Not --locked: one of its pinned dependencies is not in the registry.
        sh(
            "cargo",
            &["install", "wasm-bindgen-cli", "--version", &wanted],
        )?;
    }
    if output("wasm-pack", &["--version"]).is_none() {
        sh("cargo", &["install", "wasm-pack"])?;
    }
    let missing: Vec<&str> = APT_PACKAGES
        .iter()
        .filter(|(path, _)| !Path::new(path).exists())
        .map(|(_, pkg)| *pkg)
        .collect();
    if !missing.is_empty() {
        sh("apt-get", &["update"])?;
        let mut args = vec!["install", "-y", "--no-install-recommends"];
        args.extend(&missing);
        sh("apt-get", &args)?;
    }
    Ok(())
}

fn test() -> Result<()> {
    sh("cargo", &["test", "--workspace", "--all-targets"])?;
    sh("cargo", &["test", "--workspace", "--doc"])?;
    web::wasm_pack_test("crates/dragteach_core")?;
    web::test()?;
    eprintln!("xtask: every test passed");
    Ok(())
}

fn run(extra: &[String]) -> Result<()> {
    if extra.first().map(String::as_str) != Some("sim") {
        return web::run();
    }
    let extra = &extra[1..];
    // `run sim`: the closed-loop simulation on the command line, the simulated arm pushed
    // by a force profile, its path printed as CSV.
    sh(
        "cargo",
        &["build", "--release", "--package", "dragteach_bridge"],
    )?;
    let mut args = vec!["sim", "--force-csv", "assets/demo/drag.csv"];
    args.extend(extra.iter().map(String::as_str));
    let binary = web::target_dir().join("release").join("dragteach");
    sh(&binary.to_string_lossy(), &args)
}
