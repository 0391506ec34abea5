//! The streaming state of one session: events in, one decision graph per decision point out.
//!
//! [`SessionState`] ties the frame grid, the turn and topic accumulators and the decision points
//! together. Its memory depends only on the group size (O(|P|²) for the edges) and on the current
//! turn's running sums: it never keeps per-frame history, so a session of any length streams
//! through it, and the same code could run live on a robot.
//!
//! Timing rules (SPEC sections 2–3), as implemented:
//! - A frame is final once an event of a later frame arrives; each event first completes every
//!   earlier frame, so a decision at frame f sees exactly the completed frames before f.
//! - Logged decisions: the decision's gaze "at the decision" is the latest `RobotGaze` strictly
//!   before its log time; a `tgm.Topic` counts for decisions after it and resets the topic's
//!   speech counts from its own frame on.
//! - Speech-derived decisions are only known when their frame completes; their log time is the
//!   frame's start, so their gaze "at the decision" is the previous frame's gaze, and actions and
//!   topics in their frame (at or after its start) are applied after the decision is made.
//! - The logged action of a decision is the first `tgm.RobotAction` at or after it and before the
//!   next decision; an action that no decision awaits (before the first decision, or a second one
//!   after the same decision) belongs to no decision and is only logged at debug level.

use crate::config::{DecisionSource, PipelineConfig};
use crate::features::speech_share::participation;
use crate::features::turn::TurnAccumulator;
use crate::features::{DecisionGraph, LoggedAction};
use crate::frames::{CompletedFrame, FrameGrid};
use crate::record::{DecisionReason, Event, EventKind, LogTime, RobotAction};
use crate::turns::{SpeechDecisions, TopicSpeech};

/// The streaming state of one session.
#[derive(Debug, Clone)]
pub struct SessionState {
    grid: FrameGrid,
    decisions: DecisionTracker,
    /// Whether any event has been pushed (the grid's origin is set).
    started: bool,
}

/// Everything but the grid, so frames borrowed from the grid can be folded in here.
#[derive(Debug, Clone)]
struct DecisionTracker {
    source: DecisionSource,
    turn: TurnAccumulator,
    topic: TopicSpeech,
    speech: SpeechDecisions,
    /// The latest decision, until its logged action is known.
    pending: Option<DecisionGraph>,
    next_index: u32,
    /// Speech-derived decisions only: the first action and the topic starts in the frame being
    /// filled, applied once that frame completes (after a decision it may open).
    frame_action: Option<LoggedAction>,
    frame_topics: u32,
}

impl SessionState {
    /// The state before the first event of a session of `group_size` participants.
    pub fn new(group_size: usize, config: &PipelineConfig) -> SessionState {
        let grid = FrameGrid::new(group_size, config);
        let min_pause = (config.min_pause.max(0.0) * 1e9).round() as u64;
        let speech = SpeechDecisions::new(group_size, grid.frame_length(), min_pause);
        SessionState {
            grid,
            decisions: DecisionTracker {
                source: config.decision_points,
                turn: TurnAccumulator::new(group_size),
                topic: TopicSpeech::new(group_size),
                speech,
                pending: None,
                next_index: 0,
                frame_action: None,
                frame_topics: 0,
            },
            started: false,
        }
    }

    /// Feed one event (time-ordered). Completed decision graphs are appended to `out`: a decision
    /// completes when its logged robot action is known (first `RobotAction` at or after it and
    /// before the next decision), i.e. at the next action or next decision.
    pub fn push(&mut self, event: &Event, out: &mut Vec<DecisionGraph>) {
        self.started = true;
        let frame = self.grid.frame_of(event.log_time);
        let decisions = &mut self.decisions;
        self.grid
            .advance_to(frame, |completed| decisions.on_frame(completed, out));
        let speech_derived = self.decisions.source == DecisionSource::Speech;
        match &event.kind {
            EventKind::Audio(audio) => {
                if !self.grid.add_audio(audio) {
                    tracing::warn!(
                        log_time = event.log_time,
                        participant = audio.participant,
                        "audio of a participant outside the group ignored"
                    );
                }
            }
            EventKind::HeadPoses(heads) => {
                if !self.grid.set_heads(event.log_time, heads) {
                    tracing::warn!(
                        log_time = event.log_time,
                        "head pose of a participant outside the group ignored"
                    );
                }
            }
            EventKind::RobotGaze { target } => self.grid.set_gaze(event.log_time, *target),
            EventKind::DecisionPoint { reason } => {
                if !speech_derived {
                    let gazed_now = self.grid.gaze_before(event.log_time);
                    self.decisions
                        .decide(event.log_time, Some(*reason), gazed_now, out);
                }
            }
            EventKind::RobotAction(action) => {
                let action = logged(action);
                if speech_derived {
                    self.decisions.frame_action.get_or_insert(action);
                } else {
                    self.decisions.assign_action(action, event.log_time, out);
                }
            }
            EventKind::Topic { .. } => {
                if speech_derived {
                    self.decisions.frame_topics += 1;
                } else {
                    self.decisions.topic.start_topic();
                }
            }
        }
    }

    /// End of the recording: flush the last decision(s).
    pub fn finish(mut self, out: &mut Vec<DecisionGraph>) {
        if self.started && self.decisions.source == DecisionSource::Speech {
            // The frame being filled is final now, and may itself open a turn.
            let decisions = &mut self.decisions;
            self.grid
                .complete_current(&mut |completed: &CompletedFrame| {
                    decisions.on_frame(completed, out)
                });
        }
        if let Some(last) = self.decisions.pending.take() {
            out.push(last);
        }
    }
}

fn logged(action: &RobotAction) -> LoggedAction {
    LoggedAction {
        who: Some(action.who),
        what: action.what,
    }
}

impl DecisionTracker {
    fn on_frame(&mut self, frame: &CompletedFrame, out: &mut Vec<DecisionGraph>) {
        let speech_derived = self.source == DecisionSource::Speech;
        if speech_derived && self.speech.observe(frame.index, frame.speaker) {
            self.decide(frame.start, None, frame.gaze_before, out);
        }
        for _ in 0..std::mem::take(&mut self.frame_topics) {
            self.topic.start_topic();
        }
        self.turn.add_frame(frame);
        self.topic.add_frame(frame.speaker);
        if let Some(action) = self.frame_action.take() {
            self.assign_action(action, frame.start, out);
        }
    }

    /// A decision point at `log_time`: its turn is every frame completed since the previous one.
    fn decide(
        &mut self,
        log_time: LogTime,
        reason: Option<DecisionReason>,
        gazed_now: Option<usize>,
        out: &mut Vec<DecisionGraph>,
    ) {
        if let Some(previous) = self.pending.take() {
            out.push(previous);
        }
        let features = self
            .turn
            .features(&participation(self.topic.main_speaker_frames()), gazed_now);
        self.pending = Some(DecisionGraph {
            decision_index: self.next_index,
            log_time,
            reason,
            turn_frames: features.turn_frames,
            topic_index: self.topic.topic_index(),
            nodes: features.nodes,
            edges: features.edges,
            global: features.global,
            robot_action: None,
        });
        self.next_index = self.next_index.saturating_add(1);
        self.turn.reset();
    }

    fn assign_action(
        &mut self,
        action: LoggedAction,
        log_time: LogTime,
        out: &mut Vec<DecisionGraph>,
    ) {
        match self.pending.take() {
            Some(mut decision) => {
                decision.robot_action = Some(action);
                out.push(decision);
            }
            None => tracing::debug!(log_time, "robot action that no decision awaits"),
        }
    }
}
