//! SLCAN over a serial port with the I/O off the control thread: a writer thread and a
//! reader thread, each behind a bounded channel. The control thread's [`CanTransport`]
//! calls only `try_send` and `try_recv` on those channels: they neither block nor allocate,
//! however slow the serial line or the adapter is. A full send queue refuses the frame (the
//! master reports it); a full receive queue drops the frame and counts it.
//!
//! The writer coalesces what is queued into one write (a control period's RPDOs and SYNC
//! go out together), and at the end, when the transport is dropped, writes what is left and
//! the adapter's close command `C`, then stops. The reader decodes the adapter's lines
//! (frames, OKs, BEL, malformed lines) and passes frames and errors on. An I/O error on
//! either side (the adapter unplugged) becomes [`Error::Io`] on the control thread.

use std::io::{ErrorKind, Read, Write};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, SyncSender, TryRecvError, TrySendError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use dragteach_canopen::slcan::{self, Bitrate, Decoder, Event};
use dragteach_canopen::{CanFrame, CanTransport, Error};

/// Frames the send queue holds: many control periods of six modules.
pub const SEND_QUEUE: usize = 256;
/// Frames (and errors) the receive queue holds.
pub const RECEIVE_QUEUE: usize = 1024;
/// How long the writer waits for its last bytes and the close at the end.
const CLOSE_WAIT: Duration = Duration::from_millis(500);

enum Outgoing {
    Frame(CanFrame),
    /// Write what is queued, then `C`, and stop.
    Close,
}

enum Incoming {
    Frame(CanFrame),
    Error(Error),
}

/// Counters the threads keep.
#[derive(Debug, Default)]
pub struct Counters {
    /// Frames dropped because the receive queue was full.
    pub dropped_frames: AtomicU64,
    /// OKs (CR, `z`) from the adapter.
    pub acks: AtomicU64,
    /// Bytes written.
    pub bytes_written: AtomicU64,
}

/// The threaded SLCAN transport.
pub struct ThreadedSlcan {
    out: SyncSender<Outgoing>,
    incoming: Receiver<Incoming>,
    writer: Option<JoinHandle<()>>,
    /// Says the writer has ended.
    writer_done: Receiver<()>,
    reader: Option<JoinHandle<()>>,
    stop: Arc<AtomicBool>,
    /// The writer's I/O failed.
    write_failed: Arc<AtomicBool>,
    /// What the threads counted.
    pub counters: Arc<Counters>,
}

impl std::fmt::Debug for ThreadedSlcan {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ThreadedSlcan")
            .field("counters", &self.counters)
            .finish_non_exhaustive()
    }
}

fn transient(kind: ErrorKind) -> bool {
    matches!(
        kind,
        ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::Interrupted
    )
}

impl ThreadedSlcan {
    /// Starts the threads on the two ends of a port (`reader` should time out within tens of
    /// milliseconds so that the thread sees the end) and queues the adapter's set-up: close,
    /// the bit rate, open. With `priority` > 0 both threads run under SCHED_FIFO at it
    /// (where the process may; else at normal priority).
    pub fn start<R, W>(
        reader: R,
        writer: W,
        bitrate: Bitrate,
        priority: u8,
    ) -> std::io::Result<Self>
    where
        R: Read + Send + 'static,
        W: Write + Send + 'static,
    {
        let (out_tx, out_rx) = mpsc::sync_channel(SEND_QUEUE);
        let (in_tx, in_rx) = mpsc::sync_channel(RECEIVE_QUEUE);
        let stop = Arc::new(AtomicBool::new(false));
        let write_failed = Arc::new(AtomicBool::new(false));
        let counters = Arc::new(Counters::default());
        let (writer_done_tx, writer_done) = mpsc::sync_channel(1);
        let writer = {
            let (stop, failed, counters) = (stop.clone(), write_failed.clone(), counters.clone());
            std::thread::Builder::new()
                .name("slcan-write".into())
                .spawn(move || {
                    raise(priority);
                    write_loop(writer, &out_rx, bitrate, &stop, &failed, &counters);
                    let _ = writer_done_tx.try_send(());
                })?
        };
        let reader = {
            let (stop, counters) = (stop.clone(), counters.clone());
            std::thread::Builder::new()
                .name("slcan-read".into())
                .spawn(move || {
                    raise(priority);
                    read_loop(reader, &in_tx, &stop, &counters);
                })?
        };
        Ok(Self {
            out: out_tx,
            incoming: in_rx,
            writer: Some(writer),
            writer_done,
            reader: Some(reader),
            stop,
            write_failed,
            counters,
        })
    }
}

fn raise(priority: u8) {
    // The control thread says whether real-time scheduling is to be had.
    if priority > 0 {
        let _ = crate::realtime::raise_priority(priority);
    }
}

fn write_loop(
    mut port: impl Write,
    queue: &Receiver<Outgoing>,
    bitrate: Bitrate,
    stop: &AtomicBool,
    failed: &AtomicBool,
    counters: &Counters,
) {
    let mut buf: Vec<u8> = Vec::with_capacity(SEND_QUEUE * slcan::MAX_ENCODED + 16);
    buf.extend_from_slice(slcan::CLOSE);
    buf.extend_from_slice(&bitrate.command());
    buf.extend_from_slice(slcan::OPEN);
    let mut closing = false;
    loop {
        if buf.is_empty() {
            match queue.recv_timeout(Duration::from_millis(100)) {
                Ok(m) => add(&mut buf, m, &mut closing),
                Err(RecvTimeoutError::Timeout) if stop.load(Ordering::Relaxed) => closing = true,
                Err(RecvTimeoutError::Timeout) => continue,
                Err(RecvTimeoutError::Disconnected) => closing = true,
            }
        }
        // Whatever else is queued goes in the same write.
        while !closing && buf.len() + slcan::MAX_ENCODED < buf.capacity() {
            match queue.try_recv() {
                Ok(m) => add(&mut buf, m, &mut closing),
                Err(TryRecvError::Empty) => break,
                Err(TryRecvError::Disconnected) => closing = true,
            }
        }
        if closing {
            buf.extend_from_slice(slcan::CLOSE);
        }
        let deadline = Instant::now() + CLOSE_WAIT;
        let mut written = 0;
        while written < buf.len() {
            match port.write(&buf[written..]) {
                Ok(0) => break,
                Ok(n) => written += n,
                // A line that takes nothing: wait for it, but only so long once stopping,
                // and never by spinning (this thread may run under real-time scheduling,
                // where a spin starves everything else on its core).
                Err(e)
                    if transient(e.kind())
                        && !(stop.load(Ordering::Relaxed) && Instant::now() > deadline) =>
                {
                    std::thread::sleep(Duration::from_micros(200));
                }
                Err(_) => {
                    failed.store(true, Ordering::Relaxed);
                    return;
                }
            }
        }
        let _ = port.flush();
        counters
            .bytes_written
            .fetch_add(written as u64, Ordering::Relaxed);
        buf.clear();
        if closing {
            return;
        }
    }
}

fn add(buf: &mut Vec<u8>, m: Outgoing, closing: &mut bool) {
    match m {
        Outgoing::Frame(f) => {
            let mut text = [0; slcan::MAX_ENCODED];
            let n = slcan::encode(&f, &mut text);
            buf.extend_from_slice(&text[..n]);
        }
        Outgoing::Close => *closing = true,
    }
}

fn read_loop(
    mut port: impl Read,
    queue: &SyncSender<Incoming>,
    stop: &AtomicBool,
    counters: &Counters,
) {
    let mut decoder = Decoder::new();
    let mut buf = [0u8; 1024];
    while !stop.load(Ordering::Relaxed) {
        let n = match port.read(&mut buf) {
            Ok(0) => {
                // Nothing (a closed far end reads as no bytes): wait rather than spin.
                std::thread::sleep(Duration::from_millis(1));
                continue;
            }
            Ok(n) => n,
            Err(e) if e.kind() == ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_micros(200));
                continue;
            }
            Err(e) if transient(e.kind()) => continue,
            Err(e) => {
                let _ = queue.try_send(Incoming::Error(Error::Io { kind: e.kind() }));
                return;
            }
        };
        decoder.feed(&buf[..n], |event| {
            let item = match event {
                Ok(Event::Frame(f)) => Incoming::Frame(f),
                Ok(Event::Ok) => {
                    counters.acks.fetch_add(1, Ordering::Relaxed);
                    return;
                }
                // Host commands echoed back would be odd; ignore them.
                Ok(Event::Open | Event::Close | Event::SetBitrate(_)) => return,
                Err(e) => Incoming::Error(e),
            };
            if queue.try_send(item).is_err() {
                counters.dropped_frames.fetch_add(1, Ordering::Relaxed);
            }
        });
    }
}

impl CanTransport for ThreadedSlcan {
    fn send(&mut self, frame: &CanFrame) -> Result<(), Error> {
        if self.write_failed.load(Ordering::Relaxed) {
            return Err(Error::Io {
                kind: ErrorKind::BrokenPipe,
            });
        }
        match self.out.try_send(Outgoing::Frame(*frame)) {
            Ok(()) => Ok(()),
            // The queue's frames as the bytes of SLCAN text they make.
            Err(TrySendError::Full(_)) => Err(Error::SendBufferFull {
                capacity: SEND_QUEUE * slcan::MAX_ENCODED,
            }),
            Err(TrySendError::Disconnected(_)) => Err(Error::Io {
                kind: ErrorKind::BrokenPipe,
            }),
        }
    }

    fn try_recv(&mut self) -> Result<Option<CanFrame>, Error> {
        match self.incoming.try_recv() {
            Ok(Incoming::Frame(f)) => Ok(Some(f)),
            Ok(Incoming::Error(e)) => Err(e),
            Err(TryRecvError::Empty) if self.write_failed.load(Ordering::Relaxed) => {
                Err(Error::Io {
                    kind: ErrorKind::BrokenPipe,
                })
            }
            Err(TryRecvError::Empty) => Ok(None),
            Err(TryRecvError::Disconnected) => Err(Error::Io {
                kind: ErrorKind::BrokenPipe,
            }),
        }
    }
}

impl Drop for ThreadedSlcan {
    fn drop(&mut self) {
        // The writer writes what is queued and `C`, then ends (within its wait where the
        // line takes nothing); the reader ends at its next timeout.
        self.stop.store(true, Ordering::Relaxed);
        let _ = self.out.try_send(Outgoing::Close);
        if let Some(w) = self.writer.take() {
            // A write(2) on a line that takes nothing may never return (the port is a
            // blocking descriptor): past its wait the writer is left to the process's end
            // rather than hanging whoever drops the transport.
            if self
                .writer_done
                .recv_timeout(CLOSE_WAIT + Duration::from_millis(500))
                .is_ok()
            {
                let _ = w.join();
            }
        }
        if let Some(r) = self.reader.take() {
            let _ = r.join();
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use serialport::{SerialPort, TTYPort};

    use super::*;

    /// The transport on one end of a pseudo-terminal, the adapter's end, and a handle that
    /// keeps the host's end open after the transport is gone (else what it wrote last is
    /// lost with it).
    fn pair() -> (ThreadedSlcan, TTYPort, TTYPort) {
        let (mut adapter, host) = TTYPort::pair().unwrap();
        adapter.set_timeout(Duration::from_millis(20)).unwrap();
        let mut reader = host.try_clone_native().unwrap();
        reader.set_timeout(Duration::from_millis(20)).unwrap();
        let keep = host.try_clone_native().unwrap();
        let t = ThreadedSlcan::start(reader, host, Bitrate::M1, 0).unwrap();
        (t, adapter, keep)
    }

    fn read_until(port: &mut TTYPort, want: usize) -> Vec<u8> {
        let mut got = Vec::new();
        let deadline = Instant::now() + Duration::from_secs(10);
        let mut buf = [0u8; 4096];
        while got.len() < want && Instant::now() < deadline {
            if let Ok(n) = port.read(&mut buf) {
                got.extend_from_slice(&buf[..n]);
            }
        }
        got
    }

    #[test]
    fn frames_go_out_as_slcan_and_the_close_comes_last() {
        let (mut t, mut adapter, _keep) = pair();
        t.send(&dragteach_canopen::cia301::nmt(
            dragteach_canopen::cia301::NmtCommand::Start,
            3,
        ))
        .unwrap();
        t.send(&dragteach_canopen::cia301::sync()).unwrap();
        let head = b"C\rS8\rO\rt00020103\rt0800\r";
        assert_eq!(read_until(&mut adapter, head.len()), head);
        // The adapter's answers: OKs, a frame, a malformed line, another frame.
        adapter
            .write_all(b"\r\r\rt1836370200E80300\rt18G\rt7051")
            .unwrap();
        adapter.write_all(b"05\r").unwrap();
        let mut got = Vec::new();
        let mut errors = Vec::new();
        let deadline = Instant::now() + Duration::from_secs(10);
        while got.len() < 2 && Instant::now() < deadline {
            match t.try_recv() {
                Ok(Some(f)) => got.push(f),
                Ok(None) => std::thread::sleep(Duration::from_millis(1)),
                Err(e) => errors.push(e),
            }
        }
        assert_eq!(
            got,
            [
                CanFrame::new(0x183, &[0x37, 0x02, 0x00, 0xE8, 0x03, 0x00]).unwrap(),
                CanFrame::new(0x705, &[0x05]).unwrap(),
            ]
        );
        assert!(
            matches!(errors[..], [Error::SlcanMalformed { .. }]),
            "{errors:?}"
        );
        assert_eq!(t.counters.acks.load(Ordering::Relaxed), 3);
        // Dropping it writes the close.
        drop(t);
        assert_eq!(read_until(&mut adapter, 2), b"C\r");
    }

    #[test]
    fn an_unplugged_adapter_is_an_io_error() {
        let (mut t, adapter, keep) = pair();
        drop(adapter);
        drop(keep);
        let deadline = Instant::now() + Duration::from_secs(10);
        let e = loop {
            match t.try_recv() {
                Err(e) => break e,
                Ok(_) if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(1)),
                Ok(_) => panic!("no error after the adapter went away"),
            }
        };
        assert!(matches!(e, Error::Io { .. }), "{e:?}");
    }

    #[test]
    fn a_stalled_line_never_blocks_the_caller() {
        // Nobody reads the adapter's end: the pty's buffer fills, the writer blocks, the
        // queue fills, and `send` refuses at once.
        let (mut t, _adapter, _keep) = pair();
        let f = CanFrame::new(0x203, &[0x0F, 0, 1, 2, 3, 4]).unwrap();
        let mut worst = Duration::ZERO;
        let mut refused = 0;
        for _ in 0..20_000 {
            let t0 = Instant::now();
            if t.send(&f).is_err() {
                refused += 1;
            }
            worst = worst.max(t0.elapsed());
        }
        assert!(refused > 0, "the queue never filled");
        assert!(worst < Duration::from_millis(20), "a send took {worst:?}");
        let t0 = Instant::now();
        drop(t);
        assert!(
            t0.elapsed() < Duration::from_secs(2),
            "the end waited {:?}",
            t0.elapsed()
        );
    }

    #[test]
    fn sending_and_receiving_allocate_nothing() {
        let (mut t, mut adapter, _keep) = pair();
        let f = CanFrame::new(0x203, &[0x0F, 0, 1, 2, 3, 4]).unwrap();
        // Warm up: the threads are running and have seen traffic.
        for _ in 0..50 {
            t.send(&f).unwrap();
        }
        let _ = read_until(&mut adapter, 50 * 18);
        adapter.write_all(b"t1836370200E80300\r").unwrap();
        std::thread::sleep(Duration::from_millis(50));
        let (mut sent, mut received) = (0, 0);
        let n = allocation_counter::measure(|| {
            for _ in 0..1_000 {
                if t.send(&f).is_ok() {
                    sent += 1;
                }
                while let Ok(Some(_)) = t.try_recv() {
                    received += 1;
                }
            }
        })
        .count_total;
        assert_eq!(n, 0, "allocations on the caller's thread");
        assert!(sent > 0 && received == 1, "{sent} {received}");
    }
}
