"""A live input's frames through the streamer (``FrameQueue`` → ``Streamer.run_frames``):
each frame leaves at its due time through the same last-moment clamp, a late one gives way
to a newer one, a silent input ends the run, and every end is at neutral with torque off
— judged on hw_sim's wire by its independent monitor."""

from __future__ import annotations

import threading
import time

import numpy as np

from animatronic.backends import open_bus
from animatronic.runtime import FrameQueue, StreamConfig, Streamer
from calib import load_rig

RATE = 100.0


def _stream(rig, sim, produce, config=None):
    """Run the streamer on ``sim`` while ``produce(frames)`` feeds it from a thread."""
    frames = FrameQueue(len(rig.channels))
    bus = open_bus(rig, port=sim.port)
    bus.connect()
    streamer = Streamer(bus, rig, None, None, config or StreamConfig(rate=RATE))
    th = threading.Thread(target=produce, args=(frames,), daemon=True)
    try:
        th.start()
        log = streamer.run_frames(frames)
    finally:
        th.join(timeout=5)
        bus.close()
    return log


def _ends_safe(sim, rig) -> None:
    tq = sim.recorder.torque
    for c in rig.channels:
        ev = tq[tq[:, 1] == c.id]
        assert ev.size and ev[-1, 2] == 0, c.name
        assert abs(sim.recorder.positions_of(c.id)[-1, 1] - c.neutral) <= 2.0, c.name
    assert sim.monitor.count == 0, sim.monitor.violations[:3]


def test_frames_leave_at_their_due_time_through_the_clamp(simulate, sim_rig_path):
    rig = load_rig(sim_rig_path)
    jaw = rig.channels[0]
    n = 150
    wave = jaw.neutral + 200.0 * (1 - np.cos(np.linspace(0, 6 * np.pi, n))) / 2
    wave[60:70] = jaw.max  # a jump no servo may make in one frame

    def produce(frames: FrameQueue) -> None:
        time.sleep(0.3)                            # after the pre-roll
        t0 = time.monotonic() + 0.02
        for k in range(n):
            v = rig.neutral.copy()
            v[0] = wave[k]
            while time.monotonic() < t0 + k / RATE - 0.005:  # made just before it is due
                time.sleep(0.001)
            frames.put(t0 + k / RATE, v, audio=k / RATE)
        frames.close()

    with simulate(rig) as sim:
        log = _stream(rig, sim, produce)
        goals = sim.recorder.goals_of(jaw.id)
        _ends_safe(sim, rig)
    assert log.end_reason == "end of input" and log.neutral_reached and log.torque_released
    streamed = np.isfinite(log.frame_audio)
    assert streamed.sum() >= n - 3                       # (a loaded machine may drop a few)
    late = np.asarray(log.frame_late)[streamed]
    assert np.median(np.abs(late)) < 0.003
    assert log.clamps[0] > 0                             # the jump was clamped
    sent = np.vstack(log.frame_goals)[streamed, 0]
    assert np.abs(np.diff(sent)).max() <= jaw.max_velocity * 0.030 + 1e-6
    assert goals[:, 1].max() > jaw.neutral + 190         # and the wave got through
    assert log.telemetry_t and len(log.telemetry_t) >= 0.8 * streamed.sum()


def test_a_late_frame_gives_way_to_a_newer_one(simulate, sim_rig_path):
    rig = load_rig(sim_rig_path)

    def produce(frames: FrameQueue) -> None:
        time.sleep(0.3)
        t0 = time.monotonic()
        for k in range(10):  # a burst of frames already due long ago
            v = rig.neutral.copy()
            v[0] += 2.0 * k
            frames.put(t0 - 0.5 + k / RATE, v)
        time.sleep(0.2)
        frames.close()

    with simulate(rig) as sim:
        log = _stream(rig, sim, produce)
        _ends_safe(sim, rig)
    assert log.frames_dropped >= 8
    assert log.end_reason == "end of input"


def test_a_silent_input_ends_the_run_at_neutral(simulate, sim_rig_path):
    rig = load_rig(sim_rig_path)

    def produce(frames: FrameQueue) -> None:
        time.sleep(0.3)
        t0 = time.monotonic()
        for k in range(20):
            v = rig.neutral.copy()
            v[0] += 3.0 * k
            frames.put(t0 + k / RATE, v)
        # ... and then nothing: the input died without closing

    with simulate(rig) as sim:
        t0 = time.monotonic()
        log = _stream(rig, sim, produce, StreamConfig(rate=RATE, audio_stall_s=0.3))
        took = time.monotonic() - t0
        _ends_safe(sim, rig)
    assert log.end_reason.startswith("audio input stalled"), log.end_reason
    assert log.neutral_reached and log.torque_released
    assert took < 3.0


def test_stop_ends_a_live_run_at_neutral(simulate, sim_rig_path):
    rig = load_rig(sim_rig_path)
    stop = threading.Event()

    def produce(frames: FrameQueue) -> None:
        t0 = time.monotonic() + 0.3
        for k in range(300):
            if frames.closed:
                return
            v = rig.neutral.copy()
            v[0] += 100.0
            frames.put(t0 + k / RATE, v)
            time.sleep(1 / RATE)
            if k == 60:
                stop.set()

    with simulate(rig) as sim:
        frames = FrameQueue(len(rig.channels))
        bus = open_bus(rig, port=sim.port)
        bus.connect()
        streamer = Streamer(bus, rig, None, None, StreamConfig(rate=RATE), stop=stop)
        streamer.stop_reason = "interrupted"
        th = threading.Thread(target=produce, args=(frames,), daemon=True)
        th.start()
        try:
            log = streamer.run_frames(frames)
        finally:
            frames.close()
            th.join(timeout=5)
            bus.close()
        _ends_safe(sim, rig)
    assert log.end_reason == "interrupted" and log.torque_released


class _WaveSource:
    """A live input that makes its frames when the queue asks (a microphone's analysis):
    frame k due at t0 + k/RATE, made no earlier than just before that; after ``n`` frames
    the input ends."""

    def __init__(self, rig, n: int) -> None:
        self.rig, self.n, self.k = rig, n, 0
        self.t0 = time.monotonic() + 0.35                # after the pre-roll
        self.threads: set[str] = set()
        self.waits = 0

    def fill(self, frames: FrameQueue, timeout: float) -> None:
        self.threads.add(threading.current_thread().name)
        if self.k >= self.n:
            frames.close()
            return
        due = self.t0 + self.k / RATE
        wait = due - time.monotonic()
        if wait > timeout:                               # nothing to make yet
            self.waits += 1
            time.sleep(timeout)
            return
        time.sleep(max(0.0, wait))
        v = self.rig.neutral.copy()
        v[0] += 150.0 * (1 - np.cos(2 * np.pi * self.k / 50)) / 2
        frames.put(due, v, audio=self.k / RATE)
        self.k += 1


def test_a_source_makes_its_frames_in_the_streamers_thread_and_they_leave_on_time(
        simulate, sim_rig_path):
    """A queue with a source asks it for frames when empty, in the thread that sends them
    (one wake-up a frame for both); the frames leave at their due times, through the clamp,
    and the run ends at neutral when the source closes the queue."""
    rig = load_rig(sim_rig_path)
    jaw = rig.channels[0]
    n = 120
    with simulate(rig) as sim:
        source = _WaveSource(rig, n)
        frames = FrameQueue(len(rig.channels), source=source)
        bus = open_bus(rig, port=sim.port)
        bus.connect()
        streamer = Streamer(bus, rig, None, None, StreamConfig(rate=RATE))
        log: list = []
        th = threading.Thread(target=lambda: log.append(streamer.run_frames(frames)),
                              name="the-streamer")
        try:
            th.start()
            th.join(timeout=20)
        finally:
            bus.close()
        goals = sim.recorder.goals_of(jaw.id)
        _ends_safe(sim, rig)
    (log,) = log
    assert source.threads == {"the-streamer"} and source.waits > 0
    assert log.end_reason == "end of input" and log.neutral_reached and log.torque_released
    streamed = np.isfinite(log.frame_audio)
    assert streamed.sum() >= n - 3
    late = np.asarray(log.frame_late)[streamed]
    assert np.median(np.abs(late)) < 0.003
    assert goals[:, 1].max() > jaw.neutral + 140         # the wave got through
