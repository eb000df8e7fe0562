"""Hobby servos on an Arduino running StandardFirmata: our own small Firmata client over
pyserial (the bytes of the operations it shares with pyfirmata2 are the same; tests compare).

Why not pyfirmata2: its capability auto-detection fails on StandardFirmata 2.5, it spins a
core for 5 s on connect, and it skips a write that repeats the last angle. The protocol
facts (shared/reference/servos.md §3):
- Opening the port resets an Uno (DTR): the sketch boots for ~3 s, then sends its version
  (``F9 2 5``) and firmware name. Connecting waits for that (or for an answer to a version
  query, from a board that did not reset), bounded by :data:`BOOT_WAIT_S`.
- ``SERVO_CONFIG`` (``F0 70 pin min max F7``) attaches a servo with pulse limits; the first
  goal of a channel sends it just before the goal, so pulses start at that goal. The AVR
  Servo library keeps the limits as 8-bit offsets in 4 µs steps from 544 / 2400 µs: a min
  above 1056 or a max below 1892 wraps round, so the limits sent are the channel's limits
  widened to that window (the channel's own limits hold here, before the wire).
- A goal is an analog write (``E0|pin lsb msb``; ``F0 6F pin lsb msb F7`` above pin 15,
  where ``E0 + pin`` would be another command): StandardFirmata takes values **below 544 as
  degrees**, so rigs keep min >= 544 µs (checked by the rig file and here).
- Pulses off: SET_PIN_MODE OUTPUT detaches the servo (the pin then sits low).
- Read-back: PIN_STATE_QUERY answers the pin's mode and the last value written — the pulse
  the board sends, not where the horn is (open loop).
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from lipmodel.errors import InputError

from ..errors import BusError
from .base import Telemetry
from .serial_bus import RELEASE_TRIES, SerialBus

START_SYSEX, END_SYSEX = 0xF0, 0xF7
ANALOG_MESSAGE, DIGITAL_MESSAGE = 0xE0, 0x90
SET_PIN_MODE, REPORT_VERSION, SYSTEM_RESET = 0xF4, 0xF9, 0xFF
SERVO_CONFIG, EXTENDED_ANALOG, REPORT_FIRMWARE = 0x70, 0x6F, 0x79
PIN_STATE_QUERY, PIN_STATE_RESPONSE, STRING_DATA = 0x6D, 0x6E, 0x71
OUTPUT, SERVO = 0x01, 0x04

#: Servo library defaults and the window its 8-bit limit offsets reach without wrapping.
SERVO_MIN_US, SERVO_MAX_US = 544, 2400
MIN_WINDOW_US = (SERVO_MIN_US - 4 * 127, SERVO_MIN_US + 4 * 128)   # 36 … 1056
MAX_WINDOW_US = (SERVO_MAX_US - 4 * 127, SERVO_MAX_US + 4 * 128)   # 1892 … 2912
#: How long connecting waits for the sketch to report (an Uno takes ~3.2 s after a reset).
BOOT_WAIT_S = 6.0
#: How often a version query goes out while waiting (queries during the boot are lost).
QUERY_EVERY_S = 0.5


def _seven(value: int) -> list[int]:
    return [value & 0x7F, (value >> 7) & 0x7F]


def servo_config(pin: int, min_us: int, max_us: int) -> bytes:
    """SERVO_CONFIG: attach a servo on ``pin`` with pulse limits (14-bit µs, 7 bits a byte)."""
    return bytes([START_SYSEX, SERVO_CONFIG, pin, *_seven(min_us), *_seven(max_us),
                  END_SYSEX])


def analog_write(pin: int, value: int) -> bytes:
    """A value to ``pin``: ANALOG_MESSAGE for pins 0-15, EXTENDED_ANALOG above."""
    if not 0 <= value < 1 << 14:
        raise ValueError(f"pin {pin}: {value} does not fit 14 bits")
    if pin <= 15:
        return bytes([ANALOG_MESSAGE | pin, *_seven(value)])
    return bytes([START_SYSEX, EXTENDED_ANALOG, pin, *_seven(value), END_SYSEX])


def set_pin_mode(pin: int, mode: int) -> bytes:
    return bytes([SET_PIN_MODE, pin, mode])


def pin_state_query(pin: int) -> bytes:
    return bytes([START_SYSEX, PIN_STATE_QUERY, pin, END_SYSEX])


def firmware_query() -> bytes:
    return bytes([START_SYSEX, REPORT_FIRMWARE, END_SYSEX])


def board_limits(lo: float, hi: float) -> tuple[int, int]:
    """SERVO_CONFIG limits for a channel limited to ``lo`` … ``hi`` µs: the nearest the AVR
    Servo library stores exactly (4 µs steps from 544 / 2400) that do not narrow the
    channel, kept inside the window where they do not wrap."""
    lo_us = SERVO_MIN_US + 4 * int(np.floor((lo - SERVO_MIN_US) / 4))
    hi_us = SERVO_MAX_US + 4 * int(np.ceil((hi - SERVO_MAX_US) / 4))
    return (min(max(lo_us, MIN_WINDOW_US[0]), MIN_WINDOW_US[1]),
            min(max(hi_us, MAX_WINDOW_US[0]), MAX_WINDOW_US[1]))


#: Reports of a pin out of servo mode in a row that mean the board reset.
RESET_REPORTS = 2


class FirmataReader:
    """Incoming Firmata bytes → messages: ``("version", major, minor)``, ``("sysex", cmd,
    data)``, ``("analog", pin, value)``, ``("digital", port, value)``. Bytes of a message cut
    short by a command byte, and stray data bytes, are dropped (as the board's parser does)."""

    def __init__(self) -> None:
        self._buf = bytearray()

    def feed(self, data: bytes) -> list[tuple]:
        out: list[tuple] = []
        for b in data:
            buf = self._buf
            if buf and buf[0] == START_SYSEX:
                if b == END_SYSEX:
                    out.append(("sysex", buf[1] if len(buf) > 1 else -1, bytes(buf[2:])))
                    buf.clear()
                elif b & 0x80:  # a command inside a sysex: the sysex is broken
                    buf[:] = bytes([b])
                else:
                    buf.append(b)
                continue
            if b & 0x80:
                buf[:] = bytes([b])
            elif buf:
                buf.append(b)
            else:
                continue  # a stray data byte
            cmd = buf[0]
            if cmd != START_SYSEX and len(buf) == 3:
                if cmd == REPORT_VERSION:
                    out.append(("version", buf[1], buf[2]))
                elif cmd & 0xF0 == ANALOG_MESSAGE:
                    out.append(("analog", cmd & 0x0F, buf[1] | buf[2] << 7))
                elif cmd & 0xF0 == DIGITAL_MESSAGE:
                    out.append(("digital", cmd & 0x0F, buf[1] | buf[2] << 7))
                buf.clear()
        return out


def _state(data: bytes) -> tuple[int, int, int]:
    """(pin, mode, state) of a PIN_STATE_RESPONSE's data."""
    value = 0
    for k, b in enumerate(data[2:]):
        value |= b << (7 * k)
    return data[0], data[1], value


class FirmataBus(SerialBus):
    """Hobby servos on the digital pins of an Arduino running StandardFirmata (57600 baud);
    a channel's ``id`` is its pin. Values are µs of pulse width, as on the wire."""

    kind = "firmata"

    def __init__(self, channels: Sequence[Any], port: str, baud: int = 57600, *,
                 boot_wait_s: float | None = None) -> None:
        super().__init__(channels, port, baud)
        self._not_servo = np.zeros(len(self.channels), dtype=int)  # such reports in a row
        for c in self.channels:
            if float(c.min) < SERVO_MIN_US:
                raise InputError(f"StandardFirmata takes values below {SERVO_MIN_US} as "
                                 f"angles: min must be >= {SERVO_MIN_US} µs, got {c.min:g}",
                                 field=f"channels.{c.name}.min")
        self.boot_wait_s = float(BOOT_WAIT_S if boot_wait_s is None else boot_wait_s)
        self.version: tuple[int, int] | None = None
        self.firmware = ""
        self._reader = FirmataReader()
        self._pins = [int(c.id) for c in self.channels]
        self._config = [servo_config(p, *board_limits(float(c.min), float(c.max)))
                        for p, c in zip(self._pins, self.channels, strict=True)]

    # -- connect ----------------------------------------------------------------------
    def _start(self) -> None:
        self._reader = FirmataReader()
        self.version = None
        t_end = time.monotonic() + self.boot_wait_s
        next_query = time.monotonic()
        while self.version is None and time.monotonic() < t_end:
            if time.monotonic() >= next_query:
                self._send(bytes([REPORT_VERSION]))  # a board that did not reset answers
                next_query += QUERY_EVERY_S
            self._take(self._recv_waiting())
        if self.version is None:
            raise BusError(f"no StandardFirmata answers on {self.port} at {self.baud} baud "
                           f"within {self.boot_wait_s:g} s (is the sketch uploaded?)",
                           field="bus.port")
        self._send(firmware_query())
        t_name = time.monotonic() + 0.2
        while not self.firmware and time.monotonic() < t_name:
            self._take(self._recv_waiting())

    def _take(self, data: bytes) -> list[tuple[int, int, int]]:
        """Note what the board said; return the pin states in it."""
        states = []
        for msg in self._reader.feed(data):
            if msg[0] == "version":
                self.version = (msg[1], msg[2])
            elif msg[0] == "sysex" and msg[1] == REPORT_FIRMWARE and len(msg[2]) >= 2:
                name = msg[2][2:]
                self.firmware = bytes(name[k] | name[k + 1] << 7
                                      for k in range(0, len(name) - 1, 2)).decode(
                                          "ascii", "replace")
            elif msg[0] == "sysex" and msg[1] == STRING_DATA:
                text = msg[2]
                said = bytes(text[k] | text[k + 1] << 7 for k in range(0, len(text) - 1, 2))
                raise BusError(f"{self.port}: the board says "
                               f"{said.decode('ascii', 'replace')!r}")
            elif msg[0] == "sysex" and msg[1] == PIN_STATE_RESPONSE and len(msg[2]) >= 3:
                states.append(_state(msg[2]))
        return states

    # -- goals ------------------------------------------------------------------------
    def _write_goals(self, values: np.ndarray, mask: np.ndarray) -> None:
        if not mask.any():
            return
        us = np.rint(values).astype(int)
        out = bytearray()
        for k in np.flatnonzero(mask):
            if not self.pulsing[k]:
                out += self._config[k]  # attach: pulses start with the goal just after
            out += analog_write(self._pins[k], int(us[k]))
        self._send(bytes(out))
        self.pulsing[mask] = True

    def _torque(self, on: bool, indices: np.ndarray) -> None:
        if on:
            return  # pulses start with the next goal (SERVO_CONFIG goes out before it)
        idx = np.asarray(indices, dtype=int)
        for _ in range(RELEASE_TRIES):
            self._send(b"".join(set_pin_mode(self._pins[k], OUTPUT) for k in idx))
            self.pulsing[idx] = False
            states = self._pin_states([self._pins[k] for k in idx])
            if not states or all(mode != SERVO for mode, _ in states.values()):
                return  # off, or a board that cannot say (nothing more to do)

    # -- read-back --------------------------------------------------------------------
    def _pin_states(self, pins: Iterable[int]) -> dict[int, tuple[int, int]]:
        """Mode and state of ``pins`` as the board reports them (missing: no answer)."""
        want = list(pins)
        # a late answer to an earlier query must not pass for this one's (it would "prove"
        # a goal the board has not taken yet): what is waiting now is dropped first
        self._drop_input()
        self._reader = FirmataReader()
        self._send(b"".join(pin_state_query(p) for p in want))
        got: dict[int, tuple[int, int]] = {}
        t_end = time.monotonic() + 0.05 + 0.002 * len(want)
        while len(got) < len(want) and time.monotonic() < t_end:
            for pin, mode, state in self._take(self._recv_waiting()):
                if pin in want:
                    got[pin] = (mode, state)
        return got

    def _read_status(self, mask: np.ndarray, errors: bool, positions: bool = True
                     ) -> Telemetry:
        pos, err = self._unread()
        idx = np.flatnonzero(mask)
        states = self._pin_states([self._pins[k] for k in idx]) if idx.size else {}
        t = time.monotonic()
        for k in idx:
            st = states.get(self._pins[k])
            if st is None:
                err[k] = -1
            elif st[0] == SERVO and self.pulsing[k]:
                pos[k] = float(st[1])  # the last pulse written: what the board sends
                self._not_servo[k] = 0
            elif self.pulsing[k]:
                # a pin no longer in servo mode: the board reset, and the next goal attaches
                # again — but only when it says so twice (one damaged reply is not a reset)
                self._not_servo[k] += 1
                if self._not_servo[k] >= RESET_REPORTS:
                    self.pulsing[k] = False
                    self._not_servo[k] = 0
                else:
                    err[k] = -1
        return Telemetry(pos, err, t, ok=bool((err[idx] == 0).all()))

    def _frame_bytes(self, n: int) -> int:
        return sum(3 if p <= 15 else 6 for p in self._pins[:n])
