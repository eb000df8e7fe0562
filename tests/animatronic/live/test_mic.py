"""`animatronic mic` on the real sound stack: a recording is played into the sound server's
null sink, the sink's monitor is the microphone (PortAudio's default input), the servos are
hw_sim's. Checked on what reached the wire and the mechanism: the jaw follows the
recording's loudness envelope, its first goal leaves soon after the first sound, the lips
close when the voice stops, every goal within the limits, the session ends at neutral
with torque off; the monitor output plays the voice delayed as asked."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from animatronic.cli import main
from calib import load_rig
from lipmodel.speech import synthesize, write_wav

from ..conftest import SINK_BUSY_US, MonitorCapture

TEXT = "Mama made Bob a bamboo map, and Pam bought a plum pie. Hello from animatronic."
#: The recording starts this long after the session (the stream and the sink warm up).
LEAD_IN_S = 1.0
#: The jaw's goals against the recording's loudness envelope (10 ms RMS, dB).
MIN_CORRELATION = 0.8

pytestmark = pytest.mark.usefixtures("sound_stack")


def envelope_db(x: np.ndarray, rate: int, win_s: float = 0.03, hop_s: float = 0.01
                ) -> tuple[np.ndarray, np.ndarray]:
    """The loudness envelope: RMS level [dB, floored at −60] of 30 ms windows every 10 ms
    (as bench/bench_mic.py), and each window's middle [s]."""
    hop, w = round(hop_s * rate), round(win_s * rate)
    n = (x.size - w) // hop + 1
    idx = np.arange(n)[:, None] * hop + np.arange(w)
    p = np.mean(x[idx].astype(np.float64) ** 2, axis=1)
    return np.maximum(10 * np.log10(p + 1e-12), -60.0), (np.arange(n) * hop + w / 2) / rate


def held(t_goals: np.ndarray, v: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The goal in force at each time ``t`` (the last one received before it)."""
    k = np.clip(np.searchsorted(t_goals, t, side="right") - 1, 0, t_goals.size - 1)
    return v[k]


def best_lag(ref: np.ndarray, sig_at, lags_s: np.ndarray) -> tuple[float, float]:
    """(lag, correlation) maximising corr(ref, sig_at(lag)) over ``lags_s``."""
    rho = [np.corrcoef(ref, sig_at(lag))[0, 1] for lag in lags_s]
    k = int(np.nanargmax(rho))
    return float(lags_s[k]), float(rho[k])


def play_later(path, sink: str) -> subprocess.Popen:
    """paplay ``path`` into ``sink`` after LEAD_IN_S (its own process: another program
    speaking into the microphone)."""
    return subprocess.Popen(["sh", "-c", f"sleep {LEAD_IN_S}; exec paplay --device={sink} "
                                         f"{path}"])


@pytest.fixture(scope="module")
def voice(tmp_path_factory):
    utt = synthesize(TEXT)
    path = tmp_path_factory.mktemp("mic") / "voice.wav"
    write_wav(path, utt.audio, utt.sample_rate)
    return utt, path


@pytest.fixture(scope="module")
def heard(voice, simulate, sim_rig_path, sound_stack, tmp_path_factory):
    """One mic session while the recording plays into the sink and the sink is recorded."""
    utt, path = voice
    rig = load_rig(sim_rig_path)
    out = tmp_path_factory.mktemp("mic-run") / "mic.json"
    seconds = LEAD_IN_S + utt.duration + 1.2
    with simulate(rig) as sim, MonitorCapture(sound_stack) as cap:
        player = play_later(path, sound_stack.sink)
        code = main(["mic", "--rig", str(sim_rig_path), "--port", sim.port,
                     "--seconds", f"{seconds:.2f}", "--report", str(out)])
        player.wait(timeout=30)
        time.sleep(0.1)
        jaw_id = rig.channel("jaw_open").id
        goals = sim.recorder.goals_of(jaw_id)
        phys = sim.recorder.positions_of(jaw_id)
        tq = sim.recorder.torque
        monitor = (sim.monitor.count, sim.monitor.violations[:3])
        ends = {c.name: (sim.recorder.positions_of(c.id)[-1, 1], c.neutral) for c in rig.channels}
    t_voice, rho = cap.locate(utt.audio)
    return {"code": code, "report": json.loads(out.read_text()), "utt": utt, "rig": rig,
            "goals": goals, "phys": phys, "torque": tq, "monitor": monitor, "ends": ends,
            "t_voice": t_voice, "rho": rho}


def test_session_ends_at_neutral_with_torque_off_and_every_goal_in_limits(heard):
    r = heard["report"]
    assert heard["code"] == 0, r["errors"]
    assert r["input"]["overflows"] == 0 and r["errors"] == []
    assert r["end"] == {"reason": "end of session", "neutral_reached": True,
                        "torque_released": True}
    assert heard["monitor"][0] == 0, heard["monitor"][1]
    for name, (pos, neutral) in heard["ends"].items():
        assert abs(pos - neutral) <= 2.0, (name, pos, neutral)
    tq = heard["torque"]
    assert tq.size and tq[-1, 2] == 0
    # frames at the input's rate, none lost on the way
    assert r["frames"]["sent"] >= 0.9 * r["frames"]["made"] - 60  # less the pre-roll
    assert r["frames"]["dropped"] <= 0.02 * r["frames"]["made"]


def test_jaw_follows_the_loudness_envelope_of_the_recording(heard):
    assert heard["rho"] >= 0.95, "the monitor capture does not hold the recording"
    utt, goals = heard["utt"], heard["goals"]
    env, mid = envelope_db(utt.audio, utt.sample_rate)
    t = heard["t_voice"] + mid
    lag, rho = best_lag(env, lambda lag: held(goals[:, 0], goals[:, 1], t + lag),
                        np.arange(0.0, 0.101, 0.002))
    print(f"mic: jaw goals vs loudness envelope r = {rho:.3f} at lag {1000 * lag:.0f} ms")
    assert rho >= MIN_CORRELATION, (rho, lag)
    assert lag <= heard["report"]["pipeline_ms"] / 1000 + 0.03


def test_first_goal_leaves_soon_after_the_first_sound_and_lips_close_after(heard):
    utt, goals, rig = heard["utt"], heard["goals"], heard["rig"]
    env, mid = envelope_db(utt.audio, utt.sample_rate, win_s=0.005, hop_s=0.001)
    onset = heard["t_voice"] + mid[int(np.argmax(env > -30.0))] - 0.0025  # its start
    closed = rig.channel("jaw_open").neutral
    moved = np.flatnonzero((goals[:, 0] >= onset - 0.05) & (goals[:, 1] > closed + 3))
    assert moved.size
    latency = goals[moved[0], 0] - onset
    inp = heard["report"]["input"]
    buffer_ms = 1000 * inp["block"] / inp["sample_rate"] + inp["latency_ms"]
    print(f"mic: first sound → first jaw goal on the wire {1000 * latency:.1f} ms "
          f"(input buffer {buffer_ms:.0f} ms)")
    assert 0.0 <= latency <= 0.030 + buffer_ms / 1000, latency
    # 0.4 s after the voice ends (before the session's own end) the jaw is shut
    t_end = heard["t_voice"] + utt.duration
    after = goals[(goals[:, 0] > t_end + 0.4) & (goals[:, 0] < t_end + 0.8), 1]
    assert after.size and np.all(after <= closed + 2), after


@pytest.fixture
def second_sink(sound_stack):
    """A second null sink for the monitor output (so it does not feed the microphone)."""
    def pactl(*a: str) -> str:
        return subprocess.run(["pactl", *a], capture_output=True, text=True, timeout=5,
                              check=True).stdout.strip()

    index = pactl("load-module", "module-null-sink", "sink_name=mic_monitor", "rate=16000",
                  "channels=1")
    # an idle null sink renders 2 s blocks (see .ci/sound-server): keep a 10 ms recorder on
    # its monitor, and wait until the sink runs in short blocks
    keeper = subprocess.Popen(["parec", "-d", "mic_monitor.monitor", "--latency-msec=10",
                               "--raw"], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)
    old = os.environ.get("PULSE_SINK")
    try:
        for _ in range(50):
            lat = re.search(r"Name: mic_monitor\n(?:.*\n)*?\s*Latency: (\d+) usec",
                            pactl("list", "sinks"))
            if lat and int(lat.group(1)) < SINK_BUSY_US:
                break
            time.sleep(0.1)
        else:
            pytest.fail("the second sink stays idle (2 s blocks)", pytrace=False)
        os.environ["PULSE_SINK"] = "mic_monitor"  # this process's streams play there
        yield "mic_monitor"
    finally:
        if old is None:
            os.environ.pop("PULSE_SINK", None)
        else:
            os.environ["PULSE_SINK"] = old
        keeper.terminate()
        keeper.wait(timeout=5)
        pactl("unload-module", index)


def capture_of(sound_stack, source: str) -> MonitorCapture:
    old = os.environ.get("PULSE_SOURCE")
    os.environ["PULSE_SOURCE"] = source
    try:
        return MonitorCapture(sound_stack)
    finally:
        if old is None:
            os.environ.pop("PULSE_SOURCE", None)
        else:
            os.environ["PULSE_SOURCE"] = old


@pytest.mark.parametrize("delay", ["150", "auto"])
def test_monitor_plays_the_voice_delayed_so_sound_and_motion_land_together(
        delay, voice, simulate, sim_rig_path, sound_stack, second_sink, tmp_path):
    utt, path = voice
    rig = load_rig(sim_rig_path)
    out = tmp_path / "mic.json"
    with simulate(rig) as sim, MonitorCapture(sound_stack) as heard_in, \
            capture_of(sound_stack, f"{second_sink}.monitor") as played:
        player = play_later(path, sound_stack.sink)
        code = main(["mic", "--rig", str(sim_rig_path), "--port", sim.port,
                     "--seconds", f"{LEAD_IN_S + utt.duration + 0.6:.2f}",
                     "--monitor-delay", delay, "--report", str(out)])
        player.wait(timeout=30)
        time.sleep(0.3)
        phys = sim.recorder.positions_of(rig.channel("jaw_open").id)
    r = json.loads(out.read_text())
    assert code == 0, r["errors"]
    want = r["monitor"]["delay_ms"] / 1000
    if delay == "150":
        assert want == pytest.approx(0.150)
    else:  # the pipeline, the loudness follower's rise and the jaw's mechanical latency
        assert want == pytest.approx(r["pipeline_ms"] / 1000 + 0.008 + 0.010, abs=1e-4)
    t_in, rho_in = heard_in.locate(utt.audio)
    # the voice as played: resampled twice and its clock followed sample by sample, so
    # found by its loudness envelope
    t_out, rho_out = played.locate(utt.audio, envelope=True)
    # (0.89 … 0.95 seen for the voice as played; a wrong match is far below)
    assert rho_in >= 0.95 and rho_out >= 0.85, (rho_in, rho_out)
    print(f"mic monitor {delay}: voice out − in = {1000 * (t_out - t_in):.1f} ms "
          f"(asked {1000 * want:.1f})")
    assert abs((t_out - t_in) - want) <= 0.010
    if delay == "auto":
        # the physical jaw against the voice as it came out of the speaker
        env, mid = envelope_db(utt.audio, utt.sample_rate)
        t = t_out + mid
        lag, rho = best_lag(env, lambda lag: np.interp(t + lag, phys[:, 0], phys[:, 1]),
                            np.arange(-0.05, 0.051, 0.002))
        print(f"mic monitor auto: jaw motion vs the voice heard: r = {rho:.3f} at "
              f"{1000 * lag:+.0f} ms")
        # within 25 ms (measured: +8 … +16 ms, the jaw's slew limit on fast openings;
        # ITU-R BT.1359 cannot detect motion up to 45 ms after the sound)
        assert rho >= MIN_CORRELATION and abs(lag) <= 0.025, (rho, lag)


def test_ctrl_c_ends_the_session_at_neutral_with_torque_off(voice, simulate, sim_rig_path,
                                                             sound_stack, tmp_path):
    """SIGINT to a running ``animatronic mic`` while the voice moves the jaw: exit 130, the
    mouth ramped to neutral and torque off, as hw_sim recorded it."""
    _utt, path = voice
    rig = load_rig(sim_rig_path)
    with simulate(rig) as sim:
        player = play_later(path, sound_stack.sink)
        proc = subprocess.Popen(
            [sys.executable, "-m", "animatronic", "mic", "--rig", str(sim_rig_path),
             "--port", sim.port, "--report", str(tmp_path / "r.json")],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            env=dict(os.environ, PYTHONUNBUFFERED="1"))
        try:
            t_end = time.monotonic() + 20
            while time.monotonic() < t_end:  # until the voice really moves the jaw
                g = sim.recorder.goals_of(rig.channel("jaw_open").id)
                if g.size and np.ptp(g[:, 1]) > 50:
                    break
                time.sleep(0.05)
            time.sleep(0.3)
            proc.send_signal(signal.SIGINT)
            _out, err = proc.communicate(timeout=30)
        finally:
            if proc.poll() is None:
                proc.kill()
            player.wait(timeout=30)
        assert proc.returncode == 130, err
        assert "interrupted" in err and "Traceback" not in err
        r = json.loads((tmp_path / "r.json").read_text())
        assert r["end"]["reason"] == "interrupted" and r["end"]["signal"] == signal.SIGINT
        assert r["end"]["neutral_reached"] and r["end"]["torque_released"]
        tq = sim.recorder.torque
        for c in rig.channels:
            ev = tq[tq[:, 1] == c.id]
            assert ev.size and ev[-1, 2] == 0, c.name
            assert abs(sim.recorder.positions_of(c.id)[-1, 1] - c.neutral) <= 2.0, c.name
        assert sim.monitor.count == 0, sim.monitor.violations[:3]
