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

    /// Counts one message read at `log_time`.
    pub fn observe(&mut self, log_time: LogTime) {
        self.messages += 1;
        if let Some(latest) = self.last_log_time {
            if log_time > latest {
                let length_ns = log_time - latest;
                if self.largest_gap.is_none_or(|gap| length_ns > gap.length_ns) {
                    self.largest_gap = Some(Gap {
                        length_ns,
                        after_log_time: latest,
                    });
                }
            }
        }
        self.first_log_time = Some(self.first_log_time.map_or(log_time, |t| t.min(log_time)));
        self.last_log_time = Some(self.last_log_time.map_or(log_time, |t| t.max(log_time)));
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

/// How one message's log time relates to the stream it belongs to (a channel, or for audio one
/// participant of a channel), which must strictly increase in file order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Step {
    Forward,
    Duplicate,
    /// Earlier than `latest`, the latest accepted log time of the stream.
    Backwards {
        latest: LogTime,
    },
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
        }
    }
}

/// The latest accepted log time of one stream.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Monotonic {
    latest: Option<LogTime>,
}

impl Monotonic {
    pub fn step(&self, log_time: LogTime) -> Step {
        match self.latest {
            Some(latest) if log_time < latest => Step::Backwards { latest },
            Some(latest) if log_time == latest => Step::Duplicate,
            _ => Step::Forward,
        }
    }

    pub fn accept(&mut self, log_time: LogTime) {
        self.latest = Some(log_time);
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
        assert_eq!(stream.step(10), Step::Forward);
        stream.accept(10);
        assert_eq!(stream.step(10), Step::Duplicate);
        assert_eq!(stream.step(9), Step::Backwards { latest: 10 });
        assert_eq!(stream.step(11), Step::Forward);
    }
}
