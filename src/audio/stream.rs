//! Microphone streams on the log clock: blocks of samples stamped with the log time of their
//! first sample (an `AudioData` message, a stretch of a WAV file) laid on one sample clock for the
//! [`Extractor`], whose cross-talk-robust voice activity needs every microphone at each hop.
//!
//! Within a stream the sample count is the clock (log times jitter by a message's transport
//! delay; samples do not), so a block that starts within [`TOLERANCE`] of where the stream is
//! goes on as it is. A block that starts later leaves a gap, filled with digital silence (the
//! extractor needs the microphone at every hop; the silence reads as not speaking, leaves the
//! microphone's noise floor alone, and the caller reports it); one that starts earlier overlaps
//! samples already given (the silence of a gap declared while the stream was missing), and its
//! overlapping samples are dropped.
//!
//! Hops are handed out as [`Frame`]s, the contract's audio frames at the log time of each hop's
//! centre, as soon as every microphone covers the hop's windows: memory is the extractor's
//! windows and the samples of the slowest microphone's lag.

use super::{ExtractionConfig, Extractor, Hop, HopCounts};
use crate::model::{AudioFrame, LogTime};

/// How far a block may start from where its stream is before it counts as a gap or an overlap.
pub const TOLERANCE_NS: u64 = 100_000_000;

/// Samples of silence filled in at a time, so that hops go out as the gap is filled.
const SILENCE_BLOCK: usize = 4096;

/// How a block lined up with its stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Alignment {
    /// Within the tolerance: the samples follow the stream's last one.
    InStep,
    /// The block starts this many samples after the stream's end: they were filled with silence.
    Gap(u64),
    /// The block starts this many samples before the stream's end (or before the streams'
    /// origin): they were dropped.
    Overlap(u64),
}

/// One microphone's audio frame at one hop, at the log time of the hop's centre.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    pub log_time: LogTime,
    pub frame: AudioFrame,
}

/// The microphones of one session on one sample clock.
pub struct Streams {
    rate: u32,
    extractor: Extractor,
    /// The log time of sample 0 of every stream: the first block's first sample.
    origin: Option<LogTime>,
    /// Per microphone: samples given to the extractor (real ones and silence).
    positions: Vec<u64>,
    /// Per microphone: samples at full scale.
    clipped: Vec<u64>,
    hops: Vec<Hop>,
}

impl Streams {
    /// Streams of `microphones` at `rate` Hz; `config` must be valid for the rate
    /// ([`ExtractionConfig::validate_for`]).
    pub fn new(microphones: usize, rate: u32, config: ExtractionConfig) -> Streams {
        Streams {
            rate,
            extractor: Extractor::new(microphones, rate, config),
            origin: None,
            positions: vec![0; microphones],
            clipped: vec![0; microphones],
            hops: Vec::new(),
        }
    }

    pub fn rate(&self) -> u32 {
        self.rate
    }

    /// The log time of sample 0, once a block has come (or [`Streams::start_at`] set it).
    pub fn origin(&self) -> Option<LogTime> {
        self.origin
    }

    /// Puts sample 0 at `origin` (a WAV file's first sample); only before any block.
    pub fn start_at(&mut self, origin: LogTime) {
        self.origin.get_or_insert(origin);
    }

    /// The log time of sample `sample`.
    pub fn time_of(&self, sample: u64) -> LogTime {
        let origin = self.origin.unwrap_or(0);
        let offset = u128::from(sample) * 1_000_000_000 / u128::from(self.rate);
        origin.saturating_add(u64::try_from(offset).unwrap_or(u64::MAX))
    }

    /// The sample at log time `time` (0 before the origin).
    pub fn sample_at(&self, time: LogTime) -> u64 {
        let since = time.saturating_sub(self.origin.unwrap_or(time));
        let samples = u128::from(since) * u128::from(self.rate) / 1_000_000_000;
        u64::try_from(samples).unwrap_or(u64::MAX)
    }

    /// The log time just after microphone `microphone`'s last sample.
    pub fn end_of(&self, microphone: usize) -> LogTime {
        self.time_of(self.positions[microphone])
    }

    /// The earliest end of any stream.
    pub fn slowest_end(&self) -> LogTime {
        let slowest = self.positions.iter().copied().min().unwrap_or(0);
        self.time_of(slowest)
    }

    /// Appends a block whose first sample is at log time `first` to microphone `microphone`,
    /// lined up as the module says, and extracts every hop now covered.
    pub fn push(&mut self, microphone: usize, first: LogTime, samples: &[f32]) -> Alignment {
        let origin = *self.origin.get_or_insert(first);
        let tolerance = self.samples_in(TOLERANCE_NS);
        let position = self.positions[microphone];
        let alignment = if first < origin {
            Alignment::Overlap(self.samples_in(origin - first) + position)
        } else {
            let start = self.sample_at(first);
            if start > position + tolerance {
                Alignment::Gap(start - position)
            } else if start + tolerance < position {
                Alignment::Overlap(position - start)
            } else {
                Alignment::InStep
            }
        };
        let samples = match alignment {
            Alignment::Gap(missing) => {
                self.fill(microphone, missing);
                samples
            }
            Alignment::Overlap(early) => &samples[(early as usize).min(samples.len())..],
            Alignment::InStep => samples,
        };
        self.clipped[microphone] += (samples.iter())
            .filter(|x| x.is_finite() && x.abs() >= 1.0)
            .count() as u64;
        self.positions[microphone] += samples.len() as u64;
        self.extractor.push(microphone, samples, &mut self.hops);
        alignment
    }

    /// Fills microphone `microphone` with silence up to log time `time`; returns the samples
    /// filled (0 when it already reaches `time`).
    pub fn fill_to(&mut self, microphone: usize, time: LogTime) -> u64 {
        if self.origin.is_none() {
            return 0;
        }
        let target = self.sample_at(time);
        let missing = target.saturating_sub(self.positions[microphone]);
        self.fill(microphone, missing);
        missing
    }

    fn fill(&mut self, microphone: usize, mut count: u64) {
        self.positions[microphone] += count;
        while count > 0 {
            let take = (count as usize).min(SILENCE_BLOCK);
            self.extractor.push_filler(microphone, take, &mut self.hops);
            count -= take as u64;
        }
    }

    /// Samples in `ns` nanoseconds.
    fn samples_in(&self, ns: u64) -> u64 {
        (u128::from(ns) * u128::from(self.rate) / 1_000_000_000) as u64
    }

    /// The log time of the next hop to come: every frame before it has been handed out.
    pub fn next_hop_time(&self) -> LogTime {
        self.time_of(self.extractor.centre_of(self.extractor.next_hop()))
    }

    /// Emits the hops that reach past the streams' ends (with silence beyond them).
    pub fn finish(&mut self) {
        self.extractor.finish(&mut self.hops);
    }

    /// Hands out the frames of the hops extracted so far, in time order (each hop's microphones
    /// in node order).
    pub fn drain(&mut self, mut out: impl FnMut(Frame)) {
        for hop in std::mem::take(&mut self.hops) {
            let log_time = self.time_of(hop.centre_sample);
            for (participant, features) in hop.microphones.iter().enumerate() {
                out(Frame {
                    log_time,
                    frame: AudioFrame {
                        participant,
                        energy: features.energy,
                        pitch: features.pitch,
                        speaking: features.speaking,
                    },
                });
            }
        }
    }

    /// Per microphone, the hops so far and how many were digital silence.
    pub fn hop_counts(&self) -> &[HopCounts] {
        self.extractor.hop_counts()
    }

    /// Per microphone, the samples at full scale (±1.0 or beyond).
    pub fn clipped(&self) -> &[u64] {
        &self.clipped
    }

    pub fn config(&self) -> &ExtractionConfig {
        self.extractor.config()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const RATE: u32 = 16_000;

    fn tone(samples: usize, amplitude: f32) -> Vec<f32> {
        (0..samples)
            .map(|i| amplitude * (i as f32 * 0.06).sin())
            .collect()
    }

    fn frames(streams: &mut Streams) -> Vec<Frame> {
        let mut out = Vec::new();
        streams.drain(|frame| out.push(frame));
        out
    }

    #[test]
    fn a_hop_is_at_the_log_time_of_its_centre() {
        let mut streams = Streams::new(1, RATE, ExtractionConfig::default());
        // 1 s of samples from log time 5 s: hop k is centred on 5 s + (k + ½)·10 ms.
        streams.push(0, 5_000_000_000, &tone(16_000, 0.3));
        streams.finish();
        let out = frames(&mut streams);
        assert_eq!(out.len(), 100);
        assert_eq!(out[0].log_time, 5_005_000_000);
        assert_eq!(out[99].log_time, 5_995_000_000);
    }

    #[test]
    fn jitter_within_the_tolerance_follows_the_sample_clock() {
        let mut streams = Streams::new(1, RATE, ExtractionConfig::default());
        // Blocks of 20 ms whose stamps wander by ±30 ms: samples are appended as they come.
        for (block, jitter) in [0i64, 30, -30, 10, 0].iter().enumerate() {
            let stamp = (block as i64 * 20 + 100 + jitter) as u64 * 1_000_000;
            let alignment = streams.push(0, stamp, &tone(320, 0.3));
            assert_eq!(alignment, Alignment::InStep, "block {block}");
        }
        assert_eq!(streams.end_of(0), 130_000_000 + 100_000_000 - 30_000_000);
    }

    #[test]
    fn a_late_block_leaves_a_gap_of_silence_and_an_early_one_is_trimmed() {
        let mut streams = Streams::new(1, RATE, ExtractionConfig::default());
        streams.push(0, 0, &tone(1600, 0.3));
        // 100 ms of samples, then the next block at 600 ms: a gap of 500 ms = 8000 samples.
        assert_eq!(
            streams.push(0, 600_000_000, &tone(1600, 0.3)),
            Alignment::Gap(8000)
        );
        assert_eq!(streams.end_of(0), 700_000_000);
        // A block stamped 200 ms before the end: its first 3200 samples are dropped.
        assert_eq!(
            streams.push(0, 500_000_000, &tone(6400, 0.3)),
            Alignment::Overlap(3200)
        );
        assert_eq!(streams.end_of(0), 900_000_000);
        streams.finish();
        let out = frames(&mut streams);
        // Hops inside the gap (from 100 to 600 ms) are digital silence.
        let silent = out
            .iter()
            .filter(|f| f.frame.energy == crate::audio::energy::SILENCE_DBFS)
            .count();
        assert!((40..=50).contains(&silent), "{silent}");
    }

    /// The defaults without the voice activity's look-ahead, so that hops come out as soon as
    /// the microphones cover them.
    fn without_look_ahead() -> ExtractionConfig {
        let mut config = ExtractionConfig::default();
        config.vad.floor_lookahead = 0.0;
        config
    }

    #[test]
    fn hops_wait_for_the_slowest_microphone() {
        let mut streams = Streams::new(2, RATE, without_look_ahead());
        streams.push(0, 0, &tone(16_000, 0.3));
        assert!(frames(&mut streams).is_empty());
        assert_eq!(streams.next_hop_time(), 5_000_000);
        streams.push(1, 0, &tone(8_000, 0.3));
        let out = frames(&mut streams);
        // Half a second of microphone 1: the hops whose windows (49 ms at 60 Hz) end by then.
        assert!(!out.is_empty() && out.len().is_multiple_of(2));
        assert!(out.last().unwrap().log_time < 500_000_000);
        assert!(streams.next_hop_time() > 450_000_000);
        // Microphone 1 silent to 1 s: every hop to there is out.
        assert_eq!(streams.fill_to(1, 1_000_000_000), 8_000);
        streams.finish();
        assert_eq!(out.len() + frames(&mut streams).len(), 200);
        assert_eq!(streams.slowest_end(), 1_000_000_000);
    }

    #[test]
    fn the_first_two_seconds_come_out_together_once_heard() {
        // The default look-ahead is 2 s: 200 hops wait, and the next hop to come stays the
        // first, until both microphones cover hop 199's windows: centre sample 199·160 + 80 =
        // 31,920, the longest window (49 ms, 784 samples) 392 either side, so 32,312 samples.
        // 32,400 samples do not reach hop 200's (32,472).
        let mut streams = Streams::new(2, RATE, ExtractionConfig::default());
        streams.push(0, 0, &tone(32_000, 0.3));
        streams.push(1, 0, &tone(32_000, 0.3));
        assert!(frames(&mut streams).is_empty());
        assert_eq!(streams.next_hop_time(), 5_000_000);
        streams.push(0, 2_000_000_000, &tone(400, 0.3));
        streams.push(1, 2_000_000_000, &tone(400, 0.3));
        let out = frames(&mut streams);
        assert_eq!(out.len(), 2 * 200);
        assert_eq!(streams.next_hop_time(), 2_005_000_000);
    }

    #[test]
    fn samples_at_full_scale_are_counted() {
        let mut streams = Streams::new(1, RATE, ExtractionConfig::default());
        streams.push(0, 0, &[0.5, 1.0, -1.0, -0.99, 1.5]);
        assert_eq!(streams.clipped(), &[3]);
    }
}
