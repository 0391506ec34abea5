//! Write aside, then rename into place: a dataset folder is either the finished old one, the
//! finished new one, or absent — never half-written.
//!
//! A run writes into `.NAME.tgm-staging-PID` beside the destination `NAME`. To finish, an existing
//! destination is first renamed to `.NAME.tgm-replaced-PID`, the staging folder is renamed to `NAME`,
//! and the replaced one is removed. A run killed before the first rename leaves only a stale staging
//! folder, removed by the next run; one killed between the two renames leaves the old dataset under
//! its `replaced` name, which the next run renames back before it starts. (Linux has an atomic
//! exchange of two paths, but not every filesystem supports it; two renames work everywhere.)

use anyhow::{bail, Context, Result};
use std::fs;
use std::path::{Path, PathBuf};

const STAGING_MARK: &str = "tgm-staging-";
const REPLACED_MARK: &str = "tgm-replaced-";

/// A staging folder for one dataset destination.
pub struct Staging {
    destination: PathBuf,
    dir: PathBuf,
    committed: bool,
}

fn hidden_sibling(destination: &Path, mark: &str, pid: u32) -> Result<PathBuf> {
    let name = destination
        .file_name()
        .with_context(|| format!("{} has no folder name", destination.display()))?
        .to_string_lossy();
    Ok(destination.with_file_name(format!(".{name}.{mark}{pid}")))
}

fn process_is_alive(pid: u32) -> bool {
    Path::new("/proc").join(pid.to_string()).exists()
}

/// Clean up after runs that were killed: remove their staging folders, and restore a dataset
/// that was moved aside but never replaced.
fn recover(destination: &Path) -> Result<()> {
    let Some(parent) = destination.parent() else {
        return Ok(());
    };
    let parent = if parent.as_os_str().is_empty() {
        Path::new(".")
    } else {
        parent
    };
    let Some(name) = destination
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
    else {
        return Ok(());
    };
    let Ok(entries) = fs::read_dir(parent) else {
        return Ok(());
    };
    for entry in entries.flatten() {
        let file_name = entry.file_name().to_string_lossy().into_owned();
        let Some(rest) = file_name.strip_prefix(&format!(".{name}.")) else {
            continue;
        };
        let (mark, pid) = if let Some(pid) = rest.strip_prefix(STAGING_MARK) {
            (STAGING_MARK, pid)
        } else if let Some(pid) = rest.strip_prefix(REPLACED_MARK) {
            (REPLACED_MARK, pid)
        } else {
            continue;
        };
        let Ok(pid) = pid.parse::<u32>() else {
            continue;
        };
        if pid == std::process::id() || process_is_alive(pid) {
            continue;
        }
        let path = entry.path();
        if mark == REPLACED_MARK && !destination.exists() {
            tracing::warn!(
                "restoring {} from an interrupted run ({})",
                destination.display(),
                path.display()
            );
            fs::rename(&path, destination)
                .with_context(|| format!("restoring {}", destination.display()))?;
        } else {
            tracing::info!("removing {} left by an interrupted run", path.display());
            fs::remove_dir_all(&path).with_context(|| format!("removing {}", path.display()))?;
        }
    }
    Ok(())
}

impl Staging {
    /// Start writing a dataset that will end up at `destination`. Refuses an existing destination
    /// unless `replace` is set.
    pub fn begin(destination: &Path, replace: bool) -> Result<Staging> {
        if let Some(parent) = destination.parent() {
            if !parent.as_os_str().is_empty() {
                fs::create_dir_all(parent)
                    .with_context(|| format!("creating {}", parent.display()))?;
            }
        }
        recover(destination)?;
        if destination.exists() && !replace {
            bail!(
                "{} already exists; pass --force to replace it",
                destination.display()
            );
        }
        let dir = hidden_sibling(destination, STAGING_MARK, std::process::id())?;
        if dir.exists() {
            fs::remove_dir_all(&dir).with_context(|| format!("removing {}", dir.display()))?;
        }
        fs::create_dir(&dir).with_context(|| format!("creating {}", dir.display()))?;
        Ok(Staging {
            destination: destination.to_path_buf(),
            dir,
            committed: false,
        })
    }

    /// Where to write the dataset's files.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    pub fn destination(&self) -> &Path {
        &self.destination
    }

    /// Move the finished dataset into place.
    pub fn commit(mut self) -> Result<()> {
        sync_dir(&self.dir)?;
        let replaced = if self.destination.exists() {
            let aside = hidden_sibling(&self.destination, REPLACED_MARK, std::process::id())?;
            fs::rename(&self.destination, &aside)
                .with_context(|| format!("moving {} aside", self.destination.display()))?;
            Some(aside)
        } else {
            None
        };
        fs::rename(&self.dir, &self.destination)
            .with_context(|| format!("moving the new dataset to {}", self.destination.display()))?;
        self.committed = true;
        if let Some(parent) = self.destination.parent() {
            if !parent.as_os_str().is_empty() {
                sync_dir(parent)?;
            }
        }
        if let Some(aside) = replaced {
            fs::remove_dir_all(&aside)
                .with_context(|| format!("removing the replaced {}", aside.display()))?;
        }
        Ok(())
    }
}

impl Drop for Staging {
    fn drop(&mut self) {
        if !self.committed {
            let _ = fs::remove_dir_all(&self.dir);
        }
    }
}

fn sync_dir(dir: &Path) -> Result<()> {
    fs::File::open(dir)
        .and_then(|handle| handle.sync_all())
        .with_context(|| format!("syncing {}", dir.display()))
}
