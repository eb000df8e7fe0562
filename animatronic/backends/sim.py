"""Bus kind ``sim``: start ``hw_sim`` in-process and drive it through the real backend.

The simulated hardware serves the real wire protocol on a pseudo-terminal, so a
``sim`` rig runs exactly the code a real rig runs — the real ``dynamixel-sdk``,
``feetech-servo-sdk`` or pyserial — on the simulator's port. The simulator (``.sim``) stops
with the bus. Every kind has its device: Dynamixel 2.0 / 1.0 and Feetech buses with the
rig's ids and models at neutral, a Maestro, an Arduino running StandardFirmata, an SSC-32,
a Mini SSC, their horns at neutral.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

import hw_sim
from calib import Rig
from calib.dmx import DMX_KINDS

from ..errors import BusError
from .base import Bus
from .dmx import open_dmx_bus
from .dmx_sim import start_dmx_sim
from .kinds import backend_for, hardware

#: An in-process Arduino boots this fast (a real Uno takes ≈ 3.2 s after the reset that
#: opening its port causes; the backend waits up to ``firmata.BOOT_WAIT_S`` for it).
SIM_FIRMATA_BOOT_S = 0.5


def sim_protocol(rig: Rig) -> str:
    """Which hardware a simulated rig stands for (:func:`~.kinds.hardware`): ``maestro``,
    ``dynamixel`` (bus kind ``sim`` is a Protocol 2.0 bus), ``dynamixel1``, ``feetech``,
    ``firmata``, ``ssc32``, ``minissc``; ``sacn`` / ``artnet`` (a DMX receiver on 127.0.0.1,
    ``backends.dmx_sim``)."""
    if rig.bus.kind in DMX_KINDS:
        return rig.bus.kind
    return hardware(rig)


def _hobby_sim(rig: Rig, hw: str, kwargs: dict[str, Any]) -> Any:
    """The simulated pulse controller of a hobby-servo rig, its horns at neutral."""
    ids = [int(c.id) for c in rig.channels]
    kwargs |= {"baud": int(rig.bus.baud), "start_us": {i: float(c.neutral)
                                                        for i, c in zip(ids, rig.channels,
                                                                        strict=True)}}
    if hw == "firmata":
        return hw_sim.FirmataBoard(pins=ids, board="uno" if max(ids) <= 19 else "mega",
                                   boot_s=SIM_FIRMATA_BOOT_S, **kwargs)
    if hw == "ssc32":
        return hw_sim.SSC32(channels=32, servos=ids, **kwargs)
    lo, hi = min(ids), max(ids)
    if hi - lo >= 8:
        raise BusError(f"the simulated Mini SSC has 8 servo numbers; the rig uses {lo} … {hi}",
                       field="channels.id")
    return hw_sim.MiniSSC(channels=8, offset=lo, servos=ids,
                          degrees=int(rig.bus.protocol or 90), **kwargs)


def start_sim(rig: Rig, faults: hw_sim.Faults | None = None) -> Any:
    """Start the rig's simulated hardware (entered context manager); ``.port`` is its pty."""
    if rig.bus.kind in DMX_KINDS:
        return start_dmx_sim(rig, faults)
    protocol = sim_protocol(rig)
    if protocol == "maestro":
        channels = max(max(int(c.id) for c in rig.channels) + 1, 6)
        # as a Maestro the user set up: the serial timeout the rig records, and the factory
        # "on startup or error, the servos turn off" (home = no pulses)
        sim = hw_sim.MaestroController(channels=channels,
                                       timeout_s=rig.safety.watchdog_ms / 1000.0,
                                       home=dict.fromkeys(range(channels), 0),
                                       **({"faults": faults} if faults is not None else {}))
    elif protocol in ("firmata", "ssc32", "minissc"):
        sim = _hobby_sim(rig, protocol, {"faults": faults} if faults is not None else {})
    else:
        ids = [int(c.id) for c in rig.channels]
        kwargs: dict[str, Any] = {
            "baud": int(rig.bus.baud or 1_000_000),
            "models": {int(c.id): str(c.model) for c in rig.channels},
            "positions": {int(c.id): float(c.neutral) for c in rig.channels},
        }
        if faults is not None:
            kwargs["faults"] = faults
        make = {"dynamixel": hw_sim.DynamixelBus, "dynamixel1": hw_sim.Dynamixel1Bus,
                "feetech": hw_sim.FeetechBus}[protocol]
        sim = make(ids, **kwargs)
    sim.__enter__()
    return sim


def open_sim_bus(rig: Rig, faults: hw_sim.Faults | None = None) -> Bus:
    """The rig's backend on a new in-process ``hw_sim``; closing the bus stops the sim,
    which stays reachable as ``bus.sim`` (its ``.recorder`` and ``.monitor``)."""
    if rig.bus.kind in DMX_KINDS:
        return open_dmx_bus(rig, None, faults)
    sim = start_sim(rig, faults)
    try:
        bus = backend_for(rig, sim.port)
    except BaseException:
        sim.__exit__(None, None, None)
        raise
    bus.attach(sim)
    return bus


def physical_trace(bus: Bus, since: float | None = None
                   ) -> tuple[np.ndarray, np.ndarray] | None:
    """The in-process simulator's 1 kHz physical positions ``(times (N,) monotonic, (N, C))``
    in servo units (from monotonic time ``since`` on), or None when the bus has no
    simulator behind it (or it recorded none)."""
    return recorded_trace(getattr(bus.sim, "recorder", None), bus.ids, bus.WIRE_PER_UNIT,
                          since)


def recorded_trace(rec: Any, ids: Sequence[int], wire_per_unit: float,
                   since: float | None = None, until: float | None = None
                   ) -> tuple[np.ndarray, np.ndarray] | None:
    """:func:`physical_trace` from a simulator's recorder (kept after its bus closed)."""
    if rec is None:
        return None
    traces = [rec.positions_of(cid, since, until) for cid in ids]
    if any(tp.size == 0 for tp in traces):
        return None
    n = min(tp.shape[0] for tp in traces)
    values = np.column_stack([tp[:n, 1] for tp in traces]) / wire_per_unit
    return traces[0][:n, 0], values
