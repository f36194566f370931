"""Table metadata where every reader looks: for each Parquet file given as PATH=KEY,KEY,...,
the file's key-value metadata (pyarrow.parquet.read_metadata, what DuckDB and parquet-rs read)
and the metadata of the Arrow schema it embeds (pyarrow.parquet.read_table(f).schema.metadata,
what pandas and pyarrow users see) hold the same pairs, among them the KEYs named; polars
reads the same pairs (pl.read_parquet_metadata) and the table. Exits non-zero on any miss."""

import sys

import polars as pl
import pyarrow.parquet as pq

failures = []


def check(cond, what):
    if not cond:
        failures.append(what)
    print(("ok   " if cond else "FAIL ") + what)


for arg in sys.argv[1:]:
    path, _, keys = arg.partition("=")
    keys = [k for k in keys.split(",") if k]
    name = path.rsplit("/", 1)[-1]
    file_kv = {k.decode(): v.decode() for k, v in (pq.read_metadata(path).metadata or {}).items()}
    file_kv.pop("ARROW:schema", None)
    table = pq.read_table(path)
    schema_kv = {k.decode(): v.decode() for k, v in (table.schema.metadata or {}).items()}
    check(bool(file_kv), f"{name}: has file metadata ({sorted(file_kv)})")
    for k in keys:
        check(k in file_kv, f"{name}: `{k}` in the file's key-value metadata")
        check(k in schema_kv, f"{name}: `{k}` in read_table(f).schema.metadata")
    check(schema_kv == file_kv,
          f"{name}: the Arrow schema's metadata is the file's ({sorted(set(file_kv) ^ set(schema_kv))} differ)")
    check(pq.read_schema(path).metadata is not None, f"{name}: read_schema(f).metadata is not empty")
    polars_kv = pl.read_parquet_metadata(path)
    check(all(polars_kv.get(k) == v for k, v in file_kv.items()),
          f"{name}: polars read_parquet_metadata has every pair")
    check(pl.read_parquet(path).height == table.num_rows, f"{name}: polars reads the table")

if failures:
    print(f"{len(failures)} metadata check(s) failed", file=sys.stderr)
    sys.exit(1)
print("all metadata checks passed")
