//! Reads a dataset back a session at a time, walking the three tables in lockstep.

use super::tables::{edge_row, graph_row, node_row};
use super::{SessionGraphs, EDGES_FILE, GRAPHS_FILE, NODES_FILE};
use crate::annotate::PitchMean;
use anyhow::{bail, Context, Result};
use arrow::array::{Array, Float64Array, RecordBatch};
use parquet::arrow::arrow_reader::{ParquetRecordBatchReader, ParquetRecordBatchReaderBuilder};
use parquet::arrow::ProjectionMask;
use std::fs::File;
use std::path::{Path, PathBuf};

/// A forward-only cursor over one table's rows.
struct RowCursor {
    path: PathBuf,
    batches: ParquetRecordBatchReader,
    batch: Option<RecordBatch>,
    row: usize,
}

impl RowCursor {
    fn open(path: PathBuf) -> Result<Self> {
        let file = File::open(&path).with_context(|| format!("opening {}", path.display()))?;
        let batches = ParquetRecordBatchReaderBuilder::try_new(file)
            .with_context(|| format!("reading {}", path.display()))?
            .build()
            .with_context(|| format!("reading {}", path.display()))?;
        Ok(RowCursor {
            path,
            batches,
            batch: None,
            row: 0,
        })
    }

    /// The current row's batch and index, loading the next batch when this one is used up.
    fn current(&mut self) -> Result<Option<(&RecordBatch, usize)>> {
        loop {
            if let Some(batch) = &self.batch {
                if self.row < batch.num_rows() {
                    break;
                }
            }
            match self.batches.next() {
                Some(batch) => {
                    self.batch =
                        Some(batch.with_context(|| format!("reading {}", self.path.display()))?);
                    self.row = 0;
                }
                None => {
                    self.batch = None;
                    return Ok(None);
                }
            }
        }
        Ok(self.batch.as_ref().map(|batch| (batch, self.row)))
    }

    fn advance(&mut self) {
        self.row += 1;
    }
}

/// Iterates the sessions of a dataset in graph-id order.
pub struct DatasetReader {
    graphs: RowCursor,
    nodes: RowCursor,
    edges: RowCursor,
    dir: PathBuf,
}

impl DatasetReader {
    pub fn open(dir: &Path) -> Result<Self> {
        Ok(DatasetReader {
            graphs: RowCursor::open(dir.join(GRAPHS_FILE))?,
            nodes: RowCursor::open(dir.join(NODES_FILE))?,
            edges: RowCursor::open(dir.join(EDGES_FILE))?,
            dir: dir.to_path_buf(),
        })
    }

    /// The next session, or `None` at the end of the dataset.
    pub fn next_session(&mut self) -> Result<Option<SessionGraphs>> {
        self.next_chunk(usize::MAX)
    }

    /// The next run of at most `max_decisions` decisions of one session (the rest of the session
    /// comes with the next call), or `None` at the end of the dataset: for work that goes a
    /// decision at a time, so that memory does not grow with a session's length.
    pub fn next_chunk(&mut self, max_decisions: usize) -> Result<Option<SessionGraphs>> {
        let mut session: Option<SessionGraphs> = None;
        loop {
            if session
                .as_ref()
                .is_some_and(|current| current.decisions.len() >= max_decisions)
            {
                break;
            }
            let Some((batch, row)) = self.graphs.current()? else {
                break;
            };
            let graph = graph_row(batch, row)?;
            match &session {
                Some(current) if current.session_id != graph.session_id => break,
                _ => {}
            }
            self.graphs.advance();
            let mut decision = graph.decision;
            let mut participants = Vec::with_capacity(graph.group_size);
            for expected_node in 0..graph.group_size {
                let (batch, row) = self
                    .nodes
                    .current()?
                    .with_context(|| inconsistent(&self.dir, graph.graph_id, "nodes"))?;
                let (graph_id, node_index, participant, features) = node_row(batch, row)?;
                if graph_id != graph.graph_id || node_index != expected_node {
                    bail!(inconsistent(&self.dir, graph.graph_id, "nodes"));
                }
                self.nodes.advance();
                participants.push(participant);
                decision.nodes.push(features);
            }
            for _ in 0..graph.group_size * graph.group_size.saturating_sub(1) {
                let (batch, row) = self
                    .edges
                    .current()?
                    .with_context(|| inconsistent(&self.dir, graph.graph_id, "edges"))?;
                let (graph_id, edge) = edge_row(batch, row)?;
                if graph_id != graph.graph_id {
                    bail!(inconsistent(&self.dir, graph.graph_id, "edges"));
                }
                self.edges.advance();
                decision.edges.push(edge);
            }
            let current = session.get_or_insert_with(|| SessionGraphs {
                session_id: graph.session_id.clone(),
                participants: participants.clone(),
                timing_known: graph.timing_known,
                decisions: Vec::new(),
                labels: Vec::new(),
            });
            if current.participants != participants {
                bail!(
                    "{}: session {} changes its roster at graph {}",
                    self.dir.display(),
                    current.session_id,
                    graph.graph_id
                );
            }
            current.timing_known &= graph.timing_known;
            current.decisions.push(decision);
            if let Some(labels) = graph.labels {
                current.labels.push(labels);
            }
        }
        if let Some(current) = &session {
            if !current.labels.is_empty() && current.labels.len() != current.decisions.len() {
                bail!(
                    "{}: session {} is only partly labelled",
                    self.dir.display(),
                    current.session_id
                );
            }
        }
        if session.is_none() {
            let leftover_nodes = self.nodes.current()?.is_some();
            let leftover_edges = self.edges.current()?.is_some();
            if leftover_nodes || leftover_edges {
                bail!(
                    "{}: nodes or edges rows without a graph row",
                    self.dir.display()
                );
            }
        }
        Ok(session)
    }
}

/// Takes the `pitch_mean` of every node row of the dataset in `dir`, in row order, into
/// `pitch_mean` (theta's running mean). Reads that one column and nothing else: theta needs a
/// pass over the whole dataset before anything can be labelled, and decoding all three tables
/// for it cost as much as the labelled pass itself.
pub fn add_pitch_means(dir: &Path, pitch_mean: &mut PitchMean) -> Result<()> {
    let path = dir.join(NODES_FILE);
    let context = || format!("reading pitch_mean from {}", path.display());
    let file = File::open(&path).with_context(context)?;
    let builder = ParquetRecordBatchReaderBuilder::try_new(file).with_context(context)?;
    let projection = ProjectionMask::columns(builder.parquet_schema(), ["pitch_mean"]);
    for batch in builder
        .with_projection(projection)
        .build()
        .with_context(context)?
    {
        let batch = batch.with_context(context)?;
        let column = batch
            .column_by_name("pitch_mean")
            .and_then(|column| column.as_any().downcast_ref::<Float64Array>())
            .with_context(|| format!("{}: no Float64 column pitch_mean", path.display()))?;
        pitch_mean.extend(column.iter());
    }
    Ok(())
}

fn inconsistent(dir: &Path, graph_id: i64, table: &str) -> String {
    format!(
        "{}: {table} rows of graph {graph_id} are missing or out of order",
        dir.display()
    )
}
