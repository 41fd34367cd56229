// Parse an MCAP file with the libraries Foxglove uses and print a JSON summary.
//
//   node check.mjs plan.mcap
//
// Every record is read with @mcap/core's stream reader (chunk CRCs validated), every schema is
// parsed with @foxglove/rosmsg (ROS 2 .msg grammar), every message is deserialized with
// @foxglove/rosmsg2-serialization and serialized again, which must give the same bytes.
// Exit code 1 (and the reasons in "errors") when anything fails.
import { readFileSync } from "node:fs";
import { McapStreamReader } from "@mcap/core";
import { parse } from "@foxglove/rosmsg";
import { MessageReader, MessageWriter } from "@foxglove/rosmsg2-serialization";

const file = process.argv[2];
if (!file) {
  console.error("usage: node check.mjs FILE.mcap");
  process.exit(2);
}

// JSON-friendly copy of a decoded message: BigInt → string, typed arrays → arrays
function plain(value) {
  if (typeof value === "bigint") return value.toString();
  if (ArrayBuffer.isView(value)) return Array.from(value, (x) => plain(x));
  if (Array.isArray(value)) return value.map(plain);
  if (value && typeof value === "object") {
    return Object.fromEntries(Object.entries(value).map(([k, v]) => [k, plain(v)]));
  }
  return value;
}

function equalBytes(a, b) {
  if (a.byteLength !== b.byteLength) return false;
  for (let i = 0; i < a.byteLength; i++) if (a[i] !== b[i]) return false;
  return true;
}

const out = {
  header: null, schemas: {}, topics: {}, metadata: {}, attachments: [], statistics: null,
  messages: 0, reencoded_identical: 0, errors: [],
};
const schemas = new Map();
const codecs = new Map(); // schema id → {reader, writer}
const channels = new Map();

try {
  const reader = new McapStreamReader({ validateCrcs: true });
  reader.append(new Uint8Array(readFileSync(file)));
  for (let rec; (rec = reader.nextRecord()); ) {
    switch (rec.type) {
      case "Header":
        out.header = { profile: rec.profile, library: rec.library };
        break;
      case "Schema": {
        if (schemas.has(rec.id)) break;
        schemas.set(rec.id, rec);
        const text = new TextDecoder().decode(rec.data);
        try {
          const defs = parse(text, { ros2: true });
          codecs.set(rec.id, { reader: new MessageReader(defs), writer: new MessageWriter(defs) });
          out.schemas[rec.name] = {
            encoding: rec.encoding,
            definitions: defs.map((d) => d.name ?? "(main)"),
            fields: defs[0].definitions.filter((f) => !f.isConstant).map((f) => f.name),
          };
        } catch (e) {
          out.errors.push(`schema ${rec.name}: ${e.message}`);
        }
        break;
      }
      case "Channel": {
        // channels (and schemas) are repeated in the summary section: keep the first
        if (channels.has(rec.id)) break;
        channels.set(rec.id, rec);
        const schema = schemas.get(rec.schemaId);
        out.topics[rec.topic] = {
          type: schema ? schema.name : null,
          messageEncoding: rec.messageEncoding,
          schemaEncoding: schema ? schema.encoding : null,
          metadata: Object.fromEntries(rec.metadata),
          count: 0, first: null, last: null, firstLogTime: null, lastLogTime: null,
        };
        break;
      }
      case "Message": {
        const ch = channels.get(rec.channelId);
        const topic = out.topics[ch.topic];
        const codec = codecs.get(ch.schemaId);
        out.messages += 1;
        topic.count += 1;
        if (!codec) {
          out.errors.push(`${ch.topic}: no parsed schema`);
          break;
        }
        try {
          const msg = codec.reader.readMessage(rec.data);
          const again = codec.writer.writeMessage(msg);
          if (equalBytes(again, rec.data)) out.reencoded_identical += 1;
          else out.errors.push(`${ch.topic}: re-serialized message ${topic.count - 1} differs`);
          if (topic.first === null) {
            topic.first = plain(msg);
            topic.firstLogTime = rec.logTime.toString();
          }
          topic.last = plain(msg);
          topic.lastLogTime = rec.logTime.toString();
          if (rec.publishTime !== rec.logTime) out.errors.push(`${ch.topic}: publish ≠ log time`);
        } catch (e) {
          out.errors.push(`${ch.topic}: message ${topic.count - 1}: ${e.message}`);
        }
        break;
      }
      case "Metadata":
        out.metadata[rec.name] = Object.fromEntries(rec.metadata);
        break;
      case "Attachment":
        out.attachments.push({ name: rec.name, mediaType: rec.mediaType, size: rec.data.byteLength });
        break;
      case "Statistics":
        out.statistics = {
          messageCount: rec.messageCount.toString(),
          channelCount: rec.channelCount,
          channelMessageCounts: Object.fromEntries(
            [...rec.channelMessageCounts].map(([id, n]) => [channels.get(id)?.topic ?? id, n.toString()]),
          ),
        };
        break;
      default:
        break;
    }
  }
  if (!reader.done()) out.errors.push("the file ended before a valid footer");
} catch (e) {
  out.errors.push(`reading failed: ${e.message}`);
}

console.log(JSON.stringify(out));
process.exit(out.errors.length ? 1 : 0);
