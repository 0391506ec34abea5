//! `tgm stats DATASET [--json]`: the dataset card's figures — decisions and label distributions
//! per group size and per session, feature null shares and summaries, theta, diagnostics.
//!
//! They are computed afresh from the tables and the manifest, so they are right for a dataset
//! made before cards existed too; `--json` prints what `stats.json` holds.

use super::shown;
use anyhow::Result;
use std::path::PathBuf;
use tgm::dataset::card::tables;
use tgm::dataset::stats::DatasetStats;
use tgm::status::Outcome;

pub const AFTER_HELP: &str = concat!(
    "Examples:
  tgm stats dataset                             # tables: labels by group size, features, ...
  tgm stats dataset --json                      # the layout of dataset/stats.json (tgm-stats/1)

",
    exit_codes!()
);

#[derive(clap::Args)]
pub struct Args {
    /// The dataset folder.
    dataset: PathBuf,
    /// Print the statistics as JSON (the layout of the dataset's `stats.json`).
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> Result<Outcome> {
    let stats = DatasetStats::of_dataset(&args.dataset)?;
    if args.json {
        print!("{}", stats.to_json()?);
        return Ok(Outcome::Clean);
    }
    println!("{}", shown(&args.dataset));
    for warning in &stats.warnings {
        println!("warning: {warning}");
    }
    for (title, table) in tables(&stats) {
        println!("\n{title}");
        if table.rows.is_empty() {
            println!("  none");
        } else {
            print!("{}", table.text());
        }
    }
    Ok(Outcome::Clean)
}
