#!/usr/bin/env python3
"""Independent check of a finished roadlog MCAP file with the official Python reader.

Usage: check_mcap.py FILE [--expect-topic T ...] [--gnss-rate HZ] [--may-be-empty]
                     [--gnss-optional]

--may-be-empty: a file cut short right after it was opened (a kill at start) may hold no
messages; it must still be a valid, fully readable file.
--gnss-optional: a file that may hold no fix (the last of a rotated session can hold only
the session's closing messages: the final status, analyses and report).
Prints a JSON summary on stdout; exits non-zero with a reason when a check fails.
"""
import argparse
import json
import sys

from mcap.reader import make_reader
from mcap.decoder import DecoderFactory as _Base
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory


class JsonDecoderFactory(_Base):
    def decoder_for(self, message_encoding, schema):
        if message_encoding == "json":
            return lambda data: json.loads(data)
        return None


def signals_of(decoded):
    """A decoded-signals message as {field: value}: JSON as it is, protobuf by its own
    descriptor (enum fields by their value's name)."""
    if isinstance(decoded, dict):
        return decoded
    out = {}
    for f in decoded.DESCRIPTOR.fields:
        if not decoded.HasField(f.name):
            continue
        v = getattr(decoded, f.name)
        out[f.name] = f.enum_type.values_by_number[v].name if f.enum_type else v
    return out


def fail(msg):
    print(f"check_mcap: FAIL: {msg}", file=sys.stderr)
    sys.exit(1)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("file")
    ap.add_argument("--expect-topic", action="append", default=[])
    ap.add_argument("--gnss-rate", type=float, default=None)
    ap.add_argument("--may-be-empty", action="store_true")
    ap.add_argument("--gnss-optional", action="store_true")
    a = ap.parse_args()
    with open(a.file, "rb") as f:
        r = make_reader(f, validate_crcs=True,
                        decoder_factories=[ProtobufDecoderFactory(), JsonDecoderFactory()])
        summary = r.get_summary()
        if summary is None:
            fail("no summary section")
        if summary.statistics is None:
            fail("no statistics record")
        if not summary.chunk_indexes and not a.may_be_empty:
            fail("no chunk indexes")
        for cid, ch in summary.channels.items():
            if ch.schema_id == 0 or ch.schema_id not in summary.schemas:
                fail(f"channel {ch.topic} has no schema")
            if not summary.schemas[ch.schema_id].data:
                fail(f"channel {ch.topic}: empty schema")
        topics = {ch.topic: ch for ch in summary.channels.values()}
        for t in a.expect_topic:
            if t not in topics:
                fail(f"topic {t} missing; have {sorted(topics)}")
        fix = topics.get("/gnss/fix")
        if fix is None and not (a.may_be_empty or a.gnss_optional):
            fail("no /gnss/fix channel")
        if fix is not None and summary.schemas[fix.schema_id].name != "foxglove.LocationFix":
            fail("/gnss/fix schema is not foxglove.LocationFix")
        raw = topics.get("/can/raw")
        if raw is not None:
            sch = summary.schemas[raw.schema_id]
            if (sch.name, sch.encoding, raw.message_encoding) != ("roadlog.CanFrame", "protobuf", "protobuf"):
                fail(f"/can/raw is {sch.name} {sch.encoding}/{raw.message_encoding}")
        can_raw_first = []
        can_signals_first = {}
        counts = {}
        last = {}
        fix_times = []
        lat_lon = []
        for schema, channel, message, decoded in r.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            prev = last.get(channel.topic)
            if prev is not None and message.log_time < prev:
                fail(f"{channel.topic}: log_time goes backwards")
            last[channel.topic] = message.log_time
            if channel.topic == "/can/raw" and len(can_raw_first) < 5:
                can_raw_first.append({"id": decoded.id, "extended": decoded.extended,
                                      "data": decoded.data.hex()})
            if channel.topic.startswith("/can/") and channel.topic != "/can/raw":
                first = can_signals_first.setdefault(channel.topic, [])
                if len(first) < 3:
                    first.append(signals_of(decoded))
            if channel.topic == "/gnss/fix":
                fix_times.append(message.log_time)
                if len(lat_lon) < 5 or len(fix_times) % 1000 == 0:
                    lat_lon.append((decoded.latitude, decoded.longitude))
        stats = summary.statistics
        per_channel = {summary.channels[c].topic: n for c, n in stats.channel_message_counts.items()}
        if per_channel != counts:
            fail(f"statistics {per_channel} differ from messages read {counts}")
        if stats.message_count != sum(counts.values()):
            fail("statistics message_count differs")
        rate = None
        if len(fix_times) > 1:
            rate = (len(fix_times) - 1) / ((fix_times[-1] - fix_times[0]) / 1e9)
        if a.gnss_rate is not None and (rate is None or abs(rate - a.gnss_rate) > 0.02 * a.gnss_rate):
            fail(f"/gnss/fix rate {rate} Hz, expected {a.gnss_rate}")
        print(json.dumps({"counts": counts, "messages": sum(counts.values()), "gnss_rate_hz": rate, "lat_lon": lat_lon[:10],
                          "chunks": len(summary.chunk_indexes), "can_raw_first": can_raw_first,
                          "can_signals_first": can_signals_first}))


main()
