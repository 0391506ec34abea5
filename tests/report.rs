//! `tgm report`: the page is checked in a real browser (the system's Chromium through
//! Playwright), against figures read from the dataset's tables directly.

mod common;

use common::{
    browser, convert, exit_code, fixture, i32_column, read_json, read_table, run, stderr, stdout,
    str_column,
};
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::Path;

/// The contract's feature columns (docs/contract.md, section 4), counted by hand: 13 node
/// features and `unevenness`; 5 edge features; 2 global features and `group_unevenness`.
const FEATURE_COLUMNS: usize = 14 + 5 + 3;

/// What the browser shows of `page`, or `None` (after a skip) without a browser.
fn shown_in_browser(page: &Path, screenshot: Option<&Path>) -> Option<Value> {
    let chromium = browser()?;
    let mut command = std::process::Command::new("python3");
    command
        .arg(common::repo().join("tests/python/report_browser.py"))
        .arg(page)
        .arg(chromium);
    if let Some(screenshot) = screenshot {
        command.arg(screenshot);
    }
    let output = command.output().expect("python3 runs");
    assert!(
        output.status.success(),
        "report_browser.py failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    Some(serde_json::from_slice(&output.stdout).expect("report_browser.py prints JSON"))
}

fn report(input: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec![
        "report".into(),
        input.as_os_str().to_owned(),
        "--out".into(),
        out.as_os_str().to_owned(),
    ];
    args.extend(extra.iter().map(std::ffi::OsString::from));
    run(args)
}

/// The fixture sessions' dataset: a dyad, a triad and a group of four.
fn fixtures_dataset(dir: &Path) -> std::path::PathBuf {
    let dataset = dir.join("dataset");
    let inputs = ["dyad.mcap", "triad.mcap", "group4.mcap"].map(fixture);
    let inputs: Vec<&Path> = inputs.iter().map(|p| p.as_path()).collect();
    let output = convert(&inputs, &dataset, &[]);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    dataset
}

#[test]
fn a_dataset_report_renders_in_a_browser_with_every_session_and_feature() {
    let dir = tempfile::tempdir().unwrap();
    let dataset = fixtures_dataset(dir.path());
    let page = dir.path().join("report.html");
    let output = report(&dataset, &page, &[]);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    assert!(stdout(&output).contains("report.html"));
    let Some(shown) = shown_in_browser(&page, None) else {
        return;
    };
    assert_eq!(shown["problems"], serde_json::json!([]), "{shown}");
    assert_eq!(shown["active_elements"], 0);
    assert_eq!(
        shown["sections"],
        serde_json::json!([
            "overview",
            "group-sizes",
            "sessions",
            "features",
            "diagnostics"
        ])
    );
    assert_eq!(shown["plots"]["feature"], FEATURE_COLUMNS);
    // y_what and y_who by group size, y_what by session.
    assert_eq!(shown["plots"]["labels"], 3);
    assert_eq!(shown["rows"]["sessions"], 3);
    assert_eq!(
        shown["rows"]["groups"].as_u64(),
        Some(2 * 3),
        "two tables of 3 sizes"
    );

    // The sessions chart's bars add up, per session, to its decisions in graphs.parquet.
    let graphs = read_table(&dataset.join("graphs.parquet"));
    let mut expected: BTreeMap<String, f64> = BTreeMap::new();
    for session in str_column(&graphs, "session_id") {
        *expected.entry(session.unwrap()).or_default() += 1.0;
    }
    let mut drawn: BTreeMap<String, f64> = BTreeMap::new();
    for title in shown["bars"][2].as_array().unwrap() {
        // "session, series: value"
        let title = title.as_str().unwrap();
        let (category, value) = title.rsplit_once(": ").unwrap();
        let (session, _series) = category.rsplit_once(", ").unwrap();
        *drawn.entry(session.to_string()).or_default() += value.parse::<f64>().unwrap();
    }
    assert_eq!(drawn, expected);
}

#[test]
fn the_same_dataset_gives_the_same_page() {
    let dir = tempfile::tempdir().unwrap();
    let dataset = fixtures_dataset(dir.path());
    let (first, second) = (dir.path().join("a.html"), dir.path().join("b.html"));
    assert_eq!(exit_code(&report(&dataset, &first, &[])), 0);
    assert_eq!(exit_code(&report(&dataset, &second, &[])), 0);
    assert_eq!(
        std::fs::read(first).unwrap(),
        std::fs::read(second).unwrap()
    );
}

#[test]
fn a_hostile_file_name_shows_as_text_and_runs_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let inputs = dir.path().join("inputs");
    std::fs::create_dir(&inputs).unwrap();
    let hostile = "<img src=x onerror=alert(1)>.mcap";
    // A recording without session facts is left out, and the page lists it by its path.
    std::fs::copy(fixture("broken/no_session.mcap"), inputs.join(hostile)).unwrap();
    std::fs::copy(fixture("dyad.mcap"), inputs.join("dyad.mcap")).unwrap();
    let dataset = dir.path().join("dataset");
    let output = convert(&[&inputs], &dataset, &[]);
    assert_eq!(exit_code(&output), 3, "{}", stderr(&output));
    let page = dir.path().join("report.html");
    assert_eq!(exit_code(&report(&dataset, &page, &[])), 0);
    let html = std::fs::read_to_string(&page).unwrap();
    assert!(
        !html.contains("<img"),
        "the name reached the page unescaped"
    );
    let Some(shown) = shown_in_browser(&page, None) else {
        return;
    };
    assert_eq!(shown["problems"], serde_json::json!([]), "{shown}");
    assert_eq!(shown["active_elements"], 0);
    assert!(shown["text"].as_str().unwrap().contains(hostile), "{shown}");
}

#[test]
fn a_file_the_report_did_not_write_is_not_replaced() {
    let dir = tempfile::tempdir().unwrap();
    let dataset = fixtures_dataset(dir.path());
    let notes = dir.path().join("notes.html");
    std::fs::write(&notes, "my notes").unwrap();
    let output = report(&dataset, &notes, &[]);
    assert_eq!(exit_code(&output), 1);
    assert!(
        stderr(&output).contains("notes.html"),
        "{}",
        stderr(&output)
    );
    assert!(stderr(&output).contains("--force"), "{}", stderr(&output));
    assert_eq!(std::fs::read_to_string(&notes).unwrap(), "my notes");
    // A page it wrote is replaced; --force replaces anything.
    let page = dir.path().join("report.html");
    assert_eq!(exit_code(&report(&dataset, &page, &[])), 0);
    assert_eq!(exit_code(&report(&dataset, &page, &[])), 0);
    assert_eq!(exit_code(&report(&dataset, &notes, &["--force"])), 0);
    assert!(std::fs::read_to_string(&notes)
        .unwrap()
        .starts_with("<!DOCTYPE html>"));
    // No temporary file is left beside them.
    let mut names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|entry| entry.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, ["dataset", "notes.html", "report.html"]);
}

#[test]
fn a_folder_that_is_not_a_dataset_is_an_error_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let output = report(dir.path(), &dir.path().join("r.html"), &[]);
    assert_eq!(exit_code(&output), 1);
    assert!(
        stderr(&output).contains("neither a dataset folder"),
        "{}",
        stderr(&output)
    );
    assert!(!dir.path().join("r.html").exists());
}

/// Frames (of `frame_ns`, from `origin_ns`) whose middle falls in one of a participant's
/// speaking intervals in the simulator's ground truth.
fn truth_speaking_frames(
    truth: &Value,
    participant: &str,
    origin_ns: u64,
    frame_ns: u64,
    frames: u64,
) -> Vec<bool> {
    let intervals: Vec<(u64, u64)> = truth["intervals"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|interval| interval["participant"] == participant)
        .map(|interval| {
            (
                interval["start_ns"].as_u64().unwrap(),
                interval["end_ns"].as_u64().unwrap(),
            )
        })
        .collect();
    (0..frames)
        .map(|frame| {
            let middle = origin_ns + frame * frame_ns + frame_ns / 2;
            intervals
                .iter()
                .any(|&(start, end)| (start..end).contains(&middle))
        })
        .collect()
}

#[test]
fn a_session_report_shows_who_spoke_when_and_the_labels_the_dataset_holds() {
    for name in ["dyad", "triad", "group4"] {
        let dir = tempfile::tempdir().unwrap();
        let recording = fixture(&format!("{name}.mcap"));
        let page = dir.path().join("session.html");
        let output = report(&recording, &page, &[]);
        assert_eq!(exit_code(&output), 0, "{name}: {}", stderr(&output));
        let Some(shown) = shown_in_browser(&page, None) else {
            return;
        };
        assert_eq!(shown["problems"], serde_json::json!([]), "{name}: {shown}");
        assert_eq!(shown["active_elements"], 0);
        assert_eq!(
            shown["sections"],
            serde_json::json!([
                "overview",
                "timeline",
                "speech-share",
                "decisions",
                "diagnostics"
            ])
        );
        assert_eq!(shown["plots"]["timeline"], 1);
        assert_eq!(shown["plots"]["share"], 1);

        // The timeline against the simulator's ground truth, frame by frame: the recording's
        // speaking flags come from a simulated voice-activity detector (onsets late, a hangover
        // after speech) and a frame counts as speaking by majority, so they agree on most
        // frames, not all (measured: 91-100 % per person, 96-97 % pooled).
        let truth = read_json(&fixture(&format!("{name}.truth.json")));
        let origin: u64 = shown["timeline_clock"][0]
            .as_str()
            .unwrap()
            .parse()
            .unwrap();
        let frame_ns: u64 = shown["timeline_clock"][1]
            .as_str()
            .unwrap()
            .parse()
            .unwrap();
        assert_eq!(frame_ns, 100_000_000, "the contract's default 10 Hz grid");
        let participants = truth["participants"].as_array().unwrap();
        let rows = shown["speaking_frames"].as_array().unwrap();
        assert_eq!(
            rows.len(),
            participants.len(),
            "one timeline row per person"
        );
        let (mut agree, mut frames_total, mut truth_speech, mut both) = (0, 0, 0, 0);
        for (participant, row) in participants.iter().zip(rows) {
            let mut drawn = std::collections::BTreeSet::new();
            for stretch in row.as_array().unwrap() {
                let (start, end) = stretch.as_str().unwrap().split_once('-').unwrap();
                drawn.extend(start.parse::<u64>().unwrap()..end.parse::<u64>().unwrap());
            }
            // Fixtures are a minute long: 600 frames.
            let truth_frames =
                truth_speaking_frames(&truth, participant.as_str().unwrap(), origin, frame_ns, 600);
            for (frame, &speaks) in truth_frames.iter().enumerate() {
                let shown_speaking = drawn.contains(&(frame as u64));
                agree += usize::from(shown_speaking == speaks);
                truth_speech += usize::from(speaks);
                both += usize::from(speaks && shown_speaking);
                frames_total += 1;
            }
        }
        let agreement = agree as f64 / frames_total as f64;
        let recall = both as f64 / truth_speech as f64;
        assert!(agreement >= 0.9, "{name}: frames agree {agreement:.3}");
        assert!(recall >= 0.9, "{name}: speech found {recall:.3}");

        // Each decision's label is the one a dataset of this session alone holds (theta the
        // session's own mean pitch in both).
        let dataset = dir.path().join("dataset");
        let output = convert(&[&recording], &dataset, &[]);
        assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
        let graphs = read_table(&dataset.join("graphs.parquet"));
        let expected: Vec<Value> = i32_column(&graphs, "y_who")
            .into_iter()
            .zip(i32_column(&graphs, "y_what"))
            .map(|(who, what)| {
                serde_json::json!([
                    who.unwrap().to_string(),
                    what.map_or(String::new(), |what| what.to_string())
                ])
            })
            .collect();
        assert_eq!(shown["decision_labels"], Value::Array(expected), "{name}");
    }
}

#[test]
fn a_session_without_decisions_says_so() {
    let dir = tempfile::tempdir().unwrap();
    // A 1.2-second dyad in which nobody speaks: no speech-derived decision point.
    let output = run([
        "simulate",
        "--out",
        dir.path().to_str().unwrap(),
        "--groups",
        "2",
        "--minutes",
        "0.02",
        "-q",
    ]);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    let recording = dir.path().join("sim-s0-g2.mcap");
    let page = dir.path().join("session.html");
    let output = report(&recording, &page, &["--decision-points", "speech"]);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    let Some(shown) = shown_in_browser(&page, None) else {
        return;
    };
    assert_eq!(shown["problems"], serde_json::json!([]), "{shown}");
    assert_eq!(shown["rows"]["decisions"], 0);
    let notes = shown["empty_notes"].as_array().unwrap();
    assert!(
        notes
            .iter()
            .any(|note| note.as_str().unwrap().contains("No decision")),
        "{shown}"
    );
}

#[test]
fn a_damaged_recording_is_drawn_and_its_loss_reported() {
    let dir = tempfile::tempdir().unwrap();
    let page = dir.path().join("session.html");
    let output = report(&fixture("broken/bad_crc.mcap"), &page, &[]);
    assert_eq!(exit_code(&output), 3, "{}", stderr(&output));
    let log = stderr(&output);
    assert!(
        log.contains("bad_crc.mcap: bad_chunk_crc at log time"),
        "{log}"
    );
    let html = std::fs::read_to_string(&page).unwrap();
    let diagnostics = &html[html.find(r#"<section id="diagnostics">"#).unwrap()..];
    assert!(diagnostics.contains("bad_chunk_crc"), "{diagnostics}");
}
