//! `tgm replay FILE`: a recording replayed through the streaming session state, one line per
//! decision the moment it is known (its features and the heuristic's label), and a line with the
//! robot's logged action once that is known. With `--follow` the file may still be being written
//! (or come on stdin, `-`): it is read as it grows, in log-time order by the stream watermark,
//! and ends once it has not grown for `--idle-timeout`. The line format is `tgm-replay/1`
//! (README: JSON outputs).

use super::arguments::{self, open_recording, ReplayArgs};
use anyhow::{bail, Context, Result};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use tgm::annotate::{annotate_graph, PitchMean, Rule};
use tgm::dataset::tables::{reason_name, ROBOT_WHO_GROUP};
use tgm::features::{DecisionGraph, LoggedAction};
use tgm::model::{Addressee, Event, LogTime, SessionInfo};
use tgm::record::diagnostics::{escape, DiagnosticSummary};
use tgm::record::live::{Follow, StdinSpool};
use tgm::record::order::Sink;
use tgm::record::{Recording, Severity};
use tgm::session::{SessionOutput, SessionState};
use tgm::status::Outcome;

/// `--idle-timeout`, in seconds: at least one poll of the file (10 ms), at most a day.
const IDLE_SECONDS: (f64, f64) = (0.01, 86_400.0);

fn idle_seconds(text: &str) -> Result<f64, String> {
    let value = arguments::finite(text)?;
    let (low, high) = IDLE_SECONDS;
    if (low..=high).contains(&value) {
        Ok(value)
    } else {
        Err(format!("must be from {low} to {high} s, not {text}"))
    }
}

/// The line format's version: goes up whenever a field changes meaning or goes away.
const FORMAT: &str = "tgm-replay/1";

pub const AFTER_HELP: &str = concat!(
    "Examples:
  tgm replay fixtures/triad.mcap --json           # every decision, as fast as it reads
  tgm replay session.mcap --speed 1               # in real time, as a robot would see it
  tgm replay growing.mcap --follow --json         # a recording still being written
  rig-recorder | tgm replay - --json              # a stream on stdin (followed until it ends)

",
    exit_codes!()
);

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Speed {
    /// As fast as the recording can be read.
    Max,
    /// Each event no earlier than its log time after the first event's: real time.
    #[value(name = "1")]
    RealTime,
}

#[derive(clap::Args)]
pub struct Args {
    /// The recording (.mcap); `-` reads a stream on stdin (and implies --follow).
    file: PathBuf,
    /// The file may still be being written: wait at its end for more, until it has not grown
    /// for --idle-timeout (a file that ends with its footer ends at once). Not with --map: a map
    /// is checked against a file's channels before any work, which a file still being written
    /// does not have yet.
    #[arg(long, conflicts_with = "map")]
    follow: bool,
    /// Replay speed: `max`, or `1` (real time).
    #[arg(long, value_enum, default_value = "max")]
    speed: Speed,
    /// Print JSON Lines (`tgm-replay/1`) instead of text.
    #[arg(long)]
    json: bool,
    /// With --follow: seconds without growth after which the file counts as finished, 0.01 to
    /// 86400.
    #[arg(long, default_value_t = 10.0, value_name = "SECONDS", value_parser = idle_seconds)]
    idle_timeout: f64,
    /// With --follow: seconds of log time a topic (or a participant's audio) may fall silent
    /// and still be waited for before later events go on, 0 to 60. Longer tolerates writers
    /// that lag behind each other; each decision may wait that long for a topic that just spoke.
    #[arg(long, default_value_t = 0.1, value_name = "SECONDS", value_parser = arguments::seconds)]
    stream_timeout: f64,
    /// The topic map and the pipeline's options, as `tgm convert` has them (`--pitch-threshold`
    /// by default: the running mean of `pitch_mean` over the node rows so far, which at the end
    /// is the theta `tgm convert` takes for this file).
    #[command(flatten)]
    replay: ReplayArgs,
}

pub fn run(args: Args) -> Result<Outcome> {
    let stdin = args.file.as_os_str() == "-";
    let spool = if stdin {
        Some(StdinSpool::start().context("spooling stdin")?)
    } else {
        None
    };
    let path = spool
        .as_ref()
        .map_or(args.file.clone(), |spool| spool.path().to_path_buf());
    let shown = if stdin {
        "stdin".to_owned()
    } else {
        super::shown(&args.file)
    };
    let map = args.replay.read_map()?;
    // A file that already ends with its footer is finished: read as one, by its index, as
    // `tgm convert` reads it, not by the stream watermark a file being written needs (which
    // takes a writer's lagging channel for one out of order).
    let finished = args.follow && !stdin && ends_with_footer(&path);
    let mut recording = if (args.follow || stdin) && !finished {
        if map.is_some() {
            // A map is checked against the file's channels before any work, which a file still
            // being written does not have yet.
            bail!("--map is not read with --follow or stdin yet: replay the finished file");
        }
        let follow = Follow {
            idle: Duration::from_secs_f64(args.idle_timeout),
            stream_idle_ns: (args.stream_timeout * 1e9).round() as u64,
            closed: spool.as_ref().map(StdinSpool::closed),
        };
        let name = if stdin {
            "stdin".to_owned()
        } else {
            path.display().to_string()
        };
        Recording::open_live(&path, &name, follow).with_context(|| format!("opening {shown}"))?
    } else {
        open_recording(&path, map.as_ref())?.1
    };
    let pipeline = &args.replay.pipeline;
    let config = pipeline.config();
    let mut replayer = Replayer {
        state: recording
            .session()
            .map(|info| SessionState::new(info.group_size(), &config)),
        outputs: Vec::new(),
        printer: Printer {
            json: args.json,
            session: recording.session().cloned(),
            rule: args.replay.labels.rule,
            given_theta: args.replay.labels.pitch_threshold,
            pitch_mean: PitchMean::default(),
            latest: None,
            start: None,
            decisions: 0,
        },
        pacing: (args.speed == Speed::RealTime)
            .then(|| Pacing::new(Duration::from_secs_f64(args.stream_timeout))),
    };
    replayer.printer.session_line(&shown);
    let stats = recording.replay_to(&mut replayer);
    if let Some(state) = replayer.state.take() {
        state.finish(&mut replayer.outputs);
        replayer.print_outputs();
    }
    let diagnostics = recording.diagnostics();
    for summary in diagnostics.summaries() {
        tracing::warn!("{}", summary.display_from(stats.start_log_time()));
    }
    let outcome = if diagnostics.worst() >= Some(Severity::Loss) {
        Outcome::DataLoss
    } else {
        Outcome::Clean
    };
    let printer = &replayer.printer;
    if args.json {
        print_line(&EndLine {
            format: FORMAT,
            kind: "end",
            decisions: printer.decisions,
            messages_read: stats.messages_read,
            messages_used: stats.messages_used,
            theta: printer.theta_shown(),
            outcome: if outcome == Outcome::Clean {
                "clean"
            } else {
                "data_loss"
            },
            diagnostics: diagnostics.summaries().collect(),
        });
    } else {
        println!(
            "{shown}: {} decisions, {} of {} messages used, {}",
            printer.decisions,
            stats.messages_used,
            stats.messages_read,
            if outcome == Outcome::Clean {
                "clean"
            } else {
                "data loss (see the diagnostics)"
            }
        );
    }
    Ok(outcome)
}

/// Whether the regular file at `path` ends with a footer record and the closing magic, as only a
/// finished MCAP file does (a file just created holds its leading magic alone).
fn ends_with_footer(path: &Path) -> bool {
    use std::io::{Read, Seek, SeekFrom};
    // The footer: opcode 0x02, its length (20), summary start, summary offset start, CRC.
    const TAIL: usize = 1 + 8 + 20 + 8;
    if !std::fs::metadata(path).is_ok_and(|metadata| metadata.is_file()) {
        return false;
    }
    let Ok(mut file) = std::fs::File::open(path) else {
        return false;
    };
    let mut tail = [0u8; TAIL];
    let read =
        file.seek(SeekFrom::End(-(TAIL as i64))).is_ok() && file.read_exact(&mut tail).is_ok();
    read && tail[0] == 0x02 && tail[1..9] == 20u64.to_le_bytes() && tail[TAIL - 8..] == *mcap::MAGIC
}

/// Holds each event back until its log time has come, counted from the first event's log time
/// at its arrival: a recording read faster than real time (a finished file, a backlog) plays in
/// real time. The first event may itself come late, held back by the reorder buffer until every
/// stream has started (at most `--stream-timeout`), and the events of a recording followed as it
/// is written then come early by as much: the start is moved earlier by what they show, but
/// never by more than that timeout, or a file read at full speed would never be held back.
struct Pacing {
    /// The first event's log time, the instant its log time came at the latest, and the earliest
    /// that instant may be.
    anchor: Option<(LogTime, Instant, Instant)>,
    /// How much earlier than the first event's arrival the start may be.
    slack: Duration,
}

impl Pacing {
    fn new(slack: Duration) -> Pacing {
        Pacing {
            anchor: None,
            slack,
        }
    }

    fn wait_for(&mut self, log_time: LogTime) {
        let now = Instant::now();
        let due = self.due(log_time, now);
        if due > now {
            std::thread::sleep(due - now);
        }
    }

    /// When the event of `log_time`, arriving `now`, is due.
    fn due(&mut self, log_time: LogTime, now: Instant) -> Instant {
        let earliest = now.checked_sub(self.slack).unwrap_or(now);
        let (first, start, earliest) = *self.anchor.get_or_insert((log_time, now, earliest));
        let offset = Duration::from_nanos(log_time.saturating_sub(first));
        let start = match now.checked_sub(offset) {
            Some(implied) if implied < start => implied.max(earliest),
            _ => start,
        };
        self.anchor = Some((first, start, earliest));
        start + offset
    }
}

/// The replay's sink: events into the session state, what it hands out to the printer.
struct Replayer {
    /// `None` without usable session facts (nothing is decoded then).
    state: Option<SessionState>,
    outputs: Vec<SessionOutput>,
    printer: Printer,
    pacing: Option<Pacing>,
}

impl Replayer {
    fn print_outputs(&mut self) {
        for output in self.outputs.drain(..) {
            self.printer.output(output);
        }
    }
}

impl Sink for &mut Replayer {
    fn event(&mut self, event: Event) {
        if let Some(pacing) = &mut self.pacing {
            pacing.wait_for(event.log_time);
        }
        self.printer.start.get_or_insert(event.log_time);
        if let Some(state) = &mut self.state {
            state.push(&event, &mut self.outputs);
        }
        self.print_outputs();
    }

    fn clock(&mut self, now: LogTime) {
        if let Some(state) = &mut self.state {
            state.advance(now, &mut self.outputs);
        }
        self.print_outputs();
    }
}

/// Writes the lines.
struct Printer {
    json: bool,
    session: Option<SessionInfo>,
    rule: Rule,
    given_theta: Option<f64>,
    /// Over the node rows of the decisions so far, in order (as the dataset's theta is taken).
    pitch_mean: PitchMean,
    /// The latest decision and the theta it was labelled with, until its action is known.
    latest: Option<(DecisionGraph, f64)>,
    /// Log time of the first event, for times in seconds.
    start: Option<LogTime>,
    decisions: u64,
}

impl Printer {
    /// The theta labels are taken with now: the given one, else the running mean (+inf, so no
    /// pitch is high, before any voiced node row, as for a dataset without one).
    fn theta(&self) -> f64 {
        self.given_theta
            .unwrap_or_else(|| self.pitch_mean.value().unwrap_or(f64::INFINITY))
    }

    /// JSON has no infinity: no theta yet is null.
    fn theta_shown(&self) -> Option<f64> {
        Some(self.theta()).filter(|theta| theta.is_finite())
    }

    fn participant(&self, node: u32) -> String {
        self.session
            .as_ref()
            .and_then(|info| info.participants.get(node as usize))
            .map_or_else(|| format!("node {node}"), |id| escape(id).into_owned())
    }

    fn seconds(&self, log_time: LogTime) -> f64 {
        log_time.saturating_sub(self.start.unwrap_or(log_time)) as f64 / 1e9
    }

    fn session_line(&self, shown: &str) {
        if self.json {
            print_line(&SessionLine {
                format: FORMAT,
                kind: "session",
                file: shown,
                session_id: self.session.as_ref().map(|info| info.session_id.as_str()),
                participants: self.session.as_ref().map(|info| &info.participants[..]),
                rule: self.rule.id(),
                theta_source: if self.given_theta.is_some() {
                    "given"
                } else {
                    "running_mean"
                },
            });
        } else if let Some(info) = &self.session {
            println!(
                "{shown}: session {}, {} people ({})",
                escape(&info.session_id),
                info.group_size(),
                escape(&info.participants.join(", "))
            );
        }
    }

    fn output(&mut self, output: SessionOutput) {
        match output {
            SessionOutput::Decision(graph) => self.decision(graph),
            SessionOutput::Action {
                decision_index,
                action,
            } => self.action(decision_index, action),
            // Only a state made `with_frames` hands out frames; the replay's is not.
            SessionOutput::Frame(_) => {}
        }
    }

    fn decision(&mut self, graph: DecisionGraph) {
        self.decisions += 1;
        self.pitch_mean
            .extend(graph.nodes.iter().map(|node| node.pitch_mean));
        let theta = self.theta();
        let labels = annotate_graph(self.rule, &graph, theta);
        if self.json {
            let participants = self.session.as_ref().map(|info| &info.participants);
            let nodes = graph
                .nodes
                .iter()
                .enumerate()
                .map(|(index, node)| NodeLine {
                    participant_id: participants
                        .and_then(|ids| ids.get(index))
                        .map(String::as_str),
                    balance: node.balance,
                    speech_share: node.speech_share,
                    turn_speaking: node.turn_speaking,
                    turn_gazed: node.turn_gazed,
                    gazed_now: node.gazed_now,
                    energy_mean: node.energy_mean,
                    energy_std: node.energy_std,
                    energy_min: node.energy_min,
                    energy_max: node.energy_max,
                    pitch_mean: node.pitch_mean,
                    pitch_std: node.pitch_std,
                    pitch_min: node.pitch_min,
                    pitch_max: node.pitch_max,
                    unevenness: node.unevenness,
                })
                .collect();
            let edges = graph
                .edges
                .iter()
                .map(|edge| EdgeLine {
                    source: edge.source,
                    target: edge.target,
                    facing_mean: edge.facing_mean,
                    facing_std: edge.facing_std,
                    facing_min: edge.facing_min,
                    facing_max: edge.facing_max,
                    distance: edge.distance,
                })
                .collect();
            print_line(&DecisionLine {
                format: FORMAT,
                kind: "decision",
                decision_index: graph.decision_index,
                log_time: graph.log_time,
                reason: graph.reason.map(reason_name),
                turn_frames: graph.turn_frames,
                topic_index: graph.topic_index,
                nodes,
                edges,
                global: GlobalLine {
                    gaze_change_share: graph.global.gaze_change_share,
                    group_balance: graph.global.group_balance,
                    group_unevenness: graph.global.group_unevenness,
                },
                heuristic: Heuristic {
                    who: labels.who,
                    what: labels.what,
                    theta: self.theta_shown(),
                },
            });
        } else {
            println!(
                "decision {} at {:.3} s: {} {} (heuristic)",
                graph.decision_index,
                self.seconds(graph.log_time),
                what_name(labels.what),
                self.participant(labels.who)
            );
        }
        self.latest = Some((graph, theta));
    }

    fn action(&mut self, decision_index: u32, action: Option<LoggedAction>) {
        // The state hands out the action of its latest decision, after it.
        let Some((mut graph, theta)) = self.latest.take() else {
            return;
        };
        graph.robot_action = action;
        let labels = annotate_graph(self.rule, &graph, theta);
        let robot_who = action.and_then(|action| action.who).map(|who| match who {
            Addressee::Participant(node) => node as i32,
            Addressee::Group => ROBOT_WHO_GROUP,
        });
        if self.json {
            print_line(&ActionLine {
                format: FORMAT,
                kind: "action",
                decision_index,
                log_time: graph.log_time,
                robot_who,
                robot_what: action.map(|action| action.what.name()),
                labels: LabelsLine {
                    y_who: labels.who,
                    y_what: labels.what,
                },
            });
        } else {
            let logged = match (action, robot_who) {
                (None, _) => "no action".to_owned(),
                (Some(action), Some(ROBOT_WHO_GROUP)) => {
                    format!("{} the group", action.what.name())
                }
                (Some(action), Some(node)) => {
                    format!("{} {}", action.what.name(), self.participant(node as u32))
                }
                (Some(action), None) => action.what.name().to_owned(),
            };
            println!(
                "  decision {decision_index}: the robot logged {logged}; labels {} {}",
                what_name(labels.what),
                self.participant(labels.who)
            );
        }
    }
}

/// The heuristic's `what` for a person: 0–3, none at a topic question.
fn what_name(what: Option<u32>) -> &'static str {
    match what {
        Some(0) => "look at",
        Some(1) => "ask the opinion of",
        Some(2) => "ask more ideas of",
        Some(3) => "ask the concerns of",
        _ => "(topic question) address",
    }
}

/// One JSON line on stdout (a line is flushed as it is written: stdout is line-buffered).
fn print_line(line: &impl Serialize) {
    match serde_json::to_string(line) {
        Ok(text) => println!("{text}"),
        Err(error) => tracing::error!("a replay line could not be written as JSON: {error}"),
    }
}

// The `tgm-replay/1` lines, fields in the order they are written (README: JSON outputs).

#[derive(Serialize)]
struct SessionLine<'a> {
    format: &'static str,
    kind: &'static str,
    file: &'a str,
    session_id: Option<&'a str>,
    participants: Option<&'a [String]>,
    rule: &'static str,
    theta_source: &'static str,
}

#[derive(Serialize)]
struct DecisionLine<'a> {
    format: &'static str,
    kind: &'static str,
    decision_index: u32,
    log_time: LogTime,
    reason: Option<&'static str>,
    turn_frames: u32,
    topic_index: u32,
    nodes: Vec<NodeLine<'a>>,
    edges: Vec<EdgeLine>,
    global: GlobalLine,
    heuristic: Heuristic,
}

#[derive(Serialize)]
struct NodeLine<'a> {
    participant_id: Option<&'a str>,
    balance: f64,
    speech_share: f64,
    turn_speaking: f64,
    turn_gazed: f64,
    gazed_now: f64,
    energy_mean: Option<f64>,
    energy_std: Option<f64>,
    energy_min: Option<f64>,
    energy_max: Option<f64>,
    pitch_mean: Option<f64>,
    pitch_std: Option<f64>,
    pitch_min: Option<f64>,
    pitch_max: Option<f64>,
    unevenness: f64,
}

#[derive(Serialize)]
struct EdgeLine {
    source: usize,
    target: usize,
    facing_mean: Option<f64>,
    facing_std: Option<f64>,
    facing_min: Option<f64>,
    facing_max: Option<f64>,
    distance: Option<f64>,
}

#[derive(Serialize)]
struct GlobalLine {
    gaze_change_share: f64,
    group_balance: f64,
    group_unevenness: f64,
}

#[derive(Serialize)]
struct Heuristic {
    who: u32,
    what: Option<u32>,
    theta: Option<f64>,
}

#[derive(Serialize)]
struct ActionLine {
    format: &'static str,
    kind: &'static str,
    decision_index: u32,
    log_time: LogTime,
    robot_who: Option<i32>,
    robot_what: Option<&'static str>,
    labels: LabelsLine,
}

#[derive(Serialize)]
struct LabelsLine {
    y_who: u32,
    y_what: Option<u32>,
}

#[derive(Serialize)]
struct EndLine<'a> {
    format: &'static str,
    kind: &'static str,
    decisions: u64,
    messages_read: u64,
    messages_used: u64,
    theta: Option<f64>,
    outcome: &'static str,
    diagnostics: Vec<&'a DiagnosticSummary>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_idle_timeout_is_from_one_poll_to_a_day() {
        assert_eq!(idle_seconds("0.01"), Ok(0.01));
        assert_eq!(idle_seconds("86400"), Ok(86_400.0));
        for bad in ["0", "0.009", "86401", "NaN", "-1", "ten"] {
            assert!(idle_seconds(bad).is_err(), "{bad:?}");
        }
    }

    const MS: Duration = Duration::from_millis(1);

    /// Only a finished file ends with a footer: not one that holds its leading magic alone, and
    /// a named pipe is not opened (which would wait for a writer).
    #[test]
    fn a_file_is_finished_only_with_its_footer() {
        let dir = tempfile::tempdir().unwrap();
        let started = dir.path().join("started.mcap");
        std::fs::write(&started, mcap::MAGIC).unwrap();
        assert!(!ends_with_footer(&started));
        let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures");
        assert!(ends_with_footer(&fixtures.join("dyad.mcap")));
        let pipe = dir.path().join("pipe.mcap");
        let name = std::ffi::CString::new(pipe.to_str().unwrap()).unwrap();
        // SAFETY: mkfifo with a valid C string.
        assert_eq!(unsafe { libc::mkfifo(name.as_ptr(), 0o600) }, 0);
        assert!(!ends_with_footer(&pipe));
    }

    /// A finished file: every event arrives at once, and each is due its log time after the
    /// first's arrival, less at most the slack.
    #[test]
    fn a_file_read_at_full_speed_plays_in_real_time() {
        let mut pacing = Pacing::new(100 * MS);
        let arrival = Instant::now() + 1000 * MS;
        assert_eq!(pacing.due(5_000_000_000, arrival), arrival);
        for seconds in [1, 2, 60] {
            let due = pacing.due(5_000_000_000 + seconds * 1_000_000_000, arrival + MS);
            assert_eq!(due, arrival + Duration::from_secs(seconds) - 100 * MS);
        }
    }

    /// A followed file: the first event came 80 ms late (held back by the reorder buffer), the
    /// later ones come on time, and none of them is held back.
    #[test]
    fn a_followed_file_whose_first_event_came_late_is_not_held_back() {
        let mut pacing = Pacing::new(100 * MS);
        let live_start = Instant::now() + 1000 * MS;
        assert_eq!(pacing.due(0, live_start + 80 * MS), live_start + 80 * MS);
        for millis in [100, 500, 3000] {
            let arrival = live_start + millis * MS;
            assert_eq!(pacing.due(millis as u64 * 1_000_000, arrival), arrival);
        }
    }
}
