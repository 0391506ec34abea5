//! `tgm split`: session-disjoint, reproducible splits, and normalisation statistics checked
//! against a computation of their own from the Parquet tables (contract section 8).
//!
//! The data: the authors' released who tree (`TGM_RELEASED_DIR`, else `../shared/released/`; not
//! carried by the repository, so the tests skip without it: `common::released_dir`), plus a
//! simulated group of four converted and exported to the same CSV layout, imported together.

mod common;

use common::{
    exit_code, f64_column, i64_column, read_json, read_table, run, stderr, str_column,
    EDGE_COLUMNS, GLOBAL_COLUMNS, NODE_COLUMNS,
};
use serde_json::Value;
use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::path::{Path, PathBuf};

const WHO_TREE: &str = "brainstorming_data_who_2-3/csv/raw/annotated_data_brainstorming";
fn path_str(path: &Path) -> &str {
    path.to_str().expect("test paths are UTF-8")
}

fn tgm_ok(args: &[&str]) -> String {
    let output = run(args);
    assert_eq!(exit_code(&output), 0, "tgm {args:?}: {}", stderr(&output));
    common::stdout(&output)
}

fn copy_tree(from: &Path, to: &Path) {
    for entry in fs::read_dir(from).expect("tree") {
        let entry = entry.expect("entry");
        if entry.path().is_dir() {
            let target = to.join(entry.file_name());
            fs::create_dir_all(&target).expect("mkdir");
            copy_tree(&entry.path(), &target);
        } else {
            fs::copy(entry.path(), to.join(entry.file_name())).expect("copy");
        }
    }
}

/// The released dyads and triads plus one simulated group of four, as one imported dataset;
/// `None` without the released data.
fn released_plus_group_of_four(work: &Path) -> Option<PathBuf> {
    let released = common::released_dir()?;
    let recordings = work.join("sim");
    let converted = work.join("converted");
    let exported = work.join("exported");
    let combined = work.join("combined");
    tgm_ok(&[
        "simulate",
        "--out",
        path_str(&recordings),
        "--groups",
        "4",
        "--minutes",
        "2",
        "--seed",
        "3",
    ]);
    tgm_ok(&[
        "convert",
        path_str(&recordings),
        "--out",
        path_str(&converted),
    ]);
    tgm_ok(&[
        "export",
        "legacy",
        path_str(&converted),
        "--variant",
        "who",
        "--out",
        path_str(&exported),
    ]);
    fs::create_dir_all(&combined).expect("mkdir");
    copy_tree(&released.join(WHO_TREE), &combined);
    fs::create_dir_all(combined.join("sim-s3-g4")).expect("mkdir");
    copy_tree(&exported.join("sim-s3-g4"), &combined.join("sim-s3-g4"));
    let dataset = work.join("dataset");
    tgm_ok(&[
        "import",
        "legacy",
        path_str(&combined),
        "--variant",
        "who",
        "--out",
        path_str(&dataset),
    ]);
    Some(dataset)
}

/// The released dyads and triads as one imported dataset; `None` without the released data.
fn released_only(work: &Path) -> Option<PathBuf> {
    let tree = common::released_dir()?.join(WHO_TREE);
    let dataset = work.join("released");
    tgm_ok(&[
        "import",
        "legacy",
        path_str(&tree),
        "--variant",
        "who",
        "--out",
        path_str(&dataset),
    ]);
    Some(dataset)
}

/// Sessions of a dataset with their decision counts, read straight from `graphs.parquet`.
fn dataset_sessions(dataset: &Path) -> BTreeMap<String, u64> {
    let graphs = read_table(&dataset.join("graphs.parquet"));
    let mut sessions = BTreeMap::new();
    for id in str_column(&graphs, "session_id").into_iter().flatten() {
        *sessions.entry(id).or_insert(0) += 1;
    }
    sessions
}

fn split_of(report: &Value) -> BTreeMap<String, (String, Option<u64>)> {
    report["sessions"]
        .as_array()
        .expect("sessions")
        .iter()
        .map(|s| {
            (
                s["session_id"].as_str().expect("id").to_string(),
                (
                    s["split"].as_str().expect("split").to_string(),
                    s["fold"].as_u64(),
                ),
            )
        })
        .collect()
}

#[test]
fn paper_split_of_released_data_plus_a_group_of_four() {
    let work = tempfile::tempdir().expect("tempdir");
    let Some(dataset) = released_plus_group_of_four(work.path()) else {
        return;
    };
    let out = work.path().join("paper.json");
    let printed = tgm_ok(&[
        "split",
        path_str(&dataset),
        "--scheme",
        "paper",
        "--seed",
        "7",
        "--out",
        path_str(&out),
    ]);
    eprintln!("{printed}");
    let report = read_json(&out);
    let sessions = dataset_sessions(&dataset);
    assert_eq!(sessions.len(), 31);
    let splits = split_of(&report);
    // Session-disjoint and complete: every dataset session exactly once (a map cannot repeat a
    // key, so also check the array length).
    assert_eq!(report["sessions"].as_array().map(Vec::len), Some(31));
    assert_eq!(
        splits.keys().collect::<Vec<_>>(),
        sessions.keys().collect::<Vec<_>>()
    );
    let members = |split: &str| -> Vec<&String> {
        splits
            .iter()
            .filter(|(_, (s, _))| s == split)
            .map(|(id, _)| id)
            .collect()
    };
    assert_eq!(members("test_unseen_size"), ["sim-s3-g4"]);
    // 30 dyads and triads: ⌈10 %⌉ = 3 test, ⌈27/6⌉ = 5 validation, 22 train.
    assert_eq!(members("test").len(), 3);
    assert_eq!(members("validation").len(), 5);
    assert_eq!(members("train").len(), 22);
    // The reported sizes agree with the dataset's own decision counts.
    for size in report["sizes"].as_array().expect("sizes") {
        let split = size["split"].as_str().expect("split");
        let decisions: u64 = members(split).iter().map(|id| sessions[*id]).sum();
        assert_eq!(size["decisions"].as_u64(), Some(decisions), "{split}");
        assert_eq!(
            size["sessions"].as_u64(),
            Some(members(split).len() as u64),
            "{split}"
        );
    }
    let train: BTreeSet<String> = members("train").into_iter().cloned().collect();
    check_statistics(&dataset, &report["normalisation"][0], &train);
}

#[test]
fn splits_are_reproducible_from_the_seed() {
    let work = tempfile::tempdir().expect("tempdir");
    let Some(dataset) = released_only(work.path()) else {
        return;
    };
    let before: Vec<String> = fs::read_dir(&dataset)
        .expect("dataset")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    let first = work.path().join("first.json");
    let again = work.path().join("again.json");
    for out in [&first, &again] {
        tgm_ok(&[
            "split",
            path_str(&dataset),
            "--scheme",
            "paper",
            "--seed",
            "7",
            "--out",
            path_str(out),
        ]);
    }
    assert_eq!(
        fs::read(&first).expect("first"),
        fs::read(&again).expect("again")
    );
    // The default output sits beside the dataset, not in it (the dataset's files are unchanged).
    tgm_ok(&[
        "split",
        path_str(&dataset),
        "--scheme",
        "paper",
        "--seed",
        "8",
    ]);
    let default_out = work.path().join("released.splits-paper-8.json");
    assert!(default_out.exists());
    let after: Vec<String> = fs::read_dir(&dataset)
        .expect("dataset")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(before.len(), after.len());
    assert_ne!(
        split_of(&read_json(&first)),
        split_of(&read_json(&default_out)),
        "another seed, another assignment"
    );
}

#[test]
fn table_one_mix_folds_and_their_statistics() {
    let work = tempfile::tempdir().expect("tempdir");
    let Some(dataset) = released_only(work.path()) else {
        return;
    };
    let out = work.path().join("mix.json");
    tgm_ok(&[
        "split",
        path_str(&dataset),
        "--scheme",
        "mix",
        "--seed",
        "3",
        "--out",
        path_str(&out),
    ]);
    let report = read_json(&out);
    let sizes: BTreeMap<String, usize> = dataset_sessions(&dataset)
        .keys()
        .map(|id| (id.clone(), 0))
        .collect();
    assert_eq!(sizes.len(), 30);
    let splits = split_of(&report);
    let group_size: BTreeMap<String, u64> = report["sessions"]
        .as_array()
        .expect("sessions")
        .iter()
        .map(|s| {
            (
                s["session_id"].as_str().expect("id").to_string(),
                s["group_size"].as_u64().expect("size"),
            )
        })
        .collect();
    // Table I, Set Mix: 5+5 train and 1+1 validation per fold (12 sessions in 6 folds), the
    // other 12 dyads and 6 triads tested.
    let normalisation = report["normalisation"].as_array().expect("normalisation");
    assert_eq!(normalisation.len(), 6);
    for fold in 0..6u64 {
        let validating: Vec<&String> = splits
            .iter()
            .filter(|(_, (s, f))| s == "cross_validation" && *f == Some(fold))
            .map(|(id, _)| id)
            .collect();
        let mut validating_sizes: Vec<u64> = validating.iter().map(|id| group_size[*id]).collect();
        validating_sizes.sort_unstable();
        assert_eq!(validating_sizes, [2, 3], "fold {fold}");
        let train: BTreeSet<String> = splits
            .iter()
            .filter(|(_, (s, f))| s == "cross_validation" && *f != Some(fold))
            .map(|(id, _)| id.clone())
            .collect();
        assert_eq!(train.len(), 10);
        let stats = &normalisation[fold as usize];
        assert_eq!(stats["fold"].as_u64(), Some(fold));
        check_statistics(&dataset, stats, &train);
    }
    let tested: Vec<u64> = splits
        .iter()
        .filter(|(_, (s, _))| s == "test")
        .map(|(id, _)| group_size[id])
        .collect();
    assert_eq!(tested.iter().filter(|&&g| g == 2).count(), 12);
    assert_eq!(tested.iter().filter(|&&g| g == 3).count(), 6);
}

#[test]
fn kfold_puts_every_session_in_exactly_one_fold() {
    let work = tempfile::tempdir().expect("tempdir");
    let Some(dataset) = released_only(work.path()) else {
        return;
    };
    let out = work.path().join("kfold.json");
    tgm_ok(&[
        "split",
        path_str(&dataset),
        "--scheme",
        "kfold",
        "--seed",
        "1",
        "--folds",
        "4",
        "--out",
        path_str(&out),
    ]);
    let report = read_json(&out);
    let splits = split_of(&report);
    assert_eq!(splits.len(), 30);
    let mut per_fold = [0usize; 4];
    for (split, fold) in splits.values() {
        assert_eq!(split, "cross_validation");
        per_fold[fold.expect("a fold") as usize] += 1;
    }
    // 30 sessions in 4 folds: 8, 8, 7, 7.
    assert_eq!(per_fold, [8, 8, 7, 7]);
    let output = run([
        "split",
        path_str(&dataset),
        "--scheme",
        "paper",
        "--seed",
        "1",
        "--folds",
        "4",
    ]);
    assert_eq!(
        exit_code(&output),
        2,
        "--folds does not apply to the paper scheme: a usage error"
    );
}

/// Mean and population std over the non-null values, with the zero-variance rule.
fn reference_stats(values: &[f64]) -> (f64, f64) {
    if values.is_empty() {
        return (0.0, 1.0);
    }
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let variance = values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n;
    let std = variance.sqrt();
    (mean, if std < 10.0 * f64::EPSILON { 1.0 } else { std })
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1.0)
}

/// Recompute every feature's statistics over `train`'s rows and compare with the report's.
fn check_statistics(dataset: &Path, report: &Value, train: &BTreeSet<String>) {
    let graphs = read_table(&dataset.join("graphs.parquet"));
    let session_of_row = str_column(&graphs, "session_id");
    let graph_ids = i64_column(&graphs, "graph_id");
    let train_graphs: BTreeSet<i64> = graph_ids
        .iter()
        .zip(&session_of_row)
        .filter(|(_, s)| s.as_ref().is_some_and(|s| train.contains(s)))
        .filter_map(|(g, _)| *g)
        .collect();
    assert!(!train_graphs.is_empty());
    assert_eq!(
        report["train_decisions"].as_u64(),
        Some(train_graphs.len() as u64)
    );
    assert_eq!(report["train_sessions"].as_u64(), Some(train.len() as u64));
    for (table, file, columns) in [
        ("node", "nodes.parquet", &NODE_COLUMNS[..]),
        ("edge", "edges.parquet", &EDGE_COLUMNS[..]),
        ("global", "graphs.parquet", &GLOBAL_COLUMNS[..]),
    ] {
        let batch = read_table(&dataset.join(file));
        let keep: Vec<bool> = i64_column(&batch, "graph_id")
            .iter()
            .map(|g| g.is_some_and(|g| train_graphs.contains(&g)))
            .collect();
        let reported = report[table].as_array().expect("feature list");
        assert_eq!(reported.len(), columns.len(), "{table}");
        for (entry, &column) in reported.iter().zip(columns) {
            assert_eq!(entry["feature"], column);
            let values: Vec<f64> = f64_column(&batch, column)
                .into_iter()
                .zip(&keep)
                .filter_map(|(v, &k)| v.filter(|_| k))
                .collect();
            let (mean, std) = reference_stats(&values);
            let got_mean = entry["mean"].as_f64().expect("mean");
            let got_std = entry["std"].as_f64().expect("std");
            assert_eq!(
                entry["count"].as_u64(),
                Some(values.len() as u64),
                "{table}.{column}"
            );
            assert!(
                close(got_mean, mean),
                "{table}.{column} mean {got_mean} vs {mean}"
            );
            assert!(
                close(got_std, std),
                "{table}.{column} std {got_std} vs {std}"
            );
        }
    }
}

#[test]
fn paper_scheme_holds_out_groups_of_four_and_larger() {
    let work = tempfile::tempdir().expect("tempdir");
    let recordings = work.path().join("sim");
    let dataset = work.path().join("dataset");
    tgm_ok(&[
        "simulate",
        "--out",
        path_str(&recordings),
        "--groups",
        "2,2,3,3,4,5,6",
        "--minutes",
        "0.5",
        "--seed",
        "5",
    ]);
    tgm_ok(&[
        "convert",
        path_str(&recordings),
        "--out",
        path_str(&dataset),
    ]);
    // Group sizes straight from the dataset.
    let graphs = read_table(&dataset.join("graphs.parquet"));
    let sizes: BTreeMap<String, i32> = str_column(&graphs, "session_id")
        .into_iter()
        .zip(common::i32_column(&graphs, "group_size"))
        .map(|(id, size)| (id.expect("id"), size.expect("size")))
        .collect();
    assert_eq!(
        sizes.values().copied().collect::<BTreeSet<_>>(),
        BTreeSet::from([2, 3, 4, 5, 6])
    );
    let out = work.path().join("paper.json");
    tgm_ok(&[
        "split",
        path_str(&dataset),
        "--scheme",
        "paper",
        "--seed",
        "1",
        "--out",
        path_str(&out),
    ]);
    let splits = split_of(&read_json(&out));
    assert_eq!(splits.len(), 7);
    for (session, (split, _)) in &splits {
        let unseen = sizes[session] >= 4;
        assert_eq!(
            split == "test_unseen_size",
            unseen,
            "{session} (group of {}) is in {split}",
            sizes[session]
        );
    }
}
