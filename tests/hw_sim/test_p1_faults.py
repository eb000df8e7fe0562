"""Each injected fault surfaces in the real SDKs (feetech-servo-sdk, dynamixel-sdk on
Protocol 1.0) as it does on real hardware; the recorder and the limit monitor see every goal."""

from __future__ import annotations

import termios
import time
from dataclasses import dataclass
from typing import Any

import dynamixel_sdk as dsdk
import pytest
import scservo_sdk as scs
import serial

import hw_sim

from .conftest import open_feetech, open_sdk, wait_for


@dataclass(frozen=True)
class Family:
    """One bus kind and the SDK that drives it, with the registers the tests touch."""

    name: str
    bus: type
    open: Any
    sdk: Any
    torque: int
    goal: int
    present: int
    temperature: int
    overload_bit: int = 0x20
    overheat_bit: int = 0x04

    def handler(self):
        return scs.PacketHandler(0) if self.sdk is scs else dsdk.PacketHandler(1.0)


FEETECH = Family("feetech", hw_sim.FeetechBus, open_feetech, scs, 40, 42, 56, 63)
DXL1 = Family("dynamixel1", hw_sim.Dynamixel1Bus, open_sdk, dsdk, 24, 30, 36, 43)


@pytest.fixture(params=[FEETECH, DXL1], ids=lambda f: f.name)
def fam(request) -> Family:
    return request.param


def pings(fam: Family, faults: dict, n: int = 20) -> list[int]:
    with fam.bus(ids=[1], faults=faults) as bus:
        ph = fam.open(bus.port)
        pk = fam.handler()
        out = [pk.ping(ph, 1)[1] for _ in range(n)]
        ph.closePort()
        return out


def test_dropped_packets_time_out_reproducibly(fam):
    a = pings(fam, {"drop": 0.3, "seed": 7})
    assert a == pings(fam, {"drop": 0.3, "seed": 7})
    assert set(a) == {fam.sdk.COMM_SUCCESS, fam.sdk.COMM_RX_TIMEOUT}
    assert pings(fam, {"drop": 1.0}, 3) == [fam.sdk.COMM_RX_TIMEOUT] * 3


def test_corrupt_status_is_rx_corrupt_or_lost(fam):
    # a flipped bit in ID/LEN/ERR can make the SDK wait for more (timeout) or drop the
    # header; anywhere else the checksum fails (corrupt): never a success
    got = pings(fam, {"corrupt": 1.0, "seed": 1}, 10)
    assert fam.sdk.COMM_SUCCESS not in got and fam.sdk.COMM_RX_CORRUPT in got


def test_damaged_instruction(fam):
    """A checksum error: Dynamixel answers with bit 0x10 and no data (the SDK then takes the
    checksum byte for data, or raises IndexError making a word of it); Feetech has no such
    bit: silence."""
    with fam.bus(ids=[1], faults={"corrupt_rx": 1.0}) as bus:
        ph = fam.open(bus.port)
        pk = fam.handler()
        if fam is DXL1:
            _, result, err = pk.read1ByteTxRx(ph, 1, 3)
            assert (result, err) == (dsdk.COMM_SUCCESS, 0x10)
            with pytest.raises(IndexError):
                pk.read2ByteTxRx(ph, 1, 36)
        else:
            assert pk.read1ByteTxRx(ph, 1, 5)[1] == scs.COMM_RX_TIMEOUT
        assert bus.recorder.instructions[0, 4] == 0  # crc_ok
        ph.closePort()


def test_delay_beyond_the_sdk_timeout(fam):
    assert pings(fam, {"delay_s": 0.06}, 1) == [fam.sdk.COMM_RX_TIMEOUT]
    assert pings(fam, {"delay_s": 0.005}, 2) == [fam.sdk.COMM_SUCCESS] * 2


def test_absent_servo(fam):
    with fam.bus(ids=[1, 2, 3], faults={"absent": [2]}) as bus:
        ph = fam.open(bus.port)
        pk = fam.handler()
        assert pk.ping(ph, 2)[1] == fam.sdk.COMM_RX_TIMEOUT
        assert pk.ping(ph, 3)[1] == fam.sdk.COMM_SUCCESS
        if fam is FEETECH:  # one absent id fails the whole sync read
            gsr = scs.GroupSyncRead(ph, pk, 56, 2)
            for i in (1, 2, 3):
                gsr.addParam(i)
            assert gsr.txRxPacket() == scs.COMM_RX_TIMEOUT
            gsr.removeParam(2)
            assert gsr.txRxPacket() == scs.COMM_SUCCESS
        ph.closePort()


def test_unplug_and_replug(fam):
    faults = {"event": [{"at": 0.2, "kind": "unplug", "id": 1},
                        {"at": 0.4, "kind": "replug", "id": 1}]}
    with fam.bus(ids=[1], faults=faults) as bus:
        ph = fam.open(bus.port)
        pk = fam.handler()
        assert pk.write1ByteTxRx(ph, 1, fam.torque, 1) == (fam.sdk.COMM_SUCCESS, 0)
        wait_for(lambda: not bus.servo(1).plugged)
        assert pk.ping(ph, 1)[1] == fam.sdk.COMM_RX_TIMEOUT
        wait_for(lambda: bus.servo(1).plugged and bus.servo(1).answers(time.monotonic()))
        assert pk.read1ByteTxRx(ph, 1, fam.torque) == (0, fam.sdk.COMM_SUCCESS, 0)
        ph.closePort()


def test_overload_cuts_the_output_until_acknowledged(fam):
    """Feetech unloads (Torque Enable reads 0; re-enabling acknowledges); Dynamixel zeroes
    Torque Limit (e-Manual Alarm Shutdown; writing it again lets the motor run)."""
    ok = fam.sdk.COMM_SUCCESS
    with fam.bus(ids=[1]) as bus:
        ph = fam.open(bus.port)
        pk = fam.handler()
        s = bus.servo(1)
        far = round(s.model.position_max * 0.9)
        assert pk.write1ByteTxRx(ph, 1, fam.torque, 1) == (ok, 0)
        assert pk.write2ByteTxRx(ph, 1, fam.goal, far) == (ok, 0)
        bus.faults.schedule(time.monotonic() - bus.t0 + 0.05, "overload", id=1)
        wait_for(lambda: not s.torque)
        frozen, result, err = pk.read2ByteTxRx(ph, 1, fam.present)
        assert result == ok and err == fam.overload_bit
        assert s.model.center < frozen < far
        time.sleep(0.1)
        assert pk.read2ByteTxRx(ph, 1, fam.present)[0] == frozen  # limp: it stays
        assert bus.recorder.torque[-1, 2] == 0
        if fam is FEETECH:
            assert pk.read1ByteTxRx(ph, 1, 40)[0] == 0
            assert pk.read1ByteTxRx(ph, 1, 65)[0] == 0x20  # Status register
            assert pk.write1ByteTxRx(ph, 1, 40, 1) == (ok, 0)  # acknowledged
        else:
            assert pk.read2ByteTxRx(ph, 1, 34)[0] == 0  # Torque Limit
            assert pk.read1ByteTxRx(ph, 1, 24)[0] == 1
            assert pk.write2ByteTxRx(ph, 1, 34, 1023) == (ok, 0)
        assert s.torque and pk.ping(ph, 1)[2] == 0
        assert pk.read2ByteTxRx(ph, 1, fam.goal)[0] == frozen  # holds where it was left
        ph.closePort()


def test_overheating_lasts_while_the_servo_is_hot(fam):
    ok = fam.sdk.COMM_SUCCESS
    with fam.bus(ids=[1]) as bus:
        ph = fam.open(bus.port)
        pk = fam.handler()
        s = bus.servo(1)
        assert pk.write1ByteTxRx(ph, 1, fam.torque, 1) == (ok, 0)
        bus.faults.schedule(time.monotonic() - bus.t0, "overheating", id=1)
        wait_for(lambda: not s.torque)
        temp, _, err = pk.read1ByteTxRx(ph, 1, fam.temperature)
        assert err == fam.overheat_bit and temp == 72  # 2 °C over the 70 °C limit
        s.poke("Present Temperature", 40)  # it cooled down
        assert pk.ping(ph, 1)[2] == 0
        ph.closePort()


def test_a_fault_the_family_has_no_bit_for_is_refused():
    with pytest.raises(hw_sim.FaultSpecError, match=r"electrical_shock.*Dynamixel1Bus"):
        hw_sim.Dynamixel1Bus(ids=[1], faults={"event": [
            {"at": 1, "kind": "electrical_shock", "id": 1}]})
    hw_sim.FeetechBus(ids=[1], faults={"event": [
        {"at": 1, "kind": "electrical_shock", "id": 1}]})  # STS: over-current (0x08)


def test_port_vanishes_and_comes_back_on_the_same_path(fam):
    with fam.bus(ids=[1]) as bus:
        path = bus.port
        ph = fam.open(path)
        pk = fam.handler()
        assert pk.ping(ph, 1)[1] == fam.sdk.COMM_SUCCESS
        bus.vanish()
        wait_for(lambda: bus.pty == "")
        with pytest.raises((serial.SerialException, termios.error, OSError)):
            pk.ping(ph, 1)  # like a USB adapter pulled out: I/O errors, not timeouts
        with pytest.raises(serial.SerialException):
            fam.sdk.PortHandler(path).openPort()
        bus.reappear()
        wait_for(lambda: bus.pty != "")
        ph2 = fam.open(path)
        assert pk.ping(ph2, 1)[1] == fam.sdk.COMM_SUCCESS
        ph2.closePort()


def test_recorder_and_monitor_see_every_goal(fam, tmp_path):
    ok = fam.sdk.COMM_SUCCESS
    with fam.bus(ids=[1, 2]) as bus:
        ph = fam.open(bus.port)
        pk = fam.handler()
        c = int(bus.servo(1).model.center)
        bus.monitor.set_limits(1, c - 100, c + 100, max_velocity_per_s=10_000)
        assert pk.write1ByteTxRx(ph, 1, fam.torque, 1) == (ok, 0)
        assert pk.write2ByteTxRx(ph, 1, fam.goal, c + 50) == (ok, 0)
        time.sleep(0.1)
        assert pk.write2ByteTxRx(ph, 1, fam.goal, c + 150)[0] == ok  # above max
        assert pk.write2ByteTxRx(ph, 1, fam.goal, c - 90)[0] == ok  # a jump: slew
        bus.faults.schedule(time.monotonic() - bus.t0, "drop", value=1.0, until=1e9)
        pk.write2ByteTxRx(ph, 1, fam.goal, c + 500)  # lost on the wire: still judged
        kinds = [v.kind for v in bus.monitor.violations]
        assert kinds == ["above_max", "slew", "above_max", "slew"]
        assert bus.monitor.count_of(2) == 0
        assert bus.recorder.goals_of(1)[:, 1].tolist() == [c + 50, c + 150, c - 90, c + 500]
        assert bus.recorder.instructions[-1, 5] == 0  # not delivered
        wait_for(lambda: not bus.servo(1).moving())
        # the 1 kHz grid ends up to 1 ms before the stop: stop past the motion's end
        time.sleep(0.005)
        ph.closePort()
    path = bus.recorder.save(tmp_path / "rec.npz")
    rec = hw_sim.load(path)
    assert rec.kind == fam.name and rec.torque[:, 1:].tolist() == [[1, 1]]
    p = rec.positions_of(1)
    assert p[0, 1] == c and abs(p[-1, 1] - (c - 90)) < 1e-6  # 1 kHz, to the last delivered
    assert rec.positions_of(2)[:, 1].tolist() == [c] * len(rec.positions_of(2))


def test_negative_feetech_goals_are_recorded_signed():
    with hw_sim.FeetechBus(ids=[1]) as bus, serial.Serial(bus.port, 1_000_000,
                                                           timeout=0.2) as ser:
        ser.write(bytes.fromhex("FF FF 01 05 03 2A 64 80 E8"))  # goal −100 (bit 15)
        assert ser.read(6) == bytes.fromhex("FF FF 01 02 00 FC")
        assert bus.recorder.goals[:, 1:].tolist() == [[1, -100]]
        assert bus.servo(1).goal == -100
