//! The "bare scan": the floor that `tgm convert` is measured against (`make bench`, BENCHMARKS.md).
//!
//! It reads and decompresses every message of the given MCAP files with the mcap crate and does
//! nothing else: no payload decoding, no channel lookup. It prints one JSON line with the message
//! count, the payload bytes (uncompressed), the file bytes and the elapsed time.
//!
//! `--reader` picks one of the mcap 0.26 readers, so the choice can be measured rather than argued:
//!
//! - `linear` (the default, and the one the benchmark uses): the sans-io `LinearReader` fed from
//!   the file in 64 KiB reads, with `prevalidate_chunk_crcs`, lending each record out of its
//!   decompression buffer. This does the work `tgm`'s own reader cannot skip (stream the file,
//!   check every chunk CRC before using its records, decompress) and nothing more.
//! - `stream`: `MessageStream` with `ValidateChunkCrcs` over the whole file in memory; it copies
//!   every record and every payload and looks up each message's channel.
//! - `indexed`: the sans-io `IndexedReader` in file order over the whole file in memory; it never
//!   checks chunk CRCs, so it is faster than an honest floor and is shown for orientation only.
//!
//! Usage: `bare_scan [--reader linear|stream|indexed] FILE.mcap...`

use anyhow::{bail, Context, Result};
use mcap::records::Record;
use mcap::sans_io::indexed_reader::ReadOrder;
use mcap::sans_io::{
    IndexedReadEvent, IndexedReader, IndexedReaderOptions, LinearReadEvent, LinearReader,
    LinearReaderOptions, SummaryReadEvent, SummaryReader,
};
use std::fs::File;
use std::io::{Cursor, Read, Seek};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The smallest read from the file, the same as `tgm`'s reader uses, so that small records do
/// not cost one system call each.
const READ_SIZE: usize = 64 * 1024;

#[derive(Clone, Copy)]
enum ReaderKind {
    Linear,
    Stream,
    Indexed,
}

impl ReaderKind {
    fn parse(name: &str) -> Result<ReaderKind> {
        match name {
            "linear" => Ok(ReaderKind::Linear),
            "stream" => Ok(ReaderKind::Stream),
            "indexed" => Ok(ReaderKind::Indexed),
            other => bail!("unknown reader {other:?}; expected linear, stream or indexed"),
        }
    }

    fn name(self) -> &'static str {
        match self {
            ReaderKind::Linear => "linear",
            ReaderKind::Stream => "stream",
            ReaderKind::Indexed => "indexed",
        }
    }

    /// Whether this reader refuses a chunk whose CRC does not match before using its records.
    fn checks_chunk_crcs(self) -> bool {
        !matches!(self, ReaderKind::Indexed)
    }
}

/// What a scan saw.
#[derive(Default)]
struct Totals {
    messages: u64,
    payload_bytes: u64,
}

impl Totals {
    fn add(&mut self, payload_len: usize) {
        self.messages += 1;
        self.payload_bytes += payload_len as u64;
    }
}

fn main() -> Result<()> {
    let (reader, files) = parse_args(std::env::args().skip(1))?;
    let mut file_bytes: u64 = 0;
    for path in &files {
        file_bytes += std::fs::metadata(path)
            .with_context(|| format!("{}: cannot read its size", path.display()))?
            .len();
    }
    let started = Instant::now();
    let mut totals = Totals::default();
    for path in &files {
        let scanned = match reader {
            ReaderKind::Linear => scan_linear(path, &mut totals),
            ReaderKind::Stream => scan_stream(path, &mut totals),
            ReaderKind::Indexed => scan_indexed(path, &mut totals),
        };
        scanned.with_context(|| format!("{}: scan failed", path.display()))?;
    }
    let elapsed = started.elapsed().as_secs_f64();
    println!(
        "{{\"reader\":\"{}\",\"checks_chunk_crcs\":{},\"files\":{},\"messages\":{},\
         \"payload_bytes\":{},\"file_bytes\":{},\"elapsed_s\":{:.6}}}",
        reader.name(),
        reader.checks_chunk_crcs(),
        files.len(),
        totals.messages,
        totals.payload_bytes,
        file_bytes,
        elapsed
    );
    Ok(())
}

fn parse_args(mut args: impl Iterator<Item = String>) -> Result<(ReaderKind, Vec<PathBuf>)> {
    let mut reader = ReaderKind::Linear;
    let mut files = Vec::new();
    while let Some(arg) = args.next() {
        if arg == "--reader" {
            let Some(name) = args.next() else {
                bail!("--reader needs a value: linear, stream or indexed");
            };
            reader = ReaderKind::parse(&name)?;
        } else if let Some(name) = arg.strip_prefix("--reader=") {
            reader = ReaderKind::parse(name)?;
        } else if arg.starts_with('-') {
            bail!(
                "unknown option {arg}; usage: bare_scan [--reader linear|stream|indexed] FILE..."
            );
        } else {
            files.push(PathBuf::from(arg));
        }
    }
    if files.is_empty() {
        bail!("usage: bare_scan [--reader linear|stream|indexed] FILE.mcap...");
    }
    Ok((reader, files))
}

fn scan_linear(path: &Path, totals: &mut Totals) -> Result<()> {
    let mut file = File::open(path)?;
    let options = LinearReaderOptions::default().with_prevalidate_chunk_crcs(true);
    let mut reader = LinearReader::new_with_options(options);
    while let Some(event) = reader.next_event() {
        match event? {
            LinearReadEvent::ReadRequest(wanted) => {
                let buffer = reader.insert(wanted.max(READ_SIZE));
                let read = file.read(buffer)?;
                reader.notify_read(read);
            }
            LinearReadEvent::Record { opcode, data } => {
                if opcode == mcap::records::op::MESSAGE {
                    // Parsing the header (rather than subtracting its size) is what a reader that
                    // routes by channel and time must do anyway; it borrows the payload.
                    if let Record::Message { data, .. } = mcap::parse_record(opcode, data)? {
                        totals.add(data.len());
                    }
                }
            }
        }
    }
    Ok(())
}

fn scan_stream(path: &Path, totals: &mut Totals) -> Result<()> {
    let bytes = std::fs::read(path)?;
    let options = mcap::read::Options::ValidateChunkCrcs.into();
    for message in mcap::MessageStream::new_with_options(&bytes, options)? {
        totals.add(message?.data.len());
    }
    Ok(())
}

fn scan_indexed(path: &Path, totals: &mut Totals) -> Result<()> {
    let bytes = std::fs::read(path)?;
    let mut cursor = Cursor::new(&bytes);
    let mut summary_reader = SummaryReader::new();
    while let Some(event) = summary_reader.next_event() {
        match event? {
            SummaryReadEvent::SeekRequest(position) => {
                summary_reader.notify_seeked(cursor.seek(position)?);
            }
            SummaryReadEvent::ReadRequest(wanted) => {
                let read = cursor.read(summary_reader.insert(wanted))?;
                summary_reader.notify_read(read);
            }
        }
    }
    let Some(summary) = summary_reader.finish() else {
        bail!("no summary section, which the indexed reader needs");
    };
    let options = IndexedReaderOptions::new().with_order(ReadOrder::File);
    let mut reader = IndexedReader::new_with_options(&summary, options)?;
    while let Some(event) = reader.next_event() {
        match event? {
            IndexedReadEvent::ReadChunkRequest { offset, length } => {
                let chunk = usize::try_from(offset)
                    .ok()
                    .and_then(|start| Some(start..start.checked_add(length)?))
                    .and_then(|range| bytes.get(range));
                let Some(chunk) = chunk else {
                    bail!("the summary indexes a chunk at {offset} (+{length}) beyond the file");
                };
                reader.insert_chunk_record_data(offset, chunk)?;
            }
            IndexedReadEvent::Message { data, .. } => totals.add(data.len()),
        }
    }
    Ok(())
}
