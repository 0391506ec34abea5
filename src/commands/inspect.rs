//! `tgm inspect FILE... [--json] [--map MAP.toml]`: describe recordings — session, participants,
//! duration, each channel (topic, schema, count, rate, first/last time, largest gap), decision
//! points, topics, robot actions, then the diagnostics. With `--map`, the recordings are read
//! through the topic map, as `tgm convert --map` reads them.
//!
//! Text goes to stdout; `--json` writes one JSON object per file and line (JSON Lines), so a
//! script can stream it. Exit code: 0 when every file is clean, 3 when any file has a loss or
//! fatal diagnostic, 1 when a file cannot be opened at all or is a ROS recording read without a
//! map (the others are still inspected).
//!
//! A valid MCAP file that is not a TGM recording (no `tgm.session` metadata and no channel of the
//! contract's schemas, e.g. the MCAP conformance files) is described with one line saying so and
//! its generic channel facts. Its missing session and contract messages are fatal diagnostics like
//! any other, so it exits 3: `convert` would leave it out, and a script checking recordings
//! before a conversion must not be told such a file is clean.
//!
//! A file of that kind whose channels a topic map can read (a ROS 2 or ROS 1 bag) is the user's
//! to map: inspect says which of the contract's signals a draft map would find where, which it
//! would not, and exits 1, since nothing in the file can be converted as it is. `--suggest-map`
//! prints that draft map, with every topic, type and field listed, to edit.

use super::Versioned;
use anyhow::{Context, Result};
use serde::Serialize;
use std::collections::BTreeMap;
use std::io::{BufWriter, Write};
use std::path::PathBuf;
use std::sync::Arc;
use tgm::model::{ActionKind, Addressee, Event, EventKind, LogTime, SessionInfo};
use tgm::record::diagnostics::{escape, DiagnosticSummary};
use tgm::record::rosbag2;
use tgm::record::suggest::{Candidate, Draft};
use tgm::record::topic_map::{channel_definitions, mapped_encodings, tf_links, TopicMap};
use tgm::record::{ChannelStats, DiagnosticKind, Recording, ReplayStats, Severity};
use tgm::status::Outcome;

/// The `format` of each `--json` line.
const FORMAT: &str = "tgm-inspect/1";

/// Topic questions listed per file; a file with more gets a count of the rest.
const MAX_LISTED_TOPICS: usize = 1000;

pub const AFTER_HELP: &str = concat!(
    "Examples:
  tgm inspect tgm-demo-recordings/dyad.mcap     # one of the demo's sessions (run `tgm convert`)
  tgm inspect recordings/*.mcap --json | jq .diagnostics
  tgm inspect bag.mcap --suggest-map > rig.toml   # draft a topic map for a ROS recording
  tgm inspect bag.mcap --map rig.toml              # a ROS recording through a topic map

",
    exit_codes!()
);

#[derive(clap::Args)]
pub struct Args {
    /// MCAP recordings to describe (a rosbag2 bag folder: its MCAP file).
    #[arg(required = true)]
    files: Vec<PathBuf>,
    /// One JSON object per file, one per line (JSON Lines), instead of text.
    #[arg(long)]
    json: bool,
    /// Read the recordings through a topic map (TOML), as `tgm convert --map` does; a map that
    /// does not fit a file is an error before anything is described.
    #[arg(long, value_name = "MAP.toml")]
    map: Option<PathBuf>,
    /// Print a draft topic map (TOML) for the recordings' topics instead of describing them:
    /// every topic, type and field, and a table for each signal it finds a candidate for.
    #[arg(long, conflicts_with_all = ["json", "map"])]
    suggest_map: bool,
}

pub fn run(args: Args) -> Result<Outcome> {
    // A rosbag2 bag (a folder with metadata.yaml) is its MCAP file; a bag that is not one MCAP
    // file cannot be opened, as a file that is not there cannot.
    let files: Vec<Result<PathBuf, String>> = args
        .files
        .iter()
        .map(|path| match rosbag2::is_bag(path) {
            true => rosbag2::recording_of(path),
            false => Ok(path.clone()),
        })
        .collect();
    if args.suggest_map {
        let files = files
            .into_iter()
            .collect::<Result<Vec<PathBuf>, String>>()
            .map_err(anyhow::Error::msg)?;
        return suggest_map(&files);
    }
    let stdout = std::io::stdout();
    let mut out = BufWriter::new(stdout.lock());
    let mut outcome = Outcome::Clean;
    let mut unopened = Vec::new();
    let mut unmapped = Vec::new();
    let mut decision_points = 0;
    let map = match &args.map {
        Some(path) => {
            let map = TopicMap::read(path)?;
            // A file that cannot be read is reported as such below, not as a map problem.
            for file in files.iter().flatten().filter(|file| file.is_file()) {
                map.check(file)?;
            }
            Some(Arc::new(map))
        }
        None => None,
    };
    for (given, file) in args.files.iter().zip(&files) {
        let path = file.as_ref().unwrap_or(given);
        let opened = match (file, &map) {
            (Err(problem), _) => Err(std::io::Error::other(problem.clone())),
            (Ok(_), Some(map)) => Recording::open_mapped(path, Arc::clone(map)),
            (Ok(_), None) => Recording::open(path),
        };
        match opened {
            Ok(mut recording) => {
                let mut report = FileReport::of(&mut recording);
                decision_points += report.decision_points;
                if map.is_none() && !report.tgm && !has(&report, DiagnosticKind::NotMcap) {
                    report.map_advice = MapAdvice::of(path);
                }
                if let Some(advice) = &report.map_advice {
                    unmapped.push(advice.error(path));
                }
                outcome = outcome.and(report.outcome);
                if args.json {
                    serde_json::to_writer(&mut out, &Versioned::new(FORMAT, &report))?;
                    writeln!(out)?;
                } else {
                    write_text(&mut out, &report)?;
                }
            }
            Err(error) => {
                let message = format!("cannot open {}: {error}", super::shown(path));
                if args.json {
                    let failed = serde_json::json!({
                        "format": FORMAT,
                        "file": path.display().to_string(),
                        "error": message,
                    });
                    serde_json::to_writer(&mut out, &failed)?;
                    writeln!(out)?;
                } else {
                    writeln!(out, "{}: {message}\n", super::shown(path))?;
                }
                unopened.push(message);
            }
        }
        out.flush()?;
    }
    // Said only when it explains something: a map without a [decision_point] table is right for
    // recordings that carry tgm.DecisionPoint messages (as `tgm simulate --raw-audio` writes them).
    if decision_points == 0 {
        if let Some(note) = map.as_deref().and_then(TopicMap::without_decision_points) {
            tracing::warn!("{note}");
        }
    }
    let mut failures = Vec::new();
    if !unopened.is_empty() {
        failures.push(format!(
            "{} of {} files could not be opened: {}",
            unopened.len(),
            args.files.len(),
            unopened.join("; ")
        ));
    }
    failures.extend(unmapped);
    if !failures.is_empty() {
        anyhow::bail!("{}", failures.join("\n"));
    }
    Ok(outcome)
}

/// `--suggest-map`: one draft for every file's topics (the recordings of one rig).
fn suggest_map(files: &[PathBuf]) -> Result<Outcome> {
    let mut channels = Vec::new();
    let mut links = Vec::new();
    for file in files {
        let reading = || format!("cannot read {}", super::shown(file));
        channels.extend(channel_definitions(file).with_context(reading)?);
        links.extend(tf_links(file).with_context(reading)?);
    }
    let names: Vec<String> = files.iter().map(|file| super::shown(file)).collect();
    let names = names.join(", ");
    let draft = Draft::of(&channels).with_tf(&links);
    if !draft.has_readable_topics() {
        anyhow::bail!(
            "{names}: no channel is in an encoding a topic map reads ({}), so there is nothing to \
             draft a map for (recordings of the contract's tgm.* schemas need none)",
            mapped_encodings()
        );
    }
    let mut out = std::io::stdout().lock();
    out.write_all(draft.to_toml(&names, env!("CARGO_PKG_VERSION")).as_bytes())?;
    out.flush()?;
    Ok(Outcome::Clean)
}

/// What inspect says of a recording a topic map can read, inspected without one.
#[derive(Serialize)]
struct MapAdvice {
    /// The encoding pairs of its channels that a map reads (`ros2msg/cdr`).
    encodings: Vec<String>,
    /// The signals a draft map finds a candidate for.
    found: Vec<Candidate>,
    /// The signals it does not.
    missing: Vec<&'static str>,
    /// The built-in maps whose required topics the file has.
    #[serde(skip)]
    presets: Vec<&'static str>,
}

impl MapAdvice {
    /// `None` when no channel of the file is one a map reads.
    fn of(path: &std::path::Path) -> Option<MapAdvice> {
        let draft = Draft::of(&channel_definitions(path).ok()?);
        // The tf frames only when no topic gave heads: that is a pass over the file.
        let draft = match draft.found.iter().any(|found| found.signal == "head_pose") {
            true => draft,
            false => draft.with_tf(&tf_links(path).unwrap_or_default()),
        };
        draft.has_readable_topics().then_some(MapAdvice {
            encodings: draft.encodings,
            found: draft.found,
            missing: draft.missing,
            presets: draft.presets,
        })
    }

    /// The error that makes the exit code 1.
    fn error(&self, path: &std::path::Path) -> String {
        let file = super::shown(path);
        let found: Vec<&str> = self.found.iter().map(|found| found.signal).collect();
        let list = |names: &[&str]| {
            if names.is_empty() {
                "none".to_string()
            } else {
                names.join(", ")
            }
        };
        let presets = tgm::record::suggest::preset_hint(&self.presets);
        format!(
            "{file}: a recording in {} without the contract's schemas, inspected without a topic \
             map: nothing in it can be converted as it is. `tgm inspect {file} --suggest-map > \
             rig.toml` drafts a map (with candidates for {}; none for {}); edit it, then pass \
             --map rig.toml to inspect and convert{presets}",
            self.encodings.join(", "),
            list(&found),
            list(&self.missing)
        )
    }
}

/// Everything `inspect` says about one file.
#[derive(Serialize)]
struct FileReport {
    file: String,
    /// Whether this is a TGM recording at all (session metadata or contract channels).
    tgm: bool,
    session: Option<SessionInfo>,
    /// First and last log time (ns) of the session's events, or of any message when none was used.
    start_log_time: Option<LogTime>,
    end_log_time: Option<LogTime>,
    duration_s: Option<f64>,
    messages_read: u64,
    messages_used: u64,
    channels: Vec<ChannelReport>,
    decision_points: u64,
    decision_reasons: BTreeMap<String, u64>,
    topics: Vec<TopicReport>,
    topics_not_listed: u64,
    robot_actions: u64,
    robot_actions_by_kind: BTreeMap<&'static str, u64>,
    robot_actions_to_group: u64,
    diagnostics: Vec<DiagnosticSummary>,
    #[serde(serialize_with = "outcome_name")]
    outcome: Outcome,
    /// For a recording a topic map can read, inspected without one: what a map would find.
    map_advice: Option<MapAdvice>,
}

#[derive(Serialize)]
struct ChannelReport {
    channel_id: u16,
    topic: String,
    schema: Option<String>,
    message_encoding: String,
    contract: bool,
    messages: u64,
    used: u64,
    rate_hz: Option<f64>,
    first_log_time: Option<LogTime>,
    last_log_time: Option<LogTime>,
    largest_gap_s: Option<f64>,
    largest_gap_after_log_time: Option<LogTime>,
}

#[derive(Serialize)]
struct TopicReport {
    index: i64,
    question: String,
    log_time: LogTime,
}

fn outcome_name<S: serde::Serializer>(outcome: &Outcome, serializer: S) -> Result<S::Ok, S::Error> {
    serializer.serialize_str(match outcome {
        Outcome::Clean => "clean",
        Outcome::DataLoss => "data_loss",
    })
}

/// What the events of one replay add up to.
#[derive(Default)]
struct EventTally {
    decision_points: u64,
    decision_reasons: BTreeMap<String, u64>,
    topics: Vec<TopicReport>,
    topics_not_listed: u64,
    robot_actions: u64,
    robot_actions_by_kind: BTreeMap<&'static str, u64>,
    robot_actions_to_group: u64,
}

impl EventTally {
    fn new() -> EventTally {
        EventTally {
            robot_actions_by_kind: ActionKind::ALL
                .iter()
                .map(|kind| (kind.name(), 0))
                .collect(),
            ..EventTally::default()
        }
    }

    fn add(&mut self, event: Event) {
        match event.kind {
            EventKind::DecisionPoint { reason } => {
                self.decision_points += 1;
                let name = serde_json::to_value(reason)
                    .ok()
                    .and_then(|value| value.as_str().map(str::to_owned))
                    .unwrap_or_default();
                *self.decision_reasons.entry(name).or_default() += 1;
            }
            EventKind::Topic { index, question } => {
                if self.topics.len() < MAX_LISTED_TOPICS {
                    self.topics.push(TopicReport {
                        index,
                        question,
                        log_time: event.log_time,
                    });
                } else {
                    self.topics_not_listed += 1;
                }
            }
            EventKind::RobotAction(action) => {
                self.robot_actions += 1;
                *self
                    .robot_actions_by_kind
                    .entry(action.what.name())
                    .or_default() += 1;
                if action.who == Addressee::Group {
                    self.robot_actions_to_group += 1;
                }
            }
            EventKind::Audio(_) | EventKind::HeadPoses(_) | EventKind::RobotGaze { .. } => {}
        }
    }
}

impl FileReport {
    fn of(recording: &mut Recording) -> FileReport {
        let mut tally = EventTally::new();
        let stats = recording.replay(|event| tally.add(event));
        let diagnostics = recording.diagnostics();
        let session = recording.session().cloned();
        let tgm = session.is_some()
            || diagnostics.count(DiagnosticKind::BadRoster) > 0
            || stats.channels.iter().any(|channel| channel.contract);
        let outcome = if diagnostics.worst() >= Some(Severity::Loss) {
            Outcome::DataLoss
        } else {
            Outcome::Clean
        };
        let (start_log_time, end_log_time) = time_span(&stats);
        FileReport {
            file: recording.path().display().to_string(),
            tgm,
            session,
            start_log_time,
            end_log_time,
            duration_s: start_log_time
                .zip(end_log_time)
                .map(|(start, end)| seconds(end - start)),
            messages_read: stats.messages_read,
            messages_used: stats.messages_used,
            channels: stats.channels.iter().map(channel_report).collect(),
            decision_points: tally.decision_points,
            decision_reasons: tally.decision_reasons,
            topics: tally.topics,
            topics_not_listed: tally.topics_not_listed,
            robot_actions: tally.robot_actions,
            robot_actions_by_kind: tally.robot_actions_by_kind,
            robot_actions_to_group: tally.robot_actions_to_group,
            diagnostics: diagnostics.summaries().cloned().collect(),
            outcome,
            map_advice: None,
        }
    }
}

fn time_span(stats: &ReplayStats) -> (Option<LogTime>, Option<LogTime>) {
    if stats.first_event_time.is_some() {
        return (stats.first_event_time, stats.last_event_time);
    }
    let last = stats.channels.iter().filter_map(|c| c.last_log_time).max();
    (stats.start_log_time(), last)
}

fn channel_report(channel: &ChannelStats) -> ChannelReport {
    ChannelReport {
        channel_id: channel.channel_id,
        topic: channel.topic.clone(),
        schema: channel.schema_name.clone(),
        message_encoding: channel.message_encoding.clone(),
        contract: channel.contract,
        messages: channel.messages,
        used: channel.used,
        rate_hz: channel.rate_hz(),
        first_log_time: channel.first_log_time,
        last_log_time: channel.last_log_time,
        largest_gap_s: channel.largest_gap.map(|gap| seconds(gap.length_ns)),
        largest_gap_after_log_time: channel.largest_gap.map(|gap| gap.after_log_time),
    }
}

fn seconds(nanoseconds: u64) -> f64 {
    nanoseconds as f64 * 1e-9
}

/// Seconds after the report's start, for times printed next to each other.
fn relative(report: &FileReport, log_time: LogTime) -> String {
    match report.start_log_time {
        Some(start) if log_time >= start => format!("{:.3} s", seconds(log_time - start)),
        Some(start) => format!("-{:.3} s", seconds(start - log_time)),
        None => format!("{log_time} ns"),
    }
}

fn write_text(out: &mut impl Write, report: &FileReport) -> std::io::Result<()> {
    let file = escape(&report.file);
    match (&report.session, report.tgm) {
        (Some(session), _) => {
            let mut extra = Vec::new();
            if let Some(task) = &session.task {
                extra.push(format!("task {}", escape(task)));
            }
            if let Some(site) = &session.site {
                extra.push(format!("site {}", escape(site)));
            }
            let extra = parenthesized(&extra);
            writeln!(
                out,
                "{}: TGM session {}{extra}",
                file,
                escape(&session.session_id)
            )?;
            writeln!(
                out,
                "  participants     {}: {}",
                session.group_size(),
                escape(&session.participants.join(", "))
            )?;
        }
        (None, true) => writeln!(
            out,
            "{}: TGM recording without usable session facts (see the diagnostics)",
            file
        )?,
        (None, false) if has(report, DiagnosticKind::NotMcap) => writeln!(
            out,
            "{}: not an MCAP file ({})",
            file,
            escape(&first_detail(report, DiagnosticKind::NotMcap))
        )?,
        (None, false) => match &report.map_advice {
            Some(advice) => writeln!(
                out,
                "{}: a recording in {} without the contract's schemas: it is read through a topic \
                 map (--map MAP.toml); channel facts follow",
                file,
                advice.encodings.join(", ")
            )?,
            None => writeln!(
                out,
                "{}: not a TGM recording (no tgm.session metadata and no channel with a schema \
                 of the contract); generic channel facts follow",
                file
            )?,
        },
    }
    if let (Some(start), Some(end), Some(duration)) = (
        report.start_log_time,
        report.end_log_time,
        report.duration_s,
    ) {
        writeln!(
            out,
            "  duration         {duration:.3} s (log time {start} to {end}; times below are \
             relative to the start)"
        )?;
    }
    writeln!(
        out,
        "  messages         {} read, {} used",
        report.messages_read, report.messages_used
    )?;
    write_channels(out, report)?;
    match (&report.session, report.tgm) {
        (Some(_), _) => write_decisions(out, report)?,
        (None, true) => writeln!(
            out,
            "  decision points, topics, robot actions: not decoded without usable session facts"
        )?,
        (None, false) => {}
    }
    if let Some(advice) = &report.map_advice {
        write_advice(out, &file, advice)?;
    }
    write_diagnostics(out, report)?;
    writeln!(out)
}

fn write_channels(out: &mut impl Write, report: &FileReport) -> std::io::Result<()> {
    if report.channels.is_empty() {
        return writeln!(out, "  channels         none");
    }
    writeln!(out, "  channels         {}", report.channels.len())?;
    let topic_width = report
        .channels
        .iter()
        .map(|c| escape(&c.topic).chars().count())
        .max()
        .unwrap_or(0);
    let schema_name = |c: &ChannelReport| {
        c.schema.as_deref().map_or_else(
            || "(no schema)".to_owned(),
            |name| escape(name).into_owned(),
        )
    };
    let schema_width = report
        .channels
        .iter()
        .map(|c| schema_name(c).chars().count())
        .max()
        .unwrap_or(0);
    for channel in &report.channels {
        let rate = channel.rate_hz.map_or("-".to_owned(), |rate| {
            if rate < 1.0 {
                format!("{rate:.3} Hz")
            } else {
                format!("{rate:.1} Hz")
            }
        });
        let span = match (channel.first_log_time, channel.last_log_time) {
            (Some(first), Some(last)) => {
                format!("{} to {}", relative(report, first), relative(report, last))
            }
            _ => "no messages".to_owned(),
        };
        let gap = match (channel.largest_gap_s, channel.largest_gap_after_log_time) {
            (Some(gap), Some(after)) => {
                format!("largest gap {gap:.3} s after {}", relative(report, after))
            }
            _ => "no gap".to_owned(),
        };
        let used = if channel.contract {
            format!(" ({} used)", channel.used)
        } else {
            String::new()
        };
        writeln!(
            out,
            "    {:topic_width$}  {:schema_width$}  {:>8} msgs{used}  {rate:>9}  {span}  {gap}",
            escape(&channel.topic),
            schema_name(channel),
            channel.messages,
        )?;
    }
    Ok(())
}

/// ` (a, b)` after a heading, or nothing when there is nothing to list.
fn parenthesized(items: &[String]) -> String {
    if items.is_empty() {
        String::new()
    } else {
        format!(" ({})", items.join(", "))
    }
}

fn write_decisions(out: &mut impl Write, report: &FileReport) -> std::io::Result<()> {
    let reasons: Vec<String> = report
        .decision_reasons
        .iter()
        .map(|(reason, count)| format!("{reason} {count}"))
        .collect();
    let reasons = parenthesized(&reasons);
    writeln!(
        out,
        "  decision points  {}{reasons}",
        report.decision_points
    )?;
    let listed = report.topics.len() as u64;
    writeln!(
        out,
        "  topics           {}",
        listed + report.topics_not_listed
    )?;
    for topic in &report.topics {
        writeln!(
            out,
            "    #{} at {}: {}",
            topic.index,
            relative(report, topic.log_time),
            escape(&topic.question)
        )?;
    }
    if report.topics_not_listed > 0 {
        writeln!(out, "    … and {} more", report.topics_not_listed)?;
    }
    let kinds: Vec<String> = report
        .robot_actions_by_kind
        .iter()
        .map(|(kind, count)| format!("{kind} {count}"))
        .collect();
    writeln!(
        out,
        "  robot actions    {}: {} ({} to the group)",
        report.robot_actions,
        kinds.join(", "),
        report.robot_actions_to_group
    )
}

fn write_diagnostics(out: &mut impl Write, report: &FileReport) -> std::io::Result<()> {
    if report.diagnostics.is_empty() {
        return writeln!(out, "  diagnostics      none");
    }
    writeln!(out, "  diagnostics      {}", report.diagnostics.len())?;
    for summary in &report.diagnostics {
        let severity = summary.severity.name();
        let first = &summary.first;
        let topic = first.topic.as_deref().unwrap_or("-");
        let time = first
            .log_time
            .map_or("-".to_owned(), |t| format!("{t} ({})", relative(report, t)));
        writeln!(
            out,
            "    {} ({severity}) x{}; first: file {}, topic {}, log time {time}: {}",
            summary.kind,
            summary.count,
            escape(&first.file),
            escape(topic),
            escape(&first.detail)
        )?;
    }
    Ok(())
}

fn write_advice(out: &mut impl Write, file: &str, advice: &MapAdvice) -> std::io::Result<()> {
    writeln!(
        out,
        "  topic map        none given; a draft (tgm inspect {file} --suggest-map) would map"
    )?;
    for found in &advice.found {
        writeln!(
            out,
            "    {:14} {} {} ({})",
            found.signal,
            escape(&found.topic),
            escape(&found.field),
            escape(&found.schema)
        )?;
    }
    if !advice.missing.is_empty() {
        writeln!(
            out,
            "    {:14} {}: no topic or field looks like one; the map names the rig's own",
            "missing",
            advice.missing.join(", ")
        )?;
    }
    Ok(())
}

fn has(report: &FileReport, kind: DiagnosticKind) -> bool {
    report.diagnostics.iter().any(|s| s.kind == kind)
}

fn first_detail(report: &FileReport, kind: DiagnosticKind) -> String {
    report
        .diagnostics
        .iter()
        .find(|s| s.kind == kind)
        .map(|s| s.first.detail.clone())
        .unwrap_or_default()
}
