"""A peer on Zenoh (PyPI `eclipse-zenoh`) that meets botlab's robots as `rmw_zenoh` would:
keys with the type hashes PyPI `rosbags` computes (`hash_rihs01`), payloads decoded by
rosbags' own CDR (`deserialize_cdr`), attachments read by Zenoh's own deserializer, and
liveliness tokens in rmw_zenoh's layout.

    zenoh_peer.py hashes TYPE...
    zenoh_peer.py ENDPOINT DOMAIN [USER:PASSWORD|-] PHASE...

`hashes` prints {type: hash} for each TYPE (`sensor_msgs/msg/LaserScan`) from rosbags'
Jazzy store. Otherwise it joins the router at ENDPOINT as a client and runs each phase,
printing one JSON object per phase on its own line:

- `listen:ROBOT:S`: for S seconds reads ROBOT's scan, odom, tf and status on their exact
  keys, then, as a late joiner, map and tf_static (transient local, through Zenoh's advanced
  subscriber with history); also the liveliness tokens of ROBOT's node and publishers;
- `twist:ROBOT:V:W:S`: publishes geometry_msgs/Twist on ROBOT's cmd_vel at 10 Hz for S
  seconds (with an rmw_zenoh attachment);
- `goal:ROBOT:X:Y:YAW`: one geometry_msgs/PoseStamped on ROBOT's goal_pose (frame map);
- `stop:ROBOT`, `resume:ROBOT`: one std_msgs/Empty on ROBOT's botlab/stop or botlab/resume;
- `bad:ROBOT`: on ROBOT's cmd_vel, a payload that is not CDR, a Twist of NaN, and 2000
  Twists as fast as it can; then a goal of NaN;
- `badns:NAME`: a status under a namespace that is not a robot's name (`7bot-x`);
- `wait:S`: sleeps S seconds.

A session the router refuses (no or wrong credentials) prints {"open": "refused", ...} and
exits 0, so that the caller can assert it.
"""

import json
import math
import sys
import time

from rosbags.typesys import Stores, get_typestore

STORE = get_typestore(Stores.ROS2_JAZZY)


def dds(ros_type):
    pkg, _, name = ros_type.split("/")
    return f"{pkg}::msg::dds_::{name}_"


def key(domain, robot, topic, ros_type):
    return f"{domain}/{robot}/{topic}/{dds(ros_type)}/{STORE.hash_rihs01(ros_type)}"


def attachment(seq):
    import zenoh.ext as ze

    gid = bytes(range(16))
    return ze.z_serialize((ze.Int64(seq), ze.Int64(time.time_ns()), list(gid)))


def read_attachment(att):
    import zenoh.ext as ze

    if att is None:
        return None
    seq, ts, gid = ze.z_deserialize(tuple[ze.Int64, ze.Int64, list[ze.UInt8]], att)
    return {"seq": int(seq), "ts_ns": int(ts), "gid_len": len(gid), "bytes": len(att.to_bytes())}


def msg(ros_type, **fields):
    return STORE.types[ros_type](**fields)


def header(frame):
    return msg("std_msgs/msg/Header", stamp=msg("builtin_interfaces/msg/Time", sec=0, nanosec=0), frame_id=frame)


def vec(x, y, z):
    return msg("geometry_msgs/msg/Vector3", x=x, y=y, z=z)


def twist(v, w):
    return msg("geometry_msgs/msg/Twist", linear=vec(v, 0.0, 0.0), angular=vec(0.0, 0.0, w))


def cdr(m, ros_type):
    return bytes(STORE.serialize_cdr(m, ros_type))


def listen(session, domain, robot, seconds):
    import zenoh
    import zenoh.ext as ze

    topics = {
        "scan": "sensor_msgs/msg/LaserScan",
        "odom": "nav_msgs/msg/Odometry",
        "tf": "tf2_msgs/msg/TFMessage",
        "botlab/status": "std_msgs/msg/String",
    }
    seen = {t: 0 for t in topics}
    fields = {}
    atts = []
    subs = []
    for t, ty in topics.items():
        def on(sample, t=t, ty=ty):
            m = STORE.deserialize_cdr(bytes(sample.payload.to_bytes()), ty)
            seen[t] += 1
            if len(atts) < 20:
                atts.append(read_attachment(sample.attachment))
            if t == "scan":
                fields["scan"] = {"frame": m.header.frame_id, "beams": len(m.ranges),
                                  "angle_increment": float(m.angle_increment)}
            elif t == "odom":
                fields["odom"] = {"frame": m.header.frame_id, "child": m.child_frame_id}
            elif t == "botlab/status":
                fields["status"] = json.loads(m.data)
        subs.append(session.declare_subscriber(key(domain, robot, t, ty), on))
    time.sleep(seconds)
    # A late joiner: the transient-local topics come from the publishers' caches.
    late = {"map": 0, "tf_static": 0}
    def on_late(t, ty):
        def f(sample):
            m = STORE.deserialize_cdr(bytes(sample.payload.to_bytes()), ty)
            late[t] += 1
            if t == "map":
                fields["map"] = {"frame": m.header.frame_id, "width": int(m.info.width),
                                 "height": int(m.info.height), "cells": len(m.data)}
            else:
                fields["tf_static"] = [(x.header.frame_id, x.child_frame_id) for x in m.transforms]
        return f
    for t, ty in [("map", "nav_msgs/msg/OccupancyGrid"), ("tf_static", "tf2_msgs/msg/TFMessage")]:
        subs.append(ze.declare_advanced_subscriber(
            session, key(domain, robot, t, ty), on_late(t, ty),
            history=ze.HistoryConfig(detect_late_publishers=True)))
    time.sleep(2.0)
    tokens = [str(r.ok.key_expr) for r in session.liveliness().get(f"@ros2_lv/{domain}/**") if r.ok]
    mine = [k for k in tokens if f"/%{robot}/" in k]
    for s in subs:
        s.undeclare()
    return {"phase": "listen", "seen": seen, "late": late, "fields": fields,
            "attachments": [a for a in atts if a][:5],
            "tokens": mine,
            "scan_hash": STORE.hash_rihs01("sensor_msgs/msg/LaserScan")}


def main():
    if sys.argv[1] == "hashes":
        print(json.dumps({t: STORE.hash_rihs01(t) for t in sys.argv[2:]}))
        return
    import zenoh

    endpoint, domain = sys.argv[1], int(sys.argv[2])
    creds = sys.argv[3]
    phases = sys.argv[4:]
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    if creds != "-":
        user, password = creds.split(":", 1)
        conf.insert_json5("transport/auth/usrpwd/user", json.dumps(user))
        conf.insert_json5("transport/auth/usrpwd/password", json.dumps(password))
    try:
        session = zenoh.open(conf)
    except Exception as e:  # the router refused the session
        print(json.dumps({"open": "refused", "why": str(e)}))
        return
    print(json.dumps({"open": "ok", "zid": str(session.zid())}), flush=True)
    seq = 0
    held = []
    for p in phases:
        w = p.split(":")
        if w[0] == "listen":
            print(json.dumps(listen(session, domain, w[1], float(w[2]))), flush=True)
        elif w[0] == "twist":
            robot, v, om, s = w[1], float(w[2]), float(w[3]), float(w[4])
            k = key(domain, robot, "cmd_vel", "geometry_msgs/msg/Twist")
            end = time.time() + s
            n = 0
            while time.time() < end:
                seq += 1
                session.put(k, cdr(twist(v, om), "geometry_msgs/msg/Twist"), attachment=attachment(seq))
                n += 1
                time.sleep(0.1)
            print(json.dumps({"phase": "twist", "robot": robot, "sent": n}), flush=True)
        elif w[0] == "goal":
            robot, x, y, yaw = w[1], float(w[2]), float(w[3]), float(w[4])
            q = msg("geometry_msgs/msg/Quaternion", x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))
            pose = msg("geometry_msgs/msg/Pose", position=msg("geometry_msgs/msg/Point", x=x, y=y, z=0.0), orientation=q)
            m = msg("geometry_msgs/msg/PoseStamped", header=header("map"), pose=pose)
            seq += 1
            session.put(key(domain, robot, "goal_pose", "geometry_msgs/msg/PoseStamped"),
                        cdr(m, "geometry_msgs/msg/PoseStamped"), attachment=attachment(seq))
            print(json.dumps({"phase": "goal", "robot": robot}), flush=True)
        elif w[0] in ("stop", "resume"):
            seq += 1
            m = msg("std_msgs/msg/Empty")
            session.put(key(domain, w[1], f"botlab/{w[0]}", "std_msgs/msg/Empty"),
                        cdr(m, "std_msgs/msg/Empty"), attachment=attachment(seq))
            print(json.dumps({"phase": w[0], "robot": w[1]}), flush=True)
        elif w[0] == "bad":
            robot = w[1]
            k = key(domain, robot, "cmd_vel", "geometry_msgs/msg/Twist")
            session.put(k, b"\x00\x01\x00\x00\x01")
            session.put(k, cdr(twist(float("nan"), 0.0), "geometry_msgs/msg/Twist"))
            flood = cdr(twist(0.0, 0.0), "geometry_msgs/msg/Twist")
            t0 = time.time()
            for _ in range(2000):
                session.put(k, flood)
            rate = 2000 / max(time.time() - t0, 1e-6)
            nan = msg("geometry_msgs/msg/Pose", position=msg("geometry_msgs/msg/Point", x=float("nan"), y=0.0, z=0.0),
                      orientation=msg("geometry_msgs/msg/Quaternion", x=0.0, y=0.0, z=0.0, w=1.0))
            session.put(key(domain, robot, "goal_pose", "geometry_msgs/msg/PoseStamped"),
                        cdr(msg("geometry_msgs/msg/PoseStamped", header=header("map"), pose=nan),
                            "geometry_msgs/msg/PoseStamped"))
            print(json.dumps({"phase": "bad", "robot": robot, "flood_hz": rate}), flush=True)
        elif w[0] == "badns":
            m = msg("std_msgs/msg/String", data="{}")
            session.put(key(domain, w[1], "botlab/status", "std_msgs/msg/String"),
                        cdr(m, "std_msgs/msg/String"))
            print(json.dumps({"phase": "badns", "namespace": w[1]}), flush=True)
        elif w[0] == "node":
            # A node's token at the graph's root, held to the end (one named as the base
            # station is a spoof).
            k = f"@ros2_lv/{domain}/{session.zid()}/0/0/NN/%/%/{w[1]}"
            held.append(session.liveliness().declare_token(k))
            print(json.dumps({"phase": "node", "key": k}), flush=True)
        elif w[0] == "wait":
            time.sleep(float(w[1]))
        else:
            raise SystemExit(f"unknown phase {p}")
    session.close()


main()
