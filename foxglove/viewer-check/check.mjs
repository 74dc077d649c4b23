// Connects to a running `spinrig run` with Foxglove's client library (@foxglove/ws-protocol,
// subprotocol foxglove.websocket.v1), subscribes to the topics given, decodes the first
// message of each with the schema the server advertised, and prints it. Exit 0 when every
// topic gave a message within 20 s, 1 otherwise.
//   npm install && node check.mjs ws://127.0.0.1:8765 /spinrig/speed /live/accel
import wsProtocol from "@foxglove/ws-protocol";
import WebSocket from "ws";
import protobuf from "protobufjs";
import descriptor from "protobufjs/ext/descriptor/index.js";

const { FoxgloveClient } = wsProtocol;
const [url = "ws://127.0.0.1:8765", ...wanted] = process.argv.slice(2);
const topics = wanted.length ? wanted : ["/spinrig/speed"];
const ws = new WebSocket(url, [FoxgloveClient.SUPPORTED_SUBPROTOCOL]);
const client = new FoxgloveClient({ ws });
const bySubscription = new Map();
const left = new Set(topics);

const timer = setTimeout(() => {
  console.error(`no message within 20 s on: ${[...left].join(", ")}`);
  process.exit(1);
}, 20000);

client.on("serverInfo", (info) => {
  console.log(`server "${info.name}", subprotocol ${ws.protocol}`);
});
client.on("advertise", (channels) => {
  for (const c of channels) {
    if (!left.has(c.topic) || [...bySubscription.values()].some((s) => s.topic === c.topic)) {
      continue;
    }
    const set = descriptor.FileDescriptorSet.decode(Buffer.from(c.schema, "base64"));
    const type = protobuf.Root.fromDescriptor(set).lookupType(c.schemaName);
    bySubscription.set(client.subscribe(c.id), { topic: c.topic, type });
  }
});
client.on("message", ({ subscriptionId, data }) => {
  const s = bySubscription.get(subscriptionId);
  if (!s || !left.has(s.topic)) {
    return;
  }
  const bytes = new Uint8Array(data.buffer, data.byteOffset, data.byteLength);
  const m = s.type.toObject(s.type.decode(bytes), { longs: Number });
  const shown = JSON.stringify(m, (k, v) => (Array.isArray(v) && v.length > 4 ? `[${v.length} values]` : v));
  console.log(`${s.topic}: ${shown.slice(0, 200)}`);
  left.delete(s.topic);
  if (left.size === 0) {
    clearTimeout(timer);
    client.close();
    process.exit(0);
  }
});
client.on("error", (e) => {
  console.error(`connection failed: ${e.message ?? e}`);
  process.exit(1);
});
