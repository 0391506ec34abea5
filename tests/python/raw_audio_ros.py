"""Write a ROS 2 recording of two close-talk microphones as audio_common publishes them, for
tests/raw_audio.rs: an independent writer (Foxglove's `mcap-ros2-support` serialises the CDR),
so that tgm's AudioData decoding is checked against another implementation of the wire format.

The conversation: nobody for half a second, then `ann` speaks from 0.5 to 1.7 s, `bo` from 1.7
to 2.9 s (a 16 kHz voice of
harmonics of 140 Hz and 210 Hz, at -20 dBFS on the wearer's microphone, bled 25 dB down into
the other one, over a noise floor at -60 dBFS); a decision point (`std_msgs/msg/String`
"decision" on /rig/robot/events) at 1.6 s and at 3.1 s, to 3.2 s. Each microphone publishes 100 ms a
message, at the log time just after its last sample.

Layouts (the first argument):

- `bytes`: `audio_common_msgs/msg/AudioData` (`uint8[] data`, S16LE) on /mic/<id>/audio, and one
  `audio_common_msgs/msg/AudioInfo` on /mic/<id>/audio_info at the start;
- `typed`: the typed variant (`audio_common_msgs/msg/AudioStamped`: a header, then `audio` with
  `audio_data` holding `int16_data` among the other typed sequences, and `info` with `rate`
  and `channels`) on /mic/<id>/audio, stamped with the time just after the last sample.

Faults (further arguments, any of):

- `odd`: ann's message at 1.0 s holds one byte too many (not whole S16LE samples);
- `rate0`: bo's AudioInfo says a sample rate of 0;
- `channels0`: bo's AudioInfo says 0 channels;
- `stop`: ann's topic stops at 1.5 s;
- `gap`: ann's messages from 1.0 to 2.0 s are missing;
- `late`: bo's topic starts at 1.2 s.

Usage: python3 raw_audio_ros.py bytes|typed OUT.mcap [FAULT...]
"""

import math
import random
import struct
import sys

from mcap_ros2.writer import Writer

RATE = 16_000
BLOCK = 1600
SECONDS = 3.2
F0 = {"ann": 140.0, "bo": 210.0}
SPEAKS = {"ann": (0.5, 1.7), "bo": (1.7, 2.9)}
START = 1_700_000_000 * 10**9

AUDIO_DATA = "uint8[] data\n"
AUDIO_INFO = (
    "uint8 channels\nuint32 sample_rate\nstring sample_format\nuint32 bitrate\n"
    "string coding_format\n"
)
SEPARATOR = "=" * 80 + "\n"
AUDIO_STAMPED = (
    "std_msgs/Header header\naudio_common_msgs/Audio audio\n"
    + SEPARATOR
    + "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"
    + SEPARATOR
    + "MSG: audio_common_msgs/Audio\naudio_common_msgs/AudioData audio_data\n"
    + "audio_common_msgs/AudioInfo info\n"
    + SEPARATOR
    + "MSG: audio_common_msgs/AudioData\nfloat32[] float32_data\nint32[] int32_data\n"
    + "int16[] int16_data\nint8[] int8_data\nuint8[] uint8_data\n"
    + SEPARATOR
    + "MSG: audio_common_msgs/AudioInfo\nint32 format\nint32 channels\nint32 rate\nint32 chunk\n"
)
STRING = "string data\n"


def voice(f0, t):
    return sum(math.sin(2 * math.pi * k * f0 * t) / k for k in range(1, 8))


def microphones():
    """Both microphones' 16-bit samples, whole session."""
    rng = random.Random(16)
    level = 10 ** (-20 / 20) / math.sqrt(sum(1 / k**2 for k in range(1, 8)) / 2)
    bleed = 10 ** (-25 / 20)
    noise = 10 ** (-60 / 20)
    out = {"ann": [], "bo": []}
    for n in range(int(SECONDS * RATE)):
        t = n / RATE
        sources = {
            who: level * voice(F0[who], t) if SPEAKS[who][0] <= t < SPEAKS[who][1] else 0.0
            for who in F0
        }
        for mic in out:
            x = rng.gauss(0.0, noise)
            for who, source in sources.items():
                x += source if who == mic else bleed * source
            out[mic].append(max(-32768, min(32767, round(x * 32768))))
    return out


def main():
    layout, path, faults = sys.argv[1], sys.argv[2], set(sys.argv[3:])
    samples = microphones()
    with open(path, "wb") as output:
        writer = Writer(output)
        events = writer.register_msgdef("std_msgs/msg/String", STRING)
        if layout == "bytes":
            data = writer.register_msgdef("audio_common_msgs/msg/AudioData", AUDIO_DATA)
            info = writer.register_msgdef("audio_common_msgs/msg/AudioInfo", AUDIO_INFO)
            for who in samples:
                rate = 0 if (who == "bo" and "rate0" in faults) else RATE
                channels = 0 if (who == "bo" and "channels0" in faults) else 1
                writer.write_message(
                    f"/mic/{who}/audio_info",
                    info,
                    {
                        "channels": channels,
                        "sample_rate": rate,
                        "sample_format": "S16LE",
                        "bitrate": 16 * RATE,
                        "coding_format": "wave",
                    },
                    log_time=START,
                    publish_time=START,
                )
        else:
            stamped = writer.register_msgdef("audio_common_msgs/msg/AudioStamped", AUDIO_STAMPED)
        decisions = [int(1.6e9), int(3.1e9)]
        for block in range(int(SECONDS * RATE) // BLOCK):
            end = START + (block + 1) * BLOCK * 10**9 // RATE
            while decisions and START + decisions[0] <= end:
                at = START + decisions.pop(0)
                writer.write_message(
                    "/rig/robot/events", events, {"data": "decision"}, log_time=at, publish_time=at
                )
            seconds = (block + 1) * BLOCK / RATE
            for who, values in samples.items():
                chunk = values[block * BLOCK : (block + 1) * BLOCK]
                if who == "ann" and "stop" in faults and seconds > 1.5:
                    continue
                if who == "ann" and "gap" in faults and 1.0 < seconds <= 2.0:
                    continue
                if who == "bo" and "late" in faults and seconds <= 1.2:
                    continue
                if layout == "bytes":
                    raw = struct.pack(f"<{len(chunk)}h", *chunk)
                    if who == "ann" and "odd" in faults and seconds == 1.0:
                        raw += b"\x00"
                    message = {"data": raw}
                    schema = data
                else:
                    message = {
                        "header": {
                            "stamp": {"sec": end // 10**9, "nanosec": end % 10**9},
                            "frame_id": who,
                        },
                        "audio": {
                            "audio_data": {
                                "float32_data": [],
                                "int32_data": [],
                                "int16_data": chunk,
                                "int8_data": [],
                                "uint8_data": [],
                            },
                            "info": {"format": 8, "channels": 1, "rate": RATE, "chunk": BLOCK},
                        },
                    }
                    schema = stamped
                # The log time is a transport delay after the stamp, as on a real rig.
                log_time = end + 3_000_000
                writer.write_message(
                    f"/mic/{who}/audio", schema, message, log_time=log_time, publish_time=end
                )
        writer.finish()


if __name__ == "__main__":
    main()
