//! The topic map (`--map rig.toml`): how a rig's own topics and message types become the
//! contract's events (section 1), for recordings that do not use the `tgm.*` schemas, such as
//! ROS 2 and ROS 1 bags.
//!
//! The map names, per signal, the topic (`{participant}` in it captures the participant id),
//! the field of the message (`.data`, `.header.stamp`, `.pose`), an optional condition (`when`),
//! the value names the rig uses for the contract's (`values`) and unit conversions; and the
//! session facts the recording does not carry (id, roster in seat order, task), the rest of them
//! taken from the recording ([`TopicMap::session_for`]). It is checked
//! against each recording's topics and schemas before anything is converted ([`TopicMap::check`]):
//! a topic that no channel matches, or a field its schema does not have, is an error naming the
//! map's line. The README's "Topic maps" section documents the format with a full example.

use super::decode::angles::{AngleUnit, AxisOrder};
use super::decode::mapped::{bind_path, child_frames, frame_links, Bound, Leaf};
use super::decode::ros_definitions::{Definitions, Dialect};
use super::decode::ros_wire;
use super::decode::ros_wire::Wire;
use super::metadata;
use super::rosbag2;
use super::schema::SESSION_METADATA;
use super::summary;
use super::wire::{self, op};
use super::{DiagnosticKind, Recording};
use crate::audio::pcm::SampleFormat;
use crate::audio::{ExtractionConfig, MAX_SAMPLE_RATE, MIN_SAMPLE_RATE};
use crate::model::{ActionKind, DecisionReason, SessionInfo};
use serde::Deserialize;
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};
use toml::Spanned;

/// The maps built in, by name (`--map ros4hri`): the text of each file under `maps/`.
pub const PRESETS: &[(&str, &str)] = &[("ros4hri", include_str!("../../maps/ros4hri.toml"))];

/// The pairs of encodings a topic map reads, decoded from the schema text in the file.
pub const MAPPED_ENCODINGS: &[(&str, &str, Dialect, Wire)] = &[
    ("ros2msg", "cdr", Dialect::Ros2, Wire::Cdr),
    ("ros1msg", "ros1", Dialect::Ros1, Wire::Ros1),
    ("jsonschema", "json", Dialect::JsonSchema, Wire::Json),
];

/// The dialect and wire format of a channel's encodings, if a map can read them.
pub fn mapped_encoding(schema_encoding: &str, message_encoding: &str) -> Option<(Dialect, Wire)> {
    MAPPED_ENCODINGS
        .iter()
        .find(|(schema, message, ..)| *schema == schema_encoding && *message == message_encoding)
        .map(|&(_, _, dialect, wire)| (dialect, wire))
}

/// A map that cannot be used, naming the file and line.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct MapError(pub String);

/// What a signal becomes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Signal {
    // In this order on a channel that carries several, so that a link is known before the
    // signals it resolves and a speaking decision on the features topic before that message's
    // audio frame is made.
    Link,
    /// A raw audio stream's sample rate, channels and format, before the samples it describes
    /// (the typed `AudioData` variants carry both in one message).
    AudioInfo,
    Audio,
    Speaking,
    Energy,
    HeadPose,
    RobotGaze,
    DecisionPoint,
    RobotAction,
    TopicStart,
}

impl Signal {
    pub fn table(self) -> &'static str {
        match self {
            Signal::Link => "links",
            Signal::AudioInfo | Signal::Audio => "audio",
            Signal::Speaking => "speaking",
            Signal::Energy => "energy",
            Signal::HeadPose => "head_pose",
            Signal::RobotGaze => "robot_gaze",
            Signal::DecisionPoint => "decision_point",
            Signal::RobotAction => "robot_action",
            Signal::TopicStart => "topic_start",
        }
    }
}

/// How a linear energy is turned into the contract's dBFS.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EnergyUnit {
    Dbfs,
    /// Linear RMS of full-scale 1: 20·log10(rms), floored at [`ENERGY_FLOOR_DBFS`].
    LinearRms,
}

/// The dBFS of a linear RMS of 0 (digital silence), which has no logarithm: below the noise floor
/// of any 24-bit converter (−144 dBFS is its theoretical limit, real ones reach about −120).
pub const ENERGY_FLOOR_DBFS: f64 = -120.0;

/// A field path written in the map, with the line it is on.
#[derive(Debug, Clone)]
pub struct MapPath {
    pub path: String,
    pub line: usize,
}

/// One condition of `when`: `{ field = ".kind", equals = "decision" }`, or
/// `{ field = ".status", in = ["RUNNING", "SUCCESS"] }`.
#[derive(Debug, Clone)]
pub struct When {
    pub field: MapPath,
    pub test: WhenTest,
}

#[derive(Debug, Clone, PartialEq)]
pub enum WhenTest {
    Equals(toml::Value),
    In(Vec<toml::Value>),
}

impl WhenTest {
    fn values(&self) -> &[toml::Value] {
        match self {
            WhenTest::Equals(value) => std::slice::from_ref(value),
            WhenTest::In(values) => values,
        }
    }

    /// What the field must hold for the test to ever pass: a string, a bool or a number, as the
    /// map's values are (an integer and a float compare as numbers); anything single when they
    /// are of several kinds.
    fn leaf(&self) -> Leaf {
        let kind = |value: &toml::Value| match value {
            toml::Value::String(_) => Leaf::Text,
            toml::Value::Boolean(_) => Leaf::Bool,
            _ => Leaf::Number,
        };
        let mut kinds = self.values().iter().map(kind);
        let first = kinds.next().unwrap_or(Leaf::Any);
        if kinds.all(|other| other == first) {
            first
        } else {
            Leaf::Any
        }
    }
}

/// One signal's rule, as the map gives it.
#[derive(Debug, Clone)]
pub struct Rule {
    pub signal: Signal,
    pub topic: TopicPattern,
    /// The line of the signal's `topic`.
    pub line: usize,
    /// The message's field holding the participant id, when the topic does not capture it.
    pub participant: Option<MapPath>,
    /// Every condition must hold (`when` is one table or an array of them).
    pub when: Vec<When>,
    /// `None`: the MCAP log time; else a field holding a `Time` (`.header.stamp`; for head
    /// frames, each transform's own).
    pub time: Option<MapPath>,
    /// A second topic of the same rule: `/tf_static` beside `/tf`, read when the recording has it.
    pub static_topic: Option<TopicPattern>,
    /// `optional = true`: a recording without the topic is converted without the signal (one
    /// map serves the rig's bags with and without it); else that recording is refused.
    pub optional: bool,
    pub fields: RuleFields,
}

#[derive(Debug, Clone)]
pub enum RuleFields {
    /// A rig id (a voice's, a face's) that from this message on stands for the topic's person.
    Link(MapPath),
    Speaking(MapPath),
    Energy {
        energy: MapPath,
        unit: EnergyUnit,
        /// The pitch field of the same message and the Hz per unit of it.
        pitch: Option<(MapPath, f64)>,
    },
    HeadPose(MapPath),
    /// A head's position (a point: x, y, z) and its orientation as angles, each a number.
    HeadAngles {
        position: MapPath,
        yaw: MapPath,
        pitch: MapPath,
        roll: Option<MapPath>,
        unit: AngleUnit,
        order: AxisOrder,
    },
    /// Heads as frames of a tf tree (`tf2_msgs/TFMessage`): the field with the transforms, the
    /// head frame's name with `{participant}` in it, and the frame every head is placed in.
    HeadFrames {
        transforms: MapPath,
        frame: TopicPattern,
        relative_to: String,
    },
    RobotGaze(MapPath),
    DecisionPoint {
        field: MapPath,
        values: BTreeMap<String, DecisionReason>,
    },
    RobotAction {
        who: MapPath,
        what: MapPath,
        utterance: Option<MapPath>,
        values: BTreeMap<String, ActionKind>,
    },
    TopicStart(MapPath),
    /// Raw microphone samples: a byte sequence in the stream's format, or a typed sequence of
    /// integers or floats.
    Audio(MapPath),
    /// The sample rate, channel count and (for byte samples) sample format of a raw stream.
    AudioInfo {
        rate: MapPath,
        channels: MapPath,
        format: Option<MapPath>,
    },
}

/// Raw microphone audio as the map gives it (`[audio]`): `tgm` computes each participant's
/// energy, pitch and voice activity from it ([`crate::audio`]).
#[derive(Debug, Clone)]
pub struct AudioMap {
    pub input: AudioInput,
    /// What the map says of the stream; an info topic's messages may say it instead.
    pub sample_rate: Option<u32>,
    pub channels: Option<u16>,
    pub sample_format: Option<SampleFormat>,
    /// The channel (0-based) that is the participant's microphone.
    pub channel: u16,
    pub extraction: ExtractionConfig,
    /// The line of `[audio]`'s `topic` or `file`.
    pub line: usize,
}

#[derive(Debug, Clone, PartialEq)]
pub enum AudioInput {
    /// `AudioData` messages on the rule's per-participant topic.
    Topic,
    /// One WAV file per participant: the path, with `{participant}` (a roster id) and
    /// `{session}` in it, relative to the recording's folder; its first sample is `offset_ns`
    /// after the session's first event.
    Files { pattern: String, offset_ns: i64 },
}

impl AudioMap {
    /// Participant `id`'s WAV file for `session` of the recording at `recording`.
    pub fn file_for(&self, recording: &Path, session: &str, id: &str) -> Option<PathBuf> {
        let AudioInput::Files { pattern, .. } = &self.input else {
            return None;
        };
        let name = pattern
            .replace("{participant}", id)
            .replace("{session}", session);
        let folder = recording.parent().unwrap_or(Path::new(""));
        Some(folder.join(name))
    }
}

/// A topic name, possibly with one `{participant}` in it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicPattern {
    pub text: String,
    /// The text before and after `{participant}`, when there is one.
    capture: Option<(String, String)>,
}

/// What a pattern says of a topic name.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum TopicMatch<'a> {
    No,
    Exact,
    /// The captured participant id.
    Participant(&'a str),
}

impl TopicPattern {
    fn new(text: &str) -> Result<TopicPattern, String> {
        const CAPTURE: &str = "{participant}";
        let capture = match text.split_once(CAPTURE) {
            None => None,
            Some((before, after)) if !after.contains(CAPTURE) => {
                Some((before.to_string(), after.to_string()))
            }
            Some(_) => return Err(format!("{text:?} has {CAPTURE} more than once")),
        };
        if text.replace(CAPTURE, "").contains(['{', '}']) {
            return Err(format!("{text:?}: the only capture is {CAPTURE}"));
        }
        Ok(TopicPattern {
            text: text.to_string(),
            capture,
        })
    }

    pub fn captures(&self) -> bool {
        self.capture.is_some()
    }

    pub fn matches<'a>(&self, topic: &'a str) -> TopicMatch<'a> {
        match &self.capture {
            None if topic == self.text => TopicMatch::Exact,
            None => TopicMatch::No,
            Some((before, after)) => match topic
                .strip_prefix(before.as_str())
                .and_then(|rest| rest.strip_suffix(after.as_str()))
            {
                Some(id) if !id.is_empty() && !id.contains('/') => TopicMatch::Participant(id),
                _ => TopicMatch::No,
            },
        }
    }
}

/// A parsed, checked topic map.
#[derive(Debug, Clone)]
pub struct TopicMap {
    /// The map file, as errors name it.
    pub name: String,
    /// The session facts; an empty `session_id` means the recording's file name (without
    /// `.mcap`) is the id, so one map serves every session of a rig.
    pub session: SessionInfo,
    /// Rig ids (as topics and fields give them) → roster ids.
    pub aliases: BTreeMap<String, String>,
    pub rules: Vec<Rule>,
    /// Raw audio, when the map has an `[audio]` table.
    pub audio: Option<AudioMap>,
    /// The map's text and its BLAKE3, for the manifest.
    pub text: String,
    pub blake3: String,
}

/// What every signal table may say besides its fields (each table repeats them: serde's
/// `flatten` would lose both `deny_unknown_fields` and the spans that name lines).
struct Common {
    topic: Spanned<String>,
    participant: Option<Spanned<String>>,
    when: Option<Spanned<toml::Value>>,
    time: Option<Spanned<String>>,
    optional: bool,
}

macro_rules! common {
    ($table:expr) => {
        Common {
            topic: $table.topic,
            participant: $table.participant,
            when: $table.when,
            time: $table.time,
            optional: $table.optional,
        }
    };
}

impl TopicMap {
    /// What to tell a user of a map that names no decision points: a session gives a graph at
    /// each decision point, so through such a map only a recording's own `tgm.DecisionPoint`
    /// messages give any (the ROS4HRI preset leaves decisions to the rig). `None` otherwise.
    pub fn without_decision_points(&self) -> Option<String> {
        let names = self
            .rules
            .iter()
            .any(|rule| rule.signal == Signal::DecisionPoint);
        (!names).then(|| {
            format!(
                "{} has no [decision_point] table: a graph is made at each decision point, so \
                 only tgm.DecisionPoint messages in the recordings give any; a rig's own decision \
                 messages need a table (README.md, \"Topic maps\")",
                self.name
            )
        })
    }

    /// Reads the map file at `path`, or, when there is no such file, the built-in map of that
    /// name ([`PRESETS`]).
    pub fn read(path: &Path) -> Result<TopicMap, MapError> {
        if !path.exists() {
            if let Some((name, text)) = PRESETS.iter().find(|(name, _)| path == Path::new(name)) {
                return TopicMap::parse(&format!("the built-in map {name}"), text);
            }
        }
        let text = std::fs::read_to_string(path).map_err(|error| {
            let presets: Vec<&str> = PRESETS.iter().map(|(name, _)| *name).collect();
            MapError(format!(
                "reading the map {}: {error} (built-in maps: {})",
                path.display(),
                presets.join(", ")
            ))
        })?;
        TopicMap::parse(&path.display().to_string(), &text)
    }

    pub fn parse(name: &str, text: &str) -> Result<TopicMap, MapError> {
        let file: MapFile =
            toml::from_str(text).map_err(|error| MapError(format!("{name}: {error}")))?;
        let line_of = |span: std::ops::Range<usize>| line_at(text, span.start);
        let at = |line: usize, problem: String| MapError(format!("{name} line {line}: {problem}"));
        let mut session_table = file.session;
        let aliases = std::mem::take(&mut session_table.aliases);
        let session = SessionInfo {
            session_id: match session_table.id.take() {
                None => String::new(),
                // Empty is how the map says "the recording's own"; written out it is a slip.
                Some(id) if id.get_ref().is_empty() => {
                    return Err(at(
                        line_of(id.span()),
                        "[session] id is empty: leave it out for the recording's own id (its \
                         tgm.session record, else its file name)"
                            .into(),
                    ))
                }
                Some(id) => id.into_inner(),
            },
            participants: session_table.participants.unwrap_or_default(),
            task: session_table.task,
            site: session_table.site,
        };
        // Without `participants` the roster comes from each recording ([`TopicMap::session_for`]),
        // and the aliases are checked against it there.
        if !session.participants.is_empty() {
            let checked = SessionInfo {
                session_id: "the file name".into(),
                ..session.clone()
            };
            metadata::check(&checked)
                .map_err(|problem| MapError(format!("{name} [session]: {problem}")))?;
            check_aliases(&aliases, &session)
                .map_err(|problem| MapError(format!("{name} [session.aliases]: {problem}")))?;
        }
        let path = |spanned: Spanned<String>| MapPath {
            line: line_of(spanned.span()),
            path: spanned.into_inner(),
        };
        let audio_frames_from = [
            ("speaking", file.speaking.is_some()),
            ("energy", file.energy.is_some()),
        ];
        let mut rules = Vec::new();
        let mut push_with = |signal: Signal,
                             common: Common,
                             fields: RuleFields,
                             static_topic: Option<String>|
         -> Result<(), MapError> {
            let line = line_of(common.topic.span());
            let topic = TopicPattern::new(common.topic.get_ref()).map_err(|p| at(line, p))?;
            let per_person = matches!(
                signal,
                Signal::Link | Signal::Audio | Signal::Speaking | Signal::Energy | Signal::HeadPose
            );
            let participant = common.participant.map(path);
            let table = signal.table();
            let frames = matches!(fields, RuleFields::HeadFrames { .. });
            if frames && (topic.captures() || participant.is_some()) {
                return Err(at(
                    line,
                    "[head_pose] with `frame`: the frame name captures the participant, so \
                         neither the topic nor a `participant` field does"
                        .into(),
                ));
            }
            match (per_person, topic.captures(), &participant) {
                // An info topic is per participant or for every microphone.
                _ if frames || signal == Signal::AudioInfo => {}
                (true, false, None) => {
                    let advice = "put {participant} in the topic or name the field with \
                                      `participant`";
                    return Err(at(line, format!("[{table}] is per participant: {advice}")));
                }
                (true, true, Some(field)) => {
                    return Err(at(
                        field.line,
                        "the topic captures the participant already".into(),
                    ))
                }
                (false, true, _) | (false, _, Some(_)) => {
                    return Err(at(line, format!("[{table}] is not per participant")))
                }
                _ => {}
            }
            let when = match common.when {
                None => Vec::new(),
                Some(when) => conditions(when, &line_of).map_err(|(line, p)| at(line, p))?,
            };
            let static_topic = match static_topic {
                Some(text) => {
                    let pattern = TopicPattern::new(&text).map_err(|p| at(line, p))?;
                    if pattern.captures() {
                        return Err(at(line, "a static topic captures no participant".into()));
                    }
                    Some(pattern)
                }
                None => None,
            };
            rules.push(Rule {
                signal,
                topic,
                line,
                participant,
                when,
                time: common.time.map(path).filter(|time| time.path != "log_time"),
                static_topic,
                optional: common.optional,
                fields,
            });
            Ok(())
        };
        for table in file.links {
            push_with(
                Signal::Link,
                common!(table),
                RuleFields::Link(path(table.field)),
                None,
            )?;
        }
        // A speaking flag joins the next audio frame, a message of the energy topic, so alone it
        // would make nothing at all (with [audio], the frames' conflict below says more).
        if let (None, None, Some(speaking)) = (&file.energy, &file.audio, &file.speaking) {
            return Err(at(line_of(speaking.topic.span()), needs_energy("speaking")));
        }
        if let Some(table) = file.speaking {
            push_with(
                Signal::Speaking,
                common!(table),
                RuleFields::Speaking(path(table.field)),
                None,
            )?;
        }
        if let Some(table) = file.energy {
            let pitch = match file.pitch {
                None => None,
                Some(pitch) => {
                    let line = line_of(pitch.topic.span());
                    if pitch.topic.get_ref() != table.topic.get_ref() {
                        return Err(at(
                            line,
                            "[pitch] must be on the topic of [energy] (an audio frame is one \
                             message with both)"
                                .into(),
                        ));
                    }
                    let scale = pitch.scale.unwrap_or(1.0);
                    if !(scale.is_finite() && scale > 0.0) {
                        return Err(at(line, format!("pitch scale {scale} is not positive")));
                    }
                    Some((path(pitch.field), scale))
                }
            };
            let unit = table.unit.unwrap_or(EnergyUnit::Dbfs);
            let energy = path(table.field);
            push_with(
                Signal::Energy,
                common!(table),
                RuleFields::Energy {
                    energy,
                    unit,
                    pitch,
                },
                None,
            )?;
        } else if let Some(pitch) = file.pitch {
            return Err(at(line_of(pitch.topic.span()), needs_energy("pitch")));
        }
        if let Some(table) = file.head_pose {
            let line = line_of(table.topic.span());
            let angles = table.position.is_some() || table.angles.is_some();
            let fields = match (table.frame.clone(), table.field.clone()) {
                _ if angles => head_angles(&table, &path, &at, &line_of, line)?,
                (None, Some(field)) => {
                    if let Some(extra) = table.relative_to.or(table.static_topic.clone()) {
                        return Err(at(
                            line_of(extra.span()),
                            "`relative_to` and `static_topic` go with `frame` (heads in a tf \
                             tree)"
                                .into(),
                        ));
                    }
                    RuleFields::HeadPose(path(field))
                }
                (None, None) => {
                    return Err(at(
                        line,
                        "[head_pose] needs `field` (a pose, such as PoseStamped's .pose), \
                         `frame` (a head frame of a tf tree, such as \"face_{participant}\") or \
                         `position` and `angles` (yaw, pitch and roll fields)"
                            .into(),
                    ))
                }
                (Some(frame), field) => {
                    let frame_line = line_of(frame.span());
                    let pattern =
                        TopicPattern::new(frame.get_ref()).map_err(|p| at(frame_line, p))?;
                    if !pattern.captures() {
                        return Err(at(
                            frame_line,
                            format!(
                                "frame {:?} has no {{participant}}: it names whose head it is",
                                frame.get_ref()
                            ),
                        ));
                    }
                    let Some(relative_to) = table.relative_to else {
                        return Err(at(
                            frame_line,
                            "`frame` needs `relative_to`, the frame every head is placed in \
                             (the camera's or the world's)"
                                .into(),
                        ));
                    };
                    if let Some(time) = &table.time {
                        if !matches!(time.get_ref().as_str(), "log_time" | ".header.stamp") {
                            return Err(at(
                                line_of(time.span()),
                                "with `frame`, `time` is \"log_time\" or \".header.stamp\", \
                                 each transform's own stamp"
                                    .into(),
                            ));
                        }
                    }
                    let transforms = match field {
                        Some(field) => path(field),
                        None => MapPath {
                            path: ".transforms".into(),
                            line,
                        },
                    };
                    RuleFields::HeadFrames {
                        transforms,
                        frame: pattern,
                        relative_to: relative_to.into_inner(),
                    }
                }
            };
            let static_topic = table.static_topic.map(Spanned::into_inner);
            let common = Common {
                topic: table.topic,
                participant: table.participant,
                when: table.when,
                time: table.time,
                optional: table.optional,
            };
            push_with(Signal::HeadPose, common, fields, static_topic)?;
        }
        if let Some(table) = file.robot_gaze {
            push_with(
                Signal::RobotGaze,
                common!(table),
                RuleFields::RobotGaze(path(table.field)),
                None,
            )?;
        }
        if let Some(table) = file.decision_point {
            let mut values = BTreeMap::new();
            for (rig, ours) in table.values {
                let reason = match ours.get_ref().as_str() {
                    "robot_turn" => DecisionReason::RobotTurn,
                    "participant_turn" => DecisionReason::ParticipantTurn,
                    other => {
                        return Err(at(
                            line_of(ours.span()),
                            format!("{other:?} is not a reason (robot_turn, participant_turn)"),
                        ))
                    }
                };
                values.insert(rig, reason);
            }
            let field = path(table.field);
            push_with(
                Signal::DecisionPoint,
                common!(table),
                RuleFields::DecisionPoint { field, values },
                None,
            )?;
        }
        if let Some(table) = file.robot_action {
            let mut values = BTreeMap::new();
            for (rig, ours) in table.values {
                let Some(action) = ActionKind::from_name(ours.get_ref()) else {
                    return Err(at(
                        line_of(ours.span()),
                        format!(
                            "{:?} is not an action (look, opinion, ideas, concerns, topic)",
                            ours.get_ref()
                        ),
                    ));
                };
                values.insert(rig, action);
            }
            let fields = RuleFields::RobotAction {
                who: path(table.who),
                what: path(table.what),
                utterance: table.utterance.map(path),
                values,
            };
            push_with(Signal::RobotAction, common!(table), fields, None)?;
        }
        if let Some(table) = file.topic_start {
            push_with(
                Signal::TopicStart,
                common!(table),
                RuleFields::TopicStart(path(table.field)),
                None,
            )?;
        }
        let audio = match file.audio {
            None => None,
            Some(table) => {
                if let Some(other) = audio_frames_from.iter().find(|(_, given)| *given) {
                    return Err(MapError(format!(
                        "{name}: [audio] and [{}] both give the audio frames: map one of them",
                        other.0
                    )));
                }
                let audio = audio_map(table, &line_of, &at)?;
                rules.extend(audio.1);
                Some(audio.0)
            }
        };
        if rules.is_empty() && audio.is_none() {
            return Err(MapError(format!("{name}: the map maps no signal")));
        }
        Ok(TopicMap {
            name: name.to_string(),
            session,
            aliases,
            rules,
            audio,
            text: text.to_string(),
            blake3: blake3::hash(text.as_bytes()).to_hex().to_string(),
        })
    }

    /// The session facts of `recording`. What the map's `[session]` leaves out comes from the
    /// recording: its own `tgm.session` record when it has a usable one (id, roster, and the task
    /// and site the map does not give); then a rosbag2 bag's `custom_data` under the record's
    /// keys (`session_id`, `participants`, `task`, `site`); else the roster is the ids the map's topics capture from
    /// the recording's channels (with links: the persons the links' topics capture), or, failing
    /// those, the ids its head frames capture on its tf topics (a pass over the file), after the
    /// aliases and sorted, since neither says anything of seats; and the id is the file name
    /// without `.mcap` (a rosbag2 bag's: the bag folder's name). `Err` says why there is no
    /// roster.
    pub fn session_for(&self, recording: &Path) -> Result<SessionInfo, String> {
        let mut session = self.session.clone();
        if session.participants.is_empty() || session.session_id.is_empty() {
            let opened = Recording::open(recording).map_err(|error| error.to_string())?;
            if let Some(bad) = opened
                .diagnostics()
                .summaries()
                .find(|summary| summary.kind == DiagnosticKind::BadRoster)
            {
                return Err(format!(
                    "the map leaves session facts to the recording, and its are unusable: {}",
                    bad.first.detail
                ));
            }
            if let Some(recorded) = opened.session() {
                if session.participants.is_empty() {
                    session.participants = recorded.participants.clone();
                }
                if session.session_id.is_empty() {
                    session.session_id = recorded.session_id.clone();
                }
                session.task = session.task.or_else(|| recorded.task.clone());
                session.site = session.site.or_else(|| recorded.site.clone());
            }
        }
        // A rosbag2 bag's custom data, under the `tgm.session` record's keys.
        if session.participants.is_empty()
            || session.session_id.is_empty()
            || session.task.is_none()
            || session.site.is_none()
        {
            if let Some(custom) = rosbag2::custom_data(recording)? {
                if let (true, Some(roster)) =
                    (session.participants.is_empty(), custom.get("participants"))
                {
                    session.participants = metadata::parse_roster(roster).map_err(|problem| {
                        format!("the bag's custom_data `participants`: {problem}")
                    })?;
                }
                if let (true, Some(id)) = (session.session_id.is_empty(), custom.get("session_id"))
                {
                    session.session_id = id.clone();
                }
                session.task = session.task.or_else(|| custom.get("task").cloned());
                session.site = session.site.or_else(|| custom.get("site").cloned());
            }
        }
        // A roster made of the captured ids holds every alias's target that occurs: an alias of a
        // rig id this recording lacks (a dyad of a rig with three microphones) is no error.
        let captured = session.participants.is_empty();
        if captured {
            let reading =
                |error: std::io::Error| format!("reading {}: {error}", recording.display());
            session.participants = self.captured_participants(recording).map_err(reading)?;
            if session.participants.is_empty() {
                session.participants = self.frame_participants(recording).map_err(reading)?;
            }
            if session.participants.is_empty() {
                return Err(format!(
                    "no participants: [session] names none, the recording has no {SESSION_METADATA} \
                     record, no topic of the map captures {{participant}} on its channels and no \
                     head frame does on its tf topics (a `participant` field is only known once \
                     messages are read: list the roster in [session] participants)"
                ));
            }
        }
        if session.session_id.is_empty() {
            session.session_id = rosbag2::bag_name(recording).unwrap_or_else(|| {
                let stem = recording.file_stem().unwrap_or(recording.as_os_str());
                stem.to_string_lossy().into_owned()
            });
        }
        metadata::check(&session).map_err(|problem| format!("the roster: {problem}"))?;
        if !captured {
            check_aliases(&self.aliases, &session)
                .map_err(|problem| format!("[session.aliases]: {problem}"))?;
        }
        Ok(session)
    }

    /// The roster ids (through the aliases) the map's capturing topics find among the
    /// recording's channels, sorted and each once.
    fn captured_participants(&self, recording: &Path) -> std::io::Result<Vec<String>> {
        let channels = channel_definitions(recording)?;
        let mut ids = std::collections::BTreeSet::new();
        // With links the persons are the links' topics' captures; the other topics capture the
        // rig ids (voices, faces) the links name.
        let linked = self.rules.iter().any(|rule| rule.signal == Signal::Link);
        for rule in (self.rules.iter()).filter(|rule| !linked || rule.signal == Signal::Link) {
            for channel in &channels {
                if let TopicMatch::Participant(id) = rule.topic_match(&channel.topic) {
                    ids.insert(self.roster_id(id).to_string());
                }
            }
        }
        Ok(ids.into_iter().collect())
    }

    /// The roster ids (through the aliases) the map's head frames capture among the child
    /// frames of the transforms on the recording's tf topics, sorted and each once: one pass
    /// over the file, decoding only those topics' messages (one that does not decode is left to
    /// the replay to report).
    fn frame_participants(&self, recording: &Path) -> std::io::Result<Vec<String>> {
        let mut ids = std::collections::BTreeSet::new();
        let heads = |channel: &ChannelDefinition| {
            (self.rules.iter())
                .filter(|rule| rule.topic_match(&channel.topic) != TopicMatch::No)
                .filter_map(|rule| match &rule.fields {
                    RuleFields::HeadFrames {
                        transforms, frame, ..
                    } => Some((transforms.path.as_str(), frame)),
                    _ => None,
                })
                .collect()
        };
        scan_transforms(recording, heads, |frame, bound, value| {
            for child in child_frames(bound, value) {
                if let TopicMatch::Participant(id) = frame.matches(child.trim_start_matches('/')) {
                    ids.insert(self.roster_id(id).to_string());
                }
            }
        })?;
        Ok(ids.into_iter().collect())
    }

    /// Two topics of one rule may not capture two rig ids that the aliases make one person (an
    /// alias from a roster id to another, `p0 = "p1"` beside a topic of p1's own): their
    /// messages would be mixed into one stream. With links, a rig id's person changes as the
    /// links say, which the replay follows.
    fn one_person_per_rig_id(
        &self,
        rule: &Rule,
        matching: &[&ChannelDefinition],
    ) -> Result<(), String> {
        if self.rules.iter().any(|rule| rule.signal == Signal::Link) {
            return Ok(());
        }
        let mut seen: BTreeMap<&str, (&str, &str)> = BTreeMap::new();
        for channel in matching {
            let TopicMatch::Participant(rig_id) = rule.topic.matches(&channel.topic) else {
                continue;
            };
            let person = self.roster_id(rig_id);
            match seen.insert(person, (rig_id, &channel.topic)) {
                Some((other, other_topic)) if other != rig_id => {
                    return Err(format!(
                        "[{}] topics {other_topic} and {} capture {other:?} and {rig_id:?}, \
                         which [session.aliases] makes one person, {person:?}: their messages \
                         would be mixed into one stream",
                        rule.signal.table(),
                        channel.topic
                    ))
                }
                _ => {}
            }
        }
        Ok(())
    }

    /// The roster id of a rig's participant id (through the aliases).
    pub fn roster_id<'a>(&'a self, rig_id: &'a str) -> &'a str {
        self.aliases.get(rig_id).map_or(rig_id, String::as_str)
    }

    /// Checks the map against a recording's channels and schemas, before anything is converted:
    /// every rule's topic must match a channel whose encodings a map reads, and every field must
    /// be in that channel's schema, of a type the signal can use.
    pub fn check(&self, recording: &Path) -> Result<(), MapError> {
        let channels = channel_definitions(recording)
            .map_err(|error| MapError(format!("reading {}: {error}", recording.display())))?;
        let file = recording.display();
        let at = |line: usize, problem: String| {
            MapError(format!("{} line {line}: {problem} ({file})", self.name))
        };
        // The topics first: a map made for another rig is told by a topic it names that is
        // not there, which says more than the roster it then cannot find.
        let mut present = Vec::with_capacity(self.rules.len());
        for rule in &self.rules {
            let matching: Vec<&ChannelDefinition> = channels
                .iter()
                .filter(|channel| rule.topic.matches(&channel.topic) != TopicMatch::No)
                .collect();
            if matching.is_empty() && !rule.optional {
                let topics: Vec<&str> = channels.iter().map(|c| c.topic.as_str()).collect();
                return Err(at(
                    rule.line,
                    format!(
                        "[{}] topic {:?} matches no channel of the recording (it has {})",
                        rule.signal.table(),
                        rule.topic.text,
                        if topics.is_empty() {
                            "none".into()
                        } else {
                            topics.join(", ")
                        }
                    ),
                ));
            }
            present.push((rule, matching));
        }
        self.session_for(recording)
            .map_err(|problem| MapError(format!("{} [session]: {problem} ({file})", self.name)))?;
        for (rule, matching) in &present {
            self.one_person_per_rig_id(rule, matching)
                .map_err(|problem| at(rule.line, problem))?;
        }
        for (rule, matching) in present {
            if matching.is_empty() {
                tracing::info!(
                    "{} line {}: [{}] topic {:?} is not in {file}; it is optional, so that \
                     recording is converted without it",
                    self.name,
                    rule.line,
                    rule.signal.table(),
                    rule.topic.text
                );
                continue;
            }
            let statics = channels.iter().filter(|channel| {
                rule.topic.matches(&channel.topic) == TopicMatch::No
                    && rule.topic_match(&channel.topic) != TopicMatch::No
            });
            for channel in matching.into_iter().chain(statics) {
                let Some((dialect, _)) =
                    mapped_encoding(&channel.schema_encoding, &channel.message_encoding)
                else {
                    return Err(at(
                        rule.line,
                        format!(
                            "topic {} has schema encoding {:?} and message encoding {:?}; a map \
                             reads {}",
                            channel.topic,
                            channel.schema_encoding,
                            channel.message_encoding,
                            mapped_encodings()
                        ),
                    ));
                };
                let definitions =
                    Definitions::parse(&channel.schema_name, &channel.schema_data, dialect)
                        .map_err(|problem| {
                            at(
                                rule.line,
                                format!(
                                    "the schema {} of topic {}: {problem}",
                                    channel.schema_name, channel.topic
                                ),
                            )
                        })?;
                for (path, leaf) in rule.paths() {
                    bind_path(&definitions, &path.path, leaf).map_err(|problem| {
                        at(
                            path.line,
                            format!("field {} on topic {}: {problem}", path.path, channel.topic),
                        )
                    })?;
                }
            }
        }
        Ok(())
    }
}

impl Rule {
    /// What the rule's topics say of `topic`: its own (which may capture a participant), or its
    /// static topic (which never does).
    pub fn topic_match<'a>(&self, topic: &'a str) -> TopicMatch<'a> {
        match self.topic.matches(topic) {
            TopicMatch::No => match &self.static_topic {
                Some(static_topic) => static_topic.matches(topic),
                None => TopicMatch::No,
            },
            matched => matched,
        }
    }

    /// The time field read from the message's root; head frames read each transform's own.
    pub fn time_at_root(&self) -> Option<&MapPath> {
        match self.fields {
            RuleFields::HeadFrames { .. } => None,
            _ => self.time.as_ref(),
        }
    }

    /// Every field the rule reads, with what it must hold.
    pub fn paths(&self) -> Vec<(&MapPath, Leaf)> {
        let mut paths = Vec::new();
        if let Some(participant) = &self.participant {
            paths.push((participant, Leaf::Text));
        }
        for when in &self.when {
            paths.push((&when.field, when.test.leaf()));
        }
        if let Some(time) = self.time_at_root() {
            paths.push((time, Leaf::Time));
        }
        match &self.fields {
            RuleFields::Link(field) => paths.push((field, Leaf::Text)),
            RuleFields::Speaking(field) => paths.push((field, Leaf::Bool)),
            RuleFields::Energy { energy, pitch, .. } => {
                paths.push((energy, Leaf::Number));
                if let Some((pitch, _)) = pitch {
                    paths.push((pitch, Leaf::Number));
                }
            }
            RuleFields::HeadPose(field) => paths.push((field, Leaf::Pose)),
            RuleFields::HeadAngles {
                position,
                yaw,
                pitch,
                roll,
                ..
            } => {
                paths.push((position, Leaf::Point));
                paths.extend([yaw, pitch].map(|angle| (angle, Leaf::Number)));
                if let Some(roll) = roll {
                    paths.push((roll, Leaf::Number));
                }
            }
            RuleFields::HeadFrames { transforms, .. } => paths.push((
                transforms,
                Leaf::Transforms {
                    stamped: self.time.is_some(),
                },
            )),
            RuleFields::Audio(field) => paths.push((field, Leaf::Samples)),
            RuleFields::AudioInfo {
                rate,
                channels,
                format,
            } => {
                paths.push((rate, Leaf::Number));
                paths.push((channels, Leaf::Number));
                if let Some(format) = format {
                    paths.push((format, Leaf::Text));
                }
            }
            RuleFields::RobotGaze(field)
            | RuleFields::TopicStart(field)
            | RuleFields::DecisionPoint { field, .. } => paths.push((field, Leaf::Text)),
            RuleFields::RobotAction {
                who,
                what,
                utterance,
                ..
            } => {
                paths.push((who, Leaf::Text));
                paths.push((what, Leaf::Text));
                if let Some(utterance) = utterance {
                    paths.push((utterance, Leaf::Text));
                }
            }
        }
        paths
    }
}

/// The fields of a `[head_pose]` given as a position and angles (`position`, `angles`), which
/// neither `field` nor a tf `frame` go with.
fn head_angles(
    table: &HeadPoseTable,
    path: &impl Fn(Spanned<String>) -> MapPath,
    at: &impl Fn(usize, String) -> MapError,
    line_of: &impl Fn(std::ops::Range<usize>) -> usize,
    line: usize,
) -> Result<RuleFields, MapError> {
    let (Some(position), Some(angles)) = (&table.position, &table.angles) else {
        return Err(at(
            line,
            "[head_pose] with angles needs both `position` (a point: x, y, z) and `angles` \
             (`{ yaw = \".yaw\", pitch = \".pitch\" }`, optionally roll, unit and order)"
                .into(),
        ));
    };
    let extra = [
        &table.field,
        &table.frame,
        &table.relative_to,
        &table.static_topic,
    ];
    if let Some(extra) = extra.into_iter().flatten().next() {
        return Err(at(
            line_of(extra.span()),
            "`position` and `angles` give the head pose: not with `field`, `frame`, \
             `relative_to` or `static_topic`"
                .into(),
        ));
    }
    let order = match &angles.order {
        None => AxisOrder::YAW_PITCH_ROLL,
        Some(order) => AxisOrder::parse(order.get_ref())
            .map_err(|problem| at(line_of(order.span()), problem))?,
    };
    Ok(RuleFields::HeadAngles {
        position: path(position.clone()),
        yaw: path(angles.yaw.clone()),
        pitch: path(angles.pitch.clone()),
        roll: angles.roll.clone().map(path),
        unit: angles.unit.unwrap_or(AngleUnit::Radians),
        order,
    })
}

/// The conditions of a `when`: one table, or an array of tables that must all hold; `Err` has
/// the line of the `when`. (Read from a plain value: a serde enum of the two forms would lose
/// the spans that name lines.)
fn conditions(
    when: Spanned<toml::Value>,
    line_of: &impl Fn(std::ops::Range<usize>) -> usize,
) -> Result<Vec<When>, (usize, String)> {
    let line = line_of(when.span());
    let tables = match when.into_inner() {
        toml::Value::Table(table) => vec![table],
        toml::Value::Array(items) if !items.is_empty() => items
            .into_iter()
            .map(|item| match item {
                toml::Value::Table(table) => Ok(table),
                other => Err((
                    line,
                    format!(
                        "`when` lists conditions (tables), not a {}",
                        other.type_str()
                    ),
                )),
            })
            .collect::<Result<_, _>>()?,
        _ => {
            return Err((
                line,
                "`when` is { field = \".kind\", equals = \"...\" } (or `in = [...]`), or an \
                 array of such conditions, all of which must hold"
                    .into(),
            ))
        }
    };
    let mut conditions = Vec::new();
    for mut table in tables {
        let Some(toml::Value::String(field)) = table.remove("field") else {
            return Err((line, "a `when` condition needs `field`, a string".into()));
        };
        let test = match (table.remove("equals"), table.remove("in")) {
            (Some(value), None) => WhenTest::Equals(value),
            (None, Some(toml::Value::Array(values))) if !values.is_empty() => WhenTest::In(values),
            (None, Some(toml::Value::Array(_))) => {
                return Err((
                    line,
                    format!("the `when` condition on {field} has an empty `in`, which no value is in"),
                ))
            }
            _ => {
                return Err((
                    line,
                    format!("the `when` condition on {field} needs `equals` or `in` (an array), one of them"),
                ))
            }
        };
        if let Some(key) = table.keys().next() {
            return Err((
                line,
                format!("`when` has no key {key:?} (field, equals, in)"),
            ));
        }
        if let Some(value) = test.values().iter().find(|value| {
            !matches!(
                value,
                toml::Value::String(_)
                    | toml::Value::Integer(_)
                    | toml::Value::Float(_)
                    | toml::Value::Boolean(_)
            )
        }) {
            return Err((
                line,
                format!(
                    "the `when` condition on {field} compares with a {}; a field is compared \
                     with a string, integer, float or bool",
                    value.type_str()
                ),
            ));
        }
        conditions.push(When {
            field: MapPath { path: field, line },
            test,
        });
    }
    Ok(conditions)
}

/// Why `[table]` is refused without `[energy]`.
fn needs_energy(table: &str) -> String {
    format!(
        "[{table}] needs [energy]: an audio frame is a message of the energy topic, which takes \
         the latest speaking flag and its own pitch"
    )
}

/// Every alias must name someone on the roster.
fn check_aliases(aliases: &BTreeMap<String, String>, session: &SessionInfo) -> Result<(), String> {
    for (alias, id) in aliases {
        if session.node_index(id).is_none() {
            return Err(format!(
                "{alias:?} names {id:?}, who is not among the participants ({})",
                session.participants.join(", ")
            ));
        }
    }
    Ok(())
}

/// The pairs a map reads, for a message: `"ros2msg" with "cdr" or …`.
pub fn mapped_encodings() -> String {
    MAPPED_ENCODINGS
        .iter()
        .map(|(schema, message, ..)| format!("{schema:?} with {message:?}"))
        .collect::<Vec<_>>()
        .join(" or ")
}

/// The 1-based line of byte `offset` of `text`.
fn line_at(text: &str, offset: usize) -> usize {
    1 + text.as_bytes()[..offset.min(text.len())]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
}

/// One channel a recording defines, with its schema.
#[derive(Debug, Clone)]
pub struct ChannelDefinition {
    pub id: u16,
    pub topic: String,
    pub message_encoding: String,
    pub schema_name: String,
    pub schema_encoding: String,
    pub schema_data: Vec<u8>,
}

/// The channels a recording defines: from its summary section when it has one (one read of the
/// file's tail), else from a pass over its records (chunks decompressed). Damage ends the pass
/// quietly with what was found: the replay reports it.
pub fn channel_definitions(path: &Path) -> std::io::Result<Vec<ChannelDefinition>> {
    super::reader::require_regular_file(path)?;
    let mut file = File::open(path)?;
    let length = file.metadata()?.len();
    let facts = summary::read(&mut file, length, SESSION_METADATA)?;
    let mut records: Vec<(u8, Vec<u8>)> = Vec::new();
    if facts.has_summary && !facts.definitions.is_empty() {
        records.extend(
            facts
                .definitions
                .iter()
                .map(|(opcode, _, body)| (*opcode, body.clone())),
        );
    } else {
        let file = File::open(path)?;
        scan_definitions(file, &mut records);
    }
    let mut schemas: BTreeMap<u16, (String, String, Vec<u8>)> = BTreeMap::new();
    let mut channels = Vec::new();
    for (opcode, body) in &records {
        if *opcode == op::SCHEMA {
            if let Ok(schema) = wire::schema(body) {
                schemas.entry(schema.id).or_insert_with(|| {
                    (
                        schema.name.into(),
                        schema.encoding.into(),
                        schema.data.to_vec(),
                    )
                });
            }
        }
    }
    for (opcode, body) in &records {
        if *opcode == op::CHANNEL {
            if let Ok(channel) = wire::channel(body) {
                let (schema_name, schema_encoding, schema_data) =
                    schemas.get(&channel.schema_id).cloned().unwrap_or_default();
                channels.push(ChannelDefinition {
                    id: channel.id,
                    topic: channel.topic.into(),
                    message_encoding: channel.message_encoding.into(),
                    schema_name,
                    schema_encoding,
                    schema_data,
                });
            }
        }
    }
    Ok(channels)
}

/// A transform a recording's tf topics carry: the topic, the parent frame and the child frame.
pub type TfLink = (String, String, String);

/// Distinct links [`tf_links`] keeps at most: a tf tree has tens of frames, so more is a file
/// that makes up frame names, and its draft would be no use.
pub const MAX_TF_LINKS: usize = 10_000;

/// Every distinct (topic, parent, child) of the transforms on the recording's channels whose
/// schema holds a list of transforms at `.transforms` (`tf2_msgs/TFMessage`), sorted, for a
/// draft map: one pass over the file, decoding only those channels' messages (one that does not
/// decode is skipped: the replay reports it).
pub fn tf_links(recording: &Path) -> std::io::Result<Vec<TfLink>> {
    let mut links = std::collections::BTreeSet::new();
    let every = |channel: &ChannelDefinition| vec![(".transforms", channel.topic.clone())];
    scan_transforms(recording, every, |topic, bound, value| {
        for (parent, child) in frame_links(bound, value) {
            if links.len() < MAX_TF_LINKS {
                let trim = |frame: &str| frame.trim_start_matches('/').to_string();
                links.insert((topic.clone(), trim(parent), trim(child)));
            }
        }
    })?;
    Ok(links.into_iter().collect())
}

/// One pass over the file, handing `visit` each message of the channels whose transforms
/// `choose` names, decoded, with the transforms bound: `choose` gives a channel's candidates
/// (the path of its transforms and what `visit` is told with them), the last whose path binds
/// to the channel's schema counting. A channel whose encodings or schema a map does not read,
/// and a message that does not decode, are passed over: the replay reports them.
fn scan_transforms<'c, Tag>(
    recording: &Path,
    choose: impl Fn(&ChannelDefinition) -> Vec<(&'c str, Tag)>,
    mut visit: impl FnMut(&Tag, &Bound, &ros_wire::Value),
) -> std::io::Result<()> {
    let mut readers = HashMap::new();
    for channel in channel_definitions(recording)? {
        let candidates = choose(&channel);
        if candidates.is_empty() {
            continue;
        }
        let Some((dialect, wire)) =
            mapped_encoding(&channel.schema_encoding, &channel.message_encoding)
        else {
            continue;
        };
        let Ok(definitions) =
            Definitions::parse(&channel.schema_name, &channel.schema_data, dialect)
        else {
            continue;
        };
        let leaf = Leaf::Transforms { stamped: false };
        let bound = (candidates.into_iter().rev())
            .find_map(|(path, tag)| Some((bind_path(&definitions, path, leaf).ok()?, tag)));
        if let Some((bound, tag)) = bound {
            readers.insert(channel.id, (definitions, wire, bound, tag));
        }
    }
    if readers.is_empty() {
        return Ok(());
    }
    for_each_record(File::open(recording)?, |opcode, body| {
        let Some(message) = (opcode == op::MESSAGE)
            .then(|| wire::message(body).ok())
            .flatten()
        else {
            return;
        };
        let Some((definitions, wire, bound, tag)) = readers.get(&message.channel_id) else {
            return;
        };
        if let Ok(value) = ros_wire::decode(definitions, *wire, message.data) {
            visit(tag, bound, &value);
        }
    });
    Ok(())
}

/// Schema and channel records of a file without a summary, chunks included.
fn scan_definitions(file: File, records: &mut Vec<(u8, Vec<u8>)>) {
    for_each_record(file, |opcode, data| {
        if opcode == op::SCHEMA || opcode == op::CHANNEL {
            records.push((opcode, data.to_vec()));
        }
    });
}

/// Every record of a file, chunks decompressed, in file order. Damage ends the pass quietly: the
/// replay reports it.
fn for_each_record(mut file: File, mut visit: impl FnMut(u8, &[u8])) {
    let mut reader = mcap::sans_io::LinearReader::new();
    while let Some(event) = reader.next_event() {
        match event {
            Ok(mcap::sans_io::LinearReadEvent::ReadRequest(wanted)) => {
                let buffer = reader.insert(wanted);
                match file.read(buffer) {
                    Ok(read) => reader.notify_read(read),
                    Err(_) => return,
                }
            }
            Ok(mcap::sans_io::LinearReadEvent::Record { data, opcode }) => visit(opcode, data),
            Err(_) => return,
        }
    }
}

// The map's TOML, as written. Each signal has its own table type, so a key that means nothing
// for a signal is refused by name.

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MapFile {
    #[serde(default)]
    session: SessionTable,
    #[serde(default)]
    links: Vec<FieldTable>,
    speaking: Option<FieldTable>,
    energy: Option<EnergyTable>,
    pitch: Option<PitchTable>,
    head_pose: Option<HeadPoseTable>,
    robot_gaze: Option<FieldTable>,
    decision_point: Option<ValuesTable>,
    robot_action: Option<ActionTable>,
    topic_start: Option<FieldTable>,
    audio: Option<AudioTable>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct AudioTable {
    topic: Option<Spanned<String>>,
    time: Option<Spanned<String>>,
    field: Option<Spanned<String>>,
    info_topic: Option<Spanned<String>>,
    info_rate: Option<Spanned<String>>,
    info_channels: Option<Spanned<String>>,
    info_format: Option<Spanned<String>>,
    file: Option<Spanned<String>>,
    offset: Option<Spanned<f64>>,
    sample_rate: Option<Spanned<i64>>,
    channels: Option<Spanned<i64>>,
    format: Option<Spanned<String>>,
    channel: Option<Spanned<i64>>,
    f0_min: Option<f64>,
    f0_max: Option<f64>,
}

/// `[audio]`: what it says of the stream, and the rules of its topics (none for WAV files).
fn audio_map(
    table: AudioTable,
    line_of: &dyn Fn(std::ops::Range<usize>) -> usize,
    at: &dyn Fn(usize, String) -> MapError,
) -> Result<(AudioMap, Vec<Rule>), MapError> {
    let path = |spanned: Spanned<String>| MapPath {
        line: line_of(spanned.span()),
        path: spanned.into_inner(),
    };
    let mut extraction = ExtractionConfig::default();
    extraction.f0_min = table.f0_min.unwrap_or(extraction.f0_min);
    extraction.f0_max = table.f0_max.unwrap_or(extraction.f0_max);
    let (line, input, mut rules) = match (table.topic, table.file) {
        (Some(topic), None) => {
            let line = line_of(topic.span());
            if let Some(offset) = &table.offset {
                return Err(at(
                    line_of(offset.span()),
                    "`offset` goes with `file` (a topic's messages have their own times)".into(),
                ));
            }
            let pattern = TopicPattern::new(topic.get_ref()).map_err(|p| at(line, p))?;
            if !pattern.captures() {
                return Err(at(
                    line,
                    "[audio] is per participant: put {participant} in the topic".into(),
                ));
            }
            let field = match table.field {
                Some(field) => path(field),
                None => MapPath {
                    path: ".data".into(),
                    line,
                },
            };
            let audio = Rule {
                signal: Signal::Audio,
                topic: pattern,
                line,
                participant: None,
                when: Vec::new(),
                time: table.time.map(path).filter(|time| time.path != "log_time"),
                static_topic: None,
                optional: false,
                fields: RuleFields::Audio(field),
            };
            let mut rules = vec![audio];
            if let Some(info) = table.info_topic {
                let info_line = line_of(info.span());
                let pattern = TopicPattern::new(info.get_ref()).map_err(|p| at(info_line, p))?;
                let named = |field: Option<Spanned<String>>, default: &str| match field {
                    Some(field) => path(field),
                    None => MapPath {
                        path: default.into(),
                        line: info_line,
                    },
                };
                let format = match table.info_format {
                    Some(field) if field.get_ref().is_empty() => None,
                    field => Some(named(field, ".sample_format")),
                };
                rules.push(Rule {
                    signal: Signal::AudioInfo,
                    topic: pattern,
                    line: info_line,
                    participant: None,
                    when: Vec::new(),
                    time: None,
                    static_topic: None,
                    optional: false,
                    fields: RuleFields::AudioInfo {
                        rate: named(table.info_rate, ".sample_rate"),
                        channels: named(table.info_channels, ".channels"),
                        format,
                    },
                });
            } else if let Some(extra) = table.info_rate.or(table.info_channels).or(table.info_format)
            {
                return Err(at(
                    line_of(extra.span()),
                    "`info_rate`, `info_channels` and `info_format` go with `info_topic`".into(),
                ));
            }
            (line, AudioInput::Topic, rules)
        }
        (None, Some(file)) => {
            let line = line_of(file.span());
            if let Some(extra) = table.field.or(table.info_topic).or(table.time) {
                return Err(at(
                    line_of(extra.span()),
                    "`field`, `time` and `info_topic` go with `topic` (AudioData messages); a                      WAV file's header gives its format"
                        .into(),
                ));
            }
            if let Some(extra) = [&table.sample_rate, &table.channels]
                .into_iter()
                .flatten()
                .next()
            {
                return Err(at(
                    line_of(extra.span()),
                    "a WAV file's header gives its sample rate and channels".into(),
                ));
            }
            if !file.get_ref().contains("{participant}") {
                return Err(at(
                    line,
                    "[audio] file has no {participant}: each participant has a file".into(),
                ));
            }
            let offset = table.offset.map_or(0.0, Spanned::into_inner);
            if !(offset.is_finite() && offset.abs() <= 86_400.0) {
                return Err(at(line, format!("offset {offset} s is not within a day")));
            }
            let input = AudioInput::Files {
                pattern: file.into_inner(),
                offset_ns: (offset * 1e9).round() as i64,
            };
            (line, input, Vec::new())
        }
        (Some(topic), Some(_)) => {
            return Err(at(
                line_of(topic.span()),
                "[audio] takes `topic` (AudioData messages) or `file` (WAV files), not both"
                    .into(),
            ))
        }
        (None, None) => {
            return Err(at(
                1,
                "[audio] needs `topic` (AudioData messages) or `file` (one WAV file per                  participant)"
                    .into(),
            ))
        }
    };
    extraction
        .validate()
        .map_err(|problem| at(line, format!("[audio]: {problem}")))?;
    let with_info = rules.iter().any(|rule| rule.signal == Signal::AudioInfo);
    if input == AudioInput::Topic && !with_info && table.sample_rate.is_none() {
        return Err(at(
            line,
            "[audio] needs `sample_rate` (and `format` for a byte field), or `info_topic` \
             (audio_common_msgs/AudioInfo) to give them"
                .into(),
        ));
    }
    let sample_rate = match table.sample_rate {
        None => None,
        Some(rate) => {
            let value = *rate.get_ref();
            let valid = u32::try_from(value)
                .ok()
                .filter(|rate| (MIN_SAMPLE_RATE..=MAX_SAMPLE_RATE).contains(rate));
            let Some(rate_hz) = valid else {
                return Err(at(
                    line_of(rate.span()),
                    format!(
                        "sample_rate {value} is outside {MIN_SAMPLE_RATE}..={MAX_SAMPLE_RATE} Hz"
                    ),
                ));
            };
            extraction
                .validate_for(rate_hz)
                .map_err(|problem| at(line_of(rate.span()), problem))?;
            Some(rate_hz)
        }
    };
    let channels = match table.channels {
        None => None,
        Some(channels) => match u16::try_from(*channels.get_ref()) {
            Ok(count @ 1..=64) => Some(count),
            _ => {
                return Err(at(
                    line_of(channels.span()),
                    format!("channels {} is outside 1..=64", channels.get_ref()),
                ))
            }
        },
    };
    let channel = match table.channel {
        None => 0,
        Some(channel) => {
            let within = channels.map_or(64, i64::from);
            match u16::try_from(*channel.get_ref()) {
                Ok(index) if i64::from(index) < within => index,
                _ => {
                    return Err(at(
                        line_of(channel.span()),
                        format!(
                            "channel {} is not one of the stream's {within} (counted from 0)",
                            channel.get_ref()
                        ),
                    ))
                }
            }
        }
    };
    let sample_format = match table.format {
        None => None,
        Some(format) => match SampleFormat::from_name(format.get_ref()) {
            Some(known) => Some(known),
            None => {
                return Err(at(
                    line_of(format.span()),
                    format!(
                        "format {:?} is not one of U8, S16LE, S32LE, F32LE",
                        format.get_ref()
                    ),
                ))
            }
        },
    };
    if let AudioInput::Files { .. } = input {
        if sample_format.is_some() {
            return Err(at(
                line,
                "a WAV file's header gives its sample format".into(),
            ));
        }
    }
    rules.sort_by_key(|rule| rule.signal);
    Ok((
        AudioMap {
            input,
            sample_rate,
            channels,
            sample_format,
            channel,
            extraction,
            line,
        },
        rules,
    ))
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct SessionTable {
    /// Absent: the recording's `tgm.session` record, else its file name.
    id: Option<Spanned<String>>,
    /// In seat order. Absent: the recording's `tgm.session` record, else the ids the topics
    /// capture.
    participants: Option<Vec<String>>,
    task: Option<String>,
    site: Option<String>,
    #[serde(default)]
    aliases: BTreeMap<String, String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FieldTable {
    topic: Spanned<String>,
    participant: Option<Spanned<String>>,
    when: Option<Spanned<toml::Value>>,
    time: Option<Spanned<String>>,
    #[serde(default)]
    optional: bool,
    field: Spanned<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct HeadPoseTable {
    topic: Spanned<String>,
    participant: Option<Spanned<String>>,
    when: Option<Spanned<toml::Value>>,
    time: Option<Spanned<String>>,
    #[serde(default)]
    optional: bool,
    /// A pose; with `frame`, the transforms (default `.transforms`).
    field: Option<Spanned<String>>,
    /// The head frame of a tf tree, with `{participant}` in it.
    frame: Option<Spanned<String>>,
    relative_to: Option<Spanned<String>>,
    static_topic: Option<Spanned<String>>,
    /// With `angles`: the head's position, a point (x, y, z).
    position: Option<Spanned<String>>,
    angles: Option<AnglesTable>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct AnglesTable {
    yaw: Spanned<String>,
    pitch: Spanned<String>,
    /// Absent: 0 (a tracker that gives yaw and pitch only).
    roll: Option<Spanned<String>>,
    /// Absent: radians (REP 103).
    unit: Option<AngleUnit>,
    /// Absent: "zyx".
    order: Option<Spanned<String>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct EnergyTable {
    topic: Spanned<String>,
    participant: Option<Spanned<String>>,
    when: Option<Spanned<toml::Value>>,
    time: Option<Spanned<String>>,
    #[serde(default)]
    optional: bool,
    field: Spanned<String>,
    unit: Option<EnergyUnit>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PitchTable {
    topic: Spanned<String>,
    field: Spanned<String>,
    /// Hz per unit of the field (ROS4HRI normalises pitch to 500 Hz: scale 500).
    scale: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ValuesTable {
    topic: Spanned<String>,
    participant: Option<Spanned<String>>,
    when: Option<Spanned<toml::Value>>,
    time: Option<Spanned<String>>,
    #[serde(default)]
    optional: bool,
    field: Spanned<String>,
    #[serde(default)]
    values: BTreeMap<String, Spanned<String>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ActionTable {
    topic: Spanned<String>,
    participant: Option<Spanned<String>>,
    when: Option<Spanned<toml::Value>>,
    time: Option<Spanned<String>>,
    #[serde(default)]
    optional: bool,
    who: Spanned<String>,
    what: Spanned<String>,
    utterance: Option<Spanned<String>>,
    #[serde(default)]
    values: BTreeMap<String, Spanned<String>>,
}

#[cfg(test)]
mod tests {
    use super::*;

    const MAP: &str = r#"[session]
id = "s1"
participants = ["ann", "bo"]

[speaking]
topic = "/voice/{participant}/speaking"
field = ".data"

[energy]
topic = "/voice/{participant}/features"
field = ".rms"
unit = "linear_rms"

[pitch]
topic = "/voice/{participant}/features"
field = ".pitch"
scale = 500.0

[robot_action]
topic = "/robot/events"
when = { field = ".kind", equals = "action" }
who = ".target"
what = ".name"
values = { ask_opinion = "opinion" }
"#;

    #[test]
    fn a_map_without_decision_points_is_said_to_give_no_graphs_of_its_own() {
        let map = TopicMap::parse("rig.toml", MAP).unwrap();
        let note = map
            .without_decision_points()
            .expect("MAP has no [decision_point]");
        assert!(
            note.starts_with("rig.toml has no [decision_point] table"),
            "{note}"
        );
        let decisions = "\n[decision_point]\ntopic = \"/robot/events\"\nfield = \".reason\"\n";
        let map = TopicMap::parse("rig.toml", &format!("{MAP}{decisions}")).unwrap();
        assert_eq!(map.without_decision_points(), None);
    }

    #[test]
    fn a_map_parses_with_its_lines() {
        let map = TopicMap::parse("rig.toml", MAP).unwrap();
        assert_eq!(map.session.participants, ["ann", "bo"]);
        let lines: Vec<(Signal, usize)> = map.rules.iter().map(|r| (r.signal, r.line)).collect();
        assert_eq!(
            lines,
            [
                (Signal::Speaking, 6),
                (Signal::Energy, 10),
                (Signal::RobotAction, 20)
            ]
        );
        let RuleFields::Energy {
            pitch: Some((pitch, scale)),
            ..
        } = &map.rules[1].fields
        else {
            panic!("{:?}", map.rules[1].fields)
        };
        assert_eq!(
            (pitch.path.as_str(), pitch.line, *scale),
            (".pitch", 16, 500.0)
        );
        assert_eq!(map.rules[2].when[0].field.line, 21);
    }

    #[test]
    fn bad_maps_name_the_line() {
        let wrong_action = MAP.replace("\"opinion\"", "\"dance\"");
        let error = TopicMap::parse("rig.toml", &wrong_action)
            .unwrap_err()
            .to_string();
        assert!(
            error.starts_with("rig.toml line 24: \"dance\" is not an action"),
            "{error}"
        );
        let unknown_key = MAP.replace("unit = ", "units = ");
        let error = TopicMap::parse("rig.toml", &unknown_key)
            .unwrap_err()
            .to_string();
        assert!(
            error.contains("units") && error.contains("line 12"),
            "{error}"
        );
        // A speaking flag or a pitch without the energy topic's frames would make nothing.
        let energy = "[energy]\ntopic = \"/voice/{participant}/features\"\nfield = \".rms\"\n\
                      unit = \"linear_rms\"\n";
        let speaking = "[speaking]\ntopic = \"/voice/{participant}/speaking\"\nfield = \".data\"\n";
        for (without, table) in [
            (MAP.replace(energy, ""), "speaking"),
            (MAP.replace(energy, "").replace(speaking, ""), "pitch"),
        ] {
            // The table's topic, the line after its header.
            let header = format!("[{table}]");
            let line = 2 + without.lines().position(|l| l == header).unwrap();
            let error = TopicMap::parse("rig.toml", &without)
                .unwrap_err()
                .to_string();
            assert!(
                error.starts_with(&format!("rig.toml line {line}: [{table}] needs [energy]")),
                "{error}"
            );
        }
        let error = TopicMap::parse("rig.toml", &MAP.replace("id = \"s1\"", "id = \"\""))
            .unwrap_err()
            .to_string();
        assert!(
            error.starts_with("rig.toml line 2: [session] id is empty"),
            "{error}"
        );
        // One person's ids for two signals (a microphone's, a camera's) are what aliases are for.
        let two_ids = MAP.replace(
            "participants = [\"ann\", \"bo\"]",
            "participants = [\"ann\", \"bo\"]\naliases = { mic1 = \"ann\", cam1 = \"ann\" }",
        );
        assert!(TopicMap::parse("rig.toml", &two_ids).is_ok());
        let no_capture = MAP.replace("/voice/{participant}/speaking", "/voice/speaking");
        let error = TopicMap::parse("rig.toml", &no_capture)
            .unwrap_err()
            .to_string();
        assert!(
            error.starts_with("rig.toml line 6: [speaking] is per participant"),
            "{error}"
        );
    }

    #[test]
    fn when_is_one_condition_or_several_each_with_equals_or_in() {
        let map = |when: &str| {
            let text = format!(
                "[session]\nparticipants = [\"a\", \"b\"]\n[topic_start]\ntopic = \"/t\"\n\
                 field = \".q\"\nwhen = {when}\n"
            );
            TopicMap::parse("w.toml", &text).map_err(|error| error.to_string())
        };
        let good = map("[{ field = \".k\", in = [\"x\", 2] }, { field = \".s\", equals = true }]")
            .unwrap();
        let tests: Vec<(&str, &WhenTest)> = (good.rules[0].when.iter())
            .map(|when| (when.field.path.as_str(), &when.test))
            .collect();
        assert_eq!(
            tests,
            [
                (
                    ".k",
                    &WhenTest::In(vec![toml::Value::from("x"), toml::Value::from(2)])
                ),
                (".s", &WhenTest::Equals(toml::Value::from(true)))
            ]
        );
        let cases = [
            ("3", "w.toml line 6: `when` is {"),
            ("[]", "w.toml line 6: `when` is {"),
            (
                "[1]",
                "w.toml line 6: `when` lists conditions (tables), not a integer",
            ),
            (
                "{ equals = 1 }",
                "w.toml line 6: a `when` condition needs `field`",
            ),
            (
                "{ field = \".k\", equals = 1, in = [1] }",
                "w.toml line 6: the `when` condition on .k needs `equals` or `in`",
            ),
            (
                "{ field = \".k\", in = [] }",
                "w.toml line 6: the `when` condition on .k has an empty `in`",
            ),
            (
                "{ field = \".k\", equals = 1, is = 2 }",
                "w.toml line 6: `when` has no key \"is\"",
            ),
            (
                "{ field = \".k\", in = [[1]] }",
                "w.toml line 6: the `when` condition on .k compares with a array",
            ),
        ];
        for (when, expected) in cases {
            let error = map(when).unwrap_err();
            assert!(error.starts_with(expected), "{when}: {error}");
        }
    }

    #[test]
    fn head_frames_need_a_capturing_frame_and_a_common_frame() {
        let map = |head: &str| {
            let text = format!("[session]\nparticipants = [\"a\", \"b\"]\n[head_pose]\n{head}");
            TopicMap::parse("tf.toml", &text).map_err(|error| error.to_string())
        };
        let good =
            map("topic = \"/tf\"\nframe = \"face_{participant}\"\nrelative_to = \"world\"\n")
                .unwrap();
        let rule = &good.rules[0];
        let RuleFields::HeadFrames {
            transforms,
            relative_to,
            ..
        } = &rule.fields
        else {
            panic!("{:?}", rule.fields)
        };
        assert_eq!(
            (transforms.path.as_str(), relative_to.as_str()),
            (".transforms", "world")
        );
        assert_eq!(
            rule.topic_match("/tf_static"),
            TopicMatch::No,
            "no static topic named"
        );
        let cases = [
            (
                "topic = \"/tf\"\nframe = \"face\"\nrelative_to = \"world\"\n",
                "tf.toml line 5: frame \"face\" has no {participant}",
            ),
            (
                "topic = \"/tf\"\nframe = \"face_{participant}\"\n",
                "tf.toml line 5: `frame` needs `relative_to`",
            ),
            (
                "topic = \"/tf\"\nframe = \"face_{participant}\"\nrelative_to = \"w\"\n\
                 time = \".stamp\"\n",
                "tf.toml line 7: with `frame`, `time` is",
            ),
            (
                "topic = \"/h/{participant}\"\nframe = \"face_{participant}\"\n\
                 relative_to = \"w\"\n",
                "tf.toml line 4: [head_pose] with `frame`: the frame name captures",
            ),
            (
                "topic = \"/h/{participant}\"\nfield = \".pose\"\nrelative_to = \"w\"\n",
                "tf.toml line 6: `relative_to` and `static_topic` go with `frame`",
            ),
        ];
        for (head, expected) in cases {
            let error = map(head).unwrap_err();
            assert!(error.starts_with(expected), "{expected:?}: {error}");
        }
        let with_static = map(
            "topic = \"/tf\"\nstatic_topic = \"/tf_static\"\nframe = \"face_{participant}\"\n\
             relative_to = \"world\"\n",
        )
        .unwrap();
        assert_eq!(
            with_static.rules[0].topic_match("/tf_static"),
            TopicMatch::Exact
        );
    }

    #[test]
    fn topic_patterns_capture_one_segment() {
        let pattern = TopicPattern::new("/voice/{participant}/features").unwrap();
        assert_eq!(
            pattern.matches("/voice/ann/features"),
            TopicMatch::Participant("ann")
        );
        assert_eq!(pattern.matches("/voice/a/b/features"), TopicMatch::No);
        assert_eq!(pattern.matches("/voice//features"), TopicMatch::No);
        assert_eq!(
            TopicPattern::new("/tf").unwrap().matches("/tf"),
            TopicMatch::Exact
        );
        assert!(TopicPattern::new("/{id}/x").is_err());
    }
}
