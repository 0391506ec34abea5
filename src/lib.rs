//! `tgm`: turn recordings of robot-moderated small-group conversations into TGM graph datasets.
//!
//! Data flows one way, one module per stage of the contract (`docs/contract.md`):
//!
//! ```text
//! record ──▶ frames ──▶ turns ──▶ features ──▶ annotate ──▶ dataset
//! (MCAP in,   (frame     (decision  (node, edge,  (labels,     (Parquet,
//!  events out) grid)      points)    global)       pure fn)     manifest, CSV)
//! ```
//!
//! [`session::SessionState`] ties the middle stages together: it is fed time-ordered
//! [`model::Event`]s and emits one [`features::DecisionGraph`] per decision point, so a batch
//! conversion is a replay of a log through it and the same code could run live on a robot.
//!
//! Beside the stages, [`model`] holds the vocabulary they all speak (events, decision reasons,
//! robot actions) and [`stats`] the running statistics that frames and features both fold values
//! into; neither depends on any stage.

pub mod annotate;
pub mod atomic_file;
pub mod audio;
pub mod config;
pub mod convert;
pub mod dataset;
pub mod features;
pub mod frames;
pub mod model;
pub mod overlay;
pub mod process;
pub mod record;
pub mod report;
pub mod rng;
pub mod session;
pub mod simulate;
pub mod split;
pub mod stats;
pub mod status;
pub mod storage;
pub mod turns;
