//! Diagnostics: every problem a recording has, counted, with its first occurrence.
//!
//! Each kind has a fixed [`Severity`], which decides what happens to the message or session and
//! which exit code the command gives (see [`crate::status`]). The table is in the README.

use crate::model::LogTime;
use serde::{Deserialize, Serialize};
use std::borrow::Cow;
use std::collections::BTreeMap;
use std::fmt;

/// What a diagnostic costs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Severity {
    /// Reported once, nothing of the contract is lost (e.g. a rig's extra topics).
    Notice,
    /// One message (or a run of them) was skipped; the session is still converted.
    Loss,
    /// The session cannot be converted and is left out of the batch.
    Fatal,
}

impl Severity {
    pub fn name(self) -> &'static str {
        match self {
            Severity::Notice => "notice",
            Severity::Loss => "loss",
            Severity::Fatal => "fatal",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DiagnosticKind {
    /// Not an MCAP file, or its header cannot be read.
    NotMcap,
    /// The file ends early; everything complete before the cut was used.
    Truncated,
    /// A record (or chunk) is malformed: bad length, bad opcode, undecodable compression.
    CorruptRecord,
    /// A chunk whose CRC does not match; its messages were skipped.
    BadChunkCrc,
    /// No `tgm.session` metadata record.
    MissingSessionMetadata,
    /// The `tgm.session` record is there but unusable (empty roster, duplicate ids, …).
    BadRoster,
    /// A message names a participant who is not in the roster.
    UnknownParticipant,
    /// The payload is not valid JSON, or misses a required field, or has a field of the wrong type.
    BadPayload,
    /// A NaN or infinite number.
    NonFiniteNumber,
    /// A record whose opcode MCAP does not define (or, inside a chunk, that does not belong
    /// there); it is ignored. If it was a damaged message, `count_mismatch` tells.
    UnknownRecord,
    /// The file's own counts (a chunk's message indexes, the Statistics record) list messages
    /// that were not read.
    CountMismatch,
    /// A message whose log time equals the previous one on its channel (for audio: of the same
    /// participant).
    DuplicateTimestamp,
    /// A message whose log time is before the previous one on its channel.
    BackwardsTimestamp,
    /// A message that came after later messages had already been passed on: its chunk is further
    /// out of log-time order than the reader can reorder (no chunk index, beyond the window).
    OutOfOrder,
    /// A message on a schema that is not part of the contract (ignored: rigs carry extra topics).
    UnknownSchema,
    /// A schema name in the `tgm.` namespace that the contract does not define.
    SuspiciousSchema,
    /// A message whose schema encoding or message encoding is not `jsonschema`/`json`.
    WrongEncoding,
    /// The recording has no messages of the contract's schemas.
    NoTgmMessages,
    /// A field the pipeline does not use is missing, mistyped or unknown, or disagrees with what
    /// the pipeline counts (a `tgm.Topic` index that is not the topic's number); the message is
    /// used all the same.
    InformationalField,
    /// Raw audio whose samples cannot be read as the stream's format says (a byte count that is
    /// not whole frames, no or an unusable sample rate or channel count, a rate that differs from
    /// the other microphones'); the message is skipped.
    AudioFormat,
    /// A raw audio stream that has no samples for a stretch of the session (it starts late,
    /// stops, resumes after a gap; a WAV file shorter than the session) or whose samples overlap
    /// ones already placed: silence stands in for the missing ones, overlapping ones are dropped.
    AudioGap,
    /// A WAV file of the map that is missing or unreadable, or that cannot be used with the
    /// others: the session has no audio frames and is left out.
    AudioUnreadable,
    /// Raw audio samples at full scale: the converter clipped.
    AudioClipped,
    /// Raw audio samples that are not finite numbers (NaN or infinite, in a float format): read
    /// as 0.
    AudioNonFinite,
    /// Raw audio hops of digital silence only (a muted or dead microphone, or a gap's filling).
    AudioSilent,
}

impl DiagnosticKind {
    pub fn severity(self) -> Severity {
        use DiagnosticKind::*;
        match self {
            UnknownSchema | UnknownRecord | InformationalField | AudioClipped | AudioSilent => {
                Severity::Notice
            }
            NotMcap | MissingSessionMetadata | BadRoster | NoTgmMessages | AudioUnreadable => {
                Severity::Fatal
            }
            Truncated | CorruptRecord | BadChunkCrc | UnknownParticipant | BadPayload
            | NonFiniteNumber | DuplicateTimestamp | BackwardsTimestamp | OutOfOrder
            | SuspiciousSchema | WrongEncoding | CountMismatch | AudioFormat | AudioGap
            | AudioNonFinite => Severity::Loss,
        }
    }

    pub fn name(self) -> &'static str {
        use DiagnosticKind::*;
        match self {
            NotMcap => "not_mcap",
            Truncated => "truncated",
            CorruptRecord => "corrupt_record",
            BadChunkCrc => "bad_chunk_crc",
            MissingSessionMetadata => "missing_session_metadata",
            BadRoster => "bad_roster",
            UnknownParticipant => "unknown_participant",
            BadPayload => "bad_payload",
            UnknownRecord => "unknown_record",
            CountMismatch => "count_mismatch",
            NonFiniteNumber => "non_finite_number",
            DuplicateTimestamp => "duplicate_timestamp",
            BackwardsTimestamp => "backwards_timestamp",
            OutOfOrder => "out_of_order",
            UnknownSchema => "unknown_schema",
            SuspiciousSchema => "suspicious_schema",
            WrongEncoding => "wrong_encoding",
            NoTgmMessages => "no_tgm_messages",
            InformationalField => "informational_field",
            AudioFormat => "audio_format",
            AudioGap => "audio_gap",
            AudioUnreadable => "audio_unreadable",
            AudioClipped => "audio_clipped",
            AudioNonFinite => "audio_non_finite",
            AudioSilent => "audio_silent",
        }
    }
}

impl fmt::Display for DiagnosticKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// One occurrence of a problem.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Diagnostic {
    pub kind: DiagnosticKind,
    pub file: String,
    /// The topic, where the problem belongs to a message.
    pub topic: Option<String>,
    /// The log time (ns), where known.
    pub log_time: Option<u64>,
    /// What exactly was wrong, for a person.
    pub detail: String,
}

impl Diagnostic {
    /// The diagnostic for a person, with its log time also given in seconds from `start`, the
    /// session's first log time (as `tgm inspect` prints times).
    pub fn display_from(&self, start: Option<LogTime>) -> impl fmt::Display + '_ {
        DiagnosticLine {
            diagnostic: self,
            count: None,
            start,
        }
    }
}

impl fmt::Display for Diagnostic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.display_from(None).fmt(f)
    }
}

impl DiagnosticSummary {
    /// `file: kind xN on topic T at log time …: detail` for a log line (see
    /// [`Diagnostic::display_from`]).
    pub fn display_from(&self, start: Option<LogTime>) -> impl fmt::Display + '_ {
        DiagnosticLine {
            diagnostic: &self.first,
            count: Some(self.count),
            start,
        }
    }
}

struct DiagnosticLine<'a> {
    diagnostic: &'a Diagnostic,
    count: Option<u64>,
    start: Option<LogTime>,
}

impl fmt::Display for DiagnosticLine<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let diagnostic = self.diagnostic;
        write!(f, "{}: {}", escape(&diagnostic.file), diagnostic.kind)?;
        if let Some(count) = self.count.filter(|&count| count > 1) {
            write!(f, " x{count}, first")?;
        }
        if let Some(topic) = &diagnostic.topic {
            write!(f, " on topic {}", escape(topic))?;
        }
        if let Some(t) = diagnostic.log_time {
            write!(f, " at log time {t} ns")?;
            match self.start {
                Some(start) if t >= start => {
                    write!(f, " ({:.3} s after the session start)", seconds(t - start))?
                }
                Some(start) => {
                    write!(f, " ({:.3} s before the session start)", seconds(start - t))?
                }
                None => {}
            }
        }
        write!(f, ": {}", escape(&diagnostic.detail))
    }
}

fn seconds(nanoseconds: u64) -> f64 {
    nanoseconds as f64 * 1e-9
}

/// `text` with control characters (newlines, escape sequences, …) and bidirectional overrides
/// written as Rust escapes (`\n`, `\u{1b}`), so text from a recording or a file name cannot
/// move the cursor, recolour a terminal or forge a line of a log.
pub fn escape(text: &str) -> Cow<'_, str> {
    let unsafe_char =
        |c: char| c.is_control() || matches!(c, '\u{202a}'..='\u{202e}' | '\u{2066}'..='\u{2069}');
    if !text.chars().any(unsafe_char) {
        return Cow::Borrowed(text);
    }
    let mut escaped = String::with_capacity(text.len() + 8);
    for c in text.chars() {
        if unsafe_char(c) {
            escaped.extend(c.escape_debug());
        } else {
            escaped.push(c);
        }
    }
    Cow::Owned(escaped)
}

/// Count and first occurrence of one kind (as `inspect --json` prints it and the manifest keeps it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DiagnosticSummary {
    pub kind: DiagnosticKind,
    pub severity: Severity,
    pub count: u64,
    pub first: Diagnostic,
}

/// All diagnostics of one recording: a count per kind and the first occurrence of each, so memory
/// stays bounded however broken a file is.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Diagnostics {
    by_kind: BTreeMap<DiagnosticKind, DiagnosticSummary>,
}

impl Diagnostics {
    pub fn new() -> Self {
        Self::default()
    }

    /// Record one occurrence. Nothing is logged here: a reader may run on any thread, and the
    /// commands print each file's diagnostics once, in a fixed order, when it is done.
    pub fn report(&mut self, diagnostic: Diagnostic) {
        match self.by_kind.get_mut(&diagnostic.kind) {
            Some(summary) => summary.count += 1,
            None => {
                self.by_kind.insert(
                    diagnostic.kind,
                    DiagnosticSummary {
                        kind: diagnostic.kind,
                        severity: diagnostic.kind.severity(),
                        count: 1,
                        first: diagnostic,
                    },
                );
            }
        }
    }

    /// Add another set (e.g. from a later pass over the same file).
    pub fn merge(&mut self, other: Diagnostics) {
        for (kind, summary) in other.by_kind {
            match self.by_kind.get_mut(&kind) {
                Some(mine) => mine.count += summary.count,
                None => {
                    self.by_kind.insert(kind, summary);
                }
            }
        }
    }

    pub fn is_empty(&self) -> bool {
        self.by_kind.is_empty()
    }

    pub fn count(&self, kind: DiagnosticKind) -> u64 {
        self.by_kind.get(&kind).map_or(0, |s| s.count)
    }

    /// The worst severity present, if any.
    pub fn worst(&self) -> Option<Severity> {
        self.by_kind.values().map(|s| s.severity).max()
    }

    /// Per kind, in a stable order.
    pub fn summaries(&self) -> impl Iterator<Item = &DiagnosticSummary> {
        self.by_kind.values()
    }
}

/// Builds the diagnostics of one file.
pub(crate) struct Reporter {
    file: String,
    pub(crate) diagnostics: Diagnostics,
}

impl Reporter {
    pub(crate) fn new(file: &str) -> Reporter {
        Reporter {
            file: file.to_owned(),
            diagnostics: Diagnostics::new(),
        }
    }

    pub(crate) fn emit(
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn escapes_control_characters_and_keeps_the_rest() {
        assert_eq!(escape("s1\nWARN forged"), "s1\\nWARN forged");
        assert_eq!(escape("\u{1b}[31mred"), "\\u{1b}[31mred");
        assert_eq!(escape("tab\there\r"), "tab\\there\\r");
        assert_eq!(escape("a\u{202e}b"), "a\\u{202e}b");
        assert!(matches!(escape("Müller/日本 \"q\""), Cow::Borrowed(_)));
    }

    #[test]
    fn a_diagnostic_gives_its_log_time_in_seconds_from_the_session_start() {
        let diagnostic = Diagnostic {
            kind: DiagnosticKind::BadPayload,
            file: "a\nb.mcap".into(),
            topic: Some("/audio".into()),
            log_time: Some(3_250_000_000),
            detail: "missing field".into(),
        };
        assert_eq!(
            diagnostic.display_from(Some(1_000_000_000)).to_string(),
            "a\\nb.mcap: bad_payload on topic /audio at log time 3250000000 ns (2.250 s after the \
             session start): missing field"
        );
        assert_eq!(
            diagnostic.display_from(Some(4_000_000_000)).to_string(),
            "a\\nb.mcap: bad_payload on topic /audio at log time 3250000000 ns (0.750 s before the \
             session start): missing field"
        );
        let mut diagnostics = Diagnostics::new();
        diagnostics.report(diagnostic.clone());
        diagnostics.report(diagnostic);
        let summary = diagnostics.summaries().next().expect("one kind");
        assert_eq!(
            summary.display_from(None).to_string(),
            "a\\nb.mcap: bad_payload x2, first on topic /audio at log time 3250000000 ns: missing \
             field"
        );
    }
}
