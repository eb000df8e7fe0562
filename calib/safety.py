"""The last-moment clamp every sender applies to every frame before it reaches the wire."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .rig import Rig

#: Targets within this of what is sent do not count as clamped [servo units].
CLAMP_TOL = 1e-9


def clamp_step(rig: Rig, previous, target, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """What may be sent now: ``target`` (C,) limited to each channel's [min, max] and to
    ``max_velocity · dt`` from ``previous`` (C,), the last values sent, over the actually
    elapsed ``dt`` [s]. A non-finite target holds the previous value. Hard limits win over
    the velocity limit (a previous value outside the limits is pulled straight inside).

    Returns ``(sent (C,), clamped (C,) bool)``; ``clamped`` marks channels where what is
    sent differs from what was asked.
    """
    prev = np.asarray(previous, dtype=float)
    tgt = np.asarray(target, dtype=float)
    n = len(rig.channels)
    if prev.shape != (n,) or tgt.shape != (n,):
        raise ValueError(f"expected previous and target of shape ({n},), got {prev.shape} "
                         f"and {tgt.shape}")
    if not np.all(np.isfinite(prev)):
        raise ValueError("previous positions must be finite (read the servos first)")
    finite = np.isfinite(tgt)
    want = np.where(finite, tgt, prev)
    step = rig.max_velocity * max(float(dt), 0.0) if np.isfinite(dt) else rig.max_velocity * 0.0
    # (minimum/maximum: np.clip's dispatch costs more than the sums on a frame's C values)
    sent = np.minimum(np.maximum(want, prev - step), prev + step)
    sent = np.minimum(np.maximum(sent, rig.lower), rig.upper)
    clamped = ~finite | (np.abs(sent - np.where(finite, tgt, 0.0)) > CLAMP_TOL)
    return sent, clamped
