//! Node, edge and global features of one decision's graph (contract section 4).

pub mod facing;
pub mod speech_share;
pub mod turn;

use crate::model::{ActionKind, Addressee, DecisionReason, LogTime};

/// Node feature names in the contract's order (legacy columns 0–12), then the extra `unevenness`.
pub const NODE_FEATURES: [&str; 13] = [
    "balance",
    "speech_share",
    "turn_speaking",
    "turn_gazed",
    "gazed_now",
    "energy_mean",
    "energy_std",
    "energy_min",
    "energy_max",
    "pitch_mean",
    "pitch_std",
    "pitch_min",
    "pitch_max",
];
/// Edge feature names in the contract's order (legacy columns 0–4).
pub const EDGE_FEATURES: [&str; 5] = [
    "facing_mean",
    "facing_std",
    "facing_min",
    "facing_max",
    "distance",
];
/// Global feature names in the contract's order (legacy columns 0–1).
pub const GLOBAL_FEATURES: [&str; 2] = ["gaze_change_share", "group_balance"];

/// The graph of one decision, before labelling.
#[derive(Debug, Clone, PartialEq)]
pub struct DecisionGraph {
    /// 0-based position of the decision in its session.
    pub decision_index: u32,
    pub log_time: LogTime,
    /// `None` for speech-derived decision points.
    pub reason: Option<DecisionReason>,
    /// N: frames in the decision's turn.
    pub turn_frames: u32,
    /// `tgm.Topic` messages before the decision (0 before the first).
    pub topic_index: u32,
    /// Roster order.
    pub nodes: Vec<NodeFeatures>,
    /// Every ordered pair, in [`edge_order`].
    pub edges: Vec<EdgeFeatures>,
    pub global: GlobalFeatures,
    /// The first `tgm.RobotAction` at or after the decision and before the next one.
    pub robot_action: Option<LoggedAction>,
}

/// The robot's logged action as the dataset keeps it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LoggedAction {
    /// `None` only for data imported from a layout that does not keep the addressee (the
    /// authors' CSV keeps the action but not whom it addressed).
    pub who: Option<Addressee>,
    pub what: ActionKind,
}

#[derive(Debug, Clone, PartialEq, Default)]
pub struct NodeFeatures {
    pub balance: f64,
    pub speech_share: f64,
    pub turn_speaking: f64,
    pub turn_gazed: f64,
    pub gazed_now: f64,
    pub energy_mean: Option<f64>,
    pub energy_std: Option<f64>,
    pub energy_min: Option<f64>,
    pub energy_max: Option<f64>,
    pub pitch_mean: Option<f64>,
    pub pitch_std: Option<f64>,
    pub pitch_min: Option<f64>,
    pub pitch_max: Option<f64>,
    /// uneven^i = sp_i − 1/|P| (0 if nobody has spoken in the topic).
    pub unevenness: f64,
}

impl NodeFeatures {
    /// The 13 contract features in order, nulls as `None`.
    pub fn values(&self) -> [Option<f64>; 13] {
        [
            Some(self.balance),
            Some(self.speech_share),
            Some(self.turn_speaking),
            Some(self.turn_gazed),
            Some(self.gazed_now),
            self.energy_mean,
            self.energy_std,
            self.energy_min,
            self.energy_max,
            self.pitch_mean,
            self.pitch_std,
            self.pitch_min,
            self.pitch_max,
        ]
    }
}

#[derive(Debug, Clone, PartialEq, Default)]
pub struct EdgeFeatures {
    pub source: usize,
    pub target: usize,
    pub facing_mean: Option<f64>,
    pub facing_std: Option<f64>,
    pub facing_min: Option<f64>,
    pub facing_max: Option<f64>,
    pub distance: Option<f64>,
}

impl EdgeFeatures {
    /// The 5 contract features in order, nulls as `None`.
    pub fn values(&self) -> [Option<f64>; 5] {
        [
            self.facing_mean,
            self.facing_std,
            self.facing_min,
            self.facing_max,
            self.distance,
        ]
    }
}

#[derive(Debug, Clone, PartialEq, Default)]
pub struct GlobalFeatures {
    pub gaze_change_share: f64,
    pub group_balance: f64,
    /// uneven_g = Σ_i |uneven^i| (0 if nobody has spoken in the topic).
    pub group_unevenness: f64,
}

/// The released data's edge order (contract section 4): pairs i<j taken by i then j, each as
/// i→j then j→i: (0→1), (1→0), (0→2), (2→0), …, (1→2), (2→1), …
pub fn edge_order(group_size: usize) -> Vec<(usize, usize)> {
    let mut order = Vec::with_capacity(group_size * group_size.saturating_sub(1));
    for i in 0..group_size {
        for j in (i + 1)..group_size {
            order.push((i, j));
            order.push((j, i));
        }
    }
    order
}
