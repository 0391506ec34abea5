//! Log-time ordering of the events a replay reads (in file order, or chunks by start time).
//!
//! MCAP allows messages (and whole chunks) in any log-time order, so events wait, ordered by
//! (log time, position in the file), until nothing still unread can come before them. That point,
//! the *watermark*, comes from the summary's chunk indexes when they exist (the earliest
//! `message_start_time` of the chunks not read yet: exact, and memory stays about one chunk).
//! Without them (a file still being written has none) it comes from the streams themselves: each
//! stream's log times increase (the reader checks it before an event gets here), so once every
//! live stream has passed a time, nothing unread can come before it. A stream is a channel, or on
//! an audio channel one participant's frames. A stream that falls silent (a robot that stops
//! acting for a while) would hold everything back, so a stream more than the idle timeout behind
//! the newest log time read is no longer waited for, and for the idle timeout after the first
//! event, streams not seen yet may still start: nothing goes before. Either way at most
//! [`MAX_BUFFERED_EVENTS`] wait; beyond that the oldest go.
//!
//! An event that arrives after a later one has already been passed on cannot be placed; it is
//! refused (the caller reports it) rather than passed on out of order. Ties keep file order, also
//! when chunks are read by start time: there positions are the chunk's place in file order, then
//! the message's place in the chunk, so a position read later may be smaller, and an event at the
//! next chunk's start time goes only if it comes before that chunk in the file
//! ([`Watermark::in_start_time_order`]).
//!
//! Most files are written nearly in log-time order, so waiting events are kept as a run in arrival
//! order (appending is O(1)) plus a min-heap for the few that arrive earlier than the run's end;
//! the next event out is the smaller of the two fronts.
//!
//! The common case waits for nothing: when the reader knows that the rest of the chunk being read
//! is in log-time order ([`Unread::after_chunk_in_order`]) and the chunk index shows that no later
//! chunk starts earlier, an event that finds nothing waiting goes straight on. That skips the
//! buffer for nearly every message of a well-written file (it was 9 % of `tgm convert`'s
//! instructions, BENCHMARKS.md).

use crate::model::{Event, EventKind, LogTime};
use std::cmp::{Ordering, Reverse};
use std::collections::{BinaryHeap, VecDeque};

/// Without a chunk index, in a batch: how long (ns of log time) a stream may fall behind the
/// newest message and still be waited for. Two minutes covers chunks of several MiB of contract
/// messages written by several writers (it was the fixed reorder window before streams were
/// tracked, and a stream is never held back longer than that).
pub const STREAM_IDLE_NS: u64 = 120_000_000_000;

/// The most events held back at once, whatever the file claims: about ten minutes of a group of
/// four (440 events/s), some 25 MB.
pub const MAX_BUFFERED_EVENTS: usize = 1 << 18;

/// Where the watermark comes from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Watermark {
    /// `(place, message_start_time)` of every indexed chunk, sorted by place (the chunk's file
    /// offset, or its rank in start-time order), with the minimum start time over each suffix
    /// precomputed.
    ChunkIndex {
        offsets: Vec<u64>,
        suffix_min: Vec<u64>,
        /// In start-time order, the position of each chunk's first message in file order, or
        /// `None` when chunks are read in file order (every unread message then comes after
        /// every waiting one).
        first_positions: Option<Vec<u64>>,
    },
    /// No index: each stream's latest log time.
    Streams(Streams),
}

/// The latest log time of each stream, for [`Watermark::Streams`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Streams {
    /// How far (ns of log time) a stream may be behind the newest message and still be live.
    idle: u64,
    /// Log time of the first event.
    first: Option<LogTime>,
    /// `((channel id, participant of an audio frame), latest log time)`: a handful of streams,
    /// so a list is quicker than a map.
    latest: Vec<((u16, Option<usize>), LogTime)>,
}

impl Watermark {
    /// The watermark of a file without a chunk index: streams are waited for until they are
    /// `idle` ns of log time behind the newest message.
    pub fn streams(idle: u64) -> Watermark {
        Watermark::Streams(Streams {
            idle,
            first: None,
            latest: Vec::new(),
        })
    }
}

impl Streams {
    fn observe(&mut self, channel: u16, event: &Event) {
        self.first.get_or_insert(event.log_time);
        let participant = match &event.kind {
            EventKind::Audio(frame) => Some(frame.participant),
            _ => None,
        };
        let key = (channel, participant);
        match self.latest.iter_mut().find(|(stream, _)| *stream == key) {
            Some((_, latest)) => *latest = (*latest).max(event.log_time),
            None => self.latest.push((key, event.log_time)),
        }
    }

    /// What may go once the newest log time read is `newest`: up to just after the slowest live
    /// stream's latest time (its next message comes later, and later in the file than anything
    /// waiting), nothing while streams not seen yet may still start.
    fn bound(&self, newest: Option<LogTime>) -> Bound {
        let (Some(first), Some(newest)) = (self.first, newest) else {
            return Bound::NOTHING;
        };
        if newest <= first.saturating_add(self.idle) {
            return Bound::NOTHING;
        }
        let slowest = self
            .latest
            .iter()
            .map(|&(_, latest)| latest)
            .filter(|latest| latest.saturating_add(self.idle) >= newest)
            .min()
            .unwrap_or(newest);
        Bound {
            up_to: slowest.saturating_add(1),
            at_up_to_before: None,
        }
    }
}

impl Watermark {
    /// Builds the chunk-index watermark from `(offset, message_start_time)` pairs in file order.
    pub fn from_chunks(chunks: impl IntoIterator<Item = (u64, u64)>) -> Watermark {
        let (offsets, starts): (Vec<u64>, Vec<u64>) = chunks.into_iter().unzip();
        Watermark::ChunkIndex {
            offsets,
            suffix_min: suffix_minimum(starts),
            first_positions: None,
        }
    }

    /// The watermark of chunks read in start-time order, from `(message_start_time, position of
    /// the chunk's first message)` in that order; chunk `rank` is at place `rank`. While chunk
    /// `rank` is unread, nothing unread comes before its start time, and at that time only
    /// events before its first message in file order may go (the chunks that start at the same
    /// time come later in the file, being sorted so).
    pub fn in_start_time_order(chunks: impl IntoIterator<Item = (u64, u64)>) -> Watermark {
        let (starts, first_positions): (Vec<u64>, Vec<u64>) = chunks.into_iter().unzip();
        Watermark::ChunkIndex {
            offsets: (0..starts.len() as u64).collect(),
            suffix_min: suffix_minimum(starts),
            first_positions: Some(first_positions),
        }
    }
}

/// The minimum of each suffix of `starts`.
fn suffix_minimum(mut starts: Vec<u64>) -> Vec<u64> {
    for i in (0..starts.len().saturating_sub(1)).rev() {
        starts[i] = starts[i].min(starts[i + 1]);
    }
    starts
}

/// What may still come after the event being pushed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Unread {
    /// File offset of the first record not read at all.
    from: u64,
    /// The rest of the chunk being read is in log-time order: nothing in it comes before the
    /// event being pushed.
    rest_of_chunk_in_order: bool,
}

impl Unread {
    /// Everything from file offset `from` on (inside a chunk: that chunk's offset).
    pub fn at(from: u64) -> Unread {
        Unread {
            from,
            rest_of_chunk_in_order: false,
        }
    }

    /// The rest of a chunk whose messages are in log-time order, then everything from
    /// `chunk_end` (the offset just past the chunk record) on.
    pub fn after_chunk_in_order(chunk_end: u64) -> Unread {
        Unread {
            from: chunk_end,
            rest_of_chunk_in_order: true,
        }
    }
}

/// Which events may be passed on: log times at most `up_to` (at `up_to` itself, only positions
/// before `at_up_to_before`, when set).
#[derive(Debug, Clone, Copy)]
struct Bound {
    up_to: LogTime,
    at_up_to_before: Option<u64>,
}

impl Bound {
    /// Lets nothing go.
    const NOTHING: Bound = Bound {
        up_to: 0,
        at_up_to_before: Some(0),
    };

    fn admits(self, log_time: LogTime, position: u64) -> bool {
        log_time < self.up_to
            || (log_time == self.up_to && self.at_up_to_before.is_none_or(|p| position < p))
    }

    /// Narrows the bound to what comes before an unread event at (`log_time`, `position`) or
    /// later ones.
    fn limit(&mut self, log_time: LogTime, position: u64) {
        if self.up_to == log_time {
            self.at_up_to_before = Some(self.at_up_to_before.map_or(position, |p| p.min(position)));
        } else if log_time < self.up_to {
            self.up_to = log_time;
            self.at_up_to_before = Some(position);
        }
    }
}

struct Pending {
    log_time: LogTime,
    position: u64,
    event: Event,
}

impl PartialEq for Pending {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}

impl Eq for Pending {}

impl PartialOrd for Pending {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Pending {
    fn cmp(&self, other: &Self) -> Ordering {
        (self.log_time, self.position).cmp(&(other.log_time, other.position))
    }
}

/// Where a replay's events go, in log-time order.
pub trait Sink {
    fn event(&mut self, event: Event);

    /// Every event before `now` has been passed on: the clock of a live replay. Only the stream
    /// watermark knows it (a chunk index is only read whole).
    fn clock(&mut self, _now: LogTime) {}
}

impl<F: FnMut(Event)> Sink for F {
    fn event(&mut self, event: Event) {
        self(event)
    }
}

/// An event that could not be placed: something later was already passed on.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("an event at log time {} after events up to {released_up_to} were passed on", event.log_time)]
pub struct TooLate {
    pub event: Event,
    /// Log time of the latest event already passed on.
    pub released_up_to: LogTime,
}

/// The reorder buffer.
pub struct Reorder {
    /// Events that arrived in order, oldest first.
    run: VecDeque<Pending>,
    /// Events that arrived earlier than the run's last one.
    stragglers: BinaryHeap<Reverse<Pending>>,
    watermark: Watermark,
    latest_read: Option<LogTime>,
    released_up_to: Option<LogTime>,
    capacity: usize,
    /// The last chunk-index lookup, `(unread_from, up_to, at_up_to_before)`: every message of a
    /// chunk asks the same question.
    last_lookup: Option<(u64, LogTime, Option<u64>)>,
    /// The latest clock handed to the sink.
    clock: Option<LogTime>,
}

impl Reorder {
    pub fn new(watermark: Watermark) -> Reorder {
        Self::with_capacity(watermark, MAX_BUFFERED_EVENTS)
    }

    fn with_capacity(watermark: Watermark, capacity: usize) -> Reorder {
        Reorder {
            run: VecDeque::new(),
            stragglers: BinaryHeap::new(),
            watermark,
            latest_read: None,
            released_up_to: None,
            capacity,
            last_lookup: None,
            clock: None,
        }
    }

    /// Adds an event read at `position` (its place in file order: unique, and increasing across
    /// calls while the file is read in file order) on channel `channel` and passes on whatever
    /// can no longer be preceded, given what is still `unread`.
    pub fn push(
        &mut self,
        event: Event,
        position: u64,
        unread: Unread,
        channel: u16,
        on_event: &mut impl Sink,
    ) -> Result<(), TooLate> {
        if let Some(released_up_to) = self.released_up_to {
            if event.log_time < released_up_to {
                return Err(TooLate {
                    event,
                    released_up_to,
                });
            }
        }
        self.latest_read = Some(
            self.latest_read
                .map_or(event.log_time, |t| t.max(event.log_time)),
        );
        if let Watermark::Streams(streams) = &mut self.watermark {
            streams.observe(channel, &event);
        }
        let mut bound = self.bound(unread.from);
        // What the rest of the chunk allows (below) never holds this event itself back.
        if self.is_empty() && bound.admits(event.log_time, position) {
            self.released_up_to = Some(event.log_time);
            on_event.event(event);
            self.tick(bound, on_event);
            return Ok(());
        }
        if unread.rest_of_chunk_in_order {
            // The rest of the chunk comes at or after this event, in log time and in the file.
            bound.limit(event.log_time, position.saturating_add(1));
        }
        let pending = Pending {
            log_time: event.log_time,
            position,
            event,
        };
        match self.run.back() {
            Some(last) if pending < *last => self.stragglers.push(Reverse(pending)),
            _ => self.run.push_back(pending),
        }
        self.release_to(bound, on_event);
        self.tick(bound, on_event);
        Ok(())
    }

    /// Passes on every event that nothing unread can precede, given that every record before
    /// file offset `unread_from` has been read completely.
    pub fn release(&mut self, unread_from: u64, on_event: &mut impl Sink) {
        let bound = self.bound(unread_from);
        self.release_to(bound, on_event);
    }

    /// With the stream watermark, tells the sink how far the log time is known to have come:
    /// everything before the bound has gone (events at it may still come, later in the file).
    fn tick(&mut self, bound: Bound, on_event: &mut impl Sink) {
        let (Watermark::Streams(_), up_to, None) =
            (&self.watermark, bound.up_to, bound.at_up_to_before)
        else {
            return;
        };
        if self.clock.is_none_or(|clock| clock < up_to) {
            self.clock = Some(up_to);
            on_event.clock(up_to);
        }
    }

    /// What may go while everything from place `unread_from` on is unread.
    fn bound(&mut self, unread_from: u64) -> Bound {
        match &self.watermark {
            // In file order an unread event has a larger position than any waiting one, so a
            // waiting event at the earliest unread log time still comes first: the bound is
            // inclusive. In start-time order only the positions before the next chunk's are.
            Watermark::ChunkIndex {
                offsets,
                suffix_min,
                first_positions,
            } => {
                let (up_to, at_up_to_before) = match self.last_lookup {
                    Some((from, up_to, at_up_to_before)) if from == unread_from => {
                        (up_to, at_up_to_before)
                    }
                    _ => {
                        let unread = offsets.partition_point(|&offset| offset < unread_from);
                        let up_to = suffix_min.get(unread).copied().unwrap_or(u64::MAX);
                        // In start-time order the next chunk is the earliest unread one, and
                        // the first in the file of those starting at its start time.
                        let at_up_to_before = first_positions
                            .as_ref()
                            .and_then(|firsts| firsts.get(unread).copied());
                        self.last_lookup = Some((unread_from, up_to, at_up_to_before));
                        (up_to, at_up_to_before)
                    }
                };
                Bound {
                    up_to,
                    at_up_to_before,
                }
            }
            Watermark::Streams(streams) => streams.bound(self.latest_read),
        }
    }

    fn release_to(&mut self, bound: Bound, on_event: &mut impl Sink) {
        while let Some((log_time, position)) = self.next_key() {
            if !bound.admits(log_time, position) && self.len() <= self.capacity {
                break;
            }
            self.pop(on_event);
        }
    }

    /// Passes on everything still waiting (end of the file).
    pub fn finish(&mut self, on_event: &mut impl Sink) {
        while !self.is_empty() {
            self.pop(on_event);
        }
    }

    fn run_first(&self) -> bool {
        match (self.run.front(), self.stragglers.peek()) {
            (Some(run), Some(Reverse(straggler))) => run < straggler,
            (run, _) => run.is_some(),
        }
    }

    /// `(log time, position)` of the next event out.
    fn next_key(&self) -> Option<(LogTime, u64)> {
        let next = if self.run_first() {
            self.run.front()
        } else {
            self.stragglers.peek().map(|Reverse(pending)| pending)
        };
        next.map(|pending| (pending.log_time, pending.position))
    }

    fn pop(&mut self, on_event: &mut impl Sink) {
        let next = if self.run_first() {
            self.run.pop_front()
        } else {
            self.stragglers.pop().map(|Reverse(pending)| pending)
        };
        if let Some(pending) = next {
            self.released_up_to = Some(pending.log_time);
            on_event.event(pending.event);
        }
    }

    /// How many events are waiting.
    pub fn len(&self) -> usize {
        self.run.len() + self.stragglers.len()
    }

    pub fn is_empty(&self) -> bool {
        self.run.is_empty() && self.stragglers.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{DecisionReason, EventKind};

    fn event(log_time: LogTime) -> Event {
        Event {
            log_time,
            kind: EventKind::DecisionPoint {
                reason: DecisionReason::RobotTurn,
            },
        }
    }

    /// Pushes `(log_time, unread_from)` in order; returns (released times, refused times).
    fn run(reorder: &mut Reorder, input: &[(LogTime, u64)]) -> (Vec<LogTime>, Vec<LogTime>) {
        let mut released = Vec::new();
        let mut refused = Vec::new();
        for (position, &(time, next_offset)) in input.iter().enumerate() {
            let mut sink = |e: Event| released.push(e.log_time);
            if let Err(too_late) = reorder.push(
                event(time),
                position as u64,
                Unread::at(next_offset),
                0,
                &mut sink,
            ) {
                refused.push(too_late.event.log_time);
            }
        }
        reorder.finish(&mut |e: Event| released.push(e.log_time));
        (released, refused)
    }

    /// Events and clock ticks, as a live replay's sink gets them.
    #[derive(Default)]
    struct Recorded {
        events: Vec<(u16, LogTime)>,
        clocks: Vec<LogTime>,
    }

    impl Sink for Recorded {
        fn event(&mut self, event: Event) {
            let channel = match event.kind {
                EventKind::Topic { index, .. } => index as u16,
                _ => u16::MAX,
            };
            self.events.push((channel, event.log_time));
        }

        fn clock(&mut self, now: LogTime) {
            self.clocks.push(now);
        }
    }

    /// Pushes `(channel, log_time)` in file order to a stream watermark with timeout `idle`; an
    /// event carries its channel (as a topic index) so the sink can tell them apart. Returns the
    /// sink and the refused `(channel, log_time)`s.
    fn run_streams(idle: u64, input: &[(u16, LogTime)]) -> (Recorded, Vec<(u16, LogTime)>) {
        let mut reorder = Reorder::new(Watermark::streams(idle));
        let mut sink = Recorded::default();
        let mut refused = Vec::new();
        for (position, &(channel, log_time)) in input.iter().enumerate() {
            let event = Event {
                log_time,
                kind: EventKind::Topic {
                    index: i64::from(channel),
                    question: String::new(),
                },
            };
            let pushed = reorder.push(event, position as u64, Unread::at(0), channel, &mut sink);
            if pushed.is_err() {
                refused.push((channel, log_time));
            }
            sink.events.push((0, 0));
        }
        (sink, refused)
    }

    /// The sink's events between pushes: `released[k]` is what push k let go.
    fn per_push(sink: &Recorded) -> Vec<Vec<(u16, LogTime)>> {
        sink.events
            .split(|&marker| marker == (0, 0))
            .map(<[_]>::to_vec)
            .collect()
    }

    #[test]
    fn an_event_goes_once_every_live_stream_has_passed_it() {
        // Idle timeout 10. Up to log time 10 (the first event's 0 plus 10) a stream not seen yet
        // could still start, so nothing goes. At 11 (channel 1) both streams are live (channel
        // 2 was last at 6, 6 + 10 ≥ 11): everything up to 6 + 1 goes. At 12 on channel 2 the
        // slowest is channel 1 at 11: up to 12 goes, 12 included (channel 1's next message is
        // later than 11, and later in the file). Channel 2 then steps back to 9, behind what
        // went: refused.
        let (sink, refused) = run_streams(
            10,
            &[
                (1, 0),
                (2, 0),
                (1, 5),
                (2, 6),
                (1, 11),
                (2, 12),
                (1, 12),
                (2, 9),
            ],
        );
        let steps = per_push(&sink);
        assert!(steps[..4].iter().all(Vec::is_empty));
        assert_eq!(steps[4], [(1, 0), (2, 0), (1, 5), (2, 6)]);
        assert_eq!(steps[5], [(1, 11), (2, 12)]);
        assert_eq!(steps[6], [(1, 12)]);
        assert_eq!(refused, [(2, 9)]);
        // The clock: everything before 7, then 12, then 13 has gone.
        assert_eq!(sink.clocks, [7, 12, 13]);
    }

    #[test]
    fn a_stream_that_falls_silent_is_waited_for_only_until_the_idle_timeout() {
        // Channel 2 is last heard at 1. At 11 it is still live (1 + 10 ≥ 11): only up to 2 goes.
        // At 12 it is idle: channel 1 alone decides, everything goes. When channel 2 comes back
        // at 8, behind what went, it is refused; at 20 it is a stream again and waits for
        // channel 1 (at 12, live until 22), which lets it go at 23.
        let (sink, refused) = run_streams(
            10,
            &[
                (1, 0),
                (2, 1),
                (1, 5),
                (1, 11),
                (1, 12),
                (2, 8),
                (2, 20),
                (1, 23),
            ],
        );
        let steps = per_push(&sink);
        assert_eq!(steps[3], [(1, 0), (2, 1)]);
        assert_eq!(steps[4], [(1, 5), (1, 11), (1, 12)]);
        assert_eq!(refused, [(2, 8)]);
        assert!(steps[6].is_empty());
        assert_eq!(steps[7], [(2, 20)]);
    }

    #[test]
    fn each_participant_of_an_audio_channel_is_a_stream() {
        // One audio channel carries p0 and p1 (each in log-time order, not the channel as a
        // whole); a gaze channel is heard once, at 0. Idle timeout 100.
        let audio = |log_time, participant| Event {
            log_time,
            kind: EventKind::Audio(crate::model::AudioFrame {
                participant,
                energy: -30.0,
                pitch: None,
                speaking: false,
            }),
        };
        let gaze = Event {
            log_time: 0,
            kind: EventKind::RobotGaze { target: None },
        };
        let input = [
            (2, gaze),
            (1, audio(200, 0)),
            (1, audio(200, 1)),
            (1, audio(220, 0)),
            (1, audio(220, 1)),
        ];
        let mut reorder = Reorder::new(Watermark::streams(100));
        let mut released: Vec<Vec<LogTime>> = Vec::new();
        for (position, (channel, event)) in input.into_iter().enumerate() {
            let mut now = Vec::new();
            reorder
                .push(
                    event,
                    position as u64,
                    Unread::at(0),
                    channel,
                    &mut |e: Event| now.push(e.log_time),
                )
                .expect("in order");
            released.push(now);
        }
        // At 200 the start-up wait is over and the gaze stream idle: up to 200 goes. p0 at 220
        // must wait for p1, still at 200; p1 at 220 lets both go.
        assert_eq!(
            released,
            [vec![], vec![0, 200], vec![200], vec![], vec![220, 220]]
        );
    }

    #[test]
    fn the_chunk_index_orders_chunks_written_out_of_order() {
        // Chunk A at offset 100 holds 50..60, chunk B at offset 200 holds 10..20.
        let watermark = Watermark::from_chunks([(100, 50), (200, 10)]);
        let mut reorder = Reorder::new(watermark);
        let (released, refused) = run(
            &mut reorder,
            // While A and then B are read, nothing may go: B starts at 10.
            &[(50, 100), (55, 100), (60, 100), (10, 200), (20, 200)],
        );
        assert_eq!(released, [10, 20, 50, 55, 60]);
        assert!(refused.is_empty());
    }

    #[test]
    fn the_chunk_index_releases_as_soon_as_no_unread_chunk_can_precede() {
        let watermark = Watermark::from_chunks([(100, 0), (200, 10), (300, 20)]);
        let mut reorder = Reorder::new(watermark);
        let mut released = Vec::new();
        for (position, (time, chunk)) in [(0, 100), (9, 100), (10, 200), (19, 200)]
            .into_iter()
            .enumerate()
        {
            reorder
                .push(
                    event(time),
                    position as u64,
                    Unread::at(chunk),
                    0,
                    &mut |e: Event| released.push(e.log_time),
                )
                .expect("in order");
            if time == 9 {
                // Chunk 100 done: only chunks starting at 10 and 20 are unread.
                reorder.release(200, &mut |e: Event| released.push(e.log_time));
                assert_eq!(released, [0, 9]);
            }
        }
        // Chunk 200 done: the last chunk starts at 20.
        reorder.release(300, &mut |e: Event| released.push(e.log_time));
        assert_eq!(released, [0, 9, 10, 19]);
        assert!(reorder.is_empty());
    }

    /// Pushes `(log_time, chunk end)` as messages of chunks known to be in log-time order;
    /// returns the released times and the most events that waited at once.
    fn run_in_order_chunks(
        reorder: &mut Reorder,
        input: &[(LogTime, u64)],
    ) -> (Vec<LogTime>, usize) {
        let mut released = Vec::new();
        let mut most_waiting = 0;
        let mut chunk_end = None;
        for (position, &(time, end)) in input.iter().enumerate() {
            if chunk_end.is_some_and(|previous| previous != end) {
                reorder.release(chunk_end.unwrap(), &mut |e: Event| {
                    released.push(e.log_time)
                });
            }
            chunk_end = Some(end);
            let unread = Unread::after_chunk_in_order(end);
            reorder
                .push(event(time), position as u64, unread, 0, &mut |e: Event| {
                    released.push(e.log_time)
                })
                .expect("in order");
            most_waiting = most_waiting.max(reorder.len());
        }
        reorder.finish(&mut |e: Event| released.push(e.log_time));
        (released, most_waiting)
    }

    #[test]
    fn chunks_in_order_pass_straight_through() {
        // Chunks at 100, 200, 300 (ending at 200, 300, 400) starting at 0, 10 and 10: the second
        // chunk ends on the third's start time, a tie kept in file order.
        let watermark = Watermark::from_chunks([(100, 0), (200, 10), (300, 10)]);
        let mut reorder = Reorder::new(watermark);
        let input = [
            (0, 200),
            (4, 200),
            (9, 200),
            (10, 300),
            (10, 300),
            (10, 400),
            (12, 400),
        ];
        let (released, most_waiting) = run_in_order_chunks(&mut reorder, &input);
        assert_eq!(released, [0, 4, 9, 10, 10, 10, 12]);
        assert_eq!(most_waiting, 0, "nothing had to wait");
    }

    #[test]
    fn a_chunk_in_order_still_waits_for_a_later_chunk_that_starts_earlier() {
        // Chunk A at offset 100 holds 50..60 in order, chunk B at offset 200 holds 10..20.
        let watermark = Watermark::from_chunks([(100, 50), (200, 10)]);
        let mut reorder = Reorder::new(watermark);
        let input = [(50, 200), (55, 200), (60, 200), (10, 300), (20, 300)];
        let (released, most_waiting) = run_in_order_chunks(&mut reorder, &input);
        assert_eq!(released, [10, 20, 50, 55, 60]);
        assert_eq!(
            most_waiting, 3,
            "A's three events wait for B; B's go at once"
        );
    }

    #[test]
    fn events_left_waiting_by_an_earlier_chunk_merge_with_a_chunk_in_order() {
        // Chunk A (offset 100, start 5) holds 5, 8, 7: not in order, so 8 and 7 wait. When A
        // ends, B (offset 200) starts at 7: A's 7 goes (a tie, but earlier in the file), 8
        // waits. B is in order: its 7 goes before A's 8, its 9 after.
        let watermark = Watermark::from_chunks([(100, 5), (200, 7)]);
        let mut reorder = Reorder::new(watermark);
        let mut released = Vec::new();
        let mut sink = |e: Event| released.push(e.log_time);
        for (position, time) in [5, 8, 7].into_iter().enumerate() {
            reorder
                .push(event(time), position as u64, Unread::at(100), 0, &mut sink)
                .expect("in order");
        }
        reorder.release(200, &mut sink);
        for (position, time) in [(3, 7), (4, 9)] {
            let unread = Unread::after_chunk_in_order(300);
            reorder
                .push(event(time), position, unread, 0, &mut sink)
                .expect("in order");
        }
        reorder.finish(&mut sink);
        assert_eq!(released, [5, 7, 7, 8, 9]);
    }

    #[test]
    fn ties_keep_file_order() {
        let mut reorder = Reorder::new(Watermark::streams(100));
        let mut released = Vec::new();
        let kinds = [
            EventKind::Topic {
                index: 1,
                question: "first".into(),
            },
            EventKind::Topic {
                index: 2,
                question: "second".into(),
            },
        ];
        for (position, kind) in kinds.into_iter().enumerate() {
            let event = Event { log_time: 7, kind };
            reorder
                .push(event, position as u64, Unread::at(0), 0, &mut |e: Event| {
                    released.push(e)
                })
                .expect("in order");
        }
        reorder.finish(&mut |e: Event| released.push(e));
        let indexes: Vec<i64> = released
            .iter()
            .map(|e| match e.kind {
                EventKind::Topic { index, .. } => index,
                _ => -1,
            })
            .collect();
        assert_eq!(indexes, [1, 2]);
    }

    #[test]
    fn stragglers_merge_with_the_run_in_log_time_then_file_order() {
        let mut reorder = Reorder::new(Watermark::streams(u64::MAX));
        let mut released = Vec::new();
        // (log time, question) in file order; 3, 2 and the second 5 arrive late.
        let input = [
            (1, "a"),
            (5, "b"),
            (3, "c"),
            (7, "d"),
            (5, "e"),
            (2, "f"),
            (8, "g"),
        ];
        for (position, (log_time, question)) in input.into_iter().enumerate() {
            let event = Event {
                log_time,
                kind: EventKind::Topic {
                    index: 1,
                    question: question.into(),
                },
            };
            reorder
                .push(event, position as u64, Unread::at(0), 0, &mut |e: Event| {
                    released.push(e)
                })
                .expect("nothing released yet");
        }
        assert_eq!(reorder.len(), 7);
        reorder.finish(&mut |e: Event| released.push(e));
        let order: Vec<(LogTime, String)> = released
            .into_iter()
            .map(|e| match e.kind {
                EventKind::Topic { question, .. } => (e.log_time, question),
                _ => (e.log_time, String::new()),
            })
            .collect();
        let expected = [
            (1, "a"),
            (2, "f"),
            (3, "c"),
            (5, "b"),
            (5, "e"),
            (7, "d"),
            (8, "g"),
        ];
        assert_eq!(order, expected.map(|(t, q)| (t, q.to_owned())).to_vec());
    }

    #[test]
    fn an_equal_log_time_after_release_is_still_placed() {
        let mut reorder = Reorder::new(Watermark::streams(0));
        let (released, refused) = run(&mut reorder, &[(5, 0), (6, 0), (6, 0)]);
        assert_eq!(released, [5, 6, 6]);
        assert!(refused.is_empty());
    }

    #[test]
    fn the_capacity_bounds_memory_and_later_stragglers_are_refused() {
        let mut reorder = Reorder::with_capacity(Watermark::streams(u64::MAX), 2);
        let (released, refused) = run(&mut reorder, &[(10, 0), (20, 0), (30, 0), (5, 0)]);
        assert_eq!(released, [10, 20, 30]);
        assert_eq!(refused, [5]);
    }

    proptest::proptest! {
        /// With a truthful chunk index, whatever the chunks hold and whichever of them are in
        /// order, events come out in (log time, file position) order and none is refused.
        #[test]
        fn a_truthful_chunk_index_always_gives_log_time_order(
            chunks in proptest::collection::vec(
                (proptest::collection::vec(0u64..50, 1..12), proptest::bool::ANY, 0u64..40),
                1..6,
            )
        ) {
            // Each chunk: times offset by a shift (so chunks overlap or not), sorted or as drawn.
            let chunks: Vec<Vec<u64>> = chunks
                .into_iter()
                .map(|(mut times, sort, shift)| {
                    if sort {
                        times.sort_unstable();
                    }
                    times.into_iter().map(|t| t + shift).collect()
                })
                .collect();
            let offset = |index: usize| 100 * (index as u64 + 1);
            let watermark = Watermark::from_chunks(
                chunks
                    .iter()
                    .enumerate()
                    .map(|(index, times)| (offset(index), *times.iter().min().unwrap())),
            );
            let mut reorder = Reorder::new(watermark);
            let mut released = Vec::new();
            let mut expected = Vec::new();
            let mut position = 0u64;
            for (index, times) in chunks.iter().enumerate() {
                let end = offset(index) + 50;
                let in_order = times.windows(2).all(|pair| pair[0] <= pair[1]);
                let unread = if in_order {
                    Unread::after_chunk_in_order(end)
                } else {
                    Unread::at(offset(index))
                };
                for &time in times {
                    position += 1;
                    expected.push((time, position));
                    let event = Event {
                        log_time: time,
                        kind: EventKind::Topic { index: position as i64, question: String::new() },
                    };
                    let pushed = reorder.push(event, position, unread, 0, &mut |e: Event| released.push(e));
                    proptest::prop_assert!(pushed.is_ok());
                }
                reorder.release(end, &mut |e: Event| released.push(e));
            }
            reorder.finish(&mut |e: Event| released.push(e));
            expected.sort_unstable();
            let got: Vec<(u64, u64)> = released
                .iter()
                .map(|e| match e.kind {
                    EventKind::Topic { index, .. } => (e.log_time, index as u64),
                    _ => (e.log_time, 0),
                })
                .collect();
            proptest::prop_assert_eq!(got, expected);
        }

        /// Chunks read in start-time order, with ranks as places and positions in file order
        /// (as the reader reads chunks written out of log-time order): events come out in (log
        /// time, file position) order, and while chunk k is read no more events wait than the
        /// chunks so far that reach its start time hold, overlapping or not.
        #[test]
        fn in_start_time_order_only_overlapping_chunks_wait(
            chunks in proptest::collection::vec(
                (proptest::collection::vec(0u64..50, 1..12), proptest::bool::ANY, 0u64..200),
                1..8,
            )
        ) {
            // In file order: (times, in log-time order, position of the chunk's first message).
            let chunks: Vec<(Vec<u64>, bool, u64)> = (0u64..)
                .zip(chunks)
                .map(|(place, (mut times, sort, shift))| {
                    if sort {
                        times.sort_unstable();
                    }
                    let in_order = times.windows(2).all(|pair| pair[0] <= pair[1]);
                    (times.into_iter().map(|t| t + shift).collect(), in_order, place << 32)
                })
                .collect();
            let start = |times: &Vec<u64>| *times.iter().min().unwrap();
            let end = |times: &Vec<u64>| *times.iter().max().unwrap();
            let mut reading = chunks.clone();
            // Ties in file order, which the first positions are.
            reading.sort_by_key(|(times, _, first)| (start(times), *first));
            let watermark = Watermark::in_start_time_order(
                reading.iter().map(|(times, _, first)| (start(times), first + 1)),
            );
            let mut reorder = Reorder::new(watermark);
            let mut released = Vec::new();
            let tagged = |time: u64, position: u64| Event {
                log_time: time,
                kind: EventKind::Topic { index: position as i64, question: String::new() },
            };
            let key = |e: Event| match e.kind {
                EventKind::Topic { index, .. } => (e.log_time, index as u64),
                _ => unreachable!("only topics are pushed"),
            };
            for (rank, (times, in_order, first)) in (0u64..).zip(&reading) {
                let reaching: usize = reading[..=rank as usize]
                    .iter()
                    .filter(|(earlier, _, _)| end(earlier) >= start(times))
                    .map(|(earlier, _, _)| earlier.len())
                    .sum();
                let unread = if *in_order {
                    Unread::after_chunk_in_order(rank + 1)
                } else {
                    Unread::at(rank)
                };
                for (position, &time) in (first + 1..).zip(times) {
                    let pushed = reorder.push(tagged(time, position), position, unread, 0, &mut |e: Event| {
                        released.push(key(e))
                    });
                    proptest::prop_assert!(pushed.is_ok());
                    proptest::prop_assert!(
                        reorder.len() <= reaching,
                        "{} events wait while chunk {rank} is read; {reaching} reach its start",
                        reorder.len()
                    );
                }
                reorder.release(rank + 1, &mut |e: Event| released.push(key(e)));
            }
            reorder.finish(&mut |e: Event| released.push(key(e)));
            let mut expected: Vec<(u64, u64)> = chunks
                .iter()
                .flat_map(|(times, _, first)| (first + 1..).zip(times).map(|(p, &t)| (t, p)))
                .collect();
            expected.sort_unstable();
            proptest::prop_assert_eq!(released, expected);
        }
    }
}
