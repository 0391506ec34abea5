//! `tgm annotate DATASET`: relabel a finished dataset in place, without the recordings.

use anyhow::Result;
use std::path::PathBuf;
use tgm::annotate::Rule;
use tgm::dataset::relabel::{relabel_dataset, Threshold};
use tgm::status::Outcome;

#[derive(clap::Args)]
pub struct Args {
    /// The dataset folder.
    dataset: PathBuf,
    /// The annotation rule.
    #[arg(long, value_enum, default_value_t = Rule::BrainstormV1)]
    rule: Rule,
    /// Pitch threshold theta (default: the dataset's mean `pitch_mean`).
    #[arg(long, allow_hyphen_values = true)]
    pitch_threshold: Option<f64>,
    /// Print the updated manifest as JSON on stdout.
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> Result<Outcome> {
    if let Some(theta) = args.pitch_threshold {
        anyhow::ensure!(
            theta.is_finite(),
            "--pitch-threshold must be a finite number"
        );
    }
    let threshold = args
        .pitch_threshold
        .map_or(Threshold::DatasetMean, Threshold::Given);
    let manifest = relabel_dataset(&args.dataset, args.rule, threshold)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&manifest)?);
    } else if let Some(labels) = &manifest.labels {
        let graphs = manifest
            .outputs
            .iter()
            .find(|o| o.file == tgm::dataset::GRAPHS_FILE)
            .map_or(0, |o| o.rows);
        println!(
            "relabelled {graphs} decision(s) in {} with rule {}, theta {} ({})",
            args.dataset.display(),
            labels.rule,
            labels
                .theta
                .map_or_else(|| "none".to_string(), |t| t.to_string()),
            labels.theta_source
        );
    }
    Ok(Outcome::Clean)
}
