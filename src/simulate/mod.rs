//! The session simulator: plausible robot-moderated group conversations, as typed events or as
//! MCAP recordings with their ground truth.
//!
//! A [`Simulation`] plans the conversation up front ([`conversation`]: who holds the floor, pauses,
//! overlaps, backchannels, the robot's random policy, topics) and renders the high-rate streams
//! lazily ([`voice`]: close-talk microphones at 100 Hz with cross-talk and voice-activity errors;
//! [`tracking`]: head poses at 30 Hz with noise and dropouts; gaze at 10 Hz). Everything is drawn
//! from the seed with the crate's own generator ([`crate::rng`]), so the same configuration gives
//! the same events and byte-identical files.
//!
//! ```no_run
//! use tgm::simulate::{Simulation, SimulationConfig};
//! let config = SimulationConfig::new(3, 2.0, 7);
//! let simulation = Simulation::new(&config)?;
//! let roster = simulation.session_info().participants;
//! for event in simulation.events() {
//!     // feed `event` into the pipeline
//! }
//! # Ok::<(), anyhow::Error>(())
//! ```

pub mod conversation;
mod encode;
pub mod fixtures;
mod policy;
mod stream;
pub mod tracking;
pub mod voice;
pub mod writer;

pub use stream::EventStream;
pub use writer::{Compression, McapOptions, SessionWriter};

use crate::atomic_file::write_atomically;
use crate::model::{LogTime, SessionInfo};
use crate::rng::Rng;
use anyhow::{bail, Context, Result};
use conversation::Plan;
use serde::Serialize;
use std::collections::BTreeMap;
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

/// What to simulate.
#[derive(Debug, Clone, PartialEq)]
pub struct SimulationConfig {
    /// Number of participants (the robot is extra).
    pub group_size: usize,
    /// Session length in minutes.
    pub minutes: f64,
    pub seed: u64,
    /// Mean time between topic questions, minutes (each topic lasts 0.6–1.4 times this).
    pub mean_topic_minutes: f64,
    /// MCAP layout of written files.
    pub output: McapOptions,
}

impl Default for SimulationConfig {
    fn default() -> Self {
        SimulationConfig {
            group_size: 3,
            minutes: 5.0,
            seed: 0,
            mean_topic_minutes: 3.0,
            output: McapOptions::default(),
        }
    }
}

impl SimulationConfig {
    /// A configuration with the default topic length and output layout.
    pub fn new(group_size: usize, minutes: f64, seed: u64) -> Self {
        SimulationConfig {
            group_size,
            minutes,
            seed,
            ..SimulationConfig::default()
        }
    }

    /// `sim-s{seed}-g{group_size}`: the session id and file stem.
    pub fn session_id(&self) -> String {
        format!("sim-s{}-g{}", self.seed, self.group_size)
    }

    fn check(&self) -> Result<()> {
        if !(1..=12).contains(&self.group_size) {
            bail!(
                "group size must be 1 to 12 participants, not {}",
                self.group_size
            );
        }
        if !self.minutes.is_finite() || self.minutes <= 0.0 || self.minutes > 24.0 * 60.0 {
            bail!(
                "session length must be more than 0 and at most 1440 minutes, not {}",
                self.minutes
            );
        }
        if !self.mean_topic_minutes.is_finite() || self.mean_topic_minutes <= 0.0 {
            bail!(
                "mean topic length must be a positive number of minutes, not {}",
                self.mean_topic_minutes
            );
        }
        if self.output.chunk_size == 0 {
            bail!("chunk size must be positive");
        }
        Ok(())
    }
}

/// Who really spoke when (before voice-activity errors): one stretch of speech, backchannels
/// included.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct SpeechInterval {
    /// Node index (seat order).
    pub participant: usize,
    pub start: LogTime,
    pub end: LogTime,
}

/// Independent random streams of one session.
mod streams {
    pub const PLAN: u64 = 1;
    pub const VOICES: u64 = 2;
    pub const MICROPHONES: u64 = 3;
    pub const TRACKER: u64 = 4;
    pub const CLOCK: u64 = 5;
}

/// Simulated sessions begin within a year after 2022-08-04 (when the authors' sessions were
/// recorded), at a whole second drawn from the seed, never at the wall-clock time.
const EPOCH_SECONDS: u64 = 1_659_571_200;
const YEAR_SECONDS: u64 = 365 * 24 * 3600;

/// One simulated session.
pub struct Simulation {
    info: SessionInfo,
    plan: Plan,
    start: LogTime,
    voices: Vec<voice::Voice>,
    seed: u64,
    ground_truth: Vec<SpeechInterval>,
}

impl Simulation {
    /// Plan a session; fails on an unusable configuration (no participants, no time).
    pub fn new(config: &SimulationConfig) -> Result<Simulation> {
        config.check()?;
        // Different group sizes with the same seed are different groups of people.
        let seed = config.seed ^ (config.group_size as u64).rotate_right(8);
        let mut plan_rng = Rng::stream(seed, streams::PLAN);
        let plan = conversation::plan(
            &mut plan_rng,
            config.group_size,
            config.minutes * 60.0,
            config.mean_topic_minutes,
        );
        let mut voice_rng = Rng::stream(seed, streams::VOICES);
        let voices = (0..config.group_size)
            .map(|_| voice::Voice::draw(&mut voice_rng))
            .collect();
        let start_second =
            EPOCH_SECONDS + Rng::stream(seed, streams::CLOCK).next_u64() % YEAR_SECONDS;
        let start = start_second * 1_000_000_000;
        let info = SessionInfo {
            session_id: config.session_id(),
            participants: (0..config.group_size).map(|i| format!("p{i}")).collect(),
            task: Some("brainstorming: robots in home environments".to_string()),
            site: Some("simulated".to_string()),
        };
        let mut ground_truth: Vec<SpeechInterval> = plan
            .talk
            .iter()
            .enumerate()
            .flat_map(|(participant, talk)| {
                talk.iter().map(move |t| SpeechInterval {
                    participant,
                    start: start + stream::seconds_to_ns(t.start),
                    end: start + stream::seconds_to_ns(t.end),
                })
            })
            .filter(|interval| interval.end > interval.start)
            .collect();
        ground_truth.sort_by_key(|i| (i.start, i.participant));
        Ok(Simulation {
            info,
            plan,
            start,
            voices,
            seed,
            ground_truth,
        })
    }

    /// The session facts (`tgm.session`).
    pub fn session_info(&self) -> SessionInfo {
        self.info.clone()
    }

    /// Log time of the session start (the first audio frame).
    pub fn start_time(&self) -> LogTime {
        self.start
    }

    /// Time-ordered events of the whole session, rendered lazily; every call replays the same
    /// events.
    pub fn events(&self) -> EventStream<'_> {
        let seats: Vec<[f64; 2]> = tracking::seats(self.info.group_size())
            .iter()
            .map(|s| [s[0], s[1]])
            .collect();
        let robot = [tracking::ROBOT_HEAD[0], tracking::ROBOT_HEAD[1]];
        let microphones = voice::Microphones::new(
            self.voices.clone(),
            &seats,
            robot,
            Rng::stream(self.seed, streams::MICROPHONES),
        );
        let tracker = tracking::Tracker::new(
            self.info.group_size(),
            Rng::stream(self.seed, streams::TRACKER),
        );
        EventStream::new(&self.plan, self.start, microphones, tracker)
    }

    /// Who really spoke when, sorted by start.
    pub fn ground_truth(&self) -> &[SpeechInterval] {
        &self.ground_truth
    }

    /// The conversation plan (floor turns, robot events), for tests and inspection.
    pub fn plan(&self) -> &Plan {
        &self.plan
    }
}

/// What [`write_session_files`] wrote.
#[derive(Debug, Clone, Serialize)]
pub struct WrittenSession {
    pub session_id: String,
    pub group_size: usize,
    pub minutes: f64,
    pub seed: u64,
    pub mcap: PathBuf,
    pub truth: PathBuf,
    pub bytes: u64,
    /// Messages per schema name, from the file's summary.
    pub messages: BTreeMap<String, u64>,
}

#[derive(Serialize)]
struct TruthFile<'a> {
    session_id: &'a str,
    participants: &'a [String],
    intervals: Vec<TruthInterval<'a>>,
}

#[derive(Serialize)]
struct TruthInterval<'a> {
    participant: &'a str,
    start_ns: LogTime,
    end_ns: LogTime,
}

/// Write `<session_id>.mcap` and `<session_id>.truth.json` into `out_dir` (created if missing);
/// returns the MCAP path.
pub fn write_session(config: &SimulationConfig, out_dir: &Path) -> Result<PathBuf> {
    Ok(write_session_files(config, out_dir, &config.session_id())?.mcap)
}

/// Write `<stem>.mcap` and `<stem>.truth.json` into `out_dir`. Each file is written beside its
/// final name and renamed into place, so a crash never leaves a half-written session under it.
pub fn write_session_files(
    config: &SimulationConfig,
    out_dir: &Path,
    stem: &str,
) -> Result<WrittenSession> {
    let simulation = Simulation::new(config)?;
    fs::create_dir_all(out_dir).with_context(|| format!("creating {}", out_dir.display()))?;
    let mcap_path = out_dir.join(format!("{stem}.mcap"));
    let truth_path = out_dir.join(format!("{stem}.truth.json"));

    let summary = write_atomically(&mcap_path, |out| {
        let mut writer = SessionWriter::new(out, &config.output, &simulation.info, true)?;
        for event in simulation.events() {
            writer.write_event(&event)?;
        }
        let (_, summary) = writer.finish()?;
        Ok(summary)
    })?;
    write_atomically(&truth_path, |out| {
        let info = &simulation.info;
        let truth = TruthFile {
            session_id: &info.session_id,
            participants: &info.participants,
            intervals: simulation
                .ground_truth
                .iter()
                .map(|i| TruthInterval {
                    participant: info
                        .participants
                        .get(i.participant)
                        .map_or("", String::as_str),
                    start_ns: i.start,
                    end_ns: i.end,
                })
                .collect(),
        };
        serde_json::to_writer_pretty(&mut *out, &truth)?;
        out.write_all(b"\n")?;
        Ok(())
    })?;
    let bytes = fs::metadata(&mcap_path)
        .with_context(|| format!("reading the size of {}", mcap_path.display()))?
        .len();
    Ok(WrittenSession {
        session_id: simulation.info.session_id.clone(),
        group_size: config.group_size,
        minutes: config.minutes,
        seed: config.seed,
        mcap: mcap_path,
        truth: truth_path,
        bytes,
        messages: writer::counts_by_schema(&summary),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::EventKind;

    #[test]
    fn events_are_time_ordered_replayable_and_at_the_stream_rates() {
        let simulation = Simulation::new(&SimulationConfig::new(3, 1.0, 21)).unwrap();
        let events: Vec<_> = simulation.events().collect();
        assert!(events.windows(2).all(|w| w[0].log_time <= w[1].log_time));
        assert_eq!(events, simulation.events().collect::<Vec<_>>());
        let start = simulation.start_time();
        assert_eq!(events[0].log_time, start);
        let audio = events
            .iter()
            .filter(|e| matches!(e.kind, EventKind::Audio(_)))
            .count();
        let heads = events
            .iter()
            .filter(|e| matches!(e.kind, EventKind::HeadPoses(_)))
            .count();
        let gaze = events
            .iter()
            .filter(|e| matches!(e.kind, EventKind::RobotGaze { .. }))
            .count();
        // 60 s: 100 Hz × 3 participants, 30 Hz, 10 Hz.
        assert_eq!((audio, heads, gaze), (18_000, 1_800, 600));

        let truth = simulation.ground_truth();
        assert!(!truth.is_empty());
        assert!(truth.windows(2).all(|w| w[0].start <= w[1].start));
        let end = start + 60_000_000_000;
        assert!(truth
            .iter()
            .all(|i| start <= i.start && i.start < i.end && i.end <= end && i.participant < 3));
    }

    #[test]
    fn a_configuration_without_people_or_time_is_refused() {
        assert!(Simulation::new(&SimulationConfig::new(0, 1.0, 1)).is_err());
        assert!(Simulation::new(&SimulationConfig::new(2, 0.0, 1)).is_err());
        assert!(Simulation::new(&SimulationConfig::new(2, f64::NAN, 1)).is_err());
    }
}
