"""Write the fuzz crate's definitions (fuzz/defs/) and seed corpora (fuzz/corpus/) from the
ingest fixtures, deterministically.

    python3 fuzz/make_seeds.py

Needs the `mcap` Python package with zstd/lz4 support (tests/peers/requirements.txt).

* defs/ros1/*.msg, defs/ros2/*.msg: the full definitions the fixtures carry (ros1_zstd.mcap,
  ros2_unchunked.mcap) for seven of their types, plus a hand-written `fuzz_msgs/Edge` (empty
  messages, zero-length and bounded arrays, nested arrays). The decoder targets compile them in.
* corpus/ros1bag, corpus/mcap: the fixture recordings themselves.
* corpus/ros1_decode, corpus/cdr_decode: real payloads of those types, framed the way the
  targets read their input (see `frames_ros1` / `frames_cdr` in src/lib.rs).
* corpus/msg_parser: the definition texts, root package renamed to `pkg`.
"""

from __future__ import annotations

import hashlib
import shutil
import struct
from pathlib import Path

from mcap.reader import make_reader

FUZZ = Path(__file__).resolve().parent
FIX = FUZZ.parent / "fixtures" / "recordings"
SEP = "=" * 80

# Selector order: byte 0 of a decoder input picks DEFS[byte % len(DEFS)]. Must match
# src/lib.rs (ROS1_DEFS, ROS2_DEFS).
DEFS = [
    ("all_types", "lfdpipe_test/AllTypes"),
    ("tf_message", "tf2_msgs/TFMessage"),
    ("laser_scan", "sensor_msgs/LaserScan"),
    ("point_cloud2", "sensor_msgs/PointCloud2"),
    ("image", "sensor_msgs/Image"),
    ("odometry", "nav_msgs/Odometry"),
    ("string", "std_msgs/String"),
    ("edge", "fuzz_msgs/Edge"),
]

EDGE = {
    1: f"""\
# fuzz_msgs/Edge (ROS 1): an empty message, a message holding only an empty one (no bytes
# on the wire) and a fixed array of it, a bounded array, time/duration arrays, arrays of a
# nested message, zero-length fixed arrays. (`Empty[]` and `Empty[2]` would belong here too,
# but they hit known bug DEC-3, fuzz/README.md.)
Empty e
Wrap w
Wrap[2] ws
Header header
uint8[0] z
float64[0] zf
int32[<=3] b
duration[] d
time[2] t
bool[2] flags
Inner[] inners
{SEP}
MSG: fuzz_msgs/Empty
{SEP}
MSG: fuzz_msgs/Wrap
Empty e
{SEP}
MSG: fuzz_msgs/Inner
Empty e
byte[] i8s
uint16[2] u16s
string[] names
{SEP}
MSG: std_msgs/Header
uint32 seq
time stamp
string frame_id
""",
    2: f"""\
# fuzz_msgs/Edge (ROS 2): an empty message (one placeholder byte in CDR), a message holding
# only an empty one and a fixed array of it, bounded arrays and strings, duration arrays,
# arrays of a nested message, zero-length fixed arrays. (`Empty[]` and `Empty[2]` would
# belong here too, but they hit known bug DEC-3, fuzz/README.md.)
Empty e
Wrap w
Wrap[2] ws
std_msgs/Header header
uint8[0] z
float64[0] zf
int32[<=3] b
string<=4 s
string<=3[<=2] bs
builtin_interfaces/Duration[] d
bool[2] flags
Inner[] inners
{SEP}
MSG: fuzz_msgs/Empty
{SEP}
MSG: fuzz_msgs/Wrap
Empty e
{SEP}
MSG: fuzz_msgs/Inner
Empty e
int8[] i8s
uint16[2] u16s
string[] names
{SEP}
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
""",
}


class Enc:
    """A tiny ROS 1 / CDR (XCDR1, little endian) encoder for the Edge seeds."""

    def __init__(self, cdr: bool):
        self.cdr = cdr
        self.b = bytearray()

    def align(self, n: int):
        if self.cdr:
            while len(self.b) % n:
                self.b.append(0)

    def p(self, fmt: str, *v):
        self.align(struct.calcsize(fmt))
        self.b += struct.pack("<" + fmt, *v)

    def u32(self, v):
        self.p("I", v)

    def time(self, sec, nsec, signed=False):
        self.p("i" if signed else "I", sec)
        self.p("i" if signed and not self.cdr else "I", nsec)

    def string(self, s: str):
        data = s.encode() + (b"\0" if self.cdr else b"")
        self.u32(len(data))
        self.b += data

    def empty(self):
        if self.cdr:
            self.b.append(0)


def edge_payload(cdr: bool, k: int) -> bytes:
    e = Enc(cdr)
    e.empty()  # e
    e.empty()  # w
    e.empty(); e.empty()  # ws
    if not cdr:
        e.u32(7)  # seq
    e.time(1700000000, 123 + k, signed=cdr)  # stamp
    e.string("base" if k else "")
    # z, zf: nothing on the wire
    e.u32(k)  # b
    for i in range(k):
        e.p("i", -i)
    if cdr:
        e.string("ab"[: k % 3])  # s
        e.u32(min(k, 2))  # bs
        for i in range(min(k, 2)):
            e.string("xyz"[: i + 1])
    e.u32(k)  # d
    for i in range(k):
        e.time(-i, 500, signed=True)
    if not cdr:
        e.time(1, 2); e.time(3, 4)  # t
    e.p("B", 1); e.p("B", 0)  # flags
    e.u32(k)  # inners
    for i in range(k):
        e.empty()
        e.u32(i)
        e.b += bytes(range(i))
        e.p("H", i); e.p("H", 65535)
        e.u32(i)
        for j in range(i):
            e.string(f"n{j}")
    body = bytes(e.b)
    return (b"\x00\x01\x00\x00" + body) if cdr else body


def mcap_contents(path: Path):
    """(schema name → definition text, schema name → [payloads]) of an MCAP file."""
    texts, payloads = {}, {}
    with open(path, "rb") as fh:
        for schema, _channel, message in make_reader(fh).iter_messages():
            short = schema.name.replace("/msg/", "/")
            texts[short] = schema.data.decode()
            payloads.setdefault(short, []).append(message.data)
    return texts, payloads


def frame_ros1(sel: int, messages: list[bytes]) -> bytes:
    out = bytes([sel])
    for m in messages:
        out += struct.pack("<H", len(m)) + m
    return out


def frame_cdr(sel: int, messages: list[tuple[int, bytes]]) -> bytes:
    out = bytes([sel])
    for flags, m in messages:
        out += bytes([flags]) + struct.pack("<H", len(m)) + m
    return out


def write_corpus(name: str, seeds: list[bytes]):
    d = FUZZ / "corpus" / name
    d.mkdir(parents=True, exist_ok=True)
    for s in seeds:
        (d / hashlib.sha1(s).hexdigest()).write_bytes(s)
    print(f"corpus/{name}: {len(seeds)} seeds, {sum(map(len, seeds))} bytes")


def main():
    # Containers: the fixtures as they are.
    for name, pattern in (("ros1bag", "*.bag"), ("mcap", "*.mcap")):
        d = FUZZ / "corpus" / name
        d.mkdir(parents=True, exist_ok=True)
        files = sorted(FIX.glob(pattern)) + sorted(FIX.glob(f"*/{pattern}"))
        for f in files:
            shutil.copyfile(f, d / f.name)
        print(f"corpus/{name}: {len(files)} files")

    r1_texts, r1_payloads = mcap_contents(FIX / "ros1_zstd.mcap")
    r2_texts, r2_payloads = mcap_contents(FIX / "ros2_unchunked.mcap")
    _, be_payloads = mcap_contents(FIX / "ros2_cdr_be.mcap")

    texts = {1: r1_texts, 2: r2_texts}
    parser_seeds = []
    for ros in (1, 2):
        for file, type_name in DEFS:
            text = EDGE[ros] if file == "edge" else texts[ros][type_name]
            defs = FUZZ / "defs" / f"ros{ros}"
            defs.mkdir(parents=True, exist_ok=True)
            (defs / f"{file}.msg").write_text(text)
            # msg_parser parses with root `pkg/msg/Root`: rename the root's package.
            pkg = type_name.split("/")[0]
            parser_seeds.append(text.replace(f"{pkg}/", "pkg/").encode())
    write_corpus("msg_parser", parser_seeds)

    ros1_seeds, cdr_seeds = [], []
    for sel, (_, type_name) in enumerate(DEFS):
        if type_name == "fuzz_msgs/Edge":
            r1 = [edge_payload(False, k) for k in (0, 1, 3)]
            le = [edge_payload(True, k) for k in (0, 1, 3)]
            be = []
        else:
            r1 = r1_payloads[type_name]
            le = r2_payloads[type_name]
            be = be_payloads[type_name]
        ros1_seeds.append(frame_ros1(sel, r1[:1]))
        ros1_seeds.append(frame_ros1(sel, r1[:3] + [r1[0][:-1]]))  # and a cut one, rolled back
        cdr_seeds.append(frame_cdr(sel, [(1, le[0])]))
        cdr_seeds.append(frame_cdr(sel, [(0b10, le[1][4:]), (1, le[-1]), (0b10, le[0][4:-1])]))
        if be:
            cdr_seeds.append(frame_cdr(sel, [(1, be[0]), (0, be[1][4:])]))
    write_corpus("ros1_decode", ros1_seeds)
    write_corpus("cdr_decode", cdr_seeds)


if __name__ == "__main__":
    main()
