//! Delivery: each message record, in reading order, to its channel's route
//! ([`super::routing`]), the timestamp checks of its stream, its decoder ([`super::decode`]) and
//! the reorder buffer ([`super::order`]) that passes the events on in log-time order.

use super::channels::Reading;
use super::decode::mapped::MapState;
use super::decode::SchemaKind;
use super::diagnostics::Reporter;
use super::order::{Reorder, Sink, Unread, Watermark};
use super::raw_audio::{RawAudioStage, WithAudio};
use super::routing::{ChannelState, Route, Routing};
use super::topic_map::TopicMap;
use super::wire::MessageRecord;
use super::DiagnosticKind;
use crate::model::{Event, EventKind, LogTime, SessionInfo};
use std::path::Path;
use std::sync::Arc;

/// Where the messages of one replay go.
pub(super) struct Delivery<'a> {
    pub(super) session: Option<&'a SessionInfo>,
    pub(super) routing: Routing,
    reorder: Reorder,
    /// Where the messages now being read are (file order, or a chunk of the start-time order).
    reading: Reading,
    /// The reorder buffer's position of the latest message: its place in file order.
    position: u64,
    /// Message records read so far, in reading order.
    pub(super) messages_read: u64,
    /// Log time of the latest message read, in reading order (for the truncation report).
    pub(super) last_message_time: Option<LogTime>,
    /// `tgm.Topic` messages passed on so far: the number of the next topic is one more.
    topics: i64,
    /// What the topic map's rules share across channels.
    map_state: MapState,
    /// The map's raw audio, when it has an `[audio]` table.
    pub(super) audio: Option<RawAudioStage>,
    /// The topic map, when the recording is read through one.
    pub(super) map: Option<Arc<TopicMap>>,
}

impl<'a> Delivery<'a> {
    pub(super) fn new(
        path: &Path,
        session: Option<&'a SessionInfo>,
        map: Option<Arc<TopicMap>>,
        watermark: Watermark,
    ) -> Delivery<'a> {
        let audio = match (&map, session) {
            (Some(map), Some(session)) => map.audio.as_ref().map(|audio| {
                let pattern = (map.rules.iter())
                    .find(|rule| rule.signal == super::topic_map::Signal::Audio)
                    .map(|rule| rule.topic.text.clone())
                    .unwrap_or_default();
                RawAudioStage::new(path, audio, session, |id| {
                    pattern.replace("{participant}", id)
                })
            }),
            _ => None,
        };
        Delivery {
            audio,
            session,
            routing: Routing::default(),
            map,
            reorder: Reorder::new(watermark),
            reading: Reading::FileOrder,
            position: 0,
            messages_read: 0,
            last_message_time: None,
            topics: 0,
            map_state: MapState::default(),
        }
    }

    /// The messages that follow are chunk `reading` of the start-time order, whose first message
    /// is at position `position_before + 1` in file order.
    pub(super) fn enter_chunk(&mut self, reading: Reading, position_before: u64) {
        self.reading = reading;
        self.position = position_before;
    }

    /// Passes on the events that wait for nothing read before `place`.
    pub(super) fn release(&mut self, place: u64, on_event: &mut impl Sink) {
        let mut sink = WithAudio {
            audio: self.audio.as_mut(),
            sink: on_event,
        };
        self.reorder.release(place, &mut sink);
    }

    /// Passes on every event that still waits.
    pub(super) fn finish(&mut self, on_event: &mut impl Sink) {
        let mut sink = WithAudio {
            audio: self.audio.as_mut(),
            sink: on_event,
        };
        self.reorder.finish(&mut sink);
        if let Some(audio) = &mut self.audio {
            audio.finish(on_event);
        }
    }

    /// One message record; what goes wrong is reported and costs this message only.
    pub(super) fn message(
        &mut self,
        record: MessageRecord,
        unread: Unread,
        report: &mut Reporter,
        on_event: &mut impl Sink,
    ) {
        self.messages_read += 1;
        self.position = self.position.saturating_add(1);
        let position = self.position;
        let log_time = record.log_time;
        self.last_message_time = Some(log_time);
        let reading = self.reading;
        let Some(channel) = self.routing.channel_of_message(
            record.channel_id,
            log_time,
            reading,
            self.session,
            self.map.as_deref(),
            report,
        ) else {
            return;
        };
        if let (Some(Route::Mapped(_)), Some(session), Some(map)) =
            (&channel.route, self.session, self.map.as_deref())
        {
            deliver_mapped(
                channel,
                &record,
                session,
                map,
                &mut self.map_state,
                &mut self.topics,
                (position, unread, reading),
                (&mut self.reorder, &mut self.audio),
                report,
                on_event,
            );
            return;
        }
        let (Some(Route::Contract { kind, decoder }), Some(session)) =
            (&mut channel.route, self.session)
        else {
            return;
        };
        let topic = channel.stats.topic.as_str();
        let skip = |report: &mut Reporter, kind: DiagnosticKind, detail: String| {
            report.emit(kind, Some(topic), Some(log_time), detail);
        };
        if *kind != SchemaKind::AudioFeatures {
            if let Err((diagnostic, detail)) =
                (channel.stream.step(log_time, reading)).check(format_args!("this channel"))
            {
                skip(report, diagnostic, detail);
                return;
            }
        }
        let mut decoded = match decoder.decode(record.data, session) {
            Ok(decoded) => decoded,
            Err(error) => {
                let (diagnostic, detail) = error.diagnostic(session);
                skip(report, diagnostic, detail);
                return;
            }
        };
        if let EventKind::Audio(frame) = &decoded.kind {
            let Some(stream) = channel.participants.get_mut(frame.participant) else {
                return;
            };
            let participant = session
                .participants
                .get(frame.participant)
                .map_or("?", String::as_str);
            let stream_name = format_args!("participant {participant} on this channel");
            if let Err((diagnostic, detail)) = stream.step(log_time, reading).check(stream_name) {
                skip(report, diagnostic, detail);
                return;
            }
            stream.accept(log_time, reading);
        } else {
            channel.stream.accept(log_time, reading);
        }
        if let EventKind::Topic { index, .. } = &mut decoded.kind {
            self.topics += 1;
            if let Some(claimed) = decoded.claimed_topic_index.filter(|&c| c != self.topics) {
                decoded.unused_field_problems.push(format!(
                    "index {claimed}, but this is tgm.Topic message {} of the session (the \
                     pipeline counts topic messages)",
                    self.topics
                ));
            }
            *index = self.topics;
        }
        for problem in &decoded.unused_field_problems {
            skip(
                report,
                DiagnosticKind::InformationalField,
                format!("{problem}; a field the pipeline does not use, the message is used"),
            );
        }
        for participant in &decoded.unknown_heads {
            skip(
                report,
                DiagnosticKind::UnknownParticipant,
                format!(
                    "head of {participant:?}, who is not in the roster ({}), dropped from the \
                     tracker frame",
                    session.participants.join(", ")
                ),
            );
        }
        let event = Event {
            log_time,
            kind: decoded.kind,
        };
        let mut sink = WithAudio {
            audio: self.audio.as_mut(),
            sink: on_event,
        };
        match self
            .reorder
            .push(event, position, unread, record.channel_id, &mut sink)
        {
            Ok(()) => channel.stats.used += 1,
            Err(too_late) => skip(
                report,
                DiagnosticKind::OutOfOrder,
                format!(
                    "the message came after events up to log time {} had been passed on \
                     (chunks too far out of log-time order to reorder); skipped",
                    too_late.released_up_to
                ),
            ),
        }
    }
}

/// One message of a channel the topic map routes: the map's rules (with the timestamp checks of
/// each rule's stream), then each event it makes to the reorder buffer (topics numbered as they
/// come).
#[allow(clippy::too_many_arguments)]
fn deliver_mapped(
    channel: &mut ChannelState,
    record: &MessageRecord,
    session: &SessionInfo,
    map: &TopicMap,
    state: &mut MapState,
    topics: &mut i64,
    (position, unread, reading): (u64, Unread, Reading),
    (reorder, audio): (&mut Reorder, &mut Option<RawAudioStage>),
    report: &mut Reporter,
    on_event: &mut impl Sink,
) {
    let log_time = record.log_time;
    let Some(Route::Mapped(mapped)) = &mut channel.route else {
        return;
    };
    let topic = channel.stats.topic.as_str();
    let skip = |report: &mut Reporter, kind: DiagnosticKind, detail: String| {
        report.emit(kind, Some(topic), Some(log_time), detail);
    };
    let mapped = match mapped.decode(record.data, log_time, reading, session, map, state) {
        Ok(mapped) => mapped,
        Err((diagnostic, detail)) => {
            skip(report, diagnostic, detail);
            return;
        }
    };
    for (kind, detail) in mapped.dropped.drain(..) {
        skip(report, kind, detail);
    }
    // A message is used when a rule took it and none of its events came too late.
    let mut used = mapped.used;
    for (time, mut kind) in mapped.events.drain(..) {
        if let EventKind::Topic { index, .. } = &mut kind {
            *topics += 1;
            *index = *topics;
        }
        let event = Event {
            log_time: time.unwrap_or(log_time),
            kind,
        };
        let mut sink = WithAudio {
            audio: audio.as_mut(),
            sink: on_event,
        };
        if let Err(too_late) = reorder.push(event, position, unread, record.channel_id, &mut sink) {
            used = false;
            skip(
                report,
                DiagnosticKind::OutOfOrder,
                format!(
                    "the message's time came after events up to log time {} had been passed on \
                     (a stamp too far behind the log time, or chunks too far out of order); \
                     skipped",
                    too_late.released_up_to
                ),
            );
        }
    }
    if let Some(audio) = audio {
        for info in mapped.info.drain(..) {
            audio.info(info, topic, log_time);
        }
        for samples in mapped.audio.drain(..) {
            audio.samples(samples, topic, log_time, on_event);
        }
    }
    if used {
        channel.stats.used += 1;
    }
}
