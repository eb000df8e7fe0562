"""Track → servo targets: limits and slew limits hold for any track; look-ahead keeps key
poses on time where plain clipping is late."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from calib import Rig, ServoTrack, load_rig, loads_rig, slowed, targets
from lipmodel import PARAMS, Track
from lipmodel.params import INDEX, LOWER, UPPER

from .conftest import rig_text


def assert_safe(rig: Rig, times: np.ndarray, values: np.ndarray) -> None:
    """Every target within limits, velocity and acceleration limits (per sample)."""
    assert values.shape == (times.size, len(rig.channels))
    assert np.all(np.isfinite(values))
    assert np.all(values >= rig.lower - 1e-9) and np.all(values <= rig.upper + 1e-9)
    if times.size < 2:
        return
    dt = float(times[1] - times[0])
    v = np.abs(np.diff(values, axis=0))
    assert np.all(v <= rig.max_velocity * dt * (1 + 1e-9) + 1e-9), "velocity limit broken"
    if times.size >= 3:
        a = np.abs(np.diff(values, n=2, axis=0))
        assert np.all(a <= rig.max_acceleration * dt * dt * (1 + 1e-6) + 1e-6), \
            "acceleration limit broken"


@st.composite
def tracks(draw):
    n = draw(st.integers(1, 300))
    rate = draw(st.sampled_from([25.0, 50.0, 100.0, 120.0, 200.0]))
    unit = draw(arrays(np.float64, (n, len(PARAMS)), elements=st.floats(0, 1)))
    values = LOWER + unit * (UPPER - LOWER)
    return Track(np.arange(n) / rate + draw(st.floats(0, 5)), values)


# velocities up to each model's no-load speed (XM430-W350 jaw 3140, XL330-M288 corner 7030
# ticks/s) and accelerations that reach them within calib.limits.MAX_SPEED_UP_S: what a rig
# may hold
@given(tracks(), st.floats(50, 3140), st.floats(500, 1e6), st.floats(50, 7030),
       st.floats(800, 1e6), st.sampled_from(["low", "high", "both"]),
       st.sampled_from(["true", "false"]), st.booleans())
@settings(max_examples=80)
def test_limits_and_slew_hold_for_any_track(track, jv, ja, cv, ca, keep, invert, lookahead):
    rig = loads_rig(rig_text(jaw_v=jv, jaw_a=ja, corner_v=cv, corner_a=ca, keep=keep,
                             invert=invert))
    st_ = targets(rig, track, lookahead=lookahead)
    assert st_.channels == rig.names
    np.testing.assert_array_equal(st_.times, track.times)
    assert_safe(rig, st_.times, st_.values)


@given(tracks())
@settings(max_examples=40)
def test_shipped_rigs_are_safe_for_any_track(track):
    for name in ("sim-dynamixel", "maestro-skull"):
        rig = load_rig(name)
        assert_safe(rig, track.times, targets(rig, track).values)


def test_feasible_motion_passes_unchanged():
    rig = load_rig("sim-dynamixel")
    t = np.arange(301) / 100
    values = np.zeros((t.size, len(PARAMS)))
    values[:, INDEX["open_jaw"]] = 0.3 + 0.1 * np.sin(2 * np.pi * 0.5 * t)   # slow and small
    out = targets(rig, Track(t, values))
    jaw = rig.channel("jaw_open")
    np.testing.assert_allclose(out.column("jaw_open"),
                               jaw.to_servo(values[:, INDEX["open_jaw"]]), atol=1e-9)
    assert out.report["jaw_open"].slewed == 0 and out.report["jaw_open"].clamped == 0


def speech_like_jaw(rate: float = 100.0) -> tuple[Track, list[int]]:
    """Syllables: the jaw opens for a vowel, then snaps shut for a bilabial held 150 ms.
    Returns the track and the sample index of each closure onset (lips must be shut)."""
    t = np.arange(int(3.0 * rate) + 1) / rate
    jaw = np.zeros_like(t)
    for k, start in enumerate(np.arange(0.2, 2.6, 0.4)):
        jaw[(t >= start) & (t < start + 0.25)] = 0.8 if k % 2 == 0 else 0.6
    jaw = np.convolve(jaw, np.ones(3) / 3, mode="same")
    values = np.zeros((t.size, len(PARAMS)))
    values[:, INDEX["open_jaw"]] = jaw
    onsets = [i for i in range(1, t.size) if jaw[i] == 0 and jaw[i - 1] > 0]
    assert len(onsets) == 6
    return Track(t, values), onsets


def test_slow_jaw_lookahead_reaches_closures_on_time_where_clipping_is_late():
    # the jaw needs ~ 0.17 s for a full close, closures come 0.15 s after the opening peak
    rig = loads_rig(rig_text(jaw_v=2000, jaw_a=40000, keep="low"))
    track, onsets = speech_like_jaw()
    look = targets(rig, track)
    clip = targets(rig, track, lookahead=False)
    assert_safe(rig, look.times, look.values)
    closed = rig.channel("jaw_open").to_servo(0.0)
    idx = onsets
    # look-ahead: the jaw is shut at every closure onset
    np.testing.assert_allclose(look.column("jaw_open")[idx], closed, atol=0.5)
    # plain clipping is still on its way there
    late = clip.column("jaw_open")[idx] - closed
    assert np.all(late > 50), late
    # the reports say so, per key pose
    rl, rc = look.report["jaw_open"], clip.report["jaw_open"]
    closures_l = rl.key_kinds == "min"
    closures_c = rc.key_kinds == "min"
    assert closures_l.sum() >= len(onsets)
    assert np.all(rl.time_miss[closures_l] <= 1e-9)
    assert np.all(rl.amplitude_miss[closures_l] <= 0.5)
    assert np.all(rc.time_miss[closures_c][1:-1] >= 0.05)
    assert rc.worst_late_s >= 0.05
    # opening peaks give way (keep = "low"): reported as amplitude misses, not hidden
    peaks = rl.key_kinds == "max"
    assert peaks.any() and rl.amplitude_miss[peaks].max() > 10
    np.testing.assert_allclose(rl.amplitude_miss, np.abs(rl.key_desired - rl.key_achieved),
                               atol=1e-9)
    assert "jaw_open" in look.report.summary()


def test_keep_high_keeps_opening_peaks_instead():
    rig = loads_rig(rig_text(jaw_v=1200, jaw_a=40000, keep="high"))
    track, _ = speech_like_jaw()
    r = targets(rig, track).report["jaw_open"]
    peaks = r.key_kinds == "max"
    assert np.all(r.amplitude_miss[peaks] <= 0.5)
    assert r.amplitude_miss[~peaks].max() > 10     # now the closures give way


def test_clamps_are_reported():
    rig = loads_rig(rig_text(jaw_max=2300))
    t = np.arange(101) / 100
    values = np.zeros((t.size, len(PARAMS)))
    values[:, INDEX["open_jaw"]] = np.linspace(0, 1, t.size)
    out = targets(rig, Track(t, values))
    r = out.report["jaw_open"]
    want = rig.channel("jaw_open").to_servo(values[:, 0])
    assert r.clamped == int(np.count_nonzero(want > 2300))
    assert out.column("jaw_open").max() <= 2300


def test_track_columns_by_name_and_unknown_column():
    rig = loads_rig(rig_text())
    t = np.arange(10) / 100
    tr = Track(t, np.column_stack([np.full(10, 0.5)]), names=("open_jaw",))
    out = targets(rig, tr)
    assert out.column("jaw_open")[0] == pytest.approx(2290)
    with pytest.raises(Exception, match="not a lip parameter"):
        targets(rig, Track(t, np.zeros((10, 1)), names=("smile",)))


def test_slowed_plans_again_from_the_desired_path_at_a_fraction_of_the_slew():
    """The streamer's re-plan for a bus that proves only part of each frame: the same
    closures, on time, within the lower speed — as planning at that speed from the start."""
    rig = loads_rig(rig_text(jaw_v=2800, jaw_a=400000, keep="low"))  # the slew binds
    track, onsets = speech_like_jaw()
    full = targets(rig, track)
    assert full.desired is not None and full.desired.shape == full.values.shape
    slow = slowed(rig, full, 0.6)
    direct = targets(rig, track, speed=0.6)
    np.testing.assert_allclose(slow.values, direct.values, atol=1e-9)
    # its report is of the slower plan (what the poses got), as planning at that speed says
    rs, rd = slow.report["jaw_open"], direct.report["jaw_open"]
    assert slow.report.method == "lookahead" and rs.n_keys == rd.n_keys >= len(onsets)
    np.testing.assert_allclose(rs.key_achieved, rd.key_achieved, atol=1e-9)
    np.testing.assert_allclose(rs.time_miss, rd.time_miss, atol=1e-12)
    assert slow.report is not full.report
    dt = 1.0 / full.rate
    step = np.abs(np.diff(slow.values, axis=0))
    assert np.all(step <= 0.6 * rig.max_velocity * dt * (1 + 1e-9) + 1e-9)
    assert np.abs(np.diff(full.values, axis=0)).max(axis=0)[0] > 0.6 * 2800 * dt  # it had to
    closed = rig.channel("jaw_open").to_servo(0.0)
    np.testing.assert_allclose(slow.column("jaw_open")[onsets], closed, atol=0.5)
    # a track that never moves that fast is the track itself; a stored one (no desired
    # path) is planned from its values
    assert slowed(rig, full, 1.0) is full
    still = targets(rig, Track(track.times, np.zeros_like(track.values)))
    assert slowed(rig, still, 0.3) is still
    stored = ServoTrack(full.times, full.values, full.channels)
    again = slowed(rig, stored, 0.6)
    assert np.all(np.abs(np.diff(again.values, axis=0))
                  <= 0.6 * rig.max_velocity * dt * (1 + 1e-9) + 1e-9)
    with pytest.raises(ValueError, match="speed"):
        slowed(rig, full, 0.0)
    with pytest.raises(ValueError, match="speed"):
        targets(rig, track, speed=1.5)


def test_a_clause_cut_from_a_track_keeps_its_desired_path():
    rig = loads_rig(rig_text())
    track, _ = speech_like_jaw()
    full = targets(rig, track)
    part = full.from_time(1.0)
    np.testing.assert_allclose(part.desired, full.desired[100:], atol=1e-9)
    moved = full.retimed(full.times + 2.0)
    assert moved.desired is full.desired and moved.times[0] == pytest.approx(2.0)
