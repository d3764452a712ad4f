"""An RPLidar read by drivers we did not write, both written against real A1/A2 units:
PyPI `rplidar-roboticia` (module `rplidar`) and `pyrplidar`.

Asks the lidar on PORT for its info and health, then reads REVS revolutions in MODE
(`standard` or `express`), and prints one JSON object on stdout: `info`, `health`, and
`revolutions`, each a list of [angle_deg, distance_mm] as the library gives them (angles
clockwise from the lidar's forward; points without a return left out).

A pseudo-terminal has no DTR line, and the libraries drive an A1's motor through it: a DTR
change that the terminal refuses with ENOTTY is taken as done, as pyserial itself does when it
opens a port.

Usage: lidar_peer.py roboticia|pyrplidar standard|express PORT REVS
"""

import contextlib
import errno
import json
import sys

import serial
import serial.serialposix


def tolerate_no_dtr():
    update = serial.serialposix.Serial._update_dtr_state

    def quiet(self):
        try:
            update(self)
        except OSError as e:
            if e.errno != errno.ENOTTY:
                raise

    serial.serialposix.Serial._update_dtr_state = quiet


def roboticia(mode, port, revs):
    from rplidar import RPLidar

    lidar = RPLidar(port, baudrate=115200, timeout=3)
    info = lidar.get_info()
    status, code = lidar.get_health()
    out = []
    scan_type = "normal" if mode == "standard" else "express"
    for scan in lidar.iter_scans(scan_type=scan_type, max_buf_meas=False):
        out.append([[a, d] for _, a, d in scan if d > 0])
        if len(out) == revs + 1:
            break
    lidar.stop()
    lidar.disconnect()
    # The first revolution starts wherever the stream began: drop it.
    return {
        "info": {
            "model": info["model"],
            "firmware": list(info["firmware"]),
            "hardware": info["hardware"],
            "serial": info["serialnumber"],
        },
        "health": {"status": status, "code": code},
        "revolutions": out[1:],
    }


def pyrplidar(mode, port, revs):
    from pyrplidar import PyRPlidar

    lidar = PyRPlidar()
    lidar.connect(port=port, baudrate=115200, timeout=3)
    info = lidar.get_info()
    health = lidar.get_health()
    lidar.set_motor_pwm(660)
    scan = lidar.start_scan() if mode == "standard" else lidar.start_scan_express(0)
    out = []
    current = None
    for m in scan():
        if m.start_flag:
            if current is not None:
                out.append(current)
            if len(out) == revs:
                break
            current = []
        if current is not None and m.distance > 0:
            current.append([m.angle, m.distance])
    lidar.stop()
    lidar.set_motor_pwm(0)
    lidar.disconnect()
    return {
        "info": {
            "model": info.model,
            "firmware": [info.firmware_major, info.firmware_minor],
            "hardware": info.hardware,
            "serial": info.serialnumber,
        },
        "health": {"status": ["Good", "Warning", "Error"][health.status], "code": health.error_code},
        "revolutions": out,
    }


def main():
    lib, mode, port, revs = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
    tolerate_no_dtr()
    # pyrplidar talks on stdout; the answer has it to itself.
    with contextlib.redirect_stdout(sys.stderr):
        got = {"roboticia": roboticia, "pyrplidar": pyrplidar}[lib](mode, port, revs)
    json.dump(got, sys.stdout)


if __name__ == "__main__":
    main()
