#!/usr/bin/env python3
"""pyubx2 (an independent UBX decoder and encoder) beside roadlog's UBX reading.

Usage:
  ubx_reference.py compare RAW MCAP [MCAP ...]
      Decode every NAV-PVT of the raw capture RAW with pyubx2 and compare it value for value
      with the fixes on /gnss/fields of roadlog's recording (its files in order) (time, position, speeds,
      accuracies, flags). Prints a JSON summary; exits 1 with the first difference.
  ubx_reference.py counts RAW
      What pyubx2 finds in RAW: UBX messages by identity, NMEA and RTCM3 counts (JSON).
  ubx_reference.py session --hz HZ --seconds S --out FILE [--nmea]
      A moving session (accelerate, cruise, coast, stop) as pyubx2-encoded NAV-PVT frames at
      HZ, starting 2026-03-01 09:00:00 UTC; --nmea interleaves a GGA/RMC pair per epoch as a
      u-blox with NMEA left on does. Prints nothing; the expected values come from `compare`.
  ubx_reference.py from-mcap MCAP OUT
      Every fix on /gnss/fields of a roadlog recording, encoded as a NAV-PVT by pyubx2 (the
      same session as u-blox frames, for the coast-down and power comparison).
"""
import json
import math
import sys
from datetime import datetime, timedelta, timezone

from pyubx2 import UBXMessage, UBXReader, NMEA_PROTOCOL, UBX_PROTOCOL, RTCM3_PROTOCOL

SCALED = {"lat": 1e-7, "lon": 1e-7, "headMot": 1e-5, "headAcc": 1e-5, "pDOP": 1e-2}


def nav_pvts(path):
    out = []
    with open(path, "rb") as s:
        r = UBXReader(s, protfilter=UBX_PROTOCOL | NMEA_PROTOCOL | RTCM3_PROTOCOL,
                      quitonerror=0, validate=1)
        for _, p in r:
            if p is not None and getattr(p, "identity", "") == "NAV-PVT":
                out.append(p)
    return out


def raw(p, name):
    """An attribute as the integer on the wire."""
    v = getattr(p, name)
    return round(v / SCALED[name]) if name in SCALED else v


def mcap_fixes(path):
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory
    with open(path, "rb") as f:
        r = make_reader(f, decoder_factories=[DecoderFactory()])
        return [m for _, _, _, m in r.iter_decoded_messages(topics=["/gnss/fields"])]


def expected(p):
    """What roadlog must record for a NAV-PVT, in the units of the wire."""
    valid_time = p.validDate and p.validTime
    utc = None
    if valid_time:
        t = datetime(p.year, p.month, p.day, p.hour, p.min, tzinfo=timezone.utc)
        utc = (int(t.timestamp()) + p.second) * 10**9 + p.nano
    position = not p.invalidLlh
    flags = p.gnssFixOk | p.diffSoln << 1 | p.psmState << 2 | p.headVehValid << 5 | p.carrSoln << 6
    return {
        "utc_ns": utc,
        "itow_ms": p.iTOW,
        "nano_ns": p.nano,
        "time_accuracy_ns": p.tAcc,
        "valid_flags": p.validDate | p.validTime << 1 | p.fullyResolved << 2 | p.validMag << 3,
        "fix_flags": flags,
        "fix_flags2": p.confirmedAvai << 5 | p.confirmedDate << 6 | p.confirmedTime << 7,
        "fix_flags3_invalid_llh": p.invalidLlh,
        "fix_type": p.fixType,
        "fix_valid": bool(p.gnssFixOk) and p.fixType in (2, 3, 4),
        "dgps": bool(p.diffSoln),
        "satellites": p.numSV,
        "lat_e7": raw(p, "lat") if position else None,
        "lon_e7": raw(p, "lon") if position else None,
        "hmsl_mm": p.hMSL if position else None,
        "height_mm": p.height if position else None,
        "gspeed_mmps": p.gSpeed,
        "veln_mmps": p.velN,
        "vele_mmps": p.velE,
        "veld_mmps": p.velD,
        "headmot_e5": raw(p, "headMot"),
        "hacc_mm": p.hAcc,
        "vacc_mm": p.vAcc,
        "sacc_mmps": p.sAcc,
        "headacc_e5": raw(p, "headAcc"),
        "pdop_e2": raw(p, "pDOP"),
    }


def got(m):
    """roadlog's recorded fix in the same units."""
    e = dict(m.extra)
    has = lambda n: m.HasField(n)
    r = lambda x, k: round(x * k)
    return {
        "utc_ns": m.utc_ns if has("utc_ns") else None,
        "itow_ms": int(e["itow_ms"]),
        "nano_ns": int(e["nano_ns"]),
        "time_accuracy_ns": int(e["time_accuracy_ns"]),
        "valid_flags": int(e["valid_flags"]) & 0x0F,
        "fix_flags": int(e["fix_flags"]),
        "fix_flags2": int(e["fix_flags2"]) & 0xE0,
        "fix_flags3_invalid_llh": int(e["fix_flags3"]) & 1,
        "fix_type": m.fix_type,
        "fix_valid": m.fix_valid,
        "dgps": m.dgps,
        "satellites": m.satellites,
        "lat_e7": r(m.latitude_deg, 1e7) if has("latitude_deg") else None,
        "lon_e7": r(m.longitude_deg, 1e7) if has("longitude_deg") else None,
        "hmsl_mm": r(m.height_m, 1e3) if has("height_m") else None,
        "height_mm": r(e["height_ellipsoid_m"], 1e3) if "height_ellipsoid_m" in e else None,
        "gspeed_mmps": r(m.speed_mps, 1e3),
        "veln_mmps": r(e["velocity_north_mps"], 1e3),
        "vele_mmps": r(e["velocity_east_mps"], 1e3),
        "veld_mmps": r(-m.vertical_velocity_mps, 1e3),
        "headmot_e5": r(m.heading_deg, 1e5),
        "hacc_mm": r(m.horizontal_accuracy_m, 1e3),
        "vacc_mm": r(m.vertical_accuracy_m, 1e3),
        "sacc_mmps": r(m.speed_accuracy_mps, 1e3),
        "headacc_e5": r(m.heading_accuracy_deg, 1e5),
        "pdop_e2": r(m.pdop, 1e2),
    }


def compare(raw_path, *mcap_paths):
    want = [expected(p) for p in nav_pvts(raw_path)]
    have = [got(m) for path in mcap_paths for m in mcap_fixes(path)]
    if len(want) != len(have):
        print(f"ubx_reference: {len(want)} NAV-PVT in {raw_path}, {len(have)} fixes recorded",
              file=sys.stderr)
        sys.exit(1)
    for i, (w, h) in enumerate(zip(want, have)):
        for k in w:
            if w[k] != h[k]:
                print(f"ubx_reference: fix {i}: {k} pyubx2 {w[k]!r}, roadlog {h[k]!r}",
                      file=sys.stderr)
                sys.exit(1)
    print(json.dumps({"nav_pvt": len(want), "fields": len(want[0]) if want else 0,
                      "timed": sum(w["utc_ns"] is not None for w in want)}))


def counts(raw_path):
    c = {"ubx": {}, "nmea": 0, "rtcm3": 0}
    with open(raw_path, "rb") as s:
        r = UBXReader(s, protfilter=UBX_PROTOCOL | NMEA_PROTOCOL | RTCM3_PROTOCOL,
                      quitonerror=0, validate=1)
        for raw_bytes, p in r:
            if p is None:
                continue
            if raw_bytes[:2] == b"\xb5\x62":
                c["ubx"][p.identity] = c["ubx"].get(p.identity, 0) + 1
            elif raw_bytes[:1] == b"$":
                c["nmea"] += 1
            else:
                c["rtcm3"] += 1
    print(json.dumps(c))


def nmea(body):
    cs = 0
    for ch in body.encode():
        cs ^= ch
    return f"${body}*{cs:02X}\r\n".encode()


def pvt_message(t, itow_ms, lat, lon, h_msl, speed, heading, vdown, sacc, hacc):
    """One NAV-PVT, encoded by pyubx2."""
    sec_start = t.replace(microsecond=0)
    nano = int(round((t - sec_start) / timedelta(microseconds=1))) * 1000
    rad = math.radians(heading)
    return UBXMessage(
        "NAV", "NAV-PVT", 0,
        iTOW=itow_ms, year=t.year, month=t.month, day=t.day, hour=t.hour, min=t.minute,
        second=t.second, validDate=1, validTime=1, fullyResolved=1, tAcc=25, nano=nano,
        fixType=3, gnssFixOk=1, confirmedAvai=1, confirmedDate=1, confirmedTime=1, numSV=14,
        lon=lon, lat=lat, height=round(h_msl * 1000) + 47000, hMSL=round(h_msl * 1000),
        hAcc=hacc, vAcc=2 * hacc, velN=round(speed * 1000 * math.cos(rad)),
        velE=round(speed * 1000 * math.sin(rad)), velD=round(vdown * 1000),
        gSpeed=round(speed * 1000), headMot=heading, sAcc=sacc, headAcc=0.8, pDOP=1.3,
    ).serialize()


def session(hz, seconds, out, with_nmea):
    start = datetime(2026, 3, 1, 9, 0, 0, tzinfo=timezone.utc)
    itow0 = 0 * 86400 * 1000 + 9 * 3600 * 1000  # Sunday 09:00 GPS (leap seconds ignored)
    lat, lon, v, heading = 12.9716, 77.5946, 0.0, 35.0
    n = int(seconds * hz)
    with open(out, "wb") as f:
        for k in range(n):
            ts = k / hz
            # Accelerate to 14 m/s, cruise, coast down, brake to a stop.
            if ts < 10:
                a = 1.4
            elif ts < 20:
                a = 0.0
            elif v > 4.0:
                a = -0.35
            else:
                a = -1.0
            v = max(0.0, v + a / hz) if k else 0.0
            heading = (heading + 0.5 / hz) % 360.0
            rad = math.radians(heading)
            lat += v / hz * math.cos(rad) / 111_320.0
            lon += v / hz * math.sin(rad) / (111_320.0 * math.cos(math.radians(lat)))
            t = start + timedelta(milliseconds=round(1000 * k / hz))
            itow = itow0 + round(1000 * k / hz)
            if with_nmea:
                hms = t.strftime("%H%M%S") + f".{t.microsecond // 10000:02d}"
                f.write(nmea(f"GNGGA,{hms},1258.29,N,07735.67,E,1,14,0.9,920.0,M,-86.0,M,,"))
            f.write(pvt_message(t, itow, round(lat, 7), round(lon, 7), 920.0 + 0.01 * k / hz,
                                v, round(heading, 5), 0.0, 80 + k % 40, 1400 + k % 600))


def from_mcap(mcap_path, out):
    with open(out, "wb") as f:
        for m in mcap_fixes(mcap_path):
            if not m.HasField("utc_ns"):
                continue
            t = datetime.fromtimestamp(m.utc_ns // 10**9, tz=timezone.utc) + timedelta(
                microseconds=(m.utc_ns % 10**9) // 1000)
            itow = (m.utc_ns // 10**6) % (604800 * 1000)
            vdown = -m.vertical_velocity_mps if m.HasField("vertical_velocity_mps") else 0.0
            f.write(pvt_message(t, itow, round(m.latitude_deg, 7), round(m.longitude_deg, 7),
                                m.height_m, m.speed_mps, round(m.heading_deg % 360.0, 5),
                                vdown, 50, 1500))


def main():
    cmd = sys.argv[1] if len(sys.argv) > 1 else ""
    args = sys.argv[2:]
    if cmd == "compare" and len(args) >= 2:
        compare(*args)
    elif cmd == "counts" and len(args) == 1:
        counts(*args)
    elif cmd == "session":
        opt = lambda k, d=None: args[args.index(k) + 1] if k in args else d
        session(float(opt("--hz")), float(opt("--seconds")), opt("--out"), "--nmea" in args)
    elif cmd == "from-mcap" and len(args) == 2:
        from_mcap(*args)
    else:
        print(__doc__, file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    main()
