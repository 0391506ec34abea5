//! [`Recording`]: one MCAP file, its session facts, and a replay of its section-1 messages as
//! typed, checked [`Event`]s in log-time order.
//!
//! The file is read as a stream of top-level records (see `framing`), so memory is bounded by the
//! largest chunk plus the reorder buffer (`order`), never by the file. Every problem becomes a
//! counted [`Diagnostic`] naming the file, the topic and the log time; nothing panics. What each
//! kind costs:
//!
//! | kind | what happens |
//! |---|---|
//! | `not_mcap` | nothing is read |
//! | `truncated` | everything complete before the cut is used, including complete messages of a chunk cut in the middle |
//! | `corrupt_record` | the record (or chunk) is skipped; after a record that breaks the framing, reading resumes at the next indexed chunk, or stops |
//! | `bad_chunk_crc` | the whole chunk is skipped, before any of its messages is passed on |
//! | `missing_session_metadata`, `bad_roster` | no session: messages are counted per channel but not decoded |
//! | `unknown_participant` | the message is skipped (a tracker frame only loses that head) |
//! | `bad_payload`, `non_finite_number` | the message is skipped |
//! | `duplicate_timestamp`, `backwards_timestamp` | the message is skipped |
//! | `out_of_order` | the message is skipped (it came after later events had been passed on) |
//! | `unknown_schema` | once per channel; its messages are ignored |
//! | `suspicious_schema`, `wrong_encoding` | once per channel; its messages are skipped |
//! | `no_tgm_messages` | reported at the end of a replay |
//!
//! Log times must strictly increase in file order on each channel (on audio channels: for each
//! participant, since one channel carries every participant's frames at the same log time). A
//! message that repeats the latest accepted log time is a duplicate; one before it is backwards.
//! Both are skipped rather than reordered: a channel's own clock going back means its times cannot
//! be trusted, and passing such a message on would put a stale value into a later frame. Between
//! channels, any order is legal MCAP and is reordered.

use super::channels::{ChannelStats, Monotonic, Step};
use super::chunk::{self, ChunkProblem, Extent};
use super::decode::{self, DecodeError, SchemaKind};
use super::framing::{FrameError, Framer, MAGIC_LEN, MAX_RECORD_BYTES};
use super::metadata;
use super::order::{Reorder, Watermark, REORDER_WINDOW_NS};
use super::schema::{self, SESSION_METADATA};
use super::summary::{self, SummaryFacts};
use super::wire::{self, op};
use super::{Diagnostic, DiagnosticKind, Diagnostics, Event, EventKind, LogTime, SessionInfo};
use serde::Serialize;
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::Read;
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};

/// One recording: opened once, replayed as often as needed.
#[derive(Debug)]
pub struct Recording {
    path: PathBuf,
    /// The path as diagnostics name it.
    name: String,
    is_mcap: bool,
    session: Option<SessionInfo>,
    facts: SummaryFacts,
    /// What opening found; every replay starts from these.
    open_diagnostics: Diagnostics,
    diagnostics: Diagnostics,
}

/// What a replay read.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ReplayStats {
    /// Message records read, on every channel.
    pub messages_read: u64,
    /// Messages passed on as events.
    pub messages_used: u64,
    /// Log time of the first and the last event passed on.
    pub first_event_time: Option<LogTime>,
    pub last_event_time: Option<LogTime>,
    /// Every channel the file defines, by channel id.
    pub channels: Vec<ChannelStats>,
}

impl Recording {
    /// Opens the file and reads its session facts (summary + metadata index when present, else a
    /// linear scan of top-level records). Only an I/O error opening the file is `Err`; every other
    /// problem is a diagnostic.
    pub fn open(path: &Path) -> std::io::Result<Recording> {
        let mut file = File::open(path)?;
        let file_len = file.metadata()?.len();
        let mut recording = Recording {
            path: path.to_path_buf(),
            name: path.display().to_string(),
            is_mcap: false,
            session: None,
            facts: SummaryFacts::default(),
            open_diagnostics: Diagnostics::new(),
            diagnostics: Diagnostics::new(),
        };
        let mut magic = [0u8; MAGIC_LEN as usize];
        if file_len < MAGIC_LEN {
            recording.report(
                DiagnosticKind::NotMcap,
                format!("the file is {file_len} bytes, too short to be MCAP"),
            );
        } else {
            file.read_exact(&mut magic)?;
            if magic != mcap::MAGIC {
                let detail = if magic == *b"version " && is_lfs_pointer(&mut file)? {
                    "the file is a Git LFS pointer, not the recording itself (fetch it with \
                     `git lfs pull`)"
                } else {
                    "the file does not start with the MCAP magic"
                };
                recording.report(DiagnosticKind::NotMcap, detail.into());
            } else {
                recording.is_mcap = true;
                recording.facts = summary::read(&mut file, file_len, SESSION_METADATA)?;
                for problem in recording.facts.problems.clone() {
                    recording.report(
                        DiagnosticKind::CorruptRecord,
                        format!("{problem}; the summary is ignored and the file read linearly"),
                    );
                }
                recording.session = recording.find_session(file)?;
            }
        }
        recording.diagnostics = recording.open_diagnostics.clone();
        Ok(recording)
    }

    /// `None` when metadata is missing or unusable (a Fatal diagnostic has been recorded).
    pub fn session(&self) -> Option<&SessionInfo> {
        self.session.as_ref()
    }

    /// Streams every section-1 message as a typed `Event`, in log-time order (ties: file order),
    /// calling `on_event`. Bad messages are skipped and counted in the diagnostics; nothing
    /// panics or aborts. Without a session nothing is decoded, but channels are still counted.
    /// Each replay reads the file again and replaces the previous replay's diagnostics.
    pub fn replay(&mut self, mut on_event: impl FnMut(Event)) -> ReplayStats {
        let mut used = 0u64;
        let mut first_event_time = None;
        let mut last_event_time = None;
        let mut counted = |event: Event| {
            used += 1;
            first_event_time.get_or_insert(event.log_time);
            last_event_time = Some(event.log_time);
            on_event(event);
        };
        let watermark = if self.facts.chunks.is_empty() {
            Watermark::Window(REORDER_WINDOW_NS)
        } else {
            Watermark::from_chunks(
                self.facts
                    .chunks
                    .iter()
                    .map(|chunk| (chunk.offset, chunk.message_start_time)),
            )
        };
        let mut pass = Pass::new(&self.name, self.session.as_ref(), watermark);
        if self.is_mcap {
            match File::open(&self.path) {
                Ok(file) => pass.read_file(file, &self.facts, &mut counted),
                Err(error) => pass.report.emit(
                    DiagnosticKind::CorruptRecord,
                    None,
                    None,
                    format!("the file could not be opened again to read it: {error}"),
                ),
            }
        }
        let (channels, messages_read, diagnostics) = pass.finish(self.is_mcap, &mut counted);
        self.diagnostics = self.open_diagnostics.clone();
        self.diagnostics.merge(diagnostics);
        ReplayStats {
            messages_read,
            messages_used: used,
            first_event_time,
            last_event_time,
            channels,
        }
    }

    /// Every problem found so far: by opening, and by the latest replay.
    pub fn diagnostics(&self) -> &Diagnostics {
        &self.diagnostics
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    fn report(&mut self, kind: DiagnosticKind, detail: String) {
        self.open_diagnostics.report(Diagnostic {
            kind,
            file: self.name.clone(),
            topic: None,
            log_time: None,
            detail,
        });
    }

    /// Finds the `tgm.session` record: through the summary's metadata index when the writer
    /// indexed metadata, else by scanning the top-level records up to the first one.
    fn find_session(&mut self, mut file: File) -> std::io::Result<Option<SessionInfo>> {
        let mut found: Vec<Result<SessionInfo, metadata::RosterProblem>> = Vec::new();
        let indexed = self.facts.has_summary && self.facts.metadata_indexes > 0;
        if indexed {
            for index in self.facts.session_metadata.clone() {
                let record = summary::read_indexed_record(&mut file, index.offset, index.length)?;
                let parsed = match &record {
                    Some((op::METADATA, body)) => wire::metadata(body).ok(),
                    _ => None,
                };
                match parsed {
                    Some(record) if record.name == SESSION_METADATA => {
                        found.push(metadata::session_info(&record.entries))
                    }
                    _ => self.report(
                        DiagnosticKind::CorruptRecord,
                        format!(
                            "the summary's index of {SESSION_METADATA} points at offset {}, \
                             where there is no such metadata record",
                            index.offset
                        ),
                    ),
                }
            }
        }
        if found.is_empty() {
            scan_for_session(file, &mut found)?;
        }
        let how = if indexed {
            "in the metadata index or the data section"
        } else {
            "in the data section"
        };
        let mut records = found.into_iter();
        let Some(first) = records.next() else {
            self.report(
                DiagnosticKind::MissingSessionMetadata,
                format!("no {SESSION_METADATA} metadata record {how}"),
            );
            return Ok(None);
        };
        let session = match first {
            Ok(session) => session,
            Err(problem) => {
                self.report(
                    DiagnosticKind::BadRoster,
                    format!("{SESSION_METADATA}: {}", problem.0),
                );
                return Ok(None);
            }
        };
        if records.any(|other| other.as_ref() != Ok(&session)) {
            self.report(
                DiagnosticKind::BadRoster,
                format!("the file holds several {SESSION_METADATA} records that disagree"),
            );
            return Ok(None);
        }
        Ok(Some(session))
    }
}

/// Whether a file that starts with `version ` is a Git LFS pointer (the text format is fixed:
/// `version https://git-lfs.github.com/spec/v1`).
fn is_lfs_pointer(file: &mut File) -> std::io::Result<bool> {
    const REST: &[u8] = b"https://git-lfs.github.com/spec/";
    let mut rest = Vec::with_capacity(REST.len());
    file.take(REST.len() as u64).read_to_end(&mut rest)?;
    Ok(rest == REST)
}

/// Scans top-level records up to the first `tgm.session` metadata record. Damage stops the scan
/// quietly: the replay reports it.
fn scan_for_session(
    file: File,
    found: &mut Vec<Result<SessionInfo, metadata::RosterProblem>>,
) -> std::io::Result<()> {
    let mut framer = Framer::from_start(file, false)?;
    let _ = framer.for_each_record(|opcode, body, _| match opcode {
        op::METADATA => match wire::metadata(body) {
            Ok(record) if record.name == SESSION_METADATA => {
                found.push(metadata::session_info(&record.entries));
                ControlFlow::Break(())
            }
            _ => ControlFlow::Continue(()),
        },
        op::DATA_END => ControlFlow::Break(()),
        _ => ControlFlow::Continue(()),
    });
    Ok(())
}

/// Builds diagnostics for one file.
struct Reporter {
    file: String,
    diagnostics: Diagnostics,
}

impl Reporter {
    fn emit(
        &mut self,
        kind: DiagnosticKind,
        topic: Option<&str>,
        log_time: Option<LogTime>,
        detail: String,
    ) {
        self.diagnostics.report(Diagnostic {
            kind,
            file: self.file.clone(),
            topic: topic.map(str::to_owned),
            log_time,
            detail,
        });
    }
}

#[derive(Debug, Clone, PartialEq, Eq)]
struct SchemaEntry {
    name: String,
    encoding: String,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Route {
    Contract(SchemaKind),
    Ignored,
}

struct ChannelState {
    schema_id: u16,
    /// Decided at the channel's first message, when its schema is known.
    route: Option<Route>,
    stats: ChannelStats,
    stream: Monotonic,
    /// Audio channels: one stream per node.
    participants: Vec<Monotonic>,
}

/// The state of one replay.
struct Pass<'a> {
    session: Option<&'a SessionInfo>,
    report: Reporter,
    schemas: HashMap<u16, SchemaEntry>,
    channels: BTreeMap<u16, ChannelState>,
    reorder: Reorder,
    messages_read: u64,
    /// Log time of the latest message read, in file order (for the truncation report).
    last_message_time: Option<LogTime>,
    data_end_seen: bool,
}

impl<'a> Pass<'a> {
    fn new(file: &str, session: Option<&'a SessionInfo>, watermark: Watermark) -> Pass<'a> {
        Pass {
            session,
            report: Reporter {
                file: file.to_owned(),
                diagnostics: Diagnostics::new(),
            },
            schemas: HashMap::new(),
            channels: BTreeMap::new(),
            reorder: Reorder::new(watermark),
            messages_read: 0,
            last_message_time: None,
            data_end_seen: false,
        }
    }

    fn read_file(&mut self, file: File, facts: &SummaryFacts, on_event: &mut impl FnMut(Event)) {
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

    /// Reports why the framing stopped; returns where to resume, if anywhere.
    fn frame_error(
        &mut self,
        error: FrameError,
        facts: &SummaryFacts,
        framer: &mut Framer,
        on_event: &mut impl FnMut(Event),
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
            self.last_message_time,
            format!("at offset {failed_at}: {detail}; {consequence}"),
        );
        resume_at
    }

    /// The file ends `present` bytes into the record at `offset`: salvage what is complete.
    fn truncated(
        &mut self,
        offset: u64,
        present: u64,
        framer: &mut Framer,
        on_event: &mut impl FnMut(Event),
    ) {
        let read_before = self.messages_read;
        let mut what = String::from("a record");
        if (10..=9 + MAX_RECORD_BYTES as u64).contains(&present) {
            if let Ok(bytes) = framer.read_at(offset, present as usize) {
                let mut len = [0u8; 8];
                len.copy_from_slice(&bytes[1..9]);
                what = format!("a record with opcode {:#04x}", bytes[0]);
                if bytes[0] == op::CHUNK && !self.data_end_seen {
                    what = "a chunk".into();
                    let extent = Extent::Cut {
                        declared_len: u64::from_le_bytes(len),
                    };
                    self.chunk(&bytes[9..], offset, extent, on_event);
                }
            }
        }
        let salvaged = self.messages_read - read_before;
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
            self.last_message_time,
            format!("{detail}; the last message read has the log time given here"),
        );
    }

    fn top_level(
        &mut self,
        opcode: u8,
        body: &[u8],
        offset: u64,
        on_event: &mut impl FnMut(Event),
    ) {
        // The summary section repeats schemas and channels; the data section has them all.
        if self.data_end_seen {
            return;
        }
        let end = offset + 9 + body.len() as u64;
        match opcode {
            op::SCHEMA => self.schema(body, offset),
            op::CHANNEL => self.channel(body, offset),
            op::MESSAGE => self.message(body, offset, end, on_event),
            op::CHUNK => {
                self.chunk(body, offset, Extent::Complete, on_event);
                self.reorder.release(end, on_event);
            }
            op::DATA_END => self.data_end_seen = true,
            _ => {}
        }
    }

    fn chunk(
        &mut self,
        body: &[u8],
        offset: u64,
        extent: Extent,
        on_event: &mut impl FnMut(Event),
    ) {
        let read_before = self.messages_read;
        let result = chunk::for_each_record(body, extent, |opcode, inner| match opcode {
            op::SCHEMA => self.schema(inner, offset),
            op::CHANNEL => self.channel(inner, offset),
            // Inside a chunk, nothing before the chunk's own offset is still unread.
            op::MESSAGE => self.message(inner, offset, offset, on_event),
            _ => {}
        });
        let span = chunk::span(body);
        let log_time = span.map(|span| span.message_start_time);
        let range = span.map_or(String::new(), |span| {
            format!(
                " (log times {}–{})",
                span.message_start_time, span.message_end_time
            )
        });
        match result {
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
                let read = self.messages_read - read_before;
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

    fn schema(&mut self, body: &[u8], offset: u64) {
        let record = match wire::schema(body) {
            Ok(record) => record,
            Err(error) => {
                let detail = format!("schema record in the record at offset {offset}: {error}");
                self.report
                    .emit(DiagnosticKind::CorruptRecord, None, None, detail);
                return;
            }
        };
        let entry = SchemaEntry {
            name: record.name.to_owned(),
            encoding: record.encoding.to_owned(),
        };
        match self.schemas.get(&record.id) {
            None => {
                self.schemas.insert(record.id, entry);
            }
            Some(known) if *known == entry => {}
            Some(known) => {
                let detail = format!(
                    "schema id {} is defined as {:?} and again as {:?}; the first is kept",
                    record.id, known.name, entry.name
                );
                self.report
                    .emit(DiagnosticKind::CorruptRecord, None, None, detail);
            }
        }
    }

    fn channel(&mut self, body: &[u8], offset: u64) {
        let record = match wire::channel(body) {
            Ok(record) => record,
            Err(error) => {
                let detail = format!("channel record in the record at offset {offset}: {error}");
                self.report
                    .emit(DiagnosticKind::CorruptRecord, None, None, detail);
                return;
            }
        };
        if let Some(known) = self.channels.get(&record.id) {
            let same = known.schema_id == record.schema_id
                && known.stats.topic == record.topic
                && known.stats.message_encoding == record.message_encoding;
            if !same {
                let detail = format!(
                    "channel id {} is defined again differently (topic {:?}); the first \
                     definition is kept",
                    record.id, record.topic
                );
                self.report.emit(
                    DiagnosticKind::CorruptRecord,
                    Some(&known.stats.topic),
                    None,
                    detail,
                );
            }
            return;
        }
        let mut stats = ChannelStats::new(record.id, record.topic, record.message_encoding);
        stats.schema_name = self
            .schemas
            .get(&record.schema_id)
            .map(|schema| schema.name.clone());
        let group_size = self.session.map_or(0, SessionInfo::group_size);
        self.channels.insert(
            record.id,
            ChannelState {
                schema_id: record.schema_id,
                route: None,
                stats,
                stream: Monotonic::default(),
                participants: vec![Monotonic::default(); group_size],
            },
        );
    }

    fn message(
        &mut self,
        body: &[u8],
        offset: u64,
        unread_from: u64,
        on_event: &mut impl FnMut(Event),
    ) {
        let record = match wire::message(body) {
            Ok(record) => record,
            Err(error) => {
                let detail = format!("message in the record at offset {offset}: {error}");
                self.report
                    .emit(DiagnosticKind::CorruptRecord, None, None, detail);
                return;
            }
        };
        self.messages_read += 1;
        let position = self.messages_read;
        let log_time = record.log_time;
        self.last_message_time = Some(log_time);
        let Some(channel) = self.channels.get_mut(&record.channel_id) else {
            let detail = format!(
                "a message on channel id {}, which no channel record defines, was skipped",
                record.channel_id
            );
            self.report
                .emit(DiagnosticKind::CorruptRecord, None, Some(log_time), detail);
            return;
        };
        channel.stats.observe(log_time);
        let route = match channel.route {
            Some(route) => route,
            None => {
                let route = decide_route(channel, &self.schemas, &mut self.report, log_time);
                channel.route = Some(route);
                route
            }
        };
        let (Route::Contract(kind), Some(session)) = (route, self.session) else {
            return;
        };
        let report = &mut self.report;
        let topic = channel.stats.topic.as_str();
        let skip = |report: &mut Reporter, kind: DiagnosticKind, detail: String| {
            report.emit(kind, Some(topic), Some(log_time), detail);
        };
        if kind != SchemaKind::AudioFeatures {
            if let Err((diagnostic, detail)) =
                check_step(channel.stream.step(log_time), format_args!("this channel"))
            {
                skip(report, diagnostic, detail);
                return;
            }
        }
        let decoded = match decode::decode(kind, record.data, session) {
            Ok(decoded) => decoded,
            Err(error) => {
                let (diagnostic, detail) = decode_diagnostic(error, session);
                skip(report, diagnostic, detail);
                return;
            }
        };
        if let EventKind::Audio(frame) = &decoded.kind {
            let Some(stream) = channel.participants.get_mut(frame.participant) else {
                return;
            };
            let participant = session
                .participants
                .get(frame.participant)
                .map_or("?", String::as_str);
            let stream_name = format_args!("participant {participant} on this channel");
            if let Err((diagnostic, detail)) = check_step(stream.step(log_time), stream_name) {
                skip(report, diagnostic, detail);
                return;
            }
            stream.accept(log_time);
        } else {
            channel.stream.accept(log_time);
        }
        for participant in &decoded.unknown_heads {
            skip(
                report,
                DiagnosticKind::UnknownParticipant,
                format!(
                    "head of {participant:?}, who is not in the roster ({}), dropped from the \
                     tracker frame",
                    session.participants.join(", ")
                ),
            );
        }
        let event = Event {
            log_time,
            kind: decoded.kind,
        };
        match self.reorder.push(event, position, unread_from, on_event) {
            Ok(()) => channel.stats.used += 1,
            Err(too_late) => skip(
                report,
                DiagnosticKind::OutOfOrder,
                format!(
                    "the message came after events up to log time {} had been passed on \
                     (chunks too far out of log-time order to reorder); skipped",
                    too_late.released_up_to
                ),
            ),
        }
    }

    fn finish(
        mut self,
        is_mcap: bool,
        on_event: &mut impl FnMut(Event),
    ) -> (Vec<ChannelStats>, u64, Diagnostics) {
        self.reorder.finish(on_event);
        let contract_messages = self
            .channels
            .values()
            .any(|channel| channel.stats.contract && channel.stats.messages > 0);
        if is_mcap && !contract_messages {
            self.report.emit(
                DiagnosticKind::NoTgmMessages,
                None,
                None,
                "no messages on a schema of the contract (tgm.AudioFeatures, tgm.HeadPoses, …)"
                    .into(),
            );
        }
        let channels = self
            .channels
            .into_values()
            .map(|channel| channel.stats)
            .collect();
        (channels, self.messages_read, self.report.diagnostics)
    }
}

/// Decides, at a channel's first message, whether its messages are decoded.
fn decide_route(
    channel: &mut ChannelState,
    schemas: &HashMap<u16, SchemaEntry>,
    report: &mut Reporter,
    log_time: LogTime,
) -> Route {
    let topic = channel.stats.topic.clone();
    let mut emit = |kind, detail| report.emit(kind, Some(&topic), Some(log_time), detail);
    if channel.schema_id == 0 {
        emit(
            DiagnosticKind::UnknownSchema,
            "the channel has no schema; its messages are ignored".into(),
        );
        return Route::Ignored;
    }
    let Some(schema) = schemas.get(&channel.schema_id) else {
        emit(
            DiagnosticKind::CorruptRecord,
            format!(
                "the channel refers to schema id {}, which no schema record defines; its \
                 messages were skipped",
                channel.schema_id
            ),
        );
        return Route::Ignored;
    };
    channel.stats.schema_name = Some(schema.name.clone());
    let Some(kind) = SchemaKind::from_name(&schema.name) else {
        if schema::looks_like_ours(&schema.name) {
            emit(
                DiagnosticKind::SuspiciousSchema,
                format!(
                    "schema {:?} is in the tgm. namespace but not part of the contract (a typo, \
                     or a newer contract?); its messages were skipped",
                    schema.name
                ),
            );
        } else {
            emit(
                DiagnosticKind::UnknownSchema,
                format!(
                    "schema {:?} is not part of the contract; its messages are ignored",
                    schema.name
                ),
            );
        }
        return Route::Ignored;
    };
    channel.stats.contract = true;
    if schema.encoding != "jsonschema" || channel.stats.message_encoding != "json" {
        emit(
            DiagnosticKind::WrongEncoding,
            format!(
                "schema {} comes with schema encoding {:?} and message encoding {:?}; the \
                 contract requires \"jsonschema\" and \"json\"; its messages were skipped",
                schema.name, schema.encoding, channel.stats.message_encoding
            ),
        );
        return Route::Ignored;
    }
    Route::Contract(kind)
}

/// `stream` names the stream for the report; it is only formatted when there is one.
fn check_step(step: Step, stream: std::fmt::Arguments) -> Result<(), (DiagnosticKind, String)> {
    match step {
        Step::Forward => Ok(()),
        Step::Duplicate => Err((
            DiagnosticKind::DuplicateTimestamp,
            format!("same log time as the previous message of {stream}; skipped"),
        )),
        Step::Backwards { latest } => Err((
            DiagnosticKind::BackwardsTimestamp,
            format!("log time is before the latest message of {stream} ({latest}); skipped"),
        )),
    }
}

fn decode_diagnostic(error: DecodeError, session: &SessionInfo) -> (DiagnosticKind, String) {
    match error {
        DecodeError::BadPayload(detail) => (
            DiagnosticKind::BadPayload,
            format!("{detail}; message skipped"),
        ),
        DecodeError::NonFinite(detail) => (
            DiagnosticKind::NonFiniteNumber,
            format!("{detail}; message skipped"),
        ),
        DecodeError::UnknownParticipant(participant) => (
            DiagnosticKind::UnknownParticipant,
            format!(
                "participant {participant:?} is not in the roster ({}); message skipped",
                session.participants.join(", ")
            ),
        ),
    }
}
