"""Checks lfdpipe's ROS 1 bag reader and writer against rosbags, an independent implementation.

Used by tests/ros1bag_peers.rs:

    ros1bag_check.py read BAG...   print, as one JSON object keyed by path, what rosbags reads
                                   in each bag (our writer's)
    ros1bag_check.py write DIR     write DIR/{none,bz2,lz4}.bag with rosbags' writer, and
                                   DIR/expected.json with what they hold (for our reader)

A bag's content is summarized the same way on both sides: its connections (topic, ROS 1 type,
md5sum, definition) and, per message, [topic, time in ns, length, FNV-1a 64 digest], both
sorted, since rosbags yields messages by time and lfdpipe in file order.
"""

import json
import sys
from pathlib import Path

from rosbags.rosbag1 import Reader, Writer
from rosbags.typesys.msg import denormalize_msgtype


def fnv1a64(data: bytes) -> str:
    """FNV-1a, 64 bits: trivial to write in both languages, and plenty to tell bytes apart."""
    h = 0xCBF29CE484222325
    for b in data:
        h = ((h ^ b) * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF
    return f"{h:016x}"


def summary(connections, messages):
    """connections: (topic, type, md5sum, definition); messages: (topic, time, raw bytes)."""
    return {
        "connections": sorted([list(c) for c in connections]),
        "messages": sorted([topic, time, len(raw), fnv1a64(raw)] for topic, time, raw in messages),
    }


def read(paths):
    out = {}
    for path in paths:
        with Reader(Path(path)) as reader:
            connections = [
                (
                    c.topic,
                    # rosbags renames ROS 1 types to ROS 2 style (pkg/msg/Type); undo it.
                    denormalize_msgtype(c.msgtype),
                    c.digest,
                    getattr(c.msgdef, "data", c.msgdef),
                )
                for c in reader.connections
            ]
            messages = [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]
            result = summary(connections, messages)
            # From the chunk info records alone: checks our index, not just our chunks.
            result["message_count"] = reader.message_count
            result["topic_counts"] = {k: v.msgcount for k, v in sorted(reader.topics.items())}
            result["start_time"] = reader.start_time
            result["end_time"] = reader.end_time
            out[path] = result
    print(json.dumps(out))


# What rosbags writes: ROS 2 style type names go in (its writer insists), ROS 1 ones come out.
CONNECTIONS = [
    ("/imu", "sensor_msgs/msg/Imu", "6a62c6daae103f4ff57a132d6f95cec2",
     "std_msgs/Header header\ngeometry_msgs/Quaternion orientation\n"),
    ("/camera/image_raw", "sensor_msgs/msg/Image", "060021388200f6f0f447d0fcd9c64743",
     "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\nuint8[] data\n"),
    ("/heartbeat", "std_msgs/msg/Empty", "d41d8cd98f00b204e9800998ecf8427e", ""),
    ("/chatter", "std_msgs/msg/String", "992ce8a1687cec8c8bd883ec73ca41d1", "string data\n"),
]


def sample():
    """Deterministic (connection index, time ns, bytes): every topic, empty messages on
    /heartbeat, images of a few KiB, times at the edges of ROS time."""
    out = []
    for i in range(3000):
        conn = i % 4
        time = 1_650_000_000_000_000_000 + (i // 3) * 2_500_017
        if conn == 0:
            data = bytes((i * 31 + k) % 256 for k in range(40 + i % 23))
        elif conn == 1:
            data = bytes((i + k * k) % 256 for k in range(2000 + (i * 37) % 3000))
        elif conn == 2:
            data = b""
        else:
            data = f"hello {i}".encode()
        out.append((conn, time, data))
    out.append((3, 0, b"at the epoch"))
    out.append((3, (2**32 - 1) * 10**9 + 999_999_999, b"at the end of ROS time"))
    return out


def write(directory):
    directory = Path(directory)
    messages = sample()
    formats = {"none": None, "bz2": Writer.CompressionFormat.BZ2, "lz4": Writer.CompressionFormat.LZ4}
    for name, fmt in formats.items():
        writer = Writer(directory / f"{name}.bag")
        if fmt is not None:
            writer.set_compression(fmt)
        # Several chunks (rosbags closes one at 1 MiB by default).
        writer.chunk_threshold = 64 * 1024
        with writer:
            conns = []
            for i, (topic, msgtype, md5sum, msgdef) in enumerate(CONNECTIONS):
                extra = {"callerid": "/talker", "latching": 1} if i == 3 else {}
                conns.append(writer.add_connection(topic, msgtype, msgdef=msgdef, md5sum=md5sum, **extra))
            for conn, time, data in messages:
                writer.write(conns[conn], time, data)
    expected = summary(
        [(t, denormalize_msgtype(ty), md5, d) for t, ty, md5, d in CONNECTIONS],
        [(CONNECTIONS[c][0], t, raw) for c, t, raw in messages],
    )
    (directory / "expected.json").write_text(json.dumps(expected))
    print(f"wrote {len(formats)} bags of {len(messages)} messages to {directory}")


if __name__ == "__main__":
    if len(sys.argv) >= 3 and sys.argv[1] == "read":
        read(sys.argv[2:])
    elif len(sys.argv) == 3 and sys.argv[1] == "write":
        write(sys.argv[2])
    else:
        sys.exit(__doc__)
