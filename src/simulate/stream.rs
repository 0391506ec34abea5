//! Rendering a plan into time-ordered events, lazily: audio at 100 Hz per participant, head
//! poses at 30 Hz, robot gaze at 10 Hz, and the robot's sparse events, merged by log time.
//! Only the current frame's state is held, so a session of any length streams in constant memory.

use super::conversation::{Plan, RobotEvent};
use super::tracking::Tracker;
use super::voice::Microphones;
use crate::model::{AudioFrame, Event, EventKind, LogTime, RobotAction};
use std::collections::VecDeque;

const AUDIO_PERIOD_NS: u64 = 10_000_000;
/// The tracker's clock is not the audio clock: its frames start 4 ms later.
const HEADS_OFFSET_NS: u64 = 4_000_000;
const GAZE_PERIOD_NS: u64 = 100_000_000;
const GAZE_OFFSET_NS: u64 = 5_000_000;

/// Seconds from the session start to a log-time offset in ns, on a microsecond grid.
pub fn seconds_to_ns(seconds: f64) -> u64 {
    ((seconds.max(0.0) * 1e6).round() as u64) * 1000
}

/// The streams, in the order they are emitted when their times are equal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Stream {
    Robot,
    Audio,
    Heads,
    Gaze,
}

/// Time-ordered events of a simulated session (see [`super::Simulation::events`]).
pub struct EventStream<'a> {
    plan: &'a Plan,
    start: LogTime,
    duration_ns: u64,
    microphones: Microphones,
    tracker: Tracker,
    next_robot_event: usize,
    next_audio_frame: u64,
    next_head_frame: u64,
    next_gaze_frame: u64,
    gaze_cursor: usize,
    buffer: VecDeque<Event>,
}

impl<'a> EventStream<'a> {
    pub(super) fn new(
        plan: &'a Plan,
        start: LogTime,
        microphones: Microphones,
        tracker: Tracker,
    ) -> Self {
        EventStream {
            plan,
            start,
            duration_ns: seconds_to_ns(plan.duration),
            microphones,
            tracker,
            next_robot_event: 0,
            next_audio_frame: 0,
            next_head_frame: 0,
            next_gaze_frame: 0,
            gaze_cursor: 0,
            buffer: VecDeque::new(),
        }
    }

    /// The microphones, whose [`Microphones::sources`] are those of the latest audio frame
    /// rendered (when the last participant's frame of a time has been taken, the frame of that
    /// time).
    pub fn microphones(&self) -> &Microphones {
        &self.microphones
    }

    fn audio_offset(&self) -> u64 {
        self.next_audio_frame * AUDIO_PERIOD_NS
    }

    fn head_offset(&self) -> u64 {
        HEADS_OFFSET_NS + self.next_head_frame * 1_000_000_000 / 30
    }

    fn gaze_offset(&self) -> u64 {
        GAZE_OFFSET_NS + self.next_gaze_frame * GAZE_PERIOD_NS
    }

    /// The stream whose next event comes first, with its offset from the start.
    fn next_stream(&self) -> Option<(u64, Stream)> {
        let mut candidates = Vec::with_capacity(4);
        if let Some((at, _)) = self.plan.robot_events.get(self.next_robot_event) {
            candidates.push((seconds_to_ns(*at), Stream::Robot));
        }
        candidates.push((self.audio_offset(), Stream::Audio));
        candidates.push((self.head_offset(), Stream::Heads));
        candidates.push((self.gaze_offset(), Stream::Gaze));
        candidates
            .into_iter()
            .filter(|(offset, _)| *offset < self.duration_ns)
            .min()
    }

    fn render(&mut self, offset: u64, stream: Stream) {
        let log_time = self.start + offset;
        let seconds = offset as f64 / 1e9;
        match stream {
            Stream::Robot => {
                let Some((_, event)) = self.plan.robot_events.get(self.next_robot_event) else {
                    return;
                };
                self.next_robot_event += 1;
                let kind = match event.clone() {
                    RobotEvent::Decision(reason) => EventKind::DecisionPoint { reason },
                    RobotEvent::Action {
                        who,
                        what,
                        utterance,
                    } => EventKind::RobotAction(RobotAction {
                        who,
                        what,
                        utterance,
                    }),
                    RobotEvent::Topic { index, question } => EventKind::Topic { index, question },
                };
                self.buffer.push_back(Event { log_time, kind });
            }
            Stream::Audio => {
                self.next_audio_frame += 1;
                let samples =
                    self.microphones
                        .frame(seconds, &self.plan.talk, &self.plan.robot_speech);
                for (participant, sample) in samples.into_iter().enumerate() {
                    self.buffer.push_back(Event {
                        log_time,
                        kind: EventKind::Audio(AudioFrame {
                            participant,
                            energy: sample.energy,
                            pitch: sample.pitch,
                            speaking: sample.speaking,
                        }),
                    });
                }
            }
            Stream::Heads => {
                self.next_head_frame += 1;
                let poses = self.tracker.frame(seconds, &self.plan.floor);
                self.buffer.push_back(Event {
                    log_time,
                    kind: EventKind::HeadPoses(poses),
                });
            }
            Stream::Gaze => {
                self.next_gaze_frame += 1;
                let gaze = &self.plan.gaze;
                while self.gaze_cursor + 1 < gaze.len()
                    && gaze[self.gaze_cursor + 1].start <= seconds
                {
                    self.gaze_cursor += 1;
                }
                let target = gaze.get(self.gaze_cursor).and_then(|d| d.target);
                self.buffer.push_back(Event {
                    log_time,
                    kind: EventKind::RobotGaze { target },
                });
            }
        }
    }
}

impl Iterator for EventStream<'_> {
    type Item = Event;

    fn next(&mut self) -> Option<Event> {
        while self.buffer.is_empty() {
            let (offset, stream) = self.next_stream()?;
            self.render(offset, stream);
        }
        self.buffer.pop_front()
    }
}
