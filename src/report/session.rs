//! The report of one recording: the session replayed through the session state (the same code
//! as conversion), drawn.
//!
//! Per frame it keeps only what the timeline shows, run-length encoded: for each person the
//! stretches they speak and the stretches they are the main speaker, and the robot's gaze target
//! by stretch. A stretch costs a few bytes however long it lasts, so a long session's page grows
//! with how often speaking changes, not with its frames.

use super::svg::{self, number, PALETTE, WIDTH};
use super::{escape, paragraph, Page};
use crate::annotate::{annotate_graph, Rule};
use crate::config::PipelineConfig;
use crate::dataset::relabel::Threshold;
use crate::dataset::tables::reason_name;
use crate::features::{DecisionGraph, LoggedAction};
use crate::model::{Addressee, LogTime, SessionInfo};
use crate::record::Recording;
use crate::session::{FrameView, SessionOutput, SessionState};
use anyhow::{Context, Result};
use std::fmt::Write;
use std::ops::Range;

/// Everything the page shows, gathered in one replay.
pub struct SessionView {
    pub info: SessionInfo,
    /// Log time of frame 0.
    pub origin: Option<LogTime>,
    pub frame_length: u64,
    /// Frames seen (the last frame's end).
    pub frames: u64,
    /// Per person: frame ranges in which they speak.
    pub speaking: Vec<Vec<Range<u64>>>,
    /// Per person: frame ranges in which they are the main speaker.
    pub main_speaker: Vec<Vec<Range<u64>>>,
    /// The robot's gaze target by frame range (`None`: not at anyone).
    pub gaze: Vec<(Range<u64>, Option<usize>)>,
    pub decisions: Vec<DecisionGraph>,
    /// The diagnostics of the recording, one line per kind.
    pub diagnostics: Vec<String>,
}

impl SessionView {
    /// Replay `recording` (opened, its session facts known) through a session state.
    pub fn replay(recording: &mut Recording, config: &PipelineConfig) -> Result<SessionView> {
        let info = recording
            .session()
            .cloned()
            .context("the recording has no usable session facts, so it has no session to show")?;
        let group_size = info.group_size();
        let mut view = SessionView {
            speaking: vec![Vec::new(); group_size],
            main_speaker: vec![Vec::new(); group_size],
            info,
            origin: None,
            frame_length: config.frame_length_ns(),
            frames: 0,
            gaze: Vec::new(),
            decisions: Vec::new(),
            diagnostics: Vec::new(),
        };
        let mut state = SessionState::new(group_size, config).with_frames();
        let mut outputs = Vec::new();
        let stats = recording.replay(|event| {
            state.push(&event, &mut outputs);
            view.take(&mut outputs);
        });
        state.finish(&mut outputs);
        view.take(&mut outputs);
        view.origin = stats.start_log_time();
        view.diagnostics = recording
            .diagnostics()
            .summaries()
            .map(|summary| summary.display_from(view.origin).to_string())
            .collect();
        Ok(view)
    }

    fn take(&mut self, outputs: &mut Vec<SessionOutput>) {
        for output in outputs.drain(..) {
            match output {
                SessionOutput::Decision(graph) => self.decisions.push(graph),
                SessionOutput::Action {
                    decision_index,
                    action,
                } => crate::session::record_action(&mut self.decisions, decision_index, action),
                SessionOutput::Frame(frame) => self.add_frame(&frame),
            }
        }
    }

    fn add_frame(&mut self, frame: &FrameView) {
        let frames = frame.index..frame.index + frame.repeat;
        self.frames = self.frames.max(frames.end);
        for (person, &speaks) in frame.speaking.iter().enumerate() {
            if speaks {
                extend(&mut self.speaking[person], frames.clone());
            }
        }
        if let Some(speaker) = frame.speaker {
            extend(&mut self.main_speaker[speaker], frames.clone());
        }
        match self.gaze.last_mut() {
            Some((range, target)) if *target == frame.gaze && range.end == frames.start => {
                range.end = frames.end
            }
            _ => self.gaze.push((frames, frame.gaze)),
        }
    }

    /// Seconds from frame 0 of a log time.
    fn seconds(&self, log_time: LogTime) -> f64 {
        log_time.saturating_sub(self.origin.unwrap_or(log_time)) as f64 / 1e9
    }
}

/// Append `frames` to `ranges`, joined to the last range if they touch.
fn extend(ranges: &mut Vec<Range<u64>>, frames: Range<u64>) {
    match ranges.last_mut() {
        Some(last) if last.end == frames.start => last.end = frames.end,
        _ => ranges.push(frames),
    }
}

/// The page for `view`; decisions are labelled with `rule` and `threshold` (theta from this
/// session's own node rows unless given).
pub fn page(view: &SessionView, rule: Rule, threshold: Threshold) -> String {
    let theta = threshold.resolve_for(&view.decisions);
    let mut page = Page::new(&format!("tgm session {}", view.info.session_id));

    let seconds = view.frames as f64 * view.frame_length as f64 / 1e9;
    let mut overview = String::new();
    let _ = write!(
        overview,
        r#"<table class="overview"><tbody><tr><td>session</td><td>{}</td></tr><tr><td>people</td><td>{}</td></tr><tr><td>length</td><td>{} s ({} frames)</td></tr><tr><td>decisions</td><td>{}</td></tr><tr><td>labels</td><td>rule {}, theta {} ({}; a dataset's theta is the mean over all its sessions)</td></tr></tbody></table>"#,
        escape(&view.info.session_id),
        escape(&view.info.participants.join(", ")),
        number((seconds * 10.0).round() / 10.0),
        view.frames,
        view.decisions.len(),
        escape(rule.id()),
        crate::dataset::card::figure(theta.theta.is_finite().then_some(theta.theta)),
        if theta.source == "given" {
            "given"
        } else {
            "this session's mean pitch"
        },
    );
    page.section("overview", "Overview", &overview);

    page.section(
        "timeline",
        "Speaking, turns and the robot's gaze",
        &super::figure(
            "timeline",
            "Per person: speaking (light), main speaker (dark); the robot's gaze by target; \
             decision points as lines (a turn runs from one to the next)",
            &timeline(view),
        ),
    );

    let mut shares = String::new();
    if view.decisions.is_empty() {
        shares.push_str(r#"<p class="empty">No decision in this session.</p>"#);
    } else {
        shares.push_str(&super::figure(
            "share",
            "Speech share of the topic so far, per person, at each decision; and the group's balance",
            &share_chart(view),
        ));
    }
    page.section(
        "speech-share",
        "Speech share and balance over time",
        &shares,
    );

    let mut decisions = String::new();
    if view.decisions.is_empty() {
        decisions
            .push_str(r#"<p class="empty">No decision in this session: nothing to label.</p>"#);
    } else {
        decisions.push_str(&decision_table(view, rule, theta.theta));
    }
    page.section(
        "decisions",
        "Decisions: the logged action and the heuristic's label",
        &decisions,
    );

    let mut diagnostics = String::new();
    if view.diagnostics.is_empty() {
        diagnostics.push_str(&paragraph("Every message was read and used."));
    } else {
        diagnostics.push_str("<ul>");
        for line in &view.diagnostics {
            let _ = write!(diagnostics, "<li>{}</li>", escape(line));
        }
        diagnostics.push_str("</ul>");
    }
    page.section("diagnostics", "Diagnostics", &diagnostics);
    page.html()
}

const ROW_HEIGHT: f64 = 22.0;
const LABEL_WIDTH: f64 = 110.0;

fn timeline(view: &SessionView) -> String {
    let people = view.info.group_size();
    let rows = people + 1;
    let height = 20.0 + ROW_HEIGHT * rows as f64 + 24.0;
    let plot_width = WIDTH * 2.0 - LABEL_WIDTH - 12.0;
    let frames = view.frames.max(1) as f64;
    let x = |frame: u64| LABEL_WIDTH + plot_width * frame as f64 / frames;
    let mut out = format!(
        r#"<svg xmlns="http://www.w3.org/2000/svg" role="img" width="{w:.0}" height="{height:.0}" viewBox="0 0 {w:.0} {height:.0}" data-origin-ns="{}" data-frame-ns="{}"><title>Timeline of session {}</title>"#,
        view.origin.unwrap_or(0),
        view.frame_length,
        escape(&view.info.session_id),
        w = WIDTH * 2.0,
    );
    let row_top = |row: usize| 20.0 + ROW_HEIGHT * row as f64;
    for (person, name) in view.info.participants.iter().enumerate() {
        let top = row_top(person);
        let _ = write!(
            out,
            r#"<g class="person" data-person="{person}"><text x="4" y="{:.1}">{}</text>"#,
            top + 15.0,
            escape(name)
        );
        let colour = PALETTE[person % PALETTE.len()];
        for (class, ranges, opacity) in [
            ("speaking", &view.speaking[person], 0.35),
            ("main-speaker", &view.main_speaker[person], 1.0),
        ] {
            for range in ranges {
                // The frames as data, so the timeline can be read back exactly.
                let _ = write!(
                    out,
                    r#"<rect class="{class}" data-frames="{}-{}" x="{:.2}" y="{:.1}" width="{:.2}" height="{:.1}" fill="{colour}" fill-opacity="{opacity}"/>"#,
                    range.start,
                    range.end,
                    x(range.start),
                    top + 3.0,
                    (x(range.end) - x(range.start)).max(0.5),
                    ROW_HEIGHT - 6.0
                );
            }
        }
        out.push_str("</g>");
    }
    let top = row_top(people);
    let _ = write!(
        out,
        r#"<g class="gaze"><text x="4" y="{:.1}">robot gaze</text>"#,
        top + 15.0
    );
    for (range, target) in &view.gaze {
        let Some(target) = target else { continue };
        let name = view
            .info
            .participants
            .get(*target)
            .map_or("?", String::as_str);
        let _ = write!(
            out,
            r#"<rect x="{:.2}" y="{:.1}" width="{:.2}" height="{:.1}" fill="{}"><title>at {}</title></rect>"#,
            x(range.start),
            top + 3.0,
            (x(range.end) - x(range.start)).max(0.5),
            ROW_HEIGHT - 6.0,
            PALETTE[target % PALETTE.len()],
            escape(name)
        );
    }
    out.push_str("</g>");
    let bottom = row_top(rows);
    for graph in &view.decisions {
        let frame = graph
            .log_time
            .saturating_sub(view.origin.unwrap_or(graph.log_time))
            / view.frame_length.max(1);
        let at = x(frame);
        let _ = write!(
            out,
            r##"<line class="decision" x1="{at:.2}" x2="{at:.2}" y1="14" y2="{bottom:.1}" stroke="#222" stroke-width="1"><title>decision {} at {} s</title></line>"##,
            graph.decision_index,
            number((view.seconds(graph.log_time) * 10.0).round() / 10.0)
        );
    }
    for step in 0..=4 {
        let frame = view.frames * step / 4;
        let seconds = frame as f64 * view.frame_length as f64 / 1e9;
        let anchor = match step {
            0 => "start",
            4 => "end",
            _ => "middle",
        };
        let _ = write!(
            out,
            r#"<text x="{:.1}" y="{:.1}" text-anchor="{anchor}">{} s</text>"#,
            x(frame),
            bottom + 16.0,
            number(seconds.round())
        );
    }
    out.push_str("</svg>");
    out
}

/// Lines of each person's speech share and the group balance at each decision.
fn share_chart(view: &SessionView) -> String {
    let height = 240.0;
    let (left, right, top, bottom) = (56.0, 12.0, 12.0, 30.0);
    let plot_width = WIDTH * 2.0 - left - right;
    let plot_height = height - top - bottom;
    let end = view
        .seconds(view.origin.unwrap_or(0) + view.frames * view.frame_length)
        .max(1e-9);
    let x = |log_time: LogTime| left + plot_width * view.seconds(log_time) / end;
    let y = |value: f64| top + plot_height * (1.0 - value.clamp(0.0, 1.0));
    let mut out = format!(
        r##"<svg xmlns="http://www.w3.org/2000/svg" role="img" width="{w:.0}" height="{height:.0}" viewBox="0 0 {w:.0} {height:.0}"><title>Speech share and balance over time</title>"##,
        w = WIDTH * 2.0
    );
    for value in [0.0, 0.5, 1.0] {
        let _ = write!(
            out,
            r##"<line x1="{left}" x2="{:.1}" y1="{:.1}" y2="{:.1}" stroke="#ddd"/><text x="{:.1}" y="{:.1}" text-anchor="end">{}</text>"##,
            WIDTH * 2.0 - right,
            y(value),
            y(value),
            left - 4.0,
            y(value) + 4.0,
            number(value)
        );
    }
    let mut series: Vec<(String, Vec<(LogTime, f64)>)> = view
        .info
        .participants
        .iter()
        .enumerate()
        .map(|(person, name)| {
            let points = view
                .decisions
                .iter()
                .map(|graph| (graph.log_time, graph.nodes[person].speech_share))
                .collect();
            (format!("speech share {name}"), points)
        })
        .collect();
    series.push((
        "group balance".to_string(),
        view.decisions
            .iter()
            .map(|graph| (graph.log_time, graph.global.group_balance))
            .collect(),
    ));
    let colour = |index: usize| {
        if index < view.info.group_size() {
            PALETTE[index % PALETTE.len()]
        } else {
            "#000000"
        }
    };
    for (index, (name, points)) in series.iter().enumerate() {
        let colour = colour(index);
        let dash = if index < view.info.group_size() {
            ""
        } else {
            r#" stroke-dasharray="4 3""#
        };
        let path: Vec<String> = points
            .iter()
            .map(|&(time, value)| format!("{:.2},{:.2}", x(time), y(value)))
            .collect();
        let _ = write!(
            out,
            r#"<polyline class="series" fill="none" stroke="{colour}" stroke-width="1.5"{dash} points="{}"><title>{}</title></polyline>"#,
            path.join(" "),
            escape(name)
        );
    }
    let _ = write!(
        out,
        r#"<text x="{left}" y="{:.1}">0 s</text><text x="{:.1}" y="{:.1}" text-anchor="end">{} s</text></svg>"#,
        height - 8.0,
        WIDTH * 2.0 - right,
        height - 8.0,
        number(end.round())
    );
    let keys = series
        .iter()
        .enumerate()
        .map(|(index, (name, _))| (name.as_str(), colour(index)));
    out.push_str(&svg::legend(keys));
    out
}

fn addressee(who: Option<Addressee>, info: &SessionInfo) -> String {
    match who {
        Some(Addressee::Participant(node)) => info
            .participants
            .get(node)
            .cloned()
            .unwrap_or_else(|| format!("node {node}")),
        Some(Addressee::Group) => "the group".to_string(),
        None => "-".to_string(),
    }
}

fn action_text(action: Option<LoggedAction>, info: &SessionInfo) -> String {
    match action {
        Some(action) => format!("{} {}", action.what.name(), addressee(action.who, info)),
        None => "none".to_string(),
    }
}

fn decision_table(view: &SessionView, rule: Rule, theta: f64) -> String {
    let mut html = String::from(
        r#"<table class="decisions"><thead><tr><th>#</th><th>time</th><th>reason</th><th>turn frames</th><th>topic</th><th>logged action</th><th>heuristic: who</th><th>heuristic: what</th></tr></thead><tbody>"#,
    );
    for graph in &view.decisions {
        let labels = annotate_graph(rule, graph, theta);
        let what = labels
            .what
            .and_then(|class| crate::dataset::stats::WHAT_CLASSES.get(class as usize))
            .map_or("- (topic question)".to_string(), |name| name.to_string());
        let _ = write!(
            html,
            r#"<tr data-y-who="{}" data-y-what="{}"><td class="n">{}</td><td class="n">{} s</td><td>{}</td><td class="n">{}</td><td class="n">{}</td><td>{}</td><td>{}</td><td>{}</td></tr>"#,
            labels.who,
            labels.what.map_or(String::new(), |what| what.to_string()),
            graph.decision_index,
            number((view.seconds(graph.log_time) * 10.0).round() / 10.0),
            graph.reason.map_or("speech", reason_name),
            graph.turn_frames,
            graph.topic_index,
            escape(&action_text(graph.robot_action, &view.info)),
            escape(&addressee(
                Some(Addressee::Participant(labels.who as usize)),
                &view.info
            )),
            escape(&what),
        );
    }
    html.push_str("</tbody></table>");
    html
}
