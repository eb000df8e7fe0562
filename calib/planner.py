"""Track → servo targets: sources, tables, limits and slew limits with look-ahead.

Plain per-frame clipping makes a slow servo arrive late at every pose it cannot reach in
one frame. Here the key poses of each channel (prominent minima and maxima of its
desired position: a bilabial closure, a vowel's opening peak) are pinned first; a
velocity-feasible path through them is built from Lipschitz envelopes (cones of slope
``v`` around each pose, so a move starts early instead of ending late), then a centred
moving average of ``n >= 2 v / (a dt)`` samples bounds the acceleration without shifting
anything in time. All of it is cumulative min/max and cumsum over (T, C) arrays.

Guarantees, for any track: every value within [min, max]; |Δy| <= v·dt; |Δ²y| <= a·dt².
"""

from __future__ import annotations

import functools
import math
from typing import TYPE_CHECKING

import numpy as np

from lipmodel.model import LipModel
from lipmodel.params import N_PARAMS

from .keys import KEY_PROMINENCE, Keys, find_keys
from .servo_track import ChannelReport, ServoTrack, TargetReport
from .sources import LANDMARKS

if TYPE_CHECKING:
    from lipmodel.track import Track

    from .rig import Rig

#: A pose counts as reached within this fraction of the channel's span (for time misses).
REACH_TOL = 0.005


# -- sources ------------------------------------------------------------------------------
@functools.cache
def _model() -> LipModel:
    """The lip model landmark sources are measured on (built once, on first use)."""
    return LipModel.default()


def landmark_displacements(params: np.ndarray) -> np.ndarray:
    """Landmark displacements from the neutral pose, ``(..., 18)`` [mm], in the order of
    :data:`calib.sources.LANDMARKS` × (x, y, z)."""
    model = _model()
    lm = model.landmarks(params)
    rest = model.landmarks(np.zeros(N_PARAMS))
    return np.concatenate([np.asarray(lm[n]) - np.asarray(rest[n]) for n in LANDMARKS],
                          axis=-1)


def source_values(rig: Rig, track: Track) -> np.ndarray:
    """Each channel's source value over the track, ``(T, C)``."""
    return _sources_ct(rig, track).T


def _weighted(columns: np.ndarray, w: np.ndarray, out: np.ndarray) -> None:
    """out (C, T) += columns (T, K) weighted by w (K, C), term by term: sources name a
    few parameters each, and a tiny BLAS product costs more than the sparse sum."""
    for k, c in zip(*np.nonzero(w), strict=True):
        out[c] += w[k, c] * columns[:, k]


def _sources_ct(rig: Rig, track: Track) -> np.ndarray:
    p = track.full().values
    w, wl, const = rig.source_weights
    s = np.repeat(const[:, None], p.shape[0], axis=1)
    _weighted(p, w, s)
    if rig.uses_landmarks:
        _weighted(landmark_displacements(p), wl, s)
    return s


def _desired_ct(rig: Rig, s: np.ndarray) -> np.ndarray:
    out = np.empty_like(s)
    for c, ch in enumerate(rig.channels):
        out[c] = ch.to_servo(s[c])
    return out


# -- envelopes (arrays are (C, T): channels × samples) ------------------------------------
def _ramp(t: int, step) -> np.ndarray:
    """``step · t`` for t = 0 … T−1, (C, T): the cone offsets the envelopes share."""
    return np.arange(t) * np.asarray(step, dtype=float)[..., None]


def lower_envelope(y: np.ndarray, step, ramp: np.ndarray | None = None) -> np.ndarray:
    """The largest function ≤ ``y`` that changes by at most ``step`` per sample along the
    last axis: ``min_s y[s] + step·|t − s|``; ``+inf`` entries are ignored. y: (C, T),
    step: (C,); ``ramp`` = ``_ramp(T, step)`` when the caller has it."""
    k = _ramp(y.shape[-1], step) if ramp is None else ramp
    fwd = np.minimum.accumulate(y - k, axis=-1)
    fwd += k
    bwd = np.minimum.accumulate((y + k)[..., ::-1], axis=-1)[..., ::-1]
    bwd -= k
    return np.minimum(fwd, bwd, out=fwd)


def upper_envelope(y: np.ndarray, step, ramp: np.ndarray | None = None) -> np.ndarray:
    """The smallest function ≥ ``y`` changing by at most ``step`` per sample."""
    k = _ramp(y.shape[-1], step) if ramp is None else ramp
    fwd = np.maximum.accumulate(y + k, axis=-1)
    fwd -= k
    bwd = np.maximum.accumulate((y - k)[..., ::-1], axis=-1)[..., ::-1]
    bwd += k
    return np.maximum(fwd, bwd, out=fwd)


def box_width(max_velocity: float, max_acceleration: float, dt: float) -> int:
    """Odd moving-average width that turns a velocity-limited path into an
    acceleration-limited one: |Δ²| ≤ 2·v·dt / n ≤ a·dt²."""
    if not math.isfinite(max_acceleration):
        return 1
    n = max(1, math.ceil(2.0 * max_velocity / (max_acceleration * dt) - 1e-9))
    return n if n % 2 else n + 1


def _box(y: np.ndarray, n: int) -> np.ndarray:
    """Centred moving average of odd width ``n`` along the last axis, edges held. (k, T)."""
    if n <= 1:
        return y
    h = n // 2
    pad = np.concatenate([np.repeat(y[:, :1], h, axis=1), y, np.repeat(y[:, -1:], h, axis=1)],
                         axis=1)
    c = np.zeros((y.shape[0], pad.shape[1] + 1))
    np.cumsum(pad, axis=1, out=c[:, 1:])
    return (c[:, n:] - c[:, :-n]) / n


def _plateaus(keys: Keys, h: int, t: int, pick: float) -> tuple[np.ndarray, np.ndarray]:
    """Samples pinned at each key pose: its arrival (the first sample of its hold), or, for
    the kind ``pick`` gives priority (0: minima, 1: maxima), its whole hold from ``h``
    samples early to at least ``h`` after arrival (never into a neighbouring pose), so the
    moving average is exactly there on arrival. Returns first and last pinned sample, (K,) each."""
    whole = keys.high if pick == 1.0 else ~keys.high if pick == 0.0 else np.zeros_like(keys.high)
    a = np.clip(np.where(whole, keys.start - h, keys.start), 0, t - 1)
    # as far past the hold's end as before its start: the pinned stretch (and so the
    # mouth's hold) is centred on the desired hold, not on its arrival
    b = np.minimum(np.where(whole, np.maximum(keys.end, keys.start) + h, keys.start), t - 1)
    if b.size > 1:   # a short kept hold never reaches into the next pose
        b[:-1] = np.minimum(b[:-1], np.maximum(keys.start[1:] - 1, keys.end[:-1]))
    if a.size > 1:   # an early start never reaches back into the previous pose
        a[1:] = np.maximum(a[1:], b[:-1] + 1)
    return a, b


def _feasible(keys: Keys, a: np.ndarray, b: np.ndarray, step: float, pick: float) -> np.ndarray:
    """Values for the key poses that can all be reached in turn at ``step`` per sample;
    ``pick`` 0 keeps the minima (maxima give way), 1 the maxima, 0.5 splits the miss."""
    if keys.value.size < 2:
        return keys.value.copy()
    # collapse each plateau to a point: neighbours are then (a[k+1] − b[k]) samples apart
    pos = np.concatenate([[0.0], np.cumsum(a[1:] - b[:-1])]) * step
    v = keys.value
    low = np.minimum(np.minimum.accumulate(v - pos) + pos,
                     np.minimum.accumulate((v + pos)[::-1])[::-1] - pos)
    high = np.maximum(np.maximum.accumulate(v + pos) - pos,
                      np.maximum.accumulate((v - pos)[::-1])[::-1] + pos)
    return low * (1.0 - pick) + high * pick


def _pin(plateaus: list[tuple[np.ndarray, np.ndarray, np.ndarray]], t: int
         ) -> tuple[np.ndarray, np.ndarray]:
    """Pinned values (C, T) (meaningful where the mask is set) and the mask (C, T) from
    each channel's disjoint sorted plateaus ``(a, b, value)``."""
    c_n = len(plateaus)
    delta = np.zeros((c_n, t + 1), dtype=np.int32)
    for c, (a, b, _) in enumerate(plateaus):
        delta[c, a] += 1
        delta[c, b + 1] -= 1
    mask = np.cumsum(delta, axis=1)[:, :t] > 0
    pinned = np.zeros((c_n, t))
    if any(p[0].size for p in plateaus):
        pinned[mask] = np.concatenate([np.repeat(v, b - a + 1) for a, b, v in plateaus])
    return pinned, mask


# -- planning ---------------------------------------------------------------------------------
_PICK = {"low": 0.0, "high": 1.0, "both": 0.5}


def _smooth_where_needed(y: np.ndarray, n: int, a_lim: float, v_lim: float) -> np.ndarray:
    """``y`` (T,) with the moving average of width ``n`` blended in around the samples
    whose second difference exceeds ``a_lim`` (ramps of ``n`` samples); falls back to
    the moving average everywhere if a blend ramp itself would break either limit (the
    average of a path within ``v_lim`` per sample keeps to both)."""
    bad = np.abs(np.diff(y, n=2)) > a_lim
    if not bad.any():
        return y
    box = _box(y[None], n)[0]
    region = np.zeros(y.size)
    region[1:-1] = bad
    # widen by n each side, then ramp in and out over n samples
    region = np.convolve(region, np.ones(2 * n + 1))[n:n + y.size] > 0
    h = n // 2
    w = np.convolve(region.astype(float), np.ones(n) / n)[h:h + y.size]
    out = y + w * (box - y)
    if (np.abs(np.diff(out, n=2)) > a_lim).any() or (np.abs(np.diff(out)) > v_lim).any():
        return box
    return out


def _through_keys(z: np.ndarray, keys: list[Keys], step: np.ndarray, half: list[int],
                  pick: list[float]) -> np.ndarray:
    """A path within ``step`` per sample through every key pose, on time (rows of z)."""
    c_n, t_n = z.shape
    z = z.copy()
    plateaus = []
    for c in range(c_n):
        k = keys[c]
        a, b = _plateaus(k, half[c], t_n, pick[c])
        f = _feasible(k, a, b, step[c], pick[c])
        plateaus.append((a, b, f))
        # a pose that gives way peaks where it is due, not in a hold beside it: over the
        # samples it owns the path goes no further than the straight lines from the
        # previous pose's pinned end to it (when due) and on to the next pose's pinned
        # start — within the slew limit, since its reduced value is feasible from both
        shrunk_hi = k.high & (f < k.value - 1e-9)
        shrunk_lo = ~k.high & (f > k.value + 1e-9)
        if shrunk_hi.any() or shrunk_lo.any():
            seg = _segments(k, t_n)
            tt = np.arange(t_n)
            j = np.searchsorted(seg, tt, side="right") - 1      # the pose owning each sample
            left_t = np.append(a[0], b[:-1])[j].astype(float)   # first pose: flat before it
            left_v = np.append(f[0], f[:-1])[j]
            right_t = np.append(a[1:], b[-1])[j].astype(float)  # last pose: flat after it
            right_v = np.append(f[1:], f[-1])[j]
            due = a[j].astype(float)
            w_in = np.clip((tt - left_t) / np.maximum(due - left_t, 1.0), 0.0, 1.0)
            w_out = np.clip((tt - due) / np.maximum(right_t - due, 1.0), 0.0, 1.0)
            line = np.where(tt <= due, left_v + (f[j] - left_v) * w_in,
                            f[j] + (right_v - f[j]) * w_out)
            z[c] = np.where(shrunk_hi[j], np.minimum(z[c], line), z[c])
            z[c] = np.where(shrunk_lo[j], np.maximum(z[c], line), z[c])
    pinned, mask = _pin(plateaus, t_n)
    ramp = _ramp(t_n, step)
    # the corridor every on-time path lies in: cones of slope `step` around the poses
    floor = upper_envelope(np.where(mask, pinned, -np.inf), step, ramp)
    ceil = lower_envelope(np.where(mask, pinned, np.inf), step, ramp)
    y = np.minimum(np.maximum(z, floor, out=floor), ceil, out=ceil)
    # a path within `step` per sample, halfway between the lowest and highest such paths
    y = lower_envelope(y, step, ramp) + upper_envelope(y, step, ramp)
    y *= 0.5
    return y


def plan_lookahead(z: np.ndarray, dt: float, vmax: np.ndarray, amax: np.ndarray,
                   keep: list[str], prominence: np.ndarray) -> tuple[np.ndarray, list[Keys]]:
    """Slew-limited paths through each channel's key poses, on time. ``z`` (C, T) is the
    clamped desired position, oriented so that larger = larger source value."""
    c_n = z.shape[0]
    step = vmax * dt * (1.0 - 1e-9)
    widths = [box_width(v, a, dt) for v, a in zip(vmax, amax, strict=True)]
    keys = find_keys(z, prominence)
    out = z.copy()
    # channels the velocity limit never touches keep their desired path exactly
    slow = np.flatnonzero(np.abs(np.diff(z, axis=1)).max(axis=1, initial=0.0) > step)
    if slow.size:
        out[slow] = _through_keys(z[slow], [keys[c] for c in slow], step[slow],
                                  [widths[c] // 2 for c in slow],
                                  [_PICK[keep[c]] for c in slow])
    # smooth (bounding acceleration) only around the samples that need it
    a_lim = amax * dt * dt * (1.0 - 1e-9)
    for c in range(c_n):
        if widths[c] > 1:
            out[c] = _smooth_where_needed(out[c], widths[c], a_lim[c], vmax[c] * dt)
    return out, keys


def plan_clip(z: np.ndarray, dt: float, vmax: np.ndarray, amax: np.ndarray) -> np.ndarray:
    """The baseline: causal per-frame clipping of velocity and acceleration (with braking so
    it does not overshoot), as a streamer without look-ahead would do. A Python loop over
    frames; only for comparison. z: (C, T)."""
    out = np.empty_like(z)
    y = z[:, 0].copy()
    vel = np.zeros(z.shape[0])
    out[:, 0] = y
    finite = np.isfinite(amax)
    a = np.where(finite, amax, 1e300)
    a_dt = np.where(finite, amax * dt, np.inf)
    for t in range(1, z.shape[1]):
        err = z[:, t] - y
        # the fastest speed that can still stop at the target in whole frames:
        # v·dt + v²/(2a) <= |err|
        stop = np.where(finite, a * (np.sqrt(dt * dt + 2.0 * np.abs(err) / a) - dt), np.inf)
        cap = np.minimum(vmax, stop)
        want = np.clip(err / dt, -cap, cap)
        vel = np.clip(np.clip(want, vel - a_dt, vel + a_dt), -vmax, vmax)
        y = y + vel * dt
        out[:, t] = y
    return out


def _segments(keys: Keys, t: int) -> np.ndarray:
    """First sample each key pose owns: from halfway after the previous pose's hold to
    halfway before the next one's. (K,), non-decreasing, starting at 0."""
    seg = np.empty(keys.start.size, dtype=int)
    seg[0] = 0
    seg[1:] = (keys.end[:-1] + keys.start[1:]) // 2 + 1
    return np.maximum.accumulate(np.minimum(seg, t - 1))


def _report_channel(name: str, units: str, z_des: np.ndarray, z_out: np.ndarray,
                    keys: Keys, span: float, dt: float, direction: float,
                    clamped: int) -> ChannelReport:
    tol = REACH_TOL * span
    dev = np.abs(z_out - z_des)
    k = keys.start.size
    if k == 0:
        empty = np.zeros(0)
        return ChannelReport(name, units, clamped, int(np.count_nonzero(dev > tol)),
                             float(dev.max(initial=0.0)), empty, np.zeros(0, "<U3"),
                             empty, empty, empty, empty)
    # the closest approach to each pose within the samples it owns, and when it came
    seg = _segments(keys, z_out.size)
    lengths = np.diff(np.append(seg, z_out.size))
    dist = np.abs(z_out - np.repeat(keys.value, lengths))
    miss = np.minimum.reduceat(dist, seg)
    at = np.repeat(miss, lengths)
    exact = np.flatnonzero(dist <= at)
    near = np.flatnonzero(dist <= at + tol)
    closest = exact[np.minimum(np.searchsorted(exact, seg), exact.size - 1)]
    first = near[np.minimum(np.searchsorted(near, seg), near.size - 1)]
    return ChannelReport(
        name=name, units=units, clamped=clamped, slewed=int(np.count_nonzero(dev > tol)),
        max_deviation=float(dev.max(initial=0.0)),
        key_times=keys.start * dt,
        key_kinds=np.where(keys.high, "max", "min"),
        key_desired=keys.value * direction, key_achieved=z_out[closest] * direction,
        amplitude_miss=miss, time_miss=(first - keys.start) * dt)


def _check_speed(speed: float) -> None:
    if not 0.0 < speed <= 1.0:
        raise ValueError(f"speed must be in (0, 1], got {speed!r}")


def _plan(rig: Rig, z: np.ndarray, dt: float, speed: float, lookahead: bool,
          prominence: float) -> tuple[np.ndarray, list[Keys]]:
    """The oriented, clamped desired positions ``z`` (C, T) planned at ``speed`` of the
    rig's slew limits: the oriented planned positions (C, T), within limits, and each
    channel's key poses."""
    span = rig.upper - rig.lower
    vmax = rig.max_velocity * speed
    if z.shape[1] < 2:
        out, keys = z, [Keys.none() for _ in rig.channels]
    elif lookahead:
        out, keys = plan_lookahead(z, dt, vmax, rig.max_acceleration,
                                   [c.keep for c in rig.channels], prominence * span)
    else:
        out = plan_clip(z, dt, vmax, rig.max_acceleration)
        keys = find_keys(z, prominence * span)
    direction = _direction(rig)
    return np.clip(out * direction, rig.lower[:, None], rig.upper[:, None]) * direction, keys


def _direction(rig: Rig) -> np.ndarray:
    """Each channel's direction (+1 / −1) as a column (C, 1)."""
    return np.array([ch.direction for ch in rig.channels], dtype=float)[:, None]


def _servo_track(rig: Rig, times: np.ndarray, z: np.ndarray, zo: np.ndarray,
                 keys: list[Keys], dt: float, clamped: np.ndarray, kind: str) -> ServoTrack:
    """The servo track of oriented planned positions ``zo`` planned from ``z`` (both
    (C, T)), with its report (``clamped``: desired samples outside the limits per channel)
    and ``z`` kept as its desired path."""
    direction = _direction(rig)
    span = rig.upper - rig.lower
    reports = {ch.name: _report_channel(ch.name, ch.units, z[c], zo[c], keys[c],
                                        float(span[c]), dt, float(direction[c, 0]),
                                        int(clamped[c]))
               for c, ch in enumerate(rig.channels)}
    return ServoTrack(np.asarray(times, float).copy(), np.ascontiguousarray((zo * direction).T),
                      rig.names, TargetReport(kind, reports),
                      tuple(c.units for c in rig.channels),
                      desired=np.ascontiguousarray((z * direction).T))


def targets(rig: Rig, track: Track, *, lookahead: bool = True,
            prominence: float = KEY_PROMINENCE, speed: float = 1.0) -> ServoTrack:
    """Servo targets ``(T, C)`` for ``track`` on ``rig``; see the module docstring.
    ``speed`` (0 < speed <= 1): plan at that fraction of the rig's slew limits (for a bus
    that carries only that much, see :func:`slowed`)."""
    _check_speed(speed)
    raw = _desired_ct(rig, _sources_ct(rig, track))
    lo, hi = rig.lower[:, None], rig.upper[:, None]
    clamped = np.count_nonzero((raw < lo) | (raw > hi), axis=1)
    z = np.clip(raw, lo, hi) * _direction(rig)
    dt = 1.0 / track.rate if len(track) > 1 else 0.0
    zo, keys = _plan(rig, z, dt, speed, lookahead, prominence)
    return _servo_track(rig, track.times, z, zo, keys, dt, clamped,
                        "lookahead" if lookahead else "clip")


def slowed(rig: Rig, servo_track: ServoTrack, speed: float) -> ServoTrack:
    """``servo_track`` re-planned through its own key poses at ``speed`` (0 < speed <= 1)
    of the rig's slew limits, the poses kept on time (less travel where there is no time for
    more). For a bus that can carry only that much: the streamer proves each goal arrived
    before the next may move, and the proof's round trip is time no step may use. Planned
    from the track's ``desired`` positions when it has them (as :func:`targets` at that
    speed, its report too), else from its values (the report kept); the track itself when
    no channel moves faster than that anyway."""
    _check_speed(speed)
    if len(servo_track) < 2 or speed >= 1.0:
        return servo_track
    dt = 1.0 / servo_track.rate
    if not (np.abs(np.diff(servo_track.values, axis=0)).max(axis=0)
            > rig.max_velocity * speed * dt).any():
        return servo_track
    stored = servo_track.desired is None
    src = servo_track.values if stored else servo_track.desired
    z = np.ascontiguousarray(src.T) * _direction(rig)
    zo, keys = _plan(rig, z, dt, speed, True, KEY_PROMINENCE)
    if stored:
        return ServoTrack(servo_track.times, np.ascontiguousarray((zo * _direction(rig)).T),
                          servo_track.channels, servo_track.report, servo_track.units)
    clamped = np.array([servo_track.report[n].clamped if n in servo_track.report.channels
                        else 0 for n in rig.names])
    return _servo_track(rig, servo_track.times, z, zo, keys, dt, clamped,
                        servo_track.report.method)
