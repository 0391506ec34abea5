//! The committed fixtures (`fixtures/`): three good recordings and the broken ones the reader must
//! survive, all regenerated deterministically from fixed seeds. `fixtures/README.md` lists each
//! one, how it is made here, and the diagnostic the reader is expected to give.

use super::writer::{Compression, McapOptions, SessionWriter};
use super::{write_session_files, Simulation, SimulationConfig};
use crate::atomic_file::write_atomically;
use crate::model::{Event, EventKind};
use crate::record::schema;
use anyhow::{anyhow, bail, Context, Result};
use std::io::{Cursor, Write};
use std::path::{Path, PathBuf};

/// Good fixtures: (file stem, group size, seed). About a minute each, topics every ~25 s so a
/// minute holds more than one.
pub const GOOD: [(&str, usize, u64); 3] = [("dyad", 2, 1), ("triad", 3, 2), ("group4", 4, 3)];

const GOOD_MINUTES: f64 = 1.0;
const GOOD_TOPIC_MINUTES: f64 = 0.4;
/// Broken fixtures are 15-second dyads with small chunks, so a file has about ten chunks and a
/// damaged one sits among intact ones.
const BROKEN_MINUTES: f64 = 0.25;
const BROKEN_CHUNK_SIZE: u64 = 32 * 1024;

/// Regenerate every committed fixture into `dir` (and `dir/broken`).
pub fn write_all(dir: &Path) -> Result<()> {
    write_good(dir)?;
    let broken = dir.join("broken");
    std::fs::create_dir_all(&broken).with_context(|| format!("creating {}", broken.display()))?;
    for (name, make) in BROKEN {
        let bytes = make().with_context(|| format!("making fixture {name}"))?;
        write_atomically(&broken.join(format!("{name}.mcap")), |out| {
            out.write_all(&bytes)?;
            Ok(())
        })?;
    }
    Ok(())
}

/// Write the good fixtures (recording and ground truth) into `dir`; returns the recordings' paths.
/// `tgm convert` with no arguments converts these: the binary carries its demo with it.
pub fn write_good(dir: &Path) -> Result<Vec<PathBuf>> {
    GOOD.iter()
        .map(|&(stem, group_size, seed)| {
            let config = SimulationConfig {
                mean_topic_minutes: GOOD_TOPIC_MINUTES,
                ..SimulationConfig::new(group_size, GOOD_MINUTES, seed)
            };
            Ok(write_session_files(&config, dir, stem)?.mcap)
        })
        .collect()
}

type Maker = fn() -> Result<Vec<u8>>;

/// Broken fixtures: (file stem, maker).
pub const BROKEN: [(&str, Maker); 12] = [
    ("truncated", truncated),
    ("bad_crc", bad_crc),
    ("no_session", no_session),
    ("unknown_participant", unknown_participant),
    ("nan_energy", nan_energy),
    ("non_monotonic", non_monotonic),
    ("extra_topic", extra_topic),
    ("zeroed_uncompressed", zeroed_uncompressed),
    ("zeroed_lz4", zeroed_lz4),
    ("bitflip_zstd", bitflip_zstd),
    ("absurd_length", absurd_length),
    ("cut_at_record", cut_at_record),
];

fn broken_config(seed: u64, compression: Compression) -> SimulationConfig {
    SimulationConfig {
        output: McapOptions {
            compression,
            chunk_size: BROKEN_CHUNK_SIZE,
        },
        ..SimulationConfig::new(2, BROKEN_MINUTES, seed)
    }
}

type MemoryWriter = SessionWriter<Cursor<Vec<u8>>>;

/// Record a session in memory; `each` writes every event (and may write more, or differently).
fn record(
    config: &SimulationConfig,
    with_metadata: bool,
    mut each: impl FnMut(&mut MemoryWriter, &Event, u64) -> Result<()>,
) -> Result<(Vec<u8>, mcap::Summary)> {
    let simulation = Simulation::new(config)?;
    let info = simulation.session_info();
    let mut writer = SessionWriter::new(
        Cursor::new(Vec::new()),
        &config.output,
        &info,
        with_metadata,
    )?;
    let start = simulation.start_time();
    for event in simulation.events() {
        each(&mut writer, &event, event.log_time - start)?;
    }
    let (cursor, summary) = writer.finish()?;
    Ok((cursor.into_inner(), summary))
}

fn plain(config: &SimulationConfig) -> Result<(Vec<u8>, mcap::Summary)> {
    record(config, true, |writer, event, _| writer.write_event(event))
}

/// Where a chunk record and its compressed records lie in the file.
struct ChunkSpan {
    start: usize,
    records_start: usize,
    records_end: usize,
}

/// The middle chunk of a file (an intact chunk on either side of it).
fn middle_chunk(summary: &mcap::Summary) -> Result<ChunkSpan> {
    let mut chunks = summary.chunk_indexes.clone();
    chunks.sort_by_key(|c| c.chunk_start_offset);
    if chunks.len() < 3 {
        bail!("need at least three chunks, got {}", chunks.len());
    }
    let chunk = &chunks[chunks.len() / 2];
    let start = usize::try_from(chunk.chunk_start_offset)?;
    let length = usize::try_from(chunk.chunk_length)?;
    // Chunk record: opcode (1), record length (8), start time (8), end time (8), uncompressed
    // size (8), uncompressed CRC (4), compression (4 + name), records length (8), records.
    let records_start = start + 1 + 8 + 8 + 8 + 8 + 4 + 4 + chunk.compression.len() + 8;
    Ok(ChunkSpan {
        start,
        records_start,
        records_end: start + length,
    })
}

fn truncated() -> Result<Vec<u8>> {
    let (mut bytes, summary) = plain(&broken_config(101, Compression::Zstd))?;
    let chunk = middle_chunk(&summary)?;
    bytes.truncate((chunk.start + chunk.records_end) / 2);
    Ok(bytes)
}

/// Whether the mcap crate, checking each chunk's CRC before it parses the chunk's records, reports
/// a CRC mismatch for `bytes` (read up to the end of the damaged chunk). Checking first matters:
/// parsing a damaged chunk's records can meet an absurd record length.
fn reports_bad_crc(bytes: &[u8]) -> bool {
    use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_prevalidate_chunk_crcs(true)
            .with_record_length_limit(bytes.len())
            .with_skip_end_magic(true),
    );
    let mut rest = bytes;
    while let Some(event) = reader.next_event() {
        match event {
            Ok(LinearReadEvent::ReadRequest(need)) => {
                let length = need.min(rest.len());
                reader.insert(length).copy_from_slice(&rest[..length]);
                reader.notify_read(length);
                rest = &rest[length..];
                if length == 0 {
                    return false;
                }
            }
            Ok(LinearReadEvent::Record { .. }) => {}
            Err(mcap::McapError::BadChunkCrc { .. }) => return true,
            Err(_) => return false,
        }
    }
    false
}

fn bad_crc() -> Result<Vec<u8>> {
    let (bytes, summary) = plain(&broken_config(102, Compression::Zstd))?;
    let chunk = middle_chunk(&summary)?;
    // Flip a whole byte of the compressed data where zstd still decodes (a literal), so the
    // damage is caught by the chunk CRC and nothing else: search from the middle on.
    let middle = (chunk.records_start + chunk.records_end) / 2;
    for position in middle..chunk.records_end {
        let mut candidate = bytes[..chunk.records_end].to_vec();
        candidate[position] ^= 0xFF;
        if reports_bad_crc(&candidate) {
            let mut damaged = bytes.clone();
            damaged[position] ^= 0xFF;
            return Ok(damaged);
        }
    }
    Err(anyhow!(
        "no byte of the middle chunk gives a clean CRC mismatch"
    ))
}

fn no_session() -> Result<Vec<u8>> {
    let config = broken_config(103, Compression::Zstd);
    Ok(record(&config, false, |writer, event, _| writer.write_event(event))?.0)
}

/// Offsets (ns from the start) at which the fixtures inject bad messages.
const SECOND: u64 = 1_000_000_000;

fn unknown_participant() -> Result<Vec<u8>> {
    let config = broken_config(104, Compression::Zstd);
    let (bytes, _) = record(&config, true, |writer, event, offset| {
        writer.write_event(event)?;
        // One second (100 frames) of audio from `p9`, who is not in the roster, after p1's frames.
        if let EventKind::Audio(frame) = &event.kind {
            if frame.participant == 1 && (5 * SECOND..6 * SECOND).contains(&offset) {
                let payload = format!(
                    r#"{{"participant":"p9","energy":{},"pitch":null,"speaking":false}}"#,
                    serde_json::to_string(&frame.energy)?
                );
                writer.write_payload(schema::AUDIO_FEATURES, event.log_time, payload.as_bytes())?;
            }
        }
        Ok(())
    })?;
    Ok(bytes)
}

fn nan_energy() -> Result<Vec<u8>> {
    let config = broken_config(105, Compression::Zstd);
    let (bytes, _) = record(&config, true, |writer, event, offset| {
        let EventKind::Audio(frame) = &event.kind else {
            return writer.write_event(event);
        };
        // p0 at 4.00 s and 4.01 s: `NaN`, as Python's json writes it; p1 at 6.00 s: `1e999`,
        // which overflows to infinity.
        let bad_energy = match (frame.participant, offset) {
            (0, o) if o == 4 * SECOND || o == 4 * SECOND + 10_000_000 => Some("NaN"),
            (1, o) if o == 6 * SECOND => Some("1e999"),
            _ => None,
        };
        match bad_energy {
            None => writer.write_event(event),
            Some(energy) => {
                let pitch = frame.pitch.map_or("null".to_string(), |p| p.to_string());
                let payload = format!(
                    r#"{{"participant":"p{}","energy":{energy},"pitch":{pitch},"speaking":{}}}"#,
                    frame.participant, frame.speaking
                );
                writer.write_payload(schema::AUDIO_FEATURES, event.log_time, payload.as_bytes())
            }
        }
    })?;
    Ok(bytes)
}

fn non_monotonic() -> Result<Vec<u8>> {
    let config = broken_config(106, Compression::Zstd);
    let (bytes, _) = record(&config, true, |writer, event, offset| {
        match &event.kind {
            // The gaze frame at 5.005 s is logged 150 ms early, before the previous one (4.905 s).
            EventKind::RobotGaze { .. } if offset == 5 * SECOND + 5_000_000 => {
                let early = Event {
                    log_time: event.log_time - 150_000_000,
                    kind: event.kind.clone(),
                };
                writer.write_event(&early)
            }
            // p1's audio frame at 7.00 s is written twice.
            EventKind::Audio(frame) if frame.participant == 1 && offset == 7 * SECOND => {
                writer.write_event(event)?;
                writer.write_event(event)
            }
            // The 101st tracker frame (at 4 ms + 100/30 s) is written twice.
            EventKind::HeadPoses(_) if offset == 4_000_000 + 100 * SECOND / 30 => {
                writer.write_event(event)?;
                writer.write_event(event)
            }
            _ => writer.write_event(event),
        }
    })?;
    Ok(bytes)
}

const FOXGLOVE_LOG_SCHEMA: &str = r#"{"$schema":"https://json-schema.org/draft/2020-12/schema","title":"foxglove.Log","type":"object","properties":{"timestamp":{"type":"object","properties":{"sec":{"type":"integer"},"nsec":{"type":"integer"}}},"level":{"type":"integer"},"message":{"type":"string"},"name":{"type":"string"},"file":{"type":"string"},"line":{"type":"integer"}}}"#;
const TGM_UNKNOWN_SCHEMA: &str = r#"{"$schema":"https://json-schema.org/draft/2020-12/schema","title":"tgm.Unknown","type":"object","properties":{"value":{"type":"number"}}}"#;

fn extra_topic() -> Result<Vec<u8>> {
    let config = broken_config(107, Compression::Zstd);
    let mut extra: Option<(u16, u16)> = None;
    let (bytes, _) = record(&config, true, |writer, event, offset| {
        let (log_channel, unknown_channel) = match extra {
            Some(channels) => channels,
            None => {
                let channels = (
                    writer.add_channel("foxglove.Log", FOXGLOVE_LOG_SCHEMA, "/rosout")?,
                    writer.add_channel("tgm.Unknown", TGM_UNKNOWN_SCHEMA, "/tgm/unknown")?,
                );
                extra = Some(channels);
                channels
            }
        };
        writer.write_event(event)?;
        // Beside p0's audio frames: a log line every 2 s (8 in all), a tgm.Unknown every 5 s (3).
        if let EventKind::Audio(frame) = &event.kind {
            if frame.participant == 0 && offset % (2 * SECOND) == 0 {
                let payload = format!(
                    r#"{{"timestamp":{{"sec":{},"nsec":{}}},"level":2,"message":"behaviour tree tick","name":"robot","file":"bt.py","line":42}}"#,
                    event.log_time / SECOND,
                    event.log_time % SECOND
                );
                writer.write_on(log_channel, event.log_time, payload.as_bytes())?;
            }
            if frame.participant == 0 && offset % (5 * SECOND) == 0 {
                writer.write_on(unknown_channel, event.log_time, br#"{"value":1}"#)?;
            }
        }
        Ok(())
    })?;
    Ok(bytes)
}

/// Zero 64 bytes in the middle of the middle chunk's records.
fn zeroed(seed: u64, compression: Compression) -> Result<Vec<u8>> {
    let (mut bytes, summary) = plain(&broken_config(seed, compression))?;
    let chunk = middle_chunk(&summary)?;
    let middle = (chunk.records_start + chunk.records_end) / 2;
    bytes[middle..middle + 64].fill(0);
    Ok(bytes)
}

fn zeroed_uncompressed() -> Result<Vec<u8>> {
    zeroed(108, Compression::None)
}

fn zeroed_lz4() -> Result<Vec<u8>> {
    zeroed(109, Compression::Lz4)
}

fn bitflip_zstd() -> Result<Vec<u8>> {
    let (mut bytes, summary) = plain(&broken_config(110, Compression::Zstd))?;
    let chunk = middle_chunk(&summary)?;
    bytes[(chunk.records_start + chunk.records_end) / 2] ^= 0x10;
    Ok(bytes)
}

fn absurd_length() -> Result<Vec<u8>> {
    let (mut bytes, summary) = plain(&broken_config(111, Compression::Zstd))?;
    let chunk = middle_chunk(&summary)?;
    // The chunk record's length field, right after its opcode: about 2^63.
    bytes[chunk.start + 1..chunk.start + 9]
        .copy_from_slice(&0x7FFF_FFFF_FFFF_FF00u64.to_le_bytes());
    Ok(bytes)
}

fn cut_at_record() -> Result<Vec<u8>> {
    let (mut bytes, summary) = plain(&broken_config(112, Compression::Zstd))?;
    let chunk = middle_chunk(&summary)?;
    // Cut where the middle chunk begins: the previous chunks and their message indexes are whole,
    // and there is no data end, summary, footer or closing magic.
    bytes.truncate(chunk.start);
    Ok(bytes)
}
