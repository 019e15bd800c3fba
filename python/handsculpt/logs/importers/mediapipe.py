"""MediaPipe hand landmarks (21 points, CSV or JSON, image or world coordinates) -> joints logs
(mediapipe21, mm).

CSV (recognised by a name ending in .csv): a header row, then one row per hand per frame.
Columns: ``time`` (seconds; time_scale=0.001 for milliseconds), optional ``handedness`` (MediaPipe's
label "Left"/"Right", any case; empty = not labelled), then ``x0,y0,z0,x1,...,z20`` (landmark k's
coordinates); other columns (a ``score``, a frame number) are ignored. Two hands in one frame are
two rows with the same time. Lines starting with '#' are comments.

JSON: a list of frames, or an object with a "frames" list (and optionally "image_size": [W, H],
which a frame's own "image_size" overrides: photos of several sizes).
A frame is the Tasks API HandLandmarkerResult as its JSON and Python forms name it:
``handedness`` (or ``handednesses``) [[{"categoryName" (or "category_name"), "score"}], ...] one
list per hand; ``landmarks`` (or ``hand_landmarks``) [[{"x", "y", "z"} x 21], ...] image
coordinates; ``worldLandmarks`` (or ``hand_world_landmarks``) the same in metres; the time as
``timestamp_ms`` / ``timestampMs`` (ms) or ``time`` (s). A frame without a time is frame k at
k / rate_hz s; a frame without a hand is skipped and counted (``frames_without_hand``).

Coordinates: "world" (MediaPipe's world landmarks: metres about the hand's centre) are scaled to
mm. "image" landmarks (x, y normalised to the image's width and height, z depth relative to the
wrist in about the width's scale) need image_size=(W, H): they become pixels (x W, y H, z W) and
then mm with one scale per hand for the whole recording, the one that makes the median
wrist-to-middle-knuckle length of that hand's frames the average adult's (`hand.BONES_MM` middle metacarpal, 64.6 mm,
or hand_length_mm). Both are x right, y down, z away from the camera: a right-handed frame, so
chirality survives. JSON takes world landmarks where a frame has them (coordinates=None).

Left and right (the `mirrored` option). MediaPipe labels a hand assuming the image was mirrored
(a selfie camera's view flipped): a real right hand, which a mirrored image shows as a left one,
is labelled "Right". mirrored=True (default, MediaPipe's own assumption): the label is the hand,
and the landmarks, mirrored like the image, are flipped back (x -> -x) so that their geometry is
that hand. mirrored=False (a camera image as taken, e.g. photos): the landmarks are the real
geometry and the label is the other hand. Either way the label is then checked against the
landmarks' chirality (finger curl): that catches a hand MediaPipe labelled wrongly, not a wrong
choice of `mirrored`, which no geometry can see (a mirrored right hand is a left hand in every
way; only the user knows whether the camera flipped its image).
"""

from __future__ import annotations

import csv
import io
import os

import numpy as np

from ...hand import BONES_MM
from ...rotations import MAX_COORDINATE
from ..format import GloveLog, LogFormatError, open_regular
from .joints_import import HANDS, check_hand, hand_logs, label_groups, load_json, order_logs

__all__ = ["WRIST_LINE", "import_mediapipe"]

WRIST_LINE = ("MediaPipe's wrist landmark 0 as given; column 0 2/3 of the way from it to each "
              "finger's MCP landmark (thumb: CMC, landmark 1)")
_LANDMARKS = 21
_COLUMNS = [f"{axis}{k}" for k in range(_LANDMARKS) for axis in "xyz"]
_OTHER = {"left": "right", "right": "left"}


def _label(path, where: str, number: int, text) -> str | None:
    """The hand a handedness label names, or None; an error names `where` and `number` ("line
    7", "frame 3"), put together only then (not for every valid row)."""
    if text in (None, ""):
        return None
    name = str(text).strip().lower()
    if name not in HANDS:
        raise LogFormatError(path, None, f"{where} {number}: handedness: expected 'Left' or "
                             f"'Right', got {str(text)[:40]!r}")
    return name


def _read_csv(path, time_scale: float) -> tuple:
    """(times (n,), points (n, 21, 3), labels [n], row line numbers (n,)) of a landmark CSV."""
    with open_regular(path) as handle:       # a FIFO or a device: refused, never read
        data = handle.read()
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise LogFormatError(path, data[:exc.start].count(b"\n") + 1, f"not UTF-8 text (byte "
                             f"{exc.start})") from None
    with io.StringIO(text, newline="") as handle:      # lines as open(newline="") gives them
        reader = csv.reader(line for line in handle if not line.lstrip().startswith("#"))
        try:
            names = [name.strip() for name in next(reader)]
        except StopIteration:
            raise LogFormatError(path, None, "no header row") from None
        except csv.Error as exc:
            raise LogFormatError(path, 1, f"not valid CSV: {exc}") from None
        missing = [c for c in ["time", *_COLUMNS] if c not in names]
        if missing:
            raise LogFormatError(path, 1, f"columns not in the header: {', '.join(missing[:6])}"
                                 f"{' ...' if len(missing) > 6 else ''} (expected time, "
                                 "handedness (optional), x0, y0, z0, ..., z20)")
        wanted = [names.index(c) for c in ["time", *_COLUMNS]]
        hand_i = names.index("handedness") if "handedness" in names else None
        cells, labels, lines = [], [], []
        try:
            for row in reader:
                if not any(cell.strip() for cell in row):
                    continue
                if len(row) < len(names):
                    raise LogFormatError(path, reader.line_num, f"{len(row)} columns, the header "
                                         f"has {len(names)}")
                cells.append([row[i] for i in wanted])
                labels.append(_label(path, "line", reader.line_num, row[hand_i])
                              if hand_i is not None else None)
                lines.append(reader.line_num)
        except csv.Error as exc:
            raise LogFormatError(path, reader.line_num, f"not valid CSV: {exc}") from None
    try:
        values = np.array(cells, dtype=np.float64).reshape(-1, 1 + 3 * _LANDMARKS)
    except ValueError:
        for row, line in zip(cells, lines):
            for name, text in zip(["time", *_COLUMNS], row):
                try:
                    float(text)
                except ValueError:
                    raise LogFormatError(path, line, f"column {name!r}: expected a number, got "
                                         f"{text[:40]!r}") from None
        raise
    # Landmarks within ±MAX_COORDINATE, so that no arithmetic on them overflows.
    bad = ~np.isfinite(values)
    bad[:, 1:] |= ~(np.abs(values[:, 1:]) <= MAX_COORDINATE)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise LogFormatError(path, lines[r], f"column {(['time', *_COLUMNS])[c]!r}: not finite"
                             + (f" or beyond ±{MAX_COORDINATE:g}" if c else ""))
    with np.errstate(over="ignore"):                # an infinite time is refused by hand_logs
        times = values[:, 0] * time_scale
    return times, values[:, 1:].reshape(-1, _LANDMARKS, 3), labels, np.array(lines)


def _hand_points(path, k: int, hand: int, value, what: str) -> np.ndarray:
    ok = isinstance(value, list) and len(value) == _LANDMARKS and all(
        isinstance(p, dict) and all(isinstance(p.get(a), (int, float))
                                    and not isinstance(p.get(a), bool) for a in "xyz")
        for p in value)
    points = np.array([[p["x"], p["y"], p["z"]] for p in value], dtype=np.float64) if ok else None
    if points is None or not (np.abs(points) <= MAX_COORDINATE).all():
        raise LogFormatError(path, None, f"frame {k}: {what}[{hand}]: expected {_LANDMARKS} "
                             f"landmarks {{x, y, z}} of finite numbers within "
                             f"±{MAX_COORDINATE:g}, got {str(value)[:60]}")
    return points


def _first(frame: dict, *keys):
    return next((frame[key] for key in keys if key in frame), None)


def _read_json(path, coordinates: str | None, rate_hz: float) -> tuple:
    """(times, points, labels, frame numbers, coordinates, frames without a hand, image sizes
    (one per hand found, None where the file gives none))."""
    value = load_json(path)
    frames, size = value, None
    if isinstance(value, dict):
        frames, size = value.get("frames"), value.get("image_size")
    if not isinstance(frames, list):
        raise LogFormatError(path, None, "expected a list of frames (or an object with a "
                             "'frames' list)")
    times, points, labels, numbers, sizes, kinds = [], [], [], [], [], set()
    without = 0
    for k, frame in enumerate(frames):
        if not isinstance(frame, dict):
            raise LogFormatError(path, None, f"frame {k}: expected an object")
        image = _first(frame, "landmarks", "hand_landmarks") or []
        world = _first(frame, "worldLandmarks", "hand_world_landmarks") or []
        use = coordinates or ("world" if world else "image")
        hands = world if use == "world" else image
        what = "worldLandmarks" if use == "world" else "landmarks"
        if not hands:
            without += 1
            continue
        if not isinstance(hands, list):
            raise LogFormatError(path, None, f"frame {k}: {what}: expected a list of hands, got "
                                 f"{str(hands)[:40]}")
        kinds.add(use)
        stamp, scale = _first(frame, "timestamp_ms", "timestampMs"), 1e-3
        if stamp is None:
            stamp, scale = frame.get("time"), 1.0
        if stamp is None:
            stamp, scale = k, 1.0 / rate_hz
        if isinstance(stamp, bool) or not isinstance(stamp, (int, float)):
            raise LogFormatError(path, None, f"frame {k}: time: expected a number, got "
                                 f"{str(stamp)[:40]}")
        categories = _first(frame, "handedness", "handednesses") or []
        if not isinstance(categories, list):
            raise LogFormatError(path, None, f"frame {k}: handedness: expected a list (one per "
                                 f"hand), got {str(categories)[:40]}")
        for h, landmarks in enumerate(hands):
            label = None
            if h < len(categories) and categories[h]:
                best = categories[h][0] if isinstance(categories[h], list) else categories[h]
                label = _label(path, "frame", k, _first(best, "categoryName", "category_name")
                               if isinstance(best, dict) else best)
            points.append(_hand_points(path, k, h, landmarks, what))
            times.append(stamp * scale)
            labels.append(label)
            numbers.append(k)
            sizes.append(frame.get("image_size", size))
    if len(kinds) > 1:
        raise LogFormatError(path, None, "some frames have world landmarks and some only image "
                             "landmarks: choose coordinates='image' to use image landmarks")
    return (np.array(times, dtype=np.float64), np.array(points).reshape(-1, _LANDMARKS, 3),
            labels, np.array(numbers), kinds.pop() if kinds else coordinates, without, sizes)


def _image_sizes(path, sizes: list, numbers: np.ndarray, what: str) -> np.ndarray:
    """(n, 2) widths and heights, each a positive finite pair, else a LogFormatError naming the
    first frame without one."""
    out = np.zeros((len(sizes), 2))
    for i, size in enumerate(sizes):
        try:
            width, height = (float(v) for v in size)
            if not (0 < width <= MAX_COORDINATE and 0 < height <= MAX_COORDINATE):
                raise ValueError
        except (TypeError, ValueError, OverflowError):
            raise LogFormatError(path, None, f"{what} {int(numbers[i])}: image coordinates need "
                                 f"image_size=(width, height) in pixels, got {str(size)[:40]}"
                                 ) from None
        out[i] = width, height
    return out


def _to_mm(path, points: np.ndarray, coordinates: str, sizes: np.ndarray | None,
           hand_length_mm: float) -> np.ndarray:
    if coordinates == "world":
        return points * 1000.0
    pixels = points * sizes[:, [0, 1, 0]][:, None, :]
    length = np.median(np.linalg.norm(pixels[:, 9] - pixels[:, 0], axis=-1))
    if not length > 0:
        raise LogFormatError(path, None, "image landmarks: the wrist and the middle knuckle "
                             "coincide, no hand size to scale by")
    with np.errstate(over="ignore", invalid="ignore"):   # a vast scale: refused by hand_logs
        return pixels * (hand_length_mm / length)


def import_mediapipe(path: str | os.PathLike, *, hand: str | None = None, split: bool = True,
                     coordinates: str | None = None, image_size=None, mirrored: bool = True,
                     hand_length_mm: float = BONES_MM["middle"][0], time_scale: float = 1.0,
                     rate_hz: float = 30.0) -> list[GloveLog]:
    """Reads MediaPipe hand landmarks into mediapipe21 joints logs (mm), one per hand and take,
    left first. coordinates: "world" or "image" (CSV default "world"; JSON: world landmarks where
    present); image_size (W, H) pixels for image coordinates (default: the JSON's); mirrored: whether the images were
    mirrored (MediaPipe's assumption, default True); hand_length_mm: the wrist-to-middle-MCP
    length image landmarks are scaled to; time_scale: CSV times to seconds; rate_hz: the rate of
    JSON frames without a time. See the module docstring."""
    declared = check_hand(hand)
    if coordinates not in (None, "world", "image"):
        raise ValueError(f"coordinates: expected 'world', 'image' or None, got {coordinates!r}")
    for name, number in (("hand_length_mm", hand_length_mm), ("time_scale", time_scale),
                         ("rate_hz", rate_hz)):
        if isinstance(number, bool) or not isinstance(number, (int, float)) or \
                not (np.isfinite(number) and number > 0):
            raise ValueError(f"{name}: expected a number > 0, got {number!r}")
    without = 0
    if os.fspath(path).lower().endswith(".csv"):
        times, points, labels, numbers = _read_csv(path, time_scale)
        coordinates = coordinates or "world"
        what, sizes = "line", [image_size] * len(times)
    else:
        times, points, labels, numbers, coordinates, without, sizes = _read_json(
            path, coordinates, rate_hz)
        what = "frame"
        if image_size is not None:
            sizes = [image_size] * len(times)
    if not len(times):
        raise LogFormatError(path, None, "no hand landmarks in the file")
    sizes = _image_sizes(path, sizes, numbers, what) if coordinates == "image" else None
    if not mirrored:
        labels = [_OTHER[label] if label else None for label in labels]
    # The geometry as the importer keeps it (mirrored images flipped back); scale does not
    # change chirality, so the grouping can look at it before scaling.
    flip = np.array([-1.0 if mirrored else 1.0, 1.0, 1.0])
    logs = []
    for label, rows in label_groups(labels, points * flip, "mediapipe21"):
        joints = _to_mm(path, points[rows], coordinates, None if sizes is None else sizes[rows],
                        hand_length_mm) * flip
        logs += hand_logs(path, fmt="mediapipe", device="MediaPipe Hands", layout="mediapipe21",
                          times=times[rows], joints=joints, frames=numbers[rows], hand=declared,
                          data_hand=label, wrist=WRIST_LINE, split=split, numbered=what,
                          extra={"coordinates": coordinates, "mirrored": bool(mirrored),
                                 "frames_without_hand": without})
    return order_logs(logs)
