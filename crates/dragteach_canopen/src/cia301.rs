//! CiA 301 (the CANopen application layer): COB-IDs of the predefined connection set, NMT,
//! expedited SDO, emergency messages and heartbeats.

use crate::{CanFrame, Error};

/// COB-IDs of the predefined connection set.
pub mod cob {
    /// NMT commands (master → all).
    pub const NMT: u16 = 0x000;
    /// SYNC.
    pub const SYNC: u16 = 0x080;
    /// Emergency base; + node.
    pub const EMCY: u16 = 0x080;
    /// TPDO1..4 bases (drive → master); + node.
    pub const TPDO: [u16; 4] = [0x180, 0x280, 0x380, 0x480];
    /// RPDO1..4 bases (master → drive); + node.
    pub const RPDO: [u16; 4] = [0x200, 0x300, 0x400, 0x500];
    /// SDO server → client base; + node.
    pub const SDO_TX: u16 = 0x580;
    /// SDO client → server base; + node.
    pub const SDO_RX: u16 = 0x600;
    /// Heartbeat / boot-up base; + node.
    pub const HEARTBEAT: u16 = 0x700;
}

/// The lowest and highest node ids.
pub const NODE_IDS: std::ops::RangeInclusive<u8> = 1..=127;

/// What a received COB-ID is, per the predefined connection set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CobKind {
    /// NMT command.
    Nmt,
    /// SYNC.
    Sync,
    /// Emergency from a node.
    Emcy(u8),
    /// TPDO n (1-4) from a node.
    Tpdo(u8, u8),
    /// RPDO n (1-4) to a node.
    Rpdo(u8, u8),
    /// SDO response from a node.
    SdoResponse(u8),
    /// SDO request to a node.
    SdoRequest(u8),
    /// Heartbeat or boot-up from a node.
    Heartbeat(u8),
    /// Not in the predefined set.
    Other(u16),
}

/// Classifies a COB-ID.
pub fn classify(id: u16) -> CobKind {
    let node = (id & 0x7F) as u8;
    let function = id & 0x780;
    if id == cob::NMT {
        return CobKind::Nmt;
    }
    if id == cob::SYNC {
        return CobKind::Sync;
    }
    if node == 0 {
        return CobKind::Other(id);
    }
    match function {
        0x080 => CobKind::Emcy(node),
        0x180 => CobKind::Tpdo(1, node),
        0x280 => CobKind::Tpdo(2, node),
        0x380 => CobKind::Tpdo(3, node),
        0x480 => CobKind::Tpdo(4, node),
        0x200 => CobKind::Rpdo(1, node),
        0x300 => CobKind::Rpdo(2, node),
        0x400 => CobKind::Rpdo(3, node),
        0x500 => CobKind::Rpdo(4, node),
        0x580 => CobKind::SdoResponse(node),
        0x600 => CobKind::SdoRequest(node),
        0x700 => CobKind::Heartbeat(node),
        _ => CobKind::Other(id),
    }
}

/// NMT command specifiers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum NmtCommand {
    /// Start remote node: → operational.
    Start = 0x01,
    /// Stop remote node: → stopped.
    Stop = 0x02,
    /// Enter pre-operational.
    EnterPreOperational = 0x80,
    /// Reset node.
    ResetNode = 0x81,
    /// Reset communication.
    ResetCommunication = 0x82,
}

impl NmtCommand {
    /// From the command specifier byte.
    pub fn from_byte(b: u8) -> Option<Self> {
        Some(match b {
            0x01 => Self::Start,
            0x02 => Self::Stop,
            0x80 => Self::EnterPreOperational,
            0x81 => Self::ResetNode,
            0x82 => Self::ResetCommunication,
            _ => return None,
        })
    }
}

/// An NMT command to `node` (0: all nodes).
///
/// # Examples
/// ```
/// use dragteach_canopen::cia301::{nmt, NmtCommand};
/// let f = nmt(NmtCommand::Start, 3);
/// assert_eq!((f.id(), f.data()), (0x000, &[0x01, 0x03][..]));
/// ```
pub fn nmt(command: NmtCommand, node: u8) -> CanFrame {
    frame(cob::NMT, &[command as u8, node])
}

/// The SYNC frame (no data).
pub fn sync() -> CanFrame {
    frame(cob::SYNC, &[])
}

/// A frame from an id built from a 7-bit node id (masked to 11 bits) and at most 8 bytes.
pub(crate) fn frame(id: u16, data: &[u8]) -> CanFrame {
    CanFrame::masked(id, data)
}

/// An expedited SDO download (write) of 1-4 bytes of `value` (little endian) to
/// `index:subindex` of `node`.
///
/// # Examples
/// ```
/// use dragteach_canopen::cia301::sdo_download;
/// let f = sdo_download(3, 0x6060, 0x00, 8, 1);
/// assert_eq!(f.id(), 0x603);
/// assert_eq!(f.data(), &[0x2F, 0x60, 0x60, 0x00, 0x08, 0x00, 0x00, 0x00]);
/// ```
pub fn sdo_download(node: u8, index: u16, subindex: u8, value: u32, size: u8) -> CanFrame {
    let size = size.clamp(1, 4);
    let command = 0x20 | ((4 - size) << 2) | 0x03;
    let v = value.to_le_bytes();
    let mut data = [
        command,
        index as u8,
        (index >> 8) as u8,
        subindex,
        0,
        0,
        0,
        0,
    ];
    data[4..4 + usize::from(size)].copy_from_slice(&v[..usize::from(size)]);
    frame(cob::SDO_RX + u16::from(node), &data)
}

/// An SDO upload (read) request.
pub fn sdo_upload(node: u8, index: u16, subindex: u8) -> CanFrame {
    frame(
        cob::SDO_RX + u16::from(node),
        &[0x40, index as u8, (index >> 8) as u8, subindex, 0, 0, 0, 0],
    )
}

/// An SDO abort (either direction).
pub fn sdo_abort(cob_id: u16, index: u16, subindex: u8, code: u32) -> CanFrame {
    let c = code.to_le_bytes();
    frame(
        cob_id,
        &[
            0x80,
            index as u8,
            (index >> 8) as u8,
            subindex,
            c[0],
            c[1],
            c[2],
            c[3],
        ],
    )
}

/// The server's answer to a download request.
pub fn sdo_download_response(node: u8, index: u16, subindex: u8) -> CanFrame {
    frame(
        cob::SDO_TX + u16::from(node),
        &[0x60, index as u8, (index >> 8) as u8, subindex, 0, 0, 0, 0],
    )
}

/// The server's expedited answer to an upload request, `size` bytes of `value`.
pub fn sdo_upload_response(node: u8, index: u16, subindex: u8, value: u32, size: u8) -> CanFrame {
    let size = size.clamp(1, 4);
    let command = 0x40 | ((4 - size) << 2) | 0x03;
    let v = value.to_le_bytes();
    let mut data = [
        command,
        index as u8,
        (index >> 8) as u8,
        subindex,
        0,
        0,
        0,
        0,
    ];
    data[4..4 + usize::from(size)].copy_from_slice(&v[..usize::from(size)]);
    frame(cob::SDO_TX + u16::from(node), &data)
}

/// An SDO message, decoded (expedited transfers and aborts only).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sdo {
    /// Client: write `value` (`size` bytes).
    DownloadRequest {
        /// Index.
        index: u16,
        /// Subindex.
        subindex: u8,
        /// The value, little endian, zero-extended.
        value: u32,
        /// Bytes, 1-4 (4 when the size is not indicated).
        size: u8,
    },
    /// Server: the write was done.
    DownloadResponse {
        /// Index.
        index: u16,
        /// Subindex.
        subindex: u8,
    },
    /// Client: read.
    UploadRequest {
        /// Index.
        index: u16,
        /// Subindex.
        subindex: u8,
    },
    /// Server: the value read.
    UploadResponse {
        /// Index.
        index: u16,
        /// Subindex.
        subindex: u8,
        /// The value.
        value: u32,
        /// Bytes, 1-4.
        size: u8,
    },
    /// Either side: the transfer is aborted.
    Abort {
        /// Index.
        index: u16,
        /// Subindex.
        subindex: u8,
        /// The abort code.
        code: u32,
    },
}

/// Decodes an SDO frame's data. `node` is only for the error.
pub fn decode_sdo(node: u8, data: &[u8]) -> Result<Sdo, Error> {
    let bad = || Error::SdoMalformed {
        node,
        command: data.first().copied().unwrap_or(0),
        len: data.len(),
    };
    if data.len() != 8 {
        return Err(bad());
    }
    let command = data[0];
    let index = u16::from_le_bytes([data[1], data[2]]);
    let subindex = data[3];
    let raw = u32::from_le_bytes([data[4], data[5], data[6], data[7]]);
    let expedited = |command: u8| -> Option<(u32, u8)> {
        match command & 0x03 {
            0x03 => {
                let size = 4 - ((command >> 2) & 0x03);
                let mask = if size == 4 {
                    u32::MAX
                } else {
                    (1u32 << (8 * u32::from(size))) - 1
                };
                Some((raw & mask, size))
            }
            0x02 => Some((raw, 4)),
            _ => None,
        }
    };
    match command >> 5 {
        // ccs 1: initiate download request.
        1 if command & 0x10 == 0 => {
            let (value, size) = expedited(command).ok_or_else(bad)?;
            Ok(Sdo::DownloadRequest {
                index,
                subindex,
                value,
                size,
            })
        }
        // scs 3: initiate download response.
        3 if command == 0x60 => Ok(Sdo::DownloadResponse { index, subindex }),
        // ccs 2 (request) or scs 2 (response): initiate upload. A request has no e/s bits.
        2 if command == 0x40 => Ok(Sdo::UploadRequest { index, subindex }),
        2 if command & 0x10 == 0 => {
            let (value, size) = expedited(command).ok_or_else(bad)?;
            Ok(Sdo::UploadResponse {
                index,
                subindex,
                value,
                size,
            })
        }
        4 if command == 0x80 => Ok(Sdo::Abort {
            index,
            subindex,
            code: raw,
        }),
        _ => Err(bad()),
    }
}

/// The standard SDO abort codes (CiA 301 table 22) and their meanings.
pub const ABORT_CODES: [(u32, &str); 31] = [
    (0x0503_0000, "toggle bit not alternated"),
    (0x0504_0000, "SDO protocol timed out"),
    (
        0x0504_0001,
        "client/server command specifier not valid or unknown",
    ),
    (0x0504_0002, "invalid block size"),
    (0x0504_0003, "invalid sequence number"),
    (0x0504_0004, "CRC error"),
    (0x0504_0005, "out of memory"),
    (0x0601_0000, "unsupported access to an object"),
    (0x0601_0001, "attempt to read a write only object"),
    (0x0601_0002, "attempt to write a read only object"),
    (
        0x0602_0000,
        "object does not exist in the object dictionary",
    ),
    (0x0604_0041, "object cannot be mapped to the PDO"),
    (
        0x0604_0042,
        "the number and length of the objects to be mapped would exceed PDO length",
    ),
    (0x0604_0043, "general parameter incompatibility"),
    (
        0x0604_0047,
        "general internal incompatibility in the device",
    ),
    (0x0606_0000, "access failed due to a hardware error"),
    (
        0x0607_0010,
        "data type does not match, length of service parameter does not match",
    ),
    (
        0x0607_0012,
        "data type does not match, length of service parameter too high",
    ),
    (
        0x0607_0013,
        "data type does not match, length of service parameter too low",
    ),
    (0x0609_0011, "sub-index does not exist"),
    (0x0609_0030, "invalid value for parameter"),
    (0x0609_0031, "value of parameter written too high"),
    (0x0609_0032, "value of parameter written too low"),
    (0x0609_0036, "maximum value is less than minimum value"),
    (0x060A_0023, "resource not available: SDO connection"),
    (0x0800_0000, "general error"),
    (
        0x0800_0020,
        "data cannot be transferred or stored to the application",
    ),
    (
        0x0800_0021,
        "data cannot be transferred or stored because of local control",
    ),
    (
        0x0800_0022,
        "data cannot be transferred or stored because of the present device state",
    ),
    (
        0x0800_0023,
        "object dictionary dynamic generation fails or no object dictionary is present",
    ),
    (0x0800_0024, "no data available"),
];

/// The meaning of an SDO abort code; "unknown abort code" when not in the standard table.
pub fn abort_meaning(code: u32) -> &'static str {
    ABORT_CODES
        .iter()
        .find(|(c, _)| *c == code)
        .map_or("unknown abort code", |(_, m)| m)
}

/// Abort: the object does not exist.
pub const ABORT_NO_OBJECT: u32 = 0x0602_0000;
/// Abort: the subindex does not exist.
pub const ABORT_NO_SUBINDEX: u32 = 0x0609_0011;
/// Abort: the value is not valid for the parameter.
pub const ABORT_INVALID_VALUE: u32 = 0x0609_0030;
/// Abort: read-only object.
pub const ABORT_READ_ONLY: u32 = 0x0601_0002;
/// Abort: length mismatch.
pub const ABORT_LENGTH: u32 = 0x0607_0010;
/// Abort: not in the present device state.
pub const ABORT_DEVICE_STATE: u32 = 0x0800_0022;

/// An emergency message, decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Emergency {
    /// The emergency error code; 0x0000 is "error reset or no error".
    pub code: u16,
    /// The error register (0x1001).
    pub register: u8,
    /// Manufacturer-specific bytes.
    pub manufacturer: [u8; 5],
}

impl Emergency {
    /// Decodes an EMCY frame's data (8 bytes; shorter frames are zero-filled, as some
    /// devices send fewer).
    pub fn decode(data: &[u8]) -> Option<Self> {
        if data.len() < 3 {
            return None;
        }
        let mut m = [0; 5];
        for (i, b) in data.iter().skip(3).take(5).enumerate() {
            m[i] = *b;
        }
        Some(Self {
            code: u16::from_le_bytes([data[0], data[1]]),
            register: data[2],
            manufacturer: m,
        })
    }

    /// The frame a node sends.
    pub fn encode(&self, node: u8) -> CanFrame {
        let c = self.code.to_le_bytes();
        let m = self.manufacturer;
        frame(
            cob::EMCY + u16::from(node),
            &[c[0], c[1], self.register, m[0], m[1], m[2], m[3], m[4]],
        )
    }
}

/// What an emergency message asks of the master.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EmcyClass {
    /// 0x0000: the device's errors are reset (its statusword tells whether it is well).
    Reset,
    /// A condition to report while the arm goes on.
    Warning,
    /// An error: the arm must stop.
    Fault,
}

/// Error register (0x1001) bit 0: generic error, set by CiA 301 whenever an error is present.
pub const ERROR_REGISTER_GENERIC: u8 = 0x01;

/// Classifies an emergency by its code and error register (CiA 301 table 21 and the
/// CiA 402 codes):
/// - 0x0000 is an error reset;
/// - always a warning: 0x8110 (CAN overrun), 0x8120 (CAN in error passive mode), 0x8140
///   (recovered from bus off) — the bus still works, and the TPDO and heartbeat checks see
///   whether it keeps working;
/// - always a fault: 0x8100 (communication, e.g. SYNC lost), 0x8130 (heartbeat or life guard
///   lost: the drive no longer hears the master), 0x8200-0x82FF (protocol: a PDO not
///   processed), 0x8400-0x87FF (velocity, position, positioning and sync controllers: a
///   following error is 0x8611);
/// - any other code: a fault when the error register reports an error (bit 0, generic
///   error, which CiA 301 sets for every error), else a warning.
///
/// # Examples
/// ```
/// use dragteach_canopen::cia301::{classify_emcy, EmcyClass};
/// assert_eq!(classify_emcy(0x4210, 0x09), EmcyClass::Fault); // temperature, register set
/// assert_eq!(classify_emcy(0x4210, 0x00), EmcyClass::Warning); // the same, no error
/// assert_eq!(classify_emcy(0x8611, 0x00), EmcyClass::Fault); // following error
/// assert_eq!(classify_emcy(0x8120, 0x11), EmcyClass::Warning); // error passive
/// ```
pub fn classify_emcy(code: u16, register: u8) -> EmcyClass {
    match code {
        0x0000 => EmcyClass::Reset,
        0x8110 | 0x8120 | 0x8140 => EmcyClass::Warning,
        0x8100 | 0x8130 | 0x8200..=0x82FF | 0x8400..=0x87FF => EmcyClass::Fault,
        _ if register & ERROR_REGISTER_GENERIC != 0 => EmcyClass::Fault,
        _ => EmcyClass::Warning,
    }
}

/// A consumer heartbeat time entry (0x1016:n): watch `node`'s heartbeat, lost after `ms`.
///
/// # Examples
/// ```
/// use dragteach_canopen::cia301::consumer_heartbeat_entry;
/// assert_eq!(consumer_heartbeat_entry(0x7F, 100), 0x007F_0064);
/// ```
pub fn consumer_heartbeat_entry(node: u8, ms: u16) -> u32 {
    (u32::from(node) << 16) | u32::from(ms)
}

/// A short meaning of an emergency error code by its class (CiA 301 table 21, CiA 402).
pub fn emcy_meaning(code: u16) -> &'static str {
    match code {
        0x0000 => "error reset or no error",
        0x8611 => "following error",
        0x8100 => "communication (SYNC or PDO lost)",
        0x8130 => "life guard or heartbeat error",
        0x8120 => "CAN in error passive mode",
        0x8140 => "recovered from bus off",
        0x8110 => "CAN overrun",
        0x8210 => "PDO not processed due to length error",
        _ => match code & 0xF000 {
            0x1000 => "generic error",
            0x2000 => "current",
            0x3000 => "voltage",
            0x4000 => "temperature",
            0x5000 => "device hardware",
            0x6000 => "device software",
            0x7000 => "additional modules",
            0x8000 => "monitoring",
            0x9000 => "external error",
            0xF000 => "additional functions",
            0xFF00 => "device specific",
            _ => "unknown",
        },
    }
}

/// NMT states as a heartbeat reports them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NmtState {
    /// 0x00: boot-up (the node has just started).
    BootUp,
    /// 0x04: stopped.
    Stopped,
    /// 0x05: operational.
    Operational,
    /// 0x7F: pre-operational.
    PreOperational,
}

impl NmtState {
    /// From the heartbeat byte (the toggle bit, bit 7, is ignored).
    pub fn from_byte(b: u8) -> Option<Self> {
        Some(match b & 0x7F {
            0x00 => Self::BootUp,
            0x04 => Self::Stopped,
            0x05 => Self::Operational,
            0x7F => Self::PreOperational,
            _ => return None,
        })
    }

    /// The heartbeat byte.
    pub fn to_byte(self) -> u8 {
        match self {
            Self::BootUp => 0x00,
            Self::Stopped => 0x04,
            Self::Operational => 0x05,
            Self::PreOperational => 0x7F,
        }
    }
}

/// A node's heartbeat frame.
pub fn heartbeat(node: u8, state: NmtState) -> CanFrame {
    frame(cob::HEARTBEAT + u16::from(node), &[state.to_byte()])
}

/// A PDO mapping entry: `index << 16 | subindex << 8 | bits`.
pub fn mapping_entry(index: u16, subindex: u8, bits: u8) -> u32 {
    (u32::from(index) << 16) | (u32::from(subindex) << 8) | u32::from(bits)
}

/// The "PDO not valid" bit of a PDO communication parameter's COB-ID (subindex 1).
pub const PDO_INVALID: u32 = 0x8000_0000;
/// The "no RTR allowed on this PDO" bit of a TPDO's COB-ID (subindex 1); some drives refuse
/// a TPDO COB-ID without it.
pub const PDO_NO_RTR: u32 = 0x4000_0000;

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    // Every expected byte string below is written out from CiA 301, not produced by the
    // code under test.

    #[test]
    fn nmt_frames() {
        let f = nmt(NmtCommand::Start, 3);
        assert_eq!((f.id(), f.data()), (0x000, &[0x01, 0x03][..]));
        let f = nmt(NmtCommand::EnterPreOperational, 0);
        assert_eq!((f.id(), f.data()), (0x000, &[0x80, 0x00][..]));
        let f = nmt(NmtCommand::Stop, 5);
        assert_eq!(f.data(), &[0x02, 0x05]);
        let f = nmt(NmtCommand::ResetNode, 6);
        assert_eq!(f.data(), &[0x81, 0x06]);
        let f = sync();
        assert_eq!((f.id(), f.len()), (0x080, 0));
    }

    #[test]
    fn cob_ids_of_the_predefined_set() {
        assert_eq!(classify(0x000), CobKind::Nmt);
        assert_eq!(classify(0x080), CobKind::Sync);
        assert_eq!(classify(0x083), CobKind::Emcy(3));
        assert_eq!(classify(0x183), CobKind::Tpdo(1, 3));
        assert_eq!(classify(0x284), CobKind::Tpdo(2, 4));
        assert_eq!(classify(0x385), CobKind::Tpdo(3, 5));
        assert_eq!(classify(0x486), CobKind::Tpdo(4, 6));
        assert_eq!(classify(0x203), CobKind::Rpdo(1, 3));
        assert_eq!(classify(0x304), CobKind::Rpdo(2, 4));
        assert_eq!(classify(0x405), CobKind::Rpdo(3, 5));
        assert_eq!(classify(0x506), CobKind::Rpdo(4, 6));
        assert_eq!(classify(0x583), CobKind::SdoResponse(3));
        assert_eq!(classify(0x603), CobKind::SdoRequest(3));
        assert_eq!(classify(0x703), CobKind::Heartbeat(3));
        assert_eq!(classify(0x77F), CobKind::Heartbeat(127));
        assert_eq!(classify(0x700), CobKind::Other(0x700));
    }

    #[test]
    fn sdo_downloads_of_each_size() {
        // 0x6060:00 = 8 (INTEGER8) to node 3.
        let f = sdo_download(3, 0x6060, 0x00, 8, 1);
        assert_eq!(f.id(), 0x603);
        assert_eq!(f.data(), &[0x2F, 0x60, 0x60, 0x00, 0x08, 0x00, 0x00, 0x00]);
        // 0x1017:00 = 100 ms (UNSIGNED16) to node 4.
        let f = sdo_download(4, 0x1017, 0x00, 100, 2);
        assert_eq!(f.id(), 0x604);
        assert_eq!(f.data(), &[0x2B, 0x17, 0x10, 0x00, 0x64, 0x00, 0x00, 0x00]);
        // 0x1600:01 = 0x60400010 (UNSIGNED32) to node 5.
        let f = sdo_download(5, 0x1600, 0x01, 0x6040_0010, 4);
        assert_eq!(f.id(), 0x605);
        assert_eq!(f.data(), &[0x23, 0x00, 0x16, 0x01, 0x10, 0x00, 0x40, 0x60]);
        // Three bytes: command 0x27.
        assert_eq!(sdo_download(1, 0x2000, 0, 0x00AB_CDEF, 3).data()[0], 0x27);
        assert_eq!(mapping_entry(0x607A, 0x00, 32), 0x607A_0020);
        assert_eq!(mapping_entry(0x60C1, 0x01, 32), 0x60C1_0120);
    }

    #[test]
    fn sdo_uploads_and_responses() {
        let f = sdo_upload(3, 0x6041, 0x00);
        assert_eq!(f.id(), 0x603);
        assert_eq!(f.data(), &[0x40, 0x41, 0x60, 0x00, 0, 0, 0, 0]);
        // Download response from node 3.
        let resp = [0x60, 0x60, 0x60, 0x00, 0, 0, 0, 0];
        assert_eq!(
            decode_sdo(3, &resp).unwrap(),
            Sdo::DownloadResponse {
                index: 0x6060,
                subindex: 0
            }
        );
        assert_eq!(sdo_download_response(3, 0x6060, 0).data(), &resp);
        assert_eq!(sdo_download_response(3, 0x6060, 0).id(), 0x583);
        // Upload response of 0x6041 = 0x0237, two bytes: 0x4B.
        let up = [0x4B, 0x41, 0x60, 0x00, 0x37, 0x02, 0x00, 0x00];
        assert_eq!(
            decode_sdo(3, &up).unwrap(),
            Sdo::UploadResponse {
                index: 0x6041,
                subindex: 0,
                value: 0x0237,
                size: 2
            }
        );
        assert_eq!(sdo_upload_response(3, 0x6041, 0, 0x0237, 2).data(), &up);
        // A download request decodes too (the server side).
        assert_eq!(
            decode_sdo(3, &[0x2F, 0x60, 0x60, 0x00, 0x08, 0, 0, 0]).unwrap(),
            Sdo::DownloadRequest {
                index: 0x6060,
                subindex: 0,
                value: 8,
                size: 1
            }
        );
    }

    #[test]
    fn sdo_abort_with_its_code() {
        // Abort of 0x6060:00 with 0x06090030 (invalid value), from node 3.
        let data = [0x80, 0x60, 0x60, 0x00, 0x30, 0x00, 0x09, 0x06];
        assert_eq!(
            decode_sdo(3, &data).unwrap(),
            Sdo::Abort {
                index: 0x6060,
                subindex: 0,
                code: 0x0609_0030
            }
        );
        let f = sdo_abort(0x583, 0x6060, 0, 0x0609_0030);
        assert_eq!((f.id(), f.data()), (0x583, &data[..]));
        assert_eq!(abort_meaning(0x0609_0030), "invalid value for parameter");
        assert_eq!(
            abort_meaning(0x0602_0000),
            "object does not exist in the object dictionary"
        );
        assert_eq!(abort_meaning(0x1234_5678), "unknown abort code");
        let e = Error::SdoAbort {
            node: 3,
            index: 0x6060,
            subindex: 0,
            code: 0x0609_0030,
        };
        assert!(e.to_string().contains("invalid value"), "{e}");
    }

    #[test]
    fn malformed_sdo_is_an_error() {
        assert!(decode_sdo(3, &[0x60, 0x60]).is_err());
        assert!(decode_sdo(3, &[0xE0, 0, 0, 0, 0, 0, 0, 0]).is_err());
    }

    #[test]
    fn emergency_and_heartbeat() {
        // EMCY 0x8611 (following error), register 0x81, from node 4.
        let data = [0x11, 0x86, 0x81, 0, 0, 0, 0, 0];
        let e = Emergency::decode(&data).unwrap();
        assert_eq!((e.code, e.register), (0x8611, 0x81));
        let f = e.encode(4);
        assert_eq!((f.id(), f.data()), (0x084, &data[..]));
        assert_eq!(emcy_meaning(0x8611), "following error");
        assert_eq!(emcy_meaning(0x4310), "temperature");
        assert!(Emergency::decode(&[0x11]).is_none());
        // Classes: the reset, communication warnings, faults by code and by register.
        assert_eq!(classify_emcy(0x0000, 0x00), EmcyClass::Reset);
        for code in [0x8110, 0x8120, 0x8140] {
            assert_eq!(classify_emcy(code, 0x11), EmcyClass::Warning, "{code:#x}");
        }
        for code in [0x8100, 0x8130, 0x8210, 0x8611, 0x8500, 0x8700] {
            assert_eq!(classify_emcy(code, 0x00), EmcyClass::Fault, "{code:#x}");
        }
        assert_eq!(classify_emcy(0x2310, 0x03), EmcyClass::Fault);
        assert_eq!(classify_emcy(0x3210, 0x00), EmcyClass::Warning);
        assert_eq!(classify_emcy(0xFF01, 0x81), EmcyClass::Fault);
        assert_eq!(consumer_heartbeat_entry(1, 500), 0x0001_01F4);
        // Heartbeat of node 5, operational.
        let f = heartbeat(5, NmtState::Operational);
        assert_eq!((f.id(), f.data()), (0x705, &[0x05][..]));
        assert_eq!(NmtState::from_byte(0x7F), Some(NmtState::PreOperational));
        assert_eq!(NmtState::from_byte(0x00), Some(NmtState::BootUp));
        assert_eq!(NmtState::from_byte(0x84), Some(NmtState::Stopped));
        assert_eq!(NmtState::from_byte(0x06), None);
    }
}
