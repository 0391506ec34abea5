//! Batch conversion: recordings in, one labelled dataset out (contract section 6).
//!
//! Each session is a replay of its log through a [`Batch`] session state, in parallel across
//! sessions.
//! Each worker writes its session's tables to a part folder inside the staging folder, so memory
//! follows the sessions being converted, not the batch. Once every session is done, theta is taken
//! over all of them (it is a dataset-wide mean), and the parts are merged in session-id order with
//! their labels: the output depends on neither the number of jobs nor the order of the inputs.

use crate::annotate::Rule;
use crate::config::PipelineConfig;
use crate::dataset::card::write_card;
use crate::dataset::manifest::{table_outputs, InputEntry, InputStatus};
use crate::dataset::relabel::{merge_and_label, Threshold, CHUNK_DECISIONS};
use crate::dataset::writer::TableRows;
use crate::dataset::{DatasetWriter, Manifest, SessionGraphs};
use crate::model::LogTime;
use crate::record::diagnostics::DiagnosticSummary;
use crate::record::reader::{require_regular_file, RecordingBytes};
use crate::record::rosbag2;
use crate::record::topic_map::TopicMap;
use crate::record::{Diagnostics, Recording, SessionSource, Severity};
use crate::session::Batch;
use crate::status::Outcome;
use crate::storage::local::LocalFile;
use crate::storage::output::{Destination, DATASET};
use crate::storage::s3::{self, Object};
use crate::storage::{Location, ObjectUrl};
use anyhow::{bail, Context, Result};
use rayon::prelude::*;
use std::cmp::Reverse;
use std::collections::BTreeMap;
use std::fs;
use std::path::{Component, Path, PathBuf};
use std::sync::Arc;

pub mod merge;
pub mod shard;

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

/// One recording of a batch.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Input {
    /// Where it is read from: a file as given or found under a folder given, or an object.
    pub location: Location,
    /// Its path relative to the input root, `/`-separated: the manifest's `path`, and what the
    /// batch is sorted by. It does not depend on where the inputs are mounted.
    pub name: String,
    /// Its size when the inputs were listed.
    pub size: u64,
}

/// The recordings named by `locations`: local files and folders ([`find_files`]), or objects and
/// prefixes in object storage ([`find_objects`]); one batch is all of one kind, since its names
/// are relative to one input root.
pub fn find_inputs(locations: &[Location], input_root: Option<&Location>) -> Result<Vec<Input>> {
    let local: Option<Vec<PathBuf>> = locations
        .iter()
        .map(|location| location.local().map(Path::to_path_buf))
        .collect();
    let objects: Option<Vec<ObjectUrl>> = locations
        .iter()
        .map(|location| match location {
            Location::S3(url) => Some(url.clone()),
            Location::Local(_) => None,
        })
        .collect();
    match (local, objects, input_root) {
        (Some(paths), _, None | Some(Location::Local(_))) => {
            find_files(&paths, input_root.and_then(Location::local))
        }
        (_, Some(urls), None) => find_objects(&urls, None),
        (_, Some(urls), Some(Location::S3(root))) => find_objects(&urls, Some(root)),
        (Some(_), _, Some(root)) | (_, Some(_), Some(root)) => bail!(
            "the input root {root} is not where the inputs are: give a folder for local inputs, \
             an s3:// prefix for inputs in object storage"
        ),
        (None, None, _) => bail!(
            "the inputs are local files and objects in object storage at once; a batch is all \
             of one kind (its names are relative to one input root): convert one kind, or copy \
             the others over"
        ),
    }
}

/// The `.mcap` files named by `paths`: files as given, folders searched recursively, a rosbag2 bag
/// (a folder with `metadata.yaml`) its one MCAP file. Each file once, named relative to
/// `input_root` (default: the deepest folder holding them all) and sorted by that name, so the
/// batch depends neither on the order the inputs were given in nor on where they are mounted.
/// Anything named that is neither a folder nor a regular file (a FIFO, a device) is an error
/// before any work; met in a folder, it is skipped with a warning.
pub fn find_files(paths: &[PathBuf], input_root: Option<&Path>) -> Result<Vec<Input>> {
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
    let files: Vec<PathBuf> = found.into_values().collect();
    let absolute = files
        .iter()
        .map(|path| absolute_path(path))
        .collect::<Result<Vec<PathBuf>>>()?;
    let root = match input_root {
        Some(root) => absolute_path(root)?,
        None => common_parent(&absolute),
    };
    let mut inputs = Vec::with_capacity(files.len());
    for (path, absolute) in files.into_iter().zip(&absolute) {
        let name = name_under(&root, &path, absolute)?;
        let size = fs::metadata(&path)
            .with_context(|| format!("input {}", path.display()))?
            .len();
        inputs.push(Input {
            location: Location::Local(path),
            name,
            size,
        });
    }
    sort_batch(inputs, &root.display().to_string())
}

/// The batch in name order; two inputs of one name are an error.
fn sort_batch(mut inputs: Vec<Input>, root: &str) -> Result<Vec<Input>> {
    inputs.sort_by(|a, b| a.name.cmp(&b.name));
    for pair in inputs.windows(2) {
        if pair[0].name == pair[1].name {
            bail!(
                "{} and {} are both {} under the input root {root}",
                pair[0].location,
                pair[1].location,
                pair[0].name,
            );
        }
    }
    Ok(inputs)
}

/// The recordings named by `urls`: an object as given (whatever its name), or every `.mcap`
/// object under a prefix, recursively. Each once, named by its key relative to `input_root`
/// (default: the deepest prefix holding them all, as for folders) and sorted by that name, so
/// the same objects give the same batch, and the same names as the same files read locally
/// with the matching `--input-root`.
pub fn find_objects(urls: &[ObjectUrl], input_root: Option<&ObjectUrl>) -> Result<Vec<Input>> {
    let mut found: BTreeMap<ObjectUrl, u64> = BTreeMap::new();
    for url in urls {
        if let Some(size) = s3::head(url).with_context(|| format!("input {url}"))? {
            found.insert(url.clone(), size);
            continue;
        }
        for (key, size) in s3::list(url).with_context(|| format!("input {url}"))? {
            if key.ends_with(".mcap") {
                found.insert(
                    ObjectUrl {
                        bucket: url.bucket.clone(),
                        key,
                    },
                    size,
                );
            }
        }
    }
    if found.is_empty() {
        bail!("no .mcap recordings found in the inputs given");
    }
    let root = match input_root {
        Some(root) => root.clone(),
        None => {
            let mut urls = found.keys();
            let first = urls.next().map_or_else(Vec::new, parent_segments);
            let mut common: Vec<&str> = first;
            let bucket = found.keys().next().map(|url| url.bucket.clone());
            for url in urls {
                if Some(&url.bucket) != bucket.as_ref() {
                    bail!(
                        "the inputs are in more than one bucket ({} and {}); give each bucket's \
                         batch on its own",
                        bucket.unwrap_or_default(),
                        url.bucket
                    );
                }
                let shared = common
                    .iter()
                    .zip(parent_segments(url))
                    .take_while(|(a, b)| **a == *b)
                    .count();
                common.truncate(shared);
            }
            ObjectUrl {
                bucket: bucket.unwrap_or_default(),
                key: common.join("/"),
            }
        }
    };
    let prefix = root.prefix();
    let inputs = found
        .into_iter()
        .map(|(url, size)| {
            let name = match url.key.strip_prefix(&prefix) {
                Some(name) if url.bucket == root.bucket && !name.is_empty() => name.to_string(),
                _ => bail!("input {url} is not under the input root {root}"),
            };
            Ok(Input {
                location: Location::S3(url),
                name,
                size,
            })
        })
        .collect::<Result<Vec<Input>>>()?;
    sort_batch(inputs, &root.to_string())
}

/// The segments of the prefix an object is in.
fn parent_segments(url: &ObjectUrl) -> Vec<&str> {
    let mut segments: Vec<&str> = url.key.split('/').collect();
    segments.pop();
    segments
}

/// `path` made absolute against the working folder, its links kept: the path the user chose
/// to the inputs is what names them. Only a `..` is resolved by the filesystem (with the part
/// of the path before it), since after a link it leads up from where the link points.
fn absolute_path(path: &Path) -> Result<PathBuf> {
    let absolute = std::path::absolute(path).with_context(|| path.display().to_string())?;
    let components: Vec<Component> = absolute.components().collect();
    let (mut clean, rest) = match components
        .iter()
        .rposition(|component| *component == Component::ParentDir)
    {
        Some(last) => {
            let head: PathBuf = components[..=last].iter().collect();
            let real = fs::canonicalize(&head).with_context(|| head.display().to_string())?;
            (real, &components[last + 1..])
        }
        None => (PathBuf::new(), &components[..]),
    };
    for component in rest {
        if *component != Component::CurDir {
            clean.push(component);
        }
    }
    Ok(clean)
}

/// The deepest folder that holds every one of `files` (absolute paths).
fn common_parent(files: &[PathBuf]) -> PathBuf {
    let mut parents = files.iter().map(|file| parent_of(file));
    let Some(first) = parents.next() else {
        return PathBuf::from("/");
    };
    let mut common: Vec<Component> = first.components().collect();
    for parent in parents {
        let shared = common
            .iter()
            .zip(parent.components())
            .take_while(|(a, b)| **a == *b)
            .count();
        common.truncate(shared);
    }
    common.iter().collect()
}

fn parent_of(file: &Path) -> &Path {
    file.parent().unwrap_or(file)
}

/// An input's name under `root`: its path relative to it, by name, else (a link in one of the
/// two) by where both really are.
fn name_under(root: &Path, path: &Path, absolute: &Path) -> Result<String> {
    let relative = match absolute.strip_prefix(root) {
        Ok(relative) => relative.to_path_buf(),
        Err(_) => {
            let real_root = fs::canonicalize(root)
                .with_context(|| format!("the input root {}", root.display()))?;
            let real_path =
                fs::canonicalize(path).with_context(|| format!("input {}", path.display()))?;
            match real_path.strip_prefix(&real_root) {
                Ok(relative) => relative.to_path_buf(),
                Err(_) => bail!(
                    "input {} is not under the input root {}",
                    path.display(),
                    root.display()
                ),
            }
        }
    };
    let parts: Vec<String> = relative
        .components()
        .map(|component| component.as_os_str().to_string_lossy().into_owned())
        .collect();
    Ok(parts.join("/"))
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
pub(crate) struct SessionPart {
    pub(crate) entry: InputEntry,
    /// The folder of its unlabelled tables and their rows; `None` for a skipped session.
    pub(crate) tables: Option<(PathBuf, TableRows)>,
    log: SessionLog,
}

/// What a session's log lines say, kept until every session is done.
#[derive(Default)]
struct SessionLog {
    /// The input as the user knows it (the path found), which log lines name.
    shown: String,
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
                    tracing::warn!("{}: left out of the dataset", self.log.shown)
                }
                _ => tracing::warn!("{}: left out of the dataset: {reason}", self.log.shown),
            }
        }
    }
}

/// Whether an input cost data: left out, or converted with messages skipped (exit code 3).
pub fn lost_data(entry: &InputEntry) -> bool {
    entry.status == InputStatus::Skipped
        || entry
            .diagnostics
            .iter()
            .any(|summary| summary.severity >= Severity::Loss)
}

/// The manifest's `configuration`: what decides what the recordings become.
pub fn configuration(options: &ConvertOptions) -> Result<serde_json::Value> {
    let mut configuration = serde_json::to_value(&options.config)?;
    if let (Some(map), serde_json::Value::Object(fields)) = (&options.map, &mut configuration) {
        // The map decides what the recordings become, so it is part of the configuration: its
        // text and hash (not its path, which says nothing about its content).
        fields.insert(
            "topic_map".into(),
            serde_json::json!({ "blake3": map.blake3, "text": map.text }),
        );
        // Audio frames computed from raw audio depend on every parameter of the extraction and
        // on the algorithm's version, which the map's text does not spell out.
        if let Some(audio) = &map.audio {
            fields.insert(
                "audio_extraction".into(),
                serde_json::to_value(&audio.extraction)?,
            );
        }
    }
    Ok(configuration)
}

/// The worker pool of `options.jobs` threads.
pub(crate) fn worker_pool(options: &ConvertOptions) -> Result<rayon::ThreadPool> {
    Ok(rayon::ThreadPoolBuilder::new()
        .num_threads(options.jobs.max(1))
        .build()?)
}

/// A map that does not fit a recording is the user's to fix before anything is written.
pub(crate) fn check_map(inputs: &[&Input], options: &ConvertOptions) -> Result<()> {
    if let Some(map) = &options.map {
        for input in inputs {
            match &input.location {
                Location::Local(path) => map.check(path)?,
                Location::S3(url) => bail!(
                    "{url}: --map reads local recordings only; copy the recordings (or the \
                     rosbag2 bags) out of object storage first"
                ),
            }
        }
    }
    Ok(())
}

/// Convert `inputs` into a dataset at `destination`: every session into a part folder inside
/// the staging folder, then [`write_dataset`] over them.
pub fn convert(
    inputs: &[Input],
    destination: &Location,
    options: &ConvertOptions,
    progress: &ProgressHooks,
) -> Result<ConvertReport> {
    let inputs: Vec<&Input> = inputs.iter().collect();
    check_map(&inputs, options)?;
    let staging = Destination::begin(destination, &DATASET, options.replace)?;
    let parts_dir = staging.dir().join(".parts");
    fs::create_dir(&parts_dir).with_context(|| format!("creating {}", parts_dir.display()))?;
    let pool = worker_pool(options)?;
    let parts = convert_sessions(&inputs, &parts_dir, options, progress, &pool);
    let sessions = parts
        .into_iter()
        .map(|part| (part.entry, part.tables.map(|(dir, _)| dir)))
        .collect();
    let configuration = configuration(options)?;
    // On the pool too: with one job the merge then reuses the memory its worker thread's
    // allocator arena kept from the replay, instead of growing the main thread's arena as well
    // (measured: the resident peak converting a 40-minute session fell from 20.8 to 18.1 MB);
    // and the card's queries run there, so `--jobs` bounds the threads of the whole run.
    let report = pool.install(|| {
        write_dataset(
            staging.dir(),
            configuration,
            sessions,
            options.rule,
            options.threshold,
        )
    })?;
    fs::remove_dir_all(&parts_dir).with_context(|| format!("removing {}", parts_dir.display()))?;
    staging.commit()?;
    Ok(report)
}

/// Replay each of `inputs` into a folder of unlabelled tables of its own under `parts_dir`
/// (named by its place in `inputs`), on `pool`. The results come in the order of `inputs`, each
/// session's diagnostics logged.
pub(crate) fn convert_sessions(
    inputs: &[&Input],
    parts_dir: &Path,
    options: &ConvertOptions,
    progress: &ProgressHooks,
    pool: &rayon::ThreadPool,
) -> Vec<SessionPart> {
    // Largest files first, each to whichever worker is free next (`par_bridge` hands items out
    // in order, on demand): a long session that started last would keep one worker busy while
    // the others idle. The order of work never reaches the output (parts merge by session id).
    let mut order: Vec<(u64, usize)> = inputs
        .iter()
        .enumerate()
        .map(|(ordinal, input)| (input.size, ordinal))
        .collect();
    order.sort_by_key(|&(size, ordinal)| (Reverse(size), ordinal));
    let mut parts: Vec<(usize, SessionPart)> = pool.install(|| {
        order
            .into_iter()
            .par_bridge()
            .map(|(_, ordinal)| {
                let part = convert_session(
                    inputs[ordinal],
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
    parts
}

/// The tail `convert` and `merge` share: the converted sessions' tables (each a folder of
/// unlabelled tables) labelled with theta taken over all of them and written in session-id
/// order into `dir`, then the card and the manifest. `sessions` are every input's entry, in
/// name order (the manifest's), with its tables' folder when it was converted.
pub(crate) fn write_dataset(
    dir: &Path,
    configuration: serde_json::Value,
    sessions: Vec<(InputEntry, Option<PathBuf>)>,
    rule: Rule,
    threshold: Threshold,
) -> Result<ConvertReport> {
    let mut converted: Vec<(&InputEntry, &Path)> = sessions
        .iter()
        .filter_map(|(entry, tables)| Some((entry, tables.as_deref()?)))
        .collect();
    if converted.is_empty() {
        // An empty dataset would pass for a result; there is none, so nothing is written.
        let reasons: Vec<String> = sessions
            .iter()
            .map(|(entry, _)| {
                let reason = entry.skip_reason.as_deref().unwrap_or("skipped");
                // A reason taken from a diagnostic names the file already.
                match reason.strip_prefix(entry.path.as_str()) {
                    Some(rest) if rest.starts_with(": ") => reason.to_string(),
                    _ => format!("{}: {reason}", entry.path),
                }
            })
            .collect();
        bail!(
            "no session could be converted, so no dataset was written: {}",
            reasons.join("; ")
        );
    }
    converted.sort_by(|a, b| a.0.session_id.cmp(&b.0.session_id));
    for pair in converted.windows(2) {
        if pair[0].0.session_id == pair[1].0.session_id {
            bail!(
                "{} and {} have the same session id {:?}; a dataset holds each session once",
                pair[0].0.path,
                pair[1].0.path,
                pair[0].0.session_id.as_deref().unwrap_or_default()
            );
        }
    }

    let sources: Vec<&Path> = converted.iter().map(|&(_, tables)| tables).collect();
    let merged = merge_and_label(&sources, dir, rule, threshold)?;
    let rows = merged.rows;
    let mut manifest = Manifest::new("mcap", configuration)?;
    manifest.labels = Some(merged.labels);
    let lost = sessions.iter().any(|(entry, _)| lost_data(entry));
    manifest.inputs = sessions.into_iter().map(|(entry, _)| entry).collect();
    manifest.outputs = table_outputs(dir, [rows.graphs, rows.nodes, rows.edges])?;
    manifest.outputs.extend(write_card(dir, &manifest)?);
    manifest.write(dir)?;
    Ok(ConvertReport {
        manifest,
        outcome: if lost {
            Outcome::DataLoss
        } else {
            Outcome::Clean
        },
    })
}

/// Replay one recording through a session state and write its unlabelled tables to `part_dir`.
/// Never fails: whatever goes wrong is the reason the session is skipped. The entry names the
/// input, in its diagnostics and its skip reason too, by its name under the input root.
fn convert_session(
    input: &Input,
    part_dir: &Path,
    options: &ConvertOptions,
    progress: &ProgressHooks,
) -> SessionPart {
    let mut entry = InputEntry::skipped(input.name.clone(), None);
    let mut log = SessionLog {
        shown: input.location.to_string(),
        ..SessionLog::default()
    };
    match replay_session(input, part_dir, options, progress, &mut entry, &mut log) {
        Ok(rows) => {
            entry.status = InputStatus::Converted;
            SessionPart {
                entry,
                tables: Some((part_dir.to_path_buf(), rows)),
                log,
            }
        }
        Err(reason) => {
            // Errors name the path found; the manifest names the input by its name.
            entry.skip_reason = Some(format!("{reason:#}").replace(&log.shown, &input.name));
            entry.decisions = 0;
            SessionPart {
                entry,
                tables: None,
                log,
            }
        }
    }
}

/// Returns the rows of the session's tables.
fn replay_session(
    input: &Input,
    part_dir: &Path,
    options: &ConvertOptions,
    progress: &ProgressHooks,
    entry: &mut InputEntry,
    log: &mut SessionLog,
) -> Result<TableRows> {
    match &input.location {
        // Either way the hash is taken from the bytes the replay reads, and only what it did
        // not read is read for it after: an input is read about once, not twice.
        Location::Local(path) => {
            let file =
                LocalFile::open(path).with_context(|| format!("opening {}", path.display()))?;
            let file = Arc::new(file);
            let bytes: Arc<dyn RecordingBytes> = file.clone();
            let opened = match &options.map {
                Some(map) => Recording::open_bytes_mapped(path, bytes, Arc::clone(map)),
                None => Recording::open_bytes(path, bytes, SessionSource::MetadataRecord),
            };
            let replayed = opened
                .with_context(|| format!("opening {}", path.display()))
                .and_then(|recording| {
                    replay_opened(recording, input, part_dir, options, progress, entry, log)
                });
            (entry.size, entry.blake3) = file.hash()?;
            replayed
        }
        Location::S3(url) => {
            let object = Object::new(url, input.size)?;
            let source = SessionSource::MetadataRecord;
            let replayed = Recording::open_bytes(
                Path::new(&url.to_string()),
                Arc::new(object.clone()),
                source,
            )
            .with_context(|| format!("opening {url}"))
            .and_then(|recording| {
                replay_opened(recording, input, part_dir, options, progress, entry, log)
            });
            (entry.size, entry.blake3) = object.hash()?;
            replayed
        }
    }
}

/// [`replay_session`] of a recording opened.
fn replay_opened(
    mut recording: Recording,
    input: &Input,
    part_dir: &Path,
    options: &ConvertOptions,
    progress: &ProgressHooks,
    entry: &mut InputEntry,
    log: &mut SessionLog,
) -> Result<TableRows> {
    let info = recording.session().cloned();
    if let Some(info) = &info {
        entry.session_id = Some(info.session_id.clone());
        entry.group_size = Some(info.group_size());
    }
    let Some(info) = info else {
        log.diagnostics = recording.diagnostics().clone();
        let error = skip_reason(recording.diagnostics(), &input.name, entry, options);
        return Err(match (&input.location, &options.map) {
            (Location::Local(path), None) => match map_advice(path) {
                Some(advice) => anyhow::anyhow!("{error}; {advice}"),
                None => error,
            },
            _ => error,
        });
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
    let mut state = Batch::new(info.group_size(), &options.config);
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
    let rows = writer.finish()?;
    entry.decisions = decisions;
    let diagnostics = recording.diagnostics();
    let worst = diagnostics.worst();
    if worst == Some(Severity::Fatal) || (options.strict && worst == Some(Severity::Loss)) {
        fs::remove_dir_all(part_dir).with_context(|| format!("removing {}", part_dir.display()))?;
        return Err(skip_reason(diagnostics, &input.name, entry, options));
    }
    entry.diagnostics = named_summaries(diagnostics, &input.name);
    Ok(rows)
}

/// A recording's diagnostics as its manifest entry keeps them: naming the input by its name.
fn named_summaries(diagnostics: &Diagnostics, name: &str) -> Vec<DiagnosticSummary> {
    diagnostics
        .summaries()
        .map(|summary| {
            let mut summary = summary.clone();
            summary.first.file = name.to_string();
            summary
        })
        .collect()
}

/// For a recording without session facts converted without a map: whether a topic map could
/// read it (a ROS rig's recording), and how to get one. The skip reason alone (no `tgm.session`
/// record) would send a new user looking for the wrong thing.
fn map_advice(path: &Path) -> Option<String> {
    let channels = crate::record::topic_map::channel_definitions(path).ok()?;
    // A recording of the contract that lacks only its session record needs that, not a map.
    let contract = (channels.iter()).any(|channel| {
        crate::record::decode::SchemaKind::from_name(&channel.schema_name).is_some()
    });
    let draft = crate::record::suggest::Draft::of(&channels);
    if contract || !draft.has_readable_topics() {
        return None;
    }
    Some(format!(
        "it is a recording in {} without the contract's schemas: convert it through a topic \
         map (--map), which `tgm inspect --suggest-map` drafts from it{}",
        draft.encodings.join(", "),
        crate::record::suggest::preset_hint(&draft.presets)
    ))
}

/// Why a session is left out, with its diagnostics recorded in its manifest entry.
fn skip_reason(
    diagnostics: &Diagnostics,
    name: &str,
    entry: &mut InputEntry,
    options: &ConvertOptions,
) -> anyhow::Error {
    entry.diagnostics = named_summaries(diagnostics, name);
    let first_of = |severity: Severity| {
        entry
            .diagnostics
            .iter()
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
