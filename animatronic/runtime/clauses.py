"""Saying a text as it is synthesised: espeak-ng's clauses are gathered into parts, and the
next part is synthesised and planned while the current one plays, so the first sound
comes within moments of the first clause, whatever the length of the text, and no
synthesis or planning ever runs inside a stream. ``say`` and live sessions use it.

The parts are one continuous sound: each is fed to one audio output as soon as it is
ready, and played by :func:`~animatronic.runtime.play_line` on that output's clock with
``end="hold"`` (the next goes on from its last pose). A part is whatever has been
synthesised by :data:`GATHER_S` after the first clause came (at most :data:`PART_S` of
audio): a short text is a single part, planned whole (coarticulation across its
sentences kept); a long one is cut where synthesis stood.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable, Generator, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from calib import Rig, ServoTrack
from lipmodel import Phoneme, speech
from lipmodel.speech import Utterance, Word

from ..backends import Bus
from ..errors import BusError, PortLost
from . import stream
from .audio import AudioOutput
from .line import END_OF_LINE, LineResult
from .report import jitter_stats, offset_stats, plan_off_speech
from .safety import at_neutral, release_torque, reopen, rest_at_neutral
from .stream import Held, RunLog

#: How long the player waits for the next part before giving up [s].
CLAUSE_TIMEOUT_S = 30.0
#: After a part's first clause, clauses that come within this long join it [s], unless
#: the part is full (PART_S) first — for a long text, after ≈ 13 ms of synthesis (≈ 1.3 ms
#: per second of speech) — so only a short text waits this long, to be one part even on a
#: loaded machine.
GATHER_S = 0.25
#: Most audio in one part [s]: planning one holds the interpreter ≈ 1 ms per second of
#: it, which the stream of the part playing feels as jitter.
PART_S = 10.0
#: Parts prepared ahead of the one playing (a bound on memory for a long text).
AHEAD = 4
#: The end of a line whose next part did not come in time.
TIMED_OUT = "synthesis timed out"

#: ``play(utterance, servo_track, stop, held, offset) -> LineResult``: one part, ending
#: held; ``held`` = where the last part left the mouth holding (:class:`Held`; None for
#: the first), ``offset`` = where the part starts in the text's audio [s].
Play = Callable[[Utterance, ServoTrack, threading.Event, "Held | None", float], LineResult]


@dataclass
class Clause:
    """One part ready to play: its sound and phonemes, and the rig's servo targets."""

    utterance: Utterance
    servo: ServoTrack


def join_utterances(parts: list[Utterance]) -> Utterance:
    """Clauses played back to back as one utterance: times and word numbers shifted, the
    pauses where two clauses meet made one."""
    if len(parts) == 1:
        return parts[0]
    phonemes: list[Phoneme] = []
    words: list[Word] = []
    t = 0.0
    for u in parts:
        base = len(words)
        for p in u.phonemes:
            q = p._replace(start=p.start + t, end=p.end + t,
                           word=p.word + base if p.word >= 0 else -1)
            if phonemes and q.symbol == phonemes[-1].symbol == "sil":
                phonemes[-1] = phonemes[-1]._replace(end=q.end)
            else:
                phonemes.append(q)
        words += [w._replace(start=w.start + t, end=w.end + t) for w in u.words]
        t += u.duration
    unknown: dict[str, int] = {}
    for u in parts:
        for k, n in u.unknown.items():
            unknown[k] = unknown.get(k, 0) + n
    return Utterance(np.concatenate([u.audio for u in parts]), parts[0].sample_rate,
                     phonemes, words, " ".join(u.text for u in parts if u.text),
                     language=parts[0].language, unknown=unknown)


class ClauseSource:
    """The parts of ``text`` as they are synthesised and prepared (``prepare(utterance)
    -> ServoTrack``), in a thread of their own. :meth:`first` waits for the first part and
    raises what synthesis raised (an unknown voice, nothing to speak) — call it before any
    servo moves; :meth:`feed_to` sends every part's audio to an output as soon as it is
    ready; :meth:`next` gives the parts in order, None at the end."""

    def __init__(self, text: str, prepare: Callable[[Utterance], ServoTrack], *,
                 voice: str = "en-us", timeout: float = CLAUSE_TIMEOUT_S) -> None:
        self.timeout = float(timeout)
        self.timed_out = False
        self._items: queue.Queue = queue.Queue(maxsize=AHEAD)
        self._closed = threading.Event()
        self._done = False
        self._head: Clause | None = None
        self._lock = threading.Lock()
        self._out: AudioOutput | None = None
        self._unfed: list[np.ndarray] = []
        self._ended = False
        self._thread = threading.Thread(target=self._produce, args=(text, voice, prepare),
                                        name="clauses", daemon=True)
        self._thread.start()

    def _produce(self, text: str, voice: str, prepare: Callable[[Utterance], ServoTrack]
                 ) -> None:
        try:
            for part in _gather(speech.synthesize_stream(text, voice=voice), self._closed):
                if self._closed.is_set():
                    break
                clause = Clause(part, prepare(part))
                with self._lock:
                    if self._out is not None:
                        self._out.feed(part.audio)
                    else:
                        self._unfed.append(part.audio)
                if not self._put(("clause", clause)):
                    break
            else:
                with self._lock:
                    self._ended = True
                    if self._out is not None:
                        self._out.end_of_input()
        except BaseException as e:  # handed to the player's thread, which raises it
            self._put(("error", e))
        finally:
            self._put(("done", None))

    def _put(self, item: tuple[str, Any]) -> bool:
        while not self._closed.is_set():
            try:
                self._items.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def feed_to(self, out: AudioOutput) -> None:
        """Feed ``out`` every part's audio, those ready now and the rest as they come."""
        with self._lock:
            for audio in self._unfed:
                out.feed(audio)
            self._unfed.clear()
            self._out = out
            if self._ended:
                out.end_of_input()

    def first(self) -> Clause:
        """The first part (waiting for it); raises what synthesis raised."""
        if self._head is None:
            self._head = self._take()
            if self._head is None:
                raise TimeoutError(f"no clause within {self.timeout:g} s")
        return self._head

    def next(self) -> Clause | None:
        """The next part, or None at the end of the text (or if none came in time:
        ``timed_out``)."""
        head, self._head = self._head, None
        return head if head is not None else self._take()

    def _take(self) -> Clause | None:
        if self._done:
            return None
        try:
            kind, value = self._items.get(timeout=self.timeout)
        except queue.Empty:
            self.timed_out = self._done = True
            return None
        if kind == "error":
            self._done = True
            raise value
        if kind == "done":
            self._done = True
            return None
        return value

    def close(self) -> None:
        """Stop synthesising (the thread ends at its next clause) and feeding."""
        self._closed.set()
        with self._lock:
            self._out = None


def _gather(clauses: Generator[Utterance, None, None], closed: threading.Event
            ) -> Iterator[Utterance]:
    """Parts of consecutive clauses: each part takes the clauses that come within
    GATHER_S of its first one (at most PART_S of audio). ``closed``: stop synthesising."""
    ahead: queue.Queue = queue.Queue()
    done = object()

    def pull() -> None:  # the only thread that touches the synthesis generator
        try:
            for u in clauses:
                if closed.is_set():
                    break
                ahead.put(u)
        except BaseException as e:  # raised in order, after the clauses before it
            ahead.put(e)
        finally:
            clauses.close()  # stops espeak-ng
            ahead.put(done)

    threading.Thread(target=pull, name="clauses-synth", daemon=True).start()
    pending: list[Utterance] = []
    deadline = 0.0
    while True:
        item = ahead.get() if not pending else _get(ahead, deadline)
        if item is None or item is done or isinstance(item, BaseException) or (
                pending and sum(u.duration for u in pending) + item.duration > PART_S):
            if pending:
                yield join_utterances(pending)
                pending = []
            if item is done:
                return
            if isinstance(item, BaseException):
                raise item
            if item is None:
                continue
        if not pending:
            deadline = time.monotonic() + GATHER_S
        pending.append(item)


def _get(q: queue.Queue, deadline: float) -> Any:
    """The next item, or None once ``deadline`` has passed."""
    try:
        return q.get(timeout=max(deadline - time.monotonic(), 0.0))
    except queue.Empty:
        return None


@dataclass
class SpokenLine:
    """The parts of one text as played: each part's result and where it starts in the
    text's audio [s], why the line ended, the last goals sent (the pose it holds), and —
    once :func:`bring_to_rest` ran — how it ended."""

    results: list[LineResult] = field(default_factory=list)
    starts: list[float] = field(default_factory=list)
    utterances: list[Utterance] = field(default_factory=list)
    reason: str = END_OF_LINE
    last_goals: np.ndarray | None = None
    neutral_reached: bool = False
    torque_released: bool = False
    errors: list[str] = field(default_factory=list)
    reconnects: int = 0  # the port came back during the final ramp

    @property
    def said_s(self) -> float:
        return float(sum(r.played_s for r in self.results))

    def all_errors(self) -> list[str]:
        return [e for r in self.results for e in r.log.errors] + self.errors


def play_clauses(source: ClauseSource, play: Play, stop: threading.Event, *,
                 stop_reason: str = "stopped") -> SpokenLine:
    """Play the parts of ``source`` one after the other with ``play`` until the text ends,
    ``stop`` is set (``reason`` = ``stop_reason`` if that happens between parts) or a part
    ends early (its end reason; the streamer then brought the mouth to neutral). A part
    that ends normally leaves the mouth holding its last pose."""
    line = SpokenLine()
    offset = 0.0
    held: Held | None = None
    try:
        while True:
            if stop.is_set() and line.results:
                line.reason = stop_reason
                break
            clause = source.next()
            if clause is None:
                line.reason = TIMED_OUT if source.timed_out else END_OF_LINE
                break
            result = play(clause.utterance, clause.servo, stop, held, offset)
            line.results.append(result)
            line.starts.append(offset)
            line.utterances.append(clause.utterance)
            offset += clause.utterance.duration
            log = result.log
            if log.frame_goals:
                line.last_goals = log.frame_goals[-1]
                held = Held(log.frame_goals[-1], log.frame_t[-1], log)
            if log.end_reason != END_OF_LINE:
                line.reason = log.end_reason
                line.neutral_reached = log.neutral_reached
                line.torque_released = log.torque_released
                break
    finally:
        source.close()
    return line


def held(line: SpokenLine) -> bool:
    """True when the mouth holds a part's last pose (the line ended between parts or at
    its end): the streamer has not brought it to neutral."""
    return bool(line.results) and line.results[-1].log.end_reason == END_OF_LINE


def bring_to_rest(bus: Bus, rig: Rig, line: SpokenLine, rate: float, *,
                  release: bool = True, reconnect_s: float | None = None) -> None:
    """After the last part: from the held pose to neutral (slew-limited, waiting for the
    servos), then torque off if ``release`` — recorded in ``line``. A port that vanishes
    meanwhile is given ``reconnect_s`` to come back (then the ramp goes on from where the
    servos are); a fault of the bus is noted in ``line.errors``, never raised."""
    last: np.ndarray | None = line.last_goals
    for attempt in range(2):
        try:
            if held(line) and bus.is_open:
                # at the last part's pace (its goals every N-th frame, one servo per
                # read-back, where the bus's reads took most of a frame)
                pace = line.results[-1].log
                last = rest_at_neutral(bus, rig, rate / pace.goal_every, last,
                                       one_at_a_time=pace.read_one)
                line.neutral_reached, why = at_neutral(bus, rig, last)
                if why:
                    line.errors.append(why)
            elif not line.results:
                line.neutral_reached = True  # nothing moved
            if release and bus.is_open:
                release_torque(bus, rig, line.errors.append)
            break
        except PortLost as e:
            wait = stream.RECONNECT_S if reconnect_s is None else reconnect_s
            if attempt or not reopen(bus, wait):
                line.errors.append(f"could not bring the mouth to neutral: {e}")
                break
            line.reconnects += 1
            last = None  # from where the servos are read to be
        except BusError as e:
            line.errors.append(f"could not bring the mouth to neutral: {e}")
            break
    line.torque_released = not bus.torque_on[bus.enabled].any()


def line_report(line: SpokenLine, text: str = "") -> dict[str, Any]:
    """One sync report for the whole text from its parts' reports (all on the text's one
    audio clock): counts summed, the key poses of every part, and ``audio.clauses``: where
    each part starts in the text's audio."""
    reports = [r.report for r in line.results]
    if not reports:
        raise ValueError("no part was played")
    out = dict(reports[-1])  # fields this does not know are the last part's
    first = reports[0]
    out["text"] = text or " ".join(u.text for u in line.utterances)
    out["audio"] = {**first["audio"],
                    "duration_s": round(sum(r["audio"]["duration_s"] for r in reports), 4),
                    "clauses": [{"start_s": round(s, 6), "duration_s": r["audio"]["duration_s"]}
                                for s, r in zip(line.starts, reports, strict=True)]}
    out["frames"] = {**first["frames"], **{k: sum(r["frames"][k] for r in reports)
                                           for k in ("sent", "streamed", "dropped")}}
    log = RunLog(frame_late=[x for r in line.results for x in r.log.frame_late],
                 frame_audio=[x for r in line.results for x in r.log.frame_audio])
    out["jitter"] = jitter_stats(log)
    out["clamps"] = {n: sum(r["clamps"][n] for r in reports) for n in first["clamps"]}
    out["telemetry"] = {**first["telemetry"],
                        "reads": sum(r["telemetry"]["reads"] for r in reports),
                        "misses": sum(r["telemetry"]["misses"] for r in reports)}
    out["errors"] = line.all_errors()
    out["reconnects"] = sum(r["reconnects"] for r in reports) + line.reconnects
    out["stalls"] = [s for r in reports for s in r["stalls"]]
    out["end"] = {"reason": line.reason, "neutral_reached": line.neutral_reached,
                  "torque_released": line.torque_released}
    # every part's poses and phonemes are on the text's audio clock already
    out["phonemes"] = [p for r in reports for p in r["phonemes"]]
    poses = [p for r in reports for p in r["offset"]["poses"]]
    out["offset"] = {**first["offset"], **offset_stats(poses), "poses": poses}
    said = [p for r in reports for p in r["speech_offset"]["poses"]]
    # (nothing measured: why, as the first part that could say)
    why = "" if said else next((r["speech_offset"]["unavailable"] for r in reports
                                if r["speech_offset"]["unavailable"]), "")
    sp = offset_stats(said)
    out["speech_offset"] = {**first["speech_offset"], **sp, "poses": said,
                            "unavailable": why,
                            "plan_off_speech_ms": plan_off_speech(sp, out["offset"])}
    return out
