//! The authors' per-session CSV layout (contract section 7), both ways.
//!
//! ```text
//! DIR/
//!   <session folder>/state_action_pairs.csv   headerless, one row per decision
//!   <session folder>/tgm_nulls.csv             the cells of that CSV that are nulls written as
//!                                              0.0 (only where there are any)
//!   session_order.txt                          folder names in dataset order (the authors'
//!                                              loader skips plain files)
//! ```
//!
//! A row is: episode, decision index in the episode, |P|, `action_type`, `action_target`, then `P0`
//! and its 13 node values, `P1` …, `E0->1` and its 5 edge values, `E1->0` … (in
//! [`crate::features::edge_order`]), then `GGA` and the 2 globals. Nulls are written as 0.0, as the
//! authors' loader would make them with `nan_to_num`; the layout cannot tell them from a measured
//! 0, so the exporter lists them in a sidecar, `tgm_nulls.csv` (header `line,column`, then the
//! 1-based line and column of each null cell, in file order), which the importer reads back. Its
//! name does not contain `state_action_pairs`, so the authors' loader never reads it.
//!
//! Numbering, as in the released data ("episode = topic, counted up at each topic question"):
//! a topic question belongs to the episode it opens, as its decision 0. In the dataset's own terms
//! (contract section 3: `topic_index` counts the `tgm.Topic` messages before a decision, and a
//! topic question's `tgm.Topic` comes after its decision) that is episode = `topic_index` − 1, or
//! `topic_index` at a topic question; decisions before a session's first topic question count as
//! episode 0. The decision index in the episode is `decision_index` minus the episode's first
//! position. A dataset imported from the `what` variant has no topic questions; its
//! `decision_index` keeps gaps where they were (see [`import`]), so the numbers come back as
//! they were read.

pub mod export;
pub mod import;

use crate::features::DecisionGraph;
use crate::model::ActionKind;

/// The file inside each session folder.
pub const CSV_FILE: &str = "state_action_pairs.csv";
/// What the authors' loader looks for in a file name.
pub const CSV_NAME_MARK: &str = "state_action_pairs";
/// The sidecar of a session folder listing the cells of its CSV that hold a null.
pub const NULLS_FILE: &str = "tgm_nulls.csv";
/// The sidecar's header line.
pub const NULLS_HEADER: &str = "line,column";
/// Folder names in dataset order, written beside the session folders.
pub const SESSION_ORDER_FILE: &str = "session_order.txt";
/// The marker of the global block.
pub const GLOBAL_MARKER: &str = "GGA";
/// Values per node, edge and global block of the legacy layout.
pub const NODE_VALUES: usize = 13;
pub const EDGE_VALUES: usize = 5;
pub const GLOBAL_VALUES: usize = 2;
/// Leading integer columns: episode, decision in episode, |P|, action type, action target.
pub const LEADING_COLUMNS: usize = 5;
/// Node values that are never null (balance … gazed_now); the prosody values after them can be.
pub const NODE_FIXED_VALUES: usize = 5;

/// Whether the cell at `column` (0-based) of a row for a group of `group_size` is a value that
/// the dataset allows to be null: a node's prosody values and every edge value.
pub fn nullable_column(column: usize, group_size: usize) -> bool {
    let Some(in_nodes) = column.checked_sub(LEADING_COLUMNS) else {
        return false;
    };
    let node_columns = group_size * (1 + NODE_VALUES);
    if in_nodes < node_columns {
        return in_nodes % (1 + NODE_VALUES) > NODE_FIXED_VALUES;
    }
    let in_edges = in_nodes - node_columns;
    let edge_columns = group_size * group_size.saturating_sub(1) * (1 + EDGE_VALUES);
    in_edges < edge_columns && !in_edges.is_multiple_of(1 + EDGE_VALUES)
}

/// Which of the two released variants a tree follows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Variant {
    /// Every decision; `action_type` = the robot's logged action 1..5, `action_target` = `y_who`.
    Who,
    /// Topic questions left out; `action_type` = `y_what` (0..3), `action_target` = `y_who`.
    What,
}

impl Variant {
    pub fn name(self) -> &'static str {
        match self {
            Variant::Who => "who",
            Variant::What => "what",
        }
    }
}

/// The marker cell of node `index`.
pub fn node_marker(index: usize) -> String {
    format!("P{index}")
}

/// The marker cell of edge `source → target`.
pub fn edge_marker(source: usize, target: usize) -> String {
    format!("E{source}->{target}")
}

/// Columns of one row for a group of `group_size`.
pub fn row_width(group_size: usize) -> usize {
    let edges = group_size * group_size.saturating_sub(1);
    LEADING_COLUMNS + group_size * (1 + NODE_VALUES) + edges * (1 + EDGE_VALUES) + 1 + GLOBAL_VALUES
}

/// A value as Python's `repr` prints a float: the shortest digits that parse back to the same f64
/// (so float32 values widened to f64 survive exactly), an exact tie between two shortest
/// candidates going to the even digit, `0.0` for zero, and exponents like `e-05` below 1e-4 and
/// from 1e16. This is how the released files print, so an exported released session is
/// byte-identical to the original.
pub fn format_value(value: f64) -> String {
    if !value.is_finite() {
        return format!("{value}");
    }
    // Rust's shortest form fixes how many digits are needed; its exact form with that many
    // digits rounds ties to even as Python does (the shortest form rounds them up).
    let shortest = format!("{value:e}");
    let digits = shortest
        .split('e')
        .next()
        .unwrap_or("")
        .bytes()
        .filter(u8::is_ascii_digit)
        .count()
        .max(1);
    let exact = format!("{value:.*e}", digits - 1);
    let (mantissa, exponent) = exact.split_once('e').unwrap_or((exact.as_str(), "0"));
    let exponent: i32 = exponent.parse().unwrap_or(0);
    let negative = mantissa.starts_with('-');
    let digits: String = mantissa.chars().filter(char::is_ascii_digit).collect();
    let sign = if negative { "-" } else { "" };
    if value == 0.0 {
        return format!("{sign}0.0");
    }
    if (-4..16).contains(&exponent) {
        let point = exponent + 1;
        let body = if point <= 0 {
            format!("0.{}{digits}", "0".repeat(point.unsigned_abs() as usize))
        } else {
            let point = point as usize;
            if point >= digits.len() {
                format!("{digits}{}.0", "0".repeat(point - digits.len()))
            } else {
                format!("{}.{}", &digits[..point], &digits[point..])
            }
        };
        format!("{sign}{body}")
    } else {
        let (first, rest) = digits.split_at(1);
        let fraction = if rest.is_empty() {
            String::new()
        } else {
            format!(".{rest}")
        };
        let exponent_sign = if exponent < 0 { '-' } else { '+' };
        format!(
            "{sign}{first}{fraction}e{exponent_sign}{:02}",
            exponent.unsigned_abs()
        )
    }
}

/// The (episode, decision in episode) of each decision of a session, in order; see the module
/// documentation for the rule.
pub fn legacy_numbering(decisions: &[DecisionGraph]) -> Vec<(u64, u64)> {
    let mut numbers = Vec::with_capacity(decisions.len());
    let mut episode: Option<u64> = None;
    let mut start = 0u64;
    let mut last_position: Option<u64> = None;
    for decision in decisions {
        let position = u64::from(decision.decision_index);
        let opens_topic = decision
            .robot_action
            .is_some_and(|action| action.what == ActionKind::Topic);
        let wanted = (u64::from(decision.topic_index) + u64::from(opens_topic)).saturating_sub(1);
        match episode {
            None => {
                // Episodes before the first one seen held one decision each (a topic question
                // left out of a `what` tree), the same assumption the importer makes.
                start = wanted.min(position);
                episode = Some(wanted);
            }
            Some(current) if wanted > current => {
                let after_last = last_position.map_or(0, |p| p + 1);
                start = (after_last + (wanted - current - 1)).min(position);
                episode = Some(wanted);
            }
            // A topic index that goes back (a rig that logs no `tgm.Topic` for a topic question)
            // stays in the current episode: episodes never decrease.
            Some(_) => {}
        }
        numbers.push((episode.unwrap_or(0), position.saturating_sub(start)));
        last_position = Some(position);
    }
    numbers
}

/// A session id as a folder name that is safe on any filesystem: `[A-Za-z0-9_-]` and inner dots
/// are kept, every other byte becomes `%XX`; a leading dot is escaped too (no `.`, `..` or hidden
/// folders), and the empty id becomes `%`. The mapping is one-to-one, and
/// [`session_id_from_folder`] undoes it.
pub fn folder_name(session_id: &str) -> String {
    if session_id.is_empty() {
        return "%".to_string();
    }
    let mut name = String::with_capacity(session_id.len());
    for (position, byte) in session_id.bytes().enumerate() {
        let keep = byte.is_ascii_alphanumeric()
            || byte == b'_'
            || byte == b'-'
            || (byte == b'.' && position > 0);
        if keep {
            name.push(char::from(byte));
        } else {
            name.push_str(&format!("%{byte:02X}"));
        }
    }
    name
}

/// The session id of a folder: `%XX` escapes decoded (as [`folder_name`] writes them), anything
/// else kept as it is. Folder names that are not valid after decoding keep their raw text.
pub fn session_id_from_folder(folder: &str) -> String {
    if folder == "%" {
        return String::new();
    }
    let bytes = folder.as_bytes();
    let mut decoded = Vec::with_capacity(bytes.len());
    let mut position = 0;
    while position < bytes.len() {
        let escaped = (bytes[position] == b'%')
            .then(|| folder.get(position + 1..position + 3))
            .flatten()
            .and_then(|hex| u8::from_str_radix(hex, 16).ok());
        match escaped {
            Some(byte) => {
                decoded.push(byte);
                position += 3;
            }
            None => {
                decoded.push(bytes[position]);
                position += 1;
            }
        }
    }
    String::from_utf8(decoded).unwrap_or_else(|_| folder.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::features::{GlobalFeatures, LoggedAction};

    #[test]
    fn values_print_like_python_repr() {
        // Expected texts are Python's repr of the same doubles (seen in the released files).
        assert_eq!(format_value(0.0), "0.0");
        assert_eq!(format_value(-1.0), "-1.0");
        assert_eq!(format_value(0.1320754736661911), "0.1320754736661911");
        assert_eq!(
            format_value(-3.211359944543801e-05),
            "-3.211359944543801e-05"
        );
        assert_eq!(
            format_value(-1.6653345369377348e-16),
            "-1.6653345369377348e-16"
        );
        assert_eq!(format_value(1e16), "1e+16");
        assert_eq!(format_value(34.798606872558594), "34.798606872558594");
        // The float32 23.6315460205078125 lies exactly between two 17-digit candidates: Python
        // keeps the even digit.
        assert_eq!(
            format_value(f64::from(23.631_546_f32)),
            "23.631546020507812"
        );
        assert_eq!(format_value(100.0), "100.0");
        assert_eq!(format_value(0.0001), "0.0001");
        assert_eq!(format_value(-2.5e-7), "-2.5e-07");
        assert_eq!(
            format_value(1.2345678901234568e17),
            "1.2345678901234568e+17"
        );
        assert_eq!(format_value(-0.0), "-0.0");
        // A float32 widened to f64 reads back to the same float32.
        let single = 0.1f32;
        let text = format_value(f64::from(single));
        assert_eq!(text.parse::<f64>().map(|v| v as f32), Ok(single));
    }

    #[test]
    fn folder_names_are_safe_and_reversible() {
        for id in [
            "2022-08-19_11-57-05",
            "a/b",
            "..",
            ".",
            "",
            "x y",
            "é",
            "a%41",
            ".hidden",
        ] {
            let name = folder_name(id);
            assert!(name != "." && name != ".." && !name.contains('/') && !name.starts_with('.'));
            assert!(name
                .bytes()
                .all(|b| b.is_ascii_alphanumeric() || b"._-%".contains(&b)));
            assert_eq!(session_id_from_folder(&name), id, "{id:?} -> {name:?}");
        }
        assert_eq!(folder_name("a/b"), "a%2Fb");
        assert_eq!(folder_name(".."), "%2E.");
        assert_eq!(folder_name("2022-08-19_11-57-05"), "2022-08-19_11-57-05");
    }

    fn decision(position: u32, topic_index: u32, what: Option<ActionKind>) -> DecisionGraph {
        DecisionGraph {
            decision_index: position,
            log_time: 0,
            reason: None,
            turn_frames: 0,
            topic_index,
            nodes: Vec::new(),
            edges: Vec::new(),
            global: GlobalFeatures::default(),
            robot_action: what.map(|what| LoggedAction { who: None, what }),
        }
    }

    #[test]
    fn numbering_counts_episodes_at_topic_questions() {
        use ActionKind::{Look, Topic};
        // A converted session: topic question (no topic yet), two decisions in topic 1, a second
        // topic question (still topic 1), one decision in topic 2.
        let session = [
            decision(0, 0, Some(Topic)),
            decision(1, 1, Some(Look)),
            decision(2, 1, Some(Look)),
            decision(3, 1, Some(Topic)),
            decision(4, 2, Some(Look)),
        ];
        assert_eq!(
            legacy_numbering(&session),
            vec![(0, 0), (0, 1), (0, 2), (1, 0), (1, 1)]
        );
        // The same without its topic questions, as imported from a `what` tree: positions keep
        // their gaps, numbers come out as in the full session.
        let what_only = [
            decision(1, 1, None),
            decision(2, 1, None),
            decision(4, 2, None),
        ];
        assert_eq!(legacy_numbering(&what_only), vec![(0, 1), (0, 2), (1, 1)]);
        // Decisions before the first topic question are episode 0.
        let late_topic = [decision(0, 0, Some(Look)), decision(1, 0, Some(Look))];
        assert_eq!(legacy_numbering(&late_topic), vec![(0, 0), (0, 1)]);
    }

    #[test]
    fn nullable_columns_are_prosody_and_edge_values() {
        // Dyad: P0 at 5, its values 6..=18 (prosody 11..=18); P1 at 19, prosody 25..=32;
        // E0->1 at 33, values 34..=38; E1->0 at 39, values 40..=44; GGA at 45, globals 46, 47.
        let nullable: Vec<usize> = (0..row_width(2))
            .filter(|&column| nullable_column(column, 2))
            .collect();
        let expected: Vec<usize> = (11..=18)
            .chain(25..=32)
            .chain(34..=38)
            .chain(40..=44)
            .collect();
        assert_eq!(nullable, expected);
    }

    #[test]
    fn row_width_matches_block_lengths() {
        // Dyad: 5 + 2*14 + 2*6 + 3 = 48 cells, as in the released dyad files.
        assert_eq!(row_width(2), 48);
        // Triad: 5 + 3*14 + 6*6 + 3 = 86.
        assert_eq!(row_width(3), 86);
    }
}
