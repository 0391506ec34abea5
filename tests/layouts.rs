//! The same content from another writer: Python's `mcap` writer, with the JSON payloads in the
//! compact layout and in `json.dumps`' default spaced one (issue 12), converts to the same tables
//! as the recording tgm's simulator wrote.

mod common;

use common::*;
use std::fs;
use std::path::Path;

const TABLES: [&str; 3] = ["graphs.parquet", "nodes.parquet", "edges.parquet"];

/// `bench/python_writer.py --layout LAYOUT SOURCE TARGET`; its report, or `None` (after a skip
/// message, a failure in CI) where python3 lacks the `mcap` package (`.ci/run` installs it).
fn rewrite(layout: &str, source: &Path, target: &Path) -> Option<serde_json::Value> {
    if !python_with(&["mcap", "zstandard"]) {
        return None;
    }
    let output = std::process::Command::new("python3")
        .arg(repo().join("bench/python_writer.py"))
        .args(["--layout", layout])
        .arg(source)
        .arg(target)
        .output()
        .expect("python3 runs");
    assert!(output.status.success(), "{}", stderr(&output));
    Some(serde_json::from_str(&stdout(&output)).expect("a JSON report"))
}

fn converted(input: &Path, out: &Path) -> Vec<Vec<u8>> {
    let output = run([
        "convert".as_ref(),
        input.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
    ]);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    let manifest = read_json(&out.join("manifest.json"));
    assert_eq!(
        diagnostic_counts(&manifest["inputs"][0]),
        Default::default(),
        "{manifest}"
    );
    assert!(
        manifest["inputs"][0]["decisions"].as_u64() > Some(0),
        "{manifest}"
    );
    TABLES
        .iter()
        .map(|table| fs::read(out.join(table)).expect("table"))
        .collect()
}

#[test]
fn another_writers_compact_and_spaced_json_convert_to_the_same_tables() {
    let dir = tempfile::tempdir().expect("tempdir");
    let source = fixture("triad.mcap");
    let compact = dir.path().join("compact.mcap");
    let spaced = dir.path().join("spaced.mcap");
    let Some(compact_report) = rewrite("compact", &source, &compact) else {
        return;
    };
    let spaced_report = rewrite("spaced", &source, &spaced).expect("python ran once");
    assert_eq!(compact_report["messages"], spaced_report["messages"]);
    // `, ` and `: ` instead of `,` and `:`: every payload grows by one byte per separator.
    assert!(
        spaced_report["payload_bytes"].as_u64() > compact_report["payload_bytes"].as_u64(),
        "{compact_report} {spaced_report}"
    );
    let expected = converted(&source, &dir.path().join("tgm-dataset"));
    for (name, input) in [("compact", &compact), ("spaced", &spaced)] {
        let tables = converted(input, &dir.path().join(format!("{name}-dataset")));
        for (table, (found, wanted)) in TABLES.iter().zip(tables.iter().zip(&expected)) {
            assert!(
                found == wanted,
                "{name}: {table} differs from tgm's writer's"
            );
        }
    }
}
