#!/usr/bin/env python3
"""Reference tractive power from NREL FASTSim 3.1.0 for the power-estimator validation.

Builds a deterministic, smooth 10 Hz speed trace (600 s, stops, accelerations up to about
1 m/s², 55 km/h top, grade up to ±2 %), runs it through FASTSim with the study's
three-wheeler, and writes:

  fixtures/fastsim/trace.csv        time_s,speed_mps,grade    (the input, for roadlog's test)
  fixtures/fastsim/reference.json   FASTSim's per-step tractive power and summary figures

FASTSim has no wind; its drag term uses its own air density whatever the vehicle says, and
g ≈ 9.8: the script measures both from FASTSim's own output (rolling and drag power divided
by their formulas) and records them, so the Rust side can use the same constants.
Rotational inertia: roadlog applies the factor 1.04 to the vehicle mass (350 kg), i.e. 14 kg
of equivalent mass; FASTSim models it as wheel inertia, set here to 14·r²/3 per wheel.

Run:  pip install fastsim==3.1.0 && python3 tests/py/fastsim_reference.py
"""
import json
import math
import os
import sys

import fastsim as fsim

M_VEHICLE, M_PAYLOAD = 350.0, 350.0
CRR, CD, AREA, R_WHEEL = 0.0109, 0.4792, 2.09, 0.2365
GAMMA = 1.04
DT = 0.1


def trace():
    """(time, speed, grade) at 10 Hz: cosine-ramped speed changes between targets."""
    # (target km/h, ramp s, hold s)
    plan = [(0, 0, 10), (25, 8, 20), (40, 6, 30), (15, 10, 10), (0, 6, 15), (35, 10, 40),
            (55, 12, 60), (30, 10, 20), (45, 8, 30), (0, 14, 20), (20, 6, 25), (50, 14, 40),
            (10, 12, 10), (0, 4, 20), (30, 8, 50), (0, 10, 30)]
    t, v, out = 0.0, 0.0, []
    for target, ramp, hold in plan:
        v1 = target / 3.6
        n = int(round(ramp / DT))
        for i in range(n):
            x = (i + 1) / n
            out.append(v + (v1 - v) * 0.5 * (1 - math.cos(math.pi * x)))
        v = v1
        out.extend([v] * int(round(hold / DT)))
    out = [0.0] + out
    times = [i * DT for i in range(len(out))]
    grade = [0.02 * math.sin(2 * math.pi * tt / 200.0) for tt in times]
    return times, out, grade


def main():
    times, speeds, grade = trace()
    veh = fsim.Vehicle.from_resource("2022_Renault_Zoe_ZE50_R135.yaml")
    d = veh.to_dict()
    c = d["chassis"]
    c["drag_coef"] = CD
    c["frontal_area_square_meters"] = AREA
    c["wheel_rr_coef"] = CRR
    c["num_wheels"] = 3
    c["wheel_radius_meters"] = R_WHEEL
    c["wheel_inertia_kilogram_square_meters"] = (GAMMA - 1) * M_VEHICLE * R_WHEEL ** 2 / 3
    for k in ("mass_kilograms", "glider_mass_kilograms", "cargo_mass_kilograms"):
        c[k] = None
    d["mass_kilograms"] = M_VEHICLE + M_PAYLOAD
    veh = fsim.Vehicle.from_dict(d)
    veh.set_save_interval(1)
    cyc = fsim.Cycle.from_dict({"time_seconds": times, "speed_meters_per_second": speeds,
                                "grade": grade})
    sd = fsim.SimDrive(veh, cyc)
    sd.run()
    df = sd.to_dataframe()
    col = lambda name: [float(x) for x in df[f"veh.history.{name}"].to_list()]
    p_tr = col("pwr_tractive_watts")
    p_rr = col("pwr_rr_watts")
    p_drag = col("pwr_drag_watts")
    p_acc = col("pwr_accel_watts")
    v_ach = col("speed_ach_meters_per_second")
    if max(abs(a - b) for a, b in zip(v_ach, speeds)) > 1e-6:
        sys.exit("FASTSim did not follow the trace")
    m = M_VEHICLE + M_PAYLOAD
    g_eff, rho_eff = [], []
    for i in range(1, len(speeds)):
        vb = 0.5 * (speeds[i] + speeds[i - 1])
        if vb > 3:
            g_eff.append(p_rr[i] / (m * CRR * math.cos(math.atan(grade[i])) * vb))
            rho_eff.append(p_drag[i] / (0.5 * CD * AREA * vb ** 3))
    m_acc = [p_acc[i] * 2 * DT / (speeds[i] ** 2 - speeds[i - 1] ** 2)
             for i in range(1, len(speeds)) if abs(speeds[i] ** 2 - speeds[i - 1] ** 2) > 0.05]
    if abs(sum(m_acc) / len(m_acc) - m) > 1e-6 * m:
        sys.exit(f"FASTSim's mass is {sum(m_acc) / len(m_acc)}, not {m}")
    g = sum(g_eff) / len(g_eff)
    rho = sum(rho_eff) / len(rho_eff)
    n = len(p_tr)
    rms = math.sqrt(sum(p * p for p in p_tr) / n)
    rms_pos = math.sqrt(sum(max(p, 0) ** 2 for p in p_tr) / n)
    pos = [p for p in p_tr if p > 0]
    here = os.path.dirname(os.path.abspath(__file__))
    out_dir = os.path.join(here, "..", "..", "fixtures", "fastsim")
    os.makedirs(out_dir, exist_ok=True)
    with open(os.path.join(out_dir, "trace.csv"), "w") as f:
        f.write("time_s,speed_mps,grade\n")
        for t, v, gr in zip(times, speeds, grade):
            f.write(f"{t:.1f},{v!r},{gr!r}\n")
    ref = {
        "made_by": "tests/py/fastsim_reference.py with fastsim " + fsim.__version__,
        "vehicle": {"mass_vehicle_kg": M_VEHICLE, "mass_payload_kg": M_PAYLOAD, "crr": CRR,
                    "cd": CD, "frontal_area_m2": AREA, "wheel_radius_m": R_WHEEL,
                    "rotational_inertia_factor": GAMMA, "wind_mps": 0.0},
        "fastsim_g_mps2": g,
        "fastsim_air_density_kgpm3": rho,
        "samples": n,
        "rms_kw": rms / 1000,
        "rms_positive_kw": rms_pos / 1000,
        "mean_positive_kw": sum(pos) / len(pos) / 1000,
        "peak_kw": max(p_tr) / 1000,
        "energy_traction_wh": sum(pos) * DT / 3600,
        "pwr_tractive_kw": [p / 1000 for p in p_tr],
    }
    with open(os.path.join(out_dir, "reference.json"), "w") as f:
        json.dump(ref, f, indent=1)
    print(json.dumps({k: v for k, v in ref.items() if k != "pwr_tractive_kw"}, indent=1))


main()
