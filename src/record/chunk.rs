//! One MCAP chunk: integrity check, bounded decompression, and the records inside.
//!
//! A complete chunk is checked (CRC, size fields) before any of its records is passed on, so a bad
//! chunk never contributes a message. Uncompressed chunks are checked and framed here; compressed
//! ones go through a fresh mcap sans-io `LinearReader` per chunk with `prevalidate_chunk_crcs`
//! and a `record_length_limit` equal to the chunk's own (bounded) size, which turns the crate's
//! known failure modes on damaged lengths into errors.
//!
//! A chunk cut short by the end of the file is *salvaged*: the complete records before the cut are
//! passed on (truncation removes bytes, it does not alter them; the CRC cannot be checked).

use super::crc32;
use super::framing::{describe, MAX_RECORD_BYTES};
use super::wire::{self, op};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mcap::McapError;
use std::panic::{catch_unwind, AssertUnwindSafe};

/// Why a chunk's records were not (all) passed on.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ChunkProblem {
    /// The records do not match the chunk's CRC; none were passed on.
    BadCrc { saved: u32, calculated: u32 },
    /// Anything else: bad header, undecodable compression, sizes or lengths that do not add up.
    Corrupt(String),
}

/// The chunk header facts worth reporting.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChunkSpan {
    pub message_start_time: u64,
    pub message_end_time: u64,
}

/// Reads the header of a chunk record body, for reports, without decoding it.
pub fn span(body: &[u8]) -> Option<ChunkSpan> {
    let chunk = wire::partial_chunk(body).ok()?;
    Some(ChunkSpan {
        message_start_time: chunk.message_start_time,
        message_end_time: chunk.message_end_time,
    })
}

/// How much of a chunk record the file holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Extent {
    Complete,
    /// The file ends inside the chunk record, whose length field said `declared_len`.
    Cut {
        declared_len: u64,
    },
}

/// Calls `on_record(opcode, body)` for every record inside the chunk whose record body (or, when
/// cut, the part of it in the file) is `body`.
pub fn for_each_record(
    body: &[u8],
    extent: Extent,
    mut on_record: impl FnMut(u8, &[u8]),
) -> Result<(), ChunkProblem> {
    // The mcap crate has panicked on damaged input before (issue 3); a panic that slips through
    // its limits costs this chunk, not the process.
    catch_unwind(AssertUnwindSafe(|| decode(body, extent, &mut on_record))).unwrap_or_else(|_| {
        Err(ChunkProblem::Corrupt(
            "the MCAP library panicked while decoding this chunk".into(),
        ))
    })
}

fn decode(
    body: &[u8],
    extent: Extent,
    on_record: &mut impl FnMut(u8, &[u8]),
) -> Result<(), ChunkProblem> {
    let complete = extent == Extent::Complete;
    let chunk = if complete {
        wire::chunk(body)
    } else {
        wire::partial_chunk(body)
    }
    .map_err(|error| ChunkProblem::Corrupt(error.to_string()))?;
    if chunk.uncompressed_size > MAX_RECORD_BYTES as u64 {
        return Err(ChunkProblem::Corrupt(format!(
            "chunk claims {} bytes uncompressed, more than the {MAX_RECORD_BYTES}-byte limit",
            chunk.uncompressed_size
        )));
    }
    if chunk.compression.is_empty() {
        uncompressed(&chunk, complete, on_record)
    } else {
        compressed(&chunk, body, extent, on_record)
    }
}

fn uncompressed(
    chunk: &wire::ChunkRecord,
    complete: bool,
    on_record: &mut impl FnMut(u8, &[u8]),
) -> Result<(), ChunkProblem> {
    if complete {
        if chunk.records.len() as u64 != chunk.uncompressed_size {
            return Err(ChunkProblem::Corrupt(format!(
                "uncompressed chunk holds {} bytes of records but claims {}",
                chunk.records.len(),
                chunk.uncompressed_size
            )));
        }
        if chunk.uncompressed_crc != 0 {
            let calculated = crc32::update(0, chunk.records);
            if calculated != chunk.uncompressed_crc {
                return Err(ChunkProblem::BadCrc {
                    saved: chunk.uncompressed_crc,
                    calculated,
                });
            }
        }
    }
    for record in wire::Records::new(chunk.records) {
        match record {
            Ok(record) => {
                if complete && record.opcode == 0 {
                    return Err(ChunkProblem::Corrupt(format!(
                        "record with the reserved opcode 0x00 at offset {} inside the chunk",
                        record.offset
                    )));
                }
                on_record(record.opcode, record.body);
            }
            Err(error) if complete => return Err(ChunkProblem::Corrupt(error.to_string())),
            // The record the file was cut in.
            Err(_) => break,
        }
    }
    Ok(())
}

fn compressed(
    chunk: &wire::ChunkRecord,
    body: &[u8],
    extent: Extent,
    on_record: &mut impl FnMut(u8, &[u8]),
) -> Result<(), ChunkProblem> {
    let complete = extent == Extent::Complete;
    let limit = (chunk.uncompressed_size as usize).max(chunk.records.len());
    let options = LinearReaderOptions::default()
        .with_skip_start_magic(true)
        // The stream fed to this reader is the one chunk record, not a file: the real file's end
        // magic is checked by the framing.
        .with_skip_end_magic(true)
        .with_prevalidate_chunk_crcs(complete)
        .with_record_length_limit(limit);
    let mut reader = LinearReader::new_with_options(options);
    // A cut chunk keeps the length it was written with, so the reader decodes what is there and
    // then meets the end of its input.
    let declared_len = match extent {
        Extent::Complete => body.len() as u64,
        Extent::Cut { declared_len } => declared_len,
    };
    let buffer = reader.insert(9 + body.len());
    buffer[0] = op::CHUNK;
    buffer[1..9].copy_from_slice(&declared_len.to_le_bytes());
    buffer[9..].copy_from_slice(body);
    reader.notify_read(9 + body.len());
    let mut at_end = false;
    let mut inner_bytes: u64 = 0;
    loop {
        match reader.next_event() {
            None => break,
            Some(Ok(LinearReadEvent::Record { opcode, data })) => {
                inner_bytes += 9 + data.len() as u64;
                on_record(opcode, data);
                continue;
            }
            Some(Ok(LinearReadEvent::ReadRequest(_))) => {}
            Some(Err(McapError::BadChunkCrc { saved, calculated })) => {
                return Err(ChunkProblem::BadCrc { saved, calculated })
            }
            Some(Err(error)) if complete => {
                return Err(ChunkProblem::Corrupt(format!(
                    "{} chunk: {}",
                    chunk.compression,
                    describe(&error)
                )))
            }
            Some(Err(_)) => break,
        }
        if at_end {
            break;
        }
        at_end = true;
        reader.notify_read(0);
    }
    if complete && inner_bytes != chunk.uncompressed_size {
        return Err(ChunkProblem::Corrupt(format!(
            "{} chunk: its records fill {inner_bytes} of the {} bytes its header claims",
            chunk.compression, chunk.uncompressed_size
        )));
    }
    Ok(())
}
