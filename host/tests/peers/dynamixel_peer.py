"""Robotis' own Dynamixel SDK (PyPI `dynamixel-sdk`, Protocol 2.0) as the bus master.

Runs one session against the servo bus on PORT (the simulator's XL-320s, ids 1-5) and prints
one JSON object on stdout: each operation's name, the bytes the SDK wrote for it (hex), and
what it read back (`comm`: the SDK's communication result, 0 for success; `error`: the
status packet's error byte; and the data).

Usage: dynamixel_peer.py PORT
"""

import json
import sys
import time

import dynamixel_sdk as sdk

# The XL-320's control table (Robotis e-Manual).
MODEL_NUMBER, FIRMWARE, ID = 0, 2, 3
TORQUE_ENABLE, GOAL_POSITION, GOAL_SPEED, PRESENT_POSITION = 24, 30, 32, 37


class Recording(sdk.PortHandler):
    """The SDK's own port, with every byte it writes kept."""

    def __init__(self, name):
        super().__init__(name)
        self.written = bytearray()

    def writePort(self, packet):
        self.written.extend(packet)
        return super().writePort(packet)


def main():
    port = Recording(sys.argv[1])
    if not port.openPort() or not port.setBaudRate(1000000):
        sys.exit(f"cannot open {sys.argv[1]}")
    ph = sdk.PacketHandler(2.0)
    ops = []

    def op(name, f):
        port.written.clear()
        got = f()
        got["op"] = name
        got["tx"] = port.written.hex()
        ops.append(got)
        return got

    def pair(value, comm, error):
        return {"value": value, "comm": comm, "error": error}

    for i in [1, 2, 3, 4, 5, 9]:
        op(f"ping {i}", lambda: pair(*ph.ping(port, i)))

    def broadcast():
        found, comm = ph.broadcastPing(port)
        return {"value": {str(k): v for k, v in found.items()}, "comm": comm, "error": 0}

    op("broadcast ping", broadcast)
    op("read2 1 model", lambda: pair(*ph.read2ByteTxRx(port, 1, MODEL_NUMBER)))
    op("read1 4 id", lambda: pair(*ph.read1ByteTxRx(port, 4, ID)))
    op("write1 2 torque", lambda: pair(None, *ph.write1ByteTxRx(port, 2, TORQUE_ENABLE, 1)))
    op("write2 2 speed", lambda: pair(None, *ph.write2ByteTxRx(port, 2, GOAL_SPEED, 300)))
    op("write2 2 goal", lambda: pair(None, *ph.write2ByteTxRx(port, 2, GOAL_POSITION, 612)))
    op("read2 2 goal", lambda: pair(*ph.read2ByteTxRx(port, 2, GOAL_POSITION)))
    # A read-only register: the servo answers with its access error.
    op("write2 2 present", lambda: pair(None, *ph.write2ByteTxRx(port, 2, PRESENT_POSITION, 1)))
    # Bytes that look like a header inside a packet: stuffed both ways.
    op("write 3 stuffed", lambda: pair(None, *ph.writeTxRx(port, 3, 60, 4, [0xFF, 0xFF, 0xFD, 0x07])))
    op("read 3 stuffed", lambda: pair(*ph.readTxRx(port, 3, 60, 4)))

    goals = {1: 400, 3: 450, 4: 700}

    def sync_write():
        w = sdk.GroupSyncWrite(port, ph, GOAL_POSITION, 2)
        for i, g in goals.items():
            w.addParam(i, [g & 0xFF, g >> 8])
        return {"value": None, "comm": w.txPacket(), "error": 0}

    op("sync write goals", sync_write)

    def sync_read():
        r = sdk.GroupSyncRead(port, ph, GOAL_POSITION, 2)
        for i in goals:
            r.addParam(i)
        comm = r.txRxPacket()
        data = {str(i): r.getData(i, GOAL_POSITION, 2) for i in goals if r.isAvailable(i, GOAL_POSITION, 2)}
        return {"value": data, "comm": comm, "error": 0}

    op("sync read goals", sync_read)

    items = [(1, GOAL_POSITION, 2), (2, TORQUE_ENABLE, 1), (5, MODEL_NUMBER, 2), (4, FIRMWARE, 1)]

    def bulk_read():
        r = sdk.GroupBulkRead(port, ph)
        for i, a, n in items:
            r.addParam(i, a, n)
        comm = r.txRxPacket()
        data = {str(i): r.getData(i, a, n) for i, a, n in items if r.isAvailable(i, a, n)}
        return {"value": data, "comm": comm, "error": 0}

    op("bulk read", bulk_read)
    # Servo 2 turns to its goal at its speed limit (0.51 rad at 3.5 rad/s): 0.15 s of
    # simulated time.
    deadline = time.monotonic() + 5.0
    while True:
        got = op("read2 2 present", lambda: pair(*ph.read2ByteTxRx(port, 2, PRESENT_POSITION)))
        if abs(got["value"] - 612) <= 2 or time.monotonic() > deadline:
            break
        time.sleep(0.05)
    port.closePort()
    json.dump({"ops": ops}, sys.stdout)


if __name__ == "__main__":
    main()
