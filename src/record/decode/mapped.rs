//! Decoding through a topic map ([`crate::record::topic_map`]): a channel's payloads are read by
//! the schema text in the file ([`ros_definitions`], [`ros_wire`]) and the map's rules for the
//! channel's topic pick the fields that make the contract's events.
//!
//! A rig publishes a person's voice-activity decision and their audio features on two topics
//! (ROS4HRI: `is_speaking` and `features`), while the contract's audio frame carries both. The
//! features message makes the frame; the speaking decision is the latest one received for that
//! person before it ([`MapState`]), so one message per topic per audio frame gives the frames the
//! contract's single message would.

use super::angles;
use super::ros_definitions::{Definitions, FieldType, Multiplicity, Primitive};
use super::ros_wire::{self, ListLeaves, Needed, Plan, Slots, Value, Wire};
use super::transforms::{FrameId, TfTree, Transform};
use super::DecodeError;
use crate::model::{
    plausible, ActionKind, Addressee, AudioFrame, DecisionReason, EventKind, HeadPose, LogTime,
    RobotAction, SessionInfo,
};
use crate::record::channels::{Monotonic, Reading, Step};
use crate::record::topic_map::{
    EnergyUnit, Rule, RuleFields, TopicMap, TopicMatch, TopicPattern, WhenTest, ENERGY_FLOOR_DBFS,
};
use crate::record::DiagnosticKind;
use std::borrow::Cow;
use std::cell::Cell;
use std::collections::HashMap;

/// What a field must hold for the rule that reads it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Leaf {
    Bool,
    Number,
    Text,
    /// `builtin_interfaces/Time` (`sec`, `nanosec`) or ROS 1 `time` (`secs`, `nsecs`).
    Time,
    /// `geometry_msgs/Pose`: `position` (x, y, z) and `orientation` (x, y, z, w).
    Pose,
    /// `geometry_msgs/Point`: x, y, z.
    Point,
    /// Anything single (a `when` field is compared with the map's value).
    Any,
    /// A list of `geometry_msgs/TransformStamped` (tf2_msgs/TFMessage's `.transforms`): each
    /// with `header.frame_id`, `child_frame_id`, `transform.translation` and `.rotation`, and
    /// `header.stamp` when `stamped`.
    Transforms {
        stamped: bool,
    },
    /// Raw audio samples: a sequence or array of integers or floats (`uint8[] data`,
    /// `int16[] int16_data`, `float32[] float32_data`).
    Samples,
}

/// The element types a samples field may have: bytes in the stream's format (`uint8`), or signed
/// integers (full scale by their width) and floats (full scale ±1.0). Unsigned wider integers
/// have no common convention for their zero, so they are refused.
const SAMPLE_TYPES: [Primitive; 6] = [
    Primitive::UInt8,
    Primitive::Int8,
    Primitive::Int16,
    Primitive::Int32,
    Primitive::Float32,
    Primitive::Float64,
];

/// A field path bound to a schema: the field index at each step, and an element index where the
/// path says `[N]` ([`EACH`] where it says `[:]`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BoundPath {
    steps: Vec<(usize, Option<usize>)>,
    /// Where a channel's [`Plan`] reads this path's leaf, when the channel has one.
    slot: Option<usize>,
    /// The element type when the path ends in an element of a `uint8`/`int8` array, which the
    /// decoder keeps as bytes ([`Value::Bytes`]).
    byte_element: Option<Primitive>,
}

/// A decoded message, as the rules read it.
#[derive(Debug, Clone, Copy)]
pub enum Message<'v> {
    /// The decoded tree (a rig's JSON, paths through lists, samples).
    Tree(&'v Value),
    /// What a channel's [`Plan`] read: `leaves`, each path's at its slot, are the message's, or
    /// those of one element of its list (each path's from the element); `read` is all of it, for
    /// the elements of the list (of transforms).
    Slots {
        leaves: &'v [Value],
        read: &'v Slots,
    },
}

/// The element index of a `[:]` step: every element of the list, one at a time (a rule whose
/// paths go through `[:]` reads each element of that list as one message of its own).
const EACH: usize = usize::MAX;

/// A bound leaf: a plain path, or the paths of the numbers a time or a pose is made of.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Bound {
    Plain(BoundPath),
    Time([BoundPath; 2]),
    Pose([BoundPath; 7]),
    Point([BoundPath; 3]),
    Transforms(Box<TransformPaths>),
    /// Samples, with the type of their elements.
    Samples(BoundPath, Primitive),
}

/// The paths of a list of transforms, each part's relative to one element.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TransformPaths {
    list: BoundPath,
    parent: BoundPath,
    child: BoundPath,
    /// Translation x, y, z, rotation x, y, z, w.
    numbers: [BoundPath; 7],
    stamp: Option<[BoundPath; 2]>,
}

impl TransformPaths {
    /// The paths of each transform's parts, from its element.
    fn element_paths(&self) -> impl Iterator<Item = &BoundPath> {
        [&self.parent, &self.child]
            .into_iter()
            .chain(&self.numbers)
            .chain(self.stamp.iter().flatten())
    }

    fn element_paths_mut(&mut self) -> impl Iterator<Item = &mut BoundPath> {
        [&mut self.parent, &mut self.child]
            .into_iter()
            .chain(&mut self.numbers)
            .chain(self.stamp.iter_mut().flatten())
    }

    /// Each transform of `message`, as a message of its own.
    fn elements<'v>(
        &self,
        message: Message<'v>,
    ) -> Result<impl Iterator<Item = Message<'v>>, DecodeError> {
        let (tree, planned): (&[Value], _) = match message {
            Message::Slots { read, .. } => (&[], Some(read)),
            Message::Tree(_) => match self.list.get(message)? {
                Cow::Borrowed(Value::List(elements)) => (elements, None),
                _ => return Err(bad("the transforms are not a list")),
            },
        };
        let planned = (planned.into_iter()).flat_map(|read| {
            read.elements()
                .map(move |leaves| Message::Slots { leaves, read })
        });
        Ok(tree.iter().map(Message::Tree).chain(planned))
    }
}

/// Binds `path` (`.header.stamp`, `.poses[0].position`) to the root type of `definitions`,
/// checking that what it reaches can be read as `leaf`.
pub fn bind_path(definitions: &Definitions, path: &str, leaf: Leaf) -> Result<Bound, String> {
    // The transforms are the whole list, however it is written (`.transforms` or, as Foxglove
    // writes a list's elements, `.transforms[:]`).
    let path = match leaf {
        Leaf::Transforms { .. } => path.strip_suffix("[:]").unwrap_or(path),
        _ => path,
    };
    bind_at(definitions, 0, path, leaf)
}

/// [`bind_path`] from the type `root` of `definitions`.
fn bind_at(
    definitions: &Definitions,
    root: usize,
    path: &str,
    leaf: Leaf,
) -> Result<Bound, String> {
    let Some(rest) = path.strip_prefix('.') else {
        return Err(format!(
            "a field path starts with '.' (.data, .header.stamp), not {path:?}"
        ));
    };
    let mut steps = Vec::new();
    let mut current = root;
    let mut reached: Option<(FieldType, Multiplicity)> = None;
    let mut byte_element = None;
    for segment in rest.split('.') {
        let (name, element) = match segment.split_once('[') {
            None => (segment, None),
            Some((name, ":]")) => (name, Some(EACH)),
            Some((name, index)) => {
                let index = index
                    .strip_suffix(']')
                    .and_then(|index| index.parse::<usize>().ok())
                    .filter(|&index| index != EACH)
                    .ok_or_else(|| format!("{segment:?}: an element is [N], or [:] for each"))?;
                (name, Some(index))
            }
        };
        if element == Some(EACH) && steps.iter().any(|&(_, step)| step == Some(EACH)) {
            return Err(format!("{path}: one [:] in a path"));
        }
        if let Some((field_type, multiplicity)) = reached {
            match (field_type, multiplicity) {
                (FieldType::Message(index), Multiplicity::One) => current = index,
                _ => return Err(format!("the field before .{name} has no fields")),
            }
        }
        let message = &definitions.types[current];
        let Some(position) = message.fields.iter().position(|f| f.name == name) else {
            let names: Vec<&str> = message.fields.iter().map(|f| f.name.as_str()).collect();
            return Err(format!(
                "{} has no field {name:?} (it has {})",
                message.name,
                names.join(", ")
            ));
        };
        let field = &message.fields[position];
        let multiplicity = match (element, field.multiplicity) {
            (None, multiplicity) => multiplicity,
            (Some(_), Multiplicity::One) => {
                return Err(format!("{name} is not an array, so it has no [N]"))
            }
            (Some(index), Multiplicity::Fixed(count)) if index != EACH && index >= count => {
                return Err(format!("{name} has {count} elements, so no [{index}]"))
            }
            (Some(_), _) => Multiplicity::One,
        };
        byte_element = match (element, field.field_type, field.multiplicity) {
            (
                Some(_),
                FieldType::Primitive(primitive @ (Primitive::UInt8 | Primitive::Int8)),
                Multiplicity::Fixed(_) | Multiplicity::Sequence { .. },
            ) => Some(primitive),
            _ => None,
        };
        steps.push((position, element));
        reached = Some((field.field_type, multiplicity));
    }
    let (field_type, multiplicity) = reached.expect("split yields a segment");
    if let Leaf::Transforms { stamped } = leaf {
        let base = BoundPath::new(steps);
        return bind_transforms(definitions, path, base, field_type, multiplicity, stamped);
    }
    if leaf == Leaf::Samples {
        return match (field_type, multiplicity) {
            (
                FieldType::Primitive(primitive),
                Multiplicity::Fixed(_) | Multiplicity::Sequence { .. },
            ) if SAMPLE_TYPES.contains(&primitive) => {
                Ok(Bound::Samples(BoundPath::new(steps), primitive))
            }
            _ => Err(format!(
                "{path} is not a sequence of samples (uint8[] data in the stream's format, or \
                 int8[], int16[], int32[], float32[], float64[])"
            )),
        };
    }
    if multiplicity != Multiplicity::One {
        return Err(format!("{path} is an array; name one element ({path}[0])"));
    }
    let base = BoundPath {
        byte_element,
        ..BoundPath::new(steps)
    };
    let kind_problem = |what: &str| Err(format!("{path} is not {what}"));
    match (leaf, field_type) {
        (Leaf::Any, FieldType::Primitive(_)) => Ok(Bound::Plain(base)),
        (Leaf::Bool, FieldType::Primitive(Primitive::Bool)) => Ok(Bound::Plain(base)),
        (Leaf::Bool, _) => kind_problem("a bool"),
        (Leaf::Number, FieldType::Primitive(p)) if p.is_number() => Ok(Bound::Plain(base)),
        (Leaf::Number, _) => kind_problem("a number"),
        (Leaf::Text, FieldType::Primitive(Primitive::String)) => Ok(Bound::Plain(base)),
        (Leaf::Text, _) => kind_problem("a string"),
        (Leaf::Time, FieldType::Message(index)) => {
            let names: Vec<&str> = definitions.types[index]
                .fields
                .iter()
                .map(|f| f.name.as_str())
                .collect();
            // By name, not position: a JSON Schema's properties come in no set order.
            let (seconds, nanoseconds) = match names.as_slice() {
                ["sec", "nanosec"] | ["nanosec", "sec"] => ("sec", "nanosec"),
                ["secs", "nsecs"] | ["nsecs", "secs"] => ("secs", "nsecs"),
                _ => return kind_problem("a time (sec and nanosec, or ROS 1 time)"),
            };
            let part = |name: &str| -> Result<BoundPath, String> {
                match bind_at(definitions, root, &format!("{path}.{name}"), Leaf::Number)? {
                    Bound::Plain(path) => Ok(path),
                    _ => unreachable!("a number binds plain"),
                }
            };
            Ok(Bound::Time([part(seconds)?, part(nanoseconds)?]))
        }
        (Leaf::Time, _) => kind_problem("a time (sec and nanosec, or ROS 1 time)"),
        (Leaf::Pose, FieldType::Message(_)) => {
            let part = |name: &str| match bind_at(
                definitions,
                root,
                &format!("{path}.{name}"),
                Leaf::Number,
            ) {
                Ok(Bound::Plain(path)) => Ok(path),
                _ => Err(format!(
                    "{path} is not a pose (position x, y, z and orientation x, y, z, w numbers): \
                     {path}.{name} is missing or not a number"
                )),
            };
            Ok(Bound::Pose([
                part("position.x")?,
                part("position.y")?,
                part("position.z")?,
                part("orientation.x")?,
                part("orientation.y")?,
                part("orientation.z")?,
                part("orientation.w")?,
            ]))
        }
        (Leaf::Pose, _) => kind_problem("a pose"),
        (Leaf::Point, FieldType::Message(_)) => {
            let part = |axis: &str| match bind_at(
                definitions,
                root,
                &format!("{path}.{axis}"),
                Leaf::Number,
            ) {
                Ok(Bound::Plain(path)) => Ok(path),
                _ => Err(format!(
                    "{path} is not a point (x, y, z numbers): {path}.{axis} is missing or not a \
                     number"
                )),
            };
            Ok(Bound::Point([part("x")?, part("y")?, part("z")?]))
        }
        (Leaf::Point, _) => kind_problem("a point"),
        (Leaf::Any, _) => kind_problem("a single value (a bool, number or string)"),
        (Leaf::Transforms { .. } | Leaf::Samples, _) => unreachable!("bound above"),
    }
}

fn bind_transforms(
    definitions: &Definitions,
    path: &str,
    list: BoundPath,
    field_type: FieldType,
    multiplicity: Multiplicity,
    stamped: bool,
) -> Result<Bound, String> {
    let element = match (field_type, multiplicity) {
        (FieldType::Message(element), Multiplicity::Fixed(_) | Multiplicity::Sequence { .. }) => {
            element
        }
        _ => {
            return Err(format!(
                "{path} is not a list of transforms (tf2_msgs/TFMessage's .transforms)"
            ))
        }
    };
    let element_name = &definitions.types[element].name;
    let part = |name: &str, leaf: Leaf| -> Result<Bound, String> {
        bind_at(definitions, element, name, leaf).map_err(|problem| {
            format!("{path} is not a list of transforms: in {element_name}, {problem}")
        })
    };
    let plain = |name: &str, leaf: Leaf| -> Result<BoundPath, String> {
        match part(name, leaf)? {
            Bound::Plain(path) => Ok(path),
            _ => unreachable!("a number or a string binds plain"),
        }
    };
    let numbers = [
        ".transform.translation.x",
        ".transform.translation.y",
        ".transform.translation.z",
        ".transform.rotation.x",
        ".transform.rotation.y",
        ".transform.rotation.z",
        ".transform.rotation.w",
    ]
    .map(|name| plain(name, Leaf::Number));
    let [tx, ty, tz, rx, ry, rz, rw] = numbers;
    let stamp = match stamped {
        false => None,
        true => match part(".header.stamp", Leaf::Time)? {
            Bound::Time(parts) => Some(parts),
            _ => unreachable!("a time binds as a time"),
        },
    };
    Ok(Bound::Transforms(Box::new(TransformPaths {
        list,
        parent: plain(".header.frame_id", Leaf::Text)?,
        child: plain(".child_frame_id", Leaf::Text)?,
        numbers: [tx?, ty?, tz?, rx?, ry?, rz?, rw?],
        stamp,
    })))
}

impl BoundPath {
    fn new(steps: Vec<(usize, Option<usize>)>) -> BoundPath {
        BoundPath {
            steps,
            slot: None,
            byte_element: None,
        }
    }

    /// Marks the fields the path goes through, from type `root`, as needed; the type it ends
    /// in, when that is a message (the element type of a list of transforms).
    fn mark(&self, definitions: &Definitions, root: usize, needed: &mut Needed) -> Option<usize> {
        let mut current = Some(root);
        for &(field, _) in &self.steps {
            let index = current?;
            needed.mark(index, field);
            current = match definitions.types[index].fields[field].field_type {
                FieldType::Message(next) => Some(next),
                FieldType::Primitive(_) => None,
            };
        }
        current
    }

    /// The field index of each step.
    fn fields(&self) -> Vec<usize> {
        self.steps.iter().map(|&(field, _)| field).collect()
    }

    /// The steps up to the list a `[:]` names, as a path to that list; `None` without `[:]`.
    fn each_list(&self) -> Option<BoundPath> {
        let position = self
            .steps
            .iter()
            .position(|&(_, step)| step == Some(EACH))?;
        let mut steps = self.steps[..=position].to_vec();
        steps[position].1 = None;
        Some(BoundPath::new(steps))
    }

    /// The path with its `[:]` made element `element`.
    fn at(&self, element: usize) -> BoundPath {
        let steps = (self.steps.iter())
            .map(|&(field, step)| match step {
                Some(EACH) => (field, Some(element)),
                step => (field, step),
            })
            .collect();
        BoundPath {
            byte_element: self.byte_element,
            ..BoundPath::new(steps)
        }
    }

    /// Inlined where a message is read: a slot's leaf costs an index, where the call cost a
    /// dozen instructions more; a tree is walked out of line.
    #[inline(always)]
    fn get<'v>(&self, message: Message<'v>) -> Result<Cow<'v, Value>, DecodeError> {
        match (message, self.slot) {
            (Message::Tree(value), _) => self.walk(value),
            (Message::Slots { leaves, .. }, Some(slot)) => Ok(Cow::Borrowed(&leaves[slot])),
            (Message::Slots { .. }, None) => {
                unreachable!("a channel's plan gives each path a slot")
            }
        }
    }

    #[inline(never)]
    fn walk<'v>(&self, mut value: &'v Value) -> Result<Cow<'v, Value>, DecodeError> {
        let missing = |element| bad(&format!("no element [{element}] in this message"));
        for &(field, element) in &self.steps {
            let Value::Message(fields) = value else {
                return Err(bad("the message does not have the schema's shape"));
            };
            value = &fields[field];
            if let Some(element) = element {
                value = match value {
                    Value::List(elements) => {
                        elements.get(element).ok_or_else(|| missing(element))?
                    }
                    // A byte array's element is the path's last step (a number has no fields).
                    Value::Bytes(bytes) => {
                        let byte = *bytes.get(element).ok_or_else(|| missing(element))?;
                        return Ok(Cow::Owned(match self.byte_element {
                            Some(Primitive::Int8) => Value::Int(i64::from(byte as i8)),
                            _ => Value::UInt(u64::from(byte)),
                        }));
                    }
                    _ => return Err(missing(element)),
                };
            }
        }
        Ok(Cow::Borrowed(value))
    }

    fn number(&self, message: Message) -> Result<f64, DecodeError> {
        self.get(message)?
            .as_f64()
            .ok_or_else(|| bad("a number field holds no number"))
    }

    fn text<'v>(&self, message: Message<'v>) -> Result<&'v str, DecodeError> {
        match self.get(message)? {
            Cow::Borrowed(Value::String(text)) => Ok(text),
            _ => Err(bad("a string field holds no string")),
        }
    }
}

fn bad(detail: &str) -> DecodeError {
    DecodeError::BadPayload(detail.to_string())
}

impl Bound {
    /// Marks every field the leaf reads as needed.
    fn mark(&self, definitions: &Definitions, needed: &mut Needed) {
        let Bound::Transforms(paths) = self else {
            for path in self.paths() {
                path.mark(definitions, 0, needed);
            }
            return;
        };
        let Some(element) = paths.list.mark(definitions, 0, needed) else {
            return;
        };
        for path in paths.element_paths() {
            path.mark(definitions, element, needed);
        }
    }

    /// Every path of the bound leaf.
    fn paths(&self) -> Vec<&BoundPath> {
        match self {
            Bound::Plain(path) => vec![path],
            Bound::Time(parts) => parts.iter().collect(),
            Bound::Pose(parts) => parts.iter().collect(),
            Bound::Point(parts) => parts.iter().collect(),
            Bound::Transforms(paths) => vec![&paths.list],
            Bound::Samples(path, _) => vec![path],
        }
    }

    /// Every path of the bound leaf, to give each its slot; `None` for a list of transforms or
    /// samples, which are not single fields.
    fn leaf_paths_mut(&mut self) -> Option<Vec<&mut BoundPath>> {
        match self {
            Bound::Plain(path) => Some(vec![path]),
            Bound::Time(parts) => Some(parts.iter_mut().collect()),
            Bound::Pose(parts) => Some(parts.iter_mut().collect()),
            Bound::Point(parts) => Some(parts.iter_mut().collect()),
            Bound::Transforms(_) | Bound::Samples(..) => None,
        }
    }

    /// The leaf with its `[:]` made element `element`.
    fn at(&self, element: usize) -> Bound {
        match self {
            Bound::Plain(path) => Bound::Plain(path.at(element)),
            Bound::Time(parts) => Bound::Time(parts.clone().map(|part| part.at(element))),
            Bound::Pose(parts) => Bound::Pose(parts.clone().map(|part| part.at(element))),
            Bound::Point(parts) => Bound::Point(parts.clone().map(|part| part.at(element))),
            Bound::Transforms(paths) => Bound::Transforms(paths.clone()),
            Bound::Samples(path, primitive) => Bound::Samples(path.at(element), *primitive),
        }
    }

    fn plain(&self) -> &BoundPath {
        match self {
            Bound::Plain(path) => path,
            _ => unreachable!("only times and poses bind to several numbers"),
        }
    }
}

/// What the map's rules share across channels during one replay.
#[derive(Debug, Clone, Default)]
pub struct MapState {
    /// The latest speaking decision of each node.
    speaking: Vec<bool>,
    /// Every transform received on the map's tf topics.
    tf: TfTree,
    /// The child frames of the latest tf message, in its order, and the latest reference frame:
    /// the next message most likely names the same ([`TfTree::frame_hinted`]).
    tf_children: Vec<FrameId>,
    tf_reference: Option<FrameId>,
    /// The rig ids the map's links have named so far, with the roster id of each one's person.
    links: Links,
    /// Counts the changes to `links`.
    links_version: u64,
}

/// Rig id → roster id, as the map's links give them during a replay.
type Links = HashMap<String, String>;

/// Whose signal a message is.
#[derive(Debug, Clone)]
enum Participant {
    None,
    /// Captured from the topic name: the node.
    Captured(usize),
    /// Captured from the topic name, a rig's id not in the roster: a link may name its person.
    /// The node it resolved to is kept with the links' version it holds for, so a message
    /// costs no lookup until a link changes.
    Linked {
        id: String,
        resolved: Cell<Option<(u64, usize)>>,
    },
    Field(BoundPath),
}

/// An event, with its time when the map takes it from a field (else the message's log time).
pub type TimedEvent = (Option<LogTime>, EventKind);

/// Raw samples of one message, as its field holds them.
#[derive(Debug, Clone, PartialEq)]
pub enum Pcm {
    /// Bytes in the stream's sample format (`uint8[] data`).
    Bytes(Vec<u8>),
    /// Typed integers of `bits` bits (`int16[] int16_data`): full scale is 2^(bits−1).
    Integers { values: Vec<i64>, bits: u32 },
    /// Typed floats, full scale ±1.0.
    Floats(Vec<f32>),
}

/// One message's raw audio.
#[derive(Debug, Clone, PartialEq)]
pub struct RawAudio {
    pub node: usize,
    /// The time of the message from the map's `time` field (else its log time): the end of its
    /// samples.
    pub time: Option<LogTime>,
    pub pcm: Pcm,
}

/// What an info message says of a raw stream (of one participant, or of every microphone).
#[derive(Debug, Clone, PartialEq)]
pub struct StreamInfo {
    pub node: Option<usize>,
    pub sample_rate: f64,
    pub channels: f64,
    pub format: Option<String>,
}

/// What one message gave.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Mapped {
    pub events: Vec<TimedEvent>,
    /// Raw audio, for the extractor ([`crate::record::raw_audio`]), and what info messages said.
    pub audio: Vec<RawAudio>,
    pub info: Vec<StreamInfo>,
    /// Whether any rule took the message (a speaking decision makes no event of its own).
    pub used: bool,
    /// Parts of the message left out while the rest was used (a head frame of someone not on
    /// the roster, or one the tf tree does not yet connect to the common frame), to report.
    pub dropped: Vec<(DiagnosticKind, String)>,
}

impl Mapped {
    fn clear(&mut self) {
        self.events.clear();
        self.audio.clear();
        self.info.clear();
        self.used = false;
        self.dropped.clear();
    }
}

/// A channel routed by the topic map.
pub struct MappedChannel {
    definitions: Definitions,
    /// The fields the rules read: the rest of each message is stepped over.
    needed: Needed,
    /// The leaves read straight into [`MappedChannel::slots`], when every rule's paths are
    /// single fields or a list of transforms; else each message is decoded into a tree.
    plan: Option<Plan>,
    slots: Slots,
    /// The tree of the previous message, when there is no plan: the next one reuses it.
    tree: Value,
    wire: Wire,
    rules: Vec<OwnedRule>,
    /// The log times of each rule's messages must increase (for per-participant rules: each
    /// participant's), as each contract schema's on its own channel: one topic may carry several
    /// signals (a decision and its action at one log time), told apart by `when`, and several
    /// people's audio at one log time.
    streams: Vec<Vec<Monotonic>>,
    /// The (rule, node) streams one message stepped, kept to spare an allocation per message.
    stepped: Vec<(usize, Option<usize>)>,
    /// The rules one message met, kept likewise.
    matched: Vec<Matched>,
    /// What the latest message gave, kept likewise.
    mapped: Mapped,
}

/// One rule of the map, bound to one channel's schema (the rule is cloned: a channel is built
/// once per replay, and holding no borrow of the map keeps the routing free of lifetimes).
#[derive(Clone)]
struct OwnedRule {
    rule: Rule,
    participant: Participant,
    /// Every condition must hold.
    when: Vec<(Bound, WhenTest)>,
    time: Option<Bound>,
    fields: Vec<Bound>,
    /// The list the rule's `[:]` paths go through: each element is read on its own.
    each: Option<BoundPath>,
}

impl OwnedRule {
    /// The rule for element `element` of its `[:]` list.
    fn at(&self, element: usize) -> OwnedRule {
        OwnedRule {
            rule: self.rule.clone(),
            participant: match &self.participant {
                Participant::Field(path) => Participant::Field(path.at(element)),
                other => other.clone(),
            },
            when: (self.when.iter())
                .map(|(field, test)| (field.at(element), test.clone()))
                .collect(),
            time: self.time.as_ref().map(|time| time.at(element)),
            fields: self.fields.iter().map(|field| field.at(element)).collect(),
            each: None,
        }
    }

    /// Every path the rule reads, to give each its slot: those of single fields, and the lists
    /// of transforms, whose paths are each element's; `None` when the rule reads another list (a
    /// `[:]`, an element, samples), which a [`Plan`] does not.
    fn leaf_paths_mut(&mut self) -> Option<(Vec<&mut BoundPath>, Vec<&mut TransformPaths>)> {
        if self.each.is_some() {
            return None;
        }
        let mut paths = Vec::new();
        let mut lists = Vec::new();
        if let Participant::Field(path) = &mut self.participant {
            paths.push(path);
        }
        let bounds = (self.when.iter_mut().map(|(field, _)| field))
            .chain(self.time.iter_mut())
            .chain(self.fields.iter_mut());
        for bound in bounds {
            match bound {
                Bound::Transforms(list) => lists.push(&mut **list),
                bound => paths.extend(bound.leaf_paths_mut()?),
            }
        }
        let names_an_element = |path: &BoundPath| path.steps.iter().any(|step| step.1.is_some());
        let in_lists =
            (lists.iter()).flat_map(|list| std::iter::once(&list.list).chain(list.element_paths()));
        if paths
            .iter()
            .map(|path| &**path)
            .chain(in_lists)
            .any(names_an_element)
        {
            return None;
        }
        Some((paths, lists))
    }

    /// Whether the message (or element) meets every condition.
    fn meets(&self, message: Message) -> Result<bool, DecodeError> {
        for (field, test) in &self.when {
            if !test.holds(&*field.plain().get(message)?) {
                return Ok(false);
            }
        }
        Ok(true)
    }

    /// The node whose signal the message is, for a per-participant rule.
    fn node(
        &self,
        message: Message,
        session: &SessionInfo,
        map: &TopicMap,
        state: &MapState,
    ) -> Result<Option<usize>, DecodeError> {
        match &self.participant {
            Participant::None => Ok(None),
            Participant::Captured(node) => Ok(Some(*node)),
            Participant::Linked { id, resolved } => match resolved.get() {
                Some((version, node)) if version == state.links_version => Ok(Some(node)),
                _ => {
                    let node = resolve(session, map, &state.links, id)?;
                    resolved.set(Some((state.links_version, node)));
                    Ok(Some(node))
                }
            },
            Participant::Field(path) => {
                resolve(session, map, &state.links, path.text(message)?).map(Some)
            }
        }
    }
}

/// A channel's schema record and message encoding, as routing knows them.
pub struct ChannelSchema<'a> {
    pub name: &'a str,
    pub encoding: &'a str,
    pub data: &'a [u8],
    pub message_encoding: &'a str,
}

impl MappedChannel {
    /// The rules of `map` for `topic`, bound to its schema; `None` when no rule names the topic.
    pub fn build(
        map: &TopicMap,
        topic: &str,
        schema: ChannelSchema,
        session: Option<&SessionInfo>,
    ) -> Option<Result<MappedChannel, String>> {
        let rules: Vec<&Rule> = map
            .rules
            .iter()
            .filter(|rule| rule.topic_match(topic) != TopicMatch::No)
            .collect();
        if rules.is_empty() {
            return None;
        }
        Some(Self::bind(map, &rules, topic, schema, session))
    }

    fn bind(
        map: &TopicMap,
        rules: &[&Rule],
        topic: &str,
        schema: ChannelSchema,
        session: Option<&SessionInfo>,
    ) -> Result<MappedChannel, String> {
        let ChannelSchema {
            name: schema_name,
            encoding: schema_encoding,
            data: schema_data,
            message_encoding,
        } = schema;
        let Some((dialect, wire)) =
            crate::record::topic_map::mapped_encoding(schema_encoding, message_encoding)
        else {
            return Err(format!(
                "schema encoding {schema_encoding:?} with message encoding {message_encoding:?} \
                 is not read through a map"
            ));
        };
        let definitions = Definitions::parse(schema_name, schema_data, dialect)?;
        let mut bound = Vec::new();
        for rule in rules {
            let participant = match (rule.topic_match(topic), &rule.participant) {
                (TopicMatch::Participant(id), _) => {
                    let id = map.roster_id(id);
                    let node = session.and_then(|session| session.node_index(id));
                    match node {
                        Some(node) => Participant::Captured(node),
                        // Not on the roster when the channel was routed; a link may name its
                        // person since.
                        None => Participant::Linked {
                            id: id.to_string(),
                            resolved: Cell::new(None),
                        },
                    }
                }
                (_, Some(field)) => Participant::Field(
                    bind_path(&definitions, &field.path, Leaf::Text)?
                        .plain()
                        .clone(),
                ),
                _ => Participant::None,
            };
            let paths = rule.paths();
            let mut fields = Vec::new();
            for (path, leaf) in &paths {
                fields.push(bind_path(&definitions, &path.path, *leaf)?);
            }
            // `paths` lists the participant, `when` and `time` fields first, then the signal's.
            let mut fields = fields.into_iter();
            if rule.participant.is_some() {
                fields.next();
            }
            let when = (rule.when.iter())
                .map(|when| (fields.next().expect("bound"), when.test.clone()))
                .collect::<Vec<_>>();
            let time = match rule.time_at_root() {
                Some(_) => fields.next(),
                None => None,
            };
            let rest: Vec<Bound> = fields.collect();
            let each = each_list(&participant, &when, &time, &rest, rule)?;
            bound.push(OwnedRule {
                rule: (*rule).clone(),
                participant,
                when,
                time,
                fields: rest,
                each,
            });
        }
        bound.sort_by_key(|rule| rule.rule.signal);
        let mut needed = Needed::none(&definitions);
        for rule in &bound {
            if let Participant::Field(path) = &rule.participant {
                path.mark(&definitions, 0, &mut needed);
            }
            let bounds = (rule.when.iter().map(|(field, _)| field))
                .chain(&rule.time)
                .chain(&rule.fields);
            for leaf in bounds {
                leaf.mark(&definitions, &mut needed);
            }
        }
        let plan = match wire {
            Wire::Json => None,
            Wire::Cdr | Wire::Ros1 => plan(&definitions, &mut bound),
        };
        Ok(MappedChannel {
            needed,
            plan,
            slots: Slots::default(),
            tree: Value::Null,
            definitions,
            wire,
            streams: vec![Vec::new(); bound.len()],
            stepped: Vec::with_capacity(bound.len()),
            matched: Vec::with_capacity(bound.len()),
            mapped: Mapped::default(),
            rules: bound,
        })
    }

    /// The events of one payload at `log_time`, read as `reading` says, or the diagnostic that
    /// skips the message. A message that meets no rule's `when` gives none and is not used.
    /// What it gave stays in the channel until the next message: take its events from there.
    pub fn decode(
        &mut self,
        payload: &[u8],
        log_time: LogTime,
        reading: Reading,
        session: &SessionInfo,
        map: &TopicMap,
        state: &mut MapState,
    ) -> Result<&mut Mapped, (DiagnosticKind, String)> {
        let MappedChannel {
            definitions,
            needed,
            plan,
            slots,
            tree,
            wire,
            rules,
            streams,
            stepped,
            matched,
            mapped,
        } = self;
        let bad_payload = |problem: String| {
            let type_name = &definitions.root().name;
            DecodeError::BadPayload(format!("{type_name}: {problem}")).diagnostic(session)
        };
        let message = match plan {
            Some(plan) => {
                plan.decode(definitions, *wire, payload, slots)
                    .map_err(bad_payload)?;
                Message::Slots {
                    leaves: slots.leaves(),
                    read: slots,
                }
            }
            None => {
                ros_wire::decode_needed_into(definitions, *wire, payload, needed, tree)
                    .map_err(bad_payload)?;
                Message::Tree(tree)
            }
        };
        let diagnostic = |error: DecodeError| error.diagnostic(session);
        matched.clear();
        stepped.clear();
        for (index, rule) in rules.iter().enumerate() {
            let count = match &rule.each {
                None => 1,
                Some(list) => match &*list.get(message).map_err(diagnostic)? {
                    Value::List(elements) => elements.len(),
                    Value::Bytes(bytes) => bytes.len(),
                    _ => return Err(diagnostic(bad("a [:] field holds no list"))),
                },
            };
            for position in 0..count {
                let at_element;
                let (rule, element) = match rule.each {
                    None => (rule, None),
                    Some(_) => {
                        at_element = rule.at(position);
                        (&at_element, Some(position))
                    }
                };
                if !rule.meets(message).map_err(diagnostic)? {
                    continue;
                }
                let node = rule
                    .node(message, session, map, state)
                    .map_err(diagnostic)?;
                // One message is one step of each stream, whatever number of its elements
                // the stream takes.
                if !stepped.contains(&(index, node)) {
                    stepped.push((index, node));
                    let streams = &mut streams[index];
                    let slot = node.unwrap_or(0);
                    if streams.len() <= slot {
                        streams.resize(slot + 1, Monotonic::default());
                    }
                    let step = streams[slot].step(log_time, reading);
                    // A step forward, the common case, builds no name of the stream.
                    if !matches!(step, Step::Forward) {
                        let signal = rule.rule.signal.table();
                        match node {
                            Some(node) => step.check(format_args!(
                                "[{signal}] of {} on this channel",
                                session.participants[node]
                            ))?,
                            None => step.check(format_args!("[{signal}] on this channel"))?,
                        }
                    }
                }
                matched.push((index, node, element));
            }
        }
        mapped.clear();
        events(rules, message, matched, session, map, state, mapped).map_err(diagnostic)?;
        for &(index, node) in stepped.iter() {
            streams[index][node.unwrap_or(0)].accept(log_time, reading);
        }
        mapped.used = !matched.is_empty();
        Ok(mapped)
    }
}

/// The events, raw audio and stream information of the rules `matched` in `message`, into
/// `mapped`.
#[allow(clippy::too_many_arguments)]
fn events(
    rules: &[OwnedRule],
    message: Message,
    matched: &[Matched],
    session: &SessionInfo,
    map: &TopicMap,
    state: &mut MapState,
    mapped: &mut Mapped,
) -> Result<(), DecodeError> {
    if state.speaking.len() != session.group_size() {
        state.speaking = vec![false; session.group_size()];
    }
    for &(index, node, element) in matched {
        let at_element;
        let rule = match element {
            None => &rules[index],
            Some(element) => {
                at_element = rules[index].at(element);
                &at_element
            }
        };
        let time = match &rule.time {
            Some(Bound::Time([seconds, nanoseconds])) => Some(stamp(
                seconds.number(message)?,
                nanoseconds.number(message)?,
            )?),
            _ => None,
        };
        let whose = node;
        let node = || node.expect("per-participant rules have a participant (checked by the map)");
        let event = match (&rule.rule.fields, rule.fields.as_slice()) {
            (RuleFields::Link(_), [field]) => {
                // An empty id unlinks nothing: the person has no voice or face right now,
                // and the ids they had still name them.
                let rig = field.plain().text(message)?;
                if !rig.is_empty() {
                    let person = &session.participants[node()];
                    if state.links.get(rig) != Some(person) {
                        state.links.insert(rig.to_string(), person.clone());
                        state.links_version += 1;
                    }
                }
                continue;
            }
            (RuleFields::Audio(_), [Bound::Samples(path, primitive)]) => {
                let pcm = match (&*path.get(message)?, primitive) {
                    (Value::Bytes(bytes), Primitive::UInt8) => Pcm::Bytes(bytes.clone()),
                    (Value::Bytes(bytes), _) => Pcm::Integers {
                        values: bytes.iter().map(|&b| i64::from(b as i8)).collect(),
                        bits: 8,
                    },
                    (Value::List(elements), Primitive::Float32 | Primitive::Float64) => {
                        let mut floats = Vec::with_capacity(elements.len());
                        for element in elements {
                            let sample = element
                                .as_f64()
                                .ok_or_else(|| bad("a sample is not a number"))?;
                            floats.push(finite("a sample", sample)? as f32);
                        }
                        Pcm::Floats(floats)
                    }
                    (Value::List(elements), primitive) => {
                        let bits = 8 * primitive.size() as u32;
                        let mut values = Vec::with_capacity(elements.len());
                        for element in elements {
                            values.push(match element {
                                Value::Int(v) => *v,
                                _ => return Err(bad("a sample is not an integer")),
                            });
                        }
                        Pcm::Integers { values, bits }
                    }
                    _ => return Err(bad("the samples field holds no sequence")),
                };
                mapped.audio.push(RawAudio {
                    node: node(),
                    time,
                    pcm,
                });
                continue;
            }
            (RuleFields::AudioInfo { .. }, [rate, channels, format @ ..]) => {
                let format = match format {
                    [field] => Some(field.plain().text(message)?.to_string()),
                    _ => None,
                };
                mapped.info.push(StreamInfo {
                    node: whose,
                    sample_rate: rate.plain().number(message)?,
                    channels: channels.plain().number(message)?,
                    format,
                });
                continue;
            }
            (RuleFields::Speaking(_), [field]) => {
                let speaking = match *field.plain().get(message)? {
                    Value::Bool(speaking) => speaking,
                    _ => return Err(bad("a bool field holds no bool")),
                };
                state.speaking[node()] = speaking;
                continue;
            }
            (RuleFields::Energy { unit, pitch, .. }, [energy, rest @ ..]) => {
                let raw = finite("energy", energy.plain().number(message)?)?;
                let energy = match unit {
                    EnergyUnit::Dbfs => raw,
                    EnergyUnit::LinearRms if raw < 0.0 => {
                        return Err(bad(&format!("linear RMS {raw} is negative")))
                    }
                    EnergyUnit::LinearRms => (20.0 * raw.log10()).max(ENERGY_FLOOR_DBFS),
                };
                let pitch = match (pitch, rest) {
                    (Some((_, scale)), [field]) => {
                        let raw = field.plain().number(message)?;
                        // A rig's float field cannot be null: 0 (or NaN, or below) is unvoiced.
                        if raw.is_nan() || raw <= 0.0 {
                            None
                        } else {
                            Some(finite("pitch", raw * scale)?)
                        }
                    }
                    _ => None,
                };
                plausible::audio(energy, pitch).map_err(DecodeError::BadPayload)?;
                EventKind::Audio(AudioFrame {
                    participant: node(),
                    energy,
                    pitch,
                    speaking: state.speaking[node()],
                })
            }
            (RuleFields::HeadPose(_), [Bound::Pose(parts)]) => {
                let mut numbers = [0.0; 7];
                for (number, path) in numbers.iter_mut().zip(parts) {
                    *number = finite("pose", path.number(message)?)?;
                }
                let orientation = [numbers[3], numbers[4], numbers[5], numbers[6]];
                if orientation.iter().any(|c| !(-1.0..=1.0).contains(c)) {
                    return Err(bad("an orientation component is outside [-1, 1]"));
                }
                if orientation.iter().map(|c| c * c).sum::<f64>() < 1e-12 {
                    return Err(bad("the orientation is the zero quaternion"));
                }
                let position = [numbers[0], numbers[1], numbers[2]];
                plausible::position(position).map_err(DecodeError::BadPayload)?;
                EventKind::HeadPoses(vec![HeadPose {
                    participant: node(),
                    position,
                    orientation,
                }])
            }
            (
                RuleFields::HeadAngles {
                    unit, order, roll, ..
                },
                [Bound::Point(point), yaw, pitch, rest @ ..],
            ) => {
                let mut position = [0.0; 3];
                for (number, path) in position.iter_mut().zip(point) {
                    *number = finite("position", path.number(message)?)?;
                }
                let angle = |field: &Bound| -> Result<f64, DecodeError> {
                    Ok(unit.to_radians(finite("angle", field.plain().number(message)?)?))
                };
                plausible::position(position).map_err(DecodeError::BadPayload)?;
                let (yaw, pitch) = (angle(yaw)?, angle(pitch)?);
                let roll = match (roll, rest) {
                    (Some(_), [field]) => angle(field)?,
                    _ => 0.0,
                };
                EventKind::HeadPoses(vec![HeadPose {
                    participant: node(),
                    position,
                    orientation: angles::quaternion(*order, yaw, pitch, roll),
                }])
            }
            (
                RuleFields::HeadFrames {
                    frame, relative_to, ..
                },
                [Bound::Transforms(paths)],
            ) => {
                let heads = tf_heads(
                    message,
                    paths,
                    frame,
                    session,
                    map,
                    state,
                    &mut mapped.dropped,
                )?;
                let reference = state.tf.frame_hinted(relative_to, state.tf_reference);
                state.tf_reference = Some(reference);
                for (node, child, time) in heads {
                    let placed = (state.tf.pose(child, reference))
                        .map_err(|unposed| {
                            format!("{unposed} {relative_to:?} by the transforms received so far")
                        })
                        .and_then(|pose| match plausible::position(pose.translation) {
                            Ok(()) => Ok(pose),
                            Err(problem) => Err(format!("in {relative_to:?}: {problem}")),
                        });
                    match placed {
                        Ok(pose) => mapped.events.push((
                            time,
                            EventKind::HeadPoses(vec![HeadPose {
                                participant: node,
                                position: pose.translation,
                                orientation: pose.rotation,
                            }]),
                        )),
                        Err(problem) => mapped.dropped.push((
                            DiagnosticKind::BadPayload,
                            format!(
                                "frame {:?} {problem}; that head is skipped",
                                state.tf.name(child)
                            ),
                        )),
                    }
                }
                continue;
            }
            (RuleFields::RobotGaze(_), [field]) => {
                let id = field.plain().text(message)?;
                // An empty id is nobody, as ROS4HRI's empty gaze sender is the robot.
                let target = match id {
                    "" => None,
                    id => Some(resolve(session, map, &state.links, id)?),
                };
                EventKind::RobotGaze { target }
            }
            (RuleFields::DecisionPoint { values, .. }, [field]) => {
                let text = field.plain().text(message)?;
                let reason = match values.get(text) {
                    Some(reason) => *reason,
                    None => match text {
                        "robot_turn" => DecisionReason::RobotTurn,
                        "participant_turn" => DecisionReason::ParticipantTurn,
                        _ => return Err(not_mapped("decision_point", text, values.keys())),
                    },
                };
                EventKind::DecisionPoint { reason }
            }
            (RuleFields::RobotAction { values, .. }, [who, what, utterance @ ..]) => {
                let who = match who.plain().text(message)? {
                    "group" => Addressee::Group,
                    id => Addressee::Participant(resolve(session, map, &state.links, id)?),
                };
                let name = what.plain().text(message)?;
                let what = match values.get(name) {
                    Some(action) => *action,
                    None => ActionKind::from_name(name)
                        .ok_or_else(|| not_mapped("robot_action", name, values.keys()))?,
                };
                let utterance = match utterance {
                    [field] => Some(field.plain().text(message)?.to_string())
                        .filter(|text| !text.is_empty()),
                    _ => None,
                };
                EventKind::RobotAction(RobotAction {
                    who,
                    what,
                    utterance,
                })
            }
            (RuleFields::TopicStart(_), [field]) => EventKind::Topic {
                index: 0,
                question: field.plain().text(message)?.to_string(),
            },
            _ => unreachable!("a rule binds the fields its signal reads"),
        };
        mapped.events.push((time, event));
    }
    Ok(())
}

/// The (parent, child) frames of the transforms `bound` reaches in `value` (none when it
/// reaches no list of transforms).
pub fn frame_links<'v>(bound: &Bound, value: &'v Value) -> Vec<(&'v str, &'v str)> {
    let Bound::Transforms(paths) = bound else {
        return Vec::new();
    };
    match paths.list.get(Message::Tree(value)) {
        Ok(Cow::Borrowed(Value::List(elements))) => elements
            .iter()
            .filter_map(|element| {
                Some((
                    paths.parent.text(Message::Tree(element)).ok()?,
                    paths.child.text(Message::Tree(element)).ok()?,
                ))
            })
            .collect(),
        _ => Vec::new(),
    }
}

/// The child frames of the transforms `bound` reaches in `value` (none when it reaches no list
/// of transforms).
pub fn child_frames<'v>(bound: &Bound, value: &'v Value) -> Vec<&'v str> {
    let Bound::Transforms(paths) = bound else {
        return Vec::new();
    };
    match paths.list.get(Message::Tree(value)) {
        Ok(Cow::Borrowed(Value::List(elements))) => elements
            .iter()
            .filter_map(|element| paths.child.text(Message::Tree(element)).ok())
            .collect(),
        _ => Vec::new(),
    }
}

/// The transforms of one message, into the tf tree; then the heads they moved: each head's
/// node, frame and time (its transform's stamp, when the map reads stamps), once per message
/// (its last transform counts, as it does in the tree). Kept out of [`events`], where inlined
/// it cost the messages of every other rule some instructions each.
#[inline(never)]
fn tf_heads(
    message: Message,
    paths: &TransformPaths,
    frame: &TopicPattern,
    session: &SessionInfo,
    map: &TopicMap,
    state: &mut MapState,
    dropped: &mut Vec<(DiagnosticKind, String)>,
) -> Result<Vec<(usize, FrameId, Option<LogTime>)>, DecodeError> {
    // Every transform is read before the tree changes, so a bad one costs the message whole.
    let mut read = Vec::new();
    for element in paths.elements(message)? {
        let parent = paths.parent.text(element)?;
        let child = paths.child.text(element)?;
        let mut numbers = [0.0; 7];
        for (number, path) in numbers.iter_mut().zip(&paths.numbers) {
            *number = finite("a transform", path.number(element)?)?;
        }
        let [x, y, z, qx, qy, qz, qw] = numbers;
        let transform = Transform::new([x, y, z], [qx, qy, qz, qw]).ok_or_else(|| {
            bad(&format!(
                "the transform of {child:?} has the zero quaternion, no rotation"
            ))
        })?;
        let time = match &paths.stamp {
            Some([seconds, nanoseconds]) => Some(stamp(
                seconds.number(element)?,
                nanoseconds.number(element)?,
            )?),
            None => None,
        };
        read.push((parent, child, transform, time));
    }
    let mut heads: Vec<(usize, FrameId, Option<LogTime>)> = Vec::new();
    for (position, (parent, child, transform, time)) in read.into_iter().enumerate() {
        let hint = state.tf_children.get(position).copied();
        let frame_id = state.tf.insert_hinted(parent, child, hint, transform);
        match state.tf_children.get_mut(position) {
            Some(kept) => *kept = frame_id,
            None => state.tf_children.push(frame_id),
        }
        let TopicMatch::Participant(id) = frame.matches(child.trim_start_matches('/')) else {
            continue;
        };
        match resolve(session, map, &state.links, id) {
            Ok(node) => {
                heads.retain(|(known, ..)| *known != node);
                heads.push((node, frame_id, time));
            }
            Err(_) => dropped.push((
                DiagnosticKind::UnknownParticipant,
                format!(
                    "frame {child:?} is the head of {:?}, who is not in the roster ({}); that \
                     head is skipped",
                    map.roster_id(id),
                    session.participants.join(", ")
                ),
            )),
        }
    }
    Ok(heads)
}

/// The node of a rig's id: through the map's aliases, then the links received so far.
fn resolve(
    session: &SessionInfo,
    map: &TopicMap,
    links: &Links,
    id: &str,
) -> Result<usize, DecodeError> {
    let id = map.roster_id(id);
    session
        .node_index(id)
        .or_else(|| links.get(id).and_then(|person| session.node_index(person)))
        .ok_or_else(|| DecodeError::UnknownParticipant(id.to_string()))
}

fn finite(what: &str, number: f64) -> Result<f64, DecodeError> {
    if number.is_finite() {
        Ok(number)
    } else {
        Err(DecodeError::NonFinite(format!("{what} is {number}")))
    }
}

fn not_mapped<'a>(table: &str, text: &str, known: impl Iterator<Item = &'a String>) -> DecodeError {
    let known: Vec<&str> = known.map(String::as_str).collect();
    DecodeError::BadPayload(format!(
        "{text:?} is neither a contract name nor in the map's [{table}] values ({})",
        if known.is_empty() {
            "none".into()
        } else {
            known.join(", ")
        }
    ))
}

/// A `Time` as nanoseconds of log time.
fn stamp(seconds: f64, nanoseconds: f64) -> Result<LogTime, DecodeError> {
    let after_1970 = seconds >= 0.0 && (0.0..1e9).contains(&nanoseconds);
    let time = (seconds as u64)
        .checked_mul(1_000_000_000)
        .and_then(|time| time.checked_add(nanoseconds as u64));
    match time {
        Some(time) if after_1970 => Ok(time),
        _ => Err(bad(&format!(
            "the stamp {seconds} s {nanoseconds} ns is not a time from 1970 to 2554"
        ))),
    }
}

/// A rule a message met: the rule's index, its node, and, for a rule read element by element,
/// the element.
type Matched = (usize, Option<usize>, Option<usize>);

/// The list a rule's `[:]` paths go through; every `[:]` of a rule must be the same list.
fn each_list(
    participant: &Participant,
    when: &[(Bound, WhenTest)],
    time: &Option<Bound>,
    fields: &[Bound],
    rule: &Rule,
) -> Result<Option<BoundPath>, String> {
    let mut paths: Vec<&BoundPath> = Vec::new();
    if let Participant::Field(path) = participant {
        paths.push(path);
    }
    paths.extend(when.iter().flat_map(|(field, _)| field.paths()));
    paths.extend(time.iter().flat_map(Bound::paths));
    paths.extend(fields.iter().flat_map(Bound::paths));
    let mut lists = paths.into_iter().filter_map(BoundPath::each_list);
    let Some(list) = lists.next() else {
        return Ok(None);
    };
    if lists.any(|other| other != list) {
        return Err(format!(
            "[{}] (line {}): its [:] paths go through different lists; a rule reads the \
             elements of one list",
            rule.signal.table(),
            rule.line
        ));
    }
    Ok(Some(list))
}

/// The plan that reads every path of `rules` into a slot (paths that name one field share its
/// slot), giving each path its slot; `None` when a rule reads a list other than transforms, or
/// the rules read transforms from two lists.
fn plan(definitions: &Definitions, rules: &mut [OwnedRule]) -> Option<Plan> {
    let mut paths = Vec::new();
    let mut lists = Vec::new();
    for rule in rules.iter_mut() {
        let (single, transforms) = rule.leaf_paths_mut()?;
        paths.extend(single);
        lists.extend(transforms);
    }
    let leaves = give_slots(paths);
    let Some(list) = lists.first().map(|first| first.list.fields()) else {
        return Plan::compile(definitions, &leaves, None);
    };
    if lists.iter().any(|other| other.list.fields() != list) {
        return None;
    }
    let element_paths = (lists.iter_mut())
        .flat_map(|list| list.element_paths_mut())
        .collect();
    let element_leaves = give_slots(element_paths);
    let list = ListLeaves {
        list: &list,
        leaves: &element_leaves,
    };
    Plan::compile(definitions, &leaves, Some(list))
}

/// Gives each of `paths` the slot of the field it names (paths that name one field share its
/// slot); the field indices of each slot's field.
fn give_slots(paths: Vec<&mut BoundPath>) -> Vec<Vec<usize>> {
    let mut leaves: Vec<Vec<usize>> = Vec::new();
    for path in paths {
        let fields = path.fields();
        let slot = match leaves.iter().position(|leaf| *leaf == fields) {
            Some(slot) => slot,
            None => {
                leaves.push(fields);
                leaves.len() - 1
            }
        };
        path.slot = Some(slot);
    }
    leaves
}

impl WhenTest {
    /// Whether a decoded field passes the test.
    fn holds(&self, value: &Value) -> bool {
        match self {
            WhenTest::Equals(wanted) => equal(value, wanted),
            WhenTest::In(wanted) => wanted.iter().any(|wanted| equal(value, wanted)),
        }
    }
}

/// Whether a decoded field equals the map's `when` value.
fn equal(value: &Value, wanted: &toml::Value) -> bool {
    match (value, wanted) {
        (Value::String(text), toml::Value::String(wanted)) => text == wanted,
        (Value::Bool(flag), toml::Value::Boolean(wanted)) => flag == wanted,
        (Value::Int(number), toml::Value::Integer(wanted)) => number == wanted,
        (Value::UInt(number), toml::Value::Integer(wanted)) => {
            i64::try_from(*number).is_ok_and(|number| number == *wanted)
        }
        (Value::Float(number), toml::Value::Float(wanted)) => number == wanted,
        // A number is a number: `equals = 42.0` holds for an int32 42, `equals = 1` for a
        // float32 1.0.
        (Value::Int(number), toml::Value::Float(wanted)) => same_number((*number).into(), *wanted),
        (Value::UInt(number), toml::Value::Float(wanted)) => same_number((*number).into(), *wanted),
        (Value::Float(number), toml::Value::Integer(wanted)) => {
            same_number((*wanted).into(), *number)
        }
        _ => false,
    }
}

/// Whether an integer and a float are the same number, exactly (an integer beyond 2^53 is not
/// taken for the float it would round to).
fn same_number(integer: i128, float: f64) -> bool {
    float.fract() == 0.0 && float.abs() < 2f64.powi(100) && float as i128 == integer
}

#[cfg(test)]
mod tests {
    use super::super::ros_definitions::Dialect;
    use super::*;

    const MAP: &str = r#"[session]
id = "s"
participants = ["ann", "bo"]

[energy]
topic = "/audio"
participant = ".who"
when = { field = ".kind", equals = "frame" }
field = ".db"
"#;

    /// `string who`, `string kind`, `float64 db` in little-endian CDR, laid out by hand: each
    /// string a u32 length counting its NUL, the float64 at a body offset that is a multiple of 8.
    fn payload(who: &str, kind: &str, db: f64) -> Vec<u8> {
        let mut body = Vec::new();
        for text in [who, kind] {
            while body.len() % 4 != 0 {
                body.push(0);
            }
            body.extend((text.len() as u32 + 1).to_le_bytes());
            body.extend(text.as_bytes());
            body.push(0);
        }
        while body.len() % 8 != 0 {
            body.push(0);
        }
        body.extend(db.to_le_bytes());
        let mut bytes = vec![0, 1, 0, 0];
        bytes.extend(body);
        bytes
    }

    #[test]
    fn a_participant_field_and_a_condition_pick_the_events() {
        let map = TopicMap::parse("m.toml", MAP).unwrap();
        let schema = ChannelSchema {
            name: "rig/Audio",
            encoding: "ros2msg",
            data: b"string who\nstring kind\nfloat64 db\n",
            message_encoding: "cdr",
        };
        let session = map.session.clone();
        let mut channel = MappedChannel::build(&map, "/audio", schema, Some(&session))
            .expect("the map names /audio")
            .unwrap();
        let mut state = MapState::default();
        let mut decode = |payload: Vec<u8>, time: u64| {
            let decoded = channel.decode(
                &payload,
                time,
                Reading::FileOrder,
                &session,
                &map,
                &mut state,
            );
            decoded.map(|mapped| mapped.clone())
        };
        let frame = AudioFrame {
            participant: 1,
            energy: -30.5,
            pitch: None,
            speaking: false,
        };
        assert_eq!(
            decode(payload("bo", "frame", -30.5), 1).unwrap(),
            Mapped {
                events: vec![(None, EventKind::Audio(frame))],
                audio: Vec::new(),
                info: Vec::new(),
                used: true,
                dropped: Vec::new()
            }
        );
        let noise = decode(payload("bo", "noise", -30.5), 2).unwrap();
        assert_eq!((noise.events.len(), noise.used), (0, false));
        let (kind, _) = decode(payload("zed", "frame", -30.5), 3).unwrap_err();
        assert_eq!(kind, DiagnosticKind::UnknownParticipant);
        // A skipped message does not take its log time; another person's may share it.
        let ann = decode(payload("ann", "frame", -20.0), 3).unwrap();
        assert!(matches!(
            ann.events[0].1,
            EventKind::Audio(AudioFrame { participant: 0, .. })
        ));
        assert_eq!(
            decode(payload("bo", "frame", -20.0), 3)
                .unwrap()
                .events
                .len(),
            1
        );
        let (kind, _) = decode(payload("bo", "frame", -20.0), 3).unwrap_err();
        assert_eq!(
            kind,
            DiagnosticKind::DuplicateTimestamp,
            "bo's log time 3 was taken"
        );
        let (kind, _) = decode(payload("ann", "frame", f64::NAN), 4).unwrap_err();
        assert_eq!(kind, DiagnosticKind::NonFiniteNumber);
        // Finite, but no voice's: the features' sums of squares would overflow.
        let (kind, detail) = decode(payload("ann", "frame", 1e200), 5).unwrap_err();
        assert_eq!(kind, DiagnosticKind::BadPayload);
        assert!(detail.contains("energy 1e200 dBFS is beyond"), "{detail}");
    }

    #[test]
    fn a_when_value_is_a_number_whether_written_as_an_integer_or_a_float() {
        use toml::Value as Map;
        let cases = [
            (Value::Int(42), Map::Float(42.0), true),
            (Value::Int(42), Map::Float(42.5), false),
            (Value::UInt(7), Map::Float(7.0), true),
            (Value::Float(1.0), Map::Integer(1), true),
            (Value::Float(1.5), Map::Integer(1), false),
            // 2^63 - 1 is no f64; the nearest, 2^63, is another number.
            (
                Value::Int(i64::MAX),
                Map::Float(9_223_372_036_854_775_808.0),
                false,
            ),
            (Value::Int(-3), Map::Integer(-3), true),
            (Value::String("5".into()), Map::Integer(5), false),
            (Value::Bool(true), Map::Boolean(true), true),
        ];
        for (value, wanted, expected) in cases {
            assert_eq!(equal(&value, &wanted), expected, "{value:?} = {wanted:?}");
        }
    }

    /// ROS wire formats keep `uint8` and `int8` arrays as bytes; an element of one is still a
    /// number, signed as its type says (0xff: 255 in `uint8`, -1 in `int8`).
    #[test]
    fn an_element_of_a_byte_array_is_a_number_of_its_type() {
        let map = TopicMap::parse(
            "m.toml",
            "[session]\nid = \"s\"\nparticipants = [\"ann\", \"bo\"]\n[decision_point]\n\
             topic = \"/events\"\nwhen = [{ field = \".u[3]\", equals = 255 }, \
             { field = \".i[3]\", equals = -1 }, { field = \".tail[1]\", equals = 7 }]\n\
             field = \".reason\"\n",
        )
        .unwrap();
        let schema = ChannelSchema {
            name: "rig/Event",
            encoding: "ros2msg",
            data: b"uint8[4] u\nint8[4] i\nuint8[] tail\nstring reason\n",
            message_encoding: "cdr",
        };
        let session = map.session.clone();
        let mut channel = MappedChannel::build(&map, "/events", schema, Some(&session))
            .expect("the map names /events")
            .unwrap();
        let mut state = MapState::default();
        // Little-endian CDR by hand: the two arrays, the sequence's u32 count and bytes, the
        // string's u32 length (with its NUL) at the next multiple of 4.
        let payload = |last: u8, tail: [u8; 2]| {
            let mut bytes = vec![0, 1, 0, 0, 0, 1, 2, last, 0, 1, 2, last];
            bytes.extend(2u32.to_le_bytes());
            bytes.extend(tail);
            bytes.extend([0, 0]);
            bytes.extend(11u32.to_le_bytes());
            bytes.extend(b"robot_turn\0");
            bytes
        };
        let mut events = |payload: Vec<u8>, time: u64| {
            let decoded = channel.decode(
                &payload,
                time,
                Reading::FileOrder,
                &session,
                &map,
                &mut state,
            );
            decoded.map(|mapped| mapped.events.clone())
        };
        assert_eq!(
            events(payload(0xff, [0, 7]), 1).unwrap(),
            [(
                None,
                EventKind::DecisionPoint {
                    reason: crate::model::DecisionReason::RobotTurn
                }
            )]
        );
        assert_eq!(events(payload(0xfe, [0, 7]), 2).unwrap(), []);
        assert_eq!(events(payload(0xff, [7, 0]), 3).unwrap(), []);
    }

    #[test]
    fn a_voice_is_its_person_once_a_link_names_it() {
        let map = TopicMap::parse(
            "m.toml",
            "[session]\nparticipants = [\"ann\", \"bo\"]\n[[links]]\n\
             topic = \"/persons/{participant}/voice_id\"\nfield = \".data\"\n[speaking]\n\
             topic = \"/voices/{participant}/speaking\"\nfield = \".data\"\n[energy]\n\
             topic = \"/voices/{participant}/features\"\nfield = \".rms\"\n",
        )
        .unwrap();
        let session = map.session.clone();
        let channel = |topic: &str, name: &'static str, text: &'static str| {
            let schema = ChannelSchema {
                name,
                encoding: "ros2msg",
                data: text.as_bytes(),
                message_encoding: "cdr",
            };
            MappedChannel::build(&map, topic, schema, Some(&session))
                .unwrap()
                .unwrap()
        };
        let mut voice = channel("/voices/v7/speaking", "std_msgs/Bool", "bool data\n");
        let mut link = channel("/persons/bo/voice_id", "std_msgs/String", "string data\n");
        let mut state = MapState::default();
        let speaking = [0, 1, 0, 0, 1];
        let (kind, detail) = voice
            .decode(&speaking, 1, Reading::FileOrder, &session, &map, &mut state)
            .unwrap_err();
        assert_eq!(kind, DiagnosticKind::UnknownParticipant, "{detail}");
        // "v7": a u32 length of 3 (with the NUL), then the bytes.
        let v7 = [0, 1, 0, 0, 3, 0, 0, 0, b'v', b'7', 0];
        let linked = link
            .decode(&v7, 2, Reading::FileOrder, &session, &map, &mut state)
            .unwrap();
        assert_eq!((linked.events.len(), linked.used), (0, true));
        let heard = voice
            .decode(&speaking, 3, Reading::FileOrder, &session, &map, &mut state)
            .unwrap();
        assert!(heard.used);
        assert_eq!(state.speaking, [false, true], "bo speaks");
        // The voice passes to ann: her link names it, and the next message is hers.
        let mut ann_link = channel("/persons/ann/voice_id", "std_msgs/String", "string data\n");
        ann_link
            .decode(&v7, 4, Reading::FileOrder, &session, &map, &mut state)
            .unwrap();
        let silent = [0, 1, 0, 0, 0];
        voice
            .decode(&silent, 5, Reading::FileOrder, &session, &map, &mut state)
            .unwrap();
        assert_eq!(
            state.speaking,
            [false, true],
            "ann is silent, bo's flag stays"
        );
        voice
            .decode(&speaking, 6, Reading::FileOrder, &session, &map, &mut state)
            .unwrap();
        assert_eq!(state.speaking, [true, true], "ann speaks");
    }

    #[test]
    fn a_path_through_each_element_binds_only_to_a_list_and_once() {
        let text = "Change[] log\nChange[2] pair\nstring name\n===\nMSG: rig/Change\nstring node\n";
        let definitions = Definitions::parse("rig/Log", text.as_bytes(), Dialect::Ros2).unwrap();
        let Bound::Plain(path) = bind_path(&definitions, ".log[:].node", Leaf::Text).unwrap()
        else {
            panic!()
        };
        assert_eq!(path.at(3), BoundPath::new(vec![(0, Some(3)), (0, None)]));
        assert_eq!(path.each_list(), Some(BoundPath::new(vec![(0, None)])));
        assert!(bind_path(&definitions, ".pair[:].node", Leaf::Text).is_ok());
        for (bad, expected) in [
            (".name[:]", "name is not an array"),
            (".log[:].node[:]", "one [:] in a path"),
            (".log[x].node", "an element is [N], or [:] for each"),
        ] {
            let problem = bind_path(&definitions, bad, Leaf::Text).unwrap_err();
            assert!(problem.contains(expected), "{bad}: {problem}");
        }
    }

    #[test]
    fn a_stamp_is_a_time_from_1970_until_u64_nanoseconds_end() {
        assert_eq!(stamp(12.0, 500.0), Ok(12_000_000_500));
        // u64 nanoseconds end in 2554: 18,446,744,073 s.
        assert_eq!(
            stamp(18_446_744_073.0, 709_551_615.0),
            Ok(u64::MAX),
            "the last representable time"
        );
        for (seconds, nanoseconds) in [
            (18_446_744_074.0, 0.0),
            (1e19, 0.0),
            (-1.0, 0.0),
            (1.0, 1e9),
        ] {
            assert!(
                stamp(seconds, nanoseconds).is_err(),
                "{seconds} s {nanoseconds} ns"
            );
        }
    }

    #[test]
    fn a_head_pose_takes_its_time_from_the_stamp() {
        let map = TopicMap::parse(
            "m.toml",
            "[session]\nid = \"s\"\nparticipants = [\"ann\", \"bo\"]\n[head_pose]\n\
             topic = \"/heads/{participant}\"\nfield = \".pose\"\ntime = \".header.stamp\"\n",
        )
        .unwrap();
        let definition = "std_msgs/Header header\ngeometry_msgs/Pose pose\n===\n\
            MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n===\n\
            MSG: geometry_msgs/Pose\nPoint position\nQuaternion orientation\n===\n\
            MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n===\n\
            MSG: geometry_msgs/Quaternion\nfloat64 x\nfloat64 y\nfloat64 z\nfloat64 w\n";
        let schema = ChannelSchema {
            name: "geometry_msgs/msg/PoseStamped",
            encoding: "ros2msg",
            data: definition.as_bytes(),
            message_encoding: "cdr",
        };
        let session = map.session.clone();
        let mut channel = MappedChannel::build(&map, "/heads/bo", schema, Some(&session))
            .unwrap()
            .unwrap();
        // Stamp 12 s 500 ns, frame id "" (length 1: its NUL), 3 bytes of padding to body offset
        // 16, then position (1, 2, 3) and the identity rotation.
        let mut payload = vec![0, 1, 0, 0];
        payload.extend(12i32.to_le_bytes());
        payload.extend(500u32.to_le_bytes());
        payload.extend(1u32.to_le_bytes());
        payload.extend([0, 0, 0, 0]);
        for number in [1.0f64, 2.0, 3.0, 0.0, 0.0, 0.0, 1.0] {
            payload.extend(number.to_le_bytes());
        }
        let mapped = channel
            .decode(
                &payload,
                99,
                Reading::FileOrder,
                &session,
                &map,
                &mut MapState::default(),
            )
            .unwrap();
        let head = HeadPose {
            participant: 1,
            position: [1.0, 2.0, 3.0],
            orientation: [0.0, 0.0, 0.0, 1.0],
        };
        assert_eq!(
            mapped.events,
            [(Some(12_000_000_500), EventKind::HeadPoses(vec![head]))]
        );
    }

    #[test]
    fn transforms_are_read_by_the_channels_plan_as_the_tree_reads_them() {
        let map = TopicMap::parse(
            "m.toml",
            "[session]\nid = \"s\"\nparticipants = [\"a\", \"b\"]\n[head_pose]\ntopic = \"/tf\"\n\
             frame = \"face_{participant}\"\nrelative_to = \"base\"\ntime = \".header.stamp\"\n",
        )
        .unwrap();
        let definition = "geometry_msgs/TransformStamped[] transforms\n===\n\
            MSG: geometry_msgs/TransformStamped\nstd_msgs/Header header\nstring child_frame_id\n\
            geometry_msgs/Transform transform\n===\n\
            MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n===\n\
            MSG: geometry_msgs/Transform\nVector3 translation\nQuaternion rotation\n===\n\
            MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n===\n\
            MSG: geometry_msgs/Quaternion\nfloat64 x\nfloat64 y\nfloat64 z\nfloat64 w\n";
        let session = map.session.clone();
        let channel = || {
            let schema = ChannelSchema {
                name: "tf2_msgs/msg/TFMessage",
                encoding: "ros2msg",
                data: definition.as_bytes(),
                message_encoding: "cdr",
            };
            MappedChannel::build(&map, "/tf", schema, Some(&session))
                .unwrap()
                .unwrap()
        };
        let mut planned = channel();
        assert!(planned.plan.is_some(), "the transforms are read by a plan");
        let mut tree = channel();
        tree.plan = None;
        // One transform, offsets from the end of the encapsulation header: the count (0..4),
        // stamp 5 s 250 ns (4..12), frame_id "base" (length 5 with its NUL, 12..21), 3 bytes of
        // padding, child_frame_id "face_a" (length 7, 24..35), 5 bytes of padding to 40, a
        // multiple of 8, then translation (1, 2, 3) and the identity rotation (40..96).
        for (round, little) in [(0, true), (1, false)] {
            let int = |v: u32| match little {
                true => v.to_le_bytes(),
                false => v.to_be_bytes(),
            };
            let mut payload = vec![0, u8::from(little), 0, 0];
            for v in [1, 5, 250, 5] {
                payload.extend(int(v));
            }
            payload.extend(b"base\0\0\0\0");
            payload.extend(int(7));
            payload.extend(b"face_a\0\0\0\0\0\0");
            for v in [1.0f64, 2.0, 3.0, 0.0, 0.0, 0.0, 1.0] {
                payload.extend(match little {
                    true => v.to_le_bytes(),
                    false => v.to_be_bytes(),
                });
            }
            assert_eq!(payload.len(), 4 + 96);
            let head = HeadPose {
                participant: 0,
                position: [1.0, 2.0, 3.0],
                orientation: [0.0, 0.0, 0.0, 1.0],
            };
            let expected = [(Some(5_000_000_250), EventKind::HeadPoses(vec![head]))];
            for channel in [&mut planned, &mut tree] {
                let time = 100 * round + 1;
                let mut state = MapState::default();
                let mut decode = |payload: &[u8], time| {
                    (channel.decode(
                        payload,
                        time,
                        Reading::FileOrder,
                        &session,
                        &map,
                        &mut state,
                    ))
                    .map(|mapped| mapped.events.clone())
                };
                assert_eq!(decode(&payload, time).unwrap(), expected);
                // Cut in rotation.w (payload bytes 92..100), the same error either way.
                assert_eq!(
                    decode(&payload[..96], time + 10).unwrap_err(),
                    (
                        DiagnosticKind::BadPayload,
                        "tf2_msgs/TFMessage: transforms: transform: rotation: w: the payload \
                         ends at byte 96 where 8 more bytes are needed at byte 92; message \
                         skipped"
                            .to_string()
                    )
                );
            }
        }
    }

    #[test]
    fn paths_reach_elements_times_and_poses_only_where_the_schema_has_them() {
        let text = "rig/P[] ps\nfloat32[2] pair\ntime t\n===\nMSG: rig/P\nfloat32 x\n";
        let definitions = Definitions::parse("rig/A", text.as_bytes(), Dialect::Ros1).unwrap();
        let element = bind_path(&definitions, ".ps[1].x", Leaf::Number).unwrap();
        assert_eq!(
            element,
            Bound::Plain(BoundPath::new(vec![(0, Some(1)), (0, None)]))
        );
        assert!(bind_path(&definitions, ".pair[1]", Leaf::Number).is_ok());
        let beyond = bind_path(&definitions, ".pair[2]", Leaf::Number).unwrap_err();
        assert!(beyond.contains("2 elements"), "{beyond}");
        let whole = bind_path(&definitions, ".ps", Leaf::Number).unwrap_err();
        assert!(whole.contains("is an array"), "{whole}");
        assert!(matches!(
            bind_path(&definitions, ".t", Leaf::Time),
            Ok(Bound::Time(_))
        ));
        let pose = bind_path(&definitions, ".t", Leaf::Pose).unwrap_err();
        assert!(pose.contains("not a pose"), "{pose}");
        let missing = bind_path(&definitions, ".q", Leaf::Number).unwrap_err();
        assert_eq!(missing, "rig/A has no field \"q\" (it has ps, pair, t)");
    }
}
