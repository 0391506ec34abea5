//! Applying an annotation rule to stored sessions, and relabelling a finished dataset in place.

use super::card::write_card;
use super::manifest::{table_outputs, LabelsEntry};
use super::reader::add_pitch_means;
use super::staging::{restore_interrupted, Staging, DATASET};
use super::writer::{LabelInfo, TableRows};
use super::{DatasetReader, DatasetWriter, Manifest, SessionGraphs};
use crate::annotate::{annotate_graph, Labels, PitchMean, Rule};
use anyhow::Result;
use std::path::Path;

/// Decisions read, labelled and written at a time: labels depend on one decision and theta only,
/// so sessions go through in pieces and memory does not follow a session's length.
pub const CHUNK_DECISIONS: usize = 256;

/// How theta was chosen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Threshold {
    /// The mean of `pitch_mean` over every non-null node row of the dataset.
    DatasetMean,
    Given(f64),
}

impl Threshold {
    /// Resolve against the running mean of the dataset's node-row pitch means (taken in dataset
    /// order, so the result is reproducible). A dataset with no voiced node rows has no mean:
    /// theta is then +inf, so no pitch counts as high — the same as a null pitch.
    pub fn resolve(self, pitch_mean: &PitchMean) -> LabelsTheta {
        match self {
            Threshold::Given(theta) => LabelsTheta {
                theta,
                source: "given",
            },
            Threshold::DatasetMean => LabelsTheta {
                theta: pitch_mean.value().unwrap_or(f64::INFINITY),
                source: "dataset_mean",
            },
        }
    }

    /// Resolve against the node rows of one session's decisions (a recording labelled alone, as
    /// `tgm report` and `tgm overlay` do).
    pub fn resolve_for(self, graphs: &[crate::features::DecisionGraph]) -> LabelsTheta {
        let mut pitch_mean = PitchMean::default();
        for graph in graphs {
            pitch_mean.extend(graph.nodes.iter().map(|node| node.pitch_mean));
        }
        self.resolve(&pitch_mean)
    }
}

pub struct LabelsTheta {
    pub theta: f64,
    pub source: &'static str,
}

/// Label every decision of a session (replacing earlier labels).
fn label_session(session: &mut SessionGraphs, rule: Rule, theta: f64) {
    session.labels = session
        .decisions
        .iter()
        .map(|decision| annotate_graph(rule, decision, theta))
        .collect();
}

/// What relabelling changed, counted against the labels the dataset held.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LabelChanges {
    /// Decisions relabelled (all of them).
    pub decisions: u64,
    /// Labelled decisions whose `y_who` changed.
    pub who: u64,
    /// Labelled decisions whose `y_what` changed (null at topic questions, before and after).
    pub what: u64,
    /// Decisions that had no labels before.
    pub unlabelled: u64,
}

impl LabelChanges {
    fn add(&mut self, before: &[Labels], after: &[Labels]) {
        self.decisions += after.len() as u64;
        if before.len() != after.len() {
            self.unlabelled += after.len() as u64;
            return;
        }
        for (old, new) in before.iter().zip(after) {
            self.who += u64::from(old.who != new.who);
            self.what += u64::from(old.what != new.what);
        }
    }
}

/// A relabelled dataset: its new manifest and what changed.
#[derive(Debug, Clone)]
pub struct Relabelled {
    pub manifest: Manifest,
    pub changes: LabelChanges,
}

/// What [`merge_and_label`] wrote.
pub struct Merged {
    /// The manifest's labels entry.
    pub labels: LabelsEntry,
    /// The tables' row counts.
    pub rows: TableRows,
    /// The labels that changed, against those the sources held.
    pub changes: LabelChanges,
}

/// Label the decisions of `sources` (folders holding the three tables: convert's per-session
/// parts, or a finished dataset) and write them, in the order given, as the tables of
/// `destination`. Theta is taken over all the sources first, in that order, since it is a mean
/// over the whole dataset; nodes and edges come out as they went in (same rows, same writer).
pub fn merge_and_label(
    sources: &[&Path],
    destination: &Path,
    rule: Rule,
    threshold: Threshold,
) -> Result<Merged> {
    // Pass 1: theta, from the one column it needs.
    let mut pitch_mean = PitchMean::default();
    for source in sources {
        add_pitch_means(source, &mut pitch_mean)?;
    }
    let resolved = threshold.resolve(&pitch_mean);

    // Pass 2: every decision, labelled, a chunk at a time.
    let label_info = LabelInfo {
        rule: rule.id().to_string(),
        theta: resolved.theta,
    };
    let mut writer = DatasetWriter::create(destination, Some(&label_info))?;
    let mut changes = LabelChanges::default();
    for source in sources {
        let mut reader = DatasetReader::open(source)?;
        while let Some(mut session) = reader.next_chunk(CHUNK_DECISIONS)? {
            let before = std::mem::take(&mut session.labels);
            label_session(&mut session, rule, resolved.theta);
            changes.add(&before, &session.labels);
            writer.append(&session)?;
        }
    }
    let labels = LabelsEntry {
        rule: rule.id().to_string(),
        theta: resolved.theta.is_finite().then_some(resolved.theta),
        theta_source: resolved.source.to_string(),
    };
    Ok(Merged {
        labels,
        rows: writer.finish()?,
        changes,
    })
}

/// Relabel a finished dataset in place, crash-safe: the relabelled tables and manifest are
/// written into a staging folder that replaces the dataset (see [`super::staging`]).
pub fn relabel_dataset(dataset: &Path, rule: Rule, threshold: Threshold) -> Result<Relabelled> {
    restore_interrupted(dataset, &DATASET)?;
    // Taken before anything is read, so no other run replaces the dataset while it is.
    let staging = Staging::begin(dataset, &DATASET, true)?;
    let mut manifest = Manifest::read_verified(dataset)?;
    let merged = merge_and_label(&[dataset], staging.dir(), rule, threshold)?;
    let rows = merged.rows;
    manifest.labels = Some(merged.labels);
    manifest.outputs = table_outputs(staging.dir(), [rows.graphs, rows.nodes, rows.edges])?;
    manifest
        .outputs
        .extend(write_card(staging.dir(), &manifest)?);
    manifest.write(staging.dir())?;
    staging.commit()?;
    Ok(Relabelled {
        manifest,
        changes: merged.changes,
    })
}
