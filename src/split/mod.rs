//! Splits by session and normalisation statistics (contract section 8).
//!
//! Sessions, never single decisions, go to a split. Each scheme starts from the sessions sorted
//! by id and shuffles them with the crate's seeded generator ([`crate::rng`]), so an assignment
//! depends on the seed and the dataset alone (not on hash order, thread count or platform).
//!
//! - `paper`: groups of four and larger → `test_unseen_size`; of the rest, ⌈10 %⌉ of the sessions → `test`,
//!   ⌈1/6⌉ of the remainder → `validation`, the others → `train` (the authors' code uses
//!   scikit-learn's `train_test_split`, which rounds the held-out share up the same way).
//! - `dyad`, `triad`, `mix` (Table I of the paper): 12 sessions (12 dyads, 12 triads, or 6 of each)
//!   → `cross_validation`, dealt into `--folds` folds (default 6, so 10 train + 2 validation per
//!   fold; `mix` deals dyads and triads separately so each fold holds both); the sizes the subset
//!   leaves out (triads and groups of four and larger for `dyad`; dyads and groups of four and
//!   larger for `triad`; the other dyads and triads and the groups of four and larger for `mix`) →
//!   `test`; other sessions → `unused`.
//! - `kfold`: every session → `cross_validation`, dealt into `--folds` folds (default 5).
//!
//! Normalisation statistics ([`stats`]) come from the training sessions only: the `train` split,
//! or, for a cross-validation scheme, every fold's complement within `cross_validation`.

pub mod stats;

use crate::dataset::manifest::hash_file;
use crate::dataset::staging::{read_one_version, DATASET};
use crate::dataset::{Manifest, MANIFEST_FILE};
use crate::rng::Rng;
use anyhow::{bail, ensure, Result};
use serde::Serialize;
use stats::{Normalisation, Tables};
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// Version of the splits file's layout.
pub const SPLITS_FORMAT_VERSION: u32 = 1;

/// Sessions per Table I subset (10 train + 2 validation).
const TABLE_ONE_SESSIONS: usize = 12;
/// Folds of the paper's cross-validation.
const TABLE_ONE_FOLDS: usize = 6;
const DEFAULT_KFOLD_FOLDS: usize = 5;
/// The smallest group size held out as "unseen": the paper trains on dyads and triads only, so
/// every larger group is a size the models have not seen.
const SMALLEST_UNSEEN_GROUP_SIZE: usize = 4;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Scheme {
    Paper,
    Dyad,
    Triad,
    Mix,
    Kfold,
}

impl Scheme {
    pub fn name(self) -> &'static str {
        match self {
            Scheme::Paper => "paper",
            Scheme::Dyad => "dyad",
            Scheme::Triad => "triad",
            Scheme::Mix => "mix",
            Scheme::Kfold => "kfold",
        }
    }

    /// The number of folds used when none is given; `None` for a scheme without folds.
    pub fn default_folds(self) -> Option<usize> {
        match self {
            Scheme::Paper => None,
            Scheme::Dyad | Scheme::Triad | Scheme::Mix => Some(TABLE_ONE_FOLDS),
            Scheme::Kfold => Some(DEFAULT_KFOLD_FOLDS),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Split {
    Train,
    Validation,
    Test,
    TestUnseenSize,
    CrossValidation,
    Unused,
}

impl Split {
    pub const ALL: [Split; 6] = [
        Split::Train,
        Split::Validation,
        Split::Test,
        Split::TestUnseenSize,
        Split::CrossValidation,
        Split::Unused,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Validation => "validation",
            Split::Test => "test",
            Split::TestUnseenSize => "test_unseen_size",
            Split::CrossValidation => "cross_validation",
            Split::Unused => "unused",
        }
    }
}

/// What a split needs to know of a session.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SessionSummary {
    pub session_id: String,
    pub group_size: usize,
    pub decisions: u64,
}

/// One session's place.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Assignment {
    pub session_id: String,
    pub group_size: usize,
    pub decisions: u64,
    pub split: Split,
    /// The fold (0-based) of a `cross_validation` session: it validates in that fold.
    pub fold: Option<usize>,
}

/// Deal `sessions` into `folds` folds as numpy's `array_split` does: the first `len % folds`
/// folds get one more.
fn deal(sessions: &[usize], folds: usize) -> Vec<Vec<usize>> {
    let base = sessions.len() / folds;
    let extra = sessions.len() % folds;
    let mut dealt = Vec::with_capacity(folds);
    let mut start = 0;
    for fold in 0..folds {
        let size = base + usize::from(fold < extra);
        dealt.push(sessions[start..start + size].to_vec());
        start += size;
    }
    dealt
}

/// Assign every session (any order in; out in session-id order) to a split.
pub fn assign(
    sessions: &[SessionSummary],
    scheme: Scheme,
    seed: u64,
    folds: Option<usize>,
) -> Result<Vec<Assignment>> {
    let mut sorted: Vec<&SessionSummary> = sessions.iter().collect();
    sorted.sort_by(|a, b| a.session_id.cmp(&b.session_id));
    for pair in sorted.windows(2) {
        ensure!(
            pair[0].session_id != pair[1].session_id,
            "session {:?} appears twice in the dataset",
            pair[0].session_id
        );
    }
    let folds = match (scheme.default_folds(), folds) {
        (None, Some(_)) => bail!("--folds does not apply to the {} scheme", scheme.name()),
        (None, None) => None,
        (Some(default), given) => Some(given.unwrap_or(default)),
    };
    if let Some(folds) = folds {
        ensure!(folds >= 2, "--folds must be at least 2");
    }
    let mut rng = Rng::new(seed);
    let mut places: Vec<(Split, Option<usize>)> = vec![(Split::Unused, None); sorted.len()];
    // Indices (into `sorted`) of the sessions of one group size, shuffled.
    let of_size = |size: usize, rng: &mut Rng| -> Vec<usize> {
        let mut indices: Vec<usize> = (0..sorted.len())
            .filter(|&index| sorted[index].group_size == size)
            .collect();
        rng.shuffle(&mut indices);
        indices
    };
    match scheme {
        Scheme::Paper => {
            let mut rest: Vec<usize> = Vec::new();
            for (index, session) in sorted.iter().enumerate() {
                if session.group_size >= SMALLEST_UNSEEN_GROUP_SIZE {
                    places[index] = (Split::TestUnseenSize, None);
                } else {
                    rest.push(index);
                }
            }
            rng.shuffle(&mut rest);
            let test = rest.len().div_ceil(10);
            let validation = (rest.len() - test).div_ceil(6);
            for (position, &index) in rest.iter().enumerate() {
                let split = if position < test {
                    Split::Test
                } else if position < test + validation {
                    Split::Validation
                } else {
                    Split::Train
                };
                places[index] = (split, None);
            }
        }
        Scheme::Dyad | Scheme::Triad | Scheme::Mix => {
            let folds = folds.unwrap_or(TABLE_ONE_FOLDS);
            let dyads = of_size(2, &mut rng);
            let triads = of_size(3, &mut rng);
            let larger: Vec<usize> = (0..sorted.len())
                .filter(|&index| sorted[index].group_size >= SMALLEST_UNSEEN_GROUP_SIZE)
                .collect();
            let (per_dyads, per_triads) = match scheme {
                Scheme::Dyad => (TABLE_ONE_SESSIONS, 0),
                Scheme::Triad => (0, TABLE_ONE_SESSIONS),
                _ => (TABLE_ONE_SESSIONS / 2, TABLE_ONE_SESSIONS / 2),
            };
            ensure!(
                dyads.len() >= per_dyads && triads.len() >= per_triads,
                "the {} scheme needs {per_dyads} dyad(s) and {per_triads} triad(s); the dataset \
                 has {} and {}",
                scheme.name(),
                dyads.len(),
                triads.len()
            );
            ensure!(
                folds <= per_dyads.max(per_triads),
                "--folds {folds} is more than the {} sessions of a size to deal",
                per_dyads.max(per_triads)
            );
            for (fold, members) in deal(&dyads[..per_dyads], folds).into_iter().enumerate() {
                for index in members {
                    places[index] = (Split::CrossValidation, Some(fold));
                }
            }
            for (fold, members) in deal(&triads[..per_triads], folds).into_iter().enumerate() {
                for index in members {
                    places[index] = (Split::CrossValidation, Some(fold));
                }
            }
            // Table I tests on the sizes a subset leaves out; Set Dyad keeps its other dyads out
            // of the test (it lists only triads and the group of four).
            let test_dyads = scheme != Scheme::Dyad;
            for &index in dyads[per_dyads..].iter().filter(|_| test_dyads) {
                places[index] = (Split::Test, None);
            }
            let test_triads = scheme != Scheme::Triad;
            for &index in triads[per_triads..].iter().filter(|_| test_triads) {
                places[index] = (Split::Test, None);
            }
            for index in larger {
                places[index] = (Split::Test, None);
            }
        }
        Scheme::Kfold => {
            let folds = folds.unwrap_or(DEFAULT_KFOLD_FOLDS);
            ensure!(
                folds <= sorted.len(),
                "--folds {folds} is more than the dataset's {} session(s)",
                sorted.len()
            );
            let mut all: Vec<usize> = (0..sorted.len()).collect();
            rng.shuffle(&mut all);
            for (fold, members) in deal(&all, folds).into_iter().enumerate() {
                for index in members {
                    places[index] = (Split::CrossValidation, Some(fold));
                }
            }
        }
    }
    Ok(sorted
        .iter()
        .zip(places)
        .map(|(session, (split, fold))| Assignment {
            session_id: session.session_id.clone(),
            group_size: session.group_size,
            decisions: session.decisions,
            split,
            fold,
        })
        .collect())
}

/// The training sets whose statistics a scheme needs: (fold, session ids), fold `None` for the
/// plain `train` split.
pub fn training_sets(
    assignments: &[Assignment],
    folds: Option<usize>,
) -> Vec<(Option<usize>, Vec<String>)> {
    match folds {
        None => vec![(
            None,
            assignments
                .iter()
                .filter(|a| a.split == Split::Train)
                .map(|a| a.session_id.clone())
                .collect(),
        )],
        Some(folds) => (0..folds)
            .map(|fold| {
                (
                    Some(fold),
                    assignments
                        .iter()
                        .filter(|a| a.split == Split::CrossValidation && a.fold != Some(fold))
                        .map(|a| a.session_id.clone())
                        .collect(),
                )
            })
            .collect(),
    }
}

/// Sessions and decisions of one split.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SplitSize {
    pub split: Split,
    pub sessions: usize,
    pub decisions: u64,
    /// Sessions per group size.
    pub sessions_by_group_size: BTreeMap<usize, usize>,
}

/// The splits file: the assignment, its sizes and the normalisation statistics.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SplitReport {
    /// `tgm-splits/<format_version>`.
    pub format: String,
    pub format_version: u32,
    /// The dataset folder, as given.
    pub dataset: String,
    /// BLAKE3 of the dataset's `manifest.json`, which hashes every table: it names the exact
    /// dataset version these splits and statistics belong to.
    pub dataset_manifest_blake3: String,
    pub scheme: Scheme,
    pub seed: u64,
    pub folds: Option<usize>,
    pub sizes: Vec<SplitSize>,
    pub sessions: Vec<Assignment>,
    pub normalisation: Vec<Normalisation>,
}

/// Sizes of the splits that have sessions, in [`Split::ALL`] order.
pub fn split_sizes(assignments: &[Assignment]) -> Vec<SplitSize> {
    Split::ALL
        .into_iter()
        .filter_map(|split| {
            let members: Vec<&Assignment> =
                assignments.iter().filter(|a| a.split == split).collect();
            if members.is_empty() {
                return None;
            }
            let mut by_size = BTreeMap::new();
            for member in &members {
                *by_size.entry(member.group_size).or_insert(0) += 1;
            }
            Some(SplitSize {
                split,
                sessions: members.len(),
                decisions: members.iter().map(|a| a.decisions).sum(),
                sessions_by_group_size: by_size,
            })
        })
        .collect()
}

/// Split a dataset and compute its normalisation statistics, from one version of it (the
/// manifest hash the report gives is that of the tables it read).
pub fn split_dataset(
    dataset: &Path,
    scheme: Scheme,
    seed: u64,
    folds: Option<usize>,
) -> Result<SplitReport> {
    read_one_version(dataset, &DATASET, || {
        split_version(dataset, scheme, seed, folds)
    })
}

fn split_version(
    dataset: &Path,
    scheme: Scheme,
    seed: u64,
    folds: Option<usize>,
) -> Result<SplitReport> {
    Manifest::read_verified(dataset)?;
    let (_, manifest_hash) = hash_file(&dataset.join(MANIFEST_FILE))?;
    let tables = Tables::load(dataset)?;
    let sessions = tables.sessions()?;
    let assignments = assign(&sessions, scheme, seed, folds)?;
    let folds = folds.or(scheme.default_folds());
    let mut normalisation = Vec::new();
    for (fold, train) in training_sets(&assignments, folds) {
        if train.is_empty() {
            tracing::warn!(
                "no training session{}: statistics are the identity (mean 0, std 1)",
                fold.map_or_else(String::new, |fold| format!(" for fold {fold}"))
            );
        }
        let train: BTreeSet<String> = train.into_iter().collect();
        normalisation.push(tables.normalisation(fold, &train)?);
    }
    Ok(SplitReport {
        format: format!("tgm-splits/{SPLITS_FORMAT_VERSION}"),
        format_version: SPLITS_FORMAT_VERSION,
        dataset: dataset.display().to_string(),
        dataset_manifest_blake3: manifest_hash,
        scheme,
        seed,
        folds,
        sizes: split_sizes(&assignments),
        sessions: assignments,
        normalisation,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sessions(dyads: usize, triads: usize, fours: usize) -> Vec<SessionSummary> {
        let mut all = Vec::new();
        for (size, count) in [(2, dyads), (3, triads), (4, fours)] {
            for index in 0..count {
                all.push(SessionSummary {
                    session_id: format!("s{size}-{index:02}"),
                    group_size: size,
                    decisions: 10,
                });
            }
        }
        all
    }

    fn count(assignments: &[Assignment], split: Split, size: Option<usize>) -> usize {
        assignments
            .iter()
            .filter(|a| a.split == split && size.is_none_or(|s| a.group_size == s))
            .count()
    }

    #[test]
    fn paper_scheme_sizes_follow_the_paper() {
        // 18 dyads, 12 triads, 1 group of four: 30 others → 3 test, ⌈27/6⌉ = 5 validation, 22 train.
        let assignments = assign(&sessions(18, 12, 1), Scheme::Paper, 7, None).unwrap();
        assert_eq!(count(&assignments, Split::TestUnseenSize, Some(4)), 1);
        assert_eq!(count(&assignments, Split::Test, None), 3);
        assert_eq!(count(&assignments, Split::Validation, None), 5);
        assert_eq!(count(&assignments, Split::Train, None), 22);
    }

    #[test]
    fn every_group_larger_than_three_is_unseen() {
        let mut all = sessions(6, 4, 1);
        for (size, id) in [(5, "s5-00"), (6, "s6-00"), (7, "s7-00")] {
            all.push(SessionSummary {
                session_id: id.to_string(),
                group_size: size,
                decisions: 10,
            });
        }
        let paper = assign(&all, Scheme::Paper, 3, None).unwrap();
        for assignment in &paper {
            assert_eq!(
                assignment.split == Split::TestUnseenSize,
                assignment.group_size >= 4,
                "{assignment:?}"
            );
        }
        // 10 dyads and triads: 1 test, ⌈9/6⌉ = 2 validation, 7 train.
        assert_eq!(count(&paper, Split::Test, None), 1);
        assert_eq!(count(&paper, Split::Validation, None), 2);
        assert_eq!(count(&paper, Split::Train, None), 7);
        // Table I subsets test on the sizes they leave out, larger groups included.
        let mut table_one = sessions(12, 12, 1);
        table_one.extend(all.iter().filter(|s| s.group_size > 4).cloned());
        for scheme in [Scheme::Dyad, Scheme::Triad, Scheme::Mix] {
            let assigned = assign(&table_one, scheme, 3, None).unwrap();
            for size in 4..=7 {
                assert_eq!(
                    count(&assigned, Split::Test, Some(size)),
                    1,
                    "{scheme:?} {size}"
                );
            }
        }
    }

    #[test]
    fn table_one_subsets() {
        let all = sessions(18, 12, 1);
        let dyad = assign(&all, Scheme::Dyad, 1, None).unwrap();
        assert_eq!(count(&dyad, Split::CrossValidation, Some(2)), 12);
        assert_eq!(count(&dyad, Split::Test, Some(3)), 12);
        assert_eq!(count(&dyad, Split::Test, Some(4)), 1);
        assert_eq!(count(&dyad, Split::Unused, Some(2)), 6);
        let triad = assign(&all, Scheme::Triad, 1, None).unwrap();
        assert_eq!(count(&triad, Split::CrossValidation, Some(3)), 12);
        assert_eq!(count(&triad, Split::Test, Some(2)), 18);
        let mix = assign(&all, Scheme::Mix, 1, None).unwrap();
        assert_eq!(count(&mix, Split::CrossValidation, Some(2)), 6);
        assert_eq!(count(&mix, Split::CrossValidation, Some(3)), 6);
        assert_eq!(count(&mix, Split::Test, Some(2)), 12);
        assert_eq!(count(&mix, Split::Test, Some(3)), 6);
        // Each mix fold validates on one dyad and one triad.
        for fold in 0..6 {
            let members: Vec<usize> = mix
                .iter()
                .filter(|a| a.fold == Some(fold))
                .map(|a| a.group_size)
                .collect();
            assert_eq!(members.len(), 2);
            assert!(members.contains(&2) && members.contains(&3));
        }
        assert!(assign(&sessions(5, 12, 0), Scheme::Dyad, 1, None).is_err());
    }

    #[test]
    fn kfold_deals_like_array_split() {
        let assignments = assign(&sessions(7, 0, 0), Scheme::Kfold, 3, Some(3)).unwrap();
        let sizes: Vec<usize> = (0..3)
            .map(|fold| assignments.iter().filter(|a| a.fold == Some(fold)).count())
            .collect();
        assert_eq!(sizes, vec![3, 2, 2]);
        assert!(assign(&sessions(2, 0, 0), Scheme::Kfold, 3, Some(3)).is_err());
        assert!(assign(&sessions(2, 0, 0), Scheme::Paper, 3, Some(3)).is_err());
    }

    #[test]
    fn assignment_does_not_depend_on_input_order() {
        let all = sessions(18, 12, 1);
        let mut reversed = all.clone();
        reversed.reverse();
        assert_eq!(
            assign(&all, Scheme::Paper, 11, None).unwrap(),
            assign(&reversed, Scheme::Paper, 11, None).unwrap()
        );
        assert_ne!(
            assign(&all, Scheme::Paper, 11, None).unwrap(),
            assign(&all, Scheme::Paper, 12, None).unwrap()
        );
    }
}
