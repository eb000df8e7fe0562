"""A bus whose replies come late (a USB adapter's latency timer): each goal that moves
waits for a read's reply after the one before, so the reply's round trip is time of every
frame no step may use. The streamer re-plans the line at the speed the bus can prove — the
poses on time, less travel — instead of letting the motion fall behind the plan."""

from __future__ import annotations

import numpy as np

from animatronic.backends import open_bus
from animatronic.runtime import StreamConfig, play_line
from animatronic.runtime.prepare import prepare_text
from calib import load_rig

TEXT = "Mama made Bob a bamboo map, and Pam bought a plum pie."


def test_late_replies_at_200_hz_give_a_slower_plan_that_stays_on_time(simulate,
                                                                     sim_rig_path):
    rig = load_rig(sim_rig_path)
    line = prepare_text(TEXT, rig)
    utt = line.utterance
    said: list[str] = []
    with simulate(rig, faults={"delay_s": 0.002}) as sim:
        bus = open_bus(rig, port=sim.port)
        try:
            bus.connect()
            res = play_line(bus, rig, line.servo, utt.audio, utt.sample_rate, audio="none",
                            config=StreamConfig(rate=200.0), phonemes=utt.phonemes,
                            say=said.append)
        finally:
            bus.close()
        assert sim.monitor.count == 0, sim.monitor.violations[:3]  # nothing over the limit
    r, log = res.report, res.log
    assert res.code == 0, r["errors"]
    # a read takes ~2.5 ms of each 5 ms frame: planned at well under full speed, and said
    assert 0.2 <= log.speed <= 0.6, log.speed
    assert r["frames"]["planned_speed"] == round(log.speed, 3)
    assert any("of the slew limits" in s and "latency timer" in s for s in said), said
    # the plan streamed is that slow ...
    plan = res.report  # (the report measures the motion against the plan streamed)
    jaw = rig.channel("jaw_open")
    full = np.abs(np.diff(line.servo.column("jaw_open"))).max() * line.servo.rate
    assert full > log.speed * jaw.max_velocity * 1.05  # the full-speed plan was faster
    # ... and the motion keeps to it, on time, the frames on their deadlines
    o = plan["offset"]
    assert o["count"] >= 15, o
    assert abs(o["p50_ms"]) <= 5.0 and o["p99_abs_ms"] <= 15.0, o["poses"]
    assert r["jitter"]["p99_ms"] <= 2.0, r["jitter"]
