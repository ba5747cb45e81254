// Read a hapnet MCAP log with @mcap/core (an implementation independent of the Python one):
// the indexed reader validates the footer, summary, chunk indexes and CRCs. Prints JSON counts.
import { open } from "node:fs/promises";
import { McapIndexedReader } from "@mcap/core";
import * as zstd from "@foxglove/wasm-zstd";

const path = process.argv[2];
const handle = await open(path, "r");
const size = BigInt((await handle.stat()).size);
const readable = {
  size: async () => size,
  read: async (offset, length) => {
    const buffer = new Uint8Array(Number(length));
    await handle.read(buffer, 0, Number(length), Number(offset));
    return buffer;
  },
};
await zstd.isLoaded;
const reader = await McapIndexedReader.Initialize({
  readable,
  decompressHandlers: { zstd: (data, size) => zstd.decompress(data, Number(size)) },
});
const topics = {};
const decoder = new TextDecoder();
let config = null;
for await (const message of reader.readMessages({ validateCrcs: true })) {
  const channel = reader.channelsById.get(message.channelId);
  const value = JSON.parse(decoder.decode(message.data)); // every message is valid JSON
  if (channel.topic === "/hapnet/config") config = value;
  topics[channel.topic] = (topics[channel.topic] ?? 0) + 1;
}
const schemas = {};
for (const channel of reader.channelsById.values()) {
  const schema = reader.schemasById.get(channel.schemaId);
  schemas[channel.topic] = { encoding: schema.encoding, type: JSON.parse(decoder.decode(schema.data)).type };
}
console.log(JSON.stringify({
  profile: reader.header.profile,
  messageCount: Number(reader.statistics.messageCount),
  chunks: reader.chunkIndexes.length,
  topics,
  schemas,
  config,
}));
await handle.close();
