//! The three tables' Arrow schemas, and the conversion of a session's decisions to and from rows.
//!
//! Column names are the contract's (sections 4 and 6). Features are Float64: the pipeline
//! computes in f64, and values imported from the authors' float32 tensors are held exactly.

use super::SessionGraphs;
use crate::annotate::Labels;
use crate::features::{
    edge_order, DecisionGraph, EdgeFeatures, GlobalFeatures, LoggedAction, NodeFeatures,
    EDGE_FEATURES, NODE_FEATURES,
};
use crate::model::{ActionKind, Addressee, DecisionReason};
use anyhow::{anyhow, bail, Context, Result};
use arrow::array::{
    Array, ArrayRef, Float64Array, Float64Builder, Int32Array, Int32Builder, Int64Array,
    Int64Builder, RecordBatch, StringArray, StringBuilder,
};
use arrow::datatypes::{DataType, Field, Schema, SchemaRef};
use std::sync::{Arc, LazyLock};

/// `robot_who` of a decision where the robot addressed the whole group.
pub const ROBOT_WHO_GROUP: i32 = -1;

static GRAPHS_SCHEMA: LazyLock<SchemaRef> = LazyLock::new(|| {
    Arc::new(Schema::new(vec![
        Field::new("graph_id", DataType::Int64, false),
        Field::new("session_id", DataType::Utf8, false),
        Field::new("decision_index", DataType::Int32, false),
        Field::new("log_time", DataType::Int64, true),
        Field::new("group_size", DataType::Int32, false),
        Field::new("turn_frames", DataType::Int32, true),
        Field::new("topic_index", DataType::Int32, false),
        Field::new("reason", DataType::Utf8, true),
        Field::new("y_who", DataType::Int32, true),
        Field::new("y_what", DataType::Int32, true),
        Field::new("robot_who", DataType::Int32, true),
        Field::new("robot_what", DataType::Utf8, true),
        Field::new("gaze_change_share", DataType::Float64, false),
        Field::new("group_balance", DataType::Float64, false),
        Field::new("group_unevenness", DataType::Float64, false),
    ]))
});

static NODES_SCHEMA: LazyLock<SchemaRef> = LazyLock::new(|| {
    let mut fields = vec![
        Field::new("graph_id", DataType::Int64, false),
        Field::new("node_index", DataType::Int32, false),
        Field::new("participant_id", DataType::Utf8, false),
    ];
    // The first five node features are shares and flags, defined for every node; the prosody
    // statistics are null when the turn has no (voiced) audio for the node.
    for (index, name) in NODE_FEATURES.iter().enumerate() {
        fields.push(Field::new(*name, DataType::Float64, index >= 5));
    }
    fields.push(Field::new("unevenness", DataType::Float64, false));
    Arc::new(Schema::new(fields))
});

static EDGES_SCHEMA: LazyLock<SchemaRef> = LazyLock::new(|| {
    let mut fields = vec![
        Field::new("graph_id", DataType::Int64, false),
        Field::new("source", DataType::Int32, false),
        Field::new("target", DataType::Int32, false),
    ];
    for name in EDGE_FEATURES {
        fields.push(Field::new(name, DataType::Float64, true));
    }
    Arc::new(Schema::new(fields))
});

pub fn graphs_schema() -> SchemaRef {
    GRAPHS_SCHEMA.clone()
}

pub fn nodes_schema() -> SchemaRef {
    NODES_SCHEMA.clone()
}

pub fn edges_schema() -> SchemaRef {
    EDGES_SCHEMA.clone()
}

/// The three record batches of one session, graph ids starting at `first_graph_id`.
pub struct SessionBatches {
    pub graphs: RecordBatch,
    pub nodes: RecordBatch,
    pub edges: RecordBatch,
}

fn to_i32(value: usize, what: &str) -> Result<i32> {
    i32::try_from(value)
        .map_err(|_| anyhow!("{what} {value} does not fit the dataset's Int32 column"))
}

pub fn session_batches(session: &SessionGraphs, first_graph_id: i64) -> Result<SessionBatches> {
    let decisions = &session.decisions;
    if !session.labels.is_empty() && session.labels.len() != decisions.len() {
        bail!(
            "session {}: {} labels for {} decisions",
            session.session_id,
            session.labels.len(),
            decisions.len()
        );
    }
    let group_size = session.group_size();
    let group_size_i32 = to_i32(group_size, "group size")?;

    let mut graph_id = Int64Builder::new();
    let mut session_id = StringBuilder::new();
    let mut decision_index = Int32Builder::new();
    let mut log_time = Int64Builder::new();
    let mut group_size_column = Int32Builder::new();
    let mut turn_frames = Int32Builder::new();
    let mut topic_index = Int32Builder::new();
    let mut reason = StringBuilder::new();
    let mut y_who = Int32Builder::new();
    let mut y_what = Int32Builder::new();
    let mut robot_who = Int32Builder::new();
    let mut robot_what = StringBuilder::new();
    let mut gaze_change_share = Float64Builder::new();
    let mut group_balance = Float64Builder::new();
    let mut group_unevenness = Float64Builder::new();

    let mut node_graph_id = Int64Builder::new();
    let mut node_index = Int32Builder::new();
    let mut participant_id = StringBuilder::new();
    let mut node_features: Vec<Float64Builder> = (0..NODE_FEATURES.len())
        .map(|_| Float64Builder::new())
        .collect();
    let mut unevenness = Float64Builder::new();

    let mut edge_graph_id = Int64Builder::new();
    let mut edge_source = Int32Builder::new();
    let mut edge_target = Int32Builder::new();
    let mut edge_features: Vec<Float64Builder> = (0..EDGE_FEATURES.len())
        .map(|_| Float64Builder::new())
        .collect();

    let expected_edges = edge_order(group_size);
    for (position, decision) in decisions.iter().enumerate() {
        let id = first_graph_id + position as i64;
        if decision.nodes.len() != group_size {
            bail!(
                "session {} decision {}: {} nodes for a group of {group_size}",
                session.session_id,
                decision.decision_index,
                decision.nodes.len()
            );
        }
        let edge_pairs: Vec<(usize, usize)> = decision
            .edges
            .iter()
            .map(|e| (e.source, e.target))
            .collect();
        if edge_pairs != expected_edges {
            bail!(
                "session {} decision {}: edges are not the contract's ordered pairs",
                session.session_id,
                decision.decision_index
            );
        }
        graph_id.append_value(id);
        session_id.append_value(&session.session_id);
        decision_index.append_value(i32::try_from(decision.decision_index)?);
        if session.timing_known {
            log_time.append_value(i64::try_from(decision.log_time)?);
            // Saturates like the count itself: only a clock jump of years (a message at log
            // time 0 in a session of today) makes a turn longer than 2^31 − 1 frames.
            turn_frames.append_value(i32::try_from(decision.turn_frames).unwrap_or(i32::MAX));
        } else {
            log_time.append_null();
            turn_frames.append_null();
        }
        group_size_column.append_value(group_size_i32);
        topic_index.append_value(i32::try_from(decision.topic_index)?);
        reason.append_option(decision.reason.map(reason_name));
        match session.labels.get(position) {
            Some(labels) => {
                y_who.append_value(i32::try_from(labels.who)?);
                y_what.append_option(labels.what.map(i32::try_from).transpose()?);
            }
            None => {
                y_who.append_null();
                y_what.append_null();
            }
        }
        match decision.robot_action {
            Some(action) => {
                robot_who.append_option(
                    action
                        .who
                        .map(|who| match who {
                            Addressee::Participant(index) => to_i32(index, "node index"),
                            Addressee::Group => Ok(ROBOT_WHO_GROUP),
                        })
                        .transpose()?,
                );
                robot_what.append_value(action.what.name());
            }
            None => {
                robot_who.append_null();
                robot_what.append_null();
            }
        }
        gaze_change_share.append_value(decision.global.gaze_change_share);
        group_balance.append_value(decision.global.group_balance);
        group_unevenness.append_value(decision.global.group_unevenness);

        for (index, node) in decision.nodes.iter().enumerate() {
            node_graph_id.append_value(id);
            node_index.append_value(to_i32(index, "node index")?);
            participant_id.append_value(&session.participants[index]);
            for (builder, value) in node_features.iter_mut().zip(node.values()) {
                builder.append_option(value);
            }
            unevenness.append_value(node.unevenness);
        }
        for edge in &decision.edges {
            edge_graph_id.append_value(id);
            edge_source.append_value(to_i32(edge.source, "node index")?);
            edge_target.append_value(to_i32(edge.target, "node index")?);
            for (builder, value) in edge_features.iter_mut().zip(edge.values()) {
                builder.append_option(value);
            }
        }
    }

    let graph_columns: Vec<ArrayRef> = vec![
        Arc::new(graph_id.finish()),
        Arc::new(session_id.finish()),
        Arc::new(decision_index.finish()),
        Arc::new(log_time.finish()),
        Arc::new(group_size_column.finish()),
        Arc::new(turn_frames.finish()),
        Arc::new(topic_index.finish()),
        Arc::new(reason.finish()),
        Arc::new(y_who.finish()),
        Arc::new(y_what.finish()),
        Arc::new(robot_who.finish()),
        Arc::new(robot_what.finish()),
        Arc::new(gaze_change_share.finish()),
        Arc::new(group_balance.finish()),
        Arc::new(group_unevenness.finish()),
    ];
    let mut node_columns: Vec<ArrayRef> = vec![
        Arc::new(node_graph_id.finish()),
        Arc::new(node_index.finish()),
        Arc::new(participant_id.finish()),
    ];
    node_columns.extend(
        node_features
            .iter_mut()
            .map(|builder| Arc::new(builder.finish()) as ArrayRef),
    );
    node_columns.push(Arc::new(unevenness.finish()));
    let mut edge_columns: Vec<ArrayRef> = vec![
        Arc::new(edge_graph_id.finish()),
        Arc::new(edge_source.finish()),
        Arc::new(edge_target.finish()),
    ];
    edge_columns.extend(
        edge_features
            .iter_mut()
            .map(|builder| Arc::new(builder.finish()) as ArrayRef),
    );
    Ok(SessionBatches {
        graphs: RecordBatch::try_new(graphs_schema(), graph_columns)?,
        nodes: RecordBatch::try_new(nodes_schema(), node_columns)?,
        edges: RecordBatch::try_new(edges_schema(), edge_columns)?,
    })
}

pub fn reason_name(reason: DecisionReason) -> &'static str {
    match reason {
        DecisionReason::RobotTurn => "robot_turn",
        DecisionReason::ParticipantTurn => "participant_turn",
    }
}

fn reason_from_name(name: &str) -> Option<DecisionReason> {
    match name {
        "robot_turn" => Some(DecisionReason::RobotTurn),
        "participant_turn" => Some(DecisionReason::ParticipantTurn),
        _ => None,
    }
}

/// Typed access to one batch's columns by name, with errors that say which column is wrong.
pub struct Columns<'a> {
    batch: &'a RecordBatch,
    table: &'static str,
}

impl<'a> Columns<'a> {
    pub fn new(batch: &'a RecordBatch, table: &'static str) -> Self {
        Columns { batch, table }
    }

    fn column<T: Array + 'static>(&self, name: &str) -> Result<&'a T> {
        self.batch
            .column_by_name(name)
            .with_context(|| format!("{}: no column {name}", self.table))?
            .as_any()
            .downcast_ref::<T>()
            .with_context(|| format!("{}: column {name} has the wrong type", self.table))
    }

    pub fn int64(&self, name: &str) -> Result<&'a Int64Array> {
        self.column(name)
    }
    pub fn int32(&self, name: &str) -> Result<&'a Int32Array> {
        self.column(name)
    }
    pub fn float64(&self, name: &str) -> Result<&'a Float64Array> {
        self.column(name)
    }
    pub fn utf8(&self, name: &str) -> Result<&'a StringArray> {
        self.column(name)
    }
}

fn optional_f64(array: &Float64Array, row: usize) -> Option<f64> {
    array.is_valid(row).then(|| array.value(row))
}

fn optional_i32(array: &Int32Array, row: usize) -> Option<i32> {
    array.is_valid(row).then(|| array.value(row))
}

/// One graphs-table row, decoded.
pub struct GraphRow {
    pub graph_id: i64,
    pub session_id: String,
    pub group_size: usize,
    pub timing_known: bool,
    pub labels: Option<Labels>,
    pub decision: DecisionGraph,
}

pub fn graph_row(batch: &RecordBatch, row: usize) -> Result<GraphRow> {
    let columns = Columns::new(batch, "graphs");
    let graph_id = columns.int64("graph_id")?.value(row);
    let group_size = usize::try_from(columns.int32("group_size")?.value(row))
        .map_err(|_| anyhow!("graph {graph_id}: negative group size"))?;
    let log_time = optional_u64(columns.int64("log_time")?, row);
    let turn_frames = optional_i32(columns.int32("turn_frames")?, row);
    let reason_column = columns.utf8("reason")?;
    let reason = if reason_column.is_valid(row) {
        let name = reason_column.value(row);
        Some(reason_from_name(name).with_context(|| format!("graph {graph_id}: reason {name:?}"))?)
    } else {
        None
    };
    let who = optional_i32(columns.int32("y_who")?, row);
    let what = optional_i32(columns.int32("y_what")?, row);
    let labels = match who {
        Some(who) => Some(Labels {
            who: u32::try_from(who).map_err(|_| anyhow!("graph {graph_id}: y_who {who}"))?,
            what: what
                .map(u32::try_from)
                .transpose()
                .map_err(|_| anyhow!("graph {graph_id}: negative y_what"))?,
        }),
        None => None,
    };
    let robot_who = optional_i32(columns.int32("robot_who")?, row);
    let robot_what_column = columns.utf8("robot_what")?;
    let robot_action = if robot_what_column.is_valid(row) {
        let name = robot_what_column.value(row);
        let who = match robot_who {
            None => None,
            Some(ROBOT_WHO_GROUP) => Some(Addressee::Group),
            Some(index) => Some(Addressee::Participant(
                usize::try_from(index)
                    .map_err(|_| anyhow!("graph {graph_id}: robot_who {index}"))?,
            )),
        };
        Some(LoggedAction {
            who,
            what: ActionKind::from_name(name)
                .with_context(|| format!("graph {graph_id}: robot_what {name:?}"))?,
        })
    } else {
        None
    };
    let decision = DecisionGraph {
        decision_index: u32::try_from(columns.int32("decision_index")?.value(row))?,
        log_time: log_time.unwrap_or(0),
        reason,
        turn_frames: turn_frames.map(u32::try_from).transpose()?.unwrap_or(0),
        topic_index: u32::try_from(columns.int32("topic_index")?.value(row))?,
        nodes: Vec::with_capacity(group_size),
        edges: Vec::with_capacity(group_size * group_size.saturating_sub(1)),
        global: GlobalFeatures {
            gaze_change_share: columns.float64("gaze_change_share")?.value(row),
            group_balance: columns.float64("group_balance")?.value(row),
            group_unevenness: columns.float64("group_unevenness")?.value(row),
        },
        robot_action,
    };
    Ok(GraphRow {
        graph_id,
        session_id: columns.utf8("session_id")?.value(row).to_string(),
        group_size,
        timing_known: log_time.is_some() && turn_frames.is_some(),
        labels,
        decision,
    })
}

fn optional_u64(array: &Int64Array, row: usize) -> Option<u64> {
    array
        .is_valid(row)
        .then(|| array.value(row))
        .and_then(|value| u64::try_from(value).ok())
}

/// One nodes-table row, decoded: (graph id, node index, participant id, features).
pub fn node_row(batch: &RecordBatch, row: usize) -> Result<(i64, usize, String, NodeFeatures)> {
    let columns = Columns::new(batch, "nodes");
    let mut values = [None; 13];
    for (slot, name) in values.iter_mut().zip(NODE_FEATURES) {
        *slot = optional_f64(columns.float64(name)?, row);
    }
    let graph_id = columns.int64("graph_id")?.value(row);
    let required = |value: Option<f64>, name: &str| {
        value.with_context(|| format!("nodes: graph {graph_id}: {name} is null"))
    };
    let features = NodeFeatures {
        balance: required(values[0], NODE_FEATURES[0])?,
        speech_share: required(values[1], NODE_FEATURES[1])?,
        turn_speaking: required(values[2], NODE_FEATURES[2])?,
        turn_gazed: required(values[3], NODE_FEATURES[3])?,
        gazed_now: required(values[4], NODE_FEATURES[4])?,
        energy_mean: values[5],
        energy_std: values[6],
        energy_min: values[7],
        energy_max: values[8],
        pitch_mean: values[9],
        pitch_std: values[10],
        pitch_min: values[11],
        pitch_max: values[12],
        unevenness: columns.float64("unevenness")?.value(row),
    };
    let node_index = usize::try_from(columns.int32("node_index")?.value(row))
        .map_err(|_| anyhow!("nodes: graph {graph_id}: negative node index"))?;
    Ok((
        graph_id,
        node_index,
        columns.utf8("participant_id")?.value(row).to_string(),
        features,
    ))
}

/// One edges-table row, decoded: (graph id, features with source and target).
pub fn edge_row(batch: &RecordBatch, row: usize) -> Result<(i64, EdgeFeatures)> {
    let columns = Columns::new(batch, "edges");
    let mut values = [None; 5];
    for (slot, name) in values.iter_mut().zip(EDGE_FEATURES) {
        *slot = optional_f64(columns.float64(name)?, row);
    }
    let graph_id = columns.int64("graph_id")?.value(row);
    let node = |name: &str| -> Result<usize> {
        usize::try_from(columns.int32(name)?.value(row))
            .map_err(|_| anyhow!("edges: graph {graph_id}: negative {name}"))
    };
    Ok((
        graph_id,
        EdgeFeatures {
            source: node("source")?,
            target: node("target")?,
            facing_mean: values[0],
            facing_std: values[1],
            facing_min: values[2],
            facing_max: values[3],
            distance: values[4],
        },
    ))
}
