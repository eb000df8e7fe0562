"""``animatronic mic``: a microphone drives the mouth live — loudness → jaw, spectral
shape → rounding / spreading and lip opening, pauses → closed lips.

Optionally plays the voice on a speaker delayed by the rig's mechanical latency
(``--monitor-delay auto|MS``), so sound and motion land together. A level meter on
stderr (a terminal); one summary line at the end; Ctrl-C ends at neutral, torque off.
"""

from __future__ import annotations

import argparse
import math
import sys
import threading
from pathlib import Path

from calib import load_rig
from lipmodel.fileio import prepare_output
from lipmodel.speech.acoustic import load_acoustic_settings

from ..backends import open_bus
from ..cli import CommandError
from ..errors import EXIT_FAULT, EXIT_OK, EXIT_SIGINT, EXIT_SIGTERM
from ..live.mic import SESSION_ENDS, MicConfig, mic_summary, run_mic
from ..runtime import StreamConfig, exit_code
from ..runtime.report import write_report
from ..runtime.safety import stop_on_signals
from . import options


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("mic", help="a microphone drives the mouth live",
                       description=" ".join(__doc__.split("\n\n", 1)[0].split()))
    options.add_rig(p)
    p.add_argument("--input", metavar="DEVICE",
                   help="input device name or index (default: the system's default input)")
    p.add_argument("--gain-db", type=float, metavar="DB",
                   help="added to the input level (a quiet microphone wants +10 … +20)")
    p.add_argument("--gate-db", type=float, metavar="DB",
                   help="noise gate: quieter than this is silence (default -50 dBFS)")
    p.add_argument("--settings", type=Path, metavar="ACOUSTIC.toml",
                   help="acoustic settings (layout of lipmodel/data/acoustic.toml)")
    p.add_argument("--monitor-delay", metavar="auto|MS",
                   help="also play the voice on --audio, this much later (auto: the "
                        "pipeline plus the rig's jaw latency); use headphones")
    options.add_sound_output(p)
    options.add_frame_rate(p)
    options.add_port(p)
    p.add_argument("--seconds", type=float, metavar="S", help="stop after this long")
    p.add_argument("--report", type=Path, metavar="run.json", help="write the session report")
    p.add_argument("--meter", choices=("auto", "on", "off"), default="auto",
                   help="level meter on stderr (auto: when stderr is a terminal)")
    p.set_defaults(func=run)


def monitor_delay(text: str | None) -> float | str | None:
    """``--monitor-delay``: None, ``"auto"`` or seconds (given in ms)."""
    if text is None or text == "auto":
        return text
    try:
        ms = float(text)
    except ValueError:
        raise CommandError(f"expected auto or milliseconds, got {text!r}",
                           field="--monitor-delay") from None
    if not (math.isfinite(ms) and ms >= 0):
        raise CommandError(f"expected auto or milliseconds >= 0, got {text}",
                           field="--monitor-delay")
    return ms / 1000.0


def device(text: str | None) -> int | str | None:
    if text is None or text == "default":
        return None
    return int(text) if text.isdigit() else text


def run(args: argparse.Namespace) -> int:
    if args.seconds is not None and not (math.isfinite(args.seconds) and args.seconds > 0):
        raise CommandError(f"expected a positive number, got {args.seconds:g}",
                           field="--seconds")
    if args.report is not None:
        prepare_output(args.report)
    delay = monitor_delay(args.monitor_delay)
    if delay is not None and args.audio == "none":
        raise CommandError("--monitor-delay plays the voice on a sound device: give --audio "
                           "default or a device", field="--audio")
    overrides = {k: v for k, v in (("gain_db", args.gain_db), ("gate_db", args.gate_db))
                 if v is not None}
    settings = load_acoustic_settings(args.settings, **overrides)
    rig = load_rig(args.rig)
    rate = options.stream_rate(args.rate, rig)
    config = MicConfig(device=device(args.input), rate=rate, settings=settings,
                       monitor_delay=delay, monitor_device=device(args.audio),
                       seconds=args.seconds, stream=StreamConfig(rate=rate))
    meter = args.meter == "on" or (args.meter == "auto" and sys.stderr.isatty())
    stop = threading.Event()
    bus = open_bus(rig, port=args.port)
    try:
        with stop_on_signals(stop) as caught:
            bus.connect()
            result = run_mic(bus, rig, config, stop=stop, meter=meter)
    finally:
        bus.close()
    report = result.report
    log = result.log
    if caught or log.errors or log.end_reason not in SESSION_ENDS:
        code = exit_code(log, caught) or EXIT_FAULT
    else:
        code = EXIT_OK
    if caught:
        report["end"]["signal"] = int(caught[0])
    print(mic_summary(report))
    if args.report is not None:
        write_report(args.report, report)
    end = report["end"]
    if code == EXIT_FAULT:
        print(f"animatronic mic: ended early: {end['reason']}; mouth "
              f"{'at neutral' if end['neutral_reached'] else 'NOT confirmed at neutral'}, "
              f"torque {'released' if end['torque_released'] else 'NOT confirmed released'}",
              file=sys.stderr)
    elif code in (EXIT_SIGINT, EXIT_SIGTERM):
        print("animatronic mic: interrupted; mouth at neutral, torque released"
              if end["torque_released"] else "animatronic mic: interrupted", file=sys.stderr)
    return code
