//! `manifest.json`: how a dataset was made, and a content hash of every input and output.
//!
//! It holds no clock time and no absolute machine state, so the same inputs and configuration give
//! a byte-identical manifest.

use super::{EDGES_FILE, FORMAT_VERSION, GRAPHS_FILE, MANIFEST_FILE, NODES_FILE};
use crate::record::diagnostics::DiagnosticSummary;
use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use std::fs::File;
use std::io::Write;
use std::path::Path;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// `tgm-dataset/<format_version>`, the name every tgm JSON document starts with. A manifest
    /// without it is read by its `format_version` alone.
    #[serde(default = "dataset_format")]
    pub format: String,
    pub format_version: u32,
    pub tool: Tool,
    /// `mcap` for converted recordings, `legacy-csv` for an imported CSV tree.
    pub source: String,
    /// The resolved configuration the tables were made with.
    pub configuration: serde_json::Value,
    /// BLAKE3 of the configuration's canonical JSON.
    pub configuration_hash: String,
    /// How `y_who` / `y_what` were made; `None` for an unlabelled dataset.
    pub labels: Option<LabelsEntry>,
    pub inputs: Vec<InputEntry>,
    pub outputs: Vec<OutputEntry>,
}

/// The manifest's `format`: the dataset layout's name and version.
pub fn dataset_format() -> String {
    format!("tgm-dataset/{FORMAT_VERSION}")
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Tool {
    pub name: String,
    pub version: String,
}

impl Tool {
    pub fn this() -> Tool {
        Tool {
            name: "tgm".into(),
            version: env!("CARGO_PKG_VERSION").into(),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LabelsEntry {
    pub rule: String,
    /// `None` when the dataset has no voiced node rows to take a mean of: then no pitch is high.
    pub theta: Option<f64>,
    /// `dataset_mean` (mean of `pitch_mean` over the dataset's non-null node rows) or `given`.
    pub theta_source: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InputStatus {
    Converted,
    Skipped,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InputEntry {
    /// A recording's path relative to the input root, `/`-separated (convert's `--input-root`,
    /// by default the deepest folder holding every input), so the same inputs mounted elsewhere
    /// give the same manifest; its diagnostics name it so too. An imported CSV's path under the
    /// tree given.
    pub path: String,
    pub size: u64,
    pub blake3: String,
    pub session_id: Option<String>,
    pub group_size: Option<usize>,
    pub decisions: u64,
    pub status: InputStatus,
    /// Why a skipped input was left out.
    pub skip_reason: Option<String>,
    /// Per diagnostic kind: severity, count and first occurrence.
    pub diagnostics: Vec<DiagnosticSummary>,
}

impl InputEntry {
    /// The entry of an input left out, as far as it was read: nothing yet.
    pub fn skipped(path: String, reason: Option<String>) -> InputEntry {
        InputEntry {
            path,
            size: 0,
            blake3: String::new(),
            session_id: None,
            group_size: None,
            decisions: 0,
            status: InputStatus::Skipped,
            skip_reason: reason,
            diagnostics: Vec::new(),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OutputEntry {
    pub file: String,
    /// Rows of a table; `None` for the dataset card's files.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rows: Option<u64>,
    pub size: u64,
    pub blake3: String,
}

/// BLAKE3 of a file's contents, hex, streamed.
///
/// Read through `update_reader`'s 64 KiB buffer: `std::io::copy`'s 8 KiB reads are too short for
/// the widest SIMD kernels (AVX-512 hashes 16 KiB at once).
pub fn hash_file(path: &Path) -> Result<(u64, String)> {
    let mut hasher = blake3::Hasher::new();
    let file = File::open(path).with_context(|| format!("opening {}", path.display()))?;
    hasher
        .update_reader(file)
        .with_context(|| format!("reading {}", path.display()))?;
    Ok((hasher.count(), hasher.finalize().to_hex().to_string()))
}

/// BLAKE3 of a value's JSON text, hex.
pub fn hash_json<T: Serialize>(value: &T) -> Result<String> {
    Ok(blake3::hash(&serde_json::to_vec(value)?)
        .to_hex()
        .to_string())
}

/// Output entries for the three tables of a folder, with their row counts.
pub fn table_outputs(dir: &Path, rows: [u64; 3]) -> Result<Vec<OutputEntry>> {
    [GRAPHS_FILE, NODES_FILE, EDGES_FILE]
        .into_iter()
        .zip(rows)
        .map(|(file, rows)| {
            let (size, blake3) = hash_file(&dir.join(file))?;
            Ok(OutputEntry {
                file: file.to_string(),
                rows: Some(rows),
                size,
                blake3,
            })
        })
        .collect()
}

impl Manifest {
    pub fn new(source: &str, configuration: serde_json::Value) -> Result<Manifest> {
        Ok(Manifest {
            format: dataset_format(),
            format_version: FORMAT_VERSION,
            tool: Tool::this(),
            source: source.to_string(),
            configuration_hash: hash_json(&configuration)?,
            configuration,
            labels: None,
            inputs: Vec::new(),
            outputs: Vec::new(),
        })
    }

    pub fn read(dataset: &Path) -> Result<Manifest> {
        let path = dataset.join(MANIFEST_FILE);
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("reading {}", path.display()))?;
        let manifest: Manifest =
            serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
        anyhow::ensure!(
            manifest.format_version == FORMAT_VERSION && manifest.format == dataset_format(),
            "{}: format {} version {} (this tgm reads {} version {FORMAT_VERSION})",
            path.display(),
            manifest.format,
            manifest.format_version,
            dataset_format()
        );
        Ok(manifest)
    }

    /// [`Manifest::read`], with every table it lists checked against its size and BLAKE3: what
    /// a command that reads a dataset takes as the dataset. A table edited, cut or replaced after
    /// tgm wrote it (rows added with pyarrow, another dataset's table copied in) would otherwise
    /// be read under this manifest, its figures printed as this dataset's with exit 0. The card's
    /// files (`README.md`, `stats.json`) are not checked: a card is edited before publishing,
    /// and nothing reads it back.
    pub fn read_verified(dataset: &Path) -> Result<Manifest> {
        let manifest = Manifest::read(dataset)?;
        for output in manifest
            .outputs
            .iter()
            .filter(|output| output.rows.is_some())
        {
            anyhow::ensure!(
                !output.file.contains(['/', '\\']) && output.file != "..",
                "{}: lists {:?}, which is not a file of the dataset's folder",
                dataset.join(MANIFEST_FILE).display(),
                output.file
            );
            let path = dataset.join(&output.file);
            let (size, blake3) = hash_file(&path)?;
            anyhow::ensure!(
                size == output.size && blake3 == output.blake3,
                "{}: not the file the manifest lists ({size} bytes, BLAKE3 {}; the manifest says \
                 {} bytes, {}): it changed after tgm wrote the dataset",
                path.display(),
                blake3.chars().take(16).collect::<String>(),
                output.size,
                output.blake3.chars().take(16).collect::<String>()
            );
        }
        Ok(manifest)
    }

    /// Write into a (staging) folder, synced.
    pub fn write(&self, dir: &Path) -> Result<()> {
        write_pretty_json(&dir.join(MANIFEST_FILE), self)
    }
}

/// `value` as pretty JSON with one trailing newline, written to `path` and synced: the form of
/// every JSON file a dataset or a part holds.
pub fn write_pretty_json<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    let mut text = serde_json::to_string_pretty(value)?;
    text.push('\n');
    let mut file = File::create(path).with_context(|| format!("creating {}", path.display()))?;
    file.write_all(text.as_bytes())
        .and_then(|()| file.sync_all())
        .with_context(|| format!("writing {}", path.display()))
}
