"""Frames a live input makes, on their way to the streamer: a producer puts each servo
frame with the time it should leave, the streamer
(:meth:`animatronic.runtime.stream.Streamer.run_frames`) takes each at that time and
sends it through the same last-moment clamp, telemetry and safety as a line.

The producer is another thread, or a :class:`FrameSource` that the queue asks for frames
in the streamer's own thread when it runs empty (a microphone: one thread wakes once per
frame for both the analysis and the send, instead of two threads handing each frame on)."""

from __future__ import annotations

import collections
import threading
from dataclasses import dataclass
from typing import Protocol

import numpy as np

#: Frames a queue holds; a producer that outruns the streamer loses its oldest frames.
MAX_PENDING = 64


@dataclass(frozen=True)
class Frame:
    """One servo frame: ``due`` (``time.monotonic()`` it should leave), ``values`` (C,)
    servo units, ``audio`` (the input's own time of the sound it shows, s)."""

    due: float
    values: np.ndarray
    audio: float = float("nan")


class FrameSource(Protocol):
    """Makes frames on demand, in the thread that takes them."""

    def fill(self, frames: FrameQueue, timeout: float) -> None:
        """Put the frames that can be made now into ``frames``; with none to make yet,
        wait up to ``timeout`` s for the input to bring one."""


class FrameQueue:
    """Thread-safe FIFO of :class:`Frame` from one producer to the streamer; with a
    ``source``, an empty queue asks it for frames (:meth:`get`)."""

    def __init__(self, channels: int, maxlen: int = MAX_PENDING,
                 source: FrameSource | None = None) -> None:
        self.channels = int(channels)
        self.source = source
        self._q: collections.deque[Frame] = collections.deque(maxlen=maxlen)
        self._cv = threading.Condition()
        self._closed = False
        self.put_count = 0
        self.lost = 0  # frames pushed out by newer ones before the streamer took them

    def put(self, due: float, values: np.ndarray, audio: float = float("nan")) -> None:
        """Queue one frame ``values`` (C,) to leave at ``due``."""
        v = np.asarray(values, dtype=float)
        if v.shape != (self.channels,):
            raise ValueError(f"expected {self.channels} values, got shape {v.shape}")
        with self._cv:
            if self._closed:
                return
            if len(self._q) == self._q.maxlen:
                self.lost += 1
            self._q.append(Frame(float(due), v, float(audio)))
            self.put_count += 1
            self._cv.notify()

    def close(self) -> None:
        """No more frames: the streamer ends its run after the ones queued."""
        with self._cv:
            self._closed = True
            self._cv.notify_all()

    @property
    def closed(self) -> bool:
        """Closed and drained."""
        with self._cv:
            return self._closed and not self._q

    def pending(self) -> int:
        with self._cv:
            return len(self._q)

    def get(self, timeout: float) -> Frame | None:
        """The next frame, waiting at most ``timeout`` s; None when there is none."""
        if self.source is not None:
            with self._cv:
                if self._q or self._closed:
                    return self._q.popleft() if self._q else None
            self.source.fill(self, timeout)
            timeout = 0.0
        with self._cv:
            if not self._q and not self._closed and timeout > 0:
                self._cv.wait(timeout)
            return self._q.popleft() if self._q else None
