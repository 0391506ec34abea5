//! A part: one shard's share of a batch, converted but not labelled (`tgm convert --shard K/N
//! --parts DIR`), from which `tgm merge` makes the dataset.
//!
//! ```text
//! PARTS/part-K-of-N/
//!   part.json   what the part is: its format, the tool, the configuration and its hash, which
//!               shard of how many, the listing it was cut from (inputs and their hash), and
//!               each input of the share: its manifest entry, and for a converted session its
//!               tables' folder with each file's size, BLAKE3 and rows
//!   0/          the unlabelled tables of the share's first input (graphs, nodes, edges.parquet)
//!   1/          … of its second, and so on (a skipped input has none)
//! ```
//!
//! A part is written like a dataset (a staging folder renamed into place, see
//! [`super::staging`]), so a part folder is complete or absent; a shard whose share is empty
//! writes a part with no inputs, so that merge can tell an empty share from a missing one.

use super::manifest::{hash_file, InputEntry, OutputEntry, Tool};
use super::staging::{unexpected_entry, OutputKind};
use super::{EDGES_FILE, GRAPHS_FILE, NODES_FILE};
use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::fs;
use std::path::Path;
use std::str::FromStr;

/// A part's description, inside its folder.
pub const PART_FILE: &str = "part.json";

/// Version of the part layout; bumped on any change a reader must know about.
pub const PART_FORMAT_VERSION: u32 = 1;

/// The most shards a batch is cut into: far more than there are machines to run them, and few
/// enough that a part's name stays short.
pub const MAX_SHARDS: u32 = 100_000;

/// `tgm-part/<version>`, the part's `format`.
pub fn part_format() -> String {
    format!("tgm-part/{PART_FORMAT_VERSION}")
}

/// Shard `index` of `count` (0 ≤ index < count), written `K/N`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Shard {
    pub index: u32,
    pub count: u32,
}

impl Shard {
    /// The whole batch as one shard.
    pub const WHOLE: Shard = Shard { index: 0, count: 1 };

    /// The part folder's name, `part-K-of-N` with K as wide as N, so the folders list in order.
    pub fn part_name(self) -> String {
        let width = self.count.to_string().len();
        format!("part-{:0width$}-of-{}", self.index, self.count)
    }
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl FromStr for Shard {
    type Err = String;

    fn from_str(text: &str) -> Result<Shard, String> {
        let wrong = || {
            format!(
                "must be K/N, shard K of N counting from 0 (0 <= K < N <= {MAX_SHARDS}), \
                 e.g. 0/4, not {text:?}"
            )
        };
        let (index, count) = text.split_once('/').ok_or_else(wrong)?;
        let index: u32 = index.trim().parse().map_err(|_| wrong())?;
        let count: u32 = count.trim().parse().map_err(|_| wrong())?;
        if count == 0 || count > MAX_SHARDS || index >= count {
            return Err(wrong());
        }
        Ok(Shard { index, count })
    }
}

/// The listing a shard's share was cut from: every shard of a batch must have seen the same one,
/// or the shares would not add up to the batch.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Listing {
    /// Inputs in the whole batch.
    pub inputs: u64,
    /// BLAKE3 of the JSON list of every input's `[name, size]`, in name order.
    pub blake3: String,
}

/// One input of a part's share.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PartInput {
    /// Its entry in the dataset's manifest, as `tgm convert` makes it.
    pub entry: InputEntry,
    /// Its unlabelled tables; `None` for a skipped input.
    pub tables: Option<PartTables>,
}

/// A converted session's unlabelled tables in a part.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PartTables {
    /// The folder in the part that holds them.
    pub folder: String,
    /// `graphs.parquet`, `nodes.parquet`, `edges.parquet`: size, BLAKE3 and rows of each.
    pub files: Vec<OutputEntry>,
}

/// `part.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Part {
    /// `tgm-part/<version>`.
    pub format: String,
    /// The dataset layout's version the tables are written in (the manifest's `format_version`).
    pub format_version: u32,
    pub tool: Tool,
    /// `mcap`: parts are made from recordings.
    pub source: String,
    /// The resolved configuration, as the dataset's manifest will hold it, and its hash.
    pub configuration: serde_json::Value,
    pub configuration_hash: String,
    /// `--strict`: it decides which inputs are left out, so every part must agree on it.
    pub strict: bool,
    pub shard: Shard,
    pub listing: Listing,
    /// The share's inputs, in name order.
    pub inputs: Vec<PartInput>,
}

/// What tgm writes at a part's destination, for `--force` to recognise.
pub const PART: OutputKind = OutputKind {
    name: "a tgm part",
    not_one: not_a_part,
};

fn not_a_part(dir: &Path) -> Option<String> {
    let path = dir.join(PART_FILE);
    let part: serde_json::Value = match fs::read_to_string(&path) {
        Ok(text) => match serde_json::from_str(&text) {
            Ok(value) => value,
            Err(error) => return Some(format!("its {PART_FILE} does not parse: {error}")),
        },
        Err(error) => return Some(format!("no {PART_FILE} ({error})")),
    };
    let files = match part_files(&part) {
        Ok(files) => files,
        Err(reason) => return Some(reason),
    };
    let folders: Vec<&str> = part["inputs"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|input| input["tables"]["folder"].as_str())
        .collect();
    if let Some(reason) = unexpected_entry(dir, |name, is_dir| {
        name == PART_FILE || (is_dir && folders.contains(&name))
    }) {
        return Some(reason);
    }
    // A table folder is the part's too, so what is in it is looked at as well.
    folders.iter().find_map(|folder| {
        unexpected_entry(&dir.join(folder), |name, is_dir| {
            !is_dir && files.contains(&format!("{folder}/{name}"))
        })
        .map(|reason| format!("its folder {folder}: {reason}"))
    })
}

fn written_by_tgm(part: &serde_json::Value) -> Result<(), String> {
    // Any version: a part of another tgm version is still one tgm wrote.
    if part["tool"]["name"] != "tgm" || !part["format"].as_str().is_some_and(is_part_format) {
        return Err(format!("its {PART_FILE} was not written by tgm"));
    }
    Ok(())
}

/// The files a part's `part.json` lists (`FOLDER/TABLE` of each converted input), or why it is
/// not one tgm wrote.
pub fn part_files(part: &serde_json::Value) -> Result<Vec<String>, String> {
    written_by_tgm(part)?;
    let mut files = Vec::new();
    for input in part["inputs"].as_array().into_iter().flatten() {
        let Some(folder) = input["tables"]["folder"].as_str() else {
            continue;
        };
        for file in input["tables"]["files"].as_array().into_iter().flatten() {
            if let Some(file) = file["file"].as_str() {
                files.push(format!("{folder}/{file}"));
            }
        }
    }
    Ok(files)
}

fn is_part_format(format: &str) -> bool {
    format.starts_with("tgm-part/")
}

/// The three tables a converted session's folder holds, in the order a part lists them.
const TABLE_FILES: [&str; 3] = [GRAPHS_FILE, NODES_FILE, EDGES_FILE];

impl Part {
    /// `part.json` of the part folder `dir`, whose format this tgm reads.
    pub fn read(dir: &Path) -> Result<Part> {
        let path = dir.join(PART_FILE);
        let text = fs::read_to_string(&path)
            .with_context(|| format!("reading the part {}", path.display()))?;
        let format: serde_json::Value =
            serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
        let format = format["format"].as_str().unwrap_or_default();
        if format != part_format() {
            bail!(
                "{}: format {format:?} (this tgm reads {})",
                path.display(),
                part_format()
            );
        }
        let part: Part =
            serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
        for input in &part.inputs {
            if let Some(tables) = &input.tables {
                let names: Vec<&str> = tables.files.iter().map(|f| f.file.as_str()).collect();
                let folder_is_plain = !tables.folder.is_empty()
                    && !tables.folder.starts_with('.')
                    && !tables.folder.contains('/');
                if names != TABLE_FILES || !folder_is_plain {
                    bail!(
                        "{}: the tables of {} are listed as {:?} in {:?}, not the three tables \
                         in a folder of the part",
                        path.display(),
                        input.entry.path,
                        names,
                        tables.folder
                    );
                }
            }
        }
        Ok(part)
    }

    /// Write `part.json` into a (staging) folder, synced.
    pub fn write(&self, dir: &Path) -> Result<()> {
        super::manifest::write_pretty_json(&dir.join(PART_FILE), self)
    }

    /// Check every table file of the part folder `dir` against the size and BLAKE3 its
    /// `part.json` records: a file cut short, changed or missing is an error naming it.
    pub fn check_tables(&self, dir: &Path) -> Result<()> {
        for input in &self.inputs {
            let Some(tables) = &input.tables else {
                continue;
            };
            for recorded in &tables.files {
                let path = dir.join(&tables.folder).join(&recorded.file);
                let (size, blake3) = hash_file(&path).with_context(|| {
                    format!(
                        "the part {} lacks a table of {}",
                        dir.display(),
                        input.entry.path
                    )
                })?;
                if size != recorded.size || blake3 != recorded.blake3 {
                    bail!(
                        "{} is {size} bytes with BLAKE3 {blake3}, but its {PART_FILE} records \
                         {} bytes with BLAKE3 {}: the part was damaged or changed; make it again \
                         (tgm convert --shard {} --force)",
                        path.display(),
                        recorded.size,
                        recorded.blake3,
                        self.shard
                    );
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_parse_from_k_of_n_and_refuse_the_rest() {
        assert_eq!("0/1".parse(), Ok(Shard::WHOLE));
        assert_eq!("3/4".parse(), Ok(Shard { index: 3, count: 4 }));
        assert_eq!(
            "99999/100000".parse(),
            Ok(Shard {
                index: 99_999,
                count: 100_000
            })
        );
        for bad in [
            "4/4", "0/0", "1", "-1/4", "1/-4", "a/b", "1/4/5", "", "0/100001",
        ] {
            assert!(bad.parse::<Shard>().is_err(), "{bad:?}");
        }
    }

    #[test]
    fn part_names_list_in_shard_order() {
        let name = |index, count| Shard { index, count }.part_name();
        assert_eq!(name(0, 1), "part-0-of-1");
        assert_eq!(name(3, 12), "part-03-of-12");
        assert_eq!(name(7, 100), "part-007-of-100");
    }
}
