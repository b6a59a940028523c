//! Project tasks. `cargo xtask test` installs what is missing and runs every test;
//! `cargo xtask run` runs the app; `cargo xtask setup` only installs.

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, bail};

mod web;

const USAGE: &str = "usage: cargo xtask <setup | test | run>

  setup   install what the tests need and is missing (wasm32 target, wasm-bindgen-cli at
          the version in Cargo.lock, Chromium and ChromeDriver, the software Vulkan driver)
  test    setup, then every test: native (unit, property, golden images, end-to-end, with
          serve's `zenoh` feature), the wasm tests in headless Chromium, the page's JS
          checked against the wasm module's TypeScript declarations, and the browser
          end-to-end tests; prints the time of each step at the end. `test web` only the
          web page's tests (wasm, types and browser), `test e2e` only the page's types and
          the browser end-to-end tests (the page alone, and with the bridge)
  run     build the web page and serve it on http://127.0.0.1:8080 (simulated arm);
          `run sim [args]` runs the command-line closed-loop simulation instead";

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let root = workspace_root()?;
    std::env::set_current_dir(&root)?;
    match args.first().map(String::as_str) {
        Some("setup") => setup(),
        Some("test") => {
            let mut steps = Steps::default();
            let result =
                steps
                    .run("install", setup)
                    .and_then(|()| match args.get(1).map(String::as_str) {
                        Some("web") => web::test(&mut steps),
                        Some("e2e") => web::e2e(&mut steps),
                        _ => test(&mut steps),
                    });
            steps.report(result.is_ok());
            result
        }
        Some("run") => run(&args[1..]),
        _ => {
            eprintln!("{USAGE}");
            bail!("unknown or missing task")
        }
    }
}

/// The steps of a test run and how long each took, printed at the end.
#[derive(Default)]
pub(crate) struct Steps {
    done: Vec<(&'static str, std::time::Duration, bool)>,
    start: Option<std::time::Instant>,
}

impl Steps {
    /// Runs one step, timing it.
    pub(crate) fn run(&mut self, name: &'static str, f: impl FnOnce() -> Result<()>) -> Result<()> {
        let now = std::time::Instant::now();
        self.start.get_or_insert(now);
        eprintln!("xtask: step {name}");
        let result = f();
        self.done.push((name, now.elapsed(), result.is_ok()));
        result
    }

    /// Prints each step's time (and whether it passed) and the total.
    fn report(&self, passed: bool) {
        let minutes = |d: std::time::Duration| {
            let s = d.as_secs();
            format!("{:>3}:{:02}", s / 60, s % 60)
        };
        eprintln!("xtask: step times (min:s)");
        for (name, took, ok) in &self.done {
            let mark = if *ok { "" } else { "  FAILED" };
            eprintln!("  {name:<14} {}{mark}", minutes(*took));
        }
        if let Some(start) = self.start {
            eprintln!("  {:<14} {}", "total", minutes(start.elapsed()));
        }
        eprintln!(
            "xtask: {}",
            if passed {
                "every test passed"
            } else {
                "a step failed"
            }
        );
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

/// The packages of Cargo.lock (what else it holds is not needed here).
#[derive(serde::Deserialize)]
struct CargoLock {
    #[serde(default)]
    package: Vec<LockedPackage>,
}

/// One package of Cargo.lock.
#[derive(serde::Deserialize)]
struct LockedPackage {
    name: String,
    version: String,
}

/// The version of a package as resolved in Cargo.lock (the first, should it hold several).
fn locked_version(package: &str) -> Result<String> {
    let text = std::fs::read_to_string("Cargo.lock").context("reading Cargo.lock")?;
    version_in_lock(&text, package)
}

/// [`locked_version`] in the text of a Cargo.lock.
fn version_in_lock(lock: &str, package: &str) -> Result<String> {
    let lock: CargoLock = toml::from_str(lock).context("malformed Cargo.lock")?;
    lock.package
        .into_iter()
        .find(|p| p.name == package)
        .map(|p| p.version)
        .with_context(|| format!("{package} is not in Cargo.lock"))
}

const APT_PACKAGES: &[(&str, &str)] = &[
    ("/usr/bin/chromium", "chromium"),
    ("/usr/bin/chromedriver", "chromium-driver"),
    (
        "/usr/share/vulkan/icd.d/lvp_icd.x86_64.json",
        "mesa-vulkan-drivers",
    ),
    ("/usr/lib/x86_64-linux-gnu/libvulkan.so.1", "libvulkan1"),
    // The golden images' comparison (ꟻLIP) is C++.
    ("/usr/bin/g++", "g++"),
];

fn setup() -> Result<()> {
    // The Debian packages download while wasm-bindgen-cli compiles.
    let missing: Vec<&str> = APT_PACKAGES
        .iter()
        .filter(|(path, _)| !Path::new(path).exists())
        .map(|(_, pkg)| *pkg)
        .collect();
    let apt = if missing.is_empty() {
        None
    } else {
        let script = format!(
            "apt-get update && apt-get install -y --no-install-recommends {}",
            missing.join(" ")
        );
        eprintln!("+ {script} (beside what follows)");
        let child = Command::new("sh")
            .args(["-c", &script])
            .stdout(std::process::Stdio::null())
            .spawn()
            .context("starting apt-get")?;
        Some(child)
    };
    let rust = wasm_tools();
    if let Some(mut child) = apt {
        let status = child.wait().context("waiting for apt-get")?;
        if !status.success() {
            bail!("installing {} failed: {status}", missing.join(", "));
        }
    }
    rust
}

/// What building the page needs: the wasm32 target and wasm-bindgen-cli, when missing.
pub(crate) fn wasm_tools() -> Result<()> {
    let targets = output("rustup", &["target", "list", "--installed"]).unwrap_or_default();
    if !targets
        .lines()
        .any(|l| l.trim() == "wasm32-unknown-unknown")
    {
        sh("rustup", &["target", "add", "wasm32-unknown-unknown"])?;
    }
    install_wasm_bindgen()
}

/// wasm-bindgen-cli at the Cargo.lock version (its `wasm-bindgen` makes the page's module,
/// its `wasm-bindgen-test-runner` runs the wasm tests in Chromium), when another or none is
/// installed. Built for speed of building: it only ever talks to a local ChromeDriver (no
/// TLS), and its work (a few megabytes of wasm) takes seconds at opt-level 1.
fn install_wasm_bindgen() -> Result<()> {
    let wanted = locked_version("wasm-bindgen")?;
    let version_of = |tool| {
        output(tool, &["--version"])
            .and_then(|v| v.split_whitespace().nth(1).map(str::to_string))
            .unwrap_or_default()
    };
    if version_of("wasm-bindgen") == wanted && version_of("wasm-bindgen-test-runner") == wanted {
        return Ok(());
    }
    let args = [
        "install",
        "wasm-bindgen-cli",
        "--version",
        &wanted,
        "--no-default-features",
        "--force",
    ];
    // Not --locked: one of its pinned dependencies is not in the registry.
    eprintln!("+ cargo {}", args.join(" "));
    let status = Command::new("cargo")
        .args(args)
        .env("CARGO_PROFILE_RELEASE_OPT_LEVEL", "1")
        .env("CARGO_PROFILE_RELEASE_DEBUG", "0")
        .env("CARGO_PROFILE_RELEASE_LTO", "false")
        .status()
        .context("starting cargo install")?;
    if !status.success() {
        bail!("cargo install wasm-bindgen-cli {wanted} failed: {status}");
    }
    Ok(())
}

fn test(steps: &mut Steps) -> Result<()> {
    steps.run("native tests", || {
        sh("cargo", &NATIVE_TESTS)?;
        // The same features: the libraries are not compiled a second time without them.
        sh(
            "cargo",
            &[
                "test",
                "--workspace",
                "--doc",
                "--features",
                NATIVE_FEATURES,
            ],
        )
    })?;
    web::test(steps)
}

/// The native tests: every target of every crate, with the binary's optional features
/// (`serve --zenoh`), so that what only a feature builds is built and tested too. They also
/// build the `dragteach` binary (`target/debug/dragteach`, for the bridge's tests), which the
/// browser test reuses.
pub(crate) const NATIVE_TESTS: [&str; 5] = [
    "test",
    "--workspace",
    "--all-targets",
    "--features",
    NATIVE_FEATURES,
];

/// The optional features the native tests build and test.
pub(crate) const NATIVE_FEATURES: &str = "dragteach_cli/zenoh";

fn run(extra: &[String]) -> Result<()> {
    if extra.first().map(String::as_str) != Some("sim") {
        return web::run();
    }
    let extra = &extra[1..];
    // `run sim`: the closed-loop simulation on the command line, the simulated arm pushed
    // by a force profile, its path printed as CSV.
    sh(
        "cargo",
        &["build", "--release", "--package", "dragteach_cli"],
    )?;
    let mut args = vec!["sim", "--force-csv", "assets/demo/drag.csv"];
    args.extend(extra.iter().map(String::as_str));
    let binary = web::target_dir().join("release").join("dragteach");
    sh(&binary.to_string_lossy(), &args)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn versions_come_from_cargo_lock() -> Result<()> {
        let lock = "version = 4\n\n[[package]]\nname = \"a\"\nversion = \"1.2.3\"\n\n\
                    [[package]]\nname = \"wasm-bindgen\"\nversion = \"0.2.100\"\n\
                    source = \"registry+https://github.com/rust-lang/crates.io-index\"\n\
                    dependencies = [\"a\"]\n";
        assert_eq!(version_in_lock(lock, "wasm-bindgen")?, "0.2.100");
        assert!(version_in_lock(lock, "wasm").is_err());
        assert!(version_in_lock("[[package]\n", "a").is_err());
        let ours = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../Cargo.lock"))?;
        assert!(!version_in_lock(&ours, "wasm-bindgen")?.is_empty());
        Ok(())
    }
}
