#!/usr/bin/env python3
"""Damaged and hostile parts beside the good ones of a local lake, written with pyarrow (an
independent Parquet writer) from the lake's own first `recordings` and `microtrips` parts:
numbers that are NaN, infinite or -1e308, every column as text, partitions that are empty,
not a day, an impossible day or in the wrong order, a row naming another recording, a part
of schema 4 (newer than roadlog reads), and a
small `microtrips` part of 4.2 M rows. Prints the keys it wrote, one per line.

Usage: bad_lake_parts.py LAKE
"""
import glob
import math
import os
import sys

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

lake = sys.argv[1]
rec_path = sorted(glob.glob(f"{lake}/derived/recordings/vehicle=*/date=*/*.parquet"))[0]
trip_path = sorted(glob.glob(f"{lake}/derived/microtrips/vehicle=*/date=*/*.parquet"))[0]
rec = pq.read_table(rec_path)
trips = pq.read_table(trip_path)
vehicle = rec_path.split("vehicle=")[1].split("/")[0]
written = []


def put(table_name, partition, name, table):
    d = f"{lake}/derived/{table_name}/{partition}"
    os.makedirs(d, exist_ok=True)
    p = f"{d}/{name}.parquet"
    pq.write_table(table, p, compression="zstd")
    written.append(os.path.relpath(p, lake))


def with_column(t, name, values):
    i = t.schema.get_field_index(name)
    return t.set_column(i, t.schema.field(name), pa.array(values, type=t.schema.field(name).type))


def renamed(t, recording):
    return with_column(t, "recording_id", [recording] * t.num_rows)


good = f"vehicle={vehicle}/date=2025-12-16"
for name, value in [("bad-nan", math.nan), ("bad-inf", math.inf), ("bad-tiny", -1e308)]:
    put("recordings", good, name, with_column(renamed(rec, name), "distance_km", [value]))
as_text = pa.table({c: pa.array([str(v) for v in rec.column(c).to_pylist()], pa.string())
                    for c in rec.column_names})
put("recordings", good, "bad-text", renamed(as_text, "bad-text") if "recording_id" in as_text.column_names else as_text)
for part in ["vehicle=/date=2025-12-16", f"vehicle={vehicle}/date=notadate",
             f"vehicle={vehicle}/date=2026-13-45", f"date=2025-12-16/vehicle={vehicle}"]:
    put("recordings", part, "bad-key", renamed(rec, "bad-key"))
# A part of a schema newer than roadlog reads: its columns may mean something else.
put("recordings", good, "bad-future", with_column(renamed(rec, "bad-future"), "schema_version", [4]))
# A part whose rows name the first recording: it would replace that recording's row.
first = rec.column("recording_id")[0].as_py()
put("recordings", good, "bad-other", rec)
# 4.2 M micro-trip rows of one recording, compressing to about a megabyte: a block of 65 536
# rows (the first part's rows over and over) written 64 times, so this script holds one block.
block = renamed(trips, "bad-many").take(pa.array([i % trips.num_rows for i in range(65_536)]))
d = f"{lake}/derived/microtrips/{good}"
os.makedirs(d, exist_ok=True)
with pq.ParquetWriter(f"{d}/bad-many.parquet", block.schema, compression="zstd") as w:
    for _ in range(64):
        w.write_table(block)
written.append(os.path.relpath(f"{d}/bad-many.parquet", lake))
print("\n".join(written))
