"""A bus whose replies come late (a USB adapter's latency timer): each goal that moves
waits for a read's reply after the one before, so the reply's round trip is time of every
frame no step may use. The streamer re-plans the line at the speed the bus can prove — the
poses on time, less travel — instead of letting the motion fall behind the plan.

The simulator runs in its own process (``animatronic sim``, as the stream benchmark runs
it): in this one it would share the interpreter with the streamer, and its replies would
wait for the streamer's own work."""

from __future__ import annotations

import signal
import subprocess
import sys

import numpy as np
import pytest

import hw_sim
from animatronic.backends import open_bus
from animatronic.runtime import StreamConfig, play_line
from animatronic.runtime.prepare import prepare_text
from animatronic.runtime.stream import REPLAN_BELOW, SLOW_NOTE
from calib import load_rig
from calib.rigfile import shipped_rig_path

from .test_slew_on_wire import over_slew_steps

TEXT = "Mama made Bob a bamboo map, and Pam bought a plum pie."


def run_on_a_slow_bus(rig_path, tmp_path, rate: float, delay_s: float):
    """The line said at ``rate`` on hw_sim in its own process, every reply ``delay_s``
    late: (rig, prepared line, play_line's result, what the user was told, the wire)."""
    rig = load_rig(rig_path)
    line = prepare_text(TEXT, rig)
    utt = line.utterance
    faults, rec = tmp_path / "adapter.toml", tmp_path / "wire.npz"
    faults.write_text(f"delay_s = {delay_s}\n", encoding="utf-8")
    proc = subprocess.Popen([sys.executable, "-m", "animatronic", "sim", "--rig",
                             str(rig_path), "--faults", str(faults), "--record", str(rec)],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    said: list[str] = []
    try:
        first = proc.stdout.readline()
        assert first.startswith("PORT "), first
        bus = open_bus(rig, port=first.split(maxsplit=1)[1].strip())
        try:
            bus.connect()
            res = play_line(bus, rig, line.servo, utt.audio, utt.sample_rate, audio="none",
                            config=StreamConfig(rate=rate), phonemes=utt.phonemes,
                            say=said.append)
        finally:
            bus.close()
    finally:
        proc.send_signal(signal.SIGINT)  # it writes the recording as it stops
        proc.wait(timeout=30)
    return rig, line, res, said, hw_sim.load(rec)


@pytest.mark.parametrize("rate", [100.0, 200.0])
def test_late_replies_give_a_slower_plan_that_stays_on_time(sim_rig_path, tmp_path, rate):
    """At 100 Hz a read takes ~2.5 ms of each 10 ms frame: the line is planned at ~2/3 of
    the slew limits. At 200 Hz it would take half of each 5 ms frame (a plan at ~0.3):
    goals move every 2nd frame instead, at 100 Hz and ~0.7, and lead by a frame more."""
    rig, line, res, said, wire = run_on_a_slow_bus(sim_rig_path, tmp_path, rate, 0.002)
    utt = line.utterance
    r, log = res.report, res.log
    assert res.code == 0, r["errors"]
    # nothing on the wire over the slew limit (each goal against the one before it)
    for c in rig.channels:
        goals = wire.goals_of(c.id)
        assert goals.shape[0] > 100
        assert over_slew_steps(goals, c.max_velocity).size == 0, c.name
    # planned at ~2/3 of full speed, and said when under SLOW_NOTE or every 2nd frame
    assert 0.4 <= log.speed < REPLAN_BELOW, log.speed
    assert r["frames"]["planned_speed"] == round(log.speed, 3)
    every = 2 if rate == 200.0 else 1
    assert log.goal_every == every and r["frames"]["rate_hz"] == rate / every
    assert r["frames"]["asked_rate_hz"] == rate
    streamed = r["frames"]["streamed"]
    assert 0.9 * utt.duration * rate / every <= streamed <= 1.02 * utt.duration * rate / every
    told = [s for s in said if "of the slew limits" in s and "latency timer" in s]
    assert bool(told) == (log.speed < SLOW_NOTE or every == 2), (log.speed, said)
    assert all(("every 2nd frame (100 Hz, not 200)" in s) == (every == 2) for s in told)
    if every == 2:  # a goal held two frames lags a frame more: the goals lead by that
        lead = rig.latency_s + 0.005
        assert np.allclose(log.lead_s, lead), (log.lead_s, lead)
    # the plan streamed is that slow, where the full-speed plan was faster ...
    jaw = rig.channel("jaw_open")
    full = np.abs(np.diff(line.servo.column("jaw_open"))).max() * line.servo.rate
    assert full > log.speed * jaw.max_velocity * 1.05
    # ... and the motion keeps to it, on time (the report measures against the plan
    # streamed), the frames on their deadlines
    o = r["offset"]
    assert o["count"] >= 15, o
    assert abs(o["p50_ms"]) <= 5.0 and o["p99_abs_ms"] <= 15.0, o["poses"]
    assert r["jitter"]["p99_ms"] <= 2.0, r["jitter"]


def test_a_read_that_takes_most_of_a_frame_moves_the_goals_every_third_frame(tmp_path):
    """hw_sim's Maestro with replies 3 ms late: three Get Position round trips make a read
    of ~11 ms, more than a 10 ms frame. Goals move every 3rd frame (33 Hz), planned at
    about half the slew limits, instead of waiting a read each and hardly moving; the
    line ends at neutral with its pulses off, nothing on the wire over the slew limit."""
    rig_path = shipped_rig_path("maestro-skull")
    rig, line, res, said, wire = run_on_a_slow_bus(rig_path, tmp_path, 100.0, 0.003)
    r, log = res.report, res.log
    assert res.code == 0, r["errors"]
    assert log.goal_every == 3, (log.goal_every, said)
    assert r["frames"]["rate_hz"] == pytest.approx(100.0 / 3)
    assert 0.4 <= log.speed < REPLAN_BELOW, log.speed
    assert any("every 3rd frame (33.3 Hz, not 100)" in s for s in said), said
    assert r["end"] == {"reason": "end of line", "neutral_reached": True,
                        "torque_released": True}
    for c in rig.channels:  # (on the wire in quarter-µs; 0 = pulses off, at the end)
        goals = wire.goals_of(c.id)
        goals = goals[goals[:, 1] > 0]
        assert goals.shape[0] > 30
        assert over_slew_steps(goals, 4.0 * c.max_velocity).size == 0, c.name
    # and it moves: the jaw opens to most of what the full-speed plan asks
    jaw = rig.channels[0]
    sent = np.array([g[0] for g in log.frame_goals])
    want = line.servo.values[:, 0]
    assert np.ptp(sent) >= 0.7 * np.ptp(want), (np.ptp(sent), np.ptp(want), jaw.name)
