"""``animatronic mic`` on the real sound stack: microphone → first goal on the wire, the
session's CPU at 100 Hz, and how closely the jaw follows the voice's loudness.

A private sound server (``.ci/sound-server``, started here when none runs) gives a paced
null sink whose monitor is the microphone; a recording is played into the sink from here
through the runtime's sound output, whose DAC times say when each sample reached the sink
(checked against the sink's monitor to a millisecond by the sound-device tests); the
servos are hw_sim's in its own process (``animatronic sim --record``: when each goal
reached the wire). ``animatronic mic`` runs as its own process too, so its CPU is its own.

- latency: vowel-like bursts (150 ms, 350 ms apart): each burst reaching the sink → the
  first jaw goal that opens on the wire; median and p99 (target ≤ 30 ms plus the input
  buffer: the input stream's latency and its block);
- CPU: the mic process's CPU time over its session (% of one core; target ≤ 10), beside
  the same run's floor (``bench.floor``: a bare 100 Hz goal write and proof read on the
  same simulator, no SDK or numpy in its loop — where wake-ups are dear, it shows here);
- correlation: a spoken recording's loudness envelope (30 ms RMS every 10 ms, dB) against
  the jaw goals in force on the wire, at the best lag (target ≥ 0.8).
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

import hw_sim
from animatronic.runtime.audio import SoundDeviceOutput
from bench.common import Row
from calib import load_rig
from lipmodel.speech import synthesize

REPO = Path(__file__).resolve().parents[1]
RATE = 22050
BURSTS = 20
#: Bursts 503.7 ms apart, not a whole number of frames: each one meets the frame grid at
#: another phase (500 ms put all 20 at one phase, and a run's median moved by a frame).
BURST_S, GAP_S = 0.15, 0.3537
LEAD_IN_S = 3.0  # the mic process starts (imports, connect) before the sound
FLOOR_S = 8.0  # how long the bare loop that is the CPU row's baseline runs
TEXT = ("Mama made Bob a bamboo map, and Pam bought a plum pie. Hello from animatronic. "
        "My mother made maple muffins. Please pass me the map.")


def _start_server() -> tuple[dict[str, str], str | None]:
    """The environment of a running sound server, starting one if none is (its dir)."""
    if os.environ.get("ANIMATRONIC_SOUND_SERVER"):
        return {}, None
    out = subprocess.run([str(REPO / ".ci" / "sound-server"), "start"], capture_output=True,
                         text=True, timeout=120, check=True).stdout
    env = dict(re.findall(r"^export (\w+)=(.*)$", out, flags=re.M))
    os.environ.update(env)
    return env, env["ANIMATRONIC_SOUND_DIR"]


def envelope_db(x: np.ndarray, rate: int, win_s: float = 0.03, hop_s: float = 0.01
                ) -> tuple[np.ndarray, np.ndarray]:
    """The loudness envelope: RMS level [dB, floored at −60] of ``win_s`` windows every
    ``hop_s`` (speech analysis's usual 30 ms / 10 ms), and each window's middle [s]."""
    hop, w = round(hop_s * rate), round(win_s * rate)
    n = (x.size - w) // hop + 1
    idx = np.arange(n)[:, None] * hop + np.arange(w)
    p = np.mean(x[idx].astype(np.float64) ** 2, axis=1)
    return np.maximum(10 * np.log10(p + 1e-12), -60.0), (np.arange(n) * hop + w / 2) / rate


def _session(audio: np.ndarray, tmp: Path, name: str) -> dict[str, Any]:
    """Play ``audio`` into the sink while ``animatronic mic`` drives hw_sim; the mic's
    report, the jaw goals on the wire and when the audio's first sample reached the sink
    (the sound output's DAC time, which tests/animatronic/runtime/test_sound_device.py
    checks against the sink's monitor to within a millisecond)."""
    rig = load_rig("sim-dynamixel")
    rec = tmp / f"{name}.npz"
    report = tmp / f"{name}.json"
    env = dict(os.environ, PYTHONPATH=str(REPO), PYTHONUNBUFFERED="1")
    sim = subprocess.Popen([sys.executable, "-m", "animatronic", "sim", "--rig",
                            "sim-dynamixel", "--record", str(rec)], stdout=subprocess.PIPE,
                           stderr=subprocess.DEVNULL, text=True, env=env)
    out = SoundDeviceOutput(RATE)
    try:
        port = sim.stdout.readline().split(maxsplit=1)[1].strip()
        seconds = LEAD_IN_S + audio.size / RATE + 1.0
        mic = subprocess.Popen([sys.executable, "-m", "animatronic", "mic", "--rig",
                                "sim-dynamixel", "--port", port, "--seconds",
                                f"{seconds:.2f}", "--report", str(report)],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               env=env)
        time.sleep(LEAD_IN_S)
        out.play(audio)
        time.sleep(0.5)  # past the prefill callbacks, whose DAC times are not when they play
        t_audio = out.start_monotonic  # read while the stream runs (its clock is live)
        out_err = mic.communicate(timeout=120)[1]
        out.wait(timeout=5)
        if mic.returncode != 0:
            raise RuntimeError(f"animatronic mic failed: {out_err.strip()}")
    finally:
        out.close()
        sim.send_signal(signal.SIGINT)
        sim.wait(timeout=30)
    goals = hw_sim.load(rec).goals_of(rig.channel("jaw_open").id)
    return {"report": json.loads(report.read_text()), "goals": goals, "t_audio": t_audio,
            "closed": rig.channel("jaw_open").neutral}


def _floor(tmp: Path) -> float:
    """CPU of ``bench.floor`` (a bare 100 Hz goal write + proof read loop) on its own
    simulator, in its own process, for FLOOR_S: the same-run baseline [% core]."""
    env = dict(os.environ, PYTHONPATH=str(REPO))
    sim = subprocess.Popen([sys.executable, "-m", "animatronic", "sim", "--rig",
                            "sim-dynamixel"], stdout=subprocess.PIPE,
                           stderr=subprocess.DEVNULL, text=True, env=env)
    try:
        port = sim.stdout.readline().split(maxsplit=1)[1].strip()
        out = subprocess.run([sys.executable, "-m", "bench.floor", port, str(FLOOR_S)],
                             capture_output=True, text=True, timeout=60, env=env,
                             cwd=REPO, check=True).stdout
    finally:
        sim.send_signal(signal.SIGINT)
        sim.wait(timeout=30)
    return float(json.loads(out)["cpu_percent"])


def _bursts() -> tuple[np.ndarray, np.ndarray]:
    """Vowel-like bursts (a 150 Hz pulse train through two resonances), 150 ms each;
    (audio, onset times s)."""
    from scipy.signal import lfilter  # heavy; only the bench needs it

    n = round(BURST_S * RATE)
    t = np.arange(n) / RATE
    src = np.sign(np.sin(2 * np.pi * 150 * t))
    for f, bw in ((700.0, 110.0), (1200.0, 120.0)):
        r = np.exp(-np.pi * bw / RATE)
        src = lfilter([1 - r], [1, -2 * r * np.cos(2 * np.pi * f / RATE), r * r], src)
    burst = 0.3 * src / np.abs(src).max() * np.hanning(n) ** 0.1
    gap = np.zeros(round(GAP_S * RATE))
    audio = np.concatenate([np.concatenate([burst, gap]) for _ in range(BURSTS)])
    onsets = np.arange(BURSTS) * (BURST_S + GAP_S)
    return audio.astype(np.float32), onsets


def run(quick: bool) -> list[Row]:
    try:
        env, own = _start_server()
    except (OSError, subprocess.SubprocessError) as e:
        print(f"[bench] mic: no sound server ({e}); skipped", file=sys.stderr)
        return [Row("mic", "skipped: no sound server (.ci/sound-server start failed)",
                    float("nan"), "")]
    rows: list[Row] = []
    try:
        with tempfile.TemporaryDirectory(prefix="bench_mic-") as d:
            tmp = Path(d)
            audio, onsets = _bursts()
            s = _session(audio, tmp, "bursts")
            goals, closed = s["goals"], s["closed"]
            lat = []
            for on in s["t_audio"] + onsets:
                k = np.flatnonzero((goals[:, 0] >= on - 0.005) & (goals[:, 1] > closed + 3))
                if k.size and goals[k[0], 0] < on + BURST_S:
                    lat.append(goals[k[0], 0] - on)
            lat = 1000.0 * np.array(lat)
            inp = s["report"]["input"]
            block_ms = 1000.0 * inp["block"] / inp["sample_rate"]
            buffer_ms = block_ms + inp["latency_ms"]
            tag = f"100 Hz, {lat.size}/{BURSTS} bursts"
            rows.append(Row("mic", f"microphone → first goal, median ({tag})",
                            float(np.median(lat)), "ms", target=f"<= {30 + buffer_ms:g}"))
            rows.append(Row("mic", f"microphone → first goal, p99 ({tag})",
                            float(np.percentile(lat, 99)), "ms",
                            target=f"<= {30 + buffer_ms:g}"))
            rows.append(Row("mic", "input buffer (stream latency + block, on top)",
                            buffer_ms, "ms"))
            utt = synthesize(TEXT if not quick else TEXT.split(". ")[0] + ".")
            sp = _session(utt.audio, tmp, "speech")
            env_db, mid = envelope_db(utt.audio, RATE)
            t = sp["t_audio"] + mid
            g = sp["goals"]
            best = (-1.0, 0.0)
            for lag in np.arange(0.0, 0.101, 0.002):
                k = np.clip(np.searchsorted(g[:, 0], t + lag, side="right") - 1, 0,
                            g.shape[0] - 1)
                best = max(best, (float(np.corrcoef(env_db, g[k, 1])[0, 1]), float(lag)))
            rows.append(Row("mic", f"jaw vs loudness envelope, r (best lag "
                                   f"{1000 * best[1]:.0f} ms, {utt.duration:.1f} s of speech)",
                            best[0], "", target=">= 0.8"))
            cpu = [x["report"]["cpu_percent"] for x in (s, sp)]
            rows.append(Row("mic", "CPU of the mic session at 100 Hz (9 servos)",
                            float(np.mean(cpu)), "% core", baseline=_floor(tmp),
                            baseline_name="bare 100 Hz write + reply loop", target="<= 10"))
    finally:
        if own is not None:
            subprocess.run([str(REPO / ".ci" / "sound-server"), "stop", own], timeout=60,
                           capture_output=True)
            for k in env:
                os.environ.pop(k, None)
    return rows
