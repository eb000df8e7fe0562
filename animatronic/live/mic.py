"""A puppeteer's microphone: a sounddevice input stream drives the mouth live.

The input callback copies each block (and keeps it in a ring for the monitor output); the
streamer's own thread, when it wants the next frame, turns the blocks into lip frames
with :class:`lipmodel.speech.acoustic.AcousticFollower` (loudness → jaw, spectral shape →
rounding / spreading and lip opening, pauses and murmurs → closed lips), maps them
through the rig's sources and tables, and queues each servo frame with the time it should leave — a block after its sound, on the
input's own (ADC) clock, so frames leave evenly even when blocks arrive in bunches. The
runtime's streamer sends them
(:meth:`animatronic.runtime.stream.Streamer.run_frames`): the same last-moment clamp,
telemetry, watchdog and ramp to neutral as every line.

The monitor output (optional) plays the voice on a speaker ``delay`` after it was heard,
placed by PortAudio's DAC and ADC times (one clock), so that sound and motion land
together: ``auto`` is the time from the sound to its frame leaving, the loudness
follower's rise time and the jaw's mechanical latency (the rig's ``latency_ms``).
"""

from __future__ import annotations

import queue
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from calib import Rig, source_values
from lipmodel import Track
from lipmodel.errors import InputError
from lipmodel.speech.acoustic import AcousticFollower, AcousticSettings

from ..backends import Bus
from ..runtime.audio import AudioUnavailable, sounddevice_module
from ..runtime.frames import FrameQueue
from ..runtime.report import jaw_channel, jitter_stats, telemetry_stats
from ..runtime.stream import RunLog, StreamConfig, Streamer

#: The input's sample rate [Hz]: the voice band the analysis uses is below 4 kHz.
INPUT_RATE = 22050
#: Input latency asked of PortAudio ("low": 20 ms on ALSA; asking 5 ms gives the same).
INPUT_LATENCY: float | str = "low"
#: Slack past a block's arrival for the analysis to finish [s].
FRAME_MARGIN_S = 0.002
#: How often the input's clock is mapped onto ``time.monotonic()`` again [s].
CLOCK_SYNC_S = 1.0
#: Seconds of input the monitor ring holds (the longest monitor delay is less).
RING_S = 4.0
MAX_MONITOR_DELAY_S = 2.0
#: The monitor plays on contiguously until it is this far from where it should be [s].
RESYNC_S = 0.010
#: Weight of each block's ADC time in the smoothed input clock; blocks in a row off it by
#: more than RESYNC_S before it follows them (a lasting jump, not one odd block).
BASE_SMOOTHING = 0.02
OUTLIER_BLOCKS = 3
#: ... and follows a drift between the input's and the output's sample clocks beyond this.
DRIFT_S = 0.001
#: How often the level meter line is redrawn [s].
METER_S = 0.1
#: Ends of a session that are not faults: ``seconds`` ran out, the input closed.
SESSION_ENDS = ("end of session", "end of input")


@dataclass
class MicConfig:
    """``device``: the input (None: the system's default); ``rate``: frames per second;
    ``settings``: the acoustic settings (gain, gate, …); ``monitor_delay``: None (no
    monitor), ``"auto"`` or seconds; ``monitor_device``: where the monitor plays;
    ``seconds``: stop after this long (None: until stopped)."""

    device: Any = None
    rate: float = 100.0
    sample_rate: int = INPUT_RATE
    settings: AcousticSettings | None = None
    monitor_delay: float | str | None = None
    monitor_device: Any = None
    seconds: float | None = None
    stream: StreamConfig = field(default_factory=StreamConfig)


class ServoMap:
    """Lip frames (k, 21) → the rig's servo positions (k, C), through each channel's
    source and table, inside its limits (no slew: the streamer clamps at the send).

    The tables (PCHIP curves) are sampled once on a fine grid and looked up for every
    channel at once: a frame costs a few array operations instead of a curve evaluation
    per channel (within 0.01 units of the curve)."""

    GRID = 2049

    def __init__(self, rig: Rig) -> None:
        self.rig = rig
        rng = np.array([c.table.source_range for c in rig.channels])    # (C, 2)
        self.lo, self.span = rng[:, 0], rng[:, 1] - rng[:, 0]
        xs = self.lo[:, None] + self.span[:, None] * np.linspace(0.0, 1.0, self.GRID)
        self.ys = np.stack([ch.to_servo(xs[c]) for c, ch in enumerate(rig.channels)])
        self._flat = self.ys.ravel()
        self._row0 = np.arange(len(rig.channels)) * self.GRID  # each table's start in _flat
        # linear sources straight to grid positions: u = P @ W' + c' (one product a frame)
        w, _, const = rig.source_weights
        scale = (self.GRID - 1) / self.span
        self._w, self._c = w * scale, (const - self.lo) * scale
        self._lower, self._upper = rig.lower, rig.upper

    def sources(self, params: np.ndarray) -> np.ndarray:
        """Each channel's source value (k, C)."""
        rig = self.rig
        if rig.uses_landmarks:  # sources measured on the lip model's surface
            return source_values(rig, Track(np.arange(params.shape[0], dtype=float), params))
        w, _, const = rig.source_weights  # linear sources: P @ W + const
        return params @ w + const

    def __call__(self, params: np.ndarray) -> np.ndarray:
        if self.rig.uses_landmarks:
            u = (self.sources(params) - self.lo) * ((self.GRID - 1) / self.span)
        else:
            u = params @ self._w + self._c
        u = np.minimum(np.maximum(u, 0.0), self.GRID - 1.0)  # the tables hold their ends
        i = np.minimum(u.astype(np.int64), self.GRID - 2)
        f = u - i
        at = i + self._row0
        y0 = self._flat[at]
        out = y0 + (self._flat[at + 1] - y0) * f
        return np.minimum(np.maximum(out, self._lower), self._upper)


class MicInput:
    """The audio side: input stream → follower → servo frames into ``frames``; the voice
    kept in a ring for :class:`MonitorOutput`; ``level_db``, ``gate_open`` and
    ``jaw_value`` of the latest frame for the meter, ``arrival`` per block."""

    def __init__(self, rig: Rig, frames: FrameQueue, config: MicConfig) -> None:
        self.sd = sounddevice_module()
        self.rig, self.frames, self.cfg = rig, frames, config
        self.sr = int(config.sample_rate)
        self.follower = AcousticFollower(self.sr, config.rate, config.settings)
        self.to_servo = ServoMap(rig)
        self.block = max(1, round(self.sr / config.rate))
        self.block_s = self.block / self.sr
        self.ring = np.zeros(round(RING_S * self.sr), dtype=np.float32)
        self.total = 0                       # samples received so far
        #: ADC time of sample 0 (PortAudio's clock), smoothed over blocks (each block's
        #: ADC time jitters by a millisecond or so): where the monitor takes its samples
        self.adc_base: float | None = None
        self._outliers = 0
        self._blocks: queue.SimpleQueue = queue.SimpleQueue()
        self.overflows = 0
        self.errors: list[str] = []
        self.jaw = jaw_channel(rig, np.zeros((1, len(rig.channels))))
        self.level_db = -120.0
        self.gate_open = False
        self.jaw_value = float(rig.neutral[self.jaw])
        try:
            self.stream = self.sd.InputStream(
                samplerate=self.sr, channels=1, dtype="float32", device=config.device,
                blocksize=self.block, latency=INPUT_LATENCY, callback=self._callback)
        except (self.sd.PortAudioError, ValueError) as e:
            what = "default input" if config.device is None else f"input {config.device!r}"
            raise AudioUnavailable(f"cannot open {what}: {e}", field="--input") from None
        self.name = str(self.sd.query_devices(self.stream.device)["name"])
        frames.source = self  # the streamer's thread makes the frames as it takes them
        self._next_due: float | None = None  # when the next frame to be made is due
        self._offset: float | None = None  # time.monotonic() − PortAudio's clock
        self._synced = 0.0
        #: per block: how long after its last sample reached the ADC it reached us [s]
        self.arrival: list[float] = []

    # -- the callback: copy, stamp, hand on (no waiting, no files) ----------------------
    def _callback(self, indata: np.ndarray, frames: int, t: Any, status: Any) -> None:
        if status:
            self.overflows += 1
        x = indata[:, 0]
        pos = self.total
        n = self.ring.size
        i = pos % n
        k = min(frames, n - i)
        self.ring[i:i + k] = x[:k]
        self.ring[:frames - k] = x[k:]
        adc = t.inputBufferAdcTime or (t.currentTime - frames / self.sr)
        b = float(adc) - pos / self.sr
        base = self.adc_base
        if base is None or self._outliers >= OUTLIER_BLOCKS:  # (a lasting jump: follow it)
            self.adc_base, self._outliers = b, 0
        elif abs(b - base) > RESYNC_S:  # one odd block's time: not the clock
            self._outliers += 1
        else:
            self.adc_base, self._outliers = base + BASE_SMOOTHING * (b - base), 0
        self.total = pos + frames
        self._blocks.put((time.monotonic(), float(adc), pos, x.copy()))

    # -- the analysis: in the streamer's thread, when it wants the next frame ----------
    def fill(self, frames: FrameQueue, timeout: float) -> None:
        """Turn the blocks that have come into frames (the queue asks when it is empty).
        The next frame's due time is known a frame ahead and its block has nearly always
        come by then, so this first sleeps until it: one wake-up per frame both makes the
        frame and sends it (a worker thread woken by each block, handing each frame on to
        the streamer, cost a wake-up and a thread switch more per frame)."""
        end = time.monotonic() + timeout
        if self._next_due is not None:
            delay = min(self._next_due, end) - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        try:
            block = self._blocks.get_nowait()
        except queue.Empty:
            try:  # (late, or the first block: wait for it)
                block = self._blocks.get(timeout=max(0.0, end - time.monotonic()))
            except queue.Empty:
                return
        while block is not None:
            self._analyse(*block)
            try:
                block = self._blocks.get_nowait()
            except queue.Empty:
                block = None

    def _analyse(self, arrived: float, adc: float, pos: int, x: np.ndarray) -> None:
        """One block → its frames into the queue, each due a block after its window ended
        on the (smoothed) ADC clock, so frames leave evenly even when blocks come in
        bunches; a failure ends the input with one error line."""
        f = self.follower
        try:
            n0 = f.count
            params = f.push(x)
            self.level_db, self.gate_open = f.level_db, f.gate_open
            if not params.shape[0]:
                return
            values = self.to_servo(params)
            self.jaw_value = float(values[-1, self.jaw])
            now = time.monotonic()
            if self._offset is None or now > self._synced + CLOCK_SYNC_S:
                self._offset, self._synced = clock_offset(self.stream), now
            self.arrival.append(arrived - (adc + self._offset) - x.size / self.sr)
            base = self.adc_base if self.adc_base is not None else adc - pos / self.sr
            zero = base + self._offset             # sample 0's ADC time, monotonic
            lag = f.latency_s + self.block_s + FRAME_MARGIN_S
            for j in range(params.shape[0]):
                n = n0 + j                         # its window ends at n/rate + latency
                self.frames.put(zero + n / f.rate + lag, values[j], audio=n / f.rate)
            self._next_due = zero + f.count / f.rate + lag
        except Exception as e:  # the analysis must not die silently: end the input
            self.errors.append(f"microphone analysis failed: {type(e).__name__}: {e}")
            self.frames.close()

    def start(self) -> None:
        self.stream.start()

    def close(self) -> None:
        try:
            self.stream.stop()
        finally:
            self.stream.close()
            self.frames.close()

    @property
    def pipeline_s(self) -> float:
        """From a frame's sound (its ADC time) to its due time: the analysis window's
        later half, the block it arrives in and the margin."""
        return self.follower.latency_s + self.block_s + FRAME_MARGIN_S


def clock_offset(stream: Any) -> float:
    """``time.monotonic()`` − a running stream's clock (CLOCK_REALTIME on Linux's
    PortAudio), read together."""
    m0 = time.monotonic()
    st = stream.time
    return 0.5 * (m0 + time.monotonic()) - st


class MonitorOutput:
    """The voice on a speaker ``delay`` s after it reached the microphone: each output
    buffer plays the input samples captured ``delay`` before its DAC time."""

    def __init__(self, mic: MicInput, delay: float, device: Any = None) -> None:
        if not 0.0 <= delay <= MAX_MONITOR_DELAY_S:
            raise InputError(f"monitor delay must be 0 … {1000 * MAX_MONITOR_DELAY_S:g} ms, "
                             f"got {1000 * delay:g}", field="--monitor-delay")
        self.mic, self.delay = mic, float(delay)
        sd = mic.sd
        self.underruns = 0
        self.resyncs = 0
        self._next: int | None = None
        try:
            self.stream = sd.OutputStream(samplerate=mic.sr, channels=1, dtype="float32",
                                          device=device, latency="low",
                                          callback=self._callback)
        except (sd.PortAudioError, ValueError) as e:
            what = "default output" if device is None else f"output {device!r}"
            raise AudioUnavailable(f"cannot open {what} for the monitor: {e}",
                                   field="--audio") from None
        self.name = str(sd.query_devices(self.stream.device)["name"])

    def _callback(self, outdata: np.ndarray, frames: int, t: Any, status: Any) -> None:
        out = outdata[:, 0]
        mic = self.mic
        dac = t.outputBufferDacTime or t.currentTime
        base = mic.adc_base
        if base is None:
            out[:] = 0.0
            return
        # the input sample that should play at this buffer's DAC time; played on
        # contiguously (a jump would click), re-placed only when the two are more than
        # RESYNC_S apart
        want = round((dac - self.delay - base) * mic.sr)
        if self._next is None or abs(want - self._next) > RESYNC_S * mic.sr:
            self._next = want
            self.resyncs += 1
        elif abs(want - self._next) > DRIFT_S * mic.sr:
            # the two sample clocks drift: a sample skipped or repeated, inaudible
            self._next += 1 if want > self._next else -1
        start, self._next = self._next, self._next + frames
        have = mic.total
        n = mic.ring.size
        idx = start + np.arange(frames)
        ok = (idx >= 0) & (idx < have) & (idx >= have - n)
        out[:] = np.where(ok, mic.ring[idx % n], 0.0)
        if not ok.all() and idx[-1] >= 0:  # (before the first delayed sample: silence)
            self.underruns += 1

    def start(self) -> None:
        self.stream.start()

    def close(self) -> None:
        try:
            self.stream.stop()
        finally:
            self.stream.close()


@dataclass
class MicResult:
    """A mic session: the run log, a JSON-ready report and the audio side's stats."""

    log: RunLog
    report: dict[str, Any]


def auto_monitor_delay(rig: Rig, mic: MicInput) -> float:
    """Sound → its frame leaving (the pipeline), the loudness follower's rise time and
    the jaw's mechanical latency (the rig's ``latency_ms``) [s]."""
    rise = mic.follower.settings.attack_ms / 1000.0
    return mic.pipeline_s + rise + float(rig.latency_s[mic.jaw])


def run_mic(bus: Bus, rig: Rig, config: MicConfig, *, stop: threading.Event,
            say: Callable[[str], None] | None = None, meter: bool = False) -> MicResult:
    """Drive ``bus`` from the microphone until ``stop`` (or ``config.seconds``), then ramp
    to neutral and release torque; returns the log and the session's report."""
    say = say or (lambda line: print(line, file=sys.stderr))
    frames = FrameQueue(len(rig.channels))
    mic = MicInput(rig, frames, config)
    monitor = None
    try:
        if config.monitor_delay is not None:
            delay = (auto_monitor_delay(rig, mic) if config.monitor_delay == "auto"
                     else float(config.monitor_delay))
            monitor = MonitorOutput(mic, delay, config.monitor_device)
        streamer = Streamer(bus, rig, None, None, config.stream, stop=stop, say=say)
        streamer.stop_reason = "interrupted"
        holder: dict[str, Any] = {}

        def io_thread() -> None:
            try:
                holder["log"] = streamer.run_frames(frames)
            except BaseException as e:  # surfaced in the waiting thread below
                holder["error"] = e

        th = threading.Thread(target=io_thread, name="servo-io", daemon=True)
        t_start, cpu_start = time.monotonic(), time.process_time()
        mic.start()
        if monitor is not None:
            monitor.start()
        th.start()
        next_meter = t_start
        while th.is_alive():
            if stop.wait(METER_S):
                break
            now = time.monotonic()
            if config.seconds is not None and now - t_start >= config.seconds:
                streamer.stop_reason = "end of session"
                stop.set()
                break
            if meter and now >= next_meter:
                say_meter(mic, monitor)
                next_meter = now + METER_S
        th.join()
        cpu = (time.process_time() - cpu_start) / max(time.monotonic() - t_start, 1e-9)
        if meter:
            print(file=sys.stderr)
    finally:
        mic.close()
        if monitor is not None:
            monitor.close()
    if "error" in holder:
        raise holder["error"]
    log: RunLog = holder["log"]
    log.errors.extend(mic.errors)
    report = mic_report(log, rig, mic, monitor, config)
    report["cpu_percent"] = round(100.0 * cpu, 2)
    return MicResult(log, report)


def say_meter(mic: MicInput, monitor: MonitorOutput | None) -> None:
    """One status line, redrawn in place: level, gate, jaw."""
    lvl = max(-60.0, min(0.0, mic.level_db))
    bar = "#" * round((lvl + 60.0) / 3.0)
    gate = "open" if mic.gate_open else "shut"
    mon = f", monitor +{1000 * monitor.delay:.0f} ms" if monitor is not None else ""
    print(f"\rmic {lvl:6.1f} dB [{bar:<20}] gate {gate}, jaw {mic.jaw_value:7.1f}{mon}  ",
          end="", file=sys.stderr, flush=True)


def mic_report(log: RunLog, rig: Rig, mic: MicInput, monitor: MonitorOutput | None,
               config: MicConfig) -> dict[str, Any]:
    """The session as a JSON-ready dict: frames, how late they left, the pipeline (the
    caller adds ``cpu_percent``: the process's CPU over the session, % of a core)."""
    streamed = int(np.isfinite(np.asarray(log.frame_audio, dtype=float)).sum())
    return {
        "format": "animatronic-mic-report", "version": 1,
        "rig": {"name": rig.name, "hash": rig.hash},
        "input": {"device": mic.name, "sample_rate": mic.sr, "block": mic.block,
                  "latency_ms": round(1000.0 * float(mic.stream.latency), 2),
                  "overflows": mic.overflows, "seconds": round(mic.total / mic.sr, 3)},
        "frames": {"rate_hz": config.rate, "made": mic.follower.count, "sent": streamed,
                   "dropped": log.frames_dropped + mic.frames.lost},
        "pipeline_ms": round(1000.0 * mic.pipeline_s, 2),
        "arrival_ms": None if not mic.arrival else {
            "p50": round(1000.0 * float(np.median(mic.arrival)), 2),
            "p99": round(1000.0 * float(np.percentile(mic.arrival, 99)), 2)},
        "jitter": jitter_stats(log),
        "clamps": {n: int(x) for n, x in zip(log.channels, log.clamps, strict=True)},
        "telemetry": telemetry_stats(log),
        "monitor": None if monitor is None else {
            "device": monitor.name, "delay_ms": round(1000.0 * monitor.delay, 2),
            "underruns": monitor.underruns, "resyncs": monitor.resyncs},
        "errors": list(log.errors),
        "end": {"reason": log.end_reason, "neutral_reached": log.neutral_reached,
                "torque_released": log.torque_released},
    }


def mic_summary(report: dict[str, Any]) -> str:
    """The one line a session prints."""
    f, j = report["frames"], report["jitter"]
    late = "" if j["p50_ms"] is None else f", sent {j['p50_ms']:.1f} ms after due (p99 " \
                                          f"{j['p99_ms']:.1f})"
    mon = "" if report["monitor"] is None else f", monitor +{report['monitor']['delay_ms']:.0f} ms"
    line = (f"heard {report['input']['seconds']:.2f} s: {f['sent']} frames at "
            f"{f['rate_hz']:g} Hz ({f['dropped']} dropped){late}, pipeline "
            f"{report['pipeline_ms']:.0f} ms{mon}, {sum(report['clamps'].values())} clamps")
    if report["errors"]:
        line += f"; {len(report['errors'])} error(s): {report['errors'][0]}"
    return line
