//! Invariants of the decision graphs of simulated sessions (contract section 4), as property tests:
//! whatever the group, seed and decision source, shares are shares, balances stay in their
//! bounds and add up, cosines are cosines.

use proptest::prelude::*;
use tgm::annotate::{annotate_graph, Rule};
use tgm::config::{DecisionSource, PipelineConfig};
use tgm::features::{edge_order, DecisionGraph};
use tgm::session::Batch;
use tgm::simulate::{Simulation, SimulationConfig};

const TOLERANCE: f64 = 1e-9;

fn graphs(
    group_size: usize,
    minutes: f64,
    seed: u64,
    source: DecisionSource,
) -> Vec<DecisionGraph> {
    let simulation = Simulation::new(&SimulationConfig::new(group_size, minutes, seed))
        .expect("a valid simulation");
    let config = PipelineConfig {
        decision_points: source,
        ..PipelineConfig::default()
    };
    let mut state = Batch::new(group_size, &config);
    let mut out = Vec::new();
    for event in simulation.events() {
        state.push(&event, &mut out);
    }
    state.finish(&mut out);
    out
}

fn within(value: f64, low: f64, high: f64) -> bool {
    value >= low - TOLERANCE && value <= high + TOLERANCE
}

/// Every invariant of one graph; the error names the first one broken.
fn check(graph: &DecisionGraph, group_size: usize) -> Result<(), String> {
    let size = group_size as f64;
    let nodes = &graph.nodes;
    if nodes.len() != group_size {
        return Err(format!("{} nodes", nodes.len()));
    }
    let share_sum: f64 = nodes.iter().map(|n| n.speech_share).sum();
    let nobody_spoke = nodes.iter().all(|n| n.speech_share == 0.0);
    if !(nobody_spoke || (share_sum - 1.0).abs() < TOLERANCE) {
        return Err(format!("speech shares sum to {share_sum}"));
    }
    // uneven^i ∈ [−1/|P|, 1 − 1/|P|], so bal^i ∈ [1/|P| − 1/2, 1/|P|] (with max = 2(|P|−1)/|P|).
    let balance_sum: f64 = nodes.iter().map(|n| n.balance).sum();
    for node in nodes {
        if !within(node.speech_share, 0.0, 1.0) {
            return Err(format!("speech share {}", node.speech_share));
        }
        if group_size > 1 && !within(node.balance, 1.0 / size - 0.5, 1.0 / size) {
            return Err(format!("balance {}", node.balance));
        }
        for (name, share) in [
            ("turn_speaking", node.turn_speaking),
            ("turn_gazed", node.turn_gazed),
        ] {
            if !within(share, 0.0, 1.0) {
                return Err(format!("{name} {share}"));
            }
        }
        if node.gazed_now != 0.0 && node.gazed_now != 1.0 {
            return Err(format!("gazed_now {}", node.gazed_now));
        }
        for (mean, std, min, max) in [
            (
                node.energy_mean,
                node.energy_std,
                node.energy_min,
                node.energy_max,
            ),
            (
                node.pitch_mean,
                node.pitch_std,
                node.pitch_min,
                node.pitch_max,
            ),
        ] {
            let all = [mean, std, min, max];
            if all.iter().any(Option::is_some) != all.iter().all(Option::is_some) {
                return Err("partly null statistics".to_string());
            }
            if let (Some(mean), Some(std), Some(min), Some(max)) = (mean, std, min, max) {
                if !(min <= mean + TOLERANCE && mean <= max + TOLERANCE && std >= 0.0) {
                    return Err(format!("statistics {min} {mean} {max} {std}"));
                }
                if std > (max - min) / 2.0 + TOLERANCE {
                    return Err(format!("std {std} above half the range"));
                }
            }
        }
    }
    if nobody_spoke {
        if balance_sum != 0.0 || graph.global.group_balance != 0.0 {
            return Err("balances must be 0 when nobody has spoken".to_string());
        }
    } else {
        if !within(graph.global.group_balance, 0.0, 1.0) {
            return Err(format!("group balance {}", graph.global.group_balance));
        }
        if (balance_sum - graph.global.group_balance).abs() > TOLERANCE {
            return Err(format!(
                "node balances sum to {balance_sum}, group balance {}",
                graph.global.group_balance
            ));
        }
        let uneven_sum: f64 = nodes.iter().map(|n| n.unevenness).sum();
        let uneven_abs: f64 = nodes.iter().map(|n| n.unevenness.abs()).sum();
        if uneven_sum.abs() > TOLERANCE
            || (uneven_abs - graph.global.group_unevenness).abs() > TOLERANCE
        {
            return Err(format!("unevenness {uneven_sum} / {uneven_abs}"));
        }
    }
    let speaking_sum: f64 = nodes.iter().map(|n| n.turn_speaking).sum();
    let gazed_sum: f64 = nodes.iter().map(|n| n.turn_gazed).sum();
    let gazed_now_sum: f64 = nodes.iter().map(|n| n.gazed_now).sum();
    if speaking_sum > 1.0 + TOLERANCE || gazed_sum > 1.0 + TOLERANCE || gazed_now_sum > 1.0 {
        return Err(format!(
            "turn sums {speaking_sum} {gazed_sum} {gazed_now_sum}"
        ));
    }
    if !within(graph.global.gaze_change_share, 0.0, 1.0) {
        return Err(format!(
            "gaze change share {}",
            graph.global.gaze_change_share
        ));
    }
    if graph.turn_frames == 0 && (speaking_sum != 0.0 || graph.global.gaze_change_share != 0.0) {
        return Err("shares over an empty turn must be 0".to_string());
    }
    let pairs: Vec<(usize, usize)> = graph.edges.iter().map(|e| (e.source, e.target)).collect();
    if pairs != edge_order(group_size) {
        return Err("edge order".to_string());
    }
    for edge in &graph.edges {
        if let (Some(mean), Some(std), Some(min), Some(max)) = (
            edge.facing_mean,
            edge.facing_std,
            edge.facing_min,
            edge.facing_max,
        ) {
            let cosines_ok = [mean, min, max].iter().all(|c| within(*c, -1.0, 1.0));
            let ordered = min <= mean + TOLERANCE && mean <= max + TOLERANCE;
            if !(cosines_ok && ordered) || std < 0.0 {
                return Err(format!("facing {min} {mean} {max} {std}"));
            }
        }
        if edge.distance.is_some_and(|d| d < 0.0) {
            return Err("negative distance".to_string());
        }
    }
    let labels = annotate_graph(Rule::BrainstormV1, graph, 0.0);
    if labels.who as usize >= group_size.max(1) {
        return Err(format!("who {}", labels.who));
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    #[test]
    fn simulated_graphs_keep_the_invariants(
        group_size in 2usize..=4,
        seed in any::<u64>(),
        minutes in 1.0f64..3.0,
        speech_derived in any::<bool>(),
    ) {
        let source = if speech_derived { DecisionSource::Speech } else { DecisionSource::Logged };
        let graphs = graphs(group_size, minutes, seed, source);
        prop_assert!(!graphs.is_empty(), "a simulated session has decisions");
        for (position, graph) in graphs.iter().enumerate() {
            prop_assert_eq!(graph.decision_index as usize, position);
            if let Err(broken) = check(graph, group_size) {
                prop_assert!(false, "decision {}: {}", position, broken);
            }
        }
        for pair in graphs.windows(2) {
            prop_assert!(pair[0].log_time <= pair[1].log_time);
            prop_assert!(pair[0].topic_index <= pair[1].topic_index);
        }
        // Turns tile the session: together at most the session's frames (+1 for rounding).
        let frames: u64 = graphs.iter().map(|g| u64::from(g.turn_frames)).sum();
        prop_assert!(frames as f64 <= minutes * 600.0 + 1.0);
    }
}
