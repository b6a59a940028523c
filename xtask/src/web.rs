//! The web page: build the bundle into `web/dist/`, serve it, and run its browser tests.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::thread::JoinHandle;

use anyhow::{Context, Result, bail};

/// Where `cargo xtask run` serves the page.
pub const ADDRESS: &str = "127.0.0.1:8080";
/// The bundle, laid out afresh by every build.
const DIST: &str = "web/dist";
/// The page's own files, copied as they are.
const STATIC_EXTENSIONS: &[&str] = &["html", "css", "js"];
/// Files vendored from `web/node_modules` into `web/dist/vendor/`, and the name each takes
/// there (uPlot's declarations beside the module they describe, for the type check).
const VENDORED: &[(&str, &str)] = &[
    ("uplot/dist/uPlot.esm.js", "uPlot.esm.js"),
    ("uplot/dist/uPlot.min.css", "uPlot.min.css"),
    ("uplot/dist/uPlot.d.ts", "uPlot.esm.d.ts"),
];

/// The cargo target directory: `CARGO_TARGET_DIR` when set, else `target`.
pub(crate) fn target_dir() -> PathBuf {
    std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("target"))
}

/// `npm ci` in `dir` when its `node_modules` lacks `probe` (a path inside it).
fn npm_install(dir: &str, probe: &str) -> Result<()> {
    if Path::new(dir).join("node_modules").join(probe).exists() {
        return Ok(());
    }
    let args: &[&str] = if Path::new(dir).join("package-lock.json").exists() {
        &["ci", "--no-audit", "--no-fund"]
    } else {
        &["install", "--no-audit", "--no-fund"]
    };
    crate::sh_in(dir, "npm", args)
}

fn gzip_len(path: &Path) -> Result<u64> {
    let out = Command::new("gzip")
        .args(["-9", "-c"])
        .arg(path)
        .output()
        .context("starting gzip")?;
    if !out.status.success() {
        bail!("gzip {} failed", path.display());
    }
    Ok(out.stdout.len() as u64)
}

/// The wasm profile: the bundle and the wasm tests share it, so the crate graph is compiled
/// for wasm once (see the workspace's Cargo.toml).
const WASM_PROFILE: &str = "web";
const WASM_TARGET: &str = "wasm32-unknown-unknown";

/// Builds the bundle into `web/dist/`: the wasm in the "web" profile, wasm-bindgen's
/// module, wasm-opt from the npm package binaryen when it works, the page's files and the
/// vendored uPlot. Prints the wasm's size, raw and gzipped. wasm-bindgen and wasm-opt run
/// only when cargo's module differs from the one they last processed (kept with their
/// output in the target directory); otherwise their last output is used as it is.
pub fn build_bundle() -> Result<PathBuf> {
    crate::sh(
        "cargo",
        &[
            "build",
            "--profile",
            WASM_PROFILE,
            "--target",
            WASM_TARGET,
            "--package",
            "dragteach_web",
        ],
    )?;
    let wasm = target_dir().join(format!("{WASM_TARGET}/{WASM_PROFILE}/dragteach_web.wasm"));
    npm_install("web", "uplot/dist/uPlot.esm.js")?;
    let pkg = bound_module(&wasm)?;

    let dist = PathBuf::from(DIST);
    if dist.exists() {
        std::fs::remove_dir_all(&dist).context("clearing web/dist")?;
    }
    let dist_pkg = dist.join("pkg");
    std::fs::create_dir_all(&dist_pkg)?;
    for entry in std::fs::read_dir(&pkg)? {
        let path = entry?.path();
        if let Some(name) = path.file_name()
            && path.is_file()
        {
            std::fs::copy(&path, dist_pkg.join(name))?;
        }
    }
    for entry in std::fs::read_dir("web")? {
        let path = entry?.path();
        let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
        if path.is_file() && STATIC_EXTENSIONS.contains(&ext) {
            let name = path.file_name().context("a file name")?;
            std::fs::copy(&path, dist.join(name))?;
        }
    }
    let vendor = dist.join("vendor");
    std::fs::create_dir_all(&vendor)?;
    for (file, name) in VENDORED {
        let from = Path::new("web/node_modules").join(file);
        std::fs::copy(&from, vendor.join(name))
            .with_context(|| format!("vendoring {}", from.display()))?;
    }

    let bg = dist_pkg.join("dragteach_web_bg.wasm");
    let raw = std::fs::metadata(&bg)?.len();
    let gz = gzip_len(&bg)?;
    let js = dist_pkg.join("dragteach_web.js");
    eprintln!(
        "xtask: wasm {raw} bytes raw, {gz} bytes gzip (cargo's module {}); glue js {} bytes",
        std::fs::metadata(&wasm)?.len(),
        std::fs::metadata(&js)?.len()
    );
    Ok(dist)
}

/// wasm-bindgen's and wasm-opt's output for cargo's module `wasm`, in
/// `target/web-bundle/pkg`, with the module's TypeScript declarations written from the Rust
/// types (the page's JS is checked against them): made afresh when `wasm` differs from the
/// copy kept beside it (`input.wasm`, written last, so an interrupted run is redone).
fn bound_module(wasm: &Path) -> Result<PathBuf> {
    let cache = target_dir().join("web-bundle");
    let pkg = cache.join("pkg");
    let input = cache.join("input.wasm");
    let module = std::fs::read(wasm).with_context(|| format!("reading {}", wasm.display()))?;
    let unchanged = std::fs::read(&input).is_ok_and(|kept| kept == module)
        && pkg.join("dragteach_web_bg.wasm").is_file()
        && pkg.join("dragteach_web.js").is_file()
        && pkg.join("dragteach_web.d.ts").is_file();
    if unchanged {
        eprintln!("xtask: the wasm module is unchanged: wasm-bindgen and wasm-opt skipped");
        return Ok(pkg);
    }
    if cache.exists() {
        std::fs::remove_dir_all(&cache).context("clearing target/web-bundle")?;
    }
    std::fs::create_dir_all(&pkg)?;
    let wasm_arg = wasm.to_string_lossy().into_owned();
    let pkg_arg = pkg.to_string_lossy().into_owned();
    crate::sh(
        "wasm-bindgen",
        &["--target", "web", "--out-dir", &pkg_arg, &wasm_arg],
    )?;
    optimize(&pkg.join("dragteach_web_bg.wasm"))?;
    std::fs::write(&input, module).context("keeping the module's copy")?;
    Ok(pkg)
}

/// Runs wasm-opt from the npm package binaryen (never Debian's 108, which breaks the
/// module) when it is installed under `web/node_modules`; otherwise leaves the module as
/// wasm-bindgen wrote it.
fn optimize(wasm: &Path) -> Result<()> {
    let wasm_opt = Path::new("web/node_modules/.bin/wasm-opt");
    if !wasm_opt.exists() {
        eprintln!("xtask: npm binaryen not installed, wasm-opt skipped");
        return Ok(());
    }
    let out = wasm.with_extension("opt.wasm");
    let status = Command::new(wasm_opt)
        .args([
            "-Os",
            "--enable-bulk-memory",
            "--enable-nontrapping-float-to-int",
        ])
        .args([
            "--enable-sign-ext",
            "--enable-mutable-globals",
            "--enable-reference-types",
        ])
        .arg(wasm)
        .arg("-o")
        .arg(&out)
        .status()
        .context("starting wasm-opt")?;
    if status.success() {
        std::fs::rename(&out, wasm)?;
    } else {
        eprintln!("xtask: wasm-opt failed ({status}); the module is used unoptimized");
        std::fs::remove_file(&out).ok();
    }
    Ok(())
}

/// A static file server (axum with tower-http's `ServeDir`) on its own thread and runtime;
/// stopped when dropped.
pub struct Served {
    shutdown: Option<tokio::sync::oneshot::Sender<()>>,
    thread: Option<JoinHandle<()>>,
    /// The address it listens on.
    pub addr: std::net::SocketAddr,
}

impl Drop for Served {
    fn drop(&mut self) {
        if let Some(tx) = self.shutdown.take() {
            tx.send(()).ok();
        }
        if let Some(t) = self.thread.take() {
            t.join().ok();
        }
    }
}

/// Serves `root` on `addr` (port 0: any free port) until the returned value is dropped.
pub fn serve(root: PathBuf, addr: &str) -> Result<Served> {
    let listener =
        std::net::TcpListener::bind(addr).with_context(|| format!("listening on {addr}"))?;
    listener.set_nonblocking(true)?;
    let addr = listener.local_addr()?;
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("starting the server's runtime")?;
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    let thread = std::thread::spawn(move || {
        let served = runtime.block_on(async move {
            let listener = tokio::net::TcpListener::from_std(listener)?;
            let app =
                axum::Router::new().fallback_service(tower_http::services::ServeDir::new(root));
            axum::serve(listener, app)
                .with_graceful_shutdown(async {
                    rx.await.ok();
                })
                .await
        });
        if let Err(e) = served {
            eprintln!("xtask: the server stopped: {e}");
        }
    });
    Ok(Served {
        shutdown: Some(tx),
        thread: Some(thread),
        addr,
    })
}

/// `cargo xtask run`: builds the bundle and serves it on [`ADDRESS`] until interrupted.
pub fn run() -> Result<()> {
    crate::wasm_tools()?;
    let dist = build_bundle()?;
    let served = serve(dist, ADDRESS)?;
    eprintln!(
        "xtask: the page (simulated arm) is on http://{}/ — Ctrl-C to stop",
        served.addr
    );
    if let Some(t) = served.thread.as_ref() {
        while !t.is_finished() {
            std::thread::sleep(std::time::Duration::from_millis(500));
        }
    }
    Ok(())
}

/// playwright-core 1.66 needs Node.js 20 or newer (Debian 12's own nodejs is 18).
fn check_node() -> Result<()> {
    let out = Command::new("node")
        .arg("--version")
        .output()
        .context("node is needed for the end-to-end test (Node.js 20 or newer)")?;
    let version = String::from_utf8_lossy(&out.stdout);
    let major: u32 = version
        .trim()
        .trim_start_matches('v')
        .split('.')
        .next()
        .and_then(|m| m.parse().ok())
        .unwrap_or(0);
    if major < 20 {
        bail!(
            "the end-to-end test needs Node.js 20 or newer, found {}",
            version.trim()
        );
    }
    Ok(())
}

/// The wasm tests of the core, the teach and the web crate, in headless Chromium (Debian's chromium and
/// chromium-driver): `cargo test` for wasm32 with wasm-bindgen-test-runner as the runner
/// (see `.cargo/config.toml`), in the bundle's profile, so the crates compiled for them are
/// the bundle's too.
pub(crate) fn wasm_tests() -> Result<()> {
    eprintln!("+ CHROMEDRIVER=/usr/bin/chromedriver cargo test --target {WASM_TARGET} ...");
    let status = Command::new("cargo")
        .args(["test", "--profile", WASM_PROFILE, "--target", WASM_TARGET])
        .args([
            "--package",
            "dragteach_core",
            "--package",
            "dragteach_teach",
        ])
        .args(["--package", "dragteach_web"])
        .args(["--lib", "--tests"])
        .env("CHROMEDRIVER", "/usr/bin/chromedriver")
        .status()
        .context("starting cargo test")?;
    if !status.success() {
        bail!("the wasm tests failed: {status}");
    }
    Ok(())
}

/// The wasm tests, the bundle, then the browser end-to-end tests.
pub fn test(steps: &mut crate::Steps) -> Result<()> {
    steps.run("wasm tests", wasm_tests)?;
    e2e(steps)
}

/// The browser end-to-end tests alone: build the bundle, check the page's JS against the
/// module's declarations, serve it on a free port and drive the page with playwright-core,
/// then the page against `dragteach serve`.
pub fn e2e(steps: &mut crate::Steps) -> Result<()> {
    check_node()?;
    let mut dist = PathBuf::new();
    steps.run("bundle", || {
        dist = build_bundle()?;
        Ok(())
    })?;
    steps.run("page types", type_check)?;
    steps.run("browser tests", || {
        npm_install("tests/e2e", "playwright-core/package.json")?;
        page_e2e(&dist)?;
        bridge_e2e(&dist)
    })
}

/// TypeScript's checker (npm's typescript, in `web/node_modules`) on the page's JS with its
/// JSDoc types (`web/tsconfig.json`: `checkJs`, `strict`, no output), against the
/// declarations of the wasm module that wasm-bindgen and tsify wrote from the Rust types
/// into the bundle: a field, a method, an argument or an enum's string the Rust side does
/// not have fails here.
fn type_check() -> Result<()> {
    npm_install("web", "typescript/package.json")?;
    let tsc = Path::new("web/node_modules/.bin/tsc");
    crate::sh(&tsc.to_string_lossy(), &["-p", "web/tsconfig.json"])
}

/// The page's own tests, each against the page alone: dragging, teach and the envelope, then
/// the teach program, then the robot chooser on a 6- and a 7-joint arm.
const PAGE_TESTS: &[&str] = &[
    "tests/e2e/drag_teach.mjs",
    "tests/e2e/program.mjs",
    "tests/e2e/robots.mjs",
];

/// The page alone, served on a free port, under each of [`PAGE_TESTS`] (a fresh browser each).
fn page_e2e(dist: &Path) -> Result<()> {
    let served = serve(dist.to_path_buf(), "127.0.0.1:0")?;
    let url = format!("http://{}/", served.addr);
    for test in PAGE_TESTS {
        eprintln!("+ node {test} {url}");
        let status = Command::new("node")
            .arg(test)
            .arg(&url)
            .status()
            .context("starting node")?;
        if !status.success() {
            bail!("the end-to-end test {test} failed: {status}");
        }
    }
    drop(served);
    Ok(())
}

/// The page as a bridge's console: `dragteach serve` serves the bundle and the page drags
/// the bridge's (simulated) arm (`tests/e2e/bridge.mjs` starts it with `--no-rt` and stops
/// it). The binary is the one the native tests built (`cargo test` places it in
/// `target/debug/`); the same cargo command builds it when they have not run, so nothing is
/// compiled a second time with other features.
fn bridge_e2e(dist: &Path) -> Result<()> {
    let mut build = crate::NATIVE_TESTS.to_vec();
    build.push("--no-run");
    crate::sh("cargo", &build)?;
    let bin = target_dir().join("debug/dragteach");
    eprintln!(
        "+ node tests/e2e/bridge.mjs {} {}",
        bin.display(),
        dist.display()
    );
    let status = Command::new("node")
        .arg("tests/e2e/bridge.mjs")
        .arg(&bin)
        .arg(dist)
        .status()
        .context("starting node")?;
    if !status.success() {
        bail!("the bridge's end-to-end test failed: {status}");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::{Read, Write};

    fn get(addr: std::net::SocketAddr, path: &str) -> String {
        let mut stream = std::net::TcpStream::connect(addr).expect("connects");
        write!(
            stream,
            "GET {path} HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n"
        )
        .expect("sends");
        let mut reply = String::new();
        stream.read_to_string(&mut reply).expect("reads");
        reply
    }

    #[test]
    fn the_server_sends_files_with_their_type_and_nothing_outside_the_root() {
        let root = std::env::temp_dir().join(format!("xtask-serve-{}", std::process::id()));
        std::fs::create_dir_all(root.join("pkg")).expect("temp dir");
        std::fs::write(root.join("index.html"), "<p>hi</p>").expect("write");
        std::fs::write(root.join("pkg/m.wasm"), b"\0asm").expect("write");
        let served = serve(root.clone(), "127.0.0.1:0").expect("serves");
        let index = get(served.addr, "/");
        assert!(
            index.starts_with("HTTP/1.1 200") && index.contains("<p>hi</p>"),
            "{index}"
        );
        let wasm = get(served.addr, "/pkg/m.wasm");
        assert!(
            wasm.to_ascii_lowercase()
                .contains("content-type: application/wasm"),
            "{wasm}"
        );
        let outside = get(served.addr, "/../Cargo.toml");
        assert!(!outside.starts_with("HTTP/1.1 200"), "{outside}");
        drop(served);
        std::fs::remove_dir_all(root).ok();
    }
}
