"""A text said as it is synthesised: parts gathered from espeak-ng's clauses tile the
text's audio exactly, a short text is one part, a long one starts on its first part and
streams with no stall while the rest is prepared; say refuses an oversize text in one line."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from animatronic.backends import open_bus
from animatronic.cli import main
from animatronic.commands.say import MAX_TEXT
from animatronic.runtime import play_line
from animatronic.runtime.audio import open_audio
from animatronic.runtime.clauses import (
    PART_S,
    ClauseSource,
    bring_to_rest,
    join_utterances,
    line_report,
    play_clauses,
)
from animatronic.runtime.prepare import prepare_utterance
from animatronic.runtime.stream import StreamConfig
from calib import load_rig
from lipmodel.speech import synthesize, synthesize_stream

SHORT = "Hello from animatronic. Bob bought a map of Bombay."
LONG = " ".join(["Bob bought a map of Bombay, and a bamboo boat.",
                 "My mother made maple muffins for the mayor."] * 40)  # ≈ 3700 characters


def test_joined_clauses_are_the_whole_texts_utterance():
    whole = synthesize(SHORT)  # (espeak-ng's samples differ a little from run to run)
    joined = join_utterances(list(synthesize_stream(SHORT)))
    assert abs(whole.audio.size - joined.audio.size) <= 0.05 * whole.sample_rate
    assert [p.symbol for p in joined.spoken()] == [p.symbol for p in whole.spoken()]
    assert np.allclose([p.start for p in joined.spoken()], [p.start for p in whole.spoken()],
                       atol=0.01)  # (the same speech, within a few samples)
    ends = [p.end for p in joined.phonemes]
    assert [p.start for p in joined.phonemes[1:]] == ends[:-1]  # they tile the audio
    assert [w.text.strip(".,") for w in joined.words] == [w.text.strip(".,") for w in whole.words]
    assert all(0 <= p.word < len(joined.words) for p in joined.phonemes if p.symbol != "sil")


def test_a_short_text_is_one_part_and_a_long_one_is_cut_where_synthesis_stood():
    rig = load_rig("sim-dynamixel")

    def parts(text: str) -> list:
        src = ClauseSource(text, lambda u: prepare_utterance(u, rig).servo)
        out = []
        while (c := src.next()) is not None:
            out.append(c)
        return out

    assert len(parts(SHORT)) == 1  # planned whole, as one line
    long = parts(LONG)
    assert len(long) >= 3 and all(c.utterance.duration <= PART_S + 1.0 for c in long)
    whole = synthesize(LONG)
    joined = join_utterances([c.utterance for c in long])  # the parts tile the text
    assert abs(joined.duration - whole.duration) <= 0.05  # (a trailing pause is dropped)
    assert [p.symbol for p in joined.spoken()] == [p.symbol for p in whole.spoken()]
    # each part is espeak-ng's own synthesis of its clauses: a part's pauses at its ends
    # come out a few ms longer or shorter than inside the whole text, so the parts' phone
    # times agree with the whole's within that per cut (no phone moves against its
    # neighbours by more than one cut's jitter), never drifting further
    drift = (np.array([p.start for p in joined.spoken()])
             - np.array([p.start for p in whole.spoken()]))
    assert np.abs(np.diff(drift)).max() <= 0.01
    assert np.abs(drift).max() <= 0.005 * len(long)
    for c in long:  # each part's targets cover its own audio
        assert c.servo.times[-1] == pytest.approx(c.utterance.duration, abs=0.011)


def test_a_long_text_streams_part_after_part_without_a_stall(tmp_path):
    """Parts are fed to one sound and played on its clock: the next part goes on from
    where the last left the mouth, at once; a stop mid-text ends at neutral, torque off."""
    rig = load_rig("sim-dynamixel")
    src = ClauseSource(LONG, lambda u: prepare_utterance(u, rig).servo)
    first = src.first()
    out = open_audio("none", first.utterance.sample_rate)
    src.feed_to(out)
    stop = threading.Event()
    config = StreamConfig()
    spoken = None
    with open_bus(rig) as bus:
        sim = bus.sim
        for c in rig.channels:
            sim.monitor.set_limits(c.id, c.min, c.max, c.max_velocity)

        def play(utt, servo, stop_line, held, offset):
            if offset:  # into the second part: stop soon
                threading.Timer(1.0, stop.set).start()
            return play_line(bus, rig, servo, utt.audio, utt.sample_rate, config=config,
                             stop=stop_line, end="hold", held=held, output=out,
                             offset=offset, phonemes=utt.phonemes)

        try:
            spoken = play_clauses(src, play, stop, stop_reason="stopped by signal")
            bring_to_rest(bus, rig, spoken, config.rate)
        finally:
            out.close()
        r = line_report(spoken, LONG)
        tq = sim.recorder.torque
        assert sim.monitor.count == 0, sim.monitor.violations[:3]
    assert len(spoken.results) == 2 and r["end"]["reason"] == "stopped by signal"
    assert r["end"]["neutral_reached"] and r["end"]["torque_released"]
    assert all(tq[tq[:, 1] == c.id][-1, 2] == 0 for c in rig.channels)
    # the loop never waits long: a part is planned while the one before plays (planning
    # one inline would cost ~0.1 s); other jobs on the machine's two cores delay a
    # frame at times (62–125 ms seen while the suite ran beside CPU-heavy work)
    assert all(st["s"] < 0.25 for st in r["stalls"]), r["stalls"]
    # a deadline a busy machine misses is dropped by design (never sent late): a few,
    # not a part's worth
    assert r["frames"]["dropped"] <= max(2, 0.02 * r["frames"]["sent"]), r["frames"]
    assert r["errors"] == []
    # one sound: the second part started where the first ended, on the same clock
    c0, c1 = r["audio"]["clauses"]
    assert c1["start_s"] == pytest.approx(c0["duration_s"], abs=1e-3)
    second = spoken.results[1].log
    streamed = [a for a in second.frame_audio if np.isfinite(a)]
    print(f"next part went on {1000 * (streamed[0] - c1['start_s']):.1f} ms after its start")
    assert streamed[0] == pytest.approx(c1["start_s"], abs=0.03)  # went on at once
    # the report is the whole text's: the speech figure and the phonemes of both parts,
    # on the text's one clock (not the last part's alone)
    said = [p["time"] for p in r["speech_offset"]["poses"]]
    assert r["speech_offset"]["count"] == len(said) >= 20
    assert min(said) < c1["start_s"] < max(said)
    ph = np.array([[p["start"], p["end"]] for p in r["phonemes"]])
    assert ph[-1, 1] > c1["start_s"] + 0.5 and np.all(np.diff(ph[:, 0]) >= 0)
    assert abs(r["speech_offset"]["p50_ms"]) <= 10.0, r["speech_offset"]["poses"]


def test_say_refuses_an_oversize_text_before_anything_runs(capsys):
    assert main(["say", "a " * (MAX_TEXT // 2 + 1), "--audio", "none"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and f"at most {MAX_TEXT}" in err and "TEXT" in err
