"""``ServoTrack``: servo targets over time (what a rig's tables and slew planning make of a
Track), with the reports of how limiting changed them, and its own file format.

Sampling, shifting by each channel's latency and cutting from a start time live here, so
the streamer, shows and live lines resample a servo track one way.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lipmodel.errors import InputError, one_line
from lipmodel.fileio import atomic_write
from lipmodel.safe_parse import MAX_DURATION_S, NPZ_ERRORS, check_name, check_npz


@dataclass(eq=False)
class ChannelReport:
    """What limiting did to one channel.

    clamped : samples whose desired position lay outside [min, max]
    slewed : samples moved by the slew limits (more than the reach tolerance)
    max_deviation : largest |output − clamped desired| [servo units]
    key_times : (K,) due time of each key pose [s] (start of its hold in the desired track)
    key_kinds : (K,) "min" or "max" of the channel's *source* (for a jaw: closure / opening)
    key_desired, key_achieved : (K,) servo positions wanted, and at the closest approach
        within the samples the pose owns (halfway to its neighbours)
    amplitude_miss : (K,) |desired − achieved| [servo units]
    time_miss : (K,) when the closest approach was reached minus the due time [s];
        > 0 late, <= 0 on time (look-ahead arrives a frame or two early)
    """

    name: str
    units: str
    clamped: int
    slewed: int
    max_deviation: float
    key_times: np.ndarray
    key_kinds: np.ndarray
    key_desired: np.ndarray
    key_achieved: np.ndarray
    amplitude_miss: np.ndarray
    time_miss: np.ndarray

    @property
    def n_keys(self) -> int:
        return int(self.key_times.size)

    @property
    def worst_late_s(self) -> float:
        """The latest any key pose was reached [s] (0 when none was late)."""
        return float(max(0.0, self.time_miss.max())) if self.n_keys else 0.0

    @property
    def worst_amplitude_miss(self) -> float:
        return float(self.amplitude_miss.max()) if self.n_keys else 0.0

    def late(self, tolerance_s: float) -> int:
        """How many key poses were reached more than ``tolerance_s`` late."""
        return int(np.count_nonzero(self.time_miss > tolerance_s))


@dataclass(eq=False)
class TargetReport:
    """Per-channel reports of one ``calib.targets(rig, track)`` call (``method`` says how the
    targets were made: ``lookahead``, ``clip``, or ``stored`` for a track read from a file)."""

    method: str
    channels: dict[str, ChannelReport] = field(default_factory=dict)

    def __getitem__(self, name: str) -> ChannelReport:
        return self.channels[name]

    def summary(self) -> str:
        """A plain-text table: clamps, slew-limited samples and key-pose misses per channel."""
        head = ("channel", "clamped", "slewed", "key poses", "late >10ms", "worst late",
                "worst miss")
        rows = [head]
        for r in self.channels.values():
            rows.append((r.name, str(r.clamped), str(r.slewed), str(r.n_keys),
                         str(r.late(0.010)), f"{1000 * r.worst_late_s:.0f} ms",
                         f"{r.worst_amplitude_miss:.1f} {r.units}"))
        w = [max(len(row[i]) for row in rows) for i in range(len(head))]
        return "\n".join("  ".join(c.ljust(w[i]) for i, c in enumerate(row)) for row in rows)


@dataclass(eq=False)
class ServoTrack:
    """Servo targets over time, already clamped and slew-limited.

    times : (T,) s, uniform; values : (T, C) float, servo units; channels : names (rig
    order); units : per channel ("ticks" | "us"), may be empty; desired : (T, C) or None,
    the clamped positions the targets were planned from (so :func:`calib.slowed` can plan
    them again at a lower speed; a stored track has none).
    """

    times: np.ndarray
    values: np.ndarray
    channels: tuple[str, ...]
    report: TargetReport = field(default_factory=lambda: TargetReport("stored"))
    units: tuple[str, ...] = field(default=())
    desired: np.ndarray | None = None

    def retimed(self, times: np.ndarray) -> ServoTrack:
        """The same samples on other ``times`` (e.g. moved onto an output's audio time)."""
        return ServoTrack(np.asarray(times, float), self.values, self.channels, self.report,
                          self.units, self.desired)

    @property
    def rate(self) -> float:
        n = self.times.size
        return 0.0 if n < 2 else float((n - 1) / (self.times[-1] - self.times[0]))

    @property
    def duration(self) -> float:
        """Time of the last sample [s]."""
        return float(self.times[-1]) if self.times.size else 0.0

    def __len__(self) -> int:
        return int(self.times.size)

    def column(self, name: str) -> np.ndarray:
        """One channel's targets, ``(T,)``."""
        try:
            return self.values[:, self.channels.index(name)]
        except ValueError:
            raise InputError(f"no channel {name!r}; expected one of: "
                             f"{', '.join(self.channels)}", field=name) from None

    # -- resampling -------------------------------------------------------------------
    def sample(self, t: float | np.ndarray) -> np.ndarray:
        """Targets at time(s) ``t`` [s], linear between samples and held at the ends:
        ``(C,)`` for a scalar, ``(N, C)`` for ``(N,)``. Index arithmetic on the uniform
        grid, one blend of two rows per time (no per-channel search)."""
        n = self.times.size
        tt = np.asarray(t, dtype=float)
        if n == 1:
            return np.broadcast_to(self.values[0], (*tt.shape, self.values.shape[1])).copy()
        pos = np.clip((tt - self.times[0]) * self.rate, 0.0, n - 1.0)
        i = np.minimum(pos.astype(int), n - 2)
        w = (pos - i)[..., None]
        return self.values[i] * (1.0 - w) + self.values[i + 1] * w

    def shifted(self, lead: np.ndarray) -> ServoTrack:
        """The same times, each channel's value taken ``lead[c]`` s later (held at the end):
        sampled at audio time ``a`` it gives what channel ``c`` must be sent at ``a`` to
        arrive ``lead[c]`` later, when the sound needs it. lead: (C,) s."""
        lead = np.asarray(lead, dtype=float)
        if lead.shape != (self.values.shape[1],):
            raise ValueError(f"expected {self.values.shape[1]} leads, got {lead.shape}")
        if not lead.any():
            return self
        values = np.column_stack([np.interp(self.times + lead[c], self.times,
                                            self.values[:, c])
                                  for c in range(self.values.shape[1])])
        return ServoTrack(self.times, values, self.channels, self.report, self.units)

    def from_time(self, start: float) -> ServoTrack:
        """The track from ``start`` s on, on a grid of the same rate starting at 0 there
        (linear interpolation keeps the slew limits of the stored track)."""
        if start <= 0:
            return self
        dt = 1.0 / self.rate
        t = np.arange(int(np.floor((self.times[-1] - start) / dt + 1e-9)) + 1) * dt
        desired = None
        if self.desired is not None:
            desired = ServoTrack(self.times, self.desired, self.channels).sample(start + t)
        return ServoTrack(t, self.sample(start + t), self.channels, self.report, self.units,
                          desired)

    # -- files ------------------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> Path:
        """Write ``.npz`` (times, values, channels, units), atomically."""
        with atomic_write(path, "wb") as fh:
            np.savez_compressed(fh, times=np.asarray(self.times, float),
                                values=np.asarray(self.values, float),
                                channels=np.array(self.channels),
                                units=np.array(tuple(self.units)))
        return Path(path)

    @classmethod
    def load(cls, path: str | os.PathLike) -> ServoTrack:
        """Read a servo track written by :meth:`save`; a bad file is one ``InputError``
        naming it (and the array)."""
        src = str(path)
        check_npz(path, src, what="servo file")
        try:
            with np.load(path, allow_pickle=False) as z:
                for k in ("times", "values", "channels"):
                    if k not in z:
                        raise InputError("missing array", source=src, field=k)
                raw_t, raw_v, raw_c = z["times"], z["values"], z["channels"]
                raw_u = z["units"] if "units" in z else np.array([], dtype="U1")
        except NPZ_ERRORS as e:
            raise InputError(f"not a readable servo file ({one_line(str(e))[:120]})",
                             source=src) from None
        for name, a in (("times", raw_t), ("values", raw_v)):
            if a.dtype.kind not in "iuf":
                raise InputError(f"expected numbers, got an array of {a.dtype}", source=src,
                                 field=name)
        for name, a in (("channels", raw_c), ("units", raw_u)):
            if a.ndim != 1 or (a.size and a.dtype.kind != "U"):  # no units: an empty array
                raise InputError(f"expected names (strings), got an array of {a.dtype}",
                                 source=src, field=name)
        times = np.asarray(raw_t, float)
        values = np.asarray(raw_v, float)
        channels = tuple(check_name(str(c), field="channels", source=src, what="a channel name")
                         for c in raw_c)
        units = tuple(str(u) for u in raw_u)
        if times.ndim != 1 or times.size < 2 or values.shape != (times.size, len(channels)):
            raise InputError(f"expected times (T,) and values (T, {len(channels)}), got "
                             f"{times.shape} and {values.shape}", source=src)
        if not (np.all(np.isfinite(values)) and np.all(np.isfinite(times))
                and np.all(np.diff(times) > 0)):
            raise InputError("values must be finite and times increasing", source=src)
        if not (abs(times[0]) <= MAX_DURATION_S and abs(times[-1]) <= MAX_DURATION_S):
            raise InputError(f"times reach {max(abs(times[0]), abs(times[-1])):g} s; expected "
                             f"at most {MAX_DURATION_S:g} s (an hour)", source=src,
                             field="times")
        track = cls(times, values, channels, TargetReport("stored"), units)
        if not MIN_RATE <= track.rate <= MAX_RATE:
            raise InputError(f"{track.rate:g} frames per second; expected {MIN_RATE:g} … "
                             f"{MAX_RATE:g}", source=src, field="times")
        return track


#: Frame rates a servo file may have [Hz].
MIN_RATE, MAX_RATE = 1.0, 1000.0
