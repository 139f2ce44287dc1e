#!/usr/bin/env python3
"""A Foxglove WebSocket client with PyPI `websockets`, independent of roadlog's own client.

Usage: ws_client.py ws://HOST:PORT
Subscribes to /gnss/fix (protobuf foxglove.LocationFix, decoded from the advertised
FileDescriptorSet with google.protobuf) and /analysis/power (JSON), reads until it has 100 of
each with the vehicle moving, and prints a JSON summary.
"""
import asyncio
import base64
import json
import struct
import sys

import websockets
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory


def message_class(schema_name, schema_b64):
    fds = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(schema_b64))
    pool = descriptor_pool.DescriptorPool()
    for f in fds.file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema_name))


async def main(url):
    subs, classes = {}, {}
    fix = power = 0
    lat = None
    max_power = float("-inf")
    async with websockets.connect(url, subprotocols=["foxglove.sdk.v1"], max_size=None) as ws:
        async for msg in ws:
            if isinstance(msg, str):
                m = json.loads(msg)
                if m.get("op") != "advertise":
                    continue
                want = []
                for c in m["channels"]:
                    if c["topic"] in ("/gnss/fix", "/analysis/power"):
                        sid = len(subs) + 1
                        subs[sid] = c["topic"]
                        if c["encoding"] == "protobuf":
                            classes[sid] = message_class(c["schemaName"], c["schema"])
                        want.append({"id": sid, "channelId": c["id"]})
                if want:
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": want}))
                continue
            if msg[0] != 1:
                continue
            sid, _log_time = struct.unpack_from("<IQ", msg, 1)
            payload = msg[13:]
            topic = subs.get(sid)
            if topic == "/gnss/fix":
                f = classes[sid].FromString(payload)
                lat = f.latitude
                fix += 1
            elif topic == "/analysis/power":
                p = json.loads(payload)
                assert p["kind"] == "power", p
                if p["speed_mps"] > 1.0:
                    power += 1
                    max_power = max(max_power, p["power_kw"])
            if fix >= 100 and power >= 100:
                break
    print(json.dumps({"fix": fix, "power": power, "lat": lat, "max_power_kw": max_power}))


if __name__ == "__main__":
    asyncio.run(asyncio.wait_for(main(sys.argv[1]), timeout=60))
