#!/usr/bin/env python3
"""A fake u-blox receiver on a pseudo-terminal, built on pyubx2 (an independent UBX encoder
and decoder), for tests/it/ubx_receiver.rs.

Usage: ublox_receiver.py --link PATH --hz HZ --seconds S [--answer ack|nak|silent]
                         [--protver 27.11|none] [--nmea] [--garbage SEED]
                         [--replug-at S] [--sent FILE] [--log FILE] [--go-on-stdin]

It makes a pty, links PATH to it, and from the first byte roadlog writes (or a line on stdin
with --go-on-stdin) sends a moving session at HZ: per epoch an NMEA GGA (with --nmea, until
an acknowledged set-up turns NMEA off) and a NAV-PVT, both pyubx2-encoded. It parses what
roadlog sends with pyubx2 and answers MON-VER polls (PROTVER=--protver; `none`: no answer)
and CFG messages with ACK-ACK (--answer ack: the set-up then takes effect — rate, NMEA off),
ACK-NAK, or silence. --garbage SEED puts random bytes between some epochs. --replug-at S
closes the pty after S seconds of session and opens a new one behind PATH, as a USB replug
does (the receiver then forgets its RAM set-up and waits for roadlog again).
--sent FILE: every NAV-PVT frame it sent; --log FILE: JSON of what it received and did.
"""
import argparse
import json
import math
import os
import random
import select
import struct
import sys
import time
import tty
from datetime import datetime, timedelta, timezone

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from ubx_reference import nmea, pvt_message  # noqa: E402
from pyubx2 import UBXMessage, UBXReader, SET, POLL  # noqa: E402


def frames(buf):
    """Whole UBX frames at the start of buf (bytes before a sync are dropped)."""
    out = []
    while True:
        i = buf.find(b"\xb5\x62")
        if i < 0:
            return out, b""
        buf = buf[i:]
        if len(buf) < 8:
            return out, buf
        n = struct.unpack("<H", buf[4:6])[0]
        if len(buf) < 8 + n:
            return out, buf
        out.append(buf[:8 + n])
        buf = buf[8 + n:]


class Pty:
    def __init__(self, link):
        self.link = link
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        tmp = link + ".new"
        if os.path.lexists(tmp):
            os.unlink(tmp)
        os.symlink(os.ttyname(self.slave), tmp)
        os.replace(tmp, link)

    def close(self):
        # Unplugged: the link goes first, as a /dev/serial/by-id/ name does. Closing first
        # would leave the link naming a freed /dev/pts/N that another test's pty may get,
        # and roadlog's reopen would read that one (seen as fixes from two receivers).
        if os.path.lexists(self.link):
            os.unlink(self.link)
        os.close(self.master)
        os.close(self.slave)


class Receiver:
    def __init__(self, a):
        self.a = a
        self.log = {"received": [], "answers": [], "epochs": 0, "replugs": 0, "rates": []}
        self.sent = open(a.sent, "wb") if a.sent else None
        self.rng = random.Random(a.garbage) if a.garbage is not None else None
        self.reset_setup()
        self.inbox = b""

    def reset_setup(self):
        self.hz = self.a.hz
        self.nmea_on = self.a.nmea

    def write(self, pty, data):
        os.write(pty.master, data)

    def answer(self, pty, raw):
        cls, mid = raw[2], raw[3]
        mode = POLL if len(raw) == 8 else SET
        try:
            m = UBXReader.parse(raw, msgmode=mode)
        except Exception as e:  # noqa: BLE001 - logged for the test to see
            self.log["received"].append({"identity": f"unparsable {cls:#x} {mid:#x}",
                                         "error": str(e)})
            return
        attrs = {k: v for k, v in vars(m).items() if not k.startswith("_")}
        self.log["received"].append({"identity": m.identity, "attrs": attrs})
        if m.identity == "MON-VER":
            if self.a.protver != "none":
                ext = f"PROTVER={self.a.protver}".encode().ljust(30, b"\0")
                payload = b"ROM SPG 5.10 (7b202e)".ljust(30, b"\0") + b"000A0000".ljust(10, b"\0")
                payload += b"FWVER=SPG 5.10".ljust(30, b"\0") + ext
                self.write(pty, UBXMessage("MON", "MON-VER", 0, payload=payload).serialize())
            return
        if cls != 0x06 or self.a.answer == "silent":
            return
        ack = self.a.answer == "ack"
        reply = UBXMessage("ACK", "ACK-ACK" if ack else "ACK-NAK", 0, clsID=cls, msgID=mid)
        self.write(pty, reply.serialize())
        self.log["answers"].append(m.identity)
        if ack:
            self.apply(m, attrs)

    def apply(self, m, attrs):
        rate_ms = attrs.get("CFG_RATE_MEAS") or (attrs.get("measRate")
                                                 if m.identity == "CFG-RATE" else None)
        if rate_ms:
            self.hz = 1000.0 / rate_ms
            self.log["rates"].append(self.hz)
        if attrs.get("CFG_UART1OUTPROT_NMEA") == 0 or attrs.get("CFG_USBOUTPROT_NMEA") == 0:
            self.nmea_on = False
        if m.identity == "CFG-MSG" and attrs.get("msgClass") == 0xF0 and attrs.get("rateUART1", 1) == 0:
            self.nmea_on = False

    def read(self, pty, timeout):
        r, _, _ = select.select([pty.master], [], [], max(0.0, timeout))
        if not r:
            return False
        try:
            data = os.read(pty.master, 4096)
        except OSError:
            return False
        self.inbox += data
        got, self.inbox = frames(self.inbox)
        for f in got:
            self.answer(pty, f)
        return True

    def wait_for_roadlog(self, pty):
        if self.a.go_on_stdin and self.log["replugs"] == 0:
            sys.stdin.readline()
            return
        if self.a.go_on_stdin:
            time.sleep(1.5)  # roadlog's reopen backoff; its open flushes what came before
            return
        seen = len(self.log["received"])
        deadline = time.time() + 15
        while not self.inbox and len(self.log["received"]) == seen and time.time() < deadline:
            self.read(pty, 0.05)

    def run(self):
        start = datetime(2026, 3, 1, 9, 0, 0, tzinfo=timezone.utc)
        pty = Pty(self.a.link)
        self.wait_for_roadlog(pty)
        ts, lat, lon, v, heading = 0.0, 12.9716, 77.5946, 0.0, 35.0
        replugged = False
        next_due = time.time()
        k = 0
        while ts < self.a.seconds:
            if self.a.replug_at is not None and not replugged and ts >= self.a.replug_at:
                replugged = True
                pty.close()
                time.sleep(0.3)
                self.log["replugs"] += 1
                self.reset_setup()
                self.inbox = b""
                pty = Pty(self.a.link)
                self.wait_for_roadlog(pty)
                next_due = time.time()
            dt = 1.0 / self.hz
            a = 1.2 if ts < 8 else (0.0 if ts < 14 else -0.4)
            v = max(0.0, v + a * dt) if k else 0.0
            heading = (heading + 1.0 * dt) % 360.0
            rad = heading * 3.141592653589793 / 180
            lat += v * dt * math.cos(rad) / 111_320.0
            lon += v * dt * math.sin(rad) / 109_000.0
            t = start + timedelta(milliseconds=round(1000 * ts))
            out = b""
            if self.rng is not None and self.rng.random() < 0.07:
                out += bytes(self.rng.randrange(256) for _ in range(self.rng.randrange(20, 90)))
            if self.nmea_on:
                out += nmea("GNGGA," + t.strftime("%H%M%S") + ".00,1258.29,N,07735.67,E,1,14,0.9,920.0,M,-86.0,M,,")
            pvt = pvt_message(t, 9 * 3600 * 1000 + round(1000 * ts), round(lat, 7), round(lon, 7),
                              920.0, v, round(heading, 5), 0.0, 60 + k % 30, 1800 + k % 500)
            out += pvt
            self.write(pty, out)
            if self.sent:
                self.sent.write(pvt)
            self.log["epochs"] += 1
            k += 1
            ts += dt
            next_due += dt
            while True:
                left = next_due - time.time()
                if left <= 0:
                    break
                self.read(pty, left)
        # Let roadlog read the last bytes before the pty goes.
        end = time.time() + 0.5
        while time.time() < end:
            self.read(pty, end - time.time())
        pty.close()
        if self.sent:
            self.sent.close()
        if self.a.log:
            with open(self.a.log, "w") as f:
                json.dump(self.log, f, default=str)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--link", required=True)
    ap.add_argument("--hz", type=float, required=True)
    ap.add_argument("--seconds", type=float, required=True)
    ap.add_argument("--answer", default="ack", choices=["ack", "nak", "silent"])
    ap.add_argument("--protver", default="27.11")
    ap.add_argument("--nmea", action="store_true")
    ap.add_argument("--garbage", type=int, default=None)
    ap.add_argument("--replug-at", type=float, default=None)
    ap.add_argument("--sent")
    ap.add_argument("--log")
    ap.add_argument("--go-on-stdin", action="store_true")
    Receiver(ap.parse_args()).run()


if __name__ == "__main__":
    main()
