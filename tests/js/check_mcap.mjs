// Independent check of a finished roadlog MCAP file with Foxglove's TypeScript reader
// (@mcap/core): the indexed reader (summary, chunk indexes, message indexes) and the
// streaming reader with CRC validation must both read every message.
//
// Usage: node check_mcap.mjs FILE  → one JSON line on stdout; exit 1 with a reason on failure.
import { readFileSync } from "node:fs";
import { McapIndexedReader, McapStreamReader } from "@mcap/core";
import { decompress } from "fzstd";

const bytes = readFileSync(process.argv[2]);
const decompressHandlers = {
  zstd: (buf, size) => decompress(buf, new Uint8Array(Number(size))),
};

try {
  const readable = {
    size: async () => BigInt(bytes.length),
    read: async (offset, length) => bytes.subarray(Number(offset), Number(offset + length)),
  };
  const reader = await McapIndexedReader.Initialize({ readable, decompressHandlers });
  const topics = {};
  const last = {};
  let indexed = 0;
  for await (const m of reader.readMessages()) {
    const topic = reader.channelsById.get(m.channelId).topic;
    topics[topic] = (topics[topic] ?? 0) + 1;
    if (last[topic] !== undefined && m.logTime < last[topic]) {
      throw new Error(`${topic}: log time goes back in the indexed read`);
    }
    last[topic] = m.logTime;
    indexed++;
  }
  const stream = new McapStreamReader({ decompressHandlers, validateCrcs: true });
  stream.append(bytes);
  let streamed = 0;
  let footer = false;
  for (let r; (r = stream.nextRecord()); ) {
    if (r.type === "Message") streamed++;
    if (r.type === "Footer") footer = true;
  }
  console.log(
    JSON.stringify({
      indexed,
      streamed,
      footer,
      statistics_messages: Number(reader.statistics?.messageCount ?? -1),
      chunks: reader.chunkIndexes.length,
      topics,
    }),
  );
} catch (e) {
  console.error(`check_mcap.mjs: FAIL: ${e.message}`);
  process.exit(1);
}
