//! `tgm report INPUT --out report.html`: a self-contained HTML page of what was computed.
//!
//! For a dataset folder: decisions and labels per group size and per session, each feature's
//! distribution, diagnostics. For a recording: the session replayed through the session state
//! (as `tgm convert` does), with a speaking timeline per person, turns and decision points, the
//! robot's gaze, speech share and balance over time, and each decision's logged action beside
//! the heuristic's label. The page is written through a temporary file, and an existing file is
//! replaced only if it is a page `tgm report` wrote (or with `--force`): `--out` pointed at the
//! wrong file must not destroy it.

use super::arguments::PipelineArgs;
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use tgm::record::topic_map::TopicMap;
use tgm::record::{rosbag2, Recording, Severity};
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
    /// A recording: read it through a topic map (TOML), as `tgm convert --map` does.
    #[arg(long, value_name = "MAP.toml")]
    map: Option<PathBuf>,
    #[command(flatten)]
    pipeline: PipelineArgs,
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
    super::write_atomically(&args.out, &html)?;
    println!("wrote {}", super::shown(&args.out));
    Ok(outcome)
}

/// A recording's page; data loss while reading it is exit 3, as for `tgm inspect`.
fn session_page(args: &Args) -> Result<(String, Outcome)> {
    let path = if rosbag2::is_bag(&args.input) {
        rosbag2::recording_of(&args.input).map_err(anyhow::Error::msg)?
    } else {
        args.input.clone()
    };
    let opened = match &args.map {
        Some(map) => {
            let map = TopicMap::read(map)?;
            map.check(&path)?;
            Recording::open_mapped(&path, Arc::new(map))
        }
        None => Recording::open(&path),
    };
    let mut recording = opened.with_context(|| format!("opening {}", super::shown(&path)))?;
    let view = SessionView::replay(&mut recording, &args.pipeline.config())
        .with_context(|| super::shown(&path))?;
    for summary in recording.diagnostics().summaries() {
        tracing::warn!("{}", summary.display_from(view.origin));
    }
    let outcome = match recording.diagnostics().worst() {
        Some(Severity::Loss | Severity::Fatal) => Outcome::DataLoss,
        _ => Outcome::Clean,
    };
    let html = tgm::report::session::page(&view, args.pipeline.rule, args.pipeline.threshold());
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
