"""Faults on the wire for every new bus kind, injected by hw_sim: a servo (or board) that is
absent, replies corrupted, the port gone and back. Every line ends with the mouth at neutral
and torque off / pulses stopped as the device recorded it (a Mini SSC cannot stop pulses:
it is left holding neutral, and says so), and the monitor counts no violation."""

from __future__ import annotations

import pytest

from animatronic.backends import firmata
from calib import load_rig

from .conftest import device_for, ends_at_neutral, rig_copy, say

TEXT = "Bob bought a map of Bombay."  # ≈ 1.6 s: a fault at 1.0 s lands mid-line
#: The port gone at 1.0 s for 0.4 s and reopened: a line long enough to go on after it.
LONG = "Bob bought a map of Bombay and a pumpkin."  # ≈ 2.3 s
CLOSED = ("feetech-mouth", "ax12-mouth")
OPEN = ("arduino-skull", "ssc32-mouth", "minissc-jaw")
REPLIES = ("feetech-mouth", "ax12-mouth", "arduino-skull", "ssc32-mouth")  # they answer


def _run(name, tmp_path, faults, text=TEXT, **kw):
    path = rig_copy(name, tmp_path)
    rig = load_rig(path)
    with device_for(rig, faults, **kw) as dev:
        code, r = say(path, dev.port, tmp_path / "r.json", text)
        return rig, dev, code, r


@pytest.mark.parametrize("name", CLOSED)
def test_servo_absent_at_connect_is_one_line_and_nothing_moves(name, tmp_path, capsys):
    path = rig_copy(name, tmp_path)
    rig = load_rig(path)
    last = rig.channels[-1]
    with device_for(rig, {"absent": [last.id]}) as dev:
        code, _ = say(path, dev.port, tmp_path / "r.json", TEXT)
        assert dev.recorder.goals.size == 0 and dev.recorder.torque.size == 0
    err = capsys.readouterr().err
    assert code == 1
    assert f"servo id {last.id} ({last.name}) does not answer" in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


@pytest.mark.parametrize("name", ("arduino-skull", "ssc32-mouth"))
def test_board_that_never_answers_is_one_line(name, tmp_path, capsys, monkeypatch):
    # (a Firmata board is waited for BOOT_WAIT_S, 6 s, from its reset: 1.5 s says the same)
    monkeypatch.setattr(firmata, "BOOT_WAIT_S", 1.5)
    path = rig_copy(name, tmp_path)
    rig = load_rig(path)
    with device_for(rig, {"mute": 1.0}) as dev:
        code, _ = say(path, dev.port, tmp_path / "r.json", TEXT)
        assert dev.recorder.goals.size == 0
    err = capsys.readouterr().err
    assert code == 1 and "answers on" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("name", CLOSED)
def test_servo_unplugged_mid_line_stops_the_line_safely(name, tmp_path):
    path = rig_copy(name, tmp_path)
    rig = load_rig(path)
    gone = rig.channels[1]
    with device_for(rig, {"event": [{"at": 1.0, "kind": "unplug", "id": gone.id}]}) as dev:
        code, r = say(path, dev.port, tmp_path / "r.json", TEXT)
        assert code == 1
        assert any(gone.name in e and "does not answer" in e for e in r["errors"]), r["errors"]
        assert r["end"]["reason"].startswith("servo fault")
        assert r["end"]["neutral_reached"] and r["end"]["torque_released"]
        ends_at_neutral(dev, rig, skip=(gone.id,))
        assert dev.monitor.violations == []


@pytest.mark.parametrize("name", OPEN)
def test_hobby_servo_unplugged_mid_line_cannot_be_seen(name, tmp_path):
    """Open loop: a hobby servo pulled off its output gives no sign. The line plays to its
    end, the others end at neutral, and the report does not claim a measurement."""
    path = rig_copy(name, tmp_path)
    rig = load_rig(path)
    gone = rig.channels[0]
    with device_for(rig, {"event": [{"at": 1.0, "kind": "unplug", "id": gone.id}]}) as dev:
        code, r = say(path, dev.port, tmp_path / "r.json", TEXT)
        assert code == 0 and r["end"]["reason"] == "end of line"
        assert r["offset"]["measured_from"].startswith("open loop")
        ends_at_neutral(dev, rig, released=rig.safety.release_torque_at_end,
                        skip=(gone.id,))
        assert dev.monitor.violations == []


@pytest.mark.parametrize("name", REPLIES)
def test_corrupted_replies_still_end_at_neutral_with_torque_off(name, tmp_path):
    rig, dev, code, r = _run(name, tmp_path, {"corrupt": 0.1, "seed": 2})
    assert code == 0 and r["end"]["reason"] == "end of line", r["errors"]
    assert r["end"]["neutral_reached"] and r["end"]["torque_released"]
    ends_at_neutral(dev, rig)
    assert dev.monitor.violations == []


def test_corrupted_commands_to_a_mini_ssc_still_end_at_neutral(tmp_path):
    """A Mini SSC has no replies to corrupt; a damaged command is acted on as it arrives
    (no checksum), and the neutral the line ends with is sent again and again."""
    rig, dev, code, r = _run("minissc-jaw", tmp_path, {"corrupt_rx": 0.05, "seed": 2})
    assert code == 0 and r["end"]["neutral_reached"]
    assert not r["end"]["torque_released"]  # it cannot: the report says so
    ends_at_neutral(dev, rig, released=False)
    assert dev.monitor.violations == []


@pytest.mark.parametrize("name", CLOSED + OPEN)
def test_port_gone_and_back_resumes_and_ends_at_neutral(name, tmp_path):
    rig, dev, code, r = _run(name, tmp_path, {"event": [{"at": 1.0, "kind": "port_vanish",
                                                          "return_after": 0.4}]},
                                 text=LONG)
    assert r["reconnects"] == 1, r["errors"]
    assert r["end"]["reason"] == "end of line" and r["end"]["neutral_reached"]
    assert code == 0 and r["errors"] == []  # recovered and said to the end: not a fault
    released = rig.safety.release_torque_at_end
    assert r["end"]["torque_released"] == released
    ends_at_neutral(dev, rig, released=released)
    assert dev.monitor.violations == []
