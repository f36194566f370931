"""Reference decoding of a recording by independent tools, as JSON Lines.

    python3 tests/peers/dump_recording.py RECORDING_PATH [--reader auto|rosbags|mcap|cross]

RECORDING_PATH is a ROS 1 bag (`*.bag`), a ROS 2 bag folder (with `metadata.yaml`), a ROS 2
bag's SQLite storage file alone (`*.db3`) or an MCAP file (`*.mcap`). Bags are read with
rosbags' AnyReader, using the definitions the bag carries
(or rosbags' bundled Noetic / Humble definitions when it carries none); MCAP files are read
with `mcap`'s reader and the decoder factories of mcap-ros1-support (genpy) and
mcap-ros2-support. `--reader rosbags` reads a ROS 2 `.mcap` file with rosbags instead, and
`--reader mcap` reads the `.mcap` inside a ROS 2 bag folder with the mcap readers, and
`--reader cross` reads a bag's records with rosbags but decodes each payload with the other
tools' decoders (genpy from mcap-ros1-support for ROS 1, mcap-ros2-support for CDR) from the
definition the bag carries: all three are for cross-checking one tool against another.

One JSON object per message, in recording (log time) order:

    {"topic": ..., "type": ..., "log_time": NS, "publish_time": NS, "fields": {...}}

`type` is spelled as the recording spells it (ROS 1: `pkg/Name`, ROS 2: `pkg/msg/Name`).
`publish_time` equals `log_time` where the format has none (bags). `fields` follows the
conventions lfdpipe's Parquet tables have when read back with pyarrow `to_pylist()`:

- a nested message is an object with its fields in definition order; constants are not fields;
- ROS 1 `time`/`duration` and ROS 2 `builtin_interfaces/Time`/`Duration` are one int of
  nanoseconds, sec * 1e9 + nanosec;
- fixed, variable and bounded arrays are lists, except arrays of `uint8`, `byte` and `char`,
  which are the bytes as a lowercase hex string;
- floats are floats, except NaN -> "nan", +inf -> "inf", -inf -> "-inf";
- ints are ints, in the range of their ROS type: ROS 1 `byte` is int8 and ROS 1 `char` is
  uint8 (the ROS 1 spec; genpy and rosbags agree); ROS 2 `byte` (octet) and `char` are uint8
  (rosidl maps `char` to uint8). The tools disagree on ROS 2: rosbags reads `byte` as int8,
  mcap-ros2-support reads `char` as int8; the value is brought into the uint8 range here;
- bools are bools, strings (bounded or not) are strings.

The module also gives the kind tree of each topic's message type (`Recording.topics`), which
check_ingest.py uses to check the Arrow types of lfdpipe's tables.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

# ---------------------------------------------------------------------------------------------
# Kind trees: one shape for the definitions of all three tools.
#   ("prim", name)            name in bool, int8..uint64, float32, float64, string
#   ("time",) ("duration",)
#   ("binary", size, bound)   uint8/byte/char array; size for T[N], bound for T[<=N]
#   ("array", elem, size)     fixed T[N]
#   ("seq", elem, bound)      variable T[] (bound None) or bounded T[<=N]
#   ("msg", typename, ((field, kind), ...))
# ---------------------------------------------------------------------------------------------

INT_BITS = {
    "int8": (8, True), "uint8": (8, False), "int16": (16, True), "uint16": (16, False),
    "int32": (32, True), "uint32": (32, False), "int64": (64, True), "uint64": (64, False),
}
PRIMS = {"bool", "float32", "float64", "string", *INT_BITS}
BINARY_ELEMS = {"uint8", "byte", "char"}
TIME_TYPES = {"builtin_interfaces/Time": ("time",), "builtin_interfaces/Duration": ("duration",)}


def _prim(name: str, ros: int) -> tuple:
    if name == "byte":
        return ("prim", "int8" if ros == 1 else "uint8")
    if name == "char":
        return ("prim", "uint8")
    if name not in PRIMS:
        raise ValueError(f"unknown primitive type {name!r}")
    return ("prim", name)


def short_type(name: str) -> str:
    """`pkg/msg/Name` -> `pkg/Name`."""
    parts = name.split("/")
    return f"{parts[0]}/{parts[-1]}" if len(parts) == 3 and parts[1] == "msg" else name


def kinds_rosbags(typestore, typename: str, ros: int) -> tuple:
    """Kind tree from a rosbags typestore (fielddefs)."""
    from rosbags.typesys.base import Nodetype

    def node(desc) -> tuple:
        nt, rest = desc
        if nt == Nodetype.BASE:
            return _prim(rest[0], ros)
        if nt == Nodetype.NAME:
            return msg(rest)
        elem_desc, size = rest
        if elem_desc[0] == Nodetype.BASE and elem_desc[1][0] in BINARY_ELEMS:
            if nt == Nodetype.ARRAY:
                return ("binary", size, None)
            return ("binary", None, size or None)
        elem = node(elem_desc)
        if nt == Nodetype.ARRAY:
            return ("array", elem, size)
        return ("seq", elem, size or None)

    def msg(name: str) -> tuple:
        if short_type(name) in TIME_TYPES:
            return TIME_TYPES[short_type(name)]
        _, fields = typestore.fielddefs[name]
        # rosbags gives a type without fields the placeholder member that CDR serializes for it
        # (one uint8); it is no field of the type, and lfdpipe has no column for it.
        return ("msg", name, tuple((fname, node(desc)) for fname, desc in fields
                                   if fname != PLACEHOLDER))

    return msg(typename)


PLACEHOLDER = "structure_needs_at_least_one_member"


def _parse_array_suffix(t: str) -> tuple[str, str | None]:
    if t.endswith("]"):
        base, _, dim = t[:-1].partition("[")
        return base, dim
    return t, None


def kinds_genpy(types: dict, typename: str) -> tuple:
    """Kind tree from genpy classes (`_slot_types`), as mcap-ros1-support generates them."""

    def node(t: str, pkg: str) -> tuple:
        base, dim = _parse_array_suffix(t)
        if dim is not None:
            size = int(dim) if dim else None
            if base in BINARY_ELEMS:
                return ("binary", size, None)
            elem = node(base, pkg)
            return ("array", elem, size) if size is not None else ("seq", elem, None)
        if base == "time":
            return ("time",)
        if base == "duration":
            return ("duration",)
        if base in PRIMS or base in BINARY_ELEMS:
            return _prim(base, 1)
        return msg(resolve(base, pkg))

    def resolve(name: str, pkg: str) -> str:
        if name in types:
            return name
        if name == "Header":
            return "std_msgs/Header"
        if f"{pkg}/{name}" in types:
            return f"{pkg}/{name}"
        raise KeyError(f"genpy: type {name!r} not generated")

    def msg(name: str) -> tuple:
        cls = types[name]
        pkg = name.split("/")[0]
        return ("msg", name, tuple((s, node(t, pkg)) for s, t in zip(cls.__slots__, cls._slot_types)))

    return msg(typename)


def kinds_mcap_ros2(schema_name: str, schema_text: str) -> tuple:
    """Kind tree from mcap-ros2-support's parse of a ros2msg schema (rosidl_adapter specs)."""
    from mcap_ros2._dynamic import _for_each_msgdef

    specs: dict[str, Any] = {}

    def collect(cur_name, short_name, spec):
        specs[cur_name] = spec
        specs[short_name] = spec

    _for_each_msgdef(schema_name, schema_text, collect)

    def node(ftype) -> tuple:
        if ftype.is_primitive_type():
            base = ftype.type
            if ftype.is_array and base in BINARY_ELEMS:
                if ftype.is_upper_bound:
                    return ("binary", None, ftype.array_size)
                return ("binary", ftype.array_size, None)
            elem = _prim(base, 2)
        else:
            elem = msg(f"{ftype.pkg_name}/{ftype.type}")
        if not ftype.is_array:
            return elem
        if ftype.array_size is not None and not ftype.is_upper_bound:
            return ("array", elem, ftype.array_size)
        return ("seq", elem, ftype.array_size if ftype.is_upper_bound else None)

    def msg(name: str) -> tuple:
        if short_type(name) in TIME_TYPES:
            return TIME_TYPES[short_type(name)]
        spec = specs[name] if name in specs else specs[short_type(name)]
        return ("msg", name, tuple((f.name, node(f.type)) for f in spec.fields))

    return msg(schema_name)


# ---------------------------------------------------------------------------------------------
# Values -> JSON, directed by the kind tree.
# ---------------------------------------------------------------------------------------------


def json_float(x: float):
    x = float(x)
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return x


def json_int(x, name: str) -> int:
    bits, signed = INT_BITS[name]
    v = int(x) & ((1 << bits) - 1)
    if signed and v >= 1 << (bits - 1):
        v -= 1 << bits
    return v


def _stamp_ns(v) -> int:
    sec = v.sec if hasattr(v, "sec") else v.secs
    nsec = v.nanosec if hasattr(v, "nanosec") else v.nsecs
    return int(sec) * 1_000_000_000 + int(nsec)


def _bytes_of(v) -> bytes:
    if isinstance(v, (bytes, bytearray, memoryview)):
        return bytes(v)
    if hasattr(v, "dtype"):  # numpy
        import numpy as np

        return np.asarray(v).astype(np.uint8).tobytes()
    return bytes(int(x) & 0xFF for x in v)


def to_json(kind: tuple, v):
    tag = kind[0]
    if tag == "prim":
        name = kind[1]
        if name == "bool":
            return bool(v)
        if name in INT_BITS:
            return json_int(v, name)
        if name in ("float32", "float64"):
            return json_float(v)
        return str(v)
    if tag in ("time", "duration"):
        return _stamp_ns(v)
    if tag == "binary":
        return _bytes_of(v).hex()
    if tag in ("array", "seq"):
        return [to_json(kind[1], x) for x in v]
    if tag == "msg":
        return {name: to_json(k, getattr(v, name)) for name, k in kind[2]}
    raise ValueError(f"bad kind {kind!r}")


# ---------------------------------------------------------------------------------------------
# Readers.
# ---------------------------------------------------------------------------------------------


@dataclass
class TopicInfo:
    topic: str
    type: str
    encoding: str  # "ros1" or "cdr", as MCAP names message encodings
    kind: tuple


class Recording:
    """A recording opened with the independent tools."""

    def __init__(self, path: str | Path, reader: str = "auto"):
        self.path = Path(path)
        p = self.path
        if p.is_dir():
            if not (p / "metadata.yaml").exists():
                raise SystemExit(f"{p}: a folder without metadata.yaml is no ROS 2 bag")
            self.format = "ros2bag"
            if reader == "mcap":
                mcaps = sorted(p.glob("*.mcap"))
                if len(mcaps) != 1:
                    raise SystemExit(f"{p}: --reader mcap needs exactly one .mcap in the bag")
                self.tool, self.source = "mcap", mcaps[0]
            else:
                self.tool, self.source = "rosbags", p
        elif p.suffix == ".bag":
            self.format, self.tool, self.source = "ros1bag", "rosbags", p
        elif p.suffix == ".db3":
            self.format, self.tool, self.source = "ros2bag", "rosbags", p
        elif p.suffix == ".mcap":
            self.format, self.source = "mcap", p
            self.tool = "rosbags" if reader == "rosbags" else "mcap"
        else:
            raise SystemExit(f"{p}: not a .bag, .mcap or ROS 2 bag folder")
        if reader == "cross":
            if self.format == "mcap":
                raise SystemExit(f"{p}: --reader cross is for bags")
            self.tool = "cross"
        self.topics: dict[str, TopicInfo] = {}
        if self.tool in ("rosbags", "cross"):
            self._open_rosbags()
        else:
            self._open_mcap()

    # rosbags -------------------------------------------------------------------------------
    def _open_rosbags(self):
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore

        self.ros = 1 if self.format == "ros1bag" else 2
        default = get_typestore(Stores.ROS1_NOETIC if self.ros == 1 else Stores.ROS2_HUMBLE)
        self._reader = AnyReader([self.source], default_typestore=default)
        self._reader.open()
        self._decoders = {}
        if self.tool == "cross":
            self._open_cross(default)
            return
        for c in self._reader.connections:
            if c.topic in self.topics:
                if self.topics[c.topic].type != self._type_name(c.msgtype):
                    raise SystemExit(f"topic {c.topic} has several types")
                continue
            self.topics[c.topic] = TopicInfo(
                c.topic,
                self._type_name(c.msgtype),
                "ros1" if self.ros == 1 else "cdr",
                kinds_rosbags(self._reader.typestore, c.msgtype, self.ros),
            )

    def _open_cross(self, default):
        """Decoders of the other tools, from the definition text each connection carries."""
        from mcap_ros1._vendor.genpy import dynamic as genpy_dynamic
        from mcap_ros2._dynamic import generate_dynamic as ros2_dynamic
        from rosbags.interfaces import MessageDefinitionFormat

        for c in self._reader.connections:
            name = self._type_name(c.msgtype)
            if c.msgdef.format == MessageDefinitionFormat.MSG:
                text = c.msgdef.data
            elif c.msgdef.format == MessageDefinitionFormat.NONE:  # bag without definitions
                text = default.generate_msgdef(c.msgtype, ros_version=self.ros)[0]
            else:
                raise SystemExit(f"{c.topic}: --reader cross needs .msg definitions")
            if self.ros == 1:
                types = genpy_dynamic.generate_dynamic(name, text)
                kind = kinds_genpy(types, name)

                def decode(raw, cls=types[name]):
                    m = cls()
                    m.deserialize(bytes(raw))
                    return m
            else:
                decode = ros2_dynamic(name, text)[name]
                kind = kinds_mcap_ros2(name, text)
            self._decoders[c.id] = decode
            if c.topic not in self.topics:
                self.topics[c.topic] = TopicInfo(c.topic, name, "ros1" if self.ros == 1 else "cdr",
                                                 kind)

    def _type_name(self, msgtype: str) -> str:
        return short_type(msgtype) if self.ros == 1 else msgtype

    def _messages_rosbags(self) -> Iterator[dict]:
        r = self._reader
        for conn, t, raw in r.messages():
            info = self.topics[conn.topic]
            if self.tool == "cross":
                msg = self._decoders[conn.id](bytes(raw))
            else:
                msg = r.deserialize(raw, conn.msgtype)
            yield {"topic": conn.topic, "type": info.type, "log_time": int(t),
                   "publish_time": int(t), "fields": to_json(info.kind, msg)}

    # mcap ----------------------------------------------------------------------------------
    def _open_mcap(self):
        from mcap.reader import make_reader
        from mcap_ros1._vendor.genpy import dynamic as genpy_dynamic
        from mcap_ros1.decoder import DecoderFactory as Ros1DecoderFactory
        from mcap_ros2.decoder import DecoderFactory as Ros2DecoderFactory

        self._file = open(self.source, "rb")
        self._reader = make_reader(
            self._file, decoder_factories=[Ros1DecoderFactory(), Ros2DecoderFactory()])
        summary = self._reader.get_summary()
        if summary is None:
            raise SystemExit(f"{self.source}: MCAP without a summary section")
        self._kinds: dict[int, tuple] = {}
        for cid, ch in sorted(summary.channels.items()):
            schema = summary.schemas[ch.schema_id]
            text = schema.data.decode()
            if ch.message_encoding == "ros1":
                kind = kinds_genpy(genpy_dynamic.generate_dynamic(schema.name, text), schema.name)
            elif ch.message_encoding == "cdr":
                kind = kinds_mcap_ros2(schema.name, text)
            else:
                raise SystemExit(f"{self.source}: unsupported message encoding {ch.message_encoding}")
            self._kinds[cid] = kind
            if ch.topic not in self.topics:
                self.topics[ch.topic] = TopicInfo(ch.topic, schema.name, ch.message_encoding, kind)
        self.ros = 1 if all(t.encoding == "ros1" for t in self.topics.values()) else 2

    def _messages_mcap(self) -> Iterator[dict]:
        for schema, channel, message, decoded in self._reader.iter_decoded_messages(
                log_time_order=True):
            yield {"topic": channel.topic, "type": schema.name, "log_time": int(message.log_time),
                   "publish_time": int(message.publish_time), "sequence": int(message.sequence),
                   "fields": to_json(self._kinds[channel.id], decoded)}

    def messages(self) -> Iterator[dict]:
        return self._messages_mcap() if self.tool == "mcap" else self._messages_rosbags()

    def close(self):
        if self.tool in ("rosbags", "cross"):
            self._reader.close()
        else:
            self._file.close()


def dump_messages(path, reader: str = "auto") -> list[dict]:
    rec = Recording(path, reader)
    try:
        return list(rec.messages())
    finally:
        rec.close()


def dumps(obj) -> str:
    return json.dumps(obj, ensure_ascii=False, allow_nan=False)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("recording")
    ap.add_argument("--reader", choices=["auto", "rosbags", "mcap", "cross"], default="auto")
    args = ap.parse_args(argv)
    rec = Recording(args.recording, args.reader)
    out = sys.stdout
    try:
        for m in rec.messages():
            out.write(dumps(m) + "\n")
    finally:
        rec.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
