//! `tgm import legacy DIR --variant who|what --out DATASET`: read the authors' CSV tree.

use anyhow::Result;
use std::path::PathBuf;
use tgm::dataset::legacy::import::import_legacy;
use tgm::dataset::legacy::{Variant, NULLS_FILE};
use tgm::dataset::manifest::InputStatus;
use tgm::status::Outcome;

const AFTER_HELP: &str = concat!(
    "Examples:
  tgm import legacy brainstorming_data_who_2-3/csv --variant who -o released-who
  tgm import legacy brainstorming_data_what_all_2-3/csv --variant what -o released-what --force

",
    exit_codes!()
);

#[derive(clap::Subcommand)]
pub enum Command {
    /// The authors' CSV layout: the folder of session folders, or a parent holding only it.
    #[command(after_help = AFTER_HELP)]
    Legacy(LegacyArgs),
}

#[derive(clap::Args)]
pub struct LegacyArgs {
    /// The tree: a folder of session folders (e.g. `csv/raw/annotated_data_brainstorming`), or a
    /// folder holding just one such folder (e.g. `csv/` or `csv/raw/`).
    input: PathBuf,
    /// Which released variant the tree follows.
    #[arg(long, value_enum)]
    variant: Variant,
    /// The dataset folder to write.
    #[arg(long, short)]
    out: PathBuf,
    /// Replace an existing dataset.
    #[arg(long)]
    force: bool,
    /// Print the manifest as JSON on stdout.
    #[arg(long)]
    json: bool,
}

pub fn run(command: Command) -> Result<Outcome> {
    match command {
        Command::Legacy(args) => {
            let report = import_legacy(&args.input, args.variant, &args.out, args.force)?;
            let manifest = &report.manifest;
            let imported = (manifest.inputs.iter())
                .filter(|input| input.status == InputStatus::Converted)
                .count();
            if args.json {
                println!("{}", serde_json::to_string_pretty(manifest)?);
            } else {
                let decisions: u64 = manifest.inputs.iter().map(|input| input.decisions).sum();
                println!(
                    "imported {} session(s), {decisions} decision(s) ({} variant{}) into {}",
                    imported,
                    args.variant.name(),
                    if report.null_values > 0 {
                        format!(
                            ", {} null value(s) from the {NULLS_FILE} of {} session(s)",
                            report.null_values, report.sessions_with_nulls
                        )
                    } else {
                        String::new()
                    },
                    super::shown(&args.out)
                );
            }
            Ok(if imported < manifest.inputs.len() {
                Outcome::DataLoss
            } else {
                Outcome::Clean
            })
        }
    }
}
