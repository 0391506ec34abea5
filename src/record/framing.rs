//! Top-level record framing of an MCAP file, streamed through mcap's sans-io `LinearReader`.
//!
//! Chunks are handed out whole (`emit_chunks`) so that the reader decides what to do with each
//! one (CRC check, bounded decompression) and a bad chunk costs only itself. Every record length
//! is checked against [`MAX_RECORD_BYTES`] before anything is buffered, the end magic is always
//! required (a file cut exactly at a record boundary must not look complete), and the position of
//! every record is tracked so that a failure can name its offset and the reader can resume at the
//! next indexed chunk.

use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mcap::McapError;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::ops::ControlFlow;

/// The largest record, chunk (compressed or decompressed) or summary section the reader accepts.
/// A length field beyond it is treated as corruption rather than allocated: real chunks are a few
/// MiB, so this only ever rejects damaged or hostile lengths.
pub const MAX_RECORD_BYTES: usize = 128 * 1024 * 1024;

/// Length of the MCAP magic at both ends of a file.
pub const MAGIC_LEN: u64 = 8;

/// The smallest read, so that small records do not cost one system call each.
const READ_SIZE: usize = 64 * 1024;

/// Why the framing stopped before the end magic.
#[derive(Debug, thiserror::Error)]
pub enum FrameError {
    /// The file ends before the record starting at `offset` is complete.
    #[error("the file ends inside the record at offset {offset} ({present} bytes of it present)")]
    UnexpectedEnd {
        offset: u64,
        /// Bytes of that record present in the file; 0 = the cut is exactly at a record boundary.
        present: u64,
    },
    /// The record at `offset` could not be framed (absurd length, bad magic, …).
    #[error("the record at offset {offset}: {detail}")]
    Corrupt { offset: u64, detail: String },
    /// The data section's CRC (checked at its end) does not match.
    #[error("{detail}")]
    DataCrc { detail: String },
    /// Reading the file failed.
    #[error("read error at offset {offset}: {error}")]
    Io { offset: u64, error: std::io::Error },
}

/// Streams the top-level records of one file from a given offset: a file on disk, or one still
/// being written (`live::LiveFile`, whose reads wait for the writer).
pub struct Framer<R = File> {
    file: R,
    reader: LinearReader,
    /// File offset of the next record the reader will yield.
    next_offset: u64,
    /// File offset up to which bytes have been handed to the reader.
    fed_up_to: u64,
}

impl<R: Read + Seek> Framer<R> {
    /// Frames from the start of the file (expects the start magic).
    pub fn from_start(mut file: R, validate_data_section_crc: bool) -> std::io::Result<Framer<R>> {
        file.seek(SeekFrom::Start(0))?;
        let options = Self::options()
            .with_skip_start_magic(false)
            .with_validate_data_section_crc(validate_data_section_crc);
        Ok(Framer {
            file,
            reader: LinearReader::new_with_options(options),
            next_offset: MAGIC_LEN,
            fed_up_to: 0,
        })
    }

    /// Frames from a record boundary inside the file (after damage, at an indexed chunk). The
    /// data section CRC cannot be checked from there.
    pub fn from_offset(mut file: R, offset: u64) -> std::io::Result<Framer<R>> {
        file.seek(SeekFrom::Start(offset))?;
        let options = Self::options().with_skip_start_magic(true);
        Ok(Framer {
            file,
            reader: LinearReader::new_with_options(options),
            next_offset: offset,
            fed_up_to: offset,
        })
    }

    fn options() -> LinearReaderOptions {
        LinearReaderOptions::default()
            .with_emit_chunks(true)
            .with_skip_end_magic(false)
            .with_record_length_limit(MAX_RECORD_BYTES)
    }

    /// Gives the file back, e.g. to resume elsewhere.
    pub fn into_file(self) -> R {
        self.file
    }

    /// Reads `len` bytes at `offset` (e.g. the part of a record a cut file still holds).
    pub fn read_at(&mut self, offset: u64, len: usize) -> std::io::Result<Vec<u8>> {
        let mut bytes = vec![0u8; len];
        self.file.seek(SeekFrom::Start(offset))?;
        self.file.read_exact(&mut bytes)?;
        Ok(bytes)
    }

    /// Calls `on_record(opcode, body, offset)` for each top-level record until the end magic
    /// (`Ok(())`), until `on_record` breaks (`Ok(())`), or until the framing fails (`Err`).
    pub fn for_each_record(
        &mut self,
        mut on_record: impl FnMut(u8, &[u8], u64) -> ControlFlow<()>,
    ) -> Result<(), FrameError> {
        loop {
            let wanted = match self.reader.next_event() {
                None => return Ok(()),
                Some(Ok(LinearReadEvent::Record { opcode, data })) => {
                    let offset = self.next_offset;
                    self.next_offset += 9 + data.len() as u64;
                    if on_record(opcode, data, offset).is_break() {
                        return Ok(());
                    }
                    continue;
                }
                Some(Ok(LinearReadEvent::ReadRequest(wanted))) => wanted,
                Some(Err(error)) => return Err(self.classify(error)),
            };
            self.feed(wanted)?;
        }
    }

    fn feed(&mut self, wanted: usize) -> Result<(), FrameError> {
        let buffer = self.reader.insert(wanted.max(READ_SIZE));
        let read = loop {
            match self.file.read(buffer) {
                Ok(read) => break read,
                Err(error) if error.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(error) => {
                    return Err(FrameError::Io {
                        offset: self.fed_up_to,
                        error,
                    })
                }
            }
        };
        self.reader.notify_read(read);
        self.fed_up_to += read as u64;
        Ok(())
    }

    fn classify(&self, error: McapError) -> FrameError {
        match error {
            McapError::UnexpectedEof => FrameError::UnexpectedEnd {
                offset: self.next_offset,
                present: self.fed_up_to.saturating_sub(self.next_offset),
            },
            McapError::BadMagic if self.next_offset <= MAGIC_LEN => FrameError::Corrupt {
                offset: 0,
                detail: "the file does not start with the MCAP magic".into(),
            },
            McapError::BadMagic => FrameError::Corrupt {
                offset: self.next_offset,
                detail: "the footer is not followed by the MCAP end magic".into(),
            },
            McapError::BadDataCrc { .. } => FrameError::DataCrc {
                detail: error.to_string(),
            },
            McapError::RecordTooLarge { opcode, len } => FrameError::Corrupt {
                offset: self.next_offset,
                detail: format!(
                    "record with opcode {opcode:#04x} claims {len} bytes, more than the \
                     {MAX_RECORD_BYTES}-byte limit"
                ),
            },
            other => FrameError::Corrupt {
                offset: self.next_offset,
                detail: describe(&other),
            },
        }
    }
}

/// An mcap error with its cause (the crate's I/O variant alone says only "I/O error").
pub fn describe(error: &McapError) -> String {
    match std::error::Error::source(error) {
        Some(source) => format!("{error}: {source}"),
        None => error.to_string(),
    }
}
