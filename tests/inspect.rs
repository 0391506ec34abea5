//! `tgm inspect` driven as a binary: on simulated sessions (checked against Python's `mcap` reader,
//! an independent implementation), on the committed fixtures (each broken one must give the
//! diagnostic `fixtures/README.md` promises), and on files that cannot be opened.

mod common;

use common::{diagnostic_counts, fixture, python_with};
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn tgm(args: &[&str], files: &[&Path]) -> Output {
    let output = Command::new(env!("CARGO_BIN_EXE_tgm"))
        .args(args)
        .args(files)
        .output()
        .expect("tgm runs");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    output
}

/// The `--json` lines, each of which must name its format.
fn json_lines(output: &Output) -> Vec<Value> {
    let lines: Vec<Value> = String::from_utf8_lossy(&output.stdout)
        .lines()
        .map(|line| serde_json::from_str(line).expect("one JSON object per line"))
        .collect();
    for line in &lines {
        assert_eq!(line["format"], "tgm-inspect/1", "{line}");
    }
    lines
}

fn simulate(dir: &Path, groups: &str, seed: &str) -> PathBuf {
    let out = dir.to_str().expect("utf-8 path");
    let output = tgm(
        &[
            "simulate",
            "--out",
            out,
            "--groups",
            groups,
            "--minutes",
            "1",
            "--seed",
            seed,
        ],
        &[],
    );
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    dir.join(format!("sim-s{seed}-g{groups}.mcap"))
}

/// What Python's `mcap` reader sees in a recording, as JSON.
const PYTHON_DESCRIBE: &str = r#"
import json, sys
from mcap.reader import make_reader
with open(sys.argv[1], "rb") as f:
    reader = make_reader(f)
    channels, decisions, topics, actions = {}, {}, [], {}
    for schema, channel, message in reader.iter_messages(log_time_order=False):
        c = channels.setdefault(channel.topic, {"schema": schema.name, "messages": 0, "first": None, "last": None})
        c["messages"] += 1
        t = message.log_time
        c["first"] = t if c["first"] is None else min(c["first"], t)
        c["last"] = t if c["last"] is None else max(c["last"], t)
        payload = json.loads(message.data)
        if schema.name == "tgm.DecisionPoint":
            decisions[payload["reason"]] = decisions.get(payload["reason"], 0) + 1
        elif schema.name == "tgm.Topic":
            topics.append({"index": payload["index"], "question": payload["question"], "log_time": t})
        elif schema.name == "tgm.RobotAction":
            actions[payload["what"]] = actions.get(payload["what"], 0) + 1
    session = [m.metadata for m in reader.iter_metadata() if m.name == "tgm.session"]
    topics.sort(key=lambda topic: topic["log_time"])
    print(json.dumps({"channels": channels, "decisions": decisions, "topics": topics, "actions": actions, "session": session}))
"#;

/// What Python's `mcap` reader sees in a file; `None` (skipped) without it.
fn python_describe(path: &Path) -> Option<Value> {
    python_json(PYTHON_DESCRIBE, path)
}

/// The JSON that `script` prints for `path`, run with python3 and its `mcap` package.
fn python_json(script: &str, path: &Path) -> Option<Value> {
    if !python_with(&["mcap"]) {
        return None;
    }
    let output = Command::new("python3")
        .args(["-c", script])
        .arg(path)
        .output()
        .expect("python3 runs");
    assert!(
        output.status.success(),
        "python failed on {}: {}",
        path.display(),
        String::from_utf8_lossy(&output.stderr)
    );
    Some(serde_json::from_slice(&output.stdout).expect("python prints JSON"))
}

#[test]
fn a_simulated_group_of_four_is_described_as_an_independent_reader_sees_it() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = simulate(dir.path(), "4", "5");
    let output = tgm(&["inspect", "--json"], &[&path]);
    assert_eq!(output.status.code(), Some(0));
    let reports = json_lines(&output);
    assert_eq!(reports.len(), 1);
    let report = &reports[0];
    assert_eq!(report["tgm"], true);
    assert_eq!(report["outcome"], "clean");
    assert!(diagnostic_counts(report).is_empty(), "{report}");
    let Some(python) = python_describe(&path) else {
        return;
    };

    let session = &python["session"][0];
    assert_eq!(report["session"]["session_id"], session["session_id"]);
    let roster: Vec<&str> = session["participants"]
        .as_str()
        .expect("roster")
        .split(',')
        .collect();
    assert_eq!(report["session"]["participants"], serde_json::json!(roster));

    let channels = report["channels"].as_array().expect("channels");
    let python_channels = python["channels"].as_object().expect("channels");
    assert_eq!(channels.len(), python_channels.len());
    let mut total = 0;
    for channel in channels {
        let expected = &python_channels[channel["topic"].as_str().expect("topic")];
        assert_eq!(channel["schema"], expected["schema"]);
        assert_eq!(channel["messages"], expected["messages"]);
        assert_eq!(channel["used"], expected["messages"]);
        assert_eq!(channel["first_log_time"], expected["first"]);
        assert_eq!(channel["last_log_time"], expected["last"]);
        total += expected["messages"].as_u64().expect("count");
    }
    assert_eq!(report["messages_read"], total);
    assert_eq!(report["messages_used"], total);

    let reasons = python["decisions"].as_object().expect("decisions");
    let decisions: u64 = reasons.values().map(|n| n.as_u64().expect("count")).sum();
    assert_eq!(report["decision_points"], decisions);
    assert_eq!(&report["decision_reasons"], &python["decisions"]);
    assert_eq!(report["topics"], python["topics"]);
    for (kind, count) in report["robot_actions_by_kind"].as_object().expect("kinds") {
        assert_eq!(
            count,
            python["actions"].get(kind).unwrap_or(&serde_json::json!(0))
        );
    }
}

#[test]
fn text_output_names_the_session_its_channels_and_no_diagnostics() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = simulate(dir.path(), "3", "9");
    let output = tgm(&["inspect"], &[&path]);
    assert_eq!(output.status.code(), Some(0));
    let text = String::from_utf8_lossy(&output.stdout);
    assert!(text.contains("TGM session sim-s9-g3"), "{text}");
    assert!(text.contains("participants     3: p0, p1, p2"), "{text}");
    for schema in [
        "tgm.AudioFeatures",
        "tgm.HeadPoses",
        "tgm.RobotGaze",
        "tgm.DecisionPoint",
        "tgm.RobotAction",
        "tgm.Topic",
    ] {
        assert!(text.contains(schema), "{schema} missing from\n{text}");
    }
    assert!(text.contains("diagnostics      none"), "{text}");
}

#[test]
fn a_file_that_cannot_be_opened_fails_the_run_but_the_others_are_still_inspected() {
    let dir = tempfile::tempdir().expect("tempdir");
    let good = simulate(dir.path(), "2", "3");
    let missing = dir.path().join("missing.mcap");
    let output = tgm(&["inspect", "--json"], &[&missing, &good]);
    assert_eq!(output.status.code(), Some(1));
    let reports = json_lines(&output);
    assert_eq!(reports.len(), 2);
    assert!(reports[0]["error"]
        .as_str()
        .expect("error")
        .contains("missing.mcap"));
    assert_eq!(reports[1]["outcome"], "clean");
    assert_eq!(
        reports[1]["session"]["participants"],
        serde_json::json!(["p0", "p1"])
    );
}

#[test]
fn the_good_fixtures_are_clean() {
    for name in ["dyad.mcap", "triad.mcap", "group4.mcap"] {
        let output = tgm(&["inspect", "--json"], &[&fixture(name)]);
        let reports = json_lines(&output);
        assert_eq!(output.status.code(), Some(0), "{name}: {}", reports[0]);
        assert!(diagnostic_counts(&reports[0]).is_empty(), "{name}");
        assert!(
            reports[0]["decision_points"].as_u64().expect("count") > 0,
            "{name}"
        );
    }
}

/// Each broken fixture with the diagnostics (kind, count) it must give, as its maker
/// (`src/simulate/fixtures.rs`) and `fixtures/README.md` describe the damage. Every one exits 3.
const BROKEN: [(&str, &[(&str, u64)]); 12] = [
    // Cut in the middle of a zstd chunk: that chunk is lost, everything before is used.
    ("truncated", &[("truncated", 1)]),
    // One byte of the middle chunk's compressed data changed where zstd still decodes.
    ("bad_crc", &[("bad_chunk_crc", 1)]),
    ("no_session", &[("missing_session_metadata", 1)]),
    // One second (100 frames) of audio from p9.
    ("unknown_participant", &[("unknown_participant", 100)]),
    // Two `NaN` energies and one `1e999`.
    ("nan_energy", &[("non_finite_number", 3)]),
    // A gaze frame 150 ms early; an audio frame and a tracker frame written twice.
    (
        "non_monotonic",
        &[("duplicate_timestamp", 2), ("backwards_timestamp", 1)],
    ),
    // A foxglove.Log channel (notice) and a tgm.Unknown channel (suspicious).
    (
        "extra_topic",
        &[("unknown_schema", 1), ("suspicious_schema", 1)],
    ),
    // 64 zero bytes inside an uncompressed chunk: its CRC no longer matches.
    ("zeroed_uncompressed", &[("bad_chunk_crc", 1)]),
    // 64 zero bytes inside lz4 data: the chunk no longer decompresses.
    ("zeroed_lz4", &[("corrupt_record", 1)]),
    // One flipped bit inside zstd data: zstd itself rejects the chunk.
    ("bitflip_zstd", &[("corrupt_record", 1)]),
    // A chunk record length of about 2^63: reading resumes at the next indexed chunk.
    ("absurd_length", &[("corrupt_record", 1)]),
    // Cut exactly where a chunk begins: no data end, summary, footer or end magic.
    ("cut_at_record", &[("truncated", 1)]),
];

#[test]
fn every_broken_fixture_gives_its_diagnostic_and_exit_code_3() {
    let paths: Vec<PathBuf> = BROKEN
        .iter()
        .map(|(name, _)| fixture(&format!("broken/{name}.mcap")))
        .collect();
    let files: Vec<&Path> = paths.iter().map(PathBuf::as_path).collect();
    let output = tgm(&["inspect", "--json"], &files);
    assert_eq!(output.status.code(), Some(3));
    let reports = json_lines(&output);
    assert_eq!(reports.len(), BROKEN.len());
    for ((name, expected), report) in BROKEN.iter().zip(&reports) {
        let expected: BTreeMap<String, u64> = expected
            .iter()
            .map(|(kind, count)| (kind.to_string(), *count))
            .collect();
        assert_eq!(diagnostic_counts(report), expected, "{name}");
        assert_eq!(report["outcome"], "data_loss", "{name}");
        for diagnostic in report["diagnostics"].as_array().expect("diagnostics") {
            let first = &diagnostic["first"];
            assert!(
                first["file"]
                    .as_str()
                    .expect("file")
                    .ends_with(&format!("{name}.mcap")),
                "{name}"
            );
            let message_level = !matches!(
                diagnostic["kind"].as_str(),
                Some("missing_session_metadata" | "bad_roster" | "no_tgm_messages")
            );
            if message_level {
                assert!(first["log_time"].is_u64(), "{name}: {first}");
            }
        }
        // Each inspected alone gives the same exit code.
        let alone = tgm(&["inspect"], &[&fixture(&format!("broken/{name}.mcap"))]);
        assert_eq!(alone.status.code(), Some(3), "{name}");
    }
}

#[test]
fn damage_costs_only_the_damaged_part() {
    // The middle chunk of ~10 is lost or cut; the intact chunks before it still count.
    for name in [
        "bad_crc",
        "zeroed_uncompressed",
        "zeroed_lz4",
        "bitflip_zstd",
        "absurd_length",
    ] {
        let output = tgm(
            &["inspect", "--json"],
            &[&fixture(&format!("broken/{name}.mcap"))],
        );
        let report = &json_lines(&output)[0];
        let read = report["messages_read"].as_u64().expect("count");
        let used = report["messages_used"].as_u64().expect("count");
        assert_eq!(read, used, "{name}: every message read is good");
        // A 15-second dyad holds about 3600 messages; one chunk of ten is at most a few hundred.
        assert!((3000..3600).contains(&used), "{name}: {used} messages used");
        // Messages after the damaged chunk were read too: the last one is near the end.
        let duration = report["duration_s"].as_f64().expect("duration");
        assert!(duration > 14.0, "{name}: {duration} s");
    }
}

/// Python's streaming reader on a cut file: the messages it yields before the end of the file, and
/// the log time of the last one.
const PYTHON_READ_UNTIL_CUT: &str = r#"
import json, sys
from mcap.stream_reader import StreamReader
from mcap.records import Message
count, last = 0, None
try:
    with open(sys.argv[1], "rb") as f:
        for record in StreamReader(f, skip_magic=False).records:
            if isinstance(record, Message):
                count, last = count + 1, record.log_time
except Exception as error:
    print(type(error).__name__, file=sys.stderr)
print(json.dumps({"count": count, "last": last}))
"#;

#[test]
fn cut_files_keep_exactly_what_an_independent_reader_reads_before_the_cut() {
    for name in ["truncated", "cut_at_record"] {
        let path = fixture(&format!("broken/{name}.mcap"));
        let Some(python) = python_json(PYTHON_READ_UNTIL_CUT, &path) else {
            return;
        };
        let report = &json_lines(&tgm(&["inspect", "--json"], &[&path]))[0];
        assert_eq!(report["messages_read"], python["count"], "{name}");
        assert_eq!(report["messages_used"], python["count"], "{name}");
        let truncated = &report["diagnostics"][0];
        assert_eq!(truncated["kind"], "truncated", "{name}");
        assert_eq!(truncated["first"]["log_time"], python["last"], "{name}");
    }
}

#[test]
fn a_valid_mcap_file_with_nothing_of_the_contract_is_not_clean() {
    // A camera log: valid MCAP, but no tgm.session metadata and no channel of the contract, so
    // `convert` would leave it out. Inspect describes it, and must not call it clean.
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("camera.mcap");
    let file = std::fs::File::create(&path).expect("create");
    let mut writer = mcap::WriteOptions::new()
        .create(std::io::BufWriter::new(file))
        .expect("writer");
    writer
        .add_schema_with_id(1, "camera.Frame", "jsonschema", b"{}")
        .expect("schema");
    writer
        .add_channel_with_id(1, 1, "/camera", "json", &BTreeMap::new())
        .expect("channel");
    for index in 0..3u64 {
        let header = mcap::records::MessageHeader {
            channel_id: 1,
            sequence: index as u32,
            log_time: 1_000 + index,
            publish_time: 1_000 + index,
        };
        writer
            .write_to_known_channel(&header, b"{}")
            .expect("message");
    }
    writer.finish().expect("finish");
    drop(writer);

    let output = tgm(&["inspect", "--json"], &[&path]);
    let reports = json_lines(&output);
    assert_eq!(reports[0]["tgm"], false);
    assert_eq!(reports[0]["messages_read"], 3);
    let kinds = diagnostic_counts(&reports[0]);
    assert_eq!(kinds.get("missing_session_metadata"), Some(&1), "{kinds:?}");
    assert_eq!(kinds.get("no_tgm_messages"), Some(&1), "{kinds:?}");
    assert_eq!(reports[0]["outcome"], "data_loss");
    assert_eq!(output.status.code(), Some(3));
    let text = tgm(&["inspect"], &[&path]);
    assert!(String::from_utf8_lossy(&text.stdout).contains("not a TGM recording"));
    assert_eq!(text.status.code(), Some(3));
}
