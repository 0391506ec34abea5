//! Raw microphone audio of a simulated session, for converting from raw audio as a rig records
//! it: per participant, a voice while they talk (glottal pulses at the frame's F0, noise when the
//! frame is unvoiced) at the frame's level, the other talkers' voices bled in as attenuated as
//! [`Microphones`] has them, and the microphone's noise floor.
//!
//! The voices follow the same plan and the same frame-by-frame sources as the features the
//! simulator writes (`tgm.AudioFeatures`), so a session converted from its raw audio should give
//! the speech shares of the one converted from its features; the robot's loudspeaker is left
//! out (the features' detector rarely hears it either).

use super::voice::Microphones;
use crate::rng::Rng;

/// Samples per second.
pub const SAMPLE_RATE: u32 = 16_000;
/// Samples per 10 ms audio frame.
pub const FRAME_SAMPLES: usize = (SAMPLE_RATE / 100) as usize;

/// Samples per AudioData message (100 ms).
pub const MESSAGE_SAMPLES: usize = FRAME_SAMPLES * 10;

/// ROS 2's `audio_common_msgs/msg/AudioData` and `AudioInfo` (audio_common), as `ros2msg` schema
/// texts.
pub const AUDIO_DATA: (&str, &str) = ("audio_common_msgs/msg/AudioData", "uint8[] data\n");
pub const AUDIO_INFO: (&str, &str) = (
    "audio_common_msgs/msg/AudioInfo",
    "uint8 channels\nuint32 sample_rate\nstring sample_format\nuint32 bitrate\nstring coding_format\n",
);

/// The CDR encapsulation header of little-endian CDR.
const CDR_LE: [u8; 4] = [0, 1, 0, 0];

/// An `AudioData` message holding `samples` as S16LE bytes.
pub fn audio_data_cdr(samples: &[i16]) -> Vec<u8> {
    let mut out = Vec::with_capacity(8 + 2 * samples.len());
    out.extend(CDR_LE);
    out.extend((2 * samples.len() as u32).to_le_bytes());
    for sample in samples {
        out.extend(sample.to_le_bytes());
    }
    out
}

/// The `AudioInfo` of the simulator's streams: one channel at [`SAMPLE_RATE`], S16LE, raw.
pub fn audio_info_cdr() -> Vec<u8> {
    let mut out = Vec::from(CDR_LE);
    // Alignment counts from the end of the encapsulation header.
    let align = |out: &mut Vec<u8>, to: usize| {
        while !(out.len() - 4).is_multiple_of(to) {
            out.push(0);
        }
    };
    let string = |out: &mut Vec<u8>, text: &str| {
        out.extend((text.len() as u32 + 1).to_le_bytes());
        out.extend(text.as_bytes());
        out.push(0);
    };
    out.push(1);
    align(&mut out, 4);
    out.extend(SAMPLE_RATE.to_le_bytes());
    align(&mut out, 4);
    string(&mut out, "S16LE");
    align(&mut out, 4);
    out.extend((SAMPLE_RATE * 16).to_le_bytes());
    string(&mut out, "wave");
    out
}

/// The glottal pulse (Rosenberg 1971) of one period at phase `phase` in [0, 1): opening for
/// 40 % of the period, closing for 16 %, closed for the rest.
fn rosenberg(phase: f64) -> f64 {
    const OPEN: f64 = 0.4;
    const CLOSE: f64 = 0.16;
    if phase < OPEN {
        0.5 * (1.0 - (std::f64::consts::PI * phase / OPEN).cos())
    } else if phase < OPEN + CLOSE {
        (std::f64::consts::PI * (phase - OPEN) / (2.0 * CLOSE)).cos()
    } else {
        0.0
    }
}

/// The pulse's mean and RMS about its mean over one period, to scale it to a level.
fn pulse_moments() -> (f64, f64) {
    const STEPS: usize = 100_000;
    let values: Vec<f64> = (0..STEPS)
        .map(|i| rosenberg(i as f64 / STEPS as f64))
        .collect();
    let mean = values.iter().sum::<f64>() / STEPS as f64;
    let variance = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / STEPS as f64;
    (mean, variance.sqrt())
}

#[derive(Debug, Clone, Copy, Default)]
struct Talker {
    /// Phase in the glottal period.
    phase: f64,
    /// Amplitude (RMS) at the end of the latest frame.
    gain: f64,
}

/// Synthesises every microphone of a session, frame by frame.
pub struct Synthesizer {
    talkers: Vec<Talker>,
    rng: Rng,
    mean: f64,
    rms: f64,
    voices: Vec<f64>,
}

impl Synthesizer {
    pub fn new(participants: usize, rng: Rng) -> Synthesizer {
        let (mean, rms) = pulse_moments();
        Synthesizer {
            talkers: vec![Talker::default(); participants],
            rng,
            mean,
            rms,
            voices: vec![0.0; participants * FRAME_SAMPLES],
        }
    }

    /// Appends one frame (10 ms) of every microphone to `out[i]`, from the sources of the frame
    /// `microphones` rendered last. Samples are 16-bit, full scale 32768.
    pub fn frame(&mut self, microphones: &Microphones, out: &mut [Vec<i16>]) {
        let n = self.talkers.len();
        for (j, source) in microphones.sources().enumerate().take(n) {
            let talker = &mut self.talkers[j];
            let (target, pitch) = match source {
                Some((level, pitch)) => (10f64.powf(level / 20.0), pitch),
                None => (0.0, None),
            };
            let start = talker.gain;
            for k in 0..FRAME_SAMPLES {
                // The level moves across the frame, so that frames join without clicks.
                let gain = start + (target - start) * (k + 1) as f64 / FRAME_SAMPLES as f64;
                let x = match pitch {
                    Some(f0) => {
                        talker.phase = (talker.phase + f0 / f64::from(SAMPLE_RATE)).fract();
                        (rosenberg(talker.phase) - self.mean) / self.rms
                    }
                    None if gain > 0.0 => self.rng.normal(),
                    None => 0.0,
                };
                self.voices[j * FRAME_SAMPLES + k] = gain * x;
            }
            talker.gain = target;
        }
        for (i, samples) in out.iter_mut().enumerate().take(n) {
            let noise = 10f64.powf(microphones.noise_floor(i) / 20.0);
            let bleeds: Vec<f64> = (0..n)
                .map(|j| 10f64.powf(-microphones.bleed_db(i, j) / 20.0))
                .collect();
            for k in 0..FRAME_SAMPLES {
                let mut x = noise * self.rng.normal();
                for (j, bleed) in bleeds.iter().enumerate() {
                    x += bleed * self.voices[j * FRAME_SAMPLES + k];
                }
                samples.push((x * 32768.0).round().clamp(-32768.0, 32767.0) as i16);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pulse_is_one_period_of_opening_and_closing() {
        assert_eq!(rosenberg(0.0), 0.0);
        assert!((rosenberg(0.4) - 1.0).abs() < 1e-12);
        assert!(rosenberg(0.56).abs() < 1e-12);
        assert_eq!(rosenberg(0.8), 0.0);
        // Mean: 0.4/2 over the opening, 0.32/π over the closing.
        let (mean, _) = pulse_moments();
        assert!(
            (mean - (0.2 + 0.32 / std::f64::consts::PI)).abs() < 1e-4,
            "{mean}"
        );
    }
}
