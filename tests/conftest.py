"""Shared pytest configuration: headless matplotlib, and seeded hypothesis profiles (a quieter
one on CI)."""

import os

import matplotlib
import pytest
from hypothesis import settings

matplotlib.use("Agg")
os.environ.setdefault("MPLBACKEND", "Agg")

# derandomize: every run tries the same examples (seeded), so a failure found once is found
# again, and CI never turns red on an example no earlier run tried
settings.register_profile("ci", deadline=None, max_examples=60, derandomize=True,
                          print_blob=True)
settings.register_profile("dev", deadline=None, max_examples=100, derandomize=True,
                          print_blob=True)
settings.load_profile("ci" if os.environ.get("CI") else "dev")


#: Test files that load both cores themselves, or hold the host's timing to a few ms: with
#: the tests on the real sound path, they are ``solo`` — the README's test command runs
#: them after the others, one at a time, on a machine doing nothing else.
SOLO = frozenset({
    "tests/animatronic/runtime/test_fault_matrix.py",     # 4 runs at a time
    "tests/animatronic/runtime/test_slew_on_wire.py",     # busy threads on both cores
    "tests/animatronic/runtime/test_slow_replies.py",     # jitter p99 within 3 ms
    "tests/animatronic/runtime/test_sync_report.py",      # median ±5 ms, p99 15 ms
    "tests/animatronic/runtime/test_stream_units.py",     # deadlines, stalls, CPU
    "tests/animatronic/runtime/test_clauses.py",          # the next part within 30 ms
    "tests/animatronic/show/test_timecode_play.py",       # within a frame, two hosts
    "tests/lipmodel/speech/test_languages.py",            # espeak-ng for every voice
})


def pytest_configure(config) -> None:
    config.addinivalue_line("markers", "solo: loads the machine or times it to a few ms: "
                                       "run with nothing else (-m solo, after -m 'not solo')")


def pytest_collection_modifyitems(items) -> None:
    """Under ``pytest -n 2 --dist loadgroup`` a test file runs whole on one worker (its
    module fixtures are made once), and every test on the real sound path runs on the
    same worker, one at a time: they share the sound server's sink and its monitor. Those,
    and the files in :data:`SOLO`, are marked ``solo``."""
    for item in items:
        sound = "sound_stack" in getattr(item, "fixturenames", ())
        path = item.nodeid.split("::")[0]
        item.add_marker(pytest.mark.xdist_group("sound" if sound else path))
        if sound or path in SOLO:
            item.add_marker(pytest.mark.solo)
