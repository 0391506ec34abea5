//! CRC-32 (IEEE 802.3, the checksum MCAP uses), for the checks the reader makes itself: the summary
//! section and uncompressed chunks. Compressed chunks are checked inside mcap's reader.

/// Byte-at-a-time lookup table, built at compile time.
const TABLE: [u32; 256] = {
    let mut table = [0u32; 256];
    let mut index = 0;
    while index < 256 {
        let mut crc = index as u32;
        let mut bit = 0;
        while bit < 8 {
            crc = if crc & 1 == 1 {
                0xEDB8_8320 ^ (crc >> 1)
            } else {
                crc >> 1
            };
            bit += 1;
        }
        table[index] = crc;
        index += 1;
    }
    table
};

/// Continues a CRC over more bytes: `update(update(0, a), b)` is the CRC of `a` followed by `b`.
pub fn update(crc: u32, bytes: &[u8]) -> u32 {
    let mut crc = !crc;
    for &byte in bytes {
        crc = TABLE[((crc ^ u32::from(byte)) & 0xFF) as usize] ^ (crc >> 8);
    }
    !crc
}

#[cfg(test)]
mod tests {
    use super::update;

    #[test]
    fn matches_the_standard_check_value() {
        // The catalogued check value of CRC-32/ISO-HDLC for the ASCII digits 1–9.
        assert_eq!(update(0, b"123456789"), 0xCBF4_3926);
    }

    #[test]
    fn can_be_continued_across_pieces() {
        assert_eq!(update(update(0, b"1234"), b"56789"), 0xCBF4_3926);
        assert_eq!(update(0, b""), 0);
    }
}
