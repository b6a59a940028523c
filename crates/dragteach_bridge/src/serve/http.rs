//! HTTP: the static web page (or a note on building it) and the WebSocket upgrade at `/ws`
//! with its checks: Origin, Host (on loopback), token.

use std::collections::HashMap;
use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::Ordering;

use axum::Router;
use axum::extract::ws::WebSocketUpgrade;
use axum::extract::{ConnectInfo, Query, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{Html, IntoResponse, Response};
use axum::routing::get;
use tower_http::services::ServeDir;
use tower_http::set_header::SetResponseHeader;

use super::App;
use super::connection;

/// The WebSocket frames larger than this close the connection (the protocol's own limits,
/// answered with an `error`, are lower: the largest is an `upload_recording`'s).
const MAX_FRAME_BYTES: usize = dragteach_protocol::MAX_RECORDING_MESSAGE_BYTES + (1 << 20);

/// `/ws`, the robot's mesh files (`/robot/mesh?file=NAME`), and the web page's files
/// (tower-http's `ServeDir`: paths that leave the directory are refused, MIME types by
/// extension, `index.html` for a directory), sent with `Cache-Control: no-cache` so a
/// rebuilt page is fetched afresh.
pub(crate) fn router(app: Arc<App>) -> Router {
    let router = Router::new()
        .route("/ws", get(ws_upgrade))
        .route("/robot/mesh", get(robot_mesh));
    let router = match &app.web_dir {
        Some(dir) => router.fallback_service(SetResponseHeader::overriding(
            ServeDir::new(dir),
            header::CACHE_CONTROL,
            HeaderValue::from_static("no-cache"),
        )),
        None => router
            .route("/", get(Html(STATUS_PAGE)))
            .route("/index.html", get(Html(STATUS_PAGE))),
    };
    router.with_state(app)
}

/// One of the robot's mesh files, by the name its description gives it (`?file=`). Only
/// those read at start are served (from memory): no name reaches the file system.
async fn robot_mesh(
    State(app): State<Arc<App>>,
    Query(query): Query<HashMap<String, String>>,
) -> Response {
    let Some(name) = query.get("file") else {
        return (
            StatusCode::BAD_REQUEST,
            "name the mesh: /robot/mesh?file=NAME",
        )
            .into_response();
    };
    let Some((_, bytes)) = app.mesh_files.iter().find(|(n, _)| n == name) else {
        return (
            StatusCode::NOT_FOUND,
            format!("the robot has no mesh file {name:?} here"),
        )
            .into_response();
    };
    let lower = name.to_ascii_lowercase();
    let kind = if lower.ends_with(".stl") {
        "model/stl"
    } else if lower.ends_with(".glb") {
        "model/gltf-binary"
    } else if lower.ends_with(".gltf") {
        "model/gltf+json"
    } else {
        "application/octet-stream"
    };
    (
        [
            (header::CONTENT_TYPE, HeaderValue::from_static(kind)),
            (header::CACHE_CONTROL, HeaderValue::from_static("no-cache")),
        ],
        bytes.clone(),
    )
        .into_response()
}

/// Compares in time independent of where the strings differ.
pub(crate) fn token_matches(given: &str, expected: &str) -> bool {
    let (a, b) = (given.as_bytes(), expected.as_bytes());
    let mut diff = a.len() ^ b.len();
    for (i, &x) in b.iter().enumerate() {
        diff |= usize::from(x ^ a.get(i).copied().unwrap_or(0));
    }
    diff == 0
}

pub(crate) fn given_token<'a>(
    query: &'a HashMap<String, String>,
    headers: &'a HeaderMap,
) -> Option<&'a str> {
    if let Some(t) = query.get("token") {
        return Some(t.as_str());
    }
    headers
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "))
        .map(str::trim)
}

/// The host name of a `Host` header, without the port.
fn host_name(host: &str) -> &str {
    if let Some(rest) = host.strip_prefix('[') {
        return rest.split(']').next().unwrap_or("");
    }
    host.split(':').next().unwrap_or("")
}

fn is_loopback_name(name: &str) -> bool {
    name == "localhost"
        || name
            .parse::<std::net::IpAddr>()
            .is_ok_and(|ip| ip.is_loopback())
}

/// Why a WebSocket upgrade is refused, if it is.
fn check_origin(app: &App, headers: &HeaderMap) -> Result<(), (StatusCode, String)> {
    check_origin_on(app.loopback, &app.allow_origins, headers)
}

/// Why an upgrade to a server listening on loopback (or not) is refused, if it is: on
/// loopback a Host that is not a loopback name; an Origin not its own nor in `allow_origins`.
pub(crate) fn check_origin_on(
    loopback: bool,
    allow_origins: &[String],
    headers: &HeaderMap,
) -> Result<(), (StatusCode, String)> {
    let host = headers
        .get(header::HOST)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("");
    if loopback && !is_loopback_name(host_name(host)) {
        return Err((
            StatusCode::FORBIDDEN,
            format!("Host {host:?} is not a loopback name"),
        ));
    }
    let Some(origin) = headers.get(header::ORIGIN) else {
        // Not a browser: programs are let in (the token still governs commands).
        return Ok(());
    };
    let origin = origin.to_str().unwrap_or("");
    let same = origin == format!("http://{host}") || origin == format!("https://{host}");
    if same || allow_origins.iter().any(|o| o == origin) {
        Ok(())
    } else {
        Err((
            StatusCode::FORBIDDEN,
            format!("Origin {origin:?} is not allowed (use --allow-origin)"),
        ))
    }
}

/// What a connection may do.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Access {
    /// Refused (HTTP 401).
    Refused,
    /// Receives state; every command gets `unauthorized`.
    Observe,
    /// May command (and take control).
    Command,
}

/// On loopback a connection without the token observes; elsewhere it is refused.
pub(crate) fn access(loopback: bool, token_ok: bool) -> Access {
    match (token_ok, loopback) {
        (true, _) => Access::Command,
        (false, true) => Access::Observe,
        (false, false) => Access::Refused,
    }
}

async fn ws_upgrade(
    State(app): State<Arc<App>>,
    ConnectInfo(peer): ConnectInfo<SocketAddr>,
    Query(query): Query<HashMap<String, String>>,
    headers: HeaderMap,
    ws: WebSocketUpgrade,
) -> Response {
    if let Err((status, why)) = check_origin(&app, &headers) {
        eprintln!("dragteach: refused WebSocket from {peer}: {why}");
        return (status, why).into_response();
    }
    let token_ok = given_token(&query, &headers).is_some_and(|t| token_matches(t, &app.token));
    let granted = access(app.loopback, token_ok);
    let authorized = granted == Access::Command;
    if granted == Access::Refused {
        return (
            StatusCode::UNAUTHORIZED,
            "a token is required (?token=… or Authorization: Bearer …)",
        )
            .into_response();
    }
    let id = app.next_client.fetch_add(1, Ordering::Relaxed);
    eprintln!(
        "dragteach: client {id} connected from {peer} ({})",
        if authorized { "with token" } else { "observer" }
    );
    ws.max_message_size(MAX_FRAME_BYTES)
        .max_frame_size(MAX_FRAME_BYTES)
        .on_upgrade(move |socket| connection::run(app, socket, id, authorized))
}

/// Shown at `/` when no web page has been built (no `--web-dir`, no `web/dist/`): how to get
/// the console. The page itself is the only browser client of the WebSocket.
const STATUS_PAGE: &str = r#"<!doctype html>
<html><head><meta charset="utf-8"><title>dragteach bridge</title>
<style>body{font:14px system-ui,sans-serif;margin:2em;max-width:40em}</style></head>
<body><h1>dragteach bridge</h1>
<p>The bridge runs, but the web page has not been built. Build it with
<code>cargo xtask run</code> (it lands in <code>web/dist/</code>) or give the bridge a built
page with <code>--web-dir DIR</code>, then open the URL the bridge printed at start.</p>
<p>The WebSocket is at <code>/ws</code> (the protocol: <code>docs/protocol.md</code>).
Ctrl-C where the bridge runs e-stops the arm and stops it.</p>
</body></html>
"#;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tokens_compare_exactly() {
        assert!(token_matches("abc", "abc"));
        assert!(!token_matches("abd", "abc"));
        assert!(!token_matches("ab", "abc"));
        assert!(!token_matches("abcd", "abc"));
        assert!(!token_matches("", "abc"));
    }

    #[test]
    fn only_loopback_lets_observers_in_without_the_token() {
        assert_eq!(access(true, true), Access::Command);
        assert_eq!(access(false, true), Access::Command);
        assert_eq!(access(true, false), Access::Observe);
        assert_eq!(access(false, false), Access::Refused);
    }

    #[test]
    fn host_names() {
        assert_eq!(host_name("127.0.0.1:8080"), "127.0.0.1");
        assert_eq!(host_name("[::1]:8080"), "::1");
        assert_eq!(host_name("localhost"), "localhost");
        assert!(is_loopback_name("::1"));
        assert!(is_loopback_name("127.0.0.2"));
        assert!(!is_loopback_name("evil.example"));
        assert!(!is_loopback_name("10.0.0.1"));
    }
}
