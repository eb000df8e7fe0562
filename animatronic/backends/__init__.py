"""Servo buses behind one interface: ``open_bus(rig)`` picks the backend by ``rig.bus.kind``.

``dynamixel`` (real dynamixel-sdk; Protocol 2.0, or 1.0 for AX/MX), ``feetech`` (real
feetech-servo-sdk), ``maestro``, ``firmata``, ``ssc32``, ``minissc`` (pyserial) or ``sim``
(hw_sim started in-process, driven through the same real backends on its pty; a port of
``sim`` does the same for any kind); ``sacn`` / ``artnet``: DMX over UDP (``backends.dmx``), ``port = "sim"`` a simulated
receiver on 127.0.0.1.
"""

from __future__ import annotations

import hw_sim
from calib import Rig
from calib.dmx import DMX_KINDS

from ..errors import BusError, LimitError, PortLost
from .base import Bus, Telemetry
from .dmx import open_dmx_bus
from .kinds import backend_for
from .sim import open_sim_bus, physical_trace, recorded_trace

__all__ = ["Bus", "BusError", "LimitError", "PortLost", "Telemetry", "open_bus",
           "physical_trace", "recorded_trace"]


def open_bus(rig: Rig, *, port: str | None = None, faults: hw_sim.Faults | None = None
             ) -> Bus:
    """A bus for ``rig``, not yet connected (use ``with`` or ``connect()``).

    A rig whose bus kind or port is ``sim`` gets an in-process ``hw_sim`` (closed with the
    bus). ``port`` overrides the rig's port (e.g. a simulator started with ``animatronic
    sim``); ``faults`` is passed to an in-process simulator."""
    if rig.bus.kind in DMX_KINDS:  # port: HOST:PORT of a DMX receiver
        return open_dmx_bus(rig, port, faults)
    if port is None and rig.bus.simulated:
        return open_sim_bus(rig, faults)
    return backend_for(rig, port or rig.bus.port)
