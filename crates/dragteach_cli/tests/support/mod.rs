//! Helpers for the end-to-end tests: the `dragteach serve` process, a paced serial sensor
//! emulator on a pseudo-terminal, and a WebSocket client.

#![allow(dead_code, clippy::unwrap_used)] // each test file uses part of this; tests may panic

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, mpsc};
use std::time::{Duration, Instant};

use dragteach_protocol::{BridgeState, ClientMessage, Hello, ServerMessage};
use futures_util::{SinkExt, StreamExt};
use serialport::{SerialPort, TTYPort};
use tokio::net::TcpStream;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::{self, Message};
use tokio_tungstenite::{MaybeTlsStream, WebSocketStream};

/// The token every test server uses.
pub const TOKEN: &str = "test-token-5f1c";

/// Generous: the machine running the tests may be loaded.
pub const WAIT: Duration = Duration::from_secs(20);

/// A running `dragteach serve`, killed on drop.
pub struct Server {
    pub child: Child,
    pub addr: String,
    pub stdout: mpsc::Receiver<String>,
}

impl Server {
    /// Starts the server on an ephemeral loopback port with [`TOKEN`] and `extra` arguments.
    pub fn start(extra: &[&str]) -> Self {
        let mut args = vec!["--token", TOKEN];
        args.extend_from_slice(extra);
        Self::start_with(&args)
    }

    /// Starts the server on an ephemeral loopback port with exactly these arguments (and
    /// `--no-record` unless they say where to record: a test writes no files beside the
    /// sources).
    pub fn start_with(extra: &[&str]) -> Self {
        let records = extra
            .iter()
            .any(|a| *a == "--record" || *a == "--no-record");
        let mut child = Command::new(env!("CARGO_BIN_EXE_dragteach"))
            .args(["serve", "--listen", "127.0.0.1:0"])
            .args(if records {
                &[][..]
            } else {
                &["--no-record"][..]
            })
            .args(extra)
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap();
        let out = child.stdout.take().unwrap();
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(out).lines() {
                let Ok(line) = line else { break };
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        let deadline = Instant::now() + WAIT;
        let addr = loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let line = rx
                .recv_timeout(left)
                .expect("the server did not say where it listens");
            if let Some(rest) = line.strip_prefix("dragteach serve: listening on http://") {
                break rest.trim_end_matches('/').to_string();
            }
        };
        Self {
            child,
            addr,
            stdout: rx,
        }
    }

    pub fn ws_url(&self, token: Option<&str>) -> String {
        match token {
            Some(t) => format!("ws://{}/ws?token={t}", self.addr),
            None => format!("ws://{}/ws", self.addr),
        }
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// What the emulated sensor sends.
#[derive(Debug, Clone, PartialEq)]
pub enum Emit {
    /// Well-formed lines with this force.
    Force([f64; 3]),
    /// Lines of noise.
    Garbage,
    /// Lines cut short, followed by a pause.
    Partial,
    /// Lines with a NaN.
    NaN,
    /// Lines far beyond the sensor's range.
    OutOfRange,
    /// Nothing.
    Silence,
}

/// An ASCII force sensor on the far end of a pseudo-terminal, pacing its bytes as a 9600
/// baud 8N1 line would (10 bits a byte, 1.042 ms).
pub struct SensorEmulator {
    pub path: String,
    pub emit: Arc<Mutex<Emit>>,
    pub bytes_sent: Arc<Mutex<u64>>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
    _slave: TTYPort,
}

/// A good line: 27 bytes with the newline.
pub fn line_of(f: [f64; 3]) -> String {
    format!("{:8.3},{:8.3},{:8.3}\n", f[0], f[1], f[2])
}

impl SensorEmulator {
    pub fn start(baud: u32, initial: Emit) -> Self {
        let (mut master, slave) = TTYPort::pair().unwrap();
        let path = slave.name().unwrap();
        let emit = Arc::new(Mutex::new(initial));
        let bytes_sent = Arc::new(Mutex::new(0u64));
        let stop = Arc::new(AtomicBool::new(false));
        let byte_time = Duration::from_secs_f64(10.0 / f64::from(baud));
        let thread = {
            let (emit, bytes_sent, stop) = (emit.clone(), bytes_sent.clone(), stop.clone());
            std::thread::spawn(move || {
                let mut next = Instant::now();
                let mut counter = 0u64;
                while !stop.load(Ordering::Relaxed) {
                    counter += 1;
                    let mode = emit.lock().unwrap().clone();
                    let (bytes, pause) = match mode {
                        Emit::Force(f) => (line_of(f).into_bytes(), Duration::ZERO),
                        Emit::Garbage => (
                            format!("#?!garbage {counter} ~~\n").into_bytes(),
                            Duration::ZERO,
                        ),
                        Emit::Partial => (b"  1.000,  2.0".to_vec(), Duration::from_millis(400)),
                        Emit::NaN => (b"   1.000,     NaN,   0.000\n".to_vec(), Duration::ZERO),
                        Emit::OutOfRange => {
                            (line_of([1.0e6, 0.0, 0.0]).into_bytes(), Duration::ZERO)
                        }
                        Emit::Silence => (Vec::new(), Duration::from_millis(10)),
                    };
                    for b in bytes {
                        next += byte_time;
                        let now = Instant::now();
                        if next > now {
                            std::thread::sleep(next - now);
                        } else if now - next > Duration::from_millis(2) {
                            // Far behind (a loaded machine): start the schedule again rather
                            // than burst faster than the wire.
                            next = now;
                        }
                        if master.write_all(&[b]).is_err() {
                            return;
                        }
                        *bytes_sent.lock().unwrap() += 1;
                    }
                    if !pause.is_zero() {
                        std::thread::sleep(pause);
                        next = Instant::now();
                    }
                }
                let _ = master.flush();
            })
        };
        Self {
            path,
            emit,
            bytes_sent,
            stop,
            thread: Some(thread),
            _slave: slave,
        }
    }

    pub fn set(&self, e: Emit) {
        *self.emit.lock().unwrap() = e;
    }
}

impl Drop for SensorEmulator {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// A WebSocket client that speaks the protocol.
pub struct Client {
    pub ws: WebSocketStream<MaybeTlsStream<TcpStream>>,
    pub hello: Hello,
    pub last_state: Option<BridgeState>,
}

impl Client {
    pub async fn connect(url: &str) -> Self {
        Self::connect_with(url, &[]).await.unwrap()
    }

    /// Connects with extra headers; the error of a refused upgrade.
    pub async fn connect_with(
        url: &str,
        headers: &[(&'static str, &str)],
    ) -> Result<Self, tungstenite::Error> {
        let mut request = url.into_client_request()?;
        for (k, v) in headers {
            request.headers_mut().insert(*k, v.parse().unwrap());
        }
        let (ws, _) = tokio::time::timeout(
            WAIT,
            tokio_tungstenite::connect_async_with_config(request, None, true),
        )
        .await
        .expect("connect timed out")?;
        let mut ws = ws;
        let hello = match read_message(&mut ws).await {
            ServerMessage::Hello(h) => *h,
            other => panic!("first message is not hello: {other:?}"),
        };
        Ok(Self {
            ws,
            hello,
            last_state: None,
        })
    }

    pub async fn send(&mut self, m: &ClientMessage) {
        self.send_text(&m.to_json()).await;
    }

    pub async fn send_text(&mut self, text: &str) {
        self.ws.send(Message::text(text)).await.unwrap();
    }

    /// The next protocol message.
    pub async fn next(&mut self) -> ServerMessage {
        let m = read_message(&mut self.ws).await;
        if let ServerMessage::State(s) = &m {
            self.last_state = Some((**s).clone());
        }
        m
    }

    /// The next message that is not a `state`.
    pub async fn next_reply(&mut self) -> ServerMessage {
        loop {
            let m = self.next().await;
            if !matches!(m, ServerMessage::State(_)) {
                return m;
            }
        }
    }

    /// The next `state`.
    pub async fn state(&mut self) -> BridgeState {
        loop {
            if let ServerMessage::State(s) = self.next().await {
                return *s;
            }
        }
    }

    /// Sends `keep` when it was last sent 50 ms ago or more (a deadman refresh).
    pub async fn keep_alive(&mut self, keep: Option<&ClientMessage>, last: &mut Option<Instant>) {
        if let Some(k) = keep
            && last.is_none_or(|t| t.elapsed() >= Duration::from_millis(50))
        {
            self.send(k).await;
            *last = Some(Instant::now());
        }
    }

    /// Reads states until `pred` holds, resending `keep` every 50 ms (a deadman refresh).
    pub async fn wait_state(
        &mut self,
        what: &str,
        keep: Option<&ClientMessage>,
        pred: impl Fn(&BridgeState) -> bool,
    ) -> BridgeState {
        let deadline = Instant::now() + WAIT;
        let mut last_keep = None;
        loop {
            self.keep_alive(keep, &mut last_keep).await;
            let s = self.state().await;
            if pred(&s) {
                return s;
            }
            assert!(
                Instant::now() < deadline,
                "timed out waiting for {what}; last state: {s:?}"
            );
        }
    }
}

impl Client {
    /// Reads states until `pred` holds and the measured tool point has stood still (within
    /// 0.1 mm) for 50 ms of bridge time, resending `keep` every 50 ms; the first state of that
    /// stillness. (The commanded velocity is zero as soon as the arm holds; the arm itself
    /// comes to rest on the joint acceleration limits.)
    pub async fn wait_still(
        &mut self,
        what: &str,
        keep: Option<&ClientMessage>,
        pred: impl Fn(&BridgeState) -> bool,
    ) -> BridgeState {
        let deadline = Instant::now() + WAIT;
        let mut last_keep = None;
        let mut still_since: Option<BridgeState> = None;
        loop {
            self.keep_alive(keep, &mut last_keep).await;
            let s = self.state().await;
            still_since = match still_since {
                Some(a) if pred(&s) && norm(sub(s.position_m, a.position_m)) < 1e-4 => {
                    if s.t_s - a.t_s >= 0.05 {
                        return a;
                    }
                    Some(a)
                }
                _ if pred(&s) => Some(s.clone()),
                _ => None,
            };
            assert!(
                Instant::now() < deadline,
                "timed out waiting for {what} at rest; last state: {s:?}"
            );
        }
    }
}

/// The next protocol message on a socket.
async fn read_message(ws: &mut WebSocketStream<MaybeTlsStream<TcpStream>>) -> ServerMessage {
    loop {
        let m = tokio::time::timeout(WAIT, ws.next())
            .await
            .expect("no message within the timeout")
            .expect("connection closed")
            .expect("WebSocket error");
        match m {
            Message::Text(t) => return ServerMessage::parse(t.as_str()).unwrap(),
            Message::Close(_) => panic!("server closed the connection"),
            _ => {}
        }
    }
}

/// Magnitude of a vector.
pub fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// `a - b`.
pub fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// Sends SIGINT (as Ctrl-C does) through the `kill` command.
pub fn interrupt(child: &Child) {
    let status = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
}

/// Modbus CRC-16 for the emulated slave's frames (the bridge's own comes from tokio-modbus;
/// this one is independent of it, so the test checks the wire format).
pub fn modbus_crc(bytes: &[u8]) -> u16 {
    crc::Crc::<u16>::new(&crc::CRC_16_MODBUS).checksum(bytes)
}

/// How the emulated Modbus slave answers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Slave {
    /// Three registers.
    Registers([i16; 3]),
    /// A response with a broken CRC.
    BadCrc,
    /// No answer.
    Mute,
}

/// A Modbus RTU slave (unit 1, holding registers from 0) on a pseudo-terminal, pacing both
/// the request it receives and its response at 9600 baud 8N1.
pub struct ModbusEmulator {
    pub path: String,
    pub mode: Arc<Mutex<Slave>>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
    _slave: TTYPort,
}

impl ModbusEmulator {
    pub fn start(initial: Slave) -> Self {
        let (mut master, slave) = TTYPort::pair().unwrap();
        master.set_timeout(Duration::from_millis(5)).unwrap();
        let path = slave.name().unwrap();
        let mode = Arc::new(Mutex::new(initial));
        let stop = Arc::new(AtomicBool::new(false));
        let byte_time = Duration::from_secs_f64(10.0 / 9600.0);
        let thread = {
            let (mode, stop) = (mode.clone(), stop.clone());
            std::thread::spawn(move || {
                let mut req = Vec::new();
                let mut buf = [0u8; 64];
                while !stop.load(Ordering::Relaxed) {
                    match std::io::Read::read(&mut master, &mut buf) {
                        Ok(n) => req.extend_from_slice(&buf[..n]),
                        Err(_) => continue,
                    }
                    if req.len() < 8 {
                        continue;
                    }
                    let frame: Vec<u8> = req.drain(..8).collect();
                    // The request took this long on the wire.
                    std::thread::sleep(byte_time * 8);
                    let crc = u16::from_le_bytes([frame[6], frame[7]]);
                    if frame[..2] != [1, 3] || modbus_crc(&frame[..6]) != crc {
                        continue;
                    }
                    let m = *mode.lock().unwrap();
                    let mut resp = vec![1u8, 3, 6];
                    let registers = match m {
                        Slave::Mute => continue,
                        Slave::Registers(r) => r,
                        Slave::BadCrc => [7, 7, 7],
                    };
                    for v in registers {
                        resp.extend(v.to_be_bytes());
                    }
                    let mut crc = modbus_crc(&resp);
                    if m == Slave::BadCrc {
                        crc ^= 0x5555;
                    }
                    resp.extend(crc.to_le_bytes());
                    std::thread::sleep(byte_time * 4); // turnaround, 3.5 characters
                    for b in resp {
                        std::thread::sleep(byte_time);
                        if master.write_all(&[b]).is_err() {
                            return;
                        }
                    }
                }
            })
        };
        Self {
            path,
            mode,
            stop,
            thread: Some(thread),
            _slave: slave,
        }
    }

    pub fn set(&self, m: Slave) {
        *self.mode.lock().unwrap() = m;
    }
}

impl Drop for ModbusEmulator {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// A scratch directory for one test's files, emptied.
pub fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("dragteach-serve-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// The one `.mcap` file in `dir`.
pub fn only_file(dir: &Path) -> PathBuf {
    let files: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    assert_eq!(files.len(), 1, "{files:?}");
    files[0].clone()
}

/// The messages of an MCAP file as (topic, JSON or `null` for protobuf), up to the first
/// record that does not read (a file cut short), and whether one did not.
pub fn messages(bytes: &[u8]) -> (Vec<(String, serde_json::Value)>, bool) {
    let mut out = Vec::new();
    for m in mcap::MessageStream::new(bytes).unwrap() {
        let Ok(m) = m else {
            return (out, true);
        };
        let json = if m.channel.message_encoding == "json" {
            serde_json::from_slice(&m.data).unwrap()
        } else {
            serde_json::Value::Null
        };
        out.push((m.channel.topic.clone(), json));
    }
    (out, false)
}
