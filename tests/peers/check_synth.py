"""Check `lfdpipe synth` recordings with independent tools against the simulator's values.

    python3 tests/peers/check_synth.py EXPECTED_JSON

EXPECTED_JSON is written by tests/synth_recordings.rs from lfdpipe's library (the simulator,
not the recordings):

    {"format": "mcap" | "ros1" | "ros2-db3" | "ros2-mcap",
     "recordings": [{"path": ..., "messages": [{"topic", "type", "log_time", "publish_time",
                                                 "fields"}, ...]}, ...]}

with `fields` in the conventions of dump_recording.py (times as int ns, nested messages as
objects). Every recording is opened with two independent readers (see READERS):

- `.mcap`: the `mcap` reader with mcap-ros2-support's decoder, and rosbags' AnyReader;
- ROS 1 `.bag`: rosbags' AnyReader, and genpy (from mcap-ros1-support) on the raw payloads;
- ROS 2 bag folder (db3): rosbags' AnyReader, and mcap-ros2-support's decoder on the payloads;
- ROS 2 bag folder (mcap): rosbags' AnyReader, and the `mcap` reader on the `.mcap` inside.

Both decode with the definitions the recording carries (custom lfdpipe_msgs types need them).
Every message is compared with the expected one, floats exactly (same type, same bits). For
ROS 1 bags the md5sum of every connection must equal the one rosbags computes from the bag's
definition and, for standard types, the one of rosbags' bundled Noetic definitions; for ROS 2
recordings the standard types' definitions must have the fields of rosbags' bundled Humble
ones. Exits 1 with the first differences; prints "synth peer checks passed" otherwise.
"""

from __future__ import annotations

import json
import math
import struct
import sys
from pathlib import Path

sys.dont_write_bytecode = True  # no __pycache__ in the tree
sys.path.insert(0, str(Path(__file__).resolve().parent))
import dump_recording as dr  # noqa: E402

READERS = {
    "mcap": ["mcap", "rosbags"],
    "ros1": ["auto", "cross"],
    "ros2-db3": ["auto", "cross"],
    "ros2-mcap": ["auto", "mcap"],
}
STANDARD_PKGS = ("std_msgs", "geometry_msgs", "builtin_interfaces")
MAX_REPORTED = 10


def same(a, b, path: str, errors: list[str]) -> None:
    """Exact equality: floats by their bits, ints as ints, no silent int/float mixing."""
    if isinstance(a, float) or isinstance(b, float):
        ok = (isinstance(a, float) and isinstance(b, float)
              and (struct.pack("<d", a) == struct.pack("<d", b) or (math.isnan(a) and math.isnan(b))))
        if not ok:
            errors.append(f"{path}: {a!r} (recording) != {b!r} (simulator)")
    elif isinstance(a, dict) and isinstance(b, dict):
        if list(a) != list(b):
            errors.append(f"{path}: fields {list(a)} (recording) != {list(b)} (simulator)")
            return
        for k in a:
            same(a[k], b[k], f"{path}.{k}", errors)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            errors.append(f"{path}: {len(a)} elements (recording) != {len(b)} (simulator)")
            return
        for i, (x, y) in enumerate(zip(a, b)):
            same(x, y, f"{path}[{i}]", errors)
    elif type(a) is not type(b) or a != b:
        errors.append(f"{path}: {a!r} (recording) != {b!r} (simulator)")


def order(msgs: list[dict]) -> list[dict]:
    # Several topics share a time stamp; readers may order those differently.
    return sorted(msgs, key=lambda m: (m["log_time"], m["topic"]))


def check_messages(path: Path, reader: str, expected: list[dict], errors: list[str]) -> int:
    got = order(dr.dump_messages(path, reader))
    want = order(expected)
    where = f"{path.name} [{reader if reader != 'auto' else 'rosbags'}]"
    if len(got) != len(want):
        errors.append(f"{where}: {len(got)} messages (recording) != {len(want)} (simulator)")
        return 0
    for i, (g, w) in enumerate(zip(got, want)):
        for key in ("topic", "type", "log_time", "publish_time"):
            if g[key] != w[key]:
                errors.append(f"{where} message {i}: {key} {g[key]!r} (recording) != {w[key]!r} (simulator)")
        same(g["fields"], w["fields"], f"{where} message {i} {w['topic']}", errors)
    return len(got)


def check_ros1_md5(path: Path, errors: list[str]) -> int:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    noetic = get_typestore(Stores.ROS1_NOETIC)
    n = 0
    with AnyReader([path]) as r:
        for c in r.connections:
            own = get_typestore(Stores.EMPTY)
            own.register(get_types_from_msg(c.msgdef.data, c.msgtype))
            computed = own.generate_msgdef(c.msgtype)[1]
            if c.digest != computed:
                errors.append(f"{path.name} {c.topic}: md5sum {c.digest} != {computed} (rosbags, from the bag's definition)")
            if c.msgtype.startswith(STANDARD_PKGS):
                official = noetic.generate_msgdef(c.msgtype)[1]
                if c.digest != official:
                    errors.append(f"{path.name} {c.topic}: md5sum {c.digest} != {official} (rosbags' Noetic {c.msgtype})")
            n += 1
    return n


def check_ros2_definitions(path: Path, errors: list[str]) -> int:
    """The standard types a ROS 2 recording defines have the fields of rosbags' Humble ones."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    humble = get_typestore(Stores.ROS2_HUMBLE)
    n = 0
    with AnyReader([path]) as r:
        for name, (_, fields) in r.typestore.fielddefs.items():
            if not name.startswith(STANDARD_PKGS):
                continue
            theirs = humble.fielddefs[name][1]
            if [f[0] for f in fields] != [f[0] for f in theirs] or repr(fields) != repr(theirs):
                errors.append(f"{path.name}: {name} fields {fields} != Humble {theirs}")
            n += 1
    return n


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print(__doc__)
        return 2
    expected_path = Path(argv[1])
    spec = json.loads(expected_path.read_text())
    fmt = spec["format"]
    errors: list[str] = []
    messages = md5s = defs = 0
    for rec in spec["recordings"]:
        path = Path(rec["path"])
        for reader in READERS[fmt]:
            messages += check_messages(path, reader, rec["messages"], errors)
        if fmt == "ros1":
            md5s += check_ros1_md5(path, errors)
        elif path.is_dir() or path.suffix == ".mcap":
            defs += check_ros2_definitions(path, errors)
    if errors:
        print(f"{len(errors)} difference(s); the first {min(len(errors), MAX_REPORTED)}:")
        for e in errors[:MAX_REPORTED]:
            print("  " + e)
        return 1
    print(f"synth peer checks passed: {fmt}, {len(spec['recordings'])} recording(s), {messages} messages "
          f"with readers {READERS[fmt]}, {md5s} md5sums, {defs} standard definitions")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
