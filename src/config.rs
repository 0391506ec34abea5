//! The pipeline's configuration: everything that changes what a recording turns into.
//!
//! The resolved configuration is written to the manifest with its hash, so a dataset says exactly
//! how it was made. Defaults are the contract's (sections 2–3).

use serde::{Deserialize, Serialize};

/// Where decision points come from (contract section 3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum DecisionSource {
    /// The `tgm.DecisionPoint` messages the robot logged.
    Logged,
    /// Derived from speech: a new main speaker after a pause of at least `--min-pause` seconds.
    Speech,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PipelineConfig {
    /// Frames per second of the common frame grid.
    pub frame_rate: f64,
    /// A head pose older than this (seconds) at a frame's end counts as not tracked.
    pub head_pose_staleness: f64,
    pub decision_points: DecisionSource,
    /// For speech-derived decision points: seconds without the new speaker before they count.
    pub min_pause: f64,
}

impl Default for PipelineConfig {
    fn default() -> Self {
        PipelineConfig {
            frame_rate: 10.0,
            head_pose_staleness: 0.5,
            decision_points: DecisionSource::Logged,
            min_pause: 1.0,
        }
    }
}

impl PipelineConfig {
    /// Length of one frame in nanoseconds of log time.
    pub fn frame_length_ns(&self) -> u64 {
        (1e9 / self.frame_rate).round() as u64
    }
}
