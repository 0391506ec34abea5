//! `tgm overlay`: the rewritten recording read back by Python's `mcap` reader (another
//! implementation), its new topics' schemas and messages checked with a JSON Schema validator,
//! its original messages compared with the original file's, and its decisions with a dataset's.

mod common;

use common::{convert, exit_code, fixture, i32_column, python_with, read_table, run, stderr};
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::Path;

/// The new topics and their schemas (README: Overlay).
const NEW_TOPICS: [(&str, &str); 5] = [
    ("/tgm/frame", "tgm.overlay.Frame"),
    ("/tgm/turn", "tgm.overlay.Turn"),
    ("/tgm/speech_share", "tgm.overlay.SpeechShare"),
    ("/tgm/decision", "tgm.overlay.Decision"),
    ("/tgm/heads", "foxglove.SceneUpdate"),
];

/// What Python's `mcap` reader finds in `file`, or `None` (after a skip) without it.
fn read_with_python(file: &Path) -> Option<Value> {
    if !python_with(&["mcap"]) {
        return None;
    }
    let output = std::process::Command::new("python3")
        .arg(common::repo().join("tests/python/overlay_read.py"))
        .arg(file)
        .output()
        .expect("python3 runs");
    assert!(
        output.status.success(),
        "overlay_read.py: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    Some(serde_json::from_slice(&output.stdout).expect("JSON"))
}

fn overlay(args: &[&std::ffi::OsStr]) -> std::process::Output {
    let mut all: Vec<&std::ffi::OsStr> = vec!["overlay".as_ref()];
    all.extend(args);
    run(all)
}

#[test]
fn an_overlay_reads_back_with_the_original_messages_and_valid_new_topics() {
    let dir = tempfile::tempdir().unwrap();
    let recording = fixture("triad.mcap");
    let out = dir.path().join("overlays");
    let output = overlay(&[recording.as_os_str(), "--out".as_ref(), out.as_os_str()]);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    let written = out.join("triad.overlay.mcap");
    let Some(overlaid) = read_with_python(&written) else {
        return;
    };
    let original = read_with_python(&recording).unwrap();

    // Every original topic is there with the same messages, byte for byte.
    for (topic, before) in original["topics"].as_object().unwrap() {
        let after = &overlaid["topics"][topic];
        for field in [
            "schema",
            "schema_text",
            "message_encoding",
            "messages",
            "sha256",
        ] {
            assert_eq!(after[field], before[field], "{topic}: {field}");
        }
    }

    // Each new topic has its JSON Schema, a valid one, and every message validates.
    let mut validators = BTreeMap::new();
    for (topic, schema_name) in NEW_TOPICS {
        let channel = &overlaid["topics"][topic];
        assert_eq!(channel["schema"], schema_name, "{topic}");
        assert_eq!(channel["schema_encoding"], "jsonschema", "{topic}");
        assert_eq!(channel["message_encoding"], "json", "{topic}");
        let schema: Value = serde_json::from_str(channel["schema_text"].as_str().unwrap()).unwrap();
        jsonschema::draft202012::meta::validate(&schema)
            .unwrap_or_else(|error| panic!("{topic}: not a valid JSON Schema: {error}"));
        validators.insert(topic, jsonschema::draft202012::new(&schema).unwrap());
    }
    let messages = overlaid["tgm"].as_array().unwrap();
    for message in messages {
        let topic = message[0].as_str().unwrap();
        let errors: Vec<String> = validators[topic]
            .iter_errors(&message[2])
            .map(|error| error.to_string())
            .collect();
        assert!(errors.is_empty(), "{topic} at {}: {errors:?}", message[1]);
    }

    // The frames cover the session: from the first message's frame to the last one's, at
    // 100 ms, each frame once (a silent stretch is one message that counts its frames).
    let first = original["topics"]
        .as_object()
        .unwrap()
        .values()
        .map(|t| t["first_log_time"].as_u64().unwrap())
        .min()
        .unwrap();
    let last = original["topics"]
        .as_object()
        .unwrap()
        .values()
        .map(|t| t["last_log_time"].as_u64().unwrap())
        .max()
        .unwrap();
    let frames: Vec<&Value> = messages
        .iter()
        .filter(|m| m[0] == "/tgm/frame")
        .map(|m| &m[2])
        .collect();
    let mut next = 0;
    for frame in &frames {
        assert_eq!(
            frame["frame"].as_u64().unwrap(),
            next,
            "frames in order, none missing"
        );
        next += frame["repeat"].as_u64().unwrap();
    }
    // The last frame is still being filled when the recording ends: with logged decision
    // points it is never completed.
    assert_eq!(next, (last - first) / 100_000_000, "{first} {last}");

    // One decision, turn and speech-share message per decision of a dataset of this session,
    // with the dataset's labels (theta this session's own mean pitch in both).
    let dataset = dir.path().join("dataset");
    let output = convert(&[&recording], &dataset, &[]);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    let graphs = read_table(&dataset.join("graphs.parquet"));
    let expected: Vec<(i64, Option<i64>)> = i32_column(&graphs, "y_who")
        .into_iter()
        .zip(i32_column(&graphs, "y_what"))
        .map(|(who, what)| (i64::from(who.unwrap()), what.map(i64::from)))
        .collect();
    let decisions: Vec<(i64, Option<i64>)> = messages
        .iter()
        .filter(|m| m[0] == "/tgm/decision")
        .map(|m| {
            let labels = &m[2]["labels"];
            (labels["y_who"].as_i64().unwrap(), labels["y_what"].as_i64())
        })
        .collect();
    assert_eq!(decisions, expected);
    for topic in ["/tgm/turn", "/tgm/speech_share"] {
        let count = messages.iter().filter(|m| m[0] == topic).count();
        assert_eq!(count, expected.len(), "{topic}");
    }
}

#[test]
fn the_shipped_foxglove_layout_shows_only_topics_an_overlay_has() {
    let text = std::fs::read_to_string(common::repo().join("docs/foxglove-layout.json")).unwrap();
    let layout: Value = serde_json::from_str(&text).expect("the layout is JSON");
    let mut referenced = Vec::new();
    for (panel, config) in layout["configById"].as_object().unwrap() {
        let paths = config["paths"]
            .as_array()
            .into_iter()
            .flatten()
            .map(|path| path["value"].as_str().unwrap().to_string());
        let topics = config["topics"]
            .as_object()
            .into_iter()
            .flat_map(|topics| topics.keys().cloned());
        let raw = config["topicPath"].as_str().map(str::to_string);
        for path in paths.chain(topics).chain(raw) {
            referenced.push((panel.clone(), path));
        }
    }
    assert!(!referenced.is_empty());
    for (panel, path) in referenced {
        let topic = path.split('.').next().unwrap();
        assert!(
            NEW_TOPICS.iter().any(|(new, _)| *new == topic),
            "{panel}: {path} is not an overlay topic"
        );
    }
}

#[test]
fn a_recording_that_cannot_be_overlaid_is_reported_and_the_others_written() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("overlays");
    let good = fixture("dyad.mcap");
    let damaged = fixture("broken/bad_crc.mcap");
    let output = overlay(&[
        good.as_os_str(),
        damaged.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
    ]);
    assert_eq!(exit_code(&output), 3, "{}", stderr(&output));
    let log = stderr(&output);
    assert!(log.contains("bad_crc.mcap: not overlaid"), "{log}");
    assert!(log.contains("CRC"), "{log}");
    // The good one is written; the damaged one leaves nothing, not even a partial file.
    let mut names: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|entry| entry.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, ["dyad.overlay.mcap"]);

    // Twice the same: the same bytes; an existing overlay is replaced only with --force.
    let first = std::fs::read(out.join("dyad.overlay.mcap")).unwrap();
    let again = overlay(&[good.as_os_str(), "--out".as_ref(), out.as_os_str()]);
    assert_eq!(exit_code(&again), 1, "{}", stderr(&again));
    assert!(stderr(&again).contains("--force"), "{}", stderr(&again));
    let forced = overlay(&[
        good.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--force".as_ref(),
    ]);
    assert_eq!(exit_code(&forced), 0, "{}", stderr(&forced));
    assert_eq!(std::fs::read(out.join("dyad.overlay.mcap")).unwrap(), first);
}

/// Two recordings of one file name in one run: the second would replace the first's overlay,
/// even with `--force` (which replaces overlays of earlier runs), so it is not overlaid (exit 3)
/// and the first's overlay stays whole.
#[test]
fn two_recordings_of_one_name_do_not_overwrite_each_others_overlay() {
    let dir = tempfile::tempdir().unwrap();
    for (folder, fixture_name) in [("a", "dyad.mcap"), ("b", "triad.mcap")] {
        std::fs::create_dir(dir.path().join(folder)).unwrap();
        std::fs::copy(
            fixture(fixture_name),
            dir.path().join(folder).join("s.mcap"),
        )
        .unwrap();
    }
    let out = dir.path().join("overlays");
    let (a, b) = (dir.path().join("a/s.mcap"), dir.path().join("b/s.mcap"));
    let alone = dir.path().join("alone");
    let output = overlay(&[a.as_os_str(), "--out".as_ref(), alone.as_os_str()]);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    let output = overlay(&[
        a.as_os_str(),
        b.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--force".as_ref(),
    ]);
    assert_eq!(exit_code(&output), 3, "{}", stderr(&output));
    assert!(
        stderr(&output).contains("which this run wrote for"),
        "{}",
        stderr(&output)
    );
    assert_eq!(
        std::fs::read(out.join("s.overlay.mcap")).unwrap(),
        std::fs::read(alone.join("s.overlay.mcap")).unwrap()
    );
}

/// A recording that already has the topics an overlay writes (an overlay itself) is not
/// overlaid: its copies would be merged with tgm's new messages into one channel each.
#[test]
fn an_overlay_is_not_overlaid_again() {
    let dir = tempfile::tempdir().unwrap();
    let (first, second) = (dir.path().join("first"), dir.path().join("second"));
    let dyad = fixture("dyad.mcap");
    let output = overlay(&[dyad.as_os_str(), "--out".as_ref(), first.as_os_str()]);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    let again = first.join("dyad.overlay.mcap");
    let output = overlay(&[again.as_os_str(), "--out".as_ref(), second.as_os_str()]);
    assert_eq!(exit_code(&output), 1, "{}", stderr(&output));
    assert!(
        stderr(&output).contains("already has the topic /tgm/"),
        "{}",
        stderr(&output)
    );
    assert_eq!(std::fs::read_dir(&second).unwrap().count(), 0);
}
