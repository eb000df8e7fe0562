"""`say`, `play` and `live` on ``--audio default`` through PortAudio on a real, paced sound
server (the null sink of ``.ci/sound-server``), servos on hw_sim's pty. The sink's monitor
is recorded with its own timestamps: the independent record of when the sound really
played, against which the sync report's audio start is judged."""

from __future__ import annotations

import io
import json
import time
import wave

import numpy as np
import pytest

from animatronic.cli import main
from animatronic.live import Events, LiveMouth
from calib import Rig, load_rig
from lipmodel import speech

from ..conftest import bilabial_closure_offsets, played_phonemes

TEXT = "Hello from animatronic. Bob bought a map of Bombay."
SHOW_TEXT = "Bob bought a map of Bombay."
LIVE_TEXT = "Yes, no, and maybe."
#: The report's audio start against the sound's arrival in the monitor capture [ms].
START_TOL_MS = 10.0
#: Normalised correlation of the capture with what was played: the same samples.
SAME_SOUND = 0.95
#: The same for loudness envelopes of the same speech synthesized twice.
SAME_SPEECH = 0.9

pytestmark = pytest.mark.usefixtures("sound_stack")


def read_wav(path) -> np.ndarray:
    with wave.open(str(path)) as w:
        pcm = np.frombuffer(w.readframes(w.getnframes()), dtype="<i2")
    return pcm.astype(np.float32) / 32767.0


def ends_safe(sim, rig: Rig) -> None:
    """Every servo's last torque event is off, its shaft at neutral, no limit broken."""
    tq = sim.recorder.torque
    for c in rig.channels:
        events = tq[tq[:, 1] == c.id]
        assert events.size and events[-1, 2] == 0, f"{c.name}: torque not released"
        assert abs(sim.recorder.positions_of(c.id)[-1, 1] - c.neutral) <= 2.0, c.name
    assert sim.monitor.count == 0, sim.monitor.violations[:3]


def on_the_device(report: dict) -> None:
    """The run used the sound device, not the virtual card's fallback."""
    assert report["audio"]["output"].startswith("sound device"), report["audio"]


@pytest.fixture(scope="module")
def said(tmp_path_factory, simulate, sim_rig_path, sound_stack, record_monitor):
    """One line said on ``--audio default`` while the sink's monitor is recorded."""
    d = tmp_path_factory.mktemp("say-dev")
    rig = load_rig(sim_rig_path)
    with simulate(rig) as sim, record_monitor() as cap:
        code = main(["say", TEXT, "--rig", str(sim_rig_path), "--port", sim.port,
                     "--audio", sound_stack.device, "--report", str(d / "run.json"),
                     "--wav", str(d / "played.wav")])
        time.sleep(0.1)  # the last samples reach the monitor
        ends_safe(sim, rig)
        jaw = sim.recorder.positions_of(rig.channel("jaw_open").id)
    return {"code": code, "report": json.loads((d / "run.json").read_text()), "cap": cap,
            "played": read_wav(d / "played.wav"), "jaw": jaw, "rig": rig}


def test_say_on_the_sound_device_in_step_and_safe(said):
    r = said["report"]
    assert said["code"] == 0, r["errors"]
    on_the_device(r)
    assert r["end"] == {"reason": "end of line", "neutral_reached": True,
                        "torque_released": True}
    assert r["frames"]["streamed"] >= 0.9 * r["audio"]["duration_s"] * 100
    assert r["frames"]["dropped"] <= 0.05 * r["frames"]["streamed"]
    # the jaw's key poses on hw_sim's 1 kHz physical trace, on the sound card's clock
    start, jaw = r["audio"]["start_monotonic"], said["jaw"]
    offs = bilabial_closure_offsets(jaw[:, 0] - start, jaw[:, 1], played_phonemes(r, TEXT))
    assert offs.size >= 6 and abs(np.median(offs)) <= 10.0, offs
    # see test_say_e2e: a long bilabial run's hold ends with the next vowel's opening
    assert np.percentile(np.abs(offs), 90) <= 25.0 and np.abs(offs).max() <= 35.0, offs


def test_report_audio_start_is_when_the_sound_reached_the_sink(said):
    """The whole line is in the monitor capture, and its first sample got there within
    10 ms of the report's ``audio.start_monotonic``."""
    cap, played = said["cap"], said["played"]
    assert cap.problems == 0, "the monitor capture over/underflowed"
    assert played.size >= 0.95 * said["report"]["audio"]["duration_s"] * 22050
    t, rho = cap.locate(played)
    assert rho >= SAME_SOUND, f"the capture does not hold the line (correlation {rho:.3f})"
    err_ms = 1000.0 * (said["report"]["audio"]["start_monotonic"] - t)
    print(f"say: audio start, report − monitor = {err_ms:+.2f} ms")
    assert abs(err_ms) <= START_TOL_MS, err_ms


@pytest.fixture(scope="module")
def show_dir(tmp_path_factory, sim_rig_path):
    d = tmp_path_factory.mktemp("show-dev") / "bob"
    assert main(["record", SHOW_TEXT, "-o", str(d), "--rig", str(sim_rig_path)]) == 0
    return d


def goals_on_wire(sim, rig: Rig) -> np.ndarray:
    """hw_sim's received goal frames, (N, C), a held pose collapsed to one row."""
    cols = [sim.recorder.goals_of(c.id)[:, 1] for c in rig.channels]
    f = np.column_stack([c[:min(x.size for x in cols)] for c in cols])
    keep = np.ones(f.shape[0], dtype=bool)
    keep[1:] = np.any(f[1:] != f[:-1], axis=1)
    return f[keep]


def test_play_on_the_sound_device_puts_the_virtual_cards_goals_on_the_wire(
        show_dir, sim_rig_path, simulate, sound_stack, record_monitor, tmp_path):
    """A show is frame-locked: on the sound card it sends the very goals it sends on the
    virtual card, and its sound reaches the sink where the report says it starts."""
    rig = load_rig(sim_rig_path)
    runs = {}
    for audio in ("none", sound_stack.device):
        with simulate(rig) as sim, record_monitor() as cap:
            code = main(["play", str(show_dir), "--rig", str(sim_rig_path), "--port",
                         sim.port, "--audio", audio, "--report", str(tmp_path / "r.json")])
            time.sleep(0.1)
            ends_safe(sim, rig)
            loops = json.loads((tmp_path / "r.json").read_text())["loops"]
            runs[audio] = (code, goals_on_wire(sim, rig), loops[0], cap)
    code, goals, report, cap = runs[sound_stack.device]
    assert code == 0 and runs["none"][0] == 0, report["errors"]
    on_the_device(report)
    assert report["end"]["reason"] == "end of line" and report["end"]["torque_released"]
    assert goals.shape[0] > 50 and np.array_equal(goals, runs["none"][1])
    show_audio = read_wav(show_dir / "audio.wav")
    t, rho = cap.locate(show_audio)
    assert rho >= SAME_SOUND, rho
    err_ms = 1000.0 * (report["audio"]["start_monotonic"] + report["show"]["lead_in_s"] - t)
    print(f"play: audio start, report − monitor = {err_ms:+.2f} ms")
    assert abs(err_ms) <= START_TOL_MS, err_ms
    # and the virtual card's run was silent on the sink
    assert np.abs(runs["none"][3].samples).max() < 1e-3


def test_live_on_the_sound_device_speaks_each_clause_in_order(
        sim_rig_path, simulate, sound_stack, record_monitor):
    """Live mode opens the device per clause: every clause of two lines reaches the sink,
    in order, and each line's first sound is where its `said` event puts it."""
    rig = load_rig(sim_rig_path)
    events: list[dict] = []
    err = io.StringIO()
    ev = Events(json_mode=True, out=io.StringIO(), err=err, sink=events.append)
    with simulate(rig) as sim, record_monitor() as cap:
        mouth = LiveMouth(rig, audio=sound_stack.device, port=sim.port, events=ev).start()
        try:
            assert mouth.submit(LIVE_TEXT).startswith("ok")
            assert mouth.submit("Bye.").startswith("ok")
            assert mouth.wait_idle(20)
        finally:
            mouth.close()
        time.sleep(0.1)
        ends_safe(sim, rig)
    assert "virtual sound card" not in err.getvalue(), err.getvalue()
    said = [e for e in events if e["event"] == "said"]
    assert [e["text"] for e in said] == [LIVE_TEXT, "Bye."]
    assert all(e["reason"] == "end of line" and e["errors"] == [] for e in said), said
    # the same speech, synthesized again (espeak-ng's samples differ a little each time):
    # found by its loudness envelope
    clauses = [u.audio for text in (LIVE_TEXT, "Bye.") for u in speech.synthesize_stream(text)]
    assert len(clauses) >= 3
    found = [cap.locate(a, envelope=True) for a in clauses]
    assert all(rho >= SAME_SPEECH for _, rho in found), [round(r, 3) for _, r in found]
    times = [t for t, _ in found]
    assert times == sorted(times)
    firsts = [times[0], times[-1]]  # "Bye." is one clause
    for e, t in zip(said, firsts, strict=True):
        err_ms = 1000.0 * (e["first_audio_t"] - t)
        print(f"live: first audio, event − monitor = {err_ms:+.2f} ms")
        assert abs(err_ms) <= START_TOL_MS, (err_ms, e, f"{cap.problems} capture problems")


def test_a_fed_sound_that_runs_dry_starts_and_ends_where_it_played(
        sound_stack, record_monitor):
    """Clause by clause (live), the next part can come late: the device plays silence
    until it does. The output's start is still when its first sample reached the sink
    (not moved on by the silence it played while it waited), and the sound's last
    samples reach the sink before the stream stops (a stopping stream drops what its
    buffers hold)."""
    from animatronic.runtime.audio import SoundDeviceOutput

    sr = 22050
    rng = np.random.default_rng(3)
    first, second = (rng.uniform(-0.5, 0.5, int(0.3 * sr)).astype(np.float32)
                     for _ in range(2))
    with record_monitor(sr) as cap:
        out = SoundDeviceOutput(sr, sound_stack.device)
        out.feed(first)
        out.start()
        time.sleep(0.3 + 0.15)  # the first part has played; 150 ms of nothing to play
        out.feed(second)
        out.end_of_input()
        assert out.wait(3.0)
        time.sleep(0.1)
        out.close()
    (t1, rho1), (t2, rho2) = cap.locate(first), cap.locate(second)
    assert min(rho1, rho2) >= SAME_SOUND, (rho1, rho2)
    assert t2 - t1 >= 0.3 + 0.1, "the device did not run dry between the parts"
    # the last 20 ms, where the second part put them
    end, rho_end = cap.locate(second[-int(0.02 * sr):])
    assert rho_end >= SAME_SOUND, f"the sound's end did not reach the sink ({rho_end:.3f})"
    assert abs(end - (t2 + 0.28)) <= 0.001, end - t2
    err_ms = 1000.0 * (out.start_monotonic - t1)
    print(f"fed output: start, output − monitor = {err_ms:+.2f} ms (a gap of "
          f"{1000 * (t2 - t1 - 0.3):.0f} ms)")
    assert abs(err_ms) <= START_TOL_MS, err_ms
