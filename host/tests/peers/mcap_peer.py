"""A recording as Foxglove reads it, through libraries we did not write.

Reads an MCAP file with the PyPI `mcap` reader, decodes every protobuf channel with the
message classes of `foxglove-schemas-protobuf` (Foxglove's own schemas) and every JSON
channel with `json`, and prints one JSON object on stdout:

- `channels`: per topic, its schema name and encodings, its message count (read, and as the
  summary's statistics say), whether log times increase, and whether the file's schema
  declares the same fields as Foxglove's;
- `scans`: per `foxglove.LaserScan`, its log time (ns), its frame and its points in it, computed
  as Foxglove's 3D panel does: beam k at `start_angle + (end_angle - start_angle) * k /
  (n - 1)`, placed by the message's pose;
- `entities`: per entity of a `foxglove.SceneUpdate` (the first 50 ids), its topic, id,
  frame, whether it is locked to its frame, its primitives' counts and its texts.

Exits 1, with the reason on stderr, on anything the libraries refuse.

Usage: mcap_peer.py FILE
"""

import json
import math
import sys

from google.protobuf import descriptor_pb2
from mcap.reader import make_reader

import foxglove_schemas_protobuf as fsp


def foxglove_class(name):
    """The message class of `foxglove.Name`, or None for another package's schema."""
    if not name.startswith("foxglove."):
        return None
    short = name.split(".", 1)[1]
    module = __import__(f"{fsp.__name__}.{short}_pb2", fromlist=[short])
    return getattr(module, short)


def fields(desc):
    """A message descriptor's fields as (name, number, type, label)."""
    return sorted((f.name, f.number, f.type, f.label, f.type_name) for f in desc.field)


def schema_matches(schema, cls):
    """Whether the file's FileDescriptorSet declares `cls` with Foxglove's fields."""
    fds = descriptor_pb2.FileDescriptorSet.FromString(schema.data)
    short = cls.DESCRIPTOR.name
    for f in fds.file:
        if f.package != "foxglove":
            continue
        for m in f.message_type:
            if m.name == short:
                theirs = descriptor_pb2.DescriptorProto()
                cls.DESCRIPTOR.CopyToProto(theirs)
                return fields(m) == fields(theirs)
    return False


class Fields:
    """A JSON message's object read as a protobuf message's attributes."""

    def __init__(self, v):
        self.v = v

    def __getattr__(self, name):
        x = self.v.get(name, 0.0)
        return Fields(x) if isinstance(x, dict) else x


def points(scan):
    """The scan's points in its frame, as Foxglove places them."""
    n = len(scan.ranges)
    p, q = scan.pose.position, scan.pose.orientation
    yaw = 2.0 * math.atan2(q.z, q.w)
    c, s = math.cos(yaw), math.sin(yaw)
    out = []
    for k, r in enumerate(scan.ranges):
        if not (math.isfinite(r) and r > 0.0):
            out.append(None)
            continue
        a = scan.start_angle
        if n > 1:
            a += (scan.end_angle - scan.start_angle) * k / (n - 1)
        x, y = r * math.cos(a), r * math.sin(a)
        out.append([p.x + c * x - s * y, p.y + s * x + c * y])
    return out


def main():
    path = sys.argv[1]
    channels = {}
    scans = []
    entities = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        counts = summary.statistics.channel_message_counts if summary.statistics else {}
        for schema, channel, message in reader.iter_messages():
            c = channels.get(channel.topic)
            if c is None:
                cls = None
                matches = None
                if channel.message_encoding == "protobuf":
                    cls = foxglove_class(schema.name)
                    if cls is None:
                        sys.exit(f"{channel.topic}: no Foxglove schema {schema.name}")
                    matches = schema_matches(schema, cls)
                c = channels[channel.topic] = {
                    "schema": schema.name,
                    "schema_encoding": schema.encoding,
                    "message_encoding": channel.message_encoding,
                    "summary_count": counts.get(channel.id),
                    "count": 0,
                    "increasing": True,
                    "last": -1,
                    "schema_matches": matches,
                    "cls": cls,
                }
            if message.log_time < c["last"]:
                c["increasing"] = False
            c["last"] = message.log_time
            c["count"] += 1
            if c["cls"] is not None:
                m = c["cls"]()
                m.ParseFromString(message.data)
                if schema.name == "foxglove.LaserScan":
                    scans.append({"log_time_ns": message.log_time, "frame": m.frame_id, "points": points(m)})
                elif schema.name == "foxglove.SceneUpdate":
                    for e in m.entities:
                        if e.id not in entities and len(entities) < 50:
                            entities[e.id] = {
                                "topic": channel.topic, "frame": e.frame_id,
                                "frame_locked": e.frame_locked,
                                "arrows": len(e.arrows), "cylinders": len(e.cylinders),
                                "lines": len(e.lines), "texts": [t.text for t in e.texts],
                            }
            elif channel.message_encoding == "json":
                v = json.loads(message.data)
                if schema.name == "foxglove.LaserScan":
                    scans.append({"log_time_ns": message.log_time, "points": points(Fields(v))})
            else:
                sys.exit(f"{channel.topic}: encoding {channel.message_encoding}")
    for c in channels.values():
        del c["cls"], c["last"]
    json.dump({"channels": channels, "scans": scans, "entities": entities}, sys.stdout)


if __name__ == "__main__":
    main()
