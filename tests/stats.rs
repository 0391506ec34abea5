//! `tgm stats` and the dataset card (`README.md`, `stats.json`), driven through the binary.
//!
//! The figures are checked against `tests/python/dataset_stats.py`, which computes them afresh
//! with pyarrow and Python's `statistics` from the dataset's Parquet files, or, for the released
//! data, from the authors' own Parquet files (not the imported dataset).

mod common;

use common::*;
use serde_json::Value;
use std::collections::BTreeSet;
use std::fs;
use std::path::{Path, PathBuf};

const GOOD: [&str; 3] = ["dyad.mcap", "triad.mcap", "group4.mcap"];

fn tgm_ok(args: &[&std::ffi::OsStr]) -> String {
    let output = run(args);
    assert_eq!(exit_code(&output), 0, "tgm {args:?}: {}", stderr(&output));
    stdout(&output)
}

fn convert_fixtures(out: &Path) {
    let inputs: Vec<PathBuf> = GOOD.iter().map(|name| fixture(name)).collect();
    let inputs: Vec<&Path> = inputs.iter().map(PathBuf::as_path).collect();
    let output = convert(&inputs, out, &[]);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
}

fn stats_json(dataset: &Path) -> (String, Value) {
    let text = tgm_ok(&["stats".as_ref(), dataset.as_os_str(), "--json".as_ref()]);
    let value = serde_json::from_str(&text).expect("tgm stats --json is JSON");
    (text, value)
}

/// The independent figures, or `None` (after [`skip`]) where python3 lacks pyarrow outside CI.
fn python_figures(mode: &str, dir: &Path) -> Option<Value> {
    if !python_with(&["pyarrow"]) {
        return None;
    }
    let output = std::process::Command::new("python3")
        .arg(repo().join("tests/python/dataset_stats.py"))
        .arg(mode)
        .arg(dir)
        .output()
        .expect("python3 runs");
    assert!(output.status.success(), "{}", stderr(&output));
    Some(serde_json::from_str(&stdout(&output)).expect("the script prints JSON"))
}

fn close(actual: &Value, expected: &Value, what: &str) {
    match (actual.as_f64(), expected.as_f64()) {
        (Some(a), Some(e)) => assert!(
            (a - e).abs() <= 1e-9 * e.abs().max(1.0),
            "{what}: tgm {a}, python {e}"
        ),
        _ => assert!(
            actual.is_null() && expected.is_null(),
            "{what}: tgm {actual}, python {expected}"
        ),
    }
}

/// Label counts of one group size or session against the script's.
fn check_labels(actual: &Value, expected: &Value, what: &str) {
    for key in ["decisions", "y_what", "y_what_null", "y_who_null"] {
        assert_eq!(actual[key], expected[key], "{what}: {key}");
    }
    let who = actual["y_who"].as_array().expect("y_who");
    for (position, count) in who.iter().enumerate() {
        let expected_count = expected["y_who"][position.to_string()]
            .as_u64()
            .unwrap_or(0);
        assert_eq!(
            count.as_u64(),
            Some(expected_count),
            "{what}: y_who {position}"
        );
    }
    let expected_positions = expected["y_who"].as_object().expect("y_who").len();
    assert!(who.len() >= expected_positions, "{what}: y_who positions");
    let labelled: u64 = expected["y_what"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c.as_u64().unwrap())
        .sum();
    for class in 0..4 {
        let share = if labelled == 0 {
            0.0
        } else {
            expected["y_what"][class].as_f64().unwrap() / labelled as f64
        };
        close(
            &actual["y_what_share"][class],
            &share.into(),
            &format!("{what}: y_what_share {class}"),
        );
    }
}

/// Every figure of `stats` that the script computes too.
fn check_against_python(stats: &Value, expected: &Value) {
    let sizes: Vec<String> = stats["group_sizes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|g| g["group_size"].to_string())
        .collect();
    let expected_sizes: Vec<String> = expected["group_sizes"]
        .as_object()
        .unwrap()
        .keys()
        .cloned()
        .collect();
    assert_eq!(sizes, expected_sizes);
    for group in stats["group_sizes"].as_array().unwrap() {
        let size = group["group_size"].to_string();
        let reference = &expected["group_sizes"][&size];
        assert_eq!(group["sessions"], reference["sessions"], "groups of {size}");
        check_labels(group, reference, &format!("groups of {size}"));
    }

    let sessions = stats["by_session"].as_array().unwrap();
    let expected_sessions = expected["sessions"].as_object().unwrap();
    assert_eq!(sessions.len(), expected_sessions.len());
    assert_eq!(stats["sessions"].as_u64(), Some(sessions.len() as u64));
    for session in sessions {
        let id = session["session_id"].as_str().unwrap();
        let reference = &expected_sessions[id];
        assert_eq!(session["group_size"], reference["group_size"], "{id}");
        check_labels(session, reference, id);
    }

    let mut checked = 0;
    for table in ["node", "edge", "global"] {
        for summary in stats["features"][table].as_array().unwrap() {
            let name = format!("{table}.{}", summary["feature"].as_str().unwrap());
            let Some(reference) = expected["features"].get(&name) else {
                continue;
            };
            assert_eq!(summary["rows"], reference["rows"], "{name}");
            assert_eq!(summary["nulls"], reference["nulls"], "{name}");
            let share = reference["nulls"].as_f64().unwrap() / reference["rows"].as_f64().unwrap();
            close(&summary["null_share"], &share.into(), &name);
            for figure in ["mean", "std", "min", "median", "max"] {
                close(
                    &summary[figure],
                    &reference[figure],
                    &format!("{name} {figure}"),
                );
            }
            checked += 1;
        }
    }
    assert_eq!(checked, expected["features"].as_object().unwrap().len());

    // One warning per (group size, class) under 5 %, naming both, or per group size with too
    // few labelled decisions to tell.
    let warnings: Vec<&str> = stats["warnings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|w| w.as_str().unwrap())
        .collect();
    let rare = expected["rare_classes"].as_array().unwrap();
    let few = expected["few_labelled"].as_array().unwrap();
    assert_eq!(
        warnings.len(),
        rare.len() + few.len(),
        "{warnings:?} vs {rare:?} and {few:?}"
    );
    for size in few {
        let prefix = format!("groups of {size}: only ");
        assert!(
            warnings.iter().any(|w| w.starts_with(&prefix)),
            "no warning {prefix}…: {warnings:?}"
        );
    }
    for pair in rare {
        let prefix = format!("groups of {}: y_what {} (", pair[0], pair[1]);
        assert!(
            warnings.iter().any(|w| w.starts_with(&prefix)),
            "no warning {prefix}…: {warnings:?}"
        );
    }
}

#[test]
fn stats_of_converted_fixtures_match_an_independent_computation() {
    let dir = tempfile::tempdir().unwrap();
    let dataset = dir.path().join("dataset");
    convert_fixtures(&dataset);
    let (text, stats) = stats_json(&dataset);

    // The card written at convert time holds the same figures.
    assert_eq!(
        fs::read_to_string(dataset.join("stats.json")).unwrap(),
        text
    );
    assert_eq!(stats["format"], "tgm-stats/1");
    let manifest = read_json(&dataset.join("manifest.json"));
    assert_eq!(stats["labels"], manifest["labels"]);
    assert_eq!(stats["source"], "mcap");

    // Diagnostics totals: the manifest's per-input entries added up here.
    let inputs = manifest["inputs"].as_array().unwrap();
    assert_eq!(
        stats["diagnostics"]["inputs"].as_u64(),
        Some(inputs.len() as u64)
    );
    assert_eq!(stats["diagnostics"]["converted"].as_u64(), Some(3));
    let mut kinds = std::collections::BTreeMap::<String, (u64, u64)>::new();
    for input in inputs {
        for diagnostic in input["diagnostics"].as_array().unwrap() {
            let entry = kinds
                .entry(diagnostic["kind"].as_str().unwrap().to_string())
                .or_default();
            entry.0 += diagnostic["count"].as_u64().unwrap();
            entry.1 += 1;
        }
    }
    let totals: std::collections::BTreeMap<String, (u64, u64)> = stats["diagnostics"]["kinds"]
        .as_array()
        .unwrap()
        .iter()
        .map(|k| {
            (
                k["kind"].as_str().unwrap().to_string(),
                (k["count"].as_u64().unwrap(), k["inputs"].as_u64().unwrap()),
            )
        })
        .collect();
    assert_eq!(totals, kinds);

    // Row counts from the tables themselves.
    let graphs = read_table(&dataset.join("graphs.parquet"));
    assert_eq!(stats["decisions"].as_u64(), Some(graphs.num_rows() as u64));
    let sizes = i32_column(&graphs, "group_size");
    let node_rows: i32 = sizes.iter().map(|s| s.unwrap()).sum();
    assert_eq!(stats["node_rows"].as_i64(), Some(node_rows as i64));

    if let Some(expected) = python_figures("dataset", &dataset) {
        check_against_python(&stats, &expected);
    }

    // The card: a YAML header, then a row per group size with its sessions and decisions.
    let card = fs::read_to_string(dataset.join("README.md")).unwrap();
    assert!(card.starts_with("---\n"));
    let header = card[4..].split("\n---\n").next().unwrap();
    assert!(header.contains("\n  format: tgm-stats/1\n"), "{header}");
    assert!(header.contains("- config_name: graphs\n  data_files: graphs.parquet\n"));
    for group in stats["group_sizes"].as_array().unwrap() {
        let row = format!(
            "| {} | {} | {} |",
            group["group_size"], group["sessions"], group["decisions"]
        );
        assert!(card.contains(&row), "no row {row} in the card");
    }
    for warning in stats["warnings"].as_array().unwrap() {
        assert!(card.contains(&format!("- {}\n", warning.as_str().unwrap())));
    }

    // The manifest lists and hashes both files.
    for file in ["README.md", "stats.json"] {
        let entry = manifest["outputs"]
            .as_array()
            .unwrap()
            .iter()
            .find(|o| o["file"] == file)
            .unwrap_or_else(|| panic!("{file} in the manifest"));
        let hash = blake3::hash(&fs::read(dataset.join(file)).unwrap());
        assert_eq!(entry["blake3"].as_str(), Some(hash.to_hex().as_str()));
    }

    // On a terminal: the same tables as text.
    let human = tgm_ok(&["stats".as_ref(), dataset.as_os_str()]);
    assert!(human.contains("y_what by group size"), "{human}");
    assert!(human.contains("pitch_mean"), "{human}");
}

#[test]
fn stats_of_the_imported_released_what_data_match_the_released_parquet() {
    let Some(released) = released_dir() else {
        return;
    };
    let released_what = released.join("brainstorming_data_what_all_2-3");
    let dir = tempfile::tempdir().unwrap();
    let dataset = dir.path().join("released");
    tgm_ok(&[
        "import".as_ref(),
        "legacy".as_ref(),
        released_what.join("csv").as_os_str(),
        "--variant".as_ref(),
        "what".as_ref(),
        "--out".as_ref(),
        dataset.as_os_str(),
    ]);
    let (text, stats) = stats_json(&dataset);
    assert_eq!(
        fs::read_to_string(dataset.join("stats.json")).unwrap(),
        text
    );
    // The released data's own README: 30 dyad and triad sessions, 3206 decisions.
    assert_eq!(stats["sessions"], 30);
    assert_eq!(stats["decisions"], 3206);
    assert_eq!(stats["source"], "legacy-csv");
    if let Some(expected) = python_figures("released", &released_what) {
        check_against_python(&stats, &expected);
    }
    // In the released triads, "look more at" is 61 of the 1385 labelled decisions (4.4 %).
    let warnings: BTreeSet<&str> = stats["warnings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|w| w.as_str().unwrap())
        .collect();
    assert_eq!(
        warnings,
        BTreeSet::from(["groups of 3: y_what 0 (look) is 61 of 1385 labelled decisions (4.4 %)"])
    );
}

#[test]
fn annotate_rewrites_the_card_with_the_new_labels() {
    let dir = tempfile::tempdir().unwrap();
    let dataset = dir.path().join("dataset");
    convert_fixtures(&dataset);
    tgm_ok(&[
        "annotate".as_ref(),
        dataset.as_os_str(),
        "--pitch-threshold".as_ref(),
        "1e9".as_ref(),
    ]);
    let stats = read_json(&dataset.join("stats.json"));
    assert_eq!(stats["labels"]["theta"], 1e9);
    assert_eq!(stats["labels"]["theta_source"], "given");
    // No pitch is above 1e9 Hz, so no decision is of class 0 (look) or 2 (ideas).
    for group in stats["group_sizes"].as_array().unwrap() {
        assert_eq!(group["y_what"][0], 0, "{group}");
        assert_eq!(group["y_what"][2], 0, "{group}");
    }
    let (text, _) = stats_json(&dataset);
    assert_eq!(
        fs::read_to_string(dataset.join("stats.json")).unwrap(),
        text
    );
    let card = fs::read_to_string(dataset.join("README.md")).unwrap();
    assert!(card.contains("\n  theta: 1000000000\n"), "{card}");
}

#[test]
fn stats_of_a_folder_without_a_manifest_fail_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let output = run(["stats".as_ref(), dir.path().as_os_str()]);
    assert_eq!(exit_code(&output), 1);
    assert!(
        stderr(&output).contains("manifest.json"),
        "{}",
        stderr(&output)
    );
}

#[test]
fn diagnostics_totals_add_up_each_kind_over_the_inputs() {
    let dir = tempfile::tempdir().unwrap();
    let dataset = dir.path().join("dataset");
    let broken = [
        "truncated.mcap",
        "cut_at_record.mcap",
        "bitflip_zstd.mcap",
        "absurd_length.mcap",
        "nan_energy.mcap",
        "unknown_participant.mcap",
        "non_monotonic.mcap",
        "extra_topic.mcap",
        "no_session.mcap",
    ];
    let mut inputs = vec![fixture("dyad.mcap")];
    inputs.extend(broken.iter().map(|name| fixture(&format!("broken/{name}"))));
    let inputs: Vec<&Path> = inputs.iter().map(PathBuf::as_path).collect();
    let output = convert(&inputs, &dataset, &[]);
    assert_eq!(exit_code(&output), 3, "{}", stderr(&output));
    let (_, stats) = stats_json(&dataset);

    let diagnostics = &stats["diagnostics"];
    assert_eq!(diagnostics["inputs"], 10);
    assert_eq!(diagnostics["converted"], 9);
    assert_eq!(diagnostics["skipped"], 1);
    // Each broken file's diagnostics as fixtures/README.md describes them, totalled by hand;
    // kinds in the order of DiagnosticKind, as inspect lists them.
    let expected = [
        ("truncated", "loss", 2, 2),
        ("corrupt_record", "loss", 2, 2),
        ("missing_session_metadata", "fatal", 1, 1),
        ("unknown_participant", "loss", 100, 1),
        ("non_finite_number", "loss", 3, 1),
        ("duplicate_timestamp", "loss", 2, 1),
        ("backwards_timestamp", "loss", 1, 1),
        ("unknown_schema", "notice", 1, 1),
        ("suspicious_schema", "loss", 1, 1),
    ];
    let kinds: Vec<(&str, &str, u64, u64)> = diagnostics["kinds"]
        .as_array()
        .unwrap()
        .iter()
        .map(|kind| {
            (
                kind["kind"].as_str().unwrap(),
                kind["severity"].as_str().unwrap(),
                kind["count"].as_u64().unwrap(),
                kind["inputs"].as_u64().unwrap(),
            )
        })
        .collect();
    assert_eq!(kinds, expected);

    let card = fs::read_to_string(dataset.join("README.md")).unwrap();
    assert!(
        card.contains("## Diagnostics (10 input(s): 9 converted, 1 skipped)\n"),
        "{card}"
    );
    assert!(card.contains("| truncated | loss | 2 | 2 |\n"), "{card}");
}

/// A label or group size no tgm dataset holds (a hand-edited or hostile `graphs.parquet`) is an
/// error naming the file and the value, not an allocation sized by it.
#[test]
fn an_impossible_label_or_group_size_is_an_error_naming_it() {
    if !python_with(&["pyarrow"]) {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let dataset = dir.path().join("dataset");
    convert_fixtures(&dataset);
    for (column, value, expected) in [
        ("y_who", "2000000000", "y_who 2000000000"),
        ("y_who", "-1", "y_who -1"),
        ("y_what", "7", "y_what 7"),
        ("group_size", "1000000000", "group_size 1000000000"),
    ] {
        let edited = dir.path().join(format!("edited-{column}-{value}"));
        copy_dir(&dataset, &edited);
        let graphs = edited.join("graphs.parquet");
        let script = format!(
            "import pyarrow as pa, pyarrow.parquet as pq, sys\n\
             table = pq.read_table(sys.argv[1])\n\
             column = table.column('{column}').to_pylist()\n\
             column[0] = {value}\n\
             index = table.schema.get_field_index('{column}')\n\
             field = table.schema.field(index)\n\
             table = table.set_column(index, field, pa.array(column, type=field.type))\n\
             pq.write_table(table, sys.argv[1])\n"
        );
        let status = std::process::Command::new("python3")
            .args(["-c", &script])
            .arg(&graphs)
            .status()
            .expect("python3 runs");
        assert!(status.success(), "rewriting {column}");
        // A forged manifest to match, so that the table's values themselves are read.
        let manifest_path = edited.join("manifest.json");
        let mut manifest = read_json(&manifest_path);
        let bytes = fs::read(&graphs).unwrap();
        for output in manifest["outputs"].as_array_mut().unwrap() {
            if output["file"] == "graphs.parquet" {
                output["size"] = bytes.len().into();
                output["blake3"] = blake3::hash(&bytes).to_hex().to_string().into();
            }
        }
        fs::write(&manifest_path, manifest.to_string()).unwrap();
        let output = run(["stats".as_ref(), edited.as_os_str()]);
        let message = stderr(&output);
        assert_eq!(exit_code(&output), 1, "{column} = {value}: {message}");
        assert!(
            message.contains("graphs.parquet") && message.contains(expected),
            "{column} = {value}: {message}"
        );
    }
}

/// A copy of a dataset folder (its files are all at the top level).
fn copy_dir(from: &Path, to: &Path) {
    fs::create_dir_all(to).unwrap();
    for entry in fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        fs::copy(entry.path(), to.join(entry.file_name())).unwrap();
    }
}

/// A table that is not the one the manifest lists (another dataset's copied in, or one edited
/// after tgm wrote it) is refused by every command that reads the dataset, naming the table;
/// so is a manifest cut short. They printed the other table's figures under this manifest,
/// exit 0 (split certified a dataset with a truncated manifest).
#[test]
fn a_dataset_whose_files_are_not_those_its_manifest_lists_is_refused() {
    use std::ffi::OsString;
    let dir = tempfile::tempdir().unwrap();
    let (one, other) = (dir.path().join("one"), dir.path().join("other"));
    assert_eq!(exit_code(&convert(&[&fixture("dyad.mcap")], &one, &[])), 0);
    assert_eq!(
        exit_code(&convert(&[&fixture("triad.mcap")], &other, &[])),
        0
    );
    let (splits, tree, page) = (
        dir.path().join("splits.json"),
        dir.path().join("tree"),
        dir.path().join("page.html"),
    );
    let commands = |dataset: &Path| -> Vec<Vec<OsString>> {
        let dataset = OsString::from(dataset);
        vec![
            vec!["stats".into(), dataset.clone()],
            vec!["annotate".into(), dataset.clone()],
            vec![
                "split".into(),
                dataset.clone(),
                "--scheme".into(),
                "kfold".into(),
                "--seed".into(),
                "1".into(),
                "--out".into(),
                splits.clone().into(),
            ],
            vec![
                "export".into(),
                "legacy".into(),
                dataset.clone(),
                "--variant".into(),
                "who".into(),
                "--out".into(),
                tree.clone().into(),
            ],
            vec![
                "report".into(),
                dataset,
                "--out".into(),
                page.clone().into(),
            ],
        ]
    };
    // The card is the user's to edit before publishing; only the tables are checked.
    let mut card = fs::read_to_string(one.join("README.md")).unwrap();
    card.push_str("\nEdited by hand.\n");
    fs::write(one.join("README.md"), card).unwrap();
    let output = run(["stats".as_ref(), one.as_os_str()]);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    fs::copy(other.join("nodes.parquet"), one.join("nodes.parquet")).unwrap();
    for command in commands(&one) {
        let output = run(&command);
        assert_eq!(exit_code(&output), 1, "{command:?}: {}", stderr(&output));
        assert!(
            stderr(&output).contains("nodes.parquet: not the file the manifest lists"),
            "{command:?}: {}",
            stderr(&output)
        );
    }
    let text = fs::read_to_string(other.join("manifest.json")).unwrap();
    fs::write(other.join("manifest.json"), &text[..text.len() / 2]).unwrap();
    for command in commands(&other) {
        let output = run(&command);
        assert_eq!(exit_code(&output), 1, "{command:?}: {}", stderr(&output));
    }
    assert!(!splits.exists() && !tree.exists() && !page.exists());
}
