//! The pipeline against independent references on simulated sessions:
//! - a naive batch re-implementation of contract sections 2–4 (all events in memory, every
//!   feature recomputed from its definition for each decision), which the streaming
//!   `SessionState` must match exactly (through `Batch`, which adds each decision's action; the
//!   graphs it streams are checked to be the same, handed out before their actions);
//! - the simulator's ground truth of who really spoke, which the main-speaker shares must follow
//!   within the error the simulated voice-activity detector explains.
//!
//! `cargo test --test ground_truth -- --nocapture` also prints a simulated triad's first three
//! decisions next to the reference's hand check of one of them.

use std::collections::BTreeMap;
use tgm::annotate::{annotate_graph, dataset_pitch_threshold, Rule};
use tgm::config::PipelineConfig;
use tgm::features::facing::facing_cosine;
use tgm::features::{edge_order, DecisionGraph};
use tgm::model::{AudioFrame, Event, EventKind, HeadPose, LogTime};
use tgm::session::{Batch, SessionOutput, SessionState};
use tgm::simulate::{Simulation, SimulationConfig, SpeechInterval};

const FRAME: u64 = 100_000_000;
const STALENESS: u64 = 500_000_000;
/// The simulated voice-activity detector stays on 25 audio frames (250 ms) after speech.
const HANGOVER: u64 = 250_000_000;

struct Session {
    group_size: usize,
    events: Vec<Event>,
    truth: Vec<SpeechInterval>,
    /// The robot's own speech, which its loudspeaker leaks into every microphone.
    robot_speech: Vec<(LogTime, LogTime)>,
    graphs: Vec<DecisionGraph>,
}

/// The streaming outputs are the batch graphs taken apart: each graph without its action at its
/// decision point, no later than the first event after the decision's log time (the graph cannot
/// wait for anything later), then that action.
fn check_streamed(group_size: usize, events: &[Event], graphs: &[DecisionGraph]) {
    let mut state = SessionState::new(group_size, &PipelineConfig::default());
    let mut outputs = Vec::new();
    let mut streamed: Vec<DecisionGraph> = Vec::new();
    for event in events {
        state.push(event, &mut outputs);
        for output in outputs.drain(..) {
            match output {
                SessionOutput::Decision(graph) => {
                    assert!(graph.log_time <= event.log_time, "a graph handed out late");
                    assert_eq!(graph.robot_action, None);
                    assert_eq!(graph.decision_index as usize, streamed.len());
                    streamed.push(graph);
                }
                SessionOutput::Action {
                    decision_index,
                    action,
                } => {
                    let latest = streamed.last_mut().expect("an action after its decision");
                    assert_eq!(latest.decision_index, decision_index);
                    latest.robot_action = action;
                }
                SessionOutput::Frame(_) => panic!("frames were not asked for"),
            }
        }
    }
    state.finish(&mut outputs);
    for output in outputs {
        if let SessionOutput::Action { action, .. } = output {
            streamed.last_mut().expect("a decision").robot_action = action;
        }
    }
    assert_eq!(streamed, graphs);
}

fn simulate(group_size: usize, minutes: f64, seed: u64) -> Session {
    let simulation =
        Simulation::new(&SimulationConfig::new(group_size, minutes, seed)).expect("simulation");
    let events: Vec<Event> = simulation.events().collect();
    let mut state = Batch::new(group_size, &PipelineConfig::default());
    let mut graphs = Vec::new();
    for event in &events {
        state.push(event, &mut graphs);
    }
    state.finish(&mut graphs);
    check_streamed(group_size, &events, &graphs);
    Session {
        group_size,
        events,
        truth: simulation.ground_truth().to_vec(),
        robot_speech: simulation
            .plan()
            .robot_speech
            .iter()
            .map(|(start, end)| {
                let at = |seconds: f64| simulation.start_time() + (seconds * 1e9).round() as u64;
                (at(*start), at(*end))
            })
            .collect(),
        graphs,
    }
}

/// contract sections 2–4 computed the slow, obvious way, with the whole session in memory.
struct Reference<'a> {
    group_size: usize,
    origin: LogTime,
    /// frame → node → audio messages
    audio: BTreeMap<u64, Vec<Vec<&'a AudioFrame>>>,
    gaze: Vec<(LogTime, Option<usize>)>,
    heads: Vec<(LogTime, &'a [HeadPose])>,
    topics: Vec<LogTime>,
    decisions: Vec<LogTime>,
}

impl<'a> Reference<'a> {
    fn new(session: &'a Session) -> Reference<'a> {
        let origin = session.events.first().expect("events").log_time;
        let mut reference = Reference {
            group_size: session.group_size,
            origin,
            audio: BTreeMap::new(),
            gaze: Vec::new(),
            heads: Vec::new(),
            topics: Vec::new(),
            decisions: Vec::new(),
        };
        for event in &session.events {
            let time = event.log_time;
            match &event.kind {
                EventKind::Audio(audio) => reference
                    .audio
                    .entry(reference.frame(time))
                    .or_insert_with(|| vec![Vec::new(); session.group_size])[audio.participant]
                    .push(audio),
                EventKind::RobotGaze { target } => reference.gaze.push((time, *target)),
                EventKind::HeadPoses(heads) => reference.heads.push((time, heads)),
                EventKind::Topic { .. } => reference.topics.push(time),
                EventKind::DecisionPoint { .. } => reference.decisions.push(time),
                EventKind::RobotAction(_) => {}
            }
        }
        reference
    }

    fn frame(&self, time: LogTime) -> u64 {
        (time - self.origin) / FRAME
    }

    fn frame_end(&self, frame: u64) -> LogTime {
        self.origin + (frame + 1) * FRAME
    }

    fn speaker(&self, frame: u64) -> Option<usize> {
        let nodes = self.audio.get(&frame)?;
        let mut best: Option<(usize, f64)> = None;
        for (node, messages) in nodes.iter().enumerate() {
            let speaking = messages.iter().filter(|m| m.speaking).count();
            if messages.is_empty() || 2 * speaking <= messages.len() {
                continue;
            }
            let energy = messages.iter().map(|m| m.energy).sum::<f64>() / messages.len() as f64;
            if best.is_none_or(|(_, top)| energy > top) {
                best = Some((node, energy));
            }
        }
        best.map(|(node, _)| node)
    }

    fn gaze_before(&self, time: LogTime) -> Option<usize> {
        self.gaze
            .iter()
            .rev()
            .find(|(t, _)| *t < time)
            .and_then(|(_, target)| *target)
    }

    fn head(&self, frame: u64, node: usize) -> Option<HeadPose> {
        let end = self.frame_end(frame);
        self.heads
            .iter()
            .rev()
            .filter(|(t, _)| *t < end)
            .find_map(|(t, heads)| {
                heads
                    .iter()
                    .rev()
                    .find(|h| h.participant == node)
                    .map(|h| (*t, *h))
            })
            .filter(|(t, _)| end - t <= STALENESS)
            .map(|(_, head)| head)
    }

    /// Frames of decision k's turn.
    fn turn(&self, k: usize) -> std::ops::Range<u64> {
        let start = if k == 0 {
            0
        } else {
            self.frame(self.decisions[k - 1])
        };
        start..self.frame(self.decisions[k])
    }

    /// Main-speaker frames per node in the topic of decision k, up to its frame.
    fn topic_counts(&self, k: usize) -> Vec<u64> {
        let time = self.decisions[k];
        let topic_frame = self
            .topics
            .iter()
            .rev()
            .find(|t| **t < time)
            .map_or(0, |t| self.frame(*t));
        let mut counts = vec![0; self.group_size];
        for frame in topic_frame..self.frame(time) {
            if let Some(node) = self.speaker(frame) {
                counts[node] += 1;
            }
        }
        counts
    }
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * (1.0 + a.abs().max(b.abs()))
}

fn close_option(a: Option<f64>, b: Option<f64>) -> bool {
    match (a, b) {
        (Some(a), Some(b)) => close(a, b),
        (None, None) => true,
        _ => false,
    }
}

/// Check decision k of the streaming output against the reference; panics with the feature's
/// name on the first difference.
fn check_decision(reference: &Reference, graph: &DecisionGraph, k: usize) {
    let size = reference.group_size;
    let turn = reference.turn(k);
    let frames = turn.end - turn.start;
    assert_eq!(u64::from(graph.turn_frames), frames, "decision {k}: N");
    assert_eq!(graph.log_time, reference.decisions[k], "decision {k}: time");
    let topics_before = reference
        .topics
        .iter()
        .filter(|t| **t < graph.log_time)
        .count();
    assert_eq!(
        graph.topic_index as usize, topics_before,
        "decision {k}: topic"
    );
    let share = |count: u64| {
        if frames == 0 {
            0.0
        } else {
            count as f64 / frames as f64
        }
    };

    let counts = reference.topic_counts(k);
    let total: u64 = counts.iter().sum();
    let gazed_now = reference.gaze_before(graph.log_time);
    for node in 0..size {
        let features = &graph.nodes[node];
        let speech_share = if total == 0 {
            0.0
        } else {
            counts[node] as f64 / total as f64
        };
        assert!(
            close(features.speech_share, speech_share),
            "decision {k} node {node}: sp"
        );
        let fair = 1.0 / size as f64;
        let balance = if total == 0 {
            0.0
        } else {
            fair - (speech_share - fair).abs() / (2.0 * (size as f64 - 1.0) / size as f64)
        };
        assert!(
            close(features.balance, balance),
            "decision {k} node {node}: balance"
        );
        let spoke = turn
            .clone()
            .filter(|f| reference.speaker(*f) == Some(node))
            .count();
        assert!(
            close(features.turn_speaking, share(spoke as u64)),
            "decision {k} node {node}: turn_speaking"
        );
        let gazed = turn
            .clone()
            .filter(|f| reference.gaze_before(reference.frame_end(*f)) == Some(node))
            .count();
        assert!(
            close(features.turn_gazed, share(gazed as u64)),
            "decision {k} node {node}: turn_gazed"
        );
        let now = if gazed_now == Some(node) { 1.0 } else { 0.0 };
        assert_eq!(
            features.gazed_now, now,
            "decision {k} node {node}: gazed_now"
        );
        let messages: Vec<&AudioFrame> = turn
            .clone()
            .filter_map(|f| reference.audio.get(&f))
            .flat_map(|nodes| nodes[node].iter().copied())
            .collect();
        let energies: Vec<f64> = messages.iter().map(|m| m.energy).collect();
        let pitches: Vec<f64> = messages
            .iter()
            .filter(|m| m.speaking)
            .filter_map(|m| m.pitch)
            .collect();
        for (name, values, mean, std, min, max) in [
            (
                "energy",
                &energies,
                features.energy_mean,
                features.energy_std,
                features.energy_min,
                features.energy_max,
            ),
            (
                "pitch",
                &pitches,
                features.pitch_mean,
                features.pitch_std,
                features.pitch_min,
                features.pitch_max,
            ),
        ] {
            let expected = summary(values);
            assert!(
                close_option(mean, expected.map(|s| s.0)),
                "decision {k} node {node}: {name} mean"
            );
            assert!(
                close_option(std, expected.map(|s| s.1)),
                "decision {k} node {node}: {name} std"
            );
            assert!(
                close_option(min, expected.map(|s| s.2)),
                "decision {k} node {node}: {name} min"
            );
            assert!(
                close_option(max, expected.map(|s| s.3)),
                "decision {k} node {node}: {name} max"
            );
        }
    }
    for (edge, (source, target)) in graph.edges.iter().zip(edge_order(size)) {
        let mut cosines = Vec::new();
        let mut distances = Vec::new();
        for frame in turn.clone() {
            if let (Some(from), Some(to)) =
                (reference.head(frame, source), reference.head(frame, target))
            {
                cosines.extend(facing_cosine(&from, &to));
                let d: f64 = (0..3)
                    .map(|a| (to.position[a] - from.position[a]).powi(2))
                    .sum();
                distances.push(d.sqrt());
            }
        }
        let expected = summary(&cosines);
        assert!(
            close_option(edge.facing_mean, expected.map(|s| s.0)),
            "decision {k} {source}->{target}: facing mean"
        );
        assert!(
            close_option(edge.facing_std, expected.map(|s| s.1)),
            "decision {k} {source}->{target}: facing std"
        );
        assert!(
            close_option(edge.facing_min, expected.map(|s| s.2)),
            "decision {k} {source}->{target}: facing min"
        );
        let distance = summary(&distances).map(|s| s.0);
        assert!(
            close_option(edge.distance, distance),
            "decision {k} {source}->{target}: distance"
        );
    }
    let changes = turn
        .clone()
        .filter(|f| {
            *f > 0
                && reference.gaze_before(reference.frame_end(*f))
                    != reference.gaze_before(reference.frame_end(*f - 1))
        })
        .count();
    assert!(
        close(graph.global.gaze_change_share, share(changes as u64)),
        "decision {k}: gaze change share"
    );
}

/// Mean, population std, min, max: two passes over the values.
fn summary(values: &[f64]) -> Option<(f64, f64, f64, f64)> {
    if values.is_empty() {
        return None;
    }
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let variance = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    let min = values.iter().copied().fold(f64::INFINITY, f64::min);
    let max = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    Some((mean, variance.sqrt(), min, max))
}

#[test]
fn streaming_matches_the_batch_reference() {
    for (group_size, seed) in [(2, 1), (3, 7), (4, 42)] {
        let session = simulate(group_size, 3.0, seed);
        let reference = Reference::new(&session);
        assert_eq!(
            session.graphs.len(),
            reference.decisions.len(),
            "one graph per decision"
        );
        for (k, graph) in session.graphs.iter().enumerate() {
            check_decision(&reference, graph, k);
        }
    }
}

/// Frames of `frames` in which each node really spoke (its ground-truth speech covers more than
/// half the frame), and in which it was the only one.
struct Truth {
    speaking: Vec<u64>,
    solo: Vec<u64>,
    /// Onsets and offsets of the node's real speech within the frames.
    onsets: Vec<u64>,
    offsets: Vec<u64>,
    /// Stretches of real speech of the node within the frames.
    intervals: Vec<u64>,
    /// Frames in which the robot speaks, or stopped speaking less than a VAD hangover ago.
    robot: u64,
}

fn truth(session: &Session, origin: LogTime, frames: std::ops::Range<u64>) -> Truth {
    let size = session.group_size;
    let mut result = Truth {
        speaking: vec![0; size],
        solo: vec![0; size],
        onsets: vec![0; size],
        offsets: vec![0; size],
        intervals: vec![0; size],
        robot: 0,
    };
    let (start, end) = (origin + frames.start * FRAME, origin + frames.end * FRAME);
    let relevant: Vec<&SpeechInterval> = session
        .truth
        .iter()
        .filter(|i| i.end > start && i.start < end)
        .collect();
    for interval in &relevant {
        result.onsets[interval.participant] += u64::from(interval.start >= start);
        result.offsets[interval.participant] += u64::from(interval.end < end);
        result.intervals[interval.participant] += 1;
    }
    for frame in frames {
        let (frame_start, frame_end) = (origin + frame * FRAME, origin + (frame + 1) * FRAME);
        let mut covered = vec![0u64; size];
        for interval in &relevant {
            let overlap = interval
                .end
                .min(frame_end)
                .saturating_sub(interval.start.max(frame_start));
            covered[interval.participant] += overlap;
        }
        let robot = session.robot_speech.iter().any(|(robot_start, robot_end)| {
            *robot_start < frame_end && robot_end + HANGOVER > frame_start
        });
        result.robot += u64::from(robot);
        let speaking: Vec<bool> = covered.iter().map(|c| 2 * c > FRAME).collect();
        let talkers = speaking.iter().filter(|s| **s).count();
        for (node, _) in speaking.iter().enumerate().filter(|(_, s)| **s) {
            result.speaking[node] += 1;
            result.solo[node] += u64::from(talkers == 1);
        }
    }
    result
}

/// A turn's main-speaker frame counts against the ground truth. Overlapping speech may go to
/// either talker, so node i's count is only wrong by how far it falls outside
/// [frames i spoke alone, frames i spoke at all]. Returns (that deviation summed over the nodes,
/// the deviation the simulated microphones explain).
///
/// The explained error (`simulate::voice`): the voice-activity detector switches on 30 ms after
/// an onset (≤ 1 frame) and holds 250 ms after an offset (≤ 3 frames); the robot's loudspeaker
/// leaks into every microphone while it speaks and one hangover after (each such frame can have
/// one false main speaker); and the turn's first and last frames may round either way.
fn turn_deviation(truth: &Truth, main_speaker_frames: &[u64]) -> (u64, u64) {
    let mut deviation = 0;
    let mut explained = 2 + truth.robot;
    for (node, &pipeline) in main_speaker_frames.iter().enumerate() {
        let plausible = pipeline.clamp(truth.solo[node], truth.speaking[node]);
        deviation += pipeline.abs_diff(plausible);
        explained += truth.onsets[node] + 3 * truth.offsets[node];
    }
    (deviation, explained)
}

#[test]
fn main_speaker_shares_follow_who_really_spoke() {
    for (group_size, seed) in [(2, 3), (3, 7), (4, 11), (3, 99), (2, 5)] {
        let session = simulate(group_size, 5.0, seed);
        let origin = session.events[0].log_time;
        let reference = Reference::new(&session);
        let (mut frames, mut deviations, mut explained_total) = (0u64, 0u64, 0u64);
        let (mut turns_with_speech, mut rotated_beyond) = (0, 0);
        for (k, graph) in session.graphs.iter().enumerate() {
            let truth = truth(&session, origin, reference.turn(k));
            // turn_speaking · N is the node's main-speaker frame count, an integer.
            let counts: Vec<u64> = graph
                .nodes
                .iter()
                .map(|node| {
                    let count = node.turn_speaking * f64::from(graph.turn_frames);
                    assert!((count - count.round()).abs() < 1e-6);
                    count.round() as u64
                })
                .collect();
            let (deviation, explained) = turn_deviation(&truth, &counts);
            assert!(
                deviation <= explained,
                "size {group_size} seed {seed} decision {k}: main-speaker frames {counts:?} of {}, \
                 ground truth alone {:?} / in all {:?}: {deviation} frames off, {explained} explained",
                graph.turn_frames,
                truth.solo,
                truth.speaking,
            );
            frames += u64::from(graph.turn_frames);
            deviations += deviation;
            explained_total += explained;
            // Control: the same counts credited to the wrong people must fail the check often.
            if truth.solo.iter().sum::<u64>() > explained {
                turns_with_speech += 1;
                let mut rotated = counts.clone();
                rotated.rotate_left(1);
                rotated_beyond += usize::from(turn_deviation(&truth, &rotated).0 > explained);
            }
        }
        println!(
            "size {group_size} seed {seed}: {} decisions, {frames} turn frames; main speaker off \
             the ground truth by {deviations} frames ({:.1} %), VAD/robot leakage explains up to \
             {explained_total} ({:.1} %); rotated speakers fail {rotated_beyond}/{turns_with_speech} \
             turns",
            session.graphs.len(),
            100.0 * deviations as f64 / frames as f64,
            100.0 * explained_total as f64 / frames as f64,
        );
        assert!(
            rotated_beyond * 2 > turns_with_speech,
            "the check cannot tell the right speakers from the wrong ones"
        );
    }
}

/// Frames as runs of their main speaker: `p2×12 -×3` = 12 frames of p2, then 3 of nobody.
fn runs(speakers: impl Iterator<Item = Option<usize>>) -> String {
    let mut runs: Vec<(Option<usize>, usize)> = Vec::new();
    for speaker in speakers {
        match runs.last_mut() {
            Some((last, count)) if *last == speaker => *count += 1,
            _ => runs.push((speaker, 1)),
        }
    }
    runs.iter()
        .map(|(speaker, count)| match speaker {
            Some(node) => format!("p{node}×{count}"),
            None => format!("-×{count}"),
        })
        .collect::<Vec<_>>()
        .join(" ")
}

fn show(value: Option<f64>) -> String {
    value.map_or("null".to_string(), |v| format!("{v:.4}"))
}

#[test]
fn print_triad_first_three_decisions() {
    let session = simulate(3, 3.0, 7);
    let reference = Reference::new(&session);
    let theta = dataset_pitch_threshold(
        session
            .graphs
            .iter()
            .flat_map(|graph| graph.nodes.iter().map(|node| node.pitch_mean)),
    )
    .expect("voiced speech");
    println!(
        "simulated triad sim-s7-g3, 3 min: {} decisions; theta = {theta:.3} Hz",
        session.graphs.len()
    );
    for graph in session.graphs.iter().take(3) {
        let labels = annotate_graph(Rule::BrainstormV1, graph, theta);
        println!(
            "decision {} at +{:.1} s: N = {}, topic {}, logged action {:?}; labels who = {}, what = {:?}",
            graph.decision_index,
            (graph.log_time - reference.origin) as f64 / 1e9,
            graph.turn_frames,
            graph.topic_index,
            graph.robot_action,
            labels.who,
            labels.what
        );
        for (node, features) in graph.nodes.iter().enumerate() {
            let values: Vec<String> = features.values().iter().map(|v| show(*v)).collect();
            println!(
                "  p{node}: {} | unevenness {:.4}",
                values.join(" "),
                features.unevenness
            );
        }
        for edge in &graph.edges {
            let values: Vec<String> = edge.values().iter().map(|v| show(*v)).collect();
            println!("  {}->{}: {}", edge.source, edge.target, values.join(" "));
        }
        println!(
            "  global: gaze_change_share {:.4}, group_balance {:.4}, group_unevenness {:.4}",
            graph.global.gaze_change_share,
            graph.global.group_balance,
            graph.global.group_unevenness
        );
    }

    // Hand check of decision 2: its turn and its topic, frame by frame.
    let k = 2;
    let graph = &session.graphs[k];
    let turn = reference.turn(k);
    let topic_start = reference
        .topics
        .iter()
        .rev()
        .find(|t| **t < graph.log_time)
        .map_or(0, |t| reference.frame(*t));
    println!(
        "hand check of decision {k}: turn = frames {}..{} (N = {})",
        turn.start,
        turn.end,
        turn.end - turn.start
    );
    println!(
        "  main speakers in the turn: {}",
        runs(turn.clone().map(|f| reference.speaker(f)))
    );
    println!(
        "  main speakers in the topic since frame {topic_start}: {}",
        runs((topic_start..turn.end).map(|f| reference.speaker(f)))
    );
    let counts = reference.topic_counts(k);
    let total: u64 = counts.iter().sum();
    let n = turn.end - turn.start;
    for (node, &count) in counts.iter().enumerate() {
        let spoke = turn
            .clone()
            .filter(|f| reference.speaker(*f) == Some(node))
            .count() as u64;
        let share = count as f64 / total as f64;
        let balance = 1.0 / 3.0 - (share - 1.0 / 3.0).abs() / (4.0 / 3.0);
        println!(
            "  p{node}: turn_speaking = {spoke}/{n} = {:.4}; speech_share = {}/{total} = {share:.4}; \
             balance = 1/3 − |{share:.4} − 1/3| / (4/3) = {balance:.4}",
            spoke as f64 / n as f64,
            count,
        );
        assert!(close(
            graph.nodes[node].turn_speaking,
            spoke as f64 / n as f64
        ));
        assert!(close(graph.nodes[node].speech_share, share));
        assert!(close(graph.nodes[node].balance, balance));
    }
    check_decision(&reference, graph, k);
}
