//! The MCAP conformance suite: Foxglove's files, MIT-licensed, carried in
//! `tests/data/mcap-conformance/` with their LICENSE. Beside each `.mcap` a `.json` lists the
//! records a reader must see: the data section with chunks unpacked (chunk and message index
//! records are not listed), the data end record, the summary section and the footer.
//!
//! Every file is checked twice against its listing: through the binary (`tgm inspect --json`
//! describes each channel as listed, with only the notices of a file that holds nothing of the
//! contract), and through tgm's record layer, the code `convert` reads with (framing, chunk
//! decoder, record parsers, summary), which must yield every listed record in order with the
//! fields it parses.

mod common;

use common::diagnostic_counts;
use mcap::records::op;
use serde_json::Value;
use std::collections::BTreeMap;
use std::fs::File;
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use tgm::record::chunk::{ChunkDecoder, Extent};
use tgm::record::framing::Framer;
use tgm::record::{summary, wire};

/// The suite's feature groups: every one of them must be there.
const GROUPS: [&str; 6] = [
    "NoData",
    "OneAttachment",
    "OneMessage",
    "OneMetadata",
    "OneSchemalessMessage",
    "TenMessages",
];

fn suite() -> PathBuf {
    common::repo().join("tests/data/mcap-conformance")
}

/// Every `.mcap` of the suite with its listing, sorted by path.
fn cases() -> Vec<(PathBuf, Value)> {
    let dir = suite();
    let mut cases = Vec::new();
    for group in GROUPS {
        let mut in_group = 0;
        for file in std::fs::read_dir(dir.join(group)).expect("group folder") {
            let path = file.expect("entry").path();
            if path.extension().is_some_and(|e| e == "mcap") {
                let text = std::fs::read_to_string(path.with_extension("json")).expect("listing");
                cases.push((path, serde_json::from_str(&text).expect("listing is JSON")));
                in_group += 1;
            }
        }
        assert!(in_group > 0, "no .mcap files in {group}");
    }
    cases.sort_by(|a, b| a.0.cmp(&b.0));
    cases
}

fn records(listing: &Value) -> &[Value] {
    listing["records"].as_array().expect("records")
}

fn of_type<'a>(listing: &'a Value, kind: &'a str) -> impl Iterator<Item = &'a Value> {
    records(listing).iter().filter(move |r| r["type"] == kind)
}

/// The records of the data section (the summary repeats some of them).
fn data_records(listing: &Value) -> impl Iterator<Item = &Value> {
    records(listing)
        .iter()
        .take_while(|record| record["type"] != "DataEnd")
}

/// A field of a listed record.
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

// ---- Through the binary ----

/// Per channel id: (topic, schema name, message count, first log time, last log time).
type Expected = BTreeMap<u64, (String, Option<String>, u64, u64, u64)>;

fn expected_channels(listing: &Value) -> Expected {
    let schemas: BTreeMap<u64, String> = data_records(listing)
        .filter(|r| r["type"] == "Schema")
        .map(|r| (number(r, "id"), text(r, "name").to_owned()))
        .collect();
    let mut channels: Expected = BTreeMap::new();
    for record in data_records(listing).filter(|r| r["type"] == "Channel") {
        let schema = schemas.get(&number(record, "schema_id")).cloned();
        channels.insert(
            number(record, "id"),
            (text(record, "topic").to_owned(), schema, 0, u64::MAX, 0),
        );
    }
    for record in data_records(listing).filter(|r| r["type"] == "Message") {
        let log_time = number(record, "log_time");
        let channel = channels
            .get_mut(&number(record, "channel_id"))
            .expect("message on a listed channel");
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
    for report in &reports {
        assert_eq!(report["format"], "tgm-inspect/1");
    }
    (output, reports)
}

/// A valid non-TGM file: described as listed, with only the diagnostics of a file that holds
/// nothing of the contract; two of them are fatal, so it is not clean.
fn assert_reads_as_listed(report: &Value, listing: &Value, name: &str) {
    let expected = expected_channels(listing);
    let messages: u64 = expected.values().map(|c| c.2).sum();
    assert_eq!(report["messages_read"], messages, "{name}");
    assert_eq!(report["messages_used"], 0, "{name}");
    assert_eq!(report["tgm"], false, "{name}");
    assert_eq!(report["outcome"], "data_loss", "{name}");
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

#[test]
fn inspect_describes_every_conformance_file_as_listed() {
    let cases = cases();
    let files: Vec<PathBuf> = cases.iter().map(|(path, _)| path.clone()).collect();
    let (output, reports) = inspect_json(&files);
    for ((path, listing), report) in cases.iter().zip(&reports) {
        let name = path.display().to_string();
        assert_eq!(report["file"], name.as_str());
        assert_reads_as_listed(report, listing, &name);
    }
    assert_eq!(output.status.code(), Some(3));

    let text = Command::new(env!("CARGO_BIN_EXE_tgm"))
        .arg("inspect")
        .arg(&files[0])
        .output()
        .expect("tgm runs");
    let stdout = String::from_utf8_lossy(&text.stdout);
    assert!(stdout.contains("not a TGM recording"), "{stdout}");
    assert_eq!(text.status.code(), Some(3));
}

#[test]
fn a_git_lfs_pointer_in_place_of_a_recording_is_named_as_such() {
    let dir = tempfile::tempdir().expect("tempdir");
    let pointer = dir.path().join("OneMessage.mcap");
    std::fs::write(
        &pointer,
        "version https://git-lfs.github.com/spec/v1\n\
         oid sha256:4d7a214614ab2935c943f9e0ff69d22eadbb8f32b1258daaa5e2ca24d17e2393\n\
         size 500\n",
    )
    .expect("write");
    let (output, reports) = inspect_json(&[pointer]);
    let report = &reports[0];
    assert_eq!(
        diagnostic_counts(report),
        BTreeMap::from([("not_mcap".to_owned(), 1)])
    );
    let detail = report["diagnostics"][0]["first"]["detail"]
        .as_str()
        .expect("detail");
    assert!(detail.contains("Git LFS pointer"), "{detail}");
    assert_eq!(report["outcome"], "data_loss");
    assert_eq!(output.status.code(), Some(3));
}

// ---- Through the record layer ----

fn show_bytes(data: &[u8]) -> String {
    format!("{data:?}")
}

/// One listed record in the terms tgm's record parsers give (the fields they do not parse, such
/// as a message's sequence or a schema's data, are left out on both sides).
fn listed(record: &Value) -> String {
    let kind = record["type"].as_str().expect("type");
    match kind {
        "Schema" => format!(
            "Schema {} {:?} {:?}",
            number(record, "id"),
            text(record, "name"),
            text(record, "encoding")
        ),
        "Channel" => format!(
            "Channel {} schema {} {:?} {:?}",
            number(record, "id"),
            number(record, "schema_id"),
            text(record, "topic"),
            text(record, "message_encoding")
        ),
        "Message" => format!(
            "Message channel {} at {} {}",
            number(record, "channel_id"),
            number(record, "log_time"),
            show_bytes(&bytes(record, "data"))
        ),
        "Metadata" => format!(
            "Metadata {:?} {:?}",
            text(record, "name"),
            string_map(record, "metadata")
        ),
        "ChunkIndex" => format!(
            "ChunkIndex {}..{} at {} length {}",
            number(record, "message_start_time"),
            number(record, "message_end_time"),
            number(record, "chunk_start_offset"),
            number(record, "chunk_length")
        ),
        "MetadataIndex" => format!(
            "MetadataIndex {:?} at {} length {}",
            text(record, "name"),
            number(record, "offset"),
            number(record, "length")
        ),
        "Footer" => format!(
            "Footer summary {} offsets {} crc {}",
            number(record, "summary_start"),
            number(record, "summary_offset_start"),
            number(record, "summary_crc")
        ),
        other => other.to_owned(),
    }
}

fn parsed<T>(result: Result<T, wire::WireError>, what: &str) -> T {
    result.unwrap_or_else(|error| panic!("{what}: {error}"))
}

/// One record as tgm's parsers read it, in the form of [`listed`].
fn read_back(opcode: u8, body: &[u8], name: &str) -> String {
    match opcode {
        op::HEADER => "Header".to_owned(),
        op::SCHEMA => {
            let schema = parsed(wire::schema(body), name);
            format!(
                "Schema {} {:?} {:?}",
                schema.id, schema.name, schema.encoding
            )
        }
        op::CHANNEL => {
            let channel = parsed(wire::channel(body), name);
            format!(
                "Channel {} schema {} {:?} {:?}",
                channel.id, channel.schema_id, channel.topic, channel.message_encoding
            )
        }
        op::MESSAGE => {
            let message = parsed(wire::message(body), name);
            format!(
                "Message channel {} at {} {}",
                message.channel_id,
                message.log_time,
                show_bytes(message.data)
            )
        }
        op::METADATA => {
            let metadata = parsed(wire::metadata(body), name);
            let entries: BTreeMap<String, String> = metadata
                .entries
                .iter()
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect();
            format!("Metadata {:?} {entries:?}", metadata.name)
        }
        op::CHUNK_INDEX => {
            let index = parsed(wire::chunk_index(body), name);
            format!(
                "ChunkIndex {}..{} at {} length {}",
                index.message_start_time,
                index.message_end_time,
                index.chunk_start_offset,
                index.chunk_length
            )
        }
        op::METADATA_INDEX => {
            let index = parsed(wire::metadata_index(body), name);
            format!(
                "MetadataIndex {:?} at {} length {}",
                index.name, index.offset, index.length
            )
        }
        op::FOOTER => {
            let footer = parsed(wire::footer(body), name);
            format!(
                "Footer summary {} offsets {} crc {}",
                footer.summary_start, footer.summary_offset_start, footer.summary_crc
            )
        }
        op::ATTACHMENT => "Attachment".to_owned(),
        op::ATTACHMENT_INDEX => "AttachmentIndex".to_owned(),
        op::STATISTICS => "Statistics".to_owned(),
        op::SUMMARY_OFFSET => "SummaryOffset".to_owned(),
        op::DATA_END => "DataEnd".to_owned(),
        other => panic!("{name}: unexpected opcode {other:#04x}"),
    }
}

/// Every record of a file as tgm's record layer reads it: top-level records framed from the start
/// with the data section CRC checked, chunks checked and unpacked in place of the chunk record,
/// message indexes left out (as in the listings).
fn records_read_by_tgm(path: &Path) -> Vec<String> {
    let name = path.display().to_string();
    let file = File::open(path).expect("open");
    let mut framer = Framer::from_start(file, true).expect("framer");
    let mut decoder = ChunkDecoder::default();
    let mut read = Vec::new();
    framer
        .for_each_record(|opcode, body, offset| {
            match opcode {
                op::CHUNK => {
                    let inner = decoder
                        .records(body, Extent::Complete)
                        .unwrap_or_else(|problem| panic!("{name}: chunk at {offset}: {problem:?}"));
                    for record in wire::Records::new(inner) {
                        let record = record
                            .unwrap_or_else(|error| panic!("{name}: chunk at {offset}: {error}"));
                        read.push(read_back(record.opcode, record.body, &name));
                    }
                }
                op::MESSAGE_INDEX => {}
                _ => read.push(read_back(opcode, body, &name)),
            }
            ControlFlow::Continue(())
        })
        .unwrap_or_else(|error| panic!("{name}: {error:?}"));
    read
}

#[test]
fn the_record_layer_reads_every_record_of_every_conformance_file_as_listed() {
    let mut checked = 0;
    for (path, listing) in cases() {
        let expected: Vec<String> = records(&listing).iter().map(listed).collect();
        assert_eq!(records_read_by_tgm(&path), expected, "{}", path.display());
        checked += 1;
    }
    assert_eq!(checked, 416, "the suite's 416 files");
}

#[test]
fn the_summary_reader_finds_what_the_footer_and_summary_list() {
    for (path, listing) in cases() {
        let name = path.display().to_string();
        let mut file = File::open(&path).expect("open");
        let length = file.metadata().expect("metadata").len();
        let facts = summary::read(&mut file, length, "tgm.session").expect("read");
        let footer = records(&listing)
            .iter()
            .find(|r| r["type"] == "Footer")
            .expect("a footer");
        assert!(facts.has_footer, "{name}");
        assert!(facts.problems.is_empty(), "{name}: {:?}", facts.problems);
        assert_eq!(
            facts.has_summary,
            number(footer, "summary_start") != 0,
            "{name}"
        );
        let chunk_starts: Vec<u64> = of_type(&listing, "ChunkIndex")
            .map(|r| number(r, "message_start_time"))
            .collect();
        let found: Vec<u64> = facts
            .chunks
            .iter()
            .map(|chunk| chunk.message_start_time)
            .collect();
        assert_eq!(found, chunk_starts, "{name}");
        let chunk_offsets: Vec<u64> = of_type(&listing, "ChunkIndex")
            .map(|r| number(r, "chunk_start_offset"))
            .collect();
        let found: Vec<u64> = facts.chunks.iter().map(|chunk| chunk.offset).collect();
        assert_eq!(found, chunk_offsets, "{name}");
        assert_eq!(
            facts.metadata_indexes,
            of_type(&listing, "MetadataIndex").count(),
            "{name}"
        );
        assert!(facts.session_metadata.is_empty(), "{name}");
    }
}
