"""Read a recording with Python's `mcap` reader and print, as JSON, what a test compares.

Usage: overlay_read.py FILE.mcap

Per topic: schema name, encoding and text, message count, and a SHA-256 over the topic's
payloads in log-time order; and every message of the `/tgm/` topics with its log time.
"""

import hashlib
import json
import sys

from mcap.reader import make_reader


def main():
    with open(sys.argv[1], "rb") as stream:
        reader = make_reader(stream)
        topics = {}
        tgm = []
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            topic = topics.setdefault(channel.topic, {
                "schema": schema.name if schema else None,
                "schema_encoding": schema.encoding if schema else None,
                "schema_text": schema.data.decode() if schema else None,
                "message_encoding": channel.message_encoding,
                "messages": 0,
                "sha256": hashlib.sha256(),
                "first_log_time": message.log_time,
                "last_log_time": message.log_time,
            })
            topic["messages"] += 1
            topic["sha256"].update(message.data)
            topic["last_log_time"] = message.log_time
            if channel.topic.startswith("/tgm/"):
                tgm.append([channel.topic, message.log_time, json.loads(message.data)])
    for topic in topics.values():
        topic["sha256"] = topic["sha256"].hexdigest()
    print(json.dumps({"topics": topics, "tgm": tgm}))


if __name__ == "__main__":
    main()
