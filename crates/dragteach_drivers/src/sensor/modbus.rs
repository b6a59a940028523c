//! A force transmitter that speaks Modbus RTU: function 0x03 reads three consecutive signed
//! 16-bit holding registers (x, y, z) from `register`, each times `scale` newtons (the
//! calibration's per-axis scale, default 1); with `axes=6`, six (force x, y, z, then torque
//! x, y, z, the torque times `torque_scale` newton-metres).
//!
//! Spec: `modbus:PATH?baud=9600&unit=1&register=0&scale=0.01&gap_ms=20&axes=3`. A response is
//! complete at its expected length; silence of `gap_ms` inside one makes it a partial frame.
//!
//! The Modbus master is `tokio-modbus` (RTU client) on a `tokio-serial` port, run as a task
//! on the bridge's tokio runtime (the port registers with that runtime's reactor). The sensor
//! trait is blocking and is read on the sensor thread: each `read_frame` asks the task for
//! one request and waits for its answer, so requests go out one at a time, as the sensor
//! thread reads; every request is bounded by `tokio::time::timeout`, and the wait on the
//! sensor thread by a little more. tokio-modbus resynchronises on a bad CRC by dropping bytes
//! and waiting for more, so a broken response would look like silence: a thin wrapper around
//! the port notes the bytes that arrive during a request, which tells a garbled or cut-short
//! response (a fault) from no response at all.

use std::io;
use std::pin::Pin;
use std::sync::{Arc, Mutex, mpsc};
use std::task::{Context as TaskContext, Poll};
use std::time::Duration;

use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::time::Instant;
use tokio_modbus::client::{Context as ModbusContext, Reader};
use tokio_modbus::{ExceptionCode, Slave};
use tokio_serial::SerialPortBuilderExt;

use super::{ForceSensor, FrameError, Wrench};
use crate::Error;
use crate::spec::DeviceSpec;

/// Bytes in a complete response to a read of `registers` registers: unit, function, byte
/// count, two data bytes a register, CRC (11 for three).
const fn response_len(registers: usize) -> usize {
    5 + 2 * registers
}
/// Bytes in an exception response: unit, function | 0x80, code, CRC.
const EXCEPTION_LEN: usize = 5;
/// Bytes in the request: unit, function, address, count, CRC.
const REQUEST_LEN: usize = 8;

/// What arrived on the port during the current request.
#[derive(Debug, Clone, Copy, Default)]
struct Received {
    /// Bytes received.
    count: usize,
    /// The function byte (the second), once received.
    function: Option<u8>,
    /// When the latest byte came.
    last: Option<Instant>,
    /// Registers asked for.
    registers: usize,
}

impl Received {
    /// The length the response will have, judged from its function byte.
    fn expected_len(&self) -> usize {
        match self.function {
            Some(f) if f & 0x80 != 0 => EXCEPTION_LEN,
            _ => response_len(self.registers),
        }
    }

    /// Why a request that got these bytes but no decoded response failed; `Timeout` when
    /// nothing came.
    fn error(&self) -> FrameError {
        if self.count == 0 {
            FrameError::Timeout
        } else if self.count >= self.expected_len() {
            FrameError::Garbage {
                reason: format!(
                    "modbus response of {} bytes did not decode (bad CRC or framing)",
                    self.count
                ),
            }
        } else {
            FrameError::Partial {
                reason: format!(
                    "modbus response of {} of {} bytes",
                    self.count,
                    self.expected_len()
                ),
            }
        }
    }
}

/// A serial port that records what it receives into a shared [`Received`].
struct Watched<T> {
    inner: T,
    received: Arc<Mutex<Received>>,
}

impl<T: AsyncRead + Unpin> AsyncRead for Watched<T> {
    fn poll_read(
        self: Pin<&mut Self>,
        cx: &mut TaskContext<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        let this = self.get_mut();
        let before = buf.filled().len();
        let poll = Pin::new(&mut this.inner).poll_read(cx, buf);
        let new = &buf.filled()[before..];
        if !new.is_empty()
            && let Ok(mut r) = this.received.lock()
        {
            if r.function.is_none() && r.count < 2 {
                // The function byte is the second of the response.
                r.function = new.get(1 - r.count).copied();
            }
            r.count += new.len();
            r.last = Some(Instant::now());
        }
        poll
    }
}

impl<T: AsyncWrite + Unpin> AsyncWrite for Watched<T> {
    fn poll_write(
        self: Pin<&mut Self>,
        cx: &mut TaskContext<'_>,
        buf: &[u8],
    ) -> Poll<io::Result<usize>> {
        Pin::new(&mut self.get_mut().inner).poll_write(cx, buf)
    }

    fn poll_flush(self: Pin<&mut Self>, cx: &mut TaskContext<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.get_mut().inner).poll_flush(cx)
    }

    fn poll_shutdown(self: Pin<&mut Self>, cx: &mut TaskContext<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.get_mut().inner).poll_shutdown(cx)
    }
}

/// A Modbus RTU master polling one slave: the sensor thread's end of the task that talks to
/// it.
pub struct ModbusSensor {
    /// Asks the task for one request (at most one waits).
    requests: tokio::sync::mpsc::Sender<()>,
    /// The task's answers, one a request.
    answers: mpsc::Receiver<Result<Wrench, FrameError>>,
    axes: usize,
    /// A request was asked for and its answer has not come yet.
    pending: bool,
    /// How long the sensor thread waits for an answer: the request's own bound, and slack
    /// for a runtime busy with other tasks.
    answer_timeout: Duration,
}

/// The task's side: the client on the watched port and the timing of a request.
struct Link {
    client: ModbusContext,
    received: Arc<Mutex<Received>>,
    register: u16,
    /// Registers read: the sensor's axes.
    axes: usize,
    /// Silence within a response after which it is taken as cut short.
    frame_gap: Duration,
    /// How long to wait for the first byte of a response, from sending the request.
    response_timeout: Duration,
    /// The most a whole request may take.
    request_timeout: Duration,
}

/// Slack on a request's bound for the runtime to run the task and hand back its answer.
const ANSWER_SLACK: Duration = Duration::from_millis(100);

impl ModbusSensor {
    /// Opens the serial port a spec names and starts its task on `runtime`.
    pub fn open(spec: &DeviceSpec, runtime: &tokio::runtime::Handle) -> Result<Self, Error> {
        if spec.path.is_empty() {
            return Err(Error::NoPath {
                device: "modbus sensor",
                needs: "a port",
                example: "modbus:/dev/ttyUSB0?baud=9600&unit=1",
            });
        }
        let baud = spec.get_f64("baud")?.unwrap_or(9600.0);
        if !(300.0..=4_000_000.0).contains(&baud) {
            return Err(Error::Baud { baud });
        }
        let unit = spec.get_f64("unit")?.unwrap_or(1.0);
        if !(1.0..=247.0).contains(&unit) || unit.fract() != 0.0 {
            return Err(Error::OutOfRange {
                option: "modbus unit",
                value: unit,
                unit: "",
                allowed: "an integer in [1, 247]".into(),
            });
        }
        let register = spec.get_f64("register")?.unwrap_or(0.0);
        if !(0.0..=65533.0).contains(&register) || register.fract() != 0.0 {
            return Err(Error::OutOfRange {
                option: "modbus register",
                value: register,
                unit: "",
                allowed: "an integer in [0, 65533]".into(),
            });
        }
        let axes = super::axes_of(spec)?;
        let char_time_s = 11.0 / baud;
        let frame_gap = match spec.get_f64("gap_ms")? {
            Some(ms) if ms > 0.0 && ms < 10_000.0 => Duration::from_secs_f64(ms / 1000.0),
            Some(ms) => return Err(super::ascii::gap_out_of_range(ms)),
            // 3.5 characters is the standard's gap; USB adapters need more.
            None => Duration::from_secs_f64((3.5 * char_time_s).max(0.02)),
        };
        // The request's own time on the wire, then 100 ms for the slave to start answering.
        let response_timeout =
            Duration::from_secs_f64(REQUEST_LEN as f64 * char_time_s) + Duration::from_millis(100);
        // The hard bound: the response's own time on the wire, plus one gap of slack for
        // adapters that deliver in bursts.
        let request_timeout = response_timeout
            + Duration::from_secs_f64(response_len(axes) as f64 * char_time_s)
            + frame_gap;
        // The port registers with the reactor of the runtime it is opened in.
        let port = {
            let _entered = runtime.enter();
            tokio_serial::new(&spec.path, baud as u32)
                .open_native_async()
                .map_err(|source| Error::OpenPort {
                    device: "sensor",
                    path: spec.path.clone(),
                    source,
                })?
        };
        let received = Arc::new(Mutex::new(Received::default()));
        let transport = Watched {
            inner: port,
            received: received.clone(),
        };
        let link = Link {
            client: tokio_modbus::client::rtu::attach_slave(transport, Slave(unit as u8)),
            received,
            register: register as u16,
            axes,
            frame_gap,
            response_timeout,
            request_timeout,
        };
        let (requests, asked) = tokio::sync::mpsc::channel(1);
        let (answer, answers) = mpsc::channel();
        runtime.spawn(link.serve(asked, answer));
        Ok(Self {
            requests,
            answers,
            pending: false,
            axes,
            answer_timeout: request_timeout + ANSWER_SLACK,
        })
    }
}

impl Link {
    /// Answers each request until the sensor is dropped (or the runtime stops).
    async fn serve(
        mut self,
        mut asked: tokio::sync::mpsc::Receiver<()>,
        answer: mpsc::Sender<Result<Wrench, FrameError>>,
    ) {
        while asked.recv().await.is_some() {
            if answer.send(self.request().await).is_err() {
                break;
            }
        }
    }

    /// One read of the registers.
    async fn request(&mut self) -> Result<Wrench, FrameError> {
        if let Ok(mut r) = self.received.lock() {
            *r = Received {
                registers: self.axes,
                ..Received::default()
            };
        }
        let start = Instant::now();
        let deadline = start + self.request_timeout;
        let (frame_gap, response_timeout) = (self.frame_gap, self.response_timeout);
        let received = self.received.clone();
        let seen = move || received.lock().map(|r| *r).unwrap_or_default();
        let call = self
            .client
            .read_holding_registers(self.register, self.axes as u16);
        tokio::pin!(call);
        // The whole request is bounded; within it, a response that stops short (or that
        // never starts) ends the wait early.
        let outcome: Option<tokio_modbus::Result<Vec<u16>>> =
            tokio::time::timeout_at(deadline, async {
                loop {
                    let r = seen();
                    let wake = match r.last {
                        None => start + response_timeout,
                        Some(last) => last + frame_gap,
                    };
                    if let Ok(response) = tokio::time::timeout_at(wake, &mut call).await {
                        return Some(response);
                    }
                    let r = seen();
                    let quiet_since = r.last.unwrap_or(start);
                    let limit = if r.last.is_some() {
                        frame_gap
                    } else {
                        response_timeout
                    };
                    if Instant::now().duration_since(quiet_since) >= limit {
                        return None;
                    }
                }
            })
            .await
            .ok()
            .flatten();
        let regs = match outcome {
            Some(response) => registers(response, self.axes)?,
            None => return Err(seen().error()),
        };
        // The register counts; `scale` (newtons per count) is applied by the calibration.
        Ok(regs.map(f64::from))
    }
}

/// The `count` signed registers of a decoded response (zero past them), or why there are
/// none.
fn registers(
    response: tokio_modbus::Result<Vec<u16>>,
    count: usize,
) -> Result<[i16; 6], FrameError> {
    match response {
        Ok(Ok(words)) if words.len() == count && count <= 6 => {
            let mut out = [0i16; 6];
            for (o, w) in out.iter_mut().zip(&words) {
                // Registers are two's complement: reinterpret the bits.
                *o = *w as i16;
            }
            Ok(out)
        }
        Ok(Ok(words)) => Err(FrameError::Garbage {
            reason: format!("modbus response of {} registers, not {count}", words.len()),
        }),
        Ok(Err(code)) => Err(exception(code)),
        Err(tokio_modbus::Error::Protocol(e)) => Err(FrameError::Garbage {
            reason: format!("modbus: {e}"),
        }),
        Err(tokio_modbus::Error::Transport(e)) if e.kind() == io::ErrorKind::InvalidData => {
            Err(FrameError::Garbage {
                reason: format!("modbus: {e}"),
            })
        }
        Err(tokio_modbus::Error::Transport(e)) => Err(FrameError::Io {
            message: e.to_string(),
        }),
    }
}

fn exception(code: ExceptionCode) -> FrameError {
    FrameError::Garbage {
        reason: format!("modbus exception code {}: {code}", u8::from(code)),
    }
}

impl ForceSensor for ModbusSensor {
    fn axes(&self) -> usize {
        self.axes
    }

    fn read_frame(&mut self, timeout: Duration) -> Result<Wrench, FrameError> {
        if !self.pending {
            // The channel holds one request: a full one is a request already waiting.
            let _ = self.requests.try_send(());
            self.pending = true;
        }
        match self.answers.recv_timeout(self.answer_timeout) {
            Ok(answer) => {
                self.pending = false;
                answer
            }
            Err(mpsc::RecvTimeoutError::Timeout) => Err(FrameError::Timeout),
            // The runtime has stopped (the bridge is ending): nothing more will come.
            Err(mpsc::RecvTimeoutError::Disconnected) => {
                std::thread::sleep(timeout);
                Err(FrameError::Timeout)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn decoded_responses() {
        assert_eq!(
            registers(Ok(Ok(vec![100, 0xFF9C, 0])), 3).unwrap(),
            [100, -100, 0, 0, 0, 0]
        );
        assert_eq!(
            registers(Ok(Ok(vec![1, 2, 3, 4, 5, 0xFFFF])), 6).unwrap(),
            [1, 2, 3, 4, 5, -1]
        );
        assert!(matches!(
            registers(Ok(Ok(vec![1, 2])), 3),
            Err(FrameError::Garbage { .. })
        ));
        assert!(matches!(
            registers(Ok(Ok(vec![1, 2, 3])), 6),
            Err(FrameError::Garbage { .. })
        ));
        assert!(matches!(
            registers(Ok(Err(ExceptionCode::IllegalDataAddress)), 3),
            Err(FrameError::Garbage { .. })
        ));
    }

    #[test]
    fn undecoded_responses() {
        let nothing = Received::default();
        assert_eq!(nothing.error(), FrameError::Timeout);
        let full = Received {
            count: 11,
            function: Some(3),
            last: None,
            registers: 3,
        };
        assert!(matches!(full.error(), FrameError::Garbage { .. }));
        let short = Received {
            count: 7,
            function: Some(3),
            last: None,
            registers: 3,
        };
        assert!(matches!(short.error(), FrameError::Partial { .. }));
        let exception = Received {
            count: 5,
            function: Some(0x83),
            last: None,
            registers: 3,
        };
        assert!(matches!(exception.error(), FrameError::Garbage { .. }));
    }

    /// Modbus CRC-16 for the fixture's responses (the driver's CRC is tokio-modbus's).
    fn crc(bytes: &[u8]) -> [u8; 2] {
        crc::Crc::<u16>::new(&crc::CRC_16_MODBUS)
            .checksum(bytes)
            .to_le_bytes()
    }

    fn with_crc(mut frame: Vec<u8>) -> Vec<u8> {
        let c = crc(&frame);
        frame.extend(c);
        frame
    }

    /// A slave on a pseudo-terminal that answers each request with the next canned reply
    /// (`None`: no answer), unpaced: framing here is by length and gap, not by timing.
    #[test]
    fn faults_and_recovery_on_a_pty() {
        use serialport::{SerialPort, TTYPort};
        use std::io::{Read, Write};
        let (mut master, slave) = TTYPort::pair().unwrap();
        master.set_timeout(Duration::from_millis(500)).unwrap();
        let spec = DeviceSpec::parse(&format!(
            "modbus:{}?baud=115200&unit=1&register=16&gap_ms=20",
            slave.name().unwrap()
        ))
        .unwrap();
        // The bridge's runtime, as `serve` runs it beside the sensor thread.
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .enable_all()
            .build()
            .unwrap();
        let mut sensor = ModbusSensor::open(&spec, runtime.handle()).unwrap();
        let good = with_crc(vec![1, 3, 6, 0x00, 0x64, 0xFF, 0x9C, 0x00, 0x00]);
        let mut bad_crc = good.clone();
        bad_crc[10] ^= 0x55;
        let replies: Vec<Option<Vec<u8>>> = vec![
            Some(good.clone()),
            Some(good[..7].to_vec()),
            Some(bad_crc),
            Some(with_crc(vec![1, 0x83, 0x02])),
            None,
            Some(good.clone()),
        ];
        let n = replies.len();
        let slave_thread = std::thread::spawn(move || {
            for reply in replies {
                let mut req = [0u8; 8];
                master.read_exact(&mut req).unwrap();
                // Read holding registers from 16, three of them, unit 1.
                assert_eq!(req[..6], [1, 3, 0, 16, 0, 3]);
                assert_eq!(req[6..], crc(&req[..6]));
                if let Some(r) = reply {
                    master.write_all(&r).unwrap();
                }
            }
            master
        });
        let results: Vec<_> = (0..n)
            .map(|_| sensor.read_frame(Duration::from_millis(20)))
            .collect();
        let _master = slave_thread.join().unwrap();
        assert_eq!(results[0], Ok([100.0, -100.0, 0.0, 0.0, 0.0, 0.0]));
        assert!(
            matches!(results[1], Err(FrameError::Partial { .. })),
            "{results:?}"
        );
        assert!(
            matches!(results[2], Err(FrameError::Garbage { .. })),
            "{results:?}"
        );
        assert!(
            matches!(&results[3], Err(FrameError::Garbage { reason }) if reason.contains("exception code 2")),
            "{results:?}"
        );
        assert_eq!(results[4], Err(FrameError::Timeout));
        assert_eq!(results[5], Ok([100.0, -100.0, 0.0, 0.0, 0.0, 0.0]));
    }
}
