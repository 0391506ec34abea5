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
//! What a running minimum gets wrong, and what is done about it:
//!
//! - **A wearer already speaking when the recording starts.** Started from the first hop, the
//!   floor would be that speech, and the wearer would be missed until their first pause. So the
//!   first `floor_lookahead` seconds are decided together, once they have all been heard: each
//!   microphone's floor starts at its quietest hop among them. Digital silence before the
//!   microphone's first signal there, and nowhere after it, is padding (multitrack exports pad
//!   a late track's start with zeros): it is left out of the floor and leaves it alone, so the
//!   floor is the room's. Decisions of that stretch come that much later; every later hop is
//!   decided as it comes. A microphone with nothing but zeros in the look-ahead (padding
//!   longer than it, a dead microphone) has no floor, and is not speech, until its first signal
//!   sets one.
//! - **Silence tgm fills in itself**: a gap between a stream's messages, a microphone whose
//!   messages start late, the padding before the first sample and past the last. It is no
//!   measure of the room. Followed down to −120 dBFS, the floor would make the room's noise read
//!   60 dB of speech when the signal came back, for the sixteen seconds the floor takes to climb
//!   back up, and that false speech would silence every other microphone through the cross-talk
//!   test. So a hop whose energy window holds filled-in samples leaves the floor where it was.
//!
//! Otherwise exact zeros in the audio itself are the microphone's data, and the floor follows
//! them: an edited track whose bleed was silenced, or a gated microphone, has digital silence for
//! its floor, so whatever sound comes through is its wearer's. In the cross-talk test such a
//! microphone's level is taken over the quietest room floor of the others, so that it does not
//! win over everyone else's speech by its floor alone. The price is that zeros a
//! recorder wrote into a file for samples it lost read as such a floor too: the room reads as
//! speech after them until the floor has climbed back (tgm cannot tell those zeros from an
//! edit's).

use super::energy::SILENCE_DBFS;
use super::Hop;
use serde::{Deserialize, Serialize};

/// The shortest run of exact zeros that makes a window digital silence. A live microphone's
/// noise, quantised to 16 bits, gives isolated zeros but practically never a millisecond of them
/// in a row.
pub const SILENCE_RUN_SECONDS: f64 = 0.001;

/// What a microphone's energy window held in one hop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Heard {
    /// The microphone's samples, with no run of exact zeros as long as [`SILENCE_RUN_SECONDS`].
    Signal,
    /// The microphone's samples, with such a run: digital silence in the audio itself.
    DigitalSilence,
    /// Samples tgm filled in (a gap, a late start, before the first sample or past the last).
    FilledIn,
}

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
    /// The hops of the start's look-ahead, waiting for their floors, with what each microphone
    /// heard in them; `None` once the floors have been set.
    starting: Option<Vec<(Hop, Vec<Heard>)>>,
}

#[derive(Debug, Clone, Copy)]
struct MicrophoneState {
    /// `None` until the microphone's first hop of its own samples.
    floor: Option<f64>,
    /// Whether the floor was last set by a hop of digital silence (and has only risen since):
    /// an edited or gated track's.
    floor_is_silence: bool,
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
                    floor_is_silence: false,
                    held: 0
                };
                microphones
            ],
            levels: vec![0.0; microphones],
            starting: (lookahead_hops > 0).then(Vec::new),
        }
    }

    /// Decides one hop: each microphone's `speaking` from its `energy` (dBFS), `heard[i]`
    /// telling what microphone i's window held. Hops go to `out` decided, in order: those of the
    /// start's look-ahead all at once when it is full.
    pub fn decide(&mut self, hop: Hop, heard: Vec<Heard>, out: &mut Vec<Hop>) {
        let Some(starting) = &mut self.starting else {
            out.push(self.decided(hop, &heard));
            return;
        };
        starting.push((hop, heard));
        if starting.len() >= self.lookahead_hops {
            self.finish(out);
        }
    }

    /// Decides the hops still waiting for the start's look-ahead (a recording shorter than it).
    pub fn finish(&mut self, out: &mut Vec<Hop>) {
        let Some(mut starting) = self.starting.take() else {
            return;
        };
        for (microphone, state) in self.microphones.iter_mut().enumerate() {
            let quietest = |kind: Heard| {
                (starting.iter())
                    .filter(|(_, heard)| heard[microphone] == kind)
                    .map(|(hop, _)| hop.microphones[microphone].energy)
                    .min_by(f64::total_cmp)
            };
            let first_signal =
                (starting.iter()).position(|(_, heard)| heard[microphone] == Heard::Signal);
            // Zeros after the microphone's own signal are its data (an edited or gated track);
            // zeros only before it are padding, which says nothing of the room.
            let zeros_after_signal = first_signal.is_some_and(|first| {
                (starting[first..].iter())
                    .any(|(_, heard)| heard[microphone] == Heard::DigitalSilence)
            });
            state.floor = match quietest(Heard::Signal) {
                Some(signal) if zeros_after_signal => {
                    quietest(Heard::DigitalSilence).map(|zeros| zeros.min(signal))
                }
                // Zeros and nothing else: no floor yet (padding longer than the look-ahead).
                signal => signal,
            };
            state.floor_is_silence = state.floor.is_some_and(|floor| floor <= SILENCE_DBFS);
            if let (Some(first), false) = (first_signal, zeros_after_signal) {
                for (_, heard) in &mut starting[..first] {
                    if heard[microphone] == Heard::DigitalSilence {
                        heard[microphone] = Heard::FilledIn;
                    }
                }
            }
        }
        for (hop, heard) in starting {
            out.push(self.decided(hop, &heard));
        }
    }

    /// The hops taken and not yet handed out (the start's look-ahead).
    pub fn waiting(&self) -> usize {
        self.starting.as_ref().map_or(0, Vec::len)
    }

    fn decided(&mut self, mut hop: Hop, heard: &[Heard]) -> Hop {
        for (((state, features), &heard), level) in (self.microphones.iter_mut())
            .zip(&hop.microphones)
            .zip(heard)
            .zip(&mut self.levels)
        {
            let energy = features.energy;
            let floor = match (state.floor, heard) {
                (Some(floor), Heard::FilledIn) => floor,
                // Before a microphone's first signal, its zeros are padding as filled-in silence
                // is: a floor taken from them would make the room, when it comes, speech.
                (None, Heard::FilledIn | Heard::DigitalSilence) => {
                    *level = f64::NEG_INFINITY;
                    continue;
                }
                (None, _) => energy,
                (Some(floor), _) if energy < floor => energy,
                (Some(floor), _) => floor + self.floor_rise_per_hop.min(energy - floor),
            };
            if floor == energy {
                state.floor_is_silence = energy <= SILENCE_DBFS;
            }
            state.floor = Some(floor);
            *level = energy - floor;
        }
        // Levels are compared across microphones over the quietest room among them: a floor of
        // digital silence (an edited or gated track) would put its microphone's level some 95 dB
        // over it, and its wearer would silence everyone else's speech.
        let room = (self.microphones.iter())
            .filter(|state| !state.floor_is_silence)
            .filter_map(|state| state.floor)
            .min_by(f64::total_cmp);
        let compared = |state: &MicrophoneState, energy: f64, level: f64| match room {
            Some(room) if state.floor_is_silence && level.is_finite() => energy - room,
            _ => level,
        };
        let loudest = (self.microphones.iter())
            .zip(&hop.microphones)
            .zip(&self.levels)
            .map(|((state, features), &level)| compared(state, features.energy, level))
            .fold(f64::NEG_INFINITY, f64::max);
        for ((state, features), &level) in (self.microphones.iter_mut())
            .zip(&mut hop.microphones)
            .zip(&self.levels)
        {
            let speech = level >= self.config.onset_db
                && compared(state, features.energy, level) >= loudest - self.config.crosstalk_db;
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

    /// One microphone's window in a hop, as the tests give it.
    #[derive(Debug, Clone, Copy, PartialEq)]
    enum In {
        /// The microphone's signal at this energy (dBFS).
        Level(f64),
        /// Exact zeros in the audio.
        Zeros,
        /// Silence filled in for samples the microphone does not have.
        Filled,
    }
    use In::{Filled, Level, Zeros};

    /// Decides `hops` and gives the decisions in hop order, checking that every hop came out
    /// once.
    fn run(vad: &mut VoiceActivity, hops: &[Vec<In>]) -> Vec<Vec<bool>> {
        let mut out = Vec::new();
        for (index, windows) in hops.iter().enumerate() {
            let microphones = (windows.iter())
                .map(|window| MicrophoneFeatures {
                    energy: match window {
                        Level(energy) => *energy,
                        Zeros | Filled => SILENCE_DBFS,
                    },
                    pitch: None,
                    speaking: false,
                })
                .collect();
            let heard = (windows.iter())
                .map(|window| match window {
                    Level(_) => Heard::Signal,
                    Zeros => Heard::DigitalSilence,
                    Filled => Heard::FilledIn,
                })
                .collect();
            let hop = Hop {
                index: index as u64,
                centre_sample: 0,
                microphones,
            };
            vad.decide(hop, heard, &mut out);
        }
        vad.finish(&mut out);
        let indices: Vec<u64> = out.iter().map(|hop| hop.index).collect();
        assert_eq!(indices, (0..hops.len() as u64).collect::<Vec<_>>());
        out.iter()
            .map(|hop| hop.microphones.iter().map(|m| m.speaking).collect())
            .collect()
    }

    /// `count` hops of one microphone.
    fn hops(window: In, count: usize) -> Vec<Vec<In>> {
        vec![vec![window]; count]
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

    /// Whether each hop of one microphone is its wearer's speech, as the test built it.
    fn speech_at(hops: &[Vec<In>], speech: f64) -> Vec<bool> {
        hops.iter().map(|hop| hop[0] == Level(speech)).collect()
    }

    #[test]
    fn speech_over_the_floor_is_detected_and_silence_is_not() {
        let mut vad = VoiceActivity::new(1, 0.01, config(0.0, 0.0));
        // Floor −70 dBFS; −50 is 20 dB over (speech), −65 only 5 dB over (not).
        let input = [-70.0, -50.0, -65.0, -70.0].map(|energy| vec![Level(energy)]);
        let got = first(run(&mut vad, &input));
        assert_eq!(got, vec![false, true, false, false]);
    }

    #[test]
    fn a_neighbours_bleed_is_not_the_wearers_speech() {
        let mut vad = VoiceActivity::new(2, 0.01, config(0.0, 0.0));
        // Both floors at −70. Microphone 0 speaks at −40 (30 dB over); microphone 1 hears it at
        // −55 (15 dB over: above the onset, but 15 dB below the loudest, beyond 8 dB).
        let input = vec![
            vec![Level(-70.0), Level(-70.0)],
            vec![Level(-40.0), Level(-55.0)],
        ];
        assert_eq!(run(&mut vad, &input)[1], vec![true, false]);
    }

    #[test]
    fn two_people_talking_at_once_are_both_kept() {
        let mut vad = VoiceActivity::new(2, 0.01, config(0.0, 0.0));
        let input = vec![
            vec![Level(-70.0), Level(-72.0)],
            vec![Level(-40.0), Level(-45.0)],
        ];
        // 30 and 27 dB over their floors: within 8 dB of each other.
        assert_eq!(run(&mut vad, &input)[1], vec![true, true]);
    }

    #[test]
    fn the_hangover_holds_a_decision_for_its_length() {
        // 0.03 s at 10 ms hops = 3 hops held after the last speech hop.
        let mut vad = VoiceActivity::new(1, 0.01, config(0.03, 0.0));
        let input = [
            hops(Level(-70.0), 1),
            hops(Level(-40.0), 1),
            hops(Level(-70.0), 5),
        ]
        .concat();
        let got = first(run(&mut vad, &input));
        assert_eq!(got, vec![false, true, true, true, true, false, false]);
    }

    #[test]
    fn the_floor_rises_slowly_so_long_speech_stays_speech() {
        // 3 dB/s at 10 ms hops: after 2 s of speech at −40 the floor has risen 6 dB from −70.
        let mut vad = VoiceActivity::new(1, 0.01, config(0.0, 0.0));
        let input = [hops(Level(-70.0), 1), hops(Level(-40.0), 200)].concat();
        let got = run(&mut vad, &input);
        assert!(got[1..].iter().all(|hop| hop[0]));
        let floor = vad.microphones[0].floor.unwrap();
        assert!((floor - (-64.0)).abs() < 1e-9, "{floor}");
    }

    #[test]
    fn a_wearer_speaking_from_the_first_hop_is_heard() {
        // Speech at −40 for the first 0.5 s, a pause at the room's −70, speech again. Without
        // the look-ahead the floor starts at −40 and the first 0.5 s are missed; with 1 s of
        // look-ahead the floor starts at −70 (the pause), so every speech hop is speech.
        let input = [
            hops(Level(-40.0), 50),
            hops(Level(-70.0), 20),
            hops(Level(-40.0), 50),
        ]
        .concat();
        let truth = speech_at(&input, -40.0);
        let mut without = VoiceActivity::new(1, 0.01, config(0.0, 0.0));
        let missed = first(run(&mut without, &input));
        assert!(missed[..50].iter().all(|&speaking| !speaking));
        assert_eq!(missed[70..], truth[70..]);
        let mut with = VoiceActivity::new(1, 0.01, config(0.0, 1.0));
        assert_eq!(first(run(&mut with, &input)), truth);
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
            vad.decide(hop, vec![Heard::Signal], &mut out);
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
        let input = [hops(Level(-40.0), 10), hops(Level(-70.0), 3)].concat();
        // Floor −70 from the look-ahead: the first ten hops are 30 dB over it.
        let got = first(run(&mut vad, &input));
        assert_eq!(got, [vec![true; 10], vec![false; 3]].concat());
    }

    #[test]
    fn silence_filled_in_leaves_the_floor_where_it_was() {
        // Room at −60, then 1 s filled in (a gap in the stream), then the room again. Followed
        // down to −120, the floor would make the room read 60 dB over it: speech until the
        // floor had climbed back 48 dB at 3 dB/s, 16 s. Left at −60, none.
        let mut vad = VoiceActivity::new(2, 0.01, config(0.0, 0.0));
        let room = vec![Level(-60.0), Level(-61.0)];
        let mut input = vec![room.clone(); 100];
        input.extend(vec![vec![Filled, Level(-61.0)]; 100]);
        input.extend(vec![room; 300]);
        // The other microphone's wearer speaks after the gap, and is not silenced by a false
        // loudest level on microphone 0.
        input.push(vec![Level(-60.0), Level(-35.0)]);
        let got = run(&mut vad, &input);
        assert!(got[..500].iter().all(|hop| hop == &vec![false, false]));
        assert_eq!(got[500], vec![false, true]);
        assert!((vad.microphones[0].floor.unwrap() - (-60.0)).abs() < 1e-9);
    }

    #[test]
    fn a_microphone_filled_in_from_its_start_takes_its_floor_from_its_first_hop() {
        // Messages that start half a second late, then the room's −60: no floor during the
        // filled-in stretch, then the room's level, so the room is not speech and speech is.
        let input = [
            hops(Filled, 50),
            hops(Level(-60.0), 50),
            hops(Level(-30.0), 1),
        ]
        .concat();
        let truth = speech_at(&input, -30.0);
        let mut vad = VoiceActivity::new(1, 0.01, config(0.0, 0.0));
        assert_eq!(first(run(&mut vad, &input)), truth);
        let mut ahead = VoiceActivity::new(1, 0.01, config(0.0, 2.0));
        assert_eq!(first(run(&mut ahead, &input)), truth);
    }

    #[test]
    fn zeros_before_the_first_signal_are_padding_and_not_the_floor() {
        // A track padded with zeros at its start (a participant who joined late, in a
        // multitrack export), then the room at −60, a word at −30, the room. The floor is the
        // room's, so only the word is speech; taken from the padding, it would have made the
        // room 60 dB of speech. Half a second of padding is inside the 2 s look-ahead; after 3 s
        // the look-ahead holds nothing but zeros, and the room's first hop sets the floor.
        for padding in [50, 300] {
            let input = [
                hops(Zeros, padding),
                hops(Level(-60.0), 100),
                hops(Level(-30.0), 20),
                hops(Level(-60.0), 50),
            ]
            .concat();
            let mut vad = VoiceActivity::new(1, 0.01, config(0.0, 2.0));
            let got = first(run(&mut vad, &input));
            assert_eq!(got, speech_at(&input, -30.0), "{padding} hops of padding");
            assert!(!vad.microphones[0].floor_is_silence);
        }
    }

    #[test]
    fn an_edited_track_is_compared_with_the_others_over_their_room() {
        // Microphone 0 edited (its pauses exact zeros: floor −120), microphone 1 unedited (the
        // room at −60). Over its own floor, 0's speech at −25 is 95 dB, which would silence 1's
        // speech at −30 (30 dB over its floor) through the 8 dB cross-talk test. Compared over
        // the room's −60, it is 35 dB: both speak at once, and 1's bleed of 0 at −45 (15 dB) is
        // still bleed.
        // (Microphone 0's first hop is a sound, so that its zeros after it are its floor.)
        let mut vad = VoiceActivity::new(2, 0.01, config(0.0, 0.0));
        let input = vec![
            vec![Level(-40.0), Level(-60.0)],
            vec![Zeros, Level(-60.0)],
            vec![Level(-25.0), Level(-30.0)],
            vec![Level(-25.0), Level(-45.0)],
            vec![Zeros, Level(-30.0)],
            vec![Zeros, Level(-60.0)],
        ];
        let got = run(&mut vad, &input);
        assert_eq!(
            got,
            vec![
                vec![false, false],
                vec![false, false],
                vec![true, true],
                vec![true, false],
                vec![false, true],
                vec![false, false],
            ]
        );
    }

    #[test]
    fn zeros_in_an_edited_track_are_its_floor() {
        // A track whose pauses were silenced (or a gated microphone): utterances at −40 between
        // stretches of exact zeros, from the first hop on. Its floor is the digital silence, so
        // every utterance is speech: in the look-ahead (zeros after the signal there) and after.
        let input = [
            hops(Level(-40.0), 50),
            hops(Zeros, 50),
            hops(Level(-40.0), 50),
            hops(Zeros, 100),
            hops(Level(-40.0), 50),
            hops(Zeros, 10),
        ]
        .concat();
        let mut vad = VoiceActivity::new(1, 0.01, config(0.0, 2.0));
        assert_eq!(first(run(&mut vad, &input)), speech_at(&input, -40.0));
        assert_eq!(vad.microphones[0].floor, Some(SILENCE_DBFS));
    }
}
