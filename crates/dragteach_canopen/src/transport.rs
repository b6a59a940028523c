//! The CAN transport the master talks through, and an SLCAN transport over any byte stream.

use std::collections::VecDeque;
use std::io::{ErrorKind, Read, Write};

use crate::slcan::{self, Bitrate, Decoder, Event};
use crate::{CanFrame, Error};

/// A CAN interface. Neither method blocks: a frame that cannot be sent now is an error, and
/// `try_recv` returns `Ok(None)` when nothing has come.
pub trait CanTransport {
    /// Queues a frame for the bus.
    fn send(&mut self, frame: &CanFrame) -> Result<(), Error>;
    /// The next received frame, if any. An error (a malformed line of a serial adapter, …)
    /// loses nothing else: the next call goes on with what follows.
    fn try_recv(&mut self) -> Result<Option<CanFrame>, Error>;
}

impl<T: CanTransport + ?Sized> CanTransport for Box<T> {
    fn send(&mut self, frame: &CanFrame) -> Result<(), Error> {
        (**self).send(frame)
    }
    fn try_recv(&mut self) -> Result<Option<CanFrame>, Error> {
        (**self).try_recv()
    }
}

/// Bytes of SLCAN text held for sending: 64 frames of the longest kind.
pub const SLCAN_SEND_BUFFER: usize = 64 * slcan::MAX_ENCODED;
/// Received frames held between calls.
pub const SLCAN_RECEIVE_QUEUE: usize = 256;

/// SLCAN over a byte stream (a serial port) that is read and written without blocking: a
/// read that would block (or times out at once) means no data; a write that would block
/// keeps the bytes for the next call. All buffers are allocated up front.
#[derive(Debug)]
pub struct SlcanTransport<P> {
    port: P,
    decoder: Decoder,
    received: VecDeque<CanFrame>,
    errors: VecDeque<Error>,
    out: Vec<u8>,
    read_buf: [u8; 512],
    /// Frames lost because the receive queue was full.
    pub dropped_frames: u64,
    /// `OK`s (CR, `z`) the adapter sent.
    pub acks: u64,
}

impl<P: Read + Write> SlcanTransport<P> {
    /// Wraps a port; sends nothing yet.
    pub fn new(port: P) -> Self {
        Self {
            port,
            decoder: Decoder::new(),
            received: VecDeque::with_capacity(SLCAN_RECEIVE_QUEUE),
            errors: VecDeque::with_capacity(32),
            out: Vec::with_capacity(SLCAN_SEND_BUFFER),
            read_buf: [0; 512],
            dropped_frames: 0,
            acks: 0,
        }
    }

    /// Queues the adapter's set-up: close, set the bitrate, open.
    pub fn open_channel(&mut self, bitrate: Bitrate) -> Result<(), Error> {
        self.queue(slcan::CLOSE)?;
        self.queue(&bitrate.command())?;
        self.queue(slcan::OPEN)?;
        self.flush()
    }

    /// Queues closing the channel and tries to write it.
    pub fn close_channel(&mut self) -> Result<(), Error> {
        self.queue(slcan::CLOSE)?;
        self.flush()
    }

    /// The port.
    pub fn port_mut(&mut self) -> &mut P {
        &mut self.port
    }

    /// Bytes waiting to be written.
    pub fn pending_bytes(&self) -> usize {
        self.out.len()
    }

    fn queue(&mut self, bytes: &[u8]) -> Result<(), Error> {
        if self.out.len() + bytes.len() > SLCAN_SEND_BUFFER {
            // Make room by writing first; refuse if there is still none.
            self.flush()?;
            if self.out.len() + bytes.len() > SLCAN_SEND_BUFFER {
                return Err(Error::SendBufferFull {
                    capacity: SLCAN_SEND_BUFFER,
                });
            }
        }
        self.out.extend_from_slice(bytes);
        Ok(())
    }

    /// Writes what the port takes now.
    pub fn flush(&mut self) -> Result<(), Error> {
        while !self.out.is_empty() {
            match self.port.write(&self.out) {
                Ok(0) => break,
                Ok(n) => {
                    self.out.drain(..n);
                }
                Err(e) if would_block(e.kind()) => break,
                Err(e) => return Err(Error::Io { kind: e.kind() }),
            }
        }
        Ok(())
    }

    fn read_some(&mut self) -> Result<(), Error> {
        let n = match self.port.read(&mut self.read_buf) {
            Ok(n) => n,
            Err(e) if would_block(e.kind()) => 0,
            Err(e) => return Err(Error::Io { kind: e.kind() }),
        };
        let (received, errors) = (&mut self.received, &mut self.errors);
        let mut dropped = 0u64;
        let mut acks = 0u64;
        self.decoder.feed(&self.read_buf[..n], |event| match event {
            Ok(Event::Frame(f)) => {
                if received.len() < SLCAN_RECEIVE_QUEUE {
                    received.push_back(f);
                } else {
                    dropped += 1;
                }
            }
            Ok(Event::Ok) => acks += 1,
            // Host commands echoed back would be odd; ignore them.
            Ok(Event::Open | Event::Close | Event::SetBitrate(_)) => {}
            Err(e) => {
                if errors.len() < errors.capacity() {
                    errors.push_back(e);
                }
            }
        });
        self.dropped_frames += dropped;
        self.acks += acks;
        Ok(())
    }
}

fn would_block(kind: ErrorKind) -> bool {
    matches!(
        kind,
        ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::Interrupted
    )
}

impl<P: Read + Write> CanTransport for SlcanTransport<P> {
    fn send(&mut self, frame: &CanFrame) -> Result<(), Error> {
        let mut buf = [0; slcan::MAX_ENCODED];
        let n = slcan::encode(frame, &mut buf);
        self.queue(&buf[..n])?;
        self.flush()
    }

    fn try_recv(&mut self) -> Result<Option<CanFrame>, Error> {
        if let Some(e) = self.errors.pop_front() {
            return Err(e);
        }
        if let Some(f) = self.received.pop_front() {
            return Ok(Some(f));
        }
        self.flush()?;
        self.read_some()?;
        if let Some(e) = self.errors.pop_front() {
            return Err(e);
        }
        Ok(self.received.pop_front())
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    /// A stream that hands out scripted input in small pieces and records output.
    struct Script {
        input: Vec<u8>,
        at: usize,
        piece: usize,
        output: Vec<u8>,
    }

    impl Read for Script {
        fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
            if self.at >= self.input.len() {
                return Err(ErrorKind::WouldBlock.into());
            }
            let n = self.piece.min(buf.len()).min(self.input.len() - self.at);
            buf[..n].copy_from_slice(&self.input[self.at..self.at + n]);
            self.at += n;
            Ok(n)
        }
    }

    impl Write for Script {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            self.output.extend_from_slice(buf);
            Ok(buf.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn slcan_transport_sends_text_and_reports_bad_lines_without_losing_frames() {
        let mut input = b"\r\r\rt1836370200E80300\rt18G\rz\rt7051".to_vec();
        input.extend_from_slice(b"05\r");
        let mut t = SlcanTransport::new(Script {
            input,
            at: 0,
            piece: 3,
            output: Vec::new(),
        });
        t.open_channel(Bitrate::K500).unwrap();
        t.send(&crate::cia301::nmt(crate::cia301::NmtCommand::Start, 3))
            .unwrap();
        t.send(&crate::cia301::sync()).unwrap();
        assert_eq!(t.port_mut().output, b"C\rS6\rO\rt00020103\rt0800\r");
        let mut got = Vec::new();
        let mut errors = Vec::new();
        for _ in 0..100 {
            match t.try_recv() {
                Ok(Some(f)) => got.push(f),
                Ok(None) => {}
                Err(e) => errors.push(e),
            }
        }
        assert_eq!(
            got,
            vec![
                CanFrame::new(0x183, &[0x37, 0x02, 0x00, 0xE8, 0x03, 0x00]).unwrap(),
                CanFrame::new(0x705, &[0x05]).unwrap(),
            ]
        );
        assert_eq!(errors.len(), 1, "{errors:?}");
        assert!(matches!(errors[0], Error::SlcanMalformed { .. }));
        assert_eq!(t.acks, 4);
    }

    #[test]
    fn slcan_send_and_receive_allocate_nothing() {
        let mut input = Vec::new();
        for _ in 0..2_000 {
            input.extend_from_slice(b"t1836370200E80300\rt18X\rz\r");
        }
        let mut t = SlcanTransport::new(Script {
            input,
            at: 0,
            piece: 7,
            output: Vec::with_capacity(1 << 20),
        });
        let sync = crate::cia301::sync();
        let rpdo = CanFrame::new(0x203, &[0x0F, 0, 0xE8, 0x03, 0, 0]).unwrap();
        let (mut frames, mut errors) = (0, 0);
        let n = allocation_counter::measure(|| {
            for _ in 0..2_000 {
                t.send(&rpdo).unwrap();
                t.send(&sync).unwrap();
                for _ in 0..8 {
                    match t.try_recv() {
                        Ok(Some(_)) => frames += 1,
                        Ok(None) => break,
                        Err(_) => errors += 1,
                    }
                }
            }
        })
        .count_total;
        assert_eq!(n, 0, "allocations in send/try_recv");
        assert!(frames > 1_000 && errors > 1_000, "{frames} {errors}");
    }
}
