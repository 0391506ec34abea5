//! `tgm replay`, driven through the binary: its `tgm-replay/1` lines against the dataset that
//! `tgm convert` writes for the same file (read back from Parquet, not through the replay's
//! code), for a finished recording, one on stdin, and one written in real time by another
//! process (Python's `mcap` writer) while `tgm replay --follow` reads it, with the latency of
//! each decision's line.

mod common;

use common::*;
use serde_json::Value;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// A JSON number or null as the dataset's nullable float.
fn float(value: &Value) -> Option<f64> {
    value.as_f64()
}

fn lines(text: &str) -> Vec<Value> {
    text.lines()
        .map(|line| serde_json::from_str(line).unwrap_or_else(|e| panic!("{e}: {line}")))
        .collect()
}

fn of_kind<'a>(lines: &'a [Value], kind: &str) -> Vec<&'a Value> {
    lines.iter().filter(|line| line["kind"] == kind).collect()
}

/// Converts `file` into a dataset in `dir` (with `extra` options); returns the dataset folder.
fn dataset_of(file: &Path, dir: &Path, extra: &[&str]) -> PathBuf {
    let out = dir.join("dataset");
    let output = convert(&[file], &out, extra);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    out
}

fn theta_of(dataset: &Path) -> f64 {
    read_json(&dataset.join("manifest.json"))["labels"]["theta"]
        .as_f64()
        .expect("a theta")
}

/// Every decision and action line of a replay equals the dataset's rows: the decision's columns,
/// each node's and edge's features, the logged action, the labels.
fn assert_lines_match_dataset(lines: &[Value], dataset: &Path) {
    for line in lines {
        assert_eq!(line["format"], "tgm-replay/1", "{line}");
    }
    let graphs = read_table(&dataset.join("graphs.parquet"));
    let nodes = read_table(&dataset.join("nodes.parquet"));
    let edges = read_table(&dataset.join("edges.parquet"));
    let decisions = of_kind(lines, "decision");
    let actions = of_kind(lines, "action");
    let rows = graphs.num_rows();
    assert!(rows > 0);
    assert_eq!(decisions.len(), rows, "one decision line per graph");
    assert_eq!(actions.len(), rows, "one action line per graph");
    let column = |name| i64_column(&graphs, name);
    let small = |name| i32_column(&graphs, name);
    let (index, log_time) = (small("decision_index"), column("log_time"));
    let (turn_frames, topic_index) = (small("turn_frames"), small("topic_index"));
    let (reason, robot_what) = (
        str_column(&graphs, "reason"),
        str_column(&graphs, "robot_what"),
    );
    let (y_who, y_what, robot_who) = (small("y_who"), small("y_what"), small("robot_who"));
    for row in 0..rows {
        let decision = decisions[row];
        let action = actions[row];
        assert_eq!(
            decision["decision_index"].as_i64(),
            index[row].map(i64::from)
        );
        assert_eq!(decision["log_time"].as_i64(), log_time[row]);
        assert_eq!(
            decision["turn_frames"].as_i64(),
            turn_frames[row].map(i64::from)
        );
        assert_eq!(
            decision["topic_index"].as_i64(),
            topic_index[row].map(i64::from)
        );
        assert_eq!(decision["reason"].as_str(), reason[row].as_deref());
        assert_eq!(action["decision_index"], decision["decision_index"]);
        assert_eq!(action["robot_who"].as_i64(), robot_who[row].map(i64::from));
        assert_eq!(action["robot_what"].as_str(), robot_what[row].as_deref());
        assert_eq!(
            action["labels"]["y_who"].as_i64(),
            y_who[row].map(i64::from)
        );
        assert_eq!(
            action["labels"]["y_what"].as_i64(),
            y_what[row].map(i64::from)
        );
        // Before the action is known, the heuristic's `who` is already the label's; its `what`
        // too, except at a topic question, which has none.
        assert_eq!(decision["heuristic"]["who"], action["labels"]["y_who"]);
        if robot_what[row].as_deref() != Some("topic") {
            assert_eq!(decision["heuristic"]["what"], action["labels"]["y_what"]);
        }
    }
    let flat_nodes: Vec<&Value> = decisions
        .iter()
        .flat_map(|decision| decision["nodes"].as_array().expect("nodes"))
        .collect();
    assert_eq!(flat_nodes.len(), nodes.num_rows());
    let ids = str_column(&nodes, "participant_id");
    for name in NODE_COLUMNS {
        let values = f64_column(&nodes, name);
        for (row, node) in flat_nodes.iter().enumerate() {
            assert_eq!(float(&node[name]), values[row], "node row {row} {name}");
            assert_eq!(node["participant_id"].as_str(), ids[row].as_deref());
        }
    }
    let flat_edges: Vec<&Value> = decisions
        .iter()
        .flat_map(|decision| decision["edges"].as_array().expect("edges"))
        .collect();
    assert_eq!(flat_edges.len(), edges.num_rows());
    let (sources, targets) = (i32_column(&edges, "source"), i32_column(&edges, "target"));
    for (row, edge) in flat_edges.iter().enumerate() {
        assert_eq!(edge["source"].as_i64(), sources[row].map(i64::from));
        assert_eq!(edge["target"].as_i64(), targets[row].map(i64::from));
    }
    for name in EDGE_COLUMNS {
        let values = f64_column(&edges, name);
        for (row, edge) in flat_edges.iter().enumerate() {
            assert_eq!(float(&edge[name]), values[row], "edge row {row} {name}");
        }
    }
    for name in ["gaze_change_share", "group_balance", "group_unevenness"] {
        let values = f64_column(&graphs, name);
        for (row, decision) in decisions.iter().enumerate() {
            assert_eq!(float(&decision["global"][name]), values[row], "{name}");
        }
    }
}

#[test]
fn a_finished_recording_replays_every_decision_of_its_dataset() {
    let dir = tempfile::tempdir().expect("tempdir");
    let file = fixture("triad.mcap");
    let dataset = dataset_of(&file, dir.path(), &[]);
    let theta = theta_of(&dataset).to_string();
    let output = run([
        "replay".as_ref(),
        file.as_os_str(),
        "--json".as_ref(),
        "--pitch-threshold".as_ref(),
        theta.as_ref(),
    ]);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    let replayed = lines(&stdout(&output));
    assert_eq!(replayed[0]["kind"], "session");
    assert_eq!(replayed[0]["session_id"], "sim-s2-g3");
    assert_eq!(replayed[0]["theta_source"], "given");
    assert_lines_match_dataset(&replayed, &dataset);
    // Each action line comes after its decision's, and before the next decision's.
    let order: Vec<(&str, i64)> = replayed
        .iter()
        .filter(|line| line["kind"] == "decision" || line["kind"] == "action")
        .map(|line| {
            (
                line["kind"].as_str().expect("kind"),
                line["decision_index"].as_i64().expect("index"),
            )
        })
        .collect();
    for (position, pair) in order.chunks(2).enumerate() {
        assert_eq!(
            pair,
            [("decision", position as i64), ("action", position as i64)]
        );
    }
    let end = replayed.last().expect("an end line");
    assert_eq!(
        (end["kind"].as_str(), end["outcome"].as_str()),
        (Some("end"), Some("clean"))
    );
    // Without a theta, the running mean over the node rows ends at the dataset's theta.
    let output = run(["replay".as_ref(), file.as_os_str(), "--json".as_ref()]);
    let replayed = lines(&stdout(&output));
    let end = replayed.last().expect("an end line");
    assert_eq!(end["theta"].as_f64(), Some(theta_of(&dataset)));
}

/// The decision and action lines of a replay, without the lines that name the file.
fn decisions_and_actions(lines: &[Value]) -> Vec<Value> {
    lines
        .iter()
        .filter(|line| line["kind"] == "decision" || line["kind"] == "action")
        .cloned()
        .collect()
}

#[test]
fn a_stream_on_stdin_replays_like_the_file() {
    // The file goes through the chunk index; stdin through the stream watermark, which must
    // order its events the same.
    let file = fixture("dyad.mcap");
    let from_file = run(["replay".as_ref(), file.as_os_str(), "--json".as_ref()]);
    let mut child = tgm()
        .args(["replay", "-", "--json"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("tgm runs");
    let bytes = std::fs::read(&file).expect("fixture");
    child
        .stdin
        .take()
        .expect("stdin")
        .write_all(&bytes)
        .expect("write");
    let from_stdin = child.wait_with_output().expect("tgm ends");
    assert_eq!(exit_code(&from_stdin), 0, "{}", stderr(&from_stdin));
    let (file_lines, stdin_lines) = (lines(&stdout(&from_file)), lines(&stdout(&from_stdin)));
    assert!(!decisions_and_actions(&file_lines).is_empty());
    assert_eq!(
        decisions_and_actions(&stdin_lines),
        decisions_and_actions(&file_lines)
    );
    assert_eq!(stdin_lines[0]["file"], "stdin");
}

#[test]
fn a_record_the_writer_has_not_finished_is_waited_for_not_reported() {
    // The writer stops in the middle of the file (inside a record) for 600 ms, then writes the
    // rest: no `truncated`, and the decisions of the whole file.
    let dir = tempfile::tempdir().expect("tempdir");
    let file = fixture("dyad.mcap");
    let bytes = std::fs::read(&file).expect("fixture");
    let growing = dir.path().join("growing.mcap");
    let cut = bytes.len() / 2 + 3;
    std::fs::write(&growing, &bytes[..cut]).expect("write");
    let child = tgm()
        .arg("replay")
        .arg(&growing)
        .args(["--follow", "--json", "--idle-timeout", "5"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("tgm runs");
    std::thread::sleep(Duration::from_millis(600));
    std::fs::OpenOptions::new()
        .append(true)
        .open(&growing)
        .expect("open")
        .write_all(&bytes[cut..])
        .expect("append");
    let followed = child.wait_with_output().expect("tgm ends");
    assert_eq!(exit_code(&followed), 0, "{}", stderr(&followed));
    let from_file = run(["replay".as_ref(), file.as_os_str(), "--json".as_ref()]);
    let followed_lines = lines(&stdout(&followed));
    assert_eq!(
        decisions_and_actions(&followed_lines),
        decisions_and_actions(&lines(&stdout(&from_file)))
    );
    let end = followed_lines.last().expect("an end line");
    assert_eq!(end["diagnostics"], serde_json::json!([]));
}

#[test]
fn a_followed_file_that_stops_growing_ends_after_the_idle_timeout_as_truncated() {
    let dir = tempfile::tempdir().expect("tempdir");
    let bytes = std::fs::read(fixture("dyad.mcap")).expect("fixture");
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2 + 3]).expect("write");
    let started = Instant::now();
    let output = run([
        "replay".as_ref(),
        cut.as_os_str(),
        "--follow".as_ref(),
        "--json".as_ref(),
        "--idle-timeout".as_ref(),
        "0.5".as_ref(),
    ]);
    assert!(started.elapsed() >= Duration::from_millis(500));
    // As a batch sees the same cut file: the data loss exit code, the cut named.
    assert_eq!(exit_code(&output), 3, "{}", stderr(&output));
    let replayed = lines(&stdout(&output));
    let end = replayed.last().expect("an end line");
    assert_eq!(end["outcome"], "data_loss");
    assert_eq!(end["diagnostics"][0]["kind"], "truncated");
    assert!(stderr(&output).contains("truncated"), "{}", stderr(&output));
}

/// A line of `tgm replay --follow` and the wall-clock time it was read, in Unix seconds.
type Timed = (f64, Value);

fn unix_now() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .expect("after 1970")
        .as_secs_f64()
}

/// Python writes `source` to `destination` in real time (`layout`: `unchunked` or a chunk size),
/// while `tgm replay --follow` reads it. Returns the writer's `(wall_start, log_start)` and the
/// replay's lines with the time each was read.
fn follow_while_written(
    source: &Path,
    destination: &Path,
    layout: &str,
    theta: &str,
) -> ((f64, i64), Vec<Timed>) {
    let mut writer = Command::new("python3")
        .arg(repo().join("tests/python/live_writer.py"))
        .arg(source)
        .arg(destination)
        .args([layout, "60"])
        .stdout(Stdio::piped())
        .spawn()
        .expect("python3 runs");
    let mut replay = tgm()
        .arg("replay")
        .arg(destination)
        .args(["--follow", "--json", "--speed", "1", "--idle-timeout", "10"])
        .args(["--pitch-threshold", theta])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("tgm runs");
    let mut timed = Vec::new();
    for line in BufReader::new(replay.stdout.take().expect("stdout")).lines() {
        let line = line.expect("a line");
        let read_at = unix_now();
        timed.push((read_at, serde_json::from_str(&line).expect("JSON")));
    }
    let status = replay.wait().expect("tgm ends");
    let mut start = String::new();
    BufReader::new(writer.stdout.take().expect("stdout"))
        .read_line(&mut start)
        .expect("the writer's start line");
    assert!(writer.wait().expect("python ends").success());
    assert_eq!(
        status.code(),
        Some(0),
        "tgm replay --follow on a {layout} file"
    );
    let start: Value = serde_json::from_str(&start).expect("JSON");
    let wall_start = start["wall_start"].as_f64().expect("wall_start");
    let log_start = start["log_start"].as_i64().expect("log_start");
    ((wall_start, log_start), timed)
}

/// Median and worst, in milliseconds.
fn median_and_worst(mut values: Vec<f64>) -> (f64, f64) {
    values.sort_by(f64::total_cmp);
    let middle = values.len() / 2;
    let median = if values.len().is_multiple_of(2) {
        (values[middle - 1] + values[middle]) / 2.0
    } else {
        values[middle]
    };
    (median, *values.last().expect("values"))
}

#[test]
fn following_a_recording_while_python_writes_it_prints_the_decisions_of_the_finished_file() {
    if !python_with(&["mcap"]) {
        return;
    }
    let dir = tempfile::tempdir().expect("tempdir");
    let source = fixture("triad.mcap");
    // The theta the finished file will have (it holds the same messages as the fixture), given
    // so that the labels printed live are final.
    let theta = theta_of(&dataset_of(&source, &dir.path().join("fixture"), &[])).to_string();
    // Both layouts at once, each a minute of real time: message records one by one, and chunks
    // of 2 KiB (about 60 ms of a triad's messages).
    let layouts = ["unchunked", "2048"];
    let runs: Vec<_> = std::thread::scope(|scope| {
        let handles: Vec<_> = layouts
            .iter()
            .map(|layout| {
                let destination = dir.path().join(format!("live-{layout}.mcap"));
                let (source, theta) = (&source, &theta);
                scope.spawn(move || {
                    let followed = follow_while_written(source, &destination, layout, theta);
                    (destination, followed)
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|handle| handle.join().expect("a run"))
            .collect()
    });
    let mut all_latencies = Vec::new();
    for (layout, (destination, ((wall_start, log_start), timed))) in layouts.iter().zip(runs) {
        let replayed: Vec<Value> = timed.iter().map(|(_, line)| line.clone()).collect();
        let finished = dataset_of(
            &destination,
            &dir.path().join(format!("finished-{layout}")),
            &["--pitch-threshold", &theta],
        );
        assert_lines_match_dataset(&replayed, &finished);
        let end = replayed.last().expect("an end line");
        assert_eq!(end["outcome"], "clean", "{layout}: {end}");
        // Latency: from the moment the writer wrote the decision's message (its log time, on
        // the writer's clock) to the moment its line was read here.
        let latencies: Vec<f64> = timed
            .iter()
            .filter(|(_, line)| line["kind"] == "decision")
            .map(|(read_at, line)| {
                let log_time = line["log_time"].as_i64().expect("log time");
                let due = wall_start + (log_time - log_start) as f64 / 1e9;
                (read_at - due) * 1e3
            })
            .collect();
        let (median, worst) = median_and_worst(latencies.clone());
        eprintln!(
            "latency {layout}: {} decisions, median {median:.0} ms, worst {worst:.0} ms",
            latencies.len()
        );
        all_latencies.extend(latencies);
    }
    let (median, worst) = median_and_worst(all_latencies.clone());
    eprintln!(
        "latency both layouts: {} decisions, median {median:.0} ms, worst {worst:.0} ms",
        all_latencies.len()
    );
    // A replay that held its lines back to the end would be tens of seconds late; a frame is
    // 100 ms. The bound is loose so that a loaded machine does not fail it: the figures above
    // are the measurement.
    assert!(worst < 2_000.0, "a decision line came {worst:.0} ms late");
}

/// The bundled dyad rewritten with a second `tgm.session` record halfway through its messages,
/// naming another roster.
fn with_a_second_session_record(path: &Path) {
    let bytes = std::fs::read(fixture("dyad.mcap")).expect("fixture");
    let summary = mcap::Summary::read(&bytes)
        .expect("summary")
        .expect("the fixture has a summary");
    let first = mcap::read::metadata(&bytes, &summary.metadata_indexes[0]).expect("metadata");
    let mut second = first.clone();
    second
        .metadata
        .insert("participants".into(), "someone,else".into());
    let messages: Vec<_> = mcap::MessageStream::new(&bytes)
        .expect("readable")
        .map(|message| message.expect("message"))
        .collect();
    let file = std::io::BufWriter::new(std::fs::File::create(path).expect("create"));
    let mut writer = mcap::Writer::new(file).expect("writer");
    writer.write_metadata(&first).expect("metadata");
    for (index, message) in messages.iter().enumerate() {
        if index == messages.len() / 2 {
            writer.write_metadata(&second).expect("metadata");
        }
        writer.write(message).expect("message");
    }
    writer.finish().expect("finish");
}

/// Two `tgm.session` records that disagree leave the roster in doubt: `bad_roster`, whether the
/// replay reads the finished file (its index lists both) or follows it as it is written (only the
/// first is there when it starts). Followed, it ran clean, exit 0.
#[test]
fn a_later_session_record_that_disagrees_is_reported_when_followed_too() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("two.mcap");
    with_a_second_session_record(&path);
    let finished = run(["replay".as_ref(), path.as_os_str(), "--json".as_ref()]);
    let followed = run([
        "replay".as_ref(),
        path.as_os_str(),
        "--follow".as_ref(),
        "--json".as_ref(),
        "--idle-timeout".as_ref(),
        "0.5".as_ref(),
    ]);
    for output in [finished, followed] {
        assert_eq!(exit_code(&output), 3, "{}", stderr(&output));
        let replayed = lines(&stdout(&output));
        let end = replayed.last().expect("an end line");
        let kinds: Vec<&Value> = (end["diagnostics"].as_array().unwrap().iter())
            .map(|diagnostic| &diagnostic["kind"])
            .collect();
        assert!(kinds.contains(&&Value::from("bad_roster")), "{end}");
    }
}

/// The spool of `tgm replay -` goes when the replay is stopped by a signal (Ctrl-C, `kill`), not
/// only at its end; one a replay killed outright left (its process gone) goes at the next
/// replay of stdin, and another live replay's stays.
#[test]
fn the_stdin_spool_is_removed_when_a_signal_stops_the_replay() {
    use tgm::process::host_name;
    let dir = tempfile::tempdir().expect("tempdir");
    let spools = |pid: u32| -> Vec<PathBuf> {
        std::fs::read_dir(dir.path())
            .unwrap()
            .map(|entry| entry.unwrap().path())
            .filter(|path| {
                let name = path.file_name().unwrap().to_string_lossy().into_owned();
                name.starts_with(&format!("tgm-replay-stdin-{}-{pid}-", host_name()))
            })
            .collect()
    };
    let bytes = std::fs::read(fixture("dyad.mcap")).expect("fixture");
    let mut child = tgm()
        .env("TMPDIR", dir.path())
        .args(["replay", "-"])
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("tgm runs");
    let mut stdin = child.stdin.take().expect("stdin");
    stdin.write_all(&bytes[..bytes.len() / 2]).expect("written");
    let started = Instant::now();
    while spools(child.id()).is_empty() && started.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert_eq!(spools(child.id()).len(), 1, "the replay spools stdin");
    // SAFETY: a signal to the child this test started.
    unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
    let status = child.wait().expect("tgm ends");
    drop(stdin);
    use std::os::unix::process::ExitStatusExt;
    assert_eq!(status.signal(), Some(libc::SIGTERM));
    assert!(spools(child.id()).is_empty(), "the spool is removed");

    let mut gone = Command::new("true").spawn().expect("true runs");
    gone.wait().expect("true ends");
    let stale = dir.path().join(format!(
        "tgm-replay-stdin-{}-{}-1.mcap",
        host_name(),
        gone.id()
    ));
    let live = dir.path().join(format!(
        "tgm-replay-stdin-{}-{}-1.mcap",
        host_name(),
        std::process::id()
    ));
    std::fs::write(&stale, b"left").unwrap();
    std::fs::write(&live, b"another's").unwrap();
    let output = tgm()
        .env("TMPDIR", dir.path())
        .args(["replay", "-"])
        .stdin(std::fs::File::open(fixture("dyad.mcap")).unwrap())
        .output()
        .expect("tgm runs");
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    assert!(!stale.exists() && live.exists());
}

/// A finished file whose writer wrote one channel half a second behind the others (so its
/// messages lag in file order) is read by its index when followed, as when not: following it
/// by the stream watermark took the lagging channel's messages for out of order.
#[test]
fn following_a_finished_file_reads_it_by_its_index() {
    let dir = tempfile::tempdir().expect("tempdir");
    let bytes = std::fs::read(fixture("dyad.mcap")).expect("fixture");
    let mut messages: Vec<_> = mcap::MessageStream::new(&bytes)
        .expect("readable")
        .map(|message| message.expect("message"))
        .collect();
    let lag = |message: &mcap::Message| {
        let behind = message.channel.topic == "/audio/features";
        message.log_time + if behind { 500_000_000 } else { 0 }
    };
    messages.sort_by_key(lag);
    let lagging = dir.path().join("lagging.mcap");
    let summary = mcap::Summary::read(&bytes)
        .expect("summary")
        .expect("summary");
    let session = mcap::read::metadata(&bytes, &summary.metadata_indexes[0]).expect("metadata");
    let file = std::io::BufWriter::new(std::fs::File::create(&lagging).expect("create"));
    let mut writer = mcap::Writer::new(file).expect("writer");
    writer.write_metadata(&session).expect("metadata");
    for message in &messages {
        writer.write(message).expect("message");
    }
    writer.finish().expect("finish");
    let plain = run(["replay".as_ref(), lagging.as_os_str(), "--json".as_ref()]);
    let followed = run([
        "replay".as_ref(),
        lagging.as_os_str(),
        "--follow".as_ref(),
        "--json".as_ref(),
        "--idle-timeout".as_ref(),
        "0.5".as_ref(),
    ]);
    assert_eq!(exit_code(&plain), 0, "{}", stderr(&plain));
    assert_eq!(exit_code(&followed), 0, "{}", stderr(&followed));
    assert_eq!(stdout(&followed), stdout(&plain));
}

/// Diagnostics of a stream on stdin name "stdin", not the spool file, which is gone once the
/// replay ends.
#[test]
fn diagnostics_of_a_stream_on_stdin_name_stdin() {
    let bytes = std::fs::read(fixture("dyad.mcap")).expect("fixture");
    let mut child = tgm()
        .args(["replay", "-", "--json"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("tgm runs");
    let mut stdin = child.stdin.take().expect("stdin");
    stdin.write_all(&bytes[..bytes.len() / 2]).expect("written");
    drop(stdin);
    let output = child.wait_with_output().expect("tgm ends");
    assert_eq!(exit_code(&output), 3, "{}", stderr(&output));
    let replayed = lines(&stdout(&output));
    let end = replayed.last().expect("an end line");
    assert_eq!(end["diagnostics"][0]["first"]["file"], "stdin", "{end}");
    assert!(
        !stderr(&output).contains("tgm-replay-stdin-"),
        "{}",
        stderr(&output)
    );
}

/// A replay of stdin started with SIGHUP ignored (`nohup`) goes on ignoring it: the handler that
/// removes the spool on a signal is not put in place of an ignored one.
#[test]
fn a_replay_of_stdin_started_under_nohup_survives_a_hangup() {
    use std::os::unix::process::CommandExt;
    let bytes = std::fs::read(fixture("dyad.mcap")).expect("fixture");
    let mut command = tgm();
    command
        .args(["replay", "-", "--json"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::null());
    // SAFETY: only an async-signal-safe call between fork and exec.
    unsafe {
        command.pre_exec(|| {
            libc::signal(libc::SIGHUP, libc::SIG_IGN);
            Ok(())
        });
    }
    let mut child = command.spawn().expect("tgm runs");
    let mut stdin = child.stdin.take().expect("stdin");
    stdin.write_all(&bytes[..bytes.len() / 2]).expect("written");
    std::thread::sleep(Duration::from_millis(500));
    // SAFETY: a signal to the child this test started.
    unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGHUP) };
    stdin
        .write_all(&bytes[bytes.len() / 2..])
        .expect("the replay still reads");
    drop(stdin);
    let output = child.wait_with_output().expect("tgm ends");
    assert_eq!(exit_code(&output), 0);
    let replayed = lines(&stdout(&output));
    assert_eq!(replayed.last().expect("an end line")["outcome"], "clean");
}
