//! The `record` stage: MCAP in, time-ordered typed events out (contract section 1).
//!
//! Messages are routed by schema name, never by topic name, so rigs with other topic names work
//! unchanged; a topic map (`topic_map`) routes the topics it names, for rigs that record their
//! own message types (ROS 2 and ROS 1 bags). Participant ids are resolved against the session's roster here, once: everything
//! downstream speaks in node indices (roster order = node order).

pub mod channels;
pub mod chunk;
pub mod decode;
mod delivery;
pub mod diagnostics;
pub mod framing;
pub mod live;
pub mod metadata;
pub mod order;
mod raw_audio;
pub mod reader;
mod replay;
pub mod rosbag2;
mod routing;
pub mod schema;
pub mod suggest;
pub mod summary;
pub mod topic_map;
pub mod wire;

pub use channels::ChannelStats;
pub use diagnostics::{Diagnostic, DiagnosticKind, Diagnostics, Severity};
pub use reader::{Recording, ReplayStats, SessionSource};
