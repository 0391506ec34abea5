//! Raw audio in a replay: a topic map's `[audio]` (AudioData messages, or one WAV file per
//! participant) becomes the contract's audio frames, computed by [`crate::audio`] and merged into
//! the replay's time-ordered events, so that every later stage sees what a `tgm.AudioFeatures`
//! recording gives.
//!
//! The events leave the reorder buffer in log-time order; the frames come from the extractor,
//! which needs every microphone at each hop (its voice activity is decided relative to the other
//! microphones). So the merge holds, both bounded:
//!
//! - the events the audio has not yet reached (a hop at or before them may still come): until
//!   the slowest microphone's samples cover them. A microphone that lags more than [`MAX_LAG_NS`]
//!   behind an event the reorder buffer has passed on has no messages there (everything before
//!   that event has been read), so it is in a gap: silence stands in for it up to that lag, and
//!   its next message (if any) closes the gap; one `audio_gap` names the stretch.
//! - the frames the events have not yet reached (an event before them may still be waiting in
//!   the reorder buffer): until an event at or after them goes, or the end.
//!
//! The extractor hands out the first `floor_lookahead` seconds of hops (2 s by default) together,
//! once they are all heard ([`crate::audio::vad`]), so the events of a recording's start wait that
//! much longer.
//!
//! WAV files are read on demand, as the events need them, so nothing of them waits.

use super::decode::mapped::{Pcm, RawAudio, StreamInfo};
use super::diagnostics::Reporter;
use super::order::Sink;
use super::topic_map::{AudioInput, AudioMap};
use super::{DiagnosticKind, Diagnostics};
use crate::audio::pcm::{decode_channel, AudioFile, SampleFormat};
use crate::audio::stream::{Alignment, Frame, Streams, TOLERANCE_NS};
use crate::audio::{MAX_SAMPLE_RATE, MIN_SAMPLE_RATE};
use crate::model::{Event, EventKind, LogTime, SessionInfo};
use std::collections::VecDeque;
use std::path::{Path, PathBuf};

/// How far a microphone may lag behind the events passed on before it is in a gap.
pub const MAX_LAG_NS: u64 = 1_000_000_000;

/// Samples read from each WAV file at a time.
const WAV_BLOCK: usize = 4096;

/// A stream's format, as the map or an info message gives it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Format {
    rate: Option<u32>,
    channels: u16,
    sample_format: Option<SampleFormat>,
}

/// One microphone of the session.
struct Microphone {
    /// The participant's roster id, and where the samples come from (the topic, or the file's
    /// path as diagnostics show it).
    name: String,
    source: String,
    /// The WAV or FLAC file, when the samples come from one: its own path, which need not be
    /// UTF-8 (`source` shows it lossily).
    path: Option<PathBuf>,
    /// What an info message said of this stream (`None`: the map's format).
    info: Option<Format>,
    /// A gap declared while the stream was missing: its start, until samples come again.
    open_gap: Option<LogTime>,
    /// A WAV or FLAC file, while it has samples left.
    file: Option<AudioFile>,
    /// Where a WAV file ended.
    ended: Option<LogTime>,
}

enum Input {
    Topics,
    /// The files are opened at the first event (their origin is its log time plus the offset).
    Files {
        offset_ns: i64,
        opened: bool,
    },
    /// A WAV file could not be used (reported as fatal): events pass on without audio frames.
    Unusable,
}

/// The raw-audio stage of one replay.
pub(super) struct RawAudioStage {
    map: AudioMap,
    input: Input,
    microphones: Vec<Microphone>,
    streams: Option<Streams>,
    waiting: VecDeque<Event>,
    frames: VecDeque<Frame>,
    /// The latest log time passed on.
    released: Option<LogTime>,
    /// The first and the latest event of the recording (not a frame) that came: the session's
    /// start, and its end so far.
    first_event: Option<LogTime>,
    last_event: Option<LogTime>,
    report: Reporter,
}

impl RawAudioStage {
    /// The stage of the recording at `recording`, which names it in diagnostics; WAV files are
    /// found beside it.
    pub(super) fn new(
        recording: &Path,
        map: &AudioMap,
        session: &SessionInfo,
        topic_of: impl Fn(&str) -> String,
    ) -> RawAudioStage {
        let microphones = session
            .participants
            .iter()
            .map(|id| {
                let path = map.file_for(recording, &session.session_id, id);
                Microphone {
                    name: id.clone(),
                    source: match &path {
                        Some(path) => path.display().to_string(),
                        None => topic_of(id),
                    },
                    path,
                    info: None,
                    open_gap: None,
                    file: None,
                    ended: None,
                }
            })
            .collect();
        let input = match map.input {
            AudioInput::Topic => Input::Topics,
            AudioInput::Files { offset_ns, .. } => Input::Files {
                offset_ns,
                opened: false,
            },
        };
        RawAudioStage {
            map: map.clone(),
            input,
            microphones,
            streams: None,
            waiting: VecDeque::new(),
            frames: VecDeque::new(),
            released: None,
            first_event: None,
            last_event: None,
            report: Reporter::new(&recording.display().to_string()),
        }
    }

    /// The diagnostics of the stage, for the replay's.
    pub(super) fn into_diagnostics(self) -> Diagnostics {
        self.report.diagnostics
    }

    /// An event from the reorder buffer.
    pub(super) fn event(&mut self, event: Event, sink: &mut impl Sink) {
        self.first_event.get_or_insert(event.log_time);
        self.last_event = Some(event.log_time);
        if let Input::Files { opened: false, .. } = self.input {
            self.open_files(event.log_time);
        }
        let time = event.log_time;
        self.waiting.push_back(event);
        match self.input {
            Input::Files { .. } => self.read_files_to(Some(time)),
            Input::Topics => self.fill_lagging(time),
            Input::Unusable => {}
        }
        self.drain(None, sink);
    }

    /// The reorder buffer's clock: nothing before `now` is still to come.
    pub(super) fn clock(&mut self, now: LogTime, sink: &mut impl Sink) {
        self.drain(Some(now), sink);
        sink.clock(now);
    }

    /// What an info message says of a stream.
    pub(super) fn info(&mut self, info: StreamInfo, topic: &str, log_time: LogTime) {
        let rate = info.sample_rate;
        let channels = info.channels;
        let problem = if !(rate.fract() == 0.0
            && (f64::from(MIN_SAMPLE_RATE)..=f64::from(MAX_SAMPLE_RATE)).contains(&rate))
        {
            Some(format!(
                "a sample rate of {rate} Hz is outside {MIN_SAMPLE_RATE}..={MAX_SAMPLE_RATE} Hz"
            ))
        } else if !(channels.fract() == 0.0 && (1.0..=64.0).contains(&channels)) {
            Some(format!("{channels} channels is outside 1..=64"))
        } else if f64::from(self.map.channel) >= channels {
            Some(format!(
                "the map's channel {} is not one of its {channels}",
                self.map.channel
            ))
        } else {
            None
        };
        let sample_format = match &info.format {
            Some(name) if !name.is_empty() => match SampleFormat::from_name(name) {
                Some(format) => Some(format),
                None => {
                    let detail = format!(
                        "the info message's sample format {name:?} is not one of U8, S16LE, \
                         S32LE, F32LE; the stream's messages are skipped until one is"
                    );
                    self.report.emit(
                        DiagnosticKind::AudioFormat,
                        Some(topic),
                        Some(log_time),
                        detail,
                    );
                    self.set_info(info.node, None);
                    return;
                }
            },
            _ => self.map.sample_format,
        };
        if let Some(problem) = problem {
            let detail =
                format!("{problem}; the stream's messages are skipped until an info message fits");
            self.report.emit(
                DiagnosticKind::AudioFormat,
                Some(topic),
                Some(log_time),
                detail,
            );
            self.set_info(info.node, None);
            return;
        }
        let format = Format {
            rate: Some(rate as u32),
            channels: channels as u16,
            sample_format,
        };
        self.set_info(info.node, Some(format));
    }

    fn set_info(&mut self, node: Option<usize>, format: Option<Format>) {
        // `None` as an info is "unusable": kept as a format without a rate.
        let format = format.unwrap_or(Format {
            rate: None,
            channels: 1,
            sample_format: None,
        });
        for (index, microphone) in self.microphones.iter_mut().enumerate() {
            if node.is_none_or(|node| node == index) {
                microphone.info = Some(format);
            }
        }
    }

    /// The format of microphone `node`'s stream.
    fn format(&self, node: usize) -> Format {
        self.microphones[node].info.unwrap_or(Format {
            rate: self.map.sample_rate,
            channels: self.map.channels.unwrap_or(1),
            sample_format: self.map.sample_format,
        })
    }

    /// One AudioData message's samples.
    pub(super) fn samples(
        &mut self,
        raw: RawAudio,
        topic: &str,
        log_time: LogTime,
        sink: &mut impl Sink,
    ) {
        let node = raw.node;
        let format = self.format(node);
        let skip = |report: &mut Reporter, detail: String| {
            report.emit(
                DiagnosticKind::AudioFormat,
                Some(topic),
                Some(log_time),
                format!("{detail}; the message is skipped"),
            )
        };
        let Some(rate) = format.rate else {
            skip(
                &mut self.report,
                "no usable sample rate for the stream (no info message yet, or an unusable one)"
                    .into(),
            );
            return;
        };
        let channels = usize::from(format.channels);
        let channel = usize::from(self.map.channel);
        let mut samples = Vec::new();
        let decoded = match &raw.pcm {
            Pcm::Bytes(bytes) => match format.sample_format {
                None => Err(
                    "byte samples and no sample format (the map's `format` or an info \
                             message's)"
                        .to_string(),
                ),
                Some(sample_format) => {
                    decode_channel(bytes, sample_format, channels, channel, &mut samples)
                        .map_err(|error| error.to_string())
                }
            },
            Pcm::Integers { values, bits } => {
                let full_scale = (1u64 << (bits - 1)) as f64;
                whole_frames(values.len(), channels).map(|()| {
                    samples.extend(
                        values
                            .iter()
                            .skip(channel)
                            .step_by(channels)
                            .map(|&v| (v as f64 / full_scale) as f32),
                    )
                })
            }
            Pcm::Floats(values) => whole_frames(values.len(), channels)
                .map(|()| samples.extend(values.iter().skip(channel).step_by(channels).copied())),
        };
        if let Err(problem) = decoded {
            skip(&mut self.report, problem);
            return;
        }
        if self.streams.is_none() {
            let extraction = self.map.extraction.clone();
            if let Err(problem) = extraction.validate_for(rate) {
                skip(&mut self.report, problem);
                return;
            }
            self.streams = Some(Streams::new(self.microphones.len(), rate, extraction));
        }
        let streams = self.streams.as_mut().expect("made above");
        if streams.rate() != rate {
            skip(
                &mut self.report,
                format!(
                    "the stream is at {rate} Hz, the session's microphones at {} Hz (the first \
                     stream's; no resampling is done)",
                    streams.rate()
                ),
            );
            return;
        }
        // The message's time is just after its last sample (a capture node publishes a block
        // once it is recorded).
        let end = raw.time.unwrap_or(log_time);
        let span = samples.len() as u64 * 1_000_000_000 / u64::from(rate);
        let first = end.saturating_sub(span);
        if streams.origin().is_none() {
            // Frames go on after the events already passed on, never before them.
            streams.start_at(first.max(self.released.unwrap_or(0)));
        }
        let before = streams.end_of(node);
        let alignment = streams.push(node, first, &samples);
        let microphone = &mut self.microphones[node];
        let gap_start = microphone.open_gap.take();
        let detail = match (alignment, gap_start) {
            (_, Some(start)) => Some(format!(
                "no samples of {} from log time {start} to {first} ({:.3} s): silence stands in",
                microphone.name,
                seconds(first.saturating_sub(start))
            )),
            (Alignment::Gap(missing), None) => Some(format!(
                "no samples of {} from log time {before} to {first} ({:.3} s, {missing} samples): \
                 silence stands in",
                microphone.name,
                seconds(first.saturating_sub(before))
            )),
            (Alignment::Overlap(early), None) => Some(format!(
                "the message's samples start {:.3} s ({early} samples) before the end of {}'s \
                 stream so far; those samples are dropped",
                early as f64 / f64::from(rate),
                microphone.name
            )),
            (Alignment::InStep, None) => None,
        };
        if let Some(detail) = detail {
            self.report.emit(
                DiagnosticKind::AudioGap,
                Some(topic),
                Some(log_time),
                detail,
            );
        }
        self.drain(None, sink);
    }

    /// Microphones more than [`MAX_LAG_NS`] behind `time` have had no messages there: silence
    /// stands in up to that lag.
    fn fill_lagging(&mut self, time: LogTime) {
        let Some(streams) = self.streams.as_mut() else {
            return;
        };
        let Some(upto) = time.checked_sub(MAX_LAG_NS) else {
            return;
        };
        for (node, microphone) in self.microphones.iter_mut().enumerate() {
            let end = streams.end_of(node);
            if end < upto {
                microphone.open_gap.get_or_insert(end);
                streams.fill_to(node, upto);
            }
        }
    }

    /// Opens every participant's WAV file; a file that cannot be used makes the session's
    /// audio unusable (a fatal diagnostic naming it).
    fn open_files(&mut self, first_event: LogTime) {
        let Input::Files { offset_ns, .. } = self.input else {
            return;
        };
        let mut rate = None;
        let channel = usize::from(self.map.channel);
        let mut problem = None;
        for microphone in &mut self.microphones {
            let Some(path) = &microphone.path else {
                continue;
            };
            let stream = match AudioFile::open(path, channel) {
                Ok(stream) => stream,
                Err(error) => {
                    problem = Some(format!("{}: {error}", microphone.source));
                    break;
                }
            };
            let info = stream.info();
            let first = rate
                .get_or_insert((info.sample_rate, microphone.source.clone()))
                .clone();
            if info.sample_rate != first.0 {
                problem = Some(format!(
                    "{} is sampled at {} Hz, {} at {} Hz: the microphones must share one rate \
                     (no resampling is done)",
                    microphone.source, info.sample_rate, first.1, first.0
                ));
                break;
            }
            microphone.file = Some(stream);
        }
        let rate = rate.map_or(0, |(rate, _)| rate);
        if problem.is_none() {
            if let Err(why) = self.map.extraction.validate_for(rate) {
                problem = Some(format!("{}: {why}", self.microphones[0].source));
            }
        }
        if let Some(problem) = problem {
            let detail = format!(
                "{problem}; the session has no audio frames and is left out (the map's [audio] \
                 file, line {})",
                self.map.line
            );
            self.report.emit(
                DiagnosticKind::AudioUnreadable,
                None,
                Some(first_event),
                detail,
            );
            self.input = Input::Unusable;
            return;
        }
        self.input = Input::Files {
            offset_ns,
            opened: true,
        };
        let mut streams = Streams::new(self.microphones.len(), rate, self.map.extraction.clone());
        let origin = first_event.saturating_add_signed(offset_ns.max(0));
        streams.start_at(origin);
        if offset_ns < 0 {
            // The files started before the session: their first samples are before it.
            let skip = streams.sample_at(origin.saturating_add(offset_ns.unsigned_abs()));
            let mut scratch = Vec::new();
            for microphone in &mut self.microphones {
                if let Some(file) = &mut microphone.file {
                    let mut left = skip;
                    while left > 0 {
                        scratch.clear();
                        let take = (left as usize).min(WAV_BLOCK);
                        match file.read(take, &mut scratch) {
                            Ok(read) if read == take => left -= read as u64,
                            _ => break,
                        }
                    }
                }
            }
        }
        self.streams = Some(streams);
    }

    /// Reads the WAV files until the extractor has every hop up to `time` (`None`: until every
    /// file ended).
    fn read_files_to(&mut self, time: Option<LogTime>) {
        let Some(streams) = self.streams.as_mut() else {
            return;
        };
        let mut block = Vec::with_capacity(WAV_BLOCK);
        loop {
            let any_file = self.microphones.iter().any(|m| m.file.is_some());
            match time {
                Some(time) if streams.next_hop_time() > time => break,
                None if !any_file => break,
                _ => {}
            }
            let mut live = false;
            for (node, microphone) in self.microphones.iter_mut().enumerate() {
                let Some(file) = &mut microphone.file else {
                    continue;
                };
                block.clear();
                let result = file.read(WAV_BLOCK, &mut block);
                let start = streams.end_of(node);
                streams.push(node, start, &block);
                match result {
                    Ok(read) if read == WAV_BLOCK => live = true,
                    Ok(_) => {
                        microphone.file = None;
                        microphone.ended = Some(streams.end_of(node));
                    }
                    Err(error) => {
                        let detail = format!(
                            "{}: {error} at {:.3} s into the file: silence stands in for the rest",
                            microphone.source,
                            seconds(streams.end_of(node) - streams.time_of(0))
                        );
                        self.report.emit(
                            DiagnosticKind::AudioGap,
                            None,
                            Some(streams.end_of(node)),
                            detail,
                        );
                        microphone.file = None;
                        microphone.ended = Some(streams.end_of(node));
                    }
                }
            }
            // A file that ended waits for nobody: silence stands in, up to the others.
            let front = (0..self.microphones.len())
                .map(|node| streams.end_of(node))
                .max()
                .unwrap_or(0);
            let front = match time {
                Some(time) if !live => front.max(time.saturating_add(TOLERANCE_NS)),
                _ => front,
            };
            for (node, microphone) in self.microphones.iter().enumerate() {
                if microphone.file.is_none() {
                    streams.fill_to(node, front);
                }
            }
        }
    }

    /// Passes on, in log-time order, what nothing still to come can precede: frames up to the
    /// first waiting event (or up to `clock`), and waiting events the audio has passed.
    fn drain(&mut self, clock: Option<LogTime>, sink: &mut impl Sink) {
        if let Some(streams) = self.streams.as_mut() {
            let frames = &mut self.frames;
            streams.drain(|frame| frames.push_back(frame));
        }
        let audio_reached = match (&self.streams, &self.input) {
            (Some(streams), Input::Topics | Input::Files { .. }) => streams.next_hop_time(),
            // Before the first message of any microphone, the events wait for it, as long as
            // a microphone may lag.
            (None, Input::Topics) => match (self.first_event, self.last_event) {
                (Some(first), Some(last)) if last >= first.saturating_add(MAX_LAG_NS) => {
                    LogTime::MAX
                }
                _ => 0,
            },
            _ => LogTime::MAX,
        };
        loop {
            let frame = self.frames.front().map(|frame| frame.log_time);
            let event = self.waiting.front().map(|event| event.log_time);
            let frame_goes = match (frame, event) {
                (Some(frame), Some(event)) => frame <= event,
                (Some(frame), None) => clock.is_some_and(|clock| frame < clock),
                (None, _) => false,
            };
            if frame_goes {
                let frame = self.frames.pop_front().expect("a frame");
                self.pass_on(
                    Event {
                        log_time: frame.log_time,
                        kind: EventKind::Audio(frame.frame),
                    },
                    sink,
                );
            } else if event.is_some_and(|event| event < audio_reached) {
                let event = self.waiting.pop_front().expect("an event");
                self.pass_on(event, sink);
            } else {
                break;
            }
        }
    }

    fn pass_on(&mut self, event: Event, sink: &mut impl Sink) {
        self.released = Some(event.log_time);
        sink.event(event);
    }

    /// The end of the replay: every stream is completed with silence to the session's end
    /// (reported where it fell short), and everything still held goes on.
    pub(super) fn finish(&mut self, sink: &mut impl Sink) {
        if let Input::Files { opened: true, .. } = self.input {
            // The rest of the files, to their ends.
            self.read_files_to(None);
        }
        let end = self.last_event.unwrap_or(0);
        if let (Input::Topics, None) = (&self.input, &self.streams) {
            let detail =
                "no usable raw audio message in the session: it has no audio frames".to_string();
            self.report
                .emit(DiagnosticKind::AudioGap, None, None, detail);
        }
        if let (Some(streams), false) =
            (self.streams.as_mut(), matches!(self.input, Input::Unusable))
        {
            for (node, microphone) in self.microphones.iter_mut().enumerate() {
                let stream_end = microphone.ended.unwrap_or(streams.end_of(node));
                let stopped = microphone.open_gap.take().unwrap_or(stream_end);
                if stopped.saturating_add(TOLERANCE_NS) < end {
                    let short = seconds(end - stopped);
                    let (topic, detail) = match self.input {
                        Input::Topics => (
                            Some(microphone.source.as_str()),
                            format!(
                                "{} has no samples from log time {stopped} on, {short:.3} s \
                                 before the session's last event: silence stands in (not \
                                 speaking there)",
                                microphone.name
                            ),
                        ),
                        _ => (
                            None,
                            format!(
                                "{} (of {}) ends at log time {stopped}, {short:.3} s before the \
                                 session's last event: the file is shorter than the session, and \
                                 silence stands in (not speaking there)",
                                microphone.source, microphone.name
                            ),
                        ),
                    };
                    self.report
                        .emit(DiagnosticKind::AudioGap, topic, Some(stopped), detail);
                }
                streams.fill_to(node, end);
            }
            streams.finish();
            for (node, microphone) in self.microphones.iter().enumerate() {
                let topic =
                    matches!(self.input, Input::Topics).then_some(microphone.source.as_str());
                let counts = streams.hop_counts()[node];
                if counts.silent > 0 {
                    let detail = format!(
                        "{} of {} hops of {} ({}) are digital silence (exact zeros: muted, \
                         disconnected, or a gap's filling)",
                        counts.silent, counts.hops, microphone.name, microphone.source
                    );
                    self.report
                        .emit(DiagnosticKind::AudioSilent, topic, None, detail);
                }
                if counts.non_finite > 0 {
                    let first = counts
                        .first_non_finite
                        .map(|sample| streams.time_of(sample));
                    let detail = format!(
                        "{} samples of {} ({}) are not finite numbers (NaN or infinite), the \
                         first at the log time given: read as 0",
                        counts.non_finite, microphone.name, microphone.source
                    );
                    self.report
                        .emit(DiagnosticKind::AudioNonFinite, topic, first, detail);
                }
                let clipped = streams.clipped()[node];
                if clipped > 0 {
                    let detail = format!(
                        "{clipped} samples of {} ({}) at full scale: the converter clipped, so \
                         energy reads low and pitch may be missing there",
                        microphone.name, microphone.source
                    );
                    self.report
                        .emit(DiagnosticKind::AudioClipped, topic, None, detail);
                }
            }
        }
        self.drain(Some(LogTime::MAX), sink);
        while let Some(event) = self.waiting.pop_front() {
            self.pass_on(event, sink);
        }
    }
}

/// Typed samples must be whole frames of the stream's channels.
fn whole_frames(samples: usize, channels: usize) -> Result<(), String> {
    if channels == 0 || !samples.is_multiple_of(channels) {
        return Err(format!(
            "{samples} samples are not whole frames of {channels} channel(s)"
        ));
    }
    Ok(())
}

fn seconds(ns: u64) -> f64 {
    ns as f64 / 1e9
}

/// A [`Sink`] that puts the raw-audio stage (when there is one) before `sink`.
pub(super) struct WithAudio<'s, S> {
    pub(super) audio: Option<&'s mut RawAudioStage>,
    pub(super) sink: &'s mut S,
}

impl<S: Sink> Sink for WithAudio<'_, S> {
    fn event(&mut self, event: Event) {
        match &mut self.audio {
            Some(audio) => audio.event(event, &mut *self.sink),
            None => self.sink.event(event),
        }
    }

    fn clock(&mut self, now: LogTime) {
        match &mut self.audio {
            Some(audio) => audio.clock(now, &mut *self.sink),
            None => self.sink.clock(now),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{AudioFrame, DecisionReason};
    use crate::record::topic_map::TopicMap;

    const MS: u64 = 1_000_000;

    fn stage() -> RawAudioStage {
        let map = TopicMap::parse(
            "t.toml",
            "[session]\nparticipants = [\"a\", \"b\"]\n[audio]\ntopic = \"/m/{participant}\"\n\
             sample_rate = 16000\nformat = \"S16LE\"\n",
        )
        .unwrap();
        let session = SessionInfo {
            session_id: "s".into(),
            ..map.session.clone()
        };
        RawAudioStage::new(
            Path::new("rec.mcap"),
            map.audio.as_ref().unwrap(),
            &session,
            |id| format!("/m/{id}"),
        )
    }

    /// 100 ms of a microphone, ending at `end`.
    fn block(node: usize, end: LogTime) -> RawAudio {
        let samples = (0..1600).map(|i| 0.1 * (i as f32 * 0.05).sin()).collect();
        RawAudio {
            node,
            time: Some(end),
            pcm: Pcm::Floats(samples),
        }
    }

    fn decision(at: LogTime) -> Event {
        Event {
            log_time: at,
            kind: EventKind::DecisionPoint {
                reason: DecisionReason::RobotTurn,
            },
        }
    }

    fn is_frame(event: &Event) -> bool {
        matches!(event.kind, EventKind::Audio(_))
    }

    #[test]
    fn frames_and_events_go_on_in_log_time_order_whatever_comes_first() {
        let mut stage = stage();
        let mut out = Vec::new();
        let mut sink = |event: Event| out.push(event);
        // An event before any audio waits for it.
        stage.event(decision(5 * MS), &mut sink);
        // Microphone 0 runs 200 ms ahead of microphone 1; events come in between.
        for k in 1..=10u64 {
            stage.samples(block(0, k * 100 * MS), "/m/a", k * 100 * MS, &mut sink);
            if k > 2 {
                stage.samples(
                    block(1, (k - 2) * 100 * MS),
                    "/m/b",
                    k * 100 * MS,
                    &mut sink,
                );
            }
            stage.event(decision(k * 100 * MS - 50 * MS), &mut sink);
        }
        for k in 9..=10u64 {
            stage.samples(block(1, k * 100 * MS), "/m/b", k * 100 * MS, &mut sink);
        }
        stage.finish(&mut sink);
        let times: Vec<LogTime> = out.iter().map(|e| e.log_time).collect();
        assert!(times.windows(2).all(|w| w[0] <= w[1]), "{times:?}");
        // One second of audio from log time 0: 100 hops of two microphones; 11 events.
        assert_eq!(out.iter().filter(|e| is_frame(e)).count(), 200);
        assert_eq!(out.iter().filter(|e| !is_frame(e)).count(), 11);
        assert_eq!(stage.into_diagnostics().summaries().count(), 0);
    }

    #[test]
    fn a_microphone_that_starts_late_does_not_read_the_room_as_speech() {
        // Both microphones hear only the room (−60 dBFS); b's messages start a second after
        // a's, so its stream begins with a second of silence filled in. That silence is no
        // noise floor: taken as one, the room would read 60 dB over it, speech for seconds.
        let mut stage = stage();
        let mut rng = crate::rng::Rng::new(1);
        let mut room = |node: usize, end: LogTime| {
            let samples = (0..1600)
                .map(|_| rng.range(-0.0017, 0.0017) as f32)
                .collect();
            RawAudio {
                node,
                time: Some(end),
                pcm: Pcm::Floats(samples),
            }
        };
        let mut out = Vec::new();
        for k in 1..=60u64 {
            let mut sink = |event: Event| out.push(event);
            stage.samples(room(0, k * 100 * MS), "/m/a", k * 100 * MS, &mut sink);
            if k > 10 {
                stage.samples(room(1, k * 100 * MS), "/m/b", k * 100 * MS, &mut sink);
            }
        }
        stage.finish(&mut |event: Event| out.push(event));
        let frames: Vec<AudioFrame> = (out.iter())
            .filter_map(|event| match event.kind {
                EventKind::Audio(frame) => Some(frame),
                _ => None,
            })
            .collect();
        assert_eq!(frames.len(), 2 * 600);
        let speaking: Vec<&AudioFrame> = frames.iter().filter(|f| f.speaking).collect();
        assert!(speaking.is_empty(), "{} frames speak", speaking.len());
    }

    #[test]
    fn samples_that_are_not_finite_are_a_loss_named_by_topic_and_time() {
        // Blocks of 100 ms (1600 samples) from log time 0; microphone b's fourth block has a NaN
        // at its 800th sample: 300 ms + 800 / 16 kHz = 350 ms into the session.
        let mut stage = stage();
        let mut out = Vec::new();
        for k in 1..=10u64 {
            let mut sink = |event: Event| out.push(event);
            stage.samples(block(0, k * 100 * MS), "/m/a", k * 100 * MS, &mut sink);
            let mut samples = block(1, k * 100 * MS);
            if let (4, Pcm::Floats(values)) = (k, &mut samples.pcm) {
                values[800] = f32::NAN;
            }
            stage.samples(samples, "/m/b", k * 100 * MS, &mut sink);
        }
        stage.finish(&mut |event: Event| out.push(event));
        let diagnostics = stage.into_diagnostics();
        let summary = (diagnostics.summaries())
            .find(|summary| summary.kind == DiagnosticKind::AudioNonFinite)
            .expect("an audio_non_finite diagnostic");
        assert_eq!(summary.count, 1);
        assert_eq!(summary.first.topic.as_deref(), Some("/m/b"));
        assert_eq!(summary.first.log_time, Some(350 * MS));
    }

    #[test]
    fn a_microphone_that_stops_holds_the_events_back_no_longer_than_the_lag() {
        let mut stage = stage();
        let mut out: Vec<Event> = Vec::new();
        for k in 1..=50u64 {
            let mut sink = |event: Event| out.push(event);
            stage.samples(block(0, k * 100 * MS), "/m/a", k * 100 * MS, &mut sink);
            if k <= 2 {
                stage.samples(block(1, k * 100 * MS), "/m/b", k * 100 * MS, &mut sink);
            }
            stage.event(decision(k * 100 * MS), &mut sink);
        }
        // By the event at 5 s, every event up to about 4 s has gone on: the lag, once the
        // first 2 s (the voice activity's look-ahead) are out.
        let latest = out
            .iter()
            .filter(|e| !is_frame(e))
            .map(|e| e.log_time)
            .max()
            .unwrap();
        assert!(latest >= 3_900 * MS, "{latest}");
        stage.finish(&mut |event: Event| out.push(event));
        let times: Vec<LogTime> = out.iter().map(|e| e.log_time).collect();
        assert!(times.windows(2).all(|w| w[0] <= w[1]));
        let diagnostics = stage.into_diagnostics();
        assert_eq!(diagnostics.count(DiagnosticKind::AudioGap), 1);
        assert_eq!(diagnostics.count(DiagnosticKind::AudioSilent), 1);
    }
}
