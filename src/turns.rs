//! The `turns` stage: decision points and topics (contract section 3).
//!
//! Logged decision points are the `tgm.DecisionPoint` events themselves; this module holds the
//! state for the other source (decision points derived from speech) and for the topic's running
//! speech counts. Turn boundaries are the decision points: the turn of decision k is the frames
//! from the frame of decision k−1 (or the first frame) up to, not including, decision k's frame.

/// Derives decision points from speech: a decision at every frame whose main speaker differs from
/// the previous main speaker and has not been the main speaker for at least `min_pause` (the
/// frames in between had no main speaker or another one). Before someone's first turn, the pause
/// counts from the session's first frame, so the very first speaker opens a turn only if the
/// recording started at least `min_pause` before they spoke. O(group size) memory.
#[derive(Debug, Clone)]
pub struct SpeechDecisions {
    /// The main speaker of the latest frame that had one.
    previous_speaker: Option<usize>,
    /// The latest frame in which node i was the main speaker.
    last_main_frame: Vec<Option<u64>>,
    frame_length: u64,
    min_pause: u64,
}

impl SpeechDecisions {
    /// `frame_length` and `min_pause` in nanoseconds.
    pub fn new(group_size: usize, frame_length: u64, min_pause: u64) -> SpeechDecisions {
        SpeechDecisions {
            previous_speaker: None,
            last_main_frame: vec![None; group_size],
            frame_length,
            min_pause,
        }
    }

    /// Observe the next completed frame (in order); true if it is a decision point.
    pub fn observe(&mut self, frame: u64, speaker: Option<usize>) -> bool {
        let Some(speaker) = speaker else {
            return false;
        };
        let Some(last_main) = self.last_main_frame.get_mut(speaker) else {
            return false;
        };
        // Frames strictly between the speaker's last main frame and this one.
        let pause_frames = match *last_main {
            Some(last) => frame.saturating_sub(last + 1),
            None => frame,
        };
        let is_decision = self.previous_speaker != Some(speaker)
            && pause_frames.saturating_mul(self.frame_length) >= self.min_pause;
        *last_main = Some(frame);
        self.previous_speaker = Some(speaker);
        is_decision
    }
}

/// Main-speaker frame counts since the current topic started.
#[derive(Debug, Clone)]
pub struct TopicSpeech {
    topics_started: u32,
    main_speaker_frames: Vec<u64>,
}

impl TopicSpeech {
    /// Before the first `tgm.Topic`, the whole session is one topic (index 0).
    pub fn new(group_size: usize) -> TopicSpeech {
        TopicSpeech {
            topics_started: 0,
            main_speaker_frames: vec![0; group_size],
        }
    }

    /// A `tgm.Topic` message: later frames count for a new topic.
    pub fn start_topic(&mut self) {
        self.topics_started = self.topics_started.saturating_add(1);
        self.main_speaker_frames.fill(0);
    }

    /// Count one completed frame of the topic.
    pub fn add_frame(&mut self, speaker: Option<usize>) {
        if let Some(count) = speaker.and_then(|node| self.main_speaker_frames.get_mut(node)) {
            *count += 1;
        }
    }

    /// Topic index: `tgm.Topic` messages so far.
    pub fn topic_index(&self) -> u32 {
        self.topics_started
    }

    /// Frames of the topic so far in which node i was the main speaker.
    pub fn main_speaker_frames(&self) -> &[u64] {
        &self.main_speaker_frames
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const FRAME: u64 = 100_000_000;
    const SECOND: u64 = 1_000_000_000;

    fn decisions(speakers: &[Option<usize>]) -> Vec<u64> {
        let mut detector = SpeechDecisions::new(3, FRAME, SECOND);
        (0u64..)
            .zip(speakers)
            .filter(|(frame, speaker)| detector.observe(*frame, **speaker))
            .map(|(frame, _)| frame)
            .collect()
    }

    #[test]
    fn a_new_speaker_after_a_pause_opens_a_turn() {
        // 10 silent frames (1.0 s), then node 0 for 3 frames: decision at frame 10. Node 1 then
        // speaks at frame 13 (never before: its pause runs from frame 0, 13 frames): decision.
        // Node 0 again at frame 16 after 3 frames away (0.3 s < 1 s): no decision.
        let mut speakers = vec![None; 10];
        speakers.extend([
            Some(0),
            Some(0),
            Some(0),
            Some(1),
            Some(1),
            Some(1),
            Some(0),
        ]);
        assert_eq!(decisions(&speakers), [10, 13]);
    }

    #[test]
    fn the_same_speaker_after_silence_is_no_new_turn() {
        // Node 0 at frames 10, then silence for 2 s, then node 0 again: same previous speaker.
        let mut speakers = vec![None; 10];
        speakers.push(Some(0));
        speakers.extend(vec![None; 20]);
        speakers.push(Some(0));
        assert_eq!(decisions(&speakers), [10]);
    }

    #[test]
    fn the_pause_must_last_min_pause() {
        // Node 0 at frame 10 (decision), node 1 at frames 11..=30, node 0 back at 31 after 20
        // frames away (2 s): decision. Node 1 at 32 after 1 frame away: none; node 2 at frame 9
        // would have had only 9 frames (0.9 s) of pause from the start: none.
        let mut speakers = vec![None; 9];
        speakers.push(Some(2));
        speakers.push(Some(0));
        speakers.extend(vec![Some(1); 20]);
        speakers.push(Some(0));
        speakers.push(Some(1));
        // Frames: 9 → node 2 (pause 9 frames: none), 10 → node 0 (pause 10: decision),
        // 11 → node 1 (pause 11: decision), 31 → node 0 (pause 20: decision), 32 → node 1 (0).
        assert_eq!(decisions(&speakers), [10, 11, 31]);
    }

    #[test]
    fn topics_reset_the_speech_counts() {
        let mut topic = TopicSpeech::new(2);
        topic.add_frame(Some(0));
        topic.add_frame(Some(1));
        topic.add_frame(None);
        assert_eq!(topic.main_speaker_frames(), [1, 1]);
        assert_eq!(topic.topic_index(), 0);
        topic.start_topic();
        topic.add_frame(Some(1));
        assert_eq!(topic.main_speaker_frames(), [0, 1]);
        assert_eq!(topic.topic_index(), 1);
        topic.add_frame(Some(7));
        assert_eq!(topic.main_speaker_frames(), [0, 1]);
    }
}
