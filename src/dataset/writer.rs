//! Streaming writer of the three tables: sessions are appended one at a time, in order.

use super::tables::{edges_schema, graphs_schema, nodes_schema, session_batches};
use super::{SessionGraphs, EDGES_FILE, FORMAT_VERSION, GRAPHS_FILE, NODES_FILE};
use crate::features::{EDGE_FEATURES, GLOBAL_FEATURES, NODE_FEATURES};
use anyhow::{Context, Result};
use arrow::array::RecordBatch;
use arrow::datatypes::{DataType, SchemaRef};
use parquet::arrow::ArrowWriter;
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;
use parquet::schema::types::ColumnPath;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// Decisions per row group, the same in all three tables: row group k of `graphs`, `nodes` and
/// `edges` holds the same decisions, so a reader can take the tables in step a row group at a
/// time. It also bounds what a writer holds before it flushes (256 decisions of a group of six
/// are about 1,500 node rows and 7,700 edge rows, well under a megabyte), so memory does not grow
/// with a session's length or the batch's size. A cap on encoded bytes (tried first) bounded
/// memory only far above what a short session needs, so a longer session still took more.
const ROW_GROUP_DECISIONS: usize = 256;

/// What the labels in `graphs.parquet` were made with, kept in its key-value metadata.
#[derive(Debug, Clone, PartialEq)]
pub struct LabelInfo {
    pub rule: String,
    pub theta: f64,
}

struct TableWriter {
    path: PathBuf,
    writer: ArrowWriter<BufWriter<File>>,
    rows: u64,
}

impl TableWriter {
    fn create(
        path: PathBuf,
        schema: SchemaRef,
        metadata: Vec<KeyValue>,
        compression: Compression,
    ) -> Result<Self> {
        let file = File::create(&path).with_context(|| format!("creating {}", path.display()))?;
        let mut properties = WriterProperties::builder()
            .set_compression(compression)
            // Row groups are closed by `DatasetWriter` (ROW_GROUP_DECISIONS), not by size.
            .set_max_row_group_row_count(None)
            // Feature values are nearly all distinct: a dictionary would only cost memory and
            // time. Ids and names repeat, so those columns keep theirs.
            .set_dictionary_enabled(false);
        for field in schema.fields() {
            if field.data_type() == &DataType::Utf8 {
                properties = properties
                    .set_column_dictionary_enabled(ColumnPath::from(field.name().as_str()), true);
            }
        }
        let properties = properties
            .set_created_by(format!("tgm {}", env!("CARGO_PKG_VERSION")))
            .set_key_value_metadata(Some(metadata))
            .build();
        let writer = ArrowWriter::try_new(BufWriter::new(file), schema, Some(properties))
            .with_context(|| format!("starting {}", path.display()))?;
        Ok(TableWriter {
            path,
            writer,
            rows: 0,
        })
    }

    /// Write `batch`, then close the row group if `close_row_group`.
    fn write(&mut self, batch: &RecordBatch, close_row_group: bool) -> Result<()> {
        self.rows += batch.num_rows() as u64;
        self.writer
            .write(batch)
            .with_context(|| format!("writing {}", self.path.display()))?;
        if close_row_group {
            self.writer
                .flush()
                .with_context(|| format!("writing {}", self.path.display()))?;
        }
        Ok(())
    }

    fn finish(self) -> Result<u64> {
        let file = self
            .writer
            .into_inner()
            .with_context(|| format!("finishing {}", self.path.display()))?;
        let file = file
            .into_inner()
            .map_err(|error| error.into_error())
            .with_context(|| format!("flushing {}", self.path.display()))?;
        file.sync_all()
            .with_context(|| format!("syncing {}", self.path.display()))?;
        Ok(self.rows)
    }
}

fn metadata(table: &str, features: &[&str], labels: Option<&LabelInfo>) -> Vec<KeyValue> {
    let mut entries = vec![
        KeyValue::new("tgm.format_version".into(), FORMAT_VERSION.to_string()),
        KeyValue::new(
            "tgm.tool_version".into(),
            env!("CARGO_PKG_VERSION").to_string(),
        ),
        KeyValue::new("tgm.table".into(), table.to_string()),
        KeyValue::new(
            "tgm.features".into(),
            serde_json::to_string(features).unwrap_or_default(),
        ),
    ];
    if let Some(labels) = labels {
        entries.push(KeyValue::new("tgm.rule".into(), labels.rule.clone()));
        entries.push(KeyValue::new("tgm.theta".into(), labels.theta.to_string()));
    }
    entries
}

/// Rows written per table, in the order graphs, nodes, edges.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TableRows {
    pub graphs: u64,
    pub nodes: u64,
    pub edges: u64,
}

/// Writes `graphs.parquet`, `nodes.parquet` and `edges.parquet` into a folder (normally a
/// staging folder, see [`super::staging`]).
pub struct DatasetWriter {
    graphs: TableWriter,
    nodes: TableWriter,
    edges: TableWriter,
    next_graph_id: i64,
    /// Decisions in the row group being written.
    in_row_group: usize,
}

impl DatasetWriter {
    /// A dataset: zstd-compressed tables.
    pub fn create(dir: &Path, labels: Option<&LabelInfo>) -> Result<Self> {
        Self::create_with(dir, labels, Compression::ZSTD(ZstdLevel::try_new(3)?))
    }

    /// A scratch copy that is read once and deleted (convert's per-session parts): stored
    /// uncompressed, since compressing it costs time and reading it back costs a decompression
    /// context per column (about 100 KB each, 40 columns) for no saving that matters.
    pub fn create_scratch(dir: &Path) -> Result<Self> {
        Self::create_with(dir, None, Compression::UNCOMPRESSED)
    }

    fn create_with(
        dir: &Path,
        labels: Option<&LabelInfo>,
        compression: Compression,
    ) -> Result<Self> {
        Ok(DatasetWriter {
            graphs: TableWriter::create(
                dir.join(GRAPHS_FILE),
                graphs_schema(),
                metadata("graphs", &GLOBAL_FEATURES, labels),
                compression,
            )?,
            nodes: TableWriter::create(
                dir.join(NODES_FILE),
                nodes_schema(),
                metadata("nodes", &NODE_FEATURES, None),
                compression,
            )?,
            edges: TableWriter::create(
                dir.join(EDGES_FILE),
                edges_schema(),
                metadata("edges", &EDGE_FEATURES, None),
                compression,
            )?,
            next_graph_id: 0,
            in_row_group: 0,
        })
    }

    /// Append one session (or a run of its decisions); its decisions get the next graph ids.
    pub fn append(&mut self, session: &SessionGraphs) -> Result<()> {
        let batches = session_batches(session, self.next_graph_id)?;
        // Cut the batches where row groups end; each decision's node and edge rows are
        // contiguous and in decision order, so slices of the three tables line up.
        let (mut decision, mut node_row, mut edge_row) = (0, 0, 0);
        while decision < session.decisions.len() {
            let take =
                (ROW_GROUP_DECISIONS - self.in_row_group).min(session.decisions.len() - decision);
            let piece = &session.decisions[decision..decision + take];
            let node_rows: usize = piece.iter().map(|graph| graph.nodes.len()).sum();
            let edge_rows: usize = piece.iter().map(|graph| graph.edges.len()).sum();
            let graphs = batches.graphs.slice(decision, take);
            let nodes = batches.nodes.slice(node_row, node_rows);
            let edges = batches.edges.slice(edge_row, edge_rows);
            let row_group_full = self.in_row_group + take == ROW_GROUP_DECISIONS;
            // The tables are independent files; encoding and compressing them is most of a
            // merge's work, and with the merge the only thing left to do, it has the pool.
            let (graphs_and_nodes_written, edges_written) = rayon::join(
                || -> Result<()> {
                    self.graphs.write(&graphs, row_group_full)?;
                    self.nodes.write(&nodes, row_group_full)
                },
                || self.edges.write(&edges, row_group_full),
            );
            graphs_and_nodes_written?;
            edges_written?;
            (decision, node_row, edge_row) =
                (decision + take, node_row + node_rows, edge_row + edge_rows);
            self.in_row_group = (self.in_row_group + take) % ROW_GROUP_DECISIONS;
        }
        self.next_graph_id += session.decisions.len() as i64;
        Ok(())
    }

    pub fn finish(self) -> Result<TableRows> {
        Ok(TableRows {
            graphs: self.graphs.finish()?,
            nodes: self.nodes.finish()?,
            edges: self.edges.finish()?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::features::{edge_order, DecisionGraph, EdgeFeatures, GlobalFeatures, NodeFeatures};
    use parquet::file::reader::{FileReader, SerializedFileReader};

    fn session(id: &str, group_size: usize, decisions: usize) -> SessionGraphs {
        let graph = |decision_index| DecisionGraph {
            decision_index,
            log_time: 0,
            reason: None,
            turn_frames: 1,
            topic_index: 0,
            nodes: vec![NodeFeatures::default(); group_size],
            edges: edge_order(group_size)
                .into_iter()
                .map(|(source, target)| EdgeFeatures {
                    source,
                    target,
                    ..EdgeFeatures::default()
                })
                .collect(),
            global: GlobalFeatures::default(),
            robot_action: None,
        };
        SessionGraphs {
            session_id: id.into(),
            participants: (0..group_size).map(|p| format!("p{p}")).collect(),
            timing_known: true,
            decisions: (0..decisions as u32).map(graph).collect(),
            labels: Vec::new(),
        }
    }

    fn row_groups(path: &Path) -> Vec<i64> {
        let reader = SerializedFileReader::new(File::open(path).unwrap()).unwrap();
        let metadata = reader.metadata();
        metadata
            .row_groups()
            .iter()
            .map(|group| group.num_rows())
            .collect()
    }

    #[test]
    fn row_groups_hold_the_same_decisions_in_every_table() {
        // 100 decisions of a dyad, 300 of a triad, then 200 of a dyad, appended as they would
        // come from the merge: 600 decisions in all, cut at 256 and 512.
        let dir = tempfile::tempdir().unwrap();
        let mut writer = DatasetWriter::create(dir.path(), None).unwrap();
        for (id, group_size, decisions) in [("a", 2, 100), ("b", 3, 300), ("c", 2, 200)] {
            writer.append(&session(id, group_size, decisions)).unwrap();
        }
        let rows = writer.finish().unwrap();
        assert_eq!(rows.graphs, 600);
        // Row group 1: a's 100 decisions and b's first 156; 2: b's other 144 and c's first 112;
        // 3: c's last 88.
        assert_eq!(row_groups(&dir.path().join(GRAPHS_FILE)), [256, 256, 88]);
        assert_eq!(
            row_groups(&dir.path().join(NODES_FILE)),
            [100 * 2 + 156 * 3, 144 * 3 + 112 * 2, 88 * 2]
        );
        assert_eq!(
            row_groups(&dir.path().join(EDGES_FILE)),
            [100 * 2 + 156 * 6, 144 * 6 + 112 * 2, 88 * 2]
        );
    }
}
