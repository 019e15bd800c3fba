"""The camera tracker's per-frame cost on a clip made from the shared hand photos, stage by stage:
frame read (OpenCV, from an MJPG file), MediaPipe's hand landmarker (looking for two hands, as
the tracker does), the pinhole placement, the
One Euro filter and the OSC send (to an OscHand listening on loopback, as the add-on's is), then
the whole loop's throughput. The landmarker and the whole loop are measured twice, passes
alternating in one run so that both see the same machine: as it was (one MediaPipe landmarker,
palm detection on every frame with one hand in view) and as it is (`camera.landmarker`: palm
detection only when fewer hands are tracked than looked for). rows() returns the rows for
scripts/bench.py's table; run alone it prints them.

Needs the camera part (scripts/setup: mediapipe, OpenCV, the hand model) and handsculpt.camera;
without them rows() gives one row that says what is missing.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
PHOTOS = ROOT.parent / "shared" / "data" / "hand-photos"
if not PHOTOS.is_dir():
    PHOTOS = Path("/work/shared/data/hand-photos")
# The clip: every photo letterboxed into one frame size and held for HOLD frames at FPS.
SIZE = (640, 480)
HOLD = 10
FPS = 30.0
# Passes over the clip for each landmarker, alternating: 5 x 80 frames each, a stable median.
ROUNDS = 5
# The Landmarker's options in each pass: search_every None is the old single landmarker.
MODES = {"before": {"search_every": None}, "now": {}}


def _clip(path: Path) -> int:
    """Writes the photo clip (MJPG .avi); returns its frame count."""
    import cv2

    photos = sorted(PHOTOS.glob("*.jpg"))
    if not photos:
        raise FileNotFoundError(f"{PHOTOS}: no hand photos")
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), FPS, SIZE)
    if not writer.isOpened():
        raise OSError(f"{path}: OpenCV cannot write MJPG video")
    width, height = SIZE
    for photo in photos:
        image = cv2.imread(str(photo))
        scale = min(width / image.shape[1], height / image.shape[0])
        w, h = int(image.shape[1] * scale), int(image.shape[0] * scale)
        frame = np.zeros((height, width, 3), np.uint8)
        x, y = (width - w) // 2, (height - h) // 2
        frame[y:y + h, x:x + w] = cv2.resize(image, (w, h), interpolation=cv2.INTER_AREA)
        for _ in range(HOLD):
            writer.write(frame)
    writer.release()
    return len(photos) * HOLD


def _missing() -> str | None:
    try:
        from handsculpt.camera import find_model, require_packages

        require_packages()
        find_model()
    except (ImportError, FileNotFoundError) as exc:
        return str(exc)
    return None


def measure(rounds: int = ROUNDS) -> dict:
    """{mode: the seconds per frame of each stage (lists, one entry per frame where the stage
    ran), the frames, the frames with a hand found and the loops' wall time}, MODES' modes, over
    `rounds` passes of each, alternating."""
    with tempfile.TemporaryDirectory() as tmp:
        clip = Path(tmp) / "photos.avi"
        frames = _clip(clip)
        results = {mode: {"stages": {}, "frames": 0, "detected": 0, "wall": 0.0}
                   for mode in MODES}
        for _ in range(rounds):
            for mode, options in MODES.items():
                one = _measure_pass(clip, options)
                total = results[mode]
                for name, times in one["stages"].items():
                    total["stages"].setdefault(name, []).extend(times)
                total["frames"] += frames
                total["detected"] += one["detected"]
                total["wall"] += one["wall"]
    return results


def _measure_pass(clip: Path, options: dict) -> dict:
    """One pass over the clip: the seconds per frame of each stage, the frames with a hand
    found, the loop's wall time."""
    from handsculpt.camera import OneEuroFilter, place_hand
    from handsculpt.camera.frames import FrameReader
    from handsculpt.camera.landmarker import Landmarker
    from handsculpt.camera.placement import reference_length_mm
    from handsculpt.devices.osc import OscHand, OscSender

    stages: dict[str, list[float]] = {"read": [], "landmarker": [], "placement": [],
                                      "filter": [], "osc send": [], "frame": []}
    with OscHand(port=0) as receiver:
        receiver.wait_listening(2.0)
        smoothing = OneEuroFilter()
        reference = reference_length_mm(1.0)
        detected = 0
        # Two hands, as the tracker looks for (camera.source: even when it follows one).
        with FrameReader(video=clip) as reader, Landmarker(hands=2, **options) as landmarker, \
                OscSender(port=receiver.port) as sender:
            loop_start = time.perf_counter()
            while True:
                t0 = time.perf_counter()
                frame = reader.read()
                if frame is None:
                    break
                t1 = time.perf_counter()
                detections = landmarker.detect(frame.rgb, frame.time)
                t2 = time.perf_counter()
                stages["read"].append(t1 - t0)
                stages["landmarker"].append(t2 - t1)
                placed = None
                if detections:
                    detected += 1
                    d = detections[0]
                    placed = place_hand(d.world, d.image, (frame.rgb.shape[1],
                                                           frame.rgb.shape[0]),
                                        skeleton_mm=reference)
                    t3 = time.perf_counter()
                    stages["placement"].append(t3 - t2)
                if placed is not None:
                    t3 = time.perf_counter()
                    joints = smoothing.filter(frame.time, placed)
                    t4 = time.perf_counter()
                    sender.send_joints(joints, "mediapipe21")
                    t5 = time.perf_counter()
                    stages["filter"].append(t4 - t3)
                    stages["osc send"].append(t5 - t4)
                stages["frame"].append(time.perf_counter() - t0)
            wall = time.perf_counter() - loop_start
    return {"stages": stages, "detected": detected, "wall": wall}


def rows(fmt, rounds: int = ROUNDS) -> list[tuple[str, ...]]:
    missing = _missing()
    if missing is not None:
        return [("camera tracker: not measured", "—", "", "", "—", missing[:120], "")]
    results = measure(rounds)
    photos = len(sorted(PHOTOS.glob("*.jpg")))
    label = f"{photos} photos x {HOLD} frames, {SIZE[0]}x{SIZE[1]}, {rounds} passes"
    out = []
    for name in ("read", "placement", "filter", "osc send"):
        times = results["now"]["stages"][name]
        if times:
            out.append((f"camera tracker: {name}, per frame", "—", "", "",
                        fmt(float(np.median(times))),
                        f"p95 {fmt(float(np.percentile(times, 95)))} over {len(times)} frames",
                        ""))
    what = {"before": "palm detection on every frame with one hand in view (before)",
            "now": "palm detection only when fewer hands are tracked than looked for (now)"}
    for mode in ("before", "now"):
        result = results[mode]
        times = result["stages"]["landmarker"]
        out.append((f"camera tracker: landmarker, two hands looked for, {what[mode]}", "—", "",
                    "≤ 30 ms", fmt(float(np.median(times))),
                    f"p95 {fmt(float(np.percentile(times, 95)))} over {len(times)} frames", ""))
    for mode in ("before", "now"):
        result = results[mode]
        frames = result["frames"]
        out.append((f"camera tracker: whole frame, {what[mode]}, {label}", "—", "",
                    "≥ 30 frames/s", fmt(float(np.median(result["stages"]["frame"]))),
                    f"{frames / result['wall']:.1f} frames/s, a hand in "
                    f"{result['detected']}/{frames}", ""))
    return out


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT / "scripts"))
    from bench_common import fmt_time

    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--rounds", type=int, default=ROUNDS, help="passes of each landmarker")
    for row in rows(fmt_time, parser.parse_args().rounds):
        print("| " + " | ".join(row) + " |")
    os._exit(0)          # MediaPipe's dispatcher can fail at interpreter exit after close()
