//! The dataset card: `README.md` (a YAML header as Hugging Face datasets keep them, then the
//! statistics as tables) and `stats.json`, written into every dataset, and the same tables for
//! `tgm stats` on a terminal.
//!
//! The card holds no clock time and no path, and its numbers are printed in fixed forms (counts
//! whole, shares to 0.1 %, other figures to 4 significant digits), so the same tables give the
//! same bytes; the manifest lists and hashes both files like the tables.

use super::manifest::{hash_file, Manifest, OutputEntry, Tool};
use super::stats::{DatasetStats, FeatureSummary, LabelCounts, STATS_FILE, WHAT_CLASSES};
use super::{EDGES_FILE, GRAPHS_FILE, NODES_FILE};
use crate::record::diagnostics::escape;
use anyhow::{Context, Result};
use std::fs::File;
use std::io::Write;
use std::path::Path;

pub const CARD_FILE: &str = "README.md";

/// Rows of text cells under a header; the first `labels` columns are labels, the others figures.
pub struct Table {
    pub header: Vec<String>,
    pub rows: Vec<Vec<String>>,
    pub labels: usize,
}

impl Table {
    fn new(header: &[&str]) -> Table {
        Table::with_header(header.iter().map(|cell| cell.to_string()).collect())
    }

    fn with_header(header: Vec<String>) -> Table {
        Table {
            header,
            rows: Vec::new(),
            labels: 1,
        }
    }

    /// A GitHub-flavoured Markdown table; a `|` inside a cell is escaped so it stays one cell,
    /// and `&`, `<`, `>` are written as entities, since Markdown passes HTML through (a session
    /// id `<img onerror=…>` would be markup on a page that renders the card).
    pub fn markdown(&self) -> String {
        let line = |cells: &[String]| {
            let cells: Vec<String> = cells
                .iter()
                .map(|cell| {
                    cell.replace('&', "&amp;")
                        .replace('<', "&lt;")
                        .replace('>', "&gt;")
                        .replace('|', "\\|")
                })
                .collect();
            format!("| {} |\n", cells.join(" | "))
        };
        let mut text = line(&self.header);
        let rule: Vec<String> = (0..self.header.len())
            .map(|column| if column < self.labels { "---" } else { "---:" }.to_string())
            .collect();
        text.push_str(&line(&rule));
        for row in &self.rows {
            text.push_str(&line(row));
        }
        text
    }

    /// Columns padded to their widest cell: labels left, figures right.
    pub fn text(&self) -> String {
        let mut widths: Vec<usize> = self.header.iter().map(|c| c.chars().count()).collect();
        for row in &self.rows {
            for (width, cell) in widths.iter_mut().zip(row) {
                *width = (*width).max(cell.chars().count());
            }
        }
        let line = |cells: &[String]| {
            let padded: Vec<String> = cells
                .iter()
                .zip(&widths)
                .enumerate()
                .map(|(column, (cell, &width))| {
                    if column < self.labels {
                        format!("{cell:<width$}")
                    } else {
                        format!("{cell:>width$}")
                    }
                })
                .collect();
            format!("  {}\n", padded.join("  ").trim_end())
        };
        let mut text = if self.header.iter().all(String::is_empty) {
            String::new()
        } else {
            line(&self.header)
        };
        for row in &self.rows {
            text.push_str(&line(row));
        }
        text
    }
}

/// A float to 4 significant digits (scientific outside 1e-4 ..= 1e6), `-` for none.
pub fn figure(value: Option<f64>) -> String {
    let Some(value) = value else {
        return "-".to_string();
    };
    if value == 0.0 {
        return "0".to_string();
    }
    let magnitude = value.abs().log10().floor();
    if !(-4.0..6.0).contains(&magnitude) {
        return format!("{value:.3e}");
    }
    let decimals = (3.0 - magnitude).max(0.0) as usize;
    format!("{value:.decimals$}")
}

/// A share as a percentage to 0.1 %.
fn percent(share: f64) -> String {
    format!("{:.1} %", 100.0 * share)
}

/// `count (share)` of one `y_what` class.
fn class_cell(labels: &LabelCounts, class: usize) -> String {
    let labelled: u64 = labels.y_what.iter().sum();
    if labelled == 0 {
        return labels.y_what[class].to_string();
    }
    format!(
        "{} ({})",
        labels.y_what[class],
        percent(labels.y_what_share[class])
    )
}

fn what_header(first: &[&str]) -> Vec<String> {
    let mut header: Vec<String> = first.iter().map(|cell| cell.to_string()).collect();
    header.extend(
        WHAT_CLASSES
            .iter()
            .enumerate()
            .map(|(class, name)| format!("{class} {name}")),
    );
    header.push("no y_what".to_string());
    header
}

fn what_cells(labels: &LabelCounts) -> Vec<String> {
    let mut cells: Vec<String> = (0..WHAT_CLASSES.len())
        .map(|class| class_cell(labels, class))
        .collect();
    cells.push(labels.y_what_null.to_string());
    cells
}

/// `y_who` counts by node position, `a / b / c`.
fn who_cell(labels: &LabelCounts) -> String {
    let counts: Vec<String> = labels.y_who.iter().map(u64::to_string).collect();
    counts.join(" / ")
}

/// The card's tables, titled, in reading order.
pub fn tables(stats: &DatasetStats) -> Vec<(String, Table)> {
    let mut tables = Vec::new();

    let mut overview = Table::new(&["", ""]);
    overview.labels = 2;
    let labels = match &stats.labels {
        Some(labels) => format!(
            "rule {}, theta {} ({})",
            labels.rule,
            figure(labels.theta),
            labels.theta_source
        ),
        None => "none".to_string(),
    };
    for (name, value) in [
        ("source", stats.source.clone()),
        ("sessions", stats.sessions.to_string()),
        ("decisions", stats.decisions.to_string()),
        ("node rows", stats.node_rows.to_string()),
        ("edge rows", stats.edge_rows.to_string()),
        ("labels", labels),
    ] {
        overview.rows.push(vec![name.to_string(), value]);
    }
    tables.push(("Overview".to_string(), overview));

    let mut what = Table::with_header(what_header(&["group size", "sessions", "decisions"]));
    for group in &stats.group_sizes {
        let mut row = vec![
            group.group_size.to_string(),
            group.sessions.to_string(),
            group.labels.decisions.to_string(),
        ];
        row.extend(what_cells(&group.labels));
        what.rows.push(row);
    }
    tables.push(("y_what by group size".to_string(), what));

    let positions = stats
        .group_sizes
        .iter()
        .map(|group| group.labels.y_who.len())
        .max()
        .unwrap_or(0);
    let mut header = vec!["group size".to_string()];
    header.extend((0..positions).map(|position| format!("node {position}")));
    header.push("no y_who".to_string());
    let mut who = Table::with_header(header);
    for group in &stats.group_sizes {
        let labelled: u64 = group.labels.y_who.iter().sum();
        let mut row = vec![group.group_size.to_string()];
        row.extend(
            (0..positions).map(|position| match group.labels.y_who.get(position) {
                Some(&count) if labelled > 0 => {
                    format!("{count} ({})", percent(count as f64 / labelled as f64))
                }
                Some(count) => count.to_string(),
                None => String::new(),
            }),
        );
        row.push(group.labels.y_who_null.to_string());
        who.rows.push(row);
    }
    tables.push(("y_who by group size and node position".to_string(), who));

    let mut header = what_header(&["session", "group size", "decisions"]);
    header.push("y_who by node".to_string());
    let mut sessions = Table::with_header(header);
    for session in &stats.by_session {
        let mut row = vec![
            escape(&session.session_id).into_owned(),
            session.group_size.to_string(),
            session.labels.decisions.to_string(),
        ];
        row.extend(what_cells(&session.labels));
        row.push(who_cell(&session.labels));
        sessions.rows.push(row);
    }
    tables.push(("Sessions".to_string(), sessions));

    for (name, file, summaries) in [
        ("Node features", NODES_FILE, &stats.features.node),
        ("Edge features", EDGES_FILE, &stats.features.edge),
        ("Global features", GRAPHS_FILE, &stats.features.global),
    ] {
        tables.push((format!("{name} ({file})"), feature_table(summaries)));
    }

    let mut diagnostics = Table::new(&["kind", "severity", "count", "inputs"]);
    diagnostics.labels = 2;
    for kind in &stats.diagnostics.kinds {
        diagnostics.rows.push(vec![
            kind.kind.to_string(),
            kind.severity.name().to_string(),
            kind.count.to_string(),
            kind.inputs.to_string(),
        ]);
    }
    tables.push((
        format!(
            "Diagnostics ({} input(s): {} converted, {} skipped)",
            stats.diagnostics.inputs, stats.diagnostics.converted, stats.diagnostics.skipped
        ),
        diagnostics,
    ));
    tables
}

fn feature_table(summaries: &[FeatureSummary]) -> Table {
    let mut table = Table::new(&[
        "feature",
        "rows",
        "null share",
        "mean",
        "std",
        "min",
        "median",
        "max",
    ]);
    for summary in summaries {
        table.rows.push(vec![
            summary.feature.clone(),
            summary.rows.to_string(),
            percent(summary.null_share),
            figure(summary.mean),
            figure(summary.std),
            figure(summary.min),
            figure(summary.median),
            figure(summary.max),
        ]);
    }
    table
}

/// Hugging Face's size buckets, by decisions.
fn size_category(decisions: u64) -> &'static str {
    match decisions {
        0..1_000 => "n<1K",
        1_000..10_000 => "1K<n<10K",
        10_000..100_000 => "10K<n<100K",
        100_000..1_000_000 => "100K<n<1M",
        _ => "n>1M",
    }
}

/// A YAML scalar that needs no quoting (ids, rule names), or a quoted one.
fn yaml_scalar(text: &str) -> String {
    let plain = !text.is_empty()
        && text
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
        && !matches!(text, "null" | "true" | "false" | "yes" | "no");
    if plain {
        text.to_string()
    } else {
        serde_json::Value::String(text.to_string()).to_string()
    }
}

/// `README.md`'s text.
pub fn render(stats: &DatasetStats) -> String {
    let tool = Tool::this();
    let mut text = String::from("---\npretty_name: TGM graph dataset\n");
    text.push_str("task_categories:\n- graph-ml\n");
    text.push_str("tags:\n- tgm\n- social-robotics\n- group-conversation\n");
    text.push_str(&format!(
        "size_categories:\n- {}\n",
        size_category(stats.decisions)
    ));
    text.push_str("configs:\n");
    for (name, file) in [
        ("graphs", GRAPHS_FILE),
        ("nodes", NODES_FILE),
        ("edges", EDGES_FILE),
    ] {
        text.push_str(&format!("- config_name: {name}\n  data_files: {file}\n"));
    }
    text.push_str(&format!(
        "tgm:\n  format: {}\n  tool: {} {}\n  source: {}\n",
        stats.format,
        tool.name,
        tool.version,
        yaml_scalar(&stats.source)
    ));
    if let Some(labels) = &stats.labels {
        text.push_str(&format!(
            "  rule: {}\n  theta: {}\n  theta_source: {}\n",
            yaml_scalar(&labels.rule),
            labels
                .theta
                .map_or_else(|| "null".to_string(), |theta| theta.to_string()),
            yaml_scalar(&labels.theta_source)
        ));
    }
    let sizes: Vec<String> = stats
        .group_sizes
        .iter()
        .map(|group| group.group_size.to_string())
        .collect();
    text.push_str(&format!(
        "  sessions: {}\n  decisions: {}\n  group_sizes: [{}]\n---\n\n",
        stats.sessions,
        stats.decisions,
        sizes.join(", ")
    ));

    text.push_str("# TGM graph dataset\n\n");
    text.push_str(
        "Robot decisions in moderated group conversations as graphs (the TGM method): one graph \
         per decision, a node per participant, an edge per ordered pair, labelled with whom the \
         robot should address (`y_who`, a node position) and how (`y_what`: 0 look, 1 opinion, \
         2 ideas, 3 concerns; none at topic questions). `manifest.json` says how the dataset was \
         made; `stats.json` holds the figures below (`tgm stats` prints them).\n",
    );
    if !stats.warnings.is_empty() {
        text.push_str("\n## Warnings\n\n");
        for warning in &stats.warnings {
            text.push_str(&format!("- {warning}\n"));
        }
    }
    for (title, table) in tables(stats) {
        text.push_str(&format!("\n## {title}\n\n"));
        if table.rows.is_empty() {
            text.push_str("None.\n");
        } else {
            text.push_str(&table.markdown());
        }
    }
    text
}

fn write_file(path: &Path, text: &str) -> Result<()> {
    let mut file = File::create(path).with_context(|| format!("creating {}", path.display()))?;
    file.write_all(text.as_bytes())
        .and_then(|()| file.sync_all())
        .with_context(|| format!("writing {}", path.display()))
}

/// Compute the statistics of the tables in `dir` (a staging folder) and write `stats.json` and
/// `README.md` beside them; returns their manifest entries.
pub fn write_card(dir: &Path, manifest: &Manifest) -> Result<Vec<OutputEntry>> {
    let stats = DatasetStats::compute(dir, manifest)?;
    for warning in &stats.warnings {
        tracing::warn!("dataset card: {warning}");
    }
    write_file(&dir.join(STATS_FILE), &stats.to_json()?)?;
    write_file(&dir.join(CARD_FILE), &render(&stats))?;
    [STATS_FILE, CARD_FILE]
        .into_iter()
        .map(|file| {
            let (size, blake3) = hash_file(&dir.join(file))?;
            Ok(OutputEntry {
                file: file.to_string(),
                rows: None,
                size,
                blake3,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn figures_keep_four_significant_digits() {
        assert_eq!(figure(Some(171.23456)), "171.2");
        assert_eq!(figure(Some(-32.5)), "-32.50");
        assert_eq!(figure(Some(0.012346)), "0.01235");
        assert_eq!(figure(Some(1234.4)), "1234");
        assert_eq!(figure(Some(0.0)), "0");
        assert_eq!(figure(Some(1.5e-7)), "1.500e-7");
        assert_eq!(figure(None), "-");
    }

    #[test]
    fn yaml_scalars_are_quoted_when_they_must_be() {
        assert_eq!(yaml_scalar("tgm-brainstorm-v1"), "tgm-brainstorm-v1");
        assert_eq!(yaml_scalar("a: b"), "\"a: b\"");
        assert_eq!(yaml_scalar("null"), "\"null\"");
    }

    #[test]
    fn a_markdown_table_aligns_figures_right() {
        let mut table = Table::new(&["feature", "mean"]);
        table.rows.push(vec!["pitch_mean".into(), "171.2".into()]);
        assert_eq!(
            table.markdown(),
            "| feature | mean |\n| --- | ---: |\n| pitch_mean | 171.2 |\n"
        );
        assert_eq!(table.text(), "  feature      mean\n  pitch_mean  171.2\n");
    }

    #[test]
    fn a_pipe_in_a_cell_stays_in_its_cell() {
        let mut table = Table::new(&["session"]);
        table.rows.push(vec!["a|b".into()]);
        assert_eq!(table.markdown(), "| session |\n| --- |\n| a\\|b |\n");
    }

    #[test]
    fn markup_in_a_cell_is_text_on_a_page_that_renders_the_card() {
        let mut table = Table::new(&["session"]);
        table
            .rows
            .push(vec!["<img src=x onerror=alert(2)>&amp;".into()]);
        assert_eq!(
            table.markdown(),
            "| session |\n| --- |\n| &lt;img src=x onerror=alert(2)&gt;&amp;amp; |\n"
        );
    }
}
