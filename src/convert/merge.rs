//! `tgm merge PARTS... --out DATASET`: the parts of every shard of a batch made into the dataset
//! a plain `tgm convert` of the batch makes, byte for byte, by the same tail
//! ([`super::write_dataset`]): theta over every part's sessions, labels, tables in session-id
//! order, card, manifest.
//!
//! Before any of that, the parts must be the shares of one batch: one format, one tool version
//! (this one's), one configuration and `--strict`, one listing, every shard once, and each
//! table file as its part recorded it.

use super::{write_dataset, ConvertReport};
use crate::annotate::Rule;
use crate::dataset::manifest::{InputEntry, Tool};
use crate::dataset::part::{Part, Shard, PART, PART_FILE};
use crate::dataset::relabel::Threshold;
use crate::dataset::staging::{restore_interrupted, Versions};
use crate::dataset::{Manifest, FORMAT_VERSION};
use crate::storage::output::{fetch_parts, Destination, DATASET};
use crate::storage::Location;
use anyhow::{bail, Context, Result};
use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

/// How to merge.
#[derive(Debug, Clone)]
pub struct MergeOptions {
    pub rule: Rule,
    pub threshold: Threshold,
    /// The number of shards the batch was cut into, when the user states it.
    pub shards: Option<u32>,
    /// Replace an existing dataset at the destination.
    pub replace: bool,
    /// Worker threads for the merge's parallel steps.
    pub jobs: usize,
}

/// The part folders named by `paths`: each a part, or a folder whose part folders (those
/// holding a `part.json`; hidden entries, such as a shard's staging folder, are not) are taken.
/// A part that a shard killed while replacing it (`--force`) left moved aside is put back
/// first, with a notice, as every command that reads a dataset does for a dataset.
pub fn find_parts(paths: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let mut parts = Vec::new();
    for path in paths {
        restore_interrupted(path, &PART)?;
        if path.join(PART_FILE).is_file() {
            parts.push(path.clone());
            continue;
        }
        restore_parts_in(path)?;
        let entries = fs::read_dir(path).with_context(|| format!("reading {}", path.display()))?;
        let mut found: Vec<PathBuf> = entries
            .collect::<std::io::Result<Vec<_>>>()
            .with_context(|| format!("reading {}", path.display()))?
            .into_iter()
            .filter(|entry| !entry.file_name().to_string_lossy().starts_with('.'))
            .map(|entry| entry.path())
            .filter(|entry| entry.join(PART_FILE).is_file())
            .collect();
        if found.is_empty() {
            bail!(
                "{} is not a tgm part and holds none (no {PART_FILE})",
                path.display()
            );
        }
        found.sort();
        parts.extend(found);
    }
    Ok(parts)
}

/// Put back every part of the folder `dir` that a killed shard left moved aside
/// (`.part-K-of-N.tgm-replaced-PID` with no `part-K-of-N`).
fn restore_parts_in(dir: &Path) -> Result<()> {
    let Ok(entries) = fs::read_dir(dir) else {
        return Ok(());
    };
    let mut moved_aside: Vec<String> = entries
        .flatten()
        .filter_map(|entry| {
            let name = entry.file_name().to_string_lossy().into_owned();
            let (part, _) = name.strip_prefix('.')?.split_once(".tgm-replaced-")?;
            Some(part.to_string())
        })
        .collect();
    moved_aside.sort();
    moved_aside.dedup();
    for part in moved_aside {
        restore_interrupted(&dir.join(part), &PART)?;
    }
    Ok(())
}

/// Merge the parts at `paths` (local ones: see [`find_parts`]; in object storage a part's
/// prefix, or a prefix of parts, fetched into the staging folder first) into a dataset at
/// `destination`.
pub fn merge(
    paths: &[Location],
    destination: &Location,
    options: &MergeOptions,
) -> Result<ConvertReport> {
    let local: Vec<PathBuf> = paths
        .iter()
        .filter_map(|path| path.local().map(Path::to_path_buf))
        .collect();
    let mut dirs = find_parts(&local)?;
    let output = Destination::begin(destination, &DATASET, options.replace)?;
    let copies = output.dir().join(".parts");
    // Messages name a fetched part by its URL, not by its local copy.
    let mut copied: Vec<(String, String)> = Vec::new();
    for (ordinal, location) in paths.iter().enumerate() {
        if let Location::S3(url) = location {
            for (dir, url) in fetch_parts(url, &copies.join(ordinal.to_string()))? {
                copied.push((dir.display().to_string(), url.to_string()));
                dirs.push(dir);
            }
        }
    }
    // A shard run again with --force replaces its part: what is merged is one version of each.
    let versions = Versions::of(&dirs, &PART)?;
    let merged = merge_parts(dirs, &output, options);
    // A read that failed because a part was swapped from under it says so.
    versions.check()?;
    let report = merged.map_err(|error| {
        let mut text = format!("{error:#}");
        for (copy, url) in &copied {
            text = text.replace(copy, url);
        }
        anyhow::anyhow!(text)
    })?;
    if copies.exists() {
        fs::remove_dir_all(&copies).with_context(|| format!("removing {}", copies.display()))?;
    }
    output.commit()?;
    Ok(report)
}

fn merge_parts(
    dirs: Vec<PathBuf>,
    output: &Destination,
    options: &MergeOptions,
) -> Result<ConvertReport> {
    let mut parts = dirs
        .into_iter()
        .map(|dir| Ok((Part::read(&dir)?, dir)))
        .collect::<Result<Vec<(Part, PathBuf)>>>()?;
    parts.sort_by(|a, b| (a.0.shard, &a.1).cmp(&(b.0.shard, &b.1)));
    check_parts(&parts, options.shards)?;
    let (first, first_dir) = &parts[0];
    let configuration = first.configuration.clone();
    let manifest_hash = Manifest::new("mcap", configuration.clone())?.configuration_hash;
    if manifest_hash != first.configuration_hash {
        bail!(
            "{}: its configuration hashes to {manifest_hash}, not the {} it records",
            first_dir.join(PART_FILE).display(),
            first.configuration_hash
        );
    }

    // Every input of the batch once, in name order: the manifest's order.
    let mut sessions: Vec<(InputEntry, Option<PathBuf>, &Path)> = Vec::new();
    for (part, dir) in &parts {
        for input in &part.inputs {
            let tables = input.tables.as_ref().map(|tables| dir.join(&tables.folder));
            sessions.push((input.entry.clone(), tables, dir));
        }
    }
    sessions.sort_by(|a, b| a.0.path.cmp(&b.0.path));
    for pair in sessions.windows(2) {
        if pair[0].0.path == pair[1].0.path {
            bail!(
                "{} is in two parts, {} and {}",
                pair[0].0.path,
                pair[0].2.display(),
                pair[1].2.display()
            );
        }
    }

    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(options.jobs.max(1))
        .build()?;
    pool.install(|| {
        parts
            .iter()
            .try_for_each(|(part, dir)| part.check_tables(dir))
    })?;
    let sessions = sessions
        .into_iter()
        .map(|(entry, tables, _)| (entry, tables))
        .collect();
    pool.install(|| {
        write_dataset(
            output.dir(),
            configuration,
            sessions,
            options.rule,
            options.threshold,
        )
    })
}

/// The parts (sorted by shard) are the shares of one batch, made alike, each shard once.
fn check_parts(parts: &[(Part, PathBuf)], shards: Option<u32>) -> Result<()> {
    let Some((first, first_dir)) = parts.first() else {
        bail!("no parts to merge");
    };
    let this = Tool::this();
    if first.tool != this || first.format_version != FORMAT_VERSION {
        bail!(
            "{} was made by {} {} (dataset format {}); this is {} {} (format {FORMAT_VERSION}): \
             make the parts and merge them with one tgm",
            first_dir.display(),
            first.tool.name,
            first.tool.version,
            first.format_version,
            this.name,
            this.version
        );
    }
    for (part, dir) in &parts[1..] {
        let differs = |what: &str, theirs: String, ours: String| -> Result<()> {
            if theirs != ours {
                bail!(
                    "{} and {} differ in {what}: {ours} and {theirs}; the parts of one dataset \
                     must be made alike",
                    first_dir.display(),
                    dir.display()
                );
            }
            Ok(())
        };
        differs(
            "tool version",
            format!("{} {}", part.tool.name, part.tool.version),
            format!("{} {}", first.tool.name, first.tool.version),
        )?;
        differs(
            "dataset format version",
            part.format_version.to_string(),
            first.format_version.to_string(),
        )?;
        differs(
            "configuration hash",
            part.configuration_hash.clone(),
            first.configuration_hash.clone(),
        )?;
        differs(
            "--strict",
            part.strict.to_string(),
            first.strict.to_string(),
        )?;
        differs(
            "the batch they were cut from (inputs listed, BLAKE3 of their names and sizes)",
            format!("{} inputs, {}", part.listing.inputs, part.listing.blake3),
            format!("{} inputs, {}", first.listing.inputs, first.listing.blake3),
        )?;
        differs(
            "shard count",
            part.shard.count.to_string(),
            first.shard.count.to_string(),
        )?;
    }

    let count = first.shard.count;
    if let Some(expected) = shards {
        if expected != count {
            bail!(
                "--shards {expected}, but the parts are shares of {count} shards ({} is {})",
                first_dir.display(),
                first.shard
            );
        }
    }
    let mut by_index: BTreeMap<u32, &Path> = BTreeMap::new();
    for (part, dir) in parts {
        if let Some(other) = by_index.insert(part.shard.index, dir) {
            bail!(
                "{} and {} are both shard {}",
                other.display(),
                dir.display(),
                part.shard
            );
        }
    }
    let missing: Vec<String> = (0..count)
        .filter(|index| !by_index.contains_key(index))
        .map(|index| Shard { index, count }.part_name())
        .collect();
    if !missing.is_empty() {
        const SHOWN: usize = 10;
        let more = match missing.len() {
            n if n > SHOWN => format!(" and {} more", n - SHOWN),
            _ => String::new(),
        };
        bail!(
            "{} of the {count} shards missing: {}{more}; merge needs every part (a shard \
             whose share is empty writes an empty part)",
            missing.len(),
            missing[..missing.len().min(SHOWN)].join(", ")
        );
    }
    let held: u64 = parts.iter().map(|(part, _)| part.inputs.len() as u64).sum();
    if held != first.listing.inputs {
        bail!(
            "the parts hold {held} inputs, but the batch they were cut from has {}",
            first.listing.inputs
        );
    }
    Ok(())
}
