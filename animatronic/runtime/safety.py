"""Runtime safety around the streamer: watchdog, signals, ramp to neutral, torque release.

The per-frame clamp (limits + slew) is calib's ``calib.safety.clamp_step``; this module
makes sure that every way a run can end — end of line, error, Ctrl-C/SIGTERM, stall,
lost bus — leaves the mouth at neutral with torque released as the rig says.
"""

from __future__ import annotations

import contextlib
import signal
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from calib import Rig, clamp_step

from ..backends import Bus
from ..errors import BusError, PortLost

#: ``calib.safety.clamp_step``'s signature: (rig, previous, target, dt) -> (sent, clamped).
Clamp = Callable[[Rig, np.ndarray, np.ndarray, float], tuple[np.ndarray, np.ndarray]]

#: The loop is "stalled" after this many missed frame periods: the mouth holds.
HOLD_AFTER_FRAMES = 5
#: A stall longer than this releases torque (the mouth cannot be driven safely).
RELEASE_AFTER_S = 1.0
#: Extra time after the neutral ramp for the servos to arrive before torque goes off.
SETTLE_S = 0.5
#: How long an open-loop bus (hobby servos: nothing reports the horn) keeps sending the
#: neutral pulses after the ramp, on top of the rig's largest latency, before pulses stop:
#: five 20 ms pulse frames, so a horn still on its way gets there.
OPEN_LOOP_HOLD_S = 0.1

#: How many times its own length a ramp to neutral may take in wall time on a loaded
#: host (its frames late) before it gives up short of neutral.
LATE_FACTOR = 4.0
#: Least time a ramp's step gets to move, from the proof of the goal before [periods].
MIN_MOVE = 0.5
#: Off neutral by less than this [units] is neutral: the wire carries whole units.
HALF_UNIT = 0.5


class Watchdog:
    """Watches the I/O loop's heartbeat from its own thread.

    No beat for ``hold_after`` s: the mouth holds (position servos keep their last goal;
    the loop, when it comes back, ramps from there: it never jumps). No beat for
    ``release_after`` s: ``release()`` is called once (torque off under the bus lock) and
    ``released`` is set, which ends the run.
    """

    def __init__(self, hold_after: float, release_after: float,
                 release: Callable[[], None], period: float = 0.01) -> None:
        self.hold_after = float(hold_after)
        self.release_after = max(float(release_after), self.hold_after)
        self._release = release
        self.period = float(period)
        self._last = time.monotonic()
        self.holding = False
        self.released = threading.Event()
        self.stalls: list[tuple[float, float]] = []  # (start monotonic, length s)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="watchdog", daemon=True)

    def start(self) -> Watchdog:
        self._last = time.monotonic()
        self._thread.start()
        return self

    def beat(self) -> None:
        now = time.monotonic()
        if self.holding:
            self.stalls.append((self._last, now - self._last))
            self.holding = False
        self._last = now

    def _run(self) -> None:
        while not self._stop.wait(self.period):
            idle = time.monotonic() - self._last
            if idle > self.hold_after:
                self.holding = True
            if idle > self.release_after and not self.released.is_set():
                self.released.set()
                with contextlib.suppress(Exception):
                    self._release()

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=1.0)


@contextlib.contextmanager
def stop_on_signals(stop: threading.Event) -> Iterator[list[int]]:
    """Turn SIGINT/SIGTERM into ``stop.set()`` (the streamer then ramps to neutral);
    yields a list that receives the signal numbers caught. Main thread only."""
    caught: list[int] = []

    def handler(signum: int, _frame: Any) -> None:
        caught.append(signum)
        stop.set()

    if threading.current_thread() is not threading.main_thread():
        yield caught
        return
    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield caught
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def release_torque(bus: Bus, rig: Rig, log: Callable[[str], None] | None = None) -> None:
    """Torque off where the rig says (``torque_off_at_end``, default yes); errors on a
    vanished port are reported, not raised (there is nothing left to release)."""
    idx = [k for k, c in enumerate(rig.channels) if c.torque_off_at_end and bus.enabled[k]]
    if not idx or not bus.is_open:
        return
    try:
        bus.torque(False, idx)
    except (BusError, PortLost) as e:
        if log:
            log(f"torque off failed: {e}")


def ramp_to_neutral(bus: Bus, rig: Rig, previous: np.ndarray, rate: float, *,
                    on_frame: Callable[[float, np.ndarray], None] | None = None,
                    abort: threading.Event | None = None,
                    beat: Callable[[], None] | None = None,
                    clamp: Clamp = clamp_step, one_at_a_time: bool = False) -> np.ndarray:
    """Move from ``previous`` to neutral over the rig's ``neutral_ramp_s`` (slew-limited by
    ``clamp`` every frame, each step counted from the reply of a read-back after the last
    goal), wait for the servos to arrive, and return the last goals.
    ``beat`` is called every frame (the watchdog's heartbeat). ``one_at_a_time``: each
    read-back asks one servo, in turn, as the line did on a bus whose read of every servo
    is most of a frame (any reply after the goal proves it left; a read of all would leave
    each step almost no time, and the ramp would crawl)."""
    beat = beat or (lambda: None)
    neutral = rig.neutral
    ramp_s = rig.safety.neutral_ramp_s
    prev = np.where(np.isfinite(previous), previous, neutral).astype(float)
    start = prev.copy()
    period = 1.0 / rate
    vmax = rig.max_velocity
    # Bounded: the ramp, plus the time the slowest channel needs at its slew limit — in
    # the ramp's own frames, as its progress is (a loaded host's late frames stretch the
    # ramp; a bound in wall time would cut it short of neutral), and in wall time at
    # LATE_FACTOR × that (each frame's I/O is itself bounded by the bus's timeouts)
    limit_s = ramp_s + float(np.max(np.abs(start - neutral) / vmax)) + 1.0
    limit_k = int(np.ceil(limit_s / period))
    t0 = last = time.monotonic()
    deadline = t0
    k = 0
    on = np.flatnonzero(bus.enabled)
    while True:
        # a late frame still gives its step time to move: its goal leaves MIN_MOVE of a
        # period after the last one was proven (else a host that starves the read-back
        # sends the next goal at once, and the clamp lets it move almost nothing); and
        # a frame more than a period late starts the frame clock again (no catching up)
        deadline = max(deadline + period, last + MIN_MOVE * period)
        delay = deadline - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        now = time.monotonic()
        if now > deadline + period:
            deadline = now
        # the ramp's own frames, not the wall clock, set how far along it is: the same
        # pose ramps down in the same goals every run (a late frame makes it later, never
        # steeper; the clamp still bounds each step by the time it really took)
        k += 1
        w = 1.0 if ramp_s <= 0 else min(1.0, k * period / ramp_s)
        target = start + (neutral - start) * w
        sent, _ = clamp(rig, prev, target, min(now - last, 3 * period))
        bus.write_goals(sent)
        beat()
        if on_frame:
            on_frame(now, sent)
        prev, last = sent, time.monotonic()  # the next step counts from when this left
        # ... or, surely, from the reply of a read after it (a loaded machine can hold the
        # goal in a kernel buffer and deliver it with the next); a failed read leaves the
        # write's time, so a fault cannot stop the ramp
        only = int(on[k % on.size]) if one_at_a_time and on.size else None
        if bus.TELEMETRY and bus.read_status(errors=False, only=only).ok:
            last = time.monotonic()
        if w >= 1.0 and np.all(np.abs(sent - neutral) < 1e-6):
            break
        if k >= limit_k or now - t0 > LATE_FACTOR * limit_s:
            break
        if abort is not None and abort.is_set():
            break
    # Let the servos arrive before torque goes off (bounded).
    settle_until = time.monotonic() + SETTLE_S
    hold_until = time.monotonic() + (OPEN_LOOP_HOLD_S + float(np.max(rig.latency_s))
                                     if bus.OPEN_LOOP else 0.0)
    tol = np.maximum(0.002 * (bus.upper - bus.lower), 1.0)
    while time.monotonic() < settle_until:
        try:
            bus.write_goals(prev)  # again: a goal lost on the wire must not strand a servo
            beat()
            pos = bus.read_positions()
        except (BusError, PortLost):
            break
        ok = ~np.isfinite(pos) | (np.abs(pos - neutral) <= tol) | ~bus.enabled
        if ok.all() and time.monotonic() >= hold_until:
            break
        time.sleep(period)
    return prev


#: Read-backs that may be lost before neutral counts as not confirmed.
CONFIRM_READS = 10


def neutral_confirmed(bus: Bus, rig: Rig) -> bool:
    """Whether the servos are read back at neutral (every channel still in the run); true
    where nothing can be read (a DMX receiver). Each channel needs one answered read at
    neutral within CONFIRM_READS whole-bus reads (a lossy line drops some replies);
    a channel read away from neutral is a failure at once."""
    if not bus.TELEMETRY:
        return True
    on = np.flatnonzero(bus.enabled)
    tol = np.maximum(0.002 * (bus.upper - bus.lower), 1.0)[on]
    pending = np.ones(on.size, dtype=bool)
    for _ in range(CONFIRM_READS):
        try:
            tel = bus.read_status(errors=False)
        except (BusError, PortLost):
            return False
        if not tel.ok:
            continue
        answered = tel.errors[on] >= 0
        pos = tel.positions[on]
        # (a hobby channel sending no pulse has no position: its answer is enough)
        known = answered & np.isfinite(pos)
        if np.any(np.abs(pos[known] - rig.neutral[on][known]) > 2 * tol[known]):
            return False
        pending &= ~answered
        if not pending.any():
            return True
    return False


def reopen(bus: Bus, timeout: float) -> bool:
    """Reopen a vanished port for up to ``timeout`` s (ping, configure, the watchdog,
    torque on where it was): True once it is back."""
    t_end = time.monotonic() + timeout
    on = np.flatnonzero(bus.torque_on & bus.enabled)
    while time.monotonic() < t_end:
        try:
            bus.reconnect()
            bus.arm_watchdog()
            if on.size:
                bus.torque(True, on)
            return True
        except (BusError, PortLost):
            time.sleep(0.1)
    return False


def short_of_neutral(rig: Rig, last: np.ndarray) -> str:
    """An error line when the ramp's last goals are not neutral (it ran out of time: its
    steps had too little of each frame), naming the channel furthest off; else ""."""
    off = np.abs(np.asarray(last, dtype=float) - rig.neutral)
    if np.all(off < HALF_UNIT):  # the wire carries whole units: this is neutral there
        return ""
    j = int(np.argmax(off / (rig.upper - rig.lower)))
    c = rig.channels[j]
    return (f"the ramp to neutral ran out of time: {c.name} stopped {off[j]:.0f} {c.units} "
            "short of it")


def at_neutral(bus: Bus, rig: Rig, last: np.ndarray) -> tuple[bool, str]:
    """How a ramp to neutral ended, its last goals ``last``: (neutral reached and read
    back there, "") or (False, the error line that says why not)."""
    short = short_of_neutral(rig, last)
    if short:
        return False, short
    if not neutral_confirmed(bus, rig):
        return False, "the return to neutral was not confirmed by a read-back"
    return True, ""


def rest_at_neutral(bus: Bus, rig: Rig, rate: float, previous: np.ndarray | None = None,
                    one_at_a_time: bool = False) -> np.ndarray:
    """Ramp from ``previous`` (the last goals sent; None: read where the servos are) to
    neutral, slew-limited, at ``rate`` (and ``one_at_a_time``: see :func:`ramp_to_neutral`);
    torque stays as it is. Returns the last goals sent."""
    if previous is None:
        pos = bus.read_positions()
        previous = np.where(np.isfinite(pos), pos, rig.neutral)
    return ramp_to_neutral(bus, rig, np.clip(previous, bus.lower, bus.upper), rate,
                           one_at_a_time=one_at_a_time)
