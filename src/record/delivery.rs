//! Delivery: each message record, in file order, to its channel's route ([`super::routing`]),
//! the timestamp checks of its stream, its decoder ([`super::decode`]) and the reorder buffer
//! ([`super::order`]) that passes the events on in log-time order.

use super::decode::SchemaKind;
use super::diagnostics::Reporter;
use super::order::{Reorder, Unread, Watermark};
use super::routing::{Route, Routing};
use super::wire::MessageRecord;
use super::DiagnosticKind;
use crate::model::{Event, EventKind, LogTime, SessionInfo};

/// Where the messages of one replay go.
pub(super) struct Delivery<'a> {
    pub(super) session: Option<&'a SessionInfo>,
    pub(super) routing: Routing,
    reorder: Reorder,
    /// Message records read so far, in file order.
    pub(super) messages_read: u64,
    /// Log time of the latest message read, in file order (for the truncation report).
    pub(super) last_message_time: Option<LogTime>,
    /// `tgm.Topic` messages passed on so far: the number of the next topic is one more.
    topics: i64,
}

impl<'a> Delivery<'a> {
    pub(super) fn new(session: Option<&'a SessionInfo>, watermark: Watermark) -> Delivery<'a> {
        Delivery {
            session,
            routing: Routing::default(),
            reorder: Reorder::new(watermark),
            messages_read: 0,
            last_message_time: None,
            topics: 0,
        }
    }

    /// Passes on the events that wait for nothing read before `place`.
    pub(super) fn release(&mut self, place: u64, on_event: &mut impl FnMut(Event)) {
        self.reorder.release(place, on_event);
    }

    /// Passes on every event that still waits.
    pub(super) fn finish(&mut self, on_event: &mut impl FnMut(Event)) {
        self.reorder.finish(on_event);
    }

    /// One message record; what goes wrong is reported and costs this message only.
    pub(super) fn message(
        &mut self,
        record: MessageRecord,
        unread: Unread,
        report: &mut Reporter,
        on_event: &mut impl FnMut(Event),
    ) {
        self.messages_read += 1;
        let position = self.messages_read;
        let log_time = record.log_time;
        self.last_message_time = Some(log_time);
        let Some(channel) = self
            .routing
            .channel_of_message(record.channel_id, log_time, report)
        else {
            return;
        };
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
                (channel.stream.step(log_time)).check(format_args!("this channel"))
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
            if let Err((diagnostic, detail)) = stream.step(log_time).check(stream_name) {
                skip(report, diagnostic, detail);
                return;
            }
            stream.accept(log_time);
        } else {
            channel.stream.accept(log_time);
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
        match self.reorder.push(event, position, unread, on_event) {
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
