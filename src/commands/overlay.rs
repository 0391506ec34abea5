//! `tgm overlay RECORDING... --out DIR`: each recording with the pipeline's results as topics
//! of their own (`DIR/<name>.overlay.mcap`), for Foxglove with `docs/foxglove-layout.json`.
//!
//! A recording that cannot be overlaid (no session facts, a damaged chunk) is reported and
//! counted, and the others are still written: exit 3 then, as for a batch conversion that left
//! sessions out.

use super::arguments::{open_recording, ReplayArgs};
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use tgm::record::topic_map::TopicMap;
use tgm::record::Severity;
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
    #[command(flatten)]
    replay: ReplayArgs,
}

pub fn run(args: Args) -> Result<Outcome> {
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", super::shown(&args.out)))?;
    let map = args.replay.read_map()?;
    let mut outcome = Outcome::Clean;
    let mut written = std::collections::BTreeMap::new();
    for given in &args.recordings {
        match overlay_one(given, &args, map.as_ref(), &written) {
            Ok((out, counts, lost)) => {
                written.insert(out.clone(), given.clone());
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
    if written.is_empty() {
        bail!("no recording could be overlaid");
    }
    Ok(outcome)
}

/// Returns the overlay's path, its counts, and whether reading the recording lost data.
/// `written`: the overlays this run has written, and of what; `--force` replaces none of them.
fn overlay_one(
    given: &Path,
    args: &Args,
    map: Option<&Arc<TopicMap>>,
    written: &std::collections::BTreeMap<PathBuf, PathBuf>,
) -> Result<(PathBuf, tgm::overlay::OverlayCounts, bool)> {
    let (path, mut recording) = open_recording(given, map)?;
    let stem = path
        .file_stem()
        .with_context(|| format!("{} has no file name", super::shown(&path)))?;
    let out = args
        .out
        .join(format!("{}.overlay.mcap", stem.to_string_lossy()));
    if let Some(earlier) = written.get(&out) {
        bail!(
            "its overlay would be {}, which this run wrote for {} (recordings of one file name \
             go to different --out folders)",
            super::shown(&out),
            super::shown(earlier)
        );
    }
    if out.exists() && !args.force {
        bail!("{} exists; pass --force to replace it", super::shown(&out));
    }
    let counts = tgm::overlay::write_overlay_file(
        &path,
        &mut recording,
        &out,
        &args.replay.pipeline.config(),
        args.replay.labels.rule,
        args.replay.labels.threshold(),
    )?;
    let lost = matches!(
        recording.diagnostics().worst(),
        Some(Severity::Loss | Severity::Fatal)
    );
    Ok((out, counts, lost))
}
