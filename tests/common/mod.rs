//! Shared helpers for the binary-driven integration tests.
#![allow(dead_code)]

pub mod s3;

use arrow::array::{Array, Float64Array, Int32Array, Int64Array, RecordBatch, StringArray};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn fixture(name: &str) -> PathBuf {
    repo().join("fixtures").join(name)
}

pub fn tgm() -> Command {
    let mut command = Command::new(env!("CARGO_BIN_EXE_tgm"));
    command.env_remove("TGM_LOG");
    command
}

/// Run `tgm` with arguments, returning its output (never panics on a non-zero exit).
pub fn run<I, S>(args: I) -> Output
where
    I: IntoIterator<Item = S>,
    S: AsRef<std::ffi::OsStr>,
{
    tgm().args(args).output().expect("the tgm binary runs")
}

/// `kind → count` of the diagnostics in one `tgm inspect --json` report.
pub fn diagnostic_counts(report: &serde_json::Value) -> std::collections::BTreeMap<String, u64> {
    report["diagnostics"]
        .as_array()
        .expect("diagnostics")
        .iter()
        .map(|d| {
            (
                d["kind"].as_str().expect("kind").to_owned(),
                d["count"].as_u64().expect("count"),
            )
        })
        .collect()
}

pub fn exit_code(output: &Output) -> i32 {
    output.status.code().unwrap_or(-1)
}

pub fn stderr(output: &Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

pub fn stdout(output: &Output) -> String {
    String::from_utf8_lossy(&output.stdout).into_owned()
}

/// All record batches of a Parquet file, concatenated.
pub fn read_table(path: &Path) -> RecordBatch {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let reader = ParquetRecordBatchReaderBuilder::try_new(file)
        .expect("parquet")
        .build()
        .expect("parquet");
    let batches: Vec<RecordBatch> = reader.map(|b| b.expect("batch")).collect();
    let schema = batches
        .first()
        .map(|b| b.schema())
        .expect("at least one batch");
    arrow::compute::concat_batches(&schema, &batches).expect("concat")
}

pub fn f64_column(batch: &RecordBatch, name: &str) -> Vec<Option<f64>> {
    let array = batch
        .column_by_name(name)
        .unwrap_or_else(|| panic!("column {name}"))
        .as_any()
        .downcast_ref::<Float64Array>()
        .unwrap_or_else(|| panic!("{name} is Float64"));
    (0..array.len())
        .map(|i| array.is_valid(i).then(|| array.value(i)))
        .collect()
}

pub fn i32_column(batch: &RecordBatch, name: &str) -> Vec<Option<i32>> {
    let array = batch
        .column_by_name(name)
        .unwrap_or_else(|| panic!("column {name}"))
        .as_any()
        .downcast_ref::<Int32Array>()
        .unwrap_or_else(|| panic!("{name} is Int32"));
    (0..array.len())
        .map(|i| array.is_valid(i).then(|| array.value(i)))
        .collect()
}

pub fn i64_column(batch: &RecordBatch, name: &str) -> Vec<Option<i64>> {
    let array = batch
        .column_by_name(name)
        .unwrap_or_else(|| panic!("column {name}"))
        .as_any()
        .downcast_ref::<Int64Array>()
        .unwrap_or_else(|| panic!("{name} is Int64"));
    (0..array.len())
        .map(|i| array.is_valid(i).then(|| array.value(i)))
        .collect()
}

pub fn str_column(batch: &RecordBatch, name: &str) -> Vec<Option<String>> {
    let array = batch
        .column_by_name(name)
        .unwrap_or_else(|| panic!("column {name}"))
        .as_any()
        .downcast_ref::<StringArray>()
        .unwrap_or_else(|| panic!("{name} is Utf8"));
    (0..array.len())
        .map(|i| array.is_valid(i).then(|| array.value(i).to_string()))
        .collect()
}

pub fn read_json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).expect("valid JSON")
}

/// Whether this is a CI run (`CI=true`), where a test may not skip for want of data or tools.
pub fn in_ci() -> bool {
    std::env::var("CI").is_ok_and(|value| value.eq_ignore_ascii_case("true") || value == "1")
}

/// A test that cannot run here: `missing` names what is absent, `provide` how to supply it. On a
/// user's machine the test returns after saying so; the message is written to stderr directly,
/// past the test harness's capture, so `make test` shows it. In CI it fails instead, so that a
/// green CI run has run every test.
pub fn skip(missing: &str, provide: &str) {
    let thread = std::thread::current();
    let test = thread.name().unwrap_or("a test");
    if in_ci() {
        panic!("{test}: {missing}; {provide} (CI=true: a skip is a failure)");
    }
    let _ = writeln!(
        std::io::stderr(),
        "SKIPPED {test}: {missing}; {provide} (with CI=true this fails)"
    );
}

/// The authors' released data (`TGM_RELEASED_DIR`, else `../shared/released` beside the
/// checkout). It has no licence, so the repository does not carry it; `None` (after [`skip`])
/// when it is not there. A `TGM_RELEASED_DIR` that names no folder is a mistake and fails.
pub fn released_dir() -> Option<PathBuf> {
    if let Some(dir) = std::env::var_os("TGM_RELEASED_DIR") {
        let dir = PathBuf::from(dir);
        assert!(
            dir.is_dir(),
            "TGM_RELEASED_DIR={} is not a folder",
            dir.display()
        );
        return Some(dir);
    }
    let dir = repo().join("../shared/released");
    if dir.is_dir() {
        Some(dir)
    } else {
        skip(
            &format!("the authors' released data is not at {}", dir.display()),
            "set TGM_RELEASED_DIR to the folder holding brainstorming_data_who_2-3 and \
             brainstorming_data_what_all_2-3",
        );
        None
    }
}

/// Whether python3 can import every module of `modules`; when not, [`skip`] says which are
/// missing (`.ci/run` installs them).
pub fn python_with(modules: &[&str]) -> bool {
    let probe = Command::new("python3")
        .args(["-c", &format!("import {}", modules.join(", "))])
        .output();
    let problem = match probe {
        Ok(output) if output.status.success() => return true,
        Ok(output) => {
            let stderr = String::from_utf8_lossy(&output.stderr);
            let last = stderr.trim().lines().last().unwrap_or("").to_owned();
            format!("python3 cannot import {} ({last})", modules.join(", "))
        }
        Err(error) => format!("python3 does not run ({error})"),
    };
    skip(
        &problem,
        &format!("run `python3 -m pip install {}`", pip_packages(modules)),
    );
    false
}

/// The pip packages that provide `modules` (`lz4` and `zstandard` come with `mcap`; Praat's
/// module is `praat-parselmouth`'s, WebRTC's VAD the wheels' build of `webrtcvad`).
fn pip_packages(modules: &[&str]) -> String {
    let mut packages: Vec<&str> = modules
        .iter()
        .map(|module| match *module {
            "lz4" | "zstandard" => "mcap",
            "mcap_ros2" => "mcap-ros2-support",
            "mcap_ros1" => "mcap-ros1-support",
            "parselmouth" => "praat-parselmouth",
            "webrtcvad" => "webrtcvad-wheels",
            "yaml" => "pyyaml",
            "moto" | "flask" | "werkzeug" => "moto[server]",
            other => other,
        })
        .collect();
    packages.sort_unstable();
    packages.dedup();
    packages.join(" ")
}

/// The files of a dataset whose bytes must not depend on how it was made.
pub const DATASET_FILES: [&str; 6] = [
    "graphs.parquet",
    "nodes.parquet",
    "edges.parquet",
    "manifest.json",
    "stats.json",
    "README.md",
];

/// `tgm convert INPUTS --out OUT EXTRA...`.
pub fn convert(inputs: &[&Path], out: &Path, extra: &[&str]) -> Output {
    let mut args: Vec<std::ffi::OsString> = vec!["convert".into()];
    args.extend(inputs.iter().map(|p| p.as_os_str().to_owned()));
    args.push("--out".into());
    args.push(out.as_os_str().to_owned());
    args.extend(extra.iter().map(|s| s.into()));
    run(args)
}

/// The bytes of a dataset's [`DATASET_FILES`], in that order.
pub fn dataset_bytes(dir: &Path) -> Vec<Vec<u8>> {
    DATASET_FILES
        .iter()
        .map(|f| {
            std::fs::read(dir.join(f)).unwrap_or_else(|e| panic!("{}/{f}: {e}", dir.display()))
        })
        .collect()
}

/// The system's Chromium (`CHROMIUM`, else `chromium` or `chromium-browser` on `PATH`) when
/// python3 also has Playwright to drive it; `None` (after [`skip`]) when either is missing
/// (`.ci/run` installs both: Debian's `chromium`, PyPI's `playwright`).
pub fn browser() -> Option<PathBuf> {
    if !python_with(&["playwright"]) {
        return None;
    }
    let named = std::env::var_os("CHROMIUM").map(PathBuf::from);
    let on_path = || {
        std::env::var_os("PATH").and_then(|path| {
            std::env::split_paths(&path)
                .flat_map(|dir| [dir.join("chromium"), dir.join("chromium-browser")])
                .find(|candidate| candidate.is_file())
        })
    };
    match named.or_else(on_path) {
        Some(chromium) => Some(chromium),
        None => {
            skip(
                "no Chromium on PATH",
                "run `apt-get install chromium` or set CHROMIUM to a Chromium binary",
            );
            None
        }
    }
}

/// The feature columns of the contract (docs/contract.md, section 4), written out by hand so a
/// test does not take them from the code it checks: nodes (13 features and `unevenness`), edges,
/// and the global columns of `graphs.parquet`.
pub const NODE_COLUMNS: [&str; 14] = [
    "balance",
    "speech_share",
    "turn_speaking",
    "turn_gazed",
    "gazed_now",
    "energy_mean",
    "energy_std",
    "energy_min",
    "energy_max",
    "pitch_mean",
    "pitch_std",
    "pitch_min",
    "pitch_max",
    "unevenness",
];
pub const EDGE_COLUMNS: [&str; 5] = [
    "facing_mean",
    "facing_std",
    "facing_min",
    "facing_max",
    "distance",
];
pub const GLOBAL_COLUMNS: [&str; 3] = ["gaze_change_share", "group_balance", "group_unevenness"];
