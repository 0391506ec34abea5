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
pub mod raw_audio;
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
    /// Raw microphone audio instead of `tgm.AudioFeatures`, and how it is written.
    pub raw_audio: Option<RawAudioOutput>,
}

/// How a session's raw audio is written ([`raw_audio`]), with a topic map that reads it beside
/// the sessions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RawAudioOutput {
    /// `<stem>.<participant>.wav` beside the MCAP (16 kHz, 16-bit, mono); the map is
    /// [`WAV_MAP`].
    Wav,
    /// ROS 2 `audio_common_msgs/msg/AudioData` (`uint8[] data`, S16LE, 100 ms a message) on
    /// `/audio/<participant>/audio`, and one `AudioInfo` on `/audio/<participant>/audio_info` at
    /// the start; the map is [`TOPICS_MAP`].
    Topics,
}

/// The topic map of sessions written with [`RawAudioOutput::Wav`], and its file name.
pub const WAV_MAP: (&str, &str) = (
    "raw-audio-wav.toml",
    "# The simulator's raw audio: one WAV file per participant beside each session's MCAP.\n\
     [audio]\n\
     file = \"{session}.{participant}.wav\"\n",
);

/// The topic map of sessions written with [`RawAudioOutput::Topics`], and its file name.
pub const TOPICS_MAP: (&str, &str) = (
    "raw-audio-topics.toml",
    "# The simulator's raw audio: audio_common_msgs AudioData and AudioInfo topics.\n\
     [audio]\n\
     topic = \"/audio/{participant}/audio\"\n\
     info_topic = \"/audio/{participant}/audio_info\"\n",
);

impl Default for SimulationConfig {
    fn default() -> Self {
        SimulationConfig {
            group_size: 3,
            minutes: 5.0,
            seed: 0,
            mean_topic_minutes: 3.0,
            output: McapOptions::default(),
            raw_audio: None,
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
    pub const RAW_AUDIO: u64 = 6;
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
    /// Raw audio: the WAV files written (none for topics), and the topic map that reads it.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub wav: Vec<PathBuf>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub map: Option<PathBuf>,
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
        match config.raw_audio {
            None => {
                for event in simulation.events() {
                    writer.write_event(&event)?;
                }
            }
            Some(output) => write_with_raw_audio(&simulation, &mut writer, output)?,
        }
        let (_, summary) = writer.finish()?;
        Ok(summary)
    })?;
    let mut wav = Vec::new();
    let mut map = None;
    if let Some(output) = config.raw_audio {
        if output == RawAudioOutput::Wav {
            wav = write_wav_files(&simulation, out_dir, stem)?;
        }
        let (name, text) = match output {
            RawAudioOutput::Wav => WAV_MAP,
            RawAudioOutput::Topics => TOPICS_MAP,
        };
        let path = out_dir.join(name);
        write_atomically(&path, |out| Ok(out.write_all(text.as_bytes())?))?;
        map = Some(path);
    }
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
        wav,
        map,
    })
}

/// The session's events without its audio features, and (for topics) its raw audio as
/// AudioData messages, each at the log time just after its last sample.
fn write_with_raw_audio<W: Write + std::io::Seek>(
    simulation: &Simulation,
    writer: &mut SessionWriter<W>,
    output: RawAudioOutput,
) -> Result<()> {
    let participants = simulation.info.participants.clone();
    let n = participants.len();
    let mut channels = Vec::new();
    if output == RawAudioOutput::Topics {
        for id in &participants {
            let data = writer.add_ros2_channel(
                raw_audio::AUDIO_DATA.0,
                raw_audio::AUDIO_DATA.1,
                &format!("/audio/{id}/audio"),
            )?;
            let info = writer.add_ros2_channel(
                raw_audio::AUDIO_INFO.0,
                raw_audio::AUDIO_INFO.1,
                &format!("/audio/{id}/audio_info"),
            )?;
            writer.write_on(info, simulation.start, &raw_audio::audio_info_cdr())?;
            channels.push(data);
        }
    }
    let mut synthesizer =
        raw_audio::Synthesizer::new(n, Rng::stream(simulation.seed, streams::RAW_AUDIO));
    let mut blocks: Vec<Vec<i16>> = vec![Vec::new(); n];
    let mut frames = 0u64;
    let mut events = simulation.events();
    while let Some(event) = events.next() {
        let crate::model::EventKind::Audio(frame) = &event.kind else {
            writer.write_event(&event)?;
            continue;
        };
        if frame.participant + 1 < n || output == RawAudioOutput::Wav {
            continue;
        }
        synthesizer.frame(events.microphones(), &mut blocks);
        frames += 1;
        if blocks[0].len() >= raw_audio::MESSAGE_SAMPLES {
            let end = simulation.start + frames * 10_000_000;
            for (channel, block) in channels.iter().zip(&mut blocks) {
                writer.write_on(*channel, end, &raw_audio::audio_data_cdr(block))?;
                block.clear();
            }
        }
    }
    if !blocks[0].is_empty() {
        let end = simulation.start + frames * 10_000_000;
        for (channel, block) in channels.iter().zip(&blocks) {
            writer.write_on(*channel, end, &raw_audio::audio_data_cdr(block))?;
        }
    }
    Ok(())
}

/// `<stem>.<participant>.wav` for each participant, each written atomically. Each file is one
/// rendering of the session (the same, from the seed), so only one file's writer is open at once.
fn write_wav_files(simulation: &Simulation, out_dir: &Path, stem: &str) -> Result<Vec<PathBuf>> {
    let participants = &simulation.info.participants;
    let n = participants.len();
    let spec = hound::WavSpec {
        channels: 1,
        sample_rate: raw_audio::SAMPLE_RATE,
        bits_per_sample: 16,
        sample_format: hound::SampleFormat::Int,
    };
    let mut written = Vec::with_capacity(n);
    for (microphone, id) in participants.iter().enumerate() {
        let path = out_dir.join(format!("{stem}.{id}.wav"));
        write_atomically(&path, |out| {
            let mut writer = hound::WavWriter::new(out, spec)?;
            let mut synthesizer =
                raw_audio::Synthesizer::new(n, Rng::stream(simulation.seed, streams::RAW_AUDIO));
            let mut blocks: Vec<Vec<i16>> = vec![Vec::new(); n];
            let mut events = simulation.events();
            while let Some(event) = events.next() {
                match &event.kind {
                    crate::model::EventKind::Audio(frame) if frame.participant + 1 == n => {}
                    _ => continue,
                }
                synthesizer.frame(events.microphones(), &mut blocks);
                for &sample in &blocks[microphone] {
                    writer.write_sample(sample)?;
                }
                blocks.iter_mut().for_each(Vec::clear);
            }
            writer.finalize()?;
            Ok(())
        })?;
        written.push(path);
    }
    Ok(written)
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
