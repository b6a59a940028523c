//! The SLCAN (Lawicel) ASCII protocol of serial-line CAN adapters.
//!
//! Host → adapter: `Sn\r` (bitrate), `O\r` (open), `C\r` (close), `tIIILDD…\r` (send an
//! 11-bit frame: 3 hex digits of id, 1 digit of length, 2 hex digits a byte). Adapter →
//! host: `\r` (OK) or BEL 0x07 (error) for a command, `z\r` after a sent frame on some
//! adapters, and `tIIILDD…[TTTT]\r` for each received frame (with a 4-digit timestamp when
//! timestamps are on).

use crate::{CanFrame, Error};

/// The longest line handled: `t` + 3 + 1 + 16 + 4 (timestamp) = 25 characters; longer is
/// malformed.
pub const MAX_LINE: usize = 32;

/// The bytes of the longest encoded frame, CR included.
pub const MAX_ENCODED: usize = 1 + 3 + 1 + 16 + 1;

/// The standard SLCAN bitrates and their `S` codes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Bitrate {
    /// `S0`: 10 kbit/s.
    K10,
    /// `S1`: 20 kbit/s.
    K20,
    /// `S2`: 50 kbit/s.
    K50,
    /// `S3`: 100 kbit/s.
    K100,
    /// `S4`: 125 kbit/s.
    K125,
    /// `S5`: 250 kbit/s.
    K250,
    /// `S6`: 500 kbit/s.
    K500,
    /// `S7`: 800 kbit/s.
    K800,
    /// `S8`: 1 Mbit/s.
    M1,
}

const BITRATES: [(Bitrate, u32); 9] = [
    (Bitrate::K10, 10_000),
    (Bitrate::K20, 20_000),
    (Bitrate::K50, 50_000),
    (Bitrate::K100, 100_000),
    (Bitrate::K125, 125_000),
    (Bitrate::K250, 250_000),
    (Bitrate::K500, 500_000),
    (Bitrate::K800, 800_000),
    (Bitrate::M1, 1_000_000),
];

impl Bitrate {
    /// The bitrate for a number of bit/s.
    pub fn from_bit_per_s(bit_per_s: u32) -> Result<Self, Error> {
        BITRATES
            .iter()
            .find(|(_, b)| *b == bit_per_s)
            .map(|(r, _)| *r)
            .ok_or(Error::BadBitrate { bit_per_s })
    }

    /// Bits a second.
    pub fn bit_per_s(self) -> u32 {
        BITRATES[self.code() as usize].1
    }

    /// The digit after `S`.
    pub fn code(self) -> u8 {
        self as u8
    }

    /// The command, e.g. `S6\r` for 500 kbit/s.
    pub fn command(self) -> [u8; 3] {
        [b'S', b'0' + self.code(), b'\r']
    }
}

/// Opens the channel.
pub const OPEN: &[u8] = b"O\r";
/// Closes the channel.
pub const CLOSE: &[u8] = b"C\r";
/// The adapter's "OK".
pub const OK: u8 = b'\r';
/// The adapter's "error".
pub const BEL: u8 = 0x07;

const HEX: &[u8; 16] = b"0123456789ABCDEF";

/// Encodes a frame as `tIIILDD…\r` into `out`; returns the bytes written.
///
/// # Examples
/// ```
/// use dragteach_canopen::{CanFrame, slcan};
/// let mut buf = [0; slcan::MAX_ENCODED];
/// let n = slcan::encode(&CanFrame::new(0x000, &[0x01, 0x03]).unwrap(), &mut buf);
/// assert_eq!(&buf[..n], b"t00020103\r");
/// ```
pub fn encode(frame: &CanFrame, out: &mut [u8; MAX_ENCODED]) -> usize {
    let id = frame.id();
    out[0] = b't';
    out[1] = HEX[usize::from((id >> 8) & 0xF)];
    out[2] = HEX[usize::from((id >> 4) & 0xF)];
    out[3] = HEX[usize::from(id & 0xF)];
    out[4] = b'0' + frame.len() as u8;
    let mut n = 5;
    for b in frame.data() {
        out[n] = HEX[usize::from(b >> 4)];
        out[n + 1] = HEX[usize::from(b & 0xF)];
        n += 2;
    }
    out[n] = b'\r';
    n + 1
}

/// What a line of SLCAN text means.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Event {
    /// A data frame (`t…`).
    Frame(CanFrame),
    /// An OK: an empty line, or `z`/`Z` (frame sent).
    Ok,
    /// `O`: open the channel.
    Open,
    /// `C`: close the channel.
    Close,
    /// `Sn`: set the bitrate.
    SetBitrate(Bitrate),
}

/// An incremental SLCAN decoder: give it bytes as they come, in any chunks; it yields one
/// event or error a line and never loses sync (a bad line is reported and skipped up to its
/// CR; BEL is a line of its own). Allocates nothing.
#[derive(Debug, Clone)]
pub struct Decoder {
    line: [u8; MAX_LINE],
    len: usize,
    overflow: bool,
}

impl Default for Decoder {
    fn default() -> Self {
        Self::new()
    }
}

fn hex_value(c: u8) -> Option<u8> {
    match c {
        b'0'..=b'9' => Some(c - b'0'),
        b'a'..=b'f' => Some(c - b'a' + 10),
        b'A'..=b'F' => Some(c - b'A' + 10),
        _ => None,
    }
}

fn hex_bytes(text: &[u8]) -> Option<u32> {
    text.iter()
        .try_fold(0u32, |acc, c| Some((acc << 4) | u32::from(hex_value(*c)?)))
}

impl Decoder {
    /// An empty decoder.
    pub fn new() -> Self {
        Self {
            line: [0; MAX_LINE],
            len: 0,
            overflow: false,
        }
    }

    /// Discards a partial line.
    pub fn reset(&mut self) {
        self.len = 0;
        self.overflow = false;
    }

    /// Feeds one byte; returns what the line it ends means, if it ends one.
    pub fn push(&mut self, byte: u8) -> Option<Result<Event, Error>> {
        match byte {
            BEL => {
                // BEL answers a command on its own; a partial line before it is lost.
                let partial = self.len;
                self.reset();
                if partial > 0 {
                    return Some(Err(Error::SlcanMalformed {
                        reason: "line interrupted by BEL",
                        first: self.line[0],
                        len: partial,
                    }));
                }
                Some(Err(Error::SlcanRefused))
            }
            b'\r' | b'\n' => {
                let result = if self.overflow {
                    Some(Err(Error::SlcanMalformed {
                        reason: "line too long",
                        first: self.line[0],
                        len: self.len,
                    }))
                } else if self.len == 0 && byte == b'\n' {
                    // The LF of a CR LF pair.
                    None
                } else {
                    Some(decode_line(&self.line[..self.len]))
                };
                self.reset();
                result
            }
            _ => {
                if self.len < MAX_LINE {
                    self.line[self.len] = byte;
                    self.len += 1;
                } else {
                    self.overflow = true;
                }
                None
            }
        }
    }

    /// Feeds a chunk, calling `on_event` for each line it completes.
    pub fn feed(&mut self, bytes: &[u8], mut on_event: impl FnMut(Result<Event, Error>)) {
        for b in bytes {
            if let Some(e) = self.push(*b) {
                on_event(e);
            }
        }
    }
}

/// Decodes one line without its CR.
pub fn decode_line(line: &[u8]) -> Result<Event, Error> {
    let malformed = |reason| Error::SlcanMalformed {
        reason,
        first: line.first().copied().unwrap_or(0),
        len: line.len(),
    };
    let Some(&first) = line.first() else {
        return Ok(Event::Ok);
    };
    match first {
        b't' => {
            if line.len() < 5 {
                return Err(malformed("frame line shorter than tIIIL"));
            }
            let id = hex_bytes(&line[1..4]).ok_or_else(|| malformed("id is not hex"))?;
            let len = usize::from(
                hex_value(line[4])
                    .filter(|l| *l <= 8)
                    .ok_or_else(|| malformed("length is not 0-8"))?,
            );
            let rest = &line[5..];
            // Data, then an optional 4-digit timestamp.
            if rest.len() != 2 * len && rest.len() != 2 * len + 4 {
                return Err(malformed("data length does not match the DLC"));
            }
            let mut data = [0u8; 8];
            for (i, d) in data.iter_mut().enumerate().take(len) {
                *d = hex_bytes(&rest[2 * i..2 * i + 2]).ok_or_else(|| malformed("data not hex"))?
                    as u8;
            }
            if rest.len() > 2 * len && hex_bytes(&rest[2 * len..]).is_none() {
                return Err(malformed("timestamp not hex"));
            }
            Ok(Event::Frame(CanFrame::new(id as u16, &data[..len])?))
        }
        b'z' | b'Z' if line.len() == 1 => Ok(Event::Ok),
        b'O' if line.len() == 1 => Ok(Event::Open),
        b'C' if line.len() == 1 => Ok(Event::Close),
        b'S' if line.len() == 2 => {
            let code = line[1].wrapping_sub(b'0');
            BITRATES
                .get(usize::from(code))
                .map(|(r, _)| Event::SetBitrate(*r))
                .ok_or_else(|| malformed("bitrate code not 0-8"))
        }
        b'T' | b'r' | b'R' | b'V' | b'v' | b'N' | b'F' => Err(Error::SlcanUnsupported {
            command: char::from(first),
        }),
        _ => Err(malformed("unknown command")),
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn enc(id: u16, data: &[u8]) -> String {
        let mut buf = [0; MAX_ENCODED];
        let n = encode(&CanFrame::new(id, data).unwrap(), &mut buf);
        String::from_utf8(buf[..n].to_vec()).unwrap()
    }

    #[test]
    fn frames_encode_as_written_by_hand() {
        // NMT start node 3.
        assert_eq!(enc(0x000, &[0x01, 0x03]), "t00020103\r");
        // SDO download 0x6060:00 = 8 (one byte) to node 3.
        assert_eq!(
            enc(0x603, &[0x2F, 0x60, 0x60, 0x00, 0x08, 0x00, 0x00, 0x00]),
            "t60382F60600008000000\r"
        );
        // SYNC.
        assert_eq!(enc(0x080, &[]), "t0800\r");
        // The largest id.
        assert_eq!(enc(0x7FF, &[0xAB]), "t7FF1AB\r");
    }

    #[test]
    fn bitrate_commands() {
        assert_eq!(&Bitrate::K500.command(), b"S6\r");
        assert_eq!(&Bitrate::M1.command(), b"S8\r");
        assert_eq!(&Bitrate::K10.command(), b"S0\r");
        assert_eq!(Bitrate::from_bit_per_s(500_000).unwrap(), Bitrate::K500);
        assert_eq!(Bitrate::M1.bit_per_s(), 1_000_000);
        assert_eq!(
            Bitrate::from_bit_per_s(400_000),
            Err(Error::BadBitrate { bit_per_s: 400_000 })
        );
    }

    fn decode_all(text: &[u8], chunk: usize) -> Vec<Result<Event, Error>> {
        let mut d = Decoder::new();
        let mut out = Vec::new();
        for c in text.chunks(chunk) {
            d.feed(c, |e| out.push(e));
        }
        out
    }

    #[test]
    fn decodes_frames_in_any_chunking() {
        let text = b"t00020103\rt60382F60600008000000\rz\r\rt0800\rt18161234\r";
        let expect = vec![
            Ok(Event::Frame(CanFrame::new(0x000, &[0x01, 0x03]).unwrap())),
            Ok(Event::Frame(
                CanFrame::new(0x603, &[0x2F, 0x60, 0x60, 0, 8, 0, 0, 0]).unwrap(),
            )),
            Ok(Event::Ok),
            Ok(Event::Ok),
            Ok(Event::Frame(CanFrame::new(0x080, &[]).unwrap())),
            Err(Error::SlcanMalformed {
                reason: "data length does not match the DLC",
                first: b't',
                len: 9,
            }),
        ];
        for chunk in [1, 2, 3, 7, 100] {
            assert_eq!(decode_all(text, chunk), expect, "chunks of {chunk}");
        }
    }

    #[test]
    fn lowercase_hex_and_timestamps_are_accepted() {
        assert_eq!(
            decode_all(b"t7ff1ab\rt1810BEEF\r", 4),
            vec![
                Ok(Event::Frame(CanFrame::new(0x7FF, &[0xAB]).unwrap())),
                Ok(Event::Frame(CanFrame::new(0x181, &[]).unwrap())),
            ]
        );
    }

    #[test]
    fn malformed_lines_are_reported_and_sync_is_kept() {
        let mut text = Vec::new();
        text.extend_from_slice(b"tXYZ0\r"); // bad id
        text.extend_from_slice(b"t0819AA\r"); // DLC 9
        text.extend_from_slice(&[b'x'; 40]); // far too long
        text.extend_from_slice(b"\r");
        text.extend_from_slice(b"T000001230\r"); // extended: unsupported
        text.extend_from_slice(b"t1\x07"); // cut by BEL
        text.push(BEL); // a refusal
        text.extend_from_slice(b"O\rC\rS6\rS9\r");
        text.extend_from_slice(b"t00020103\r"); // still in sync
        let out = decode_all(&text, 5);
        assert!(matches!(
            out[0],
            Err(Error::SlcanMalformed {
                reason: "id is not hex",
                ..
            })
        ));
        assert!(matches!(
            out[1],
            Err(Error::SlcanMalformed {
                reason: "length is not 0-8",
                ..
            })
        ));
        assert!(matches!(
            out[2],
            Err(Error::SlcanMalformed {
                reason: "line too long",
                first: b'x',
                ..
            })
        ));
        assert_eq!(out[3], Err(Error::SlcanUnsupported { command: 'T' }));
        assert!(matches!(
            out[4],
            Err(Error::SlcanMalformed {
                reason: "line interrupted by BEL",
                ..
            })
        ));
        assert_eq!(out[5], Err(Error::SlcanRefused));
        assert_eq!(out[6], Ok(Event::Open));
        assert_eq!(out[7], Ok(Event::Close));
        assert_eq!(out[8], Ok(Event::SetBitrate(Bitrate::K500)));
        assert!(out[9].is_err());
        assert_eq!(
            out[10],
            Ok(Event::Frame(CanFrame::new(0x000, &[1, 3]).unwrap()))
        );
        assert_eq!(out.len(), 11);
    }
}
