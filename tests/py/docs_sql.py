"""Run every SQL statement of the fenced ```sql blocks of the given Markdown files in DuckDB
over a local roadlog lake, exactly as written there (the views over the lake's tables are
made here: statements that create views are the docs' examples of that, and are skipped).
Prints one JSON array: [{"file", "sql", "columns", "rows"}, ...].

    docs_sql.py LAKE_DIR README.md docs/fleet-lake.md
    docs_sql.py s3://BUCKET/PREFIX --s3 ENDPOINT KEYFILE README.md docs/fleet-lake.md
"""
import json
import os
import re
import sys

import duckdb

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from lake_sql import duckdb_local, duckdb_s3, plain  # noqa: E402

TABLES = ["recordings", "microtrips", "microtrip_safd", "power", "coastdown_sets",
          "coastdown_runs", "trace_1hz", "dyno"]


def statements(markdown):
    for block in re.findall(r"^```sql\n(.*?)^```", markdown, flags=re.M | re.S):
        lines = [l.split("--")[0] for l in block.splitlines()]
        for stmt in "\n".join(lines).split(";"):
            stmt = " ".join(stmt.split())
            if stmt and not stmt.upper().startswith("CREATE"):
                yield stmt


def main():
    lake, files = sys.argv[1], sys.argv[2:]
    if files[:1] == ["--s3"]:
        con = duckdb_s3(lake, files[1], files[2])
        files = files[3:]
    else:
        con = duckdb_local(lake)
    have = {r[0] for r in con.execute("SELECT table_name FROM information_schema.tables").fetchall()}
    for t in TABLES:
        path = os.path.join(lake, "derived", t)
        if t not in have and not lake.startswith("s3://") and os.path.isdir(path):
            con.execute(
                f"CREATE VIEW {t} AS SELECT * FROM read_parquet('{path}/*/*/*.parquet', "
                "hive_partitioning = true, hive_types_autocast = false)"
            )
    out = []
    for f in files:
        for sql in statements(open(f).read()):
            cur = con.execute(sql)
            cols = [d[0] for d in cur.description]
            rows = [[plain(v) for v in r] for r in cur.fetchall()]
            out.append({"file": os.path.basename(f), "sql": sql, "columns": cols, "rows": rows})
    if not out:
        sys.exit("no SQL statement in " + " ".join(files))
    print(json.dumps(out))


if __name__ == "__main__":
    main()
