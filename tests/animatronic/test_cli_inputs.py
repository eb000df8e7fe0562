"""Bad input to the runtime's commands: one line naming the field or file, exit 2, nothing
started or written."""

import subprocess
import sys

import pytest

from animatronic.cli import main


def one_line(capsys) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err


@pytest.mark.parametrize(("spec", "words"), [
    ("smile:2", ["smile", "0 … 1"]),
    ("grin", ["grin", "expected one of"]),
    ("smile:lots", ["NAME[:AMOUNT]"]),
])
def test_say_and_record_share_the_expression_spelling(capsys, tmp_path, spec, words):
    for argv in (["say", "Hi.", "--audio", "none", "--expression", spec],
                 ["record", "Hi.", "-o", str(tmp_path / "show"), "--expression", spec]):
        assert main(argv) == 2
        err = one_line(capsys)
        for w in words:
            assert w in err
    assert not (tmp_path / "show").exists()


def test_record_into_an_unwritable_place_names_the_folder(capsys):
    assert main(["record", "Hi.", "-o", "/proc/show"]) == 2
    err = one_line(capsys)
    assert "/proc/show:" in err and ".tmp" not in err


def test_sim_refuses_an_unwritable_recording_before_it_starts():
    r = subprocess.run([sys.executable, "-m", "animatronic", "sim", "--record", "/proc/x.npz"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert "PORT" not in r.stdout                 # no simulator was started
    assert r.stderr.count("\n") == 1 and "/proc/x.npz" in r.stderr


def test_every_commands_help_says_what_it_does_in_whole_sentences():
    """`animatronic COMMAND --help` opens with a description that ends a sentence (a
    docstring's first line alone once cut `mic`'s mid-phrase)."""
    from animatronic.cli import build_parser

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    for name, p in sub.choices.items():
        d = (p.description or "").strip()
        assert d and d.rstrip("`").endswith((".", ")")), (name, d)
