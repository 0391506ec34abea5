//! Write aside, then rename into place: an output folder is either the finished old one, the
//! finished new one, or absent — never half-written — and nothing tgm did not write is replaced.
//!
//! A run first takes the destination's lock: `.NAME.tgm-lock` beside the destination `NAME`, held
//! with an advisory `flock` for the whole run and holding the `host=` and `pid=` of its holder
//! (for the messages only). A second run on the same destination is refused at once, naming the
//! first. The kernel lets go of the lock when its holder dies, so a lock file whose lock is free
//! is stale and taken over with a notice; this holds on macOS and on shared storage alike, where
//! a process id says nothing about liveness.
//!
//! Under the lock, the run writes into `.NAME.tgm-staging-PID`. To finish, an existing
//! destination is first renamed to `.NAME.tgm-replaced-PID`, the staging folder is renamed to
//! `NAME`, and the replaced one is renamed to `.NAME.tgm-removing-PID` and removed (removal goes
//! file by file, so a folder cut short by a kill must not keep a name that is ever put back).
//! Whoever holds the lock is the only run on that destination, so any staging, replaced or
//! removing folder it finds beside it was left by a run that died: a staging or removing folder
//! is removed, and a replaced one is renamed back if the destination is missing (a kill between
//! the two renames), or removed if a finished destination took its place. Every
//! command that reads a dataset first puts back one left moved aside ([`restore_interrupted`]),
//! and takes what it reads from one version of it, even while another run replaces it
//! ([`read_one_version`]).
//! (Linux has an atomic exchange of two paths, but not every filesystem supports it; two renames
//! work everywhere.)
//!
//! A destination that is a symbolic link is followed: the output goes where the link points, and
//! the link stays.

use crate::process;
use anyhow::{bail, Context, Result};
use std::fs::{self, File, OpenOptions};
use std::io::{Read, Seek, Write};
use std::os::unix::fs::MetadataExt;
use std::os::unix::io::AsRawFd;
use std::path::{Path, PathBuf};

const STAGING_MARK: &str = "tgm-staging-";
const REPLACED_MARK: &str = "tgm-replaced-";
const REMOVING_MARK: &str = "tgm-removing-";
const LOCK_MARK: &str = "tgm-lock";
/// Links followed at most, as the kernel does (Linux `MAXSYMLINKS`).
const MAX_LINKS: usize = 40;

/// What tgm writes at a destination, and how to recognise one it wrote: `--force` replaces only
/// that, and an empty folder; anything else stays untouched.
pub struct OutputKind {
    /// For messages: "a tgm dataset".
    pub name: &'static str,
    /// Why the existing folder at the path is not one (`None` when it is).
    pub not_one: fn(&Path) -> Option<String>,
}

/// A dataset folder: `manifest.json` written by tgm, and only the files it lists.
pub const DATASET: OutputKind = OutputKind {
    name: "a tgm dataset",
    not_one: not_a_dataset,
};

fn not_a_dataset(dir: &Path) -> Option<String> {
    let manifest_path = dir.join(super::MANIFEST_FILE);
    let manifest: serde_json::Value = match fs::read_to_string(&manifest_path) {
        Ok(text) => match serde_json::from_str(&text) {
            Ok(value) => value,
            Err(error) => return Some(format!("its manifest.json does not parse: {error}")),
        },
        Err(error) => return Some(format!("no manifest.json ({error})")),
    };
    let mut listed = match dataset_files(&manifest) {
        Ok(listed) => listed,
        Err(reason) => return Some(reason),
    };
    listed.push(super::MANIFEST_FILE.to_string());
    unexpected_entry(dir, |name, _| listed.iter().any(|file| file == name))
}

/// The files a dataset's manifest lists, or why it is not a manifest tgm wrote.
pub fn dataset_files(manifest: &serde_json::Value) -> Result<Vec<String>, String> {
    // Any format version: a dataset of another tgm version is still one tgm wrote.
    if manifest["tool"]["name"] != "tgm" {
        return Err("its manifest.json was not written by tgm".to_string());
    }
    let Some(outputs) = manifest["outputs"].as_array() else {
        return Err("its manifest.json lists no outputs".to_string());
    };
    Ok(outputs
        .iter()
        .filter_map(|output| output["file"].as_str())
        .map(str::to_string)
        .collect())
}

/// The first entry of `dir` that `expected(name, is_dir)` does not accept, as a reason.
pub fn unexpected_entry(dir: &Path, expected: impl Fn(&str, bool) -> bool) -> Option<String> {
    let entries = match fs::read_dir(dir) {
        Ok(entries) => entries,
        Err(error) => return Some(format!("it cannot be listed ({error})")),
    };
    for entry in entries {
        let Ok(entry) = entry else {
            return Some("it cannot be listed".to_string());
        };
        let is_dir = entry.file_type().is_ok_and(|kind| kind.is_dir());
        let name = entry.file_name().to_string_lossy().into_owned();
        if !expected(&name, is_dir) {
            return Some(format!("it holds {name}, which tgm did not write there"));
        }
    }
    None
}

/// A staging folder for one destination, and the destination's lock.
pub struct Staging {
    destination: PathBuf,
    kind: &'static OutputKind,
    dir: PathBuf,
    committed: bool,
    // Last, so that it is let go of only after `drop` has removed an unfinished staging folder.
    _lock: DestinationLock,
}

fn hidden_sibling(destination: &Path, suffix: &str) -> Result<PathBuf> {
    let name = destination
        .file_name()
        .with_context(|| format!("{} has no folder name", destination.display()))?
        .to_string_lossy();
    Ok(destination.with_file_name(format!(".{name}.{suffix}")))
}

fn parent_of(path: &Path) -> &Path {
    match path.parent() {
        Some(parent) if !parent.as_os_str().is_empty() => parent,
        _ => Path::new("."),
    }
}

/// The path a destination's symbolic links lead to (the path itself when it is none); the last
/// target need not exist.
fn follow_links(destination: &Path) -> Result<PathBuf> {
    let mut path = destination.to_path_buf();
    for _ in 0..MAX_LINKS {
        match fs::symlink_metadata(&path) {
            Ok(metadata) if metadata.file_type().is_symlink() => {
                let target =
                    fs::read_link(&path).with_context(|| format!("reading {}", path.display()))?;
                path = parent_of(&path).join(target);
            }
            _ => {
                if path != destination {
                    tracing::debug!(
                        "{} is a symbolic link: writing {}",
                        destination.display(),
                        path.display()
                    );
                }
                return Ok(path);
            }
        }
    }
    bail!(
        "{}: more than {MAX_LINKS} symbolic links in a row",
        destination.display()
    )
}

fn exists(path: &Path) -> bool {
    fs::symlink_metadata(path).is_ok()
}

/// Why the existing `destination` may not be replaced (`None`: it may, with `replace`).
fn refusal(destination: &Path, kind: &OutputKind) -> Option<String> {
    let metadata = fs::symlink_metadata(destination).ok()?;
    if !metadata.is_dir() {
        return Some("it is not a folder".to_string());
    }
    (kind.not_one)(destination)
}

fn is_empty_dir(path: &Path) -> bool {
    fs::read_dir(path).is_ok_and(|mut entries| entries.next().is_none())
}

/// The advisory lock on one destination, held while a run writes it.
struct DestinationLock {
    path: PathBuf,
    _file: File,
}

impl DestinationLock {
    fn take(destination: &Path) -> Result<DestinationLock> {
        let path = hidden_sibling(destination, LOCK_MARK)?;
        loop {
            let mut file = OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .open(&path)
                .with_context(|| format!("creating the lock {}", path.display()))?;
            // SAFETY: flock on a descriptor this function owns; it reads and writes no memory.
            if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
                let error = std::io::Error::last_os_error();
                if error.raw_os_error() == Some(libc::EWOULDBLOCK) {
                    bail!(
                        "{} is being written by another tgm{}; wait for it to finish, or stop it",
                        destination.display(),
                        holder_of_held(&mut file)
                    );
                }
                return Err(error).with_context(|| format!("locking {}", path.display()));
            }
            // Its last holder removes the lock file before letting go of it: a lock taken on a
            // file removed in between guards nothing, so try again on the file now there.
            let same_file = match (file.metadata(), fs::metadata(&path)) {
                (Ok(held), Ok(named)) => held.dev() == named.dev() && held.ino() == named.ino(),
                _ => false,
            };
            if !same_file {
                continue;
            }
            let previous = holder(&mut file);
            if !previous.is_empty() {
                tracing::warn!(
                    "taking over the lock of {} from a tgm run that is no longer running ({previous})",
                    destination.display()
                );
            }
            file.set_len(0)
                .and_then(|()| file.rewind())
                .and_then(|()| {
                    write!(
                        file,
                        "host={}\npid={}\n",
                        process::host_name(),
                        std::process::id()
                    )
                })
                .with_context(|| format!("writing the lock {}", path.display()))?;
            return Ok(DestinationLock { path, _file: file });
        }
    }
}

impl Drop for DestinationLock {
    fn drop(&mut self) {
        // Removed while still held (the file closes after this), so no other run ever holds a
        // lock on a file that is about to be removed.
        let _ = fs::remove_file(&self.path);
    }
}

/// " (pid 1234 on host lab-3)" for a lock another run holds. Its holder writes its name just
/// after taking the lock, so an empty file is read again for a moment before giving up on it.
fn holder_of_held(file: &mut File) -> String {
    for _ in 0..50 {
        let name = holder(file);
        if !name.is_empty() {
            return format!(" ({name})");
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    String::new()
}

/// "pid 1234 on host lab-3", from a lock file's text ("" when it holds none).
fn holder(file: &mut File) -> String {
    let mut text = String::new();
    if file
        .rewind()
        .and_then(|()| file.read_to_string(&mut text))
        .is_err()
    {
        return String::new();
    }
    let field = |key: &str| {
        text.lines()
            .find_map(|line| line.strip_prefix(key)?.strip_prefix('='))
            .map(str::trim)
            .filter(|value| !value.is_empty())
    };
    match (field("pid"), field("host")) {
        (Some(pid), Some(host)) => format!("pid {pid} on host {host}"),
        (Some(pid), None) => format!("pid {pid}"),
        (None, Some(host)) => format!("on host {host}"),
        (None, None) => String::new(),
    }
}

/// Under the destination's lock: remove the staging folders of runs that died, and put back a
/// destination one of them moved aside but never replaced. Only folders are touched.
fn recover(destination: &Path, kind: &OutputKind) -> Result<()> {
    let Some(name) = destination
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
    else {
        return Ok(());
    };
    let Ok(entries) = fs::read_dir(parent_of(destination)) else {
        return Ok(());
    };
    let prefix = format!(".{name}.");
    let mut left: Vec<(PathBuf, bool)> = entries
        .flatten()
        .filter_map(|entry| {
            let file_name = entry.file_name().to_string_lossy().into_owned();
            let rest = file_name.strip_prefix(&prefix)?;
            let replaced = if rest.starts_with(STAGING_MARK) || rest.starts_with(REMOVING_MARK) {
                false
            } else if rest.starts_with(REPLACED_MARK) {
                true
            } else {
                return None;
            };
            Some((entry.path(), replaced))
        })
        .collect();
    left.sort();
    for (path, replaced) in left {
        if !fs::symlink_metadata(&path).is_ok_and(|metadata| metadata.is_dir()) {
            tracing::warn!(
                "leaving {} as it is: not a folder, so not one tgm left",
                path.display()
            );
            continue;
        }
        if replaced && !exists(destination) && (kind.not_one)(&path).is_none() {
            tracing::warn!(
                "restoring {} from an interrupted run ({})",
                destination.display(),
                path.display()
            );
            fs::rename(&path, destination)
                .with_context(|| format!("restoring {}", destination.display()))?;
        } else if replaced && (kind.not_one)(&path).is_some() {
            tracing::warn!(
                "leaving {} as it is: it is not {}",
                path.display(),
                kind.name
            );
        } else {
            tracing::info!("removing {} left by an interrupted run", path.display());
            fs::remove_dir_all(&path).with_context(|| format!("removing {}", path.display()))?;
        }
    }
    Ok(())
}

/// Before reading the dataset (or other output) at `path`: if it is missing because a run was
/// killed between its two renames, put it back (with a notice). Fails, naming it, while another
/// run holds its lock.
pub fn restore_interrupted(path: &Path, kind: &OutputKind) -> Result<()> {
    let destination = follow_links(path)?;
    if exists(&destination) {
        return Ok(());
    }
    if !moved_aside(&destination) {
        return Ok(());
    }
    let _lock = DestinationLock::take(&destination)?;
    recover(&destination, kind)
}

/// Runs `read` on the output at `path` and returns what it read from one version of it.
///
/// Another run may replace the output while `read` runs (two renames, above): `read` would then
/// take some files from the old version and some from the new, and report figures of neither
/// (the manifest's rule beside the other rule's labels), or fail on a file swapped from under
/// it. Readers take no lock, so that a dataset on read-only storage can be read and a reader
/// never holds up a run. Instead the folder is held open while `read` runs, so its inode cannot
/// be reused, and compared afterwards with the folder the path names then: if another took its
/// place, `read` runs again on the new one. A run replaces its output only after writing it
/// whole, so this ends unless runs replace it back to back; after [`READ_ATTEMPTS`] it fails,
/// saying so. An output left moved aside by a killed run is put back first
/// ([`restore_interrupted`]); while a live run is between its two renames, the reader waits for
/// the second.
pub fn read_one_version<T>(
    path: &Path,
    kind: &OutputKind,
    mut read: impl FnMut() -> Result<T>,
) -> Result<T> {
    let destination = follow_links(path)?;
    let mut attempts = 0;
    loop {
        let Some(before) = Version::now(&destination, kind)? else {
            // Nothing there and nothing moved aside: `read` says what is missing.
            return read();
        };
        let result = read();
        if before.is_current(&destination) {
            return result;
        }
        attempts += 1;
        if attempts == READ_ATTEMPTS {
            bail!(
                "{} was replaced by another tgm run each of the {READ_ATTEMPTS} times it was \
                 read; read it once those runs are done",
                path.display()
            );
        }
        tracing::info!(
            "{} was replaced while it was being read; reading the new version",
            path.display()
        );
    }
}

/// How many times [`read_one_version`] reads an output that keeps being replaced.
pub const READ_ATTEMPTS: usize = 5;

/// The folders a set of outputs' paths named when a read began, held open: for a read that
/// cannot simply be done again (a merge writing into its own staging folder), which fails instead
/// when one was replaced ([`Versions::check`]).
pub struct Versions {
    held: Vec<(PathBuf, Version)>,
}

impl Versions {
    /// The folders at `paths` now (links followed; a missing one is left out, for the read to
    /// report).
    pub fn of(paths: &[PathBuf], kind: &OutputKind) -> Result<Versions> {
        let mut held = Vec::new();
        for path in paths {
            if let Some(version) = Version::now(&follow_links(path)?, kind)? {
                held.push((path.clone(), version));
            }
        }
        Ok(Versions { held })
    }

    /// Fails, naming it, if another run replaced one of the folders since [`Versions::of`].
    pub fn check(&self) -> Result<()> {
        for (path, version) in &self.held {
            if !version.is_current(&follow_links(path)?) {
                bail!(
                    "{} was replaced by another tgm run while it was being read; run this again",
                    path.display()
                );
            }
        }
        Ok(())
    }
}

/// The folder an output's path named when a read began, held open.
struct Version {
    _folder: File,
    device: u64,
    inode: u64,
}

impl Version {
    /// The folder at `destination` now; `None` when there is none and no run has one moved
    /// aside. A destination missing while a live run holds its lock is that run between its
    /// two renames, which take microseconds: it is looked for again for up to a second.
    fn now(destination: &Path, kind: &OutputKind) -> Result<Option<Version>> {
        let mut waited = std::time::Duration::ZERO;
        loop {
            match File::open(destination) {
                Ok(folder) => {
                    let metadata = folder
                        .metadata()
                        .with_context(|| format!("reading {}", destination.display()))?;
                    return Ok(Some(Version {
                        device: metadata.dev(),
                        inode: metadata.ino(),
                        _folder: folder,
                    }));
                }
                // There but not to be opened (permissions, descriptors): `read` says why.
                Err(error) if error.kind() != std::io::ErrorKind::NotFound => return Ok(None),
                Err(_) => {}
            }
            if !moved_aside(destination) {
                return Ok(None);
            }
            match restore_interrupted(destination, kind) {
                Ok(()) if exists(destination) => continue,
                // What is beside it is not one to put back.
                Ok(()) => return Ok(None),
                Err(error) if waited >= SWAP_WAIT => return Err(error),
                Err(_) => {
                    std::thread::sleep(SWAP_POLL);
                    waited += SWAP_POLL;
                }
            }
        }
    }

    fn is_current(&self, destination: &Path) -> bool {
        fs::metadata(destination)
            .is_ok_and(|now| now.dev() == self.device && now.ino() == self.inode)
    }
}

const SWAP_WAIT: std::time::Duration = std::time::Duration::from_secs(1);
const SWAP_POLL: std::time::Duration = std::time::Duration::from_millis(10);

/// Whether a folder moved aside from `destination` (by a live run or a killed one) is beside it.
fn moved_aside(destination: &Path) -> bool {
    let Some(name) = destination.file_name() else {
        return false;
    };
    let prefix = format!(".{}.{REPLACED_MARK}", name.to_string_lossy());
    fs::read_dir(parent_of(destination)).is_ok_and(|entries| {
        entries
            .flatten()
            .any(|entry| entry.file_name().to_string_lossy().starts_with(&prefix))
    })
}

impl Staging {
    /// Start writing `kind` at `destination`, under its lock. An existing destination is
    /// refused unless `replace` is set and it is one of `kind` (an empty folder is taken
    /// as it is); anything else there is refused even then.
    pub fn begin(destination: &Path, kind: &'static OutputKind, replace: bool) -> Result<Staging> {
        let destination = follow_links(destination)?;
        let parent = parent_of(&destination);
        fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
        let lock = DestinationLock::take(&destination)?;
        recover(&destination, kind)?;
        if exists(&destination) && !is_empty_dir(&destination) {
            if let Some(reason) = refusal(&destination, kind) {
                bail!(
                    "{} exists and is not {} ({reason}); tgm replaces nothing else, even with \
                     --force: choose another output, or move it away yourself",
                    destination.display(),
                    kind.name
                );
            }
            if !replace {
                bail!(
                    "{} already exists; pass --force to replace it",
                    destination.display()
                );
            }
        }
        let dir = hidden_sibling(
            &destination,
            &format!("{STAGING_MARK}{}", std::process::id()),
        )?;
        fs::create_dir(&dir).with_context(|| format!("creating {}", dir.display()))?;
        Ok(Staging {
            destination,
            kind,
            dir,
            committed: false,
            _lock: lock,
        })
    }

    /// Where to write the output's files.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Where the output ends up (symbolic links followed).
    pub fn destination(&self) -> &Path {
        &self.destination
    }

    /// Move the finished output into place.
    pub fn commit(mut self) -> Result<()> {
        sync_dir(&self.dir)?;
        // An empty folder at the destination is replaced by the rename itself, which fails
        // instead if anything has been put into it since.
        let replaced = if exists(&self.destination) && !is_empty_dir(&self.destination) {
            // Checked again: the lock keeps other tgm runs out, not people.
            if let Some(reason) = refusal(&self.destination, self.kind) {
                bail!(
                    "{} changed while it was being replaced and is no longer {} ({reason}); \
                     it is left as it is",
                    self.destination.display(),
                    self.kind.name
                );
            }
            let aside = hidden_sibling(
                &self.destination,
                &format!("{REPLACED_MARK}{}", std::process::id()),
            )?;
            fs::rename(&self.destination, &aside)
                .with_context(|| format!("moving {} aside", self.destination.display()))?;
            Some(aside)
        } else {
            None
        };
        if let Err(error) = fs::rename(&self.dir, &self.destination) {
            if let Some(aside) = &replaced {
                // Put the old one back now rather than leave it to the next run.
                let _ = fs::rename(aside, &self.destination);
            }
            return Err(error).with_context(|| {
                format!("moving the new output to {}", self.destination.display())
            });
        }
        self.committed = true;
        sync_dir(parent_of(&self.destination))?;
        if let Some(aside) = replaced {
            // Renamed before it is removed: removal goes file by file, and a folder cut short
            // under its moved-aside name would be put back as the output by the next run if the
            // new one were gone by then.
            let removing = hidden_sibling(
                &self.destination,
                &format!("{REMOVING_MARK}{}", std::process::id()),
            )?;
            fs::rename(&aside, &removing)
                .with_context(|| format!("removing the replaced {}", aside.display()))?;
            fs::remove_dir_all(&removing)
                .with_context(|| format!("removing the replaced {}", removing.display()))?;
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
    File::open(dir)
        .and_then(|handle| handle.sync_all())
        .with_context(|| format!("syncing {}", dir.display()))
}
