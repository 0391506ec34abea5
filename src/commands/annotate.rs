//! `tgm annotate DATASET`: relabel a finished dataset in place, without the recordings.

use super::arguments;
use anyhow::Result;
use std::path::PathBuf;
use tgm::annotate::Rule;
use tgm::dataset::relabel::{relabel_dataset, Threshold};
use tgm::record::diagnostics::escape;
use tgm::status::Outcome;

pub const AFTER_HELP: &str = concat!(
    "Examples:
  tgm annotate dataset                          # theta = the dataset's mean pitch_mean
  tgm annotate dataset --rule paper-literal --pitch-threshold 180

",
    exit_codes!()
);

#[derive(clap::Args)]
pub struct Args {
    /// The dataset folder.
    dataset: PathBuf,
    /// The annotation rule.
    #[arg(long, value_enum, default_value_t = Rule::BrainstormV1)]
    rule: Rule,
    /// Pitch threshold theta, any finite number (default: the dataset's mean `pitch_mean`).
    #[arg(long, allow_hyphen_values = true, value_name = "THETA", value_parser = arguments::finite)]
    pitch_threshold: Option<f64>,
    /// Print the updated manifest as JSON on stdout.
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> Result<Outcome> {
    let threshold = args
        .pitch_threshold
        .map_or(Threshold::DatasetMean, Threshold::Given);
    let relabelled = relabel_dataset(&args.dataset, args.rule, threshold)?;
    let manifest = &relabelled.manifest;
    if args.json {
        println!("{}", serde_json::to_string_pretty(manifest)?);
    } else if let Some(labels) = &manifest.labels {
        let changes = &relabelled.changes;
        println!(
            "relabelled {} decision(s) in {} with rule {}, theta {} ({})",
            changes.decisions,
            escape(&args.dataset.display().to_string()),
            labels.rule,
            labels
                .theta
                .map_or_else(|| "none".to_string(), |t| t.to_string()),
            labels.theta_source
        );
        let unlabelled = if changes.unlabelled > 0 {
            format!(", {} had no labels before", changes.unlabelled)
        } else {
            String::new()
        };
        println!(
            "  labels changed: y_who {}, y_what {}{unlabelled}",
            changes.who, changes.what
        );
    }
    Ok(Outcome::Clean)
}
