"""Live mode end to end: lines over a TCP socket and over OSC, spoken through the real
dynamixel-sdk on hw_sim's pty, in order; an urgent line or /stop ends a line early with
the mouth brought to neutral; bad messages are answered and the mouth keeps going."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from animatronic.live import Events, LiveMouth, MessageError, parse_message
from animatronic.live.inputs import TcpServer
from animatronic.live.osc import OscServer
from calib import Rig, load_rig

LINES = ["One.", "Two.", "Three."]
LONG = "This line is long enough to be cut short, and it goes on for quite a while."


class Session:
    """A LiveMouth on hw_sim with its events collected, and a TCP or OSC client."""

    def __init__(self, rig: Rig, sim, transport: str) -> None:
        self.rig, self.sim, self.transport = rig, sim, transport
        self.events: list[dict] = []
        self.logs: list[str] = []
        self._cv = threading.Condition()
        ev = Events(json_mode=True, out=open("/dev/null", "w"),  # noqa: SIM115
                    err=open("/dev/null", "w"), sink=self._sink)  # noqa: SIM115
        orig_log = ev.log

        def log(text: str) -> None:
            self.logs.append(text)
            orig_log(text)

        ev.log = log
        self.mouth = LiveMouth(rig, audio="none", port=sim.port, events=ev).start()
        if transport == "tcp":
            self.server = TcpServer("127.0.0.1", 0, self.mouth.submit, ev.log).start()
            self.sock = socket.create_connection(self.server.address, timeout=10)
            self.rfile = self.sock.makefile("rb")
        else:
            self.server = OscServer("127.0.0.1", 0, self.mouth.command, ev.log).start()
            self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self.sock.settimeout(10)
            self.sock.bind(("127.0.0.1", 0))

    def _sink(self, doc: dict) -> None:
        with self._cv:
            self.events.append(doc)
            self._cv.notify_all()

    def wait_event(self, pred, timeout: float = 20.0) -> dict:
        t_end = time.monotonic() + timeout
        with self._cv:
            while True:
                for e in self.events:
                    if pred(e):
                        return e
                left = t_end - time.monotonic()
                assert left > 0, f"no such event; got {[e['event'] for e in self.events]}"
                self._cv.wait(left)

    # -- sending ---------------------------------------------------------------------
    def send_raw(self, data: bytes) -> str:
        """Send bytes; the reply line (TCP) or the reply message's text (OSC)."""
        if self.transport == "tcp":
            self.sock.sendall(data)
            return self.rfile.readline().decode().strip()
        self.sock.sendto(data, self.server.address)
        reply, _ = self.sock.recvfrom(65536)
        from pythonosc.osc_message import OscMessage

        m = OscMessage(reply)
        return f"{m.address} {m.params[0]}"

    def say(self, text: str) -> str:
        if self.transport == "tcp":
            return self.send_raw(text.encode() + b"\n")
        return self.send_raw(osc("/say", text))

    def close(self) -> None:
        self.sock.close()
        self.server.close()
        self.mouth.close()


def osc(address: str, *args) -> bytes:
    from pythonosc.osc_message_builder import OscMessageBuilder

    b = OscMessageBuilder(address=address)
    for a in args:
        b.add_arg(a)
    return b.build().dgram


@pytest.fixture(params=["tcp", "osc"])
def session(request, simulate, sim_rig_path):
    rig = load_rig(sim_rig_path)
    with simulate(rig) as sim:
        s = Session(rig, sim, request.param)
        try:
            yield s
        finally:
            s.close()


def at_neutral(sim, rig: Rig, t: float) -> bool:
    """Every channel's physical position within 2 units of neutral at monotonic ``t``."""
    for c in rig.channels:
        p = sim.recorder.positions_of(c.id)
        if abs(np.interp(t, p[:, 0], p[:, 1]) - c.neutral) > 2.0:
            return False
    return True


def came_to_rest(sim, rig: Rig, t0: float, t1: float) -> bool:
    """At some moment between ``t0`` and ``t1`` every channel was within 2 units of neutral
    (the urgent line's own lead-in may already move the mouth just before its audio)."""
    ts = np.arange(t0, t1, 0.001)
    ok = np.ones(ts.size, dtype=bool)
    for c in rig.channels:
        p = sim.recorder.positions_of(c.id)
        ok &= np.abs(np.interp(ts, p[:, 0], p[:, 1]) - c.neutral) <= 2.0
    return bool(ok.any())


def test_three_queued_lines_in_order_then_an_interruption(session):
    s = session
    replies = [s.say(t) for t in LINES]
    assert all("ok" in r and "queued" in r for r in replies), replies
    assert s.mouth.wait_idle(40)
    said = [e for e in s.events if e["event"] == "said"]
    assert [e["text"] for e in said] == LINES
    assert all(e["reason"] == "end of line" and e["frames"] > 20 for e in said), said
    starts = [e["t"] for e in s.events if e["event"] == "start"]
    assert starts == sorted(starts) and len(starts) == 3
    # a long line, cut short by an urgent one as soon as it is heard
    s.say(LONG)
    s.wait_event(lambda e: e["event"] == "start" and e["text"] == LONG)
    time.sleep(0.6)
    t_cut = time.monotonic()
    reply = s.say("!Four.")
    assert "ok" in reply
    assert s.mouth.wait_idle(40)
    said = [e for e in s.events if e["event"] == "said"]
    cut, four = said[3], said[4]
    assert cut["text"] == LONG and cut["reason"] == "interrupted by an urgent line"
    assert cut["duration_s"] < 2.0  # the whole line is over 4 s
    assert cut["at_rest"]
    assert four["text"] == "Four." and four["reason"] == "end of line"
    # the mouth closed at neutral between the cut line and the urgent one
    start4 = next(e["t"] for e in s.events if e["event"] == "start" and e["text"] == "Four.")
    assert start4 > t_cut
    assert came_to_rest(s.sim, s.rig, t_cut, start4)
    assert s.sim.monitor.count == 0, s.sim.monitor.violations[:3]
    assert at_neutral(s.sim, s.rig, time.monotonic())


def test_stop_ends_the_line_clears_the_queue_mouth_at_rest(session):
    s = session
    s.say(LONG)
    s.say("Never said.")
    s.wait_event(lambda e: e["event"] == "start")
    time.sleep(0.5)
    if s.transport == "tcp":
        assert s.send_raw(b"/stop\n") == "ok stopped"
    else:
        assert s.send_raw(osc("/stop")) == "/ok ok stopped"
    assert s.mouth.wait_idle(20)
    said = [e for e in s.events if e["event"] == "said"]
    assert len(said) == 1 and said[0]["reason"] == "stopped" and said[0]["at_rest"]
    time.sleep(0.1)
    assert at_neutral(s.sim, s.rig, time.monotonic())
    assert s.sim.monitor.count == 0


def test_expression_persists_between_lines_and_blends(session):
    s = session
    zyg = s.rig.channel("corner_l_y")
    if s.transport == "tcp":
        assert s.send_raw(b"/expression smile 0.8\n").startswith("ok")
    else:
        assert s.send_raw(osc("/expression", "smile", 0.8)).startswith("/ok")
    assert s.mouth.wait_idle(20)
    time.sleep(0.05)
    p = s.sim.recorder.positions_of(zyg.id)
    smiling = p[-1, 1]
    assert abs(smiling - zyg.neutral) > 30  # the idle mouth shows the smile
    # blended, not snapped: the corner took at least ~0.2 s to get there
    moving = p[np.abs(p[:, 1] - zyg.neutral) > 2]
    rise = moving[np.abs(moving[:, 1] - smiling) > 2]
    assert rise.size and rise[-1, 0] - rise[0, 0] > 0.15
    s.say("Hello.")
    assert s.mouth.wait_idle(20)
    time.sleep(0.05)
    # still smiling after the line (the expression persists)
    assert abs(s.sim.recorder.positions_of(zyg.id)[-1, 1] - smiling) < 25
    # and blends out when set to 0
    if s.transport == "tcp":
        assert s.send_raw(b"/expression smile 0\n").startswith("ok")
    else:
        assert s.send_raw(osc("/expression", "smile", 0)).startswith("/ok")
    assert s.mouth.wait_idle(20)
    time.sleep(0.05)
    assert at_neutral(s.sim, s.rig, time.monotonic())
    assert s.sim.monitor.count == 0


# -- bad messages: answered, logged, and the mouth keeps going ---------------------------
def test_bad_tcp_lines_are_answered_and_the_mouth_keeps_going(simulate, sim_rig_path):
    rig = load_rig(sim_rig_path)
    with simulate(rig) as sim:
        s = Session(rig, sim, "tcp")
        try:
            bad = [
                (b"\xff\xfe\x00\x9c garbage\n", "not UTF-8"),
                (b"/frobnicate now\n", "unknown command /frobnicate"),
                (b"/expression smile lots\n", "expected a number"),
                (b"/expression grin 0.5\n", "unknown expression 'grin'"),
                (b"/expression smile 3\n", "0 … 1"),
                (b"x" * 20000 + b"\n", "line too long"),
                (b"hello\x01\x02 there\n", "control characters"),
                (b"!\n", "urgent line needs text"),
            ]
            for data, why in bad:
                reply = s.send_raw(data)
                assert reply.startswith("error: ") and why in reply, (data[:20], reply)
            assert len(s.logs) == len(bad) and all("\n" not in x for x in s.logs)
            assert s.say("Still here.").startswith("ok")
            assert s.mouth.wait_idle(20)
            said = [e for e in s.events if e["event"] == "said"]
            assert [e["text"] for e in said] == ["Still here."]
        finally:
            s.close()


def test_bad_osc_messages_are_answered_and_the_mouth_keeps_going(simulate, sim_rig_path):
    rig = load_rig(sim_rig_path)
    with simulate(rig) as sim:
        s = Session(rig, sim, "osc")
        try:
            bad = [
                (b"\x00\x01garbage that is not OSC", "not an OSC message"),
                (osc("/dance", "now"), "unknown address /dance"),
                (osc("/say", 3), "/say expects one string, got (int)"),
                (osc("/say", "a", "b"), "expects one string"),
                (osc("/expression", "smile", "lots"), "a name and a number"),
                (osc("/expression", "smile", 2.0), "0 … 1"),
                (osc("/stop", 1), "takes no arguments"),
                (osc("/say", "y" * 5000), "line too long"),
            ]
            for data, why in bad:
                reply = s.send_raw(data)
                assert reply.startswith("/error ") and why in reply, (data[:20], reply)
            assert len(s.logs) == len(bad)
            assert s.say("Still here.").startswith("/ok")
            assert s.mouth.wait_idle(20)
            assert [e["text"] for e in s.events if e["event"] == "said"] == ["Still here."]
        finally:
            s.close()


@pytest.mark.parametrize("line, kind, fields", [
    ("Hello.", "say", {"text": "Hello.", "urgent": False}),
    ("  !Now!  ", "say", {"text": "Now!", "urgent": True}),
    ("/say /slash first", "say", {"text": "/slash first"}),
    ("/stop", "stop", {}),
    ("/expression sad 0.25", "expression", {"name": "sad", "amount": 0.25}),
])
def test_message_grammar(line, kind, fields):
    cmd = parse_message(line)
    assert cmd.kind == kind
    for k, v in fields.items():
        assert getattr(cmd, k) == v
    assert parse_message("   \r\n") is None
    with pytest.raises(MessageError):
        parse_message("/stop now")


def test_cli_reads_stdin_and_prints_json_events(tmp_path):
    """`animatronic live --json` on the built-in simulator: each line spoken, a bad line
    logged on stderr in one line, events on stdout, exit 0 at the end of stdin."""
    data = b"Hi there.\n\xff\xfe\n/bogus\nBye.\n"
    p = subprocess.run([sys.executable, "-m", "animatronic", "live", "--audio", "none",
                        "--json"], input=data, capture_output=True, timeout=90)
    assert p.returncode == 0, p.stderr
    events = [json.loads(x) for x in p.stdout.decode().splitlines()]
    kinds = [e["event"] for e in events]
    assert kinds[0] == "ready" and kinds[-1] == "bye"
    said = [e for e in events if e["event"] == "said"]
    assert [e["text"] for e in said] == ["Hi there.", "Bye."]
    assert said[-1]["running"]["lines"] == 2
    err = [x for x in p.stderr.decode().splitlines() if x]
    assert len(err) == 2 and "not UTF-8" in err[0] and "/bogus" in err[1]
    assert "Traceback" not in p.stderr.decode()


def test_sockets_bind_to_loopback_by_default():
    from animatronic.live.inputs import parse_address

    assert parse_address("5555", "--listen") == ("127.0.0.1", 5555)
    assert parse_address("0.0.0.0:7", "--osc") == ("0.0.0.0", 7)
    from lipmodel.errors import InputError

    for bad in ("http", "1.2.3.4:99999", "example.com:80"):
        with pytest.raises(InputError):
            parse_address(bad, "--listen")


def test_idle_mouth_relaxes_torque_after_the_rigs_idle_time(simulate, sim_rig_path, tmp_path):
    """With idle_relax_s = 0.6: after a line the mouth holds at neutral with torque on, then
    torque goes off; the next line turns it back on and is spoken in full."""
    path = tmp_path / "rig.toml"
    path.write_text(sim_rig_path.read_text().replace("idle_relax_s = 5.0",
                                                     "idle_relax_s = 0.6"))
    rig = load_rig(path)
    with simulate(rig) as sim:
        s = Session(rig, sim, "tcp")
        try:
            s.say("Hello.")
            said = s.wait_event(lambda e: e["event"] == "said")
            assert said["at_rest"]
            relaxed = s.wait_event(lambda e: e["event"] == "relaxed", timeout=10)
            assert relaxed["t"] - said["t"] >= 0.5
            tq = sim.recorder.torque
            off = tq[(tq[:, 0] >= said["t"]) & (tq[:, 2] == 0)]
            assert {int(i) for i in off[:, 1]} == {c.id for c in rig.channels}
            assert at_neutral(sim, rig, time.monotonic())
            s.say("Again.")
            assert s.mouth.wait_idle(20)
            again = [e for e in s.events if e["event"] == "said"][-1]
            assert again["text"] == "Again." and again["reason"] == "end of line"
            tq = sim.recorder.torque
            assert (tq[tq[:, 0] > relaxed["t"]][:, 2] == 1).any()
            assert sim.monitor.count == 0
        finally:
            s.close()


def test_a_long_line_is_spoken_clause_by_clause_in_full(simulate, sim_rig_path):
    from lipmodel import speech

    text = "Yes, no, and maybe."
    whole = speech.synthesize(text).duration
    rig = load_rig(sim_rig_path)
    with simulate(rig) as sim:
        s = Session(rig, sim, "tcp")
        try:
            s.say(text)
            assert s.mouth.wait_idle(30)
            said = s.wait_event(lambda e: e["event"] == "said")
            assert said["reason"] == "end of line" and said["at_rest"]
            assert abs(said["duration_s"] - whole) < 0.1
            assert said["frames"] >= 0.9 * whole * 100
            assert sim.monitor.count == 0
        finally:
            s.close()


def test_a_servo_fault_ends_the_session_at_neutral_with_torque_off(simulate, sim_rig_path):
    """The rig says stop_all: a servo unplugged mid-line ends that line through the
    streamer's fault path, drops the queue and ends the session; no more lines taken."""
    rig = load_rig(sim_rig_path)
    with simulate(rig, {"event": [{"at": 1.0, "kind": "unplug", "id": 3}]}) as sim:
        s = Session(rig, sim, "tcp")
        try:
            s.say(LONG)
            s.say("Never said.")
            said = s.wait_event(lambda e: e["event"] == "said", timeout=30)
            assert said["reason"].startswith("servo fault")
            assert any("corner_l_x" in e for e in said["errors"])
            err = s.wait_event(lambda e: e["event"] == "error")
            assert err["dropped"] == [2]
            t_end = time.monotonic() + 10
            while not s.mouth.torque_released and time.monotonic() < t_end:
                time.sleep(0.05)
            assert s.mouth.failed.startswith("servo fault") and s.mouth.torque_released
            assert s.say("More?").startswith("error: ")
            tq = sim.recorder.torque
            now = time.monotonic()
            for c in rig.channels:
                if c.id == 3:  # unplugged: nothing to release
                    continue
                assert tq[tq[:, 1] == c.id][-1, 2] == 0, c.name
                p = sim.recorder.positions_of(c.id)
                assert abs(np.interp(now, p[:, 0], p[:, 1]) - c.neutral) <= 2.0, c.name
            assert sim.monitor.count == 0
        finally:
            s.close()


def test_status_lines_for_a_person_cover_every_event():
    import io

    out, err = io.StringIO(), io.StringIO()
    ev = Events(json_mode=False, out=out, err=err)
    ev.emit("ready", rig="r", inputs={"tcp": "127.0.0.1:5", "stdin": "lines"})
    ev.emit("queued", id=1, text="Hi.", urgent=True)
    ev.emit("start", id=1, text="Hi.")
    ev.emit("said", id=1, text="Hi.", reason="stopped", duration_s=0.0, frames=0, dropped=0,
            offset_p50_ms=None, latency_ms={"audio": None, "servo": None},
            running={"lines": 1, "dropped": 0, "offset_p50_ms": None})
    ev.emit("said", id=2, text="Yo.", reason="end of line", duration_s=0.5, frames=50,
            dropped=1, offset_p50_ms=3.5, latency_ms={"audio": 21.0, "servo": 20.0},
            running={"lines": 2, "dropped": 1, "offset_p50_ms": 3.5})
    ev.emit("expression", name="smile", amount=0.5)
    ev.emit("relaxed")
    ev.emit("stopped", id=None, dropped=[])
    ev.emit("bye", torque_released=False)
    ev.log("one line")
    lines = out.getvalue().splitlines()
    assert len(lines) == 9
    assert "#1 (stopped)" in lines[3] and "no sound" in lines[3]
    assert "first sound after 21 ms" in lines[4] and "offset +3.5 ms" in lines[4]
    assert "NOT confirmed" in lines[-1]
    assert err.getvalue() == "animatronic live: one line\n"
