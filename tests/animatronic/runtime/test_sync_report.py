"""The sync report against the speech itself: the utterance's phoneme times (bilabial
middles → jaw closures, open-vowel middles → opening peaks) against the physical jaw, on the
built-in simulator's 1 kHz record and on the ~100 Hz read-back of a `--port` run; a plan
shifted off its audio is caught; too few poses give no percentile."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest

from animatronic.backends import open_bus
from animatronic.cli import main
from animatronic.runtime import play_line
from animatronic.runtime.prepare import prepare_text
from animatronic.runtime.report import (
    MIN_POSES_FOR_PERCENTILES,
    build_report,
    is_open_vowel,
    measure_speech_offsets,
    speech_poses,
    summary_line,
)
from calib import load_rig
from lipmodel import Phoneme

#: A 3 s line dense in bilabials and open vowels (18 poses).
SYNC_TEXT = "Mama made Bob a bamboo map, and Pam bought a plum pie."


def check_speech_offset(report: dict) -> dict:
    """The must-hold figures on the default rig: ≥ 15 poses in the 3 s line, median
    within ±5 ms, p99 of |offset| within 15 ms."""
    o = report["speech_offset"]
    assert 2.9 <= report["audio"]["duration_s"] <= 3.5
    assert o["unavailable"] == "" and o["count"] >= 15, o
    assert abs(o["p50_ms"]) <= 5.0, o["poses"]
    assert o["p99_abs_ms"] <= 15.0, o["poses"]
    assert {p["kind"] for p in o["poses"]} == {"min", "max"}
    return o


def test_speech_offset_on_the_builtin_simulator(sim_rig_path, tmp_path):
    code = main(["say", SYNC_TEXT, "--rig", str(sim_rig_path), "--audio", "none",
                 "--report", str(tmp_path / "r.json")])
    r = json.loads((tmp_path / "r.json").read_text())
    assert code == 0, r["errors"]
    o = check_speech_offset(r)
    assert o["measured_from"].startswith("hw_sim")
    print(f"built-in: speech {o['p50_ms']:+.2f} ms median, p99 {o['p99_abs_ms']:.2f} ms, "
          f"{o['count']} poses; plan {r['offset']['p50_ms']:+.2f} ms")


def test_speech_offset_from_the_read_back_of_a_port_run(simulate, sim_rig_path, tmp_path,
                                                        capsys):
    """Another process's simulator or real servos: only the read-back is known. It is
    dense enough (fast sync read of present position every frame) to time the poses."""
    rig = load_rig(sim_rig_path)
    with simulate(rig) as sim:
        code = main(["say", SYNC_TEXT, "--rig", str(sim_rig_path), "--port", sim.port,
                     "--audio", "none", "--report", str(tmp_path / "r.json")])
        assert sim.monitor.count == 0, sim.monitor.violations[:3]
    r = json.loads((tmp_path / "r.json").read_text())
    assert code == 0, r["errors"]
    o = check_speech_offset(r)
    assert o["measured_from"] == "present position read back"
    tel = r["telemetry"]
    assert tel["rate_hz"] >= 80 and tel["interval_ms"] <= 12.5, tel
    # replies at once (a pty): the proof costs a few percent of each frame, and the line
    # keeps its full-speed plan (tests/animatronic/runtime/test_slow_replies.py: a slow bus)
    assert r["frames"]["planned_speed"] == 1.0
    line = capsys.readouterr().out
    assert "offset to speech" in line and "to plan" in line and "p99" in line
    print(f"--port: speech {o['p50_ms']:+.2f} ms median, p99 {o['p99_abs_ms']:.2f} ms, "
          f"{o['count']} poses, read-back {tel['rate_hz']} Hz")


def _play(rig, servo, utt, **kw):
    bus = open_bus(rig)
    try:
        bus.connect()
        return play_line(bus, rig, servo, utt.audio, utt.sample_rate, audio="none",
                         phonemes=utt.phonemes, say=lambda _l: None, **kw)
    finally:
        bus.close()


def test_a_plan_shifted_off_its_audio_is_caught(sim_rig_path):
    """The track moved 40 ms late against its own audio: the motion follows the plan (the
    plan figure stays near 0) but the speech figure shows the 40 ms, and the line says so."""
    rig = load_rig(sim_rig_path)
    line = prepare_text(SYNC_TEXT, rig)
    late = line.servo.shifted(np.full(len(rig.channels), -0.040))
    r = _play(rig, late, line.utterance).report
    o, plan = r["speech_offset"], r["offset"]
    assert o["count"] >= 12 and plan["count"] >= 12
    assert 30.0 <= o["p50_ms"] <= 50.0, o["poses"]
    assert abs(plan["p50_ms"]) <= 5.0, plan["poses"]
    assert 30.0 <= o["plan_off_speech_ms"] <= 50.0
    assert "the plan is +" in summary_line(r) and "ms off the speech" in summary_line(r)


def test_too_few_poses_give_no_percentile_and_the_line_says_so(sim_rig_path):
    rig = load_rig(sim_rig_path)
    line = prepare_text("Bob, a map.", rig)
    r = _play(rig, line.servo, line.utterance).report
    o = r["speech_offset"]
    assert 1 <= o["count"] < MIN_POSES_FOR_PERCENTILES
    assert o["p95_abs_ms"] is None and o["p99_abs_ms"] is None
    assert o["p50_ms"] is not None and o["max_abs_ms"] >= abs(o["p50_ms"])
    assert "too few for percentiles" in o["note"]
    assert "too few for a p99" in summary_line(r)


def test_a_coarse_read_back_is_named_not_measured(simulate, sim_rig_path):
    """The same run's read-back thinned to every third sample (30 ms, as the streamer's
    ~17 Hz position reads used to be) cannot time a pose to a few ms: the report says so
    instead of a figure, and gives one from the full read-back."""
    rig = load_rig(sim_rig_path)
    line = prepare_text("Bob bought a map of Bombay.", rig)
    utt = line.utterance
    with simulate(rig) as sim:
        bus = open_bus(rig, port=sim.port)
        try:
            bus.connect()
            res = play_line(bus, rig, line.servo, utt.audio, utt.sample_rate, audio="none",
                            phonemes=utt.phonemes, say=lambda _l: None)
        finally:
            bus.close()
    assert res.report["speech_offset"]["count"] >= 3
    log = res.log
    log.telemetry_t, log.telemetry_pos = log.telemetry_t[::3], log.telemetry_pos[::3]
    r = build_report(log=log, rig=rig, servo_track=line.servo, audio_start=res.audio_start,
                     audio_duration=utt.duration, rate=100.0, phonemes=utt.phonemes)
    o = r["speech_offset"]
    assert o["count"] == 0 and o["p50_ms"] is None
    assert "read back only every 30 ms" in o["unavailable"], o["unavailable"]
    assert "n/a (the present position was read back only every" in summary_line(r)


# -- the measurement itself -------------------------------------------------------------
def _ph(*items) -> list[Phoneme]:
    t, out = 0.0, []
    for sym, dur in items:
        out.append(Phoneme(sym, t, t + dur))
        t += dur
    return out


def test_speech_poses_from_phoneme_times():
    ph = _ph(("sil", 0.2), ("b", 0.06), ("aa", 0.15), ("m", 0.08), ("b", 0.04),
             ("iy", 0.1), ("p", 0.07), ("aa", 0.12), ("m", 0.08), ("sil", 0.3))
    poses = speech_poses(ph)
    # the b after the pause and the m before it merge with the lips' rest: not timed
    assert [(p.kind, p.phoneme) for p in poses] == [("max", "aa"), ("min", "m b"),
                                                     ("min", "p"), ("max", "aa")]
    mb = poses[1]
    assert mb.time == pytest.approx(0.41 + 0.06)   # the run's middle, not each phone's
    assert not is_open_vowel("i") and all(is_open_vowel(v) for v in ("ɑ", "ɔ", "æ"))
    # diphthongs peak in their first half
    assert not any(is_open_vowel(v) for v in ("aɪ", "aʊ", "ɔɪ"))
    # windows never reach half-way to the next pose of the same kind
    assert poses[1].hi <= 0.5 * (poses[1].time + poses[2].time) + 1e-9


@pytest.mark.parametrize("lag_ms", [-20.0, 0.0, 7.0, 40.0])
def test_offsets_are_recovered_from_a_100_hz_read_back(lag_ms):
    """A jaw path with closures held 40 ms and rounded opening peaks, lagging the speech
    by ``lag_ms``, read at 100 Hz with a random phase and whole-tick readings: the
    interpolated hold middles give the lag to a fraction of the sample interval."""
    ph = _ph(("sil", 0.2), ("aa", 0.15), ("m", 0.1), ("aa", 0.2), ("b", 0.08),
             ("ae", 0.16), ("p", 0.09), ("aa", 0.18), ("sil", 0.3))
    poses = speech_poses(ph)
    assert len(poses) == 7
    lag = lag_ms / 1000
    knots_t = [poses[0].time + lag - 0.1] + [q.time + lag + d for q in poses
                                             for d in (-0.02, 0.02)] + [poses[-1].time
                                                                        + lag + 0.1]
    knots_x = [2048.0] + [v for q in poses for v in ((2048.0,) * 2 if q.kind == "min"
                                                     else (2300.0, 2300.0))] + [2048.0]
    rng = np.random.default_rng(int(lag_ms) + 100)
    t = np.arange(0.0, 1.5, 0.010) + rng.uniform(0, 0.010)
    x = np.rint(np.interp(t, knots_t, knots_x))
    got = measure_speech_offsets(poses, t, x, tol=3.0, duration=1.45)
    offs = np.array([g["offset_ms"] for g in got])
    assert offs.size >= 6
    np.testing.assert_allclose(offs, lag_ms, atol=2.5)


def test_report_json_and_line_stay_one_line(sim_rig_path, tmp_path):
    code = main(["say", "Bob.", "--rig", str(sim_rig_path), "--audio", "none",
                 "--report", str(tmp_path / "r.json")])
    assert code == 0
    r = json.loads((tmp_path / "r.json").read_text())
    for key in ("speech_offset", "offset", "telemetry"):
        assert key in r
    buf = io.StringIO()
    print(summary_line(r), file=buf)
    assert buf.getvalue().count("\n") == 1
