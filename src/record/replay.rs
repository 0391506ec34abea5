//! The state of one replay of a recording: framing (top-level records, chunks and their message
//! indexes, checked against the summary's counts), each message handed to [`super::delivery`],
//! and the diagnostics of everything that goes wrong on the way (the table is in `reader`).

use super::channels::{ChannelStats, Reading};
use super::chunk::{self, ChunkDecoder, ChunkProblem, Extent};
use super::delivery::Delivery;
use super::diagnostics::Reporter;
use super::framing::{FrameError, Framer, MAX_RECORD_BYTES};
use super::order::{Sink, Unread, Watermark};
use super::routing::Routing;
use super::schema::SESSION_METADATA;
use super::summary::{ChunkToRead, SummaryFacts};
use super::topic_map::TopicMap;
use super::wire::{self, op};
use super::{DiagnosticKind, Diagnostics};
use crate::model::SessionInfo;
use std::io::{Read, Seek, SeekFrom};
use std::ops::ControlFlow;
use std::path::Path;
use std::sync::Arc;

/// Where a chunk lies in the reading sequence, as the reorder buffer's watermark counts it: file
/// offsets when the file is read in file order, ranks when chunks are read in start-time order.
#[derive(Debug, Clone, Copy)]
struct Place {
    here: u64,
    /// Where whatever is read after the chunk begins.
    next: u64,
}

impl Place {
    fn in_file(offset: u64, length: u64) -> Place {
        Place {
            here: offset,
            next: offset + length,
        }
    }
}

/// The state of one replay.
pub(super) struct Pass<'a> {
    report: Reporter,
    delivery: Delivery<'a>,
    chunks: ChunkDecoder,
    /// Messages of the latest chunk while its message indexes may still come; `None` when there
    /// is no complete, intact chunk to check them against.
    chunk_messages: Option<ChunkMessages>,
    /// The Statistics record of the summary, checked at the end.
    statistics: Option<wire::StatisticsRecord>,
    data_end_seen: bool,
}

/// The messages of a chunk, for its message indexes to be checked against.
struct ChunkMessages {
    /// The chunk's offset in the file.
    offset: u64,
    /// `(channel id, offset inside the chunk)` of each message, in the chunk's order.
    seen: Vec<(u16, usize)>,
    /// How many of `seen` each channel has, by its place in the routing's table: counted in one
    /// pass at the chunk's first message index, where counting at each index cost a pass over
    /// the chunk per channel.
    per_channel: Option<Vec<usize>>,
}

impl ChunkMessages {
    /// How many messages of the chunk are on `channel_id`.
    fn count(&mut self, channel_id: u16, routing: &Routing) -> usize {
        let counted = routing.place(channel_id).and_then(|place| {
            let seen = &self.seen;
            let per_channel = self.per_channel.get_or_insert_with(|| {
                let mut counts = vec![0; routing.channel_count()];
                for &(id, _) in seen {
                    if let Some(place) = routing.place(id) {
                        counts[place] += 1;
                    }
                }
                counts
            });
            // A channel defined after the counts were taken is counted below.
            per_channel.get(place).copied()
        });
        counted.unwrap_or_else(|| {
            (self.seen.iter())
                .filter(|(channel, _)| *channel == channel_id)
                .count()
        })
    }
}

impl<'a> Pass<'a> {
    /// A pass over the recording at `path`, which diagnostics call `name`.
    pub(super) fn new(
        path: &Path,
        name: &str,
        session: Option<&'a SessionInfo>,
        map: Option<Arc<TopicMap>>,
        watermark: Watermark,
    ) -> Pass<'a> {
        Pass {
            report: Reporter::new(name),
            delivery: Delivery::new(path, session, map, watermark),
            chunks: ChunkDecoder::default(),
            chunk_messages: None,
            statistics: None,
            data_end_seen: false,
        }
    }

    /// Takes the schema and channel definitions and the Statistics record of the summary, so that
    /// a damaged chunk costs only its own messages, not the channels it was first to define.
    pub(super) fn learn_summary(&mut self, facts: &SummaryFacts) {
        for (opcode, offset, body) in &facts.definitions {
            match *opcode {
                op::SCHEMA => self.schema(body, *offset),
                _ => self.channel(body, *offset),
            }
        }
        self.statistics = facts.statistics.clone();
    }

    /// The file could not be opened for the replay.
    pub(super) fn unreadable(&mut self, error: &std::io::Error) {
        self.report.emit(
            DiagnosticKind::CorruptRecord,
            None,
            None,
            format!("the file could not be opened again to read it: {error}"),
        );
    }

    pub(super) fn read_file<R: Read + Seek>(
        &mut self,
        file: R,
        facts: &SummaryFacts,
        on_event: &mut impl Sink,
    ) {
        let mut framer = match Framer::from_start(file, true) {
            Ok(framer) => framer,
            Err(error) => {
                self.report.emit(
                    DiagnosticKind::CorruptRecord,
                    None,
                    None,
                    format!("read error at the start of the file: {error}"),
                );
                return;
            }
        };
        loop {
            let outcome = framer.for_each_record(|opcode, body, offset| {
                self.top_level(opcode, body, offset, on_event);
                ControlFlow::Continue(())
            });
            let Err(error) = outcome else { return };
            let Some(resume_at) = self.frame_error(error, facts, &mut framer, on_event) else {
                return;
            };
            framer = match Framer::from_offset(framer.into_file(), resume_at) {
                Ok(framer) => framer,
                Err(error) => {
                    self.report.emit(
                        DiagnosticKind::CorruptRecord,
                        None,
                        None,
                        format!("read error resuming at offset {resume_at}: {error}"),
                    );
                    return;
                }
            };
        }
    }

    /// Reads the indexed chunks in `order` (start-time order), each with the message indexes
    /// after it, by seeking; the records outside chunks are not read (the summary stands in for
    /// their definitions). Chunk `rank` of the order is at place `rank` for the watermark, and
    /// its messages' timestamp checks know which chunk they are in (`channels::Monotonic`).
    pub(super) fn read_chunks_in_order<R: Read + Seek>(
        &mut self,
        mut file: R,
        order: &[ChunkToRead],
        on_event: &mut impl Sink,
    ) {
        for (rank, to_read) in (0u64..).zip(order) {
            let chunk = &to_read.chunk;
            let place = Place {
                here: rank,
                next: rank + 1,
            };
            let length = chunk.length.saturating_add(chunk.message_index_length);
            if length > MAX_RECORD_BYTES as u64 {
                self.report.emit(
                    DiagnosticKind::CorruptRecord,
                    None,
                    Some(chunk.message_start_time),
                    format!(
                        "the chunk at offset {} is indexed with {length} bytes (with its message \
                         indexes), more than the {MAX_RECORD_BYTES}-byte limit; skipped",
                        chunk.offset
                    ),
                );
                continue;
            }
            let mut bytes = vec![0u8; length as usize];
            let read = file
                .seek(SeekFrom::Start(chunk.offset))
                .and_then(|_| file.read_exact(&mut bytes));
            if let Err(error) = read {
                self.report.emit(
                    DiagnosticKind::CorruptRecord,
                    None,
                    Some(chunk.message_start_time),
                    format!(
                        "the indexed chunk at offset {} could not be read: {error}",
                        chunk.offset
                    ),
                );
                continue;
            }
            let reading = Reading::Chunk {
                rank,
                start: chunk.message_start_time,
            };
            self.delivery.enter_chunk(reading, to_read.position_before);
            let mut records = wire::Records::new(&bytes);
            match records.next() {
                Some(Ok(record))
                    if record.opcode == op::CHUNK
                        && 9 + record.body.len() as u64 == chunk.length =>
                {
                    self.chunk(record.body, chunk.offset, place, Extent::Complete, on_event)
                }
                _ => {
                    self.report.emit(
                        DiagnosticKind::CorruptRecord,
                        None,
                        Some(chunk.message_start_time),
                        format!(
                            "the chunk index points at offset {}, where there is no chunk record \
                             of {} bytes; its messages were skipped",
                            chunk.offset, chunk.length
                        ),
                    );
                    continue;
                }
            }
            for record in records {
                match record {
                    Ok(record) if record.opcode == op::MESSAGE_INDEX => {
                        self.message_index(record.body, chunk.offset + record.offset as u64)
                    }
                    Ok(_) => {}
                    Err(error) => {
                        self.unparsable("message indexes after a chunk", chunk.offset, error);
                        break;
                    }
                }
            }
            self.delivery.release(place.next, on_event);
        }
    }

    /// Reports why the framing stopped; returns where to resume, if anywhere.
    fn frame_error<R: Read + Seek>(
        &mut self,
        error: FrameError,
        facts: &SummaryFacts,
        framer: &mut Framer<R>,
        on_event: &mut impl Sink,
    ) -> Option<u64> {
        let (failed_at, detail) = match error {
            FrameError::UnexpectedEnd { offset, present } if !facts.has_footer => {
                self.truncated(offset, present, framer, on_event);
                return None;
            }
            FrameError::UnexpectedEnd { offset, .. } => (
                offset,
                format!(
                    "the record at offset {offset} runs past the end of the file, although the \
                     file ends with a valid footer (a damaged length)"
                ),
            ),
            FrameError::Corrupt { offset, detail } => (offset, detail),
            FrameError::DataCrc { detail } => {
                // Only news when nothing else was found damaged: a bad chunk breaks it too.
                let damage_known = [DiagnosticKind::BadChunkCrc, DiagnosticKind::CorruptRecord]
                    .iter()
                    .any(|&kind| self.report.diagnostics.count(kind) > 0);
                if !damage_known {
                    self.report.emit(
                        DiagnosticKind::CorruptRecord,
                        None,
                        None,
                        format!(
                            "{detail}: every chunk checked out, so a record outside the chunks \
                             is damaged"
                        ),
                    );
                }
                return None;
            }
            FrameError::Io { offset, error } => (offset, format!("read error: {error}")),
        };
        let resume_at = facts
            .chunks
            .iter()
            .map(|chunk| chunk.offset)
            .find(|&offset| offset > failed_at);
        let consequence = match resume_at {
            Some(next) => format!("reading resumes at the next indexed chunk, at offset {next}"),
            None => "the rest of the file could not be read".into(),
        };
        self.report.emit(
            DiagnosticKind::CorruptRecord,
            None,
            self.delivery.last_message_time,
            format!("at offset {failed_at}: {detail}; {consequence}"),
        );
        resume_at
    }

    /// The file ends `present` bytes into the record at `offset`: salvage what is complete.
    fn truncated<R: Read + Seek>(
        &mut self,
        offset: u64,
        present: u64,
        framer: &mut Framer<R>,
        on_event: &mut impl Sink,
    ) {
        let read_before = self.delivery.messages_read;
        let mut what = String::from("a record");
        if (10..=9 + MAX_RECORD_BYTES as u64).contains(&present) {
            if let Ok(bytes) = framer.read_at(offset, present as usize) {
                what = format!("a record with opcode {:#04x}", bytes[0]);
                if bytes[0] == op::CHUNK && !self.data_end_seen {
                    what = "a chunk".into();
                    let place = Place::in_file(offset, present);
                    self.chunk(&bytes[9..], offset, place, Extent::Cut, on_event);
                }
            }
        }
        let salvaged = self.delivery.messages_read - read_before;
        let detail = if present == 0 {
            format!(
                "the file ends at offset {offset}, right after a complete record, without the \
                 rest of the file (data end, summary, footer, end magic)"
            )
        } else if salvaged > 0 {
            format!(
                "the file ends {present} bytes into {what} at offset {offset}; the {salvaged} \
                 complete messages before the cut were used (the chunk's CRC cannot be checked)"
            )
        } else {
            format!("the file ends {present} bytes into {what} at offset {offset}")
        };
        self.report.emit(
            DiagnosticKind::Truncated,
            None,
            self.delivery.last_message_time,
            format!("{detail}; the last message read has the log time given here"),
        );
    }

    fn top_level(&mut self, opcode: u8, body: &[u8], offset: u64, on_event: &mut impl Sink) {
        // The summary section repeats schemas and channels; the data section has them all.
        if self.data_end_seen {
            return;
        }
        let end = offset + 9 + body.len() as u64;
        match opcode {
            op::SCHEMA => self.schema(body, offset),
            op::CHANNEL => self.channel(body, offset),
            op::MESSAGE => self.message(body, offset, Unread::at(end), on_event),
            op::CHUNK => {
                let place = Place::in_file(offset, end - offset);
                self.chunk(body, offset, place, Extent::Complete, on_event);
                self.delivery.release(end, on_event);
            }
            op::MESSAGE_INDEX => self.message_index(body, offset),
            op::METADATA => self.metadata(body, offset),
            op::DATA_END => self.data_end_seen = true,
            _ if (op::HEADER..=op::DATA_END).contains(&opcode) => {}
            _ => self.report.emit(
                DiagnosticKind::UnknownRecord,
                None,
                None,
                format!(
                    "a record with opcode {opcode:#04x}, which MCAP does not define, at offset \
                     {offset}; ignored"
                ),
            ),
        }
    }

    /// A `tgm.session` record met on the way must agree with the session being replayed. The
    /// session facts come from the summary's index of them, which finds every such record, or,
    /// without one (a file being written, or cut before its summary), from the first: a later
    /// one that disagrees leaves the roster in doubt, as two found in the index do.
    fn metadata(&mut self, body: &[u8], offset: u64) {
        let (Some(session), None) = (self.delivery.session, &self.delivery.map) else {
            return;
        };
        let Ok(record) = wire::metadata(body) else {
            return;
        };
        if record.name != SESSION_METADATA {
            return;
        }
        if super::metadata::session_info(&record.entries).as_ref() != Ok(session) {
            self.report.emit(
                DiagnosticKind::BadRoster,
                None,
                self.delivery.last_message_time,
                format!(
                    "the {SESSION_METADATA} record at offset {offset} disagrees with the one \
                     the replay took (session {:?}, {}); the file holds several that disagree",
                    session.session_id,
                    session.participants.join(", ")
                ),
            );
        }
    }

    /// Checks a message index against the chunk before it: every message it lists must have been
    /// read there.
    fn message_index(&mut self, body: &[u8], offset: u64) {
        if self.chunk_messages.is_none() {
            return;
        }
        let index = match wire::message_index(body) {
            Ok(index) => index,
            Err(error) => {
                self.unparsable("message index", offset, error);
                return;
            }
        };
        let Some(chunk) = &mut self.chunk_messages else {
            return;
        };
        let found = chunk.count(index.channel_id, &self.delivery.routing);
        if found >= index.entries.len() {
            return;
        }
        let (chunk_offset, seen) = (chunk.offset, &chunk.seen);
        let topic = self
            .delivery
            .routing
            .channel(index.channel_id)
            .map(|channel| channel.stats.topic.clone());
        for &(log_time, inside) in &index.entries {
            let read = seen
                .iter()
                .any(|&(channel, at)| channel == index.channel_id && at as u64 == inside);
            if !read {
                let detail = format!(
                    "the message index of the chunk at offset {chunk_offset} lists a message of \
                     channel id {} at offset {inside} inside the chunk, where no message was \
                     read; it is lost",
                    index.channel_id
                );
                self.report.emit(
                    DiagnosticKind::CountMismatch,
                    topic.as_deref(),
                    Some(log_time),
                    detail,
                );
            }
        }
    }

    fn chunk(
        &mut self,
        body: &[u8],
        offset: u64,
        place: Place,
        extent: Extent,
        on_event: &mut impl Sink,
    ) {
        let read_before = self.delivery.messages_read;
        let mut seen = self
            .chunk_messages
            .take()
            .map(|ChunkMessages { mut seen, .. }| {
                seen.clear();
                seen
            })
            .unwrap_or_default();
        // Taken out for the chunk, so that its records can be lent while `self` handles them.
        let mut decoder = std::mem::take(&mut self.chunks);
        let result = decoder.records(body, extent).and_then(|records| {
            let complete = extent == Extent::Complete;
            let unread = if complete && chunk::messages_in_log_time_order(records) {
                Unread::after_chunk_in_order(place.next)
            } else {
                // Inside a chunk, nothing before the chunk itself is still unread.
                Unread::at(place.here)
            };
            for record in wire::Records::new(records) {
                match record {
                    Ok(record) if complete && record.opcode == 0 => {
                        return Err(ChunkProblem::Corrupt(format!(
                            "record with the reserved opcode 0x00 at offset {} inside the chunk",
                            record.offset
                        )))
                    }
                    Ok(record) => match record.opcode {
                        op::SCHEMA => self.schema(record.body, offset),
                        op::CHANNEL => self.channel(record.body, offset),
                        op::MESSAGE => {
                            if let Some(channel) = record.body.get(..2) {
                                let channel = u16::from_le_bytes([channel[0], channel[1]]);
                                seen.push((channel, record.offset));
                            }
                            self.message(record.body, offset, unread, on_event)
                        }
                        other => self.report.emit(
                            DiagnosticKind::UnknownRecord,
                            None,
                            None,
                            format!(
                                "a record with opcode {other:#04x} at offset {} inside the chunk \
                                 at offset {offset}, where only schema, channel and message \
                                 records belong; ignored",
                                record.offset
                            ),
                        ),
                    },
                    Err(error) if complete => return Err(ChunkProblem::Corrupt(error.to_string())),
                    // The record the file was cut in.
                    Err(_) => break,
                }
            }
            Ok(())
        });
        self.chunks = decoder;
        let span = chunk::span(body);
        let log_time = span.map(|span| span.message_start_time);
        let range = span.map_or(String::new(), |span| {
            format!(
                " (log times {}–{})",
                span.message_start_time, span.message_end_time
            )
        });
        match result {
            Ok(()) if extent == Extent::Complete => {
                self.chunk_messages = Some(ChunkMessages {
                    offset,
                    seen,
                    per_channel: None,
                })
            }
            Ok(()) => {}
            Err(ChunkProblem::BadCrc { saved, calculated }) => self.report.emit(
                DiagnosticKind::BadChunkCrc,
                None,
                log_time,
                format!(
                    "the chunk at offset {offset}{range} fails its CRC (saved {saved:08x}, \
                     calculated {calculated:08x}); all its messages were skipped"
                ),
            ),
            Err(ChunkProblem::Corrupt(detail)) => {
                let read = self.delivery.messages_read - read_before;
                let consequence = if read == 0 {
                    "all its messages were skipped".to_owned()
                } else {
                    format!("{read} messages before the damage were read, the rest skipped")
                };
                self.report.emit(
                    DiagnosticKind::CorruptRecord,
                    None,
                    log_time,
                    format!("the chunk at offset {offset}{range}: {detail}; {consequence}"),
                );
            }
        }
    }

    /// A record that could not be parsed: reported, and skipped by the caller.
    fn unparsable(&mut self, what: &str, offset: u64, error: impl std::fmt::Display) {
        let detail = format!("{what} in the record at offset {offset}: {error}");
        self.report
            .emit(DiagnosticKind::CorruptRecord, None, None, detail);
    }

    fn schema(&mut self, body: &[u8], offset: u64) {
        match wire::schema(body) {
            Ok(record) => self
                .delivery
                .routing
                .define_schema(record, &mut self.report),
            Err(error) => self.unparsable("schema record", offset, error),
        }
    }

    fn channel(&mut self, body: &[u8], offset: u64) {
        match wire::channel(body) {
            Ok(record) => {
                let group_size = self.delivery.session.map_or(0, SessionInfo::group_size);
                self.delivery
                    .routing
                    .define_channel(record, group_size, &mut self.report)
            }
            Err(error) => self.unparsable("channel record", offset, error),
        }
    }

    fn message(&mut self, body: &[u8], offset: u64, unread: Unread, on_event: &mut impl Sink) {
        let record = match wire::message(body) {
            Ok(record) => record,
            Err(error) => {
                self.unparsable("message", offset, error);
                return;
            }
        };
        self.delivery
            .message(record, unread, &mut self.report, on_event);
    }

    /// Passes on what still waits; returns the channels, the messages read and the diagnostics.
    pub(super) fn finish(
        mut self,
        is_mcap: bool,
        on_event: &mut impl Sink,
    ) -> (Vec<ChannelStats>, u64, Diagnostics) {
        self.delivery.finish(on_event);
        if let Some(audio) = self.delivery.audio.take() {
            self.report.diagnostics.merge(audio.into_diagnostics());
        }
        self.check_statistics();
        let contract_messages = self.delivery.routing.has_contract_messages();
        if is_mcap && !contract_messages {
            self.report.emit(
                DiagnosticKind::NoTgmMessages,
                None,
                None,
                "no messages on a schema of the contract (tgm.AudioFeatures, tgm.HeadPoses, …)"
                    .into(),
            );
        }
        let messages_read = self.delivery.messages_read;
        let channels = self.delivery.routing.into_stats();
        (channels, messages_read, self.report.diagnostics)
    }
}

impl Pass<'_> {
    /// Compares what was read with the Statistics record's counts. Only news when nothing else
    /// explains a shortfall: damage that was reported, or messages a message index already
    /// showed to be missing.
    fn check_statistics(&mut self) {
        let Some(statistics) = self.statistics.take() else {
            return;
        };
        let explained = [
            DiagnosticKind::Truncated,
            DiagnosticKind::CorruptRecord,
            DiagnosticKind::BadChunkCrc,
            DiagnosticKind::CountMismatch,
        ]
        .iter()
        .any(|&kind| self.report.diagnostics.count(kind) > 0);
        if explained || self.delivery.messages_read >= statistics.message_count {
            return;
        }
        let mut per_channel = false;
        for &(channel_id, counted) in &statistics.channel_message_counts {
            let channel = self.delivery.routing.channel(channel_id);
            let read = channel.map_or(0, |channel| channel.stats.messages);
            if read < counted {
                per_channel = true;
                self.report.emit(
                    DiagnosticKind::CountMismatch,
                    channel.map(|channel| channel.stats.topic.as_str()),
                    channel.and_then(|channel| channel.stats.last_log_time),
                    format!(
                        "the file's Statistics record counts {counted} messages on channel id \
                         {channel_id}, {read} were read; the rest are lost (the log time is \
                         the channel's last one read)"
                    ),
                );
            }
        }
        if !per_channel {
            self.report.emit(
                DiagnosticKind::CountMismatch,
                None,
                self.delivery.last_message_time,
                format!(
                    "the file's Statistics record counts {} messages, {} were read",
                    statistics.message_count, self.delivery.messages_read
                ),
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::wire::ChannelRecord;

    fn define(routing: &mut Routing, id: u16) {
        let record = ChannelRecord {
            id,
            schema_id: 0,
            topic: "/t",
            message_encoding: "json",
        };
        routing.define_channel(record, 2, &mut Reporter::new("f.mcap"));
    }

    #[test]
    fn a_chunks_messages_are_counted_per_channel_whenever_the_channel_was_defined() {
        let mut routing = Routing::default();
        define(&mut routing, 5);
        define(&mut routing, 1);
        // Channel 9 is not defined when the chunk is read; 1 and 5 are.
        let mut chunk = ChunkMessages {
            offset: 0,
            seen: vec![(1, 0), (5, 10), (9, 20), (1, 30), (1, 40), (9, 50)],
            per_channel: None,
        };
        assert_eq!(chunk.count(1, &routing), 3);
        assert_eq!(chunk.count(5, &routing), 1);
        assert_eq!(chunk.count(9, &routing), 2);
        assert_eq!(chunk.count(2, &routing), 0);
        // Defined after the counts were taken (a summary's definition), it is still counted.
        define(&mut routing, 9);
        assert_eq!(chunk.count(9, &routing), 2);
        assert_eq!(chunk.count(1, &routing), 3);
    }
}
