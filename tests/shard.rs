//! `tgm convert --shard K/N --parts DIR` and `tgm merge`, driven through the binary: the parts of
//! any number of shards merge into the bytes of one plain convert, and parts that are not the
//! shares of one batch, made alike, are refused, naming what differs.

mod common;

use common::*;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::Output;

/// A simulated batch of five sessions, plus one input that is left out (no session record).
fn batch(dir: &Path) -> PathBuf {
    let sessions = dir.join("sessions");
    let output = run([
        "simulate".as_ref(),
        "--out".as_ref(),
        sessions.as_os_str(),
        "--groups".as_ref(),
        "2,3,4,2,3".as_ref(),
        "--minutes".as_ref(),
        "1".as_ref(),
        "--seed".as_ref(),
        "11".as_ref(),
    ]);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    fs::copy(
        fixture("broken/no_session.mcap"),
        sessions.join("no_session.mcap"),
    )
    .unwrap();
    sessions
}

/// `tgm convert INPUT --shard SHARD --parts PARTS EXTRA...`.
fn shard(input: &Path, shard: &str, parts: &Path, extra: &[&str]) -> Output {
    let mut command = tgm();
    command.arg("convert").arg(input).args(["--shard", shard]);
    command.arg("--parts").arg(parts).args(extra);
    command.output().expect("the tgm binary runs")
}

/// `tgm merge PARTS... --out OUT EXTRA...`.
fn merge(parts: &[&Path], out: &Path, extra: &[&str]) -> Output {
    let mut command = tgm();
    command
        .arg("merge")
        .args(parts)
        .arg("--out")
        .arg(out)
        .args(extra);
    command.output().expect("the tgm binary runs")
}

fn part_json(part: &Path) -> serde_json::Value {
    read_json(&part.join("part.json"))
}

#[test]
fn the_parts_of_one_two_four_or_eight_shards_merge_into_the_bytes_of_one_convert() {
    let dir = tempfile::tempdir().unwrap();
    let sessions = batch(dir.path());
    let plain = dir.path().join("plain");
    let converted = convert(&[&sessions], &plain, &[]);
    // The left-out input makes it exit 3, and so must the merge.
    assert_eq!(exit_code(&converted), 3, "{}", stderr(&converted));
    let expected = dataset_bytes(&plain);

    for count in [1, 2, 4, 8] {
        let parts = dir.path().join(format!("parts-{count}"));
        let mut held = 0;
        for index in 0..count {
            let output = shard(&sessions, &format!("{index}/{count}"), &parts, &[]);
            let code = exit_code(&output);
            assert!(code == 0 || code == 3, "{}", stderr(&output));
            let width = count.to_string().len();
            let part = part_json(&parts.join(format!("part-{index:0width$}-of-{count}")));
            assert_eq!(part["format"], "tgm-part/1");
            assert_eq!(part["shard"]["index"], index);
            assert_eq!(part["shard"]["count"], count);
            assert_eq!(part["listing"]["inputs"], 6);
            held += part["inputs"].as_array().unwrap().len();
        }
        // Six inputs dealt out: each once; with eight shards, two of the parts are empty.
        assert_eq!(held, 6);
        let out = dir.path().join(format!("merged-{count}"));
        let output = merge(&[&parts], &out, &["--shards", &count.to_string()]);
        assert_eq!(exit_code(&output), 3, "{}", stderr(&output));
        assert!(
            dataset_bytes(&out) == expected,
            "{count} shards: the merged dataset differs from the plain convert"
        );
    }
    let eight = dir.path().join("parts-8");
    let empty = (0..8)
        .filter(|index| {
            part_json(&eight.join(format!("part-{index}-of-8")))["inputs"]
                .as_array()
                .unwrap()
                .is_empty()
        })
        .count();
    assert_eq!(empty, 2);
}

#[test]
fn shards_of_the_same_inputs_seen_from_two_mount_points_merge_into_the_same_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let sessions = batch(dir.path());
    let mount = dir.path().join("mount");
    std::os::unix::fs::symlink(&sessions, &mount).unwrap();
    let plain = dir.path().join("plain");
    assert_eq!(exit_code(&convert(&[&sessions], &plain, &[])), 3);
    let parts = dir.path().join("parts");
    for (input, index) in [(&sessions, "0/2"), (&mount, "1/2")] {
        let output = shard(input, index, &parts, &[]);
        assert!([0, 3].contains(&exit_code(&output)), "{}", stderr(&output));
    }
    let out = dir.path().join("merged");
    let output = merge(
        &[&parts.join("part-0-of-2"), &parts.join("part-1-of-2")],
        &out,
        &[],
    );
    assert_eq!(exit_code(&output), 3, "{}", stderr(&output));
    assert!(dataset_bytes(&out) == dataset_bytes(&plain));
}

#[test]
fn labels_are_made_by_the_merge() {
    let dir = tempfile::tempdir().unwrap();
    let inputs = dir.path().join("inputs");
    fs::create_dir(&inputs).unwrap();
    for name in ["dyad.mcap", "triad.mcap", "group4.mcap"] {
        fs::copy(fixture(name), inputs.join(name)).unwrap();
    }
    let plain = dir.path().join("plain");
    let given = ["--pitch-threshold", "150", "--rule", "paper-literal"];
    assert_eq!(exit_code(&convert(&[&inputs], &plain, &given)), 0);
    let parts = dir.path().join("parts");
    for index in 0..3 {
        let output = shard(&inputs, &format!("{index}/3"), &parts, &[]);
        assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    }
    let out = dir.path().join("merged");
    let output = merge(&[&parts], &out, &given);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    assert!(dataset_bytes(&out) == dataset_bytes(&plain));
    let manifest = read_json(&out.join("manifest.json"));
    assert_eq!(manifest["labels"]["theta"], 150.0);
    assert_eq!(manifest["labels"]["rule"], "paper-literal");
    // A shard makes no labels, so it takes no labelling options: a usage error.
    let output = shard(&inputs, "0/3", &parts, &["--pitch-threshold", "150"]);
    assert_eq!(exit_code(&output), 2, "{}", stderr(&output));
}

#[test]
fn a_shard_must_be_k_of_n_with_a_parts_folder() {
    let dir = tempfile::tempdir().unwrap();
    let dyad = fixture("dyad.mcap");
    let parts = dir.path().join("parts");
    for bad in ["2/2", "0/0", "1", "x/2", "1/2/3", "0/100001"] {
        let output = shard(&dyad, bad, &parts, &[]);
        assert_eq!(exit_code(&output), 2, "{bad}: {}", stderr(&output));
        assert!(stderr(&output).contains("K/N"), "{}", stderr(&output));
    }
    // --shard needs --parts, and --parts needs --shard; neither goes with --out.
    let output = run([
        "convert".as_ref(),
        dyad.as_os_str(),
        "--shard".as_ref(),
        "0/2".as_ref(),
    ]);
    assert_eq!(exit_code(&output), 2);
    let out = dir.path().join("dataset");
    let output = run([
        "convert".as_ref(),
        dyad.as_os_str(),
        "--parts".as_ref(),
        parts.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
    ]);
    assert_eq!(exit_code(&output), 2);
    assert!(!parts.exists() && !out.exists());
}

#[test]
fn a_part_is_replaced_only_with_force() {
    let dir = tempfile::tempdir().unwrap();
    let dyad = fixture("dyad.mcap");
    let parts = dir.path().join("parts");
    assert_eq!(exit_code(&shard(&dyad, "0/1", &parts, &[])), 0);
    let output = shard(&dyad, "0/1", &parts, &[]);
    assert_eq!(exit_code(&output), 1);
    assert!(stderr(&output).contains("--force"), "{}", stderr(&output));
    let output = shard(&dyad, "0/1", &parts, &["--force"]);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    // Only the part is left in the parts folder: no staging folder, no lock.
    let names: Vec<String> = fs::read_dir(&parts)
        .unwrap()
        .map(|entry| entry.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, ["part-0-of-1"]);
}

#[test]
fn a_part_holding_a_file_of_yours_in_a_table_folder_is_not_replaced_even_with_force() {
    let dir = tempfile::tempdir().unwrap();
    let dyad = fixture("dyad.mcap");
    let parts = dir.path().join("parts");
    assert_eq!(exit_code(&shard(&dyad, "0/1", &parts, &[])), 0);
    let tables = parts.join("part-0-of-1/0");
    let refused_naming = |name: &str| {
        let output = shard(&dyad, "0/1", &parts, &["--force"]);
        assert_eq!(exit_code(&output), 1, "{}", stderr(&output));
        assert!(
            stderr(&output).contains(&format!("it holds {name}, which tgm did not write")),
            "{}",
            stderr(&output)
        );
    };
    let notes = tables.join("notes");
    fs::create_dir(&notes).unwrap();
    fs::write(notes.join("analysis.txt"), "mine").unwrap();
    refused_naming("notes");
    assert_eq!(
        fs::read_to_string(notes.join("analysis.txt")).unwrap(),
        "mine"
    );
    fs::remove_dir_all(&notes).unwrap();
    fs::write(tables.join("plot.png"), "mine").unwrap();
    refused_naming("plot.png");
    assert_eq!(fs::read_to_string(tables.join("plot.png")).unwrap(), "mine");
    fs::remove_file(tables.join("plot.png")).unwrap();
    let output = shard(&dyad, "0/1", &parts, &["--force"]);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
}

/// Two shards of a batch of two inputs, made with `extra0` and `extra1`.
fn two_parts(dir: &Path, inputs: &Path, extra0: &[&str], extra1: &[&str]) -> [PathBuf; 2] {
    let parts = dir.join("parts");
    for (index, extra) in [extra0, extra1].into_iter().enumerate() {
        let output = shard(inputs, &format!("{index}/2"), &parts, extra);
        assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    }
    [parts.join("part-0-of-2"), parts.join("part-1-of-2")]
}

fn dyad_and_triad(dir: &Path) -> PathBuf {
    let inputs = dir.join("inputs");
    fs::create_dir(&inputs).unwrap();
    fs::copy(fixture("dyad.mcap"), inputs.join("dyad.mcap")).unwrap();
    fs::copy(fixture("triad.mcap"), inputs.join("triad.mcap")).unwrap();
    inputs
}

/// A merge that fails (exit 1) and writes nothing; its error message.
fn refused(parts: &[&Path], out: &Path, extra: &[&str]) -> String {
    let output = merge(parts, out, extra);
    assert_eq!(exit_code(&output), 1, "{}", stderr(&output));
    assert!(!out.exists());
    stderr(&output)
}

#[test]
fn parts_of_another_configuration_are_refused_with_both_hashes() {
    let dir = tempfile::tempdir().unwrap();
    let inputs = dyad_and_triad(dir.path());
    let [zero, one] = two_parts(dir.path(), &inputs, &[], &["--frame-rate", "5"]);
    let message = refused(&[&zero, &one], &dir.path().join("dataset"), &[]);
    let hash = |part: &Path| {
        part_json(part)["configuration_hash"]
            .as_str()
            .unwrap()
            .to_string()
    };
    assert_ne!(hash(&zero), hash(&one));
    for needed in [
        hash(&zero),
        hash(&one),
        "part-0-of-2".into(),
        "part-1-of-2".into(),
        "configuration".into(),
    ] {
        assert!(message.contains(&needed), "{needed} in {message}");
    }

    // --strict decides which inputs are left out: the parts must agree on it too.
    let dir = tempfile::tempdir().unwrap();
    let inputs = dyad_and_triad(dir.path());
    let [zero, one] = two_parts(dir.path(), &inputs, &[], &["--strict"]);
    let message = refused(&[&zero, &one], &dir.path().join("dataset"), &[]);
    assert!(message.contains("--strict"), "{message}");
}

#[test]
fn parts_of_another_tool_or_format_version_are_refused_naming_both() {
    let dir = tempfile::tempdir().unwrap();
    let inputs = dyad_and_triad(dir.path());
    let [zero, one] = two_parts(dir.path(), &inputs, &[], &[]);
    let rewrite = |part: &Path, edit: &dyn Fn(&mut serde_json::Value)| {
        let mut json = part_json(part);
        edit(&mut json);
        fs::write(
            part.join("part.json"),
            serde_json::to_string_pretty(&json).unwrap(),
        )
        .unwrap();
    };
    let original = fs::read(one.join("part.json")).unwrap();
    rewrite(&one, &|json| json["tool"]["version"] = "0.0.1-other".into());
    let message = refused(&[&zero, &one], &dir.path().join("dataset"), &[]);
    let version = env!("CARGO_PKG_VERSION");
    for needed in [
        "part-0-of-2",
        "part-1-of-2",
        "0.0.1-other",
        version,
        "tool version",
    ] {
        assert!(message.contains(needed), "{needed} in {message}");
    }
    fs::write(one.join("part.json"), &original).unwrap();
    rewrite(&one, &|json| json["format_version"] = 99.into());
    let message = refused(&[&zero, &one], &dir.path().join("dataset"), &[]);
    for needed in ["part-0-of-2", "part-1-of-2", "format version", "99"] {
        assert!(message.contains(needed), "{needed} in {message}");
    }
    // A part layout this tgm does not read is refused as such.
    fs::write(one.join("part.json"), &original).unwrap();
    rewrite(&one, &|json| json["format"] = "tgm-part/2".into());
    let message = refused(&[&zero, &one], &dir.path().join("dataset"), &[]);
    assert!(
        message.contains("tgm-part/2") && message.contains("part-1-of-2"),
        "{message}"
    );
    // Restored, the two merge.
    fs::write(one.join("part.json"), &original).unwrap();
    let output = merge(&[&zero, &one], &dir.path().join("dataset"), &[]);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
}

#[test]
fn one_session_in_two_inputs_is_refused_naming_both_inputs() {
    let dir = tempfile::tempdir().unwrap();
    let inputs = dir.path().join("inputs");
    fs::create_dir(&inputs).unwrap();
    fs::copy(fixture("dyad.mcap"), inputs.join("first.mcap")).unwrap();
    fs::copy(fixture("dyad.mcap"), inputs.join("second.mcap")).unwrap();
    let [zero, one] = two_parts(dir.path(), &inputs, &[], &[]);
    // Equal sizes: first.mcap (the lower name) to shard 0, second.mcap to shard 1.
    let share = |part: &Path| part_json(part)["inputs"][0]["entry"]["path"].clone();
    assert_eq!(share(&zero), "first.mcap");
    assert_eq!(share(&one), "second.mcap");
    let message = refused(&[&zero, &one], &dir.path().join("dataset"), &[]);
    assert!(
        message.contains("first.mcap") && message.contains("second.mcap"),
        "{message}"
    );
    assert!(message.contains("same session id"), "{message}");
}

#[test]
fn a_missing_or_doubled_shard_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let sessions = batch(dir.path());
    let parts = dir.path().join("parts");
    for index in 0..3 {
        let output = shard(&sessions, &format!("{index}/3"), &parts, &[]);
        assert!([0, 3].contains(&exit_code(&output)), "{}", stderr(&output));
    }
    let [zero, one, two] = [0, 1, 2].map(|index| parts.join(format!("part-{index}-of-3")));
    let out = dir.path().join("dataset");
    let message = refused(&[&zero, &two], &out, &[]);
    assert!(
        message.contains("part-1-of-3") && message.contains("missing"),
        "{message}"
    );
    // Told another number of shards than the parts were cut into.
    let message = refused(&[&parts], &out, &["--shards", "4"]);
    assert!(
        message.contains("--shards 4") && message.contains("3 shards"),
        "{message}"
    );
    // One shard given twice (a copy of it beside the original).
    let copy = dir.path().join("copy-of-part-1");
    copy_dir(&one, &copy);
    let message = refused(&[&zero, &one, &copy, &two], &out, &[]);
    assert!(
        message.contains("part-1-of-3") && message.contains("copy-of-part-1"),
        "{message}"
    );
    // Parts of another cut of the same inputs.
    let other = dir.path().join("other");
    let output = shard(&sessions, "1/2", &other, &[]);
    assert!([0, 3].contains(&exit_code(&output)), "{}", stderr(&output));
    let message = refused(&[&zero, &other.join("part-1-of-2")], &out, &[]);
    assert!(message.contains("shard count"), "{message}");
    // Parts cut from another listing (one input more).
    fs::copy(fixture("dyad.mcap"), sessions.join("extra.mcap")).unwrap();
    let more = dir.path().join("more");
    let output = shard(&sessions, "1/3", &more, &[]);
    assert!([0, 3].contains(&exit_code(&output)), "{}", stderr(&output));
    let message = refused(&[&zero, &more.join("part-1-of-3"), &two], &out, &[]);
    assert!(
        message.contains("6 inputs") && message.contains("7 inputs"),
        "{message}"
    );
    // Complete, they merge.
    let output = merge(&[&zero, &one, &two], &out, &["--shards", "3"]);
    assert_eq!(exit_code(&output), 3, "{}", stderr(&output));
}

fn copy_dir(from: &Path, to: &Path) {
    fs::create_dir_all(to).unwrap();
    for entry in fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            fs::copy(entry.path(), target).unwrap();
        }
    }
}

#[test]
fn a_damaged_part_file_is_refused_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let inputs = dyad_and_triad(dir.path());
    let [zero, one] = two_parts(dir.path(), &inputs, &[], &[]);
    let out = dir.path().join("dataset");
    let tables = |part: &Path| {
        part.join(
            part_json(part)["inputs"][0]["tables"]["folder"]
                .as_str()
                .unwrap(),
        )
    };
    // One byte of a value changed, in the middle of the file.
    let nodes = tables(&one).join("nodes.parquet");
    let original = fs::read(&nodes).unwrap();
    let mut changed = original.clone();
    let middle = changed.len() / 2;
    changed[middle] ^= 0x01;
    fs::write(&nodes, &changed).unwrap();
    let message = refused(&[&zero, &one], &out, &[]);
    assert!(message.contains(&nodes.display().to_string()), "{message}");
    assert!(message.contains("damaged or changed"), "{message}");
    fs::write(&nodes, &original).unwrap();
    // Cut short.
    let graphs = tables(&zero).join("graphs.parquet");
    let whole = fs::read(&graphs).unwrap();
    fs::write(&graphs, &whole[..whole.len() - 100]).unwrap();
    let message = refused(&[&zero, &one], &out, &[]);
    let size = format!("{} bytes", whole.len() - 100);
    assert!(
        message.contains(&graphs.display().to_string()) && message.contains(&size),
        "{message}"
    );
    // Gone.
    fs::remove_file(&graphs).unwrap();
    let message = refused(&[&zero, &one], &out, &[]);
    assert!(message.contains(&graphs.display().to_string()), "{message}");
    fs::write(&graphs, &whole).unwrap();
    let output = merge(&[&zero, &one], &out, &[]);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
}

#[test]
fn a_second_run_of_a_shard_is_refused_and_a_killed_ones_part_is_taken_over() {
    let dir = tempfile::tempdir().unwrap();
    // Long enough to be still running when the second run starts and when it is killed.
    let sessions = dir.path().join("sessions");
    let output = run([
        "simulate".as_ref(),
        "--out".as_ref(),
        sessions.as_os_str(),
        "--groups".as_ref(),
        "3,4,4".as_ref(),
        "--minutes".as_ref(),
        "4".as_ref(),
        "--seed".as_ref(),
        "3".as_ref(),
    ]);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    let parts = dir.path().join("parts");
    let mut first = tgm()
        .arg("convert")
        .arg(&sessions)
        .args(["--shard", "0/1", "--jobs", "1", "-q", "--parts"])
        .arg(&parts)
        .spawn()
        .unwrap();
    // The lock beside the part names its holder once the run has taken it.
    let lock = parts.join(".part-0-of-1.tgm-lock");
    let holder = format!("pid={}", first.id());
    let started = std::time::Instant::now();
    while !fs::read_to_string(&lock).is_ok_and(|text| text.contains(&holder)) {
        assert!(
            started.elapsed().as_secs() < 60,
            "the first run never took its lock"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let second = shard(&sessions, "0/1", &parts, &["--force"]);
    assert_eq!(exit_code(&second), 1);
    let message = stderr(&second);
    assert!(
        message.contains("is being written by another tgm")
            && message.contains(&format!("pid {}", first.id())),
        "{message}"
    );
    assert!(
        first.try_wait().unwrap().is_none(),
        "the first run ended before it could be killed; the batch is too small to test"
    );
    first.kill().unwrap(); // SIGKILL: its lock file and staging folder stay behind.
    first.wait().unwrap();
    let left: Vec<String> = fs::read_dir(&parts)
        .unwrap()
        .map(|entry| entry.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(
        left.iter().any(|name| name.contains("tgm-staging")),
        "{left:?}"
    );
    assert!(!parts.join("part-0-of-1").exists());

    // The next run finds the lock free: it takes it over, saying from whom, and finishes.
    let output = shard(&sessions, "0/1", &parts, &[]);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    let message = stderr(&output);
    assert!(
        message.contains("taking over the lock")
            && message.contains(&format!("pid {}", first.id())),
        "{message}"
    );
    let names: Vec<String> = fs::read_dir(&parts)
        .unwrap()
        .map(|entry| entry.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, ["part-0-of-1"]);
    let out = dir.path().join("dataset");
    let plain = dir.path().join("plain");
    assert_eq!(exit_code(&merge(&[&parts], &out, &[])), 0);
    assert_eq!(exit_code(&convert(&[&sessions], &plain, &[])), 0);
    assert!(dataset_bytes(&out) == dataset_bytes(&plain));
}

#[test]
fn a_part_left_moved_aside_by_a_killed_replacement_is_put_back_by_the_merge() {
    let dir = tempfile::tempdir().unwrap();
    let inputs = dyad_and_triad(dir.path());
    let [zero, one] = two_parts(dir.path(), &inputs, &[], &[]);
    let plain = dir.path().join("plain");
    assert_eq!(exit_code(&convert(&[&inputs], &plain, &[])), 0);
    // Where a `--force` run killed between its two renames leaves the part it was replacing.
    let parts = dir.path().join("parts");
    fs::rename(&one, parts.join(".part-1-of-2.tgm-replaced-999999")).unwrap();
    let out = dir.path().join("dataset");
    let output = merge(&[&parts], &out, &[]);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    assert!(stderr(&output).contains("restoring"), "{}", stderr(&output));
    assert!(dataset_bytes(&out) == dataset_bytes(&plain));
    // Named part by part, the same.
    fs::rename(&zero, parts.join(".part-0-of-2.tgm-replaced-999999")).unwrap();
    let again = dir.path().join("again");
    let output = merge(&[&zero, &one], &again, &[]);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    assert!(dataset_bytes(&again) == dataset_bytes(&plain));
}
