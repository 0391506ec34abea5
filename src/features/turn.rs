//! Running summary of the current turn, and the decision graph built from it (contract section 4).
//!
//! Only the current turn is kept, as counters and running statistics, so memory is O(|P|²)
//! whatever the turn's or the session's length.

use super::facing::EdgeAccumulator;
use super::speech_share::Participation;
use super::{edge_order, EdgeFeatures, GlobalFeatures, NodeFeatures};
use crate::frames::prosody::Prosody;
use crate::frames::CompletedFrame;

/// The frames of one turn so far.
#[derive(Debug, Clone)]
pub struct TurnAccumulator {
    /// N so far.
    frames: u32,
    /// Frames in which node i was the main speaker.
    main_speaker_frames: Vec<u32>,
    /// Frames whose gaze (at the frame's end) was on node i.
    gazed_frames: Vec<u32>,
    gaze_changes: u32,
    prosody: Vec<Prosody>,
    /// Pairs in [`edge_order`], with their accumulators.
    edges: Vec<((usize, usize), EdgeAccumulator)>,
}

/// The features of one decision's graph.
#[derive(Debug, Clone, PartialEq)]
pub struct TurnFeatures {
    pub turn_frames: u32,
    pub nodes: Vec<NodeFeatures>,
    pub edges: Vec<EdgeFeatures>,
    pub global: GlobalFeatures,
}

fn share(count: u32, total: u32) -> f64 {
    if total == 0 {
        0.0
    } else {
        f64::from(count) / f64::from(total)
    }
}

impl TurnAccumulator {
    /// An empty turn of a group of `group_size`.
    pub fn new(group_size: usize) -> TurnAccumulator {
        TurnAccumulator {
            frames: 0,
            main_speaker_frames: vec![0; group_size],
            gazed_frames: vec![0; group_size],
            gaze_changes: 0,
            prosody: vec![Prosody::default(); group_size],
            edges: edge_order(group_size)
                .into_iter()
                .map(|pair| (pair, EdgeAccumulator::default()))
                .collect(),
        }
    }

    /// Start the next turn.
    pub fn reset(&mut self) {
        self.frames = 0;
        self.main_speaker_frames.fill(0);
        self.gazed_frames.fill(0);
        self.gaze_changes = 0;
        self.prosody.fill(Prosody::default());
        for (_, edge) in &mut self.edges {
            *edge = EdgeAccumulator::default();
        }
    }

    /// Fold in one completed frame of the turn.
    pub fn add_frame(&mut self, frame: &CompletedFrame) {
        // Counts saturate rather than wrap: only a silent stretch of over 13 years (at 10 Hz)
        // could reach the limit, and then a share near the truth beats a panic.
        let repeat = u32::try_from(frame.repeat).unwrap_or(u32::MAX);
        self.frames = self.frames.saturating_add(repeat);
        if let Some(count) = frame
            .speaker
            .and_then(|node| self.main_speaker_frames.get_mut(node))
        {
            *count = count.saturating_add(repeat);
        }
        if let Some(count) = frame.gaze.and_then(|node| self.gazed_frames.get_mut(node)) {
            *count = count.saturating_add(repeat);
        }
        self.gaze_changes += u32::from(frame.gaze_changed);
        for (turn, in_frame) in self.prosody.iter_mut().zip(frame.prosody) {
            turn.merge(in_frame);
        }
        for ((source, target), edge) in &mut self.edges {
            if let (Some(Some(from)), Some(Some(to))) =
                (frame.heads.get(*source), frame.heads.get(*target))
            {
                edge.push(from, to);
            }
        }
    }

    /// The decision's features: this turn's, with the topic's `participation` so far and the
    /// robot's gaze target at the decision.
    pub fn features(
        &self,
        participation: &Participation,
        gazed_now: Option<usize>,
    ) -> TurnFeatures {
        let nodes = (0..self.main_speaker_frames.len())
            .map(|node| {
                let energy = self.prosody[node].energy_summary();
                let pitch = self.prosody[node].pitch_summary();
                NodeFeatures {
                    balance: participation.balance.get(node).copied().unwrap_or(0.0),
                    speech_share: participation.speech_share.get(node).copied().unwrap_or(0.0),
                    turn_speaking: share(self.main_speaker_frames[node], self.frames),
                    turn_gazed: share(self.gazed_frames[node], self.frames),
                    gazed_now: if gazed_now == Some(node) { 1.0 } else { 0.0 },
                    energy_mean: energy.map(|s| s.mean),
                    energy_std: energy.map(|s| s.std),
                    energy_min: energy.map(|s| s.min),
                    energy_max: energy.map(|s| s.max),
                    pitch_mean: pitch.map(|s| s.mean),
                    pitch_std: pitch.map(|s| s.std),
                    pitch_min: pitch.map(|s| s.min),
                    pitch_max: pitch.map(|s| s.max),
                    unevenness: participation.unevenness.get(node).copied().unwrap_or(0.0),
                }
            })
            .collect();
        let edges = self
            .edges
            .iter()
            .map(|((source, target), edge)| edge.features(*source, *target))
            .collect();
        TurnFeatures {
            turn_frames: self.frames,
            nodes,
            edges,
            global: GlobalFeatures {
                gaze_change_share: share(self.gaze_changes, self.frames),
                group_balance: participation.group_balance,
                group_unevenness: participation.group_unevenness,
            },
        }
    }
}
