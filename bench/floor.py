"""The least a 100 Hz servo loop with proof reads costs on this machine: one process that
wakes every 10 ms, writes a sync write of goals and a fast sync read request to the
simulator's port and waits for the reply — raw ``os`` calls after the packets are made
once by dynamixel-sdk, no numpy in the loop. Its CPU is the same-run baseline for the mic
session's (a machine whose wake-ups and syscalls are dear shows it here first).

``python -m bench.floor PORT SECONDS`` prints ``{"cpu_percent": …, "replies": …}``.
"""

from __future__ import annotations

import json
import os
import select
import sys
import time

RATE = 100.0
REPLY_TIMEOUT_S = 0.004


def main(argv: list[str]) -> int:
    from animatronic.backends import open_bus
    from calib import load_rig

    port, seconds = argv[0], float(argv[1])
    rig = load_rig("sim-dynamixel")
    bus = open_bus(rig, port=port)
    bus.connect()
    try:
        ser = bus._port.ser  # the SDK's own pyserial port
        packets: list[bytes] = []
        write = ser.write
        ser.write = lambda b: (packets.append(bytes(b)), write(b))[1]
        bus.torque(True)
        bus.write_goals(rig.neutral.astype(float))
        n_tx = len(packets)
        if not bus.read_status(errors=False, positions=True).ok:
            raise SystemExit(f"{port}: the servos do not answer a sync read")
        ser.write = write
        goal, request = packets[n_tx - 1], packets[-1]
        ser.reset_input_buffer()
        fd = ser.fd
        os.write(fd, request)  # how long the reply is
        time.sleep(0.05)
        reply = len(os.read(fd, 4096))
        frames = int(seconds * RATE)
        got = 0
        t0, c0 = time.monotonic(), time.process_time()
        for k in range(frames):
            delay = t0 + (k + 1) / RATE - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            os.write(fd, goal)
            os.write(fd, request)
            need, end = reply, time.monotonic() + 2 * REPLY_TIMEOUT_S
            while need > 0 and time.monotonic() < end:
                if select.select([fd], [], [], REPLY_TIMEOUT_S)[0]:
                    need -= len(os.read(fd, need))
            got += need <= 0
        cpu = (time.process_time() - c0) / (time.monotonic() - t0)
        bus.torque(False)
    finally:
        bus.close()
    print(json.dumps({"cpu_percent": round(100.0 * cpu, 2), "replies": got,
                      "frames": frames}))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
