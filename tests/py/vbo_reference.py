#!/usr/bin/env python3
"""Independent reference numbers for a .vbo file: parses the text itself (no roadlog code):
coordinates are total minutes, West positive; distance is the sum of haversine steps between
consecutive rows; max speed is the largest `velocity` (km/h).

Usage: vbo_reference.py FILE  -> JSON on stdout
"""
import json, math, sys

def main(path):
    text = open(path, "rb").read().decode("latin-1")
    cols, rows, section = [], [], None
    for line in text.splitlines():
        t = line.strip()
        if t.startswith("[") and t.endswith("]"):
            section = t[1:-1].lower(); continue
        if not t: continue
        if section == "column names": cols = t.split()
        elif section == "data":
            f = t.split()
            if len(f) == len(cols): rows.append(dict(zip(cols, f)))
    R = 6371008.8
    dist, prev = 0.0, None
    for r in rows:
        lat = math.radians(float(r["lat"]) / 60.0)
        lon = math.radians(-float(r["long"]) / 60.0)
        if prev:
            dlat, dlon = lat - prev[0], lon - prev[1]
            a = math.sin(dlat/2)**2 + math.cos(lat)*math.cos(prev[0])*math.sin(dlon/2)**2
            dist += 2 * R * math.asin(math.sqrt(a))
        prev = (lat, lon)
    print(json.dumps({
        "rows": len(rows),
        "first_lat_deg": float(rows[0]["lat"]) / 60.0,
        "first_lon_deg_east": -float(rows[0]["long"]) / 60.0,
        "distance_m": round(dist, 3),
        "max_speed_kmh": max(float(r["velocity"]) for r in rows),
    }, indent=1))

main(sys.argv[1])
