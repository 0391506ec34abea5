//! What the end of an MCAP file says about the rest: the footer, and from the summary section the
//! chunk indexes (for log-time ordering and for resuming after damage), the metadata indexes (to
//! find `tgm.session` without a scan), the schema and channel records (so that a chunk lost to
//! damage does not take the definitions of later chunks' channels with it) and the Statistics
//! record (to check that every message the file counts was read).
//!
//! The summary is trusted only as far as it checks out: its CRC must match, every offset must lie
//! inside the file, and anything that does not fit is reported and ignored (the reader then falls
//! back to a linear scan ordered by the stream watermark, `order`).

use super::framing::{MAGIC_LEN, MAX_RECORD_BYTES};
use super::wire::{self, op};
use std::io::{Read, Seek, SeekFrom};

/// Footer record (opcode, length, 20-byte body) plus the end magic.
const FOOTER_AND_MAGIC_LEN: u64 = 1 + 8 + 20 + MAGIC_LEN;

/// One chunk as the summary lists it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct IndexedChunk {
    pub offset: u64,
    /// Of the chunk record.
    pub length: u64,
    pub message_start_time: u64,
    pub message_end_time: u64,
    /// Of the message index records right after the chunk.
    pub message_index_length: u64,
}

/// One metadata record as the summary lists it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct IndexedMetadata {
    pub offset: u64,
    pub length: u64,
}

/// What was learnt from the end of the file.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct SummaryFacts {
    /// The file ends with a well-formed footer and the end magic.
    pub has_footer: bool,
    /// A summary section was present and usable.
    pub has_summary: bool,
    /// Chunks in file order. Empty when the summary lists none.
    pub chunks: Vec<IndexedChunk>,
    /// `tgm.session` metadata records listed by the summary, in file order.
    pub session_metadata: Vec<IndexedMetadata>,
    /// How many metadata index records the summary holds (any name). Zero means the writer did not
    /// index metadata, so a scan is needed to know whether `tgm.session` exists.
    pub metadata_indexes: usize,
    /// The summary's schema and channel records, `(opcode, file offset, body)`, schemas first.
    pub definitions: Vec<(u8, u64, Vec<u8>)>,
    pub statistics: Option<wire::StatisticsRecord>,
    /// Problems with the summary itself (it is then ignored), for a diagnostic.
    pub problems: Vec<String>,
}

/// Reads the footer and the summary section, if any. Only I/O errors are `Err`.
pub fn read(
    file: &mut (impl Read + Seek),
    file_len: u64,
    session_name: &str,
) -> std::io::Result<SummaryFacts> {
    let mut facts = SummaryFacts::default();
    if file_len < MAGIC_LEN + FOOTER_AND_MAGIC_LEN {
        return Ok(facts);
    }
    let footer_offset = file_len - FOOTER_AND_MAGIC_LEN;
    let mut tail = [0u8; FOOTER_AND_MAGIC_LEN as usize];
    file.seek(SeekFrom::Start(footer_offset))?;
    file.read_exact(&mut tail)?;
    let (footer_record, magic) = tail.split_at(tail.len() - MAGIC_LEN as usize);
    let framed_as_footer =
        footer_record[0] == op::FOOTER && footer_record[1..9] == 20u64.to_le_bytes();
    if magic != mcap::MAGIC || !framed_as_footer {
        return Ok(facts);
    }
    let Ok(footer) = wire::footer(&footer_record[9..]) else {
        return Ok(facts);
    };
    facts.has_footer = true;
    if footer.summary_start == 0 {
        return Ok(facts);
    }
    if footer.summary_start < MAGIC_LEN || footer.summary_start > footer_offset {
        facts.problems.push(format!(
            "the footer's summary start {} lies outside the file",
            footer.summary_start
        ));
        return Ok(facts);
    }
    let summary_len = footer_offset - footer.summary_start;
    if summary_len > MAX_RECORD_BYTES as u64 {
        facts.problems.push(format!(
            "the summary section is {summary_len} bytes, more than the {MAX_RECORD_BYTES}-byte limit"
        ));
        return Ok(facts);
    }
    let mut summary = vec![0u8; summary_len as usize];
    file.seek(SeekFrom::Start(footer.summary_start))?;
    file.read_exact(&mut summary)?;
    if footer.summary_crc != 0 {
        // The CRC covers the footer up to and including its summary_offset_start field.
        let mut crc = crc32fast::Hasher::new();
        crc.update(&summary);
        crc.update(&footer_record[..9 + 16]);
        let calculated = crc.finalize();
        if calculated != footer.summary_crc {
            facts.problems.push(format!(
                "summary section CRC mismatch (saved {:08x}, calculated {calculated:08x})",
                footer.summary_crc
            ));
            return Ok(facts);
        }
    }
    match parse_summary(&summary, footer.summary_start, session_name) {
        Ok(parsed) => {
            facts.has_summary = true;
            facts.chunks = parsed.chunks;
            facts.session_metadata = parsed.session_metadata;
            facts.metadata_indexes = parsed.metadata_indexes;
            facts.definitions = parsed.definitions;
            facts.statistics = parsed.statistics;
        }
        Err(problem) => facts.problems.push(problem),
    }
    Ok(facts)
}

struct ParsedSummary {
    chunks: Vec<IndexedChunk>,
    session_metadata: Vec<IndexedMetadata>,
    metadata_indexes: usize,
    definitions: Vec<(u8, u64, Vec<u8>)>,
    statistics: Option<wire::StatisticsRecord>,
}

fn parse_summary(
    summary: &[u8],
    summary_start: u64,
    session_name: &str,
) -> Result<ParsedSummary, String> {
    let mut parsed = ParsedSummary {
        chunks: Vec::new(),
        session_metadata: Vec::new(),
        metadata_indexes: 0,
        definitions: Vec::new(),
        statistics: None,
    };
    let in_data_section = |offset: u64, length: u64| {
        offset >= MAGIC_LEN && offset.saturating_add(length) <= summary_start
    };
    for record in wire::Records::new(summary) {
        let record = record.map_err(|error| format!("summary section: {error}"))?;
        match record.opcode {
            op::CHUNK_INDEX => {
                let index = wire::chunk_index(record.body)
                    .map_err(|error| format!("summary section: {error}"))?;
                let with_message_indexes = index
                    .chunk_length
                    .saturating_add(index.message_index_length);
                if !in_data_section(index.chunk_start_offset, with_message_indexes) {
                    return Err(format!(
                        "a chunk index points outside the data section (offset {}, length {})",
                        index.chunk_start_offset, with_message_indexes
                    ));
                }
                parsed.chunks.push(IndexedChunk {
                    offset: index.chunk_start_offset,
                    length: index.chunk_length,
                    message_start_time: index.message_start_time,
                    message_end_time: index.message_end_time,
                    message_index_length: index.message_index_length,
                });
            }
            op::METADATA_INDEX => {
                let index = wire::metadata_index(record.body)
                    .map_err(|error| format!("summary section: {error}"))?;
                parsed.metadata_indexes += 1;
                if index.name != session_name {
                    continue;
                }
                if !in_data_section(index.offset, index.length) {
                    return Err(format!(
                        "the {session_name} metadata index points outside the data section \
                         (offset {}, length {})",
                        index.offset, index.length
                    ));
                }
                parsed.session_metadata.push(IndexedMetadata {
                    offset: index.offset,
                    length: index.length,
                });
            }
            op::SCHEMA | op::CHANNEL => parsed.definitions.push((
                record.opcode,
                summary_start + record.offset as u64,
                record.body.to_vec(),
            )),
            op::STATISTICS => {
                let statistics = wire::statistics(record.body)
                    .map_err(|error| format!("summary section: {error}"))?;
                parsed.statistics = Some(statistics);
            }
            _ => {}
        }
    }
    // Schemas first, so that a channel's schema is known when the channel is registered.
    parsed
        .definitions
        .sort_by_key(|(opcode, _, _)| *opcode != op::SCHEMA);
    parsed.chunks.sort_by_key(|chunk| chunk.offset);
    parsed
        .session_metadata
        .sort_by_key(|metadata| metadata.offset);
    Ok(parsed)
}

/// An indexed chunk in the order chunks are read when file order is not log-time order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChunkToRead {
    pub chunk: IndexedChunk,
    /// The reorder buffer's position just before the chunk's first message: the chunk's place
    /// in file order times 2^32 (its records are at most `MAX_RECORD_BYTES`, 2^27 bytes, so it
    /// holds fewer than 2^32 messages). Positions so follow file order, whatever order the chunks
    /// are read in, and ties in log time keep file order.
    pub position_before: u64,
}

/// The indexed chunks in the order they are read when file order is not log-time order: by
/// `message_start_time`, ties in file order, whether or not they overlap. Read in this order,
/// with the next chunk's start time as the watermark, a chunk's events wait only for the chunks
/// that overlap it in time, so the reorder buffer holds the overlap, not everything written
/// before the earliest chunk (read in file order, a session written back to front would wait
/// whole in the buffer, and every channel would step back at each chunk). `None` when file order
/// already is that order (the file is then read as a stream), or when the summary does not define
/// the channels, since chunks read out of file order may use channels that a later chunk in the
/// file defines.
pub fn start_time_order(facts: &SummaryFacts) -> Option<Vec<ChunkToRead>> {
    let in_order = facts
        .chunks
        .windows(2)
        .all(|pair| pair[0].message_start_time <= pair[1].message_start_time);
    let defines_channels = facts
        .definitions
        .iter()
        .any(|(opcode, _, _)| *opcode == op::CHANNEL);
    if in_order || !defines_channels {
        return None;
    }
    // `facts.chunks` is in file order.
    let mut order: Vec<ChunkToRead> = (0u64..)
        .zip(&facts.chunks)
        .map(|(place, chunk)| ChunkToRead {
            chunk: *chunk,
            position_before: place.saturating_mul(1 << 32),
        })
        .collect();
    order.sort_by_key(|read| (read.chunk.message_start_time, read.chunk.offset));
    Some(order)
}

/// Reads one indexed record whole (bounded by the summary's own checks and [`MAX_RECORD_BYTES`])
/// and returns its opcode and body.
pub fn read_indexed_record(
    file: &mut (impl Read + Seek),
    offset: u64,
    length: u64,
) -> std::io::Result<Option<(u8, Vec<u8>)>> {
    if !(9..=MAX_RECORD_BYTES as u64).contains(&length) {
        return Ok(None);
    }
    let mut record = vec![0u8; length as usize];
    file.seek(SeekFrom::Start(offset))?;
    file.read_exact(&mut record)?;
    let opcode = record[0];
    let mut len_bytes = [0u8; 8];
    len_bytes.copy_from_slice(&record[1..9]);
    if u64::from_le_bytes(len_bytes) != length - 9 {
        return Ok(None);
    }
    record.drain(..9);
    Ok(Some((opcode, record)))
}
