//! The `record` stage against small MCAP files written here (mcap's Rust writer, and Python's
//! `mcap` package as a second, independent writer), damaged on purpose where a test says so.
//! Expected events and diagnostics are worked out from what each test writes.

mod common;

use mcap::records::{MessageHeader, Metadata};
use mcap::{Compression, WriteOptions, Writer};
use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::{Path, PathBuf};
use std::process::Command;
use tgm::model::{
    ActionKind, Addressee, AudioFrame, DecisionReason, Event, EventKind, HeadPose, RobotAction,
    SessionInfo,
};
use tgm::record::{DiagnosticKind, Recording};

const SECOND: u64 = 1_000_000_000;
/// A realistic epoch log time, so arithmetic near zero is not what is tested.
const T0: u64 = 1_700_000_000 * SECOND;

/// The contract's channels, in the order `Session::new` adds them.
const AUDIO: usize = 0;
const HEADS: usize = 1;
const GAZE: usize = 2;
const DECISION: usize = 3;
const ACTION: usize = 4;
const TOPIC: usize = 5;
const CONTRACT: [(&str, &str); 6] = [
    ("/audio", "tgm.AudioFeatures"),
    ("/heads", "tgm.HeadPoses"),
    ("/gaze", "tgm.RobotGaze"),
    ("/decision", "tgm.DecisionPoint"),
    ("/action", "tgm.RobotAction"),
    ("/topic", "tgm.Topic"),
];

/// A recording being written in memory.
struct Session {
    writer: Writer<Cursor<Vec<u8>>>,
    channels: Vec<u16>,
    sequence: u32,
}

impl Session {
    fn new(options: WriteOptions, roster: Option<&str>) -> Session {
        let mut writer = options.create(Cursor::new(Vec::new())).expect("writer");
        if let Some(roster) = roster {
            let metadata = BTreeMap::from([
                ("session_id".to_owned(), "test-session".to_owned()),
                ("participants".to_owned(), roster.to_owned()),
            ]);
            writer
                .write_metadata(&Metadata {
                    name: "tgm.session".into(),
                    metadata,
                })
                .expect("metadata");
        }
        let mut session = Session {
            writer,
            channels: Vec::new(),
            sequence: 0,
        };
        for (topic, schema) in CONTRACT {
            session.channel(topic, schema, "jsonschema", "json");
        }
        session
    }

    /// Adds a channel; returns its index for `message`.
    fn channel(
        &mut self,
        topic: &str,
        schema: &str,
        schema_encoding: &str,
        encoding: &str,
    ) -> usize {
        let schema_id = if schema.is_empty() {
            0
        } else {
            self.writer
                .add_schema(schema, schema_encoding, b"{}")
                .expect("schema")
        };
        let id = self
            .writer
            .add_channel(schema_id, topic, encoding, &BTreeMap::new())
            .expect("channel");
        self.channels.push(id);
        self.channels.len() - 1
    }

    fn message(&mut self, channel: usize, log_time: u64, payload: &str) -> &mut Session {
        self.sequence += 1;
        let header = MessageHeader {
            channel_id: self.channels[channel],
            sequence: self.sequence,
            log_time,
            publish_time: log_time,
        };
        self.writer
            .write_to_known_channel(&header, payload.as_bytes())
            .expect("message");
        self
    }

    /// Ends the current chunk.
    fn flush(&mut self) -> &mut Session {
        self.writer.flush().expect("flush");
        self
    }

    fn finish(mut self) -> (Vec<u8>, mcap::Summary) {
        let summary = self.writer.finish().expect("finish");
        (self.writer.into_inner().into_inner(), summary)
    }
}

fn uncompressed() -> WriteOptions {
    WriteOptions::new().compression(None).chunk_size(None)
}

fn audio(participant: &str, energy: f64, speaking: bool) -> String {
    format!(
        r#"{{"participant":"{participant}","energy":{energy},"pitch":null,"speaking":{speaking}}}"#
    )
}

fn gaze(target: Option<&str>) -> String {
    match target {
        Some(target) => format!(r#"{{"target":"{target}"}}"#),
        None => r#"{"target":null}"#.into(),
    }
}

fn decision() -> String {
    r#"{"reason":"robot_turn"}"#.into()
}

fn audio_event(log_time: u64, participant: usize, energy: f64, speaking: bool) -> Event {
    Event {
        log_time,
        kind: EventKind::Audio(AudioFrame {
            participant,
            energy,
            pitch: None,
            speaking,
        }),
    }
}

fn gaze_event(log_time: u64, target: Option<usize>) -> Event {
    Event {
        log_time,
        kind: EventKind::RobotGaze { target },
    }
}

fn decision_event(log_time: u64) -> Event {
    Event {
        log_time,
        kind: EventKind::DecisionPoint {
            reason: DecisionReason::RobotTurn,
        },
    }
}

/// What a replay gave.
struct Replayed {
    session: Option<SessionInfo>,
    events: Vec<Event>,
    recording: Recording,
    stats: tgm::record::ReplayStats,
}

impl Replayed {
    /// Kinds present, with counts.
    fn diagnostics(&self) -> Vec<(DiagnosticKind, u64)> {
        self.recording
            .diagnostics()
            .summaries()
            .map(|s| (s.kind, s.count))
            .collect()
    }

    fn first_log_time(&self, kind: DiagnosticKind) -> Option<u64> {
        self.recording
            .diagnostics()
            .summaries()
            .find(|s| s.kind == kind)
            .and_then(|s| s.first.log_time)
    }
}

fn replay_file(path: &Path) -> Replayed {
    let mut recording = Recording::open(path).expect("open");
    let session = recording.session().cloned();
    let mut events = Vec::new();
    let stats = recording.replay(|event| events.push(event));
    Replayed {
        session,
        events,
        recording,
        stats,
    }
}

fn replay_bytes(bytes: &[u8]) -> Replayed {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("recording.mcap");
    std::fs::write(&path, bytes).expect("write");
    replay_file(&path)
}

fn position(haystack: &[u8], needle: &[u8]) -> usize {
    haystack
        .windows(needle.len())
        .position(|window| window == needle)
        .expect("needle present")
}

fn chunk_offsets(summary: &mcap::Summary) -> Vec<usize> {
    let mut offsets: Vec<usize> = summary
        .chunk_indexes
        .iter()
        .map(|index| index.chunk_start_offset as usize)
        .collect();
    offsets.sort();
    offsets
}

#[test]
fn every_schema_decodes_to_its_event_in_log_time_order() {
    let mut session = Session::new(WriteOptions::new(), Some("p0,p1"));
    // Within one chunk, channels interleave out of log-time order (legal MCAP).
    session
        .message(GAZE, T0 + 50, &gaze(Some("p1")))
        .message(AUDIO, T0 + 10, &audio("p0", -30.5, true))
        .message(AUDIO, T0 + 10, &audio("p1", -61.0, false))
        .message(
            HEADS,
            T0 + 20,
            r#"{"heads":[{"participant":"p1","position":{"x":1.0,"y":-0.5,"z":1.2},"orientation":{"x":0,"y":0,"z":0.6,"w":0.8}}]}"#,
        )
        .message(DECISION, T0 + 60, r#"{"reason":"participant_turn"}"#)
        .message(
            ACTION,
            T0 + 70,
            r#"{"who":"p0","what":"opinion","utterance":"What do you think?"}"#,
        )
        .message(TOPIC, T0 + 70, r#"{"index":1,"question":"Why?"}"#)
        .message(GAZE, T0 + 80, &gaze(None));
    let (bytes, _) = session.finish();
    let replayed = replay_bytes(&bytes);
    assert_eq!(
        replayed.session.as_ref().map(|s| s.participants.clone()),
        Some(vec!["p0".to_owned(), "p1".to_owned()])
    );
    let expected = vec![
        audio_event(T0 + 10, 0, -30.5, true),
        audio_event(T0 + 10, 1, -61.0, false),
        Event {
            log_time: T0 + 20,
            kind: EventKind::HeadPoses(vec![HeadPose {
                participant: 1,
                position: [1.0, -0.5, 1.2],
                orientation: [0.0, 0.0, 0.6, 0.8],
            }]),
        },
        gaze_event(T0 + 50, Some(1)),
        Event {
            log_time: T0 + 60,
            kind: EventKind::DecisionPoint {
                reason: DecisionReason::ParticipantTurn,
            },
        },
        Event {
            log_time: T0 + 70,
            kind: EventKind::RobotAction(RobotAction {
                who: Addressee::Participant(0),
                what: ActionKind::Opinion,
                utterance: Some("What do you think?".into()),
            }),
        },
        Event {
            log_time: T0 + 70,
            kind: EventKind::Topic {
                index: 1,
                question: "Why?".into(),
            },
        },
        gaze_event(T0 + 80, None),
    ];
    assert_eq!(replayed.events, expected);
    assert!(
        replayed.recording.diagnostics().is_empty(),
        "{:?}",
        replayed.diagnostics()
    );
    assert_eq!(replayed.stats.messages_read, 8);
    assert_eq!(replayed.stats.messages_used, 8);
    let gaze_stats = &replayed.stats.channels[GAZE];
    assert_eq!(gaze_stats.topic, "/gaze");
    assert_eq!(gaze_stats.schema_name.as_deref(), Some("tgm.RobotGaze"));
    assert_eq!((gaze_stats.messages, gaze_stats.used), (2, 2));
    assert_eq!(gaze_stats.first_log_time, Some(T0 + 50));
    assert_eq!(gaze_stats.last_log_time, Some(T0 + 80));
}

/// Chunk A holds gaze at 130 s and 260 s, the later chunk B decisions at 100 s and 250 s.
fn chunks_out_of_order(options: WriteOptions) -> Vec<u8> {
    let mut session = Session::new(options.chunk_size(None), Some("p0,p1"));
    session
        .message(GAZE, T0 + 130 * SECOND, &gaze(Some("p0")))
        .message(GAZE, T0 + 260 * SECOND, &gaze(Some("p1")))
        .flush()
        .message(DECISION, T0 + 100 * SECOND, &decision())
        .message(DECISION, T0 + 250 * SECOND, &decision());
    session.finish().0
}

#[test]
fn the_chunk_index_orders_chunks_written_out_of_log_time_order() {
    let replayed = replay_bytes(&chunks_out_of_order(WriteOptions::new()));
    assert_eq!(
        replayed.events,
        vec![
            decision_event(T0 + 100 * SECOND),
            gaze_event(T0 + 130 * SECOND, Some(0)),
            decision_event(T0 + 250 * SECOND),
            gaze_event(T0 + 260 * SECOND, Some(1)),
        ]
    );
    assert!(replayed.recording.diagnostics().is_empty());
}

/// A session's two chunks written back to front, overlapping in time: the first in log time
/// (gaze at 10 s, decision at 20 s) comes after the second (gaze at 15 s, decision at 30 s).
/// Read in file order, each channel would step back from 15 s to 10 s and from 30 s to 20 s.
#[test]
fn overlapping_chunks_written_back_to_front_are_read_in_start_time_order() {
    let mut session = Session::new(WriteOptions::new().chunk_size(None), Some("p0,p1"));
    session
        .message(GAZE, T0 + 15 * SECOND, &gaze(Some("p1")))
        .message(DECISION, T0 + 30 * SECOND, &decision())
        .flush()
        .message(GAZE, T0 + 10 * SECOND, &gaze(Some("p0")))
        .message(DECISION, T0 + 20 * SECOND, &decision());
    let replayed = replay_bytes(&session.finish().0);
    assert_eq!(
        replayed.events,
        vec![
            gaze_event(T0 + 10 * SECOND, Some(0)),
            gaze_event(T0 + 15 * SECOND, Some(1)),
            decision_event(T0 + 20 * SECOND),
            decision_event(T0 + 30 * SECOND),
        ]
    );
    assert!(
        replayed.recording.diagnostics().is_empty(),
        "{:?}",
        replayed.diagnostics()
    );
}

/// One channel's messages in two chunks that overlap in time, the later-starting written first:
/// A (gaze at 20, 30, 40 s, for p1) and B (gaze at 10, 30, 25 s, for p0). Read by start time,
/// B then A: B's 25 s steps back from 30 s inside B (backwards); A's 20 s comes before B's 30 s
/// in log time, which only the merge mends; A's 30 s repeats B's (a duplicate).
#[test]
fn one_channel_in_overlapping_chunks_written_out_of_order_is_merged_in_log_time() {
    let mut session = Session::new(WriteOptions::new().chunk_size(None), Some("p0,p1"));
    session
        .message(GAZE, T0 + 20 * SECOND, &gaze(Some("p1")))
        .message(GAZE, T0 + 30 * SECOND, &gaze(Some("p1")))
        .message(GAZE, T0 + 40 * SECOND, &gaze(Some("p1")))
        .flush()
        .message(GAZE, T0 + 10 * SECOND, &gaze(Some("p0")))
        .message(GAZE, T0 + 30 * SECOND, &gaze(Some("p0")))
        .message(GAZE, T0 + 25 * SECOND, &gaze(Some("p0")));
    let replayed = replay_bytes(&session.finish().0);
    assert_eq!(
        replayed.events,
        vec![
            gaze_event(T0 + 10 * SECOND, Some(0)),
            gaze_event(T0 + 20 * SECOND, Some(1)),
            gaze_event(T0 + 30 * SECOND, Some(0)),
            gaze_event(T0 + 40 * SECOND, Some(1)),
        ]
    );
    assert_eq!(
        replayed.diagnostics(),
        [
            (DiagnosticKind::DuplicateTimestamp, 1),
            (DiagnosticKind::BackwardsTimestamp, 1),
        ]
    );
    let gaze_stats = &replayed.stats.channels[GAZE];
    assert_eq!((gaze_stats.messages, gaze_stats.used), (6, 4));
    // Over the six log times in order (10, 20, 25, 30, 30, 40 s) the largest step is 10 s, first
    // after 10 s; in reading order (10, 30, …) it would look like 20 s.
    assert_eq!(
        gaze_stats
            .largest_gap
            .map(|gap| (gap.length_ns, gap.after_log_time)),
        Some((10 * SECOND, T0 + 10 * SECOND))
    );
}

#[test]
fn without_a_chunk_index_a_channel_later_than_the_idle_timeout_is_reported_not_misordered() {
    // The streams' idle timeout is 120 s. Gaze at 130 s is the first event: until 250 s a
    // channel not seen yet may still start, so it waits. Gaze at 260 s ends that wait, and the
    // gaze channel, the only stream seen, has passed 260 s: both go. The decision channel then
    // starts at 100 s and 250 s, behind what went: both are out of order.
    let options = WriteOptions::new().emit_chunk_indexes(false);
    let replayed = replay_bytes(&chunks_out_of_order(options));
    assert_eq!(
        replayed.events,
        vec![
            gaze_event(T0 + 130 * SECOND, Some(0)),
            gaze_event(T0 + 260 * SECOND, Some(1)),
        ]
    );
    assert_eq!(replayed.diagnostics(), [(DiagnosticKind::OutOfOrder, 2)]);
    assert_eq!(
        replayed.first_log_time(DiagnosticKind::OutOfOrder),
        Some(T0 + 100 * SECOND)
    );
}

/// Within the idle timeout of the first event, a channel that starts later in the file but
/// earlier in log time is waited for.
#[test]
fn without_a_chunk_index_nearby_chunks_are_reordered() {
    let mut session = Session::new(
        WriteOptions::new()
            .emit_chunk_indexes(false)
            .chunk_size(None),
        Some("p0,p1"),
    );
    session
        .message(GAZE, T0 + 10 * SECOND, &gaze(None))
        .message(GAZE, T0 + 20 * SECOND, &gaze(None))
        .flush()
        .message(DECISION, T0 + 5 * SECOND, &decision())
        .message(DECISION, T0 + 15 * SECOND, &decision());
    let replayed = replay_bytes(&session.finish().0);
    let times: Vec<u64> = replayed.events.iter().map(|e| e.log_time - T0).collect();
    assert_eq!(times, [5, 10, 15, 20].map(|s| s * SECOND));
    assert!(replayed.recording.diagnostics().is_empty());
}

/// Three uncompressed chunks of gaze messages at 1..=3 s, 4..=8 s and 9..=10 s.
fn three_chunks(options: WriteOptions) -> (Vec<u8>, mcap::Summary) {
    let mut session = Session::new(options, Some("p0,p1"));
    for second in 1..=10u64 {
        let target = if second % 2 == 0 { "p0" } else { "p1" };
        session.message(GAZE, T0 + second * SECOND, &gaze(Some(target)));
        if second == 3 || second == 8 {
            session.flush();
        }
    }
    session.finish()
}

fn gaze_seconds(replayed: &Replayed) -> Vec<u64> {
    replayed
        .events
        .iter()
        .map(|event| (event.log_time - T0) / SECOND)
        .collect()
}

#[test]
fn a_file_cut_inside_a_chunk_keeps_every_complete_message_before_the_cut() {
    let (bytes, _) = three_chunks(uncompressed());
    // Cut in the middle of the message at 7 s: chunk 2 keeps 4, 5 and 6 s.
    let cut = position(&bytes, &(T0 + 7 * SECOND).to_le_bytes()) + 4;
    let replayed = replay_bytes(&bytes[..cut]);
    assert_eq!(gaze_seconds(&replayed), [1, 2, 3, 4, 5, 6]);
    assert_eq!(replayed.diagnostics(), [(DiagnosticKind::Truncated, 1)]);
    assert_eq!(
        replayed.first_log_time(DiagnosticKind::Truncated),
        Some(T0 + 6 * SECOND)
    );
}

#[test]
fn a_file_cut_exactly_at_a_record_boundary_is_still_truncated() {
    let (bytes, summary) = three_chunks(uncompressed());
    let third_chunk = chunk_offsets(&summary)[2];
    let replayed = replay_bytes(&bytes[..third_chunk]);
    assert_eq!(gaze_seconds(&replayed), [1, 2, 3, 4, 5, 6, 7, 8]);
    assert_eq!(replayed.diagnostics(), [(DiagnosticKind::Truncated, 1)]);
    assert_eq!(
        replayed.first_log_time(DiagnosticKind::Truncated),
        Some(T0 + 8 * SECOND)
    );
}

#[test]
fn a_file_without_its_end_magic_is_truncated_but_loses_no_message() {
    let (bytes, _) = three_chunks(WriteOptions::new().chunk_size(None));
    let replayed = replay_bytes(&bytes[..bytes.len() - 8]);
    assert_eq!(gaze_seconds(&replayed), (1..=10).collect::<Vec<u64>>());
    assert_eq!(replayed.diagnostics(), [(DiagnosticKind::Truncated, 1)]);
}

/// Offset of the 8-byte length field of the message record logged at `log_time`.
fn message_length_field(bytes: &[u8], log_time: u64) -> usize {
    // Message record: opcode, length (8), channel id (2), sequence (4), log time (8), …
    position(bytes, &log_time.to_le_bytes()) - 2 - 4 - 8
}

#[test]
fn an_absurd_record_length_inside_a_chunk_without_crc_costs_only_that_chunk() {
    let (mut bytes, _) = three_chunks(uncompressed().calculate_chunk_crcs(false));
    let field = message_length_field(&bytes, T0 + 5 * SECOND);
    bytes[field..field + 8].copy_from_slice(&(1u64 << 62).to_le_bytes());
    let replayed = replay_bytes(&bytes);
    // Messages before the damage (4 s) are read; the chunk's rest is skipped.
    assert_eq!(gaze_seconds(&replayed), [1, 2, 3, 4, 9, 10]);
    assert_eq!(replayed.diagnostics(), [(DiagnosticKind::CorruptRecord, 1)]);
}

#[test]
fn with_a_crc_a_damaged_chunk_is_refused_before_any_of_its_messages() {
    let (mut bytes, _) = three_chunks(uncompressed());
    let field = message_length_field(&bytes, T0 + 5 * SECOND);
    bytes[field..field + 8].copy_from_slice(&(1u64 << 62).to_le_bytes());
    let replayed = replay_bytes(&bytes);
    assert_eq!(gaze_seconds(&replayed), [1, 2, 3, 9, 10]);
    assert_eq!(replayed.diagnostics(), [(DiagnosticKind::BadChunkCrc, 1)]);
    assert_eq!(
        replayed.first_log_time(DiagnosticKind::BadChunkCrc),
        Some(T0 + 4 * SECOND)
    );
}

#[test]
fn a_chunk_claiming_a_huge_uncompressed_size_is_refused_without_allocating_it() {
    for compression in [Compression::Zstd, Compression::Lz4] {
        let options = WriteOptions::new()
            .compression(Some(compression))
            .chunk_size(None);
        let (mut bytes, summary) = three_chunks(options);
        // Chunk record: opcode, length, start time, end time, uncompressed size, …
        let field = chunk_offsets(&summary)[1] + 1 + 8 + 8 + 8;
        bytes[field..field + 8].copy_from_slice(&7_000_000_000_000_000_000u64.to_le_bytes());
        let replayed = replay_bytes(&bytes);
        assert_eq!(gaze_seconds(&replayed), [1, 2, 3, 9, 10], "{compression:?}");
        assert_eq!(replayed.diagnostics(), [(DiagnosticKind::CorruptRecord, 1)]);
    }
}

#[test]
fn an_absurd_top_level_length_resumes_at_the_next_indexed_chunk() {
    let (mut bytes, summary) = three_chunks(WriteOptions::new().chunk_size(None));
    let second = chunk_offsets(&summary)[1];
    bytes[second + 1..second + 9].copy_from_slice(&u64::MAX.to_le_bytes());
    let replayed = replay_bytes(&bytes);
    assert_eq!(gaze_seconds(&replayed), [1, 2, 3, 9, 10]);
    assert_eq!(replayed.diagnostics(), [(DiagnosticKind::CorruptRecord, 1)]);
}

#[test]
fn channels_outside_the_contract_get_one_diagnostic_each() {
    let mut session = Session::new(WriteOptions::new(), Some("p0,p1"));
    let log = session.channel("/rosout", "foxglove.Log", "jsonschema", "json");
    let typo = session.channel("/tgm/audio2", "tgm.AudioFeature", "jsonschema", "json");
    let cbor = session.channel("/audio_cbor", "tgm.AudioFeatures", "jsonschema", "cbor");
    let bare = session.channel("/raw", "", "", "json");
    for second in 1..=3 {
        let t = T0 + second * SECOND;
        session
            .message(log, t, r#"{"message":"tick"}"#)
            .message(typo, t, &audio("p0", -20.0, true))
            .message(cbor, t, &audio("p0", -20.0, true))
            .message(bare, t, "raw")
            .message(GAZE, t, &gaze(None));
    }
    let replayed = replay_bytes(&session.finish().0);
    assert_eq!(replayed.events.len(), 3);
    assert_eq!(
        replayed.diagnostics(),
        [
            (DiagnosticKind::UnknownSchema, 2),
            (DiagnosticKind::SuspiciousSchema, 1),
            (DiagnosticKind::WrongEncoding, 1),
        ]
    );
    assert_eq!(replayed.stats.messages_read, 15);
    let raw = &replayed.stats.channels[bare];
    assert_eq!(
        (raw.messages, raw.used, raw.schema_name.as_ref()),
        (3, 0, None)
    );
}

#[test]
fn bad_values_are_skipped_and_counted_by_kind() {
    let mut session = Session::new(WriteOptions::new(), Some("p0,p1"));
    session
        .message(AUDIO, T0 + 10, &audio("p0", -30.0, true))
        .message(AUDIO, T0 + 10, &audio("p1", -40.0, false))
        // Same participant, same log time: duplicate.
        .message(AUDIO, T0 + 10, &audio("p1", -41.0, false))
        .message(AUDIO, T0 + 20, &audio("p7", -30.0, true))
        .message(
            AUDIO,
            T0 + 20,
            r#"{"participant":"p0","energy":NaN,"pitch":null,"speaking":true}"#,
        )
        .message(
            AUDIO,
            T0 + 20,
            r#"{"participant":"p1","energy":-30,"speaking":true}"#,
        )
        // p0's frame at 20 was refused, so 20 is still new for p0; then back to 15: backwards.
        .message(AUDIO, T0 + 20, &audio("p0", -33.0, true))
        .message(AUDIO, T0 + 15, &audio("p0", -33.0, true))
        .message(GAZE, T0 + 30, &gaze(Some("p1")))
        .message(GAZE, T0 + 30, &gaze(Some("p0")))
        .message(GAZE, T0 + 25, &gaze(Some("p0")))
        .message(
            HEADS,
            T0 + 40,
            r#"{"heads":[{"participant":"stranger","position":{"x":0,"y":0,"z":0},"orientation":{"x":0,"y":0,"z":0,"w":1}},{"participant":"p0","position":{"x":1,"y":2,"z":3},"orientation":{"x":0,"y":0,"z":0,"w":1}}]}"#,
        );
    let replayed = replay_bytes(&session.finish().0);
    assert_eq!(
        replayed.events,
        vec![
            audio_event(T0 + 10, 0, -30.0, true),
            audio_event(T0 + 10, 1, -40.0, false),
            audio_event(T0 + 20, 0, -33.0, true),
            gaze_event(T0 + 30, Some(1)),
            Event {
                log_time: T0 + 40,
                kind: EventKind::HeadPoses(vec![HeadPose {
                    participant: 0,
                    position: [1.0, 2.0, 3.0],
                    orientation: [0.0, 0.0, 0.0, 1.0],
                }]),
            },
        ]
    );
    assert_eq!(
        replayed.diagnostics(),
        [
            (DiagnosticKind::UnknownParticipant, 2),
            (DiagnosticKind::BadPayload, 1),
            (DiagnosticKind::NonFiniteNumber, 1),
            (DiagnosticKind::DuplicateTimestamp, 2),
            (DiagnosticKind::BackwardsTimestamp, 2),
        ]
    );
    let first = replayed
        .recording
        .diagnostics()
        .summaries()
        .find(|s| s.kind == DiagnosticKind::NonFiniteNumber)
        .map(|s| s.first.clone())
        .expect("reported");
    assert_eq!(first.topic.as_deref(), Some("/audio"));
    assert_eq!(first.log_time, Some(T0 + 20));
    assert!(first.file.ends_with("recording.mcap"));
}

#[test]
fn without_session_metadata_nothing_is_decoded_but_channels_are_counted() {
    let mut session = Session::new(WriteOptions::new(), None);
    session.message(GAZE, T0, &gaze(None));
    let replayed = replay_bytes(&session.finish().0);
    assert!(replayed.session.is_none());
    assert!(replayed.events.is_empty());
    assert_eq!(
        replayed.diagnostics(),
        [(DiagnosticKind::MissingSessionMetadata, 1)]
    );
    assert_eq!(replayed.stats.channels[GAZE].messages, 1);
}

#[test]
fn an_unusable_roster_is_reported() {
    for roster in ["p0,p0", "p0", "p0, p1"] {
        let mut session = Session::new(WriteOptions::new(), Some(roster));
        session.message(GAZE, T0, &gaze(None));
        let replayed = replay_bytes(&session.finish().0);
        assert!(replayed.session.is_none(), "{roster}");
        assert_eq!(replayed.diagnostics(), [(DiagnosticKind::BadRoster, 1)]);
    }
}

#[test]
fn the_session_is_found_with_or_without_summary_and_metadata_index() {
    let variants = [
        WriteOptions::new(),
        WriteOptions::new().emit_metadata_indexes(false),
        WriteOptions::new().emit_summary_records(false),
        WriteOptions::new().use_chunks(false),
    ];
    for options in variants {
        let mut session = Session::new(options, Some("a,b,c"));
        session.message(GAZE, T0, &gaze(Some("c")));
        let replayed = replay_bytes(&session.finish().0);
        assert_eq!(
            replayed.session.map(|s| s.participants),
            Some(vec!["a".to_owned(), "b".to_owned(), "c".to_owned()])
        );
        assert_eq!(replayed.events, vec![gaze_event(T0, Some(2))]);
        assert!(replayed.recording.diagnostics().is_empty());
    }
}

/// The bytes of a recording, counting what its readers read.
#[derive(Debug)]
struct Counted {
    bytes: Vec<u8>,
    read: std::sync::Arc<std::sync::atomic::AtomicU64>,
}

struct CountingReader {
    cursor: Cursor<Vec<u8>>,
    read: std::sync::Arc<std::sync::atomic::AtomicU64>,
}

impl std::io::Read for CountingReader {
    fn read(&mut self, out: &mut [u8]) -> std::io::Result<usize> {
        let read = self.cursor.read(out)?;
        (self.read).fetch_add(read as u64, std::sync::atomic::Ordering::Relaxed);
        Ok(read)
    }
}

impl std::io::Seek for CountingReader {
    fn seek(&mut self, to: std::io::SeekFrom) -> std::io::Result<u64> {
        self.cursor.seek(to)
    }
}

impl tgm::record::reader::RecordingBytes for Counted {
    fn size(&self) -> u64 {
        self.bytes.len() as u64
    }

    fn open(&self) -> std::io::Result<Box<dyn tgm::record::reader::ReadSeek>> {
        Ok(Box::new(CountingReader {
            cursor: Cursor::new(self.bytes.clone()),
            read: std::sync::Arc::clone(&self.read),
        }))
    }
}

/// A `tgm.session` record that no metadata index names, written after the chunks (a recording
/// whose facts were added at its end), is found by looking through the top-level records, and
/// the chunks it passes are skipped, not read: a ROS bag, which has no such record, would be
/// read whole each time its facts are looked for.
#[test]
fn an_unindexed_session_record_after_the_chunks_is_found_without_reading_them() {
    let options = WriteOptions::new()
        .compression(None)
        .emit_metadata_indexes(false);
    let mut session = Session::new(options, None);
    let noise = "x".repeat(1000);
    for second in 0..40 {
        for hundredth in 0..100 {
            let payload = format!("{{\"target\":null,\"padding\":\"{noise}\"}}");
            session.message(GAZE, T0 + second * SECOND + hundredth, &payload);
        }
        session.flush();
    }
    let metadata = BTreeMap::from([
        ("session_id".to_owned(), "late-facts".to_owned()),
        ("participants".to_owned(), "a,b".to_owned()),
    ]);
    session
        .writer
        .write_metadata(&Metadata {
            name: "tgm.session".into(),
            metadata,
        })
        .expect("metadata");
    let bytes = session.finish().0;
    let read = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let counted = std::sync::Arc::new(Counted {
        bytes: bytes.clone(),
        read: std::sync::Arc::clone(&read),
    });
    let recording = Recording::open_bytes(
        std::path::Path::new("late-facts.mcap"),
        counted,
        tgm::record::SessionSource::MetadataRecord,
    )
    .expect("open");
    let session = recording.session().expect("the session facts");
    assert_eq!(session.session_id, "late-facts");
    assert_eq!(session.participants, ["a", "b"]);
    // 4,000 messages of over 1 kB in 40 chunks: some 4 MB that opening has no need to read.
    let read = read.load(std::sync::atomic::Ordering::Relaxed);
    assert!(bytes.len() > 4_000_000, "{}", bytes.len());
    assert!(
        read < 400_000,
        "opening read {read} of {} bytes",
        bytes.len()
    );
}

#[test]
fn a_second_replay_gives_the_same_events_and_diagnostics() {
    let mut session = Session::new(WriteOptions::new(), Some("p0,p1"));
    session.message(GAZE, T0 + 2, &gaze(Some("p9"))).message(
        AUDIO,
        T0 + 1,
        &audio("p0", -10.0, true),
    );
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("twice.mcap");
    std::fs::write(&path, session.finish().0).expect("write");
    let mut recording = Recording::open(&path).expect("open");
    let mut first = Vec::new();
    let first_stats = recording.replay(|event| first.push(event));
    let first_diagnostics = recording.diagnostics().clone();
    let mut second = Vec::new();
    let second_stats = recording.replay(|event| second.push(event));
    assert_eq!(first, second);
    assert_eq!(first_stats, second_stats);
    assert_eq!(&first_diagnostics, recording.diagnostics());
    assert_eq!(
        recording
            .diagnostics()
            .count(DiagnosticKind::UnknownParticipant),
        1
    );
}

#[test]
fn a_file_that_is_not_mcap_is_reported_not_an_error() {
    let dir = tempfile::tempdir().expect("tempdir");
    for (name, content) in [
        ("empty.mcap", &b""[..]),
        ("text.mcap", &b"hello, world\n"[..]),
    ] {
        let path = dir.path().join(name);
        std::fs::write(&path, content).expect("write");
        let replayed = replay_file(&path);
        assert_eq!(replayed.diagnostics(), [(DiagnosticKind::NotMcap, 1)]);
        assert!(replayed.events.is_empty());
    }
    assert!(Recording::open(&dir.path().join("missing.mcap")).is_err());
}

// ---- A second writer: Python's `mcap` package ----

/// Runs `script` with python3; `None` (skipped, see `common::skip`) when python3 or its `mcap`
/// package is not available. CI installs it (`.ci/run`).
fn python(script: &str, args: &[&Path]) -> Option<()> {
    if !common::python_with(&["mcap", "lz4", "zstandard"]) {
        return None;
    }
    let output = Command::new("python3")
        .arg("-c")
        .arg(script)
        .args(args)
        .output()
        .expect("python3 runs");
    assert!(
        output.status.success(),
        "python failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    Some(())
}

const PYTHON_SESSION: &str = r#"
import json, sys
from mcap.writer import Writer, CompressionType

T0 = 1_700_000_000 * 10**9
with open(sys.argv[1], "wb") as stream:
    writer = Writer(stream, compression=CompressionType.LZ4, chunk_size=200)
    writer.start(profile="", library="python-test")
    writer.add_metadata("tgm.session", {"session_id": "py-1", "participants": "left,right", "site": "lab"})
    def channel(topic, schema):
        schema_id = writer.register_schema(schema, "jsonschema", b"{}")
        return writer.register_channel(topic, "json", schema_id)
    audio = channel("/mic", "tgm.AudioFeatures")
    gaze = channel("/gaze", "tgm.RobotGaze")
    action = channel("/act", "tgm.RobotAction")
    for frame in range(20):
        t = T0 + frame * 10_000_000
        for name in ("left", "right"):
            payload = {"participant": name, "energy": -20.0 - frame, "pitch": 100.0 + frame if name == "left" else None, "speaking": name == "left"}
            writer.add_message(audio, t, json.dumps(payload).encode(), t)
        if frame % 5 == 0:
            writer.add_message(gaze, t + 1, json.dumps({"target": "right"}).encode(), t + 1)
    writer.add_message(action, T0 + 150_000_000, json.dumps({"who": "group", "what": "topic", "utterance": "Next?"}).encode(), T0)
    writer.finish()
"#;

#[test]
fn a_session_written_by_python_mcap_reads_back_as_its_events() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("python.mcap");
    if python(PYTHON_SESSION, &[&path]).is_none() {
        return;
    }
    let replayed = replay_file(&path);
    let session = replayed.session.clone().expect("session facts");
    assert_eq!(session.session_id, "py-1");
    assert_eq!(session.participants, ["left", "right"]);
    assert_eq!(session.site.as_deref(), Some("lab"));
    let mut expected = Vec::new();
    for frame in 0..20u64 {
        let t = T0 + frame * 10_000_000;
        for node in 0..2 {
            expected.push(Event {
                log_time: t,
                kind: EventKind::Audio(AudioFrame {
                    participant: node,
                    energy: -20.0 - frame as f64,
                    pitch: (node == 0).then_some(100.0 + frame as f64),
                    speaking: node == 0,
                }),
            });
        }
        // The action shares 150 ms with frame 15's audio but was written after it: file order.
        if frame == 15 {
            expected.push(Event {
                log_time: T0 + 150_000_000,
                kind: EventKind::RobotAction(RobotAction {
                    who: Addressee::Group,
                    what: ActionKind::Topic,
                    utterance: Some("Next?".into()),
                }),
            });
        }
        if frame % 5 == 0 {
            expected.push(gaze_event(t + 1, Some(1)));
        }
    }
    assert_eq!(replayed.events, expected);
    assert!(
        replayed.recording.diagnostics().is_empty(),
        "{:?}",
        replayed.diagnostics()
    );
}

/// A file whose middle chunk has a message record with an absurd length *inside* compressed
/// data, with a CRC that matches (the case that made mcap 0.26's readers panic or abort).
const PYTHON_ABSURD_INNER_LENGTH: &str = r#"
import json, struct, sys, zlib
import lz4.frame, zstandard

MAGIC = b"\x89MCAP0\r\n"
def record(opcode, body):
    return struct.pack("<BQ", opcode, len(body)) + body
def string(s):
    b = s.encode()
    return struct.pack("<I", len(b)) + b
def message(channel, t, payload, length=None):
    body = struct.pack("<HIQQ", channel, 0, t, t) + payload
    return struct.pack("<BQ", 0x05, len(body) if length is None else length) + body
def chunk(compression, records, start, end):
    data = {"lz4": lambda d: lz4.frame.compress(d), "zstd": lambda d: zstandard.ZstdCompressor().compress(d)}[compression](records)
    body = struct.pack("<QQQI", start, end, len(records), zlib.crc32(records)) + string(compression) + struct.pack("<Q", len(data)) + data
    return record(0x06, body)

compression, path = sys.argv[1], sys.argv[2]
T0 = 1_700_000_000 * 10**9
gaze = lambda target: json.dumps({"target": target}).encode()
out = MAGIC + record(0x01, string("") + string("py-crafted"))
out += record(0x0C, string("tgm.session") + (lambda m: struct.pack("<I", len(m)) + m)(string("session_id") + string("x") + string("participants") + string("p0,p1")))
schema = record(0x03, struct.pack("<H", 1) + string("tgm.RobotGaze") + string("jsonschema") + struct.pack("<I", 2) + b"{}")
channel = record(0x04, struct.pack("<HH", 1, 1) + string("/gaze") + string("json") + struct.pack("<I", 0))
out += chunk(compression, schema + channel + message(1, T0 + 1, gaze("p0")), T0 + 1, T0 + 1)
bad = message(1, T0 + 2, gaze("p1"), length=1 << 62) + message(1, T0 + 3, gaze("p1"))
out += chunk(compression, bad, T0 + 2, T0 + 3)
out += chunk(compression, message(1, T0 + 4, gaze(None)), T0 + 4, T0 + 4)
out += record(0x0F, struct.pack("<I", 0))
out += record(0x02, struct.pack("<QQI", 0, 0, 0)) + MAGIC
open(path, "wb").write(out)
"#;

#[test]
fn an_absurd_record_length_inside_a_compressed_chunk_is_an_error_not_an_abort() {
    let dir = tempfile::tempdir().expect("tempdir");
    for compression in ["lz4", "zstd"] {
        let path: PathBuf = dir.path().join(format!("{compression}.mcap"));
        let compression_arg = PathBuf::from(compression);
        if python(PYTHON_ABSURD_INNER_LENGTH, &[&compression_arg, &path]).is_none() {
            return;
        }
        let replayed = replay_file(&path);
        assert_eq!(
            replayed.events,
            vec![gaze_event(T0 + 1, Some(0)), gaze_event(T0 + 4, None)],
            "{compression}"
        );
        assert_eq!(replayed.diagnostics(), [(DiagnosticKind::CorruptRecord, 1)]);
    }
}
