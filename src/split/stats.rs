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
//! Each table is a lazy scan: the training graphs are the rows of `graphs.parquet` whose session
//! is a training session, the training nodes and edges those whose graph is a training graph
//! (joins that keep the table's row order, so sums run in the same order every time). Only the
//! training rows' feature columns of one table are held at a time: statistics span the training
//! set, so this is where memory follows the dataset rather than one session.

use super::SessionSummary;
use crate::dataset::stats::{collect, edge_columns, global_columns, node_columns, scan};
use crate::dataset::{EDGES_FILE, GRAPHS_FILE, NODES_FILE};
use anyhow::{Context, Result};
use polars::prelude::{
    col, len, Column, DataFrame, DataType, IntoLazy, JoinArgs, JoinType, LazyFrame,
    MaintainOrderJoin, SortMultipleOptions,
};
use serde::Serialize;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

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

/// The dataset whose statistics are taken.
pub struct Tables {
    dataset: PathBuf,
}

/// Rows of `table` whose `key` is among the `key` values of `keep`, in `table`'s order.
fn rows_in(table: LazyFrame, keep: LazyFrame, key: &str) -> LazyFrame {
    let args = JoinArgs {
        maintain_order: MaintainOrderJoin::Left,
        ..JoinArgs::new(JoinType::Inner)
    };
    table.join(keep, [col(key)], [col(key)], args)
}

impl Tables {
    pub fn load(dataset: &Path) -> Result<Tables> {
        for file in [GRAPHS_FILE, NODES_FILE, EDGES_FILE] {
            let path = dataset.join(file);
            anyhow::ensure!(path.is_file(), "{} is missing", path.display());
        }
        Ok(Tables {
            dataset: dataset.to_path_buf(),
        })
    }

    /// Every session of the dataset, by session id.
    pub fn sessions(&self) -> Result<Vec<SessionSummary>> {
        let frame = collect(
            scan(&self.dataset, GRAPHS_FILE)?
                .group_by([col("session_id")])
                .agg([
                    col("group_size").min().alias("smallest"),
                    col("group_size").max().alias("largest"),
                    col("group_size").null_count().alias("nulls"),
                    len().alias("decisions"),
                ])
                .sort(["session_id"], SortMultipleOptions::default()),
            &self.dataset,
            GRAPHS_FILE,
        )?;
        let column = |name: &str| -> Result<Vec<Option<i64>>> {
            Ok(frame
                .column(name)?
                .cast(&DataType::Int64)?
                .i64()?
                .iter()
                .collect())
        };
        let ids = frame
            .column("session_id")?
            .str()
            .context("graphs: session_id is not text")?;
        let (smallest, largest) = (column("smallest")?, column("largest")?);
        let (nulls, decisions) = (column("nulls")?, column("decisions")?);
        let mut sessions = Vec::with_capacity(frame.height());
        for row in 0..frame.height() {
            let Some(id) = ids.get(row) else {
                anyhow::bail!("graphs: a null session_id");
            };
            anyhow::ensure!(
                nulls[row] == Some(0),
                "graphs: session {id:?} has a null group size"
            );
            anyhow::ensure!(
                smallest[row] == largest[row],
                "graphs: session {id:?} changes its group size"
            );
            let size = smallest[row].unwrap_or_default();
            let group_size = usize::try_from(size)
                .map_err(|_| anyhow::anyhow!("graphs: session {id:?} has group size {size}"))?;
            sessions.push(SessionSummary {
                session_id: id.to_string(),
                group_size,
                decisions: decisions[row].unwrap_or_default() as u64,
            });
        }
        Ok(sessions)
    }

    /// Statistics over the rows of `train` (session ids).
    pub fn normalisation(
        &self,
        fold: Option<usize>,
        train: &BTreeSet<String>,
    ) -> Result<Normalisation> {
        let dataset = &self.dataset;
        let ids: Vec<&str> = train.iter().map(String::as_str).collect();
        let train_sessions =
            DataFrame::new(ids.len(), vec![Column::new("session_id".into(), ids)])?;
        let mut graph_columns = vec!["graph_id"];
        graph_columns.extend(global_columns());
        let graphs = collect(
            rows_in(
                scan(dataset, GRAPHS_FILE)?,
                train_sessions.lazy(),
                "session_id",
            )
            .select(
                graph_columns
                    .iter()
                    .map(|&name| col(name))
                    .collect::<Vec<_>>(),
            ),
            dataset,
            GRAPHS_FILE,
        )?;
        let train_graphs = graphs.select(["graph_id"])?;
        let of_train_graphs = |file: &str, columns: &[&str]| -> Result<Vec<FeatureStats>> {
            let rows = collect(
                rows_in(
                    scan(dataset, file)?,
                    train_graphs.clone().lazy(),
                    "graph_id",
                )
                .select(columns.iter().map(|&name| col(name)).collect::<Vec<_>>()),
                dataset,
                file,
            )?;
            column_stats(rows, columns)
        };
        Ok(Normalisation {
            fold,
            train_sessions: train.len(),
            train_decisions: graphs.height() as u64,
            node: of_train_graphs(NODES_FILE, &node_columns())?,
            edge: of_train_graphs(EDGES_FILE, &edge_columns())?,
            global: column_stats(graphs, &global_columns())?,
        })
    }
}

/// Mean, population std and count of each column, over the frame as one chunk (so the sums do
/// not depend on how the scan split the rows).
fn column_stats(mut table: DataFrame, columns: &[&str]) -> Result<Vec<FeatureStats>> {
    table.rechunk_mut();
    let mut figures = Vec::new();
    for &name in columns {
        figures.push(col(name).count().alias(format!("{name}.count")));
        figures.push(col(name).mean().alias(format!("{name}.mean")));
        figures.push(col(name).std(0).alias(format!("{name}.std")));
    }
    let figures = table
        .lazy()
        .select(figures)
        .collect()
        .context("feature statistics")?;
    let value = |name: String| -> Result<Option<f64>> {
        Ok(figures
            .column(&name)?
            .cast(&DataType::Float64)?
            .f64()?
            .get(0))
    };
    columns
        .iter()
        .map(|&name| {
            let count = value(format!("{name}.count"))?.unwrap_or(0.0) as u64;
            let mean = value(format!("{name}.mean"))?
                .filter(|_| count > 0)
                .unwrap_or(0.0);
            let std = value(format!("{name}.std"))?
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
