//! A CAN transport on a Linux SocketCAN interface (`can0`, brought up with
//! `ip link set can0 up type can bitrate 500000`): a raw socket in non-blocking mode, so
//! neither [`CanTransport`] method waits. Feature `socketcan`, Linux only.

use std::io::ErrorKind;

use ::socketcan::{CanSocket, EmbeddedFrame, Frame, Socket, StandardId};

use crate::{CanFrame, CanTransport, Error};

/// A SocketCAN raw socket in non-blocking mode.
pub struct SocketCanTransport {
    socket: CanSocket,
}

impl std::fmt::Debug for SocketCanTransport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SocketCanTransport").finish_non_exhaustive()
    }
}

impl SocketCanTransport {
    /// Opens a raw CAN socket on `interface` and makes it non-blocking.
    pub fn open(interface: &str) -> std::io::Result<Self> {
        let socket = CanSocket::open(interface)?;
        socket.set_nonblocking(true)?;
        Ok(Self { socket })
    }
}

fn would_block(kind: ErrorKind) -> bool {
    matches!(kind, ErrorKind::WouldBlock | ErrorKind::Interrupted)
}

impl CanTransport for SocketCanTransport {
    fn send(&mut self, frame: &CanFrame) -> Result<(), Error> {
        let id = StandardId::new(frame.id()).ok_or(Error::BadId { id: frame.id() })?;
        let f = ::socketcan::CanFrame::new(id, frame.data())
            .ok_or(Error::TooLong { len: frame.len() })?;
        match self.socket.write_frame(&f) {
            Ok(()) => Ok(()),
            Err(e) if would_block(e.kind()) => Err(Error::SendBufferFull { capacity: 0 }),
            Err(e) => Err(Error::Io { kind: e.kind() }),
        }
    }

    fn try_recv(&mut self) -> Result<Option<CanFrame>, Error> {
        loop {
            match self.socket.read_frame() {
                Ok(f) => {
                    // Extended, remote and error frames are not CANopen's: skip them.
                    if f.is_extended() || f.is_remote_frame() || f.is_error_frame() {
                        continue;
                    }
                    return CanFrame::new(f.raw_id() as u16, f.data()).map(Some);
                }
                Err(e) if would_block(e.kind()) => return Ok(None),
                Err(e) => return Err(Error::Io { kind: e.kind() }),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// No CAN hardware (nor a vcan module) here: opening names the OS's reason.
    #[test]
    fn a_missing_interface_is_an_error() {
        let e = SocketCanTransport::open("nosuchcan9").expect_err("no such interface");
        assert_ne!(e.kind(), ErrorKind::WouldBlock);
    }
}
