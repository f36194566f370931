"""Compare lfdpipe's tables of the JSON and protobuf MCAP fixtures with the messages as the
`mcap` reader and Google's `protobuf` package decode them.

    python3 tests/peers/check_json_protobuf.py RECORDING.mcap OUT_DIR
"""

import base64
import datetime as dt
import json
import sys
from pathlib import Path

import pyarrow.parquet as pq
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf.json_format import MessageToDict
from mcap.reader import make_reader

recording, out = Path(sys.argv[1]), Path(sys.argv[2])
inv = pq.read_table(out / "inventory.parquet").to_pylist()
tables = {row["topic"]: pq.read_table(out / row["path"]).to_pylist() for row in inv}
failures = []


def ns(v):
    """A timestamp (pyarrow gives datetime or int) as int ns since the epoch."""
    if v is None or isinstance(v, int):
        return v
    return int(v.timestamp()) * 1_000_000_000 + v.microsecond * 1000 + getattr(v, "nanosecond", 0)


def rfc3339_ns(s):
    head, _, frac = s.rstrip("Z").partition(".")
    secs = int(dt.datetime.fromisoformat(head).replace(tzinfo=dt.timezone.utc).timestamp())
    return secs * 1_000_000_000 + int((frac + "000000000")[:9])


def protobuf_reference(schema, data):
    fds = descriptor_pb2.FileDescriptorSet.FromString(schema.data)
    pool = descriptor_pool.DescriptorPool()
    for f in fds.file:
        pool.Add(f)
    cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))
    d = MessageToDict(cls.FromString(data), preserving_proto_field_name=True, always_print_fields_with_no_presence=True)
    return cls, d


def normalise_ours_protobuf(row, desc):
    """Our row in MessageToDict's conventions."""
    out = {}
    for f in desc.fields:
        v = row.get(f.name)
        if f.message_type is not None and f.message_type.GetOptions().map_entry:
            v = {k: val for k, val in (v or [])}
        elif f.message_type is not None and f.message_type.full_name == "google.protobuf.Timestamp":
            v = ns(v)
        out[f.name] = v
    return out


def normalise_theirs_protobuf(d, desc):
    out = {}
    for f in desc.fields:
        v = d.get(f.name)
        if f.type in (f.TYPE_INT64, f.TYPE_UINT64, f.TYPE_SINT64, f.TYPE_FIXED64, f.TYPE_SFIXED64) and v is not None:
            v = int(v)
        if f.message_type is not None and f.message_type.full_name == "google.protobuf.Timestamp" and v is not None:
            v = rfc3339_ns(v)
        if f.message_type is not None and f.message_type.GetOptions().map_entry:
            v = v or {}
        out[f.name] = v
    return out


with open(recording, "rb") as fh:
    reader = make_reader(fh)
    seen = {}
    for schema, channel, message in reader.iter_messages():
        k = seen.get(channel.topic, 0)
        seen[channel.topic] = k + 1
        rows = tables.get(channel.topic)
        if rows is None or k >= len(rows):
            failures.append(f"{channel.topic}: message {k} missing from lfdpipe's table")
            continue
        ours = rows[k]
        if ns(ours["log_time"]) != message.log_time or ns(ours["publish_time"]) != message.publish_time:
            failures.append(f"{channel.topic}[{k}]: times differ")
        if ours.get("sequence") != message.sequence:
            failures.append(f"{channel.topic}[{k}]: sequence {ours.get('sequence')} != {message.sequence}")
        if channel.message_encoding == "protobuf":
            cls, theirs = protobuf_reference(schema, message.data)
            a, b = normalise_ours_protobuf(ours, cls.DESCRIPTOR), normalise_theirs_protobuf(theirs, cls.DESCRIPTOR)
        else:
            b = json.loads(message.data)
            a = {key: ours.get(key) for key in ours if key not in ("log_time", "publish_time", "sequence")}
            b = {key: b.get(key) for key in a}
        if a != b:
            failures.append(f"{channel.topic}[{k}]: ours {a} theirs {b}")
    for topic, rows in tables.items():
        if len(rows) != seen.get(topic, 0):
            failures.append(f"{topic}: {len(rows)} rows, {seen.get(topic, 0)} messages")

for f in failures:
    print("FAIL", f)
if failures:
    sys.exit(1)
print(f"check_json_protobuf: {recording} agrees with lfdpipe's output ({sum(seen.values())} messages)")
