"""Dynamixel Protocol 2.0 through the real ``dynamixel-sdk``: one sync write per frame.

On connect: open the port, ping every id (checking the model), clear the Bus Watchdog,
set return delay and profile velocity/acceleration from the rig (EEPROM/RAM, torque off).
Telemetry is a fast sync read of present position (plain sync read if the bus refuses
the fast one) and, at a lower rate, of the hardware error status.

The Bus Watchdog (address 98) is set from the rig's ``safety.watchdog_ms`` when a line
starts (:meth:`Bus.arm_watchdog`): if the host falls silent longer than that — the port
gone, the process killed — every servo stops by itself. A gap the host itself left (a
stall) is known here, and the next goal re-arms the watchdog first, since the servos
refuse goals after it fired. Closing the bus turns it off again.

The port, pings, register writes and torque are shared with the other SDK buses
(:mod:`.sdk_bus`, which names the SDK's traps); one absent id fails a whole sync read, so a
failed read is followed by pings to find which servo is gone.
"""

from __future__ import annotations

import contextlib
import math
import struct
import time
import tomllib
from collections.abc import Sequence
from importlib import resources
from typing import Any

import dynamixel_sdk as sdk
import numpy as np

from ..errors import BusError, PortLost, WriteRefused
from .base import Telemetry
from .sdk_bus import PING_TRIES, READ_TIMEOUT_S, WRITE_TIMEOUT_S, WRITE_TRIES, SdkBus, no_spin

__all__ = ["PING_TRIES", "READ_TIMEOUT_S", "RETURN_DELAY_US", "WRITE_TIMEOUT_S",
           "WRITE_TRIES", "DynamixelBus", "control_table"]

#: Return Delay Time written on connect [µs]. The factory 500 µs wastes half a
#: millisecond per servo in every read-back; 0 answers at once (as LeRobot configures).
RETURN_DELAY_US = 0.0


def return_delay_units(us: float, units: dict[str, Any]) -> int:
    """The Return Delay Time register value for ``us`` µs (a control table's ``[units]``)."""
    return min(max(round(us / units["return_delay_us"]), 0), units["return_delay_max"])

#: The SDK's baud rates (an error message names them).
DXL_SDK_BAUDS = "9600 … 4000000 from a fixed list"

_no_spin = no_spin  # the name this module had for it

#: Servos found silent, none answering, after which the rest count as silent too.
SILENT_BUS_PINGS = 2
#: Status error "CRC error" (Protocol 2.0's error number 3): the instruction was damaged on
#: the way; it is sent again.
ERR_CRC = 0x03
#: A gap between packets longer than this share of the Bus Watchdog's time may have let
#: it fire: the watchdog is cleared and set again before the next goal.
REARM_SHARE = 0.7
#: How often setting the Bus Watchdog again is tried while the bus does not answer [s].
REARM_RETRY_S = 0.1
#: Every this many hardware-error read-backs, the Bus Watchdog is read too: one that fired
#: though the host kept sending (its packets lost on the bus) is found and set again.
WATCHDOG_CHECK_EVERY = 2


def control_table() -> dict[str, Any]:
    """The X-series control table and units (``dynamixel_x.toml``)."""
    text = resources.files(__package__).joinpath("dynamixel_x.toml").read_text("utf-8")
    return tomllib.loads(text)


class DynamixelBus(SdkBus):
    """X-series servos on one Protocol 2.0 bus (U2D2 or hw_sim's pty).

    return_delay_us: written to every servo on connect (None leaves it as it is); the
    rig format has no field for it, so the default is the module's RETURN_DELAY_US.
    watchdog_ms: the Bus Watchdog set on every line (the rig's ``safety.watchdog_ms``;
    rounded up to 20 ms steps; 0 = off).
    spin: leave the SDK's busy-waiting reads alone (only to measure what they cost).
    """

    kind = "dynamixel"
    SDK = sdk
    SDK_BAUDS = DXL_SDK_BAUDS

    def __init__(self, channels: Sequence[Any], port: str, baud: int = 1_000_000,
                 return_delay_us: float | None = RETURN_DELAY_US, *,
                 watchdog_ms: float = 0.0, spin: bool = False) -> None:
        super().__init__(channels, port, baud, spin=spin)
        self.table = control_table()
        self.return_delay_us = return_delay_us
        units = self.table["units"]
        self.watchdog_units = min(math.ceil(float(watchdog_ms) / units["bus_watchdog_ms"]),
                                  units["bus_watchdog_max"])
        self.watchdog_s = self.watchdog_units * units["bus_watchdog_ms"] / 1000.0
        self.fast_read = True
        self._armed = False  # the Bus Watchdog is set on the servos
        self._stale = False  # …and a gap since may have let it fire
        self._rearm_after = 0.0  # a failed re-arm is tried again from then
        self._error_reads = 0
        #: times a Bus Watchdog was found fired while the host was sending
        self.watchdog_fired = 0
        self._last_tx = 0.0  # monotonic time the last packet left

    def _damaged(self, err: int) -> bool:
        return (err & 0x7F) == ERR_CRC  # an error number, not a bit

    def _packet_handler(self) -> Any:
        return sdk.PacketHandler(2.0)

    def _model_names(self) -> dict[int, str]:
        return {v["number"]: k for k, v in self.table["models"].items()}

    def _torque_enable(self) -> tuple[int, int]:
        addr, size = self.table["control_table"]["torque_enable"]
        return addr, size

    # -- lifecycle: the Bus Watchdog ------------------------------------------------
    def _open(self) -> None:
        self._armed = self._stale = False
        super()._open()

    def _close(self) -> None:
        if self._armed:  # a normal end: the servos must not fire once the host is done
            with contextlib.suppress(BusError):
                self._set_watchdog(0)
        super()._close()

    def _configure(self) -> None:
        ct, units = self.table["control_table"], self.table["units"]
        rpm_per_tick_s = 60.0 / units["ticks_per_rev"]
        for ch in self.channels:
            i = int(ch.id)
            self._write(i, *ct["torque_enable"], 0)
            self._clear_watchdog(i)
            if self.return_delay_us is not None:
                self._write(i, *ct["return_delay_time"],
                            return_delay_units(self.return_delay_us, units))
            vel = float(ch.max_velocity) * rpm_per_tick_s / units["profile_velocity_rpm"]
            acc = (float(ch.max_acceleration) * rpm_per_tick_s * 60.0
                   / units["profile_acceleration_rpm2"])
            top = int(units["profile_max"])
            # 0 would mean "infinite"; at least 1 unit keeps the servo's own limit on. An
            # acceleration of inf (the rig's "no limit") is 0; beyond the register, its top.
            self._write(i, *ct["profile_velocity"], min(max(1, round(vel)), top))
            self._write(i, *ct["profile_acceleration"],
                        min(max(1, round(acc)), top) if math.isfinite(acc) else 0)

    def _clear_watchdog(self, dxl_id: int) -> None:
        """Bus Watchdog off, which also clears its error: a servo an earlier run left in it
        refuses every goal until then. A servo without one (firmware before v38) is fine
        unless the rig asks for it."""
        try:
            self._write(dxl_id, *self.table["control_table"]["bus_watchdog"], 0)
        except WriteRefused:
            if self.watchdog_units:
                raise BusError(f"servo id {dxl_id} has no Bus Watchdog (firmware before "
                               "v38): update it, or set safety.watchdog_ms = 0",
                               field="safety.watchdog_ms") from None

    def _set_watchdog(self, units: int, tries: int = WRITE_TRIES) -> None:
        """Write the Bus Watchdog of every servo still in the run (0 first: it clears a
        watchdog that has fired)."""
        addr, size = self.table["control_table"]["bus_watchdog"]
        self._armed = False
        for k, dxl_id in enumerate(self.ids):
            if self.enabled[k]:
                self._write(dxl_id, addr, size, 0, tries)
                if units:
                    self._write(dxl_id, addr, size, units, tries)
        self._armed, self._stale = bool(units), False

    def _arm_watchdog(self) -> None:
        # already set, with no gap since that could have fired it (a clause that goes on
        # from the last one): nothing to write
        if self.watchdog_units and not (self._armed and not self._stale):
            self._set_watchdog(self.watchdog_units)

    def _keep_watchdog(self) -> None:
        """Before a goal: after a gap that may have let the watchdog fire, set it again
        (while the bus does not answer, a try every REARM_RETRY_S, the goals going out)."""
        now = time.monotonic()
        if self._armed and now - self._last_tx > REARM_SHARE * self.watchdog_s:
            self._stale = True  # (the gap before this very goal)
        if not self._stale or now < self._rearm_after:
            return
        try:
            self._set_watchdog(self.watchdog_units, tries=1)
        except BusError:
            self._armed = self._stale = True  # still set on the servos, and not confirmed
            self._rearm_after = time.monotonic() + REARM_RETRY_S

    def _check_watchdog(self) -> None:
        """Read the Bus Watchdog: one that fired (-1) is set again before the next goal."""
        if not self._group_read(self._wd_read):
            return  # a lost read-back: the next check will tell
        addr, size = self.table["control_table"]["bus_watchdog"]
        fired = [i for i in self._read_ids if self._wd_read.getData(i, addr, size) == 0xFF]
        if fired:
            self._stale = True
            self.watchdog_fired += 1
        if fired and self.watchdog_fired == 1:  # said once; counted always
            self.notes.append(f"{self.port}: the Bus Watchdog of servo id "
                              f"{', '.join(map(str, fired))} fired while the host was "
                              "sending (packets lost on the bus?): set again")

    def _make_groups(self) -> None:
        ct = self.table["control_table"]
        self._pos_read = sdk.GroupSyncRead(self._port, self._ph, *ct["present_position"])
        self._err_read = sdk.GroupSyncRead(self._port, self._ph, *ct["hardware_error_status"])
        self._wd_read = sdk.GroupSyncRead(self._port, self._ph, *ct["bus_watchdog"])
        self._read_ids: tuple[int, ...] = ()
        self._read_key = b""  # the mask the read groups were last set for
        self._set_read_ids(self.enabled)
        # Fast sync read if the bus supports it; otherwise the plain sync read.
        self.fast_read = True
        if not self._group_read(self._pos_read):
            self.fast_read = False
            if not self._group_read(self._pos_read):
                raise BusError(f"{self.port}: sync read of present position fails")

    def _set_read_ids(self, mask: np.ndarray) -> None:
        key = np.asarray(mask, dtype=bool).tobytes()
        if key == self._read_key:
            return
        self._read_key = key
        ids = tuple(i for i, m in zip(self.ids, mask, strict=True) if m)
        if ids == self._read_ids:
            return
        for g in (self._pos_read, self._err_read, self._wd_read):
            g.clearParam()
            for i in ids:
                g.addParam(i)
        self._read_ids = ids

    # -- raw I/O ------------------------------------------------------------
    def _io(self, fn: Any, *args: Any) -> Any:
        """The SDK call (:meth:`SdkBus._io`), noting a gap since the last packet long
        enough for the Bus Watchdog to have fired."""
        now = time.monotonic()
        if self._armed and now - self._last_tx > REARM_SHARE * self.watchdog_s:
            self._stale = True
        self._last_tx = now
        try:
            return super()._io(fn, *args)
        finally:
            self._last_tx = time.monotonic()

    def _group_read(self, group: Any) -> bool:
        fn = group.fastSyncRead if self.fast_read else group.txRxPacket
        return self._io(fn) == sdk.COMM_SUCCESS

    def _write_goals(self, values: np.ndarray, mask: np.ndarray) -> None:
        if not mask.any():
            return
        self._keep_watchdog()
        # GroupSyncWrite's parameter block (id + 4 bytes LE per servo), packed at once and
        # handed to the SDK's own sync-write transmitter in one call.
        ids = [i for i, m in zip(self.ids, mask.tolist(), strict=True) if m]
        goals = np.rint(values[mask]).astype(np.int64).tolist()
        pairs = [x for pair in zip(ids, goals, strict=True) for x in pair]
        param = list(struct.pack("<" + "Bi" * len(ids), *pairs))
        addr, size = self.table["control_table"]["goal_position"]
        result = self._io(self._ph.syncWriteTxOnly, self._port, addr, size, param,
                          len(param))
        if result != sdk.COMM_SUCCESS:
            raise PortLost(f"{self.port}: sync write failed: {self._ph.getTxRxResult(result)}")

    def _read_status(self, mask: np.ndarray, errors: bool, positions: bool = True
                     ) -> Telemetry:
        pos, err = self._unread()
        self._set_read_ids(mask)
        t = time.monotonic()
        if not self._read_ids:
            return Telemetry(pos, err, t, ok=True)
        ct = self.table["control_table"]
        ok = True
        for want, group, item in ((positions, self._pos_read, "present_position"),
                                  (errors, self._err_read, "hardware_error_status")):
            if not want:
                continue
            addr, size = ct[item]
            t0 = time.monotonic()
            ok = self._group_read(group)
            # the servos sample while the request is answered: the read's middle (within
            # half its round trip, ~0.1 ms on a pty, ~1 ms through a USB adapter)
            t = 0.5 * (t0 + time.monotonic())
            if not ok:
                # One silent id fails the whole read: find which by pinging each — unless
                # the first ones pinged are all silent: then nothing answers (the bus),
                # and pinging the rest would only hold up the stream
                answered, silent = False, 0
                for k, dxl_id in enumerate(self.ids):
                    if not mask[k]:
                        continue
                    if answered or silent < SILENT_BUS_PINGS:
                        found = self._ping(dxl_id) is not None
                        answered |= found
                        silent += not found
                        if found:
                            continue
                    err[k] = -1
                if self._armed and (err[mask] < 0).all():
                    self._stale = True  # nothing reaches them: their watchdogs may fire
                break
            for k, dxl_id in enumerate(self.ids):
                if mask[k]:
                    raw = group.getData(dxl_id, addr, size)
                    if item == "present_position":
                        pos[k] = raw - (1 << 32) if raw >= 1 << 31 else raw
                    else:
                        err[k] = raw
        if errors and ok and self._armed:
            self._error_reads += 1
            if self._error_reads % WATCHDOG_CHECK_EVERY == 0:
                self._check_watchdog()
        return Telemetry(pos, err, t, ok=ok)

    def _set_goal(self, index: int, value: float) -> None:
        self._keep_watchdog()
        addr, size = self.table["control_table"]["goal_position"]
        self._write(self.ids[index], addr, size, round(value))

    def _present_current(self, index: int) -> float | None:
        addr, _size = self.table["control_table"]["present_current"]
        dxl_id = self.ids[index]
        self._drop_input()  # a late reply to an earlier transfer is not this one's
        raw, result, _err = self._io(self._ph.read2ByteTxRx, self._port, dxl_id, addr)
        if result != sdk.COMM_SUCCESS:
            raise BusError(f"servo id {dxl_id}: present current read failed: "
                           f"{self._ph.getTxRxResult(result)}")
        raw = raw - (1 << 16) if raw >= 1 << 15 else raw
        model = self.models.get(dxl_id)
        unit = next((m["current_ma"] for m in self.table["models"].values()
                     if m["number"] == model), None)
        return None if unit is None else raw * unit

    def _frame_bytes(self, n: int) -> int:
        # header 4, id, length 2, instruction, address 2, data length 2, n × (id + 4), CRC 2
        return 14 + n * (1 + self.table["control_table"]["goal_position"][1])
