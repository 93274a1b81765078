//! The frame check sequence: CRC-32C (Castagnoli), as catalogued by the `crc` crate.
//!
//! Parameters (Rocksoft model): width 32, poly `0x1EDC6F41`, init `0xFFFFFFFF`, refin true,
//! refout true, xorout `0xFFFFFFFF`, check (`"123456789"`) `0xE3069283`. It is computed over
//! header + payload and sent little-endian after the payload.

/// The CRC algorithm of the link.
pub const LINK_CRC: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISCSI);

/// CRC-32C of `bytes`.
pub fn crc32c(bytes: &[u8]) -> u32 {
    LINK_CRC.checksum(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn check_value_matches_the_catalogue() {
        assert_eq!(crc32c(b"123456789"), 0xE306_9283);
    }

    #[test]
    fn a_flipped_bit_changes_the_crc() {
        let a = crc32c(&[1, 2, 3, 4]);
        let b = crc32c(&[1, 2, 3, 5]);
        assert_ne!(a, b);
    }
}
