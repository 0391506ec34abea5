//! Raw audio into `tgm convert` and `tgm inspect` (issue 16): a topic map's `[audio]` names
//! AudioData topics or one WAV file per participant, and `tgm` computes the audio frames.
//!
//! - A simulated session converted from its raw audio (`tgm simulate --raw-audio`, as WAV files
//!   and as AudioData topics) gives the speech shares of the same session converted from its
//!   features, within 5 points at every decision.
//! - A recording written by an independent writer (Foxglove's `mcap-ros2-support`, in
//!   tests/python/raw_audio_ros.py), in both AudioData layouts, gives the speech shares its
//!   signal was built with; its faults are counted diagnostics naming topic and log time.
//! - WAV files missing, shorter than the session or at another rate are reported; FLAC files
//!   (written by libsndfile) give the tables of the WAV files they were made from.

mod common;

use common::{convert, exit_code, f64_column, python_with, read_json, read_table, run, stderr};
use std::path::{Path, PathBuf};

fn simulate(dir: &Path, raw: Option<&str>) -> PathBuf {
    let mut args = vec![
        "simulate",
        "-o",
        dir.to_str().unwrap(),
        "--groups",
        "3",
        "--minutes",
        "3",
        "--seed",
        "5",
    ];
    if let Some(how) = raw {
        args.extend(["--raw-audio", how]);
    }
    let output = run(&args);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    dir.join("sim-s5-g3.mcap")
}

/// The two datasets' graphs, nodes and edges tables are byte-identical.
fn assert_same_tables(a: &Path, b: &Path) {
    for table in ["graphs.parquet", "nodes.parquet", "edges.parquet"] {
        assert_eq!(
            std::fs::read(a.join(table)).unwrap(),
            std::fs::read(b.join(table)).unwrap(),
            "{table} of {} and {}",
            a.display(),
            b.display()
        );
    }
}

fn speech_shares(dataset: &Path) -> Vec<f64> {
    let nodes = read_table(&dataset.join("nodes.parquet"));
    f64_column(&nodes, "speech_share")
        .into_iter()
        .map(|share| share.expect("speech_share is not null"))
        .collect()
}

#[test]
fn a_session_from_its_raw_audio_gives_the_speech_shares_of_its_features() {
    let dir = tempfile::tempdir().unwrap();
    let features = simulate(&dir.path().join("features"), None);
    let wav = simulate(&dir.path().join("wav"), Some("wav"));
    let topics = simulate(&dir.path().join("topics"), Some("topics"));
    let wav_map = dir.path().join("wav/raw-audio-wav.toml");
    let topics_map = dir.path().join("topics/raw-audio-topics.toml");
    for participant in ["p0", "p1", "p2"] {
        assert!(dir
            .path()
            .join(format!("wav/sim-s5-g3.{participant}.wav"))
            .is_file());
    }
    let outputs = [
        (
            "features",
            convert(&[&features], &dir.path().join("from-features"), &[]),
        ),
        (
            "wav",
            convert(
                &[&wav],
                &dir.path().join("from-wav"),
                &["--map", wav_map.to_str().unwrap()],
            ),
        ),
        (
            "topics",
            convert(
                &[&topics],
                &dir.path().join("from-topics"),
                &["--map", topics_map.to_str().unwrap()],
            ),
        ),
    ];
    for (name, output) in &outputs {
        assert_eq!(exit_code(output), 0, "{name}: {}", stderr(output));
        // The maps have no [decision_point] table, rightly: the recordings' own decision points
        // give the graphs, so nothing is said of it.
        assert!(
            !stderr(output).contains("[decision_point]"),
            "{name}: {}",
            stderr(output)
        );
    }
    let inspected = run([
        "inspect".as_ref(),
        wav.as_os_str(),
        "--map".as_ref(),
        wav_map.as_os_str(),
    ]);
    assert_eq!(exit_code(&inspected), 0, "{}", stderr(&inspected));
    assert!(
        !stderr(&inspected).contains("[decision_point]"),
        "{}",
        stderr(&inspected)
    );
    let expected = speech_shares(&dir.path().join("from-features"));
    assert!(expected.len() >= 3 * 10, "{} node rows", expected.len());
    for name in ["from-wav", "from-topics"] {
        let got = speech_shares(&dir.path().join(name));
        assert_eq!(got.len(), expected.len(), "{name}: the same decisions");
        let worst = got
            .iter()
            .zip(&expected)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(worst <= 0.05, "{name}: a speech share {worst:.3} off");
        // Each participant's share over the session's decisions, the figure a reader compares.
        for participant in 0..3 {
            let mean = |shares: &[f64]| {
                let mine: Vec<f64> = shares
                    .iter()
                    .skip(participant)
                    .step_by(3)
                    .copied()
                    .collect();
                mine.iter().sum::<f64>() / mine.len() as f64
            };
            let (a, b) = (mean(&got), mean(&expected));
            assert!(
                (a - b).abs() <= 0.05,
                "{name} p{participant}: {a:.3} vs {b:.3}"
            );
        }
    }
    // The same samples, as files or as messages, are the same frames.
    assert_same_tables(
        &dir.path().join("from-wav"),
        &dir.path().join("from-topics"),
    );
    // FLAC files (written by libsndfile, through Python's soundfile) are read as the WAV files
    // they were made from: the same samples, the same tables.
    if python_with(&["soundfile"]) {
        let flac_map = dir.path().join("wav/raw-audio-flac.toml");
        std::fs::write(
            &flac_map,
            "[audio]\nfile = \"{session}.{participant}.flac\"\n",
        )
        .unwrap();
        for participant in ["p0", "p1", "p2"] {
            let wav = dir.path().join(format!("wav/sim-s5-g3.{participant}.wav"));
            let written = std::process::Command::new("python3")
                .args([
                    "-c",
                    "import sys, soundfile; data, rate = soundfile.read(sys.argv[1], dtype='int16'); \
                     soundfile.write(sys.argv[2], data, rate, subtype='PCM_16', format='FLAC')",
                ])
                .arg(&wav)
                .arg(wav.with_extension("flac"))
                .output()
                .expect("python3 runs");
            assert!(
                written.status.success(),
                "{}",
                String::from_utf8_lossy(&written.stderr)
            );
        }
        let output = convert(
            &[&wav],
            &dir.path().join("from-flac"),
            &["--map", flac_map.to_str().unwrap()],
        );
        assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
        assert_same_tables(&dir.path().join("from-wav"), &dir.path().join("from-flac"));
    }
    // The extraction's configuration is in the manifest only when raw audio was used, and it
    // changes the configuration's hash.
    let manifest = |name: &str| read_json(&dir.path().join(name).join("manifest.json"));
    assert!(manifest("from-features")["configuration"]["audio_extraction"].is_null());
    let extraction = &manifest("from-wav")["configuration"]["audio_extraction"];
    assert_eq!(extraction["f0_min"], 60.0);
    assert_eq!(extraction["hop"], 0.01);
    assert_eq!(extraction["vad"]["crosstalk_db"], 8.0);
    assert!(extraction["algorithm"]
        .as_str()
        .unwrap()
        .starts_with("tgm-audio-2"));
    let narrower = dir.path().join("narrower.toml");
    std::fs::write(
        &narrower,
        std::fs::read_to_string(&wav_map).unwrap() + "f0_min = 75.0\n",
    )
    .unwrap();
    // The map's files are relative to the recording, wherever the map is.
    let output = convert(
        &[&wav],
        &dir.path().join("narrower"),
        &["--map", narrower.to_str().unwrap()],
    );
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    let narrower = manifest("narrower");
    assert_eq!(
        narrower["configuration"]["audio_extraction"]["f0_min"],
        75.0
    );
    assert_ne!(
        narrower["configuration_hash"],
        manifest("from-wav")["configuration_hash"]
    );
    // A folder whose name is not UTF-8 (Latin-1 "café", as an old lab share may hold it): the
    // WAV files are found by the folder's own bytes, not by its lossy display text.
    #[cfg(unix)]
    {
        use std::os::unix::ffi::OsStrExt;
        let map = dir.path().join("wav-map.toml");
        std::fs::copy(&wav_map, &map).unwrap();
        let latin1 = dir.path().join(std::ffi::OsStr::from_bytes(b"caf\xe9"));
        std::fs::rename(dir.path().join("wav"), &latin1).unwrap();
        let output = convert(
            &[&latin1.join("sim-s5-g3.mcap")],
            &dir.path().join("from-latin1"),
            &["--map", map.to_str().unwrap()],
        );
        assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
        assert_same_tables(
            &dir.path().join("from-wav"),
            &dir.path().join("from-latin1"),
        );
    }
}

/// tests/python/raw_audio_ros.py's recording in `layout` with `faults`, or `None` (after a
/// SKIPPED line) without its Python packages.
fn ros_recording(dir: &Path, layout: &str, faults: &[&str]) -> Option<PathBuf> {
    if !python_with(&["mcap", "mcap_ros2"]) {
        return None;
    }
    let name = format!("{layout}-{}.mcap", faults.join("-"));
    let path = dir.join(name);
    let script = common::repo().join("tests/python/raw_audio_ros.py");
    let written = std::process::Command::new("python3")
        .arg(script)
        .arg(layout)
        .arg(&path)
        .args(faults)
        .output()
        .expect("python3 runs");
    assert!(
        written.status.success(),
        "{}",
        String::from_utf8_lossy(&written.stderr)
    );
    Some(path)
}

const SESSION: &str = "[session]\nparticipants = [\"ann\", \"bo\"]\n\n";
const DECISIONS: &str = "\n[decision_point]\ntopic = \"/rig/robot/events\"\nfield = \".data\"\n\
                         values = { decision = \"robot_turn\" }\n";

fn bytes_map() -> String {
    format!(
        "{SESSION}[audio]\ntopic = \"/mic/{{participant}}/audio\"\n\
         info_topic = \"/mic/{{participant}}/audio_info\"\n{DECISIONS}"
    )
}

fn typed_map() -> String {
    format!(
        "{SESSION}[audio]\ntopic = \"/mic/{{participant}}/audio\"\n\
         field = \".audio.audio_data.int16_data\"\ntime = \".header.stamp\"\n\
         info_topic = \"/mic/{{participant}}/audio\"\ninfo_rate = \".audio.info.rate\"\n\
         info_channels = \".audio.info.channels\"\ninfo_format = \"\"\n{DECISIONS}"
    )
}

#[test]
fn audio_data_in_both_layouts_gives_the_speech_shares_of_its_signal() {
    let dir = tempfile::tempdir().unwrap();
    let Some(bytes) = ros_recording(dir.path(), "bytes", &[]) else {
        return;
    };
    let typed = ros_recording(dir.path(), "typed", &[]).unwrap();
    let maps = [("bytes", bytes_map(), bytes), ("typed", typed_map(), typed)];
    for (name, text, recording) in &maps {
        let map = dir.path().join(format!("{name}.toml"));
        std::fs::write(&map, text).unwrap();
        let output = convert(
            &[recording],
            &dir.path().join(format!("out-{name}")),
            &["--map", map.to_str().unwrap()],
        );
        assert_eq!(exit_code(&output), 0, "{name}: {}", stderr(&output));
        // Node rows: decision 0 (ann, bo), decision 1 (ann, bo). At 1.6 s only ann has spoken
        // (from 0.5 s); at 3.1 s each has spoken 1.2 s (ann to 1.7 s, bo to 2.9 s).
        let shares = speech_shares(&dir.path().join(format!("out-{name}")));
        assert_eq!(shares.len(), 4, "{name}");
        assert_eq!((shares[0], shares[1]), (1.0, 0.0), "{name}");
        assert!((shares[2] - 0.5).abs() <= 0.05, "{name}: {shares:?}");
        assert!((shares[3] - 0.5).abs() <= 0.05, "{name}: {shares:?}");
    }
    // The same samples as bytes and as typed integers are the same frames.
    assert_eq!(
        std::fs::read(dir.path().join("out-bytes/nodes.parquet")).unwrap(),
        std::fs::read(dir.path().join("out-typed/nodes.parquet")).unwrap()
    );
}

#[test]
fn a_stream_that_starts_late_or_has_a_gap_does_not_read_the_room_as_speech() {
    // The silence that stands in for missing samples is no noise floor. Taken as one (as it was),
    // the room's −60 dBFS read 60 dB over it once the samples came back: speech for the rest of
    // the session, and, through the cross-talk test, the other wearer silenced meanwhile.
    let dir = tempfile::tempdir().unwrap();
    let Some(late) = ros_recording(dir.path(), "bytes", &["late"]) else {
        return;
    };
    let gap = ros_recording(dir.path(), "bytes", &["gap"]).unwrap();
    let map = dir.path().join("bytes.toml");
    std::fs::write(&map, bytes_map()).unwrap();
    // Decisions at 1.6 s and 3.1 s; ann speaks from 0.5 to 1.7 s, bo from 1.7 to 2.9 s, each
    // held 0.1 s after (the hangover).
    // late (bo's samples from 1.2 s on): at 1.6 s only ann has spoken; at 3.1 s both 1.3 s.
    // gap (ann's samples missing from 1.0 to 2.0 s): ann is heard from 0.5 to 1.0 s, 0.6 s with
    // the hangover. While her microphone is missing, her voice on bo's (25 dB down, 15 dB over
    // its floor) has nothing to be told apart from, and counts as bo's from 1.0 to 1.7 s, then
    // bo's own to 2.9 s: at 1.6 s 0.6 s each; at 3.1 s ann 0.6 s, bo 2.0 s.
    let cases = [
        ("late", &late, [1.0, 0.0, 0.5, 0.5]),
        ("gap", &gap, [0.5, 0.5, 0.6 / 2.6, 2.0 / 2.6]),
    ];
    for (name, recording, expected) in cases {
        let out = dir.path().join(format!("out-{name}"));
        let output = convert(&[recording], &out, &["--map", map.to_str().unwrap()]);
        assert_eq!(exit_code(&output), 3, "{name}: {}", stderr(&output));
        let shares = speech_shares(&out);
        assert_eq!(shares.len(), 4, "{name}");
        for (share, expected) in shares.iter().zip(expected) {
            assert!((share - expected).abs() <= 0.05, "{name}: {shares:?}");
        }
    }
}

/// `tgm inspect --json` of a recording with the bytes map: exit code and report.
fn inspected(dir: &Path, recording: &Path) -> (i32, serde_json::Value) {
    let map = dir.join("bytes.toml");
    std::fs::write(&map, bytes_map()).unwrap();
    let output = run([
        "inspect".as_ref(),
        recording.as_os_str(),
        "--map".as_ref(),
        map.as_os_str(),
        "--json".as_ref(),
    ]);
    let report = serde_json::from_slice(&output.stdout).expect("a JSON report");
    (exit_code(&output), report)
}

/// The report's diagnostic of `kind`: its count and first occurrence.
fn diagnostic<'r>(report: &'r serde_json::Value, kind: &str) -> Option<&'r serde_json::Value> {
    report["diagnostics"]
        .as_array()
        .unwrap()
        .iter()
        .find(|d| d["kind"] == kind)
}

const START: u64 = 1_700_000_000_000_000_000;

#[test]
fn faults_in_audio_data_are_counted_with_topic_and_log_time() {
    let dir = tempfile::tempdir().unwrap();
    if ros_recording(dir.path(), "bytes", &[]).is_none() {
        return;
    }
    // (fault, kind, count, topic, log time of the first occurrence, words of the detail)
    let cases: [(&str, &str, u64, &str, u64, &str); 6] = [
        // ann's 10th message (log time 1.003 s) holds 3201 bytes.
        (
            "odd",
            "audio_format",
            1,
            "/mic/ann/audio",
            START + 1_003_000_000,
            "3201 bytes",
        ),
        // The info message, then each of bo's 32 messages has no usable rate.
        (
            "rate0",
            "audio_format",
            33,
            "/mic/bo/audio_info",
            START,
            "sample rate of 0 Hz",
        ),
        (
            "channels0",
            "audio_format",
            33,
            "/mic/bo/audio_info",
            START,
            "0 channels",
        ),
        // ann's last message ends at 1.5 s (log time 1.503 s); the last decision is at 3.1 s.
        (
            "stop",
            "audio_gap",
            1,
            "/mic/ann/audio",
            START + 1_503_000_000,
            "1.597 s before",
        ),
        // Messages ending at 1.1 to 2.0 s are missing: no samples from 1.0 to 2.0 s.
        (
            "gap",
            "audio_gap",
            1,
            "/mic/ann/audio",
            START + 2_103_000_000,
            "(1.000 s",
        ),
        // bo's first message ends at 1.3 s: no samples before 1.2 s.
        (
            "late",
            "audio_gap",
            1,
            "/mic/bo/audio",
            START + 1_303_000_000,
            "(1.200 s",
        ),
    ];
    for (fault, kind, count, topic, log_time, words) in cases {
        let recording = ros_recording(dir.path(), "bytes", &[fault]).unwrap();
        let (code, report) = inspected(dir.path(), &recording);
        assert_eq!(code, 3, "{fault}: a loss");
        let found = diagnostic(&report, kind).unwrap_or_else(|| panic!("{fault}: {report}"));
        assert_eq!(found["severity"], "loss", "{fault}");
        assert_eq!(found["count"], count, "{fault}: {found}");
        assert_eq!(found["first"]["topic"], topic, "{fault}: {found}");
        assert_eq!(found["first"]["log_time"], log_time, "{fault}: {found}");
        let detail = found["first"]["detail"].as_str().unwrap();
        assert!(detail.contains(words), "{fault}: {detail}");
        assert!(
            report["file"].as_str().unwrap().ends_with(".mcap"),
            "the file is named"
        );
        if kind == "audio_gap" || fault != "odd" {
            // Silence stood in for the missing samples, and that is said too.
            assert!(diagnostic(&report, "audio_silent").is_some(), "{fault}");
        }
    }
    // A clean recording has none of these.
    let clean = ros_recording(dir.path(), "bytes", &[]).unwrap();
    let (code, report) = inspected(dir.path(), &clean);
    assert_eq!(code, 0, "{report}");
    assert_eq!(report["diagnostics"], serde_json::json!([]));
    // Every message is used (the frames computed from them are not counted as messages): 2 info
    // messages, 2 × 32 AudioData, 2 decisions.
    assert_eq!(report["messages_read"], 68);
    assert_eq!(report["messages_used"], 68);
}

/// Rewrites `path` as `seconds` of its samples at `rate` Hz.
fn rewrite_wav(path: &Path, seconds: f64, rate: u32) {
    let mut reader = hound::WavReader::open(path).unwrap();
    let spec = reader.spec();
    let keep = (seconds * f64::from(spec.sample_rate)) as usize;
    let samples: Vec<i16> = reader
        .samples::<i16>()
        .take(keep)
        .map(Result::unwrap)
        .collect();
    let mut writer = hound::WavWriter::create(
        path,
        hound::WavSpec {
            sample_rate: rate,
            ..spec
        },
    )
    .unwrap();
    for sample in samples {
        writer.write_sample(sample).unwrap();
    }
    writer.finalize().unwrap();
}

#[test]
fn wav_files_missing_shorter_than_the_session_or_at_another_rate_are_reported() {
    let dir = tempfile::tempdir().unwrap();
    let recording = simulate(&dir.path().join("wav"), Some("wav"));
    let map = dir.path().join("wav/raw-audio-wav.toml");
    let p1 = dir.path().join("wav/sim-s5-g3.p1.wav");
    let original = std::fs::read(&p1).unwrap();
    let manifest_input = |out: &Path| read_json(&out.join("manifest.json"))["inputs"][0].clone();

    // Shorter: the first 100 s of a 180 s session.
    rewrite_wav(&p1, 100.0, 16_000);
    let out = dir.path().join("shorter");
    let output = convert(&[&recording], &out, &["--map", map.to_str().unwrap()]);
    assert_eq!(exit_code(&output), 3, "{}", stderr(&output));
    let input = manifest_input(&out);
    assert_eq!(input["status"], "converted");
    let gap = input["diagnostics"]
        .as_array()
        .unwrap()
        .iter()
        .find(|d| d["kind"] == "audio_gap")
        .unwrap_or_else(|| panic!("{input}"));
    let detail = gap["first"]["detail"].as_str().unwrap();
    assert!(
        detail.contains("sim-s5-g3.p1.wav") && detail.contains("shorter than the session"),
        "{detail}"
    );
    // 80 s short, give or take the last event's distance from the end.
    let short: f64 = detail
        .split(", ")
        .nth(1)
        .and_then(|part| part.split(" s before").next())
        .and_then(|number| number.parse().ok())
        .unwrap_or_else(|| panic!("{detail}"));
    assert!((79.0..=80.1).contains(&short), "{detail}");

    // At another rate: the session's audio is unusable, and the session left out (the only
    // one, so there is no dataset).
    std::fs::write(&p1, &original).unwrap();
    rewrite_wav(&p1, 180.0, 8_000);
    let out = dir.path().join("other-rate");
    let output = convert(&[&recording], &out, &["--map", map.to_str().unwrap()]);
    assert_eq!(exit_code(&output), 1);
    let message = stderr(&output);
    assert!(
        message.contains("audio_unreadable")
            && message.contains("sim-s5-g3.p1.wav is sampled at 8000 Hz")
            && message.contains("16000 Hz"),
        "{message}"
    );
    // The closing error names the recording once before its reason.
    let closing = message
        .lines()
        .find(|line| line.starts_with("error:"))
        .unwrap_or_else(|| panic!("{message}"));
    assert!(
        closing.contains("written: sim-s5-g3.mcap: audio_unreadable at log time"),
        "{closing}"
    );
    assert!(!out.exists());

    // Missing: likewise, naming the file; `tgm inspect` counts it as fatal.
    std::fs::remove_file(&p1).unwrap();
    let output = run([
        "inspect".as_ref(),
        recording.as_os_str(),
        "--map".as_ref(),
        map.as_os_str(),
        "--json".as_ref(),
    ]);
    assert_eq!(exit_code(&output), 3);
    let report: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    let unreadable = report["diagnostics"]
        .as_array()
        .unwrap()
        .iter()
        .find(|d| d["kind"] == "audio_unreadable")
        .unwrap_or_else(|| panic!("{report}"));
    assert_eq!(unreadable["severity"], "fatal");
    let detail = unreadable["first"]["detail"].as_str().unwrap();
    assert!(detail.contains("sim-s5-g3.p1.wav"), "{detail}");
}

#[test]
fn a_map_whose_audio_table_cannot_work_names_its_line() {
    let dir = tempfile::tempdir().unwrap();
    let recording = simulate(&dir.path().join("wav"), Some("wav"));
    let cases = [
        (
            "[audio]\nfile = \"{session}.wav\"\n",
            "line 2: [audio] file has no {participant}",
        ),
        (
            "[audio]\ntopic = \"/mic/{participant}\"\n",
            "line 2: [audio] needs `sample_rate`",
        ),
        (
            "[audio]\ntopic = \"/mic/{participant}\"\nsample_rate = 0\n",
            "line 3: sample_rate 0 is outside 8000..=384000 Hz",
        ),
        (
            "[audio]\ntopic = \"/mic/{participant}\"\nsample_rate = 16000\nchannels = 0\n",
            "line 4: channels 0 is outside 1..=64",
        ),
        (
            "[audio]\ntopic = \"/mic/{participant}\"\nsample_rate = 16000\nformat = \"S24\"\n",
            "line 4: format \"S24\" is not one of",
        ),
        (
            "[audio]\nfile = \"{participant}.wav\"\n[energy]\ntopic = \"/e/{participant}\"\n\
             field = \".rms\"\n",
            "[audio] and [energy] both give the audio frames",
        ),
        (
            "[audio]\nfile = \"{participant}.wav\"\nf0_min = 10.0\n",
            "f0_min = 10 is outside",
        ),
    ];
    for (number, (text, expected)) in cases.into_iter().enumerate() {
        let map = dir.path().join(format!("map{number}.toml"));
        std::fs::write(&map, text).unwrap();
        let out = dir.path().join(format!("out{number}"));
        let output = convert(&[&recording], &out, &["--map", map.to_str().unwrap()]);
        assert_eq!(exit_code(&output), 1, "{text}");
        let message = stderr(&output);
        assert!(message.contains(expected), "{expected:?}: {message}");
        assert!(!out.exists(), "nothing is written");
    }
}
