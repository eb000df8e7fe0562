"""The slew limit holds on the wire, not only in the host's arithmetic: with the process
starved (busy processes on every core and a busy thread beside the streamer), an
independent reader — hw_sim in its own process, stamping each goal when it reads it off the
pty — sees no two consecutive goals of a channel differ by more than max_velocity × their
real interval (plus one tick).

Why this needs care: a write returns once the bytes are in the kernel's buffer, and a
loaded machine can hold them there (a pty is flushed by a kernel worker that busy processes
delay) and then deliver two goals together — measured here with the reader at real-time
priority: goals reached it up to ~40 ms after the host's write returned, and 15–94 steps
per line were over the limit on the wire while the host's own clock showed none. So the
streamer counts each step from the reply of a read made after the previous goal."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

import hw_sim
from animatronic.backends import open_bus
from animatronic.runtime import play_line
from animatronic.runtime.prepare import prepare_text
from calib import load_rig

TEXT = "Mama made Bob a bamboo map, and Pam bought a plum pie."
#: Longest the load runs [s] (the line and its ramp to neutral take about 4.5 s).
LOAD_S = 8.0
#: The wire's rounding: goals are whole ticks.
TICK = 1.0
#: Fewest goals per channel for the check to mean something (10 Hz over the ~4.5 s).
MIN_GOALS = 45

BURN = ("import time\nt = time.monotonic() + {s}\nwhile time.monotonic() < t:\n"
        "    pass\n")


def over_slew_steps(goals: np.ndarray, max_velocity: float) -> np.ndarray:
    """Indices of the goals (rows t, value, as received) that moved further from the one
    before than ``max_velocity`` allows over the time between them, plus a tick."""
    dt = np.diff(goals[:, 0])
    step = np.abs(np.diff(goals[:, 1]))
    return np.flatnonzero(step > max_velocity * dt + TICK) + 1


@pytest.fixture
def reader(sim_rig_path, tmp_path):
    """hw_sim serving the rig's servos from its own process (nothing of ours in it), its
    recording written when it stops."""
    rig = load_rig(sim_rig_path)
    rec = tmp_path / "wire.npz"
    ids = ",".join(str(c.id) for c in rig.channels)
    models = ",".join(f"{c.id}={c.model}" for c in rig.channels)
    proc = subprocess.Popen([sys.executable, "-m", "hw_sim", "serve", "--dynamixel", ids,
                             "--models", models, "--record", str(rec), "--seconds", "60"],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        line = proc.stdout.readline()
        assert line.startswith("PORT "), line
        yield rig, line.split(maxsplit=1)[1].strip(), proc, rec
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        proc.wait(timeout=20)


def test_no_goal_on_the_wire_outruns_the_slew_limit_under_starvation(reader):
    rig, port, proc, rec_path = reader
    line = prepare_text(TEXT, rig)
    utt = line.utterance
    bus = open_bus(rig, port=port)
    bus.connect()
    stop = threading.Event()

    def busy() -> None:
        x = 0
        while not stop.is_set():
            x += 1

    burners = [subprocess.Popen([sys.executable, "-c", BURN.format(s=LOAD_S)])
               for _ in range(os.cpu_count() or 2)]
    spinner = threading.Thread(target=busy, daemon=True)
    t0 = time.process_time()
    spinner.start()
    try:
        result = play_line(bus, rig, line.servo, utt.audio, utt.sample_rate, audio="none",
                           phonemes=utt.phonemes, say=lambda _line: None)
    finally:
        stop.set()
        spinner.join(timeout=5)
        for b in burners:
            b.kill()
            b.wait(timeout=5)
        bus.close()
    busy_cpu = time.process_time() - t0
    proc.send_signal(signal.SIGINT)
    proc.wait(timeout=20)
    rec = hw_sim.load(rec_path)
    r = result.report
    # the load was real: the process lost frames or sent them late
    assert r["jitter"]["max_ms"] > 5.0 or r["frames"]["dropped"] > 0, r["jitter"]
    assert busy_cpu > 1.0
    assert r["end"]["reason"] == "end of line" and r["end"]["torque_released"], r["end"]
    checked = 0
    worst = {}
    for c in rig.channels:
        goals = rec.goals_of(c.id)
        # enough goals, over the whole line, to see a jump: a starved streamer fits its
        # goals to the slow reads (every 2nd–4th frame), so 95–250 per channel are seen
        assert goals.shape[0] >= MIN_GOALS, (c.name, goals.shape[0])
        assert goals[-1, 0] - goals[0, 0] >= utt.duration, (c.name, goals[[0, -1], 0])
        bad = over_slew_steps(goals, c.max_velocity)
        checked += goals.shape[0] - 1
        worst[c.name] = [(round(float(goals[k, 0] - goals[k - 1, 0]) * 1000, 2),
                          float(goals[k, 1] - goals[k - 1, 1])) for k in bad[:3]]
    print(f"starved: {r['frames']['dropped']} frames dropped, jitter p99 "
          f"{r['jitter']['p99_ms']} ms, {checked} steps checked on the wire")
    assert all(not w for w in worst.values()), worst
