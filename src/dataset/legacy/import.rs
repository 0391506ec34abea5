//! Reading the authors' CSV tree into a dataset in the project's layout.
//!
//! Where the tree is: the folder given, if it holds session folders (folders with a file whose
//! name contains `state_action_pairs` and not `norm`, as the authors' loader picks them);
//! otherwise, while a folder holds exactly one subfolder and no session folder, that subfolder
//! (so `released/…/csv/`, `…/csv/raw/` and `…/csv/raw/<name>/` all work). A folder with
//! several such files is refused as ambiguous; other folders and plain files are ignored with a
//! warning (the loader ignores them too).
//!
//! What each decision becomes:
//! - session id = the folder name, `%XX` escapes decoded (see [`super::folder_name`]); sessions
//!   are written in session-id order like every dataset;
//! - consecutive rows with the same (episode, decision) are one decision: its action from the first
//!   row, its values from the last (the loader's rule), so multi-row trees import too;
//! - `timing_known` is false (no log times, turn lengths or decision reasons in the layout);
//! - `topic_index` = episode + 1, or episode at a topic question, and `decision_index` = the
//!   decision's position in the full session, counting topic questions that a `what` tree left out
//!   (each episode's first `d` positions; an episode missing altogether is taken to have held one
//!   decision). The exporter's numbering (see [`super`]) gives back exactly the numbers read;
//! - the variant must fit the file: a `who` file is refused when no row is a topic question
//!   (`action_type` 5), some `action_type` is not 0 (unknown), and an episode starts after its
//!   decision 0 — a `what` tree, whose topic questions were left out (the released what tree's
//!   episodes all start at decision 1). A `what` file is refused at a row whose `action_type` is
//!   not 0..3 (a 4 or 5 is a logged action of a `who` tree);
//! - `who` variant: `y_who` = `action_target`, the logged action = `action_type` 1..5 (0: unknown),
//!   `y_what` null until `tgm annotate`; `what` variant: `y_who` = `action_target`, `y_what` =
//!   `action_type` 0..3, no logged action (the layout does not keep it). The addressee of the logged
//!   action is never in the layout;
//! - node, edge and global values are kept exactly as read, as f64, in their columns — including
//!   the released column 0 (not the paper's balance) and column 4 (constant −1), whose meanings
//!   contract section 4 describes. A cell listed in the session folder's `tgm_nulls.csv` (see
//!   [`super`]) is null; it must hold 0 and be a prosody or edge value. Without the sidecar (the
//!   released trees have none) every value is a value: a 0 cannot be told from a null written as 0;
//! - `unevenness` and `group_unevenness`, which the layout lacks, are derived from the speech
//!   shares (column 1): uneven^i = sp_i − 1/|P| and uneven_g = Σ|uneven^i|, both 0 when every
//!   share is 0 (contract section 4).

use super::{
    edge_marker, node_marker, nullable_column, row_width, session_id_from_folder, Variant,
    CSV_NAME_MARK, EDGE_VALUES, GLOBAL_MARKER, GLOBAL_VALUES, LEADING_COLUMNS, NODE_FIXED_VALUES,
    NODE_VALUES, NULLS_FILE, NULLS_HEADER,
};
use crate::annotate::Labels;
use crate::dataset::card::write_card;
use crate::dataset::manifest::{hash_file, table_outputs, InputEntry, InputStatus, LabelsEntry};
use crate::dataset::staging::{Staging, DATASET};
use crate::dataset::{DatasetWriter, Manifest, SessionGraphs};
use crate::features::{
    edge_order, DecisionGraph, EdgeFeatures, GlobalFeatures, LoggedAction, NodeFeatures,
};
use crate::model::ActionKind;
use anyhow::{anyhow, bail, Context, Result};
use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::path::{Path, PathBuf};
// Groups larger than a dataset holds are refused before any row is measured (a corrupt size
// column would make huge rows), naming the CSV's line.
use crate::record::metadata::MAX_GROUP_SIZE;

/// `source` of the manifest of an imported dataset.
pub const SOURCE: &str = "legacy-csv";
/// Folders descended at most to find the session folders.
const MAX_DESCENT: usize = 4;

/// One session folder found in the tree.
#[derive(Debug, Clone)]
pub struct SessionFile {
    pub session_id: String,
    pub csv: PathBuf,
    /// Its `tgm_nulls.csv`, if it has one.
    pub nulls: Option<PathBuf>,
}

/// The session folders of a tree, and the folders beside them that hold files but no CSV of a
/// session (a session whose CSV is missing or misnamed: left out, and said so).
pub struct Tree {
    pub sessions: Vec<SessionFile>,
    pub left_out: Vec<PathBuf>,
}

/// What an import wrote.
#[derive(Debug, Clone)]
pub struct ImportReport {
    pub manifest: Manifest,
    /// Cells read back as null from the sessions' `tgm_nulls.csv`.
    pub null_values: u64,
    /// Sessions that had a `tgm_nulls.csv`.
    pub sessions_with_nulls: u64,
}

/// Import the tree at `input` into the dataset `out` (replacing it only with `replace`).
pub fn import_legacy(
    input: &Path,
    variant: Variant,
    out: &Path,
    replace: bool,
) -> Result<ImportReport> {
    let Tree { sessions, left_out } = find_sessions(input)?;
    // Paths relative to the tree given, so that one tree seen through another path (a link, a
    // mount point, absolute or relative) gives the same manifest, as convert's do.
    let relative = |path: &Path| {
        path.strip_prefix(input)
            .unwrap_or(path)
            .to_string_lossy()
            .into_owned()
    };
    let mut null_values = 0u64;
    let mut sessions_with_nulls = 0u64;
    let mut manifest = Manifest::new(SOURCE, serde_json::json!({ "variant": variant.name() }))?;
    let staging = Staging::begin(out, &DATASET, replace)?;
    let mut writer = DatasetWriter::create(staging.dir(), None)?;
    for session_file in &sessions {
        let text = fs::read_to_string(&session_file.csv)
            .with_context(|| format!("reading {}", session_file.csv.display()))?;
        let nulls = match &session_file.nulls {
            Some(path) => read_nulls(path)?,
            None => NullCells::new(),
        };
        let session = parse_session(&session_file.session_id, &text, variant, &nulls)
            .with_context(|| format!("{}", session_file.csv.display()))?;
        null_values += nulls
            .values()
            .map(|columns| columns.len() as u64)
            .sum::<u64>();
        sessions_with_nulls += u64::from(session_file.nulls.is_some());
        writer.append(&session)?;
        let (size, blake3) = hash_file(&session_file.csv)?;
        manifest.inputs.push(InputEntry {
            path: relative(&session_file.csv),
            size,
            blake3,
            session_id: Some(session.session_id.clone()),
            group_size: Some(session.group_size()),
            decisions: session.decisions.len() as u64,
            status: InputStatus::Converted,
            skip_reason: None,
            diagnostics: Vec::new(),
        });
    }
    for folder in &left_out {
        manifest.inputs.push(InputEntry::skipped(
            relative(folder),
            Some(format!(
                "a folder beside the sessions that holds no {CSV_NAME_MARK} file"
            )),
        ));
    }
    manifest.inputs.sort_by(|a, b| a.path.cmp(&b.path));
    let rows = writer.finish()?;
    manifest.labels = Some(LabelsEntry {
        rule: format!("{SOURCE}-{}", variant.name()),
        theta: None,
        theta_source: "imported".to_string(),
    });
    manifest.outputs = table_outputs(staging.dir(), [rows.graphs, rows.nodes, rows.edges])?;
    manifest
        .outputs
        .extend(write_card(staging.dir(), &manifest)?);
    manifest.write(staging.dir())?;
    staging.commit()?;
    Ok(ImportReport {
        manifest,
        null_values,
        sessions_with_nulls,
    })
}

/// Null cells of one CSV: 1-based line → 0-based columns.
pub type NullCells = BTreeMap<usize, BTreeSet<usize>>;

/// Read a `tgm_nulls.csv` (errors name the sidecar and its line).
pub fn read_nulls(path: &Path) -> Result<NullCells> {
    let text = fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    parse_nulls(&text).with_context(|| format!("{}", path.display()))
}

fn parse_nulls(text: &str) -> Result<NullCells> {
    let mut lines = text.lines().enumerate();
    match lines.next() {
        Some((_, header)) if header.trim() == NULLS_HEADER => {}
        other => bail!(
            "line 1: expected the header {NULLS_HEADER:?}, found {:?}",
            other.map_or("", |(_, line)| line)
        ),
    }
    let mut cells = NullCells::new();
    for (index, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        let number = |cell: Option<&str>| {
            cell.and_then(|cell| cell.trim().parse::<usize>().ok())
                .filter(|&number| number >= 1)
        };
        let mut parts = line.split(',');
        let (Some(row), Some(column), None) =
            (number(parts.next()), number(parts.next()), parts.next())
        else {
            bail!(
                "line {}: {line:?} is not a CSV line and column (two numbers from 1)",
                index + 1
            );
        };
        if !cells.entry(row).or_default().insert(column - 1) {
            bail!(
                "line {}: line {row}, column {column} is listed twice",
                index + 1
            );
        }
    }
    Ok(cells)
}

/// The CSV file of a session folder, if it is one.
fn session_csv(folder: &Path) -> Result<Option<PathBuf>> {
    let mut found = Vec::new();
    for entry in fs::read_dir(folder).with_context(|| format!("listing {}", folder.display()))? {
        let entry = entry.with_context(|| format!("listing {}", folder.display()))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        if name.contains(CSV_NAME_MARK) && !name.contains("norm") && entry.path().is_file() {
            found.push(entry.path());
        }
    }
    found.sort();
    match found.len() {
        0 => Ok(None),
        1 => Ok(found.pop()),
        _ => bail!(
            "{}: more than one {CSV_NAME_MARK} file ({}); the authors' loader would take an \
             arbitrary one",
            folder.display(),
            found
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

fn subfolders(folder: &Path) -> Result<Vec<PathBuf>> {
    let mut folders = Vec::new();
    for entry in fs::read_dir(folder).with_context(|| format!("listing {}", folder.display()))? {
        let path = entry
            .with_context(|| format!("listing {}", folder.display()))?
            .path();
        if path.is_dir() {
            folders.push(path);
        }
    }
    folders.sort();
    Ok(folders)
}

/// The session folders of the tree at `input`, in session-id order, and the folders beside them
/// that hold files but no session CSV.
pub fn find_sessions(input: &Path) -> Result<Tree> {
    let mut root = input.to_path_buf();
    for _ in 0..=MAX_DESCENT {
        let folders = subfolders(&root)?;
        let mut sessions = Vec::new();
        let mut others = Vec::new();
        for folder in &folders {
            match session_csv(folder)? {
                Some(csv) => {
                    let name = folder
                        .file_name()
                        .map(|n| n.to_string_lossy().into_owned())
                        .unwrap_or_default();
                    let nulls = folder.join(NULLS_FILE);
                    sessions.push(SessionFile {
                        session_id: session_id_from_folder(&name),
                        csv,
                        nulls: nulls.is_file().then_some(nulls),
                    });
                }
                None => others.push(folder),
            }
        }
        if !sessions.is_empty() {
            let mut left_out = Vec::new();
            // Hidden folders (`.git`, `.ipynb_checkpoints`) and a zip's `__MACOSX` hold no
            // session.
            let incidental = |folder: &Path| {
                folder.file_name().is_some_and(|name| {
                    let name = name.to_string_lossy();
                    name.starts_with('.') || name == "__MACOSX"
                })
            };
            for other in others.into_iter().filter(|folder| !incidental(folder)) {
                let holds_files = fs::read_dir(other)
                    .is_ok_and(|entries| entries.flatten().any(|entry| entry.path().is_file()));
                if holds_files {
                    tracing::warn!(
                        "{}: holds files but no {CSV_NAME_MARK} file; left out (a session whose \
                         CSV is missing or misnamed?)",
                        other.display()
                    );
                    left_out.push(other.clone());
                } else {
                    tracing::info!("{}: holds no file; not a session folder", other.display());
                }
            }
            sessions.sort_by(|a, b| a.session_id.cmp(&b.session_id));
            for pair in sessions.windows(2) {
                if pair[0].session_id == pair[1].session_id {
                    bail!(
                        "{} and {} are the same session id {:?}",
                        pair[0].csv.display(),
                        pair[1].csv.display(),
                        pair[0].session_id
                    );
                }
            }
            return Ok(Tree { sessions, left_out });
        }
        match folders.as_slice() {
            [only] => root = only.clone(),
            _ => break,
        }
    }
    bail!(
        "{}: no session folders (folders holding a {CSV_NAME_MARK} file) found",
        input.display()
    )
}

/// One decision as read: its action from the first row, its values from the last.
struct ParsedDecision {
    episode: u64,
    index: u64,
    action_type: i64,
    action_target: i64,
    /// Line of the first row (1-based), for errors.
    line: usize,
    nodes: Vec<ParsedNode>,
    edges: Vec<[Option<f64>; EDGE_VALUES]>,
    globals: [f64; GLOBAL_VALUES],
}

/// A node's values: those that are never null, then the prosody values, which can be.
struct ParsedNode {
    fixed: [f64; NODE_FIXED_VALUES],
    prosody: [Option<f64>; NODE_VALUES - NODE_FIXED_VALUES],
}

/// One CSV row's cells, with errors that name line and column (both 1-based).
struct Row<'a> {
    cells: Vec<&'a str>,
    line: usize,
    /// Its cells listed in the sidecar (0-based columns).
    nulls: &'a BTreeSet<usize>,
}

/// The null cells of a row the sidecar does not mention.
static NO_NULLS: BTreeSet<usize> = BTreeSet::new();

impl Row<'_> {
    fn integer(&self, column: usize, name: &str) -> Result<i64> {
        let cell = self.cells.get(column).copied().unwrap_or("");
        cell.trim().parse::<i64>().map_err(|_| {
            anyhow!(
                "line {}, column {}: {name} {cell:?} is not an integer",
                self.line,
                column + 1
            )
        })
    }

    fn value(&self, column: usize) -> Result<f64> {
        let cell = self.cells.get(column).copied().unwrap_or("");
        match cell.trim().parse::<f64>() {
            Ok(value) if value.is_finite() => Ok(value),
            _ => bail!(
                "line {}, column {}: {cell:?} is not a finite number",
                self.line,
                column + 1
            ),
        }
    }

    fn marker(&self, column: usize, expected: &str) -> Result<()> {
        let cell = self.cells.get(column).copied().unwrap_or("");
        if cell.trim() != expected {
            bail!(
                "line {}, column {}: expected the marker {expected:?}, found {cell:?}",
                self.line,
                column + 1
            );
        }
        Ok(())
    }

    fn values<const N: usize>(&self, first: usize) -> Result<[f64; N]> {
        let mut values = [0.0; N];
        for (offset, slot) in values.iter_mut().enumerate() {
            *slot = self.value(first + offset)?;
        }
        Ok(values)
    }

    /// Values of which the sidecar may list some as null (each must hold 0, as a null is written).
    fn nullable_values<const N: usize>(&self, first: usize) -> Result<[Option<f64>; N]> {
        let mut values = [None; N];
        for (offset, slot) in values.iter_mut().enumerate() {
            let column = first + offset;
            let value = self.value(column)?;
            if !self.nulls.contains(&column) {
                *slot = Some(value);
            } else if value != 0.0 {
                bail!(
                    "line {}, column {}: {NULLS_FILE} lists this cell as null, but it holds {:?} \
                     (a null is written as 0.0)",
                    self.line,
                    column + 1,
                    self.cells[column]
                );
            }
        }
        Ok(values)
    }
}

fn parse_row(row: &Row, group_size: usize) -> Result<ParsedDecision> {
    let expected = row_width(group_size);
    if row.cells.len() != expected {
        bail!(
            "line {}: {} columns, a group of {group_size} has {expected}",
            row.line,
            row.cells.len()
        );
    }
    let non_negative = |column: usize, name: &str| -> Result<u64> {
        let value = row.integer(column, name)?;
        u64::try_from(value).map_err(|_| {
            anyhow!(
                "line {}, column {}: {name} {value} is negative",
                row.line,
                column + 1
            )
        })
    };
    if let Some(column) = row
        .nulls
        .iter()
        .find(|&&column| !nullable_column(column, group_size))
    {
        bail!(
            "line {}, column {}: {NULLS_FILE} lists this cell as null, but only prosody and \
             edge values can be",
            row.line,
            column + 1
        );
    }
    let episode = non_negative(0, "episode")?;
    let index = non_negative(1, "decision index")?;
    let mut column = LEADING_COLUMNS;
    let mut nodes = Vec::with_capacity(group_size);
    for node in 0..group_size {
        row.marker(column, &node_marker(node))?;
        nodes.push(ParsedNode {
            fixed: row.values(column + 1)?,
            prosody: row.nullable_values(column + 1 + NODE_FIXED_VALUES)?,
        });
        column += 1 + NODE_VALUES;
    }
    let mut edges = Vec::with_capacity(group_size * group_size.saturating_sub(1));
    for (source, target) in edge_order(group_size) {
        row.marker(column, &edge_marker(source, target))?;
        edges.push(row.nullable_values(column + 1)?);
        column += 1 + EDGE_VALUES;
    }
    row.marker(column, GLOBAL_MARKER)?;
    let globals = row.values::<GLOBAL_VALUES>(column + 1)?;
    Ok(ParsedDecision {
        episode,
        index,
        action_type: row.integer(3, "action_type")?,
        action_target: row.integer(4, "action_target")?,
        line: row.line,
        nodes,
        edges,
        globals,
    })
}

/// Parse one session's CSV text, with the cells its sidecar lists as null (errors name line and
/// column; the caller adds the file).
pub fn parse_session(
    session_id: &str,
    text: &str,
    variant: Variant,
    nulls: &NullCells,
) -> Result<SessionGraphs> {
    let mut group_size: Option<usize> = None;
    let mut parsed: Vec<ParsedDecision> = Vec::new();
    let mut rows_read: BTreeSet<usize> = BTreeSet::new();
    for (line_index, line) in text.lines().enumerate() {
        // pandas skips blank lines, and so does the authors' loader.
        if line.trim().is_empty() {
            continue;
        }
        let row = Row {
            cells: line.split(',').collect(),
            line: line_index + 1,
            nulls: nulls.get(&(line_index + 1)).unwrap_or(&NO_NULLS),
        };
        rows_read.insert(row.line);
        let size_here = row.integer(2, "group size")?;
        let size_here = usize::try_from(size_here)
            .ok()
            .filter(|size| (2..=MAX_GROUP_SIZE).contains(size))
            .ok_or_else(|| {
                anyhow!(
                    "line {}, column 3: group size {size_here} (2 to {MAX_GROUP_SIZE} supported)",
                    row.line
                )
            })?;
        match group_size {
            None => group_size = Some(size_here),
            Some(size) if size != size_here => bail!(
                "line {}, column 3: group size {size_here}, earlier rows say {size}",
                row.line
            ),
            Some(_) => {}
        }
        let decision = parse_row(&row, size_here)?;
        match parsed.last_mut() {
            Some(last) if (last.episode, last.index) == (decision.episode, decision.index) => {
                // Same decision again: its values come from its last row.
                last.nodes = decision.nodes;
                last.edges = decision.edges;
                last.globals = decision.globals;
            }
            _ => parsed.push(decision),
        }
    }
    let group_size = group_size.ok_or_else(|| anyhow!("no rows"))?;
    if let Some(line) = nulls.keys().find(|line| !rows_read.contains(line)) {
        bail!("{NULLS_FILE} lists cells of line {line}, which is not a row of this file");
    }
    check_variant(&parsed, variant)?;
    let positions = session_positions(&parsed)?;
    let mut session = SessionGraphs {
        session_id: session_id.to_string(),
        participants: (0..group_size).map(|node| format!("p{node}")).collect(),
        timing_known: false,
        decisions: Vec::with_capacity(parsed.len()),
        labels: Vec::with_capacity(parsed.len()),
    };
    for (decision, position) in parsed.iter().zip(positions) {
        let (labels, logged) = labels_of(decision, group_size, variant)?;
        let opens_topic = logged.is_some_and(|action| action.what == ActionKind::Topic);
        let topic_index = decision.episode + u64::from(!opens_topic);
        session.decisions.push(DecisionGraph {
            decision_index: u32::try_from(position)
                .map_err(|_| anyhow!("line {}: decision position {position}", decision.line))?,
            log_time: 0,
            reason: None,
            turn_frames: 0,
            topic_index: u32::try_from(topic_index)
                .map_err(|_| anyhow!("line {}: episode {}", decision.line, decision.episode))?,
            nodes: decision
                .nodes
                .iter()
                .map(|node| node_features(node, group_size))
                .collect(),
            edges: edge_order(group_size)
                .into_iter()
                .zip(&decision.edges)
                .map(|((source, target), values)| edge_features(source, target, values))
                .collect(),
            global: GlobalFeatures {
                gaze_change_share: decision.globals[0],
                group_balance: decision.globals[1],
                group_unevenness: 0.0,
            },
            robot_action: logged,
        });
        session.labels.push(labels);
    }
    for decision in &mut session.decisions {
        if decision.nodes.iter().all(|node| node.speech_share == 0.0) {
            for node in &mut decision.nodes {
                node.unevenness = 0.0;
            }
        }
        decision.global.group_unevenness = decision
            .nodes
            .iter()
            .map(|node| node.unevenness.abs())
            .sum();
    }
    Ok(session)
}

/// Refuse a `who` file that is a `what` tree (see the module documentation); a `what` file's
/// labels are checked row by row in [`labels_of`].
fn check_variant(parsed: &[ParsedDecision], variant: Variant) -> Result<()> {
    if variant != Variant::Who {
        return Ok(());
    }
    let has_topic_question = parsed
        .iter()
        .any(|decision| decision.action_type == i64::from(ActionKind::Topic.number()));
    let has_logged_action = parsed.iter().any(|decision| decision.action_type != 0);
    let mut episode_starts = parsed.iter().enumerate().filter(|(position, decision)| {
        *position == 0 || parsed[position - 1].episode != decision.episode
    });
    let late_start = episode_starts.find(|(_, decision)| decision.index > 0);
    match late_start {
        Some((_, decision)) if has_logged_action && !has_topic_question => bail!(
            "line {}: episode {} starts at decision {} and no row is a topic question \
             (action_type 5): this is a `what` tree (topic questions left out, action_type = \
             y_what 0..3), not a `who` tree; import it with `--variant what`",
            decision.line,
            decision.episode,
            decision.index
        ),
        _ => Ok(()),
    }
}

/// Each decision's position in the full session (see the module documentation).
fn session_positions(parsed: &[ParsedDecision]) -> Result<Vec<u64>> {
    let mut positions = Vec::with_capacity(parsed.len());
    let mut current: Option<(u64, u64)> = None; // (episode, its first position)
    let mut next_free = 0u64;
    for decision in parsed {
        let offset = match current {
            None => decision.episode,
            Some((episode, offset)) if decision.episode == episode => offset,
            Some((episode, _)) if decision.episode > episode => {
                next_free + (decision.episode - episode - 1)
            }
            Some((episode, _)) => bail!(
                "line {}, column 1: episode {} after episode {episode}; rows must be in order",
                decision.line,
                decision.episode
            ),
        };
        let position = offset + decision.index;
        if position < next_free {
            bail!(
                "line {}, column 2: decision {} of episode {} comes after a later one; rows \
                 must be in order",
                decision.line,
                decision.index,
                decision.episode
            );
        }
        current = Some((decision.episode, offset));
        next_free = position + 1;
        positions.push(position);
    }
    Ok(positions)
}

fn labels_of(
    decision: &ParsedDecision,
    group_size: usize,
    variant: Variant,
) -> Result<(Labels, Option<LoggedAction>)> {
    let who = usize::try_from(decision.action_target)
        .ok()
        .filter(|&who| who < group_size)
        .ok_or_else(|| {
            anyhow!(
                "line {}, column 5: action_target {} is not a node of a group of {group_size}",
                decision.line,
                decision.action_target
            )
        })?;
    let who = u32::try_from(who)?;
    match variant {
        Variant::Who => {
            let logged = match decision.action_type {
                0 => None,
                number => Some(LoggedAction {
                    who: None,
                    what: ActionKind::from_number(number).ok_or_else(|| {
                        anyhow!(
                            "line {}, column 4: action_type {number} is not a logged action \
                             (1 look … 5 topic question, 0 unknown)",
                            decision.line
                        )
                    })?,
                }),
            };
            Ok((Labels { who, what: None }, logged))
        }
        Variant::What => {
            let what = u32::try_from(decision.action_type)
                .ok()
                .filter(|&what| what <= 3)
                .ok_or_else(|| {
                    let hint = if ActionKind::from_number(decision.action_type).is_some() {
                        "; it is a logged action (1 look … 5 topic question): this is a `who` \
                         tree, import it with `--variant who`"
                    } else {
                        ""
                    };
                    anyhow!(
                        "line {}, column 4: action_type {} is not a `what` label (0..3){hint}",
                        decision.line,
                        decision.action_type
                    )
                })?;
            Ok((
                Labels {
                    who,
                    what: Some(what),
                },
                None,
            ))
        }
    }
}

fn node_features(node: &ParsedNode, group_size: usize) -> NodeFeatures {
    let [balance, speech_share, turn_speaking, turn_gazed, gazed_now] = node.fixed;
    let [energy_mean, energy_std, energy_min, energy_max, pitch_mean, pitch_std, pitch_min, pitch_max] =
        node.prosody;
    NodeFeatures {
        balance,
        speech_share,
        turn_speaking,
        turn_gazed,
        gazed_now,
        energy_mean,
        energy_std,
        energy_min,
        energy_max,
        pitch_mean,
        pitch_std,
        pitch_min,
        pitch_max,
        // Zeroed below when nobody has spoken in the topic.
        unevenness: speech_share - 1.0 / group_size as f64,
    }
}

fn edge_features(
    source: usize,
    target: usize,
    values: &[Option<f64>; EDGE_VALUES],
) -> EdgeFeatures {
    let [facing_mean, facing_std, facing_min, facing_max, distance] = *values;
    EdgeFeatures {
        source,
        target,
        facing_mean,
        facing_std,
        facing_min,
        facing_max,
        distance,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A dyad row: speech shares `share0`/`share1`, every other value a distinct small number.
    fn dyad_row(
        episode: u64,
        index: u64,
        action_type: i64,
        target: i64,
        shares: (f64, f64),
    ) -> String {
        let node = |share: f64, base: f64| {
            let mut values = vec![base, share];
            values.extend((2..13).map(|k| base + k as f64));
            values
                .iter()
                .map(|v| v.to_string())
                .collect::<Vec<_>>()
                .join(",")
        };
        format!(
            "{episode},{index},2,{action_type},{target},P0,{},P1,{},E0->1,1,2,3,4,5,E1->0,6,7,8,9,10,GGA,0.5,0.25",
            node(shares.0, 100.0),
            node(shares.1, 200.0)
        )
    }

    #[test]
    fn a_who_row_becomes_a_decision() {
        let text = [
            dyad_row(0, 0, 5, 1, (0.0, 0.0)),
            dyad_row(0, 1, 1, 0, (0.25, 0.75)),
            dyad_row(1, 0, 5, 1, (0.25, 0.75)),
        ]
        .join("\n");
        let session = parse_session("s", &text, Variant::Who, &NullCells::new()).unwrap();
        assert_eq!(session.participants, ["p0", "p1"]);
        assert!(!session.timing_known);
        let positions: Vec<u32> = session.decisions.iter().map(|d| d.decision_index).collect();
        assert_eq!(positions, [0, 1, 2]);
        // Topic index counts the topics started before: a topic question is still in the old one.
        let topics: Vec<u32> = session.decisions.iter().map(|d| d.topic_index).collect();
        assert_eq!(topics, [0, 1, 1]);
        let second = &session.decisions[1];
        assert_eq!(second.nodes[0].balance, 100.0);
        assert_eq!(second.nodes[1].pitch_max, Some(212.0));
        assert_eq!(second.edges[1].source, 1);
        assert_eq!(second.edges[1].facing_mean, Some(6.0));
        assert_eq!(second.global.gaze_change_share, 0.5);
        assert_eq!(second.global.group_balance, 0.25);
        // uneven = 0.25 - 1/2 = -0.25 and 0.75 - 1/2 = 0.25; uneven_g = 0.5.
        assert_eq!(second.nodes[0].unevenness, -0.25);
        assert_eq!(second.nodes[1].unevenness, 0.25);
        assert_eq!(second.global.group_unevenness, 0.5);
        // Nobody has spoken yet: all 0.
        assert_eq!(session.decisions[0].nodes[0].unevenness, 0.0);
        assert_eq!(session.decisions[0].global.group_unevenness, 0.0);
        assert_eq!(second.robot_action.map(|a| a.what), Some(ActionKind::Look));
        assert_eq!(session.labels[1], Labels { who: 0, what: None });
    }

    #[test]
    fn a_what_tree_keeps_the_gaps_of_its_topic_questions() {
        // Episode 0 lost its topic question (position 0), episode 1 is missing altogether (one
        // decision assumed), episode 2 lost its topic question too.
        let text = [
            dyad_row(0, 1, 3, 0, (0.5, 0.5)),
            dyad_row(0, 2, 2, 1, (0.5, 0.5)),
            dyad_row(2, 1, 0, 0, (0.5, 0.5)),
        ]
        .join("\n");
        let session = parse_session("s", &text, Variant::What, &NullCells::new()).unwrap();
        let positions: Vec<u32> = session.decisions.iter().map(|d| d.decision_index).collect();
        // 0: [tq] 1 2 | 1: [tq] → 3 | 2: [tq] 4, then decision 1 at 5.
        assert_eq!(positions, [1, 2, 5]);
        let topics: Vec<u32> = session.decisions.iter().map(|d| d.topic_index).collect();
        assert_eq!(topics, [1, 1, 3]);
        assert_eq!(
            super::super::legacy_numbering(&session.decisions),
            [(0, 1), (0, 2), (2, 1)]
        );
        assert_eq!(
            session.labels[0],
            Labels {
                who: 0,
                what: Some(3)
            }
        );
        assert!(session.decisions.iter().all(|d| d.robot_action.is_none()));
    }

    #[test]
    fn a_what_file_read_as_who_is_refused() {
        let what_file = [
            dyad_row(0, 1, 3, 0, (0.5, 0.5)),
            dyad_row(0, 2, 2, 1, (0.5, 0.5)),
        ];
        let error = parse_session("s", &what_file.join("\n"), Variant::Who, &NullCells::new())
            .unwrap_err()
            .to_string();
        assert!(
            error.contains("line 1: episode 0 starts at decision 1"),
            "{error}"
        );
        assert!(error.contains("--variant what"), "{error}");
        // A topic question makes it a who file, gaps or not.
        let with_topic = [
            dyad_row(0, 1, 3, 0, (0.5, 0.5)),
            dyad_row(1, 0, 5, 1, (0.5, 0.5)),
        ];
        assert!(
            parse_session("s", &with_topic.join("\n"), Variant::Who, &NullCells::new()).is_ok()
        );
        // So does an episode that starts at decision 0.
        let no_gap = [
            dyad_row(0, 0, 3, 0, (0.5, 0.5)),
            dyad_row(0, 1, 2, 1, (0.5, 0.5)),
        ];
        assert!(parse_session("s", &no_gap.join("\n"), Variant::Who, &NullCells::new()).is_ok());
        // Actions all unknown (a who export of a dataset without logged actions): nothing to
        // misread.
        let unknown = [dyad_row(0, 1, 0, 0, (0.5, 0.5))];
        assert!(parse_session("s", &unknown.join("\n"), Variant::Who, &NullCells::new()).is_ok());
    }

    #[test]
    fn sidecar_cells_become_nulls() {
        // Dyad, 0-based: P0's energy_mean is column 11, E0->1's facing_mean column 34.
        let row = dyad_row(0, 0, 1, 0, (0.5, 0.5));
        let mut cells: Vec<&str> = row.split(',').collect();
        cells[11] = "0.0";
        cells[34] = "0.0";
        let text = format!("{}\n{}", cells.join(","), cells.join(","));
        let nulls = parse_nulls("line,column\n2,12\n2,35\n").unwrap();
        let session = parse_session("s", &text, Variant::Who, &nulls).unwrap();
        let decision = &session.decisions[0];
        assert_eq!(decision.nodes[0].energy_mean, None);
        assert_eq!(decision.nodes[0].energy_std, Some(106.0));
        assert_eq!(decision.nodes[1].energy_mean, Some(205.0));
        assert_eq!(decision.edges[0].facing_mean, None);
        assert_eq!(decision.edges[0].facing_std, Some(2.0));
        // Without the sidecar the zeros are values.
        let plain = parse_session("s", &text, Variant::Who, &NullCells::new()).unwrap();
        assert_eq!(plain.decisions[0].nodes[0].energy_mean, Some(0.0));
        // A listed cell that is not 0, or cannot be null, or a line that is not a row.
        let error = |sidecar: &str| {
            let nulls = parse_nulls(sidecar).unwrap();
            parse_session("s", &text, Variant::Who, &nulls)
                .unwrap_err()
                .to_string()
        };
        assert!(error("line,column\n1,13\n").contains("line 1, column 13"));
        assert!(error("line,column\n1,8\n").contains("line 1, column 8"));
        assert!(error("line,column\n1,6\n").contains("line 1, column 6"));
        assert!(error("line,column\n3,12\n").contains("line 3"));
    }

    #[test]
    fn bad_sidecars_name_their_line() {
        let error = |text: &str| parse_nulls(text).unwrap_err().to_string();
        assert!(error("").contains("line 1: expected the header"));
        assert!(error("2,12\n").contains("line 1: expected the header"));
        assert!(error("line,column\n2,12\n2,12\n")
            .contains("line 3: line 2, column 12 is listed twice"));
        assert!(error("line,column\n0,12\n").contains("line 2"));
        assert!(error("line,column\n2,x\n").contains("line 2"));
        assert!(error("line,column\n2,12,3\n").contains("line 2"));
        let nulls = parse_nulls("line,column\n\n2,12\n2,35\n").unwrap();
        assert_eq!(nulls, NullCells::from([(2, BTreeSet::from([11, 34]))]));
    }

    #[test]
    fn repeated_rows_of_a_decision_take_the_last_values() {
        let first = dyad_row(0, 0, 5, 1, (0.0, 0.0));
        let last = dyad_row(0, 0, 2, 0, (0.25, 0.75));
        let session = parse_session(
            "s",
            &format!("{first}\n{last}\n\n"),
            Variant::Who,
            &NullCells::new(),
        )
        .unwrap();
        assert_eq!(session.decisions.len(), 1);
        assert_eq!(session.decisions[0].nodes[1].speech_share, 0.75);
        // The action is the first row's.
        assert_eq!(
            session.decisions[0].robot_action.map(|a| a.what),
            Some(ActionKind::Topic)
        );
        assert_eq!(session.labels[0].who, 1);
    }

    #[test]
    fn bad_rows_name_line_and_column() {
        let error = |text: &str, variant| {
            format!(
                "{:#}",
                parse_session("s", text, variant, &NullCells::new()).unwrap_err()
            )
        };
        let good = dyad_row(0, 0, 1, 0, (0.5, 0.5));
        assert!(error(&good.replacen(",2,1,0,", ",2,1,2,", 1), Variant::Who)
            .contains("line 1, column 5: action_target 2"));
        assert!(error(&good.replacen(",2,1,0,", ",2,7,0,", 1), Variant::Who)
            .contains("line 1, column 4: action_type 7"));
        assert!(
            error(&good.replacen(",2,1,0,", ",2,4,0,", 1), Variant::What)
                .contains("line 1, column 4")
        );
        assert!(error(&format!("{good},1"), Variant::Who).contains("line 1: 49 columns"));
        assert!(error(&good.replace("GGA", "GG"), Variant::Who).contains("column 46"));
        assert!(
            error(&good.replace(",E0->1,1,", ",E0->1,inf,"), Variant::Who)
                .contains("column 35: \"inf\" is not a finite number")
        );
        let backwards = [dyad_row(1, 0, 1, 0, (0.5, 0.5)), good.clone()].join("\n");
        assert!(
            error(&backwards, Variant::Who).contains("line 2, column 1: episode 0 after episode 1")
        );
        let repeated = [good.clone(), dyad_row(0, 1, 1, 0, (0.5, 0.5)), good.clone()].join("\n");
        assert!(error(&repeated, Variant::Who).contains("line 3, column 2"));
        let triad_row = good.replacen(",2,", ",3,", 1);
        assert!(error(&[good.clone(), triad_row].join("\n"), Variant::Who)
            .contains("line 2, column 3: group size 3"));
        assert!(error("", Variant::Who).contains("no rows"));
    }
}
