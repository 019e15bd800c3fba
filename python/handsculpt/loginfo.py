"""`handsculpt info LOG...`: what a log holds, and whether it looks like a real hand.

    handsculpt info take1.hslog.gz take2.hslog.gz
    handsculpt info --json leap-grab.hslog.gz

Per log: duration, rate (the header's nominal rate and the median of the measured sample
intervals), samples, takes (the header's "take k of n", and the clock restarts in the times),
handedness and where it came from, kind, layout and units, the sensors given, range warnings
(handsculpt.joint_ranges: angle logs directly, glove logs through their calibration, joints logs
through the flexion angles their joints make) and the hand's size as the grid sees it: per finger
the length from the knuckle (grid column 1; the thumb's CMC) to the tip (column 4) along the
chain, the median over the samples, against the range of adult hands (ADULT_RANGE).

A two-hand log (HSLOG version 3) is described per hand, each as a one-hand log of that hand
(samples, duration, rate, takes, ranges, hand size), under the file's name and its hands.

`describe(log)` is the testable core: a plain dict (JSON as it is); `format_description` turns it
into the text the command prints.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import warnings
from typing import Any

import numpy as np

from .hand import BONES_MM, FINGERS, FINGERTIP_TISSUE_MM, SENSOR_NAMES, SENSORS_18, UNIT_MM
from .joint_layouts import joints_to_grid
from .joint_ranges import RANGE_MARGIN_DEG, check_ranges
from .logs import GloveLog, LogFormatError, Replay, read_hands
from .logs.format import TWO_HAND_VERSION, declared_hand
from .logs.takes import take_bounds

__all__ = ["ADULT_RANGE", "ADULT_SCALE", "add_arguments", "describe", "format_description",
           "grid_flexion", "hand_size", "model_finger_lengths", "run_from_args"]

# Samples turned into grids at a time (bounds the memory for long logs: 4096 grids are 2.4 MB).
_CHUNK = 4096


def model_finger_lengths(size: float = 1.0) -> dict[str, float]:
    """Knuckle (grid column 1) to tip (column 4) per finger of the hand model, mm: the bones
    past the knuckle and the fingertip's soft tissue; the thumb's column 1 is its CMC joint, so
    its metacarpal counts."""
    out = {}
    for finger in FINGERS:
        bones = BONES_MM[finger] if finger == "thumb" else BONES_MM[finger][1:]
        out[finger] = size * (sum(bones) + FINGERTIP_TISSUE_MM)
    return out


# The range of adult hands, as a factor on the hand model's average adult (Buryanov & Kotiuk's
# bones): hand lengths run from about 0.87 of the adult mean (a 5th-percentile woman's, 159 mm)
# to 1.13 (a 95th-percentile man's, 205 mm; Pheasant & Haslegrave, Bodyspace, British adults),
# and trackers place joints up to about a tenth differently from the bones' ends (landmarks on
# the skin, an estimated thumb CMC, the tip at the nail or the pad): 0.75-1.25 takes both. A
# length outside is a unit or layout mistake, or not a hand.
ADULT_SCALE = (0.75, 1.25)
ADULT_RANGE = {finger: (round(ADULT_SCALE[0] * mm), round(ADULT_SCALE[1] * mm))
               for finger, mm in model_finger_lengths().items()}

# Flexion angles read from a grid: (sensor, row, column of the joint); the angle is the one
# between the bone into that column and the bone out of it.
_GRID_FLEXION = (("thumb_mcp", 0, 2), ("thumb_ip", 0, 3),
                 *((f"{finger}_{joint}", row, col)
                   for row, finger in enumerate(FINGERS[1:], start=1)
                   for col, joint in ((1, "mcp"), (2, "pip"), (3, "dip"))))


def grid_flexion(grids: np.ndarray) -> tuple[np.ndarray, tuple[str, ...]]:
    """((m, 22) degrees, names given): the flexion angles hand grids (m, 5, 5, 3) make, in
    hand.SENSOR_NAMES order, for the range check of joints logs.

    Each is the unsigned angle between the bone into a joint and the bone out of it: a finger's
    MCP between column 0 -> 1 (the wrist -> knuckle line) and 1 -> 2, its PIP and DIP down the
    row, the thumb's MCP and IP between its columns 1 -> 2 -> 3 -> 4. Unsigned, so a
    hyperextended joint reads as flexed, and a finger's MCP includes its spread (a few
    degrees); the thumb's CMC rotation, abduction, the spreads, palm arch and wrist have no
    angle here (they hold 0 and are not named)."""
    grids = np.asarray(grids, dtype=np.float64)
    bones = np.diff(grids, axis=-2)                         # (m, 5, 4, 3): column c -> c + 1
    angles = np.zeros(grids.shape[:-3] + (len(SENSOR_NAMES),))
    for name, row, col in _GRID_FLEXION:
        into, out = bones[..., row, col - 1, :], bones[..., row, col, :]
        # atan2 of |a x b| and a . b: exact near 0° and 180°, where arccos loses half the digits.
        sine = np.linalg.norm(np.cross(into, out), axis=-1)
        angles[..., SENSOR_NAMES.index(name)] = np.degrees(
            np.arctan2(sine, np.sum(into * out, axis=-1)))
    return angles, tuple(name for name, _, _ in _GRID_FLEXION)


def _rates(times: np.ndarray, bounds: list[tuple[int, int]]) -> tuple[float, float | None]:
    """(duration: the takes' spans added, median rate over the intervals within takes that
    move forward, or None)."""
    duration = sum(float(times[stop - 1] - times[start]) for start, stop in bounds)
    steps = np.concatenate([np.diff(times[start:stop]) for start, stop in bounds] or [[]])
    steps = steps[steps > 0]
    return duration, (float(1.0 / np.median(steps)) if len(steps) else None)


def _handedness(header: dict) -> dict:
    hand = declared_hand(header)
    source = header.get("handedness_source")
    if hand is None:
        return {"hand": "right", "source": "default"}
    return {"hand": hand, "source": source or "header"}


def _checked_header(header: dict) -> tuple[dict, list[str]]:
    """The header fields info reads that a recording application wrote (rate_hz, take, takes,
    sensors_given), each None where it is missing or not what it should be; and a note naming
    each field that was not. Info still describes such a log: replay does not need them."""
    def number(value):
        return isinstance(value, (int, float)) and not isinstance(value, bool) and \
            bool(np.isfinite(value)) and value > 0

    def count(value):
        return isinstance(value, int) and not isinstance(value, bool) and value >= 1

    def names(value):
        return isinstance(value, list) and all(name in SENSOR_NAMES for name in value)

    fields, notes = {}, []
    for key, valid, expected in (("rate_hz", number, "a positive number"),
                                 ("take", count, "a positive integer"),
                                 ("takes", count, "a positive integer"),
                                 ("sensors_given", names, "a list of hand.SENSOR_NAMES")):
        value = header.get(key)
        if value is not None and not valid(value):
            notes.append(f"header: {key}: expected {expected} or null, got {value!r:.60}")
            value = None
        fields[key] = value
    return fields, notes


def _sensors_given(log: GloveLog, given: list[str] | None) -> list[str] | None:
    if given is not None:
        return list(given)
    if log.kind == "glove":
        return list(SENSOR_NAMES) if log.sensors == 22 else [SENSOR_NAMES[k] for k in SENSORS_18]
    return None


def _finger_lengths(grids: np.ndarray) -> np.ndarray:
    """(m, 5) knuckle (column 1) to tip (column 4) along each row of grids (m, 5, 5, 3)."""
    return np.linalg.norm(np.diff(grids[:, :, 1:], axis=2), axis=3).sum(axis=2)


def _grids(log: GloveLog, replay: Replay):
    """The log's samples as hand grids (mm), a chunk at a time; nothing for a log without a
    hand (a tracker log, joints of no layout)."""
    model, calibration = replay.hand()
    if log.kind == "tracker" or (log.kind == "joints" and not log.layout):
        return
    for start in range(0, len(log), _CHUNK):
        rows = slice(start, start + _CHUNK)
        if log.kind == "joints":
            yield joints_to_grid(log.joints[rows], log.layout) * UNIT_MM[log.units]
        elif log.kind == "angles":
            yield model.grid(log.angles[rows])
        else:
            yield model.grid(calibration.angles(log.raw[rows]))


def _measure(log: GloveLog, given: list[str] | None):
    """(finger lengths (n, 5) mm or None, (angles (n, 18 or 22), joints to check, what they
    are) for the range check or None). ValueError naming the log where its layout, units, hand
    model or calibration cannot be used."""
    name = log.path or "log"
    if log.units not in UNIT_MM:
        raise ValueError(f"{name}: units {log.units!r} are not one of {', '.join(UNIT_MM)}")
    replay = Replay(log)
    lengths, flexion = [], []
    try:
        for grids in _grids(log, replay):
            lengths.append(_finger_lengths(grids))
            if log.kind == "joints":
                flexion.append(grid_flexion(grids)[0])
        _, calibration = replay.hand()
    except LogFormatError:
        raise
    except ValueError as exc:
        raise ValueError(f"{name}: {exc}") from None
    checked = None
    if log.kind == "angles":
        checked = log.angles, given, "the log's angles"
    elif log.kind == "glove":
        checked = calibration.angles(log.raw), None, "the raw values through the calibration"
    elif flexion:
        checked = (np.concatenate(flexion), tuple(n for n, _, _ in _GRID_FLEXION),
                   "flexion angles of the joints (unsigned)")
    return (np.concatenate(lengths) if lengths else None), checked


def describe(log: GloveLog | str | os.PathLike) -> dict[str, Any]:
    """What `handsculpt info` reports of one log (a GloveLog, or a path read whole), as a plain
    dict; see the module docstring. ValueError (LogFormatError for the header) naming the file
    where its units, layout, hand model or calibration cannot be used. A two-hand log read from
    its path is {"file", "hands", "per_hand": {hand: what a one-hand log of it reports},
    "skipped_lines", "truncated"} (`describe_hands`)."""
    if not isinstance(log, GloveLog):
        logs = read_hands(log)
        first = next(iter(logs.values()))
        if first.header.get("version") == TWO_HAND_VERSION:
            return describe_hands(logs)
        log = first
    header, n = log.header, len(log)
    fields, notes = _checked_header(header)
    given = _sensors_given(log, fields["sensors_given"])
    bounds = take_bounds(log.times)
    duration, measured = _rates(log.times, bounds) if n else (0.0, None)
    out: dict[str, Any] = {
        "file": log.path, "kind": log.kind, "layout": log.layout, "units": log.units,
        "device": header.get("device"), "samples": n, "duration_s": duration,
        "rate_hz": {"nominal": fields["rate_hz"], "measured_median": measured},
        "takes": {"take": fields["take"], "of": fields["takes"],
                  "clock_restarts": max(len(bounds) - 1, 0)},
        "handedness": _handedness(header), "sensors_given": given,
        "poses": int(np.count_nonzero(log.has_pose)),
        "skipped_lines": log.skipped, "truncated": log.truncated,
        "range_check": None, "hand_size": None, "notes": notes,
    }
    if n == 0 or log.kind == "tracker":
        return out
    lengths, checked = _measure(log, given)
    if checked is not None:
        angles, joints, source = checked
        out["range_check"] = {
            "source": source, "margin_deg": RANGE_MARGIN_DEG,
            "joints": list(SENSOR_NAMES if joints is None else joints),
            "violations": [v.to_dict() for v in check_ranges(angles, joints)]}
    if lengths is not None:
        out["hand_size"] = _hand_size(lengths)
    return out


def describe_hands(logs: dict[str, GloveLog]) -> dict[str, Any]:
    """What `handsculpt info` reports of a two-hand log's hands {hand: GloveLog}: each hand as
    describe() reports a one-hand log, under the file's name, its hands and its damage (the
    file's, which every hand's log carries)."""
    first = next(iter(logs.values()))
    return {"file": first.path, "hands": list(logs),
            "per_hand": {hand: describe(log) for hand, log in logs.items()},
            "skipped_lines": first.skipped, "truncated": first.truncated}


def _hand_size(lengths: np.ndarray) -> dict[str, Any]:
    """Median knuckle-to-tip length per finger (mm) of lengths (n, 5), each against its adult
    range, and the median ratio to the hand model's average adult (a HandModel.size that
    fits)."""
    median = np.median(lengths, axis=0)
    model = model_finger_lengths()
    fingers = {}
    for row, finger in enumerate(FINGERS):
        lo, hi = ADULT_RANGE[finger]
        fingers[finger] = {"mm": float(median[row]), "adult_range_mm": [lo, hi],
                           "in_adult_range": bool(lo <= median[row] <= hi)}
    ratios = median / np.array([model[f] for f in FINGERS])
    return {"measure": "knuckle (grid column 1) to tip (column 4) along the chain, median",
            "fingers": fingers, "all_in_adult_range": all(f["in_adult_range"]
                                                          for f in fingers.values()),
            "size": float(np.median(ratios))}


def hand_size(log: GloveLog) -> dict[str, Any] | None:
    """describe()'s "hand_size" of a joints log, alone (no range check: import checks it on
    every log it writes); None for a log that is not joints of a known layout and units."""
    if len(log) == 0 or log.kind != "joints" or not log.layout or log.units not in UNIT_MM:
        return None
    lengths = [_finger_lengths(joints_to_grid(log.joints[start:start + _CHUNK], log.layout)
                               * UNIT_MM[log.units]) for start in range(0, len(log), _CHUNK)]
    return _hand_size(np.concatenate(lengths))


def _number(value: float | None, unit: str, digits: int = 4) -> str:
    return "none" if value is None else f"{value:.{digits}g} {unit}"


def format_description(info: dict[str, Any]) -> str:
    """The text `handsculpt info` prints for describe()'s dict: for a two-hand log, the file and
    its hands, then each hand's description indented under it."""
    if "per_hand" in info:
        name = info["file"] or "(log in memory)"
        lines = [f"{name}: a two-hand log ({', '.join(info['hands'])})"]
        for hand, one in info["per_hand"].items():
            lines.append(f"  {hand} hand")
            lines += ["  " + line for line in format_description(one).split("\n")[1:]
                      if not line.startswith("  damage")]      # the file's, said once below
        if info["skipped_lines"] or info["truncated"]:
            lines.append(_damage(info))
        return "\n".join(lines)
    kind = info["kind"] + (f" ({info['layout']})" if info["layout"] else "")
    lines = [info["file"] or "(log in memory)",
             f"  kind       {kind}, units {info['units']}, device {info['device'] or 'unknown'}"]
    rate = info["rate_hz"]
    lines.append(f"  samples    {info['samples']} over {info['duration_s']:.4g} s at "
                 f"{_number(rate['measured_median'], 'Hz')} (median interval; nominal "
                 f"{_number(rate['nominal'], 'Hz')})")
    takes = info["takes"]
    take = f"take {takes['take']} of {takes['of']}" if takes["take"] else "no take in the header"
    restarts = takes["clock_restarts"]
    lines.append(f"  takes      {take}; {restarts or 'no'} clock restart"
                 f"{'' if restarts == 1 else 's'} in the times")
    hand = info["handedness"]
    lines.append(f"  hand       {hand['hand']} (source: {hand['source']}); "
                 f"{info['poses']} sample(s) with a wrist pose")
    given = info["sensors_given"]
    if given is not None:
        lines.append(f"  sensors    {len(given)} of {len(SENSOR_NAMES)} given"
                     + (f": {', '.join(given)}" if len(given) < len(SENSOR_NAMES) else ""))
    check = info["range_check"]
    if check is None:
        lines.append("  ranges     not checked (no joint angles in this log)")
    else:
        found = check["violations"]
        lines.append(f"  ranges     {len(found) or 'no'} joint{'' if len(found) == 1 else 's'} "
                     f"outside (±{check['margin_deg']:g}° margin; {len(check['joints'])} "
                     f"checked, from {check['source']})")
        for v in found:
            lo, hi = v["range"]
            lines.append(f"             {v['joint']}: {v['count']} frame(s) outside {lo:g}..{hi:g}"
                         f"°, first at frame {v['first_frame']}, recorded "
                         f"{v['low']:.4g}..{v['high']:.4g}°")
    size = info["hand_size"]
    if size is None:
        lines.append("  hand size  none (no hand grid in this log)")
    else:
        verdict = "every finger in the adult range" if size["all_in_adult_range"] else \
            "NOT every finger in the adult range"
        lines.append(f"  hand size  {size['size']:.3g} x the average adult; {verdict}")
        figures = ", ".join(f"{finger} {f['mm']:.1f}" + ("" if f["in_adult_range"] else
                                                         f" (adult {f['adult_range_mm'][0]}-"
                                                         f"{f['adult_range_mm'][1]})")
                            for finger, f in size["fingers"].items())
        lines.append(f"             {figures} mm (knuckle to tip, median)")
    for note in info["notes"]:
        lines.append(f"  note       {note}")
    if info["skipped_lines"] or info["truncated"]:
        lines.append(_damage(info))
    return "\n".join(lines)


def _damage(info: dict[str, Any]) -> str:
    return (f"  damage     {info['skipped_lines']} malformed line(s) skipped"
            + ("; the file is cut off" if info["truncated"] else ""))


def _plain(value: Any) -> Any:
    """value with every float that JSON cannot hold (NaN, infinities) as None."""
    if isinstance(value, float):
        return value if np.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("logs", nargs="+", metavar="LOG", help="logs (HSLOG, .gz too)")
    parser.add_argument("--json", action="store_true",
                        help="print one JSON list, an object per log, instead of text")


def run_from_args(args: argparse.Namespace) -> int:
    """Describes each log; a log that cannot be read is named on stderr and the others still
    described. 0 when every log was described, 1 otherwise."""
    described, failed = [], 0
    for path in args.logs:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                info = describe(path)
            except (OSError, ValueError) as exc:
                reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
                if not isinstance(exc, LogFormatError) and not reason.startswith(str(path)):
                    reason = f"{path}: {reason}"
                print(f"handsculpt info: {reason}", file=sys.stderr)
                failed += 1
                continue
        info["warnings"] = [str(w.message) for w in caught]
        described.append(info)
        if not args.json:
            print(format_description(info))
            for note in info["warnings"]:
                print(f"  warning    {note}")
    if args.json:
        print(json.dumps(_plain(described), indent=1, allow_nan=False))
    return 1 if failed else 0
