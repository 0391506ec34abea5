//! `tgm split DATASET --scheme … --seed S [--folds K] [--out FILE]`: sessions to splits, with
//! normalisation statistics from the training sessions.
//!
//! The splits file goes next to the dataset (`DATASET.splits-<scheme>-<seed>.json`) unless `--out`
//! says otherwise: not inside it, because the dataset folder is replaced whole by `tgm annotate`
//! and its manifest lists exactly the files it holds.

use anyhow::{Context, Result};
use std::path::{Path, PathBuf};
use tgm::split::{split_dataset, Scheme, SplitReport};
use tgm::status::Outcome;

pub const AFTER_HELP: &str = concat!(
    "Examples:
  tgm split dataset --scheme paper --seed 1     # writes dataset.splits-paper-1.json beside it
  tgm split dataset --scheme kfold --folds 10 --seed 3 -o splits.json

",
    exit_codes!()
);

#[derive(clap::Args)]
pub struct Args {
    /// The dataset folder.
    dataset: PathBuf,
    /// paper: groups of four held out, 10 % test, 1/6 of the rest validation; dyad, triad, mix:
    /// the paper's Table I subsets with cross-validation; kfold: every session in K folds.
    #[arg(long, value_enum)]
    scheme: Scheme,
    /// Seed of the session shuffle.
    #[arg(long)]
    seed: u64,
    /// Folds, at least 2 (dyad, triad, mix: default 6; kfold: default 5; paper: none).
    #[arg(long, value_parser = clap::value_parser!(u32).range(2..))]
    folds: Option<u32>,
    /// The splits file to write (default: DATASET.splits-<scheme>-<seed>.json beside the dataset).
    #[arg(long, short)]
    out: Option<PathBuf>,
    /// Print the split sizes as JSON on stdout.
    #[arg(long)]
    json: bool,
}

impl Args {
    /// The rules between options that clap cannot state: a wrong command line, so exit 2.
    pub fn check(&self) -> Result<(), clap::Error> {
        if self.folds.is_some() && self.scheme.default_folds().is_none() {
            return Err(clap::Error::raw(
                clap::error::ErrorKind::ArgumentConflict,
                format!(
                    "--folds does not apply to the {} scheme\n",
                    self.scheme.name()
                ),
            ));
        }
        Ok(())
    }
}

fn default_out(dataset: &Path, scheme: Scheme, seed: u64) -> Result<PathBuf> {
    let name = dataset
        .file_name()
        .with_context(|| format!("{} has no folder name; pass --out", dataset.display()))?;
    Ok(dataset.with_file_name(format!(
        "{}.splits-{}-{seed}.json",
        name.to_string_lossy(),
        scheme.name()
    )))
}

fn print_sizes(report: &SplitReport, out: &Path) {
    println!(
        "{} scheme, seed {}: {} session(s) -> {}",
        report.scheme.name(),
        report.seed,
        report.sessions.len(),
        super::shown(out)
    );
    for size in &report.sizes {
        let by_size: Vec<String> = size
            .sessions_by_group_size
            .iter()
            .map(|(group, count)| format!("{count}x{group}"))
            .collect();
        println!(
            "  {:<17} {:>4} session(s) {:>7} decision(s)  ({})",
            size.split.name(),
            size.sessions,
            size.decisions,
            by_size.join(", ")
        );
    }
}

pub fn run(args: Args) -> Result<Outcome> {
    let out = match &args.out {
        Some(out) => out.clone(),
        None => default_out(&args.dataset, args.scheme, args.seed)?,
    };
    let folds = args.folds.map(|folds| folds as usize);
    let report = split_dataset(&args.dataset, args.scheme, args.seed, folds)?;
    let mut text = serde_json::to_string_pretty(&report)?;
    text.push('\n');
    tgm::atomic_file::write_text_atomically(&out, &text)?;
    if args.json {
        let summary = serde_json::json!({
            "format": "tgm-split/1",
            "splits_file": out.display().to_string(),
            "scheme": report.scheme,
            "seed": report.seed,
            "folds": report.folds,
            "sizes": report.sizes,
        });
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        print_sizes(&report, &out);
    }
    Ok(Outcome::Clean)
}
