"""Shows and timecode: ``play --timecode-in`` chases ArtTimeCode / OSC ``/tc`` (start,
locate, freewheel over a dropout, drift correction), ``--timecode-out`` sends the show's
position, and two ``play`` processes — one sending, one chasing — line up within a frame.
Every socket is on 127.0.0.1; every loop and wait is bounded."""

from __future__ import annotations

import json
import math
import re
import select
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import hw_sim
from animatronic.cli import main
from animatronic.show import load_show
from animatronic.show.figures import as_figures
from animatronic.show.stage import align_at_rest, play_stage
from animatronic.show.timecode import Endpoint, TimecodeIn
from animatronic.timecode import ArtTimeCodeReceiver, ArtTimeCodeSender, Timecode, osc, rate
from calib import load_rig

FPS = 25
FRAME_S = 1.0 / FPS
LONG_TEXT = ("Bob bought a map of Bombay. My mother made maple muffins. Please pass me the "
             "map. A bamboo boat bobbed by the pier. Pam may buy a pumpkin pie. Every "
             "morning we meet at the market. The puppet opened its mouth and spoke.")


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def long_show(tmp_path_factory, sim_rig_path):
    d = tmp_path_factory.mktemp("tc") / "long"
    assert main(["record", LONG_TEXT, "-o", str(d), "--rig", str(sim_rig_path)]) == 0
    show = load_show(d)
    assert show.duration > 11.5  # room for a locate to 10 s and a second after it
    return d


@pytest.fixture(scope="module")
def short_show(tmp_path_factory, sim_rig_path):
    d = tmp_path_factory.mktemp("tc") / "short"
    assert main(["record", "Bob bought a map of Bombay. Pam may buy a pumpkin pie.", "-o",
                 str(d), "--rig", str(sim_rig_path)]) == 0
    return d


@pytest.fixture(scope="module")
def tiny_show(tmp_path_factory, sim_rig_path):
    """1.5 s: enough for what a timecode in or out must show (30 arrivals, every frame)."""
    d = tmp_path_factory.mktemp("tc") / "tiny"
    assert main(["record", "Bob bought a map of Bombay.", "-o", str(d), "--rig",
                 str(sim_rig_path)]) == 0
    return d


# -- the chase, in process: one run with a dropout, a 40 ms drift and a locate ---------------
#: (first frame k, last frame k (excl.), timecode seconds at k = 0's send time): frames are
#: sent at t0 + k/25. 200 ms without packets after k = 25; from k = 55 the source is one
#: frame (40 ms) ahead; from k = 105 it is at 00:00:10:00 and on.
PHASES = [(0, 25, 1.0), (30, 55, 1.0), (55, 105, 1.0 + FRAME_S),
          (105, 130, 10.0 - 105 * FRAME_S)]


def source_at(t: np.ndarray, t0: float) -> np.ndarray:
    """Where the source's timecode is at monotonic ``t`` (seconds of timecode)."""
    k = (np.asarray(t) - t0) * FPS
    base = np.select([k < 55, k < 105], [PHASES[0][2], PHASES[2][2]], PHASES[3][2])
    return base + (np.asarray(t) - t0)


@pytest.fixture(scope="module")
def chased(long_show, sim_rig_path):
    show = as_figures(load_show(long_show))
    rig = load_rig(sim_rig_path)
    name = show.names[0]
    tin = TimecodeIn(Endpoint("artnet", "127.0.0.1", 0), rate(FPS), lost_after_s=1.0)
    samples: list[tuple[float, float | None]] = []
    sent: list[float] = []
    done = threading.Event()

    def sample() -> None:  # the chased position, every 5 ms (bounded)
        for _ in range(4000):
            if done.wait(0.005):
                return
            t = time.monotonic()
            samples.append((t, tin.position(t)))

    def send() -> None:
        with ArtTimeCodeSender("127.0.0.1", tin.address[1]) as tx:
            t0 = time.monotonic() + 0.2
            for a, b, base in PHASES:
                for k in range(a, b):
                    delay = t0 + k * FRAME_S - time.monotonic()
                    if delay > 0:
                        time.sleep(delay)
                    sent.append(tx.send(Timecode.from_seconds(base + k * FRAME_S + 1e-6,
                                                              FPS)))
            sent.insert(0, t0)

    threads = [threading.Thread(target=sample, daemon=True),
               threading.Thread(target=send, daemon=True)]
    try:
        with hw_sim.DynamixelBus([c.id for c in rig.channels],
                                 models={c.id: c.model for c in rig.channels},
                                 positions={c.id: c.neutral for c in rig.channels},
                                 baud=rig.bus.baud) as sim:
            for c in rig.channels:
                sim.monitor.set_limits(c.id, c.min, c.max, c.max_velocity)
            for th in threads:
                th.start()
            res = play_stage(show, {name: rig}, ports={name: sim.port}, audio="none",
                             timecode_in=tin, timecode_wait=5.0, say=lambda _line: None)
            done.set()
            for th in threads:
                th.join(timeout=10)
            violations = sim.monitor.count
            goals = sim.recorder.goals_of(rig.channels[0].id)
    finally:
        done.set()
        tin.close()
    t = np.array([s[0] for s in samples])
    pos = np.array([np.nan if s[1] is None else s[1] for s in samples])
    keep = np.isfinite(pos)
    log = res.runs[0].lines[name].log
    tracks, _, lead = align_at_rest([show.figures[0].servo], [rig], show.audio,
                                    show.sample_rate)
    return {"res": res, "t": t[keep], "pos": pos[keep] - tin.lead_s, "t0": sent[0],
            "log": log, "lead": lead, "ahead": tracks[0].shifted(rig.latency_s),
            "violations": violations, "goals": goals, "rig": rig,
            "events": res.timecode["in"]["events"]}


def _window(c, k0: float, k1: float) -> np.ndarray:
    """Samples between source frames ``k0`` and ``k1`` (times from the first send)."""
    return (c["t"] >= c["t0"] + k0 * FRAME_S) & (c["t"] < c["t0"] + k1 * FRAME_S)


def test_chased_show_ends_cleanly_within_every_limit(chased):
    assert chased["res"].code == 0
    assert chased["log"].end_reason == "end of line"
    assert chased["violations"] == 0  # no goal beyond a limit or the slew limit, ever
    kinds = [e["kind"] for e in chased["events"]]
    assert kinds[0] == "start" and kinds.count("locate") == 1, chased["events"]


def test_start_follows_the_timecode(chased):
    sel = _window(chased, 3, 25)
    err = source_at(chased["t"][sel], chased["t0"]) - chased["pos"][sel]
    assert sel.sum() > 50 and np.abs(err).max() <= FRAME_S, np.abs(err).max()
    assert np.median(np.abs(err)) <= 0.005


def test_a_200_ms_dropout_freewheels_without_a_jump(chased):
    gap = _window(chased, 24, 35)  # the gap (frames 25-29) and just after it
    err = source_at(chased["t"][gap], chased["t0"]) - chased["pos"][gap]
    assert np.abs(err).max() <= 0.005, np.abs(err).max()
    dp = np.diff(chased["pos"][gap]) / np.diff(chased["t"][gap])
    assert np.all(np.abs(dp - 1.0) <= 0.06), (dp.min(), dp.max())  # ran on at 1x
    t_gap = (chased["t0"] + 24 * FRAME_S, chased["t0"] + 35 * FRAME_S)
    assert not [e for e in chased["events"] if t_gap[0] <= e["t"] <= t_gap[1]]
    # and the streamer went on frame by frame through the gap (a late wake-up of a busy
    # host may skip a frame or two; a jump would be a locate's 100 ms or more)
    log = chased["log"]
    ft, fa = np.array(log.frame_t), np.array(log.frame_audio)
    sel = (ft >= t_gap[0]) & (ft <= t_gap[1])
    steps = np.diff(fa[sel])
    assert sel.sum() >= 35 and np.median(steps) == pytest.approx(0.01, abs=5e-4)
    assert np.all((steps > 0) & (steps <= 0.035)), steps


def test_a_40_ms_drift_is_corrected_smoothly(chased):
    c = chased
    err = source_at(c["t"], c["t0"]) - c["pos"]
    early = _window(c, 56, 58)
    late = _window(c, 100, 105)
    assert np.median(err[early]) > 0.025  # the source stepped 40 ms ahead ...
    assert np.abs(err[late]).max() <= 0.006, np.abs(err[late]).max()  # ... caught up
    drift = _window(c, 55, 105)
    t, p = c["t"][drift], c["pos"][drift]
    slope = (p[10:] - p[:-10]) / (t[10:] - t[:-10])
    assert 1.0 < slope.max() <= 1.06 and slope.min() >= 0.98, (slope.min(), slope.max())
    t_drift = (c["t0"] + 55 * FRAME_S, c["t0"] + 105 * FRAME_S)
    assert not [e for e in c["events"] if t_drift[0] <= e["t"] < t_drift[1]]  # no locate
    # error decays without overshooting the other way by more than a few ms
    assert err[drift].min() >= -0.005


def test_locate_to_ten_seconds_is_there_within_a_frame(chased):
    c = chased
    loc = next(e for e in c["events"] if e["kind"] == "locate")
    assert loc["position"] == pytest.approx(10.0, abs=1e-9)
    after = _window(c, 106, 130)
    err = source_at(c["t"][after], c["t0"]) - c["pos"][after]
    assert after.sum() > 50 and np.abs(err).max() <= FRAME_S, np.abs(err).max()
    # the streamer: frames on the show's own grid at the chased position, reached by a
    # slew-limited move (the monitor saw no step beyond the slew limit), then on frame
    log = c["log"]
    ft, fa = np.array(log.frame_t), np.array(log.frame_audio)
    goals = np.vstack(log.frame_goals)
    t_loc = c["t0"] + 105 * FRAME_S
    sel = np.flatnonzero((ft > t_loc + 0.4) & (ft < c["t0"] + 129 * FRAME_S)
                         & np.isfinite(fa))
    assert sel.size > 30
    show_t = fa[sel] - c["lead"]
    assert np.abs(show_t - source_at(ft[sel], c["t0"])).max() <= FRAME_S
    want = c["ahead"].sample(np.floor(fa[sel] * 100 + 1e-9) / 100)
    miss = np.abs(goals[sel] - want).max(axis=1)
    # exactly the show's frames; a frame after a late wake-up of a busy host may be held
    # back by the last-moment slew clamp, by a tick or two, and the next one catches up
    assert np.mean(miss <= 1e-6) >= 0.9 and miss.max() <= 10, miss.max()
    # the jump itself: from where the show was (~4.2 s) to 10 s, at most v·dt per frame
    jaw = c["goals"]
    vmax = c["rig"].channels[0].max_velocity
    jump = (jaw[:, 0] > t_loc - 0.05) & (jaw[:, 0] < t_loc + 0.4)
    steps = np.abs(np.diff(jaw[jump, 1])) / np.maximum(np.diff(jaw[jump, 0]), 1e-3)
    assert steps.max() <= 1.05 * vmax


# -- the command line ----------------------------------------------------------------------
def _sender(port: int, fps: str, stop: threading.Event, *, n: int = 100) -> threading.Thread:
    def run() -> None:
        with ArtTimeCodeSender("127.0.0.1", port) as tx:
            t0 = time.monotonic()
            for k in range(n):
                if stop.wait(max(0.0, t0 + k / 30 - time.monotonic())):
                    return
                tx.send(Timecode.from_frames(k, fps))
    th = threading.Thread(target=run, daemon=True)
    th.start()
    return th


def test_timecode_at_another_rate_is_one_line_and_nothing_moves(short_show, sim_rig_path,
                                                                simulate, capsys):
    rig = load_rig(sim_rig_path)
    port = free_port()
    stop = threading.Event()
    with simulate(rig) as sim:
        th = _sender(port, "30", stop)
        try:
            code = main(["play", str(short_show), "--rig", str(sim_rig_path), "--port",
                         sim.port, "--audio", "none", "--timecode-in", f"artnet:{port}",
                         "--fps", "25", "--timecode-wait", "3"])
        finally:
            stop.set()
            th.join(timeout=5)
        assert sim.recorder.goals.shape[0] == 0, "a servo moved"
    err = capsys.readouterr().err
    assert code == 2
    lines = [x for x in err.splitlines() if not x.startswith("timecode: waiting")]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert re.search(r"timecode: timecode at 30 fps, expected 25", lines[0]), err


def test_no_timecode_is_a_fault_and_nothing_moves(short_show, sim_rig_path, simulate,
                                                  capsys):
    rig = load_rig(sim_rig_path)
    with simulate(rig) as sim:
        code = main(["play", str(short_show), "--rig", str(sim_rig_path), "--port",
                     sim.port, "--audio", "none", "--timecode-in", "artnet:0",
                     "--timecode-wait", "0.3"])
        assert sim.recorder.goals.shape[0] == 0
    err = capsys.readouterr().err
    assert code == 1 and "no running artnet timecode at 30 fps" in err, err


@pytest.mark.parametrize("args, pattern", [
    (["--timecode-in", "midi"], r"--timecode-in: expected artnet"),
    (["--timecode-in", "osc"], r"--timecode-in: OSC timecode has no standard port"),
    (["--timecode-out", "artnet:127.0.0.1:70000"], r"--timecode-out: port must be"),
    (["--timecode-out", "artnet:nowhere:6454"], r"--timecode-out: expected an IP address"),
    (["--timecode-out", "artnet", "--fps", "23.976"], r"frame rate: expected one of 24, 25"),
    (["--timecode-out", "artnet", "--timecode-start", "00:00:00:40", "--fps", "25"],
     r"timecode: frames must be 0-24"),
    (["--timecode-in", "artnet:0", "--loop", "2"], r"--timecode-in: a show that follows"),
])
def test_bad_timecode_options(short_show, sim_rig_path, simulate, capsys, args, pattern):
    rig = load_rig(sim_rig_path)
    with simulate(rig) as sim:
        code = main(["play", str(short_show), "--rig", str(sim_rig_path), "--port",
                     sim.port, "--audio", "none", "--timecode-wait", "0.3", *args])
        assert sim.recorder.goals.shape[0] == 0
    err = capsys.readouterr().err
    lines = [x for x in err.splitlines() if not x.startswith("timecode: waiting")]
    assert code == 2 and len(lines) == 1 and re.search(pattern, lines[0]), err


def _osc_sender(port: int, fps: str, stop: threading.Event, n: int) -> threading.Thread:
    def run() -> None:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
            t0 = time.monotonic()
            for k in range(n):
                if stop.wait(max(0.0, t0 + k * FRAME_S - time.monotonic())):
                    return
                tx.sendto(osc.encode(Timecode.from_frames(k, fps)), ("127.0.0.1", port))
    th = threading.Thread(target=run, daemon=True)
    th.start()
    return th


@pytest.mark.parametrize("fps, code", [("25", 0), ("30", 2)])
def test_osc_timecode_in_is_followed_and_its_rate_checked(tiny_show, sim_rig_path, simulate,
                                                          tmp_path, capsys, fps, code):
    """OSC /tc h m s f rate: followed at the agreed rate; a message at another rate is bad
    input before anything moves."""
    rig = load_rig(sim_rig_path)
    port = free_port()
    stop = threading.Event()
    with simulate(rig) as sim:
        th = _osc_sender(port, fps, stop, n=250)  # until the show ends (bounded: 10 s)
        try:
            got = main(["play", str(tiny_show), "--rig", str(sim_rig_path), "--port",
                        sim.port, "--audio", "none", "--timecode-in", f"osc:{port}",
                        "--fps", "25", "--timecode-wait", "0.5", "--report",
                        str(tmp_path / "r.json")])
        finally:
            stop.set()
            th.join(timeout=5)
        goals = sim.recorder.goals.shape[0]
    err = capsys.readouterr().err
    assert got == code, err
    if code:
        assert goals == 0 and "message is at 30, expected 25" in err, err
        return
    r = json.loads((tmp_path / "r.json").read_text())
    assert r["timecode"]["in"]["arrivals"] >= 30
    assert r["timecode"]["in"]["events"][0]["kind"] == "start"
    assert goals > 200  # it played to the show's end, following the timecode


@pytest.mark.parametrize("kind", ["artnet", "osc"])
def test_timecode_out_sends_the_show_position(tiny_show, sim_rig_path, tmp_path, kind):
    rx = ArtTimeCodeReceiver("127.0.0.1", 0)
    osc_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    osc_sock.bind(("127.0.0.1", 0))
    port = rx.port if kind == "artnet" else osc_sock.getsockname()[1]
    got: list[tuple[float, Timecode]] = []
    done = threading.Event()

    def listen() -> None:
        for _ in range(2000):  # bounded
            if done.is_set():
                return
            if kind == "artnet":
                a = rx.receive(0.05)
                if a is not None:
                    got.append((a.t, a.timecode))
                continue
            osc_sock.settimeout(0.05)
            try:
                data, _ = osc_sock.recvfrom(512)
            except TimeoutError:
                continue
            got.append((time.monotonic(), osc.decode(data)))

    th = threading.Thread(target=listen, daemon=True)
    th.start()
    try:
        code = main(["play", str(tiny_show), "--rig", str(sim_rig_path), "--audio", "none",
                     "--timecode-out", f"{kind}:127.0.0.1:{port}", "--fps", "25",
                     "--timecode-start", "01:00:00:00", "--report",
                     str(tmp_path / "r.json")])
    finally:
        done.set()
        th.join(timeout=5)
        rx.close()
        osc_sock.close()
    assert code == 0
    r = json.loads((tmp_path / "r.json").read_text())
    loop = next(iter(r["loops"][0].values()))
    show = load_show(tiny_show)
    frames = [tc.frame for _, tc in got]
    assert str(got[0][1]) == "01:00:00:00"
    assert frames == list(range(frames[0], frames[0] + len(frames)))  # every frame, in order
    assert len(frames) >= math.floor(show.duration * 25)
    # frame N arrives when the show reaches N/25 s after its lead-in from rest
    t0 = loop["audio"]["start_monotonic"] + loop["show"]["lead_in_s"]
    late = np.array([t - (t0 + (tc.frame - frames[0]) / 25) for t, tc in got])
    # (loose tails: a busy 2-core host may wake the sender late now and then)
    assert np.median(np.abs(late)) <= 0.003 and np.percentile(np.abs(late), 90) <= 0.02, late
    assert late.min() >= -0.001  # never early: a frame goes out once the show is there
    assert r["timecode"]["out"]["sent"] == len(frames)


# -- several hosts: one play sends, another chases ------------------------------------------
def test_two_hosts_follower_lines_up_with_leader_within_a_frame(short_show, sim_rig_path,
                                                                 tmp_path):
    """Two `play` processes, each with its own in-process simulated bus: the leader sends
    ArtTimeCode while it plays, the follower chases it. The follower's goals are the
    leader's, within one frame (10 ms at 100 Hz) of the same instant."""
    port = free_port()
    cmd = [sys.executable, "-m", "animatronic", "play", str(short_show), "--rig",
           str(sim_rig_path), "--audio", "none", "--fps", "30"]
    follower = subprocess.Popen([*cmd, "--timecode-in", f"artnet:{port}", "--timecode-wait",
                                 "10", "--record", str(tmp_path / "follow.npz")],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        ready, _, _ = select.select([follower.stderr], [], [], 30)  # bounded wait
        assert ready, "the follower did not start"
        line = follower.stderr.readline()
        assert line.startswith("timecode: waiting for artnet"), line
        leader = subprocess.run([*cmd, "--timecode-out", f"artnet:127.0.0.1:{port}",
                                 "--record", str(tmp_path / "lead.npz")],
                                capture_output=True, text=True, timeout=60)
        out, err = follower.communicate(timeout=60)
    finally:
        if follower.poll() is None:
            follower.kill()
            follower.communicate(timeout=10)
    assert leader.returncode == 0, leader.stderr
    assert follower.returncode == 0, err
    assert "timecode out:" in leader.stdout and "timecode in:" in out
    lead, follow = hw_sim.load(tmp_path / "lead.npz"), hw_sim.load(tmp_path / "follow.npz")
    rig = load_rig(sim_rig_path)
    show = load_show(short_show)
    jaw = rig.channels[0].id
    gl, gf = lead.goals_of(jaw), follow.goals_of(jaw)
    # the show's own stretch, from 0.5 s in (the follower opens its bus once timecode runs)
    moving = np.flatnonzero(np.abs(np.diff(gl[:, 1])) > 0)
    t_start = gl[moving[0], 0] + 0.5
    t_end = gl[moving[-1], 0] - 0.2
    assert t_end - t_start > 0.6 * show.duration
    sel = (gf[:, 0] >= t_start) & (gf[:, 0] <= t_end)
    assert sel.sum() > 100
    # for each follower goal: the leader sent the same value within one frame of it
    ok = []
    for t, v in gf[sel]:
        near = gl[(gl[:, 0] >= t - 0.0105) & (gl[:, 0] <= t + 0.0105), 1]
        ok.append(bool(np.any(near == v)))
    assert np.mean(ok) >= 0.95, np.mean(ok)
    # and the best time shift between the two goal streams is under one frame
    grid = np.arange(t_start, t_end, 0.001)

    def at(g, t):
        return g[np.clip(np.searchsorted(g[:, 0], t, "right") - 1, 0, len(g) - 1), 1]

    shifts = np.arange(-0.03, 0.0305, 0.001)
    cost = [np.mean(np.abs(at(gf, grid) - at(gl, grid + s))) for s in shifts]
    best = shifts[int(np.argmin(cost))]
    assert abs(best) <= 0.010, (best, min(cost))
    assert Path(tmp_path / "follow.npz").exists()
