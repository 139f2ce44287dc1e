-- The fleet queries of docs/fleet-lake.md, as DuckDB and Spark SQL both run them (the
-- tables are views over the lake's hive-partitioned Parquet: recordings, microtrips,
-- power, coastdown_sets, trace_1hz, with the partition columns vehicle and date).
-- tests/it/lake.rs checks that each gives the numbers of `roadlog fleet summary --json`.

-- name: vehicles
SELECT vehicle, count(*) AS recordings, count(DISTINCT date) AS days,
       sum(distance_km) AS distance_km, sum(duration_s) / 3600 AS hours
FROM recordings GROUP BY vehicle ORDER BY vehicle;

-- name: class_shares
SELECT m.vehicle, m.class, count(*) AS microtrips,
       sum(m.duration_s) / sum(sum(m.duration_s)) OVER (PARTITION BY m.vehicle) AS share
FROM microtrips m JOIN recordings r ON m.vehicle = r.vehicle AND m.recording_id = r.recording_id
WHERE NOT m.coastdown GROUP BY m.vehicle, m.class ORDER BY m.vehicle, m.class;

-- name: fleet_class_shares
SELECT m.class, sum(m.duration_s) / sum(sum(m.duration_s)) OVER () AS share
FROM microtrips m JOIN recordings r ON m.vehicle = r.vehicle AND m.recording_id = r.recording_id
WHERE NOT m.coastdown GROUP BY m.class ORDER BY m.class;

-- name: power
SELECT p.vehicle,
       sqrt(sum(p.rms_kw * p.rms_kw * p.duration_s)
            / sum(CASE WHEN p.rms_kw IS NOT NULL THEN p.duration_s END)) AS rms_kw,
       sqrt(sum(p.rms_positive_kw * p.rms_positive_kw * p.duration_s)
            / sum(CASE WHEN p.rms_positive_kw IS NOT NULL THEN p.duration_s END)) AS rms_positive_kw,
       sum(p.battery_out_wh - p.battery_in_wh) / 1000 AS battery_kwh,
       sum(p.battery_out_wh - p.battery_in_wh)
         / sum(CASE WHEN p.battery_out_wh - p.battery_in_wh IS NOT NULL THEN p.distance_km END)
         AS battery_wh_per_km
FROM power p JOIN recordings r ON p.vehicle = r.vehicle AND p.recording_id = r.recording_id
GROUP BY p.vehicle ORDER BY p.vehicle;

-- name: coastdown
SELECT s.vehicle, count(*) AS coastdown_sets,
       sum(CASE WHEN s.crr_ci95 > 0 THEN s.crr / (s.crr_ci95 * s.crr_ci95) END)
         / sum(CASE WHEN s.crr_ci95 > 0 AND s.crr IS NOT NULL THEN 1 / (s.crr_ci95 * s.crr_ci95) END) AS crr,
       1 / sqrt(sum(CASE WHEN s.crr_ci95 > 0 AND s.crr IS NOT NULL THEN 1 / (s.crr_ci95 * s.crr_ci95) END)) AS crr_ci95,
       sum(CASE WHEN s.cd_ci95 > 0 THEN s.cd / (s.cd_ci95 * s.cd_ci95) END)
         / sum(CASE WHEN s.cd_ci95 > 0 AND s.cd IS NOT NULL THEN 1 / (s.cd_ci95 * s.cd_ci95) END) AS cd,
       1 / sqrt(sum(CASE WHEN s.cd_ci95 > 0 AND s.cd IS NOT NULL THEN 1 / (s.cd_ci95 * s.cd_ci95) END)) AS cd_ci95
FROM coastdown_sets s JOIN recordings r ON s.vehicle = r.vehicle AND s.recording_id = r.recording_id
WHERE s.accepted GROUP BY s.vehicle ORDER BY s.vehicle;

-- name: daily
WITH d AS (SELECT vehicle, date, sum(distance_km) AS km FROM recordings GROUP BY vehicle, date),
     e AS (SELECT p.vehicle, p.date, sum(p.battery_out_wh - p.battery_in_wh) AS wh,
                  sum(CASE WHEN p.battery_out_wh - p.battery_in_wh IS NOT NULL THEN p.distance_km END) AS km
           FROM power p JOIN recordings r ON p.vehicle = r.vehicle AND p.recording_id = r.recording_id
           GROUP BY p.vehicle, p.date),
     v AS (SELECT d.km AS km, coalesce(e.wh, 0) / 1000 AS kwh,
                  CASE WHEN e.km > 0 THEN e.wh / e.km END AS wh_per_km
           FROM d LEFT JOIN e ON d.vehicle = e.vehicle AND d.date = e.date)
SELECT count(*) AS vehicle_days,
       percentile_cont(0.5) WITHIN GROUP (ORDER BY km) AS km_p50,
       percentile_cont(0.95) WITHIN GROUP (ORDER BY km) AS km_p95,
       max(km) AS km_max,
       percentile_cont(0.5) WITHIN GROUP (ORDER BY kwh) AS kwh_p50,
       percentile_cont(0.95) WITHIN GROUP (ORDER BY kwh) AS kwh_p95,
       max(kwh) AS kwh_max,
       percentile_cont(0.5) WITHIN GROUP (ORDER BY wh_per_km) AS wh_per_km_p50,
       percentile_cont(0.95) WITHIN GROUP (ORDER BY wh_per_km) AS wh_per_km_p95,
       max(wh_per_km) AS wh_per_km_max
FROM v;

-- name: crr_cd_over_time
SELECT s.vehicle, CAST(s.start_utc AS STRING) AS start_utc, s.crr, s.crr_ci95, s.cd, s.cd_ci95, s.pairs
FROM coastdown_sets s WHERE s.accepted ORDER BY s.vehicle, s.start_utc;
