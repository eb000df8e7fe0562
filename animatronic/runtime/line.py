"""``play_line``: the one place a line is played on a mouth — its audio on an output, its
servo targets streamed on that output's clock, the run measured — used by ``say``,
``play``, ``live`` and every input that ends in "say this on the mouth".

The streamer owns the bus from its own I/O thread; the calling thread waits on the stop
event (so a signal handler in the main thread is served at once) and silences the audio
when the line is stopped. The bus is the caller's: opened before, closed after, so a show
or a live session keeps one bus over many lines.

``play_figures`` is the same for several buses (the figures of a show): one audio output,
one :class:`Streamer` per bus on its own I/O thread, all on that output's clock; the sound
starts once every bus has reached its first pose.
"""

from __future__ import annotations

import gc
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from calib import Rig, ServoTrack
from lipmodel import Phoneme

from ..backends import Bus, physical_trace, recorded_trace
from ..errors import EXIT_FAULT, EXIT_OK, EXIT_SIGINT, EXIT_SIGTERM
from .audio import AudioOutput, open_audio
from .clock import AudioClock
from .report import build_report
from .stream import Held, RunLog, Stopped, StreamConfig, Streamer

#: How long the in-process simulator's 1 kHz recording is given to cover the last frames.
SIM_RECORD_TAIL_S = 0.05
#: How often the waiting thread looks at the stop event while the line plays [s] (the end
#: of the line wakes it at once).
WAIT_POLL_S = 0.02
#: The end of a line that is not a fault.
END_OF_LINE = "end of line"
#: How long the buses of a show of several figures may take to reach their first poses
#: before the sound starts (beyond each streamer's own pre-roll bound) [s].
START_WAIT_S = 10.0


@dataclass
class LineResult:
    """One played line: the sync report (JSON-ready), the run log, the exit code it alone
    would give (0, or :data:`~animatronic.errors.EXIT_FAULT`), and when its sound began.
    A part the next one goes on from makes its report when it is first read (after the
    text), not while the next part's first frame is due."""

    _report: dict[str, Any] | Callable[[], dict[str, Any]]
    log: RunLog
    code: int
    audio_start: float
    audio_started: bool
    played_s: float

    @property
    def report(self) -> dict[str, Any]:
        if callable(self._report):
            self._report = self._report()
        return self._report


def exit_code(log: RunLog | None, caught: Sequence[int] = ()) -> int:
    """The exit code of a run: a signal caught (130 / 143) wins, then a fault (the line
    ended early or an error was logged), else 0."""
    if caught:
        return EXIT_SIGINT if caught[0] == signal.SIGINT else EXIT_SIGTERM
    if log is not None and (log.errors or log.end_reason != END_OF_LINE):
        return EXIT_FAULT
    return EXIT_OK


def play_line(bus: Bus, rig: Rig, servo: ServoTrack, samples: np.ndarray, sample_rate: int,
              *, audio: str = "default", config: StreamConfig | None = None,
              stop: threading.Event | None = None, end: str = "release",
              duration: float | None = None, report_duration: float | None = None,
              phonemes: Sequence[Phoneme] = (), text: str = "",
              wav: str | Path | None = None, stop_reason: str | None = None,
              say: Callable[[str], None] | None = None,
              held: Held | tuple[np.ndarray, float] | None = None,
              output: AudioOutput | None = None, offset: float = 0.0) -> LineResult:
    """Play ``samples`` on the output ``audio`` (``none | default | DEVICE``) and stream
    ``servo`` on its clock over ``bus`` (connected here if it is not), then measure.

    ``end``: ``release`` (neutral, torque off), ``rest`` (neutral, torque on) or ``hold``
    (the last pose, for a clause the next one continues) — see :meth:`Streamer.run`.
    ``duration``: how much audio the line lasts (default: all of ``samples``);
    ``report_duration``: the part of it the report counts as said (default ``duration``).
    ``stop``: set from anywhere to end the line early, safely (``stop_reason`` names it in
    the log). ``wav``: also write what was played. ``held``: where the previous clause
    ended holding (:class:`Held`: goals, monotonic time, its log; or a plain (goals, time)),
    to go on from on its frame clock and with its fit to the bus.

    ``output``: an audio output that is the caller's (a text said clause by clause is one
    continuous sound): ``samples`` must already be fed to it, starting at ``offset`` s of
    its audio; it is started if it is not playing, and stopped only if the line ends early.
    The servo track, the report and ``played_s`` are then on that output's audio time.
    Faults of the hardware do not raise: they end the line at neutral and are in the
    result's log and code.
    """
    say = say or (lambda line: print(line, file=sys.stderr))
    config = config or StreamConfig()
    stop = stop or threading.Event()
    duration = samples.size / sample_rate if duration is None else duration
    out = output if output is not None else open_audio(audio, sample_rate, wav_out=wav, say=say)
    if output is None:
        def start_audio() -> None:
            out.play(samples)
    else:
        def start_audio() -> None:
            if not out.playing:
                out.start()
        if offset:  # on the output's audio time
            servo = servo.retimed(servo.times + offset)
            phonemes = [p._replace(start=p.start + offset, end=p.end + offset)
                        for p in phonemes]
    # What the process holds so far is left out of the collector's scans while the line
    # plays: a full collection of a big heap stops every thread for tens of ms — the sound
    # card's callback misses its deadline (an audible gap) and the stream stalls.
    gc.freeze()
    try:
        streamer = Streamer(bus, rig, servo, out.clock, config, stop=stop, say=say)
        if stop_reason is not None:
            streamer.stop_reason = stop_reason
        streamer.held = None if held is None else Held(*held)
        holder: dict[str, Any] = {}
        done = threading.Event()
        began = time.monotonic()

        def io_thread() -> None:
            try:
                holder["log"] = streamer.run(start_audio, offset + duration, end=end)
            except BaseException as e:  # surfaced in the waiting thread below
                holder["error"] = e
            finally:
                done.set()

        th = threading.Thread(target=io_thread, name="servo-io", daemon=True)
        th.start()
        while not done.wait(WAIT_POLL_S):
            if stop.is_set():
                out.stop()  # silence now; the streamer ramps the mouth to neutral
                th.join()
        th.join()
        if "error" in holder:
            out.stop()
            raise holder["error"]
        log: RunLog = holder["log"]
        if output is None or stop.is_set() or log.end_reason != END_OF_LINE:
            out.stop()
        held_on = end == "hold" and log.end_reason == END_OF_LINE  # the next part is due
        ended = time.monotonic()
        rec = getattr(bus.sim, "recorder", None)  # (kept: the bus may close before a report)
        ids, wire = bus.ids, bus.WIRE_PER_UNIT
        args = {"log": log, "rig": rig, "servo_track": streamer.track,
                "audio_start": out.start_monotonic,
                "audio_duration": duration if report_duration is None else report_duration,
                "rate": config.rate, "phonemes": phonemes, "audio_name": out.name,
                "text": text, "open_loop": bus.OPEN_LOOP,
                "readback_is_motion": not bus.OPEN_LOOP}

        def report(until: float | None = None) -> dict:
            physical = (None if rec is None
                        else recorded_trace(rec, ids, wire, since=began, until=until))
            return build_report(**args, physical=physical,
                                physical_source="hw_sim physical position (1 kHz)"
                                if physical is not None else "")

        if held_on:
            # the next part is due: its report, and the simulator's trace up to now, are
            # made when first read (after the text), not in the way of its first frame
            made: dict[str, Any] | Callable[[], dict[str, Any]] = partial(report, ended)
        else:
            if rec is not None:
                time.sleep(SIM_RECORD_TAIL_S)
            made = report()
        return LineResult(made, log, exit_code(log), out.start_monotonic,
                          out.clock.started,
                          min(duration, max(0.0, out.clock.now() - offset)))
    finally:
        gc.unfreeze()
        if output is None:
            out.close()


@dataclass
class Part:
    """One bus of a show of several figures: who it is, the bus (the caller's, connected
    here if it is not), its rig and servo track, and the phonemes its figure says (at
    audio times) for its report."""

    name: str
    bus: Bus
    rig: Rig
    servo: ServoTrack
    phonemes: Sequence[Phoneme] = ()
    text: str = ""


@dataclass
class FiguresResult:
    """Every part's :class:`LineResult` (by name, in the order given) and the exit code
    of the whole (0, or :data:`~animatronic.errors.EXIT_FAULT` when any part faulted)."""

    lines: dict[str, LineResult]
    code: int
    audio_start: float
    audio_started: bool


def play_figures(parts: Sequence[Part], samples: np.ndarray, sample_rate: int, *,
                 audio: str = "default", output: AudioOutput | None = None,
                 config: StreamConfig | None = None, stop: threading.Event | None = None,
                 end: str = "release", duration: float | None = None,
                 report_duration: float | None = None, wav: str | Path | None = None,
                 on_start: Callable[[AudioClock], None] | None = None,
                 say: Callable[[str], None] | None = None) -> FiguresResult:
    """:func:`play_line` for several buses on one clock: ``samples`` on the output
    ``audio`` (or the already open ``output``, closed here), each part's servo track
    streamed over its bus from its own I/O thread. The sound starts when every bus has
    reached its first pose (``on_start(clock)`` is called then); a part that faults ends
    the show for all, each at neutral. Faults of the hardware do not raise."""
    if not parts:
        raise ValueError("play_figures needs at least one part")
    say = say or (lambda line: print(line, file=sys.stderr))
    config = config or StreamConfig()
    stop = stop or threading.Event()
    duration = samples.size / sample_rate if duration is None else duration
    out = output if output is not None else open_audio(audio, sample_rate, wav_out=wav,
                                                       say=say)
    try:
        streamers = [Streamer(p.bus, p.rig, p.servo, out.clock, config, stop=stop, say=say)
                     for p in parts]

        def begin() -> None:  # run by the last I/O thread to reach its first pose
            out.play(samples)
            if on_start is not None:
                on_start(out.clock)

        barrier = threading.Barrier(len(parts), action=begin)

        def start_audio() -> None:
            try:
                barrier.wait(config.preroll_s + START_WAIT_S)
            except threading.BrokenBarrierError:
                raise Stopped("another figure's bus did not reach its first pose") from None

        logs: dict[int, RunLog] = {}
        errors: list[BaseException] = []

        def io_thread(k: int) -> None:
            try:
                log = streamers[k].run(start_audio, duration, end=end)
                logs[k] = log
                if exit_code(log) and not stop.is_set():  # one figure down: the show ends
                    for j, other in enumerate(streamers):
                        if j != k:
                            other.stop_reason = (f"stopped: figure {parts[k].name} ended "
                                                 f"early ({log.end_reason})")
                    stop.set()
            except BaseException as e:  # surfaced in the waiting thread below
                errors.append(e)
                stop.set()
            finally:
                barrier.abort()  # a part that never reached the barrier frees the others

        threads = [threading.Thread(target=io_thread, args=(k,), name=f"servo-io-{p.name}",
                                    daemon=True) for k, p in enumerate(parts)]
        for th in threads:
            th.start()
        while any(th.is_alive() for th in threads):
            if stop.wait(WAIT_POLL_S):
                out.stop()  # silence now; each streamer ramps its mouth to neutral
                for th in threads:
                    th.join()
        out.stop()
        if errors:
            raise errors[0]
        if any(p.bus.sim is not None for p in parts) and end != "hold":
            time.sleep(SIM_RECORD_TAIL_S)
        lines: dict[str, LineResult] = {}
        for k, p in enumerate(parts):
            physical = physical_trace(p.bus) if p.bus.sim is not None else None
            report = build_report(
                log=logs[k], rig=p.rig, servo_track=streamers[k].track,
                audio_start=out.start_monotonic,
                audio_duration=duration if report_duration is None else report_duration,
                rate=config.rate, phonemes=p.phonemes, physical=physical,
                physical_source="hw_sim physical position (1 kHz)" if physical is not None
                else "", audio_name=out.name, text=p.text)
            report["figure"] = p.name
            lines[p.name] = LineResult(report, logs[k], exit_code(logs[k]),
                                       out.start_monotonic, out.clock.started,
                                       min(duration, max(0.0, out.clock.now())))
        code = max((r.code for r in lines.values()), default=EXIT_OK)
        return FiguresResult(lines, code, out.start_monotonic, out.clock.started)
    finally:
        out.close()
