//! `tgm simulate`: write simulated sessions (MCAP + ground truth), one per group size.

use super::arguments;
use anyhow::Result;
use std::collections::BTreeMap;
use std::path::PathBuf;
use tgm::simulate::{write_session_files, RawAudioOutput, SimulationConfig, WrittenSession};
use tgm::status::Outcome;

pub const AFTER_HELP: &str = concat!(
    "Examples:
  tgm simulate -o sims                                  # sim-s0-g2, sim-s0-g3, sim-s0-g4, 5 min each
  tgm simulate -o sims --groups 4,4,4 --minutes 20 --seed 7
  tgm simulate -o raw --raw-audio wav                   # WAV files per participant + raw-audio-wav.toml
  tgm convert raw/*.mcap -o dataset --map raw/raw-audio-wav.toml

",
    exit_codes!()
);

#[derive(clap::Args)]
pub struct Args {
    /// Directory to write `sim-s{seed}-g{size}.mcap` and `.truth.json` into (created if missing;
    /// files of the same name are replaced).
    #[arg(long, short, value_name = "DIR")]
    out: PathBuf,
    /// Group sizes, 2 to 12, one session each. A size listed again gets the next seed
    /// (`--seed 7 --groups 2,2` writes sim-s7-g2 and sim-s8-g2).
    #[arg(long, value_delimiter = ',', default_value = "2,3,4", value_name = "SIZES",
          value_parser = clap::value_parser!(u8).range(2..=12))]
    groups: Vec<u8>,
    /// Session length in minutes, more than 0 and at most 1440.
    #[arg(long, default_value_t = 5.0, value_name = "MINUTES", value_parser = arguments::minutes)]
    minutes: f64,
    /// Seed (0 to 2^64 - 1); the same seed gives byte-identical files.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Mean time between topic questions in minutes, more than 0 and at most 1440.
    #[arg(long, default_value_t = 3.0, value_name = "MINUTES", value_parser = arguments::minutes)]
    topic_minutes: f64,
    /// Print what was written as one JSON object instead of one line per file.
    #[arg(long)]
    json: bool,
    /// Raw microphone audio instead of the audio features: `wav`, one 16 kHz WAV file per
    /// participant beside the MCAP (`<stem>.<participant>.wav`), or `topics`, ROS 2
    /// audio_common_msgs AudioData and AudioInfo topics in the MCAP; with the topic map that
    /// reads it (`raw-audio-wav.toml`, `raw-audio-topics.toml`) in DIR.
    #[arg(long, value_name = "HOW")]
    raw_audio: Option<RawAudio>,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum RawAudio {
    Wav,
    Topics,
}

pub fn run(args: Args) -> Result<Outcome> {
    let mut seen: BTreeMap<usize, u64> = BTreeMap::new();
    let mut written: Vec<WrittenSession> = Vec::with_capacity(args.groups.len());
    for group_size in args.groups.iter().map(|&size| usize::from(size)) {
        let repeat = seen.entry(group_size).or_insert(0);
        let seed = args.seed.wrapping_add(*repeat);
        *repeat += 1;
        let config = SimulationConfig {
            mean_topic_minutes: args.topic_minutes,
            raw_audio: args.raw_audio.map(|how| match how {
                RawAudio::Wav => RawAudioOutput::Wav,
                RawAudio::Topics => RawAudioOutput::Topics,
            }),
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
        let document = serde_json::json!({ "format": "tgm-simulate/1", "sessions": written });
        println!("{}", serde_json::to_string_pretty(&document)?);
    }
    Ok(Outcome::Clean)
}
