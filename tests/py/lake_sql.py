"""Run tests/py/lake_queries.sql in a real query engine over a roadlog lake and print every
query's rows as one JSON object ({name: [row, ...]}).

    lake_sql.py duckdb LAKE_DIR            DuckDB over the local folder
    lake_sql.py duckdb-s3 s3://BUCKET/PREFIX ENDPOINT KEYFILE
                                           DuckDB over the bucket through pyarrow's S3FileSystem
    lake_sql.py spark LAKE_DIR             Apache Spark (local mode) over the local folder
    lake_sql.py year LAKE_DIR              a year-style query in DuckDB: seconds, peak memory, rows

Partition values are read as strings (a vehicle named 007 stays "007"). A compacted lake
(`roadlog lake compact`, compacted/<table>/date=D/generation=G/) is read by the rule of
docs/fleet-lake.md#compaction, in views (`reader_views`): each recording once.
"""
import datetime
import decimal
import json
import os
import re
import sys

TABLES = ["recordings", "microtrips", "microtrip_safd", "power", "coastdown_sets", "trace_1hz",
          "coastdown_runs", "dyno"]


def has_parquet(path):
    for _, _, files in os.walk(path):
        if any(f.endswith(".parquet") and not f.startswith(".") for f in files):
            return True
    return False


def reader_views(run, columns, landing, compacted):
    """The SQL of docs/fleet-lake.md#compaction: each table's view is its landing parts and
    the current generation's compacted rows of the recordings the landing zone has not.
    `run(sql)` runs a statement, `columns(view)` lists a view's columns; `landing` and
    `compacted` are the tables present as landing_<t> and compacted_<t> views."""
    if "recordings" in compacted:
        run("CREATE OR REPLACE TEMP VIEW current_generation AS SELECT date, max(generation) "
            "AS generation FROM compacted_recordings GROUP BY date")
    for t in TABLES:
        if t not in landing and t not in compacted:
            continue
        cols = columns(f"landing_{t}") if t in landing else [
            c for c in columns(f"compacted_{t}") if c != "generation"]
        branches = []
        if t in landing:
            # A landing part counts with its `recordings` part (not: an orphan, or the rest
            # of a recording being compacted, whose `recordings` part goes first).
            own = ""
            if t != "recordings":
                own = (" x WHERE EXISTS (SELECT 1 FROM landing_recordings l WHERE "
                       "l.vehicle = x.vehicle AND l.date = x.date AND "
                       "l.recording_id = x.recording_id)") if "recordings" in landing else " x WHERE false"
            branches.append(f"SELECT {', '.join(cols)} FROM landing_{t}{own}")
        if t in compacted and "recordings" in compacted:
            have = set(columns(f"compacted_{t}"))
            sel = ", ".join(c if c in have else f"NULL AS {c}" for c in cols)
            cond = ("EXISTS (SELECT 1 FROM current_generation g WHERE g.date = c.date "
                    "AND g.generation = c.generation)")
            if "recordings" in landing:
                cond += (" AND NOT EXISTS (SELECT 1 FROM landing_recordings l WHERE "
                         "l.vehicle = c.vehicle AND l.date = c.date AND "
                         "l.recording_id = c.recording_id)")
            branches.append(f"SELECT {sel} FROM compacted_{t} c WHERE {cond}")
        run(f"CREATE OR REPLACE TEMP VIEW {t} AS " + " UNION ALL ".join(branches))


def queries():
    here = os.path.dirname(os.path.abspath(__file__))
    text = open(os.path.join(here, "lake_queries.sql")).read()
    out = []
    for block in re.split(r"^-- name: ", text, flags=re.M)[1:]:
        name, _, body = block.partition("\n")
        sql = "\n".join(l for l in body.splitlines() if not l.startswith("--")).strip()
        out.append((name.strip(), sql.rstrip(";")))
    return out


def plain(v):
    if isinstance(v, decimal.Decimal):
        return float(v)
    if isinstance(v, (datetime.date, datetime.datetime)):
        return v.isoformat()
    return v


def duckdb_local(lake):
    import duckdb

    con = duckdb.connect()
    have = {"derived": set(), "compacted": set()}
    for t in TABLES:
        for root, name in [("derived", "landing"), ("compacted", "compacted")]:
            path = os.path.join(lake, root, t)
            if not has_parquet(path):
                continue
            depth = "/*/*/*.parquet"
            con.execute(
                f"CREATE VIEW {name}_{t} AS SELECT * FROM read_parquet('{path}{depth}', "
                "hive_partitioning = true, hive_types_autocast = false)"
            )
            have[root].add(t)
    reader_views(
        con.execute,
        lambda v: [c[0] for c in con.execute(f"SELECT * FROM {v} LIMIT 0").description],
        have["derived"],
        have["compacted"],
    )
    return con


def duckdb_s3(url, endpoint, keyfile):
    import duckdb
    import pyarrow.dataset as ds
    from pyarrow import fs

    keys = {}
    for line in open(keyfile):
        if "=" in line:
            k, v = line.split("=", 1)
            keys[k.strip().removeprefix("aws_")] = v.strip()
    scheme, host = endpoint.split("://", 1)
    s3 = fs.S3FileSystem(
        access_key=keys["access_key_id"],
        secret_key=keys["secret_access_key"],
        endpoint_override=host,
        scheme=scheme,
        region="us-east-1",
    )
    root = url.removeprefix("s3://").rstrip("/")
    con = duckdb.connect()
    for t in TABLES:
        part = ds.partitioning(
            flavor="hive",
            schema=__import__("pyarrow").schema([("vehicle", "string"), ("date", "string")]),
        )
        try:
            d = ds.dataset(f"{root}/derived/{t}", filesystem=s3, format="parquet", partitioning=part)
        except (FileNotFoundError, OSError):
            continue
        con.register(f"{t}_arrow", d)
        con.execute(f"CREATE VIEW {t} AS SELECT * FROM {t}_arrow")
    return con


def run_duckdb(con):
    out = {}
    for name, sql in queries():
        cur = con.execute(sql)
        cols = [c[0] for c in cur.description]
        out[name] = [{c: plain(v) for c, v in zip(cols, row)} for row in cur.fetchall()]
    return out


def run_spark(lake):
    from pyspark.sql import SparkSession

    spark = (
        SparkSession.builder.master("local[2]")
        .appName("roadlog-lake")
        .config("spark.ui.enabled", "false")
        .config("spark.ui.showConsoleProgress", "false")
        .config("spark.driver.bindAddress", "127.0.0.1")
        .config("spark.driver.host", "127.0.0.1")
        .config("spark.sql.sources.partitionColumnTypeInference.enabled", "false")
        .config("spark.sql.session.timeZone", "UTC")
        .getOrCreate()
    )
    spark.sparkContext.setLogLevel("ERROR")
    have = {"derived": set(), "compacted": set()}
    for t in TABLES:
        for root, name in [("derived", "landing"), ("compacted", "compacted")]:
            path = os.path.join(lake, root, t)
            if has_parquet(path):
                spark.read.parquet(path).createOrReplaceTempView(f"{name}_{t}")
                have[root].add(t)
    reader_views(
        spark.sql,
        lambda v: spark.table(v).columns,
        have["derived"],
        have["compacted"],
    )
    out = {}
    for name, sql in queries():
        rows = spark.sql(sql).collect()
        out[name] = [{k: plain(v) for k, v in r.asDict().items()} for r in rows]
    spark.stop()
    return out


COUNTS = """
SELECT r.vehicle, r.recording_id, r.distance_km, r.microtrip_count AS recorded_microtrips,
  r.coastdown_run_count AS recorded_coastdown_runs,
  (SELECT count(*) FROM (SELECT s.microtrip FROM microtrip_safd s WHERE s.vehicle = r.vehicle AND s.recording_id = r.recording_id GROUP BY s.microtrip) x) AS safd_microtrips,
  (SELECT count(*) FROM (SELECT s.microtrip, sum(s.share) AS total FROM microtrip_safd s WHERE s.vehicle = r.vehicle AND s.recording_id = r.recording_id GROUP BY s.microtrip) x WHERE abs(x.total - 1) > 1e-9) AS safd_bad_sums,
  (SELECT count(*) FROM microtrips m WHERE m.vehicle = r.vehicle AND m.recording_id = r.recording_id) AS microtrips_rows,
  (SELECT sum(m.distance_m) FROM microtrips m WHERE m.vehicle = r.vehicle AND m.recording_id = r.recording_id) AS microtrips_distance_m,
  (SELECT count(*) FROM coastdown_runs c WHERE c.vehicle = r.vehicle AND c.recording_id = r.recording_id) AS coastdown_runs_rows,
  (SELECT count(*) FROM dyno d WHERE d.vehicle = r.vehicle AND d.recording_id = r.recording_id) AS dyno_rows,
  (SELECT count(*) FROM trace_1hz t WHERE t.vehicle = r.vehicle AND t.recording_id = r.recording_id) AS trace_rows,
  (SELECT max(p.rms_kw) FROM power p WHERE p.vehicle = r.vehicle AND p.recording_id = r.recording_id) AS rms_kw,
  (SELECT count(*) FROM power p WHERE p.vehicle = r.vehicle AND p.recording_id = r.recording_id) AS power_rows
FROM recordings r ORDER BY r.vehicle, r.recording_id
"""


def counts(lake):
    con = duckdb_local(lake)
    cur = con.execute(COUNTS)
    cols = [c[0] for c in cur.description]
    return [{c: plain(v) for c, v in zip(cols, row)} for row in cur.fetchall()]


YEAR = [
    # The daily distance percentiles of the whole period, and the fleet's class shares.
    "SELECT percentile_cont(0.5) WITHIN GROUP (ORDER BY km), percentile_cont(0.95) WITHIN GROUP "
    "(ORDER BY km) FROM (SELECT r.vehicle, r.date, sum(r.distance_km) AS km FROM recordings r "
    "GROUP BY r.vehicle, r.date)",
    "SELECT m.class, sum(m.duration_s) / sum(sum(m.duration_s)) OVER () FROM microtrips m JOIN "
    "recordings r USING (vehicle, date, recording_id) WHERE NOT m.coastdown GROUP BY m.class "
    "ORDER BY m.class",
]


def year(lake):
    """A year-style query over the whole lake in DuckDB: its seconds, peak memory and rows."""
    import resource
    import time

    t0 = time.monotonic()
    con = duckdb_local(lake)
    rows = [[list(map(plain, r)) for r in con.execute(q).fetchall()] for q in YEAR]
    return {
        "seconds": time.monotonic() - t0,
        "peak_kib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
        "rows": rows,
    }


def main():
    engine = sys.argv[1]
    if engine == "year":
        out = year(sys.argv[2])
    elif engine == "counts":
        out = counts(sys.argv[2])
    elif engine == "duckdb":
        out = run_duckdb(duckdb_local(sys.argv[2]))
    elif engine == "duckdb-s3":
        out = run_duckdb(duckdb_s3(sys.argv[2], sys.argv[3], sys.argv[4]))
    elif engine == "spark":
        out = run_spark(sys.argv[2])
    else:
        sys.exit(f"unknown engine {engine}")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
