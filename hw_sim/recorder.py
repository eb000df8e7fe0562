"""What crossed the simulated wire and what the mechanism did: every instruction received
(``time.monotonic()`` stamps, comparable across processes), every goal, torque events, and the
physical positions on a 1 kHz grid, computed on demand from the analytic motion."""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import ClassVar

import numpy as np

SAMPLE_RATE = 1000.0  # Hz, physical position grid

INSTRUCTION_COLUMNS = ("t", "id", "instruction", "length", "crc_ok", "delivered")


class Recorder:
    """Arrays (rows of float64):

    - ``instructions`` (N, 6): t, id, instruction, length in bytes, crc_ok, delivered (0 when
      a fault dropped it before any device heard it);
    - ``goals`` (N, 3): t, id, value, for every goal on the wire (ticks, or ¼ µs on a Maestro,
      µs on the hobby controllers);
    - ``torque`` (N, 3): t, id, on (hobby controllers: an output's pulses starting / stopping);
    - ``watchdog`` (N, 2): t, id, when the device's own communication watchdog fired (a
      Dynamixel's Bus Watchdog, a Maestro's serial timeout: the host fell silent);
    - ``positions`` (M, 3): t, id, physical position, 1 kHz from start to now (or close).
    """

    KINDS: ClassVar[tuple[str, ...]] = ("dynamixel", "maestro")  # kinds this class loads
    _by_kind: ClassVar[dict[str, type[Recorder]]] = {}

    def __init_subclass__(cls, **kw: object) -> None:
        super().__init_subclass__(**kw)
        Recorder._by_kind.update(dict.fromkeys(cls.KINDS, cls))

    def __init__(self, kind: str = "dynamixel", enabled: bool = True) -> None:
        self.kind = kind
        self.enabled = enabled  # False: keep nothing (a long run without --record)
        self.t_start = time.monotonic()
        self.t_stop: float | None = None
        self._lock = threading.Lock()
        self._instr: list[tuple[float, int, int, int, int, int]] = []
        self._goals: list[tuple[float, int, float]] = []
        self._torque: list[tuple[float, int, int]] = []
        self._watchdog: list[tuple[float, int]] = []
        self._sources: dict[int, Callable[[np.ndarray], np.ndarray]] = {}
        self._frozen: dict[str, np.ndarray] | None = None

    # --- feeding (the simulators call these) ---------------------------------------------
    def add_source(self, ident: int, sampler: Callable[[np.ndarray], np.ndarray]) -> None:
        """Register a sampler: times (N,) -> physical positions (N,)."""
        if self.enabled:
            self._sources[ident] = sampler

    def instruction(self, t: float, ident: int, instruction: int, length: int,
                    crc_ok: bool = True, delivered: bool = True) -> None:
        if not self.enabled:
            return
        with self._lock:
            self._instr.append((t, ident, instruction, length, int(crc_ok), int(delivered)))

    def goal(self, t: float, ident: int, value: float) -> None:
        if not self.enabled:
            return
        with self._lock:
            self._goals.append((t, ident, value))

    def torque_event(self, t: float, ident: int, on: int) -> None:
        if not self.enabled:
            return
        with self._lock:
            self._torque.append((t, ident, on))

    def watchdog_event(self, t: float, ident: int) -> None:
        if not self.enabled:
            return
        with self._lock:
            self._watchdog.append((t, ident))

    def stop(self) -> None:
        """Freeze the end of the position grid (called when the simulator closes)."""
        if self.t_stop is None:
            self.t_stop = time.monotonic()

    # --- reading -------------------------------------------------------------------------
    @staticmethod
    def _rows(rows: list, width: int) -> np.ndarray:
        return np.array(rows, dtype=np.float64).reshape(-1, width)

    @property
    def instructions(self) -> np.ndarray:
        if self._frozen is not None:
            return self._frozen["instructions"]
        with self._lock:
            return self._rows(self._instr, 6)

    @property
    def goals(self) -> np.ndarray:
        if self._frozen is not None:
            return self._frozen["goals"]
        with self._lock:
            return self._rows(self._goals, 3)

    @property
    def torque(self) -> np.ndarray:
        if self._frozen is not None:
            return self._frozen["torque"]
        with self._lock:
            return self._rows(self._torque, 3)

    @property
    def watchdog(self) -> np.ndarray:
        if self._frozen is not None:  # (recordings saved before it existed have none)
            return self._frozen.get("watchdog", np.zeros((0, 2)))
        with self._lock:
            return self._rows(self._watchdog, 2)

    def goals_of(self, ident: int) -> np.ndarray:
        """(N, 2) t, value of one id's goals."""
        g = self.goals
        return g[g[:, 1] == ident][:, [0, 2]]

    def times(self, since: float | None = None, until: float | None = None) -> np.ndarray:
        """The 1 kHz grid from start (or from ``since``, on the same grid) to stop (or now;
        or ``until``, if sooner)."""
        end = self.t_stop if self.t_stop is not None else time.monotonic()
        if until is not None:
            end = min(end, until)
        k0 = 0 if since is None else max(int(np.ceil((since - self.t_start) * SAMPLE_RATE)), 0)
        n = max(int((end - self.t_start) * SAMPLE_RATE) + 1 - k0, 1)
        return self.t_start + (k0 + np.arange(n)) / SAMPLE_RATE

    @property
    def positions(self) -> np.ndarray:
        if self._frozen is not None:
            return self._frozen["positions"]
        t = self.times()
        blocks = [np.column_stack([t, np.full_like(t, ident), fn(t)])
                  for ident, fn in sorted(self._sources.items())]
        return np.concatenate(blocks) if blocks else np.zeros((0, 3))

    def positions_of(self, ident: int, since: float | None = None,
                     until: float | None = None) -> np.ndarray:
        """(M, 2) t, position of one id on the 1 kHz grid (from ``since`` on, up to
        ``until``: a live recording of hours need not be computed whole for a few seconds)."""
        if self._frozen is None and ident in self._sources:
            t = self.times(since, until)
            return np.column_stack([t, self._sources[ident](t)])
        p = self.positions
        p = p[p[:, 1] == ident][:, [0, 2]]
        if since is not None:
            p = p[p[:, 0] >= since]
        return p if until is None else p[p[:, 0] <= until]

    # --- files ---------------------------------------------------------------------------
    def _arrays(self) -> dict[str, np.ndarray]:
        """What :meth:`save` writes (a subclass adds its own arrays)."""
        return {"instructions": self.instructions, "goals": self.goals,
                "torque": self.torque, "watchdog": self.watchdog,
                "positions": self.positions}

    def _meta(self) -> dict:
        return {"kind": self.kind, "t_start": self.t_start, "t_stop": self.t_stop,
                "sample_rate": SAMPLE_RATE, "instruction_columns": INSTRUCTION_COLUMNS}

    def save(self, path: str | os.PathLike) -> Path:
        """Write an ``.npz`` atomically (temp file in the same directory, then rename)."""
        path = Path(path)
        arrays = {**self._arrays(), "meta": np.array(json.dumps(self._meta()))}
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp",
                                   dir=path.parent if str(path.parent) else ".")
        try:
            with os.fdopen(fd, "wb") as f:
                np.savez_compressed(f, **arrays)
            os.replace(tmp, path)
        except BaseException:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
            raise
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> Recorder:
        """A read-only recorder holding a saved recording's arrays, of the class that wrote
        that kind (a DMX recording loads as a ``DmxRecorder``)."""
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            kind = meta.get("kind", "dynamixel")
            rec = Recorder._by_kind.get(kind, cls)(kind)
            rec._frozen = {k: z[k] for k in z.files if k != "meta"}
        rec.t_start, rec.t_stop = meta["t_start"], meta["t_stop"]
        return rec


def load(path: str | os.PathLike) -> Recorder:
    """Load a recording saved by :meth:`Recorder.save` (any device's)."""
    return Recorder.load(path)
