//! Writing sessions as MCAP: the `tgm.session` metadata record first, one channel per section-1
//! schema (jsonschema schema records carrying the texts of `schemas/`, json messages), chunked and
//! compressed, with the summary section and all indexes. Nothing in the output depends on the
//! clock, the machine or the thread count, so the same events give the same bytes.

use super::encode::encode;
use crate::model::{Event, LogTime, SessionInfo};
use crate::record::schema::{self, SCHEMAS};
use anyhow::{anyhow, Context, Result};
use std::collections::BTreeMap;
use std::io::{Seek, Write};

/// Chunk compression.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Compression {
    Zstd,
    Lz4,
    None,
}

/// How the MCAP file is laid out.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct McapOptions {
    pub compression: Compression,
    /// Target uncompressed chunk size, bytes.
    pub chunk_size: u64,
}

impl Default for McapOptions {
    fn default() -> Self {
        McapOptions {
            compression: Compression::Zstd,
            chunk_size: 1024 * 1024,
        }
    }
}

/// The header's profile and library fields, fixed so the bytes do not change with the tool's
/// version (regenerated fixtures must match the committed ones).
pub const PROFILE: &str = "tgm";
pub const LIBRARY: &str = "tgm-simulate";

/// The topic each section-1 schema is published on by the simulator.
pub const TOPICS: [(&str, &str); 6] = [
    (schema::AUDIO_FEATURES, "/audio/features"),
    (schema::HEAD_POSES, "/tracking/heads"),
    (schema::ROBOT_GAZE, "/robot/gaze"),
    (schema::DECISION_POINT, "/robot/decision_point"),
    (schema::ROBOT_ACTION, "/robot/action"),
    (schema::TOPIC, "/robot/topic"),
];

/// The topic the simulator uses for a section-1 schema.
pub fn topic_of(schema_name: &str) -> Option<&'static str> {
    TOPICS
        .iter()
        .find(|(s, _)| *s == schema_name)
        .map(|(_, t)| *t)
}

/// The `tgm.session` metadata map of a session.
pub fn session_metadata(info: &SessionInfo) -> BTreeMap<String, String> {
    let mut metadata = BTreeMap::new();
    metadata.insert("session_id".to_string(), info.session_id.clone());
    metadata.insert("participants".to_string(), info.participants.join(","));
    if let Some(task) = &info.task {
        metadata.insert("task".to_string(), task.clone());
    }
    if let Some(site) = &info.site {
        metadata.insert("site".to_string(), site.clone());
    }
    metadata
}

/// An MCAP writer for one session.
pub struct SessionWriter<W: Write + Seek> {
    mcap: mcap::Writer<W>,
    /// (schema name, channel id) of the section-1 channels.
    channels: Vec<(&'static str, u16)>,
    participants: Vec<String>,
    sequence: u32,
}

impl<W: Write + Seek> SessionWriter<W> {
    /// Start a file: header, then the `tgm.session` record (unless `with_metadata` is false, for
    /// the fixture that lacks it), then the schemas and channels.
    pub fn new(
        out: W,
        options: &McapOptions,
        info: &SessionInfo,
        with_metadata: bool,
    ) -> Result<Self> {
        let (compression, level) = match options.compression {
            Compression::Zstd => (Some(mcap::Compression::Zstd), 3),
            Compression::Lz4 => (Some(mcap::Compression::Lz4), 0),
            Compression::None => (None, 0),
        };
        let mut mcap = mcap::WriteOptions::new()
            .profile(PROFILE)
            .library(LIBRARY)
            .compression(compression)
            .compression_level(level)
            // Multi-threaded zstd may cut frames differently; one thread is reproducible.
            .compression_threads(0)
            .chunk_size(Some(options.chunk_size))
            .create(out)
            .context("starting the MCAP file")?;
        if with_metadata {
            mcap.write_metadata(&mcap::records::Metadata {
                name: schema::SESSION_METADATA.to_string(),
                metadata: session_metadata(info),
            })
            .context("writing the tgm.session metadata")?;
        }
        let mut channels = Vec::with_capacity(SCHEMAS.len());
        for (name, text) in SCHEMAS {
            let topic = topic_of(name).ok_or_else(|| anyhow!("no topic for schema {name}"))?;
            let schema_id = mcap.add_schema(name, "jsonschema", text.as_bytes())?;
            let channel = mcap.add_channel(schema_id, topic, "json", &BTreeMap::new())?;
            channels.push((name, channel));
        }
        Ok(SessionWriter {
            mcap,
            channels,
            participants: info.participants.clone(),
            sequence: 0,
        })
    }

    /// Write one event on its schema's channel.
    pub fn write_event(&mut self, event: &Event) -> Result<()> {
        let (schema_name, payload) = encode(event, &self.participants)?;
        self.write_payload(schema_name, event.log_time, &payload)
    }

    /// Write a payload as it is (even one that breaks the contract) on a section-1 channel.
    pub fn write_payload(
        &mut self,
        schema_name: &str,
        log_time: LogTime,
        payload: &[u8],
    ) -> Result<()> {
        let channel = self
            .channels
            .iter()
            .find(|(name, _)| *name == schema_name)
            .map(|(_, id)| *id)
            .ok_or_else(|| anyhow!("{schema_name} is not a section-1 schema"))?;
        self.write_on(channel, log_time, payload)
    }

    /// Add a channel of another schema (rigs carry extra topics); returns its id.
    pub fn add_channel(
        &mut self,
        schema_name: &str,
        schema_text: &str,
        topic: &str,
    ) -> Result<u16> {
        let schema_id = self
            .mcap
            .add_schema(schema_name, "jsonschema", schema_text.as_bytes())?;
        Ok(self
            .mcap
            .add_channel(schema_id, topic, "json", &BTreeMap::new())?)
    }

    /// Add a ROS 2 channel (`ros2msg` schema text, `cdr` messages); returns its id.
    pub fn add_ros2_channel(
        &mut self,
        schema_name: &str,
        schema_text: &str,
        topic: &str,
    ) -> Result<u16> {
        let schema_id = self
            .mcap
            .add_schema(schema_name, "ros2msg", schema_text.as_bytes())?;
        Ok(self
            .mcap
            .add_channel(schema_id, topic, "cdr", &BTreeMap::new())?)
    }

    /// Write a payload on a channel returned by [`Self::add_channel`] (or a section-1 one).
    pub fn write_on(&mut self, channel: u16, log_time: LogTime, payload: &[u8]) -> Result<()> {
        self.sequence = self.sequence.wrapping_add(1);
        self.mcap.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: channel,
                sequence: self.sequence,
                log_time,
                publish_time: log_time,
            },
            payload,
        )?;
        Ok(())
    }

    /// Finish the file (summary, footer) and hand back the output and the summary written.
    pub fn finish(mut self) -> Result<(W, mcap::Summary)> {
        let summary = self.mcap.finish().context("finishing the MCAP file")?;
        Ok((self.mcap.into_inner(), summary))
    }
}

/// Message counts per schema name, from a finished file's summary.
pub fn counts_by_schema(summary: &mcap::Summary) -> BTreeMap<String, u64> {
    let mut counts = BTreeMap::new();
    if let Some(stats) = &summary.stats {
        for (channel_id, count) in &stats.channel_message_counts {
            let name = summary
                .channels
                .get(channel_id)
                .and_then(|c| c.schema.as_ref())
                .map_or_else(|| "(no schema)".to_string(), |s| s.name.clone());
            *counts.entry(name).or_insert(0) += count;
        }
    }
    counts
}
