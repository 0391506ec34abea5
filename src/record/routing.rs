//! Routing: the file's schema and channel definitions, and where each channel's messages go.
//!
//! A channel is routed once, at its first message, when its schema is known: by schema name to a
//! contract schema (never by topic name, so rigs with other topic names work unchanged), then by
//! the pair (schema encoding, message encoding) to a [`Decoder`] from [`decode::DECODERS`].
//! Definitions come from the records as they are read and from the summary section, so a damaged
//! chunk costs only its own messages, not the channels it was first to define.
//!
//! With a topic map, a channel whose topic one of the map's rules names is routed by the map
//! instead ([`decode::mapped`]), whatever its schema; every other channel is routed as above.

use super::channels::{ChannelStats, GapsInLogTimeOrder, Monotonic, Reading};
use super::decode::mapped::{ChannelSchema, MappedChannel};
use super::decode::{self, Decoder, SchemaKind};
use super::diagnostics::Reporter;
use super::schema;
use super::topic_map::TopicMap;
use super::wire::{ChannelRecord, SchemaRecord};
use super::DiagnosticKind;
use crate::model::{LogTime, SessionInfo};
use std::collections::HashMap;

struct SchemaEntry {
    name: String,
    encoding: String,
    /// The schema text, for the channel's decoder.
    data: Vec<u8>,
}

/// Where a channel's messages go.
pub(super) enum Route {
    /// A contract schema in an encoding that has a decoder.
    Contract {
        kind: SchemaKind,
        decoder: Box<dyn Decoder>,
    },
    /// A topic the map names, decoded by its rules.
    Mapped(Box<MappedChannel>),
    Ignored,
}

/// One channel: its route, what was read of it, and the streams whose log times must advance.
pub(super) struct ChannelState {
    schema_id: u16,
    /// Decided at the channel's first message, when its schema is known.
    pub(super) route: Option<Route>,
    pub(super) stats: ChannelStats,
    /// The gaps of `stats` when chunks are read in start-time order.
    gaps: GapsInLogTimeOrder,
    pub(super) stream: Monotonic,
    /// Audio channels: one stream per node.
    pub(super) participants: Vec<Monotonic>,
}

/// The schema and channel definitions of one file.
#[derive(Default)]
pub(super) struct Routing {
    schemas: HashMap<u16, SchemaEntry>,
    channels: ChannelTable,
}

/// The channels by id. Every message looks its channel up, so the lookup is an index into a
/// table of the ids defined (at most 2¹⁶ places of 4 bytes, grown only to the largest id a file
/// defines), where a search tree compared keys at every message.
#[derive(Default)]
struct ChannelTable {
    /// Channel id → its place in `states`, or `NONE`.
    places: Vec<u32>,
    states: Vec<ChannelState>,
}

impl ChannelTable {
    const NONE: u32 = u32::MAX;

    fn place(&self, id: u16) -> Option<usize> {
        match self.places.get(usize::from(id)) {
            Some(&place) if place != Self::NONE => Some(place as usize),
            _ => None,
        }
    }

    fn get(&self, id: u16) -> Option<&ChannelState> {
        self.place(id).map(|place| &self.states[place])
    }

    fn get_mut(&mut self, id: u16) -> Option<&mut ChannelState> {
        self.place(id).map(|place| &mut self.states[place])
    }

    /// Adds a channel whose id is not in the table.
    fn insert(&mut self, id: u16, state: ChannelState) {
        let index = usize::from(id);
        if self.places.len() <= index {
            self.places.resize(index + 1, Self::NONE);
        }
        // At most 2¹⁶ channels, so the place fits.
        self.places[index] = self.states.len() as u32;
        self.states.push(state);
    }

    /// The channels in id order.
    fn into_values(self) -> impl Iterator<Item = ChannelState> {
        let mut states = self.states;
        states.sort_by_key(|state| state.stats.channel_id);
        states.into_iter()
    }
}

impl Routing {
    /// Keeps a schema definition; a second, different definition of the same id is reported and
    /// the first kept.
    pub(super) fn define_schema(&mut self, record: SchemaRecord, report: &mut Reporter) {
        match self.schemas.get(&record.id) {
            None => {
                let entry = SchemaEntry {
                    name: record.name.to_owned(),
                    encoding: record.encoding.to_owned(),
                    data: record.data.to_vec(),
                };
                self.schemas.insert(record.id, entry);
            }
            Some(known) if known.name == record.name && known.encoding == record.encoding => {}
            Some(known) => {
                let detail = format!(
                    "schema id {} is defined as {:?} and again as {:?}; the first is kept",
                    record.id, known.name, record.name
                );
                report.emit(DiagnosticKind::CorruptRecord, None, None, detail);
            }
        }
    }

    /// Keeps a channel definition (with one timestamp stream per participant for audio); a
    /// second, different definition of the same id is reported and the first kept.
    pub(super) fn define_channel(
        &mut self,
        record: ChannelRecord,
        group_size: usize,
        report: &mut Reporter,
    ) {
        if let Some(known) = self.channels.get(record.id) {
            let same = known.schema_id == record.schema_id
                && known.stats.topic == record.topic
                && known.stats.message_encoding == record.message_encoding;
            if !same {
                let detail = format!(
                    "channel id {} is defined again differently (topic {:?}); the first \
                     definition is kept",
                    record.id, record.topic
                );
                report.emit(
                    DiagnosticKind::CorruptRecord,
                    Some(&known.stats.topic),
                    None,
                    detail,
                );
            }
            return;
        }
        let mut stats = ChannelStats::new(record.id, record.topic, record.message_encoding);
        stats.schema_name = self
            .schemas
            .get(&record.schema_id)
            .map(|schema| schema.name.clone());
        self.channels.insert(
            record.id,
            ChannelState {
                schema_id: record.schema_id,
                route: None,
                stats,
                gaps: GapsInLogTimeOrder::default(),
                stream: Monotonic::default(),
                participants: vec![Monotonic::default(); group_size],
            },
        );
    }

    /// The channel a message at `log_time`, read as `reading` says, was sent on, counted and
    /// routed (at its first message, through `map` when there is one); `None`, reported, when
    /// no channel record defines the id.
    pub(super) fn channel_of_message(
        &mut self,
        channel_id: u16,
        log_time: LogTime,
        reading: Reading,
        session: Option<&SessionInfo>,
        map: Option<&TopicMap>,
        report: &mut Reporter,
    ) -> Option<&mut ChannelState> {
        let Some(channel) = self.channels.get_mut(channel_id) else {
            let detail = format!(
                "a message on channel id {channel_id}, which no channel record defines, was \
                 skipped"
            );
            report.emit(DiagnosticKind::CorruptRecord, None, Some(log_time), detail);
            return None;
        };
        match reading {
            Reading::FileOrder => channel.stats.observe(log_time),
            Reading::Chunk { rank, start } => {
                channel
                    .gaps
                    .observe(&mut channel.stats, log_time, rank, start)
            }
        }
        if channel.route.is_none() {
            let route = decide_route(channel, &self.schemas, map, session, report, log_time);
            channel.route = Some(route);
        }
        Some(channel)
    }

    pub(super) fn channel(&self, channel_id: u16) -> Option<&ChannelState> {
        self.channels.get(channel_id)
    }

    /// A defined channel's place: a number below [`Self::channel_count`], the same for the whole
    /// replay.
    pub(super) fn place(&self, channel_id: u16) -> Option<usize> {
        self.channels.place(channel_id)
    }

    /// How many channels are defined.
    pub(super) fn channel_count(&self) -> usize {
        self.channels.states.len()
    }

    /// Whether any message was read on a contract schema.
    pub(super) fn has_contract_messages(&self) -> bool {
        (self.channels.states.iter())
            .any(|channel| channel.stats.contract && channel.stats.messages > 0)
    }

    /// What was read of each channel, in channel-id order.
    pub(super) fn into_stats(self) -> Vec<ChannelStats> {
        self.channels
            .into_values()
            .map(|mut channel| {
                channel.gaps.finish(&mut channel.stats);
                channel.stats
            })
            .collect()
    }
}

/// Decides, at a channel's first message, whether its messages are decoded.
fn decide_route(
    channel: &mut ChannelState,
    schemas: &HashMap<u16, SchemaEntry>,
    map: Option<&TopicMap>,
    session: Option<&SessionInfo>,
    report: &mut Reporter,
    log_time: LogTime,
) -> Route {
    let topic = channel.stats.topic.clone();
    let mut emit = |kind, detail| report.emit(kind, Some(&topic), Some(log_time), detail);
    if channel.schema_id == 0 {
        emit(
            DiagnosticKind::UnknownSchema,
            "the channel has no schema; its messages are ignored".into(),
        );
        return Route::Ignored;
    }
    let Some(schema) = schemas.get(&channel.schema_id) else {
        emit(
            DiagnosticKind::CorruptRecord,
            format!(
                "the channel refers to schema id {}, which no schema record defines; its \
                 messages were skipped",
                channel.schema_id
            ),
        );
        return Route::Ignored;
    };
    channel.stats.schema_name = Some(schema.name.clone());
    if let Some(map) = map {
        let channel_schema = ChannelSchema {
            name: &schema.name,
            encoding: &schema.encoding,
            data: &schema.data,
            message_encoding: &channel.stats.message_encoding,
        };
        let mapped = MappedChannel::build(map, &topic, channel_schema, session);
        match mapped {
            None => {}
            Some(Ok(mapped)) => {
                channel.stats.contract = true;
                return Route::Mapped(Box::new(mapped));
            }
            // The map was checked against the file's definitions before the replay; this is a
            // channel defined again differently, or one the check could not see.
            Some(Err(problem)) => {
                emit(
                    DiagnosticKind::WrongEncoding,
                    format!(
                        "the map's rules for this topic do not fit its schema {}: {problem}; its \
                         messages were skipped",
                        schema.name
                    ),
                );
                return Route::Ignored;
            }
        }
    }
    let Some(kind) = SchemaKind::from_name(&schema.name) else {
        if schema::looks_like_ours(&schema.name) {
            emit(
                DiagnosticKind::SuspiciousSchema,
                format!(
                    "schema {:?} is in the tgm. namespace but not part of the contract (a typo, \
                     or a newer contract?); its messages were skipped",
                    schema.name
                ),
            );
        } else {
            let unmapped = map.map_or(String::new(), |map| {
                format!(", and no rule of {} names its topic", map.name)
            });
            emit(
                DiagnosticKind::UnknownSchema,
                format!(
                    "schema {:?} is not part of the contract{unmapped}; its messages are ignored",
                    schema.name
                ),
            );
        }
        return Route::Ignored;
    };
    channel.stats.contract = true;
    let decoder = decode::decoder_for(
        kind,
        &schema.encoding,
        &channel.stats.message_encoding,
        &schema.data,
    );
    let Some(decoder) = decoder else {
        emit(
            DiagnosticKind::WrongEncoding,
            format!(
                "schema {} comes with schema encoding {:?} and message encoding {:?}; the \
                 reader decodes {}; its messages were skipped",
                schema.name,
                schema.encoding,
                channel.stats.message_encoding,
                decode::registered_encodings()
            ),
        );
        return Route::Ignored;
    };
    Route::Contract { kind, decoder }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(id: u16) -> ChannelState {
        ChannelState {
            schema_id: 1,
            route: None,
            stats: ChannelStats::new(id, &format!("/topic/{id}"), "json"),
            gaps: GapsInLogTimeOrder::default(),
            stream: Monotonic::default(),
            participants: Vec::new(),
        }
    }

    #[test]
    fn channels_are_found_by_id_whatever_order_they_were_defined_in() {
        let mut table = ChannelTable::default();
        for id in [7, u16::MAX, 0, 3] {
            table.insert(id, state(id));
        }
        for id in [7, u16::MAX, 0, 3] {
            assert_eq!(table.get(id).unwrap().stats.topic, format!("/topic/{id}"));
        }
        // Ids between and beyond the defined ones are none.
        for id in [1, 2, 4, 6, 8, 1000, u16::MAX - 1] {
            assert!(table.get(id).is_none(), "{id}");
        }
        table.get_mut(3).unwrap().stats.messages = 5;
        assert_eq!(table.get(3).unwrap().stats.messages, 5);
        let order: Vec<u16> = table.into_values().map(|s| s.stats.channel_id).collect();
        assert_eq!(order, [0, 3, 7, u16::MAX]);
    }
}
