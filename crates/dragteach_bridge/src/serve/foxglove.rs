//! The live view in Foxglove: the Foxglove SDK's WebSocket server (`foxglove.sdk.v1`) with
//! the channels of [`crate::record::topics`], behind a gate that applies `/ws`'s rules.
//!
//! The SDK's server has no hook for a token or a Host check, so it listens on an ephemeral
//! loopback port and the gate listens where `--foxglove` says: it reads each connection's
//! HTTP upgrade request, refuses it as `/ws` would (on loopback a Host that is not a
//! loopback name, an Origin not allowed; off loopback a missing or wrong token), and passes
//! what it lets in through to the SDK's server unchanged. Observation only: the server
//! offers no client publishing, parameters or services, so nothing from Foxglove reaches the
//! control loop.

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use axum::http::{HeaderMap, HeaderName, HeaderValue, StatusCode};
use foxglove::{ChannelBuilder, Context, PartialMetadata, RawChannel, Schema};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};

use super::App;
use super::http::{Access, access, check_origin_on, token_matches};
use crate::Error;
use crate::record::topics::{Topic, channel_specs};
use crate::record::{LiveSink, RecordError};

/// The largest upgrade request the gate reads.
const MAX_REQUEST_BYTES: usize = 16 * 1024;

/// The live channels, logged by the recording thread.
pub(crate) struct Live {
    channels: Vec<Arc<RawChannel>>,
    period_s: f64,
    next_s: f64,
}

impl Live {
    /// The channels in `context`; a state copy goes out every `period_s` of bridge time (by
    /// time, not ticks: a loaded machine that skips deadlines keeps the view's rate).
    pub fn new(context: &Arc<Context>, period_s: f64) -> Result<Self, RecordError> {
        let mut channels = Vec::new();
        for spec in channel_specs()? {
            let channel = ChannelBuilder::new(spec.topic)
                .schema(Schema::new(
                    spec.schema_name,
                    spec.schema_encoding,
                    spec.schema_data,
                ))
                .message_encoding(spec.message_encoding)
                .context(context)
                .build_raw()
                .map_err(|e| RecordError::Foxglove { why: e.to_string() })?;
            channels.push(channel);
        }
        Ok(Self {
            channels,
            period_s,
            next_s: f64::NEG_INFINITY,
        })
    }
}

impl LiveSink for Live {
    fn wants(&mut self, t_s: f64) -> bool {
        if t_s < self.next_s {
            return false;
        }
        // The next one period on, or now if the copies came further apart.
        self.next_s = (self.next_s + self.period_s).max(t_s);
        true
    }

    fn log(&mut self, topic: Topic, log_time_ns: u64, data: &[u8]) {
        self.channels[topic as usize].log_with_meta(
            data,
            PartialMetadata {
                log_time: Some(log_time_ns),
            },
        );
    }

    fn refresh(&mut self, log_time_ns: u64, robot_description: &[u8]) {
        self.log(Topic::RobotDescription, log_time_ns, robot_description);
    }
}

/// Starts the SDK's server on an ephemeral loopback port and the gate on `addr`; the
/// address the gate listens on.
pub(crate) async fn start(
    app: Arc<App>,
    addr: SocketAddr,
    context: Arc<Context>,
) -> Result<SocketAddr, Error> {
    let server = foxglove::WebSocketServer::new()
        .name(format!("dragteach {}", env!("CARGO_PKG_VERSION")))
        .context(&context)
        .bind("127.0.0.1", 0)
        .start()
        .await
        .map_err(|e| Error::Record(RecordError::Foxglove { why: e.to_string() }))?;
    let inner = SocketAddr::from(([127, 0, 0, 1], server.port()));
    let listener = TcpListener::bind(addr)
        .await
        .map_err(|source| Error::Listen { addr, source })?;
    let local = listener.local_addr().map_err(Error::LocalAddr)?;
    let loopback = addr.ip().is_loopback();
    tokio::spawn(async move {
        // Held for as long as the gate runs.
        let _server = server;
        while let Ok((stream, peer)) = listener.accept().await {
            let app = app.clone();
            tokio::spawn(async move {
                let _ = stream.set_nodelay(true);
                if let Err(why) = pass(&app, loopback, stream, inner).await {
                    eprintln!("dragteach: refused Foxglove connection from {peer}: {why}");
                }
            });
        }
    });
    Ok(local)
}

/// Reads the upgrade request, checks it, and joins the connection to the SDK's server.
async fn pass(
    app: &App,
    loopback: bool,
    mut stream: TcpStream,
    inner: SocketAddr,
) -> Result<(), String> {
    let mut head = Vec::with_capacity(1024);
    let mut buf = [0u8; 2048];
    let read = tokio::time::timeout(Duration::from_secs(10), async {
        loop {
            let n = stream.read(&mut buf).await.map_err(|e| e.to_string())?;
            if n == 0 {
                return Err("closed before its request ended".to_string());
            }
            head.extend_from_slice(&buf[..n]);
            if head.windows(4).any(|w| w == b"\r\n\r\n") {
                return Ok(());
            }
            if head.len() > MAX_REQUEST_BYTES {
                return Err("request too large".to_string());
            }
        }
    })
    .await;
    match read {
        Ok(Ok(())) => {}
        Ok(Err(why)) => return Err(why),
        Err(_) => return Err("no request within 10 s".to_string()),
    }
    if let Err((status, why)) = check(&app.token, &app.allow_origins, loopback, &head) {
        let body = format!("{why}\n");
        let reply = format!(
            "HTTP/1.1 {} {}\r\nContent-Type: text/plain\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
            status.as_u16(),
            status.canonical_reason().unwrap_or(""),
            body.len()
        );
        let _ = stream.write_all(reply.as_bytes()).await;
        let _ = stream.shutdown().await;
        return Err(why);
    }
    let mut server = TcpStream::connect(inner)
        .await
        .map_err(|e| format!("the Foxglove server: {e}"))?;
    let _ = server.set_nodelay(true);
    server
        .write_all(&head)
        .await
        .map_err(|e| format!("the Foxglove server: {e}"))?;
    let _ = tokio::io::copy_bidirectional(&mut stream, &mut server).await;
    Ok(())
}

/// Why the request in `head` to a gate on loopback (or not) is refused, if it is: `/ws`'s
/// rules with its `token` and `allow_origins`.
fn check(
    token: &str,
    allow_origins: &[String],
    loopback: bool,
    head: &[u8],
) -> Result<(), (StatusCode, String)> {
    let mut headers = [httparse::EMPTY_HEADER; 64];
    let mut request = httparse::Request::new(&mut headers);
    let bad = |why: String| (StatusCode::BAD_REQUEST, why);
    match request.parse(head) {
        Ok(httparse::Status::Complete(_)) => {}
        Ok(httparse::Status::Partial) => return Err(bad("an incomplete request".into())),
        Err(e) => return Err(bad(format!("a malformed request ({e})"))),
    }
    let mut map = HeaderMap::new();
    for h in request.headers.iter() {
        if let (Ok(name), Ok(value)) = (
            HeaderName::from_bytes(h.name.as_bytes()),
            HeaderValue::from_bytes(h.value),
        ) {
            map.append(name, value);
        }
    }
    check_origin_on(loopback, allow_origins, &map)?;
    let path = request.path.unwrap_or("/");
    let query: Vec<(String, String)> = path
        .split_once('?')
        .map(|(_, q)| serde_urlencoded::from_str(q).unwrap_or_default())
        .unwrap_or_default();
    let given = query
        .iter()
        .find(|(k, _)| k == "token")
        .map(|(_, v)| v.as_str())
        .or_else(|| {
            map.get(axum::http::header::AUTHORIZATION)
                .and_then(|v| v.to_str().ok())
                .and_then(|v| v.strip_prefix("Bearer "))
                .map(str::trim)
        });
    let token_ok = given.is_some_and(|t| token_matches(t, token));
    if access(loopback, token_ok) == Access::Refused {
        return Err((
            StatusCode::UNAUTHORIZED,
            "a token is required (?token=… or Authorization: Bearer …)".into(),
        ));
    }
    Ok(())
}

/// The URL that opens the live view in Foxglove (the app's web address with the WebSocket
/// as its data source).
pub(crate) fn app_url(ws_url: &str) -> String {
    foxglove::AppUrl::new().with_websocket(ws_url).to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn request(path: &str, headers: &[&str]) -> Vec<u8> {
        let mut r = format!(
            "GET {path} HTTP/1.1\r\nConnection: Upgrade\r\nUpgrade: websocket\r\n\
             Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n"
        );
        for h in headers {
            r.push_str(h);
            r.push_str("\r\n");
        }
        r.push_str("\r\n");
        r.into_bytes()
    }

    fn status(r: Result<(), (StatusCode, String)>) -> Option<u16> {
        r.err().map(|(s, _)| s.as_u16())
    }

    #[test]
    fn the_gate_keeps_the_rules_of_ws() {
        let allowed = vec!["https://app.foxglove.dev".to_string()];
        let check = |loopback, head: Vec<u8>| status(check("t0k", &allowed, loopback, &head));
        // On loopback anyone on the machine may watch; a Host that is no loopback name
        // (a page that rebound its DNS) may not, nor an Origin not allowed.
        assert_eq!(check(true, request("/", &["Host: 127.0.0.1:8765"])), None);
        assert_eq!(
            check(true, request("/", &["Host: evil.example:8765"])),
            Some(403)
        );
        assert_eq!(
            check(
                true,
                request(
                    "/",
                    &["Host: localhost:8765", "Origin: https://evil.example"]
                )
            ),
            Some(403)
        );
        assert_eq!(
            check(
                true,
                request(
                    "/",
                    &["Host: localhost:8765", "Origin: https://app.foxglove.dev"]
                )
            ),
            None
        );
        // Elsewhere the token is required, in the query or as a bearer token.
        assert_eq!(
            check(false, request("/", &["Host: 10.0.0.5:8765"])),
            Some(401)
        );
        assert_eq!(
            check(false, request("/?token=wrong", &["Host: 10.0.0.5:8765"])),
            Some(401)
        );
        assert_eq!(
            check(false, request("/?token=t0k", &["Host: 10.0.0.5:8765"])),
            None
        );
        assert_eq!(
            check(
                false,
                request("/", &["Host: 10.0.0.5:8765", "Authorization: Bearer t0k"])
            ),
            None
        );
        assert_eq!(check(true, b"not http\r\n\r\n".to_vec()), Some(400));
    }
}
