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
use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use tgm::model::{AudioFrame, EventKind};
use tgm::record::topic_map::TopicMap;
use tgm::record::Recording;

/// A triad session, simulated, and its rewrite for `ros` (`ros2` or `ros1`); `None` (after a
/// visible skip) without the Python writer.
fn simulated_and_rewritten(dir: &Path, ros: &str) -> Option<(PathBuf, PathBuf)> {
    let writer = match ros {
        "ros1" => "mcap_ros1",
        "rig-json" => "mcap",
        _ => "mcap_ros2",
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
    let dir = tempfile::tempdir().unwrap();
    same_tables_through_the_map(dir.path(), "ros2", &rig_map());
}

#[test]
fn a_ros1_rewrite_through_the_map_gives_the_json_recordings_tables() {
    let dir = tempfile::tempdir().unwrap();
    same_tables_through_the_map(dir.path(), "ros1", &rig_map());
}

/// Heads given as a position and yaw, pitch and roll in degrees (worked out from the quaternions
/// by the writer, in Python): the map turns them back into the quaternions the JSON original
/// has, so the tables agree.
#[test]
fn head_angles_in_degrees_through_the_map_give_the_json_recordings_tables() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(rig_map()).unwrap();
    let pose = "topic = \"/rig/heads/{participant}/pose\"\nfield = \".pose\"";
    assert!(text.contains(pose));
    let angles = "topic = \"/rig/heads/{participant}/angles\"\nposition = \".position\"\n\
                  angles = { yaw = \".yaw\", pitch = \".pitch\", roll = \".roll\", \
                  unit = \"degrees\", order = \"zyx\" }";
    let map = dir.path().join("angles.toml");
    std::fs::write(&map, text.replace(pose, angles)).unwrap();
    same_tables_through_the_map(dir.path(), "angles", &map);
}

/// A lab that logs its own JSON, under its own schema names and JSON Schemas: the same map as
/// the ROS 2 rig's (the fields are named alike) gives the tables of the contract's recording.
#[test]
fn a_rigs_own_json_through_the_map_gives_the_json_recordings_tables() {
    let dir = tempfile::tempdir().unwrap();
    same_tables_through_the_map(dir.path(), "rig-json", &rig_map());
}

/// Decisions from a behaviour tree's log (nav2_msgs/BehaviorTreeLog: each tick's status changes
/// in `event_log`), read element by element through `[:]` with two conditions, by the example
/// map examples/maps/behavior-tree.toml as it is: the JSON original's tables, and the ticks
/// with no decision in them are not used.
#[test]
fn decisions_from_a_behaviour_tree_log_give_the_json_recordings_tables() {
    let dir = tempfile::tempdir().unwrap();
    let map = common::repo().join("examples/maps/behavior-tree.toml");
    same_tables_through_the_map(dir.path(), "bt", &map);
    let ros = dir.path().join("bt/sim-s11-g3.mcap");
    if !ros.exists() {
        return;
    }
    let output = run([
        "inspect".as_ref(),
        ros.as_os_str(),
        "--json".as_ref(),
        "--map".as_ref(),
        map.as_os_str(),
    ]);
    let report: serde_json::Value =
        serde_json::from_str(common::stdout(&output).trim()).expect("one JSON line");
    let log = (report["channels"].as_array().unwrap().iter())
        .find(|channel| channel["topic"] == "/behavior_tree_log")
        .unwrap();
    let plain = dir.path().join("from-json/graphs.parquet");
    let decisions = read_table(&plain).num_rows() as u64;
    assert_eq!(log["used"].as_u64(), Some(decisions), "{log}");
    assert!(log["messages"].as_u64().unwrap() > decisions, "{log}");
}

/// The built-in ROS4HRI map, with the rig's own events (decisions, actions and topics have no
/// ROS4HRI standard) appended from tests/data/rig.toml, as a user extends the preset.
#[test]
fn a_ros4hri_rewrite_through_the_built_in_map_gives_the_json_recordings_tables() {
    let dir = tempfile::tempdir().unwrap();
    let preset = std::fs::read_to_string(common::repo().join("maps/ros4hri.toml")).unwrap();
    let rig = std::fs::read_to_string(rig_map()).unwrap();
    let events = &rig[rig.find("[decision_point]").unwrap()..];
    let map = dir.path().join("ros4hri-rig.toml");
    std::fs::write(&map, format!("{preset}\n{events}")).unwrap();
    same_tables_through_the_map(dir.path(), "ros4hri", &map);
}

#[test]
fn the_ros4hri_map_is_built_in_and_its_roster_is_the_linked_persons() {
    let dir = tempfile::tempdir().unwrap();
    let Some((_, ros)) = simulated_and_rewritten(dir.path(), "ros4hri") else {
        return;
    };
    let output = run([
        "inspect".as_ref(),
        ros.as_os_str(),
        "--json".as_ref(),
        "--map".as_ref(),
        "ros4hri".as_ref(),
    ]);
    let report: serde_json::Value =
        serde_json::from_str(common::stdout(&output).trim()).expect("one JSON line");
    // The persons p0..p2 of /humans/persons/*/voice_id, not the voices v0..v2 or faces f0..f2.
    assert_eq!(
        report["session"]["participants"],
        serde_json::json!(["p0", "p1", "p2"]),
        "{report}"
    );
    // Only the robot's events are left unmapped (a notice): every voice, face and gaze message
    // resolved to a person.
    let counts = diagnostic_counts(&report);
    assert_eq!(
        counts.keys().collect::<Vec<_>>(),
        ["unknown_schema"],
        "{report}"
    );
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    let channels = report["channels"].as_array().unwrap();
    let mut mapped_messages = 0;
    for channel in channels {
        let topic = channel["topic"].as_str().unwrap();
        if topic != "/rig/robot/events" {
            assert_eq!(channel["used"], channel["messages"], "{channel}");
            mapped_messages += channel["messages"].as_u64().unwrap();
        }
    }
    // The top figure counts messages, not the events they made: a speaking flag makes none of
    // its own, a tf message moving three faces makes three.
    assert_eq!(report["messages_used"], mapped_messages, "{report}");

    // The preset has no decisions (ROS4HRI has no standard for them): inspect says so, the
    // robot's events are named as the topic no rule reads, and a conversion through the preset
    // alone, which finds no decision point, says why its dataset is empty.
    let said = stderr(&output);
    assert!(
        said.contains("the built-in map ros4hri has no [decision_point] table"),
        "{said}"
    );
    let events = diagnostic_detail(&report, "unknown_schema");
    assert!(
        events.contains("no rule of the built-in map ros4hri names its topic"),
        "{events}"
    );
    let unmapped = convert(&[&ros], &dir.path().join("unmapped"), &[]);
    assert_eq!(exit_code(&unmapped), 1);
    assert!(
        stderr(&unmapped).contains("the built-in map ros4hri reads: try --map ros4hri"),
        "{}",
        stderr(&unmapped)
    );
    let out = dir.path().join("preset-alone");
    let output = convert(&[&ros], &out, &["--map", "ros4hri"]);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    let manifest = read_json(&out.join("manifest.json"));
    let graphs = (manifest["outputs"].as_array().unwrap().iter())
        .find(|output| output["file"] == "graphs.parquet")
        .unwrap();
    assert_eq!(graphs["rows"], 0, "{manifest}");
    assert!(
        stderr(&output).contains(
            "no session has a decision point, so the dataset has no graphs: the built-in map \
             ros4hri has no [decision_point] table"
        ),
        "{}",
        stderr(&output)
    );
}

/// The first detail of a diagnostic kind in an inspect report.
fn diagnostic_detail(report: &serde_json::Value, kind: &str) -> String {
    (report["diagnostics"].as_array().unwrap().iter())
        .find(|summary| summary["kind"] == kind)
        .map(|summary| summary["first"]["detail"].as_str().unwrap().to_string())
        .unwrap_or_default()
}

/// The preset on another rig's recording: the error names the preset's first topic the
/// recording lacks, at its line, not the roster the preset then cannot find.
#[test]
fn the_ros4hri_map_on_another_rig_names_the_topic_it_lacks() {
    let dir = tempfile::tempdir().unwrap();
    let Some((_, ros)) = simulated_and_rewritten(dir.path(), "ros2") else {
        return;
    };
    let preset = std::fs::read_to_string(common::repo().join("maps/ros4hri.toml")).unwrap();
    let speaking = "topic = \"/humans/voices/{participant}/is_speaking\"";
    let line = preset
        .lines()
        .position(|l| l.starts_with(speaking))
        .unwrap()
        + 1;
    for command in ["inspect", "convert"] {
        let out = dir.path().join(format!("{command}-out"));
        let mut arguments: Vec<&OsStr> = vec![OsStr::new(command), ros.as_os_str()];
        if command == "convert" {
            arguments.extend([OsStr::new("--out"), out.as_os_str()]);
        }
        arguments.extend([OsStr::new("--map"), OsStr::new("ros4hri")]);
        let output = run(arguments);
        assert_eq!(exit_code(&output), 1, "{}", stderr(&output));
        let expected = format!(
            "the built-in map ros4hri line {line}: [speaking] topic \
             \"/humans/voices/{{participant}}/is_speaking\" matches no channel of the recording"
        );
        assert!(stderr(&output).contains(&expected), "{}", stderr(&output));
        assert!(!out.exists(), "{command} wrote nothing");
    }
}

fn same_tables_through_the_map(dir: &Path, flavour: &str, map: &Path) {
    let Some((original, ros)) = simulated_and_rewritten(dir, flavour) else {
        return;
    };
    let from_json = dir.join("from-json");
    let from_ros = dir.join("from-ros");
    let output = convert(&[&original], &from_json, &[]);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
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
    let text = std::fs::read_to_string(map).unwrap();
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
        // A `when` on a string field with a number could never hold.
        (
            text.replace("equals = \"decision\"", "equals = 5"),
            line_of("equals = \"decision\""),
            "field .kind on topic /rig/robot/events: .kind is not a number",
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

/// `optional = true`: a recording without the table's topic converts without that signal, with
/// a notice naming the map's line; a field the schema lacks on a topic that is there is still
/// an error.
#[test]
fn an_optional_table_whose_topic_is_absent_is_left_out_with_a_notice() {
    let dir = tempfile::tempdir().unwrap();
    let Some((original, ros)) = simulated_and_rewritten(dir.path(), "ros2") else {
        return;
    };
    let text = std::fs::read_to_string(rig_map()).unwrap();
    let gaze = "topic = \"/rig/robot/gaze_target\"";
    let line = 1 + text.lines().position(|l| l == gaze).unwrap();
    let absent = text.replace(gaze, "topic = \"/rig/robot/gaze\"\noptional = true");
    let map = dir.path().join("optional.toml");
    std::fs::write(&map, &absent).unwrap();
    let out = dir.path().join("out");
    let output = convert(&[&ros], &out, &["--map", map.to_str().unwrap()]);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    let message = stderr(&output);
    assert!(
        message.contains(&format!(
            "optional.toml line {line}: [robot_gaze] topic \"/rig/robot/gaze\" is not in"
        )) && message.contains("optional"),
        "{message}"
    );
    // Without the robot's gaze no node is gazed at a decision, where in the JSON original the
    // robot looks at someone at most decisions.
    let plain = dir.path().join("plain");
    assert_eq!(exit_code(&convert(&[&original], &plain, &[])), 0);
    let gazed = |dataset: &Path| {
        let nodes = read_table(&dataset.join("nodes.parquet"));
        let column = nodes.column_by_name("gazed_now").unwrap();
        let values = column.as_any().downcast_ref::<Float64Array>().unwrap();
        values
            .iter()
            .flatten()
            .filter(|&value| value == 1.0)
            .count()
    };
    assert_eq!(gazed(&out), 0);
    assert!(gazed(&plain) > 0);

    let wrong_field = absent.replace(
        "[speaking]\ntopic = \"/rig/voice/{participant}/is_speaking\"\nfield = \".data\"",
        "[speaking]\ntopic = \"/rig/voice/{participant}/is_speaking\"\nfield = \".value\"\n\
         optional = true",
    );
    std::fs::write(&map, &wrong_field).unwrap();
    let output = convert(
        &[&ros],
        &dir.path().join("out2"),
        &["--map", map.to_str().unwrap()],
    );
    assert_eq!(exit_code(&output), 1, "{}", stderr(&output));
    assert!(
        stderr(&output).contains("has no field \"value\""),
        "{}",
        stderr(&output)
    );
}

/// A ROS 2 recording written here with the `mcap` crate: `std_msgs/Bool` speaking and a float32
/// feature message, one of which is cut short; `summary`: with the summary section (the map is
/// then checked against it), else without (the check reads the definitions in the chunks).
fn small_recording(path: &Path, summary: bool) {
    small_recording_with_session(path, summary, None);
}

/// [`small_recording`], with a `tgm.session` record of these (key, value) pairs.
fn small_recording_with_session(path: &Path, summary: bool, session: Option<&[(&str, &str)]>) {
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
    if let Some(entries) = session {
        let metadata = mcap::records::Metadata {
            name: "tgm.session".into(),
            metadata: entries
                .iter()
                .map(|(key, value)| (key.to_string(), value.to_string()))
                .collect(),
        };
        writer.write_metadata(&metadata).unwrap();
    }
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

/// Two rig ids of one signal that the aliases make one person would mix two streams into one:
/// refused before any work, naming the map's line, whether two aliases name one person or an
/// alias goes from a roster id to another. (Two ids of one person for two signals, a microphone's
/// and a camera's, are fine.)
#[test]
fn two_rig_ids_for_one_person_are_refused_naming_the_line() {
    let dir = tempfile::tempdir().unwrap();
    let recording = dir.path().join("small.mcap");
    small_recording(&recording, true);
    let cases = [
        (
            SMALL_MAP.replace("b = \"bo\"", "b = \"ann\""),
            "line 11: [energy] topics /v/a/features and /v/b/features capture \"a\" and \"b\", \
             which [session.aliases] makes one person, \"ann\"",
        ),
        (
            SMALL_MAP
                .replace("[\"ann\", \"bo\"]", "[\"a\", \"b\"]")
                .replace("{ a = \"ann\", b = \"bo\" }", "{ a = \"b\" }"),
            "line 11: [energy] topics /v/a/features and /v/b/features capture \"a\" and \"b\", \
             which [session.aliases] makes one person, \"b\"",
        ),
    ];
    for (text, expected) in cases {
        let map = dir.path().join("small.toml");
        std::fs::write(&map, text).unwrap();
        let output = run([
            "inspect".as_ref(),
            recording.as_os_str(),
            "--map".as_ref(),
            map.as_os_str(),
        ]);
        assert_eq!(exit_code(&output), 1);
        assert!(stderr(&output).contains(expected), "{}", stderr(&output));
    }
}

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

/// `tgm inspect` without a map on a ROS rewrite: exit 1, with what a map would find; then
/// `--suggest-map`'s draft, checked table by table against the topics tests/python/ros_rewrite.py
/// writes, and completed with what no name could tell (the pitch scale, the robot's events),
/// converts to the JSON recording's tables with the roster captured from the topics.
fn the_draft_map(flavour: &str, encodings: &str) {
    let dir = tempfile::tempdir().unwrap();
    let Some((original, ros)) = simulated_and_rewritten(dir.path(), flavour) else {
        return;
    };
    let plain = run(["inspect".as_ref(), ros.as_os_str()]);
    assert_eq!(exit_code(&plain), 1, "{}", stderr(&plain));
    let message = stderr(&plain);
    assert!(!message.contains("built-in map"), "{message}");
    for expected in [
        format!("a recording in {encodings} without the contract's schemas"),
        "--suggest-map > rig.toml".to_string(),
        "candidates for speaking, energy, pitch, head_pose, robot_gaze; none for decision_point, \
         robot_action, topic_start"
            .to_string(),
    ] {
        assert!(message.contains(&expected), "{expected:?} in {message}");
    }
    // Converted without a map, the session is skipped with the same advice.
    let unmapped = convert(&[&ros], &dir.path().join("unmapped"), &[]);
    assert_eq!(exit_code(&unmapped), 1, "{}", stderr(&unmapped));
    let said = stderr(&unmapped);
    assert!(
        said.contains(&format!(
            "it is a recording in {encodings} without the contract's schemas: convert it through \
             a topic map (--map)"
        )) && !said.contains("built-in map"),
        "{said}"
    );
    let text = common::stdout(&plain);
    assert!(
        text.contains("/rig/voice/p1/features")
            && text.contains("head_pose      /rig/heads/{participant}/pose .pose"),
        "{text}"
    );

    let json = run(["inspect".as_ref(), ros.as_os_str(), "--json".as_ref()]);
    assert_eq!(exit_code(&json), 1);
    let report: serde_json::Value = serde_json::from_str(common::stdout(&json).trim()).unwrap();
    let advice = &report["map_advice"];
    assert_eq!(
        advice["encodings"],
        serde_json::json!([encodings]),
        "{advice}"
    );
    let found: Vec<&str> = advice["found"]
        .as_array()
        .unwrap()
        .iter()
        .map(|found| found["signal"].as_str().unwrap())
        .collect();
    assert_eq!(
        found,
        ["speaking", "energy", "pitch", "head_pose", "robot_gaze"]
    );
    assert_eq!(
        advice["missing"],
        serde_json::json!(["decision_point", "robot_action", "topic_start"])
    );

    let suggested = run([
        "inspect".as_ref(),
        ros.as_os_str(),
        "--suggest-map".as_ref(),
    ]);
    assert_eq!(exit_code(&suggested), 0, "{}", stderr(&suggested));
    let draft = common::stdout(&suggested);
    assert!(
        draft.contains("# participants = [\"p0\", \"p1\", \"p2\"]"),
        "{draft}"
    );
    assert!(!draft.contains("built-in map"), "{draft}");
    let table: toml::Table = toml::from_str(&draft).expect("the draft is TOML");
    let get = |signal: &str, key: &str| {
        table[signal][key]
            .as_str()
            .unwrap_or_else(|| panic!("{signal}.{key}"))
            .to_string()
    };
    let expected = [
        ("speaking", "topic", "/rig/voice/{participant}/is_speaking"),
        ("speaking", "field", ".data"),
        ("energy", "topic", "/rig/voice/{participant}/features"),
        ("energy", "field", ".rms"),
        ("energy", "unit", "linear_rms"),
        ("pitch", "topic", "/rig/voice/{participant}/features"),
        ("pitch", "field", ".pitch"),
        ("head_pose", "topic", "/rig/heads/{participant}/pose"),
        ("head_pose", "field", ".pose"),
        ("head_pose", "time", ".header.stamp"),
        ("robot_gaze", "topic", "/rig/robot/gaze_target"),
        ("robot_gaze", "field", ".data"),
    ];
    for (signal, key, value) in expected {
        assert_eq!(get(signal, key), value, "{signal}.{key} in\n{draft}");
    }
    for missing in ["decision_point", "robot_action", "topic_start"] {
        assert!(!table.contains_key(missing), "{missing}");
        assert!(draft.contains(&format!("# [{missing}]   no candidate found")));
    }
    let session = table["session"].as_table().unwrap();
    assert!(session.is_empty(), "the roster is left to each recording");

    let rig = std::fs::read_to_string(rig_map()).unwrap();
    let events = &rig[rig.find("[decision_point]").unwrap()..];
    let completed = format!(
        "{}\n{events}",
        draft.replace("scale = 1.0", "scale = 500.0")
    );
    let map = dir.path().join("completed.toml");
    std::fs::write(&map, completed).unwrap();
    let from_json = dir.path().join("from-json");
    let from_draft = dir.path().join("from-draft");
    let output = convert(&[&original], &from_json, &[]);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    let output = convert(&[&ros], &from_draft, &["--map", map.to_str().unwrap()]);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    for table in ["graphs", "nodes", "edges"] {
        let file = format!("{table}.parquet");
        let json = read_table(&from_json.join(&file));
        let ros = read_table(&from_draft.join(&file));
        assert_tables_match(table, &json, &ros);
    }
}

#[test]
fn a_ros2_recording_without_a_map_gets_advice_and_a_draft_map_that_converts() {
    the_draft_map("ros2", "ros2msg/cdr");
}

#[test]
fn a_ros1_recording_without_a_map_gets_advice_and_a_draft_map_that_converts() {
    the_draft_map("ros1", "ros1msg/ros1");
}

/// A ROS4HRI rig's draft: the person ↔ voice and face links as `[[links]]`, and the heads as
/// the `face_<id>` frames of /tf, placed in the root of their tree (base_link, through the
/// camera /tf_static places), from the tf messages; completed with the rig's events and the
/// pitch scale, it gives the JSON original's tables.
#[test]
fn a_ros4hri_draft_has_the_links_and_the_heads_tf_frames() {
    let dir = tempfile::tempdir().unwrap();
    let Some((original, ros)) = simulated_and_rewritten(dir.path(), "ros4hri") else {
        return;
    };
    let suggested = run([
        "inspect".as_ref(),
        ros.as_os_str(),
        "--suggest-map".as_ref(),
    ]);
    assert_eq!(exit_code(&suggested), 0, "{}", stderr(&suggested));
    let draft = common::stdout(&suggested);
    let table: toml::Table = toml::from_str(&draft).expect("the draft is TOML");
    let links: Vec<(&str, &str)> = table["links"]
        .as_array()
        .unwrap()
        .iter()
        .map(|link| {
            (
                link["topic"].as_str().unwrap(),
                link["field"].as_str().unwrap(),
            )
        })
        .collect();
    assert_eq!(
        links,
        [
            ("/humans/persons/{participant}/face_id", ".data"),
            ("/humans/persons/{participant}/voice_id", ".data")
        ],
        "{draft}"
    );
    let head = table["head_pose"].as_table().unwrap();
    let expected = [
        ("topic", "/tf"),
        ("static_topic", "/tf_static"),
        ("frame", "face_{participant}"),
        ("relative_to", "base_link"),
        ("time", ".header.stamp"),
    ];
    for (key, value) in expected {
        assert_eq!(
            head[key].as_str(),
            Some(value),
            "head_pose.{key} in\n{draft}"
        );
    }
    let gaze = table["robot_gaze"].as_table().unwrap();
    assert_eq!(gaze["field"].as_str(), Some(".receiver"), "{draft}");
    assert_eq!(gaze["when"]["field"].as_str(), Some(".sender"), "{draft}");
    assert_eq!(gaze["when"]["equals"].as_str(), Some(""), "{draft}");
    // The persons, not the voices (v0..) or faces (f0..).
    assert!(
        draft.contains("# participants = [\"p0\", \"p1\", \"p2\"]"),
        "{draft}"
    );
    // The voices' topics are the preset's: the draft says so, and takes the preset's pitch
    // scale, which no field name tells (ros_rewrite.py divides pitch by 500 Hz, as ROS4HRI does).
    assert!(
        draft.contains("the ones tgm's built-in map `ros4hri` reads")
            && draft.contains("`--map ros4hri` converts them"),
        "{draft}"
    );
    assert_eq!(table["pitch"]["scale"].as_float(), Some(500.0), "{draft}");
    let plain = run(["inspect".as_ref(), ros.as_os_str()]);
    assert_eq!(exit_code(&plain), 1);
    assert!(
        stderr(&plain).contains("the built-in map ros4hri reads: try --map ros4hri"),
        "{}",
        stderr(&plain)
    );

    // Completed with the rig's events alone, the draft converts to the JSON original's tables.
    let rig = std::fs::read_to_string(rig_map()).unwrap();
    let events = &rig[rig.find("[decision_point]").unwrap()..];
    let completed = format!("{draft}\n{events}");
    let map = dir.path().join("completed.toml");
    std::fs::write(&map, completed).unwrap();
    let from_json = dir.path().join("from-json");
    let from_draft = dir.path().join("from-draft");
    assert_eq!(exit_code(&convert(&[&original], &from_json, &[])), 0);
    let output = convert(&[&ros], &from_draft, &["--map", map.to_str().unwrap()]);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    for table in ["graphs", "nodes", "edges"] {
        let file = format!("{table}.parquet");
        let json = read_table(&from_json.join(&file));
        let ros = read_table(&from_draft.join(&file));
        assert_tables_match(table, &json, &ros);
    }
}

#[test]
fn suggest_map_refuses_a_recording_of_the_contract() {
    let dir = tempfile::tempdir().unwrap();
    let output = run([
        "simulate".as_ref(),
        "--out".as_ref(),
        dir.path().as_os_str(),
        "--groups".as_ref(),
        "2".as_ref(),
        "--minutes".as_ref(),
        "1".as_ref(),
    ]);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    let file = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|entry| entry.unwrap().path())
        .find(|path| path.extension().is_some_and(|ext| ext == "mcap"))
        .unwrap();
    let output = run([
        "inspect".as_ref(),
        file.as_os_str(),
        "--suggest-map".as_ref(),
    ]);
    assert_eq!(exit_code(&output), 1);
    assert!(
        stderr(&output).contains("no channel is in an encoding a topic map reads"),
        "{}",
        stderr(&output)
    );
    // Its own schemas need no map: inspect describes it and exits 0 as before.
    let output = run(["inspect".as_ref(), file.as_os_str()]);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
}

/// SMALL_MAP without its `[session]` table (and so without the aliases: the ids are the
/// topics' own).
fn small_map_without_session() -> String {
    let rest = SMALL_MAP.find("[speaking]").unwrap();
    SMALL_MAP[rest..].to_string()
}

fn inspected_session(recording: &Path, map_text: &str) -> (i32, serde_json::Value, String) {
    let map = recording.with_extension("toml");
    std::fs::write(&map, map_text).unwrap();
    let output = run([
        "inspect".as_ref(),
        recording.as_os_str(),
        "--json".as_ref(),
        "--map".as_ref(),
        map.as_os_str(),
    ]);
    let report = serde_json::from_str(common::stdout(&output).trim()).unwrap_or_default();
    (exit_code(&output), report, stderr(&output))
}

#[test]
fn what_the_map_leaves_out_comes_from_the_files_session_record() {
    let dir = tempfile::tempdir().unwrap();
    let recording = dir.path().join("small.mcap");
    // Seat order b before a: the record's, not the sorted ids.
    let entries = [
        ("session_id", "lab-7"),
        ("participants", "b,a"),
        ("task", "brainstorming"),
    ];
    small_recording_with_session(&recording, true, Some(&entries));
    let (_, report, message) = inspected_session(&recording, &small_map_without_session());
    let session = &report["session"];
    assert_eq!(
        session,
        &serde_json::json!({"session_id": "lab-7", "participants": ["b", "a"],
            "task": "brainstorming", "site": null}),
        "{message}"
    );
    // The map's own facts win; the record fills in the rest.
    let with_id = format!(
        "[session]\nid = \"from-map\"\n{}",
        small_map_without_session()
    );
    let (_, report, _) = inspected_session(&recording, &with_id);
    assert_eq!(report["session"]["session_id"], "from-map");
    assert_eq!(
        report["session"]["participants"],
        serde_json::json!(["b", "a"])
    );
    assert_eq!(report["session"]["task"], "brainstorming");
}

#[test]
fn without_a_roster_anywhere_the_ids_the_topics_capture_are_the_roster() {
    let dir = tempfile::tempdir().unwrap();
    let recording = dir.path().join("small.mcap");
    small_recording(&recording, true);
    let (_, report, message) = inspected_session(&recording, &small_map_without_session());
    // The channels are /v/a/speaking, /v/a/features, /v/b/features: ids a and b, sorted; the
    // id is the file name.
    assert_eq!(
        report["session"],
        serde_json::json!({"session_id": "small", "participants": ["a", "b"],
            "task": null, "site": null}),
        "{message}"
    );
    let counts = diagnostic_counts(&report);
    assert_eq!(counts.get("bad_payload"), Some(&1), "{report}");

    // A roster only a message field could give is known too late: an error before any work.
    let by_field =
        "[energy]\ntopic = \"/v/a/features\"\nparticipant = \".who\"\nfield = \".rms\"\n";
    let (code, _, message) = inspected_session(&recording, by_field);
    assert_eq!(code, 1);
    assert!(
        message.contains("small.toml [session]: no participants") && message.contains("small.mcap"),
        "{message}"
    );
}

/// Converted without a map, a rig's recording is skipped with the map advice; a recording of
/// the contract that lacks only its session record is not sent to a map, whatever else it has.
#[test]
fn only_a_recording_without_the_contract_is_sent_to_a_map() {
    let dir = tempfile::tempdir().unwrap();
    let rig = dir.path().join("rig.mcap");
    small_recording(&rig, true);
    let mixed = dir.path().join("mixed.mcap");
    {
        let file = std::io::BufWriter::new(std::fs::File::create(&mixed).unwrap());
        let mut writer = mcap::Writer::new(file).unwrap();
        let audio = writer
            .add_schema("tgm.AudioFeatures", "jsonschema", b"{}")
            .unwrap();
        let flag = writer
            .add_schema("std_msgs/msg/Bool", "ros2msg", b"bool data\n")
            .unwrap();
        let audio = writer
            .add_channel(audio, "/audio", "json", &Default::default())
            .unwrap();
        let flag = writer
            .add_channel(flag, "/v/a/speaking", "cdr", &Default::default())
            .unwrap();
        for (channel, data) in [
            (
                audio,
                br#"{"participant":"a","energy":-40.0,"pitch":null,"speaking":false}"#.to_vec(),
            ),
            (flag, vec![0, 1, 0, 0, 1]),
        ] {
            let header = mcap::records::MessageHeader {
                channel_id: channel,
                sequence: 0,
                log_time: 1_000_000_000,
                publish_time: 1_000_000_000,
            };
            writer.write_to_known_channel(&header, &data).unwrap();
        }
        writer.finish().unwrap();
    }
    // With a session that converts, the dataset is written and its manifest has each reason.
    let good = common::repo().join("fixtures/dyad.mcap");
    let out = dir.path().join("out");
    let output = convert(&[&good, &rig, &mixed], &out, &[]);
    assert_eq!(exit_code(&output), 3, "{}", stderr(&output));
    let manifest = read_json(&out.join("manifest.json"));
    let reason = |file: &str| {
        (manifest["inputs"].as_array().unwrap().iter())
            .find(|input| input["path"].as_str().unwrap().ends_with(file))
            .and_then(|input| input["skip_reason"].as_str())
            .unwrap_or_default()
            .to_string()
    };
    assert!(
        reason("rig.mcap").contains("convert it through a topic map"),
        "{manifest}"
    );
    let mixed_reason = reason("mixed.mcap");
    assert!(
        mixed_reason.contains("missing_session_metadata") && !mixed_reason.contains("topic map"),
        "{manifest}"
    );
}

/// A rosbag2 bag written by the rosbags package (tests/python/rosbag2_tf.py, whose docstring
/// lists its transforms); `None` (after a visible skip) without it.
fn rosbag2_tf_bag(dir: &Path) -> Option<PathBuf> {
    rosbag2_tf_bag_with(dir, &[])
}

/// [`rosbag2_tf_bag`] with these `KEY=VALUE` entries as the bag's custom data.
fn rosbag2_tf_bag_with(dir: &Path, custom_data: &[&str]) -> Option<PathBuf> {
    if !python_with(&["rosbags"]) {
        return None;
    }
    let bag = dir.join("lab-session-3");
    let script = common::repo().join("tests/python/rosbag2_tf.py");
    let written = std::process::Command::new("python3")
        .arg(&script)
        .arg(&bag)
        .args(custom_data)
        .output()
        .expect("python3 runs");
    assert!(
        written.status.success(),
        "{}",
        String::from_utf8_lossy(&written.stderr)
    );
    Some(bag)
}

const TF_MAP: &str = r#"[session]
participants = ["a", "b"]

[head_pose]
topic = "/tf"
static_topic = "/tf_static"
frame = "face_{participant}"
relative_to = "world"
time = ".header.stamp"
"#;

#[test]
fn head_frames_on_tf_are_chained_to_the_world_through_tf_static() {
    let dir = tempfile::tempdir().unwrap();
    let Some(bag) = rosbag2_tf_bag(dir.path()) else {
        return;
    };
    let recording = tgm::record::rosbag2::recording_of(&bag).unwrap();
    let map = Arc::new(TopicMap::parse("tf.toml", TF_MAP).unwrap());
    map.check(&recording).unwrap();
    let mut opened = Recording::open_mapped(&recording, map).unwrap();
    assert_eq!(
        opened.session().unwrap().session_id,
        "lab-session-3",
        "a bag's id is its folder's name"
    );
    let mut heads = Vec::new();
    opened.replay(|event| match event.kind {
        EventKind::HeadPoses(poses) => {
            for pose in poses {
                heads.push((
                    event.log_time,
                    pose.participant,
                    pose.position,
                    pose.orientation,
                ));
            }
        }
        other => panic!("{other:?}"),
    });
    // Worked by hand: the camera is at (1, 0, 0), turned a quarter about z, so a point (x, y, z)
    // of the camera is (1 − y, x, z) in the world, and its rotation comes after the camera's.
    // face_a at (2, 0, 0), a half turn: (1, 2, 0), a quarter then a half turn = three quarters,
    // (0, 0, sin 135°, cos 135°); face_b at (1, 0, 0.5): (1, 1, 0.5), the camera's quarter turn;
    // face_a again at (3, 0, 0), stamped 1.15 s: (1, 3, 0), a quarter turn.
    let half = std::f64::consts::FRAC_1_SQRT_2;
    let expected = [
        (1_100_000_000, 0, [1.0, 2.0, 0.0], [0.0, 0.0, half, -half]),
        (1_100_000_000, 1, [1.0, 1.0, 0.5], [0.0, 0.0, half, half]),
        (1_150_000_000, 0, [1.0, 3.0, 0.0], [0.0, 0.0, half, half]),
    ];
    assert_eq!(heads.len(), expected.len(), "{heads:?}");
    for ((time, node, position, orientation), (t, n, p, o)) in heads.iter().zip(expected) {
        assert_eq!((*time, *node), (t, n), "{heads:?}");
        let near = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(a, b)| (a - b).abs() < 1e-12);
        assert!(near(position, &p) && near(orientation, &o), "{heads:?}");
    }

    // The same through the binary, given the bag folder: face_a before /tf_static is not
    // connected to the world, face_zed is nobody on the roster; each counted with its time.
    let map_file = dir.path().join("tf.toml");
    std::fs::write(&map_file, TF_MAP).unwrap();
    let output = run([
        "inspect".as_ref(),
        bag.as_os_str(),
        "--json".as_ref(),
        "--map".as_ref(),
        map_file.as_os_str(),
    ]);
    let report: serde_json::Value =
        serde_json::from_str(common::stdout(&output).trim()).expect("one JSON line");
    assert_eq!(report["session"]["session_id"], "lab-session-3");
    let first = |kind: &str| {
        report["diagnostics"]
            .as_array()
            .unwrap()
            .iter()
            .find(|d| d["kind"] == kind)
            .unwrap_or_else(|| panic!("{kind} in {report}"))["first"]
            .clone()
    };
    let counts = diagnostic_counts(&report);
    assert_eq!(counts.get("bad_payload"), Some(&1), "{report}");
    assert_eq!(counts.get("unknown_participant"), Some(&1), "{report}");
    assert_eq!(first("bad_payload")["log_time"], 900_000_000u64);
    assert_eq!(first("bad_payload")["topic"], "/tf");
    assert_eq!(first("unknown_participant")["log_time"], 1_100_000_000u64);
    assert!(
        first("unknown_participant")["detail"]
            .as_str()
            .unwrap()
            .contains("face_zed"),
        "{report}"
    );
}

#[test]
fn a_bags_custom_data_gives_the_session_facts_the_map_leaves_out() {
    let dir = tempfile::tempdir().unwrap();
    let custom = [
        "session_id=exp-7",
        "participants=zed,b,a",
        "task=brainstorming",
    ];
    let Some(bag) = rosbag2_tf_bag_with(dir.path(), &custom) else {
        return;
    };
    let map_file = dir.path().join("tf.toml");
    let without_session = &TF_MAP[TF_MAP.find("[head_pose]").unwrap()..];
    let inspect = |map_text: &str| {
        std::fs::write(&map_file, map_text).unwrap();
        run([
            "inspect".as_ref(),
            bag.as_os_str(),
            "--json".as_ref(),
            "--map".as_ref(),
            map_file.as_os_str(),
        ])
    };
    let output = inspect(without_session);
    let report: serde_json::Value =
        serde_json::from_str(common::stdout(&output).trim()).expect("one JSON line");
    // The bag's id, not its folder's name; its roster in its own (seat) order, not sorted.
    assert_eq!(report["session"]["session_id"], "exp-7", "{report}");
    assert_eq!(
        report["session"]["participants"],
        serde_json::json!(["zed", "b", "a"]),
        "{report}"
    );
    assert_eq!(report["session"]["task"], "brainstorming", "{report}");
    // The map's own [session] comes first.
    let with_id = format!("[session]\nid = \"from-the-map\"\n{without_session}");
    let output = inspect(&with_id);
    let report: serde_json::Value =
        serde_json::from_str(common::stdout(&output).trim()).expect("one JSON line");
    assert_eq!(report["session"]["session_id"], "from-the-map");
    assert_eq!(report["session"]["participants"][0], "zed");
}

/// A bag under a folder whose name is not UTF-8 still gives the facts of its custom data: they
/// are looked for at its path itself, not at the path as diagnostics spell it.
#[cfg(unix)]
#[test]
fn a_bag_under_a_folder_named_in_no_utf8_still_gives_its_custom_data() {
    use std::os::unix::ffi::OsStrExt;
    let dir = tempfile::tempdir().unwrap();
    let custom = ["session_id=exp-8", "participants=zed,b,a"];
    let Some(bag) = rosbag2_tf_bag_with(dir.path(), &custom) else {
        return;
    };
    let odd = dir
        .path()
        .join(std::ffi::OsStr::from_bytes(b"lab-\xff"))
        .join("lab-session-3");
    std::fs::create_dir_all(odd.parent().unwrap()).unwrap();
    std::fs::rename(&bag, &odd).unwrap();
    let map_file = dir.path().join("tf.toml");
    std::fs::write(&map_file, &TF_MAP[TF_MAP.find("[head_pose]").unwrap()..]).unwrap();
    let out = dir.path().join("dataset");
    let output = convert(&[&odd], &out, &["--map", map_file.to_str().unwrap()]);
    // The bag's first head moves before its camera is placed (a counted bad_payload): data loss.
    assert_eq!(exit_code(&output), 3, "{}", stderr(&output));
    let manifest = read_json(&out.join("manifest.json"));
    assert_eq!(manifest["inputs"][0]["status"], "converted", "{manifest}");
    assert_eq!(manifest["inputs"][0]["session_id"], "exp-8", "{manifest}");
    assert_eq!(
        manifest["inputs"][0]["group_size"], 3,
        "the roster of the custom data: {manifest}"
    );
}

#[test]
fn a_bags_custom_data_with_a_bad_roster_is_refused_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let Some(bag) = rosbag2_tf_bag_with(dir.path(), &["participants=a,a"]) else {
        return;
    };
    let map_file = dir.path().join("tf.toml");
    std::fs::write(&map_file, &TF_MAP[TF_MAP.find("[head_pose]").unwrap()..]).unwrap();
    let output = convert(
        &[&bag],
        &dir.path().join("out"),
        &["--map", map_file.to_str().unwrap()],
    );
    assert_eq!(exit_code(&output), 1, "{}", stderr(&output));
    assert!(
        stderr(&output).contains("the bag's custom_data `participants`")
            && stderr(&output).contains("\"a\""),
        "{}",
        stderr(&output)
    );
    assert!(!dir.path().join("out").exists());
}

#[test]
fn without_a_roster_the_head_frames_on_tf_name_the_participants() {
    let dir = tempfile::tempdir().unwrap();
    let Some(bag) = rosbag2_tf_bag(dir.path()) else {
        return;
    };
    let map_file = dir.path().join("tf.toml");
    let without_roster = &TF_MAP[TF_MAP.find("[head_pose]").unwrap()..];
    std::fs::write(&map_file, without_roster).unwrap();
    let output = run([
        "inspect".as_ref(),
        bag.as_os_str(),
        "--json".as_ref(),
        "--map".as_ref(),
        map_file.as_os_str(),
    ]);
    let report: serde_json::Value =
        serde_json::from_str(common::stdout(&output).trim()).expect("one JSON line");
    // The bag's frames face_a, face_b and face_zed (arm and camera are no faces), sorted.
    assert_eq!(
        report["session"]["participants"],
        serde_json::json!(["a", "b", "zed"]),
        "{report}"
    );
    let counts = diagnostic_counts(&report);
    assert_eq!(counts.get("unknown_participant"), None, "{report}");
    assert_eq!(
        counts.get("bad_payload"),
        Some(&1),
        "face_a before /tf_static: {report}"
    );
}
