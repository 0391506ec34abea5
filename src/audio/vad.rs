//! Voice activity of close-talk microphones, robust to cross-talk.
//!
//! Each microphone hears its wearer loudly and the neighbours faintly (the paper's rig and every
//! lapel or headset setup). An energy detector alone would call a silent wearer "speaking"
//! whenever a neighbour talks, which would corrupt every speech share downstream. So a hop is
//! speech on microphone i when both hold:
//!
//! - **above its own noise floor**: i's energy is at least `onset_db` over i's floor, a running
//!   minimum that follows the level down at once and creeps back up slowly (`floor_rise_db` per
//!   second), so that it tracks a changing room but not speech;
//! - **not a neighbour's bleed**: i's level over its floor is within `crosstalk_db` of the
//!   loudest microphone's level over its floor in the same hop. Bleed arrives attenuated by the
//!   distance (typically 10–20 dB); two people talking at once are each near the top on their own
//!   microphone, so overlapping speech is kept.
//!
//! A decision then holds for `hangover` seconds after the last speech hop, which bridges the
//! short dips between syllables (as WebRTC's VAD and most others do).

use serde::{Deserialize, Serialize};

/// Parameters of the detector (recorded in a dataset's manifest with the rest of the extraction).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VadConfig {
    /// dB over the noise floor for a hop to count as speech.
    pub onset_db: f64,
    /// How far below the loudest microphone (each over its own floor) a hop may be and still be
    /// the wearer's own speech rather than a neighbour's.
    pub crosstalk_db: f64,
    /// How fast the noise floor may rise, in dB per second.
    pub floor_rise_db: f64,
    /// Seconds a speech decision is held after the last speech hop.
    pub hangover: f64,
}

impl Default for VadConfig {
    fn default() -> Self {
        VadConfig {
            onset_db: 12.0,
            crosstalk_db: 8.0,
            floor_rise_db: 3.0,
            hangover: 0.10,
        }
    }
}

/// The detector's state for a set of microphones, hop by hop.
#[derive(Debug, Clone)]
pub struct VoiceActivity {
    config: VadConfig,
    floor_rise_per_hop: f64,
    hangover_hops: u32,
    microphones: Vec<MicrophoneState>,
    /// Each microphone's level over its floor in the hop being decided.
    levels: Vec<f64>,
}

#[derive(Debug, Clone, Copy)]
struct MicrophoneState {
    /// `None` before the first hop.
    floor: Option<f64>,
    /// Hops left in the current hangover.
    held: u32,
}

impl VoiceActivity {
    pub fn new(microphones: usize, hop_seconds: f64, config: VadConfig) -> VoiceActivity {
        let hangover_hops = (config.hangover / hop_seconds).round().max(0.0) as u32;
        VoiceActivity {
            floor_rise_per_hop: config.floor_rise_db * hop_seconds,
            hangover_hops,
            config,
            microphones: vec![
                MicrophoneState {
                    floor: None,
                    held: 0
                };
                microphones
            ],
            levels: vec![0.0; microphones],
        }
    }

    /// Decides one hop: `energies[i]` is microphone i's energy (dBFS) in the hop; the decisions
    /// are written to `speaking`.
    pub fn decide(&mut self, energies: &[f64], speaking: &mut [bool]) {
        let mut loudest = f64::NEG_INFINITY;
        for ((state, &energy), level) in self
            .microphones
            .iter_mut()
            .zip(energies)
            .zip(&mut self.levels)
        {
            let floor = match state.floor {
                None => energy,
                Some(floor) if energy < floor => energy,
                Some(floor) => floor + self.floor_rise_per_hop.min(energy - floor),
            };
            state.floor = Some(floor);
            *level = energy - floor;
            loudest = loudest.max(*level);
        }
        for ((state, decision), &level) in
            self.microphones.iter_mut().zip(speaking).zip(&self.levels)
        {
            let speech =
                level >= self.config.onset_db && level >= loudest - self.config.crosstalk_db;
            if speech {
                state.held = self.hangover_hops;
                *decision = true;
            } else if state.held > 0 {
                state.held -= 1;
                *decision = true;
            } else {
                *decision = false;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(vad: &mut VoiceActivity, hops: &[Vec<f64>]) -> Vec<Vec<bool>> {
        hops.iter()
            .map(|energies| {
                let mut speaking = vec![false; energies.len()];
                vad.decide(energies, &mut speaking);
                speaking
            })
            .collect()
    }

    fn config(hangover: f64) -> VadConfig {
        VadConfig {
            hangover,
            ..VadConfig::default()
        }
    }

    #[test]
    fn speech_over_the_floor_is_detected_and_silence_is_not() {
        let mut vad = VoiceActivity::new(1, 0.01, config(0.0));
        // Floor −70 dBFS; −50 is 20 dB over (speech), −65 only 5 dB over (not).
        let hops = vec![vec![-70.0], vec![-50.0], vec![-65.0], vec![-70.0]];
        let got = run(&mut vad, &hops);
        assert_eq!(got, vec![vec![false], vec![true], vec![false], vec![false]]);
    }

    #[test]
    fn a_neighbours_bleed_is_not_the_wearers_speech() {
        let mut vad = VoiceActivity::new(2, 0.01, config(0.0));
        // Both floors at −70. Microphone 0 speaks at −40 (30 dB over); microphone 1 hears it at
        // −55 (15 dB over: above the onset, but 15 dB below the loudest, beyond 8 dB).
        let hops = vec![vec![-70.0, -70.0], vec![-40.0, -55.0]];
        assert_eq!(run(&mut vad, &hops)[1], vec![true, false]);
    }

    #[test]
    fn two_people_talking_at_once_are_both_kept() {
        let mut vad = VoiceActivity::new(2, 0.01, config(0.0));
        let hops = vec![vec![-70.0, -72.0], vec![-40.0, -45.0]];
        // 30 and 27 dB over their floors: within 8 dB of each other.
        assert_eq!(run(&mut vad, &hops)[1], vec![true, true]);
    }

    #[test]
    fn the_hangover_holds_a_decision_for_its_length() {
        // 0.03 s at 10 ms hops = 3 hops held after the last speech hop.
        let mut vad = VoiceActivity::new(1, 0.01, config(0.03));
        let mut hops = vec![vec![-70.0], vec![-40.0]];
        hops.extend(std::iter::repeat_n(vec![-70.0], 5));
        let got: Vec<bool> = run(&mut vad, &hops).into_iter().map(|h| h[0]).collect();
        assert_eq!(got, vec![false, true, true, true, true, false, false]);
    }

    #[test]
    fn the_floor_rises_slowly_so_long_speech_stays_speech() {
        // 3 dB/s at 10 ms hops: after 2 s of speech at −40 the floor has risen 6 dB from −70.
        let mut vad = VoiceActivity::new(1, 0.01, config(0.0));
        let mut hops = vec![vec![-70.0]];
        hops.extend(std::iter::repeat_n(vec![-40.0], 200));
        let got = run(&mut vad, &hops);
        assert!(got[1..].iter().all(|hop| hop[0]));
        let floor = vad.microphones[0].floor.unwrap();
        assert!((floor - (-64.0)).abs() < 1e-9, "{floor}");
    }
}
