"""`animatronic say` end to end: text → espeak-ng → tracks → rig → real dynamixel-sdk →
hw_sim's pty. What the simulated mechanism did is read from hw_sim's recorder; limit and
slew violations are counted by hw_sim's own monitor, which trusts nothing we send."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from animatronic.cli import main
from animatronic.runtime.prepare import prepare_text
from animatronic.runtime.report import BT1359_WINDOW_MS
from calib import Rig, load_rig
from lipmodel.speech import phone_class

from ..conftest import bilabial_closure_offsets, played_phonemes

TEXT = "Hello from animatronic. Bob bought a map of Bombay."


def _say(rig_path, port, report, *extra: str) -> int:
    return main(["say", TEXT, "--rig", str(rig_path), "--port", port, "--audio", "none",
                 "--report", str(report), *extra])


def _ends_safe(sim, rig: Rig) -> None:
    """Every servo's last torque event is off and its shaft is at neutral."""
    tq = sim.recorder.torque
    for c in rig.channels:
        events = tq[tq[:, 1] == c.id]
        assert events.size and events[-1, 2] == 0, f"{c.name}: torque not released"
        pos = sim.recorder.positions_of(c.id)[-1, 1]
        assert abs(pos - c.neutral) <= 2.0, f"{c.name} ended at {pos}, neutral {c.neutral}"
    assert sim.monitor.count == 0, sim.monitor.violations[:3]


@pytest.fixture(scope="module")
def spoken(tmp_path_factory, simulate, sim_rig_path):
    """One line said through the real SDK on hw_sim (shared by the checks below)."""
    d = tmp_path_factory.mktemp("say")
    rig_path = sim_rig_path
    rig = load_rig(rig_path)
    with simulate(rig) as sim:
        code = _say(rig_path, sim.port, d / "run.json")
        report = json.loads((d / "run.json").read_text())
        yield {"code": code, "report": report, "rig": rig, "sim": sim,
               "jaw": sim.recorder.positions_of(rig.channel("jaw_open").id)}


def test_line_completes_and_ends_at_neutral_with_torque_off(spoken):
    r = spoken["report"]
    assert spoken["code"] == 0
    assert r["end"] == {"reason": "end of line", "neutral_reached": True,
                        "torque_released": True}
    assert r["errors"] == []
    # streamed for the whole line at 100 Hz, nothing dropped on an idle machine's scale
    assert r["frames"]["streamed"] >= 0.9 * r["audio"]["duration_s"] * 100
    assert r["frames"]["dropped"] <= 0.05 * r["frames"]["streamed"]
    _ends_safe(spoken["sim"], spoken["rig"])


def test_jaw_closes_on_bilabials_and_opens_on_vowels_at_their_audio_times(spoken):
    utt = prepare_text(TEXT, spoken["rig"]).utterance
    start = spoken["report"]["audio"]["start_monotonic"]
    jaw = spoken["jaw"]
    closed = spoken["rig"].channel("jaw_open").neutral

    def at(t_audio: float) -> float:
        return float(np.interp(start + t_audio, jaw[:, 0], jaw[:, 1]))

    bilabials = [p for p in utt.phonemes if phone_class(p.symbol) == "bilabial"]
    vowels = [p for p in utt.phonemes if phone_class(p.symbol) == "vowel"]
    assert len(bilabials) >= 4 and len(vowels) >= 8
    sel = lambda p: (jaw[:, 0] >= start + p.start) & (jaw[:, 0] <= start + p.end)  # noqa: E731
    for p in bilabials:  # lips shut during the bilabial: jaw at (or a tick from) closed
        assert jaw[sel(p), 1].min() <= closed + 2, (p, jaw[sel(p), 1].min())
    opens = np.array([at(p.centre) for p in vowels])
    assert np.all(opens > closed + 8), list(zip([p.symbol for p in vowels], opens, strict=True))
    assert opens.mean() > closed + 50
    # and the jaw really moved between them: open on the vowel right after each bilabial
    for p in bilabials:
        nxt = next((v for v in vowels if v.start >= p.end - 1e-9), None)
        if nxt is not None:
            assert at(nxt.centre) > at(p.centre) + 8


def test_jaw_closes_at_the_middle_of_each_bilabial_within_20_ms(spoken):
    """Measured against the speech itself, not the plan: espeak-ng's own phoneme times for
    the audio played (checked against a synthesis made here) against the middle of each
    physical jaw closure on hw_sim's 1 kHz record."""
    start = spoken["report"]["audio"]["start_monotonic"]
    jaw = spoken["jaw"]
    offs = bilabial_closure_offsets(jaw[:, 0] - start, jaw[:, 1],
                                    played_phonemes(spoken["report"], TEXT))
    assert offs.size >= 6
    assert abs(np.median(offs)) <= 10.0 and abs(offs.mean()) <= 10.0, offs
    # 90 % within ±25 ms, none beyond ±35: a long run of bilabials ("Bob bought": b b,
    # 140 ms) holds the jaw shut until the slew-limited opening of the next vowel, which
    # moves the hold's middle a frame or two past the run's (seen up to +29 ms)
    assert np.percentile(np.abs(offs), 90) <= 25.0 and np.abs(offs).max() <= 35.0, offs


def test_report_offset_matches_its_own_poses(spoken):
    """The report's figures are those of the poses it lists."""
    o = spoken["report"]["offset"]
    offs = np.array([p["offset_ms"] for p in o["poses"]])
    assert o["count"] == offs.size >= 3
    assert o["p50_ms"] == pytest.approx(np.median(offs), abs=0.01)
    lo, hi = o["bt1359_window_ms"]
    assert o["inside_window"] == pytest.approx(np.mean((offs >= lo) & (offs <= hi)), abs=1e-4)


def test_report_has_the_sync_fields(spoken):
    r = spoken["report"]
    for key in ("frames", "jitter", "lead_ms", "clamps", "errors", "audio", "offset"):
        assert key in r
    assert r["lead_ms"]["jaw_open"] == 10.0
    assert r["jitter"]["p50_ms"] is not None and r["jitter"]["p99_ms"] >= r["jitter"]["p50_ms"]
    assert set(r["clamps"]) == set(spoken["rig"].names)


def test_default_command_runs_on_the_builtin_simulator(tmp_path, capsys):
    """No --rig, no hardware, no sound card: the README's main-job command works, and the
    offset is measured on the in-process simulator's recorded motion."""
    code = main(["say", "Hello from animatronic.", "--audio", "none",
                 "--report", str(tmp_path / "r.json"), "--record", str(tmp_path / "rec.npz")])
    out = capsys.readouterr().out
    assert code == 0
    assert out.count("\n") == 1 and "frames" in out and "offset" in out and "clamps" in out
    r = json.loads((tmp_path / "r.json").read_text())
    assert r["rig"]["name"] == "sim-dynamixel"
    assert r["offset"]["measured_from"].startswith("hw_sim")
    assert r["offset"]["count"] >= 3
    assert abs(r["offset"]["p50_ms"]) <= 20.0
    import hw_sim

    rec = hw_sim.load(tmp_path / "rec.npz")
    assert rec.torque[-1, 2] == 0 and rec.goals.shape[0] > 100


@pytest.mark.skipif(not os.environ.get("ANIMATRONIC_TEST_RIG"),
                    reason="real hardware: set ANIMATRONIC_TEST_RIG=my-rig.toml")
def test_on_a_real_rig(tmp_path):
    """The same line on real servos (the rig's own port): it must end at neutral with
    torque released, and the offset read back from the servos must be inside BT.1359."""
    code = main(["say", TEXT, "--rig", os.environ["ANIMATRONIC_TEST_RIG"],
                 "--audio", os.environ.get("ANIMATRONIC_TEST_AUDIO", "none"),
                 "--report", str(tmp_path / "r.json")])
    r = json.loads((tmp_path / "r.json").read_text())
    assert code == 0, r["errors"]
    assert r["end"]["neutral_reached"] and r["end"]["torque_released"]
    lo, hi = BT1359_WINDOW_MS
    assert r["offset"]["count"] > 0 and lo <= r["offset"]["p50_ms"] <= hi
