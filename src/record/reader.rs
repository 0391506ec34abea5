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
//! | `unknown_record` | the record is ignored |
//! | `count_mismatch` | reports messages the file's own counts list but the reader did not find |
//! | `informational_field` | nothing: the message is used (the field is one the pipeline does not use) |
//! | `suspicious_schema`, `wrong_encoding` | once per channel; its messages are skipped |
//! | `no_tgm_messages` | reported at the end of a replay |
//! | `audio_format` | a topic map's raw audio message is skipped (samples not as its format says) |
//! | `audio_gap` | silence stands in for a raw audio stream's missing stretch (overlapping samples are dropped) |
//! | `audio_unreadable` | a map's WAV or FLAC file cannot be used: the session has no audio frames |
//! | `audio_non_finite` | raw audio samples that are NaN or infinite are read as 0 |
//! | `audio_clipped`, `audio_silent` | nothing: raw audio at full scale, or hops of digital silence |
//!
//! Chunks are read in *reading order*: file order, unless the summary's chunk index shows chunks
//! written out of log-time order (some chunk starts before one earlier in the file). Then the
//! indexed chunks are read by seeking, in order of their `message_start_time` (ties: file order),
//! overlapping or not, each chunk's records in file order, and the summary's schema and channel
//! records stand in for the data section's. A chunk's events go on once nothing in the chunks
//! still unread can come before them (the next chunk's start time), so the reorder buffer
//! (`order`) holds only the events of chunks that overlap in time, whatever order the file has
//! them in. Events at one log time keep file order either way.
//!
//! Log times must strictly increase on each channel (on audio channels: for each participant,
//! since one channel carries every participant's frames at the same log time). A message that
//! repeats the latest accepted log time is a duplicate; one before it is backwards. Both are
//! skipped rather than reordered: a channel's own clock going back means its times cannot be
//! trusted, and passing such a message on would put a stale value into a later frame. In file
//! order the file is the writer's sequence, so a step back inside a chunk or between chunks is
//! the channel's. In start-time order only a chunk is: a step back inside a chunk is the
//! channel's, while across chunks (which may overlap, so one channel's messages from two of them
//! arrive interleaved) the reorder buffer puts them in log-time order and only a log time
//! repeated from an overlapping chunk is a duplicate (`channels::Monotonic`). Between channels,
//! any order is legal MCAP and is reordered.
//!
//! What the file counts itself is checked: every message a chunk's message indexes list must be
//! read in that chunk, and, when no damage was reported, as many messages as the Statistics
//! record counts must be read on each channel (`count_mismatch` otherwise). Records with an
//! opcode that MCAP does not define are ignored and counted (`unknown_record`).

use super::channels::ChannelStats;
use super::framing::{MAGIC_LEN, MAX_RECORD_BYTES};
use super::live::{self, Follow, LiveFile};
use super::metadata;
use super::order::{Sink, Watermark, STREAM_IDLE_NS};
use super::replay::Pass;
use super::schema::SESSION_METADATA;
use super::summary::{self, SummaryFacts};
use super::topic_map::TopicMap;
use super::wire::{self, op};
use super::{Diagnostic, DiagnosticKind, Diagnostics};
use crate::model::{Event, LogTime, SessionInfo};
use serde::Serialize;
use std::fs::File;
use std::io::{Read, Seek};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// A replay's sink, keeping the log times of the first and the last event passed on.
struct Spanned<S> {
    sink: S,
    first_event_time: Option<LogTime>,
    last_event_time: Option<LogTime>,
}

impl<S: Sink> Sink for Spanned<S> {
    #[inline]
    fn event(&mut self, event: Event) {
        self.first_event_time.get_or_insert(event.log_time);
        self.last_event_time = Some(event.log_time);
        self.sink.event(event);
    }

    fn clock(&mut self, now: LogTime) {
        self.sink.clock(now);
    }
}

/// Where a recording's session facts (its id and roster) come from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SessionSource {
    /// The file's `tgm.session` metadata record, as the contract has it (SPEC section 1).
    MetadataRecord,
    /// Facts from outside the file, for a rig that records none (a topic map can carry them);
    /// they are held to the same roster rules, and the file's own record is not read.
    Given(SessionInfo),
    /// No usable facts, for the reason given (reported as `bad_roster`).
    Unusable(String),
}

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
    /// The topic map that routes the topics it names, if one was given.
    map: Option<Arc<TopicMap>>,
    /// How the file is followed while it is written (`Recording::open_live`).
    follow: Option<Follow>,
    /// Where the bytes come from when they are not the local file at `path`.
    bytes: Option<Arc<dyn RecordingBytes>>,
}

/// The bytes of a recording that is not a local file (an object in object storage), read with
/// seeks, as a file is: every pass over it opens a reader of its own.
pub trait RecordingBytes: Send + Sync + std::fmt::Debug {
    /// The recording's size in bytes.
    fn size(&self) -> u64;
    /// A reader at the start of the recording.
    fn open(&self) -> std::io::Result<Box<dyn ReadSeek>>;
}

/// What the reader reads from: a file, or [`RecordingBytes`]' reader.
pub trait ReadSeek: Read + Seek + Send {}

impl<T: Read + Seek + Send> ReadSeek for T {}

/// What a replay read.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ReplayStats {
    /// Message records read, on every channel.
    pub messages_read: u64,
    /// Messages used, on every channel: the sum of the channels' `used`. A message is used when
    /// the pipeline took what it holds, whether it made one event (a contract message), several
    /// (a tf message moving three heads), none of its own (a speaking flag a map keeps for the
    /// next audio frame), or audio frames computed from its samples.
    pub messages_used: u64,
    /// Log time of the first and the last event passed on.
    pub first_event_time: Option<LogTime>,
    pub last_event_time: Option<LogTime>,
    /// Every channel the file defines, by channel id.
    pub channels: Vec<ChannelStats>,
}

impl ReplayStats {
    /// Where the session starts, for times given relative to it: the first event passed on, or
    /// when none was, the first message on any channel.
    pub fn start_log_time(&self) -> Option<LogTime> {
        self.first_event_time.or_else(|| {
            self.channels
                .iter()
                .filter_map(|channel| channel.first_log_time)
                .min()
        })
    }
}

impl Recording {
    /// Opens the file and reads its session facts (summary + metadata index when present, else a
    /// linear scan of top-level records). Only an I/O error opening the file is `Err`; every other
    /// problem is a diagnostic.
    pub fn open(path: &Path) -> std::io::Result<Recording> {
        Recording::open_with(path, SessionSource::MetadataRecord)
    }

    /// A recording of which nothing is read yet.
    fn unread(path: &Path, follow: Option<Follow>) -> Recording {
        Recording {
            path: path.to_path_buf(),
            name: path.display().to_string(),
            is_mcap: false,
            session: None,
            facts: SummaryFacts::default(),
            open_diagnostics: Diagnostics::new(),
            diagnostics: Diagnostics::new(),
            map: None,
            follow,
            bytes: None,
        }
    }

    /// [`Recording::open`], with the session facts from `source`.
    pub fn open_with(path: &Path, source: SessionSource) -> std::io::Result<Recording> {
        require_regular_file(path)?;
        let file = File::open(path)?;
        let file_len = file.metadata()?.len();
        Recording::unread(path, None).read_facts(file, file_len, source)
    }

    /// A recording whose bytes come from `bytes`, at `path` (a local path, or an object's URL),
    /// which names it in diagnostics, with the session facts from `source`; read as
    /// [`Recording::open_with`] reads a file.
    pub fn open_bytes(
        path: &Path,
        bytes: Arc<dyn RecordingBytes>,
        source: SessionSource,
    ) -> std::io::Result<Recording> {
        let file = bytes.open()?;
        let file_len = bytes.size();
        let mut recording = Recording::unread(path, None);
        recording.bytes = Some(bytes);
        recording.read_facts(file, file_len, source)
    }

    /// Reads the session facts of a recording of `file_len` bytes from `file`.
    fn read_facts(
        mut self,
        mut file: impl Read + Seek,
        file_len: u64,
        source: SessionSource,
    ) -> std::io::Result<Recording> {
        let recording = &mut self;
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
                recording.session = match source {
                    SessionSource::MetadataRecord => recording.find_session(file)?,
                    SessionSource::Given(session) => recording.given_session(session),
                    SessionSource::Unusable(problem) => {
                        recording.report(DiagnosticKind::BadRoster, problem);
                        None
                    }
                };
            }
        }
        recording.diagnostics = recording.open_diagnostics.clone();
        Ok(self)
    }

    /// Opens the file with its session facts and its topics' routing from `map` (checked against
    /// the file with [`TopicMap::check`] first); the facts the map leaves out come from the file
    /// ([`TopicMap::session_for`]).
    pub fn open_mapped(path: &Path, map: Arc<TopicMap>) -> std::io::Result<Recording> {
        let mut recording = Recording::open_with(path, mapped_source(&map, path))?;
        recording.map = Some(map);
        Ok(recording)
    }

    /// [`Recording::open_mapped`] of the recording at `path` whose bytes come from `bytes`: the
    /// map takes its file-name facts (and a rosbag2 bag's) from `path` itself, which names it in
    /// diagnostics.
    pub fn open_bytes_mapped(
        path: &Path,
        bytes: Arc<dyn RecordingBytes>,
        map: Arc<TopicMap>,
    ) -> std::io::Result<Recording> {
        let source = mapped_source(&map, path);
        let mut recording = Recording::open_bytes(path, bytes, source)?;
        recording.map = Some(map);
        Ok(recording)
    }

    /// Opens a file that may still be being written (or not yet created: it is waited for as long
    /// as the idle timeout), to be followed: it is read linearly from
    /// its start (a file being written has no summary yet), each read at its end waiting for it
    /// to grow (`live`), and the session facts are those of the first `tgm.session` record.
    /// Events are ordered by the stream watermark with `follow`'s stream idle timeout.
    /// Diagnostics call it `name` (a stream on stdin is read from a spool file that is gone once
    /// the replay ends).
    pub fn open_live(path: &Path, name: &str, follow: Follow) -> std::io::Result<Recording> {
        live::wait_for_file(path, &follow)?;
        require_regular_file(path)?;
        let mut file = LiveFile::open(path, &follow)?;
        let mut recording = Recording {
            name: name.to_string(),
            ..Recording::unread(path, Some(follow))
        };
        let mut magic = Vec::with_capacity(MAGIC_LEN as usize);
        (&mut file).take(MAGIC_LEN).read_to_end(&mut magic)?;
        if magic.len() < MAGIC_LEN as usize {
            let detail = format!(
                "the file holds {} bytes and stopped growing: too short to be MCAP",
                magic.len()
            );
            recording.report(DiagnosticKind::NotMcap, detail);
        } else if magic != mcap::MAGIC {
            recording.report(
                DiagnosticKind::NotMcap,
                "the file does not start with the MCAP magic".into(),
            );
        } else {
            recording.is_mcap = true;
            let mut found = Vec::new();
            scan_for_session(file, &mut found)?;
            recording.session = recording.session_from(found, "in the data section");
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
    pub fn replay(&mut self, on_event: impl FnMut(Event)) -> ReplayStats {
        self.replay_to(on_event)
    }

    /// [`Recording::replay`] into a [`Sink`], which also hears the clock of the stream watermark
    /// (a file without a chunk index).
    pub fn replay_to(&mut self, on_event: impl Sink) -> ReplayStats {
        let mut spanned = Spanned {
            sink: on_event,
            first_event_time: None,
            last_event_time: None,
        };
        let start_time_order = summary::start_time_order(&self.facts);
        let stream_idle = self
            .follow
            .as_ref()
            .map_or(STREAM_IDLE_NS, |follow| follow.stream_idle_ns);
        let watermark = match &start_time_order {
            // Chunk `rank` of the reading order is at place `rank`.
            Some(order) => Watermark::in_start_time_order(order.iter().map(|read| {
                (
                    read.chunk.message_start_time,
                    read.position_before.saturating_add(1),
                )
            })),
            None if self.facts.chunks.is_empty() => Watermark::streams(stream_idle),
            None => Watermark::from_chunks(
                self.facts
                    .chunks
                    .iter()
                    .map(|chunk| (chunk.offset, chunk.message_start_time)),
            ),
        };
        let mut pass = Pass::new(
            &self.path,
            &self.name,
            self.session.as_ref(),
            self.map.clone(),
            watermark,
        );
        pass.learn_summary(&self.facts);
        if let (true, Some(follow)) = (self.is_mcap, &self.follow) {
            match LiveFile::open(&self.path, follow) {
                Ok(file) => pass.read_file(file, &self.facts, &mut spanned),
                Err(error) => pass.unreadable(&error),
            }
        } else if self.is_mcap {
            let opened = match &self.bytes {
                Some(bytes) => bytes.open(),
                None => File::open(&self.path).map(|file| Box::new(file) as Box<dyn ReadSeek>),
            };
            match (opened, &start_time_order) {
                (Ok(file), Some(order)) => pass.read_chunks_in_order(file, order, &mut spanned),
                (Ok(file), None) => pass.read_file(file, &self.facts, &mut spanned),
                (Err(error), _) => pass.unreadable(&error),
            }
        }
        let (channels, messages_read, diagnostics) = pass.finish(self.is_mcap, &mut spanned);
        self.diagnostics = self.open_diagnostics.clone();
        self.diagnostics.merge(diagnostics);
        ReplayStats {
            messages_read,
            messages_used: channels.iter().map(|channel| channel.used).sum(),
            first_event_time: spanned.first_event_time,
            last_event_time: spanned.last_event_time,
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

    fn given_session(&mut self, session: SessionInfo) -> Option<SessionInfo> {
        match metadata::check(&session) {
            Ok(()) => Some(session),
            Err(problem) => {
                self.report(
                    DiagnosticKind::BadRoster,
                    format!("the session facts given for the file: {problem}"),
                );
                None
            }
        }
    }

    /// Finds the `tgm.session` record: through the summary's metadata index when the writer
    /// indexed metadata, else by scanning the top-level records up to the first one.
    fn find_session(&mut self, mut file: impl Read + Seek) -> std::io::Result<Option<SessionInfo>> {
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
        Ok(self.session_from(found, how))
    }

    /// The session of the `tgm.session` records `found` (looked for `how`): the first, if it is
    /// usable and every other agrees with it.
    fn session_from(
        &mut self,
        found: Vec<Result<SessionInfo, metadata::RosterProblem>>,
        how: &str,
    ) -> Option<SessionInfo> {
        let mut records = found.into_iter();
        let Some(first) = records.next() else {
            self.report(
                DiagnosticKind::MissingSessionMetadata,
                format!("no {SESSION_METADATA} metadata record {how}"),
            );
            return None;
        };
        let session = match first {
            Ok(session) => session,
            Err(problem) => {
                self.report(
                    DiagnosticKind::BadRoster,
                    format!("{SESSION_METADATA}: {problem}"),
                );
                return None;
            }
        };
        if records.any(|other| other.as_ref() != Ok(&session)) {
            self.report(
                DiagnosticKind::BadRoster,
                format!("the file holds several {SESSION_METADATA} records that disagree"),
            );
            return None;
        }
        Some(session)
    }
}

/// The session facts of the recording at `path` read through `map`.
fn mapped_source(map: &TopicMap, path: &Path) -> SessionSource {
    match map.session_for(path) {
        Ok(session) => SessionSource::Given(session),
        Err(problem) => SessionSource::Unusable(format!("{}: {problem}", map.name)),
    }
}

/// Refuses anything but a regular file (symlinks are followed), before it is opened: opening a
/// FIFO blocks until a writer comes, and `/dev/zero` or `/dev/urandom` never end.
pub fn require_regular_file(path: &Path) -> std::io::Result<()> {
    let file_type = std::fs::metadata(path)?.file_type();
    if file_type.is_file() {
        return Ok(());
    }
    Err(std::io::Error::new(
        std::io::ErrorKind::InvalidInput,
        format!(
            "the path names {}, not a regular file; only regular files are read as recordings",
            file_type_name(file_type)
        ),
    ))
}

fn file_type_name(file_type: std::fs::FileType) -> &'static str {
    if file_type.is_dir() {
        return "a folder";
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if file_type.is_fifo() {
            return "a FIFO (named pipe)";
        }
        if file_type.is_char_device() {
            return "a character device";
        }
        if file_type.is_block_device() {
            return "a block device";
        }
        if file_type.is_socket() {
            return "a socket";
        }
    }
    "not a regular file"
}

/// Whether a file that starts with `version ` is a Git LFS pointer (the text format is fixed:
/// `version https://git-lfs.github.com/spec/v1`).
fn is_lfs_pointer(file: &mut impl Read) -> std::io::Result<bool> {
    const REST: &[u8] = b"https://git-lfs.github.com/spec/";
    let mut rest = Vec::with_capacity(REST.len());
    file.take(REST.len() as u64).read_to_end(&mut rest)?;
    Ok(rest == REST)
}

/// Scans the top-level records up to the first `tgm.session` metadata record, reading only each
/// record's opcode and length and the bodies of metadata records: chunks, message indexes and
/// the rest are skipped by seeking. A recording without such a record (a ROS bag) is looked
/// through in a few reads per chunk, not read whole: the session facts of a rig's bag are
/// looked for twice (checking the map, then opening it), which read a 22.7 MB bag three times
/// over with its replay. Damage stops the scan quietly: the replay reports it.
fn scan_for_session(
    file: impl Read + Seek,
    found: &mut Vec<Result<SessionInfo, metadata::RosterProblem>>,
) -> std::io::Result<()> {
    // Small reads: every record costs about one read and one seek, which a file of few, large
    // records wants (the ROS 2 triad of BENCHMARKS.md: 40 chunks of 9.3 MB in all, and after
    // each a message index per channel, 440 of 13.4 MB), while a file of many small records
    // outside chunks still gets dozens of them a read.
    let mut reader = std::io::BufReader::with_capacity(4096, file);
    reader.seek(std::io::SeekFrom::Start(MAGIC_LEN))?;
    let mut header = [0u8; 9];
    let mut body = Vec::new();
    loop {
        if reader.read_exact(&mut header).is_err() {
            return Ok(());
        }
        let opcode = header[0];
        let length = u64::from_le_bytes(header[1..].try_into().expect("eight bytes"));
        if length > MAX_RECORD_BYTES as u64 || matches!(opcode, op::DATA_END | op::FOOTER) {
            return Ok(());
        }
        if opcode != op::METADATA {
            reader.seek_relative(length as i64)?;
            continue;
        }
        body.clear();
        let read = (&mut reader).take(length).read_to_end(&mut body)?;
        if read as u64 != length {
            return Ok(());
        }
        if let Ok(record) = wire::metadata(&body) {
            if record.name == SESSION_METADATA {
                found.push(metadata::session_info(&record.entries));
                return Ok(());
            }
        }
    }
}
