//! `tgm overlay`: a recording rewritten with what the pipeline computed as topics of its own,
//! so Foxglove shows them beside the original data (`docs/foxglove-layout.json` arranges them).
//!
//! Two passes, each streaming: the original records are copied first (schemas, channels,
//! messages and metadata, as they are), then the recording is replayed through a session state
//! made `with_frames()` and each result is written as it comes. MCAP orders messages by log time
//! through its chunk index, so the two passes need not interleave, and memory stays that of one
//! chunk and one session state. The decisions alone wait for the end of the replay: their labels
//! need theta, which is this session's mean pitch unless given.
//!
//! New topics, JSON with a JSON Schema each (`schemas/`):
//! - `/tgm/frame` (`tgm.overlay.Frame`): per frame, who speaks, the main speaker, the gaze;
//! - `/tgm/turn` (`tgm.overlay.Turn`): per decision, the turn it closes;
//! - `/tgm/speech_share` (`tgm.overlay.SpeechShare`): per decision, each person's speech share
//!   and the group's balance (for a Plot panel);
//! - `/tgm/decision` (`tgm.overlay.Decision`): the graph, the logged action and the labels;
//! - `/tgm/heads` (`foxglove.SceneUpdate`): each tracked head as an arrow along its facing
//!   direction, coloured while its person speaks, with the person's id above it.

use crate::annotate::{annotate_graph, Rule};
use crate::config::PipelineConfig;
use crate::dataset::relabel::Threshold;
use crate::dataset::tables::reason_name;
use crate::features::{DecisionGraph, EDGE_FEATURES, GLOBAL_FEATURES, NODE_FEATURES};
use crate::model::{Addressee, LogTime, SessionInfo};
use crate::record::Recording;
use crate::session::{FrameView, SessionOutput, SessionState};
use anyhow::{Context, Result};
use mcap::records::{MessageHeader, Record};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use serde_json::{json, Value};
use std::collections::hash_map::Entry;
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufWriter, Read, Seek, Write};
use std::path::Path;

/// The new topics: (topic, schema name, schema text).
const TOPICS: [(&str, &str, &str); 5] = [
    (
        "/tgm/frame",
        "tgm.overlay.Frame",
        include_str!("../schemas/tgm.overlay.Frame.json"),
    ),
    (
        "/tgm/turn",
        "tgm.overlay.Turn",
        include_str!("../schemas/tgm.overlay.Turn.json"),
    ),
    (
        "/tgm/speech_share",
        "tgm.overlay.SpeechShare",
        include_str!("../schemas/tgm.overlay.SpeechShare.json"),
    ),
    (
        "/tgm/decision",
        "tgm.overlay.Decision",
        include_str!("../schemas/tgm.overlay.Decision.json"),
    ),
    (
        "/tgm/heads",
        "foxglove.SceneUpdate",
        include_str!("../schemas/foxglove.SceneUpdate.json"),
    ),
];

const FRAME: usize = 0;
const TURN: usize = 1;
const SHARE: usize = 2;
const DECISION: usize = 3;
const HEADS: usize = 4;

/// The smallest read from the original file.
const READ_SIZE: usize = 64 * 1024;

/// What an overlay holds, for the command's summary.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct OverlayCounts {
    /// Original messages copied.
    pub copied: u64,
    pub frames: u64,
    pub decisions: u64,
}

/// Write `recording`'s file (`path`) with the pipeline's results into `out`.
pub fn write_overlay(
    path: &Path,
    recording: &mut Recording,
    out: &mut BufWriter<File>,
    config: &PipelineConfig,
    rule: Rule,
    threshold: Threshold,
) -> Result<OverlayCounts> {
    let info = recording
        .session()
        .cloned()
        .context("the recording has no usable session facts, so there is nothing to overlay")?;
    let mut writer = mcap::WriteOptions::new()
        .profile("tgm")
        .library(concat!("tgm ", env!("CARGO_PKG_VERSION")))
        .compression(Some(mcap::Compression::Zstd))
        // One thread: the same input gives the same bytes.
        .compression_threads(0)
        .create(out)
        .context("starting the overlay")?;
    let mut counts = OverlayCounts {
        copied: copy_original(path, &mut writer)?,
        ..OverlayCounts::default()
    };
    let mut channels = [0u16; TOPICS.len()];
    for (channel, (topic, schema, text)) in channels.iter_mut().zip(TOPICS) {
        let schema_id = writer.add_schema(schema, "jsonschema", text.as_bytes())?;
        *channel = writer.add_channel(schema_id, topic, "json", &BTreeMap::new())?;
    }
    let mut sequences = [0u32; TOPICS.len()];
    let mut write = |topic: usize, log_time: LogTime, message: &Value| -> Result<()> {
        sequences[topic] = sequences[topic].wrapping_add(1);
        writer
            .write_to_known_channel(
                &MessageHeader {
                    channel_id: channels[topic],
                    sequence: sequences[topic],
                    log_time,
                    publish_time: log_time,
                },
                &serde_json::to_vec(message)?,
            )
            .with_context(|| format!("writing {}", TOPICS[topic].0))
    };

    let frame_length = config.frame_length_ns();
    let mut state = SessionState::new(info.group_size(), config).with_frames();
    let mut outputs = Vec::new();
    let mut decisions: Vec<DecisionGraph> = Vec::new();
    let mut failed = None;
    let mut take = |outputs: &mut Vec<SessionOutput>,
                    decisions: &mut Vec<DecisionGraph>,
                    counts: &mut OverlayCounts| {
        for output in outputs.drain(..) {
            match output {
                SessionOutput::Frame(frame) => {
                    counts.frames += frame.repeat;
                    let written = write(FRAME, frame.start, &frame_message(&frame, &info))
                        .and_then(|()| {
                            write(
                                HEADS,
                                frame.start,
                                &heads_message(&frame, &info, frame_length),
                            )
                        });
                    if let Err(error) = written {
                        failed.get_or_insert(error);
                    }
                }
                SessionOutput::Decision(graph) => decisions.push(graph),
                SessionOutput::Action {
                    decision_index,
                    action,
                } => crate::session::record_action(decisions, decision_index, action),
            }
        }
    };
    let stats = recording.replay(|event| {
        state.push(&event, &mut outputs);
        take(&mut outputs, &mut decisions, &mut counts);
    });
    state.finish(&mut outputs);
    take(&mut outputs, &mut decisions, &mut counts);
    if let Some(error) = failed {
        return Err(error);
    }

    let theta = threshold.resolve_for(&decisions).theta;
    let mut turn_start = stats.start_log_time().unwrap_or(0);
    for graph in &decisions {
        let labels = annotate_graph(rule, graph, theta);
        let shares: serde_json::Map<String, Value> = info
            .participants
            .iter()
            .zip(&graph.nodes)
            .map(|(id, node)| (id.clone(), json!(node.speech_share)))
            .collect();
        write(
            TURN,
            graph.log_time,
            &json!({
                "decision": graph.decision_index,
                "start_ns": turn_start,
                "end_ns": graph.log_time,
                "frames": graph.turn_frames,
            }),
        )?;
        write(
            SHARE,
            graph.log_time,
            &json!({
                "decision": graph.decision_index,
                "share": shares,
                "group_balance": graph.global.group_balance,
            }),
        )?;
        write(
            DECISION,
            graph.log_time,
            &decision_message(graph, &info, rule, theta, labels),
        )?;
        turn_start = graph.log_time;
        counts.decisions += 1;
    }
    writer.finish().context("finishing the overlay")?;
    Ok(counts)
}

/// Copy every schema, channel, message and metadata record of the original, as they are.
/// Chunk CRCs are checked first, so a damaged chunk stops the copy with an error rather than
/// copying damage.
fn copy_original<W: Write + Seek>(path: &Path, writer: &mut mcap::Writer<W>) -> Result<u64> {
    let mut file = File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let options = LinearReaderOptions::default().with_prevalidate_chunk_crcs(true);
    let mut reader = LinearReader::new_with_options(options);
    let mut schemas: HashMap<u16, u16> = HashMap::new();
    let mut channels: HashMap<u16, u16> = HashMap::new();
    let mut copied = 0u64;
    let context = || format!("copying {}", path.display());
    while let Some(event) = reader.next_event() {
        match event.with_context(context)? {
            LinearReadEvent::ReadRequest(wanted) => {
                let buffer = reader.insert(wanted.max(READ_SIZE));
                let read = file.read(buffer).with_context(context)?;
                reader.notify_read(read);
            }
            LinearReadEvent::Record { opcode, data } => {
                match mcap::parse_record(opcode, data).with_context(context)? {
                    // A record repeated (in the summary, or in another chunk) is added once.
                    Record::Schema { header, data } => {
                        if let Entry::Vacant(entry) = schemas.entry(header.id) {
                            entry.insert(writer.add_schema(
                                &header.name,
                                &header.encoding,
                                &data,
                            )?);
                        }
                    }
                    Record::Channel(channel) => {
                        // The copy would share a topic with tgm's own messages (the writer
                        // merges channels that are alike), so neither could be told apart.
                        if TOPICS.iter().any(|(topic, ..)| *topic == channel.topic) {
                            anyhow::bail!(
                                "{} already has the topic {} (an overlay, or a topic of the \
                                 rig's own by that name), which an overlay writes: overlay the \
                                 original recording",
                                path.display(),
                                channel.topic
                            );
                        }
                        if let Entry::Vacant(entry) = channels.entry(channel.id) {
                            let schema = match channel.schema_id {
                                0 => 0,
                                id => *schemas.get(&id).with_context(|| {
                                    format!(
                                        "{}: channel {} names an unknown schema {id}",
                                        path.display(),
                                        channel.topic
                                    )
                                })?,
                            };
                            entry.insert(writer.add_channel(
                                schema,
                                &channel.topic,
                                &channel.message_encoding,
                                &channel.metadata,
                            )?);
                        }
                    }
                    Record::Message { header, data } => {
                        let channel_id = *channels.get(&header.channel_id).with_context(|| {
                            format!(
                                "{}: a message at log time {} on unknown channel {}",
                                path.display(),
                                header.log_time,
                                header.channel_id
                            )
                        })?;
                        writer.write_to_known_channel(
                            &MessageHeader {
                                channel_id,
                                ..header
                            },
                            &data,
                        )?;
                        copied += 1;
                    }
                    Record::Metadata(metadata) => writer.write_metadata(&metadata)?,
                    _ => {}
                }
            }
        }
    }
    Ok(copied)
}

fn participant(info: &SessionInfo, node: Option<usize>) -> Value {
    node.and_then(|node| info.participants.get(node))
        .map_or(Value::Null, |id| json!(id))
}

fn frame_message(frame: &FrameView, info: &SessionInfo) -> Value {
    let speaking: serde_json::Map<String, Value> = info
        .participants
        .iter()
        .zip(&frame.speaking)
        .map(|(id, &speaks)| (id.clone(), json!(speaks)))
        .collect();
    json!({
        "frame": frame.index,
        "repeat": frame.repeat,
        "speaking": speaking,
        "main_speaker": participant(info, frame.speaker),
        "robot_gaze": participant(info, frame.gaze),
    })
}

/// Colours of people in the 3D view (the report's palette, as RGBA in 0–1).
const COLOURS: [[f64; 3]; 6] = [
    [0.0, 0.447, 0.698],
    [0.902, 0.624, 0.0],
    [0.0, 0.62, 0.451],
    [0.8, 0.475, 0.655],
    [0.337, 0.706, 0.914],
    [0.835, 0.369, 0.0],
];

fn heads_message(frame: &FrameView, info: &SessionInfo, frame_length: u64) -> Value {
    let seconds = frame.start / 1_000_000_000;
    let nanoseconds = frame.start % 1_000_000_000;
    let lifetime = frame_length.saturating_mul(frame.repeat.max(1));
    let entities: Vec<Value> = frame
        .heads
        .iter()
        .enumerate()
        .filter_map(|(node, head)| head.as_ref().map(|head| (node, head)))
        .map(|(node, head)| {
            let [r, g, b] = COLOURS[node % COLOURS.len()];
            let speaking = frame.speaking.get(node).copied().unwrap_or(false);
            let colour = if speaking {
                json!({"r": r, "g": g, "b": b, "a": 1.0})
            } else {
                json!({"r": 0.6, "g": 0.6, "b": 0.6, "a": 0.6})
            };
            let [px, py, pz] = head.position;
            let [qx, qy, qz, qw] = head.orientation;
            let id = info.participants.get(node).cloned().unwrap_or_default();
            json!({
                "timestamp": {"sec": seconds, "nsec": nanoseconds},
                "frame_id": "world",
                "id": id,
                "lifetime": {"sec": lifetime / 1_000_000_000, "nsec": lifetime % 1_000_000_000},
                "frame_locked": false,
                "metadata": [{"key": "speaking", "value": speaking.to_string()}],
                "arrows": [{
                    "pose": {
                        "position": {"x": px, "y": py, "z": pz},
                        "orientation": {"x": qx, "y": qy, "z": qz, "w": qw},
                    },
                    "shaft_length": 0.35,
                    "shaft_diameter": 0.04,
                    "head_length": 0.12,
                    "head_diameter": 0.1,
                    "color": colour,
                }],
                "texts": [{
                    "pose": {
                        "position": {"x": px, "y": py, "z": pz + 0.25},
                        "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
                    },
                    "billboard": true,
                    "font_size": 14.0,
                    "scale_invariant": true,
                    "color": {"r": 1.0, "g": 1.0, "b": 1.0, "a": 1.0},
                    "text": id,
                }],
            })
        })
        .collect();
    json!({"deletions": [], "entities": entities})
}

fn decision_message(
    graph: &DecisionGraph,
    info: &SessionInfo,
    rule: Rule,
    theta: f64,
    labels: crate::annotate::Labels,
) -> Value {
    let nodes: Vec<Value> = info
        .participants
        .iter()
        .zip(&graph.nodes)
        .map(|(id, node)| {
            let mut fields = serde_json::Map::new();
            fields.insert("participant".into(), json!(id));
            for (name, value) in NODE_FEATURES.iter().zip(node.values()) {
                fields.insert((*name).into(), json!(value));
            }
            fields.insert("unevenness".into(), json!(node.unevenness));
            Value::Object(fields)
        })
        .collect();
    let edges: Vec<Value> = graph
        .edges
        .iter()
        .map(|edge| {
            let mut fields = serde_json::Map::new();
            fields.insert("source".into(), participant(info, Some(edge.source)));
            fields.insert("target".into(), participant(info, Some(edge.target)));
            for (name, value) in EDGE_FEATURES.iter().zip(edge.values()) {
                fields.insert((*name).into(), json!(value));
            }
            Value::Object(fields)
        })
        .collect();
    let global = json!({
        GLOBAL_FEATURES[0]: graph.global.gaze_change_share,
        GLOBAL_FEATURES[1]: graph.global.group_balance,
        "group_unevenness": graph.global.group_unevenness,
    });
    let logged = graph.robot_action.map(|action| {
        let who = match action.who {
            Some(Addressee::Participant(node)) => participant(info, Some(node)),
            Some(Addressee::Group) => json!("group"),
            None => Value::Null,
        };
        json!({"who": who, "what": action.what.name()})
    });
    json!({
        "decision": graph.decision_index,
        "reason": graph.reason.map(reason_name),
        "turn_frames": graph.turn_frames,
        "topic_index": graph.topic_index,
        "nodes": nodes,
        "edges": edges,
        "global": global,
        "logged_action": logged,
        "labels": {
            "rule": rule.id(),
            "theta": theta.is_finite().then_some(theta),
            "y_who": labels.who,
            "y_who_participant": participant(info, Some(labels.who as usize)),
            "y_what": labels.what,
        },
    })
}

/// The overlay of `input` written to `out` through a temporary file beside it, renamed into
/// place once complete: a crash leaves no half-written recording under `out`'s name.
pub fn write_overlay_file(
    input: &Path,
    recording: &mut Recording,
    out: &Path,
    config: &PipelineConfig,
    rule: Rule,
    threshold: Threshold,
) -> Result<OverlayCounts> {
    crate::atomic_file::write_atomically(out, |file| {
        write_overlay(input, recording, file, config, rule, threshold)
    })
}
