"""Synthesise a fleet's lake from a seed lake, for the scale benchmark: every vehicle-day is
one recording whose parts are a seed recording's (real rows of realistic size, as `roadlog
index` wrote them), with its own recording id, vehicle and day.

    lake_synth.py SEED_LAKE OUT VEHICLES DAYS FIRST_DAY [JOBS]

Writes OUT/derived/<table>/vehicle=vNNNNN/date=DAY/<id>.parquet with pyarrow (zstd), and
prints {"parts": N, "bytes": B} on stdout.
"""
import datetime
import json
import multiprocessing
import os
import sys

import pyarrow as pa
import pyarrow.parquet as pq


def seeds(seed_lake):
    """{recording id: {table: pyarrow table}} of the seed lake's recordings."""
    out = {}
    derived = os.path.join(seed_lake, "derived")
    for table in sorted(os.listdir(derived)):
        for root, _, files in os.walk(os.path.join(derived, table)):
            for f in files:
                if f.endswith(".parquet"):
                    rec = f[: -len(".parquet")]
                    out.setdefault(rec, {})[table] = pq.read_table(
                        os.path.join(root, f), partitioning=None)
    return [out[k] for k in sorted(out) if "recordings" in out[k]]


def write(args):
    seed_lake, out, vehicles, days, first, part = args
    recs = seeds(seed_lake)
    parts = size = 0
    day0 = datetime.date.fromisoformat(first)
    for v in vehicles:
        for d in range(days):
            day = (day0 + datetime.timedelta(days=d)).isoformat()
            rec = recs[(v * 7 + d) % len(recs)]
            rid = f"syn-{v:05d}-{d:03d}"
            for table, t in rec.items():
                i = t.schema.get_field_index("recording_id")
                t = t.set_column(i, "recording_id", pa.array([rid] * t.num_rows, pa.string()))
                folder = os.path.join(out, "derived", table, f"vehicle=v{v:05d}", f"date={day}")
                os.makedirs(folder, exist_ok=True)
                path = os.path.join(folder, rid + ".parquet")
                pq.write_table(t, path, compression="zstd")
                parts += 1
                size += os.path.getsize(path)
    return parts, size


def main():
    seed_lake, out, n, days, first = sys.argv[1:6]
    jobs = int(sys.argv[6]) if len(sys.argv) > 6 else os.cpu_count() or 1
    n, days = int(n), int(days)
    chunks = [list(range(i, n, jobs)) for i in range(jobs)]
    with multiprocessing.Pool(jobs) as pool:
        got = pool.map(write, [(seed_lake, out, c, days, first, i) for i, c in enumerate(chunks)])
    print(json.dumps({"parts": sum(g[0] for g in got), "bytes": sum(g[1] for g in got)}))


if __name__ == "__main__":
    main()
