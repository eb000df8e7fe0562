"""Streaming to 8 Dynamixel servos on hw_sim at 100 and 200 Hz: loop jitter, CPU per
streamed second, and the measured audio-to-motion offset.

The simulator runs in its own process (``animatronic sim``), so the CPU measured here is
the runtime's alone. The baseline is the same streamer with the SDK's default port
timeout (0: it busy-waits for every reply), measured in the same run. The lead is one
frame period: hw_sim's servo reaches each streamed goal one frame later (it moves toward
the latest goal until the next arrives), which is the latency a rig for it would carry.
Replies are delayed 2 ms, as through a USB adapter, so that waiting for them costs what it
costs on hardware: nothing when the read blocks, a core's time when it spins.
"""

from __future__ import annotations

import re
import sys
import tempfile
from pathlib import Path

import numpy as np

from bench.common import Row
from bench.simproc import line_of, sim_process, stream_timed
from calib import load_rig, targets

SENTENCES = ("Hello from animatronic.", "Bob bought a map of Bombay.",
             "My mother made maple muffins.", "Please pass me the map.",
             "A bamboo boat bobbed by the pier.", "Pam may buy a pumpkin pie.",
             "Every morning we meet at the market.", "The puppet opened its mouth and spoke.")


def _rig_text(rate: float) -> str:
    """The shipped sim-dynamixel rig cut to 8 channels, lead = one frame at ``rate``."""
    from calib.rigfile import shipped_rig_path

    text = shipped_rig_path("sim-dynamixel").read_text(encoding="utf-8")
    blocks = text.split("[[channels]]")
    text = "[[channels]]".join(blocks[:9])  # header + 8 channels
    text = text.replace('name = "sim-dynamixel"', 'name = "bench-8"')
    return re.sub(r"latency_ms = \d+", f"latency_ms = {1000.0 / rate:g}", text)


def _line(seconds: float) -> str:
    return line_of(SENTENCES, seconds)


def _stream_once(rate: float, spin: bool, utt, tmp: Path) -> dict:
    import hw_sim
    from animatronic.backends.dynamixel import DynamixelBus
    from animatronic.runtime.audio import VirtualSoundCard
    from animatronic.runtime.report import jitter_stats, measure_offsets, offset_stats
    from animatronic.runtime.stream import StreamConfig, Streamer
    from lipmodel import speech

    rig_path = tmp / f"rig_{rate:g}.toml"
    rig_path.write_text(_rig_text(rate), encoding="utf-8")
    rig = load_rig(rig_path)
    st = targets(rig, speech.lip_track(utt))
    rec_path = tmp / f"rec_{rate:g}_{int(spin)}.npz"
    with sim_process(rig_path, tmp, record=rec_path) as port:
        out = VirtualSoundCard(utt.sample_rate)
        bus = DynamixelBus(rig.channels, port, rig.bus.baud, spin=spin)
        with bus:
            streamer = Streamer(bus, rig, st, out.clock, StreamConfig(rate=rate))
            log, cpu, wall = stream_timed(streamer, out, utt.audio, utt.duration)
        audio_start = out.start_monotonic
        out.close()
    rec = hw_sim.load(rec_path)
    jaw = rec.positions_of(rig.channels[0].id)
    # against the plan streamed: the line re-planned at the speed the bus can prove (as
    # the sync report does); how much of the slew limits that was is its own row
    plan = streamer.track
    poses = measure_offsets(plan.times, plan.values[:, 0], jaw[:, 0] - audio_start, jaw[:, 1],
                            rig.channels[0].max - rig.channels[0].min)
    streamed = int(np.isfinite(log.frame_audio).sum())
    return {"cpu_per_s": cpu / max(wall, 1e-9), "jitter": jitter_stats(log),
            "offset": offset_stats(poses), "dropped": log.frames_dropped,
            "streamed": streamed, "errors": log.errors, "reads": len(log.telemetry_t),
            "speed": log.speed}


def run(quick: bool) -> list[Row]:
    from lipmodel import speech

    seconds = 5.0 if quick else 60.0
    utt = speech.synthesize(_line(seconds))
    rows: list[Row] = []
    name = "stream"
    with tempfile.TemporaryDirectory(prefix="bench_stream-") as d:
        tmp = Path(d)
        for rate in (100.0, 200.0):
            ours = _stream_once(rate, False, utt, tmp)
            spin = _stream_once(rate, True, utt, tmp)
            tag = f"{rate:g} Hz, 8 servos, {utt.duration:.0f} s"
            rows.append(Row(name, f"CPU per streamed s ({tag})", 100 * ours["cpu_per_s"],
                            "% core", 100 * spin["cpu_per_s"], "SDK default timeout=0",
                            "<= 10"))
            rows.append(Row(name, f"position read-backs per s ({tag})",
                            ours["reads"] / utt.duration, "1/s", spin["reads"] / utt.duration,
                            "SDK default timeout=0"))
            rows.append(Row(name, f"loop jitter p99 ({tag})", ours["jitter"]["p99_ms"], "ms",
                            spin["jitter"]["p99_ms"], "SDK default timeout=0"))
            rows.append(Row(name, f"frames dropped ({tag})", ours["dropped"], "frames",
                            spin["dropped"], "SDK default timeout=0"))
            # (a goal every 2nd frame when the bus's read-backs take most of each frame)
            rows.append(Row(name, f"frames streamed per s ({tag})",
                            ours["streamed"] / utt.duration, "1/s",
                            spin["streamed"] / utt.duration, "SDK default timeout=0"))
            rows.append(Row(name, f"planned speed, of the slew limits ({tag})",
                            ours["speed"], "", spin["speed"], "SDK default timeout=0"))
            o = ours["offset"]
            rows.append(Row(name, f"offset |median| ({tag}, {o['count']} poses)",
                            abs(o["p50_ms"]) if o["count"] else float("nan"), "ms",
                            target="<= 5"))
            rows.append(Row(name, f"offset p99 |x| ({tag})",
                            o["p99_abs_ms"] if o["count"] else float("nan"), "ms",
                            target="<= 15"))
            for r in (ours, spin):
                if r["errors"]:
                    print(f"[bench] stream {rate:g} Hz errors: {r['errors'][:3]}",
                          file=sys.stderr)
    return rows
