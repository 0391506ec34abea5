//! The command line itself: option ranges, help, logs, the roster limit, the demo, `annotate`'s
//! report. Every test drives the built binary.

mod common;

use common::{exit_code, fixture, read_json, read_table, repo, run, stderr, stdout, tgm};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use tgm::model::{Event, EventKind, SessionInfo};
use tgm::simulate::writer::{McapOptions, SessionWriter};
use tgm::simulate::{Simulation, SimulationConfig};

/// Write a simulated session of `group_size` people under a `tgm.session` record that says
/// `info` (its roster may name more people than speak), each event passed through `edit`.
fn write_recording(
    path: &Path,
    group_size: usize,
    minutes: f64,
    info: &SessionInfo,
    edit: impl Fn(Event) -> Event,
) {
    let simulation =
        Simulation::new(&SimulationConfig::new(group_size, minutes, 5)).expect("a simulation");
    let file = std::io::BufWriter::new(std::fs::File::create(path).expect("create"));
    let mut writer = SessionWriter::new(file, &McapOptions::default(), info, true).expect("writer");
    for event in simulation.events() {
        writer.write_event(&edit(event)).expect("write");
    }
    writer.finish().expect("finish");
}

fn roster(size: usize) -> Vec<String> {
    (0..size).map(|i| format!("p{i}")).collect()
}

fn session(id: &str, participants: Vec<String>) -> SessionInfo {
    SessionInfo {
        session_id: id.to_owned(),
        participants,
        task: None,
        site: None,
    }
}

fn inspect_json(file: &Path) -> serde_json::Value {
    let output = run(["inspect".as_ref(), "--json".as_ref(), file.as_os_str()]);
    serde_json::from_slice(&output.stdout).expect("one JSON report")
}

// ---------------------------------------------------------------------------------------------
// Item 7: the roster limit.

#[test]
fn a_roster_of_more_than_32_is_a_fatal_bad_roster_naming_the_file_and_the_size() {
    let dir = tempfile::tempdir().unwrap();
    let big = dir.path().join("big.mcap");
    // A dyad's 15 s of messages under a roster of 33.
    write_recording(&big, 2, 0.25, &session("big", roster(33)), |e| e);

    let report = inspect_json(&big);
    let diagnostics = report["diagnostics"].as_array().expect("diagnostics");
    assert_eq!(diagnostics.len(), 1, "{diagnostics:?}");
    assert_eq!(diagnostics[0]["kind"], "bad_roster");
    assert_eq!(diagnostics[0]["severity"], "fatal");
    let first = &diagnostics[0]["first"];
    assert_eq!(first["file"], big.display().to_string());
    let detail = first["detail"].as_str().expect("detail");
    assert!(
        detail.contains("33") && detail.contains("2 to 32"),
        "{detail}"
    );

    // With a good session beside it (a batch whose every input is left out writes nothing).
    let good = dir.path().join("good.mcap");
    std::fs::copy(fixture("dyad.mcap"), &good).unwrap();
    let out = dir.path().join("dataset");
    let output = run([
        "convert".as_ref(),
        big.as_os_str(),
        good.as_os_str(),
        "-o".as_ref(),
        out.as_os_str(),
    ]);
    assert_eq!(exit_code(&output), 3, "{}", stderr(&output));
    let manifest = read_json(&out.join("manifest.json"));
    // Named relative to the input root, by default the folder holding both inputs.
    assert_eq!(manifest["inputs"][0]["path"], "big.mcap");
    assert_eq!(
        manifest["inputs"][0]["diagnostics"][0]["first"]["file"],
        "big.mcap"
    );
    assert_eq!(manifest["inputs"][0]["status"], "skipped");
    assert_eq!(manifest["inputs"][1]["status"], "converted");
    let reason = manifest["inputs"][0]["skip_reason"].as_str().unwrap();
    assert!(
        reason.contains("bad_roster") && reason.contains("33"),
        "{reason}"
    );
}

#[test]
fn a_roster_of_32_converts_with_32_nodes_and_992_edges_per_decision() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("wide.mcap");
    write_recording(&file, 2, 0.25, &session("wide", roster(32)), |e| e);
    let out = dir.path().join("dataset");
    let output = run([
        "convert".as_ref(),
        file.as_os_str(),
        "-o".as_ref(),
        out.as_os_str(),
    ]);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    let graphs = read_table(&out.join("graphs.parquet")).num_rows();
    assert!(graphs > 0);
    assert_eq!(
        read_table(&out.join("nodes.parquet")).num_rows(),
        graphs * 32
    );
    assert_eq!(
        read_table(&out.join("edges.parquet")).num_rows(),
        graphs * 32 * 31
    );
}

// ---------------------------------------------------------------------------------------------
// Item 15: every option's range is checked by the parser (exit 2), and stated.

#[test]
fn out_of_range_options_are_usage_errors_that_state_the_range() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("none.mcap");
    let missing = missing.to_str().unwrap();
    let out = dir.path().join("out");
    let out = out.to_str().unwrap();
    // (arguments, text the error must contain)
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec!["convert", missing, "-o", out, "--jobs", "0"],
            "1..=256",
        ),
        (
            vec!["convert", missing, "-o", out, "--jobs", "100000"],
            "1..=256",
        ),
        (
            vec!["convert", missing, "-o", out, "--frame-rate", "0"],
            "0.1 to 100",
        ),
        (
            vec!["convert", missing, "-o", out, "--frame-rate", "NaN"],
            "finite",
        ),
        (
            vec!["convert", missing, "-o", out, "--frame-rate", "1e9"],
            "0.1 to 100",
        ),
        (
            vec!["convert", missing, "-o", out, "--head-pose-staleness=-1"],
            "0 to 60",
        ),
        (
            vec!["convert", missing, "-o", out, "--min-pause", "1e9"],
            "0 to 60",
        ),
        (
            vec!["convert", missing, "-o", out, "--pitch-threshold", "inf"],
            "finite",
        ),
        (vec!["convert", missing], "--out"),
        (vec!["annotate", out, "--pitch-threshold", "NaN"], "finite"),
        (
            vec!["simulate", "-o", out, "--minutes=-1"],
            "more than 0 and at most 1440",
        ),
        (
            vec!["simulate", "-o", out, "--topic-minutes", "0"],
            "more than 0 and at most 1440",
        ),
        (vec!["simulate", "-o", out, "--groups", "0"], "2..=12"),
        (vec!["simulate", "-o", out, "--groups", "2,13"], "2..=12"),
        (vec!["simulate", "--groups", "2"], "--out"),
        (vec!["audio", missing, "--f0-max", "2500"], "40 to 2000 Hz"),
        (
            vec!["audio", missing, "--f0-min", "300", "--f0-max", "200"],
            "must be below --f0-max",
        ),
        (
            vec![
                "split", out, "--scheme", "kfold", "--seed", "1", "--folds", "1",
            ],
            "2..",
        ),
        (
            vec![
                "split", out, "--scheme", "paper", "--seed", "1", "--folds", "3",
            ],
            "does not apply",
        ),
        (
            vec!["replay", missing, "--follow", "--map", "rig.toml"],
            "'--follow' cannot be used with '--map",
        ),
    ];
    for (args, expected) in cases {
        let output = run(&args);
        assert_eq!(exit_code(&output), 2, "tgm {args:?}: {}", stderr(&output));
        assert!(
            stderr(&output).contains(expected),
            "tgm {args:?} should say {expected:?}: {}",
            stderr(&output)
        );
    }
    assert!(!Path::new(out).exists(), "a usage error writes nothing");
}

#[test]
fn help_states_each_range() {
    let convert = stdout(&run(["convert", "--help"]));
    for range in ["1 to 256", "0.1 to 100", "0 to 60", "any finite number"] {
        assert!(convert.contains(range), "convert --help lacks {range:?}");
    }
    let simulate = stdout(&run(["simulate", "--help"]));
    for range in ["2 to 12", "at most 1440"] {
        assert!(simulate.contains(range), "simulate --help lacks {range:?}");
    }
    assert!(stdout(&run(["split", "--help"])).contains("at least 2"));
    assert!(stdout(&run(["annotate", "--help"])).contains("any finite number"));
    let audio = stdout(&run(["audio", "--help"]));
    for range in ["from 20 to 1000", "from 40 to 2000"] {
        assert!(audio.contains(range), "audio --help lacks {range:?}");
    }
}

// ---------------------------------------------------------------------------------------------
// Item 16: logs.

fn broken(name: &str) -> PathBuf {
    fixture(&format!("broken/{name}.mcap"))
}

/// `tgm convert` of a batch with `--jobs`, stderr piped (not a terminal).
fn convert_batch(files: &[PathBuf], out: &Path, jobs: &str) -> std::process::Output {
    let mut command = tgm();
    command.arg("convert").args(files).arg("-o").arg(out);
    command.args(["--force", "--jobs", jobs]);
    command.output().expect("tgm runs")
}

#[test]
fn warnings_print_once_each_in_input_order_without_colour_and_with_seconds() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("dataset");
    // Given out of order: the log follows the sorted inputs, not the command line or the workers.
    let files = [
        broken("unknown_participant"),
        broken("nan_energy"),
        broken("no_session"),
        broken("extra_topic"),
    ];
    let output = convert_batch(&files, &out, "4");
    assert_eq!(exit_code(&output), 3, "{}", stderr(&output));
    let log = stderr(&output);
    assert!(!log.contains('\u{1b}'), "colour escapes in a pipe: {log:?}");

    // Each diagnostic kind once (one line), nothing else names it.
    for kind in [
        "unknown_participant",
        "non_finite_number",
        "missing_session_metadata",
        "unknown_schema",
        "suspicious_schema",
    ] {
        let lines: Vec<&str> = log.lines().filter(|l| l.contains(kind)).collect();
        assert_eq!(lines.len(), 1, "{kind}: {lines:#?}");
    }
    // Input order (sorted by path): extra_topic, nan_energy, no_session, unknown_participant.
    let position = |text: &str| log.find(text).unwrap_or_else(|| panic!("{text}: {log}"));
    assert!(position("extra_topic.mcap") < position("nan_energy.mcap"));
    assert!(position("nan_energy.mcap") < position("no_session.mcap"));
    assert!(position("no_session.mcap") < position("unknown_participant.mcap"));
    assert!(
        log.contains("no_session.mcap: left out of the dataset"),
        "{log}"
    );

    // fixtures/README.md: the first NaN energy is p0's frame at 4.00 s, the first unknown
    // participant's frame at 5.00 s, both from the session's first message.
    let line = |kind: &str| log.lines().find(|l| l.contains(kind)).unwrap();
    assert!(
        line("non_finite_number").contains("x3, first on topic /audio/features at log time ")
            && line("non_finite_number").contains(" ns (4.000 s after the session start)"),
        "{}",
        line("non_finite_number")
    );
    assert!(
        line("unknown_participant").contains("x100, first on topic /audio/features")
            && line("unknown_participant").contains("(5.000 s after the session start)"),
        "{}",
        line("unknown_participant")
    );

    // The same log whatever the number of jobs.
    let again = convert_batch(&files, &out, "1");
    assert_eq!(stderr(&again), log);
}

#[test]
fn no_color_and_a_log_line_never_carry_escapes() {
    // NO_COLOR set: no escapes whatever stderr is.
    let dir = tempfile::tempdir().unwrap();
    let output = tgm()
        .env("NO_COLOR", "1")
        .arg("convert")
        .arg(broken("nan_energy"))
        .arg("-o")
        .arg(dir.path().join("dataset"))
        .output()
        .unwrap();
    assert_eq!(exit_code(&output), 3, "{}", stderr(&output));
    assert!(stderr(&output).contains("non_finite_number"));
    assert!(!stderr(&output).contains('\u{1b}'));
}

#[test]
fn control_characters_from_a_recording_or_a_file_name_are_escaped() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("evil\nname.mcap");
    let participants = vec!["p0".to_owned(), "p\u{1b}[31m1".to_owned()];
    write_recording(
        &file,
        2,
        0.25,
        &session("s1\nWARN forged line", participants),
        |mut event| {
            if let EventKind::Topic { question, .. } = &mut event.kind {
                *question = "what\r\u{1b}[2Kabout".to_owned();
            }
            event
        },
    );
    let raw = ["\nWARN forged", "\u{1b}", "\r", "evil\nname"];

    let inspect = run(["inspect".as_ref(), file.as_os_str()]);
    let text = stdout(&inspect);
    assert_eq!(exit_code(&inspect), 0, "{}", stderr(&inspect));
    for bad in raw {
        assert!(!text.contains(bad), "inspect printed {bad:?}: {text}");
    }
    for escaped in [
        "evil\\nname.mcap",
        "session s1\\nWARN forged line",
        "p\\u{1b}[31m1",
        "what\\r\\u{1b}[2Kabout",
    ] {
        assert!(text.contains(escaped), "inspect lacks {escaped:?}: {text}");
    }

    let out = dir.path().join("dataset");
    let convert = run([
        "convert".as_ref(),
        file.as_os_str(),
        "-o".as_ref(),
        out.as_os_str(),
    ]);
    assert_eq!(exit_code(&convert), 0, "{}", stderr(&convert));
    let text = stdout(&convert);
    for bad in raw {
        assert!(!text.contains(bad), "convert printed {bad:?}: {text}");
    }
    assert!(
        text.contains("evil\\nname.mcap  session s1\\nWARN forged line"),
        "{text}"
    );
    // The dataset keeps the id as it is: escaping is for people, not for data.
    let manifest = read_json(&out.join("manifest.json"));
    assert_eq!(manifest["inputs"][0]["session_id"], "s1\nWARN forged line");

    // A failure message naming the file goes to the log escaped too.
    let refused = run([
        "convert".as_ref(),
        file.as_os_str(),
        "-o".as_ref(),
        out.as_os_str(),
    ]);
    assert_eq!(exit_code(&refused), 1);
    assert!(
        !stderr(&refused).contains("evil\nname"),
        "{}",
        stderr(&refused)
    );
}

// ---------------------------------------------------------------------------------------------
// Item 17: help, -o, annotate's report.

const COMMANDS: [&[&str]; 11] = [
    &[],
    &["simulate"],
    &["inspect"],
    &["convert"],
    &["merge"],
    &["annotate"],
    &["export", "legacy"],
    &["import", "legacy"],
    &["split"],
    &["stats"],
    &["audio"],
];

#[test]
fn every_help_has_examples_and_the_exit_codes_and_cites_nothing_the_user_lacks() {
    for command in COMMANDS {
        let mut args: Vec<&str> = command.to_vec();
        args.push("--help");
        let output = run(&args);
        assert_eq!(exit_code(&output), 0, "tgm {args:?}");
        let help = stdout(&output);
        assert!(help.contains("Examples:\n  tgm "), "tgm {args:?}: {help}");
        for code in [
            "Exit codes:",
            "  0  clean",
            "  3  finished with data loss",
            "  1  failed",
            "  2  usage",
        ] {
            assert!(help.contains(code), "tgm {args:?} lacks {code:?}: {help}");
        }
        for stale in ["SPEC", "min_pause", "fixtures/"] {
            assert!(
                !help.contains(stale),
                "tgm {args:?} cites {stale:?}: {help}"
            );
        }
    }
}

#[test]
fn dash_o_is_out_on_every_command_that_writes() {
    let dir = tempfile::tempdir().unwrap();
    let sims = dir.path().join("sims");
    let output = run([
        "simulate".as_ref(),
        "-o".as_ref(),
        sims.as_os_str(),
        "--groups".as_ref(),
        "2".as_ref(),
        "--minutes".as_ref(),
        "0.2".as_ref(),
    ]);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    assert!(sims.join("sim-s0-g2.mcap").is_file());
    for command in COMMANDS {
        let help = stdout(&run(command.iter().chain(&["--help"])));
        if help.contains("--out") {
            assert!(help.contains("-o, --out"), "tgm {command:?}: {help}");
        }
    }
}

/// y_who and y_what of every graph, from the Parquet file.
fn labels(dataset: &Path) -> Vec<(Option<i32>, Option<i32>)> {
    let graphs = read_table(&dataset.join("graphs.parquet"));
    let who = common::i32_column(&graphs, "y_who");
    let what = common::i32_column(&graphs, "y_what");
    who.into_iter().zip(what).collect()
}

#[test]
fn annotate_reports_how_many_labels_changed() {
    let dir = tempfile::tempdir().unwrap();
    let dataset = dir.path().join("dataset");
    let files = [
        fixture("dyad.mcap"),
        fixture("triad.mcap"),
        fixture("group4.mcap"),
    ];
    let output = convert_batch(&files, &dataset, "1");
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    let before = labels(&dataset);

    // A theta above every pitch: no pitch is high, so some `what` labels move.
    let relabel = run([
        "annotate".as_ref(),
        dataset.as_os_str(),
        "--rule".as_ref(),
        "paper-literal".as_ref(),
        "--pitch-threshold".as_ref(),
        "1e6".as_ref(),
    ]);
    assert_eq!(exit_code(&relabel), 0, "{}", stderr(&relabel));
    let after = labels(&dataset);
    assert_eq!(before.len(), after.len());
    let who = before
        .iter()
        .zip(&after)
        .filter(|(b, a)| b.0 != a.0)
        .count();
    let what = before
        .iter()
        .zip(&after)
        .filter(|(b, a)| b.1 != a.1)
        .count();
    assert!(who + what > 0, "the test needs labels that change");
    let text = stdout(&relabel);
    assert!(
        text.contains(&format!("relabelled {} decision(s)", after.len())),
        "{text}"
    );
    assert!(
        text.contains(&format!("labels changed: y_who {who}, y_what {what}")),
        "{text}"
    );

    let same = run([
        "annotate".as_ref(),
        dataset.as_os_str(),
        "--rule".as_ref(),
        "paper-literal".as_ref(),
        "--pitch-threshold".as_ref(),
        "1e6".as_ref(),
    ]);
    assert!(
        stdout(&same).contains("labels changed: y_who 0, y_what 0"),
        "{}",
        stdout(&same)
    );
}

// ---------------------------------------------------------------------------------------------
// Item 18: the demo needs no source tree.

#[test]
fn a_copied_binary_runs_the_demo_from_anywhere() {
    let dir = tempfile::tempdir().unwrap();
    let binary = dir.path().join("tgm");
    std::fs::copy(env!("CARGO_BIN_EXE_tgm"), &binary).unwrap();
    let work = dir.path().join("work");
    std::fs::create_dir(&work).unwrap();
    let output = std::process::Command::new(&binary)
        .arg("convert")
        .current_dir(&work)
        .env_remove("TGM_LOG")
        .output()
        .unwrap();
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    let manifest = read_json(&work.join("tgm-demo-dataset/manifest.json"));
    let inputs: BTreeMap<String, String> = manifest["inputs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|input| {
            (
                input["path"].as_str().unwrap().to_owned(),
                input["status"].as_str().unwrap().to_owned(),
            )
        })
        .collect();
    let expected: BTreeMap<String, String> = ["dyad", "group4", "triad"]
        .iter()
        .map(|stem| {
            // Relative to the input root, the folder the demo wrote them into.
            (format!("{stem}.mcap"), "converted".to_owned())
        })
        .collect();
    assert_eq!(
        inputs, expected,
        "the demo reads what it wrote, not the source tree"
    );
    for stem in ["dyad", "group4", "triad"] {
        let written = std::fs::read(work.join(format!("tgm-demo-recordings/{stem}.mcap"))).unwrap();
        let committed = std::fs::read(repo().join(format!("fixtures/{stem}.mcap"))).unwrap();
        assert!(
            written == committed,
            "{stem}: the demo's recording differs from the fixture"
        );
    }
}
