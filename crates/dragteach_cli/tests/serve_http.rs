//! End-to-end tests of the HTTP side of `dragteach serve`: the web directory, the built-in
//! status page, paths that try to leave the directory.

#![allow(clippy::unwrap_used)] // a test fails loudly on a surprise

mod support;

use std::io::{Read, Write};
use std::net::TcpStream;

use support::Server;

/// A plain HTTP/1.1 GET; the status code and the whole response.
fn get(addr: &str, path: &str) -> (u16, String) {
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(support::WAIT)).unwrap();
    write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n"
    )
    .unwrap();
    let mut out = Vec::new();
    s.read_to_end(&mut out).unwrap();
    let text = String::from_utf8_lossy(&out).into_owned();
    let code = text
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or(0);
    (code, text)
}

#[test]
fn serves_the_web_directory_and_nothing_outside_it() {
    let root = std::env::temp_dir().join(format!("dragteach-web-{}", std::process::id()));
    let dist = root.join("dist");
    std::fs::create_dir_all(dist.join("pkg")).unwrap();
    std::fs::write(dist.join("index.html"), "<p>the page</p>").unwrap();
    std::fs::write(dist.join("pkg/app.wasm"), b"\0asm\x01\0\0\0").unwrap();
    std::fs::write(root.join("secret.txt"), "do not serve").unwrap();
    let dir = dist.to_str().unwrap().to_string();
    let server = Server::start(&["--web-dir", &dir, "--no-rt"]);

    let (code, page) = get(&server.addr, "/");
    assert_eq!(code, 200, "{page}");
    assert!(page.contains("the page"));
    let (code, wasm) = get(&server.addr, "/pkg/app.wasm");
    assert_eq!(code, 200);
    assert!(
        wasm.to_ascii_lowercase()
            .contains("content-type: application/wasm"),
        "{wasm}"
    );
    for path in [
        "/../secret.txt",
        "/pkg/../../secret.txt",
        "/%2e%2e/secret.txt",
        "/missing.js",
    ] {
        let (code, text) = get(&server.addr, path);
        assert!(code == 400 || code == 404, "{path}: {text}");
        assert!(!text.contains("do not serve"), "{path} leaked a file");
    }
    drop(server);
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn without_a_web_page_it_serves_a_status_page() {
    let server = Server::start(&["--no-rt"]);
    let (code, page) = get(&server.addr, "/");
    assert_eq!(code, 200);
    assert!(
        page.contains("dragteach bridge") && page.contains("/ws"),
        "{page}"
    );
    // A plain GET of /ws is not an upgrade.
    let (code, _) = get(&server.addr, "/ws");
    assert!((400..500).contains(&code), "{code}");
}

/// `--no-rt` says what it turned off, and is refused beside the options it replaces.
#[test]
fn no_rt_is_announced_and_excludes_the_real_time_options() {
    use std::io::BufRead;
    use std::process::{Command, Stdio};
    let mut child = Command::new(env!("CARGO_BIN_EXE_dragteach"))
        .args([
            "serve",
            "--listen",
            "127.0.0.1:0",
            "--token",
            "t",
            "--no-rt",
        ])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let out = std::io::BufReader::new(child.stdout.take().unwrap());
    let mut seen = Vec::new();
    for line in out.lines() {
        let line = line.unwrap();
        let listening = line.contains("listening on");
        seen.push(line);
        if listening {
            break;
        }
    }
    let _ = child.kill();
    let _ = child.wait();
    assert!(
        seen.iter().any(|l| l.contains("--no-rt: normal priority")),
        "{seen:#?}"
    );
    assert!(
        !seen
            .iter()
            .any(|l| l.contains("SCHED_FIFO") || l.contains("memory locked")),
        "{seen:#?}"
    );
    for clash in [["--rt-priority", "80"], ["--spin-us", "100"]] {
        let refused = Command::new(env!("CARGO_BIN_EXE_dragteach"))
            .args(["serve", "--no-rt"])
            .args(clash)
            .output()
            .unwrap();
        assert_eq!(refused.status.code(), Some(2), "{clash:?}");
        let why = String::from_utf8_lossy(&refused.stderr);
        assert!(why.contains("cannot be used with"), "{clash:?}: {why}");
    }
}

/// The robot's mesh files, found beside its URDF at start, are served by the names the URDF
/// gives them; any other name, one that tries the file system included, is not found.
#[test]
fn serves_the_robots_mesh_files_by_their_names_and_nothing_else() {
    let root = std::env::temp_dir().join(format!("dragteach-mesh-{}", std::process::id()));
    std::fs::create_dir_all(root.join("arm/urdf")).unwrap();
    std::fs::create_dir_all(root.join("arm/meshes")).unwrap();
    let stl = "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 0.1 0 0\n\
               vertex 0 0.1 0\nendloop\nendfacet\nendsolid t\n";
    std::fs::write(root.join("arm/meshes/link.stl"), stl).unwrap();
    std::fs::write(root.join("secret.txt"), "do not serve").unwrap();
    let text = include_str!("../../../assets/robots/schunk_6dof.urdf");
    let urdf = text.replacen(
        "<sphere radius=\"0.02\"/>",
        "<mesh filename=\"package://arm/meshes/link.stl\"/>",
        1,
    );
    assert_ne!(urdf, text, "the edit took");
    let path = root.join("arm/urdf/arm.urdf");
    std::fs::write(&path, &urdf).unwrap();
    let robot = path.to_str().unwrap().to_string();
    let server = Server::start(&["--robot", &robot, "--no-rt"]);

    let (code, reply) = get(
        &server.addr,
        "/robot/mesh?file=package://arm/meshes/link.stl",
    );
    assert_eq!(code, 200, "{reply}");
    assert!(
        reply
            .to_ascii_lowercase()
            .contains("content-type: model/stl"),
        "{reply}"
    );
    assert!(reply.ends_with(stl), "{reply}");
    for path in [
        "/robot/mesh?file=package://arm/meshes/gone.stl",
        "/robot/mesh?file=../../secret.txt",
        "/robot/mesh?file=/etc/passwd",
    ] {
        let (code, text) = get(&server.addr, path);
        assert_eq!(code, 404, "{path}: {text}");
        assert!(!text.contains("do not serve"));
    }
    let (code, _) = get(&server.addr, "/robot/mesh");
    assert_eq!(code, 400);
    let _ = std::fs::remove_dir_all(&root);
}
