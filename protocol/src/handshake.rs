//! The `Hello` check: both sides must speak the same protocol version and schema.

use core::fmt;

use crate::{HostHello, PROTOCOL_VERSION, SCHEMA_HASH};

/// The peer speaks another protocol than this build.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct VersionMismatch {
    /// The peer's protocol version.
    pub peer_version: u16,
    /// The peer's schema hash.
    pub peer_schema: u64,
}

impl fmt::Display for VersionMismatch {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "the firmware speaks botlab protocol v{} (schema {:016x}) but this host speaks v{} \
             (schema {:016x}); flash the firmware built from this same botlab checkout \
             (firmware/boards/rp2040: `cargo build --release`, then copy the .uf2 onto the \
             RPI-RP2 drive) or run the host release that matches the firmware",
            self.peer_version, self.peer_schema, PROTOCOL_VERSION, SCHEMA_HASH
        )
    }
}

impl core::error::Error for VersionMismatch {}

/// The host's `Hello` as this build sends it.
pub fn host_hello() -> HostHello {
    HostHello {
        protocol_version: PROTOCOL_VERSION,
        schema_hash: SCHEMA_HASH,
    }
}

/// Checks a peer's `Hello` fields against this build.
pub fn check(peer_version: u16, peer_schema: u64) -> Result<(), VersionMismatch> {
    if peer_version == PROTOCOL_VERSION && peer_schema == SCHEMA_HASH {
        Ok(())
    } else {
        Err(VersionMismatch {
            peer_version,
            peer_schema,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_build_is_compatible() {
        assert!(check(PROTOCOL_VERSION, SCHEMA_HASH).is_ok());
    }

    #[test]
    fn other_version_or_schema_is_refused() {
        assert!(check(PROTOCOL_VERSION + 1, SCHEMA_HASH).is_err());
        assert!(check(PROTOCOL_VERSION, SCHEMA_HASH ^ 1).is_err());
    }
}
