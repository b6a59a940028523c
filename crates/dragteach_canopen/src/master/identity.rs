//! What a node reports about itself at start-up, and the check of it against the
//! configuration.

use super::MasterConfig;
use crate::Error;
use crate::cia402;

/// What a node reports about itself at start-up (`None`: not read, or refused).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Identity {
    /// Device type (0x1000).
    pub device_type: Option<u32>,
    /// Vendor id (0x1018:1).
    pub vendor: Option<u32>,
    /// Product code (0x1018:2).
    pub product: Option<u32>,
    /// Revision number (0x1018:3).
    pub revision: Option<u32>,
    /// Serial number (0x1018:4).
    pub serial: Option<u32>,
    /// Supported drive modes (0x6502).
    pub supported_modes: Option<u32>,
}

impl std::fmt::Display for Identity {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let field = |f: &mut std::fmt::Formatter<'_>, name: &str, v: Option<u32>| match v {
            Some(v) => write!(f, "{name} {v:#010x}"),
            None => write!(f, "{name} -"),
        };
        field(f, "device type", self.device_type)?;
        f.write_str(", ")?;
        field(f, "vendor", self.vendor)?;
        f.write_str(", ")?;
        field(f, "product", self.product)?;
        f.write_str(", ")?;
        field(f, "revision", self.revision)?;
        f.write_str(", serial ")?;
        match self.serial {
            Some(v) => write!(f, "{v}")?,
            None => f.write_str("-")?,
        }
        f.write_str(", modes ")?;
        match self.supported_modes {
            Some(m) => {
                cia402::write_drive_modes(m, f)?;
                write!(f, " ({m:#010x})")
            }
            None => f.write_str("-"),
        }
    }
}

impl Identity {
    /// Checks what the identification of `node` found (after its last upload) against the
    /// configuration: a CiA 402 device, the expected vendor and product, the mode supported.
    pub(super) fn check(&self, node: u8, config: &MasterConfig) -> Result<(), Error> {
        let id = self;
        if let Some(t) = id.device_type
            && (t & 0xFFFF) as u16 != cia402::DEVICE_PROFILE_402
        {
            return Err(Error::NotADrive {
                node,
                device_type: t,
            });
        }
        if let Some(expected) = config.expect_vendor
            && id.vendor != Some(expected)
        {
            return Err(Error::WrongIdentity {
                node,
                field: "vendor id",
                got: id.vendor.unwrap_or(0),
                expected,
            });
        }
        if let Some(first) = config.expect_products.first()
            && !id
                .product
                .is_some_and(|p| config.expect_products.contains(&p))
        {
            return Err(Error::WrongIdentity {
                node,
                field: "product code",
                got: id.product.unwrap_or(0),
                expected: *first,
            });
        }
        if let Some(m) = id.supported_modes
            && m & config.mode.supported_bit() == 0
        {
            return Err(Error::ModeUnsupported {
                node,
                mode: config.mode.value(),
                supported: m,
            });
        }
        Ok(())
    }
}
