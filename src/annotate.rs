//! The `annotate` stage: labels from a decision's features (contract section 5).
//!
//! Annotation is a pure function of one decision's features and the pitch threshold theta, so a
//! finished (or imported) dataset can be relabelled without its recordings.

use crate::features::DecisionGraph;
use crate::model::ActionKind;
use serde::{Deserialize, Serialize};

/// An annotation rule; its id is stored with the labels it made.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize, clap::ValueEnum,
)]
pub enum Rule {
    /// The rule that reproduces every released label: `who` = the lowest speech share among
    /// everyone but the last turn's main speaker.
    #[default]
    #[value(name = "tgm-brainstorm-v1")]
    #[serde(rename = "tgm-brainstorm-v1")]
    BrainstormV1,
    /// The paper's wording: `who` = the lowest speech share among those who did not speak in the
    /// last turn (`turn_speaking == 0`); if everyone spoke, the condition cannot hold and is
    /// dropped: the lowest speech share of everyone. This reading matches 78 % of the released
    /// `who` labels (2675 of 3424).
    #[value(name = "paper-literal")]
    #[serde(rename = "paper-literal")]
    PaperLiteral,
}

impl Rule {
    /// The rule's id as written to datasets and manifests.
    pub fn id(self) -> &'static str {
        match self {
            Rule::BrainstormV1 => "tgm-brainstorm-v1",
            Rule::PaperLiteral => "paper-literal",
        }
    }

    /// The rule with this id.
    pub fn from_id(id: &str) -> Option<Rule> {
        [Rule::BrainstormV1, Rule::PaperLiteral]
            .into_iter()
            .find(|rule| rule.id() == id)
    }
}

/// The features of one decision the rules read, node columns in roster order.
#[derive(Debug, Clone, Copy)]
pub struct DecisionView<'a> {
    pub speech_share: &'a [f64],
    pub turn_speaking: &'a [f64],
    pub pitch_mean: &'a [Option<f64>],
    /// The robot's logged action; `Topic` means the decision opened a topic and gets no `what`.
    pub robot_what: Option<ActionKind>,
}

/// The labels of one decision, 0-based.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Labels {
    /// Node index to address.
    pub who: u32,
    /// 0 look, 1 ask opinion, 2 ask more ideas, 3 ask concerns; `None` at topic questions.
    pub what: Option<u32>,
}

/// First index of the largest value; 0 if there is none. NaN never wins.
fn first_argmax(values: &[f64]) -> usize {
    let mut best: Option<(usize, f64)> = None;
    for (index, &value) in values.iter().enumerate() {
        if best.is_none_or(|(_, top)| value > top) && !value.is_nan() {
            best = Some((index, value));
        }
    }
    best.map_or(0, |(index, _)| index)
}

/// First index of the smallest value among `candidates` (in increasing order). NaN never wins.
fn first_argmin(values: &[f64], candidates: impl Iterator<Item = usize>) -> Option<usize> {
    let mut best: Option<(usize, f64)> = None;
    for index in candidates {
        let Some(&value) = values.get(index) else {
            continue;
        };
        if value.is_nan() {
            continue;
        }
        if best.is_none_or(|(_, low)| value < low) {
            best = Some((index, value));
        }
    }
    best.map(|(index, _)| index)
}

/// Label one decision with `rule` and pitch threshold `theta`.
pub fn annotate(rule: Rule, decision: &DecisionView, theta: f64) -> Labels {
    let group_size = decision.speech_share.len();
    let shares = decision.speech_share;
    // The last turn's main speaker: first index on ties, node 0 when nobody spoke.
    let last = first_argmax(decision.turn_speaking);
    let everyone_but_last = || (0..group_size).filter(move |&node| node != last);
    let brainstorm_who = || first_argmin(shares, everyone_but_last());
    let who = match rule {
        Rule::BrainstormV1 => brainstorm_who(),
        Rule::PaperLiteral => {
            let silent = (0..group_size).filter(|&node| {
                decision
                    .turn_speaking
                    .get(node)
                    .is_some_and(|&speaking| speaking == 0.0)
            });
            first_argmin(shares, silent).or_else(|| first_argmin(shares, 0..group_size))
        }
    }
    // A group of one has nobody but the last speaker to address.
    .unwrap_or(0);
    let high_pitch = decision
        .pitch_mean
        .get(last)
        .copied()
        .flatten()
        .is_some_and(|pitch| pitch > theta);
    let share_of_who = shares.get(who).copied().unwrap_or(0.0);
    let near_balanced = group_size > 0 && share_of_who >= 0.9 / group_size as f64;
    let what = match (near_balanced, high_pitch) {
        (true, true) => 0,
        (true, false) => 1,
        (false, true) => 2,
        (false, false) => 3,
    };
    Labels {
        who: who as u32,
        what: (decision.robot_what != Some(ActionKind::Topic)).then_some(what),
    }
}

/// Label a decision graph (the pipeline's own output) with `rule` and `theta`.
pub fn annotate_graph(rule: Rule, graph: &DecisionGraph, theta: f64) -> Labels {
    let speech_share: Vec<f64> = graph.nodes.iter().map(|n| n.speech_share).collect();
    let turn_speaking: Vec<f64> = graph.nodes.iter().map(|n| n.turn_speaking).collect();
    let pitch_mean: Vec<Option<f64>> = graph.nodes.iter().map(|n| n.pitch_mean).collect();
    let view = DecisionView {
        speech_share: &speech_share,
        turn_speaking: &turn_speaking,
        pitch_mean: &pitch_mean,
        robot_what: graph.robot_action.map(|action| action.what),
    };
    annotate(rule, &view, theta)
}

/// The default theta: the mean of `pitch_mean` over every non-null node row of the dataset
/// being annotated; `None` if there is none.
pub fn dataset_pitch_threshold(pitch_means: impl IntoIterator<Item = Option<f64>>) -> Option<f64> {
    let mut mean = PitchMean::default();
    mean.extend(pitch_means);
    mean.value()
}

/// The running mean behind [`dataset_pitch_threshold`], for datasets read a piece at a time.
/// A running mean rather than a plain sum, so a large dataset's total cannot lose the digits
/// that decide borderline labels.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PitchMean {
    count: u64,
    mean: f64,
}

impl PitchMean {
    /// Take in more node rows' `pitch_mean`, in dataset order (nulls are skipped).
    pub fn extend(&mut self, pitch_means: impl IntoIterator<Item = Option<f64>>) {
        for pitch in pitch_means.into_iter().flatten() {
            self.count += 1;
            self.mean += (pitch - self.mean) / self.count as f64;
        }
    }

    /// The mean so far; `None` before any non-null value.
    pub fn value(&self) -> Option<f64> {
        (self.count > 0).then_some(self.mean)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn view<'a>(
        speech_share: &'a [f64],
        turn_speaking: &'a [f64],
        pitch_mean: &'a [Option<f64>],
        robot_what: Option<ActionKind>,
    ) -> DecisionView<'a> {
        DecisionView {
            speech_share,
            turn_speaking,
            pitch_mean,
            robot_what,
        }
    }

    #[test]
    fn ids_round_trip() {
        for rule in [Rule::BrainstormV1, Rule::PaperLiteral] {
            assert_eq!(Rule::from_id(rule.id()), Some(rule));
        }
        assert_eq!(Rule::from_id("nope"), None);
        assert_eq!(Rule::default(), Rule::BrainstormV1);
    }

    #[test]
    fn brainstorm_rule_by_hand() {
        // Triad: last speaker = node 1 (turn 0.7). Among nodes 0 and 2, node 2 has the lower share
        // 0.1 < 0.9/3 = 0.3 → low share; node 1's pitch 200 > theta 150 → high: ask ideas (2).
        let labels = annotate(
            Rule::BrainstormV1,
            &view(
                &[0.5, 0.4, 0.1],
                &[0.2, 0.7, 0.0],
                &[Some(100.0), Some(200.0), None],
                None,
            ),
            150.0,
        );
        assert_eq!(
            labels,
            Labels {
                who: 2,
                what: Some(2)
            }
        );
        // Same with a pitch below theta: concerns (3).
        let labels = annotate(
            Rule::BrainstormV1,
            &view(
                &[0.5, 0.4, 0.1],
                &[0.2, 0.7, 0.0],
                &[None, Some(120.0), None],
                Some(ActionKind::Look),
            ),
            150.0,
        );
        assert_eq!(
            labels,
            Labels {
                who: 2,
                what: Some(3)
            }
        );
    }

    #[test]
    fn near_balanced_share_is_inclusive() {
        // Dyad: last = node 0; who = node 1 with share exactly 0.45 = 0.9/2 → look (high) or
        // opinion (not high; a null pitch is not high).
        let high = annotate(
            Rule::BrainstormV1,
            &view(&[0.55, 0.45], &[1.0, 0.0], &[Some(3.0), None], None),
            2.0,
        );
        assert_eq!(
            high,
            Labels {
                who: 1,
                what: Some(0)
            }
        );
        let null_pitch = annotate(
            Rule::BrainstormV1,
            &view(&[0.55, 0.45], &[1.0, 0.0], &[None, Some(9.0)], None),
            2.0,
        );
        assert_eq!(
            null_pitch,
            Labels {
                who: 1,
                what: Some(1)
            }
        );
    }

    #[test]
    fn nobody_spoke_and_ties() {
        // Nobody spoke in the turn: last = node 0; shares all 0: who = the first of nodes 1, 2.
        // Share 0 < 0.3 and pitch of node 0 null → concerns.
        let labels = annotate(
            Rule::BrainstormV1,
            &view(&[0.0; 3], &[0.0; 3], &[None; 3], None),
            0.0,
        );
        assert_eq!(
            labels,
            Labels {
                who: 1,
                what: Some(3)
            }
        );
        // Tie for the last speaker (0.5, 0.5): the first, node 0, is last; who among 1, 2 by
        // the lower share: node 2 (0.2 < 0.3).
        let labels = annotate(
            Rule::BrainstormV1,
            &view(
                &[0.1, 0.7, 0.2],
                &[0.5, 0.5, 0.0],
                &[Some(1.0), None, None],
                None,
            ),
            0.0,
        );
        assert_eq!(labels.who, 2);
        assert_eq!(labels.what, Some(2));
    }

    #[test]
    fn topic_questions_have_no_what() {
        let labels = annotate(
            Rule::BrainstormV1,
            &view(
                &[0.5, 0.5],
                &[0.0, 1.0],
                &[None, None],
                Some(ActionKind::Topic),
            ),
            0.0,
        );
        assert_eq!(labels, Labels { who: 0, what: None });
    }

    #[test]
    fn paper_literal_prefers_those_who_did_not_speak() {
        // Node 0 spoke most (last); node 1 spoke a little (0.2) and has the lowest share 0.1;
        // node 2 was silent with share 0.3. Brainstorm: node 1. Paper-literal: node 2, whose
        // share 0.35 ≥ 0.3 → near balanced; node 0's pitch 5 > 1 → look (0).
        let shares = [0.55, 0.1, 0.35];
        let turn = [0.8, 0.2, 0.0];
        let pitch = [Some(5.0), None, None];
        assert_eq!(
            annotate(Rule::BrainstormV1, &view(&shares, &turn, &pitch, None), 1.0).who,
            1
        );
        let literal = annotate(Rule::PaperLiteral, &view(&shares, &turn, &pitch, None), 1.0);
        assert_eq!(
            literal,
            Labels {
                who: 2,
                what: Some(0)
            }
        );
        // Everyone spoke: the lowest share of everyone, even the last speaker (node 0 with 0.1;
        // the brainstorm rule skips the last speaker and takes node 2 with 0.4).
        let shares = [0.1, 0.5, 0.4];
        let everyone = [0.6, 0.2, 0.2];
        let fallback = annotate(
            Rule::PaperLiteral,
            &view(&shares, &everyone, &pitch, None),
            1.0,
        );
        assert_eq!(fallback.who, 0);
        let brainstorm = annotate(
            Rule::BrainstormV1,
            &view(&shares, &everyone, &pitch, None),
            1.0,
        );
        assert_eq!(brainstorm.who, 2);
    }

    #[test]
    fn group_of_one() {
        let labels = annotate(
            Rule::BrainstormV1,
            &view(&[1.0], &[1.0], &[None], None),
            0.0,
        );
        assert_eq!(
            labels,
            Labels {
                who: 0,
                what: Some(1)
            }
        );
    }

    #[test]
    fn dataset_threshold_is_the_mean_of_non_null() {
        // (1 + 2 + 6) / 3 = 3; nulls are skipped.
        assert_eq!(
            dataset_pitch_threshold([Some(1.0), None, Some(2.0), Some(6.0)]),
            Some(3.0)
        );
        assert_eq!(dataset_pitch_threshold([None, None]), None);
    }
}
