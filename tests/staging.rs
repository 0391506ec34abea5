//! Outputs never harm what is at their path: `--force` replaces only what tgm wrote, one run at a
//! time writes a destination, and a dataset a killed run left moved aside is put back by every
//! command that reads it. Driven through the binary, on the on-disk states the cases leave.

mod common;

use common::*;
use std::ffi::OsString;
use std::fs;
use std::os::unix::io::AsRawFd;
use std::path::{Path, PathBuf};

/// Every output file hashes as the manifest says, and the manifest lists every file of the
/// dataset but itself (the three tables and the card).
fn assert_complete(dataset: &Path) {
    let manifest = read_json(&dataset.join("manifest.json"));
    let outputs = manifest["outputs"].as_array().expect("outputs");
    let mut listed: Vec<&str> = outputs
        .iter()
        .map(|output| output["file"].as_str().unwrap())
        .collect();
    listed.sort_unstable();
    let mut expected: Vec<&str> = DATASET_FILES
        .into_iter()
        .filter(|&file| file != "manifest.json")
        .collect();
    expected.sort_unstable();
    assert_eq!(listed, expected);
    for output in outputs {
        let bytes = fs::read(dataset.join(output["file"].as_str().unwrap())).unwrap();
        assert_eq!(
            output["blake3"].as_str().unwrap(),
            blake3::hash(&bytes).to_hex().to_string()
        );
    }
}

fn names_in(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

/// The input paths recorded in a dataset's manifest.
fn manifest_inputs(dataset: &Path) -> Vec<String> {
    read_json(&dataset.join("manifest.json"))["inputs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|input| input["path"].as_str().unwrap().to_string())
        .collect()
}

/// A simulated batch that takes a while to convert.
fn batch(dir: &Path) -> PathBuf {
    let sessions = dir.join("sessions");
    let output = run([
        "simulate".as_ref(),
        "--out".as_ref(),
        sessions.as_os_str(),
        "--groups".as_ref(),
        "3,4".as_ref(),
        "--minutes".as_ref(),
        "2".as_ref(),
        "--seed".as_ref(),
        "7".as_ref(),
    ]);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    sessions
}

/// Holds the lock of the destination `dataset` the way a running tgm does, naming `host` and
/// this process; let go of on drop.
struct HeldLock {
    _file: fs::File,
}

fn hold_lock(dataset: &Path, host: &str) -> HeldLock {
    let name = dataset.file_name().unwrap().to_string_lossy();
    let path = dataset.with_file_name(format!(".{name}.tgm-lock"));
    let file = fs::File::create(&path).unwrap();
    // SAFETY: flock on a descriptor this test owns.
    let locked = unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) };
    assert_eq!(locked, 0, "the test takes the lock");
    fs::write(&path, format!("host={host}\npid={}\n", std::process::id())).unwrap();
    HeldLock { _file: file }
}

#[test]
fn force_replaces_only_a_dataset_and_refuses_any_other_folder() {
    let dir = tempfile::tempdir().unwrap();
    let dyad = fixture("dyad.mcap");

    // A folder of the user's own files.
    let out = dir.path().join("results");
    fs::create_dir_all(out.join("figures")).unwrap();
    fs::write(out.join("notes.txt"), "my notes").unwrap();
    fs::write(out.join("figures/plot.csv"), "1,2\n").unwrap();
    let refused = convert(&[&dyad], &out, &["--force"]);
    assert_eq!(exit_code(&refused), 1, "{}", stderr(&refused));
    assert!(
        stderr(&refused).contains("not a tgm dataset"),
        "{}",
        stderr(&refused)
    );
    assert_eq!(
        fs::read_to_string(out.join("notes.txt")).unwrap(),
        "my notes"
    );
    assert_eq!(
        fs::read_to_string(out.join("figures/plot.csv")).unwrap(),
        "1,2\n"
    );
    assert_eq!(names_in(&out), vec!["figures", "notes.txt"]);
    assert_eq!(names_in(dir.path()), vec!["results"]);

    // A manifest.json that is not tgm's.
    let other = dir.path().join("other");
    fs::create_dir(&other).unwrap();
    fs::write(other.join("manifest.json"), "{\"name\": \"my web app\"}").unwrap();
    assert_eq!(exit_code(&convert(&[&dyad], &other, &["--force"])), 1);
    assert_eq!(
        fs::read_to_string(other.join("manifest.json")).unwrap(),
        "{\"name\": \"my web app\"}"
    );

    // A dataset the user put a file of their own into.
    let dataset = dir.path().join("dataset");
    assert_eq!(exit_code(&convert(&[&dyad], &dataset, &[])), 0);
    fs::write(dataset.join("notes.txt"), "keep me").unwrap();
    let refused = convert(&[&fixture("triad.mcap")], &dataset, &["--force"]);
    assert_eq!(exit_code(&refused), 1);
    assert!(
        stderr(&refused).contains("notes.txt"),
        "{}",
        stderr(&refused)
    );
    assert_eq!(
        fs::read_to_string(dataset.join("notes.txt")).unwrap(),
        "keep me"
    );

    // Without the stray file, the dataset is replaced.
    fs::remove_file(dataset.join("notes.txt")).unwrap();
    let replaced = convert(&[&fixture("triad.mcap")], &dataset, &["--force"]);
    assert_eq!(exit_code(&replaced), 0, "{}", stderr(&replaced));
    assert!(manifest_inputs(&dataset)[0].ends_with("triad.mcap"));

    // An empty folder holds nothing to lose: written into, without --force.
    let empty = dir.path().join("empty");
    fs::create_dir(&empty).unwrap();
    let written = convert(&[&dyad], &empty, &[]);
    assert_eq!(exit_code(&written), 0, "{}", stderr(&written));
    assert_complete(&empty);

    assert_eq!(
        names_in(dir.path()),
        vec!["dataset", "empty", "other", "results"]
    );
}

#[test]
fn force_on_a_file_refuses_and_leaves_the_file_where_it_is() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("thesis.tex");
    fs::write(&out, "chapter one").unwrap();
    let refused = convert(&[&fixture("dyad.mcap")], &out, &["--force"]);
    assert_eq!(exit_code(&refused), 1, "{}", stderr(&refused));
    assert!(
        stderr(&refused).contains("not a folder"),
        "{}",
        stderr(&refused)
    );
    assert_eq!(fs::read_to_string(&out).unwrap(), "chapter one");
    assert_eq!(names_in(dir.path()), vec!["thesis.tex"]);
    // The same again: nothing was left behind that makes a later run fail differently.
    let again = convert(&[&fixture("dyad.mcap")], &out, &["--force"]);
    assert_eq!(exit_code(&again), 1);
    assert_eq!(stderr(&again), stderr(&refused));
}

#[test]
fn a_file_hidden_beside_a_dataset_is_left_alone_and_does_not_block_later_runs() {
    // What a file moved aside by `--force` looked like: a regular file under the replaced name.
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("dataset");
    assert_eq!(exit_code(&convert(&[&fixture("dyad.mcap")], &out, &[])), 0);
    let hidden = dir.path().join(".dataset.tgm-replaced-999999");
    fs::write(&hidden, "the user's file").unwrap();
    for round in 0..2 {
        let output = convert(&[&fixture("triad.mcap")], &out, &["--force"]);
        assert_eq!(exit_code(&output), 0, "round {round}: {}", stderr(&output));
        assert!(
            stderr(&output).contains(".dataset.tgm-replaced-999999"),
            "{}",
            stderr(&output)
        );
        assert_complete(&out);
    }
    assert_eq!(fs::read_to_string(&hidden).unwrap(), "the user's file");
}

#[test]
fn a_symbolic_link_given_as_out_is_followed_and_stays_a_link() {
    let dir = tempfile::tempdir().unwrap();
    let store = dir.path().join("store");
    fs::create_dir(&store).unwrap();
    let real = store.join("dataset");
    assert_eq!(exit_code(&convert(&[&fixture("dyad.mcap")], &real, &[])), 0);
    let link = dir.path().join("dataset");
    std::os::unix::fs::symlink("store/dataset", &link).unwrap();

    let refused = convert(&[&fixture("triad.mcap")], &link, &[]);
    assert_eq!(exit_code(&refused), 1);
    assert!(stderr(&refused).contains("--force"), "{}", stderr(&refused));

    let replaced = convert(&[&fixture("triad.mcap")], &link, &["--force"]);
    assert_eq!(exit_code(&replaced), 0, "{}", stderr(&replaced));
    assert!(fs::symlink_metadata(&link)
        .unwrap()
        .file_type()
        .is_symlink());
    assert!(manifest_inputs(&real)[0].ends_with("triad.mcap"));
    assert_complete(&real);

    let relabelled = run([
        "annotate".as_ref(),
        link.as_os_str(),
        "--pitch-threshold".as_ref(),
        "150".as_ref(),
    ]);
    assert_eq!(exit_code(&relabelled), 0, "{}", stderr(&relabelled));
    assert!(fs::symlink_metadata(&link)
        .unwrap()
        .file_type()
        .is_symlink());
    assert_eq!(
        read_json(&real.join("manifest.json"))["labels"]["theta"],
        150.0
    );

    // A link to a path not there yet: the dataset is made there.
    let ahead = dir.path().join("ahead");
    std::os::unix::fs::symlink("store/later", &ahead).unwrap();
    let made = convert(&[&fixture("dyad.mcap")], &ahead, &[]);
    assert_eq!(exit_code(&made), 0, "{}", stderr(&made));
    assert!(fs::symlink_metadata(&ahead)
        .unwrap()
        .file_type()
        .is_symlink());
    assert_complete(&store.join("later"));

    assert_eq!(names_in(dir.path()), vec!["ahead", "dataset", "store"]);
    assert_eq!(names_in(&store), vec!["dataset", "later"]);
}

#[test]
fn two_converts_into_one_absent_out_one_succeeds_and_the_other_names_it() {
    let dir = tempfile::tempdir().unwrap();
    let sessions = batch(dir.path());
    let out = dir.path().join("dataset");
    // Into the absent --out, then both with --force onto the dataset the first round made.
    for extra in [&[][..], &["--force"][..]] {
        let start = || {
            tgm()
                .args(["convert".as_ref(), sessions.as_os_str(), "--out".as_ref()])
                .arg(&out)
                .args(extra)
                .stdout(std::process::Stdio::piped())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap()
        };
        let (first, second) = (start(), start());
        let pids = [first.id(), second.id()];
        let outputs = [
            first.wait_with_output().unwrap(),
            second.wait_with_output().unwrap(),
        ];
        let codes: Vec<i32> = outputs.iter().map(exit_code).collect();
        let winner = codes
            .iter()
            .position(|&code| code == 0)
            .unwrap_or_else(|| panic!("exit codes {codes:?}"));
        let loser = 1 - winner;
        assert_eq!(codes[loser], 1, "exit codes {codes:?}");
        let message = stderr(&outputs[loser]);
        assert!(
            message.contains(&format!(
                "being written by another tgm (pid {} on host",
                pids[winner]
            )),
            "{message}"
        );
        assert_complete(&out);
        assert_eq!(manifest_inputs(&out).len(), 2);
        assert_eq!(names_in(dir.path()), vec!["dataset", "sessions"]);
    }
}

#[test]
fn a_held_lock_is_reported_with_its_holder() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("dataset");
    assert_eq!(exit_code(&convert(&[&fixture("dyad.mcap")], &out, &[])), 0);
    let before = dataset_bytes(&out);
    let lock = hold_lock(&out, "lab-3");
    let holder = format!("pid {} on host lab-3", std::process::id());
    let refused = convert(&[&fixture("triad.mcap")], &out, &["--force"]);
    assert_eq!(exit_code(&refused), 1);
    assert!(stderr(&refused).contains(&holder), "{}", stderr(&refused));
    let annotate = run(["annotate".as_ref(), out.as_os_str()]);
    assert_eq!(exit_code(&annotate), 1);
    assert!(stderr(&annotate).contains(&holder), "{}", stderr(&annotate));
    assert_eq!(dataset_bytes(&out), before);
    drop(lock);
}

#[test]
fn a_stale_lock_and_the_staging_folder_of_its_dead_run_are_taken_over() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("dataset");
    // The lock file of a run that died, and its staging folder. The folder is named with the
    // pid of a process that is alive (init): only the free lock says that its run is gone.
    fs::write(
        dir.path().join(".dataset.tgm-lock"),
        "host=elsewhere\npid=1\n",
    )
    .unwrap();
    let staging = dir.path().join(".dataset.tgm-staging-1");
    fs::create_dir(&staging).unwrap();
    fs::write(staging.join("graphs.parquet"), "half written").unwrap();
    let output = convert(&[&fixture("dyad.mcap")], &out, &[]);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    assert!(
        stderr(&output).contains("taking over the lock"),
        "{}",
        stderr(&output)
    );
    assert!(
        stderr(&output).contains("pid 1 on host elsewhere"),
        "{}",
        stderr(&output)
    );
    assert_complete(&out);
    assert_eq!(names_in(dir.path()), vec!["dataset"]);
}

/// The state a run killed between its two renames leaves: the dataset only under its replaced
/// name, no lock held.
fn move_aside(out: &Path) -> PathBuf {
    let aside = out.with_file_name(".dataset.tgm-replaced-999999");
    fs::rename(out, &aside).unwrap();
    aside
}

#[test]
fn every_command_that_reads_a_dataset_restores_one_left_moved_aside() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("dataset");
    let (dyad, triad) = (fixture("dyad.mcap"), fixture("triad.mcap"));
    assert_eq!(exit_code(&convert(&[&dyad, &triad], &out, &[])), 0);
    let original = dataset_bytes(&out);
    let exported = dir.path().join("exported");
    let splits = dir.path().join("splits.json");
    let commands: [Vec<OsString>; 4] = [
        vec!["annotate".into(), out.clone().into()],
        vec!["stats".into(), out.clone().into()],
        vec![
            "split".into(),
            out.clone().into(),
            "--scheme".into(),
            "kfold".into(),
            "--folds".into(),
            "2".into(),
            "--seed".into(),
            "1".into(),
            "--out".into(),
            splits.clone().into(),
        ],
        vec![
            "export".into(),
            "legacy".into(),
            out.clone().into(),
            "--out".into(),
            exported.clone().into(),
            "--variant".into(),
            "who".into(),
        ],
    ];
    for command in &commands {
        let aside = move_aside(&out);
        let output = run(command);
        assert_eq!(exit_code(&output), 0, "{command:?}: {}", stderr(&output));
        assert!(
            stderr(&output).contains("restoring"),
            "{command:?}: {}",
            stderr(&output)
        );
        assert!(!aside.exists());
        // annotate with the dataset mean relabels to the same bytes.
        assert_eq!(dataset_bytes(&out), original, "{command:?}");
    }
    assert!(splits.exists());
    assert!(exported.join("session_order.txt").exists());
    assert_eq!(
        names_in(dir.path()),
        vec!["dataset", "exported", "splits.json"]
    );
}

#[test]
fn a_dataset_moved_aside_by_a_run_still_going_is_reported_not_touched() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("dataset");
    assert_eq!(exit_code(&convert(&[&fixture("dyad.mcap")], &out, &[])), 0);
    let aside = move_aside(&out);
    let lock = hold_lock(&out, "lab-3");
    let holder = format!("pid {} on host lab-3", std::process::id());
    for command in [
        vec![OsString::from("annotate"), out.clone().into()],
        vec![
            "split".into(),
            out.clone().into(),
            "--scheme".into(),
            "kfold".into(),
            "--seed".into(),
            "1".into(),
            "--out".into(),
            dir.path().join("splits.json").into(),
        ],
        vec![
            "export".into(),
            "legacy".into(),
            out.clone().into(),
            "--out".into(),
            dir.path().join("exported").into(),
            "--variant".into(),
            "who".into(),
        ],
    ] {
        let output = run(&command);
        assert_eq!(exit_code(&output), 1, "{command:?}");
        assert!(
            stderr(&output).contains(&holder),
            "{command:?}: {}",
            stderr(&output)
        );
        assert!(aside.exists() && !out.exists());
    }
    drop(lock);
}

#[test]
fn export_force_replaces_only_an_exported_tree() {
    let dir = tempfile::tempdir().unwrap();
    let dataset = dir.path().join("dataset");
    assert_eq!(
        exit_code(&convert(&[&fixture("triad.mcap")], &dataset, &[])),
        0
    );
    let export = |out: &Path| {
        run([
            "export".as_ref(),
            "legacy".as_ref(),
            dataset.as_os_str(),
            "--out".as_ref(),
            out.as_os_str(),
            "--variant".as_ref(),
            "who".as_ref(),
            "--force".as_ref(),
        ])
    };
    // A copy of the authors' `csv/` folder: an order file beside `raw/`, not an export.
    let released = dir.path().join("csv");
    fs::create_dir_all(released.join("raw/annotated_data_brainstorming/s1")).unwrap();
    fs::write(released.join("session_order.txt"), "s1\n").unwrap();
    fs::write(
        released.join("raw/annotated_data_brainstorming/s1/state_action_pairs.csv"),
        "released",
    )
    .unwrap();
    let refused = export(&released);
    assert_eq!(exit_code(&refused), 1, "{}", stderr(&refused));
    assert!(
        stderr(&refused).contains("not a tree written by tgm export legacy"),
        "{}",
        stderr(&refused)
    );
    assert_eq!(
        fs::read_to_string(
            released.join("raw/annotated_data_brainstorming/s1/state_action_pairs.csv")
        )
        .unwrap(),
        "released"
    );

    let exported = dir.path().join("exported");
    assert_eq!(exit_code(&export(&exported)), 0);
    let replaced = export(&exported);
    assert_eq!(exit_code(&replaced), 0, "{}", stderr(&replaced));
    assert!(exported.join("session_order.txt").exists());
}

/// Writes a folder at `out` the way a run replaces its output: aside, then two renames, then
/// the old one removed; its files `a` and `b` both hold `text`.
fn replace_with(out: &Path, text: &str) {
    let staging = out.with_file_name(".dataset.tgm-staging-1");
    fs::create_dir(&staging).unwrap();
    fs::write(staging.join("a"), text).unwrap();
    fs::write(staging.join("b"), text).unwrap();
    let aside = out.with_file_name(".dataset.tgm-replaced-1");
    let replacing = out.exists();
    if replacing {
        fs::rename(out, &aside).unwrap();
    }
    fs::rename(&staging, out).unwrap();
    if replacing {
        fs::remove_dir_all(&aside).unwrap();
    }
}

#[test]
fn a_read_that_a_replacement_overlaps_is_done_again_on_the_new_version() {
    use tgm::dataset::staging::{read_one_version, DATASET};
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("dataset");
    replace_with(&out, "old");
    let mut reads = Vec::new();
    let read = read_one_version(&out, &DATASET, || {
        let a = fs::read_to_string(out.join("a"))?;
        if reads.is_empty() {
            // Another run replaces the output between the reader's two files.
            replace_with(&out, "new");
        }
        let b = fs::read_to_string(out.join("b"))?;
        reads.push((a.clone(), b.clone()));
        Ok((a, b))
    })
    .unwrap();
    assert_eq!(read, ("new".to_string(), "new".to_string()));
    assert_eq!(
        reads,
        [("old", "new"), ("new", "new")].map(|(a, b)| (a.to_string(), b.to_string()))
    );
    assert_eq!(names_in(dir.path()), ["dataset"]);
}

#[test]
fn a_read_that_a_replacement_overlaps_every_time_fails_naming_the_output() {
    use tgm::dataset::staging::{read_one_version, DATASET, READ_ATTEMPTS};
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("dataset");
    replace_with(&out, "0");
    let mut reads = 0;
    let error = read_one_version(&out, &DATASET, || {
        reads += 1;
        replace_with(&out, &reads.to_string());
        // A read cut short by the swap fails; that failure is not the one reported.
        fs::read_to_string(out.join("missing")).map_err(anyhow::Error::from)
    })
    .unwrap_err();
    assert_eq!(reads, READ_ATTEMPTS);
    let message = format!("{error:#}");
    assert!(
        message.contains(&out.display().to_string()) && message.contains("was replaced"),
        "{message}"
    );
}

/// `tgm stats` while `tgm annotate` relabels the dataset again and again, with one rule and
/// then the other: every report is the one of a single version, the statistics of one rule's
/// labels beside that rule's name (run one after the other, they differ in both).
#[test]
fn stats_read_while_annotate_replaces_the_dataset_are_those_of_one_version() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("dataset");
    let (dyad, triad) = (fixture("dyad.mcap"), fixture("triad.mcap"));
    assert_eq!(exit_code(&convert(&[&dyad, &triad], &out, &[])), 0);
    let stats = || run(["stats".as_ref(), out.as_os_str(), "--json".as_ref()]);
    let annotate = |rule: &str| {
        let output = run([
            "annotate".as_ref(),
            out.as_os_str(),
            "--rule".as_ref(),
            rule.as_ref(),
        ]);
        assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    };
    let rules = ["paper-literal", "tgm-brainstorm-v1"];
    let mut expected = Vec::new();
    for rule in rules {
        annotate(rule);
        expected.push(stdout(&stats()));
    }
    assert_ne!(expected[0], expected[1]);
    let stop = std::sync::atomic::AtomicBool::new(false);
    let reports = std::thread::scope(|scope| {
        scope.spawn(|| {
            for rule in rules.iter().cycle() {
                if stop.load(std::sync::atomic::Ordering::Relaxed) {
                    break;
                }
                annotate(rule);
            }
        });
        let reports: Vec<_> = (0..40).map(|_| stats()).collect();
        stop.store(true, std::sync::atomic::Ordering::Relaxed);
        reports
    });
    for report in reports {
        assert_eq!(exit_code(&report), 0, "{}", stderr(&report));
        assert!(
            expected.contains(&stdout(&report)),
            "a report mixing two versions:\n{}",
            stdout(&report)
        );
    }
}

/// A run killed while it removes the dataset it replaced (file by file) leaves that folder half
/// removed, under a name no run puts back: even once the new dataset is gone too, a reader finds
/// no dataset rather than the half one, and the next run removes it.
#[test]
fn a_replaced_dataset_cut_short_while_being_removed_is_never_put_back() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("dataset");
    assert_eq!(exit_code(&convert(&[&fixture("dyad.mcap")], &out, &[])), 0);
    let removing = out.with_file_name(".dataset.tgm-removing-999999");
    fs::rename(&out, &removing).unwrap();
    fs::remove_file(removing.join("graphs.parquet")).unwrap();
    let stats = run(["stats".as_ref(), out.as_os_str()]);
    assert_eq!(exit_code(&stats), 1);
    assert!(!stderr(&stats).contains("restoring"), "{}", stderr(&stats));
    assert!(!out.exists());
    assert_eq!(exit_code(&convert(&[&fixture("dyad.mcap")], &out, &[])), 0);
    assert_complete(&out);
    assert_eq!(names_in(dir.path()), ["dataset"]);
}

/// A folder under a moved-aside name that is no dataset (not one tgm moved there) is left as it
/// is, never put in the dataset's place: a reader finds no dataset, a run writes a new one.
#[test]
fn a_folder_of_yours_under_a_moved_aside_name_is_never_put_back() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("dataset");
    let yours = out.with_file_name(".dataset.tgm-replaced-999999");
    fs::create_dir(&yours).unwrap();
    fs::write(yours.join("notes.txt"), "mine").unwrap();
    let stats = run(["stats".as_ref(), out.as_os_str()]);
    assert_eq!(exit_code(&stats), 1, "{}", stderr(&stats));
    assert!(!out.exists());
    assert_eq!(exit_code(&convert(&[&fixture("dyad.mcap")], &out, &[])), 0);
    assert_complete(&out);
    assert_eq!(fs::read_to_string(yours.join("notes.txt")).unwrap(), "mine");
}
