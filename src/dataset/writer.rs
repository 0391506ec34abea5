//! Streaming writer of the three tables: sessions are appended one at a time, in order.

use super::tables::{edges_schema, graphs_schema, nodes_schema, session_batches};
use super::{SessionGraphs, EDGES_FILE, FORMAT_VERSION, GRAPHS_FILE, NODES_FILE};
use crate::features::{EDGE_FEATURES, GLOBAL_FEATURES, NODE_FEATURES};
use anyhow::{Context, Result};
use arrow::datatypes::{DataType, SchemaRef};
use parquet::arrow::ArrowWriter;
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;
use parquet::schema::types::ColumnPath;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// Rows per row group, and its encoded size: whichever comes first closes the row group, so
/// the writer's buffer stays a few MB however many decisions a session or batch has, while row
/// groups stay large enough for good compression and fast scans.
const ROW_GROUP_ROWS: usize = 65_536;
const ROW_GROUP_BYTES: usize = 4 * 1024 * 1024;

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
    fn create(path: PathBuf, schema: SchemaRef, metadata: Vec<KeyValue>) -> Result<Self> {
        let file = File::create(&path).with_context(|| format!("creating {}", path.display()))?;
        let mut properties = WriterProperties::builder()
            .set_compression(Compression::ZSTD(ZstdLevel::try_new(3)?))
            .set_max_row_group_row_count(Some(ROW_GROUP_ROWS))
            .set_max_row_group_bytes(Some(ROW_GROUP_BYTES))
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

    fn write(&mut self, batch: &arrow::array::RecordBatch) -> Result<()> {
        self.rows += batch.num_rows() as u64;
        self.writer
            .write(batch)
            .with_context(|| format!("writing {}", self.path.display()))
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
}

impl DatasetWriter {
    pub fn create(dir: &Path, labels: Option<&LabelInfo>) -> Result<Self> {
        Ok(DatasetWriter {
            graphs: TableWriter::create(
                dir.join(GRAPHS_FILE),
                graphs_schema(),
                metadata("graphs", &GLOBAL_FEATURES, labels),
            )?,
            nodes: TableWriter::create(
                dir.join(NODES_FILE),
                nodes_schema(),
                metadata("nodes", &NODE_FEATURES, None),
            )?,
            edges: TableWriter::create(
                dir.join(EDGES_FILE),
                edges_schema(),
                metadata("edges", &EDGE_FEATURES, None),
            )?,
            next_graph_id: 0,
        })
    }

    /// Append one session; its decisions get the next graph ids.
    pub fn append(&mut self, session: &SessionGraphs) -> Result<()> {
        let batches = session_batches(session, self.next_graph_id)?;
        self.graphs.write(&batches.graphs)?;
        self.nodes.write(&batches.nodes)?;
        self.edges.write(&batches.edges)?;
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
