//! The recipes of `examples/`. The loading recipes of `examples/python/` (which the README points to), run on a converted
//! fixture dataset and checked against the contract by `tests/python/check_recipes.py`: the array
//! part (pyarrow + numpy, and polars) always, the torch part where torch_geometric / dgl are
//! installed (it reports itself skipped otherwise).

mod common;

use common::{
    convert, dataset_bytes, exit_code, fixture, python_with, read_json, repo, run, stderr,
};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

const MODULES: [&str; 3] = ["pyarrow", "numpy", "polars"];

#[test]
fn loading_recipes_build_the_contracts_arrays() {
    // Skips visibly without them, and fails in CI, which installs them (.ci/run).
    if !python_with(&MODULES) {
        return;
    }
    let work = tempfile::tempdir().expect("tempdir");
    let dataset = work.path().join("dataset");
    let inputs: Vec<String> = ["dyad.mcap", "triad.mcap", "group4.mcap"]
        .iter()
        .map(|name| fixture(name).display().to_string())
        .collect();
    let mut args = vec!["convert"];
    args.extend(inputs.iter().map(String::as_str));
    args.extend(["--out", dataset.to_str().expect("UTF-8 path")]);
    let output = run(&args);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));

    let output = std::process::Command::new("python3")
        .arg(repo().join("tests/python/check_recipes.py"))
        .arg(repo().join("examples/python"))
        .arg(&dataset)
        .output()
        .expect("python3 runs");
    let printed = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "{printed}\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
    eprintln!("{printed}");
    for recipe in ["load_polars.py", "load_pyg.py", "load_dgl.py"] {
        assert!(printed.contains(&format!("{recipe}: ")), "{printed}");
    }

    // The README shows these files, not recipes of its own that could drift from them.
    let readme = std::fs::read_to_string(repo().join("README.md")).expect("README");
    for recipe in [
        "load_polars.py",
        "load_pyg.py",
        "load_dgl.py",
        "tgm_arrays.py",
    ] {
        assert!(
            readme.contains(&format!("examples/python/{recipe}")),
            "README does not point to examples/python/{recipe}"
        );
    }
}

// ---------------------------------------------------------------------------------------------
// The batch-engine recipes of `examples/batch/` (README: Many machines), run as the engines
// would run them: each shard's command line with the engine's index variables set, the shards
// at once, then the merge, for 1, 2 and 4 shards; the dataset must be the bytes of one plain
// convert of the batch.

/// A simulated batch of six sessions and one input that is left out, and its plain conversion.
struct Batch {
    work: tempfile::TempDir,
    sessions: PathBuf,
    expected: Vec<Vec<u8>>,
}

fn batch() -> Batch {
    let work = tempfile::tempdir().expect("tempdir");
    let sessions = work.path().join("recordings");
    let output = run([
        "simulate".as_ref(),
        "--out".as_ref(),
        sessions.as_os_str(),
        "--groups".as_ref(),
        "2,3,4,2,3,4".as_ref(),
        "--minutes".as_ref(),
        "1".as_ref(),
        "--seed".as_ref(),
        "5".as_ref(),
    ]);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    std::fs::copy(
        fixture("broken/no_session.mcap"),
        sessions.join("no_session.mcap"),
    )
    .expect("copy");
    let plain = work.path().join("plain");
    let output = convert(&[&sessions], &plain, &[]);
    assert_eq!(exit_code(&output), 3, "{}", stderr(&output));
    let expected = dataset_bytes(&plain);
    Batch {
        work,
        sessions,
        expected,
    }
}

impl Batch {
    /// Where the recipe writes for `shards` shards: (parts, dataset).
    fn outputs(&self, engine: &str, shards: u32) -> (PathBuf, PathBuf) {
        let base = self.work.path().join(format!("{engine}-{shards}"));
        (base.join("parts"), base.join("dataset"))
    }
}

/// A command whose `tgm` is the binary under test.
fn with_tgm(mut command: Command) -> Command {
    let bin = Path::new(env!("CARGO_BIN_EXE_tgm"))
        .parent()
        .expect("the binary's folder")
        .to_path_buf();
    let path = std::env::var_os("PATH").unwrap_or_default();
    let mut dirs = vec![bin];
    dirs.extend(std::env::split_paths(&path));
    command
        .env("PATH", std::env::join_paths(dirs).expect("PATH"))
        .env_remove("TGM_LOG");
    command
}

/// Run every command at once; each must exit 0.
fn all_at_once(commands: Vec<Command>) {
    let children: Vec<_> = commands
        .into_iter()
        .map(|mut command| {
            command
                .stdout(Stdio::piped())
                .stderr(Stdio::piped())
                .spawn()
                .expect("spawn")
        })
        .collect();
    for child in children {
        let output = child.wait_with_output().expect("wait");
        assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    }
}

fn recipe(name: &str) -> PathBuf {
    repo().join("examples/batch").join(name)
}

#[test]
fn the_slurm_job_array_recipe_gives_the_bytes_of_one_convert() {
    let batch = batch();
    for shards in [1u32, 2, 4] {
        let (parts, dataset) = batch.outputs("slurm", shards);
        let tasks = (0..shards)
            .map(|task| {
                let mut command = with_tgm(Command::new("sh"));
                command
                    .arg(recipe("slurm-shard.sh"))
                    .env("SLURM_ARRAY_TASK_ID", task.to_string())
                    .env("SLURM_ARRAY_TASK_COUNT", shards.to_string())
                    .env("SLURM_CPUS_PER_TASK", "1")
                    .env("TGM_INPUTS", &batch.sessions)
                    .env("TGM_PARTS", &parts);
                command
            })
            .collect();
        all_at_once(tasks);
        let output = with_tgm(Command::new("sh"))
            .arg(recipe("slurm-merge.sh"))
            .env("TGM_PARTS", &parts)
            .env("TGM_SHARDS", shards.to_string())
            .env("TGM_DATASET", &dataset)
            .output()
            .expect("sh runs");
        // The left-out input: the merge reports the loss.
        assert_eq!(exit_code(&output), 3, "{}", stderr(&output));
        assert!(
            dataset_bytes(&dataset) == batch.expected,
            "{shards} Slurm tasks: the dataset differs from the plain convert"
        );
    }
}

#[test]
fn the_kubernetes_indexed_job_recipe_gives_the_bytes_of_one_convert() {
    // The Job is read by a YAML parser (PyYAML), as kubectl would read it.
    if !python_with(&["yaml"]) {
        return;
    }
    let read = Command::new("python3")
        .args([
            "-c",
            "import json, sys, yaml; print(json.dumps(yaml.safe_load(open(sys.argv[1]))))",
        ])
        .arg(recipe("kubernetes-job.yaml"))
        .output()
        .expect("python3 runs");
    assert!(read.status.success(), "{}", stderr(&read));
    let job: serde_json::Value = serde_json::from_slice(&read.stdout).expect("JSON");
    assert_eq!(job["kind"], "Job");
    assert_eq!(job["spec"]["completionMode"], "Indexed");
    let container = &job["spec"]["template"]["spec"]["containers"][0];
    let env: Vec<(String, String)> = container["env"]
        .as_array()
        .expect("env")
        .iter()
        .map(|pair| {
            let text = |key: &str| pair[key].as_str().expect("a string").to_string();
            (text("name"), text("value"))
        })
        .collect();
    let shards_in_job = env
        .iter()
        .find(|(name, _)| name == "TGM_SHARDS")
        .map(|(_, value)| value.clone())
        .expect("TGM_SHARDS");
    assert_eq!(job["spec"]["completions"].to_string(), shards_in_job);
    assert_eq!(job["spec"]["parallelism"].to_string(), shards_in_job);
    let argv = |container: &serde_json::Value| -> Vec<String> {
        container["command"]
            .as_array()
            .expect("command")
            .iter()
            .map(|arg| arg.as_str().expect("a string").to_string())
            .collect()
    };
    let shard_argv = argv(container);
    let merge_pod = read_json(&recipe("kubernetes-merge.json"));
    let merge_argv = argv(&merge_pod["spec"]["containers"][0]);

    let batch = batch();
    for shards in [1u32, 2, 4] {
        let (parts, dataset) = batch.outputs("kubernetes", shards);
        let pods = (0..shards)
            .map(|index| {
                let mut command = with_tgm(Command::new(&shard_argv[0]));
                command.args(&shard_argv[1..]).envs(env.iter().cloned());
                command
                    .env("JOB_COMPLETION_INDEX", index.to_string())
                    .env("TGM_SHARDS", shards.to_string())
                    .env("TGM_INPUTS", &batch.sessions)
                    .env("TGM_PARTS", &parts);
                command
            })
            .collect();
        all_at_once(pods);
        let output = with_tgm(Command::new(&merge_argv[0]))
            .args(&merge_argv[1..])
            .env("TGM_SHARDS", shards.to_string())
            .env("TGM_PARTS", &parts)
            .env("TGM_DATASET", &dataset)
            .output()
            .expect("the merge runs");
        assert_eq!(exit_code(&output), 3, "{}", stderr(&output));
        assert!(
            dataset_bytes(&dataset) == batch.expected,
            "{shards} pods: the dataset differs from the plain convert"
        );
    }
}

#[test]
fn the_gnu_parallel_recipe_gives_the_bytes_of_one_convert() {
    if Command::new("parallel").arg("--version").output().is_err() {
        common::skip(
            "GNU parallel is not installed",
            "run `apt-get install parallel`",
        );
        return;
    }
    let batch = batch();
    for shards in [1u32, 2, 4] {
        let (parts, dataset) = batch.outputs("parallel", shards);
        let output = with_tgm(Command::new("sh"))
            .arg(recipe("parallel.sh"))
            .env("TGM_SHARDS", shards.to_string())
            .env("TGM_INPUTS", &batch.sessions)
            .env("TGM_PARTS", &parts)
            .env("TGM_DATASET", &dataset)
            .output()
            .expect("sh runs");
        assert_eq!(exit_code(&output), 3, "{}", stderr(&output));
        assert!(
            dataset_bytes(&dataset) == batch.expected,
            "{shards} shards under GNU parallel: the dataset differs from the plain convert"
        );
    }
}

#[test]
fn the_readme_shows_the_batch_recipes() {
    let readme = std::fs::read_to_string(repo().join("README.md")).expect("README");
    for recipe in [
        "slurm-shard.sh",
        "slurm-merge.sh",
        "kubernetes-job.yaml",
        "kubernetes-merge.json",
        "parallel.sh",
    ] {
        assert!(
            readme.contains(&format!("examples/batch/{recipe}")),
            "README does not point to examples/batch/{recipe}"
        );
    }
}
