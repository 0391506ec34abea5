//! A dataset or a part written to a [`Location`]: built in a local staging folder as always
//! ([`crate::dataset::staging`]), then, for a local destination, renamed into place, and for an
//! `s3://` prefix, uploaded object by object, its manifest last.
//!
//! Object storage has no rename, so "complete" is the manifest (`manifest.json` of a dataset,
//! `part.json` of a part): it is uploaded only once every object it lists is there, each one
//! complete (one PUT, or a multipart upload completed). An upload first writes the marker
//! [`UPLOAD_MARKER`] at the prefix, naming every object the run may leave behind (those it
//! writes and those of the dataset it replaces); with `--force` the old manifest is deleted next,
//! so the old dataset stops being one before any of its objects change. After the new manifest
//! come the deletion of the old dataset's objects that the new one does not list, and of the
//! marker. A run killed at any point leaves no manifest or a complete dataset.
//!
//! What is at a prefix before a run decides, as for a folder: nothing, or what the marker of an
//! interrupted upload lists, is written over (taken over with a notice); a dataset tgm wrote
//! (its manifest, and only objects it or a marker lists) is replaced with `--force`; anything
//! else is refused even then, naming the object in the way.
//!
//! Object storage has no advisory lock: two runs writing one prefix at once are not stopped
//! (each shard of a batch writes a prefix of its own). Runs on one host are, by the lock of
//! their local staging folder.

use super::s3::{self, Object};
use super::{Location, ObjectUrl};
use crate::dataset::part::{part_files, PART_FILE};
use crate::dataset::staging::{self, dataset_files, OutputKind, Staging};
use crate::dataset::MANIFEST_FILE;
use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::path::{Path, PathBuf};

/// What tgm writes at a destination: how a local one is recognised, and the manifest that makes
/// one complete, with the files it lists.
pub struct Kind {
    pub local: &'static OutputKind,
    /// The file written last, whose presence says the output is complete.
    pub manifest: &'static str,
    /// The files a manifest of this kind lists besides itself, or why it is not one tgm wrote.
    pub files: fn(&serde_json::Value) -> Result<Vec<String>, String>,
}

pub const DATASET: Kind = Kind {
    local: &staging::DATASET,
    manifest: MANIFEST_FILE,
    files: dataset_files,
};

pub const PART: Kind = Kind {
    local: &crate::dataset::part::PART,
    manifest: PART_FILE,
    files: part_files,
};

/// The object an upload writes first and deletes last.
pub const UPLOAD_MARKER: &str = ".tgm-upload.json";

/// [`UPLOAD_MARKER`]'s content.
#[derive(Debug, Serialize, Deserialize)]
struct Marker {
    /// `tgm-upload/1`.
    format: String,
    host: String,
    pid: u32,
    /// Every object (relative to the prefix) the upload may leave behind.
    objects: Vec<String>,
}

/// An output being written: a staging folder, and where it goes.
pub struct Destination {
    staging: Staging,
    remote: Option<Remote>,
}

struct Remote {
    url: ObjectUrl,
    kind: &'static Kind,
    /// The objects at the prefix before the run (all tgm's, or the run was refused).
    found: BTreeSet<String>,
    /// Whether they are a complete output (its manifest is there).
    complete: bool,
}

impl Destination {
    /// Start writing `kind` at `location`. An existing output is refused unless `replace` is
    /// set and it is one of `kind` that tgm wrote; anything else is refused even then.
    pub fn begin(location: &Location, kind: &'static Kind, replace: bool) -> Result<Destination> {
        match location {
            Location::Local(path) => Ok(Destination {
                staging: Staging::begin(path, kind.local, replace)?,
                remote: None,
            }),
            Location::S3(url) => {
                // The local lock keeps a second run on this host out from here on.
                let staging = Staging::begin(&scratch_for(url), kind.local, true)?;
                let remote = Remote::check(url, kind, replace)?;
                Ok(Destination {
                    staging,
                    remote: Some(remote),
                })
            }
        }
    }

    /// Where to write the output's files.
    pub fn dir(&self) -> &Path {
        self.staging.dir()
    }

    /// Where the output ends up (a local one's symbolic links followed).
    pub fn location(&self) -> Location {
        match &self.remote {
            Some(remote) => Location::S3(remote.url.clone()),
            None => Location::Local(self.staging.destination().to_path_buf()),
        }
    }

    /// Put the finished output in place: renamed, or uploaded with its manifest last.
    pub fn commit(self) -> Result<()> {
        let Destination { staging, remote } = self;
        let Some(remote) = remote else {
            return staging.commit();
        };
        let uploaded = remote.upload(staging.dir());
        // The staging folder and its lock go with `staging`; then their folder, now empty.
        let scratch = staging.destination().parent().map(Path::to_path_buf);
        drop(staging);
        if let Some(scratch) = scratch {
            let _ = fs::remove_dir(scratch);
        }
        uploaded
    }
}

/// The local folder an output bound for `url` is staged in: one per URL, so that the lock of
/// its staging folder keeps two runs on this host from writing one prefix.
fn scratch_for(url: &ObjectUrl) -> PathBuf {
    let hash = blake3::hash(url.to_string().as_bytes()).to_hex();
    let name = match url.name() {
        "" => "bucket",
        name => name,
    };
    std::env::temp_dir()
        .join("tgm-uploads")
        .join(&hash.as_str()[..16])
        .join(name)
}

impl Remote {
    fn check(url: &ObjectUrl, kind: &'static Kind, replace: bool) -> Result<Remote> {
        let prefix = url.prefix();
        let found: BTreeSet<String> = s3::list(url)?
            .into_iter()
            .filter_map(|(key, _)| key.strip_prefix(&prefix).map(str::to_string))
            .collect();
        let mut known: BTreeSet<String> = BTreeSet::new();
        if found.contains(UPLOAD_MARKER) {
            let marker = read_marker(&url.join(UPLOAD_MARKER))?;
            known.extend(marker.objects);
            known.insert(UPLOAD_MARKER.to_string());
        }
        let complete = found.contains(kind.manifest);
        if complete {
            let manifest_url = url.join(kind.manifest);
            let listed = s3::get_json(&manifest_url)?
                .map(|bytes| serde_json::from_slice::<serde_json::Value>(&bytes))
                .transpose()
                .map_err(|error| format!("its {} does not parse: {error}", kind.manifest))
                .and_then(|manifest| match manifest {
                    Some(manifest) => (kind.files)(&manifest),
                    None => Ok(Vec::new()),
                });
            match listed {
                Ok(files) => known.extend(files),
                Err(reason) => refuse(url, kind, &reason)?,
            }
            known.insert(kind.manifest.to_string());
        }
        if let Some(other) = found.iter().find(|name| !known.contains(*name)) {
            let reason = format!(
                "it holds {}, which tgm did not write there",
                url.join(other)
            );
            refuse(url, kind, &reason)?;
        }
        if complete && !replace {
            bail!("{url} already exists; pass --force to replace it");
        }
        if !complete && !found.is_empty() {
            tracing::warn!(
                "taking over the {} object(s) an interrupted upload left at {url}",
                found.len()
            );
        }
        Ok(Remote {
            url: url.clone(),
            kind,
            found,
            complete,
        })
    }

    fn upload(self, dir: &Path) -> Result<()> {
        let kind = self.kind;
        let mut files = Vec::new();
        walk(dir, "", &mut files)?;
        files.retain(|file| file != kind.manifest);
        if !dir.join(kind.manifest).is_file() {
            bail!("{}: no {} to upload", dir.display(), kind.manifest);
        }
        let mut objects: BTreeSet<String> = self.found.iter().cloned().collect();
        objects.extend(files.iter().cloned());
        objects.insert(kind.manifest.to_string());
        objects.remove(UPLOAD_MARKER);
        let marker = Marker {
            format: "tgm-upload/1".into(),
            host: crate::process::host_name(),
            pid: std::process::id(),
            objects: objects.into_iter().collect(),
        };
        let mut text = serde_json::to_vec_pretty(&marker)?;
        text.push(b'\n');
        s3::put_bytes(&self.url.join(UPLOAD_MARKER), text)?;
        if self.complete {
            s3::delete(&self.url.join(kind.manifest))?;
        }
        tracing::info!(
            "uploading {} object(s) to {}, {} last",
            files.len() + 1,
            self.url,
            kind.manifest
        );
        for file in &files {
            tracing::debug!("uploading {}", self.url.join(file));
            s3::put_file(&self.url.join(file), &dir.join(file))?;
        }
        s3::put_file(&self.url.join(kind.manifest), &dir.join(kind.manifest))?;
        let written: BTreeSet<&str> = files.iter().map(String::as_str).collect();
        for stale in &self.found {
            if !written.contains(stale.as_str()) && stale != kind.manifest && stale != UPLOAD_MARKER
            {
                tracing::debug!(
                    "deleting {}, which the new {} does not list",
                    self.url.join(stale),
                    kind.manifest
                );
                s3::delete(&self.url.join(stale))?;
            }
        }
        s3::delete(&self.url.join(UPLOAD_MARKER))
    }
}

fn refuse(url: &ObjectUrl, kind: &Kind, reason: &str) -> Result<()> {
    bail!(
        "{url} exists and is not {} ({reason}); tgm replaces nothing else, even with --force: \
         choose another output, or remove it yourself",
        kind.local.name
    )
}

fn read_marker(url: &ObjectUrl) -> Result<Marker> {
    let bytes = s3::get_json(url)?.unwrap_or_default();
    serde_json::from_slice(&bytes).with_context(|| {
        format!("{url} is not the marker of a tgm upload; remove it if no tgm run is writing there")
    })
}

/// The files under `dir`, `/`-separated relative to it, sorted.
fn walk(dir: &Path, relative: &str, files: &mut Vec<String>) -> Result<()> {
    let mut entries: Vec<fs::DirEntry> = fs::read_dir(dir)
        .with_context(|| format!("reading {}", dir.display()))?
        .collect::<std::io::Result<_>>()
        .with_context(|| format!("reading {}", dir.display()))?;
    entries.sort_by_key(|entry| entry.file_name());
    for entry in entries {
        let name = entry.file_name().to_string_lossy().into_owned();
        let path = match relative {
            "" => name,
            _ => format!("{relative}/{name}"),
        };
        if entry.file_type()?.is_dir() {
            walk(&entry.path(), &path, files)?;
        } else {
            files.push(path);
        }
    }
    Ok(())
}

/// Local copies, under `into`, of the parts at `url`: the part there, or every part folder
/// directly under the prefix (one holding a `part.json`; hidden names are not parts). Only the
/// part.json and the tables it lists are fetched. Returns each copy's folder and its URL.
pub fn fetch_parts(url: &ObjectUrl, into: &Path) -> Result<Vec<(PathBuf, ObjectUrl)>> {
    let prefix = url.prefix();
    let objects: BTreeMap<String, u64> = s3::list(url)?
        .into_iter()
        .filter_map(|(key, size)| Some((key.strip_prefix(&prefix)?.to_string(), size)))
        .collect();
    let folders: Vec<&str> = match objects.contains_key(PART_FILE) {
        true => vec![""],
        false => objects
            .keys()
            .filter_map(|name| name.strip_suffix(&format!("/{PART_FILE}")))
            .filter(|folder| !folder.contains('/') && !folder.starts_with('.'))
            .collect(),
    };
    if folders.is_empty() {
        bail!("{url} is not a tgm part and holds none (no {PART_FILE})");
    }
    let mut parts = Vec::with_capacity(folders.len());
    for (ordinal, folder) in folders.into_iter().enumerate() {
        let part_url = url.join(folder);
        let name = match part_url.name() {
            "" => "part",
            name => name,
        };
        let local = into.join(format!("{ordinal}-{name}"));
        fs::create_dir_all(&local).with_context(|| format!("creating {}", local.display()))?;
        let manifest_url = part_url.join(PART_FILE);
        let Some(bytes) = s3::get_json(&manifest_url)? else {
            bail!("{manifest_url} went away while the parts were read");
        };
        let manifest: serde_json::Value =
            serde_json::from_slice(&bytes).with_context(|| format!("parsing {manifest_url}"))?;
        fs::write(local.join(PART_FILE), &bytes)
            .with_context(|| format!("writing {}", local.display()))?;
        let files = part_files(&manifest)
            .map_err(|reason| anyhow::anyhow!("{part_url} is not a tgm part: {reason}"))?;
        for file in files {
            if file
                .split('/')
                .any(|segment| matches!(segment, "" | "." | ".."))
            {
                bail!("{manifest_url} lists {file:?}, which is no file of a part");
            }
            let key = match folder {
                "" => file.clone(),
                _ => format!("{folder}/{file}"),
            };
            // A table missing from the listing is left out: the merge's check of the part's
            // tables names it.
            let Some(&size) = objects.get(&key) else {
                continue;
            };
            let target = local.join(&file);
            if let Some(parent) = target.parent() {
                fs::create_dir_all(parent)
                    .with_context(|| format!("creating {}", parent.display()))?;
            }
            Object::new(&url.join(&key), size)?.download(&target)?;
        }
        parts.push((local, part_url));
    }
    Ok(parts)
}
