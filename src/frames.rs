//! The `frames` stage: every stream on one frame grid (contract section 2).
//!
//! The grid starts at the log time of the first event it is given (the reader only yields
//! section-1 events, so other topics never move it); a message at log time t belongs to frame
//! ⌊(t − t0) / frame length⌋. A frame is only final once a message of a later frame arrives (or the
//! recording ends), so [`FrameGrid::advance_to`] hands out frames as they complete, and keeps only
//! the frame being filled plus the latest gaze and head poses: memory is O(group size).

pub mod prosody;

use crate::config::PipelineConfig;
use crate::model::{AudioFrame, HeadPose, LogTime};
use prosody::Prosody;

/// One completed frame, as the later stages see it. Borrowed from the grid's buffers, which are
/// reused from frame to frame.
#[derive(Debug, Clone, Copy)]
pub struct CompletedFrame<'a> {
    /// Position on the grid (0 = the frame of the first event).
    pub index: u64,
    /// Log time of the frame's start.
    pub start: LogTime,
    /// `speaking[i]`: more than half of i's audio messages in the frame said `speaking`.
    pub speaking: &'a [bool],
    /// The speaking participant with the highest mean energy (ties: lowest index); none if
    /// nobody speaks. The mean is over all of the participant's audio messages in the frame,
    /// speaking or not, as `speaking_i` already says whether they speak.
    pub speaker: Option<usize>,
    /// The robot's gaze target at the frame's end (latest `RobotGaze` before it).
    pub gaze: Option<usize>,
    /// `gaze` differs from the previous frame's (false for the first frame).
    pub gaze_changed: bool,
    /// The robot's gaze target at the frame's start, i.e. the previous frame's `gaze`.
    pub gaze_before: Option<usize>,
    /// `heads[i]`: i's latest head pose before the frame's end, if not older than the staleness
    /// limit. A `tgm.HeadPoses` message without i is no entry for i: i's previous pose stays
    /// until it is stale.
    pub heads: &'a [Option<HeadPose>],
    /// `prosody[i]`: i's audio messages in the frame.
    pub prosody: &'a [Prosody],
    /// How many identical consecutive frames this one stands for, from `index` on: 1, except
    /// for a silent stretch (no audio, no fresh head, the gaze unchanged), which is handed out
    /// once for all its frames so that a long gap in a recording costs nothing.
    pub repeat: u64,
}

/// The robot's gaze target over time, enough to answer "latest `RobotGaze` strictly before t"
/// for t at or after the latest message.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct GazeTracker {
    /// Log time and target of the latest message; `None` before the first.
    latest: Option<(LogTime, Option<usize>)>,
    /// The target in force just before `latest`'s log time (messages at the same log time as the
    /// latest one are not "before" it).
    before_latest: Option<usize>,
}

impl GazeTracker {
    fn set(&mut self, log_time: LogTime, target: Option<usize>) {
        match self.latest {
            Some((time, previous)) if time < log_time => self.before_latest = previous,
            Some(_) => {}
            None => self.before_latest = None,
        }
        self.latest = Some((log_time, target));
    }

    /// The target of the latest message strictly before `log_time`.
    fn before(&self, log_time: LogTime) -> Option<usize> {
        match self.latest {
            Some((time, target)) if time < log_time => target,
            Some(_) => self.before_latest,
            None => None,
        }
    }

    /// The target of the latest message so far.
    fn current(&self) -> Option<usize> {
        self.latest.and_then(|(_, target)| target)
    }
}

/// Audio of one participant in the frame being filled.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct FrameAudio {
    messages: u32,
    speaking_messages: u32,
}

/// The frame grid of one session.
#[derive(Debug, Clone)]
pub struct FrameGrid {
    frame_length: u64,
    staleness: u64,
    /// Log time of the first event: the grid's origin.
    origin: Option<LogTime>,
    /// Index of the frame being filled.
    current: u64,
    audio: Vec<FrameAudio>,
    prosody: Vec<Prosody>,
    gaze: GazeTracker,
    /// Gaze of the last completed frame; `None` until the first frame completes.
    previous_frame_gaze: Option<Option<usize>>,
    latest_heads: Vec<Option<(LogTime, HeadPose)>>,
    // Per-frame output buffers, reused.
    speaking: Vec<bool>,
    heads: Vec<Option<HeadPose>>,
}

impl FrameGrid {
    /// An empty grid for `group_size` participants; it starts at the first event's log time.
    pub fn new(group_size: usize, config: &PipelineConfig) -> FrameGrid {
        FrameGrid {
            // A zero-length frame would put every message in its own infinitely many frames.
            frame_length: config.frame_length_ns().max(1),
            staleness: (config.head_pose_staleness.max(0.0) * 1e9).round() as u64,
            origin: None,
            current: 0,
            audio: vec![FrameAudio::default(); group_size],
            prosody: vec![Prosody::default(); group_size],
            gaze: GazeTracker::default(),
            previous_frame_gaze: None,
            latest_heads: vec![None; group_size],
            speaking: vec![false; group_size],
            heads: vec![None; group_size],
        }
    }

    /// Frame length in nanoseconds.
    pub fn frame_length(&self) -> u64 {
        self.frame_length
    }

    /// The frame a message at `log_time` belongs to; the first call fixes the grid's origin.
    /// A time before the frame being filled (which a checked, time-ordered stream never has) is
    /// put in the frame being filled, as completed frames cannot change any more.
    pub fn frame_of(&mut self, log_time: LogTime) -> u64 {
        let origin = *self.origin.get_or_insert(log_time);
        let index = log_time.saturating_sub(origin) / self.frame_length;
        index.max(self.current)
    }

    /// Index of the frame being filled.
    pub fn current_index(&self) -> u64 {
        self.current
    }

    /// Log time at which frame `index` starts (the origin is 0 before the first event).
    pub fn frame_start(&self, index: u64) -> LogTime {
        self.origin
            .unwrap_or(0)
            .saturating_add(index.saturating_mul(self.frame_length))
    }

    /// Complete every frame before `index`, in order, handing each to `on_frame`; afterwards the
    /// frame being filled is `index` (unless it already was later).
    pub fn advance_to(&mut self, index: u64, mut on_frame: impl FnMut(&CompletedFrame)) {
        while self.current < index {
            let remaining = index - self.current;
            let repeat = if self.is_silent() { remaining } else { 1 };
            self.complete_frames(repeat, &mut on_frame);
        }
    }

    /// Whether the frame being filled, and so every frame after it until the next event, is
    /// the same empty frame: no audio in it, no head pose fresh at its end, and the robot's gaze
    /// as in the previous frame. (Frames only get later, so a stale pose stays stale.)
    fn is_silent(&self) -> bool {
        let end = self
            .frame_start(self.current)
            .saturating_add(self.frame_length);
        self.audio.iter().all(|audio| audio.messages == 0)
            && self.latest_heads.iter().all(|latest| {
                latest.is_none_or(|(time, _)| end.saturating_sub(time) > self.staleness)
            })
            && self.previous_frame_gaze == Some(self.gaze.current())
    }

    /// Complete the frame being filled (at the end of the recording, the last frame is final).
    pub fn complete_current(&mut self, on_frame: &mut impl FnMut(&CompletedFrame)) {
        self.complete_frames(1, on_frame);
    }

    /// Complete the frame being filled as the first of `repeat` identical frames.
    fn complete_frames(&mut self, repeat: u64, on_frame: &mut impl FnMut(&CompletedFrame)) {
        let start = self.frame_start(self.current);
        let end = start.saturating_add(self.frame_length);
        let mut speaker: Option<(usize, f64)> = None;
        for (node, audio) in self.audio.iter().enumerate() {
            let speaking = audio.speaking_messages * 2 > audio.messages;
            self.speaking[node] = speaking;
            let mean_energy = self.prosody[node].energy.mean();
            if let (true, Some(energy)) = (speaking, mean_energy) {
                // Strictly greater: on ties the lowest index, seen first, keeps the floor.
                if speaker.is_none_or(|(_, best)| energy > best) {
                    speaker = Some((node, energy));
                }
            }
        }
        for (slot, latest) in self.heads.iter_mut().zip(&self.latest_heads) {
            *slot = latest
                .filter(|(time, _)| end.saturating_sub(*time) <= self.staleness)
                .map(|(_, pose)| pose);
        }
        let gaze = self.gaze.current();
        let gaze_before = self.previous_frame_gaze.flatten();
        let frame = CompletedFrame {
            index: self.current,
            start,
            speaking: &self.speaking,
            speaker: speaker.map(|(node, _)| node),
            gaze,
            gaze_changed: self
                .previous_frame_gaze
                .is_some_and(|previous| previous != gaze),
            gaze_before,
            heads: &self.heads,
            prosody: &self.prosody,
            repeat,
        };
        on_frame(&frame);
        self.previous_frame_gaze = Some(gaze);
        self.audio.fill(FrameAudio::default());
        self.prosody.fill(Prosody::default());
        self.current = self.current.saturating_add(repeat);
    }

    /// Add one audio message to the frame being filled. Returns false (and ignores it) for a
    /// participant outside the group.
    pub fn add_audio(&mut self, audio: &AudioFrame) -> bool {
        let (Some(counts), Some(prosody)) = (
            self.audio.get_mut(audio.participant),
            self.prosody.get_mut(audio.participant),
        ) else {
            return false;
        };
        counts.messages += 1;
        counts.speaking_messages += u32::from(audio.speaking);
        prosody.push(audio);
        true
    }

    /// Record one body-tracker frame. Returns false if some entry named a participant outside
    /// the group (those entries are ignored).
    pub fn set_heads(&mut self, log_time: LogTime, heads: &[HeadPose]) -> bool {
        let mut all_known = true;
        for head in heads {
            match self.latest_heads.get_mut(head.participant) {
                Some(slot) => *slot = Some((log_time, *head)),
                None => all_known = false,
            }
        }
        all_known
    }

    /// Record a robot gaze message. A target outside the group counts as no participant.
    pub fn set_gaze(&mut self, log_time: LogTime, target: Option<usize>) {
        let target = target.filter(|&node| node < self.audio.len());
        self.gaze.set(log_time, target);
    }

    /// The robot's gaze target at `log_time` (latest `RobotGaze` strictly before it), for any
    /// time at or after the latest gaze message.
    pub fn gaze_before(&self, log_time: LogTime) -> Option<usize> {
        self.gaze.before(log_time)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    /// The frames a grid hands out, copied.
    #[derive(Debug, Clone, PartialEq)]
    struct Seen {
        index: u64,
        speaking: Vec<bool>,
        speaker: Option<usize>,
        gaze: Option<usize>,
        gaze_changed: bool,
        gaze_before: Option<usize>,
        tracked: Vec<bool>,
        repeat: u64,
    }

    fn collect(grid: &mut FrameGrid, up_to: u64) -> Vec<Seen> {
        let mut seen = Vec::new();
        grid.advance_to(up_to, |frame| {
            seen.push(Seen {
                index: frame.index,
                speaking: frame.speaking.to_vec(),
                speaker: frame.speaker,
                gaze: frame.gaze,
                gaze_changed: frame.gaze_changed,
                gaze_before: frame.gaze_before,
                tracked: frame.heads.iter().map(Option::is_some).collect(),
                repeat: frame.repeat,
            })
        });
        seen
    }

    fn audio(participant: usize, energy: f64, speaking: bool) -> AudioFrame {
        AudioFrame {
            participant,
            energy,
            pitch: None,
            speaking,
        }
    }

    fn head(participant: usize) -> HeadPose {
        HeadPose {
            participant,
            position: [participant as f64, 0.0, 0.0],
            orientation: [0.0, 0.0, 0.0, 1.0],
        }
    }

    #[test]
    fn messages_fall_into_floor_frames_from_the_first_event() {
        // Origin 1000 ms, frames of 100 ms: 1099 ms → 0, 1100 ms → 1, 1350 ms → 3.
        let mut grid = FrameGrid::new(2, &PipelineConfig::default());
        assert_eq!(grid.frame_of(1000 * MS), 0);
        assert_eq!(grid.frame_of(1099 * MS), 0);
        assert_eq!(grid.frame_of(1100 * MS), 1);
        assert_eq!(grid.frame_of(1350 * MS), 3);
        assert_eq!(grid.frame_start(3), 1300 * MS);
    }

    #[test]
    fn speaking_needs_more_than_half_and_the_loudest_speaker_wins() {
        let mut grid = FrameGrid::new(3, &PipelineConfig::default());
        grid.frame_of(0);
        // Node 0: 2 of 4 speaking = exactly half → not speaking, although it is the loudest.
        for speaking in [true, true, false, false] {
            grid.add_audio(&audio(0, -10.0, speaking));
        }
        // Node 1: 2 of 3 speaking, mean energy (−30 −30 −60)/3 = −40.
        grid.add_audio(&audio(1, -30.0, true));
        grid.add_audio(&audio(1, -30.0, true));
        grid.add_audio(&audio(1, -60.0, false));
        // Node 2: 1 of 1 speaking, mean energy −35 > −40: the main speaker.
        grid.add_audio(&audio(2, -35.0, true));
        let seen = collect(&mut grid, 1);
        assert_eq!(seen[0].speaking, vec![false, true, true]);
        assert_eq!(seen[0].speaker, Some(2));
    }

    #[test]
    fn ties_for_the_main_speaker_go_to_the_lowest_index() {
        let mut grid = FrameGrid::new(3, &PipelineConfig::default());
        grid.frame_of(0);
        grid.add_audio(&audio(2, -20.0, true));
        grid.add_audio(&audio(1, -20.0, true));
        let seen = collect(&mut grid, 1);
        assert_eq!(seen[0].speaker, Some(1));
    }

    #[test]
    fn silent_and_empty_frames_have_no_speaker() {
        let mut grid = FrameGrid::new(2, &PipelineConfig::default());
        grid.frame_of(0);
        grid.add_audio(&audio(0, -20.0, false));
        let seen = collect(&mut grid, 3);
        assert!(seen.iter().all(|frame| frame.speaker.is_none()));
        // Frame 0 has audio; frames 1 and 2 have nothing at all: one silent stretch of two.
        assert_eq!(
            seen.iter().map(|f| (f.index, f.repeat)).collect::<Vec<_>>(),
            [(0, 1), (1, 2)]
        );
    }

    #[test]
    fn a_gap_of_years_is_one_silent_stretch() {
        // Heads at 0 ms go stale after 500 ms (frame 5 ends at 600 ms); gaze on node 1 from the
        // start. The next event is ten years later: frames 0..=4 one by one (a fresh head), then
        // one stretch for the rest, whose frames all keep the gaze on node 1.
        let mut grid = FrameGrid::new(2, &PipelineConfig::default());
        grid.frame_of(0);
        grid.set_gaze(0, Some(1));
        grid.set_heads(0, &[head(0)]);
        let ten_years = 10 * 365 * 24 * 3600 * 1_000 * MS;
        let last = grid.frame_of(ten_years);
        assert_eq!(last, ten_years / (100 * MS));
        let seen = collect(&mut grid, last);
        let repeats: Vec<u64> = seen.iter().map(|f| f.repeat).collect();
        assert_eq!(repeats[..5], [1, 1, 1, 1, 1]);
        assert_eq!(seen.len(), 6);
        assert_eq!(repeats.iter().sum::<u64>(), last);
        assert_eq!(seen[5].index, 5);
        assert_eq!(seen[5].tracked, vec![false, false]);
        assert_eq!(seen[5].gaze, Some(1));
        assert!(!seen[5].gaze_changed);
    }

    #[test]
    fn gaze_at_frame_end_and_changes() {
        // Frame 0: no gaze yet. Frame 1 (100–199 ms): gaze 1 at 150 ms. Frame 2: nothing new.
        // Frame 3: gaze 0 at 300 ms, then none at 350 ms → the frame ends on none.
        let mut grid = FrameGrid::new(2, &PipelineConfig::default());
        grid.frame_of(0);
        let frame = grid.frame_of(150 * MS);
        let mut seen = collect(&mut grid, frame);
        grid.set_gaze(150 * MS, Some(1));
        let frame = grid.frame_of(300 * MS);
        seen.extend(collect(&mut grid, frame));
        grid.set_gaze(300 * MS, Some(0));
        grid.set_gaze(350 * MS, None);
        seen.extend(collect(&mut grid, 4));
        let gazes: Vec<_> = seen.iter().map(|f| f.gaze).collect();
        assert_eq!(gazes, [None, Some(1), Some(1), None]);
        let changed: Vec<_> = seen.iter().map(|f| f.gaze_changed).collect();
        assert_eq!(changed, [false, true, false, true]);
        let before: Vec<_> = seen.iter().map(|f| f.gaze_before).collect();
        assert_eq!(before, [None, None, Some(1), Some(1)]);
        // Strictly before 350 ms the target was 0; at 351 ms it is none.
        assert_eq!(grid.gaze_before(350 * MS), Some(0));
        assert_eq!(grid.gaze_before(351 * MS), None);
    }

    #[test]
    fn gaze_set_on_the_first_frame_is_not_a_change() {
        let mut grid = FrameGrid::new(2, &PipelineConfig::default());
        grid.frame_of(0);
        grid.set_gaze(0, Some(1));
        let seen = collect(&mut grid, 1);
        assert_eq!((seen[0].gaze, seen[0].gaze_changed), (Some(1), false));
    }

    #[test]
    fn head_poses_go_stale_after_half_a_second() {
        // Pose of node 0 at 50 ms. Frame k ends at (k+1)·100 ms: age at the end of frame 4 is
        // 500 − 50 = 450 ms ≤ 500 (tracked); frame 5 ends at 600 ms: 550 ms old → missing.
        // Node 1 is never tracked.
        let mut grid = FrameGrid::new(2, &PipelineConfig::default());
        grid.frame_of(0);
        grid.set_heads(50 * MS, &[head(0)]);
        let seen = collect(&mut grid, 6);
        let tracked: Vec<bool> = seen.iter().map(|f| f.tracked[0]).collect();
        assert_eq!(tracked, [true, true, true, true, true, false]);
        assert!(seen.iter().all(|f| !f.tracked[1]));
    }

    #[test]
    fn pose_exactly_at_the_staleness_limit_is_tracked() {
        // Pose at 100 ms, frame 5 ends at 600 ms: exactly 0.5 s old → tracked; frame 6 → not.
        let mut grid = FrameGrid::new(1, &PipelineConfig::default());
        grid.frame_of(0);
        let frame = grid.frame_of(100 * MS);
        let mut seen = collect(&mut grid, frame);
        grid.set_heads(100 * MS, &[head(0)]);
        seen.extend(collect(&mut grid, 7));
        let tracked: Vec<bool> = seen.iter().map(|f| f.tracked[0]).collect();
        assert_eq!(tracked, [false, true, true, true, true, true, false]);
    }

    #[test]
    fn unknown_participants_are_refused() {
        let mut grid = FrameGrid::new(2, &PipelineConfig::default());
        grid.frame_of(0);
        assert!(!grid.add_audio(&audio(5, -20.0, true)));
        assert!(!grid.set_heads(0, &[head(0), head(7)]));
        grid.set_gaze(0, Some(9));
        let seen = collect(&mut grid, 1);
        assert_eq!(seen[0].speaker, None);
        assert_eq!(seen[0].gaze, None);
        assert_eq!(seen[0].tracked, vec![true, false]);
    }
}
