"""`animatronic say` on the shipped DMX rigs, end to end: text → espeak-ng → rig → the DMX
backend → UDP on 127.0.0.1 → hw_sim's DMX receiver, whose servo decoders, recorder and
independent limit monitor (armed here from the rig, trusting nothing we send) judge what
arrived. Every socket is on 127.0.0.1; every run is one line long."""

from __future__ import annotations

import json
import re
import time

import numpy as np
import pytest

import hw_sim
from animatronic.cli import main
from calib import load_rig
from calib.rigfile import shipped_rig_path

from ..conftest import bilabial_closure_offsets, played_phonemes

TEXT = "Hello from animatronic. Bob bought a map of Bombay."
RIGS = ("dmx-sacn-mouth", "dmx-artnet-mouth")


def receiver(rig, **kw) -> hw_sim.DmxReceiver:
    """hw_sim's DMX node for ``rig``: one decoder output per channel (index = channel id),
    its servo starting at neutral, the monitor armed with the rig's limits and slew."""
    outputs = [hw_sim.DecoderSpec(universe=c.dmx.universe, address=c.dmx.address,
                                  bits=c.dmx.bits, lo=c.dmx.lo, hi=c.dmx.hi,
                                  speed=10000.0, on_loss="release", start=c.neutral)
               for c in sorted(rig.channels, key=lambda c: c.id)]
    rx = hw_sim.DmxReceiver(rig.bus.kind, outputs, port=0, **kw)
    for c in rig.channels:
        rx.monitor.set_limits(c.id, c.min, c.max, max_velocity_per_s=c.max_velocity)
    return rx


@pytest.fixture(scope="module", params=RIGS)
def spoken(request, tmp_path_factory):
    """One line said on a shipped DMX rig into an external receiver (``--port``)."""
    name = request.param
    rig = load_rig(name)
    d = tmp_path_factory.mktemp(name)
    with receiver(rig) as rx:
        code = main(["say", TEXT, "--rig", name, "--port", f"127.0.0.1:{rx.port}",
                     "--audio", "none", "--report", str(d / "run.json")])
        done = time.monotonic()
        time.sleep(0.2)  # the bus is closed: nothing more may arrive
        stats = rx.refresh(rig.channels[0].dmx.universe)
        # Art-Net has no stream termination: the decoders see loss after their timeout
        rx.poll(done + 2.0)
    return {"name": name, "rig": rig, "rx": rx, "code": code, "stats": stats, "done": done,
            "report": json.loads((d / "run.json").read_text())}


def test_every_channel_inside_its_limits_and_slew(spoken):
    rx, rig = spoken["rx"], spoken["rig"]
    assert spoken["code"] == 0, spoken["report"]["errors"]
    assert rx.monitor.violations == [], rx.monitor.violations[:3]
    assert rx.monitor.checked >= 3 * 150  # every channel, every packet of the line
    assert rx.dropped == {} and rx.errors == []
    for c in rig.channels:
        g = rx.recorder.goals_of(c.id)[:, 1]
        assert c.min <= g.min() and g.max() <= c.max, c.name
        assert np.ptp(g) > 20, f"{c.name} never moved"


def test_16_bit_values_round_trip_exactly(spoken):
    """What the decoder took from the coarse and fine slots is exactly the value sent: the
    recorded slots give the raw value, and the goal is the range at that raw value."""
    rx, rig = spoken["rx"], spoken["rig"]
    frames, ft = rx.recorder.frames, rx.recorder.frame_times
    assert frames.shape[0] > 100
    for c in rig.channels:
        o = c.dmx
        raw = rx.recorder.raw_of(c.id)[:, 1].astype(int)
        goals = rx.recorder.goals_of(c.id)[:, 1]
        sel = ft[:, 1] == o.universe
        if o.bits == 16:
            slots = frames[sel][:, o.address - 1].astype(int) * 256 + frames[sel][:, o.address]
            assert np.any(raw % 256 != 0), f"{c.name}: the fine slot never carried anything"
        else:
            slots = frames[sel][:, o.address - 1].astype(int)
        np.testing.assert_array_equal(raw, slots)
        np.testing.assert_array_equal(goals, o.lo + (o.hi - o.lo) * (raw / o.full_scale))
    bits = {c.dmx.bits for c in rig.channels}
    assert 16 in bits


def test_refresh_rate_held_and_keep_alive_to_the_end(spoken):
    """44 packets a second on the universe while the line plays (the rig's refresh_hz),
    never a gap a receiver would call loss, and the stream closed at the end."""
    st, rx, rig = spoken["stats"], spoken["rx"], spoken["rig"]
    assert 0.9 * 44 <= st.rate_hz <= 44 * 1.05, st
    assert st.max_interval_s < 0.1, st
    assert rx.recorder.packets[:, 0].max() < spoken["done"]
    ends = 3 if rig.bus.kind == "sacn" else 0  # E1.31 stream termination, three packets
    assert st.packets == st.applied + ends
    assert len(rx.recorder.packets_with("terminated")) == ends
    # the decoders lost DMX only at the end, after the mouth was back at neutral
    tq = rx.recorder.torque
    for c in rig.channels:
        ev = tq[tq[:, 1] == c.id]
        assert list(ev[:, 2]) == [1, 0], f"{c.name}: pulses {ev}"
        last = rx.recorder.goals_of(c.id)[-1]
        assert abs(last[1] - c.neutral) <= 4.0 and last[0] < ev[-1, 0]  # (one 8-bit step)


def test_jaw_closes_at_every_bilabial_at_its_audio_time(spoken):
    """The physical jaw (the decoder's servo, 1 kHz) closes in the middle of each bilabial
    of the speech itself (espeak-ng's phoneme times for the audio played)."""
    rx, r = spoken["rx"], spoken["report"]
    jaw = rx.recorder.positions_of(spoken["rig"].channel("jaw").id)
    offs = bilabial_closure_offsets(jaw[:, 0] - r["audio"]["start_monotonic"], jaw[:, 1],
                                    played_phonemes(r, TEXT))
    print(spoken["name"], "closure offsets ms", np.round(offs, 1))
    assert offs.size >= 6
    # DMX frames every 22.7 ms and the decoder's own 20 ms pulse frame: the median in step
    # within ±15 ms, every closure within ±35 ms
    assert abs(np.median(offs)) <= 15.0, offs
    assert np.abs(offs).max() <= 35.0, offs


def test_sync_report_is_open_loop(spoken):
    r = spoken["report"]
    assert r["end"] == {"reason": "end of line", "neutral_reached": True,
                        "torque_released": True}
    tel = r["telemetry"]
    assert (tel["reads"], tel["misses"], tel["open_loop"]) == (0, 0, True)
    assert r["offset"]["measured_from"] == "open loop: nothing is read back"
    assert r["offset"]["count"] == 0 and r["offset"]["p50_ms"] is None
    assert r["frames"]["rate_hz"] == 44 and r["frames"]["dropped"] <= 2
    assert r["frames"]["streamed"] >= 0.9 * r["audio"]["duration_s"] * 44
    assert set(r["clamps"]) == set(spoken["rig"].names) and r["errors"] == []


@pytest.mark.parametrize("name", RIGS)
def test_shipped_rig_runs_on_its_builtin_receiver(name, tmp_path, capsys):
    code = main(["say", "Bob bought a map.", "--rig", name, "--audio", "none",
                 "--report", str(tmp_path / "r.json")])
    assert code == 0
    r = json.loads((tmp_path / "r.json").read_text())
    assert r["offset"]["measured_from"].startswith("hw_sim") and r["offset"]["count"] >= 1
    assert abs(r["offset"]["p50_ms"]) <= 25, r["offset"]
    assert "frames at 44 Hz" in capsys.readouterr().out


def test_sim_command_prints_a_udp_port(capsys):
    assert main(["sim", "--rig", "dmx-artnet-mouth", "--seconds", "0.2"]) == 0
    assert re.match(r"PORT 127\.0\.0\.1:\d+\n", capsys.readouterr().out)


BAD = [
    ("universe out of range", ("universe = 1", "universe = 0"), "universe: expected a sACN "
     "universe 1 … 63999, got 0"),
    ("address out of range", ("address = 3", "address = 513"), "address: expected a slot "
     "1 … 512, got 513"),
    ("16-bit past slot 512", ("address = 1 ", "address = 512 "), "a 16-bit channel takes "
     "slots N and N+1"),
    ("overlapping slots", ("address = 4", "address = 3"), "overlap channels[1] (corner_l"),
]


@pytest.mark.parametrize("desc, edit, message", BAD, ids=[b[0] for b in BAD])
def test_bad_rig_is_one_line_exit_2_and_nothing_moves(tmp_path, capsys, desc, edit, message):
    rig = load_rig("dmx-sacn-mouth")
    with receiver(rig) as rx:
        text = shipped_rig_path("dmx-sacn-mouth").read_text(encoding="utf-8")
        text = text.replace('port = "sim"  ', f"port = {rx.port}  ")
        bad = text.replace(*edit, 1)
        assert bad != text
        path = tmp_path / "bad.toml"
        path.write_text(bad, encoding="utf-8")
        code = main(["say", "Bob.", "--rig", str(path), "--audio", "none"])
        err = capsys.readouterr().err
        assert code == 2
        assert err.count("\n") == 1 and str(path) in err and message in err, err
        assert "Traceback" not in err
        assert rx.recorder.packets.shape[0] == 0  # nothing reached the receiver


@pytest.mark.parametrize("args, message", [
    (["--port", "10.0.0.300:5568"], "expected HOST:PORT of a DMX receiver"),
    (["--port", "239.255.0.1:5568"], "expected a unicast IPv4 address"),
    (["--rate", "100"], "100 Hz is more than the bus carries: a DMX universe is refreshed "
                        "at most 44 times a second"),
])
def test_bad_options_are_one_line_exit_2(capsys, args, message):
    code = main(["say", "Bob.", "--rig", "dmx-sacn-mouth", "--audio", "none", *args])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and message in err, err
