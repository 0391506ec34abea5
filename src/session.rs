//! The streaming state of one session: events in, one decision graph per decision point out.
//!
//! [`SessionState`] ties the frame grid, the turn and topic accumulators and the decision points
//! together. Its memory depends only on the group size (O(|P|²) for the edges) and on the current
//! turn's running sums: it never keeps per-frame history, so a session of any length streams
//! through it, and the same code runs live (`tgm replay`) and in batch (`tgm convert`, through
//! [`Batch`], which puts each decision's logged action into its graph).
//!
//! What comes out, as soon as it is known ([`SessionOutput`]): a decision's graph at the decision
//! point itself, before the robot acts (a live policy needs the features of the decision it must
//! take), and the decision's logged action later, as its own output, once it is known: at the
//! first action after it, or as none at the next decision or the end.
//!
//! Timing rules (contract sections 2–3), as implemented:
//! - A frame is final once an event of a later frame arrives, or once the clock is advanced past
//!   its end ([`SessionState::advance`]: "every event before T has been pushed"), so frames also
//!   complete in silence; each event first completes every earlier frame, so a decision at frame
//!   f sees exactly the completed frames before f.
//! - Logged decisions: the decision's gaze "at the decision" is the latest `RobotGaze` strictly
//!   before its log time; a `tgm.Topic` counts for decisions after it and resets the topic's
//!   speech counts from its own frame on.
//! - With speech-derived decision points, the logged `tgm.DecisionPoint` messages are ignored.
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
use crate::model::{DecisionReason, Event, EventKind, HeadPose, LogTime, RobotAction};
use crate::turns::{SpeechDecisions, TopicSpeech};

/// What a session state hands out, in the order it becomes known.
#[derive(Debug, Clone, PartialEq)]
pub enum SessionOutput {
    /// A decision point: its graph, features only (`robot_action` is always `None` here).
    Decision(DecisionGraph),
    /// The logged action of decision `decision_index` (the latest decision handed out), or
    /// `None` once it is known that it has none.
    Action {
        decision_index: u32,
        action: Option<LoggedAction>,
    },
    /// A completed frame, after any decision it opens; only from a state made
    /// [`SessionState::with_frames`].
    Frame(FrameView),
}

/// What a view of a session (the report, an annotated recording) shows of one completed frame.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameView {
    /// Position on the grid (0 = the frame of the first event).
    pub index: u64,
    /// Log time of the frame's start.
    pub start: LogTime,
    /// Identical consecutive frames this one stands for (a silent stretch is handed out once).
    pub repeat: u64,
    /// `speaking[i]`: whether i speaks in the frame (contract section 2).
    pub speaking: Vec<bool>,
    /// The main speaker: the speaking participant with the highest mean energy.
    pub speaker: Option<usize>,
    /// The robot's gaze target at the frame's end.
    pub gaze: Option<usize>,
    /// Each participant's head pose in force at the frame's end, if not stale.
    pub heads: Vec<Option<HeadPose>>,
}

impl FrameView {
    fn of(frame: &CompletedFrame) -> FrameView {
        FrameView {
            index: frame.index,
            start: frame.start,
            repeat: frame.repeat,
            speaking: frame.speaking.to_vec(),
            speaker: frame.speaker,
            gaze: frame.gaze,
            heads: frame.heads.to_vec(),
        }
    }
}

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
    /// The index of the latest decision, until its logged action is known.
    awaiting_action: Option<u32>,
    next_index: u32,
    /// Speech-derived decisions only: the first action and the topic starts in the frame being
    /// filled, applied once that frame completes (after a decision it may open).
    frame_action: Option<LoggedAction>,
    frame_topics: u32,
    /// Hand out every completed frame too ([`SessionState::with_frames`]).
    frames: bool,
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
                awaiting_action: None,
                next_index: 0,
                frame_action: None,
                frame_topics: 0,
                frames: false,
            },
            started: false,
        }
    }

    /// Feed one event (time-ordered). What it makes known is appended to `out`: a decision's
    /// graph at its decision point, a decision's logged action (the first `RobotAction` at or
    /// after it and before the next decision) at that action, or as none at the next decision.
    pub fn push(&mut self, event: &Event, out: &mut Vec<SessionOutput>) {
        self.started = true;
        let frame = self.grid.frame_of(event.log_time);
        self.complete_frames_before(frame, out);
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

    /// Also hand out each completed frame ([`SessionOutput::Frame`]): for views of a session.
    /// Conversion leaves it off, as a frame costs an allocation and a dataset keeps none.
    pub fn with_frames(mut self) -> SessionState {
        self.decisions.frames = true;
        self
    }

    /// The clock: every event before `now` has been pushed, so every frame that ends at or before
    /// it is final. Completes those frames (a speech-derived decision among them is handed out
    /// now, not when the next event comes). Before the first event there is no grid yet, and a
    /// time before the frame being filled changes nothing.
    pub fn advance(&mut self, now: LogTime, out: &mut Vec<SessionOutput>) {
        if !self.started {
            return;
        }
        let frame = self.grid.frame_of(now);
        self.complete_frames_before(frame, out);
    }

    fn complete_frames_before(&mut self, frame: u64, out: &mut Vec<SessionOutput>) {
        let decisions = &mut self.decisions;
        self.grid
            .advance_to(frame, |completed| decisions.on_frame(completed, out));
    }

    /// End of the recording: the last decisions, and that the latest has no action if none came.
    pub fn finish(mut self, out: &mut Vec<SessionOutput>) {
        if self.started && self.decisions.source == DecisionSource::Speech {
            // The frame being filled is final now, and may itself open a turn.
            let decisions = &mut self.decisions;
            self.grid
                .complete_current(&mut |completed: &CompletedFrame| {
                    decisions.on_frame(completed, out)
                });
        }
        self.decisions.no_action(out);
    }
}

/// A session state for a dataset: each decision's graph is held until its logged action is known,
/// and handed out with it. At most one graph waits.
#[derive(Debug, Clone)]
pub struct Batch {
    state: SessionState,
    waiting: Option<DecisionGraph>,
    outputs: Vec<SessionOutput>,
}

impl Batch {
    pub fn new(group_size: usize, config: &PipelineConfig) -> Batch {
        Batch {
            state: SessionState::new(group_size, config),
            waiting: None,
            outputs: Vec::new(),
        }
    }

    /// Feed one event (time-ordered); decisions whose action is now known go to `out`.
    pub fn push(&mut self, event: &Event, out: &mut Vec<DecisionGraph>) {
        self.state.push(event, &mut self.outputs);
        complete(&mut self.waiting, &mut self.outputs, out);
    }

    /// End of the recording: the last decision.
    pub fn finish(self, out: &mut Vec<DecisionGraph>) {
        let Batch {
            state,
            mut waiting,
            mut outputs,
        } = self;
        state.finish(&mut outputs);
        complete(&mut waiting, &mut outputs, out);
    }
}

/// Puts each action into the graph waiting for it, and hands that graph out.
fn complete(
    waiting: &mut Option<DecisionGraph>,
    outputs: &mut Vec<SessionOutput>,
    out: &mut Vec<DecisionGraph>,
) {
    // Nearly every event makes nothing known; a drain of nothing still costs some 60
    // instructions an event.
    if outputs.is_empty() {
        return;
    }
    for output in outputs.drain(..) {
        match output {
            SessionOutput::Decision(graph) => *waiting = Some(graph),
            SessionOutput::Action {
                decision_index,
                action,
            } => {
                // The state hands out the action of its latest decision only, after it.
                if let Some(mut graph) = waiting.take() {
                    debug_assert_eq!(graph.decision_index, decision_index);
                    graph.robot_action = action;
                    out.push(graph);
                }
            }
            // A batch state is never made with frames.
            SessionOutput::Frame(_) => {}
        }
    }
}

/// Put a logged action into the graph it belongs to, for a view that keeps a session's decisions
/// (the state hands out the action of its latest decision only, after it).
pub fn record_action(
    decisions: &mut [DecisionGraph],
    decision_index: u32,
    action: Option<LoggedAction>,
) {
    if let Some(graph) = decisions
        .last_mut()
        .filter(|graph| graph.decision_index == decision_index)
    {
        graph.robot_action = action;
    }
}

fn logged(action: &RobotAction) -> LoggedAction {
    LoggedAction {
        who: Some(action.who),
        what: action.what,
    }
}

impl DecisionTracker {
    fn on_frame(&mut self, frame: &CompletedFrame, out: &mut Vec<SessionOutput>) {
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
        if self.frames {
            out.push(SessionOutput::Frame(FrameView::of(frame)));
        }
    }

    /// A decision point at `log_time`: its turn is every frame completed since the previous one.
    fn decide(
        &mut self,
        log_time: LogTime,
        reason: Option<DecisionReason>,
        gazed_now: Option<usize>,
        out: &mut Vec<SessionOutput>,
    ) {
        self.no_action(out);
        let features = self
            .turn
            .features(&participation(self.topic.main_speaker_frames()), gazed_now);
        out.push(SessionOutput::Decision(DecisionGraph {
            decision_index: self.next_index,
            log_time,
            reason,
            turn_frames: features.turn_frames,
            topic_index: self.topic.topic_index(),
            nodes: features.nodes,
            edges: features.edges,
            global: features.global,
            robot_action: None,
        }));
        self.awaiting_action = Some(self.next_index);
        self.next_index = self.next_index.saturating_add(1);
        self.turn.reset();
    }

    fn assign_action(
        &mut self,
        action: LoggedAction,
        log_time: LogTime,
        out: &mut Vec<SessionOutput>,
    ) {
        match self.awaiting_action.take() {
            Some(decision_index) => out.push(SessionOutput::Action {
                decision_index,
                action: Some(action),
            }),
            None => tracing::debug!(log_time, "robot action that no decision awaits"),
        }
    }

    /// The latest decision, if it still awaits its action, has none: a later decision came, or
    /// the recording ended.
    fn no_action(&mut self, out: &mut Vec<SessionOutput>) {
        if let Some(decision_index) = self.awaiting_action.take() {
            out.push(SessionOutput::Action {
                decision_index,
                action: None,
            });
        }
    }
}

#[cfg(test)]
mod tests {
    //! Tiny event sequences whose features are worked out by hand from contract sections 2–4.
    //! Frames are 100 ms (the default 10 Hz); times are in milliseconds from the first event.

    use super::*;
    use crate::features::EdgeFeatures;
    use crate::model::{ActionKind, Addressee, AudioFrame, HeadPose};

    const MS: u64 = 1_000_000;
    const IDENTITY: [f64; 4] = [0.0, 0.0, 0.0, 1.0];

    fn event(ms: u64, kind: EventKind) -> Event {
        Event {
            log_time: ms * MS,
            kind,
        }
    }

    fn audio(
        ms: u64,
        participant: usize,
        energy: f64,
        pitch: Option<f64>,
        speaking: bool,
    ) -> Event {
        event(
            ms,
            EventKind::Audio(AudioFrame {
                participant,
                energy,
                pitch,
                speaking,
            }),
        )
    }

    fn gaze(ms: u64, target: Option<usize>) -> Event {
        event(ms, EventKind::RobotGaze { target })
    }

    fn heads(ms: u64, positions: &[(usize, [f64; 3])]) -> Event {
        let poses = positions
            .iter()
            .map(|&(participant, position)| HeadPose {
                participant,
                position,
                orientation: IDENTITY,
            })
            .collect();
        event(ms, EventKind::HeadPoses(poses))
    }

    fn decision(ms: u64) -> Event {
        event(
            ms,
            EventKind::DecisionPoint {
                reason: DecisionReason::ParticipantTurn,
            },
        )
    }

    fn action(ms: u64, who: usize, what: ActionKind) -> Event {
        event(
            ms,
            EventKind::RobotAction(RobotAction {
                who: Addressee::Participant(who),
                what,
                utterance: None,
            }),
        )
    }

    fn topic(ms: u64) -> Event {
        event(
            ms,
            EventKind::Topic {
                index: 1,
                question: "What would a robot do in your kitchen?".to_string(),
            },
        )
    }

    fn run(group_size: usize, config: &PipelineConfig, events: &[Event]) -> Vec<DecisionGraph> {
        let mut state = Batch::new(group_size, config);
        let mut out = Vec::new();
        for event in events {
            state.push(event, &mut out);
        }
        state.finish(&mut out);
        out
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-12
    }

    #[test]
    fn an_hour_of_silence_is_one_long_turn() {
        // p0 speaks in frame 0 only; the robot looks at p1 from 0 ms; the next event is a
        // decision one hour later, at frame 36 000. The turn is frames 0..36 000: N = 36 000,
        // p0 the main speaker in 1 of them, the gaze on p1 in all of them.
        let hour_ms = 3_600_000;
        let graphs = run(
            2,
            &PipelineConfig::default(),
            &[
                gaze(0, Some(1)),
                audio(0, 0, -20.0, Some(150.0), true),
                decision(hour_ms),
            ],
        );
        assert_eq!(graphs.len(), 1);
        let graph = &graphs[0];
        assert_eq!(graph.turn_frames, 36_000);
        assert!(close(graph.nodes[0].turn_speaking, 1.0 / 36_000.0));
        assert!(close(graph.nodes[1].turn_gazed, 1.0));
        assert!(close(graph.nodes[0].turn_gazed, 0.0));
        assert!(close(graph.global.gaze_change_share, 0.0));
        assert!(close(graph.nodes[0].speech_share, 1.0));
    }

    fn assert_close(actual: f64, expected: f64, what: &str) {
        assert!(close(actual, expected), "{what}: {actual} != {expected}");
    }

    fn column(
        graph: &DecisionGraph,
        feature: fn(&crate::features::NodeFeatures) -> f64,
    ) -> Vec<f64> {
        graph.nodes.iter().map(feature).collect()
    }

    /// A dyad over frames 0–2, with decisions at 250 ms (frame 2) and 300 ms (frame 3).
    fn dyad_events() -> Vec<Event> {
        vec![
            // Frame 0: p0 speaks (−20 dB, 200 Hz), p1 listens; the robot looks at p1; heads 1 m
            // apart on the x axis, both facing +x.
            audio(0, 0, -20.0, Some(200.0), true),
            audio(0, 1, -40.0, None, false),
            gaze(0, Some(1)),
            heads(0, &[(0, [0.0, 0.0, 0.0]), (1, [1.0, 0.0, 0.0])]),
            // Frame 1: p0 speaks again (−30 dB, 100 Hz); the robot turns to p0.
            audio(100, 0, -30.0, Some(100.0), true),
            audio(100, 1, -40.0, Some(90.0), false),
            gaze(150, Some(0)),
            // Frame 2: p1 takes the floor; these messages precede the decision but belong to
            // frame 2, hence to the next turn.
            audio(200, 0, -50.0, None, false),
            audio(200, 1, -10.0, Some(300.0), true),
            decision(250),
            action(260, 1, ActionKind::Opinion),
            decision(300),
        ]
    }

    #[test]
    fn dyad_first_decision_by_hand() {
        let mut state = Batch::new(2, &PipelineConfig::default());
        let mut out = Vec::new();
        let events = dyad_events();
        for event in &events[..10] {
            state.push(event, &mut out);
        }
        assert!(out.is_empty(), "the decision waits for its action");
        state.push(&events[10], &mut out);
        assert_eq!(out.len(), 1, "the action completes the decision");
        let graph = &out[0];
        assert_eq!(graph.decision_index, 0);
        assert_eq!(graph.log_time, 250 * MS);
        assert_eq!(graph.reason, Some(DecisionReason::ParticipantTurn));
        assert_eq!(
            graph.robot_action,
            Some(LoggedAction {
                who: Some(Addressee::Participant(1)),
                what: ActionKind::Opinion
            })
        );
        // Turn = frames 0 and 1: N = 2, p0 the main speaker of both.
        assert_eq!(graph.turn_frames, 2);
        assert_eq!(graph.topic_index, 0);
        // Topic (the whole session) so far: s = (2, 0) → sp = (1, 0), uneven = ±1/2,
        // max uneven_g = 2(2−1)/2 = 1 → bal^i = 1/2 − 1/2 = 0, uneven_g = 1, bal_g = 0.
        assert_eq!(column(graph, |n| n.speech_share), [1.0, 0.0]);
        assert_eq!(column(graph, |n| n.unevenness), [0.5, -0.5]);
        assert_eq!(column(graph, |n| n.balance), [0.0, 0.0]);
        assert_eq!(graph.global.group_unevenness, 1.0);
        assert_eq!(graph.global.group_balance, 0.0);
        // Turn speaking 2/2 and 0/2; gaze on p1 in frame 0, on p0 in frame 1 → 1/2 each; at
        // 250 ms the robot looks at p0; the gaze changed in frame 1 only → 1/2.
        assert_eq!(column(graph, |n| n.turn_speaking), [1.0, 0.0]);
        assert_eq!(column(graph, |n| n.turn_gazed), [0.5, 0.5]);
        assert_eq!(column(graph, |n| n.gazed_now), [1.0, 0.0]);
        assert_eq!(graph.global.gaze_change_share, 0.5);
        // Energy p0: −20, −30 → mean −25, std 5; p1: −40, −40 → mean −40, std 0.
        let p0 = &graph.nodes[0];
        assert_close(p0.energy_mean.expect("audio"), -25.0, "p0 energy mean");
        assert_close(p0.energy_std.expect("audio"), 5.0, "p0 energy std");
        assert_eq!((p0.energy_min, p0.energy_max), (Some(-30.0), Some(-20.0)));
        // Pitch p0: 200, 100 → mean 150, std 50. p1 never spoke with a pitch (its 90 Hz message
        // was not speaking): no voiced frames → null.
        assert_close(p0.pitch_mean.expect("voiced"), 150.0, "p0 pitch mean");
        assert_close(p0.pitch_std.expect("voiced"), 50.0, "p0 pitch std");
        assert_eq!((p0.pitch_min, p0.pitch_max), (Some(100.0), Some(200.0)));
        let p1 = &graph.nodes[1];
        assert_eq!((p1.energy_mean, p1.energy_std), (Some(-40.0), Some(0.0)));
        assert_eq!(
            (p1.pitch_mean, p1.pitch_std, p1.pitch_min, p1.pitch_max),
            (None, None, None, None)
        );
        // Heads at t = 0 are 100 and 200 ms old at the ends of frames 0 and 1: tracked. p0 faces
        // +x towards p1 at +x: cos 1; p1 faces +x away from p0: cos −1; 1 m apart.
        let edge = |source, target, cosine: f64| EdgeFeatures {
            source,
            target,
            facing_mean: Some(cosine),
            facing_std: Some(0.0),
            facing_min: Some(cosine),
            facing_max: Some(cosine),
            distance: Some(1.0),
        };
        assert_eq!(graph.edges, vec![edge(0, 1, 1.0), edge(1, 0, -1.0)]);
    }

    #[test]
    fn dyad_second_decision_is_a_turn_of_one_frame() {
        let out = run(2, &PipelineConfig::default(), &dyad_events());
        assert_eq!(out.len(), 2);
        let graph = &out[1];
        assert_eq!((graph.decision_index, graph.robot_action), (1, None));
        // Turn = frame 2 only: N = 1, p1 the main speaker (−10 dB speaking, p0 not speaking).
        assert_eq!(graph.turn_frames, 1);
        assert_eq!(column(graph, |n| n.turn_speaking), [0.0, 1.0]);
        // s = (2, 1) → sp = (2/3, 1/3), uneven = ±1/6, bal^i = 1/2 − (1/6)/1 = 1/3 each,
        // uneven_g = 1/3, bal_g = 1 − 1/3 = 2/3.
        let shares = column(graph, |n| n.speech_share);
        assert_close(shares[0], 2.0 / 3.0, "sp0");
        assert_close(shares[1], 1.0 / 3.0, "sp1");
        for balance in column(graph, |n| n.balance) {
            assert_close(balance, 1.0 / 3.0, "bal^i");
        }
        assert_close(graph.global.group_balance, 2.0 / 3.0, "bal_g");
        assert_close(graph.global.group_unevenness, 1.0 / 3.0, "uneven_g");
        // Frame 2's gaze stays on p0 (no change): turn_gazed (1, 0), no gaze change.
        assert_eq!(column(graph, |n| n.turn_gazed), [1.0, 0.0]);
        assert_eq!(graph.global.gaze_change_share, 0.0);
        // The frame-2 messages that arrived before the first decision are in this turn.
        assert_eq!(graph.nodes[0].energy_mean, Some(-50.0));
        assert_eq!(graph.nodes[0].pitch_mean, None);
        assert_eq!(graph.nodes[1].pitch_mean, Some(300.0));
        assert_eq!(graph.nodes[1].pitch_std, Some(0.0));
        // Heads are 300 ms old at the end of frame 2: still tracked.
        assert_eq!(graph.edges[0].distance, Some(1.0));
    }

    #[test]
    fn nobody_has_spoken_in_the_topic_and_heads_never_tracked() {
        // Frame 0: p0 speaks. A topic starts at 100 ms (frame 1); frames 1–2 are silent.
        let events = [
            audio(0, 0, -20.0, None, true),
            topic(100),
            audio(100, 1, -45.0, None, false),
            audio(200, 2, -45.0, None, false),
            decision(300),
        ];
        let out = run(3, &PipelineConfig::default(), &events);
        assert_eq!(out.len(), 1);
        let graph = &out[0];
        assert_eq!(graph.topic_index, 1);
        // Turn = frames 0–2, N = 3, p0 the main speaker of frame 0 only → 1/3.
        assert_eq!(graph.turn_frames, 3);
        let turn_speaking = column(graph, |n| n.turn_speaking);
        assert_close(turn_speaking[0], 1.0 / 3.0, "turn speaking p0");
        assert_eq!(&turn_speaking[1..], [0.0, 0.0]);
        // The topic's frames 1–2 have no main speaker: every share and balance is 0.
        for feature in [
            column(graph, |n| n.speech_share),
            column(graph, |n| n.balance),
            column(graph, |n| n.unevenness),
        ] {
            assert_eq!(feature, [0.0; 3]);
        }
        assert_eq!(
            (graph.global.group_balance, graph.global.group_unevenness),
            (0.0, 0.0)
        );
        // Nobody looked at: all gaze features 0; no head ever tracked: six null edges in order.
        assert_eq!(column(graph, |n| n.turn_gazed), [0.0; 3]);
        assert_eq!(column(graph, |n| n.gazed_now), [0.0; 3]);
        let pairs: Vec<(usize, usize)> = graph.edges.iter().map(|e| (e.source, e.target)).collect();
        assert_eq!(pairs, [(0, 1), (1, 0), (0, 2), (2, 0), (1, 2), (2, 1)]);
        assert!(graph.edges.iter().all(|e| e.values() == [None; 5]));
    }

    #[test]
    fn gaze_change_on_the_first_frame_of_a_turn() {
        let events = [
            gaze(0, Some(0)),
            decision(50),
            gaze(120, Some(1)),
            decision(150),
            decision(250),
            gaze(300, Some(0)),
            decision(300),
        ];
        let out = run(2, &PipelineConfig::default(), &events);
        assert_eq!(out.len(), 4);
        // Decision 0 at frame 0: empty turn, every share 0; the robot already looks at p0.
        assert_eq!(out[0].turn_frames, 0);
        assert_eq!(column(&out[0], |n| n.turn_gazed), [0.0, 0.0]);
        assert_eq!(out[0].global.gaze_change_share, 0.0);
        assert_eq!(column(&out[0], |n| n.gazed_now), [1.0, 0.0]);
        // Decision 1: turn = frame 0 (gaze p0, the first frame: no change); at 150 ms the
        // latest gaze is p1 (120 ms).
        assert_eq!(out[1].turn_frames, 1);
        assert_eq!(column(&out[1], |n| n.turn_gazed), [1.0, 0.0]);
        assert_eq!(out[1].global.gaze_change_share, 0.0);
        assert_eq!(column(&out[1], |n| n.gazed_now), [0.0, 1.0]);
        // Decision 2: turn = frame 1 alone, whose gaze moved p0 → p1: share 1/1.
        assert_eq!(out[2].turn_frames, 1);
        assert_eq!(column(&out[2], |n| n.turn_gazed), [0.0, 1.0]);
        assert_eq!(out[2].global.gaze_change_share, 1.0);
        // Decision 3 at 300 ms: the gaze message at exactly 300 ms is not before it → p1.
        // Turn = frame 2, gaze p1 unchanged.
        assert_eq!(column(&out[3], |n| n.gazed_now), [0.0, 1.0]);
        assert_eq!(out[3].global.gaze_change_share, 0.0);
        assert!(out.iter().all(|graph| graph.robot_action.is_none()));
        let indices: Vec<u32> = out.iter().map(|g| g.decision_index).collect();
        assert_eq!(indices, [0, 1, 2, 3]);
    }

    #[test]
    fn ties_for_the_main_speaker() {
        // Frame 0: both speak at −20 dB → p0 (lowest index). Frame 1: p1 louder (−10) → p1.
        let events = [
            audio(0, 0, -20.0, None, true),
            audio(0, 1, -20.0, None, true),
            audio(100, 0, -20.0, None, true),
            audio(100, 1, -10.0, None, true),
            decision(200),
        ];
        let out = run(2, &PipelineConfig::default(), &events);
        let graph = &out[0];
        // s = (1, 1): sp = 1/2 each, uneven 0, bal^i = 1/2, bal_g = 1.
        assert_eq!(column(graph, |n| n.turn_speaking), [0.5, 0.5]);
        assert_eq!(column(graph, |n| n.speech_share), [0.5, 0.5]);
        assert_eq!(column(graph, |n| n.balance), [0.5, 0.5]);
        assert_eq!(graph.global.group_balance, 1.0);
    }

    #[test]
    fn stale_heads_leave_the_turn() {
        // p0's only pose is at 0 ms; p1 is at (3, 4, 0) then, and at (6, 8, 0) from 450 ms. The
        // turn is frames 0–9; frame k ends at (k+1)·100 ms, so p0 is tracked up to frame 4
        // (exactly 500 ms old) and missing from frame 5 on. Distances: frames 0–3 at 5 m,
        // frame 4 at 10 m → mean (4·5 + 10)/5 = 6 (were stale poses kept, frames 5–9 would add
        // five 10 m frames: 8).
        let events = [
            heads(0, &[(0, [0.0, 0.0, 0.0]), (1, [3.0, 4.0, 0.0])]),
            heads(450, &[(1, [6.0, 8.0, 0.0])]),
            decision(1000),
        ];
        let out = run(2, &PipelineConfig::default(), &events);
        let edge = &out[0].edges[0];
        assert_close(edge.distance.expect("tracked"), 6.0, "distance");
        // p0 faces +x and p1 is along (3, 4) in every tracked frame: cos = 3/5, std 0.
        assert_close(edge.facing_mean.expect("tracked"), 0.6, "facing mean");
        assert_close(edge.facing_std.expect("tracked"), 0.0, "facing std");
        // p1 faces +x, p0 lies along (−3, −4): cos = −3/5.
        assert_close(
            out[0].edges[1].facing_min.expect("tracked"),
            -0.6,
            "reverse",
        );
    }

    #[test]
    fn speech_derived_decision_points() {
        let config = PipelineConfig {
            decision_points: DecisionSource::Speech,
            min_pause: 0.3,
            ..PipelineConfig::default()
        };
        let events = [
            audio(0, 0, -40.0, None, false),
            decision(50),
            audio(100, 0, -40.0, None, false),
            audio(200, 0, -40.0, None, false),
            audio(300, 0, -20.0, None, true),
            audio(400, 0, -20.0, None, true),
            audio(500, 1, -20.0, None, true),
            action(520, 0, ActionKind::Look),
            audio(600, 1, -20.0, None, true),
        ];
        let out = run(2, &config, &events);
        // The logged decision point is ignored. Frame 3: p0 after 3 silent frames (0.3 s ≥
        // min_pause) → decision at 300 ms, turn frames 0–2 (nobody spoke). Frame 5: p1, never
        // the main speaker before (5 frames) → decision at 500 ms, turn frames 3–4 (p0 only),
        // topic so far s = (2, 0). The action at 520 ms is the second decision's.
        assert_eq!(out.len(), 2);
        assert_eq!((out[0].log_time, out[0].turn_frames), (300 * MS, 3));
        assert_eq!(out[0].reason, None);
        assert_eq!(out[0].robot_action, None);
        assert_eq!(column(&out[0], |n| n.speech_share), [0.0, 0.0]);
        assert_eq!((out[1].log_time, out[1].turn_frames), (500 * MS, 2));
        assert_eq!(column(&out[1], |n| n.turn_speaking), [1.0, 0.0]);
        assert_eq!(column(&out[1], |n| n.speech_share), [1.0, 0.0]);
        assert_eq!(
            out[1].robot_action.map(|action| action.what),
            Some(ActionKind::Look)
        );
    }

    #[test]
    fn actions_without_a_waiting_decision_belong_to_none() {
        let events = [
            action(0, 0, ActionKind::Look),
            decision(100),
            action(150, 1, ActionKind::Ideas),
            action(160, 0, ActionKind::Concerns),
        ];
        let out = run(2, &PipelineConfig::default(), &events);
        assert_eq!(out.len(), 1);
        assert_eq!(
            out[0].robot_action.map(|action| action.what),
            Some(ActionKind::Ideas)
        );
    }

    /// Every output of a session state fed `events`, then finished.
    fn stream(config: &PipelineConfig, events: &[Event]) -> Vec<SessionOutput> {
        let mut state = SessionState::new(2, config);
        let mut out = Vec::new();
        for event in events {
            state.push(event, &mut out);
        }
        state.finish(&mut out);
        out
    }

    #[test]
    fn the_graph_comes_at_the_decision_point_and_its_action_after() {
        let events = dyad_events();
        let mut state = SessionState::new(2, &PipelineConfig::default());
        let mut out = Vec::new();
        // Up to and with the decision at 250 ms: its graph is out, before the robot acts.
        for event in &events[..10] {
            state.push(event, &mut out);
        }
        let [SessionOutput::Decision(graph)] = out.as_slice() else {
            panic!("one decision expected at the decision point: {out:?}");
        };
        // The same turn as worked out in dyad_first_decision_by_hand: frames 0 and 1.
        assert_eq!((graph.decision_index, graph.log_time), (0, 250 * MS));
        assert_eq!(graph.turn_frames, 2);
        assert_eq!(column(graph, |n| n.turn_speaking), [1.0, 0.0]);
        assert_eq!(graph.robot_action, None);
        out.clear();
        state.push(&events[10], &mut out);
        let opinion_to_p1 = LoggedAction {
            who: Some(Addressee::Participant(1)),
            what: ActionKind::Opinion,
        };
        assert_eq!(
            out,
            [SessionOutput::Action {
                decision_index: 0,
                action: Some(opinion_to_p1)
            }]
        );
        out.clear();
        // The second decision's action is not known until the recording ends.
        state.push(&events[11], &mut out);
        assert!(matches!(
            out.as_slice(),
            [SessionOutput::Decision(DecisionGraph {
                decision_index: 1,
                ..
            })]
        ));
        out.clear();
        state.finish(&mut out);
        assert_eq!(
            out,
            [SessionOutput::Action {
                decision_index: 1,
                action: None
            }]
        );
    }

    #[test]
    fn a_decision_learns_it_has_no_action_at_the_next_decision() {
        let out = stream(
            &PipelineConfig::default(),
            &[
                decision(100),
                decision(200),
                action(250, 0, ActionKind::Look),
            ],
        );
        let kinds: Vec<(u32, Option<Option<ActionKind>>)> = out
            .iter()
            .map(|output| match output {
                SessionOutput::Decision(graph) => (graph.decision_index, None),
                SessionOutput::Action {
                    decision_index,
                    action,
                } => (*decision_index, Some(action.map(|action| action.what))),
                SessionOutput::Frame(_) => panic!("frames were not asked for"),
            })
            .collect();
        assert_eq!(
            kinds,
            [
                (0, None),
                (0, Some(None)),
                (1, None),
                (1, Some(Some(ActionKind::Look)))
            ]
        );
    }

    #[test]
    fn a_state_with_frames_hands_out_each_frame_after_the_decision_it_opens() {
        // Frame 0: p0 speaks (−20 dB) over p1 (−30 dB), both speaking: p0 is the main speaker;
        // the robot looks at p1. Frame 1: p1 alone. Frames 2–11: silence, one view for all ten.
        // A logged decision at 1 200 ms (frame 12) completes frames 0–11 first.
        let mut state = SessionState::new(2, &PipelineConfig::default()).with_frames();
        let mut out = Vec::new();
        for event in [
            gaze(0, Some(1)),
            audio(0, 0, -20.0, Some(180.0), true),
            audio(0, 1, -30.0, Some(120.0), true),
            audio(100, 1, -25.0, Some(120.0), true),
            decision(1_200),
        ] {
            state.push(&event, &mut out);
        }
        // (index, repeat, speaking, main speaker, gaze) of each frame handed out.
        type Shown = (u64, u64, Vec<bool>, Option<usize>, Option<usize>);
        let frames: Vec<Shown> = out
            .iter()
            .filter_map(|output| match output {
                SessionOutput::Frame(frame) => Some((
                    frame.index,
                    frame.repeat,
                    frame.speaking.clone(),
                    frame.speaker,
                    frame.gaze,
                )),
                _ => None,
            })
            .collect();
        assert_eq!(
            frames,
            [
                (0, 1, vec![true, true], Some(0), Some(1)),
                (1, 1, vec![false, true], Some(1), Some(1)),
                (2, 10, vec![false, false], None, Some(1)),
            ]
        );
        // The decision comes after the frames before it, and its turn is those 12 frames.
        match out.last() {
            Some(SessionOutput::Decision(graph)) => assert_eq!(graph.turn_frames, 12),
            other => panic!("expected the decision last, got {other:?}"),
        }
        // Without frames asked for, none comes.
        let mut plain = SessionState::new(2, &PipelineConfig::default());
        let mut out = Vec::new();
        plain.push(&audio(0, 0, -20.0, None, true), &mut out);
        plain.push(&decision(500), &mut out);
        assert!(!out.iter().any(|o| matches!(o, SessionOutput::Frame(_))));
    }

    #[test]
    fn the_clock_completes_frames_in_silence() {
        let config = PipelineConfig {
            decision_points: DecisionSource::Speech,
            min_pause: 0.3,
            ..PipelineConfig::default()
        };
        // p0 is silent in frames 0–2 and speaks in frame 3 (300–399 ms); then nothing comes.
        let events = [
            audio(0, 0, -40.0, None, false),
            audio(100, 0, -40.0, None, false),
            audio(200, 0, -40.0, None, false),
            audio(300, 0, -20.0, None, true),
        ];
        let mut state = SessionState::new(2, &config);
        let mut out = Vec::new();
        // Before the first event there is no grid: the clock changes nothing.
        state.advance(10_000 * MS, &mut out);
        for event in &events {
            state.push(event, &mut out);
        }
        assert!(out.is_empty(), "frame 3 is still being filled");
        // At 399 ms frame 3 could still get audio; at 400 ms it is final, and its new speaker
        // after 3 silent frames (0.3 s ≥ min_pause) opens a decision at its start.
        state.advance(399 * MS, &mut out);
        assert!(out.is_empty());
        state.advance(400 * MS, &mut out);
        let [SessionOutput::Decision(graph)] = out.as_slice() else {
            panic!("the clock should complete frame 3: {out:?}");
        };
        assert_eq!((graph.log_time, graph.turn_frames), (300 * MS, 3));
        // A clock at each event's time changes nothing a batch replay would see.
        let mut ticking = SessionState::new(2, &config);
        let mut ticked = Vec::new();
        for event in &events {
            ticking.advance(event.log_time, &mut ticked);
            ticking.push(event, &mut ticked);
            ticking.advance(event.log_time, &mut ticked);
        }
        ticking.finish(&mut ticked);
        assert_eq!(ticked, stream(&config, &events));
    }

    #[test]
    fn an_empty_session_has_no_decisions() {
        assert!(run(3, &PipelineConfig::default(), &[]).is_empty());
        let speech = PipelineConfig {
            decision_points: DecisionSource::Speech,
            ..PipelineConfig::default()
        };
        assert!(run(3, &speech, &[]).is_empty());
    }
}
