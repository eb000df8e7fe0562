"""Fixtures for the runtime's end-to-end tests: a rig, and hw_sim serving it on a pty with
its independent limit monitor armed from the rig's limits; the real sound path (PortAudio
on the sound server of ``.ci/sound-server``) and a timestamped capture of its sink."""

from __future__ import annotations

import contextlib
import os
import re
import subprocess
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import hw_sim
from calib import Rig
from calib.rigfile import shipped_rig_path
from lipmodel import Phoneme
from lipmodel.speech import phone_class, synthesize

#: hw_sim's servo reaches each streamed goal one frame later (it moves toward the latest
#: goal until the next arrives): at 100 Hz the lead that matches it is 10 ms.
SIM_LEAD_MS = 10


@pytest.fixture
def rig_path(tmp_path: Path) -> Path:
    """The shipped sim-dynamixel rig with every channel's latency set to the simulator's."""
    text = shipped_rig_path("sim-dynamixel").read_text(encoding="utf-8")
    path = tmp_path / "rig.toml"
    path.write_text(re.sub(r"latency_ms = \d+", f"latency_ms = {SIM_LEAD_MS}", text),
                    encoding="utf-8")
    return path


@contextlib.contextmanager
def simulate_rig(rig: Rig, faults: dict | None = None) -> Iterator[hw_sim.DynamixelBus]:
    """hw_sim's Dynamixel bus for ``rig``: its ids and models, servos at neutral, and the
    monitor counting every goal outside [min, max] or faster than max_velocity."""
    with hw_sim.DynamixelBus([c.id for c in rig.channels],
                             models={c.id: c.model for c in rig.channels},
                             positions={c.id: c.neutral for c in rig.channels},
                             baud=rig.bus.baud, faults=faults) as sim:
        for c in rig.channels:
            sim.monitor.set_limits(c.id, c.min, c.max, c.max_velocity)
        yield sim


@pytest.fixture(scope="session")
def simulate():
    """``with simulate(rig, faults) as sim:`` — see :func:`simulate_rig`."""
    return simulate_rig


@pytest.fixture(scope="session")
def sim_rig_path(tmp_path_factory) -> Path:
    """Session-wide copy of :func:`rig_path` (for module-scoped runs)."""
    text = shipped_rig_path("sim-dynamixel").read_text(encoding="utf-8")
    path = tmp_path_factory.mktemp("rig") / "rig.toml"
    path.write_text(re.sub(r"latency_ms = \d+", f"latency_ms = {SIM_LEAD_MS}", text),
                    encoding="utf-8")
    return path


# -- the real sound path -----------------------------------------------------------------
#: Exported by ``.ci/sound-server start`` (so by ``.ci/run``): a sound server is up. Then a
#: PortAudio test that cannot reach it fails; without it, those tests skip.
SOUND_SERVER_ENV = "ANIMATRONIC_SOUND_SERVER"
#: A sink rendering longer blocks than this is idle: a new stream would stall up to 2 s.
SINK_BUSY_US = 100_000
_sound_results: dict[str, int] = {"passed": 0, "failed": 0, "skipped": 0}


@dataclass(frozen=True)
class SoundStack:
    """The sound server's names and the ``sounddevice`` module bound to it."""

    sd: Any
    sink: str
    monitor: str
    device: str = "default"  # what ``--audio`` names: PortAudio's default output


def _pactl(*args: str) -> str:
    return subprocess.run(["pactl", *args], capture_output=True, text=True, timeout=5,
                          check=True).stdout


def _sound_stack() -> SoundStack:
    """Check the server is up and reaches PortAudio's default devices; raise
    ``RuntimeError`` saying what is missing."""
    sink = os.environ.get("ANIMATRONIC_SOUND_SINK", "")
    monitor = os.environ.get("ANIMATRONIC_SOUND_MONITOR", "")
    try:
        import sounddevice as sd  # PortAudio: only these tests need it
    except OSError as e:
        raise RuntimeError(f"PortAudio: {e}") from None
    try:
        info = _pactl("info")
        sinks = _pactl("list", "sinks")
    except (OSError, subprocess.SubprocessError) as e:
        raise RuntimeError(f"the sound server does not answer `pactl info`: {e}") from None
    if f"Default Sink: {sink}\n" not in info or f"Default Source: {monitor}\n" not in info:
        raise RuntimeError(f"the server's default sink/source are not {sink!r}/{monitor!r}")
    lat = re.search(rf"Name: {re.escape(sink)}\n(?:.*\n)*?\s*Latency: (\d+) usec", sinks)
    if lat is None or int(lat.group(1)) > SINK_BUSY_US:
        raise RuntimeError(f"sink {sink!r} is idle (latency "
                           f"{lat.group(1) if lat else '?'} us): a new stream would stall "
                           "up to 2 s; .ci/sound-server keeps a recorder on its monitor")
    try:
        sd.check_output_settings(samplerate=22050, channels=1, dtype="float32")
        sd.check_input_settings(samplerate=22050, channels=1, dtype="float32")
    except (sd.PortAudioError, ValueError) as e:
        raise RuntimeError(f"PortAudio cannot use the default device: {e} (devices: "
                           f"{[d['name'] for d in sd.query_devices()]})") from None
    return SoundStack(sd, sink, monitor)


@pytest.fixture(scope="session")
def sound_stack() -> SoundStack:
    """The real sound path: PortAudio's default output plays into the server's null sink,
    its default input records the sink's monitor. Skips with the reason when no server was
    started; fails when one was said to be up (CI) but cannot be used."""
    if not os.environ.get(SOUND_SERVER_ENV):
        pytest.skip(f"no sound server ({SOUND_SERVER_ENV} unset): run "
                    '`eval "$(.ci/sound-server start)"` first (.ci/run does)')
    try:
        return _sound_stack()
    except RuntimeError as e:
        pytest.fail(f"{SOUND_SERVER_ENV} is set but the real sound path is not usable: "
                    f"{e}", pytrace=False)


#: Blocks on each side whose times set a capture sample's time (a lost block then shifts
#: only the samples after it; 10 blocks ≈ 0.1 s).
BLOCKS_AROUND = 10


class MonitorCapture:
    """What reached the "speaker", timestamped: a low-latency PortAudio input stream on
    the sink's monitor. Its ADC times share PortAudio's clock with the output's DAC times;
    that clock (CLOCK_REALTIME here) is mapped onto ``time.monotonic()`` by reading both
    together. After the ``with``: ``samples`` (N,), and :meth:`time_of` gives the
    monotonic time of each."""

    def __init__(self, stack: SoundStack, rate: int = 22050) -> None:
        self.rate = rate
        self._blocks: list[tuple[float, np.ndarray]] = []
        self.problems = 0  # callbacks flagged input overflow / underflow
        self.stream = stack.sd.InputStream(samplerate=rate, channels=1, dtype="float32",
                                           latency="low", callback=self._callback)
        self.samples = np.zeros(0, np.float32)

    def _callback(self, indata: np.ndarray, frames: int, t: Any, status: Any) -> None:
        self.problems += bool(status)
        self._blocks.append((t.inputBufferAdcTime, indata[:, 0].copy()))

    def __enter__(self) -> MonitorCapture:
        self.stream.start()
        time.sleep(0.1)  # running before the sound starts
        return self

    def __exit__(self, *exc: object) -> None:
        offs = []
        for _ in range(9):  # monotonic − PortAudio time, from pairs read together
            m0 = time.monotonic()
            st = self.stream.time
            offs.append(0.5 * (m0 + time.monotonic()) - st)
        self.stream.stop()
        self.stream.close()
        sizes = np.array([b.size for _, b in self._blocks])
        first = np.concatenate([[0], np.cumsum(sizes)[:-1]])
        adc = np.array([a for a, _ in self._blocks])
        ok = adc > 0
        # each block's ADC time less its offset in the capture: the time of sample 0. The
        # first few blocks' ADC times are up to 8 ms early (start-up, like the output's
        # prefill), and where a block was lost (an overflow on a busy machine) the samples
        # after it are later than their index says: a sample's time is the median over
        # the blocks around it, which ignores the first and shifts only what follows a loss
        zero = adc[ok] - first[ok] / self.rate + np.median(offs)
        self._first, self._zero = first[ok], zero
        self.samples = np.concatenate([b for _, b in self._blocks])

    def time_of(self, k: int) -> float:
        """The monotonic time of capture sample ``k``, from the blocks around it."""
        i = int(np.searchsorted(self._first, k, side="right")) - 1
        lo, hi = max(0, i - BLOCKS_AROUND), min(self._zero.size, i + BLOCKS_AROUND + 1)
        return float(np.median(self._zero[lo:hi])) + k / self.rate

    def locate(self, ref: np.ndarray, envelope: bool = False) -> tuple[float, float]:
        """Where ``ref`` is in the capture: (monotonic time of its first sample, normalised
        correlation there; 1 = the same samples). ``envelope``: match 5 ms loudness
        envelopes instead of samples, for a reference that is the same speech but not the
        same samples (espeak-ng's waveform differs from one synthesis to the next)."""
        from scipy.signal import correlate  # heavy; only these tests need it

        x, ref = self.samples.astype(np.float64), np.asarray(ref, np.float64)
        n = ref.size
        if x.size < n or n == 0:
            return float("nan"), 0.0
        if envelope:
            win = np.ones(int(0.005 * self.rate)) / int(0.005 * self.rate)
            x, ref = np.convolve(x * x, win, "same"), np.convolve(ref * ref, win, "same")
        # Pearson correlation of ref with every n-long stretch of the capture
        ref = ref - ref.mean()
        num = correlate(x, ref, mode="valid", method="fft")
        c1, c2 = np.cumsum(np.r_[0.0, x]), np.cumsum(np.r_[0.0, x * x])
        s1, s2 = c1[n:] - c1[:-n], c2[n:] - c2[:-n]
        var, energy = s2 - s1 * s1 / n, float(ref @ ref)
        # a stretch of (digital) silence has no variance: its ratio is rounding noise over
        # nothing and can come out above 1; a stretch with less than a thousandth of the
        # reference's energy is not where the reference is
        quiet = var < 1e-3 * energy
        rho = np.where(quiet, 0.0, num / np.sqrt(np.maximum(var, 1e-30) * energy + 1e-30))
        k = int(np.argmax(rho))
        return self.time_of(k), float(rho[k])


@pytest.fixture(scope="session")
def record_monitor(sound_stack):
    """``with record_monitor() as cap:`` — a :class:`MonitorCapture` of the sink."""
    return lambda rate=22050: MonitorCapture(sound_stack, rate)


def pytest_configure(config) -> None:
    config.addinivalue_line("markers", "sound: runs on the real sound path (PortAudio on "
                                       "the sound server of .ci/sound-server)")


def pytest_collection_modifyitems(items) -> None:
    for item in items:
        if "sound_stack" in getattr(item, "fixturenames", ()):
            item.add_marker("sound")


def pytest_runtest_logreport(report) -> None:
    if "sound" not in report.keywords:
        return
    if report.failed:
        _sound_results["failed"] += 1
    elif report.skipped:
        _sound_results["skipped"] += 1
    elif report.when == "call":
        _sound_results["passed"] += 1


def pytest_terminal_summary(terminalreporter) -> None:
    """One line in every run that has sound tests: how many ran on the real sound path
    (so a CI log shows they ran, not skipped)."""
    r = _sound_results
    if not any(r.values()):
        return
    server = os.environ.get(SOUND_SERVER_ENV) or "no server"
    terminalreporter.write_line(
        f"real sound path ({server}, sink {os.environ.get('ANIMATRONIC_SOUND_SINK', '-')}): "
        f"{r['passed']} PortAudio tests passed, {r['failed']} failed, "
        f"{r['skipped']} skipped")


# -- sync judged against the speech itself ---------------------------------------------
def _closure_middle(t: np.ndarray, x: np.ndarray, around: float, half: float,
                    tol: float) -> float | None:
    """Middle of the jaw's closed hold (within ``tol`` of its lowest value) nearest
    ``around`` ± ``half`` s; None when the window is not inside the trace."""
    sel = np.flatnonzero((t >= around - half) & (t <= around + half))
    if sel.size < 3 or sel[0] == 0 or sel[-1] == t.size - 1:
        return None
    k = sel[np.argmin(x[sel])]
    lo = hi = k
    while lo > 0 and x[lo - 1] <= x[k] + tol:
        lo -= 1
    while hi < x.size - 1 and x[hi + 1] <= x[k] + tol:
        hi += 1
    return 0.5 * float(t[lo] + t[hi])


#: espeak-ng's phoneme times for a text vary this much from one synthesis to the next
#: (its pauses and stop closures: ~10 ms seen) [s].
RESYNTH_TOL_S = 0.015


def played_phonemes(report: dict[str, Any], text: str, voice: str = "en-us"
                    ) -> list[Phoneme]:
    """The phonemes of the audio as a run played it (its report's: espeak-ng's times for
    that very synthesis), checked here against a synthesis of ``text`` of the test's own:
    the same phones, each within :data:`RESYNTH_TOL_S` — so a runtime that reported other
    phonemes than it spoke fails, while the next synthesis's ~10 ms drift does not."""
    got = [Phoneme(p["symbol"], p["start"], p["end"]) for p in report["phonemes"]]
    own = synthesize(text, voice=voice).phonemes
    assert [p.symbol for p in got] == [p.symbol for p in own], "the report's phones differ"
    drift = max(max(abs(a.start - b.start), abs(a.end - b.end))
                for a, b in zip(got, own, strict=True))
    assert drift <= RESYNTH_TOL_S, f"the report's phoneme times are {drift:.3f} s off"
    return got


def bilabial_closure_offsets(t: np.ndarray, x: np.ndarray, phonemes) -> np.ndarray:
    """Offsets [ms] of the physical jaw closures (``t`` audio time, ``x`` jaw position)
    from the acoustic middle of each bilabial in ``phonemes`` — one closure per run of
    adjacent bilabials ("Bombay": m b), whose lips stay shut across the run. A closure
    that cannot be found in the trace is an AssertionError naming the phonemes."""
    runs: list[list] = []
    for k, p in enumerate(phonemes):
        if phone_class(p.symbol) != "bilabial":
            continue
        if runs and runs[-1][-1] is phonemes[k - 1]:
            runs[-1].append(p)
        else:
            runs.append([p])
    offs = []
    for run in runs:
        ref = 0.5 * (run[0].start + run[-1].end)
        mid = _closure_middle(t, x, ref, 0.06, tol=1.0)
        assert mid is not None, run
        offs.append(1000.0 * (mid - ref))
    return np.array(offs)
