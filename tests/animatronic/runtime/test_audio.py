"""Audio output and clock: the virtual card plays in real time; the DAC clock maps frames."""

from __future__ import annotations

import importlib.abc
import sys
import time
import wave

import numpy as np
import pytest

from animatronic.runtime.audio import AudioUnavailable, VirtualSoundCard, open_audio, write_wav
from animatronic.runtime.clock import DacClock


def test_virtual_card_plays_at_real_time_and_records_blocks(tmp_path):
    sr = 8000
    samples = np.sin(np.linspace(0, 200, sr // 4)).astype(np.float32)  # 0.25 s
    out = tmp_path / "played.wav"
    card = open_audio("none", sr, wav_out=out)
    assert isinstance(card, VirtualSoundCard)
    with card:
        card.play(samples)
        t0 = card.start_monotonic
        assert card.wait(5.0)
        elapsed = time.monotonic() - t0
        assert card.clock.now() == pytest.approx(0.25)
    assert elapsed >= 0.24  # it consumed the audio at real time, not instantly
    frames = [f for f, _ in card.played]
    assert frames == sorted(frames) and frames[0] == 0
    # each block "played" no earlier than its deadline on time.monotonic()
    for f, m in card.played:
        assert m >= t0 + f / sr - 1e-4
    with wave.open(str(out)) as w:
        assert w.getframerate() == sr and w.getnframes() == samples.size


def test_virtual_card_stop_freezes_clock():
    card = VirtualSoundCard(8000)
    card.play(np.zeros(8000 * 5, dtype=np.float32))
    time.sleep(0.05)
    card.stop()
    t = card.clock.now()
    time.sleep(0.05)
    assert card.clock.now() == t < 1.0
    assert card.done()


def test_virtual_card_that_runs_dry_keeps_when_its_first_sample_played():
    """Fed part by part (live), the card pauses while nothing is fed; its clock pauses
    with it, but its start stays when sample 0 played."""
    sr = 8000
    card = VirtualSoundCard(sr)
    card.feed(np.zeros(sr // 10, dtype=np.float32))  # 0.1 s
    card.start()
    time.sleep(0.25)  # it ran dry for ~0.15 s
    card.feed(np.zeros(sr // 10, dtype=np.float32))
    card.end_of_input()
    assert card.wait(2.0)
    (f0, m0), last = card.played[0], card.played[-1]
    # sample 0 is recorded no earlier than the start, and only as late as the card's
    # thread woke for it (a loaded CI host: 2.8 ms); counting the ~0.15 s dry spell
    # into the start would put it after m0
    assert f0 == 0 and m0 - 0.05 < card.start_monotonic <= m0 + 1e-4
    # the second part played after the pause: later than the clock's audio time says
    assert last[1] - m0 >= last[0] / sr + 0.1
    card.close()


def test_dac_clock_start_is_before_the_silence_of_a_feed_that_ran_dry():
    stream_t = [10.0]
    clock = DacClock(1000, lambda: stream_t[0])
    clock.anchor(dac_time=10.02, frame_index=0)  # sample 0 plays at 10.02
    # 300 frames played, then 200 frames of silence (nothing fed), then more
    clock.anchor(dac_time=10.02 + 0.5, frame_index=300, dry_frames=200)
    # audio time 0.3 plays at the anchor; the first sample 0.5 s before it, not 0.3 s
    assert clock.to_monotonic(0.3) - clock.first_sample_monotonic() == pytest.approx(
        0.5, abs=1e-4)  # (each read maps the clocks afresh)


class _Unloadable(importlib.abc.MetaPathFinder):
    """Makes ``import sounddevice`` fail as it does on a machine without it: ``OSError``
    (the package is there, the PortAudio library is not) or ``ImportError``."""

    def __init__(self, error: Exception) -> None:
        self.error = error

    def find_spec(self, name, path=None, target=None):
        if name == "sounddevice":
            raise self.error
        return None


@pytest.fixture(params=[OSError("PortAudio library not found"),
                        ImportError("No module named 'sounddevice'")],
                ids=["no-portaudio", "no-sounddevice"])
def without_portaudio(request, monkeypatch):
    """This process cannot load sounddevice, whether or not the machine has PortAudio."""
    monkeypatch.delitem(sys.modules, "sounddevice", raising=False)
    monkeypatch.setattr(sys, "meta_path", [_Unloadable(request.param), *sys.meta_path])
    return request.param


def test_default_audio_falls_back_with_one_line(without_portaudio):
    lines: list[str] = []
    card = open_audio("default", 22050, say=lines.append)
    assert isinstance(card, VirtualSoundCard)
    assert len(lines) == 1 and "virtual sound card" in lines[0]
    assert ("PortAudio" if isinstance(without_portaudio, OSError) else "pip install") \
        in lines[0]


def test_named_device_without_portaudio_is_a_clear_error(without_portaudio):
    with pytest.raises(AudioUnavailable, match="--audio"):
        open_audio("hw:7,0", 22050)


def test_a_device_that_is_not_there_is_a_clear_error():
    """With or without PortAudio: a named device that cannot be opened is an error that
    names ``--audio`` (exit 2 at the CLI), never a fallback."""
    with pytest.raises(AudioUnavailable, match="--audio"):
        open_audio("no-such-sound-device-7", 22050)


def test_dac_clock_counts_frames_from_the_callback_anchor():
    stream_t = [100.0]
    clock = DacClock(1000, lambda: stream_t[0], total_frames=5000)
    assert clock.now() == 0.0
    clock.anchor(dac_time=100.02, frame_index=0)  # first buffer reaches the DAC in 20 ms
    assert clock.now() == 0.0  # not playing yet
    stream_t[0] = 100.52
    assert clock.now() == pytest.approx(0.5)
    clock.anchor(dac_time=100.60, frame_index=512)  # a later callback re-anchors
    stream_t[0] = 100.70
    assert clock.now() == pytest.approx(0.612)
    stream_t[0] = 200.0
    assert clock.now() == pytest.approx(5.0)  # capped at the last sample
    # to_monotonic maps audio time onto time.monotonic through the stream clock
    stream_t[0] = 100.70
    m = clock.to_monotonic(0.712)
    assert m - time.monotonic() == pytest.approx(0.1, abs=0.01)


def test_write_wav_is_atomic_on_error(tmp_path):
    target = tmp_path / "x.wav"
    with pytest.raises((TypeError, ValueError, wave.Error)):
        write_wav(target, np.zeros(10), "not a rate")  # type: ignore[arg-type]
    assert not target.exists() and list(tmp_path.iterdir()) == []
