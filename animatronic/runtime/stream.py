"""The streamer: servo targets on the audio clock, one frame per deadline, one I/O thread.

Each frame: read the audio clock, look ahead by each channel's latency, sample the
``ServoTrack``, clamp with ``calib.safety.clamp_step`` over the time actually elapsed
since the last goal reached the servos, and send the frame in one packet. A frame whose
deadline passed while the loop was busy is dropped, never caught up. Telemetry (present
position every frame, hardware errors every few) runs when it fits before the next
deadline. Every exit ramps to neutral and releases torque (:mod:`animatronic.safety`).

When a goal reached the servos is known only from a reply: a write returns once the
bytes are in the kernel's buffer, and a loaded machine can hold them there (a pty's
buffer is flushed by a kernel worker that busy processes delay) and then deliver two
goals together. So the clamp counts from the reply of a read made after the last goal
(it cannot have left later), and a goal that moves is sent only after such a proof:
when no read-back followed the last goal, one is made first.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from calib import Rig, ServoTrack, clamp_step, slowed
from lipmodel.errors import InputError

from ..backends import Bus
from ..errors import BusError, PortLost
from .clock import AudioClock, MonotonicClock
from .frames import FrameQueue
from .safety import (
    HOLD_AFTER_FRAMES,
    RELEASE_AFTER_S,
    Clamp,
    Watchdog,
    at_neutral,
    ramp_to_neutral,
    release_torque,
)

#: Read-backs in a row a servo may miss before it counts as unplugged — and for at least
#: this long [s]: reads come every frame now, and a burst of damaged replies on a noisy bus
#: is not a missing servo (3 reads at the old ~17 Hz were ≈ 0.18 s).
SILENT_ROUNDS = 3
SILENT_S = 0.15
#: Steps smaller than this [servo units] leave the wire's whole units (nearly) alone.
STILL_STEP = 0.5
#: A live input that holds still is read back every this many frames (it moves: every
#: frame, since each moving goal waits for a read's reply).
IDLE_TELEMETRY_EVERY = 5
#: Reads of where the servos are before a line starts (a lost read-back is not a fault).
START_READS = 5
#: The line is re-planned at the speed the bus can prove: the part of a frame left after
#: the read-back that proves the last goal (this many times its median of the last
#: READ_COSTS reads, plus the goal's write); below SLOW_NOTE the user is told.
PROOF_MARGIN = 1.25
READ_COSTS = 8
#: ... only when that is below this: above, the full-speed plan loses a step's tick here
#: and there to the clamp and the next frame catches up, while a plan even a few percent
#: slower leaves a fast bilabial's closure short (at 0.93 the jaw stopped 2.1 ticks above
#: closed on a /b/); below, the clamp holds back frame after frame and the motion lags
#: (at 0.74: offset p99 15.7 ms against 8.8 ms planned at that speed)
REPLAN_BELOW = 0.75
#: A read that takes more than this share of a frame is not forced between two frames.
FITS_FRAME = 0.8
#: When the proof leaves less than this of the slew limits (the read is more than half of
#: each frame), goals move every N-th frame instead: the fewest frames (at most
#: MAX_GOAL_EVERY) that leave this much; more than that and the line "hardly moves".
MOVE_EVERY_BELOW = 0.5
MAX_GOAL_EVERY = 4
#: ... but first, where a read of one servo costs less than this share of a read of all
#: (a bus that asks each servo in turn), each read-back asks one servo, in turn: any reply
#: after a goal proves it left (one port carries them in order).
ONE_SERVO_GAIN = 0.7
#: Reads the fit to the bus is decided on — of every servo, and of one: a decision for the
#: whole line, so the median of a few, not one or two a busy host slowed.
FIT_READS = 5
#: How fast the aim (clock read → goal on its way) follows each frame's own (1 = at once).
AIM_GAIN = 0.2
SLOW_NOTE = 0.7
#: Frame rates the streamer runs at [Hz]: below 1 a mouth cannot follow speech; above 1000
#: the sleep between frames is shorter than the OS timer's slack.
MIN_RATE, MAX_RATE = 1.0, 1000.0
#: How long a vanished port may take to come back [s] (a USB adapter unplugged and put
#: back re-enumerates in 1–2 s), unless a StreamConfig says otherwise.
RECONNECT_S = 3.0


@dataclass
class StreamConfig:
    """rate: frames/s; telemetry_hz: read-back slots per second (one group read each;
    sets ``telemetry_every``, a slot every N frames, unless None); errors_every: every N-th
    slot reads the hardware-error status instead of the present positions; reconnect_s:
    how long a vanished port may take to come back; max_dt_frames: the clamp's elapsed
    time is capped at this many periods, so after a stall the mouth ramps back instead
    of jumping."""

    rate: float = 100.0
    telemetry_every: int = 1
    errors_every: int = 10
    telemetry_hz: float | None = 100.0
    reconnect_s: float = field(default_factory=lambda: RECONNECT_S)
    max_dt_frames: float = 3.0
    preroll_s: float = 2.0
    audio_stall_s: float = 0.5
    #: Frame-locked (shows): frame k carries the track at audio time k/rate exactly and
    #: none is dropped, so the same track puts the same goals on the wire every run.
    locked: bool = False
    #: Followed (a show chasing timecode): frame k of the same grid is sent when the
    #: clock's position reaches k/rate; a jump of the position (a locate) is a move to the
    #: frame there at the slew limit, never one step; a clock standing still holds the pose.
    follow: bool = False

    def __post_init__(self) -> None:
        if not MIN_RATE <= self.rate <= MAX_RATE:
            raise InputError(f"frame rate must be {MIN_RATE:g} … {MAX_RATE:g} Hz, got "
                             f"{self.rate:g}", field="rate")
        if self.telemetry_hz is not None:
            if not self.telemetry_hz > 0:
                raise InputError(f"telemetry rate must be positive, got "
                                 f"{self.telemetry_hz:g}", field="telemetry_hz")
            self.telemetry_every = max(1, round(self.rate / self.telemetry_hz))
        if self.telemetry_every < 1 or self.errors_every < 1:
            raise InputError("telemetry intervals must be at least 1 frame",
                             field="telemetry_every")


@dataclass
class RunLog:
    """What happened, for the summary and the sync report (monotonic times)."""

    channels: tuple[str, ...] = ()
    lead_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    frame_t: list[float] = field(default_factory=list)       # when each frame was sent
    frame_late: list[float] = field(default_factory=list)    # send time − deadline [s]
    frame_audio: list[float] = field(default_factory=list)   # audio clock at the frame
    frame_goals: list[np.ndarray] = field(default_factory=list)
    frames_dropped: int = 0
    clamps: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    telemetry_t: list[float] = field(default_factory=list)
    telemetry_pos: list[np.ndarray] = field(default_factory=list)
    telemetry_misses: int = 0
    errors: list[str] = field(default_factory=list)
    events: list[tuple[float, str]] = field(default_factory=list)
    reconnects: int = 0
    stalls: list[tuple[float, float]] = field(default_factory=list)
    end_reason: str = ""
    #: the fraction of the slew limits the line was planned at for this bus (1: all)
    speed: float = 1.0
    #: a goal every this many frames of the asked rate (2: the bus's read-backs take most
    #: of each frame, and half the rate keeps more of the slew limits)
    goal_every: int = 1
    #: each read-back asked one servo, in turn (a bus whose read of all is most of a frame)
    read_one: bool = False
    #: (dead time of a read-back of every servo, of one servo or None) the fit to the bus
    #: was decided on [s] (None: no fit; a part going on from this one keeps it)
    fit: tuple[float, float | None] | None = None
    neutral_reached: bool = False
    torque_released: bool = False

    def event(self, text: str) -> None:
        self.events.append((time.monotonic(), text))

    def error(self, text: str) -> None:
        self.errors.append(text)
        self.event(text)

    @property
    def frames_sent(self) -> int:
        return len(self.frame_t)


class Held(NamedTuple):
    """Where a part that goes on from the one before starts: the goals the servos are
    heading for, when they left (monotonic), and that part's log (its fit to the bus)."""

    goals: np.ndarray
    t: float
    log: RunLog | None = None


class Stopped(Exception):
    """Internal: the run must end now (signal, fault policy, stall); reason in args[0]."""


class Streamer:
    """Drives ``bus`` with ``servo_track`` on ``clock``; all bus I/O from the thread that
    calls :meth:`run` (one thread owns the port).

    clamp: the last-moment clamp, ``calib.safety.clamp_step`` (a test may wrap it).
    stop: set from anywhere (signal handler) to end the line early, safely.
    servo_track and clock are None for :meth:`run_frames` (a live input brings both).
    """

    def __init__(self, bus: Bus, rig: Rig, servo_track: ServoTrack | None,
                 clock: AudioClock | None, config: StreamConfig | None = None, *,
                 stop: threading.Event | None = None,
                 say: Callable[[str], None] | None = None,
                 clamp: Clamp = clamp_step) -> None:
        # a live input (run_frames) has no track and no output clock: neutral, monotonic
        clock = clock or MonotonicClock()
        if servo_track is None:
            servo_track = ServoTrack(np.zeros(1), rig.neutral[None, :], rig.names)
        self.bus, self.rig, self.clock, self.clamp = bus, rig, clock, clamp
        self.cfg = config or StreamConfig()
        self.stop = stop or threading.Event()
        self.say = say or (lambda _line: None)
        if tuple(servo_track.channels) != bus.names:
            raise InputError(f"servo track channels {tuple(servo_track.channels)} do not "
                             f"match the rig's {bus.names}", field="channels")
        self.track = servo_track
        self.lead = rig.latency_s
        if self.cfg.rate > bus.max_rate():
            raise InputError(f"{self.cfg.rate:g} Hz is more than the bus carries: "
                             f"{bus.rate_note()}; at most {bus.max_rate():.0f} Hz",
                             field="rate")
        self.period = 1.0 / self.cfg.rate
        #: sampled at audio time a: what each channel is sent then, to arrive on time
        self.ahead = servo_track.shifted(self.lead)
        self.log = RunLog(channels=bus.names, lead_s=self.lead.copy(),
                          clamps=np.zeros(len(bus.names), dtype=int))
        self.prev = rig.neutral.copy()
        #: when the last goal sent reached the servos at the latest (a reply after it)
        self.prev_t = time.monotonic()
        self._unproven = False  # a goal has left that no reply has followed yet
        self._moved = False  # the last goal sent moved (by STILL_STEP or more)
        self.idle_relax_s = rig.safety.idle_relax_s
        self.policy = rig.safety.on_hardware_error
        self._tel_cost = 0.002  # running estimate of one read-back [s]
        self._read_costs: list[float] = []  # the last few good read-backs [s]
        self._turn = 0
        self._one_hot = np.eye(len(bus.names), dtype=bool)  # row k: servo k alone
        self._write_cost = 0.0  # the last goal write [s]
        self._tel_count = 0
        self._silent = np.zeros(len(bus.names), dtype=int)
        self._silent_since = np.zeros(len(bus.names))  # when each silence began
        self._relaxed = False
        self._started = False
        self._still_since = time.monotonic()
        #: end reason when ``stop`` is set (a caller may name its own, e.g. "interrupted")
        self.stop_reason = "stopped by signal"
        #: where a previous clause left the mouth holding (goals, when they left, its log):
        #: this line goes on from there at once (None: from where the servos are read to be)
        self.held: Held | None = None
        self._hold_end = False  # (run's end is "hold": the next part takes the next frame)
        self._fit_kept = False  # (the fit is the held part's before)
        #: how long after the audio clock is read a frame's goal leaves [s] (smoothed)
        self._aim = 0.0
        hold = HOLD_AFTER_FRAMES * self.period
        self.watchdog = Watchdog(hold, RELEASE_AFTER_S, self._watchdog_release,
                                 period=max(0.01, 0.5 * hold))  # not a wake-up per frame

    # -- the whole line ----------------------------------------------------
    def run(self, start_audio: Callable[[], None], duration: float,
            end: str = "release") -> RunLog:
        """Pre-roll to the first pose, start the audio, stream until ``duration`` of audio
        has played (or stop/fault), then ramp to neutral and release torque. Never raises
        for a fault of the hardware: the reason is in ``log.end_reason``/``log.errors``.

        ``end`` (for a caller that keeps the bus between lines): ``release`` (default),
        ``rest`` (neutral, torque stays on; a stop request ends the same way) or ``hold``
        (stay at the last pose when the line ends, for a line the next clause continues).
        A fault always ends at neutral with torque released."""
        def body() -> None:
            if self.held is None:  # (going on from a held clause: the audio is playing)
                self._move_to(self.track.values[0], self.cfg.preroll_s)
            if self.stop.is_set():
                raise Stopped("stopped before the line started")
            self._fit_to_bus()
            start_audio()
            self.log.event("audio started")
            self._stream(duration)

        self._hold_end = end == "hold"
        return self._run(body, end)

    def _fit_to_bus(self) -> None:
        """Re-plan the line at the speed the bus can prove (:func:`calib.slowed`): a step
        counts from the reply of the read after the last goal, so the round trip is time
        of every frame no step may use. Where a read of every servo is most of a frame,
        each read-back asks one servo, in turn, if that is much quicker; where the read is
        still most of a frame, goals move every N-th frame. Said when it costs much. Not
        for shows (frame-locked or chasing timecode), whose goals are their own frames."""
        if not self.bus.TELEMETRY or self.cfg.locked or self.cfg.follow:
            return
        def dead_of(read: float) -> float:  # what no step may use of a goal's time [s]
            return PROOF_MARGIN * read + self._write_cost

        base = self.period
        most = (1.0 - MOVE_EVERY_BELOW) * base  # a read longer than this is most of a frame
        # a part that goes on from a held one keeps its fit: the same bus, measured
        # moments ago — no reads in the way of its first frame (its audio is playing),
        # and no change of pace mid-text on a read a busy host slowed
        prior = self.held.log.fit if self.held is not None and self.held.log else None
        if prior is None:
            if not self._read_costs:
                return
            reads = FIT_READS if self.held is None else 2
            for _ in range(reads - len(self._read_costs)):  # (each proves the last goal)
                if not self._read_back():
                    break
            dead_all, dead_one = dead_of(float(np.median(self._read_costs))), None
            if dead_all > most and self.bus.enabled.sum() > 1:
                one = self._one_read_cost(reads)
                dead_one = None if one is None else dead_of(one)
        else:
            dead_all, dead_one = prior
            self._fit_kept = True  # (the user was told of it at the first part)
        self.log.fit = (dead_all, dead_one)
        dead = dead_all
        if (dead > most and self.bus.enabled.sum() > 1 and dead_one is not None
                and dead_one < ONE_SERVO_GAIN * dead):
            # a read of every servo is most of a frame, a read of one much less (a bus that
            # asks each servo in turn): each read-back asks one servo, in turn
            self.log.read_one = True
            dead = dead_one
            self.log.event("each read-back asks one servo, in turn")
        # the read is most of each frame: a goal every N-th frame keeps more of its time for
        # the step than a goal every frame keeps of its own (a 5 ms frame with a 3 ms read:
        # 70 % of the slew limits at half the rate, against 40 %)
        every = 1
        if dead > most:
            every = min(MAX_GOAL_EVERY, math.ceil(dead / most))
        if dead >= FITS_FRAME * every * base:
            # a read takes (nearly) all of the frames a goal may wait: no speed is
            # provable; the plan stays, the clamp does what it can, and the user is told
            self._say_slow(dead, "hardly moves: each goal waits for a read-back")
            return
        what = ""
        if every > 1:
            # A servo that follows its goals at the slew limit reaches each one a goal
            # interval after it left: the rig's latency (measured at the asked rate) holds
            # one frame of that, so the goals lead by the other frames
            self.log.goal_every = every
            self.lead = self.lead + (every - 1) * base
            self.log.lead_s = self.lead.copy()
            self.ahead = self.track.shifted(self.lead)
            self.period = every * base
            nth = {2: "2nd", 3: "3rd"}.get(every, f"{every}th")
            what = (f"moves every {nth} frame ({self.cfg.rate / every:.3g} Hz, not "
                    f"{self.cfg.rate:g}), at ")
        speed = 1.0 - dead / self.period
        if speed >= REPLAN_BELOW:
            if what:  # a quick enough bus at the lower rate
                self._say_slow(dead, f"{what}the full slew limits", base)
            return  # a quick bus: the clamp trims the odd step by a tick at most
        self.log.speed = speed
        track = slowed(self.rig, self.track, speed)
        if track is not self.track:
            self.track, self.ahead = track, track.shifted(self.lead)
        if speed < SLOW_NOTE or what:
            self._say_slow(dead, f"{what or 'moves at '}{100 * speed:.0f} % of the slew "
                           "limits", base)

    def _one_read_cost(self, reads: int) -> float | None:
        """What a read-back of one servo (the first enabled) costs [s]: the median of
        ``reads`` (each proves the last goal, as any reply after it does); None if none
        answered."""
        k = int(np.flatnonzero(self.bus.enabled)[0])
        costs = []
        for _ in range(reads):
            t0 = time.monotonic()
            tel = self.bus.read_status(errors=False, only=k)
            t1 = time.monotonic()
            if tel.ok:
                costs.append(t1 - t0)
                self._proven_at(t1)
        return float(np.median(costs)) if costs else None

    def _say_slow(self, dead: float, what: str, period: float | None = None) -> None:
        period = self.period if period is None else period
        each = " (one servo each, in turn)" if self.log.read_one else ""
        note = (f"read-backs{each} take {1000 * dead:.1f} ms of each {1000 * period:g} ms "
                f"frame: the line {what} (a lower frame rate, or a USB adapter's latency "
                "timer at 1 ms, gives more)")
        self.log.event(note)
        if not self._fit_kept:
            self.say(note)

    def run_frames(self, frames: FrameQueue, end: str = "release") -> RunLog:
        """Stream frames as a live input makes them (a microphone's): pre-roll to neutral,
        then send each frame of ``frames`` at its due time — the input's clock, not a
        timer — through the same clamp, telemetry and safety as a line, until ``frames``
        closes (``end_reason`` "end of input") or stop/fault; then as :meth:`run`."""
        def body() -> None:
            self._move_to(self.rig.neutral, self.cfg.preroll_s)
            self.log.event("live input")
            self._stream_frames(frames)

        return self._run(body, end, done="end of input")

    def _run(self, body: Callable[[], None], end: str, done: str = "end of line"
             ) -> RunLog:
        if end not in ("release", "rest", "hold"):
            raise ValueError(f"end must be release, rest or hold, got {end!r}")
        log = self.log
        self.watchdog.start()
        try:
            self._start()
            body()
            log.end_reason = log.end_reason or done
        except Stopped as e:
            log.end_reason = str(e)
        except PortLost as e:
            log.error(str(e))
            log.end_reason = "port lost"
        except BusError as e:
            log.error(str(e))
            log.end_reason = "bus error"
        finally:
            calm = log.end_reason in (done, self.stop_reason)
            if not (end == "hold" and log.end_reason == done):
                self._finish(release=end == "release" or not calm,
                             lost=log.end_reason == "port lost")
            self.watchdog.stop()
            log.stalls = sorted(log.stalls + self.watchdog.stalls)
            self._notes()
        return log

    # -- phases ---------------------------------------------------------------
    def _start(self) -> None:
        if not self.bus.is_open:
            self.bus.connect()
        self._notes()
        self.bus.arm_watchdog()  # the servos stop by themselves if the host falls silent
        off = np.flatnonzero(self.bus.enabled & ~self.bus.torque_on)
        if off.size:  # (a clause going on from the last has torque on already)
            self.bus.torque(True, off)
        t0 = time.monotonic()
        pos = self.bus.read_positions()
        if np.isfinite(pos[self.bus.enabled]).all():  # a whole read: what one costs
            self._read_costs.append(time.monotonic() - t0)
        for _ in range(START_READS - 1):  # a read-back lost on a noisy bus is read again
            unknown = ~np.isfinite(pos) & self.bus.enabled
            if not unknown.any() or self.bus.OPEN_LOOP or self.stop.is_set():
                break
            pos = np.where(unknown, self.bus.read_positions(), pos)
        unknown = ~np.isfinite(pos) & self.bus.enabled
        if unknown.any() and not self.bus.OPEN_LOOP:
            raise BusError("cannot read the present position of "
                           + ", ".join(np.asarray(self.bus.names)[unknown]))
        # A hobby servo that has had no pulse yet has no known position: it starts at
        # neutral (it jumps there at power-on anyway), as a Maestro's first pulse does.
        self.prev = np.where(np.isfinite(pos), pos, self.rig.neutral)
        self.prev = np.clip(self.prev, self.bus.lower, self.bus.upper)
        if self.held is not None:  # the goals the servos are heading for, and their time
            self.prev = np.clip(np.asarray(self.held.goals, float), self.bus.lower,
                                self.bus.upper)
            self.prev_t = float(self.held.t)
            self._unproven = True  # a reply must follow before the next step counts
        else:
            # the first goal is where the mouth is: the first move is then judged (by the
            # servos, and by anyone watching the wire) over the time since, not as a jump
            self.bus.write_goals(self.prev)
            self.prev_t = time.monotonic()
            self._unproven = False
        self._started = True  # from here on, the last goal sent is where the mouth is

    def _move_to(self, pose: np.ndarray, timeout: float) -> None:
        """Slew-limited move to ``pose`` before the audio starts (bounded by ``timeout``)."""
        t_end = time.monotonic() + timeout
        # going on from a held clause: the first step at once (its time since the last
        # goal already counts); else one frame after the read-back
        deadline = time.monotonic() - (self.period if self.held is not None else 0.0)
        while time.monotonic() < t_end and not self.stop.is_set():
            deadline += self.period
            self._sleep_to(deadline)
            self._send(pose, None)
            if np.allclose(self.prev, pose, atol=1e-6):
                break
        # prove the last goal arrived now, while there is time: proven only when the line's
        # first frame is sent, its step would count from that read's reply, i.e. from
        # almost nothing, and be held back
        self._prove()

    def _stream(self, duration: float) -> None:
        if self.cfg.follow:
            self._stream_follow(duration)
            return
        if self.cfg.locked:
            self._stream_locked(duration)
            return
        cfg, log = self.cfg, self.log
        # going on from a held clause, the audio is already playing: the first frame a
        # period after the last one of that clause (the frame clock runs on; at once if
        # that is past)
        deadline = (time.monotonic() if self.held is None
                    else min(float(self.held.t), time.monotonic()))
        last_audio, audio_moved = -1.0, time.monotonic()
        frame = 0
        while True:
            if self.stop.is_set():
                raise Stopped(self.stop_reason)
            if self.watchdog.released.is_set():
                raise Stopped("stalled: torque released by the watchdog")
            deadline += self.period
            now = time.monotonic()
            if now > deadline + self.period:  # late: drop the frames already missed
                missed = int((now - deadline) / self.period)
                log.frames_dropped += missed
                deadline += missed * self.period
            self._sleep_to(deadline)
            a = self.clock.now()
            if a >= duration:
                break
            t = time.monotonic()
            if a != last_audio:
                last_audio, audio_moved = a, t
            elif t - audio_moved > cfg.audio_stall_s:
                raise Stopped(f"audio clock stalled at {a:.3f} s")
            # aimed at when the goal will leave (after the read that proves the last one,
            # and the write), not when the clock was read: ~1 ms of motion behind the plan
            target = self.ahead.sample(a + self._aim)
            try:
                self._send(target, deadline, audio=a)
                frame += 1
                self._aim += AIM_GAIN * (min(log.frame_t[-1] - t, self.period) - self._aim)
                # (the next frame's target matters only after a goal that held still)
                self._after_send(frame, deadline + self.period, None if self._moved
                                 else self.ahead.sample(a + self.period + self._aim))
            except PortLost as e:
                self._reconnect(e)
                deadline = time.monotonic()
                continue
            if self._hold_end and a + self.period >= duration:
                # the next frame is the next part's: it is made ready meanwhile (a new
                # streamer, its reads) and sends it on this frame clock, not a period late
                break

    def _stream_frames(self, frames: FrameQueue) -> None:
        """Each frame at its due time; one that is already a period late while a newer
        one waits is dropped (counted), never sent after its successor's time."""
        cfg, log = self.cfg, self.log
        last_frame = time.monotonic()
        count = 0
        while True:
            if self.stop.is_set():
                raise Stopped(self.stop_reason)
            if self.watchdog.released.is_set():
                raise Stopped("stalled: torque released by the watchdog")
            item = frames.get(timeout=self.period)
            now = time.monotonic()
            if item is None:
                if frames.closed:
                    return
                if now - last_frame > cfg.audio_stall_s:
                    raise Stopped(f"audio input stalled: no frame for "
                                  f"{now - last_frame:.2f} s")
                self.watchdog.beat()  # the input is quiet, the loop is not stuck
                continue
            while now > item.due + self.period and frames.pending():
                log.frames_dropped += 1
                nxt = frames.get(timeout=0.0)
                if nxt is None:
                    break
                item = nxt
            last_frame = now
            try:
                if self._unproven and self._moves(item.values):
                    # prove the last goal now, before this frame is due: its step then
                    # counts from this read, not from one made at the last moment
                    self._prove()
                self._sleep_to(item.due)
                self._send(item.values, item.due, audio=item.audio)
                count += 1
                # (when it fits: a live input's frames come in bunches, each due at its
                # own time; one that moves unproven is proven before its due time above)
                if self._moved or count % IDLE_TELEMETRY_EVERY == 0:
                    self._telemetry(item.due + self.period)
            except PortLost as e:
                self._reconnect(e)

    def _stream_locked(self, duration: float) -> None:
        """Frame k = the track at audio time k/rate (+ each channel's lead), sent when the
        audio reaches k/rate and never sooner after the previous frame than the slew limit
        allows, so the clamp has nothing to change and the goals are a function of the
        track alone. Nothing is dropped: after a stall the frames follow as fast as their
        steps allow (slow or still stretches catch up at once)."""
        cfg = self.cfg
        kt = np.arange(int(np.ceil(duration * cfg.rate - 1e-9))) / cfg.rate
        frames = self.ahead.sample(kt)
        vmax = self.rig.max_velocity
        k = 0
        while k < kt.size:
            if self.stop.is_set():
                raise Stopped(self.stop_reason)
            if self.watchdog.released.is_set():
                raise Stopped("stalled: torque released by the watchdog")
            step = np.abs(frames[k] - self.prev)[self.bus.enabled] / vmax[self.bus.enabled]
            need = float(step.max(initial=0.0)) * (1.0 + 1e-6) + 1e-6
            deadline = self.clock.to_monotonic(float(kt[k]))
            if step.max(initial=0.0) > 0 and not self._prove():
                continue  # no reply: hold, and try again
            self._sleep_to(max(deadline, self.prev_t + need))
            a = self.clock.now()  # every frame is sent, even once the audio has ended
            if a + 0.5 * self.period < kt[k]:  # the audio is behind its own schedule
                if time.monotonic() - deadline > cfg.audio_stall_s:
                    raise Stopped(f"audio clock stalled at {a:.3f} s")
                time.sleep(0.25 * self.period)
                continue
            late = time.monotonic() - deadline
            if late > cfg.audio_stall_s:  # a show is never played slower than its audio
                raise Stopped(f"stalled: frame {k} would go {late:.2f} s after its time in "
                              "the audio")
            try:
                self._send(frames[k], deadline, audio=a)
            except PortLost as e:
                self._reconnect(e)
                continue
            k += 1
            self._after_send(k, self.clock.to_monotonic(float(k) / cfg.rate))

    def _stream_follow(self, duration: float) -> None:
        """Frame k (the track at k/rate, + each channel's lead, as in the locked mode) is
        sent when the clock's position reaches k/rate, whatever way the position got there:
        the clock may run a little fast or slow, stand still, or jump. Each send goes
        through the clamp, so a jump is a slew-limited move to the frame at the new
        position (sent every period until it is there); standing still, the pose holds."""
        cfg = self.cfg
        n = max(1, int(np.ceil(duration * cfg.rate - 1e-9)))
        frames = self.ahead.sample(np.arange(n) / cfg.rate)
        vmax = self.rig.max_velocity
        sent_k, count = -1, 0
        while True:
            if self.stop.is_set():
                raise Stopped(self.stop_reason)
            if self.watchdog.released.is_set():
                raise Stopped("stalled: torque released by the watchdog")
            now = time.monotonic()
            a = self.clock.now()
            if a >= duration:
                break
            k = min(int(np.floor(a * cfg.rate + 1e-9)), n - 1)
            if k != sent_k or not np.allclose(self.prev, frames[k], atol=1e-9):
                # a frame that comes a little early after a late one waits until its step
                # is within the slew limit (as locked frames do); a jump does not wait: the
                # clamp makes it a move at the slew limit, a frame per period
                en = self.bus.enabled
                step = np.abs(frames[k] - self.prev)[en] / vmax[en]
                wait = self.prev_t + float(step.max(initial=0.0)) * (1 + 1e-6) + 1e-6 \
                    - time.monotonic()
                if 0 < wait <= self.period:
                    time.sleep(wait)
                try:
                    self._send(frames[k], now, audio=a)
                except PortLost as e:
                    self._reconnect(e)
                    continue
                sent_k, count = k, count + 1
                self._after_send(count, time.monotonic() + self.period)
            else:
                self.watchdog.beat()  # holding a pose is not a stall
            # wake when the position reaches the next frame, and at least once a period
            due = self.clock.to_monotonic((k + 1) / cfg.rate)
            self._sleep_to(min(due, time.monotonic() + self.period))

    def _finish(self, release: bool = True, lost: bool = False) -> None:
        """Ramp to neutral and release torque; a port that vanishes meanwhile is given the
        same time to come back as during the line (not again after a "port lost" end)."""
        try:
            self._finish_once(release)
        except PortLost as e:
            if lost or not self._reopen(e):
                self.log.error(f"could not bring the mouth to neutral: {e}")
                return
            try:
                self._finish_once(release)
            except (BusError, PortLost) as e2:
                self.log.error(f"could not bring the mouth to neutral: {e2}")
        except BusError as e:
            self.log.error(f"could not bring the mouth to neutral: {e}")

    def _finish_once(self, release: bool) -> None:
        log = self.log
        if not self.bus.is_open:
            return
        if self._relaxed:
            self.bus.torque(True, np.flatnonzero(self.bus.enabled))
            self._relaxed = False
        if not self._started:
            # never knew where the servos were: a ramp could jump; just let go
            release_torque(self.bus, self.rig, log.error)
            log.torque_released = not self.bus.torque_on[self.bus.enabled].any()
            return
        if not self.watchdog.released.is_set():
            def record(t: float, goals: np.ndarray) -> None:
                log.frame_t.append(t)
                log.frame_late.append(0.0)
                log.frame_audio.append(float("nan"))
                log.frame_goals.append(goals)

            # (at the line's own pace: one servo per read-back, a goal every N-th frame,
            # where the bus's reads took most of a frame)
            self.prev = ramp_to_neutral(self.bus, self.rig, self.prev,
                                        self.cfg.rate / self.log.goal_every,
                                        clamp=self.clamp, on_frame=record,
                                        beat=self.watchdog.beat,
                                        one_at_a_time=self.log.read_one)
            log.neutral_reached, why = at_neutral(self.bus, self.rig, self.prev)
            if why:
                log.error(why)
        if release:
            release_torque(self.bus, self.rig, log.error)
        log.torque_released = not self.bus.torque_on[self.bus.enabled].any()

    # -- one frame ----------------------------------------------------------
    def _send(self, target: np.ndarray, deadline: float | None, audio: float = float("nan")
              ) -> None:
        target = np.where(self.bus.enabled, target, self.prev)
        # a step under half a unit changes what the wire carries (whole units) by at
        # most one: no proof needed for it
        moving = self._moves(target)
        proven = not moving or self._prove()
        now = time.monotonic()
        dt = min(now - self.prev_t, self.cfg.max_dt_frames * self.period) if proven else 0.0
        if not self.log.frame_t:
            # the first goal: no goal has left yet, only the position was read; it moves
            # at most one frame's travel from there
            dt = min(dt, self.period)
        self._idle(target, now)
        sent, clamped = self.clamp(self.rig, self.prev, target, max(dt, 1e-6))
        sent = np.asarray(sent, dtype=float)
        w0 = time.monotonic()
        self.bus.write_goals(sent)
        t = time.monotonic()
        self._write_cost = t - w0
        self.watchdog.beat()
        log = self.log
        log.frame_t.append(t)
        log.frame_late.append(0.0 if deadline is None else now - deadline)
        log.frame_audio.append(audio)
        log.frame_goals.append(sent)
        clamped = np.asarray(clamped, dtype=bool)
        if clamped.any():
            log.clamps += clamped & self.bus.enabled
        # the next step counts from when this goal really left (at the earliest now; a
        # read-back's reply after it moves that on to when it surely had arrived)
        self.prev, self.prev_t = sent, t
        self._unproven = True
        self._moved = moving

    def _after_send(self, count: int, next_deadline: float,
                    upcoming: np.ndarray | None = None) -> None:
        """The read-back after a frame: after every goal that moved and before a frame
        that will (``upcoming``: its target, when known), so the next step is proven before
        its deadline and its slew budget counts from just after this frame, not from a
        read made at the last moment before it; else every ``telemetry_every``-th frame."""
        # (an upcoming target is known only roughly, at the next frame's nominal time: one
        # within half the still step of moving counts as moving)
        if self._moved or (upcoming is not None and self._moves(upcoming, 0.5 * STILL_STEP)):
            # even when it does not fit before the next deadline: that frame needs it, and
            # made inside it the read would delay it and the one after (a frame late by a
            # read leaves too little time for its own read after it), and leave its step
            # no time at all — unless a read takes most of a frame anyway (then reads are
            # made only where they fit, as telemetry)
            self._telemetry(next_deadline, needed=self._tel_cost < FITS_FRAME * self.period)
        elif count % self.cfg.telemetry_every == 0:
            self._telemetry(next_deadline)

    def _moves(self, target: np.ndarray, still: float = STILL_STEP) -> bool:
        """Whether sending ``target`` would move a servo (by ``still`` or more)."""
        step = np.abs(np.asarray(target, dtype=float) - self.prev)[self.bus.enabled]
        return bool(np.any(step >= still))

    def _prove(self) -> bool:
        """Make sure the last goal sent has reached the servos: a read after it whose
        reply has come back (then ``prev_t`` is that reply's time). True when proven. A bus
        that reads nothing back (DMX over UDP: no kernel buffer holds a datagram back) counts
        from the write."""
        if not self._unproven or not self.bus.TELEMETRY:
            return True
        return self._read_back() and not self._unproven

    def _proven_at(self, t: float) -> None:
        self.prev_t = max(self.prev_t, t)
        self._unproven = False

    def _idle(self, target: np.ndarray, now: float) -> None:
        """Relax torque while the mouth has been still for the rig's ``idle_relax_s``."""
        if self.idle_relax_s <= 0:
            return
        still = float(np.max(np.abs(target - self.prev))) <= 0.5  # (np.allclose: 20× slower)
        if not still:
            self._still_since = now
            if self._relaxed:
                self.bus.torque(True, np.flatnonzero(self.bus.enabled))
                pos = self.bus.read_positions()
                self.prev = np.where(np.isfinite(pos), np.clip(pos, self.bus.lower,
                                                               self.bus.upper), self.prev)
                self._relaxed = False
                self.log.event("torque on (motion resumes)")
        elif not self._relaxed and now - self._still_since > self.idle_relax_s:
            release_torque(self.bus, self.rig, self.log.error)
            self._relaxed = True
            self.log.event("torque relaxed (idle)")

    def _telemetry(self, next_deadline: float, needed: bool = False) -> None:
        """A read-back slot, skipped when it would make the next frame late (unless that
        frame ``needed`` it to move)."""
        if not self.bus.TELEMETRY:
            return  # the bus reads nothing back (DMX)
        if not needed and next_deadline - time.monotonic() < 1.2 * self._tel_cost:
            # would delay the next frame: skip this read-back, and trust the estimate a
            # little less each time, so one slow read cannot stop telemetry for good
            self._tel_cost *= 0.9
            return
        self._tel_count += 1
        # one group read per slot, so a slot fits between two frames: every
        # ``errors_every``-th slot reads the hardware-error status, the others positions
        self._read_back(errors=self._tel_count % self.cfg.errors_every == 0)

    def _read_back(self, errors: bool = False) -> bool:
        """One group read (the hardware-error status if ``errors``, else positions): logs
        the positions, proves the last goal arrived, and stops a servo that is silent for
        SILENT_ROUNDS reads or reports a hardware error. True when the read answered."""
        read = self.bus.enabled
        only = None
        if self.log.read_one:  # one servo per read-back, in turn (see _fit_to_bus)
            on = np.flatnonzero(read)
            if on.size:
                only = int(on[self._turn % on.size])
                self._turn += 1
                read = self._one_hot[only]
        t0 = time.monotonic()
        tel = self.bus.read_status(errors=errors, positions=not errors, only=only)
        log = self.log
        if tel.ok:
            # only a good read sets the budget: a failed one (pings for a silent servo,
            # 34 ms each) is the price of finding a fault, and must not stop the search
            t1 = time.monotonic()
            self._tel_cost = 0.8 * self._tel_cost + 0.2 * (t1 - t0)
            self._read_costs = [*self._read_costs[-(READ_COSTS - 1):], t1 - t0]
            self._proven_at(t1)  # its reply came after the goal: that goal has arrived
            if not errors:
                log.telemetry_t.append(tel.t)
                log.telemetry_pos.append(tel.positions)
        else:
            log.telemetry_misses += 1
        # A servo is gone after SILENT_ROUNDS read-backs in a row without an answer (one
        # lost packet on a noisy bus is not a fault); a hardware error counts at once.
        # (counted for the servos this read asked: one, in turn, on a slow bus)
        silent = (tel.errors < 0) & read
        if not silent.any() and not self._silent[read].any() and not (tel.errors > 0).any():
            return tel.ok  # every servo asked answered, none in fault: nothing to count
        now = time.monotonic()
        self._silent_since = np.where(silent & (self._silent == 0), now, self._silent_since)
        self._silent = np.where(read, np.where(silent, self._silent + 1, 0), self._silent)
        gone = (self._silent >= SILENT_ROUNDS) & (now - self._silent_since >= SILENT_S)
        if self.bus.enabled.any() and gone[self.bus.enabled].all():
            # every servo silent at once (a hobby controller answers for all its channels
            # or for none): the bus, not a servo; wait for it as for a lost port
            self._await_answers()
            return tel.ok
        bad = np.flatnonzero(((tel.errors > 0) | gone) & self.bus.enabled)
        for k in bad:
            name = self.bus.names[k]
            code = int(tel.errors[k])
            what = "does not answer" if code < 0 else f"hardware error 0x{code:02X}"
            log.error(f"servo {name} (id {self.bus.ids[k]}) {what}: stopped")
            # a servo that is gone cannot be torqued off; it is out of every frame anyway
            with contextlib.suppress(BusError):
                self.bus.stop_channel(int(k))
        if bad.size and (self.policy != "continue" or not self.bus.enabled.any()):
            raise Stopped(f"servo fault ({self.policy})")
        return tel.ok

    def _reconnect(self, err: PortLost) -> None:
        """The port vanished: try to reopen it until ``reconnect_s``; then resume in step
        with the audio (the clock kept running), or end the line. A port that came back is
        not a fault of the line (it is counted in ``reconnects``)."""
        if not self._reopen(err):
            self.bus.is_open = False
            watchdog = (f"; the hardware's own watchdog stops the servos "
                        f"{self.rig.safety.watchdog_ms / 1000:g} s after the last command"
                        if self.rig.safety.watchdog_ms else "")
            raise PortLost(f"{self.bus.port}: port lost and not back within "
                           f"{self.cfg.reconnect_s:g} s{watchdog}")
        self.say(f"{self.bus.port}: reconnected; resuming in step with the audio")

    def _reopen(self, err: PortLost) -> bool:
        """Reopen a vanished port (ping, configure, watchdog, torque on, read where the
        servos are) until ``reconnect_s`` has passed; True once it is back. A stop does not
        cut this short: bringing the mouth to neutral needs the port (it is bounded)."""
        log = self.log
        log.event(str(err))
        t_end = time.monotonic() + self.cfg.reconnect_s
        while time.monotonic() < t_end:
            self.watchdog.beat()
            try:
                self.bus.reconnect()
                self.bus.arm_watchdog()
                self.bus.torque(True, np.flatnonzero(self.bus.enabled))
                pos = self.bus.read_positions()
            except (BusError, PortLost):
                time.sleep(0.1)
                continue
            self.prev = np.where(np.isfinite(pos), np.clip(pos, self.bus.lower,
                                                           self.bus.upper), self.prev)
            if self.bus.OPEN_LOOP:
                # pulses that stopped start again where they were, not a frame ahead: a
                # hobby servo that lost them stayed about there
                self.bus.write_goals(self.prev)
            self.prev_t = time.monotonic()
            self._unproven = False
            self._relaxed = False
            log.reconnects += 1
            log.event(f"{self.bus.port}: reconnected")
            return True
        return False

    def _await_answers(self) -> None:
        """Nothing on the bus answers: wait up to ``reconnect_s`` for answers, then go on in
        step with the audio (the silence counts as a stall), or end the line (the ramp to
        neutral still goes out: it may be heard)."""
        log = self.log
        t0 = time.monotonic()
        log.event(f"{self.bus.port}: nothing answers on the bus")
        while time.monotonic() - t0 < self.cfg.reconnect_s:
            if self.stop.is_set():
                raise Stopped(self.stop_reason)
            self.watchdog.beat()
            time.sleep(0.05)
            tel = self.bus.read_status(errors=False)
            if tel.ok and (tel.errors[self.bus.enabled] >= 0).all():
                pos = tel.positions
                self.prev = np.where(np.isfinite(pos), np.clip(pos, self.bus.lower,
                                                               self.bus.upper), self.prev)
                self.prev_t = time.monotonic()
                self._unproven = False
                self._silent[:] = 0
                log.stalls.append((t0, time.monotonic() - t0))
                log.event(f"{self.bus.port}: the bus answers again")
                return
        log.error(f"{self.bus.port}: nothing answers on the bus (for "
                  f"{self.cfg.reconnect_s:g} s)")
        raise Stopped("bus does not answer")

    def _notes(self) -> None:
        """Say (once each) what the bus found out, e.g. about its controller's watchdog."""
        while self.bus.notes:
            note = self.bus.notes.pop(0)
            self.log.event(note)
            self.say(note)

    def _watchdog_release(self) -> None:
        """Called from the watchdog thread after a long stall: torque off, under the lock."""
        if self.bus.lock.acquire(timeout=0.5):
            try:
                release_torque(self.bus, self.rig)
            finally:
                self.bus.lock.release()

    def _sleep_to(self, deadline: float) -> None:
        delay = deadline - time.monotonic()
        if delay > 0:
            time.sleep(delay)
