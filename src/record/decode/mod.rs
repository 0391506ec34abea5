//! Decoding: a message payload of one of the contract's schemas becomes an [`EventKind`].
//!
//! Each channel gets its [`Decoder`] once, at its first message, from [`DECODERS`] by the
//! channel's schema encoding and message encoding, as the mcap CLI's transcoders and
//! eduidl/mcapdecode choose theirs; the reader then calls it for every message of the channel and
//! never looks at the encodings again. The contract's own encoding, `jsonschema` schemas with
//! `json` messages, is the first entry ([`json`]). Another encoding is one more module here with
//! its [`Registration`], and one row in [`DECODERS`].
//!
//! Recordings that do not use the contract's schemas (ROS 2 and ROS 1 bags) are read through a
//! topic map instead: [`mapped`] decodes a channel by the ROS message definitions stored in the
//! file ([`ros_definitions`], [`ros_wire`]) and picks the map's fields; the encodings it reads are
//! listed in [`crate::record::topic_map::MAPPED_ENCODINGS`].

pub mod angles;
mod json;
pub mod json_schema;
pub mod mapped;
pub mod ros_definitions;
pub mod ros_wire;
pub mod transforms;

use super::schema;
use super::DiagnosticKind;
use crate::model::{EventKind, SessionInfo};

/// The section-1 schemas, as the reader routes them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SchemaKind {
    AudioFeatures,
    HeadPoses,
    RobotGaze,
    DecisionPoint,
    RobotAction,
    Topic,
}

impl SchemaKind {
    /// The contract's schema of a schema name, if it is one.
    pub fn from_name(name: &str) -> Option<SchemaKind> {
        Some(match name {
            schema::AUDIO_FEATURES => SchemaKind::AudioFeatures,
            schema::HEAD_POSES => SchemaKind::HeadPoses,
            schema::ROBOT_GAZE => SchemaKind::RobotGaze,
            schema::DECISION_POINT => SchemaKind::DecisionPoint,
            schema::ROBOT_ACTION => SchemaKind::RobotAction,
            schema::TOPIC => SchemaKind::Topic,
            _ => return None,
        })
    }
}

/// Why a payload was not turned into an event.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// Not JSON, a missing or unknown field, a wrong type, or a value outside the schema's bounds.
    #[error("{0}")]
    BadPayload(String),
    /// `NaN`, `Infinity` or a number beyond the range of `f64`.
    #[error("{0}")]
    NonFinite(String),
    /// A participant id that is not in the roster.
    #[error("participant {0:?} is not in the roster")]
    UnknownParticipant(String),
}

impl DecodeError {
    /// The diagnostic that skips the message, and its detail.
    pub fn diagnostic(self, session: &SessionInfo) -> (DiagnosticKind, String) {
        match self {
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
}

/// What one payload decodes to: the event, plus any head entries dropped because their
/// participant is not in the roster (the rest of the tracker frame is still good).
#[derive(Debug, Clone, PartialEq)]
pub struct Decoded {
    pub kind: EventKind,
    pub unknown_heads: Vec<String>,
    /// Fields the pipeline does not use that are missing, mistyped or unknown: worth a notice,
    /// never the event.
    pub unused_field_problems: Vec<String>,
    /// The index a `tgm.Topic` payload gives, when it is an integer.
    pub claimed_topic_index: Option<i64>,
}

impl Decoded {
    /// The event alone, with nothing to report beside it.
    pub fn plain(kind: EventKind) -> Decoded {
        Decoded {
            kind,
            unknown_heads: Vec::new(),
            unused_field_problems: Vec::new(),
            claimed_topic_index: None,
        }
    }
}

/// Turns the payloads of one channel into events. There is one per channel, built from the
/// channel's schema, so a decoder may keep whatever it learnt from the schema's text.
pub trait Decoder {
    /// Decodes one payload, resolving participant ids against `session`.
    fn decode(&mut self, payload: &[u8], session: &SessionInfo) -> Result<Decoded, DecodeError>;
}

/// One pair of encodings the reader decodes.
pub struct Registration {
    /// The schema record's `encoding`.
    pub schema_encoding: &'static str,
    /// The channel record's `message_encoding`.
    pub message_encoding: &'static str,
    /// A decoder for one channel of contract schema `kind`, given the schema record's data.
    pub build: fn(kind: SchemaKind, schema_data: &[u8]) -> Box<dyn Decoder>,
}

/// Every pair of encodings the reader decodes.
pub const DECODERS: &[Registration] = &[json::REGISTRATION];

/// A decoder for a channel of schema `kind` with these encodings, if one is registered.
pub fn decoder_for(
    kind: SchemaKind,
    schema_encoding: &str,
    message_encoding: &str,
    schema_data: &[u8],
) -> Option<Box<dyn Decoder>> {
    DECODERS
        .iter()
        .find(|entry| {
            entry.schema_encoding == schema_encoding && entry.message_encoding == message_encoding
        })
        .map(|entry| (entry.build)(kind, schema_data))
}

/// The registered pairs, for a diagnostic: `"jsonschema" and "json"`, joined by `, or `.
pub fn registered_encodings() -> String {
    DECODERS
        .iter()
        .map(|entry| {
            format!(
                "{:?} and {:?}",
                entry.schema_encoding, entry.message_encoding
            )
        })
        .collect::<Vec<_>>()
        .join(", or ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_contract_encodings_get_the_json_decoder_and_others_none() {
        assert!(decoder_for(SchemaKind::Topic, "jsonschema", "json", b"{}").is_some());
        assert!(decoder_for(SchemaKind::Topic, "jsonschema", "cbor", b"{}").is_none());
        assert!(decoder_for(SchemaKind::Topic, "ros2msg", "json", b"").is_none());
        assert_eq!(registered_encodings(), r#""jsonschema" and "json""#);
    }
}
