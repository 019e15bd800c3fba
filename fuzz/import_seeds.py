"""Seeds of the importers' fuzz corpora (fuzz/import_targets.py), for fuzz/seeds.py: a few frames
cut from the shared recordings in tests/data/recordings (the Leap playback files and the WebXR
poses), the MediaPipe landmarks made from those poses, and the angle and column maps of the
angles target with damaged variants. Numbers are rounded to keep each seed a few KB.
"""

from __future__ import annotations

import json
from pathlib import Path

from handsculpt.logs.importers.lzstring import decompress_from_base64

from fuzz.import_targets import ANGLE_MAP, ANGLES_CSV
from fuzz.lzcompress import compress_to_base64

RECORDINGS = Path(__file__).resolve().parent.parent / "tests" / "data" / "recordings"
# WebXR joint indices of MediaPipe's 21 landmarks: the wrist, the thumb's four, then each finger
# without its metacarpal joint (MediaPipe's MCP, PIP, DIP, tip are WebXR's proximal to tip).
_MEDIAPIPE_FROM_WEBXR = [0, 1, 2, 3, 4, 6, 7, 8, 9, 11, 12, 13, 14, 16, 17, 18, 19, 21, 22, 23, 24]
_LEAP_HAND_KEYS = ("id", "type", "palmNormal", "direction", "palmPosition")
_LEAP_FINGER_KEYS = ("handId", "type", "tool", "mcpPosition", "pipPosition", "dipPosition",
                     "tipPosition")


def _rounded(value, digits: int = 1):
    if isinstance(value, float):
        return round(value, digits)
    if isinstance(value, list):
        return [_rounded(v, digits) for v in value]
    if isinstance(value, dict):
        return {k: _rounded(v, digits) for k, v in value.items()}
    return value


def _dumps(value) -> bytes:
    return json.dumps(value, separators=(",", ":")).encode()


def _leap_frames(name: str, count: int) -> list[dict]:
    """The first `count` hand frames of a shared Leap recording, with the fields the importer
    reads (palm normal and direction to 3 decimals, positions to 1)."""
    text = (RECORDINGS / "leap-playback" / f"{name}.json.lz").read_text()
    frames = json.loads(decompress_from_base64(text))["frames"][1:1 + count]
    out = []
    for frame in frames:
        hands = [{k: _rounded(h[k], 3) for k in _LEAP_HAND_KEYS} for h in frame["hands"]]
        fingers = [{k: _rounded(p[k]) for k in _LEAP_FINGER_KEYS} for p in frame["pointables"]]
        out.append({"timestamp": frame["timestamp"], "hands": hands, "pointables": fingers})
    return out


def _leap_seeds() -> dict[str, bytes]:
    wave, grab = _leap_frames("wave", 2), _leap_frames("grab", 1)
    left = json.loads(json.dumps(grab[0]))
    left["hands"][0]["type"] = "left"
    left["hands"][0]["wristPosition"] = [0.0, 150.0, 60.0]
    plain = _dumps({"metadata": {"formatVersion": 1}, "frames": wave})
    return {
        "seed-wave.json": plain,
        "seed-wave.json.lz": compress_to_base64(plain.decode()).encode(),
        "seed-two-hands-list.json": _dumps([{"timestamp": 5, "hands": []},
                                            {**grab[0], "hands": grab[0]["hands"] + left["hands"],
                                             "pointables": grab[0]["pointables"]
                                             + left["pointables"]}]),
        "seed-restart.json": _dumps({"frames": [wave[1], wave[0]]}),
    }


def _lzstring_seeds() -> dict[str, bytes]:
    real = (RECORDINGS / "leap-playback" / "wave.json.lz").read_bytes()
    return {
        "seed-text.lz": compress_to_base64("hello hello hello, world " * 8).encode(),
        "seed-wide.lz": compress_to_base64("\u00e9\u20ac\U0001f600 mm \u00b5s" * 4).encode(),
        "seed-repeat.lz": compress_to_base64("a" * 1500).encode(),
        "seed-real-cut.lz": real[:1200],
    }


def _poses(side: str, count: int) -> list[dict]:
    poses = json.loads((RECORDINGS / "webxr-poses" / f"poses-{side}.json").read_text())
    return [{"handedness": p["handedness"], "time": p["time"],
             "jointPositions": p["jointPositions"]} for p in poses[:count]]


def _webxr_seeds() -> dict[str, bytes]:
    left, right = _poses("left", 2), _poses("right", 2)
    stream = [{**p, "time": 1000.0 + 11.1 * k} for k, p in enumerate(left)]
    metres = [[[round(c / 1000.0, 4) for c in point] for point in p["jointPositions"]]
              for p in right]
    return {
        "seed-poses-left.json": _dumps(left),
        "seed-stream-restart.json": _dumps(stream + [{**left[0], "time": 5.0}]),
        "seed-object-metres.json": _dumps({"units": "m", "handedness": "right",
                                          "frames": [{"joints": m} for m in metres]}),
        "seed-bare-openxr.json": _dumps([[[0, 0, 0]] + right[0]["jointPositions"]]),
    }


def _landmarks(side: str, count: int) -> list[tuple[float, str, list]]:
    """(time ms, "Left"/"Right", 21 [x, y, z] in metres) of the first WebXR poses."""
    return [(p["time"], p["handedness"].title(),
             [[round(c / 1000.0, 4) for c in p["jointPositions"][k]]
              for k in _MEDIAPIPE_FROM_WEBXR]) for p in _poses(side, count)]


def _mediapipe_json_seeds() -> dict[str, bytes]:
    def frame(k, t, label, points, key):
        return {"timestamp_ms": 33 * k, key: [[dict(zip("xyz", p)) for p in points]],
                "handedness": [[{"categoryName": label, "score": 0.9}]]}
    hands = _landmarks("right", 2) + _landmarks("left", 1)
    world = [frame(k, *h, "worldLandmarks") for k, h in enumerate(hands)]
    image = [{**frame(k, t, label, [[0.5 + x, 0.5 - y, z] for x, y, z in pts], "landmarks"),
              "image_size": [640, 480]} for k, (t, label, pts) in enumerate(hands)]
    return {
        "seed-world.json": _dumps(world),
        "seed-image.json": _dumps({"frames": image[:2] + [{"landmarks": []}],
                                   "image_size": [640, 480]}),
        "seed-tasks-names.json": _dumps([{"time": 0.5, "hand_world_landmarks":
                                          world[0]["worldLandmarks"],
                                          "handednesses": [{"category_name": "Left"}]}]),
    }


def _mediapipe_csv_seeds() -> dict[str, bytes]:
    columns = [f"{axis}{k}" for k in range(21) for axis in "xyz"]

    def rows(hands, labelled: bool) -> bytes:
        head = ["time", *(["handedness"] if labelled else []), *columns]
        lines = [",".join(head)]
        for k, (_, label, points) in enumerate(hands):
            cells = [f"{0.033 * k:.3f}", *([label] if labelled else [])]
            lines.append(",".join(cells + [f"{c:g}" for p in points for c in p]))
        return ("\n".join(lines) + "\n").encode()
    right, left = _landmarks("right", 2), _landmarks("left", 2)
    return {
        "seed-labelled.csv": rows(right + left[:1], True),
        "seed-unlabelled.csv": rows(left, False),
        "seed-comment-restart.csv": b"# mediapipe\n" + rows(right[::-1] + right, True),
    }


def _angles_seeds() -> dict[str, bytes]:
    return {
        "seed-angles.csv": ANGLES_CSV,
        "seed-angle-map.json": ANGLE_MAP,
        "seed-column-map.json": b'{"time": "t", "time_scale": 0.001, "sensors": ["s0", "s1"],'
                                b' "quaternion": ["qw", "qx", "qy", "qz"]}',
        "seed-map-calibration.json": b'{"time": "t", "units": "raw", "calibration": '
                                     b'"fixed-map.json", "sensors": {"wrist_yaw": "s0"},'
                                     b' "delimiter": ";"}',
    }


IMPORT_SEEDS = {
    "lzstring": _lzstring_seeds,
    "leap": _leap_seeds,
    "webxr": _webxr_seeds,
    "mediapipe_json": _mediapipe_json_seeds,
    "mediapipe_csv": _mediapipe_csv_seeds,
    "angles": _angles_seeds,
}
