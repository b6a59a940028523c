//! A sensor that sends one text line per sample on a serial port, e.g. `1.25, -0.40, 9.81\r\n`.
//!
//! Spec: `ascii:PATH?baud=9600&sep=%2C%20&prefix=F:&fields=0,1,2&newline=lf`
//! - `baud`: the port's speed (8N1), default 9600;
//! - `sep`: the characters that separate fields (any of them, runs count as one), default
//!   comma, space, tab and semicolon;
//! - `prefix`: text each line must start with (it is stripped), default none;
//! - `axes`: 3 (force, default) or 6 (force then torque);
//! - `fields`: which fields hold x, y, z (then, for 6 axes, torque x, y, z), default
//!   `0,1,2` (`0,1,2,3,4,5`); six fields make a 6-axis sensor; `count`: how many fields a
//!   line has, default the largest of `fields` plus one;
//! - `newline`: `lf`, `cr` or `any` (default: either ends a line; `\r\n` gives one line).
//!
//! Bytes followed by silence longer than `gap_ms` (default: 40 byte times, at least 30 ms)
//! are a partial frame. A line longer than 256 bytes is garbage.

use std::collections::VecDeque;
use std::io::Read;
use std::time::{Duration, Instant};

use super::{ForceSensor, FrameError, Wrench};
use crate::Error;
use crate::spec::DeviceSpec;

/// Longest line accepted, bytes.
const MAX_LINE_BYTES: usize = 256;

/// Which byte ends a line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Newline {
    /// `\n` only (a `\r` before it is dropped).
    Lf,
    /// `\r` only.
    Cr,
    /// Either.
    Any,
}

/// The line format.
#[derive(Debug, Clone, PartialEq)]
pub struct LineFormat {
    /// Field separators (any of these characters).
    pub separators: String,
    /// Required prefix, stripped.
    pub prefix: String,
    /// Field index of force x, y, z and, for a 6-axis sensor, torque x, y, z.
    pub fields: Vec<usize>,
    /// Fields per line.
    pub count: usize,
    /// Line terminator.
    pub newline: Newline,
}

impl Default for LineFormat {
    fn default() -> Self {
        Self {
            separators: ", \t;".to_string(),
            prefix: String::new(),
            fields: vec![0, 1, 2],
            count: 3,
            newline: Newline::Any,
        }
    }
}

impl LineFormat {
    /// Reads the format options of a spec.
    pub fn from_spec(spec: &DeviceSpec) -> Result<Self, Error> {
        let mut f = Self::default();
        let axes = super::axes_of(spec)?;
        f.fields = (0..axes).collect();
        if let Some(sep) = spec.get("sep") {
            if sep.is_empty() {
                return Err(Error::NoSeparators);
            }
            f.separators = sep.to_string();
        }
        if let Some(p) = spec.get("prefix") {
            f.prefix = p.to_string();
        }
        if let Some(fields) = spec.get("fields") {
            let v: Vec<usize> = fields
                .split(',')
                .map(|s| {
                    s.trim().parse().map_err(|source| Error::NotAnInteger {
                        what: format!("field index {s:?}"),
                        source,
                    })
                })
                .collect::<Result<_, _>>()?;
            let axes_given = spec.get("axes").is_some();
            if !(v.len() == 3 || v.len() == 6) || (axes_given && v.len() != axes) {
                return Err(Error::FieldCount);
            }
            f.fields = v;
        }
        let needed = f.fields.iter().max().map_or(3, |m| m + 1);
        f.count = match spec.get_f64("count")? {
            Some(c) if c >= needed as f64 && c <= 64.0 => c as usize,
            Some(c) => {
                return Err(Error::OutOfRange {
                    option: "count",
                    value: c,
                    unit: "",
                    allowed: format!("between {needed} and 64"),
                });
            }
            None => needed,
        };
        if let Some(n) = spec.get("newline") {
            f.newline = match n {
                "lf" => Newline::Lf,
                "cr" => Newline::Cr,
                "any" | "crlf" => Newline::Any,
                _ => {
                    return Err(Error::NotOneOf {
                        option: "newline",
                        value: n.to_string(),
                        allowed: "lf, cr or any",
                    });
                }
            };
        }
        Ok(f)
    }

    /// Parses one line (without its terminator). `Ok(None)` for an empty line.
    pub fn parse(&self, line: &[u8]) -> Result<Option<Wrench>, FrameError> {
        let text = std::str::from_utf8(line).map_err(|_| FrameError::Garbage {
            reason: "bytes that are not text".to_string(),
        })?;
        let text = text.trim_matches(|c: char| c == '\r' || c == '\n' || c.is_whitespace());
        if text.is_empty() {
            return Ok(None);
        }
        let body = text
            .strip_prefix(self.prefix.as_str())
            .ok_or_else(|| FrameError::Garbage {
                reason: format!("line {text:?} does not start with {:?}", self.prefix),
            })?;
        let mut tokens = [""; 64];
        let mut n = 0;
        for token in body
            .split(|c: char| self.separators.contains(c))
            .filter(|t| !t.is_empty())
        {
            if n >= self.count {
                return Err(FrameError::Garbage {
                    reason: format!("line {text:?} has more than {} fields", self.count),
                });
            }
            tokens[n] = token;
            n += 1;
        }
        if n < self.count {
            return Err(FrameError::Partial {
                reason: format!("line {text:?} has {n} of {} fields", self.count),
            });
        }
        let mut out = [0.0; 6];
        for (o, &i) in out.iter_mut().zip(&self.fields) {
            let t = tokens[i];
            let v: f64 = t.parse().map_err(|_| FrameError::Garbage {
                reason: format!("field {i} {t:?} is not a number"),
            })?;
            if !v.is_finite() {
                return Err(FrameError::NotFinite {
                    field: i,
                    text: t.to_string(),
                });
            }
            *o = v;
        }
        Ok(Some(out))
    }

    fn ends_line(&self, b: u8) -> bool {
        match self.newline {
            Newline::Lf => b == b'\n',
            Newline::Cr => b == b'\r',
            Newline::Any => b == b'\n' || b == b'\r',
        }
    }
}

/// A `gap_ms` outside (0, 10000).
pub(crate) fn gap_out_of_range(ms: f64) -> Error {
    Error::OutOfRange {
        option: "gap_ms",
        value: ms,
        unit: "",
        allowed: "in (0, 10000)".into(),
    }
}

/// A line-per-sample sensor on any byte stream (a serial port, or a test's pipe).
pub struct AsciiSensor<R> {
    port: R,
    format: LineFormat,
    line: Vec<u8>,
    inbox: VecDeque<u8>,
    last_byte: Instant,
    gap: Duration,
    overlong: bool,
}

impl AsciiSensor<Box<dyn serialport::SerialPort>> {
    /// Opens the serial port a spec names.
    pub fn open(spec: &DeviceSpec) -> Result<Self, Error> {
        if spec.path.is_empty() {
            return Err(Error::NoPath {
                device: "ascii sensor",
                needs: "a port",
                example: "ascii:/dev/ttyUSB0?baud=9600",
            });
        }
        let baud = spec.get_f64("baud")?.unwrap_or(9600.0);
        if !(50.0..=4_000_000.0).contains(&baud) {
            return Err(Error::Baud { baud });
        }
        let format = LineFormat::from_spec(spec)?;
        let byte_time_s = 10.0 / baud;
        let gap = match spec.get_f64("gap_ms")? {
            Some(ms) if ms > 0.0 && ms < 10_000.0 => Duration::from_secs_f64(ms / 1000.0),
            Some(ms) => return Err(gap_out_of_range(ms)),
            None => Duration::from_secs_f64((40.0 * byte_time_s).max(0.03)),
        };
        let port = serialport::new(&spec.path, baud as u32)
            .timeout(Duration::from_millis(5))
            .open()
            .map_err(|source| Error::OpenPort {
                device: "sensor",
                path: spec.path.clone(),
                source,
            })?;
        Ok(Self::new(port, format, gap))
    }
}

impl<R: Read + Send> AsciiSensor<R> {
    /// A sensor on a byte stream whose reads time out (`TimedOut`/`WouldBlock`) when idle.
    pub fn new(port: R, format: LineFormat, gap: Duration) -> Self {
        Self {
            port,
            format,
            line: Vec::with_capacity(MAX_LINE_BYTES),
            inbox: VecDeque::with_capacity(1024),
            last_byte: Instant::now(),
            gap,
            overlong: false,
        }
    }

    /// Takes one complete line from the inbox, if there is one.
    fn next_line(&mut self) -> Option<Result<Option<Wrench>, FrameError>> {
        while let Some(b) = self.inbox.pop_front() {
            if self.format.ends_line(b) {
                let overlong = std::mem::take(&mut self.overlong);
                let result = if overlong {
                    Err(FrameError::Garbage {
                        reason: format!("line longer than {MAX_LINE_BYTES} bytes"),
                    })
                } else {
                    self.format.parse(&self.line)
                };
                self.line.clear();
                return Some(result);
            }
            if self.line.len() >= MAX_LINE_BYTES {
                self.overlong = true;
                self.line.clear();
            }
            self.line.push(b);
        }
        None
    }
}

impl<R: Read + Send> ForceSensor for AsciiSensor<R> {
    fn axes(&self) -> usize {
        self.format.fields.len()
    }

    fn read_frame(&mut self, timeout: Duration) -> Result<Wrench, FrameError> {
        let deadline = Instant::now() + timeout;
        let mut buf = [0u8; 256];
        loop {
            while let Some(result) = self.next_line() {
                match result {
                    Ok(Some(v)) => return Ok(v),
                    Ok(None) => {}
                    Err(e) => return Err(e),
                }
            }
            // Read before judging silence: a thread that was not scheduled for a while finds
            // the bytes that came meanwhile waiting for it.
            let got = match self.port.read(&mut buf) {
                Ok(0) => {
                    std::thread::sleep(Duration::from_millis(2));
                    0
                }
                Ok(n) => {
                    self.last_byte = Instant::now();
                    self.inbox.extend(&buf[..n]);
                    n
                }
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::TimedOut
                            | std::io::ErrorKind::WouldBlock
                            | std::io::ErrorKind::Interrupted
                    ) =>
                {
                    0
                }
                Err(e) => {
                    return Err(FrameError::Io {
                        message: e.to_string(),
                    });
                }
            };
            if got > 0 {
                continue;
            }
            let now = Instant::now();
            if !self.line.is_empty() && now.duration_since(self.last_byte) > self.gap {
                let text = String::from_utf8_lossy(&self.line).into_owned();
                self.line.clear();
                self.overlong = false;
                return Err(FrameError::Partial {
                    reason: format!("{text:?} then silence"),
                });
            }
            if now >= deadline {
                return Err(FrameError::Timeout);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn fmt() -> LineFormat {
        LineFormat::default()
    }

    #[test]
    fn default_lines() {
        assert_eq!(
            fmt().parse(b"1.5, -2, 3e0").unwrap(),
            Some([1.5, -2.0, 3.0, 0.0, 0.0, 0.0])
        );
        assert_eq!(
            fmt().parse(b"1 2\t3\r").unwrap(),
            Some([1.0, 2.0, 3.0, 0.0, 0.0, 0.0])
        );
        assert_eq!(fmt().parse(b"  ").unwrap(), None);
    }

    #[test]
    fn six_axis_lines_from_the_spec() {
        let spec = DeviceSpec::parse("ascii:/dev/null?axes=6").unwrap();
        let f = LineFormat::from_spec(&spec).unwrap();
        assert_eq!(
            f.parse(b"1,2,3,0.1,0.2,0.3").unwrap(),
            Some([1.0, 2.0, 3.0, 0.1, 0.2, 0.3])
        );
        assert!(matches!(f.parse(b"1,2,3"), Err(FrameError::Partial { .. })));
        // Six fields make a 6-axis sensor without axes=6.
        let spec = DeviceSpec::parse("ascii:/dev/null?fields=5,4,3,2,1,0").unwrap();
        let f = LineFormat::from_spec(&spec).unwrap();
        assert_eq!(
            f.parse(b"1 2 3 4 5 6").unwrap(),
            Some([6.0, 5.0, 4.0, 3.0, 2.0, 1.0])
        );
        for bad in ["axes=6&fields=0,1,2", "fields=0,1,2,3", "axes=4"] {
            let spec = DeviceSpec::parse(&format!("ascii:/dev/null?{bad}")).unwrap();
            assert!(LineFormat::from_spec(&spec).is_err(), "{bad}");
        }
    }

    #[test]
    fn bad_lines_are_classified() {
        assert!(matches!(
            fmt().parse(b"1,2"),
            Err(FrameError::Partial { .. })
        ));
        assert!(matches!(
            fmt().parse(b"1,2,3,4"),
            Err(FrameError::Garbage { .. })
        ));
        assert!(matches!(
            fmt().parse(b"1,x,3"),
            Err(FrameError::Garbage { .. })
        ));
        assert!(matches!(
            fmt().parse(b"1,NaN,3"),
            Err(FrameError::NotFinite { field: 1, .. })
        ));
        assert!(matches!(
            fmt().parse(b"1,inf,3"),
            Err(FrameError::NotFinite { .. })
        ));
        assert!(matches!(
            fmt().parse(&[0xff, 0xfe, b'1']),
            Err(FrameError::Garbage { .. })
        ));
    }

    #[test]
    fn prefix_order_and_count() {
        let f = LineFormat {
            prefix: "F=".into(),
            fields: vec![2, 0, 1],
            count: 4,
            separators: ";".into(),
            newline: Newline::Cr,
        };
        assert_eq!(
            f.parse(b"F=1;2;3;99").unwrap(),
            Some([3.0, 1.0, 2.0, 0.0, 0.0, 0.0])
        );
        assert!(matches!(
            f.parse(b"G=1;2;3;4"),
            Err(FrameError::Garbage { .. })
        ));
    }

    /// A byte source that hands out scripted chunks, then times out.
    struct Script(VecDeque<Vec<u8>>);
    impl Read for Script {
        fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
            match self.0.pop_front() {
                Some(mut chunk) => {
                    let n = chunk.len().min(buf.len());
                    buf[..n].copy_from_slice(&chunk[..n]);
                    if n < chunk.len() {
                        self.0.push_front(chunk.split_off(n));
                    }
                    Ok(n)
                }
                None => {
                    std::thread::sleep(Duration::from_millis(1));
                    Err(std::io::ErrorKind::TimedOut.into())
                }
            }
        }
    }

    #[test]
    fn lines_split_across_reads_and_partial_then_silence() {
        let chunks = vec![b"1,2".to_vec(), b",3\r\n4,5,6\n7,".to_vec(), b"8".to_vec()];
        let mut s = AsciiSensor::new(Script(chunks.into()), fmt(), Duration::from_millis(10));
        let t = Duration::from_millis(100);
        assert_eq!(s.read_frame(t).unwrap(), [1.0, 2.0, 3.0, 0.0, 0.0, 0.0]);
        assert_eq!(s.read_frame(t).unwrap(), [4.0, 5.0, 6.0, 0.0, 0.0, 0.0]);
        assert!(matches!(s.read_frame(t), Err(FrameError::Partial { .. })));
        assert_eq!(
            s.read_frame(Duration::from_millis(5)),
            Err(FrameError::Timeout)
        );
    }

    #[test]
    fn overlong_line_is_garbage_and_the_next_is_fine() {
        let mut long = vec![b'1'; 1000];
        long.extend(b"\n1,1,1\n");
        let mut s = AsciiSensor::new(Script(vec![long].into()), fmt(), Duration::from_millis(10));
        let t = Duration::from_millis(100);
        assert!(matches!(s.read_frame(t), Err(FrameError::Garbage { .. })));
        assert_eq!(s.read_frame(t).unwrap(), [1.0, 1.0, 1.0, 0.0, 0.0, 0.0]);
    }
}
