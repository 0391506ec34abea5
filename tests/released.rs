//! The annotation heuristic against the authors' released labels (contract section 5).
//!
//! Reads the released Parquet tables (`TGM_RELEASED_DIR`, else `../shared/released/`; the
//! repository does not carry them, see `common::released_dir`) and checks
//! that rule `tgm-brainstorm-v1` reproduces every `y_who` of both folders and every `y_what` of
//! the what folder from features 1, 2 and 9 alone with theta = −2.739013. The who folder's
//! `y_what` is the logged action, not a label, so only its `y_who` is compared. Run with
//! `--nocapture` to see the figures (including the share reproduced with theta = the data's own
//! mean of feature 9, and the paper-literal rule's agreement).

mod common;

use polars::prelude::{DataFrame, ParquetReader, SerReader};
use std::collections::BTreeMap;
use std::fs::File;
use std::path::Path;
use tgm::annotate::{annotate, dataset_pitch_threshold, DecisionView, Labels, Rule};
use tgm::model::ActionKind;

const RELEASED_THETA: f64 = -2.739013;
const WHO_FOLDER: &str = "brainstorming_data_who_2-3";
const WHAT_FOLDER: &str = "brainstorming_data_what_all_2-3";

fn read(released: &Path, folder: &str, table: &str) -> DataFrame {
    let path = released.join(folder).join(format!("{table}.parquet"));
    let file = File::open(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    ParquetReader::new(file)
        .finish()
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn i64_column(frame: &DataFrame, name: &str) -> Vec<i64> {
    let column = frame.column(name).expect(name);
    let column = column.cast(&polars::prelude::DataType::Int64).expect(name);
    let values = column.i64().expect(name);
    (0..values.len())
        .map(|row| values.get(row).expect("no nulls in released index columns"))
        .collect()
}

fn f64_column(frame: &DataFrame, name: &str) -> Vec<Option<f64>> {
    let values = frame.column(name).expect(name).f32().expect(name);
    (0..values.len())
        .map(|row| values.get(row).map(f64::from))
        .collect()
}

/// One released decision: the features the rules read, its labels and its logged action.
struct Decision {
    speech_share: Vec<f64>,
    turn_speaking: Vec<f64>,
    pitch_mean: Vec<Option<f64>>,
    robot_what: Option<ActionKind>,
    y_who: i64,
    y_what: i64,
}

impl Decision {
    fn view(&self) -> DecisionView<'_> {
        DecisionView {
            speech_share: &self.speech_share,
            turn_speaking: &self.turn_speaking,
            pitch_mean: &self.pitch_mean,
            robot_what: self.robot_what,
        }
    }
}

/// feat_1 (speech share), feat_2 (turn speaking), feat_9 (pitch mean) of one node row.
type NodeRow = (f64, f64, Option<f64>);

struct Folder {
    decisions: Vec<Decision>,
    /// Feature 9 of every node row.
    pitch_means: Vec<Option<f64>>,
}

fn load(released: &Path, folder: &str) -> Folder {
    let decisions = read(released, folder, "decisions");
    let nodes = read(released, folder, "nodes");
    let context = read(released, folder, "decision_context");

    // decision_index → (node_index → (feat_1, feat_2, feat_9))
    let mut node_rows: BTreeMap<i64, BTreeMap<i64, NodeRow>> = BTreeMap::new();
    let node_decision = i64_column(&nodes, "decision_index");
    let node_index = i64_column(&nodes, "node_index");
    let feat_1 = f64_column(&nodes, "feat_1");
    let feat_2 = f64_column(&nodes, "feat_2");
    let feat_9 = f64_column(&nodes, "feat_9");
    for row in 0..nodes.height() {
        let previous = node_rows.entry(node_decision[row]).or_default().insert(
            node_index[row],
            (
                feat_1[row].expect("feat_1 is never null"),
                feat_2[row].expect("feat_2 is never null"),
                feat_9[row],
            ),
        );
        assert!(previous.is_none(), "duplicate node row");
    }

    let logged: BTreeMap<i64, i64> = i64_column(&context, "decision_index")
        .into_iter()
        .zip(i64_column(&context, "logged_robot_action"))
        .collect();

    let decision_index = i64_column(&decisions, "decision_index");
    let group_size = i64_column(&decisions, "group_size");
    let y_who = i64_column(&decisions, "y_who");
    let y_what = i64_column(&decisions, "y_what");
    let decisions = (0..decisions.height())
        .map(|row| {
            let nodes = &node_rows[&decision_index[row]];
            assert_eq!(nodes.len() as i64, group_size[row], "one row per node");
            assert!(nodes.keys().copied().eq(0..group_size[row]), "nodes 0..|P|");
            let logged_action = logged[&decision_index[row]];
            Decision {
                speech_share: nodes.values().map(|n| n.0).collect(),
                turn_speaking: nodes.values().map(|n| n.1).collect(),
                pitch_mean: nodes.values().map(|n| n.2).collect(),
                robot_what: Some(ActionKind::from_number(logged_action).expect("action 1..5")),
                y_who: y_who[row],
                y_what: y_what[row],
            }
        })
        .collect();
    Folder {
        decisions,
        pitch_means: feat_9,
    }
}

fn label_all(folder: &Folder, rule: Rule, theta: f64) -> Vec<Labels> {
    folder
        .decisions
        .iter()
        .map(|decision| annotate(rule, &decision.view(), theta))
        .collect()
}

fn who_matches(folder: &Folder, labels: &[Labels]) -> usize {
    folder
        .decisions
        .iter()
        .zip(labels)
        .filter(|(decision, labels)| i64::from(labels.who) == decision.y_who)
        .count()
}

fn what_matches(folder: &Folder, labels: &[Labels]) -> usize {
    folder
        .decisions
        .iter()
        .zip(labels)
        .filter(|(decision, labels)| labels.what.map(i64::from) == Some(decision.y_what))
        .count()
}

#[test]
fn brainstorm_rule_reproduces_every_released_who() {
    let Some(released) = common::released_dir() else {
        return;
    };
    for (name, expected_rows) in [(WHO_FOLDER, 3424), (WHAT_FOLDER, 3206)] {
        let folder = load(&released, name);
        assert_eq!(folder.decisions.len(), expected_rows, "{name}");
        let labels = label_all(&folder, Rule::BrainstormV1, RELEASED_THETA);
        let matched = who_matches(&folder, &labels);
        println!(
            "{name}: y_who reproduced {matched}/{}",
            folder.decisions.len()
        );
        assert_eq!(matched, folder.decisions.len(), "{name}: every y_who");
    }
}

#[test]
fn brainstorm_rule_reproduces_every_released_what() {
    let Some(released) = common::released_dir() else {
        return;
    };
    let folder = load(&released, WHAT_FOLDER);
    let labels = label_all(&folder, Rule::BrainstormV1, RELEASED_THETA);
    let matched = what_matches(&folder, &labels);
    println!(
        "{WHAT_FOLDER}: y_what reproduced {matched}/{} with theta = {RELEASED_THETA}",
        folder.decisions.len()
    );
    assert_eq!(matched, folder.decisions.len(), "every y_what");
}

#[test]
fn topic_questions_get_no_what() {
    let Some(released) = common::released_dir() else {
        return;
    };
    // The who folder keeps the 218 topic questions the what folder leaves out (3424 − 3206).
    let folder = load(&released, WHO_FOLDER);
    let labels = label_all(&folder, Rule::BrainstormV1, RELEASED_THETA);
    let without_what = labels.iter().filter(|l| l.what.is_none()).count();
    assert_eq!(without_what, 3424 - 3206);
    for (decision, labels) in folder.decisions.iter().zip(&labels) {
        assert_eq!(
            labels.what.is_none(),
            decision.y_what == 5,
            "y_what 5 = topic"
        );
    }
}

#[test]
fn report_dataset_mean_theta_and_paper_literal() {
    let Some(released) = common::released_dir() else {
        return;
    };
    let folder = load(&released, WHAT_FOLDER);
    let theta = dataset_pitch_threshold(folder.pitch_means.iter().copied())
        .expect("the released data has pitch values");
    let labels = label_all(&folder, Rule::BrainstormV1, theta);
    let matched = what_matches(&folder, &labels);
    let total = folder.decisions.len();
    let share = matched as f64 / total as f64;
    println!(
        "{WHAT_FOLDER}: theta = dataset mean of feat_9 = {theta:.6}: y_what reproduced \
         {matched}/{total} = {:.2} %",
        100.0 * share
    );
    // The threshold only moves decisions whose last speaker's pitch lies between the two
    // thresholds; contract section 5 measured about 98.6 %. Guard against a gross regression only.
    assert!(share > 0.95 && matched < total, "share {share}");

    for name in [WHO_FOLDER, WHAT_FOLDER] {
        let folder = load(&released, name);
        let labels = label_all(&folder, Rule::PaperLiteral, RELEASED_THETA);
        let matched = who_matches(&folder, &labels);
        println!(
            "{name}: paper-literal rule matches y_who {matched}/{} = {:.1} %",
            folder.decisions.len(),
            100.0 * matched as f64 / folder.decisions.len() as f64
        );
        assert!(
            matched < folder.decisions.len(),
            "the rules differ on this data"
        );
        if name == WHO_FOLDER {
            // Contract section 5: the paper's literal wording matches only 78 % of the released
            // labels.
            let share = matched as f64 / folder.decisions.len() as f64;
            assert!(
                (0.775..0.785).contains(&share),
                "paper-literal share {share}"
            );
        }
    }
}
