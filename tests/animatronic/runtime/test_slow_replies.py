"""A bus whose replies come late (a USB adapter's latency timer): each goal that moves
waits for a read's reply after the one before, so the reply's round trip is time of every
frame no step may use. The streamer re-plans the line at the speed the bus can prove — the
poses on time, less travel — instead of letting the motion fall behind the plan.

The simulator runs in its own process (``animatronic sim``, as the stream benchmark runs
it): in this one it would share the interpreter with the streamer, and its replies would
wait for the streamer's own work."""

from __future__ import annotations

import contextlib
import json
import signal
import subprocess
import sys
import time
from collections.abc import Iterator

import numpy as np
import pytest

import hw_sim
from animatronic.backends import open_bus
from animatronic.cli import main
from animatronic.runtime import StreamConfig, play_line
from animatronic.runtime.prepare import prepare_text
from animatronic.runtime.safety import SETTLE_S, ramp_to_neutral, short_of_neutral
from animatronic.runtime.stream import FIT_READS, REPLAN_BELOW, SLOW_NOTE, Held
from calib import load_rig
from calib.rigfile import shipped_rig_path

from .test_slew_on_wire import over_slew_steps

TEXT = "Mama made Bob a bamboo map, and Pam bought a plum pie."


@contextlib.contextmanager
def slow_sim(rig_path, tmp_path, delay_s: float, more: str = "") -> Iterator[list]:
    """hw_sim for the rig in its own process, every reply ``delay_s`` late (and ``more``
    of a fault script): yields ``[port]``; once it stopped, its wire recording is added."""
    faults, rec = tmp_path / "adapter.toml", tmp_path / "wire.npz"
    faults.write_text(f"delay_s = {delay_s}\n{more}", encoding="utf-8")
    proc = subprocess.Popen([sys.executable, "-m", "animatronic", "sim", "--rig",
                             str(rig_path), "--faults", str(faults), "--record", str(rec)],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    out: list = []
    try:
        first = proc.stdout.readline()
        assert first.startswith("PORT "), first
        out.append(first.split(maxsplit=1)[1].strip())
        yield out
    finally:
        proc.send_signal(signal.SIGINT)  # it writes the recording as it stops
        proc.wait(timeout=30)
    out.append(hw_sim.load(rec))


def run_on_a_slow_bus(rig_path, tmp_path, rate: float, delay_s: float, more: str = ""):
    """The line said at ``rate`` on hw_sim in its own process, every reply ``delay_s``
    late (and ``more`` of a fault script): (rig, prepared line, play_line's result, what
    the user was told, the wire)."""
    rig = load_rig(rig_path)
    line = prepare_text(TEXT, rig)
    utt = line.utterance
    said: list[str] = []
    with slow_sim(rig_path, tmp_path, delay_s, more) as sim:
        bus = open_bus(rig, port=sim[0])
        try:
            bus.connect()
            res = play_line(bus, rig, line.servo, utt.audio, utt.sample_rate, audio="none",
                            config=StreamConfig(rate=rate), phonemes=utt.phonemes,
                            say=said.append)
        finally:
            bus.close()
    return rig, line, res, said, sim[1]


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
    # (a read of ~3 ms that overruns its slot shifts the next frame by up to that much)
    assert r["jitter"]["p99_ms"] <= 3.0, r["jitter"]


def test_a_read_of_every_servo_that_takes_most_of_a_frame_asks_one_servo_in_turn(tmp_path):
    """hw_sim's Maestro with replies 2.5 ms late: three Get Position round trips make a
    read of ~9 ms, most of a 10 ms frame (a goal each frame could hardly move). Any reply
    after a goal proves it left, so each read-back asks one servo, in turn: ~3 ms, and the
    line streams at 100 Hz at about 0.6 of the slew limits; it ends at neutral with its
    pulses off, nothing on the wire over the slew limit. (With 3 ms replies one servo's
    read is itself about half a frame: whether goals then move every frame or every 2nd
    turns on a few hundred µs.)"""
    rig_path = shipped_rig_path("maestro-skull")
    rig, line, res, said, wire = run_on_a_slow_bus(rig_path, tmp_path, 100.0, 0.0025)
    r, log = res.report, res.log
    assert res.code == 0, r["errors"]
    assert "each read-back asks one servo, in turn" in [e for _, e in log.events]
    assert log.goal_every == 1 and r["frames"]["rate_hz"] == 100.0
    assert 0.4 <= log.speed < REPLAN_BELOW, log.speed
    assert any("one servo each" in s and "latency timer" in s for s in said), said
    assert r["end"] == {"reason": "end of line", "neutral_reached": True,
                        "torque_released": True}
    for c in rig.channels:  # (on the wire in quarter-µs; 0 = pulses off, at the end)
        goals = wire.goals_of(c.id)
        goals = goals[goals[:, 1] > 0]
        assert goals.shape[0] > 100
        assert over_slew_steps(goals, 4.0 * c.max_velocity).size == 0, c.name
    # each servo was asked in turn, a third of the reads each (but the few reads of every
    # servo the fit is decided on, before the line starts)
    pos = np.vstack(log.telemetry_pos)
    asked = np.isfinite(pos).sum(axis=0)
    whole = (len(rig.channels) - 1) * FIT_READS
    assert asked.min() >= 0.25 * pos.shape[0] and asked.sum() <= pos.shape[0] + whole, asked
    # and it moves: the jaw opens to most of what the full-speed plan asks
    sent = np.array([g[0] for g in log.frame_goals])
    want = line.servo.values[:, 0]
    assert np.ptp(sent) >= 0.7 * np.ptp(want), (np.ptp(sent), np.ptp(want))


def test_a_servo_unplugged_while_asked_in_turn_is_found_and_the_mouth_stops_safe(tmp_path):
    """Feetech bus servos, replies 2 ms late (each read-back asks one servo, in turn): a
    servo unplugged mid-line is found silent in its own turns and stopped, and the rig's
    policy (stop_all) ends the line at neutral with torque off."""
    rig_path = shipped_rig_path("feetech-mouth")
    gone = 3
    rig, line, res, _said, wire = run_on_a_slow_bus(
        rig_path, tmp_path, 100.0, 0.002,
        f'[[event]]\nat = 4.0\nkind = "unplug"\nid = {gone}\n')  # (simulator time)
    r, log = res.report, res.log
    assert "each read-back asks one servo, in turn" in [e for _, e in log.events]
    assert any(f"(id {gone}) does not answer" in e for e in log.errors), log.errors
    assert log.end_reason == "servo fault (stop_all)", log.end_reason
    assert res.code != 0 and r["end"]["torque_released"], r["end"]
    # found while the line played, within its silent rounds (each a turn of 4 servos)
    t_audio = next(t for t, e in log.events if e == "audio started")
    t_err = next(t for t, e in log.events if "does not answer" in e)
    assert t_audio < t_err < t_audio + 0.9 * line.utterance.duration, (t_err - t_audio)
    for c in rig.channels:
        goals = wire.goals_of(c.id)
        assert over_slew_steps(goals, c.max_velocity).size == 0, c.name
        if c.id != gone:
            tq = wire.torque
            assert tq[tq[:, 1] == c.id][-1, 2] == 0, f"{c.name}: torque not released"


def test_the_ramp_to_neutral_asks_one_servo_in_turn_as_the_line_did(tmp_path):
    """The Maestro with replies 3 ms late, the mouth 60 % of the way to its limits: a ramp
    that reads every servo after each goal (~11 ms, more than a frame) gets its frames
    late, each step half a frame to move, and reaches neutral later (it once crawled and
    stopped short); asking one servo in turn, it reaches neutral at most twice as slow as
    the rig's ramp asks, nothing on the wire over the slew limit."""
    rig_path = shipped_rig_path("maestro-skull")
    rig = load_rig(rig_path)
    far = rig.neutral + 0.6 * (rig.upper - rig.neutral)
    took = {}
    with slow_sim(rig_path, tmp_path, 0.003) as sim:
        bus = open_bus(rig, port=sim[0])
        try:
            bus.connect()
            bus.write_goals(far)
            for one in (True, False):
                t0 = time.monotonic()
                last = ramp_to_neutral(bus, rig, far, 100.0, one_at_a_time=one)
                took[one] = (time.monotonic() - t0, np.abs(last - rig.neutral).max(),
                             short_of_neutral(rig, last))
                bus.write_goals(far)
        finally:
            bus.close()
    wire = sim[1]
    print(f"ramp to neutral, 3 ms replies: one servo in turn {took[True][0]:.2f} s; "
          f"every servo {took[False][0]:.2f} s, {took[False][1]:.0f} µs short")
    t, off, said = took[True]
    assert off <= 1e-6 and said == "" and t <= 2 * rig.safety.neutral_ramp_s + SETTLE_S + 0.1
    assert took[False][0] > t + 0.1, took  # (what the line's rotation saves here)
    assert took[False][1] < 0.5 and took[False][2] == "", took  # (later, but there)
    for j, c in enumerate(rig.channels):  # (on the wire in quarter-µs; 0 = pulses off)
        goals = wire.goals_of(c.id)
        goals = goals[goals[:, 1] > 0]
        steps = over_slew_steps(goals, 4.0 * c.max_velocity)
        put = np.abs(goals[steps, 1] - 4.0 * far[j]) <= 1.0  # (the test's own jumps to far)
        assert steps[~put].size == 0, c.name


def test_say_on_a_slow_maestro_ends_at_neutral_from_a_pose_far_from_it(tmp_path, capsys):
    """`say` ends with the mouth far from neutral (a full smile holds the corners out): its
    last ramp, after the line's parts, goes at the line's pace too (one servo per
    read-back), so it gets there (it stopped short, and said nothing of it)."""
    faults = tmp_path / "slow.toml"
    faults.write_text("delay_s = 0.003\nseed = 1\n", encoding="utf-8")
    code = main(["say", "Hi there.", "--rig", "maestro-skull", "--expression", "smile:1",
                 "--audio", "none", "--sim-faults", str(faults), "--report",
                 str(tmp_path / "r.json"), "--record", str(tmp_path / "rec.npz")])
    r = json.loads((tmp_path / "r.json").read_text())
    assert code == 0 and r["errors"] == [], r["errors"]
    assert r["end"] == {"reason": "end of line", "neutral_reached": True,
                        "torque_released": True}
    assert "one servo each" in capsys.readouterr().err
    rec, rig = hw_sim.load(tmp_path / "rec.npz"), load_rig("maestro-skull")
    for c in rig.channels:  # the last pulse before the pulses stop is neutral
        g = rec.goals_of(c.id)
        g = g[g[:, 1] > 0]
        assert abs(g[-1, 1] / 4.0 - c.neutral) <= 1.0, (c.name, g[-1, 1] / 4.0)


def test_a_ramp_to_neutral_whose_frames_come_late_takes_longer_and_gets_there(sim_rig_path,
                                                                            tmp_path):
    """A host so loaded that each of the ramp's frames takes 35 ms (here its heartbeat
    holds each frame up, between the goal and the read that proves it): the ramp goes on
    in its own frames, later, to neutral. It once stopped at a bound in wall time: each
    goal left at once after the late read's reply, the clamp let it move almost nothing,
    and `say` said "the ramp to neutral ran out of time" (exit 1) on a loaded CI."""
    rig = load_rig(sim_rig_path)
    far = rig.neutral + 0.6 * (rig.upper - rig.neutral)
    travel = float(np.max(np.abs(far - rig.neutral) / rig.max_velocity))
    wall_bound = rig.safety.neutral_ramp_s + travel + 1.0  # (the old bound, wall time)
    frames = 0

    def late() -> None:
        nonlocal frames
        frames += 1
        time.sleep(0.035)

    with slow_sim(sim_rig_path, tmp_path, 0.0) as sim:
        bus = open_bus(rig, port=sim[0])
        try:
            bus.connect()
            bus.write_goals(far)
            time.sleep(0.3)
            t0 = time.monotonic()
            last = ramp_to_neutral(bus, rig, far, 100.0, beat=late)
            took = time.monotonic() - t0
        finally:
            bus.close()
    wire = sim[1]
    print(f"ramp to neutral, frames 35 ms late: {took:.2f} s, {frames} frames (the rig "
          f"asks {rig.safety.neutral_ramp_s} s; the old wall bound {wall_bound:.2f} s)")
    assert took > wall_bound, took  # (what cut it short before)
    assert frames < 1.5 * rig.safety.neutral_ramp_s * 100.0, frames  # it did not crawl
    assert short_of_neutral(rig, last) == "" and np.abs(last - rig.neutral).max() < 1e-6
    for c in rig.channels:
        goals = wire.goals_of(c.id)
        assert abs(goals[-1, 1] - c.neutral) <= 1.0, (c.name, goals[-1, 1])
        assert over_slew_steps(goals, c.max_velocity).size == 0, c.name


def test_a_part_that_goes_on_from_a_held_one_keeps_its_fit_to_the_bus(tmp_path):
    """A text said in parts, on the Maestro with replies 2.5 ms late: the part that goes
    on from a held one keeps that part's fit (one servo per read-back, the same speed),
    takes no reads of its own to decide it (its audio is playing, its first frame due),
    and the user is told once — it once re-decided on two reads, and a read a busy host
    slowed switched the text to a goal every 2nd frame mid-way."""
    rig_path = shipped_rig_path("maestro-skull")
    rig = load_rig(rig_path)
    lines = [prepare_text(t, rig) for t in ("Bob bought a map.", "Pam made a plum pie.")]
    said: list[str] = []
    with slow_sim(rig_path, tmp_path, 0.0025) as sim:
        bus = open_bus(rig, port=sim[0])
        try:
            bus.connect()
            results, held = [], None
            for k, line in enumerate(lines):
                utt = line.utterance
                res = play_line(bus, rig, line.servo, utt.audio, utt.sample_rate,
                                audio="none", end="hold" if k == 0 else "release",
                                held=held, say=said.append)
                results.append(res)
                log = res.log
                held = Held(log.frame_goals[-1], log.frame_t[-1], log)
        finally:
            bus.close()
    first, second = (r.log for r in results)
    assert first.read_one and first.fit is not None, first.events
    assert second.fit == first.fit and second.read_one and second.speed == first.speed
    assert second.goal_every == first.goal_every == 1
    assert len([s for s in said if "latency timer" in s]) == 1, said
    # one read before its first goal (where the servos are, proving the held goal), none
    # to decide the fit on (the first part took 1 + FIT_READS + FIT_READS of one servo)
    before = [t for t in second.telemetry_t if t < second.frame_t[0]]
    assert len(before) == 1, len(before)
    assert results[1].code == 0 and results[1].report["end"]["neutral_reached"]
