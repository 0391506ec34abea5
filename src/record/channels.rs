//! Per-channel facts (what `tgm inspect` shows) and the per-channel log-time checks.

use super::DiagnosticKind;
use crate::model::LogTime;
use serde::Serialize;

/// The largest step forward in log time between consecutive messages of a channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Gap {
    pub length_ns: u64,
    /// Log time of the message the gap starts at.
    pub after_log_time: LogTime,
}

/// Facts about one channel of a recording.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ChannelStats {
    pub channel_id: u16,
    pub topic: String,
    /// `None` when the channel has no schema.
    pub schema_name: Option<String>,
    pub message_encoding: String,
    /// Whether the schema is one of section 1's (so the messages are decoded).
    pub contract: bool,
    /// Messages read on this channel.
    pub messages: u64,
    /// Messages passed on as events.
    pub used: u64,
    pub first_log_time: Option<LogTime>,
    pub last_log_time: Option<LogTime>,
    /// Over messages in file order; steps backwards in log time are not gaps.
    pub largest_gap: Option<Gap>,
}

impl ChannelStats {
    pub fn new(channel_id: u16, topic: &str, message_encoding: &str) -> ChannelStats {
        ChannelStats {
            channel_id,
            topic: topic.to_owned(),
            schema_name: None,
            message_encoding: message_encoding.to_owned(),
            contract: false,
            messages: 0,
            used: 0,
            first_log_time: None,
            last_log_time: None,
            largest_gap: None,
        }
    }

    /// Counts one message read at `log_time`, in file order (the gap from the latest before it).
    pub fn observe(&mut self, log_time: LogTime) {
        if let Some(latest) = self.last_log_time {
            self.widen_gap(latest, log_time);
        }
        self.count(log_time);
    }

    /// Counts one message read at `log_time` without its gap (see [`GapsInLogTimeOrder`]).
    fn count(&mut self, log_time: LogTime) {
        self.messages += 1;
        self.first_log_time = Some(self.first_log_time.map_or(log_time, |t| t.min(log_time)));
        self.last_log_time = Some(self.last_log_time.map_or(log_time, |t| t.max(log_time)));
    }

    /// The step from `previous` to `log_time` as a gap, if it is forward and the largest yet.
    fn widen_gap(&mut self, previous: LogTime, log_time: LogTime) {
        if log_time > previous {
            let length_ns = log_time - previous;
            if self.largest_gap.is_none_or(|gap| length_ns > gap.length_ns) {
                self.largest_gap = Some(Gap {
                    length_ns,
                    after_log_time: previous,
                });
            }
        }
    }

    /// Messages per second between the first and the last message; `None` below two messages
    /// or when they share one log time.
    pub fn rate_hz(&self) -> Option<f64> {
        let (first, last) = (self.first_log_time?, self.last_log_time?);
        if self.messages < 2 || last == first {
            return None;
        }
        Some((self.messages - 1) as f64 / ((last - first) as f64 * 1e-9))
    }
}

/// Where a message was read, for the checks that depend on the order of reading.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reading {
    /// In file order (chunks in file order, or no chunks). The file is then the writer's
    /// sequence, where a chunk boundary falls wherever the chunk filled up, so a stream must
    /// advance across chunks as inside them.
    FileOrder,
    /// In chunk `rank` of the start-time order (chunks written out of log-time order, read by
    /// the chunk index), whose messages start at log time `start`.
    Chunk { rank: u64, start: LogTime },
}

/// One stream's log times read chunk by chunk in start-time order, kept only from the start of
/// the chunk being read on: every chunk read later starts at or after it, so only those times
/// can still be repeated by a later chunk or come after one of its messages in log time. What is
/// kept is bounded by the chunks that overlap the stream's latest chunk in time, not the file.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
struct Recent {
    /// The rank of the chunk whose times are `current`.
    chunk: Option<u64>,
    /// Times read in earlier chunks, at or after the start of chunk `chunk`, sorted.
    earlier: Vec<LogTime>,
    /// Times read in chunk `chunk`, as read.
    current: Vec<LogTime>,
}

impl Recent {
    /// Moves on to chunk `rank`, starting at `start` (nothing when it is the chunk being read);
    /// the times before `start`, which nothing still unread can precede, go to `settled` in
    /// log-time order. Returns whether it moved.
    fn enter(&mut self, rank: u64, start: LogTime, settled: impl FnMut(LogTime)) -> bool {
        if self.chunk == Some(rank) {
            return false;
        }
        self.chunk = Some(rank);
        self.settle_before(start, settled);
        true
    }

    /// Every time kept before `before`, in log-time order, to `settled`; the rest stay earlier.
    fn settle_before(&mut self, before: LogTime, settled: impl FnMut(LogTime)) {
        self.earlier.append(&mut self.current);
        // Two sorted runs when the chunk read was in order: the stable sort merges them.
        self.earlier.sort();
        let settled_count = self.earlier.partition_point(|&time| time < before);
        self.earlier.drain(..settled_count).for_each(settled);
    }

    fn read_before(&self, log_time: LogTime) -> bool {
        self.earlier.binary_search(&log_time).is_ok()
    }
}

/// A channel's largest gap when chunks are read in start-time order: a channel's messages may
/// be spread over chunks that overlap in time, so the step from one message read to the next
/// says nothing. Each log time is placed in log-time order once no chunk still unread can come
/// before it (the next chunk's start), and gaps are the steps between times so placed.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct GapsInLogTimeOrder {
    read: Recent,
    last_placed: Option<LogTime>,
}

impl GapsInLogTimeOrder {
    /// Counts one message read at `log_time` in chunk `rank` of the start-time order, which
    /// starts at `start`.
    pub fn observe(
        &mut self,
        stats: &mut ChannelStats,
        log_time: LogTime,
        rank: u64,
        start: LogTime,
    ) {
        let last_placed = &mut self.last_placed;
        self.read
            .enter(rank, start, |time| place(stats, last_placed, time));
        self.read.current.push(log_time);
        stats.count(log_time);
    }

    /// Places every time still waiting (the end of the replay).
    pub fn finish(&mut self, stats: &mut ChannelStats) {
        let last_placed = &mut self.last_placed;
        self.read
            .settle_before(LogTime::MAX, |time| place(stats, last_placed, time));
        // What is left is at `LogTime::MAX` itself.
        for time in self.read.earlier.drain(..) {
            place(stats, last_placed, time);
        }
    }
}

fn place(stats: &mut ChannelStats, last_placed: &mut Option<LogTime>, time: LogTime) {
    if let Some(previous) = *last_placed {
        stats.widen_gap(previous, time);
    }
    *last_placed = Some(time);
}

/// How one message's log time relates to the stream it belongs to (a channel, or for audio one
/// participant of a channel), which must strictly increase in reading order (see [`Monotonic`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Step {
    Forward,
    Duplicate,
    /// Earlier than `latest`, the latest accepted log time of the stream.
    Backwards {
        latest: LogTime,
    },
    /// Chunks in start-time order: the log time of a message of the stream accepted from an
    /// earlier chunk that overlaps this one.
    Repeat,
}

impl Step {
    /// `Ok` for a step forward, else the diagnostic that skips the message; `stream` names the
    /// stream for the report and is only formatted when there is one.
    pub fn check(self, stream: std::fmt::Arguments) -> Result<(), (DiagnosticKind, String)> {
        match self {
            Step::Forward => Ok(()),
            Step::Duplicate => Err((
                DiagnosticKind::DuplicateTimestamp,
                format!("same log time as the previous message of {stream}; skipped"),
            )),
            Step::Backwards { latest } => Err((
                DiagnosticKind::BackwardsTimestamp,
                format!("log time is before the latest message of {stream} ({latest}); skipped"),
            )),
            Step::Repeat => Err((
                DiagnosticKind::DuplicateTimestamp,
                format!(
                    "same log time as a message of {stream} in an overlapping chunk read \
                     before; skipped"
                ),
            )),
        }
    }
}

/// The latest accepted log time of one stream, which must strictly increase in reading order.
///
/// In file order that is the whole file: the file is the writer's sequence. In start-time order
/// (chunks written out of log-time order) only each chunk is a writer's sequence; where one chunk
/// lies in the file says nothing of when its messages were written, and chunks read by start time
/// may overlap, so a stream's messages from two chunks arrive interleaved in log time (a late
/// chunk's message at 190 ms read before an earlier-starting chunk's at 160 ms). Checking the
/// step across chunks would call that backwards and skip good messages (it did, commit
/// 6256617). So there a stream must strictly increase inside each chunk, and across chunks only
/// never repeat a log time (a chunk written twice is not passed on twice); the order across
/// chunks is the reorder buffer's, exact by the chunk index (what arrives after later events were
/// passed on is `out_of_order`). The message indexes would give the same log-time merge, but only
/// by holding every overlapping chunk's decompressed records at once, and a step back inside a
/// chunk would then be reordered instead of reported.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Monotonic {
    latest: Option<LogTime>,
    /// Start-time order: the times accepted, kept as far as a later chunk can repeat them.
    accepted: Recent,
}

impl Monotonic {
    // Every message of a well-written file steps in file order: that stays a few inlined
    // comparisons (left to itself, the compiler called this function), and start-time order's
    // bookkeeping is a call out of line.
    #[inline(always)]
    pub fn step(&mut self, log_time: LogTime, reading: Reading) -> Step {
        if let Reading::Chunk { rank, start } = reading {
            if self.repeats_an_earlier_chunk(log_time, rank, start) {
                return Step::Repeat;
            }
        }
        match self.latest {
            Some(latest) if log_time < latest => Step::Backwards { latest },
            Some(latest) if log_time == latest => Step::Duplicate,
            _ => Step::Forward,
        }
    }

    /// Start-time order: moves on to chunk `rank` (the step inside it starts afresh), and
    /// whether `log_time` was accepted from an earlier chunk.
    #[inline(never)]
    fn repeats_an_earlier_chunk(&mut self, log_time: LogTime, rank: u64, start: LogTime) -> bool {
        if self.accepted.enter(rank, start, |_| {}) {
            self.latest = None;
        }
        self.accepted.read_before(log_time)
    }

    /// Accepts the message just stepped (with the same `reading`).
    #[inline(always)]
    pub fn accept(&mut self, log_time: LogTime, reading: Reading) {
        self.latest = Some(log_time);
        if let Reading::Chunk { .. } = reading {
            self.accepted.current.push(log_time);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rate_and_gap_from_hand_worked_times() {
        let mut stats = ChannelStats::new(1, "/gaze", "json");
        // 0 s, 1 s, 1 s, 3.5 s, 2 s (late): gaps 1 s and 2.5 s; five messages over 3.5 s.
        for t in [
            0,
            1_000_000_000,
            1_000_000_000,
            3_500_000_000,
            2_000_000_000,
        ] {
            stats.observe(t);
        }
        assert_eq!(stats.messages, 5);
        assert_eq!(stats.first_log_time, Some(0));
        assert_eq!(stats.last_log_time, Some(3_500_000_000));
        assert_eq!(
            stats.largest_gap,
            Some(Gap {
                length_ns: 2_500_000_000,
                after_log_time: 1_000_000_000
            })
        );
        let rate = stats.rate_hz().expect("several messages");
        assert!((rate - 4.0 / 3.5).abs() < 1e-12);
    }

    #[test]
    fn no_rate_for_a_single_message() {
        let mut stats = ChannelStats::new(1, "/t", "json");
        stats.observe(5);
        assert_eq!(stats.rate_hz(), None);
        assert_eq!(stats.largest_gap, None);
    }

    #[test]
    fn steps_forward_duplicate_and_backwards() {
        let mut stream = Monotonic::default();
        let file = Reading::FileOrder;
        assert_eq!(stream.step(10, file), Step::Forward);
        stream.accept(10, file);
        assert_eq!(stream.step(10, file), Step::Duplicate);
        assert_eq!(stream.step(9, file), Step::Backwards { latest: 10 });
        assert_eq!(stream.step(11, file), Step::Forward);
    }

    /// Chunks in start-time order: chunk 0 starts at 10 and holds 10, 30, 50; chunk 1 starts at
    /// 20 and holds 20, 40, 50, 35, 60; chunk 2 starts at 55 and holds 55, 60, 70.
    #[test]
    fn in_start_time_order_steps_are_checked_inside_chunks_and_repeats_across_them() {
        let mut stream = Monotonic::default();
        let mut steps = Vec::new();
        let chunks: [(u64, LogTime, &[LogTime]); 3] = [
            (0, 10, &[10, 30, 50]),
            (1, 20, &[20, 40, 50, 35, 60]),
            (2, 55, &[55, 60, 70]),
        ];
        for (rank, start, times) in chunks {
            let reading = Reading::Chunk { rank, start };
            for &time in times {
                let step = stream.step(time, reading);
                if step == Step::Forward {
                    stream.accept(time, reading);
                }
                steps.push(step);
            }
        }
        assert_eq!(
            steps,
            [
                // Chunk 0.
                Step::Forward,
                Step::Forward,
                Step::Forward,
                // Chunk 1: 20 and 40 come before chunk 0's 30 and 50 in log time, which is
                // the reorder buffer's business; 50 repeats chunk 0's; 35 steps back from 40
                // inside the chunk (50 was not accepted).
                Step::Forward,
                Step::Forward,
                Step::Repeat,
                Step::Backwards { latest: 40 },
                Step::Forward,
                // Chunk 2: 55 is new; 60 repeats chunk 1's; 70 is new.
                Step::Forward,
                Step::Repeat,
                Step::Forward,
            ]
        );
    }

    /// Chunk 0 (start 0) reads 0, 40, 100; chunk 1 (start 20) reads 70, 20; chunk 2 (start
    /// 100) reads 100, 130. In log-time order: 0, 20, 40, 70, 100, 100, 130: the largest gap is
    /// 30 after 40 (and after 70 and 100; the first is kept). From each message read to the
    /// latest before it, it would be 60 after 40.
    #[test]
    fn in_start_time_order_gaps_are_over_log_time_order() {
        let mut stats = ChannelStats::new(1, "/gaze", "json");
        let mut gaps = GapsInLogTimeOrder::default();
        for (rank, start, times) in [
            (0, 0, &[0, 40, 100][..]),
            (1, 20, &[70, 20]),
            (2, 100, &[100, 130]),
        ] {
            for &time in times {
                gaps.observe(&mut stats, time, rank, start);
            }
        }
        gaps.finish(&mut stats);
        assert_eq!(
            stats.largest_gap,
            Some(Gap {
                length_ns: 30,
                after_log_time: 40
            })
        );
        assert_eq!(stats.messages, 7);
        assert_eq!(
            (stats.first_log_time, stats.last_log_time),
            (Some(0), Some(130))
        );
    }
}
