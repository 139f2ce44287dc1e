#!/usr/bin/env python3
"""Reference numbers for roadlog's power estimator on real GNSS traces (issues 19 and 31).

Input: fixtures/road-america-run05.vbo (a real Racelogic Video VBOX HD2 at 25 Hz, 223 s at
Road America, 0-265 km/h; MIT, see fixtures/README.md). Parsed here on its own (no roadlog
code): time of day HHMMSS.sss, `velocity` km/h, `vert-vel` m/s.

1. Zero-phase reference for acceleration: the speed resampled to an even 25 Hz grid, a 4th-order
   Butterworth low-pass (cut-off CUTOFF_HZ) run forwards and backwards over the whole trace
   (scipy.signal.filtfilt), differentiated with central differences.
2. Grade as roadlog derives it (docs: v_z / v above 1 m/s, first-order filter with a 1 s time
   constant on fix time, held below 1 m/s): an input both sides must share, written with it.
3. NREL FASTSim 3.1 on that trace resampled to an even 10 Hz, for a stated vehicle (a 1 000 kg
   car: below), twice: on the zero-phase filtered speed (the reference) and on the raw speed
   (what FASTSim's backward differences make of receiver noise).

4. The zero-phase power reference itself (issue 31): tractive power from the filtered speed and
   its derivative, P = v·(m_eff·a + m·g·(Crr·cos θ + sin θ) + ½·ρ·Cd·A·v²), RMS and traction
   energy weighted by each row's interval to the next (0 across a gap over 0.5 s), as roadlog
   weighs its samples; for Run05 and Run01 (fixtures/road-america-run01.vbo, MIT too).

Writes fixtures/real-trace/reference.json (the vehicle, FASTSim's rho and g measured from its
own output, RMS power both ways, traction energy, for both runs; `zero_phase` per trace) and
fixtures/real-trace/accel-reference.csv (time since the first row, a_ref, grade at 25 Hz).

Run:  pip install fastsim==3.1.0 scipy && python3 tests/py/real_trace_reference.py

By hand, on a trace that must not be copied here (the GPL 25 Hz NMEA trace of
../shared/data/real): `python3 tests/py/real_trace_reference.py --nmea FILE` prints the
zero-phase reference for it (RMC speeds with a valid checksum, grade 0: NMEA has no vertical
velocity) and writes nothing.
"""
import json
import math
import os
import sys

import fastsim as fsim
import numpy as np
from scipy.signal import butter, filtfilt

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.join(HERE, "..", "..")
VBO = os.path.join(ROOT, "fixtures", "road-america-run05.vbo")
OUT = os.path.join(ROOT, "fixtures", "real-trace")

# The stated vehicle (a small race car with driver; no wind on a closed track).
M_VEHICLE, M_PAYLOAD = 900.0, 100.0
CRR, CD, AREA, R_WHEEL = 0.012, 0.35, 1.9, 0.32
GAMMA = 1.04
WHEELS = 4
CUTOFF_HZ = 1.0
# g and air density of the zero-phase reference (roadlog's defaults; the FASTSim runs measure
# FASTSim's own).
G_REF, RHO_REF = 9.81, 1.2
RUN01 = os.path.join(ROOT, "fixtures", "road-america-run01.vbo")
RATE_HZ = 25.0
FASTSIM_DT = 0.1


def read_vbo(path):
    text = open(path, "rb").read().decode("latin-1")
    cols, rows, section = [], [], None
    for line in text.splitlines():
        t = line.strip()
        if t.startswith("[") and t.endswith("]"):
            section = t[1:-1].lower()
            continue
        if not t:
            continue
        if section == "column names":
            cols = t.split()
        elif section == "data":
            f = t.split()
            if len(f) == len(cols):
                rows.append(dict(zip(cols, f)))
    out = []
    for r in rows:
        hms = r["time"]
        tod = int(hms[0:2]) * 3600 + int(hms[2:4]) * 60 + float(hms[4:])
        out.append((tod, float(r["velocity"]) / 3.6, float(r["vert-vel"])))
    # Keep time increasing (a logger may repeat a stamp): later duplicates are dropped.
    kept = [out[0]]
    for x in out[1:]:
        if x[0] > kept[-1][0]:
            kept.append(x)
    t0 = kept[0][0]
    return [(t - t0, v, vz) for t, v, vz in kept], len(out) - len(kept)


def read_nmea_rmc(path):
    """(t since the first, speed m/s) of each RMC sentence with a valid checksum and fix, time
    increasing; the count of sentences dropped."""
    out, dropped = [], 0
    for line in open(path, "rb").read().decode("latin-1").splitlines():
        line = line.strip()
        if not line.startswith("$GPRMC") and not line.startswith("$GNRMC"):
            continue
        if "*" not in line:
            dropped += 1
            continue
        body, ck = line[1:].rsplit("*", 1)
        x = 0
        for ch in body:
            x ^= ord(ch)
        f = body.split(",")
        try:
            ok = x == int(ck[:2], 16) and len(f) > 7 and f[2] == "A"
            hms = f[1]
            tod = int(hms[0:2]) * 3600 + int(hms[2:4]) * 60 + float(hms[4:])
            v = float(f[7]) * 1852.0 / 3600.0
        except ValueError:
            ok = False
        if not ok or (out and tod <= out[-1][0]):
            dropped += 1
            continue
        out.append((tod, v))
    t0 = out[0][0]
    return [(t - t0, v, 0.0) for t, v in out], dropped


def zero_phase(t, v, grade):
    """The zero-phase tractive power reference on rows (t, v, grade): RMS kW and traction Wh."""
    rate = round(1.0 / float(np.median(np.diff(t))))
    grid = np.arange(0.0, t[-1] + 1e-9, 1.0 / rate)
    b, a = butter(4, CUTOFF_HZ / (rate / 2))
    v_f = filtfilt(b, a, np.interp(grid, t, v))
    a_f = np.gradient(v_f, grid)
    vr, ar = np.maximum(np.interp(t, grid, v_f), 0.0), np.interp(t, grid, a_f)
    th = np.arctan(grade)
    m, m_eff = M_VEHICLE + M_PAYLOAD, GAMMA * M_VEHICLE + M_PAYLOAD
    f = m_eff * ar + m * G_REF * (CRR * np.cos(th) + np.sin(th)) + 0.5 * RHO_REF * CD * AREA * vr ** 2
    p = f * vr
    dt = np.append(np.diff(t), 0.0)
    dt[dt > 0.5] = 0.0
    return {
        "rate_hz": rate,
        "rms_kw": float(math.sqrt(np.sum(p * p * dt) / np.sum(dt)) / 1000),
        "energy_traction_wh": float(np.sum(np.maximum(p, 0) * dt) / 3600),
    }


def roadlog_grade(rows):
    """The grade roadlog's derive stage gives each row."""
    grade, last, out = None, None, []
    for t, v, vz in rows:
        if last is not None:
            dt = t - last
            if dt > 0 and v >= 1.0:
                g = vz / v
                k = 1.0 - math.exp(-dt / 1.0)
                grade = g if grade is None else grade + k * (g - grade)
        last = t
        out.append(grade if grade is not None else 0.0)
    return out


def fastsim_run(times, speeds, grade):
    veh = fsim.Vehicle.from_resource("2012_Ford_Fusion.yaml")
    d = veh.to_dict()
    c = d["chassis"]
    c["drag_coef"] = CD
    c["frontal_area_square_meters"] = AREA
    c["wheel_rr_coef"] = CRR
    c["num_wheels"] = WHEELS
    c["wheel_radius_meters"] = R_WHEEL
    c["wheel_inertia_kilogram_square_meters"] = (GAMMA - 1) * M_VEHICLE * R_WHEEL ** 2 / WHEELS
    for k in ("mass_kilograms", "glider_mass_kilograms", "cargo_mass_kilograms"):
        c[k] = None
    d["mass_kilograms"] = M_VEHICLE + M_PAYLOAD
    # The trace is a flying lap: FASTSim starts at its first speed, and its tyre-grip limit
    # (not part of the road-load physics compared here) is lifted, as are the engine's power
    # limits: the trace must be followed, not clipped.
    d["state"]["speed_ach_meters_per_second"] = float(speeds[0])
    c["wheel_fric_coef"] = 10.0
    # A race car's power: the trace must be followed, not clipped by the Zoe's motor.
    for part in next(iter(d["pt_type"].values())).values():
        if isinstance(part, dict) and "pwr_out_max_watts" in part:
            part["pwr_out_max_watts"] = 1e8
    veh = fsim.Vehicle.from_dict(d)
    veh.set_save_interval(1)
    cyc = fsim.Cycle.from_dict({"time_seconds": list(times),
                                "speed_meters_per_second": list(speeds),
                                "grade": list(grade)})
    sd = fsim.SimDrive(veh, cyc)
    sd.run()
    df = sd.to_dataframe()
    col = lambda name: np.array([float(x) for x in df[f"veh.history.{name}"].to_list()])
    v_ach = col("speed_ach_meters_per_second")
    follow = float(np.max(np.abs(v_ach - np.asarray(speeds))))
    if follow > 1e-3:
        raise SystemExit(f"FASTSim did not follow the trace (max {follow} m/s off)")
    p_tr, p_rr, p_drag = col("pwr_tractive_watts"), col("pwr_rr_watts"), col("pwr_drag_watts")
    vb = 0.5 * (np.asarray(speeds)[1:] + np.asarray(speeds)[:-1])
    m = M_VEHICLE + M_PAYLOAD
    ok = vb > 3
    g = float(np.mean(p_rr[1:][ok] / (m * CRR * np.cos(np.arctan(np.asarray(grade)[1:][ok])) * vb[ok])))
    rho = float(np.mean(p_drag[1:][ok] / (0.5 * CD * AREA * vb[ok] ** 3)))
    n = len(p_tr)
    return {
        "samples": n,
        "rms_kw": float(math.sqrt(np.sum(p_tr ** 2) / n) / 1000),
        "rms_positive_kw": float(math.sqrt(np.sum(np.maximum(p_tr, 0) ** 2) / n) / 1000),
        "energy_traction_wh": float(np.sum(np.maximum(p_tr, 0)) * FASTSIM_DT / 3600),
        "peak_kw": float(np.max(p_tr) / 1000),
        "fastsim_g_mps2": g,
        "fastsim_air_density_kgpm3": rho,
    }


def main():
    if len(sys.argv) == 3 and sys.argv[1] == "--nmea":
        rows, dropped = read_nmea_rmc(sys.argv[2])
        t = np.array([r[0] for r in rows])
        ref = zero_phase(t, np.array([r[1] for r in rows]), np.zeros(len(rows)))
        ref.update({"rows": len(rows), "dropped": dropped, "duration_s": float(t[-1])})
        print(json.dumps(ref, indent=1))
        return
    rows, dropped = read_vbo(VBO)
    t = np.array([r[0] for r in rows])
    v = np.array([r[1] for r in rows])
    grade_rows = np.array(roadlog_grade(rows))
    # Even 25 Hz grid over the trace.
    grid = np.arange(0.0, t[-1] + 1e-9, 1.0 / RATE_HZ)
    v_grid = np.interp(grid, t, v)
    b, a = butter(4, CUTOFF_HZ / (RATE_HZ / 2))
    v_filt = filtfilt(b, a, v_grid)
    a_ref = np.gradient(v_filt, grid)
    os.makedirs(OUT, exist_ok=True)
    # The reference acceleration at each row's own time.
    a_rows = np.interp(t, grid, a_ref)
    with open(os.path.join(OUT, "accel-reference.csv"), "w") as f:
        f.write("time_s,accel_ref_mps2,grade\n")
        for x, y, g in zip(t, a_rows, grade_rows):
            f.write(f"{x:.3f},{y:.6f},{g:.6f}\n")
    # FASTSim at an even 10 Hz, on the filtered and on the raw speed, with roadlog's grade.
    fs_t = np.arange(0.0, t[-1] + 1e-9, FASTSIM_DT)
    fs_grade = np.interp(fs_t, t, grade_rows)
    filt = fastsim_run(fs_t, np.maximum(np.interp(fs_t, grid, v_filt), 0.0), fs_grade)
    raw = fastsim_run(fs_t, np.interp(fs_t, t, v), fs_grade)
    ref = {
        "made_by": "tests/py/real_trace_reference.py with fastsim " + fsim.__version__
                   + ", scipy Butterworth order 4, cut-off " + str(CUTOFF_HZ) + " Hz, filtfilt",
        "vehicle": {"mass_vehicle_kg": M_VEHICLE, "mass_payload_kg": M_PAYLOAD, "crr": CRR,
                    "cd": CD, "frontal_area_m2": AREA, "wheel_radius_m": R_WHEEL,
                    "rotational_inertia_factor": GAMMA, "wind_mps": 0.0},
        "rows": len(rows),
        "duplicate_rows_dropped": dropped,
        "duration_s": float(t[-1]),
        "cutoff_hz": CUTOFF_HZ,
        "fastsim_filtered": filt,
        "fastsim_raw": raw,
        "zero_phase": {},
    }
    for name, path in (("run05", VBO), ("run01", RUN01)):
        rs, _ = read_vbo(path)
        tt = np.array([r[0] for r in rs])
        ref["zero_phase"][name] = zero_phase(tt, np.array([r[1] for r in rs]),
                                             np.array(roadlog_grade(rs)))
    with open(os.path.join(OUT, "reference.json"), "w") as f:
        json.dump(ref, f, indent=1)
    print(json.dumps(ref, indent=1))


main()
