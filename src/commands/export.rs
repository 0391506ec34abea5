//! `tgm export legacy DATASET --out DIR --variant who|what`: the authors' per-session CSV tree.

use super::Versioned;
use anyhow::Result;
use std::path::PathBuf;
use tgm::dataset::legacy::export::export_legacy;
use tgm::dataset::legacy::{Variant, NULLS_FILE};
use tgm::status::Outcome;

const AFTER_HELP: &str = concat!(
    "Examples:
  tgm export legacy dataset -o legacy-who --variant who
  tgm export legacy dataset -o legacy-what --variant what --force

",
    exit_codes!()
);

#[derive(clap::Subcommand)]
pub enum Command {
    /// The authors' CSV layout: one folder per session holding `state_action_pairs.csv`.
    #[command(after_help = AFTER_HELP)]
    Legacy(LegacyArgs),
}

#[derive(clap::Args)]
pub struct LegacyArgs {
    /// The dataset folder (labelled: run `tgm annotate` first if it is not).
    dataset: PathBuf,
    /// The folder to write the session folders into.
    #[arg(long, short)]
    out: PathBuf,
    /// `who`: every decision, action_type = the logged action 1..5; `what`: topic questions left
    /// out, action_type = y_what.
    #[arg(long, value_enum)]
    variant: Variant,
    /// Replace an existing output folder.
    #[arg(long)]
    force: bool,
    /// Print the summary as JSON on stdout.
    #[arg(long)]
    json: bool,
}

pub fn run(command: Command) -> Result<Outcome> {
    match command {
        Command::Legacy(args) => {
            let report = export_legacy(&args.dataset, &args.out, args.variant, args.force)?;
            if args.json {
                let document = Versioned::new("tgm-export/1", &report);
                println!("{}", serde_json::to_string_pretty(&document)?);
            } else {
                let mut notes = String::new();
                if report.left_out_topic_questions > 0 {
                    notes.push_str(&format!(
                        ", {} topic question(s) left out",
                        report.left_out_topic_questions
                    ));
                }
                if report.null_values > 0 {
                    notes.push_str(&format!(
                        ", {} null value(s) written as 0.0 and listed in the {NULLS_FILE} of {} \
                         session(s)",
                        report.null_values, report.sessions_with_nulls
                    ));
                }
                println!(
                    "exported {} session(s), {} row(s) ({} variant{notes}) to {}",
                    report.sessions,
                    report.rows,
                    report.variant.name(),
                    super::shown(&args.out)
                );
            }
            Ok(Outcome::Clean)
        }
    }
}
