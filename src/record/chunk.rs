//! One MCAP chunk: integrity check, bounded decompression, and the records inside.
//!
//! A complete chunk is checked (sizes, CRC) before any of its records is passed on, so a bad
//! chunk never contributes a message. Decompression is one call into a buffer kept from chunk to
//! chunk, never larger than the chunk's own `uncompressed_size` (itself capped at the record
//! limit). mcap's `LinearReader` did this job before; it zero-fills its buffer for every chunk and
//! streams zstd through a window that it then copies out, which cost as many instructions as all
//! of `tgm`'s features (BENCHMARKS.md), and it lends records one at a time, so the reorder buffer
//! could not learn whether a chunk's messages are in log-time order before the first one arrived.
//!
//! A chunk cut short by the end of the file is *salvaged* when it is uncompressed: the complete
//! records before the cut are passed on (truncation removes bytes, it does not alter them; the CRC
//! cannot be checked). A compressed chunk cut short is lost whole, since its compressed stream
//! stops mid-frame (Python's `mcap` reader loses it too).

use super::framing::MAX_RECORD_BYTES;
use super::wire::{self, op};
use std::io::Read;

/// Why a chunk's records were not (all) passed on.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ChunkProblem {
    /// The records do not match the chunk's CRC; none were passed on.
    #[error("the chunk fails its CRC (saved {saved:08x}, calculated {calculated:08x})")]
    BadCrc { saved: u32, calculated: u32 },
    /// Anything else: bad header, undecodable compression, sizes or lengths that do not add up.
    #[error("{0}")]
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
    /// The file ends inside the chunk record.
    Cut,
}

/// Decompresses chunks, reusing its buffer and zstd context from one chunk to the next.
#[derive(Default)]
pub struct ChunkDecoder {
    buffer: Vec<u8>,
    zstd: Option<zstd::bulk::Decompressor<'static>>,
}

impl ChunkDecoder {
    /// The records of the chunk whose record body (or, when cut, the part of it in the file) is
    /// `body`, as one run of `opcode, u64 length, body` records: checked against the chunk's
    /// sizes and CRC when the chunk is complete.
    pub fn records<'a>(
        &'a mut self,
        body: &'a [u8],
        extent: Extent,
    ) -> Result<&'a [u8], ChunkProblem> {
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
        let size = chunk.uncompressed_size as usize;
        let records = match (chunk.compression, extent) {
            ("", Extent::Cut) => return Ok(chunk.records),
            ("", Extent::Complete) => chunk.records,
            (_, Extent::Cut) => return Ok(&[]),
            ("zstd", Extent::Complete) => self.zstd(chunk.records, size)?,
            ("lz4", Extent::Complete) => self.lz4(chunk.records, size)?,
            (other, Extent::Complete) => {
                return Err(ChunkProblem::Corrupt(format!(
                    "the chunk's compression {other:?} is not one MCAP defines (zstd, lz4)"
                )))
            }
        };
        if records.len() != size {
            let what = if chunk.compression.is_empty() {
                "holds".to_owned()
            } else {
                format!("decompresses ({}) to", chunk.compression)
            };
            return Err(ChunkProblem::Corrupt(format!(
                "the chunk {what} {} bytes of records but claims {size}",
                records.len(),
            )));
        }
        if chunk.uncompressed_crc != 0 {
            let calculated = crc32fast::hash(records);
            if calculated != chunk.uncompressed_crc {
                return Err(ChunkProblem::BadCrc {
                    saved: chunk.uncompressed_crc,
                    calculated,
                });
            }
        }
        Ok(records)
    }

    fn zstd(&mut self, compressed: &[u8], size: usize) -> Result<&[u8], ChunkProblem> {
        let corrupt = |error: std::io::Error| ChunkProblem::Corrupt(format!("zstd chunk: {error}"));
        let decompressor = match &mut self.zstd {
            Some(decompressor) => decompressor,
            None => self
                .zstd
                .insert(zstd::bulk::Decompressor::new().map_err(corrupt)?),
        };
        self.buffer.clear();
        // The output goes into the spare capacity (no zero-filling), and never beyond it: a
        // chunk that decompresses to more than it claims fails here.
        self.buffer.reserve_exact(size);
        decompressor
            .decompress_to_buffer(compressed, &mut self.buffer)
            .map_err(corrupt)?;
        Ok(&self.buffer)
    }

    fn lz4(&mut self, compressed: &[u8], size: usize) -> Result<&[u8], ChunkProblem> {
        let corrupt = |error: std::io::Error| ChunkProblem::Corrupt(format!("lz4 chunk: {error}"));
        self.buffer.clear();
        self.buffer.reserve_exact(size);
        // One byte more than claimed is enough to tell that the chunk holds too much.
        lz4::Decoder::new(compressed)
            .map_err(corrupt)?
            .take(size as u64 + 1)
            .read_to_end(&mut self.buffer)
            .map_err(corrupt)?;
        Ok(&self.buffer)
    }
}

/// Whether the messages in a run of records come in log-time order (ties allowed), read from the
/// records' headers alone; a run whose framing breaks off counts as not in order.
pub fn messages_in_log_time_order(records: &[u8]) -> bool {
    let mut latest = 0u64;
    for record in wire::Records::new(records) {
        let Ok(record) = record else { return false };
        if record.opcode != op::MESSAGE {
            continue;
        }
        // channel id (2 bytes), sequence (4), then the log time.
        let Some(log_time) = record.body.get(6..14) else {
            return false;
        };
        let log_time = u64::from_le_bytes(log_time.try_into().expect("8 bytes"));
        if log_time < latest {
            return false;
        }
        latest = log_time;
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(opcode: u8, body: &[u8]) -> Vec<u8> {
        let mut bytes = vec![opcode];
        bytes.extend_from_slice(&(body.len() as u64).to_le_bytes());
        bytes.extend_from_slice(body);
        bytes
    }

    fn message(log_time: u64) -> Vec<u8> {
        let mut body = Vec::new();
        body.extend_from_slice(&1u16.to_le_bytes());
        body.extend_from_slice(&0u32.to_le_bytes());
        body.extend_from_slice(&log_time.to_le_bytes());
        body.extend_from_slice(&log_time.to_le_bytes());
        body.extend_from_slice(b"{}");
        record(op::MESSAGE, &body)
    }

    fn chunk_body(compression: &str, records: &[u8], stored: &[u8], crc: u32) -> Vec<u8> {
        let mut body = Vec::new();
        body.extend_from_slice(&0u64.to_le_bytes());
        body.extend_from_slice(&0u64.to_le_bytes());
        body.extend_from_slice(&(records.len() as u64).to_le_bytes());
        body.extend_from_slice(&crc.to_le_bytes());
        body.extend_from_slice(&(compression.len() as u32).to_le_bytes());
        body.extend_from_slice(compression.as_bytes());
        body.extend_from_slice(&(stored.len() as u64).to_le_bytes());
        body.extend_from_slice(stored);
        body
    }

    fn records() -> Vec<u8> {
        [message(5), record(0x07, b"x"), message(5), message(9)].concat()
    }

    #[test]
    fn zstd_lz4_and_uncompressed_chunks_give_back_their_records() {
        let records = records();
        let crc = crc32fast::hash(&records);
        let zstd = zstd::bulk::compress(&records, 3).unwrap();
        let mut lz4 = lz4::EncoderBuilder::new().build(Vec::new()).unwrap();
        std::io::Write::write_all(&mut lz4, &records).unwrap();
        let (lz4, result) = lz4.finish();
        result.unwrap();
        let mut decoder = ChunkDecoder::default();
        for (compression, stored) in [("zstd", zstd), ("lz4", lz4), ("", records.clone())] {
            let body = chunk_body(compression, &records, &stored, crc);
            let got = decoder.records(&body, Extent::Complete).unwrap();
            assert_eq!(got, &records[..], "{compression:?}");
        }
    }

    #[test]
    fn a_wrong_crc_or_size_gives_nothing() {
        let records = records();
        let zstd = zstd::bulk::compress(&records, 3).unwrap();
        let mut decoder = ChunkDecoder::default();
        let body = chunk_body("zstd", &records, &zstd, 1);
        assert!(matches!(
            decoder.records(&body, Extent::Complete),
            Err(ChunkProblem::BadCrc { saved: 1, .. })
        ));
        // A header that claims one byte less than the records: zstd refuses to overflow.
        let short = chunk_body("zstd", &records[1..], &zstd, 0);
        assert!(matches!(
            decoder.records(&short, Extent::Complete),
            Err(ChunkProblem::Corrupt(_))
        ));
        // Claiming one byte more, with no CRC to catch it: the records fall short, which is
        // reported rather than taken for padding.
        let padded = [records.clone(), vec![0]].concat();
        for (compression, stored) in [("zstd", zstd.clone()), ("", records.clone())] {
            let long = chunk_body(compression, &padded, &stored, 0);
            let Err(ChunkProblem::Corrupt(detail)) = decoder.records(&long, Extent::Complete)
            else {
                panic!("{compression:?}: a chunk shorter than it claims must be refused");
            };
            assert!(detail.contains("claims"), "{detail}");
        }
        let unknown = chunk_body("brotli", &records, &records, 0);
        let Err(ChunkProblem::Corrupt(detail)) = decoder.records(&unknown, Extent::Complete) else {
            panic!("an unknown compression must be refused");
        };
        assert!(detail.contains("brotli"), "{detail}");
    }

    #[test]
    fn a_cut_chunk_keeps_its_records_only_when_uncompressed() {
        let records = records();
        let zstd = zstd::bulk::compress(&records, 3).unwrap();
        let mut decoder = ChunkDecoder::default();
        let plain = chunk_body("", &records, &records, 0);
        let cut = &plain[..plain.len() - 3];
        let salvaged = decoder.records(cut, Extent::Cut).unwrap();
        assert_eq!(salvaged, &records[..records.len() - 3]);
        let packed = chunk_body("zstd", &records, &zstd, 0);
        let cut = &packed[..packed.len() - 3];
        assert_eq!(decoder.records(cut, Extent::Cut).unwrap(), &[] as &[u8]);
    }

    #[test]
    fn log_time_order_is_read_from_the_message_headers() {
        assert!(messages_in_log_time_order(&records()));
        assert!(messages_in_log_time_order(&[]));
        let backwards = [message(5), message(4)].concat();
        assert!(!messages_in_log_time_order(&backwards));
        let broken = [message(5), vec![op::MESSAGE, 200, 0, 0]].concat();
        assert!(!messages_in_log_time_order(&broken));
    }
}
