"""`animatronic say` end to end on every shipped rig of the new bus kinds, each on its own
hw_sim device through the real client library (feetech-servo-sdk, dynamixel-sdk in Protocol
1.0, pyserial with our Firmata / SSC-32 / Mini SSC code): the jaw is shut at every p/b/m at
its audio time (judged against espeak-ng's own phoneme times, not the plan), the
independent monitor counts no goal outside a limit or over a slew limit, and the line ends
at neutral with torque off / pulses stopped where the hardware can stop them."""

from __future__ import annotations

import numpy as np
import pytest

from animatronic.runtime.report import OPEN_LOOP_SOURCE
from calib import load_rig
from lipmodel.speech import phone_class

from ..conftest import bilabial_closure_offsets, played_phonemes
from .conftest import device_for, ends_at_neutral, jaw_trace, rig_copy, say

TEXT = "Hello from animatronic. Bob bought a map of Bombay."
#: shipped rig → (closed loop?, how far above closed the jaw may be during a bilabial)
RIGS = {"feetech-mouth": (True, 3.0), "ax12-mouth": (True, 2.0),
        "arduino-skull": (False, 12.0), "ssc32-mouth": (False, 12.0),
        "minissc-jaw": (False, 12.0)}


@pytest.fixture(scope="module", params=list(RIGS))
def spoken(request, tmp_path_factory):
    """One line said on the shipped rig, on an external simulator (``--port``)."""
    name = request.param
    d = tmp_path_factory.mktemp(name)
    path = rig_copy(name, d)
    rig = load_rig(path)
    with device_for(rig) as dev:
        code, report = say(path, dev.port, d / "r.json", TEXT)
        ends_at_neutral(dev, rig, released=rig.safety.release_torque_at_end)
        start = report["audio"]["start_monotonic"]
        yield {"name": name, "rig": rig, "dev": dev, "code": code, "report": report,
               "jaw": jaw_trace(dev, rig, start), "violations": list(dev.monitor.violations),
               "checked": dev.monitor.checked}


def test_line_completes_and_ends_at_neutral(spoken):
    r = spoken["report"]
    assert spoken["code"] == 0, r["errors"]
    assert r["end"]["reason"] == "end of line" and r["end"]["neutral_reached"]
    # a Mini SSC cannot stop its pulses: the report says so instead of claiming it
    assert r["end"]["torque_released"] == spoken["rig"].safety.release_torque_at_end
    assert r["frames"]["streamed"] >= 0.9 * r["audio"]["duration_s"] * 100
    assert r["frames"]["dropped"] <= 0.05 * r["frames"]["streamed"]


def test_monitor_counts_no_violation(spoken):
    assert spoken["violations"] == [], spoken["violations"][:3]
    assert spoken["checked"] > 300


def test_jaw_is_shut_at_every_bilabial_at_its_audio_time(spoken):
    closed_loop, tol = RIGS[spoken["name"]]
    t, x = spoken["jaw"]
    jaw = next(c for c in spoken["rig"].channels if "open_jaw" in c.source.params)
    # espeak-ng's own phoneme times for the audio played, not the plan
    phonemes = played_phonemes(spoken["report"], TEXT)
    for p in (p for p in phonemes if phone_class(p.symbol) == "bilabial"):
        sel = (t >= p.start) & (t <= p.end)
        assert x[sel].min() <= jaw.neutral + tol, (p, x[sel].min())
    offs = bilabial_closure_offsets(t, x, phonemes)
    assert offs.size >= 6
    if closed_loop:
        assert abs(np.median(offs)) <= 10.0, offs
        assert np.percentile(np.abs(offs), 90) <= 20.0 and np.abs(offs).max() <= 30.0, offs
    else:
        # hobby controllers update their pulses on their own 20 ms frame, whose phase
        # against the audio is random between runs: the median within a frame of the
        # sound, every closure within the speech's own spread (±20 ms, as on the closed-loop
        # rigs) and half a frame of it, and all inside ITU-R BT.1359 (−125 … +45 ms)
        assert abs(np.median(offs)) <= 20.0, offs
        assert np.all(np.abs(offs - np.median(offs)) <= 30.0), offs
        assert np.all((offs >= -125.0) & (offs <= 45.0)), offs


def test_report_measures_closed_loop_and_says_open_loop(spoken):
    o = spoken["report"]["offset"]
    if RIGS[spoken["name"]][0]:
        assert o["measured_from"] == "present position read back" and o["count"] >= 3
        assert abs(o["p50_ms"]) <= 20.0
    else:  # the pulses a hobby controller sends are not a measurement of the motion
        assert o["measured_from"] == OPEN_LOOP_SOURCE
        assert o["count"] == 0 and o["p50_ms"] is None


@pytest.mark.parametrize("name", list(RIGS))
def test_builtin_simulator_runs_the_shipped_rig(name, tmp_path, capsys):
    """No --port: the rig's `port = "sim"` starts its hw_sim device in-process."""
    from animatronic.cli import main

    code = main(["say", "Bob bought a map.", "--rig", name, "--audio", "none",
                 "--report", str(tmp_path / "r.json")])
    out = capsys.readouterr().out
    assert code == 0
    import json

    r = json.loads((tmp_path / "r.json").read_text())
    assert r["offset"]["measured_from"].startswith("hw_sim") and r["offset"]["count"] >= 1
    assert "frames" in out and r["end"]["neutral_reached"]
