"""CPU per streamed second at 100 Hz for every kind of bus, beside Dynamixel Protocol 2.0, in
one run: each shipped rig streams the same line to its simulated hardware.

The simulator runs in its own process (``animatronic sim``), so the CPU measured here is the
runtime's alone: the streamer, the backend and its client library (dynamixel-sdk,
feetech-servo-sdk, pyserial with our Firmata / SSC-32 / Mini SSC code). Replies are delayed
2 ms, as through a USB adapter, so that waiting for one costs what it costs on hardware.
Each rig's lead is its own (as shipped). hw_sim delays every status packet, so a Feetech
SYNC_READ (one status packet per servo) waits the delay once per servo, where a real adapter
would deliver the burst in one USB transfer: its read-backs are the slowest here. A bus
whose read of every servo (the proof that the last goal left) takes more than half of
each frame asks one servo per read-back, in turn, where that is much quicker; if the read
is still most of a frame, its goals move every N-th frame (`frames streamed per s`).
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

from bench.common import Row
from bench.simproc import line_of, sim_process, stream_timed
from calib import load_rig, targets

RATE = 100.0
#: shipped rig → what it is (the first is the baseline)
RIGS = {"sim-dynamixel": "Dynamixel 2.0", "feetech-mouth": "Feetech STS",
        "ax12-mouth": "Dynamixel 1.0", "maestro-skull": "Maestro",
        "arduino-skull": "Firmata", "ssc32-mouth": "SSC-32", "minissc-jaw": "Mini SSC"}
SENTENCES = ("Hello from animatronic.", "Bob bought a map of Bombay.",
             "My mother made maple muffins.", "Please pass me the map.",
             "A bamboo boat bobbed by the pier.", "Pam may buy a pumpkin pie.")


def _line(seconds: float) -> str:
    return line_of(SENTENCES, seconds)


def _stream_once(name: str, utt, tmp: Path) -> dict:
    from animatronic.backends.kinds import backend_for
    from animatronic.runtime.audio import VirtualSoundCard
    from animatronic.runtime.report import jitter_stats
    from animatronic.runtime.stream import StreamConfig, Streamer
    from calib.rigfile import shipped_rig_path
    from lipmodel import speech

    rig_path = tmp / f"{name}.toml"
    rig_path.write_text(shipped_rig_path(name).read_text(encoding="utf-8"), encoding="utf-8")
    rig = load_rig(rig_path)
    st = targets(rig, speech.lip_track(utt))
    with sim_process(rig_path, tmp) as port:
        out = VirtualSoundCard(utt.sample_rate)
        with backend_for(rig, port) as bus:
            streamer = Streamer(bus, rig, st, out.clock, StreamConfig(rate=RATE))
            log, cpu, wall = stream_timed(streamer, out, utt.audio, utt.duration)
        out.close()
    return {"cpu_per_s": cpu / max(wall, 1e-9), "jitter": jitter_stats(log),
            "dropped": log.frames_dropped, "errors": log.errors,
            "streamed": int(np.isfinite(log.frame_audio).sum()),
            "reads": len(log.telemetry_t), "servos": len(rig.channels),
            "speed": log.speed}


def run(quick: bool) -> list[Row]:
    from lipmodel import speech

    seconds = 5.0 if quick else 30.0
    utt = speech.synthesize(_line(seconds))
    rows: list[Row] = []
    with tempfile.TemporaryDirectory(prefix="bench_backends-") as d:
        tmp = Path(d)
        results = {name: _stream_once(name, utt, tmp) for name in RIGS}
    base_name = next(iter(RIGS))
    base = results[base_name]
    base_tag = f"{RIGS[base_name]}, {base['servos']} servos"
    for name, r in results.items():
        tag = f"{RIGS[name]}, {name}, {r['servos']} servos, {RATE:g} Hz, {utt.duration:.0f} s"
        beside = {} if name == base_name else {"baseline": 100 * base["cpu_per_s"],
                                               "baseline_name": base_tag}
        rows.append(Row("backends", f"CPU per streamed s ({tag})", 100 * r["cpu_per_s"],
                        "% core", target="<= 10", **beside))
        rows.append(Row("backends", f"read-backs per s ({RIGS[name]})",
                        r["reads"] / utt.duration, "1/s"))
        rows.append(Row("backends", f"loop jitter p99 ({RIGS[name]})", r["jitter"]["p99_ms"],
                        "ms"))
        rows.append(Row("backends", f"frames dropped ({RIGS[name]}, of {r['streamed']})",
                        r["dropped"], "frames"))
        # (a bus whose read-backs take most of a frame moves its goals every N-th frame)
        rows.append(Row("backends", f"frames streamed per s ({RIGS[name]})",
                        r["streamed"] / utt.duration, "1/s"))
        rows.append(Row("backends", f"planned speed, of the slew limits ({RIGS[name]})",
                        r["speed"], ""))
        if r["errors"]:
            print(f"[bench] backends {name} errors: {r['errors'][:3]}", file=sys.stderr)
    return rows
