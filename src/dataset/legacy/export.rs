//! Writing a dataset as the authors' CSV tree, a session at a time, into a staging folder that is
//! renamed into place.

use super::{
    edge_marker, folder_name, format_value, legacy_numbering, node_marker, Variant, CSV_FILE,
    GLOBAL_MARKER, SESSION_ORDER_FILE,
};
use crate::dataset::staging::Staging;
use crate::dataset::{DatasetReader, SessionGraphs};
use crate::record::ActionKind;
use anyhow::{bail, Context, Result};
use serde::Serialize;
use std::collections::BTreeMap;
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
}

/// Export `dataset` to the CSV tree `out` (replacing it only with `replace`).
pub fn export_legacy(
    dataset: &Path,
    out: &Path,
    variant: Variant,
    replace: bool,
) -> Result<ExportReport> {
    let staging = Staging::begin(out, replace)?;
    let mut reader = DatasetReader::open(dataset)?;
    let mut report = ExportReport {
        variant,
        sessions: 0,
        rows: 0,
        left_out_topic_questions: 0,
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
        let session_dir = staging.dir().join(&folder);
        fs::create_dir(&session_dir)
            .with_context(|| format!("creating {}", session_dir.display()))?;
        let (rows, left_out) = write_session(&session, variant, &session_dir.join(CSV_FILE))?;
        report.sessions += 1;
        report.rows += rows;
        report.left_out_topic_questions += left_out;
        order.push_str(&folder);
        order.push('\n');
    }
    let order_path = staging.dir().join(SESSION_ORDER_FILE);
    fs::write(&order_path, order).with_context(|| format!("writing {}", order_path.display()))?;
    staging.commit()?;
    Ok(report)
}

/// Write one session's CSV; returns (rows written, topic questions left out).
fn write_session(session: &SessionGraphs, variant: Variant, path: &Path) -> Result<(u64, u64)> {
    if session.labels.len() != session.decisions.len() {
        bail!(
            "session {:?} is not labelled; run `tgm annotate` on the dataset first",
            session.session_id
        );
    }
    let file = File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut out = BufWriter::new(file);
    let group_size = session.group_size();
    let numbers = legacy_numbering(&session.decisions);
    let mut rows = 0u64;
    let mut left_out = 0u64;
    let mut line = String::new();
    for ((decision, labels), (episode, index)) in
        session.decisions.iter().zip(&session.labels).zip(numbers)
    {
        let logged = decision.robot_action.map(|action| action.what);
        let action_type = match variant {
            Variant::Who => logged.map_or(0, |what| u32::from(what.number())),
            Variant::What => {
                if logged == Some(ActionKind::Topic) {
                    left_out += 1;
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
        line.clear();
        line.push_str(&format!(
            "{episode},{index},{group_size},{action_type},{}",
            labels.who
        ));
        for (node_index, node) in decision.nodes.iter().enumerate() {
            line.push(',');
            line.push_str(&node_marker(node_index));
            push_values(&mut line, node.values());
        }
        for edge in &decision.edges {
            line.push(',');
            line.push_str(&edge_marker(edge.source, edge.target));
            push_values(&mut line, edge.values());
        }
        line.push(',');
        line.push_str(GLOBAL_MARKER);
        push_values(
            &mut line,
            [
                Some(decision.global.gaze_change_share),
                Some(decision.global.group_balance),
            ],
        );
        line.push('\n');
        out.write_all(line.as_bytes())
            .with_context(|| format!("writing {}", path.display()))?;
        rows += 1;
    }
    out.into_inner()
        .map_err(|error| error.into_error())
        .and_then(|file| file.sync_all())
        .with_context(|| format!("writing {}", path.display()))?;
    Ok((rows, left_out))
}

fn push_values<const N: usize>(line: &mut String, values: [Option<f64>; N]) {
    for value in values {
        line.push(',');
        // Nulls as 0, as the authors' loader would make them with nan_to_num.
        line.push_str(&format_value(value.unwrap_or(0.0)));
    }
}
