"""Write a recording again, in real time, as a rig records it: for tests/replay.rs.

    live_writer.py SOURCE DESTINATION (unchunked | CHUNK_BYTES) SECONDS [--growth]

Reads SOURCE with Python's `mcap` reader and writes its first SECONDS of log time to
DESTINATION with Python's `mcap` writer (not tgm's): the `tgm.session` metadata record first,
then each message once the wall clock has come to its log time (counted from the first
message's), the file flushed after each, so that a reader following the file sees it grow as a
recording in progress does. `unchunked` writes message records one by one; a number makes
chunks of about that many bytes (uncompressed), written out whenever one fills. Before the
first message it prints one JSON line, `{"wall_start": <unix seconds>, "log_start": <ns>}`: the
wall-clock time at which the first message's log time came, from which the test works out when
each later log time came. With `--growth`, a line `{"readable_at": <unix seconds>, "through":
<ns>}` follows each time the file grows: from then on every message up to log time `through` is
in the file (in chunks, a message is readable only once its chunk is written out).
"""

import json
import sys
import time

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer


def main():
    source, destination, layout, seconds = sys.argv[1:5]
    growth = "--growth" in sys.argv[5:]
    until = float(seconds) * 1e9
    with open(source, "rb") as stream:
        reader = make_reader(stream)
        metadata = list(reader.iter_metadata())
        messages = list(reader.iter_messages(log_time_order=True))
    with open(destination, "wb") as out:
        chunked = layout != "unchunked"
        writer = Writer(
            out,
            use_chunking=chunked,
            chunk_size=int(layout) if chunked else 1024 * 1024,
            compression=CompressionType.NONE,
        )
        writer.start(profile="", library="tests/python/live_writer.py")
        for record in metadata:
            writer.add_metadata(record.name, record.metadata)
        out.flush()
        schemas, channels = {}, {}
        written = out.tell()
        log_start = messages[0][2].log_time
        wall_start = time.time() + 0.5
        print(json.dumps({"wall_start": wall_start, "log_start": log_start}), flush=True)
        for schema, channel, message in messages:
            offset = message.log_time - log_start
            if offset > until:
                break
            delay = wall_start + offset / 1e9 - time.time()
            if delay > 0:
                time.sleep(delay)
            if schema.id not in schemas:
                schemas[schema.id] = writer.register_schema(
                    schema.name, schema.encoding, schema.data
                )
            if channel.id not in channels:
                channels[channel.id] = writer.register_channel(
                    channel.topic, channel.message_encoding, schemas[schema.id], channel.metadata
                )
            writer.add_message(
                channels[channel.id],
                message.log_time,
                message.data,
                message.publish_time,
                message.sequence,
            )
            out.flush()
            if growth and out.tell() > written:
                written = out.tell()
                print(json.dumps({"readable_at": time.time(), "through": message.log_time}),
                      flush=True)
        writer.finish()


if __name__ == "__main__":
    main()
