//! Close-talk microphones at 100 Hz: each participant's voice, the bleed of everyone else's voice
//! (and the robot's loudspeaker) into their microphone, a pitch tracker and an energy-based
//! voice-activity detector whose errors (late onsets, hangover, false alarms on loud cross-talk,
//! misses on soft speech) come from the same mechanism as in a real rig.

use super::conversation::Talk;
use crate::rng::Rng;

/// One participant's voice and microphone.
#[derive(Debug, Clone)]
pub struct Voice {
    /// Speaking F0 baseline, Hz (low voices ~95–140, high voices ~170–230).
    pub f0_base: f64,
    /// Standard deviation of the slow pitch movement, semitones.
    pub pitch_range: f64,
    /// Mean speech level at the own microphone, dBFS.
    pub level: f64,
    /// Microphone noise floor, dBFS.
    pub noise_floor: f64,
    /// Voice-activity threshold, dBFS.
    pub vad_threshold: f64,
}

impl Voice {
    pub fn draw(rng: &mut Rng) -> Voice {
        let f0_base = if rng.chance(0.5) {
            rng.range(95.0, 140.0)
        } else {
            rng.range(170.0, 230.0)
        };
        let noise_floor = rng.range(-64.0, -58.0);
        Voice {
            f0_base,
            pitch_range: rng.range(1.5, 3.5),
            level: rng.range(-26.0, -19.0),
            noise_floor,
            vad_threshold: noise_floor + 25.0,
        }
    }
}

/// The robot's voice level at a microphone one metre away is its level minus this attenuation.
const ROBOT_LEVEL: f64 = -20.0;
/// Frames above the threshold before the detector switches on (30 ms).
const VAD_ATTACK: u32 = 3;
/// Frames the detector stays on after the energy fell below the threshold (200 ms).
const VAD_HANGOVER: u32 = 20;
/// Frame length, seconds.
pub const AUDIO_FRAME: f64 = 0.01;

/// One microphone's output for one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AudioSample {
    pub energy: f64,
    pub pitch: Option<f64>,
    pub speaking: bool,
}

/// What one talker produces in one frame: level at their own mouth-microphone distance, and F0
/// if the frame is voiced.
#[derive(Debug, Clone, Copy)]
struct Source {
    level: f64,
    pitch: Option<f64>,
}

/// Per-participant state that carries from frame to frame.
#[derive(Debug, Clone)]
struct TalkerState {
    /// Index of the next talk stretch not yet finished.
    cursor: usize,
    /// The stretch the state below belongs to.
    current: Option<usize>,
    syllable_phase: f64,
    syllable_rate: f64,
    level_offset: f64,
    pitch_offset: f64,
    pitch_drift: f64,
    level_noise: f64,
    vad_run: u32,
    vad_hangover: u32,
    vad_on: bool,
}

impl TalkerState {
    fn new() -> Self {
        TalkerState {
            cursor: 0,
            current: None,
            syllable_phase: 0.0,
            syllable_rate: 4.5,
            level_offset: 0.0,
            pitch_offset: 0.0,
            pitch_drift: 0.0,
            level_noise: 0.0,
            vad_run: 0,
            vad_hangover: 0,
            vad_on: false,
        }
    }
}

/// All microphones of a session.
#[derive(Debug, Clone)]
pub struct Microphones {
    voices: Vec<Voice>,
    /// `crosstalk[i][j]`: dB by which talker j is quieter in microphone i than in their own.
    crosstalk: Vec<Vec<f64>>,
    /// dB by which the robot's voice is quieter than `ROBOT_LEVEL` in microphone i.
    robot_attenuation: Vec<f64>,
    talkers: Vec<TalkerState>,
    robot_cursor: usize,
    rng: Rng,
    /// What each participant produced in the latest frame (for the raw audio written from it).
    sources: Vec<Option<Source>>,
}

impl Microphones {
    /// Microphones for participants seated at `seats` (x, y metres), with the robot at `robot`.
    pub fn new(voices: Vec<Voice>, seats: &[[f64; 2]], robot: [f64; 2], mut rng: Rng) -> Self {
        let n = voices.len();
        let distance =
            |a: [f64; 2], b: [f64; 2]| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
        let crosstalk = (0..n)
            .map(|i| {
                (0..n)
                    .map(|j| {
                        if i == j {
                            0.0
                        } else {
                            // Headset microphones reject a neighbour's voice by ~25–30 dB.
                            24.0 + 6.0 * distance(seats[i], seats[j]) + rng.gaussian(0.0, 1.5)
                        }
                    })
                    .collect()
            })
            .collect();
        let robot_attenuation = (0..n)
            .map(|i| 18.0 + 4.0 * distance(seats[i], robot) + rng.gaussian(0.0, 1.5))
            .collect();
        Microphones {
            talkers: vec![TalkerState::new(); n],
            voices,
            crosstalk,
            robot_attenuation,
            robot_cursor: 0,
            rng,
            sources: vec![None; n],
        }
    }

    /// One frame of every microphone at time `t` (seconds), given everyone's planned talk and
    /// the robot's speech.
    pub fn frame(
        &mut self,
        t: f64,
        talk: &[Vec<Talk>],
        robot_speech: &[(f64, f64)],
    ) -> Vec<AudioSample> {
        let n = self.voices.len();
        let sources: Vec<Option<Source>> = (0..n)
            .map(|i| self.source(i, t, talk.get(i).map_or(&[][..], |v| v.as_slice())))
            .collect();
        while self.robot_cursor < robot_speech.len() && robot_speech[self.robot_cursor].1 <= t {
            self.robot_cursor += 1;
        }
        self.sources.clone_from(&sources);
        let robot_speaks = robot_speech
            .get(self.robot_cursor)
            .is_some_and(|(start, end)| *start <= t && t < *end);

        (0..n)
            .map(|i| {
                let voice = &self.voices[i];
                let mut power = db_to_power(voice.noise_floor + self.rng.gaussian(0.0, 1.0));
                let mut loudest_bleed: Option<(f64, Option<f64>)> = None;
                for (j, source) in sources.iter().enumerate() {
                    let Some(source) = source else { continue };
                    let level = source.level - self.crosstalk[i][j];
                    power += db_to_power(level);
                    if j != i && loudest_bleed.is_none_or(|(l, _)| level > l) {
                        loudest_bleed = Some((level, source.pitch));
                    }
                }
                if robot_speaks {
                    let envelope = 4.0 * (std::f64::consts::TAU * 4.0 * t).sin();
                    power += db_to_power(ROBOT_LEVEL + envelope - self.robot_attenuation[i]);
                }
                let energy = 10.0 * power.log10();
                let own_pitch = sources[i].and_then(|s| s.pitch);
                let pitch = match (own_pitch, loudest_bleed) {
                    (Some(p), _) => Some(p),
                    // The tracker sometimes locks onto a loud neighbour's voice.
                    (None, Some((level, Some(p)))) if level > -46.0 && self.rng.chance(0.15) => {
                        Some(p)
                    }
                    _ => None,
                };
                let speaking = vad_step(&mut self.talkers[i], energy > voice.vad_threshold);
                AudioSample {
                    energy: round_to(energy, 100.0),
                    pitch: pitch.map(|p| round_to(p, 10.0)),
                    speaking,
                }
            })
            .collect()
    }

    /// What each participant produced in the latest frame: their level at their own microphone
    /// (dBFS) and F0 (`None` when unvoiced); `None` when they are silent.
    pub fn sources(&self) -> impl Iterator<Item = Option<(f64, Option<f64>)>> + '_ {
        self.sources
            .iter()
            .map(|source| source.map(|s| (s.level, s.pitch)))
    }

    /// dB by which talker `talker` is quieter in microphone `microphone` than in their own.
    pub fn bleed_db(&self, microphone: usize, talker: usize) -> f64 {
        self.crosstalk[microphone][talker]
    }

    /// Microphone `microphone`'s noise floor, dBFS.
    pub fn noise_floor(&self, microphone: usize) -> f64 {
        self.voices[microphone].noise_floor
    }

    /// What participant `i` produces at time `t`.
    fn source(&mut self, i: usize, t: f64, talk: &[Talk]) -> Option<Source> {
        let state = &mut self.talkers[i];
        while state.cursor < talk.len() && talk[state.cursor].end <= t {
            state.cursor += 1;
        }
        let stretch = talk.get(state.cursor).filter(|s| s.start <= t)?;
        let voice = &self.voices[i];
        let rng = &mut self.rng;
        if state.current != Some(state.cursor) {
            state.current = Some(state.cursor);
            state.syllable_rate = rng.range(3.5, 5.5);
            state.syllable_phase = rng.range(0.0, std::f64::consts::TAU);
            // Each spurt has its own loudness and arousal (pitch register); backchannels are
            // softer and shorter.
            state.level_offset =
                rng.gaussian(0.0, 2.0) - if stretch.backchannel { 5.0 } else { 0.0 };
            state.pitch_offset = rng.gaussian(0.0, 1.2 * voice.pitch_range / 2.5);
        }
        state.syllable_phase += std::f64::consts::TAU * state.syllable_rate * AUDIO_FRAME;
        let envelope = state.syllable_phase.sin();
        state.level_noise = 0.8 * state.level_noise + rng.gaussian(0.0, 0.9);
        let since_start = t - stretch.start;
        let until_end = stretch.end - t;
        // 40 ms fade in and out at the spurt's edges.
        let edge = (since_start.min(until_end) / 0.04).min(1.0);
        let level = voice.level + state.level_offset + 5.0 * envelope + state.level_noise
            - 12.0 * (1.0 - edge);

        state.pitch_drift = 0.95 * state.pitch_drift + rng.gaussian(0.0, 0.3 * voice.pitch_range);
        let progress = since_start / (stretch.end - stretch.start).max(AUDIO_FRAME);
        // Declination: pitch falls by about 2 semitones across a spurt.
        let semitones = state.pitch_offset + state.pitch_drift + 1.0 - 2.0 * progress;
        let voiced = envelope > -0.5 && rng.chance(0.92);
        let pitch = voiced.then(|| {
            let f0 = voice.f0_base * (semitones / 12.0).exp2();
            // Occasional octave errors of the pitch tracker.
            match rng.uniform() {
                u if u < 0.002 => f0 / 2.0,
                u if u < 0.004 => f0 * 2.0,
                _ => f0,
            }
        });
        Some(Source { level, pitch })
    }
}

/// One frame of the energy-based voice-activity detector: on after `VAD_ATTACK` frames above the
/// threshold, off `VAD_HANGOVER` frames after the energy fell below it.
fn vad_step(state: &mut TalkerState, above: bool) -> bool {
    state.vad_run = if above { state.vad_run + 1 } else { 0 };
    if state.vad_run >= VAD_ATTACK || (state.vad_on && above) {
        state.vad_on = true;
        state.vad_hangover = VAD_HANGOVER;
    } else if state.vad_on {
        if state.vad_hangover > 0 {
            state.vad_hangover -= 1;
        } else {
            state.vad_on = false;
        }
    }
    state.vad_on
}

fn db_to_power(db: f64) -> f64 {
    10f64.powf(db / 10.0)
}

/// Round to 1/`per_unit` (e.g. 100.0 → hundredths), as the rig logs them.
pub fn round_to(value: f64, per_unit: f64) -> f64 {
    (value * per_unit).round() / per_unit
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vad_switches_on_after_the_attack_and_off_after_the_hangover() {
        let mut state = TalkerState::new();
        // Two frames above: not yet on; the third switches it on.
        assert!(!vad_step(&mut state, true));
        assert!(!vad_step(&mut state, true));
        assert!(vad_step(&mut state, true));
        // It holds for VAD_HANGOVER frames below the threshold, then goes off.
        for _ in 0..VAD_HANGOVER {
            assert!(vad_step(&mut state, false));
        }
        assert!(!vad_step(&mut state, false));
    }

    #[test]
    fn power_sum_of_two_equal_sources_is_three_db_louder() {
        let sum = 10.0 * (db_to_power(-40.0) + db_to_power(-40.0)).log10();
        assert!((sum - (-40.0 + 10.0 * 2f64.log10())).abs() < 1e-12);
        assert!((sum + 36.99).abs() < 0.01);
    }

    fn one_speaker_session(seconds: f64) -> (Vec<AudioSample>, Vec<AudioSample>, Vec<bool>) {
        let mut rng = Rng::new(11);
        let voices = vec![Voice::draw(&mut rng), Voice::draw(&mut rng)];
        let seats = [[0.7, -0.4], [0.7, 0.4]];
        let mut mics = Microphones::new(voices, &seats, [-0.9, 0.0], Rng::new(12));
        // p0 talks 2 s, pauses 1 s, and so on; p1 is silent.
        let talk0: Vec<Talk> = (0..(seconds / 3.0) as usize)
            .map(|k| Talk {
                start: 3.0 * k as f64,
                end: 3.0 * k as f64 + 2.0,
                backchannel: false,
            })
            .collect();
        let talk = vec![talk0.clone(), Vec::new()];
        let frames = (seconds / AUDIO_FRAME) as usize;
        let mut own = Vec::new();
        let mut other = Vec::new();
        let mut truth = Vec::new();
        for k in 0..frames {
            let t = k as f64 * AUDIO_FRAME;
            let samples = mics.frame(t, &talk, &[]);
            own.push(samples[0]);
            other.push(samples[1]);
            truth.push(talk0.iter().any(|s| s.start <= t && t < s.end));
        }
        (own, other, truth)
    }

    #[test]
    fn levels_and_voice_activity_are_plausible() {
        let (own, other, truth) = one_speaker_session(120.0);
        let mean = |xs: Vec<f64>| xs.iter().sum::<f64>() / xs.len().max(1) as f64;
        let speech = mean(
            own.iter()
                .zip(&truth)
                .filter(|(_, t)| **t)
                .map(|(s, _)| s.energy)
                .collect(),
        );
        let silence = mean(
            own.iter()
                .zip(&truth)
                .filter(|(_, t)| !**t)
                .map(|(s, _)| s.energy)
                .collect(),
        );
        let bleed = mean(
            other
                .iter()
                .zip(&truth)
                .filter(|(_, t)| **t)
                .map(|(s, _)| s.energy)
                .collect(),
        );
        assert!((-30.0..=-15.0).contains(&speech), "speech {speech}");
        assert!((-66.0..=-55.0).contains(&silence), "silence {silence}");
        assert!((-55.0..=-38.0).contains(&bleed), "cross-talk {bleed}");

        // The detector finds most speech frames and few silent ones.
        let hits = own
            .iter()
            .zip(&truth)
            .filter(|(s, t)| **t && s.speaking)
            .count();
        let speech_frames = truth.iter().filter(|t| **t).count();
        assert!(hits as f64 / speech_frames as f64 > 0.9);
        let false_alarms = other.iter().filter(|s| s.speaking).count();
        assert!((false_alarms as f64) < 0.1 * speech_frames as f64);

        // Pitch only when voiced, within the human range.
        assert!(own
            .iter()
            .filter_map(|s| s.pitch)
            .all(|p| (40.0..=520.0).contains(&p)));
        let silent_with_pitch = own
            .iter()
            .zip(&truth)
            .filter(|(s, t)| !**t && s.pitch.is_some())
            .count();
        assert_eq!(
            silent_with_pitch, 0,
            "nobody else speaks, so no pitch in pauses"
        );
    }
}
