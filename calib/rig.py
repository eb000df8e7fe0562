"""A rig: how a physical mouth is wired — bus, channels (source → table → servo units,
limits, slew limits, latency) and safety settings. Read and written by :mod:`calib.rigfile`."""

from __future__ import annotations

import functools
import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lipmodel.errors import InputError

from .dmx import DmxConfig, DmxOutput
from .sources import Source
from .table import Table


class RigError(InputError):
    """A rig file that cannot be used: names the file, line (where known) and field."""


@dataclass(frozen=True)
class BusConfig:
    """Where the servos are: ``kind`` dynamixel | maestro | sim | feetech | firmata | ssc32 |
    minissc, serial ``port`` (``sim`` = the built-in simulator), ``baud``, Maestro
    ``device`` number, ``protocol`` ("2.0" or "1.0" for Dynamixel, "compact" | "pololu" for
    a Maestro, the range mode "90" | "180" of a Mini SSC, "" for the others)."""

    kind: str
    port: str = "sim"
    baud: int = 1_000_000
    device: int = 12
    protocol: str = "2.0"
    #: sACN / Art-Net settings (kinds ``sacn``, ``artnet``); ``port`` is then ``HOST:PORT``
    dmx: DmxConfig | None = None

    @property
    def simulated(self) -> bool:
        """True when the built-in simulator stands in for hardware."""
        return self.kind == "sim" or self.port == "sim"


@dataclass(frozen=True)
class Safety:
    """Rig-level safety: relax torque after ``idle_relax_s`` without motion, what to do on a
    servo hardware error, how long the ramp to neutral takes, and torque release at end.
    ``watchdog_ms``: how long the hardware itself goes on without a command before it
    stops (a Dynamixel's Bus Watchdog, set on every line; a Maestro's serial timeout, set
    by the user in the Maestro Control Center); 0 = none."""

    idle_relax_s: float = 5.0
    on_hardware_error: str = "stop_all"
    neutral_ramp_s: float = 0.5
    release_torque_at_end: bool = True
    watchdog_ms: float = 0.0


@dataclass(frozen=True)
class Idle:
    """What the mouth does while its figure is silent in a show of several figures:
    ``rest`` at neutral, or ``breathe`` — ``open_jaw`` rises by ``amount`` and falls back
    once every ``period_s`` (a small, slow motion the planner keeps within the slew limits)."""

    mode: str = "rest"
    amount: float = 0.04
    period_s: float = 4.0


@dataclass(frozen=True, eq=False)
class Channel:
    """One servo: what it follows (``source`` → ``table`` → servo units), its hard limits,
    neutral, slew limits [units/s, units/s²], mounting and response latency."""

    name: str
    id: int
    model: str
    units: str
    source: Source
    table: Table
    min: float
    max: float
    neutral: float
    max_velocity: float
    max_acceleration: float
    invert: bool = False
    latency_ms: float = 0.0
    keep: str = "both"
    torque_off_at_end: bool = True
    #: universe, slots and value range on a DMX bus (None on other buses)
    dmx: DmxOutput | None = None

    def to_servo(self, values) -> np.ndarray:
        """Servo positions (not yet clamped) for source values: the table, mirrored about
        neutral when ``invert`` (a servo mounted the other way round)."""
        u = self.table(values)
        return 2.0 * self.neutral - u if self.invert else u

    @property
    def direction(self) -> float:
        """+1 when the servo position rises with the source value, −1 when it falls."""
        return -self.table.direction if self.invert else self.table.direction


@dataclass(eq=False)
class Rig:
    """A whole mouth: bus, channels (in file order) and safety settings."""

    name: str
    bus: BusConfig
    channels: list[Channel]
    safety: Safety = field(default_factory=Safety)
    description: str = ""
    path: Path | None = None
    idle: Idle = field(default_factory=Idle)

    # -- derived arrays (C,) ---------------------------------------------------
    @property
    def names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.channels)

    @functools.cached_property
    def lower(self) -> np.ndarray:
        return _ro(np.array([c.min for c in self.channels], dtype=float))

    @functools.cached_property
    def upper(self) -> np.ndarray:
        return _ro(np.array([c.max for c in self.channels], dtype=float))

    @functools.cached_property
    def neutral(self) -> np.ndarray:
        return _ro(np.array([c.neutral for c in self.channels], dtype=float))

    @functools.cached_property
    def max_velocity(self) -> np.ndarray:
        return _ro(np.array([c.max_velocity for c in self.channels], dtype=float))

    @functools.cached_property
    def max_acceleration(self) -> np.ndarray:
        return _ro(np.array([c.max_acceleration for c in self.channels], dtype=float))

    @functools.cached_property
    def latency_s(self) -> np.ndarray:
        return _ro(np.array([c.latency_ms for c in self.channels], dtype=float) / 1000.0)

    def channel(self, name: str) -> Channel:
        """The channel called ``name``; a clear error listing the names otherwise."""
        for c in self.channels:
            if c.name == name:
                return c
        raise RigError(f"no channel {name!r}; expected one of: {', '.join(self.names)}",
                       source=str(self.path or self.name), field="channel")

    @functools.cached_property
    def uses_landmarks(self) -> bool:
        """Whether any source is measured on the lip surface (asked once per audio block
        by the microphone's mapping: worked out once)."""
        return any(c.source.uses_landmarks for c in self.channels)

    @functools.cached_property
    def source_weights(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The rig's sources as matrices: parameter weights ``(21, C)``, landmark weights
        ``(18, C)`` [1/mm] and constants ``(C,)``; sources = P @ W + D @ WL + const."""
        w = np.stack([c.source.param_vector() for c in self.channels], axis=1)
        wl = np.stack([c.source.landmark_vector() for c in self.channels], axis=1)
        const = np.array([c.source.constant for c in self.channels])
        return _ro(w), _ro(wl), _ro(const)

    # -- identity ----------------------------------------------------------------
    def canonical(self) -> dict[str, Any]:
        """A plain dict of everything that affects motion, independent of formatting."""
        doc = {
            "name": self.name,
            "bus": {k: v for k, v in self.bus.__dict__.items() if k != "dmx"},
            # the hardware's watchdog moves nothing while the host talks: not in the hash
            "safety": {k: v for k, v in self.safety.__dict__.items() if k != "watchdog_ms"},
            "channels": [{
                "name": c.name, "id": c.id, "model": c.model, "units": c.units,
                "source": {"params": sorted(c.source.params.items()),
                           "landmarks": sorted((f"{k[0]}.{k[1]}", w)
                                               for k, w in c.source.landmarks.items()),
                           "constant": c.source.constant},
                "table": c.table.points.tolist(), "min": c.min, "max": c.max,
                "neutral": c.neutral, "max_velocity": c.max_velocity,
                "max_acceleration": c.max_acceleration, "invert": c.invert,
                "latency_ms": c.latency_ms, "keep": c.keep,
                "torque_off_at_end": c.torque_off_at_end,
            } for c in self.channels],
            # only when set, so the hash of a rig without [idle] is what it always was
            **({"idle": self.idle.__dict__} if self.idle != Idle() else {}),
        }
        if self.bus.dmx is not None:  # only DMX rigs carry these (other rigs' hashes stay)
            doc["bus"]["dmx"] = dict(self.bus.dmx.__dict__)
            for d, c in zip(doc["channels"], self.channels, strict=True):
                d["dmx"] = dict(c.dmx.__dict__) if c.dmx is not None else None
        return doc

    @functools.cached_property
    def hash(self) -> str:
        """sha256 (hex) of :meth:`canonical`: stable over comments, whitespace and order of
        keys, changed by any value that moves a servo."""
        blob = json.dumps(self.canonical(), sort_keys=True, separators=(",", ":"),
                          default=float)
        return hashlib.sha256(blob.encode()).hexdigest()

    def __repr__(self) -> str:
        return f"Rig({self.name!r}, bus={self.bus.kind}, channels={list(self.names)})"


def _ro(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


