//! `tgm overlay RECORDING... --out DIR`: each recording with the pipeline's results as topics
//! of their own (`DIR/<name>.overlay.mcap`), for Foxglove with `docs/foxglove-layout.json`.
//!
//! A recording that cannot be overlaid (no session facts, a damaged chunk) is reported and
//! counted, and the others are still written: exit 3 then, as for a batch conversion that left
//! sessions out.

use super::arguments::PipelineArgs;
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use tgm::record::topic_map::TopicMap;
use tgm::record::{rosbag2, Recording, Severity};
use tgm::status::Outcome;

pub const AFTER_HELP: &str = concat!(
    "Examples:
  tgm overlay session.mcap -o overlays        # overlays/session.overlay.mcap
  tgm overlay recordings/*.mcap -o overlays --map rig.toml

Open an overlay in Foxglove with the layout docs/foxglove-layout.json.

",
    exit_codes!()
);

#[derive(clap::Args)]
pub struct Args {
    /// Recordings (.mcap files or rosbag2 folders).
    #[arg(required = true)]
    recordings: Vec<PathBuf>,
    /// The folder to write `<name>.overlay.mcap` files into (created if missing).
    #[arg(long, short, value_name = "DIR")]
    out: PathBuf,
    /// Replace overlays that already exist.
    #[arg(long)]
    force: bool,
    /// Read the recordings through a topic map (TOML), as `tgm convert --map` does.
    #[arg(long, value_name = "MAP.toml")]
    map: Option<PathBuf>,
    #[command(flatten)]
    pipeline: PipelineArgs,
}

pub fn run(args: Args) -> Result<Outcome> {
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", super::shown(&args.out)))?;
    let map = match &args.map {
        Some(path) => Some(Arc::new(TopicMap::read(path)?)),
        None => None,
    };
    let mut outcome = Outcome::Clean;
    let mut written = 0;
    for given in &args.recordings {
        match overlay_one(given, &args, map.as_ref()) {
            Ok((out, counts, lost)) => {
                written += 1;
                if lost {
                    outcome = outcome.and(Outcome::DataLoss);
                }
                println!(
                    "{} -> {}: {} messages copied, {} frames, {} decisions",
                    super::shown(given),
                    super::shown(&out),
                    counts.copied,
                    counts.frames,
                    counts.decisions
                );
            }
            Err(error) => {
                outcome = outcome.and(Outcome::DataLoss);
                tracing::error!("{}: not overlaid: {error:#}", super::shown(given));
            }
        }
    }
    if written == 0 {
        bail!("no recording could be overlaid");
    }
    Ok(outcome)
}

/// Returns the overlay's path, its counts, and whether reading the recording lost data.
fn overlay_one(
    given: &Path,
    args: &Args,
    map: Option<&Arc<TopicMap>>,
) -> Result<(PathBuf, tgm::overlay::OverlayCounts, bool)> {
    let path = if rosbag2::is_bag(given) {
        rosbag2::recording_of(given).map_err(anyhow::Error::msg)?
    } else {
        given.to_path_buf()
    };
    let stem = path
        .file_stem()
        .with_context(|| format!("{} has no file name", super::shown(&path)))?;
    let out = args
        .out
        .join(format!("{}.overlay.mcap", stem.to_string_lossy()));
    if out.exists() && !args.force {
        bail!("{} exists; pass --force to replace it", super::shown(&out));
    }
    let opened = match map {
        Some(map) => {
            map.check(&path)?;
            Recording::open_mapped(&path, Arc::clone(map))
        }
        None => Recording::open(&path),
    };
    let mut recording = opened.with_context(|| format!("opening {}", super::shown(&path)))?;
    let counts = tgm::overlay::write_overlay_file(
        &path,
        &mut recording,
        &out,
        &args.pipeline.config(),
        args.pipeline.rule,
        args.pipeline.threshold(),
    )?;
    let lost = matches!(
        recording.diagnostics().worst(),
        Some(Severity::Loss | Severity::Fatal)
    );
    Ok((out, counts, lost))
}
