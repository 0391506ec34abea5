#!/usr/bin/env python3
"""Rewrite an MCAP recording with Python's `mcap` writer, re-serializing every JSON payload.

Usage: python_writer.py --layout compact|spaced IN.mcap OUT.mcap

The content stays the same: schemas, channels, metadata and attachments in file order, every
message with its channel, times and sequence number, and every payload parsed with `json.loads`
and written again with `json.dumps` in one of two layouts:

- `compact`: `separators=(",", ":")`, the layout tgm's simulator writes;
- `spaced`: `json.dumps`' default separators (`", "` and `": "`), what a Python recorder that
  does not think about it writes.

Numbers keep their value to the bit (both writers print the shortest text that reads back to
the same double), so a conversion of the rewritten file yields the same tables. Only the
container differs from tgm's own writer: the Python library's chunking (zstd, 1 MiB chunks,
the library's defaults), its indexes and its summary. The benchmark (`bench/bench.py`) uses this
for its corpus "from another writer" (issue 12).
"""

import argparse
import json
import sys

from mcap.records import Attachment, Channel, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import Writer

LAYOUTS = {"compact": (",", ":"), "spaced": (", ", ": ")}


def rewrite(source, target, separators):
    """Copies `source` to `target` record by record; returns the number of messages and of
    payload bytes written."""
    schemas = {}
    channels = {}
    encodings = {}
    messages = 0
    payload_bytes = 0
    writer = Writer(target)
    started = False
    for record in StreamReader(source).records:
        if isinstance(record, Header):
            writer.start(profile=record.profile)
            started = True
        elif not started:
            raise ValueError("the first record is not a header")
        elif isinstance(record, Schema):
            if record.id not in schemas:
                schemas[record.id] = writer.register_schema(record.name, record.encoding,
                                                            record.data)
        elif isinstance(record, Channel):
            encodings[record.id] = record.message_encoding
            if record.id not in channels:
                channels[record.id] = writer.register_channel(
                    record.topic, record.message_encoding, schemas.get(record.schema_id, 0),
                    dict(record.metadata))
        elif isinstance(record, Message):
            data = record.data
            if encodings[record.channel_id] == "json":
                data = json.dumps(json.loads(data), separators=separators).encode()
            writer.add_message(channels[record.channel_id], record.log_time, data,
                               record.publish_time, record.sequence)
            messages += 1
            payload_bytes += len(data)
        elif isinstance(record, Metadata):
            writer.add_metadata(record.name, dict(record.metadata))
        elif isinstance(record, Attachment):
            writer.add_attachment(record.create_time, record.log_time, record.name,
                                  record.media_type, record.data)
    writer.finish()
    return messages, payload_bytes


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--layout", choices=sorted(LAYOUTS), required=True)
    parser.add_argument("source")
    parser.add_argument("target")
    args = parser.parse_args()
    with open(args.source, "rb") as source, open(args.target, "wb") as target:
        messages, payload_bytes = rewrite(source, target, LAYOUTS[args.layout])
    print(json.dumps({"layout": args.layout, "messages": messages,
                      "payload_bytes": payload_bytes}))


if __name__ == "__main__":
    sys.exit(main())
