//! HTTP: the static web page (or a built-in status page) and the WebSocket upgrade at `/ws`
//! with its checks: Origin, Host (on loopback), token.

use std::collections::HashMap;
use std::net::SocketAddr;
use std::path::{Component, Path};
use std::sync::Arc;
use std::sync::atomic::Ordering;

use axum::Router;
use axum::extract::ws::WebSocketUpgrade;
use axum::extract::{ConnectInfo, Query, State};
use axum::http::{HeaderMap, StatusCode, Uri, header};
use axum::response::{Html, IntoResponse, Response};
use axum::routing::get;

use super::App;
use super::session;

/// The WebSocket frames larger than this close the connection (the protocol's own limit,
/// answered with an `error`, is far lower).
const MAX_FRAME_BYTES: usize = 1 << 20;

pub(crate) fn router(app: Arc<App>) -> Router {
    Router::new()
        .route("/ws", get(ws_upgrade))
        .fallback(static_file)
        .with_state(app)
}

/// Compares in time independent of where the strings differ.
fn token_matches(given: &str, expected: &str) -> bool {
    let (a, b) = (given.as_bytes(), expected.as_bytes());
    let mut diff = a.len() ^ b.len();
    for (i, &x) in b.iter().enumerate() {
        diff |= usize::from(x ^ a.get(i).copied().unwrap_or(0));
    }
    diff == 0
}

fn given_token<'a>(query: &'a HashMap<String, String>, headers: &'a HeaderMap) -> Option<&'a str> {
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
    let host = headers
        .get(header::HOST)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("");
    if app.loopback && !is_loopback_name(host_name(host)) {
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
    if same || app.allow_origins.iter().any(|o| o == origin) {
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
enum Access {
    /// Refused (HTTP 401).
    Refused,
    /// Receives state; every command gets `unauthorized`.
    Observe,
    /// May command (and take control).
    Command,
}

/// On loopback a connection without the token observes; elsewhere it is refused.
fn access(loopback: bool, token_ok: bool) -> Access {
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
        .on_upgrade(move |socket| session::run(app, socket, id, authorized))
}

fn content_type(path: &Path) -> &'static str {
    match path.extension().and_then(|e| e.to_str()).unwrap_or("") {
        "html" | "htm" => "text/html; charset=utf-8",
        "js" | "mjs" => "text/javascript; charset=utf-8",
        "css" => "text/css; charset=utf-8",
        "wasm" => "application/wasm",
        "json" => "application/json",
        "png" => "image/png",
        "svg" => "image/svg+xml",
        "ico" => "image/x-icon",
        "txt" => "text/plain; charset=utf-8",
        _ => "application/octet-stream",
    }
}

async fn static_file(State(app): State<Arc<App>>, uri: Uri) -> Response {
    let rel = uri.path().trim_start_matches('/');
    let Some(dir) = &app.web_dir else {
        return if rel.is_empty() || rel == "index.html" {
            Html(STATUS_PAGE).into_response()
        } else {
            (StatusCode::NOT_FOUND, "not found").into_response()
        };
    };
    let rel_path = Path::new(rel);
    if rel.contains('\\')
        || rel_path
            .components()
            .any(|c| !matches!(c, Component::Normal(_)))
    {
        return (StatusCode::BAD_REQUEST, "bad path").into_response();
    }
    let mut path = dir.join(rel_path);
    if rel.is_empty() || path.is_dir() {
        path = path.join("index.html");
    }
    match tokio::fs::read(&path).await {
        Ok(bytes) => (
            [
                (header::CONTENT_TYPE, content_type(&path)),
                (header::CACHE_CONTROL, "no-cache"),
            ],
            bytes,
        )
            .into_response(),
        Err(_) => (StatusCode::NOT_FOUND, "not found").into_response(),
    }
}

/// Shown when no web page has been built: the live state as text, and an e-stop.
const STATUS_PAGE: &str = r#"<!doctype html>
<html><head><meta charset="utf-8"><title>dragteach bridge</title>
<style>body{font:14px system-ui,sans-serif;margin:2em}pre{background:#f4f4f4;padding:1em}
button{font-size:1.4em;background:#c00;color:#fff;border:0;padding:.4em 1em}</style></head>
<body><h1>dragteach bridge</h1>
<p>The web page has not been built; this is the bridge's status. <span id="link">connecting…</span></p>
<button id="estop">EMERGENCY STOP</button> <button id="reset" style="background:#555">reset</button>
<pre id="state"></pre>
<script>
const token = new URLSearchParams(location.search).get("token");
const url = (location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/ws" +
  (token ? "?token=" + encodeURIComponent(token) : "");
const ws = new WebSocket(url);
const link = document.getElementById("link"), out = document.getElementById("state");
let last = 0;
ws.onopen = () => link.textContent = "connected";
ws.onclose = () => link.textContent = "disconnected";
ws.onmessage = (e) => {
  const m = JSON.parse(e.data);
  if (m.type === "hello") link.textContent = "connected, " + (m.control.you_control ? "in control" : "observing");
  if (m.type === "error") link.textContent = "error: " + m.message;
  if (m.type === "state" && performance.now() - last > 100) {
    last = performance.now();
    out.textContent = JSON.stringify(m, null, 1);
  }
};
document.getElementById("estop").onclick = () => ws.send('{"type":"estop"}');
document.getElementById("reset").onclick = () => ws.send('{"type":"reset"}');
</script></body></html>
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
