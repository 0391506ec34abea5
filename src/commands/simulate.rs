//! `tgm simulate`.

use tgm::status::Outcome;

#[derive(clap::Args)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<Outcome> {
    anyhow::bail!("`tgm simulate` is not built yet")
}
