"""Shows of several figures: a dialog of two figures on two shipped rigs (sim-dynamixel on
hw_sim's Dynamixel bus, maestro-skull on hw_sim's Maestro), recorded once and replayed
through the real dynamixel-sdk and pyserial. Judged on hw_sim's own recordings."""

from __future__ import annotations

import json
import re
import tomllib

import numpy as np
import pytest

import hw_sim
from animatronic.cli import main
from animatronic.show.dialog import load_dialog, speak_dialog
from animatronic.show.figures import load_figures
from animatronic.show.idle import breathing, figure_targets
from calib import load_rig
from calib.rigfile import shipped_rig_path

from ..conftest import SIM_LEAD_MS, bilabial_closure_offsets

#: hw_sim's Maestro: a goal is reached about 12 ms later (tests/animatronic/backends).
SKULL_LEAD_MS = 12

DIALOG = """\
# two figures talk
[figures.bob]
rig = "bob.toml"
voice = "en-us"

[figures.skull]
rig = "skull.toml"
voice = "en-gb-x-rp"

[[lines]]
figure = "bob"
text = "Bob bought a map of Bombay."
pause = 0.5

[[lines]]
figure = "skull"
text = "Maybe my mummy made apple pie."

[[lines]]
figure = "bob"
text = "Pam may buy a pumpkin."
overlap = 0.2
"""


def write_rigs(d, *, idle: str = "") -> None:
    """The two shipped rigs with their leads matched to hw_sim (as the e2e tests do)."""
    bob = shipped_rig_path("sim-dynamixel").read_text(encoding="utf-8")
    (d / "bob.toml").write_text(re.sub(r"latency_ms = \d+", f"latency_ms = {SIM_LEAD_MS}",
                                       bob) + idle, encoding="utf-8")
    skull = shipped_rig_path("maestro-skull").read_text(encoding="utf-8")
    (d / "skull.toml").write_text(re.sub(r"latency_ms = \d+",
                                         f"latency_ms = {SKULL_LEAD_MS}", skull),
                                  encoding="utf-8")


@pytest.fixture(scope="module")
def dialog(tmp_path_factory):
    d = tmp_path_factory.mktemp("dialog")
    write_rigs(d)
    (d / "dialog.toml").write_text(DIALOG, encoding="utf-8")
    out = d / "show"
    assert main(["record", "--script", str(d / "dialog.toml"), "-o", str(out)]) == 0
    return d, out


def maestro_for(rig):
    """hw_sim's Maestro for ``rig``, its monitor armed (wire units are quarter-µs)."""
    m = hw_sim.MaestroController(channels=6, device=rig.bus.device)
    m.__enter__()
    for c in rig.channels:
        m.monitor.set_limits(c.id, 4 * c.min, 4 * c.max, 4 * c.max_velocity)
    return m


def wire(sim, rig, scale: float = 1.0) -> np.ndarray:
    """Goals that crossed the wire, (N, C) in rig channel order, consecutive repeats kept
    — but for the final neutral, sent once: it is sent again until the servos are read
    there, which takes as many reads as the servos need."""
    cols = [sim.recorder.goals_of(c.id)[:, 1] / scale for c in rig.channels]
    n = min(c.size for c in cols)
    w = np.column_stack([c[:n] for c in cols])
    end = n
    while end > 1 and np.array_equal(w[end - 2], w[-1]):
        end -= 1
    return w[:end]


@pytest.fixture(scope="module")
def replays(dialog, simulate):
    """The dialog played twice, each time on fresh simulators for both figures."""
    d, show = dialog
    bob, skull = load_rig(d / "bob.toml"), load_rig(d / "skull.toml")
    out = []
    for k in range(2):
        m = maestro_for(skull)
        try:
            with simulate(bob) as dx:
                rep = d / f"run{k}.json"
                code = main(["play", str(show), "--port", f"bob={dx.port}",
                             "--port", f"skull={m.port}", "--audio", "none",
                             "--report", str(rep)])
                out.append({
                    "code": code, "report": json.loads(rep.read_text()),
                    "bob": wire(dx, bob), "skull": wire(m, skull, 4.0),
                    "bob_jaw": dx.recorder.positions_of(bob.channels[0].id),
                    "skull_jaw": m.recorder.positions_of(skull.channels[0].id),
                    "monitors": (dx.monitor.count, m.monitor.violations),
                    "bob_torque": dx.recorder.torque})
        finally:
            m.__exit__(None, None, None)
    return {"runs": out, "bob": bob, "skull": skull, "show": load_figures(show)}


def test_manifest_lists_figures_rigs_files_and_lines(dialog):
    d, show = dialog
    doc = tomllib.loads((show / "show.toml").read_text())
    assert doc["format"] == "animatronic-show" and doc["version"] == 2
    names = [f["name"] for f in doc["figures"]]
    assert names == ["bob", "skull"]
    for f, rig_file in zip(doc["figures"], ("bob.toml", "skull.toml"), strict=True):
        rig = load_rig(d / rig_file)
        assert f["rig"]["name"] == rig.name and f["rig"]["hash"] == rig.hash
        assert f["rig"]["source"] == str((d / rig_file).resolve())
        assert f["rig"]["channels"] == list(rig.names)
        for entry in f["files"].values():
            p = show / entry["name"]
            assert p.stat().st_size == entry["bytes"] and len(entry["sha256"]) == 64
    assert doc["files"]["audio"]["name"] == "audio.wav"
    assert [ln["figure"] for ln in doc["lines"]] == ["bob", "skull", "bob"]
    first, second, third = doc["lines"]
    assert second["start_s"] == pytest.approx(first["end_s"] + 0.5, abs=1e-3)  # the pause
    assert third["start_s"] == pytest.approx(second["end_s"] - 0.2, abs=1e-3)  # the overlap
    loaded = load_figures(show)
    # the mix is the sum of the stems (no line was loud enough to need scaling)
    assert np.allclose(loaded.audio, sum(f.stem for f in loaded.figures), atol=1e-3)


def test_two_replays_put_identical_goals_on_both_buses(replays):
    a, b = replays["runs"]
    assert a["code"] == b["code"] == 0
    for name in ("bob", "skull"):
        assert a[name].shape[0] > 300, name
        assert np.ptp(a[name][:, 0]) > 100, name  # the jaw really moved
        # the show's own goals identical, frame for frame; the ramp to neutral after it
        # is clamped by the time each step really took, so a late frame on a busy host
        # may add a step there — it ends at neutral either way
        ramp = round(replays[name].safety.neutral_ramp_s * 100) + 10  # (100 Hz) frames
        n = min(a[name].shape[0], b[name].shape[0])
        assert abs(a[name].shape[0] - b[name].shape[0]) <= 3, name
        assert np.array_equal(a[name][:n - ramp], b[name][:n - ramp]), name
        for w in (a[name], b[name]):  # (the Maestro's pulses off, 0, come after)
            live = w[np.all(w > 0, axis=1)]
            assert np.allclose(live[-1], replays[name].neutral, atol=1.0), name
    for r in (a, b):
        assert r["monitors"][0] == 0 and r["monitors"][1] == []
        loop = r["report"]["loops"][0]
        assert set(loop) == {"bob", "skull"}
        # one clock: both figures' reports name the same audio start
        assert loop["bob"]["audio"]["start_monotonic"] == \
            loop["skull"]["audio"]["start_monotonic"]
        assert all(x["end"]["torque_released"] for x in loop.values())


def _on_show_time(run, name):
    """The figure's physical jaw (hw_sim, 1 kHz) on show time: (t, x) in servo units."""
    lp = run["report"]["loops"][0][name]
    t0 = lp["audio"]["start_monotonic"] + lp["show"]["lead_in_s"]
    jaw = run[f"{name}_jaw"]
    scale = 4.0 if name == "skull" else 1.0
    live = jaw[jaw[:, 1] > 0]
    return live[:, 0] - t0, live[:, 1] / scale


@pytest.mark.parametrize("name", ["bob", "skull"])
def test_each_jaw_closes_on_its_own_bilabials_at_their_audio_times(replays, name):
    fig = replays["show"].figure(name)
    t, x = _on_show_time(replays["runs"][0], name)
    offs = bilabial_closure_offsets(t, x, fig.track.phonemes)
    assert offs.size >= 5, offs
    assert abs(np.median(offs)) <= 20, offs
    assert np.all(np.abs(offs) <= 45), offs


@pytest.mark.parametrize("name, other", [("bob", "skull"), ("skull", "bob")])
def test_each_mouth_rests_while_the_other_speaks(replays, name, other):
    show = replays["show"]
    rig = replays[name]
    mine = show.figure(name).spans
    t, x = _on_show_time(replays["runs"][0], name)
    near_mine = np.zeros(t.size, bool)
    for a, b in mine:  # coarticulation and the planner begin a move a little early
        near_mine |= (t > a - 0.3) & (t < b + 0.3)
    theirs = np.zeros(t.size, bool)
    for a, b in show.figure(other).spans:
        theirs |= (t >= a) & (t <= b)
    resting = theirs & ~near_mine
    assert resting.sum() > 300, resting.sum()  # at least 0.3 s of the other's speech
    jaw = rig.channels[0]
    assert np.all(np.abs(x[resting] - jaw.neutral) <= 2.0), np.abs(x[resting] - jaw.neutral).max()
    speaking = np.zeros(t.size, bool)
    for a, b in mine:
        speaking |= (t >= a) & (t <= b)
    assert np.ptp(x[speaking]) > 60  # and it does move on its own lines


def test_stored_targets_rest_at_neutral_between_a_figures_lines(replays):
    show = replays["show"]
    for name in ("bob", "skull"):
        fig, rig = show.figure(name), replays[name]
        t = fig.servo.times
        busy = np.zeros(t.size, bool)
        for a, b in fig.spans:
            busy |= (t > a - 0.3) & (t < b + 0.3)
        assert np.allclose(fig.servo.values[~busy], rig.neutral, atol=1.0), name


# -- the idle option of a rig: breathing ---------------------------------------------------
def test_breathing_is_slow_small_and_only_between_own_lines(tmp_path):
    write_rigs(tmp_path, idle='\n[idle]\nmode = "breathe"\namount = 0.06\nperiod_s = 2.5\n')
    (tmp_path / "dialog.toml").write_text(DIALOG.replace(
        'text = "Maybe my mummy made apple pie."',
        'text = "Maybe my mummy made apple pie, and a pot of peppermint tea for the party, '
        'and a plum pudding, and a bowl of popcorn for the puppets."')
        .replace("overlap = 0.2", "pause = 0.3"), encoding="utf-8")
    d = load_dialog(tmp_path / "dialog.toml")
    rendered = speak_dialog(d)
    take = next(t for t in rendered.takes if t.figure.name == "bob")
    rig = take.figure.rig
    assert rig.idle.mode == "breathe"
    breathing_servo = figure_targets(rig, take.track, take.spans)
    resting_rig = load_rig("sim-dynamixel")
    resting = figure_targets(resting_rig, take.track, take.spans)
    t = breathing_servo.times
    jaw = breathing_servo.values[:, 0]
    far = np.ones(t.size, bool)
    near = np.zeros(t.size, bool)
    for a, b in take.spans:
        far &= (t < a - 1.5) | (t > b + 1.5)
        near |= (t > a - 0.25) & (t < b + 0.25)
    assert far.sum() > 100
    # while the other speaks the jaw breathes: a slight opening, up and back
    lift = jaw[far] - rig.channels[0].neutral
    assert lift.min() >= -0.5 and 8 < lift.max() < 0.1 * (rig.channels[0].max
                                                          - rig.channels[0].min)
    # slow: within the slew limits with a wide margin, and planned like any motion
    v = np.abs(np.diff(jaw)) * breathing_servo.rate
    assert v[np.repeat(far, 1)[1:]].max() < 0.05 * rig.channels[0].max_velocity
    assert np.all(np.abs(np.diff(breathing_servo.values, axis=0)) * breathing_servo.rate
                  <= rig.max_velocity + 1e-6)
    # and on its own lines the mouth does what a resting rig's does
    assert np.abs(breathing_servo.values[near] - resting.values[near]).max() <= 1.0
    # the envelope itself: zero on and near the spans
    b = breathing(t, take.spans, 0.06, 2.5)
    assert np.all(b[near] == 0) and b.max() == pytest.approx(0.06, rel=0.05)


# -- bad input: one line naming file, line and field; exit 2; nothing written or moved -----
BAD = [
    (DIALOG.replace('figure = "skull"\ntext', 'figure = "al"\ntext'),
     r"dialog\.toml:16: lines\[1\]\.figure: unknown figure 'al'; expected one of: bob, skull"),
    (DIALOG.replace('overlap = 0.2', 'overlap = 0.2\n\n[[lines]]\nfigure = "bob"\n'
                    'text = "And more."\noverlap = 0.3'),
     r"dialog\.toml:27: lines\[3\]\.overlap: bob would say this line .* while saying "
     r"lines\[2\]"),
    (DIALOG.replace('overlap = 0.2', 'at = 0.5'),
     r"dialog\.toml:22: lines\[2\]\.at: bob would say this line .* lines\[0\]"),
    (DIALOG.replace('rig = "skull.toml"', 'rig = "nope.toml"'),
     r"dialog\.toml:7: figures\.skull\.rig: .*nope\.toml: no such rig file"),
    (DIALOG.replace('voice = "en-gb-x-rp"', 'voice = "xx-nope"'),
     r"dialog\.toml:8: figures\.skull\.voice: unknown espeak-ng voice 'xx-nope'"),
    (DIALOG.replace("pause = 0.5", "pause = -1"),
     r"dialog\.toml:13: lines\[0\]\.pause: expected seconds"),
    (DIALOG.replace('[figures.bob]\nrig = "bob.toml"\nvoice = "en-us"',
                    '[figures.bob]\nrig = "bob.toml"\nexpression = { grin = 0.5 }'),
     r"dialog\.toml:4: figures\.bob\.expression\.grin: unknown expression 'grin'"),
]


@pytest.mark.parametrize("script, pattern", BAD)
def test_bad_dialog_is_one_line_and_writes_nothing(tmp_path, capsys, script, pattern):
    write_rigs(tmp_path)
    (tmp_path / "dialog.toml").write_text(script, encoding="utf-8")
    out = tmp_path / "show"
    assert main(["record", "--script", str(tmp_path / "dialog.toml"), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert re.search(pattern, err), err
    assert not out.exists() and not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_record_refuses_a_rig_for_a_show_of_figures(dialog, tmp_path, capsys):
    d, _ = dialog
    assert main(["record", "--script", str(d / "dialog.toml"), "-o", str(tmp_path / "x"),
                 "--rig", "sim-dynamixel"]) == 2
    assert "--rig: a show script with figures" in capsys.readouterr().err


@pytest.mark.parametrize("extra, pattern", [
    (["--figure", "al"], r"--figure: no figure 'al' in this show; it has: bob, skull"),
    (["--port", "/dev/null"], r"--port: expected FIGURE=VALUE"),
    (["--rig", "al=sim-dynamixel"], r"--rig: no figure 'al' is played"),
])
def test_bad_play_of_figures_moves_nothing(dialog, replays, simulate, capsys, extra,
                                           pattern):
    _, show = dialog
    skull = replays["skull"]
    m = maestro_for(skull)
    try:
        with simulate(replays["bob"]) as dx:
            ports = ["--port", f"bob={dx.port}", "--port", f"skull={m.port}"]
            if extra[0] == "--port":
                ports = []
            code = main(["play", str(show), *ports, *extra, "--audio", "none"])
            assert dx.recorder.goals.shape[0] == 0 and m.recorder.goals.shape[0] == 0
    finally:
        m.__exit__(None, None, None)
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1, err
    assert re.search(pattern, err), err


@pytest.mark.parametrize("victim, pattern", [
    ("skull.servo.npz", r"skull\.servo\.npz: changed since it was recorded"),
    ("bob.wav", r"bob\.wav: truncated: \d+ of \d+ bytes"),
])
def test_a_changed_figure_file_is_refused_before_anything_moves(dialog, replays, simulate,
                                                                 tmp_path, capsys, victim,
                                                                 pattern):
    import shutil

    _, show = dialog
    copy = tmp_path / "copy"
    shutil.copytree(show, copy)
    data = bytearray((copy / victim).read_bytes())
    if victim.endswith(".wav"):
        data = data[: len(data) // 2]
    else:
        data[-30] ^= 0xFF
    (copy / victim).write_bytes(bytes(data))
    m = maestro_for(replays["skull"])
    try:
        with simulate(replays["bob"]) as dx:
            code = main(["play", str(copy), "--port", f"bob={dx.port}", "--port",
                         f"skull={m.port}", "--audio", "none"])
            assert dx.recorder.goals.shape[0] == 0 and m.recorder.goals.shape[0] == 0
    finally:
        m.__exit__(None, None, None)
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and re.search(pattern, err), err


def test_play_one_figure_drives_only_its_bus(dialog, replays, simulate, tmp_path):
    _, show = dialog
    with simulate(replays["bob"]) as dx:
        assert main(["play", str(show), "--figure", "bob", "--port", f"bob={dx.port}",
                     "--audio", "none", "--report", str(tmp_path / "r.json")]) == 0
        one = wire(dx, replays["bob"])
    # the same goals as when both figures played
    assert np.array_equal(one, replays["runs"][0]["bob"])
    r = json.loads((tmp_path / "r.json").read_text())
    assert r["figures"] == ["bob"] and list(r["loops"][0]) == ["bob"]


# -- say / live as a figure of a show script -----------------------------------------------
def test_say_as_a_figure_uses_its_rig_and_voice(dialog, replays, tmp_path):
    d, _ = dialog
    skull = replays["skull"]
    m = maestro_for(skull)
    try:
        assert main(["say", "Bob bought a map.", "--show", str(d / "dialog.toml"),
                     "--figure", "skull", "--port", m.port, "--audio", "none",
                     "--report", str(tmp_path / "r.json")]) == 0
        assert {int(i) for i in m.recorder.goals[:, 1]} == {0, 1, 2}  # the skull's servos
    finally:
        m.__exit__(None, None, None)
    r = json.loads((tmp_path / "r.json").read_text())
    assert r["rig"]["name"] == "maestro-skull" and r["rig"]["hash"] == skull.hash


def test_live_as_a_figure_speaks_on_its_rig_with_its_expression(tmp_path):
    """`live --show --figure`: the figure's rig (here the shipped maestro-skull on its
    built-in simulator), voice and held expression."""
    import subprocess
    import sys

    (tmp_path / "dialog.toml").write_text(
        '[figures.skull]\nrig = "maestro-skull"\nvoice = "en-gb-x-rp"\n'
        'expression = { smile = 0.5 }\n[[lines]]\nfigure = "skull"\ntext = "Hi."\n',
        encoding="utf-8")
    p = subprocess.run([sys.executable, "-m", "animatronic", "live", "--show",
                        str(tmp_path / "dialog.toml"), "--figure", "skull", "--audio",
                        "none", "--json"], input=b"Maybe a map.\n", capture_output=True,
                       timeout=90)
    assert p.returncode == 0, p.stderr
    events = [json.loads(x) for x in p.stdout.decode().splitlines()]
    assert events[0]["event"] == "ready" and events[0]["rig"] == "maestro-skull"
    ex = [e for e in events if e["event"] == "expression"]
    assert ex and ex[0]["name"] == "smile" and ex[0]["amount"] == 0.5
    assert [e["text"] for e in events if e["event"] == "said"] == ["Maybe a map."]


@pytest.mark.parametrize("args, pattern", [
    (["say", "Hi.", "--figure", "al"], r"--figure: unknown figure 'al'; the show script has: "
                                       r"bob, skull"),
    (["say", "Hi.", "--figure", "bob", "--rig", "maestro-skull"],
     r"--rig: --figure bob takes its rig from the show script"),
    (["live", "--no-stdin", "--listen", "0", "--figure", "al"], r"unknown figure 'al'"),
])
def test_bad_figure_for_say_and_live(dialog, capsys, args, pattern):
    d, _ = dialog
    assert main([*args, "--show", str(d / "dialog.toml"), "--audio", "none"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and re.search(pattern, err), err
