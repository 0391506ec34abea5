//! Bounds-checked parsing of the MCAP records the reader needs, borrowing from the record bytes.
//!
//! The mcap crate's own record parser pre-allocates strings from their untrusted 32-bit length
//! field (up to 4 GiB for one corrupted length) and slices attachments without checking, so a
//! damaged record could abort the process. Here every length is checked against the bytes that are
//! actually there before anything is sliced, and nothing is allocated from a length field.

pub use mcap::records::op;

/// A record body that does not hold what its opcode promises.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct WireError(pub String);

type Result<T> = std::result::Result<T, WireError>;

/// A little-endian reader over one record body that never reads past its end.
struct Fields<'a> {
    data: &'a [u8],
    what: &'static str,
}

impl<'a> Fields<'a> {
    fn new(data: &'a [u8], what: &'static str) -> Self {
        Fields { data, what }
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8]> {
        if n > self.data.len() {
            return Err(WireError(format!(
                "{} record is too short: needs {n} more bytes, {} left",
                self.what,
                self.data.len()
            )));
        }
        let (head, tail) = self.data.split_at(n);
        self.data = tail;
        Ok(head)
    }

    fn array<const N: usize>(&mut self) -> Result<[u8; N]> {
        let bytes = self.take(N)?;
        let mut array = [0u8; N];
        array.copy_from_slice(bytes);
        Ok(array)
    }

    fn u16(&mut self) -> Result<u16> {
        self.array().map(u16::from_le_bytes)
    }

    fn u32(&mut self) -> Result<u32> {
        self.array().map(u32::from_le_bytes)
    }

    fn u64(&mut self) -> Result<u64> {
        self.array().map(u64::from_le_bytes)
    }

    fn length(&mut self, len: u64) -> Result<usize> {
        usize::try_from(len).map_err(|_| WireError(format!("{} length {len} too large", self.what)))
    }

    fn bytes_u32(&mut self) -> Result<&'a [u8]> {
        let len = self.u32()?;
        let len = self.length(u64::from(len))?;
        self.take(len)
    }

    fn string(&mut self) -> Result<&'a str> {
        let bytes = self.bytes_u32()?;
        std::str::from_utf8(bytes).map_err(|_| {
            WireError(format!(
                "{} record holds a string that is not UTF-8",
                self.what
            ))
        })
    }

    fn string_map(&mut self) -> Result<Vec<(&'a str, &'a str)>> {
        let map_bytes = self.bytes_u32()?;
        let mut inner = Fields::new(map_bytes, self.what);
        let mut entries = Vec::new();
        while !inner.data.is_empty() {
            let key = inner.string()?;
            let value = inner.string()?;
            entries.push((key, value));
        }
        Ok(entries)
    }
}

/// MCAP Schema record.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SchemaRecord<'a> {
    pub id: u16,
    pub name: &'a str,
    pub encoding: &'a str,
    /// The schema text, in `encoding`; routing is by name, decoders may read it.
    pub data: &'a [u8],
}

pub fn schema(body: &[u8]) -> Result<SchemaRecord<'_>> {
    let mut fields = Fields::new(body, "Schema");
    let id = fields.u16()?;
    let name = fields.string()?;
    let encoding = fields.string()?;
    let data = fields.bytes_u32()?;
    Ok(SchemaRecord {
        id,
        name,
        encoding,
        data,
    })
}

/// MCAP Channel record.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelRecord<'a> {
    pub id: u16,
    /// 0 = no schema.
    pub schema_id: u16,
    pub topic: &'a str,
    pub message_encoding: &'a str,
}

pub fn channel(body: &[u8]) -> Result<ChannelRecord<'_>> {
    let mut fields = Fields::new(body, "Channel");
    let id = fields.u16()?;
    let schema_id = fields.u16()?;
    let topic = fields.string()?;
    let message_encoding = fields.string()?;
    fields.string_map()?;
    Ok(ChannelRecord {
        id,
        schema_id,
        topic,
        message_encoding,
    })
}

/// MCAP Message record.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MessageRecord<'a> {
    pub channel_id: u16,
    pub log_time: u64,
    pub data: &'a [u8],
}

pub fn message(body: &[u8]) -> Result<MessageRecord<'_>> {
    // channel id (2 bytes), sequence (4), log time (8), publish time (8), then the payload. Read
    // in place: this runs for every message.
    let Some(header) = body.get(..22) else {
        return Err(WireError(format!(
            "Message record is too short: {} bytes, its header alone takes 22",
            body.len()
        )));
    };
    Ok(MessageRecord {
        channel_id: u16::from_le_bytes([header[0], header[1]]),
        log_time: u64::from_le_bytes(header[6..14].try_into().expect("8 bytes")),
        data: &body[22..],
    })
}

/// MCAP Chunk record: its header and its (possibly compressed) records field.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChunkRecord<'a> {
    pub message_start_time: u64,
    pub message_end_time: u64,
    pub uncompressed_size: u64,
    pub uncompressed_crc: u32,
    pub compression: &'a str,
    pub records: &'a [u8],
}

pub fn chunk(body: &[u8]) -> Result<ChunkRecord<'_>> {
    chunk_with(body, false)
}

/// The start of a chunk record cut short by the end of the file: the header must be whole, the
/// records field is whatever is there.
pub fn partial_chunk(body: &[u8]) -> Result<ChunkRecord<'_>> {
    chunk_with(body, true)
}

fn chunk_with(body: &[u8], partial: bool) -> Result<ChunkRecord<'_>> {
    let mut fields = Fields::new(body, "Chunk");
    let message_start_time = fields.u64()?;
    let message_end_time = fields.u64()?;
    let uncompressed_size = fields.u64()?;
    let uncompressed_crc = fields.u32()?;
    let compression = fields.string()?;
    let compressed_size = fields.u64()?;
    let compressed_size = fields.length(compressed_size)?;
    let available = fields.data.len();
    let records = fields.take(if partial {
        compressed_size.min(available)
    } else {
        compressed_size
    })?;
    Ok(ChunkRecord {
        message_start_time,
        message_end_time,
        uncompressed_size,
        uncompressed_crc,
        compression,
        records,
    })
}

/// MCAP Metadata record.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MetadataRecord<'a> {
    pub name: &'a str,
    /// Key/value pairs in file order.
    pub entries: Vec<(&'a str, &'a str)>,
}

pub fn metadata(body: &[u8]) -> Result<MetadataRecord<'_>> {
    let mut fields = Fields::new(body, "Metadata");
    let name = fields.string()?;
    let entries = fields.string_map()?;
    Ok(MetadataRecord { name, entries })
}

/// The part of an MCAP Chunk Index record the reader uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChunkIndexRecord {
    pub message_start_time: u64,
    pub message_end_time: u64,
    pub chunk_start_offset: u64,
    pub chunk_length: u64,
    /// Bytes of the message index records that follow the chunk.
    pub message_index_length: u64,
}

pub fn chunk_index(body: &[u8]) -> Result<ChunkIndexRecord> {
    let mut fields = Fields::new(body, "ChunkIndex");
    let message_start_time = fields.u64()?;
    let message_end_time = fields.u64()?;
    let chunk_start_offset = fields.u64()?;
    let chunk_length = fields.u64()?;
    // The map of message index offsets per channel; their total length comes next.
    fields.bytes_u32()?;
    let message_index_length = fields.u64()?;
    Ok(ChunkIndexRecord {
        message_start_time,
        message_end_time,
        chunk_start_offset,
        chunk_length,
        message_index_length,
    })
}

/// MCAP Message Index record: where one channel's messages lie in the chunk before it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MessageIndexRecord {
    pub channel_id: u16,
    /// `(log_time, offset inside the chunk's records)`, one per message.
    pub entries: Vec<(u64, u64)>,
}

/// Eight little-endian bytes, as the caller's `split_at(8)` of a 16-byte entry gives them.
fn le_u64(bytes: &[u8]) -> u64 {
    let mut array = [0u8; 8];
    array.copy_from_slice(bytes);
    u64::from_le_bytes(array)
}

pub fn message_index(body: &[u8]) -> Result<MessageIndexRecord> {
    let mut fields = Fields::new(body, "MessageIndex");
    let channel_id = fields.u16()?;
    let entry_bytes = fields.bytes_u32()?;
    // Whole entries are read 16 bytes at a time, without a length check per field: a chunk's
    // index has one entry per message, and reading them field by field cost some 30
    // instructions each.
    let whole = entry_bytes.chunks_exact(16);
    let mut cut = Fields::new(whole.remainder(), "MessageIndex");
    let entries = whole
        .map(|entry| {
            let (log_time, offset) = entry.split_at(8);
            (le_u64(log_time), le_u64(offset))
        })
        .collect();
    // A cut entry at the end is read field by field, so that it fails with the error it always
    // did ("needs 8 more bytes").
    if !cut.data.is_empty() {
        cut.u64()?;
        cut.u64()?;
    }
    Ok(MessageIndexRecord {
        channel_id,
        entries,
    })
}

/// The message counts of an MCAP Statistics record.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StatisticsRecord {
    pub message_count: u64,
    /// `(channel id, messages)`.
    pub channel_message_counts: Vec<(u16, u64)>,
}

pub fn statistics(body: &[u8]) -> Result<StatisticsRecord> {
    let mut fields = Fields::new(body, "Statistics");
    let message_count = fields.u64()?;
    // schema count (2), channel count (4), attachment, metadata and chunk counts (4 each),
    // message start and end time (8 each).
    fields.take(2 + 4 * 4 + 8 * 2)?;
    let mut inner = Fields::new(fields.bytes_u32()?, "Statistics");
    let mut channel_message_counts = Vec::with_capacity(inner.data.len() / 10);
    while !inner.data.is_empty() {
        channel_message_counts.push((inner.u16()?, inner.u64()?));
    }
    Ok(StatisticsRecord {
        message_count,
        channel_message_counts,
    })
}

/// MCAP Metadata Index record.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MetadataIndexRecord<'a> {
    pub offset: u64,
    pub length: u64,
    pub name: &'a str,
}

pub fn metadata_index(body: &[u8]) -> Result<MetadataIndexRecord<'_>> {
    let mut fields = Fields::new(body, "MetadataIndex");
    let offset = fields.u64()?;
    let length = fields.u64()?;
    let name = fields.string()?;
    Ok(MetadataIndexRecord {
        offset,
        length,
        name,
    })
}

/// MCAP Footer record.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FooterRecord {
    pub summary_start: u64,
    pub summary_offset_start: u64,
    pub summary_crc: u32,
}

pub fn footer(body: &[u8]) -> Result<FooterRecord> {
    let mut fields = Fields::new(body, "Footer");
    Ok(FooterRecord {
        summary_start: fields.u64()?,
        summary_offset_start: fields.u64()?,
        summary_crc: fields.u32()?,
    })
}

/// One record of a run of records held in memory (a chunk's contents, the summary section).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RawRecord<'a> {
    pub opcode: u8,
    pub body: &'a [u8],
    /// Offset of the record's opcode within the run.
    pub offset: usize,
}

/// Iterates over `opcode, u64 length, body` records; stops at the first record that does not fit.
pub struct Records<'a> {
    data: &'a [u8],
    offset: usize,
    failed: bool,
}

impl<'a> Records<'a> {
    pub fn new(data: &'a [u8]) -> Self {
        Records {
            data,
            offset: 0,
            failed: false,
        }
    }
}

impl<'a> Iterator for Records<'a> {
    type Item = Result<RawRecord<'a>>;

    /// Inlined into the loops over a chunk's records, which call it once per message.
    #[inline]
    fn next(&mut self) -> Option<Self::Item> {
        if self.failed || self.offset >= self.data.len() {
            return None;
        }
        let rest = &self.data[self.offset..];
        // Runs once per message: read the header in place, and build an error only on failure.
        if let Some(header) = rest.get(..9) {
            let opcode = header[0];
            let len = u64::from_le_bytes(header[1..9].try_into().expect("8 bytes"));
            if len <= (rest.len() - 9) as u64 {
                let len = len as usize;
                let record = RawRecord {
                    opcode,
                    body: &rest[9..9 + len],
                    offset: self.offset,
                };
                self.offset += 9 + len;
                return Some(Ok(record));
            }
            self.failed = true;
            return Some(Err(WireError(format!(
                "at offset {}: record with opcode {opcode:#04x} claims {len} bytes, only {} \
                 remain",
                self.offset,
                rest.len() - 9
            ))));
        }
        self.failed = true;
        Some(Err(WireError(format!(
            "at offset {}: {} bytes left, too few for a record's 9-byte opcode and length",
            self.offset,
            rest.len()
        ))))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn string(s: &str) -> Vec<u8> {
        let mut out = (s.len() as u32).to_le_bytes().to_vec();
        out.extend_from_slice(s.as_bytes());
        out
    }

    #[test]
    fn parses_a_channel_with_metadata() {
        let mut body = Vec::new();
        body.extend_from_slice(&7u16.to_le_bytes());
        body.extend_from_slice(&2u16.to_le_bytes());
        body.extend(string("/audio"));
        body.extend(string("json"));
        let mut map = string("k");
        map.extend(string("v"));
        body.extend_from_slice(&(map.len() as u32).to_le_bytes());
        body.extend(map);
        let parsed = channel(&body).expect("valid channel");
        assert_eq!(
            parsed,
            ChannelRecord {
                id: 7,
                schema_id: 2,
                topic: "/audio",
                message_encoding: "json"
            }
        );
    }

    #[test]
    fn a_string_length_beyond_the_record_is_an_error_not_an_allocation() {
        let mut body = Vec::new();
        body.extend_from_slice(&1u16.to_le_bytes());
        body.extend_from_slice(&u32::MAX.to_le_bytes());
        body.extend_from_slice(b"abc");
        assert!(schema(&body).is_err());
    }

    #[test]
    fn a_chunk_whose_compressed_size_exceeds_its_record_is_an_error() {
        let mut body = Vec::new();
        for value in [1u64, 2, 10] {
            body.extend_from_slice(&value.to_le_bytes());
        }
        body.extend_from_slice(&0u32.to_le_bytes());
        body.extend(string(""));
        body.extend_from_slice(&u64::MAX.to_le_bytes());
        body.extend_from_slice(&[0; 10]);
        assert!(chunk(&body).is_err());
    }

    #[test]
    fn records_stop_at_a_record_that_does_not_fit() {
        let mut data = vec![op::MESSAGE];
        data.extend_from_slice(&2u64.to_le_bytes());
        data.extend_from_slice(&[1, 2]);
        data.push(op::MESSAGE);
        data.extend_from_slice(&(1u64 << 62).to_le_bytes());
        data.extend_from_slice(&[0; 4]);
        let records: Vec<_> = Records::new(&data).collect();
        assert_eq!(records.len(), 2);
        assert_eq!(
            records[0],
            Ok(RawRecord {
                opcode: op::MESSAGE,
                body: &[1, 2],
                offset: 0
            })
        );
        assert!(records[1].is_err());
        // A header cut short is an error too, and the last item.
        let cut = [op::MESSAGE, 2, 0];
        let records: Vec<_> = Records::new(&cut).collect();
        assert_eq!(records.len(), 1);
        assert!(records[0].is_err());
    }

    #[test]
    fn a_message_is_read_from_its_fixed_header() {
        let mut body = Vec::new();
        body.extend_from_slice(&7u16.to_le_bytes());
        body.extend_from_slice(&3u32.to_le_bytes());
        body.extend_from_slice(&1_000u64.to_le_bytes());
        body.extend_from_slice(&2_000u64.to_le_bytes());
        body.extend_from_slice(b"{}");
        let record = message(&body).unwrap();
        assert_eq!((record.channel_id, record.log_time), (7, 1_000));
        assert_eq!(record.data, b"{}");
        assert_eq!(message(&body[..22]).unwrap().data, b"");
        assert!(message(&body[..21]).is_err());
    }

    /// MCAP's MessageIndex: channel id (u16), then a u32 byte length of (log time u64, offset
    /// u64) entries.
    #[test]
    fn a_message_index_is_read_entry_by_entry_and_a_cut_entry_is_an_error() {
        let mut body = Vec::new();
        body.extend_from_slice(&3u16.to_le_bytes());
        body.extend_from_slice(&32u32.to_le_bytes());
        for value in [10u64, 0, 20, 47] {
            body.extend_from_slice(&value.to_le_bytes());
        }
        let index = message_index(&body).unwrap();
        assert_eq!(
            (index.channel_id, index.entries),
            (3, vec![(10, 0), (20, 47)])
        );
        // One entry and 12 bytes of a second: its log time is there, its offset 4 bytes short.
        let mut cut = body[..2].to_vec();
        cut.extend_from_slice(&28u32.to_le_bytes());
        cut.extend_from_slice(&body[6..34]);
        assert_eq!(
            message_index(&cut).map(|index| index.entries),
            Err(WireError(
                "MessageIndex record is too short: needs 8 more bytes, 4 left".into()
            ))
        );
        let mut cut = body[..2].to_vec();
        cut.extend_from_slice(&21u32.to_le_bytes());
        cut.extend_from_slice(&body[6..27]);
        assert_eq!(
            message_index(&cut).map(|index| index.entries),
            Err(WireError(
                "MessageIndex record is too short: needs 8 more bytes, 5 left".into()
            ))
        );
    }
}
