"""Compare `lfdpipe ingest` output with the independent tools' decoding of the same recording.

    python3 tests/peers/check_ingest.py RECORDING_PATH OUT_DIR
    python3 tests/peers/check_ingest.py --self-test [RECORDING_PATH ...]

RECORDING_PATH is decoded by tests/peers/dump_recording.py (rosbags, mcap, mcap-ros1-support,
mcap-ros2-support; `--reader` picks as there). OUT_DIR is what lfdpipe wrote:

- `OUT_DIR/inventory.parquet`: one row per (recording, topic) with `recording` (the path as
  given), `recording_blake3`, `topic`, `type`, `encoding`, `count`, `first_log_time`,
  `last_log_time` and `path` (the topic's table, relative to OUT_DIR);
- each topic table: `log_time`, `publish_time` (timestamp[ns]), `sequence` (uint32) where the
  recording is stored as MCAP (compared with the mcap reader's where it is the reference), then
  the message's fields as
  top-level columns in definition order. Nested message -> struct; fixed array ->
  fixed_size_list; variable or bounded array -> list; uint8/byte/char arrays -> binary
  (a fixed one binary or fixed_size_binary); time -> timestamp[ns]; duration -> duration[ns];
  strings, bounded or not -> string. (large_* and *_view variants are accepted.)

Every table is read with pyarrow, its schema checked against the definition, each row turned
into the JSON conventions of dump_recording.py (timestamps and durations -> int ns, binary ->
hex, NaN/inf -> "nan"/"inf"/"-inf") and compared with the dump message by message, field by
field, in log time order. The inventory's counts, time ranges, types and encodings are checked
too. Exits 1 with the first differences (topic, message index, field path, ours vs theirs).

A ROS 2 bag folder's metadata.yaml counts (per topic and in all) must be the inventory's too.
`--batch JSON` checks many recordings in one process (see `run_batch`), and can confirm that
rosbags refuses the ones lfdpipe must refuse.

A message type without fields is a null column (Parquet has no struct without fields), whose
values stand for `{}`; rosbags' placeholder member of such types is no field.

`--self-test` builds, with pyarrow, the output lfdpipe should write for each recording
(default: every fixture in fixtures/recordings), checks that it passes, and checks that a set
of deliberate corruptions of it each fail: the checker is tested before lfdpipe has output.
"""

from __future__ import annotations

import argparse
import copy
import math
import os
import re
import sys
import tempfile
from pathlib import Path

import duckdb
import polars as pl
import pyarrow as pa
import pyarrow.parquet as pq

sys.dont_write_bytecode = True  # no __pycache__ in the tree
sys.path.insert(0, str(Path(__file__).resolve().parent))
import dump_recording as dr  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
FIXTURES = REPO / "fixtures" / "recordings"
MAX_REPORTED = 10
INVENTORY_COLUMNS = ["recording", "recording_blake3", "topic", "type", "encoding", "count",
                     "first_log_time", "last_log_time", "path"]

# ---------------------------------------------------------------------------------------------
# Kinds <-> Arrow types.
# ---------------------------------------------------------------------------------------------

ARROW_PRIM = {
    "bool": pa.bool_(), "int8": pa.int8(), "uint8": pa.uint8(), "int16": pa.int16(),
    "uint16": pa.uint16(), "int32": pa.int32(), "uint32": pa.uint32(), "int64": pa.int64(),
    "uint64": pa.uint64(), "float32": pa.float32(), "float64": pa.float64(),
    "string": pa.string(),
}


def _is_string(t):
    return pa.types.is_string(t) or pa.types.is_large_string(t) or pa.types.is_string_view(t)


def _is_var_binary(t):
    return pa.types.is_binary(t) or pa.types.is_large_binary(t) or pa.types.is_binary_view(t)


def _is_var_list(t):
    return pa.types.is_list(t) or pa.types.is_large_list(t) or pa.types.is_list_view(t) \
        or pa.types.is_large_list_view(t)


def check_type(kind: tuple, t: pa.DataType, path: str, errs: list[str]):
    """Append to errs where Arrow type t does not follow the contract for kind."""
    tag = kind[0]

    def bad(want):
        errs.append(f"{path}: type {t}, expected {want}")

    if tag == "prim":
        want = ARROW_PRIM[kind[1]]
        if not (t == want or (kind[1] == "string" and _is_string(t))):
            bad(want)
    elif tag == "time":
        if not (pa.types.is_timestamp(t) and t.unit == "ns"):
            bad("timestamp[ns]")
    elif tag == "duration":
        if not (pa.types.is_duration(t) and t.unit == "ns"):
            bad("duration[ns]")
    elif tag == "binary":
        size = kind[1]
        if size is None:
            if not _is_var_binary(t):
                bad("binary")
        elif not (_is_var_binary(t) or (pa.types.is_fixed_size_binary(t) and t.byte_width == size)):
            bad(f"binary or fixed_size_binary({size})")
    elif tag == "array":
        if not (pa.types.is_fixed_size_list(t) and t.list_size == kind[2]):
            bad(f"fixed_size_list<_, {kind[2]}>")
        else:
            check_type(kind[1], t.value_type, path + "[]", errs)
    elif tag == "seq":
        if not _is_var_list(t):
            bad("list")
        else:
            check_type(kind[1], t.value_type, path + "[]", errs)
    elif tag == "msg":
        if not kind[2] and (pa.types.is_null(t) or (pa.types.is_struct(t) and t.num_fields == 0)):
            return  # a type without fields: Parquet has no empty struct, so a null column
        if not pa.types.is_struct(t):
            bad("struct")
            return
        want = [name for name, _ in kind[2]]
        have = [t.field(i).name for i in range(t.num_fields)]
        if have != want:
            errs.append(f"{path}: struct fields {have}, expected {want}")
            return
        for i, (name, k) in enumerate(kind[2]):
            check_type(k, t.field(i).type, f"{path}.{name}", errs)


def kind_to_arrow(kind: tuple) -> pa.DataType:
    """The Arrow type the contract asks for (the self-test's model of lfdpipe)."""
    tag = kind[0]
    if tag == "prim":
        return ARROW_PRIM[kind[1]]
    if tag == "time":
        return pa.timestamp("ns")
    if tag == "duration":
        return pa.duration("ns")
    if tag == "binary":
        return pa.binary(kind[1]) if kind[1] is not None else pa.binary()
    if tag == "array":
        return pa.list_(kind_to_arrow(kind[1]), kind[2])
    if tag == "seq":
        return pa.list_(kind_to_arrow(kind[1]))
    if tag == "msg":
        if not kind[2]:
            return pa.null()
        return pa.struct([pa.field(n, kind_to_arrow(k)) for n, k in kind[2]])
    raise ValueError(kind)


def json_to_py(kind: tuple, v):
    """Dump JSON -> the Python value pyarrow builds the column from."""
    tag = kind[0]
    if tag == "prim" and kind[1] in ("float32", "float64") and isinstance(v, str):
        return float(v)
    if tag == "binary":
        return bytes.fromhex(v)
    if tag in ("array", "seq"):
        return [json_to_py(kind[1], x) for x in v]
    if tag == "msg":
        if not kind[2]:
            return None
        return {n: json_to_py(k, v[n]) for n, k in kind[2]}
    return v


# ---------------------------------------------------------------------------------------------
# Arrow -> JSON conventions.
# ---------------------------------------------------------------------------------------------


def _without_temporal(t: pa.DataType) -> pa.DataType:
    """t with every timestamp/duration replaced by int64 (to read exact nanoseconds)."""
    if pa.types.is_timestamp(t) or pa.types.is_duration(t):
        return pa.int64()
    if pa.types.is_struct(t):
        return pa.struct([t.field(i).with_type(_without_temporal(t.field(i).type))
                          for i in range(t.num_fields)])
    if pa.types.is_fixed_size_list(t):
        return pa.list_(t.value_field.with_type(_without_temporal(t.value_type)), t.list_size)
    if pa.types.is_large_list(t):
        return pa.large_list(t.value_field.with_type(_without_temporal(t.value_type)))
    if _is_var_list(t):
        return pa.list_(t.value_field.with_type(_without_temporal(t.value_type)))
    return t


def column_values(col: pa.ChunkedArray) -> list:
    plain = _without_temporal(col.type)
    # Cast only where a type changes: pyarrow's cast of a fixed_size_list<null> loses its
    # values (an index error), and a type without times needs none.
    return (col if plain == col.type else col.cast(plain)).to_pylist()


def arrow_to_json(t: pa.DataType, v):
    if pa.types.is_null(t):
        return {}  # a message type without fields (see check_type)
    if v is None:
        return None
    if pa.types.is_struct(t):
        return {t.field(i).name: arrow_to_json(t.field(i).type, v[t.field(i).name])
                for i in range(t.num_fields)}
    if pa.types.is_fixed_size_list(t) or _is_var_list(t):
        return [arrow_to_json(t.value_type, x) for x in v]
    if _is_var_binary(t) or pa.types.is_fixed_size_binary(t):
        return bytes(v).hex()
    if pa.types.is_floating(t):
        return dr.json_float(v)
    if pa.types.is_timestamp(t) or pa.types.is_duration(t):
        return int(v)
    return v


# ---------------------------------------------------------------------------------------------
# The comparison.
# ---------------------------------------------------------------------------------------------


def first_difference(ours, theirs, path: str) -> str | None:
    if isinstance(theirs, bool) or isinstance(ours, bool):
        same = type(ours) is type(theirs) and ours == theirs
        return None if same else f"{path}: ours {ours!r}, theirs {theirs!r}"
    if isinstance(theirs, dict):
        if not isinstance(ours, dict):
            return f"{path}: ours {ours!r}, theirs an object"
        if list(ours) != list(theirs):
            return f"{path}: ours has fields {list(ours)}, theirs {list(theirs)}"
        for k in theirs:
            d = first_difference(ours[k], theirs[k], f"{path}.{k}")
            if d:
                return d
        return None
    if isinstance(theirs, list):
        if not isinstance(ours, list):
            return f"{path}: ours {ours!r}, theirs a list"
        if len(ours) != len(theirs):
            return f"{path}: ours has {len(ours)} elements, theirs {len(theirs)}"
        for i, (a, b) in enumerate(zip(ours, theirs)):
            d = first_difference(a, b, f"{path}[{i}]")
            if d:
                return d
        return None
    if isinstance(theirs, float) and isinstance(ours, (int, float)) and not isinstance(ours, bool):
        # exact: both sides are the same IEEE value (float32 widened to double on both sides)
        return None if float(ours) == theirs and math.copysign(1, ours) == math.copysign(1, theirs) \
            else f"{path}: ours {ours!r}, theirs {theirs!r}"
    if type(ours) is not type(theirs) or ours != theirs:
        return f"{path}: ours {ours!r}, theirs {theirs!r}"
    return None


class Report:
    """Collects failures. quiet: print nothing; verbose: print passing checks too (otherwise
    only failures, with their details, and one line per topic that agrees)."""

    def __init__(self, quiet=False, verbose=False):
        self.failures: list[str] = []
        self.quiet = quiet
        self.verbose = verbose

    def check(self, cond: bool, what: str, details=()):
        if not cond:
            self.failures.append(what + "".join(f"; {d}" for d in list(details)[:1]))
        if not self.quiet and (self.verbose or not cond):
            print(("ok   " if cond else "FAIL ") + what)
            if not cond:
                for d in list(details)[:MAX_REPORTED]:
                    print("       " + d)
        return cond

    def summary(self, line: str):
        if not self.quiet and not self.verbose:
            print("ok   " + line)


def _as_ns(v) -> int | None:
    if v is None:
        return None
    if hasattr(v, "value"):  # pandas Timestamp
        return int(v.value)
    return int(v)


def _inventory_rows(inv: pa.Table, recording: str, out_dir: Path) -> tuple[list[dict], str]:
    cols = {}
    for name in inv.column_names:
        cols[name] = column_values(inv.column(name))
    rows = [dict(zip(cols, vals)) for vals in zip(*cols.values())] if cols else []
    exact = [r for r in rows if r.get("recording") == recording]
    if exact:
        return exact, "exact path"
    want = Path(recording).resolve()
    for base in (Path.cwd(), out_dir, out_dir.parent):
        res = [r for r in rows if r.get("recording") is not None
               and (base / r["recording"]).resolve() == want]
        if res:
            return res, f"same file (relative to {base})"
    by_name = [r for r in rows if r.get("recording") is not None
               and Path(r["recording"]).name == want.name]
    if by_name and len({r["recording"] for r in by_name}) == 1:
        return by_name, "same file name"
    return [], "none"


def check_output(recording: str, out_dir: Path, rep: Report, theirs=None) -> bool:
    """Compare OUT_DIR with the tools' decoding of recording. Returns True when all agree."""
    out_dir = Path(out_dir)
    n_fail = len(rep.failures)
    if theirs is None:
        theirs = dump(recording)
    topics, messages = theirs
    by_topic: dict[str, list[dict]] = {t: [] for t in topics}
    for m in messages:
        by_topic[m["topic"]].append(m)

    inv_path = out_dir / "inventory.parquet"
    if not rep.check(inv_path.exists(), f"inventory: {inv_path} exists"):
        return False
    inv = pq.read_table(inv_path)
    missing = [c for c in INVENTORY_COLUMNS if c not in inv.column_names]
    rep.check(not missing, f"inventory: has columns {INVENTORY_COLUMNS}",
              [f"missing {missing}; has {inv.column_names}"])
    if missing:
        return False
    rows, how = _inventory_rows(inv, recording, out_dir)
    if not rep.check(bool(rows), f"inventory: rows for {recording} ({how})"):
        return False
    inv_topics = [r["topic"] for r in rows]
    rep.check(sorted(inv_topics) == sorted(topics) and len(set(inv_topics)) == len(inv_topics),
              f"inventory: one row per topic ({len(topics)} topics)",
              [f"ours {sorted(inv_topics)}", f"theirs {sorted(topics)}"])
    b3 = rows[0]["recording_blake3"]
    rep.check(isinstance(b3, str) and re.fullmatch(r"[0-9a-f]{64}", b3) is not None
              and all(r["recording_blake3"] == b3 for r in rows),
              "inventory: recording_blake3 is one 64-digit lowercase hex digest", [repr(b3)])
    p = Path(recording)
    if p.is_file():
        try:
            import blake3  # optional: not in requirements.txt
        except ImportError:
            blake3 = None
        if blake3 is not None:
            rep.check(b3 == blake3.blake3(p.read_bytes()).hexdigest(),
                      "inventory: recording_blake3 is the BLAKE3 of the file")

    for row in sorted(rows, key=lambda r: r["topic"]):
        topic = row["topic"]
        if topic not in topics:
            continue
        before = len(rep.failures)
        _check_topic(row, topics[topic], by_topic[topic], out_dir, rep, mcap_stored(recording))
        if len(rep.failures) == before:
            rep.summary(f"{topic}: {len(by_topic[topic])} messages of {topics[topic].type} agree "
                        f"(inventory, Arrow types, every field)")
    return len(rep.failures) == n_fail


def _check_other_readers(tag: str, path: Path, table: pa.Table, rep: Report):
    """Polars and DuckDB read the table too (lfdpipe writes its float columns' pages itself):
    polars to the same values as pyarrow, DuckDB every row of every column."""
    try:
        ours = pl.read_parquet(path)
        same = ours.equals(pl.from_arrow(table))
        why = [] if same else [f"polars {ours.head(2)}", f"pyarrow {pl.from_arrow(table).head(2)}"]
    except Exception as e:  # noqa: BLE001 - any failure to read is the finding
        same, why = False, [f"polars: {type(e).__name__}: {e}"]
    rep.check(same, f"{tag}: polars reads the same values as pyarrow", why)
    try:
        rows = duckdb.sql(f"SELECT * FROM read_parquet('{path}')").fetchall()
        ok, why = len(rows) == table.num_rows, [f"DuckDB read {len(rows)} rows, pyarrow {table.num_rows}"]
    except Exception as e:  # noqa: BLE001
        ok, why = False, [f"DuckDB: {type(e).__name__}: {e}"]
    rep.check(ok, f"{tag}: DuckDB reads every row", why)


def mcap_stored(recording: str) -> bool:
    """Whether the recording's messages are MCAP records (their tables carry `sequence`)."""
    p = Path(recording)
    return p.suffix == ".mcap" or (p.is_dir() and any(p.glob("*.mcap")))


def _check_topic(row: dict, info, want: list[dict], out_dir: Path, rep: Report, sequenced: bool):
    topic = row["topic"]
    tag = f"{topic}"
    rep.check(row["type"] == info.type, f"{tag}: inventory type {row['type']!r}",
              [f"theirs {info.type!r}"])
    rep.check(row["encoding"] == info.encoding, f"{tag}: inventory encoding {row['encoding']!r}",
              [f"theirs {info.encoding!r}"])
    rep.check(row["count"] == len(want), f"{tag}: inventory count {row['count']}",
              [f"theirs {len(want)}"])
    first, last = _as_ns(row["first_log_time"]), _as_ns(row["last_log_time"])
    t_first = min(m["log_time"] for m in want) if want else None
    t_last = max(m["log_time"] for m in want) if want else None
    rep.check((first, last) == (t_first, t_last),
              f"{tag}: inventory log time range {first}..{last}",
              [f"theirs {t_first}..{t_last}"])
    table_path = out_dir / row["path"]
    if not rep.check(table_path.is_file(), f"{tag}: table {row['path']} exists"):
        return
    table = pq.read_table(table_path)
    _check_other_readers(tag, table_path, table, rep)
    schema = table.schema
    kind_fields = info.kind[2]
    envelope = ["log_time", "publish_time"] + (["sequence"] if sequenced else [])
    want_cols = envelope + [n for n, _ in kind_fields]
    if not rep.check(schema.names == want_cols, f"{tag}: columns in definition order",
                     [f"ours   {schema.names}", f"theirs {want_cols}"]):
        return
    errs: list[str] = []
    for c in ("log_time", "publish_time"):
        check_type(("time",), schema.field(c).type, c, errs)
    if sequenced and schema.field("sequence").type != pa.uint32():
        errs.append(f"sequence: {schema.field('sequence').type}, want uint32")
    for name, k in kind_fields:
        check_type(k, schema.field(name).type, name, errs)
    if not rep.check(not errs, f"{tag}: Arrow types follow the definition", errs):
        return
    values = {c: column_values(table.column(c)) for c in want_cols}
    ours_rows = []
    for i in range(table.num_rows):
        ours_rows.append({
            "log_time": values["log_time"][i],
            "publish_time": values["publish_time"][i],
            "sequence": values["sequence"][i] if sequenced else None,
            "fields": {n: arrow_to_json(schema.field(n).type, values[n][i])
                       for n, _ in kind_fields},
        })
    diffs = []
    if len(ours_rows) != len(want):
        diffs.append(f"ours has {len(ours_rows)} rows, theirs {len(want)} messages")
    for i, (o, t) in enumerate(zip(ours_rows, want)):
        for key in ("log_time", "publish_time", "sequence"):
            if key in t and o[key] != t[key]:
                diffs.append(f"message {i}: {key}: ours {o[key]}, theirs {t[key]}")
        d = first_difference(o["fields"], t["fields"], "")
        if d:
            diffs.append(f"message {i}: {d.lstrip('.')}")
        if len(diffs) >= MAX_REPORTED:
            break
    rep.check(not diffs, f"{tag}: {len(want)} messages equal field by field", diffs)


def dump(recording: str, reader: str = "auto"):
    rec = dr.Recording(recording, reader)
    try:
        return rec.topics, list(rec.messages())
    finally:
        rec.close()


def check_metadata_counts(recording: str, out_dir: Path, rep: Report):
    """A ROS 2 bag folder's metadata.yaml counts (per topic and in all) against the inventory."""
    meta = Path(recording) / "metadata.yaml"
    if not meta.is_file():
        return
    from ruamel.yaml import YAML  # rosbags' own YAML reader

    info = YAML(typ="safe").load(meta.read_text())["rosbag2_bagfile_information"]
    inv = pq.read_table(Path(out_dir) / "inventory.parquet")
    rows, _ = _inventory_rows(inv, recording, Path(out_dir))
    ours: dict[str, int] = {}
    for r in rows:
        ours[r["topic"]] = ours.get(r["topic"], 0) + r["count"]
    for t in info.get("topics_with_message_count") or []:
        name, n = t["topic_metadata"]["name"], t["message_count"]
        rep.check(ours.get(name) == n, f"{name}: metadata.yaml counts {n} messages",
                  [f"ours {ours.get(name)}"])
    if "message_count" in info:
        rep.check(sum(ours.values()) == info["message_count"],
                  f"metadata.yaml counts {info['message_count']} messages in all",
                  [f"ours {sum(ours.values())}"])


def rosbags_refuses(recording: str) -> tuple[bool, str]:
    """Whether rosbags (AnyReader and its deserializers) fails to read the recording, and why."""
    try:
        topics, messages = dump(recording, "rosbags")
    except Exception as e:  # noqa: BLE001 - any failure is rosbags refusing
        return True, f"{type(e).__name__}: {e}"
    return False, f"rosbags reads it: {len(messages)} messages on {len(topics)} topics"


def run_batch(batch_file: str) -> int:
    """Check many recordings in one process (each entry of the JSON list is
    {"recording", "out", "reader"} to compare, with metadata.yaml's counts for a bag folder,
    and optionally "reference", a path to decode instead of the recording (a bag's storage file,
    where the reader cannot read the folder), or {"recording", "unreadable": true} to confirm
    that rosbags cannot read it). Prints one line per recording and the failures' details;
    exits 1 if any failed."""
    import json

    entries = json.loads(Path(batch_file).read_text())
    failed = []
    for e in entries:
        recording = e["recording"]
        if e.get("unreadable"):
            refused, why = rosbags_refuses(recording)
            why = why.splitlines()[0][:160] if why else why
            print(("ok   " if refused else "FAIL ") + f"{recording}: rosbags cannot read it ({why})")
            if not refused:
                failed.append(recording)
            continue
        rep = Report(quiet=True)
        try:
            theirs = dump(e.get("reference", recording), e.get("reader", "auto"))
        except Exception as ex:  # noqa: BLE001
            rep.check(False, f"the reference reading fails: {type(ex).__name__}: {ex}")
        else:
            try:
                check_output(recording, Path(e["out"]), rep, theirs)
                check_metadata_counts(recording, Path(e["out"]), rep)
            except Exception as ex:  # noqa: BLE001 - an output the checks cannot read fails them
                rep.check(False, f"the check fails: {type(ex).__name__}: {ex}")
        if rep.failures:
            failed.append(recording)
            print(f"FAIL {recording}:")
            for f in rep.failures[:MAX_REPORTED]:
                print("       " + f)
        else:
            print(f"ok   {recording}: {len(theirs[1])} messages on {len(theirs[0])} topics agree")
    print(f"check_ingest: {len(entries) - len(failed)} of {len(entries)} recordings agree")
    return 1 if failed else 0


# ---------------------------------------------------------------------------------------------
# Self-test.
# ---------------------------------------------------------------------------------------------


def table_name(topic: str) -> str:
    return "topics/" + (re.sub(r"[^A-Za-z0-9_]+", "_", topic).strip("_") or "root") + ".parquet"


def build_output(recording: str, out_dir: Path, theirs, mutate=None):
    """Write, with pyarrow, the output the contract asks of lfdpipe for this recording."""
    topics, messages = theirs
    (out_dir / "topics").mkdir(parents=True, exist_ok=True)
    inv = {c: [] for c in INVENTORY_COLUMNS}
    for topic, info in topics.items():
        msgs = [m for m in messages if m["topic"] == topic]
        arrays, fields = [], []
        for c in ("log_time", "publish_time"):
            arrays.append(pa.array([m[c] for m in msgs], pa.timestamp("ns")))
            fields.append(pa.field(c, pa.timestamp("ns")))
        if mcap_stored(recording):
            arrays.append(pa.array([m.get("sequence", 0) for m in msgs], pa.uint32()))
            fields.append(pa.field("sequence", pa.uint32()))
        for name, k in info.kind[2]:
            t = kind_to_arrow(k)
            arrays.append(pa.array([json_to_py(k, m["fields"][name]) for m in msgs], t))
            fields.append(pa.field(name, t))
        table = pa.Table.from_arrays(arrays, schema=pa.schema(fields))
        row = {"recording": recording, "recording_blake3": "0" * 64, "topic": topic,
               "type": info.type, "encoding": info.encoding, "count": len(msgs),
               "first_log_time": min(m["log_time"] for m in msgs),
               "last_log_time": max(m["log_time"] for m in msgs), "path": table_name(topic)}
        if mutate:
            table, row = mutate(topic, table, row)
        pq.write_table(table, out_dir / row["path"])
        for c in INVENTORY_COLUMNS:
            inv[c].append(row[c])
    inv_table = pa.table({
        "recording": pa.array(inv["recording"], pa.string()),
        "recording_blake3": pa.array(inv["recording_blake3"], pa.string()),
        "topic": pa.array(inv["topic"], pa.string()),
        "type": pa.array(inv["type"], pa.string()),
        "encoding": pa.array(inv["encoding"], pa.string()),
        "count": pa.array(inv["count"], pa.int64()),
        "first_log_time": pa.array(inv["first_log_time"], pa.timestamp("ns")),
        "last_log_time": pa.array(inv["last_log_time"], pa.timestamp("ns")),
        "path": pa.array(inv["path"], pa.string()),
    })
    pq.write_table(inv_table, out_dir / "inventory.parquet")


def _replace_column(table: pa.Table, name: str, fn) -> pa.Table:
    i = table.schema.get_field_index(name)
    col = table.column(name)
    new_values = fn(col.to_pylist())
    return table.set_column(i, table.schema.field(i), pa.array(new_values, col.type))


def _set_in(value, path, new):
    for key in path[:-1]:
        value = value[key]
    value[path[-1]] = new


def _mutations():
    """(description, topic it applies to, function (topic, table, row) -> (table, row))."""

    def nested_value(topic, table, row):
        if topic == "/all_types":
            def fn(vals):
                vals = copy.deepcopy(vals)
                vals[0]["inner"]["w"] = vals[0]["inner"]["w"] + 1.0
                return vals
            table = _replace_column(table, "nested", fn)
        return table, row

    def nan_to_zero(topic, table, row):
        if topic == "/scan":
            table = _replace_column(
                table, "ranges", lambda vals: [[0.0 if math.isnan(x) else x for x in v] for v in vals])
        return table, row

    def drop_last_row(topic, table, row):
        if topic == "/odom":
            table = table.slice(0, table.num_rows - 1)
        return table, row

    def time_as_int(topic, table, row):
        if topic == "/chatter":
            i = table.schema.get_field_index("log_time")
            table = table.set_column(i, "log_time", table.column(i).cast(pa.int64()))
        return table, row

    def swap_columns(topic, table, row):
        if topic == "/cmd_vel":
            table = table.select(["log_time", "publish_time", "angular", "linear"])
        return table, row

    def count_off(topic, table, row):
        if topic == "/tf":
            row = dict(row, count=row["count"] + 1)
        return table, row

    def range_off(topic, table, row):
        if topic == "/points":
            row = dict(row, last_log_time=row["last_log_time"] + 1)
        return table, row

    def binary_as_list(topic, table, row):
        if topic == "/camera/image_raw":
            i = table.schema.get_field_index("data")
            vals = [list(b) for b in table.column(i).to_pylist()]
            table = table.set_column(i, "data", pa.array(vals, pa.list_(pa.uint8())))
        return table, row

    def publish_time_off(topic, table, row):
        if topic == "/tf":
            i = table.schema.get_field_index("publish_time")
            vals = table.column(i).cast(pa.int64()).to_pylist()
            vals[1] += 1
            table = table.set_column(i, "publish_time", pa.array(vals, pa.timestamp("ns")))
        return table, row

    def wrong_type_name(topic, table, row):
        if topic == "/chatter":
            row = dict(row, type="std_msgs/Strin")
        return table, row

    return [
        ("a float inside a nested struct", "/all_types", nested_value),
        ("NaN written as 0.0", "/scan", nan_to_zero),
        ("a missing row", "/odom", drop_last_row),
        ("log_time as int64, not timestamp[ns]", "/chatter", time_as_int),
        ("columns out of definition order", "/cmd_vel", swap_columns),
        ("inventory count off by one", "/tf", count_off),
        ("inventory time range off by 1 ns", "/points", range_off),
        ("uint8[] as list<uint8>, not binary", "/camera/image_raw", binary_as_list),
        ("publish_time off by 1 ns", "/tf", publish_time_off),
        ("inventory type misspelt", "/chatter", wrong_type_name),
    ]


def self_test(recordings: list[str]) -> int:
    passed = failed = 0
    with tempfile.TemporaryDirectory(prefix="check_ingest_selftest_") as tmp:
        tmp = Path(tmp)
        for k, recording in enumerate(recordings):
            theirs = dump(recording)
            out = tmp / f"good{k}"
            build_output(recording, out, theirs)
            rep = Report(quiet=True)
            ok = check_output(recording, out, rep, theirs)
            print(("ok   " if ok else "FAIL ") + f"self-test: a correct output for {recording} "
                  f"passes ({len(theirs[1])} messages, {len(theirs[0])} topics)")
            for f in rep.failures[:MAX_REPORTED]:
                print("       " + f)
            passed, failed = passed + ok, failed + (not ok)
            for j, (what, topic, mutate) in enumerate(_mutations()):
                if topic not in theirs[0]:
                    continue
                out = tmp / f"bad{k}_{j}"
                build_output(recording, out, theirs, mutate)
                rep = Report(quiet=True)
                caught = not check_output(recording, out, rep, theirs)
                print(("ok   " if caught else "FAIL ") + f"self-test: {what} in {recording} is "
                      + (f"caught: {rep.failures[0]}" if caught else "NOT caught"))
                passed, failed = passed + caught, failed + (not caught)
    print(f"self-test: {passed} passed, {failed} failed")
    return 0 if failed == 0 else 1


def default_recordings() -> list[str]:
    found = []
    for p in sorted(FIXTURES.iterdir()) if FIXTURES.is_dir() else []:
        # json.mcap and protobuf.mcap are ROS-free; tests/peers/check_json_protobuf.py has them.
        if p.stem in ("json", "protobuf"):
            continue
        if p.suffix in (".bag", ".mcap") or (p.is_dir() and (p / "metadata.yaml").exists()):
            found.append(os.path.relpath(p))
    return found


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--self-test", action="store_true")
    ap.add_argument("-v", "--verbose", action="store_true", help="print passing checks too")
    ap.add_argument("--reader", choices=["auto", "rosbags", "mcap"], default="auto",
                    help="the reference reader (dump_recording.py's --reader)")
    ap.add_argument("--batch", metavar="JSON", help="check the recordings a JSON list names")
    ap.add_argument("paths", nargs="*", help="RECORDING_PATH OUT_DIR, or recordings to self-test")
    args = ap.parse_args(argv)
    if args.batch:
        return run_batch(args.batch)
    if args.self_test:
        recs = args.paths or default_recordings()
        if not recs:
            ap.error("no recordings to self-test with")
        return self_test(recs)
    if len(args.paths) != 2:
        ap.error("expected RECORDING_PATH OUT_DIR")
    recording, out_dir = args.paths
    rep = Report(verbose=args.verbose)
    theirs = dump(recording, args.reader)
    print(f"{recording}: {len(theirs[1])} messages on {len(theirs[0])} topics "
          f"(decoded by the independent tools)")
    check_output(recording, Path(out_dir), rep, theirs)
    check_metadata_counts(recording, Path(out_dir), rep)
    if rep.failures:
        print(f"check_ingest: {len(rep.failures)} check(s) failed for {recording}")
        return 1
    print(f"check_ingest: {recording} agrees with lfdpipe's output in {out_dir}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
