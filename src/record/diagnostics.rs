//! Diagnostics: every problem a recording has, counted, with its first occurrence.
//!
//! Each kind has a fixed [`Severity`], which decides what happens to the message or session and
//! which exit code the command gives (see [`crate::status`]). The table is in the README.

use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt;

/// What a diagnostic costs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Severity {
    /// Reported once, nothing of the contract is lost (e.g. a rig's extra topics).
    Notice,
    /// One message (or a run of them) was skipped; the session is still converted.
    Loss,
    /// The session cannot be converted and is left out of the batch.
    Fatal,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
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
}

impl DiagnosticKind {
    pub fn severity(self) -> Severity {
        use DiagnosticKind::*;
        match self {
            UnknownSchema => Severity::Notice,
            NotMcap | MissingSessionMetadata | BadRoster | NoTgmMessages => Severity::Fatal,
            Truncated | CorruptRecord | BadChunkCrc | UnknownParticipant | BadPayload
            | NonFiniteNumber | DuplicateTimestamp | BackwardsTimestamp | OutOfOrder
            | SuspiciousSchema | WrongEncoding => Severity::Loss,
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
            NonFiniteNumber => "non_finite_number",
            DuplicateTimestamp => "duplicate_timestamp",
            BackwardsTimestamp => "backwards_timestamp",
            OutOfOrder => "out_of_order",
            UnknownSchema => "unknown_schema",
            SuspiciousSchema => "suspicious_schema",
            WrongEncoding => "wrong_encoding",
            NoTgmMessages => "no_tgm_messages",
        }
    }
}

impl fmt::Display for DiagnosticKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// One occurrence of a problem.
#[derive(Debug, Clone, PartialEq, Serialize)]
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

impl fmt::Display for Diagnostic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.file, self.kind)?;
        if let Some(topic) = &self.topic {
            write!(f, " on topic {topic}")?;
        }
        if let Some(t) = self.log_time {
            write!(f, " at log time {t}")?;
        }
        write!(f, ": {}", self.detail)
    }
}

/// Count and first occurrence of one kind.
#[derive(Debug, Clone, PartialEq, Serialize)]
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

    /// Record one occurrence; the first of each kind is logged as a warning.
    pub fn report(&mut self, diagnostic: Diagnostic) {
        match self.by_kind.get_mut(&diagnostic.kind) {
            Some(summary) => summary.count += 1,
            None => {
                tracing::warn!("{diagnostic}");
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
