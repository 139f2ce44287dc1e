"""Print every row of one table of a local roadlog lake as a JSON array, read by pyarrow
(an independent Parquet reader), sorted, with the hive partitions as columns.

    lake_rows.py LAKE_DIR TABLE

The rows of a table are a multiset: sorted, two lakes with the same rows print the same
array, whatever files hold them (per recording, compacted), and a lost or doubled row
shows.
"""
import datetime
import json
import os
import sys

import pyarrow.dataset as ds


def plain(v):
    if isinstance(v, (datetime.date, datetime.datetime)):
        return v.isoformat()
    return v


def main():
    lake, table = sys.argv[1], sys.argv[2]
    root = os.path.join(lake, "derived", table)
    files = []
    for d, _, names in os.walk(root):
        files += [os.path.join(d, n) for n in names if n.endswith(".parquet")]
    rows = []
    for f in sorted(files):
        t = ds.dataset(f, format="parquet").to_table()
        rel = os.path.relpath(os.path.dirname(f), root)
        parts = dict(p.split("=", 1) for p in rel.split(os.sep) if "=" in p)
        for r in t.to_pylist():
            r = {k: plain(v) for k, v in r.items()}
            r.update(parts)
            rows.append(r)
    rows.sort(key=lambda r: json.dumps(r, sort_keys=True))
    print(json.dumps(rows, sort_keys=True))


if __name__ == "__main__":
    main()
