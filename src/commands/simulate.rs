//! `tgm simulate`: write simulated sessions (MCAP + ground truth), one per group size.

use anyhow::{bail, Result};
use std::collections::BTreeMap;
use std::path::PathBuf;
use tgm::simulate::{write_session_files, SimulationConfig, WrittenSession};
use tgm::status::Outcome;

#[derive(clap::Args)]
pub struct Args {
    /// Directory to write `sim-s{seed}-g{size}.mcap` and `.truth.json` into (created if missing;
    /// files of the same name are replaced).
    #[arg(long)]
    out: PathBuf,
    /// Group sizes, one session each. A size listed again gets the next seed
    /// (`--seed 7 --groups 2,2` writes sim-s7-g2 and sim-s8-g2).
    #[arg(long, value_delimiter = ',', default_value = "2,3,4")]
    groups: Vec<usize>,
    /// Session length in minutes.
    #[arg(long, default_value_t = 5.0)]
    minutes: f64,
    /// Seed; the same seed gives byte-identical files.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Mean time between topic questions, minutes.
    #[arg(long, default_value_t = 3.0)]
    topic_minutes: f64,
    /// Print what was written as JSON (one array) instead of one line per file.
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> Result<Outcome> {
    if args.groups.is_empty() {
        bail!("--groups needs at least one group size");
    }
    let mut seen: BTreeMap<usize, u64> = BTreeMap::new();
    let mut written: Vec<WrittenSession> = Vec::with_capacity(args.groups.len());
    for &group_size in &args.groups {
        let repeat = seen.entry(group_size).or_insert(0);
        let seed = args.seed.wrapping_add(*repeat);
        *repeat += 1;
        let config = SimulationConfig {
            mean_topic_minutes: args.topic_minutes,
            ..SimulationConfig::new(group_size, args.minutes, seed)
        };
        let session = write_session_files(&config, &args.out, &config.session_id())?;
        if !args.json {
            let total: u64 = session.messages.values().sum();
            println!(
                "{}\t{} participants\t{} min\t{} messages\t{} bytes\t{}",
                session.mcap.display(),
                session.group_size,
                session.minutes,
                total,
                session.bytes,
                session.truth.display()
            );
        }
        written.push(session);
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&written)?);
    }
    Ok(Outcome::Clean)
}
