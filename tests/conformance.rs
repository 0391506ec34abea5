//! `tgm inspect` over the MCAP conformance suite (`../shared/mcap-conformance`, or the folder
//! `TGM_MCAP_CONFORMANCE` names). Each `.mcap` there has a `.json` listing its records.
//!
//! The suite's `.mcap` files in this checkout are Git LFS pointers, not MCAP: each must get a clear
//! `not_mcap` explanation, without a panic. Where a file is real MCAP, its message counts must match
//! its description. Because the pointers hide the content, the content of every description is
//! also written out again with mcap's own writer (same records, same chunking and index features;
//! the suite's `pad` feature, extra bytes inside records, cannot be reproduced with it) and read
//! back exactly.

mod common;

use common::diagnostic_counts;
use mcap::records::{MessageHeader, Metadata};
use mcap::{Attachment, WriteOptions};
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn suite() -> Option<PathBuf> {
    let dir = std::env::var_os("TGM_MCAP_CONFORMANCE")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/mcap-conformance")
        });
    if dir.is_dir() {
        Some(dir)
    } else {
        eprintln!("skipped: no MCAP conformance suite at {}", dir.display());
        None
    }
}

/// Every `.mcap` of the suite with its description, sorted by path.
fn cases(dir: &Path) -> Vec<(PathBuf, Value)> {
    let mut cases = Vec::new();
    for group in std::fs::read_dir(dir).expect("suite folder") {
        let group = group.expect("entry").path();
        if !group.is_dir() {
            continue;
        }
        for file in std::fs::read_dir(&group).expect("group folder") {
            let path = file.expect("entry").path();
            if path.extension().is_some_and(|e| e == "mcap") {
                let text =
                    std::fs::read_to_string(path.with_extension("json")).expect("description");
                cases.push((
                    path,
                    serde_json::from_str(&text).expect("description is JSON"),
                ));
            }
        }
    }
    cases.sort_by(|a, b| a.0.cmp(&b.0));
    assert!(!cases.is_empty(), "no .mcap files in {}", dir.display());
    cases
}

/// The records of the data section (the summary repeats some of them).
fn data_records(description: &Value) -> Vec<&Value> {
    description["records"]
        .as_array()
        .expect("records")
        .iter()
        .take_while(|record| record["type"] != "DataEnd")
        .collect()
}

/// A field of a described record.
fn field<'a>(record: &'a Value, name: &str) -> &'a Value {
    record["fields"]
        .as_array()
        .expect("fields")
        .iter()
        .find(|pair| pair[0] == name)
        .map(|pair| &pair[1])
        .unwrap_or_else(|| panic!("field {name} in {record}"))
}

fn number(record: &Value, name: &str) -> u64 {
    field(record, name)
        .as_str()
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("numeric field {name}"))
}

fn text<'a>(record: &'a Value, name: &str) -> &'a str {
    field(record, name).as_str().expect("string field")
}

fn bytes(record: &Value, name: &str) -> Vec<u8> {
    field(record, name)
        .as_array()
        .expect("byte list")
        .iter()
        .map(|b| b.as_str().and_then(|s| s.parse().ok()).expect("byte"))
        .collect()
}

fn string_map(record: &Value, name: &str) -> BTreeMap<String, String> {
    field(record, name)
        .as_object()
        .expect("map")
        .iter()
        .map(|(k, v)| (k.clone(), v.as_str().expect("string value").to_owned()))
        .collect()
}

/// Per channel id: (topic, schema name, message count, first log time, last log time).
type Expected = BTreeMap<u64, (String, Option<String>, u64, u64, u64)>;

fn expected_channels(description: &Value) -> Expected {
    let records = data_records(description);
    let schemas: BTreeMap<u64, String> = records
        .iter()
        .filter(|r| r["type"] == "Schema")
        .map(|r| (number(r, "id"), text(r, "name").to_owned()))
        .collect();
    let mut channels: Expected = BTreeMap::new();
    for record in &records {
        if record["type"] == "Channel" {
            let schema = schemas.get(&number(record, "schema_id")).cloned();
            channels.insert(
                number(record, "id"),
                (text(record, "topic").to_owned(), schema, 0, u64::MAX, 0),
            );
        }
    }
    for record in records.iter().filter(|r| r["type"] == "Message") {
        let log_time = number(record, "log_time");
        let channel = channels
            .get_mut(&number(record, "channel_id"))
            .expect("message on a described channel");
        channel.2 += 1;
        channel.3 = channel.3.min(log_time);
        channel.4 = channel.4.max(log_time);
    }
    channels
}

fn inspect_json(files: &[PathBuf]) -> (Output, Vec<Value>) {
    let output = Command::new(env!("CARGO_BIN_EXE_tgm"))
        .arg("inspect")
        .arg("--json")
        .args(files)
        .output()
        .expect("tgm runs");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    let reports: Vec<Value> = String::from_utf8_lossy(&output.stdout)
        .lines()
        .map(|line| serde_json::from_str(line).expect("each line is one JSON object"))
        .collect();
    assert_eq!(reports.len(), files.len(), "one JSON line per file");
    (output, reports)
}

/// A valid non-TGM file: described correctly, clean, and only the notices a non-TGM file gets.
fn assert_reads_as_described(report: &Value, description: &Value, name: &str) {
    let expected = expected_channels(description);
    let messages: u64 = expected.values().map(|c| c.2).sum();
    assert_eq!(report["messages_read"], messages, "{name}");
    assert_eq!(report["messages_used"], 0, "{name}");
    assert_eq!(report["tgm"], false, "{name}");
    assert_eq!(report["outcome"], "clean", "{name}");
    let channels = report["channels"].as_array().expect("channels");
    assert_eq!(channels.len(), expected.len(), "{name}");
    for channel in channels {
        let id = channel["channel_id"].as_u64().expect("id");
        let (topic, schema, count, first, last) = &expected[&id];
        assert_eq!(channel["topic"], topic.as_str(), "{name}");
        assert_eq!(channel["schema"].as_str(), schema.as_deref(), "{name}");
        assert_eq!(channel["messages"], *count, "{name}");
        if *count > 0 {
            assert_eq!(channel["first_log_time"], *first, "{name}");
            assert_eq!(channel["last_log_time"], *last, "{name}");
        }
    }
    let with_messages = expected.values().filter(|c| c.2 > 0).count() as u64;
    let mut expected_kinds = BTreeMap::from([
        ("missing_session_metadata".to_owned(), 1),
        ("no_tgm_messages".to_owned(), 1),
    ]);
    if with_messages > 0 {
        expected_kinds.insert("unknown_schema".to_owned(), with_messages);
    }
    assert_eq!(diagnostic_counts(report), expected_kinds, "{name}");
}

fn is_lfs_pointer(path: &Path) -> bool {
    std::fs::read(path)
        .map(|content| content.starts_with(b"version https://git-lfs.github.com/spec/"))
        .unwrap_or(false)
}

#[test]
fn every_conformance_file_gets_a_clear_answer_without_a_panic() {
    let Some(dir) = suite() else { return };
    let cases = cases(&dir);
    let files: Vec<PathBuf> = cases.iter().map(|(path, _)| path.clone()).collect();
    let (output, reports) = inspect_json(&files);
    let mut pointers = 0;
    for ((path, description), report) in cases.iter().zip(&reports) {
        let name = path.display().to_string();
        assert_eq!(report["file"], name.as_str());
        if is_lfs_pointer(path) {
            pointers += 1;
            assert_eq!(
                diagnostic_counts(report),
                BTreeMap::from([("not_mcap".to_owned(), 1)]),
                "{name}"
            );
            let detail = report["diagnostics"][0]["first"]["detail"]
                .as_str()
                .expect("detail");
            assert!(detail.contains("Git LFS pointer"), "{name}: {detail}");
            assert_eq!(report["outcome"], "data_loss", "{name}");
        } else {
            assert_reads_as_described(report, description, &name);
        }
    }
    let expected_code = if pointers > 0 { 3 } else { 0 };
    assert_eq!(output.status.code(), Some(expected_code));
}

/// Writes the data-section records of a description with mcap's writer, honouring the variant's
/// chunking and index features.
fn rewrap(description: &Value, path: &Path) {
    let features: Vec<&str> = description["meta"]["variant"]["features"]
        .as_array()
        .expect("features")
        .iter()
        .map(|f| f.as_str().expect("feature"))
        .collect();
    let has = |feature: &str| features.contains(&feature);
    let options = WriteOptions::new()
        .compression(None)
        .use_chunks(has("ch"))
        .emit_message_indexes(has("mx"))
        .emit_chunk_indexes(has("chx"))
        .emit_statistics(has("st"))
        .emit_summary_offsets(has("sum"))
        .repeat_channels(has("rch"))
        .repeat_schemas(has("rsh"))
        .emit_metadata_indexes(has("mdx"))
        .emit_attachment_indexes(has("ax"));
    let file = std::fs::File::create(path).expect("create");
    let mut writer = options
        .create(std::io::BufWriter::new(file))
        .expect("writer");
    for record in data_records(description) {
        match record["type"].as_str().expect("type") {
            "Schema" => {
                let id = number(record, "id") as u16;
                writer
                    .add_schema_with_id(
                        id,
                        text(record, "name"),
                        text(record, "encoding"),
                        &bytes(record, "data"),
                    )
                    .expect("schema");
            }
            "Channel" => {
                writer
                    .add_channel_with_id(
                        number(record, "id") as u16,
                        number(record, "schema_id") as u16,
                        text(record, "topic"),
                        text(record, "message_encoding"),
                        &string_map(record, "metadata"),
                    )
                    .expect("channel");
            }
            "Message" => {
                let header = MessageHeader {
                    channel_id: number(record, "channel_id") as u16,
                    sequence: number(record, "sequence") as u32,
                    log_time: number(record, "log_time"),
                    publish_time: number(record, "publish_time"),
                };
                writer
                    .write_to_known_channel(&header, &bytes(record, "data"))
                    .expect("message");
            }
            "Attachment" => {
                writer
                    .attach(&Attachment {
                        log_time: number(record, "log_time"),
                        create_time: number(record, "create_time"),
                        name: text(record, "name").to_owned(),
                        media_type: text(record, "media_type").to_owned(),
                        data: bytes(record, "data").into(),
                    })
                    .expect("attachment");
            }
            "Metadata" => {
                writer
                    .write_metadata(&Metadata {
                        name: text(record, "name").to_owned(),
                        metadata: string_map(record, "metadata"),
                    })
                    .expect("metadata");
            }
            // The header and everything the writer derives (indexes, statistics) are its own.
            _ => {}
        }
    }
    writer.finish().expect("finish");
}

#[test]
fn conformance_content_rewritten_by_the_mcap_writer_reads_exactly_as_described() {
    let Some(dir) = suite() else { return };
    let cases = cases(&dir);
    let out = tempfile::tempdir().expect("tempdir");
    let mut files = Vec::new();
    for (index, (_, description)) in cases.iter().enumerate() {
        let path = out.path().join(format!("{index:03}.mcap"));
        rewrap(description, &path);
        files.push(path);
    }
    let (output, reports) = inspect_json(&files);
    for ((source, description), report) in cases.iter().zip(&reports) {
        assert_reads_as_described(report, description, &source.display().to_string());
    }
    assert_eq!(output.status.code(), Some(0));

    let text = Command::new(env!("CARGO_BIN_EXE_tgm"))
        .arg("inspect")
        .arg(&files[0])
        .output()
        .expect("tgm runs");
    let stdout = String::from_utf8_lossy(&text.stdout);
    assert!(stdout.contains("not a TGM recording"), "{stdout}");
    assert_eq!(text.status.code(), Some(0));
}
