//! The `dataset` stage: a folder of three Parquet tables and a manifest (contract section 6).
//!
//! ```text
//! DATASET/
//!   graphs.parquet   one row per decision: ids, timing, labels, logged action, global features
//!   nodes.parquet    one row per (graph, node): participant id, the 13 node features, unevenness
//!   edges.parquet    one row per (graph, source, target): the 5 edge features
//!   manifest.json    how the dataset was made, and a hash of every input and output
//! ```
//!
//! A sharded conversion's parts (unlabelled tables and their inputs' entries, [`part`]) are
//! merged into one.
//!
//! Rows are ordered by `graph_id`, which numbers decisions in session-id order, then decision order:
//! the tables are read in lockstep, a session at a time, so memory follows one session, not the
//! dataset. Writing always goes to a staging folder beside the destination that is renamed into
//! place ([`staging`]), so a finished dataset is never half-overwritten.

pub mod card;
pub mod legacy;
pub mod manifest;
pub mod part;
pub mod reader;
pub mod relabel;
pub mod staging;
pub mod stats;
pub mod tables;
pub mod writer;

pub use manifest::Manifest;
pub use reader::DatasetReader;
pub use writer::DatasetWriter;

use crate::annotate::Labels;
use crate::features::DecisionGraph;

/// Version of the dataset layout; bumped on any change a reader must know about.
pub const FORMAT_VERSION: u32 = 1;

pub const GRAPHS_FILE: &str = "graphs.parquet";
pub const NODES_FILE: &str = "nodes.parquet";
pub const EDGES_FILE: &str = "edges.parquet";
pub const MANIFEST_FILE: &str = "manifest.json";

/// The decisions of one session, as the dataset stores them.
#[derive(Debug, Clone, PartialEq)]
pub struct SessionGraphs {
    pub session_id: String,
    /// Roster order = node order.
    pub participants: Vec<String>,
    /// False for data imported from a layout that keeps no log times or turn lengths (the
    /// authors' CSV): those columns are then null rather than invented.
    pub timing_known: bool,
    pub decisions: Vec<DecisionGraph>,
    /// One per decision once annotated; empty before.
    pub labels: Vec<Labels>,
}

impl SessionGraphs {
    pub fn group_size(&self) -> usize {
        self.participants.len()
    }
}
