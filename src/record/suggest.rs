//! A first topic map for recordings the contract's schemas do not describe (`tgm inspect
//! --suggest-map`), and what `tgm inspect` tells the user of such a recording read without a map.
//!
//! The draft comes from the channel and schema records, and, for heads on a tf tree, from the
//! frames the tf topics' messages name ([`Draft::with_tf`]). Topics that
//! share a schema and differ in one segment are one per-participant topic, with `{participant}`
//! in that segment (`/humans/voices/{participant}/is_speaking`). Each signal is looked for by the
//! words a rig is likely to name it by (a bool on a topic about speaking, a number called `rms`
//! or `pitch`, a pose on a per-participant topic, a topic about gaze, decisions, actions or
//! topics), and a field is proposed only where it binds as the map will bind it. A name is only
//! a guess at a meaning: units, scales, the seat order and the rig's words for the contract's
//! values are the user's to check, and the signals with no candidate are written as commented
//! tables to fill in.

use super::decode::mapped::{bind_path, Leaf};
use super::decode::ros_definitions::{Definitions, Dialect, FieldType, Multiplicity};
use super::topic_map::{mapped_encoding, ChannelDefinition, RuleFields, TfLink, TopicMap, PRESETS};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write;

/// Every signal a map can name, in the order the draft writes them.
pub const SIGNALS: [&str; 8] = [
    "speaking",
    "energy",
    "pitch",
    "head_pose",
    "robot_gaze",
    "decision_point",
    "robot_action",
    "topic_start",
];

/// What a field can be used as.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Usable {
    Bool,
    Number,
    Text,
    Time,
    Pose,
}

/// One field of a topic's type, as the draft lists it.
#[derive(Debug, Clone)]
pub struct FieldEntry {
    /// `.header.stamp`, `.transforms[]` for an array.
    pub path: String,
    /// `float32`, `time`, `geometry_msgs/Pose (a pose)`, `geometry_msgs/TransformStamped[]`.
    pub kind: String,
    usable: Option<Usable>,
}

impl FieldEntry {
    /// The last name of the path, lower case: what the heuristics read.
    fn name(&self) -> String {
        self.path
            .rsplit('.')
            .next()
            .unwrap_or_default()
            .to_lowercase()
    }
}

/// A topic a map can read, or a family of per-participant topics.
#[derive(Debug, Clone)]
pub struct TopicEntry {
    /// The topic, with `{participant}` in the segment where the family's topics differ.
    pub pattern: String,
    /// The ids the family's topics have in that segment, sorted; empty for a single topic.
    pub captured: Vec<String>,
    pub schema: String,
    /// The fields a map can name, or why the schema cannot be read.
    pub fields: Result<Vec<FieldEntry>, String>,
}

impl TopicEntry {
    fn per_participant(&self) -> bool {
        !self.captured.is_empty()
    }

    fn fields(&self) -> &[FieldEntry] {
        self.fields.as_deref().unwrap_or_default()
    }

    fn topic_has(&self, words: &[&str]) -> bool {
        let topic = self.pattern.to_lowercase();
        words.iter().any(|word| topic.contains(word))
    }

    /// The first field usable as `usable` whose name is one of `names` (in the order of
    /// `names`), or any such field when `names` is empty.
    fn field(&self, usable: Usable, names: &[&str]) -> Option<&FieldEntry> {
        let usable_fields = || {
            self.fields()
                .iter()
                .filter(move |field| field.usable == Some(usable))
        };
        if names.is_empty() {
            return usable_fields().next();
        }
        names
            .iter()
            .find_map(|name| usable_fields().find(|field| field.name() == *name))
    }

    /// How a per-participant signal on this topic knows whose it is: the topic's capture, or a
    /// string field that names the person. `None`: the topic cannot carry such a signal.
    fn whose(&self) -> Option<Option<&FieldEntry>> {
        if self.per_participant() {
            return Some(None);
        }
        self.field(
            Usable::Text,
            &["participant", "person_id", "person", "speaker"],
        )
        .map(Some)
    }
}

/// A signal the draft found a candidate for.
#[derive(Debug, Clone, Serialize)]
pub struct Candidate {
    pub signal: &'static str,
    pub topic: String,
    pub schema: String,
    /// The field the signal's value comes from (`what` for an action).
    pub field: String,
    /// The table's keys after `topic`, each with its value as TOML and a comment.
    #[serde(skip)]
    keys: Vec<(&'static str, String, &'static str)>,
}

/// A channel a map cannot read, and why.
#[derive(Debug, Clone)]
pub struct Unreadable {
    pub topic: String,
    pub reason: String,
}

/// The draft map of a set of recordings' channels.
#[derive(Debug, Clone)]
pub struct Draft {
    pub topics: Vec<TopicEntry>,
    pub unreadable: Vec<Unreadable>,
    /// The ids the per-participant topics capture, sorted.
    pub participants: Vec<String>,
    pub found: Vec<Candidate>,
    pub missing: Vec<&'static str>,
    /// `[[links]]`: per-person topics naming the rig's own ids (a voice's, a face's) for them.
    pub links: Vec<Candidate>,
    /// The encoding pairs of the readable channels (`ros2msg/cdr`).
    pub encodings: Vec<String>,
    /// The built-in maps ([`PRESETS`]) whose required topics are all here (`ros4hri`).
    pub presets: Vec<&'static str>,
}

/// Field paths are listed this deep at most: deeper fields are rare in a rig's messages, and the
/// listing is for reading.
const MAX_FIELD_DEPTH: usize = 6;

/// What a recording whose topics a built-in map reads is told, after the advice to map it: the
/// one wording of the hint, for `inspect`'s error and `convert`'s skip reason alike.
pub fn preset_hint(presets: &[&str]) -> String {
    (presets.iter())
        .map(|preset| {
            format!("; its topics are the ones the built-in map {preset} reads: try --map {preset}")
        })
        .collect()
}

impl Draft {
    /// The draft for the channels of one or more recordings (a topic defined twice is taken
    /// once, with its first definition).
    pub fn of(channels: &[ChannelDefinition]) -> Draft {
        let mut by_topic: BTreeMap<&str, &ChannelDefinition> = BTreeMap::new();
        for channel in channels {
            by_topic.entry(&channel.topic).or_insert(channel);
        }
        let mut readable = Vec::new();
        let mut unreadable = Vec::new();
        let mut encodings = Vec::new();
        for (topic, channel) in by_topic {
            let Some((dialect, _)) =
                mapped_encoding(&channel.schema_encoding, &channel.message_encoding)
            else {
                unreadable.push(Unreadable {
                    topic: topic.to_string(),
                    reason: format!(
                        "schema encoding {:?} with message encoding {:?}",
                        channel.schema_encoding, channel.message_encoding
                    ),
                });
                continue;
            };
            if super::decode::SchemaKind::from_name(&channel.schema_name).is_some() {
                unreadable.push(Unreadable {
                    topic: topic.to_string(),
                    reason: format!(
                        "{}, a schema of the contract: read without a map",
                        channel.schema_name
                    ),
                });
                continue;
            }
            if topic.contains(['{', '}']) {
                unreadable.push(Unreadable {
                    topic: topic.to_string(),
                    reason: "a map's topic cannot name braces".into(),
                });
                continue;
            }
            let fields = Definitions::parse(&channel.schema_name, &channel.schema_data, dialect)
                .map(|definitions| fields_of(&definitions));
            // A JSON channel without a usable schema (`{}`, as many loggers write) is no rig's
            // signal; a ROS channel's broken definition is shown in the draft to be looked at.
            if let (Dialect::JsonSchema, Err(problem)) = (dialect, &fields) {
                unreadable.push(Unreadable {
                    topic: topic.to_string(),
                    reason: problem.clone(),
                });
                continue;
            }
            let pair = format!("{}/{}", channel.schema_encoding, channel.message_encoding);
            if !encodings.contains(&pair) {
                encodings.push(pair);
            }
            readable.push((topic, channel.schema_name.as_str(), fields));
        }
        let topics = families(readable);
        let links = link_candidates(&topics);
        // With links the roster is the persons their topics capture; the other topics capture
        // the rig's ids.
        let mut participants: Vec<String> = topics
            .iter()
            .filter(|topic| links.is_empty() || links.iter().any(|l| l.topic == topic.pattern))
            .flat_map(|topic| topic.captured.iter().cloned())
            .collect();
        participants.sort();
        participants.dedup();
        let followed = presets_followed(&topics);
        let mut found = candidates(&topics);
        for (_, preset) in &followed {
            take_preset_scales(preset, &mut found);
        }
        let presets = followed.into_iter().map(|(name, _)| name).collect();
        let missing = SIGNALS
            .iter()
            .copied()
            .filter(|signal| !found.iter().any(|found| found.signal == *signal))
            .collect();
        Draft {
            topics,
            unreadable,
            participants,
            found,
            missing,
            links,
            encodings,
            presets,
        }
    }

    /// The draft, with heads as frames of the tf tree when no topic gave a head pose: the child
    /// frames named like a face's or a head's (`face_<id>`, `head_<id>`) on one tf topic, placed
    /// in the root of their tree, from `links` ([`super::topic_map::tf_links`], read from the
    /// recordings' messages).
    pub fn with_tf(mut self, links: &[TfLink]) -> Draft {
        if self.found.iter().any(|found| found.signal == "head_pose") {
            return self;
        }
        let mut heads: BTreeMap<(&str, &str), Vec<&str>> = BTreeMap::new();
        for (topic, _, child) in links {
            let Some((prefix, id)) = child.split_once('_') else {
                continue;
            };
            let head_like = ["face", "head"]
                .iter()
                .any(|word| prefix.to_lowercase().ends_with(word));
            if head_like && !id.is_empty() && !id.contains(['/', '{', '}']) {
                heads.entry((topic, prefix)).or_default().push(id);
            }
        }
        // The most heads first; ties in topic and prefix order.
        let Some(((topic, prefix), ids)) = heads
            .into_iter()
            .max_by(|a, b| a.1.len().cmp(&b.1.len()).then_with(|| b.0.cmp(&a.0)))
        else {
            return self;
        };
        let parents: BTreeMap<&str, &str> = links
            .iter()
            .map(|(_, parent, child)| (child.as_str(), parent.as_str()))
            .collect();
        let mut root = format!("{prefix}_{}", ids[0]);
        // A tree's depth is its frame count at most: a cycle in a broken tree ends there.
        for _ in 0..=parents.len() {
            match parents.get(root.as_str()) {
                Some(parent) => root = parent.to_string(),
                None => break,
            }
        }
        let schema = (self.topics.iter())
            .find(|entry| entry.pattern == topic)
            .map_or_else(String::new, |entry| entry.schema.clone());
        let mut keys = Vec::new();
        if let Some((other, ..)) = links.iter().find(|(other, ..)| other != topic) {
            keys.push((
                "static_topic",
                quoted(other),
                "read too: every transform of both joins one tree",
            ));
        }
        let frame = format!("{prefix}_{{participant}}");
        keys.push(("frame", quoted(&frame), "+x out of the face: check"));
        keys.push((
            "relative_to",
            quoted(&root),
            "the root of the heads' tree; any frame of it will do",
        ));
        keys.push(("time", quoted(".header.stamp"), "or \"log_time\""));
        if self.participants.is_empty() {
            let mut ids: Vec<String> = ids.iter().map(|id| id.to_string()).collect();
            ids.sort();
            ids.dedup();
            self.participants = ids;
        }
        self.found.push(Candidate {
            signal: "head_pose",
            topic: topic.to_string(),
            schema,
            field: frame,
            keys,
        });
        self.missing.retain(|signal| *signal != "head_pose");
        self
    }

    /// Whether any channel can be read through a map at all.
    pub fn has_readable_topics(&self) -> bool {
        !self.topics.is_empty()
    }

    /// The draft as a topic map's TOML, for the recordings named `files`.
    pub fn to_toml(&self, files: &str, version: &str) -> String {
        let mut out = String::new();
        let mut line = |text: &str| {
            out.push_str(text);
            out.push('\n');
        };
        line(&format!(
            "# A draft topic map for {files}, by `tgm inspect --suggest-map` (tgm {version}), made"
        ));
        line("# from the topics and schemas alone: a name is only a guess at what a field means,");
        line(
            "# so check every table (units, scales, the rig's words for the contract's values) and",
        );
        line("# fill in what is commented out. `tgm inspect FILE --map THIS.toml` then shows what the");
        line("# map makes of a recording. README.md, \"Topic maps\", explains every key.");
        line("#");
        for preset in &self.presets {
            line(&format!(
                "# These topics are the ones tgm's built-in map `{preset}` reads (maps/{preset}.toml):"
            ));
            line(&format!(
                "# `--map {preset}` converts them as the standard defines them. What it leaves to the"
            ));
            line("# rig (decisions, robot actions, topics) goes in a copy of it, with the tables below.");
            line("#");
        }
        line("# The topics a map can read, with the fields it can name:");
        for topic in &self.topics {
            let ids = if topic.per_participant() {
                format!("  (captures {})", comment_safe(&topic.captured.join(", ")))
            } else {
                String::new()
            };
            line(&format!(
                "#   {}  {}{ids}",
                comment_safe(&topic.pattern),
                comment_safe(&topic.schema)
            ));
            match &topic.fields {
                Ok(fields) => {
                    let listed: Vec<String> = fields
                        .iter()
                        .map(|field| format!("{} {}", field.path, field.kind))
                        .collect();
                    for wrapped in wrap(&listed, 90) {
                        line(&format!("#     {}", comment_safe(&wrapped)));
                    }
                }
                Err(problem) => line(&format!(
                    "#     (its schema cannot be read: {})",
                    comment_safe(problem)
                )),
            }
        }
        if !self.unreadable.is_empty() {
            line("# Topics a map cannot read:");
            for topic in &self.unreadable {
                line(&format!(
                    "#   {}  ({})",
                    comment_safe(&topic.topic),
                    comment_safe(&topic.reason)
                ));
            }
        }
        line("");
        line("[session]");
        line("# id = \"...\"   # without it: the recording's tgm.session record, else its file's (or bag's) name");
        if self.participants.is_empty() {
            line("# participants = [\"...\", \"...\"]   # the roster in seat order (the graph's node order)");
        } else {
            let ids: Vec<String> = self.participants.iter().map(|id| quoted(id)).collect();
            line(&format!("# participants = [{}]", ids.join(", ")));
            line("# The ids the topics capture, sorted. Without this line each recording's roster is the");
            line("# ids its own topics capture, sorted; give it, in seat order, when you know the seats.");
        }
        line("# task = \"...\"");
        for link in &self.links {
            line("");
            line("[[links]]   # the rig's id for this person, from this message on");
            line(&format!(
                "topic = {}   # {}",
                quoted(&link.topic),
                comment_safe(&link.schema)
            ));
            line(&format!("field = {}", quoted(&link.field)));
        }
        for signal in SIGNALS {
            line("");
            match self.found.iter().find(|found| found.signal == signal) {
                Some(candidate) => {
                    line(&format!("[{signal}]"));
                    line(&format!(
                        "topic = {}   # {}",
                        quoted(&candidate.topic),
                        comment_safe(&candidate.schema)
                    ));
                    for (key, value, comment) in &candidate.keys {
                        if comment.is_empty() {
                            line(&format!("{key} = {value}"));
                        } else {
                            line(&format!("{key} = {value}   # {comment}"));
                        }
                    }
                }
                None => {
                    line(&format!(
                        "# [{signal}]   no candidate found: {}",
                        template(signal).0
                    ));
                    for template_line in template(signal).1 {
                        line(&format!("# {template_line}"));
                    }
                }
            }
        }
        out
    }
}

/// Why nothing was found for a signal, and a table to start from.
fn template(signal: &str) -> (&'static str, &'static [&'static str]) {
    match signal {
        "speaking" => (
            "a bool per participant on a topic about speaking",
            &[
                "topic = \"/rig/voice/{participant}/is_speaking\"",
                "field = \".data\"",
            ],
        ),
        "energy" => (
            "a number called rms, energy, volume or loudness per participant",
            &[
                "topic = \"/rig/voice/{participant}/features\"",
                "field = \".rms\"",
                "unit = \"linear_rms\"   # or \"dbfs\"",
            ],
        ),
        "pitch" => (
            "a number called pitch or f0 on the energy topic",
            &[
                "topic = \"/rig/voice/{participant}/features\"   # the energy topic",
                "field = \".pitch\"",
                "scale = 1.0   # Hz per unit",
            ],
        ),
        "head_pose" => (
            "a pose (position and orientation) per participant",
            &[
                "topic = \"/rig/heads/{participant}/pose\"",
                "field = \".pose\"",
                "time = \".header.stamp\"",
                "# or heads as frames of a tf tree:",
                "# topic = \"/tf\"",
                "# static_topic = \"/tf_static\"",
                "# frame = \"face_{participant}\"",
                "# relative_to = \"world\"",
            ],
        ),
        "robot_gaze" => (
            "a string on a topic about gaze",
            &[
                "topic = \"/rig/robot/gaze_target\"",
                "field = \".data\"   # a participant id, \"\" for nobody",
            ],
        ),
        "decision_point" => (
            "a string on a topic about decisions",
            &[
                "topic = \"/rig/robot/events\"",
                "when = { field = \".kind\", equals = \"decision\" }",
                "field = \".reason\"",
                "values = { robot = \"robot_turn\", human = \"participant_turn\" }",
            ],
        ),
        "robot_action" => (
            "strings for whom and what on a topic about actions",
            &[
                "topic = \"/rig/robot/events\"",
                "when = { field = \".kind\", equals = \"action\" }",
                "who = \".target\"",
                "what = \".action\"",
                "values = { look_at = \"look\", ask_opinion = \"opinion\", ask_ideas = \"ideas\", \
                 ask_concerns = \"concerns\", new_topic = \"topic\" }",
            ],
        ),
        _ => (
            "a string on a topic about topics or questions",
            &[
                "topic = \"/rig/robot/events\"",
                "when = { field = \".kind\", equals = \"topic\" }",
                "field = \".question\"",
            ],
        ),
    }
}

/// A topic a map can read: its name, its schema's name, and its fields.
type Readable<'a> = (&'a str, &'a str, Result<Vec<FieldEntry>, String>);

/// A family's topic pattern and schema name.
type FamilyKey<'a> = (String, &'a str);

/// The readable topics grouped into families: topics of one schema that differ in one segment
/// only, the largest families first (ties: by pattern), each topic in one family at most.
fn families(readable: Vec<Readable>) -> Vec<TopicEntry> {
    let mut keyed: BTreeMap<FamilyKey, Vec<(usize, String)>> = BTreeMap::new();
    for (index, (topic, schema, _)) in readable.iter().enumerate() {
        let segments: Vec<&str> = topic.split('/').collect();
        // A capture needs a named segment beside it: `/tf` and `/tf_static` are no family.
        let named = segments
            .iter()
            .filter(|segment| !segment.is_empty())
            .count();
        if named < 2 {
            continue;
        }
        for (position, segment) in segments.iter().enumerate() {
            if segment.is_empty() {
                continue;
            }
            let mut pattern = segments.clone();
            pattern[position] = "{participant}";
            keyed
                .entry((pattern.join("/"), schema))
                .or_default()
                .push((index, segment.to_string()));
        }
    }
    let mut groups: Vec<(FamilyKey, Vec<(usize, String)>)> = keyed
        .into_iter()
        .filter(|(_, members)| members.len() >= 2)
        .collect();
    // The most members first; then a capture before the last segment, which usually names the
    // signal (`/persons/{participant}/voice_id`, not `/persons/p0/{participant}`); then by pattern.
    let captures_last = |key: &FamilyKey| key.0.ends_with("/{participant}");
    groups.sort_by(|a, b| {
        (b.1.len().cmp(&a.1.len()))
            .then_with(|| captures_last(&a.0).cmp(&captures_last(&b.0)))
            .then_with(|| a.0.cmp(&b.0))
    });
    let mut taken = vec![false; readable.len()];
    let mut entries = Vec::new();
    for ((pattern, schema), members) in groups {
        if members.iter().any(|(index, _)| taken[*index]) {
            continue;
        }
        for (index, _) in &members {
            taken[*index] = true;
        }
        let mut captured: Vec<String> = members.iter().map(|(_, id)| id.clone()).collect();
        captured.sort();
        entries.push(TopicEntry {
            pattern,
            captured,
            schema: schema.to_string(),
            fields: readable[members[0].0].2.clone(),
        });
    }
    for (index, (topic, schema, fields)) in readable.into_iter().enumerate() {
        if !taken[index] {
            entries.push(TopicEntry {
                pattern: topic.to_string(),
                captured: Vec::new(),
                schema: schema.to_string(),
                fields,
            });
        }
    }
    entries.sort_by(|a, b| a.pattern.cmp(&b.pattern));
    entries
}

/// The fields of a schema's type a map can name: single primitives, times and poses; arrays
/// and sequences are listed for reading (a map names one element, `.a[0]`).
fn fields_of(definitions: &Definitions) -> Vec<FieldEntry> {
    let mut fields = Vec::new();
    walk(definitions, 0, "", 0, &mut fields);
    fields
}

fn walk(
    definitions: &Definitions,
    type_index: usize,
    prefix: &str,
    depth: usize,
    out: &mut Vec<FieldEntry>,
) {
    for field in &definitions.types[type_index].fields {
        let path = format!("{prefix}.{}", field.name);
        let array = match field.multiplicity {
            Multiplicity::One => None,
            Multiplicity::Fixed(count) => Some(format!("[{count}]")),
            Multiplicity::Sequence { bound: None } => Some("[]".to_string()),
            Multiplicity::Sequence { bound: Some(bound) } => Some(format!("[<={bound}]")),
        };
        let entry = |kind: String, usable: Option<Usable>| FieldEntry {
            path: path.clone(),
            kind,
            usable,
        };
        match (field.field_type, array) {
            (FieldType::Primitive(primitive), None) => {
                let usable = match primitive.name() {
                    "bool" => Usable::Bool,
                    "string" => Usable::Text,
                    _ => Usable::Number,
                };
                out.push(entry(primitive.name().to_string(), Some(usable)));
            }
            (FieldType::Primitive(primitive), Some(array)) => {
                out.push(entry(format!("{}{array}", primitive.name()), None))
            }
            (FieldType::Message(index), None) => {
                let name = &definitions.types[index].name;
                if bind_path(definitions, &path, Leaf::Time).is_ok() {
                    out.push(entry("time".into(), Some(Usable::Time)));
                } else if bind_path(definitions, &path, Leaf::Pose).is_ok() {
                    out.push(entry(format!("{name} (a pose)"), Some(Usable::Pose)));
                } else if depth < MAX_FIELD_DEPTH {
                    walk(definitions, index, &path, depth + 1, out);
                } else {
                    out.push(entry(name.clone(), None));
                }
            }
            (FieldType::Message(index), Some(array)) => out.push(entry(
                format!("{}{array}", definitions.types[index].name),
                None,
            )),
        }
    }
}

/// The first candidate of each signal, by the names of topics and fields.
/// Per-person topics named for an id (`/humans/persons/{participant}/voice_id`) whose type
/// holds a string: each a `[[links]]` table.
fn link_candidates(topics: &[TopicEntry]) -> Vec<Candidate> {
    topics
        .iter()
        .filter(|topic| topic.per_participant())
        .filter(|topic| {
            let last = topic.pattern.rsplit('/').next().unwrap_or_default();
            last != "{participant}" && last.to_lowercase().ends_with("_id")
        })
        .filter_map(|topic| {
            let field = topic
                .field(Usable::Text, &["data", "id"])
                .or_else(|| topic.field(Usable::Text, &[]))?;
            Some(Candidate {
                signal: "links",
                topic: topic.pattern.clone(),
                schema: topic.schema.clone(),
                field: field.path.clone(),
                keys: Vec::new(),
            })
        })
        .collect()
}

/// The built-in maps whose every required topic (each table not `optional`) is one of
/// `topics`, by name: a rig that follows a standard is read better by the standard's map than by
/// names.
fn presets_followed(topics: &[TopicEntry]) -> Vec<(&'static str, TopicMap)> {
    PRESETS
        .iter()
        .filter_map(|&(name, text)| Some((name, TopicMap::parse(name, text).ok()?)))
        .filter(|(_, map)| {
            let mut required = map.rules.iter().filter(|rule| !rule.optional).peekable();
            required.peek().is_some()
                && required.all(|rule| topics.iter().any(|t| t.pattern == rule.topic.text))
        })
        .collect()
}

/// The pitch scale of `preset`, for a pitch candidate on the topic and field the preset reads
/// it from: no name tells that ROS4HRI normalises pitch to 500 Hz, the standard does.
fn take_preset_scales(preset: &TopicMap, found: &mut [Candidate]) {
    for rule in &preset.rules {
        let RuleFields::Energy {
            pitch: Some((path, scale)),
            ..
        } = &rule.fields
        else {
            continue;
        };
        let pitch = found.iter_mut().find(|candidate| {
            candidate.signal == "pitch"
                && candidate.topic == rule.topic.text
                && candidate.field == path.path
        });
        if let Some(candidate) = pitch {
            for key in candidate.keys.iter_mut().filter(|key| key.0 == "scale") {
                key.1 = format!("{scale:?}");
                key.2 = "Hz per unit, as the built-in map reads this topic";
            }
        }
    }
}

fn candidates(topics: &[TopicEntry]) -> Vec<Candidate> {
    let mut found = Vec::new();
    let candidate =
        |signal: &'static str,
         topic: &TopicEntry,
         field: &FieldEntry,
         keys: Vec<(&'static str, String, &'static str)>| Candidate {
            signal,
            topic: topic.pattern.clone(),
            schema: topic.schema.clone(),
            field: field.path.clone(),
            keys,
        };
    // Per-participant topics first: a signal of one person is more likely there.
    let mut ordered: Vec<&TopicEntry> = topics.iter().collect();
    ordered.sort_by_key(|topic| !topic.per_participant());
    let whose_key = |whose: Option<&FieldEntry>| {
        whose
            .map(|field| {
                (
                    "participant",
                    quoted(&field.path),
                    "the field naming the person",
                )
            })
            .into_iter()
            .collect::<Vec<_>>()
    };
    let speaking = ordered.iter().find_map(|topic| {
        let whose = topic.whose()?;
        let field = if topic.topic_has(&["speak", "vad", "voice_activity"]) {
            topic.field(Usable::Bool, &[])
        } else {
            (topic.fields().iter())
                .find(|f| f.usable == Some(Usable::Bool) && f.name().contains("speak"))
        }?;
        let mut keys = whose_key(whose);
        keys.push(("field", quoted(&field.path), ""));
        Some(candidate("speaking", topic, field, keys))
    });
    found.extend(speaking);
    let energy_names = [
        "rms",
        "energy",
        "volume",
        "loudness",
        "intensity",
        "level",
        "db",
        "dbfs",
    ];
    let energy = ordered.iter().find_map(|topic| {
        let whose = topic.whose()?;
        let field = topic.field(Usable::Number, &energy_names)?;
        Some((topic, whose, field))
    });
    if let Some((topic, whose, field)) = energy {
        let unit = if field.name() == "rms" {
            "linear_rms"
        } else {
            "dbfs"
        };
        let mut keys = whose_key(whose);
        keys.push(("field", quoted(&field.path), ""));
        keys.push((
            "unit",
            quoted(unit),
            "check: \"dbfs\", or \"linear_rms\" for a linear RMS of full scale 1",
        ));
        found.push(candidate("energy", topic, field, keys));
        if let Some(pitch) = topic.field(Usable::Number, &["pitch", "f0", "pitch_hz"]) {
            let keys = vec![
                ("field", quoted(&pitch.path), ""),
                (
                    "scale",
                    "1.0".to_string(),
                    "check: Hz per unit (500.0 for a pitch normalised to 500 Hz)",
                ),
            ];
            found.push(candidate("pitch", topic, pitch, keys));
        }
    }
    let mut poses: Vec<&&TopicEntry> = ordered
        .iter()
        .filter(|topic| topic.per_participant())
        .collect();
    poses.sort_by_key(|topic| !topic.topic_has(&["head", "face"]));
    let head_pose = poses.iter().find_map(|topic| {
        let field = topic.field(Usable::Pose, &[])?;
        let mut keys = vec![("field", quoted(&field.path), "")];
        let stamped = topic
            .fields()
            .iter()
            .any(|f| f.path == ".header.stamp" && f.usable == Some(Usable::Time));
        if stamped {
            keys.push(("time", quoted(".header.stamp"), "or \"log_time\""));
        }
        Some(candidate("head_pose", topic, field, keys))
    });
    found.extend(head_pose);
    let singles: Vec<&TopicEntry> = topics.iter().filter(|t| !t.per_participant()).collect();
    let text_on = |words: &[&str], names: &[&str]| {
        singles.iter().find_map(|topic| {
            if !topic.topic_has(words) {
                return None;
            }
            let field = topic
                .field(Usable::Text, names)
                .or_else(|| topic.field(Usable::Text, &[]))?;
            Some((*topic, field))
        })
    };
    let gaze_words = ["gaze", "gazing", "looking"];
    if let Some((topic, field)) = text_on(&gaze_words, &["data", "target", "receiver", "person"]) {
        let mut keys = Vec::new();
        // ROS4HRI's gaze says who looks at whom; the robot is the empty sender.
        if field.name() == "receiver" {
            if let Some(sender) = topic.field(Usable::Text, &["sender"]) {
                keys.push((
                    "when",
                    format!("{{ field = {}, equals = \"\" }}", quoted(&sender.path)),
                    "check: the robot's own gaze (ROS4HRI: an empty sender)",
                ));
            }
        }
        keys.push((
            "field",
            quoted(&field.path),
            "a participant id, \"\" for nobody",
        ));
        found.push(candidate("robot_gaze", topic, field, keys));
    }
    if let Some((topic, field)) = text_on(&["decision"], &["reason", "data", "kind", "type"]) {
        let keys = vec![
            ("field", quoted(&field.path), ""),
            (
                "values",
                "{ }".to_string(),
                "the rig's words for robot_turn and participant_turn",
            ),
        ];
        found.push(candidate("decision_point", topic, field, keys));
    }
    let action = singles.iter().find_map(|topic| {
        if !topic.topic_has(&["action"]) {
            return None;
        }
        let who = topic.field(
            Usable::Text,
            &["who", "target", "addressee", "receiver", "person"],
        )?;
        let what = topic.field(Usable::Text, &["what", "action", "name", "type", "kind"])?;
        (who.path != what.path).then_some((*topic, who, what))
    });
    if let Some((topic, who, what)) = action {
        let mut keys = vec![
            ("who", quoted(&who.path), "a participant id, or \"group\""),
            ("what", quoted(&what.path), ""),
        ];
        if let Some(utterance) = topic.field(Usable::Text, &["utterance", "text", "speech", "say"])
        {
            keys.push(("utterance", quoted(&utterance.path), ""));
        }
        keys.push((
            "values",
            "{ }".to_string(),
            "the rig's words for look, opinion, ideas, concerns, topic",
        ));
        found.push(candidate("robot_action", topic, what, keys));
    }
    if let Some((topic, field)) = text_on(&["topic", "question"], &["question", "text", "data"]) {
        let keys = vec![("field", quoted(&field.path), "")];
        found.push(candidate("topic_start", topic, field, keys));
    }
    found
}

/// A TOML basic string.
fn quoted(text: &str) -> String {
    let mut out = String::with_capacity(text.len() + 2);
    out.push('"');
    for c in text.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\t' => out.push_str("\\t"),
            c if c.is_control() => {
                let _ = write!(out, "\\u{:04X}", c as u32);
            }
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

/// Text that stays inside a TOML comment: a line break or another control character would end
/// or break it.
fn comment_safe(text: &str) -> String {
    text.chars()
        .map(|c| if c.is_control() { '?' } else { c })
        .collect()
}

/// `items` joined by `, ` into lines of about `width` characters.
fn wrap(items: &[String], width: usize) -> Vec<String> {
    let mut lines: Vec<String> = Vec::new();
    for item in items {
        match lines.last_mut() {
            Some(last) if last.len() + 2 + item.len() <= width => {
                last.push_str(", ");
                last.push_str(item);
            }
            _ => lines.push(item.clone()),
        }
    }
    lines
}

#[cfg(test)]
mod tests {
    use super::*;

    fn channel(topic: &str, schema: &str, text: &str) -> ChannelDefinition {
        ChannelDefinition {
            id: 1,
            topic: topic.into(),
            message_encoding: "cdr".into(),
            schema_name: schema.into(),
            schema_encoding: "ros2msg".into(),
            schema_data: text.as_bytes().to_vec(),
        }
    }

    #[test]
    fn a_rig_with_every_required_topic_of_a_preset_is_pointed_to_it() {
        let voice = |id: &str, leaf: &str| format!("/humans/voices/{id}/{leaf}");
        let features = "float32 rms\nfloat32 pitch\n";
        let speaking = |id: &str| {
            channel(
                &voice(id, "is_speaking"),
                "std_msgs/msg/Bool",
                "bool data\n",
            )
        };
        let audio = |id: &str| {
            channel(
                &voice(id, "features"),
                "hri_msgs/msg/AudioFeatures",
                features,
            )
        };
        let all = [speaking("v1"), speaking("v2"), audio("v1"), audio("v2")];
        let draft = Draft::of(&all);
        assert_eq!(draft.presets, ["ros4hri"]);
        let pitch = draft.found.iter().find(|c| c.signal == "pitch").unwrap();
        let scale: Vec<&str> = (pitch.keys.iter())
            .filter(|key| key.0 == "scale")
            .map(|key| key.1.as_str())
            .collect();
        assert_eq!(scale, ["500.0"]);
        assert!(draft
            .to_toml("rig.mcap", "0")
            .contains("`--map ros4hri` converts them"));

        // Without the features the preset requires, the draft is on its own, scale and all.
        let draft = Draft::of(&all[..2]);
        assert!(draft.presets.is_empty());
        assert!(!draft.to_toml("rig.mcap", "0").contains("built-in map"));
        // The same messages on other topics are no preset's either.
        let elsewhere = [
            channel("/rig/v1/features", "hri_msgs/msg/AudioFeatures", features),
            channel("/rig/v2/features", "hri_msgs/msg/AudioFeatures", features),
            channel("/rig/v1/is_speaking", "std_msgs/msg/Bool", "bool data\n"),
            channel("/rig/v2/is_speaking", "std_msgs/msg/Bool", "bool data\n"),
        ];
        let draft = Draft::of(&elsewhere);
        assert!(draft.presets.is_empty());
        let pitch = draft.found.iter().find(|c| c.signal == "pitch").unwrap();
        assert!(pitch
            .keys
            .iter()
            .any(|key| key.0 == "scale" && key.1 == "1.0"));
    }

    #[test]
    fn topics_that_differ_in_one_segment_are_one_per_participant_topic() {
        let channels = [
            channel("/v/ann/speaking", "std_msgs/msg/Bool", "bool data\n"),
            channel("/v/bo/speaking", "std_msgs/msg/Bool", "bool data\n"),
            // Same shape, other schema: not of the family.
            channel("/v/cy/speaking", "std_msgs/msg/String", "string data\n"),
            channel("/robot/gaze", "std_msgs/msg/String", "string data\n"),
        ];
        let draft = Draft::of(&channels);
        let patterns: Vec<(&str, &[String])> = draft
            .topics
            .iter()
            .map(|topic| (topic.pattern.as_str(), topic.captured.as_slice()))
            .collect();
        let ann_bo = ["ann".to_string(), "bo".to_string()];
        assert_eq!(
            patterns,
            [
                ("/robot/gaze", &[][..]),
                ("/v/cy/speaking", &[][..]),
                ("/v/{participant}/speaking", &ann_bo[..]),
            ]
        );
        assert_eq!(draft.participants, ann_bo);
        let found: Vec<(&str, &str, &str)> = draft
            .found
            .iter()
            .map(|c| (c.signal, c.topic.as_str(), c.field.as_str()))
            .collect();
        assert_eq!(
            found,
            [
                ("speaking", "/v/{participant}/speaking", ".data"),
                ("robot_gaze", "/robot/gaze", ".data"),
            ]
        );
        let tf = |topic: &str| channel(topic, "tf2_msgs/msg/TFMessage", "int32 x\n");
        let draft = Draft::of(&[tf("/tf"), tf("/tf_static")]);
        assert!(draft.topics.iter().all(|topic| topic.captured.is_empty()));
    }

    #[test]
    fn fields_are_listed_with_times_and_poses_whole() {
        let definitions = Definitions::parse(
            "geometry_msgs/msg/PoseStamped",
            super::super::decode::ros_definitions::tests::POSE_STAMPED.as_bytes(),
            super::super::decode::ros_definitions::Dialect::Ros2,
        )
        .unwrap();
        let listed: Vec<(String, String)> = fields_of(&definitions)
            .into_iter()
            .map(|field| (field.path, field.kind))
            .collect();
        let expected = [
            (".header.stamp", "time"),
            (".header.frame_id", "string"),
            (".pose", "geometry_msgs/Pose (a pose)"),
        ];
        let expected: Vec<(String, String)> = expected
            .iter()
            .map(|(path, kind)| (path.to_string(), kind.to_string()))
            .collect();
        assert_eq!(listed, expected);
    }

    #[test]
    fn toml_strings_and_comments_are_escaped() {
        assert_eq!(quoted("a\"b\\c\u{7f}"), "\"a\\\"b\\\\c\\u007F\"");
        assert_eq!(comment_safe("a\nb"), "a?b");
        let items: Vec<String> = ["aaaa", "bbbb", "cc"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        assert_eq!(wrap(&items, 10), ["aaaa, bbbb", "cc"]);
    }

    /// A topic segment may hold any byte but a slash, a line break too: the draft stays a map
    /// that parses, whatever ids its topics capture.
    #[test]
    fn a_draft_over_hostile_topic_names_still_parses() {
        let channels = [
            channel("/v/a\nb = 1/speaking", "std_msgs/msg/Bool", "bool data\n"),
            channel("/v/\"c\"/speaking", "std_msgs/msg/Bool", "bool data\n"),
        ];
        let text = Draft::of(&channels).to_toml("hostile.mcap", "0");
        let parsed: Result<toml::Value, _> = toml::from_str(&text);
        assert!(parsed.is_ok(), "{text}\n{parsed:?}");
        assert!(text.contains("(captures \"c\", a?b = 1)"), "{text}");
    }
}
