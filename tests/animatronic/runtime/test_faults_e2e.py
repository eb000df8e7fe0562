"""Faults mid-line, injected by hw_sim on the wire: every one ends with the mouth at
neutral and torque off as the simulator recorded it, and zero violations counted by its
independent limit monitor."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from animatronic.cli import main
from animatronic.runtime import stream
from calib import Rig, load_rig

TEXT = "Hello from animatronic. Bob bought a map of Bombay."
LONG = ("Hello from animatronic. Bob bought a map of Bombay, and a bamboo boat. "
        "My mother made maple muffins. Please pass me the map.")


def _say(rig_path, port, report, text=TEXT) -> int:
    return main(["say", text, "--rig", str(rig_path), "--port", port, "--audio", "none",
                 "--report", str(report)])


def _neutral_and_off(sim, rig: Rig, skip: tuple[int, ...] = ()) -> None:
    tq = sim.recorder.torque
    for c in rig.channels:
        if c.id in skip:
            continue
        ev = tq[tq[:, 1] == c.id]
        assert ev.size and ev[-1, 2] == 0, f"{c.name}: torque left on"
        pos = sim.recorder.positions_of(c.id)[-1, 1]
        assert abs(pos - c.neutral) <= 2.0, f"{c.name} at {pos}, neutral {c.neutral}"
    assert sim.monitor.count == 0, sim.monitor.violations[:3]


def test_unplugged_servo_stops_the_line_safely(simulate, sim_rig_path, tmp_path, capsys):
    rig = load_rig(sim_rig_path)
    faults = {"event": [{"at": 1.2, "kind": "unplug", "id": 3}]}
    with simulate(rig, faults) as sim:
        code = _say(sim_rig_path, sim.port, tmp_path / "r.json")
        r = json.loads((tmp_path / "r.json").read_text())
        assert code == 1
        assert any("corner_l_x" in e and "does not answer" in e for e in r["errors"])
        assert r["end"]["reason"].startswith("servo fault")
        assert r["end"]["neutral_reached"] and r["end"]["torque_released"]
        _neutral_and_off(sim, rig, skip=(3,))
    err = capsys.readouterr().err
    assert "line ended early" in err and "Traceback" not in err


def test_hardware_error_stops_that_servo_and_the_rest_go_on_if_the_rig_says(
        simulate, sim_rig_path, tmp_path):
    text = sim_rig_path.read_text().replace('on_hardware_error = "stop_all"',
                                            'on_hardware_error = "continue"')
    path = tmp_path / "continue.toml"
    path.write_text(text)
    rig = load_rig(path)
    faults = {"event": [{"at": 1.2, "kind": "overload", "id": 4}]}
    with simulate(rig, faults) as sim:
        code = _say(path, sim.port, tmp_path / "r.json")
        r = json.loads((tmp_path / "r.json").read_text())
        assert code == 1  # a fault was reported
        assert r["end"]["reason"] == "end of line"  # …but the line went on to its end
        assert any("corner_l_y" in e and "hardware error 0x20" in e for e in r["errors"])
        tq = sim.recorder.torque
        off4 = tq[(tq[:, 1] == 4) & (tq[:, 2] == 0)]
        assert off4.size  # torque off (the servo's own shutdown, then ours)…
        goals4 = sim.recorder.goals_of(4)
        # …and no more goals once the error status was read (every 100 ms at 100 Hz)
        assert goals4[-1, 0] < off4[0, 0] + 0.25
        jaw = sim.recorder.goals_of(1)
        assert jaw[-1, 0] > off4[0, 0] + 1.0  # the jaw kept talking
        _neutral_and_off(sim, rig, skip=(4,))


def test_port_that_vanishes_and_returns_resumes_in_step(simulate, sim_rig_path, tmp_path,
                                                       capsys):
    rig = load_rig(sim_rig_path)
    faults = {"event": [{"at": 1.3, "kind": "port_vanish", "return_after": 0.4}]}
    with simulate(rig, faults) as sim:
        code = _say(sim_rig_path, sim.port, tmp_path / "r.json")
        r = json.loads((tmp_path / "r.json").read_text())
        assert r["reconnects"] == 1
        assert r["end"]["reason"] == "end of line"
        assert code == 0 and r["errors"] == []  # said to the end, in step: not a fault
        out, err = capsys.readouterr()
        assert "port lost and back (1 reconnect)" in out and "reconnected" in err
        _neutral_and_off(sim, rig)
        # after the reconnect the jaw follows the audio again: key poses on time
        from animatronic.runtime.prepare import prepare_text
        from animatronic.runtime.report import measure_offsets

        st = prepare_text(TEXT, rig).servo
        start = r["audio"]["start_monotonic"]
        jaw = sim.recorder.positions_of(1)
        back = sim.t0 + 1.3 + 0.4 - start  # audio time when the port returned
        jc = rig.channels[0]
        poses = [p for p in measure_offsets(st.times, st.values[:, 0], jaw[:, 0] - start,
                                            jaw[:, 1], jc.max - jc.min)
                 if p["time"] > back + 0.3]
        assert len(poses) >= 3
        assert all(abs(p["offset_ms"]) <= 20 for p in poses), poses


def test_port_gone_for_good_ends_with_one_line(simulate, sim_rig_path, tmp_path, capsys,
                                               monkeypatch):
    monkeypatch.setattr(stream, "RECONNECT_S", 1.0)  # (3 s by default: the same, later)
    rig = load_rig(sim_rig_path)
    with simulate(rig, {"event": [{"at": 1.2, "kind": "port_vanish"}]}) as sim:
        code = _say(sim_rig_path, sim.port, tmp_path / "r.json")
    r = json.loads((tmp_path / "r.json").read_text())
    assert code == 1
    assert r["end"]["reason"] == "port lost"
    err = capsys.readouterr().err
    assert "not back within 1 s" in " ".join(r["errors"])
    assert err.count("line ended early") == 1 and "Traceback" not in err
    assert "watchdog stops the servos 0.2 s after the last command" in err
    assert sim.monitor.count == 0
    # the hardware stopped itself: every servo's Bus Watchdog fired 0.2 s after the last
    # packet that reached the bus, and nothing moved after
    ins = sim.recorder.instructions
    last = ins[ins[:, 5] == 1, 0].max()
    wd = sim.recorder.watchdog
    assert sorted(wd[:, 1]) == sorted(c.id for c in rig.channels)
    assert np.allclose(wd[:, 0], last + rig.safety.watchdog_ms / 1000, atol=0.021)
    for c in rig.channels:
        pos = sim.recorder.positions_of(c.id)
        assert np.ptp(pos[pos[:, 0] > wd[0, 0] + 0.001, 1]) <= 1.0, c.name


def test_maestro_port_gone_for_good_stops_its_pulses_by_its_serial_timeout(tmp_path,
                                                                           capsys, monkeypatch):
    """The Maestro's own serial timeout (what maestro-skull records, simulated): error bit
    5, every channel home ("off"), its pulses stopping 1 s after the last command."""
    faults = tmp_path / "f.toml"
    monkeypatch.setattr(stream, "RECONNECT_S", 1.0)
    faults.write_text('[[event]]\nat = 0.9\nkind = "port_vanish"\n')
    code = main(["say", TEXT, "--rig", "maestro-skull", "--audio", "none", "--sim-faults",
                 str(faults), "--record", str(tmp_path / "rec.npz")])
    err = capsys.readouterr().err
    assert code == 1 and err.count("\n") == 1 and "Traceback" not in err
    assert "watchdog stops the servos 1 s after the last command" in err
    import hw_sim

    rec = hw_sim.load(tmp_path / "rec.npz")
    ins = rec.instructions
    last = ins[ins[:, 5] == 1, 0].max()
    rig = load_rig("maestro-skull")
    for c in rig.channels:
        off = rec.torque[(rec.torque[:, 1] == c.id)]
        assert off[-1, 2] == 0 and off[-1, 0] == pytest.approx(last + 1.0, abs=0.021)
        assert rec.watchdog[rec.watchdog[:, 1] == c.id].shape[0] == 1


def test_packet_loss_still_ends_at_neutral_with_torque_off(simulate, sim_rig_path, tmp_path):
    rig = load_rig(sim_rig_path)
    with simulate(rig, {"drop": 0.05, "seed": 3}) as sim:
        code = _say(sim_rig_path, sim.port, tmp_path / "r.json", "Bob bought a map of Bombay.")
        r = json.loads((tmp_path / "r.json").read_text())
        assert r["end"]["reason"] == "end of line", r["errors"]
        assert code == 0
        dropped = sim.recorder.instructions[:, 5] == 0
        assert dropped.sum() > 5  # the fault really took packets away
        _neutral_and_off(sim, rig)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_to_a_running_say_ramps_to_neutral_and_releases(simulate, sim_rig_path,
                                                               tmp_path, sig):
    rig = load_rig(sim_rig_path)
    with simulate(rig) as sim:
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        proc = subprocess.Popen(
            [sys.executable, "-m", "animatronic", "say", LONG, "--rig", str(sim_rig_path),
             "--port", sim.port, "--audio", "none", "--report", str(tmp_path / "r.json")],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
        try:
            # wait until the mouth is really talking (goals moving the jaw)
            t_end = time.monotonic() + 30
            while time.monotonic() < t_end:
                g = sim.recorder.goals_of(1)
                if g.size and np.ptp(g[:, 1]) > 50:
                    break
                time.sleep(0.05)
            time.sleep(0.3)
            proc.send_signal(sig)
            _out, err = proc.communicate(timeout=30)
        finally:
            if proc.poll() is None:
                proc.kill()
        assert proc.returncode == (130 if sig == signal.SIGINT else 143), err
        assert "interrupted" in err and "Traceback" not in err
        r = json.loads((tmp_path / "r.json").read_text())
        assert r["end"]["signal"] == int(sig)
        assert r["end"]["neutral_reached"] and r["end"]["torque_released"]
        assert r["end"]["reason"] == "stopped by signal"
        assert r["audio"]["duration_s"] > 4.0  # it was cut short, not finished
        _neutral_and_off(sim, rig)


def _first_ping(sim) -> bool:
    ins = sim.recorder.instructions
    return bool((ins[:, 2] == 0x01).any())


def _first_torque_on(sim) -> bool:
    tq = sim.recorder.torque
    return bool((tq[:, 2] == 1).any())


def _first_goal(sim) -> bool:
    return sim.recorder.goals.shape[0] > 0


@pytest.mark.parametrize("moment", [_first_ping, _first_torque_on, _first_goal],
                         ids=["connecting", "torque-on", "pre-roll"])
def test_sigint_between_bus_open_and_streaming_is_served(simulate, sim_rig_path, tmp_path,
                                                         moment):
    """A stop in any window between "bus open" and "streaming" (pinging, configuring,
    torque on, the pre-roll) ends the run: exit 130 and the mouth at neutral with torque
    off — never swallowed, never the line said in full."""
    rig = load_rig(sim_rig_path)
    with simulate(rig, {"delay_s": 0.003}) as sim:  # a USB adapter's reply time
        proc = subprocess.Popen(
            [sys.executable, "-m", "animatronic", "say", LONG, "--rig", str(sim_rig_path),
             "--port", sim.port, "--audio", "none", "--report", str(tmp_path / "r.json")],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            t_end = time.monotonic() + 30
            while not moment(sim) and time.monotonic() < t_end and proc.poll() is None:
                time.sleep(0.001)
            assert moment(sim), "the run never got there"
            proc.send_signal(signal.SIGINT)
            _out, err = proc.communicate(timeout=30)
        finally:
            if proc.poll() is None:
                proc.kill()
        assert proc.returncode == 130, err
        assert "interrupted" in err and "Traceback" not in err
        if (tmp_path / "r.json").exists():
            r = json.loads((tmp_path / "r.json").read_text())
            assert r["end"]["signal"] == 2 and r["end"]["reason"] != "end of line"
            assert r["audio"]["duration_s"] > 4.0 and r["frames"]["streamed"] < 300
        tq = sim.recorder.torque
        for c in rig.channels:  # torque never on, or off again at neutral
            ev = tq[tq[:, 1] == c.id]
            assert not ev.size or ev[-1, 2] == 0, c.name
            pos = sim.recorder.positions_of(c.id)[-1, 1]
            assert abs(pos - c.neutral) <= 2.0, (c.name, pos)
        assert sim.monitor.count == 0, sim.monitor.violations[:3]


def test_port_lost_during_the_final_ramp_comes_back_and_ends_at_neutral(tmp_path, capsys):
    """The port vanishes while the mouth ramps to neutral after the line and comes back:
    the ramp goes on from where the servos are, neutral is confirmed by reading them back,
    and the line said to its end exits 0 — a reached neutral is never reported as "NOT
    confirmed" (the ramp used to give up at its first failed write)."""
    import hw_sim
    from lipmodel.speech import synthesize

    text = "Bob bought a map of Bombay."
    end = synthesize(text).duration + 0.06  # when the audio ends, on the sim's clock
    faults = tmp_path / "f.toml"
    faults.write_text(f'[[event]]\nat = {end + 0.2:.3f}\nkind = "port_vanish"\n'
                      'return_after = 0.4\n')
    code = main(["say", text, "--audio", "none", "--sim-faults", str(faults),
                 "--report", str(tmp_path / "r.json"), "--record", str(tmp_path / "rec.npz")])
    out, err = capsys.readouterr()
    r = json.loads((tmp_path / "r.json").read_text())
    assert code == 0, (r["errors"], err)
    assert r["end"] == {"reason": "end of line", "neutral_reached": True,
                        "torque_released": True} and r["errors"] == []
    assert r["reconnects"] == 1 and "1 reconnect" in out
    rec = hw_sim.load(tmp_path / "rec.npz")
    ins = rec.instructions
    gap = np.diff(ins[ins[:, 5] == 1, 0]).max()
    assert gap >= 0.35  # the port really was gone during the ramp
    rig = load_rig("sim-dynamixel")
    for c in rig.channels:
        tq = rec.torque[rec.torque[:, 1] == c.id]
        assert tq[-1, 2] == 0
        assert abs(rec.positions_of(c.id)[-1, 1] - c.neutral) <= 2.0, c.name
