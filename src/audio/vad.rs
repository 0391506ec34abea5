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
//!
//! Two things a running minimum gets wrong, and what is done about them:
//!
//! - **A wearer already speaking when the recording starts.** Started from the first hop, the
//!   floor would be that speech, and the wearer would be missed until their first pause. So the
//!   first `floor_lookahead` seconds are decided together, once they have all been heard: each
//!   microphone's floor starts at its quietest hop among them. Decisions of that stretch come
//!   that much later; every later hop is decided as it comes.
//! - **Digital silence** (exact zeros: a gap in the stream filled with silence, a dropped
//!   packet, a muted input, padding) is no measure of the room. Followed down to −120 dBFS, the
//!   floor would make the room's noise read 60 dB of speech when the signal came back, for the
//!   twenty seconds the floor takes to climb back up, and that false speech would silence every
//!   other microphone through the cross-talk test. So a hop whose energy window holds a run of
//!   exact zeros of at least [`SILENCE_RUN_SECONDS`] leaves the floor where it was and is never
//!   speech. A microphone silent from its start has no floor until its first real hop, which
//!   sets it as the first hop of any microphone does.

use super::Hop;
use serde::{Deserialize, Serialize};

/// The shortest run of exact zeros that makes a window digital silence. A live microphone's
/// noise, quantised to 16 bits, gives isolated zeros but practically never a millisecond of them
/// in a row.
pub const SILENCE_RUN_SECONDS: f64 = 0.001;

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
    /// Seconds at the start of a recording over which each microphone's first floor is taken
    /// (its quietest hop), so that a wearer speaking from the first hop is heard.
    pub floor_lookahead: f64,
}

impl Default for VadConfig {
    fn default() -> Self {
        VadConfig {
            onset_db: 12.0,
            crosstalk_db: 8.0,
            floor_rise_db: 3.0,
            hangover: 0.10,
            floor_lookahead: 2.0,
        }
    }
}

/// The detector's state for a set of microphones, hop by hop.
#[derive(Debug, Clone)]
pub struct VoiceActivity {
    config: VadConfig,
    floor_rise_per_hop: f64,
    hangover_hops: u32,
    lookahead_hops: usize,
    microphones: Vec<MicrophoneState>,
    /// Each microphone's level over its floor in the hop being decided.
    levels: Vec<f64>,
    /// The hops of the start's look-ahead, waiting for their floors, with each microphone's
    /// digital silence; `None` once the floors have been set.
    starting: Option<Vec<(Hop, Vec<bool>)>>,
}

#[derive(Debug, Clone, Copy)]
struct MicrophoneState {
    /// `None` until the microphone's first hop that is not digital silence.
    floor: Option<f64>,
    /// Hops left in the current hangover.
    held: u32,
}

impl VoiceActivity {
    pub fn new(microphones: usize, hop_seconds: f64, config: VadConfig) -> VoiceActivity {
        let hangover_hops = (config.hangover / hop_seconds).round().max(0.0) as u32;
        let lookahead_hops = (config.floor_lookahead / hop_seconds).round().max(0.0) as usize;
        VoiceActivity {
            floor_rise_per_hop: config.floor_rise_db * hop_seconds,
            hangover_hops,
            lookahead_hops,
            config,
            microphones: vec![
                MicrophoneState {
                    floor: None,
                    held: 0
                };
                microphones
            ],
            levels: vec![0.0; microphones],
            starting: (lookahead_hops > 0).then(Vec::new),
        }
    }

    /// Decides one hop: each microphone's `speaking` from its `energy` (dBFS), `silent[i]`
    /// telling whether microphone i's window was digital silence. Hops go to `out` decided, in
    /// order: those of the start's look-ahead all at once when it is full.
    pub fn decide(&mut self, hop: Hop, silent: Vec<bool>, out: &mut Vec<Hop>) {
        let Some(starting) = &mut self.starting else {
            out.push(self.decided(hop, &silent));
            return;
        };
        starting.push((hop, silent));
        if starting.len() >= self.lookahead_hops {
            self.finish(out);
        }
    }

    /// Decides the hops still waiting for the start's look-ahead (a recording shorter than it).
    pub fn finish(&mut self, out: &mut Vec<Hop>) {
        let Some(starting) = self.starting.take() else {
            return;
        };
        for (microphone, state) in self.microphones.iter_mut().enumerate() {
            state.floor = (starting.iter())
                .filter(|(_, silent)| !silent[microphone])
                .map(|(hop, _)| hop.microphones[microphone].energy)
                .min_by(f64::total_cmp);
        }
        for (hop, silent) in starting {
            out.push(self.decided(hop, &silent));
        }
    }

    /// The hops taken and not yet handed out (the start's look-ahead).
    pub fn waiting(&self) -> usize {
        self.starting.as_ref().map_or(0, Vec::len)
    }

    fn decided(&mut self, mut hop: Hop, silent: &[bool]) -> Hop {
        let mut loudest = f64::NEG_INFINITY;
        for (((state, features), &silent), level) in (self.microphones.iter_mut())
            .zip(&hop.microphones)
            .zip(silent)
            .zip(&mut self.levels)
        {
            let energy = features.energy;
            let floor = match state.floor {
                Some(floor) if silent => floor,
                None if silent => {
                    *level = f64::NEG_INFINITY;
                    continue;
                }
                None => energy,
                Some(floor) if energy < floor => energy,
                Some(floor) => floor + self.floor_rise_per_hop.min(energy - floor),
            };
            state.floor = Some(floor);
            *level = energy - floor;
            loudest = loudest.max(*level);
        }
        for ((state, features), &level) in (self.microphones.iter_mut())
            .zip(&mut hop.microphones)
            .zip(&self.levels)
        {
            let speech =
                level >= self.config.onset_db && level >= loudest - self.config.crosstalk_db;
            if speech {
                state.held = self.hangover_hops;
                features.speaking = true;
            } else if state.held > 0 {
                state.held -= 1;
                features.speaking = true;
            } else {
                features.speaking = false;
            }
        }
        hop
    }
}

#[cfg(test)]
mod tests {
    use super::super::MicrophoneFeatures;
    use super::*;

    /// Decides `hops` of energies, `None` standing for a hop of digital silence (at −120 dBFS),
    /// and gives the decisions in hop order, checking that every hop came out once.
    fn run(vad: &mut VoiceActivity, hops: &[Vec<Option<f64>>]) -> Vec<Vec<bool>> {
        let mut out = Vec::new();
        for (index, energies) in hops.iter().enumerate() {
            let microphones = energies
                .iter()
                .map(|energy| MicrophoneFeatures {
                    energy: energy.unwrap_or(crate::audio::energy::SILENCE_DBFS),
                    pitch: None,
                    speaking: false,
                })
                .collect();
            let hop = Hop {
                index: index as u64,
                centre_sample: 0,
                microphones,
            };
            vad.decide(
                hop,
                energies.iter().map(Option::is_none).collect(),
                &mut out,
            );
        }
        vad.finish(&mut out);
        let indices: Vec<u64> = out.iter().map(|hop| hop.index).collect();
        assert_eq!(indices, (0..hops.len() as u64).collect::<Vec<_>>());
        out.iter()
            .map(|hop| hop.microphones.iter().map(|m| m.speaking).collect())
            .collect()
    }

    /// Every hop of one microphone given as an energy.
    fn levels(energies: &[f64]) -> Vec<Vec<Option<f64>>> {
        energies.iter().map(|&energy| vec![Some(energy)]).collect()
    }

    fn config(hangover: f64, floor_lookahead: f64) -> VadConfig {
        VadConfig {
            hangover,
            floor_lookahead,
            ..VadConfig::default()
        }
    }

    fn first(decisions: Vec<Vec<bool>>) -> Vec<bool> {
        decisions.into_iter().map(|hop| hop[0]).collect()
    }

    #[test]
    fn speech_over_the_floor_is_detected_and_silence_is_not() {
        let mut vad = VoiceActivity::new(1, 0.01, config(0.0, 0.0));
        // Floor −70 dBFS; −50 is 20 dB over (speech), −65 only 5 dB over (not).
        let got = first(run(&mut vad, &levels(&[-70.0, -50.0, -65.0, -70.0])));
        assert_eq!(got, vec![false, true, false, false]);
    }

    #[test]
    fn a_neighbours_bleed_is_not_the_wearers_speech() {
        let mut vad = VoiceActivity::new(2, 0.01, config(0.0, 0.0));
        // Both floors at −70. Microphone 0 speaks at −40 (30 dB over); microphone 1 hears it at
        // −55 (15 dB over: above the onset, but 15 dB below the loudest, beyond 8 dB).
        let hops = vec![
            vec![Some(-70.0), Some(-70.0)],
            vec![Some(-40.0), Some(-55.0)],
        ];
        assert_eq!(run(&mut vad, &hops)[1], vec![true, false]);
    }

    #[test]
    fn two_people_talking_at_once_are_both_kept() {
        let mut vad = VoiceActivity::new(2, 0.01, config(0.0, 0.0));
        let hops = vec![
            vec![Some(-70.0), Some(-72.0)],
            vec![Some(-40.0), Some(-45.0)],
        ];
        // 30 and 27 dB over their floors: within 8 dB of each other.
        assert_eq!(run(&mut vad, &hops)[1], vec![true, true]);
    }

    #[test]
    fn the_hangover_holds_a_decision_for_its_length() {
        // 0.03 s at 10 ms hops = 3 hops held after the last speech hop.
        let mut vad = VoiceActivity::new(1, 0.01, config(0.03, 0.0));
        let mut hops = levels(&[-70.0, -40.0]);
        hops.extend(levels(&[-70.0; 5]));
        let got = first(run(&mut vad, &hops));
        assert_eq!(got, vec![false, true, true, true, true, false, false]);
    }

    #[test]
    fn the_floor_rises_slowly_so_long_speech_stays_speech() {
        // 3 dB/s at 10 ms hops: after 2 s of speech at −40 the floor has risen 6 dB from −70.
        let mut vad = VoiceActivity::new(1, 0.01, config(0.0, 0.0));
        let mut hops = levels(&[-70.0]);
        hops.extend(levels(&[-40.0; 200]));
        let got = run(&mut vad, &hops);
        assert!(got[1..].iter().all(|hop| hop[0]));
        let floor = vad.microphones[0].floor.unwrap();
        assert!((floor - (-64.0)).abs() < 1e-9, "{floor}");
    }

    #[test]
    fn a_wearer_speaking_from_the_first_hop_is_heard() {
        // Speech at −40 for the first 0.5 s, a pause at the room's −70, speech again. Without
        // the look-ahead the floor starts at −40 and the first 0.5 s are missed; with 1 s of
        // look-ahead the floor starts at −70 (the pause), so every speech hop is speech.
        let mut hops = levels(&[-40.0; 50]);
        hops.extend(levels(&[-70.0; 20]));
        hops.extend(levels(&[-40.0; 50]));
        let truth: Vec<bool> = hops.iter().map(|hop| hop[0] == Some(-40.0)).collect();
        let mut without = VoiceActivity::new(1, 0.01, config(0.0, 0.0));
        let missed = first(run(&mut without, &hops));
        assert!(missed[..50].iter().all(|&speaking| !speaking));
        assert_eq!(missed[70..], truth[70..]);
        let mut with = VoiceActivity::new(1, 0.01, config(0.0, 1.0));
        assert_eq!(first(run(&mut with, &hops)), truth);
    }

    #[test]
    fn the_look_ahead_holds_its_hops_until_it_is_full() {
        // 0.05 s at 10 ms hops: five hops wait, then all come out decided, then one by one.
        let mut vad = VoiceActivity::new(1, 0.01, config(0.0, 0.05));
        let mut out = Vec::new();
        for index in 0..7u64 {
            let hop = Hop {
                index,
                centre_sample: 0,
                microphones: vec![MicrophoneFeatures {
                    energy: -70.0,
                    pitch: None,
                    speaking: false,
                }],
            };
            vad.decide(hop, vec![false], &mut out);
            let expected = if index < 4 { 0 } else { index as usize + 1 };
            assert_eq!(out.len(), expected, "after hop {index}");
            assert_eq!(
                vad.waiting(),
                if index < 4 { index as usize + 1 } else { 0 }
            );
        }
    }

    #[test]
    fn a_recording_shorter_than_the_look_ahead_is_decided_at_its_end() {
        let mut vad = VoiceActivity::new(1, 0.01, config(0.0, 2.0));
        let mut hops = levels(&[-40.0; 10]);
        hops.extend(levels(&[-70.0; 3]));
        // Floor −70 from the look-ahead: the first ten hops are 30 dB over it.
        let got = first(run(&mut vad, &hops));
        assert_eq!(got, [vec![true; 10], vec![false; 3]].concat());
    }

    #[test]
    fn digital_silence_leaves_the_floor_where_it_was() {
        // Room at −60, then 1 s of digital silence (a gap filled with zeros), then the room
        // again. Followed down to −120, the floor would make the room read 60 dB over it: speech
        // until the floor had climbed back 48 dB at 3 dB/s, 16 s. Left at −60, none.
        let mut vad = VoiceActivity::new(2, 0.01, config(0.0, 0.0));
        let room = || vec![Some(-60.0), Some(-61.0)];
        let mut hops = vec![room(); 100];
        hops.extend(vec![vec![None, Some(-61.0)]; 100]);
        hops.extend(vec![room(); 300]);
        // The other microphone's wearer speaks after the gap, and is not silenced by a false
        // loudest level on microphone 0.
        hops.push(vec![Some(-60.0), Some(-35.0)]);
        let got = run(&mut vad, &hops);
        assert!(got[..500].iter().all(|hop| hop == &vec![false, false]));
        assert_eq!(got[500], vec![false, true]);
        assert!((vad.microphones[0].floor.unwrap() - (-60.0)).abs() < 1e-9);
    }

    #[test]
    fn a_microphone_silent_from_its_start_takes_its_floor_from_its_first_real_hop() {
        // Padding of zeros before the room's −60, with no look-ahead: no floor during the
        // padding, then the room's level, so the room is not speech and speech is.
        let mut vad = VoiceActivity::new(1, 0.01, config(0.0, 0.0));
        let mut hops = vec![vec![None]; 50];
        hops.extend(levels(&[-60.0; 50]));
        hops.extend(levels(&[-30.0]));
        let got = first(run(&mut vad, &hops));
        assert_eq!(got, [vec![false; 100], vec![true]].concat());
        // With the look-ahead, the padding is left out of the first floor too.
        let mut ahead = VoiceActivity::new(1, 0.01, config(0.0, 2.0));
        assert_eq!(first(run(&mut ahead, &hops)), got);
    }
}
