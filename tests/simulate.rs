//! `tgm simulate` driven through the binary: determinism, file layout, rates and the robot's
//! protocol measured from the written files, and byte-identical regeneration of `fixtures/`.

use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn tgm(args: &[&str], out: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tgm"))
        .args(args)
        .arg("--out")
        .arg(out)
        .output()
        .expect("run tgm")
}

fn read(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// (log time, schema name, payload) of every message, in file order.
fn messages(path: &Path) -> Vec<(u64, String, Value)> {
    let bytes = read(path);
    mcap::MessageStream::new(&bytes)
        .expect("MCAP")
        .map(|m| {
            let m = m.expect("message");
            let schema = m.channel.schema.as_ref().expect("schema").name.clone();
            let payload: Value = serde_json::from_slice(&m.data).expect("JSON payload");
            (m.log_time, schema, payload)
        })
        .collect()
}

#[test]
fn same_seed_gives_byte_identical_files_and_another_seed_does_not() {
    let first = tempfile::tempdir().unwrap();
    let second = tempfile::tempdir().unwrap();
    let other = tempfile::tempdir().unwrap();
    for (dir, seed) in [(&first, "5"), (&second, "5"), (&other, "6")] {
        let output = tgm(
            &[
                "simulate",
                "--groups",
                "2,4",
                "--minutes",
                "1",
                "--seed",
                seed,
            ],
            dir.path(),
        );
        assert!(
            output.status.success(),
            "{}",
            String::from_utf8_lossy(&output.stderr)
        );
    }
    for name in [
        "sim-s5-g2.mcap",
        "sim-s5-g2.truth.json",
        "sim-s5-g4.mcap",
        "sim-s5-g4.truth.json",
    ] {
        assert!(
            read(&first.path().join(name)) == read(&second.path().join(name)),
            "{name} differs"
        );
    }
    assert!(
        read(&first.path().join("sim-s5-g2.mcap")) != read(&other.path().join("sim-s6-g2.mcap"))
    );
}

#[test]
fn prints_one_line_per_file_and_gives_unique_session_ids() {
    let out = tempfile::tempdir().unwrap();
    let output = tgm(
        &[
            "simulate",
            "--groups",
            "2,3,2",
            "--minutes",
            "0.5",
            "--seed",
            "9",
        ],
        out.path(),
    );
    assert!(output.status.success());
    let stdout = String::from_utf8(output.stdout).unwrap();
    let lines: Vec<&str> = stdout.lines().collect();
    assert_eq!(lines.len(), 3, "{stdout}");
    // The repeated size gets the next seed.
    for (line, stem) in lines.iter().zip(["sim-s9-g2", "sim-s9-g3", "sim-s10-g2"]) {
        assert!(
            line.starts_with(
                &out.path()
                    .join(format!("{stem}.mcap"))
                    .display()
                    .to_string()
            ),
            "{line}"
        );
        let truth: Value =
            serde_json::from_slice(&read(&out.path().join(format!("{stem}.truth.json")))).unwrap();
        assert_eq!(truth["session_id"], stem);
    }

    let json = tgm(
        &["simulate", "--groups", "3", "--minutes", "0.2", "--json"],
        out.path(),
    );
    assert!(json.status.success());
    let report: Value = serde_json::from_slice(&json.stdout).expect("--json prints JSON");
    assert_eq!(report["format"], "tgm-simulate/1");
    let sessions = report["sessions"].as_array().expect("sessions");
    assert_eq!(sessions.len(), 1);
    assert_eq!(sessions[0]["session_id"], "sim-s0-g3");
    assert_eq!(sessions[0]["messages"]["tgm.AudioFeatures"], 1200 * 3);
}

#[test]
fn bad_arguments_are_usage_errors_with_a_message() {
    let out = tempfile::tempdir().unwrap();
    let zero = tgm(&["simulate", "--groups", "0"], out.path());
    assert_eq!(zero.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&zero.stderr).contains("--groups"));
    let negative = tgm(&["simulate", "--minutes=-1", "--groups", "2"], out.path());
    assert_eq!(negative.status.code(), Some(2));
    let usage = tgm(&["simulate", "--groups", "two"], out.path());
    assert_eq!(usage.status.code(), Some(2));
}

#[test]
fn rates_and_the_robot_protocol_measured_from_the_file() {
    let out = tempfile::tempdir().unwrap();
    let output = tgm(
        &[
            "simulate",
            "--groups",
            "3",
            "--minutes",
            "10",
            "--seed",
            "4",
        ],
        out.path(),
    );
    assert!(output.status.success());
    let path = out.path().join("sim-s4-g3.mcap");
    let all = messages(&path);
    let first = all.iter().map(|m| m.0).min().unwrap();
    let last = all.iter().map(|m| m.0).max().unwrap();
    let seconds = (last - first) as f64 / 1e9;
    assert!((599.0..=600.0).contains(&seconds), "{seconds}");

    let mut per_schema: BTreeMap<&str, u64> = BTreeMap::new();
    for (_, schema, _) in &all {
        *per_schema.entry(schema.as_str()).or_insert(0) += 1;
    }
    // 100 Hz per participant, 30 Hz tracker, 10 Hz gaze, exactly, over 600 s.
    assert_eq!(per_schema["tgm.AudioFeatures"], 3 * 100 * 600);
    assert_eq!(per_schema["tgm.HeadPoses"], 30 * 600);
    assert_eq!(per_schema["tgm.RobotGaze"], 10 * 600);

    // Time order in the file, per channel.
    let mut last_time: BTreeMap<&str, u64> = BTreeMap::new();
    for (time, schema, _) in &all {
        let previous = last_time.insert(schema.as_str(), *time).unwrap_or(0);
        assert!(*time >= previous, "{schema} goes backwards");
    }

    // Robot protocol: the first action opens topic 1; every decision is followed by its action
    // before the next decision; topics count up; looks say nothing, questions say something.
    let robot: Vec<&(u64, String, Value)> = all
        .iter()
        .filter(|(_, s, _)| {
            matches!(
                s.as_str(),
                "tgm.DecisionPoint" | "tgm.RobotAction" | "tgm.Topic"
            )
        })
        .collect();
    assert_eq!(robot[0].1, "tgm.DecisionPoint");
    assert_eq!(robot[0].2["reason"], "robot_turn");
    assert_eq!(robot[1].2["what"], "topic");
    assert_eq!(robot[1].2["who"], "group");
    let mut awaiting_action = false;
    let mut topics = Vec::new();
    let mut reasons: BTreeMap<String, u64> = BTreeMap::new();
    for (_, schema, payload) in &robot {
        match schema.as_str() {
            "tgm.DecisionPoint" => {
                assert!(!awaiting_action, "a decision without an action");
                awaiting_action = true;
                *reasons
                    .entry(payload["reason"].as_str().unwrap().to_string())
                    .or_insert(0) += 1;
            }
            "tgm.RobotAction" => {
                awaiting_action = false;
                let look = payload["what"] == "look";
                assert_eq!(payload["utterance"].is_null(), look, "{payload}");
            }
            _ => topics.push(payload["index"].as_i64().unwrap()),
        }
    }
    assert_eq!(topics, (1..=topics.len() as i64).collect::<Vec<_>>());
    assert!((2..=7).contains(&topics.len()), "{topics:?} in 10 minutes");
    let decisions: u64 = reasons.values().sum();
    // A decision every 5–15 s, both kinds present.
    assert!((40..=120).contains(&decisions), "{reasons:?}");
    assert!(
        reasons["participant_turn"] > reasons["robot_turn"] / 2,
        "{reasons:?}"
    );

    // Audio against the ground truth: the voice-activity decisions mostly agree with who really
    // spoke, but not perfectly (the detector makes errors).
    let truth: Value =
        serde_json::from_slice(&read(&out.path().join("sim-s4-g3.truth.json"))).unwrap();
    let intervals: Vec<(String, u64, u64)> = truth["intervals"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| {
            (
                i["participant"].as_str().unwrap().to_string(),
                i["start_ns"].as_u64().unwrap(),
                i["end_ns"].as_u64().unwrap(),
            )
        })
        .collect();
    let really_speaking = |participant: &str, time: u64| {
        intervals
            .iter()
            .any(|(p, s, e)| p == participant && *s <= time && time < *e)
    };
    let (
        mut agree,
        mut total,
        mut speech_energy,
        mut speech_frames,
        mut quiet_energy,
        mut quiet_frames,
    ) = (0u64, 0u64, 0.0, 0u64, 0.0, 0u64);
    for (time, _, payload) in all.iter().filter(|m| m.1 == "tgm.AudioFeatures").step_by(7) {
        let participant = payload["participant"].as_str().unwrap();
        let truth = really_speaking(participant, *time);
        let energy = payload["energy"].as_f64().unwrap();
        if truth {
            speech_energy += energy;
            speech_frames += 1;
        } else {
            quiet_energy += energy;
            quiet_frames += 1;
        }
        total += 1;
        if payload["speaking"].as_bool().unwrap() == truth {
            agree += 1;
        }
    }
    let agreement = agree as f64 / total as f64;
    assert!(
        (0.85..0.995).contains(&agreement),
        "VAD agreement {agreement}"
    );
    let speech_mean = speech_energy / speech_frames as f64;
    let quiet_mean = quiet_energy / quiet_frames as f64;
    assert!(
        (-30.0..=-15.0).contains(&speech_mean),
        "speech {speech_mean} dBFS"
    );
    assert!(
        (-62.0..=-40.0).contains(&quiet_mean),
        "not speaking {quiet_mean} dBFS"
    );
}

fn files_under(dir: &Path) -> Vec<PathBuf> {
    let mut files = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else if path.extension().is_some_and(|e| e == "mcap" || e == "json") {
                files.push(path.strip_prefix(dir).unwrap().to_path_buf());
            }
        }
    }
    files.sort();
    files
}

#[test]
fn regenerating_the_fixtures_is_byte_identical() {
    let committed = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures");
    let fresh = tempfile::tempdir().unwrap();
    // What `make fixtures` runs (examples/make_fixtures.rs is a thin wrapper around this).
    tgm::simulate::fixtures::write_all(fresh.path()).expect("fixtures regenerate");
    let expected = files_under(&committed);
    assert_eq!(files_under(fresh.path()), expected);
    assert!(expected.len() >= 18, "{expected:?}");
    for file in expected {
        assert!(
            read(&committed.join(&file)) == read(&fresh.path().join(&file)),
            "{} differs from its regeneration",
            file.display()
        );
    }
}
