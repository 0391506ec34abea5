//! Writing a dataset as the authors' CSV tree, a session at a time, into a staging folder that is
//! renamed into place.

use super::{
    edge_marker, folder_name, format_value, legacy_numbering, node_marker, Variant, CSV_FILE,
    GLOBAL_MARKER, NULLS_FILE, NULLS_HEADER, SESSION_ORDER_FILE,
};
use crate::dataset::staging::{read_one_version, unexpected_entry, OutputKind, Staging, DATASET};
use crate::dataset::{DatasetReader, Manifest, SessionGraphs};
use crate::model::ActionKind;
use anyhow::{bail, Context, Result};
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};
use std::fs::{self, File};
use std::io::{BufWriter, Write};
use std::path::Path;

/// Longest folder name most filesystems accept, in bytes.
const MAX_FOLDER_NAME: usize = 255;

/// What an export wrote.
#[derive(Debug, Clone, Serialize)]
pub struct ExportReport {
    pub variant: Variant,
    pub sessions: u64,
    /// Rows written (one per decision written).
    pub rows: u64,
    /// Topic questions left out (`what` variant only).
    pub left_out_topic_questions: u64,
    /// Null values written as 0.0, each listed in its session's `tgm_nulls.csv`.
    pub null_values: u64,
    /// Sessions with a `tgm_nulls.csv`.
    pub sessions_with_nulls: u64,
}

/// A tree [`export_legacy`] wrote: its session order file, and for each line of it a folder
/// holding only the CSV file and, where the session has nulls, its null list. The authors' released trees are not one (their order file sits a
/// level up), so `--force` never replaces them.
pub const EXPORTED_TREE: OutputKind = OutputKind {
    name: "a tree written by tgm export legacy",
    not_one: not_an_export,
};

fn not_an_export(dir: &Path) -> Option<String> {
    let order = match fs::read_to_string(dir.join(SESSION_ORDER_FILE)) {
        Ok(order) => order,
        Err(error) => return Some(format!("no {SESSION_ORDER_FILE} ({error})")),
    };
    let folders: BTreeSet<&str> = order.lines().collect();
    unexpected_entry(dir, |name, is_dir| {
        name == SESSION_ORDER_FILE || (is_dir && folders.contains(name))
    })
    .or_else(|| {
        folders.iter().find_map(|folder| {
            unexpected_entry(&dir.join(folder), |name, is_dir| {
                !is_dir && (name == CSV_FILE || name == NULLS_FILE)
            })
        })
    })
}

/// Export `dataset` to the CSV tree `out` (replacing it only with `replace`, and only a tree this
/// function wrote).
pub fn export_legacy(
    dataset: &Path,
    out: &Path,
    variant: Variant,
    replace: bool,
) -> Result<ExportReport> {
    let (staging, report) = read_one_version(dataset, &DATASET, || {
        let staging = Staging::begin(out, &EXPORTED_TREE, replace)?;
        let report = write_tree(dataset, staging.dir(), variant)?;
        Ok((staging, report))
    })?;
    staging.commit()?;
    Ok(report)
}

/// The CSV tree of `dataset` written into the folder `tree`.
fn write_tree(dataset: &Path, tree: &Path, variant: Variant) -> Result<ExportReport> {
    Manifest::read_verified(dataset)?;
    let mut reader = DatasetReader::open(dataset)?;
    let mut report = ExportReport {
        variant,
        sessions: 0,
        rows: 0,
        left_out_topic_questions: 0,
        null_values: 0,
        sessions_with_nulls: 0,
    };
    // Lower-cased folder name → session id: two ids may differ only in case, which a
    // case-insensitive filesystem would merge.
    let mut folders: BTreeMap<String, String> = BTreeMap::new();
    let mut order = String::new();
    while let Some(session) = reader.next_session()? {
        let folder = folder_name(&session.session_id);
        if folder.len() > MAX_FOLDER_NAME {
            bail!(
                "session {:?}: its folder name would be {} bytes long (at most {MAX_FOLDER_NAME})",
                session.session_id,
                folder.len()
            );
        }
        if let Some(other) = folders.insert(folder.to_lowercase(), session.session_id.clone()) {
            bail!(
                "sessions {other:?} and {:?} would share the folder {folder:?} (folder names \
                 are compared without case)",
                session.session_id
            );
        }
        let session_dir = tree.join(&folder);
        fs::create_dir(&session_dir)
            .with_context(|| format!("creating {}", session_dir.display()))?;
        let written = write_session(&session, variant, &session_dir)?;
        report.sessions += 1;
        report.rows += written.rows;
        report.left_out_topic_questions += written.left_out_topic_questions;
        report.null_values += written.null_values;
        report.sessions_with_nulls += u64::from(written.null_values > 0);
        order.push_str(&folder);
        order.push('\n');
    }
    let order_path = tree.join(SESSION_ORDER_FILE);
    fs::write(&order_path, order).with_context(|| format!("writing {}", order_path.display()))?;
    Ok(report)
}

/// What one session's folder holds.
struct WrittenSession {
    rows: u64,
    left_out_topic_questions: u64,
    null_values: u64,
}

/// One CSV row being written, with the 1-based columns of the nulls in it.
#[derive(Default)]
struct RowText {
    text: String,
    cells: usize,
    null_columns: Vec<usize>,
}

impl RowText {
    fn push(&mut self, cell: &str) {
        if self.cells > 0 {
            self.text.push(',');
        }
        self.text.push_str(cell);
        self.cells += 1;
    }

    fn push_values<const N: usize>(&mut self, values: [Option<f64>; N]) {
        for value in values {
            // Nulls as 0.0, as the authors' loader would make them with nan_to_num; the sidecar
            // says which they were.
            self.push(&format_value(value.unwrap_or(0.0)));
            if value.is_none() {
                self.null_columns.push(self.cells);
            }
        }
    }
}

/// Write one session's CSV into `folder`, and its `tgm_nulls.csv` when it has nulls.
fn write_session(
    session: &SessionGraphs,
    variant: Variant,
    folder: &Path,
) -> Result<WrittenSession> {
    if session.labels.len() != session.decisions.len() {
        bail!(
            "session {:?} is not labelled; run `tgm annotate` on the dataset first",
            session.session_id
        );
    }
    let path = folder.join(CSV_FILE);
    let file = File::create(&path).with_context(|| format!("creating {}", path.display()))?;
    let mut out = BufWriter::new(file);
    let group_size = session.group_size();
    let numbers = legacy_numbering(&session.decisions);
    let mut written = WrittenSession {
        rows: 0,
        left_out_topic_questions: 0,
        null_values: 0,
    };
    let mut nulls = format!("{NULLS_HEADER}\n");
    for ((decision, labels), (episode, index)) in
        session.decisions.iter().zip(&session.labels).zip(numbers)
    {
        let logged = decision.robot_action.map(|action| action.what);
        let action_type = match variant {
            Variant::Who => logged.map_or(0, |what| u32::from(what.number())),
            Variant::What => {
                if logged == Some(ActionKind::Topic) {
                    written.left_out_topic_questions += 1;
                    continue;
                }
                labels.what.with_context(|| {
                    format!(
                        "session {:?} decision {}: no y_what; run `tgm annotate` first",
                        session.session_id, decision.decision_index
                    )
                })?
            }
        };
        let mut row = RowText::default();
        for leading in [
            episode,
            index,
            group_size as u64,
            u64::from(action_type),
            u64::from(labels.who),
        ] {
            row.push(&leading.to_string());
        }
        for (node_index, node) in decision.nodes.iter().enumerate() {
            row.push(&node_marker(node_index));
            row.push_values(node.values());
        }
        for edge in &decision.edges {
            row.push(&edge_marker(edge.source, edge.target));
            row.push_values(edge.values());
        }
        row.push(GLOBAL_MARKER);
        row.push_values([
            Some(decision.global.gaze_change_share),
            Some(decision.global.group_balance),
        ]);
        row.text.push('\n');
        out.write_all(row.text.as_bytes())
            .with_context(|| format!("writing {}", path.display()))?;
        written.rows += 1;
        for column in &row.null_columns {
            nulls.push_str(&format!("{},{column}\n", written.rows));
        }
        written.null_values += row.null_columns.len() as u64;
    }
    out.into_inner()
        .map_err(|error| error.into_error())
        .and_then(|file| file.sync_all())
        .with_context(|| format!("writing {}", path.display()))?;
    if written.null_values > 0 {
        let nulls_path = folder.join(NULLS_FILE);
        fs::write(&nulls_path, nulls)
            .with_context(|| format!("writing {}", nulls_path.display()))?;
    }
    Ok(written)
}
