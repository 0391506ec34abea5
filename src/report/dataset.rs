//! The report of a dataset: decisions and labels per group size and per session, each feature's
//! distribution, and what the conversion reported.
//!
//! The figures are the dataset card's ([`DatasetStats`], the same as `tgm stats`), drawn; the
//! histograms read each feature column once more, one column at a time.

use super::svg::{Bars, Histogram};
use super::{escape, figure, paragraph, table, Page};
use crate::dataset::card::{figure as card_figure, tables};
use crate::dataset::manifest::{InputStatus, Manifest};
use crate::dataset::staging::{read_one_version, DATASET};
use crate::dataset::stats::{
    collect, edge_columns, global_columns, node_columns, scan, DatasetStats, FeatureSummary,
    LabelCounts, WHAT_CLASSES,
};
use crate::dataset::{EDGES_FILE, GRAPHS_FILE, NODES_FILE};
use anyhow::{Context, Result};
use polars::prelude::{col, DataType};
use std::fmt::Write;
use std::path::Path;

/// Bins of each feature's histogram: enough to see a shape, few enough to read on a page.
const HISTOGRAM_BINS: usize = 24;

/// The page for the dataset folder `dataset`, drawn from one version of it.
pub fn page(dataset: &Path) -> Result<String> {
    read_one_version(dataset, &DATASET, || page_of_version(dataset))
}

fn page_of_version(dataset: &Path) -> Result<String> {
    let stats = DatasetStats::of_dataset(dataset)?;
    let manifest = Manifest::read(dataset)?;
    let name = dataset
        .file_name()
        .map(|name| name.to_string_lossy().into_owned())
        .unwrap_or_else(|| dataset.display().to_string());
    let mut page = Page::new(&format!("tgm dataset {name}"));
    let card = tables(&stats);
    let card_table = |title: &str| card.iter().find(|(t, _)| t == title).map(|(_, t)| t);

    let mut overview = String::new();
    if let Some(summary) = card_table("Overview") {
        overview.push_str(&table(summary, "overview"));
    }
    if stats.warnings.is_empty() {
        overview.push_str(&paragraph("No warnings."));
    } else {
        overview.push_str(r#"<ul class="warnings">"#);
        for warning in &stats.warnings {
            let _ = write!(overview, r#"<li class="warning">{}</li>"#, escape(warning));
        }
        overview.push_str("</ul>");
    }
    page.section("overview", "Overview", &overview);

    let mut groups = String::new();
    let categories: Vec<String> = stats
        .group_sizes
        .iter()
        .map(|group| format!("{} people", group.group_size))
        .collect();
    let labels: Vec<&LabelCounts> = stats.group_sizes.iter().map(|g| &g.labels).collect();
    groups.push_str(&figure(
        "labels",
        "Decisions per group size, by the heuristic's y_what",
        &what_bars("y_what by group size", categories.clone(), &labels).svg(),
    ));
    groups.push_str(&figure(
        "labels",
        "Decisions per group size, by the node y_who addresses",
        &who_bars(categories, &labels).svg(),
    ));
    for title in [
        "y_what by group size",
        "y_who by group size and node position",
    ] {
        if let Some(rows) = card_table(title) {
            let _ = write!(
                groups,
                "<h3>{}</h3>{}",
                escape(title),
                table(rows, "groups")
            );
        }
    }
    page.section("group-sizes", "Decisions and labels by group size", &groups);

    let mut sessions = String::new();
    if stats.by_session.is_empty() {
        sessions.push_str(r#"<p class="empty">No session in this dataset.</p>"#);
    } else {
        let categories = stats
            .by_session
            .iter()
            .map(|session| session.session_id.clone())
            .collect();
        let labels: Vec<&LabelCounts> = stats.by_session.iter().map(|s| &s.labels).collect();
        sessions.push_str(&figure(
            "labels",
            "Decisions per session, by the heuristic's y_what",
            &what_bars("y_what by session", categories, &labels).svg(),
        ));
    }
    if let Some(rows) = card_table("Sessions") {
        sessions.push_str(&table(rows, "sessions"));
    }
    page.section("sessions", "Sessions", &sessions);

    let mut features = String::new();
    for (heading, file, columns, summaries) in [
        (
            "Node features",
            NODES_FILE,
            node_columns(),
            &stats.features.node,
        ),
        (
            "Edge features",
            EDGES_FILE,
            edge_columns(),
            &stats.features.edge,
        ),
        (
            "Global features",
            GRAPHS_FILE,
            global_columns(),
            &stats.features.global,
        ),
    ] {
        let _ = write!(features, "<h3>{} ({file})</h3>", escape(heading));
        for (column, summary) in columns.iter().zip(summaries) {
            features.push_str(&feature_figure(dataset, file, column, summary)?);
        }
    }
    page.section("features", "Feature distributions", &features);

    let mut diagnostics = String::new();
    if let Some((_, rows)) = card
        .iter()
        .find(|(title, _)| title.starts_with("Diagnostics"))
    {
        diagnostics.push_str(&table(rows, "diagnostics"));
    }
    let skipped: Vec<_> = manifest
        .inputs
        .iter()
        .filter(|input| input.status == InputStatus::Skipped)
        .collect();
    if skipped.is_empty() {
        diagnostics.push_str(&paragraph("No input was left out."));
    } else {
        diagnostics.push_str(r#"<ul class="skipped">"#);
        for input in skipped {
            let _ = write!(
                diagnostics,
                "<li><code>{}</code>: {}</li>",
                escape(&input.path),
                escape(input.skip_reason.as_deref().unwrap_or("left out"))
            );
        }
        diagnostics.push_str("</ul>");
    }
    page.section("diagnostics", "Diagnostics", &diagnostics);
    Ok(page.html())
}

/// Stacked bars of `y_what` classes (and decisions without one) per category.
fn what_bars<'a>(title: &'a str, categories: Vec<String>, labels: &[&LabelCounts]) -> Bars<'a> {
    let mut series: Vec<(String, Vec<f64>)> = WHAT_CLASSES
        .iter()
        .enumerate()
        .map(|(class, name)| {
            let values = labels.iter().map(|l| l.y_what[class] as f64).collect();
            (format!("{class} {name}"), values)
        })
        .collect();
    series.push((
        "no y_what".to_string(),
        labels.iter().map(|l| l.y_what_null as f64).collect(),
    ));
    Bars {
        title,
        categories,
        series,
        y_label: "decisions",
    }
}

/// Stacked bars of `y_who` node positions per group size.
fn who_bars(categories: Vec<String>, labels: &[&LabelCounts]) -> Bars<'static> {
    let positions = labels.iter().map(|l| l.y_who.len()).max().unwrap_or(0);
    let mut series: Vec<(String, Vec<f64>)> = (0..positions)
        .map(|position| {
            let values = labels
                .iter()
                .map(|l| l.y_who.get(position).copied().unwrap_or(0) as f64)
                .collect();
            (format!("node {position}"), values)
        })
        .collect();
    series.push((
        "no y_who".to_string(),
        labels.iter().map(|l| l.y_who_null as f64).collect(),
    ));
    Bars {
        title: "y_who by group size",
        categories,
        series,
        y_label: "decisions",
    }
}

/// One feature's histogram with its summary as the caption.
fn feature_figure(
    dataset: &Path,
    file: &str,
    column: &str,
    summary: &FeatureSummary,
) -> Result<String> {
    let frame = collect(scan(dataset, file)?.select([col(column)]), dataset, file)?;
    let floats = frame.column(column)?.cast(&DataType::Float64)?;
    let values: Vec<f64> = floats
        .f64()
        .with_context(|| format!("{}: {column}", dataset.join(file).display()))?
        .iter()
        .flatten()
        .collect();
    let caption = format!(
        "{column}: mean {}, median {}, std {}, nulls {} of {}",
        card_figure(summary.mean),
        card_figure(summary.median),
        card_figure(summary.std),
        summary.nulls,
        summary.rows
    );
    let chart = match Histogram::of(values, HISTOGRAM_BINS) {
        Some(histogram) => histogram.svg(&format!("{file}: {column}")),
        None => r#"<p class="empty">No value.</p>"#.to_string(),
    };
    Ok(figure("feature", &caption, &chart))
}
