//! `tgm convert` and `tgm annotate`, driven through the binary on the fixtures.

mod common;

use common::*;
use std::fs;
use std::path::Path;

const GOOD: [&str; 3] = ["dyad.mcap", "triad.mcap", "group4.mcap"];

/// The labelling rule of contract section 5, written out again here from the contract so the test
/// does not trust the code under test.
fn contract_rule(
    speech_share: &[f64],
    turn_speaking: &[f64],
    pitch_mean: &[Option<f64>],
    topic: bool,
    theta: f64,
) -> (i32, Option<i32>) {
    let mut last = 0;
    for (i, &value) in turn_speaking.iter().enumerate() {
        if value > turn_speaking[last] {
            last = i;
        }
    }
    let mut who: Option<usize> = None;
    for (i, &share) in speech_share.iter().enumerate() {
        if i != last && who.is_none_or(|w| share < speech_share[w]) {
            who = Some(i);
        }
    }
    let who = who.expect("groups have at least two people");
    let high = pitch_mean[last].is_some_and(|p| p > theta);
    let size = speech_share.len() as f64;
    let what = if speech_share[who] >= 0.9 / size {
        if high {
            0
        } else {
            1
        }
    } else if high {
        2
    } else {
        3
    };
    (who as i32, (!topic).then_some(what))
}

/// Checks every graph's labels against the contract's rule, from the node table.
fn assert_labels_follow_rule(dataset: &Path, theta: f64) {
    let graphs = read_table(&dataset.join("graphs.parquet"));
    let nodes = read_table(&dataset.join("nodes.parquet"));
    let graph_ids = i64_column(&graphs, "graph_id");
    let group_sizes = i32_column(&graphs, "group_size");
    let y_who = i32_column(&graphs, "y_who");
    let y_what = i32_column(&graphs, "y_what");
    let robot_what = str_column(&graphs, "robot_what");
    let node_graph = i64_column(&nodes, "graph_id");
    let speech_share = f64_column(&nodes, "speech_share");
    let turn_speaking = f64_column(&nodes, "turn_speaking");
    let pitch_mean = f64_column(&nodes, "pitch_mean");
    let mut row = 0;
    for g in 0..graph_ids.len() {
        let size = group_sizes[g].unwrap() as usize;
        let range = row..row + size;
        assert!(node_graph[range.clone()]
            .iter()
            .all(|id| *id == graph_ids[g]));
        let shares: Vec<f64> = speech_share[range.clone()]
            .iter()
            .map(|v| v.unwrap())
            .collect();
        let turn: Vec<f64> = turn_speaking[range.clone()]
            .iter()
            .map(|v| v.unwrap())
            .collect();
        let topic = robot_what[g].as_deref() == Some("topic");
        let expected = contract_rule(&shares, &turn, &pitch_mean[range], topic, theta);
        assert_eq!((y_who[g].unwrap(), y_what[g]), expected, "graph {g}");
        row += size;
    }
    assert_eq!(row, node_graph.len());
}

#[test]
fn converts_the_good_fixtures_with_a_complete_manifest() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("dataset");
    let inputs: Vec<_> = GOOD.iter().map(|f| fixture(f)).collect();
    let refs: Vec<&Path> = inputs.iter().map(|p| p.as_path()).collect();
    let output = convert(&refs, &out, &["--json"]);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));

    let manifest = read_json(&out.join("manifest.json"));
    assert_eq!(manifest["format"], "tgm-dataset/1");
    assert_eq!(manifest["format_version"], 1);
    assert_eq!(manifest["source"], "mcap");
    assert_eq!(manifest["labels"]["rule"], "tgm-brainstorm-v1");
    assert_eq!(manifest["labels"]["theta_source"], "dataset_mean");
    let inputs = manifest["inputs"].as_array().unwrap();
    assert_eq!(inputs.len(), 3);
    let decisions: u64 = inputs
        .iter()
        .map(|i| i["decisions"].as_u64().unwrap())
        .sum();
    assert!(decisions > 0);
    // Named relative to the folder that holds them all (the input root), and in that order.
    let names: Vec<&str> = inputs.iter().map(|i| i["path"].as_str().unwrap()).collect();
    assert_eq!(names, ["dyad.mcap", "group4.mcap", "triad.mcap"]);
    for input in inputs {
        assert_eq!(input["status"], "converted");
        let path = fixture(input["path"].as_str().unwrap());
        assert_eq!(
            input["size"].as_u64().unwrap(),
            fs::metadata(&path).unwrap().len()
        );
        let hash = blake3::hash(&fs::read(&path).unwrap()).to_hex().to_string();
        assert_eq!(input["blake3"].as_str().unwrap(), hash);
    }
    // Outputs: row counts and hashes match the files.
    let graphs = read_table(&out.join("graphs.parquet"));
    let nodes = read_table(&out.join("nodes.parquet"));
    let edges = read_table(&out.join("edges.parquet"));
    assert_eq!(graphs.num_rows() as u64, decisions);
    let sizes = i32_column(&graphs, "group_size");
    let node_rows: i32 = sizes.iter().map(|s| s.unwrap()).sum();
    let edge_rows: i32 = sizes.iter().map(|s| s.unwrap() * (s.unwrap() - 1)).sum();
    assert_eq!(nodes.num_rows() as i32, node_rows);
    assert_eq!(edges.num_rows() as i32, edge_rows);
    for output in manifest["outputs"].as_array().unwrap() {
        let file = out.join(output["file"].as_str().unwrap());
        let hash = blake3::hash(&fs::read(&file).unwrap()).to_hex().to_string();
        assert_eq!(output["blake3"].as_str().unwrap(), hash);
    }
    // Graph ids number the decisions 0..n; sessions are in session-id order.
    let ids = i64_column(&graphs, "graph_id");
    assert!(ids.iter().enumerate().all(|(i, id)| *id == Some(i as i64)));
    let sessions = str_column(&graphs, "session_id");
    assert!(sessions.windows(2).all(|w| w[0] <= w[1]));

    // Theta is the mean of every non-null pitch_mean of the nodes table.
    let pitches: Vec<f64> = f64_column(&nodes, "pitch_mean")
        .into_iter()
        .flatten()
        .collect();
    let theta = pitches.iter().sum::<f64>() / pitches.len() as f64;
    let recorded = manifest["labels"]["theta"].as_f64().unwrap();
    assert!((recorded - theta).abs() < 1e-9 * theta.abs().max(1.0));
    assert_labels_follow_rule(&out, recorded);

    // Parquet key-value metadata names the format version and the features.
    let file = fs::File::open(out.join("nodes.parquet")).unwrap();
    let reader = parquet::file::reader::SerializedFileReader::new(file).unwrap();
    use parquet::file::reader::FileReader;
    let metadata = reader
        .metadata()
        .file_metadata()
        .key_value_metadata()
        .unwrap();
    let get = |key: &str| {
        metadata
            .iter()
            .find(|kv| kv.key == key)
            .and_then(|kv| kv.value.clone())
    };
    assert_eq!(get("tgm.format_version").as_deref(), Some("1"));
    assert!(get("tgm.features").unwrap().contains("speech_share"));
}

#[test]
fn reruns_are_byte_identical_whatever_the_jobs_and_input_order() {
    let dir = tempfile::tempdir().unwrap();
    let inputs: Vec<_> = GOOD.iter().map(|f| fixture(f)).collect();
    let forward: Vec<&Path> = inputs.iter().map(|p| p.as_path()).collect();
    let mut backward = forward.clone();
    backward.reverse();
    let one = dir.path().join("one");
    let two = dir.path().join("two");
    let folder = dir.path().join("folder");
    assert_eq!(exit_code(&convert(&forward, &one, &["--jobs", "1"])), 0);
    assert_eq!(exit_code(&convert(&backward, &two, &["--jobs", "2"])), 0);
    assert_eq!(dataset_bytes(&one), dataset_bytes(&two));
    // A folder of the same files (found recursively) differs only in the paths the manifest names.
    let copies = dir.path().join("copies");
    fs::create_dir_all(copies.join("nested")).unwrap();
    for (i, input) in inputs.iter().enumerate() {
        let target = if i == 0 {
            copies.join("nested").join(GOOD[i])
        } else {
            copies.join(GOOD[i])
        };
        fs::copy(input, target).unwrap();
    }
    assert_eq!(
        exit_code(&convert(&[&copies], &folder, &["--jobs", "2"])),
        0
    );
    assert_eq!(dataset_bytes(&one)[..3], dataset_bytes(&folder)[..3]);
}

/// The manifest's input paths, in order.
fn input_names(dataset: &Path) -> Vec<String> {
    read_json(&dataset.join("manifest.json"))["inputs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|input| input["path"].as_str().unwrap().to_string())
        .collect()
}

#[test]
fn the_same_inputs_seen_from_two_places_give_the_same_bytes() {
    let dir = tempfile::tempdir().unwrap();
    // site-a/recordings/{dyad, group4, nested/triad}.mcap; a copy of it; a link to it.
    let real = dir.path().join("site-a").join("recordings");
    fs::create_dir_all(real.join("nested")).unwrap();
    for (name, place) in [
        ("dyad.mcap", "dyad.mcap"),
        ("group4.mcap", "group4.mcap"),
        ("triad.mcap", "nested/triad.mcap"),
    ] {
        fs::copy(fixture(name), real.join(place)).unwrap();
    }
    let copy = dir.path().join("mirror");
    fs::create_dir_all(copy.join("nested")).unwrap();
    for place in ["dyad.mcap", "group4.mcap", "nested/triad.mcap"] {
        fs::copy(real.join(place), copy.join(place)).unwrap();
    }
    let link = dir.path().join("mount");
    std::os::unix::fs::symlink(&real, &link).unwrap();

    let from_real = dir.path().join("from-real");
    let from_copy = dir.path().join("from-copy");
    let from_link = dir.path().join("from-link");
    assert_eq!(exit_code(&convert(&[&real], &from_real, &[])), 0);
    assert_eq!(exit_code(&convert(&[&copy], &from_copy, &[])), 0);
    // Named relative to the working folder, through the link, file by file.
    let output = tgm()
        .current_dir(dir.path())
        .args([
            "convert",
            "mount/nested/triad.mcap",
            "mount/group4.mcap",
            "./mount/dyad.mcap",
            "--out",
            "from-link",
        ])
        .output()
        .unwrap();
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    assert_eq!(
        input_names(&from_real),
        ["dyad.mcap", "group4.mcap", "nested/triad.mcap"]
    );
    // Every file, the manifest included, byte for byte.
    assert_eq!(dataset_bytes(&from_real), dataset_bytes(&from_copy));
    assert_eq!(dataset_bytes(&from_real), dataset_bytes(&from_link));

    // A declared root: the paths below it, reached by name or through the link.
    let site = dir.path().join("site-a");
    let rooted = dir.path().join("rooted");
    let root_args = ["--input-root", site.to_str().unwrap()];
    assert_eq!(exit_code(&convert(&[&real], &rooted, &root_args)), 0);
    let expected = [
        "recordings/dyad.mcap",
        "recordings/group4.mcap",
        "recordings/nested/triad.mcap",
    ];
    assert_eq!(input_names(&rooted), expected);
    let rooted_link = dir.path().join("rooted-link");
    assert_eq!(exit_code(&convert(&[&link], &rooted_link, &root_args)), 0);
    assert_eq!(dataset_bytes(&rooted), dataset_bytes(&rooted_link));
    // Only the manifest differs from the default root's dataset.
    assert_eq!(dataset_bytes(&rooted)[..3], dataset_bytes(&from_real)[..3]);

    // An input outside the declared root is refused, naming it; nothing is written.
    let outside = dir.path().join("outside");
    let output = convert(&[&copy], &outside, &root_args);
    assert_eq!(exit_code(&output), 1);
    let message = stderr(&output);
    assert!(
        message.contains("is not under the input root") && message.contains("mirror"),
        "{message}"
    );
    assert!(!outside.exists());
}

#[test]
fn a_mixed_batch_reports_and_leaves_out_broken_sessions() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("dataset");
    let no_session = fixture("broken/no_session.mcap");
    let nan = fixture("broken/nan_energy.mcap");
    let dyad = fixture("dyad.mcap");
    let output = convert(&[&dyad, &no_session, &nan], &out, &[]);
    assert_eq!(exit_code(&output), 3, "{}", stderr(&output));
    let manifest = read_json(&out.join("manifest.json"));
    let inputs = manifest["inputs"].as_array().unwrap();
    let entry = |name: &str| {
        inputs
            .iter()
            .find(|i| i["path"].as_str().unwrap().ends_with(name))
            .unwrap_or_else(|| panic!("{name} in the manifest"))
            .clone()
    };
    let skipped = entry("no_session.mcap");
    assert_eq!(skipped["status"], "skipped");
    assert!(skipped["skip_reason"]
        .as_str()
        .unwrap()
        .contains("missing_session_metadata"));
    let lossy = entry("nan_energy.mcap");
    assert_eq!(lossy["status"], "converted");
    assert!(lossy["diagnostics"]
        .as_array()
        .unwrap()
        .iter()
        .any(|d| d["kind"] == "non_finite_number"));
    assert_eq!(entry("dyad.mcap")["status"], "converted");
    assert!(stdout(&output).contains("skipped 1 session"));
    // The fixture's three non-finite energies (fixtures/README.md), as the summary line says them.
    assert!(
        stdout(&output).contains("diagnostics: non_finite_number x3"),
        "{}",
        stdout(&output)
    );
    // Relabelling reads the manifest back and keeps every input's diagnostics as they were.
    let relabelled = run([
        std::ffi::OsStr::new("annotate"),
        out.as_os_str(),
        std::ffi::OsStr::new("--pitch-threshold"),
        std::ffi::OsStr::new("150"),
    ]);
    assert_eq!(exit_code(&relabelled), 0, "{}", stderr(&relabelled));
    let after = read_json(&out.join("manifest.json"));
    assert_eq!(after["inputs"], manifest["inputs"]);

    // --strict leaves out the lossy session too.
    let strict = dir.path().join("strict");
    let output = convert(&[&dyad, &nan], &strict, &["--strict"]);
    assert_eq!(exit_code(&output), 3);
    let manifest = read_json(&strict.join("manifest.json"));
    let statuses: Vec<_> = manifest["inputs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| i["status"].as_str().unwrap().to_string())
        .collect();
    assert_eq!(statuses.iter().filter(|s| *s == "skipped").count(), 1);
}

/// `source` with every message of `topic` left out, written by mcap's own writer: records in
/// file order, metadata and attachments kept.
fn without_topic(source: &Path, topic: &str, target: &Path) {
    use mcap::records::Record;
    let bytes = fs::read(source).unwrap();
    let mut writer =
        mcap::Writer::new(std::io::BufWriter::new(fs::File::create(target).unwrap())).unwrap();
    let mut channels = std::collections::BTreeMap::new();
    let mut schemas = std::collections::BTreeMap::new();
    for record in mcap::read::ChunkFlattener::new(&bytes).unwrap() {
        match record.unwrap() {
            Record::Metadata(metadata) => writer.write_metadata(&metadata).unwrap(),
            Record::Schema { header, data } => {
                schemas.insert(header.id, (header.name, header.encoding, data.into_owned()));
            }
            Record::Channel(channel) => {
                channels.insert(channel.id, channel);
            }
            Record::Message { header, data } => {
                let channel = &channels[&header.channel_id];
                if channel.topic == topic {
                    continue;
                }
                let (name, encoding, schema) = &schemas[&channel.schema_id];
                let schema_id = writer.add_schema(name, encoding, schema).unwrap();
                let id = writer
                    .add_channel(
                        schema_id,
                        &channel.topic,
                        &channel.message_encoding,
                        &channel.metadata,
                    )
                    .unwrap();
                let header = mcap::records::MessageHeader {
                    channel_id: id,
                    ..header
                };
                writer.write_to_known_channel(&header, &data).unwrap();
            }
            _ => {}
        }
    }
    writer.finish().unwrap();
}

/// A session without decision points converts (it loses nothing it had) but adds no graph, and
/// among sessions that have some, it is named on stderr rather than left to the summary's
/// figures.
#[test]
fn a_session_without_decision_points_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let silent = dir.path().join("no-decisions.mcap");
    without_topic(&fixture("group4.mcap"), "/robot/decision_point", &silent);
    let dyad = fixture("dyad.mcap");
    let output = convert(&[&dyad, &silent], &dir.path().join("out"), &["--json"]);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    let manifest: serde_json::Value = serde_json::from_str(&stdout(&output)).unwrap();
    let decisions: std::collections::BTreeMap<&str, u64> =
        (manifest["inputs"].as_array().unwrap().iter())
            .map(|input| {
                let name = input["path"].as_str().unwrap().rsplit('/').next().unwrap();
                (name, input["decisions"].as_u64().unwrap())
            })
            .collect();
    assert!(
        decisions["dyad.mcap"] > 0 && decisions["no-decisions.mcap"] == 0,
        "{decisions:?}"
    );
    let said = stderr(&output);
    assert!(
        said.contains(
            "no-decisions.mcap: no decision point in the session, so it adds no graph to the dataset"
        ),
        "{said}"
    );
    assert!(!said.contains("dyad.mcap: no decision point"), "{said}");
}

#[test]
fn a_batch_with_no_convertible_session_writes_nothing_and_fails() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("dataset");
    let no_session = fixture("broken/no_session.mcap");
    let output = convert(&[&no_session], &out, &[]);
    assert_eq!(exit_code(&output), 1, "{}", stderr(&output));
    assert!(
        stderr(&output).contains("no_session.mcap"),
        "{}",
        stderr(&output)
    );
    assert!(!out.exists());
    // Left out by --strict alone: the same.
    let nan = fixture("broken/nan_energy.mcap");
    assert_eq!(exit_code(&convert(&[&nan], &out, &["--strict"])), 1);
    assert!(!out.exists());
    // An existing dataset is kept, even with --force.
    assert_eq!(exit_code(&convert(&[&fixture("dyad.mcap")], &out, &[])), 0);
    let before = dataset_bytes(&out);
    assert_eq!(exit_code(&convert(&[&no_session], &out, &["--force"])), 1);
    assert_eq!(dataset_bytes(&out), before);
    let names: Vec<_> = fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, vec!["dataset".to_string()]);
}

#[test]
fn an_existing_dataset_is_replaced_only_with_force() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("dataset");
    let dyad = fixture("dyad.mcap");
    let triad = fixture("triad.mcap");
    assert_eq!(exit_code(&convert(&[&dyad], &out, &[])), 0);
    let before = dataset_bytes(&out);
    let refused = convert(&[&triad], &out, &[]);
    assert_eq!(exit_code(&refused), 1);
    assert!(stderr(&refused).contains("--force"), "{}", stderr(&refused));
    assert_eq!(dataset_bytes(&out), before);
    assert_eq!(exit_code(&convert(&[&triad], &out, &["--force"])), 0);
    assert_ne!(dataset_bytes(&out), before);
    // Nothing but the dataset is left beside it.
    let names: Vec<_> = fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, vec!["dataset".to_string()]);
}

#[test]
fn two_inputs_with_one_session_id_are_an_error_naming_both() {
    let dir = tempfile::tempdir().unwrap();
    let first = dir.path().join("first.mcap");
    let second = dir.path().join("second.mcap");
    fs::copy(fixture("dyad.mcap"), &first).unwrap();
    fs::copy(fixture("dyad.mcap"), &second).unwrap();
    let out = dir.path().join("dataset");
    let output = convert(&[&first, &second], &out, &[]);
    assert_eq!(exit_code(&output), 1);
    let message = stderr(&output);
    assert!(
        message.contains("first.mcap") && message.contains("second.mcap"),
        "{message}"
    );
    assert!(!out.exists());
}

#[test]
fn a_fatal_error_is_printed_even_with_logging_off() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("no-such-recording.mcap");
    let out = dir.path().join("dataset");
    for (log, quiet) in [("off", false), ("off", true), ("error", true)] {
        let mut command = tgm();
        command.env("TGM_LOG", log).arg("convert").arg(&missing);
        command.arg("--out").arg(&out);
        if quiet {
            command.arg("-q");
        }
        let output = command.output().expect("the tgm binary runs");
        assert_eq!(exit_code(&output), 1, "TGM_LOG={log} -q={quiet}");
        let message = stderr(&output);
        assert!(
            message.contains("no-such-recording.mcap"),
            "TGM_LOG={log} -q={quiet}: {message:?}"
        );
    }
}

#[test]
fn annotate_relabels_in_place_and_keeps_the_features() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("dataset");
    let inputs: Vec<_> = GOOD.iter().map(|f| fixture(f)).collect();
    let refs: Vec<&Path> = inputs.iter().map(|p| p.as_path()).collect();
    assert_eq!(exit_code(&convert(&refs, &out, &[])), 0);
    let before = dataset_bytes(&out);

    let output = run([
        "annotate".as_ref(),
        out.as_os_str(),
        "--pitch-threshold".as_ref(),
        "150".as_ref(),
    ]);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    let after = dataset_bytes(&out);
    assert_eq!(before[1], after[1], "nodes unchanged");
    assert_eq!(before[2], after[2], "edges unchanged");
    let manifest = read_json(&out.join("manifest.json"));
    assert_eq!(manifest["labels"]["theta"], 150.0);
    assert_eq!(manifest["labels"]["theta_source"], "given");
    assert_labels_follow_rule(&out, 150.0);
    let graphs_hash = blake3::hash(&after[0]).to_hex().to_string();
    assert!(manifest["outputs"]
        .as_array()
        .unwrap()
        .iter()
        .any(|o| o["file"] == "graphs.parquet" && o["blake3"] == graphs_hash.as_str()));

    // Back to the dataset mean: the original files again, byte for byte.
    let output = run(["annotate".as_ref(), out.as_os_str()]);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    assert_eq!(dataset_bytes(&out)[..3], before[..3]);
}

#[test]
fn a_killed_run_leaves_the_old_dataset_or_none() {
    let dir = tempfile::tempdir().unwrap();
    // A batch large enough that the run is still going when it is killed.
    let sessions = dir.path().join("sessions");
    let output = run([
        "simulate".as_ref(),
        "--out".as_ref(),
        sessions.as_os_str(),
        "--groups".as_ref(),
        "2,3,4,4".as_ref(),
        "--minutes".as_ref(),
        "4".as_ref(),
        "--seed".as_ref(),
        "7".as_ref(),
    ]);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    let out = dir.path().join("dataset");
    assert_eq!(exit_code(&convert(&[&fixture("dyad.mcap")], &out, &[])), 0);
    let old = dataset_bytes(&out);

    let mut saw_old = false;
    for delay_ms in [20u64, 60, 120, 250, 500, 900] {
        let mut child = tgm()
            .args(["convert".as_ref(), sessions.as_os_str(), "--out".as_ref()])
            .arg(&out)
            .args(["--force", "--jobs", "2", "-q"])
            .spawn()
            .unwrap();
        std::thread::sleep(std::time::Duration::from_millis(delay_ms));
        let _ = child.kill(); // SIGKILL
        let _ = child.wait();
        // Either the old dataset or a complete new one: every file hashes as the manifest says.
        assert!(
            out.exists(),
            "after a kill at {delay_ms} ms the dataset is gone"
        );
        let now = dataset_bytes(&out);
        if now == old {
            saw_old = true;
        } else {
            let manifest = read_json(&out.join("manifest.json"));
            for output in manifest["outputs"].as_array().unwrap() {
                let bytes = fs::read(out.join(output["file"].as_str().unwrap())).unwrap();
                assert_eq!(
                    output["blake3"].as_str().unwrap(),
                    blake3::hash(&bytes).to_hex().to_string()
                );
            }
            // A finished new dataset: restore the old one for the next round.
            fs::remove_dir_all(&out).unwrap();
            assert_eq!(exit_code(&convert(&[&fixture("dyad.mcap")], &out, &[])), 0);
        }
    }
    assert!(
        saw_old,
        "no kill landed mid-run; the batch is too small to test"
    );
    // The next run cleans up what the killed ones left.
    assert_eq!(
        exit_code(&convert(&[&fixture("dyad.mcap")], &out, &["--force"])),
        0
    );
    let names: Vec<_> = fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    let mut names = names;
    names.sort();
    assert_eq!(names, vec!["dataset".to_string(), "sessions".to_string()]);
}

#[test]
fn python_rebuilds_one_graph_from_the_three_tables() {
    if !python_with(&["pyarrow"]) {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("dataset");
    assert_eq!(exit_code(&convert(&[&fixture("triad.mcap")], &out, &[])), 0);
    let script = repo().join("tests/python/rebuild_graph.py");
    let output = std::process::Command::new("python3")
        .arg(&script)
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
}
