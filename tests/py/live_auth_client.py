#!/usr/bin/env python3
"""Python `websockets` against a live view that wants a token (tests/it/live_auth.rs).

Usage:
  live_auth_client.py try URL [BEARER_TOKEN]
      One connection: prints {"status": 101 | 401 | 429 | null, "server": …, "latitude": …}
      with the first /gnss/fix decoded (protobuf foxglove.LocationFix from the channel's
      advertised schema) when it got in, or the refusal's body.
  live_auth_client.py guess URL N GOOD_URL
      N wrong-token attempts from 127.0.0.1, 20 at a time; once the address waits (the first
      429), a client with the right token (GOOD_URL) from 127.0.0.2 connects. Prints the
      status counts, and how long the right client took to its serverInfo and whether it got
      in on its first attempt.
  live_auth_client.py status URL LOCAL_ADDRESS
      The first /roadlog/status message of component "live", from LOCAL_ADDRESS.
"""
import asyncio
import json
import sys
import time

import websockets

from ws_client import message_class

SUBPROTOCOLS = ["foxglove.sdk.v1"]


async def first_fix(ws):
    """serverInfo's name and the first /gnss/fix latitude."""
    server, cls = None, None
    async for msg in ws:
        if isinstance(msg, str):
            m = json.loads(msg)
            if m.get("op") == "serverInfo":
                server = m["name"]
            elif m.get("op") == "advertise":
                for c in m["channels"]:
                    if c["topic"] == "/gnss/fix":
                        cls = message_class(c["schemaName"], c["schema"])
                        sub = {"id": 1, "channelId": c["id"]}
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": [sub]}))
            continue
        if msg[0] == 1 and cls is not None:
            return server, cls.FromString(msg[13:]).latitude
    return server, None


async def attempt(url, bearer=None, local=None, want_fix=True):
    """(status, detail): 101 with the server and a latitude, or the refusal."""
    headers = {"Authorization": f"Bearer {bearer}"} if bearer else None
    kw = {"local_addr": (local, 0)} if local else {}
    try:
        async with websockets.connect(
            url, subprotocols=SUBPROTOCOLS, additional_headers=headers, open_timeout=10, **kw
        ) as ws:
            if not want_fix:
                msg = await ws.recv()
                return 101, {"server": json.loads(msg).get("name")}
            server, lat = await asyncio.wait_for(first_fix(ws), 20)
            return 101, {"server": server, "latitude": lat}
    except websockets.exceptions.InvalidStatus as e:
        body = e.response.body.decode(errors="replace") if e.response.body else ""
        return e.response.status_code, {"body": body.strip()}
    except (OSError, websockets.exceptions.WebSocketException, asyncio.TimeoutError) as e:
        return None, {"error": type(e).__name__}


async def guess(url, n, good_url):
    counts = {}
    good = {}
    first_429 = asyncio.Event()
    bad = url + ("&" if "?" in url else "/?") + "token="

    async def one(i):
        status, _ = await attempt(f"{bad}wrong{i:04d}", want_fix=False)
        counts[str(status)] = counts.get(str(status), 0) + 1
        if status == 429:
            first_429.set()

    async def right_client():
        await first_429.wait()
        t0 = time.monotonic()
        status, detail = await attempt(good_url, local="127.0.0.2", want_fix=False)
        good.update(status=status, seconds=time.monotonic() - t0, finished=time.monotonic(), **detail)

    sem = asyncio.Semaphore(20)

    async def limited(i):
        async with sem:
            await one(i)

    done = {}

    async def attempts():
        await asyncio.gather(*(limited(i) for i in range(n)))
        done["at"] = time.monotonic()
        first_429.set()

    await asyncio.gather(right_client(), attempts())
    good["during_the_guessing"] = good.get("finished", 0) < done["at"]
    return {"counts": counts, "right_client": good}


async def live_status(url, local):
    async with websockets.connect(
        url, subprotocols=SUBPROTOCOLS, open_timeout=10, local_addr=(local, 0)
    ) as ws:
        async for msg in ws:
            if isinstance(msg, str):
                m = json.loads(msg)
                for c in m.get("channels", []) if m.get("op") == "advertise" else []:
                    if c["topic"] == "/roadlog/status":
                        sub = {"id": 1, "channelId": c["id"]}
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": [sub]}))
                continue
            status = json.loads(msg[13:])
            if status.get("component") == "live":
                return status


def main():
    mode, url = sys.argv[1], sys.argv[2]
    if mode == "try":
        bearer = sys.argv[3] if len(sys.argv) > 3 else None
        status, detail = asyncio.run(attempt(url, bearer))
        print(json.dumps({"status": status, **detail}))
    elif mode == "status":
        print(json.dumps(asyncio.run(asyncio.wait_for(live_status(url, sys.argv[3]), 30))))
    elif mode == "guess":
        print(json.dumps(asyncio.run(guess(url, int(sys.argv[3]), sys.argv[4]))))


main()
