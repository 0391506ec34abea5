//! ROS recordings through a topic map (issue 13): a simulated session rewritten as a ROS 2 or a
//! ROS 1 rig records it, by independent writers (Foxglove's `mcap-ros2-support` and
//! `mcap-ros1-support`, in tests/python/ros_rewrite.py), and converted with tests/data/rig.toml,
//! gives the tables the original JSON recording gives. Plus the map's errors before any work and
//! the decode failures counted as diagnostics.

mod common;

use arrow::array::{Array, Float64Array, RecordBatch};
use arrow::datatypes::DataType;
use common::{
    convert, diagnostic_counts, exit_code, python_with, read_json, read_table, run, stderr,
};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use tgm::model::{AudioFrame, EventKind};
use tgm::record::topic_map::TopicMap;
use tgm::record::Recording;

/// A triad session, simulated, and its rewrite for `ros` (`ros2` or `ros1`); `None` (after a
/// visible skip) without the Python writer.
fn simulated_and_rewritten(dir: &Path, ros: &str) -> Option<(PathBuf, PathBuf)> {
    let writer = if ros == "ros2" {
        "mcap_ros2"
    } else {
        "mcap_ros1"
    };
    if !python_with(&["mcap", writer]) {
        return None;
    }
    let simulated = dir.join("json");
    let output = run([
        "simulate".as_ref(),
        "--out".as_ref(),
        simulated.as_os_str(),
        "--groups".as_ref(),
        "3".as_ref(),
        "--minutes".as_ref(),
        "4".as_ref(),
        "--seed".as_ref(),
        "11".as_ref(),
    ]);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    let original = simulated.join("sim-s11-g3.mcap");
    let rewritten = dir.join(ros).join("sim-s11-g3.mcap");
    std::fs::create_dir_all(rewritten.parent().unwrap()).unwrap();
    let script = common::repo().join("tests/python/ros_rewrite.py");
    let rewrite = std::process::Command::new("python3")
        .arg(&script)
        .arg(ros)
        .arg(&original)
        .arg(&rewritten)
        .output()
        .expect("python3 runs");
    assert!(
        rewrite.status.success(),
        "{}",
        String::from_utf8_lossy(&rewrite.stderr)
    );
    Some((original, rewritten))
}

fn rig_map() -> PathBuf {
    common::repo().join("tests/data/rig.toml")
}

/// Floats agree to the precision of the ROS fields: `float32` RMS and normalised pitch carry
/// about 7 significant digits, and a feature is a mean or spread of such values.
fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-5 * a.abs().max(1.0)
}

fn assert_tables_match(table: &str, json: &RecordBatch, ros: &RecordBatch) {
    assert_eq!(json.schema(), ros.schema(), "{table}: the columns differ");
    assert_eq!(
        json.num_rows(),
        ros.num_rows(),
        "{table}: the row counts differ"
    );
    for (index, field) in json.schema().fields().iter().enumerate() {
        let (left, right) = (json.column(index), ros.column(index));
        let name = field.name();
        if field.data_type() == &DataType::Float64 {
            let left = left.as_any().downcast_ref::<Float64Array>().unwrap();
            let right = right.as_any().downcast_ref::<Float64Array>().unwrap();
            for row in 0..left.len() {
                match (left.is_null(row), right.is_null(row)) {
                    (true, true) => {}
                    (false, false) => assert!(
                        close(left.value(row), right.value(row)),
                        "{table}.{name} row {row}: {} from JSON, {} through the map",
                        left.value(row),
                        right.value(row)
                    ),
                    _ => panic!("{table}.{name} row {row}: null in one table only"),
                }
            }
        } else {
            assert_eq!(left.as_ref(), right.as_ref(), "{table}.{name} differs");
        }
    }
}

#[test]
fn a_ros2_rewrite_through_the_map_gives_the_json_recordings_tables() {
    same_tables_through_the_map("ros2");
}

#[test]
fn a_ros1_rewrite_through_the_map_gives_the_json_recordings_tables() {
    same_tables_through_the_map("ros1");
}

fn same_tables_through_the_map(flavour: &str) {
    let dir = tempfile::tempdir().unwrap();
    let Some((original, ros)) = simulated_and_rewritten(dir.path(), flavour) else {
        return;
    };
    let from_json = dir.path().join("from-json");
    let from_ros = dir.path().join("from-ros");
    let output = convert(&[&original], &from_json, &[]);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    let map = rig_map();
    let output = convert(&[&ros], &from_ros, &["--map", map.to_str().unwrap()]);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));

    for table in ["graphs", "nodes", "edges"] {
        let file = format!("{table}.parquet");
        let json = read_table(&from_json.join(&file));
        let ros = read_table(&from_ros.join(&file));
        assert!(json.num_rows() > 10, "{table}: the session has decisions");
        assert_tables_match(table, &json, &ros);
    }

    let manifest = read_json(&from_ros.join("manifest.json"));
    let text = std::fs::read_to_string(&map).unwrap();
    let recorded = &manifest["configuration"]["topic_map"];
    assert_eq!(recorded["text"], text.as_str());
    assert_eq!(
        recorded["blake3"],
        blake3::hash(text.as_bytes()).to_hex().as_str()
    );
    let plain = read_json(&from_json.join("manifest.json"));
    assert!(plain["configuration"].get("topic_map").is_none());
    assert_ne!(manifest["configuration_hash"], plain["configuration_hash"]);
    let entry = &manifest["inputs"][0];
    assert_eq!(
        entry["session_id"], "sim-s11-g3",
        "the session id is the file name"
    );
    assert_eq!(entry["diagnostics"], serde_json::json!([]), "{entry}");
}

#[test]
fn a_map_that_does_not_fit_the_recording_names_its_line_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    let Some((_, ros)) = simulated_and_rewritten(dir.path(), "ros2") else {
        return;
    };
    let text = std::fs::read_to_string(rig_map()).unwrap();
    let line_of = |needle: &str| 1 + text.lines().position(|l| l.contains(needle)).unwrap();
    let cases = [
        (
            text.replace("/rig/robot/gaze_target", "/rig/robot/gaze"),
            line_of("/rig/robot/gaze_target"),
            "topic \"/rig/robot/gaze\" matches no channel",
        ),
        (
            text.replace("field = \".rms\"", "field = \".energy\""),
            line_of("field = \".rms\""),
            "rig_msgs/VoiceFeatures has no field \"energy\" (it has rms, pitch)",
        ),
        (
            text.replace("field = \".pose\"", "field = \".header\""),
            line_of("field = \".pose\""),
            ".header is not a pose",
        ),
    ];
    for (number, (map_text, line, expected)) in cases.into_iter().enumerate() {
        let map = dir.path().join(format!("map{number}.toml"));
        std::fs::write(&map, map_text).unwrap();
        let out = dir.path().join(format!("out{number}"));
        for output in [
            convert(&[&ros], &out, &["--map", map.to_str().unwrap()]),
            run([
                "inspect".as_ref(),
                ros.as_os_str(),
                "--map".as_ref(),
                map.as_os_str(),
            ]),
        ] {
            let message = stderr(&output);
            assert_ne!(exit_code(&output), 0);
            assert!(
                message.contains(&format!("map{number}.toml line {line}: "))
                    && message.contains(expected),
                "{message}"
            );
        }
        assert!(!out.exists(), "nothing is written");
    }
}

/// A ROS 2 recording written here with the `mcap` crate: `std_msgs/Bool` speaking and a float32
/// feature message, one of which is cut short; `summary`: with the summary section (the map is
/// then checked against it), else without (the check reads the definitions in the chunks).
fn small_recording(path: &Path, summary: bool) {
    let file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut writer = mcap::WriteOptions::new()
        .emit_summary_records(summary)
        .emit_summary_offsets(summary)
        .create(file)
        .unwrap();
    let bool_schema = writer
        .add_schema("std_msgs/msg/Bool", "ros2msg", b"bool data\n")
        .unwrap();
    let voice_schema = writer
        .add_schema(
            "rig_msgs/msg/Voice",
            "ros2msg",
            b"float32 rms\nfloat32 pitch\n",
        )
        .unwrap();
    let mut channel = |topic: &str, schema: u16| {
        writer
            .add_channel(schema, topic, "cdr", &Default::default())
            .unwrap()
    };
    let a_speaking = channel("/v/a/speaking", bool_schema);
    let a_features = channel("/v/a/features", voice_schema);
    let b_features = channel("/v/b/features", voice_schema);
    let mut write = |channel_id: u16, time: u64, data: &[u8]| {
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: 0,
            log_time: time,
            publish_time: time,
        };
        writer.write_to_known_channel(&header, data).unwrap();
    };
    let little = |rms: f32, pitch: f32| {
        let mut bytes = vec![0, 1, 0, 0];
        bytes.extend(rms.to_le_bytes());
        bytes.extend(pitch.to_le_bytes());
        bytes
    };
    write(a_speaking, 1_000_000_000, &[0, 1, 0, 0, 1]);
    write(a_features, 1_000_000_000, &little(0.1, 0.4));
    write(b_features, 1_010_000_000, &little(0.01, 0.0));
    // Cut after the encapsulation header and two bytes of `rms`.
    write(a_features, 1_020_000_000, &[0, 1, 0, 0, 0xcd, 0xcc]);
    writer.finish().unwrap();
}

const SMALL_MAP: &str = r#"[session]
id = "small"
participants = ["ann", "bo"]
aliases = { a = "ann", b = "bo" }

[speaking]
topic = "/v/{participant}/speaking"
field = ".data"

[energy]
topic = "/v/{participant}/features"
field = ".rms"
unit = "linear_rms"

[pitch]
topic = "/v/{participant}/features"
field = ".pitch"
scale = 500.0
"#;

#[test]
fn a_payload_that_does_not_decode_is_a_counted_bad_payload_with_topic_and_time() {
    let dir = tempfile::tempdir().unwrap();
    let recording = dir.path().join("small.mcap");
    small_recording(&recording, true);
    let map = dir.path().join("small.toml");
    std::fs::write(&map, SMALL_MAP).unwrap();
    let output = run([
        "inspect".as_ref(),
        recording.as_os_str(),
        "--json".as_ref(),
        "--map".as_ref(),
        map.as_os_str(),
    ]);
    let report: serde_json::Value =
        serde_json::from_str(common::stdout(&output).trim()).expect("one JSON line");
    let counts = diagnostic_counts(&report);
    assert_eq!(counts.get("bad_payload"), Some(&1), "{report}");
    let bad = report["diagnostics"]
        .as_array()
        .unwrap()
        .iter()
        .find(|d| d["kind"] == "bad_payload")
        .unwrap();
    let first = &bad["first"];
    assert_eq!(first["topic"], "/v/a/features", "{bad}");
    assert_eq!(first["log_time"], 1_020_000_000u64, "{bad}");
    assert!(
        first["file"].as_str().unwrap().ends_with("small.mcap"),
        "{bad}"
    );
    assert_eq!(
        report["session"]["participants"],
        serde_json::json!(["ann", "bo"]),
        "{report}"
    );
}

#[test]
fn mapped_audio_is_converted_to_dbfs_and_hz_with_the_latest_speaking_decision() {
    let dir = tempfile::tempdir().unwrap();
    let recording = dir.path().join("small.mcap");
    small_recording(&recording, true);
    let map = Arc::new(TopicMap::parse("small.toml", SMALL_MAP).unwrap());
    map.check(&recording).unwrap();
    let mut opened = Recording::open_mapped(&recording, map).unwrap();
    let mut events = Vec::new();
    opened.replay(|event| events.push(event));
    let audio: Vec<(u64, AudioFrame)> = events
        .iter()
        .map(|event| match &event.kind {
            EventKind::Audio(frame) => (event.log_time, *frame),
            other => panic!("{other:?}"),
        })
        .collect();
    assert_eq!(audio.len(), 2, "{events:?}");
    // 20·log10(0.1) = −20 dBFS, 0.4 of 500 Hz = 200 Hz; 0.01 is −40 dBFS, pitch 0 unvoiced.
    let (time, ann) = audio[0];
    assert_eq!(
        (time, ann.participant, ann.speaking),
        (1_000_000_000, 0, true)
    );
    assert!((ann.energy + 20.0).abs() < 1e-5, "{ann:?}");
    assert!((ann.pitch.unwrap() - 200.0).abs() < 1e-4, "{ann:?}");
    let (time, bo) = audio[1];
    assert_eq!(
        (time, bo.participant, bo.speaking, bo.pitch),
        (1_010_000_000, 1, false, None)
    );
    assert!((bo.energy + 40.0).abs() < 1e-5, "{bo:?}");
}

#[test]
fn without_a_summary_the_map_is_checked_against_the_definitions_in_the_chunks() {
    let dir = tempfile::tempdir().unwrap();
    let recording = dir.path().join("small.mcap");
    small_recording(&recording, false);
    let map = TopicMap::parse("small.toml", SMALL_MAP).unwrap();
    map.check(&recording).unwrap();
    let wrong = SMALL_MAP.replace("field = \".pitch\"", "field = \".f0\"");
    let error = TopicMap::parse("small.toml", &wrong)
        .unwrap()
        .check(&recording)
        .unwrap_err()
        .to_string();
    assert!(
        error.starts_with("small.toml line 17: field .f0 on topic /v/a/features: rig_msgs/Voice has no field \"f0\""),
        "{error}"
    );
}
