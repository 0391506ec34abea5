//! Regenerate the committed fixtures: `cargo run --release --example make_fixtures -- fixtures`
//! (what `make fixtures` runs). A test checks that the output matches `fixtures/` byte for byte.

use std::path::PathBuf;

fn main() -> anyhow::Result<()> {
    let dir = std::env::args_os()
        .nth(1)
        .map(PathBuf::from)
        .ok_or_else(|| anyhow::anyhow!("usage: make_fixtures <directory>"))?;
    tgm::simulate::fixtures::write_all(&dir)?;
    println!("fixtures written to {}", dir.display());
    Ok(())
}
