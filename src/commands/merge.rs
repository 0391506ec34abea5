//! `tgm merge PARTS... --out DATASET`: the parts of a sharded conversion made into the dataset,
//! the same bytes a plain `tgm convert` of the batch writes.

use super::arguments;
use super::convert::print_summary;
use anyhow::{Context, Result};
use tgm::convert::merge::{merge, MergeOptions};
use tgm::status::Outcome;
use tgm::storage::Location;

pub const AFTER_HELP: &str = concat!(
    "Examples:
  tgm convert recordings/ --shard 0/2 --parts parts   # on one machine (or task)
  tgm convert recordings/ --shard 1/2 --parts parts   # on another
  tgm merge parts -o dataset --shards 2               # every part-K-of-2 under parts/
  tgm merge parts/part-0-of-2 parts/part-1-of-2 -o dataset --pitch-threshold 150
  tgm merge s3://lab/parts/ -o s3://lab/dataset/ --shards 2   # object storage

",
    exit_codes!()
);

#[derive(clap::Args)]
pub struct Args {
    /// Parts (folders holding a part.json), or folders whose parts are all taken; or the same
    /// as s3:// prefixes.
    #[arg(required = true, value_name = "PARTS", value_parser = arguments::LocationParser)]
    parts: Vec<Location>,
    /// The dataset folder to write, or s3://bucket/prefix/.
    #[arg(long, short, value_name = "DATASET", value_parser = arguments::LocationParser)]
    out: Location,
    /// The number of shards the batch was cut into: refused unless the parts say the same (the
    /// parts are always checked to be every shard of their batch, each once).
    #[arg(long, value_name = "N",
          value_parser = clap::value_parser!(u32).range(1..=i64::from(tgm::dataset::part::MAX_SHARDS)))]
    shards: Option<u32>,
    /// Threads for the merge, 1 to 256 (default: all cores).
    #[arg(long, short, value_name = "N",
          value_parser = clap::value_parser!(u16).range(1..=arguments::MAX_JOBS))]
    jobs: Option<u16>,
    /// Replace an existing dataset.
    #[arg(long)]
    force: bool,
    #[command(flatten)]
    labels: arguments::LabelArgs,
    /// Print the summary as JSON (the manifest) on stdout.
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> Result<Outcome> {
    let options = MergeOptions {
        rule: args.labels.rule,
        threshold: args.labels.threshold(),
        shards: args.shards,
        replace: args.force,
        jobs: args.jobs.map_or_else(
            || std::thread::available_parallelism().map_or(1, |n| n.get()),
            usize::from,
        ),
    };
    let report = merge(&args.parts, &args.out, &options)
        .with_context(|| format!("merging into {}", args.out))?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report.manifest)?);
    } else {
        print_summary(&report, &args.out, None);
    }
    Ok(report.outcome)
}
