//! Every `--json` output and every JSON file tgm writes names its format (`tgm-<output>/<N>`,
//! README.md's "JSON outputs"), driving the binary through one small pipeline: simulate, inspect,
//! convert, annotate, stats, export, import, split.

mod common;

use common::{exit_code, read_json, run, stderr, stdout};
use serde_json::Value;
use std::path::Path;

fn path_str(path: &Path) -> &str {
    path.to_str().expect("test paths are UTF-8")
}

/// Runs tgm, which must succeed, and parses what it printed as one JSON document.
fn json_of(args: &[&str]) -> Value {
    let output = run(args);
    assert_eq!(exit_code(&output), 0, "tgm {args:?}: {}", stderr(&output));
    serde_json::from_str(&stdout(&output)).unwrap_or_else(|e| panic!("tgm {args:?}: {e}"))
}

#[test]
fn every_json_output_names_its_format() {
    let work = tempfile::tempdir().expect("tempdir");
    let recordings = work.path().join("sim");
    let dataset = work.path().join("dataset");
    let exported = work.path().join("csv");
    let imported = work.path().join("imported");
    let splits = work.path().join("splits.json");

    let simulated = json_of(&[
        "simulate",
        "--out",
        path_str(&recordings),
        "--groups",
        "2,3",
        "--minutes",
        "0.5",
        "--seed",
        "4",
        "--json",
    ]);
    assert_eq!(simulated["format"], "tgm-simulate/1");
    let sessions = simulated["sessions"].as_array().expect("sessions");
    assert_eq!(sessions.len(), 2, "one per group size given");
    let files: Vec<String> = sessions
        .iter()
        .map(|s| s["mcap"].as_str().expect("mcap path").to_owned())
        .collect();

    let inspected = run(["inspect", "--json", &files[0], &files[1]]);
    assert_eq!(exit_code(&inspected), 0, "{}", stderr(&inspected));
    let lines: Vec<Value> = stdout(&inspected)
        .lines()
        .map(|line| serde_json::from_str(line).expect("one JSON object per line"))
        .collect();
    assert_eq!(lines.len(), 2, "one line per file");
    for (line, file) in lines.iter().zip(&files) {
        assert_eq!(line["format"], "tgm-inspect/1");
        assert_eq!(line["file"], file.as_str());
    }
    // A file that cannot be opened still gets a line in the same format.
    let missing = work.path().join("missing.mcap");
    let failed = run(["inspect", "--json", path_str(&missing)]);
    assert_eq!(exit_code(&failed), 1);
    let line: Value = serde_json::from_str(stdout(&failed).trim()).expect("one JSON line");
    assert_eq!(line["format"], "tgm-inspect/1");
    assert!(line["error"].is_string(), "{line}");

    let converted = json_of(&[
        "convert",
        path_str(&recordings),
        "--out",
        path_str(&dataset),
        "--json",
    ]);
    assert_eq!(converted["format"], "tgm-dataset/1");
    // What convert prints is the manifest it wrote.
    assert_eq!(converted, read_json(&dataset.join("manifest.json")));
    assert_eq!(converted["inputs"].as_array().expect("inputs").len(), 2);

    let annotated = json_of(&[
        "annotate",
        path_str(&dataset),
        "--pitch-threshold",
        "150",
        "--json",
    ]);
    assert_eq!(annotated["format"], "tgm-dataset/1");
    assert_eq!(annotated["labels"]["theta"], 150.0);
    assert_eq!(annotated, read_json(&dataset.join("manifest.json")));

    let stats = json_of(&["stats", path_str(&dataset), "--json"]);
    assert_eq!(stats["format"], "tgm-stats/1");
    // What stats prints is what annotate wrote into the dataset, with annotate's theta.
    assert_eq!(stats, read_json(&dataset.join("stats.json")));
    assert_eq!(stats["labels"]["theta"], 150.0);

    let export = json_of(&[
        "export",
        "legacy",
        path_str(&dataset),
        "--variant",
        "who",
        "--out",
        path_str(&exported),
        "--json",
    ]);
    assert_eq!(export["format"], "tgm-export/1");
    assert_eq!(export["sessions"], 2);
    assert_eq!(export["variant"], "who");

    let import = json_of(&[
        "import",
        "legacy",
        path_str(&exported),
        "--variant",
        "who",
        "--out",
        path_str(&imported),
        "--json",
    ]);
    assert_eq!(import["format"], "tgm-dataset/1");
    assert_eq!(import["source"], "legacy-csv");
    assert_eq!(import, read_json(&imported.join("manifest.json")));

    let split = json_of(&[
        "split",
        path_str(&dataset),
        "--scheme",
        "kfold",
        "--folds",
        "2",
        "--seed",
        "1",
        "--out",
        path_str(&splits),
        "--json",
    ]);
    assert_eq!(split["format"], "tgm-split/1");
    assert_eq!(split["splits_file"], path_str(&splits));
    let file = read_json(&splits);
    assert_eq!(file["format"], "tgm-splits/1");
    assert_eq!(file["format_version"], 1);
    assert_eq!(file["sessions"].as_array().expect("sessions").len(), 2);
    assert_eq!(split["sizes"], file["sizes"]);
}
