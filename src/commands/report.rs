//! `tgm report INPUT --out report.html`: a self-contained HTML page of what was computed.
//!
//! For a dataset folder: decisions and labels per group size and per session, each feature's
//! distribution, diagnostics. The page is written through a temporary file, and an existing
//! file is replaced only if it is a page `tgm report` wrote (or with `--force`): `--out` pointed
//! at the wrong file must not destroy it.

use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};
use tgm::status::Outcome;

pub const AFTER_HELP: &str = concat!(
    "Examples:
  tgm report dataset --out dataset-report.html   # labels, sessions, features, diagnostics

",
    exit_codes!()
);

#[derive(clap::Args)]
pub struct Args {
    /// A dataset folder (one `tgm convert` wrote).
    input: PathBuf,
    /// The HTML file to write.
    #[arg(long, short)]
    out: PathBuf,
    /// Replace `--out` even if it is not a page `tgm report` wrote.
    #[arg(long)]
    force: bool,
}

pub fn run(args: Args) -> Result<Outcome> {
    if !args.input.join("manifest.json").is_file() {
        bail!(
            "{}: not a dataset folder (no manifest.json); tgm report reads what tgm convert wrote",
            super::shown(&args.input)
        );
    }
    if !args.force {
        refuse_foreign_file(&args.out)?;
    }
    let html = tgm::report::dataset::page(&args.input)?;
    super::write_atomically(&args.out, &html)?;
    println!("wrote {}", super::shown(&args.out));
    Ok(Outcome::Clean)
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
