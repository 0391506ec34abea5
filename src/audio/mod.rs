//! Raw microphone audio → the per-participant audio features the contract's `tgm.AudioFeatures`
//! carries: energy in dBFS, F0 in Hz (none when unvoiced) and a voice-activity decision, one set
//! per participant per 10 ms hop.
//!
//! Rigs record close-talk microphones and rarely publish these features themselves; the paper's
//! own data came from such microphones and its teenager dataset used YIN energy and F0. So `tgm`
//! computes them, as the same features, so that every later stage can stay unchanged:
//!
//! - [`energy`]: RMS over a 25 ms window centred on the hop, in dBFS;
//! - [`pitch`]: YIN over a 32 ms integration window plus the longest period allowed (60–500 Hz
//!   by default);
//! - [`vad`]: an energy detector per microphone, relative to the other microphones so that a
//!   neighbour's voice bleeding into a microphone is not its wearer speaking, with a hangover;
//!   its noise floors start from the first two seconds heard and ignore the silence filled into
//!   gaps.
//!
//! [`Extractor`] streams: it keeps, per microphone, only the samples the next hop's windows still
//! need (and, at the start, the features of the voice activity's look-ahead), so memory is flat
//! in the length of the recording. The samples of all microphones must be
//! on one clock (one sample index = one instant on every microphone); [`pcm`] turns the wire and
//! file formats into such samples.

pub mod energy;
pub mod pcm;
pub mod pitch;
pub mod stream;
pub mod vad;

use pitch::Yin;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use vad::{Heard, VadConfig, VoiceActivity};

/// Everything that decides what raw audio turns into (it goes into a dataset's manifest). Read
/// back, every field must be given and none may be unknown, so a misspelt one is an error.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExtractionConfig {
    /// Identifies the algorithms (a change of method that changes outputs changes it).
    pub algorithm: String,
    /// Energy window, seconds.
    pub window: f64,
    /// Hop between feature sets, seconds.
    pub hop: f64,
    /// F0 search range, Hz.
    pub f0_min: f64,
    pub f0_max: f64,
    /// YIN's absolute threshold on the normalised difference function: the first dip below it
    /// gives the period.
    pub yin_threshold: f64,
    /// With no dip below `yin_threshold`, the deepest dip gives the period if it is below this
    /// (a voice, less periodic than a vowel); otherwise the window is unvoiced.
    pub voicing_threshold: f64,
    /// YIN's integration window, seconds (at least the longest period, `1 / f0_min`).
    pub pitch_window: f64,
    /// Below this energy (dBFS) a window is not given a pitch: YIN finds periodicity in a
    /// microphone's hum as readily as in a voice.
    pub pitch_min_energy: f64,
    pub vad: VadConfig,
}

/// The algorithm identifier of this version of the extraction.
pub const ALGORITHM: &str =
    "tgm-audio-2 (rms dBFS; yin by fft, deepest-dip fallback; relative-energy vad with hangover, \
     floor from a look-ahead, blind to filled-in silence; non-finite samples as 0)";

impl Default for ExtractionConfig {
    fn default() -> Self {
        ExtractionConfig {
            algorithm: ALGORITHM.to_owned(),
            window: 0.025,
            hop: 0.010,
            f0_min: 60.0,
            f0_max: 500.0,
            yin_threshold: 0.3,
            voicing_threshold: 0.5,
            pitch_window: 0.032,
            pitch_min_energy: -60.0,
            vad: VadConfig::default(),
        }
    }
}

/// One microphone's features for one hop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MicrophoneFeatures {
    /// dBFS over the energy window; finite.
    pub energy: f64,
    /// F0 in Hz; `None` when unvoiced.
    pub pitch: Option<f64>,
    pub speaking: bool,
}

/// The features of every microphone for one hop.
#[derive(Debug, Clone, PartialEq)]
pub struct Hop {
    /// Position of the hop (0 = the first).
    pub index: u64,
    /// The sample at the centre of the hop's windows, counted from the first sample.
    pub centre_sample: u64,
    /// `microphones[i]`: microphone i (in the order the extractor was given them).
    pub microphones: Vec<MicrophoneFeatures>,
}

/// What the extractor counted of one microphone, for the diagnostics of its channel.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct HopCounts {
    pub hops: u64,
    /// Hops whose energy window held digital silence only (exact zeros: a muted or disconnected
    /// microphone, or padding, since a live one always hears some noise).
    pub silent: u64,
    /// Samples that were not finite numbers (NaN or infinite, which only float formats can
    /// carry), read as 0: one would make its windows' energy meaningless and, taken as the
    /// quietest hop, drag the noise floor to digital silence.
    pub non_finite: u64,
    /// The first of them, counted from the first sample.
    pub first_non_finite: Option<u64>,
}

/// A streaming extractor over a fixed set of microphones sharing one sample clock.
pub struct Extractor {
    config: ExtractionConfig,
    hop_samples: u64,
    energy_window: u64,
    yin: Yin,
    vad: VoiceActivity,
    /// The shortest run of exact zeros that makes a window digital silence, in samples.
    silence_run: usize,
    /// Per microphone: the samples from `buffer_start` on that are still needed.
    buffers: Vec<VecDeque<f32>>,
    /// Per microphone: the stretches of those samples (first, end) that were filled in
    /// ([`Extractor::push_filler`]), oldest first.
    filled: Vec<VecDeque<(u64, u64)>>,
    buffer_start: u64,
    next_hop: u64,
    window: Vec<f32>,
    counts: Vec<HopCounts>,
}

impl Extractor {
    /// An extractor for `microphones` streams at `sample_rate` Hz. The configuration must be
    /// valid ([`ExtractionConfig::validate`]).
    pub fn new(microphones: usize, sample_rate: u32, config: ExtractionConfig) -> Extractor {
        let rate = f64::from(sample_rate);
        let hop_samples = ((config.hop * rate).round() as u64).max(1);
        let energy_window = ((config.window * rate).round() as u64).max(1);
        let yin = Yin::new(
            rate,
            config.f0_min,
            config.f0_max,
            config.yin_threshold,
            config.voicing_threshold,
            config.pitch_window,
        );
        let vad = VoiceActivity::new(microphones, hop_samples as f64 / rate, config.vad.clone());
        Extractor {
            silence_run: ((vad::SILENCE_RUN_SECONDS * rate).round() as usize).max(1),
            hop_samples,
            energy_window,
            yin,
            vad,
            buffers: vec![VecDeque::new(); microphones],
            filled: vec![VecDeque::new(); microphones],
            buffer_start: 0,
            next_hop: 0,
            window: Vec::new(),
            counts: vec![HopCounts::default(); microphones],
            config,
        }
    }

    /// Samples from the first one to the centre of hop `index`.
    pub(crate) fn centre_of(&self, index: u64) -> u64 {
        index * self.hop_samples + self.hop_samples / 2
    }

    /// The longest window, in samples: every window of a hop is centred on the hop.
    fn longest_window(&self) -> u64 {
        self.energy_window.max(self.yin.window_length() as u64)
    }

    /// Appends samples of one microphone and emits every hop that all microphones now cover.
    pub fn push(&mut self, microphone: usize, samples: &[f32], out: &mut Vec<Hop>) {
        if let (Some(buffer), Some(counts)) = (
            self.buffers.get_mut(microphone),
            self.counts.get_mut(microphone),
        ) {
            let first = self.buffer_start + buffer.len() as u64;
            if let Some(offset) = samples.iter().position(|sample| !sample.is_finite()) {
                counts.first_non_finite.get_or_insert(first + offset as u64);
                counts.non_finite += samples.iter().filter(|s| !s.is_finite()).count() as u64;
                buffer.extend(samples.iter().map(|&s| if s.is_finite() { s } else { 0.0 }));
            } else {
                buffer.extend(samples);
            }
        }
        self.emit_ready(out);
    }

    /// Appends `count` samples of silence that stand in for samples one microphone does not
    /// have (a gap in its stream), and emits every hop that all microphones now cover. Unlike
    /// zeros given to [`Extractor::push`], they are no measure of the microphone's noise floor
    /// ([`vad`]).
    pub fn push_filler(&mut self, microphone: usize, count: usize, out: &mut Vec<Hop>) {
        let (Some(buffer), Some(filled)) = (
            self.buffers.get_mut(microphone),
            self.filled.get_mut(microphone),
        ) else {
            return;
        };
        let first = self.buffer_start + buffer.len() as u64;
        let end = first + count as u64;
        match filled.back_mut() {
            Some(last) if last.1 == first => last.1 = end,
            _ => filled.push_back((first, end)),
        }
        buffer.extend(std::iter::repeat_n(0.0, count));
        self.emit_ready(out);
    }

    /// Samples every microphone has, from the first.
    fn available(&self) -> u64 {
        let shortest = self.buffers.iter().map(VecDeque::len).min().unwrap_or(0);
        self.buffer_start + shortest as u64
    }

    fn emit_ready(&mut self, out: &mut Vec<Hop>) {
        let half = self.longest_window().div_ceil(2);
        while self.centre_of(self.next_hop) + half <= self.available() {
            let (hop, heard) = self.hop();
            self.vad.decide(hop, heard, out);
            self.next_hop += 1;
            self.trim();
        }
    }

    /// Emits the hops whose windows reach past the last sample (with silence beyond it): the
    /// end of a recording.
    pub fn finish(&mut self, out: &mut Vec<Hop>) {
        let end = self.available();
        while self.centre_of(self.next_hop) < end {
            let (hop, heard) = self.hop();
            self.vad.decide(hop, heard, out);
            self.next_hop += 1;
        }
        self.vad.finish(out);
    }

    /// Copies `length` samples of `microphone` centred on `centre` into the scratch window,
    /// with silence before the first sample and after the last.
    fn fill_window(&mut self, microphone: usize, centre: u64, length: u64) {
        let start = centre as i64 - (length / 2) as i64;
        self.window.clear();
        let buffer = &self.buffers[microphone];
        for position in start..start + length as i64 {
            let sample = if position < self.buffer_start as i64 {
                0.0
            } else {
                buffer
                    .get((position - self.buffer_start as i64) as usize)
                    .copied()
                    .unwrap_or(0.0)
            };
            self.window.push(sample);
        }
    }

    /// What microphone `microphone`'s window of `length` samples centred on `centre` holds
    /// besides its samples (in the scratch window, [`Extractor::fill_window`]): samples filled
    /// in, or padding before the first sample or past the last, or else a run of zeros.
    fn heard(&self, microphone: usize, centre: u64, length: u64) -> Heard {
        let start = centre as i64 - (length / 2) as i64;
        let end = start + length as i64;
        let buffered = (self.buffer_start + self.buffers[microphone].len() as u64) as i64;
        let filled_in = (self.filled[microphone].iter())
            .any(|&(first, last)| (first as i64) < end && start < last as i64);
        if start < 0 || end > buffered || filled_in {
            Heard::FilledIn
        } else if has_zero_run(&self.window, self.silence_run) {
            Heard::DigitalSilence
        } else {
            Heard::Signal
        }
    }

    /// The features of the next hop, its voice activity still to be decided, and what each
    /// microphone heard in it.
    fn hop(&mut self) -> (Hop, Vec<Heard>) {
        let centre = self.centre_of(self.next_hop);
        let microphones = self.buffers.len();
        let mut features = Vec::with_capacity(microphones);
        let mut heard = Vec::with_capacity(microphones);
        for microphone in 0..microphones {
            self.fill_window(microphone, centre, self.energy_window);
            let energy = energy::rms_dbfs(&self.window);
            let counts = &mut self.counts[microphone];
            counts.hops += 1;
            if self.window.iter().all(|&x| x == 0.0) {
                counts.silent += 1;
            }
            heard.push(self.heard(microphone, centre, self.energy_window));
            let pitch = if energy >= self.config.pitch_min_energy {
                self.fill_window(microphone, centre, self.yin.window_length() as u64);
                self.yin.estimate(&self.window).f0
            } else {
                None
            };
            features.push(MicrophoneFeatures {
                energy,
                pitch,
                speaking: false,
            });
        }
        let hop = Hop {
            index: self.next_hop,
            centre_sample: centre,
            microphones: features,
        };
        (hop, heard)
    }

    /// Drops the samples no later hop's window reaches.
    fn trim(&mut self) {
        let half = self.longest_window() / 2;
        let keep_from = self.centre_of(self.next_hop).saturating_sub(half);
        if keep_from <= self.buffer_start {
            return;
        }
        let drop = keep_from - self.buffer_start;
        for buffer in &mut self.buffers {
            let count = (drop as usize).min(buffer.len());
            buffer.drain(..count);
        }
        for filled in &mut self.filled {
            while filled.front().is_some_and(|&(_, end)| end <= keep_from) {
                filled.pop_front();
            }
        }
        self.buffer_start = keep_from;
    }

    pub fn config(&self) -> &ExtractionConfig {
        &self.config
    }

    /// The index of the next hop to be emitted: the hops of the voice activity's look-ahead
    /// are not out yet.
    pub(crate) fn next_hop(&self) -> u64 {
        self.next_hop - self.vad.waiting() as u64
    }

    /// Per microphone, the hops emitted so far and how many of them were digital silence.
    pub fn hop_counts(&self) -> &[HopCounts] {
        &self.counts
    }
}

/// Whether `window` holds at least `run` exact zeros in a row.
fn has_zero_run(window: &[f32], run: usize) -> bool {
    let mut zeros = 0;
    for &sample in window {
        zeros = if sample == 0.0 { zeros + 1 } else { 0 };
        if zeros >= run {
            return true;
        }
    }
    false
}

impl ExtractionConfig {
    /// Checks every parameter (a configuration may come from a file or a manifest, not only
    /// from the defaults); the message names the one that is wrong and its valid range.
    pub fn validate(&self) -> Result<(), String> {
        if self.algorithm != ALGORITHM {
            return Err(format!(
                "algorithm {:?} is not this version's ({ALGORITHM:?})",
                self.algorithm
            ));
        }
        let checks: [(&str, f64, f64, f64); 13] = [
            ("window", self.window, 0.005, 0.5),
            ("hop", self.hop, 0.001, 0.1),
            ("f0_min", self.f0_min, 20.0, 1000.0),
            ("f0_max", self.f0_max, 40.0, 2000.0),
            ("yin_threshold", self.yin_threshold, 0.01, 1.0),
            ("voicing_threshold", self.voicing_threshold, 0.01, 1.0),
            ("pitch_window", self.pitch_window, 0.0, 0.1),
            ("pitch_min_energy", self.pitch_min_energy, -120.0, 0.0),
            ("vad.onset_db", self.vad.onset_db, 0.0, 60.0),
            ("vad.crosstalk_db", self.vad.crosstalk_db, 0.0, 60.0),
            ("vad.floor_rise_db", self.vad.floor_rise_db, 0.0, 60.0),
            ("vad.hangover", self.vad.hangover, 0.0, 2.0),
            ("vad.floor_lookahead", self.vad.floor_lookahead, 0.0, 30.0),
        ];
        for (name, value, low, high) in checks {
            if !(low..=high).contains(&value) {
                return Err(format!("{name} = {value} is outside {low}..={high}"));
            }
        }
        if self.f0_min >= self.f0_max {
            return Err(format!(
                "f0_min ({}) must be below f0_max ({})",
                self.f0_min, self.f0_max
            ));
        }
        Ok(())
    }

    /// [`ExtractionConfig::validate`], and that `sample_rate` can carry the F0 range: the
    /// shortest period must span at least four samples (f0_max ≤ rate / 4), and the rate must
    /// be one a microphone records at (8 kHz, telephone band, to 384 kHz).
    pub fn validate_for(&self, sample_rate: u32) -> Result<(), String> {
        self.validate()?;
        if !(MIN_SAMPLE_RATE..=MAX_SAMPLE_RATE).contains(&sample_rate) {
            return Err(format!(
                "a sample rate of {sample_rate} Hz is outside {MIN_SAMPLE_RATE}..={MAX_SAMPLE_RATE} Hz"
            ));
        }
        if self.f0_max > f64::from(sample_rate) / 4.0 {
            return Err(format!(
                "f0_max ({} Hz) is above a quarter of the sample rate ({sample_rate} Hz)",
                self.f0_max
            ));
        }
        Ok(())
    }
}

/// The sample rates [`ExtractionConfig::validate_for`] accepts, Hz.
pub const MIN_SAMPLE_RATE: u32 = 8_000;
pub const MAX_SAMPLE_RATE: u32 = 384_000;

#[cfg(test)]
mod tests {
    use super::*;

    fn tone(f0: f64, rate: f64, seconds: f64, amplitude: f64) -> Vec<f32> {
        (0..(rate * seconds) as usize)
            .map(|i| (amplitude * (2.0 * std::f64::consts::PI * f0 * i as f64 / rate).sin()) as f32)
            .collect()
    }

    #[test]
    fn one_hop_per_ten_milliseconds_whatever_the_chunking() {
        let rate = 16_000;
        let signal = tone(150.0, 16_000.0, 1.0, 0.3);
        let mut whole = Extractor::new(1, rate, ExtractionConfig::default());
        let mut hops = Vec::new();
        whole.push(0, &signal, &mut hops);
        whole.finish(&mut hops);
        assert_eq!(hops.len(), 100);
        let mut chunked = Extractor::new(1, rate, ExtractionConfig::default());
        let mut again = Vec::new();
        for piece in signal.chunks(77) {
            chunked.push(0, piece, &mut again);
        }
        chunked.finish(&mut again);
        assert_eq!(hops, again);
    }

    #[test]
    fn a_steady_tone_reads_its_level_and_pitch() {
        let signal = tone(200.0, 16_000.0, 0.5, 0.5);
        let mut extractor = Extractor::new(1, 16_000, ExtractionConfig::default());
        let mut hops = Vec::new();
        extractor.push(0, &signal, &mut hops);
        extractor.finish(&mut hops);
        // A hop in the middle: a 0.5-amplitude sine is 20·log10(0.5/√2) = −9.03 dBFS.
        let middle = hops[25].microphones[0];
        assert!((middle.energy + 9.03).abs() < 0.05, "{}", middle.energy);
        let pitch = middle.pitch.expect("voiced");
        assert!((pitch - 200.0).abs() < 0.5, "{pitch}");
    }

    #[test]
    fn memory_stays_at_the_windows_whatever_the_length() {
        let mut extractor = Extractor::new(2, 16_000, ExtractionConfig::default());
        let second = tone(120.0, 16_000.0, 1.0, 0.2);
        let mut hops = Vec::new();
        for _ in 0..30 {
            extractor.push(0, &second, &mut hops);
            extractor.push(1, &second, &mut hops);
            hops.clear();
        }
        let longest = extractor.longest_window() as usize;
        assert!(extractor
            .buffers
            .iter()
            .all(|b| b.len() <= longest + 16_000));
    }

    #[test]
    fn the_wearer_wins_over_the_bleed() {
        // Microphone 0's wearer speaks; microphone 1 hears it 15 dB down over the same floor.
        let rate = 16_000.0;
        let mut quiet_then_loud = vec![0.0005f32; 8000];
        quiet_then_loud.extend(tone(150.0, rate, 0.5, 0.3));
        let bleed: Vec<f32> = quiet_then_loud
            .iter()
            .map(|&x| if x.abs() > 0.0005 { x * 0.178 } else { x })
            .collect();
        let mut extractor = Extractor::new(2, 16_000, ExtractionConfig::default());
        let mut hops = Vec::new();
        extractor.push(0, &quiet_then_loud, &mut hops);
        extractor.push(1, &bleed, &mut hops);
        extractor.finish(&mut hops);
        let late = &hops[80].microphones;
        assert!(late[0].speaking && !late[1].speaking, "{late:?}");
    }

    #[test]
    fn the_defaults_are_valid_and_nonsense_is_not() {
        assert_eq!(ExtractionConfig::default().validate(), Ok(()));
        let inverted = ExtractionConfig {
            f0_min: 400.0,
            f0_max: 100.0,
            ..ExtractionConfig::default()
        };
        assert!(inverted.validate().is_err());
        let nan = ExtractionConfig {
            hop: f64::NAN,
            ..ExtractionConfig::default()
        };
        assert!(nan.validate().unwrap_err().contains("hop"));
        let other_version = ExtractionConfig {
            algorithm: "tgm-audio-0".into(),
            ..ExtractionConfig::default()
        };
        assert!(other_version.validate().unwrap_err().contains("algorithm"));
        let config = ExtractionConfig::default();
        assert_eq!(config.validate_for(16_000), Ok(()));
        // 500 Hz needs at least 2 kHz; 4 kHz is below the telephone band.
        assert!(config.validate_for(4_000).unwrap_err().contains("4000 Hz"));
        let high = ExtractionConfig {
            f0_max: 1500.0,
            ..ExtractionConfig::default()
        };
        assert!(high.validate_for(5_000).is_err());
    }

    #[test]
    fn the_configuration_round_trips_through_json_with_every_parameter_named() {
        let config = ExtractionConfig::default();
        let json = serde_json::to_value(&config).unwrap();
        for key in [
            "algorithm",
            "window",
            "hop",
            "f0_min",
            "f0_max",
            "yin_threshold",
            "voicing_threshold",
            "pitch_window",
            "pitch_min_energy",
        ] {
            assert!(json.get(key).is_some(), "{key} in {json}");
        }
        for key in [
            "onset_db",
            "crosstalk_db",
            "floor_rise_db",
            "hangover",
            "floor_lookahead",
        ] {
            assert!(json["vad"].get(key).is_some(), "vad.{key} in {json}");
        }
        assert_eq!(json["window"], 0.025);
        assert_eq!(json["hop"], 0.01);
        let back: ExtractionConfig = serde_json::from_value(json).unwrap();
        assert_eq!(back, config);
    }

    #[test]
    fn samples_that_are_not_finite_are_counted_and_read_as_zero() {
        // A 0.1-amplitude tone with a NaN at sample 8000 and an infinity at 12000: without the
        // two, every hop reads the tone's −20·log10(√2/0.1) = −23.0 dBFS, and so it does with
        // them read as 0 (one sample of 400 changes a window's energy by 0.022 dB at most, and
        // these two sit on the tone's zero crossings).
        let mut samples = tone(200.0, 16_000.0, 1.0, 0.1);
        samples[8000] = f32::NAN;
        samples[12_000] = f32::INFINITY;
        let mut extractor = Extractor::new(1, 16_000, ExtractionConfig::default());
        let mut hops = Vec::new();
        extractor.push(0, &samples[..10_000], &mut hops);
        extractor.push(0, &samples[10_000..], &mut hops);
        extractor.finish(&mut hops);
        let counts = extractor.hop_counts()[0];
        assert_eq!(
            (counts.non_finite, counts.first_non_finite),
            (2, Some(8000))
        );
        for hop in &hops[2..98] {
            let energy = hop.microphones[0].energy;
            assert!((energy + 23.01).abs() < 0.03, "hop {}: {energy}", hop.index);
        }
    }

    #[test]
    fn digital_silence_is_counted_per_microphone() {
        // Microphone 1 is silent for the first half second, then hears a tone.
        let mut late = vec![0.0f32; 8000];
        late.extend(tone(150.0, 16_000.0, 0.5, 0.1));
        let live = tone(150.0, 16_000.0, 1.0, 0.1);
        let mut extractor = Extractor::new(2, 16_000, ExtractionConfig::default());
        let mut hops = Vec::new();
        extractor.push(0, &live, &mut hops);
        extractor.push(1, &late, &mut hops);
        extractor.finish(&mut hops);
        let counts = extractor.hop_counts();
        assert_eq!(
            counts[0],
            HopCounts {
                hops: 100,
                silent: 0,
                ..HopCounts::default()
            }
        );
        // Hops whose 25 ms window ends before sample 8000: centres up to 8000 − 200, i.e.
        // hops 0..=48 (hop k is centred on 160k + 80).
        assert_eq!(
            counts[1],
            HopCounts {
                hops: 100,
                silent: 49,
                ..HopCounts::default()
            }
        );
    }
}
