//! Hostile and unusual inputs, driven through the binary: what is not a regular file, files whose
//! structure is valid but unusual, and files damaged on purpose. Each test writes or damages its
//! own input and works the expected result out from what it wrote.

mod common;

use common::{exit_code, fixture, stderr, stdout, tgm};
use std::io::Read;
use std::path::Path;
use std::process::{Child, Output, Stdio};
use std::time::{Duration, Instant};

/// Far beyond what any of these runs needs: reached only when the binary hangs.
const HANG_LIMIT: Duration = Duration::from_secs(120);

/// Runs `tgm` with `args`; a run still going after [`HANG_LIMIT`] is killed and fails the test.
fn run_bounded(args: &[&std::ffi::OsStr]) -> Output {
    let child = tgm()
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the tgm binary runs");
    wait_bounded(child, args)
}

fn wait_bounded(mut child: Child, args: &[&std::ffi::OsStr]) -> Output {
    // Drained as the run goes, so that a full pipe cannot stall it.
    let drain = |mut pipe: Box<dyn Read + Send>| {
        std::thread::spawn(move || {
            let mut bytes = Vec::new();
            pipe.read_to_end(&mut bytes).expect("reading tgm's output");
            bytes
        })
    };
    let stdout = drain(Box::new(child.stdout.take().expect("stdout")));
    let stderr = drain(Box::new(child.stderr.take().expect("stderr")));
    let started = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().expect("waiting for tgm") {
            break status;
        }
        if started.elapsed() > HANG_LIMIT {
            child.kill().expect("killing a hung tgm");
            let _ = child.wait();
            panic!("tgm {args:?} still ran after {HANG_LIMIT:?}: it hangs on this input");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    Output {
        status,
        stdout: stdout.join().expect("stdout"),
        stderr: stderr.join().expect("stderr"),
    }
}

fn mkfifo(path: &Path) {
    let status = std::process::Command::new("mkfifo")
        .arg(path)
        .status()
        .expect("mkfifo runs");
    assert!(status.success(), "mkfifo {}", path.display());
}

fn os<S: AsRef<std::ffi::OsStr> + ?Sized>(s: &S) -> &std::ffi::OsStr {
    s.as_ref()
}

#[test]
fn devices_and_fifos_are_refused_with_their_name_not_read_forever() {
    let dir = tempfile::tempdir().expect("tempdir");
    let fifo = dir.path().join("pipe.mcap");
    mkfifo(&fifo);
    for (input, what) in [
        (Path::new("/dev/zero"), "character device"),
        (Path::new("/dev/urandom"), "character device"),
        (fifo.as_path(), "FIFO"),
    ] {
        let name = input.display().to_string();
        let inspected = run_bounded(&[os("inspect"), input.as_os_str()]);
        assert_eq!(exit_code(&inspected), 1, "inspect {name}");
        let said = format!("{}{}", stdout(&inspected), stderr(&inspected));
        assert!(
            said.contains(&name) && said.contains(what),
            "inspect {name}: {said}"
        );
        assert!(!said.contains("0 bytes"), "inspect {name}: {said}");

        let out = dir.path().join("dataset");
        let converted = run_bounded(&[
            os("convert"),
            input.as_os_str(),
            os("--out"),
            out.as_os_str(),
        ]);
        assert_eq!(exit_code(&converted), 1, "convert {name}");
        let said = stderr(&converted);
        assert!(
            said.contains(&name) && said.contains(what),
            "convert {name}: {said}"
        );
        assert!(
            !out.exists(),
            "convert {name}: nothing is written before the refusal"
        );
    }
}

#[test]
fn a_fifo_met_in_a_folder_is_skipped_with_a_warning_and_a_symlink_to_a_file_is_read() {
    let dir = tempfile::tempdir().expect("tempdir");
    let inputs = dir.path().join("inputs");
    std::fs::create_dir(&inputs).expect("inputs folder");
    mkfifo(&inputs.join("a-pipe.mcap"));
    std::os::unix::fs::symlink(fixture("dyad.mcap"), inputs.join("dyad.mcap")).expect("symlink");
    let out = dir.path().join("dataset");
    let converted = run_bounded(&[
        os("convert"),
        inputs.as_os_str(),
        os("--out"),
        out.as_os_str(),
        os("--json"),
    ]);
    assert_eq!(exit_code(&converted), 0, "{}", stderr(&converted));
    let said = stderr(&converted);
    assert!(
        said.contains("a-pipe.mcap") && said.contains("FIFO"),
        "a warning names the FIFO: {said}"
    );
    let manifest: serde_json::Value =
        serde_json::from_str(&stdout(&converted)).expect("the manifest as JSON");
    let inputs = manifest["inputs"].as_array().expect("inputs");
    assert_eq!(inputs.len(), 1, "only the symlinked recording: {inputs:?}");
    assert_eq!(inputs[0]["session_id"], "sim-s1-g2");
    assert_eq!(inputs[0]["status"], "converted");

    // A symlink named explicitly is read too.
    let inspected = run_bounded(&[
        os("inspect"),
        dir.path().join("inputs/dyad.mcap").as_os_str(),
    ]);
    assert_eq!(exit_code(&inspected), 0, "{}", stdout(&inspected));
}

// ---- Files rewritten or damaged with Python's `mcap` package, an independent implementation ----

/// Rewrites a recording with Python's `mcap` writer (zstd chunks of 16 KiB; `none` compression
/// for the modes that patch chunk bytes), or damages it in place, and prints facts as JSON.
/// Modes: `copy`; `second_half_first` (the later half of the messages, by log time, written
/// before the earlier half, a chunk boundary between them); `quarters_back_to_front` (the
/// messages in four quarters of the session, the last quarter written first, each quarter as two
/// sets of chunks that overlap in time: its messages dealt to the two in turn, so every channel,
/// and every participant's audio, has messages in both); `a_block_twice` (the same, with the
/// third quarter's first set written again at the end, as a writer that flushed a chunk twice
/// would; `repeated` counts its messages); `one_at_zero` (the first message
/// moved to log time 0); `decade` (the later half moved ten years on); `topics_from_zero`
/// (each `tgm.Topic` index one less); `unknown_opcode` (uncompressed chunks, then one message
/// inside the middle chunk given opcode 0x42, with the chunk and data CRCs made to match);
/// `bad_first_chunk SIZE` (the source itself, its first chunk claiming SIZE bytes
/// uncompressed).
const PYTHON_REWRITE: &str = r#"
import json, struct, sys, zlib
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import Writer, CompressionType

source, target, mode = sys.argv[1], sys.argv[2], sys.argv[3]
TEN_YEARS = 10 * 365 * 86400 * 10**9

def chunk_messages(path):
    with open(path, "rb") as f:
        return [[r for r in breakup_chunk(c) if isinstance(r, Message)]
                for c in StreamReader(f, emit_chunks=True).records if isinstance(c, Chunk)]

if mode == "bad_first_chunk":
    data = bytearray(open(source, "rb").read())
    with open(source, "rb") as f:
        first = min(make_reader(f).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset)
    struct.pack_into("<Q", data, first.chunk_start_offset + 9 + 16, int(sys.argv[4]))
    open(target, "wb").write(data)
    with open(source, "rb") as f:
        summary = make_reader(f).get_summary()
    topics = {c.id for c in summary.channels.values() if summary.schemas[c.schema_id].name == "tgm.Topic"}
    chunks = chunk_messages(source)
    count_topics = lambda messages: sum(1 for m in messages if m.channel_id in topics)
    print(json.dumps({"lost": len(chunks[0]), "topics_lost": count_topics(chunks[0]),
                      "topics_kept": sum(count_topics(c) for c in chunks[1:])}))
    sys.exit()

with open(source, "rb") as f:
    reader = make_reader(f)
    summary = reader.get_summary()
    metadata = [(m.name, dict(m.metadata)) for m in reader.iter_metadata()]
    topics = {c.id for c in summary.channels.values() if summary.schemas[c.schema_id].name == "tgm.Topic"}
    messages = [(channel.id, m.log_time, m.publish_time, m.data) for _, channel, m in reader.iter_messages(log_time_order=True)]
first = messages[0][1]
half = len(messages) // 2
if mode == "one_at_zero":
    messages = [(messages[0][0], 0, 0, messages[0][3])] + messages[1:]
elif mode == "decade":
    messages = [(c, t + (TEN_YEARS if i >= half else 0), p, d) for i, (c, t, p, d) in enumerate(messages)]
elif mode == "topics_from_zero":
    def renumber(d):
        payload = json.loads(d)
        payload["index"] -= 1
        return json.dumps(payload).encode()
    messages = [(c, t, p, renumber(d) if c in topics else d) for c, t, p, d in messages]
compression = CompressionType.NONE if mode == "unknown_opcode" else CompressionType.ZSTD
with open(target, "wb") as stream:
    writer = Writer(stream, compression=compression, chunk_size=16 * 1024)
    writer.start(profile="tgm", library="python-rewrite")
    for name, entries in metadata:
        writer.add_metadata(name, entries)
    schemas = {s.id: writer.register_schema(s.name, s.encoding, s.data) for s in summary.schemas.values()}
    channels = {c.id: writer.register_channel(c.topic, c.message_encoding, schemas[c.schema_id], dict(c.metadata)) for c in summary.channels.values()}
    if mode == "second_half_first":
        blocks = [messages[half:], messages[:half]]
    elif mode in ("quarters_back_to_front", "a_block_twice"):
        span = messages[-1][1] - first + 1
        quarter = lambda t: min(3, (t - first) * 4 // span)
        blocks = [[m for i, m in enumerate(messages) if quarter(m[1]) == q and i % 2 == side]
                  for q in reversed(range(4)) for side in (0, 1)]
        if mode == "a_block_twice":
            blocks.append(blocks[2])
    else:
        blocks = [messages]
    for i, block in enumerate(blocks):
        if i > 0:
            writer.flush()
        for c, t, p, d in block:
            writer.add_message(channels[c], t, d, p)
    writer.finish()
facts = {"messages": len(messages), "first": first}
if mode == "a_block_twice":
    facts["repeated"] = len(blocks[2])

if mode == "unknown_opcode":
    data = bytearray(open(target, "rb").read())
    with open(target, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        indexes = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    chunk = indexes[len(indexes) // 2]
    body = chunk.chunk_start_offset + 9
    (compression_length,) = struct.unpack_from("<I", data, body + 28)
    records = body + 32 + compression_length + 8
    end = records + chunk.uncompressed_size
    position, seen = records, 0
    while position < end:
        opcode, length = data[position], struct.unpack_from("<Q", data, position + 1)[0]
        if opcode == 0x05:
            seen += 1
            if seen == 3:
                channel_id, _, log_time = struct.unpack_from("<HIQ", data, position + 9)
                data[position] = 0x42
                break
        position += 9 + length
    struct.pack_into("<I", data, body + 24, zlib.crc32(data[records:end]))
    # The data section CRC covers everything up to the Data End record's CRC field.
    summary_start = struct.unpack_from("<Q", data, len(data) - 8 - 20)[0]
    data_end = summary_start - 13
    if struct.unpack_from("<I", data, data_end + 9)[0] != 0:
        struct.pack_into("<I", data, data_end + 9, zlib.crc32(data[:data_end]))
    open(target, "wb").write(data)
    topic = summary.channels[channel_id].topic
    facts.update({"topic": topic, "log_time": log_time, "channel_messages": summary.statistics.channel_message_counts[channel_id]})
print(json.dumps(facts))
"#;

/// Whether Python's `mcap` is here (a visible skip without it, a failure in CI).
fn python_mcap_available() -> bool {
    common::python_with(&["mcap"])
}

fn python_rewrite(source: &Path, target: &Path, mode: &[&str]) -> serde_json::Value {
    let output = std::process::Command::new("python3")
        .args(["-c", PYTHON_REWRITE])
        .arg(source)
        .arg(target)
        .args(mode)
        .output()
        .expect("python3 runs");
    assert!(output.status.success(), "python: {}", stderr(&output));
    serde_json::from_slice(&output.stdout).expect("python prints JSON")
}

/// `tgm simulate` of one group of two, `minutes` long, with a topic every 20 s or so.
fn simulate(dir: &Path, minutes: &str) -> std::path::PathBuf {
    let output = run_bounded(&[
        os("simulate"),
        os("--out"),
        dir.as_os_str(),
        os("--groups"),
        os("2"),
        os("--minutes"),
        os(minutes),
        os("--topic-minutes"),
        os("0.3"),
        os("--seed"),
        os("21"),
    ]);
    assert_eq!(exit_code(&output), 0, "{}", stderr(&output));
    dir.join("sim-s21-g2.mcap")
}

fn inspect_json(path: &Path) -> (i32, serde_json::Value) {
    let output = run_bounded(&[os("inspect"), os("--json"), path.as_os_str()]);
    let report = serde_json::from_str(stdout(&output).trim()).expect("one JSON report");
    (exit_code(&output), report)
}

fn counts(report: &serde_json::Value) -> Vec<(String, u64)> {
    common::diagnostic_counts(report).into_iter().collect()
}

fn convert_one(input: &Path, out: &Path) -> (i32, serde_json::Value) {
    let output = run_bounded(&[
        os("convert"),
        input.as_os_str(),
        os("--out"),
        out.as_os_str(),
        os("--json"),
        os("--jobs"),
        os("1"),
    ]);
    let manifest = serde_json::from_str(&stdout(&output))
        .unwrap_or_else(|error| panic!("{error}: {} / {}", stdout(&output), stderr(&output)));
    (exit_code(&output), manifest)
}

/// The manifest's size and BLAKE3 of its one input are the whole file's, however the replay
/// read it (in order, chunk by chunk in start-time order, or resuming after damage): the hash is
/// taken from the replay's reads ([`tgm::storage::prefix_hash`]), so what they skip must still
/// be in it.
fn assert_input_hash(manifest: &serde_json::Value, input: &Path) {
    let bytes = std::fs::read(input).expect("input");
    let entry = &manifest["inputs"][0];
    assert_eq!(
        entry["size"].as_u64(),
        Some(bytes.len() as u64),
        "{}",
        input.display()
    );
    assert_eq!(
        entry["blake3"].as_str(),
        Some(blake3::hash(&bytes).to_hex().as_str()),
        "{}",
        input.display()
    );
}

fn table_bytes(dataset: &Path) -> Vec<Vec<u8>> {
    ["graphs.parquet", "nodes.parquet", "edges.parquet"]
        .iter()
        .map(|name| std::fs::read(dataset.join(name)).expect("table"))
        .collect()
}

#[test]
fn a_topic_numbered_from_zero_is_still_a_topic_boundary() {
    if !python_mcap_available() {
        return;
    }
    let dir = tempfile::tempdir().expect("tempdir");
    let simulated = simulate(dir.path(), "2");
    let from_one = dir.path().join("from-one.mcap");
    let from_zero = dir.path().join("from-zero.mcap");
    python_rewrite(&simulated, &from_one, &["copy"]);
    python_rewrite(&simulated, &from_zero, &["topics_from_zero"]);
    let (code, report) = inspect_json(&from_one);
    assert_eq!((code, counts(&report)), (0, vec![]));
    let topics = report["topics"].as_array().expect("topics").len() as u64;
    assert!(topics >= 3, "the session opens several topics: {topics}");

    // Every topic message disagrees with its count by one: a notice each, nothing lost.
    let (code, report) = inspect_json(&from_zero);
    assert_eq!(
        (code, counts(&report)),
        (0, vec![("informational_field".to_owned(), topics)])
    );
    assert_eq!(report["messages_read"], report["messages_used"]);
    let (code, one) = convert_one(&from_one, &dir.path().join("one"));
    assert_eq!(code, 0, "{one}");
    let (code, zero) = convert_one(&from_zero, &dir.path().join("zero"));
    assert_eq!(code, 0, "{zero}");
    assert_eq!(
        table_bytes(&dir.path().join("zero")),
        table_bytes(&dir.path().join("one")),
        "the same topics, so the same speech shares"
    );
}

/// Converts `mode`'s rewrite of a simulated minute and the plain copy: inspect and convert both
/// call the rewrite clean, and its decisions are the copy's except for the first `turn_frames`
/// after the jump in time, which holds the largest count the column can.
fn converts_across_a_jump_of_decades(mode: &str) {
    let dir = tempfile::tempdir().expect("tempdir");
    let simulated = simulate(dir.path(), "1");
    let original = dir.path().join("original.mcap");
    let jumped = dir.path().join("jumped.mcap");
    python_rewrite(&simulated, &original, &["copy"]);
    python_rewrite(&simulated, &jumped, &[mode]);
    let (code, report) = inspect_json(&jumped);
    assert_eq!(
        (code, counts(&report)),
        (0, vec![]),
        "inspect calls it clean"
    );
    let (code, manifest) = convert_one(&jumped, &dir.path().join("jumped"));
    assert_eq!(code, 0, "convert agrees with inspect: {manifest}");
    assert_eq!(manifest["inputs"][0]["status"], "converted", "{manifest}");
    let (code, _) = convert_one(&original, &dir.path().join("original"));
    assert_eq!(code, 0);
    let graphs = |name: &str| common::read_table(&dir.path().join(name).join("graphs.parquet"));
    let (jumped, original) = (graphs("jumped"), graphs("original"));
    for column in ["topic_index", "decision_index"] {
        assert_eq!(
            common::i32_column(&jumped, column),
            common::i32_column(&original, column),
            "{column}"
        );
    }
    // Decisions keep their log times; after the jump of `decade`, ten years later.
    const TEN_YEARS: i64 = 10 * 365 * 86_400 * 1_000_000_000;
    let times = |batch| common::i64_column(batch, "log_time");
    for (jumped, original) in times(&jumped).into_iter().zip(times(&original)) {
        let (jumped, original) = (jumped.expect("time"), original.expect("time"));
        assert!(jumped == original || jumped == original + TEN_YEARS);
    }
    // Decades of 100 ms frames are far more than 2^31 − 1.
    let frames = |batch| common::i32_column(batch, "turn_frames");
    let differing: Vec<(Option<i32>, Option<i32>)> = frames(&jumped)
        .into_iter()
        .zip(frames(&original))
        .filter(|(jumped, original)| jumped != original)
        .collect();
    assert_eq!(differing.len(), 1, "{differing:?}");
    assert_eq!(differing[0].0, Some(i32::MAX));
}

#[test]
fn a_message_at_log_time_zero_in_a_session_of_today_converts() {
    if python_mcap_available() {
        converts_across_a_jump_of_decades("one_at_zero");
    }
}

#[test]
fn a_session_spanning_ten_years_converts() {
    if python_mcap_available() {
        converts_across_a_jump_of_decades("decade");
    }
}

#[test]
fn a_message_whose_opcode_is_damaged_inside_an_intact_chunk_is_counted_as_lost() {
    if !python_mcap_available() {
        return;
    }
    let dir = tempfile::tempdir().expect("tempdir");
    let simulated = simulate(dir.path(), "1");
    let damaged = dir.path().join("damaged.mcap");
    let facts = python_rewrite(&simulated, &damaged, &["unknown_opcode"]);
    let total = facts["messages"].as_u64().expect("count");
    let (code, report) = inspect_json(&damaged);
    assert_eq!(code, 3, "a lost message is data loss: {report}");
    assert_eq!(report["messages_read"], total - 1);
    assert_eq!(
        counts(&report),
        [
            ("count_mismatch".to_owned(), 1),
            ("unknown_record".to_owned(), 1)
        ]
    );
    let mismatch = report["diagnostics"]
        .as_array()
        .expect("diagnostics")
        .iter()
        .find(|d| d["kind"] == "count_mismatch")
        .expect("count_mismatch");
    assert_eq!(mismatch["first"]["topic"], facts["topic"]);
    assert_eq!(mismatch["first"]["log_time"], facts["log_time"]);
}

#[test]
fn a_bad_first_chunk_costs_only_its_own_messages() {
    if !python_mcap_available() {
        return;
    }
    let dir = tempfile::tempdir().expect("tempdir");
    let simulated = simulate(dir.path(), "2");
    let (code, whole) = inspect_json(&simulated);
    assert_eq!(code, 0);
    let total = whole["messages_read"].as_u64().expect("count");
    for claimed in [1u64 << 32, 1u64 << 63] {
        let damaged = dir.path().join(format!("claims-{claimed}.mcap"));
        let facts = python_rewrite(
            &simulated,
            &damaged,
            &["bad_first_chunk", &claimed.to_string()],
        );
        let lost = facts["lost"].as_u64().expect("count");
        assert!(
            lost > 0 && lost < total,
            "later chunks hold the rest: {lost} of {total}"
        );
        let (code, report) = inspect_json(&damaged);
        assert_eq!(code, 3);
        // Topics after a lost one keep their payload's numbers, which now disagree with the
        // count: a notice each.
        let mut expected = vec![("corrupt_record".to_owned(), 1)];
        if facts["topics_lost"].as_u64() > Some(0) {
            let kept = facts["topics_kept"].as_u64().expect("count");
            expected.push(("informational_field".to_owned(), kept));
        }
        assert_eq!(counts(&report), expected, "{claimed}");
        assert_eq!(report["messages_read"], total - lost, "{claimed}");
        assert_eq!(report["messages_used"], total - lost, "{claimed}");
        let (code, manifest) = convert_one(&damaged, &dir.path().join(format!("out-{claimed}")));
        assert_eq!(code, 3, "{manifest}");
        assert_eq!(manifest["inputs"][0]["status"], "converted", "{manifest}");
        assert_input_hash(&manifest, &damaged);
    }
}

#[test]
fn chunks_written_out_of_log_time_order_read_like_the_same_file_in_order() {
    if !python_mcap_available() {
        return;
    }
    let dir = tempfile::tempdir().expect("tempdir");
    let simulated = simulate(dir.path(), "3");
    let in_order = dir.path().join("in-order.mcap");
    python_rewrite(&simulated, &in_order, &["copy"]);
    let (code, expected) = inspect_json(&in_order);
    assert_eq!((code, counts(&expected)), (0, vec![]));
    let (code, _) = convert_one(&in_order, &dir.path().join("in-order"));
    assert_eq!(code, 0);
    // Disjoint halves; and quarters back to front, each of two sets of chunks that overlap in
    // time, every channel's messages dealt to both (read in file order, every channel would step
    // back at each quarter; read chunk by chunk in start-time order without merging, at each
    // chunk of the other set).
    for mode in ["second_half_first", "quarters_back_to_front"] {
        let rewritten = dir.path().join(format!("{mode}.mcap"));
        let facts = python_rewrite(&simulated, &rewritten, &[mode]);
        let total = facts["messages"].as_u64().expect("count");
        let (code, mut report) = inspect_json(&rewritten);
        assert_eq!((code, counts(&report)), (0, vec![]), "{mode}: {report}");
        assert_eq!(report["messages_read"], total, "{mode}");
        assert_eq!(report["messages_used"], total, "{mode}");
        let duration = report["duration_s"].as_f64().expect("duration");
        assert!((179.0..=180.0).contains(&duration), "{mode}: {duration} s");
        // Everything else too: each channel's counts, times, rate and largest gap, the
        // decision points, topics and actions.
        report["file"] = expected["file"].clone();
        assert_eq!(report, expected, "{mode}");
        let (code, manifest) = convert_one(&rewritten, &dir.path().join(mode));
        assert_eq!(code, 0, "{mode}: {manifest}");
        assert_input_hash(&manifest, &rewritten);
        assert_eq!(
            table_bytes(&dir.path().join(mode)),
            table_bytes(&dir.path().join("in-order")),
            "{mode}"
        );
    }
}

/// A set of chunks written twice, in a file whose chunks overlap and are out of order: each of
/// its messages repeats a log time of its stream from an overlapping chunk, so the second copy is
/// a duplicate, and what is used is the session once.
#[test]
fn a_chunk_written_twice_among_overlapping_chunks_is_used_once() {
    if !python_mcap_available() {
        return;
    }
    let dir = tempfile::tempdir().expect("tempdir");
    let simulated = simulate(dir.path(), "2");
    let in_order = dir.path().join("in-order.mcap");
    let twice = dir.path().join("a-block-twice.mcap");
    python_rewrite(&simulated, &in_order, &["copy"]);
    let facts = python_rewrite(&simulated, &twice, &["a_block_twice"]);
    let total = facts["messages"].as_u64().expect("count");
    let repeated = facts["repeated"].as_u64().expect("repeated");
    assert!(repeated > 0);
    let (code, report) = inspect_json(&twice);
    assert_eq!(
        (code, counts(&report)),
        (3, vec![("duplicate_timestamp".to_owned(), repeated)]),
        "{report}"
    );
    assert_eq!(report["messages_read"], total + repeated);
    assert_eq!(report["messages_used"], total);
    let (code, _) = convert_one(&in_order, &dir.path().join("in-order"));
    assert_eq!(code, 0);
    let (code, manifest) = convert_one(&twice, &dir.path().join("twice"));
    assert_eq!(code, 3, "{manifest}");
    assert_eq!(manifest["inputs"][0]["status"], "converted", "{manifest}");
    assert_eq!(
        table_bytes(&dir.path().join("twice")),
        table_bytes(&dir.path().join("in-order"))
    );
}
