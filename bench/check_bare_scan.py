#!/usr/bin/env python3
"""Check that the bare scan counts what is in a file, and refuses a bad chunk CRC.

The expected figures never come from a reader:

- hand-built files (written here, byte by byte, to the MCAP spec: messages outside chunks, in
  uncompressed chunks, an empty payload) have known message counts and payload bytes; a copy with
  one chunk's CRC field altered must make every CRC-checking reader fail;
- `tgm simulate` sessions (zstd chunks, the real corpus layout) must give the per-schema message
  counts that the simulator's writer reports, and the payload bytes must agree between readers;
- the MCAP conformance suite (`tests/data/mcap-conformance`): each file's message count and
  payload bytes, from the record listing beside it.

Usage: python3 bench/check_bare_scan.py [--scan BIN] [--tgm BIN] [--conformance DIR]
"""

import argparse
import json
import pathlib
import struct
import subprocess
import sys
import tempfile
import zlib

ROOT = pathlib.Path(__file__).resolve().parent.parent
MAGIC = b"\x89MCAP0\r\n"
READERS = ("linear", "stream", "indexed")


# ---- a minimal MCAP writer (uncompressed), straight from the specification -----------------


def string(text):
    data = text.encode()
    return struct.pack("<I", len(data)) + data


def record(opcode, body):
    return struct.pack("<BQ", opcode, len(body)) + body


def header():
    return record(0x01, string("") + string("check_bare_scan"))


def schema(schema_id):
    return record(0x03, struct.pack("<H", schema_id) + string("tgm.Example") + string("jsonschema")
                  + struct.pack("<I", 2) + b"{}")


def channel(channel_id, schema_id):
    return record(0x04, struct.pack("<HH", channel_id, schema_id) + string("/example")
                  + string("json") + struct.pack("<I", 0))


def message(channel_id, sequence, log_time, payload):
    return record(0x05, struct.pack("<HIQQ", channel_id, sequence, log_time, log_time) + payload)


def chunk(records, start, end, crc=None):
    crc = zlib.crc32(records) if crc is None else crc
    body = (struct.pack("<QQQI", start, end, len(records), crc) + string("")
            + struct.pack("<Q", len(records)) + records)
    return record(0x06, body)


def finish(data):
    return data + record(0x0F, struct.pack("<I", 0)) + record(0x02, struct.pack("<QQI", 0, 0, 0)) \
        + MAGIC


def hand_built_files(folder):
    """(path, messages, payload bytes, should_fail) for each hand-built case."""
    payloads = [b"", b"{}", b'{"a":1}', b"x" * 300, b"y" * 70_000]
    cases = []

    # Messages outside chunks.
    data = MAGIC + header() + schema(1) + channel(1, 1)
    for sequence, payload in enumerate(payloads):
        data += message(1, sequence, 10 + sequence, payload)
    cases.append(("unchunked", finish(data), len(payloads), sum(map(len, payloads)), False))

    # Three uncompressed chunks, the schema and channel inside the first, one message outside.
    def chunked(bad_crc):
        data = MAGIC + header()
        inner = [schema(1) + channel(1, 1), b"", b""]
        for sequence, payload in enumerate(payloads):
            inner[sequence % 3] += message(1, sequence, 100 + sequence, payload)
        for index, records in enumerate(inner):
            crc = (zlib.crc32(records) ^ 0x1) if bad_crc and index == 1 else None
            data += chunk(records, 100, 200, crc)
        data += message(1, 99, 300, b"tail")
        return finish(data)

    total = sum(map(len, payloads)) + len(b"tail")
    cases.append(("chunked", chunked(False), len(payloads) + 1, total, False))
    cases.append(("chunked-bad-crc", chunked(True), None, None, True))
    written = []
    for name, data, messages, payload_bytes, should_fail in cases:
        path = folder / f"{name}.mcap"
        path.write_bytes(data)
        written.append((path, messages, payload_bytes, should_fail))
    return written


# ---- running the example --------------------------------------------------------------------


def scan(binary, reader, paths):
    result = subprocess.run([str(binary), "--reader", reader, *map(str, paths)],
                            capture_output=True, text=True, env={"RUST_BACKTRACE": "0"})
    if result.returncode != 0:
        return None, (result.stderr.strip().splitlines() or ["(no message)"])[-1]
    return json.loads(result.stdout), None


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scan", default=str(ROOT / "target/release/bare_scan"))
    parser.add_argument("--tgm", default=str(ROOT / "target/release/tgm"))
    parser.add_argument("--conformance", default=str(ROOT / "tests/data/mcap-conformance"))
    args = parser.parse_args()
    failures, passes = [], 0

    def expect(condition, text):
        nonlocal passes
        if condition:
            passes += 1
        else:
            failures.append(text)

    with tempfile.TemporaryDirectory() as scratch:
        folder = pathlib.Path(scratch)
        for path, messages, payload_bytes, should_fail in hand_built_files(folder):
            # The hand-built files have no summary, so the indexed reader cannot read them.
            for reader in ("linear", "stream"):
                report, error = scan(args.scan, reader, [path])
                if should_fail:
                    expect(report is None, f"{path.name} [{reader}]: a bad chunk CRC was accepted")
                else:
                    expect(report is not None and (report["messages"], report["payload_bytes"])
                           == (messages, payload_bytes),
                           f"{path.name} [{reader}]: got {report or error}, expected "
                           f"{messages} messages / {payload_bytes} bytes")

        simulated = folder / "simulated"
        listing = subprocess.run([args.tgm, "-q", "simulate", "--out", str(simulated), "--groups",
                                  "2,4", "--minutes", "1", "--seed", "5", "--json"],
                                 capture_output=True, text=True, check=True)
        sessions = json.loads(listing.stdout)["sessions"]
        paths = [pathlib.Path(session["mcap"]) for session in sessions]
        expected_messages = sum(sum(session["messages"].values()) for session in sessions)
        reports = {}
        for reader in READERS:
            report, error = scan(args.scan, reader, paths)
            reports[reader] = report
            expect(report is not None and report["messages"] == expected_messages,
                   f"simulated [{reader}]: got {report or error}, simulator wrote "
                   f"{expected_messages} messages")
        payloads = {reader: report["payload_bytes"] for reader, report in reports.items() if report}
        expect(len(set(payloads.values())) == 1, f"simulated: payload bytes differ: {payloads}")

    suite = sorted(pathlib.Path(args.conformance).rglob("*.mcap"))
    expect(suite, f"no conformance files in {args.conformance}")
    for path in suite:
        listing = json.loads(path.with_suffix(".json").read_text())
        records = [r for r in listing["records"] if r["type"] == "Message"]
        messages = len(records)
        payload_bytes = sum(len(dict(r["fields"])["data"]) for r in records)
        for reader in ("linear", "stream"):
            report, error = scan(args.scan, reader, [path])
            expect(report is not None and (report["messages"], report["payload_bytes"])
                   == (messages, payload_bytes), f"{path.name} [{reader}]: {report or error}")

    for failure in failures[:30]:
        print(failure)
    if len(failures) > 30:
        print(f"... and {len(failures) - 30} more")
    print(f"{passes} of {passes + len(failures)} checks passed")
    sys.exit(1 if failures else 0)


if __name__ == "__main__":
    main()
