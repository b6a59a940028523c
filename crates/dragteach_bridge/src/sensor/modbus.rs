//! A force transmitter that speaks Modbus RTU: function 0x03 reads three consecutive signed
//! 16-bit holding registers (x, y, z) from `register`, each times `scale` newtons (the
//! calibration's per-axis scale, default 1).
//!
//! Spec: `modbus:PATH?baud=9600&unit=1&register=0&scale=0.01&gap_ms=20`. A response is
//! complete at its expected length; silence of `gap_ms` inside one makes it a partial frame.
//!
//! The master is written here on the blocking serial port rather than on an async Modbus
//! library: the sensor runs on its own thread and one request/response at a time is all it
//! does, so a runtime would add nothing but weight.

use std::io::{Read, Write};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};

use super::{ForceSensor, FrameError};
use crate::spec::DeviceSpec;

/// Modbus CRC-16 (polynomial 0xA001, initial 0xFFFF), sent low byte first.
pub fn crc16(bytes: &[u8]) -> u16 {
    let mut crc: u16 = 0xFFFF;
    for &b in bytes {
        crc ^= u16::from(b);
        for _ in 0..8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ 0xA001
            } else {
                crc >> 1
            };
        }
    }
    crc
}

/// The read-holding-registers request for three registers.
pub fn request(unit: u8, register: u16) -> [u8; 8] {
    let [rh, rl] = register.to_be_bytes();
    let mut r = [unit, 0x03, rh, rl, 0x00, 0x03, 0, 0];
    let [cl, ch] = crc16(&r[..6]).to_le_bytes();
    r[6] = cl;
    r[7] = ch;
    r
}

/// Parses a response to [`request`]: three signed registers.
pub fn parse_response(unit: u8, frame: &[u8]) -> Result<[i16; 3], FrameError> {
    if frame.len() >= 5 && frame[1] == 0x83 {
        return Err(FrameError::Garbage {
            reason: format!("modbus exception code {}", frame[2]),
        });
    }
    if frame.len() < 11 {
        return Err(FrameError::Partial {
            reason: format!("modbus response of {} of 11 bytes", frame.len()),
        });
    }
    let frame = &frame[..11];
    let crc = u16::from_le_bytes([frame[9], frame[10]]);
    if crc16(&frame[..9]) != crc {
        return Err(FrameError::Garbage {
            reason: "modbus CRC mismatch".to_string(),
        });
    }
    if frame[0] != unit || frame[1] != 0x03 || frame[2] != 6 {
        return Err(FrameError::Garbage {
            reason: format!(
                "unexpected modbus header {:02x} {:02x} {:02x}",
                frame[0], frame[1], frame[2]
            ),
        });
    }
    Ok([
        i16::from_be_bytes([frame[3], frame[4]]),
        i16::from_be_bytes([frame[5], frame[6]]),
        i16::from_be_bytes([frame[7], frame[8]]),
    ])
}

/// A Modbus RTU master polling one slave.
pub struct ModbusSensor<P> {
    port: P,
    unit: u8,
    register: u16,
    /// Silence within a response after which it is taken as cut short.
    frame_gap: Duration,
    /// How long to wait for a response.
    response_timeout: Duration,
}

impl ModbusSensor<Box<dyn serialport::SerialPort>> {
    /// Opens the serial port a spec names.
    pub fn open(spec: &DeviceSpec) -> Result<Self> {
        if spec.path.is_empty() {
            bail!("modbus sensor needs a port: modbus:/dev/ttyUSB0?baud=9600&unit=1");
        }
        let baud = spec.get_f64("baud")?.unwrap_or(9600.0);
        if !(300.0..=4_000_000.0).contains(&baud) {
            bail!("baud {baud} is out of range");
        }
        let unit = spec.get_f64("unit")?.unwrap_or(1.0);
        if !(1.0..=247.0).contains(&unit) || unit.fract() != 0.0 {
            bail!("modbus unit {unit} must be an integer in [1, 247]");
        }
        let register = spec.get_f64("register")?.unwrap_or(0.0);
        if !(0.0..=65533.0).contains(&register) || register.fract() != 0.0 {
            bail!("modbus register {register} must be an integer in [0, 65533]");
        }
        let port = serialport::new(&spec.path, baud as u32)
            .timeout(Duration::from_millis(2))
            .open()
            .with_context(|| format!("opening sensor port {}", spec.path))?;
        let char_time_s = 11.0 / baud;
        let frame_gap = match spec.get_f64("gap_ms")? {
            Some(ms) if ms > 0.0 && ms < 10_000.0 => Duration::from_secs_f64(ms / 1000.0),
            Some(ms) => bail!("gap_ms {ms} must be in (0, 10000)"),
            // 3.5 characters is the standard's gap; USB adapters need more.
            None => Duration::from_secs_f64((3.5 * char_time_s).max(0.02)),
        };
        Ok(Self {
            port,
            unit: unit as u8,
            register: register as u16,
            frame_gap,
            response_timeout: Duration::from_millis(100),
        })
    }
}

impl<P: Read + Write + Send> ForceSensor for ModbusSensor<P> {
    fn read_frame(&mut self, _timeout: Duration) -> Result<[f64; 3], FrameError> {
        let io = |e: std::io::Error| FrameError::Io {
            message: e.to_string(),
        };
        let req = request(self.unit, self.register);
        self.port.write_all(&req).map_err(io)?;
        self.port.flush().map_err(io)?;
        let start = Instant::now();
        let mut frame = [0u8; 64];
        let mut n = 0;
        let mut last_byte = start;
        let mut buf = [0u8; 64];
        loop {
            match self.port.read(&mut buf) {
                Ok(k) if k > 0 => {
                    let take = k.min(frame.len() - n);
                    frame[n..n + take].copy_from_slice(&buf[..take]);
                    n += take;
                    last_byte = Instant::now();
                }
                Ok(_) => {}
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::TimedOut
                            | std::io::ErrorKind::WouldBlock
                            | std::io::ErrorKind::Interrupted
                    ) => {}
                Err(e) => return Err(io(e)),
            }
            // Complete when the expected length is in (USB adapters deliver bytes in bursts,
            // so the 3.5-character gap alone is not a reliable end of frame).
            let expected = if n >= 2 && frame[1] & 0x80 != 0 {
                5
            } else {
                11
            };
            if n >= expected {
                break;
            }
            let now = Instant::now();
            if n > 0 && now.duration_since(last_byte) > self.frame_gap {
                break;
            }
            if n == 0 && now.duration_since(start) > self.response_timeout {
                return Err(FrameError::Timeout);
            }
        }
        let regs = parse_response(self.unit, &frame[..n])?;
        // The register counts; `scale` (newtons per count) is applied by the calibration.
        Ok(regs.map(f64::from))
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn crc_of_a_known_frame() {
        // Read 3 holding registers from 0 of unit 1: 01 03 00 00 00 03 05 CB.
        assert_eq!(
            request(1, 0),
            [0x01, 0x03, 0x00, 0x00, 0x00, 0x03, 0x05, 0xCB]
        );
    }

    #[test]
    fn responses() {
        let mut r = vec![1, 3, 6, 0x00, 0x64, 0xFF, 0x9C, 0x00, 0x00];
        let [cl, ch] = crc16(&r).to_le_bytes();
        r.extend([cl, ch]);
        assert_eq!(parse_response(1, &r).unwrap(), [100, -100, 0]);
        let mut bad = r.clone();
        bad[4] ^= 1;
        assert!(matches!(
            parse_response(1, &bad),
            Err(FrameError::Garbage { .. })
        ));
        assert!(matches!(
            parse_response(1, &r[..7]),
            Err(FrameError::Partial { .. })
        ));
        assert!(matches!(
            parse_response(2, &r),
            Err(FrameError::Garbage { .. })
        ));
    }
}
