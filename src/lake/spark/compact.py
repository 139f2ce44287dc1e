"""roadlog's lake compaction as a Spark SQL job: the same files and the same rule as
`roadlog lake compact LAKE --date DAY` (docs/fleet-lake.md#compaction), for a fleet whose lake a
cluster compacts.

    spark-submit --master local[2] compact.py LAKE DAY [DAY ...]

LAKE is a folder, or a URL Spark's Hadoop file system reads (s3a://BUCKET/PREFIX).

For each day: the rows every reader counts (the landing parts of recordings with a
`recordings` row, and the current generation's rows of the other recordings) are written as
generation G (Unix milliseconds, 13 digits) under compacted/<table>/date=DAY/generation=G/,
`recordings` last and as one file, so that once it is there the generation is the day's
current one; then the landing parts of the compacted recordings and the older generations
are removed. Stopped anywhere, the lake reads as before or as after; run it again to finish.
"""
import sys
import time

from pyspark.sql import SparkSession, functions as F

# Written in the order roadlog writes them: `recordings` last.
TABLES = ["microtrips", "microtrip_safd", "trace_1hz", "coastdown_runs", "coastdown_sets",
          "power", "dyno", "recordings"]
FILE_ROWS = 2 << 20


def session():
    return (
        SparkSession.builder.appName("roadlog-lake-compact")
        .config("spark.sql.sources.partitionColumnTypeInference.enabled", "false")
        .config("spark.sql.session.timeZone", "UTC")
        .config("spark.sql.parquet.outputTimestampType", "TIMESTAMP_MICROS")
        .config("spark.sql.parquet.compression.codec", "zstd")
        .config("spark.sql.files.maxRecordsPerFile", str(FILE_ROWS))
        .config("spark.hadoop.mapreduce.fileoutputcommitter.marksuccessfuljobs", "false")
        .config("spark.hadoop.parquet.enable.summary-metadata", "false")
        .getOrCreate()
    )


class Lake:
    def __init__(self, spark, root):
        self.spark, self.root = spark, root.rstrip("/")
        jvm = spark.sparkContext._jvm
        conf = spark.sparkContext._jsc.hadoopConfiguration()
        self.Path = jvm.org.apache.hadoop.fs.Path
        self.fs = self.Path(self.root).getFileSystem(conf)

    def files(self, rel):
        """The .parquet files under ROOT/rel, recursively (relative keys)."""
        out, base = [], self.Path(f"{self.root}/{rel}")
        if not self.fs.exists(base):
            return out
        it = self.fs.listFiles(base, True)
        while it.hasNext():
            p = it.next().getPath().toString()
            name = p.rsplit("/", 1)[-1]
            if name.endswith(".parquet") and not name.startswith((".", "_")):
                out.append(p[p.index(rel):] if rel in p else p)
        return out

    def remove(self, rel):
        self.fs.delete(self.Path(f"{self.root}/{rel}"), False)

    def read(self, rel, base, day):
        """A table's files of `day` as a DataFrame (hive partitions as strings); None when
        there are none."""
        files = [f"{self.root}/{f}" for f in self.files(rel) if partition(f, "date") == day]
        if not files:
            return None
        return (self.spark.read.option("basePath", f"{self.root}/{base}")
                .option("mergeSchema", "true").parquet(*files))


def partition(key, name):
    for seg in key.split("/"):
        if seg.startswith(name + "="):
            return seg[len(name) + 1:]
    return None


def compact_day(spark, lake, day):
    landing = {(partition(k, "vehicle"), k.rsplit("/", 1)[-1][: -len(".parquet")])
               for k in lake.files("derived/recordings") if partition(k, "date") == day}
    gens = {partition(k, "generation") for k in lake.files(f"compacted/recordings/date={day}")}
    current = max(gens) if gens else None
    every = {partition(k, "generation") for t in TABLES
             for k in lake.files(f"compacted/{t}/date={day}")}
    if not landing and every <= {current}:
        print(f"{day}: nothing to compact")
        return
    g = f"{max(int(time.time() * 1000), int(current) + 1 if current else 0):013d}"

    def day_rows(table):
        """The rows every reader counts, with `vehicle` a column."""
        parts = []
        land = lake.read(f"derived/{table}", f"derived/{table}", day)
        if land is not None:
            land = land.where(F.col("date") == day).drop("date")
            parts.append(land)
        if current is not None:
            comp = lake.read(f"compacted/{table}/date={day}/generation={current}",
                             f"compacted/{table}", day)
            if comp is not None:
                comp = comp.drop("date", "generation")
                keys = spark.createDataFrame(sorted(landing) or [("", "")],
                                             "vehicle string, recording_id string")
                comp = comp.join(keys, ["vehicle", "recording_id"], "left_anti")
                parts.append(comp)
        if not parts:
            return None
        out = parts[0]
        for p in parts[1:]:
            out = out.unionByName(p, allowMissingColumns=True)
        return out

    recordings = day_rows("recordings")
    if recordings is None:
        print(f"{day}: no recordings")
        return
    counted = recordings.select("vehicle", "recording_id").distinct().cache()
    for table in TABLES:
        rows = day_rows(table)
        if rows is None:
            continue
        # Only the rows of recordings that count (an orphan part of an unfinished index
        # has no `recordings` row).
        rows = rows.join(counted, ["vehicle", "recording_id"], "left_semi")
        rows = (rows.withColumn("date", F.lit(day)).withColumn("generation", F.lit(g))
                .sortWithinPartitions("vehicle", "recording_id"))
        if table == "recordings":
            rows = rows.coalesce(1)
        rows.write.mode("append").partitionBy("date", "generation").parquet(
            f"{lake.root}/compacted/{table}")
    # Generation g is the day's current one: the landing copies and the others go.
    removed = 0
    compacted = {(r["vehicle"], r["recording_id"]) for r in counted.collect()}
    for vehicle, rec in sorted(landing & compacted):
        for table in reversed(TABLES):
            lake.remove(f"derived/{table}/vehicle={vehicle}/date={day}/{rec}.parquet")
            removed += 1
    for t in TABLES:
        for k in lake.files(f"compacted/{t}/date={day}"):
            if partition(k, "generation") != g:
                lake.remove(k)
                removed += 1
    print(f"{day}: {len(compacted)} recordings (generation {g}); {removed} parts removed")


def main():
    if len(sys.argv) < 3:
        sys.exit("usage: compact.py LAKE DAY [DAY ...]")
    spark = session()
    spark.sparkContext.setLogLevel("ERROR")
    lake = Lake(spark, sys.argv[1])
    for day in sys.argv[2:]:
        compact_day(spark, lake, day)
    spark.stop()


if __name__ == "__main__":
    main()
