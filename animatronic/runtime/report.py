"""The sync report: what was sent, how steadily, and how far the motion lagged the sound.

The audio-to-motion offset is measured, not assumed, twice:

- against the **speech** (``speech_offset``, the main figure): the utterance's own phoneme
  times — the middle of each bilabial (a run of adjacent bilabials is one closure, at the
  run's middle) against the middle of the jaw's physical closure there, the middle of each
  open vowel against the jaw's opening peak — so a plan misaligned with its audio shows;
- against the **plan** (``offset``): each key pose of the planned jaw track
  (:func:`calib.keys.channel_keys`) against when the mouth got there.

The physical motion is hw_sim's 1 kHz recorded position or the present position read back
from the servos (about 100 Hz; each held pose's ends are interpolated between samples).
Positive = the motion comes after the sound. ITU-R BT.1359 finds an offset detectable
outside +45 ms (sound early) / −125 ms (sound late).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from calib import Rig, ServoTrack
from calib.keys import channel_keys
from lipmodel import Phoneme
from lipmodel.fileio import atomic_write
from lipmodel.params import INDEX
from lipmodel.speech import load_visemes, phone_class
from lipmodel.speech.visemes import VisemeTable

from .stream import RunLog

#: ITU-R BT.1359 detectability thresholds [ms]: motion later than +45 or earlier than −125.
BT1359_WINDOW_MS = (-125.0, 45.0)
#: Samples within this fraction of the channel's planned travel of a pose belong to its
#: hold; plan and measurement use the same band, so a lag shifts both ends alike.
HOLD_TOL = 0.01
#: How far from the planned time the physical extremum is searched [s].
SEARCH_S = 0.15
#: A vowel is "open" (its middle is an opening peak of the jaw) when its viseme opens the
#: jaw at least this far (``open_jaw``; aa 0.45, ao 0.35, eh/ae 0.25) and does not glide.
OPEN_VOWEL_JAW = 0.25
#: How far from a phoneme's middle the physical closure / peak is searched [s] (and never
#: past half-way to the next pose of the same kind).
SPEECH_SEARCH_S = 0.08
#: Fewer poses than this give a median and the extremes but no percentiles.
MIN_POSES_FOR_PERCENTILES = 10
#: Read-back coarser than this cannot time a pose within a few ms, even interpolated [s].
MAX_READBACK_INTERVAL_S = 0.025
#: The summary line warns when the motion follows its plan but the two medians (against
#: the speech and against the plan) differ by more than this: the plan is off its audio.
PLAN_OFF_SPEECH_MS = 15.0


def _hold_span(x: np.ndarray, k: int, tol: float) -> tuple[int, int]:
    """First and last sample of the stretch around ``k`` within ``tol`` of ``x[k]``."""
    out = np.flatnonzero(np.abs(x - x[k]) > tol)
    i = int(np.searchsorted(out, k))
    return (int(out[i - 1]) + 1 if i > 0 else 0,
            int(out[i]) - 1 if i < out.size else x.size - 1)

#: What the report says an offset was measured from on a bus that cannot measure one (hobby
#: servos: the controller knows the pulse it sends, not where the horn is).
OPEN_LOOP_SOURCE = "open loop: the controller reports the pulses it sends, not the motion"
#: ... and where the bus reads nothing back at all (DMX).
OPEN_LOOP_NOTHING = "open loop: nothing is read back"


def _pose_time(t: np.ndarray, x: np.ndarray, k: int, tol: float) -> float:
    """Time of the pose at sample ``k``: the middle of the stretch
    around ``k`` within ``tol`` of ``x[k]``, each end interpolated where the path crosses
    that level between two samples (a held closure counts at its middle, a peak at its
    top). A lag shifts both ends of a hold alike, so the middle measures it best; the
    interpolation keeps a 100 Hz read-back to a fraction of its sample interval."""
    y = tol - np.abs(x - x[k])                            # >= 0 inside the band
    lo, hi = _hold_span(x, k, tol)

    def cross(a: int, b: int) -> float:  # y[a] < 0 <= y[b]: where y crosses 0
        return float(t[a] + (t[b] - t[a]) * (-y[a]) / (y[b] - y[a]))

    t_lo = float(t[lo]) if lo == 0 else cross(lo - 1, lo)
    t_hi = float(t[hi]) if hi == x.size - 1 else cross(hi + 1, hi)
    return 0.5 * (t_lo + t_hi)


def _hold_tol(plan: np.ndarray) -> float:
    return max(HOLD_TOL * float(np.ptp(plan)), 0.5)


def key_poses(times: np.ndarray, plan: np.ndarray, span: float) -> list[tuple[float, str]]:
    """Key poses of one planned channel — the planner's own (:func:`calib.keys.channel_keys`,
    the channel's limits spanning ``span``) away from the ends of the track: ``(audio
    time, "min" | "max")``, in time order, each at the middle of its hold."""
    keys = channel_keys(plan, span)
    tol = _hold_tol(plan)
    inner = (keys.start > 0) & (keys.end < plan.size - 1)
    return [(_pose_time(times, plan, int(k), tol), "max" if hi else "min")
            for k, hi in zip(keys.start[inner], keys.high[inner], strict=True)]


def measure_offsets(plan_t: np.ndarray, plan: np.ndarray, phys_t: np.ndarray,
                    phys: np.ndarray, span: float, phonemes: Sequence[Phoneme] = ()
                    ) -> list[dict[str, Any]]:
    """Offsets of the physical key poses against the planned ones on one channel.

    plan_t (T,), plan (T,): the planned servo track on audio time; phys_t (N,), phys (N,):
    the measured position, times already on audio time. Returns one dict per key pose:
    ``time`` (planned, s), ``kind``, ``phoneme`` (symbol at that time), ``offset_ms``.
    """
    phys_t, phys = np.asarray(phys_t, dtype=float), np.asarray(phys, dtype=float)
    # the line's own stretch: before it the mouth pre-rolls, after it rests at neutral, and
    # a hold that runs on into the rest is not the pose the plan has there
    ok = np.isfinite(phys) & (phys_t >= plan_t[0]) & (phys_t <= plan_t[-1])
    phys_t, phys = phys_t[ok], phys[ok]
    if phys.size < 3:
        return []
    tol = _hold_tol(plan)
    out = []
    poses = key_poses(plan_t, plan, span)
    for n, (t_ref, kind) in enumerate(poses):
        # search this pose's own stretch: half-way to its neighbours, at most SEARCH_S
        lo = max(t_ref - SEARCH_S, 0.5 * (poses[n - 1][0] + t_ref) if n else -np.inf)
        hi = min(t_ref + SEARCH_S,
                 0.5 * (t_ref + poses[n + 1][0]) if n + 1 < len(poses) else np.inf)
        sel = np.flatnonzero((phys_t >= lo) & (phys_t <= hi))
        if sel.size < 3 or sel[0] == 0 or sel[-1] == phys.size - 1:
            continue  # the window is not inside the measured trace
        seg = phys[sel]
        k = int(np.argmax(seg) if kind == "max" else np.argmin(seg))
        if k in (0, seg.size - 1):
            continue  # no extremum inside the window: the mouth never got there
        # the middle of the whole held pose, which may extend beyond the window
        t_phys = _pose_time(phys_t, phys, int(sel[k]), tol)
        sym = next((str(p.symbol) for p in phonemes if p.start <= t_ref < p.end), "")
        out.append({"time": round(float(t_ref), 4), "kind": kind, "phoneme": sym,
                    "offset_ms": round(1000.0 * (t_phys - t_ref), 2)})
    return out


@dataclass(frozen=True)
class SpeechPose:
    """Where the speech wants a jaw pose: ``time`` (audio s; a phoneme's or a bilabial
    run's middle), ``kind`` ``min`` (closure) or ``max`` (opening peak), ``phoneme`` (the
    symbols, e.g. ``"m b"``), searched within ``lo … hi``."""

    time: float
    kind: str
    phoneme: str
    lo: float
    hi: float


def is_open_vowel(symbol: str, table: VisemeTable | None = None) -> bool:
    """True for a vowel whose middle is an opening peak of the jaw: one target (not a
    diphthong, which peaks in its first half), whose viseme does not glide and opens the
    jaw at least :data:`OPEN_VOWEL_JAW` — decided by its features, in any language."""
    table = table or load_visemes()
    shape = table.shape(symbol)
    return (len(shape.visemes) == 1 and bool(shape.vowel[0])
            and table.glide[int(shape.visemes[0])] < 0
            and shape.targets[0, INDEX["open_jaw"]] >= OPEN_VOWEL_JAW)


def speech_poses(phonemes: Sequence[Phoneme], table: VisemeTable | None = None
                 ) -> list[SpeechPose]:
    """The jaw poses an utterance's own phoneme times ask for, in time order: one closure
    at the middle of each run of adjacent bilabials ("Bombay": m b; the lips stay shut
    across it) that is not next to a pause, one opening peak at the middle of each open
    vowel. Each is searched
    within :data:`SPEECH_SEARCH_S` of its time, never past half-way to the next pose of
    the same kind."""
    table = table or load_visemes()
    raw: list[tuple[float, str, str]] = []
    run: list[Phoneme] = []
    classes = [phone_class(p.symbol) for p in phonemes]
    after_pause = False

    def close_run(pause: bool) -> None:
        # a closure next to a pause (or an end of the line) merges with the lips' rest
        # there: it has no middle of its own, so it is not a pose to time
        if run and not (after_pause or pause):
            raw.append((0.5 * (run[0].start + run[-1].end), "min",
                        " ".join(p.symbol for p in run)))
        run.clear()

    for n, p in enumerate(phonemes):
        if classes[n] == "bilabial":
            if not run:
                after_pause = n == 0 or classes[n - 1] == "silence"
            run.append(p)  # the run goes on while bilabials follow each other
            continue
        close_run(classes[n] == "silence")
        if is_open_vowel(p.symbol, table):
            raw.append((p.centre, "max", p.symbol))
    close_run(True)
    raw.sort()
    out = []
    for kind in ("min", "max"):
        same = [r for r in raw if r[1] == kind]
        for n, (t, _, sym) in enumerate(same):
            lo = max(t - SPEECH_SEARCH_S, 0.5 * (same[n - 1][0] + t) if n else -np.inf)
            hi = min(t + SPEECH_SEARCH_S,
                     0.5 * (t + same[n + 1][0]) if n + 1 < len(same) else np.inf)
            out.append(SpeechPose(round(t, 6), kind, sym, lo, hi))
    return sorted(out, key=lambda q: q.time)


def measure_speech_offsets(poses: Sequence[SpeechPose], phys_t: np.ndarray,
                           phys: np.ndarray, tol: float, duration: float = np.inf
                           ) -> list[dict[str, Any]]:
    """Offsets of the physical jaw from the poses the speech asks for: for each, the
    extremum of the measured position (``phys_t`` (N,) audio time, ``phys`` (N,)) inside
    its window, timed at the middle of its hold (``tol`` units); a window not inside the
    trace (``0 … duration`` s), whose extremum lies on its edge (the mouth never got
    there) or whose hold runs into the trace's ends (the rest around the line) is skipped.
    Returns dicts ``time``, ``kind``, ``phoneme``, ``offset_ms``."""
    t, x = np.asarray(phys_t, dtype=float), np.asarray(phys, dtype=float)
    # the line's own stretch: before it the mouth pre-rolls, after it rests (closed)
    ok = np.isfinite(x) & (t >= 0.0) & (t <= duration)
    t, x = t[ok], x[ok]
    out = []
    for q in poses:
        sel = np.flatnonzero((t >= q.lo) & (t <= q.hi))
        if sel.size < 3 or sel[0] == 0 or sel[-1] == x.size - 1:
            continue
        seg = x[sel]
        k = int(np.argmax(seg) if q.kind == "max" else np.argmin(seg))
        if k in (0, seg.size - 1):
            continue
        k = int(sel[k])
        lo, hi = _hold_span(x, k, tol)
        if lo == 0 or hi == x.size - 1:
            continue  # held into the rest before or after the line: not this pose's
        t_phys = _pose_time(t, x, k, tol)
        out.append({"time": round(q.time, 4), "kind": q.kind, "phoneme": q.phoneme,
                    "offset_ms": round(1000.0 * (t_phys - q.time), 2)})
    return out


def offset_stats(offsets: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """mean/p50/p95/p99 of the offsets [ms] (p95/p99 of |offset|), and the BT.1359 check.
    With fewer than :data:`MIN_POSES_FOR_PERCENTILES` poses the percentiles are None and
    ``note`` says why (a "p99" of three poses would be one of them)."""
    ms = np.array([o["offset_ms"] for o in offsets], dtype=float)
    lo, hi = BT1359_WINDOW_MS
    if ms.size == 0:
        return {"count": 0, "mean_ms": None, "p50_ms": None, "p95_abs_ms": None,
                "p99_abs_ms": None, "bt1359_window_ms": [lo, hi], "inside_window": None,
                "note": "no poses measured"}
    a = np.abs(ms)
    few = ms.size < MIN_POSES_FOR_PERCENTILES
    return {"count": int(ms.size), "mean_ms": round(float(ms.mean()), 2),
            "p50_ms": round(float(np.median(ms)), 2),
            "p95_abs_ms": None if few else round(float(np.percentile(a, 95)), 2),
            "p99_abs_ms": None if few else round(float(np.percentile(a, 99)), 2),
            "max_abs_ms": round(float(a.max()), 2),
            "min_ms": round(float(ms.min()), 2), "max_ms": round(float(ms.max()), 2),
            "bt1359_window_ms": [lo, hi],
            "inside_window": round(float(np.mean((ms >= lo) & (ms <= hi))), 4),
            "note": (f"{ms.size} pose{'' if ms.size == 1 else 's'}: too few for "
                     f"percentiles (need {MIN_POSES_FOR_PERCENTILES})") if few else ""}


def jaw_channel(rig: Rig, plan: np.ndarray) -> int:
    """The channel the offset is measured on: the one driven by ``open_jaw``, else the
    channel with the most planned travel."""
    for k, c in enumerate(rig.channels):
        if "open_jaw" in c.source.params:
            return k
    return int(np.argmax(np.ptp(plan, axis=0)))


def jitter_stats(log: RunLog) -> dict[str, float | None]:
    late = np.array([x for x, a in zip(log.frame_late, log.frame_audio, strict=True)
                     if np.isfinite(a)], dtype=float)
    if late.size == 0:
        return {"p50_ms": None, "p99_ms": None, "max_ms": None}
    a = np.abs(late) * 1000.0
    return {"p50_ms": round(float(np.median(a)), 3),
            "p99_ms": round(float(np.percentile(a, 99)), 3),
            "max_ms": round(float(a.max()), 3)}


def telemetry_stats(log: RunLog) -> dict[str, Any]:
    """How densely the present position was read back: reads, misses, the median interval
    between position reads while streaming [ms] and their rate [Hz]."""
    t = np.asarray(log.telemetry_t, dtype=float)
    streamed = [ft for ft, a in zip(log.frame_t, log.frame_audio, strict=True)
                if np.isfinite(a)]
    if streamed and t.size:
        t = t[(t >= streamed[0]) & (t <= streamed[-1])]
    gaps = np.diff(t)
    span = float(t[-1] - t[0]) if t.size > 1 else 0.0
    return {"reads": len(log.telemetry_t), "misses": log.telemetry_misses,
            "interval_ms": round(1000.0 * float(np.median(gaps)), 2) if gaps.size else None,
            "rate_hz": round((t.size - 1) / span, 1) if span > 0 else None}


def _speech_section(phonemes: Sequence[Phoneme], physical: tuple[np.ndarray, np.ndarray]
                    | None, tol: float, duration: float, why_not: str
                    ) -> tuple[list[dict[str, Any]], str]:
    """The speech-referenced offsets, or none and the reason they cannot be measured."""
    if why_not:
        return [], why_not
    if not phonemes:
        return [], "no phoneme times for this line (nothing to measure against)"
    poses = speech_poses(phonemes)
    if not poses:
        return [], "the line has no bilabial and no open vowel"
    if physical is None:
        return [], "no physical motion was recorded or read back"
    return measure_speech_offsets(poses, *physical, tol, duration), ""


def plan_off_speech(speech: dict[str, Any], plan: dict[str, Any]) -> float | None:
    """How far the plan is off the speech [ms]: the speech figure's median less the plan
    figure's (the motion's own lag is in both); None when either has no poses."""
    if speech["p50_ms"] is None or plan["p50_ms"] is None:
        return None
    return round(speech["p50_ms"] - plan["p50_ms"], 2)


def build_report(*, log: RunLog, rig: Rig, servo_track: ServoTrack, audio_start: float,
                 audio_duration: float, rate: float, phonemes: Sequence[Phoneme] = (),
                 physical: tuple[np.ndarray, np.ndarray] | None = None,
                 physical_source: str = "", audio_name: str = "", text: str = "",
                 open_loop: bool = False, readback_is_motion: bool = True
                 ) -> dict[str, Any]:
    """The sync report as a JSON-ready dict.

    physical: ``(times (N,) on time.monotonic, positions (N, C) servo units)`` of the real
    motion; None uses the telemetry read back during the run — unless the bus is
    ``open_loop``, whose read-backs are at most the pulses it was sent (DMX reads nothing):
    then no offset is measured and ``measured_from`` says so. ``readback_is_motion`` False:
    a read-back that is the controller's own pulse, not the horn, cannot time the speech.
    """
    plan_t = np.asarray(servo_track.times, dtype=float)
    plan = np.asarray(servo_track.values, dtype=float)
    tel = telemetry_stats(log)
    tel["open_loop"] = open_loop
    why_not = ""
    if physical is None and open_loop:
        physical_source = OPEN_LOOP_SOURCE if log.telemetry_t else OPEN_LOOP_NOTHING
        why_not = physical_source
    elif physical is None:
        physical_source = physical_source or "present position read back"
        if log.telemetry_t:
            physical = (np.array(log.telemetry_t), np.vstack(log.telemetry_pos))
        if not readback_is_motion:
            why_not = ("the read-back is the controller's own pulse, not where the horn is "
                       "(hobby servos report no position)")
        elif tel["interval_ms"] is not None and \
                tel["interval_ms"] > 1000.0 * MAX_READBACK_INTERVAL_S:
            why_not = (f"the present position was read back only every "
                       f"{tel['interval_ms']:.0f} ms (needs <= "
                       f"{1000.0 * MAX_READBACK_INTERVAL_S:.0f} ms to time a pose)")
    offsets: list[dict[str, Any]] = []
    j = jaw_channel(rig, plan)
    jaw: tuple[np.ndarray, np.ndarray] | None = None
    if physical is not None and physical[0].size:
        jaw = (np.asarray(physical[0], dtype=float) - audio_start,
               np.asarray(physical[1], dtype=float)[:, j])
        offsets = measure_offsets(plan_t, plan[:, j], *jaw,
                                  float(rig.upper[j] - rig.lower[j]), phonemes)
    speech, reason = _speech_section(phonemes, jaw, _hold_tol(plan[:, j]),
                                     float(plan_t[-1]), why_not)
    sp, pl = offset_stats(speech), offset_stats(offsets)
    channel = log.channels[j] if log.channels else ""
    streamed = [a for a in log.frame_audio if np.isfinite(a)]
    return {
        "format": "animatronic-sync-report", "version": 1,
        "text": text,
        "rig": {"name": rig.name, "hash": rig.hash},
        "audio": {"output": audio_name, "start_monotonic": round(audio_start, 6),
                  "duration_s": round(audio_duration, 4)},
        # the phonemes of the audio as played (espeak-ng's times for this very synthesis,
        # which the next synthesis of the same text can miss by ~10 ms): what the speech
        # figure is measured against, for a plot or an independent check
        "phonemes": [{"symbol": p.symbol, "start": round(float(p.start), 5),
                      "end": round(float(p.end), 5)} for p in phonemes],
        # (rate_hz: the frames streamed per second; below the asked rate when the bus's
        # read-backs took most of each frame)
        "frames": {"rate_hz": rate / log.goal_every, "asked_rate_hz": rate,
                   "sent": log.frames_sent, "streamed": len(streamed),
                   "dropped": log.frames_dropped,
                   # the fraction of the slew limits the line was planned at for the bus
                   "planned_speed": round(float(log.speed), 3)},
        "jitter": jitter_stats(log),
        "lead_ms": {n: round(float(x) * 1000.0, 2)
                    for n, x in zip(log.channels, log.lead_s, strict=True)},
        "clamps": {n: int(x) for n, x in zip(log.channels, log.clamps, strict=True)},
        "telemetry": tel,
        "errors": list(log.errors),
        "reconnects": log.reconnects,
        "stalls": [{"at": round(a, 4), "s": round(b, 4)} for a, b in log.stalls],
        "end": {"reason": log.end_reason, "neutral_reached": log.neutral_reached,
                "torque_released": log.torque_released},
        "speech_offset": {"channel": channel, "measured_from": physical_source,
                          "reference": "phoneme times: bilabial middles → jaw closures, "
                                       "open-vowel middles → opening peaks",
                          **sp, "unavailable": reason,
                          "plan_off_speech_ms": plan_off_speech(sp, pl), "poses": speech},
        "offset": {"channel": channel, "measured_from": physical_source,
                   "reference": "planned key poses of the servo track",
                   **pl, "poses": offsets},
    }


def _offset_text(o: dict[str, Any]) -> str:
    if o["p50_ms"] is None:
        return "n/a" + (f" ({o['unavailable']})" if o.get("unavailable") else "")
    n = f"{o['count']} pose{'' if o['count'] == 1 else 's'}"
    spread = (f"p99 |{o['p99_abs_ms']:.1f}| ms, {n}" if o["p99_abs_ms"] is not None
              else f"{n}: too few for a p99")
    return f"{o['p50_ms']:+.1f} ms median ({spread})"


def summary_line(report: dict[str, Any]) -> str:
    """The one line every run prints: duration, frames, offset against the speech and
    against the plan, clamps."""
    f = report["frames"]
    clamps = sum(report["clamps"].values())
    if report["telemetry"].get("open_loop") and report["offset"]["p50_ms"] is None:
        off = "offset not measured (open loop)"
    else:
        off = f"offset {_offset_text(report['offset'])}"
        if "speech_offset" in report:
            off = (f"offset to speech {_offset_text(report['speech_offset'])}, to plan "
                   f"{_offset_text(report['offset'])}")
    line = (f"said {report['audio']['duration_s']:.2f} s: {f['sent']} frames at "
            f"{f['rate_hz']:g} Hz ({f['dropped']} dropped), {off}, {clamps} clamps")
    apart = report.get("speech_offset", {}).get("plan_off_speech_ms")
    if apart is not None and abs(apart) > PLAN_OFF_SPEECH_MS:
        line += f"; the plan is {apart:+.0f} ms off the speech"
    if report["reconnects"]:
        n = report["reconnects"]
        line += f"; port lost and back ({n} reconnect{'' if n == 1 else 's'})"
    if report["errors"]:
        line += f"; {len(report['errors'])} error(s): {report['errors'][0]}"
    return line


def write_report(path: str | Path, report: dict[str, Any]) -> Path:
    with atomic_write(path, "w", encoding="utf-8") as fh:
        json.dump(report, fh, indent=1)
        fh.write("\n")
    return Path(path)
