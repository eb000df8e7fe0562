"""Lips from the sound alone: loudness → jaw, spectral shape → rounding / spreading and lip
opening, pauses and nasal-murmur-like quiet stretches → closed lips.

For a voice with no transcript (a recording, a microphone). One feature/mapping core with
two front ends that give the same frames: :func:`acoustic_track` (a whole recording →
``Track``) and :class:`AcousticFollower` (``push(samples)`` → the frames completed so far,
for a live input). Everything is framewise numpy: the recursive smoothers are written as
cumulative maxima and one-pole ``lfilter`` calls carrying their state from push to push.
Settings are data (``lipmodel/data/acoustic.toml``).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from scipy.signal import lfilter

from ..datafiles import read_toml
from ..errors import DataFileError, InputError
from ..params import INDEX, LOWER, N_PARAMS, UPPER, as_params
from ..track import Track

#: Frame rates a follower runs at [Hz] (as the streamer's).
MIN_RATE, MAX_RATE = 1.0, 1000.0
#: Band edges [Hz]: F1 estimate, F2 estimate, the murmur's low band, the whole voice band.
F1_BAND, F2_BAND, MURMUR_BAND, VOICE_BAND = (200.0, 1000.0), (800.0, 3000.0), \
    (80.0, 500.0), (80.0, 4000.0)
#: Level of digital silence [dB] (keeps log10 finite).
SILENT_DB = -120.0
POSES = ("open", "round", "spread", "closed")

# setting name → (TOML table, key, "num" | "pair")
_SCHEMA: dict[str, tuple[str, str, str]] = {
    "window_ms": ("analysis", "window_ms", "num"),
    "gain_db": ("level", "gain_db", "num"),
    "gate_db": ("level", "gate_db", "num"),
    "floor_db": ("level", "floor_db", "num"),
    "ceiling_db": ("level", "ceiling_db", "num"),
    "attack_ms": ("level", "attack_ms", "num"),
    "release_db_per_s": ("level", "release_db_per_s", "num"),
    "open_f1_hz": ("shape", "open_f1_hz", "pair"),
    "round_f2_hz": ("shape", "round_f2_hz", "pair"),
    "spread_f2_hz": ("shape", "spread_f2_hz", "pair"),
    "shape_smooth_ms": ("shape", "smooth_ms", "num"),
    "murmur_low": ("closure", "murmur_low", "pair"),
    "murmur_drop_db": ("closure", "murmur_drop_db", "pair"),
    "dip_db": ("closure", "dip_db", "pair"),
    "peak_release_db_per_s": ("closure", "peak_release_db_per_s", "num"),
    "pause_ms": ("closure", "pause_ms", "num"),
    "closure_smooth_ms": ("closure", "smooth_ms", "num"),
    "jaw_max": ("mapping", "jaw_max", "num"),
    "jaw_openness": ("mapping", "jaw_openness", "num"),
    "closure_jaw": ("mapping", "closure_jaw", "num"),
}
_POSITIVE = ("window_ms", "release_db_per_s", "peak_release_db_per_s")
_NONNEGATIVE = ("attack_ms", "shape_smooth_ms", "pause_ms", "closure_smooth_ms")
_UNIT = ("jaw_max", "jaw_openness", "closure_jaw")


@dataclass(frozen=True)
class AcousticSettings:
    """The follower's settings (see ``lipmodel/data/acoustic.toml`` for each one's meaning);
    ``poses`` maps ``open round spread closed`` to (21,) parameter vectors."""

    window_ms: float
    gain_db: float
    gate_db: float
    floor_db: float
    ceiling_db: float
    attack_ms: float
    release_db_per_s: float
    open_f1_hz: tuple[float, float]
    round_f2_hz: tuple[float, float]
    spread_f2_hz: tuple[float, float]
    shape_smooth_ms: float
    murmur_low: tuple[float, float]
    murmur_drop_db: tuple[float, float]
    dip_db: tuple[float, float]
    peak_release_db_per_s: float
    pause_ms: float
    closure_smooth_ms: float
    jaw_max: float
    jaw_openness: float
    closure_jaw: float
    poses: dict[str, np.ndarray]
    source: str = "lipmodel/data/acoustic.toml"

    def with_overrides(self, **overrides: float | tuple[float, float]) -> AcousticSettings:
        """A copy with some values replaced (names as the fields, e.g. ``gain_db=12``);
        an unknown name or a bad value is an ``InputError`` naming it."""
        for name in overrides:
            if name not in _SCHEMA:
                raise InputError(f"unknown acoustic setting; expected one of "
                                 f"{', '.join(_SCHEMA)}", field=name)
        vals = {n: _value(v, _SCHEMA[n][2], "override", n) for n, v in overrides.items()}
        return _checked(replace(self, **vals), "override")


def load_acoustic_settings(path: str | os.PathLike | None = None,
                           **overrides: float | tuple[float, float]) -> AcousticSettings:
    """The shipped settings, each value replaced by the user's file at ``path`` where it
    has one, then by ``overrides``. A bad file or value is one error naming it."""
    doc, src = read_toml(None, "acoustic.toml")
    user: dict[str, Any] = {}
    if path is not None:
        user, src = read_toml(path, "acoustic.toml")
        for table in user:
            if table not in {s for s, _, _ in _SCHEMA.values()} | {"poses"}:
                raise DataFileError("unknown table; expected analysis, level, shape, "
                                    "closure, mapping or poses", source=src, field=table)
    vals: dict[str, Any] = {}
    for name, (table, key, kind) in _SCHEMA.items():
        mine = user.get(table, {})
        if not isinstance(mine, dict):
            raise DataFileError("expected a table", source=src, field=table)
        raw = mine[key] if key in mine else doc[table][key]
        vals[name] = _value(raw, kind, src, f"{table}.{key}")
    for table, keys in user.items():
        if table != "poses" and isinstance(keys, dict):
            known = {k for t, k, _ in _SCHEMA.values() if t == table}
            extra = sorted(set(keys) - known)
            if extra:
                raise DataFileError(f"unknown key; expected one of {', '.join(sorted(known))}",
                                    source=src, field=f"{table}.{extra[0]}")
    poses = {}
    user_poses = user.get("poses", {})
    for name in POSES:
        entry = user_poses.get(name, doc["poses"][name])
        if not isinstance(entry, dict):
            raise DataFileError("expected a table of parameter = value", source=src,
                                field=f"poses.{name}")
        try:
            poses[name] = as_params(entry, source=src)
        except InputError as e:
            raise DataFileError(str(e).removeprefix(f"{src}: "), source=src,
                                field=f"poses.{name}") from None
    extra = sorted(set(user_poses) - set(POSES))
    if extra:
        raise DataFileError(f"unknown pose; expected one of {', '.join(POSES)}", source=src,
                            field=f"poses.{extra[0]}")
    settings = _checked(AcousticSettings(**vals, poses=poses, source=src), src)
    return settings.with_overrides(**overrides) if overrides else settings


def _value(raw: Any, kind: str, src: str, field: str) -> float | tuple[float, float]:
    if kind == "pair":
        if not (isinstance(raw, list | tuple) and len(raw) == 2
                and all(_is_number(x) for x in raw)) or raw[0] == raw[1]:
            raise DataFileError(f"expected two different numbers [a, b], got {raw!r}",
                                source=src, field=field)
        return float(raw[0]), float(raw[1])
    if not _is_number(raw):
        raise DataFileError(f"expected a number, got {raw!r}", source=src, field=field)
    return float(raw)


def _is_number(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and np.isfinite(x)


def _checked(s: AcousticSettings, src: str) -> AcousticSettings:
    for name in _POSITIVE:
        if not getattr(s, name) > 0:
            raise InputError(f"must be positive, got {getattr(s, name):g}", source=src,
                             field=name)
    for name in _NONNEGATIVE:
        if getattr(s, name) < 0:
            raise InputError(f"must not be negative, got {getattr(s, name):g}", source=src,
                             field=name)
    for name in _UNIT:
        if not 0.0 <= getattr(s, name) <= 1.0:
            raise InputError(f"must be 0 … 1, got {getattr(s, name):g}", source=src,
                             field=name)
    if not s.floor_db < s.ceiling_db:
        raise InputError(f"floor_db {s.floor_db:g} must be below ceiling_db "
                         f"{s.ceiling_db:g}", source=src, field="floor_db")
    return s


def _ramp(x: np.ndarray, pair: tuple[float, float]) -> np.ndarray:
    a, b = pair
    return np.minimum(np.maximum((x - a) / (b - a), 0.0), 1.0)  # (np.clip: 3× slower here)


def _ramp1(x: float, pair: tuple[float, float]) -> float:
    """:func:`_ramp` of one number."""
    a, b = pair
    return min(max((x - a) / (b - a), 0.0), 1.0)


def _pole_step(x: float, a: float, prev: float) -> float:
    """One step of :func:`_one_pole`."""
    return x if a == 0.0 else a * prev + (1.0 - a) * x


def _pole(time_s: float, dt: float) -> float:
    """One-pole coefficient for a time constant (0: no smoothing)."""
    return 0.0 if time_s <= 0 else float(np.exp(-dt / time_s))


def _decaying_max(x: np.ndarray, prev: float, drop: float) -> np.ndarray:
    """``y[n] = max(x[n], y[n-1] - drop)`` from ``y[-1] = prev``, without a loop: the
    running maximum of ``x[j] + j·drop``, less ``n·drop``."""
    n = np.arange(x.size, dtype=float)
    y = np.maximum.accumulate(x + n * drop) - n * drop
    return np.maximum(y, prev - (n + 1.0) * drop)


def _one_pole(x: np.ndarray, a: float, prev: float) -> np.ndarray:
    """``y[n] = a·y[n-1] + (1-a)·x[n]`` from ``y[-1] = prev``."""
    if a == 0.0:
        return x.copy()
    if x.size == 1:  # a live follower's usual block: lfilter's call costs 20× the sum
        return a * prev + (1.0 - a) * x
    y, _ = lfilter([1.0 - a], [1.0, -a], x, zi=[a * prev])
    return y


def _hold(x: np.ndarray, valid: np.ndarray, prev: float) -> np.ndarray:
    """``x`` with each invalid frame replaced by the last valid value (``prev`` before
    the first)."""
    if x.size == 1:  # a live follower's usual block
        return x if valid[0] else np.array([prev])
    idx = np.where(valid, np.arange(x.size), -1)
    last = np.maximum.accumulate(idx)
    return np.where(last >= 0, x[np.maximum(last, 0)], prev)


class AcousticFollower:
    """Streaming acoustic lip follower: :meth:`push` mono samples as they come, get back the
    ``(k, 21)`` lip-parameter frames completed so far, at ``rate`` frames per second.

    Frame ``n`` is centred on audio time ``n / rate`` (a window of ``window_ms`` around
    it), so it is complete — and returned — :attr:`latency_s` after that time.
    ``count`` is the number of frames returned so far; :attr:`level_db`,
    :attr:`loudness` and :attr:`gate_open` describe the latest one (for a level meter).
    """

    def __init__(self, sample_rate: float, rate: float = 100.0,
                 settings: AcousticSettings | None = None,
                 **overrides: float | tuple[float, float]) -> None:
        if not (np.isfinite(sample_rate) and sample_rate >= 1000):
            raise InputError(f"sample rate must be at least 1000 Hz, got {sample_rate:g}",
                             field="sample_rate")
        if not (np.isfinite(rate) and MIN_RATE <= rate <= MAX_RATE):
            raise InputError(f"frame rate must be {MIN_RATE:g} … {MAX_RATE:g} Hz, got "
                             f"{rate:g}", field="rate")
        s = settings or load_acoustic_settings()
        self.settings = s.with_overrides(**overrides) if overrides else s
        self.sample_rate, self.rate = float(sample_rate), float(rate)
        s = self.settings
        self.window = max(16, round(s.window_ms * 1e-3 * self.sample_rate))
        self._half = self.window // 2
        self._nfft = 1 << int(np.ceil(np.log2(self.window)))
        self._taper = np.hanning(self.window)
        f = np.fft.rfftfreq(self._nfft, 1.0 / self.sample_rate)
        band = lambda lo, hi: (f >= lo) & (f < hi)  # noqa: E731
        b1, b2 = band(*F1_BAND), band(*F2_BAND)
        # one (F, 6) weight matrix: F1 power and centroid, F2 power and centroid, the murmur
        # band, the voice band
        self._bands = np.column_stack([b1, b1 * f, b2, b2 * f, band(*MURMUR_BAND),
                                       band(*VOICE_BAND)]).astype(float)
        dt = 1.0 / self.rate
        self._a_attack = _pole(s.attack_ms * 1e-3, dt)
        self._a_shape = _pole(s.shape_smooth_ms * 1e-3, dt)
        self._a_close = _pole(s.closure_smooth_ms * 1e-3, dt)
        self._drop = s.release_db_per_s * dt
        self._peak_drop = s.peak_release_db_per_s * dt
        self._pause_frames = s.pause_ms * 1e-3 * self.rate
        p = s.poses
        self._lips = np.stack([p["open"], p["round"], p["spread"]])  # (3, 21)
        self._lips[:, INDEX["open_jaw"]] = 0.0
        self._closed = p["closed"].copy()
        self._closed[INDEX["open_jaw"]] = 0.0
        self._poses = np.vstack([self._lips, self._closed])  # (4, 21): one frame's blend
        # input: samples from absolute index ``_start`` on (the window before sample 0 is 0)
        self._buf = np.zeros(self._half, dtype=np.float64)
        self._start = -self._half
        self._total = 0
        self.count = 0
        self._flushed = False
        # state carried from push to push
        self._env = self._peak = SILENT_DB
        self._loud_db = s.floor_db
        self._open = self._round = self._spread = 0.0
        self._open_s = self._round_s = self._spread_s = 0.0
        self._close = 0.0
        self._since_voiced = np.inf  # frames since the last frame above the gate
        self.level_db = SILENT_DB
        self.loudness = 0.0
        self.gate_open = False

    @property
    def latency_s(self) -> float:
        """How long after its centre time a frame is complete: half the window."""
        return (self.window - self._half) / self.sample_rate

    def _centre(self, n: np.ndarray) -> np.ndarray:
        return np.rint(n * (self.sample_rate / self.rate)).astype(np.int64)

    def _centre_of(self, n: int) -> int:
        """:meth:`_centre` of one frame, without an array (rounding the same way)."""
        return round(n * (self.sample_rate / self.rate))

    def _end(self, n: int) -> int:
        """Absolute sample index just past frame ``n``'s window."""
        return self._centre_of(n) - self._half + self.window

    def push(self, samples: np.ndarray) -> np.ndarray:
        """Add mono samples (S,); returns the frames they completed, ``(k, 21)``."""
        if self._flushed:
            raise RuntimeError("push after flush: make a new follower")
        x = np.asarray(samples, dtype=np.float64).reshape(-1)
        if not math.isfinite(x.sum()):  # (a sum is finite only if every sample is)
            x = np.nan_to_num(x, nan=0.0, posinf=1.0, neginf=-1.0)
        self._buf = np.concatenate([self._buf, x])
        self._total += x.size
        return self._frames(self._total)

    def flush(self) -> np.ndarray:
        """The frames left whose centre lies within the samples pushed (their windows
        padded with silence); the follower takes no more samples after this."""
        if self._flushed:
            return np.zeros((0, N_PARAMS))
        last = int(np.floor((self._total - 0.5) * self.rate / self.sample_rate))
        self._buf = np.concatenate([self._buf, np.zeros(self.window)])
        self._flushed = True
        return self._frames(self._end(last))

    def _frames(self, available: int) -> np.ndarray:
        """Every frame whose window ends at or before absolute sample ``available``."""
        # frame n is complete when centre(n) - half + window <= available
        n_max = math.floor((available - self.window + self._half)
                           * self.rate / self.sample_rate) + 2
        while n_max > self.count and self._end(n_max - 1) > available:
            n_max -= 1
        if n_max <= self.count:
            return np.zeros((0, N_PARAMS))
        if n_max == self.count + 1:  # a live follower's usual push: one frame, in floats
            b = self._centre_of(self.count) - self._half - self._start
            out = self._one(self._buf[b:b + self.window])
        else:
            n = np.arange(self.count, n_max)
            begin = self._centre(n) - self._half - self._start      # (k,) into the buffer
            frames = self._buf[begin[:, None] + np.arange(self.window)]  # (k, W)
            out = self._map(self._features(frames))
        self.count = n_max
        keep = self._centre_of(self.count) - self._half - self._start
        self._buf = self._buf[max(keep, 0):]
        self._start += max(keep, 0)
        return out

    def _features(self, frames: np.ndarray) -> dict[str, np.ndarray]:
        """Per-frame level [dB] and band measures of a (k, W) block of windows."""
        s = self.settings
        power = np.mean(frames * frames, axis=1)
        level = 10.0 * np.log10(np.maximum(power, 10.0 ** (SILENT_DB / 10.0))) + s.gain_db
        spec = np.abs(np.fft.rfft(frames * self._taper, n=self._nfft, axis=1)) ** 2
        e = spec @ self._bands                                       # (k, 6)
        tiny = 1e-30
        return {"level": level,
                "f1": e[:, 1] / np.maximum(e[:, 0], tiny),
                "f2": e[:, 3] / np.maximum(e[:, 2], tiny),
                "low": e[:, 4] / np.maximum(e[:, 5], tiny)}

    def _one(self, frame: np.ndarray) -> np.ndarray:
        """:meth:`_features` and :meth:`_map` of one window (W,), the same frame (within
        1e-12) in Python floats: on a live input each push makes one frame, and there the
        ~60 array calls on one-element arrays cost more than the sums they do."""
        s = self.settings
        power = float(np.dot(frame, frame)) / frame.size
        level = 10.0 * math.log10(max(power, 10.0 ** (SILENT_DB / 10.0))) + s.gain_db
        spec = np.abs(np.fft.rfft(frame * self._taper, n=self._nfft)) ** 2
        e0, e1, e2, e3, e4, e5 = (spec @ self._bands).tolist()
        tiny = 1e-30
        f1, f2, low = e1 / max(e0, tiny), e3 / max(e2, tiny), e4 / max(e5, tiny)
        voiced = level >= s.gate_db
        heard = level if voiced else SILENT_DB
        env = max(heard, self._env - self._drop)
        env_c = min(max(env, s.floor_db - 1.0), s.ceiling_db)
        loud_db = _pole_step(env_c, self._a_attack, self._loud_db)
        loud = _ramp1(loud_db, (s.floor_db, s.ceiling_db))
        if voiced:  # (noise has no vowel shape: the last one is held through silence)
            self._open = _ramp1(f1, s.open_f1_hz)
            self._round = _ramp1(f2, s.round_f2_hz)
            self._spread = _ramp1(f2, s.spread_f2_hz)
        a = self._a_shape
        open_s = self._open_s = _pole_step(self._open, a, self._open_s)
        round_s = self._round_s = _pole_step(self._round, a, self._round_s)
        spread_s = self._spread_s = _pole_step(self._spread, a, self._spread_s)
        peak = max(heard, self._peak - self._peak_drop)
        drop = peak - level
        murmur = max(_ramp1(low, s.murmur_low) * _ramp1(drop, s.murmur_drop_db),
                     _ramp1(drop, s.dip_db)) if voiced else 0.0
        since = 0.0 if voiced else self._since_voiced + 1.0
        pressed = 1.0 if not voiced and since <= self._pause_frames else 0.0
        close = _pole_step(max(murmur, pressed), self._a_close, self._close)
        self._env, self._peak, self._loud_db = env, peak, loud_db
        self._close, self._since_voiced = close, since
        self.level_db, self.loudness, self.gate_open = level, loud, voiced
        w = loud * (1.0 - close)
        out = np.dot((w * open_s, w * round_s, w * spread_s, close), self._poses)
        out[INDEX["open_jaw"]] = s.jaw_max * loud * (
            1.0 - s.jaw_openness + s.jaw_openness * open_s) * (1.0 - s.closure_jaw * close)
        return np.minimum(np.maximum(out, LOWER), UPPER)[None]

    def _map(self, ft: dict[str, np.ndarray]) -> np.ndarray:
        """Features → smoothed loudness, openness, rounding, spreading, closure → (k, 21)."""
        s = self.settings
        level = ft["level"]
        voiced = level >= s.gate_db
        # loudness: fast rise (one pole), bounded fall (dB per frame), gated frames silent
        env = _decaying_max(np.where(voiced, level, SILENT_DB), self._env, self._drop)
        env_c = np.minimum(np.maximum(env, s.floor_db - 1.0), s.ceiling_db)
        loud_db = _one_pole(env_c, self._a_attack, self._loud_db)
        loud = _ramp(loud_db, (s.floor_db, s.ceiling_db))
        # shape features, held through silence (noise has no vowel shape), then smoothed
        openness = _hold(_ramp(ft["f1"], s.open_f1_hz), voiced, self._open)
        rounding = _hold(_ramp(ft["f2"], s.round_f2_hz), voiced, self._round)
        spreading = _hold(_ramp(ft["f2"], s.spread_f2_hz), voiced, self._spread)
        open_s = _one_pole(openness, self._a_shape, self._open_s)
        round_s = _one_pole(rounding, self._a_shape, self._round_s)
        spread_s = _one_pole(spreading, self._a_shape, self._spread_s)
        # closure: a nasal murmur (low band, well below the recent peak), a deep dip below
        # that peak, or a silence inside speech (a stop's closure); a long pause relaxes
        peak = _decaying_max(np.where(voiced, level, SILENT_DB), self._peak, self._peak_drop)
        drop = peak - level
        murmur = np.maximum(_ramp(ft["low"], s.murmur_low) * _ramp(drop, s.murmur_drop_db),
                            _ramp(drop, s.dip_db)) * voiced
        k = np.arange(level.size)
        last_v = np.maximum.accumulate(np.where(voiced, k, -1))
        since = np.where(last_v >= 0, k - last_v, self._since_voiced + k + 1)
        pressed = ~voiced & (since <= self._pause_frames)
        close = _one_pole(np.maximum(murmur, pressed.astype(float)), self._a_close,
                          self._close)
        # carry the state to the next push
        self._env, self._peak, self._loud_db = float(env[-1]), float(peak[-1]), \
            float(loud_db[-1])
        self._open, self._round, self._spread = float(openness[-1]), float(rounding[-1]), \
            float(spreading[-1])
        self._open_s, self._round_s, self._spread_s = float(open_s[-1]), \
            float(round_s[-1]), float(spread_s[-1])
        self._close, self._since_voiced = float(close[-1]), float(since[-1])
        self.level_db, self.loudness, self.gate_open = float(level[-1]), float(loud[-1]), \
            bool(voiced[-1])
        # the blend: lips by loudness × shape, the jaw by loudness (and openness), then
        # the closure pulls everything towards pressed lips
        w = loud[:, None] * np.column_stack([open_s, round_s, spread_s])   # (k, 3)
        out = w @ self._lips
        jaw = s.jaw_max * loud * (1.0 - s.jaw_openness + s.jaw_openness * open_s)
        out = (1.0 - close)[:, None] * out + close[:, None] * self._closed
        # a closure sets the lips; the jaw goes only part of the way (a murmur is loud)
        j = INDEX["open_jaw"]
        out[:, j] = jaw * (1.0 - s.closure_jaw * close)
        return np.minimum(np.maximum(out, LOWER), UPPER)


def acoustic_track(audio: np.ndarray, sample_rate: float, rate: float = 100.0,
                   settings: AcousticSettings | None = None,
                   **overrides: float | tuple[float, float]) -> Track:
    """A whole recording → ``Track`` of the 21 lip parameters at ``rate`` (frame ``n`` at
    ``n / rate`` s, one per frame centre inside the audio) — the frames an
    :class:`AcousticFollower` gives for the same samples."""
    a = np.asarray(audio)
    if a.ndim != 1 or a.size == 0:
        raise InputError(f"audio must be mono samples (S,), got shape {a.shape}",
                         field="audio")
    follower = AcousticFollower(sample_rate, rate, settings, **overrides)
    values = np.concatenate([follower.push(a), follower.flush()])
    return Track(np.arange(values.shape[0]) / follower.rate, values)


__all__ = ["AcousticFollower", "AcousticSettings", "acoustic_track",
           "load_acoustic_settings"]
