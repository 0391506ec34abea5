//! The contract's encoding: `json` payloads of the section-1 schemas (`jsonschema`), decoded with
//! typed serde structs into [`EventKind`]s.
//!
//! Payload structs borrow their strings from the message bytes where JSON allows it, and follow
//! the schemas in `schemas/`: every listed field is required (`null` only where allowed), unknown
//! fields are rejected (`additionalProperties: false`), and the schemas' numeric bounds hold.
//! serde_json rejects `NaN`/`Infinity` literals and numbers that overflow `f64`; those errors are
//! told apart from other bad JSON by looking at the payload text, so they get their own kind.
//! Audio and head-pose payloads are read by [`fast`] instead of serde_json, in any layout, unless
//! they hold escapes or anything else it declines; both build the same payload structs, which then
//! go through the same checks.

mod fast;

use super::{DecodeError, Decoded, Decoder, Registration, SchemaKind};
use crate::model::{
    plausible, ActionKind, Addressee, AudioFrame, DecisionReason, EventKind, HeadPose, RobotAction,
    SessionInfo,
};
use serde::{Deserialize, Deserializer};
use std::borrow::Cow;

#[cfg_attr(test, derive(Debug))]
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct AudioPayload<'a> {
    #[serde(borrow)]
    participant: Cow<'a, str>,
    /// The participant's node, when the fast path found the id in the roster as it read it
    /// (serde leaves it `None`; it is no member of the payload).
    #[serde(skip)]
    node: Option<usize>,
    energy: f64,
    #[serde(deserialize_with = "required_nullable")]
    pitch: Option<f64>,
    speaking: bool,
}

#[cfg_attr(test, derive(Debug))]
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct HeadPosesPayload<'a> {
    #[serde(borrow)]
    heads: Vec<HeadPayload<'a>>,
}

#[cfg_attr(test, derive(Debug))]
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct HeadPayload<'a> {
    #[serde(borrow)]
    participant: Cow<'a, str>,
    /// As [`AudioPayload::node`].
    #[serde(skip)]
    node: Option<usize>,
    position: Vector3,
    orientation: Quaternion,
}

#[cfg_attr(test, derive(Debug))]
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Vector3 {
    x: f64,
    y: f64,
    z: f64,
}

#[cfg_attr(test, derive(Debug))]
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Quaternion {
    x: f64,
    y: f64,
    z: f64,
    w: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RobotGazePayload<'a> {
    #[serde(borrow, deserialize_with = "required_nullable")]
    target: Option<Cow<'a, str>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct DecisionPointPayload {
    reason: DecisionReason,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RobotActionPayload<'a> {
    #[serde(borrow)]
    who: Cow<'a, str>,
    what: ActionKind,
    /// Not used by the pipeline, so read leniently (`None` = missing).
    #[serde(default, deserialize_with = "present")]
    utterance: Option<serde_json::Value>,
}

/// A field whose absence is told apart from `null` (`None` = absent).
fn present<'de, D, T>(deserializer: D) -> Result<Option<T>, D::Error>
where
    D: Deserializer<'de>,
    T: Deserialize<'de>,
{
    T::deserialize(deserializer).map(Some)
}

/// `jsonschema` schemas with `json` messages, the contract's encoding (SPEC section 1).
pub(super) const REGISTRATION: Registration = Registration {
    schema_encoding: "jsonschema",
    message_encoding: "json",
    build,
};

/// The payload structs below follow the contract's schemas (`schemas/`), so the schema text a
/// file carries is not read.
fn build(kind: SchemaKind, _schema_data: &[u8]) -> Box<dyn Decoder> {
    Box::new(JsonDecoder {
        kind,
        layout: fast::Layout::default(),
    })
}

struct JsonDecoder {
    kind: SchemaKind,
    /// The layout of the channel's latest payload, for the fast path.
    layout: fast::Layout,
}

impl Decoder for JsonDecoder {
    fn decode(&mut self, payload: &[u8], session: &SessionInfo) -> Result<Decoded, DecodeError> {
        decode_in(self.kind, payload, session, &mut self.layout)
    }
}

/// A field that must be present but may be `null` (serde would otherwise treat a missing
/// `Option` field as `None`).
fn required_nullable<'de, D, T>(deserializer: D) -> Result<Option<T>, D::Error>
where
    D: Deserializer<'de>,
    T: Deserialize<'de>,
{
    Option::<T>::deserialize(deserializer)
}

/// [`decode_in`] of a channel's first payload.
#[cfg(test)]
fn decode(kind: SchemaKind, payload: &[u8], session: &SessionInfo) -> Result<Decoded, DecodeError> {
    decode_in(kind, payload, session, &mut fast::Layout::default())
}

/// Decodes one payload of schema `kind` on a channel whose payloads so far were in `layout`,
/// resolving participant ids against `session`.
fn decode_in(
    kind: SchemaKind,
    payload: &[u8],
    session: &SessionInfo,
    layout: &mut fast::Layout,
) -> Result<Decoded, DecodeError> {
    let plain = |kind| Ok(Decoded::plain(kind));
    match kind {
        // The two high-rate schemas try the byte-level reader first: serde_json dominated the
        // conversion's profile (issue 7), and the checks below run on either parser's result.
        SchemaKind::AudioFeatures => {
            let parsed = match fast::audio(payload, session, layout) {
                Some(parsed) => parsed,
                None => parse(payload)?,
            };
            plain(audio(parsed, session)?)
        }
        SchemaKind::HeadPoses => {
            let parsed = match fast::head_poses(payload, session, layout) {
                Some(parsed) => parsed,
                None => parse(payload)?,
            };
            head_poses(parsed, session)
        }
        SchemaKind::RobotGaze => {
            let gaze: RobotGazePayload = parse(payload)?;
            let target = match gaze.target {
                None => None,
                Some(id) => Some(node(session, &id)?),
            };
            plain(EventKind::RobotGaze { target })
        }
        SchemaKind::DecisionPoint => {
            let decision: DecisionPointPayload = parse(payload)?;
            plain(EventKind::DecisionPoint {
                reason: decision.reason,
            })
        }
        SchemaKind::RobotAction => {
            let action: RobotActionPayload = parse(payload)?;
            let who = if action.who == "group" {
                Addressee::Group
            } else {
                Addressee::Participant(node(session, &action.who)?)
            };
            let mut problems = Vec::new();
            let utterance = match action.utterance {
                None => {
                    problems.push("utterance is missing".to_owned());
                    None
                }
                Some(serde_json::Value::Null) => None,
                Some(serde_json::Value::String(utterance)) => Some(utterance),
                Some(other) => {
                    problems.push(format!("utterance {other} is not a string or null"));
                    None
                }
            };
            let mut decoded = Decoded::plain(EventKind::RobotAction(RobotAction {
                who,
                what: action.what,
                utterance,
            }));
            decoded.unused_field_problems = problems;
            Ok(decoded)
        }
        SchemaKind::Topic => topic(parse(payload)?),
    }
}

/// A `tgm.Topic` message opens a topic whatever its fields hold: the pipeline counts topic
/// messages and uses neither field. `index` is kept as the payload gives it when it is an integer
/// (the reader compares it with its count); anything that does not fit is a problem to report.
fn topic(mut payload: serde_json::Map<String, serde_json::Value>) -> Result<Decoded, DecodeError> {
    let mut problems = Vec::new();
    let index = match payload.remove("index") {
        Some(value) => match value.as_i64() {
            Some(index) => Some(index),
            None => {
                problems.push(format!("index {value} is not an integer"));
                None
            }
        },
        None => {
            problems.push("index is missing".to_owned());
            None
        }
    };
    let question = match payload.remove("question") {
        Some(serde_json::Value::String(question)) => question,
        Some(other) => {
            problems.push(format!("question {other} is not a string"));
            String::new()
        }
        None => {
            problems.push("question is missing".to_owned());
            String::new()
        }
    };
    for field in payload.keys() {
        problems.push(format!("{field:?} is not a field of the schema"));
    }
    let mut decoded = Decoded::plain(EventKind::Topic {
        index: index.unwrap_or(0),
        question,
    });
    decoded.claimed_topic_index = index;
    decoded.unused_field_problems = problems;
    Ok(decoded)
}

fn audio(payload: AudioPayload, session: &SessionInfo) -> Result<EventKind, DecodeError> {
    let energy = finite("energy", payload.energy)?;
    let pitch = match payload.pitch {
        None => None,
        Some(pitch) => {
            let pitch = finite("pitch", pitch)?;
            if pitch <= 0.0 {
                return Err(DecodeError::BadPayload(format!(
                    "pitch {pitch} Hz is not positive (unvoiced frames have pitch null)"
                )));
            }
            Some(pitch)
        }
    };
    plausible::audio(energy, pitch).map_err(DecodeError::BadPayload)?;
    Ok(EventKind::Audio(AudioFrame {
        participant: match payload.node {
            Some(node) => node,
            None => node(session, &payload.participant)?,
        },
        energy,
        pitch,
        speaking: payload.speaking,
    }))
}

fn head_poses(payload: HeadPosesPayload, session: &SessionInfo) -> Result<Decoded, DecodeError> {
    let mut heads: Vec<HeadPose> = Vec::with_capacity(payload.heads.len());
    let mut unknown_heads = Vec::new();
    for head in payload.heads {
        let position = [
            finite("position.x", head.position.x)?,
            finite("position.y", head.position.y)?,
            finite("position.z", head.position.z)?,
        ];
        let orientation = [
            finite("orientation.x", head.orientation.x)?,
            finite("orientation.y", head.orientation.y)?,
            finite("orientation.z", head.orientation.z)?,
            finite("orientation.w", head.orientation.w)?,
        ];
        plausible::position(position).map_err(|problem| {
            DecodeError::BadPayload(format!("{}: {problem}", head.participant))
        })?;
        if let Some(component) = orientation.iter().find(|c| !(-1.0..=1.0).contains(*c)) {
            return Err(DecodeError::BadPayload(format!(
                "orientation component {component} of {} is outside [-1, 1]",
                head.participant
            )));
        }
        // A zero quaternion is no rotation at all (a tracker's placeholder for "unknown"): it
        // has no facing direction, so it must not pass as a tracked head.
        if orientation.iter().map(|c| c * c).sum::<f64>() < 1e-12 {
            return Err(DecodeError::BadPayload(format!(
                "orientation of {} is the zero quaternion",
                head.participant
            )));
        }
        let Some(participant) = head.node.or_else(|| session.node_index(&head.participant)) else {
            unknown_heads.push(head.participant.into_owned());
            continue;
        };
        if heads.iter().any(|h| h.participant == participant) {
            return Err(DecodeError::BadPayload(format!(
                "participant {} appears twice in one tracker frame",
                head.participant
            )));
        }
        heads.push(HeadPose {
            participant,
            position,
            orientation,
        });
    }
    let mut decoded = Decoded::plain(EventKind::HeadPoses(heads));
    decoded.unknown_heads = unknown_heads;
    Ok(decoded)
}

fn node(session: &SessionInfo, participant: &str) -> Result<usize, DecodeError> {
    session
        .node_index(participant)
        .ok_or_else(|| DecodeError::UnknownParticipant(participant.to_owned()))
}

/// serde_json cannot produce a non-finite `f64` from JSON text today; the check keeps that a
/// property of this module rather than of a dependency's version.
fn finite(field: &str, value: f64) -> Result<f64, DecodeError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(DecodeError::NonFinite(format!("{field} is {value}")))
    }
}

fn parse<'a, T: Deserialize<'a>>(payload: &'a [u8]) -> Result<T, DecodeError> {
    // One UTF-8 check of the whole payload is cheaper than serde_json's check of every string.
    let text = std::str::from_utf8(payload)
        .map_err(|error| DecodeError::BadPayload(format!("the payload is not UTF-8: {error}")))?;
    serde_json::from_str(text).map_err(|error| classify(&error, payload))
}

/// Tells a non-finite number apart from other bad JSON.
fn classify(error: &serde_json::Error, payload: &[u8]) -> DecodeError {
    let message = error.to_string();
    if error.is_syntax() {
        if message.starts_with("number out of range") {
            return DecodeError::NonFinite(format!("a number beyond the range of f64 ({message})"));
        }
        if let Some(token) = token_at(payload, error.line(), error.column()) {
            let unsigned = token.trim_start_matches(['-', '+']).to_ascii_lowercase();
            if matches!(unsigned.as_str(), "nan" | "infinity" | "inf") {
                return DecodeError::NonFinite(format!("{token} is not a finite number"));
            }
        }
    }
    DecodeError::BadPayload(message)
}

/// The bare word around serde_json's (1-based line, 1-based byte column) error position.
fn token_at(payload: &[u8], line: usize, column: usize) -> Option<String> {
    let line_start = if line <= 1 {
        0
    } else {
        let newline = payload
            .iter()
            .enumerate()
            .filter(|(_, byte)| **byte == b'\n')
            .nth(line - 2)?
            .0;
        newline + 1
    };
    let position = line_start + column.checked_sub(1)?;
    if position >= payload.len() {
        return None;
    }
    let is_word = |byte: &u8| byte.is_ascii_alphanumeric() || matches!(byte, b'-' | b'+' | b'.');
    let start = payload[..position]
        .iter()
        .rposition(|byte| !is_word(byte))
        .map_or(0, |p| p + 1);
    let end = payload[position..]
        .iter()
        .position(|byte| !is_word(byte))
        .map_or(payload.len(), |p| position + p);
    String::from_utf8(payload[start..end].to_vec()).ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn session() -> SessionInfo {
        SessionInfo {
            session_id: "s".into(),
            participants: vec!["p0".into(), "p1".into(), "p2".into()],
            task: None,
            site: None,
        }
    }

    fn kind_of(kind: SchemaKind, payload: &str) -> Result<EventKind, DecodeError> {
        decode(kind, payload.as_bytes(), &session()).map(|decoded| decoded.kind)
    }

    #[test]
    fn audio_resolves_the_participant_to_its_node() {
        let event = kind_of(
            SchemaKind::AudioFeatures,
            r#"{"participant": "p2", "energy": -32.5, "pitch": 182.0, "speaking": true}"#,
        );
        assert_eq!(
            event,
            Ok(EventKind::Audio(AudioFrame {
                participant: 2,
                energy: -32.5,
                pitch: Some(182.0),
                speaking: true
            }))
        );
        let unvoiced = kind_of(
            SchemaKind::AudioFeatures,
            r#"{"participant":"p0","energy":-60,"pitch":null,"speaking":false}"#,
        );
        assert!(matches!(
            unvoiced,
            Ok(EventKind::Audio(AudioFrame {
                pitch: None,
                participant: 0,
                ..
            }))
        ));
    }

    #[test]
    fn escaped_participant_ids_still_resolve() {
        let event = kind_of(
            SchemaKind::AudioFeatures,
            r#"{"participant":"p\u0031","energy":-30,"pitch":null,"speaking":false}"#,
        );
        assert!(matches!(
            event,
            Ok(EventKind::Audio(AudioFrame { participant: 1, .. }))
        ));
    }

    #[test]
    fn a_zero_quaternion_is_a_bad_payload() {
        let event = kind_of(
            SchemaKind::HeadPoses,
            r#"{"heads":[{"participant":"p0","position":{"x":0,"y":0,"z":1.2},
                "orientation":{"x":0,"y":0,"z":0,"w":0}}]}"#,
        );
        assert!(matches!(event, Err(DecodeError::BadPayload(m)) if m.contains("zero quaternion")));
    }

    #[test]
    fn a_missing_nullable_field_is_a_bad_payload() {
        let event = kind_of(
            SchemaKind::AudioFeatures,
            r#"{"participant":"p0","energy":-30,"speaking":false}"#,
        );
        assert!(matches!(event, Err(DecodeError::BadPayload(m)) if m.contains("pitch")));
    }

    #[test]
    fn unknown_fields_and_wrong_types_are_bad_payloads() {
        for payload in [
            r#"{"participant":"p0","energy":-30,"pitch":null,"speaking":false,"x":1}"#,
            r#"{"participant":"p0","energy":"loud","pitch":null,"speaking":false}"#,
            r#"{"participant":"p0","energy":-30,"pitch":-5,"speaking":false}"#,
            r#"not json"#,
        ] {
            assert!(
                matches!(
                    kind_of(SchemaKind::AudioFeatures, payload),
                    Err(DecodeError::BadPayload(_))
                ),
                "{payload}"
            );
        }
    }

    #[test]
    fn nan_infinity_and_overflow_are_non_finite() {
        for energy in ["NaN", "-Infinity", "Infinity", "1e999", "-1e999"] {
            let payload =
                format!(r#"{{"participant":"p0","energy":{energy},"pitch":null,"speaking":true}}"#);
            assert!(
                matches!(
                    kind_of(SchemaKind::AudioFeatures, &payload),
                    Err(DecodeError::NonFinite(_))
                ),
                "{energy}"
            );
        }
        let multi_line = "{\"heads\": [\n {\"participant\": \"p0\",\n  \"position\": {\"x\": NaN, \
                          \"y\": 0, \"z\": 1}, \"orientation\": {\"x\":0,\"y\":0,\"z\":0,\"w\":1}}]}";
        assert!(matches!(
            kind_of(SchemaKind::HeadPoses, multi_line),
            Err(DecodeError::NonFinite(_))
        ));
    }

    #[test]
    fn a_nan_inside_a_string_is_not_mistaken_for_a_number() {
        let event = kind_of(SchemaKind::Topic, r#"{"index": 1, "question": "NaN"}"#);
        assert_eq!(
            event,
            Ok(EventKind::Topic {
                index: 1,
                question: "NaN".into()
            })
        );
        let broken = kind_of(SchemaKind::Topic, r#"{"index": 1, "question": NaNa}"#);
        assert!(matches!(broken, Err(DecodeError::BadPayload(_))));
    }

    #[test]
    fn unknown_participants_are_reported_by_id() {
        assert_eq!(
            kind_of(SchemaKind::RobotGaze, r#"{"target":"p9"}"#),
            Err(DecodeError::UnknownParticipant("p9".into()))
        );
        assert_eq!(
            kind_of(SchemaKind::RobotGaze, r#"{"target":null}"#),
            Ok(EventKind::RobotGaze { target: None })
        );
    }

    #[test]
    fn head_poses_drop_only_the_unknown_heads() {
        let payload = r#"{"heads":[
            {"participant":"p1","position":{"x":1,"y":2,"z":1.2},"orientation":{"x":0,"y":0,"z":0.5,"w":0.8660254}},
            {"participant":"stranger","position":{"x":0,"y":0,"z":0},"orientation":{"x":0,"y":0,"z":0,"w":1}}]}"#;
        let decoded = decode(SchemaKind::HeadPoses, payload.as_bytes(), &session()).expect("ok");
        assert_eq!(decoded.unknown_heads, ["stranger"]);
        assert_eq!(
            decoded.kind,
            EventKind::HeadPoses(vec![HeadPose {
                participant: 1,
                position: [1.0, 2.0, 1.2],
                orientation: [0.0, 0.0, 0.5, 0.8660254]
            }])
        );
    }

    /// Finite values no voice or head can have are bad payloads, at the bounds of
    /// [`crate::model::plausible`]: 1e200 Hz alternating with 2e200 Hz gave `pitch_std` = inf.
    #[test]
    fn numbers_no_voice_or_head_can_have_are_bad_payloads() {
        let audio = |energy: &str, pitch: &str| {
            kind_of(
                SchemaKind::AudioFeatures,
                &format!(
                    r#"{{"participant":"p0","energy":{energy},"pitch":{pitch},"speaking":true}}"#
                ),
            )
        };
        let head = |x: &str| {
            kind_of(
                SchemaKind::HeadPoses,
                &format!(
                    r#"{{"heads":[{{"participant":"p0","position":{{"x":{x},"y":0,"z":1}},
                        "orientation":{{"x":0,"y":0,"z":0,"w":1}}}}]}}"#
                ),
            )
        };
        for (event, problem) in [
            (
                audio("-60", "20000.5"),
                "pitch 20000.5 Hz is above 20000 Hz",
            ),
            (audio("-60", "1e200"), "pitch 1e200 Hz"),
            (audio("1000.5", "null"), "energy 1000.5 dBFS"),
            (audio("-1e200", "null"), "energy -1e200 dBFS"),
            (
                head("-1000000000.5"),
                "position coordinate -1000000000.5 m is beyond ±1000000000 m",
            ),
        ] {
            assert!(
                matches!(&event, Err(DecodeError::BadPayload(m)) if m.contains(problem)),
                "{problem}: {event:?}"
            );
        }
        for event in [audio("-1000", "20000"), audio("1000", "null"), head("1e9")] {
            assert!(event.is_ok(), "{event:?}");
        }
    }

    #[test]
    fn head_pose_bounds_and_duplicates_are_bad_payloads() {
        let twice = r#"{"heads":[
            {"participant":"p1","position":{"x":1,"y":2,"z":1},"orientation":{"x":0,"y":0,"z":0,"w":1}},
            {"participant":"p1","position":{"x":1,"y":2,"z":1},"orientation":{"x":0,"y":0,"z":0,"w":1}}]}"#;
        let out_of_range = r#"{"heads":[
            {"participant":"p1","position":{"x":1,"y":2,"z":1},"orientation":{"x":0,"y":0,"z":0,"w":1.5}}]}"#;
        for payload in [twice, out_of_range] {
            assert!(matches!(
                kind_of(SchemaKind::HeadPoses, payload),
                Err(DecodeError::BadPayload(_))
            ));
        }
    }

    #[test]
    fn robot_actions_know_the_group_and_the_action_names() {
        assert_eq!(
            kind_of(
                SchemaKind::RobotAction,
                r#"{"who":"group","what":"topic","utterance":"Next question?"}"#
            ),
            Ok(EventKind::RobotAction(RobotAction {
                who: Addressee::Group,
                what: ActionKind::Topic,
                utterance: Some("Next question?".into())
            }))
        );
        assert_eq!(
            kind_of(
                SchemaKind::RobotAction,
                r#"{"who":"p0","what":"look","utterance":null}"#
            ),
            Ok(EventKind::RobotAction(RobotAction {
                who: Addressee::Participant(0),
                what: ActionKind::Look,
                utterance: None
            }))
        );
        assert!(matches!(
            kind_of(
                SchemaKind::RobotAction,
                r#"{"who":"p0","what":"dance","utterance":null}"#
            ),
            Err(DecodeError::BadPayload(_))
        ));
    }

    #[test]
    fn decision_points_and_topics() {
        assert_eq!(
            kind_of(
                SchemaKind::DecisionPoint,
                r#"{"reason":"participant_turn"}"#
            ),
            Ok(EventKind::DecisionPoint {
                reason: DecisionReason::ParticipantTurn
            })
        );
        assert!(matches!(
            kind_of(SchemaKind::DecisionPoint, r#"{"reason":"whim"}"#),
            Err(DecodeError::BadPayload(_))
        ));
    }

    fn topic_of(payload: &str) -> Decoded {
        decode(SchemaKind::Topic, payload.as_bytes(), &session()).expect("a topic")
    }

    #[test]
    fn a_topic_is_a_topic_whatever_its_unused_fields_hold() {
        let numbered_from_zero = topic_of(r#"{"index":0,"question":"q"}"#);
        assert_eq!(numbered_from_zero.claimed_topic_index, Some(0));
        assert!(numbered_from_zero.unused_field_problems.is_empty());
        let odd = topic_of(r#"{"index":"one","question":7,"colour":"red"}"#);
        assert_eq!(odd.claimed_topic_index, None);
        assert_eq!(
            odd.kind,
            EventKind::Topic {
                index: 0,
                question: String::new()
            }
        );
        assert_eq!(
            odd.unused_field_problems,
            [
                r#"index "one" is not an integer"#,
                "question 7 is not a string",
                r#""colour" is not a field of the schema"#
            ]
        );
        assert_eq!(topic_of("{}").unused_field_problems.len(), 2);
        assert!(matches!(
            kind_of(SchemaKind::Topic, r#"["index", 1]"#),
            Err(DecodeError::BadPayload(_))
        ));
        let action = decode(
            SchemaKind::RobotAction,
            br#"{"who":"group","what":"topic","utterance":3}"#,
            &session(),
        )
        .expect("an action");
        assert_eq!(
            action.unused_field_problems,
            ["utterance 3 is not a string or null"]
        );
    }

    #[test]
    fn schema_names_route_exactly() {
        assert_eq!(
            SchemaKind::from_name("tgm.AudioFeatures"),
            Some(SchemaKind::AudioFeatures)
        );
        assert_eq!(SchemaKind::from_name("tgm.audiofeatures"), None);
        assert_eq!(SchemaKind::from_name("Example"), None);
    }
}
