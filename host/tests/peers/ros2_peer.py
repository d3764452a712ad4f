"""A ROS 2 peer on Eclipse Cyclone DDS (PyPI `cyclonedds`, one of ROS 2's own middlewares),
with the message types declared as IDL structs under their ROS 2 DDS names. Every sample is
also serialized back to CDR and decoded by PyPI `rosbags` (its own CDR decoder for the ROS 2
message definitions), and the two decodings compared.

    ros2_peer.py DOMAIN PHASE...

It joins DOMAIN, waits until the robot publishes, then runs each phase and prints one JSON
object per line: what it read (`seen`), and what it published. Phases:

- `listen`: reads scan, odom, tf, tf_static, map for 3 s (a reader made late still gets
  map and tf_static: they are transient local);
- `twist`: publishes geometry_msgs/Twist on cmd_vel at 10 Hz for 1.5 s (turning left in
  place at 0.8 rad/s: no wall is in the way of a turn);
- `stamped`: the same as geometry_msgs/TwistStamped, turning right;
- `goal:X,Y,YAW`: publishes one geometry_msgs/PoseStamped on goal_pose (frame map);
- `twopub`: two publishers of Twist on cmd_vel at once for 1.5 s, the first turning left,
  the second right (the robot takes the first, refuses the second);
- `badgoal`: a goal in frame `odom`;
- `initialpose:X,Y,YAW`: one geometry_msgs/PoseWithCovarianceStamped on initialpose;
- `wait:S`: sleeps S seconds;
- `bag:DIR`: opens the rosbag2 folder DIR with rosbags' reader (its metadata.yaml and its
  MCAP) and deserializes every message of every topic with ROS 2 Jazzy's types.
"""

import json
import sys
import time
from dataclasses import dataclass

from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import array, float32, float64, int8, int32, sequence, uint8, uint32
from cyclonedds.pub import DataWriter
from cyclonedds.qos import Policy, Qos
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration
from rosbags.typesys import Stores, get_typestore


def ros(pkg, name):
    return f"{pkg}::msg::dds_::{name}_"


@dataclass
class Time(IdlStruct, typename=ros("builtin_interfaces", "Time")):
    sec: int32
    nanosec: uint32


@dataclass
class Header(IdlStruct, typename=ros("std_msgs", "Header")):
    stamp: Time
    frame_id: str


@dataclass
class Vector3(IdlStruct, typename=ros("geometry_msgs", "Vector3")):
    x: float64
    y: float64
    z: float64


@dataclass
class Point(IdlStruct, typename=ros("geometry_msgs", "Point")):
    x: float64
    y: float64
    z: float64


@dataclass
class Quaternion(IdlStruct, typename=ros("geometry_msgs", "Quaternion")):
    x: float64
    y: float64
    z: float64
    w: float64


@dataclass
class Pose(IdlStruct, typename=ros("geometry_msgs", "Pose")):
    position: Point
    orientation: Quaternion


@dataclass
class PoseWithCovariance(IdlStruct, typename=ros("geometry_msgs", "PoseWithCovariance")):
    pose: Pose
    covariance: array[float64, 36]


@dataclass
class Twist(IdlStruct, typename=ros("geometry_msgs", "Twist")):
    linear: Vector3
    angular: Vector3


@dataclass
class TwistWithCovariance(IdlStruct, typename=ros("geometry_msgs", "TwistWithCovariance")):
    twist: Twist
    covariance: array[float64, 36]


@dataclass
class TwistStamped(IdlStruct, typename=ros("geometry_msgs", "TwistStamped")):
    header: Header
    twist: Twist


@dataclass
class PoseStamped(IdlStruct, typename=ros("geometry_msgs", "PoseStamped")):
    header: Header
    pose: Pose


@dataclass
class PoseWithCovarianceStamped(IdlStruct, typename=ros("geometry_msgs", "PoseWithCovarianceStamped")):
    header: Header
    pose: PoseWithCovariance


@dataclass
class Transform(IdlStruct, typename=ros("geometry_msgs", "Transform")):
    translation: Vector3
    rotation: Quaternion


@dataclass
class TransformStamped(IdlStruct, typename=ros("geometry_msgs", "TransformStamped")):
    header: Header
    child_frame_id: str
    transform: Transform


@dataclass
class TFMessage(IdlStruct, typename=ros("tf2_msgs", "TFMessage")):
    transforms: sequence[TransformStamped]


@dataclass
class LaserScan(IdlStruct, typename=ros("sensor_msgs", "LaserScan")):
    header: Header
    angle_min: float32
    angle_max: float32
    angle_increment: float32
    time_increment: float32
    scan_time: float32
    range_min: float32
    range_max: float32
    ranges: sequence[float32]
    intensities: sequence[float32]


@dataclass
class Odometry(IdlStruct, typename=ros("nav_msgs", "Odometry")):
    header: Header
    child_frame_id: str
    pose: PoseWithCovariance
    twist: TwistWithCovariance


@dataclass
class MapMetaData(IdlStruct, typename=ros("nav_msgs", "MapMetaData")):
    map_load_time: Time
    resolution: float32
    width: uint32
    height: uint32
    origin: Pose


@dataclass
class OccupancyGrid(IdlStruct, typename=ros("nav_msgs", "OccupancyGrid")):
    header: Header
    info: MapMetaData
    data: sequence[int8]


STORE = get_typestore(Stores.ROS2_JAZZY)
ROS_NAMES = {
    LaserScan: "sensor_msgs/msg/LaserScan",
    Odometry: "nav_msgs/msg/Odometry",
    TFMessage: "tf2_msgs/msg/TFMessage",
    OccupancyGrid: "nav_msgs/msg/OccupancyGrid",
}


def by_rosbags(sample):
    """The sample's CDR, decoded by rosbags."""
    return STORE.deserialize_cdr(sample.serialize(), ROS_NAMES[type(sample)])


def out(**kv):
    print(json.dumps(kv), flush=True)


SENSOR = Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(5))
RELIABLE = Qos(Policy.Reliability.Reliable(duration(seconds=1)), Policy.History.KeepLast(10))
LATCHED = Qos(
    Policy.Reliability.Reliable(duration(seconds=1)),
    Policy.Durability.TransientLocal,
    Policy.History.KeepLast(1),
)


def listen(dp, seconds):
    readers = {
        "scan": DataReader(dp, Topic(dp, "rt/scan", LaserScan), qos=SENSOR),
        "odom": DataReader(dp, Topic(dp, "rt/odom", Odometry), qos=RELIABLE),
        "tf": DataReader(dp, Topic(dp, "rt/tf", TFMessage), qos=RELIABLE),
    }
    # Late joiners: made after the robot has long published them.
    time.sleep(1.0)
    readers["tf_static"] = DataReader(dp, Topic(dp, "rt/tf_static", TFMessage), qos=LATCHED)
    readers["map"] = DataReader(dp, Topic(dp, "rt/map", OccupancyGrid), qos=LATCHED)
    seen = {k: [] for k in readers}
    t0 = time.time()
    while time.time() - t0 < seconds:
        for k, r in readers.items():
            for s in r.take(50):
                seen[k].append(s)
        time.sleep(0.02)
    report = {k: len(v) for k, v in seen.items()}
    if seen["scan"]:
        s = seen["scan"][-1]
        b = by_rosbags(s)
        report["scan_fields"] = {
            "frame": s.header.frame_id,
            "beams": len(s.ranges),
            "angle_min": s.angle_min,
            "angle_max": s.angle_max,
            "angle_increment": s.angle_increment,
            "range_max": s.range_max,
            "rosbags_agrees": b.header.frame_id == s.header.frame_id
            and len(b.ranges) == len(s.ranges)
            and abs(b.angle_increment - s.angle_increment) < 1e-9,
        }
    if seen["odom"]:
        o = seen["odom"][-1]
        b = by_rosbags(o)
        report["odom_fields"] = {
            "frame": o.header.frame_id,
            "child": o.child_frame_id,
            "x": o.pose.pose.position.x,
            "rosbags_agrees": b.child_frame_id == o.child_frame_id
            and b.pose.pose.position.x == o.pose.pose.position.x,
        }
    pairs = set()
    for m in seen["tf"] + seen["tf_static"]:
        by_rosbags(m)
        for t in m.transforms:
            pairs.add(f"{t.header.frame_id}->{t.child_frame_id}")
    report["tf_pairs"] = sorted(pairs)
    if seen["map"]:
        g = seen["map"][-1]
        b = by_rosbags(g)
        known = sum(1 for v in g.data if v >= 0)
        report["map_fields"] = {
            "frame": g.header.frame_id,
            "width": g.info.width,
            "height": g.info.height,
            "resolution": g.info.resolution,
            "cells": len(g.data),
            "known": known,
            "values_ok": all(v == -1 or 0 <= v <= 100 for v in g.data),
            "rosbags_agrees": len(b.data) == len(g.data) and b.info.width == g.info.width,
        }
    out(phase="listen", seen=report)


def drive(dp, stamped):
    if stamped:
        w = DataWriter(dp, Topic(dp, "rt/cmd_vel", TwistStamped), qos=RELIABLE)
    else:
        w = DataWriter(dp, Topic(dp, "rt/cmd_vel", Twist), qos=RELIABLE)
    time.sleep(0.5)  # matched
    for _ in range(15):
        t = Twist(Vector3(0.0, 0.0, 0.0), Vector3(0.0, 0.0, -0.8 if stamped else 0.8))
        w.write(TwistStamped(Header(Time(0, 0), "base_link"), t) if stamped else t)
        time.sleep(0.1)
    out(phase="stamped" if stamped else "twist", sent=15)


def two_publishers(dp):
    topic = Topic(dp, "rt/cmd_vel", Twist)
    first = DataWriter(dp, topic, qos=RELIABLE)
    second = DataWriter(dp, topic, qos=RELIABLE)
    time.sleep(0.5)
    first.write(Twist(Vector3(0.0, 0.0, 0.0), Vector3(0.0, 0.0, 0.8)))
    time.sleep(0.05)
    for _ in range(15):
        first.write(Twist(Vector3(0.0, 0.0, 0.0), Vector3(0.0, 0.0, 0.8)))
        second.write(Twist(Vector3(0.0, 0.0, 0.0), Vector3(0.0, 0.0, -0.8)))
        time.sleep(0.1)
    out(phase="twopub", sent=31)


def goal(dp, x, y, yaw=0.0, frame="map"):
    import math

    w = DataWriter(dp, Topic(dp, "rt/goal_pose", PoseStamped), qos=RELIABLE)
    time.sleep(0.5)
    q = Quaternion(0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))
    w.write(PoseStamped(Header(Time(0, 0), frame), Pose(Point(x, y, 0.0), q)))
    time.sleep(0.3)
    out(phase="goal", frame=frame, x=x, y=y)


def bag(path):
    from pathlib import Path

    from rosbags.rosbag2 import Reader

    counts, checks = {}, {}
    with Reader(Path(path)) as r:
        profile_ok = all(c.ext.serialization_format == "cdr" for c in r.connections)
        for conn, t, raw in r.messages():
            m = STORE.deserialize_cdr(raw, conn.msgtype)
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            if conn.topic == "/scan":
                checks["scan_frame"] = m.header.frame_id
                checks["scan_beams"] = len(m.ranges)
            if conn.topic == "/odom":
                checks["odom_child"] = m.child_frame_id
        types = {c.topic: c.msgtype for c in r.connections}
        out(phase="bag", counts=counts, types=types, cdr=profile_ok, messages=r.message_count, **checks)


def main():
    if sys.argv[1].startswith("bag:"):
        bag(sys.argv[1][4:])
        return
    dp = DomainParticipant(int(sys.argv[1]))
    for phase in sys.argv[2:]:
        if phase == "listen":
            listen(dp, 3.0)
        elif phase in ("twist", "stamped"):
            drive(dp, phase == "stamped")
        elif phase.startswith("goal:"):
            x, y, yaw = (float(v) for v in phase[5:].split(","))
            goal(dp, x, y, yaw)
        elif phase.startswith("initialpose:"):
            import math

            x, y, yaw = (float(v) for v in phase[12:].split(","))
            w = DataWriter(dp, Topic(dp, "rt/initialpose", PoseWithCovarianceStamped), qos=RELIABLE)
            time.sleep(0.5)
            q = Quaternion(0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))
            cov = [0.0] * 36
            w.write(PoseWithCovarianceStamped(Header(Time(0, 0), "map"), PoseWithCovariance(Pose(Point(x, y, 0.0), q), cov)))
            time.sleep(0.3)
            out(phase="initialpose")
        elif phase == "twopub":
            two_publishers(dp)
        elif phase == "badgoal":
            goal(dp, 1.0, 0.0, 0.0, "odom")
        elif phase.startswith("wait:"):
            time.sleep(float(phase[5:]))
            out(phase="wait")
        else:
            raise SystemExit(f"unknown phase {phase}")


if __name__ == "__main__":
    main()
