//! Normalisation statistics over a set of training sessions, with polars.
//!
//! Per feature column of the three tables (the contract's node, edge and global features plus
//! `unevenness` and `group_unevenness`): the mean and the population standard deviation (ddof 0)
//! over the training rows, nulls left out (`count` says how many values were used). A feature
//! whose std is below 10 ε — zero variance, up to rounding — gets std 1, as scikit-learn's
//! `StandardScaler` (the authors' normaliser) does; a feature with no value at all gets mean 0 and
//! std 1, so normalising leaves it as it is. Note that the authors' loader turns nulls into 0
//! before fitting its scaler; these statistics skip them instead, so a dataset with nulls
//! (unvoiced turns, untracked heads) is not shifted towards 0.
//!
//! The needed columns of each table are read whole (a few floats per row): statistics span the
//! dataset, so this is the one place memory follows the dataset rather than one session.

use super::SessionSummary;
use crate::dataset::{EDGES_FILE, GRAPHS_FILE, NODES_FILE};
use crate::features::{EDGE_FEATURES, GLOBAL_FEATURES, NODE_FEATURES};
use anyhow::{Context, Result};
use polars::prelude::{
    BooleanChunked, DataFrame, NewChunkedArray, ParquetReader, PlSmallStr, SerReader,
};
use serde::Serialize;
use std::collections::BTreeSet;
use std::fs::File;
use std::path::Path;

/// Below this a standard deviation counts as zero (scikit-learn's threshold).
const ZERO_STD: f64 = 10.0 * f64::EPSILON;

/// Mean and std of one feature over the training rows.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FeatureStats {
    pub feature: String,
    pub mean: f64,
    pub std: f64,
    /// Non-null values used.
    pub count: u64,
}

/// The statistics of one training set.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Normalisation {
    /// The fold whose complement this is; `None` for the `train` split.
    pub fold: Option<usize>,
    pub train_sessions: usize,
    pub train_decisions: u64,
    pub node: Vec<FeatureStats>,
    pub edge: Vec<FeatureStats>,
    pub global: Vec<FeatureStats>,
}

/// The node feature columns, in table order.
pub fn node_columns() -> Vec<&'static str> {
    NODE_FEATURES
        .iter()
        .copied()
        .chain(["unevenness"])
        .collect()
}

pub fn edge_columns() -> Vec<&'static str> {
    EDGE_FEATURES.to_vec()
}

pub fn global_columns() -> Vec<&'static str> {
    GLOBAL_FEATURES
        .iter()
        .copied()
        .chain(["group_unevenness"])
        .collect()
}

/// The columns of a dataset that statistics need.
pub struct Tables {
    graphs: DataFrame,
    nodes: DataFrame,
    edges: DataFrame,
}

fn read(path: &Path, key: &str, features: &[&str]) -> Result<DataFrame> {
    let file = File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let mut columns = vec![key.to_string()];
    columns.extend(features.iter().map(|name| name.to_string()));
    ParquetReader::new(file)
        .with_columns(Some(columns))
        .finish()
        .with_context(|| format!("reading {}", path.display()))
}

impl Tables {
    pub fn load(dataset: &Path) -> Result<Tables> {
        let mut graph_columns = vec!["session_id", "group_size"];
        graph_columns.extend(global_columns());
        Ok(Tables {
            graphs: read(&dataset.join(GRAPHS_FILE), "graph_id", &graph_columns)?,
            nodes: read(&dataset.join(NODES_FILE), "graph_id", &node_columns())?,
            edges: read(&dataset.join(EDGES_FILE), "graph_id", &edge_columns())?,
        })
    }

    /// Every session of the dataset, in table order.
    pub fn sessions(&self) -> Result<Vec<SessionSummary>> {
        let ids = self
            .graphs
            .column("session_id")?
            .str()
            .context("graphs: session_id is not text")?;
        let sizes = self
            .graphs
            .column("group_size")?
            .i32()
            .context("graphs: group_size is not Int32")?;
        let mut sessions: Vec<SessionSummary> = Vec::new();
        for (id, size) in ids.iter().zip(sizes.iter()) {
            let (Some(id), Some(size)) = (id, size) else {
                anyhow::bail!("graphs: a null session_id or group_size");
            };
            let group_size = usize::try_from(size)
                .map_err(|_| anyhow::anyhow!("graphs: session {id:?} has group size {size}"))?;
            match sessions.last_mut() {
                Some(last) if last.session_id == id => {
                    anyhow::ensure!(
                        last.group_size == group_size,
                        "graphs: session {id:?} changes its group size"
                    );
                    last.decisions += 1;
                }
                _ => sessions.push(SessionSummary {
                    session_id: id.to_string(),
                    group_size,
                    decisions: 1,
                }),
            }
        }
        Ok(sessions)
    }

    /// Statistics over the rows of `train` (session ids).
    pub fn normalisation(
        &self,
        fold: Option<usize>,
        train: &BTreeSet<String>,
    ) -> Result<Normalisation> {
        let sessions = self
            .graphs
            .column("session_id")?
            .str()
            .context("graphs: session_id is not text")?;
        let graph_ids = self
            .graphs
            .column("graph_id")?
            .i64()
            .context("graphs: graph_id is not Int64")?;
        let graph_mask: Vec<bool> = sessions
            .iter()
            .map(|id| id.is_some_and(|id| train.contains(id)))
            .collect();
        let mut train_graphs: Vec<i64> = graph_ids
            .iter()
            .zip(&graph_mask)
            .filter_map(|(id, &keep)| id.filter(|_| keep))
            .collect();
        train_graphs.sort_unstable();
        let graphs = self.graphs.filter(&mask(graph_mask))?;
        let nodes = self.nodes.filter(&rows_of(&self.nodes, &train_graphs)?)?;
        let edges = self.edges.filter(&rows_of(&self.edges, &train_graphs)?)?;
        Ok(Normalisation {
            fold,
            train_sessions: train.len(),
            train_decisions: graphs.height() as u64,
            node: column_stats(&nodes, &node_columns())?,
            edge: column_stats(&edges, &edge_columns())?,
            global: column_stats(&graphs, &global_columns())?,
        })
    }
}

fn mask(values: Vec<bool>) -> BooleanChunked {
    BooleanChunked::from_slice(PlSmallStr::from_static("mask"), &values)
}

/// The rows of a nodes or edges table whose graph is in `train_graphs` (sorted).
fn rows_of(table: &DataFrame, train_graphs: &[i64]) -> Result<BooleanChunked> {
    let ids = table
        .column("graph_id")?
        .i64()
        .context("graph_id is not Int64")?;
    Ok(mask(
        ids.iter()
            .map(|id| id.is_some_and(|id| train_graphs.binary_search(&id).is_ok()))
            .collect(),
    ))
}

fn column_stats(table: &DataFrame, columns: &[&str]) -> Result<Vec<FeatureStats>> {
    columns
        .iter()
        .map(|&name| {
            let series = table
                .column(name)
                .with_context(|| format!("no column {name}"))?
                .as_materialized_series();
            let count = (series.len() - series.null_count()) as u64;
            let mean = series.mean().filter(|_| count > 0).unwrap_or(0.0);
            let std = series
                .std(0)
                .filter(|std| count > 0 && *std >= ZERO_STD)
                .unwrap_or(1.0);
            Ok(FeatureStats {
                feature: name.to_string(),
                mean,
                std,
                count,
            })
        })
        .collect()
}
