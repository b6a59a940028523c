//! Every session as MCAP, and the same messages to a live Foxglove view: the arm's state at
//! the loop's full rate and its audit trail (every command received, who sent it and whether
//! it was carried out, every fault with its cause, every parameter change, every handover).
//!
//! The control loop hands a copy of its state each tick to [`TickQueue::push`]: a bounded
//! channel's `try_send`, no allocation, no lock, no wait; a full queue drops the copy and
//! counts it. The async side hands audit entries to [`AuditQueue::push`] the same way. One
//! thread, `record`, turns them into messages ([`topics`]) and writes them to the files
//! ([`files`]) and to the live view. A write that fails (a full disk) stops the recording
//! with a clear fault, said on stderr, in the audit trail of the live view and at the end;
//! the loop never waits for the disk.

pub mod files;
pub mod topics;

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError, sync_channel};
use std::thread::JoinHandle;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use dragteach_protocol::ClientId;
use serde::Serialize;

use self::files::{McapFiles, Target};
use self::topics::{Encoder, Topic};
use crate::serve::control_loop::Snapshot;

/// Copies of the loop's state the queue holds: four seconds at 1 kHz.
pub const TICK_QUEUE: usize = 4096;
/// Audit entries the queue holds.
pub const AUDIT_QUEUE: usize = 1024;

/// Why recording (or the live view) failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RecordError {
    /// Reading or writing a file (a full disk says so here).
    #[error("writing {}: {source}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The OS's word.
        #[source]
        source: std::io::Error,
    },
    /// The MCAP writer refused.
    #[error("writing {}: {why}", path.display())]
    Mcap {
        /// The file.
        path: PathBuf,
        /// The writer's word.
        why: String,
    },
    /// A message written with no file open.
    #[error("no MCAP file is open")]
    NotOpen,
    /// A well-known schema missing from the `foxglove` crate.
    #[error("no schema for {topic}")]
    Schema {
        /// The channel.
        topic: &'static str,
    },
    /// A message that would not encode.
    #[error("encoding a message on {topic}: {why}")]
    Encode {
        /// The channel.
        topic: &'static str,
        /// The encoder's word.
        why: String,
    },
    /// The robot's URDF, as read back for its links.
    #[error("the robot's URDF: {why}")]
    Urdf {
        /// What was wrong.
        why: String,
    },
    /// The Foxglove server would not start.
    #[error("the Foxglove server: {why}")]
    Foxglove {
        /// Its word.
        why: String,
    },
    /// The recording thread would not start.
    #[error("starting the recording thread: {0}")]
    Thread(#[source] std::io::Error),
}

/// What an audit entry records.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum AuditKind {
    /// A message from a client: carried out or refused, and why.
    Command,
    /// The parameters in force changed (the new set in `detail`).
    Params,
    /// Control of the arm taken or given up.
    Control,
    /// A fault raised or cleared, with its cause.
    Fault,
    /// The arm's mode changed.
    Mode,
    /// The recording itself: a file started, a write that failed.
    Recording,
}

/// One entry of the audit trail.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AuditEntry {
    /// Bridge time, s.
    pub t_s: f64,
    /// What it records.
    pub kind: AuditKind,
    /// The connection it came from, if a client's.
    pub client: Option<ClientId>,
    /// The message's type, the fault's or mode's name, `take` or `release`, …
    pub what: String,
    /// A command carried out (`true`) or refused (`false`); `None` for what is no command.
    pub accepted: Option<bool>,
    /// Why it was refused, or what a fault means.
    pub why: Option<String>,
    /// The message, the parameters, …
    pub detail: Option<serde_json::Value>,
}

/// The loop's end of the recording: a bounded queue of state copies.
#[derive(Debug, Clone)]
pub struct TickQueue {
    tx: SyncSender<Snapshot>,
    dropped: Arc<AtomicU64>,
}

impl TickQueue {
    /// Queues a copy without waiting or allocating; when the queue is full (the writer is
    /// behind) the copy is dropped and counted. Whether it was queued.
    pub fn push(&self, snap: Snapshot) -> bool {
        match self.tx.try_send(snap) {
            Ok(()) => true,
            Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => {
                self.dropped.fetch_add(1, Ordering::Relaxed);
                false
            }
        }
    }

    /// Copies dropped so far.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// The drop counter, for the writer (which must hold no sender of its own queue).
    pub fn counter(&self) -> Arc<AtomicU64> {
        self.dropped.clone()
    }
}

/// The async side's end of the audit trail.
#[derive(Debug, Clone)]
pub struct AuditQueue {
    tx: SyncSender<AuditEntry>,
    dropped: Arc<AtomicU64>,
}

impl AuditQueue {
    /// Queues an entry without waiting; a full queue drops and counts it.
    pub fn push(&self, entry: AuditEntry) {
        if self.tx.try_send(entry).is_err() {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Entries dropped so far.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// The drop counter, for the writer.
    pub fn counter(&self) -> Arc<AtomicU64> {
        self.dropped.clone()
    }
}

/// A bounded queue of state copies of `capacity`, and the receiving end.
pub fn tick_queue(capacity: usize) -> (TickQueue, Receiver<Snapshot>) {
    let (tx, rx) = sync_channel(capacity);
    (
        TickQueue {
            tx,
            dropped: Arc::new(AtomicU64::new(0)),
        },
        rx,
    )
}

/// A bounded queue of audit entries, and the receiving end.
pub fn audit_queue(capacity: usize) -> (AuditQueue, Receiver<AuditEntry>) {
    let (tx, rx) = sync_channel(capacity);
    (
        AuditQueue {
            tx,
            dropped: Arc::new(AtomicU64::new(0)),
        },
        rx,
    )
}

/// Where a session's files go and when they rotate.
#[derive(Debug, Clone)]
pub struct RecordOptions {
    /// The folder.
    pub dir: PathBuf,
    /// A file that reaches this size is ended and the next begun.
    pub max_file_bytes: u64,
    /// A file that covers this long is ended and the next begun, s.
    pub max_file_s: f64,
}

/// Where the messages go besides the files: the live Foxglove view (see
/// `crate::serve::foxglove`), a Zenoh network (`crate::serve::zenoh`, the `zenoh` feature).
pub trait LiveSink: Send {
    /// Whether the state copy at bridge time `t_s` goes to the live view (it may take fewer
    /// than the files).
    fn wants(&mut self, t_s: f64) -> bool;
    /// One message on `topic` at `log_time_ns`.
    fn log(&mut self, topic: Topic, log_time_ns: u64, data: &[u8]);
    /// The state copy itself, after its messages, when [`LiveSink::wants`] took it (for a
    /// sink that encodes messages of its own).
    fn state(&mut self, _snap: &Snapshot, _log_time_ns: u64) {}
    /// Once a second: what a viewer connecting late must still get (the URDF).
    fn refresh(&mut self, log_time_ns: u64, robot_description: &[u8]);
}

/// What the recording thread reports at its end.
#[derive(Debug, Clone, Default)]
pub struct RecordSummary {
    /// The files written.
    pub files: Vec<PathBuf>,
    /// State copies written.
    pub ticks: u64,
    /// State copies the loop dropped (the queue was full).
    pub dropped: u64,
    /// Audit entries written.
    pub audit: u64,
    /// Bytes of the files.
    pub bytes: u64,
    /// The write that failed, if one did.
    pub fault: Option<String>,
}

/// The running recording thread.
pub struct Recorder {
    thread: JoinHandle<RecordSummary>,
    /// Set when a write failed (the files stopped; the live view goes on).
    pub faulted: Arc<AtomicBool>,
}

impl Recorder {
    /// Waits for the thread: it ends when every sender of state copies is gone (the loop
    /// has ended), after writing the audit entries waiting and ending the open file.
    pub fn join(self) -> RecordSummary {
        self.thread.join().unwrap_or_default()
    }
}

/// Nanoseconds since the Unix epoch now.
pub fn unix_now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// A session's name from its start: `dragteach-YYYYMMDD-HHMMSS` (UTC).
pub fn session_name(unix_ns: u64) -> String {
    let secs = unix_ns / 1_000_000_000;
    let (days, rem) = ((secs / 86_400) as i64, secs % 86_400);
    // Howard Hinnant's civil_from_days.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "dragteach-{y:04}{m:02}{d:02}-{:02}{:02}{:02}",
        rem / 3600,
        rem / 60 % 60,
        rem % 60
    )
}

/// What the thread is started with.
pub struct RecordStart {
    /// The encoder (robot, clock).
    pub encoder: Encoder,
    /// The files, if recording.
    pub files: Option<McapFiles>,
    /// The live views, if any.
    pub live: Vec<Box<dyn LiveSink>>,
    /// State copies; the thread ends when every sender is gone.
    pub ticks: Receiver<Snapshot>,
    /// Their queue's drop counter ([`TickQueue::counter`]).
    pub ticks_dropped: Arc<AtomicU64>,
    /// Audit entries.
    pub audit: Receiver<AuditEntry>,
    /// Their queue's drop counter ([`AuditQueue::counter`]).
    pub audit_dropped: Arc<AtomicU64>,
    /// Entries written at the start of every file (the parameters in force, …); an entry of
    /// kind `params` that comes later replaces the one there.
    pub preamble: Vec<AuditEntry>,
}

/// The files of a session in `options.dir`, rotating, named from the session's start.
pub fn session_files(
    options: &RecordOptions,
    start_unix_ns: u64,
) -> Result<McapFiles, RecordError> {
    Ok(McapFiles::new(
        Target::Rotating {
            dir: options.dir.clone(),
            prefix: session_name(start_unix_ns),
            max_bytes: options.max_file_bytes,
            max_s: options.max_file_s,
        },
        topics::channel_specs()?,
    ))
}

/// Starts the `record` thread.
pub fn spawn(start: RecordStart) -> Result<Recorder, RecordError> {
    let faulted = Arc::new(AtomicBool::new(false));
    let flag = faulted.clone();
    let thread = std::thread::Builder::new()
        .name("record".into())
        .spawn(move || Writer::new(start, flag).run())
        .map_err(RecordError::Thread)?;
    Ok(Recorder { thread, faulted })
}

/// The thread's state.
struct Writer {
    start: RecordStart,
    faulted: Arc<AtomicBool>,
    summary: RecordSummary,
    last_t_s: f64,
    next_flush: Instant,
    next_refresh_s: f64,
    /// Which live view took the state copy of this tick (one flag a view, kept to allocate
    /// nothing per tick).
    live_wants: Vec<bool>,
}

impl Writer {
    fn new(start: RecordStart, faulted: Arc<AtomicBool>) -> Self {
        Self {
            start,
            faulted,
            summary: RecordSummary::default(),
            last_t_s: 0.0,
            next_flush: Instant::now(),
            next_refresh_s: f64::NEG_INFINITY,
            live_wants: Vec::new(),
        }
    }

    fn run(mut self) -> RecordSummary {
        let mut ticks_open = true;
        while ticks_open {
            match self.start.ticks.recv_timeout(Duration::from_millis(20)) {
                Ok(snap) => {
                    self.tick(&snap);
                    // Whatever else waits, up to a batch, before looking at the audit queue.
                    for _ in 0..256 {
                        match self.start.ticks.try_recv() {
                            Ok(snap) => self.tick(&snap),
                            Err(_) => break,
                        }
                    }
                }
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => ticks_open = false,
            }
            while let Ok(entry) = self.start.audit.try_recv() {
                self.audit(&entry);
            }
            if Instant::now() >= self.next_flush {
                self.next_flush = Instant::now() + Duration::from_secs(1);
                if let Some(files) = &mut self.start.files
                    && let Err(e) = files.flush()
                {
                    self.fail(&e);
                }
            }
        }
        if let Some(Err(e)) = self.start.files.as_mut().map(McapFiles::finish) {
            self.fail(&e);
        }
        if let Some(files) = &self.start.files {
            self.summary.files = files.paths.clone();
        }
        self.summary.dropped = self.start.ticks_dropped.load(Ordering::Relaxed);
        self.summary.bytes = self
            .summary
            .files
            .iter()
            .filter_map(|p| p.metadata().ok())
            .map(|m| m.len())
            .sum();
        self.summary
    }

    /// Opens the next file when one is due, with the robot and the preamble at its start.
    fn rotate(&mut self, t_s: f64) -> Result<(), RecordError> {
        let Some(files) = &mut self.start.files else {
            return Ok(());
        };
        if !files.needs_new_file(t_s)? {
            return Ok(());
        }
        let path = files.start_file(t_s)?.display().to_string();
        let ns = self.start.encoder.unix_ns(t_s);
        files.write(
            Topic::RobotDescription,
            ns,
            &self.start.encoder.robot_description(),
        )?;
        for entry in &self.start.preamble {
            files.write(Topic::Audit, ns, &Encoder::audit(entry))?;
        }
        eprintln!("dragteach: recording to {path}");
        Ok(())
    }

    fn tick(&mut self, snap: &Snapshot) {
        self.last_t_s = snap.t_s;
        if let Err(e) = self.rotate(snap.t_s) {
            self.fail(&e);
        }
        let dropped = (
            self.start.ticks_dropped.load(Ordering::Relaxed),
            self.start.audit_dropped.load(Ordering::Relaxed),
        );
        let ns = self.start.encoder.unix_ns(snap.t_s);
        self.live_wants.clear();
        for l in &mut self.start.live {
            self.live_wants.push(l.wants(snap.t_s));
        }
        let (encoder, files, live, live_wants) = (
            &mut self.start.encoder,
            &mut self.start.files,
            &mut self.start.live,
            &self.live_wants,
        );
        let mut failed = None;
        let mut audit = 0;
        let encoded = encoder.tick(snap, dropped, |topic, data| {
            if topic == Topic::Audit {
                audit += 1;
            }
            if let Some(f) = files.as_mut()
                && failed.is_none()
                && let Err(e) = f.write(topic, ns, data)
            {
                failed = Some(e);
            }
            for (l, wants) in live.iter_mut().zip(live_wants) {
                if *wants || topic == Topic::Audit {
                    l.log(topic, ns, data);
                }
            }
        });
        for (l, wants) in self.start.live.iter_mut().zip(&self.live_wants) {
            if *wants {
                l.state(snap, ns);
            }
        }
        self.summary.ticks += 1;
        self.summary.audit += audit;
        if let Some(e) = failed.or(encoded.err()) {
            self.fail(&e);
        }
        if snap.t_s >= self.next_refresh_s {
            self.next_refresh_s = snap.t_s + 1.0;
            if !self.start.live.is_empty() {
                let description = self.start.encoder.robot_description();
                for l in &mut self.start.live {
                    l.refresh(ns, &description);
                }
            }
        }
    }

    fn audit(&mut self, entry: &AuditEntry) {
        if entry.kind == AuditKind::Params {
            self.start.preamble.retain(|e| e.kind != AuditKind::Params);
            self.start.preamble.push(entry.clone());
        }
        let t_s = entry.t_s.max(self.last_t_s);
        if let Err(e) = self.rotate(t_s) {
            self.fail(&e);
        }
        let ns = self.start.encoder.unix_ns(entry.t_s);
        let data = Encoder::audit(entry);
        if let Some(f) = &mut self.start.files
            && let Err(e) = f.write(Topic::Audit, ns, &data)
        {
            self.fail(&e);
        }
        for l in &mut self.start.live {
            l.log(Topic::Audit, ns, &data);
        }
        self.summary.audit += 1;
    }

    /// A write failed: the files stop (the live view goes on), said once, clearly.
    fn fail(&mut self, e: &RecordError) {
        let Some(files) = &mut self.start.files else {
            return;
        };
        let what = format!("recording stopped: {e}");
        eprintln!("dragteach: FAULT: {what}");
        files.abandon();
        self.summary.files = files.paths.clone();
        self.start.files = None;
        self.faulted.store(true, Ordering::Relaxed);
        self.summary.fault = Some(what.clone());
        if !self.start.live.is_empty() {
            let entry = AuditEntry {
                t_s: self.last_t_s,
                kind: AuditKind::Recording,
                client: None,
                what: "fault".to_owned(),
                accepted: None,
                why: Some(what),
                detail: None,
            };
            let data = Encoder::audit(&entry);
            let ns = self.start.encoder.unix_ns(self.last_t_s);
            for l in &mut self.start.live {
                l.log(Topic::Audit, ns, &data);
            }
        }
    }
}

#[cfg(test)]
mod tests;

/// A recording written on the caller's thread into one file: a simulation's, which has no
/// loop to keep in time (`dragteach sim --mcap`). The same channels as a session's.
pub struct FileRecording {
    encoder: Encoder,
    files: McapFiles,
}

impl FileRecording {
    /// Creates `path` with the robot's URDF and the parameters `params` at its start.
    pub fn create(
        path: &std::path::Path,
        robot: &dragteach_core::Robot,
        params: &dragteach_core::AdmittanceParams,
        start_unix_ns: u64,
    ) -> Result<Self, RecordError> {
        let encoder = Encoder::new(robot, start_unix_ns)?;
        let mut files = McapFiles::new(Target::File(path.to_owned()), topics::channel_specs()?);
        files.start_file(0.0)?;
        let ns = encoder.unix_ns(0.0);
        files.write(Topic::RobotDescription, ns, &encoder.robot_description())?;
        let entry = AuditEntry {
            t_s: 0.0,
            kind: AuditKind::Params,
            client: None,
            what: "start".to_owned(),
            accepted: None,
            why: None,
            detail: serde_json::to_value(dragteach_protocol::Params::from(params.clone())).ok(),
        };
        files.write(Topic::Audit, ns, &Encoder::audit(&entry))?;
        Ok(Self { encoder, files })
    }

    /// Writes one state copy's messages.
    pub fn tick(&mut self, snap: &Snapshot) -> Result<(), RecordError> {
        let ns = self.encoder.unix_ns(snap.t_s);
        let files = &mut self.files;
        let mut failed = None;
        self.encoder.tick(snap, (0, 0), |topic, data| {
            if failed.is_none()
                && let Err(e) = files.write(topic, ns, data)
            {
                failed = Some(e);
            }
        })?;
        failed.map_or(Ok(()), Err)
    }

    /// Ends the file (its summary and footer).
    pub fn finish(mut self) -> Result<(), RecordError> {
        self.files.finish()
    }
}

/// The state copy of a loop without devices (a simulation): the controller's output on the
/// measured joints `q`, under the force `force_n`, in the Guiding, Moving or E-stopped mode
/// the controller reports.
pub fn simulated_snapshot(
    t_s: f64,
    out: &dragteach_core::ControlOutput,
    q: &dragteach_core::JointVector,
    dof: usize,
) -> Snapshot {
    Snapshot::of_output(t_s, out, q, dof)
}
