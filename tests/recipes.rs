//! The loading recipes of `examples/python/` (which the README points to), run on a converted
//! fixture dataset and checked against the contract by `tests/python/check_recipes.py`: the array
//! part (pyarrow + numpy, and polars) always, the torch part where torch_geometric / dgl are
//! installed (it reports itself skipped otherwise).

mod common;

use common::{exit_code, fixture, python_with, repo, run, stderr};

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
