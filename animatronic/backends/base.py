"""One ``Bus`` interface over every servo controller and the simulator (pyserial-style).

The base class validates every call — shapes, finiteness, each channel's calibrated
limits — and serialises access with one lock; backends implement only ``_open``,
``_close`` and the raw I/O. A goal outside a channel's limits never reaches a backend:
the streamer clamps first (``calib.safety.clamp_step``), this is the last guard.
"""

from __future__ import annotations

import abc
import contextlib
import os
import termios
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import serial

from lipmodel.errors import InputError

from ..errors import BusError, LimitError

#: What a vanished serial port raises under pyserial / the SDK: OSError (EIO),
#: SerialException, termios.error (tcflush on a dead pty), and TypeError/AttributeError
#: when pyserial has already dropped its file descriptor.
PORT_ERRORS: tuple[type[BaseException], ...] = (OSError, serial.SerialException,
                                               termios.error, TypeError, AttributeError)


@dataclass
class Telemetry:
    """One read-back. positions: (C,) servo units, NaN where unread; errors: (C,) int
    hardware-error bits (0 = fine, -1 = did not answer); t: ``time.monotonic()``;
    ok: False when the read itself failed (a lost packet), which is not yet a fault."""

    positions: np.ndarray
    errors: np.ndarray
    t: float
    ok: bool = True


class Bus(abc.ABC):
    """Channels of one rig on one port. Use as a context manager or connect()/close().

    channels: the rig's channels (``name, id, min, max, neutral, max_velocity,
    max_acceleration, …``), in the order of every ``(C,)`` array passed in or out.
    """

    kind = "bus"
    #: Wire units per servo unit (a Maestro's targets are ¼ µs on the wire, µs in the rig).
    WIRE_PER_UNIT = 1.0
    #: True for hobby servos: the controller knows the pulse it sends, not where the horn
    #: is, and a channel that has had no pulse yet has no position (it starts at neutral).
    OPEN_LOOP = False
    #: False where nothing can be read back (a DMX receiver answers nothing): the streamer
    #: makes no read-backs and the sync report says "open loop".
    TELEMETRY = True

    def __init__(self, channels: Sequence[Any], port: str, baud: int = 1_000_000) -> None:
        if not channels:
            raise InputError("a bus needs at least one channel", field="channels")
        names = [str(c.name) for c in channels]
        ids = [int(c.id) for c in channels]
        if len(set(names)) != len(names):
            raise InputError(f"channel names must be unique, got {names}", field="channels")
        if len(set(ids)) != len(ids):
            raise InputError(f"channel ids must be unique, got {ids}", field="channels")
        if not port:
            raise InputError("no port given", field="bus.port")
        if int(baud) <= 0:
            raise InputError(f"baud must be positive, got {baud}", field="bus.baud")
        self.channels = list(channels)
        self.names = tuple(names)
        self.ids = tuple(ids)
        self.port = str(port)
        self.baud = int(baud)
        self.lower = np.array([float(c.min) for c in channels])
        self.upper = np.array([float(c.max) for c in channels])
        if np.any(self.lower >= self.upper):
            i = int(np.argmax(self.lower >= self.upper))
            raise InputError(f"min {self.lower[i]:g} must be below max {self.upper[i]:g}",
                           field=f"channels.{names[i]}")
        self.enabled = np.ones(len(channels), dtype=bool)  # False: stopped (fault)
        self.torque_on = np.zeros(len(channels), dtype=bool)
        self.lock = threading.RLock()
        self.is_open = False
        self.sim: Any = None  # in-process simulator behind a ``sim`` bus, stopped on close
        #: what the bus found that the run should say (one line each; the streamer takes them)
        self.notes: list[str] = []

    # -- lifecycle ----------------------------------------------------------
    def connect(self) -> Bus:
        """Open the port, find every servo, configure it from the rig (torque stays off).
        A port path that does not exist is bad input (a typo), not a fault of the bus."""
        with self.lock:
            if not self.is_open:
                if self.port.startswith("/") and not os.path.exists(self.port):
                    raise InputError("cannot open: no such port (check the name, e.g. "
                                     "ls /dev/ttyUSB* /dev/ttyACM*)", source=self.port,
                                     field="bus.port")
                self._open()
                self.is_open = True
        return self

    def close(self) -> None:
        """Close the port (torque is the caller's business: see ``animatronic.safety``)."""
        with self.lock:
            try:
                if self.is_open:
                    self.is_open = False
                    self._close()
            finally:
                sim, self.sim = self.sim, None
                if sim is not None:
                    sim.__exit__(None, None, None)

    def attach(self, sim: Any) -> None:
        """Own an entered simulator context: it is exited when the bus closes."""
        self.sim = sim

    def reconnect(self) -> None:
        """Close the port and open it again (after it vanished): ping, configure anew."""
        with self.lock:
            if self.is_open:
                self.is_open = False
                with contextlib.suppress(Exception):
                    self._close()
            self._open()
            self.is_open = True

    def __enter__(self) -> Bus:
        return self.connect()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- whole-rig I/O ------------------------------------------------------
    def write_goals(self, values: np.ndarray) -> None:
        """Send one frame of goals ``(C,)`` in one packet; stopped channels are skipped."""
        v = self._check_values(values)
        with self.lock:
            self._require_open()
            self._write_goals(v, self.enabled.copy())

    def read_positions(self) -> np.ndarray:
        """Present positions ``(C,)`` in servo units (NaN for a channel that did not answer)."""
        return self.read_status(errors=False).positions

    def read_status(self, errors: bool = True, positions: bool = True,
                    only: int | None = None) -> Telemetry:
        """Present positions and/or the hardware-error status of each servo (one group
        read each; what is not read is NaN / 0). ``only``: of that channel alone — its
        reply still proves that every goal written before it has left (one port carries
        them in order), for one round trip where a bus asks each servo in turn."""
        with self.lock:
            self._require_open()
            mask = self.enabled.copy()
            if only is not None:
                mask &= np.arange(mask.size) == only
            return self._read_status(mask, errors, positions)

    def torque(self, on: bool, channels: Sequence[int] | None = None) -> None:
        """Torque on/off for all channels (or the given indices)."""
        idx = np.arange(len(self.channels)) if channels is None else np.asarray(channels, int)
        with self.lock:
            self._require_open()
            self._torque(bool(on), idx)
            self.torque_on[idx] = bool(on)

    def arm_watchdog(self) -> None:
        """Set the hardware's own watchdog for a line, so the servos stop by themselves if
        the host falls silent (cleared first: a servo it stopped moves again); nothing
        where the hardware has none the host can set."""
        with self.lock:
            self._require_open()
            self._arm_watchdog()

    def stop_channel(self, index: int) -> None:
        """Torque one channel off and leave it out of every later frame (a faulted servo)."""
        with self.lock:
            self.enabled[index] = False
            if self.is_open:
                self._torque(False, np.array([index]))
            self.torque_on[index] = False

    # -- per-channel access (calibration wizard) -----------------------------
    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise InputError(f"no channel {name!r}; expected one of {', '.join(self.names)}",
                           field="channel") from None

    def set_goal(self, name: str, value: float) -> None:
        """Move one channel (within its limits) without touching the others."""
        i = self.index(name)
        v = float(value)
        if not (np.isfinite(v) and self.lower[i] <= v <= self.upper[i]):
            raise LimitError(f"goal {v:g} outside {self.lower[i]:g} … {self.upper[i]:g}",
                             field=f"channels.{name}")
        with self.lock:
            self._require_open()
            self._set_goal(i, v)

    def present_position(self, name: str) -> float:
        return float(self.read_positions()[self.index(name)])

    def present_current(self, name: str) -> float | None:
        """Present current in mA, or None where the hardware cannot measure it."""
        i = self.index(name)
        with self.lock:
            self._require_open()
            return self._present_current(i)

    def set_torque(self, name: str, on: bool) -> None:
        self.torque(on, [self.index(name)])

    def frame_bytes(self) -> int:
        """Bytes one frame of goals takes on the wire (to bound the frame rate)."""
        return self._frame_bytes(int(self.enabled.sum()))

    def max_rate(self, share: float = 0.5) -> float:
        """Highest frame rate at which goals use at most ``share`` of the wire's time
        (the rest is for read-backs); 10 bits per byte."""
        return share * self.baud / (10.0 * max(self.frame_bytes(), 1))

    def rate_note(self) -> str:
        """Why :meth:`max_rate` is what it is (for the error of a too-fast ``--rate``)."""
        return f"a frame is {self.frame_bytes()} bytes at {self.baud} baud"

    # -- helpers ------------------------------------------------------------
    def _check_values(self, values: np.ndarray) -> np.ndarray:
        v = np.asarray(values, dtype=float)
        if v.shape != (len(self.channels),):
            raise BusError(f"expected {len(self.channels)} goals, got shape {v.shape}",
                           field="goals")
        inside = np.minimum(np.maximum(v, self.lower), self.upper)  # (NaN stays NaN)
        if not (np.abs(inside - v) <= 1e-6)[self.enabled].all():
            bad = ~(np.abs(inside - v) <= 1e-6) & self.enabled
            i = int(np.argmax(bad))
            raise LimitError(f"goal {v[i]:g} outside {self.lower[i]:g} … {self.upper[i]:g}",
                             field=f"channels.{self.names[i]}")
        return inside

    def _unread(self) -> tuple[np.ndarray, np.ndarray]:
        """A read-back's (C,) positions and errors before anything is read: NaN and 0."""
        n = len(self.channels)
        return np.full(n, np.nan), np.zeros(n, dtype=int)

    def _require_open(self) -> None:
        if not self.is_open:
            raise BusError(f"{self.port}: bus is not connected")

    # -- what a backend implements -------------------------------------------
    def _arm_watchdog(self) -> None:  # noqa: B027 (most hardware has none to set)
        """A backend with a watchdog the host sets (a Dynamixel's Bus Watchdog) does it."""

    @abc.abstractmethod
    def _open(self) -> None: ...

    @abc.abstractmethod
    def _close(self) -> None: ...

    @abc.abstractmethod
    def _write_goals(self, values: np.ndarray, mask: np.ndarray) -> None: ...

    @abc.abstractmethod
    def _read_status(self, mask: np.ndarray, errors: bool, positions: bool = True
                     ) -> Telemetry: ...

    @abc.abstractmethod
    def _torque(self, on: bool, indices: np.ndarray) -> None: ...

    @abc.abstractmethod
    def _set_goal(self, index: int, value: float) -> None: ...

    @abc.abstractmethod
    def _present_current(self, index: int) -> float | None: ...

    @abc.abstractmethod
    def _frame_bytes(self, n: int) -> int: ...
