//! Batch conversion: recordings in, one labelled dataset out (contract section 6).
//!
//! Each session is a replay of its log through a [`SessionState`], in parallel across sessions.
//! Each worker writes its session's tables to a part folder inside the staging folder, so memory
//! follows the sessions being converted, not the batch. Once every session is done, theta is taken
//! over all of them (it is a dataset-wide mean), and the parts are merged in session-id order with
//! their labels: the output depends on neither the number of jobs nor the order of the inputs.

use crate::annotate::Rule;
use crate::config::PipelineConfig;
use crate::dataset::card::write_card;
use crate::dataset::manifest::{hash_file, table_outputs, InputEntry, InputStatus};
use crate::dataset::relabel::{merge_and_label, Threshold, CHUNK_DECISIONS};
use crate::dataset::staging::{Staging, DATASET};
use crate::dataset::{DatasetWriter, Manifest, SessionGraphs};
use crate::model::LogTime;
use crate::record::reader::require_regular_file;
use crate::record::rosbag2;
use crate::record::topic_map::TopicMap;
use crate::record::{Diagnostics, Recording, Severity};
use crate::session::SessionState;
use crate::status::Outcome;
use anyhow::{bail, Context, Result};
use rayon::prelude::*;
use std::cmp::Reverse;
use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Everything that decides what a batch turns into, plus how to run it.
#[derive(Debug, Clone)]
pub struct ConvertOptions {
    pub config: PipelineConfig,
    pub rule: Rule,
    pub threshold: Threshold,
    /// Worker threads; sessions are the unit of parallelism.
    pub jobs: usize,
    /// Any data loss in a session leaves the session out.
    pub strict: bool,
    /// Replace an existing dataset at the destination.
    pub replace: bool,
    /// The topic map the recordings are read through, if any.
    pub map: Option<Arc<TopicMap>>,
}

/// Callbacks for a progress display; called from worker threads.
pub struct ProgressHooks<'a> {
    /// Messages replayed since the last call.
    pub messages: &'a (dyn Fn(u64) + Sync),
    /// A session finished (converted or skipped).
    pub session_done: &'a (dyn Fn(&InputEntry) + Sync),
}

/// Messages between two progress calls: rare enough to cost nothing, often enough for a display.
const PROGRESS_EVERY: u64 = 50_000;

/// What a batch produced.
#[derive(Debug, Clone)]
pub struct ConvertReport {
    pub manifest: Manifest,
    pub outcome: Outcome,
}

impl ConvertReport {
    pub fn converted(&self) -> impl Iterator<Item = &InputEntry> {
        self.manifest
            .inputs
            .iter()
            .filter(|input| input.status == InputStatus::Converted)
    }

    pub fn skipped(&self) -> impl Iterator<Item = &InputEntry> {
        self.manifest
            .inputs
            .iter()
            .filter(|input| input.status == InputStatus::Skipped)
    }

    pub fn decisions(&self) -> u64 {
        self.converted().map(|input| input.decisions).sum()
    }
}

/// The `.mcap` files named by `paths`: files as given, folders searched recursively, a rosbag2 bag
/// (a folder with `metadata.yaml`) its one MCAP file. Sorted by path, each file once, so the
/// batch does not depend on the order the inputs were given in.
/// Anything named that is neither a folder nor a regular file (a FIFO, a device) is an error
/// before any work; met in a folder, it is skipped with a warning.
pub fn find_inputs(paths: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let mut found = BTreeMap::new();
    for path in paths {
        let metadata = fs::metadata(path).with_context(|| format!("input {}", path.display()))?;
        if metadata.is_dir() {
            collect_mcap_files(path, &mut found)?;
        } else {
            require_regular_file(path).with_context(|| format!("input {}", path.display()))?;
            add_input(path, &mut found)?;
        }
    }
    if found.is_empty() {
        bail!("no .mcap recordings found in the inputs given");
    }
    let mut inputs: Vec<PathBuf> = found.into_values().collect();
    inputs.sort();
    Ok(inputs)
}

fn add_input(path: &Path, found: &mut BTreeMap<PathBuf, PathBuf>) -> Result<()> {
    let canonical = fs::canonicalize(path).with_context(|| format!("input {}", path.display()))?;
    found.entry(canonical).or_insert_with(|| path.to_path_buf());
    Ok(())
}

fn collect_mcap_files(dir: &Path, found: &mut BTreeMap<PathBuf, PathBuf>) -> Result<()> {
    let mut entries: Vec<_> = fs::read_dir(dir)
        .with_context(|| format!("reading folder {}", dir.display()))?
        .collect::<std::io::Result<_>>()
        .with_context(|| format!("reading folder {}", dir.display()))?;
    if rosbag2::is_bag(dir) {
        let recording = rosbag2::recording_of(dir).map_err(anyhow::Error::msg)?;
        return add_input(&recording, found);
    }
    entries.sort_by_key(|entry| entry.file_name());
    for entry in entries {
        let path = entry.path();
        let file_type = entry
            .file_type()
            .with_context(|| format!("reading {}", path.display()))?;
        if file_type.is_dir() {
            collect_mcap_files(&path, found)?;
        } else if path.extension().is_some_and(|ext| ext == "mcap") {
            match require_regular_file(&path) {
                Ok(()) => add_input(&path, found)?,
                Err(error) if error.kind() == std::io::ErrorKind::InvalidInput => {
                    tracing::warn!("{}: skipped: {error}", path.display())
                }
                Err(error) => {
                    return Err(error).with_context(|| format!("input {}", path.display()))
                }
            }
        }
    }
    Ok(())
}

/// One session's result: its manifest entry, and where its unlabelled tables are.
struct SessionPart {
    entry: InputEntry,
    part: Option<PathBuf>,
    /// Skipped, or converted with messages skipped.
    lost_data: bool,
    log: SessionLog,
}

/// What a session's log lines say, kept until every session is done.
#[derive(Default)]
struct SessionLog {
    diagnostics: Diagnostics,
    /// The session's first log time, for diagnostics' times in seconds.
    start: Option<LogTime>,
}

impl SessionPart {
    /// Each diagnostic once, then whether the session was left out. Logged after the batch, in
    /// input order: workers finish in no fixed order.
    fn log(&self) {
        for summary in self.log.diagnostics.summaries() {
            tracing::warn!("{}", summary.display_from(self.log.start));
        }
        if self.entry.status == InputStatus::Skipped {
            let reason = self.entry.skip_reason.as_deref().unwrap_or_default();
            match self.log.diagnostics.worst() {
                // The fatal diagnostic just logged is the reason.
                Some(Severity::Fatal) => {
                    tracing::warn!("{}: left out of the dataset", self.entry.path)
                }
                _ => tracing::warn!("{}: left out of the dataset: {reason}", self.entry.path),
            }
        }
    }
}

/// Convert `inputs` (from [`find_inputs`]) into a dataset at `destination`.
pub fn convert(
    inputs: &[PathBuf],
    destination: &Path,
    options: &ConvertOptions,
    progress: &ProgressHooks,
) -> Result<ConvertReport> {
    // A map that does not fit a recording is the user's to fix before anything is written.
    if let Some(map) = &options.map {
        for input in inputs {
            map.check(input)?;
        }
    }
    let staging = Staging::begin(destination, &DATASET, options.replace)?;
    let parts_dir = staging.dir().join(".parts");
    fs::create_dir(&parts_dir).with_context(|| format!("creating {}", parts_dir.display()))?;

    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(options.jobs.max(1))
        .build()?;
    // Largest files first, each to whichever worker is free next (`par_bridge` hands items out
    // in order, on demand): a long session that started last would keep one worker busy while
    // the others idle. The order of work never reaches the output (parts merge by session id).
    let mut order: Vec<(u64, usize)> = inputs
        .iter()
        .enumerate()
        .map(|(ordinal, path)| (fs::metadata(path).map_or(0, |meta| meta.len()), ordinal))
        .collect();
    order.sort_by_key(|&(size, ordinal)| (Reverse(size), ordinal));
    let mut parts: Vec<(usize, SessionPart)> = pool.install(|| {
        order
            .into_iter()
            .par_bridge()
            .map(|(_, ordinal)| {
                let part = convert_session(
                    &inputs[ordinal],
                    &parts_dir.join(ordinal.to_string()),
                    options,
                    progress,
                );
                (progress.session_done)(&part.entry);
                (ordinal, part)
            })
            .collect()
    });
    parts.sort_by_key(|&(ordinal, _)| ordinal);
    let parts: Vec<SessionPart> = parts.into_iter().map(|(_, part)| part).collect();
    for part in &parts {
        part.log();
    }

    let mut converted: Vec<&SessionPart> = parts.iter().filter(|p| p.part.is_some()).collect();
    if converted.is_empty() {
        // An empty dataset would pass for a result; there is none, so nothing is written.
        let reasons: Vec<String> = parts
            .iter()
            .map(|part| {
                format!(
                    "{}: {}",
                    part.entry.path,
                    part.entry.skip_reason.as_deref().unwrap_or("skipped")
                )
            })
            .collect();
        bail!(
            "no session could be converted, so no dataset was written: {}",
            reasons.join("; ")
        );
    }
    converted.sort_by(|a, b| a.entry.session_id.cmp(&b.entry.session_id));
    for pair in converted.windows(2) {
        if pair[0].entry.session_id == pair[1].entry.session_id {
            bail!(
                "{} and {} have the same session id {:?}; a dataset holds each session once",
                pair[0].entry.path,
                pair[1].entry.path,
                pair[0].entry.session_id.as_deref().unwrap_or_default()
            );
        }
    }

    // On the pool too: with one job the merge then reuses the memory its worker thread's
    // allocator arena kept from the replay, instead of growing the main thread's arena as well
    // (measured: the resident peak converting a 40-minute session fell from 20.8 to 18.1 MB).
    let sources = converted
        .iter()
        .map(|part| part_dir(part))
        .collect::<Result<Vec<&Path>>>()?;
    let merged =
        pool.install(|| merge_and_label(&sources, staging.dir(), options.rule, options.threshold))?;
    let rows = merged.rows;
    fs::remove_dir_all(&parts_dir).with_context(|| format!("removing {}", parts_dir.display()))?;

    let mut configuration = serde_json::to_value(&options.config)?;
    if let (Some(map), serde_json::Value::Object(fields)) = (&options.map, &mut configuration) {
        // The map decides what the recordings become, so it is part of the configuration: its
        // text and hash (not its path, which says nothing about its content).
        fields.insert(
            "topic_map".into(),
            serde_json::json!({ "blake3": map.blake3, "text": map.text }),
        );
    }
    let mut manifest = Manifest::new("mcap", configuration)?;
    manifest.labels = Some(merged.labels);
    let lost = parts.iter().any(|part| part.lost_data);
    manifest.inputs = parts.into_iter().map(|part| part.entry).collect();
    manifest.outputs = table_outputs(staging.dir(), [rows.graphs, rows.nodes, rows.edges])?;
    // The card's queries run on the pool too, so `--jobs` bounds the threads of the whole run.
    let card = pool.install(|| write_card(staging.dir(), &manifest))?;
    manifest.outputs.extend(card);
    manifest.write(staging.dir())?;
    staging.commit()?;

    Ok(ConvertReport {
        manifest,
        outcome: if lost {
            Outcome::DataLoss
        } else {
            Outcome::Clean
        },
    })
}

/// A converted session's unlabelled tables.
fn part_dir(part: &SessionPart) -> Result<&Path> {
    part.part
        .as_deref()
        .context("a skipped session has no part")
}

/// Replay one recording through a session state and write its unlabelled tables to `part_dir`.
/// Never fails: whatever goes wrong is the reason the session is skipped.
fn convert_session(
    path: &Path,
    part_dir: &Path,
    options: &ConvertOptions,
    progress: &ProgressHooks,
) -> SessionPart {
    let mut entry = InputEntry {
        path: path.display().to_string(),
        size: 0,
        blake3: String::new(),
        session_id: None,
        group_size: None,
        decisions: 0,
        status: InputStatus::Skipped,
        skip_reason: None,
        diagnostics: Vec::new(),
    };
    let mut log = SessionLog::default();
    match replay_session(path, part_dir, options, progress, &mut entry, &mut log) {
        Ok(lost_data) => {
            entry.status = InputStatus::Converted;
            SessionPart {
                entry,
                part: Some(part_dir.to_path_buf()),
                lost_data,
                log,
            }
        }
        Err(reason) => {
            entry.skip_reason = Some(format!("{reason:#}"));
            entry.decisions = 0;
            SessionPart {
                entry,
                part: None,
                lost_data: true,
                log,
            }
        }
    }
}

/// Returns whether the session lost messages (it is converted all the same).
fn replay_session(
    path: &Path,
    part_dir: &Path,
    options: &ConvertOptions,
    progress: &ProgressHooks,
    entry: &mut InputEntry,
    log: &mut SessionLog,
) -> Result<bool> {
    let (size, blake3) = hash_file(path)?;
    entry.size = size;
    entry.blake3 = blake3;
    let opened = match &options.map {
        Some(map) => Recording::open_mapped(path, Arc::clone(map)),
        None => Recording::open(path),
    };
    let mut recording = opened.with_context(|| format!("opening {}", path.display()))?;
    let info = recording.session().cloned();
    if let Some(info) = &info {
        entry.session_id = Some(info.session_id.clone());
        entry.group_size = Some(info.group_size());
    }
    let Some(info) = info else {
        log.diagnostics = recording.diagnostics().clone();
        return Err(skip_reason(recording.diagnostics(), entry, options));
    };
    // Decisions go to the part as they come, a chunk at a time, so memory does not grow with
    // the session's length. A session that turns out to be skipped loses its part folder.
    fs::create_dir(part_dir).with_context(|| format!("creating {}", part_dir.display()))?;
    let mut writer = DatasetWriter::create_scratch(part_dir)?;
    let mut chunk = SessionGraphs {
        session_id: info.session_id.clone(),
        participants: info.participants.clone(),
        timing_known: true,
        decisions: Vec::new(),
        labels: Vec::new(),
    };
    let mut decisions = 0u64;
    let mut write_error = None;
    let mut flush = |chunk: &mut SessionGraphs, decisions: &mut u64| {
        *decisions += chunk.decisions.len() as u64;
        if write_error.is_none() {
            write_error = writer.append(chunk).err();
        }
        chunk.decisions.clear();
    };
    let mut state = SessionState::new(info.group_size(), &options.config);
    let mut since_report = 0u64;
    let stats = recording.replay(|event| {
        state.push(&event, &mut chunk.decisions);
        if chunk.decisions.len() >= CHUNK_DECISIONS {
            flush(&mut chunk, &mut decisions);
        }
        since_report += 1;
        if since_report == PROGRESS_EVERY {
            (progress.messages)(since_report);
            since_report = 0;
        }
    });
    log.diagnostics = recording.diagnostics().clone();
    log.start = stats.start_log_time();
    (progress.messages)(since_report);
    state.finish(&mut chunk.decisions);
    flush(&mut chunk, &mut decisions);
    if let Some(error) = write_error {
        return Err(error);
    }
    writer.finish()?;
    entry.decisions = decisions;
    let diagnostics = recording.diagnostics();
    let worst = diagnostics.worst();
    if worst == Some(Severity::Fatal) || (options.strict && worst == Some(Severity::Loss)) {
        fs::remove_dir_all(part_dir).with_context(|| format!("removing {}", part_dir.display()))?;
        return Err(skip_reason(diagnostics, entry, options));
    }
    entry.diagnostics = diagnostics.summaries().cloned().collect();
    Ok(worst == Some(Severity::Loss))
}

/// Why a session is left out, with its diagnostics recorded in its manifest entry.
fn skip_reason(
    diagnostics: &Diagnostics,
    entry: &mut InputEntry,
    options: &ConvertOptions,
) -> anyhow::Error {
    entry.diagnostics = diagnostics.summaries().cloned().collect();
    let first_of = |severity: Severity| {
        diagnostics
            .summaries()
            .find(|summary| summary.severity >= severity)
            .map(|summary| summary.first.to_string())
            .unwrap_or_default()
    };
    match diagnostics.worst() {
        Some(Severity::Fatal) => anyhow::anyhow!("{}", first_of(Severity::Fatal)),
        Some(Severity::Loss) if options.strict => {
            anyhow::anyhow!("--strict: {}", first_of(Severity::Loss))
        }
        _ => anyhow::anyhow!("no usable session facts"),
    }
}
