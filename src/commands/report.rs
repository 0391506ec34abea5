//! `tgm report INPUT --out report.html`: a self-contained HTML page of what was computed.
//!
//! For a dataset folder: decisions and labels per group size and per session, each feature's
//! distribution, diagnostics. For a recording: the session replayed through the session state
//! (as `tgm convert` does), with a speaking timeline per person, turns and decision points, the
//! robot's gaze, speech share and balance over time, and each decision's logged action beside
//! the heuristic's label. The page is written through a temporary file, and an existing file is
//! replaced only if it is a page `tgm report` wrote (or with `--force`): `--out` pointed at the
//! wrong file must not destroy it.

use super::arguments::{open_recording, ReplayArgs};
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};
use tgm::record::{rosbag2, Severity};
use tgm::report::session::SessionView;
use tgm::status::Outcome;

pub const AFTER_HELP: &str = concat!(
    "Examples:
  tgm report dataset --out dataset-report.html   # labels, sessions, features, diagnostics
  tgm report session.mcap --out session.html     # timeline, speech share, decisions and labels
  tgm report bag.mcap --map rig.toml -o bag.html # a ROS recording through a topic map

",
    exit_codes!()
);

#[derive(clap::Args)]
pub struct Args {
    /// A dataset folder (one `tgm convert` wrote), or a recording (.mcap, or a rosbag2 folder).
    input: PathBuf,
    /// The HTML file to write.
    #[arg(long, short)]
    out: PathBuf,
    /// Replace `--out` even if it is not a page `tgm report` wrote.
    #[arg(long)]
    force: bool,
    #[command(flatten)]
    replay: ReplayArgs,
}

pub fn run(args: Args) -> Result<Outcome> {
    if !args.force {
        refuse_foreign_file(&args.out)?;
    }
    let (html, outcome) = if args.input.join("manifest.json").is_file() {
        (tgm::report::dataset::page(&args.input)?, Outcome::Clean)
    } else if args.input.is_dir() && !rosbag2::is_bag(&args.input) {
        bail!(
            "{}: neither a dataset folder (no manifest.json) nor a recording",
            super::shown(&args.input)
        );
    } else {
        session_page(&args)?
    };
    tgm::atomic_file::write_text_atomically(&args.out, &html)?;
    println!("wrote {}", super::shown(&args.out));
    Ok(outcome)
}

/// A recording's page; data loss while reading it is exit 3, as for `tgm inspect`.
fn session_page(args: &Args) -> Result<(String, Outcome)> {
    let map = args.replay.read_map()?;
    let (path, mut recording) = open_recording(&args.input, map.as_ref())?;
    let pipeline = &args.replay.pipeline;
    let view = SessionView::replay(&mut recording, &pipeline.config())
        .with_context(|| super::shown(&path))?;
    for summary in recording.diagnostics().summaries() {
        tracing::warn!("{}", summary.display_from(view.origin));
    }
    let outcome = match recording.diagnostics().worst() {
        Some(Severity::Loss | Severity::Fatal) => Outcome::DataLoss,
        _ => Outcome::Clean,
    };
    let labels = &args.replay.labels;
    let html = tgm::report::session::page(&view, labels.rule, labels.threshold());
    Ok((html, outcome))
}

/// An existing `out` that is not one of our pages is the user's: refuse to replace it.
fn refuse_foreign_file(out: &Path) -> Result<()> {
    let existing = match std::fs::read(out) {
        Ok(bytes) => bytes,
        Err(error) if error.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(error) => return Err(error).with_context(|| super::shown(out)),
    };
    let head = &existing[..existing.len().min(512)];
    // Any tgm version's page: the generator's name without the version.
    let ours = String::from_utf8_lossy(head).contains(r#"<meta name="generator" content="tgm "#);
    if !ours {
        bail!(
            "{} exists and is not a page tgm report wrote; pass --force to replace it",
            super::shown(out)
        );
    }
    Ok(())
}
