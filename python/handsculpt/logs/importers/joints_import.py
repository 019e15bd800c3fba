"""What the joint importers (leap, webxr, mediapipe) share: turning one hand's frames, already
parsed into arrays, into joints GloveLogs that follow the importer interface (handedness chosen
and checked, header keys, takes), and reading a JSON file with errors that name it.

Handedness, in order of precedence: the user's declared hand ("declared"); the data's label
("data"); the majority chirality of the joints ("geometry", `handedness_check`); a right hand
("default", the joints logs' old assumption). A declared or labelled hand is checked against the
joints and warns `HandednessWarning` where they disagree.
"""

from __future__ import annotations

import json
import os

import numpy as np

from ...hands import HANDS
from ...hands import hand_option as check_hand  # the importers' name for it
from ...joint_layouts import check_layout, joints_to_grid
from ...rotations import MAX_COORDINATE
from ..format import FORMAT, MAX_TIME, ONE_HAND_VERSION, GloveLog, LogFormatError, check_regular
from ..takes import split_takes
from .handedness_check import check_handedness, geometry_handedness

__all__ = ["HANDS", "check_hand", "hand_logs", "label_groups", "load_json", "order_logs"]


def _json_int(text: str) -> int | float:
    """A JSON integer: an int, or a float past 18 digits (inf past float's range), so that an
    integer too long for Python's int parser or for float arithmetic is a number the finite
    checks refuse, not an OverflowError on the way."""
    return int(text) if len(text.lstrip("-")) <= 18 else float(text)


def load_json(path, text: str | None = None):
    """The JSON value of a file (or of `text` decoded from it), with a parse error as
    LogFormatError naming the file and line. Integers of more than 18 digits become floats."""
    try:
        if text is None:
            check_regular(path)          # a FIFO or a device: refused, never read
            with open(path, encoding="utf-8-sig") as handle:
                text = handle.read()
        return json.loads(text, parse_int=_json_int)
    except UnicodeDecodeError as exc:
        raise LogFormatError(path, None, f"not UTF-8 text (byte {exc.start})") from None
    except RecursionError:
        raise LogFormatError(path, None, "JSON nested too deeply") from None
    except json.JSONDecodeError as exc:
        raise LogFormatError(path, exc.lineno, f"not valid JSON: {exc.msg} (column "
                             f"{exc.colno})") from None


def _median_rate(times: np.ndarray) -> float | None:
    steps = np.diff(times)
    steps = steps[steps > 0]
    return float(1.0 / np.median(steps)) if len(steps) else None


def hand_logs(path, *, fmt: str, device: str, layout: str, times, joints, frames,
              hand: str | None, data_hand: str | None, wrist: str, split: bool,
              device_palm_normal=None, extra: dict | None = None,
              numbered: str = "frame") -> list[GloveLog]:
    """The logs (one per take) of one hand's frames.

    times (n,) seconds; joints (n, k, 3) mm in `layout`; frames (n,) the frames' numbers in the
    file, for messages; hand: the user's declared hand or None; data_hand: the file's label or
    None; wrist: the header's "wrist" line; device_palm_normal: (n, 3) or None (the chirality
    cue); numbered: "frame" (frames holds frame numbers) or "line" (line numbers of a text
    file). Values that are not finite or beyond the log limits are a LogFormatError naming the
    frame; with split False a time that steps back is one too.
    """
    def error(index: int, reason: str) -> LogFormatError:
        number = int(frames[index])
        if numbered == "line":
            return LogFormatError(path, number, reason)
        return LogFormatError(path, None, f"frame {number}: {reason}")

    check_layout(layout)
    times = np.asarray(times, dtype=np.float64).reshape(-1)
    joints = np.asarray(joints, dtype=np.float64)
    frames = np.asarray(frames)
    bad = ~np.isfinite(joints).all(axis=(1, 2)) | (np.abs(joints) > MAX_COORDINATE).any(axis=(1, 2))
    if bad.any():
        raise error(int(np.argmax(bad)), f"joint coordinates not finite or beyond "
                    f"±{MAX_COORDINATE:g} mm")
    bad = ~np.isfinite(times) | (np.abs(times) > MAX_TIME)
    if bad.any():
        k = int(np.argmax(bad))
        raise error(k, f"time {float(times[k])!r} s is not finite or beyond ±{MAX_TIME:g} s")
    back = np.flatnonzero(np.diff(times) < 0)
    if len(back) and not split:
        k = int(back[0]) + 1
        raise error(k, f"time {float(times[k])!r} s is before the previous {numbered}'s "
                    f"{float(times[k - 1])!r} s (import with splitting into takes to keep both)")
    grids = joints_to_grid(joints, layout) if len(joints) else np.zeros((0, 5, 5, 3))
    if hand is not None:
        handedness, source = hand, "declared"
    elif data_hand is not None:
        handedness, source = data_hand, "data"
    else:
        handedness = geometry_handedness(grids, device_palm_normal)
        source = "geometry" if handedness else "default"
        handedness = handedness or "right"
    if source in ("declared", "data"):
        check_handedness(path, grids, handedness, frames, source=source,
                         device_palm_normal=device_palm_normal, numbered=numbered,
                         stacklevel=4)
    header = {"format": FORMAT, "version": ONE_HAND_VERSION, "kind": "joints", "hand": handedness,
              "device": device,
              "joints": joints.shape[1], "layout": layout, "units": "mm",
              "rate_hz": _median_rate(times), "clock": "recording", "calibration": {},
              "hand_model": {"handedness": handedness},
              "source": {"format": fmt, "file": os.path.basename(os.fspath(path))},
              "handedness_source": source, "wrist": wrist, **(extra or {})}
    log = GloveLog(header=header, times=times, joints=joints, path=os.fspath(path))
    return split_takes(log)


def label_groups(labels, joints, layout: str) -> list[tuple[str | None, np.ndarray]]:
    """[(label, rows)]: the rows of each hand label ("left", "right"), then the unlabelled ones
    (label None), each in file order. Unlabelled rows (None or "") join the labelled hand that
    the majority chirality of their joints (n, k, 3) shows, where the file has that hand, so a
    hand whose label comes and goes stays one log."""
    labels = np.array([label or "" for label in labels], dtype="<U5")
    loose = np.flatnonzero(labels == "")
    if len(loose) and len(loose) < len(labels):
        guess = geometry_handedness(joints_to_grid(np.asarray(joints)[loose], layout))
        if guess is not None and (labels == guess).any():
            labels[loose] = guess
    groups = [(label, np.flatnonzero(labels == label)) for label in HANDS]
    groups.append((None, np.flatnonzero(labels == "")))
    return [(label, rows) for label, rows in groups if len(rows)]


def order_logs(logs: list[GloveLog]) -> list[GloveLog]:
    """Logs ordered by hand, left first, as the importer interface returns them; the sort is
    stable, so the logs of one hand keep their order (by group, then take)."""
    return sorted(logs, key=lambda log: log.header["hand_model"]["handedness"] != "left")
