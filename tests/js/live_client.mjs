// Foxglove's own protocol client (@foxglove/ws-protocol, the client library of Lichtblick and of
// the open-source Studio) against `run.py --live`: connect with its subprotocol, read the server
// info and the advertised channels, subscribe to the topics a 3D view needs, decode each message
// with Foxglove's ros2msg reader from the schema the server advertised, and print what arrived
// as one JSON document. Used by tests/test_live.py.
//
//   node live_client.mjs ws://127.0.0.1:PORT JOINT_STATES_WANTED
import { parse } from "@foxglove/rosmsg";
import { MessageReader } from "@foxglove/rosmsg2-serialization";
import wsProtocol from "@foxglove/ws-protocol";
import WebSocket from "ws";

const { FoxgloveClient } = wsProtocol;   // a CommonJS package

const [url, wantedArg] = process.argv.slice(2);
const wanted = Number(wantedArg ?? 50);
const TOPICS = ["/joint_states", "/tf", "/tf_static", "/robot_description",
                "/puma_sim/inertial_parameters"];
const LATCHED = ["/tf_static", "/robot_description", "/puma_sim/inertial_parameters"];

const ws = new WebSocket(url, [FoxgloveClient.SUPPORTED_SUBPROTOCOL]);
const client = new FoxgloveClient({ ws });
const out = { protocol: null, serverInfo: null, channels: [], jointStates: [], tf: [],
              latched: {}, statuses: [] };
const readers = new Map();   // subscription id -> [topic, MessageReader]
const stamp = (t) => t.sec * 1e9 + t.nanosec;
let finishing = false;

function finish(code) {
  if (finishing) return;
  finishing = true;
  // a while longer: a latched message sent twice would show in that time
  setTimeout(() => {
    client.close();
    process.stdout.write(JSON.stringify(out) + "\n", () => process.exit(code));
  }, 1000);
}

ws.on("open", () => { out.protocol = ws.protocol; });
client.on("error", (err) => { process.stderr.write(`client error: ${err}\n`); process.exit(3); });
client.on("serverInfo", (info) => { out.serverInfo = info; });
client.on("status", (s) => { out.statuses.push(s.message); });
client.on("advertise", (channels) => {
  for (const ch of channels) {
    out.channels.push(ch.topic);
    if (!TOPICS.includes(ch.topic)) continue;
    const reader = new MessageReader(parse(ch.schema, { ros2: true }));
    readers.set(client.subscribe(ch.id), [ch.topic, reader]);
  }
});
client.on("message", ({ subscriptionId, timestamp, data }) => {
  const [topic, reader] = readers.get(subscriptionId);
  const msg = reader.readMessage(new Uint8Array(data.buffer, data.byteOffset, data.byteLength));
  if (LATCHED.includes(topic)) {
    out.latched[topic] = (out.latched[topic] ?? 0) + 1;
  }
  if (topic === "/joint_states") {
    out.jointStates.push([Number(timestamp), stamp(msg.header.stamp), Array.from(msg.position)]);
  } else if (topic === "/tf" || topic === "/tf_static") {
    out.tf.push([topic, Number(timestamp), msg.transforms.map((x) => [
      stamp(x.header.stamp), x.header.frame_id, x.child_frame_id,
      [x.transform.translation.x, x.transform.translation.y, x.transform.translation.z],
      [x.transform.rotation.x, x.transform.rotation.y, x.transform.rotation.z,
       x.transform.rotation.w]])]);
  }
  const tfs = out.tf.filter(([t]) => t === "/tf").length;
  if (out.jointStates.length >= wanted && tfs >= 3 && LATCHED.every((t) => out.latched[t])) {
    finish(0);
  }
});
client.on("close", () => finish(out.jointStates.length >= wanted ? 0 : 4));
setTimeout(() => finish(5), 120000);
