//! Files written whole or not at all: through a temporary file beside the destination (hidden,
//! named for this process, so two runs never write the same one), flushed, synced and renamed
//! into place, so neither a reader nor a crash ever sees half a file. A failed write removes its
//! temporary file and leaves the destination as it was; one a killed run left (its process
//! gone) is removed by the next write of the same file.

use anyhow::{Context, Result};
use std::fs::{self, File};
use std::io::{BufWriter, Write};
use std::path::Path;

/// Writes `path` with what `fill` writes into the buffered temporary file, and returns what
/// `fill` returns.
pub fn write_atomically<T>(
    path: &Path,
    fill: impl FnOnce(&mut BufWriter<File>) -> Result<T>,
) -> Result<T> {
    let name = path
        .file_name()
        .map(|name| name.to_string_lossy().into_owned())
        .unwrap_or_default();
    remove_temporaries_of_dead_runs(path, &name);
    let temporary = path.with_file_name(format!(".{name}.tmp-{}", crate::process::writer_tag()));
    let file =
        File::create(&temporary).with_context(|| format!("creating {}", temporary.display()))?;
    crate::process::hold(&file).with_context(|| format!("locking {}", temporary.display()))?;
    let mut out = BufWriter::new(file);
    let written = fill(&mut out).and_then(|value| {
        let file = out.into_inner().map_err(|error| error.into_error())?;
        file.sync_all()?;
        Ok(value)
    });
    let renamed = written.and_then(|value| {
        fs::rename(&temporary, path)
            .with_context(|| format!("renaming {} to {}", temporary.display(), path.display()))?;
        Ok(value)
    });
    if renamed.is_err() {
        let _ = fs::remove_file(&temporary);
    }
    renamed.with_context(|| format!("writing {}", path.display()))
}

/// Removes the `.NAME.tmp-HOST-PID` beside `path` that killed runs left.
fn remove_temporaries_of_dead_runs(path: &Path, name: &str) {
    let parent = match path.parent() {
        Some(parent) if !parent.as_os_str().is_empty() => parent,
        _ => Path::new("."),
    };
    let prefix = format!(".{name}.tmp-");
    crate::process::remove_files_killed_writers_left(
        parent,
        |file_name| file_name.strip_prefix(&prefix),
        "left by a run",
    );
}

/// [`write_atomically`] for a text.
pub fn write_text_atomically(path: &Path, text: &str) -> Result<()> {
    write_atomically(path, |out| Ok(out.write_all(text.as_bytes())?))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failed_write_leaves_the_old_file_and_no_temporary_one() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.txt");
        write_text_atomically(&path, "first").unwrap();
        let failed: Result<()> = write_atomically(&path, |out| {
            out.write_all(b"half")?;
            anyhow::bail!("the writer failed")
        });
        let error = format!("{:#}", failed.unwrap_err());
        assert!(
            error.contains("writing") && error.contains("the writer failed"),
            "{error}"
        );
        assert_eq!(fs::read_to_string(&path).unwrap(), "first");
        let names: Vec<String> = fs::read_dir(dir.path())
            .unwrap()
            .map(|entry| entry.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names, ["out.txt"]);
        assert_eq!(write_atomically(&path, |_| Ok(7)).unwrap(), 7);
        assert_eq!(fs::read_to_string(&path).unwrap(), "");
    }

    #[test]
    fn a_temporary_file_a_killed_run_left_goes_at_the_next_write() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.txt");
        let mut gone = std::process::Command::new("true").spawn().unwrap();
        gone.wait().unwrap();
        let host = crate::process::host_name();
        let left = dir
            .path()
            .join(format!(".out.txt.tmp-{host}-{}", gone.id()));
        // Process 1 runs; a process of another host may run on shared storage: both are left.
        let running = dir.path().join(format!(".out.txt.tmp-{host}-1"));
        let elsewhere = dir
            .path()
            .join(format!(".out.txt.tmp-other{host}-{}", gone.id()));
        for file in [&left, &running, &elsewhere] {
            fs::write(file, "being written").unwrap();
        }
        write_text_atomically(&path, "whole").unwrap();
        assert!(!left.exists() && running.exists() && elsewhere.exists());
    }
}
