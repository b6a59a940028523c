//! A classical CAN 2.0A frame: an 11-bit identifier and up to 8 data bytes.

use crate::Error;

/// The largest 11-bit identifier.
pub const MAX_STANDARD_ID: u16 = 0x7FF;

/// A data frame with an 11-bit identifier; valid by construction.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct CanFrame {
    id: u16,
    len: u8,
    data: [u8; 8],
}

impl CanFrame {
    /// A frame; fails on an id beyond 11 bits or more than 8 bytes.
    ///
    /// # Examples
    /// ```
    /// use dragteach_canopen::CanFrame;
    /// let f = CanFrame::new(0x000, &[0x01, 0x03]).unwrap();
    /// assert_eq!((f.id(), f.data()), (0x000, &[0x01, 0x03][..]));
    /// assert!(CanFrame::new(0x800, &[]).is_err());
    /// ```
    pub fn new(id: u16, data: &[u8]) -> Result<Self, Error> {
        if id > MAX_STANDARD_ID {
            return Err(Error::BadId { id });
        }
        if data.len() > 8 {
            return Err(Error::TooLong { len: data.len() });
        }
        let mut bytes = [0; 8];
        bytes[..data.len()].copy_from_slice(data);
        Ok(Self {
            id,
            len: data.len() as u8,
            data: bytes,
        })
    }

    /// A frame from an id masked to 11 bits and the first 8 bytes of `data`; for ids and
    /// payloads the crate builds itself, which are valid by construction.
    pub(crate) fn masked(id: u16, data: &[u8]) -> Self {
        let len = data.len().min(8);
        let mut bytes = [0; 8];
        bytes[..len].copy_from_slice(&data[..len]);
        Self {
            id: id & MAX_STANDARD_ID,
            len: len as u8,
            data: bytes,
        }
    }

    /// The identifier (COB-ID).
    pub fn id(&self) -> u16 {
        self.id
    }

    /// The data bytes.
    pub fn data(&self) -> &[u8] {
        &self.data[..usize::from(self.len)]
    }

    /// The number of data bytes (DLC).
    pub fn len(&self) -> usize {
        usize::from(self.len)
    }

    /// No data bytes.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Bits on the wire without stuff bits: 47 + 8 per data byte (SOF, arbitration, control,
    /// data, CRC, delimiters, ACK, EOF and the 3-bit intermission).
    pub fn bits_unstuffed(&self) -> u32 {
        frame_bits_unstuffed(self.len())
    }

    /// Bits on the wire with the most stuff bits possible.
    pub fn bits_worst_case(&self) -> u32 {
        frame_bits_worst_case(self.len())
    }
}

/// Bits of a standard data frame of `len` bytes without stuffing: 47 + 8·len.
pub fn frame_bits_unstuffed(len: usize) -> u32 {
    47 + 8 * len as u32
}

/// Bits of a standard data frame with worst-case stuffing: the 34 + 8·len bits from SOF to
/// the CRC may get one stuff bit per 4 after the first, ⌊(33 + 8·len)/4⌋.
pub fn frame_bits_worst_case(len: usize) -> u32 {
    let stuffable = 34 + 8 * len as u32;
    frame_bits_unstuffed(len) + (stuffable - 1) / 4
}

impl std::fmt::Debug for CanFrame {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "CanFrame({:03X} [", self.id)?;
        for (i, b) in self.data().iter().enumerate() {
            if i > 0 {
                write!(f, " ")?;
            }
            write!(f, "{b:02X}")?;
        }
        write!(f, "])")
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn validates_id_and_length() {
        assert_eq!(CanFrame::new(0x7FF, &[0; 8]).unwrap().len(), 8);
        assert_eq!(CanFrame::new(0x800, &[]), Err(Error::BadId { id: 0x800 }));
        assert_eq!(CanFrame::new(0x1, &[0; 9]), Err(Error::TooLong { len: 9 }));
        let f = CanFrame::new(0x80, &[]).unwrap();
        assert!(f.is_empty());
        assert_eq!(format!("{f:?}"), "CanFrame(080 [])");
    }

    #[test]
    fn bit_counts_match_the_textbook_figures() {
        // An 8-byte standard frame: 111 bits, 135 with worst-case stuffing.
        assert_eq!(frame_bits_unstuffed(8), 111);
        assert_eq!(frame_bits_worst_case(8), 135);
        // An empty frame (SYNC): 47 bits, 55 worst case.
        assert_eq!(frame_bits_unstuffed(0), 47);
        assert_eq!(frame_bits_worst_case(0), 55);
    }
}
