"""The audio clock: which sample of the line is reaching the speaker now.

Everything in the runtime follows this clock. Two sources feed it: a sound card's
callback timing (``outputBufferDacTime`` on the clock of ``stream.time``), and the
virtual sound card, whose "DAC" is ``time.monotonic()`` itself. Both answer the same
two questions: ``now()`` (seconds of audio played so far) and ``to_monotonic(t)``
(when audio time ``t`` plays, on ``time.monotonic()``, for the sync report).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Protocol


class AudioClock(Protocol):
    """What the streamer needs from an audio output."""

    @property
    def started(self) -> bool:
        """True once the first sample has been scheduled on the clock."""
        ...

    def now(self) -> float:
        """Audio time (s from the first sample) playing at this instant; 0 before start."""
        ...

    def to_monotonic(self, audio_time: float) -> float:
        """The ``time.monotonic()`` instant at which ``audio_time`` plays (or played)."""
        ...


class DacClock:
    """Audio time from a callback stream's timing: anchor = (DAC time, first frame index).

    The output callback calls :meth:`anchor` with ``time.outputBufferDacTime`` and the
    index of the buffer's first frame; between callbacks, the sample playing now is
    ``frame + (stream_time() - dac) * rate``. ``stream_time`` is the stream's own clock
    (``stream.time``), so no conversion between clocks is needed for ``now()``.
    """

    def __init__(self, sample_rate: float, stream_time: Callable[[], float],
                 total_frames: int | None = None) -> None:
        self.sample_rate = float(sample_rate)
        self._stream_time = stream_time
        self.total_frames = total_frames
        # (dac_time, frame_index, dry_frames); one tuple so a reader never sees half an
        # update.
        self._anchor: tuple[float, int, int] | None = None

    def anchor(self, dac_time: float, frame_index: int, dry_frames: int = 0) -> None:
        """Called from the audio callback: buffer starting at ``frame_index`` plays at
        ``dac_time`` (stream clock); ``dry_frames``: silence the device played between the
        first frame and this one (a feed that came late). Cheap: one tuple store."""
        self._anchor = (float(dac_time), int(frame_index), int(dry_frames))

    @property
    def started(self) -> bool:
        return self._anchor is not None

    def now(self) -> float:
        a = self._anchor
        if a is None:
            return 0.0
        dac, frame, _ = a
        pos = frame + (self._stream_time() - dac) * self.sample_rate
        if self.total_frames is not None:
            pos = min(pos, float(self.total_frames))
        return max(0.0, pos / self.sample_rate)

    def to_monotonic(self, audio_time: float) -> float:
        """When audio time ``audio_time`` plays (from now on) on ``time.monotonic()``."""
        return self._mapped(audio_time, first=False)

    def first_sample_monotonic(self) -> float:
        """When the first frame played on ``time.monotonic()``: the silence the device
        played since (a feed that ran dry) is not audio time, so it comes off."""
        return self._mapped(0.0, first=True)

    def _mapped(self, audio_time: float, first: bool) -> float:
        # Read both clocks as close together as possible and map by their difference.
        m0 = time.monotonic()
        a = self._anchor
        st = self._stream_time()
        m1 = time.monotonic()
        mono = 0.5 * (m0 + m1)
        if a is None:
            return mono + audio_time
        dac, frame, dry = a
        # stream time at which audio_time plays, then shift onto monotonic.
        st_at = dac + (audio_time * self.sample_rate - frame - (dry if first else 0)
                       ) / self.sample_rate
        return mono + (st_at - st)


class MonotonicClock:
    """Audio time on ``time.monotonic()``: started at ``t0``, optionally paused/ended.

    Used by the virtual sound card, which plays each block at its deadline on
    ``time.monotonic()``; ``end`` caps the clock at the end of the audio.
    """

    def __init__(self, duration: float | None = None) -> None:
        self.t0: float | None = None
        self.duration = duration

    def start(self, t0: float | None = None) -> float:
        self.t0 = time.monotonic() if t0 is None else float(t0)
        return self.t0

    @property
    def started(self) -> bool:
        return self.t0 is not None

    def now(self) -> float:
        if self.t0 is None:
            return 0.0
        t = time.monotonic() - self.t0
        if self.duration is not None:
            t = min(t, self.duration)
        return max(0.0, t)

    def to_monotonic(self, audio_time: float) -> float:
        if self.t0 is None:
            return time.monotonic() + audio_time
        return self.t0 + audio_time
