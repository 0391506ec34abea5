//! `s3://` inputs and outputs against a local S3-compatible server: moto's (PyPI's
//! `moto[server]`), started by each test on a free port, with boto3 (the AWS SDK for Python) as
//! the independent client that puts the recordings in and takes the datasets out. Faults come
//! from `tests/python/s3_fault_proxy.py` in front of it: some requests answered 503 or cut,
//! every request failing, one object unreadable, every upload slow enough to be killed halfway.

mod common;

use common::s3::*;
use common::*;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// `tgm` talking to `server`, with no credentials but the test's (no shared files).
fn tgm_s3(server: &Service, home: &Path) -> Command {
    s3_env(tgm(), server, home)
}

/// `command` with the environment of [`tgm_s3`].
fn s3_env(mut command: Command, server: &Service, home: &Path) -> Command {
    for variable in [
        "AWS_PROFILE",
        "AWS_SESSION_TOKEN",
        "AWS_ENDPOINT",
        "AWS_DEFAULT_REGION",
        "AWS_CONFIG_FILE",
        "AWS_SHARED_CREDENTIALS_FILE",
    ] {
        command.env_remove(variable);
    }
    command
        .env("HOME", home)
        .env("TMPDIR", home)
        .env("AWS_ACCESS_KEY_ID", ACCESS_KEY)
        .env("AWS_SECRET_ACCESS_KEY", SECRET_KEY)
        .env("AWS_REGION", "us-east-1")
        .env("AWS_ENDPOINT_URL", server.endpoint())
        .env("AWS_ALLOW_HTTP", "true");
    command
}

fn output_of(command: &mut Command) -> Output {
    command.output().expect("the tgm binary runs")
}

/// A simulated batch of five sessions plus one that is left out (no session record), in a
/// folder `rec`, and the same files in the bucket under `rec/` (with the simulator's
/// ground-truth JSON beside them, which is no recording).
fn batch(server: &Service, dir: &Path) -> PathBuf {
    let sessions = dir.join("rec");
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
    std::fs::copy(
        fixture("broken/no_session.mcap"),
        sessions.join("no_session.mcap"),
    )
    .unwrap();
    let output = s3_client(
        server,
        &["put", sessions.to_str().unwrap(), "s3://lab/rec/"],
    );
    assert!(output.status.success(), "{}", stderr(&output));
    sessions
}

/// The plain local convert of `sessions`: the bytes every other way must give.
fn local_dataset(sessions: &Path, out: &Path, extra: &[&str]) -> Vec<Vec<u8>> {
    let output = convert(&[sessions], out, extra);
    assert_eq!(exit_code(&output), 3, "{}", stderr(&output));
    dataset_bytes(out)
}

/// Run `count` shards of `s3://lab/rec/` at once into `parts` through `server`, then merge them
/// into `out`; both through `server`.
fn shards_and_merge(server: &Service, home: &Path, count: u32, parts: &str, out: &str) {
    let children: Vec<Child> = (0..count)
        .map(|index| {
            tgm_s3(server, home)
                .args(["convert", "s3://lab/rec/", "--parts", parts])
                .args(["--shard", &format!("{index}/{count}")])
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .expect("the tgm binary runs")
        })
        .collect();
    for child in children {
        let output = child.wait_with_output().unwrap();
        assert!(
            [0, 3].contains(&exit_code(&output)),
            "a shard of {count}: {}",
            stderr(&output)
        );
    }
    let output = output_of(
        tgm_s3(server, home)
            .args(["merge", parts, "--out", out])
            .args(["--shards", &count.to_string()]),
    );
    assert_eq!(exit_code(&output), 3, "{}", stderr(&output));
}

#[test]
fn shards_with_inputs_and_parts_in_object_storage_merge_into_the_bytes_of_one_local_convert() {
    let Some(server) = moto() else { return };
    let dir = tempfile::tempdir().unwrap();
    let sessions = batch(&server, dir.path());
    let expected = local_dataset(&sessions, &dir.path().join("local"), &[]);

    // A plain convert from object storage into object storage.
    let output = output_of(tgm_s3(&server, dir.path()).args([
        "convert",
        "s3://lab/rec/",
        "-o",
        "s3://lab/plain/",
    ]));
    assert_eq!(exit_code(&output), 3, "{}", stderr(&output));
    let plain = download(&server, "s3://lab/plain/", &dir.path().join("plain"));
    assert!(plain == expected, "s3 convert differs from the local one");
    // Complete: the dataset's files and nothing else (the upload's marker is gone).
    let mut files = keys(&server, "s3://lab/plain/");
    files.sort();
    let mut wanted: Vec<String> = DATASET_FILES.iter().map(|f| f.to_string()).collect();
    wanted.sort();
    assert_eq!(files, wanted);
    // And the local staging it was built in is gone (TMPDIR is the test's folder).
    let staged: Vec<_> = std::fs::read_dir(dir.path().join("tgm-uploads"))
        .unwrap()
        .collect();
    assert!(staged.is_empty(), "{staged:?}");

    for count in [1, 2, 4] {
        let parts = format!("s3://lab/parts-{count}/");
        let out = format!("s3://lab/merged-{count}/");
        shards_and_merge(&server, dir.path(), count, &parts, &out);
        let merged = download(&server, &out, &dir.path().join(format!("merged-{count}")));
        assert!(
            merged == expected,
            "{count} shards: the merged dataset differs from the local convert"
        );
        let width = count.to_string().len();
        let part_jsons = keys(&server, &parts)
            .into_iter()
            .filter(|key| key.ends_with("/part.json"))
            .count();
        assert_eq!(part_jsons, count as usize, "{:?}", keys(&server, &parts));
        assert!(keys(&server, &parts)
            .iter()
            .any(|key| key == &format!("part-{:0width$}-of-{count}/part.json", 0)));
    }

    // Manifest paths relative to an input root one level up: the same objects and the same
    // files give the same names (`rec/...`) and so the same bytes.
    let local_rooted = local_dataset(
        &sessions,
        &dir.path().join("local-rooted"),
        &["--input-root", dir.path().to_str().unwrap()],
    );
    let output = output_of(tgm_s3(&server, dir.path()).args([
        "convert",
        "s3://lab/rec/",
        "--input-root",
        "s3://lab/",
        "-o",
        "s3://lab/rooted/",
    ]));
    assert_eq!(exit_code(&output), 3, "{}", stderr(&output));
    let rooted = download(&server, "s3://lab/rooted/", &dir.path().join("rooted"));
    assert!(rooted == local_rooted);
    let manifest = read_json(&dir.path().join("rooted/manifest.json"));
    assert_eq!(manifest["inputs"][0]["path"], "rec/no_session.mcap");
}

#[test]
fn retries_carry_shards_and_merge_through_a_server_that_fails_every_third_request() {
    let Some(server) = moto() else { return };
    let dir = tempfile::tempdir().unwrap();
    let sessions = batch(&server, dir.path());
    let expected = local_dataset(&sessions, &dir.path().join("local"), &[]);
    let log = dir.path().join("proxy.log");
    let flaky = proxy(&server, &["--fail-every", "3", "--fault", "mixed"], &log);
    shards_and_merge(
        &flaky,
        dir.path(),
        2,
        "s3://lab/flaky-parts/",
        "s3://lab/flaky/",
    );
    // Read back past the proxy, from the server itself.
    let merged = download(&server, "s3://lab/flaky/", &dir.path().join("flaky"));
    assert!(merged == expected);
    let log = std::fs::read_to_string(&log).unwrap();
    let count = |outcome: &str| log.lines().filter(|l| l.ends_with(outcome)).count();
    // Every third request failed, half of them answered 503 and half cut off, and every one
    // was retried: the batch went through all the same.
    assert!(count(" 503") >= 5 && count(" dropped") >= 5, "{log}");
    assert_eq!(
        count(" 503") + count(" dropped"),
        log.lines().count() / 3,
        "{log}"
    );
}

#[test]
fn a_server_that_always_fails_is_named_and_leaves_no_dataset_and_no_secret_in_the_log() {
    let Some(server) = moto() else { return };
    let dir = tempfile::tempdir().unwrap();
    let sessions = batch(&server, dir.path());
    let log = dir.path().join("proxy.log");
    let broken = proxy(&server, &["--always-fail"], &log);

    // Local inputs, the output in object storage: the upload fails, exit 1.
    let output = output_of(
        tgm_s3(&broken, dir.path())
            .args(["-vv", "convert"])
            .arg(&sessions)
            .args(["-o", "s3://lab/never/"]),
    );
    let message = stderr(&output);
    assert_eq!(exit_code(&output), 1, "{message}");
    assert!(message.contains("s3://lab/never"), "{message}");
    assert!(message.contains("503"), "{message}");
    assert!(!message.contains(SECRET_KEY), "{message}");
    assert!(keys(&server, "s3://lab/never/").is_empty());
    // Every request was retried before giving up (the first listing: 1 + 6 attempts).
    let attempts = std::fs::read_to_string(&log).unwrap().lines().count();
    assert_eq!(attempts, 7, "{}", std::fs::read_to_string(&log).unwrap());

    // Inputs in object storage that cannot be listed: nothing to convert, exit 1.
    let out = dir.path().join("from-broken");
    let output = output_of(
        tgm_s3(&broken, dir.path())
            .args(["-vv", "convert", "s3://lab/rec/", "-o"])
            .arg(&out),
    );
    let message = stderr(&output);
    assert_eq!(exit_code(&output), 1, "{message}");
    assert!(message.contains("s3://lab/rec"), "{message}");
    assert!(!message.contains(SECRET_KEY), "{message}");
    assert!(!out.exists());
}

#[test]
fn an_object_that_cannot_be_read_is_a_skipped_session() {
    let Some(server) = moto() else { return };
    let dir = tempfile::tempdir().unwrap();
    batch(&server, dir.path());
    let unreadable = "sim-s11-g4.mcap";
    let log = dir.path().join("proxy.log");
    let proxy = proxy(&server, &["--fail-path", unreadable], &log);
    let out = dir.path().join("dataset");
    let output = output_of(
        tgm_s3(&proxy, dir.path())
            .args(["convert", "s3://lab/rec/", "-o"])
            .arg(&out),
    );
    let message = stderr(&output);
    assert_eq!(exit_code(&output), 3, "{message}");
    assert!(
        message.contains(&format!("s3://lab/rec/{unreadable}")),
        "{message}"
    );
    assert!(!message.contains(SECRET_KEY), "{message}");
    let manifest = read_json(&out.join("manifest.json"));
    let entry = manifest["inputs"]
        .as_array()
        .unwrap()
        .iter()
        .find(|input| input["path"] == unreadable)
        .expect("the unreadable input is listed");
    assert_eq!(entry["status"], "skipped");
    assert!(
        entry["skip_reason"].as_str().unwrap().contains("503"),
        "{entry}"
    );
    let converted = manifest["inputs"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|input| input["status"] == "converted")
        .count();
    assert_eq!(converted, 4);
}

#[test]
fn a_kill_during_the_upload_leaves_no_manifest_and_the_next_run_completes_it() {
    let Some(server) = moto() else { return };
    let dir = tempfile::tempdir().unwrap();
    let sessions = batch(&server, dir.path());
    let expected = local_dataset(&sessions, &dir.path().join("local"), &[]);
    let log = dir.path().join("proxy.log");
    let slow = proxy(&server, &["--delay-put", "0.5"], &log);
    let mut child = tgm_s3(&slow, dir.path())
        .arg("convert")
        .arg(&sessions)
        .args(["-o", "s3://lab/killed/"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Killed once the marker and two of the dataset's objects are up.
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        let puts = std::fs::read_to_string(&log)
            .unwrap_or_default()
            .lines()
            .filter(|line| line.contains(" PUT /lab/killed/") && line.ends_with(" 200"))
            .count();
        if puts >= 3 {
            break;
        }
        assert!(Instant::now() < deadline, "the upload did not start");
        assert!(
            child.try_wait().unwrap().is_none(),
            "tgm ended before it was killed"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let left = keys(&server, "s3://lab/killed/");
    assert!(left.len() >= 3, "{left:?}");
    assert!(!left.iter().any(|key| key == "manifest.json"), "{left:?}");

    // The next run takes over what the killed one left (its marker names it), without --force.
    let output = output_of(
        tgm_s3(&server, dir.path())
            .arg("convert")
            .arg(&sessions)
            .args(["-o", "s3://lab/killed/"]),
    );
    assert_eq!(exit_code(&output), 3, "{}", stderr(&output));
    assert!(
        stderr(&output).contains("interrupted upload"),
        "{}",
        stderr(&output)
    );
    let done = download(&server, "s3://lab/killed/", &dir.path().join("done"));
    assert!(done == expected);
    assert_eq!(keys(&server, "s3://lab/killed/").len(), DATASET_FILES.len());

    // A complete dataset is replaced only with --force.
    let again = || {
        let mut command = tgm_s3(&server, dir.path());
        command
            .arg("convert")
            .arg(&sessions)
            .args(["-o", "s3://lab/killed/"]);
        command
    };
    let output = output_of(&mut again());
    assert_eq!(exit_code(&output), 1);
    assert!(stderr(&output).contains("--force"), "{}", stderr(&output));
    let output = output_of(again().arg("--force"));
    assert_eq!(exit_code(&output), 3, "{}", stderr(&output));
    assert_eq!(keys(&server, "s3://lab/killed/").len(), DATASET_FILES.len());

    // An object tgm did not write is never replaced, even with --force.
    let mine = dir.path().join("notes.txt");
    std::fs::write(&mine, "mine").unwrap();
    let output = s3_client(
        &server,
        &[
            "put-file",
            mine.to_str().unwrap(),
            "s3://lab/killed/notes.txt",
        ],
    );
    assert!(output.status.success(), "{}", stderr(&output));
    let output = output_of(again().arg("--force"));
    assert_eq!(exit_code(&output), 1);
    assert!(
        stderr(&output).contains("s3://lab/killed/notes.txt"),
        "{}",
        stderr(&output)
    );
    let left = keys(&server, "s3://lab/killed/");
    assert!(
        left.iter().any(|key| key == "notes.txt") && left.len() == 7,
        "{left:?}"
    );
}

#[test]
fn the_gnu_parallel_recipe_runs_on_object_storage_as_it_is() {
    let Some(server) = moto() else { return };
    if Command::new("parallel").arg("--version").output().is_err() {
        skip(
            "GNU parallel is not installed",
            "run `apt-get install parallel`",
        );
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let sessions = batch(&server, dir.path());
    let expected = local_dataset(&sessions, &dir.path().join("local"), &[]);
    let bin = Path::new(env!("CARGO_BIN_EXE_tgm")).parent().unwrap();
    let mut path = vec![bin.to_path_buf()];
    path.extend(std::env::split_paths(
        &std::env::var_os("PATH").unwrap_or_default(),
    ));
    // The recipe as it is, with s3:// URLs for its folders.
    let output = s3_env(Command::new("sh"), &server, dir.path())
        .arg(repo().join("examples/batch/parallel.sh"))
        .env("PATH", std::env::join_paths(path).unwrap())
        .env_remove("TGM_LOG")
        .env("TGM_SHARDS", "2")
        .env("TGM_INPUTS", "s3://lab/rec/")
        .env("TGM_PARTS", "s3://lab/recipe-parts/")
        .env("TGM_DATASET", "s3://lab/recipe-dataset/")
        .output()
        .expect("sh runs");
    assert_eq!(exit_code(&output), 3, "{}", stderr(&output));
    let merged = download(
        &server,
        "s3://lab/recipe-dataset/",
        &dir.path().join("recipe"),
    );
    assert!(merged == expected);
}

#[test]
fn credentials_region_and_endpoint_come_from_the_profile_in_the_shared_files() {
    let Some(server) = moto() else { return };
    let dir = tempfile::tempdir().unwrap();
    batch(&server, dir.path());
    let log = dir.path().join("proxy.log");
    let proxy = proxy(&server, &[], &log);
    let home = dir.path().join("home");
    std::fs::create_dir_all(home.join(".aws")).unwrap();
    let profile_secret = "profileSecret/0123456789abcdefghijklmnopqrstu";
    std::fs::write(
        home.join(".aws/credentials"),
        format!(
            "[default]\naws_access_key_id = AKIADEFAULT000000000\n\
             aws_secret_access_key = defaultSecret0123456789\n\n\
             [lab]\naws_access_key_id = AKIAPROFILELAB000001\n\
             aws_secret_access_key = {profile_secret}\n"
        ),
    )
    .unwrap();
    std::fs::write(
        home.join(".aws/config"),
        format!(
            "[default]\nregion = us-east-1\n[profile lab]\nregion = eu-west-1\n\
             endpoint_url = {}\n",
            proxy.endpoint()
        ),
    )
    .unwrap();
    let with_profile = |profile: &str| {
        let mut command = tgm();
        for (variable, _) in std::env::vars() {
            if variable.starts_with("AWS_") {
                command.env_remove(variable);
            }
        }
        command
            .env("HOME", &home)
            .env("TMPDIR", &home)
            .env("AWS_PROFILE", profile)
            .env("AWS_ALLOW_HTTP", "true")
            .args(["convert", "s3://lab/rec/", "-o", "s3://lab/from-profile/"]);
        command
    };
    let output = output_of(&mut with_profile("lab"));
    assert_eq!(exit_code(&output), 3, "{}", stderr(&output));
    assert!(!stderr(&output).contains(profile_secret));
    // Every request went to the config's endpoint, signed with the profile's key for its region.
    let log = std::fs::read_to_string(&log).unwrap();
    assert!(log.lines().count() > 10, "{log}");
    for line in log.lines() {
        assert!(
            line.contains(" AKIAPROFILELAB000001/") && line.contains("/eu-west-1/s3/"),
            "{line}"
        );
    }
    assert!(keys(&server, "s3://lab/from-profile/").contains(&"manifest.json".to_string()));

    let output = output_of(&mut with_profile("nosuch"));
    assert_eq!(exit_code(&output), 1);
    assert!(
        stderr(&output).contains("AWS_PROFILE=nosuch"),
        "{}",
        stderr(&output)
    );
}

#[test]
fn damaged_recordings_read_from_object_storage_give_the_bytes_of_the_same_files_read_locally() {
    let Some(server) = moto() else { return };
    let dir = tempfile::tempdir().unwrap();
    // Cut, bit-flipped, zeroed, absurd lengths: the reader resumes at indexed chunks by seeking,
    // stops early, or skips chunks, and the hash takes what the reads did not cover.
    let broken = repo().join("fixtures/broken");
    let output = s3_client(
        &server,
        &["put", broken.to_str().unwrap(), "s3://lab/broken/"],
    );
    assert!(output.status.success(), "{}", stderr(&output));
    let local = dir.path().join("local");
    let output = convert(&[&broken], &local, &[]);
    assert_eq!(exit_code(&output), 3, "{}", stderr(&output));
    let out = dir.path().join("from-s3");
    let output = output_of(
        tgm_s3(&server, dir.path())
            .args(["convert", "s3://lab/broken/", "-o"])
            .arg(&out),
    );
    assert_eq!(exit_code(&output), 3, "{}", stderr(&output));
    assert!(dataset_bytes(&out) == dataset_bytes(&local));
}

#[test]
fn urls_that_name_no_storage_tgm_writes_are_refused_before_any_request() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    for bad in [
        "gs://lab/rec/",
        "s3://x/rec/",
        "s3://lab/a/../b",
        "file://host/rec",
    ] {
        let output = run([
            "convert".as_ref(),
            bad.as_ref(),
            "-o".as_ref(),
            out.as_os_str(),
        ]);
        assert_eq!(exit_code(&output), 2, "{bad}: {}", stderr(&output));
        assert!(stderr(&output).contains(bad), "{}", stderr(&output));
    }
    // One batch is all local or all in object storage: its names are relative to one root.
    let output = run([
        "convert".as_ref(),
        fixture("dyad.mcap").as_os_str(),
        "s3://lab/rec/".as_ref(),
        "-o".as_ref(),
        out.as_os_str(),
    ]);
    assert_eq!(exit_code(&output), 1, "{}", stderr(&output));
    assert!(
        stderr(&output).contains("of one kind"),
        "{}",
        stderr(&output)
    );
    let output = run([
        "convert".as_ref(),
        "s3://lab/rec/".as_ref(),
        "--input-root".as_ref(),
        dir.path().as_os_str(),
        "-o".as_ref(),
        out.as_os_str(),
    ]);
    assert_eq!(exit_code(&output), 1, "{}", stderr(&output));
    assert!(
        stderr(&output).contains("not where the inputs are"),
        "{}",
        stderr(&output)
    );
    assert!(!out.exists());
}
