#!/usr/bin/env python3
"""Turn a local lake of schema 3 into the lake roadlog wrote at schema 2, with pyarrow (an
independent Parquet writer): every row's schema_version 2; `recordings.microtrip_count` and
`coastdown_run_count` back to `microtrips` and `coastdown_runs`; no
`coastdown_runs.f1_se_n_per_mps`; the SAFD as the 42 columns `safd_<speed bin>_<accel
bin>` of `microtrips` (from `microtrip_safd`, which schema 2 did not have). Prints the number
of parts rewritten.

Usage: lake_schema2.py LAKE
"""
import glob
import os
import shutil
import sys

import pyarrow as pa
import pyarrow.parquet as pq

SPEED_EDGES = [20.0, 40.0, 60.0, 80.0, 100.0]
ACCEL_EDGES = [-1.4, -0.6, -0.2, 0.2, 0.6, 1.4]

lake = sys.argv[1]
derived = f"{lake}/derived"


def bin_of(edges, lower):
    """The bin index of a cell whose lower bound is `lower` (None: the first, open bin)."""
    if lower is None:
        return 0
    return edges.index(lower) + 1 if lower in edges else 0


safd = {}  # (recording_id, microtrip) -> 42 shares
for p in glob.glob(f"{derived}/microtrip_safd/*/*/*.parquet"):
    for r in pq.read_table(p).to_pylist():
        cells = safd.setdefault((r["recording_id"], r["microtrip"]), [0.0] * 42)
        s = bin_of(SPEED_EDGES, r["speed_from_kmh"] if r["speed_from_kmh"] else None)
        a = bin_of(ACCEL_EDGES, r["accel_from_mps2"])
        cells[s * (len(ACCEL_EDGES) + 1) + a] += r["share"]
shutil.rmtree(f"{derived}/microtrip_safd", ignore_errors=True)

n = 0
for p in glob.glob(f"{derived}/*/*/*/*.parquet"):
    table = p[len(derived) + 1 :].split("/")[0]
    t = pq.read_table(p)
    i = t.schema.get_field_index("schema_version")
    t = t.set_column(i, t.schema.field(i), pa.array([2] * t.num_rows, pa.int32()))
    if table == "recordings":
        names = {"microtrip_count": "microtrips", "coastdown_run_count": "coastdown_runs"}
        t = t.rename_columns([names.get(c, c) for c in t.column_names])
    elif table == "coastdown_runs":
        t = t.drop_columns(["f1_se_n_per_mps"])
    elif table == "microtrips":
        rows = [safd.get((r, m), [None] * 42) for r, m in
                zip(t.column("recording_id").to_pylist(), t.column("microtrip").to_pylist())]
        for k in range(42):
            s, a = divmod(k, len(ACCEL_EDGES) + 1)
            t = t.append_column(f"safd_{s}_{a}", pa.array([r[k] for r in rows], pa.float64()))
    pq.write_table(t, p, compression="zstd")
    n += 1
print(n)
