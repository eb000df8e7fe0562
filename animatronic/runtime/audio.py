"""Audio output, the master clock: a sounddevice callback stream or a virtual sound card.

``open_audio("default" | "none" | DEVICE, sample_rate)`` returns an output with
``play(samples)``, ``clock`` (:mod:`animatronic.clock`), ``start_monotonic`` and
``wait()``. A text said clause by clause is one continuous sound: ``feed(samples)`` adds
audio before or while it plays, ``start()`` begins, ``end_of_input()`` says no more comes. ``sounddevice`` is imported only here, when a real device is asked for, so
importing :mod:`animatronic` never needs PortAudio. Without PortAudio or a device,
``default`` falls back to the virtual sound card and says so in one line.
"""

from __future__ import annotations

import abc
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from lipmodel.errors import InputError
from lipmodel.speech.wav import write_wav

from .clock import AudioClock, DacClock, MonotonicClock

#: Frames per block of the virtual card (≈ 11.6 ms at 22050 Hz), like a real card's period.
VIRTUAL_BLOCK = 256
#: Silence a sound device plays after the last sample, on top of its latency, before it
#: stops (a stopping stream drops what its buffers still hold) [s].
TAIL_S = 0.02


class AudioUnavailable(InputError):
    """The asked-for sound device cannot be opened (no PortAudio, no such device)."""


class AudioOutput(abc.ABC):
    """Common surface of both outputs. ``played`` lists ``(first_frame, monotonic)`` per
    block as it reached the (real or virtual) DAC."""

    name = "audio"
    clock: AudioClock

    def __init__(self, sample_rate: int, wav_out: str | Path | None = None) -> None:
        if sample_rate <= 0:
            raise InputError(f"sample rate must be positive, got {sample_rate}",
                             field="sample_rate")
        self.sample_rate = int(sample_rate)
        self.wav_out = Path(wav_out) if wav_out else None
        self.played: list[tuple[int, float]] = []
        self._done = threading.Event()
        self._pos = 0
        # silence played inside the sound, while a feed ran dry: the device's [frames],
        # the virtual card's [s] (neither is audio time, nor moves when the first sample
        # played)
        self._dry, self._dry_s = 0, 0.0
        self._tail = 0  # frames of silence played after the last sample
        # what was fed: _buf[:_n] (capacity doubles, so feeding clause by clause is linear);
        # the playing thread reads _n before _buf, feed() writes _buf before _n
        self._buf = np.zeros(0, dtype=np.float32)
        self._n = 0
        self._final = False  # no more will be fed
        self._started = False
        self._feed_lock = threading.Lock()

    @property
    def samples(self) -> np.ndarray:
        """Everything fed so far, (S,) float32."""
        return self._buf[:self._n]

    @property
    def duration(self) -> float:
        return self._n / self.sample_rate

    @property
    def playing(self) -> bool:
        """True once :meth:`start` (or :meth:`play`) has been called."""
        return self._started

    @property
    def start_monotonic(self) -> float:
        """``time.monotonic()`` at which the first sample played (or will play); silence
        played while a feed ran dry does not move it."""
        return self.clock.to_monotonic(0.0) - self._dry_s

    def _load(self, samples: np.ndarray) -> None:
        """Start afresh with ``samples`` (and nothing more to come)."""
        self._buf = np.zeros(0, dtype=np.float32)
        self._n = 0
        self._pos = 0
        self._dry, self._dry_s, self._tail = 0, 0.0, 0
        self._done.clear()
        self.played = []
        self.feed(samples)
        self.end_of_input()

    def feed(self, samples: np.ndarray) -> None:
        """Add ``samples`` (mono, [-1, 1]) after what was fed, before or while playing."""
        a = np.asarray(samples, dtype=np.float32)
        if a.ndim != 1:
            raise InputError(f"audio must be mono (S,), got shape {a.shape}", field="audio")
        a = np.clip(np.nan_to_num(a), -1.0, 1.0)
        with self._feed_lock:
            need = self._n + a.size
            if need > self._buf.size:
                buf = np.zeros(max(need, 2 * self._buf.size), dtype=np.float32)
                buf[:self._n] = self._buf[:self._n]
                self._buf = buf
            self._buf[self._n:need] = a
            self._n = need
            self._fed()

    def end_of_input(self) -> None:
        """Nothing more will be fed: playing ends after the last sample."""
        self._final = True
        self._fed()

    def _fed(self) -> None:  # noqa: B027 (an output with nothing to update needs none)
        """The output learns that more (or the last) audio was fed."""

    def done(self) -> bool:
        return self._done.is_set()

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the last sample has played (bounded by ``timeout``)."""
        return self._done.wait(timeout)

    def play(self, samples: np.ndarray) -> None:
        """Start playing ``samples`` (mono float32, [-1, 1]); returns at once."""
        self._load(samples)
        self.start()

    @abc.abstractmethod
    def start(self) -> None:
        """Start playing what was fed (and what will be); returns at once."""

    @abc.abstractmethod
    def stop(self) -> None:
        """Stop now (silence), e.g. on Ctrl-C; the clock stops advancing."""

    def close(self) -> None:
        self.stop()
        if self.wav_out is not None and self.samples.size:
            write_wav(self.wav_out, self.samples[: self._pos], self.sample_rate)

    def __enter__(self) -> AudioOutput:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class VirtualSoundCard(AudioOutput):
    """Consumes samples at real time on ``time.monotonic()``, one block per deadline.

    For CI, headless boards and ``--audio none``: it sleeps to each block's deadline
    (never spins), records when each block "played", and can write what it played to a
    WAV. Its clock is exact by construction: block ``k`` plays at ``t0 + k·B/rate``.
    """

    name = "virtual sound card"

    def __init__(self, sample_rate: int, wav_out: str | Path | None = None,
                 block: int = VIRTUAL_BLOCK) -> None:
        super().__init__(sample_rate, wav_out)
        self.block = int(block)
        self.clock = MonotonicClock(duration=0.0)
        self._stop = threading.Event()
        self._more = threading.Event()
        self._thread: threading.Thread | None = None

    def _fed(self) -> None:
        self.clock.duration = self.duration  # the clock stops at the last sample fed
        self._more.set()

    def play(self, samples: np.ndarray, at: float | None = None) -> None:
        """Start playing ``samples`` now (or at monotonic time ``at``)."""
        self._load(samples)
        self.start(at)

    def start(self, at: float | None = None) -> None:
        self._started = True
        self._stop.clear()
        t0 = self.clock.start(at)
        self._thread = threading.Thread(target=self._run, args=(t0,), name="virtual-audio",
                                        daemon=True)
        self._thread.start()

    def _run(self, t0: float) -> None:
        frame = 0
        while not self._stop.is_set():
            n = self._n
            if frame >= n:
                if self._final:
                    break
                # nothing fed yet: the card pauses (its clock with it) until more comes
                waited = time.monotonic()
                self._more.clear()
                if self._n <= frame and not self._final:
                    self._more.wait(0.01)
                late = time.monotonic() - max(waited, t0 + frame / self.sample_rate)
                if late > 0:
                    t0 += late
                    self.clock.t0 = t0
                    if frame:  # silence after the first sample: not when that one played
                        self._dry_s += late
                continue
            deadline = t0 + frame / self.sample_rate
            delay = deadline - time.monotonic()
            if delay > 0 and self._stop.wait(delay):
                break
            self.played.append((frame, time.monotonic()))
            frame = min(n, frame + self.block)
            self._pos = frame
        if not self._stop.is_set():
            end = t0 + self._n / self.sample_rate
            delay = end - time.monotonic()
            if delay > 0:
                self._stop.wait(delay)
        self._done.set()

    def stop(self) -> None:
        if self._thread is not None and self._thread.is_alive():
            self._pos = min(self._n, int(self.clock.now() * self.sample_rate))
            self.clock.duration = self.clock.now()
            self._stop.set()
            self._thread.join(timeout=1.0)
        self._done.set()


class SoundDeviceOutput(AudioOutput):
    """A PortAudio callback stream through ``sounddevice``; the clock is the DAC's.

    The callback copies the next block and records ``(outputBufferDacTime, first
    frame)``; it does not allocate, lock or touch files, as sounddevice asks.
    """

    def __init__(self, sample_rate: int, device: Any = None,
                 wav_out: str | Path | None = None) -> None:
        super().__init__(sample_rate, wav_out)
        sd = _import_sounddevice()
        self._sd = sd
        try:
            self.stream = sd.OutputStream(samplerate=self.sample_rate, channels=1,
                                          dtype="float32", device=device,
                                          callback=self._callback,
                                          finished_callback=self._done.set)
        except (sd.PortAudioError, ValueError) as e:
            what = "default sound device" if device is None else f"sound device {device!r}"
            raise AudioUnavailable(f"cannot open {what}: {e}", field="--audio") from None
        info = sd.query_devices(self.stream.device)
        self.name = f"sound device {info['name']!r}"
        self._closed_offset: float | None = None  # stream time − monotonic, once closed
        self.clock = DacClock(self.sample_rate, self._stream_time)
        # silence after the last sample before the stream stops: its latency and a block
        self._tail_frames = int((self.stream.latency + TAIL_S) * sample_rate)

    def _stream_time(self) -> float:
        """The stream's clock (``stream.time``; CLOCK_REALTIME on Linux's PortAudio).
        A closed stream has none, so then ``time.monotonic()`` plus the offset read at
        close: callers read ``start_monotonic`` and ``clock.now()`` after ``close()``."""
        off = self._closed_offset
        return self.stream.time if off is None else time.monotonic() + off

    def _callback(self, outdata: np.ndarray, frames: int, t: Any, status: Any) -> None:
        pos = self._pos
        n = self._n  # (read before the buffer: feed() replaces the buffer first)
        dry = self._dry
        if pos < n or not self._final:  # (not in the silence after the end)
            self.clock.anchor(t.outputBufferDacTime or t.currentTime, pos, dry)
        chunk = self._buf[pos:min(pos + frames, n)]
        k = chunk.size
        outdata[:k, 0] = chunk
        if k < frames:
            outdata[k:, 0] = 0.0  # the end, or (clause by clause) the next not fed yet
            if pos + k and not self._final:  # silence inside the sound, not before it
                self._dry = dry + frames - k
        self._pos = pos + k
        if k < frames and self._final:
            # the stream's own buffers still hold the end of the sound, and a stream
            # that stops drops what they hold (~40 ms on ALSA's PulseAudio plugin): it
            # stops only after that much silence has followed the last sample
            self._tail += frames - k
            if self._tail >= self._tail_frames:
                raise self._sd.CallbackStop

    @property
    def start_monotonic(self) -> float:
        return self.clock.first_sample_monotonic()

    def _fed(self) -> None:
        self.clock.total_frames = self._n  # the clock stops at the last sample fed

    def start(self) -> None:
        self._started = True
        self.stream.start()

    def stop(self) -> None:
        if self.stream.active:
            # the clock stops where the sound stopped, as the virtual card's does
            self.clock.total_frames = min(self._n, round(self.clock.now() * self.sample_rate))
            self.stream.abort()
        self._done.set()

    def close(self) -> None:
        super().close()
        if self._closed_offset is None and not self.stream.closed:
            m0 = time.monotonic()
            st = self.stream.time
            self._closed_offset = st - 0.5 * (m0 + time.monotonic())
        self.stream.close()


def _import_sounddevice() -> Any:
    try:
        import sounddevice
    except OSError as e:  # PortAudio shared library missing
        raise AudioUnavailable(f"{e} (install PortAudio, e.g. Debian's libportaudio2)",
                               field="--audio") from None
    except ImportError:
        raise AudioUnavailable("the sounddevice package is not installed "
                               "(pip install sounddevice)", field="--audio") from None
    return sounddevice


def sounddevice_module() -> Any:
    """The ``sounddevice`` module (PortAudio), or an :class:`AudioUnavailable` saying
    what to install — for the other users of PortAudio (a microphone)."""
    return _import_sounddevice()


def open_audio(spec: str, sample_rate: int, *, wav_out: str | Path | None = None,
               say: Callable[[str], None] | None = None) -> AudioOutput:
    """Open the output named by ``--audio``: ``none`` (virtual card), ``default`` (the
    system's device, falling back to the virtual card with one line), a device name or
    index (an :class:`AudioUnavailable` error if it cannot be opened)."""
    say = say or (lambda line: print(line, file=sys.stderr))
    spec = (spec or "default").strip()
    if spec == "none":
        return VirtualSoundCard(sample_rate, wav_out)
    if spec == "default":
        try:
            return SoundDeviceOutput(sample_rate, None, wav_out)
        except AudioUnavailable as e:
            reason = str(e).removeprefix("--audio: ")
            say(f"audio: {reason}; playing on the virtual sound card")
            return VirtualSoundCard(sample_rate, wav_out)
    device: Any = int(spec) if spec.isdigit() else spec
    return SoundDeviceOutput(sample_rate, device, wav_out)


def resolve_audio(spec: str, say: Callable[[str], None]) -> str:
    """``default`` → ``none`` (said once) when there is no sound card, so a run of many
    lines or loops does not try, and say so, every time."""
    if spec != "default":
        return spec
    notes: list[str] = []
    open_audio("default", 22050, say=notes.append).close()
    if notes:
        say(notes[0])
        return "none"
    return spec
