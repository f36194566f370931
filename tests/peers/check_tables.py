"""Second opinion on lfdpipe's tables: open them with pyarrow, DuckDB, pandas and polars,
recompute the `stats` stage's numbers with numpy, and write a pyarrow-made frames table for
lfdpipe to validate in return. Exits non-zero, with the reason, on any disagreement."""

import json
import sys
from pathlib import Path

import duckdb
import numpy as np
import pandas as pd
import polars as pl
import pyarrow as pa
import pyarrow.parquet as pq

d = Path(sys.argv[1])
frames_path = d / "frames.parquet"
failures = []


def check(cond, what):
    if not cond:
        failures.append(what)
    print(("ok   " if cond else "FAIL ") + what)


# pyarrow: types, field metadata, file metadata.
t = pq.read_table(frames_path)
schema = t.schema
state_t = schema.field("observation.state").type
check(pa.types.is_fixed_size_list(state_t) and state_t.list_size == 4 and state_t.value_type == pa.float32(),
      f"pyarrow: observation.state is fixed_size_list<float32, 4> ({state_t})")
check(schema.field("episode_index").type == pa.int64(), "pyarrow: episode_index is int64")
names = json.loads(schema.field("action").metadata[b"names"])
check(names == ["vx", "vy"], f"pyarrow: action element names in field metadata ({names})")
meta = pq.read_metadata(frames_path).metadata
check(meta[b"fps"] == b"10", "pyarrow: fps in file metadata")
state = np.array(t.column("observation.state").combine_chunks().flatten().to_numpy(), dtype=np.float64).reshape(-1, 4)
n = t.num_rows
ep = pq.read_table(d / "episodes.parquet")
check(ep.column("sketch").to_pylist()[0] == ["reach"], "pyarrow: episodes.sketch is a list of strings")
lengths = ep.column("length").to_numpy()
check(int(lengths.sum()) == n, "pyarrow: episode lengths add up to the frame count")

# DuckDB: SQL over the files, as a user would.
con = duckdb.connect()
cnt, mean_x, max_ep = con.execute(
    f"SELECT count(*), avg(\"observation.state\"[1]), max(episode_index) FROM '{frames_path}'").fetchone()
check(cnt == n, f"duckdb: row count {cnt} == {n}")
check(abs(mean_x - state[:, 0].mean()) < 1e-9, f"duckdb: mean of state[0] {mean_x} matches numpy")
check(max_ep == int(t.column("episode_index").to_numpy().max()), "duckdb: max episode_index")
joined = con.execute(
    f"SELECT count(*) FROM '{frames_path}' f JOIN '{d / 'episodes.parquet'}' e USING (episode_index)").fetchone()[0]
check(joined == n, "duckdb: frames join episodes on episode_index")

# pandas and polars.
df = pd.read_parquet(frames_path)
check(len(df) == n and list(df["action"].iloc[0]) == list(t.column("action")[0].as_py()), "pandas: reads frames")
pf = pl.read_parquet(frames_path)
check(pf.height == n and pf["observation.state"].dtype == pl.Array(pl.Float32, 4), f"polars: reads frames ({pf['observation.state'].dtype})")
check(pl.read_parquet(d / "episodes.parquet").height == len(lengths), "polars: reads episodes")

# The stats stage against numpy (population std, linear quantiles).
stats = json.loads((d / "stats.json").read_text())
sp = pq.read_table(d / "stats.parquet").to_pandas()
action = np.array(t.column("action").combine_chunks().flatten().to_numpy(), dtype=np.float64).reshape(-1, 2)
cols = {"observation.state": state, "action": action,
        "timestamp": t.column("timestamp").to_numpy().astype(np.float64)[:, None]}
for col, values in cols.items():
    for j in range(values.shape[1]):
        v = values[:, j]
        expect = {"min": v.min(), "max": v.max(), "mean": v.mean(), "std": v.std(),
                  "q01": np.quantile(v, 0.01), "q10": np.quantile(v, 0.10), "q50": np.quantile(v, 0.5),
                  "q90": np.quantile(v, 0.9), "q99": np.quantile(v, 0.99)}
        row = sp[(sp["column"] == col) & (sp["element"] == j)].iloc[0]
        for k, e in expect.items():
            got_json = stats[col][k][j]
            ok = abs(got_json - e) <= 1e-9 * max(1.0, abs(e)) and abs(row[k] - e) <= 1e-9 * max(1.0, abs(e))
            if not ok:
                check(False, f"stats {col}[{j}].{k}: json {got_json}, parquet {row[k]}, numpy {e}")
        check(stats[col]["count"][j] == len(v), f"stats {col}[{j}]: count and all 9 statistics match numpy")

# A frames table written by pyarrow (nullable fields, `element` list items) for lfdpipe to read.
item = pa.list_(pa.field("element", pa.float32()), 2)
tbl = pa.table({
    "episode_index": pa.array([0, 0, 1], pa.int64()),
    "frame_index": pa.array([0, 1, 0], pa.int64()),
    "index": pa.array([0, 1, 2], pa.int64()),
    "timestamp": pa.array([0.0, 0.1, 0.0], pa.float32()),
    "t_ns": pa.array([0, 100_000_000, 5], pa.int64()),
    "observation.state": pa.array([[1, 2], [3, 4], [5, 6]], item),
    "action": pa.array([[0.5, 0.5], [0.25, 0.0], [1, 1]], item),
    "observation.extra": pa.array([1.0, 2.0, 3.0]),
})
tbl = tbl.replace_schema_metadata({"fps": "10", "lfdpipe.table": "\"frames\""})
pq.write_table(tbl, d / "from_pyarrow.parquet")

if failures:
    print(f"{len(failures)} check(s) failed", file=sys.stderr)
    sys.exit(1)
print("all peer checks passed")
