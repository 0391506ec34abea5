//! Energy and pitch statistics of one participant's audio messages (contract section 4, nodes
//! 5–12).
//!
//! The frame grid fills one per participant and frame; the turn accumulator of `features` merges
//! the frames of a turn, so the frame stage owns the type and features depend on frames, never the
//! other way round.

use crate::model::AudioFrame;
use crate::stats::{RunningStats, Summary};

/// Prosody of one participant over a span of audio messages (a frame, or a turn).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Prosody {
    /// Every audio message's energy.
    pub energy: RunningStats,
    /// The pitch of messages with `speaking = true` and a pitch: the unvoiced and the listening
    /// frames would otherwise drag a speaker's pitch towards their breathing and cross-talk.
    pub pitch: RunningStats,
}

impl Prosody {
    /// Fold in one audio message of this participant.
    pub fn push(&mut self, audio: &AudioFrame) {
        self.energy.push(audio.energy);
        if let (true, Some(pitch)) = (audio.speaking, audio.pitch) {
            self.pitch.push(pitch);
        }
    }

    /// Fold in another span of this participant's messages.
    pub fn merge(&mut self, other: &Prosody) {
        self.energy.merge(&other.energy);
        self.pitch.merge(&other.pitch);
    }

    /// Energy mean, std, min, max; `None` if the span had no audio message.
    pub fn energy_summary(&self) -> Option<Summary> {
        self.energy.summary()
    }

    /// Pitch mean, std, min, max; `None` if no message was both speaking and voiced.
    pub fn pitch_summary(&self) -> Option<Summary> {
        self.pitch.summary()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn audio(energy: f64, pitch: Option<f64>, speaking: bool) -> AudioFrame {
        AudioFrame {
            participant: 0,
            energy,
            pitch,
            speaking,
        }
    }

    #[test]
    fn pitch_only_from_speaking_voiced_messages() {
        // Energies −30, −40, −20, −50: mean −35, deviations 5, −5, 15, −15 → variance
        // (25+25+225+225)/4 = 125. Pitch only from the two speaking voiced messages 200 and 100:
        // mean 150, std 50 (the listening message with pitch 300 and the unvoiced one do not count).
        let mut prosody = Prosody::default();
        prosody.push(&audio(-30.0, Some(200.0), true));
        prosody.push(&audio(-40.0, Some(300.0), false));
        prosody.push(&audio(-20.0, None, true));
        prosody.push(&audio(-50.0, Some(100.0), true));
        let energy = prosody.energy_summary().expect("four messages");
        assert!((energy.mean - -35.0).abs() < 1e-12);
        assert!((energy.std - 125f64.sqrt()).abs() < 1e-12);
        assert_eq!((energy.min, energy.max), (-50.0, -20.0));
        let pitch = prosody
            .pitch_summary()
            .expect("two voiced speaking messages");
        assert!((pitch.mean - 150.0).abs() < 1e-12);
        assert!((pitch.std - 50.0).abs() < 1e-12);
        assert_eq!((pitch.min, pitch.max), (100.0, 200.0));
    }

    #[test]
    fn no_voiced_frames_means_null_pitch() {
        let mut prosody = Prosody::default();
        prosody.push(&audio(-30.0, None, true));
        prosody.push(&audio(-35.0, Some(180.0), false));
        assert!(prosody.energy_summary().is_some());
        assert_eq!(prosody.pitch_summary(), None);
        assert_eq!(Prosody::default().energy_summary(), None);
    }
}
