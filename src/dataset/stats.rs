//! Dataset-level statistics (`stats.json`, `tgm stats`), from lazy polars scans of the tables.
//!
//! What a researcher checks before training on a dataset: how many decisions per group size and
//! per session, how the labels are distributed there (`y_who` by node position, `y_what` by
//! class), how often each feature is null and how it is spread, theta, and what went wrong while
//! converting (the manifest's diagnostics, totalled). A `y_what` class that all but vanishes in
//! some group size is named in `warnings`.
//!
//! Memory: label counts read four columns of `graphs.parquet` (about 40 bytes a decision);
//! feature summaries read a table's feature columns together while they fit in
//! [`ONE_SCAN_BYTES`], and one at a time beyond (8 bytes a row), so memory follows the largest
//! table's row count, not its width.
//!
//! Determinism: every figure is a function of the tables' contents. Counts are exact; a float
//! summary is computed over the column as one contiguous chunk (polars sums in fixed stripes), so
//! it does not depend on thread count or how the scan split the file; maps are ordered by key.

use super::manifest::{LabelsEntry, Manifest};
use super::staging::{read_one_version, DATASET};
use super::{EDGES_FILE, GRAPHS_FILE, NODES_FILE};
use crate::features::{EDGE_FEATURES, GLOBAL_FEATURES, NODE_FEATURES};
use crate::record::diagnostics::{DiagnosticKind, Severity};
use crate::record::metadata::MAX_GROUP_SIZE;
use anyhow::{bail, Context, Result};
use polars::prelude::{
    col, len, DataFrame, DataType, IntoLazy, LazyFrame, PlRefPath, ScanArgsParquet,
};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// The `format` of `stats.json` and of `tgm stats --json`; bumped on any change a reader must
/// know about.
pub const STATS_FORMAT: &str = "tgm-stats/1";
pub const STATS_FILE: &str = "stats.json";

/// The `y_what` classes, 0-based (contract section 5).
pub const WHAT_CLASSES: [&str; 4] = ["look", "opinion", "ideas", "concerns"];
/// A `y_what` class below this share of a group size's labelled decisions is warned about.
pub const RARE_CLASS_SHARE: f64 = 0.05;
/// Fewer labelled decisions than this in a group size are too few to judge its class balance
/// (one class at 0 of 10 says little): the warning says so instead.
pub const MIN_LABELLED_FOR_BALANCE: u64 = 20;

/// Everything `stats.json` holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DatasetStats {
    /// [`STATS_FORMAT`].
    pub format: String,
    /// The manifest's `source`: `mcap` or `legacy-csv`.
    pub source: String,
    /// Rule and theta, as the manifest records them.
    pub labels: Option<LabelsEntry>,
    pub sessions: u64,
    pub decisions: u64,
    pub node_rows: u64,
    pub edge_rows: u64,
    /// One entry per group size, ascending.
    pub group_sizes: Vec<GroupStats>,
    /// One entry per session, by session id.
    pub by_session: Vec<SessionStats>,
    pub features: FeatureTables,
    pub diagnostics: DiagnosticTotals,
    /// Findings a person should see before training, such as a nearly vanishing class.
    pub warnings: Vec<String>,
}

/// How the labels of a set of decisions are distributed.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct LabelCounts {
    pub decisions: u64,
    /// `y_who[i]`: decisions addressed to the node at position `i`.
    pub y_who: Vec<u64>,
    /// Decisions without a `y_who` (an unlabelled dataset).
    pub y_who_null: u64,
    /// `y_what[c]`: decisions of class `c` (0 look, 1 opinion, 2 ideas, 3 concerns).
    pub y_what: [u64; 4],
    /// Decisions without a `y_what`: topic questions, or an unlabelled or `who` dataset.
    pub y_what_null: u64,
    /// `y_what[c]` over the decisions that have a `y_what`; all 0 when none has.
    pub y_what_share: [f64; 4],
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroupStats {
    pub group_size: usize,
    pub sessions: u64,
    #[serde(flatten)]
    pub labels: LabelCounts,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SessionStats {
    pub session_id: String,
    pub group_size: usize,
    #[serde(flatten)]
    pub labels: LabelCounts,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FeatureTables {
    pub node: Vec<FeatureSummary>,
    pub edge: Vec<FeatureSummary>,
    pub global: Vec<FeatureSummary>,
}

/// One feature column over every row of its table, nulls left out of the figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FeatureSummary {
    pub feature: String,
    pub rows: u64,
    pub nulls: u64,
    /// `nulls / rows` (0 for an empty table).
    pub null_share: f64,
    /// `None` where the column has no value.
    pub mean: Option<f64>,
    /// Population standard deviation (ddof 0), as the contract's feature statistics.
    pub std: Option<f64>,
    pub min: Option<f64>,
    /// Linear interpolation between the two middle values, as numpy's default.
    pub median: Option<f64>,
    pub max: Option<f64>,
}

/// The manifest's per-input diagnostics, added up.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DiagnosticTotals {
    pub inputs: u64,
    pub converted: u64,
    pub skipped: u64,
    /// One entry per kind, in the order of [`DiagnosticKind`] (as `inspect` lists them).
    pub kinds: Vec<DiagnosticTotal>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DiagnosticTotal {
    pub kind: DiagnosticKind,
    pub severity: Severity,
    /// Occurrences over all inputs.
    pub count: u64,
    /// Inputs with at least one.
    pub inputs: u64,
}

/// The node feature columns of `nodes.parquet`, in table order.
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

/// A lazy scan of one table of the dataset in `dir`. Paths are taken literally (no globbing),
/// so a folder named with `*` or `[` is not mistaken for a pattern.
pub fn scan(dir: &Path, file: &str) -> Result<LazyFrame> {
    let path = dir.join(file);
    let source = PlRefPath::try_from_path(&path)
        .with_context(|| format!("{}: not a path polars can read", path.display()))?;
    let args = ScanArgsParquet {
        glob: false,
        ..ScanArgsParquet::default()
    };
    LazyFrame::scan_parquet(source, args).with_context(|| format!("scanning {}", path.display()))
}

/// Run a query, naming the file it reads if it fails.
pub fn collect(query: LazyFrame, dir: &Path, file: &str) -> Result<DataFrame> {
    query
        .collect()
        .with_context(|| format!("reading {}", dir.join(file).display()))
}

/// A column of counts or ids as `u64`s (nulls refused).
fn u64_values(frame: &DataFrame, name: &str) -> Result<Vec<u64>> {
    let column = frame.column(name)?.cast(&DataType::UInt64)?;
    column
        .u64()?
        .iter()
        .map(|value| value.with_context(|| format!("a null {name}")))
        .collect()
}

/// A nullable integer column as `i64`s.
fn i64_values(frame: &DataFrame, name: &str) -> Result<Vec<Option<i64>>> {
    let column = frame.column(name)?.cast(&DataType::Int64)?;
    Ok(column.i64()?.iter().collect())
}

type SessionLabels = BTreeMap<(String, usize), LabelCounts>;
type GroupLabels = BTreeMap<usize, LabelCounts>;

/// Label counts per session (key `(session_id, group_size)`) and per group size, from one scan
/// of `graphs.parquet`'s key and label columns.
///
/// Counted here rather than by a polars group-by: the keys are a handful of sessions and sizes,
/// and polars partitions any group-by of more than 1,000 rows into per-thread hash tables, about
/// 9 MB on two cores (measured with massif on a 160-minute session's 1,101 decisions), which set
/// convert's resident peak. Reading the four columns costs about 40 bytes a decision.
fn label_counts(dir: &Path) -> Result<(SessionLabels, GroupLabels)> {
    let frame = collect(
        scan(dir, GRAPHS_FILE)?.select([
            col("session_id"),
            col("group_size"),
            col("y_who"),
            col("y_what"),
        ]),
        dir,
        GRAPHS_FILE,
    )?;
    let session_ids = frame
        .column("session_id")?
        .str()
        .with_context(|| format!("{GRAPHS_FILE}: session_id is not text"))?;
    let sizes = u64_values(&frame, "group_size")?;
    let who = i64_values(&frame, "y_who")?;
    let what = i64_values(&frame, "y_what")?;
    let mut sessions = SessionLabels::new();
    let mut groups = GroupLabels::new();
    for (row, session_id) in session_ids.iter().enumerate() {
        let session_id = session_id.with_context(|| format!("{GRAPHS_FILE}: a null session_id"))?;
        let size = sizes[row] as usize;
        if !(1..=MAX_GROUP_SIZE).contains(&size) {
            bail!("{GRAPHS_FILE}: group_size {size} is outside 1 to {MAX_GROUP_SIZE}");
        }
        let session = sessions.entry((session_id.to_string(), size)).or_default();
        session.add(who[row], what[row], size)?;
        groups
            .entry(size)
            .or_default()
            .add(who[row], what[row], size)?;
    }
    for ((_, size), labels) in sessions.iter_mut() {
        labels.finish(*size);
    }
    for (size, labels) in groups.iter_mut() {
        labels.finish(*size);
    }
    Ok((sessions, groups))
}

impl LabelCounts {
    /// Counts one decision of a group of `group_size` with these labels.
    fn add(&mut self, who: Option<i64>, what: Option<i64>, group_size: usize) -> Result<()> {
        match who {
            None => self.y_who_null += 1,
            Some(position) => {
                let Some(position) = usize::try_from(position)
                    .ok()
                    .filter(|&position| position < group_size)
                else {
                    bail!(
                        "{GRAPHS_FILE}: y_who {position} is not a node of a group of {group_size}"
                    );
                };
                if self.y_who.len() <= position {
                    self.y_who.resize(position + 1, 0);
                }
                self.y_who[position] += 1;
            }
        }
        match what {
            None => self.y_what_null += 1,
            Some(class) => {
                let Some(slot) = usize::try_from(class)
                    .ok()
                    .and_then(|class| self.y_what.get_mut(class))
                else {
                    bail!("{GRAPHS_FILE}: y_what {class} is not a class (0 to 3)");
                };
                *slot += 1;
            }
        }
        self.decisions += 1;
        Ok(())
    }

    /// Positions up to the group size are listed even where no decision went to them.
    fn finish(&mut self, group_size: usize) {
        if self.y_who.len() < group_size {
            self.y_who.resize(group_size, 0);
        }
        let labelled: u64 = self.y_what.iter().sum();
        if labelled > 0 {
            for (share, count) in self.y_what_share.iter_mut().zip(self.y_what) {
                *share = count as f64 / labelled as f64;
            }
        }
    }
}

/// Summary of one float column of a collected frame (any number of chunks).
pub fn summarise(frame: DataFrame, name: &str) -> Result<FeatureSummary> {
    let mut summaries = summarise_columns(frame, &[name])?;
    Ok(summaries.remove(0))
}

/// Summaries of float columns `names` of a collected frame, in one query.
fn summarise_columns(mut frame: DataFrame, names: &[&str]) -> Result<Vec<FeatureSummary>> {
    // One chunk per column, so sums do not depend on how the reader cut the columns.
    frame.rechunk_mut();
    // Feature names have no spaces, so no alias is another's.
    let figure = |name: &str, figure: &str| format!("{name} {figure}");
    let mut expressions = vec![len().alias("rows")];
    for &name in names {
        let column = col(name);
        expressions.extend([
            column.clone().null_count().alias(figure(name, "nulls")),
            column.clone().mean().alias(figure(name, "mean")),
            column.clone().std(0).alias(figure(name, "std")),
            column.clone().min().alias(figure(name, "min")),
            column.clone().median().alias(figure(name, "median")),
            column.max().alias(figure(name, "max")),
        ]);
    }
    let figures = frame
        .lazy()
        .select(expressions)
        .collect()
        .with_context(|| format!("summarising {}", names.join(", ")))?;
    let rows = u64_values(&figures, "rows")?[0];
    let float = |name: &str, which: &str| -> Result<Option<f64>> {
        let values = figures
            .column(&figure(name, which))?
            .cast(&DataType::Float64)?;
        Ok(values.f64()?.get(0))
    };
    names
        .iter()
        .map(|&name| {
            let nulls = u64_values(&figures, &figure(name, "nulls"))?[0];
            Ok(FeatureSummary {
                feature: name.to_string(),
                rows,
                nulls,
                null_share: if rows == 0 {
                    0.0
                } else {
                    nulls as f64 / rows as f64
                },
                mean: float(name, "mean")?,
                std: float(name, "std")?,
                min: float(name, "min")?,
                median: float(name, "median")?,
                max: float(name, "max")?,
            })
        })
        .collect()
}

/// A table whose feature columns take at most this much memory (reckoned at 9 bytes a value:
/// 8, and a byte for its validity where polars keeps a bit) is read in one scan and summarised in one query; a larger one a column at a time, so
/// memory holds one column of a large dataset, not its table. Each scan is mostly polars' fixed
/// cost of planning and opening the file, some 0.1 ms: read by column, the card of a
/// one-session dataset took 80 queries and about 11 ms of CPU, a sixth of a short convert's.
const ONE_SCAN_BYTES: u64 = 16 << 20;

/// Each feature column of a table: all at once when they fit in [`ONE_SCAN_BYTES`], else each
/// read alone, on the current rayon pool (at the end of a conversion nothing else is left to run).
fn table_summaries(dir: &Path, file: &str, columns: &[&str]) -> Result<Vec<FeatureSummary>> {
    table_summaries_within(dir, file, columns, ONE_SCAN_BYTES)
}

/// [`table_summaries`] with `one_scan_bytes` for [`ONE_SCAN_BYTES`].
fn table_summaries_within(
    dir: &Path,
    file: &str,
    columns: &[&str],
    one_scan_bytes: u64,
) -> Result<Vec<FeatureSummary>> {
    let path = dir.join(file);
    let context = || format!("{}", path.display());
    let rows = table_rows(&path).with_context(context)?;
    if rows.saturating_mul(columns.len() as u64).saturating_mul(9) <= one_scan_bytes {
        let all = columns.iter().map(|&name| col(name)).collect::<Vec<_>>();
        let frame = collect(scan(dir, file)?.select(all), dir, file)?;
        return summarise_columns(frame, columns).with_context(context);
    }
    columns
        .par_iter()
        .map(|&name| {
            let frame = collect(scan(dir, file)?.select([col(name)]), dir, file)?;
            summarise(frame, name).with_context(context)
        })
        .collect()
}

/// The row count a Parquet file's footer gives.
fn table_rows(path: &Path) -> Result<u64> {
    use parquet::file::reader::{FileReader, SerializedFileReader};
    let file = std::fs::File::open(path).context("opening")?;
    let reader = SerializedFileReader::new(file).context("reading the Parquet footer")?;
    let rows = reader.metadata().file_metadata().num_rows();
    u64::try_from(rows).with_context(|| format!("the footer gives {rows} rows"))
}

fn diagnostic_totals(manifest: &Manifest) -> DiagnosticTotals {
    let mut kinds: BTreeMap<DiagnosticKind, DiagnosticTotal> = BTreeMap::new();
    for input in &manifest.inputs {
        for diagnostic in &input.diagnostics {
            let total = kinds
                .entry(diagnostic.kind)
                .or_insert_with(|| DiagnosticTotal {
                    kind: diagnostic.kind,
                    severity: diagnostic.severity,
                    count: 0,
                    inputs: 0,
                });
            total.count += diagnostic.count;
            total.inputs += 1;
        }
    }
    let converted = manifest
        .inputs
        .iter()
        .filter(|input| input.status == super::manifest::InputStatus::Converted)
        .count() as u64;
    DiagnosticTotals {
        inputs: manifest.inputs.len() as u64,
        converted,
        skipped: manifest.inputs.len() as u64 - converted,
        kinds: kinds.into_values().collect(),
    }
}

/// The group sizes where a `y_what` class is under [`RARE_CLASS_SHARE`] of the labelled
/// decisions, and those with too few labelled decisions to tell, in words.
fn rare_class_warnings(groups: &[GroupStats]) -> Vec<String> {
    let mut warnings = Vec::new();
    for group in groups {
        let labelled: u64 = group.labels.y_what.iter().sum();
        if labelled == 0 {
            continue;
        }
        if labelled < MIN_LABELLED_FOR_BALANCE {
            warnings.push(format!(
                "groups of {}: only {labelled} labelled decisions, too few to judge the y_what class balance",
                group.group_size
            ));
            continue;
        }
        for (class, (&count, &share)) in group
            .labels
            .y_what
            .iter()
            .zip(&group.labels.y_what_share)
            .enumerate()
        {
            if share < RARE_CLASS_SHARE {
                warnings.push(format!(
                    "groups of {}: y_what {class} ({}) is {count} of {labelled} labelled decisions ({:.1} %)",
                    group.group_size,
                    WHAT_CLASSES[class],
                    100.0 * share
                ));
            }
        }
    }
    warnings
}

impl DatasetStats {
    /// The statistics of the finished dataset at `dataset`, from its tables and manifest, of
    /// one version of it (a dataset left moved aside by a killed run is put back first), as
    /// every command that reads one does ([`read_one_version`]).
    pub fn of_dataset(dataset: &Path) -> Result<DatasetStats> {
        read_one_version(dataset, &DATASET, || {
            let manifest = Manifest::read_verified(dataset)?;
            DatasetStats::compute(dataset, &manifest)
        })
    }

    /// The statistics of the dataset whose tables are in `dir` and whose manifest is `manifest`
    /// (`dir` may be a staging folder whose manifest is not written yet).
    pub fn compute(dir: &Path, manifest: &Manifest) -> Result<DatasetStats> {
        let (sessions, groups) = label_counts(dir)?;
        let mut sessions_per_size: BTreeMap<usize, u64> = BTreeMap::new();
        for (_, size) in sessions.keys() {
            *sessions_per_size.entry(*size).or_default() += 1;
        }
        let group_sizes: Vec<GroupStats> = groups
            .into_iter()
            .map(|(group_size, labels)| GroupStats {
                group_size,
                sessions: sessions_per_size.get(&group_size).copied().unwrap_or(0),
                labels,
            })
            .collect();
        let by_session: Vec<SessionStats> = sessions
            .into_iter()
            .map(|((session_id, group_size), labels)| SessionStats {
                session_id,
                group_size,
                labels,
            })
            .collect();
        let features = FeatureTables {
            node: table_summaries(dir, NODES_FILE, &node_columns())?,
            edge: table_summaries(dir, EDGES_FILE, &edge_columns())?,
            global: table_summaries(dir, GRAPHS_FILE, &global_columns())?,
        };
        let rows = |summaries: &[FeatureSummary]| summaries.first().map_or(0, |s| s.rows);
        let warnings = rare_class_warnings(&group_sizes);
        Ok(DatasetStats {
            format: STATS_FORMAT.to_string(),
            source: manifest.source.clone(),
            labels: manifest.labels.clone(),
            sessions: by_session.len() as u64,
            decisions: group_sizes.iter().map(|g| g.labels.decisions).sum(),
            node_rows: rows(&features.node),
            edge_rows: rows(&features.edge),
            group_sizes,
            by_session,
            features,
            diagnostics: diagnostic_totals(manifest),
            warnings,
        })
    }

    /// `stats.json`'s text: pretty JSON, one trailing newline.
    pub fn to_json(&self) -> Result<String> {
        let mut text = serde_json::to_string_pretty(self)?;
        text.push('\n');
        Ok(text)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use polars::prelude::{Column, NamedFrom, Series};
    use std::sync::Arc;

    fn frame(values: &[Option<f64>]) -> DataFrame {
        let series = Series::new("x".into(), values);
        DataFrame::new(values.len(), vec![Column::from(series)]).unwrap()
    }

    #[test]
    fn a_summary_leaves_nulls_out() {
        // 1, 2, 4 and a null: mean 7/3; population variance (16/9 + 1/9 + 25/9) / 3 = 14/9;
        // median 2 (the middle of three values).
        let summary = summarise(frame(&[Some(1.0), None, Some(2.0), Some(4.0)]), "x").unwrap();
        assert_eq!(summary.rows, 4);
        assert_eq!(summary.nulls, 1);
        assert_eq!(summary.null_share, 0.25);
        assert!((summary.mean.unwrap() - 7.0 / 3.0).abs() < 1e-15);
        assert!((summary.std.unwrap() - (14.0f64 / 9.0).sqrt()).abs() < 1e-15);
        assert_eq!(summary.min, Some(1.0));
        assert_eq!(summary.median, Some(2.0));
        assert_eq!(summary.max, Some(4.0));
    }

    #[test]
    fn an_even_count_median_interpolates() {
        let summary = summarise(frame(&[Some(1.0), Some(2.0), Some(4.0), Some(8.0)]), "x").unwrap();
        assert_eq!(summary.median, Some(3.0));
    }

    #[test]
    fn a_column_without_values_has_no_figures() {
        let summary = summarise(frame(&[None, None]), "x").unwrap();
        assert_eq!(
            (summary.rows, summary.nulls, summary.null_share),
            (2, 2, 1.0)
        );
        assert_eq!(
            (summary.mean, summary.std, summary.median),
            (None, None, None)
        );
    }

    /// A table of two float columns in three row groups: `a` = 1, 2, null, 4, 8 and `b` = null,
    /// null, 3, 3, 6.
    fn two_column_table(dir: &Path) {
        use arrow::array::{ArrayRef, Float64Array};
        use arrow::record_batch::RecordBatch;
        use parquet::arrow::ArrowWriter;
        use parquet::file::properties::WriterProperties;
        let a: ArrayRef = Arc::new(Float64Array::from(vec![
            Some(1.0),
            Some(2.0),
            None,
            Some(4.0),
            Some(8.0),
        ]));
        let b: ArrayRef = Arc::new(Float64Array::from(vec![
            None,
            None,
            Some(3.0),
            Some(3.0),
            Some(6.0),
        ]));
        let batch = RecordBatch::try_from_iter([("a", a), ("b", b)]).unwrap();
        let file = std::fs::File::create(dir.join("table.parquet")).unwrap();
        let properties = WriterProperties::builder()
            .set_max_row_group_row_count(Some(2))
            .build();
        let mut writer = ArrowWriter::try_new(file, batch.schema(), Some(properties)).unwrap();
        writer.write(&batch).unwrap();
        writer.close().unwrap();
    }

    #[test]
    fn a_table_read_in_one_scan_or_by_column_gives_the_same_figures() {
        let dir = tempfile::tempdir().unwrap();
        two_column_table(dir.path());
        let columns = ["a", "b"];
        let one_scan =
            table_summaries_within(dir.path(), "table.parquet", &columns, u64::MAX).unwrap();
        let by_column = table_summaries_within(dir.path(), "table.parquet", &columns, 0).unwrap();
        assert_eq!(one_scan, by_column);
        // a: 1, 2, 4, 8: mean 15/4, median (2 + 4) / 2 = 3; b: 3, 3, 6: mean 4, median 3,
        // population variance (1 + 1 + 4) / 3 = 2.
        let [a, b] = [&one_scan[0], &one_scan[1]];
        assert_eq!((a.rows, a.nulls, b.rows, b.nulls), (5, 1, 5, 2));
        assert_eq!(
            (a.mean, a.median, a.min, a.max),
            (Some(3.75), Some(3.0), Some(1.0), Some(8.0))
        );
        assert_eq!(
            (b.mean, b.median, b.min, b.max),
            (Some(4.0), Some(3.0), Some(3.0), Some(6.0))
        );
        assert!((b.std.unwrap() - 2f64.sqrt()).abs() < 1e-15);
        assert_eq!(b.null_share, 0.4);
    }

    #[test]
    fn a_class_under_five_percent_is_warned_about() {
        let mut labels = LabelCounts {
            y_what: [1, 19, 40, 40],
            ..LabelCounts::default()
        };
        labels.finish(4);
        assert_eq!(labels.y_what_share, [0.01, 0.19, 0.4, 0.4]);
        assert_eq!(labels.y_who, vec![0; 4]);
        let warnings = rare_class_warnings(&[GroupStats {
            group_size: 4,
            sessions: 1,
            labels,
        }]);
        assert_eq!(
            warnings,
            vec!["groups of 4: y_what 0 (look) is 1 of 100 labelled decisions (1.0 %)"]
        );
    }

    #[test]
    fn too_few_labelled_decisions_are_said_to_be_too_few() {
        let mut labels = LabelCounts {
            y_what: [0, 1, 2, 3],
            ..LabelCounts::default()
        };
        labels.finish(2);
        let warnings = rare_class_warnings(&[GroupStats {
            group_size: 2,
            sessions: 1,
            labels,
        }]);
        assert_eq!(
            warnings,
            vec![
                "groups of 2: only 6 labelled decisions, too few to judge the y_what class balance"
            ]
        );
    }
}
