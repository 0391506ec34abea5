//! `tgm import legacy` / `tgm export legacy` against the authors' released CSV trees and the
//! layout their loader reads (contract section 7), driving the binary.
//!
//! The released data is read from `TGM_RELEASED_DIR`, else `../shared/released/`; the repository
//! does not carry it, and the tests that need it skip without it (`common::released_dir`).

mod common;

use common::{
    dataset_bytes, exit_code, i32_column, read_json, read_table, run, stderr, stdout, str_column,
    tgm,
};
use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

const RELEASED_THETA: &str = "-2.739013";
const WHO_TREE: &str = "brainstorming_data_who_2-3/csv/raw/annotated_data_brainstorming";
const WHAT_TREE: &str = "brainstorming_data_what_all_2-3/csv/raw/annotated_data_what_all";

fn tgm_ok(args: &[&str]) {
    let output = run(args);
    assert_eq!(exit_code(&output), 0, "tgm {args:?}: {}", stderr(&output));
}

/// `tgm import legacy FROM --variant V --out TO` or `tgm export legacy …`, which must succeed.
fn legacy(verb: &str, from: &Path, variant: &str, to: &Path) {
    tgm_ok(&[
        verb,
        "legacy",
        path_str(from),
        "--variant",
        variant,
        "--out",
        path_str(to),
    ]);
}

fn path_str(path: &Path) -> &str {
    path.to_str().expect("test paths are UTF-8")
}

/// Session folder name → CSV text, for every session folder of a tree.
fn read_tree(dir: &Path) -> BTreeMap<String, String> {
    let mut tree = BTreeMap::new();
    for entry in fs::read_dir(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())) {
        let entry = entry.expect("entry");
        if !entry.path().is_dir() {
            continue;
        }
        let csv = entry.path().join("state_action_pairs.csv");
        let text = fs::read_to_string(&csv).unwrap_or_else(|e| panic!("{}: {e}", csv.display()));
        tree.insert(entry.file_name().to_string_lossy().into_owned(), text);
    }
    tree
}

/// A cell as the authors' loader sees it: a marker (text) or a number.
#[derive(Debug, PartialEq)]
enum Cell {
    Marker(String),
    Number(f64),
}

fn cells(line: &str) -> Vec<Cell> {
    line.split(',')
        .map(|cell| match cell.parse::<f64>() {
            Ok(number) => Cell::Number(number),
            Err(_) => Cell::Marker(cell.to_string()),
        })
        .collect()
}

/// Every cell of every row of every session equal, numbers compared as parsed numbers.
fn assert_trees_equal(original: &Path, exported: &Path) {
    let original = read_tree(original);
    let exported = read_tree(exported);
    assert_eq!(
        original.keys().collect::<Vec<_>>(),
        exported.keys().collect::<Vec<_>>(),
        "the same session folders"
    );
    let mut compared = 0usize;
    for (session, original_text) in &original {
        let exported_text = &exported[session];
        let original_lines: Vec<&str> = original_text.lines().collect();
        let exported_lines: Vec<&str> = exported_text.lines().collect();
        assert_eq!(
            original_lines.len(),
            exported_lines.len(),
            "{session}: rows"
        );
        for (row, (a, b)) in original_lines.iter().zip(&exported_lines).enumerate() {
            let (a, b) = (cells(a), cells(b));
            assert_eq!(a.len(), b.len(), "{session} row {row}: columns");
            for (column, (x, y)) in a.iter().zip(&b).enumerate() {
                match (x, y) {
                    // Bitwise: -0.0 and 0.0 would compare equal otherwise.
                    (Cell::Number(x), Cell::Number(y)) => assert_eq!(
                        x.to_bits(),
                        y.to_bits(),
                        "{session} row {row} column {column}: {x} vs {y}"
                    ),
                    _ => assert_eq!(x, y, "{session} row {row} column {column}"),
                }
                compared += 1;
            }
        }
    }
    assert!(compared > 100_000, "compared only {compared} cells");
}

#[test]
fn released_who_tree_round_trips_every_value() {
    let Some(released) = common::released_dir() else {
        return;
    };
    let work = tempfile::tempdir().expect("tempdir");
    let dataset = work.path().join("who");
    let exported = work.path().join("who-csv");
    // The parent `csv/` folder: the importer descends to the one folder of sessions.
    let csv_root = released.join("brainstorming_data_who_2-3/csv");
    legacy("import", &csv_root, "who", &dataset);
    legacy("export", &dataset, "who", &exported);
    assert_trees_equal(&released.join(WHO_TREE), &exported);
    // Stronger than the contract asks: the text is the same too (Python's float repr).
    assert_eq!(read_tree(&released.join(WHO_TREE)), read_tree(&exported));
    // The released data has no nulls: no sidecar is written, the tree holds just what the
    // released one does.
    assert_eq!(sidecars(&exported).len(), 0);

    // The manifest names every CSV it read, with its size and hash.
    let manifest = common::read_json(&dataset.join("manifest.json"));
    assert_eq!(manifest["source"], "legacy-csv");
    assert_eq!(manifest["configuration"]["variant"], "who");
    let inputs = manifest["inputs"].as_array().expect("inputs");
    assert_eq!(inputs.len(), 30);
    let decisions: u64 = inputs
        .iter()
        .map(|i| i["decisions"].as_u64().unwrap_or(0))
        .sum();
    assert_eq!(decisions, 3424);
    let first = &inputs[0];
    // Named under the tree given.
    let path = csv_root.join(first["path"].as_str().expect("path"));
    let bytes = fs::read(&path).expect("the input exists");
    assert_eq!(first["size"].as_u64(), Some(bytes.len() as u64));
    assert_eq!(
        first["blake3"].as_str(),
        Some(blake3::hash(&bytes).to_hex().as_str())
    );
}

#[test]
fn released_what_tree_round_trips_every_value() {
    let Some(released) = common::released_dir() else {
        return;
    };
    let work = tempfile::tempdir().expect("tempdir");
    let dataset = work.path().join("what");
    let exported = work.path().join("what-csv");
    let tree = released.join(WHAT_TREE);
    legacy("import", &tree, "what", &dataset);
    legacy("export", &dataset, "what", &exported);
    assert_trees_equal(&tree, &exported);
    assert_eq!(read_tree(&tree), read_tree(&exported));
    assert_eq!(sidecars(&exported).len(), 0);
}

/// Session folder name → text of its `tgm_nulls.csv`, for the folders that have one.
fn sidecars(tree: &Path) -> BTreeMap<String, String> {
    let mut found = BTreeMap::new();
    for entry in fs::read_dir(tree).unwrap_or_else(|e| panic!("{}: {e}", tree.display())) {
        let path = entry.expect("entry").path().join("tgm_nulls.csv");
        if path.is_file() {
            let folder = path.parent().and_then(Path::file_name).expect("folder");
            found.insert(
                folder.to_string_lossy().into_owned(),
                fs::read_to_string(&path).expect("sidecar"),
            );
        }
    }
    found
}

/// The 1-based line of the first row of `text` that opens an episode after its decision 0.
fn first_late_episode_start(text: &str) -> usize {
    let mut previous_episode: Option<&str> = None;
    for (index, line) in text.lines().enumerate() {
        let cells: Vec<&str> = line.split(',').collect();
        if previous_episode != Some(cells[0]) && cells[1] != "0" {
            return index + 1;
        }
        previous_episode = Some(cells[0]);
    }
    panic!("every episode starts at decision 0")
}

#[test]
fn a_tree_of_the_other_variant_is_refused() {
    let Some(released) = common::released_dir() else {
        return;
    };
    let work = tempfile::tempdir().expect("tempdir");
    let out = work.path().join("dataset");
    let import = |tree: &Path, variant: &str| {
        run([
            "import",
            "legacy",
            path_str(tree),
            "--variant",
            variant,
            "--out",
            path_str(&out),
        ])
    };

    // The what tree has no topic question and its episodes start at decision 1; as a who tree
    // its labels would become logged actions.
    let what_tree = released.join(WHAT_TREE);
    let (first_session, text) = read_tree(&what_tree).pop_first().expect("a session");
    assert!(text.lines().all(|line| line.split(',').nth(3) != Some("5")));
    let output = import(&what_tree, "who");
    let message = stderr(&output);
    assert_eq!(exit_code(&output), 1, "{message}");
    let csv = what_tree
        .join(&first_session)
        .join("state_action_pairs.csv");
    assert!(message.contains(path_str(&csv)), "{message}");
    assert!(
        message.contains(&format!("line {}:", first_late_episode_start(&text))),
        "{message}"
    );
    assert!(message.contains("--variant what"), "{message}");
    assert!(!out.exists(), "no dataset is left behind");

    // The who tree's first row is a topic question, action 5, which no what label can be.
    let who_tree = released.join(WHO_TREE);
    let (first_session, text) = read_tree(&who_tree).pop_first().expect("a session");
    let first_topic_question = text
        .lines()
        .position(|line| line.split(',').nth(3) == Some("5"))
        .expect("a topic question")
        + 1;
    let output = import(&who_tree, "what");
    let message = stderr(&output);
    assert_eq!(exit_code(&output), 1, "{message}");
    let csv = who_tree.join(&first_session).join("state_action_pairs.csv");
    assert!(message.contains(path_str(&csv)), "{message}");
    assert!(
        message.contains(&format!("line {first_topic_question}, column 4")),
        "{message}"
    );
    assert!(message.contains("--variant who"), "{message}");
    assert!(!out.exists(), "no dataset is left behind");
}

/// Nulls per nullable column of a dataset's node and edge tables.
fn null_counts(dataset: &Path) -> BTreeMap<String, usize> {
    let mut counts = BTreeMap::new();
    for (table, columns) in [
        (
            "nodes.parquet",
            &[
                "energy_mean",
                "energy_std",
                "energy_min",
                "energy_max",
                "pitch_mean",
                "pitch_std",
                "pitch_min",
                "pitch_max",
            ][..],
        ),
        (
            "edges.parquet",
            &[
                "facing_mean",
                "facing_std",
                "facing_min",
                "facing_max",
                "distance",
            ][..],
        ),
    ] {
        let batch = read_table(&dataset.join(table));
        for column in columns {
            let nulls = common::f64_column(&batch, column)
                .iter()
                .filter(|value| value.is_none())
                .count();
            counts.insert((*column).to_string(), nulls);
        }
    }
    counts
}

#[test]
fn nulls_survive_an_export_import_round_trip() {
    let work = tempfile::tempdir().expect("tempdir");
    let converted = converted_fixtures(work.path());
    let original_nulls = null_counts(&converted);
    let total_nulls: usize = original_nulls.values().sum();
    assert!(original_nulls["pitch_mean"] > 0, "{original_nulls:?}");

    let tree = work.path().join("tree");
    let output = run([
        "export",
        "legacy",
        path_str(&converted),
        "--variant",
        "who",
        "--out",
        path_str(&tree),
    ]);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    assert!(
        common::stdout(&output).contains(&format!("{total_nulls} null value(s) written as 0.0")),
        "{}",
        common::stdout(&output)
    );
    // Every null cell is listed once, and holds 0.0 in the CSV the authors' loader reads.
    let csvs = read_tree(&tree);
    let mut listed = 0;
    for (session, sidecar) in sidecars(&tree) {
        let rows: Vec<Vec<&str>> = csvs[&session]
            .lines()
            .map(|line| line.split(',').collect())
            .collect();
        let mut lines = sidecar.lines();
        assert_eq!(lines.next(), Some("line,column"));
        for entry in lines {
            let (line, column) = entry.split_once(',').expect("line,column");
            let (line, column): (usize, usize) = (line.parse().unwrap(), column.parse().unwrap());
            assert_eq!(rows[line - 1][column - 1], "0.0", "{session} {entry}");
            listed += 1;
        }
    }
    assert_eq!(listed, total_nulls);

    let imported = work.path().join("imported");
    let output = run([
        "import",
        "legacy",
        path_str(&tree),
        "--variant",
        "who",
        "--out",
        path_str(&imported),
    ]);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    assert!(
        common::stdout(&output).contains(&format!("{total_nulls} null value(s)")),
        "{}",
        common::stdout(&output)
    );
    assert_eq!(null_counts(&imported), original_nulls);
    // Theta is the mean over non-null pitch: the same nulls give the same theta and labels.
    tgm_ok(&["annotate", path_str(&imported)]);
    let theta = |dataset: &Path| {
        common::read_json(&dataset.join("manifest.json"))["labels"]["theta"]
            .as_f64()
            .expect("theta")
    };
    assert_eq!(theta(&imported).to_bits(), theta(&converted).to_bits());
    let labels = |dataset: &Path| {
        let graphs = read_table(&dataset.join("graphs.parquet"));
        (i32_column(&graphs, "y_who"), i32_column(&graphs, "y_what"))
    };
    assert_eq!(labels(&imported), labels(&converted));
    // And the tree comes back byte for byte, sidecars included.
    let again = work.path().join("again");
    legacy("export", &imported, "who", &again);
    assert_eq!(read_tree(&again), csvs);
    assert_eq!(sidecars(&again), sidecars(&tree));
}

#[test]
fn a_sidecar_that_disagrees_with_its_csv_is_refused() {
    let Some(released) = common::released_dir() else {
        return;
    };
    let work = tempfile::tempdir().expect("tempdir");
    let tree = work.path().join("tree");
    let session = tree.join("s1");
    fs::create_dir_all(&session).expect("mkdir");
    let released = released
        .join(WHO_TREE)
        .join("2022-08-19_11-57-05/state_action_pairs.csv");
    let text: String = fs::read_to_string(released)
        .expect("released session")
        .lines()
        .take(3)
        .map(|line| format!("{line}\n"))
        .collect();
    let csv = session.join("state_action_pairs.csv");
    fs::write(&csv, &text).expect("write");
    let import = |sidecar: &str| {
        fs::write(session.join("tgm_nulls.csv"), sidecar).expect("write");
        let output = run([
            "import",
            "legacy",
            path_str(&tree),
            "--variant",
            "who",
            "--out",
            path_str(&work.path().join("ds")),
        ]);
        assert_eq!(exit_code(&output), 1, "{sidecar}");
        assert!(!work.path().join("ds").exists());
        stderr(&output)
    };
    // Line 2, column 16 is P0's pitch_mean (5 leading cells, P0 in column 6, then its 13
    // values: pitch_mean is the 10th). A listed null must hold the 0.0 a null is written as.
    let cell = text
        .lines()
        .nth(1)
        .expect("row")
        .split(',')
        .nth(15)
        .expect("cell");
    assert_ne!(cell.parse::<f64>().expect("number"), 0.0);
    let message = import("line,column\n2,16\n");
    assert!(message.contains(path_str(&csv)), "{message}");
    assert!(message.contains("line 2, column 16"), "{message}");
    // Only prosody and edge values can be null: column 8 is P0's speech share.
    let message = import("line,column\n2,8\n");
    assert!(message.contains("line 2, column 8"), "{message}");
    // A line the CSV does not have.
    let message = import("line,column\n9,16\n");
    assert!(message.contains("line 9"), "{message}");
    // Not a sidecar.
    let message = import("2,16\n");
    assert!(message.contains("tgm_nulls.csv"), "{message}");
}

/// (action_type, action_target) of every row of a tree, in session-folder then row order.
fn released_labels(tree: &Path) -> Vec<(i32, i32)> {
    read_tree(tree)
        .values()
        .flat_map(|text| {
            text.lines()
                .map(|line| {
                    let cells: Vec<&str> = line.split(',').collect();
                    (
                        cells[3].parse().expect("action_type"),
                        cells[4].parse().expect("target"),
                    )
                })
                .collect::<Vec<_>>()
        })
        .collect()
}

#[test]
fn annotating_the_imported_what_tree_reproduces_its_labels() {
    let Some(released) = common::released_dir() else {
        return;
    };
    let work = tempfile::tempdir().expect("tempdir");
    let dataset = work.path().join("what");
    let tree = released.join(WHAT_TREE);
    legacy("import", &tree, "what", &dataset);
    tgm_ok(&[
        "annotate",
        path_str(&dataset),
        "--pitch-threshold",
        RELEASED_THETA,
    ]);
    let graphs = read_table(&dataset.join("graphs.parquet"));
    let who = i32_column(&graphs, "y_who");
    let what = i32_column(&graphs, "y_what");
    let expected = released_labels(&tree);
    assert_eq!(expected.len(), 3206);
    assert_eq!(who.len(), expected.len());
    let mut mismatches = 0;
    for (row, &(action_type, action_target)) in expected.iter().enumerate() {
        if who[row] != Some(action_target) || what[row] != Some(action_type) {
            mismatches += 1;
        }
    }
    assert_eq!(
        mismatches, 0,
        "rows whose recomputed labels differ from the released ones"
    );
    let manifest = common::read_json(&dataset.join("manifest.json"));
    assert_eq!(manifest["labels"]["rule"], "tgm-brainstorm-v1");
}

#[test]
fn the_who_tree_annotated_and_exported_as_what_is_the_released_what_tree() {
    let Some(released) = common::released_dir() else {
        return;
    };
    // The what folder is the who folder minus its topic questions, relabelled: the logged actions
    // kept from the who tree say which decisions to leave out.
    let work = tempfile::tempdir().expect("tempdir");
    let dataset = work.path().join("who");
    let exported = work.path().join("what-csv");
    let tree = released.join(WHO_TREE);
    legacy("import", &tree, "who", &dataset);
    // Before annotation the who import has no y_what: exporting `what` refuses.
    let refused = run([
        "export",
        "legacy",
        path_str(&dataset),
        "--variant",
        "what",
        "--out",
        path_str(&exported),
    ]);
    assert_eq!(exit_code(&refused), 1);
    assert!(
        stderr(&refused).contains("tgm annotate"),
        "{}",
        stderr(&refused)
    );
    tgm_ok(&[
        "annotate",
        path_str(&dataset),
        "--pitch-threshold",
        RELEASED_THETA,
    ]);
    legacy("export", &dataset, "what", &exported);
    assert_trees_equal(&released.join(WHAT_TREE), &exported);
}

/// The checks the authors' loader makes implicitly, on one session file: markers found on the
/// first row, block lengths measured between them, values read from the last row.
fn check_loader_layout(session: &str, text: &str, group_size: usize) -> Vec<(i64, i64, i64)> {
    let rows: Vec<Vec<&str>> = text.lines().map(|l| l.split(',').collect()).collect();
    assert!(!rows.is_empty(), "{session}: no rows");
    let mut numbering = Vec::new();
    for (index, row) in rows.iter().enumerate() {
        let find = |marker: &str| -> usize {
            let hits: Vec<usize> = row
                .iter()
                .enumerate()
                .filter(|(_, cell)| **cell == marker)
                .map(|(i, _)| i)
                .collect();
            assert_eq!(
                hits.len(),
                1,
                "{session} row {index}: marker {marker} found {hits:?}"
            );
            hits[0]
        };
        assert_eq!(
            row[2].parse::<usize>().ok(),
            Some(group_size),
            "{session}: |P|"
        );
        let target: usize = row[4].parse().expect("action_target");
        assert!(target < group_size, "{session}: target {target}");
        // P0 right after the five leading columns; each node block 13 values long.
        assert_eq!(find("P0"), 5);
        for node in 1..group_size {
            assert_eq!(
                find(&format!("P{node}")) - find(&format!("P{}", node - 1)),
                14
            );
        }
        // Edges, for i<j: i->j then j->i, each block 5 long, right after the last node block.
        let mut expected_at = find(&format!("P{}", group_size - 1)) + 14;
        for i in 0..group_size {
            for j in (i + 1)..group_size {
                for (s, t) in [(i, j), (j, i)] {
                    assert_eq!(
                        find(&format!("E{s}->{t}")),
                        expected_at,
                        "{session}: E{s}->{t}"
                    );
                    expected_at += 6;
                }
            }
        }
        // GGA is the last block: its two globals end the row.
        assert_eq!(find("GGA"), expected_at);
        assert_eq!(
            row.len(),
            expected_at + 3,
            "{session} row {index}: row length"
        );
        for (column, cell) in row.iter().enumerate() {
            if column < 5 {
                assert!(
                    cell.parse::<i64>().is_ok(),
                    "{session} row {index} col {column}: {cell}"
                );
            } else if !cell.starts_with('P') && !cell.starts_with('E') && *cell != "GGA" {
                let value: f64 = cell.parse().unwrap_or_else(|_| panic!("{session}: {cell}"));
                assert!(value.is_finite());
            }
        }
        numbering.push((
            row[0].parse().expect("episode"),
            row[1].parse().expect("decision"),
            row[3].parse().expect("action_type"),
        ));
    }
    numbering
}

#[test]
fn converted_simulated_sessions_export_in_the_loaders_layout() {
    let work = tempfile::tempdir().expect("tempdir");
    let recordings = work.path().join("sim");
    let dataset = work.path().join("dataset");
    tgm_ok(&[
        "simulate",
        "--out",
        path_str(&recordings),
        "--groups",
        "2,3,4",
        "--minutes",
        "2",
        "--topic-minutes",
        "0.4",
        "--seed",
        "21",
    ]);
    tgm_ok(&[
        "convert",
        path_str(&recordings),
        "--out",
        path_str(&dataset),
    ]);
    let graphs = read_table(&dataset.join("graphs.parquet"));
    let session_ids = str_column(&graphs, "session_id");
    let sizes = i32_column(&graphs, "group_size");
    let robot_what = str_column(&graphs, "robot_what");
    // Per session: (group size, decisions, topic questions), from the dataset.
    let mut expected: BTreeMap<String, (usize, usize, usize)> = BTreeMap::new();
    for row in 0..session_ids.len() {
        let id = session_ids[row].clone().expect("session id");
        let entry = expected
            .entry(id)
            .or_insert((sizes[row].expect("size") as usize, 0, 0));
        entry.1 += 1;
        entry.2 += usize::from(robot_what[row].as_deref() == Some("topic"));
    }
    assert_eq!(expected.len(), 3);
    assert!(
        expected.values().all(|&(_, _, topics)| topics >= 2),
        "{expected:?}"
    );

    for variant in ["who", "what"] {
        let tree = work.path().join(format!("csv-{variant}"));
        tgm_ok(&[
            "export",
            "legacy",
            path_str(&dataset),
            "--variant",
            variant,
            "--out",
            path_str(&tree),
        ]);
        let files = read_tree(&tree);
        assert_eq!(
            files.keys().collect::<Vec<_>>(),
            expected.keys().collect::<Vec<_>>()
        );
        let order = fs::read_to_string(tree.join("session_order.txt")).expect("session order");
        assert_eq!(
            order.lines().collect::<Vec<_>>(),
            expected.keys().collect::<Vec<_>>()
        );
        for (session, text) in &files {
            let (group_size, decisions, topics) = expected[session];
            let numbering = check_loader_layout(session, text, group_size);
            let rows = if variant == "who" {
                decisions
            } else {
                decisions - topics
            };
            assert_eq!(
                numbering.len(),
                rows,
                "{session} ({variant}): one row per decision"
            );
            if variant == "who" {
                // The simulated robot opens with a topic question: episode 0, decision 0. Each
                // later topic question opens the next episode as its decision 0; other decisions
                // count on within their episode.
                let mut previous: Option<(i64, i64)> = None;
                for &(episode, decision, action) in &numbering {
                    let wanted = match previous {
                        None => (0, 0),
                        Some((e, _)) if action == 5 => (e + 1, 0),
                        Some((e, d)) => (e, d + 1),
                    };
                    assert_eq!((episode, decision), wanted, "{session}: numbering");
                    previous = Some((episode, decision));
                }
                assert_eq!(numbering.iter().filter(|n| n.2 == 5).count(), topics);
            } else {
                assert!(numbering
                    .iter()
                    .all(|&(_, _, action)| (0..=3).contains(&action)));
            }
        }
    }
}

#[test]
fn a_bad_cell_is_reported_with_file_line_and_column() {
    let work = tempfile::tempdir().expect("tempdir");
    let tree = work.path().join("tree");
    let session = tree.join("s1");
    fs::create_dir_all(&session).expect("mkdir");
    // A well-formed session file to damage: the dyad fixture, converted and exported.
    let dataset = work.path().join("dyad");
    let exported = work.path().join("dyad-csv");
    tgm_ok(&[
        "convert",
        path_str(&common::fixture("dyad.mcap")),
        "--out",
        path_str(&dataset),
    ]);
    legacy("export", &dataset, "who", &exported);
    let exported_session = fs::read_dir(&exported)
        .expect("exported tree")
        .next()
        .expect("one session folder")
        .expect("entry")
        .path();
    let good = fs::read_to_string(exported_session.join("state_action_pairs.csv"))
        .expect("exported session");
    let mut lines: Vec<String> = good.lines().take(4).map(str::to_string).collect();
    // Line 3, column 8 (the third value of P0) is not a number.
    let mut cells: Vec<String> = lines[2].split(',').map(str::to_string).collect();
    cells[7] = "oops".to_string();
    lines[2] = cells.join(",");
    let csv = session.join("state_action_pairs.csv");
    fs::write(&csv, lines.join("\n")).expect("write");
    let import = || {
        run([
            "import",
            "legacy",
            path_str(&tree),
            "--variant",
            "who",
            "--out",
            path_str(&work.path().join("ds")),
        ])
    };
    let output = import();
    assert_eq!(exit_code(&output), 1);
    let message = stderr(&output);
    assert!(message.contains(path_str(&csv)), "{message}");
    assert!(message.contains("line 3, column 8"), "{message}");
    assert!(
        !work.path().join("ds").exists(),
        "no dataset is left behind"
    );

    // A misplaced marker names what was expected.
    let mut cells: Vec<String> = good
        .lines()
        .next()
        .expect("row")
        .split(',')
        .map(str::to_string)
        .collect();
    cells[19] = "P7".to_string();
    fs::write(&csv, cells.join(",")).expect("write");
    let output = import();
    assert_eq!(exit_code(&output), 1);
    assert!(
        stderr(&output).contains("line 1, column 20: expected the marker \"P1\""),
        "{}",
        stderr(&output)
    );
}

/// A small labelled dataset written with the library, one dyad decision per session.
fn hand_made_dataset(dir: &Path, session_ids: &[&str]) {
    use tgm::annotate::Labels;
    use tgm::dataset::{DatasetWriter, SessionGraphs};
    use tgm::features::{edge_order, DecisionGraph, EdgeFeatures, GlobalFeatures, NodeFeatures};
    fs::create_dir_all(dir).expect("mkdir");
    let mut writer = DatasetWriter::create(dir, None).expect("writer");
    for id in session_ids {
        let decision = DecisionGraph {
            decision_index: 0,
            log_time: 0,
            reason: None,
            turn_frames: 0,
            topic_index: 0,
            nodes: vec![
                NodeFeatures {
                    speech_share: 0.25,
                    unevenness: -0.25,
                    ..Default::default()
                },
                NodeFeatures {
                    speech_share: 0.75,
                    unevenness: 0.25,
                    ..Default::default()
                },
            ],
            edges: edge_order(2)
                .into_iter()
                .map(|(source, target)| EdgeFeatures {
                    source,
                    target,
                    ..Default::default()
                })
                .collect(),
            global: GlobalFeatures {
                gaze_change_share: 0.5,
                group_balance: 0.5,
                group_unevenness: 0.5,
            },
            robot_action: None,
        };
        writer
            .append(&SessionGraphs {
                session_id: id.to_string(),
                participants: vec!["p0".into(), "p1".into()],
                timing_known: false,
                decisions: vec![decision],
                labels: vec![Labels {
                    who: 0,
                    what: Some(1),
                }],
            })
            .expect("append");
    }
    let rows = writer.finish().expect("finish");
    // A manifest listing the tables, as every dataset has one.
    let mut manifest =
        tgm::dataset::Manifest::new("test", serde_json::json!({})).expect("manifest");
    manifest.outputs =
        tgm::dataset::manifest::table_outputs(dir, [rows.graphs, rows.nodes, rows.edges])
            .expect("outputs");
    manifest.write(dir).expect("manifest written");
}

#[test]
fn session_ids_become_safe_folder_names_and_come_back() {
    let work = tempfile::tempdir().expect("tempdir");
    let dataset = work.path().join("ds");
    let ids = ["..", "../escape", "A b", "a/b"];
    hand_made_dataset(&dataset, &ids);
    let tree = work.path().join("tree");
    legacy("export", &dataset, "who", &tree);
    // Every session is a direct child folder of the tree; nothing escaped it.
    let mut names: Vec<String> = fs::read_dir(&tree)
        .expect("tree")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(
        names,
        [
            "%2E.",
            "%2E.%2Fescape",
            "A%20b",
            "a%2Fb",
            "session_order.txt"
        ]
    );
    assert!(!work.path().join("escape").exists());
    // Importing the tree gives the original ids back.
    let imported = work.path().join("imported");
    legacy("import", &tree, "who", &imported);
    let graphs = read_table(&imported.join("graphs.parquet"));
    let mut back: Vec<String> = str_column(&graphs, "session_id")
        .into_iter()
        .flatten()
        .collect();
    back.sort();
    assert_eq!(back, ids);

    // Two ids that differ only in case would merge on a case-insensitive filesystem: refused.
    let clash = work.path().join("clash");
    hand_made_dataset(&clash, &["Session", "session"]);
    let output = run([
        "export",
        "legacy",
        path_str(&clash),
        "--variant",
        "who",
        "--out",
        path_str(&work.path().join("clash-tree")),
    ]);
    assert_eq!(exit_code(&output), 1);
    assert!(
        stderr(&output).contains("would share the folder"),
        "{}",
        stderr(&output)
    );
    assert!(!work.path().join("clash-tree").exists());
}

/// The dataset of the three bundled fixtures, in `work/converted`.
fn converted_fixtures(work: &Path) -> PathBuf {
    let converted = work.join("converted");
    let fixtures: Vec<String> = ["dyad.mcap", "triad.mcap", "group4.mcap"]
        .iter()
        .map(|name| common::fixture(name).display().to_string())
        .collect();
    let mut args = vec!["convert"];
    args.extend(fixtures.iter().map(String::as_str));
    args.extend(["--out", path_str(&converted)]);
    tgm_ok(&args);
    converted
}

/// An exported tree of the three bundled fixtures.
fn exported_fixtures(work: &Path) -> PathBuf {
    let converted = converted_fixtures(work);
    let tree = work.join("tree");
    legacy("export", &converted, "who", &tree);
    tree
}

/// A session folder that lost its CSV (it still holds its sidecar) is left out, said so, listed
/// in the manifest as skipped, and the import exits 3, as a skipped recording does in convert.
#[test]
fn a_session_folder_without_its_csv_is_left_out_and_reported() {
    let work = tempfile::tempdir().expect("tempdir");
    let tree = exported_fixtures(work.path());
    let mut folders: Vec<_> = std::fs::read_dir(&tree)
        .unwrap()
        .map(|entry| entry.unwrap().path())
        .filter(|path| path.is_dir())
        .collect();
    folders.sort();
    assert_eq!(folders.len(), 3);
    let csv = std::fs::read_dir(&folders[0])
        .unwrap()
        .map(|entry| entry.unwrap().path())
        .find(|path| path.to_string_lossy().contains("state_action_pairs"))
        .unwrap();
    std::fs::rename(&csv, folders[0].join("notes.txt")).unwrap();
    // An empty folder beside them is no session, nor is a hidden one or a zip's __MACOSX.
    std::fs::create_dir(tree.join("empty")).unwrap();
    for incidental in [".git", "__MACOSX"] {
        std::fs::create_dir(tree.join(incidental)).unwrap();
        std::fs::write(tree.join(incidental).join("config"), "x").unwrap();
    }
    let out = work.path().join("imported");
    let output = run([
        "import",
        "legacy",
        path_str(&tree),
        "--variant",
        "who",
        "--out",
        path_str(&out),
    ]);
    assert_eq!(exit_code(&output), 3, "{}", stderr(&output));
    assert!(
        stdout(&output).contains("imported 2 session(s)"),
        "{}",
        stdout(&output)
    );
    let name = folders[0]
        .file_name()
        .unwrap()
        .to_string_lossy()
        .into_owned();
    assert!(
        stderr(&output).contains(&format!("{name}: holds files but no")),
        "{}",
        stderr(&output)
    );
    let manifest = read_json(&out.join("manifest.json"));
    let skipped: Vec<&str> = manifest["inputs"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|input| input["status"] == "skipped")
        .map(|input| input["path"].as_str().unwrap())
        .collect();
    assert_eq!(skipped, [name.as_str()]);
}

/// One tree given as a relative path, an absolute one and through a link: one manifest, byte
/// for byte, its inputs named under the tree.
#[test]
fn a_tree_seen_through_another_path_imports_to_the_same_bytes() {
    let work = tempfile::tempdir().expect("tempdir");
    let tree = exported_fixtures(work.path());
    let link = work.path().join("link");
    std::os::unix::fs::symlink(&tree, &link).unwrap();
    let mut datasets = Vec::new();
    for (index, given) in [tree.clone(), link].into_iter().enumerate() {
        let out = work.path().join(format!("imported{index}"));
        legacy("import", &given, "who", &out);
        datasets.push(dataset_bytes(&out));
    }
    let out = work.path().join("imported-relative");
    let output = tgm()
        .current_dir(work.path())
        .args(["import", "legacy", "tree", "--variant", "who", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    datasets.push(dataset_bytes(&out));
    assert!(datasets.windows(2).all(|pair| pair[0] == pair[1]));
    let manifest = read_json(&out.join("manifest.json"));
    let first = manifest["inputs"][0]["path"].as_str().unwrap();
    assert!(
        !first.starts_with('/') && !first.starts_with("tree"),
        "{first}"
    );
}
